"""The report's PDF writer: the pages rendered in parallel (forked workers, merged with pypdf)
are the pages rendered one by one: same count, same text on every page, same metadata, the
text still TrueType; a page a worker fails to draw is drawn by the parent; small documents
and one core render serially; nothing is left behind."""
import multiprocessing
import os

import numpy as np
import pypdf
import pytest
from matplotlib.lines import Line2D

from reports.figures.plots import plot_response
from reports.document.layout import page_figure, table_pages, text_page
from reports.document.writer import PARALLEL_MIN_PAGES, render_workers, write_pdf

FORK = "fork" in multiprocessing.get_all_start_methods()
META = {"Title": "cart-pole controller comparison", "Creator": "cartpole report"}


def _pages():
    """Pages of unequal cost: tables, text, and a plot of a long trajectory."""
    from analysis import simulate
    from controllers import PID
    from plant import PAPER, CartPole

    pages = []
    for k in range(4):
        rows = [[f"r{k}.{i}", f"{i * 0.125 + k:.4f}", "a few words " * (1 + i % 3)]
                for i in range(30)]
        pages += table_pages(rows, ["row", "value", "text"], title=f"Table {k}",
                             note=f"note {k}")
    pages += text_page("Findings", [f"Sentence number {i} of the findings." for i in range(60)])
    traj = simulate(CartPole(PAPER), PID(-200.0, -20.0, -100.0), [0, 0, 0.3, 0], 3.0)
    fig = page_figure("Scenario: plot", "a response")
    plot_response(fig.subfigures(1, 1), [traj], ["PID"])
    pages.append(fig)
    for i, p in enumerate(pages):
        p.text(0.5, 0.008, f"page {i + 1} of {len(pages)}", fontsize=7)
    return pages


def _fonts(reader):
    """Subtypes of the fonts the pages use, and of their descendants."""
    out = set()
    for page in reader.pages:
        fonts = page["/Resources"].get("/Font", {})
        for ref in fonts.values():
            font = ref.get_object()
            out.add(str(font["/Subtype"]))
            for d in font.get("/DescendantFonts", []):
                out.add(str(d.get_object()["/Subtype"]))
    return out


@pytest.mark.skipif(not FORK, reason="parallel rendering needs fork")
def test_parallel_pdf_has_the_serial_pages_text_and_metadata(tmp_path):
    pages = _pages()
    assert render_workers(len(pages), 2) == 2
    serial = write_pdf(tmp_path / "serial.pdf", pages, META, workers=1)
    parallel = write_pdf(tmp_path / "parallel.pdf", pages, META, workers=2)
    a, b = pypdf.PdfReader(serial), pypdf.PdfReader(parallel)
    assert len(a.pages) == len(b.pages) == len(pages)
    for i, (pa, pb) in enumerate(zip(a.pages, b.pages)):
        text = pa.extract_text()
        assert text == pb.extract_text(), f"page {i + 1}"
        assert f"page {i + 1} of {len(pages)}" in text         # in page order
        assert pa.mediabox == pb.mediabox
    for key in ("/Title", "/Creator", "/Producer"):
        assert a.metadata[key] == b.metadata[key]
    assert b.metadata["/Title"] == META["Title"]
    # TrueType text (type 42: a Type0 font over a CIDFontType2), as the serial writer's
    assert _fonts(b) == _fonts(a) and "/CIDFontType2" in _fonts(b)
    assert sorted(os.listdir(tmp_path)) == ["parallel.pdf", "serial.pdf"]


class _ChildFails(Line2D):
    """A line that refuses to draw outside the process that made it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.owner = os.getpid()

    def draw(self, renderer):
        if os.getpid() != self.owner:
            raise RuntimeError("not drawn in a worker")
        super().draw(renderer)


@pytest.mark.skipif(not FORK, reason="parallel rendering needs fork")
def test_a_page_a_worker_cannot_draw_is_drawn_by_the_parent(tmp_path):
    pages = [page_figure(f"Page {i}") for i in range(PARALLEL_MIN_PAGES + 4)]
    for fig in pages:
        fig.add_artist(_ChildFails([0.1, 0.9], [0.5, 0.5], transform=fig.transFigure))
    out = write_pdf(tmp_path / "out.pdf", pages, META, workers=2)
    texts = [p.extract_text() for p in pypdf.PdfReader(out).pages]
    assert [t.split()[-1] for t in texts] == [str(i) for i in range(len(pages))]


def test_few_pages_one_core_or_one_worker_render_serially(monkeypatch):
    assert render_workers(PARALLEL_MIN_PAGES - 1, 2) == 1
    assert render_workers(100, 1) == 1
    if FORK:
        assert render_workers(PARALLEL_MIN_PAGES, 4) == 4
        assert render_workers(PARALLEL_MIN_PAGES, None) == min(
            PARALLEL_MIN_PAGES, len(os.sched_getaffinity(0)))
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers"):
            render_workers(10, bad)
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    assert render_workers(100, 4) == 1                  # no fork here: this process only


def test_an_error_while_rendering_leaves_no_file(tmp_path):
    pages = [page_figure(f"Page {i}") for i in range(PARALLEL_MIN_PAGES + 1)]
    pages[3].text(0.5, 0.5, "$\\frac{$", usetex=False)      # unparsable mathtext
    with pytest.raises(ValueError):
        write_pdf(tmp_path / "out.pdf", pages, META, workers=2)
    assert os.listdir(tmp_path) == []


def test_long_lines_are_decimated_to_the_envelope_keeping_the_extremes():
    from reports.figures.plots import MAX_POINTS, envelope

    t = np.linspace(0.0, 15.0, 15001)
    y = np.sin(3 * t) + 0.01 * np.cos(400 * t)
    y[7777] = 5.0                                   # a one-sample spike
    tt, yy = envelope(t, y)
    assert tt.size <= MAX_POINTS + 8 <= 2100
    assert yy.max() == 5.0 and yy.min() == y.min()
    assert np.all(np.diff(tt) >= 0)
    fig = page_figure("x")
    from analysis.evaluation.trajectory import Trajectory

    traj = Trajectory(t=t, s=np.column_stack([t, t, y, t]), u=y[:-1])
    axes = plot_response(fig.subfigures(1, 1), [traj])
    assert all(len(line.get_xdata()) <= MAX_POINTS + 8 for ax in axes for line in ax.lines)
