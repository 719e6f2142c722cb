"""The report's robustness study: every model-based controller of the line-up at one rate,
over sampled plants, one parameter at a time, over initial states, in the standard responses
and, for the MPC, against LQR-fc.

:func:`robustness_study` runs, for the controllers of :data:`STUDY_CONTROLLERS` that the caller
has (each rebuilt at :data:`STUDY`'s ``rate``, 100 Hz, with :class:`~analysis.robustness.sampled.AtRate`):

* the joint Monte Carlo (:func:`analysis.robustness.sampled.monte_carlo`, M, m, l, mu, b +-20 % at
  once): ``fused_samples`` plants for a controller with a compiled law (the fused kernel),
  :func:`generic_samples` for one without (the MPCs, the swing-up controllers: the generic
  harness, orders of magnitude costlier per rollout: ``benchmarks/bench_rollout.py``);
* the one-at-a-time sweeps (:func:`analysis.robustness.sampled.one_at_a_time`) of the parameters a
  spread changes (:func:`plant.sampling.sweepable_parameters`: not ``b`` on the paper's
  plant, whose ``b`` is 0), for the fused controllers;
* the regions of attraction on one grid's extent, ``grid`` points a side in the fused kernel,
  ``generic_grid`` through the harness;
* the cart step and the push (:mod:`analysis.experiments.responses`);
* MPC against LQR-fc over the initial angle and the force limit
  (:func:`analysis.experiments.head_to_head.head_to_head`).

Every generic-path result is read from and kept in the result cache
(:mod:`analysis.common.result_cache`; ``cache=False`` computes them all): a warm report reads them
back, and its pages say so.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from controllers.base import compiled_law_of
from plant.model import check_plant

from analysis.robustness.sampled import (AtRate, SamplingSettings, clopper_pearson_interval,
                                         monte_carlo, one_at_a_time)
from analysis.robustness.attraction import AttractionSettings, region_of_attraction
from analysis.experiments.head_to_head import head_to_head
from analysis.common.machine import machine
from analysis.experiments.responses import PushResponse, StepResponse, cart_step, push_response

__all__ = ["STUDY", "STUDY_CONTROLLERS", "ROA_NEIGHBOURHOOD", "RobustnessStudy",
           "robustness_study", "generic_samples", "with_codegen", "interval_note"]

#: The controllers of the study, in page order: the reference PID and every model-based
#: controller of the line-up. MPC-track is left out: from the study's starts its 3 m
#: constraint never binds on the 5 m track, so its runs are the MPC's.
STUDY_CONTROLLERS = ("PID-RMSE", "LQR", "LQR-fc", "LQG", "LQG-fc", "MPC",
                     "MPC-EKF @ 50 Hz", "SwingUp", "SwingUp-EKF")
#: The study's sizes. ``rate``: every controller's sample time (s). ``fused_samples``,
#: ``sweep_samples``: plants per controller with a compiled law (joint run, each
#: one-at-a-time sweep). ``generic_budget`` / ``generic_max`` / ``generic_min``: see
#: :func:`generic_samples`. ``grid`` / ``generic_grid``: points per side of the regions of
#: attraction; ``roa_t_final``: their runs' length (s). ``quick``: the ``--quick`` report's
#: overrides.
STUDY = MappingProxyType({
    "rate": 0.01, "spread": 0.2, "seed": 0,
    "fused_samples": 300, "sweep_samples": 100,
    "generic_budget": 400.0, "generic_max": 40, "generic_min": 4,
    "grid": 25, "generic_grid": 5, "roa_extent": ((-1.2, 1.2), (-3.0, 3.0)),
    "roa_t_final": 10.0,
    "head_to_head": ("MPC", "LQR-fc"),
    "quick": MappingProxyType({"fused_samples": 40, "sweep_samples": 20,
                               "generic_budget": 30.0, "generic_max": 6, "generic_min": 3,
                               "grid": 11, "generic_grid": 3}),
})
#: The neighbourhood of upright (rad) the regions of attraction judge convergence to: wide
#: enough that the LQR's friction limit cycle (about 0.02 rad under the paper's dead zone)
#: stays inside, so a map shows attraction rather than the 0.01 rad success tolerance.
ROA_NEIGHBOURHOOD = 0.05


def generic_samples(factory, budget: float = STUDY["generic_budget"],
                    largest: int = STUDY["generic_max"], smallest: int = STUDY["generic_min"]
                    ) -> int:
    """Plants of the joint Monte Carlo for a controller without a compiled law:
    ``budget / run_cost`` (the factory's relative cost of a run, 1 unless it says, the MPC's
    10, the MPC-EKF's 30), between ``smallest`` and ``largest``.

    Parameters
    ----------
    factory : callable
    budget : float
    largest, smallest : int
    """
    cost = float(getattr(factory, "run_cost", 1.0))
    return int(min(largest, max(smallest, round(budget / cost))))


def interval_note(n: int) -> str:
    """What ``n`` samples can say at best: the 95 % interval if all of them succeeded,
    ``"even 12 of 12 successes give a 95 % Clopper-Pearson interval of 73.5-100 %"``.

    Parameters
    ----------
    n : int
    """
    lo, _ = clopper_pearson_interval(n, n)
    return (f"even {n} of {n} successes give a 95 % Clopper-Pearson interval of "
            f"{100 * lo:.1f}-100 %")


def with_codegen(factory):
    """``factory`` with its MPC solver's functions compiled to C, where it builds an MPC that
    can (a line-up :class:`~controllers.factories.Factory` of
    :func:`~controllers.factories.lineup_mpc`) and a C compiler exists; else
    ``factory`` itself. The generated code evaluates the same expressions in the same order,
    so the runs are the interpreted solver's, faster (by a ratio that
    ``python benchmarks/bench_robustness.py --only-mpc --mpc-interpreted`` measures).

    Parameters
    ----------
    factory : callable
    """
    from controllers.factories import Factory, lineup_mpc
    from controllers.mpc.controller import MPCSettings

    if not isinstance(factory, Factory) or factory.design is not lineup_mpc:
        return factory
    settings = factory.options.get("settings") or MPCSettings()
    if settings.codegen or settings.solver == "ipopt":
        return factory
    from plant._codegen import compiler

    try:
        compiler()
    except RuntimeError:
        return factory
    return factory.with_options(settings=replace(settings, codegen=True))


@dataclass(frozen=True)
class RobustnessStudy:
    """Result of :func:`robustness_study`.

    Attributes
    ----------
    joint : MonteCarlo
        Every controller over the jointly sampled plants (each with its own count).
    sweeps : Mapping[str, MonteCarlo]
        Parameter -> its one-at-a-time sweep (the fused controllers).
    not_swept : tuple of str
        The plant parameters left out of the sweeps (nominal 0), with nothing to vary.
    roas : tuple of ROA
    steps : tuple of StepResponse
    pushes : tuple of PushResponse
    head_to_head : HeadToHead or None
    rate : float
        Every controller's sample time (s).
    fused, generic : tuple of str
        The controllers with a compiled law (the fused kernel), and those without.
    timings : Mapping[str, float]
        Wall time (s) of each part in this run (a part read from the cache costs little).
    machine : analysis.common.machine.Machine
        The machine when the study finished.
    """

    joint: object
    sweeps: Mapping
    not_swept: tuple
    roas: tuple
    steps: tuple
    pushes: tuple
    head_to_head: object
    rate: float
    fused: tuple
    generic: tuple
    timings: Mapping
    machine: object


def _responses(name, factory, plant, cache):
    def compute():
        return (cart_step(factory, plant, name=name), push_response(factory, plant, name=name))

    if not cache:
        return compute()
    from analysis.common import result_cache

    (step, push), _ = result_cache.cached(
        "responses", (factory, plant.params), compute,
        encode=lambda r: [asdict(r[0]), asdict(r[1])],
        decode=lambda v: (StepResponse(**v[0]), PushResponse(**v[1])))
    return step, push


def robustness_study(plant, factories, *, quick=False, cache=True, executor=None
                     ) -> RobustnessStudy:
    """Run the report's robustness study (see the module's description).

    Parameters
    ----------
    plant : CartPole
        The nominal plant (every controller is designed on it).
    factories : Mapping[str, callable]
        The report's line-up factories (``factory(plant, dt=...)``); the names of
        :data:`STUDY_CONTROLLERS` among them are studied.
    quick : bool
        The ``--quick`` sizes (:data:`STUDY`'s ``quick``).
    cache : bool
        Read and keep the generic-path results in the result cache.
    executor : None or executor
        As :func:`analysis.robustness.sampled.monte_carlo`'s.

    Returns
    -------
    RobustnessStudy
    """
    check_plant(plant)
    if not isinstance(factories, Mapping):
        raise TypeError("factories must be a mapping name -> factory")
    size = dict(STUDY)
    if quick:
        size.update(STUDY["quick"])
    rate = STUDY["rate"]
    chosen = {n: AtRate(with_codegen(factories[n]), rate) for n in STUDY_CONTROLLERS
              if n in factories}
    if not chosen:
        raise ValueError(f"factories holds none of the study's controllers "
                         f"{', '.join(STUDY_CONTROLLERS)}")
    fused, generic = [], []
    for n, f in chosen.items():
        (fused if compiled_law_of(f(plant)) is not None else generic).append(n)
    timings = {}
    kw = dict(sampling=SamplingSettings(spread=STUDY["spread"], seed=STUDY["seed"]),
              progress=False, executor=executor, cache=cache)

    started = time.perf_counter()
    parts = [monte_carlo({n: chosen[n]}, plant,
                         size["fused_samples"] if n in fused else generic_samples(
                             factories[n], size["generic_budget"], size["generic_max"],
                             size["generic_min"]), **kw)
             for n in chosen]
    big = max(parts, key=lambda m: m.n)
    joint = replace(big, results=MappingProxyType({k: r for m in parts
                                                   for k, r in m.results.items()}),
                    complete=all(m.complete for m in parts),
                    message="; ".join(m.message for m in parts if m.message))
    timings["joint Monte Carlo"] = time.perf_counter() - started

    started = time.perf_counter()
    from plant.sampling import PLANT_PARAMETERS, sweepable_parameters

    swept = sweepable_parameters(plant.params)
    sweeps = one_at_a_time({n: chosen[n] for n in fused}, plant, size["sweep_samples"],
                           parameters=swept, **kw) if fused else {}
    timings["one-at-a-time sweeps"] = time.perf_counter() - started

    started = time.perf_counter()
    (t_lo, t_hi), (d_lo, d_hi) = STUDY["roa_extent"]
    roas = []
    for n, f in chosen.items():
        k = size["grid"] if n in fused else size["generic_grid"]
        roas.append(region_of_attraction(
            f, plant, np.linspace(t_lo, t_hi, k), np.linspace(d_lo, d_hi, k), progress=False,
            name=n, executor=executor, cache=cache, settings=AttractionSettings(
                t_final=STUDY["roa_t_final"], tolerance=ROA_NEIGHBOURHOOD)))
    timings["regions of attraction"] = time.perf_counter() - started

    started = time.perf_counter()
    steps, pushes = [], []
    for n, f in chosen.items():
        s, p = _responses(n, f, plant, cache)
        steps.append(s)
        pushes.append(p)
    timings["standard responses"] = time.perf_counter() - started

    started = time.perf_counter()
    pair = STUDY["head_to_head"]
    h2h = None
    if all(n in factories for n in pair):
        h2h = head_to_head({n: with_codegen(factories[n]) for n in pair}, plant,
                           controller_dt=rate, executor=executor, cache=cache,
                           force_limits=(60.0, 100.0, 200.0, 300.0))
    timings["MPC vs LQR-fc"] = time.perf_counter() - started
    return RobustnessStudy(joint=joint, sweeps=MappingProxyType(sweeps),
                           not_swept=tuple(k for k in PLANT_PARAMETERS if k not in swept),
                           roas=tuple(roas), steps=tuple(steps), pushes=tuple(pushes),
                           head_to_head=h2h, rate=rate, fused=tuple(fused),
                           generic=tuple(generic), timings=MappingProxyType(timings),
                           machine=machine())
