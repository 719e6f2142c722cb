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
    if not isinstance(value, np.ndarray) and raw.size and raw.size <= 100_000:
        # numpy turns [True, 0.5] into [1.0, 0.5]: look at the entries themselves
        if any(isinstance(v, (bool, np.bool_)) for v in np.array(value, dtype=object).flat):
            raise ValueError(f"{name} must be {what}, got a bool entry")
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


def check_number(name: str, value, must: str = "be a real number") -> float:
    """A number someone else's code returned (a controller's force, a policy's action, a
    disturbance, a diagnostic), as a float; NaN and inf pass (the caller judges them).

    Accepts what :func:`check_real` accepts and a numpy array of one real entry (shape
    ``()`` or ``(1,)``, as ``K @ s`` gives); refuses bools, strings, ``None`` and other
    objects with ``TypeError`` and an integer too large for a float with ``ValueError``.

    Parameters
    ----------
    name : str
        Whose value it is, for the message (e.g. ``"controller"``).
    value : object
        The value.
    must : str
        What ``name`` must do, for the message: ``"{name} must {must}, got {value!r}"``.
    """
    if value.__class__ is float:
        return value
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "iufO":
        value = value.reshape(-1)[0]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _SCALAR_TYPES):
        shown = f"{value!r}"
        shown = shown if len(shown) <= 80 else f"a {type(value).__name__}"
        raise TypeError(f"{name} must {must}, got {shown}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} must {must}, got a number too large for a float "
                         f"(beyond {np.finfo(float).max:.4g})") from None


def check_name(name: str, value) -> str:
    """A label (a plant's or a sensor's name): a string without control characters or
    lone surrogates, which no file format the toolkit writes can hold as they are.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : object
        The label.
    """
    import unicodedata

    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str, got {type(value).__name__}")
    for ch in value:
        if unicodedata.category(ch) in ("Cc", "Cs"):
            raise ValueError(f"{name} must not contain control characters or lone "
                             f"surrogates, got {value!r}")
    return value


def check_mapping(name: str, value):
    """A mapping of names to values (a controller's ``last_info``), refused with a
    ``TypeError`` naming ``name`` when it is anything else (a list, ``None``).

    Parameters
    ----------
    name : str
        What it is, for the message.
    value : object
        The mapping.
    """
    from collections.abc import Mapping

    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a mapping of names to numbers, got "
                        f"{type(value).__name__}")
    return value


def check_options(name: str, value) -> dict:
    """A dictionary of options for a library underneath (CasADi's ``solver_options``): string
    keys, values that are bools, strings, finite floats, integers within 64 bits, or lists
    and dictionaries of them. Returns a copy.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : dict
        The options.
    """
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a dict of options, got {type(value).__name__}")

    def check(where, v, depth):
        if depth > 8:
            raise ValueError(f"{where}: options nested deeper than 8 levels")
        if isinstance(v, (bool, np.bool_, str)):
            return
        if isinstance(v, (int, np.integer)):
            if not -2 ** 63 <= int(v) < 2 ** 63:
                raise ValueError(f"{where} must be an integer within 64 bits, got an integer "
                                 f"of {len(str(int(v)))} digits")
            return
        if isinstance(v, (float, np.floating)):
            if not math.isfinite(v):
                raise ValueError(f"{where} must be finite, got {v!r}")
            return
        if isinstance(v, (list, tuple)):
            for i, item in enumerate(v):
                check(f"{where}[{i}]", item, depth + 1)
            return
        if isinstance(v, dict):
            for k, item in v.items():
                if not isinstance(k, str):
                    raise TypeError(f"{where}: option names must be strings, got {k!r}")
                check(f"{where}[{k!r}]", item, depth + 1)
            return
        raise TypeError(f"{where} must be a bool, number, string, list or dict, got "
                        f"{type(v).__name__}")

    check(name, value, 0)
    return dict(value)
