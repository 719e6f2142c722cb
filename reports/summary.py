"""The report's summary pages: the executive page, the graded verdict figure and the design
data of every controller.

* :func:`executive_pages`: the scenario x controller matrix (success and the common cost
  :func:`analysis.metrics.quadratic_cost`), with the three findings that matter most
  (:func:`key_findings`), right after the title.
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

from analysis.metrics import describe_cost
from analysis.verdict import BALANCE_TOLERANCE, DEFAULT_TRACK, describe

from .figures import MARGIN, PAGE_SIZE, draw_table, page_figure, table_pages

__all__ = ["executive_pages", "key_findings", "graded_figure", "design_pages",
           "design_rows", "cost_cell"]


def cost_cell(row) -> str:
    """One cell of the executive matrix: ``Y`` or ``N`` and the cost to two significant
    figures at most (k = 1e3, M = 1e6), ``=`` for a run that repeats another controller's,
    ``N div`` for a run that diverged.

    Parameters
    ----------
    row : analysis.compare.Row

    Examples
    --------
    >>> from analysis.compare import Row
    >>> cost_cell(Row("a", "b", True, "balanced", cost=41.734))
    'Y 42'
    >>> cost_cell(Row("a", "b", False, "x", cost=123456.0))
    'N 123k'
    >>> cost_cell(Row("a", "b", True, "balanced", cost=0.01234))
    'Y 0.01'
    """
    if row.same_as:
        return "="
    j = row.cost
    if math.isnan(j):
        return "N div" if not row.success else "Y -"
    text = (f"{j:.2f}" if j < 1 else f"{j:.1f}" if j < 10 else f"{j:.0f}" if j < 1e3
            else f"{j / 1e3:.0f}k" if j < 1e6 else f"{j / 1e6:.0f}M" if j < 1e9
            else f"{j:.0e}")
    return ("Y " if row.success else "N ") + text


def key_findings(cmp) -> list:
    """The three findings that matter most, generated from the comparison's numbers: the
    success counts (repeated runs not counted), the controllers that balance the rod but not
    the cart, and the cheapest successful run per scenario by the common cost.

    Parameters
    ----------
    cmp : analysis.compare.Comparison
    """
    out = []
    counts = []
    for name in cmp.controllers:
        rows = cmp.counted(controller=name)
        if rows:
            counts.append((sum(r.success for r in rows), len(rows), name))
    counts.sort(key=lambda c: (-c[0], -c[0] / c[1], cmp.controllers.index(c[2])))
    out.append("1. Successes (" + describe() + ", on each scenario's track; runs that repeat "
               "another controller's are not counted): " + ", ".join(
                   f"{n} {k}/{m}" for k, m, n in counts) + ".")
    rod_only = {}
    for r in cmp.rows:
        if r.same_as or math.isnan(r.tail_abs_theta):
            continue
        sc = next(s for s in cmp.scenarios if s.name == r.scenario)
        track = sc.track if math.isfinite(sc.track) else DEFAULT_TRACK
        if r.tail_abs_theta < BALANCE_TOLERANCE and r.max_abs_x > track:
            rod_only.setdefault(r.controller, []).append(r)
    if rod_only:
        worst = sorted(rod_only.items(), key=lambda kv: -len(kv[1]))
        out.append("2. Balancing the rod is not balancing the cart-pole: " + "; ".join(
            f"{n} balances the rod but its cart leaves the track in {len(rs)} scenario(s) "
            f"(up to {max(r.max_abs_x for r in rs):.3g} m)" for n, rs in worst[:4])
            + ". Only the paper's rod-only criterion (scenario paper) counts such a run.")
    else:
        out.append("2. Every run that balances the rod also keeps the cart on its track.")
    wins = {}
    for sc in cmp.scenarios:
        good = [r for r in cmp.counted(scenario=sc.name) if r.success
                and not math.isnan(r.cost)]
        if good:
            best = min(good, key=lambda r: r.cost)
            wins.setdefault(best.controller, []).append(sc.name)
    fair = _fair_pair(cmp, "MPC", "LQR-fc")
    out.append("3. Lowest common cost (" + describe_cost() + ") among the successful runs: "
               + "; ".join(f"{n} in {len(s)} ({', '.join(s)})" for n, s in
                           sorted(wins.items(), key=lambda kv: -len(kv[1])))
               + "." + fair)
    return out


def _fair_pair(cmp, a, b) -> str:
    """A sentence comparing ``a`` with its fair baseline ``b`` where both succeed."""
    if a not in cmp.controllers or b not in cmp.controllers:
        return ""
    both = []
    for sc in cmp.scenarios:
        ra = [r for r in cmp.rows_for(sc.name) if r.controller == a]
        rb = [r for r in cmp.rows_for(sc.name) if r.controller == b]
        if ra and rb and ra[0].success and rb[0].success:
            both.append((ra[0].cost, rb[0].cost))
    if not both:
        return ""
    lower = sum(ja < jb for ja, jb in both)
    return (f" The MPC (friction inversion built in) against its fair baseline LQR-fc: lower "
            f"cost in {lower} of the {len(both)} scenarios where both succeed.")


def executive_pages(cmp, descriptions=None) -> list:
    """The executive page(s): the scenario x controller matrix and :func:`key_findings`.

    Parameters
    ----------
    cmp : analysis.compare.Comparison
    descriptions : mapping or None
        Unused names are fine; kept for a legend line per controller (not drawn when None).

    Returns
    -------
    list of Figure
    """
    names = [sc.name for sc in cmp.scenarios]
    header = ["controller", "ok"] + [str(i + 1) for i in range(len(names))]
    body = []
    for c in cmp.controllers:
        by = {r.scenario: r for r in cmp.rows if r.controller == c}
        counted = cmp.counted(controller=c)
        body.append([c, f"{sum(r.success for r in counted)}/{len(counted)}"]
                    + [cost_cell(by[n]) if n in by else "" for n in names])
    title = "Executive summary: success and common cost per scenario and controller"
    note = ("Y/N = success by " + describe() + " on the scenario's track (paper: the rod "
            "only); the number is the common cost " + describe_cost() + " (k = 1e3); = "
            "repeats the run of a controller above (not counted); blank = not run; ok = "
            "successes of the counted runs")
    key = "Scenarios: " + ", ".join(f"{i + 1} {n}" for i, n in enumerate(names)) + "."
    fig = page_figure(title, note)
    W, H = PAGE_SIZE
    top = H - MARGIN - 0.75
    try:
        drawn = draw_table(fig, header, body, top, fontsize=7)
    except ValueError:               # too wide for one page: the generic split
        return table_pages(body, header, title=title, note=note, fontsize=7) \
            + _findings_page(cmp, key)
    y = top - (drawn + 2) * 1.45 * 7 / 72 - 0.15
    import textwrap

    for line in textwrap.wrap(key, int((W - 2 * MARGIN) / (0.58 * 8 / 72))):
        fig.text(MARGIN / W, y / H, line, fontsize=8, va="top")
        y -= 1.4 * 8 / 72
    y -= 0.3
    fig.text(MARGIN / W, y / H, "What matters most", fontsize=10, weight="bold", va="top")
    y -= 0.3
    for para in key_findings(cmp):
        lines = textwrap.wrap(para, int((W - 2 * MARGIN) / (0.58 * 8.5 / 72)))
        for line in lines:
            fig.text(MARGIN / W, y / H, line, fontsize=8.5, va="top")
            y -= 1.4 * 8.5 / 72
        y -= 0.1
    room = y - MARGIN - 0.9          # below the findings: the graded verdict, when it fits
    if room >= 2.5:
        ax = fig.add_axes((MARGIN / W + 0.07, (MARGIN + 0.6) / H, 0.45, (room - 0.45) / H))
        h1, h2 = _draw_graded(ax, cmp)
        ax.set_title("how near the line each run is (success inside the shaded box)",
                     fontsize=8)
        ax.legend(handles=h1 + h2, loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=7,
                  frameon=False, title="controller (colour), scenario (marker)",
                  title_fontsize=7)
    return [fig]


def _findings_page(cmp, key=None):
    from .figures import text_page

    return text_page("Executive summary: what matters most",
                     ([key] if key else []) + key_findings(cmp))


def graded_figure(cmp):
    """The graded verdict of every run: the last second's ``max |theta|`` over the tolerance
    (x axis) against ``max |x|`` over the scenario's track (y axis), both on log scales; a
    run succeeds inside the lower-left box (paper, on an unlimited track, is drawn against
    the default track, with open markers).

    Parameters
    ----------
    cmp : analysis.compare.Comparison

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
    import matplotlib.pyplot as plt

    names = list(cmp.controllers)
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(names), 2)))
    markers = "osD^v<>phX*Pd"
    scen = [s.name for s in cmp.scenarios]
    lo = 1e-3
    # one collection per scenario (a marker each), its runs coloured by controller: a
    # hundred one-point collections draw ten times slower than the same points in a few
    groups = {}
    for r in cmp.rows:
        if r.same_as or math.isnan(r.tail_abs_theta):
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
                         f"{float(np.asarray(ctrl.R).ravel()[0]):.4g}{fc}; |u| <= "
                         f"{ctrl.force_limit:g} N", f"K = {_fmt(np.ravel(ctrl.K))}",
                         _poles(ctrl.closed_loop_poles)))
        elif kind == "MPC":
            track = "" if ctrl.x_max is None else f", |x| <= {ctrl.x_max:g} m"
            rows.append((name, reads, f"horizon {ctrl.horizon} x {ctrl.dt:g} s = "
                         f"{ctrl.horizon * ctrl.dt:g} s ahead; Q = diag{_fmt(np.diag(ctrl.Q))}, "
                         f"R = {float(np.asarray(ctrl.R).ravel()[0]):.4g}; terminal cost "
                         f"x'Px, P the discrete Riccati solution (diag {_fmt(np.diag(ctrl.P), 3)})"
                         f"; |u| <= {ctrl.force_limit:g} N{track}; dead zone inverted",
                         f"terminal/fallback K = {_fmt(np.ravel(ctrl.K))}",
                         "discrete LQR of the same Q, R: " + _poles(np.log(np.linalg.eigvals(
                             _zoh_acl(plant, ctrl))) / ctrl.dt)))
        elif kind == "SwingUp":
            lqr = ctrl.lqr
            rows.append((name, reads, f"energy gain {ctrl._ke:g}, pump acceleration <= "
                         f"{ctrl._a_max:.3g} m/s^2, cart PD {ctrl._w:g} rad/s (zeta "
                         f"{ctrl._zeta:g}); catch below {ctrl.catch_angle:g} rad, release above "
                         f"{ctrl.release_angle:g} rad; |u| <= {ctrl.force_limit:g} N",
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
        Name -> what it stands for (:data:`analysis.lineup.CONTROLLER_DESCRIPTIONS`).
    note : str
        Appended to the table's note (where a design's numbers came from).

    Returns
    -------
    list of Figure
    """
    import textwrap

    from .figures import header_depth, table_height, text_page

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
