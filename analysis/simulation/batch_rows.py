"""Row helpers of the batch entry points (:mod:`analysis.simulation.batch`): arrays of rows validated
and broadcast, the plant rows of the kernel, and the run's constants, checked before any work
with as little Python per call as the checks allow (a batch entry point is called often,
e.g. once per objective evaluation of a tuner).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from plant.simulator import hold_steps
from plant.validation import MAGNITUDE_LIMIT, real_array

from analysis.simulation.harness import MAX_STEPS, check_integrator_limit, check_timing
from analysis.evaluation.verdict import balance_window_start


def _as_rows(name, a, width, n=None):
    if type(a) is tuple and len(a) == width and n is None:
        # a row of Python floats (the common call): the checks below, done on the floats
        if all(type(v) is float and abs(v) <= MAGNITUDE_LIMIT for v in a) or (
                name not in ("s0", "s_ref")
                and all(type(v) is float and math.isfinite(v) for v in a)):
            return np.array(a, dtype=float)[None, :]
    arr = real_array(name, a, f"an array of real numbers, shape ({width},) or (n, {width})")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width or arr.shape[0] == 0:
        raise ValueError(f"{name} must have shape ({width},) or (n, {width}), got "
                         f"{np.shape(a)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if name in ("s0", "s_ref") and np.any(np.abs(arr) > MAGNITUDE_LIMIT):
        raise ValueError(f"{name} entries must lie within +-{MAGNITUDE_LIMIT:g}")
    if n is not None and arr.shape[0] not in (1, n):
        raise ValueError(f"{name} must have 1 or {n} rows, got {arr.shape[0]}")
    return arr


def _param_rows(plant, params):
    """``(P, force_limits, friction_code)`` for the kernel: one row per plant."""
    from plant import PlantParams

    if params is None:
        rows = [plant.params]
    elif isinstance(params, PlantParams):
        rows = [params]
    else:
        try:
            rows = list(params)
        except TypeError:
            raise TypeError("params must be a PlantParams, a sequence of them, or None; "
                            f"got {type(params).__name__}") from None
        if not rows:
            raise ValueError("params must hold at least one PlantParams")
        for i, r in enumerate(rows):
            if not isinstance(r, PlantParams):
                raise TypeError(f"params[{i}] must be a PlantParams, got {type(r).__name__}")
    codes = {r.friction_code for r in rows}
    if len(codes) != 1:
        raise ValueError("params: every row must use the same friction model (one compiled "
                         "loop per model); split the batch by friction model")
    P = np.array([r.kernel_args() for r in rows], dtype=float)
    return P, np.array([r.force_limit for r in rows], dtype=float), codes.pop()


def _rows_of(a, n):
    """``a`` (rows first) as ``n`` contiguous, writeable rows (one row is repeated)."""
    if a.shape[0] == n and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.repeat(a, n, axis=0) if a.shape[0] != n else np.array(a)


_NO_NOISE = np.zeros((1, 1, 4))


def _run_constants(t_final, dt, integrator, theta_limit, sample_time):
    """:func:`analysis.simulation.harness.check_run` without the plant and the initial state (checked
    apart), and the controller's sampling: ``(n_steps, integrator code, theta limit, plant
    steps per sample, first state of the balance window)``; remembered for hashable
    arguments (a batch entry point is called often with the same run)."""
    try:
        return _run_constants_cached(t_final, dt, integrator, theta_limit, sample_time)
    except TypeError:           # unhashable: validate (and fail) without the cache
        return _run_constants_of(t_final, dt, integrator, theta_limit, sample_time)


def _run_constants_of(t_final, dt, integrator, theta_limit, sample_time):
    _, _, n_steps = check_timing(t_final, dt)
    code, limit = check_integrator_limit(integrator, theta_limit)
    return (n_steps, code, limit, hold_steps("controller dt", sample_time, dt, MAX_STEPS),
            balance_window_start(n_steps, dt))


_run_constants_cached = lru_cache(maxsize=64, typed=True)(_run_constants_of)


@lru_cache(maxsize=64)
def _plant_rows(params):
    """:func:`_param_rows` of one plant, remembered (never write into the arrays)."""
    return _param_rows(None, params)


def _param_list(params) -> list:
    from plant import PlantParams

    if isinstance(params, PlantParams):
        return [params]
    _param_rows(None, params)          # the same validation as the fused path
    return list(params)
