"""The PID tuning objective: what a candidate gain set scores, for many at once.

The paper's eq. (32),

    f(Kp, Ki, Kd) = RMSE(theta over the N recorded states) + 1e-4 (|Kp| + |Ki| + |Kd|),

is the default :class:`ObjectiveSettings`; other error measures, penalty terms and robust
(multi-scenario) objectives are settings of the same frozen, validated object. The objective
is read from the fused batch kernel's pairwise-order sums (:mod:`analysis.simulation.batch`), which equal
``np.sum`` over the recorded states to the bit, so the value is the one ``np.mean`` gives in
the paper's code. :func:`fd_points` is scipy's two-point finite-difference rule unrolled, so
that a gradient's ``n + 1`` points are one batched call.

Failed rollouts (non-finite state, or ``|theta|`` beyond ``theta_limit``) score a finite
penalty ``failure_penalty * (2 - steps_done / N)``: never NaN or inf, and still lower the
longer a candidate survives.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Callable, Mapping

import numpy as np

from controllers.pid import PAPER_GAIN_SETS, PID, PIDSettings
from plant import INTEGRATORS
from plant.simulator import STATUS_COMPLETED, hold_steps
from plant.validation import (check_choice, check_optional_bool, check_positive, check_real,
                              check_state, real_array)
from plant.model import check_plant

from analysis.simulation.fused import (ST_DONE, ST_MAX_ABS_X, ST_STATUS, ST_SUM_ABS_TH,
                                       ST_SUM_T_ABS_TH, ST_SUM_TH2, ST_SUM_U2)
from analysis.simulation.batch import BatchSettings, check_pid_template, simulate_pid_batch
from analysis.simulation.harness import MAX_STEPS, check_run
from analysis.evaluation.metrics import ERROR_MEASURES, error_measure
from analysis.scenarios.scenario import Scenario
from analysis.evaluation.trajectory import Trajectory

#: Error measures of the rod angle over the N recorded states ``s_1 .. s_N`` (raw theta).
OBJECTIVES = tuple(ERROR_MEASURES)
#: How robust tuning aggregates the objective over scenarios.
ROBUST_MODES = ("mean", "worst")

#: The paper's published optima (figures 5 and 7) and its starting point.
PAPER_RMSE_GAINS = PAPER_GAIN_SETS["RMSE"]
PAPER_MAE_GAINS = PAPER_GAIN_SETS["MAE"]
PAPER_INITIAL_GAINS = (-300.0, 0.0, -100.0)
PAPER_S0 = (0.0, 0.0, math.pi / 4, 0.0)

#: scipy's default absolute finite-difference steps: BFGS ``sqrt(eps)``, L-BFGS-B ``1e-8``.
FD_STEP = {"BFGS": math.sqrt(np.finfo(float).eps), "L-BFGS-B": 1e-8}
_EPS_2POINT = np.finfo(np.float64).eps ** 0.5     # scipy's fallback relative step


@dataclass(frozen=True)
class ObjectiveSettings:
    """What a PID tuning objective measures, validated once (the paper's eq. 32 by default).

    Attributes
    ----------
    s0 : tuple of 4 floats
        Initial state (default: cart at rest at 0, ``theta = pi/4``).
    t_final : float
        Simulated time per rollout (s); ``N = ceil(t_final / dt)`` recorded states.
    dt : float
        Plant step (s).
    objective : {"rmse", "mae", "ise", "iae", "itae"} or callable
        Error measure of theta over ``s_1 .. s_N`` (:data:`analysis.evaluation.metrics.ERROR_MEASURES`):
        the paper's RMSE and MAE, or the rectangle-rule integrals. A callable
        ``objective(traj) -> float`` receives each successful rollout as a
        :class:`~analysis.Trajectory` (slower: rollouts are recorded).
    gain_weight : float
        Weight of the gain penalty ``|Kp| + |Ki| + |Kd|`` (>= 0; the paper's 1e-4).
    integrator : str
        Update scheme (default the paper's).
    pid : PID or None
        Template for every PID option except the gains (filter, limits, anti-windup, ...).
    theta_limit : float or None
        Stop a rollout as failed once ``|theta|`` exceeds it (default: no limit, as the
        paper). A limit such as ``pi/2`` makes unstable candidates cheap.
    effort_weight : float
        Weight (per N) of the RMS force ``sqrt(mean u^2)`` added to the objective.
    cart_weight : float
        Weight (per m) of the largest cart excursion ``max |x|`` added to the objective.
    ms : callable or None
        Maximum-sensitivity hook ``ms(gains) -> Ms`` (see :func:`margins_ms`); adds
        ``ms_weight * max(0, Ms - ms_max)``, or ``failure_penalty`` for a non-finite Ms.
    ms_max : float
        Largest acceptable Ms (> 0; 2 is a common robustness target).
    ms_weight : float
        Weight of the Ms excess (>= 0).
    failure_penalty : float
        Score base of failed rollouts, ``failure_penalty * (2 - steps_done / N)`` (> 0).
    scenarios : tuple of Scenario
        Robust tuning over several initial states and/or plant variants (see
        :func:`analysis.scenarios.scenario.scenario_grid`; mappings are read with
        :meth:`Scenario.from_mapping`); ``None`` is the single nominal case.
    robust : {"mean", "worst"}
        Aggregate the scenarios' objectives by their mean or their maximum.
    """

    s0: tuple = PAPER_S0
    t_final: float = 15.0
    dt: float = 1e-3
    objective: object = "rmse"
    gain_weight: float = 1e-4
    integrator: str = "paper"
    pid: PID | None = None
    theta_limit: float | None = None
    effort_weight: float = 0.0
    cart_weight: float = 0.0
    ms: Callable | None = None
    ms_max: float = 2.0
    ms_weight: float = 1.0
    failure_penalty: float = 1e3
    scenarios: tuple | None = None
    robust: str = "mean"

    def __post_init__(self):
        def set_(name, value):                     # frozen: set once, validated
            object.__setattr__(self, name, value)

        set_("s0", tuple(float(v) for v in check_state("s0", self.s0)))
        set_("t_final", check_positive("t_final", self.t_final))
        set_("dt", check_positive("dt", self.dt))
        check_choice("integrator", self.integrator, INTEGRATORS)
        if self.pid is not None:
            check_pid_template(self.pid)
        if not (callable(self.objective) and not isinstance(self.objective, str)):
            check_choice("objective", self.objective, OBJECTIVES)
        set_("gain_weight", check_real("gain_weight", self.gain_weight, low=0.0))
        set_("effort_weight", check_real("effort_weight", self.effort_weight, low=0.0))
        set_("cart_weight", check_real("cart_weight", self.cart_weight, low=0.0))
        if self.ms is not None and not callable(self.ms):
            raise TypeError("ms must be a callable ms(gains) -> float, or None")
        set_("ms_max", check_positive("ms_max", self.ms_max))
        set_("ms_weight", check_real("ms_weight", self.ms_weight, low=0.0))
        set_("failure_penalty", check_positive("failure_penalty", self.failure_penalty))
        check_choice("robust", self.robust, ROBUST_MODES)
        scenarios = self.scenarios
        if scenarios is None:
            scenarios = (Scenario(),)
        if isinstance(scenarios, (Scenario, Mapping)):
            scenarios = (scenarios,)
        items = []
        for sc in scenarios:
            if isinstance(sc, Mapping):
                sc = Scenario.from_mapping(sc)
            if not isinstance(sc, Scenario):
                raise TypeError("scenarios must be Scenario objects or mappings, got "
                                f"{type(sc).__name__}")
            items.append(sc)
        if not items:
            raise ValueError("scenarios must not be empty")
        set_("scenarios", tuple(items))


_SETTING_NAMES = frozenset(f.name for f in fields(ObjectiveSettings))


def margins_ms(plant, pid=None) -> Callable:
    """The maximum-sensitivity hook for :func:`analysis.tune_pid`, from :mod:`analysis.linear.stability`.

    Returns ``ms(gains) -> float``: :func:`analysis.linear.stability.sensitivity_peak` of the PID with
    those gains and every other option (derivative filter, measured state) of the template
    ``pid`` -- the controller that the rollouts tune. An unfiltered PID is fine here: the
    plant's relative degree of two keeps ``L = -C P`` proper.

    Parameters
    ----------
    plant : CartPole
    pid : PID or None
        Template for the options other than the gains (default ``PID(0, 0, 0)``).
    """
    check_plant(plant)
    if pid is not None:
        check_pid_template(pid)
    n_filter = None if pid is None else pid.derivative_filter
    index = 2 if pid is None else pid.measured_index

    def ms(gains) -> float:
        from analysis.linear.stability import sensitivity_peak

        return sensitivity_peak(plant, PID(*gains, derivative_filter=n_filter,
                                           settings=PIDSettings(measured_index=index)))

    return ms


# ---------------------------------------------------------------------------------------------
# the finite-difference rule of scipy, batched
# ---------------------------------------------------------------------------------------------
def fd_points(x0, step, bounds=None) -> tuple[np.ndarray, np.ndarray]:
    """The points and denominators of scipy's two-point rule with an absolute step.

    This is ``scipy.optimize._numdiff.approx_derivative(method="2-point", abs_step=step,
    bounds=bounds)`` unrolled: a step that does not change ``x0[i]`` falls back to
    ``sqrt(eps) * sign(x0) * max(1, |x0|)``; with bounds, a step that leaves the box is
    reversed if the reversed step fits, else shortened to the farther bound. The gradient is
    ``(f(X[i]) - f(x0)) / dx[i]``.

    Parameters
    ----------
    x0 : array_like, shape (n,)
        Where the gradient is wanted.
    step : float
        Absolute step (scipy's ``epsilon``/``eps``).
    bounds : (lb, ub) arrays or None
        Box bounds (``-inf``/``inf`` for none).

    Returns
    -------
    X : ndarray, shape (n, n)
        The points ``x0 + h_i e_i``.
    dx : ndarray, shape (n,)
        ``(x0[i] + h[i]) - x0[i]``, the exactly representable steps scipy divides by.
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    sign_x0 = (x0 >= 0).astype(float) * 2 - 1
    h = step
    dx = (x0 + h) - x0
    h = np.where(dx == 0, _EPS_2POINT * sign_x0 * np.maximum(1.0, np.abs(x0)), h)
    if bounds is not None:
        lb, ub = (np.broadcast_to(np.asarray(b, dtype=float), (n,)) for b in bounds)
        if not np.all((lb == -np.inf) & (ub == np.inf)):
            h = h.copy()
            lower_dist = x0 - lb
            upper_dist = ub - x0
            x = x0 + h
            violated = (x < lb) | (x > ub)
            fitting = np.abs(h) <= np.maximum(lower_dist, upper_dist)
            h[violated & fitting] *= -1
            forward = (upper_dist >= lower_dist) & ~fitting
            h[forward] = upper_dist[forward]
            backward = (upper_dist < lower_dist) & ~fitting
            h[backward] = -lower_dist[backward]
    X = np.repeat(x0[None, :], n, axis=0)
    for i in range(n):
        X[i, i] = x0[i] + h[i]
    dxs = np.array([(x0[i] + h[i]) - x0[i] for i in range(n)])
    return X, dxs


# ---------------------------------------------------------------------------------------------
# the objective
# ---------------------------------------------------------------------------------------------
class Objective:
    """The objective of one tuning problem on one plant, evaluated for many gain rows per
    kernel call (see :class:`ObjectiveSettings`); it keeps the history of every evaluation.

    Parameters
    ----------
    plant : CartPole
    settings : ObjectiveSettings
    parallel : bool or None
        Spread the rollouts of a batch over the cores (default: batches of 4 or more).
    """

    def __init__(self, plant, settings, parallel=None):
        check_plant(plant)
        if not isinstance(settings, ObjectiveSettings):
            raise TypeError("settings must be an ObjectiveSettings, got "
                            f"{type(settings).__name__}")
        st = self.settings = settings
        s0 = np.asarray(st.s0, dtype=float)
        _, self.n_steps, _, _ = check_run(plant, s0, st.t_final, st.dt, st.integrator,
                                          st.theta_limit)
        self.t_final, self.dt, self.integrator = st.t_final, st.dt, st.integrator
        self.theta_limit = st.theta_limit
        self.pid = PID(0.0, 0.0, 0.0, dt=st.dt) if st.pid is None else st.pid
        hold_steps("controller dt", self.pid.dt, self.dt, MAX_STEPS)   # before any rollout
        if callable(st.objective) and not isinstance(st.objective, str):
            self.kind, self.user_fn = "callable", st.objective
        else:
            self.kind, self.user_fn = st.objective, None
        self.gain_weight = st.gain_weight
        self.effort_weight = st.effort_weight
        self.cart_weight = st.cart_weight
        self.ms = st.ms
        self.ms_max = st.ms_max
        self.ms_weight = st.ms_weight
        self.failure_penalty = st.failure_penalty
        self.robust = st.robust
        self.parallel = check_optional_bool("parallel", parallel)
        items = list(st.scenarios)
        self.scenarios = tuple(items)
        # scenarios, grouped by plant so that each plant is one batched call
        groups: dict = {}
        for j, sc in enumerate(items):
            key = tuple(sorted(sc.params.items()))
            if key not in groups:
                try:
                    sub = plant.with_params(**sc.params) if sc.params else plant
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"scenario {sc.name or j}: {exc}") from exc
                groups[key] = (sub, [], [])
            groups[key][1].append(np.asarray(sc.s0 if sc.s0 is not None else s0, dtype=float))
            groups[key][2].append(j)
        self.groups = [(sub, np.array(rows), np.array(idx)) for sub, rows, idx in
                       groups.values()]
        self.n_scenarios = len(items)
        self.rollouts = 0
        self.evaluations = 0
        self.best = math.inf
        self._history: list[np.ndarray] = []

    # -- per-rollout values -----------------------------------------------------------------
    def _error_from_stats(self, st):
        sums = {"sq": st[:, ST_SUM_TH2], "abs": st[:, ST_SUM_ABS_TH],
                "t_abs": st[:, ST_SUM_T_ABS_TH]}
        return error_measure(self.kind, sums, self.n_steps, self.dt)

    def _rollout_values(self, sub, G, S0):
        """Objective terms without the gain penalty, one per row of ``G``/``S0``."""
        n_rows = G.shape[0]
        s0_arg = S0[0] if S0.shape[0] == 1 else S0
        if self.user_fn is None:
            res = simulate_pid_batch(sub, G, s0_arg, self.t_final, self.dt, pid=self.pid,
                                     settings=BatchSettings(self.integrator, self.theta_limit,
                                                            False, self.parallel))
            st = res.stats
            err = self._error_from_stats(st)
            ok = res.completed
        else:
            err = np.empty(n_rows)
            ok = np.empty(n_rows, dtype=bool)
            stats = []
            chunk = 32
            for a in range(0, n_rows, chunk):
                b = min(n_rows, a + chunk)
                s_chunk = s0_arg if S0.shape[0] == 1 else S0[a:b]
                res = simulate_pid_batch(sub, G[a:b], s_chunk, self.t_final, self.dt,
                                         pid=self.pid,
                                         settings=BatchSettings(self.integrator,
                                                                self.theta_limit, True,
                                                                self.parallel))
                stats.append(res.stats)
                for i in range(b - a):
                    good = bool(res.completed[i])
                    v = math.nan
                    if good:
                        v = float(self.user_fn(res.trajectory(i)))
                        good = math.isfinite(v)
                    ok[a + i] = good
                    err[a + i] = v if good else 0.0
            st = np.concatenate(stats)
        self.rollouts += n_rows
        val = err
        if self.effort_weight:
            val = val + self.effort_weight * np.sqrt(st[:, ST_SUM_U2] / self.n_steps)
        if self.cart_weight:
            val = val + self.cart_weight * st[:, ST_MAX_ABS_X]
        fail = self.failure_penalty * (2.0 - st[:, ST_DONE] / self.n_steps)
        ok = ok & (st[:, ST_STATUS] == STATUS_COMPLETED) & np.isfinite(val)
        return np.where(ok, val, fail)

    def evaluate(self, G) -> np.ndarray:
        """Objective of each gain row of ``G`` (n, 3); recorded in the history."""
        G = np.ascontiguousarray(np.asarray(G, dtype=float).reshape(-1, 3))
        n = G.shape[0]
        V = np.empty((n, self.n_scenarios))
        for sub, S0, idx in self.groups:
            k = S0.shape[0]
            Gr = np.repeat(G, k, axis=0) if k > 1 else G
            S0r = np.tile(S0, (n, 1)) if k > 1 else S0
            V[:, idx] = self._rollout_values(sub, Gr, S0r).reshape(n, k)
        if self.n_scenarios == 1:
            val = V[:, 0]
        elif self.robust == "mean":
            val = V.mean(axis=1)
        else:
            val = V.max(axis=1)
        # the paper's order: error + 1e-4 * (|Kp| + |Ki| + |Kd|)
        val = val + self.gain_weight * (np.abs(G[:, 0]) + np.abs(G[:, 1]) + np.abs(G[:, 2]))
        if self.ms is not None:
            pen = np.empty(n)
            for i in range(n):
                m = float(self.ms(tuple(G[i])))
                pen[i] = (self.ms_weight * max(0.0, m - self.ms_max) if math.isfinite(m)
                          else self.failure_penalty)
            val = val + pen
        val = np.where(np.isfinite(val), val, 2.0 * self.failure_penalty)
        self.evaluations += n
        self.best = min(self.best, float(val.min()))
        self._history.append(np.column_stack([G, val]))
        return val

    def scalar(self, x) -> float:
        """The objective of one gain set (for scipy's scalar interface)."""
        return float(self.evaluate(np.asarray(x, dtype=float)[None, :])[0])

    def history(self, since: int = 0) -> np.ndarray:
        """The evaluations so far (from evaluation number ``since``) as ``(k, 4)`` rows
        (read-only)."""
        h = np.concatenate(self._history)[since:] if self._history else np.empty((0, 4))
        h.setflags(write=False)
        return h


class BatchedFD:
    """``fun`` and ``jac`` for scipy that evaluate a point and its finite-difference points
    in one batched call (scipy's two-point rule reproduced by :func:`fd_points`).

    Parameters
    ----------
    problem : Objective
    step : float
        Absolute finite-difference step.
    bounds : (lb, ub) or None
        Box bounds of a bounded method.
    """

    def __init__(self, problem, step, bounds=None):
        self.problem = problem
        self.step = step
        self.bounds = bounds
        self._key = None
        self._f = self._g = None

    def _point(self, x):
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key != self._key:
            X, dx = fd_points(x, self.step, self.bounds)
            v = self.problem.evaluate(np.vstack([x[None, :], X]))
            self._key, self._f, self._g = key, float(v[0]), (v[1:] - v[0]) / dx
        return self._f, self._g

    def fun(self, x) -> float:
        """The objective at ``x`` (its gradient is computed in the same batch)."""
        return self._point(x)[0]

    def jac(self, x) -> np.ndarray:
        """scipy's two-point gradient at ``x``."""
        return self._point(x)[1].copy()


def check_gains(name, gains) -> np.ndarray:
    """``gains`` as rows ``(k, 3)`` of finite ``(Kp, Ki, Kd)``; ValueError naming ``name``.

    Parameters
    ----------
    name : str
        The argument's name for the message.
    gains : array_like, shape (3,) or (k, 3)
    """
    arr = real_array(name, gains, "(Kp, Ki, Kd) or rows of them")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty: give (Kp, Ki, Kd) or rows of them")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (k, 3), got {np.shape(gains)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr



def evaluate_objective(plant, gains, settings=None, *, parallel=None,
                       **objective_options) -> np.ndarray:
    """The tuning objective of :func:`tune_pid` at given gains, without optimising.

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,) or (k, 3)
        ``(Kp, Ki, Kd)`` rows.
    settings : ObjectiveSettings or None
        What the objective measures (default: the paper's eq. 32).
    parallel : bool or None
        Spread the rollouts over the cores (default: batches of 4 or more).
    **objective_options
        Fields of :class:`ObjectiveSettings` replacing those of ``settings`` (``s0``,
        ``t_final``, ``objective``, ``gain_weight``, ``scenarios``, ...).

    Returns
    -------
    ndarray, shape (k,)
        The objective per gain row (``evaluate_objective(CartPole(PAPER), PAPER_RMSE_GAINS)``
        is the paper's eq. 32 at its optimum, about 0.166).
    """
    G = check_gains("gains", gains)
    return Objective(plant, _settings(settings, objective_options), parallel).evaluate(G)


def _settings(settings, options) -> ObjectiveSettings:
    """``settings`` (default :class:`ObjectiveSettings`) with the keyword ``options``
    replaced; an unknown option is a TypeError naming it."""
    if settings is None:
        settings = ObjectiveSettings()
    if not isinstance(settings, ObjectiveSettings):
        raise TypeError("settings must be an ObjectiveSettings or None, got "
                        f"{type(settings).__name__}")
    unknown = set(options) - _SETTING_NAMES
    if unknown:
        raise TypeError(f"unknown objective option(s) {', '.join(sorted(unknown))}; allowed "
                        f"{', '.join(sorted(_SETTING_NAMES))}")
    return replace(settings, **options) if options else settings


def response(plant, gains, s0=PAPER_S0, t_final=15.0, dt=1e-3, *, integrator="paper",
             pid=None) -> Trajectory:
    """The recorded rollout of one gain set (for plots of a tuned controller).

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,)
    s0, t_final, dt, integrator, pid
        As in :class:`ObjectiveSettings`.
    """
    G = check_gains("gains", gains)
    res = simulate_pid_batch(plant, G[:1], s0, t_final, dt, pid=pid,
                             settings=BatchSettings(integrator, record=True, parallel=False))
    return res.trajectory(0)
