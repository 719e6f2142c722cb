"""The comparison report: pages and titles as declared, real text holding the table's values,
portrait pages for tables, atomic writing (no partial PDF, no temporary file), the CLI."""
import re

import pypdf
import pytest
from matplotlib.backends.backend_pdf import PdfPages

from analysis.experiments.compare import format_value
from analysis.scenarios.scenario import Scenario
from analysis.experiments.lineup import standard_controllers
from reports.cli import main
import reports.pages.comparison as comparison
from reports.pages.comparison import BuildSettings, build_report
from reports.document.outline import MAIN_PAGES
from reports.pages.scenarios import SCENARIO_COLUMNS
from reports.document.layout import PAGE_SIZE, draw_table, page_figure, table_pages

TINY = (Scenario(name="tiny upright", s0=(0.0, 0.0, 0.2, 0.0), t_final=1.5, track=3.0,
                 description="A short balancing run for the tests."),
        Scenario(name="tiny hanging", s0=(0.0, 0.0, 3.141592653589793, 0.0), t_final=1.0,
                 description="From hanging: the PID must fail with a reason."))


def _norm(text):
    return " ".join(text.split())


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "comparison.pdf"
    res = build_report(out, scenarios=TINY, quick=True, progress=False,
                       settings=BuildSettings(preview=out.with_name("preview.png")))
    return res, pypdf.PdfReader(out)


def test_pages_sections_contents_and_outline_are_what_the_builder_declares(report):
    res, pdf = report
    assert len(pdf.pages) == len(res.pages) == len(res.sections)
    texts = [_norm(p.extract_text()) for p in pdf.pages]
    for i, (title, text) in enumerate(zip(res.pages, texts)):
        assert _norm(title) in text, f"page {i + 1}: {title!r} not found"
        assert f"page {i + 1} of {len(res.pages)}" in text
        assert "Traceback" not in text and "Error:" not in text, f"page {i + 1}"
    # the main part answers in at most MAIN_PAGES pages, then the appendix's divider
    assert res.main_pages <= MAIN_PAGES
    assert res.sections[res.main_pages] == "Appendix"
    assert set(res.sections[:res.main_pages]) >= {"Title", "The answer", "Limitations"}
    first = {}
    for i, s in enumerate(res.sections):
        first.setdefault(s, i)
    # the contents (on the title page when they fit there) list the main part's sections,
    # the appendix's divider the appendix's, each with its first page; each line links there
    contents = [i for i, s in enumerate(res.sections) if s == "Contents"] or [0]
    contents.append(res.main_pages)
    text = " ".join(texts[i] for i in contents)
    for s, i in first.items():
        if s not in ("Title", "Contents"):
            assert f"{s} {i + 1}" in text, s
    refs = [p.indirect_reference for p in pdf.pages]
    targets = {refs.index(annot.get_object()["/Dest"][0])
               for i in contents for annot in pdf.pages[i].get("/Annots", [])}
    assert targets >= {i for s, i in first.items() if s not in ("Title", "Contents")}
    # the outline: every section, and every scenario under "Scenarios"
    outline, names = {}, []

    def walk(items, parent=None):
        for it in items:
            if isinstance(it, list):
                walk(it, names[-1])
            else:
                names.append(it.title)
                outline[it.title] = (pdf.get_destination_page_number(it), parent)
    walk(pdf.outline)
    for s, i in first.items():
        assert outline[s][0] == i, s
    for sc in TINY:
        page, parent = outline[sc.name]
        assert parent == "Scenarios" and res.pages[page] == f"Scenario: {sc.name}"
    # each scenario once
    assert [t for t in res.pages if t.startswith("Scenario: ")
            and not t.endswith("metrics")] == ["Scenario: tiny upright",
                                               "Scenario: tiny hanging"]


def test_the_text_holds_every_metric_of_the_tables(report):
    res, pdf = report
    cmp = res.comparison
    assert cmp.controllers == ("PID", "PID-RMSE", "LQR") + tuple(
        n for n in ("LQR-fc", "LQG", "MPC-track", "SwingUp") if n in cmp.controllers)
    texts = [p.extract_text() for p in pdf.pages]
    for sc in TINY:
        page = " ".join(t for t, title in zip(texts, res.pages)
                        if title.startswith(f"Scenario: {sc.name}"))
        flat = _norm(page)
        for row in cmp.rows_for(sc.name):
            for col in SCENARIO_COLUMNS:
                if col == "reason":
                    continue
                cell = format_value(col, getattr(row, col))
                if not cell:                # an empty "same run as": nothing to find
                    continue
                assert re.search(rf"(^|\s){re.escape(cell)}(\s|$)", flat), (sc.name, col, cell)
    hanging = cmp.row("tiny hanging", "PID")
    assert not hanging.success and "not balanced" in hanging.reason


def test_table_pages_are_portrait_and_findings_are_generated(report):
    res, pdf = report
    w, h = (72 * v for v in PAGE_SIZE)
    for page in pdf.pages:                  # one page size, every page
        box = page.mediabox
        assert float(box.width) == pytest.approx(w, abs=1)
        assert float(box.height) == pytest.approx(h, abs=1)
    findings = _norm(" ".join(p.extract_text() for p, t in zip(pdf.pages, res.pages)
                              if t.startswith("Findings")))
    counted = res.comparison.counted()
    n_ok = sum(r.success for r in counted)
    assert f"{len(res.comparison.rows)} runs" in findings
    n_sc = len(res.comparison.counted_scenarios())
    assert (f"{n_ok} of the {len(counted)} judged runs of the {n_sc} counted scenarios "
            "succeed") in findings
    # repeated runs are named and count for each: SwingUp never swings from 0.2 rad
    assert res.comparison.row("tiny upright", "SwingUp").same_as == "LQR-fc"
    assert "SwingUp repeats LQR-fc in 1 scenario(s)" in findings
    assert res.comparison.row("tiny upright", "SwingUp") in counted
    # the findings open with the three that matter most: every controller's score over the
    # counted scenarios; the results matrix holds the same scores
    for name in res.comparison.controllers:
        assert f"{name} {res.comparison.score(name).text()}" in findings
    assert "1. Successes over the same" in findings
    matrix = _norm(" ".join(p.extract_text() for p, s in zip(pdf.pages, res.sections)
                            if s == "Results matrix"))
    assert all(res.comparison.score(n).text() in matrix for n in res.comparison.controllers)
    assert "Scenario tiny upright (track |x| <= 3 m)" in findings
    assert res.preview.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names = [n for n, _ in res.timings]
    assert "simulations (compare)" in names and "render and write PDF" in names
    assert all(t >= 0 for _, t in res.timings)


def test_tables_refuse_unreadable_fonts_and_split_long_tables():
    with pytest.raises(ValueError, match="7 pt"):
        draw_table(page_figure("x"), ["a"], [["1"]], top=10.0, fontsize=6.5)
    rows = [[str(i), f"{i * 0.5:.2f}", "word " * 12] for i in range(150)]
    pages = table_pages(rows, ["n", "value", "text"], title="Long")
    assert len(pages) > 2
    assert all(tuple(p.get_size_inches()) == PAGE_SIZE for p in pages)
    assert pages[1].texts[0].get_text() == "Long (continued)"


def _interrupt(monkeypatch, target, name):
    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(target, name, boom)


def test_an_interrupted_section_leaves_no_file(tmp_path, monkeypatch):
    out = tmp_path / "comparison.pdf"
    _interrupt(monkeypatch, comparison, "margins_of")
    with pytest.raises(KeyboardInterrupt):
        build_report(out, scenarios=TINY[:1], quick=True, controllers=["PID", "LQR"],
                     progress=False)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_write_keeps_the_old_pdf_and_leaves_no_temporary(tmp_path,
                                                                       monkeypatch):
    out = tmp_path / "comparison.pdf"
    out.write_bytes(b"%PDF-old")
    calls = []
    real = PdfPages.savefig

    def savefig(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(PdfPages, "savefig", savefig)
    with pytest.raises(KeyboardInterrupt):
        build_report(out, scenarios=TINY[:1], quick=True, controllers=["PID", "LQR"],
                     progress=False)
    assert len(calls) == 3
    assert [p.name for p in tmp_path.iterdir()] == ["comparison.pdf"]
    assert out.read_bytes() == b"%PDF-old"


def _suite(tmp_path):
    folder = tmp_path / "suite"
    folder.mkdir()
    for i, sc in enumerate(TINY):
        (folder / f"{i}.toml").write_text(sc.to_toml())
    return folder


def test_cli_compare_prints_the_table_and_writes_csv(tmp_path, capsys):
    csv_path = tmp_path / "out.csv"
    rc = main(["compare", "--scenarios", str(_suite(tmp_path)), "--controllers", "PID",
               "LQR", "--csv", str(csv_path), "--quiet", "--workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "tiny upright" in out and "tiny hanging" in out and "RMSE" in out
    assert "of 4 runs succeed" in out
    assert csv_path.read_text().count("\n") == 5


@pytest.mark.parametrize("argv,message", [
    (["compare", "--controllers", "Bang-Bang"], "unknown controller 'Bang-Bang'"),
    (["compare", "--only", "nowhere"], "no scenario named 'nowhere'"),
    (["compare", "--csv", "out.txt"], "--csv must end in .csv"),
    (["report", "--out", "report.txt"], "--out must end in .pdf"),
    (["report", "--preview", "p.jpg"], "--preview must end in .png"),
    (["report", "--scenarios", "no/such/place"], "no such scenario"),
    (["report", "--out", "/proc/report.pdf"], "--out /proc/report.pdf: cannot write"),
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_cli_help_explains_every_option(capsys):
    from reports.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for cmd in ("compare", "report"):
        actions = [a for a in sub.choices[cmd]._actions if a.dest != "help"]
        assert len(actions) >= 5
        for action in actions:
            assert action.help and len(action.help) > 10, (cmd, action.dest)
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        text = capsys.readouterr().out
        assert all(a.option_strings[0] in text for a in actions)


def test_cli_report_quick(tmp_path, capsys):
    out = tmp_path / "r.pdf"
    rc = main(["report", "--quick", "--scenarios", str(_suite(tmp_path)), "--out", str(out),
               "--controllers", "PID", "LQR", "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0 and "render and write PDF" in text and "wrote" in text
    assert len(pypdf.PdfReader(out).pages) > 5


def test_mpc_solve_time_page_and_finding_appear_when_a_solver_ran():
    from analysis.experiments.compare import compare
    from tests.test_compare import _solver_factory

    sc = Scenario(name="solver run", s0=(0.0, 0.0, 0.1, 0.0), t_final=1.0)
    cmp = compare({"solver": _solver_factory, "PID": standard_controllers(
        None, names=["PID"])["PID"]}, [sc], progress=False)
    from reports.pages.mpc import mpc_pages

    main, appendix = mpc_pages(cmp)
    # one run: its solve times fit the page under the summary (many runs: the appendix)
    assert len(main) == 1 and appendix == []
    assert "Every run (ms per controller sample)" in " ".join(t.get_text()
                                                              for t in main[0].texts)
    text = " ".join(t.get_text() for page in main + appendix for t in page.texts)
    assert text.startswith("MPC solve times")
    row = cmp.row("solver run", "solver")
    for col in ("solve_time_median", "solve_time_p95", "solve_time_max", "fallbacks"):
        assert format_value(col, getattr(row, col)) in text
    assert "PID" not in text.split("fallbacks")[-1]           # only runs with a solve time
    said = " ".join(comparison.findings(cmp, None, {}))
    assert f"slowest solve took {1e3 * row.solve_time_max:.3g} ms (solver in solver run)" in said
    assert mpc_pages(compare({"PID": standard_controllers(
        None, names=["PID"])["PID"]}, [sc], progress=False)) == ([], [])
