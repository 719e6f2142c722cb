"""PID tuning by optimisation: the paper's section 3.2, and beyond.

The paper tunes ``(Kp, Ki, Kd)`` by minimising its eq. (32),

    f(Kp, Ki, Kd) = RMSE(theta over the N recorded states) + 1e-4 (|Kp| + |Ki| + |Kd|),

with ``scipy.optimize.minimize`` and its defaults (BFGS, two-point finite differences with
scipy's absolute step ``sqrt(eps)``) from ``(-300, 0, -100)``. :func:`tune_pid` does exactly
that by default, on the fused compiled rollout (:func:`analysis.simulate_pid_batch` with
``record=False``), and offers other error measures, extra penalty terms, other optimisers and
robust (multi-scenario) tuning.

Exactness. The objective is read from the kernel's pairwise-order sums, which equal ``np.sum``
over the recorded states to the bit, so the value is the one ``np.mean`` gives in the paper's
code. The gradient of BFGS and L-BFGS-B is scipy's own two-point rule (same steps, same
denominators, same bound handling) with all ``n + 1`` points rolled out in *one* batched call
(:func:`fd_points`), so the optimiser takes exactly the path it takes with ``jac=None`` and
``nfev`` is counted as scipy counts it; the test suite checks both against scipy's own finite
differences.

Failed rollouts (non-finite state, or ``|theta|`` beyond ``theta_limit``) score a finite
penalty ``failure_penalty * (2 - steps_done / N)``: never NaN or inf, and still lower the
longer a candidate survives.
"""
from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
import scipy.optimize as so
from tqdm import tqdm

from controllers.pid import PAPER_GAIN_SETS, PID
from plant import CartPole
from plant.validation import check_choice, check_int, check_positive, check_real, check_state

from .batch import (ST_DONE, ST_MAX_ABS_X, ST_STATUS, ST_SUM_ABS_TH, ST_SUM_T_ABS_TH,
                   ST_SUM_TH2, ST_SUM_U2, simulate_pid_batch)
from .simulate import check_run
from .scenarios import Scenario
from .trajectory import Trajectory

#: Error measures of the rod angle over the N recorded states ``s_1 .. s_N`` (raw theta).
OBJECTIVES = ("rmse", "mae", "ise", "iae", "itae")
#: Optimisers :func:`tune_pid` knows.
METHODS = ("BFGS", "L-BFGS-B", "Nelder-Mead", "Powell", "multi-start",
           "differential_evolution")
#: Methods that take bounds (and get the stabilising box by default).
BOUNDED_METHODS = ("L-BFGS-B", "Nelder-Mead", "Powell", "differential_evolution")
#: Local methods a multi-start run can use.
LOCAL_METHODS = ("BFGS", "L-BFGS-B", "Nelder-Mead", "Powell")
#: How robust tuning aggregates the objective over scenarios.
ROBUST_MODES = ("mean", "worst")
#: Plant parameters a robust-tuning scenario grid may vary.
VARIABLE_PARAMS = ("M", "m", "l", "J", "b", "mu", "g")

#: The paper's published optima (figures 5 and 7) and its starting point.
PAPER_RMSE_GAINS = PAPER_GAIN_SETS["RMSE"]
PAPER_MAE_GAINS = PAPER_GAIN_SETS["MAE"]
PAPER_INITIAL_GAINS = (-300.0, 0.0, -100.0)
PAPER_S0 = (0.0, 0.0, math.pi / 4, 0.0)

#: scipy's default absolute finite-difference steps: BFGS ``sqrt(eps)``, L-BFGS-B ``1e-8``.
FD_STEP = {"BFGS": math.sqrt(np.finfo(float).eps), "L-BFGS-B": 1e-8}
_EPS_2POINT = np.finfo(np.float64).eps ** 0.5     # scipy's fallback relative step

_GAIN_NAMES = ("Kp", "Ki", "Kd")
_CANONICAL = {m.lower(): m for m in METHODS}
_CANONICAL.update({"de": "differential_evolution", "multistart": "multi-start",
                   "lbfgsb": "L-BFGS-B", "nelder_mead": "Nelder-Mead"})


# ---------------------------------------------------------------------------------------------
# results and scenarios
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune_pid`.

    Attributes
    ----------
    gains : tuple of 3 floats
        The best ``(Kp, Ki, Kd)`` found.
    fun : float
        The objective there.
    nfev : int
        Objective evaluations as scipy counts them (for BFGS/L-BFGS-B: function calls plus
        ``n`` per gradient, i.e. what ``jac=None`` would report).
    nit : int
        Iterations (generations for differential evolution; summed over multi-start runs).
    elapsed : float
        Wall time of the optimisation (s).
    success : bool
        The optimiser's own verdict (scipy's ``success``).
    message : str
        The optimiser's message.
    history : ndarray, shape (k, 4)
        Every gain set whose objective was computed, in order: ``Kp, Ki, Kd, objective``
        (finite-difference points included).
    method : str
        The method that ran.
    objective : str
        Name of the error measure (``"callable"`` for a user function).
    n_rollouts : int
        Rollouts actually simulated (scenarios and batched gradient points included).
    runs : tuple of TuningResult
        The individual local runs of a multi-start search (empty otherwise).
    """

    gains: tuple[float, float, float]
    fun: float
    nfev: int
    nit: int
    elapsed: float
    success: bool
    message: str
    history: np.ndarray
    method: str = ""
    objective: str = ""
    n_rollouts: int = 0
    runs: tuple = ()

    def as_dict(self, history: bool = False) -> dict:
        """A JSON-ready dictionary (the history only on request).

        Parameters
        ----------
        history : bool
            Include the evaluation history as a list of ``[Kp, Ki, Kd, objective]`` rows.
        """
        out = {"gains": list(self.gains), "fun": self.fun, "nfev": self.nfev,
               "nit": self.nit, "elapsed": self.elapsed, "success": self.success,
               "message": self.message, "method": self.method, "objective": self.objective,
               "n_rollouts": self.n_rollouts,
               "runs": [r.as_dict(history=False) for r in self.runs]}
        if history:
            out["history"] = self.history.tolist()
        return out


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


def stabilising_bounds(plant, span=20.0) -> tuple[tuple[float, float], ...]:
    """A box of gains around the region where the PID stabilises the linearised plant.

    About the upright point (dry friction ignored, viscous ``b`` kept) the paper's PID
    (error = theta) closes the loop with the characteristic polynomial::

        D s^3 + (a b - m l Kd) s^2 - (m l Kp + (M+m) m g l) s - (m g l b + m l Ki)

    with ``a = J + m l^2`` and ``D = (M+m) a - (m l)^2``. Its coefficients must all be
    positive, so ``Kp < -(M+m) g``, ``Ki <= -g b`` and ``Kd < a b / (m l)``: these are the
    upper bounds. The lower bounds span ``span`` (Kp) and ``span / 4`` (Ki, Kd) times the
    scale ``(M+m) g`` (N/rad), which for the paper's plant gives about
    ``[(-1960, -98), (-490, 0), (-490, 0)]``. Gains inside the box can still be unstable (the
    Hurwitz condition ``a2 a1 > a3 a0``); the rollout penalises those.

    Parameters
    ----------
    plant : CartPole
    span : float
        Width of the box in units of ``(M+m) g``, > 1.

    Returns
    -------
    tuple of 3 (low, high) pairs
    """
    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
    span = check_real("span", span, low=1.0, low_open=True)
    p = plant.params
    scale = p.total_mass * p.g
    kp_hi = -scale
    ki_hi = -p.g * p.b
    kd_hi = p.pivot_inertia * p.b / (p.m * p.l)
    return ((-span * scale, kp_hi), (min(-0.25 * span * scale, ki_hi), ki_hi),
            (min(-0.25 * span * scale, kd_hi), kd_hi))


def margins_ms(plant, pid=None) -> Callable:
    """The maximum-sensitivity hook for :func:`tune_pid`, from :mod:`analysis.stability`.

    Returns ``ms(gains) -> float``: :func:`analysis.stability.sensitivity_peak` of the PID with
    those gains and every other option (derivative filter, measured state) of the template
    ``pid`` -- the controller that the rollouts tune. An unfiltered PID is fine here: the
    plant's relative degree of two keeps ``L = -C P`` proper.

    Parameters
    ----------
    plant : CartPole
    pid : PID or None
        Template for the options other than the gains (default ``PID(0, 0, 0)``).
    """
    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
    if pid is not None and not isinstance(pid, PID):
        raise TypeError(f"pid must be a PID template, got {type(pid).__name__}")
    n_filter = None if pid is None else pid.derivative_filter
    index = 2 if pid is None else pid.measured_index

    def ms(gains) -> float:
        from .stability import sensitivity_peak

        return sensitivity_peak(plant, PID(*gains, derivative_filter=n_filter,
                                           measured_index=index))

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
class _Problem:
    """The objective of one tuning problem, evaluated for many gain rows per kernel call."""

    def __init__(self, plant, s0, t_final, dt, integrator, pid, theta_limit, objective,
                 gain_weight, effort_weight, cart_weight, ms, ms_max, ms_weight,
                 failure_penalty, scenarios, robust, parallel):
        if not isinstance(plant, CartPole):
            raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
        s0 = check_state("s0", s0)
        _, self.n_steps, _, _ = check_run(plant, s0, t_final, dt, integrator, theta_limit)
        self.t_final, self.dt, self.integrator = float(t_final), float(dt), integrator
        self.theta_limit = theta_limit
        if pid is None:
            pid = PID(0.0, 0.0, 0.0, dt=dt)
        if not isinstance(pid, PID):
            raise TypeError(f"pid must be a PID template, got {type(pid).__name__}")
        self.pid = pid
        if callable(objective) and not isinstance(objective, str):
            self.kind, self.user_fn = "callable", objective
        else:
            self.kind = check_choice("objective", objective, OBJECTIVES)
            self.user_fn = None
        self.gain_weight = check_real("gain_weight", gain_weight, low=0.0)
        self.effort_weight = check_real("effort_weight", effort_weight, low=0.0)
        self.cart_weight = check_real("cart_weight", cart_weight, low=0.0)
        if ms is not None and not callable(ms):
            raise TypeError("ms must be a callable ms(gains) -> float, or None")
        self.ms = ms
        self.ms_max = check_positive("ms_max", ms_max)
        self.ms_weight = check_real("ms_weight", ms_weight, low=0.0)
        self.failure_penalty = check_positive("failure_penalty", failure_penalty)
        self.robust = check_choice("robust", robust, ROBUST_MODES)
        self.parallel = parallel
        # scenarios, grouped by plant so that each plant is one batched call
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
        self.scenarios = tuple(items)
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
        n = self.n_steps
        dt = self.dt
        if self.kind == "rmse":
            err = np.sqrt(st[:, ST_SUM_TH2] / n)
        elif self.kind == "mae":
            err = st[:, ST_SUM_ABS_TH] / n
        elif self.kind == "ise":
            err = st[:, ST_SUM_TH2] * dt
        elif self.kind == "iae":
            err = st[:, ST_SUM_ABS_TH] * dt
        else:
            err = st[:, ST_SUM_T_ABS_TH] * dt
        return err

    def _rollout_values(self, sub, G, S0):
        """Objective terms without the gain penalty, one per row of ``G``/``S0``."""
        n_rows = G.shape[0]
        s0_arg = S0[0] if S0.shape[0] == 1 else S0
        if self.user_fn is None:
            res = simulate_pid_batch(sub, G, s0_arg, self.t_final, self.dt, self.integrator,
                                     pid=self.pid, theta_limit=self.theta_limit, record=False,
                                     parallel=self.parallel)
            st = res.stats
            err = self._error_from_stats(st)
            ok = res.success
        else:
            err = np.empty(n_rows)
            ok = np.empty(n_rows, dtype=bool)
            stats = []
            chunk = 32
            for a in range(0, n_rows, chunk):
                b = min(n_rows, a + chunk)
                s_chunk = s0_arg if S0.shape[0] == 1 else S0[a:b]
                res = simulate_pid_batch(sub, G[a:b], s_chunk, self.t_final, self.dt,
                                         self.integrator, pid=self.pid,
                                         theta_limit=self.theta_limit, record=True,
                                         parallel=self.parallel)
                stats.append(res.stats)
                for i in range(b - a):
                    good = bool(res.success[i])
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
        ok = ok & (st[:, ST_STATUS] == 0) & np.isfinite(val)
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


class _BatchedFD:
    """``fun`` and ``jac`` for scipy that evaluate a point and its finite-difference points
    in one batched call (scipy's two-point rule reproduced by :func:`fd_points`)."""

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
        return self._point(x)[0]

    def jac(self, x) -> np.ndarray:
        return self._point(x)[1].copy()


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------
def _check_gains(name, gains) -> np.ndarray:
    try:
        arr = np.array(gains, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be (Kp, Ki, Kd) or rows of them, got {gains!r}") from exc
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty: give (Kp, Ki, Kd) or rows of them")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (k, 3), got {np.shape(gains)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _check_bounds(bounds, finite: bool) -> np.ndarray:
    try:
        rows = [tuple(b) for b in bounds]
    except TypeError as exc:
        raise ValueError("bounds must be three (low, high) pairs for Kp, Ki, Kd") from exc
    if len(rows) != 3 or any(len(r) != 2 for r in rows):
        raise ValueError(f"bounds must be three (low, high) pairs for Kp, Ki, Kd, got {bounds!r}")
    arr = np.empty((3, 2))
    for i, (lo, hi) in enumerate(rows):
        arr[i, 0] = -math.inf if lo is None else check_real(f"bounds[{i}] low", lo,
                                                            allow_inf=True)
        arr[i, 1] = math.inf if hi is None else check_real(f"bounds[{i}] high", hi,
                                                           allow_inf=True)
        if arr[i, 0] > arr[i, 1]:
            raise ValueError(f"bounds for {_GAIN_NAMES[i]}: lower {arr[i, 0]} > upper "
                             f"{arr[i, 1]}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError("bounds must be finite for differential_evolution")
    return arr


def _method_name(method) -> str:
    if not isinstance(method, str) or method.lower() not in _CANONICAL:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}; "
                         f"got {method!r}")
    return _CANONICAL[method.lower()]


# ---------------------------------------------------------------------------------------------
# the optimisers
# ---------------------------------------------------------------------------------------------
def _local(problem, method, x0, bounds, options):
    """One scipy local run; returns ``(x, fun, nfev, nit, success, message)``."""
    options = dict(options or {})
    if method in FD_STEP:
        step = float(options.pop("eps", FD_STEP[method]))
        sb = None
        if bounds is not None:
            sb = (bounds[:, 0], bounds[:, 1])
            x0 = np.clip(x0, bounds[:, 0], bounds[:, 1])
        fd = _BatchedFD(problem, step, sb)
        res = so.minimize(fd.fun, x0, jac=fd.jac, method=method,
                          bounds=None if bounds is None else [tuple(b) for b in bounds],
                          options=options)
        nfev = int(res.nfev) + x0.size * int(res.njev)
    else:
        res = so.minimize(problem.scalar, x0, method=method,
                          bounds=None if bounds is None else [tuple(b) for b in bounds],
                          options=options)
        nfev = int(res.nfev)
    return (np.asarray(res.x, dtype=float), float(res.fun), nfev, int(getattr(res, "nit", 0)),
            bool(res.success), str(res.message))


def _de(problem, bounds, x0, seed, popsize, maxiter, tol, progress, options):
    kwargs = dict(options or {})
    kwargs.setdefault("popsize", popsize)
    kwargs.setdefault("maxiter", maxiter)
    kwargs.setdefault("tol", tol)
    params = inspect.signature(so.differential_evolution).parameters
    if seed is not None:
        kwargs["rng" if "rng" in params else "seed"] = seed
    if x0 is not None and np.all((x0 >= bounds[:, 0]) & (x0 <= bounds[:, 1])):
        kwargs.setdefault("x0", x0)
    bar = tqdm(total=kwargs["maxiter"], desc="differential evolution", unit="gen",
               disable=not progress, leave=False)

    def callback(*args, **kw):
        bar.update(1)
        bar.set_postfix(best=f"{problem.best:.6g}")

    n0 = problem.evaluations
    try:
        res = so.differential_evolution(lambda X: problem.evaluate(np.asarray(X).T),
                                        [tuple(b) for b in bounds], vectorized=True,
                                        updating="deferred", polish=False, callback=callback,
                                        **kwargs)
    finally:
        bar.close()
    # scipy counts vectorised calls; report evaluated gain sets, as without vectorisation
    return (np.asarray(res.x, dtype=float), float(res.fun), problem.evaluations - n0,
            int(res.nit), bool(res.success), str(res.message))


def _starts(initial, n_starts, bounds, seed) -> np.ndarray:
    if initial.shape[0] >= n_starts:
        return initial
    from scipy.stats import qmc

    kw = {"rng" if "rng" in inspect.signature(qmc.LatinHypercube).parameters else "seed": seed}
    sample = qmc.LatinHypercube(d=3, **kw).random(n_starts - initial.shape[0])
    extra = qmc.scale(sample, bounds[:, 0], bounds[:, 1])
    return np.vstack([initial, extra])


def evaluate_objective(plant, gains, s0=PAPER_S0, t_final=15.0, dt=1e-3, objective="rmse",
                       gain_weight=1e-4, *, integrator="paper", pid=None, theta_limit=None,
                       effort_weight=0.0, cart_weight=0.0, ms=None, ms_max=2.0, ms_weight=1.0,
                       failure_penalty=1e3, scenarios=None, robust="mean",
                       parallel=None) -> np.ndarray:
    """The tuning objective of :func:`tune_pid` at given gains, without optimising.

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,) or (k, 3)
        ``(Kp, Ki, Kd)`` rows.
    s0, t_final, dt, objective, gain_weight, integrator, pid, theta_limit, effort_weight
        As in :func:`tune_pid`.
    cart_weight, ms, ms_max, ms_weight, failure_penalty, scenarios, robust, parallel
        As in :func:`tune_pid`.

    Returns
    -------
    ndarray, shape (k,)
        The objective per gain row (``evaluate_objective(CartPole(PAPER), PAPER_RMSE_GAINS)``
        is the paper's eq. 32 at its optimum, about 0.166).
    """
    G = _check_gains("gains", gains)
    prob = _Problem(plant, s0, t_final, dt, integrator, pid, theta_limit, objective,
                         gain_weight, effort_weight, cart_weight, ms, ms_max, ms_weight,
                         failure_penalty, scenarios, robust, parallel)
    return prob.evaluate(G)


def tune_pid(plant, s0=PAPER_S0, t_final=15.0, dt=1e-3, objective="rmse", gain_weight=1e-4,
             initial_gains=PAPER_INITIAL_GAINS, method="BFGS", bounds=None, *,
             integrator="paper", pid=None, theta_limit=None, effort_weight=0.0,
             cart_weight=0.0, ms=None, ms_max=2.0, ms_weight=1.0, failure_penalty=1e3,
             scenarios=None, robust="mean", local_method="BFGS", n_starts=None, popsize=15,
             maxiter=1000, tol=0.01, polish=True, seed=None, options=None, progress=False,
             parallel=None) -> TuningResult:
    """Tune the PID's gains by minimising a rollout objective (the paper's eq. 32 by default).

    The default call ``tune_pid(CartPole(PAPER))`` is the paper's optimisation: RMSE of the
    raw rod angle over the 15 000 recorded states from ``theta0 = pi/4`` plus
    ``1e-4 (|Kp| + |Ki| + |Kd|)``, minimised by BFGS with scipy's default finite differences
    from ``(-300, 0, -100)``; it returns the paper's ``(-308.08, -63.55, -94.96)``.

    Parameters
    ----------
    plant : CartPole
        The nominal plant.
    s0 : array_like, shape (4,)
        Initial state (default: cart at rest at 0, ``theta = pi/4``).
    t_final : float
        Simulated time per rollout (s); ``N = ceil(t_final / dt)`` recorded states.
    dt : float
        Plant step (s).
    objective : {"rmse", "mae", "ise", "iae", "itae"} or callable
        Error measure of theta over ``s_1 .. s_N``: the paper's RMSE and MAE, or the
        rectangle-rule integrals ``sum theta^2 dt``, ``sum |theta| dt``,
        ``sum t |theta| dt``. A callable ``objective(traj) -> float`` receives each
        successful rollout as a :class:`~analysis.Trajectory` (slower: rollouts are recorded).
    gain_weight : float
        Weight of the gain penalty ``|Kp| + |Ki| + |Kd|`` (>= 0; the paper's 1e-4).
    initial_gains : array_like, shape (3,) or (k, 3)
        Starting point(s); several rows are the starts of a multi-start search (the first
        row also seeds differential evolution's population when inside the bounds).
    method : str
        ``"BFGS"`` (the paper's), ``"L-BFGS-B"``, ``"Nelder-Mead"``, ``"Powell"``,
        ``"multi-start"`` (``local_method`` from each start, best kept) or
        ``"differential_evolution"`` (global, the batched rollout as its vectorised
        objective).
    bounds : sequence of 3 (low, high) pairs or None
        Gain bounds for the methods that take them; default :func:`stabilising_bounds`.
        ``BFGS`` takes none (use ``L-BFGS-B``).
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
    scenarios : sequence of Scenario or mapping, or None
        Robust tuning over several initial states and/or plant variants (see
        :func:`scenario_grid`); ``None`` is the single nominal case.
    robust : {"mean", "worst"}
        Aggregate the scenarios' objectives by their mean or their maximum.
    local_method : str
        Local method of a multi-start search (one of ``LOCAL_METHODS``).
    n_starts : int or None
        Number of starts of a multi-start search: the ``initial_gains`` rows, filled up with
        a Latin-hypercube sample of the bounds (default: the rows given, or 8 for one row).
    popsize, maxiter, tol : int, int, float
        Differential evolution's population multiplier, generations and relative tolerance.
    polish : bool
        Finish differential evolution with L-BFGS-B inside the bounds.
    seed : int or None
        Seed of the random parts (multi-start sample, differential evolution).
    options : dict or None
        Passed to ``scipy.optimize.minimize`` (e.g. ``{"gtol": 1e-6}``) or, for
        differential evolution, to ``differential_evolution``.
    progress : bool
        Show a tqdm progress bar for multi-start and differential evolution.
    parallel : bool or None
        Spread the rollouts of a batch over the cores (default: batches of 4 or more).

    Returns
    -------
    TuningResult
    """
    method = _method_name(method)
    initial = _check_gains("initial_gains", initial_gains)
    local_method = _method_name(local_method)
    if local_method not in LOCAL_METHODS:
        raise ValueError(f"local_method must be one of {', '.join(map(repr, LOCAL_METHODS))}; "
                         f"got {local_method!r}")
    if n_starts is None:
        n_starts = initial.shape[0] if initial.shape[0] > 1 else 8
    n_starts = check_int("n_starts", n_starts, 1)
    popsize = check_int("popsize", popsize, 1)
    maxiter = check_int("maxiter", maxiter, 1)
    tol = check_real("tol", tol, low=0.0)
    if options is not None and not isinstance(options, Mapping):
        raise TypeError("options must be a dict or None")
    if method == "BFGS" and bounds is not None:
        raise ValueError("bounds: BFGS takes no bounds; use method='L-BFGS-B'")
    problem = _Problem(plant, s0, t_final, dt, integrator, pid, theta_limit, objective,
                            gain_weight, effort_weight, cart_weight, ms, ms_max, ms_weight,
                            failure_penalty, scenarios, robust, parallel)
    uses_bounds = method in BOUNDED_METHODS or (method == "multi-start"
                                                 and local_method in BOUNDED_METHODS)
    box = None
    if bounds is not None or uses_bounds or method == "multi-start":
        box = _check_bounds(stabilising_bounds(plant) if bounds is None else bounds,
                            finite=method == "differential_evolution")
        if uses_bounds and method != "differential_evolution":
            outside = ~np.all((initial >= box[:, 0]) & (initial <= box[:, 1]), axis=1)
            if np.any(outside):
                raise ValueError(f"initial_gains {initial[outside][0].tolist()} lie outside "
                                 f"the bounds {box.tolist()}")
    if method == "multi-start" and not np.all(np.isfinite(box)):
        raise ValueError("bounds must be finite for a multi-start sample")

    t0 = time.perf_counter()
    runs = ()
    if method == "differential_evolution":
        x, fun, nfev, nit, success, message = _de(problem, box, initial[0], seed, popsize,
                                                  maxiter, tol, progress, options)
        if polish:
            px, pf, pn, pi, _, _ = _local(problem, "L-BFGS-B", x, box, None)
            nfev += pn
            if pf < fun:
                x, fun = px, pf
                message += "; polished with L-BFGS-B"
    elif method == "multi-start":
        starts = _starts(initial, n_starts, box, seed)
        local_bounds = box if local_method in BOUNDED_METHODS else None
        results = []
        bar = tqdm(starts, desc="multi-start", unit="start", disable=not progress, leave=False)
        for x0 in bar:
            n_before, r0 = problem.evaluations, problem.rollouts
            ts = time.perf_counter()
            rx, rf, rn, ri, rs, rm = _local(problem, local_method, x0, local_bounds, options)
            hist = problem.history(since=n_before)
            results.append(TuningResult(gains=tuple(map(float, rx)), fun=rf, nfev=rn, nit=ri,
                                        elapsed=time.perf_counter() - ts, success=rs,
                                        message=rm, history=hist, method=local_method,
                                        objective=problem.kind,
                                        n_rollouts=problem.rollouts - r0))
            bar.set_postfix(best=f"{min(r.fun for r in results):.6g}")
        best = min(results, key=lambda r: r.fun)
        x, fun = np.array(best.gains), best.fun
        nfev = sum(r.nfev for r in results)
        nit = sum(r.nit for r in results)
        success = best.success
        message = (f"best of {len(results)} {local_method} runs (start "
                   f"{results.index(best) + 1}): {best.message}")
        runs = tuple(results)
    else:
        x, fun, nfev, nit, success, message = _local(problem, method, initial[0], box, options)
    elapsed = time.perf_counter() - t0
    return TuningResult(gains=tuple(float(v) for v in x), fun=float(fun), nfev=nfev, nit=nit,
                        elapsed=elapsed, success=success, message=message,
                        history=problem.history(), method=method, objective=problem.kind,
                        n_rollouts=problem.rollouts, runs=runs)


def response(plant, gains, s0=PAPER_S0, t_final=15.0, dt=1e-3, *, integrator="paper",
             pid=None) -> Trajectory:
    """The recorded rollout of one gain set (for plots of a tuned controller).

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,)
    s0, t_final, dt, integrator, pid
        As in :func:`tune_pid`.
    """
    G = _check_gains("gains", gains)
    res = simulate_pid_batch(plant, G[:1], s0, t_final, dt, integrator, pid=pid, record=True,
                             parallel=False)
    return res.trajectory(0)
