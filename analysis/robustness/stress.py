"""Stress sweeps: success and cost of every controller against one stress level at a time.

Three sweeps, each on the same plant, initial state, duration and controller rate for every
controller (:data:`SWEEP_DT`, the line-up's 100 Hz: each controller is rebuilt with
``factory(plant, dt=SWEEP_DT)``), judged by the one success rule
(:func:`analysis.evaluation.verdict.success`) and scored by the common cost
(:func:`analysis.evaluation.metrics.quadratic_cost`):

* :func:`delay_sweep`: a loop delay of ``tau`` seconds (whole plant steps). It is applied as a
  measurement delay, which the fused kernel runs: for the time-invariant laws of the line-up
  (PID, state feedback, a Kalman filter in front) a delay anywhere in the loop is the same
  ``e^{-s tau}`` in ``L``, so the stability boundary is that of a pure input delay (the
  harness's ``compute_delay``; ``tests/test_stress.py`` checks both fail at the same delay).
  Beside each controller's measured delay at failure it puts the delay margin its sampled
  linear loop predicts (:func:`analysis.linear.stability.sampled_margins`).
* :func:`noise_sweep`: Gaussian noise on every measured state, ``level`` times
  :data:`NOISE_UNIT` (the noise scenario's std), :data:`N_SEEDS` seeds per level: the success
  rate and the RMS force, which shows how much control energy the noise costs (an estimator
  in front differentiates nothing, but its gain on the encoders' noise is large).
* :func:`push_sweep`: an ideal impulse ``J`` (N s) on the cart at rest upright, i.e. the
  velocity jump ``J M(q)^-1 e_x`` it gives (``J`` times the linearised ``B``: exact for an
  impulse, whose duration is zero, so the dry friction cannot absorb any of it): success and
  the recovery time (:func:`analysis.evaluation.metrics.time_to_balance`).

Controllers that offer a compiled law run in the fused batch kernel
(:func:`analysis.simulation.batch.rollout_batch`, every level of a controller in one call); the others
through the harness, at the levels given in ``sparse_levels`` only when named in ``sparse``
(an MPC's 10 s run solves an NLP a thousand times; the report names the points it ran).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controllers.base import compiled_law_of
from plant.model import check_plant
from plant.sensors import noise_sensor
from plant.validation import check_int, check_positive, check_real

from analysis.simulation.batch import BatchSettings, rollout_batch
from analysis.evaluation.metrics import quadratic_cost, time_to_balance
from analysis.evaluation.verdict import DEFAULT_TRACK, failure_masks, success

__all__ = ["StressSweep", "delay_sweep", "noise_sweep", "push_sweep", "stress_sweeps",
           "SWEEP_DT", "SWEEP_T_FINAL", "SWEEP_THETA0", "DELAY_LEVELS", "NOISE_LEVELS", "NOISE_UNIT",
           "PUSH_LEVELS", "N_SEEDS", "SPARSE_CONTROLLERS", "SPARSE_LEVELS", "SPARSE_SEEDS",
           "push_state"]

#: Controller sample time of every sweep (s): the line-up's 100 Hz.
SWEEP_DT = 0.01
#: Duration of every sweep run (s): the rod settles within 5 s under every stabilising law of
#: the line-up, so the last second judged by the success rule is well after the transient.
SWEEP_T_FINAL = 10.0
#: Initial angle (rad) of the delay and noise sweeps: a moderate tilt, inside the linear
#: regime where the delay margin speaks (the push sweep starts at rest upright).
SWEEP_THETA0 = 0.1
#: Loop delays of :func:`delay_sweep` (s).
DELAY_LEVELS = (0.0, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12)
#: Noise std per state at level 1 (m, m/s, rad, rad/s): the noise scenario's.
NOISE_UNIT = (1e-3, 5e-3, 1e-3, 5e-3)
#: Multiples of :data:`NOISE_UNIT` of :func:`noise_sweep`.
NOISE_LEVELS = (0.0, 1.0, 2.0, 4.0)
#: Impulses on the cart of :func:`push_sweep` (N s).
PUSH_LEVELS = (5.0, 10.0, 20.0, 40.0, 80.0)
#: Noise seeds per noisy level.
N_SEEDS = 5
#: Controllers that run at :data:`SPARSE_LEVELS` only (their runs cost seconds each: the MPC
#: behind an EKF, the swing-up MPC). The MPC and MPC-track sweep every level with every seed,
#: as the other controllers do (a 10 s run with generated code costs about a second).
SPARSE_CONTROLLERS = ("MPC-EKF", "MPC-swingup")
#: The levels a sparse controller runs, per sweep kind (noise: :data:`SPARSE_SEEDS` seeds).
SPARSE_LEVELS = {"delay": (0.03,), "noise": (1.0,), "push": (20.0,)}
#: Noise seeds a sparse controller runs per noisy level.
SPARSE_SEEDS = 1


@dataclass(frozen=True, eq=False)
class StressSweep:
    """The result of one stress sweep (frozen).

    Attributes
    ----------
    kind : {"delay", "noise", "push"}
    unit : str
        Unit of the levels (``"s"``, ``"x noise unit"``, ``"N s"``).
    levels : ndarray (L,)
    controllers : tuple of str
    runs : ndarray of int (C, L)
        Runs made per controller and level (0: not run, a sparse controller's skipped level
        or a controller that cannot be built).
    success_rate : ndarray (C, L)
        Fraction of the runs that meet the success rule (NaN where none ran).
    cost : ndarray (C, L)
        Median common cost of the completed runs (NaN where none completed).
    force_rms : ndarray (C, L)
        Median RMS of the applied force (N) over the runs.
    recovery : ndarray (C, L)
        Median time to balance (s; ``inf`` when the rod never stays within the tolerance).
    predicted_margin : dict
        Delay sweep: ``name -> delay margin (s)`` of the sampled linear loop (NaN when its
        loop at the plant input is unstable); absent for a controller without a linear loop.
    failure_level : dict
        ``name -> first level (1 ms resolution for a delay) at which a run fails to balance
        the rod`` (diverged or not balanced; ``inf`` if none of the levels run did), the
        failure a stability margin predicts; the success rule (which also judges the cart)
        is ``success_rate``.
    notes : tuple of str
        One line per controller left out or run at fewer points, and what the sweep holds
        fixed.
    wall_time : float
        Seconds the sweep took.
    """

    kind: str
    unit: str
    levels: np.ndarray
    controllers: tuple
    runs: np.ndarray
    success_rate: np.ndarray
    cost: np.ndarray
    force_rms: np.ndarray
    recovery: np.ndarray
    predicted_margin: dict
    failure_level: dict
    notes: tuple
    wall_time: float

    def row(self, name: str) -> int:
        """Index of controller ``name``.

        Parameters
        ----------
        name : str
        """
        if name not in self.controllers:
            raise ValueError(f"name must be one of {', '.join(self.controllers)}, got "
                             f"{name!r}")
        return self.controllers.index(name)


def push_state(plant, impulse) -> np.ndarray:
    """The state just after an ideal impulse ``impulse`` (N s) on the cart at rest upright:
    velocities ``impulse * B`` (``B = M(q)^-1 e_x`` of the linearisation at upright, exact
    there; the dry friction is not in it and takes nothing from an instantaneous impulse).

    Parameters
    ----------
    plant : CartPole
    impulse : float
        N s (any sign).
    """
    from plant import linearize

    check_plant(plant)
    j = check_real("impulse", impulse)
    b = np.array(linearize(plant).B, dtype=float).ravel()
    return np.array([0.0, j * b[1], 0.0, j * b[3]])


def _check_levels(name, levels, low=0.0):
    arr = np.asarray(levels, dtype=float).ravel()
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < low) \
            or np.any(np.diff(arr) <= 0):
        raise ValueError(f"{name} must be increasing finite numbers >= {low:g}, got {levels!r}")
    return arr


def _check_common(plant, factories, t_final, theta0):
    check_plant(plant)
    if not hasattr(factories, "items") or not factories:
        raise TypeError("factories must be a non-empty mapping name -> factory(plant, dt=...)")
    for name, fac in factories.items():
        if not callable(fac):
            raise TypeError(f"factories[{name!r}] must be callable")
    t_final = check_positive("t_final", t_final)
    theta0 = check_real("theta0", theta0, low=-math.pi, high=math.pi)
    return t_final, theta0


def _evaluate(res, i, track):
    """(balanced, success, cost, force rms, time to balance) of rollout ``i``."""
    tr = res.trajectory(i)
    ok = success(tr, track=track).ok
    u = tr.u
    frms = float(np.sqrt(np.mean(u * u))) if u.size else math.nan
    return ok, quadratic_cost(tr), frms, time_to_balance(tr)


def _balanced(res):
    """Which rollouts of a batch balance the rod: neither diverged nor unbalanced by the
    success rule (:func:`analysis.evaluation.verdict.failure_masks`; the track is not asked)."""
    from analysis.simulation.fused import ST_MAX_ABS_X, ST_TAIL_MAX_ABS_TH

    f = failure_masks(res.completed, res.stats[:, ST_TAIL_MAX_ABS_TH],
                      res.stats[:, ST_MAX_ABS_X], res.end_speed)
    return ~(f["diverged"] | f["not balanced"])


def _sweep(kind, unit, plant, factories, levels, rows_of, *, t_final, integrator, track,
           sparse, sparse_levels, refine=None, predicted=None, extra_notes=()):
    """Run every controller over ``levels``; ``rows_of(level, n_seeds) -> [(s0, sensing)]``."""
    start = time.perf_counter()
    names = tuple(factories)
    n_c, n_l = len(names), levels.size
    runs = np.zeros((n_c, n_l), dtype=int)
    rate = np.full((n_c, n_l), np.nan)
    cost = np.full((n_c, n_l), np.nan)
    frms = np.full((n_c, n_l), np.nan)
    rec = np.full((n_c, n_l), np.nan)
    failure = {}
    notes = list(extra_notes)
    theta_limit = math.pi / 2
    for ci, name in enumerate(names):
        try:
            ctrl = factories[name](plant, dt=SWEEP_DT)
        except Exception as exc:        # a design that does not exist: N/A, with a reason
            notes.append(f"{name}: N/A (not built at {1 / SWEEP_DT:g} Hz: "
                         f"{type(exc).__name__})")
            continue
        is_sparse = name in sparse
        pick = [li for li, lv in enumerate(levels)
                if not is_sparse or any(math.isclose(lv, s) for s in sparse_levels)]
        if is_sparse:
            seeds = f", {SPARSE_SEEDS} seed" if kind == "noise" else ""
            notes.append(f"{name} at {', '.join(f'{levels[li]:g}' for li in pick) or 'no'} "
                         f"{unit} only{seeds} (a run costs seconds)")
        rows, owner = [], []
        for li in pick:
            for r in rows_of(levels[li], SPARSE_SEEDS if is_sparse else N_SEEDS):
                rows.append(r)
                owner.append(li)
        if not rows:
            continue
        try:
            res = rollout_batch(plant, ctrl, np.array([r[0] for r in rows]), t_final,
                                1e-3, sensing=[r[1] for r in rows],
                                settings=BatchSettings(integrator, theta_limit, True, False))
        except ValueError as exc:       # e.g. a controller reading what the sensor lacks
            notes.append(f"{name}: N/A ({str(exc).split(';')[0]})")
            continue
        per = {}
        for i, li in enumerate(owner):
            per.setdefault(li, []).append(_evaluate(res, i, track))
        balanced = _balanced(res)
        first_fail = math.inf
        for li in sorted(per):
            vals = per[li]
            runs[ci, li] = len(vals)
            rate[ci, li] = np.mean([v[0] for v in vals])
            c = [v[1] for v in vals if math.isfinite(v[1])]
            cost[ci, li] = float(np.median(c)) if c else math.nan
            frms[ci, li] = float(np.median([v[2] for v in vals]))
            rec[ci, li] = float(np.median([v[3] for v in vals]))
            if first_fail == math.inf and not np.all(balanced[np.array(owner) == li]):
                first_fail = float(levels[li])
                prev = [levels[k] for k in sorted(per) if levels[k] < levels[li]]
                if refine is not None and prev and compiled_law_of(ctrl) is not None:
                    first_fail = refine(ctrl, float(prev[-1]), float(levels[li]))
        failure[name] = first_fail
    return StressSweep(kind=kind, unit=unit, levels=levels, controllers=names, runs=runs,
                       success_rate=rate, cost=cost, force_rms=frms, recovery=rec,
                       predicted_margin=dict(predicted or {}), failure_level=failure,
                       notes=tuple(notes), wall_time=time.perf_counter() - start)


def delay_sweep(plant, factories, levels=DELAY_LEVELS, *, t_final=SWEEP_T_FINAL,
                theta0=SWEEP_THETA0, integrator="paper", track=DEFAULT_TRACK,
                sparse=SPARSE_CONTROLLERS, sparse_levels=SPARSE_LEVELS["delay"],
                design_plant=None) -> StressSweep:
    """Success and cost against a loop delay, every controller, with the predicted margin.

    Parameters
    ----------
    plant : CartPole
        The simulated plant (each controller is designed on ``design_plant``).
    factories : Mapping[str, callable]
        ``name -> factory``, called ``factory(design_plant, dt=SWEEP_DT)``.
    levels : sequence of float
        Delays (s), increasing, >= 0 (rounded to whole 1 ms plant steps).
    t_final : float
        Duration of each run (s).
    theta0 : float
        Initial angle (rad), cart at rest at 0.
    integrator : str
        The plant's integrator (:func:`analysis.simulate`).
    track : float
        Half-length of the track the success rule judges (m).
    sparse : collection of str
        Controllers run at ``sparse_levels`` only.
    sparse_levels : sequence of float
    design_plant : CartPole or None
        The plant the controllers are designed on (default ``plant``).

    Returns
    -------
    StressSweep
        ``failure_level[name]`` is the first delay (1 ms resolution between the last level
        that balanced and the first that did not) at which the rod is not balanced;
        ``predicted_margin[name]`` the delay margin of the sampled loop at
        :data:`SWEEP_DT` (:func:`analysis.linear.stability.sampled_margins`).
    """
    from analysis.linear.stability import Margins, sampled_margins

    t_final, theta0 = _check_common(plant, factories, t_final, theta0)
    levels = _check_levels("levels", levels)
    design = plant if design_plant is None else design_plant
    s0 = (0.0, 0.0, theta0, 0.0)

    def rows_of(level, _):
        return [(s0, (noise_sensor(delay=float(level)), None))]

    def refine(ctrl, lo, hi):
        steps = np.arange(round(lo * 1e3) + 1, round(hi * 1e3) + 1) * 1e-3
        res = rollout_batch(plant, ctrl, np.tile(s0, (steps.size, 1)), t_final, 1e-3,
                            sensing=[(noise_sensor(delay=float(d)), None) for d in steps],
                            settings=BatchSettings(integrator, math.pi / 2, False, False))
        bad = np.flatnonzero(~_balanced(res))
        return float(steps[bad[0]]) if bad.size else hi

    predicted = {}
    for name, m in sampled_margins(design, factories, SWEEP_DT).items():
        if isinstance(m, Margins):
            predicted[name] = m.delay_margin if m.loop_stable else math.nan
    facs = {n: (lambda f: (lambda p, dt: f(design, dt=dt)))(f) for n, f in factories.items()}
    return _sweep("delay", "s", plant, facs, levels, rows_of, t_final=t_final,
                  integrator=integrator, track=track, sparse=set(sparse),
                  sparse_levels=sparse_levels, refine=refine, predicted=predicted)


def noise_sweep(plant, factories, levels=NOISE_LEVELS, *, t_final=SWEEP_T_FINAL,
                theta0=SWEEP_THETA0, integrator="paper", track=DEFAULT_TRACK,
                sparse=SPARSE_CONTROLLERS, sparse_levels=SPARSE_LEVELS["noise"],
                seed=0) -> StressSweep:
    """Success rate and RMS force against sensor noise, every controller.

    Parameters
    ----------
    plant : CartPole
    factories : Mapping[str, callable]
        ``name -> factory``, called ``factory(plant, dt=SWEEP_DT)``.
    levels : sequence of float
        Multiples of :data:`NOISE_UNIT`, increasing, >= 0; a noisy level runs
        :data:`N_SEEDS` seeds (``seed``, ``seed + 1``, ...), the noiseless one a single run.
    t_final, theta0, integrator, track, sparse, sparse_levels
        As in :func:`delay_sweep`.
    seed : int
        First noise seed (>= 0).

    Returns
    -------
    StressSweep
    """
    t_final, theta0 = _check_common(plant, factories, t_final, theta0)
    levels = _check_levels("levels", levels)
    seed = check_int("seed", seed, low=0)
    s0 = (0.0, 0.0, theta0, 0.0)
    unit = np.asarray(NOISE_UNIT)

    def rows_of(level, n_seeds):
        sensor = noise_sensor(tuple(float(v) for v in level * unit))
        if level == 0.0:
            return [(s0, (sensor, None))]
        return [(s0, (sensor, seed + k)) for k in range(n_seeds)]

    note = (f"noise std per level 1: {', '.join(f'{v:g}' for v in NOISE_UNIT)} "
            f"(m, m/s, rad, rad/s); {N_SEEDS} seeds per noisy level",)
    return _sweep("noise", "x noise unit", plant, dict(factories), levels, rows_of,
                  t_final=t_final, integrator=integrator, track=track, sparse=set(sparse),
                  sparse_levels=sparse_levels, extra_notes=note)


def push_sweep(plant, factories, levels=PUSH_LEVELS, *, t_final=SWEEP_T_FINAL,
               integrator="paper", track=DEFAULT_TRACK, sparse=SPARSE_CONTROLLERS,
               sparse_levels=SPARSE_LEVELS["push"]) -> StressSweep:
    """Success and recovery time against an ideal impulse on the cart (:func:`push_state`),
    every controller, from rest upright.

    Parameters
    ----------
    plant : CartPole
    factories : Mapping[str, callable]
        ``name -> factory``, called ``factory(plant, dt=SWEEP_DT)``.
    levels : sequence of float
        Impulses (N s), increasing, > 0.
    t_final, integrator, track, sparse, sparse_levels
        As in :func:`delay_sweep`.

    Returns
    -------
    StressSweep
        ``recovery``: the median time to balance (s) after the impulse.
    """
    t_final, _ = _check_common(plant, factories, t_final, 0.0)
    levels = _check_levels("levels", levels, low=0.0)
    if levels[0] <= 0.0:
        raise ValueError(f"levels must be impulses > 0 (N s), got {tuple(levels)!r}")
    def rows_of(level, _):
        return [(tuple(push_state(plant, level)), (None, None))]

    return _sweep("push", "N s", plant, dict(factories), levels, rows_of, t_final=t_final,
                  integrator=integrator, track=track, sparse=set(sparse),
                  sparse_levels=sparse_levels)


def stress_sweeps(plant, factories, *, sparse=SPARSE_CONTROLLERS) -> tuple:
    """The three sweeps of the report, with their default levels: ``(delay, noise, push)``.

    Parameters
    ----------
    plant : CartPole
        Simulated and design plant.
    factories : Mapping[str, callable]
        ``name -> factory(plant, dt=...)``. A controller without a compiled law runs
        through the generic harness, slower (the report prints the sweeps' wall time).
    sparse : collection of str
        Controllers run at :data:`SPARSE_LEVELS` only.

    Returns
    -------
    tuple of StressSweep
    """
    return (delay_sweep(plant, factories, sparse=sparse),
            noise_sweep(plant, factories, sparse=sparse),
            push_sweep(plant, factories, sparse=sparse))
