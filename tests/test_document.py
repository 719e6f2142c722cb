"""The report as a document: sections, the contents and its links, the outline, one page
size; and the scenario pages' small multiples."""
import io

import numpy as np
import pypdf
import pytest

from analysis.evaluation.trajectory import Trajectory
from reports.document.outline import Section, assemble
from reports.figures.plots import plot_families
from reports.document.layout import PAGE_SIZE, page_figure
from reports.document.writer import Bookmark, Link, write_pdf
from reports.figures.style import controller_style


def _pages(n, name):
    return [page_figure(f"{name} {k}") for k in range(n)]


def _sections():
    return [Section("The answer", _pages(1, "answer")),
            Section("Matrix", _pages(2, "matrix")),
            Section("Scenarios", _pages(3, "scenario"), entries=(("a", 0), ("b", 2)),
                    appendix=True),
            Section("Findings", _pages(1, "findings"), appendix=True)]


def test_the_layout_puts_every_section_where_its_outline_and_links_say():
    title = page_figure("Title")
    doc = assemble([title], _sections(), "what the appendix holds", contents_top=6.0)
    # title (with the contents), answer, 2 matrix, divider, 3 scenarios, findings
    assert doc.titles == ("Title", "The answer", "Matrix", "Matrix", "Appendix", "Scenarios",
                          "Scenarios", "Scenarios", "Findings")
    assert doc.main_pages == 4
    marks = {b.title: b for b in doc.bookmarks}
    assert marks["The answer"].page == 1 and marks["Matrix"].page == 2
    assert marks["Appendix"].page == 4 and marks["Scenarios"].page == 5
    assert marks["b"].page == 7 and doc.bookmarks[marks["b"].parent].title == "Scenarios"
    assert doc.bookmarks[marks["Scenarios"].parent].title == "Appendix"
    # the main contents sit on the title page, the appendix's on its divider
    by_page = {}
    for ln in doc.links:
        by_page.setdefault(ln.page, set()).add(ln.target)
    assert by_page == {0: {1, 2, 4}, 4: {5, 7, 8}}
    texts = [" ".join(t.get_text() for t in fig.texts) for fig in doc.pages]
    assert "page 9 of 9" in texts[-1]


def test_contents_that_do_not_fit_the_title_page_get_their_own():
    doc = assemble([page_figure("Title")], _sections(), contents_top=1.0)
    assert doc.titles[:2] == ("Title", "Contents")
    assert {b.title: b.page for b in doc.bookmarks}["The answer"] == 2
    assert {ln.target for ln in doc.links if ln.page == 1} == {2, 3, 5}


def test_a_section_entry_must_point_inside_it():
    with pytest.raises(ValueError, match="entries"):
        Section("x", _pages(1, "x"), entries=(("beyond", 1),))
    with pytest.raises(ValueError, match="title"):
        Section("", _pages(1, "x"))


def test_a_section_of_groups_points_each_entry_at_its_groups_first_page():
    """Groups of 2 and 3 pages: the pages in order, entries at 0 and 2; an empty group in the
    middle points at the next group's first page, an empty last one is refused (it would
    point past the section)."""
    a, c = _pages(2, "a"), _pages(3, "c")
    sec = Section.of_groups("Scenarios", [("a", a), ("c", c)], appendix=True)
    assert sec.pages == tuple(a + c) and sec.entries == (("a", 0), ("c", 2)) and sec.appendix
    assert Section.of_groups("S", [("a", a), ("b", []), ("c", c)]).entries == (
        ("a", 0), ("b", 2), ("c", 2))
    with pytest.raises(ValueError, match="entries: 'b' points at page 2 of a section of 2"):
        Section.of_groups("S", [("a", a), ("b", [])])


def test_written_pdf_has_one_page_size_the_outline_and_working_links(tmp_path):
    from matplotlib.figure import Figure

    wide = Figure(figsize=(20, 4.5))
    wide.text(0.1, 0.5, "a strip drawn at another size")
    doc = assemble([page_figure("Title")], _sections() + [Section("Wide", [wide],
                                                                  appendix=True)],
                   contents_top=6.0)
    path = write_pdf(tmp_path / "d.pdf", doc.pages, page_size=PAGE_SIZE,
                     bookmarks=doc.bookmarks, links=doc.links, workers=1)
    pdf = pypdf.PdfReader(path)
    sizes = {(round(float(p.mediabox.width)), round(float(p.mediabox.height)))
             for p in pdf.pages}
    assert sizes == {(round(72 * PAGE_SIZE[0]), round(72 * PAGE_SIZE[1]))}
    assert "a strip drawn at another size" in pdf.pages[-1].extract_text()
    refs = [p.indirect_reference for p in pdf.pages]
    got = sorted((0, refs.index(a.get_object()["/Dest"][0]))
                 for a in pdf.pages[0]["/Annots"])
    assert got == sorted((0, ln.target) for ln in doc.links if ln.page == 0)
    flat = []

    def walk(items):
        for it in items:
            if isinstance(it, list):
                walk(it)
            else:
                flat.append((it.title, pdf.get_destination_page_number(it)))
    walk(pdf.outline)
    assert flat == [(b.title, b.page) for b in doc.bookmarks]


def test_the_writer_refuses_a_bad_outline_or_link(tmp_path):
    pages = _pages(2, "p")
    with pytest.raises(ValueError, match="bookmarks\\[0\\].page"):
        write_pdf(tmp_path / "x.pdf", pages, bookmarks=[Bookmark("a", 2)])
    with pytest.raises(ValueError, match="parent"):
        write_pdf(tmp_path / "x.pdf", pages, bookmarks=[Bookmark("a", 0, 0)])
    with pytest.raises(ValueError, match="links\\[0\\]"):
        write_pdf(tmp_path / "x.pdf", pages, links=[Link(0, (0, 0, 1, 1), 5)])
    with pytest.raises(ValueError, match="page_size"):
        write_pdf(tmp_path / "x.pdf", pages, page_size=(0, 3))
    assert not (tmp_path / "x.pdf").exists()


def _run(theta, x=None, u=0.0):
    n = len(theta)
    t = np.linspace(0.0, 1.0, n)
    s = np.zeros((n, 4))
    s[:, 2] = theta
    s[:, 0] = 0.0 if x is None else x
    return Trajectory(t=t, s=s, u=np.full(n - 1, u), completed=True, message="")


def test_small_multiples_group_families_and_keep_each_controllers_look():
    fig = page_figure("runs")
    runs = [_run(np.linspace(0.3, 0.0, 50)), _run(np.linspace(0.2, 0.0, 50)),
            _run(np.linspace(0.1, 0.0, 50)), _run(np.linspace(0.15, 0.0, 50))]
    rows = plot_families(fig.subfigures(1, 1), runs, ["PID", "LQR", "MPC", "LQR-fc"])
    assert len(rows) == 3                       # PID, LQR/LQG, MPC
    lqr_row = rows[1][0]
    lines = [ln for ln in lqr_row.get_lines() if ln.get_label() in ("LQR", "LQR-fc")]
    assert {ln.get_label() for ln in lines} == {"LQR", "LQR-fc"}
    for ln in lines:
        assert ln.get_color() == controller_style(ln.get_label())["color"]
    # identical runs are drawn once, named together
    rows = plot_families(page_figure("x").subfigures(1, 1), [runs[2], runs[2]],
                         ["LQR", "LQR-fc"])
    assert [ln.get_label() for ln in rows[0][0].get_lines()
            if not ln.get_label().startswith("_")] == ["LQR = LQR-fc"]


def test_a_rod_that_turns_over_is_drawn_wrapped():
    theta = np.linspace(np.pi, 3 * np.pi + 0.5, 200)     # more than one turn
    rows = plot_families(page_figure("x").subfigures(1, 1), [_run(theta)], ["SwingUp"])
    ax = rows[0][0]
    y = np.concatenate([ln.get_ydata() for ln in ax.get_lines() if ln.get_label() ==
                        "SwingUp"]).astype(float)
    y = y[np.isfinite(y)]
    assert y.min() >= -np.pi and y.max() < np.pi
    assert ax.get_ylim()[1] == pytest.approx(1.05 * np.pi)
    with pytest.raises(ValueError, match="labels"):
        plot_families(page_figure("x").subfigures(1, 1), [_run(theta)], ["a", "b"])
    with pytest.raises(TypeError, match="trajectories"):
        plot_families(page_figure("x").subfigures(1, 1), [], [])


def test_rows_whose_forces_differ_twentyfold_get_force_axes_of_their_own():
    """A 40 kN chatter beside a 7 N swing-up: each row's force axis spans its own runs
    (more than 20 times apart); within 20 times the rows share one axis."""
    theta = np.linspace(0.3, 0.0, 50)
    big, small = _run(theta, u=40_000.0), _run(theta, u=7.0)
    rows = plot_families(page_figure("x").subfigures(1, 1), [big, small], ["PID", "SwingUp"])
    (_, _, u_pid), (_, _, u_swing) = rows
    assert u_pid.get_ylim()[1] >= 40_000.0 and u_swing.get_ylim()[1] < 10.0
    assert u_swing.get_ylim()[1] >= 7.0
    rows = plot_families(page_figure("x").subfigures(1, 1), [_run(theta, u=100.0), small],
                         ["PID", "SwingUp"])
    assert rows[0][2].get_ylim() == rows[1][2].get_ylim()
    assert rows[0][2].get_ylim()[1] >= 100.0
    # a row of its own clips a diverged run at its completed runs' range
    n = 50
    blown = Trajectory(t=np.linspace(0.0, 0.2, n), s=np.zeros((n, 4)),
                       u=np.geomspace(1.0, 1e25, n - 1), completed=False, message="diverged")
    calm = _run(theta, u=40.0)
    rows = plot_families(page_figure("x").subfigures(1, 1), [big, calm, blown],
                         ["PID", "LQG", "LQR"])
    assert rows[1][2].get_ylim() == pytest.approx((-44.0, 44.0))
