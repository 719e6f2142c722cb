"""``cartpole report``: the whole comparison as one printable PDF.

:func:`build_report` runs every standard controller on every scenario of the suite
(:func:`analysis.experiments.compare.compare`), reruns the paper's reproduction, and writes one PDF
(matplotlib's ``PdfPages``, Agg, no LaTeX, TrueType text so that the words can be searched and
extracted), atomically: an interrupted run leaves neither a partial PDF nor a temporary file.

Sections, in order (:data:`SECTIONS`):

* title page: plant, its parameters, the set-up, package versions;
* executive summary: the scenario x controller matrix (success and the common cost) with the
  three findings that matter most (:mod:`reports.pages.summary`);
* contents: every page with its number;
* paper reproduction: the metrics of the paper's gain sets, the paper-vs-ours optimised gains
  (rerun live) and figures 2-7;
* design data: what each controller reads and knows, its weights, gains and closed-loop
  poles;
* one page per scenario: theta, x and force of all controllers overlaid, with its metrics
  table (further pages if the table does not fit), then the graded verdict of every run
  (how near the tolerance and the track each run ends);
* stability margins of every linear controller (a table, then Bode and Nyquist figures);
* the PID's Routh-Hurwitz stability region with the gain sets marked;
* MPC solve times with the machine behind them, and MPC vs LQR-fc at 100 Hz
  (:func:`reports.pages.mpc.mpc_pages`; only when an MPC ran);
* robustness: every model-based controller at 100 Hz over sampled plants (jointly and one
  parameter at a time), its regions of attraction and standard responses
  (:mod:`analysis.robustness.study`, :func:`reports.figures.robustness.robustness_pages`);
  a user's controllers as :mod:`reports.pages.user` says (sizes in :data:`ROBUSTNESS`);
* findings: sentences generated from the numbers above.

``quick=True`` is a fast check (see :data:`QUICK`): only the scenarios named in
``QUICK["scenarios"]`` (or the first three of a custom suite), each cut to at most
``QUICK["t_final"]`` seconds; only the controllers in ``QUICK["controllers"]`` (so no P, PD,
MAE-optimised PID, plain MPC, and no "our best PID", whose global search takes seconds); no
live re-tuning in the reproduction (no paper-vs-ours gains table); the margin table without
its Bode and Nyquist figures; a coarser Routh grid.
"""
from __future__ import annotations

import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib
from tqdm import tqdm

from analysis.experiments import lineup
from analysis.experiments.compare import HEADLINE, compare
from analysis.experiments.lineup import (CONTROLLER_DESCRIPTIONS, controller_description,
                                         resolve_controllers)
from analysis.scenarios.scenario import SUITE_DIR, load_scenarios
from analysis.evaluation.metrics import describe_cost
from analysis.evaluation.verdict import BALANCE_TOLERANCE, BALANCE_WINDOW, DEFAULT_TRACK
from plant import PAPER, CartPole, PlantParams
from plant.params import FRICTION_PARAMETERS
from plant.validation import check_bool, check_int

from reports.document.outline import Section, assemble
from reports.figures.plots import save_figure
from reports.document.layout import (MARGIN, PAGE_SIZE, page_figure, table_and_plot_page,
                                     table_height, table_pages, text_page)
from reports.document.writer import write_pdf
from reports.pages.findings import findings  # noqa: F401 - public here since the report began
from reports.pages.scenarios import runs_page, scenario_pages, success_rule
from reports.pages.summary import answer_pages, design_pages, graded_figure, key_findings, matrix_pages
from reports.pages.user import is_user

#: The controller rate (s) the margins analyse: the line-up's one rate where a scenario sets
#: none (the sweeps and the robustness study run at it too).
LINEUP_RATE = 0.01
#: What ``--quick`` keeps (its controllers are the line-up's ``quick`` entries).
QUICK = {"scenarios": ("paper", "3 m track", "swing-up"), "t_final": 5.0,
         "controllers": lineup.quick_names(), "routh_resolution": 121}
#: The robustness pages of a user's controllers (the line-up's are
#: :data:`analysis.robustness.study.STUDY`'s): Monte Carlo samples and the
#: region-of-attraction grid of those with a compiled law (the quick report runs a small
#: version), ``generic_samples`` for those without (:mod:`reports.pages.user`).
ROBUSTNESS = {"controllers": lineup.robustness_names(), "samples": 500,
              "spread": 0.2, "seed": 0, "grid": 41,
              "quick": {"samples": 40, "grid": 11}, "generic_samples": 16}
@dataclass(frozen=True)
class BuildSettings:
    """How :func:`build_report` computes and renders, not what it shows (the same pages
    either way), validated once.

    Attributes
    ----------
    executor : object or None
        Where the comparison's runs go: passed to
        :func:`analysis.experiments.compare.compare` (``None``: this machine).
    cache : bool
        Read and write the result cache (:mod:`analysis.common.result_cache`) for the
        best-PID search and the paper's re-run optimisations; a page whose numbers came from
        it says so. ``False`` computes both (and stores nothing).
    render_workers : int or None
        The most processes rendering the PDF's pages (>= 1;
        :func:`reports.document.writer.write_pdf`; ``None``: every core, 1: this process
        only).
    preview : str or Path or None
        Also render the paper's run page to this PNG (small, for the README); ``None``: no
        PNG.
    """

    executor: object = None
    cache: bool = True
    render_workers: int | None = None
    preview: str | Path | None = None

    def __post_init__(self):
        object.__setattr__(self, "cache", check_bool("cache", self.cache))
        w = self.render_workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ValueError(f"render_workers must be an integer >= 1 or None, got {w!r}")


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    path : Path or None
        The PDF (``None`` when only a preview was asked for).
    pages : tuple of str
        Every page's title, in order (the contents page lists the same).
    timings : tuple of (str, float)
        Wall time (s) per section, in the order run.
    comparison : analysis.experiments.compare.Comparison
    preview : Path or None
        The PNG preview, if written.
    main_pages : int
        Pages of the main part (title and contents included), before the appendix.
    sections : tuple of str
        The section of each page, in order (its outline entry).
    """

    path: Path | None
    pages: tuple
    timings: tuple
    comparison: object
    preview: Path | None = None
    main_pages: int = 0
    sections: tuple = ()


def quick_scenarios(scenarios) -> tuple:
    """The ``--quick`` subset of ``scenarios``, each cut to ``QUICK["t_final"]`` seconds.

    Parameters
    ----------
    scenarios : sequence of Scenario
    """
    scenarios = tuple(scenarios)
    keep = [s for s in scenarios if s.name in QUICK["scenarios"]] or list(scenarios[:3])
    out = []
    for s in keep:
        t_end = min(s.t_final, QUICK["t_final"])
        note = f"[--quick: cut to {t_end:g} s] " if t_end < s.t_final else ""
        out.append(replace(s, t_final=t_end, description=note + s.description,
                           disturbances=tuple(d for d in s.disturbances if d.time < t_end)))
    return tuple(out)


class _Clock:
    """Per-section wall times."""

    def __init__(self):
        self.times = []

    def section(self, name):
        clock = self

        class _Ctx:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                clock.times.append((name, time.perf_counter() - self.t0))
                return False

        return _Ctx()


def _versions() -> list:
    import casadi
    import control
    import numba
    import numpy
    import scipy

    return [("python", platform.python_version()), ("numpy", numpy.__version__),
            ("scipy", scipy.__version__), ("matplotlib", matplotlib.__version__),
            ("control", control.__version__), ("casadi", casadi.__version__),
            ("numba", numba.__version__)]


#: The paper this toolkit reproduces, as the title page cites it.
PAPER_CITATION = ("Ethan Kou and Majid Moghadam, \"PID Optimization Using Lagrangian "
                  "Mechanics\" (Henry M Gunn High School, Palo Alto; University of "
                  "California Santa Cruz)")


def machine() -> str:
    """The computer behind every wall and solve time: processor, cores this process may use,
    and the load average at the time of the call."""
    import os

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh
                        if ln.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:                              # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    try:
        load = "load average {:.2f}, {:.2f}, {:.2f} (1, 5, 15 min)".format(*os.getloadavg())
    except OSError:                                     # pragma: no cover
        load = "load unknown"
    return f"{cpu}, {cores} core(s), {load}"


def _title_pages(plant, scenarios, names, quick):
    """The title page and where its free space starts (in from the bottom), for the
    contents."""
    p = plant.params
    fig = page_figure("Title: cart-pole controller comparison",
                      f"{len(names)} controllers on {len(scenarios)} scenarios of the "
                      "Lagrangian cart-pole"
                      + (" -- QUICK CHECK (fewer scenarios, shorter runs, fewer "
                         "controllers)" if quick else "")
                      + ". Reproduces and extends " + PAPER_CITATION + ".")
    from reports.document.layout import draw_table, header_depth

    W, H = PAGE_SIZE
    top = H - header_depth("Title", "x" * 250) - 0.15
    label = f"Plant: {p.name}" + (" (the paper's cart-pole)" if p == PAPER else "")
    fig.text(MARGIN / W, top / H, label, fontsize=10, weight="bold", va="top")
    rows = [(k, f"{v:g}" if isinstance(v, float) else str(v), *_PARAM_UNITS.get(k, ("", "")))
            for k, v in p.as_dict().items()
            if k != "name" and not (p.actuator == "force" and k in ("actuator", "k_v", "k_e"))
            and not (k in _DRY_ONLY and k not in FRICTION_PARAMETERS[p.friction])]
    drawn = draw_table(fig, ("parameter", "value", "unit", "meaning"), rows, top - 0.3)
    y = top - 0.3 - (drawn + 1) * 1.45 * 7.5 / 72 - 0.35
    fig.text(MARGIN / W, y / H, "Set-up", fontsize=10, weight="bold", va="top")
    setup = [
        ("plant step", "dt = 1 ms and the paper's update scheme unless a scenario says "
                       "otherwise"),
        ("success", f"|theta| < {BALANCE_TOLERANCE:g} rad (wrapped) over the last "
                    f"{BALANCE_WINDOW:g} s, |x| <= track (+-{DEFAULT_TRACK:g} m unless the "
                    "scenario sets one; paper: the rod only), no divergence"),
        ("cost", describe_cost() + " (wrapped theta), the same for every controller"),
        ("mode", "quick check" if quick else "full report"),
        ("computer", machine()),
        ("packages", ", ".join(f"{name} {version}" for name, version in _versions())),
    ]
    drawn = draw_table(fig, ("item", "value"), setup, y - 0.3)
    y = y - 0.3 - table_height(("item", "value"), setup) - 0.3
    return [fig], y


#: Friction parameters the title page lists only for a model that reads them.
_DRY_ONLY = ("stiction_ratio", "stribeck_velocity", "mu_asymmetry")
#: Unit and meaning of each plant parameter on the title page.
_PARAM_UNITS = {"M": ("kg", "cart mass"), "m": ("kg", "pendulum mass"),
                "l": ("m", "pivot to the pendulum's centre of mass"),
                "J": ("kg m^2", "pendulum inertia about its centre of mass"),
                "b": ("N s/m", "viscous cart friction"),
                "mu": ("-", "Coulomb friction coefficient (normal force (M+m) g)"),
                "g": ("m/s^2", "gravity"), "friction": ("-", "friction model"),
                "force_limit": ("N", "actuator saturation |u| <= force_limit"),
                "stiction_velocity": ("m/s", "Coulomb model: below it the cart may stick"),
                "stiction_ratio": ("-", "breakaway force over the Coulomb level"),
                "stribeck_velocity": ("m/s", "decay of the breakaway surplus with speed"),
                "mu_asymmetry": ("-", "Coulomb levels mu (1 +- a) by direction"),
                "actuator": ("-", "what the rig's actuator takes (voltage, command)"),
                "k_v": ("N/V", "actuator gain (N per V, or N at full command)"),
                "k_e": ("N s/m", "back-EMF damping, F = k_v V - k_e x_dot"),
                "name": ("-", "label")}


_DISTURBANCE_UNITS = {"impulse": "N s", "step": "N", "pulse": "N"}


def _overview_table(scenarios):
    """``(header, rows, note)`` of the scenario overview; the delays column only when a
    scenario delays its measurement or its command."""
    import numpy as np

    def fmt(v, unit=""):
        return "-" if v is None else f"{v:g}{unit}"

    def delays(sc):
        out = [f"measurement {sc.delay:g} s"] if sc.delay else []
        lag = sc.compute_delay
        if lag == "measured":
            out.append("command: each call's measured solve time")
        elif lag:
            out.append(f"command {lag:g} s")
        return "; ".join(out) or "-"

    rows = []
    for sc in scenarios:
        s0 = sc.initial_state()
        start = (f"theta0 {s0[2]:.4g}" if s0[0] == s0[1] == s0[3] == 0.0
                 else "s0 " + ", ".join(f"{v:.3g}" for v in s0))
        pushes = "; ".join(f"{d.kind} {d.magnitude:g} {_DISTURBANCE_UNITS.get(d.kind, '')} "
                           f"at {d.time:g} s" + (f" for {d.duration:g} s" if d.duration else "")
                           for d in sc.disturbances) or "-"
        noise = "-" if not any(sc.noise_std) else ", ".join(f"{v:g}" for v in sc.noise_std)
        sensor = sc.sensor
        if noise == "-" and sensor is not None and np.any(np.asarray(sensor.noise_std)):
            # the noise lives in the scenario's sensor: per measured output
            std = np.broadcast_to(np.asarray(sensor.noise_std, dtype=float),
                                  (len(sensor.outputs),))
            noise = ", ".join(f"{o} {v:g}" for o, v in zip(sensor.outputs, std))
        # a plant file by its file name (the folder it was read from is this machine's)
        preset = Path(sc.preset).name if sc.preset.endswith(".toml") else sc.preset
        plant = preset + ("" if not sc.params else " (" + ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in sc.params.items()) + ")")
        rows.append((sc.name, plant, "yes" if sc.mismatch else "no", start,
                     fmt(sc.t_final), fmt(sc.controller_dt), noise, delays(sc),
                     pushes, f"{fmt(sc.track)}; {fmt(sc.theta_limit)}"))
    header = ("scenario", "plant", "model mismatch", "start (rad)", "t s", "Ts s",
              "noise std", "delays", "disturbances", "track m; theta limit rad")
    note = ("Ts = controller sample time (- = every plant step); noise std per state x, "
            "x_dot, theta, theta_dot; delays: of the measurement, and of the command (the "
            "controller computer's latency, the previous force held meanwhile)")
    if all(r[7] == "-" for r in rows):           # a column of dashes says nothing
        k = header.index("delays")
        header = header[:k] + header[k + 1:]
        rows = [r[:k] + r[k + 1:] for r in rows]
        note = note[:note.index("; delays")] + "; no scenario has a delay"
    return header, rows, note


def _reproduction_pages(quick, progress):
    from reports.pages.reproduction import (CASES_TITLE, HEADER, TUNING_TITLE, paper_cases, run_grid_pages,
                            tuning_table)

    runs = []
    rows, _ = paper_cases(15.0, progress=False, runs=runs)

    def draw(ax):
        import numpy as np

        names = [r[0] for r in rows]
        pos = np.arange(len(rows))
        for k, col in enumerate(("RMSE", "MAE", "eq.32")):
            j = HEADER.index(col)
            ax.barh(pos + (k - 1) * 0.27, [float(r[j]) for r in rows], 0.27, label=col,
                    color=f"C{k}")
        ax.set_yticks(pos, names, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("RMSE and MAE of theta (rad), eq.32 objective", fontsize=8)
        ax.set_ylabel("figure (the table's rows)", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="x", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")

    tuning_rows = []
    more = []
    cached = ""
    if not quick:
        from reports.pages import reproduction_tuning as reproduce_tuning

        source = []
        tuning_rows = reproduce_tuning.run(None, progress=False, source=source, runs=runs)
        if source and source[0] is not None:
            cached = f"; the optimised gains {source[0].note}"
        header, body = tuning_table(tuning_rows)
        # on the cases' page when it fits (both objectives evaluated on this toolkit's
        # plant; times are wall times)
        more = [(f"Paper reproduction: {TUNING_TITLE} -- both objectives on this toolkit's "
                 "plant, wall times", header, body)]
    pages = table_and_plot_page(rows, HEADER, draw, title=f"Paper reproduction: {CASES_TITLE}",
                                note="eq.32 = RMSE + 1e-4 (|Kp| + |Ki| + |Kd|); settle = time "
                                     "to balance (|theta| < 0.01 rad from then on); 15 s "
                                     "from theta0 as the paper" + cached,
                                more=more)
    figs = run_grid_pages(runs, "Paper reproduction: figures 2-7 (and the re-run "
                          "optimisations), theta, x and u")
    return pages, figs, tuning_rows


def margins_of(plant, factories) -> dict:
    """``name -> Margins or reason`` of every controller at :data:`LINEUP_RATE`
    (:func:`analysis.linear.stability.sampled_margins`); a user's loop that the analysis cannot
    take is a one-line reason, never a stopped report (ours must work).

    Parameters
    ----------
    plant : CartPole or Mechanism
        The design and analysis plant (the loop is its linearisation about its target).
    factories : Mapping[str, callable]
        ``name -> factory``.

    Returns
    -------
    dict
    """
    from analysis.linear.stability import sampled_margins

    out = {}
    for name, fac in factories.items():
        if not is_user(fac):
            out.update(sampled_margins(plant, {name: fac}, LINEUP_RATE))
            continue
        try:
            out.update(sampled_margins(plant, {name: fac}, LINEUP_RATE))
        except Exception as exc:            # noqa: BLE001 - a user's loop, said in its row
            out[name] = f"its loop cannot be analysed: {type(exc).__name__}"
    return out


def _routh_pages(plant, gain_sets, resolution):
    from reports.figures.margins import stability_region_figure

    kis = sorted({g[1] for g in gain_sets.values()})
    fig = stability_region_figure(plant, kis[:6], gain_sets=gain_sets, resolution=resolution,
                                  title="Routh-Hurwitz region: PID on theta, rod loop stable "
                                        "(Kp, Kd) for each Ki of the gain sets", merge=True)
    return [fig]


def _robustness_pages(plant, factories, quick, generic_samples=None, notes=None):
    """The robustness study's pages (:func:`analysis.robustness.study.robustness_study`,
    :func:`reports.figures.robustness.robustness_pages`), titled ``Robustness: ...``, then a
    user's controllers' as :mod:`reports.pages.user` says (a sentence per controller left out
    is appended to ``notes``); ``((main pages, appendix pages), study)``, the study ``None``
    when it did not run (a user's controllers' pages go to the appendix)."""
    import numpy as np

    from analysis.robustness.study import (ROA_NEIGHBOURHOOD, STUDY, STUDY_CONTROLLERS,
                                           robustness_study)

    from reports.figures.robustness import robustness_pages, study_pages
    from reports.pages.user import is_user, user_robustness

    own = {n: f for n, f in factories.items() if not is_user(f)}
    users = {n: f for n, f in factories.items() if is_user(f)}
    main, pages, study = [], [], None
    if any(n in own for n in STUDY_CONTROLLERS):
        study = robustness_study(plant, own, quick=quick)
        main, pages = robustness_pages(study)
        main, pages = list(main), list(pages)
    if not users:
        return (main, pages), study
    size = ROBUSTNESS["quick"] if quick else ROBUSTNESS
    (t_lo, t_hi), (d_lo, d_hi) = STUDY["roa_extent"]
    grid_th = np.linspace(t_lo, t_hi, size["grid"])
    grid_td = np.linspace(d_lo, d_hi, size["grid"])
    samples = ROBUSTNESS["generic_samples"] if generic_samples is None else generic_samples
    mc, fused_roas, (g_mc, g_roas), said = user_robustness(
        users, plant, None, grid_th, grid_td, samples,
        {"samples": size["samples"], "spread": ROBUSTNESS["spread"],
         "seed": ROBUSTNESS["seed"]}, tolerance=ROA_NEIGHBOURHOOD)
    if notes is not None:
        notes.extend(said)
    heads = ("success rate over sampled plants", "metrics over sampled plants",
             f"regions of attraction (convergence to |theta| < {ROA_NEIGHBOURHOOD:g} rad over "
             f"the last second; cart within +-{DEFAULT_TRACK:g} m)")
    for study_, regions, tag in ((mc, fused_roas, ""),
                                 (g_mc, g_roas, f" (generic path, {samples} samples)")):
        if study_ is None and not regions:
            continue
        part = study_pages(study_, regions or None)
        for fig, head in zip(part, heads if study_ is not None else heads[2:]):
            old = fig.get_suptitle()
            fig.suptitle(f"Robustness{tag}: {head}" + ("\n" + old if old else ""),
                         fontsize=9)
        pages += part
    return (main, pages), study


def build_report(out="comparison.pdf", *, scenarios=None, quick: bool = False,
                 controllers=None, progress: bool = True, params=None,
                 robustness_samples=None, appendix=None, settings=None,
                 measured=None) -> ReportResult:
    """Run the comparison and write the PDF report (atomically).

    Parameters
    ----------
    out : str or Path or None
        The PDF to write; ``None`` writes no PDF (with ``settings.preview``, only the PNG).
    scenarios : str, Path, sequence of Scenario or None
        A TOML file or folder, or scenarios; default the standard suite (:data:`SUITE_DIR`).
    quick : bool
        The fast check described in the module docstring (:data:`QUICK`).
    controllers : mapping, sequence of str or None
        Default: the standard line-up (or its quick set) and the installed plugins. A
        sequence of names (standard, plugin, or ``"NAME=module:callable"``), or a mapping
        ``name -> factory``, Controller class or name/spec string
        (:func:`analysis.experiments.lineup.resolve_controllers`): ``{"Mine": Mine, "LQR": "LQR"}``. A
        user's controller goes through every page that applies (:mod:`reports.pages.user`);
        an error in it is a failed row with the reason, never a crashed report.
    progress : bool
        One tqdm bar over the whole run.
    params : str, Path or None
        A plant file (:meth:`plant.PlantParams.to_toml`): the controllers are designed on it
        and every scenario on the paper's preset runs on it (``analysis.scenarios.scenario.on_plant``);
        default the paper's plant. The paper-reproduction pages stay on the paper's plant.
    robustness_samples : int or None
        Sampled plants of the robustness study of a user's controller without a compiled law
        (the generic path; its region of attraction has about as many cells); default
        ``ROBUSTNESS["generic_samples"]``, 0 leaves such controllers out of those pages.
    appendix : str or Path or None
        Write the appendix to this PDF of its own (with its own contents and outline)
        instead of after the main part's "Appendix" divider in ``out``.
    settings : BuildSettings or None
        The executor, the result cache, the rendering processes and the PNG preview
        (``None``: this machine, the cache on, every core, no preview).
    measured : MeasuredRun or None
        A rig run beside simulate of the identified plant
        (:func:`reports.pages.measured.measured_run`): the appendix opens with its page
        "Measured run on the rig". ``None``: no such page.

    Returns
    -------
    ReportResult
    """
    from analysis.common.result_cache import bypassed
    from reports.pages.measured import MeasuredRun

    if settings is None:
        settings = BuildSettings()
    elif not isinstance(settings, BuildSettings):
        raise TypeError("settings must be a reports.pages.comparison.BuildSettings or None, "
                        f"got {type(settings).__name__}")
    if measured is not None and not isinstance(measured, MeasuredRun):
        raise TypeError("measured must be a reports.pages.measured.MeasuredRun or None, got "
                        f"{type(measured).__name__}")
    with bypassed(not settings.cache):
        return _build(out, scenarios, quick, controllers, progress, settings.preview,
                      settings.executor,
                      params, robustness_samples, settings.render_workers, appendix,
                      measured)


def _build(out, scenarios, quick, controllers, progress, preview, executor, params,
           robustness_samples, render_workers, appendix_out=None,
           measured=None) -> ReportResult:
    clock = _Clock()
    if robustness_samples is not None:
        robustness_samples = check_int("robustness_samples", robustness_samples, low=0)
    plant = CartPole(PAPER if params is None else PlantParams.from_toml(params))
    if scenarios is None:
        scenarios = SUITE_DIR
    if isinstance(scenarios, (str, Path)):
        scenarios = load_scenarios(scenarios)
    scenarios = tuple(scenarios)
    if params is not None:
        from analysis.scenarios.scenario import on_plant

        scenarios = on_plant(scenarios, params)
    if quick:
        scenarios = quick_scenarios(scenarios)
    with clock.section("controllers (best-PID search)"):
        factories = resolve_controllers(controllers, plant, quick=quick)
    n_pairs = len(scenarios) * len(factories)
    bar = tqdm(total=n_pairs + 7, desc="report", unit="step", disable=not progress)
    try:
        with clock.section("simulations (compare)"):
            cmp = compare(factories, scenarios, progress=bar, executor=executor,
                          only=lineup.only_on(factories))
        with clock.section("paper reproduction"):
            repro_tables, repro_figs, _ = _reproduction_pages(quick, progress)
        bar.update(1)
        with clock.section("design data"):
            design = design_pages(plant, factories, CONTROLLER_DESCRIPTIONS,
                                  note=_best_pid_note(plant, factories))
        with clock.section("scenario pages"):
            scen = [(sc.name, scenario_pages(cmp, sc)) for sc in scenarios]
            paper_sc = next((sc for sc in scenarios if sc.name == "paper"), scenarios[0])
            paper_run = runs_page(cmp, paper_sc, f"The paper's run: {paper_sc.name}, every "
                                  "controller, a row per family",
                                  success_rule(paper_sc) + " " + " ".join(
                                      paper_sc.description.split()))
            graded = [graded_figure(cmp)]
        bar.update(1)
        with clock.section("stability margins"):
            from reports.pages.margins import margin_appendix_pages, margins_summary_page

            named = margins_of(plant, factories)
            margin_pages = [margins_summary_page(named)] + (
                [] if quick else margin_appendix_pages(named))
        bar.update(1)
        with clock.section("push, noise and delay sweeps"):
            from analysis.robustness.stress import stress_sweeps

            from reports.figures.sweeps import sweep_pages

            swept = {n: f for n, f in factories.items() if not is_user(f)}
            # the quick check runs every controller at the sweeps' one sparse level each
            sweep = sweep_pages(*stress_sweeps(
                plant, swept, **({"sparse": tuple(swept)} if quick else {}))) \
                if swept else []
        bar.update(1)
        with clock.section("Routh-Hurwitz region"):
            sets = lineup.pid_gain_sets([n for n, f in factories.items()
                                         if _is_pid(f)], plant)
            routh_pages = _routh_pages(plant, sets or {"PID": (-200.0, -20.0, -100.0)},
                                       QUICK["routh_resolution"] if quick else 301) \
                if sets else []
        bar.update(1)
        from analysis.common.machine import machine

        ran_on = machine()          # the load behind the comparison's solve times
        with clock.section("robustness"):
            notes = []
            (robust_main, robust_appendix), study = _robustness_pages(
                plant, factories, quick, robustness_samples, notes)
        with clock.section("MPC solve times"):
            from reports.pages.mpc import mpc_pages

            mpc_main, mpc_appendix = mpc_pages(
                cmp, None if study is None else study.head_to_head, ran_on)
        bar.update(1)
        with clock.section("findings"):
            legend = [f"{n}: {controller_description(n, f)}" for n, f in factories.items()]
            find_pages = text_page("Findings", key_findings(cmp) + [""]
                                   + findings(cmp, plant, factories) + notes
                                   + ["", "Controllers:"] + legend)
        bar.update(1)
        measured_pages = []
        if measured is not None:
            with clock.section("measured run on the rig"):
                from reports.pages.measured import measured_run_page

                measured_pages = [measured_run_page(measured)]
        with clock.section("title and contents"):
            sections = [
                Section("The answer", answer_pages(cmp)),
                Section("Set-up: controllers and scenarios", _setup_pages(cmp, scenarios)),
                Section("Results matrix", matrix_pages(cmp)),
                Section("The paper's run", paper_run),
                Section("Push, noise and delay sweeps", sweep[:1]),
                Section("Robustness", robust_main),
                Section("Stability margins", margin_pages[:1]),
                Section("MPC against LQR-fc", mpc_main),
                Section("Paper reproduction", repro_tables[:1]),
                Section("Limitations", _limitations_pages(quick, cmp.scenarios)),
                Section("Measured run on the rig", measured_pages, appendix=True),
                Section("Design data", design, appendix=True),
                Section.of_groups("Scenarios", scen, appendix=True),
                Section("Verdicts, graded", graded, appendix=True),
                Section("Stability margins in detail", margin_pages[1:] + routh_pages,
                        appendix=True),
                Section("Sweeps: what each stress costs", sweep[1:], appendix=True),
                Section("Robustness in detail", robust_appendix, appendix=True),
                Section("MPC solve times in detail", mpc_appendix, appendix=True),
                Section("Paper reproduction: figures", repro_tables[1:] + repro_figs,
                        appendix=True),
                Section("Findings", find_pages, appendix=True),
            ]
            sections = [sc for sc in sections if sc.pages]
            title, free = _title_pages(plant, scenarios, list(factories), quick)
            if appendix_out is None:
                doc = assemble(title, sections, APPENDIX_NOTE, contents_top=free)
            else:
                doc = assemble(title, [sc for sc in sections if not sc.appendix],
                               contents_top=free)
                extra = assemble([], [replace(sc, appendix=False) for sc in sections
                                      if sc.appendix])
        path = None
        if out is not None:
            with clock.section("render and write PDF"):
                meta = {"Title": "cart-pole controller comparison",
                        "Creator": "cartpole report"}
                workers = {} if render_workers is None else {"workers": render_workers}
                path = write_pdf(out, doc.pages, meta, page_size=PAGE_SIZE,
                                 bookmarks=doc.bookmarks, links=doc.links, **workers)
                if appendix_out is not None:
                    write_pdf(appendix_out, extra.pages,
                              {**meta, "Title": "cart-pole controller comparison: appendix"},
                              page_size=PAGE_SIZE, bookmarks=extra.bookmarks,
                              links=extra.links, **workers)
        preview_path = None
        if preview is not None:
            with clock.section("preview PNG"):
                preview_path = save_figure(paper_run[0] if paper_run else doc.pages[0],
                                           preview, dpi=72)
        bar.update(1)
    finally:
        bar.close()
    return ReportResult(path=path, pages=tuple(_page_title(f) for f in doc.pages),
                        timings=tuple(clock.times), comparison=cmp, preview=preview_path,
                        main_pages=doc.main_pages, sections=doc.titles)


#: What the appendix's divider says it holds.
APPENDIX_NOTE = ("The appendix holds what the main part summarises: the design data of every "
                 "controller, each scenario once (its runs as small multiples and the metrics "
                 "of every run), the graded verdicts, the stability margins with their Bode "
                 "and Nyquist plots and the PID's Routh-Hurwitz region, the robustness study "
                 "in detail, the MPC's solve times, the paper's figures 2-7 as reproduced, "
                 "and the findings generated from the numbers.")


def _setup_pages(cmp, scenarios) -> list:
    """The set-up: every controller's rate, measurements, knowledge and estimator
    (:mod:`reports.pages.setup`), then the scenarios (on the same page when they fit)."""
    from reports.document.layout import draw_table, header_depth
    from reports.pages.setup import SETUP_HEADER, SETUP_NOTE, setup_rows

    header, rows, note = _overview_table(scenarios)
    ctrl = setup_rows(cmp)
    title = "Set-up: controllers and scenarios"
    fig = page_figure(title, SETUP_NOTE)
    W, H = PAGE_SIZE
    y = H - header_depth(title, SETUP_NOTE)
    drawn = draw_table(fig, SETUP_HEADER, ctrl, y)
    pages = [fig]
    if drawn < len(ctrl):
        pages += table_pages(ctrl[drawn:], SETUP_HEADER, title=f"{title} (continued)")
        return pages + table_pages(rows, header, title="Set-up: the scenarios", note=note)
    y -= table_height(SETUP_HEADER, ctrl) + 0.3
    if table_height(header, rows) + 0.3 <= y - MARGIN - 0.1:
        fig.text(MARGIN / W, y / H, "Scenarios: " + note, fontsize=7.5, va="top",
                 color="0.25")
        draw_table(fig, header, rows, y - 0.25)
        return pages
    return pages + table_pages(rows, header, title="Set-up: the scenarios", note=note)


#: What the numbers of the report do not show (the "Limitations" page).
LIMITATIONS = (
    "The plant is a model. A rigid rod on a cart driven by an ideal force actuator: no motor "
    "dynamics, no amplifier limits but the force limit, no backlash, no belt or cable "
    "compliance, no rod flexibility. The friction models are the ones the title page "
    "states. A real rig differs in every one of these; identify it (cartpole identify) and "
    "run the report on its plant file (cartpole report --params FILE).",
    "Model knowledge is part of each result. The model-based controllers are designed on "
    "the scenario's design model; where a scenario has a model mismatch it says so, and "
    "every other scenario gives them the exact model. A controller's ranking under a "
    "mismatch larger than the robustness study samples is not shown here.",
    "Noise and quantisation are idealised: Gaussian white sensor noise and encoders that "
    "round to their count. Real encoders add eccentricity, missed counts and latency; real "
    "noise is coloured.",
    "Every verdict holds for the stated duration, the stated success rule and tolerance; "
    "a longer run or another tolerance may judge differently (the matrix marks verdicts "
    "near their threshold).",
    "Solve times and deadline misses are this computer's wall clock under its load at the "
    "time of the run (the title page names both): another computer gives other numbers, and "
    "with them other fallbacks of a solver that missed its deadline, so other verdicts.",
    "The common cost is one weighting of state and force among many; the answer says "
    "whether the ranking holds under other weightings.",
    "The stability margins are those of the loop linearised at upright, without the "
    "saturation and the dry friction; the simulations include both.",
)


def compute_delay_limitation(scenarios) -> str:
    """The sentence on the scenarios' compute delays ("" when none has one): those that wait
    for each call's measured solve time depend on this computer; a fixed delay is the same
    on any.

    Parameters
    ----------
    scenarios : sequence of analysis.scenarios.scenario.Scenario
    """
    measured = [sc.name for sc in scenarios if sc.compute_delay == "measured"]
    fixed = [(sc.name, sc.compute_delay) for sc in scenarios
             if sc.compute_delay is not None and sc.compute_delay != "measured"]
    bits = []
    if fixed:
        bits.append("a fixed compute delay (" + "; ".join(
            f"{name}: {1e3 * float(d):g} ms" for name, d in fixed) + ") holds each command "
            "that long on any computer, whatever the solve takes")
    if measured:
        bits.append(f"in {', '.join(measured)} each command waits for the call's measured "
                    "solve time, so those verdicts are this computer's")
    if not bits:
        return ""
    text = "; ".join(bits)
    return text[0].upper() + text[1:] + "."


def _limitations_pages(quick, scenarios=()) -> list:
    """What the numbers of this report do not show."""
    delay = compute_delay_limitation(scenarios)
    return text_page("Limitations", list(LIMITATIONS) + ([delay] if delay else []) + (
        ["This is the quick check: fewer scenarios, shorter runs and fewer controllers; its "
         "verdicts are not the full report's."] if quick else []), fontsize=10)


def _is_pid(factory) -> bool:
    """``factory`` is the line-up's fixed-gain PID (:func:`analysis.experiments.lineup.pid_factory`)."""
    from controllers.factories import Factory, fixed_pid

    return isinstance(factory, Factory) and factory.design is fixed_pid


def _best_pid_note(plant, factories) -> str:
    """The design page's word on the best-PID search when its gains came from the cache."""
    if "PID-best" not in factories or not _is_pid(factories["PID-best"]):
        return ""
    hit = lineup.best_pid_source(plant)
    if hit is None or tuple(lineup.best_pid_gains(plant)) != factories["PID-best"].options["gains"]:
        return ""
    return f"PID-best's gains {hit.note}"


def _page_title(fig) -> str:
    """The title of a page: its first text (page_figure), or its suptitle (figures)."""
    if fig.get_suptitle():
        return fig.get_suptitle().splitlines()[0]
    for t in fig.texts:
        if t.get_text():
            return t.get_text().replace("\n", " ")
    return ""


def timing_table(result: ReportResult) -> str:
    """The per-section wall times as a text table (for the benchmark and the CLI).

    Parameters
    ----------
    result : ReportResult
    """
    from analysis.common.tables import format_table

    total = sum(t for _, t in result.timings)
    rows = [(name, f"{t:.2f}", f"{100 * t / total:.0f}") for name, t in result.timings]
    rows.append(("total", f"{total:.2f}", "100"))
    return format_table(rows, ("section", "wall s", "%"), left=(0,))


#: The headline columns the CLI prints (shared with ``cartpole compare``).
HEADLINE_COLUMNS = HEADLINE
