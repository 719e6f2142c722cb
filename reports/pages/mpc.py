"""The MPC page: when the MPC wins and when it loses against LQR-fc at the same rate, its
solve times with the machine behind them, its deadline misses and fallbacks.

:func:`mpc_pages` draws one page from a comparison (:func:`analysis.experiments.compare.compare`: the
solve times of every MPC row, the model-mismatch and push scenarios) and the robustness
study's head-to-head (:func:`analysis.experiments.head_to_head.head_to_head`: success and cost over the
initial angle and the force limit).
"""
from __future__ import annotations

import math
import textwrap

import numpy as np

from analysis.common.machine import Machine, machine

from reports.document.layout import MARGIN, PAGE_SIZE, page_figure
from reports.figures.style import controller_style

__all__ = ["mpc_pages", "scenario_numbers", "solve_time_rows", "SOLVE_TIME_HEADER",
           "solve_time_summary", "SUMMARY_HEADER"]

#: Columns of :func:`solve_time_rows`.
SOLVE_TIME_HEADER = ("scenario", "controller", "Ts ms", "median ms", "p95 ms", "max ms",
                     "misses", "fallbacks")
#: Columns of :func:`solve_time_summary`.
SUMMARY_HEADER = ("controller", "runs", "Ts ms", "median ms (range over runs)",
                  "worst p95 ms (run)", "worst call ms (run)", "misses", "fallbacks")
#: The scenarios whose MPC and LQR numbers the page quotes, and what it quotes of each.
QUOTED = (("model mismatch", "tail_abs_theta", "last second's max |theta| (rad)"),
          ("push", "cost", "common cost"))


def _val(row, field):
    v = getattr(row, field, math.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _ms(v):
    return "-" if not math.isfinite(v) else f"{1e3 * v:.3g}"


def _count(v):
    return "-" if not math.isfinite(v) else f"{int(v)}"


def solve_time_rows(cmp) -> list[tuple[str, ...]]:
    """Per MPC row of a comparison (a row with solve times): sample time, median, 95th
    percentile and largest solve time (ms), deadline misses and fallbacks (a failed solve
    falls back, so the fallbacks count the failed solves too; columns :data:`SOLVE_TIME_HEADER`; ``-`` where the row has no such count).

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    """
    rows = []
    for r in cmp.rows:
        if math.isnan(_val(r, "solve_time_median")):
            continue
        rows.append((r.scenario, r.controller, _ms(_val(r, "controller_dt")),
                     _ms(_val(r, "solve_time_median")), _ms(_val(r, "solve_time_p95")),
                     _ms(_val(r, "solve_time_max")), _count(_val(r, "deadline_misses")),
                     _count(_val(r, "fallbacks"))))
    return rows


def solve_time_summary(cmp) -> list[tuple[str, ...]]:
    """One row per controller with solve times (columns :data:`SUMMARY_HEADER`): its runs,
    sample times, the range of the runs' median solve times, the worst run's 95th percentile
    and largest call (with the run's scenario), and the misses and fallbacks summed over
    its runs (``-`` where the rows have no such count).

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    """
    by = {}
    for r in cmp.rows:
        if not math.isnan(_val(r, "solve_time_median")):
            by.setdefault(r.controller, []).append(r)
    out = []
    for name, rs in by.items():
        med = [_val(r, "solve_time_median") for r in rs]
        p95 = max(rs, key=lambda r: _val(r, "solve_time_p95"))
        top = max(rs, key=lambda r: _val(r, "solve_time_max"))
        ts = sorted({_ms(_val(r, "controller_dt")) for r in rs})

        def total(field):
            v = [_val(r, field) for r in rs]
            return "-" if all(math.isnan(x) for x in v) else str(int(np.nansum(v)))

        out.append((name, str(len(rs)), "/".join(ts), f"{_ms(min(med))}-{_ms(max(med))}",
                    f"{_ms(_val(p95, 'solve_time_p95'))} ({p95.scenario})",
                    f"{_ms(_val(top, 'solve_time_max'))} ({top.scenario})",
                    total("deadline_misses"), total("fallbacks")))
    return out


def scenario_numbers(cmp, names=("MPC", "LQR-fc", "LQR")) -> list[str]:
    """Sentences quoting the comparison's model-mismatch and push scenarios for ``names``
    (:data:`QUOTED`): the numbers the page puts beside the head-to-head.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    names : sequence of str
    """
    out = []
    for scenario, field, label in QUOTED:
        got = {r.controller: r for r in cmp.rows if r.scenario == scenario
               and r.controller in names}
        if "MPC" not in got:
            continue
        parts = []
        for n in names:
            if n in got:
                r = got[n]
                parts.append(f"{n} {_val(r, field):.3g} ({'success' if r.success else 'fails'})")
        line = f"{scenario}: {label}: " + ", ".join(parts)
        mpc, fc = got.get("MPC"), got.get("LQR-fc")
        if field == "cost" and fc is not None and _val(fc, field) > 0:
            line += f"; the MPC's cost is {_val(mpc, field) / _val(fc, field):.2g}x LQR-fc's"
        out.append(line + ".")
    return out


def _sweep_axes(ax_ok, x, h2h, sweep, xlabel):
    for k, n in enumerate(h2h.names):
        st = controller_style(n)
        ok = (h2h.success_theta if sweep == "theta" else h2h.success_force)[n]
        cost = (h2h.cost_theta if sweep == "theta" else h2h.cost_force)[n]
        c = np.where(ok, cost, np.nan)
        ax_ok.plot(x, c, marker="o", ms=4, label=n, **st)
        bad = ~ok
        if bad.any():                   # a failed run has no cost to draw: a cross on top
            ax_ok.plot(x[bad], np.full(bad.sum(), 0.96 - 0.07 * k), "x", color=st["color"], ms=8,
                       mew=2, transform=ax_ok.get_xaxis_transform(), clip_on=False,
                       label=f"{n} fails (no cost)")
    ax_ok.set_yscale("log")
    ax_ok.set_xlabel(xlabel, fontsize=7)
    ax_ok.set_ylabel("common cost (success only)", fontsize=7)
    ax_ok.tick_params(labelsize=7)
    ax_ok.grid(True, which="both", alpha=0.3)
    ax_ok.legend(fontsize=6.5, loc="best")         # where it hides the fewest points


def head_to_head_text(h2h) -> list[str]:
    """A sentence per sweep of the head-to-head: where the first controller wins, loses,
    ties (both succeed, costs within 2 %) and where both fail, each clause only where it
    has points.

    Parameters
    ----------
    h2h : analysis.experiments.head_to_head.HeadToHead

    Returns
    -------
    list of str
    """
    a, b = h2h.names[0], h2h.names[1]
    lines = []
    for sweep, grid, unit in (("theta", h2h.theta0, "rad"), ("force", h2h.force_limits, "N")):
        w_ = h2h.wins(a, b, sweep)
        ok = h2h.success_theta if sweep == "theta" else h2h.success_force
        failed = ~ok[a] & ~ok[b]

        clauses = [f"{what} at {', '.join(f'{v:g}' for v in grid[mask])} {unit}"
                   for what, mask in ((f"{a} wins", w_ > 0), ("loses", w_ < 0),
                                      ("ties (both succeed, costs within 2 %)",
                                       (w_ == 0) & ~failed),
                                      (f"{a} and {b} both fail", failed)) if mask.any()]
        if clauses and not clauses[0].startswith(a):
            clauses[0] = f"{a} {clauses[0]}"
        lines.append(", ".join(clauses))
    return lines


def mpc_pages(cmp, h2h=None, provenance: Machine | None = None) -> tuple[list, list]:
    """``(main, appendix)``: one page, MPC vs LQR-fc at equal rates, solve times with the
    machine behind them, deadline misses and fallbacks; the appendix, every MPC run's solve
    times (:func:`solve_time_rows`). Both empty when no MPC ran and there is no head-to-head.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
        The comparison whose MPC rows hold the solve times.
    h2h : analysis.experiments.head_to_head.HeadToHead or None
        The head-to-head over the initial angle and the force limit.
    provenance : analysis.common.machine.Machine or None
        The machine and its load when the comparison ran (default: now, which is right when
        the page is built just after the runs).
    """
    rows = solve_time_summary(cmp)
    if not rows and h2h is None:
        return [], []
    prov = machine() if provenance is None else provenance
    title = "MPC solve times, and MPC vs LQR-fc at equal rates"
    rate = f"{1 / h2h.controller_dt:g} Hz" if h2h is not None else "each row's rate"
    sub = (f"Both at {rate}, designed on the nominal plant; success = the report's rule, cost "
           f"= the common cost. Solve times measured on {prov.note}: they depend on the "
           f"machine and its load.")
    fig = page_figure(title, sub)
    W, H = PAGE_SIZE
    y = 1 - 1.5 / H
    if h2h is not None:
        w = (1 - 2 * MARGIN / W - 0.12) / 2
        ax1 = fig.add_axes((MARGIN / W + 0.07, y - 3.0 / H, w - 0.04, 2.6 / H))
        _sweep_axes(ax1, h2h.theta0, h2h, "theta",
                    "initial angle (rad), " + (
                        f"force limit {h2h.nominal_force_limit:g} N"
                        if math.isfinite(h2h.nominal_force_limit) else "no force limit"))
        # the right plot's tick labels and y-label need the gap: they sat over the left one
        ax2 = fig.add_axes((MARGIN / W + 0.07 + w + 0.09, y - 3.0 / H, w - 0.08, 2.6 / H))
        _sweep_axes(ax2, h2h.force_limits, h2h, "force",
                    f"force limit (N), from theta = {h2h.theta0_force:.3g} rad")
        y -= 3.45 / H
        lines = head_to_head_text(h2h)
        lines += scenario_numbers(cmp)
        if h2h.cached is not None:
            lines.append(f"Head-to-head runs {h2h.cached.note}.")
        text = "\n".join(ln for line in lines for ln in textwrap.wrap(line, 125))
        fig.text(MARGIN / W, y, text, fontsize=7.5, va="top")
        y -= (0.16 * text.count("\n") + 0.45) / H
    appendix = []
    if rows:
        from reports.document.layout import draw_table, table_pages

        fig.text(MARGIN / W, y, "\n".join(textwrap.wrap(
            "Solve time per controller sample, over the comparison's runs (misses: calls "
            "longer than the deadline, its sample time where it has none; fallbacks: samples "
            "that used the shifted plan or the LQR)", 115)), fontsize=7.5, va="top",
            weight="bold", linespacing=1.3)
        from reports.document.layout import table_height

        draw_table(fig, SUMMARY_HEADER, rows, y * H - 0.45)
        every = solve_time_rows(cmp)
        y_in = y * H - 0.45 - table_height(SUMMARY_HEADER, rows) - 0.35
        if table_height(SOLVE_TIME_HEADER, every) + 0.3 <= y_in - MARGIN - 0.2:
            # few runs: every run's solve times on this page, under the summary
            fig.text(MARGIN / W, y_in / H, "Every run (ms per controller sample)",
                     fontsize=7.5, va="top", weight="bold")
            draw_table(fig, SOLVE_TIME_HEADER, every, y_in - 0.25)
        else:
            appendix = table_pages(every, SOLVE_TIME_HEADER,
                                   title="MPC solve times, every run",
                                   note=f"per controller sample, in ms; measured on "
                                        f"{prov.note}")
    return [fig], appendix
