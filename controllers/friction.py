"""Dry-friction compensation, written once (used by LQR, PID, SwingUp and MPC).

A controller that wants a *net* force ``F`` on the cart asks the actuator for more, so that
the plant's dry friction takes away exactly the surplus:

* ``"paper"`` (eq. 21 dead zone, no net force while ``|u| < c``, else ``u -/+ c``):
  ``u = F + c sign(F)`` with ``sign(0) = 0``. This inverts the dead zone exactly: the plant
  then applies ``u - c sign(u) = F``.
* ``"coulomb"`` (friction ``-c sign(x_dot)`` while the cart moves, stiction at rest):
  ``u = F + c sign(x_dot)`` while ``|x_dot| > v_stick``, else ``u = F + c sign(F)`` (just
  enough to break away in the wanted direction).
* ``"stiction"``, ``"stribeck"``: compensated as ``"coulomb"`` with the Coulomb level;
  the breakaway surplus (``stiction_ratio``), the Stribeck decay and an asymmetry
  (``mu_asymmetry``, whose mean level ``c`` is compensated) are left to the feedback.
* ``"none"``: ``u = F``.

Here ``c = mu (M+m) g`` (:attr:`plant.PlantParams.coulomb_force`). :func:`compensate` is a
plain function of floats that the compiled laws of LQR and PID call, so the fused batch
kernel compiles it with them (:data:`compensate_kernel` is it compiled alone).
"""
from __future__ import annotations

import math

import numba
from numba.extending import register_jitable

from plant import PlantParams
from plant.dynamics import FRICTION_COULOMB, FRICTION_NONE, FRICTION_PAPER
from plant.validation import check_real

__all__ = ["compensate", "compensate_kernel", "FrictionCompensation"]


@register_jitable
def compensate(force, x_dot, c, model, v_stick):
    """The actuator force that makes the net force on the cart equal ``force``.

    Parameters
    ----------
    force : float
        Wanted net force ``F`` (N).
    x_dot : float
        Cart velocity (m/s); read by the Coulomb model only.
    c : float
        Dry-friction force magnitude ``mu (M+m) g`` (N), >= 0.
    model : int
        Friction code: 0 none, 1 the paper's dead zone, 2 Coulomb (:mod:`plant.dynamics`).
    v_stick : float
        Stiction velocity of the Coulomb model (m/s).

    Returns
    -------
    float
        ``u`` (before the actuator limit).

    See Also
    --------
    FrictionCompensation : the same rule as a controller option
    """
    if model == FRICTION_PAPER or (model == FRICTION_COULOMB and abs(x_dot) <= v_stick):
        if force > 0.0:
            return force + c
        if force < 0.0:
            return force - c
        return force
    if model == FRICTION_COULOMB:
        if x_dot > 0.0:
            return force + c
        return force - c
    return force


compensate_kernel = numba.njit(cache=True, nogil=True)(compensate)


class FrictionCompensation:
    """The friction a controller compensates: a model code, ``c`` and the stiction speed.

    Parameters
    ----------
    spec : PlantParams or float
        A parameter set (its friction model, ``mu (M+m) g`` and stiction velocity are used),
        or a dead-zone force ``c`` in N (>= 0, the paper's friction rule).

    See Also
    --------
    compensate : the compensation of one command
    LQR : a controller that uses it

    Examples
    --------
    >>> from plant import PAPER
    >>> comp = FrictionCompensation(PAPER)
    >>> round(comp.force, 6), comp(10.0, 0.0), comp(0.0, 0.0)
    (29.4, 39.4, 0.0)
    """

    def __init__(self, spec):
        if isinstance(spec, PlantParams):
            # the breakaway and Stribeck models are compensated at their Coulomb level
            self._model = min(spec.friction_code, FRICTION_COULOMB)
            self._c = spec.coulomb_force if spec.friction != "none" else 0.0
            self._v = spec.stiction_velocity
        elif isinstance(spec, bool) or spec is None:
            raise TypeError("friction_compensation must be a PlantParams or a dead-zone "
                            f"force in N, got {spec!r}")
        else:
            c = check_real("friction_compensation", spec, low=0.0)
            if not math.isfinite(c):
                raise ValueError(f"friction_compensation must be a finite force (N), got {c}")
            self._model = FRICTION_PAPER
            self._c = c
            self._v = 0.0
        if self._c == 0.0:
            self._model = FRICTION_NONE

    def __call__(self, force: float, x_dot: float) -> float:
        """Actuator force for the net force ``force`` at cart speed ``x_dot``
        (:func:`compensate`)."""
        return compensate(force, x_dot, self._c, self._model, self._v)

    @property
    def force(self) -> float:
        """Dry-friction magnitude ``c`` (N); 0 when there is nothing to compensate."""
        return self._c

    @property
    def stiction_velocity(self) -> float:
        """Stiction velocity of the Coulomb model (m/s)."""
        return self._v

    @property
    def model(self) -> int:
        """Friction model code (0 none, 1 paper dead zone, 2 Coulomb)."""
        return self._model

    @property
    def active(self) -> bool:
        """Whether the compensation changes anything (``c > 0``)."""
        return self._c > 0.0

    def __repr__(self) -> str:
        name = {FRICTION_NONE: "none", FRICTION_PAPER: "paper", FRICTION_COULOMB: "coulomb"}
        return f"FrictionCompensation({name[self._model]}, c={self._c!r})"
