"""The rows of a robustness sweep on a :class:`plant.Mechanism`: one closed-loop balancing run
per row and its verdict on the mechanism's whole state.

:func:`analysis.robustness.sampled.monte_carlo` and
:func:`analysis.robustness.attraction.region_of_attraction` take any mechanism through the
plant protocol (``state_names``, ``angles``, ``positions``, ``target``, ``params``,
``with_params``); this module runs their rows. Each run is the mechanism's own compiled step
(:class:`plant.Simulator`), the controller called every ``controller.dt`` (every step for
``None``) on the exact state, its command held in between and saturated at the force limit:
the closed loop of :func:`analysis.simulate`, which does not take a mechanism yet (when it
does, the rows should call it).

The verdict is the toolkit's rule (:func:`analysis.evaluation.verdict.success_mask`) read on
the whole state: the run completed; *every* angle's deviation from its target, wrapped to
``[-pi, pi)``, stays below the tolerance over the closing second; *every* position
coordinate stays within the track of its target throughout; and every position
coordinate's mean speed over the closing second is below
:data:`analysis.evaluation.verdict.SETTLED_SPEED` (a mechanism without a position, the
Furuta pendulum or the acrobot, has nothing to settle or keep on a track). The statistics
(:data:`MECHANISM_METRICS`) are recorded per row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.mechanisms.lagrangian import MECHANISM_INTEGRATORS
from plant.simulator import STATUS_BAD_FORCE, STATUS_COMPLETED, Simulator, hold_steps
from plant.validation import check_choice, check_positive, check_real, check_state

from analysis.evaluation.verdict import (BALANCE_TOLERANCE, BALANCE_WINDOW, DEFAULT_TRACK,
                                         Criterion, failure_masks, success_mask)

__all__ = ["MechanismExperiment", "MECHANISM_METRICS", "mechanism_experiment",
           "mechanism_rollout", "run_statistics", "mechanism_rows", "mechanism_failures",
           "DEFAULT_OFFSET"]

#: The statistics of one run (per row): the closing second's largest wrapped deviation of
#: any angle from its target (rad), the largest deviation of any position coordinate from
#: its target over the run (m), the largest mean speed of a position coordinate over the
#: closing second (m/s), and the largest |input| applied.
MECHANISM_METRICS = ("tail_max_abs_angle", "max_abs_position", "end_speed", "peak_input")
#: The default initial state's offset of every angle from its target (rad).
DEFAULT_OFFSET = 0.05


@dataclass(frozen=True)
class MechanismExperiment:
    """One balancing run of a mechanism in a sweep, and how it is judged (frozen,
    validated when made).

    Attributes
    ----------
    s0 : tuple of float or None
        The initial state (the mechanism's ``state_names`` order); ``None``: the target with
        every angle :data:`DEFAULT_OFFSET` rad away from it.
    t_final : float
        Duration (s), > 0; at least the closing window (1 s) long.
    dt : float
        Plant step (s), > 0.
    integrator : {"euler", "semi-implicit", "rk4"}
        The plant's scheme.
    track : float
        Half-length (m) each position coordinate must stay within of its target
        (``inf``: unlimited).
    tolerance : float
        Wrapped deviation (rad) every angle must stay below over the closing second.
    angle_limit : float or None
        Stop a run (diverged) once an angle is further than this from its target (rad, the
        simulator's ``theta_limit``); ``None``: no limit.

    Examples
    --------
    >>> MechanismExperiment(t_final=5.0).integrator
    'rk4'
    """

    s0: tuple | None = None
    t_final: float = 10.0
    dt: float = 1e-3
    integrator: str = "rk4"
    track: float = DEFAULT_TRACK
    tolerance: float = BALANCE_TOLERANCE
    angle_limit: float | None = None

    def __post_init__(self):
        put = object.__setattr__
        if self.s0 is not None:
            s0 = np.asarray(self.s0, dtype=float).ravel() if not isinstance(self.s0, str) \
                else None
            if s0 is None or s0.size == 0 or not np.all(np.isfinite(s0)):
                raise ValueError(f"s0 must be a finite state vector or None, got {self.s0!r}")
            put(self, "s0", tuple(float(v) for v in s0))
        put(self, "t_final", check_real("t_final", self.t_final, low=BALANCE_WINDOW))
        put(self, "dt", check_positive("dt", self.dt))
        check_choice("integrator", self.integrator, MECHANISM_INTEGRATORS)
        put(self, "track", check_positive("track", self.track, allow_inf=True))
        put(self, "tolerance", check_positive("tolerance", self.tolerance))
        if self.angle_limit is not None:
            put(self, "angle_limit", check_positive("angle_limit", self.angle_limit,
                                                    allow_inf=True))

    def initial_state(self, mech) -> np.ndarray:
        """The run's initial state on ``mech`` (checked against its states).

        Parameters
        ----------
        mech : Mechanism
        """
        if self.s0 is None:
            s = mech.target
            for a in mech.angles:
                s[mech.state_index(a)] += DEFAULT_OFFSET
            return s
        return check_state("s0", self.s0, mech.n_states)

    @property
    def criterion(self) -> Criterion:
        """The verdict's criterion of these runs."""
        return Criterion(tolerance=self.tolerance,
                         track=None if self.track == math.inf else self.track)


def mechanism_experiment(scenario) -> MechanismExperiment:
    """``scenario`` as a :class:`MechanismExperiment`: ``None`` (the defaults), a mapping of
    its fields, or one itself; anything else a ``TypeError``.

    Parameters
    ----------
    scenario : None, Mapping or MechanismExperiment
    """
    if scenario is None:
        return MechanismExperiment()
    if isinstance(scenario, MechanismExperiment):
        return scenario
    if isinstance(scenario, dict) or hasattr(scenario, "keys"):
        fields = MechanismExperiment.__dataclass_fields__
        unknown = sorted(set(scenario) - set(fields))
        if unknown:
            raise ValueError(f"scenario: unknown field {unknown[0]!r} for a mechanism's run; "
                             f"the fields are {', '.join(fields)}")
        return MechanismExperiment(**dict(scenario))
    raise TypeError("scenario: a sweep on a mechanism takes None, a mapping or an "
                    f"analysis.robustness.mechanism_runs.MechanismExperiment, got "
                    f"{type(scenario).__name__}")


def mechanism_rollout(mech, controller, s0, experiment: MechanismExperiment) -> tuple:
    """One closed-loop run of ``controller`` on ``mech`` from ``s0``.

    Parameters
    ----------
    mech : Mechanism
    controller : Controller
        Reset first; called ``controller(t, s)`` on the exact state every ``controller.dt``
        (``None``: every step), its command held in between.
    s0 : array_like
        Initial state.
    experiment : MechanismExperiment
        Duration, step and scheme.

    Returns
    -------
    S : ndarray (K+1, n)
        The states (``K`` steps taken; fewer than asked when the run diverged).
    U : ndarray (K,)
        The applied (saturated) inputs.
    status : int
        0 (completed) or the code of :data:`plant.simulator.STATUS_MESSAGES` it ended with.
    """
    dt = experiment.dt
    n = int(math.ceil(experiment.t_final / dt - 1e-9))
    ratio = hold_steps("controller dt", getattr(controller, "dt", None), dt)
    sim = Simulator(mech, dt, experiment.integrator, theta_limit=experiment.angle_limit)
    S = np.empty((n + 1, mech.n_states))
    U = np.empty(n)
    S[0] = sim.reset(s0)
    controller.reset()
    u = 0.0
    k = 0
    while k < n:
        if k % ratio == 0:
            u = float(controller(k * dt, S[k]))
            if not math.isfinite(u):
                return S[:k + 1], U[:k], STATUS_BAD_FORCE
        S[k + 1] = sim.step(u)
        if not sim.completed:
            return S[:k + 1], U[:k], sim.status
        U[k] = sim.applied_force
        k += 1
    return S, U, STATUS_COMPLETED


def run_statistics(mech, S, U, dt) -> dict:
    """The :data:`MECHANISM_METRICS` of one run.

    Parameters
    ----------
    mech : Mechanism
    S : ndarray (K+1, n)
        The run's states.
    U : ndarray (K,)
        Its inputs.
    dt : float
        Its step (s).
    """
    target = mech.target
    window = max(1, int(round(BALANCE_WINDOW / dt)))
    tail = S[-window:]
    ang = [mech.state_index(a) for a in mech.angles]
    pos = [mech.state_index(c) for c in mech.positions]
    dev = (tail[:, ang] - target[ang] + math.pi) % (2 * math.pi) - math.pi
    out = {"tail_max_abs_angle": float(np.max(np.abs(dev))) if ang else 0.0,
           "max_abs_position": float(np.max(np.abs(S[:, pos] - target[pos]))) if pos else 0.0,
           "end_speed": 0.0,
           "peak_input": float(np.max(np.abs(U))) if U.size else 0.0}
    if pos and S.shape[0] > window:
        moved = np.abs(S[-1, pos] - S[-1 - window, pos]) / (window * dt)
        out["end_speed"] = float(np.max(moved))
    elif pos:
        out["end_speed"] = math.inf
    return out


def mechanism_rows(controller, plants, s0s, experiment: MechanismExperiment) -> tuple:
    """Run ``controller`` on each of ``plants`` from the matching row of ``s0s`` and judge
    every run.

    Parameters
    ----------
    controller : Controller
        Designed once (on the nominal plant); reset before each run.
    plants : sequence of Mechanism
        One per row.
    s0s : array_like (rows, n)
        Initial states.
    experiment : MechanismExperiment

    Returns
    -------
    success : ndarray of bool (rows,)
    status : ndarray (rows,)
    metrics : dict of ndarray (rows,)
        Each of :data:`MECHANISM_METRICS`; a diverged run's closing-window statistics are
        ``inf``, its excursion and peak input those of the states it reached.
    """
    rows = len(plants)
    status = np.zeros(rows)
    metrics = {k: np.full(rows, math.inf) for k in MECHANISM_METRICS}
    for i, (mech, s0) in enumerate(zip(plants, s0s)):
        S, U, st = mechanism_rollout(mech, controller, s0, experiment)
        status[i] = st
        for k, v in run_statistics(mech, S, U, experiment.dt).items():
            # a diverged run: how far it went on the states it reached, no closing window
            metrics[k][i] = v if st == STATUS_COMPLETED or k in ("max_abs_position",
                                                                  "peak_input") else math.inf
    success = success_mask(status == STATUS_COMPLETED, metrics["tail_max_abs_angle"],
                           metrics["max_abs_position"], metrics["end_speed"],
                           experiment.criterion)
    return success, status, metrics


def mechanism_failures(status, metrics, experiment: MechanismExperiment) -> dict:
    """Which rows fail which test of the verdict (:func:`~analysis.evaluation.verdict.
    failure_masks` on the whole-state statistics): ``"diverged"``, ``"off track"``, ``"not
    balanced"``, ``"not settled"`` boolean arrays.

    Parameters
    ----------
    status : array_like (rows,)
    metrics : Mapping of array_like (rows,)
        :data:`MECHANISM_METRICS`.
    experiment : MechanismExperiment
    """
    return failure_masks(np.asarray(status) == STATUS_COMPLETED, metrics["tail_max_abs_angle"],
                         metrics["max_abs_position"], metrics["end_speed"],
                         experiment.criterion)
