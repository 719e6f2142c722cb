"""The rows of a robustness sweep on a :class:`plant.Mechanism`: one closed-loop balancing run
per row, judged by the toolkit's verdict on the mechanism's named coordinates.

:func:`analysis.robustness.sampled.monte_carlo` (and its :func:`~analysis.robustness.sampled.
rerun_sample`) and :func:`analysis.robustness.attraction.region_of_attraction` take any
mechanism through the plant protocol (``state_names``, ``angles``, ``positions``,
``target``, ``params``, ``with_params``); this module describes their experiment
(:class:`MechanismExperiment`) and runs their rows. Each run is :func:`analysis.simulate` on
the mechanism (:func:`mechanism_run`), and its verdict is
:func:`analysis.evaluation.verdict.success` with the mechanism's
:func:`~analysis.evaluation.coordinates.coordinates_of`: the run completed; every angle's
deviation from its target, wrapped to ``[-pi, pi)``, stays below the tolerance over the
closing second; every position coordinate keeps ``|q| <= track`` throughout; and the
actuated coordinate, when it is a position, has settled (its mean speed over the closing
second below :data:`analysis.evaluation.verdict.SETTLED_SPEED`). A mechanism without a
position (the Furuta pendulum, the acrobot) is judged on its angles alone. The statistics
(:data:`MECHANISM_METRICS`) are the verdict's own inputs
(:func:`analysis.evaluation.verdict.coordinate_inputs`), recorded per row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.mechanisms.lagrangian import MECHANISM_INTEGRATORS
from plant.simulator import Loop
from plant.validation import check_choice, check_positive, check_real, check_state

from analysis.evaluation.coordinates import coordinates_of
from analysis.evaluation.verdict import (BALANCE_TOLERANCE, BALANCE_WINDOW, DEFAULT_TRACK,
                                         Criterion, coordinate_inputs, success)
from analysis.simulation.harness import simulate

__all__ = ["MechanismExperiment", "MECHANISM_METRICS", "mechanism_experiment",
           "mechanism_run", "mechanism_rows", "DEFAULT_OFFSET"]

#: The statistics of one run (per row), the verdict's inputs on the mechanism's coordinates:
#: the closing second's largest wrapped deviation of any angle from its target (rad), the
#: largest ``|q|`` of any position coordinate over the run (m; 0 for a mechanism without
#: one), the actuated position's mean speed over the closing second (m/s; NaN where the
#: actuated coordinate is an angle: not judged), and the largest |input| applied.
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
        Half-length (m) of the track: every position coordinate keeps ``|q| <= track``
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


def mechanism_run(controller, mech, s0, experiment: MechanismExperiment):
    """One closed-loop run of ``controller`` on ``mech`` from ``s0``: :func:`analysis.simulate`
    with the experiment's duration, step, scheme and angle limit (the exact state, no
    recorded diagnostics).

    Parameters
    ----------
    controller : Controller
        Reset by the run; called every ``controller.dt`` (``None``: every step).
    mech : Mechanism
    s0 : array_like
        Initial state (``mech.state_names`` order).
    experiment : MechanismExperiment

    Returns
    -------
    Trajectory
    """
    return simulate(mech, controller, s0, experiment.t_final, experiment.dt,
                    experiment.integrator, loop=Loop(theta_limit=experiment.angle_limit),
                    record_info=False)


def mechanism_rows(controller, plants, s0s, experiment: MechanismExperiment) -> tuple:
    """Run ``controller`` on each of ``plants`` from the matching row of ``s0s``
    (:func:`mechanism_run`) and judge every run by
    :func:`analysis.evaluation.verdict.success` on the plant's coordinates.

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
        The rollout status (:data:`plant.simulator.STATUS_MESSAGES`).
    metrics : dict of ndarray (rows,)
        Each of :data:`MECHANISM_METRICS`; a diverged run's closing-window statistics are
        ``inf``, its excursion and peak input those of the states it reached.
    """
    rows = len(plants)
    status = np.zeros(rows)
    ok = np.zeros(rows, dtype=bool)
    metrics = {k: np.full(rows, math.inf) for k in MECHANISM_METRICS}
    criterion = experiment.criterion
    for i, (mech, s0) in enumerate(zip(plants, s0s)):
        traj = mechanism_run(controller, mech, s0, experiment)
        coords = coordinates_of(mech)
        ok[i] = success(traj, criterion=criterion, coordinates=coords).ok
        status[i] = traj.meta["rollout_status"]
        got = coordinate_inputs(traj, coords, criterion.window)
        metrics["max_abs_position"][i] = got["max_abs_x"] if coords.positions else 0.0
        metrics["peak_input"][i] = float(np.max(np.abs(traj.u))) if traj.u.size else 0.0
        if traj.completed:          # a diverged run has no closing window: inf, as before
            metrics["tail_max_abs_angle"][i] = got["tail"]
            metrics["end_speed"][i] = got["end_speed"]
    return ok, status, metrics
