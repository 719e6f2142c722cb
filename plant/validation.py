"""Small argument checks shared by every package.

Each helper raises ``ValueError`` (or ``TypeError`` for a wrong kind of object) whose message
names the parameter and the allowed range, so that bad input fails before any work is done.

What counts as a number: ``int``, ``float``, ``fractions.Fraction`` and numpy's integer and
floating scalars (any :class:`numbers.Real` except ``bool``). Booleans, strings, ``None`` and
complex numbers are refused with ``TypeError``; an integer too large for a float (such as
``10**400``) is refused with ``ValueError`` like any other non-finite value, never with
``OverflowError``.

:data:`MAGNITUDE_LIMIT` bounds every state entry the toolkit accepts or produces (the rollout
harness treats a state beyond it as diverged): below it, squares and sums of squares over the
longest allowed rollout stay finite, so a metric of a successful run is never ``inf``.
"""
from __future__ import annotations

import math
from numbers import Real

import numpy as np

#: Largest magnitude of a state entry (and of a force command) the toolkit accepts: its
#: square times the step limit of the rollout harness is still a finite float.
MAGNITUDE_LIMIT = 1e150

_SCALAR_TYPES = (Real, np.floating, np.integer)


def _as_float(name: str, value) -> float:
    """``float(value)`` for a real number (not a bool), as a ``TypeError``/``ValueError``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _SCALAR_TYPES):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got a number too large for a float "
                         f"(|{name}| > {np.finfo(float).max:.4g})") from None


def check_real(name: str, value, *, low: float | None = None, high: float | None = None,
               low_open: bool = False, high_open: bool = False,
               allow_inf: bool = False) -> float:
    """Return ``value`` as a float after checking that it is a finite real in range."""
    v = _as_float(name, value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {v!r}")
    if low is not None and (v < low or (low_open and v == low)):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {v!r}")
    if high is not None and (v > high or (high_open and v == high)):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high}, got {v!r}")
    return v


def check_int(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """An integer (not a bool) within ``[low, high]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        rng = (f"in {low}..{high}" if low is not None and high is not None
               else f">= {low}" if low is not None else f"<= {high}")
        shown = value if abs(int(value)) < 10 ** 30 else f"an integer of {len(str(value))} digits"
        raise ValueError(f"{name} must be an integer {rng}, got {shown}")
    return int(value)


def check_positive(name: str, value, *, allow_inf: bool = False) -> float:
    """A finite (or, if allowed, infinite) number strictly greater than zero."""
    return check_real(name, value, low=0.0, low_open=True, allow_inf=allow_inf)


def check_choice(name: str, value, choices) -> str:
    """One of a fixed set of strings."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def check_bool(name: str, value) -> bool:
    """A flag: ``True``/``False`` (or a numpy bool), never an object judged by truthiness
    (``"False"`` is a non-empty string, hence true)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r}")


def check_optional_bool(name: str, value) -> bool | None:
    """``None`` (automatic) or a flag (:func:`check_bool`)."""
    return None if value is None else check_bool(name, value)


def real_array(name: str, value, what: str = "an array of real numbers") -> np.ndarray:
    """``value`` as a float ndarray (a copy), refusing strings, bools, complex numbers,
    ``None`` and ragged nesting with a ``ValueError`` naming ``name``; integers too large for
    a float become a ``ValueError`` too (never an ``OverflowError``)."""
    if value is None or isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:     # ragged nesting
        raise ValueError(f"{name} must be {what} ({exc})") from None
    kind = raw.dtype.kind
    if kind == "O":
        for v in raw.flat:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, _SCALAR_TYPES):
                raise ValueError(f"{name} must be {what}, got an entry {v!r}")
        try:
            return np.array(raw, dtype=float)
        except OverflowError:
            raise ValueError(f"{name} must be finite, got an entry too large for a float")\
                from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be {what} ({exc})") from None
    if kind not in "iuf":
        raise ValueError(f"{name} must be {what}, got an array of dtype {raw.dtype}")
    return np.array(raw, dtype=float)


def check_state(name: str, value, n: int = 4) -> np.ndarray:
    """A finite float vector of length ``n`` (a copy), every entry within
    ``+-MAGNITUDE_LIMIT``."""
    arr = real_array(name, value, f"a sequence of {n} real numbers")
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if np.any(np.abs(arr) > MAGNITUDE_LIMIT):
        raise ValueError(f"{name} entries must lie within +-{MAGNITUDE_LIMIT:g}, got "
                         f"{arr.tolist()}")
    return arr
