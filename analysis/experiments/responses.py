"""Standard responses of a balancing controller: a cart-position step and a push.

* :func:`cart_step`: the rod upright at rest with the cart at ``x = -step``, the reference
  ``x = 0``: for a law that reads ``x - x_ref`` (LQR, MPC, their observed variants) this is a
  reference step of ``step`` metres. Rise time (10-90 %), overshoot, the time into a 2 % band, the
  final error, the initial move the wrong way (the cart-pole is non-minimum-phase in ``x``)
  and the largest rod angle on the way. A controller that does not read ``x`` (the PIDs on
  ``theta``) cannot track it, and one that reads only part of the state (behind an
  estimator, which starts at the origin) would measure its estimator's start-up, not a
  reference step: their responses say so instead of numbers.
* :func:`push_response`: the rod upright at rest, an impulse on the cart; the largest
  ``|theta|`` and ``|x|`` after it and the recovery time: from the push until ``|theta|``
  stays below the success tolerance (:data:`analysis.evaluation.verdict.BALANCE_TOLERANCE`) to the end.

Both run :func:`analysis.simulate` on the generic path with the controller designed on the
plant itself (no mismatch), so they describe the law, not its robustness.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.model import check_plant
from plant.validation import check_positive
from plant import Loop

from plant.disturbances import Disturbance, DisturbanceForce
from plant.sensors import STATE_NAMES

from analysis.simulation.harness import controller_reads, simulate
from analysis.evaluation.verdict import BALANCE_TOLERANCE, wrap

__all__ = ["StepResponse", "PushResponse", "cart_step", "push_response", "tracks_x", "DEFAULT_PUSH"]



#: The band (share of the step) of :attr:`StepResponse.x_band_time`.
STEP_BAND = 0.02


def _time_in_band(t, err, band) -> float:
    """The first time after which ``err`` stays within ``band`` (inf if the last sample is
    outside it)."""
    outside = np.nonzero(np.asarray(err) > band)[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return math.inf if last == len(err) - 1 else float(t[last + 1])

def tracks_x(controller) -> bool:
    """Whether a controller can follow a cart-position reference: it reads ``x``
    (:func:`analysis.simulation.harness.controller_reads`).

    Parameters
    ----------
    controller : Controller
    """
    return "x" in controller_reads(controller)


@dataclass(frozen=True)
class StepResponse:
    """A cart-position step of :func:`cart_step`.

    Attributes
    ----------
    name : str
    step : float
        Size of the step (m).
    tracks : bool
        Whether the controller reads ``x`` at all (else every number is NaN).
    completed : bool
        The run reached its end without diverging.
    rise_time : float
        10 % to 90 % of the step (s; inf if 90 % is never reached).
    overshoot : float
        Largest travel past the reference, as a share of the step (>= 0).
    x_band_time : float
        Time after which the cart stays within :data:`STEP_BAND` of the step around the
        reference (s; inf if it never does): the step response's own measure, apart from
        the comparison's settling time (the rod's time to balance).
    final_error : float
        ``|x|`` at the end (m).
    undershoot : float
        Largest move the wrong way at the start, as a share of the step.
    peak_abs_theta : float
        Largest ``|theta|`` during the move (rad).
    t_final : float
    reason : str
        Why there are no numbers (``""`` when there are).
    """

    name: str
    step: float
    tracks: bool
    completed: bool
    rise_time: float
    overshoot: float
    x_band_time: float
    final_error: float
    undershoot: float
    peak_abs_theta: float
    t_final: float
    reason: str = ""


@dataclass(frozen=True)
class PushResponse:
    """The response of :func:`push_response` to an impulse on the cart.

    Attributes
    ----------
    name : str
    impulse : float
        The impulse (N s).
    completed : bool
    peak_abs_theta : float
        Largest ``|theta|`` after the push (rad).
    peak_abs_x : float
        Largest ``|x|`` after the push (m).
    recovery_time : float
        From the push until ``|theta| < tolerance`` to the end (s; inf if never).
    tolerance : float
        The band of the recovery time (rad).
    final_abs_x : float
        ``|x|`` at the end (m): where the cart was left.
    """

    name: str
    impulse: float
    completed: bool
    peak_abs_theta: float
    peak_abs_x: float
    recovery_time: float
    tolerance: float
    final_abs_x: float


def _check(factory, plant):
    if not callable(factory):
        raise TypeError("factory must be a factory plant -> Controller")
    check_plant(plant)


def cart_step(factory, plant, *, step=0.5, t_final=10.0, dt=1e-3, integrator="paper",
              name="") -> StepResponse:
    """A cart-position step of ``step`` metres (from ``x = -step`` to the reference 0).

    Parameters
    ----------
    factory : callable
        ``factory(plant) -> Controller``, designed on ``plant``.
    plant : CartPole
    step : float
        Step size (m), > 0.
    t_final : float
        Duration (s), > 0.
    dt : float
        Plant step (s).
    integrator : str
        As in :func:`analysis.simulate`.
    name : str
        Label.

    Returns
    -------
    StepResponse
    """
    _check(factory, plant)
    step = check_positive("step", step)
    t_final = check_positive("t_final", t_final)
    controller = factory(plant)
    nan = math.nan
    if not tracks_x(controller):
        return StepResponse(name, step, False, False, nan, nan, nan, nan, nan, nan, t_final,
                            reason="does not read x: it cannot follow a cart reference")
    if controller_reads(controller) != STATE_NAMES:
        return StepResponse(name, step, True, False, nan, nan, nan, nan, nan, nan, t_final,
                            reason="behind an estimator: a start away from the origin "
                                   "would measure the estimator's start-up, not a step")
    tr = simulate(plant, controller, (-step, 0.0, 0.0, 0.0), t_final, dt, integrator,
                  record_info=False)
    if not tr.completed:
        return StepResponse(name, step, True, False, nan, nan, nan, nan, nan, nan, t_final,
                            reason=f"the run stopped: {tr.message}")
    t, x = tr.t, tr.s[:, 0]
    progress = (x + step) / step                # 0 at the start, 1 at the reference
    r10, r90 = np.nonzero(progress >= 0.1)[0], np.nonzero(progress >= 0.9)[0]
    rise = float(t[r90[0]] - t[r10[0]]) if r90.size else math.inf
    return StepResponse(
        name, step, True, True, rise_time=rise,
        overshoot=max(0.0, float(progress.max() - 1.0)),
        x_band_time=_time_in_band(t, np.abs(x), STEP_BAND * step),
        final_error=float(abs(x[-1])), undershoot=max(0.0, float(-progress.min())),
        peak_abs_theta=float(np.abs(wrap(tr.s[:, 2])).max()), t_final=t_final)


#: The push of :func:`push_response` by default: 20 N s over 0.1 s from t = 1 s.
DEFAULT_PUSH = Disturbance("impulse", 1.0, 20.0, 0.1)


def push_response(factory, plant, *, push=DEFAULT_PUSH, t_final=10.0, dt=1e-3,
                  integrator="paper", tolerance=BALANCE_TOLERANCE, theta_limit=None,
                  name="") -> PushResponse:
    """The response to an impulse on the cart, the rod upright at rest before it.

    Parameters
    ----------
    factory : callable
        ``factory(plant) -> Controller``, designed on ``plant``.
    plant : CartPole
    push : plant.disturbances.Disturbance
        The impulse (``kind="impulse"``; its ``magnitude`` in N s, any sign but 0, delivered
        as a constant force over its ``duration``, 0: one plant step), starting at its
        ``time``, before ``t_final``; default :data:`DEFAULT_PUSH`.
    t_final, dt, integrator, theta_limit
        As in :func:`analysis.simulate`.
    tolerance : float
        The band (rad) of the recovery time, > 0.
    name : str
        Label.

    Returns
    -------
    PushResponse
    """
    _check(factory, plant)
    if not isinstance(push, Disturbance) or push.kind != "impulse":
        raise TypeError(f"push must be a Disturbance of kind 'impulse', got {push!r}")
    impulse, t_push = push.magnitude, push.time
    if impulse == 0.0:
        raise ValueError("push: its impulse (magnitude) must not be 0")
    t_final = check_positive("t_final", t_final)
    if t_push >= t_final:
        raise ValueError(f"push: its time must be before t_final = {t_final}; got {t_push}")
    tolerance = check_positive("tolerance", tolerance)
    force = DisturbanceForce([push], dt)
    tr = simulate(plant, factory(plant), (0.0, 0.0, 0.0, 0.0), t_final, dt, integrator,
                  loop=Loop(disturbance=force, theta_limit=theta_limit), record_info=False)
    after = tr.t >= t_push - 1e-12
    th = np.abs(wrap(tr.s[:, 2]))
    x = np.abs(tr.s[:, 0])
    recovery = math.inf
    if tr.completed:
        outside = np.nonzero(after & ~(th < tolerance))[0]
        if outside.size == 0:
            recovery = 0.0
        elif outside[-1] < th.size - 1:
            recovery = float(tr.t[outside[-1] + 1] - t_push)
    return PushResponse(name, impulse, bool(tr.completed), float(th[after].max()),
                        float(x[after].max()), recovery, tolerance, float(x[-1]))
