"""Operating conditions of an experiment: the initial state and plant variations.

A :class:`Scenario` names one condition (initial state, plant parameters replaced);
:func:`scenario_grid` spans initial angles times parameter variations for robust tuning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Mapping

import numpy as np

from plant import CartPole, PlantParams
from plant.validation import check_real, check_state

#: Plant parameters a robust-tuning scenario grid may vary.
VARIABLE_PARAMS = ("M", "m", "l", "J", "b", "mu", "g")
_PARAM_FIELDS = tuple(f.name for f in fields(PlantParams) if f.name not in ("name",))


@dataclass(frozen=True)
class Scenario:
    """One operating condition of a robust tuning problem.

    Attributes
    ----------
    s0 : tuple of 4 floats or None
        Initial state; ``None`` uses :func:`tune_pid`'s ``s0``.
    params : Mapping[str, float]
        Plant parameters replaced for this scenario (absolute values, applied with
        :meth:`plant.CartPole.with_params`), e.g. ``{"m": 6.0}``.
    name : str
        Label for reports.
    """

    s0: tuple | None = None
    params: Mapping[str, float] = field(default_factory=dict)
    name: str = ""

    def __post_init__(self):
        if self.s0 is not None:
            object.__setattr__(self, "s0", tuple(check_state("scenario s0", self.s0)))
        if not isinstance(self.params, Mapping):
            raise TypeError("scenario params must be a mapping of PlantParams fields")
        for key in self.params:
            if key not in _PARAM_FIELDS:
                raise ValueError(f"scenario params: unknown plant parameter {key!r}; allowed "
                                 f"{', '.join(_PARAM_FIELDS)}")
        object.__setattr__(self, "params", dict(self.params))

    @classmethod
    def from_mapping(cls, table: Mapping) -> "Scenario":
        """A scenario from one flat table: optional ``s0`` and ``name``, the rest plant
        parameters (the form of a TOML ``[[scenario]]`` table)."""
        t = dict(table)
        return cls(s0=t.pop("s0", None), name=str(t.pop("name", "")), params=t)


def scenario_grid(plant, theta0=(math.pi / 4,), vary=(), spread=0.2,
                  corners=False) -> tuple[Scenario, ...]:
    """Scenarios for robust tuning: initial angles times plant parameter variations.

    Parameters
    ----------
    plant : CartPole
        The nominal plant (its values are scaled).
    theta0 : sequence of float
        Initial rod angles (rad); the cart starts at rest at ``x = 0``.
    vary : sequence of str
        Plant parameters to vary, e.g. ``("m", "M", "l", "mu")``.
    spread : float
        Relative variation, in ``[0, 1)``: each varied parameter takes ``(1 -/+ spread)``
        times its nominal value.
    corners : bool
        ``False``: nominal plus one parameter at a time at each extreme (``1 + 2 k`` plants);
        ``True``: nominal plus every corner of the box (``1 + 2^k`` plants).

    Returns
    -------
    tuple of Scenario
    """
    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
    angles = np.atleast_1d(np.asarray(theta0, dtype=float))
    if angles.ndim != 1 or angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError("theta0 must be a non-empty sequence of finite angles (rad)")
    spread = check_real("spread", spread, low=0.0, high=1.0, high_open=True)
    names = list(vary)
    for name in names:
        if name not in VARIABLE_PARAMS:
            raise ValueError(f"vary: {name!r} is not a variable plant parameter; allowed "
                             f"{', '.join(map(repr, VARIABLE_PARAMS))}")
    if len(set(names)) != len(names):
        raise ValueError(f"vary must not repeat a parameter, got {names}")
    nominal = plant.params
    variants = [{}]
    if names:
        if corners:
            for signs in np.ndindex(*(2,) * len(names)):
                variants.append({n: getattr(nominal, n) * (1 + spread * (2 * s - 1))
                                 for n, s in zip(names, signs)})
        else:
            for n in names:
                for sgn in (-1, 1):
                    variants.append({n: getattr(nominal, n) * (1 + sgn * spread)})
    out = []
    for th in angles:
        for var in variants:
            label = ", ".join(f"{k}={v:.4g}" for k, v in var.items()) or "nominal"
            out.append(Scenario(s0=(0.0, 0.0, float(th), 0.0), params=var,
                                name=f"theta0={th:.4f}, {label}"))
    return tuple(out)
