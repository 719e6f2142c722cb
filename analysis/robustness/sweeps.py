"""What every robustness sweep shares: the experiment, the success test of a rollout, and the
chunked runner.

A sweep repeats one experiment (a :class:`~analysis.scenarios.scenario.Scenario`, resolved by
:func:`sweep_settings`) over many rows (sampled plants, or initial states). Rows run in chunks
(:class:`SweepRows`) through :func:`run_rows`: in the fused kernel where the controller offers
a compiled law (its measurement stage included: sensor noise, delay, quantised or partial
outputs; only a computation delay needs the harness), otherwise through the generic harness
(:func:`analysis.simulation.batch.rollout_generic`), the controller being designed in the task.
:func:`run_all` hands the chunks to :mod:`analysis.common.executors`.

A worker designs a generic-path controller once and re-uses it for the later chunks of the same
sweep that it runs (:func:`worker_controller`): the harness resets it before every row, as it
does between the rows of one chunk, so the rows do not depend on which worker ran which chunk
(the MPC's CasADi solver, whose build costs far more than a rollout, is then built once per
worker, not per chunk).
"""
from __future__ import annotations

import math
import pickle
import threading
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from controllers.base import CompiledLaw, compiled_law_of
from plant import CartPole, PlantParams
from plant.validation import check_real

from analysis.common import executors as _ex
from analysis.simulation.fused import ST_SUM_U2, kernel_takes
from analysis.simulation.batch import BatchResult, BatchSettings, rollout_generic, rollout_law
from analysis.scenarios.scenario import DEFAULT_S0, Scenario
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import BALANCE_TOLERANCE, DEFAULT_TRACK, Criterion, success, success_mask

__all__ = ["METRICS", "SWEEP_FIELDS", "FIELD_STATUS", "FIELD_SUCCESS", "FIELD_METRICS",
           "N_FIELDS", "metric_columns", "is_success", "sweep_settings", "SweepRows", "run_rows",
           "run_all", "check_controllers", "worker_controller", "GENERIC_CHUNKS_PER_WORKER",
           "run_all_cached", "CACHE_KIND"]

#: The result-cache kind (:mod:`analysis.common.result_cache`) of a generic-path sweep's rows.
CACHE_KIND = "sweep-rows"

#: Metrics kept per rollout (``inf`` RMSE/MAE and settling time for a rollout that stopped).
METRICS = ("rmse", "mae", "max_abs_x", "peak_force", "settling_time", "control_energy",
           "tail_max_abs_theta", "end_speed")
#: Columns of the per-row array a chunk returns (a flat float array, cheap to ship back from
#: a worker): the rollout status, the verdict (1.0 or 0.0), then :data:`METRICS` from
#: ``FIELD_METRICS`` on.
FIELD_STATUS, FIELD_SUCCESS, FIELD_METRICS = 0, 1, 2
N_FIELDS = FIELD_METRICS + len(METRICS)
#: Chunks per worker of the generic path (:func:`run_all`): small chunks keep every worker busy
#: to the end of a sweep whose rollouts differ in cost (an MPC's failing samples cost four
#: times its others), and cost little since a worker keeps its controller from one chunk to
#: the next (:func:`worker_controller`): a task's overhead is about a millisecond.
GENERIC_CHUNKS_PER_WORKER = 16
#: The fields of a :class:`~analysis.scenarios.scenario.Scenario` a sweep reads.
SWEEP_FIELDS = ("s0", "t_final", "dt", "integrator", "noise_std", "delay", "theta_limit",
                "track", "params", "sensor", "compute_delay")


def is_success(result, *, track=DEFAULT_TRACK, tol=BALANCE_TOLERANCE):
    """Whether a balancing rollout succeeded, by :mod:`analysis.evaluation.verdict`'s rule.

    Success means all four of: the rollout ran to the end without diverging (finite state
    and command, no theta limit hit); it is balanced, the wrapped ``|theta|`` below ``tol``
    over the last :data:`analysis.evaluation.verdict.BALANCE_WINDOW` (1 s) of states; the cart has
    settled, its mean speed over the same window below
    :data:`analysis.evaluation.verdict.SETTLED_SPEED` (:func:`analysis.evaluation.verdict.end_speed`);
    and the cart stayed on the track, ``|x| <= track`` throughout (``s0`` included).

    Parameters
    ----------
    result : Trajectory or BatchResult
        One rollout (returns a bool) or a batch (returns a bool array, judged from the
        kernel's statistics).
    track : float
        Half-length of the track (m); ``inf`` for none.
    tol : float
        Balance tolerance (rad).
    """
    crit = Criterion(tolerance=tol, track=None if track == math.inf else track)
    if isinstance(result, BatchResult):
        return success_mask(result.completed, result.tail_max_abs_theta, result.max_abs_x,
                            result.end_speed, crit)
    if not isinstance(result, Trajectory):
        raise TypeError(f"result must be a Trajectory or a BatchResult, got "
                        f"{type(result).__name__}")
    return success(result, criterion=crit).ok


def sweep_settings(scenario=None, track=None) -> Scenario:
    """The experiment of a sweep, as a :class:`~analysis.scenarios.scenario.Scenario` with every field
    a sweep reads set (:data:`SWEEP_FIELDS`).

    Parameters
    ----------
    scenario : None, Scenario, Mapping or object
        ``None``: the paper's experiment (``s0 = (0, 0, pi/4, 0)``, 15 s at 1 ms). A mapping
        or an object (e.g. a :class:`~analysis.scenarios.scenario.Scenario`) may give any of
        :data:`SWEEP_FIELDS`; ``params`` are plant overrides applied to the sweep's nominal
        plant. Missing or ``None`` entries keep the defaults; the track defaults to
        :data:`DEFAULT_TRACK`.
    track : float or None
        Overrides the scenario's track half-length (``inf``: none).
    """
    if scenario is None:
        given = {}
    else:
        get = scenario.get if isinstance(scenario, Mapping) else \
            (lambda k, d=None: getattr(scenario, k, d))
        unknown = set(scenario) - set(SWEEP_FIELDS) - {"name"} \
            if isinstance(scenario, Mapping) else ()
        if unknown:
            raise ValueError(f"scenario: unknown entries {sorted(unknown)}; allowed "
                             f"{list(SWEEP_FIELDS)}")
        given = {k: get(k) for k in SWEEP_FIELDS if get(k) is not None}
    if track is not None:
        given["track"] = track
    given.setdefault("s0", DEFAULT_S0)
    given["track"] = check_real("track", given.get("track", DEFAULT_TRACK), low=0.0,
                                low_open=True, allow_inf=True)
    try:
        return Scenario(name=getattr(scenario, "name", "") if not isinstance(
            scenario, Mapping) else str(scenario.get("name", "")), **given)
    except ValueError as exc:
        raise ValueError(f"scenario {exc}") from None


# --------------------------------------------------------------------------------------------
# running rows (one chunk per task; top-level functions so they pickle)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepRows:
    """A chunk of rollouts: controller payload, plant rows, initial states, sensing.

    Attributes
    ----------
    law : CompiledLaw or None
        The fused path's law (``None``: the generic path).
    factory : callable or None
        ``factory(plant) -> Controller`` of the generic path, designed on ``nominal``.
    nominal : PlantParams
        The plant the controller is designed on (and of rows without their own).
    settings : Scenario
        The experiment (:func:`sweep_settings`).
    s0 : ndarray (k, 4)
    params : tuple of PlantParams or None
        One plant per row, or ``None`` (``nominal`` for all).
    sensing : tuple
        Per row ``(sensor, seed[, compute_delay])`` (:func:`analysis.simulation.batch.
        rollout_batch`'s), or empty (the exact state); both paths honour it.
    parallel : bool
        Let the fused kernel use the cores.
    """

    law: CompiledLaw | None
    factory: object
    nominal: PlantParams
    settings: Scenario
    s0: np.ndarray
    params: tuple | None
    sensing: tuple = ()
    parallel: bool = False


def _fields(res: BatchResult, track: float) -> np.ndarray:
    """Per row: status, success, then :data:`METRICS` (columns ``FIELD_*``)."""
    cols = [res.status.astype(float), is_success(res, track=track).astype(float),
            res.rmse, res.mae, res.max_abs_x, res.peak_force, res.settling_time,
            res.stats[:, ST_SUM_U2] * res.dt, res.tail_max_abs_theta,
            res.end_speed]
    return np.column_stack(cols)


def metric_columns(out: np.ndarray) -> dict:
    """``metric -> column`` of a fields array (:data:`METRICS` order).

    Parameters
    ----------
    out : ndarray (n, N_FIELDS)
    """
    return {m: out[:, FIELD_METRICS + j] for j, m in enumerate(METRICS)}


def run_rows(rows: SweepRows) -> np.ndarray:
    """Worker side: the fields (status, success, :data:`METRICS`) of a chunk's rows.

    Parameters
    ----------
    rows : SweepRows
    """
    st = rows.settings
    plant = CartPole(rows.nominal)
    law, controller = rows.law, None
    if law is None and rows.factory is not None:
        # designed in the worker on the nominal plant, as in the parent (once per worker,
        # worker_controller); a compiled law runs in the fused kernel, its measurement stage
        # included (noise, delay, a sensor)
        controller = worker_controller(rows.factory, rows.nominal)
        if kernel_takes(rows.sensing):
            law = compiled_law_of(controller)
    if law is not None and kernel_takes(rows.sensing):
        res = rollout_law(plant, law, law.gains[None, :], rows.s0, st.t_final, st.dt,
                          BatchSettings(st.integrator, st.theta_limit, False, rows.parallel),
                          rows.params, rows.sensing)
    else:
        res = rollout_generic(plant, controller, rows.s0, st.t_final, st.dt,
                              factory=rows.factory if controller is None else None,
                              params=rows.params, sensing=rows.sensing,
                              settings=BatchSettings(st.integrator, st.theta_limit, False,
                                                     False))
    return _fields(res, st.track)


_KEPT = threading.local()       # per thread: (key, controller) of the last design


def worker_controller(factory, nominal: PlantParams):
    """``factory(CartPole(nominal))``, designed once per worker (thread) and re-used while the
    same factory and nominal plant come back (the chunks of one sweep).

    The harness calls ``reset()`` before every rollout, so a re-used controller runs each row
    as a fresh one would (the same assumption as the rows of one chunk sharing a controller).
    Only the last design is kept; a factory the standard pickle cannot serialise (the key) is
    called afresh every time.

    Parameters
    ----------
    factory : callable
        ``factory(plant) -> Controller``.
    nominal : PlantParams
        The plant the controller is designed on.
    """
    try:
        key = pickle.dumps((factory, nominal))
    except (pickle.PicklingError, AttributeError, TypeError):
        return factory(CartPole(nominal))
    kept = getattr(_KEPT, "entry", None)
    if kept is not None and kept[0] == key:
        return kept[1]
    _KEPT.entry = None                  # free the previous design before building the next
    ctrl = factory(CartPole(nominal))
    _KEPT.entry = (key, ctrl)
    return ctrl


def _progress(total, desc, enabled):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="rollout", leave=False)


def run_all(make_rows, n, fused, kind, executor, desc, progress):
    """Run ``n`` rows cut into chunks (``make_rows(a, b, parallel)``); return ``(fields,
    finished mask, message)``."""
    out = np.full((n, N_FIELDS), np.nan)
    bar = _progress(n, desc, progress)
    try:
        if fused and kind == "local":
            # in-process: the kernel spreads rows over the cores; chunks only bound memory
            for a, b in _ex.chunk_bounds(n, 4096):
                out[a:b] = run_rows(make_rows(a, b, True))
                if bar is not None:
                    bar.update(b - a)
            return out, np.ones(n, bool), ""
        workers = _ex.n_workers(kind, executor)
        size = _ex.chunk_size(n, workers,
                              per_worker=2 if fused else GENERIC_CHUNKS_PER_WORKER,
                              smallest=16 if fused else 1)
        bounds = _ex.chunk_bounds(n, size)
        results, lost = _ex.run_chunks(run_rows, [make_rows(a, b, False) for a, b in bounds],
                                       executor, kind=kind, progress=bar,
                                       sizes=[b - a for a, b in bounds])
    finally:
        if bar is not None:
            bar.close()
        _KEPT.entry = None      # chunks run in this process kept their design: let it go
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


def _stable(obj) -> bool:
    """Whether ``repr(obj)`` names the object by its content (no memory address)."""
    return " at 0x" not in repr(obj)


def run_all_cached(make_rows, n, fused, kind, executor, desc, progress, *, cache=False,
                   inputs=()):
    """:func:`run_all`, its generic-path rows read from and kept in the result cache
    (:mod:`analysis.common.result_cache`) when ``cache`` is set; ``(fields, finished, message,
    hit)``, ``hit`` the :class:`~analysis.common.result_cache.CacheHit` or ``None`` (computed).

    Only a generic-path sweep whose ``inputs`` (factory, plant, experiment, rows) all have a
    content ``repr`` is cached, and only when no chunk was lost; the fused kernel's rows
    cost less than reading them back. The key holds a digest of the source of the packages
    that compute the rows, so an edited controller or plant never returns stale rows.
    """
    if not cache or fused or not all(_stable(x) for x in inputs):
        return (*run_all(make_rows, n, fused, kind, executor, desc, progress), None)
    from analysis.common import result_cache

    key = result_cache.result_key(CACHE_KIND, n, *inputs)
    found = result_cache.load(CACHE_KIND, key)
    if found is not None:
        try:
            out = np.array(found[0]["fields"], dtype=float).reshape(n, N_FIELDS)
            return out, np.ones(n, bool), "", found[1]
        except (KeyError, TypeError, ValueError):
            pass                                # malformed: computed again below
    out, finished, message = run_all(make_rows, n, fused, kind, executor, desc, progress)
    if not message:
        result_cache.store(CACHE_KIND, key, {"fields": out.tolist()})
    return out, finished, message, None


def check_controllers(controllers):
    """The validated name -> factory mapping of a sweep (``None``: the robustness study's
    :func:`analysis.experiments.lineup.study_controllers`)."""
    if controllers is None:
        from analysis.experiments.lineup import study_controllers

        return study_controllers()
    if not isinstance(controllers, Mapping) or not controllers:
        raise ValueError("controllers must be a non-empty mapping name -> factory "
                         "(plant -> Controller)")
    for name, f in controllers.items():
        if not callable(f):
            raise ValueError(f"controllers[{name!r}] must be a factory plant -> Controller")
    return dict(controllers)
