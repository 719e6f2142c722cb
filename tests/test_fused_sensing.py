"""The fused kernel's measurement stage against the generic harness, to the bit.

A rollout with sensor noise, per-state noise, a measurement delay, quantised encoders, a
bias, or noise and delay together runs in the fused kernel (its noise drawn before the call
from the generator :func:`analysis.simulate` seeds, in the same order) and must give the
trajectory :func:`analysis.simulate` gives with the same arguments: ``np.array_equal`` on
the states and the forces. The batch entry points and the sweeps then keep such rows
compiled, which the last tests check by making the generic path unavailable.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import analysis.simulation.batch as batch_module
import analysis.robustness.sweeps as sweeps_module
from analysis import BatchSettings, rollout_batch, simulate
from analysis.simulation.fused import ST_SUM_T_ABS_TH, ST_SUM_U2, kernel_takes
from analysis.simulation.batch import rollout_generic, rollout_law
from analysis.simulation.fused import N_SENSING, SE_DELAY, SE_NOISY, SE_ON, SE_SENSOR, sensing_row
from controllers import LQG, LQR, PID
from plant import CTMS, ENCODERS, FULL_STATE, PAPER, CartPole, Sensor
from plant.sensors import noise_sensor

PLANT = CartPole(PAPER)
CTMS_PLANT = CartPole(CTMS)
GAINS = (-308.08, -63.55, -94.96)
S0 = (0.0, 0.0, math.pi / 4, 0.0)

SENSINGS = {
    "noise": dict(sensor=noise_sensor(0.002), seed=3),
    "noise per state": dict(sensor=noise_sensor([0.0, 0.01, 0.003, 0.0]), seed=11),
    "delay": dict(sensor=noise_sensor(delay=0.0031)),
    "encoders": dict(sensor=ENCODERS),
    "noise and delay": dict(sensor=noise_sensor(1e-3, 0.004), seed=5),
    "a noisy, biased, quantised, delayed angle": dict(
        sensor=Sensor(outputs=("theta",), resolution=1e-3, noise_std=0.01, bias=2e-3,
                      delay=0.002), seed=4),
}


def entry(kw):
    """The sensing row of :func:`rollout_law` for ``simulate``'s keyword arguments."""
    return (kw.get("sensor"), kw.get("seed"))


def fused_one(plant, controller, s0, t_final, kw, **opts):
    law = controller.compiled_law()
    assert law is not None
    res = rollout_law(plant, law, law.gains[None, :], s0, t_final, 1e-3,
                      BatchSettings(record=True, parallel=False), None, (entry(kw),), **opts)
    return res


def assert_rollout_equals(res, i, tr):
    m = int(res.n_done[i])
    assert m == tr.n_steps
    assert np.array_equal(res.s[i, :m + 1], tr.s) and np.array_equal(res.u[i, :m], tr.u)
    assert res.s[i, :m + 1].tobytes() == tr.s.tobytes()     # signed zeros too
    assert bool(res.completed[i]) == tr.completed


@pytest.mark.parametrize("case", sorted(SENSINGS))
@pytest.mark.parametrize("sample_time", [1e-3, 2e-3])
def test_fused_pid_under_a_sensor_equals_simulate_to_the_bit(case, sample_time):
    kw = SENSINGS[case]
    pid = PID(*GAINS, dt=sample_time)
    tr = simulate(PLANT, pid, S0, 2.0, **kw)
    assert_rollout_equals(fused_one(PLANT, pid, S0, 2.0, kw), 0, tr)


@pytest.mark.parametrize("case", ["noise", "noise per state", "delay", "noise and delay"])
def test_fused_lqr_under_a_sensor_equals_simulate_to_the_bit(case):
    kw = SENSINGS[case]
    lqr = LQR(CTMS_PLANT, dt=0.01)
    s0 = (0.05, 0.0, 0.1, 0.0)
    tr = simulate(CTMS_PLANT, lqr, s0, 2.0, **kw)
    assert_rollout_equals(fused_one(CTMS_PLANT, lqr, s0, 2.0, kw), 0, tr)


def test_fused_lqg_from_the_encoders_equals_simulate_to_the_bit():
    lqg = LQG(CTMS_PLANT, sensor=ENCODERS, dt=0.01)
    s0 = (0.05, 0.0, 0.1, 0.0)
    kw = dict(sensor=Sensor(outputs=("x", "theta"), resolution=ENCODERS.resolution,
                            noise_std=(1e-4, 1e-3), delay=0.003), seed=8)
    tr = simulate(CTMS_PLANT, lqg, s0, 2.0, **kw)
    assert_rollout_equals(fused_one(CTMS_PLANT, lqg, s0, 2.0, kw), 0, tr)


def test_the_noise_is_the_simulate_draw_and_moves_the_run():
    """Same seed: the same run; another seed or no noise: another run (so the stage is not a
    no-op); an unseeded run draws fresh noise."""
    kw = SENSINGS["noise"]
    a = fused_one(PLANT, PID(*GAINS), S0, 1.0, kw)
    b = fused_one(PLANT, PID(*GAINS), S0, 1.0, dict(kw, seed=4))
    exact = fused_one(PLANT, PID(*GAINS), S0, 1.0, dict(sensor=noise_sensor(0.0)))
    assert not np.array_equal(a.s, b.s) and not np.array_equal(a.s, exact.s)
    c = fused_one(PLANT, PID(*GAINS), S0, 1.0, dict(sensor=noise_sensor(0.002), seed=None))
    d = fused_one(PLANT, PID(*GAINS), S0, 1.0, dict(sensor=noise_sensor(0.002), seed=None))
    assert not np.array_equal(c.s, d.s)
    # the first command is the PID's on the first noisy angle, drawn here by hand
    z = np.random.default_rng(3).standard_normal(4)
    e = S0[2] + 0.002 * z[2]
    assert a.u[0, 0] == min(500.0, max(-500.0, GAINS[0] * e + GAINS[1] * 1e-3 * e
                                       + GAINS[2] * e / 1e-3))


def test_a_delayed_sensor_hands_the_law_the_old_state():
    """With a delay of d steps the first d samples see s0: the force is the one of s0."""
    res = fused_one(PLANT, PID(*GAINS), S0, 0.05, dict(sensor=Sensor(delay=0.005)))
    u0 = res.u[0, 0]
    assert u0 == -500.0                     # saturated on theta0 = pi/4
    tr = simulate(PLANT, PID(*GAINS), S0, 0.05, sensor=Sensor(delay=0.005))
    assert np.array_equal(res.u[0], tr.u)
    # the derivative of a standing measurement is zero: samples 1..4 give Kp e + Ki I alone
    e = S0[2]
    for k in range(1, 5):
        want = GAINS[0] * e + GAINS[1] * (k + 1) * 1e-3 * e
        assert res.u[0, k] == max(-500.0, min(500.0, want))


def test_sensing_rows_of_the_kernel():
    assert np.array_equal(sensing_row(FULL_STATE, 1e-3), np.zeros(N_SENSING))
    row = sensing_row(Sensor(outputs=("x", "theta"), resolution=(0.0, 1e-3),
                             noise_std=(0.1, 0.0), bias=(0.0, -2.0), delay=0.0025), 1e-3)
    assert row[SE_ON] == 1.0 and row[SE_NOISY] == 1.0
    assert row[SE_DELAY] == 2.0                  # round(2.5) to even, as the harness rounds
    noise, bias, res, meas = np.split(row[SE_SENSOR:], 4)
    assert noise.tolist() == [0.1, 0.0, 0.0, 0.0] and bias.tolist() == [0.0, 0.0, -2.0, 0.0]
    assert res.tolist() == [0.0, 0.0, 1e-3, 0.0] and meas.tolist() == [1.0, 0.0, 1.0, 0.0]


def test_only_a_compute_delay_needs_the_harness():
    assert kernel_takes(()) and kernel_takes([(noise_sensor(0.1), 1)]) and \
        kernel_takes([(ENCODERS, None, None)])
    assert not kernel_takes([(None, None, 0.01)])
    with pytest.raises(ValueError, match="compute_delay"):
        law = PID(*GAINS).compiled_law()
        rollout_law(PLANT, law, law.gains[None, :], S0, 0.1, 1e-3,
                    BatchSettings(record=True, parallel=False), None, [(None, None, 0.01)])


@pytest.mark.parametrize("bad, error, match", [
    (lambda: (noise_sensor(0.1), -1), ValueError, "seed"),
    (lambda: (noise_sensor(0.1), 1.5), ValueError, "seed"),
    (lambda: (noise_sensor(-0.1), 1), ValueError, "noise_std"),
    (lambda: (noise_sensor(0.0, -1.0), 1), ValueError, "delay"),
    (lambda: (Sensor(delay=2e4), 1), ValueError, "sensor.delay"),
    (lambda: (0.1, 0.0, 1), TypeError, "sensor"),
    (lambda: (ENCODERS,), ValueError, "sensing"),
])
def test_bad_sensing_is_refused_before_any_work(bad, error, match, monkeypatch):
    def no_kernel(law):
        raise AssertionError("the kernel ran")

    monkeypatch.setattr(batch_module, "kernels", no_kernel)
    law = PID(*GAINS).compiled_law()
    with pytest.raises(error, match=match):
        rollout_law(PLANT, law, law.gains[None, :], S0, 0.1, 1e-3,
                    BatchSettings(record=True, parallel=False), None, [bad()])


def _no_generic(*args, **kwargs):
    raise AssertionError("the generic harness ran")


def test_rollout_batch_keeps_sensed_rows_compiled_and_equal_to_the_generic_rows(monkeypatch):
    s0 = np.array([[0.0, 0.0, 0.3, 0.0], [0.0, 0.0, -0.2, 0.1], [0.1, 0.0, 0.5, 0.0]])
    sensing = [(noise_sensor(0.002), 1), (noise_sensor(delay=0.003), None), (ENCODERS, 2)]
    generic = rollout_generic(PLANT, PID(*GAINS), s0, 1.0, sensing=sensing,
                              settings=BatchSettings(parallel=False))
    monkeypatch.setattr(batch_module, "rollout_generic", _no_generic)
    fused = rollout_batch(PLANT, PID(*GAINS), s0, 1.0, sensing=sensing,
                          settings=BatchSettings(parallel=False))
    assert fused.gains.shape == (3, 4)           # the law's gain rows: the fused path ran
    np.testing.assert_array_equal(fused.s, generic.s)
    np.testing.assert_array_equal(fused.u, generic.u)
    # the kernel streams the sums of t |theta| and u^2 in step order, the generic rows add
    # them with np.sum: those two agree to rounding, every other statistic to the bit
    seq = [ST_SUM_T_ABS_TH, ST_SUM_U2]
    np.testing.assert_array_equal(np.delete(fused.stats, seq, 1),
                                  np.delete(generic.stats, seq, 1))
    np.testing.assert_allclose(fused.stats[:, seq], generic.stats[:, seq], rtol=1e-12)
    # one shared row: every rollout draws its own noise from that seed, as simulate would
    shared = rollout_batch(PLANT, PID(*GAINS), s0, 1.0, sensing=[(noise_sensor(0.002), 7)])
    for i in range(3):
        tr = simulate(PLANT, PID(*GAINS), s0[i], 1.0, sensor=noise_sensor(0.002), seed=7)
        assert_rollout_equals(shared, i, tr)


def test_rollout_batch_refuses_a_sensor_the_controller_cannot_read():
    with pytest.raises(ValueError, match="x_dot, theta_dot"):
        rollout_batch(CTMS_PLANT, LQR(CTMS_PLANT), [0, 0, 0.1, 0], 0.1,
                      sensing=[(ENCODERS, None)])


class _InProcess:
    """An executor with ``map`` that runs the chunks here, in order."""

    def map(self, fn, items):
        return list(map(fn, items))


def test_a_monte_carlo_with_noise_runs_fused_and_equals_the_generic_rows(monkeypatch):
    from analysis.robustness.sampled import SamplingSettings, monte_carlo, rerun_sample
    from analysis.robustness.sweeps import is_success

    def pid(plant):
        return PID(*GAINS)

    scenario = {"t_final": 3.0, "noise_std": (0.0, 0.0, 2e-3, 0.0), "delay": 0.002}
    calls = []
    real = sweeps_module.rollout_law

    def counting(*args, **kwargs):
        calls.append(len(args[-1]))             # the rows' sensing, handed to the kernel
        return real(*args, **kwargs)

    monkeypatch.setattr(sweeps_module, "rollout_law", counting)
    monkeypatch.setattr(sweeps_module, "rollout_generic", _no_generic)
    mc = monte_carlo({"PID": pid}, PLANT, 6, sampling=SamplingSettings(seed=2), scenario=scenario,
                     executor=_InProcess(), progress=False)
    assert calls and all(n > 0 for n in calls), "the fused kernel did not run the noise"
    res = mc.results["PID"]
    assert res.finished.all()
    monkeypatch.undo()
    for i in range(6):
        tr = rerun_sample(pid, PLANT, i, sampling=SamplingSettings(seed=2), scenario=scenario)
        assert tr.completed
        assert res.metrics["rmse"][i] == math.sqrt(np.sum(tr.s[1:, 2] ** 2) / tr.n_steps)
        assert res.metrics["max_abs_x"][i] == np.max(np.abs(tr.s[:, 0]))
        assert bool(res.success[i]) == bool(is_success(tr))
