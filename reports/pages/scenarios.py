"""A scenario's page: its runs as small multiples (a row per controller family) above the
metrics of every run, on one page of the report's size.

:func:`scenario_pages` is the appendix's page per scenario (each scenario once);
:func:`runs_page` draws the same small multiples without the table, larger, for the main
part's page on the paper's run.
"""
from __future__ import annotations

import math
import textwrap

from analysis.evaluation.verdict import describe

from reports.figures.plots import plot_families
from reports.document.layout import (MARGIN, PAGE_SIZE, draw_table, header_depth, page_figure,
                                     table_height, table_pages)
from reports.figures.style import family

__all__ = ["SCENARIO_COLUMNS", "scenario_pages", "runs_page", "success_rule"]

#: Columns of each scenario's metrics table (each run's reason is written out whole below
#: it, one line per run that did not simply balance).
SCENARIO_COLUMNS = ("controller", "success", "cost", "rmse", "settling_time",
                    "tail_abs_theta", "max_abs_x", "final_abs_x_dot", "peak_force",
                    "control_energy", "time_saturated")
_NOTE_FONT = 7.0
_NOTE_CHARS = 150           # characters per line of the reasons at 7 pt across the page
#: Height (in) of one family row of plots, at the most and at the least.
ROW_HEIGHT = (1.9, 1.15)
_ROW_GAP = 0.42             # in above a row, for its legend


def success_rule(scenario) -> str:
    """The success rule of ``scenario`` as one sentence.

    Parameters
    ----------
    scenario : analysis.scenarios.scenario.Scenario
    """
    return ("Success: " + describe(track=scenario.track)
            + ("" if math.isfinite(scenario.track)
               else " (the paper's rod-only criterion: unlimited track)") + ".")


def _runs(cmp, scenario):
    rows = cmp.rows_for(scenario.name)
    runs = [(r.label, cmp.trajectories.get((scenario.name, r.controller))) for r in rows]
    return rows, [(n, t) for n, t in runs if t is not None]


def _reasons(rows) -> list:
    """The lines of the reasons below the table: each run that did not simply balance."""
    lines = []
    for r in rows:
        if r.reason and r.reason != "balanced":
            lines += textwrap.wrap(f"{r.label}: {r.reason}", _NOTE_CHARS,
                                   subsequent_indent="    ")
    return lines


def _families(names) -> int:
    return len({family(n) for n in names})


def _draw(fig, runs, top, height):
    """The small multiples in the band ``[top - height, top]`` (in from the bottom)."""
    W, H = fig.get_size_inches()
    sub = fig.subfigures(1, 1)
    sub.set_facecolor("none")
    rows = plot_families(sub, [t for _, t in runs], [n for n, _ in runs])
    n = len(rows)
    row_h = height / n
    left, width = MARGIN + 0.45, W - 2 * MARGIN - 0.45
    col_w = (width - 2 * 0.5) / 3
    for r, axes in enumerate(rows):
        y0 = top - (r + 1) * row_h
        for c, ax in enumerate(axes):
            ax.set_position(((left + c * (col_w + 0.5)) / W, y0 / H, col_w / W,
                             (row_h - _ROW_GAP) / H))


def scenario_pages(cmp, scenario) -> list:
    """The appendix's page of one scenario: its description whole, the small multiples and
    the metrics of every run (on a page of its own only when the table cannot share it).

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    scenario : analysis.scenarios.scenario.Scenario

    Returns
    -------
    list of Figure
    """
    rows, runs = _runs(cmp, scenario)
    title = f"Scenario: {scenario.name}"
    sub = success_rule(scenario) + " " + " ".join(scenario.description.split())
    fig = page_figure(title, sub)
    W, H = PAGE_SIZE
    top = H - header_depth(title, sub) - 0.1
    titles, cells = cmp.cells(SCENARIO_COLUMNS, rows)
    reasons = _reasons(rows)
    line_h = 1.35 * _NOTE_FONT / 72
    table_h = table_height(titles, cells, fontsize=7) + 0.15 + len(reasons) * line_h
    failed = [r.label for r in rows
              if cmp.trajectories.get((scenario.name, r.controller)) is None]
    note_h = 0.25 if failed else 0.0
    n_fam = max(1, _families([n for n, _ in runs]))
    room = top - MARGIN - 0.5 - table_h - note_h - 0.45
    row_h = min(ROW_HEIGHT[0], room / n_fam) if runs else 0.0
    separate = runs and row_h < ROW_HEIGHT[1]
    if separate:
        row_h = min(ROW_HEIGHT[0], (top - MARGIN - 0.6) / n_fam)
    if runs:
        _draw(fig, runs, top - 0.1, n_fam * row_h)
    y = top - 0.1 - n_fam * row_h - 0.5
    if failed:
        fig.text(MARGIN / W, y / H, "\n".join(textwrap.wrap(
            "not plotted (no run): " + ", ".join(failed), 140)), fontsize=7.5, va="top")
        y -= note_h
    if separate:
        more = page_figure(f"{title}: metrics")
        pages = [fig, more]
        fig, y = more, H - header_depth(f"{title}: metrics")
    else:
        pages = [fig]
    drawn = draw_table(fig, titles, cells, y, fontsize=7)
    if drawn < len(cells):                      # pragma: no cover - sized to fit above
        pages += table_pages(cells[drawn:], titles, title=f"{title}: metrics (continued)",
                             fontsize=7)
    elif reasons:
        y -= table_height(titles, cells, fontsize=7) + 0.12
        fig.text(MARGIN / W, y / H, "\n".join(reasons), fontsize=_NOTE_FONT, va="top",
                 ha="left", linespacing=1.35, family="DejaVu Sans Mono")
    return pages


def runs_page(cmp, scenario, title: str, note: str = "") -> list:
    """One page of a scenario's runs as small multiples, without the table.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    scenario : analysis.scenarios.scenario.Scenario
    title : str
        The page's title.
    note : str
        Its subtitle (default: the success rule).

    Returns
    -------
    list of Figure
        Empty when the scenario has no run to draw.
    """
    _, runs = _runs(cmp, scenario)
    if not runs:
        return []
    sub = note or success_rule(scenario)
    fig = page_figure(title, sub)
    W, H = PAGE_SIZE
    top = H - header_depth(title, sub) - 0.1
    n_fam = _families([n for n, _ in runs])
    row_h = min(2.3, (top - MARGIN - 0.5) / n_fam)
    _draw(fig, runs, top - 0.1, n_fam * row_h)
    return [fig]
