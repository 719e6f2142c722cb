"""Printable pages: portrait A4 with real text, a title and subtitle, tables split over
pages, text pages and page numbers.

Every page of the report is made here (:func:`page_figure`) at :data:`PAGE_SIZE`; the figure
modules draw into the space these pages leave (:func:`header_depth`, :data:`MARGIN`).
"""
from __future__ import annotations

import math
import textwrap
from typing import Sequence

from matplotlib.figure import Figure

#: Portrait A4 in inches (printable on Letter too: the margins absorb the difference).
PAGE_SIZE = (8.27, 11.69)
#: Page margin (in).
MARGIN = 0.6
#: Font size of table cells (pt); never below 7 so a printed page stays readable.
TABLE_FONT = 7.5
_CHAR_W = 0.6          # DejaVu Sans Mono advance per point of font size
_LINE_H = 1.45         # line height per point of font size
_GAP = 3               # characters between table columns


#: The most lines a page's subtitle takes (a scenario's description is never cut shorter).
SUBTITLE_LINES = 9
_TITLE_LINE = 1.2 * 11 / 72         # in per title line (11 pt, line spacing 1.2)
_SUBTITLE_LINE = 1.3 * 8 / 72       # in per subtitle line (8 pt, line spacing 1.3)


def _header_lines(title: str, subtitle: str) -> tuple[int, int]:
    """Lines of the title (at most 2) and of the subtitle (at most :data:`SUBTITLE_LINES`) as
    drawn."""
    return (min(2, len(textwrap.wrap(title, 80)) or 1),
            min(SUBTITLE_LINES, len(textwrap.wrap(subtitle, 125))) if subtitle else 0)


def header_depth(title: str, subtitle: str = "") -> float:
    """How far below the page's top edge (in) the title and subtitle of :func:`page_figure`
    end, with the gap a table leaves under them (0.45 in under a one-line title, 0.65 in
    under a one-line title and a one-line subtitle)."""
    n_t, n_s = _header_lines(title, subtitle)
    extra = (n_t - 1) * _TITLE_LINE
    if not n_s:
        return MARGIN + 0.45 + extra
    return MARGIN + 0.3 + extra + n_s * _SUBTITLE_LINE + 0.206


def page_figure(title: str, subtitle: str = "") -> Figure:
    """An empty portrait A4 page with its title (and an optional subtitle) as real text."""
    fig = Figure(figsize=PAGE_SIZE)
    lines = textwrap.wrap(title, 80) or [""]
    fig.text(MARGIN / PAGE_SIZE[0], 1 - (MARGIN - 0.15) / PAGE_SIZE[1], "\n".join(lines[:2]),
             fontsize=11, weight="bold", va="top", ha="left", linespacing=1.2)
    if subtitle:
        n_t, _ = _header_lines(title, subtitle)
        fig.text(MARGIN / PAGE_SIZE[0],
                 1 - (MARGIN + 0.3 + (n_t - 1) * _TITLE_LINE) / PAGE_SIZE[1],
                 "\n".join(textwrap.wrap(subtitle, 125)[:SUBTITLE_LINES]), fontsize=8, va="top",
                 ha="left", color="0.25", linespacing=1.3)
    return fig


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace("%", ""))
        return True
    except ValueError:
        return cell in ("-", "inf", "-inf", "n/a")


def _wrap(cell: str, width: int) -> list[str]:
    """``cell`` wrapped to ``width`` characters at spaces and after hyphens only (a word is
    never cut: :func:`_widths` gives every column at least its longest word)."""
    lines = []
    for part in str(cell).split("\n"):
        lines += textwrap.wrap(part, width, break_long_words=False,
                               break_on_hyphens=True) or [""]
    return lines


def _longest_word(cell: str) -> int:
    """The widest piece of ``cell`` that :func:`_wrap` cannot break (a word, or the part of
    a hyphenated word up to and including its hyphen)."""
    pieces = textwrap.TextWrapper(break_on_hyphens=True)._split(str(cell))
    return max((len(p.strip()) for p in pieces), default=0)


def _layout(header, rows, avail_chars):
    """``(widths, gap)``: column widths (chars) and the gap between columns fitting
    ``avail_chars``. The widest columns are wrapped first, to no fewer than 20 characters;
    then the gap narrows from 3 to 2; then columns wrap down to 10 characters; ``None``
    when nothing fits."""
    for gap, floor in ((_GAP, 20), (2, 20), (2, 10)):   # wrap text to 20 chars before 10
        widths = _widths(header, rows, avail_chars, gap, floor)
        if widths is not None:
            return widths, gap
    return None


def _widths(header, rows, avail_chars, gap, floor):
    # a header wraps at its spaces: its longest word is the least it needs
    widths = [max([max(len(w) for w in str(h).split() or [""])]
                  + [len(str(r[j])) for r in rows]) for j, h in enumerate(header)]
    # no column narrower than its longest unbreakable word (nor than the floor)
    least = [min(widths[j], max([floor, _longest_word(h)]
                                + [_longest_word(r[j]) for r in rows]))
             for j, h in enumerate(header)]

    def total():
        return sum(widths) + gap * (len(widths) - 1)

    while total() > avail_chars:
        free = [j for j in range(len(widths)) if widths[j] > least[j]]
        if not free:
            return None
        i = max(free, key=lambda j: widths[j])
        widths[i] = max(least[i], widths[i] - (total() - avail_chars))
    return widths


def _column_groups(header, rows, avail_chars):
    """Split the columns into groups that fit (the first column repeated in each)."""
    n = len(header)
    groups, start = [], 1
    while start < n:
        end = start + 1
        while end < n and _layout([header[0], *header[start:end + 1]],
                                  [[r[0], *r[start:end + 1]] for r in rows],
                                  avail_chars) is not None:
            end += 1
        groups.append([0, *range(start, end)])
        start = end
    return groups or [[0]]


def table_height(header, rows, fontsize: float = TABLE_FONT) -> float:
    """The height (in) :func:`draw_table` needs for the whole table on a portrait A4 page
    (``inf`` when it is too wide and must be split into column groups).

    Parameters
    ----------
    header : sequence of str
    rows : sequence of sequence of str
    fontsize : float
        Cell font size (pt).
    """
    char_in = _CHAR_W * fontsize / 72.0
    line_in = _LINE_H * fontsize / 72.0
    header = [str(h) for h in header]
    rows = [[str(c) for c in r] for r in rows]
    fit = _layout(header, rows, int((PAGE_SIZE[0] - 2 * MARGIN) / char_in))
    if fit is None:
        return math.inf
    widths = fit[0]
    return sum(max(len(_wrap(c, w)) for c, w in zip(cells, widths)) * line_in
               for cells in [header, *rows])


def draw_table(fig: Figure, header, rows, top: float, bottom: float = MARGIN,
               fontsize: float = TABLE_FONT) -> int:
    """Draw as many rows as fit between ``top`` and ``bottom`` (inches from the page's
    bottom edge) as real text; return how many were drawn.

    Parameters
    ----------
    fig : Figure
        A page from :func:`page_figure`.
    header : sequence of str
    rows : sequence of sequence of str
        Cells; numbers are right-aligned, text left-aligned, long text wrapped.
    top, bottom : float
        Vertical extent (in).
    fontsize : float
        Cell font size (pt), >= 7.
    """
    if fontsize < 7:
        raise ValueError(f"fontsize must be >= 7 pt for a printable table, got {fontsize}")
    W, H = fig.get_size_inches()
    char_in = _CHAR_W * fontsize / 72.0
    line_in = _LINE_H * fontsize / 72.0
    avail = int((W - 2 * MARGIN) / char_in)
    header = [str(h) for h in header]
    rows = [[str(c) for c in r] for r in rows]
    fit = _layout(header, rows, avail)
    if fit is None:
        raise ValueError("the table is too wide for the page; split its columns first "
                         "(table_pages does)")
    widths, gap = fit
    xs = [MARGIN]
    for w in widths[:-1]:
        xs.append(xs[-1] + (w + gap) * char_in)
    numeric = [all(_is_number(r[j]) for r in rows) if rows else False
               for j in range(len(header))]
    y = top
    kw = dict(fontsize=fontsize, family="DejaVu Sans Mono", va="top")

    def line(cells, weight="normal"):
        nonlocal y
        wrapped = [_wrap(c, w) for c, w in zip(cells, widths)]
        height = max(len(w) for w in wrapped) * line_in
        if y - height < bottom:
            return False
        for j, (lines, x, w) in enumerate(zip(wrapped, xs, widths)):
            for k, text in enumerate(lines):
                right = numeric[j]
                fig.text((x + (w * char_in if right else 0)) / W, (y - k * line_in) / H,
                         text, ha="right" if right else "left", weight=weight, **kw)
        y -= height
        return True

    line(header, weight="bold")
    fig.add_artist(_rule(fig, MARGIN, W - MARGIN, y + 0.2 * line_in))
    drawn = 0
    for r in rows:
        y_before = y
        if not line(r):
            break
        if drawn % 2 == 1:
            fig.add_artist(_band(fig, y, y_before))
        drawn += 1
    return drawn


def _rule(fig, x0, x1, y):
    from matplotlib.lines import Line2D

    W, H = fig.get_size_inches()
    return Line2D([x0 / W, x1 / W], [y / H, y / H], lw=0.6, color="0.3",
                  transform=fig.transFigure)


def _band(fig, y0, y1):
    from matplotlib.patches import Rectangle

    W, H = fig.get_size_inches()
    return Rectangle((MARGIN / W, y0 / H), (W - 2 * MARGIN) / W, (y1 - y0) / H,
                     transform=fig.transFigure, color="0.93", zorder=-1, lw=0)


def table_pages(rows: Sequence[Sequence[str]], header: Sequence[str], title: str = "",
                note: str = "", fontsize: float = TABLE_FONT) -> list[Figure]:
    """A table on as many portrait A4 pages as it needs, readable when printed.

    Columns keep their natural width where they fit; long text columns are wrapped; a
    table still too wide is split into column groups (the first column repeated); rows
    continue on further pages under a repeated header, titled ``(continued)``.

    Parameters
    ----------
    rows : sequence of sequence of str
    header : sequence of str
    title : str
        Page title (real text, extractable).
    note : str
        A line under the title (units, legend).
    fontsize : float
        Cell font size (pt), >= 7.

    Returns
    -------
    list of Figure
    """
    rows = [[str(c) for c in r] for r in rows]
    header = [str(h) for h in header]
    if any(len(r) != len(header) for r in rows):
        raise ValueError(f"rows must each have {len(header)} cells (one per header entry)")
    char_in = _CHAR_W * fontsize / 72.0
    avail = int((PAGE_SIZE[0] - 2 * MARGIN) / char_in)
    groups = ([list(range(len(header)))] if _layout(header, rows, avail) is not None
              else _column_groups(header, rows, avail))
    pages = []
    for g, cols in enumerate(groups):
        h = [header[j] for j in cols]
        body = [[r[j] for j in cols] for r in rows]
        part = f" (columns {g + 1}/{len(groups)})" if len(groups) > 1 else ""
        # a table of k pages puts about len/k rows on each, so the last page is not left
        # holding one row
        first = _table_run(h, body, title + part, note, fontsize, len(body))
        per = math.ceil(len(body) / len(first)) if len(first) > 1 else len(body)
        pages += first if len(first) == 1 else _table_run(h, body, title + part, note,
                                                           fontsize, per)
    return pages


def stacked_table_pages(title: str, blocks, fontsize: float = TABLE_FONT) -> list[Figure]:
    """Several tables under one title: on one page, each under its heading, when they all
    fit it whole; else each on pages of its own (:func:`table_pages`, titled
    ``"title: heading"``).

    Parameters
    ----------
    title : str
        The page's title.
    blocks : sequence of (str, sequence of str, sequence of sequence of str)
        ``(heading, header, rows)`` of each table, in order.
    fontsize : float
        Cell font size (pt), >= 7.

    Returns
    -------
    list of Figure
    """
    blocks = [(str(head), [str(h) for h in header], [[str(c) for c in r] for r in rows])
              for head, header, rows in blocks]
    W, H = PAGE_SIZE
    char_in = _CHAR_W * fontsize / 72.0
    avail = int((W - 2 * MARGIN) / char_in)
    heads = [textwrap.wrap(head, 125) or [""] for head, _, _ in blocks]
    need = sum(len(hl) * _SUBTITLE_LINE + 0.15 + table_height(h, r, fontsize) + 0.3
               for hl, (_, h, r) in zip(heads, blocks))
    fits = all(_layout(h, r, avail) is not None for _, h, r in blocks)
    if not fits or need > H - header_depth(title) - MARGIN:
        return [p for head, h, r in blocks
                for p in table_pages(r, h, title=f"{title}: {head}", fontsize=fontsize)]
    fig = page_figure(title)
    y = H - header_depth(title)
    for hl, (_, h, r) in zip(heads, blocks):
        fig.text(MARGIN / W, y / H, "\n".join(hl), fontsize=8, va="top", color="0.25",
                 linespacing=1.3)
        y -= len(hl) * _SUBTITLE_LINE + 0.15
        draw_table(fig, h, r, y, fontsize=fontsize)
        y -= table_height(h, r, fontsize) + 0.3
    return [fig]


def _table_run(h, body, title, note, fontsize, per_page):
    """The pages of one column group, at most ``per_page`` rows on each."""
    pages = []
    start = 0
    while True:
        cont = " (continued)" if start else ""
        fig = page_figure(f"{title}{cont}", note)
        top = PAGE_SIZE[1] - max(header_depth(f"{title}{cont}", note),
                                 MARGIN + (0.65 if note else 0.45))
        n = draw_table(fig, h, body[start:start + max(1, per_page)], top, fontsize=fontsize)
        pages.append(fig)
        if n == 0 and start < len(body):
            raise ValueError("a table row is taller than a page")
        start += n
        if start >= len(body):
            break
    return pages


def table_and_plot_page(rows: Sequence[Sequence[str]], header: Sequence[str], draw,
                        title: str = "", note: str = "", min_plot: float = 3.0,
                        more=()) -> list[Figure]:
    """A table with a plot under it on one portrait A4 page, the plot taking the height the
    table leaves; a table too long for that goes on pages of its own
    (:func:`table_pages`), followed by a page holding only the plot. Further tables
    (``more``) go between the table and the plot when they fit, else on pages of their own
    after it.

    Parameters
    ----------
    rows : sequence of sequence of str
    header : sequence of str
    draw : callable
        ``draw(ax)`` draws the plot into a :class:`matplotlib.axes.Axes`.
    title, note : str
        As for :func:`table_pages`.
    min_plot : float
        The least plot height (in) worth drawing under the table.
    more : sequence of (str, sequence of str, sequence of sequence of str)
        ``(title, header, rows)`` of further tables.

    Returns
    -------
    list of Figure
    """
    rows = [[str(c) for c in r] for r in rows]
    header = [str(h) for h in header]
    W, H = PAGE_SIZE
    top = H - MARGIN - (0.65 if note else 0.45)
    if note:            # a long title and note: the table starts below their last line
        n_t, n_s = _header_lines(title, note)
        top = min(top, H - MARGIN - 0.32 - (n_t - 1) * _TITLE_LINE - n_s * _SUBTITLE_LINE)
    need = table_height(header, rows)
    extra = [(t, [str(x) for x in h], [[str(c) for c in r] for r in b]) for t, h, b in more]
    need_more = sum(table_height(h, b) + 0.3 + 0.18 * len(textwrap.wrap(t, 95))
                    for t, h, b in extra)
    later = []
    if need + need_more + min_plot + 1.0 > top - MARGIN:
        later = [p for t, h, b in extra for p in table_pages(b, h, title=t)]
        extra = []
    if need + min_plot + 1.0 > top - MARGIN:
        pages = table_pages(rows, header, title=title, note=note)
        fig = page_figure(f"{title} (plot)")
        low = H - MARGIN - 0.45
    else:
        fig = page_figure(title, note)
        draw_table(fig, header, rows, top)
        pages = [fig]
        low = top - need
        for t, h, b in extra:
            lines = textwrap.wrap(t, 95)
            fig.text(MARGIN / W, (low - 0.2) / H, "\n".join(lines), fontsize=9, weight="bold",
                     va="top", linespacing=1.2)
            low -= 0.3 + 0.18 * len(lines)
            draw_table(fig, h, b, low)
            low -= table_height(h, b)
    ax = fig.add_axes((MARGIN / W + 0.08, (MARGIN + 0.55) / H, 1 - 2 * MARGIN / W - 0.1,
                       (low - MARGIN - 1.3) / H))
    draw(ax)
    if fig is not pages[-1]:
        pages.append(fig)
    return pages + later


def text_page(title: str, paragraphs: Sequence[str], fontsize: float = 9.0) -> list[Figure]:
    """Paragraphs of wrapped real text on portrait A4 pages (as many as needed).

    Parameters
    ----------
    title : str
    paragraphs : sequence of str
        Each is wrapped to the page width; an empty string is a blank line.
    fontsize : float
        Text size (pt), >= 7.
    """
    if fontsize < 7:
        raise ValueError(f"fontsize must be >= 7 pt, got {fontsize}")
    W, H = PAGE_SIZE
    width = int((W - 2 * MARGIN) / (0.58 * fontsize / 72.0))   # DejaVu Sans, with slack
    line_in = 1.4 * fontsize / 72.0
    lines = []
    for p in paragraphs:
        lines += (textwrap.wrap(p, width) or [""]) + [""]
    pages = []
    fits = int((H - 2 * MARGIN - 0.5) / line_in)
    n_pages = max(1, -(-len(lines) // fits))
    per_page = -(-max(1, len(lines)) // n_pages)    # the lines shared evenly by the pages
    for start in range(0, max(1, len(lines)), per_page):
        fig = page_figure(title + (" (continued)" if start else ""))
        y = H - MARGIN - 0.5
        for text in lines[start:start + per_page]:
            fig.text(MARGIN / W, y / H, text, fontsize=fontsize, va="top", ha="left")
            y -= line_in
        pages.append(fig)
    return pages


def number_pages(pages) -> None:
    """Add "page k of N" at the foot of every page (real text), keeping it clear of
    constrained-layout figures by reserving a strip for it."""
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    n = len(pages)
    for i, fig in enumerate(pages):
        engine = fig.get_layout_engine()
        if isinstance(engine, ConstrainedLayoutEngine):
            # keep a strip the figure reserved itself (a findings text under the axes)
            x0, y0, w, h = engine.get()["rect"]
            bottom = max(y0, 0.03)
            engine.set(rect=(x0, bottom, w, y0 + h - bottom))
        fig.text(0.5, 0.008, f"page {i + 1} of {n}", fontsize=7, ha="center", va="bottom",
                 color="0.4")
