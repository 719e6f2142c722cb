"""The harness loop against a verbatim copy of the loop it replaced, and sensors in the loop.

:func:`legacy_simulate` is the rollout loop as it stood before the split into a sensor, the
controller and the plant's simulator step (kept verbatim apart from its docstring): every
option it had must give the same trajectory to the bit. The rest checks what the new loop adds:
a :class:`plant.Sensor` at each sample, the ``reads`` check, and ``last_info`` being optional.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from analysis import Trajectory, simulate
from analysis.simulation.harness import (MAX_STEPS, _info_row, check_memory, check_run,
                                         controller_reads)
from controllers import LQR, PID, PIDSettings
from plant import CTMS, ENCODERS, FULL_STATE, PAPER, CartPole, Loop, Sensor
from plant.sensors import noise_sensor
from plant.simulator import STATUS_MESSAGES, hold_steps
from plant.simulator import advance as _advance
from plant.validation import MAGNITUDE_LIMIT, check_bool, check_real

PAPER_GAINS = (-308.08, -63.55, -94.96)


# -- the reference: the loop as it was ------------------------------------------------------
def legacy_simulate(plant, controller, s0, t_final, dt=1e-3, integrator="paper", *,
                    disturbance=None, noise_std=0.0, seed=None, delay=0.0, theta_limit=None,
                    record_info=True) -> Trajectory:
    """The harness as it was before the sensor/simulator split, kept verbatim."""
    s0, n, icode, limit = check_run(plant, s0, t_final, dt, integrator, theta_limit)
    record_info = check_bool("record_info", record_info)
    if not callable(controller) or not hasattr(controller, "reset"):
        raise TypeError("controller must implement the Controller interface "
                        "(__call__(t, s), reset(), dt)")
    ratio = hold_steps("controller dt", getattr(controller, "dt", None), dt, MAX_STEPS)
    if disturbance is not None and not callable(disturbance):
        raise TypeError("disturbance must be a callable disturbance(t) -> force, or None")
    try:
        noise = np.broadcast_to(np.asarray(noise_std, dtype=float), (4,)).copy() \
            if np.ndim(noise_std) <= 1 else None
    except (TypeError, ValueError, OverflowError):     # wrong length or not numbers
        noise = None
    if noise is None or noise.shape != (4,) or not np.all(np.isfinite(noise)) \
            or np.any(noise < 0) or np.any(noise > MAGNITUDE_LIMIT):
        raise ValueError("noise_std must be a finite non-negative scalar or 4 values")
    delay = check_real("delay", delay, low=0.0)
    if delay / dt > MAX_STEPS:
        raise ValueError(f"delay must be at most {MAX_STEPS} steps of dt={dt}, got {delay}")
    delay_steps = int(round(delay / dt))
    if seed is not None and (isinstance(seed, (bool, np.bool_)) or isinstance(seed, float)):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}") from exc
    noisy = bool(np.any(noise > 0))
    n_samples = -(-n // ratio)              # controller calls: ceil(n / ratio)
    info_now = getattr(controller, "last_info", None) if record_info else None
    n_keys = len(info_now) if info_now is not None else 0
    # per step: states, forces, command, disturbance and the info table, then the
    # Trajectory's own copies of t, s, u and every info array
    check_memory(1, n, 8 * (15 + 2 * n_keys), "t_final, dt",
                 "use record_info=False, a larger dt or a shorter t_final")

    p = plant.params
    args = np.array(p.kernel_args())
    fcode = p.friction_code
    flim = min(p.force_limit, MAGNITUDE_LIMIT)
    S = np.empty((n + 1, 4))
    S[0] = s0
    U = np.empty(n)
    UC = np.empty(n)
    D = np.zeros(n)
    acc = np.zeros(2)
    table = None            # the controller's last_info, one row per controller sample
    keys = None

    controller.reset()
    u = u_cmd = 0.0
    status = 0
    done = n
    hold = 0
    j = -1                  # index of the current controller sample
    for k in range(n):
        t = k * dt
        if hold == 0:
            hold = ratio
            j += 1
            meas = S[k - delay_steps] if k >= delay_steps else S[0]
            if noisy:
                meas = meas + noise * rng.standard_normal(4)
            cmd = controller(t, meas)
            try:
                u_cmd = float(cmd)
            except (TypeError, ValueError):
                raise TypeError(f"controller must return a real force (N), got {cmd!r}") \
                    from None
            if record_info:
                info = controller.last_info
                if table is None:
                    keys = tuple(info)
                    table = np.empty((n_samples, len(keys)))
                try:
                    table[j] = tuple(info.values())
                except (ValueError, TypeError):  # keys that vary per call, or not floats
                    table[j] = _info_row(info, keys)
            if not math.isfinite(u_cmd):
                status, done = 3, k
                break
            u = min(max(u_cmd, -flim), flim)
        hold -= 1
        U[k] = u
        UC[k] = u_cmd
        if disturbance is not None:
            f = disturbance(t)
            try:
                D[k] = d = float(f)
            except (TypeError, ValueError):
                raise TypeError(f"disturbance must return a real force (N), got {f!r}") \
                    from None
            status = _advance(S, k, acc, u + d, args, fcode, icode, dt, limit)
        else:
            status = _advance(S, k, acc, u, args, fcode, icode, dt, limit)
        if status:
            done = k if status == 1 else k + 1     # a non-finite state is not kept
            break
    m = done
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
    return Trajectory(t=np.arange(m + 1) * dt, s=S[:m + 1], u=U[:m], info=info_arrays,
                      completed=status == 0, message=msg, dt=dt,
                      # the only change to the old loop: the names of the rename (issue 14)
                      meta={"integrator": integrator, "plant": p.name, "rollout_status": status,
                            "controller": repr(controller)})


# -- helpers ----------------------------------------------------------------------------------
class Recorder:
    """Records what it is given; ``u = law(t, s)``; diagnostics of its own."""

    def __init__(self, law=lambda t, s: 0.0, dt=None, reads=None):
        self.law = law
        self.dt = dt
        self.calls = []
        self._info = {"n": 0.0}
        if reads is not None:
            self.reads = reads

    def reset(self):
        self.calls = []

    def __call__(self, t, s):
        self.calls.append((t, np.array(s, dtype=float)))
        self._info["n"] = float(len(self.calls))
        return self.law(t, s)

    @property
    def last_info(self):
        return dict(self._info)


class Mine:
    """A newcomer's controller: no last_info, no reads."""

    dt = 0.01

    def reset(self):
        pass

    def __call__(self, t, s):
        return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]


def assert_same(a, b):
    """Two trajectories equal to the bit (arrays, diagnostics, verdict, message, meta)."""
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.s, b.s)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.s.tobytes() == b.s.tobytes() and a.u.tobytes() == b.u.tobytes()
    assert set(a.info) == set(b.info)
    for key in a.info:
        assert a.info[key].tobytes() == b.info[key].tobytes(), key
    assert (a.completed, a.message, a.dt) == (b.completed, b.message, b.dt)
    # a default repr names the object's address: the two runs have two controllers
    drop = lambda m: {k: v for k, v in m.items() if k != "controller"}  # noqa: E731
    assert drop(a.meta) == drop(b.meta)
    assert a.meta["controller"].split(" at 0x")[0] == b.meta["controller"].split(" at 0x")[0]


def push(t):
    return 40.0 if 1.0 <= t < 1.1 else 0.0


PLANT = CartPole(PAPER)
PID_PAPER = lambda **kw: PID(*PAPER_GAINS, **kw)  # noqa: E731
CASES = {
    "paper": (PLANT, lambda: PID_PAPER(), dict()),
    "noise": (PLANT, lambda: PID_PAPER(), dict(noise_std=0.002, seed=3)),
    "noise per entry": (PLANT, lambda: PID_PAPER(), dict(noise_std=[0, 0.01, 0.003, 0],
                                                         seed=11)),
    "delay": (PLANT, lambda: PID_PAPER(), dict(delay=0.0031)),
    "noise and delay": (PLANT, lambda: PID_PAPER(dt=0.002), dict(noise_std=1e-3, seed=5,
                                                                 delay=0.004)),
    "disturbance": (PLANT, lambda: PID_PAPER(), dict(disturbance=push)),
    "controller dt": (PLANT, lambda: PID_PAPER(dt=0.01), dict()),
    "lqr": (CartPole(CTMS), lambda: LQR(CartPole(CTMS), dt=0.02), dict(noise_std=1e-4,
                                                                     seed=1)),
    "no info": (PLANT, lambda: PID_PAPER(), dict(record_info=False, delay=0.002)),
    "theta limit": (CartPole(replace(PAPER, friction="none")), lambda: Recorder(),
                    dict(theta_limit=0.5)),
    "bad command": (PLANT, lambda: Recorder(lambda t, s: math.nan if t > 0.2 else 1.0),
                    dict()),
    "overflow": (CartPole(CTMS), lambda: Recorder(lambda t, s: 1e300), dict()),
}


@pytest.mark.parametrize("integrator", ["paper", "euler", "semi-implicit", "rk4"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_trajectories_are_bit_identical_to_the_loop_they_replaced(case, integrator):
    plant, make, kw = CASES[case]
    t_final = 3.0 if case in ("paper", "disturbance", "controller dt", "lqr") else 1.0
    s0 = [0.0, 0.0, math.pi / 4 if plant is PLANT else 0.1, 0.0]
    # the old loop's noise_std/delay are a sensor of the new one (the one spelling), its
    # disturbance and theta_limit stages of the Loop
    new_kw = {k: v for k, v in kw.items() if k in ("seed", "record_info")}
    sensor = noise_sensor(kw.get("noise_std", 0.0), kw.get("delay", 0.0))
    loop = Loop(disturbance=kw.get("disturbance"), theta_limit=kw.get("theta_limit"))
    new = simulate(plant, make(), s0, t_final, 1e-3, integrator, sensor=sensor, loop=loop,
                   **new_kw)
    old = legacy_simulate(plant, make(), s0, t_final, 1e-3, integrator, **kw)
    if sensor is not None:
        assert new.meta["sensor"] == "noise_std/delay"
        new = replace(new, meta={k: v for k, v in new.meta.items() if k != "sensor"})
    assert_same(new, old)
    if case in ("theta limit", "bad command", "overflow"):
        assert not new.completed


def test_noise_sensor_is_the_full_state_sensor_with_that_noise_and_delay():
    kw = dict(seed=9)
    a = simulate(PLANT, PID_PAPER(dt=0.002), [0, 0, 0.3, 0], 1.0,
                 sensor=noise_sensor([0, 0, 2e-3, 0], 0.003), **kw)
    b = simulate(PLANT, PID_PAPER(dt=0.002), [0, 0, 0.3, 0], 1.0,
                 sensor=Sensor(noise_std=[0, 0, 2e-3, 0], delay=0.003), **kw)
    np.testing.assert_array_equal(a.s, b.s)
    np.testing.assert_array_equal(a.u, b.u)
    assert noise_sensor(0.0, 0.0) is None and noise_sensor([0.0] * 4) is None
    # FULL_STATE is no sensor at all, to the bit; the trajectory names a sensor given
    plain = simulate(PLANT, PID_PAPER(), [0, 0, 0.3, 0], 1.0)
    full = simulate(PLANT, PID_PAPER(), [0, 0, 0.3, 0], 1.0, sensor=FULL_STATE)
    assert full.meta["sensor"] == "full state" and "sensor" not in plain.meta
    assert_same(plain, replace(full, meta={k: v for k, v in full.meta.items()
                                           if k != "sensor"}))


def test_the_sensor_is_the_one_spelling_of_noise_and_delay():
    for kw in (dict(noise_std=0.01), dict(delay=0.01), dict(noise_std=0.0, delay=0.0)):
        with pytest.raises(TypeError, match="noise_std|delay"):
            simulate(PLANT, PID_PAPER(), [0, 0, 0.1, 0], 0.1, sensor=ENCODERS, **kw)
    with pytest.raises(TypeError, match="sensor"):
        simulate(PLANT, PID_PAPER(), [0, 0, 0.1, 0], 0.01, sensor="encoders")
    with pytest.raises(ValueError, match="sensor.delay"):
        simulate(PLANT, PID_PAPER(), [0, 0, 0.1, 0], 0.01, sensor=Sensor(delay=1e6))


def test_the_controller_is_handed_the_sensors_measurement_at_each_sample():
    q_x, q_th = ENCODERS.resolution
    rec = Recorder(lambda t, s: -200.0 * s[2], dt=0.005, reads=("theta",))
    tr = simulate(PLANT, rec, [0.01, 0, 0.2, 0], 0.5, sensor=ENCODERS)
    assert meta_sensor(tr) == "encoders"
    for k, (t, y) in enumerate(rec.calls):
        s = tr.s[5 * k]                          # a sample every 5 steps
        assert t == pytest.approx(5 * k * 1e-3)
        assert np.isnan(y[1]) and np.isnan(y[3])
        # the nearest whole count, computed here by hand
        assert y[0] == q_x * math.floor(s[0] / q_x + 0.5)
        assert y[2] == q_th * math.floor(s[2] / q_th + 0.5)
        assert abs(y[2] - s[2]) <= q_th / 2


def meta_sensor(tr):
    return tr.meta.get("sensor")


def test_a_noisy_delayed_sensor_in_the_loop():
    """Noise drawn from the run's seed (4 normals a sample, as ``noise_std=``), on the state
    of ``delay`` earlier (s0 before that), then quantised."""
    sens = Sensor(outputs=("theta",), resolution=1e-3, noise_std=0.01, delay=0.002)
    rec = Recorder(lambda t, s: -300.0 * s[2], dt=0.002, reads=("theta",))
    tr = simulate(PLANT, rec, [0, 0, 0.2, 0], 0.2, sensor=sens, seed=4)
    rng = np.random.default_rng(4)
    for k, (_, y) in enumerate(rec.calls):
        step = 2 * k
        s = tr.s[max(step - 2, 0)]
        n = rng.standard_normal(4)
        assert y[2] == pytest.approx(1e-3 * round((s[2] + 0.01 * n[2]) / 1e-3), abs=1e-15)
        assert np.isnan(y[[0, 1, 3]]).all()


def test_a_full_state_controller_under_a_partial_sensor_is_refused_before_any_work():
    rec = Recorder()
    with pytest.raises(ValueError) as err:
        simulate(PLANT, rec, [0, 0, 0.1, 0], 1.0, sensor=ENCODERS)
    msg = str(err.value)
    assert "x_dot" in msg and "theta_dot" in msg and "Observed" in msg and "LQG" in msg
    assert rec.calls == []
    with pytest.raises(ValueError, match="x_dot, theta_dot"):
        simulate(CartPole(CTMS), LQR(CartPole(CTMS)), [0, 0, 0.1, 0], 1.0, sensor=ENCODERS)
    # a controller that reads what is measured runs
    simulate(PLANT, Recorder(reads=("x", "theta")), [0, 0, 0.1, 0], 0.01, sensor=ENCODERS)
    with pytest.raises(ValueError, match="missing: theta"):
        simulate(PLANT, Recorder(reads=("theta",)), [0, 0, 0.1, 0], 0.01,
                 sensor=Sensor(outputs=("x",)))


@pytest.mark.parametrize("reads, match", [("theta", "tuple of state names"),
                                          (("phi",), "unknown state name 'phi'"),
                                          (3, "tuple of state names")])
def test_bad_reads_are_refused(reads, match):
    with pytest.raises(ValueError, match=match):
        controller_reads(Recorder(reads=reads))
    with pytest.raises(ValueError, match="controller.reads"):
        simulate(PLANT, Recorder(reads=reads), [0, 0, 0.1, 0], 0.01, sensor=ENCODERS)


def test_controller_reads_defaults_to_the_full_state_and_orders_names():
    assert controller_reads(Mine()) == ("x", "x_dot", "theta", "theta_dot")
    assert controller_reads(Recorder(reads=["theta", "x"])) == ("x", "theta")
    assert PID_PAPER().reads == ("theta",)
    assert PID(1, 0, 0, settings=PIDSettings(measured_index=0)).reads == ("x",)
    assert PID(*PAPER_GAINS, friction_compensation=replace(PAPER, friction="coulomb")
               ).reads == ("x_dot", "theta")


def test_a_controller_without_last_info_runs_and_records_no_diagnostics():
    tr = simulate(PLANT, Mine(), [0, 0, 0.1, 0], 2.0)
    assert tr.completed
    assert set(tr.info) == {"u_cmd", "disturbance"}
    # the law by hand at the first samples: s0, then the state after 10 steps
    assert tr.u[0] == -900 * 0.1
    s = tr.s[10]
    assert tr.u[10] == pytest.approx(min(500.0, max(-500.0, -900 * s[2] - 120 * s[3]
                                                     + 10 * s[0] + 25 * s[1])))


def test_an_encoder_scenario_in_compare_makes_full_state_rows_na_with_the_remedy():
    from analysis.experiments.compare import compare
    from analysis.scenarios.scenario import Scenario

    sc = Scenario(name="encoders", s0=(0.0, 0.0, 0.3, 0.0), t_final=2.0, sensor="encoders")
    res = compare({"PID": lambda plant: PID_PAPER(), "LQR": LQR}, [sc], progress=False)
    lqr = res.row("encoders", "LQR")
    # a user's full-state class with no estimator to put in front: N/A, naming the remedy
    assert not lqr.applicable and not lqr.success
    assert "x_dot, theta_dot" in lqr.reason and "Observed" in lqr.reason
    pid = res.row("encoders", "PID")
    ref = simulate(sc.plant(), PID_PAPER(), sc.s0, 2.0, sensor=ENCODERS)
    assert pid.rmse == pytest.approx(math.sqrt(np.mean(ref.s[1:, 2] ** 2)), rel=1e-12)
