"""Robustness of controllers: Monte Carlo over sampled plants, and regions of attraction.

* :func:`monte_carlo` samples plant parameters (and, where the scenario has them, the sensor
  noise and the measurement delay) around a nominal plant, designs every model-based
  controller on the *nominal* plant (the honest case: the controller does not know the
  sample), runs every sample and reports per controller the success rate with a Wilson 95 %
  interval, the distributions of the metrics, and the samples that failed. Sample ``i`` is
  drawn from ``numpy.random.default_rng([seed, i])`` alone, so :func:`rerun_sample` replays
  any one of them by itself.
* :func:`region_of_attraction` maps success over a grid of initial ``(theta, theta_dot)``.

Controllers that offer a compiled law (PID, LQR without integral action) run in the fused
batch kernel with one plant-parameter row per rollout (a thousand plants in one compiled call);
any other controller runs through :func:`analysis.simulate`, row by row, in processes. Sensor
noise and delay exist only in the generic harness, so a scenario with either sends every
controller there. Every sweep takes ``executor=`` (see :mod:`analysis.executors`); the result
does not depend on it.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from functools import partial
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from controllers.base import compiled_law_of
from controllers.lqr import LQR
from controllers.pid import PAPER_GAIN_SETS, PID, wrap_angle
from plant import CartPole, PlantParams
from plant.validation import check_choice, check_int, check_real, check_state

from . import executors as _ex
from .batch import (
    ST_SUM_U2,
    BatchResult,
    _stats_of,
    balance_window_start,
    rollout_batch,
)
from .compare import BALANCE_TOLERANCE, success
from .harness import check_run, simulate
from .trajectory import Trajectory

#: Half-length (m) of the track the cart must stay on (``|x| <= track`` throughout).
TRACK_HALF_LENGTH = 5.0
#: The sampled quantities, in the order they are drawn from each sample's generator.
SAMPLED = ("M", "m", "l", "mu", "b", "noise_std", "delay")
_MUST_BE_POSITIVE = {"M", "m", "l"}
DISTRIBUTIONS = ("uniform", "normal")
#: Metrics kept per rollout (``inf`` RMSE/MAE and settling time for a rollout that stopped).
METRICS = ("rmse", "mae", "max_abs_x", "peak_force", "settling_time", "control_energy",
           "tail_max_abs_theta")
_Z95 = 1.959963984540054


# --------------------------------------------------------------------------------------------
# success, and its confidence interval
# --------------------------------------------------------------------------------------------
def is_success(result, *, track=TRACK_HALF_LENGTH, tol=BALANCE_TOLERANCE):
    """Whether a balancing rollout succeeded.

    Success means all three of: the rollout ran to the end without diverging (finite state
    and command, no theta limit hit); it is balanced, the wrapped ``|theta|`` below ``tol``
    over the last :data:`analysis.batch.BALANCE_WINDOW` (1 s) of states; and the cart stayed
    on the track, ``|x| <= track`` throughout (``s0`` included). This is the comparison's
    definition (kept here until both use one function).

    Parameters
    ----------
    result : Trajectory or BatchResult
        One rollout (returns a bool) or a batch (returns a bool array).
    track : float
        Half-length of the track (m); ``inf`` for none.
    tol : float
        Balance tolerance (rad).
    """
    if isinstance(result, BatchResult):
        return result.success & (result.tail_max_abs_theta < tol) & (result.max_abs_x <= track)
    if not isinstance(result, Trajectory):
        raise TypeError(f"result must be a Trajectory or a BatchResult, got "
                        f"{type(result).__name__}")
    if tol == BALANCE_TOLERANCE:                    # the comparison's test, one definition
        return success(result, None if track == math.inf else track).ok
    tail = max((abs(wrap_angle(a)) for a in result.s[balance_window_start(result.n_steps,
                                                                          result.dt):, 2]),
               default=0.0)
    return bool(result.success and tail < tol and np.max(np.abs(result.s[:, 0])) <= track)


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


# --------------------------------------------------------------------------------------------
# the controller sets
# --------------------------------------------------------------------------------------------
def paper_pid(gain_set: str, plant) -> PID:
    """The paper's PID with one of its gain sets (:data:`controllers.pid.PAPER_GAIN_SETS`).

    Parameters
    ----------
    gain_set : str
        ``"RMSE"``, ``"MAE"``, ...
    plant : CartPole
        Unused (the gains are the paper's); a factory's signature.
    """
    return PID(*PAPER_GAIN_SETS[gain_set])


def default_controllers() -> dict[str, Callable]:
    """Name -> factory ``plant -> Controller`` of the robustness study (picklable, so they
    also run in worker processes): the paper's RMSE and MAE PIDs, the default LQR and the
    LQR with integral action on the cart position."""
    return {"PID (paper RMSE)": partial(paper_pid, "RMSE"),
            "PID (paper MAE)": partial(paper_pid, "MAE"),
            "LQR": LQR,
            "LQR + integral": partial(LQR, integral_action=True)}


# --------------------------------------------------------------------------------------------
# the operating condition of a sweep
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSettings:
    """The experiment every sample or grid cell repeats.

    Attributes
    ----------
    s0 : tuple of 4 floats
        Initial state (Monte Carlo; the region of attraction varies theta and theta_dot).
    t_final, dt : float
        Duration and plant step (s).
    integrator : str
        As in :func:`analysis.simulate`.
    noise_std : float or tuple of 4 floats
        Nominal sensor-noise standard deviation (sampled with the plant when > 0).
    delay : float
        Nominal measurement delay (s) (sampled when > 0).
    theta_limit : float or None
        Stop a rollout once ``|theta|`` exceeds it (a failure).
    track : float
        Track half-length (m) of the success test.
    params : Mapping[str, float]
        Plant parameters replaced before sampling (a scenario's overrides).
    """

    s0: tuple = (0.0, 0.0, math.pi / 4, 0.0)
    t_final: float = 15.0
    dt: float = 1e-3
    integrator: str = "paper"
    noise_std: float | tuple = 0.0
    delay: float = 0.0
    theta_limit: float | None = None
    track: float = TRACK_HALF_LENGTH
    params: Mapping[str, float] = field(default_factory=dict)

    @property
    def noisy(self) -> bool:
        """Whether the rollouts need the generic harness (noise or delay)."""
        return bool(np.any(np.asarray(self.noise_std) > 0)) or self.delay > 0


def sweep_settings(scenario=None, track=None) -> SweepSettings:
    """The :class:`SweepSettings` a scenario describes.

    Parameters
    ----------
    scenario : None, SweepSettings, Mapping or object
        ``None``: the paper's experiment (``s0 = (0, 0, pi/4, 0)``, 15 s at 1 ms). A mapping
        or an object (e.g. :class:`analysis.scenarios.Scenario`) may give any of ``s0``,
        ``t_final``, ``dt``, ``integrator``, ``noise_std``, ``delay``, ``theta_limit``,
        ``track`` and ``params`` (plant overrides); missing or ``None`` entries keep the
        defaults.
    track : float or None
        Overrides the scenario's track half-length.
    """
    if scenario is None or isinstance(scenario, SweepSettings):
        out = scenario or SweepSettings()
    else:
        get = scenario.get if isinstance(scenario, Mapping) else \
            (lambda k, d=None: getattr(scenario, k, d))
        names = [f for f in SweepSettings.__dataclass_fields__]
        unknown = set(scenario) - set(names) - {"name"} if isinstance(scenario, Mapping) else ()
        if unknown:
            raise ValueError(f"scenario: unknown entries {sorted(unknown)}; allowed {names}")
        out = SweepSettings(**{k: get(k) for k in names if get(k) is not None})
    if track is not None:
        out = replace(out, track=track)
    s0 = tuple(check_state("scenario s0", out.s0))
    noise = np.asarray(out.noise_std, dtype=float)
    if noise.shape not in ((), (4,)) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
        raise ValueError("scenario noise_std must be a finite non-negative scalar or 4 values")
    return replace(out, s0=s0, noise_std=float(noise) if noise.ndim == 0 else tuple(noise),
                   delay=check_real("scenario delay", out.delay, low=0.0),
                   track=check_real("track", out.track, low=0.0, low_open=True,
                                    allow_inf=True),
                   params=dict(out.params))


# --------------------------------------------------------------------------------------------
# sampling
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sample:
    """One sampled plant, reproducible from ``(seed, index)`` alone.

    Attributes
    ----------
    index, seed : int
        Its generator is ``numpy.random.default_rng([seed, index])``.
    factors : Mapping[str, float]
        Relative factor of each quantity of :data:`SAMPLED` (value = factor * nominal).
    params : PlantParams
        The sampled plant.
    noise_std : float or tuple
        Sensor-noise standard deviation of this sample.
    delay : float
        Measurement delay of this sample (s).
    noise_seed : int
        Seed of the sensor noise of this sample's rollout.
    """

    index: int
    seed: int
    factors: Mapping[str, float]
    params: PlantParams
    noise_std: float | tuple
    delay: float
    noise_seed: int


def _factor(rng, spread, distribution, positive):
    if distribution == "uniform":
        return 1.0 + spread * rng.uniform(-1.0, 1.0)
    while True:                                  # normal, truncated to physical values
        f = 1.0 + spread * rng.standard_normal()
        if f > 0.0 or (f == 0.0 and not positive):
            return f


def draw_sample(nominal, seed, index, *, spread=0.2, distribution="uniform",
                noise_std=0.0, delay=0.0) -> Sample:
    """Sample ``index`` of a Monte Carlo run, from its own generator.

    Parameters
    ----------
    nominal : PlantParams
        The nominal plant.
    seed : int
        The run's seed (>= 0).
    index : int
        The sample's index (>= 0).
    spread : float
        ``"uniform"``: each factor is uniform on ``[1 - spread, 1 + spread]`` (spread < 1);
        ``"normal"``: normal with mean 1 and standard deviation ``spread``, redrawn until
        physical (> 0 for M, m, l; >= 0 for mu, b, noise and delay).
    distribution : {"uniform", "normal"}
    noise_std : float or tuple of 4 floats
        Nominal sensor-noise standard deviation (a zero nominal stays zero).
    delay : float
        Nominal measurement delay (s).

    Notes
    -----
    The factors of :data:`SAMPLED` are drawn in that order, every one always drawn (so a
    sample does not depend on which are used), then the noise seed. A zero nominal (e.g.
    ``b = 0``) stays zero under a relative spread.
    """
    rng = np.random.default_rng([seed, index])
    factors = {name: _factor(rng, spread, distribution, name in _MUST_BE_POSITIVE)
               for name in SAMPLED}
    noise_seed = int(rng.integers(2 ** 32))
    params = replace(nominal, **{k: getattr(nominal, k) * factors[k]
                                 for k in ("M", "m", "l", "mu", "b")})
    noise = np.asarray(noise_std, dtype=float) * factors["noise_std"]
    return Sample(index=index, seed=seed, factors=MappingProxyType(factors), params=params,
                  noise_std=float(noise) if noise.ndim == 0 else tuple(noise),
                  delay=float(delay) * factors["delay"], noise_seed=noise_seed)


# --------------------------------------------------------------------------------------------
# running rows (one chunk per task; top-level functions so they pickle)
# --------------------------------------------------------------------------------------------
class _LawCarrier:
    """Hands a compiled law to :func:`rollout_batch` inside a worker (the law pickles; some
    controllers, e.g. the LQR with its python-control objects, do not)."""

    def __init__(self, law):
        self._law = law

    def compiled_law(self):
        return self._law


@dataclass(frozen=True)
class _Rows:
    """A chunk of rollouts: controller payload, plant rows, initial states, noise."""

    law: object                 # CompiledLaw, or None for the generic path
    factory: object             # factory plant -> Controller (generic path)
    nominal: PlantParams
    settings: SweepSettings
    s0: np.ndarray              # (k, 4)
    params: tuple | None        # k PlantParams, or None (nominal for all)
    noise: tuple = ()           # k (noise_std, delay, noise_seed), generic path only
    parallel: bool = False


def _fields(res: BatchResult, track: float) -> np.ndarray:
    """Per row: status, success, then :data:`METRICS`."""
    cols = [res.status.astype(float), is_success(res, track=track).astype(float),
            res.rmse, res.mae, res.max_abs_x, res.peak_force, res.settling_time,
            res.stats[:, ST_SUM_U2] * res.dt, res.tail_max_abs_theta]
    return np.column_stack(cols)


def _run_rows(rows: _Rows) -> np.ndarray:
    st = rows.settings
    plant = CartPole(rows.nominal)
    if rows.law is not None:
        res = rollout_batch(plant, _LawCarrier(rows.law), rows.s0, st.t_final, st.dt,
                            st.integrator, params=rows.params, theta_limit=st.theta_limit,
                            record=False, parallel=rows.parallel)
        return _fields(res, st.track)
    controller = rows.factory(plant)             # designed on the nominal plant, as in the parent
    _, n_steps, _, _ = check_run(plant, rows.s0[0], st.t_final, st.dt, st.integrator,
                                 st.theta_limit)
    k = rows.s0.shape[0]
    stats = []
    for j in range(k):
        p = plant if rows.params is None else CartPole(rows.params[j])
        noise, delay, nseed = rows.noise[j] if rows.noise else (0.0, 0.0, None)
        tr = simulate(p, controller, rows.s0[j], st.t_final, st.dt, st.integrator,
                      noise_std=noise, seed=nseed, delay=delay, theta_limit=st.theta_limit,
                      record_info=False)
        stats.append(_stats_of(tr, n_steps))
    stats = np.array(stats)
    status = stats[:, 1].astype(int)
    res = BatchResult(t=np.arange(n_steps + 1) * st.dt, s=None, u=None, gains=np.zeros((k, 0)),
                      s0=rows.s0, success=status == 0, status=status,
                      n_done=stats[:, 0].astype(int), stats=stats, dt=st.dt)
    return _fields(res, st.track)


def _progress(total, desc, enabled):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="rollout", leave=False)


def _run_all(make_rows, n, fused, kind, executor, desc, progress):
    """Run ``n`` rows cut into chunks (``make_rows(a, b, parallel)``); return ``(fields,
    finished mask, message)``."""
    out = np.full((n, 2 + len(METRICS)), np.nan)
    bar = _progress(n, desc, progress)
    try:
        if fused and kind == "local":
            # in-process: the kernel spreads rows over the cores; chunks only bound memory
            for a, b in _ex.chunk_bounds(n, 4096):
                out[a:b] = _run_rows(make_rows(a, b, True))
                if bar is not None:
                    bar.update(b - a)
            return out, np.ones(n, bool), ""
        workers = _ex.n_workers(kind, executor)
        size = _ex.chunk_size(n, workers, per_worker=2 if fused else 4,
                              smallest=16 if fused else 1)
        bounds = _ex.chunk_bounds(n, size)
        results, lost = _ex.run_chunks(_run_rows, [make_rows(a, b, False) for a, b in bounds],
                                       executor, kind=kind, progress=bar,
                                       sizes=[b - a for a, b in bounds])
    finally:
        if bar is not None:
            bar.close()
    finished = np.zeros(n, bool)
    for (a, b), r in zip(bounds, results):
        if r is not None:
            out[a:b] = r
            finished[a:b] = True
    message = ""
    if lost:
        ranges = ", ".join(f"{bounds[i][0]}-{bounds[i][1] - 1}" for i in sorted(lost))
        why = ", ".join(sorted(set(lost.values())))
        message = (f"{desc}: {len(lost)} of {len(bounds)} chunks lost with their worker "
                   f"({why}); rows {ranges} are missing, the other {int(finished.sum())} of "
                   f"{n} were kept")
    return out, finished, message


def _check_controllers(controllers):
    if controllers is None:
        return default_controllers()
    if not isinstance(controllers, Mapping) or not controllers:
        raise ValueError("controllers must be a non-empty mapping name -> factory "
                         "(plant -> Controller)")
    for name, f in controllers.items():
        if not callable(f):
            raise ValueError(f"controllers[{name!r}] must be a factory plant -> Controller")
    return dict(controllers)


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
        Rollout status (see :data:`analysis.harness.STATUS_MESSAGES`), NaN where missing.
    metrics : Mapping[str, ndarray]
        Per sample, each of :data:`METRICS` (NaN where missing).
    fused : bool
        Whether the fused compiled kernel ran it (else the generic harness).
    """

    name: str
    success: np.ndarray
    finished: np.ndarray
    status: np.ndarray
    metrics: Mapping[str, np.ndarray]
    fused: bool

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

    def failure_reasons(self, track: float = TRACK_HALF_LENGTH) -> dict[str, int]:
        """How many finished samples fail each part of :func:`is_success` (a sample may fail
        several): ``"diverged"``, ``"off track"`` (``|x| > track``), ``"not balanced"``.

        Parameters
        ----------
        track : float
            The run's track half-length (``MonteCarlo.settings.track``).
        """
        f = self.finished
        diverged = f & (self.status != 0)
        return {"diverged": int(diverged.sum()),
                "off track": int(np.sum(f & (self.metrics["max_abs_x"] > track))),
                "not balanced": int(np.sum(f & ~diverged & ~(self.metrics["tail_max_abs_theta"]
                                                             < BALANCE_TOLERANCE)))}

    def median(self, metric: str) -> float:
        """Median of a metric over the finished samples (a failed rollout's ``inf`` counts).

        Parameters
        ----------
        metric : str
            One of :data:`METRICS`.
        """
        if metric not in METRICS:
            raise ValueError(f"metric must be one of {METRICS}; got {metric!r}")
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
        The sampled plants (sample ``i`` is ``draw_sample(nominal, seed, i, ...)``).
    nominal : PlantParams
        The plant the controllers were designed on.
    n, seed : int
    spread : float
    distribution : str
    settings : SweepSettings
    complete : bool
        False when chunks were lost with a worker (see ``message``).
    message : str
        What is missing, or ``""``.
    """

    results: Mapping[str, ControllerRobustness]
    samples: tuple
    nominal: PlantParams
    n: int
    seed: int
    spread: float
    distribution: str
    settings: SweepSettings
    complete: bool = True
    message: str = ""

    def factors(self) -> np.ndarray:
        """The sampled factors, shape (n, len(SAMPLED)), columns as :data:`SAMPLED`."""
        return np.array([[s.factors[k] for k in SAMPLED] for s in self.samples])


def _check_common(plant):
    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")


def _check_spread(spread, distribution):
    distribution = check_choice("distribution", distribution, DISTRIBUTIONS)
    spread = check_real("spread", spread, low=0.0)
    if distribution == "uniform" and spread >= 1.0:
        raise ValueError(f"spread must be < 1 for a uniform distribution (a factor "
                         f"1 - spread would not be physical); got {spread}")
    return spread, distribution


def _study(plant, seed, spread, distribution, scenario, track):
    """The validated sampling set-up shared by :func:`monte_carlo` and :func:`rerun_sample`:
    ``(seed, spread, distribution, settings, nominal parameters)``."""
    seed = check_int("seed", seed, low=0)
    spread, distribution = _check_spread(spread, distribution)
    settings = sweep_settings(scenario, track)
    nominal = replace(plant.params, **settings.params) if settings.params else plant.params
    return seed, spread, distribution, settings, nominal


def monte_carlo(controllers, plant, n, *, spread=0.2, seed=0, distribution="uniform",
                scenario=None, track=None, executor=None, progress=True) -> MonteCarlo:
    """Success rates and metric distributions of controllers over sampled plants.

    Parameters
    ----------
    controllers : Mapping[str, callable] or None
        Name -> factory ``plant -> Controller``; each is called once, on the nominal plant
        (the controllers do not know the sample). ``None``: :func:`default_controllers`.
        Factories that run in worker processes (controllers without a compiled law) must
        pickle: module-level functions, classes or ``functools.partial`` of them.
    plant : CartPole
        The nominal plant.
    n : int
        Samples (>= 1).
    spread : float
        Relative spread (>= 0) of M, m, l, mu, b (and of the scenario's noise std and
        delay where nonzero): see :func:`draw_sample`.
    seed : int
        Sample ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` alone.
    distribution : {"uniform", "normal"}
        ``"uniform"`` on ``1 +/- spread``, or ``"normal"`` with standard deviation ``spread``
        truncated to physical values.
    scenario : None, Mapping or object
        The experiment (see :func:`sweep_settings`); default the paper's, 15 s from pi/4.
    track : float or None
        Track half-length (m) of the success test (default: the scenario's, else
        :data:`TRACK_HALF_LENGTH`).
    executor : None, str, concurrent.futures.Executor or dask.distributed.Client
        ``None``: fused controllers in this process (the kernel uses the cores), the others
        in a local process pool; a string is a Dask scheduler address.
    progress : bool
        Show a progress bar per controller.

    Returns
    -------
    MonteCarlo
    """
    controllers = _check_controllers(controllers)
    _check_common(plant)
    n = check_int("n", n, low=1)
    seed, spread, distribution, settings, nominal = _study(plant, seed, spread, distribution,
                                                           scenario, track)
    check_run(CartPole(nominal), settings.s0, settings.t_final, settings.dt,
              settings.integrator, settings.theta_limit)
    owned = isinstance(executor, str)
    kind, executor = _ex.resolve(executor)
    try:
        return _monte_carlo(controllers, nominal, n, seed, spread, distribution, settings,
                            kind, executor, progress)
    finally:
        if owned:
            executor.close()


def _monte_carlo(controllers, nominal, n, seed, spread, distribution, settings, kind,
                 executor, progress):
    samples = tuple(draw_sample(nominal, seed, i, spread=spread, distribution=distribution,
                                noise_std=settings.noise_std, delay=settings.delay)
                    for i in range(n))
    s0 = np.array(settings.s0, dtype=float)[None, :]
    results = {}
    messages = []
    for name, factory in controllers.items():
        law = compiled_law_of(factory(CartPole(nominal)))
        fused = law is not None and not settings.noisy

        def rows(a, b, parallel, law=law, fused=fused, factory=factory):
            part = samples[a:b]
            noise = () if fused else tuple((s.noise_std, s.delay, s.noise_seed) for s in part)
            return _Rows(law=law if fused else None, factory=None if fused else factory,
                         nominal=nominal, settings=settings,
                         s0=np.repeat(s0, b - a, axis=0),
                         params=tuple(s.params for s in part), noise=noise, parallel=parallel)

        out, finished, msg = _run_all(rows, n, fused, kind, executor, name, progress)
        if msg:
            messages.append(msg)
        results[name] = ControllerRobustness(
            name=name, success=(out[:, 1] == 1.0) & finished, finished=finished,
            status=out[:, 0], fused=fused,
            metrics=MappingProxyType({m: out[:, 2 + j] for j, m in enumerate(METRICS)}))
    message = "; ".join(messages)
    if message:
        warnings.warn(message, RuntimeWarning, stacklevel=3)
    return MonteCarlo(results=MappingProxyType(results), samples=samples, nominal=nominal, n=n,
                      seed=seed, spread=spread, distribution=distribution, settings=settings,
                      complete=not messages, message=message)


def rerun_sample(controller_factory, plant, seed, index, *, spread=0.2,
                 distribution="uniform", scenario=None, track=None) -> Trajectory:
    """Replay one Monte Carlo sample by itself through :func:`analysis.simulate`.

    Parameters
    ----------
    controller_factory : callable
        Factory ``plant -> Controller`` (designed on the nominal plant, as in the run).
    plant : CartPole
        The nominal plant of the run.
    seed, index : int
        The run's seed and the sample's index.
    spread, distribution, scenario, track
        As given to :func:`monte_carlo`.

    Returns
    -------
    Trajectory
        Judge it with :func:`is_success` (``track`` as in the run).
    """
    _check_common(plant)
    index = check_int("index", index, low=0)
    seed, spread, distribution, st, nominal = _study(plant, seed, spread, distribution,
                                                     scenario, track)
    s = draw_sample(nominal, seed, index, spread=spread, distribution=distribution,
                    noise_std=st.noise_std, delay=st.delay)
    controller = controller_factory(CartPole(nominal))
    return simulate(CartPole(s.params), controller, st.s0, st.t_final, st.dt, st.integrator,
                    noise_std=s.noise_std, seed=s.noise_seed, delay=s.delay,
                    theta_limit=st.theta_limit, record_info=False)


# --------------------------------------------------------------------------------------------
# region of attraction
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ROA:
    """Success over a grid of initial ``(theta, theta_dot)`` (the cart at rest at ``x0``).

    Attributes
    ----------
    theta0 : ndarray (p,)
        Initial angles (rad), increasing.
    theta_dot0 : ndarray (q,)
        Initial angular rates (rad/s), increasing.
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

    @property
    def area(self) -> float:
        """Area of the region (rad^2/s): the cell areas of the successful cells."""
        return float(np.sum(self.cell_area[self.success]))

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


def region_of_attraction(controller_factory, plant, theta0_grid, theta_dot0_grid, *, x0=0.0,
                         t_final=15.0, dt=1e-3, integrator="paper", track=TRACK_HALF_LENGTH,
                         theta_limit=None, executor=None, progress=True, name=None) -> ROA:
    """Map success (:func:`is_success`) over initial rod angle and rate.

    Parameters
    ----------
    controller_factory : callable
        Factory ``plant -> Controller``, designed on ``plant``.
    plant : CartPole
    theta0_grid, theta_dot0_grid : array_like
        Increasing grids of initial theta (rad) and theta_dot (rad/s), 2 points or more.
    x0 : float
        Initial cart position (m); the cart starts at rest.
    t_final, dt, integrator, theta_limit
        As in :func:`analysis.simulate`.
    track : float
        Track half-length (m) of the success test.
    executor : None, str, concurrent.futures.Executor or dask.distributed.Client
        As in :func:`monte_carlo`.
    progress : bool
        Show a progress bar.
    name : str or None
        Label (default: the controller's repr, or its class name).

    Returns
    -------
    ROA
    """
    if not callable(controller_factory):
        raise ValueError("controller_factory must be a factory plant -> Controller")
    _check_common(plant)
    th = _grid("theta0_grid", theta0_grid)
    thd = _grid("theta_dot0_grid", theta_dot0_grid)
    x0 = check_real("x0", x0)
    settings = sweep_settings({"t_final": t_final, "dt": dt, "integrator": integrator,
                               "theta_limit": theta_limit, "s0": (x0, 0.0, 0.0, 0.0)}, track)
    check_run(plant, settings.s0, t_final, dt, integrator, theta_limit)
    owned = isinstance(executor, str)
    kind, executor = _ex.resolve(executor)
    try:
        return _region(controller_factory, plant, th, thd, x0, settings, kind, executor,
                       progress, name)
    finally:
        if owned:
            executor.close()


def _region(controller_factory, plant, th, thd, x0, settings, kind, executor, progress, name):
    TH, THD = np.meshgrid(th, thd, indexing="ij")
    s0 = np.column_stack([np.full(TH.size, x0), np.zeros(TH.size), TH.ravel(), THD.ravel()])
    controller = controller_factory(plant)
    law = compiled_law_of(controller)
    fused = law is not None
    label = repr(controller) if name is None else str(name)
    if label.startswith("<"):                   # object.__repr__ says nothing useful
        label = type(controller).__name__

    def rows(a, b, parallel):
        return _Rows(law=law, factory=None if fused else controller_factory,
                     nominal=plant.params, settings=settings, s0=s0[a:b], params=None,
                     parallel=parallel)

    out, finished, msg = _run_all(rows, TH.size, fused, kind, executor, f"ROA {label}",
                                  progress)
    if msg:
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    ok = ((out[:, 1] == 1.0) & finished).reshape(TH.shape)
    return ROA(theta0=th, theta_dot0=thd, success=ok, finished=finished.reshape(TH.shape),
               cell_area=np.outer(_cell_widths(th), _cell_widths(thd)), name=label, x0=x0,
               t_final=float(settings.t_final), track=settings.track, message=msg)
