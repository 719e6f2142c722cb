"""``cartpole report``: the whole comparison as one printable PDF.

:func:`build_report` runs every standard controller on every scenario of the suite
(:func:`analysis.compare.compare`), reruns the paper's reproduction, and writes one PDF
(matplotlib's ``PdfPages``, Agg, no LaTeX, TrueType text so that the words can be searched and
extracted), atomically: an interrupted run leaves neither a partial PDF nor a temporary file.

Sections, in order (:data:`SECTIONS`):

* title page: plant, its parameters, the set-up, package versions;
* executive summary: the scenario x controller matrix (success and the common cost) with the
  three findings that matter most (:mod:`reports.summary`);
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
* MPC solve-time statistics (only when an MPC ran);
* robustness: a Monte Carlo over sampled plants (M, m, l, mu, b +-20 %, the controllers
  designed on the nominal plant) with success rates and metric box plots, and the regions of
  attraction of the controllers that run in the fused kernel (:data:`ROBUSTNESS`);
* findings: sentences generated from the numbers above.

``quick=True`` is a fast check (see :data:`QUICK`): only the scenarios named in
``QUICK["scenarios"]`` (or the first three of a custom suite), each cut to at most
``QUICK["t_final"]`` seconds; only the controllers in ``QUICK["controllers"]`` (so no P, PD,
MAE-optimised PID, plain MPC, and no "our best PID", whose global search takes seconds); no
live re-tuning in the reproduction (no paper-vs-ours gains table); the margin table without
its Bode and Nyquist figures; a coarser Routh grid.
"""
from __future__ import annotations

import math
import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib
from tqdm import tqdm

from analysis import lineup
from analysis.compare import HEADLINE, compare
from analysis.lineup import (CONTROLLER_DESCRIPTIONS, controller_description,  # noqa: F401
                             resolve_controllers, standard_controllers, standard_names)
from analysis.scenarios import Scenario, load_scenarios
from analysis.metrics import describe_cost
from analysis.verdict import BALANCE_TOLERANCE, BALANCE_WINDOW, DEFAULT_TRACK, describe
from plant import PAPER, CartPole, PlantParams
from plant.validation import check_bool, check_int

from .figures import (MARGIN, PAGE_SIZE, number_pages, page_figure, plot_response, save_figure,
                      table_and_plot_page, table_height, table_pages, text_page, write_pdf)
from .findings import findings  # noqa: F401 - public here since the report began
from .summary import design_pages, executive_pages, graded_figure

#: The standard scenario suite shipped with the package (``reports/scenarios/*.toml``).
SUITE_DIR = Path(__file__).resolve().parent / "scenarios"
#: The report's sections, in page order (each page title starts with its section's name).
SECTIONS = ("Title", "Executive summary", "Contents", "Paper reproduction", "Design data",
            "Scenario", "Verdict", "Stability margins", "Routh-Hurwitz region",
            "MPC solve times", "Robustness", "Findings")
#: What ``--quick`` keeps (its controllers are the line-up's ``quick`` entries).
QUICK = {"scenarios": ("paper", "3 m track", "swing-up"), "t_final": 5.0,
         "controllers": lineup.quick_names(), "routh_resolution": 121}
#: The robustness pages: controllers (the line-up's ``robustness`` entries, those with a
#: compiled law: one fused call per study), Monte Carlo samples, and the region-of-attraction
#: grid (theta0 x theta_dot0 cells); the quick report runs a small version of the same. A
#: user's controller without a compiled law runs ``generic_samples`` samples by default
#: (:mod:`reports.user_pages`).
ROBUSTNESS = {"controllers": lineup.robustness_names(), "samples": 500,
              "spread": 0.2, "seed": 0, "grid": 41,
              "quick": {"samples": 40, "grid": 11}, "generic_samples": 16}
#: The neighbourhood of upright (rad) the regions of attraction judge convergence to: wide
#: enough that the LQR's friction limit cycle (about 0.02 rad under the paper's dead zone)
#: stays inside, so the map shows attraction rather than the 0.01 rad success tolerance.
ROA_NEIGHBOURHOOD = 0.05
#: Columns of each scenario's metrics table.
SCENARIO_COLUMNS = ("controller", "success", "cost", "rmse", "settling_time",
                    "tail_abs_theta", "peak_force", "control_energy", "time_saturated",
                    "max_abs_x", "final_abs_x_dot", "same_as", "reason")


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
    comparison : analysis.compare.Comparison
    preview : Path or None
        The PNG preview, if written.
    """

    path: Path | None
    pages: tuple
    timings: tuple
    comparison: object
    preview: Path | None = None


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


def _title_pages(plant, scenarios, names, quick):
    p = plant.params
    fig = page_figure("Title: cart-pole controller comparison",
                      "Controllers: " + ", ".join(names) + " on the Lagrangian cart-pole"
                      + (" -- QUICK CHECK (reduced set, see the README)" if quick else ""))
    from .figures import draw_table

    W, H = PAGE_SIZE
    top = H - MARGIN - 0.9
    label = f"Plant: {p.name}" + (" (the paper's cart-pole)" if p == PAPER else "")
    fig.text(MARGIN / W, top / H, label, fontsize=10, weight="bold", va="top")
    rows = [(k, f"{v:g}" if isinstance(v, float) else str(v), *_PARAM_UNITS.get(k, ("", "")))
            for k, v in p.as_dict().items()]
    drawn = draw_table(fig, ("parameter", "value", "unit", "meaning"), rows, top - 0.3)
    y = top - 0.3 - (drawn + 1) * 1.45 * 7.5 / 72 - 0.4
    fig.text(MARGIN / W, y / H, "Set-up", fontsize=10, weight="bold", va="top")
    setup = [
        ("scenarios", str(len(scenarios))),
        ("controllers", str(len(names))),
        ("plant step", "dt = 1 ms unless a scenario says otherwise"),
        ("integrator", "the paper's scheme unless a scenario says otherwise"),
        ("success", f"|theta| < {BALANCE_TOLERANCE:g} rad (wrapped) over the last "
                    f"{BALANCE_WINDOW:g} s, |x| <= track (+-{DEFAULT_TRACK:g} m unless the "
                    "scenario sets one; paper: the rod only), no divergence"),
        ("cost", describe_cost() + " (wrapped theta), the same for every controller"),
        ("mode", "quick check" if quick else "full report"),
    ]
    drawn = draw_table(fig, ("item", "value"), setup, y - 0.3)
    y = y - 0.3 - (drawn + 1) * 1.45 * 7.5 / 72 - 0.4
    fig.text(MARGIN / W, y / H, "Package versions: " + ", ".join(
        f"{name} {version}" for name, version in _versions()), fontsize=8, va="top")
    y -= 0.45
    header, rows, note = _overview_table(scenarios)
    if table_height(header, rows) <= y - 0.55 - MARGIN:     # the scenarios fit here too
        fig.text(MARGIN / W, y / H, "Scenarios", fontsize=10, weight="bold", va="top")
        fig.text(MARGIN / W, (y - 0.25) / H, note, fontsize=7.5, va="top", color="0.25")
        draw_table(fig, header, rows, y - 0.5)
        return [fig]
    return [fig] + table_pages(rows, header, title="Title: the scenarios and their settings",
                               note=note)


#: Unit and meaning of each plant parameter on the title page.
_PARAM_UNITS = {"M": ("kg", "cart mass"), "m": ("kg", "pendulum mass"),
                "l": ("m", "pivot to the pendulum's centre of mass"),
                "J": ("kg m^2", "pendulum inertia about its centre of mass"),
                "b": ("N s/m", "viscous cart friction"),
                "mu": ("-", "Coulomb friction coefficient (normal force (M+m) g)"),
                "g": ("m/s^2", "gravity"), "friction": ("-", "friction model"),
                "force_limit": ("N", "actuator saturation |u| <= force_limit"),
                "stiction_velocity": ("m/s", "Coulomb model: below it the cart may stick"),
                "name": ("-", "label")}


_DISTURBANCE_UNITS = {"impulse": "N s", "step": "N", "pulse": "N"}


def _overview_table(scenarios):
    """``(header, rows, note)`` of the scenario overview; the delay column only when a
    scenario has a delay."""
    def fmt(v, unit=""):
        return "-" if v is None else f"{v:g}{unit}"

    rows = []
    for sc in scenarios:
        s0 = sc.initial_state()
        start = (f"theta0 {s0[2]:.4g}" if s0[0] == s0[1] == s0[3] == 0.0
                 else "s0 " + ", ".join(f"{v:.3g}" for v in s0))
        pushes = "; ".join(f"{d.kind} {d.magnitude:g} {_DISTURBANCE_UNITS.get(d.kind, '')} "
                           f"at {d.time:g} s" + (f" for {d.duration:g} s" if d.duration else "")
                           for d in sc.disturbances) or "-"
        noise = "-" if not any(sc.noise_std) else ", ".join(f"{v:g}" for v in sc.noise_std)
        plant = sc.preset + ("" if not sc.params else " (" + ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in sc.params.items()) + ")")
        rows.append((sc.name, plant, "yes" if sc.mismatch else "no", start,
                     fmt(sc.t_final), fmt(sc.controller_dt), noise, fmt(sc.delay),
                     pushes, fmt(sc.track), fmt(sc.theta_limit)))
    header = ("scenario", "plant", "model mismatch", "start (rad)", "t s", "Ts s",
              "noise std", "delay s", "disturbances", "track m", "theta limit rad")
    note = ("Ts = controller sample time (- = every plant step); noise std per state x, "
            "x_dot, theta, theta_dot")
    if not any(sc.delay for sc in scenarios):           # a column of zeros says nothing
        k = header.index("delay s")
        header = header[:k] + header[k + 1:]
        rows = [r[:k] + r[k + 1:] for r in rows]
        note += "; no scenario delays its measurement"
    return header, rows, note


def _contents_pages(titles):
    rows = [(str(i + 1), t) for i, t in enumerate(titles)]
    # a contents that fits on one page in a larger type is set in it (easier to read, and
    # the page is not left mostly empty)
    size = 10.0 if table_height(("page", "title"), rows, 10.0) < PAGE_SIZE[1] - 2.5 else 7.5
    return table_pages(rows, ("page", "title"), title="Contents", fontsize=size)


def _reproduction_pages(quick, progress):
    from .reproduce import CASES_TITLE, HEADER, TUNING_TITLE, paper_cases, tuning_table

    rows, figs = paper_cases(15.0, progress=False)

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
        from . import reproduce_tuning

        tuned, source = [], []
        tuning_rows = reproduce_tuning.run(None, progress=False, collect=tuned, source=source)
        if source and source[0] is not None:
            cached = f"; the optimised gains {source[0].note}"
        header, body = tuning_table(tuning_rows)
        # on the cases' page when it fits (both objectives evaluated on this toolkit's
        # plant; times are wall times)
        more = [(f"Paper reproduction: {TUNING_TITLE} -- both objectives on this toolkit's "
                 "plant, wall times", header, body)]
        figs += [f for _, f in tuned]
    pages = table_and_plot_page(rows, HEADER, draw, title=f"Paper reproduction: {CASES_TITLE}",
                                note="eq.32 = RMSE + 1e-4 (|Kp| + |Ki| + |Kd|); settle = 2 % "
                                     "band of theta; 15 s from theta0 as the paper" + cached,
                                more=more)
    for fig in figs:
        title = fig.get_suptitle()
        fig.suptitle(f"Paper reproduction: {title}", fontsize=9)
    return pages, figs, tuning_rows


def _scenario_pages(cmp, scenario: Scenario):
    rows = cmp.rows_for(scenario.name)
    runs = [(r.controller, cmp.trajectories[(scenario.name, r.controller)]) for r in rows]
    runs = [(n, t) for n, t in runs if t is not None]
    title = f"Scenario: {scenario.name}"
    rule = ("Success: " + describe(track=scenario.track)
            + (" (the paper's rod-only criterion: unlimited track)"
               if not math.isfinite(scenario.track) else "") + ". ")
    fig = page_figure(title, rule + _short(scenario.description, 490 - len(rule)))
    W, H = PAGE_SIZE
    titles, cells = cmp.cells(SCENARIO_COLUMNS, rows)
    plot_top = H - MARGIN - 1.45
    # the plots give up height (down to 3.6 in) so that the whole table fits on the page; a
    # table that would not fit even then goes whole on pages of its own
    room = plot_top - 5.3 - 0.55 - MARGIN
    short = max(0.0, table_height(titles, cells, fontsize=7) + 0.05 - room)
    plot_h = 5.3 - short if short <= 1.7 else 5.3
    sub = fig.subfigures(1, 1)
    sub.set_facecolor("none")
    if runs:
        axes = plot_response(sub, [t for _, t in runs], [n for n, _ in runs])
        rect = (MARGIN / W + 0.06, (plot_top - plot_h) / H, 1 - 2 * MARGIN / W - 0.06,
                plot_h / H)
        for k, ax in enumerate(axes):
            h = rect[3] / 3
            ax.set_position((rect[0], rect[1] + (2 - k) * h + 0.012, rect[2], h - 0.024))
            ax.tick_params(labelsize=7)
            ax.yaxis.label.set_size(7.5)
            ax.xaxis.label.set_size(7.5)
        if axes[0].get_legend() is not None:
            axes[0].get_legend().remove()
        handles, labels = axes[0].get_legend_handles_labels()
        width = max((len(lb) for lb in labels), default=1) + 5      # characters per entry
        axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.01), fontsize=7,
                       ncol=max(1, min(6, len(labels), int(120 // width))), frameon=False)
    failed = [r.controller for r in rows if cmp.trajectories[(scenario.name, r.controller)]
              is None]
    from .figures import draw_table

    y = plot_top - plot_h - 0.45
    if failed:
        fig.text(MARGIN / W, (y + 0.2) / H, "not plotted (no run): " + ", ".join(failed),
                 fontsize=7.5, va="top")
    pages = [fig]
    if short > 1.7:
        fig.text(MARGIN / W, (y - 0.1) / H, "The metrics of these runs are on the next page.",
                 fontsize=8, va="top")
        return pages + table_pages(cells, titles, title=f"{title}: metrics", fontsize=7)
    drawn = draw_table(fig, titles, cells, y - 0.1, fontsize=7)
    if drawn < len(cells):
        pages += table_pages(cells[drawn:], titles, title=f"{title}: metrics (continued)",
                             fontsize=7)
    return pages


def _short(text, n):
    text = " ".join(text.split())
    return text if len(text) <= n else text[:n - 3].rsplit(" ", 1)[0] + " ..."


def _linear_controllers(plant, factories, rates=()):
    """The margins of the controllers that offer a linear loop (the
    :class:`controllers.base.OffersLinearLoop` seam), designed for ``plant``; then, for each
    sample time in ``rates`` (the scenarios' ``controller_dt``), those of the designs rebuilt
    at that rate, as the sampled loops they run (a PID through
    :class:`analysis.loops.SampledPID`; named ``"LQR @ 20 Hz"``)."""
    from analysis import margins
    from analysis.loops import SampledPID
    from controllers import PID
    from controllers.base import OffersLinearLoop

    from .user_pages import is_user

    out = []
    for cdt in (None, *sorted(set(rates))):
        for name, fac in factories.items():
            if getattr(fac, "offers_linear_loop", True) is False:
                continue        # the factory says so: not built only to be asked (an MPC)
            try:
                ctrl = fac(plant) if cdt is None else fac(plant, dt=cdt)
            except Exception:   # a design that does not exist: its scenario rows say why
                continue
            if not isinstance(ctrl, OffersLinearLoop):
                continue        # no linear loop to analyse (MPC, swing-up)
            if cdt is not None and isinstance(ctrl, PID):
                ctrl = SampledPID(ctrl)     # the difference equation it runs at that rate
            try:
                m = margins(plant, ctrl)
            except Exception as exc:    # a loop the analysis cannot take (e.g. improper)
                if not (isinstance(exc, ValueError) or is_user(fac)):
                    raise           # a user's loop never stops the report; ours must work
                continue
            if cdt is not None and not m.dt:
                continue        # analysed in continuous time: the same row as above
            out.append((name if cdt is None else f"{name} @ {1 / cdt:g} Hz", m))
    return out


def _margin_pages(results, figures: bool = True):
    from .margin_figures import margin_pages

    return margin_pages(results, figures=figures)


def _routh_pages(plant, gain_sets, resolution):
    from .margin_figures import stability_region_figure

    kis = sorted({g[1] for g in gain_sets.values()})
    fig = stability_region_figure(plant, kis[:6], gain_sets=gain_sets, resolution=resolution,
                                  title="Routh-Hurwitz region: PID on theta, stable "
                                        "(Kp, Kd) for each Ki of the gain sets", merge=True)
    return [fig]


def _robustness_pages(plant, factories, quick, generic_samples=None, notes=None):
    """Monte Carlo and region-of-attraction pages (:data:`ROBUSTNESS`), titled
    ``Robustness: ...``; a user's controllers as :mod:`reports.user_pages` says (a sentence
    per controller left out is appended to ``notes``)."""
    import numpy as np

    from analysis.robustness import monte_carlo, region_of_attraction

    from .robustness_figures import robustness_pages
    from .user_pages import is_user, user_robustness

    names = [n for n in ROBUSTNESS["controllers"] if n in factories
             and not is_user(factories[n])]
    users = {n: f for n, f in factories.items() if is_user(f)}
    if not names and not users:
        return []
    size = ROBUSTNESS["quick"] if quick else ROBUSTNESS
    chosen = {n: factories[n] for n in names}
    grid_th = np.linspace(-1.2, 1.2, size["grid"])
    grid_td = np.linspace(-3.0, 3.0, size["grid"])
    mc, roas = None, []
    if names:
        mc = monte_carlo(chosen, plant, size["samples"], spread=ROBUSTNESS["spread"],
                         seed=ROBUSTNESS["seed"], progress=False)
        roas = [region_of_attraction(chosen[n], plant, grid_th, grid_td, progress=False,
                                     name=n, tolerance=ROA_NEIGHBOURHOOD) for n in names]
    samples = ROBUSTNESS["generic_samples"] if generic_samples is None else generic_samples
    mc, fused_roas, (g_mc, g_roas), said = user_robustness(
        users, plant, mc, grid_th, grid_td, samples,
        {"samples": size["samples"], "spread": ROBUSTNESS["spread"],
         "seed": ROBUSTNESS["seed"]}, tolerance=ROA_NEIGHBOURHOOD)
    if notes is not None:
        notes.extend(said)
    roas += fused_roas
    heads = ("success rate over sampled plants", "metrics over sampled plants",
             f"regions of attraction (convergence to |theta| < {ROA_NEIGHBOURHOOD:g} rad over "
             f"the last second, a neighbourhood the LQR's friction limit cycle does not leave; "
             f"cart within +-{DEFAULT_TRACK:g} m)")
    pages = []
    for study, regions, tag in ((mc, roas, ""),
                                (g_mc, g_roas, f" (generic path, {samples} samples)")):
        if study is None and not regions:
            continue
        part = robustness_pages(study, regions or None)
        for fig, head in zip(part, heads if study is not None else heads[2:]):
            old = fig.get_suptitle()
            fig.suptitle(f"Robustness{tag}: {head}" + ("\n" + old if old else ""),
                         fontsize=9)
        pages += part
    return pages


def _mpc_pages(cmp):
    rows = [r for r in cmp.rows if not math.isnan(r.solve_time_median)]
    if not rows:
        return []
    titles, cells = cmp.cells(("scenario", "controller", "controller_dt", "solve_time_median",
                               "solve_time_p95", "solve_time_max", "fallbacks",
                               "deadline_misses"), rows)
    def draw(ax):
        import numpy as np

        labels = [f"{r.scenario}: {r.controller}" for r in rows]
        pos = np.arange(len(rows))
        for k, (field, name) in enumerate((("solve_time_median", "median"),
                                          ("solve_time_p95", "95th percentile"),
                                          ("solve_time_max", "max"))):
            ax.barh(pos + (k - 1) * 0.27, [1e3 * getattr(r, field) for r in rows], 0.27,
                    label=name, color=f"C{k}")
        for k, ts in enumerate(sorted({r.controller_dt for r in rows
                                       if math.isfinite(r.controller_dt)})):
            ax.axvline(1e3 * ts, color="k", ls="--", lw=0.8,
                       label="controller sample time" if k == 0 else None)
        ax.set_yticks(pos, labels, fontsize=7)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("solve time per controller sample (ms, log scale)", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="x", which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")

    return table_and_plot_page(cells, titles, draw, title="MPC solve times",
                               note="per controller sample, in ms; fails = samples whose "
                                    "solver status was not 0; misses = samples whose call took "
                                    "longer than the MPC's deadline (its sample time when it "
                                    "has none)")


def build_report(out="reports/comparison.pdf", *, scenarios=None, quick: bool = False,
                 controllers=None, progress: bool = True, preview=None,
                 executor=None, params=None, robustness_samples=None, cache: bool = True,
                 render_workers=None) -> ReportResult:
    """Run the comparison and write the PDF report (atomically).

    Parameters
    ----------
    out : str or Path or None
        The PDF to write; ``None`` writes no PDF (with ``preview``, only the PNG).
    scenarios : str, Path, sequence of Scenario or None
        A TOML file or folder, or scenarios; default the standard suite (:data:`SUITE_DIR`).
    quick : bool
        The fast check described in the module docstring (:data:`QUICK`).
    controllers : mapping, sequence of str or None
        Default: the standard line-up (or its quick set) and the installed plugins. A
        sequence of names (standard, plugin, or ``"NAME=module:callable"``), or a mapping
        ``name -> factory``, Controller class or name/spec string
        (:func:`analysis.lineup.resolve_controllers`): ``{"Mine": Mine, "LQR": "LQR"}``. A
        user's controller goes through every page that applies (:mod:`reports.user_pages`);
        an error in it is a failed row with the reason, never a crashed report.
    progress : bool
        One tqdm bar over the whole run.
    preview : str or Path or None
        Also render the first scenario page to this PNG (small, for the README).
    executor : object or None
        Passed to :func:`analysis.compare.compare`.
    params : str, Path or None
        A plant file (:meth:`plant.PlantParams.to_toml`): the controllers are designed on it
        and every scenario on the paper's preset runs on it (``analysis.scenarios.on_plant``);
        default the paper's plant. The paper-reproduction pages stay on the paper's plant.
    robustness_samples : int or None
        Sampled plants of the robustness study of a user's controller without a compiled law
        (the generic path; its region of attraction has about as many cells); default
        ``ROBUSTNESS["generic_samples"]``, 0 leaves such controllers out of those pages.
    cache : bool
        Read and write the result cache (:mod:`analysis.result_cache`) for the best-PID
        search and the paper's re-run optimisations; a page whose numbers came from it says
        so. ``False`` computes both (and stores nothing).
    render_workers : int or None
        The most processes rendering the PDF's pages (:func:`reports.pdf.write_pdf`;
        ``None``: every core, 1: this process only; the same pages either way).

    Returns
    -------
    ReportResult
    """
    from analysis.result_cache import bypassed

    with bypassed(not check_bool("cache", cache)):
        return _build(out, scenarios, quick, controllers, progress, preview, executor, params,
                      robustness_samples, render_workers)


def _build(out, scenarios, quick, controllers, progress, preview, executor, params,
           robustness_samples, render_workers) -> ReportResult:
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
        from analysis.scenarios import on_plant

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
            scen_pages = [p for sc in scenarios for p in _scenario_pages(cmp, sc)]
            scen_pages.append(graded_figure(cmp))
        bar.update(1)
        with clock.section("stability margins"):
            rates = [sc.controller_dt for sc in scenarios if sc.controller_dt is not None]
            margin_pages = _margin_pages(_linear_controllers(plant, factories, rates),
                                         figures=not quick)
        bar.update(1)
        with clock.section("Routh-Hurwitz region"):
            sets = lineup.pid_gain_sets([n for n, f in factories.items()
                                         if isinstance(f, lineup.PIDFactory)], plant)
            routh_pages = _routh_pages(plant, sets or {"PID": (-200.0, -20.0, -100.0)},
                                       QUICK["routh_resolution"] if quick else 301) \
                if sets else []
        bar.update(1)
        with clock.section("MPC solve times"):
            mpc_pages = _mpc_pages(cmp)
        with clock.section("robustness"):
            notes = []
            robust_pages = _robustness_pages(plant, factories, quick, robustness_samples,
                                             notes)
        bar.update(1)
        with clock.section("findings"):
            legend = [f"{n}: {controller_description(n, f)}" for n, f in factories.items()]
            find_pages = text_page("Findings", findings(cmp, plant, factories) + notes
                                   + ["", "Controllers:"] + legend)
        bar.update(1)
        body = (repro_tables + repro_figs + design + scen_pages + margin_pages + routh_pages
                + mpc_pages + robust_pages + find_pages)
        body_titles = [_page_title(f) for f in body]
        with clock.section("title and contents"):
            head = _title_pages(plant, scenarios, list(factories), quick) + executive_pages(cmp)
            n_contents = 1      # lay the contents out until they list their own pages
            for _ in range(5):
                titles = [_page_title(f) for f in head] + \
                    ["Contents"] * n_contents + body_titles
                contents = _contents_pages(titles)
                if len(contents) == n_contents:
                    break
                n_contents = len(contents)
            else:                                       # pragma: no cover - page-count guard
                raise RuntimeError("contents page count changed while laying it out")
            pages = head + contents + body
            titles = [_page_title(f) for f in pages]
            number_pages(pages)
        path = None
        if out is not None:
            with clock.section("render and write PDF"):
                path = write_pdf(out, pages, {"Title": "cart-pole controller comparison",
                                              "Creator": "cartpole report"},
                                 **({} if render_workers is None
                                    else {"workers": render_workers}))
        preview_path = None
        if preview is not None:
            with clock.section("preview PNG"):
                first = next((f for f, t in zip(pages, titles) if t.startswith("Scenario")),
                             pages[0])
                preview_path = save_figure(first, preview, dpi=72)
        bar.update(1)
    finally:
        bar.close()
    return ReportResult(path=path, pages=tuple(titles), timings=tuple(clock.times),
                        comparison=cmp, preview=preview_path)


def _best_pid_note(plant, factories) -> str:
    """The design page's word on the best-PID search when its gains came from the cache."""
    if "PID-best" not in factories or not isinstance(factories["PID-best"], lineup.PIDFactory):
        return ""
    hit = lineup.best_pid_source(plant)
    if hit is None or tuple(lineup.best_pid_gains(plant)) != factories["PID-best"].gains:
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
    from analysis.tables import format_table

    total = sum(t for _, t in result.timings)
    rows = [(name, f"{t:.2f}", f"{100 * t / total:.0f}") for name, t in result.timings]
    rows.append(("total", f"{total:.2f}", "100"))
    return format_table(rows, ("section", "wall s", "%"), left=(0,))


#: The headline columns the CLI prints (shared with ``cartpole compare``).
HEADLINE_COLUMNS = HEADLINE
