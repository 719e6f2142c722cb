"""The report as a document: a main part that answers, an appendix that holds the rest, an
outline and a contents page whose entries link to their pages.

A report is a sequence of :class:`Section` objects, each a run of pages with a title (its
outline entry) and, optionally, entries below it (a scenario's page inside the appendix's
"Scenarios"). :func:`assemble` lays them out behind the title pages: the main part's
contents (on the title page when they fit; one line per section, each a link to its page),
the main part, an "Appendix" divider that lists the appendix's own contents the same way,
the appendix; it numbers the pages and returns what :func:`reports.document.writer.write_pdf` needs for
the outline and the links.
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass

from reports.document.layout import MARGIN, PAGE_SIZE, number_pages, page_figure
from reports.document.writer import Bookmark, Link

__all__ = ["Section", "Document", "assemble", "MAIN_PAGES"]

#: The most pages of the main part, title and contents included.
MAIN_PAGES = 12
_FONT = 9.0
_LINE = 1.5 * _FONT / 72.0          # in per contents line


@dataclass(frozen=True)
class Section:
    """A run of pages under one outline entry.

    Attributes
    ----------
    title : str
        The entry in the outline and on the contents page.
    pages : tuple of Figure
    entries : tuple of (str, int)
        Entries below it: a title and the index of its page within ``pages``.
    appendix : bool
        Part of the appendix (else of the main part).
    """

    title: str
    pages: tuple
    entries: tuple = ()
    appendix: bool = False

    def __post_init__(self):
        object.__setattr__(self, "pages", tuple(self.pages))
        object.__setattr__(self, "entries", tuple(self.entries))
        if not isinstance(self.title, str) or not self.title:
            raise ValueError(f"title must be a non-empty string, got {self.title!r}")
        for name, k in self.entries:
            if not 0 <= k < len(self.pages):
                raise ValueError(f"entries: {name!r} points at page {k} of a section of "
                                 f"{len(self.pages)} pages")

    @classmethod
    def of_groups(cls, title: str, groups, *, appendix: bool = False) -> "Section":
        """A section of named groups of pages, one entry below it at each group's first
        page (the scenarios: each scenario's pages under its name).

        Parameters
        ----------
        title : str
            The section's entry.
        groups : iterable of (str, list of Figure)
            Each group's name and pages, in order.
        appendix : bool
            Part of the appendix.
        """
        pages, entries = [], []
        for name, group in groups:
            entries.append((name, len(pages)))
            pages.extend(group)
        return cls(title, pages, entries=entries, appendix=appendix)


@dataclass(frozen=True)
class Document:
    """What :func:`assemble` laid out.

    Attributes
    ----------
    pages : tuple of Figure
        Every page, numbered.
    titles : tuple of str
        The section each page belongs to ("Title", "Contents", "Appendix", or a section's
        title).
    bookmarks : tuple of Bookmark
    links : tuple of Link
    main_pages : int
        Pages before the appendix's divider (title and contents included).
    """

    pages: tuple
    titles: tuple
    bookmarks: tuple
    links: tuple
    main_pages: int = 0


def _text_lines(fig, lines, y) -> float:
    W, H = PAGE_SIZE
    for text in lines:
        for part in textwrap.wrap(text, 105) or [""]:
            fig.text(MARGIN / W, y / H, part, fontsize=_FONT, va="top")
            y -= _LINE
        y -= 0.5 * _LINE
    return y


def _draw_rows(fig, rows, y) -> list:
    """Contents lines ``(level, title, page index)`` on ``fig`` from ``y`` (in) down; the
    links' ``(rect, target)``."""
    W, H = PAGE_SIZE
    rects = []
    for level, title, target in rows:
        x = MARGIN + 0.3 * level
        fig.text(x / W, y / H, title, fontsize=_FONT, va="top",
                 weight="bold" if level == 0 else "normal")
        fig.text((W - MARGIN) / W, y / H, str(target + 1), fontsize=_FONT, va="top",
                 ha="right")
        rects.append(((x, y - _LINE + 0.03, W - MARGIN, y + 0.03), target))
        y -= _LINE
    return rects


def _rows_height(rows) -> float:
    return len(rows) * _LINE


def assemble(title_pages, sections, appendix_note: str = "", contents_top=None) -> Document:
    """Lay out the document: title pages, the contents, the main part's sections, the
    appendix's divider (which lists the appendix's contents) and sections; number every
    page; the outline and the contents' links.

    Parameters
    ----------
    title_pages : sequence of Figure
    sections : sequence of Section
        In order; those with ``appendix`` set go after the divider whatever their place.
    appendix_note : str
        The divider's text (what the appendix holds), above its contents.
    contents_top : float or None
        Where (in from the bottom) the first title page leaves room for the contents: drawn
        there when they fit, else on a page of their own after the title pages.

    Returns
    -------
    Document

    See Also
    --------
    reports.document.writer.write_pdf : writes the pages with ``bookmarks`` and ``links``.
    """
    W, H = PAGE_SIZE
    title_pages = list(title_pages)
    main = [s for s in sections if not s.appendix]
    appendix = [s for s in sections if s.appendix]
    head = "Contents (each line links to its page; the PDF's outline holds the same entries)"
    main_h = _rows_height(main) + sum(_rows_height(s.entries) for s in main) + _LINE
    on_title = (contents_top is not None and bool(title_pages)
                and contents_top - 0.35 - main_h >= MARGIN + 0.2)
    own_page = [] if on_title else [page_figure("Contents")]
    k = len(title_pages) + len(own_page)
    main_rows = []
    for s in main:
        main_rows.append((0, s.title, k))
        main_rows += [(1, name, k + j) for name, j in s.entries]
        k += len(s.pages)
    app_rows = []
    divider = []
    if appendix:
        main_rows.append((0, "Appendix", k))
        divider = [page_figure("Appendix")]
        k += 1
        for s in appendix:
            app_rows.append((0, s.title, k))
            app_rows += [(1, name, k + j) for name, j in s.entries]
            k += len(s.pages)
    rects = []
    if on_title:
        fig, y = title_pages[0], contents_top
        fig.text(MARGIN / W, y / H, head, fontsize=10, weight="bold", va="top")
        rects += [(0, r, t) for r, t in _draw_rows(fig, main_rows, y - 0.35)]
    else:
        y = H - MARGIN - 0.7
        rects += [(len(title_pages), r, t)
                  for r, t in _draw_rows(own_page[0], main_rows, y)]
    if divider:
        n_div = k - sum(len(s.pages) for s in appendix) - 1
        y = _text_lines(divider[0], [appendix_note] if appendix_note else [],
                        H - MARGIN - 0.7) - 0.1
        rects += [(n_div, r, t) for r, t in _draw_rows(divider[0], app_rows, y)]
    pages = title_pages + own_page
    titles = ["Title"] * len(title_pages) + ["Contents"] * len(own_page)
    bookmarks = [Bookmark("Title", 0), Bookmark("Contents", len(title_pages) if own_page
                                                else 0)]
    for part in (main, appendix):
        parent = None
        if part is appendix and appendix:
            bookmarks.append(Bookmark("Appendix", len(pages)))
            parent = len(bookmarks) - 1
            pages += divider
            titles += ["Appendix"]
        for s in part:
            start = len(pages)
            bookmarks.append(Bookmark(s.title, start, parent))
            me = len(bookmarks) - 1
            bookmarks += [Bookmark(name, start + j, me) for name, j in s.entries]
            pages += list(s.pages)
            titles += [s.title] * len(s.pages)
    number_pages(pages)
    n_main = len(title_pages) + len(own_page) + sum(len(s.pages) for s in main)
    return Document(pages=tuple(pages), titles=tuple(titles), bookmarks=tuple(bookmarks),
                    links=tuple(Link(p, r, t) for p, r, t in rects), main_pages=n_main)
