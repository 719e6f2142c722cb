"""Every controller on every scenario: the comparison the toolkit exists for.

:func:`compare` runs controller *factories* (``factory(plant) -> Controller``) over
:class:`~analysis.scenarios.scenario.Scenario` objects and returns a frozen :class:`Comparison`: the
trajectories and one metrics row per (scenario, controller). Nothing is skipped: a controller
that cannot do a scenario runs and fails with a reason; a run that cannot be made at all (a
refused design, a controller that cannot run at the scenario's rate, or one that reads what
the sensor does not measure and has no estimator) is an N/A row (``applicable`` False) with a
one-line reason; a factory that breaks is a failed row carrying the error's first line.

Equal conditions (:func:`run_pair`): every controller of a scenario is built for its
controller rate, and on a sensor that lacks states a full-state controller of the line-up runs
behind the line-up's estimator (``"LQR + KF"``, ``"MPC + EKF"``: :attr:`Row.label`).

Success is decided by :func:`analysis.evaluation.verdict.success`:

* the run completed (no divergence: ``Trajectory.completed``),
* the rod is balanced: ``|theta| < 0.01 rad`` (angle wrapped to ``[-pi, pi)``) at every
  sample of the last second, and
* the cart stayed on the scenario's track: ``|x| <= track`` throughout (+-5 m unless the
  scenario sets its own; an unlimited track, ``inf``, is the paper's rod-only criterion and
  its reason says so).

On a scenario that names a mechanism (``Scenario.mechanism``) the same rule reads every
named coordinate (:func:`analysis.evaluation.verdict.success` with its
:class:`~analysis.evaluation.coordinates.Coordinates`): every angle near its target, every
position on the track, the actuated position settled; a controller whose design refuses the
plant is N/A, ``"not applicable to <plant>: <why>"``.

Beside the yes/no, each row carries the graded inputs of the verdict (the last second's
``max |theta|`` and the run's ``max |x|``), the common cost
(:func:`analysis.evaluation.metrics.quadratic_cost`), the control energy and the time at the force
limit. Angles are measured wrapped, and the settling time is the time to balance on the
success tolerance (:func:`analysis.evaluation.metrics.time_to_balance`).

Scoring
-------
Every controller is scored on the same scenarios (:meth:`Comparison.score`):

* Two controllers of one scenario whose trajectories agree to :data:`SAME_RUN_RTOL`
  (MPC-track when its track constraint never binds, SwingUp when it never has to swing) are
  the same run: the later row names the earlier in ``same_as``, and the run counts for both.
* A scenario whose every run repeats an earlier scenario's (same trajectories, same
  verdicts) is counted once, under the earlier name (:meth:`Comparison.repeated_scenarios`),
  so that each counted comparison is independent.
* A run that cannot be made (``Row.applicable`` False) is N/A: neither success nor failure.
* A scenario with noise runs :data:`N_SEEDS` seeds per controller; the row keeps its own
  seed's trajectory and says how many seeds succeed (``Row.seed_successes``).
* The best run of a scenario is chosen by one criterion (:func:`winner_criterion`), and runs
  within :data:`TIE_BAND` of the best tie with it (:meth:`Comparison.best`).
* A verdict within :data:`analysis.evaluation.verdict.MARGINAL_FRACTION` of a limit is marginal
  (:meth:`Comparison.is_marginal`).

Factories
---------
A factory is called ``factory(scenario.controller_plant())`` (model-based controllers are
designed on the scenario's design model, which may differ from the simulated plant), or
``factory(plant, dt=scenario.controller_dt)`` when the scenario sets a controller sample time:
the controller is rebuilt for that rate. The standard ones live in
:mod:`analysis.experiments.lineup`. Any callable works, a lambda or a locally defined class included: where
it cannot be pickled for a worker process, :mod:`analysis.common.executors` ships it with cloudpickle
(or runs it in this process), with the same results. A user's factory or class is wrapped by
:class:`analysis.experiments.plugins.UserFactory`, so a factory that takes no ``dt`` is called without one
(and its row fails saying the controller kept its own rate, when it differs).
"""
from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from controllers.base import compiled_law_of

from analysis.common import executors as _ex
from analysis.experiments.lineup import resolve_controllers
from analysis.evaluation.metrics import (WEIGHTINGS, compute_metrics, quadratic_cost, time_saturated,
                      time_to_balance)
from analysis.scenarios.scenario import Scenario
from analysis.common.tables import format_table
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.coordinates import angle_error, coordinates_of
from plant.storage import atomic_write_bytes
from analysis.evaluation.verdict import (Criterion, end_speed, is_marginal, limit_cycle_amplitude,
                                         margins, success, tail_max_abs_theta)

__all__ = ["compare", "Comparison", "Row", "run_pair", "row_from_trajectory", "not_applicable",
           "SOLVER_STATUS", "SAME_RUN_RTOL", "same_run"]

#: Fewest (scenario, controller) pairs for which :func:`compare` starts worker processes.
PARALLEL_MIN_PAIRS = 4
#: Noise seeds per scenario with noise (:func:`is_noisy`): :func:`compare` runs every
#: controller once per seed, the scenario's own ``noise_seed`` first (its trajectory is the
#: one kept and shown), then the next ``N_SEEDS - 1`` integers; the row reports how many
#: succeed (:attr:`Row.seed_successes`).
N_SEEDS = 5
#: Relative band of a tie: on a scenario's criterion (:func:`winner_criterion`), successful
#: runs within ``TIE_BAND`` of the best value (``value <= (1 + TIE_BAND) * best``) tie with
#: it, and "best" is said only of a run that beats every other success by more. 2 % is
#: wider than the MPC's solver tolerance and the spread of a seeded noise run's cost between
#: neighbouring controllers that differ only in the rate of an inactive constraint.
TIE_BAND = 0.02
#: The cost column of each weighting of :data:`analysis.evaluation.metrics.WEIGHTINGS`.
COST_COLUMNS = MappingProxyType({"common": "cost", "cart x10": "cost_cart10",
                                 "force x10": "cost_force10"})
#: What each winner criterion ranks, in words.
CRITERION_WORDS = MappingProxyType({"cost": "lowest cost J",
                                    "settling_time": "shortest time to balance"})


def is_noisy(scenario: Scenario) -> bool:
    """Whether a scenario's measurements carry random noise (its runs then depend on the
    seed).

    Parameters
    ----------
    scenario : Scenario
    """
    return any(scenario.noise_std) or (scenario.sensor is not None and scenario.sensor.noisy)


def is_swing_up(scenario: Scenario) -> bool:
    """Whether a scenario starts with the rod below the horizontal (``|theta0| > pi/2``; on
    a mechanism, an angle more than pi/2 from its target).

    Parameters
    ----------
    scenario : Scenario
    """
    if scenario.mechanism is not None:
        coords = coordinates_of(scenario.plant())
        s0 = np.atleast_2d(scenario.initial_state())
        return bool(angle_error(s0, coords)[0] > math.pi / 2)
    return abs(scenario.initial_state()[2]) > math.pi / 2


def winner_criterion(scenario: Scenario) -> str:
    """The one criterion a scenario's best run is chosen by: ``"settling_time"`` (the time
    to balance) for a swing-up (:func:`is_swing_up`), whose task is to get the rod up;
    ``"cost"`` (the common cost) for every other scenario.

    Parameters
    ----------
    scenario : Scenario
    """
    return "settling_time" if is_swing_up(scenario) else "cost"


class Score(NamedTuple):
    """A controller's score over the counted scenarios (:meth:`Comparison.score`).

    Attributes
    ----------
    controller : str
    successes, failures : int
        Applicable runs that succeed / fail (a run repeating another controller's counts
        for this one too).
    not_applicable : int
        Runs that cannot be made (N/A: neither).
    not_run : int
        Counted scenarios this controller was not run on (its own task elsewhere).
    marginal : int
        Verdicts within :data:`analysis.evaluation.verdict.MARGINAL_FRACTION` of a limit.
    seed_dependent : int
        Verdicts that flip with the noise seed.
    """

    controller: str
    successes: int
    failures: int
    not_applicable: int
    not_run: int
    marginal: int
    seed_dependent: int

    @property
    def judged(self) -> int:
        """Runs with a verdict (successes + failures): the denominator."""
        return self.successes + self.failures

    def text(self) -> str:
        """``"12/15"``, with ``", 1 N/A"`` and ``", 2 not run"`` where there are any."""
        out = f"{self.successes}/{self.judged}"
        if self.not_applicable:
            out += f", {self.not_applicable} N/A"
        if self.not_run:
            out += f", {self.not_run} not run"
        return out


class Best(NamedTuple):
    """The best successful run(s) of one scenario on its criterion (:meth:`Comparison.best`).

    Attributes
    ----------
    scenario : str
    criterion : str
        ``"cost"`` or ``"settling_time"`` (:func:`winner_criterion`).
    weighting : str
        The cost's weighting (:data:`analysis.evaluation.metrics.WEIGHTINGS`).
    winners : tuple of str
        The controllers within :data:`TIE_BAND` of the best value, best first; empty when no
        run succeeds; more than one is a tie.
    value : float
        The best value (NaN when none).
    runner_up : str
        The best controller outside the band ("" when none).
    gap : float
        ``runner_up / value - 1`` (NaN without a runner-up).
    """

    scenario: str
    criterion: str
    weighting: str
    winners: tuple
    value: float
    runner_up: str
    gap: float

    @property
    def tie(self) -> bool:
        """Whether several runs tie for best."""
        return len(self.winners) > 1

    def text(self) -> str:
        """The verdict in words: ``"MPC (J 41.7; next LQR-fc +3.1 %)"``, ``"tie of MPC, LQR-fc
        (within 2 %, J 41.7)"`` or ``"no success"``."""
        if not self.winners:
            return "no success"
        unit = "J" if self.criterion == "cost" else "t"
        val = f"{unit} {self.value:.4g}" + (" s" if unit == "t" else "")
        if self.tie:
            return (f"tie of {', '.join(self.winners)} (within {100 * TIE_BAND:g} %, {val})")
        nxt = (f"; next {self.runner_up} +{100 * self.gap:.1f} %" if self.runner_up else "")
        return f"{self.winners[0]} ({val}{nxt})"


# ---------------------------------------------------------------------------------------------
# rows and the comparison
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    """Metrics of one controller on one scenario (NaN where a run or a value is missing).

    Attributes
    ----------
    scenario, controller : str
        Names.
    success : bool
        :func:`analysis.evaluation.verdict.success` of the run (False when the factory or the run raised,
        and for a run that cannot be made, ``applicable`` False).
    reason : str
        Why not (or ``"balanced"``); the error message of a factory that raised; for an N/A
        row, one line saying why the run cannot be made.
    rmse, mae : float
        The paper's RMSE and MAE of theta over ``s[1:]`` (rad), on the angle wrapped to
        ``[-pi, pi)`` (the raw angle unless the rod turned over).
    settling_time : float
        Time to balance (s): the first time after which wrapped ``|theta|`` stays below the
        success tolerance (:func:`analysis.evaluation.metrics.time_to_balance`; inf if it never does).
    overshoot : float
        Overshoot of theta past zero (% of ``|theta0|``).
    peak_force, rms_force : float
        ``max |u|`` and RMS force (N).
    control_energy : float
        ``sum(u^2) dt`` (N^2 s).
    max_abs_x : float
        ``max |x|`` over the run (m).
    final_abs_x, final_abs_x_dot : float
        ``|x|`` and ``|x_dot|`` of the last state (m, m/s).
    duration : float
        Simulated time actually reached (s): shorter than the scenario's on divergence.
    controller_dt : float
        The controller's sample time (s; NaN: every plant step).
    solve_time_median, solve_time_p95, solve_time_max : float
        Statistics of the controller's ``last_info["solve_time"]`` over its samples (s),
        where the controller reports one (MPC); NaN otherwise.
    fallbacks : float
        Samples whose command came from a fallback rather than a solved plan:
        ``last_info["solver_status"]`` not 0 (the MPC's shifted previous plan or its LQR law,
        after a failed solve or one cut at the deadline; NaN without a solver status).
    deadline_misses : float
        Samples whose ``last_info["deadline_missed"]`` was 1 (the MPC's call took longer
        than its deadline, or its sample time without one; NaN without the key).
    tail_abs_theta : float
        Largest wrapped ``|theta|`` over the last second (rad): the verdict's balance input,
        to read beside the tolerance.
    cost : float
        The common cost :func:`analysis.evaluation.metrics.quadratic_cost` (NaN unless completed).
    time_saturated : float
        Time at the force limit (s).
    same_as : str
        The earlier controller of this scenario whose run this one repeats ("" if none).
        A repeated run keeps its own verdict and counts for its controller.
    applicable : bool
        False when the run cannot be made (N/A): the controller reads states that the
        scenario's sensor does not measure and no estimator is put in front of it, its
        factory refuses the scenario's plant, or it cannot run at the scenario's controller
        rate; ``reason`` says why in one line. An N/A row is neither a success nor a failure.
    end_speed : float
        The cart's mean speed over the last second (m/s): the verdict's settled-cart input
        (:func:`analysis.evaluation.verdict.end_speed`), to read beside
        :data:`analysis.evaluation.verdict.SETTLED_SPEED`.
    limit_cycle : float
        Amplitude (rad) of a persistent oscillation of the rod over the last second
        (:func:`analysis.evaluation.verdict.limit_cycle_amplitude`), 0 when there is none, reported
        apart from the verdict (a success may hold a cycle below the tolerance).
    seeds : int
        Noise seeds run (:data:`N_SEEDS` for a scenario with noise, the scenario's seed
        first: this row's trajectory is that seed's); 0 without noise.
    seed_successes : int
        How many of those seeds' runs succeed (``0 < seed_successes < seeds``: a verdict
        that flips with the seed).
    cost_cart10, cost_force10 : float
        The cost under the weightings ``"cart x10"`` and ``"force x10"`` of
        :data:`analysis.evaluation.metrics.WEIGHTINGS` (NaN unless completed).
    estimator : str
        The estimator :func:`run_pair` put in front of a full-state controller because the
        scenario's sensor lacks what it reads (``"KF"`` or ``"EKF"``, see
        :func:`controllers.factories.observe`; ``""`` none): the run is then
        ``"<controller> + <estimator>"`` (:attr:`label`).
    measures : str
        What the controller was fed: ``"full state"``, or the measured outputs it reads
        (``"theta"``, ``"x, theta"``), with the sensor's name when it is not the exact state;
        ``""`` when no run was made.
    """

    scenario: str
    controller: str
    success: bool
    reason: str
    rmse: float = math.nan
    mae: float = math.nan
    settling_time: float = math.nan
    overshoot: float = math.nan
    peak_force: float = math.nan
    rms_force: float = math.nan
    control_energy: float = math.nan
    max_abs_x: float = math.nan
    final_abs_x: float = math.nan
    final_abs_x_dot: float = math.nan
    duration: float = math.nan
    controller_dt: float = math.nan
    solve_time_median: float = math.nan
    solve_time_p95: float = math.nan
    solve_time_max: float = math.nan
    fallbacks: float = math.nan
    deadline_misses: float = math.nan
    tail_abs_theta: float = math.nan
    cost: float = math.nan
    time_saturated: float = math.nan
    same_as: str = ""
    applicable: bool = True
    end_speed: float = math.nan
    limit_cycle: float = math.nan
    seeds: int = 0
    seed_successes: int = 0
    cost_cart10: float = math.nan
    cost_force10: float = math.nan
    estimator: str = ""
    measures: str = ""

    @property
    def seed_dependent(self) -> bool:
        """Whether the verdict flips with the noise seed (some seeds succeed, some not)."""
        return 0 < self.seed_successes < self.seeds

    @property
    def label(self) -> str:
        """The controller as it ran: its name, with the estimator put in front of it
        (``"LQR + KF"``)."""
        return f"{self.controller} + {self.estimator}" if self.estimator else self.controller

    def as_dict(self) -> dict:
        """The row as a plain dictionary (column name -> value)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Relative tolerance of :func:`same_run`: two runs whose states and forces agree to this
#: (relative to each array's largest magnitude, plus 1) are the same run. The MPC with an
#: inactive track constraint solves a different problem that agrees to about 1e-12.
SAME_RUN_RTOL = 1e-9


def same_run(a: Trajectory, b: Trajectory, rtol: float = SAME_RUN_RTOL) -> bool:
    """Whether two trajectories are the same run (to ``rtol``; see :data:`SAME_RUN_RTOL`).

    Parameters
    ----------
    a, b : Trajectory
    rtol : float
    """
    if a.s.shape != b.s.shape or a.completed != b.completed:
        return False
    for p, q in ((a.s, b.s), (a.u, b.u)):
        scale = 1.0 + max(float(np.max(np.abs(p), initial=0.0)),
                          float(np.max(np.abs(q), initial=0.0)))
        if not float(np.max(np.abs(p - q), initial=0.0)) <= rtol * scale:
            return False
    return True


def _mark_same_runs(results: list) -> list:
    """Name, in each row that repeats an earlier row's run of the same scenario, that row's
    controller (``same_as``)."""
    out = []
    for k, (row, traj) in enumerate(results):
        if traj is not None:
            for prev, ptraj in out:
                if (prev.scenario == row.scenario and not prev.same_as and ptraj is not None
                        and same_run(traj, ptraj)):
                    row = replace(row, same_as=prev.controller)
                    break
        out.append((row, traj))
    return out


#: The ``last_info`` key of a controller's solver status (0 = solved), counted per run.
SOLVER_STATUS = "solver_status"
#: The ``last_info`` key of a missed deadline (1 = missed), counted per run.
DEADLINE_MISSED = "deadline_missed"
#: Column names of :class:`Row`, in order (the CSV header).
COLUMNS = tuple(f.name for f in fields(Row))

#: Short column titles of the printed tables.
TITLES = {
    "scenario": "scenario", "controller": "controller", "success": "ok",
    "reason": "why not", "rmse": "RMSE", "mae": "MAE", "settling_time": "settle s",
    "overshoot": "OS %", "peak_force": "peak|u| N", "rms_force": "rms u N",
    "control_energy": "energy N2s", "max_abs_x": "max|x| m", "final_abs_x": "end|x| m",
    "final_abs_x_dot": "end|v| m/s", "duration": "t s", "controller_dt": "Ts s",
    "solve_time_median": "solve med ms", "solve_time_p95": "solve p95 ms",
    "solve_time_max": "solve max ms", "fallbacks": "fallbacks",
    "deadline_misses": "misses",
    "tail_abs_theta": "last-s max|th|", "cost": "cost J", "time_saturated": "sat s",
    "same_as": "same run as", "applicable": "applicable", "end_speed": "end v m/s",
    "limit_cycle": "cycle rad", "seeds": "seeds", "seed_successes": "seeds ok",
    "cost_cart10": "J cart x10", "cost_force10": "J force x10", "estimator": "estimator",
    "measures": "measures",
}
#: Columns of the headline table (:meth:`Comparison.table`'s default).
HEADLINE = ("scenario", "controller", "success", "cost", "rmse", "settling_time",
            "tail_abs_theta", "peak_force", "max_abs_x", "final_abs_x_dot", "same_as", "reason")
_MS_COLUMNS = ("solve_time_median", "solve_time_p95", "solve_time_max")


def format_value(column: str, value) -> str:
    """How a cell is printed, in the text tables and in the report alike."""
    if column == "success":
        return "yes" if value else "NO"
    if column == "applicable":
        return "yes" if value else "N/A"
    if column in ("seeds", "seed_successes"):
        return f"{int(value)}" if value else "-"
    if column == "same_as":
        return f"= {value}" if value else ""
    if isinstance(value, str):
        return value
    v = float(value)
    if math.isnan(v):
        return "-"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if column in _MS_COLUMNS:
        return f"{1e3 * v:.3g}"
    if column in ("fallbacks", "deadline_misses"):
        return f"{v:.0f}"
    if column in ("rmse", "mae", "tail_abs_theta"):
        return f"{v:.4f}"
    return f"{v:.4g}"


def _cell(column: str, row: Row) -> str:
    """One printed cell: the controller as it ran (:attr:`Row.label`), an N/A row's verdict
    as "N/A", else :func:`format_value`."""
    if column == "controller":
        return row.label
    if column == "success" and not row.applicable:
        return "N/A"
    return format_value(column, getattr(row, column))


def _solver_statistics(traj: Trajectory, controller_dt) -> dict:
    """The :class:`Row` fields of the controller's solver diagnostics, once per sample."""
    ratio = 1 if controller_dt is None else max(1, int(round(controller_dt / traj.dt)))
    solve = {}
    if "solve_time" in traj.info and traj.n_steps:
        st = np.asarray(traj.info["solve_time"])[::ratio]
        solve = dict(solve_time_median=float(np.median(st)),
                     solve_time_p95=float(np.percentile(st, 95)),
                     solve_time_max=float(np.max(st)))
    if SOLVER_STATUS in traj.info and traj.n_steps:
        solve["fallbacks"] = float(np.count_nonzero(
            np.asarray(traj.info[SOLVER_STATUS])[::ratio] != 0))
    if DEADLINE_MISSED in traj.info and traj.n_steps:
        solve["deadline_misses"] = float(np.count_nonzero(
            np.asarray(traj.info[DEADLINE_MISSED])[::ratio] == 1.0))
    return solve


def _mechanism_row(scenario, controller, traj, controller_dt, coords) -> Row:
    """:func:`row_from_trajectory` on a mechanism's named coordinates: the verdict reads
    every coordinate (:func:`analysis.evaluation.verdict.success` with ``coordinates``); the
    theta columns (RMSE, MAE, settling time, last-second max) are those of the largest
    wrapped angle deviation from the target at each sample
    (:func:`analysis.evaluation.coordinates.angle_error`), the x columns those of the
    position coordinates (the end ones of the actuated position; NaN without one), the cost
    :func:`analysis.evaluation.metrics.quadratic_cost` with
    :func:`analysis.evaluation.metrics.cost_weights`. The overshoot and the limit cycle are
    the cart-pole's measures (NaN here)."""
    from analysis.evaluation.metrics import cost_weights
    from analysis.evaluation.verdict import coordinate_inputs

    plant = scenario.plant()
    cdt = math.nan if controller_dt is None else float(controller_dt)
    verdict = success(traj, scenario.track, coordinates=coords)
    if not traj.n_steps:
        return Row(scenario=scenario.name, controller=controller, success=False,
                   reason=verdict.reason, duration=float(traj.t[-1]), controller_dt=cdt)
    e = angle_error(traj.s[1:], coords)
    u = traj.u
    got = coordinate_inputs(traj, coords)
    end = {}
    if coords.settles:
        i = coords.index(coords.actuated)
        end = dict(final_abs_x=abs(float(traj.s[-1, i])),
                   final_abs_x_dot=abs(float(traj.s[-1, i + 1])))
    costs = {column: quadratic_cost(traj, *cost_weights(coords, plant.force_limit, w),
                                    coordinates=coords)
             for w, column in COST_COLUMNS.items()}
    return Row(scenario=scenario.name, controller=controller, success=verdict.ok,
               reason=verdict.reason, rmse=float(np.sqrt(np.mean(e * e))),
               mae=float(np.mean(e)), settling_time=time_to_balance(traj, coordinates=coords),
               peak_force=float(np.max(np.abs(u))), rms_force=float(np.sqrt(np.mean(u * u))),
               control_energy=float(np.sum(u * u) * traj.dt), max_abs_x=got["max_abs_x"],
               duration=float(traj.t[-1]), controller_dt=cdt,
               tail_abs_theta=got["tail"], end_speed=got["end_speed"],
               time_saturated=time_saturated(traj, plant.force_limit),
               **end, **costs, **_solver_statistics(traj, controller_dt))


def row_from_trajectory(scenario: Scenario, controller: str, traj: Trajectory,
                        controller_dt: float | None = None) -> Row:
    """The :class:`Row` of one run, computed from its trajectory alone.

    Parameters
    ----------
    scenario : Scenario
        Supplies the name and the track of the success test.
    controller : str
        Name of the controller.
    traj : Trajectory
    controller_dt : float or None
        The controller's sample time (``None``: every plant step), to take the solver
        statistics once per sample rather than once per held plant step.
    """
    if scenario.mechanism is not None:
        coords = coordinates_of(scenario.plant())
        if not coords.is_cart_pole:
            return _mechanism_row(scenario, controller, traj, controller_dt, coords)
    plant = scenario.plant()
    if scenario.mechanism is None:
        params = plant.params
        dead_zone = params.coulomb_force if params.friction != "none" else 0.0
        force_limit = params.force_limit
    else:                   # a derived cart-pole: the cart-pole's rule, without dry friction
        dead_zone, force_limit = 0.0, plant.force_limit
    verdict = success(traj, scenario.track, dead_zone=dead_zone)
    if not traj.n_steps:        # stopped at its first step (a non-finite first command)
        return Row(scenario=scenario.name, controller=controller, success=False,
                   reason=verdict.reason, duration=float(traj.t[-1]),
                   controller_dt=math.nan if controller_dt is None else float(controller_dt))
    m = compute_metrics(traj, wrap=True)
    solve = _solver_statistics(traj, controller_dt)
    return Row(scenario=scenario.name, controller=controller, success=verdict.ok,
               reason=verdict.reason, rmse=m.rmse, mae=m.mae,
               settling_time=time_to_balance(traj),
               overshoot=float(m.overshoot), peak_force=m.peak_force, rms_force=m.rms_force,
               control_energy=m.control_energy, max_abs_x=m.max_cart_excursion,
               final_abs_x=abs(m.final_cart_position), final_abs_x_dot=abs(m.final_cart_speed),
               duration=float(traj.t[-1]),
               controller_dt=math.nan if controller_dt is None else float(controller_dt),
               tail_abs_theta=(tail_max_abs_theta(traj) if traj.completed else math.nan),
               end_speed=end_speed(traj) if traj.completed else math.nan,
               limit_cycle=limit_cycle_amplitude(traj) if traj.completed else math.nan,
               cost=quadratic_cost(traj, *WEIGHTINGS["common"]),
               cost_cart10=quadratic_cost(traj, *WEIGHTINGS["cart x10"]),
               cost_force10=quadratic_cost(traj, *WEIGHTINGS["force x10"]),
               time_saturated=time_saturated(traj, force_limit), **solve)


@dataclass(frozen=True)
class Comparison:
    """Result of :func:`compare` (frozen).

    Attributes
    ----------
    scenarios : tuple of Scenario
        In the order run.
    controllers : tuple of str
        Controller names, in the order given.
    rows : tuple of Row
        One per (scenario, controller), scenario-major.
    trajectories : Mapping[(str, str), Trajectory or None]
        ``(scenario name, controller name) -> Trajectory``; ``None`` where the factory or the
        run raised.

    See Also
    --------
    compare : makes one
    """

    scenarios: tuple
    controllers: tuple
    rows: tuple
    trajectories: Mapping

    def __post_init__(self):
        object.__setattr__(self, "trajectories", MappingProxyType(dict(self.trajectories)))

    def row(self, scenario: str, controller: str) -> Row:
        """The row of one pair.

        Parameters
        ----------
        scenario, controller : str
            Names.
        """
        for r in self.rows:
            if r.scenario == scenario and r.controller == controller:
                return r
        raise KeyError((scenario, controller))

    def rows_for(self, scenario: str) -> tuple:
        """The rows of one scenario, in controller order.

        Parameters
        ----------
        scenario : str
        """
        return tuple(r for r in self.rows if r.scenario == scenario)

    def scenario(self, name: str) -> Scenario:
        """The scenario of that name.

        Parameters
        ----------
        name : str
        """
        for sc in self.scenarios:
            if sc.name == name:
                return sc
        raise KeyError(name)

    @cached_property
    def _repeats(self) -> dict:
        out = {}
        for j, b in enumerate(self.scenarios):
            for a in self.scenarios[:j]:
                if a.name not in out and self._same_scenario(a.name, b.name):
                    out[b.name] = a.name
                    break
        return out

    def _same_scenario(self, a: str, b: str) -> bool:
        ra = {r.controller: r for r in self.rows_for(a)}
        rb = {r.controller: r for r in self.rows_for(b)}
        if set(ra) != set(rb) or not ra:
            return False
        made = 0
        for name, x in ra.items():
            y = rb[name]
            if x.applicable != y.applicable or x.success != y.success:
                return False
            ta, tb = self.trajectories.get((a, name)), self.trajectories.get((b, name))
            if (ta is None) != (tb is None) or (ta is not None and not same_run(ta, tb)):
                return False
            made += ta is not None
        return made > 0

    def repeated_scenarios(self) -> dict:
        """``later scenario -> earlier scenario`` for each scenario whose every run repeats
        the earlier one's (the same trajectory to :data:`SAME_RUN_RTOL` and the same verdict
        for every controller, N/A alike): the scoring counts such a group once, under the
        earlier name, so that each counted comparison is independent.

        Returns
        -------
        dict
        """
        return dict(self._repeats)

    def counted_scenarios(self) -> tuple:
        """The names of the scenarios that count: all but the repeats
        (:meth:`repeated_scenarios`), in order."""
        return tuple(sc.name for sc in self.scenarios if sc.name not in self._repeats)

    def counted(self, controller: str | None = None, scenario: str | None = None) -> tuple:
        """The rows that count: the applicable rows of the counted scenarios
        (:meth:`counted_scenarios`), optionally of one controller or one scenario. A run
        that repeats another controller's (``same_as``) counts for its own controller.

        Parameters
        ----------
        controller, scenario : str or None
        """
        keep = set(self.counted_scenarios())
        return tuple(r for r in self.rows if r.applicable and r.scenario in keep
                     and (controller is None or r.controller == controller)
                     and (scenario is None or r.scenario == scenario))

    def margins(self, row: Row) -> tuple:
        """The graded tests of a row's verdict beside their limits
        (:func:`analysis.evaluation.verdict.margins`, on its scenario's track); empty for a run that
        did not complete or could not be made.

        Parameters
        ----------
        row : Row
        """
        if not row.applicable or math.isnan(row.tail_abs_theta):
            return ()
        track = self.scenario(row.scenario).track
        return margins(row.tail_abs_theta, row.end_speed, row.max_abs_x,
                       Criterion(track=None if track == math.inf else track))

    def is_marginal(self, row: Row) -> bool:
        """Whether a row's verdict is marginal (:func:`analysis.evaluation.verdict.is_marginal`).

        Parameters
        ----------
        row : Row
        """
        tests = self.margins(row)
        return bool(tests) and is_marginal(tests)

    def score(self, controller: str) -> Score:
        """One controller's score over the counted scenarios: the same denominator for every
        controller run on all of them.

        Parameters
        ----------
        controller : str
        """
        if controller not in self.controllers:
            raise ValueError(f"controller: {controller!r} is not in this comparison; have "
                             f"{', '.join(self.controllers)}")
        keep = self.counted_scenarios()
        by = {r.scenario: r for r in self.rows if r.controller == controller}
        rows = [by[n] for n in keep if n in by]
        made = [r for r in rows if r.applicable]
        return Score(controller, sum(r.success for r in made),
                     sum(not r.success for r in made), len(rows) - len(made),
                     len(keep) - len(rows), sum(self.is_marginal(r) for r in made),
                     sum(r.seed_dependent for r in made))

    def best(self, scenario: str, weighting: str = "common") -> Best:
        """The best successful run(s) of a scenario on its one criterion
        (:func:`winner_criterion`), ties within :data:`TIE_BAND` named as ties.

        Parameters
        ----------
        scenario : str
        weighting : str
            A key of :data:`analysis.evaluation.metrics.WEIGHTINGS` (the cost's weights; a swing-up's
            time to balance does not depend on them).
        """
        if weighting not in COST_COLUMNS:
            raise ValueError(f"weighting must be one of {', '.join(map(repr, COST_COLUMNS))}; "
                             f"got {weighting!r}")
        crit = winner_criterion(self.scenario(scenario))
        column = COST_COLUMNS[weighting] if crit == "cost" else crit
        good = sorted(((getattr(r, column), r.controller) for r in self.rows_for(scenario)
                       if r.applicable and r.success and math.isfinite(getattr(r, column))),
                      key=lambda vc: (vc[0], self.controllers.index(vc[1])))
        if not good:
            return Best(scenario, crit, weighting, (), math.nan, "", math.nan)
        v0 = good[0][0]
        limit = v0 + TIE_BAND * abs(v0)
        winners = tuple(c for v, c in good if v <= limit)
        rest = [(v, c) for v, c in good if v > limit]
        if rest:
            gap = rest[0][0] / v0 - 1 if v0 else math.inf
            return Best(scenario, crit, weighting, winners, v0, rest[0][1], gap)
        return Best(scenario, crit, weighting, winners, v0, "", math.nan)

    def ranking(self, weighting: str = "common") -> tuple:
        """The controllers in order: most successes first (:meth:`score`), then the lowest
        median, over the counted scenarios where they succeed, of their value on the
        scenario's criterion relative to the scenario's best (1 = best); controllers without
        a success last, in line-up order.

        Parameters
        ----------
        weighting : str
            A key of :data:`analysis.evaluation.metrics.WEIGHTINGS`.

        Returns
        -------
        tuple of (str, int, float)
            ``(controller, successes, median ratio)``.
        """
        ratios = {c: [] for c in self.controllers}
        for name in self.counted_scenarios():
            b = self.best(name, weighting)
            if not b.winners or not b.value > 0:
                continue
            column = COST_COLUMNS[weighting] if b.criterion == "cost" else b.criterion
            for r in self.counted(scenario=name):
                if r.success and math.isfinite(getattr(r, column)):
                    ratios[r.controller].append(getattr(r, column) / b.value)
        out = []
        for c in self.controllers:
            s = self.score(c)
            med = float(np.median(ratios[c])) if ratios[c] else math.inf
            out.append((c, s.successes, med))
        out.sort(key=lambda t: (-t[1], t[2], self.controllers.index(t[0])))
        return tuple(out)

    def cells(self, columns: Sequence[str] = HEADLINE, rows=None):
        """``(titles, cells)``: the formatted table that :meth:`table` and the report print.

        Parameters
        ----------
        columns : sequence of str
            Names from :data:`COLUMNS`.
        rows : sequence of Row or None
            Default: all rows.
        """
        bad = [c for c in columns if c not in COLUMNS]
        if bad:
            raise ValueError(f"columns: unknown column {bad[0]!r}; allowed {', '.join(COLUMNS)}")
        rows = self.rows if rows is None else rows
        return ([TITLES[c] for c in columns],
                [[_cell(c, r) for c in columns] for r in rows])

    def table(self, columns: Sequence[str] = HEADLINE, scenario: str | None = None) -> str:
        """The metrics as a plain-text table (:func:`analysis.common.tables.format_table`).

        Parameters
        ----------
        columns : sequence of str
            Which columns (default :data:`HEADLINE`).
        scenario : str or None
            Only this scenario's rows.
        """
        rows = self.rows if scenario is None else self.rows_for(scenario)
        titles, cells = self.cells(columns, rows)
        left = [i for i, c in enumerate(columns) if c in ("scenario", "controller", "reason")]
        return format_table(cells, titles, left=left)

    def to_csv(self, path):
        """Write every column of every row to a CSV file (atomically).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in self.rows:
            w.writerow([repr(float(v)) if isinstance(v, float) else v for v in
                        (getattr(r, c) for c in COLUMNS)])
        return atomic_write_bytes(path, buf.getvalue().encode())


# ---------------------------------------------------------------------------------------------
# running one pair
# ---------------------------------------------------------------------------------------------
def _error_text(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _one_line(exc: BaseException, limit: int = 110) -> str:
    """The first sentence of an exception's message, without its type, at most ``limit``
    characters: a refusal's reason on a page."""
    text = (str(exc).splitlines() or [""])[0].strip()
    text = text.split(". ")[0].rstrip(".")
    if not text:
        return type(exc).__name__
    return text if len(text) <= limit else text[:limit - 3].rstrip() + "..."


def _rate(dt) -> str:
    return "every plant step" if dt is None else f"{1.0 / dt:.4g} Hz"


def not_applicable(scenario: Scenario, name: str, reason: str, **fields_) -> Row:
    """The row of a run that cannot be made (N/A, :attr:`Row.applicable` False), with its
    one-line ``reason``: the one place an N/A row is made.

    Parameters
    ----------
    scenario : Scenario
    name : str
        The controller's name.
    reason : str
        One line.
    **fields_
        Further :class:`Row` fields (``controller_dt``, ``estimator``).
    """
    reason = " ".join(str(reason).split())
    return Row(scenario.name, name, False, f"N/A: {reason}", applicable=False, **fields_)


def _measures(reads: tuple, scenario: Scenario, states: tuple, sensor) -> str:
    """What a controller reading ``reads`` (of the plant's ``states``) is fed by
    ``scenario``'s ``sensor`` (as it measures that plant; :attr:`Row.measures`)."""
    fed = reads if sensor is None else tuple(o for o in sensor.outputs if o in reads)
    text = "full state" if set(fed) == set(states) else ", ".join(fed)
    if sensor is not None and not sensor.full_state:
        return f"{text} ({sensor.name})"
    if (sensor is not None and not sensor.exact) or any(scenario.noise_std) or scenario.delay:
        return f"{text} (noisy)"
    return text


def run_pair(scenario: Scenario, name: str, factory: Callable) -> tuple[Row, Trajectory | None]:
    """Design ``factory``'s controller for ``scenario`` and run it; never raises for a
    controller's failure (a failed :class:`Row` says what went wrong).

    Equal conditions, decided here for every row:

    * **Rate.** The controller is built at the scenario's ``controller_dt``
      (``factory(plant, dt=...)``); a factory with its own ``sample_time`` (a named variant,
      ``"MPC @ 20 Hz"``) is built at that. A controller that runs at another rate than the
      one asked for is N/A.
    * **Measurements.** What the controller reads and what the sensor measures are named
      by the design plant's ``state_names`` (the sensor bound to that plant,
      :meth:`plant.Sensor.on`). When the scenario's sensor does not measure what the
      controller reads, a factory that names an ``estimator`` (the line-up's full-state controllers:
      ``"KF"`` for the linear laws, ``"EKF"`` for the MPC and the swing-up) has its controller
      run behind it (:func:`controllers.factories.observe`) and the row says so
      (:attr:`Row.estimator`, :attr:`Row.label` ``"LQR + KF"``); without one the run is N/A.
    * **Refusals.** A factory that refuses the scenario's plant (a ``ValueError``: no design
      exists for its values) is N/A with the first sentence of its message; any other error
      of the factory (a ``TypeError`` included: a broken factory), and any error of the run,
      is a failure. On a scenario that names a mechanism, a ``TypeError`` or ``ValueError``
      of the design is the controller saying it does not apply to that plant (the
      cart-pole's swing-up energy law, a controller that takes a ``CartPole`` only): N/A,
      ``"not applicable to <plant>: <its first sentence>"``.

    Parameters
    ----------
    scenario : Scenario
    name : str
        The controller's name in the table.
    factory : callable
        ``factory(plant)``, or ``factory(plant, dt=...)`` when the scenario sets
        ``controller_dt``.
    """
    from plant.sensors import missing_outputs, plant_state_names

    from controllers.factories import named_estimator, observe
    from analysis.simulation.harness import controller_reads

    cdt = scenario.controller_dt
    fixed = getattr(factory, "sample_time", None)
    if not isinstance(fixed, (int, float)) or isinstance(fixed, bool):
        fixed = None
    try:
        design = scenario.controller_plant()
        ctrl = factory(design) if cdt is None or fixed is not None else factory(design, dt=cdt)
    except ValueError as exc:       # a refusal: no design for this plant (a bad value)
        if scenario.mechanism is not None:
            return not_applicable(scenario, name, f"not applicable to {design.name}: "
                                  f"{_one_line(exc)}"), None
        return not_applicable(scenario, name, f"refused: {_one_line(exc)}"), None
    except TypeError as exc:        # on a mechanism: a controller made for another plant
        if scenario.mechanism is None:
            return Row(scenario.name, name, False, f"design failed: {_error_text(exc)}"), None
        return not_applicable(scenario, name, f"not applicable to {design.name}: "
                              f"{_one_line(exc)}"), None
    except Exception as exc:           # a broken factory: a failed row
        return Row(scenario.name, name, False, f"design failed: {_error_text(exc)}"), None
    own_dt = getattr(ctrl, "dt", None)
    want = fixed if fixed is not None else cdt
    if want is not None and (own_dt is None or not math.isclose(own_dt, want, rel_tol=1e-9)):
        return not_applicable(scenario, name, f"runs at its own rate ({_rate(own_dt)}), not "
                              f"the scenario's {_rate(want)}"), None
    row_dt = math.nan if own_dt is None else float(own_dt)
    estimator = ""
    states = plant_state_names(design)          # the scenario plant's names, read by name
    try:
        reads = controller_reads(ctrl, states)
    except ValueError as exc:
        return not_applicable(scenario, name, _one_line(exc), controller_dt=row_dt), None
    try:
        sensor = None if scenario.sensor is None else scenario.sensor.on(design)
    except (TypeError, ValueError) as exc:
        return not_applicable(scenario, name, f"sensor {scenario.sensor.name!r}: "
                              f"{_one_line(exc)}", controller_dt=row_dt), None
    missing = () if sensor is None or sensor.full_state else missing_outputs(reads, sensor)
    if missing:
        try:
            kind = named_estimator(factory, missing, sensor)
        except ValueError as exc:
            return not_applicable(scenario, name, str(exc), controller_dt=row_dt), None
        try:
            ctrl = observe(ctrl, kind, design, sensor)
        except (ValueError, TypeError) as exc:
            return not_applicable(scenario, name, f"no {kind} for this plant and sensor: "
                                  f"{_one_line(exc)}", controller_dt=row_dt,
                                  estimator=kind), None
        estimator = kind
        reads = controller_reads(ctrl, states)
    try:
        # a compiled law runs in the fused kernel (the same states and forces; the rows read
        # no per-step diagnostics but the solvers', which only controllers without one have)
        traj = scenario.simulate(ctrl, record_info=compiled_law_of(ctrl) is None)
    except Exception as exc:
        return Row(scenario.name, name, False, f"run failed: {_error_text(exc)}",
                   controller_dt=row_dt, estimator=estimator), None
    row = row_from_trajectory(scenario, name, traj, own_dt)
    return replace(row, estimator=estimator,
                   measures=_measures(reads, scenario, states, sensor)), traj


def run_cost(task) -> float:
    """Estimated relative cost of one ``(scenario, name, factory)`` run, for scheduling only:
    the factory's ``run_cost`` (1 unless it says otherwise; the line-up's MPC factories say
    10 and 30) times the scenario's simulated time.

    Parameters
    ----------
    task : tuple of (Scenario, str, callable)

    Returns
    -------
    float
    """
    scenario, _, factory = task
    cost = getattr(factory, "run_cost", 1.0)
    if not isinstance(cost, (int, float)) or not math.isfinite(cost) or cost <= 0:
        cost = 1.0
    return float(cost) * scenario.t_final


def _run_task(task):
    """Worker-side: one pair (a :class:`Trajectory` pickles by its plain parts)."""
    scenario, name, factory = task
    return run_pair(scenario, name, factory)


def _extra_seeds(scenario: Scenario) -> list:
    """The noise seeds after the scenario's own (:data:`N_SEEDS` in all; fresh noise each
    when it has none)."""
    base = scenario.noise_seed
    return [None if base is None else base + k for k in range(1, N_SEEDS)]


def _with_seeds(main: list, extra: list) -> list:
    """The rows of the scenarios' own seeds, each with its scenario's seed count and
    successes (the other seeds' rows are folded in and dropped)."""
    ok = {}
    for row, _ in extra:
        key = (row.scenario, row.controller)
        ok[key] = ok.get(key, 0) + bool(row.success)
    out = []
    for row, traj in main:
        key = (row.scenario, row.controller)
        if key in ok and row.applicable:
            row = replace(row, seeds=N_SEEDS, seed_successes=ok[key] + bool(row.success))
        out.append((row, traj))
    return out


def compare(controllers, scenarios: Sequence[Scenario], *, progress: bool = True,
            executor=None, plant=None, only: Mapping | None = None) -> Comparison:
    """Run every controller on every scenario.

    Parameters
    ----------
    controllers : Mapping[str, callable or str] or sequence of str
        Name -> factory ``factory(plant) -> Controller`` (see the module docstring; called
        with ``dt=`` when a scenario sets ``controller_dt`` and the factory takes it), or a
        Controller class (``cls(plant)``, or ``cls()`` when its constructor takes nothing).
        A value may also be a string: a standard name (:func:`standard_names`), an
        installed plugin's name, or a ``"module:callable"`` spec; a sequence of names is
        short for ``{name: name}``. The one rule is
        :func:`analysis.experiments.lineup.resolve_controllers`. Model-based controllers are designed on
        ``scenario.controller_plant()``.
    scenarios : sequence of Scenario
        Names must be unique.
    progress : bool or tqdm
        Show a tqdm bar over the runs; an existing bar (anything with ``update``) is
        advanced by one per run instead (a scenario with noise runs :data:`N_SEEDS` times
        per controller).
    executor : None, concurrent.futures.Executor, dask.distributed.Client or object with map
        Where the pairs run (:mod:`analysis.common.executors`). ``None``: local worker processes
        (one per core) when there are at least :data:`PARALLEL_MIN_PAIRS` pairs and more than
        one core, else in this process. Results do not depend on the executor: each run is
        deterministic given its scenario (noise is seeded by ``noise_seed``). A pair whose
        worker is lost is a failed row saying so.
    plant : CartPole or None
        The plant a tuned standard PID ("PID-best") named in ``controllers`` is tuned on
        (default: the paper's).
    only : Mapping[str, sequence of str] or None
        Controller name -> the scenario names it runs on (no row elsewhere); controllers
        not named run everywhere (:func:`analysis.experiments.lineup.only_on` for the line-up).

    Returns
    -------
    Comparison

    See Also
    --------
    Comparison : the record it returns
    standard_controllers : the standard line-up
    Scenario : one experiment
    """
    if isinstance(controllers, Mapping) and not controllers:
        raise ValueError("controllers must be a non-empty mapping of name -> factory")
    controllers = resolve_controllers(controllers, plant)
    scenarios = tuple(scenarios)
    if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
        raise ValueError("scenarios must be a non-empty sequence of Scenario objects")
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ValueError(f"scenarios: the name {dup!r} is used twice")
    only = {} if only is None else dict(only)
    tasks = [(sc, name, fac) for sc in scenarios for name, fac in controllers.items()
             if name not in only or sc.name in only[name]]
    n_main = len(tasks)
    tasks += [(replace(sc, noise_seed=seed), name, fac) for sc, name, fac in tasks[:n_main]
              if is_noisy(sc) for seed in _extra_seeds(sc)]
    if hasattr(progress, "update"):             # a caller's bar (one bar over a whole run)
        bar, own_bar = progress, False
    else:
        bar = tqdm(total=len(tasks), desc="compare", unit="run", disable=not progress,
                   leave=False)
        own_bar = True
    try:
        if executor is None and (len(tasks) < PARALLEL_MIN_PAIRS or (os.cpu_count() or 1) < 2):
            results = []
            for task in tasks:
                results.append(_run_task(task))
                bar.update(1)
        else:
            # the costliest runs first, so that no long run starts last on an idle pool; the
            # results go back to the tasks' order (they do not depend on where a run ran)
            order = sorted(range(len(tasks)), key=lambda i: -run_cost(tasks[i]))
            out, lost = _ex.run_chunks(_run_task, [tasks[i] for i in order], executor,
                                       progress=bar)
            results = [None] * len(tasks)
            for j, i in enumerate(order):
                results[i] = out[j]
            for j, why in lost.items():
                sc, name, _ = tasks[order[j]]
                results[order[j]] = (Row(sc.name, name, False, f"run failed: the worker was "
                                                               f"lost ({why})"), None)
    finally:
        if own_bar:
            bar.close()
    results = _mark_same_runs(_with_seeds(results[:n_main], results[n_main:]))
    rows = tuple(r for r, _ in results)
    trajs = {(r.scenario, r.controller): traj for r, traj in results}
    return Comparison(scenarios=scenarios, controllers=tuple(controllers), rows=rows,
                      trajectories=trajs)
