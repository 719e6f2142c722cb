"""``cartpole report --plant NAME``: the comparison on any mechanism as one PDF.

:func:`build_mechanism_report` runs the line-up over a plant's scenarios
(:func:`analysis.scenarios.scenario.mechanism_suite` unless given) with
:func:`analysis.experiments.compare.compare`, the same factories as the cart-pole's report, and
writes the pages that apply to any plant:

* the title page: the plant's coordinates, input, target and parameters, the success rule on
  its named coordinates and the common cost's weights;
* the set-up: the scenarios, and what each controller is;
* the verdict table: every (scenario, controller) with its verdict and why, an entry whose
  controller does not apply to the plant shown as ``N/A: not applicable to <plant>: <why>``;
* one page per scenario: each named coordinate's deviation from its target and the input
  against time, every controller in its :func:`reports.figures.style.controller_style`, and
  the metrics per named coordinate (:func:`analysis.evaluation.metrics.coordinate_metrics`);
* the stability margins of every controller that applies to the plant, as the cart-pole's
  report draws them (:func:`reports.pages.margins.margins_summary_page`, and in the full
  report the Bode and Nyquist curves): the loop broken at the plant's input, at the
  line-up's rate, on the plant's linearisation about its target;
* what does not apply: the cart-pole report's other pages, each with one line saying why.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

from analysis.evaluation.coordinates import coordinates_of
from analysis.evaluation.metrics import coordinate_metrics, cost_weights
from analysis.evaluation.verdict import BALANCE_TOLERANCE, BALANCE_WINDOW
from analysis.experiments import lineup
from analysis.experiments.compare import compare
from analysis.experiments.lineup import (controller_description, controller_setup,
                                         resolve_controllers)
from analysis.scenarios.scenario import Scenario, load_scenarios, mechanism_suite, named_plant
from tqdm import tqdm

from reports.document.layout import (MARGIN, PAGE_SIZE, draw_table, header_depth, page_figure,
                                     table_height, table_pages, text_page)
from reports.document.outline import Section, assemble
from reports.document.writer import write_pdf
from reports.figures.coordinates import plot_coordinates

__all__ = ["build_mechanism_report", "success_rule_on", "NOT_APPLICABLE", "NOT_DRAWN",
           "VERDICT_COLUMNS"]

#: The verdict table's columns (:meth:`analysis.experiments.compare.Comparison.cells`).
VERDICT_COLUMNS = ("scenario", "controller", "success", "cost", "rmse", "settling_time",
                   "tail_abs_theta", "peak_force", "max_abs_x", "solve_time_median", "reason")

#: The cart-pole report's pages that do not apply to another plant, each with why.
NOT_APPLICABLE = (
    ("The paper's reproduction", "the paper's runs are the hand-written cart-pole's (its "
     "preset, dry friction and update scheme); they are reproduced in the cart-pole report"),
    ("MPC against LQR-fc", "LQR-fc, the MPC's fair baseline, compensates the cart-pole's dry "
     "friction, and a mechanism has none"),
    ("Swing-up", "no controller of the line-up swings {plant} up (SwingUp's energy law is "
     "the cart-pole's), so its suite has no swing-up scenario"),
)

#: Analyses that take a mechanism in the API but that this report does not draw yet.
NOT_DRAWN = (
    ("The PID's Routh-Hurwitz region", "the region is the cart-pole's PID loop theta/u in "
     "closed form; {plant}'s margins are drawn from its own loops"),
    ("Robustness (Monte Carlo, regions of attraction) and the push, noise and delay sweeps",
     "analysis.monte_carlo and analysis.region_of_attraction take {plant} (its parameters "
     "by name, a 2-D slice of its states); the report's robustness pages and sweeps run the "
     "cart-pole's fused kernel"),
    ("Design data (gains and closed-loop poles)", "the page is computed on the cart-pole's "
     "linearisation and its PID loop"),
)


def success_rule_on(coords, track: float) -> str:
    """The verdict on a plant's named coordinates in words (for captions).

    Parameters
    ----------
    coords : analysis.evaluation.coordinates.Coordinates
    track : float
        The scenario's track half-length (m; ``inf``: unlimited).

    Returns
    -------
    str
    """
    last = "second" if BALANCE_WINDOW == 1.0 else f"{BALANCE_WINDOW:g} s"
    angles = ", ".join(f"|{coords.label(a)}|" for a in coords.angles)
    text = f"Success: no divergence, {angles} < {BALANCE_TOLERANCE:g} rad over the last {last}"
    if coords.positions and track != math.inf:
        text += (f", {', '.join(f'|{p}|' for p in coords.positions)} <= {track:g} m "
                 "throughout")
        if coords.settles:
            text += f", {coords.actuated} settled (mean speed < 0.01 m/s over the last {last})"
    return text + "."


def _title_page(plant, coords, scenarios, names, quick):
    title = f"Title: controller comparison on {plant.name}"
    sub = (f"{len(names)} controllers on {len(scenarios)} scenarios of the mechanism "
           f"{plant.name}, derived from its Lagrangian"
           + (" -- QUICK CHECK (fewer scenarios, shorter runs, fewer controllers)"
              if quick else "") + ".")
    fig = page_figure(title, sub)
    W, H = PAGE_SIZE
    y = H - header_depth(title, sub) - 0.15
    q, r = cost_weights(coords, plant.force_limit)
    rows = [("states", ", ".join(coords.state_names)),
            ("angles", ", ".join(coords.angles) or "-"),
            ("positions", ", ".join(coords.positions) or "-"),
            ("input", f"{plant.input_name} on {plant.actuated}, " + (
                f"|{plant.input_name}| <= {plant.force_limit:g}"
                if math.isfinite(plant.force_limit) else "no limit")),
            ("target", ", ".join(f"{n} = {v:.4g}" for n, v in
                                 zip(coords.state_names, coords.target))),
            ("parameters", ", ".join(f"{k} = {v:g}" for k, v in plant.params.items())),
            ("success", success_rule_on(coords, 5.0) + " (the track as each scenario sets)"),
            ("cost", f"J = integral of e'Qe + R {plant.input_name}^2 dt on the deviation e "
                     f"from the target (angles wrapped), Q = diag("
                     f"{', '.join(f'{v:g}' for v in q)}), R = {r:.4g}"),
            ("mode", "quick check" if quick else "full report")]
    draw_table(fig, ("item", "value"), rows, y)
    return [fig]


def _overview(scenarios):
    rows = []
    for sc in scenarios:
        pushes = "; ".join(f"{d.kind} {d.magnitude:g} at {d.time:g} s"
                           for d in sc.disturbances) or "-"
        params = ", ".join(f"{k}={v:g}" for k, v in sc.params.items()) or "-"
        model = ", ".join(f"{k}={v:g}" for k, v in sc.model_params.items()) or "-"
        rows.append((sc.name, params, model, ", ".join(f"{v:.4g}" for v in sc.initial_state()),
                     f"{sc.t_final:g}", "-" if sc.controller_dt is None
                     else f"{sc.controller_dt:g}", sc.integrator,
                     "full state" if sc.sensor is None else sc.sensor.name,
                     ", ".join(f"{v:g}" for v in sc.noise_std) if any(sc.noise_std) else "-",
                     pushes, f"{sc.track:g}"))
    header = ("scenario", "plant params", "design model", "s0", "t s", "Ts s", "integrator",
              "sensor", "noise std", "disturbances", "track m")
    return header, rows


def _setup_pages(cmp, scenarios, factories, plant):
    header, rows = _overview(scenarios)
    pages = table_pages(rows, header, title="Set-up: the scenarios",
                        note=f"s0 in the order {', '.join(plant.state_names)}; Ts = "
                             "controller sample time")
    setups = {st.controller: st for st in controller_setup(cmp)}
    legend = []
    for n, f in factories.items():
        st = setups.get(n)
        ran = st is not None and st.rate_hz
        # what it was fed on this plant, by its state names (the description is the
        # line-up's, written for the cart-pole)
        here = (f" On {plant.name} it measures {st.measures}, at {st.rate}, estimator "
                f"{st.estimator}." if ran else f" It does not apply to {plant.name}.")
        legend.append(f"{n}: {controller_description(n, f).rstrip('.')}.{here}")
    return pages + text_page("Set-up: the controllers", legend)


def _scenario_pages(cmp, scenario, coords, plant):
    title = f"Scenario: {scenario.name}"
    sub = success_rule_on(coords, scenario.track) + " " + " ".join(scenario.description.split())
    rows = cmp.rows_for(scenario.name)
    runs = [(r.label, cmp.trajectories.get((scenario.name, r.controller))) for r in rows]
    runs = [(label, tr) for label, tr in runs if tr is not None]
    fig = page_figure(title, sub)
    W, H = PAGE_SIZE
    top = H - header_depth(title, sub) - 0.1
    header = ("controller", "run", "coordinate", "RMS", "IAE", "max |e|", "last-s max |e|",
              "end e")
    table = []
    for label, tr in runs:
        if tr.n_steps == 0:
            continue
        run = "completed" if tr.completed else f"stopped at {tr.t[-1]:.4g} s"
        for m in coordinate_metrics(tr, coords):
            unit = "rad" if m.kind == "angle" else "m"
            table.append((label, run, f"{coords.label(m.name)} ({unit})", f"{m.rms:.4g}",
                          f"{m.iae:.4g}", f"{m.max_abs:.4g}", f"{m.tail_max_abs:.4g}",
                          f"{m.final:.3g}"))
    not_run = [r for r in rows if cmp.trajectories.get((scenario.name, r.controller)) is None]
    table_h = table_height(header, table) if table else 0.0
    plot_h = max(3.0, top - MARGIN - table_h - 0.9) if runs else 0.0
    if not runs:
        top -= 0.2
        fig.text(MARGIN / W, top / H, f"No run: no controller of this comparison applies to "
                 f"{plant.name} on this scenario (the verdict table and the last page say why "
                 "for each).", fontsize=9, va="top")
        top -= 0.3
    if runs:
        plot_coordinates(_Region(fig, (MARGIN / W, (top - plot_h) / H,
                                       1 - 2 * MARGIN / W, plot_h / H)),
                         [tr for _, tr in runs], [lab for lab, _ in runs], coords,
                         plant.input_name)
    y = top - plot_h - (0.55 if runs else 0.0)
    pages = [fig]
    if table:
        drawn = draw_table(fig, header, table, y, fontsize=7) if y - table_h > MARGIN else 0
        if drawn < len(table):
            pages += table_pages(table[drawn:], header, title=f"{title}: metrics per named "
                                 "coordinate", fontsize=7)
        y -= table_h + 0.15
    if not_run and y > MARGIN + 0.3:
        fig.text(MARGIN / W, y / H, "Not plotted (no run): " + ", ".join(
            r.label for r in not_run), fontsize=7.5, va="top", wrap=True)
    return pages


class _Region:
    """A rectangle of a page figure that :func:`plot_coordinates` draws its axes into
    (``subplots`` like a Figure's)."""

    def __init__(self, fig, rect):
        self.fig, self.rect = fig, rect

    def subplots(self, nrows, ncols, sharex=False, squeeze=True):
        import numpy as np

        x0, y0, w, h = self.rect
        gap = 0.012
        each = (h - gap * (nrows - 1)) / nrows
        axes = []
        for i in range(nrows):
            bottom = y0 + h - (i + 1) * each - i * gap
            ax = self.fig.add_axes((x0 + 0.06, bottom, w - 0.06, each),
                                   sharex=axes[0] if (sharex and axes) else None)
            if i < nrows - 1:
                ax.tick_params(labelbottom=False)
            axes.append(ax)
        return np.array(axes, dtype=object).reshape(nrows, ncols)


def _margin_pages(plant, factories, cmp, quick):
    """The margins of the controllers that apply to ``plant`` (a row of ``cmp`` ran), read
    as the cart-pole's report reads them (:func:`reports.pages.comparison.margins_of`)."""
    from reports.pages.comparison import margins_of
    from reports.pages.margins import MARGINS_NOTE, margin_appendix_pages, margins_summary_page

    ran = {r.controller for r in cmp.rows if r.applicable}
    named = margins_of(plant, {n: f for n, f in factories.items() if n in ran})
    if not named:
        return text_page("Stability margins", [f"No controller of this comparison applies "
                                               f"to {plant.name}: no loop to analyse."])
    return [margins_summary_page(named, f"Margins on {plant.name}, |S|, |T| and internal "
                                        "stability", MARGINS_NOTE)] + (
        [] if quick else margin_appendix_pages(named))


def _not_applicable_pages(plant, cmp):
    lines = [f"{what}: not applicable to {plant.name}: {why.format(plant=plant.name)}."
             for what, why in NOT_APPLICABLE]
    lines += ["", "Not drawn in this report yet (the analysis itself takes the mechanism):"]
    lines += [f"{what}: {why.format(plant=plant.name)}." for what, why in NOT_DRAWN]
    na = {}
    for r in cmp.rows:
        if not r.applicable:
            na.setdefault(r.controller, r.reason)
    if na:
        lines += ["", "Controllers that do not apply here (each with the reason of the first "
                      "scenario it was refused on):"]
        lines += [f"{name}: {reason}" for name, reason in na.items()]
    return text_page(f"What does not apply to {plant.name}", lines)


def build_mechanism_report(out, plant: str, *, scenarios=None, quick: bool = False,
                           controllers=None, progress: bool = True, executor=None):
    """Run the line-up on a mechanism's scenarios and write its PDF report (atomically).

    Parameters
    ----------
    out : str or Path
        The PDF to write.
    plant : str or plant
        A library mechanism (``"double_cart_pole"``, ...), a user's ``"module:function"``
        (:func:`analysis.scenarios.scenario.named_plant`) or a plant object (the scenarios'
        ``mechanism``).
    scenarios : str, Path, sequence of Scenario or None
        Scenarios on that plant; default :func:`analysis.scenarios.scenario.mechanism_suite`.
    quick : bool
        The first three scenarios cut to 5 s and the line-up's quick set
        (:func:`reports.pages.comparison.quick_scenarios`).
    controllers : mapping, sequence of str or None
        As :func:`analysis.experiments.lineup.resolve_controllers` takes them; default the
        line-up (or its quick set) without the tuned entries (their gains are tuned on the
        paper's cart-pole) and the installed plugins.
    progress : bool
        A tqdm bar over the runs.
    executor : object or None
        Where the runs go (:func:`analysis.experiments.compare.compare`).

    Returns
    -------
    reports.pages.comparison.ReportResult

    Raises
    ------
    ValueError
        For an unknown plant, or a scenario that is not on it (naming it), before any run.
    """
    from reports.pages.comparison import ReportResult, quick_scenarios, _page_title

    mech = named_plant(plant)
    coords = coordinates_of(mech)
    if scenarios is None:
        scenarios = mechanism_suite(plant)
    elif isinstance(scenarios, (str, Path)):
        scenarios = load_scenarios(scenarios)
    scenarios = tuple(scenarios)
    for sc in scenarios:
        if not isinstance(sc, Scenario) or not (sc.mechanism is plant or (
                isinstance(plant, str) and sc.mechanism == plant)):
            raise ValueError(f"scenarios: {getattr(sc, 'name', sc)!r} is not a scenario on "
                             f"{plant!r} (its plant: {getattr(sc, 'mechanism', None)!r})")
    if quick:
        scenarios = quick_scenarios(scenarios)
    factories = resolve_controllers(controllers, None, quick=quick, best_pid=False)
    timings = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(scenarios) * len(factories), desc="report", unit="run",
               disable=not progress)
    try:
        cmp = compare(factories, scenarios, progress=bar, executor=executor,
                      only=lineup.only_on(factories))
    finally:
        bar.close()
    timings.append(("simulations (compare)", time.perf_counter() - t0))
    t0 = time.perf_counter()
    titles, cells = cmp.cells(VERDICT_COLUMNS)
    ok = VERDICT_COLUMNS.index("success")
    for row, line in zip(cmp.rows, cells):
        if row.seeds:                   # a noise scenario: every seed's verdict counts
            line[ok] = f"{line[ok]} ({row.seed_successes}/{row.seeds} seeds)"
    if coords.actuated in mech.angles:  # a torque on a joint, not a force on a cart
        titles[VERDICT_COLUMNS.index("peak_force")] = "peak|u| N m"
    verdicts = table_pages(cells, titles, title=f"Verdicts on {mech.name}",
                           note=success_rule_on(coords, 5.0) + " ok: the verdict of the run "
                           "shown (with noise: its first seed, then how many of the seeds "
                           "succeed); RMSE, settle and last-s "
                           "max|th| are those of the largest angle deviation from the target; "
                           "max|x| of the positions; solve med ms the median of a solver's "
                           "reported time per call; N/A: the controller does not apply.",
                           fontsize=7)
    scen = [(sc.name, _scenario_pages(cmp, sc, coords, mech)) for sc in scenarios]
    timings.append(("verdict and scenario pages", time.perf_counter() - t0))
    t0 = time.perf_counter()
    margin_pages = _margin_pages(mech, factories, cmp, quick)
    timings.append(("stability margins", time.perf_counter() - t0))
    t0 = time.perf_counter()
    sections = [
        Section("Set-up: controllers and scenarios", _setup_pages(cmp, scenarios, factories,
                                                                  mech)),
        Section("Verdicts", verdicts),
        Section.of_groups("Scenarios", scen),
        Section("Stability margins", margin_pages),
        Section("What does not apply", _not_applicable_pages(mech, cmp)),
    ]
    doc = assemble(_title_page(mech, coords, scenarios, list(factories), quick), sections)
    timings.append(("assembly", time.perf_counter() - t0))
    t0 = time.perf_counter()
    path = write_pdf(out, doc.pages, {"Title": f"controller comparison on {mech.name}",
                                      "Creator": "cartpole report"},
                     page_size=PAGE_SIZE, bookmarks=doc.bookmarks, links=doc.links)
    timings.append(("render and write PDF", time.perf_counter() - t0))
    return ReportResult(path=path, pages=tuple(_page_title(f) for f in doc.pages),
                        timings=tuple(timings), comparison=cmp, main_pages=doc.main_pages,
                        sections=doc.titles)
