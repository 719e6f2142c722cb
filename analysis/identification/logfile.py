"""Log files of experiments on a rig: the CSV format, its checks, reading and writing.

A log holds one row per sample with the header ``t,x,theta,u`` in SI units: time (s,
strictly increasing), cart position (m), rod angle (rad, 0 upright, growing as a positive
force on the cart raises it while the rod is up) and the force (N) the actuator applied from
that row's time until the next row's. A rig that logs its actuator's command instead has a
column ``voltage`` (V, a DC motor) or ``command`` (normalised, saturated to [-1, 1]) in place
of ``u`` (:data:`ACTUATOR_COLUMNS`; :mod:`plant.actuator` says how each becomes the force). Optional columns ``x_dot`` and
``theta_dot`` (m/s, rad/s) are measured velocities (:func:`analysis.identify` uses them only
as first guesses); any other column is ignored. Rows are counted from 1, the first line
after the header.

Angle conventions
-----------------
Rigs log the angle their own way: the rod hanging at 0 and upright at +-pi, hanging at pi and
balancing at 2 pi, or growing the other way. The rod's own equation tells them apart without
any parameter: for every cart-pole (any mass, length or inertia of the rod, any cart
friction)

    theta_ddot = a sin(theta) + b cos(theta) x_ddot,   a / b = g,   a, b > 0

in this toolkit's convention. :func:`angle_convention` fits ``a`` and ``b`` (with a pivot
damping term) to the log by least squares on smoothed derivatives; their signs give the
convention (``a < 0``: the logged angle is 0 where the rod hangs; ``b < 0``: it grows the
other way), and it answers only when both are clear (t-statistic beyond
:data:`CONVENTION_T_MIN`) and ``a / b`` is near ``g`` (a cart-pole at all). :func:`check_log`
warns with :class:`LogConventionWarning` when the log looks like another convention, naming
the ``theta_offset`` and ``theta_sign`` that read it (``analysis.IdentificationSettings``,
``cartpole identify --theta-offset --theta-sign``).
"""
from __future__ import annotations

import csv
import io
import math

import warnings

import numpy as np

from plant.storage import atomic_write_bytes

__all__ = ["LOG_COLUMNS", "ACTUATOR_COLUMNS", "OPTIONAL_COLUMNS", "MIN_ROWS", "actuator_of", "CONVENTION_T_MIN", "check_log",
           "read_log", "write_log", "column", "angle_convention", "LogConventionWarning"]

#: The columns a log must have, in SI units (a ``voltage`` or ``command`` column may stand
#: for ``u``).
LOG_COLUMNS = ("t", "x", "theta", "u")
#: The actuator's column a log may have in place of ``u``, and the actuator it names
#: (:data:`plant.params.ACTUATORS`).
ACTUATOR_COLUMNS = {"u": "force", "voltage": "voltage", "command": "command"}
#: Columns a log may have besides (first guesses of the velocities only).
OPTIONAL_COLUMNS = ("x_dot", "theta_dot")
#: The fewest rows a log may have.
MIN_ROWS = 200


#: The t-statistic both coefficients of the rod's equation must pass before
#: :func:`angle_convention` names a convention.
CONVENTION_T_MIN = 4.0
_G_EARTH = 9.80665


class LogConventionWarning(UserWarning):
    """The log's angle looks like another convention than the toolkit's (0 upright, growing
    as a positive force raises it): the message names the ``theta_offset`` and
    ``theta_sign`` that read it."""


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
        beyond 100 m, as in mm; a time step beyond 0.1 s, as in ms). An angle beyond 2 pi
        that centres beyond pi / 2 and stays within 3 pi is a rod logged at 2 pi instead:
        the message says which convention the log looks like and the ``theta_offset`` and
        ``theta_sign`` that read it.

    Warns
    -----
    LogConventionWarning
        When the rod's motion says the angle is logged in another convention
        (:func:`angle_convention`): hanging at 0, or growing the other way.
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
        if th.max() < 3 * math.pi and np.median(cols["theta"]) > math.pi / 2:
            # not degrees (those reach far beyond 3 pi, or centre on 0): a rod whose upright
            # or hanging position is logged at 2 pi; the rod's equation says which
            seen = angle_convention(cols["t"], cols["x"], cols["theta"] - 2 * math.pi)
            offset, sign = (0.0, 1) if seen is None else seen
            offset = (2 * math.pi + offset) % (2 * math.pi) or 2 * math.pi
            raise ValueError(f"column theta, {_row(i)}: |theta| = {th[i]:g} exceeds 2 pi; the "
                             f"log looks like {_describe(offset, sign)}: {_remedy(offset, sign)}")
        raise ValueError(f"column theta, {_row(i)}: |theta| = {th[i]:g} exceeds 2 pi; the angle "
                         "looks like degrees (give radians, 0 upright)")
    xs = np.abs(cols["x"])
    if xs.max() > 100.0:
        i = int(np.argmax(xs))
        raise ValueError(f"column x, {_row(i)}: |x| = {xs[i]:g} m exceeds 100 m; the position "
                         "looks like millimetres or counts (give metres)")
    seen = angle_convention(cols["t"], cols["x"], cols["theta"])
    if seen is not None and seen != (0.0, 1):
        warnings.warn(f"column theta: the log looks like {_describe(*seen)}: "
                      f"{_remedy(*seen)}", LogConventionWarning, stacklevel=2)
    return cols["t"], cols["x"], cols["theta"], cols["u"]


def _pi(offset: float) -> str:
    k = offset / math.pi
    return "0" if k == 0 else "pi" if k == 1 else f"{k:g}pi"


def _describe(offset: float, sign: int) -> str:
    """A convention in words: where the logged angle has the rod upright, and which way it
    grows."""
    if offset == 0.0 and sign == 1:
        return "the toolkit's convention (0 upright, growing as a positive force raises it)"
    where = {0.0: "0 (hanging at +-pi)", math.pi: "+-pi (hanging at 0 or 2 pi)",
             2 * math.pi: "2 pi (hanging at pi)"}[offset]
    way = (", its angle growing the other way (a positive force on the cart lowers it while "
           "the rod is up)" if sign == -1 else "")
    return f"a rod upright at {where}{way}"


def _remedy(offset: float, sign: int) -> str:
    return (f"read it with theta_offset = {_pi(offset)}, theta_sign = {sign} "
            f"(--theta-offset {_pi(offset)} --theta-sign {sign})")


def angle_convention(t, x, theta) -> tuple | None:
    """Which angle convention a log looks like, from the rod's own equation.

    Fits ``theta_ddot = a sin(theta) + b cos(theta) x_ddot + c theta_dot`` by least squares
    (derivatives from cubic Savitzky-Golay filters over about 50 ms); in the toolkit's
    convention ``a, b > 0`` and ``a / b = g`` for every cart-pole.

    Parameters
    ----------
    t, x, theta : array_like (N,)
        A log's time (s), cart position (m) and logged angle (rad), already checked.

    Returns
    -------
    tuple or None
        ``(theta_offset, theta_sign)`` that reads the log in the toolkit's convention
        (``(0.0, 1)`` when it is in it already; ``theta_offset`` is 0 or pi), or None when
        the log does not tell (too little motion of the rod, or ``a / b`` not within a
        factor 2 of ``g``: not the motion of a cart-pole).
    """
    from scipy.signal import savgol_filter

    t, x, theta = (np.asarray(a, dtype=float) for a in (t, x, theta))
    h = float(np.median(np.diff(t)))
    w = max(7, int(round(0.05 / h)) | 1)
    if len(t) < 4 * w + 10:
        return None
    xdd = savgol_filter(x, w, 3, deriv=2, delta=h)
    thd = savgol_filter(theta, w, 3, deriv=1, delta=h)
    thdd = savgol_filter(theta, w, 3, deriv=2, delta=h)
    keep = slice(w, -w)
    A = np.column_stack([np.sin(theta), np.cos(theta) * xdd, thd])[keep]
    y = thdd[keep]
    with np.errstate(all="ignore"):
        ata = A.T @ A
        if not np.all(np.isfinite(ata)) or np.linalg.cond(ata) > 1e12:
            return None
        coef = np.linalg.solve(ata, A.T @ y)
        r = y - A @ coef
        s2 = float(r @ r) / max(len(r) - 3, 1)
        se = np.sqrt(np.maximum(np.diag(np.linalg.inv(ata)) * s2, 0.0))
    a, b = coef[0], coef[1]
    if not (np.all(np.isfinite(coef)) and np.all(se[:2] > 0)):
        return None
    if min(abs(a) / se[0], abs(b) / se[1]) < CONVENTION_T_MIN:
        return None
    if not 0.5 * _G_EARTH < abs(a / b) < 2.0 * _G_EARTH:
        return None
    return (0.0 if a > 0 else math.pi, 1 if a * b > 0 else -1)


def actuator_of(log) -> str:
    """The actuator a log's columns name: ``"force"`` for ``u``, ``"voltage"`` or
    ``"command"`` (:data:`ACTUATOR_COLUMNS`).

    Parameters
    ----------
    log : mapping
        Column name -> values, as :func:`read_log` returns it.

    Returns
    -------
    str
    """
    have = [c for c in ACTUATOR_COLUMNS if c in log]
    if len(have) != 1:
        raise ValueError(f"log: needs exactly one actuator column of "
                         f"{', '.join(ACTUATOR_COLUMNS)}; it has {', '.join(have) or 'none'}")
    return ACTUATOR_COLUMNS[have[0]]


def _actuator_column(log) -> str:
    return next(c for c, a in ACTUATOR_COLUMNS.items() if a == actuator_of(log))


def read_log(path, extra=()) -> dict:
    """Read a log CSV (header ``t,x,theta,u``, SI units, optional ``x_dot,theta_dot``; a
    ``voltage`` or ``command`` column in place of ``u``).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    extra : sequence of str
        Further columns to read where the header has them (a rig run's ``lateness`` and
        ``solve_time``, :data:`analysis.rig.runner.RIG_COLUMNS`); other columns are ignored.

    Returns
    -------
    dict
        Column name -> float array, for the required and the optional columns present
        (the actuator's under its own name: :func:`actuator_of` says which).

    Raises
    ------
    ValueError
        A missing or repeated column (or not exactly one actuator column), a row of the
        wrong length or a value that is not a finite number, naming the column and the row
        (row 1 is the first data row).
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
        acts = [c for c in ACTUATOR_COLUMNS if c in header]
        if len(acts) > 1:
            raise ValueError(f"{path}: the header names {' and '.join(acts)}; a log has one "
                             "actuator column (u in N, voltage in V or command)")
        for name in LOG_COLUMNS[:3] + (tuple(acts) or ("u",)):
            if name not in header:
                raise ValueError(f"{path}: missing column {name!r} (the header must name "
                                 f"{', '.join(LOG_COLUMNS)}, with voltage or command in place "
                                 f"of u; it has {', '.join(header)})")
        keep = [c for c in LOG_COLUMNS[:3] + tuple(acts) + OPTIONAL_COLUMNS + tuple(extra)
                if c in header]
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


def write_log(path, log, extra=()) -> object:
    """Write a log as CSV (header ``t,x,theta,u`` plus any optional column present, the
    actuator's column under its own name, then the ``extra`` columns), every value in full
    precision, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    log : mapping
        Column name -> array; needs ``t``, ``x``, ``theta`` and one actuator column
        (``u``, ``voltage`` or ``command``) of one length.
    extra : sequence of str
        Further columns of ``log`` to write after those (:func:`read_log` ignores them: a
        rig's lateness and solve time, :data:`analysis.rig.runner.RIG_COLUMNS`).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    missing = [c for c in LOG_COLUMNS[:3] + tuple(extra) if c not in log]
    if missing:
        raise ValueError(f"log: missing column {missing[0]!r}")
    if not any(c in log for c in ACTUATOR_COLUMNS):
        raise ValueError("log: missing column 'u' (or voltage, command)")
    cols = [c for c in LOG_COLUMNS[:3] + (_actuator_column(log),) + OPTIONAL_COLUMNS
            if c in log]
    cols += [c for c in extra if c not in cols]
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
