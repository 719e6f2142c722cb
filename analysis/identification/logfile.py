"""Log files of experiments on a rig: the CSV format, its checks, reading and writing.

A log holds one row per sample with the header ``t,x,theta,u`` in SI units: time (s,
strictly increasing), cart position (m), rod angle (rad, 0 upright) and the force (N) the
actuator applied from that row's time until the next row's. Optional columns ``x_dot`` and
``theta_dot`` (m/s, rad/s) are measured velocities (:func:`analysis.identify` uses them only
as first guesses); any other column is ignored. Rows are counted from 1, the first line
after the header.
"""
from __future__ import annotations

import csv
import io
import math

import numpy as np

from plant.storage import atomic_write_bytes

__all__ = ["LOG_COLUMNS", "OPTIONAL_COLUMNS", "MIN_ROWS", "check_log", "read_log",
           "write_log", "column"]

#: The columns a log must have, in SI units.
LOG_COLUMNS = ("t", "x", "theta", "u")
#: Columns a log may have besides (first guesses of the velocities only).
OPTIONAL_COLUMNS = ("x_dot", "theta_dot")
#: The fewest rows a log may have.
MIN_ROWS = 200


def _row(i) -> str:
    """A sample named both ways: its row in a log file (1 = the first line after the header)
    and its index in the arrays."""
    return f"row {int(i) + 1} (sample index {int(i)})"


def column(name, values) -> np.ndarray:
    """One column of a log as a 1-D float array, every value finite; a ``ValueError``
    naming the column and the first bad row otherwise.

    Parameters
    ----------
    name : str
        The column's name, for the message.
    values : array_like
        Its values.
    """
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"column {name}: values must be numbers") from None
    except OverflowError:
        raise ValueError(f"column {name}: a value is too large for a float (beyond "
                         f"{np.finfo(float).max:.4g})") from None
    if a.ndim != 1:
        raise ValueError(f"column {name}: must be one-dimensional, got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ValueError(f"column {name}, {_row(bad[0])}: value {a[bad[0]]!r} is not finite "
                         "(NaN or inf); remove or fill the row")
    return a


def check_log(t, x, theta, u) -> tuple:
    """Validate a log's columns; return them as float arrays.

    Parameters
    ----------
    t, x, theta, u : array_like (N,)
        Time (s), cart position (m), rod angle (rad, 0 upright), applied force (N).

    Returns
    -------
    tuple of 4 ndarray

    Raises
    ------
    ValueError
        One line naming the column or row (the row of a log file, 1 = the first line after
        the header, and the sample's index in the arrays): lengths that differ, a
        non-finite value, a log shorter than :data:`MIN_ROWS`, time not increasing, or
        values that look like the wrong units (an angle beyond 2 pi, as in degrees; a cart
        beyond 100 m, as in mm; a time step beyond 0.1 s, as in ms).
    """
    cols = {n: column(n, v) for n, v in zip(LOG_COLUMNS, (t, x, theta, u))}
    n = len(cols["t"])
    for name, a in cols.items():
        if len(a) != n:
            raise ValueError(f"column {name}: has {len(a)} rows, column t has {n}")
    if n < MIN_ROWS:
        raise ValueError(f"the log is too short to fit: {n} rows, need at least {MIN_ROWS}")
    dt = np.diff(cols["t"])
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        i = bad[0] + 1
        raise ValueError(f"column t, {_row(i)}: time {cols['t'][i]!r} does not increase (the "
                         f"row before has {cols['t'][i - 1]!r})")
    step = float(np.median(dt))
    if step > 0.1:
        raise ValueError(f"column t: the median sample step is {step:g}, too coarse for a "
                         "cart-pole in seconds; it looks like milliseconds (give t in s)")
    th = np.abs(cols["theta"])
    if th.max() > 2 * math.pi:
        i = int(np.argmax(th))
        raise ValueError(f"column theta, {_row(i)}: |theta| = {th[i]:g} exceeds 2 pi; the angle "
                         "looks like degrees (give radians, 0 upright)")
    xs = np.abs(cols["x"])
    if xs.max() > 100.0:
        i = int(np.argmax(xs))
        raise ValueError(f"column x, {_row(i)}: |x| = {xs[i]:g} m exceeds 100 m; the position "
                         "looks like millimetres or counts (give metres)")
    return cols["t"], cols["x"], cols["theta"], cols["u"]


def read_log(path) -> dict:
    """Read a log CSV (header ``t,x,theta,u``, SI units, optional ``x_dot,theta_dot``).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    dict
        Column name -> float array, for the required and the optional columns present.

    Raises
    ------
    ValueError
        A missing or repeated column, a row of the wrong length or a value that is not a
        finite number, naming the column and the row (row 1 is the first data row).
    """
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: the file is empty; need a header "
                             f"{','.join(LOG_COLUMNS)}") from None
        seen = set()
        for name in header:
            if name in seen:
                raise ValueError(f"{path}: the header names column {name!r} twice; a log "
                                 "has one column of each name")
            seen.add(name)
        for name in LOG_COLUMNS:
            if name not in header:
                raise ValueError(f"{path}: missing column {name!r} (the header must name "
                                 f"{', '.join(LOG_COLUMNS)}; it has {', '.join(header)})")
        keep = [c for c in LOG_COLUMNS + OPTIONAL_COLUMNS if c in header]
        where = {c: header.index(c) for c in keep}
        data = {c: [] for c in keep}
        for row_no, row in enumerate(reader, start=1):
            if not row or all(not v.strip() for v in row):
                continue
            if len(row) != len(header):
                raise ValueError(f"{path}, row {row_no}: {len(row)} values, the header has "
                                 f"{len(header)}")
            for c in keep:
                v = row[where[c]].strip()
                try:
                    f = float(v)
                except ValueError:
                    raise ValueError(f"{path}, row {row_no}, column {c}: {v!r} is not a "
                                     "number") from None
                if not math.isfinite(f):
                    raise ValueError(f"{path}, row {row_no}, column {c}: {v!r} is not finite "
                                     "(NaN, inf or beyond the float range); remove or fill "
                                     "the row")
                data[c].append(f)
    return {c: np.asarray(v, dtype=float) for c, v in data.items()}


def write_log(path, log) -> object:
    """Write a log as CSV (header ``t,x,theta,u`` plus any optional column present), every
    value in full precision, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    log : mapping
        Column name -> array; needs ``t``, ``x``, ``theta`` and ``u`` of one length.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    cols = [c for c in LOG_COLUMNS + OPTIONAL_COLUMNS if c in log]
    missing = [c for c in LOG_COLUMNS if c not in log]
    if missing:
        raise ValueError(f"log: missing column {missing[0]!r}")
    arrays = [np.asarray(log[c], dtype=float) for c in cols]
    n = len(arrays[0])
    for c, a in zip(cols, arrays):
        if a.shape != (n,):
            raise ValueError(f"log: column {c} has shape {a.shape}, column t has ({n},)")
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    for row in zip(*arrays):
        buf.write(",".join(repr(float(v)) for v in row) + "\n")
    return atomic_write_bytes(path, buf.getvalue().encode())
