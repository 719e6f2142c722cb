"""Fused compiled rollouts: plant + PID, or plant + linear state feedback, batched.

One compiled loop runs the plant's step kernel (:func:`plant.dynamics.step_kernel`) and the
controller law in place, over many gain sets and initial states per call, optionally on both
cores. It computes the common metrics on the fly, so tuning and Monte Carlo need not keep the
trajectories. It uses the same compiled physics and the same PID law
(:func:`controllers.pid.pid_law`) as the generic harness, and a test proves the two paths give
the same trajectory.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np

from controllers import pid as _pid
from controllers.pid import MEMORY0, PID, default_tracking_gain, pid_law_kernel
from controllers.pid import wrap_kernel as _wrap
from plant import dynamics as _dynamics
from plant._kernel_cache import invalidate_stale
from plant import validation as _validation
from plant.validation import (MAGNITUDE_LIMIT, check_bool, check_optional_bool, check_real,
                              real_array)
from plant.dynamics import step_kernel

from .simulate import (MAX_STEPS, STATUS_MESSAGES, check_memory, check_run, check_timing,
                       sample_ratio)
from .trajectory import Trajectory

KIND_PID = 0
KIND_FEEDBACK = 1

# layout of the per-rollout statistics vector
(ST_DONE, ST_STATUS, ST_SUM_TH2, ST_SUM_ABS_TH, ST_SUM_T_ABS_TH, ST_SUM_U2, ST_MAX_ABS_U,
 ST_MAX_ABS_X, ST_X, ST_XD, ST_TH, ST_THD) = range(12)
N_STATS = 12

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


def _rollout(s0, gains, kind, opts, n_steps, dt, p, friction, integrator, ratio, force_limit,
             theta_limit, S, U, record, stats):
    """One rollout; writes ``stats`` (and ``S``, ``U`` when ``record``)."""
    x = s0[0]
    xd = s0[1]
    th = s0[2]
    thd = s0[3]
    ax = 0.0
    ath = 0.0
    mem = MEMORY0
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
    status = 0
    done = n_steps
    hold = 0
    midx = int(opts[8])
    pwq, pwf, pwbuf = _pw_start(n_steps, 2)
    pwn = 0
    for k in range(n_steps):
        if hold == 0:
            hold = ratio
            if kind == 0:
                if midx == 2:
                    y = th
                elif midx == 0:
                    y = x
                elif midx == 1:
                    y = xd
                else:
                    y = thd
                e = y - opts[7]
                if opts[9] != 0.0:
                    e = _wrap(e)
                res = pid_law_kernel(e, y, mem, gains[0], gains[1], gains[2], opts[0], opts[1],
                                     opts[2], opts[3], int(opts[4]), gains[3], int(opts[6]))
                uc = res[0]
                mem = res[5]
            else:
                uc = (opts[4] - gains[0] * (x - opts[0]) - gains[1] * (xd - opts[1])
                      - gains[2] * _wrap(th - opts[2]) - gains[3] * (thd - opts[3]))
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


_rollout_kernel = numba.njit(cache=True, nogil=True)(_rollout)


def _batch(S0, G, kind, opts, n_steps, dt, p, friction, integrator, ratio, force_limit,
           theta_limit, S, U, rows, record, stats):
    for j in numba.prange(G.shape[0]):
        _rollout_kernel(S0[j], G[j], kind, opts, n_steps, dt, p, friction, integrator, ratio,
                        force_limit, theta_limit, S[rows[j]], U[rows[j]], record, stats[j])


_batch_serial = numba.njit(cache=True, nogil=True)(_batch)
_batch_parallel = numba.njit(cache=True, nogil=True, parallel=True)(_batch)
# these kernels inline the physics and the PID law: recompile when either source changes
invalidate_stale("analysis.batch", [_rollout_kernel, _batch_serial, _batch_parallel],
                 [__file__, _dynamics.__file__, _pid.__file__, _validation.__file__])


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
        ``np.sum`` over the recorded array to the bit).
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

    @property
    def rmse(self) -> np.ndarray:
        """Paper's RMSE of theta over the N recorded states (inf for failed rollouts)."""
        n = self.t.size - 1
        out = np.sqrt(self.stats[:, ST_SUM_TH2] / n)
        return np.where(self.success, out, np.inf)

    @property
    def mae(self) -> np.ndarray:
        """Mean absolute theta over the N recorded states (inf for failed rollouts)."""
        n = self.t.size - 1
        return np.where(self.success, self.stats[:, ST_SUM_ABS_TH] / n, np.inf)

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


def _run(plant, G, kind, opts, s0, t_final, dt, integrator, ratio, theta_limit, record,
         parallel):
    s0_rows = _as_rows("s0", s0, 4)
    check_run(plant, s0_rows[0], t_final, dt, integrator, theta_limit)
    n = max(G.shape[0], s0_rows.shape[0])
    if G.shape[0] not in (1, n) or s0_rows.shape[0] not in (1, n):
        raise ValueError(f"gains ({G.shape[0]} rows) and s0 ({s0_rows.shape[0]} rows) must "
                         "have the same number of rows, or one of them a single row")
    G = np.ascontiguousarray(np.broadcast_to(G, (n, G.shape[1])))
    S0 = np.ascontiguousarray(np.broadcast_to(s0_rows, (n, 4)))
    _, n_steps, icode, limit = check_run(plant, S0[0], t_final, dt, integrator, theta_limit)
    record = check_bool("record", record)
    parallel = check_optional_bool("parallel", parallel)
    p = plant.params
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
    fn = _batch_parallel if parallel else _batch_serial
    rows = np.arange(n) if record else np.zeros(n, dtype=np.int64)
    opts = np.asarray(opts, dtype=float)
    flim = min(p.force_limit, MAGNITUDE_LIMIT)
    chunk = max(1, CHUNK_STEPS // n_steps)      # rows per call: Ctrl-C is seen in between
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        fn(S0[a:b], G[a:b], kind, opts, n_steps, float(dt), p.kernel_args(), p.friction_code,
           icode, ratio, flim, limit, S, U, rows[a:b], record, stats[a:b])
    status = stats[:, ST_STATUS].astype(int)
    return BatchResult(t=np.arange(n_steps + 1) * float(dt), s=S if record else None,
                       u=U if record else None, gains=G, s0=S0, success=status == 0,
                       status=status, n_done=stats[:, ST_DONE].astype(int), stats=stats,
                       dt=float(dt))


def simulate_pid_batch(plant, gains, s0, t_final=15.0, dt=1e-3, integrator="paper", *,
                       pid=None, theta_limit=None, record=True, parallel=None) -> BatchResult:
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
    opts = (*pid.kernel_options(), pid.setpoint, pid.measured_index, 1.0 if pid.wrap else 0.0)
    ratio = sample_ratio(pid.dt, dt)
    # the back-calculation gain goes with each row: its default follows that row's gains
    if pid.tracking_gain_is_default:
        kb = [default_tracking_gain(*row) for row in G]
        if pid.anti_windup == "back-calculation" and not all(map(math.isfinite, kb)):
            raise ValueError("gains give no finite default tracking_gain (Kp/Ki underflows); "
                             "give the pid template an explicit tracking_gain")
        kb = [v if math.isfinite(v) else 0.0 for v in kb]
    else:
        kb = [pid.tracking_gain] * G.shape[0]
    res = _run(plant, np.column_stack([G, kb]), KIND_PID, opts, s0, t_final, dt, integrator,
               ratio, theta_limit, record, parallel)
    return replace(res, gains=res.gains[:, :3])


def simulate_feedback_batch(plant, K, s0, t_final=15.0, dt=1e-3, integrator="paper", *,
                            s_ref=None, u_ref=0.0, controller_dt=None, theta_limit=None,
                            record=True, parallel=None) -> BatchResult:
    """Roll out linear state feedback ``u = u_ref - K (s - s_ref)`` (the angle deviation
    wrapped to ``[-pi, pi)``), for many gain rows ``K`` (n, 4) and/or initial states."""
    check_timing(t_final, dt)                  # before controller_dt is compared with dt
    G = _as_rows("K", K, 4)
    ref = np.zeros(4) if s_ref is None else _as_rows("s_ref", s_ref, 4)[0]
    u0 = check_real("u_ref", u_ref)
    opts = (*ref, u0, 0.0, 0.0, 2.0, 1.0)
    ratio = sample_ratio(controller_dt, dt)
    return _run(plant, G, KIND_FEEDBACK, opts, s0, t_final, dt, integrator, ratio, theta_limit,
                record, parallel)
