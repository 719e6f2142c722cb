"""The fused compiled rollout: the plant's step kernel and a controller's law in one loop.

One compiled loop runs the plant's step kernel (:func:`plant.dynamics.step_kernel`) and a
controller's law in place, over many gain rows, initial states and plant-parameter rows per
call, optionally on both cores. It computes the common metrics on the fly (the statistics
vector, ``ST_*``), so tuning and Monte Carlo need not keep the trajectories.

The law is whatever a controller offers through the compiled-law seam
(:class:`controllers.base.CompiledLaw`): the kernel is specialised once per law function
(:func:`kernels`, kept in numba's on-disk cache), and never asks which class the controller
is. The entry points that validate and batch the arguments are in :mod:`analysis.simulation.batch`.
Flat positional arguments exist only here, at the numba boundary.
"""
from __future__ import annotations

import math
import types

import numba
import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from controllers.base import CompiledLaw
from controllers.pid import wrap_angle
from plant import dynamics as _dynamics
from plant import validation as _validation
from plant._kernel_cache import invalidate_stale
from plant.simulator import (STATUS_BAD_FORCE, STATUS_COMPLETED, STATUS_NONFINITE,
                             STATUS_THETA_LIMIT)
from plant.sensors import FULL_STATE, check_sensor
from plant.validation import MAGNITUDE_LIMIT

from analysis.simulation.harness import MAX_STEPS, _rng

#: Layout of the per-rollout statistics vector (the kernel's only output besides the
#: recorded arrays): steps done, rollout status (:data:`plant.simulator.STATUS_MESSAGES`),
#: the pairwise sums of theta^2 and |theta|, the sum of t |theta|, the sum of u^2, max |u|,
#: max |x|, the final state, the largest wrapped |theta| over the closing balance window
#: (:func:`analysis.evaluation.verdict.balance_window_start`), the last state outside the settling
#: band (:func:`analysis.evaluation.metrics.time_to_balance`), and the cart's mean speed over the
#: closing balance window (:func:`analysis.evaluation.verdict.end_speed`).
(ST_DONE, ST_STATUS, ST_SUM_TH2, ST_SUM_ABS_TH, ST_SUM_T_ABS_TH, ST_SUM_U2, ST_MAX_ABS_U,
 ST_MAX_ABS_X, ST_X, ST_XD, ST_TH, ST_THD, ST_TAIL_MAX_ABS_TH, ST_LAST_OUTSIDE,
 ST_END_SPEED) = range(15)
N_STATS = 15


# -- numpy's pairwise summation, streamed ---------------------------------------------------
# np.sum over n values adds them in blocks of at most 128 (eight interleaved partial sums per
# block) and combines the blocks along a binary tree. Streaming the same order lets the
# kernel report sums that equal ``np.sum`` over the recorded array to the bit.
_PW_DEPTH = 64
_PW_FRAMES = 3     # q = [leaf length, depth, complete, (right length, right started) per level]


@numba.njit(cache=True, nogil=True)
def _pw_descend(q, length):
    while length > 128:
        half = length // 2
        half -= half % 8
        d = q[1]
        q[_PW_FRAMES + 2 * d] = length - half
        q[_PW_FRAMES + 2 * d + 1] = 0
        q[1] = d + 1
        length = half
    q[0] = length


@numba.njit(cache=True, nogil=True)
def _pw_block(buf, c, n):
    if n < 8:
        s = 0.0
        for i in range(n):
            s += buf[c, i]
        return s
    r0, r1, r2, r3 = buf[c, 0], buf[c, 1], buf[c, 2], buf[c, 3]
    r4, r5, r6, r7 = buf[c, 4], buf[c, 5], buf[c, 6], buf[c, 7]
    end = n - n % 8
    for i in range(8, end, 8):
        r0 += buf[c, i]
        r1 += buf[c, i + 1]
        r2 += buf[c, i + 2]
        r3 += buf[c, i + 3]
        r4 += buf[c, i + 4]
        r5 += buf[c, i + 5]
        r6 += buf[c, i + 6]
        r7 += buf[c, i + 7]
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(end, n):
        s += buf[c, i]
    return s


@numba.njit(cache=True, nogil=True)
def _pw_start(n_values, n_sums):
    """State of ``n_sums`` streamed pairwise sums of ``n_values`` values each."""
    q = np.zeros(_PW_FRAMES + 2 * _PW_DEPTH, dtype=np.int64)
    f = np.zeros((n_sums, _PW_DEPTH + 1))
    buf = np.zeros((n_sums, 128))
    _pw_descend(q, n_values)
    return q, f, buf


@numba.njit(cache=True, nogil=True)
def _pw_flush(q, f, buf, n):
    """Close the current block of ``n`` buffered values; combine finished subtrees."""
    m = f.shape[0]
    for c in range(m):
        buf[c, 0] = _pw_block(buf, c, n)        # the block's sum, carried up the tree
    while q[1] > 0:
        d = q[1] - 1
        k = _PW_FRAMES + 2 * d
        if q[k + 1] == 0:                       # left half done: keep it, start the right
            for c in range(m):
                f[c, d] = buf[c, 0]
            q[k + 1] = 1
            _pw_descend(q, q[k])
            return
        for c in range(m):
            buf[c, 0] = f[c, d] + buf[c, 0]
        q[1] = d
    for c in range(m):
        f[c, _PW_DEPTH] = buf[c, 0]
    q[2] = 1


@numba.njit(cache=True, nogil=True)
def _pw_total(q, f, buf, n, c):
    """Sum ``c`` so far (``np.sum`` order when all values were pushed)."""
    if q[2]:
        return f[c, _PW_DEPTH]
    s = _pw_block(buf, c, n)
    for d in range(q[1] - 1, -1, -1):
        if q[_PW_FRAMES + 2 * d + 1] == 1:
            s = f[c, d] + s
    return s


_MAG = MAGNITUDE_LIMIT
#: Rollout steps per compiled call (rows x steps): a long batch runs in chunks of about this
#: much work (a fraction of a second), so that Ctrl-C is noticed between chunks.
CHUNK_STEPS = MAX_STEPS

# -- the measurement stage ----------------------------------------------------------------
#: Layout of a row of the measurement table (:func:`sensing_row`): whether the row has a
#: measurement stage at all (0: the law reads the exact state, as without a sensor), the
#: delay in whole plant steps, whether noise is drawn, then per state entry the noise
#: standard deviation, the bias, the quantum and whether it is measured
#: (:meth:`plant.Sensor.kernel_args`).
SE_ON, SE_DELAY, SE_NOISY, SE_SENSOR = range(4)
N_SENSING = SE_SENSOR + 16
#: The measurement table of the exact, undelayed state.
EXACT_SENSING = np.zeros((1, N_SENSING))


def sensing_row(sensor, dt: float) -> np.ndarray:
    """The measurement table row (:data:`N_SENSING`) of a :class:`plant.Sensor` at the plant
    step ``dt``: all zeros for the exact, undelayed state (:attr:`plant.Sensor.exact`).

    Parameters
    ----------
    sensor : plant.Sensor
    dt : float
        Plant step (s); the delay is rounded to whole steps, as the harness does.
    """
    row = np.zeros(N_SENSING)
    if sensor.exact:
        return row
    row[SE_ON] = 1.0
    row[SE_DELAY] = sensor.delay_steps(dt)
    row[SE_NOISY] = 1.0 if sensor.noisy else 0.0
    row[SE_SENSOR:] = sensor.kernel_args()
    return row


@numba.njit(cache=True, nogil=True, inline="always")
def _measure(v, i, se, z, j):
    """Entry ``i`` of the measurement of the state entry ``v`` (:meth:`plant.Sensor.measure`:
    noise from ``z[j]``, bias, quantisation, NaN where not measured)."""
    b = SE_SENSOR + i
    if se[SE_NOISY] != 0.0:
        v = v + se[b] * z[j, i]
    if se[b + 4] != 0.0:
        v += se[b + 4]
    if se[b + 8] != 0.0:
        v = se[b + 8] * np.rint(v / se[b + 8])
    if se[b + 12] == 0.0:
        v = np.nan
    return v


# the law a specialised copy of _rollout runs, and the rollout a copy of _batch runs: each
# copy gets its own (see _kernels); the plain functions are never compiled themselves
_LAW = None
_ROLLOUT = None
_MEM0 = (0.0,)
_GAINS_OF = None
_OPTIONS_OF = None
_STEP = None
_SENSED = True


@numba.njit(cache=True, nogil=True, inline="always")
def _outside(th, band):
    """Whether wrapped ``|theta|`` is not strictly below ``band`` (an angle in ``[-pi, pi)``
    is taken as it is, as :func:`analysis.evaluation.verdict.wrap` does)."""
    a = abs(th)
    if a < band:
        return False
    if -math.pi <= th < math.pi:
        return True
    return not abs(wrap_angle(th)) < band


def _rollout(s0, gains_in, opts_in, n_steps, dt, p, friction, integrator, ratio,
             force_limit, theta_limit, tail_from, band, S, U, record, stats, se, z):
    """One rollout of the law ``_LAW``; writes ``stats`` (and ``S``, ``U`` when ``record``).

    ``se`` is the row's measurement table (:data:`N_SENSING`; all zeros: the exact state)
    and ``z`` its standard normal draws, 4 per controller sample. ``_LAW``, ``_STEP`` and
    the lengths of the gains and options are globals of the per-law copy of this function
    (see :func:`kernels`): the gains and options become tuples, held in registers."""
    gains = _GAINS_OF(gains_in)
    opts = _OPTIONS_OF(opts_in)
    x = s0[0]
    xd = s0[1]
    th = s0[2]
    thd = s0[3]
    ax = 0.0
    ath = 0.0
    mem = _MEM0
    u = 0.0
    if record:
        S[0, 0] = x
        S[0, 1] = xd
        S[0, 2] = th
        S[0, 3] = thd
    sensed = _SENSED and se[SE_ON] != 0.0      # a kernel without the stage folds it away
    delay = int(se[SE_DELAY]) if sensed else 0
    # the states of the last `delay` steps (a ring: write at w, the delayed state at w + 1)
    ring = np.empty((delay + 1 if delay > 0 else 1, 4))
    w = 0
    sample = 0
    sum_tabs = 0.0
    sum_u2 = 0.0
    max_u = 0.0
    max_x = abs(x)
    tail_max = 0.0
    x_start = x                             # x of state tail_from - 1 (end_speed)
    # the settling time is the time to balance (analysis.evaluation.metrics.time_to_balance): the last
    # state whose wrapped |theta| is not below the band (the success tolerance)
    last_out = 0 if _outside(th, band) else -1
    status = STATUS_COMPLETED
    done = n_steps
    hold = 0
    pwq, pwf, pwbuf = _pw_start(n_steps, 2)
    pwn = 0
    leaf = pwq[0]                           # length of the block being buffered
    for k in range(n_steps):
        if delay > 0:
            w = w + 1 if w < delay else 0
            ring[w, 0] = x
            ring[w, 1] = xd
            ring[w, 2] = th
            ring[w, 3] = thd
        if hold == 0:
            hold = ratio
            mx, mxd, mth, mthd = x, xd, th, thd
            if sensed:
                if delay > 0:
                    if k >= delay:
                        r = w + 1 if w < delay else 0
                        mx, mxd, mth, mthd = ring[r, 0], ring[r, 1], ring[r, 2], ring[r, 3]
                    else:
                        mx, mxd, mth, mthd = s0[0], s0[1], s0[2], s0[3]
                mx = _measure(mx, 0, se, z, sample)
                mxd = _measure(mxd, 1, se, z, sample)
                mth = _measure(mth, 2, se, z, sample)
                mthd = _measure(mthd, 3, se, z, sample)
            sample += 1
            uc, mem = _LAW(k * dt, mx, mxd, mth, mthd, gains, opts, mem)
            if not math.isfinite(uc):
                status = STATUS_BAD_FORCE
                done = k
                break
            u = min(max(uc, -force_limit), force_limit)
        hold -= 1
        px, pxd, pth, pthd = x, xd, th, thd
        x, xd, th, thd, ax, ath = _STEP(x, xd, th, thd, ax, ath, u, p, friction, integrator,
                                        dt)
        if not ((abs(x) <= _MAG) & (abs(xd) <= _MAG) & (abs(th) <= _MAG) & (abs(thd) <= _MAG)):
            status = STATUS_NONFINITE               # non-finite or beyond MAGNITUDE_LIMIT
            done = k
            x, xd, th, thd = px, pxd, pth, pthd     # report the last valid state
            break
        if record:
            U[k] = u
            S[k + 1, 0] = x
            S[k + 1, 1] = xd
            S[k + 1, 2] = th
            S[k + 1, 3] = thd
        a = abs(th)
        sum_tabs += (k + 1) * dt * a
        sum_u2 += u * u
        pwbuf[0, pwn] = th * th
        pwbuf[1, pwn] = a
        pwn += 1
        if pwn == leaf:
            _pw_flush(pwq, pwf, pwbuf, pwn)
            pwn = 0
            leaf = pwq[0]
        max_u = max(max_u, abs(u))          # u and x are finite here: max is the branch
        max_x = max(max_x, abs(x))
        last_out = k + 1 if _outside(th, band) else last_out
        if k + 1 == tail_from - 1:
            x_start = x
        if k + 1 >= tail_from:
            wr = abs(wrap_angle(th))
            if wr > tail_max:
                tail_max = wr
        if a > theta_limit:
            status = STATUS_THETA_LIMIT
            done = k + 1
            break
    if record:
        for k in range(done, n_steps):
            U[k] = np.nan
            for i in range(4):
                S[k + 1, i] = np.nan
    stats[ST_DONE] = done
    stats[ST_STATUS] = status
    stats[ST_SUM_TH2] = _pw_total(pwq, pwf, pwbuf, pwn, 0)      # np.sum's order, to the bit
    stats[ST_SUM_ABS_TH] = _pw_total(pwq, pwf, pwbuf, pwn, 1)
    stats[ST_SUM_T_ABS_TH] = sum_tabs
    stats[ST_SUM_U2] = sum_u2
    stats[ST_MAX_ABS_U] = max_u
    stats[ST_MAX_ABS_X] = max_x
    stats[ST_X] = x
    stats[ST_XD] = xd
    stats[ST_TH] = th
    stats[ST_THD] = thd
    stats[ST_TAIL_MAX_ABS_TH] = tail_max
    stats[ST_LAST_OUTSIDE] = last_out
    # analysis.evaluation.verdict.end_speed's expression, to the bit (0.0 for a rollout that stopped)
    stats[ST_END_SPEED] = (abs(x - x_start) / ((n_steps - tail_from + 1) * dt)
                           if done == n_steps else 0.0)


def _batch(S0, G, opts, n_steps, dt, P, friction, integrator, ratio, force_limit,
           theta_limit, tail_from, band, S, U, rows, record, stats, SE, Z, zrows):
    for j in numba.prange(G.shape[0]):
        pj = P[j % P.shape[0]]
        _ROLLOUT(S0[j], G[j], opts, n_steps, dt,
                 (pj[0], pj[1], pj[2], pj[3], pj[4], pj[5], pj[6], pj[7], pj[8], pj[9],
                  pj[10]), friction,
                 integrator, ratio, force_limit[j % force_limit.shape[0]], theta_limit,
                 tail_from, band, S[rows[j]], U[rows[j]], record, stats[j],
                 SE[j % SE.shape[0]], Z[zrows[j]])


def _inline_twin(fn, **env):
    """``fn`` (one of :mod:`plant.dynamics`' functions, the same code object) compiled to be
    inlined into the rollout loop, its globals naming the inlined twins ``env``: the loop then
    hoists what does not change between steps (the parameters' combinations)."""
    twin = types.FunctionType(fn.__code__, {**fn.__globals__, **env}, fn.__name__ + "_inline",
                              fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_inline"
    return numba.njit(nogil=True, inline="always")(twin)


_accel_inline = _inline_twin(_dynamics.accelerations)
_deriv_inline = _inline_twin(_dynamics.derivative, accelerations=_accel_inline)
#: :func:`plant.dynamics.step` as the fused loop inlines it (the same source as
#: :data:`plant.dynamics.step_kernel`, so the same arithmetic to the bit).
step_inline = _inline_twin(_dynamics.step, accelerations=_accel_inline,
                           derivative=_deriv_inline)

#: Longest gains or options vector the kernel turns into a tuple (longer ones stay arrays).
_MAX_TUPLE = 16


@numba.njit(nogil=True, inline="always")
def _as_array(a):
    return a


_TUPLE_OF: dict = {}


def _as_tuple(n: int):
    """A compiled ``a -> tuple(a)`` for arrays of ``n`` entries (``a`` itself when ``n`` is 0
    or more than :data:`_MAX_TUPLE`): the law then reads its parameters from registers, not
    from memory that the loop's stores might alias."""
    if not 0 < n <= _MAX_TUPLE:
        return _as_array
    if n not in _TUPLE_OF:
        def as_tuple(a):
            return to_fixed_tuple(a, n)
        _TUPLE_OF[n] = numba.njit(nogil=True, inline="always")(as_tuple)
    return _TUPLE_OF[n]


_KERNELS: dict = {}


def _specialise(fn, name, **env):
    """A copy of ``fn`` whose globals ``env`` name the law it runs; its own qualified name
    keeps numba's on-disk cache of each law apart."""
    copy = types.FunctionType(fn.__code__, {**fn.__globals__, **env}, name, fn.__defaults__,
                              fn.__closure__)
    copy.__qualname__ = name
    copy.__module__ = fn.__module__
    copy.__doc__ = fn.__doc__
    return copy


def kernels(law: CompiledLaw, sensed: bool = False):
    """``(serial, parallel)`` batch kernels specialised to ``law.law`` (and the lengths of its
    gains and options), compiled once (and cached on disk); flushed when the law's or the
    plant's source changes. ``sensed``: the kernels with the measurement stage (a table row
    per rollout, :data:`N_SENSING`); without it they read the exact state and ignore the
    table (smaller and faster; each is compiled when first needed)."""
    fn = law.law
    n_g = law.gains.size if 0 < law.gains.size <= _MAX_TUPLE else 0
    n_o = law.options.size if 0 < law.options.size <= _MAX_TUPLE else 0
    sensed = bool(sensed)
    key = (fn, n_g, n_o, law.memory_size, sensed)
    if key in _KERNELS:
        return _KERNELS[key]
    tag = f"{fn.__module__}_{fn.__qualname__}".replace(".", "_").replace("<", "").replace(">", "")
    tag = f"{tag}__g{n_g}_o{n_o}_m{law.memory_size}{'_sensed' if sensed else ''}"
    law_k = numba.njit(cache=True, nogil=True, inline="always")(fn)   # into the loop
    roll = numba.njit(cache=True, nogil=True)(_specialise(
        _rollout, f"_rollout__{tag}", _LAW=law_k, _MEM0=(0.0,) * law.memory_size,
        _GAINS_OF=_as_tuple(n_g), _OPTIONS_OF=_as_tuple(n_o), _STEP=step_inline,
        _SENSED=sensed))
    body = _specialise(_batch, f"_batch__{tag}", _ROLLOUT=roll)
    serial = numba.njit(cache=True, nogil=True)(body)
    parallel = numba.njit(cache=True, nogil=True, parallel=True)(
        _specialise(_batch, f"_batch_parallel__{tag}", _ROLLOUT=roll))
    # the kernels inline the physics and the law: recompile when either source changes
    invalidate_stale(f"analysis.simulation.fused.{tag}", [roll, serial, parallel],
                     [__file__, _dynamics.__file__, _validation.__file__, *law.sources])
    _KERNELS[key] = (serial, parallel)
    return _KERNELS[key]


# -- the measurement tables of a batch (validated as analysis.simulate validates) ----------
#: Most bytes of noise draws one compiled call is handed (rows are cut to fit).
NOISE_CHUNK_BYTES = 64 * 1024 ** 2


def kernel_takes(sensing) -> bool:
    """Whether the fused kernel runs these sensing rows (:func:`rollout_generic`'s format,
    ``(sensor, seed[, compute_delay])``): a measurement stage it applies (any
    :class:`plant.Sensor`: noise, bias, quantisation, partial outputs, delay), but no
    computation delay (``compute_delay``: generic only).

    Parameters
    ----------
    sensing : sequence
    """
    return all(len(e) < 3 or e[2] is None for e in sensing)


def sensing_sensors(sensing, dt) -> list:
    """The validated sensor of each sensing row, as :func:`analysis.simulate` builds it.

    Parameters
    ----------
    sensing : sequence
        Rows ``(sensor, seed[, compute_delay])`` as :func:`rollout_generic` takes them
        (``sensor`` a :class:`plant.Sensor` or ``None``, the exact state).
    dt : float
        Plant step (s).
    """
    out = []
    for j, entry in enumerate(sensing):
        entry = tuple(entry)
        if not 2 <= len(entry) <= 3:
            raise ValueError(f"sensing[{j}] must be (sensor, seed[, compute_delay]), got "
                             f"{len(entry)} entries")
        out.append(FULL_STATE if entry[0] is None else check_sensor(entry[0], dt, MAX_STEPS))
    return out


def _sensing_rows(sensing, dt):
    """``(measurement table (k, N_SENSING), per row (seed,) or None; or None when no row
    draws noise)`` of sensing rows, validated
    before any work (as :func:`analysis.simulate` validates its arguments)."""
    if not sensing:
        return EXACT_SENSING, None
    sensors = sensing_sensors(sensing, dt)
    if not kernel_takes(sensing):
        raise ValueError("sensing: a compute_delay runs only through the generic harness "
                         "(rollout_generic)")
    SE = np.array([sensing_row(sn, dt) for sn in sensors])
    seeds = [(tuple(e)[1],) if sn.noisy else None for e, sn in zip(sensing, sensors)]
    for seed in seeds:
        if seed is not None:
            _rng(seed[0])                       # a bad seed fails here, before any work
    if all(seed is None for seed in seeds):
        seeds = None
    if seeds is None and not SE.any():
        return EXACT_SENSING, None              # the exact state on every row
    if seeds is None and np.all(SE == SE[0]):
        SE = SE[:1]
    return SE, seeds


def _draw_noise(seeds, a, b, n_samples):
    """The standard normal draws of rows ``a..b``, 4 per controller sample, each row from its
    own generator seeded as :func:`analysis.simulate` seeds it, in the order it draws them:
    ``(Z (k, n_samples, 4), row of Z per rollout)``."""
    noisy = [j for j in range(a, b) if seeds[j % len(seeds)] is not None]
    Z = np.empty((max(1, len(noisy)), n_samples if noisy else 1, 4))
    zrows = np.zeros(b - a, dtype=np.int64)
    for i, j in enumerate(noisy):
        Z[i] = _rng(seeds[j % len(seeds)][0]).standard_normal((n_samples, 4))
        zrows[j - a] = i
    return Z, zrows
