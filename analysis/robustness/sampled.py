"""Robustness of controllers: Monte Carlo over sampled plants, and regions of attraction.

* :func:`monte_carlo` samples plant parameters (and, where the scenario has them, the sensor
  noise and the measurement delay) around a nominal plant, designs every model-based
  controller on the *nominal* plant (the honest case: the controller does not know the
  sample), runs every sample and reports per controller the success rate with a Wilson 95 %
  interval, the distributions of the metrics, and the samples that failed. Sample ``i`` is
  drawn from ``numpy.random.default_rng([seed, i])`` alone, so :func:`rerun_sample` replays
  any one of them by itself.
* :func:`region_of_attraction` maps success over a grid of initial ``(theta, theta_dot)``
  (:mod:`analysis.robustness.attraction`).

Any :class:`plant.Mechanism` is taken too, through the plant protocol: its parameters are
sampled by name (``vary``: names of ``plant.params``; default every nonzero one but ``g``,
:func:`plant.sampling.draw_mechanism_sample`), each sample is ``plant.with_params(...)``,
each controller is designed once on the nominal mechanism, and every row is a balancing run
:func:`analysis.simulate` judged by the verdict on the mechanism's named coordinates
(:mod:`analysis.robustness.mechanism_runs`: every angle near its target, every position
coordinate on the track, the actuated one settled when it is a position). Its experiment
is a :class:`~analysis.robustness.mechanism_runs.MechanismExperiment` (``scenario=``), its
rows run in this process (no executor), its metrics are
:data:`~analysis.robustness.mechanism_runs.MECHANISM_METRICS`, and :func:`rerun_sample`
replays any row to the bit.

The experiment is a :class:`~analysis.scenarios.scenario.Scenario` (:func:`analysis.robustness.sweeps.sweep_settings`),
success is :mod:`analysis.evaluation.verdict`'s rule, the samples come from :mod:`plant.sampling`
and the chunks run through :mod:`analysis.robustness.sweeps` and :mod:`analysis.common.executors`.

Controllers that offer a compiled law (PID, LQR without integral action) run in the fused
batch kernel with one plant-parameter row per rollout (a thousand plants in one compiled call);
any other controller runs through :func:`analysis.simulate`, row by row, in processes. Sensor
noise and delay and a sensor other than the exact full state (encoders: quantisation, partial
outputs) run in the fused kernel too, drawn and applied as the harness does (the same rows
to the bit); a computation delay or a disturbance exists only in the generic harness, so a
scenario with one sends every controller there. A controller that reads more than the
scenario's sensor measures is refused before any rollout. Every sweep takes ``executor=``
(see :mod:`analysis.common.executors`); the result does not depend on it.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from controllers.base import compiled_law_of
from plant import CartPole, Mechanism, PlantParams
from plant.sensors import noise_sensor
from plant.simulator import STATUS_COMPLETED, Loop
from plant.validation import check_int, check_real
from plant.model import check_plant

from analysis.common import executors as _ex
from analysis.simulation.harness import check_reads, check_run, simulate
from plant.sampling import (SAMPLED, check_mechanism_vary, check_spread, check_vary,
                            draw_mechanism_sample, draw_sample, sweepable_parameters)
from analysis.scenarios.scenario import Scenario
from analysis.robustness.sweeps import (FIELD_STATUS, FIELD_SUCCESS, METRICS, SweepRows,
                                        check_controllers, metric_columns, run_all_cached,
                                        sweep_settings)
from analysis.evaluation.verdict import DEFAULT_TRACK
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.coordinates import coordinates_of
from analysis.evaluation.verdict import Criterion, criterion_on, failure_masks
from analysis.robustness.mechanism_runs import (mechanism_experiment, mechanism_rows,
                                                mechanism_run)

__all__ = ["monte_carlo", "rerun_sample", "SamplingSettings", "MonteCarlo",
           "ControllerRobustness", "wilson_interval",
           "clopper_pearson_interval", "INTERVAL", "AtRate", "one_at_a_time"]

_Z95 = 1.959963984540054
#: The confidence interval every success rate of the robustness study carries.
INTERVAL = "Wilson score 95 % interval"


def wilson_interval(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default).

    Parameters
    ----------
    successes : int
    n : int
        Trials (``(0, 1)`` when there are none).
    z : float
        Normal quantile of the confidence level.
    """
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # at 0 or n successes the bound is exactly 0 or 1 (rounding would leave 1 - 1e-16)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def clopper_pearson_interval(successes: int, n: int, level: float = 0.95
                             ) -> tuple[float, float]:
    """Clopper-Pearson ("exact") interval of a binomial proportion: the quantiles of the
    beta distributions, conservative (its coverage is at least ``level``).

    Parameters
    ----------
    successes : int
        0 <= successes <= n.
    n : int
        Trials (``(0, 1)`` when there are none).
    level : float
        Confidence level, in (0, 1).

    Notes
    -----
    At ``successes = n`` the lower bound is ``(alpha / 2) ** (1 / n)``, at 0 the upper bound
    is ``1 - (alpha / 2) ** (1 / n)``, ``alpha = 1 - level``.
    """
    from scipy.stats import beta

    n = check_int("n", n, low=0)
    successes = check_int("successes", successes, low=0)
    if successes > n:
        raise ValueError(f"successes must be <= n = {n}; got {successes}")
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1); got {level}")
    if n == 0:
        return (0.0, 1.0)
    a = 1.0 - level
    lo = 0.0 if successes == 0 else float(beta.ppf(a / 2, successes, n - successes + 1))
    hi = 1.0 if successes == n else float(beta.ppf(1 - a / 2, successes + 1, n - successes))
    return (lo, hi)


@dataclass(frozen=True)
class AtRate:
    """A factory ``plant -> Controller`` at a fixed controller sample time: ``factory(plant,
    dt=dt)`` (picklable, so it runs in worker processes; its ``repr`` names both).

    Attributes
    ----------
    factory : callable
        A line-up factory that takes ``dt=``.
    dt : float
        The controller's sample time (s), e.g. 0.01 for 100 Hz.
    """

    factory: object
    dt: float

    def __post_init__(self):
        if not callable(self.factory):
            raise TypeError("factory must be a factory plant -> Controller")
        check_real("dt", self.dt, low=0.0, low_open=True)

    def __call__(self, plant):
        """The controller designed on ``plant`` at :attr:`dt`.

        Parameters
        ----------
        plant : CartPole
        """
        return self.factory(plant, dt=self.dt)


# --------------------------------------------------------------------------------------------
# Monte Carlo
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerRobustness:
    """One controller's results over the samples of a Monte Carlo run.

    Attributes
    ----------
    name : str
    success : ndarray of bool (n,)
        Per sample (False where missing).
    finished : ndarray of bool (n,)
        False for samples lost with a worker.
    status : ndarray (n,)
        Rollout status (see :data:`plant.simulator.STATUS_MESSAGES`), NaN where missing.
    metrics : Mapping[str, ndarray]
        Per sample, each of :data:`METRICS` (NaN where missing); on a mechanism each of
        :data:`~analysis.robustness.mechanism_runs.MECHANISM_METRICS`.
    fused : bool
        Whether the fused compiled kernel ran it (else the generic harness).
    wall_time : float
        Wall-clock seconds of this controller's part of the run: its design on the nominal
        plant in this process, then every sample's rollout (NaN when not measured). The only
        field that depends on the machine and the executor.
    workers : int
        Tasks that could run at once (processes, or a Dask cluster's threads); 1 for the
        fused kernel in this process (which spreads over the cores itself).
    cached : CacheHit or None
        Where the rows came from when they were read from the result cache
        (``monte_carlo(cache=True)``); ``None``: computed in this run.
    coordinates : Coordinates or None
        The mechanism's named coordinates its rows were judged on
        (:func:`analysis.evaluation.coordinates.coordinates_of`); ``None`` on the cart-pole.
    """

    name: str
    success: np.ndarray
    finished: np.ndarray
    status: np.ndarray
    metrics: Mapping[str, np.ndarray]
    fused: bool
    wall_time: float = math.nan
    workers: int = 1
    cached: object = None
    coordinates: object = None

    @property
    def seconds_per_sample(self) -> float:
        """Wall-clock seconds per finished sample (``wall_time / n``)."""
        return self.wall_time / self.n if self.n else math.nan

    @property
    def _on_mechanism(self) -> bool:
        return self.coordinates is not None

    def _metric(self, metric) -> str:
        """``metric`` checked against the recorded metrics (``None``: the balance one)."""
        names = tuple(self.metrics)
        if metric is None:
            return "tail_max_abs_angle" if self._on_mechanism else "tail_max_abs_theta"
        if metric not in names:
            raise ValueError(f"metric must be one of {names}; got {metric!r}")
        return metric

    def worst(self, k: int = 3, metric: str | None = None) -> tuple[int, ...]:
        """Indices of the ``k`` finished samples that did worst: the failed ones first, then
        by ``metric``, largest first (ties by index).

        Parameters
        ----------
        k : int
            How many (>= 0).
        metric : str or None
            One of the recorded metrics (:data:`METRICS`; larger is worse); ``None``: the
            closing second's largest angle (``tail_max_abs_theta``, or on a mechanism
            ``tail_max_abs_angle``).
        """
        k = check_int("k", k, low=0)
        metric = self._metric(metric)
        idx = np.nonzero(self.finished)[0]
        vals = np.nan_to_num(self.metrics[metric][idx], nan=math.inf)
        order = np.lexsort((idx, -vals, self.success[idx]))
        return tuple(int(i) for i in idx[order][:k])

    @property
    def n(self) -> int:
        """Finished samples."""
        return int(self.finished.sum())

    @property
    def successes(self) -> int:
        """Successful samples."""
        return int(self.success.sum())

    @property
    def rate(self) -> float:
        """Success rate over the finished samples."""
        return self.successes / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """Wilson 95 % interval of the success rate."""
        return wilson_interval(self.successes, self.n)

    @property
    def failed(self) -> tuple[int, ...]:
        """Indices of finished samples that failed (rerun with :func:`rerun_sample`)."""
        return tuple(int(i) for i in np.nonzero(self.finished & ~self.success)[0])

    @property
    def missing(self) -> tuple[int, ...]:
        """Indices of samples lost with a worker."""
        return tuple(int(i) for i in np.nonzero(~self.finished)[0])

    def failure_reasons(self, track: float = DEFAULT_TRACK) -> dict[str, int]:
        """How many finished samples fail each part of :func:`is_success` (a sample may fail
        several): ``"diverged"``, ``"off track"`` (``|x| > track``), ``"not balanced"``,
        ``"not settled"``
        (:func:`analysis.evaluation.verdict.failure_masks`).

        Parameters
        ----------
        track : float
            The run's track half-length (``MonteCarlo.settings.track``).
        """
        f = self.finished
        criterion = Criterion(track=None if track == math.inf else track)
        if self._on_mechanism:      # the same rule on the mechanism's coordinates
            masks = failure_masks(self.status == STATUS_COMPLETED,
                                  self.metrics["tail_max_abs_angle"],
                                  self.metrics["max_abs_position"], self.metrics["end_speed"],
                                  criterion_on(criterion, self.coordinates))
            return {k: int(np.sum(f & masks[k])) for k in ("diverged", "off track",
                                                           "not balanced", "not settled")}
        masks = failure_masks(self.status == STATUS_COMPLETED,
                              self.metrics["tail_max_abs_theta"], self.metrics["max_abs_x"],
                              self.metrics["end_speed"], criterion)
        return {k: int(np.sum(f & masks[k])) for k in ("diverged", "off track",
                                                       "not balanced", "not settled")}

    def median(self, metric: str) -> float:
        """Median of a metric over the finished samples (a failed rollout's ``inf`` counts).

        Parameters
        ----------
        metric : str
            One of the recorded metrics (:data:`METRICS`).
        """
        metric = self._metric(metric)
        vals = self.metrics[metric][self.finished]
        return float(np.median(vals)) if vals.size else math.nan


@dataclass(frozen=True)
class MonteCarlo:
    """Result of :func:`monte_carlo`.

    Attributes
    ----------
    results : Mapping[str, ControllerRobustness]
        Per controller, in the order given.
    samples : tuple of Sample
        The sampled plants (sample ``i`` is ``draw_sample(nominal, seed, i, ...)``, on a
        mechanism ``draw_mechanism_sample``).
    nominal : PlantParams or MechanismParams
        The plant the controllers were designed on.
    n, seed : int
    spread : float
    distribution : str
    settings : Scenario or MechanismExperiment
    complete : bool
        False when chunks were lost with a worker (see ``message``).
    message : str
        What is missing, or ``""``.
    vary : tuple of str or None
        The quantities sampled (a one-at-a-time sweep: one name); ``None``: all of
        :data:`SAMPLED` (the joint Monte Carlo). On a mechanism, the names of the
        parameters sampled.

    See Also
    --------
    monte_carlo : makes one
    """

    results: Mapping[str, ControllerRobustness]
    samples: tuple
    nominal: PlantParams
    n: int
    seed: int
    spread: float
    distribution: str
    settings: Scenario
    complete: bool = True
    message: str = ""
    vary: tuple | None = None

    def factors(self) -> np.ndarray:
        """The sampled factors, shape (n, len(SAMPLED)), columns as :data:`SAMPLED` (on a
        mechanism: one column per parameter, in its order)."""
        names = tuple(self.samples[0].factors) if self.samples else SAMPLED
        return np.array([[s.factors[k] for k in names] for s in self.samples])


@dataclass(frozen=True)
class SamplingSettings:
    """How the plants of a Monte Carlo are drawn around the nominal one, validated once.

    Attributes
    ----------
    spread : float
        Relative spread (>= 0; < 1 for the uniform distribution) of M, m, l, mu, b (and of
        the scenario's noise std and delay where nonzero): see
        :func:`plant.sampling.draw_sample`.
    seed : int
        Sample ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` alone (>= 0).
    distribution : {"uniform", "normal"}
        ``"uniform"`` on ``1 +/- spread``, or ``"normal"`` with standard deviation ``spread``
        truncated to physical values.
    """

    spread: float = 0.2
    seed: int = 0
    distribution: str = "uniform"

    def __post_init__(self):
        spread, distribution = check_spread(self.spread, self.distribution)
        object.__setattr__(self, "spread", spread)
        object.__setattr__(self, "distribution", distribution)
        object.__setattr__(self, "seed", check_int("seed", self.seed, low=0))


def _sampling(sampling) -> SamplingSettings:
    """``sampling`` as a :class:`SamplingSettings` (``None``: the defaults), or a
    ``TypeError``."""
    if sampling is None:
        return SamplingSettings()
    if not isinstance(sampling, SamplingSettings):
        raise TypeError("sampling must be an analysis.robustness.sampled.SamplingSettings or "
                        f"None, got {type(sampling).__name__}")
    return sampling


def _check_common(plant):
    check_plant(plant)


def _study(plant, sampling, scenario, track, vary=None):
    """The validated sampling set-up shared by :func:`monte_carlo` and :func:`rerun_sample`:
    ``(seed, spread, distribution, settings, nominal parameters, vary)``."""
    sampling = _sampling(sampling)
    seed, spread, distribution = sampling.seed, sampling.spread, sampling.distribution
    settings = sweep_settings(scenario, track)
    nominal = replace(plant.params, **settings.params) if settings.params else plant.params
    if vary is not None:
        vary = check_vary(vary)
        flat = [k for k in vary if k in ("M", "m", "l", "mu", "b") and getattr(nominal, k) == 0.0]
        if flat:
            raise ValueError(f"vary: {', '.join(flat)} is 0 on the nominal plant, and a "
                             f"relative spread leaves it 0 (no experiment); vary one of "
                             f"{', '.join(sweepable_parameters(nominal))}")
    return seed, spread, distribution, settings, nominal, vary


#: Most sampled plants of one :func:`monte_carlo` (each a rollout per controller).
MAX_SAMPLES = 1_000_000


def monte_carlo(controllers, plant, n, *, sampling=None, scenario=None, track=None,
                executor=None, progress=True, vary=None, cache=False) -> MonteCarlo:
    """Success rates and metric distributions of controllers over sampled plants.

    Parameters
    ----------
    controllers : Mapping[str, callable] or None
        Name -> factory ``plant -> Controller``; each is called once, on the nominal plant
        (the controllers do not know the sample). ``None``:
        :func:`analysis.experiments.lineup.study_controllers`.
        Factories that run in worker processes (controllers without a compiled law) are
        shipped by :mod:`analysis.common.executors` (with cloudpickle where the standard pickle
        cannot: a lambda, a class defined in a function).
    plant : CartPole or Mechanism
        The nominal plant (a mechanism: see the module notes).
    n : int
        Samples (>= 1). At most :data:`MAX_SAMPLES`.
    sampling : SamplingSettings or None
        Spread, seed and distribution of the samples (``None``: uniform, 20 %, seed 0).
    scenario : None, Mapping or object
        The experiment (see :func:`sweep_settings`); default the paper's, 15 s from pi/4.
        On a mechanism a :class:`~analysis.robustness.mechanism_runs.MechanismExperiment`
        or a mapping of its fields (default: 10 s from every angle 0.05 rad off target).
    track : float or None
        Track half-length (m) of the success test (default: the scenario's, else
        :data:`DEFAULT_TRACK`).
    executor : None, str, concurrent.futures.Executor or dask.distributed.Client
        ``None``: fused controllers in this process (the kernel uses the cores), the others
        in a local process pool; a string is a Dask scheduler address.
    progress : bool
        Show a progress bar per controller.
    vary : None or sequence of str
        ``None``: sample every quantity (the joint Monte Carlo). Else only these (names of
        :data:`SAMPLED`), the others at their nominal values: ``vary=("m",)`` is the
        one-at-a-time sweep of the pendulum mass (:func:`one_at_a_time`). A plant parameter
        whose nominal is 0 (the paper's ``b``) is refused: a relative spread leaves it 0.
        On a mechanism: names of its parameters (default every nonzero one but ``g``).
    cache : bool
        Read and keep the rows of the controllers that run through the generic harness in
        the result cache (:func:`analysis.robustness.sweeps.run_all_cached`); a controller whose rows
        were read says so in ``ControllerRobustness.cached``.

    Raises
    ------
    ValueError
        For a bad argument, or a controller that reads outputs the scenario's sensor does
        not measure (:func:`analysis.simulation.harness.check_reads`), before any rollout.

    Returns
    -------
    MonteCarlo

    See Also
    --------
    MonteCarlo : the record it returns
    region_of_attraction : the initial states a controller recovers from
    """
    if isinstance(plant, Mechanism):
        return _mechanism_monte_carlo(controllers, plant, n, sampling, scenario, track,
                                      executor, vary, cache)
    controllers = check_controllers(controllers)
    _check_common(plant)
    n = check_int("n", n, 1, MAX_SAMPLES)
    seed, spread, distribution, settings, nominal, vary = _study(
        plant, sampling, scenario, track, vary)
    check_run(CartPole(nominal), settings.s0, settings.t_final, settings.dt,
              settings.integrator, settings.theta_limit)
    owned = isinstance(executor, str)
    kind, executor = _ex.resolve(executor)
    try:
        return _monte_carlo(controllers, nominal, n, seed, spread, distribution, settings,
                            kind, executor, progress, vary, bool(cache))
    finally:
        if owned:
            executor.close()


def _monte_carlo(controllers, nominal, n, seed, spread, distribution, settings, kind,
                 executor, progress, vary=None, cache=False):
    samples = tuple(draw_sample(nominal, seed, i, spread=spread, distribution=distribution,
                                noise_std=settings.noise_std, delay=settings.delay, vary=vary)
                    for i in range(n))
    s0 = np.array(settings.s0, dtype=float)[None, :]
    results = {}
    messages = []
    for name, factory in controllers.items():
        started = time.perf_counter()
        ctrl = factory(CartPole(nominal))
        if settings.sensor is not None:
            try:
                check_reads(ctrl, settings.sensor)
            except ValueError as exc:
                raise ValueError(f"controllers[{name!r}]: {exc}") from None
        law = compiled_law_of(ctrl)
        # the fused kernel has the measurement stage (noise, delay, a sensor) too; only a
        # computation delay or disturbances need the generic harness
        fused = law is not None and not settings.needs_harness

        def rows(a, b, parallel, law=law, fused=fused, factory=factory):
            part = samples[a:b]
            noise = () if not settings.noisy else tuple(
                (_sample_sensor(s, settings), s.noise_seed, settings.compute_delay)
                for s in part)
            return SweepRows(law=law if fused else None, factory=None if fused else factory,
                             nominal=nominal, settings=settings,
                             s0=np.repeat(s0, b - a, axis=0),
                             params=tuple(s.params for s in part), sensing=noise,
                             parallel=parallel)

        out, finished, msg, hit = run_all_cached(
            rows, n, fused, kind, executor, name, progress, cache=cache,
            inputs=(factory, nominal, settings, seed, spread, distribution, vary))
        if msg:
            messages.append(msg)
        results[name] = ControllerRobustness(
            name=name, success=(out[:, FIELD_SUCCESS] == 1.0) & finished, finished=finished,
            status=out[:, FIELD_STATUS], fused=fused,
            metrics=MappingProxyType(metric_columns(out)),
            wall_time=time.perf_counter() - started, cached=hit,
            workers=1 if fused and kind == "local" else _ex.n_workers(kind, executor))
    message = "; ".join(messages)
    if message:
        warnings.warn(message, RuntimeWarning, stacklevel=3)
    return MonteCarlo(results=MappingProxyType(results), samples=samples, nominal=nominal, n=n,
                      seed=seed, spread=spread, distribution=distribution, settings=settings,
                      complete=not messages, message=message, vary=vary)


def _mechanism_monte_carlo(controllers, mech, n, sampling, scenario, track, executor, vary,
                           cache) -> MonteCarlo:
    """:func:`monte_carlo` on a mechanism (module notes): every option checked first."""
    if controllers is None:
        raise ValueError(f"controllers: the robustness line-up is the cart-pole's; give the "
                         f"factories for the {mech.name} mechanism")
    controllers = check_controllers(controllers)
    n = check_int("n", n, 1, MAX_SAMPLES)
    if executor is not None:
        raise ValueError(f"executor: a Monte Carlo on the {mech.name} mechanism runs in this "
                         "process (its rows are not shipped to workers); pass None")
    if cache:
        raise ValueError(f"cache: the result cache keeps cart-pole sweeps; the {mech.name} "
                         "mechanism's rows are computed each time")
    sampling = _sampling(sampling)
    experiment = _mechanism_experiment(scenario, track)
    vary = check_mechanism_vary(mech, vary)
    s0 = experiment.initial_state(mech)
    samples = tuple(draw_mechanism_sample(mech, sampling.seed, i, spread=sampling.spread,
                                          distribution=sampling.distribution, vary=vary)
                    for i in range(n))
    plants = [mech.with_params(**s.params) for s in samples]
    s0s = np.repeat(s0[None, :], n, axis=0)
    results = {}
    for name, factory in controllers.items():
        started = time.perf_counter()
        success, status, metrics = mechanism_rows(factory(mech), plants, s0s, experiment)
        results[name] = ControllerRobustness(
            name=name, success=success, finished=np.ones(n, dtype=bool), status=status,
            metrics=MappingProxyType(dict(metrics)), fused=False,
            wall_time=time.perf_counter() - started, workers=1,
            coordinates=coordinates_of(mech))
    return MonteCarlo(results=MappingProxyType(results), samples=samples, nominal=mech.params,
                      n=n, seed=sampling.seed, spread=sampling.spread,
                      distribution=sampling.distribution, settings=experiment, vary=vary)


def rerun_sample(controller_factory, plant, index, *, sampling=None, scenario=None, track=None,
                 vary=None) -> Trajectory:
    """Replay one Monte Carlo sample by itself through :func:`analysis.simulate`.

    Parameters
    ----------
    controller_factory : callable
        Factory ``plant -> Controller`` (designed on the nominal plant, as in the run).
    plant : CartPole or Mechanism
        The nominal plant of the run.
    index : int
        The sample's index (>= 0).
    sampling, scenario, track, vary
        As given to :func:`monte_carlo` (``sampling`` carries the run's seed).

    Returns
    -------
    Trajectory
        Judge it with :func:`is_success` (``track`` as in the run); on a mechanism, the
        row's own run (:func:`analysis.robustness.mechanism_runs.mechanism_run`), judged with
        :func:`analysis.evaluation.verdict.success` on ``coordinates_of(plant)`` and the
        experiment's ``criterion``.
    """
    if isinstance(plant, Mechanism):
        return _mechanism_rerun(controller_factory, plant, index, sampling, scenario, track,
                                vary)
    _check_common(plant)
    index = check_int("index", index, low=0)
    seed, spread, distribution, st, nominal, vary = _study(plant, sampling, scenario, track,
                                                           vary)
    s = draw_sample(nominal, seed, index, spread=spread, distribution=distribution,
                    noise_std=st.noise_std, delay=st.delay, vary=vary)
    controller = controller_factory(CartPole(nominal))
    return simulate(CartPole(s.params), controller, st.s0, st.t_final, st.dt, st.integrator,
                    sensor=_sample_sensor(s, st), seed=s.noise_seed,
                    loop=Loop(compute_delay=st.compute_delay, theta_limit=st.theta_limit),
                    record_info=False)


def _mechanism_experiment(scenario, track):
    """The experiment of a sweep on a mechanism, ``track`` overriding the scenario's."""
    experiment = mechanism_experiment(scenario)
    return experiment if track is None else replace(experiment, track=track)


def _mechanism_rerun(controller_factory, mech, index, sampling, scenario, track, vary):
    """:func:`rerun_sample` on a mechanism: the sample drawn and run as its row was."""
    if not callable(controller_factory):
        raise TypeError("controller_factory must be a factory plant -> Controller")
    index = check_int("index", index, low=0)
    sampling = _sampling(sampling)
    experiment = _mechanism_experiment(scenario, track)
    vary = check_mechanism_vary(mech, vary)
    s0 = experiment.initial_state(mech)
    sample = draw_mechanism_sample(mech, sampling.seed, index, spread=sampling.spread,
                                   distribution=sampling.distribution, vary=vary)
    return mechanism_run(controller_factory(mech), mech.with_params(**sample.params), s0,
                         experiment)


def _sample_sensor(sample, settings):
    """The sensor of a sample's rollout: the scenario's sensor, or the full state with the
    sample's own (scaled) noise and delay (a scenario with a sensor has neither)."""
    if settings.sensor is not None:
        return settings.sensor
    return noise_sensor(sample.noise_std, sample.delay)


def one_at_a_time(controllers, plant, n, *, parameters=None, sampling=None, scenario=None,
                  track=None, executor=None, progress=False, cache=False) -> dict:
    """One Monte Carlo per plant parameter, that parameter alone sampled (the others
    nominal): which parameter a controller is sensitive to, beside the joint run.

    Parameters
    ----------
    controllers : Mapping[str, callable] or None
        As :func:`monte_carlo`'s.
    plant : CartPole or Mechanism
        The nominal plant (a mechanism's parameters by name, as :func:`monte_carlo`'s).
    n : int or Mapping[str, int]
        Samples per parameter (>= 1); a mapping gives each controller its own count (a
        controller of the generic path costs a thousand times a fused one's rollout).
    parameters : None or sequence of str
        The parameters to vary, one at a time; default
        :func:`plant.sampling.sweepable_parameters` of the nominal plant (a parameter
        whose nominal is 0, the paper's ``b``, is not offered; naming one is a
        ``ValueError``). On a mechanism: names of its parameters (default every nonzero one
        but ``g``).
    sampling, scenario, track, executor, progress, cache
        As :func:`monte_carlo`'s; sample ``i`` of the sweep of ``"M"`` has the ``M`` of
        sample ``i`` of the joint run with the same seed.

    Returns
    -------
    dict
        ``parameter -> MonteCarlo`` (``vary == (parameter,)``), in the order of
        ``parameters``; with a mapping ``n``, each result holds every controller, each with
        its own number of finished samples (``MonteCarlo.n`` is then the largest).
    """
    if isinstance(plant, Mechanism):
        if controllers is None:
            raise ValueError(f"controllers: the robustness line-up is the cart-pole's; give "
                             f"the factories for the {plant.name} mechanism")
        controllers = check_controllers(controllers)
        params = check_mechanism_vary(plant, parameters)
    else:
        controllers = check_controllers(controllers)
        _check_common(plant)
        settings = sweep_settings(scenario, track)
        nominal = replace(plant.params, **settings.params) if settings.params else \
            plant.params
        params = sweepable_parameters(nominal) if parameters is None else \
            check_vary(parameters)
    if isinstance(n, Mapping):
        counts = {k: check_int(f"n[{k!r}]", n.get(k, 0), low=1) for k in controllers}
    else:
        counts = dict.fromkeys(controllers, check_int("n", n, low=1))
    out = {}
    kw = dict(sampling=_sampling(sampling), scenario=scenario, track=track,
              executor=executor, progress=progress, cache=cache)
    for p in params:
        parts = [monte_carlo({k: f}, plant, counts[k], vary=(p,), **kw)
                 for k, f in controllers.items()]
        big = max(parts, key=lambda m: m.n)
        out[p] = replace(big, results=MappingProxyType(
            {k: r for m in parts for k, r in m.results.items()}),
            complete=all(m.complete for m in parts),
            message="; ".join(m.message for m in parts if m.message))
    return out
