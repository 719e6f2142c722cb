"""Disturbance forces on the cart (:class:`Disturbance`, the harness's callable
:class:`DisturbanceForce`) and the small checks a scenario's description shares with them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from plant.validation import check_positive, check_real

__all__ = ["Disturbance", "DisturbanceForce", "DISTURBANCE_KINDS", "FrozenDict"]

#: Kinds of disturbance force on the cart.
DISTURBANCE_KINDS = ("impulse", "step", "pulse")


class FrozenDict(dict):
    """A read-only, hashable, picklable ``dict`` (the overrides of a frozen Scenario)."""

    def _readonly(self, *args, **kwargs):
        """Refuse: the overrides of a frozen scenario cannot change."""
        raise TypeError("scenario overrides are read-only; use dataclasses.replace")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly
    __ior__ = _readonly

    def __hash__(self):
        return hash(tuple(sorted(self.items())))

    def __reduce__(self):
        return (FrozenDict, (dict(self),))


def _bad(key, message):
    return ValueError(f"{key}: {message}")


def _opt_positive(key, value, allow_inf=False):
    if value is None:
        return None
    try:
        return check_positive(key, value, allow_inf=allow_inf)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


def _real(key, value, **kw):
    try:
        return check_real(key, value, **kw)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


@dataclass(frozen=True)
class Disturbance:
    """One external force on the cart, added to the actuator's force (after saturation).

    Attributes
    ----------
    kind : {"impulse", "step", "pulse"}
        ``"impulse"``: ``magnitude`` is an impulse (N s) delivered as a constant force over
        ``duration`` (0: over one plant step), so the momentum given is exact whatever the
        step. ``"step"``: a force of ``magnitude`` N from ``time`` on (``duration`` must be 0).
        ``"pulse"``: a force of ``magnitude`` N during ``[time, time + duration)``.
    time : float
        Start (s), >= 0.
    magnitude : float
        N s for an impulse, N otherwise; finite, any sign (positive pushes towards +x).
    duration : float
        Length (s), >= 0; > 0 for a pulse, 0 for a step.
    """

    kind: str
    time: float
    magnitude: float
    duration: float = 0.0

    def __post_init__(self):
        if not isinstance(self.kind, str) or self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"kind must be one of {', '.join(map(repr, DISTURBANCE_KINDS))};"
                             f" got {self.kind!r}")
        object.__setattr__(self, "time", _real("time", self.time, low=0.0))
        object.__setattr__(self, "magnitude", _real("magnitude", self.magnitude))
        object.__setattr__(self, "duration", _real("duration", self.duration, low=0.0))
        if self.kind == "pulse" and self.duration == 0.0:
            raise ValueError("duration: a pulse needs a duration > 0")
        if self.kind == "step" and self.duration != 0.0:
            raise ValueError("duration: a step lasts to the end of the run; leave duration 0")

    def steps(self, dt: float) -> tuple[int, int, float]:
        """``(k0, k1, force)``: the force acts during plant steps ``k0 <= k < k1``."""
        k0 = int(math.ceil(self.time / dt - 1e-9))
        if self.kind == "step":
            return k0, 2 ** 62, self.magnitude
        n = max(1, int(round(self.duration / dt)))
        force = self.magnitude / (n * dt) if self.kind == "impulse" else self.magnitude
        return k0, k0 + n, force

    def to_dict(self) -> dict:
        """The TOML/JSON table of this disturbance."""
        return {"kind": self.kind, "time": self.time, "magnitude": self.magnitude,
                "duration": self.duration}


class DisturbanceForce:
    """The callable ``disturbance(t) -> force`` that :func:`analysis.simulate` takes.

    Built for one plant step ``dt``: the harness calls it at ``t = k dt`` and holds the value
    over step ``k``. Picklable (a plain class), so scenarios run in worker processes.
    """

    def __init__(self, disturbances: Sequence[Disturbance], dt: float):
        self.dt = check_positive("dt", dt)
        self.windows = tuple(d.steps(self.dt) for d in disturbances)

    def __call__(self, t: float) -> float:
        k = int(round(t / self.dt))
        return float(sum(f for k0, k1, f in self.windows if k0 <= k < k1))
