"""Plain-text tables for the terminal, shared by the command line and the reports."""
from __future__ import annotations

from typing import Collection, Sequence

__all__ = ["format_table"]


def format_table(rows: Sequence[Sequence[str]], header: Sequence[str],
                 left: Collection[int] = ()) -> str:
    """Plain-text table: a header, a rule of dashes, one line per row.

    Parameters
    ----------
    rows : sequence of sequence of str
        The cells (converted with ``str``), each row as long as ``header``.
    header : sequence of str
        Column titles.
    left : collection of int
        Indices of the columns to align left (names, verdicts); the others are aligned
        right (numbers).

    Returns
    -------
    str
        Columns two spaces apart, each as wide as its widest cell; no trailing spaces.
    """
    header = list(header)
    rows = [list(r) for r in rows]
    bad = [i for i, r in enumerate(rows) if len(r) != len(header)]
    if bad:
        raise ValueError(f"rows must each have {len(header)} cells (one per header entry); "
                         f"row {bad[0]} has {len(rows[bad[0]])}")
    cols = [list(map(str, c)) for c in zip(header, *rows)]
    widths = [max(len(x) for x in c) for c in cols]

    def line(r):
        return "  ".join(str(x).ljust(w) if i in left else str(x).rjust(w)
                         for i, (x, w) in enumerate(zip(r, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    return "\n".join(out)
