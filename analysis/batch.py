"""Fused compiled rollouts: the plant and a controller's compiled law in one loop, batched.

One compiled loop runs the plant's step kernel (:func:`plant.dynamics.step_kernel`) and a
controller's law in place, over many gain rows, initial states and plant-parameter rows per
call, optionally on both cores. It computes the common metrics on the fly, so tuning and
Monte Carlo need not keep the trajectories.

The law is whatever a controller offers through the compiled-law seam
(:class:`controllers.base.CompiledLaw`): the kernel is specialised once per law function
(kept in numba's on-disk cache), and never asks which class the controller is. The same law
runs in the controller's own ``__call__``, so the fused path and the generic harness give the
same trajectory (tested bit for bit).
"""
from __future__ import annotations

import math
import types
from dataclasses import dataclass, replace

import numba
import numpy as np

from controllers.base import CompiledLaw, compiled_law_of
from controllers.lqr import state_feedback_compiled_law
from controllers.pid import PID, default_tracking_gain, wrap_angle
from plant import dynamics as _dynamics
from plant._kernel_cache import invalidate_stale
from plant import validation as _validation
from plant.dynamics import step_kernel
from plant.validation import (MAGNITUDE_LIMIT, check_bool, check_optional_bool, check_real,
                              real_array)

from .harness import (MAX_STEPS, STATUS_MESSAGES, check_memory, check_run, check_timing,
                      sample_ratio)
from .trajectory import Trajectory

# layout of the per-rollout statistics vector
(ST_DONE, ST_STATUS, ST_SUM_TH2, ST_SUM_ABS_TH, ST_SUM_T_ABS_TH, ST_SUM_U2, ST_MAX_ABS_U,
 ST_MAX_ABS_X, ST_X, ST_XD, ST_TH, ST_THD, ST_TAIL_MAX_ABS_TH, ST_LAST_OUTSIDE) = range(14)
N_STATS = 14

#: Length (s) of the closing window over which ``ST_TAIL_MAX_ABS_TH`` keeps the largest
#: wrapped ``|theta|`` (the last ``round(BALANCE_WINDOW / dt)`` states): the "balanced over
#: the last second" test of a sweep, without recording the trajectory.
BALANCE_WINDOW = 1.0
#: Band of the 2 % settling time (``ST_LAST_OUTSIDE``: the last state index with
#: ``|theta| > SETTLING_BAND |theta_0|``), as :func:`analysis.metrics.settling_time`.
SETTLING_BAND = 0.02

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

# the law a specialised copy of _rollout runs, and the rollout a copy of _batch runs: each
# copy gets its own (see _kernels); the plain functions are never compiled themselves
_LAW = None
_ROLLOUT = None
_MEM0 = (0.0,)


def _rollout(s0, gains, opts, n_steps, dt, p, friction, integrator, ratio,
             force_limit, theta_limit, tail_from, band, S, U, record, stats):
    """One rollout of the law ``_LAW``; writes ``stats`` (and ``S``, ``U`` when ``record``).

    ``_LAW`` is a global of the per-law copy of this function (see :func:`_kernels`)."""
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
    sum_tabs = 0.0
    sum_u2 = 0.0
    max_u = 0.0
    max_x = abs(x)
    tail_max = 0.0
    settle_thr = band * abs(th)
    last_out = 0 if abs(th) > settle_thr else -1
    status = 0
    done = n_steps
    hold = 0
    pwq, pwf, pwbuf = _pw_start(n_steps, 2)
    pwn = 0
    for k in range(n_steps):
        if hold == 0:
            hold = ratio
            uc, mem = _LAW(k * dt, x, xd, th, thd, gains, opts, mem)
            if not math.isfinite(uc):
                status = 3
                done = k
                break
            u = min(max(uc, -force_limit), force_limit)
        hold -= 1
        px, pxd, pth, pthd = x, xd, th, thd
        x, xd, th, thd, ax, ath = step_kernel(x, xd, th, thd, ax, ath, u, p, friction,
                                              integrator, dt)
        if not (abs(x) <= _MAG and abs(xd) <= _MAG and abs(th) <= _MAG and abs(thd) <= _MAG):
            status = 1                              # non-finite or beyond MAGNITUDE_LIMIT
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
        if pwn == pwq[0]:
            _pw_flush(pwq, pwf, pwbuf, pwn)
            pwn = 0
        if abs(u) > max_u:
            max_u = abs(u)
        if abs(x) > max_x:
            max_x = abs(x)
        if a > settle_thr:
            last_out = k + 1
        if k + 1 >= tail_from:
            w = abs(wrap_angle(th))
            if w > tail_max:
                tail_max = w
        if a > theta_limit:
            status = 2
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


def _batch(S0, G, opts, n_steps, dt, P, friction, integrator, ratio, force_limit,
           theta_limit, tail_from, band, S, U, rows, record, stats):
    for j in numba.prange(G.shape[0]):
        pj = P[j % P.shape[0]]
        _ROLLOUT(S0[j], G[j], opts, n_steps, dt,
                 (pj[0], pj[1], pj[2], pj[3], pj[4], pj[5], pj[6], pj[7]), friction,
                 integrator, ratio, force_limit[j % force_limit.shape[0]], theta_limit,
                 tail_from, band, S[rows[j]], U[rows[j]], record, stats[j])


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


def _kernels(law: CompiledLaw):
    """``(serial, parallel)`` batch kernels specialised to ``law.law``, compiled once (and
    cached on disk); flushed when the law's or the plant's source changes."""
    fn = law.law
    if fn in _KERNELS:
        return _KERNELS[fn]
    tag = f"{fn.__module__}_{fn.__qualname__}".replace(".", "_").replace("<", "").replace(">", "")
    law_k = numba.njit(cache=True, nogil=True, inline="always")(fn)   # into the loop
    roll = numba.njit(cache=True, nogil=True)(_specialise(_rollout, f"_rollout__{tag}",
                                                          _LAW=law_k,
                                                          _MEM0=(0.0,) * law.memory_size))
    body = _specialise(_batch, f"_batch__{tag}", _ROLLOUT=roll)
    serial = numba.njit(cache=True, nogil=True)(body)
    parallel = numba.njit(cache=True, nogil=True, parallel=True)(
        _specialise(_batch, f"_batch_parallel__{tag}", _ROLLOUT=roll))
    # the kernels inline the physics and the law: recompile when either source changes
    invalidate_stale(f"analysis.batch.{tag}", [roll, serial, parallel],
                     [__file__, _dynamics.__file__, _validation.__file__, *law.sources])
    _KERNELS[fn] = (serial, parallel)
    return _KERNELS[fn]


@dataclass(frozen=True)
class BatchResult:
    """Rollouts of many gain sets / initial states.

    Attributes
    ----------
    t : ndarray (N+1,)
    s : ndarray (n, N+1, 4) or None
        States (NaN after a rollout stopped); ``None`` when run with ``record=False``.
    u : ndarray (n, N) or None
        Applied (saturated) force.
    gains : ndarray (n, k)
    s0 : ndarray (n, 4)
    success : ndarray of bool (n,)
    status : ndarray of int (n,)
        0 completed, 1 non-finite state, 2 theta limit, 3 non-finite command.
    n_done : ndarray of int (n,)
        Steps completed.
    stats : ndarray (n, N_STATS)
        Running sums over the recorded states ``s_1 .. s_done`` (see the ``ST_*`` indices;
        the sums of theta^2 and |theta| add in numpy's pairwise order, so they equal
        ``np.sum`` over the recorded array to the bit), the largest wrapped ``|theta|``
        over the last :data:`BALANCE_WINDOW` seconds and the last state outside the 2 %
        settling band.
    dt : float
    """

    t: np.ndarray
    s: np.ndarray | None
    u: np.ndarray | None
    gains: np.ndarray
    s0: np.ndarray
    success: np.ndarray
    status: np.ndarray
    n_done: np.ndarray
    stats: np.ndarray
    dt: float

    def __len__(self) -> int:
        return self.gains.shape[0]

    @property
    def messages(self) -> list[str]:
        """One message per rollout."""
        return [STATUS_MESSAGES[int(c)] for c in self.status]

    def error(self, name: str) -> np.ndarray:
        """An error measure of theta per rollout (:data:`analysis.metrics.ERROR_MEASURES`),
        ``inf`` for failed rollouts.

        Parameters
        ----------
        name : {"rmse", "mae", "ise", "iae", "itae"}
        """
        from .metrics import ERROR_MEASURES, error_measure

        if name not in ERROR_MEASURES:
            raise ValueError(f"name must be one of {', '.join(map(repr, ERROR_MEASURES))}; "
                             f"got {name!r}")
        out = error_measure(name, self.sums, self.t.size - 1, self.dt)
        return np.where(self.success, out, np.inf)

    @property
    def sums(self) -> dict:
        """The kernel's sums of theta^2, |theta| and t |theta| per rollout (see
        :func:`analysis.metrics.error_measure`)."""
        return {"sq": self.stats[:, ST_SUM_TH2], "abs": self.stats[:, ST_SUM_ABS_TH],
                "t_abs": self.stats[:, ST_SUM_T_ABS_TH]}

    @property
    def rmse(self) -> np.ndarray:
        """Paper's RMSE of theta over the N recorded states (inf for failed rollouts)."""
        return self.error("rmse")

    @property
    def mae(self) -> np.ndarray:
        """Mean absolute theta over the N recorded states (inf for failed rollouts)."""
        return self.error("mae")

    @property
    def tail_max_abs_theta(self) -> np.ndarray:
        """Largest wrapped ``|theta|`` (rad) over the last :data:`BALANCE_WINDOW` seconds'
        states (of those reached: 0 when a rollout stopped before the window)."""
        return self.stats[:, ST_TAIL_MAX_ABS_TH]

    @property
    def max_abs_x(self) -> np.ndarray:
        """Largest ``|x|`` (m) over each rollout, ``s0`` included."""
        return self.stats[:, ST_MAX_ABS_X]

    @property
    def peak_force(self) -> np.ndarray:
        """Largest applied ``|u|`` (N) of each rollout."""
        return self.stats[:, ST_MAX_ABS_U]

    @property
    def settling_time(self) -> np.ndarray:
        """2 % settling time of theta (s), as :func:`analysis.metrics.settling_time` with
        the reference ``|theta_0|``: ``inf`` when it never settles or the rollout stopped,
        NaN where ``theta_0 = 0`` (that definition then needs the peak, which the kernel does
        not keep)."""
        last = self.stats[:, ST_LAST_OUTSIDE]
        n = self.t.size - 1
        out = np.where(last < 0, 0.0, (last + 1) * self.dt)
        out = np.where((last >= n) | ~self.success, np.inf, out)
        return np.where(self.s0[:, 2] == 0.0, np.nan, out)

    @property
    def final_state(self) -> np.ndarray:
        """State when each rollout ended, (n, 4)."""
        return self.stats[:, ST_X:ST_THD + 1]

    def trajectory(self, i: int) -> Trajectory:
        """Rollout ``i`` as a :class:`Trajectory` (needs ``record=True``)."""
        if self.s is None:
            raise ValueError("trajectory() needs a batch run with record=True")
        m = int(self.n_done[i])
        return Trajectory(t=self.t[:m + 1], s=self.s[i, :m + 1], u=self.u[i, :m],
                          success=bool(self.success[i]), message=self.messages[i], dt=self.dt)


def _as_rows(name, a, width, n=None):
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


def _run(plant, law, G, s0, t_final, dt, integrator, theta_limit, record, parallel,
         params=None):
    """Run ``law`` with the gain rows ``G`` from the initial states ``s0`` on the plant rows
    ``params``; rows of one are shared."""
    s0_rows = _as_rows("s0", s0, 4)
    _, n_steps, icode, limit = check_run(plant, s0_rows[0], t_final, dt, integrator,
                                         theta_limit)
    ratio = sample_ratio(law.sample_time, dt)
    P, flim, fcode = _param_rows(plant, params)
    counts = {"gains": G.shape[0], "s0": s0_rows.shape[0], "params": P.shape[0]}
    n = max(counts.values())
    bad = {k: v for k, v in counts.items() if v not in (1, n)}
    if bad:
        raise ValueError("gains, s0 and params must have the same number of rows, or one row "
                         f"to share; got {counts}")
    G = np.ascontiguousarray(np.broadcast_to(G, (n, G.shape[1])))
    S0 = np.ascontiguousarray(np.broadcast_to(s0_rows, (n, 4)))
    record = check_bool("record", record)
    parallel = check_optional_bool("parallel", parallel)
    if record:
        check_memory(n, n_steps, 40, "record",
                     "use record=False, fewer rollouts or fewer steps")
        S = np.empty((n, n_steps + 1, 4))
        U = np.empty((n, n_steps))
    else:
        S = np.empty((1, 1, 4))
        U = np.empty((1, 1))
    stats = np.empty((n, N_STATS))
    if parallel is None:
        parallel = n >= 4
    serial_k, parallel_k = _kernels(law)
    fn = parallel_k if parallel else serial_k
    rows = np.arange(n) if record else np.zeros(n, dtype=np.int64)
    opts = np.array(law.options, dtype=float)
    flim = np.minimum(flim, MAGNITUDE_LIMIT)
    P = np.ascontiguousarray(np.broadcast_to(P, (n, P.shape[1]))) if P.shape[0] > 1 else P
    flim = np.ascontiguousarray(np.broadcast_to(flim, (n,))) if flim.shape[0] > 1 else flim
    tail_from = balance_window_start(n_steps, dt)
    chunk = max(1, CHUNK_STEPS // n_steps)      # rows per call: Ctrl-C is seen in between
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        Pa = P if P.shape[0] == 1 else P[a:b]
        fa = flim if flim.shape[0] == 1 else flim[a:b]
        fn(S0[a:b], G[a:b], opts, n_steps, float(dt), Pa, fcode, icode, ratio, fa, limit,
           tail_from, SETTLING_BAND, S, U, rows[a:b], record, stats[a:b])
    status = stats[:, ST_STATUS].astype(int)
    return BatchResult(t=np.arange(n_steps + 1) * float(dt), s=S if record else None,
                       u=U if record else None, gains=G, s0=S0, success=status == 0,
                       status=status, n_done=stats[:, ST_DONE].astype(int), stats=stats,
                       dt=float(dt))


def simulate_pid_batch(plant, gains, s0, t_final=15.0, dt=1e-3, integrator="paper", *,
                       pid=None, params=None, theta_limit=None, record=True,
                       parallel=None) -> BatchResult:
    """Roll the PID out for many gain sets and/or initial states in one compiled call.

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,) or (n, 3)
        ``(kp, ki, kd)`` rows.
    s0 : array_like, shape (4,) or (n, 4)
        Initial states; a single row is shared by all gain sets (and vice versa).
    t_final, dt, integrator, theta_limit
        As in :func:`analysis.simulate`.
    pid : PID or None
        Template for every option other than the gains (sample time, filter, limits,
        anti-windup, set-point, measured index, wrapping); default ``PID(0, 0, 0, dt=dt)``.
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared); default ``plant.params``. Every row must use
        the same friction model.
    record : bool
        Keep the states and forces (False: only the running statistics, much less memory).
    parallel : bool or None
        Spread rollouts over the cores (default: when there are 4 or more).
    """
    check_timing(t_final, dt)                  # before the template's sample time uses dt
    G = _as_rows("gains", gains, 3)
    if pid is None:
        pid = PID(0.0, 0.0, 0.0, dt=dt)
    if not isinstance(pid, PID):
        raise TypeError(f"pid must be a PID template, got {type(pid).__name__}")
    # the back-calculation gain goes with each row: its default follows that row's gains
    if pid.tracking_gain_is_default:
        kb = [default_tracking_gain(*row) for row in G]
        if pid.anti_windup == "back-calculation" and not all(map(math.isfinite, kb)):
            raise ValueError("gains give no finite default tracking_gain (Kp/Ki underflows); "
                             "give the pid template an explicit tracking_gain")
        kb = [v if math.isfinite(v) else 0.0 for v in kb]
    else:
        kb = [pid.tracking_gain] * G.shape[0]
    res = _run(plant, pid.compiled_law(), np.column_stack([G, kb]), s0, t_final, dt,
               integrator, theta_limit, record, parallel, params)
    return replace(res, gains=res.gains[:, :3])


def simulate_feedback_batch(plant, K, s0, t_final=15.0, dt=1e-3, integrator="paper", *,
                            s_ref=None, u_ref=0.0, controller_dt=None, params=None,
                            theta_limit=None, record=True, parallel=None) -> BatchResult:
    """Roll out linear state feedback ``u = u_ref - K (s - s_ref)`` (the angle deviation
    wrapped to ``[-pi, pi)``), for many gain rows ``K`` (n, 4) and/or initial states.

    Parameters
    ----------
    plant : CartPole
    K : array_like, shape (4,) or (n, 4)
        Gain rows.
    s0 : array_like, shape (4,) or (n, 4)
        Initial states.
    t_final, dt, integrator, theta_limit, record, parallel
        As in :func:`simulate_pid_batch`.
    s_ref : array_like of 4 or None
        Reference state (default 0).
    u_ref : float
        Feed-forward force.
    controller_dt : float or None
        Sample time of the law (``None``: every plant step).
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared), as in :func:`simulate_pid_batch`.
    """
    check_timing(t_final, dt)                  # before controller_dt is compared with dt
    G = _as_rows("K", K, 4)
    ref = np.zeros(4) if s_ref is None else _as_rows("s_ref", s_ref, 4)[0]
    u0 = check_real("u_ref", u_ref)
    law = state_feedback_compiled_law(G[0], ref, u0, controller_dt)
    return _run(plant, law, G, s0, t_final, dt, integrator, theta_limit, record, parallel,
                params)


def _simulate_row(args):
    """One generic rollout for :func:`rollout_batch` (top level: picklable for processes)."""
    from .harness import simulate

    plant, controller, s0, t_final, dt, integrator, theta_limit = args
    return simulate(plant, controller, s0, t_final, dt, integrator, theta_limit=theta_limit,
                    record_info=False)


def balance_window_start(n_steps, dt) -> int:
    """First state index of the closing :data:`BALANCE_WINDOW`: the last
    ``round(BALANCE_WINDOW / dt)`` states (at least state 1). The one convention of the
    success test (:func:`analysis.compare.success`), the kernels and the generic path.

    Parameters
    ----------
    n_steps : int
        Steps of the run (states ``0 .. n_steps``).
    dt : float
        Step (s).
    """
    return max(1, n_steps - int(round(BALANCE_WINDOW / dt)) + 1)


def _stats_of(traj, n_steps) -> np.ndarray:
    """The kernel's statistics vector of a generic trajectory."""
    st = np.zeros(N_STATS)
    th = traj.s[1:, 2]
    tail = traj.s[balance_window_start(n_steps, traj.dt):, 2]
    st[ST_TAIL_MAX_ABS_TH] = max((abs(wrap_angle(a)) for a in tail), default=0.0)
    outside = np.nonzero(np.abs(traj.s[:, 2]) > SETTLING_BAND * abs(traj.s[0, 2]))[0]
    st[ST_LAST_OUTSIDE] = outside[-1] if outside.size else -1
    st[ST_DONE] = traj.n_steps
    st[ST_STATUS] = int(traj.meta.get("status", 0 if traj.success else 1))
    st[ST_SUM_TH2] = np.sum(th * th)
    st[ST_SUM_ABS_TH] = np.sum(np.abs(th))
    st[ST_SUM_T_ABS_TH] = np.sum(traj.t[1:] * np.abs(th))
    st[ST_SUM_U2] = np.sum(traj.u * traj.u)
    st[ST_MAX_ABS_U] = np.max(np.abs(traj.u)) if traj.u.size else 0.0
    st[ST_MAX_ABS_X] = np.max(np.abs(traj.s[:, 0]))
    st[ST_X:ST_THD + 1] = traj.s[-1]
    return st


def rollout_batch(plant, controller, s0, t_final=15.0, dt=1e-3, integrator="paper", *,
                  gains=None, params=None, theta_limit=None, record=True, parallel=None,
                  executor=None) -> BatchResult:
    """Many rollouts of one controller: the fused kernel where it offers a compiled law,
    else :func:`analysis.simulate` per row.

    Parameters
    ----------
    plant : CartPole
    controller : Controller
        Any controller. One that offers ``compiled_law()`` (PID, LQR without integral
        action, ...) runs in the fused compiled kernel; any other runs through the generic
        harness, one :func:`analysis.simulate` per row, in parallel processes when
        ``parallel`` (default: 4 or more rows).
    s0 : array_like, shape (4,) or (n, 4)
        Initial states.
    t_final, dt, integrator, theta_limit, record
        As in :func:`simulate_pid_batch`.
    gains : array_like (n, k) or None
        Rows replacing the law's own gains (the fused path only; ``k`` as the law's).
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared).
    parallel : bool or None
        Use both cores (threads in the kernel, processes for the generic path).
    executor : concurrent.futures.Executor or None
        Generic path only: where the rows run (default: a local process pool when parallel).

    Returns
    -------
    BatchResult
        ``gains`` holds the law's gain rows (fused) or an empty column (generic).
    """
    from plant import CartPole

    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
    check_timing(t_final, dt)
    law = compiled_law_of(controller)
    if law is not None:
        G = _as_rows("gains", law.gains if gains is None else gains, law.gains.size)
        return _run(plant, law, G, s0, t_final, dt, integrator, theta_limit, record, parallel,
                    params)
    if gains is not None:
        raise ValueError("gains: this controller offers no compiled law, so a batch cannot "
                         "replace its gains; build one controller per gain set")
    s0_rows = _as_rows("s0", s0, 4)
    _, n_steps, _, _ = check_run(plant, s0_rows[0], t_final, dt, integrator, theta_limit)
    P_rows = [plant.params] if params is None else _param_list(params)
    n = max(len(P_rows), s0_rows.shape[0])
    if {len(P_rows), s0_rows.shape[0]} - {1, n}:
        raise ValueError("s0 and params must have the same number of rows, or one row to "
                         f"share; got {s0_rows.shape[0]} and {len(P_rows)}")
    jobs = [(plant if params is None else CartPole(P_rows[j % len(P_rows)]), controller,
             s0_rows[j % s0_rows.shape[0]], t_final, dt, integrator, theta_limit)
            for j in range(n)]
    if parallel is None:
        parallel = n >= 4
    if executor is not None:
        trajs = list(executor.map(_simulate_row, jobs))
    elif parallel:
        import os
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(n, os.cpu_count() or 1)) as pool:
            trajs = list(pool.map(_simulate_row, jobs, chunksize=max(1, n // 8)))
    else:
        trajs = [_simulate_row(job) for job in jobs]
    stats = np.array([_stats_of(tr, n_steps) for tr in trajs])
    S = U = None
    if record:
        S = np.full((n, n_steps + 1, 4), np.nan)
        U = np.full((n, n_steps), np.nan)
        for j, tr in enumerate(trajs):
            S[j, :tr.s.shape[0]] = tr.s
            U[j, :tr.u.shape[0]] = tr.u
    status = stats[:, ST_STATUS].astype(int)
    return BatchResult(t=np.arange(n_steps + 1) * float(dt), s=S, u=U, gains=np.zeros((n, 0)),
                      s0=np.ascontiguousarray(np.broadcast_to(s0_rows, (n, 4))),
                       success=status == 0, status=status,
                       n_done=stats[:, ST_DONE].astype(int), stats=stats, dt=float(dt))


def _param_list(params) -> list:
    from plant import PlantParams

    if isinstance(params, PlantParams):
        return [params]
    _param_rows(None, params)          # the same validation as the fused path
    return list(params)
