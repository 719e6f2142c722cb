"""The report's summary pages: the answer, the results matrix, the findings that matter most,
the graded verdict figure and the design data of every controller.

* :func:`answer_pages` and :func:`matrix_pages`: the main part's answer (a recommendation and
  the caveats that change it) and its one results matrix.
* :func:`key_findings`: the three findings that matter most (the appendix's findings open
  with them).
* :func:`graded_figure`: the two inputs of the verdict per run, the last second's
  ``max |theta|`` against the tolerance and ``max |x|`` against the scenario's track, so a
  reader sees how near the line each run is.
* :func:`design_pages`: what each controller measures and knows, its weights and gains and
  its closed-loop poles (cart modes included), the MPC's horizon and terminal cost, the
  swing-up's gains.
"""
from __future__ import annotations

import math

import numpy as np

from analysis.evaluation.metrics import describe_cost
from analysis.evaluation.verdict import BALANCE_TOLERANCE, DEFAULT_TRACK, describe

from reports.document.layout import MARGIN, PAGE_SIZE, page_figure, table_pages

__all__ = ["key_findings", "graded_figure", "design_pages", "design_rows", "actuator_text"]


def key_findings(cmp) -> list:
    """The three findings that matter most, generated from the comparison's numbers: the
    scores (every controller on the same counted scenarios, :meth:`Comparison.score`), the
    controllers that balance the rod but not the cart (scenarios with a track only), and the
    best successful run per scenario on its criterion, ties within the band called ties.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    """
    from analysis.experiments.compare import TIE_BAND

    out = []
    n = len(cmp.counted_scenarios())
    scores = [cmp.score(c) for c in cmp.controllers]
    scores.sort(key=lambda s: (-s.successes, cmp.controllers.index(s.controller)))
    out.append(f"1. Successes over the same {n} counted scenarios (" + describe()
               + "; a run that repeats another controller's counts for each; N/A counts as "
               "neither): " + ", ".join(f"{s.controller} {s.text()}" for s in scores) + ".")
    rod_only = {}
    for r in cmp.counted():
        sc = cmp.scenario(r.scenario)
        if math.isnan(r.tail_abs_theta) or not math.isfinite(sc.track):
            continue            # a scenario without a track judges the rod only
        if r.tail_abs_theta < BALANCE_TOLERANCE and r.max_abs_x > sc.track:
            rod_only.setdefault(r.controller, []).append(r)
    if rod_only:
        worst = sorted(rod_only.items(), key=lambda kv: -len(kv[1]))
        out.append("2. Balancing the rod is not balancing the cart-pole: " + "; ".join(
            f"{name} balances the rod but its cart leaves the track in {len(rs)} of the "
            f"scenarios with a track (up to {max(r.max_abs_x for r in rs):.3g} m)"
            for name, rs in worst[:4]) + ".")
    else:
        out.append("2. Every run that balances the rod also keeps the cart on its track.")
    wins, ties = {}, []
    for name in cmp.counted_scenarios():
        b = cmp.best(name)
        if b.tie:
            ties.append(f"{name} ({', '.join(b.winners)})")
        elif b.winners:
            wins.setdefault(b.winners[0], []).append(name)
    fair = _fair_pair(cmp, "MPC", "LQR-fc")
    out.append("3. Best successful run per scenario (lowest common cost " + describe_cost()
               + "; a swing-up: the shortest time to balance), outside a "
               f"{100 * TIE_BAND:g} % tie band: "
               + ("; ".join(f"{name} in {len(s)} ({', '.join(s)})" for name, s in
                            sorted(wins.items(), key=lambda kv: -len(kv[1]))) or "none")
               + (f"; ties in {'; '.join(ties)}" if ties else "") + "." + fair)
    return out


def _fair_pair(cmp, a, b) -> str:
    """A sentence comparing ``a`` with its fair baseline ``b`` where both succeed, ties
    within the band called ties."""
    from analysis.experiments.compare import TIE_BAND

    if a not in cmp.controllers or b not in cmp.controllers:
        return ""
    both = []
    for name in cmp.counted_scenarios():
        rows = {r.controller: r for r in cmp.rows_for(name) if r.applicable}
        if a in rows and b in rows and rows[a].success and rows[b].success:
            both.append((rows[a].cost, rows[b].cost))
    if not both:
        return ""
    tie = sum(abs(ja - jb) <= TIE_BAND * min(ja, jb) for ja, jb in both)
    lower = sum(ja < jb and abs(ja - jb) > TIE_BAND * min(ja, jb) for ja, jb in both)
    return (f" The MPC (friction inversion built in) against its fair baseline LQR-fc, in the "
            f"{len(both)} counted scenarios where both succeed: lower cost in {lower}, a tie "
            f"(within {100 * TIE_BAND:g} %) in {tie}, higher in {len(both) - lower - tie}.")


def graded_figure(cmp):
    """The graded verdict of every run: the last second's ``max |theta|`` over the tolerance
    (x axis) against ``max |x|`` over the scenario's track (y axis), both on log scales; a
    run succeeds inside the lower-left box (paper, on an unlimited track, is drawn against
    the default track, with open markers).

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=PAGE_SIZE)
    fig.suptitle("Verdict: how near the line each run is\n(last-second max |theta| / "
                 f"{BALANCE_TOLERANCE:g} rad against max |x| / track; success inside the "
                 "shaded box)", fontsize=9)
    ax = fig.add_axes((0.12, 0.36, 0.80, 0.54))
    h1, h2 = _draw_graded(ax, cmp)
    fig.legend(handles=h1, loc="upper left", bbox_to_anchor=(0.08, 0.30), ncol=3,
               fontsize=7, frameon=False, title="controller (colour)", title_fontsize=7)
    fig.legend(handles=h2, loc="upper right", bbox_to_anchor=(0.95, 0.30), ncol=2,
               fontsize=7, frameon=False, title="scenario (marker)", title_fontsize=7)
    return fig


def _draw_graded(ax, cmp):
    """Draw the graded verdict of every counted run on ``ax`` (see :func:`graded_figure`);
    return the legend handles ``(controllers, scenarios)``."""
    from reports.figures.style import controller_style

    names = list(cmp.controllers)
    colours = [controller_style(n)["color"] for n in names]
    markers = "osD^v<>phX*Pd"
    scen = [s.name for s in cmp.scenarios]
    lo = 1e-3
    # one collection per scenario (a marker each), its runs coloured by controller: a
    # hundred one-point collections draw ten times slower than the same points in a few
    groups = {}
    for r in cmp.rows:
        if r.same_as or not r.applicable or math.isnan(r.tail_abs_theta):
            continue
        sc = cmp.scenarios[scen.index(r.scenario)]
        track = sc.track if math.isfinite(sc.track) else DEFAULT_TRACK
        gx = max(r.tail_abs_theta / BALANCE_TOLERANCE, lo)
        gy = max(r.max_abs_x / track, lo)
        k = names.index(r.controller)
        g = groups.setdefault(scen.index(r.scenario), ([], [], [], []))
        g[0].append(gx)
        g[1].append(gy)
        g[2].append((0.0, 0.0, 0.0, 0.0) if not math.isfinite(sc.track) else colours[k])
        g[3].append(colours[k])
    for i, (gx, gy, faces, edges) in groups.items():
        ax.scatter(gx, gy, s=22, marker=markers[i % len(markers)], facecolors=faces,
                   edgecolors=edges, linewidths=0.9)
    ax.set_xscale("log")
    ax.set_yscale("log")
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    x0, x1, y0, y1 = min(x0, 0.5), max(x1, 2.0), min(y0, 0.5), max(y1, 2.0)
    ax.fill_between([x0, 1.0], y0, 1.0, color="0.85", zorder=0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("last-second max |theta| / tolerance", fontsize=8)
    ax.set_ylabel("max |x| / track half-length", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", lw=0.3)
    from matplotlib.lines import Line2D

    h1 = [Line2D([], [], ls="", marker="o", color=colours[k], label=n)
          for k, n in enumerate(names)]
    h2 = [Line2D([], [], ls="", marker=markers[i % len(markers)], color="0.3", label=s)
          for i, s in enumerate(scen)]
    return h1, h2


def _fmt(values, digits=4) -> str:
    return "[" + ", ".join(f"{v:.{digits}g}" for v in values) + "]"


def _poles(values) -> str:
    vals = sorted(np.asarray(values, dtype=complex), key=lambda z: (z.real, abs(z.imag)))
    out = []
    for z in vals:
        if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
            out.append(f"{z.real:.3g}")
        elif z.imag > 0:
            out.append(f"{z.real:.3g}+-{z.imag:.3g}j")
    return ", ".join(out)


def _pid_poles(plant, gains) -> np.ndarray:
    """Closed-loop poles of the PID on theta with the linearised plant, the cart's two modes
    and the integrator included: ``u = Kp theta + Ki z + Kd theta_dot``, ``z' = theta``."""
    from plant.linearization import jacobians

    A, B = jacobians(plant)
    kp, ki, kd = gains
    acl = np.zeros((5, 5))
    acl[:4, :4] = A + B.reshape(4, 1) @ np.array([[0.0, 0.0, kp, kd]])
    acl[:4, 4] = B.ravel() * ki
    acl[4, 2] = 1.0
    return np.linalg.eigvals(acl if ki != 0.0 else acl[:4, :4])


def _lqr_poles(plant, K) -> np.ndarray:
    from plant.linearization import jacobians

    A, B = jacobians(plant)
    return np.linalg.eigvals(A - B.reshape(4, 1) @ np.asarray(K).reshape(1, 4))


def actuator_text(limit: float, plant_limit: float) -> str:
    """A controller's force bound in words, against the plant's (the actuator every
    controller of the comparison drives): ``"|u| <= 500 N"`` when it is the plant's, ``"|u|
    unbounded (the plant has no force limit)"`` when neither has one, and a bound of its own
    named as tighter (or looser) than the plant's.

    Parameters
    ----------
    limit : float
        The controller's bound (N), > 0, ``inf`` for none.
    plant_limit : float
        The plant's ``force_limit`` (N), > 0, ``inf`` for none.

    Returns
    -------
    str

    Examples
    --------
    >>> actuator_text(500.0, 500.0)
    '|u| <= 500 N'
    >>> actuator_text(6.86, float("inf"))
    "|u| <= 6.86 N, tighter than the plant's (none)"
    """
    def bound(v):
        return "none" if v == math.inf else f"{v:g} N"

    for name, v in (("limit", limit), ("plant_limit", plant_limit)):
        if not (isinstance(v, (int, float)) and v > 0):
            raise ValueError(f"{name} must be > 0 (N; inf for none), got {v!r}")
    if limit == plant_limit:
        return ("|u| unbounded (the plant has no force limit)" if limit == math.inf
                else f"|u| <= {limit:g} N")
    if limit == math.inf:
        return f"|u| unbounded in its plan, the plant clips at {plant_limit:g} N"
    side = "tighter" if limit < plant_limit else "looser"
    return f"|u| <= {limit:g} N, {side} than the plant's ({bound(plant_limit)})"


def design_rows(plant, factories) -> list:
    """One row per controller: name, what it reads, its design data, its gains and its
    closed-loop poles on the linearised plant (continuous time; the cart modes included).

    Parameters
    ----------
    plant : CartPole
        The plant the controllers are designed on (the paper's in the report).
    factories : mapping
        Name -> factory ``factory(plant) -> Controller``.

    Returns
    -------
    list of tuple of str
        ``(name, reads, design, gains, poles)``; a factory that raises is a row saying so.
    """
    rows = []
    lim = plant.force_limit
    for name, fac in factories.items():
        try:
            ctrl = fac(plant)
        except Exception as exc:             # its scenario rows say the same
            rows.append((name, "-", f"design failed: {type(exc).__name__}", "-", "-"))
            continue
        reads = ", ".join(getattr(ctrl, "reads", ("x", "x_dot", "theta", "theta_dot")))
        kind = type(ctrl).__name__
        if kind == "PID":
            g = (ctrl.kp, ctrl.ki, ctrl.kd)
            rows.append((name, reads, "PID on theta, error = theta, dt 1 ms",
                         f"Kp, Ki, Kd = {_fmt(g)}", _poles(_pid_poles(plant, g))))
        elif kind == "LQR":
            fc = " + friction compensation" if ctrl.friction_compensation else ""
            rows.append((name, reads, f"Q = diag{_fmt(np.diag(ctrl.Q))}, R = "
                         f"{float(np.asarray(ctrl.R).ravel()[0]):.4g}{fc}; "
                         f"{actuator_text(ctrl.force_limit, lim)}",
                         f"K = {_fmt(np.ravel(ctrl.K))}",
                         _poles(ctrl.closed_loop_poles)))
        elif kind == "MPC":
            track = "" if ctrl.x_max is None else f", |x| <= {ctrl.x_max:g} m"
            rows.append((name, reads, f"horizon {ctrl.horizon} x {ctrl.dt:g} s = "
                         f"{ctrl.horizon * ctrl.dt:g} s ahead; Q = diag{_fmt(np.diag(ctrl.Q))}, "
                         f"R = {float(np.asarray(ctrl.R).ravel()[0]):.4g}; terminal cost "
                         f"x'Px, P the discrete Riccati solution (diag {_fmt(np.diag(ctrl.P), 3)})"
                         f"; {actuator_text(ctrl.force_limit, lim)}{track}; dead zone "
                         "inverted",
                         f"terminal/fallback K = {_fmt(np.ravel(ctrl.K))}",
                         "discrete LQR of the same Q, R: " + _poles(np.log(np.linalg.eigvals(
                             _zoh_acl(plant, ctrl))) / ctrl.dt)))
        elif kind == "SwingUp":
            lqr = ctrl.lqr
            rows.append((name, reads, f"energy gain {ctrl._ke:g}, pump acceleration <= "
                         f"{ctrl._a_max:.3g} m/s^2, cart PD {ctrl._w:g} rad/s (zeta "
                         f"{ctrl._zeta:g}); catch below {ctrl.catch_angle:g} rad, release above "
                         f"{ctrl.release_angle:g} rad; {actuator_text(ctrl.force_limit, lim)}",
                         f"balancing LQR-fc K = {_fmt(np.ravel(lqr.K))}",
                         _poles(lqr.closed_loop_poles)))
        else:
            rows.append((name, reads, repr(ctrl), "-", "-"))
    return rows


def _zoh_acl(plant, mpc) -> np.ndarray:
    """The discrete closed loop ``Ad - Bd K`` of the MPC's terminal LQR (ZOH at its dt)."""
    from scipy.linalg import expm

    from plant.linearization import jacobians

    A, B = jacobians(plant)
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4] = B.ravel()
    E = expm(M * mpc.dt)
    Ad, Bd = E[:4, :4], E[:4, 4:5]
    return Ad - Bd @ np.asarray(mpc.K).reshape(1, 4)


def design_pages(plant, factories, descriptions=None, note: str = "") -> list:
    """The design data pages: :func:`design_rows` as a table, then what each controller
    knows (its line-up description).

    Parameters
    ----------
    plant : CartPole
    factories : mapping
        Name -> factory.
    descriptions : mapping or None
        Name -> what it stands for (:data:`analysis.experiments.lineup.CONTROLLER_DESCRIPTIONS`).
    note : str
        Appended to the table's note (where a design's numbers came from).

    Returns
    -------
    list of Figure
    """
    import textwrap

    from reports.document.layout import header_depth, table_height, text_page

    rows = design_rows(plant, factories)
    header = ("controller", "reads", "design", "gains", "closed-loop poles (1/s)")
    title = "Design data of the controllers"
    base = (f"designed on the {plant.params.name} plant; poles of the linearised closed "
            "loop, cart modes included (a PID leaves the cart's two modes at 0); the MPC's as "
            "s = ln(z)/dt")
    full = base + (f"; {note}" if note else "")
    pages = table_pages(rows, header, title=title, note=full, fontsize=7)
    # a longer note pushes the table down by its extra lines
    deeper = header_depth(title, full) - header_depth(title, base)
    if not descriptions:
        return pages
    paragraphs = [f"{n}: {descriptions.get(n, n)}" for n in factories]
    W, H = PAGE_SIZE
    size = 8.0
    lines = [ln for p in paragraphs
             for ln in textwrap.wrap(p, int((W - 2 * MARGIN) / (0.58 * size / 72))) + [""]]
    line_in = 1.4 * size / 72
    # under the table when it is on one page and the text fits below it, else a page of its own
    y = H - MARGIN - 0.65 - table_height(header, rows, fontsize=7) - 0.5 - deeper
    if len(pages) == 1 and y - 0.35 - len(lines) * line_in >= MARGIN + 0.3:
        fig = pages[0]
        fig.text(MARGIN / W, y / H, "What each controller knows", fontsize=9.5,
                 weight="bold", va="top")
        y -= 0.35
        for ln in lines:
            fig.text(MARGIN / W, y / H, ln, fontsize=size, va="top")
            y -= line_in
        return pages
    # a page of its own: a short text in a larger type rather than a page two-thirds blank
    short = len(lines) * line_in < 0.5 * (H - 2 * MARGIN - 0.5)
    return pages + text_page("Design data: what each controller knows", paragraphs,
                             fontsize=11.0 if short else 9.0)


def _swingup_mpc(cmp) -> list:
    """What the comparison says about the MPC on a swing-up (its default horizon, and the
    documented swing-up settings when they ran)."""
    out = []
    for sc in cmp.scenarios:
        if abs(sc.initial_state()[2]) <= math.pi / 2:
            continue
        rows = {r.controller: r for r in cmp.rows_for(sc.name)}
        if "MPC" in rows and not rows["MPC"].success:
            out.append(f"Scenario {sc.name}: the MPC with its default 1 s horizon does not "
                       f"swing the rod up (last-second max |theta| "
                       f"{rows['MPC'].tail_abs_theta:.3g} rad).")
        if "MPC-swingup" in rows:
            r = rows["MPC-swingup"]
            out.append(f"Scenario {sc.name}: MPC-swingup (the documented 3 s horizon) "
                       + (f"balances after {r.settling_time:.3g} s, max |x| "
                          f"{r.max_abs_x:.3g} m" if r.success else f"fails ({_kind(r.reason)})")
                       + ".")
        elif "MPC" in rows:
            out.append("The MPC's documented swing-up settings run as MPC-swingup when named "
                       "(cartpole compare --controllers MPC-swingup --only swing-up); they are "
                       "left out of the default set because the first samples from hanging "
                       "need IPOPT solves of minutes.")
    return out


def _kind(reason: str) -> str:
    parts = []
    for piece in reason.split("; "):
        if "limit cycle of" in piece:
            parts.append("limit cycle of " + piece.split("limit cycle of", 1)[1]
                         .split(" (")[0].strip())
            continue
        parts.append(piece.split(":")[0] if ":" in piece else piece)
    return ", ".join(parts)


# ---------------------------------------------------------------------------------------------
# the answer pages: the recommendation, and one results matrix
# ---------------------------------------------------------------------------------------------
#: Short failure codes of the results matrix, by the verdict's reason, in the order the
#: matrix names the first: the run diverged, the rod cycles, is not balanced, the cart left
#: the track, the cart has not settled.
FAILURE_CODES = (("limit cycle", "cyc"), ("not balanced", "bal"), ("left the track", "track"),
                 ("cart not settled", "drift"))


def failure_code(reason: str) -> str:
    """The matrix's short code of a failed verdict: ``div`` (diverged or the run failed),
    else ``cyc`` (a limit cycle), ``bal`` (not balanced), ``track`` (left the track) or
    ``drift`` (the cart not settled), the first that applies, followed by ``+`` when other
    tests fail too.

    Parameters
    ----------
    reason : str
        :attr:`analysis.experiments.compare.Row.reason`.

    Examples
    --------
    >>> failure_code("cart not settled: it moves at 0.02 m/s; left the track: max |x| = 6 m")
    'track+'
    >>> failure_code("not balanced: limit cycle of 0.03 rad from the friction dead zone")
    'cyc'
    """
    pieces = reason.split("; ")
    codes = set()
    for piece in pieces:
        codes.add(next((c for key, c in FAILURE_CODES if key in piece), "div"))
    order = ["div"] + [c for _, c in FAILURE_CODES]
    first = next(c for c in order if c in codes)
    return first + ("+" if len(codes) > 1 else "")


def _fmt_value(v: float) -> str:
    return (f"{v:.2f}" if v < 1 else f"{v:.1f}" if v < 10 else f"{v:.0f}" if v < 1e3
            else f"{v / 1e3:.0f}k" if v < 1e6 else f"{v / 1e6:.0f}M" if v < 1e9
            else f"{v:.0e}")


def matrix_cell(cmp, row, best=None) -> tuple:
    """``(text, shade)`` of one run in the results matrix.

    The text: ``Y`` and the scenario's criterion value (the cost J, or the time to balance
    for a swing-up) or ``N`` and :func:`failure_code`; ``N/A`` for a run that cannot be made.
    Marks: ``*`` best outside the tie band, ``=`` tied for best, ``edge`` marginal (within
    :data:`analysis.evaluation.verdict.MARGINAL_FRACTION` of a limit), ``k/5`` the seeds that succeed
    in a scenario with noise (a verdict that flips with the seed when ``0 < k < 5``). The
    shade: the
    smallest share of a limit to spare (:func:`analysis.evaluation.verdict.margins`): ``+1`` far inside,
    ``0`` on a limit, negative beyond; NaN for N/A or a run that did not complete.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    row : analysis.experiments.compare.Row
    best : analysis.experiments.compare.Best or None
        The scenario's best (default: computed).

    Returns
    -------
    tuple of (str, float)
    """
    from analysis.experiments.compare import winner_criterion

    if not row.applicable:
        return "N/A", math.nan
    best = cmp.best(row.scenario) if best is None else best
    tests = cmp.margins(row)
    spare = min((m.relative for m in tests), default=math.nan)
    if not row.success:
        failed = [m.relative for m in tests if not m.passed]
        spare = min(failed, default=math.nan)
    if row.success:
        crit = winner_criterion(cmp.scenario(row.scenario))
        v = getattr(row, crit)
        text = "Y " + (_fmt_value(v) if math.isfinite(v) else "-")
        if crit == "settling_time" and math.isfinite(v):
            text += " s"
        if row.controller in best.winners:
            text += "=" if best.tie else "*"
    else:
        text = "N " + failure_code(row.reason)
    marks = []
    if cmp.is_marginal(row):
        marks.append("edge")
    if row.seeds:
        marks.append(f"{row.seed_successes}/{row.seeds}")
    if marks:
        text += "\n" + " ".join(marks)
    return text, spare


def _shade(spare: float, success: bool, marginal: bool):
    """The colour of a matrix cell from its share of a limit to spare."""
    if math.isnan(spare):
        return (0.88, 0.88, 0.88) if not success else (0.80, 0.92, 0.80)
    if marginal:
        return (1.0, 0.85, 0.45)                      # amber: knife-edge
    if success:
        k = min(max(spare, 0.0), 1.0)                 # paler near the line
        return (1.0 - 0.45 * k, 1.0 - 0.15 * k, 1.0 - 0.45 * k)
    k = min(max(-spare, 0.0), 1.0)                    # redder the further beyond it
    return (1.0, 0.85 - 0.35 * k, 0.85 - 0.35 * k)


def _scenario_label(cmp, name: str) -> str:
    repeats = [b for b, a in cmp.repeated_scenarios().items() if a == name]
    return name + (f" (= {', '.join(repeats)})" if repeats else "")


def matrix_pages(cmp) -> list:
    """One results matrix on one page: a row per counted scenario (repeats collapsed into
    the scenario they repeat, named beside it), a column per controller, each cell
    :func:`matrix_cell` shaded by the margin to the nearest limit, N/A apart from failure,
    marginal and seed-dependent verdicts marked; the scores (one denominator) underneath.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison

    Returns
    -------
    list of Figure
        One page of :data:`reports.document.layout.PAGE_SIZE`.
    """
    import textwrap

    from matplotlib.patches import Rectangle

    from analysis.experiments.compare import CRITERION_WORDS, N_SEEDS, TIE_BAND, winner_criterion
    from analysis.evaluation.verdict import MARGINAL_FRACTION

    from reports.figures.style import controller_style

    names = list(cmp.controllers)
    scen = list(cmp.counted_scenarios())
    W, H = PAGE_SIZE
    title = "Results: every controller on every scenario"
    note = ("Success: " + describe() + " (scenario paper: the rod only). Y = success, with "
            "the scenario's criterion (the common cost J; a swing-up: the time to balance); "
            "N = failure: div diverged, cyc limit cycle, bal not balanced, track left the "
            "track, drift cart not settled (the first that applies; + other tests fail too); "
            "N/A = the run cannot be made (neither); blank = not run.")
    fig = page_figure(title)
    wrap_at = int((W - 2 * MARGIN) / (0.58 * 7.5 / 72))
    y = H - MARGIN - 0.35
    for line in textwrap.wrap(note, wrap_at):       # the whole note, never cut
        fig.text(MARGIN / W, y / H, line, fontsize=7.5, va="top", color="0.25")
        y -= 1.35 * 7.5 / 72
    label_w = 1.75
    top = y - 0.95
    n_r = len(scen) + 1
    col_w = (W - 2 * MARGIN - label_w) / max(len(names), 1)
    fs = 6.0 if col_w >= 0.42 else 5.2
    # a matrix of few scenarios (the quick check) gets taller cells, so the page is used
    row_h = min(0.42 if n_r > 6 else 0.9, (top - MARGIN - 2.6) / n_r)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, W)
    ax.set_ylim(0, H)
    ax.axis("off")
    x0 = MARGIN + label_w
    for j, c in enumerate(names):
        ax.text(x0 + (j + 0.5) * col_w, top + 0.05, c, rotation=60, ha="left", va="bottom",
                fontsize=6.5, color=controller_style(c)["color"], rotation_mode="anchor")
    for i, name in enumerate(scen):
        y = top - (i + 1) * row_h
        best = cmp.best(name)
        crit = winner_criterion(cmp.scenario(name))
        label = textwrap.wrap(_scenario_label(cmp, name), 30)
        ax.text(MARGIN, y + row_h / 2, "\n".join(label[:2]), fontsize=6.5, va="center",
                ha="left")
        by = {r.controller: r for r in cmp.rows_for(name)}
        for j, c in enumerate(names):
            x = x0 + j * col_w
            r = by.get(c)
            if r is None:
                ax.add_patch(Rectangle((x, y), col_w, row_h, fc="white", ec="0.7", lw=0.3))
                continue
            text, spare = matrix_cell(cmp, r, best)
            face = _shade(spare, r.success, cmp.is_marginal(r))
            ax.add_patch(Rectangle((x, y), col_w, row_h, fc=face, ec="0.7", lw=0.3,
                                   hatch="///" if not r.applicable else None))
            ax.text(x + col_w / 2, y + row_h / 2, text, fontsize=fs, ha="center",
                    va="center", linespacing=1.1)
        if crit != "cost":
            ax.text(MARGIN, y + 0.02, f"  by {CRITERION_WORDS[crit]}", fontsize=5.5,
                    va="bottom", ha="left", color="0.35")
    y = top - n_r * row_h
    ax.text(MARGIN, y + row_h / 2, "score (successes / judged)", fontsize=6.5, va="center",
            weight="bold")
    for j, c in enumerate(names):
        s = cmp.score(c)
        text = s.text().replace(", ", "\n", 1)
        ax.text(x0 + (j + 0.5) * col_w, y + row_h / 2, text, fontsize=fs, ha="center",
                va="center", weight="bold", linespacing=1.1)
    repeats = cmp.repeated_scenarios()
    legend = [
        f"Scores: every controller on the same {len(scen)} counted scenarios; a run that "
        "repeats another controller's counts for each of them; N/A counts as neither.",
        ("Repeated scenarios counted once: " + "; ".join(
            f"{b} repeats {a} (the same runs and verdicts for every controller)"
            for b, a in repeats.items()) + ".") if repeats else
        "No scenario repeats another's runs.",
        f"* best on the scenario's criterion by more than the tie band ({100 * TIE_BAND:g} %"
        f" of the best value); = tied for best within it. edge: marginal, within "
        f"{100 * MARGINAL_FRACTION:g} % of a limit (amber). k/{N_SEEDS}: seeds of "
        f"{N_SEEDS} that succeed in a scenario with noise (the shown run is the scenario's "
        "own seed). Shade: green, paler the nearer the nearest limit; red, deeper the "
        "further beyond it; grey: no graded value (diverged); hatched: N/A.",
    ]
    y -= 0.25
    wrap_at = int((W - 2 * MARGIN) / (0.58 * 7 / 72))
    for para in legend + [weighting_sentence(cmp)]:
        for line in textwrap.wrap(para, wrap_at):
            fig.text(MARGIN / W, y / H, line, fontsize=7, va="top")
            y -= 1.4 * 7 / 72
        y -= 0.05
    return [fig]


def weighting_sentence(cmp) -> str:
    """Whether the ranking and the scenarios' winners hold under the other weightings of
    :data:`analysis.evaluation.metrics.WEIGHTINGS` (cart x10, force x10), in one sentence from the
    numbers.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    """
    from analysis.evaluation.metrics import WEIGHTINGS

    base = [c for c, _, _ in cmp.ranking("common")]
    parts = []
    for w in WEIGHTINGS:
        if w == "common":
            continue
        order = [c for c, _, _ in cmp.ranking(w)]
        changed = [n for n in cmp.counted_scenarios()
                   if set(cmp.best(n, w).winners) != set(cmp.best(n).winners)]
        top = 5
        same_top = order[:top] == base[:top]
        parts.append(f"with {w} the first {top} of the ranking "
                     + ("stay the same" if same_top else
                        "change to " + ", ".join(order[:top]))
                     + ("" if not changed else
                        f" and the best run changes in {len(changed)} scenario(s) ("
                        + "; ".join(f"{n}: {cmp.best(n, w).text()}" for n in changed) + ")"))
    return ("Under other weightings (" + "; ".join(
        f"{w}: Q = diag({', '.join(f'{q:g}' for q in WEIGHTINGS[w][0])}), R = "
        f"{WEIGHTINGS[w][1]:g}" for w in WEIGHTINGS) + "): " + "; ".join(parts) + ".")


def _beats(cmp, a: str, b: str) -> dict:
    """Scenario -> ratio ``J_a / J_b`` where both succeed and they differ by more than the
    tie band, and the scenarios where ``a`` fails while ``b`` succeeds (ratio ``inf``)."""
    from analysis.experiments.compare import TIE_BAND, winner_criterion

    out = {}
    for name in cmp.counted_scenarios():
        rows = {r.controller: r for r in cmp.rows_for(name) if r.applicable}
        if a not in rows or b not in rows:
            continue
        ra, rb = rows[a], rows[b]
        col = winner_criterion(cmp.scenario(name))
        if not ra.success and rb.success:
            out[name] = math.inf
        elif ra.success and rb.success:
            va, vb = getattr(ra, col), getattr(rb, col)
            if math.isfinite(va) and math.isfinite(vb) and vb > 0 \
                    and abs(va - vb) > TIE_BAND * min(va, vb):
                out[name] = va / vb
    return out


def answer_paragraphs(cmp) -> list:
    """The answer in sentences computed from the comparison: the recommendation (the
    ranking's first, its score and criterion), the caveats that change it (where it fails or
    loses outside the tie band, marginal and seed-dependent verdicts, the MPC against its
    fair baseline LQR-fc), and whether the order holds under other cost weightings.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison

    Returns
    -------
    list of str
    """
    from analysis.experiments.compare import TIE_BAND

    rank = cmp.ranking("common")
    out = []
    if not rank or rank[0][1] == 0:
        return ["No controller succeeds in any counted scenario: there is no recommendation."]
    first, k, m0 = rank[0]
    level = [c for c, s, _ in rank if s == k]
    s0 = cmp.score(first)
    tied = _first_place(rank)
    if len(tied) > 1:
        # no ranking inside the tie band: the recommendation says so, and where each fails
        out.append(f"Recommendation: a tie between {', '.join(tied)}. Each succeeds in "
                   f"{s0.text()} counted scenarios, and their median ratios to the "
                   "scenario's best where they succeed (1 = best) lie within the "
                   f"{100 * TIE_BAND:g} % tie band: " + ", ".join(
                       f"{c} {m:.3g}" for c, s, m in rank if c in tied)
                   + ". What separates them is where each fails: " + "; ".join(
                       f"{c} in " + (", ".join(f"{r.scenario} ({_kind(r.reason)})"
                                               for r in cmp.counted(controller=c)
                                               if not r.success) or "none")
                       for c in tied) + ".")
        out.append("Ranking (successes, then that median ratio; 1 = best): " + "; ".join(
            f"{i + 1}. {c} {cmp.score(c).text()}" for i, (c, s, m) in enumerate(rank)) + ".")
        return out + _caveats(cmp, first, tied)
    rec = (f"Recommendation: {first}. It succeeds in {s0.text()} counted scenarios"
           + (f", as many as {', '.join(c for c in level if c != first)}" if len(level) > 1
              else ", more than any other controller")
           + ("; of those it has the lowest median ratio of its value to the scenario's "
              "best where it succeeds (the common cost, or the time to balance for a "
              "swing-up; 1 = best): " + ", ".join(
                  f"{c} {m:.3g}" for c, s, m in rank if s == k and math.isfinite(m))
              if len(level) > 1 else "") + ".")
    out.append(rec)
    out.append("Ranking (successes, then that median ratio; 1 = best): " + "; ".join(
        f"{i + 1}. {c} {cmp.score(c).text()}" for i, (c, s, m) in enumerate(rank)) + ".")
    return out + _caveats(cmp, first)


def _first_place(rank) -> list:
    """The controllers of the first place of a ranking (``Comparison.ranking``): the first,
    and those with as many successes whose median ratio lies within the tie band of its."""
    from analysis.experiments.compare import TIE_BAND

    first, k, m0 = rank[0]
    tied = [c for c, s, m in rank if s == k and math.isfinite(m) and math.isfinite(m0)
            and m <= m0 * (1.0 + TIE_BAND)]
    return tied if tied else [first]


def _marginal_caveat(cmp, marg, top) -> str:
    """Whether the first place (``top``) holds when the marginal verdicts ``marg`` (the
    counted rows within 5 % of a limit, :meth:`Comparison.is_marginal`) count as neither
    success nor failure ("" when there is none): a verdict decided by centimetres at the
    track's edge is not one to rank on."""
    from dataclasses import replace

    from analysis.experiments.compare import Comparison

    marginal = {(r.scenario, r.controller) for r in marg}
    if not marginal:
        return ""
    rows = tuple(replace(r, applicable=False) if (r.scenario, r.controller) in marginal
                 else r for r in cmp.rows)
    alt = Comparison(cmp.scenarios, cmp.controllers, rows, cmp.trajectories)
    rank = alt.ranking("common")
    head = (f"Counting the {len(marginal)} marginal verdict(s) as neither success nor "
            "failure")
    if not rank or rank[0][1] == 0:
        return head + " leaves no controller with a success."
    new = _first_place(rank)
    scores = ", ".join(f"{c} {alt.score(c).text()}" for c in new)
    if set(new) == set(top):
        return f"{head} leaves the first place as it is ({scores})."
    return f"{head} changes the first place to {' and '.join(new)} ({scores})."


def _caveats(cmp, first, tied=()) -> list:
    """The caveats paragraph of :func:`answer_paragraphs`, for the ranking's first (and the
    real-time caveat for every controller of a tie, ``tied``)."""
    from analysis.experiments.compare import N_SEEDS, TIE_BAND

    out = []
    caveats = []
    bad = [r for r in cmp.counted(controller=first) if not r.success]
    if bad:
        caveats.append(f"{first} fails in " + "; ".join(
            f"{r.scenario} ({_kind(r.reason)})" for r in bad) + ".")
    losses = []
    for name in cmp.counted_scenarios():
        b = cmp.best(name)
        if b.winners and first not in b.winners:
            mine = next((r for r in cmp.rows_for(name) if r.controller == first), None)
            if mine is not None and mine.success:
                col = "cost" if b.criterion == "cost" else "settling_time"
                losses.append(f"{name} (best {', '.join(b.winners)}; {first} at "
                              f"{getattr(mine, col) / b.value:.2f}x the "
                              f"{'cost' if b.criterion == 'cost' else 'time to balance'})")
    if losses:
        caveats.append(f"Where {first} succeeds but is not best outside the "
                       f"{100 * TIE_BAND:g} % tie band: " + "; ".join(losses) + ".")
    ties = [cmp.best(name) for name in cmp.counted_scenarios()]
    ties = [b for b in ties if b.tie]
    if ties:
        caveats.append(f"Ties (within {100 * TIE_BAND:g} %): " + "; ".join(
            f"{b.scenario}: {', '.join(b.winners)}" for b in ties) + ".")
    if "MPC" in cmp.controllers and "LQR-fc" in cmp.controllers:
        d = _beats(cmp, "MPC", "LQR-fc")
        fails = [s for s, v in d.items() if v == math.inf]
        worse = [(s, v) for s, v in d.items() if 1 < v < math.inf]
        better = [(s, v) for s, v in d.items() if v < 1]
        text = "The MPC against its fair baseline LQR-fc (the same friction knowledge): "
        bits = []
        if fails:
            bits.append("it fails where LQR-fc succeeds in " + ", ".join(
                f"{s} ({_kind(cmp.row(s, 'MPC').reason)})" for s in fails))
        if worse:
            bits.append("it costs more in " + ", ".join(f"{s} ({v:.2f}x)" for s, v in worse))
        if better:
            bits.append("it costs less in " + ", ".join(f"{s} ({v:.2f}x)" for s, v in better))
        bits.append("elsewhere they tie or both fail")
        caveats.append(text + "; ".join(bits) + ".")
    marg = [r for r in cmp.counted() if cmp.is_marginal(r)]
    if marg:
        caveats.append("Marginal verdicts (within 5 % of a limit): " + "; ".join(
            f"{r.controller} in {r.scenario} "
            f"({'passes' if r.success else 'fails'}: "
            f"{', '.join(m.text() for m in cmp.margins(r) if abs(m.relative) <= 0.05)})"
            for r in marg) + ". " + _marginal_caveat(cmp, marg, list(tied) or [first]))
    flips = [r for r in cmp.counted() if r.seed_dependent]
    if flips:
        caveats.append(f"Verdicts that depend on the noise seed ({N_SEEDS} seeds): " + "; ".join(
            f"{r.controller} in {r.scenario} {r.seed_successes}/{r.seeds}" for r in flips)
            + ".")
    drift = [r for r in cmp.counted() if not r.success and "cart not settled" in r.reason
             and r.tail_abs_theta < BALANCE_TOLERANCE and "left the track" not in r.reason]
    if drift:
        caveats.append("Balanced rods whose carts still drift at the end (failures by the "
                       "settled-cart test): " + "; ".join(
                           f"{r.controller} in {r.scenario} ({r.end_speed:.3g} m/s)"
                           for r in drift) + ".")
    na = {}
    for r in cmp.rows:
        if not r.applicable:
            na.setdefault((r.scenario, r.reason), []).append(r.controller)
    if na:
        caveats.append(f"{sum(map(len, na.values()))} run(s) cannot be made (N/A, neither "
                       "success nor failure): " + "; ".join(
                           f"{', '.join(cs)} in {s} ({why})" for (s, why), cs in na.items())
                       + ".")
    estimators = _estimator_caveat(cmp)
    if estimators:
        caveats.append(estimators)
    late = _deadline_caveat(cmp, tuple(tied) or (first,))
    if late:
        caveats.append(late)
    measured = [sc.name for sc in cmp.scenarios if sc.compute_delay == "measured"]
    if measured:
        caveats.append(f"In {', '.join(measured)} each command waits for the call's measured "
                       "solve time: those verdicts depend on the machine and its load.")
    out.append("Caveats that change it:")
    out += [f"- {c}" for c in caveats] or ["- none from these numbers."]
    out.append(weighting_sentence(cmp))
    return out


def _estimator_caveat(cmp) -> str:
    """The sentence on the counted scenarios whose controllers ran behind different
    estimators ("" when none did): the sensor's outputs are the same for all, but each
    filter knows what its controller knows (the KF the linearised model, the EKF the
    nonlinear one with the friction), so those rows compare controller and estimator
    together. Scenarios with the same split are named together."""
    splits = {}
    for name in cmp.counted_scenarios():
        by = {}
        for r in cmp.counted(scenario=name):
            if r.estimator:
                by.setdefault(r.estimator, []).append(r.controller)
        if len(by) > 1:
            key = tuple((k, tuple(v)) for k, v in sorted(by.items()))
            splits.setdefault(key, []).append(name)
    if not splits:
        return ""
    return ("Different estimators behind the same outputs (each knows its controller's "
            "model, so these rows compare controller + estimator): " + "; ".join(
                f"{', '.join(names)}: " + ", ".join(
                    f"{k} behind {', '.join(cs)}" for k, cs in key)
                for key, names in splits.items())
            + ". A difference there may be the estimator's, not the controller's.")


def _deadline_caveat(cmp, names) -> str:
    """The sentence on the recommended controllers that missed their solver's deadline in
    their counted runs ("" when none did): the samples late, those that used the shifted
    plan or the LQR instead, and the slowest call against the sample time. Solve times are
    the machine's: the verdicts include the fallbacks it caused."""
    bits = []
    for name in names:
        rows = [r for r in cmp.counted(controller=name) if not math.isnan(r.deadline_misses)]
        misses = sum(r.deadline_misses for r in rows)
        if not rows or misses <= 0:
            continue
        fallbacks = sum(0.0 if math.isnan(r.fallbacks) else r.fallbacks for r in rows)
        slow = max(rows, key=lambda r: r.solve_time_max)
        bits.append(f"{name} missed its deadline in {misses:.0f} samples of its counted runs "
                    f"({fallbacks:.0f} used the shifted plan or the LQR instead; slowest call "
                    f"{1e3 * slow.solve_time_max:.3g} ms in {slow.scenario}, sample time "
                    f"{1e3 * slow.controller_dt:.3g} ms)")
    if not bits:
        return ""
    return ("Real time, on this machine: " + "; ".join(bits) + ". Its verdicts include those "
            "fallbacks, but a late command that was not replaced is applied at its sample as "
            "if it had come on time (only a scenario's compute delay holds a command back); "
            "a slower or busier computer misses more.")


def answer_pages(cmp) -> list:
    """The answer: :func:`answer_paragraphs` on a page of its own (more pages only when
    the caveats need them).

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison

    Returns
    -------
    list of Figure
    """
    from reports.document.layout import text_page

    return text_page("The answer: which controller, and what changes it",
                     answer_paragraphs(cmp), fontsize=8.5)
