"""The generic rollout harness: any :class:`controllers.Controller` on a :class:`plant.CartPole`
(or a :class:`plant.Mechanism`, stepped by its :class:`plant.Simulator`).

The loop runs the closed loop's stages as :mod:`plant.simulator` describes them, each from
its one home: the sensor (:meth:`plant.Sensor.measure`) on the state of its
:class:`plant.sensors.DelayLine` (which reads the harness's own history), the controller
every :func:`plant.simulator.hold_steps` plant steps (the zero-order hold), the compute delay
(:class:`plant.simulator.CommandQueue`), the saturation (:meth:`plant.Simulator.saturate`),
the disturbance force and the plant's one compiled step with its divergence check
(:func:`plant.simulator.advance`, with the arguments of a :class:`plant.Simulator`). The
harness owns the clock and all history. A controller that declares ``reads`` (the state names it
needs; absent = the full state) is checked against the sensor before any work
(:func:`check_reads`); ``last_info`` is optional (absent: no diagnostics).

Limits (checked before any work, by every rollout path)
-------------------------------------------------------
* :data:`MAX_STEPS`: at most 10 000 000 plant steps per rollout (``ceil(t_final / dt)``; e.g.
  10 000 s at dt = 1 ms), which keeps one compiled rollout short
  (``benchmarks/bench_rollout.py`` times the paper's 15 000 steps), so a batch split into
  chunks (:mod:`analysis.simulation.batch`) notices Ctrl-C between chunks.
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

import numpy as np

from plant import FULL_STATE, Sensor
from plant.sensors import STATE_NAMES, DelayLine, check_sensor, missing_outputs
from plant.simulator import (MEASURED, STATUS_BAD_FORCE, STATUS_COMPLETED,
                             STATUS_NONFINITE, CommandQueue, Loop, Simulator, advance_packed,
                             check_integrator, compiled_entry, hold_steps)
from plant.validation import (check_bool, check_mapping, check_number, check_positive,
                              check_state)
from plant.mechanisms.lagrangian import Mechanism
from plant.model import check_plant

from analysis.evaluation.trajectory import Trajectory

#: Most plant steps one rollout may take (see the module notes).
MAX_STEPS = 10_000_000
#: Most bytes of arrays a run may keep (2 GiB).
MAX_RECORD_BYTES = 2 * 1024 ** 3



def check_run(plant, s0, t_final, dt, integrator, theta_limit):
    """Validate the arguments every rollout takes; return ``(s0, n_steps, code, limit)``.
    A :class:`plant.Mechanism` takes a state as long as its ``state_names``."""
    if isinstance(plant, Mechanism):
        s0 = check_state("s0", s0, plant.n_states)
    else:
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


def _info_row(info, keys) -> list[float]:
    """One row of diagnostics in the order of ``keys`` (NaN for a key missing this call)."""
    return [check_number(f"controller.last_info[{key!r}]", info.get(key, math.nan),
                         "be a real number") for key in keys]


def controller_reads(controller, states: tuple = STATE_NAMES) -> tuple:
    """The state names ``controller`` declares it reads (its ``reads`` attribute, in state
    order), or every state name when it declares none.

    Parameters
    ----------
    controller : Controller
    states : tuple of str
        The plant's state names (its ``state_names``; default the cart-pole's).

    Raises
    ------
    ValueError
        When ``reads`` is not a sequence of names from ``states``.
    """
    reads = getattr(controller, "reads", None)
    if reads is None:
        return tuple(states)
    if isinstance(reads, str) or not hasattr(reads, "__iter__"):
        raise ValueError(f"controller.reads must be a tuple of state names from "
                         f"{tuple(states)}, got {reads!r}")
    reads = tuple(reads)
    bad = [r for r in reads if r not in states]
    if bad:
        raise ValueError(f"controller.reads: unknown state name {bad[0]!r}; the names are "
                         f"{', '.join(states)}")
    return tuple(n for n in states if n in reads)


def check_reads(controller, sensor: Sensor) -> None:
    """A ``ValueError`` when ``sensor`` does not measure everything ``controller`` reads
    (:func:`controller_reads`, among the sensor's plant's state names), naming the missing
    outputs and the remedy.

    Parameters
    ----------
    controller : Controller
    sensor : plant.Sensor
        As it measures the plant (:meth:`plant.Sensor.on`).
    """
    reads = controller_reads(controller, sensor.state_names)
    if sensor.full_state:
        return
    missing = missing_outputs(reads, sensor)
    if missing:
        who = type(controller).__name__
        raise ValueError(
            f"sensor: {sensor.name!r} measures only {', '.join(sensor.outputs)}, but "
            f"{who} reads {', '.join(reads)}; missing: {', '.join(missing)}. Estimate the "
            f"missing states: run Observed({who}(...), KalmanFilter(...)) (or LQG(...) for "
            "an LQR) with this sensor, or use a controller that reads only what is measured "
            "(declare its `reads`)")


def check_compute_delay(loop: Loop, dt):
    """The compute delay of ``loop`` (validated by :class:`plant.simulator.Loop`) for the
    plant step ``dt``: ``None``, :data:`plant.simulator.MEASURED` or the latency in whole
    plant steps, ``ceil(compute_delay / dt)`` (up to a relative 1e-9), at most
    :data:`MAX_STEPS`.

    Parameters
    ----------
    loop : plant.simulator.Loop
    dt : float
        Plant step (s).
    """
    lag = loop.compute_delay
    if lag is None or isinstance(lag, str):
        return lag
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
             sensor=None, seed=None, loop=None, record_info=True) -> Trajectory:
    """Roll a controller out on the nonlinear plant.

    Parameters
    ----------
    plant : CartPole or Mechanism
        A mechanism is stepped by its compiled step (its state as long as its
        ``state_names``; its integrator ``"euler"``, ``"semi-implicit"`` or ``"rk4"``).
    controller : Controller
        Called as ``controller(t, y)`` every ``controller.dt`` seconds (every step if
        ``None``), with ``y`` the sensor's measurement; its output is held in between and
        saturated at the plant's force limit. ``last_info`` (diagnostics) and ``reads`` (the
        state names it needs) are optional.
    s0 : array_like, shape (4,) or (n_states,)
        Initial state ``[x, x_dot, theta, theta_dot]`` (a mechanism's in the order of its
        ``state_names``).
    t_final : float
        Duration (s), > 0; ``N = ceil(t_final / dt)`` steps (so ``N dt`` may exceed
        ``t_final`` by less than a step), at most :data:`MAX_STEPS`.
    dt : float
        Plant step (s), > 0.
    integrator : {"paper", "euler", "semi-implicit", "rk4"}
        ``"paper"`` is the paper's scheme (accelerations act one step late, REPRODUCTION.md).
    sensor : plant.Sensor or None
        What the controller is given at each sample (:meth:`plant.Sensor.measure`: noise,
        bias, quantisation, the outputs it measures), on the state of ``sensor.delay``
        earlier (rounded to whole steps; s0 before that). ``None``: :data:`plant.FULL_STATE`
        (the exact state, undelayed), and the trajectory names no sensor.
    seed : int or None
        Seed of the sensor's noise generator (reproducible runs).
    loop : plant.simulator.Loop or None
        The stages between the command and the plant, and the stop rule (``None``: none of
        them): ``compute_delay``, the computer's latency (each new command applies
        ``ceil(L / dt)`` plant steps after its sample, the previous one held until then;
        ``"measured"``: ``L`` is the controller's own ``last_info["solve_time"]`` of that
        call, 0 when it reports none, so a slow solve hurts the loop as on a rig; commands
        apply in the order they were computed, and before the first the force is 0);
        ``disturbance(t)``, an external force (N) on the cart added to the actuator's, held
        over each step; ``theta_limit``, stop (``completed=False``) once ``|theta|``
        exceeds it (non-finite states always stop the run). ``u_cmd`` records the latest
        command, ``u`` the force applied, ``disturbance`` the external force.
    record_info : bool
        Record the controller's ``last_info`` per step (stored once per controller sample
        and expanded to steps at the end); a controller without ``last_info`` records none.

    Raises
    ------
    ValueError
        For a bad argument (naming it), a controller that reads outputs the sensor does not
        measure (:func:`check_reads`), or a run beyond :data:`MAX_STEPS` or
        :data:`MAX_RECORD_BYTES`, before any step is taken.
    TypeError
        For a ``sensor`` that is not a :class:`plant.Sensor`, a ``loop`` that is not a
        :class:`plant.simulator.Loop`, or a controller without the Controller interface.

    Returns
    -------
    Trajectory

    See Also
    --------
    plant.Simulator : the plant step and the loop's stages (:mod:`plant.simulator`)
    plant.Sensor : the measurement
    rollout_batch : many rollouts at once, compiled where a controller offers a law
    Trajectory : the record it returns
    compute_metrics : the metrics of a run
    success : the verdict on a run
    """
    if loop is None:
        loop = Loop()
    elif not isinstance(loop, Loop):
        raise TypeError(f"loop must be a plant.simulator.Loop or None, got "
                        f"{type(loop).__name__}")
    if isinstance(plant, Mechanism):   # stepped by its own compiled step (plant.Simulator)
        check_integrator_limit(integrator, loop.theta_limit)
        s0 = check_state("s0", s0, plant.n_states)
        _, _, n = check_timing(t_final, dt)
    else:
        s0, n, _, _ = check_run(plant, s0, t_final, dt, integrator, loop.theta_limit)
    record_info = check_bool("record_info", record_info)
    if not callable(controller) or not hasattr(controller, "reset"):
        raise TypeError("controller must implement the Controller interface "
                        "(__call__(t, s), reset(), dt)")
    ratio = hold_steps("controller dt", getattr(controller, "dt", None), dt, MAX_STEPS)
    given = sensor
    sensor = check_sensor(FULL_STATE if sensor is None else sensor, dt, MAX_STEPS, plant)
    lag = check_compute_delay(loop, dt)
    check_reads(controller, sensor)
    rng = _rng(seed)
    info_now = getattr(controller, "last_info", None) if record_info else None
    n_keys = 0 if info_now is None else len(check_mapping("controller.last_info", info_now))
    # per step: states, forces, command, disturbance and the info table, then the
    # Trajectory's own copies of t, s, u and every info array
    check_memory(1, n, 8 * (15 + 2 * n_keys), "t_final, dt",
                 "use record_info=False, a larger dt or a shorter t_final")
    sim = Simulator(plant, dt, integrator, theta_limit=loop.theta_limit)
    S, U, UC, D, table, keys, status, m, j = _loop(
        sim, controller, s0, n, ratio, sensor, rng, loop.disturbance, info_now is not None,
        lag)
    info_arrays = {}
    if keys:
        per_step = np.repeat(table[:j + 1], ratio, axis=0)[:m] if ratio > 1 else table[:m]
        # column views: Trajectory copies each into its own contiguous array
        info_arrays = {key: per_step[:, c] for c, key in enumerate(keys)}
    info_arrays["u_cmd"] = UC[:m]
    info_arrays["disturbance"] = D[:m]
    msg = sim.describe(status)
    if status:
        msg += f" at t = {m * dt:.6g} s"
    meta = {"integrator": integrator, "plant": plant.name, "rollout_status": status,
            "controller": repr(controller)}
    if given is not None:
        meta["sensor"] = sensor.name
    if loop.compute_delay is not None:
        meta["compute_delay"] = str(loop.compute_delay)
    return Trajectory(t=np.arange(m + 1) * dt, s=S[:m + 1], u=U[:m], info=info_arrays,
                      completed=status == STATUS_COMPLETED, message=msg, dt=dt, meta=meta)


def _loop(sim, controller, s0, n, ratio, sensor, rng, disturbance, record_info, lag=None):
    """The closed loop's stages (:mod:`plant.simulator`) for ``n`` plant steps of ``sim``:
    the sensor on its delay line, the controller every ``ratio`` steps (the zero-order
    hold), the compute delay, the saturation, the disturbance and the plant step with its
    divergence check; returns the history ``(S, U, UC, D, table, keys, status, steps kept,
    last sample index)``."""
    dt = sim.dt
    S = np.empty((n + 1, s0.size))
    S[0] = s0
    # the delay stage reads the history itself (every state is kept: nothing to record)
    delayed = DelayLine(sensor.delay_steps(dt), ring=S).at
    measure = None if sensor.passthrough else sensor.measure
    D = np.zeros(n)
    # the plant step (the Simulator's, arguments packed), without the dispatcher's type
    # resolution: S, c and the force are float64 arrays and floats, k an int
    if isinstance(sim.plant, Mechanism):
        c = None
        step = _mechanism_step(sim, s0)
    else:
        c = sim.packed_arguments()
        step = compiled_entry(advance_packed, S, 0, 0.0, c)
    saturate = sim.saturate
    rows = array("d")       # the controller's last_info, one row per controller sample
    keys = None
    n_keys = 0
    U = array("d")          # forces and commands per step (8 bytes each; arrays at the end)
    UC = array("d")
    u_append = U.append
    uc_append = UC.append
    rows_extend = rows.extend
    isfinite = math.isfinite

    controller.reset()
    u = u_cmd = 0.0
    status = STATUS_COMPLETED
    done = n
    hold = 0
    j = -1                  # index of the current controller sample
    queue = None if lag is None else CommandQueue()
    for k in range(n):
        if hold == 0:
            hold = ratio
            j += 1
            t = k * dt
            meas = delayed(k)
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
            if queue is None:
                u = saturate(u_cmd)
            else:
                queue.submit(k, _measured_steps(controller, dt) if lag == MEASURED else lag,
                             saturate(u_cmd))
        if queue:
            u = queue.applied(k, u)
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


def _mechanism_step(sim, s0):
    """``step(S, k, u, c)`` for a mechanism: the simulator's own compiled step and divergence
    check from ``S[k]`` into ``S[k + 1]`` with the net input ``u`` (already saturated, plus
    any disturbance); the status."""
    sim.reset(s0)
    row = sim._S                    # the simulator's two-row work array: S[0] -> S[1]
    advance = sim._advance_mechanism

    def step(S, k, u, c):
        row[0] = S[k]
        status = advance(u)
        S[k + 1] = row[1]
        return status

    return step


def _filled(values, n) -> np.ndarray:
    """``values`` (an ``array('d')``) as a float array of ``n`` entries (zeros after a run
    that stopped early)."""
    out = np.frombuffer(values, dtype=float)
    return out if out.size == n else np.concatenate([out, np.zeros(n - out.size)])
