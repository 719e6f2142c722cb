"""When one controller wins and when it loses: two (or more) controllers at the same rate,
over the initial angle and over the actuator's force limit.

:func:`head_to_head` runs every controller from ``theta0`` in a grid (the nominal force
limit), and from one angle with the force limit in a grid (each controller designed on the
plant with that limit: it knows it, as the line-up's controllers know theirs), all at one
controller sample time, and records per run the verdict of :func:`analysis.evaluation.verdict.success`
and the common cost (:func:`analysis.evaluation.metrics.quadratic_cost`). The runs go through the
generic harness in processes (:mod:`analysis.common.executors`); with ``cache=True`` they are read
from and kept in the result cache (:mod:`analysis.common.result_cache`), keyed by everything they
depend on and the source of the packages that compute them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from plant import CartPole
from plant.model import check_plant
from plant.validation import check_positive

from analysis.common import executors as _ex
from analysis.simulation.harness import simulate
from analysis.evaluation.metrics import quadratic_cost
from analysis.evaluation.verdict import success, tail_max_abs_theta

__all__ = ["HeadToHead", "head_to_head", "CACHE_KIND"]

#: The result-cache kind of :func:`head_to_head`'s runs.
CACHE_KIND = "head-to-head"


@dataclass(frozen=True)
class HeadToHead:
    """Result of :func:`head_to_head`.

    Attributes
    ----------
    names : tuple of str
    theta0 : ndarray (p,)
        Initial angles of the angle sweep (rad).
    force_limits : ndarray (q,)
        Force limits of the force sweep (N).
    theta0_force : float
        The initial angle of the force sweep (rad).
    nominal_force_limit : float
        The force limit of the angle sweep (N).
    success_theta, cost_theta : Mapping[str, ndarray (p,)]
        Per controller, over ``theta0``: the verdict, the common cost (inf where the run
        stopped).
    success_force, cost_force : Mapping[str, ndarray (q,)]
        The same over ``force_limits``.
    tail_theta, tail_force : Mapping[str, ndarray]
        The last second's largest ``|theta|`` (rad), beside the verdict.
    controller_dt : float
        Every controller's sample time (s).
    t_final : float
    cached : object
        The :class:`~analysis.common.result_cache.CacheHit` the runs were read from, or ``None``.
    """

    names: tuple
    theta0: np.ndarray
    force_limits: np.ndarray
    theta0_force: float
    nominal_force_limit: float
    success_theta: Mapping
    cost_theta: Mapping
    tail_theta: Mapping
    success_force: Mapping
    cost_force: Mapping
    tail_force: Mapping
    controller_dt: float
    t_final: float
    cached: object = None

    def wins(self, a: str, b: str, sweep: str = "theta", band: float = 0.02) -> np.ndarray:
        """Per grid point: ``+1`` where ``a`` beats ``b`` (it succeeds and ``b`` fails, or both
        succeed and its cost is lower by more than ``band``), ``-1`` where ``b`` beats
        ``a``, ``0`` for a tie (both fail, or costs within ``band`` of each other).

        Parameters
        ----------
        a, b : str
            Names of :attr:`names`.
        sweep : {"theta", "force"}
        band : float
            Relative tie band of the cost (>= 0).
        """
        for n in (a, b):
            if n not in self.names:
                raise ValueError(f"{n!r} is not one of {self.names}")
        if sweep not in ("theta", "force"):
            raise ValueError(f"sweep must be 'theta' or 'force'; got {sweep!r}")
        ok = self.success_theta if sweep == "theta" else self.success_force
        cost = self.cost_theta if sweep == "theta" else self.cost_force
        sa, sb, ca, cb = ok[a], ok[b], cost[a], cost[b]
        out = np.zeros(sa.shape, int)
        out[sa & ~sb] = 1
        out[~sa & sb] = -1
        both = sa & sb
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = (cb - ca) / np.minimum(ca, cb)
        out[both & (rel > band)] = 1
        out[both & (rel < -band)] = -1
        return out


def _run(task):
    """One run: ``(success, cost, tail max |theta|)``."""
    factory, params, theta0, t_final, dt, controller_dt = task
    plant = CartPole(params)
    tr = simulate(plant, factory(plant, dt=controller_dt), (0.0, 0.0, theta0, 0.0), t_final,
                  dt, "paper", record_info=False)
    tail = tail_max_abs_theta(tr) if tr.completed else math.inf
    cost = quadratic_cost(tr) if tr.completed else math.inf
    return (bool(success(tr).ok), float(cost), float(tail))


def _grid(name, values, positive=False):
    try:
        g = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers") from None
    if g.size < 1 or not np.all(np.isfinite(g)):
        raise ValueError(f"{name} must hold at least one finite number")
    if positive and np.any(g <= 0):
        raise ValueError(f"{name} must be > 0")
    return g


def head_to_head(controllers, plant, *, theta0=(0.2, 0.4, 0.6, 0.8, 1.0),
                 force_limits=(100.0, 200.0, 300.0), theta0_force=math.pi / 4,
                 controller_dt=0.01, t_final=10.0, dt=1e-3, executor=None,
                 cache=False) -> HeadToHead:
    """Success and cost of controllers at one rate, over the initial angle and the force
    limit.

    Parameters
    ----------
    controllers : Mapping[str, callable]
        Name -> factory ``factory(plant, dt=controller_dt)`` (the line-up's factories),
        picklable.
    plant : CartPole
        The nominal plant (its force limit is the angle sweep's).
    theta0 : sequence of float
        Initial angles (rad) of the angle sweep (cart and rates at rest).
    force_limits : sequence of float
        Force limits (N, > 0) of the force sweep; each controller is designed on the plant
        with that limit.
    theta0_force : float
        Initial angle (rad) of the force sweep.
    controller_dt : float
        Every controller's sample time (s): 0.01 is 100 Hz.
    t_final, dt : float
        Duration and plant step (s).
    executor : None or executor
        As :func:`analysis.common.executors.run_chunks`.
    cache : bool
        Read and keep the runs in the result cache.

    Returns
    -------
    HeadToHead
    """
    if not isinstance(controllers, Mapping) or not controllers:
        raise ValueError("controllers must be a non-empty mapping name -> factory")
    for k, f in controllers.items():
        if not callable(f):
            raise ValueError(f"controllers[{k!r}] must be a factory plant -> Controller")
    check_plant(plant)
    th = _grid("theta0", theta0)
    fl = _grid("force_limits", force_limits, positive=True)
    theta0_force = float(_grid("theta0_force", [theta0_force])[0])
    controller_dt = check_positive("controller_dt", controller_dt)
    t_final = check_positive("t_final", t_final)
    dt = check_positive("dt", dt)
    names = tuple(controllers)
    p = plant.params
    tasks = [(controllers[n], p, float(a), t_final, dt, controller_dt) for n in names
             for a in th]
    tasks += [(controllers[n], replace(p, force_limit=float(f)), theta0_force, t_final, dt,
               controller_dt) for n in names for f in fl]

    def compute():
        results, lost = _ex.run_chunks(_run, tasks, executor)
        if lost:
            raise RuntimeError(f"head_to_head: {len(lost)} runs lost with their worker")
        return results

    hit = None
    if cache and all(" at 0x" not in repr(f) for f in controllers.values()):
        from analysis.common import result_cache

        results, hit = result_cache.cached(
            CACHE_KIND, (tuple(tasks),), compute,
            encode=lambda r: [list(x) for x in r],
            decode=lambda v: [(bool(a), float(b), float(c)) for a, b, c in v])
    else:
        results = compute()
    arr = np.array([(float(a), b, c) for a, b, c in results]).reshape(-1, 3)
    k = len(names) * th.size

    def split(rows, size, col, as_bool=False):
        out = {}
        for i, n in enumerate(names):
            v = rows[i * size:(i + 1) * size, col]
            out[n] = v.astype(bool) if as_bool else v
        return MappingProxyType(out)

    a_rows, f_rows = arr[:k], arr[k:]
    return HeadToHead(names=names, theta0=th, force_limits=fl, theta0_force=theta0_force,
                      nominal_force_limit=float(p.force_limit),
                      success_theta=split(a_rows, th.size, 0, True),
                      cost_theta=split(a_rows, th.size, 1),
                      tail_theta=split(a_rows, th.size, 2),
                      success_force=split(f_rows, fl.size, 0, True),
                      cost_force=split(f_rows, fl.size, 1),
                      tail_force=split(f_rows, fl.size, 2),
                      controller_dt=controller_dt, t_final=t_final, cached=hit)
