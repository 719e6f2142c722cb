"""The README and every page of ``docs/``: their Python blocks run as written, and they stay
what they promise (a short README, an index of every page, every subcommand documented).

Each page's ``python`` blocks run in order in one fresh namespace per page (a page is one
reader's session). A page is found by the glob ``docs/*.md``, so a page added later is tested
without a change here; a page whose blocks take more than a few seconds says so with the line
``<!-- test: slow -->`` and its test is marked ``slow``. Every fenced block names its language
(``python`` runs; ``console``, ``text``, ``toml`` do not), so no Python example is skipped by
an unlabelled fence. Calling a deprecated name from a page is an error.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = [README] + sorted(DOCS.glob("*.md"))
SLOW_MARK = "<!-- test: slow -->"
FENCE = re.compile(r"^```(.*)$", flags=re.M)


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def page_id(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def page_params():
    for page in PAGES:
        marks = [pytest.mark.slow] if SLOW_MARK in page.read_text() else []
        yield pytest.param(page, marks=marks, id=page_id(page))


@pytest.mark.parametrize("page", page_params())
def test_python_blocks_run(page, capsys, tmp_path, monkeypatch):
    """Every python block of the page runs, in order, in the page's own namespace (from a
    scratch directory: a block that writes a file writes it there)."""
    monkeypatch.chdir(tmp_path)
    name = "docs_" + re.sub(r"\W", "_", page.stem)
    namespace = {"__name__": name}
    with warnings.catch_warnings():
        # a deprecated name the page itself calls (the warning is attributed to the page)
        warnings.filterwarnings("error", category=DeprecationWarning, module=name)
        for i, code in enumerate(python_blocks(page.read_text())):
            exec(compile(code, f"{page_id(page)} (python block {i + 1})", "exec"), namespace)
    if page == README:
        assert "-308.08" in capsys.readouterr().out      # the tuned gains printed by the tour


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_fences_name_their_language(page):
    fences = FENCE.findall(page.read_text())
    assert len(fences) % 2 == 0, f"{page_id(page)}: an unclosed code fence"
    openings = fences[0::2]
    assert all(lang.strip() for lang in openings), \
        f"{page_id(page)}: a code fence without a language (python, console, text, toml)"


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines (at most 200)"
    assert python_blocks(README.read_text())


def test_readme_setup_commands():
    """The two set-up commands, exactly as CI (``.ci/run``) and the main job run them."""
    text = README.read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[test]" && pytest' in ci
    assert 'pip install -e ".[test]" && pytest' in text
    assert 'pip install -e . && cartpole report' in text
    assert '`cartpole reproduce`' in text


def test_readme_synopsis_names_every_subcommand():
    from reports.cli import SUBCOMMANDS
    text = README.read_text()
    missing = [c for c in SUBCOMMANDS if not re.search(rf"^cartpole {c} ", text, flags=re.M)]
    assert not missing, f"README's command-line synopsis lacks {missing}"


def test_cli_page_documents_every_option():
    """docs/cli.md names every option of every subcommand (a new flag is documented)."""
    from reports.cli import build_parser
    text = (DOCS / "cli.md").read_text()
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    missing = []
    for command, subparser in sub.choices.items():
        for action in subparser._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help" \
                        and not re.search(rf"{re.escape(option)}(?![\w-])", text):
                    missing.append(f"{command} {option}")
    assert not missing, f"docs/cli.md does not mention {missing}"


def test_index_lists_every_page():
    index = (DOCS / "index.md").read_text()
    linked = set(re.findall(r"\]\(([\w.-]+\.md)(?:#[\w-]+)?\)", index))
    pages = {p.name for p in DOCS.glob("*.md")} - {"index.md"}
    assert pages <= linked, f"docs/index.md does not list {sorted(pages - linked)}"
    readme_links = set(re.findall(r"\]\(docs/([\w.-]+\.md)\)", README.read_text()))
    assert "index.md" in readme_links


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_relative_links_resolve(page):
    """A link to a file of the project points at a file that exists (``docs/gymnasium.md``,
    the Gymnasium env's own page, is listed by the index before it is written: it is the one
    link allowed to wait for its page)."""
    text = page.read_text()
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://|#", target):
            continue
        path = (page.parent / target.split("#")[0]).resolve()
        if path == DOCS / "gymnasium.md":
            continue
        assert path.exists(), f"{page_id(page)} links to {target}, which does not exist"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_no_machine_paths(page):
    """The documentation speaks of the project only: no absolute paths of one machine."""
    hits = re.findall(r"(?<![\w.~])/(?:work|tmp|home|root|Users)/\S*", page.read_text())
    assert not hits, f"{page_id(page)} names machine paths: {hits}"
