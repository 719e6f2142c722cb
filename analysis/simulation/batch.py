"""Batched rollouts: many gain rows, initial states and plant rows of one controller.

:func:`rollout_batch` is the one batch entry point for any controller: where the controller
offers a compiled law (:class:`controllers.base.CompiledLaw`) the rows run in the fused
compiled kernel (:mod:`analysis.simulation.fused`), otherwise through :func:`analysis.simulate` row by
row (:func:`rollout_generic`, chunked over :mod:`analysis.common.executors`). Both return a
:class:`BatchResult` with the same per-rollout statistics, so tuning, Monte Carlo and regions
of attraction read them alike. :func:`simulate_pid_batch` and :func:`simulate_feedback_batch`
are the PID's and linear state feedback's shortcuts (gains per row). What every entry point
shares (the integrator, the angle limit, recording, parallelism, the executor) is one
:class:`BatchSettings`.

The same law runs in the controller's own ``__call__``, so the fused path and the generic
harness give the same trajectory (tested bit for bit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from controllers.base import compiled_law_of
from controllers.lqr import state_feedback_compiled_law
from controllers.pid import PID, default_tracking_gain, pid_rollout_law, wrap_angle
from plant.simulator import STATUS_COMPLETED, STATUS_NONFINITE, Loop, check_integrator
from plant.validation import (MAGNITUDE_LIMIT, check_bool, check_optional_bool, check_positive,
                              check_real)
from plant.model import check_plant

from analysis.common import executors as _ex
from analysis.simulation.batch_rows import (_NO_NOISE, _as_rows, _param_list, _param_rows, _plant_rows,
                         _rows_of, _run_constants)
from analysis.simulation.fused import (CHUNK_STEPS, EXACT_SENSING, N_STATS, NOISE_CHUNK_BYTES,
                                       ST_DONE, ST_LAST_OUTSIDE, ST_MAX_ABS_U, ST_MAX_ABS_X,
                                       ST_STATUS, ST_SUM_ABS_TH, ST_SUM_T_ABS_TH, ST_SUM_TH2,
                                       ST_SUM_U2, ST_TAIL_MAX_ABS_TH, ST_END_SPEED, ST_THD, ST_X,
                                       _draw_noise, _sensing_rows, kernel_takes, kernels,
                                       sensing_sensors)
from analysis.simulation.harness import check_memory, check_run, check_reads, check_timing
from plant.simulator import STATUS_MESSAGES
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import BALANCE_TOLERANCE, balance_window_start, end_speed, wrap

__all__ = ["BatchSettings", "BatchResult", "rollout_batch", "rollout_law", "rollout_generic",
           "check_pid_template",
           "simulate_pid_batch", "simulate_feedback_batch", "trajectory_stats",
           "simulate_compiled"]


@dataclass(frozen=True)
class BatchSettings:
    """How a batch of rollouts runs, shared by every batch entry point, validated once.

    Attributes
    ----------
    integrator : str
        Update scheme (:data:`plant.INTEGRATORS`; default the paper's).
    theta_limit : float or None
        Stop a rollout as failed once ``|theta|`` exceeds it (> 0; ``None``: no limit).
    record : bool
        Keep the states and forces (False: only the running statistics, much less memory).
    parallel : bool or None
        Use both cores: threads in the fused kernel, processes for the generic path
        (``None``: when there are 4 or more rollouts).
    executor : None, str, concurrent.futures.Executor, dask.distributed.Client or object with map
        Generic path only: where the rows run (see :mod:`analysis.common.executors`; a string
        is a Dask scheduler address); ``None`` with ``parallel``: a local process pool. The
        fused kernel runs in this process whatever it is.
    """

    integrator: str = "paper"
    theta_limit: float | None = None
    record: bool = True
    parallel: bool | None = None
    executor: object = None

    def __post_init__(self):
        check_integrator(self.integrator)
        if self.theta_limit is not None:
            object.__setattr__(self, "theta_limit",
                               check_positive("theta_limit", self.theta_limit, allow_inf=True))
        object.__setattr__(self, "record", check_bool("record", self.record))
        object.__setattr__(self, "parallel", check_optional_bool("parallel", self.parallel))


def _settings(settings) -> BatchSettings:
    """``settings`` as a :class:`BatchSettings` (``None``: the defaults), or a ``TypeError``."""
    if settings is None:
        return _DEFAULT_SETTINGS
    if not isinstance(settings, BatchSettings):
        raise TypeError("settings must be an analysis.simulation.batch.BatchSettings or None, "
                        f"got {type(settings).__name__}")
    return settings


_DEFAULT_SETTINGS = BatchSettings()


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
    completed : ndarray of bool (n,)
        Rollouts that finished without diverging.
    status : ndarray of int (n,)
        Rollout status, :data:`plant.simulator.STATUS_MESSAGES`: ``STATUS_COMPLETED`` (0),
        ``STATUS_NONFINITE`` (1, non-finite state), ``STATUS_THETA_LIMIT`` (2) or
        ``STATUS_BAD_FORCE`` (3, non-finite command).
    n_done : ndarray of int (n,)
        Steps completed.
    stats : ndarray (n, N_STATS)
        Running sums over the recorded states ``s_1 .. s_done`` (see the ``ST_*`` indices;
        the sums of theta^2 and |theta| add in numpy's pairwise order, so they equal
        ``np.sum`` over the recorded array to the bit), the largest wrapped ``|theta|``
        over the last :data:`BALANCE_WINDOW` seconds and the last state outside the 2 %
        settling band.
    dt : float

    See Also
    --------
    rollout_batch : the batch that returns it
    Trajectory : one rollout's record
    """

    t: np.ndarray
    s: np.ndarray | None
    u: np.ndarray | None
    gains: np.ndarray
    s0: np.ndarray
    completed: np.ndarray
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
        """An error measure of theta per rollout (:data:`analysis.evaluation.metrics.ERROR_MEASURES`),
        ``inf`` for failed rollouts.

        Parameters
        ----------
        name : {"rmse", "mae", "ise", "iae", "itae"}
        """
        from analysis.evaluation.metrics import ERROR_MEASURES, error_measure

        if name not in ERROR_MEASURES:
            raise ValueError(f"name must be one of {', '.join(map(repr, ERROR_MEASURES))}; "
                             f"got {name!r}")
        out = error_measure(name, self.sums, self.t.size - 1, self.dt)
        return np.where(self.completed, out, np.inf)

    @property
    def sums(self) -> dict:
        """The kernel's sums of theta^2, |theta| and t |theta| per rollout (see
        :func:`analysis.evaluation.metrics.error_measure`)."""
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
    def end_speed(self) -> np.ndarray:
        """The cart's mean speed (m/s) over the closing window (0 when a rollout stopped
        before the end): the verdict's settled-cart input,
        :func:`analysis.evaluation.verdict.end_speed`."""
        return self.stats[:, ST_END_SPEED]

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
        """Settling time (s): the time to balance, as :func:`analysis.evaluation.metrics.time_to_balance`
        (wrapped ``|theta|`` below the success tolerance from then on); ``inf`` when it
        never settles or the rollout stopped."""
        last = self.stats[:, ST_LAST_OUTSIDE]
        n = self.t.size - 1
        out = np.where(last < 0, 0.0, (last + 1) * self.dt)
        return np.where((last >= n) | ~self.completed, np.inf, out)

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
                          completed=bool(self.completed[i]), message=self.messages[i],
                          dt=self.dt, meta={"rollout_status": int(self.status[i])})


def rollout_law(plant, law, G, s0, t_final, dt, settings=None, params=None,
                sensing=()) -> "BatchResult":
    """Run a compiled ``law`` in the fused kernel with the gain rows ``G`` from the initial
    states ``s0`` on the plant rows ``params`` (rows of one are shared).

    Parameters
    ----------
    plant : CartPole
    law : controllers.base.CompiledLaw
    G : ndarray (n, k)
        Gain rows (``k`` as ``law.gains``).
    s0, t_final, dt, params
        As in :func:`rollout_batch`.
    settings : BatchSettings or None
        Integrator, angle limit, recording and parallelism (``None``: the defaults); its
        ``executor`` is not used (the kernel runs in this process).
    sensing : sequence
        Per row ``(sensor, seed)``, optionally followed by a ``compute_delay`` (which must be
        ``None``: :func:`kernel_takes`), as
        :func:`rollout_generic` takes them, or empty (the exact state). Each row measures as
        :func:`analysis.simulate` with those arguments would, its noise drawn from the same
        generator in the same order, so the rollouts are the same to the bit.

    Returns
    -------
    BatchResult
    """
    st = _settings(settings)
    s0_rows = _as_rows("s0", s0, 4)
    check_plant(plant)
    n_steps, icode, limit, ratio, tail_from = _run_constants(t_final, dt, st.integrator,
                                                             st.theta_limit, law.sample_time)
    if params is None:
        P, flim, fcode = _plant_rows(plant.params)   # remembered: the kernel only reads P
    else:
        P, flim, fcode = _param_rows(plant, params)
    counts = {"gains": G.shape[0], "s0": s0_rows.shape[0], "params": P.shape[0]}
    if sensing:
        counts["sensing"] = len(sensing)
    n = max(counts.values())
    bad = {k: v for k, v in counts.items() if v not in (1, n)}
    if bad:
        raise ValueError("gains, s0, params and sensing must have the same number of rows, or "
                         f"one row to share; got {counts}")
    SE, seeds = _sensing_rows(sensing, float(dt))
    n_samples = -(-n_steps // ratio)
    G = _rows_of(G, n)
    S0 = _rows_of(s0_rows, n)
    record, parallel = st.record, st.parallel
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
    serial_k, parallel_k = kernels(law) if SE is EXACT_SENSING else kernels(law, sensed=True)
    fn = parallel_k if parallel else serial_k
    rows = np.arange(n) if record else np.zeros(n, dtype=np.int64)
    opts = np.array(law.options, dtype=float)
    flim = np.minimum(flim, MAGNITUDE_LIMIT)
    P = _rows_of(P, n) if P.shape[0] > 1 else P
    flim = _rows_of(flim, n) if flim.shape[0] > 1 else flim
    chunk = max(1, CHUNK_STEPS // n_steps)      # rows per call: Ctrl-C is seen in between
    if seeds is not None:                       # the noise of a call's rows, at most 64 MiB
        chunk = min(chunk, max(1, NOISE_CHUNK_BYTES // (32 * n_samples)))
    no_noise, zrows0 = _NO_NOISE, np.zeros(min(chunk, n), dtype=np.int64)
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        Pa = P if P.shape[0] == 1 else P[a:b]
        fa = flim if flim.shape[0] == 1 else flim[a:b]
        SEa = SE if SE.shape[0] == 1 else SE[a:b]
        Z, zrows = no_noise, zrows0[:b - a]
        if seeds is not None:
            Z, zrows = _draw_noise(seeds, a, b, n_samples)
        fn(S0[a:b], G[a:b], opts, n_steps, float(dt), Pa, fcode, icode, ratio, fa, limit,
           tail_from, BALANCE_TOLERANCE, S, U, rows[a:b], record, stats[a:b], SEa, Z, zrows)
    status = stats[:, ST_STATUS].astype(int)
    return BatchResult(t=_clock(n_steps, float(dt)), s=S if record else None,
                       u=U if record else None, gains=G, s0=S0,
                       completed=status == STATUS_COMPLETED,
                       status=status, n_done=stats[:, ST_DONE].astype(int), stats=stats,
                       dt=float(dt))


@lru_cache(maxsize=32)
def _clock(n_steps, dt) -> np.ndarray:
    """``t = k dt`` for ``k = 0 .. n_steps``, read-only and shared by the results of a run
    (a tuner asks for the same clock thousands of times)."""
    t = np.arange(n_steps + 1) * dt
    t.setflags(write=False)
    return t


def check_pid_template(pid):
    """The compiled law of a PID template, or a ``TypeError`` naming ``pid``: a template is
    any controller whose compiled law (the seam) is :func:`controllers.pid.pid_rollout_law`,
    whose gain rows a PID batch replaces.

    Parameters
    ----------
    pid : object
    """
    law = compiled_law_of(pid)
    if law is None or law.law is not pid_rollout_law:
        raise TypeError("pid must be a PID template (a controller whose compiled law is "
                        f"controllers.pid.pid_rollout_law), got {type(pid).__name__}")
    return law


def simulate_pid_batch(plant, gains, s0, t_final=15.0, dt=1e-3, *, pid=None, params=None,
                       settings=None) -> BatchResult:
    """Roll the PID out for many gain sets and/or initial states in one compiled call.

    Parameters
    ----------
    plant : CartPole
    gains : array_like, shape (3,) or (n, 3)
        ``(kp, ki, kd)`` rows.
    s0 : array_like, shape (4,) or (n, 4)
        Initial states; a single row is shared by all gain sets (and vice versa).
    t_final, dt
        As in :func:`analysis.simulate`.
    pid : PID or None
        Template for every option other than the gains (sample time, filter, limits,
        anti-windup, set-point, measured index, wrapping); default ``PID(0, 0, 0, dt=dt)``.
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared); default ``plant.params``. Every row must use
        the same friction model.
    settings : BatchSettings or None
        Integrator, angle limit, recording and parallelism (``None``: the defaults).

    See Also
    --------
    rollout_batch : the batch entry point for any controller
    simulate_feedback_batch : the same for state feedback
    tune_pid : searches gains with it
    """
    st = _settings(settings)
    _run_constants(t_final, dt, st.integrator, st.theta_limit, None)  # before the template uses dt
    G = _as_rows("gains", gains, 3)
    if pid is None:
        pid, law = _default_pid(float(dt))
    else:
        law = check_pid_template(pid)
    # the back-calculation gain goes with each row: its default follows that row's gains
    if pid.tracking_gain_is_default:
        kb = [default_tracking_gain(*row) for row in G.tolist()]
        if pid.anti_windup == "back-calculation" and not all(map(math.isfinite, kb)):
            raise ValueError("gains give no finite default tracking_gain (Kp/Ki underflows); "
                             "give the pid template an explicit tracking_gain")
        kb = [v if math.isfinite(v) else 0.0 for v in kb]
    else:
        kb = [pid.tracking_gain] * G.shape[0]
    rows = np.array([[*g, b] for g, b in zip(G.tolist(), kb)])
    res = rollout_law(plant, law, rows, s0, t_final, dt, st, params)
    object.__setattr__(res, "gains", res.gains[:, :3])     # our own fresh result
    return res


@lru_cache(maxsize=16)
def _default_pid(dt):
    """The default PID template of a batch at the plant step ``dt`` and its compiled law."""
    pid = PID(0.0, 0.0, 0.0, dt=dt)
    return pid, pid.compiled_law()


def simulate_feedback_batch(plant, K, s0, t_final=15.0, dt=1e-3, *, s_ref=None, u_ref=0.0,
                            controller_dt=None, params=None, settings=None) -> BatchResult:
    """Roll out linear state feedback ``u = u_ref - K (s - s_ref)`` (the angle deviation
    wrapped to ``[-pi, pi)``), for many gain rows ``K`` (n, 4) and/or initial states.

    Parameters
    ----------
    plant : CartPole
    K : array_like, shape (4,) or (n, 4)
        Gain rows.
    s0 : array_like, shape (4,) or (n, 4)
        Initial states.
    t_final, dt, settings
        As in :func:`simulate_pid_batch`.
    s_ref : array_like of 4 or None
        Reference state (default 0).
    u_ref : float
        Feed-forward force.
    controller_dt : float or None
        Sample time of the law (``None``: every plant step).
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared), as in :func:`simulate_pid_batch`.

    See Also
    --------
    rollout_batch : the batch entry point for any controller
    simulate_pid_batch : the same for PID gains
    """
    st = _settings(settings)
    check_timing(t_final, dt)                  # before controller_dt is compared with dt
    G = _as_rows("K", K, 4)
    ref = np.zeros(4) if s_ref is None else _as_rows("s_ref", s_ref, 4)[0]
    u0 = check_real("u_ref", u_ref)
    law = state_feedback_compiled_law(G[0], ref, u0, controller_dt)
    return rollout_law(plant, law, G, s0, t_final, dt, st, params)


def trajectory_stats(traj, n_steps) -> np.ndarray:
    """The fused kernel's statistics vector (``ST_*``) of a generic trajectory.

    Parameters
    ----------
    traj : Trajectory
    n_steps : int
        Steps the run was asked for (the balance window is counted back from there).
    """
    st = np.zeros(N_STATS)
    th = traj.s[1:, 2]
    tail = traj.s[balance_window_start(n_steps, traj.dt):, 2]
    # the kernel's own wrap (controllers.pid.wrap_angle), so both paths agree to the bit
    st[ST_TAIL_MAX_ABS_TH] = max((abs(wrap_angle(a)) for a in tail), default=0.0)
    st[ST_END_SPEED] = end_speed(traj, n_steps)
    outside = np.nonzero(~(np.abs(wrap(traj.s[:, 2])) < BALANCE_TOLERANCE))[0]
    st[ST_LAST_OUTSIDE] = outside[-1] if outside.size else -1
    st[ST_DONE] = traj.n_steps
    fallback = STATUS_COMPLETED if traj.completed else STATUS_NONFINITE
    st[ST_STATUS] = int(traj.meta.get("rollout_status", fallback))
    st[ST_SUM_TH2] = np.sum(th * th)
    st[ST_SUM_ABS_TH] = np.sum(np.abs(th))
    st[ST_SUM_T_ABS_TH] = np.sum(traj.t[1:] * np.abs(th))
    st[ST_SUM_U2] = np.sum(traj.u * traj.u)
    st[ST_MAX_ABS_U] = np.max(np.abs(traj.u)) if traj.u.size else 0.0
    st[ST_MAX_ABS_X] = np.max(np.abs(traj.s[:, 0]))
    st[ST_X:ST_THD + 1] = traj.s[-1]
    return st


_stats_of = trajectory_stats


@dataclass(frozen=True)
class GenericChunk:
    """Rows of the generic path that one task runs: one controller, one copy per task.

    Attributes
    ----------
    plant : CartPole
        The plant of rows without their own parameters.
    controller : Controller or None
        The controller (reset before each row); ``None`` to build it with ``factory``.
    factory : callable or None
        ``factory(plant) -> Controller``, called once in the task on ``plant`` (a controller
        designed on the nominal plant, in the worker).
    s0 : ndarray (k, 4)
    params : tuple of PlantParams or None
        One plant per row, or ``None`` (``plant`` for all).
    sensing : tuple
        Per row ``(sensor, seed)`` of :func:`analysis.simulate`, optionally followed by its
        ``compute_delay``, or empty (exact, undelayed measurements).
    t_final, dt : float
    integrator : str
    theta_limit : float or None
    n_steps : int
        ``ceil(t_final / dt)``.
    record : bool
        Also return the trajectories.
    """

    plant: object
    controller: object
    factory: object
    s0: np.ndarray
    params: tuple | None
    sensing: tuple
    t_final: float
    dt: float
    integrator: str
    theta_limit: float | None
    n_steps: int
    record: bool


def run_generic_chunk(chunk: GenericChunk):
    """Worker side: ``(stats (k, N_STATS), trajectories or None)`` of a chunk's rows.

    Parameters
    ----------
    chunk : GenericChunk
    """
    from plant import CartPole

    from analysis.simulation.harness import simulate

    ctrl = chunk.controller if chunk.factory is None else chunk.factory(chunk.plant)
    stats, trajs = [], []
    for j in range(chunk.s0.shape[0]):
        p = chunk.plant if chunk.params is None else CartPole(chunk.params[j])
        entry = tuple(chunk.sensing[j]) if chunk.sensing else (None, None)
        sensor, seed, lag = (entry + (None,))[:3]
        tr = simulate(p, ctrl, chunk.s0[j], chunk.t_final, chunk.dt, chunk.integrator,
                      sensor=sensor, seed=seed,
                      loop=Loop(compute_delay=lag, theta_limit=chunk.theta_limit),
                      record_info=False)
        stats.append(trajectory_stats(tr, chunk.n_steps))
        if chunk.record:
            trajs.append(tr)
    return np.array(stats).reshape(-1, N_STATS), (trajs if chunk.record else None)


def rollout_generic(plant, controller, s0, t_final=15.0, dt=1e-3, *, factory=None,
                    params=None, sensing=(), settings=None) -> "BatchResult":
    """Many rollouts through :func:`analysis.simulate`, one per row, in chunks.

    Parameters
    ----------
    plant : CartPole
    controller : Controller or None
        Any controller (``None`` with ``factory``).
    s0 : array_like, shape (4,) or (n, 4)
    t_final, dt
        As in :func:`rollout_batch`.
    factory : callable or None
        Build the controller in each task, ``factory(plant)``, instead of shipping one.
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared).
    sensing : sequence
        Per row ``(sensor, seed)`` (a :class:`plant.Sensor` or ``None`` for the exact state,
        and the seed of its noise), optionally followed by a ``compute_delay``
        (:func:`analysis.simulate`'s arguments), or empty.
    settings : BatchSettings or None
        Integrator, angle limit, recording, parallelism (worker processes, by default for 4
        or more rows) and the executor the chunks run on (``None``: the defaults).

    Returns
    -------
    BatchResult
        ``gains`` is an empty column.
    """
    st = _settings(settings)
    integrator, theta_limit, record = st.integrator, st.theta_limit, st.record
    parallel, executor = st.parallel, st.executor
    s0_rows = _as_rows("s0", s0, 4)
    _, n_steps, _, _ = check_run(plant, s0_rows[0], t_final, dt, integrator, theta_limit)
    P_rows = None if params is None else _param_list(params)
    n_p = 1 if P_rows is None else len(P_rows)
    n = max(n_p, s0_rows.shape[0], len(sensing) or 1)
    if {n_p, s0_rows.shape[0]} - {1, n}:
        raise ValueError("s0 and params must have the same number of rows, or one row to "
                         f"share; got {s0_rows.shape[0]} and {n_p}")
    if sensing and len(sensing) != n:
        raise ValueError(f"sensing must have one (sensor, seed) per row "
                         f"({n}), got {len(sensing)}")
    if record:
        check_memory(n, n_steps, 40, "record", "use record=False, fewer rollouts or fewer steps")
    S0 = np.ascontiguousarray(np.broadcast_to(s0_rows, (n, 4)))
    rows_p = None if P_rows is None else tuple(P_rows[j % n_p] for j in range(n))
    if parallel is None:
        parallel = n >= 4

    def chunk(a, b):
        return GenericChunk(plant, controller if factory is None else None, factory,
                            S0[a:b], None if rows_p is None else rows_p[a:b],
                            tuple(sensing[a:b]), t_final, dt, integrator, theta_limit,
                            n_steps, record)

    if parallel or executor is not None:
        kind, ex = _ex.resolve(executor)
        try:
            size = _ex.chunk_size(n, _ex.n_workers(kind, ex), per_worker=4)
            bounds = _ex.chunk_bounds(n, size)
            parts, lost = _ex.run_chunks(run_generic_chunk, [chunk(a, b) for a, b in bounds],
                                         ex, kind=kind)
        finally:
            if isinstance(executor, str):       # a scheduler address: our own client
                ex.close()
        if lost:
            raise RuntimeError(f"rollout_batch: {len(lost)} of {len(bounds)} chunks were lost "
                               f"with their worker ({', '.join(sorted(set(lost.values())))})")
    else:
        parts = [run_generic_chunk(chunk(0, n))]
    stats = np.concatenate([p[0] for p in parts])
    S = U = None
    if record:
        trajs = [tr for p in parts for tr in p[1]]
        S = np.full((n, n_steps + 1, 4), np.nan)
        U = np.full((n, n_steps), np.nan)
        for j, tr in enumerate(trajs):
            S[j, :tr.s.shape[0]] = tr.s
            U[j, :tr.u.shape[0]] = tr.u
    status = stats[:, ST_STATUS].astype(int)
    return BatchResult(t=np.arange(n_steps + 1) * float(dt), s=S, u=U, gains=np.zeros((n, 0)),
                       s0=S0, completed=status == STATUS_COMPLETED, status=status,
                       n_done=stats[:, ST_DONE].astype(int), stats=stats, dt=float(dt))


def rollout_batch(plant, controller, s0, t_final=15.0, dt=1e-3, *, gains=None, params=None,
                  sensing=(), settings=None) -> BatchResult:
    """Many rollouts of one controller: the fused kernel where it offers a compiled law,
    else :func:`analysis.simulate` per row.

    Parameters
    ----------
    plant : CartPole
    controller : Controller
        Any controller. One that offers ``compiled_law()`` (PID, LQR without integral
        action, ...) runs in the fused compiled kernel; any other runs through the generic
        harness, one :func:`analysis.simulate` per row (:func:`rollout_generic`), in
        parallel processes when ``settings.parallel`` (default: 4 or more rows).
    s0 : array_like, shape (4,) or (n, 4)
        Initial states.
    t_final, dt
        As in :func:`simulate_pid_batch`.
    gains : array_like (n, k) or None
        Rows replacing the law's own gains (the fused path only; ``k`` as the law's).
    params : PlantParams, sequence of PlantParams, or None
        One plant per rollout (or one shared).
    sensing : sequence
        Per row ``(sensor, seed)`` (a :class:`plant.Sensor` or ``None`` for the exact state,
        and the seed of its noise), optionally followed by a ``compute_delay``
        (:func:`analysis.simulate`'s arguments), one per rollout or one
        shared (each rollout then draws from its own generator with that seed), or empty:
        the exact state. The fused kernel applies the measurement (:func:`kernel_takes`:
        anything but a computation delay), its noise drawn as :func:`analysis.simulate`
        draws it, so both paths give the same rollouts to the bit.
    settings : BatchSettings or None
        Integrator, angle limit, recording, parallelism (threads in the kernel, processes for
        the generic path) and the generic path's executor (``None``: the defaults).

    Returns
    -------
    BatchResult
        ``gains`` holds the law's gain rows (fused) or an empty column (generic).

    See Also
    --------
    simulate : one rollout of any controller
    simulate_pid_batch : PID gains in the fused kernel
    simulate_feedback_batch : state-feedback gains in the fused kernel
    BatchResult : the record it returns
    """
    settings = _settings(settings)
    check_plant(plant)
    check_timing(t_final, dt)
    sensing = tuple(sensing)
    for sensor in {id(sn): sn for sn in sensing_sensors(sensing, dt)}.values():
        check_reads(controller, sensor)          # before any work, on either path
    law = compiled_law_of(controller)
    if law is not None and kernel_takes(sensing):
        G = _as_rows("gains", law.gains if gains is None else gains, law.gains.size)
        return rollout_law(plant, law, G, s0, t_final, dt, settings, params, sensing)
    if gains is not None:
        raise ValueError("gains: this controller offers no compiled law (or the sensing has "
                         "a compute_delay), so a batch cannot replace its gains; build one "
                         "controller per gain set")
    if len(sensing) == 1:
        sensing = sensing * max(_as_rows("s0", s0, 4).shape[0],
                                1 if params is None else len(_param_list(params)))
    return rollout_generic(plant, controller, s0, t_final, dt, params=params, sensing=sensing,
                           settings=settings)


def simulate_compiled(plant, controller, s0, t_final, dt=1e-3, integrator="paper", *,
                      sensor=None, seed=None, loop=None):
    """:func:`analysis.simulate` with ``record_info=False``, run in the fused kernel for a
    controller that offers a compiled law: the same ``t``, ``s``, ``u``, completion and
    message to the bit, its measurement drawn as the harness draws it; ``info`` is empty (the
    kernel records no diagnostics) and ``meta["path"]`` is ``"fused"``.

    Parameters
    ----------
    plant, controller, s0, t_final, dt, integrator, sensor, seed
        As in :func:`analysis.simulate`.
    loop : plant.simulator.Loop or None
        As in :func:`analysis.simulate`, with no disturbance and no compute delay (the
        fused kernel has neither): its ``theta_limit`` alone.

    Raises
    ------
    ValueError
        For a ``loop`` with a disturbance or a compute delay, or a bad argument (as
        :func:`analysis.simulate`).

    Returns
    -------
    Trajectory or None
        ``None`` when the controller offers no compiled law (run :func:`analysis.simulate`).
    """
    loop = Loop() if loop is None else loop
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a plant.simulator.Loop or None, got "
                        f"{type(loop).__name__}")
    if loop.disturbance is not None or loop.compute_delay is not None:
        raise ValueError("loop: the fused kernel runs no disturbance and no compute_delay; "
                         "run analysis.simulate")
    if compiled_law_of(controller) is None:
        return None
    res = rollout_batch(plant, controller, s0, t_final, dt, sensing=[(sensor, seed)],
                        settings=BatchSettings(integrator=integrator,
                                               theta_limit=loop.theta_limit, record=True,
                                               parallel=False))
    m, status = int(res.n_done[0]), int(res.status[0])
    msg = STATUS_MESSAGES[status] + (f" at t = {m * dt:.6g} s" if status else "")
    meta = {"integrator": integrator, "plant": plant.params.name, "rollout_status": status,
            "controller": repr(controller), "path": "fused"}
    if sensor is not None:
        meta["sensor"] = sensor.name
    return Trajectory(t=np.arange(m + 1) * dt, s=res.s[0, :m + 1], u=res.u[0, :m],
                      completed=status == STATUS_COMPLETED, message=msg, dt=dt, meta=meta)
