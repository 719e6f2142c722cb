"""Layout of every figure function and of every page of the quick report.

Each figure is drawn on the Agg canvas (``canvas.draw()``) with :class:`matplotlib.text.Text`
and :class:`matplotlib.axes.Axes` drawing recorded, so only what was actually drawn counts
(a tick label outside the view limits exists but is not drawn). Two measures:

* **overlap**: the window extents (pixels) of two drawn, non-empty texts of one figure may
  not intersect by more than ``OVERLAP_PX`` in both directions (texts of different axes, of
  the figure and of axes alike: a findings line running over a tick label is caught);
* **emptiness**: the printable area (the page less :data:`reports.document.layout.MARGIN` on each
  side) is cut into square cells of ``CELL_IN`` inches; a cell is *used* when it meets the
  extent of a drawn text, of a drawn axes with its axis on (a plot fills its box), of a
  legend, or of a figure-level patch or line (a table's rules and bands). The emptiness is
  the share of unused cells; no page may be more than two-thirds empty.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.text import Text

from reports.document.layout import MARGIN

#: Tolerated overlap of two text extents (pixels at the figure's dpi, in each direction).
OVERLAP_PX = 1.0
#: Cell size of the emptiness measure (inches).
CELL_IN = 0.2
#: The largest tolerated emptiness.
MAX_EMPTY = 2.0 / 3.0


@contextlib.contextmanager
def _recording():
    drawn = {"texts": [], "axes": []}
    text_draw, axes_draw = Text.draw, Axes.draw

    def rec_text(self, renderer):
        if self.get_visible() and self.get_text().strip():
            drawn["texts"].append(self)
        return text_draw(self, renderer)

    def rec_axes(self, renderer):
        if self.get_visible():
            drawn["axes"].append(self)
        return axes_draw(self, renderer)

    Text.draw, Axes.draw = rec_text, rec_axes
    try:
        yield drawn
    finally:
        Text.draw, Axes.draw = text_draw, axes_draw


def layout(fig):
    """``(overlaps, emptiness)`` of a figure: the pairs of overlapping texts (as strings) and
    the share of unused cells of its printable area (see the module docstring)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    with _recording() as drawn:
        canvas.draw()
    renderer = canvas.get_renderer()
    boxes = []
    seen = set()
    for t in drawn["texts"]:
        if id(t) in seen:
            continue
        seen.add(id(t))
        bb = t.get_window_extent(renderer)
        if bb.width > 0 and bb.height > 0:
            boxes.append((t.get_text(), bb))
    overlaps = []
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i][1], boxes[j][1]
            dx = min(a.x1, b.x1) - max(a.x0, b.x0)
            dy = min(a.y1, b.y1) - max(a.y0, b.y0)
            if dx > OVERLAP_PX and dy > OVERLAP_PX:
                overlaps.append(f"{boxes[i][0]!r} x {boxes[j][0]!r}")
    used = [bb for _, bb in boxes]
    for ax in drawn["axes"]:
        if ax.axison:
            used.append(ax.get_window_extent(renderer))
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            used.append(leg.get_window_extent(renderer))
    for art in [*fig.patches, *fig.lines, *fig.artists]:
        if art.get_visible():
            used.append(art.get_window_extent(renderer))
    dpi = fig.dpi
    w_in, h_in = fig.get_size_inches()
    nx = max(1, int((w_in - 2 * MARGIN) / CELL_IN))
    ny = max(1, int((h_in - 2 * MARGIN) / CELL_IN))
    grid = np.zeros((ny, nx), dtype=bool)
    x0, y0 = MARGIN * dpi, MARGIN * dpi
    cw, ch = (w_in - 2 * MARGIN) * dpi / nx, (h_in - 2 * MARGIN) * dpi / ny
    for bb in used:
        i0 = max(0, int(math.floor((bb.x0 - x0) / cw)))
        i1 = min(nx, int(math.ceil((bb.x1 - x0) / cw)))
        j0 = max(0, int(math.floor((bb.y0 - y0) / ch)))
        j1 = min(ny, int(math.ceil((bb.y1 - y0) / ch)))
        if i1 > i0 and j1 > j0:
            grid[j0:j1, i0:i1] = True
    return overlaps, 1.0 - float(grid.mean())


# --------------------------------------------------------------------------------------------
# the measure itself, on pages built to pass and to fail
# --------------------------------------------------------------------------------------------
def test_the_measure_sees_an_overlap_and_an_empty_page():
    from reports.document.layout import page_figure, text_page

    fig = page_figure("a title")
    fig.text(0.3, 0.5, "some words here", fontsize=10)
    fig.text(0.32, 0.5, "more words there", fontsize=10)
    overlaps, empty = layout(fig)
    assert len(overlaps) == 1 and "some words here" in overlaps[0]
    assert empty > 0.9                     # a title and one line on an A4 page
    full = text_page("full", ["word " * 4000])[0]
    overlaps, empty = layout(full)
    assert overlaps == [] and empty < 0.2


def test_the_measure_counts_an_axes_as_used_and_ignores_undrawn_ticks():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 3.0), layout="constrained")
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlim(0.2, 0.8)                  # the ticks at 0 and 1 exist but are not drawn
    overlaps, empty = layout(fig)
    assert overlaps == [] and empty < 0.1


# --------------------------------------------------------------------------------------------
# every figure function
# --------------------------------------------------------------------------------------------
def _check(fig, name):
    overlaps, empty = layout(fig)
    assert not overlaps, f"{name}: overlapping texts {overlaps[:5]}"
    assert empty <= MAX_EMPTY, f"{name}: {100 * empty:.0f} % empty"


@pytest.fixture(scope="module")
def paper_margins():
    from analysis import margins
    from controllers import LQG, LQR, PID
    from plant import PAPER, CartPole

    plant = CartPole(PAPER)
    return plant, [("LQG", margins(plant, LQG(plant))),
                   ("PD", margins(plant, PID(-200.0, 0.0, -100.0))),
                   ("P", margins(plant, PID(-200.0, 0.0, 0.0))),
                   ("LQR", margins(plant, LQR(plant))),
                   ("LQR 20 Hz", margins(plant, LQR(plant, dt=0.05)))]


def test_margin_figures_have_no_overlap_and_fill_their_page(paper_margins):
    from controllers import PID
    from reports.figures import margins as mf

    plant, results = paper_margins
    for name, m in results:
        _check(mf.bode_figure(m), f"bode {name}")
        _check(mf.nyquist_figure(m), f"nyquist {name}")
    ms = [m for _, m in results if m.stable]
    _check(mf.sensitivity_figure(ms), "sensitivity")
    _check(mf.pole_zero_figure(ms), "pole-zero")
    _check(mf.root_locus_figure(plant, PID(-200.0, -20.0, -100.0)), "root locus")
    _check(mf.stability_region_figure(plant, [-20.0, -63.55], resolution=41), "Routh")
    _check(mf.stability_region_figure(plant, [0.0, -20.0, -63.55], resolution=41, merge=True),
           "Routh merged")


def test_response_figure_has_no_overlap():
    from analysis import simulate
    from controllers import LQR, PID
    from plant import PAPER, CartPole
    from reports.figures.plots import response_figure

    plant = CartPole(PAPER)
    runs = [simulate(plant, c, (0.0, 0.0, 0.3, 0.0), 2.0) for c in
            (PID(-200.0, -20.0, -100.0), LQR(plant))]
    _check(response_figure(runs, ["PID", "LQR"], title="two runs"), "response")


# --------------------------------------------------------------------------------------------
# every page of the quick report
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_pages(tmp_path_factory):
    import reports.pages.comparison as comparison

    captured = []
    real = comparison.write_pdf

    def keep(path, pages, metadata=None, **options):
        captured.extend(pages)
        return real(path, pages, metadata, **options)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(comparison, "write_pdf", keep)
        res = comparison.build_report(tmp_path_factory.mktemp("layout") / "quick.pdf",
                                      quick=True, progress=False)
    assert len(captured) == len(res.pages)
    return list(zip(res.pages, captured))


def test_no_page_of_the_quick_report_has_overlapping_texts(quick_pages):
    bad = {}
    for i, (title, fig) in enumerate(quick_pages):
        overlaps, _ = layout(fig)
        if overlaps:
            bad[f"p{i + 1} {title}"] = overlaps[:3]
    assert not bad, bad


#: Pages whose content is a line per scenario, per controller or per MPC run: the quick
#: check's three scenarios and seven controllers leave them short (the full report fills
#: them: its controllers and its scenarios take a page each); and the appendix's divider.
_SCALES_WITH_THE_SUITE = ("Appendix", "The answer", "Results:", "MPC solve times",
                          "Set-up: controllers and scenarios")


def test_no_page_of_the_quick_report_is_more_than_two_thirds_empty(quick_pages):
    empty = {f"p{i + 1} {title}": round(layout(fig)[1], 2)
             for i, (title, fig) in enumerate(quick_pages)
             if not title.startswith(_SCALES_WITH_THE_SUITE)}
    assert len(empty) >= len(quick_pages) - len(_SCALES_WITH_THE_SUITE)
    assert all(v <= MAX_EMPTY for v in empty.values()), \
        {k: v for k, v in empty.items() if v > MAX_EMPTY}


# --------------------------------------------------------------------------------------------
# the helpers the layout relies on
# --------------------------------------------------------------------------------------------
def test_table_cells_wrap_at_spaces_and_hyphens_never_inside_a_word():
    from reports.document.layout import _wrap, draw_table, page_figure

    cell = "PID RMSE-optimised by differential evolution, seed 0"
    for width in (6, 9, 12, 20):
        lines = _wrap(cell, width)
        # joining the lines gives the cell back: every cut is at a space or after a hyphen
        assert " ".join(lines).replace("- ", "-") == cell
        assert all(ln.endswith("-") or cell[cell.index(ln) + len(ln):][:1] in ("", " ")
                   for ln in lines)
    # a narrow table keeps its longest word whole
    fig = page_figure("t")
    n0 = len(fig.texts)
    rows = [(f"row {i}", "differential evolution of the optimised gains " * 3) for i in range(3)]
    draw_table(fig, ("name", "text"), rows, 10.0)
    words = {t.get_text() for t in fig.texts[n0:]}
    assert not any(w in words for w in ("opt", "di", "imised", "fferential"))
    assert all(set(t.split()) <= {"differential", "evolution", "of", "the", "optimised",
                                  "gains", "name", "text", "row", "0", "1", "2"}
               for t in words)


def test_table_height_is_the_height_draw_table_uses():
    from reports.document.layout import (PAGE_SIZE, TABLE_FONT, draw_table, page_figure,
                                         table_height)

    header = ("controller", "why not")
    rows = [("PID", "not balanced: max |theta| = 0.07311 rad in the last 1 s (needs < 0.01); "
                    "left the track: max |x| = 55.5 m > 3 m")] * 4 + [("LQR", "balanced")]
    fig = page_figure("t")
    n0 = len(fig.texts)
    draw_table(fig, header, rows, 10.0)
    lowest = min(t.get_position()[1] for t in fig.texts[n0:]) * PAGE_SIZE[1]
    line = 1.45 * TABLE_FONT / 72
    assert table_height(header, rows) == pytest.approx(10.0 - lowest + line, abs=1e-9)


def test_a_table_over_two_pages_splits_its_rows_evenly():
    from reports.document.layout import table_pages

    rows = [(str(i), f"entry {i}") for i in range(80)]     # one page holds about 70
    pages = table_pages(rows, ("n", "text"), title="t")
    counts = [sum(1 for t in p.texts if t.get_text().startswith("entry")) for p in pages]
    assert len(pages) == 2 and sum(counts) == 80 and abs(counts[0] - counts[1]) <= 1


def test_force_axis_limit_clips_only_brief_spikes():
    from reports.figures.plots import force_axis_limit

    t = np.arange(10000) * 1e-3
    calm = 40.0 * np.sin(t)
    kick = calm.copy()
    kick[:3] = [20000.0, -9000.0, 3000.0]                 # a derivative kick at t = 0
    saturated = np.clip(900.0 * np.sin(t), -500.0, 500.0)  # at its limit for a long time
    brief = calm.copy()
    brief[:20] = 500.0                                    # saturated 0.2 % of the run
    lim = force_axis_limit([calm, kick])
    assert lim == pytest.approx(np.quantile(np.abs(kick), 0.995)) and lim < 41.0
    assert force_axis_limit([calm, saturated]) is None      # 500 N is not a spike
    assert force_axis_limit([saturated, kick]) == pytest.approx(500.0)   # the kick clipped
    assert force_axis_limit([calm]) is None
    assert force_axis_limit([calm, brief]) is None         # 500 N within 20 x the rest
    # a run that diverged (its force grows with its state until it stops) sets no range: the
    # completed runs' 40 N do, and its 1e25 N is clipped; with none completed, all set it
    runaway = 40.0 * np.exp(np.linspace(0.0, 57.0, 300))
    assert force_axis_limit([calm, runaway]) is None
    assert force_axis_limit([calm, runaway], completed=[True, False]) == pytest.approx(
        np.quantile(np.abs(calm), 0.995))
    assert force_axis_limit([runaway], completed=[False]) is None
    with pytest.raises(ValueError, match="completed: one flag per run"):
        force_axis_limit([calm, runaway], completed=[True])


def test_chatter_band_for_a_chattering_force_only():
    from reports.figures.plots import chatter_band

    t = np.arange(15000) * 1e-3
    square = 500.0 * np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)   # +-500 N at 1 kHz
    band = chatter_band(t, square)
    assert band is not None
    tb, lo, hi, mean = band
    assert np.all(lo == -500.0) and np.all(hi == 500.0) and np.allclose(mean, 0.0, atol=10)
    assert tb.size == 300 and np.all(np.diff(tb) > 0)
    assert chatter_band(t, 100.0 * np.sin(2 * np.pi * 0.5 * t)) is None


def test_identical_runs_are_drawn_once_and_named_together():
    from analysis import simulate
    from controllers import PID
    from plant import PAPER, CartPole
    from reports.figures.plots import response_figure, same_run

    plant = CartPole(PAPER)
    a = simulate(plant, PID(-200.0, -20.0, -100.0), (0.0, 0.0, 0.3, 0.0), 1.0)
    b = simulate(plant, PID(-200.0, -20.0, -100.0), (0.0, 0.0, 0.3, 0.0), 1.0)
    c = simulate(plant, PID(-300.0, -20.0, -100.0), (0.0, 0.0, 0.3, 0.0), 1.0)
    assert same_run(a, b) and not same_run(a, c)
    fig = response_figure([a, b, c], ["A", "B", "C"])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["A = B", "C"]
    assert len(fig.axes[0].get_lines()) == 2 + 1              # two runs and the zero line


def test_margins_summary_and_appendix_pages_have_no_overlap(paper_margins):
    from reports.pages.margins import margin_appendix_pages, margins_summary_page

    _, results = paper_margins
    _check(margins_summary_page(results + [("MPC", "no linear loop (a nonlinear controller)")]),
           "margins summary")
    for page in margin_appendix_pages(results):
        _check(page, "margins appendix")
