"""Estimators, Observed and LQG: the gains against python-control computed here, the error
decay against the spectral radius, the EKF against the KF to first order, the separation
principle, LQG balancing the paper's plant from encoders, and bad set-ups refused."""
from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
import pytest

from analysis import margins
from controllers import (LQG, LQR, EKFSettings, ExtendedKalmanFilter, FullStateEstimator, KalmanFilter,
                         Observed)
from controllers.estimators.kalman import Estimator, consistent_noise, default_noise
from plant import CTMS, ENCODERS, FULL_STATE, PAPER, CartPole, Sensor, Simulator
from plant.sensors import CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION

from .reference import linear_model, zoh

PLANT = CartPole(PAPER)
DT = 0.01
C_XTH = np.eye(4)[[0, 2]]




def encoder_rn():
    """Uniform quantisation noise q^2 / 12 of the two encoders, from their resolutions (the
    IP02's cart encoder: 1 cm per 6.01 rack teeth, 56-tooth pinion, 4096 counts per turn)."""
    q_x = 0.01 / 6.01 * 56 / 4096
    q_th = 2 * math.pi / 4096
    return np.diag([q_x ** 2 / 12, q_th ** 2 / 12])


# --- the gain ------------------------------------------------------------------------------
def test_kalman_gain_equals_python_controls_dlqe_on_the_zoh_model():
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    force_sd = PAPER.mu * (PAPER.M + PAPER.m) * PAPER.g          # 29.4 N, the dead zone
    QN = np.array([[force_sd ** 2]])
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    np.testing.assert_allclose(kf.QN, QN, rtol=1e-12)
    # the white part is q^2 / 12 (default_noise without a sample time); the filter's RN
    # inflates it to the fixed point checked by quantisation_factors
    np.testing.assert_allclose(default_noise(PLANT, ENCODERS)[1], encoder_rn(), rtol=1e-12)
    RN = kf.RN
    k = quantisation_factors(Ad, Bd, QN, RN, np.diag(encoder_rn()), np.zeros(2))
    assert k[1] > 10.0                       # the rod's encoder: its error is not white
    L, P, E = ct.dlqe(Ad, Bd, C_XTH, QN, RN)
    np.testing.assert_allclose(kf.L, L, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(kf.P, P, rtol=1e-6, atol=1e-12)
    # the filter form: M = P C^T (C P C^T + R)^-1 and python-control's predictor L = Ad M
    M = P @ C_XTH.T @ np.linalg.inv(C_XTH @ P @ C_XTH.T + RN)
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(Ad @ kf.M, L, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(kf.poles),
                               np.sort_complex(np.linalg.eigvals(Ad - L @ C_XTH)), atol=1e-9)
    # an explicit QN (a 4x4 state covariance) and RN are used as given
    kf2 = KalmanFilter(PLANT, ENCODERS, DT, QN=np.eye(4) * 1e-4, RN=[1e-6, 1e-5])
    L2 = ct.dlqe(Ad, np.eye(4), C_XTH, np.eye(4) * 1e-4, np.diag([1e-6, 1e-5]))[0]
    np.testing.assert_allclose(kf2.L, L2, rtol=1e-6, atol=1e-12)


def quantisation_factors(Ad, Bd, QN, RN, quant, white, tol=2e-3):
    """Check the defining property of the default ``RN`` on the model ``(Ad, Bd)`` with
    python-control's ``dlqe``, and return its factors ``k`` (``RN = diag(white + k quant)``):
    each ``k_i >= 1``; the filter's predicted variance of each quantised output given the
    others is at least ``quant_i``, and equal to it where ``k_i > 1``."""
    quant, white = np.asarray(quant, dtype=float), np.asarray(white, dtype=float)
    assert np.count_nonzero(RN - np.diag(np.diag(RN))) == 0
    k = np.where(quant > 0, (np.diag(RN) - white) / np.where(quant > 0, quant, 1.0), 1.0)
    assert np.all(k >= 1.0 - 1e-12), k
    _, P, _ = ct.dlqe(Ad, Bd, C_XTH, QN, RN)
    given_others = 1.0 / np.diag(np.linalg.inv(C_XTH @ P @ C_XTH.T))
    for ki, v, q in zip(k, given_others, quant):
        if q > 0:
            assert v >= q * (1 - tol), (v, q)
            if ki > 1.0 + 1e-9:
                assert v == pytest.approx(q, rel=tol)
    return k


def test_default_measurement_noise_adds_the_sensor_noise_and_the_quantisation():
    noisy = Sensor(outputs=("x", "theta"), resolution=(1e-3, 2e-3), noise_std=(3e-3, 0.0))
    white = default_noise(PLANT, noisy)[1]
    np.testing.assert_allclose(np.diag(white), [9e-6 + 1e-6 / 12, 4e-6 / 12], rtol=1e-12)
    kf = KalmanFilter(PLANT, noisy, DT)
    Ad, Bd = zoh(*linear_model(PAPER), DT)
    quantisation_factors(Ad, Bd, kf.QN, kf.RN, np.array([1e-6, 4e-6]) / 12, [9e-6, 0.0])
    np.testing.assert_allclose(default_noise(PLANT, noisy, DT)[1], kf.RN, rtol=1e-12)
    exact = Sensor(outputs=("x", "theta"))         # no noise, no quantisation: a floor
    np.testing.assert_allclose(np.diag(KalmanFilter(PLANT, exact, DT).RN), 1e-12, rtol=1e-12)
    with pytest.raises(ValueError, match="sensor"):   # theta alone cannot see the cart
        KalmanFilter(PLANT, Sensor(outputs=("theta",)), DT)
    assert CART_ENCODER_RESOLUTION ** 2 / 12 == pytest.approx(encoder_rn()[0, 0])
    assert ROD_ENCODER_RESOLUTION ** 2 / 12 == pytest.approx(encoder_rn()[1, 1])


# --- convergence at the rate of the poles ----------------------------------------------------
def _error_decay(est, step, n=600, k0=200, x0=(0.05, 0.0, 0.1, 0.0)):
    """Run ``est`` on a plant ``x -> step(x, u)`` measured exactly in x and theta, started
    from an estimate of zero; return the error norms."""
    K = np.array(LQR(PLANT, dt=DT).K)
    x = np.array(x0, dtype=float)
    est.reset()
    errs, u = [], 0.0
    for k in range(n):
        y = np.full(4, np.nan)
        y[[0, 2]] = x[[0, 2]]
        xh = est.update(k * DT, y, u)
        errs.append(np.linalg.norm(x - xh))
        u = float(-(K @ x)[0])           # any known input: the error does not depend on it
        x = step(x, u)
    errs = np.array(errs)
    return errs, (errs[n - 1] / errs[k0]) ** (1.0 / (n - 1 - k0))


def test_kalman_filter_error_decays_at_the_spectral_radius_of_its_poles():
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    rho = float(np.max(np.abs(kf.poles)))
    errs, rate = _error_decay(kf, lambda x, u: Ad @ x + Bd[:, 0] * u)
    assert errs[-1] < 1e-6 * errs[0]
    # a near-double pole adds a factor k: (600/200)^(1/400) = 1.003 at most
    assert rho <= rate <= rho * 1.004, (rate, rho)


def test_ekf_error_on_its_own_model_decays_at_the_kalman_filters_rate():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    f = PLANT.casadi_step("rk4", DT)
    rho = float(np.max(np.abs(KalmanFilter(PLANT, ENCODERS, DT).poles)))
    errs, rate = _error_decay(ekf, lambda x, u: np.asarray(f(x, u)).ravel(),
                              x0=(0.01, 0.0, 0.02, 0.0))
    assert errs[-1] < 1e-5 * errs[0]
    assert rate == pytest.approx(rho, rel=0.01), (rate, rho)


# --- the EKF equals the KF near upright, to first order --------------------------------------
def test_ekf_equals_the_kf_near_upright_to_first_order():
    """Two updates from a deviation of size d: the difference is of higher order than d.

    It scales as d^3, not only d^2: the cart-pole is mirror-symmetric (the dynamics are odd
    in (s, u)), so the step has no quadratic term and its Jacobian (hence the EKF's
    covariance and gain) changes only at second order."""
    direction = np.array([0.3, -0.5, 1.0, 0.8])
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)          # P0: the KF's covariance
    diffs = []
    for d in (0.02, 0.01, 0.005):
        s = d * direction
        out = []
        for est in (kf, ekf):
            est.reset()
            y = np.full(4, np.nan)
            y[[0, 2]] = s[[0, 2]]
            est.update(0.0, y, 0.0)
            y[[0, 2]] = 1.1 * s[[0, 2]]
            out.append(est.update(DT, y, 0.0))
        diffs.append(np.linalg.norm(out[0] - out[1]))
        assert diffs[-1] < 0.05 * d          # the same estimate up to a small remainder
    for big, small in zip(diffs, diffs[1:]):
        assert big / small == pytest.approx(8.0, rel=0.1)


def test_the_ekfs_model_is_the_plants_step_with_its_dead_zone():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    x = np.array([0.0, 0.0, 0.05, 0.0])
    inside = PAPER.coulomb_force * 0.9                       # the dead zone eats it all
    a = ekf.predict(x, inside)[0]
    b = ekf.predict(x, 0.0)[0]
    np.testing.assert_array_equal(a, b)
    c = np.asarray(PLANT.casadi_step("rk4", DT)(x, 100.0)).ravel()
    np.testing.assert_allclose(ekf.predict(x, 100.0)[0], c, rtol=1e-14)


# --- separation principle --------------------------------------------------------------------
def test_lqg_closed_loop_poles_are_the_regulators_and_the_estimators():
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    lqg = LQG(PLANT)
    K, M = np.array(lqg.K), np.array(lqg.M)
    QN, RN = lqg.estimator.QN, lqg.estimator.RN
    L = ct.dlqe(Ad, Bd, C_XTH, QN, RN)[0]
    expect = np.concatenate([np.linalg.eigvals(Ad - Bd @ K), np.linalg.eigvals(Ad - L @ C_XTH)])
    # the closed loop written from the filter's equations, states (x, x_pred):
    #   x_hat = x_pred + M C (x - x_pred); u = -K x_hat; x+ = Ad x + Bd u; x_pred+ = Ad x_hat + Bd u
    xh_x, xh_p = M @ C_XTH, np.eye(4) - M @ C_XTH          # x_hat = xh_x x + xh_p x_pred
    top = np.hstack([Ad - Bd @ K @ xh_x, -Bd @ K @ xh_p])
    bottom = np.hstack([(Ad - Bd @ K) @ xh_x, (Ad - Bd @ K) @ xh_p])
    cl = np.linalg.eigvals(np.vstack([top, bottom]))
    srt = np.sort_complex
    np.testing.assert_allclose(srt(cl), srt(expect), atol=1e-7)
    m = margins(PLANT, lqg)
    assert m.stable and m.consistent is True
    np.testing.assert_allclose(srt(np.asarray(m.closed_loop_poles)), srt(expect), atol=1e-7)
    np.testing.assert_allclose(srt(lqg.closed_loop_poles), srt(expect), atol=1e-7)


def test_lqg_margins_the_continuous_lqr_guarantee_is_lost_with_a_slow_estimator():
    """Continuous LQR: GM in [1/2, inf), PM >= 60 deg, Ms = 1. LQG on noisy encoders with a
    small force noise (a slow filter) has a finite upper gain margin, less than 45 degrees of
    phase margin and Ms > 1.5 (the discrete LQR at the same sample time: 68 degrees)."""
    lqr = margins(PLANT, LQR(PLANT))
    assert lqr.gain_margins[0] <= 0.5 and lqr.gain_margins[1] == math.inf
    assert lqr.phase_margin >= 60.0
    noisy = Sensor(outputs=("x", "theta"), resolution=ENCODERS.resolution,
                   noise_std=(1e-3, 2e-3), name="noisy encoders")
    slow = margins(PLANT, LQG(PLANT, sensor=noisy, QN=1.0))
    assert slow.stable
    assert math.isfinite(slow.gain_margins[1]) and slow.phase_margin < 45.0 and slow.ms > 1.5
    # the default filter (force noise at the plant input, near-exact encoders) nearly
    # recovers the discrete LQR's loop: loop transfer recovery
    dlqr = margins(PLANT, LQR(PLANT, dt=DT))
    lqg = margins(PLANT, LQG(PLANT))
    assert lqg.phase_margin == pytest.approx(dlqr.phase_margin, abs=2.0)
    assert lqg.ms == pytest.approx(dlqr.ms, rel=0.02)


def test_observed_linear_loop_needs_linear_parts():
    obs = Observed(LQR(PLANT, dt=DT), ExtendedKalmanFilter(PLANT, ENCODERS, DT))
    with pytest.raises(ValueError, match="linear estimator"):
        obs.linear_loop()
    obs = Observed(LQR(PLANT, dt=DT, integral_action=True), KalmanFilter(PLANT, ENCODERS, DT))
    with pytest.raises(ValueError, match="integral"):
        margins(PLANT, obs)


# --- the closed loop from encoders -----------------------------------------------------------
def encoder_loop(ctrl, theta0=0.3, t_final=15.0, sensor=ENCODERS):
    """The plant at 1 ms (the paper's integrator), the controller every 10 ms from the
    sensor's reading, its force held in between."""
    sim = Simulator(PLANT, 1e-3, "paper")
    s = sim.reset([0.0, 0.0, theta0, 0.0])
    ctrl.reset()
    rng = np.random.default_rng(0)
    every = int(round(DT / 1e-3))
    th, x, u = [], [], 0.0
    for k in range(int(round(t_final / 1e-3))):
        if k % every == 0:
            u = ctrl(k * 1e-3, sensor.measure(k * 1e-3, s, rng))
        s = sim.step(u)
        assert sim.completed, sim.message
        th.append(s[2])
        x.append(s[0])
    last = slice(-1000, None)
    return float(np.max(np.abs(th[last]))), float(np.max(np.abs(x[last])))


@pytest.mark.slow
def test_lqg_balances_the_paper_plant_from_encoders():
    th_lqg, x_lqg = encoder_loop(LQG(PLANT))
    th_fc, x_fc = encoder_loop(LQG(PLANT, friction_compensation=True))
    # plain LQG: the dead zone's limit cycle, as plain LQR's (~0.02 rad) from the exact state
    th_lqr, _ = encoder_loop(LQR(PLANT, dt=DT), sensor=FULL_STATE)
    assert 0.005 < th_lqg < 0.05 and 0.5 * th_lqr < th_lqg < 2 * th_lqr
    # compensated: within about one count of the rod's encoder (the measurement's limit)
    assert th_fc < 1.0 * ROD_ENCODER_RESOLUTION and x_fc < 0.01
    assert th_fc < th_lqg / 10
    # the EKF in the same loop does as well
    ekf_fc = Observed(LQR(PLANT, dt=DT, friction_compensation=True),
                      ExtendedKalmanFilter(PLANT, ENCODERS, DT))
    assert encoder_loop(ekf_fc)[0] < 1.0 * ROD_ENCODER_RESOLUTION


# --- Observed ----------------------------------------------------------------------------------
def test_observed_with_the_full_state_estimator_is_the_controller_itself():
    rng = np.random.default_rng(3)
    states = rng.uniform(-0.3, 0.3, (50, 4))
    obs = Observed(LQR(PLANT), FullStateEstimator())
    ref = LQR(PLANT)
    assert obs.dt is None and obs.reads == ("x", "x_dot", "theta", "theta_dot")
    assert [obs(0.0, s) for s in states] == [ref(0.0, s) for s in states]
    assert isinstance(FullStateEstimator(), Estimator)
    assert isinstance(KalmanFilter(PLANT), Estimator)


def test_observed_reads_and_reports_what_the_estimator_does():
    lqg = LQG(PLANT)
    assert lqg.reads == ("x", "theta") and lqg.dt == DT
    assert lqg.L.shape == (4, 2) and lqg.K.shape == (1, 4)
    y = np.array([0.01, np.nan, 0.05, np.nan])
    u = lqg(0.0, y)
    info = lqg.last_info
    assert set(info) >= {"xhat[0]", "xhat[1]", "xhat[2]", "xhat[3]", "innovation[0]",
                         "innovation[2]", "u_unsat"}
    # first update: no prediction, x_hat = M y (initial estimate zero)
    xh = np.array(lqg.M) @ y[[0, 2]]
    np.testing.assert_allclose([info[f"xhat[{i}]"] for i in range(4)], xh, rtol=1e-12)
    assert info["innovation[2]"] == pytest.approx(0.05, rel=1e-12)
    assert u == pytest.approx(float(-(np.array(lqg.K) @ xh)[0]), rel=1e-12)
    # second update predicts with that command
    u2 = lqg(DT, y)
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    pred = Ad @ xh + Bd[:, 0] * u
    assert lqg.last_info["innovation[0]"] == pytest.approx(0.01 - pred[0], rel=1e-9, abs=1e-15)
    assert math.isfinite(u2)


def test_the_kf_predicts_with_the_saturated_force():
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    y = np.array([0.0, np.nan, 0.0, np.nan])
    kf.update(0.0, y, 0.0)
    a = kf.update(DT, y, 1e6)
    kf.reset()
    kf.update(0.0, y, 0.0)
    b = kf.update(DT, y, PAPER.force_limit)
    np.testing.assert_array_equal(a, b)


def test_the_kf_moves_the_angle_the_short_way_across_pi():
    """An estimate just above -pi and a measurement just below +pi are 0.02 rad apart, not
    2 pi - 0.02: the update is the filter form written out here with the innovation wrapped
    by hand, and measuring the same angle as ``theta - 2 pi`` gives the same estimate."""
    x0 = np.array([0.0, 0.0, -math.pi + 0.01, 0.0])
    kf = KalmanFilter(PLANT, ENCODERS, DT, x0=x0)
    M, Ad, Bd = np.asarray(kf.M), np.asarray(kf.A), np.asarray(kf.B)[:, 0]
    z1 = np.array([0.001, math.pi - 0.01])                  # x, theta
    z2 = np.array([0.002, math.pi - 0.03])
    u = 5.0
    e1 = np.array([z1[0] - x0[0], -0.02])                   # theta: -0.02, the short way
    x1 = x0 + M @ e1
    pred = Ad @ x1 + Bd * u
    e2 = np.array([z2[0] - pred[0], (z2[1] - 2 * math.pi) - pred[2]])
    assert abs(e2[1]) < 0.5                                 # near -pi: a small innovation
    x2 = pred + M @ e2
    for shift in (0.0, -2 * math.pi):                       # the same angle, two readings
        kf.reset()
        got1 = kf.update(0.0, np.array([z1[0], np.nan, z1[1] + shift, np.nan]), 0.0)
        assert kf.last_info["innovation[2]"] == pytest.approx(-0.02, abs=1e-12)
        got2 = kf.update(DT, np.array([z2[0], np.nan, z2[1] + shift, np.nan]), u)
        np.testing.assert_allclose(got1, x1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got2, x2, rtol=1e-12, atol=1e-12)
        assert kf.last_info["innovation[2]"] == pytest.approx(e2[1], abs=1e-12)


def test_the_ekf_moves_the_angle_the_short_way_across_pi():
    """The EKF's first correction (no prediction) is ``x0 + K e`` with ``K = P0 C^T S^-1``;
    the angle's innovation is the wrapped -0.02 rad, computed here."""
    x0 = np.array([0.0, 0.0, -math.pi + 0.01, 0.0])
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, x0=x0)
    P0 = ekf.P0
    K = P0 @ C_XTH.T @ np.linalg.inv(C_XTH @ P0 @ C_XTH.T + ekf.RN)
    z = np.array([0.001, math.pi - 0.01])
    expected = x0 + K @ np.array([z[0], -0.02])
    got = ekf.update(0.0, np.array([z[0], np.nan, z[1], np.nan]), 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert ekf.last_info["innovation[2]"] == pytest.approx(-0.02, abs=1e-12)


# --- bad set-ups ----------------------------------------------------------------------------
@pytest.mark.parametrize("make, match", [
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, QN=-1.0), "QN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, QN=np.ones((3, 3))), "QN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, QN=[[1.0, 2.0], [0.0, 1.0]]), "QN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, RN=[1e-6, 1e-6, 1e-6]), "RN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, RN=[1e-6, 0.0]), "RN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, RN=[[1e-6, 1.0], [0.0, 1e-6]]), "RN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, RN="big"), "RN"),
    (lambda: KalmanFilter(PLANT, ENCODERS, 0.0), "dt"),
    (lambda: KalmanFilter(PLANT, ENCODERS, DT, s_eq=[0, 0, 0.3, 0]), "s_eq"),
    (lambda: ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=[[-1.0]]), "QN"),
    (lambda: ExtendedKalmanFilter(PLANT, ENCODERS, DT, P0=-np.eye(4)), "P0"),
    (lambda: ExtendedKalmanFilter(PLANT, ENCODERS, DT,
                                  settings=EKFSettings(integrator="paper")), "integrator"),
    (lambda: ExtendedKalmanFilter(PLANT, ENCODERS, DT,
                                  settings=EKFSettings(substeps=0)), "substeps"),
    (lambda: Observed(LQR(PLANT, dt=0.02), KalmanFilter(PLANT, ENCODERS, DT)), "dt"),
    (lambda: Observed(LQR(PLANT), KalmanFilter(PLANT, ENCODERS, DT)), "dt"),
    (lambda: LQG(PLANT, dt=None), "dt"),
    (lambda: LQG(PLANT, QN=float("nan")), "QN"),
])
def test_a_bad_setup_is_a_value_error_naming_it(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_wrong_types_and_bad_measurements_are_refused():
    with pytest.raises(TypeError, match="sensor"):
        KalmanFilter(PLANT, "encoders", DT)
    with pytest.raises(TypeError, match="plant"):
        ExtendedKalmanFilter(PAPER, ENCODERS, DT)
    with pytest.raises(TypeError, match="estimator"):
        Observed(LQR(PLANT, dt=DT), object())
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    with pytest.raises(ValueError, match="theta"):
        kf.update(0.0, [0.0, 0.0, np.nan, 0.0], 0.0)
    with pytest.raises(ValueError, match="y"):
        kf.update(0.0, [0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="u_prev"):
        kf.update(0.0, [0.0, np.nan, 0.0, np.nan], float("inf"))


def test_the_margins_command_puts_lqg_beside_both_lqrs(capsys):
    from reports.cli import main

    assert main(["margins", "--lqg"]) == 0
    out = capsys.readouterr().out
    table = out[out.rindex("controller"):].splitlines()
    rows = [r for r in table[2:] if r.strip()]
    assert len(rows) == 3 and rows[2].startswith("LQG(dt=0.01, encoders")
    pm = margins(PLANT, LQG(PLANT)).phase_margin
    assert f"{pm:.2f}" in rows[2]


# --- the compiled law (the fused kernel's seam) -------------------------------------------------
def test_the_compiled_law_is_the_kf_and_the_lqr_written_once():
    """The law run by hand equals the filter's matrix form and the LQR on its estimate; the
    fused kernel runs it bit-identically to the generic path (the contract tests)."""
    lqg = LQG(PLANT, friction_compensation=True)
    law = lqg.compiled_law()
    assert law is not None and law.memory_size == 6 and law.sample_time == DT
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    M = np.array(lqg.M)
    rng = np.random.default_rng(5)
    mem, x_ref, u_prev = (0.0,) * 6, np.zeros(4), 0.0
    for k in range(20):
        s = rng.uniform(-0.2, 0.2, 4)
        u, mem = law.law(k * DT, *s, law.gains, law.options, mem)
        pred = x_ref if k == 0 else Ad @ x_ref + Bd[:, 0] * u_prev
        x_ref = pred + M @ (s[[0, 2]] - pred[[0, 2]])
        np.testing.assert_allclose(mem[:4], x_ref, rtol=1e-9, atol=1e-12)
        assert u == lqg.controller(k * DT, np.array(mem[:4]))
        u_prev = u
    assert Observed(LQR(PLANT, dt=DT), ExtendedKalmanFilter(PLANT)).compiled_law() is None
    assert Observed(LQR(PLANT, dt=DT, integral_action=True),
                    KalmanFilter(PLANT)).compiled_law() is None
    assert Observed(LQR(PLANT, dt=DT), KalmanFilter(PLANT, x0=[0.1, 0, 0, 0])
                    ).compiled_law() is None


# --- consistency on quantised encoders (NEES) ------------------------------------------------
# The run and the statistic are benchmarks/bench_estimation_consistency.py's (one home: the
# documented table is its output): the NEES at every sample after the filter's start-up, and
# its time average's 95 % band with the effective sample size of the series' own
# autocorrelation (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4.2; Geyer 1992, sec. 3.3).
if "bench_estimation_consistency" in sys.modules:        # loaded by benchmarks/doc_results.py
    nees_bench = sys.modules["bench_estimation_consistency"]
else:
    _spec = importlib.util.spec_from_file_location(
        "bench_estimation_consistency",
        Path(__file__).resolve().parent.parent / "benchmarks" / "bench_estimation_consistency.py")
    nees_bench = importlib.util.module_from_spec(_spec)
    sys.modules["bench_estimation_consistency"] = nees_bench   # dataclasses look it up there
    _spec.loader.exec_module(nees_bench)


def ar1(a, n, seed=0):
    """An AR(1) series ``x[k] = a x[k-1] + w[k]`` of standard normal ``w``, stationary from
    its first sample (``x[0]`` of variance ``1 / (1 - a^2)``)."""
    rng = np.random.default_rng(seed)
    w = rng.normal(size=n)
    x = np.empty(n)
    x[0] = w[0] / math.sqrt(1.0 - a * a)
    for k in range(1, n):
        x[k] = a * x[k - 1] + w[k]
    return x


@pytest.mark.parametrize("a", [0.0, 0.5, 0.8])
def test_autocorrelation_time_of_an_ar1_series_is_its_closed_form(a):
    """The integrated autocorrelation time of AR(1) is ``sum_k a^|k| = (1 + a) / (1 - a)``
    (1, 3 and 9 here); Geyer's estimator over 100 000 samples is within 5 % of it."""
    tau = nees_bench.autocorrelation_time(ar1(a, 100_000))
    assert tau == pytest.approx((1.0 + a) / (1.0 - a), rel=0.05)


def test_consistency_band_of_independent_samples_is_the_chi_square_band():
    """On independent chi-square(4) samples ``tau`` is 1 (to 5 %), so the band is scipy's
    ``chi2.ppf((0.025, 0.975), 4 n) / n`` for nearly ``n`` samples; the mean lies in it and
    about 5 % of the samples lie beyond chi2.ppf(0.95, 4) = 9.488 (a table value)."""
    from scipy.stats import chi2

    n = 20_000
    c = nees_bench.consistency(np.random.default_rng(3).chisquare(4, n))
    assert c.tau == pytest.approx(1.0, abs=0.05) and c.n == n
    assert c.n_eff == pytest.approx(n / c.tau, rel=1e-12)
    assert (c.lo, c.hi) == pytest.approx((chi2.ppf(0.025, 4 * c.n_eff) / c.n_eff,
                                          chi2.ppf(0.975, 4 * c.n_eff) / c.n_eff), rel=1e-12)
    # the band's half width is about 1.96 sqrt(8 / n_eff) (chi-square's variance 2 dof)
    assert (c.hi - c.lo) / 2 == pytest.approx(1.96 * math.sqrt(8.0 / c.n_eff), rel=0.01)
    assert c.consistent and c.beyond == pytest.approx(0.05, abs=0.005)
    assert chi2.ppf(0.95, 4) == pytest.approx(9.488, abs=1e-3)


def test_consistency_band_widens_with_the_autocorrelation():
    """A correlated series of the same mean is worth fewer samples: the chi-square(4)
    samples each held for 10 samples have ``tau`` near 10 (the band that of n / 10)."""
    held = np.repeat(np.random.default_rng(4).chisquare(4, 5_000), 10)
    c = nees_bench.consistency(held)
    assert c.tau == pytest.approx(10.0, rel=0.1)
    assert c.hi - c.lo == pytest.approx(
        2 * 1.96 * math.sqrt(8.0 / (held.size / c.tau)), rel=0.02)


def test_consistency_refuses_a_bad_series_or_level():
    with pytest.raises(ValueError, match="series"):
        nees_bench.consistency([4.0, 4.0])
    with pytest.raises(ValueError, match="constant"):
        nees_bench.consistency(np.full(10, 4.0))
    with pytest.raises(ValueError, match="level"):
        nees_bench.consistency(np.arange(10.0), level=1.0)


FRICTIONLESS = CartPole(replace(CTMS, b=0.0))      # CTMS has no dry friction; no viscous
#: The paper's plant without its dry friction (and no viscous friction).
PAPER_FRICTIONLESS = CartPole(replace(PAPER, mu=0.0))


_NEES = {}


def encoder_nees(make, plant, rn=None):
    """:func:`consistency` of the NEES series of the filter ``make`` (measurement covariance
    ``rn``, None: the default) on ``plant``, computed once per case for the tests below."""
    key = (make.__name__, id(plant), None if rn is None else tuple(np.ravel(rn)))
    if key not in _NEES:
        series = nees_bench.nees_series(plant, make(plant, ENCODERS, DT, RN=rn), rn)[0]
        _NEES[key] = nees_bench.consistency(series)
    return _NEES[key]


FILTERS = pytest.mark.parametrize("make", [KalmanFilter, ExtendedKalmanFilter], ids=["KF", "EKF"])
PLANTS = pytest.mark.parametrize("plant", [FRICTIONLESS, PAPER_FRICTIONLESS],
                                 ids=["CTMS", "PAPER"])


@pytest.mark.slow
@FILTERS
@PLANTS
def test_the_filters_are_not_over_confident_on_the_encoders(make, plant):
    """The time-averaged NEES (4 states) is at most the upper end of its 95 % band: the
    filter's errors are no larger than its covariance says."""
    c = encoder_nees(make, plant)
    assert c.mean <= c.hi, c


def _conservative(reason):
    return pytest.mark.xfail(strict=True, reason="slightly conservative: " + reason)


@pytest.mark.slow
@pytest.mark.parametrize("make, plant", [
    pytest.param(KalmanFilter, FRICTIONLESS, id="KF-CTMS", marks=_conservative(
        "mean NEES 3.71 against the band 3.85-4.15 (n_eff 1393 of 19785 samples)")),
    pytest.param(ExtendedKalmanFilter, FRICTIONLESS, id="EKF-CTMS", marks=_conservative(
        "mean NEES 3.82 against the band 3.85-4.15 (n_eff 1388 of 19785 samples)")),
    pytest.param(KalmanFilter, PAPER_FRICTIONLESS, id="KF-PAPER"),
    pytest.param(ExtendedKalmanFilter, PAPER_FRICTIONLESS, id="EKF-PAPER", marks=_conservative(
        "mean NEES 3.80 against the band 3.81-4.19 (n_eff 840 of 19624 samples)"))])
def test_the_filters_are_consistent_on_the_encoders(make, plant):
    """The time-averaged NEES (4 states) lies in its 95 % band on a frictionless plant
    measured by the quantised encoders with the default noise model, counted from the end of
    the filter's start-up. The band is that of the mean of chi-square(4) samples, with the
    effective sample size ``n / tau`` of the NEES series' own integrated autocorrelation
    time (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
    Navigation*, 2001, sec. 5.4.2; Geyer, *Practical Markov chain Monte Carlo*, 1992,
    sec. 3.3). The default inflation is a bound (the prediction claims no better than the
    quantum), so it may err on the conservative side: where the filter's errors are a few
    per cent smaller than it predicts, the mean falls below the band (marked: a strict
    expected failure, so a change that cures it is seen)."""
    c = encoder_nees(make, plant)
    assert c.consistent, c


@pytest.mark.slow
@FILTERS
@PLANTS
def test_the_filters_tuned_on_their_loop_are_consistent_on_the_encoders(make, plant):
    """With ``RN`` from :func:`consistent_noise` (the quantisation factor tuned on 32 loops
    of the filter's own linear model, its own seed), the time-averaged NEES on the nonlinear
    plant (RK4, the benchmark's seed) lies in its 95 % band, two-sided: neither
    over-confident nor conservative. The tuning never saw this plant's run: it replays the
    linear model, and the band is the statistic's own."""
    rn = consistent_noise(plant, ENCODERS, DT)[1]
    default = KalmanFilter(plant, ENCODERS, DT).RN
    assert rn[0, 0] == default[0, 0] and 1.0 < rn[1, 1] / encoder_rn()[1, 1] < default[1, 1] / \
        encoder_rn()[1, 1]
    c = encoder_nees(make, plant, rn)
    assert c.consistent, c


@pytest.mark.slow
@pytest.mark.parametrize("model", ["white", "RN / 4"])
@PLANTS
def test_the_consistency_test_rejects_an_over_confident_filter(model, plant):
    """The same statistic rejects a filter that claims to know more than it does: the
    quantisation taken as white noise of variance ``q^2 / 12`` (:func:`encoder_rn`, from the
    encoders' resolutions), and the default ``RN`` divided by 4. Their mean NEES is above
    the band's upper end; the white model's by more than twice (the default's reason)."""
    default = KalmanFilter(plant, ENCODERS, DT).RN
    rn = encoder_rn() if model == "white" else default / 4.0
    c = encoder_nees(KalmanFilter, plant, rn)
    assert not c.consistent and c.mean > c.hi, c
    if model == "white":
        assert c.mean > 2.0 * c.hi, c


def test_the_ekf_reports_the_condition_of_its_correlation_matrix():
    """``cov_condition`` is the 2-norm condition number of the covariance's correlation
    matrix, computed here with numpy's ``cond``; 1 for a diagonal covariance."""
    diag = ExtendedKalmanFilter(PLANT, ENCODERS, DT, P0=np.diag([1.0, 4.0, 9.0, 16.0]))
    assert diag.last_info["cov_condition"] == pytest.approx(1.0, rel=1e-12)
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    y = np.array([0.001, np.nan, 0.01, np.nan])
    for k in range(3):
        ekf.update(k * DT, y, 1.0)
    P = ekf.P
    d = np.sqrt(np.diag(P))
    assert ekf.last_info["cov_condition"] == pytest.approx(
        np.linalg.cond(P / np.outer(d, d)), rel=1e-6)
    assert ekf.last_info["cov_condition"] > 1.0
