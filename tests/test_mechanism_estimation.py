"""Sensing and estimation on any plant: sensors by the plant's state names, the Kalman
filter, the EKF and LQG on the library mechanisms, the PID on a named output, and the
one-line refusals of what does not apply.

Reference values are computed here independently of the code under test: the encoder
quanta from the published counts, the filter's steady state from scipy's discrete Riccati
solver on a zero-order hold computed with ``scipy.linalg.expm``, the separation principle
from the closed loop's own matrix, the PID's first command by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from analysis.simulation.harness import check_reads, controller_reads
from controllers import (LQG, LQR, PID, ExtendedKalmanFilter, KalmanFilter, Observed,
                         PIDSettings, SwingUp)
from controllers.pid import PAPER_GAIN_SETS
from controllers.policy import PolicyController
from plant import ENCODERS, FULL_STATE, PAPER, CartPole, Sensor, Simulator
from plant.mechanisms import acrobot, double_cart_pole, furuta
from plant.sensors import sensor_from

from .reference import zoh

ROD_QUANTUM = 2.0 * math.pi / 4096                 # 4096 counts per revolution
CART_QUANTUM = 1e-2 / 6.01 * 56 / 4096             # 56-tooth pinion on a 6.01 teeth/cm rack

DOUBLE = double_cart_pole()
FURUTA = furuta()
ACROBOT = acrobot()

#: LQR weights per mechanism (explicit: the mechanisms' default weights are not ours).
WEIGHTS = {
    "double_cart_pole": (np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0]), 0.1),
    "furuta": (np.diag([1.0, 0.01, 10.0, 0.01]), 400.0),
    "acrobot": (np.diag([100.0, 1.0, 100.0, 1.0]), 0.1),
}

def closed_loop(mech, controller, sensor, s0, t_final, dt=1e-3, *, rng=None, force_noise=None,
                theta_limit=1.0):
    """The sampled loop on the nonlinear mechanism: the sensor's reading every controller
    sample, the command held (zero-order hold), ``force_noise`` (a standard deviation) a
    random input held over each sample. Returns (states, simulator, per-sample records)."""
    sim = Simulator(mech, dt, "rk4", theta_limit=theta_limit)
    s = sim.reset(s0)
    controller.reset()
    ratio = int(round(controller.dt / dt)) if controller.dt else 1
    states, samples = [s], []
    u = w = 0.0
    for k in range(int(round(t_final / dt))):
        if k % ratio == 0:
            u = controller(k * dt, sensor.measure(k * dt, s, rng))
            if force_noise is not None:
                w = force_noise * rng.standard_normal()
            samples.append(s)
        s = sim.step(u, w)
        states.append(s)
        if not sim.completed:
            break
    return np.array(states), sim, np.array(samples)




# -- sensors by name ----------------------------------------------------------------------
def test_the_encoders_of_a_plant_are_its_coordinates_quantised_by_kind():
    assert Sensor.encoders(CartPole(PAPER)) == ENCODERS
    enc = Sensor.encoders(DOUBLE)
    assert enc.outputs == ("x", "theta1", "theta2")
    assert enc.resolution == pytest.approx((CART_QUANTUM, ROD_QUANTUM, ROD_QUANTUM), rel=1e-15)
    assert Sensor.encoders(FURUTA).outputs == ("phi", "theta")
    assert Sensor.encoders(FURUTA).resolution == pytest.approx((ROD_QUANTUM,) * 2, rel=1e-15)
    s = np.array([0.123456789, -0.5, 0.0123456789, 2.5, -0.3, 1.0])
    y = enc.measure(0.0, s)
    expected = [CART_QUANTUM * round(s[0] / CART_QUANTUM), math.nan,
                ROD_QUANTUM * round(s[2] / ROD_QUANTUM), math.nan,
                ROD_QUANTUM * round(s[4] / ROD_QUANTUM), math.nan]
    np.testing.assert_allclose(y, expected, rtol=1e-15)
    assert sensor_from("encoders", plant=ACROBOT) == Sensor.encoders(ACROBOT)
    assert sensor_from("encoders") is ENCODERS
    table = {"outputs": ["x", "theta1"], "resolution": [1e-4, 1e-3]}
    assert sensor_from(table, plant=DOUBLE).index == (0, 2)
    with pytest.raises(ValueError, match="unknown output 'theta1'"):
        sensor_from(table)                     # a scenario file's table: the cart-pole's


def test_a_sensor_of_every_state_measures_every_state_of_the_plant_it_meets():
    full = FULL_STATE.on(DOUBLE)
    assert full.outputs == DOUBLE.state_names and full.full_state and full.passthrough
    s = np.arange(6.0) / 10
    assert full.measure(0.0, s) is s
    noisy = Sensor(noise_std=0.01).on(ACROBOT)
    y = noisy.measure(0.0, np.zeros(4), np.random.default_rng(3))
    np.testing.assert_array_equal(y, 0.01 * np.random.default_rng(3).standard_normal(4))
    with pytest.raises(ValueError, match=r"noise_std: 4 values, one per x, x_dot, theta, "
                                         r"theta_dot, do not fit the double_cart_pole"):
        Sensor(noise_std=(0.1, 0.0, 0.1, 0.0)).on(DOUBLE)


def test_outputs_unknown_to_the_plant_are_refused_by_name():
    with pytest.raises(ValueError, match=r"the output\(s\) x are not states of the furuta "
                                         r"plant, whose states are phi, phi_dot, theta, "
                                         r"theta_dot"):
        ENCODERS.on(FURUTA)
    with pytest.raises(ValueError, match="in state order"):
        Sensor(outputs=("theta2", "x")).on(DOUBLE)
    with pytest.raises(ValueError, match="not states of the acrobot"):
        KalmanFilter(ACROBOT, Sensor(outputs=("x", "theta1")))
    with pytest.raises(ValueError, match=r"compiled measurement is the cart-pole's"):
        Sensor.encoders(DOUBLE).kernel_args()


def test_a_sensor_of_a_mechanism_reads_back_from_its_table():
    enc = Sensor.encoders(DOUBLE)
    assert Sensor.from_mapping(enc.to_dict()) == enc
    back = Sensor.from_mapping(FULL_STATE.to_dict())
    assert back == FULL_STATE and back.on(DOUBLE).full_state


def test_the_derived_cart_pole_gets_the_hand_written_cart_poles_filter():
    """cart_pole() (derived from its Lagrangian) and CartPole(PAPER) share M, m, l, J, g; the
    filter's linear model leaves the paper's dry friction out, so with the same noise model
    both filters have the same gain (the derivation equals the hand-written physics)."""
    from plant.mechanisms import cart_pole

    kw = dict(dt=0.01, QN=4.0, RN=[1e-8, 1e-6])
    derived, hand = KalmanFilter(cart_pole(), ENCODERS, **kw), KalmanFilter(CartPole(PAPER),
                                                                             ENCODERS, **kw)
    np.testing.assert_allclose(derived.M, hand.M, rtol=1e-8, atol=1e-12)
    assert derived.step_options is not None        # the cart-pole's layout: compiled step
    y = np.array([0.01, math.nan, 0.05, math.nan])
    np.testing.assert_allclose(derived.update(0.0, y), hand.update(0.0, y), rtol=1e-8)


def test_the_harness_checks_a_sensor_against_the_plant_it_runs():
    from analysis import simulate

    with pytest.raises(ValueError, match=r"theta1, theta2 are not states of the .* x, x_dot, "
                                         r"theta, theta_dot"):
        simulate(CartPole(PAPER), PID(-200.0, 0.0, 0.0), [0.0, 0.0, 0.1, 0.0], 0.01,
                 sensor=Sensor.encoders(DOUBLE))
    traj = simulate(CartPole(PAPER), PID(-200.0, 0.0, -100.0), [0.0, 0.0, 0.1, 0.0], 0.05,
                    sensor=Sensor.encoders(CartPole(PAPER)))
    ref = simulate(CartPole(PAPER), PID(-200.0, 0.0, -100.0), [0.0, 0.0, 0.1, 0.0], 0.05,
                   sensor=ENCODERS)
    np.testing.assert_array_equal(traj.s, ref.s)


def test_reads_are_checked_against_the_plants_names():
    enc = Sensor.encoders(DOUBLE)
    pid = PID(-1.0, 0.0, 0.0, plant=DOUBLE, output="theta2")
    assert controller_reads(pid, DOUBLE.state_names) == ("theta2",)
    check_reads(pid, enc)                                  # theta2 is measured
    lqr = LQR(DOUBLE, *WEIGHTS["double_cart_pole"])
    assert controller_reads(lqr, DOUBLE.state_names) == DOUBLE.state_names
    with pytest.raises(ValueError, match="missing: x_dot, theta1_dot, theta2_dot"):
        check_reads(lqr, enc)
    with pytest.raises(ValueError, match="unknown state name 'theta'"):
        check_reads(PID(-1.0, 0.0, 0.0), enc)              # the cart-pole's PID reads theta
    policy = PolicyController(lambda obs: [obs.sum()], reads=("x", "theta2"), plant=DOUBLE)
    assert policy.reads == ("x", "theta2")
    assert policy(0.0, np.array([1.0, 9.0, 9.0, 9.0, 2.0, 9.0])) == 3.0


# -- the Kalman filter on a mechanism -------------------------------------------------------
@pytest.mark.parametrize("mech", [DOUBLE, FURUTA, ACROBOT], ids=lambda m: m.name)
def test_the_kalman_gain_is_the_discrete_riccati_solution_of_the_sampled_linearisation(mech):
    dt, sd = 0.01, 0.5
    sensor = Sensor.encoders(mech)
    p = len(sensor.outputs)
    rn = np.diag(np.linspace(1e-6, 3e-6, p))
    kf = KalmanFilter(mech, sensor, dt, QN=sd ** 2, RN=rn)
    a, b = zoh(*mech.jacobians(), dt)
    c = np.eye(mech.n_states)[[mech.state_index(o) for o in sensor.outputs]]
    P = solve_discrete_are(a.T, c.T, b @ b.T * sd ** 2, rn)
    M = P @ c.T @ np.linalg.inv(c @ P @ c.T + rn)
    np.testing.assert_allclose(kf.P, P, rtol=1e-6, atol=1e-12 * np.abs(P).max())
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9 * np.abs(M).max())
    np.testing.assert_allclose(np.sort_complex(kf.poles),
                               np.sort_complex(np.linalg.eigvals(a - a @ M @ c)), atol=1e-8)
    assert kf.step_options is None and np.max(np.abs(kf.poles)) < 1.0


def test_the_filter_wraps_the_innovation_of_every_angle():
    kf = KalmanFilter(ACROBOT, dt=0.01)
    y = np.array([math.pi + 0.01, math.nan, -0.02, math.nan])
    turned = y + np.array([2 * math.pi, 0.0, -2 * math.pi, 0.0])
    kf.reset()
    first = kf.update(0.0, y)
    kf.reset()
    np.testing.assert_allclose(kf.update(0.0, turned), first, rtol=0.0, atol=1e-12)
    # the first update corrects the target by M times the innovation, nothing else
    e = np.array([0.01, -0.02])
    np.testing.assert_allclose(first, ACROBOT.target + kf.M @ e, rtol=1e-12, atol=1e-15)
    assert kf.last_info["innovation[0]"] == pytest.approx(0.01, abs=1e-12)
    ekf = ExtendedKalmanFilter(ACROBOT, dt=0.01)
    ekf.reset()
    a = ekf.update(0.0, y)
    ekf.reset()
    np.testing.assert_allclose(ekf.update(0.0, turned), a, rtol=0.0, atol=1e-12)


def test_the_ekf_settles_at_the_kalman_filters_covariance_near_the_target():
    """At the target with exact readings the EKF's model is the linearisation (its RK4 step
    differs from the zero-order hold by O(dt^5)): its covariance after a correction tends to
    the KF's, (I - M C) P."""
    dt = 0.01
    kf = KalmanFilter(FURUTA, dt=dt)
    ekf = ExtendedKalmanFilter(FURUTA, dt=dt, P0=np.eye(4) * 1e-4)
    y = FURUTA.target.copy()
    for k in range(3000):
        x = ekf.update(k * dt, y, 0.0)
    np.testing.assert_allclose(x, FURUTA.target, atol=1e-12)
    post = (np.eye(4) - kf.M @ kf.C) @ kf.P
    np.testing.assert_allclose(ekf.P, post, rtol=1e-3, atol=1e-6 * np.abs(post).max())


def test_the_filters_estimation_error_is_consistent_with_its_covariance():
    """NEES on the double pendulum under LQG: a random input force of the filter's own
    standard deviation held over each sample, Gaussian measurement noise of its own RN. The
    mean of e' P^-1 e (P after the correction) over K samples is chi-square with K n degrees
    of freedom divided by K for independent samples; the samples are correlated over about
    the filter's time constant, so the bound uses K / tau effective samples."""
    dt, sd = 0.01, 0.5
    noise = (1e-3, 2e-3, 2e-3)
    sensor = Sensor(outputs=("x", "theta1", "theta2"), noise_std=noise).on(DOUBLE)
    Q, R = WEIGHTS["double_cart_pole"]
    lqg = LQG(DOUBLE, sensor, dt, Q, R, QN=sd ** 2, RN=np.square(noise))
    rng = np.random.default_rng(7)
    S, sim, samples = closed_loop(DOUBLE, lqg, sensor, DOUBLE.target, 40.0, rng=rng,
                                  force_noise=sd)
    assert sim.completed, sim.message
    kf = lqg.estimator
    # the estimate at each sample, replayed: the same readings, commands and filter
    rng = np.random.default_rng(7)
    lqg.reset()
    errs = []
    for k, s in enumerate(samples):
        lqg(k * dt, sensor.measure(k * dt, s, rng))
        rng.standard_normal()                       # the force draw of the loop above
        errs.append(np.array([lqg.last_info[f"xhat[{i}]"] for i in range(6)]) - s)
    errs = np.array(errs[200:])                     # after the start-up transient
    post = (np.eye(6) - kf.M @ kf.C) @ kf.P
    nees = np.einsum("ki,ij,kj->k", errs, np.linalg.inv(post), errs)
    n, tau = 6, 1.0 / (1.0 - np.max(np.abs(kf.poles)))
    k_eff = len(nees) / tau
    half_width = 3.0 * math.sqrt(2.0 * n / k_eff)          # 3 sigma of chi2(k n) / k
    assert abs(np.mean(nees) - n) < half_width, (np.mean(nees), half_width)


def test_the_ekfs_disturbance_state_finds_a_constant_torque_on_the_furuta_arm():
    """A constant torque on the arm, the loop closed by an LQR on the true state, the EKF
    (disturbance augmented) fed the encoders and the commanded torque: the integrating
    disturbance model has no steady-state bias, so its estimate settles at the torque."""
    from controllers.estimators.ekf import EKFSettings

    d, dt = 0.002, 0.01
    lqr = LQR(FURUTA, *WEIGHTS["furuta"], dt=dt)
    ekf = ExtendedKalmanFilter(FURUTA, dt=dt, settings=EKFSettings(disturbance=True))
    assert ekf.disturbance and len(ekf.update(0.0, FURUTA.target)) == 5
    enc = Sensor.encoders(FURUTA)
    sim = Simulator(FURUTA, 1e-3, "rk4")
    s = sim.reset(FURUTA.target)
    ekf.reset()
    u = 0.0
    for k in range(8000):
        if k % 10 == 0:
            xh = ekf.update(k * 1e-3, enc.measure(k * 1e-3, s), u)
            u = lqr(k * 1e-3, s)
        s = sim.step(u, d)
    assert sim.completed
    assert xh[4] == pytest.approx(d, rel=0.01)
    assert ekf.last_info["xhat[4]"] == xh[4]


# -- LQG from angle and position measurements only -----------------------------------------
@pytest.mark.parametrize("mech, s0", [
    (DOUBLE, [0.0, 0.0, 0.1, 0.0, 0.1, 0.0]),
    (FURUTA, [0.0, 0.0, 0.1, 0.0]),
    (ACROBOT, [math.pi + 0.05, 0.0, -0.05, 0.0]),
], ids=["double_cart_pole", "furuta", "acrobot"])
def test_lqg_from_encoders_balances_the_library_mechanisms(mech, s0):
    """Encoders only (every coordinate quantised, no velocity): every angle within 0.01 rad
    of its target throughout the last second, positions on a +-5 m track; the loop's poles
    are the regulator's and the filter's (the separation principle, from the closed loop's
    own matrix in the state (x, x_hat))."""
    Q, R = WEIGHTS[mech.name]
    lqg = LQG(mech, dt=0.01, Q=Q, R=R)
    assert lqg.reads == tuple(mech.coordinates)
    S, sim, _ = closed_loop(mech, lqg, Sensor.encoders(mech), s0, 10.0)
    assert sim.completed, sim.message
    for a in mech.angles:
        i = mech.state_index(a)
        assert np.max(np.abs(S[-1000:, i] - mech.target[i])) < 0.01, a
    for p in mech.positions:
        assert np.max(np.abs(S[:, mech.state_index(p)])) < 5.0
    kf, n = lqg.estimator, mech.n_states
    A, B, C, M, K = kf.A, kf.B, kf.C, kf.M, lqg.K
    top = np.hstack([A, -B @ K])
    bottom = np.hstack([M @ C @ A, (np.eye(n) - M @ C) @ (A - B @ K) - M @ C @ B @ K])
    loop = np.linalg.eigvals(np.vstack([top, bottom]))
    np.testing.assert_allclose(np.sort_complex(loop), np.sort_complex(lqg.closed_loop_poles),
                               atol=1e-7)
    assert np.max(np.abs(loop)) < 1.0


def test_lqg_from_the_ekf_balances_the_double_pendulum():
    Q, R = WEIGHTS["double_cart_pole"]
    ctrl = Observed(LQR(DOUBLE, Q, R, dt=0.01), ExtendedKalmanFilter(DOUBLE, dt=0.01))
    S, sim, _ = closed_loop(DOUBLE, ctrl, Sensor.encoders(DOUBLE),
                            [0.0, 0.0, 0.1, 0.0, 0.1, 0.0], 6.0)
    assert sim.completed, sim.message
    assert np.max(np.abs(S[-1000:, [2, 4]])) < 0.01


# -- the PID on a named output ---------------------------------------------------------------
def test_the_pid_reads_its_output_by_name():
    assert PID(1.0, 0.0, 0.0, plant=DOUBLE).output == "theta1"     # first unactuated angle
    assert PID(1.0, 0.0, 0.0, plant=FURUTA).output == "theta"
    acro = PID(2.0, 0.5, 0.1, dt=0.01, plant=ACROBOT)
    assert acro.output == "theta1" and acro.setpoint == math.pi      # the target
    # the first command by hand: e = wrap(theta1 - pi); u = kp e + ki dt e + kd e / dt
    for theta1 in (math.pi + 0.1, -math.pi + 0.1):
        acro.reset()
        e = 0.1
        assert acro(0.0, np.array([theta1, 5.0, 3.0, 7.0])) == pytest.approx(
            2.0 * e + 0.5 * 0.01 * e + 0.1 * e / 0.01, rel=1e-12)
    pid = PID(-3.0, 0.0, 0.0, plant=DOUBLE, output="theta2")
    assert pid.reads == ("theta2",) and pid.measured_index == 4
    assert pid(0.0, np.array([9.0, 9.0, 9.0, 9.0, 0.2, 9.0])) == pytest.approx(-0.6)
    assert pid.compiled_law() is None
    with pytest.raises(ValueError, match="compiled kernels run the cart-pole"):
        pid.kernel_options()
    assert pid.linear_loop().label.endswith("on theta2")


def test_the_pid_on_the_cart_pole_is_unchanged_by_naming_its_output():
    s = np.array([0.1, -0.2, 0.05, 0.3])
    for named, old in [(PID(-200.0, -20.0, -100.0, output="theta"),
                        PID(-200.0, -20.0, -100.0)),
                       (PID(2.0, 0.0, 1.0, output="x", plant=CartPole(PAPER)),
                        PID(2.0, 0.0, 1.0, settings=PIDSettings(measured_index=0)))]:
        for k in range(5):
            assert named(k * 1e-3, s + k * 1e-3) == old(k * 1e-3, s + k * 1e-3)
        np.testing.assert_array_equal(named.compiled_law().options, old.compiled_law().options)


def test_a_named_output_the_plant_lacks_is_refused():
    with pytest.raises(ValueError, match=r"output must be one of the plant's states x, x_dot, "
                                         r"theta, theta_dot, got 'theta1' \(another plant's "
                                         r"state: pass plant=\)"):
        PID(1.0, 0.0, 0.0, output="theta1")
    with pytest.raises(ValueError, match="states phi, phi_dot, theta, theta_dot, got 'x'"):
        PID(1.0, 0.0, 0.0, output="x", plant=FURUTA)
    with pytest.raises(ValueError, match="measured_index indexes the cart-pole's state"):
        PID(1.0, 0.0, 0.0, plant=DOUBLE, settings=PIDSettings(measured_index=0))
    with pytest.raises(ValueError, match="dry-friction compensation is the cart-pole's"):
        PID(1.0, 0.0, 0.0, plant=DOUBLE, friction_compensation=10.0)
    with pytest.raises(ValueError, match="shape \\(6,\\)"):
        PID(1.0, 0.0, 0.0, plant=DOUBLE)(0.0, np.zeros(4))


def test_the_papers_pid_on_theta1_of_the_double_pendulum_runs_and_fails():
    """A valid experiment: the paper's RMSE-optimal PID on theta1 alone cannot hold the
    second link; the run stops once an angle leaves 90 degrees of its target, marked not
    completed with the reason."""
    pid = PID(*PAPER_GAIN_SETS["RMSE"], plant=DOUBLE)
    S, sim, _ = closed_loop(DOUBLE, pid, FULL_STATE.on(DOUBLE), [0.0, 0.0, 0.1, 0.0, 0.1, 0.0],
                            15.0, theta_limit=math.pi / 2)
    assert not sim.completed
    assert sim.message.startswith("diverged:") and "t = " in sim.message
    assert np.max(np.abs(S[-1, [2, 4]])) > math.pi / 2 - 0.1


# -- what cannot apply says so ---------------------------------------------------------------
def test_swing_up_refuses_a_mechanism_in_one_line():
    with pytest.raises(TypeError, match=r"^plant: SwingUp's energy law is the cart-pole's .*"
                                        r"the furuta plant$"):
        SwingUp(FURUTA)
