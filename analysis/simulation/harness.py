"""The generic rollout harness: any :class:`controllers.Controller` on a :class:`plant.CartPole`.

One loop of four parts, each usable on its own: a :class:`plant.Sensor` measures the state,
the controller maps ``(t, y)`` to a force, the plant's one compiled step
(:func:`plant.simulator.advance`, with the arguments of a :class:`plant.Simulator`) moves the
plant, and the harness records. The harness owns the clock, the zero-order hold between
controller samples, the measurement delay (it keeps the history the sensor is handed),
disturbance forces and all history. A controller that declares ``reads`` (the state names it
needs; absent = the full state) is checked against the sensor before any work
(:func:`check_reads`); ``last_info`` is optional (absent: no diagnostics).

Limits (checked before any work, by every rollout path)
-------------------------------------------------------
* :data:`MAX_STEPS`: at most 10 000 000 plant steps per rollout (``ceil(t_final / dt)``; e.g.
  10 000 s at dt = 1 ms). A compiled rollout of that length takes well under a second, so a
  batch split into chunks (:mod:`analysis.simulation.batch`) notices Ctrl-C between chunks.
* :data:`MAX_RECORD_BYTES`: the arrays a run keeps (states, forces, diagnostics) may take at
  most 2 GiB; ``record=False`` batch runs keep no arrays.
* The actuator force is clipped to ``force_limit`` and in any case to ``+-MAGNITUDE_LIMIT``
  (1e150 N), and a state beyond ``+-MAGNITUDE_LIMIT`` counts as diverged
  (:data:`plant.validation.MAGNITUDE_LIMIT`): the metrics of a completed run are then always
  finite.
"""
from __future__ import annotations

import math
from array import array
from collections import deque

import numpy as np

from plant import FULL_STATE, Sensor
from plant.sensors import STATE_NAMES, missing_outputs
from plant.simulator import (STATUS_BAD_FORCE, STATUS_COMPLETED, STATUS_MESSAGES,
                             STATUS_NONFINITE, Simulator, advance, advance_packed,
                             check_integrator, compiled_entry)
from plant.validation import (MAGNITUDE_LIMIT, check_bool, check_mapping, check_number,
                              check_positive, check_real, check_state)
from plant.model import check_plant

from analysis.evaluation.trajectory import Trajectory

#: Most plant steps one rollout may take (see the module notes).
MAX_STEPS = 10_000_000
#: Most bytes of arrays a run may keep (2 GiB).
MAX_RECORD_BYTES = 2 * 1024 ** 3



def check_run(plant, s0, t_final, dt, integrator, theta_limit):
    """Validate the arguments every rollout takes; return ``(s0, n_steps, code, limit)``."""
    check_plant(plant)
    s0 = check_state("s0", s0)
    _, _, n_steps = check_timing(t_final, dt)
    return (s0, n_steps) + check_integrator_limit(integrator, theta_limit)


def check_integrator_limit(integrator, theta_limit) -> tuple[int, float]:
    """Validate a rollout's ``integrator`` and ``theta_limit``; return ``(integrator code,
    limit)`` (``inf`` for ``None``)."""
    code = check_integrator(integrator)
    limit = math.inf if theta_limit is None else check_positive("theta_limit", theta_limit,
                                                                allow_inf=True)
    return code, limit


def check_timing(t_final, dt) -> tuple[float, float, int]:
    """Validate a duration and a plant step; return ``(t_final, dt, n_steps)`` with
    ``n_steps = ceil(t_final / dt)`` (up to a relative 1e-9), at most :data:`MAX_STEPS`."""
    t_final = check_positive("t_final", t_final)
    dt = check_positive("dt", dt)
    if dt > t_final:
        raise ValueError(f"dt must be <= t_final, got dt={dt} > t_final={t_final}")
    ratio = t_final / dt
    if not ratio <= MAX_STEPS:          # also catches an overflow to inf
        raise ValueError(f"t_final / dt = {ratio:.4g} steps is more than the limit of "
                         f"{MAX_STEPS} steps per rollout (t_final={t_final!r}, dt={dt!r}); "
                         "use a larger dt or a shorter t_final")
    return t_final, dt, int(math.ceil(ratio - 1e-9))


def check_memory(n_rollouts: int, n_steps: int, bytes_per_step: int, what: str,
                 hint: str = "record fewer or shorter runs") -> None:
    """A ``ValueError`` naming ``what`` when keeping ``n_rollouts`` x ``n_steps`` steps of
    ``bytes_per_step`` bytes would need more than :data:`MAX_RECORD_BYTES`."""
    need = n_rollouts * (n_steps + 1) * bytes_per_step
    if need > MAX_RECORD_BYTES:
        raise ValueError(f"{what}: keeping {n_rollouts} rollout(s) of {n_steps} steps needs "
                         f"{need / 1024 ** 3:.3g} GiB, more than the limit of "
                         f"{MAX_RECORD_BYTES / 1024 ** 3:g} GiB; {hint}")


def sample_ratio(controller_dt, dt) -> int:
    """Plant steps per controller sample; ``controller_dt`` must be a multiple of ``dt``, at
    most :data:`MAX_STEPS` of them."""
    if controller_dt is None:
        return 1
    cdt = check_positive("controller dt", controller_dt)
    ratio = cdt / dt
    if ratio > MAX_STEPS:
        raise ValueError(f"controller dt must be at most {MAX_STEPS} plant steps of dt={dt}, "
                         f"got {cdt}")
    if not math.isfinite(ratio):
        raise ValueError(f"controller dt must be a whole multiple of the plant dt={dt}, "
                         f"got {cdt}")
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"controller dt must be a whole multiple of the plant dt={dt}, "
                         f"got {cdt}")
    return r


_advance = advance      # the one compiled plant step (plant.simulator)


def _info_row(info, keys) -> list[float]:
    """One row of diagnostics in the order of ``keys`` (NaN for a key missing this call)."""
    return [check_number(f"controller.last_info[{key!r}]", info.get(key, math.nan),
                         "be a real number") for key in keys]


def controller_reads(controller) -> tuple:
    """The state names ``controller`` declares it reads (its ``reads`` attribute, in state
    order), or every state name when it declares none.

    Parameters
    ----------
    controller : Controller

    Raises
    ------
    ValueError
        When ``reads`` is not a sequence of names from :data:`plant.sensors.STATE_NAMES`.
    """
    reads = getattr(controller, "reads", None)
    if reads is None:
        return STATE_NAMES
    if isinstance(reads, str) or not hasattr(reads, "__iter__"):
        raise ValueError(f"controller.reads must be a tuple of state names from "
                         f"{STATE_NAMES}, got {reads!r}")
    reads = tuple(reads)
    bad = [r for r in reads if r not in STATE_NAMES]
    if bad:
        raise ValueError(f"controller.reads: unknown state name {bad[0]!r}; the names are "
                         f"{', '.join(STATE_NAMES)}")
    return tuple(n for n in STATE_NAMES if n in reads)


def check_reads(controller, sensor: Sensor) -> None:
    """A ``ValueError`` when ``sensor`` does not measure everything ``controller`` reads
    (:func:`controller_reads`), naming the missing outputs and the remedy.

    Parameters
    ----------
    controller : Controller
    sensor : plant.Sensor
    """
    if sensor.full_state:
        return
    reads = controller_reads(controller)
    missing = missing_outputs(reads, sensor)
    if missing:
        who = type(controller).__name__
        raise ValueError(
            f"sensor: {sensor.name!r} measures only {', '.join(sensor.outputs)}, but "
            f"{who} reads {', '.join(reads)}; missing: {', '.join(missing)}. Estimate the "
            f"missing states: run Observed({who}(...), KalmanFilter(...)) (or LQG(...) for "
            "an LQR) with this sensor, or use a controller that reads only what is measured "
            "(declare its `reads`)")


def _sensor_of(sensor, noise_std, delay, dt) -> Sensor:
    """The run's sensor: ``sensor``, or the one the ``noise_std=``/``delay=`` shortcuts
    build (:data:`plant.FULL_STATE` without either), validated."""
    try:
        noise = np.broadcast_to(np.asarray(noise_std, dtype=float), (4,)).copy() \
            if np.ndim(noise_std) <= 1 else None
    except (TypeError, ValueError, OverflowError):     # wrong length or not numbers
        noise = None
    if noise is None or noise.shape != (4,) or not np.all(np.isfinite(noise)) \
            or np.any(noise < 0) or np.any(noise > MAGNITUDE_LIMIT):
        raise ValueError("noise_std must be a finite non-negative scalar or 4 values")
    delay = check_real("delay", delay, low=0.0)
    noisy = bool(np.any(noise > 0))
    if sensor is not None:
        if not isinstance(sensor, Sensor):
            raise TypeError(f"sensor must be a plant.Sensor or None, got "
                            f"{type(sensor).__name__}")
        if noisy or delay != 0.0:
            raise ValueError("noise_std, delay: with a sensor, give its noise and delay in "
                             "the Sensor (Sensor(noise_std=..., delay=...)), not beside it")
        what, delay = "sensor.delay", sensor.delay
    else:
        what = "delay"
        sensor = FULL_STATE
        if noisy or delay:
            sensor = Sensor(noise_std=tuple(noise), delay=delay, name="noise_std/delay")
    if delay / dt > MAX_STEPS:
        raise ValueError(f"{what} must be at most {MAX_STEPS} steps of dt={dt}, got {delay}")
    return sensor


#: ``compute_delay="measured"``: the latency of each call is the controller's own report.
MEASURED = "measured"


def check_compute_delay(compute_delay, dt):
    """Validate ``compute_delay``; return ``None``, :data:`MEASURED` or the latency in whole
    plant steps, ``ceil(compute_delay / dt)`` (up to a relative 1e-9).

    Parameters
    ----------
    compute_delay : None, float or "measured"
    dt : float
        Plant step (s).
    """
    if compute_delay is None or (isinstance(compute_delay, str)
                                 and compute_delay == MEASURED):
        return compute_delay
    if isinstance(compute_delay, str):
        raise ValueError(f"compute_delay must be None, a latency (s) >= 0 or 'measured', got "
                         f"{compute_delay!r}")
    lag = check_real("compute_delay", compute_delay, low=0.0)
    if lag / dt > MAX_STEPS:
        raise ValueError(f"compute_delay must be at most {MAX_STEPS} steps of dt={dt}, got "
                         f"{lag}")
    return int(math.ceil(lag / dt - 1e-9))


def _measured_steps(controller, dt) -> int:
    """Plant steps of the controller's last reported ``solve_time``, rounded up (0 when it
    reports none)."""
    info = getattr(controller, "last_info", None)
    st = 0.0 if info is None else check_number(
        "controller.last_info['solve_time']",
        check_mapping("controller.last_info", info).get("solve_time", 0.0), "be a time (s)")
    if not math.isfinite(st) or st <= 0.0:
        return 0
    return int(math.ceil(min(st / dt, MAX_STEPS) - 1e-9))


def _rng(seed) -> np.random.Generator:
    if seed is not None and (isinstance(seed, (bool, np.bool_)) or isinstance(seed, float)):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    try:
        return np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}") from exc


def simulate(plant, controller, s0, t_final, dt=1e-3, integrator="paper", *,
             disturbance=None, noise_std=0.0, seed=None, delay=0.0, theta_limit=None,
             record_info=True, sensor=None, compute_delay=None) -> Trajectory:
    """Roll a controller out on the nonlinear plant.

    Parameters
    ----------
    plant : CartPole
    controller : Controller
        Called as ``controller(t, y)`` every ``controller.dt`` seconds (every step if
        ``None``), with ``y`` the sensor's measurement; its output is held in between and
        saturated at the plant's force limit. ``last_info`` (diagnostics) and ``reads`` (the
        state names it needs) are optional.
    s0 : array_like, shape (4,)
        Initial state ``[x, x_dot, theta, theta_dot]``.
    t_final : float
        Duration (s), > 0; ``N = ceil(t_final / dt)`` steps (so ``N dt`` may exceed
        ``t_final`` by less than a step), at most :data:`MAX_STEPS`.
    dt : float
        Plant step (s), > 0.
    integrator : {"paper", "euler", "semi-implicit", "rk4"}
        ``"paper"`` is the paper's scheme (accelerations act one step late, REPRODUCTION.md).
    disturbance : callable or None
        ``disturbance(t) -> float``, an external force (N) on the cart added to the actuator's,
        held over each step.
    noise_std : float or array_like of 4
        Shortcut for ``sensor=Sensor(noise_std=...)``: standard deviation of additive
        Gaussian sensor noise on each state entry.
    seed : int or None
        Seed of the sensor's noise generator (reproducible runs).
    delay : float
        Shortcut for ``sensor=Sensor(delay=...)``: measurement delay (s), rounded to whole
        steps; before t = delay the sensor reads s0.
    theta_limit : float or None
        Stop (``completed=False``) once ``|theta|`` exceeds it (None: no limit). Non-finite
        states always stop the run.
    record_info : bool
        Record the controller's ``last_info`` per step (stored once per controller sample
        and expanded to steps at the end); a controller without ``last_info`` records none.
    sensor : plant.Sensor or None
        What the controller is given at each sample (:meth:`plant.Sensor.measure`, its noise
        drawn from the generator seeded by ``seed``; its ``delay`` honoured here). ``None``:
        :data:`plant.FULL_STATE`, or the sensor the ``noise_std``/``delay`` shortcuts build;
        giving a non-zero ``noise_std`` or ``delay`` beside a sensor is a ``ValueError``.
    compute_delay : None, float or "measured"
        The computer's latency between a sample and its new force. ``None`` (default): the
        force applies at once. A number ``L >= 0`` (s): each new command applies
        ``ceil(L / dt)`` plant steps after its sample, the previous one held until then.
        ``"measured"``: the same with ``L`` the controller's own ``last_info["solve_time"]``
        of that call (0 when it reports none), so a slow solve hurts the loop as on a rig.
        Commands apply in the order they were computed (a command never overtakes an
        older one); before the first applies the force is 0. ``u_cmd`` records the latest
        command, ``u`` the force applied.

    Raises
    ------
    ValueError
        For a bad argument (naming it), a controller that reads outputs the sensor does not
        measure (:func:`check_reads`), or a run beyond :data:`MAX_STEPS` or
        :data:`MAX_RECORD_BYTES`, before any step is taken.

    Returns
    -------
    Trajectory

    See Also
    --------
    rollout_batch : many rollouts at once
    Trajectory : the record it returns
    compute_metrics : the metrics of a run
    success : the verdict on a run
    """
    s0, n, _, _ = check_run(plant, s0, t_final, dt, integrator, theta_limit)
    record_info = check_bool("record_info", record_info)
    if not callable(controller) or not hasattr(controller, "reset"):
        raise TypeError("controller must implement the Controller interface "
                        "(__call__(t, s), reset(), dt)")
    ratio = sample_ratio(getattr(controller, "dt", None), dt)
    if disturbance is not None and not callable(disturbance):
        raise TypeError("disturbance must be a callable disturbance(t) -> force, or None")
    given = sensor
    sensor = _sensor_of(sensor, noise_std, delay, dt)
    lag = check_compute_delay(compute_delay, dt)
    check_reads(controller, sensor)
    rng = _rng(seed)
    info_now = getattr(controller, "last_info", None) if record_info else None
    n_keys = len(info_now) if info_now is not None else 0
    # per step: states, forces, command, disturbance and the info table, then the
    # Trajectory's own copies of t, s, u and every info array
    check_memory(1, n, 8 * (15 + 2 * n_keys), "t_final, dt",
                 "use record_info=False, a larger dt or a shorter t_final")
    sim = Simulator(plant, dt, integrator, theta_limit=theta_limit)
    S, U, UC, D, table, keys, status, m, j = _loop(
        sim, controller, s0, n, dt, ratio, sensor, rng, disturbance, info_now is not None, lag)
    info_arrays = {}
    if keys:
        per_step = np.repeat(table[:j + 1], ratio, axis=0)[:m] if ratio > 1 else table[:m]
        # column views: Trajectory copies each into its own contiguous array
        info_arrays = {key: per_step[:, c] for c, key in enumerate(keys)}
    info_arrays["u_cmd"] = UC[:m]
    info_arrays["disturbance"] = D[:m]
    msg = STATUS_MESSAGES[status]
    if status:
        msg += f" at t = {m * dt:.6g} s"
    meta = {"integrator": integrator, "plant": plant.params.name, "rollout_status": status,
            "controller": repr(controller)}
    if given is not None:
        meta["sensor"] = sensor.name
    if compute_delay is not None:
        meta["compute_delay"] = str(compute_delay)
    return Trajectory(t=np.arange(m + 1) * dt, s=S[:m + 1], u=U[:m], info=info_arrays,
                      completed=status == STATUS_COMPLETED, message=msg, dt=dt, meta=meta)


def _loop(sim, controller, s0, n, dt, ratio, sensor, rng, disturbance, record_info,
          lag=None):
    """Sensor -> controller -> plant step -> record, for ``n`` steps; returns the history
    ``(S, U, UC, D, table, keys, status, steps kept, last sample index)``."""
    flim = sim.force_limit
    measure = None if sensor.passthrough else sensor.measure
    delay_steps = int(round(sensor.delay / dt))
    S = np.empty((n + 1, 4))
    S[0] = s0
    D = np.zeros(n)
    # the plant step (the Simulator's, arguments packed), without the dispatcher's type
    # resolution: S, c and the force are float64 arrays and floats, k an int
    c = sim.packed_arguments()
    step = compiled_entry(advance_packed, S, 0, 0.0, c)
    dt = float(dt)
    rows = array("d")       # the controller's last_info, one row per controller sample
    keys = None
    n_keys = 0
    U = array("d")          # forces and commands per step (8 bytes each; arrays at the end)
    UC = array("d")
    u_append = U.append
    uc_append = UC.append
    rows_extend = rows.extend
    isfinite = math.isfinite
    lo = -flim

    controller.reset()
    u = u_cmd = 0.0
    status = STATUS_COMPLETED
    done = n
    hold = 0
    j = -1                  # index of the current controller sample
    pending = None if lag is None else deque()    # (step it applies at, force), in order
    for k in range(n):
        if hold == 0:
            hold = ratio
            j += 1
            t = k * dt
            meas = S[k - delay_steps] if k >= delay_steps else S[0]
            if measure is not None:             # S holds finite states within the limit
                meas = measure(t, meas, rng, checked=False)
            cmd = controller(t, meas)
            u_cmd = cmd if cmd.__class__ is float else \
                check_number("controller", cmd, "return a real force (N)")
            if record_info:
                info = controller.last_info
                if keys is None:
                    keys = tuple(check_mapping("controller.last_info", info))
                    n_keys = len(keys)
                try:
                    rows_extend(info.values())
                    ok = len(rows) == (j + 1) * n_keys
                except (TypeError, OverflowError):     # not floats: convert (or refuse) by name
                    ok = False
                if not ok:                      # (or keys that vary per call)
                    del rows[j * n_keys:]
                    rows_extend(_info_row(info, keys))
            if not isfinite(u_cmd):
                status, done = STATUS_BAD_FORCE, k
                break
            if pending is None:             # the actuator's saturation, as min(max(...))
                u = u_cmd if lo <= u_cmd <= flim else (flim if u_cmd > flim else lo)
            else:
                due = k + (_measured_steps(controller, dt) if lag == MEASURED else lag)
                if pending and pending[-1][0] > due:
                    due = pending[-1][0]
                pending.append((due, min(max(u_cmd, -flim), flim)))
        if pending:
            while pending and pending[0][0] <= k:
                u = pending.popleft()[1]
        hold -= 1
        u_append(u)
        uc_append(u_cmd)
        if disturbance is not None:
            t = k * dt
            f = disturbance(t)
            D[k] = d = f if f.__class__ is float else \
                check_number("disturbance", f, "return a real force (N)")
            status = step(S, k, u + d, c)
        else:
            status = step(S, k, u, c)
        if status:
            done = k if status == STATUS_NONFINITE else k + 1  # a non-finite state: not kept
            break
    table = None
    if keys is not None:
        table = np.frombuffer(rows, dtype=float).reshape(-1, n_keys) if n_keys else \
            np.empty((j + 1, 0))
    return S, _filled(U, n), _filled(UC, n), D, table, keys, status, done, j


def _filled(values, n) -> np.ndarray:
    """``values`` (an ``array('d')``) as a float array of ``n`` entries (zeros after a run
    that stopped early)."""
    out = np.frombuffer(values, dtype=float)
    return out if out.size == n else np.concatenate([out, np.zeros(n - out.size)])
