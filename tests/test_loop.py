"""One closed loop: the harness, a Simulator driven by hand and the Gymnasium env, to the bit.

The loop's stages live once (:mod:`plant.simulator`, :mod:`plant.sensors`): the sensor with
its noise, bias, quantisation and delay line, the zero-order hold, the saturation and the
plant step with its divergence check. :func:`analysis.simulate` runs them for a controller;
here the same stages are driven by hand around a :class:`plant.Simulator`, and the env steps
the same controller's commands; all three must give the same states, forces and
measurements to the bit, and the fused kernel (which keeps a compiled copy of the sensor and
delay stages) the same as the harness. The compiled measurement is then held equal to
:meth:`plant.Sensor.measure` entry by entry.
"""
from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from analysis import simulate
from analysis.simulation.batch import simulate_compiled
from analysis.simulation.fused import _measure, sensing_row
from controllers import LQR, PID
from plant import ENCODERS, PAPER, CartPole, Sensor, Simulator
from plant.env import CartPoleLagrangianEnv, EpisodeSettings
from plant.sensors import DelayLine
from plant.simulator import CommandQueue, hold_steps

PLANT = CartPole(PAPER)
GAINS = (-308.08, -63.55, -94.96)


class Seen:
    """A controller that records the measurements it is handed and passes them on."""

    def __init__(self, inner):
        self.inner = inner
        self.dt = inner.dt
        self.reads = getattr(inner, "reads", None) or ("x", "x_dot", "theta", "theta_dot")
        self.seen = []

    def reset(self):
        self.seen = []
        self.inner.reset()

    def __call__(self, t, y):
        self.seen.append(np.array(y, dtype=float))
        return self.inner(t, y)


class Replay:
    """Commands from a list, one per sample (beyond the force limit at times)."""

    reads = ("theta",)

    def __init__(self, forces, dt):
        self.forces = forces
        self.dt = dt
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, t, y):
        u = self.forces[self.k]
        self.k += 1
        return u


def by_hand(plant, controller, s0, n, dt, integrator, sensor, seed):
    """The loop's stages called one by one around a Simulator."""
    sim = Simulator(plant, dt, integrator)
    line = DelayLine(sensor.delay_steps(dt))           # a ring of delay + 1 states
    rng = np.random.default_rng(seed)
    ratio = hold_steps("controller dt", controller.dt, dt)
    s = sim.reset(s0)
    line.reset(s)
    controller.reset()
    states, forces, seen = [s], [], []
    for k in range(n):
        if k % ratio == 0:
            y = sensor.measure(sim.t, line.at(k), rng)
            seen.append(np.array(y))
            u = controller(sim.t, y)
        s = sim.step(u)
        line.record(sim.steps, s)
        states.append(s)
        forces.append(sim.applied_force)
    return np.array(states), np.array(forces), np.array(seen)


def through_env(plant, controller, s0, n, dt, integrator, sensor, seed):
    """The controller's commands stepped through the env, its observations expanded to the
    state's layout (NaN where not measured) as the controller reads them."""
    ratio = hold_steps("controller dt", controller.dt, dt)
    reached = []
    env = CartPoleLagrangianEnv(plant, dt=dt, control_dt=controller.dt, integrator=integrator,
                                sensor=sensor,
                                episode=EpisodeSettings(
                                    max_episode_steps=n // ratio,
                                    reward=lambda st, f: (reached.append(st), 0.0)[1]))
    obs, info = env.reset(seed=seed, options={"state": s0})
    controller.reset()
    forces, seen = [], []
    for j in range(n // ratio):
        y = np.full(4, np.nan)
        y[list(sensor.index)] = obs
        seen.append(y)
        obs, _, terminated, truncated, info = env.step(np.array([controller(j * ratio * dt,
                                                                            y)]))
        forces += [info["force"]] * ratio
        assert not terminated
    assert truncated
    return (np.concatenate([np.array([s0], dtype=float)] + reached), np.array(forces),
            np.array(seen))


NOISY_ENCODERS = Sensor(outputs=("x", "theta"), resolution=ENCODERS.resolution,
                        noise_std=(1e-4, 2e-3), bias=(0.0, 1e-3), delay=0.0031,
                        name="noisy encoders")
CASES = {
    "pid, noisy biased quantised delayed encoders": (
        lambda: PID(*GAINS, dt=0.01), NOISY_ENCODERS, "paper", (0.0, 0.0, math.pi / 4, 0.0)),
    "pid every step, noisy delayed angle, rk4": (
        lambda: PID(*GAINS), Sensor(outputs=("theta",), noise_std=1e-3, delay=0.002,
                                    resolution=1e-4), "rk4", (0.0, 0.0, 0.3, 0.0)),
    "lqr, noisy full state, delay longer than a sample": (
        lambda: LQR(PLANT, dt=0.005), Sensor(noise_std=(1e-4, 1e-3, 1e-3, 1e-2),
                                             delay=0.0072), "semi-implicit",
        (0.1, 0.0, 0.2, -0.1)),
    "saturated replayed forces, exact state": (
        lambda: Replay([900.0, -700.0, 20.0, -501.0, 499.0] * 20, dt=0.004),
        Sensor(outputs=("theta",)), "euler", (0.0, 0.0, 0.1, 0.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_harness_simulator_and_env_are_one_loop_to_the_bit(case):
    make, sensor, integrator, s0 = CASES[case]
    dt, n, seed = 1e-3, 400, 5
    rec = Seen(make())
    tr = simulate(PLANT, rec, s0, n * dt, dt, integrator, sensor=sensor, seed=seed)
    assert tr.completed and tr.n_steps == n
    hs, hu, hy = by_hand(PLANT, Seen(make()), s0, n, dt, integrator, sensor, seed)
    es, eu, ey = through_env(PLANT, Seen(make()), s0, n, dt, integrator, sensor, seed)
    harness_seen = np.array(rec.seen)
    for name, (a, b, c) in {"states": (tr.s, hs, es), "forces": (tr.u, hu, eu),
                            "measurements": (harness_seen, hy, ey)}.items():
        assert a.shape == b.shape == c.shape, name
        assert a.tobytes() == b.tobytes() == c.tobytes(), name    # NaN and signed zeros too
    # the loop is not trivial: the sensor changed what the controller saw, the limit bit
    measured = list(sensor.index)
    ratio = hold_steps("controller dt", rec.dt, dt)
    if sensor.noisy or sensor.delay or any(sensor.resolution):
        assert not np.array_equal(harness_seen[:, measured], tr.s[:n:ratio][:, measured])
    else:
        assert np.array_equal(harness_seen[:, measured], tr.s[:n:ratio][:, measured])
    if case.startswith("saturated"):
        assert np.max(np.abs(tr.u)) == PAPER.force_limit


def test_the_fused_kernel_runs_the_same_loop():
    make, sensor, integrator, s0 = CASES["pid, noisy biased quantised delayed encoders"]
    tr = simulate(PLANT, make(), s0, 0.4, 1e-3, integrator, sensor=sensor, seed=5,
                  record_info=False)
    fused = simulate_compiled(PLANT, make(), s0, 0.4, 1e-3, integrator, sensor=sensor,
                              seed=5)
    assert fused.meta["path"] == "fused"
    assert fused.s.tobytes() == tr.s.tobytes() and fused.u.tobytes() == tr.u.tobytes()


@numba.njit(cache=False)
def _compiled_measure(s, se, z):
    """The fused kernel's measurement stage on one state, all four entries."""
    out = np.empty(4)
    for i in range(4):
        out[i] = _measure(s[i], i, se, z, 0)
    return out


def test_the_compiled_measurement_equals_sensor_measure_entry_by_entry():
    rng = np.random.default_rng(0)
    sensors = [NOISY_ENCODERS, ENCODERS, Sensor(noise_std=(0.0, 1e-2, 0.0, 3e-3)),
               Sensor(outputs=("x_dot", "theta_dot"), bias=(-0.5, 0.25), resolution=0.01)]
    for sensor in sensors:
        se = sensing_row(sensor, 1e-3)
        for seed in range(50):
            s = rng.normal(0.0, 2.0, 4)
            z = np.random.default_rng(seed).standard_normal((1, 4))   # the draws of a sample
            want = sensor.measure(0.0, s, np.random.default_rng(seed))
            got = _compiled_measure(s, se, z)
            assert got.tobytes() == want.tobytes(), sensor.name


def test_the_delay_line_reads_the_state_of_delay_earlier_from_a_short_ring():
    line = DelayLine(3)
    assert line.size == 4
    states = np.arange(40.0).reshape(10, 4)
    line.reset(states[0])
    got = [line.at(0).copy()]
    for k in range(1, 10):
        line.record(k, states[k])
        got.append(line.at(k).copy())
    want = [states[max(0, k - 3)] for k in range(10)]
    assert np.array_equal(np.array(got), np.array(want))
    # over a history that keeps everything (the harness's), nothing to record
    over = DelayLine(3, ring=states)
    assert all(np.array_equal(over.at(k), want[k]) for k in range(10))
    with pytest.raises(ValueError, match="steps"):
        DelayLine(-1)


def test_the_command_queue_applies_commands_late_and_in_order():
    q = CommandQueue()
    assert not q and q.applied(0, 1.5) == 1.5
    q.submit(0, 3, 10.0)
    q.submit(1, 1, 20.0)          # due at 2, but never before the older command
    assert [q.applied(k, 0.0) for k in range(3)] == [0.0, 0.0, 0.0]
    assert q.applied(3, 0.0) == 20.0 and not q


def test_hold_steps_names_its_parameter():
    assert hold_steps("control_dt", None, 1e-3) == 1
    assert hold_steps("control_dt", 0.01, 1e-3) == 10
    with pytest.raises(ValueError, match="control_dt must be a whole multiple"):
        hold_steps("control_dt", 0.0015, 1e-3)
    with pytest.raises(ValueError, match="controller dt must be at most 5"):
        hold_steps("controller dt", 0.01, 1e-3, 5)
