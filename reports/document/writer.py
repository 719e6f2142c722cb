"""Figures into one PDF: the pages rendered in parallel over the cores, merged in page order.

:func:`write_pdf` writes a report's pages atomically with TrueType (type 42) text, so that
every word can be searched and extracted. With more than one core it forks render workers
that share the parent's figures (nothing is pickled but page numbers and PDF bytes); every
process, this one included, claims the next undrawn page whenever it is free and draws it
into a PDF of its own (so its fonts are subset once), and ``pypdf`` merges the pages in page
order, keeping matplotlib's metadata. On one core, where ``fork`` does not exist, or for a
few pages, the pages go one by one into matplotlib's ``PdfPages``: the same pages and text.

A document is more than its pages: ``write_pdf(..., page_size=, bookmarks=, links=)`` gives
every page one size (a figure drawn at another size is scaled to fit the page's width and
height, never enlarged, and set at its top), an outline (:class:`Bookmark`: the PDF viewer's
side panel) and links inside the document (:class:`Link`: a contents entry that jumps to its
page).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from analysis.common.executors import can_fork, run_forked, usable_cores
from plant.storage import atomic_writer

__all__ = ["write_pdf", "render_workers", "PARALLEL_MIN_PAGES", "Bookmark", "Link"]


@dataclass(frozen=True)
class Bookmark:
    """One entry of the PDF's outline.

    Attributes
    ----------
    title : str
        What the outline shows.
    page : int
        The page it opens (0-based).
    parent : int or None
        The index, in the same sequence of bookmarks, of the entry it sits under (an earlier
        one); ``None`` for a top-level entry.
    """

    title: str
    page: int
    parent: int | None = None


@dataclass(frozen=True)
class Link:
    """A link inside the document: a rectangle of one page that opens another page.

    Attributes
    ----------
    page : int
        The page the rectangle is on (0-based).
    rect : tuple of 4 floats
        ``(x0, y0, x1, y1)`` in inches from the page's lower-left corner.
    target : int
        The page the link opens (0-based).
    """

    page: int
    rect: tuple
    target: int

#: Pages below which :func:`write_pdf` renders in this process (forking costs more).
PARALLEL_MIN_PAGES = 8


def render_workers(n_pages: int, workers=None) -> int:
    """How many processes :func:`write_pdf` renders ``n_pages`` pages with: 1 (this process)
    for fewer than :data:`PARALLEL_MIN_PAGES` pages, on one core, where ``fork`` is not
    available, inside a daemonic worker or without ``pypdf``; else the cores this process
    may use (or ``workers``).

    Parameters
    ----------
    n_pages : int
    workers : int or None
        The most processes to use (``None``: every core this process may run on).
    """
    if workers is None:
        workers = usable_cores()
    elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1 or None, got {workers!r}")
    if workers <= 1 or n_pages < PARALLEL_MIN_PAGES or not can_fork():
        return 1
    try:
        import pypdf  # noqa: F401
    except ImportError:                                 # pragma: no cover - a core dependency
        return 1
    return min(workers, n_pages)


def _pdf_bytes(pages, metadata) -> bytes:
    """The pages as one PDF (TrueType text), in memory."""
    return _render(pages, metadata, range(len(pages)))[1]


def _render(pages, metadata, indices):
    """``(order, pdf)``: the pages at ``indices`` (an iterator, consumed as they are drawn)
    rendered into one PDF, and their indices in the order drawn. Each process subsets its
    fonts once, at the end."""
    import io

    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages

    order = []
    buf = io.BytesIO()
    with matplotlib.rc_context({"pdf.fonttype": 42}):
        with PdfPages(buf, metadata=metadata) as pdf:
            for i in indices:
                pdf.savefig(pages[i])
                order.append(i)
    return order, buf.getvalue()


def _render_parallel(pages, metadata, workers) -> bytes:
    """The pages drawn by this process and ``workers - 1`` forked ones
    (:func:`analysis.common.executors.run_forked`), each claiming the next undrawn page when
    it is free (the pages' costs differ tenfold), merged in page order with ``pypdf``; this
    process's metadata is kept. A page a worker claimed but did not deliver (it failed or
    died) is drawn here."""
    import io

    import pypdf

    parts = [got for got in run_forked(lambda indices: _render(pages, metadata, indices),
                                       len(pages), workers) if got is not None]
    drawn = {i for order, _ in parts for i in order}
    missing = [i for i in range(len(pages)) if i not in drawn]
    if missing:
        parts.append((missing, _render(pages, metadata, iter(missing))[1]))
    readers = [(order, pypdf.PdfReader(io.BytesIO(pdf))) for order, pdf in parts]
    where = {i: (reader, j) for order, reader in readers for j, i in enumerate(order)}
    writer = pypdf.PdfWriter()
    for i in range(len(pages)):
        reader, j = where[i]
        writer.add_page(reader.pages[j])
    info = readers[0][1].metadata
    if info:
        writer.add_metadata(dict(info))
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()


def _check_document(n_pages, page_size, bookmarks, links):
    if page_size is not None:
        if (not isinstance(page_size, (tuple, list)) or len(page_size) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and 0 < v < 200 for v in page_size)):
            raise ValueError(f"page_size must be (width, height) in inches, each in (0, 200), "
                             f"got {page_size!r}")
    bookmarks, links = tuple(bookmarks), tuple(links)
    for k, b in enumerate(bookmarks):
        if not isinstance(b, Bookmark):
            raise TypeError(f"bookmarks[{k}] must be a Bookmark, got {type(b).__name__}")
        if not 0 <= b.page < n_pages:
            raise ValueError(f"bookmarks[{k}].page must be in [0, {n_pages}), got {b.page}")
        if b.parent is not None and not 0 <= b.parent < k:
            raise ValueError(f"bookmarks[{k}].parent must be an earlier entry's index, got "
                             f"{b.parent}")
    for k, ln in enumerate(links):
        if not isinstance(ln, Link):
            raise TypeError(f"links[{k}] must be a Link, got {type(ln).__name__}")
        if not (0 <= ln.page < n_pages and 0 <= ln.target < n_pages):
            raise ValueError(f"links[{k}]: page and target must be in [0, {n_pages}), got "
                             f"{ln.page} and {ln.target}")
    return bookmarks, links


def _finish(data: bytes, page_size, bookmarks, links) -> bytes:
    """The rendered PDF with every page at ``page_size`` (in; ``None``: as drawn), the
    outline and the links added."""
    import io

    import pypdf
    from pypdf.annotations import Link as PdfLink

    reader = pypdf.PdfReader(io.BytesIO(data))
    writer = pypdf.PdfWriter()
    for page in reader.pages:
        w, h = float(page.mediabox.width), float(page.mediabox.height)
        if page_size is None:
            writer.add_page(page)
            continue
        W, H = 72.0 * page_size[0], 72.0 * page_size[1]
        if abs(w - W) < 0.5 and abs(h - H) < 0.5:
            writer.add_page(page)
            continue
        # another size: scaled to fit (never enlarged), centred across, set at the top
        scale = min(1.0, W / w, H / h)
        blank = writer.add_blank_page(W, H)
        dx, dy = (W - scale * w) / 2.0, H - scale * h - max(0.0, min(36.0, H - scale * h))
        blank.merge_transformed_page(
            page, pypdf.Transformation().scale(scale, scale).translate(dx, dy))
    if reader.metadata:
        writer.add_metadata(dict(reader.metadata))
    items = []
    for b in bookmarks:
        parent = items[b.parent] if b.parent is not None else None
        items.append(writer.add_outline_item(title=b.title, page_number=b.page, parent=parent))
    for ln in links:
        x0, y0, x1, y1 = (72.0 * v for v in ln.rect)
        writer.add_annotation(page_number=ln.page,
                              annotation=PdfLink(rect=(x0, y0, x1, y1),
                                                 target_page_index=ln.target))
    if bookmarks:
        writer.page_mode = "/UseOutlines"
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()


def write_pdf(path, pages, metadata=None, *, workers=None, page_size=None, bookmarks=(),
              links=()) -> Path:
    """Write figures as the pages of one PDF, atomically, with TrueType (type 42) text so
    that every word can be searched and extracted.

    The pages are rendered in parallel over the cores (:func:`render_workers`: this process
    and forked ones, each drawing the next undrawn page) and merged in page order
    (``pypdf``); with one process, the pages go one by one into matplotlib's ``PdfPages``.
    Both give the same pages, text and metadata.

    Parameters
    ----------
    path : str or Path
    pages : sequence of Figure
    metadata : dict or None
        PDF metadata (``Title``, ``Creator``, ...).
    workers : int or None
        The most render processes (``None``: every core; 1: this process only).
    page_size : tuple of 2 floats or None
        Every page's size (in); a page drawn at another size is scaled to fit it (never
        enlarged) and set at its top. ``None`` keeps each figure's own size.
    bookmarks : sequence of Bookmark
        The outline (the viewer's side panel), in order.
    links : sequence of Link
        Links inside the document (a contents entry to its page).

    Returns
    -------
    Path

    See Also
    --------
    Bookmark, Link
    """
    import gc

    pages = list(pages)
    bookmarks, links = _check_document(len(pages), page_size, bookmarks, links)
    n = render_workers(len(pages), workers)

    def write(tmp):
        if n > 1:
            data = _render_parallel(pages, metadata, n)
        else:
            data = _pdf_bytes(pages, metadata)
        if page_size is not None or bookmarks or links:
            data = _finish(data, page_size, bookmarks, links)
        with open(tmp, "wb") as fh:
            fh.write(data)
    # while the pages render, the collector leaves every object made before them alone
    # (the report's trajectories, the compiled kernels' modules: hundreds of thousands, each
    # rescanned by every full collection, and copied into a forked worker when it does)
    freeze = gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        return atomic_writer(path, write)
    finally:
        if freeze:
            gc.unfreeze()
