"""Regions of attraction: success over a grid of initial ``(theta, theta_dot)``.

:func:`region_of_attraction` runs one controller from every grid point (the cart at rest at
``x0``) and judges each rollout with :func:`analysis.robustness.sweeps.is_success`; controllers with a
compiled law run in the fused kernel, the others through the generic harness in processes
(see :mod:`analysis.robustness.sweeps`).

Any :class:`plant.Mechanism` is mapped on a 2-D slice of its state named by the user
(``axes``, e.g. ``("theta1", "theta2")`` or ``("theta", "theta_dot")``): each cell starts at
the mechanism's target with those two states moved by the grid's values (deviations from the
target), the rest at the target, run by :func:`analysis.simulate` and judged by the verdict
on the mechanism's named coordinates (:mod:`analysis.robustness.mechanism_runs`: every angle
within the tolerance of its target over the last second, every position coordinate on the
track, the actuated one settled when it is a position). Its cells run in this process.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

from controllers.base import compiled_law_of
from plant.simulator import STATUS_COMPLETED
from plant.dynamics import INTEGRATORS
from plant.validation import check_choice, check_positive, check_real
from plant.model import check_plant
from plant.mechanisms.lagrangian import Mechanism

from analysis.common import executors as _ex
from analysis.simulation.harness import check_run
from analysis.robustness.sweeps import (FIELD_STATUS, FIELD_SUCCESS, SweepRows, metric_columns,
                                        run_all_cached, sweep_settings)
from analysis.evaluation.verdict import DEFAULT_TRACK
from analysis.evaluation.verdict import BALANCE_TOLERANCE, Criterion, success_mask
from analysis.robustness.mechanism_runs import MechanismExperiment, mechanism_rows

__all__ = ["ROA", "region_of_attraction", "AttractionSettings"]


@dataclass(frozen=True)
class ROA:
    """Success over a grid of initial ``(theta, theta_dot)`` (the cart at rest at ``x0``), or
    over a mechanism's slice of two named states (``axes``).

    Attributes
    ----------
    theta0 : ndarray (p,)
        Initial angles (rad), increasing (on a mechanism: the first axis's deviations from
        the target).
    theta_dot0 : ndarray (q,)
        Initial angular rates (rad/s), increasing (on a mechanism: the second axis's).
    success : ndarray of bool (p, q)
        ``success[i, j]`` for ``(theta0[i], theta_dot0[j])`` (False where missing).
    finished : ndarray of bool (p, q)
        False for cells lost with a worker.
    cell_area : ndarray (p, q)
        Area (rad^2/s) of each cell around its grid point (uniform grids: ``dtheta *
        dtheta_dot`` everywhere).
    name : str
    x0, t_final : float
    track : float
    message : str
        What is missing, or ``""``.
    tolerance : float
        The neighbourhood of upright (rad) the rod must stay in over the last second
        (:data:`analysis.evaluation.verdict.BALANCE_TOLERANCE` unless the map was asked for a wider one,
        e.g. one that a friction limit cycle does not leave).
    tail_max_abs_theta : ndarray (p, q) or None
        The last second's largest wrapped ``|theta|`` per cell (rad; NaN where missing): the
        final amplitude, to read beside the yes/no (on a mechanism: the largest deviation of
        any angle from its target).
    cached : CacheHit or None
        Where the cells came from when read from the result cache; ``None``: computed.
    axes : (str, str)
        The two states the grid spans (``("theta", "theta_dot")`` on the cart-pole).

    See Also
    --------
    region_of_attraction : makes one
    """

    theta0: np.ndarray
    theta_dot0: np.ndarray
    success: np.ndarray
    finished: np.ndarray
    cell_area: np.ndarray
    name: str
    x0: float
    t_final: float
    track: float
    message: str = ""
    tolerance: float = BALANCE_TOLERANCE
    tail_max_abs_theta: np.ndarray | None = None
    cached: object = None
    axes: tuple = ("theta", "theta_dot")

    @property
    def area(self) -> float:
        """Area of the region (rad^2/s; on a mechanism in the units of its two axes): the
        cell areas of the successful cells (a lower bound of the true area when
        :attr:`touches_edge`)."""
        return float(np.sum(self.cell_area[self.success]))

    @property
    def touches_edge(self) -> bool:
        """Whether a successful cell lies on the grid's border: the region may go on past the
        grid, so :attr:`area` is then only a lower bound of its area."""
        s = self.success
        return bool(s[0, :].any() or s[-1, :].any() or s[:, 0].any() or s[:, -1].any())

    @property
    def area_label(self) -> str:
        """The area as a page prints it: ``"area 1.23 rad^2/s"``, or ``"area >= 1.23
        rad^2/s (region reaches the grid's edge: a lower bound)"``."""
        unit = "rad^2/s" if self.axes == ("theta", "theta_dot") else \
            f"({self.axes[0]} x {self.axes[1]})"
        if self.touches_edge:
            return f"area >= {self.area:.3g} {unit} (reaches the grid's edge: a lower bound)"
        return f"area {self.area:.3g} {unit}"

    @property
    def fraction(self) -> float:
        """Share of the finished cells that succeed."""
        n = int(self.finished.sum())
        return float(self.success.sum() / n) if n else math.nan

    def contains(self, other: "ROA") -> bool:
        """Whether every successful cell of ``other`` (same grid) succeeds here too.

        Parameters
        ----------
        other : ROA
        """
        if not (np.array_equal(self.theta0, other.theta0)
                and np.array_equal(self.theta_dot0, other.theta_dot0)):
            raise ValueError("other: regions on different grids cannot be compared")
        return bool(np.all(self.success[other.success]))


def _grid(name, values) -> np.ndarray:
    try:
        g = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers") from None
    if g.size < 2:
        raise ValueError(f"{name} must hold at least 2 values (an empty or one-point grid "
                         f"has no cells); got {g.size}")
    if not np.all(np.isfinite(g)) or np.any(np.diff(g) <= 0):
        raise ValueError(f"{name} must be finite and strictly increasing")
    return g


def _cell_widths(g) -> np.ndarray:
    mid = (g[1:] + g[:-1]) / 2
    edges = np.concatenate([[g[0] - (g[1] - g[0]) / 2], mid, [g[-1] + (g[-1] - g[-2]) / 2]])
    return np.diff(edges)


@dataclass(frozen=True)
class AttractionSettings:
    """What each cell of a region-of-attraction map runs and how it is judged
    (:func:`region_of_attraction`; frozen, validated when made).

    Attributes
    ----------
    x0 : float
        Initial cart position (m); the cart starts at rest.
    t_final, dt, integrator, theta_limit
        As in :func:`analysis.simulate` (15 s at 1 ms by default; ``integrator=None``: the
        paper's scheme on the cart-pole, ``"rk4"`` on a mechanism, where ``theta_limit``
        bounds every angle's distance from its target).
    track : float
        Track half-length (m) of the success test.
    tolerance : float or None
        Judge convergence to ``|theta| < tolerance`` over the last second (rad) instead of
        the success tolerance (:data:`analysis.evaluation.verdict.BALANCE_TOLERANCE`): a
        neighbourhood that a limit cycle (the LQR's, about 0.02 rad, from the paper's
        friction dead zone) does not leave, so that the map shows attraction, not the
        tolerance.

    Examples
    --------
    >>> AttractionSettings(t_final=5.0, tolerance=0.05).track
    5.0
    """

    x0: float = 0.0
    t_final: float = 15.0
    dt: float = 1e-3
    integrator: str | None = None
    track: float = DEFAULT_TRACK
    theta_limit: float | None = None
    tolerance: float | None = None

    def __post_init__(self):
        put = object.__setattr__
        put(self, "x0", check_real("x0", self.x0))
        put(self, "t_final", check_positive("t_final", self.t_final))
        put(self, "dt", check_positive("dt", self.dt))
        if self.integrator is not None:
            check_choice("integrator", self.integrator, INTEGRATORS)
        put(self, "track", check_positive("track", self.track, allow_inf=True))
        if self.theta_limit is not None:
            put(self, "theta_limit", check_positive("theta_limit", self.theta_limit,
                                                    allow_inf=True))
        if self.tolerance is not None:
            put(self, "tolerance", check_real("tolerance", self.tolerance, low=0.0,
                                              low_open=True))


def region_of_attraction(controller_factory, plant, theta0_grid, theta_dot0_grid, *,
                         settings=None, executor=None, progress=True, name=None,
                         cache=False, axes=None) -> ROA:
    """Map success (:func:`is_success`) over initial rod angle and rate.

    Parameters
    ----------
    controller_factory : callable
        Factory ``plant -> Controller``, designed on ``plant``.
    plant : CartPole or Mechanism
        A mechanism is mapped on the slice ``axes`` (module notes).
    theta0_grid, theta_dot0_grid : array_like
        Increasing grids of initial theta (rad) and theta_dot (rad/s), 2 points or more; on
        a mechanism, of the two ``axes`` states' deviations from its target.
    settings : AttractionSettings or None
        The run of each cell and its verdict (the initial cart position, duration, step,
        scheme, track and convergence tolerance); default ``AttractionSettings()``.
    executor : None, str, concurrent.futures.Executor or dask.distributed.Client
        As in :func:`monte_carlo`.
    progress : bool
        Show a progress bar.
    name : str or None
        Label (default: the controller's repr, or its class name).
    cache : bool
        Read and keep the cells of a controller that runs through the generic harness in
        the result cache (:func:`analysis.robustness.sweeps.run_all_cached`); ``ROA.cached`` says so.
    axes : (str, str) or None
        The two states of the slice, by name: required for a mechanism (two different
        ``state_names``); the cart-pole's is ``("theta", "theta_dot")`` (``None``).

    Returns
    -------
    ROA

    See Also
    --------
    ROA : the record it returns
    monte_carlo : success over sampled plants
    """
    if not callable(controller_factory):
        raise ValueError("controller_factory must be a factory plant -> Controller")
    check_plant(plant, mechanism=True)
    th = _grid("theta0_grid", theta0_grid)
    thd = _grid("theta_dot0_grid", theta_dot0_grid)
    if settings is None:
        settings = AttractionSettings()
    elif not isinstance(settings, AttractionSettings):
        raise TypeError(f"settings must be an AttractionSettings, got "
                        f"{type(settings).__name__}")
    if isinstance(plant, Mechanism):
        return _mechanism_region(controller_factory, plant, th, thd, settings, executor,
                                 name, cache, axes)
    if axes is not None and tuple(axes) != ("theta", "theta_dot"):
        raise ValueError(f"axes: the cart-pole's map spans ('theta', 'theta_dot'), got "
                         f"{axes!r}")
    st = replace(settings, integrator=settings.integrator or "paper")
    x0 = st.x0
    tol = BALANCE_TOLERANCE if st.tolerance is None else st.tolerance
    settings = sweep_settings({"t_final": st.t_final, "dt": st.dt, "integrator": st.integrator,
                               "theta_limit": st.theta_limit, "s0": (x0, 0.0, 0.0, 0.0)},
                              st.track)
    check_run(plant, settings.s0, st.t_final, st.dt, st.integrator, st.theta_limit)
    owned = isinstance(executor, str)
    kind, executor = _ex.resolve(executor)
    try:
        return _region(controller_factory, plant, th, thd, x0, settings, kind, executor,
                       progress, name, tol, bool(cache))
    finally:
        if owned:
            executor.close()


def _check_axes(mech, axes) -> tuple:
    """The slice's two state names, checked against the mechanism's."""
    if axes is None:
        raise ValueError(f"axes: name the two states of the {mech.name} mechanism the map "
                         f"spans, e.g. {mech.state_names[2:4] or mech.state_names[:2]} (of "
                         f"{', '.join(mech.state_names)})")
    if isinstance(axes, str) or len(tuple(axes)) != 2:
        raise ValueError(f"axes must be two state names, got {axes!r}")
    a, b = (check_choice("axes", v, mech.state_names) for v in axes)
    if a == b:
        raise ValueError(f"axes must name two different states, got {axes!r}")
    return a, b


def _mechanism_region(controller_factory, mech, th, thd, st, executor, name, cache,
                      axes) -> ROA:
    """:func:`region_of_attraction` on a mechanism's slice ``axes`` (module notes)."""
    axes = _check_axes(mech, axes)
    if st.x0 != 0.0:
        raise ValueError(f"x0: the {mech.name} mechanism's cells start at its target; put a "
                         "position among the axes to move it")
    if executor is not None:
        raise ValueError(f"executor: a map of the {mech.name} mechanism runs in this process; "
                         "pass None")
    if cache:
        raise ValueError(f"cache: the result cache keeps cart-pole maps; the {mech.name} "
                         "mechanism's cells are computed each time")
    tol = BALANCE_TOLERANCE if st.tolerance is None else st.tolerance
    experiment = MechanismExperiment(t_final=st.t_final, dt=st.dt,
                                     integrator=st.integrator or "rk4", track=st.track,
                                     tolerance=tol, angle_limit=st.theta_limit)
    TH, THD = np.meshgrid(th, thd, indexing="ij")
    s0 = np.repeat(mech.target[None, :], TH.size, axis=0)
    s0[:, mech.state_index(axes[0])] += TH.ravel()
    s0[:, mech.state_index(axes[1])] += THD.ravel()
    controller = controller_factory(mech)
    label = repr(controller) if name is None else str(name)
    if label.startswith("<"):
        label = type(controller).__name__
    ok, status, metrics = mechanism_rows(controller, [mech] * TH.size, s0, experiment)
    tail = np.where(status == STATUS_COMPLETED, metrics["tail_max_abs_angle"], np.nan)
    return ROA(theta0=th, theta_dot0=thd, success=ok.reshape(TH.shape),
               finished=np.ones(TH.shape, dtype=bool),
               cell_area=np.outer(_cell_widths(th), _cell_widths(thd)), name=label, x0=0.0,
               t_final=float(st.t_final), track=st.track, tolerance=tol,
               tail_max_abs_theta=tail.reshape(TH.shape), axes=axes)


def _region(controller_factory, plant, th, thd, x0, settings, kind, executor, progress, name,
            tol=BALANCE_TOLERANCE, cache=False):
    TH, THD = np.meshgrid(th, thd, indexing="ij")
    s0 = np.column_stack([np.full(TH.size, x0), np.zeros(TH.size), TH.ravel(), THD.ravel()])
    controller = controller_factory(plant)
    law = compiled_law_of(controller)
    fused = law is not None and not settings.noisy      # the fused kernel reads the exact state
    sensing = () if not settings.noisy else \
        ((settings.run_sensor, settings.noise_seed, settings.compute_delay),)
    label = repr(controller) if name is None else str(name)
    if label.startswith("<"):                   # object.__repr__ says nothing useful
        label = type(controller).__name__

    def rows(a, b, parallel):
        return SweepRows(law=law, factory=None if fused else controller_factory,
                         nominal=plant.params, settings=settings, s0=s0[a:b], params=None,
                         sensing=sensing * (b - a) if sensing else (), parallel=parallel)

    out, finished, msg, hit = run_all_cached(
        rows, TH.size, fused, kind, executor, f"ROA {label}", progress, cache=cache,
        inputs=(controller_factory, plant.params, settings, th.tolist(), thd.tolist()))
    if msg:
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    cols = metric_columns(out)
    if tol == BALANCE_TOLERANCE:
        ok = out[:, FIELD_SUCCESS] == 1.0
    else:
        crit = Criterion(tolerance=tol, track=None if settings.track == math.inf
                         else settings.track)
        ok = success_mask(out[:, FIELD_STATUS] == STATUS_COMPLETED, cols["tail_max_abs_theta"],
                          cols["max_abs_x"], cols["end_speed"], crit)
    ok = (ok & finished).reshape(TH.shape)
    tail = np.where(finished & (out[:, FIELD_STATUS] == STATUS_COMPLETED),
                    cols["tail_max_abs_theta"], np.nan).reshape(TH.shape)
    return ROA(theta0=th, theta_dot0=thd, success=ok, finished=finished.reshape(TH.shape),
               cell_area=np.outer(_cell_widths(th), _cell_widths(thd)), name=label, x0=x0,
               t_final=float(settings.t_final), track=settings.track, message=msg,
               tolerance=tol, tail_max_abs_theta=tail, cached=hit)
