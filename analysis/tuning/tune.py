"""PID tuning by optimisation: the paper's section 3.2, and beyond.

The paper minimises its eq. (32) (the default :class:`~analysis.tuning.objective.ObjectiveSettings`)
with ``scipy.optimize.minimize`` and its defaults: BFGS, two-point finite differences with
scipy's absolute step ``sqrt(eps)``, from ``(-300, 0, -100)``. :func:`tune_pid` does exactly
that by default and offers other optimisers: L-BFGS-B, Nelder-Mead, Powell, multi-start and
differential evolution (the batched rollout as its vectorised objective).

The gradient of BFGS and L-BFGS-B is scipy's own two-point rule (same steps, same
denominators, same bound handling) with all ``n + 1`` points rolled out in *one* batched call
(:func:`analysis.tuning.objective.fd_points`), so the optimiser takes exactly the path it takes with
``jac=None`` and ``nfev`` is counted as scipy counts it; the test suite checks both against
scipy's own finite differences.
"""
from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import scipy.optimize as so
from tqdm import tqdm

from plant.disturbances import FrozenDict
from plant.validation import check_bool, check_int, check_real
from plant.model import check_plant

from analysis.tuning.objective import (FD_STEP, PAPER_INITIAL_GAINS, BatchedFD, Objective,
                                       _settings, check_gains)

#: Optimisers :func:`tune_pid` knows.
METHODS = ("BFGS", "L-BFGS-B", "Nelder-Mead", "Powell", "multi-start",
           "differential_evolution")
#: Methods that take bounds (and get the stabilising box by default).
BOUNDED_METHODS = ("L-BFGS-B", "Nelder-Mead", "Powell", "differential_evolution")
#: Local methods a multi-start run can use.
LOCAL_METHODS = ("BFGS", "L-BFGS-B", "Nelder-Mead", "Powell")
#: Error measures built on ``|theta|``: not differentiable wherever theta crosses zero, so
#: finite-difference gradients stop on rounding ("precision loss") wherever it sends them.
NONSMOOTH_OBJECTIVES = ("mae", "iae", "itae")
#: What ``refine=`` accepts: ``"auto"`` refines the gradient methods on a non-smooth measure.
REFINE_CHOICES = ("auto", "nelder-mead", None)

_GAIN_NAMES = ("Kp", "Ki", "Kd")
_CANONICAL = {m.lower(): m for m in METHODS}
_CANONICAL.update({"de": "differential_evolution", "multistart": "multi-start",
                   "lbfgsb": "L-BFGS-B", "nelder_mead": "Nelder-Mead"})


# ---------------------------------------------------------------------------------------------
# results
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

    See Also
    --------
    tune_pid : makes one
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
    check_plant(plant)
    span = check_real("span", span, low=1.0, low_open=True)
    p = plant.params
    scale = p.total_mass * p.g
    kp_hi = -scale
    ki_hi = -p.g * p.b
    kd_hi = p.pivot_inertia * p.b / (p.m * p.l)
    return ((-span * scale, kp_hi), (min(-0.25 * span * scale, ki_hi), ki_hi),
            (min(-0.25 * span * scale, kd_hi), kd_hi))


# ---------------------------------------------------------------------------------------------
# validation helpers and optimisers
# ---------------------------------------------------------------------------------------------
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
        fd = BatchedFD(problem, step, sb)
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


@dataclass(frozen=True)
class SearchSettings:
    """How :func:`tune_pid` searches (frozen; validated when made): the local method and
    starts of a multi-start search, differential evolution's population, generations and
    tolerance, its polish, the Nelder-Mead refinement and scipy's own options.

    Attributes
    ----------
    local_method : str
        Local method of a multi-start search (one of ``LOCAL_METHODS``).
    n_starts : int or None
        Number of starts of a multi-start search (at most 10 000): the ``initial_gains``
        rows, filled up with a Latin-hypercube sample of the bounds (default: the rows
        given, or 8 for one row).
    popsize, maxiter, tol : int, int, float
        Differential evolution's population multiplier (at most 10 000), generations and
        relative tolerance.
    polish : bool
        Finish differential evolution with L-BFGS-B inside the bounds.
    options : dict or None
        Passed to ``scipy.optimize.minimize`` (e.g. ``{"gtol": 1e-6}``) or, for
        differential evolution, to ``differential_evolution``.
    refine : {"auto", "nelder-mead", None}
        A derivative-free Nelder-Mead pass from the end point of a gradient method (BFGS,
        L-BFGS-B), kept when it lowers the objective. ``"auto"`` (default) refines only on a
        non-smooth measure (:data:`NONSMOOTH_OBJECTIVES`: MAE, IAE, ITAE), where BFGS with
        finite differences stops on "precision loss" wherever rounding sends it; the
        paper's RMSE tuning is then untouched. ``None`` is the paper's exact procedure for
        every measure (its MAE run included); ``"nelder-mead"`` always refines.

    Examples
    --------
    >>> SearchSettings(refine=None, popsize=20).local_method
    'BFGS'
    """

    local_method: str = "BFGS"
    n_starts: int | None = None
    popsize: int = 15
    maxiter: int = 1000
    tol: float = 0.01
    polish: bool = True
    options: Mapping | None = None
    refine: str | None = "auto"

    def __post_init__(self):
        put = object.__setattr__
        local = _method_name(self.local_method)
        if local not in LOCAL_METHODS:
            raise ValueError(f"local_method must be one of {', '.join(map(repr, LOCAL_METHODS))}"
                             f"; got {self.local_method!r}")
        put(self, "local_method", local)
        if self.n_starts is not None:
            put(self, "n_starts", check_int("n_starts", self.n_starts, 1, 10_000))
        put(self, "popsize", check_int("popsize", self.popsize, 1, 10_000))
        put(self, "maxiter", check_int("maxiter", self.maxiter, 1))
        put(self, "tol", check_real("tol", self.tol, low=0.0))
        put(self, "polish", check_bool("polish", self.polish))
        if self.options is not None:
            if not isinstance(self.options, Mapping):
                raise TypeError("options must be a dict or None")
            put(self, "options", FrozenDict(self.options))
        if not (self.refine is None or (isinstance(self.refine, str)
                                        and self.refine in REFINE_CHOICES)):
            raise ValueError(f"refine must be one of {', '.join(map(repr, REFINE_CHOICES))}; "
                             f"got {self.refine!r}")


def tune_pid(plant, settings=None, *, initial_gains=PAPER_INITIAL_GAINS, method="BFGS",
             bounds=None, seed=None, search=None, progress=False, parallel=None,
             **objective_options) -> TuningResult:
    """Tune the PID's gains by minimising a rollout objective (the paper's eq. 32 by default).

    The default call ``tune_pid(CartPole(PAPER))`` is the paper's optimisation: RMSE of the
    raw rod angle over the 15 000 recorded states from ``theta0 = pi/4`` plus
    ``1e-4 (|Kp| + |Ki| + |Kd|)``, minimised by BFGS with scipy's default finite differences
    from ``(-300, 0, -100)``; it returns the paper's ``(-308.08, -63.55, -94.96)``.

    Parameters
    ----------
    plant : CartPole
        The nominal plant.
    settings : ObjectiveSettings or None
        What is minimised (default: the paper's eq. 32 from ``theta0 = pi/4`` over 15 s).
    **objective_options
        Fields of :class:`~analysis.tuning.objective.ObjectiveSettings` replacing those of
        ``settings``: ``s0``, ``t_final``, ``dt``, ``objective`` (``"rmse"``, ``"mae"``,
        ``"ise"``, ``"iae"``, ``"itae"`` or a callable of the trajectory), ``gain_weight``,
        ``integrator``, ``pid``, ``theta_limit``, ``effort_weight``, ``cart_weight``,
        ``ms``, ``ms_max``, ``ms_weight``, ``failure_penalty``, ``scenarios``, ``robust``.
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
    seed : int or None
        Seed of the random parts (multi-start sample, differential evolution), in
        ``0 .. 2**32 - 1``.
    search : SearchSettings or None
        How the optimisers search (multi-start's local method and starts, differential
        evolution's population, generations and tolerance, the polish and the Nelder-Mead
        refinement, scipy's options); default ``SearchSettings()``.
    progress : bool
        Show a tqdm progress bar for multi-start and differential evolution.
    parallel : bool or None
        Spread the rollouts of a batch over the cores (default: batches of 4 or more).

    Returns
    -------
    TuningResult

    See Also
    --------
    TuningResult : the record it returns
    simulate_pid_batch : the rollouts it evaluates
    margins : the tuned loop's margins
    """
    settings = _settings(settings, objective_options)     # bad options fail first
    method = _method_name(method)
    initial = check_gains("initial_gains", initial_gains)
    if search is None:
        search = SearchSettings()
    elif not isinstance(search, SearchSettings):
        raise TypeError(f"search must be a SearchSettings, got {type(search).__name__}")
    local_method, popsize, maxiter, tol = (search.local_method, search.popsize,
                                           search.maxiter, search.tol)
    polish, refine = search.polish, search.refine
    options = None if search.options is None else dict(search.options)
    n_starts = search.n_starts
    if n_starts is None:
        n_starts = initial.shape[0] if initial.shape[0] > 1 else 8
    progress = check_bool("progress", progress)
    if seed is not None:
        seed = check_int("seed", seed, 0, 2 ** 32 - 1)
    if method == "BFGS" and bounds is not None:
        raise ValueError("bounds: BFGS takes no bounds; use method='L-BFGS-B'")
    problem = Objective(plant, settings, parallel)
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
        if method in FD_STEP and (refine == "nelder-mead" or (
                refine == "auto" and problem.kind in NONSMOOTH_OBJECTIVES)):
            rx, rf, rn, ri, rs, _ = _local(problem, "Nelder-Mead", x, box, None)
            nfev += rn
            nit += ri
            if rf < fun:
                message = message.rstrip(".") + (f"; refined with Nelder-Mead from {fun:.6g} to {rf:.6g} "
                            f"({'converged' if rs else 'not converged'})")
                x, fun, success = rx, rf, rs
            else:
                message = message.rstrip(".") + "; Nelder-Mead found nothing lower"
    elapsed = time.perf_counter() - t0
    return TuningResult(gains=tuple(float(v) for v in x), fun=float(fun), nfev=nfev, nit=nit,
                        elapsed=elapsed, success=success, message=message,
                        history=problem.history(), method=method, objective=problem.kind,
                        n_rollouts=problem.rollouts, runs=runs)
