"""controllers.estimators.kalman against values computed here: the steady-state filter from
scipy's ``solve_discrete_are`` on a zero-order hold from ``scipy.linalg.expm``, its update
written out by hand, the default noise from the sensor's published quanta and the plant's
weight, and the refusals by their exact words.

These tests are the mutation tests of the module (docs/testing.md); the mutants no input
tells from the code are named at the end of this module, each with its reason.
"""
from __future__ import annotations

import math
import re
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from controllers import KalmanFilter
from controllers.estimators import kalman as kalman_module
from controllers.estimators.kalman import (MIN_MEASUREMENT_STD, QUANTISATION_TOLERANCE,
                                           FullStateEstimator, LinearEstimator, angle_rows,
                                           check_design_plant, default_force_std,
                                           default_noise, input_scale)
from plant import CTMS, ENCODERS, PAPER, CartPole, Sensor
from plant.mechanisms import acrobot, cart_pole, double_cart_pole, furuta
from plant.mechanisms.lagrangian import Actuation, Mechanism

from .reference import linear_model, zoh

PLANT = CartPole(PAPER)
DT = 0.01
ROD_QUANTUM = 2.0 * math.pi / 4096                 # 4096 counts per revolution
CART_QUANTUM = 1e-2 / 6.01 * 56 / 4096             # 56-tooth pinion on a 6.01 teeth/cm rack
FURUTA = furuta()
#: The mechanisms, derived once per process (a derivation takes seconds).
ACROBOT = acrobot()
DOUBLE = double_cart_pole()
CART_POLE = cart_pole()
LIGHT_CART_POLE = cart_pole(M=2.0, m=0.5)
SHORT_CART_POLE = cart_pole(M=2.0, m=0.5, l=0.7, J=0.01)
WEIGHTLESS_CART_POLE = cart_pole(g=0.0)
SMOOTH = CartPole(replace(PAPER, friction="none"))
SLIPPERY = CartPole(replace(PAPER, mu=0.001))
CTMS_PLANT = CartPole(CTMS)


@pytest.fixture(autouse=True)
def _fresh_fixed_points():
    """Each test computes the default RN's fixed point and the tuned model itself: the
    module's caches of them, filled by an earlier test in the same process, would answer for
    the code under test."""
    kalman_module._QUANTISED_CACHE.clear()
    kalman_module._CONSISTENT_CACHE.clear()
    yield


def steady_filter(ad, g, c, q, r):
    """Prediction covariance and filter gain of the steady-state Kalman filter (scipy)."""
    P = solve_discrete_are(ad.T, c.T, g @ q @ g.T, r)
    return P, P @ c.T @ np.linalg.inv(c @ P @ c.T + r)


def paper_filter(QN=None, RN=None, **kw):
    """The PAPER plant's filter on the encoders, and its (Ad, Bd, M) computed here."""
    ad, bd = zoh(*linear_model(PAPER), DT)
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN=QN, RN=RN, **kw)
    c = np.eye(4)[[0, 2]]
    q = np.atleast_2d(kf.QN)
    _, M = steady_filter(ad, bd if q.shape == (1, 1) else np.eye(4), c, q, np.asarray(kf.RN))
    return kf, ad, bd[:, 0], M


# -- the defaults -------------------------------------------------------------------------
def test_the_default_force_is_the_dry_friction_or_one_percent_of_the_weight():
    # PAPER: mu (M + m) g = 0.3 * 10 * 9.8 = 29.4 N, above 1 % of the weight (0.98 N)
    assert default_force_std(PLANT) == pytest.approx(29.4, rel=1e-12)
    assert default_force_std(SMOOTH) == pytest.approx(0.98, rel=1e-12)
    # a dry friction smaller than 1 % of the weight leaves the 1 %: mu = 0.001 -> 0.098 N
    assert default_force_std(SLIPPERY) == pytest.approx(0.98, rel=1e-12)
    # CTMS: frictionless, M + m = 0.7 kg -> 0.01 * 0.7 * 9.8 N
    assert default_force_std(CTMS_PLANT) == pytest.approx(0.0686, rel=1e-12)
    # a mechanism: 1 % of its input scale, the weight (M + m) g on the derived cart-pole
    assert default_force_std(LIGHT_CART_POLE) == pytest.approx(0.245, rel=1e-9)
    qn, _ = default_noise(PLANT)
    assert qn.shape == (1, 1) and qn[0, 0] == pytest.approx(29.4 ** 2, rel=1e-12)


def test_the_input_scale_of_a_cart_pole_is_its_weight_whatever_its_rod():
    """theta row: D th'' = m l u + (M+m) m g l th, so A[3, 2] / B[3] = (M+m) g for any l, J;
    the x row's m^2 l^2 g / (J + m l^2) is smaller."""
    assert input_scale(PLANT) == pytest.approx(98.0, rel=1e-12)
    assert input_scale(CTMS_PLANT) == pytest.approx(0.7 * 9.8, rel=1e-12)
    for mech, weight in ((CART_POLE, 98.0), (SHORT_CART_POLE, 24.5)):
        assert input_scale(mech) == pytest.approx(weight, rel=1e-9)
    # without gravity no coordinate is stiff: no scale, 1
    assert input_scale(WEIGHTLESS_CART_POLE) == 1.0


def test_the_input_scale_of_the_double_pendulum_is_its_stiffest_angle_per_newton():
    """The double cart-pole's linearisation from its mass and stiffness matrices written here
    (links as point masses at their ends, upright): the largest |A[v, q]| / |B[v]|."""
    mech = DOUBLE
    p = mech.params
    M, m1, m2, L1, L2, g = (p[k] for k in ("M", "m1", "m2", "L1", "L2", "g"))
    a, b = mech.jacobians()
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)[:, 0]
    ratios = [abs(a[v, q]) / abs(b[v]) for v in (1, 3, 5) for q in (2, 4) if b[v] != 0.0]
    assert input_scale(mech) == pytest.approx(max(ratios), rel=1e-12)
    assert input_scale(mech) > (M + m1 + m2) * g         # the upper link is stiffer
    assert L1 > 0 and L2 > 0


def test_the_default_measurement_noise_without_a_sample_time_is_the_white_model():
    sensor = Sensor(outputs=("x", "theta"), resolution=(1e-3, 0.0), noise_std=(0.0, 2e-6))
    _, rn = default_noise(PLANT, sensor)
    # x: q^2 / 12; theta: its noise 4e-12, above the floor 1e-12
    np.testing.assert_array_equal(rn, np.diag([1e-6 / 12.0, 4e-12]))
    _, floor = default_noise(PLANT, Sensor(outputs=("x", "theta"), noise_std=(0.0, 5e-7)))
    np.testing.assert_array_equal(floor, np.diag([1e-12, 1e-12]))
    assert MIN_MEASUREMENT_STD == 1e-6
    _, enc = default_noise(PLANT)                        # the plant's encoders
    np.testing.assert_allclose(np.diag(enc), [CART_QUANTUM ** 2 / 12, ROD_QUANTUM ** 2 / 12],
                               rtol=1e-12)


def _given_others(ad, g, c, q, r):
    P, _ = steady_filter(ad, g, c, q, r)
    return 1.0 / np.diag(np.linalg.inv(c @ P @ c.T))


def test_the_quantised_default_is_the_fixed_point_of_the_predicted_variance():
    """The rod's factor: the filter's predicted variance of theta given x equals the
    quantum's q^2 / 12 (to the fixed point's tolerance); the cart's, predicted worse than its
    quantum, keeps k = 1 exactly."""
    ad, bd = zoh(*linear_model(PAPER), DT)
    qn, rn = default_noise(PLANT, ENCODERS, DT)
    quant = np.array([CART_QUANTUM, ROD_QUANTUM]) ** 2 / 12.0
    k = np.diag(rn) / quant
    assert k[0] == 1.0 and k[1] > 10.0
    v = _given_others(ad, bd, np.eye(4)[[0, 2]], qn, rn)
    assert v[1] == pytest.approx(quant[1], rel=20 * QUANTISATION_TOLERANCE)
    assert v[0] > quant[0]
    # the filter built with the default takes the same RN
    np.testing.assert_array_equal(KalmanFilter(PLANT, ENCODERS, DT).RN, rn)
    assert QUANTISATION_TOLERANCE == 1e-4


def test_the_quantised_default_follows_the_sensor_the_sample_time_and_the_force_noise():
    """Each input of the fixed point changes it (a stale cached value would not): the
    rod's factor is checked on each model against scipy's Riccati solution."""
    c = np.eye(4)[[0, 2]]
    A, B = linear_model(PAPER)
    base = Sensor(outputs=("x", "theta"), resolution=(CART_QUANTUM, ROD_QUANTUM))
    cases = [
        (base, DT, None),
        (replace(base, resolution=(CART_QUANTUM, 2 * ROD_QUANTUM)), DT, None),
        (replace(base, noise_std=(0.0, 1e-4)), DT, None),
        (base, 0.02, None),
        (base, DT, 4.0),
    ]
    seen = []
    for sensor, dt, qn in cases:
        kf = KalmanFilter(PLANT, sensor, dt, QN=qn)
        ad, bd = zoh(A, B, dt)
        quant = np.array(sensor.resolution) ** 2 / 12.0
        white = np.array(sensor.noise_std) ** 2
        v = _given_others(ad, bd, c, np.atleast_2d(kf.QN), np.asarray(kf.RN))
        k_rod = (kf.RN[1, 1] - white[1]) / quant[1]
        assert k_rod >= 1.0
        if k_rod > 1.0:
            assert v[1] == pytest.approx(quant[1], rel=20 * QUANTISATION_TOLERANCE)
        else:
            assert v[1] >= quant[1]
        seen.append(float(kf.RN[1, 1]))
    assert len(set(seen)) == len(seen)
    # the same inputs again give the same values, and the caller's copy is its own
    again = KalmanFilter(PLANT, base, DT)
    assert again.RN[1, 1] == seen[0]
    _, rn = default_noise(PLANT, base, DT)
    rn[1, 1] = 1.0
    assert default_noise(PLANT, base, DT)[1][1, 1] == seen[0]


def test_the_quantised_default_on_a_state_covariance_uses_it_as_given():
    """QN a (4, 4) state covariance and RN left to the default: the fixed point is on G = I."""
    qn = np.diag([1e-10, 1e-8, 1e-10, 1e-8])
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN=qn)
    np.testing.assert_array_equal(kf.G, np.eye(4))
    ad, _ = zoh(*linear_model(PAPER), DT)
    quant = np.array([CART_QUANTUM, ROD_QUANTUM]) ** 2 / 12.0
    v = _given_others(ad, np.eye(4), np.eye(4)[[0, 2]], qn, np.asarray(kf.RN))
    k = np.diag(kf.RN) / quant
    for ki, vi, qi in zip(k, v, quant):
        assert ki >= 1.0
        if ki > 1.0:
            assert vi == pytest.approx(qi, rel=20 * QUANTISATION_TOLERANCE)
        else:
            assert vi >= qi * (1 - 1e-9)
    assert k.max() > 1.0


def test_an_exact_sensor_gets_the_floor_and_no_quantisation_factor():
    kf = KalmanFilter(PLANT, Sensor(outputs=("x", "theta")), DT)
    np.testing.assert_array_equal(kf.RN, np.diag([1e-12, 1e-12]))
    kf = KalmanFilter(PLANT, Sensor(outputs=("x", "theta"), noise_std=(1e-3, 2e-3)), DT)
    np.testing.assert_allclose(kf.RN, np.diag([1e-6, 4e-6]), rtol=1e-12)



def test_a_sensor_of_the_exact_whole_state_is_refused_with_the_estimator_to_use():
    """Every state measured without noise or quantum: RN would be the floor 1e-12 on each
    output and the Riccati equation degenerate; the refusal names the remedy before any
    design. With an RN of the user's the filter is built."""
    from plant import FULL_STATE

    with pytest.raises(ValueError, match=re.escape(
            "sensor: 'full state' measures the whole state exactly (no noise, no "
            "quantisation), so a Kalman filter has nothing to weigh; pass the measurement on "
            "(controllers.FullStateEstimator) or give RN")):
        KalmanFilter(PLANT, FULL_STATE, DT)
    kf = KalmanFilter(PLANT, FULL_STATE, DT, RN=np.diag([1e-6, 1e-4, 1e-6, 1e-4]))
    assert kf.M.shape == (4, 4)


def test_a_process_noise_without_a_quantisation_fixed_point_is_named():
    """A process noise so small that the default RN's factors grow without bound (the model
    is then trusted over any measurement): refused naming QN, not the RN the user never
    gave, and without a floating-point warning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^QN: the default RN has no quantisation fixed "
                                             r"point for this process noise .+; give RN, or "
                                             r"a larger QN$"):
            KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1e-12, 1e-10, 1e-12, 1e-10]))


def test_a_state_covariance_on_a_mechanism_is_the_process_noise_on_its_whole_state():
    """A full QN on the double pendulum (6 states): G is the 6 x 6 identity and the gain
    scipy's on the zero-order hold of the mechanism's own Jacobians."""
    a, b = zoh(*(np.asarray(m, dtype=float) for m in DOUBLE.jacobians()), DT)
    qn = np.diag([1e-6, 1e-4, 1e-6, 1e-3, 1e-6, 1e-3])
    rn = np.diag([1e-8, 1e-7, 1e-7])
    kf = KalmanFilter(DOUBLE, None, DT, QN=qn, RN=rn)
    c = np.eye(6)[[DOUBLE.state_index(n) for n in kf.reads]]
    _, M = steady_filter(a, np.eye(6), c, qn, rn)
    np.testing.assert_array_equal(kf.G, np.eye(6))
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)


# -- the filter's matrices -------------------------------------------------------------------
def test_the_filter_is_scipys_steady_state_on_the_zero_order_hold():
    kf, ad, bd, M = paper_filter()
    np.testing.assert_allclose(kf.A, ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kf.B[:, 0], bd, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(kf.C, np.eye(4)[[0, 2]])
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(kf.L, ad @ M, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(kf.G, bd[:, None], rtol=1e-9, atol=1e-15)
    assert kf.dt == DT and kf.sensor is ENCODERS.on(PLANT) or kf.sensor == ENCODERS.on(PLANT)
    assert kf.reads == ("x", "theta") and kf.state_names == ("x", "x_dot", "theta", "theta_dot")
    assert kf.force_limit == 500.0
    np.testing.assert_array_equal(kf.s_eq, np.zeros(4))
    np.testing.assert_array_equal(kf.x0, np.zeros(4))
    for arr in (kf.A, kf.B, kf.C, kf.M, kf.L, kf.P, kf.poles, kf.QN, kf.RN, kf.s_eq):
        with pytest.raises(ValueError, match="read-only"):
            arr[(0,) * arr.ndim] = 1.0


def test_the_label_and_repr_name_the_slowest_pole():
    kf, ad, _, M = paper_filter()
    rho = np.max(np.abs(np.linalg.eigvals(ad - ad @ M @ np.eye(4)[[0, 2]])))
    assert f"{rho:.4g}" == "0.9692"
    assert kf.label == "KF(x, theta from encoders, max|z|=0.9692)"
    assert repr(kf) == "KalmanFilter(dt=0.01, reads=('x', 'theta'), poles |z| <= 0.9692)"


def test_the_step_options_are_the_sampled_model_the_gain_the_point_and_the_mask():
    s_eq = np.array([0.3, 0.0, 0.0, 0.0])
    kf, ad, bd, M = paper_filter(s_eq=s_eq, force_limit=120.0)
    o = np.array(kf.step_options)
    assert o.shape == (45,)
    np.testing.assert_allclose(o[:16], ad.ravel(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(o[16:20], bd, rtol=1e-9, atol=1e-15)
    m4 = np.zeros((4, 4))
    m4[:, [0, 2]] = M
    np.testing.assert_allclose(o[20:36], m4.ravel(), rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(o[36:40], s_eq)
    np.testing.assert_array_equal(o[40:44], [1.0, 0.0, 1.0, 0.0])
    assert o[44] == 120.0
    assert all(type(v) is float for v in kf.step_options)


def test_the_linear_estimator_is_the_filters_own_copy():
    kf, ad, bd, M = paper_filter()
    le = kf.linear_estimator()
    assert isinstance(le, LinearEstimator)
    np.testing.assert_allclose(le.A, ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(le.B[:, 0], bd, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(le.C, np.eye(4)[[0, 2]])
    np.testing.assert_allclose(le.M, M, rtol=1e-6, atol=1e-9)
    assert le.dt == DT and le.index == (0, 2) and le.state_names == PLANT.state_names
    np.testing.assert_array_equal(le.s_eq, np.zeros(4))
    for arr in (le.A, le.B, le.C, le.M, le.s_eq):        # copies: writable, not the filter's
        arr[(0,) * arr.ndim] += 1.0
    np.testing.assert_allclose(kf.A, ad, rtol=1e-9, atol=1e-12)
    kfm = KalmanFilter(FURUTA, dt=DT)
    lem = kfm.linear_estimator()
    assert lem.state_names == ("phi", "phi_dot", "theta", "theta_dot")
    assert lem.index == (0, 2) and lem.M.shape == (4, 2)


def test_a_state_covariance_is_the_process_noise_on_the_sampled_state():
    qn = np.diag([1e-6, 1e-4, 1e-6, 1e-3])
    rn = np.diag([1e-8, 1e-7])
    kf, ad, _, M = paper_filter(QN=qn, RN=rn)
    np.testing.assert_array_equal(kf.QN, qn)
    np.testing.assert_array_equal(kf.RN, rn)
    np.testing.assert_array_equal(kf.G, np.eye(4))
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)
    # a scalar, a (1, 1) and a 1-vector are the same force variance
    for q in (2.5, [[2.5]], [2.5]):
        kf1, _, bd, M1 = paper_filter(QN=q, RN=rn)
        np.testing.assert_array_equal(kf1.QN, [[2.5]])
        np.testing.assert_allclose(kf1.M, M1, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(kf1.G[:, 0], bd, rtol=1e-9, atol=1e-15)
    # 4 variances are the diagonal of the state covariance, RN's 2 variances its diagonal
    kf4, _, _, M4 = paper_filter(QN=[1e-6, 1e-4, 1e-6, 1e-3], RN=[1e-8, 1e-7])
    np.testing.assert_array_equal(kf4.QN, qn)
    np.testing.assert_array_equal(kf4.RN, rn)


def test_a_covariance_within_rounding_of_symmetric_is_taken_symmetrised():
    eps = 1e-13
    rn = np.array([[1e-6, 1e-7 * (1 + eps)], [1e-7, 1e-6]])
    kf = KalmanFilter(PLANT, ENCODERS, DT, RN=rn)
    assert kf.RN[0, 1] == kf.RN[1, 0] == 0.5 * (rn[0, 1] + rn[1, 0])
    assert kf.RN[0, 1] != rn[0, 1]
    # a larger asymmetry is refused (1e-12 relative to the largest entry, 1 at least)
    with pytest.raises(ValueError, match=r"^RN must be symmetric$"):
        KalmanFilter(PLANT, ENCODERS, DT, RN=[[1e-6, 1e-7 + 2e-12], [1e-7, 1e-6]])
    # QN with entries of 1e6: an absolute asymmetry of 1e-7 is within 1e-12 of them
    qn = np.diag([1e6, 1.0, 1e6, 1.0])
    qn[0, 2], qn[2, 0] = 1e3 + 1e-7, 1e3
    KalmanFilter(PLANT, ENCODERS, DT, QN=qn)
    qn[0, 2] = 1e3 + 1e-5
    with pytest.raises(ValueError, match=r"^QN must be symmetric$"):
        KalmanFilter(PLANT, ENCODERS, DT, QN=qn)


def test_the_definiteness_thresholds_scale_with_the_largest_eigenvalue():
    # RN positive definite: an eigenvalue at 1e-15 of the largest (and of 1) is zero
    with pytest.raises(ValueError, match=re.escape(
            "RN must be positive definite (every variance > 0), its smallest eigenvalue "
            "is 5e-16")):
        KalmanFilter(PLANT, ENCODERS, DT, RN=[1.0, 5e-16])
    with pytest.raises(ValueError, match=re.escape("its smallest eigenvalue is 1e-15")):
        KalmanFilter(PLANT, ENCODERS, DT, RN=[1.0, 1e-15])
    with pytest.raises(ValueError, match=re.escape("its smallest eigenvalue is 1e-08")):
        KalmanFilter(PLANT, ENCODERS, DT, RN=[1e8, 1e-8])       # 1e-16 of the largest
    # QN semi-definite: -1e-12 of the largest eigenvalue (and of 1) is rounding
    qn = np.diag([1e6, 1.0, 1.0, -5e-7])
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN=qn, RN=[1e-6, 1e-6])
    assert kf.QN[3, 3] == -5e-7
    KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1.0, 1.0, 1.0, -5e-13]), RN=[1e-6, 1e-6])
    with pytest.raises(ValueError, match=re.escape(
            "QN must be positive semi-definite (variances >= 0), its smallest eigenvalue "
            "is -2e-06")):
        KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1e6, 1.0, 1.0, -2e-6]))
    with pytest.raises(ValueError, match=re.escape("its smallest eigenvalue is -2e-12")):
        KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1.0, 1.0, 1.0, -2e-12]))
    with pytest.raises(ValueError, match=re.escape("its smallest eigenvalue is -1")):
        KalmanFilter(PLANT, ENCODERS, DT, QN=-1.0)


@pytest.mark.parametrize("kw, message", [
    (dict(QN=np.ones((3, 3))),
     "QN must be a (4, 4) covariance matrix or 4 variances, got shape (3, 3)"),
    (dict(QN=[1.0, 2.0]), "QN must be a (4, 4) covariance matrix or 4 variances, got shape (2,)"),
    (dict(RN=[1e-6, 1e-6, 1e-6]),
     "RN must be a (2, 2) covariance matrix or 2 variances, got shape (3,)"),
    (dict(RN=np.eye(3)), "RN must be a (2, 2) covariance matrix or 2 variances, got shape (3, 3)"),
    (dict(RN=1e-6), "RN must be a (2, 2) covariance matrix or 2 variances, got shape (1, 1)"),
    (dict(RN=[math.inf, 1e-6]), "RN must be finite"),
    (dict(QN=[[math.nan]]), "QN must be finite"),
    (dict(RN="big"), "RN must be a (2, 2) covariance matrix or 2 variances, got 'big'"),
    (dict(QN="big"), "QN must be a force variance (N^2) or a (4, 4) covariance, got 'big'"),
    (dict(dt=0.0), "dt must be > 0.0, got 0.0"),
    (dict(force_limit=0.0), "force_limit must be > 0.0, got 0.0"),
    (dict(x0=[0.0, 0.0, 0.0]), "x0 must have shape (4,), got shape (3,)"),
    (dict(s_eq=[0.0, 0.0]), "s_eq must have shape (4,), got shape (2,)"),
])
def test_a_bad_setup_is_refused_in_its_own_words(kw, message):
    kw = dict(kw)
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        KalmanFilter(PLANT, kw.pop("sensor", ENCODERS), kw.pop("dt", DT), **kw)


def test_the_refusals_of_a_filter_that_cannot_be_stable_name_the_cause():
    with pytest.raises(ValueError, match=re.escape(
            "s_eq must be an equilibrium: s_eq, u_eq must be an equilibrium")):
        KalmanFilter(PLANT, ENCODERS, DT, s_eq=[0.0, 0.0, 0.3, 0.0])
    with pytest.raises(ValueError, match=r"^QN, RN, sensor: no stabilising Kalman gain \(.+\); "
                                         + re.escape("the outputs ('theta',) must make every "
                                                     "unstable or marginal mode observable "
                                                     "(the cart's position needs x)") + "$"):
        KalmanFilter(PLANT, Sensor(outputs=("theta",)), DT)
    # no process noise: the cart's double integrator keeps its poles at z = 1; the rod's
    # unstable pole exp(+lam dt) is mirrored to exp(-lam dt), lam = sqrt of the theta row
    A, _ = linear_model(PAPER)
    lam = max(np.linalg.eigvals(A).real)
    mirrored = round(math.exp(-lam * DT), 6)
    with pytest.raises(ValueError, match="^" + re.escape(
            f"QN, RN: the estimator is not asymptotically stable (poles "
            f"[({mirrored}+0j), ({mirrored}-0j), (1+0j), (1+0j)])") + "$"):
        KalmanFilter(PLANT, ENCODERS, DT, QN=1e-30, RN=[1e-6, 1e-6])


def test_the_wrong_kind_of_plant_or_sensor_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match=re.escape(
            "sensor must be a plant.Sensor (e.g. plant.ENCODERS), got str")):
        KalmanFilter(PLANT, "encoders", DT)
    with pytest.raises(TypeError, match="plant"):
        KalmanFilter(PAPER, ENCODERS, DT)
    with pytest.raises(TypeError, match="plant"):
        check_design_plant(None)
    assert check_design_plant(PLANT) is PLANT and check_design_plant(FURUTA) is FURUTA


# -- the update -------------------------------------------------------------------------------
def test_the_update_is_the_filter_form_written_out():
    """First update: correct only; then predict with the held, saturated force and correct;
    on deviations from s_eq; last_info holds the estimate and the innovations."""
    s_eq = np.array([0.2, 0.0, 0.0, 0.0])
    x0 = np.array([0.25, 0.1, 0.02, -0.05])
    kf, ad, bd, M = paper_filter(s_eq=s_eq, x0=x0, force_limit=40.0)
    np.testing.assert_array_equal(kf.x0, x0)
    ys = [(0.21, 0.01), (0.215, -0.004), (0.23, 0.003)]
    us = [7.0, 55.0, -300.0]                      # the second and third saturate at 40 N
    x = x0 - s_eq
    for k, ((zx, zth), u) in enumerate(zip(ys, us)):
        if k:
            x = ad @ x + bd * max(-40.0, min(40.0, us[k - 1]))
        e = np.array([zx - s_eq[0] - x[0], zth - x[2]])
        x = x + M @ e
        got = kf.update(k * DT, np.array([zx, math.nan, zth, math.nan]), us[k - 1] if k else u)
        np.testing.assert_allclose(got, s_eq + x, rtol=1e-6, atol=1e-9)
        info = kf.last_info
        assert sorted(info) == sorted([f"xhat[{i}]" for i in range(4)]
                                      + ["innovation[0]", "innovation[2]"])
        np.testing.assert_allclose([info[f"xhat[{i}]"] for i in range(4)], got, rtol=1e-15)
        np.testing.assert_allclose([info["innovation[0]"], info["innovation[2]"]], e,
                                   rtol=1e-6, atol=1e-12)
    kf.reset()
    info = kf.last_info
    assert [info[f"xhat[{i}]"] for i in range(4)] == x0.tolist()
    assert info["innovation[0]"] == 0.0 and info["innovation[2]"] == 0.0
    with pytest.raises(TypeError):
        info["xhat[0]"] = 1.0                          # read-only


def test_the_first_update_ignores_the_held_force_and_a_reset_starts_over():
    kf, _, _, M = paper_filter()
    y = np.array([0.01, math.nan, 0.02, math.nan])
    first = kf.update(0.0, y, 123.0)
    np.testing.assert_allclose(first, M @ np.array([0.01, 0.02]), rtol=1e-6, atol=1e-12)
    kf.update(DT, y, 10.0)
    kf.reset()
    np.testing.assert_array_equal(kf.update(0.0, y, -50.0), first)
    # the default u_prev is zero: the second update predicts with no force
    kf.reset()
    kf.update(0.0, y)
    a = kf.update(DT, y)
    kf.reset()
    kf.update(0.0, y, 0.0)
    np.testing.assert_array_equal(a, kf.update(DT, y, 0.0))


def test_the_held_force_is_saturated_at_both_ends_and_checked():
    kf, ad, bd, M = paper_filter(force_limit=math.inf)
    assert kf.force_limit == math.inf
    kf.reset()
    y = np.array([0.0, math.nan, 0.0, math.nan])
    kf.update(0.0, y)
    got = kf.update(DT, y, 2000.0)                 # no saturation at an infinite limit
    pred = bd * 2000.0
    expected = pred + M @ (-pred[[0, 2]])
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-12)
    kf, ad, bd, M = paper_filter()
    for u, held in ((-2000.0, -500.0), (3, 3.0), (np.float64(-4.5), -4.5)):
        kf.reset()
        kf.update(0.0, y)
        pred = bd * held
        np.testing.assert_allclose(kf.update(DT, y, u), pred + M @ (-pred[[0, 2]]),
                                   rtol=1e-6, atol=1e-12)
    for bad, message in ((math.nan, "u_prev must be finite, got nan"),
                         (math.inf, "u_prev must be finite, got inf")):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            kf.update(DT, y, bad)
    with pytest.raises(TypeError, match=r"^u_prev must be a real number, got bool$"):
        kf.update(DT, y, True)


def test_a_bad_measurement_is_refused_in_its_own_words_before_the_estimate_changes():
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    y = np.array([0.01, math.nan, 0.02, math.nan])
    before = kf.update(0.0, y)
    for bad, names, shown in (([math.nan, 0.0, 0.0, 0.0], "x", "[nan, 0.0]"),
                              ([0.0, 0.0, math.inf, 0.0], "theta", "[0.0, inf]"),
                              ([2e150, 0.0, -2e150, 0.0], "x, theta", "[2e+150, -2e+150]")):
        with pytest.raises(ValueError, match="^" + re.escape(
                f"y: the measured output(s) {names} must be finite and within +-1e+150, got "
                f"{shown}") + "$"):
            kf.update(DT, np.array(bad), 0.0)
    for bad in ([0.0, 0.0], "abcd", None, [0.0, 0.0, "a", 0.0]):
        with pytest.raises(ValueError, match="^" + re.escape(
                "y must be a measurement of 4 entries in the state's layout (NaN where not "
                f"measured), got {bad!r}") + "$"):
            kf.update(DT, bad, 0.0)
    kf.update(DT, [1e150, math.nan, -1e150, math.nan], 0.0)     # the limit is allowed
    kf.reset()
    np.testing.assert_array_equal(kf.update(0.0, y), before)


def test_a_mechanisms_filter_runs_the_same_update_on_arrays():
    """The Furuta pendulum (two angles, not the cart-pole's layout): no compiled step; the
    update by hand on scipy's filter, both innovations wrapped, the torque saturated."""
    kf = KalmanFilter(FURUTA, dt=DT, force_limit=0.05)
    assert kf.step_options is None
    a, b = zoh(*(np.asarray(m, dtype=float) for m in FURUTA.jacobians()), DT)
    c = np.eye(4)[[0, 2]]
    _, M = steady_filter(a, b, c, np.atleast_2d(kf.QN), np.asarray(kf.RN))
    x0 = np.array([math.pi - 0.01, 0.0, -0.02, 0.1])
    kf = KalmanFilter(FURUTA, dt=DT, force_limit=0.05, x0=x0)
    x = x0.copy()
    for k, ((zp, zt), u) in enumerate((((-math.pi + 0.01, 0.01), 0.0),
                                       ((-math.pi + 0.03, 0.005), 0.3),
                                       ((math.pi - 0.02, -0.01), -0.01))):
        if k:
            x = a @ x + b[:, 0] * max(-0.05, min(0.05, u))
        e = np.array([zp - x[0], zt - x[2]])
        e = (e + math.pi) % (2 * math.pi) - math.pi
        x = x + M @ e
        got = kf.update(k * DT, np.array([zp, math.nan, zt, math.nan]), u)
        np.testing.assert_allclose(got, x, rtol=1e-6, atol=1e-9)
        info = kf.last_info
        np.testing.assert_allclose([info["innovation[0]"], info["innovation[2]"]], e,
                                   rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose([info[f"xhat[{i}]"] for i in range(4)], got, rtol=1e-15)
    with pytest.raises(ValueError, match="^" + re.escape(
            "y: the measured output(s) theta must be finite and within +-1e+150, got "
            "[0.0, nan]") + "$"):
        kf.update(0.0, [0.0, 0.0, math.nan, 0.0], 0.0)
    with pytest.raises(ValueError, match="^" + re.escape(
            "y must be a measurement of 4 entries in the state's layout (NaN where not "
            "measured), got [0.0]") + "$"):
        kf.update(0.0, [0.0], 0.0)
    with pytest.raises(ValueError, match=r"^u_prev must be finite"):
        kf.update(0.0, [0.0, 0.0, 0.0, 0.0], math.nan)


def test_a_six_state_mechanism_names_its_own_outputs_when_refusing():
    mech = DOUBLE
    kf = KalmanFilter(mech, dt=DT)
    assert kf.reads == ("x", "theta1", "theta2") and kf.step_options is None
    assert kf.linear_estimator().state_names == mech.state_names
    y = np.zeros(6)
    y[[1, 3, 5]] = math.nan
    got = kf.update(0.0, y)
    np.testing.assert_allclose(got, np.zeros(6), atol=1e-15)
    y[2] = math.nan
    with pytest.raises(ValueError, match="^" + re.escape(
            "y: the measured output(s) theta1 must be finite and within +-1e+150, got "
            "[0.0, nan, 0.0]") + "$"):
        kf.update(0.0, y)
    with pytest.raises(ValueError, match="^" + re.escape(
            "y must be a measurement of 6 entries in the state's layout (NaN where not "
            "measured), got [0.0, 0.0, 0.0, 0.0]") + "$"):
        kf.update(0.0, [0.0, 0.0, 0.0, 0.0])


def test_the_derived_cart_pole_runs_the_compiled_step_and_the_acrobot_does_not():
    assert KalmanFilter(CART_POLE, dt=DT).step_options is not None
    assert KalmanFilter(ACROBOT, dt=DT).step_options is None


def test_angle_rows_are_the_positions_of_the_measured_angles():
    assert angle_rows(PLANT, (0, 2)) == (1,)
    assert angle_rows(PLANT, (2,)) == (0,)
    assert angle_rows(PLANT, (0, 1)) == ()
    assert angle_rows(FURUTA, (0, 2)) == (0, 1)
    assert angle_rows(DOUBLE, (0, 2, 4)) == (1, 2)


# -- the identity -----------------------------------------------------------------------------
def test_the_full_state_estimator_passes_the_measurement_on():
    est = FullStateEstimator()
    assert est.dt is None and est.reads == ("x", "x_dot", "theta", "theta_dot")
    assert dict(est.last_info) == {f"xhat[{i}]": 0.0 for i in range(4)}   # before any update
    assert repr(est) == "FullStateEstimator(dt=None)"
    s = [0.1, -0.2, 0.3, 4.0]
    out = est.update(0.0, s)
    assert out.dtype == float and out.tolist() == s
    assert dict(est.last_info) == {f"xhat[{i}]": v for i, v in enumerate(s)}
    est.reset()
    assert dict(est.last_info) == {f"xhat[{i}]": 0.0 for i in range(4)}
    timed = FullStateEstimator(0.02)
    assert timed.dt == 0.02 and repr(timed) == "FullStateEstimator(dt=0.02)"
    with pytest.raises(ValueError, match=r"^dt must be > 0\.0, got -0\.01$"):
        FullStateEstimator(-0.01)
    with pytest.raises(ValueError, match="^" + re.escape(
            "y: the measured output(s) theta_dot must be finite and within +-1e+150, got "
            "[0.0, 0.0, 0.0, nan]") + "$"):
        est.update(0.0, [0.0, 0.0, 0.0, math.nan])


def test_the_full_state_estimator_of_a_mechanism_reads_its_state():
    mech = DOUBLE
    est = FullStateEstimator(plant=mech)
    assert est.reads == mech.state_names
    s = np.arange(6.0) / 10.0
    np.testing.assert_array_equal(est.update(0.0, s), s)
    assert sorted(est.last_info) == [f"xhat[{i}]" for i in range(6)]
    assert est.last_info["xhat[5]"] == 0.5
    est.reset()
    assert est.last_info["xhat[5]"] == 0.0
    s[3] = math.nan
    with pytest.raises(ValueError, match=re.escape("the measured output(s) theta1_dot must")):
        est.update(0.0, s)
    with pytest.raises(ValueError, match=re.escape("y must be a measurement of 6 entries")):
        est.update(0.0, np.zeros(4))


def test_the_filter_about_the_hanging_rest_with_every_output_measured():
    """s_eq = [0.2, 0, pi, 0] (hanging, the cart off centre) and a sensor of all four states:
    every entry of the measurement and of the operating point enters the update."""
    s_eq = np.array([0.2, 0.0, math.pi, 0.0])
    sensor = Sensor(outputs=("x", "x_dot", "theta", "theta_dot"),
                    noise_std=(1e-4, 1e-2, 1e-3, 1e-2))
    rn = np.diag(np.array(sensor.noise_std) ** 2)
    kf = KalmanFilter(PLANT, sensor, DT, QN=4.0, RN=rn, s_eq=s_eq)
    # about hanging, in delta = theta - pi: the upright equations with g -> -g in the
    # coordinates (x, -delta), so A = T A_up(-g) T, B = T B_up, T = diag(1, 1, -1, -1)
    Au, Bu = linear_model(SimpleNamespace(**{**vars(PAPER), "g": -PAPER.g}))
    T = np.diag([1.0, 1.0, -1.0, -1.0])
    Ah, Bh = T @ Au @ T, T @ Bu
    ad, bd = zoh(Ah, Bh, DT)
    _, M = steady_filter(ad, bd, np.eye(4), np.array([[4.0]]), rn)
    np.testing.assert_allclose(kf.A, ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(np.array(kf.step_options)[40:44], np.ones(4))
    x = np.zeros(4)
    for k, (z, u) in enumerate(((np.array([0.21, 0.05, math.pi + 0.02, -0.1]), 3.0),
                                (np.array([0.215, 0.08, -math.pi + 0.01, 0.2]), -4.0))):
        if k:
            x = ad @ x + bd[:, 0] * u          # the force held since the first update
        e = z - s_eq - x
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        x = x + M @ e
        got = kf.update(k * DT, z, u)
        np.testing.assert_allclose(got, s_eq + x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose([kf.last_info[f"innovation[{i}]"] for i in range(4)], e,
                                   rtol=1e-6, atol=1e-12)


def test_a_mechanisms_filter_about_another_equilibrium_corrects_the_deviation():
    """The Furuta arm at rest at phi = 0.5 rad is an equilibrium: the first update is
    s_eq + M (z - s_eq), the deviations' correction."""
    s_eq = np.array([0.5, 0.0, 0.0, 0.0])
    kf = KalmanFilter(FURUTA, dt=DT, s_eq=s_eq)
    np.testing.assert_array_equal(kf.s_eq, s_eq)
    np.testing.assert_array_equal(kf.x0, s_eq)
    z = np.array([0.52, math.nan, -0.01, math.nan])
    got = kf.update(0.0, z)
    np.testing.assert_allclose(got, s_eq + kf.M @ np.array([0.02, -0.01]), rtol=1e-12,
                               atol=1e-15)
    assert kf.last_info["innovation[0]"] == pytest.approx(0.02, rel=1e-9)


def _spring_cart_pole(k, coordinates=("x", "theta"), target=None):
    """The cart-pole (M = m = 5 kg, l = 1 m) with a spring of stiffness ``k`` on the cart
    (balanced at ``target``, default the origin)."""
    x, th = coordinates
    return Mechanism(
        "spring_cart_pole", coordinates,
        lambda q, qd, p: (0.5 * (p.M + p.m) * qd[0] ** 2
                          - p.m * p.l * qd[0] * qd[1] * np.cos(q[1])
                          + 0.5 * p.m * p.l ** 2 * qd[1] ** 2),
        lambda q, p: p.m * p.g * p.l * np.cos(q[1]) + 0.5 * p.k * q[0] ** 2,
        {"M": 5.0, "m": 5.0, "l": 1.0, "g": 9.8, "k": k},
        actuated=Actuation(x, limit=500.0), angles=(th,), target=target)


SPRING_CART_POLE = _spring_cart_pole(1000.0)
SPRINGLESS_CART_POLE = _spring_cart_pole(0.0)
RENAMED_CART_POLE = _spring_cart_pole(0.0, ("y", "theta"))
#: A mass of 2 kg on a spring of 30 N/m: a stiff position, no angle.
OSCILLATOR = Mechanism("oscillator", ("x",), lambda q, qd, p: 0.5 * p.m * qd.x ** 2,
                       lambda q, p: 0.5 * p.k * q.x ** 2, {"m": 2.0, "k": 30.0}, actuated="x")
#: The same with a unit mass (its input row is exactly 1) and with a soft spring (0.5 N/m).
UNIT_OSCILLATOR = Mechanism("unit_oscillator", ("x",), lambda q, qd, p: 0.5 * p.m * qd.x ** 2,
                            lambda q, p: 0.5 * p.k * q.x ** 2, {"m": 1.0, "k": 30.0},
                            actuated="x")
SOFT_OSCILLATOR = Mechanism("soft_oscillator", ("x",), lambda q, qd, p: 0.5 * p.m * qd.x ** 2,
                            lambda q, p: 0.5 * p.k * q.x ** 2, {"m": 2.0, "k": 0.5},
                            actuated="x")
for _mech in (UNIT_OSCILLATOR, SOFT_OSCILLATOR, FURUTA, ACROBOT, DOUBLE, CART_POLE, LIGHT_CART_POLE, SHORT_CART_POLE,
              WEIGHTLESS_CART_POLE, SPRING_CART_POLE, SPRINGLESS_CART_POLE, RENAMED_CART_POLE,
              OSCILLATOR):
    _mech.jacobians()           # the derivation's Jacobians compiled once, at import


def test_the_input_scale_takes_an_angles_stiffness_before_a_positions():
    """With a spring k on the cart the x coordinate is stiff too (k per metre in both
    rows), but an angle couples: the scale stays the weight (M + m) g = 98 N. A spring alone
    (no angle) gives k."""
    assert input_scale(SPRING_CART_POLE) == pytest.approx(98.0, rel=1e-9)
    assert input_scale(OSCILLATOR) == pytest.approx(30.0, rel=1e-12)
    assert default_force_std(OSCILLATOR) == pytest.approx(0.3, rel=1e-12)
    # k / (1 / m) per metre: 30 N with a unit mass, 0.5 N for a soft spring (below 1 N)
    assert input_scale(UNIT_OSCILLATOR) == pytest.approx(30.0, rel=1e-12)
    assert input_scale(SOFT_OSCILLATOR) == pytest.approx(0.5, rel=1e-12)


def test_only_the_cart_poles_layout_gets_the_compiled_step():
    """One angle named theta, but the cart's coordinate named y: the state is not the
    cart-pole's ``[x, x_dot, theta, theta_dot]``, no compiled step."""
    other = RENAMED_CART_POLE
    assert other.state_names == ("y", "y_dot", "theta", "theta_dot")
    kf = KalmanFilter(other, dt=DT)
    assert kf.step_options is None and kf.reads == ("y", "theta")
    assert KalmanFilter(SPRINGLESS_CART_POLE, dt=DT).step_options is not None


def test_the_array_path_takes_integers_as_floats_and_refuses_text_in_its_own_words():
    est = FullStateEstimator()
    out = est.update(0.0, [1, 2, 3, 4])
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0, 3.0, 4.0]
    for bad in ("abcd", [0.0, 0.0, "a", 0.0]):
        with pytest.raises(ValueError, match="^" + re.escape(
                "y must be a measurement of 4 entries in the state's layout (NaN where not "
                f"measured), got {bad!r}") + "$"):
            est.update(0.0, bad)
    kf = KalmanFilter(FURUTA, dt=DT)
    got = kf.update(0.0, [1, 0, 0, 0])
    np.testing.assert_allclose(got, kf.M @ np.array([1.0, 0.0]), rtol=1e-12)
    with pytest.raises(ValueError, match=re.escape("y must be a measurement of 4 entries")):
        kf.update(0.0, [0.0, 0.0, "a", 0.0])


def test_the_array_path_allows_the_magnitude_limit_itself_and_names_only_what_is_beyond():
    est = FullStateEstimator()
    limit = 1e150
    np.testing.assert_array_equal(est.update(0.0, [limit, -limit, 0.0, 0.0]),
                                  [limit, -limit, 0.0, 0.0])
    with pytest.raises(ValueError, match="^" + re.escape(
            "y: the measured output(s) theta_dot must be finite and within +-1e+150, got "
            "[1e+150, 0.0, -1e+150, nan]") + "$"):
        est.update(0.0, [limit, 0.0, -limit, math.nan])


def test_the_default_sample_time_is_ten_milliseconds():
    kf = KalmanFilter(PLANT)
    assert kf.dt == 0.01 and kf.reads == ("x", "theta")
    _, ad, _, M = paper_filter()
    np.testing.assert_allclose(kf.A, ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kf.M, M, rtol=1e-6, atol=1e-9)


def test_the_fixed_point_stops_once_its_factors_settle(monkeypatch):
    """The iteration stops when no factor changes by QUANTISATION_TOLERANCE: on the PAPER
    encoders that is tens of Riccati solutions, far below the 200 allowed (a loop that never
    stops would run them all and return the same RN only more finely converged)."""
    import scipy.linalg

    calls = []
    real = scipy.linalg.solve_discrete_are

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", counted)
    default_noise(PLANT, ENCODERS, DT)
    assert 2 <= len(calls) <= 50
    calls.clear()
    default_noise(PLANT, ENCODERS, DT)          # the same inputs: the stored value
    assert calls == []


def test_a_process_noise_eigenvalue_of_exactly_minus_1e_12_of_the_largest_is_rounding():
    # the semi-definite threshold is strict: -1e-12 times max(1, largest |eigenvalue|) passes
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1.0, 1.0, 1.0, -1e-12]), RN=[1e-6, 1e-6])
    assert kf.QN[3, 3] == -1e-12
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([4.0, 1.0, 1.0, -4e-12]), RN=[1e-6, 1e-6])
    assert kf.QN[3, 3] == -4e-12


def test_the_ekfs_default_noise_is_that_of_its_own_sensor():
    """The EKF takes the default (QN, RN) through the same checks, without a sampled model:
    on a sensor of three outputs, not the encoders' two, RN is 3 x 3, the noise variances
    (no quanta, so no quantisation factor), and QN the default force's variance."""
    from controllers import ExtendedKalmanFilter

    sensor = Sensor(outputs=("x", "x_dot", "theta"), noise_std=(1e-3, 1e-2, 2e-3))
    ekf = ExtendedKalmanFilter(PLANT, sensor, DT)
    np.testing.assert_allclose(ekf.RN, np.diag([1e-6, 1e-4, 4e-6]), rtol=1e-12)
    weight = (PAPER.M + PAPER.m) * PAPER.g
    force = max(PAPER.mu * weight, 0.01 * weight)
    np.testing.assert_allclose(ekf.QN, [[force ** 2]], rtol=1e-12)


def test_a_six_state_mechanism_takes_an_operating_point_of_its_own_length():
    """The double cart-pole balanced at x = 0.3 m is an equilibrium of 6 entries: the filter
    takes it and an initial estimate of 6 (its first update corrects the deviation) and
    refuses the cart-pole's 4."""
    s_eq = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    kf = KalmanFilter(DOUBLE, dt=DT, s_eq=s_eq)
    np.testing.assert_array_equal(kf.s_eq, s_eq)
    x0 = np.array([0.25, 0.0, 0.01, 0.0, 0.0, 0.0])     # an initial estimate of 6 entries
    np.testing.assert_array_equal(KalmanFilter(DOUBLE, dt=DT, s_eq=s_eq, x0=x0).x0, x0)
    idx = [DOUBLE.state_index(name) for name in ("x", "theta1", "theta2")]
    z = np.full(6, math.nan)
    z[idx] = [0.31, 0.002, -0.001]
    got = kf.update(0.0, z)
    np.testing.assert_allclose(got, s_eq + kf.M @ np.array([0.01, 0.002, -0.001]),
                               rtol=1e-12, atol=1e-15)
    # last_info holds the whole estimate, xhat[0] to xhat[5], and the three innovations
    assert set(kf.last_info) == {f"xhat[{i}]" for i in range(6)} | {
        f"innovation[{i}]" for i in idx}
    assert [kf.last_info[f"xhat[{i}]"] for i in range(6)] == got.tolist()
    with pytest.raises(ValueError, match=re.escape("s_eq must have shape (6,), got shape (4,)")):
        KalmanFilter(DOUBLE, dt=DT, s_eq=[0.3, 0.0, 0.0, 0.0])

def test_the_steady_state_filter_solves_the_riccati_equation_the_filter_uses():
    """``steady_state_filter``: its ``P`` satisfies the prediction Riccati equation written
    out here, and it gives the ``P`` and ``M`` of python-control's ``dlqe`` inside
    :class:`KalmanFilter` (another solver of the same equation)."""
    kf = KalmanFilter(CTMS_PLANT, ENCODERS, DT)
    a, b, c = np.asarray(kf._A), np.asarray(kf._B), np.eye(4)[[0, 2]]
    gq, r = b @ kf.QN @ b.T, kf.RN
    P, M = kalman_module.steady_state_filter(a, gq, c, r)
    pc = P - P @ c.T @ np.linalg.solve(c @ P @ c.T + r, c @ P)
    assert a @ pc @ a.T + gq == pytest.approx(P, rel=1e-7, abs=1e-18)   # its conditioning
    assert P == pytest.approx(kf.P, rel=1e-6, abs=1e-16)
    assert M == pytest.approx(kf.M, rel=1e-6, abs=1e-12)


# -- the model tuned on its loop -------------------------------------------------------------
def test_the_tuning_loop_runs_the_filters_own_update():
    """:func:`consistent_noise`'s closed loops run :class:`KalmanFilter`'s update: replayed
    through the filter (its outputs in the state layout, the previous sample's force), the
    first loop's recorded measurements give its recorded estimates to rounding; the
    recorded plant follows the sampled model ``z+ = Ad z + Bd (u + w)`` (scipy's zero-order
    hold) with ``u = -gain z_hat``: what the model leaves of each state increment is ``Bd``
    times one force, of the filter's own force noise's standard deviation."""
    sensor = ENCODERS
    kf = KalmanFilter(CTMS_PLANT, sensor, DT)
    a, b = zoh(*linear_model(CTMS), DT)
    gain = np.array([-46.9, -44.7, 151.9, 30.3])   # near CTMS's discrete LQR; stabilising
    assert np.max(np.abs(np.linalg.eigvals(a - b @ gain[None, :]))) < 1.0
    loop = kalman_module._DesignLoop(a, b, gain, sensor, kf.QN, np.zeros(4), 3, 400, 7)
    _, _, log = loop.run(kf.RN, steps=400, record=True)
    u_prev = 0.0
    for k, (z, zh, u, y) in enumerate(log):
        meas = np.full(4, np.nan)
        meas[[0, 2]] = y
        assert kf.update(k * DT, meas, u_prev) == pytest.approx(zh, rel=1e-8, abs=1e-10)
        assert u == pytest.approx(-gain @ zh, rel=1e-12, abs=1e-15)
        # the encoders' counts of the recorded state
        assert y == pytest.approx(np.round(z[[0, 2]] / np.array(sensor.resolution))
                                  * np.array(sensor.resolution), abs=1e-15)
        u_prev = u
    w = [(log[k + 1][0] - a @ log[k][0] - b[:, 0] * log[k][2]) / b[:, 0]
         for k in range(len(log) - 1)]
    force = np.array([v[2] for v in w])            # the rod's row: the largest entry of Bd
    assert np.allclose(np.array(w), force[:, None], rtol=1e-6, atol=1e-9)
    assert np.std(force) == pytest.approx(math.sqrt(float(kf.QN[0, 0])), rel=0.15)


def test_the_tuned_model_on_a_plant_with_the_dry_frictions_force_noise_is_near_white():
    """The paper's plant keeps a 29.4 N force noise (its dead zone, the default ``QN``): the
    rod then moves many counts a sample and the rounding error is nearly white, so the tuned
    factor is near 1, where the bound inflates it fifteenfold; without the dry friction (1 %
    of the weight) it is several times the white model, below the bound."""
    white = np.diag(default_noise(PLANT, ENCODERS)[1])
    for plant, low, high in ((PLANT, 1.0, 1.5), (CartPole(replace(PAPER, mu=0.0)), 5.0, None)):
        bound = np.diag(default_noise(plant, ENCODERS, DT)[1]) / white
        qn, rn = kalman_module.consistent_noise(plant, ENCODERS, DT, runs=8, duration=50.0)
        k = np.diag(rn) / white
        assert np.array_equal(qn, default_noise(plant, ENCODERS)[0])
        assert k[0] == 1.0 and low <= k[1] < bound[1], (k, bound)
        if high is not None:
            assert k[1] < high and bound[1] > 10.0


def test_an_unquantised_sensor_keeps_the_default_model():
    sensor = Sensor(outputs=("x", "theta"), noise_std=(1e-4, 1e-3))
    got = kalman_module.consistent_noise(PLANT, sensor, DT)
    want = default_noise(PLANT, sensor, DT)
    assert all(np.array_equal(g, w) for g, w in zip(got, want))


def test_the_tuning_of_a_mechanism_gives_a_factor_per_encoder():
    """The double pendulum on a cart, its three encoders: every factor at least 1 (the white
    model is a floor), the cart's encoder (finer than its motion) left at 1."""
    rn = kalman_module.consistent_noise(DOUBLE, dt=DT, runs=4, duration=20.0)[1]
    sensor = Sensor.encoders(DOUBLE)
    white = np.array([q * q / 12.0 for q in sensor.resolution])
    k = np.diag(rn) / white
    assert k.shape == (3,) and np.all(k >= 1.0 - 1e-12)


@pytest.mark.parametrize("kw, message", [
    ({"runs": 1}, "runs must be an integer in 2..1024, got 1"),
    ({"runs": True}, "runs must be an integer, got True"),
    ({"duration": -1.0}, "duration must be > 0.0, got -1.0"),
    ({"duration": 0.05}, "duration, runs: runs * duration / dt must be 1000 to 2e7 samples"),
    ({"runs": 1024, "duration": 1e4}, "duration, runs"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"gain": [1.0, 2.0]}, "gain: a state feedback gain of 4 entries (1, 4), got (2,)"),
    ({"gain": "abc"}, "gain must be a state feedback gain of 4 entries, got 'abc'"),
    ({"gain": np.ones((2, 2))}, "gain: a state feedback gain of 4 entries (1, 4), got (2, 2)"),
    ({"gain": np.ones((4, 1))}, "gain: a state feedback gain of 4 entries (1, 4), got (4, 1)"),
    ({"gain": np.zeros(4)}, "gain: u = -gain x does not stabilise"),
    ({"dt": 0.0}, "dt"),
])
def test_a_bad_tuning_request_is_refused_before_any_run(kw, message):
    args = {"runs": 2, "duration": 10.0, **kw}
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        kalman_module.consistent_noise(PLANT, ENCODERS, **args)



class _CurveLoop:
    """A stand-in for the tuning's closed loops: it records how :func:`consistent_noise`
    builds it and answers each measurement covariance with a mean NEES given as a curve of
    the rod's factor ``s`` (read back from ``RN``: ``RN_rod = white + s (bound - white)``),
    so the root the tuning must find is known here."""

    def __init__(self, curve, white, bound, plant=PLANT):
        self.curve, self.white, self.bound, self.plant = curve, white, bound, plant
        self.built, self.asked = [], []

    def __call__(self, a, b, gain, sensor, qn, ref, runs, steps, seed):
        self.built.append(dict(a=a, b=b, gain=gain, sensor=sensor, qn=qn, ref=ref, runs=runs,
                               steps=steps, seed=seed))
        return self

    def nees(self, rn):
        rn = np.asarray(rn)
        # to 12 decimals: the factor read back from RN carries the rounding of its product
        s = round(float((rn[1, 1] - self.white[1]) / (self.bound[1] - self.white[1])), 12)
        # the cart's factor stays at its bound of 1: the white model, whatever s
        assert rn[0, 0] == self.white[0]
        self.asked.append(s)
        return self.curve(s)


def _curve_loop(monkeypatch, curve, plant=PLANT, sensor=ENCODERS):
    white = np.diag(default_noise(plant, sensor)[1])
    bound = np.diag(default_noise(plant, sensor, DT)[1])
    loop = _CurveLoop(curve, white, bound, plant)
    monkeypatch.setattr(kalman_module, "_DesignLoop", loop)
    return loop


def _tuned_factor(loop, rn):
    return (rn[1, 1] - loop.white[1]) / (loop.bound[1] - loop.white[1])


@pytest.mark.parametrize("root", [0.2, 0.37, 0.999, 1.6, 5.3, 50.0])
def test_the_tuning_finds_the_factor_at_which_the_mean_nees_is_the_number_of_states(
        monkeypatch, root):
    """A mean NEES falling through 4 at a known ``s`` (inside the bound, from less than one
    above 4 at the white model, beyond the bound, within 64 times it): the tuned ``RN`` is ``white + s (bound - white)`` on the rod at that root,
    to Brent's ``xtol = 1e-3`` (and ``rtol = 1e-4`` of it), each ``s`` simulated once."""
    loop = _curve_loop(monkeypatch, lambda s: 4.0 + 3.0 * (root - s))
    qn, rn = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
    assert _tuned_factor(loop, rn) == pytest.approx(root, abs=1e-3 + 2e-4 * root)
    assert rn[0, 0] == loop.white[0] and rn[0, 1] == rn[1, 0] == 0.0
    np.testing.assert_array_equal(qn, default_noise(PLANT, ENCODERS)[0])
    assert loop.asked[0] == 0.0 and len(set(loop.asked)) == len(loop.asked)
    # the bracket doubles from 1 until the NEES is below 4: the smallest power of 2 past it
    top = 2.0 ** max(0, math.ceil(math.log2(root)))
    assert max(loop.asked) == top


def test_the_tuning_keeps_the_white_model_where_it_is_no_more_confident_than_its_errors(
        monkeypatch):
    """The white model a floor: a mean NEES at or below 4 at ``s = 0`` gives ``s = 0``
    exactly (the first simulation the only one), as does one exactly at 4."""
    for curve in (lambda s: 3.0 - s, lambda s: 4.0 - s):
        loop = _curve_loop(monkeypatch, curve)
        kalman_module._CONSISTENT_CACHE.clear()
        _, rn = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
        np.testing.assert_array_equal(rn, default_noise(PLANT, ENCODERS)[1])
        assert loop.asked == [0.0]


def test_a_root_on_a_power_of_two_is_taken_as_it_is(monkeypatch):
    """A mean NEES of exactly 4 at the bracket's end ``s = 2``: the end is the root."""
    loop = _curve_loop(monkeypatch, lambda s: 4.0 + (2.0 - s))
    _, rn = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
    assert _tuned_factor(loop, rn) == pytest.approx(2.0, rel=1e-12)
    assert loop.asked == [0.0, 1.0, 2.0]


def test_a_filter_over_confident_beyond_64_times_the_bound_is_refused(monkeypatch):
    """The bracket stops at 64: a root at 64 is found, one past it is refused in words."""
    loop = _curve_loop(monkeypatch, lambda s: 4.0 + (64.0 - s))
    _, rn = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
    assert _tuned_factor(loop, rn) == pytest.approx(64.0, rel=1e-12)
    loop = _curve_loop(monkeypatch, lambda s: 4.0 + (64.5 - s))
    with pytest.raises(ValueError, match=re.escape(
            "sensor, QN: the filter stays over-confident on its loop at 64 times the "
            "default's inflation; give RN")) as info:
        kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=10.0)
    assert str(info.value).startswith("sensor, QN")
    assert loop.asked == [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]


def test_the_tuning_loop_is_built_on_the_sampled_model_the_discrete_lqr_and_the_seed(
        monkeypatch):
    """What the closed loops are built from: scipy's zero-order hold of the plant about its
    target at ``dt``, the discrete LQR at ``dt`` as the default gain (not the continuous
    one), a gain given as a row taken flat, the default force noise, the target, the
    samples per loop ``duration / dt`` and the seed."""
    from controllers import LQR

    loop = _curve_loop(monkeypatch, lambda s: 3.0, plant=SMOOTH)
    kalman_module.consistent_noise(SMOOTH, ENCODERS, DT, runs=3, duration=5.0, seed=11)
    got = loop.built[-1]
    ad, bd = zoh(*linear_model(replace(PAPER, friction="none")), DT)
    np.testing.assert_allclose(got["a"], ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["b"], bd, rtol=1e-9, atol=1e-12)
    discrete = np.asarray(LQR(SMOOTH, dt=DT).K, dtype=float).reshape(4)
    np.testing.assert_array_equal(got["gain"], discrete)
    assert got["gain"].shape == (4,)
    # the discrete gain is not the continuous one: the default is the one at dt
    assert not np.allclose(discrete, np.asarray(LQR(SMOOTH).K, dtype=float).reshape(4),
                           rtol=1e-2)
    np.testing.assert_array_equal(got["qn"], default_noise(SMOOTH, ENCODERS)[0])
    np.testing.assert_array_equal(got["ref"], np.zeros(4))
    assert got["sensor"] == ENCODERS
    assert (got["runs"], got["steps"], got["seed"]) == (3, 500, 11)
    row = (1.2 * discrete).reshape(1, 4).tolist()     # within the LQR's gain margin
    kalman_module.consistent_noise(SMOOTH, ENCODERS, DT, gain=row, runs=2, duration=5.0)
    assert loop.built[-1]["gain"].shape == (4,)
    np.testing.assert_array_equal(loop.built[-1]["gain"], row[0])
    assert loop.built[-1]["seed"] == kalman_module.CONSISTENCY_SEED


def test_the_tuned_model_is_kept_for_the_same_request_and_handed_out_as_copies(
        monkeypatch):
    """The same request twice runs the loops once; the caller's arrays are its own; another
    seed or loop length is another request."""
    loop = _curve_loop(monkeypatch, lambda s: 4.0 + (0.5 - s))
    qn, rn = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
    want = rn.copy()
    rn[1, 1] = qn[0, 0] = 1.0
    qn2, rn2 = kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0)
    assert len(loop.built) == 1
    np.testing.assert_array_equal(rn2, want)
    np.testing.assert_array_equal(qn2, default_noise(PLANT, ENCODERS)[0])
    kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=5.0, seed=3)
    kalman_module.consistent_noise(PLANT, ENCODERS, DT, runs=2, duration=6.0)
    assert len(loop.built) == 3


def test_a_target_elsewhere_on_the_encoders_grid_is_another_request(monkeypatch):
    """The cart-pole balanced at x = 0.3 m has the same sampled model and gain as at the
    origin, but its encoder counts fall elsewhere in their quanta: its loops are built
    anew, about that target, not answered by the origin's stored model."""
    moved = _spring_cart_pole(0.0, target={"x": 0.3})
    loop = _curve_loop(monkeypatch, lambda s: 3.0, plant=SPRINGLESS_CART_POLE,
                       sensor=Sensor.encoders(SPRINGLESS_CART_POLE))
    from controllers import LQR

    gain = LQR(SMOOTH, dt=DT).K                  # the same plant: M = m = 5 kg, l = 1 m
    kalman_module.consistent_noise(SPRINGLESS_CART_POLE, dt=DT, gain=gain, runs=2,
                                   duration=5.0)
    kalman_module.consistent_noise(moved, dt=DT, gain=gain, runs=2, duration=5.0)
    assert len(loop.built) == 2
    first, second = loop.built
    np.testing.assert_array_equal(first["a"], second["a"])
    np.testing.assert_array_equal(first["gain"], second["gain"])
    np.testing.assert_array_equal(first["ref"], np.zeros(4))
    np.testing.assert_array_equal(second["ref"], [0.3, 0.0, 0.0, 0.0])

def test_an_unquantised_sensor_runs_no_loop_at_either_end_of_the_sample_budget(monkeypatch):
    """The budget ``runs duration / dt`` is 1000 to 2e7 samples, both ends included, and
    at least 10 samples a loop; an unquantised sensor then gets the default model without a
    closed loop run (so 2e7 samples cost nothing here)."""
    def no_loop(*args):
        raise AssertionError("an unquantised sensor needs no closed loop")

    monkeypatch.setattr(kalman_module, "_DesignLoop", no_loop)
    sensor = Sensor(outputs=("x", "theta"), noise_std=(1e-4, 1e-3))
    want = default_noise(PLANT, sensor, DT)
    for runs, duration in ((100, 0.1), (2, 5.0), (1000, 200.0), (2, 1e5)):
        got = kalman_module.consistent_noise(PLANT, sensor, DT, runs=runs, duration=duration)
        assert all(np.array_equal(g, w) for g, w in zip(got, want))
    for runs, duration, shown in ((3, 3.33, "3 x 333"), (3, 66666.67, "3 x 6666667"),
                                  (200, 0.09, "200 x 9"), (1001, 200.0, "1001 x 20000")):
        with pytest.raises(ValueError, match=re.escape(
                "duration, runs: runs * duration / dt must be 1000 to 2e7 samples (and "
                f"duration at least 10 samples), got {shown}")):
            kalman_module.consistent_noise(PLANT, sensor, DT, runs=runs, duration=duration)


def test_a_gain_that_leaves_the_cart_unregulated_is_refused():
    """The discrete LQR without its cart-position gain leaves the sampled model's pole of the
    cart's position at exactly ``z = 1`` (the position drives nothing): not stabilising."""
    from controllers import LQR

    gain = np.array(LQR(PLANT, dt=DT).K, dtype=float).reshape(4)
    gain[0] = 0.0
    with pytest.raises(ValueError, match=re.escape(
            "gain: u = -gain x does not stabilise the plant's model sampled at dt = 0.01 s "
            "(closed-loop spectral radius 1)")):
        kalman_module.consistent_noise(PLANT, ENCODERS, DT, gain, runs=2, duration=10.0)



def _design_loop(sensor=ENCODERS, qn=None, ref=np.zeros(4), runs=1, steps=1234, seed=5,
                 plant=SMOOTH, params=replace(PAPER, friction="none")):
    """A tuning loop on the frictionless PAPER plant's sampled model (scipy's zero-order
    hold) under its discrete LQR; with its (A, B, gain, QN)."""
    from controllers import LQR

    a, b = zoh(*linear_model(params), DT)
    gain = np.asarray(LQR(plant, dt=DT).K, dtype=float).reshape(4)
    qn = default_noise(plant, sensor)[0] if qn is None else qn
    loop = kalman_module._DesignLoop(a, b, gain, sensor, qn, np.asarray(ref, dtype=float),
                                     runs, steps, seed)
    return loop, a, b, gain, qn


def _start_up(a, b, gain, phi):
    radius = max(np.max(np.abs(np.linalg.eigvals(phi))),
                 np.max(np.abs(np.linalg.eigvals(a - b @ gain[None, :]))))
    return math.ceil(math.log(1e-3) / math.log(radius))


def test_the_tuning_loop_measures_the_errors_after_its_start_up():
    """One loop of 1234 samples (two blocks of noise): ``S`` is the mean of ``e e^T``,
    ``e = z - z_hat``, over the samples after the start-up, which lasts until the slowest of
    the filter's poles ``eig((I - M C) Ad)`` and the loop's ``eig(Ad - Bd K)`` decays to
    1e-3; ``P`` is scipy's corrected covariance ``(I - M C) P``; the NEES ``trace(P^-1 S)``.
    A shorter run asked for by ``steps`` is measured the same way."""
    qn = default_noise(SMOOTH, ENCODERS)[0]
    rn = default_noise(SMOOTH, ENCODERS, DT)[1]
    loop, a, b, gain, _ = _design_loop()
    c = np.eye(4)[[0, 2]]
    P, M = steady_filter(a, b, c, qn, rn)
    P_plus = (np.eye(4) - M @ c) @ P
    burn = _start_up(a, b, gain, (np.eye(4) - M @ c) @ a)
    assert 100 < burn < 1000
    for steps in (None, 300):
        S, got_p, log = loop.run(rn, steps=steps, record=True)
        n = 1234 if steps is None else steps
        assert len(log) == burn + n
        e = np.array([z - zh for z, zh, _, _ in log[burn:]])
        np.testing.assert_allclose(S, e.T @ e / n, rtol=1e-10, atol=1e-300)
        np.testing.assert_allclose(got_p, P_plus, rtol=1e-7, atol=1e-16)
    assert loop.nees(rn) == pytest.approx(
        float(np.trace(np.linalg.solve(P_plus, loop.run(rn)[0]))), rel=1e-8)
    S2, _ = loop.run(rn)                               # no record: the pair
    np.testing.assert_array_equal(S2, loop.run(rn, record=False)[0])


def test_the_start_up_lasts_until_the_slowest_mode_decays_to_a_thousandth():
    """By hand: a filter pole of 0.9 and a loop pole of 0.95 (``Ad - Bd K`` with the gain on
    the last state only) take ``ceil(ln 1e-3 / ln 0.95) = 135`` samples; a loop that forgets
    everything in one sample takes 1."""
    a = np.diag([0.95, 0.95, 0.95, 0.95])
    b = np.array([[0.0], [0.0], [0.0], [1.0]])
    gain = np.array([0.0, 0.0, 0.0, 0.5])
    qn = np.array([[1.0]])
    loop = kalman_module._DesignLoop(a, b, gain, ENCODERS, qn, np.zeros(4), 2, 100, 1)
    assert loop.start_up(np.diag([0.9, 0.5, 0.2, 0.0])) == 135
    assert loop.start_up(np.diag([0.99, 0.5, 0.2, 0.0])) == 688    # ln 1e-3 / ln 0.99
    gone = kalman_module._DesignLoop(np.zeros((4, 4)), b, np.zeros(4), ENCODERS, qn,
                                     np.zeros(4), 2, 100, 1)
    assert gone.start_up(np.zeros((4, 4))) == 1


def test_a_filter_of_the_true_gaussian_model_has_a_mean_nees_of_the_number_of_states():
    """The sensor's own Gaussian noise and no quantum: the filter's model is the truth, so
    its errors' covariance is its own ``P`` and the mean NEES over the loops is 4 (the
    state's dimension, a chi-square's mean), to the few per cent of 8 loops of 20 s."""
    sensor = Sensor(outputs=("x", "theta"), noise_std=(1e-3, 2e-3))
    rn = np.diag([1e-6, 4e-6])
    loop, *_ = _design_loop(sensor=sensor, runs=8, steps=2000)
    assert loop.nees(rn) == pytest.approx(4.0, rel=0.1)


def test_the_tuning_loops_start_within_their_quanta_and_replay_their_noise():
    """Each loop starts at its own place within the quanta of the measured quantised
    coordinates (an unquantised one and the rates at zero); a loop of the same seed replays
    the same phases and noise, another seed does not; the force noise does not depend on the
    measurement covariance (common random numbers)."""
    sensor = Sensor(outputs=("x", "theta"), resolution=(0.0, 0.01))
    loop, a, b, gain, qn = _design_loop(sensor=sensor, runs=64, steps=200)
    z0 = loop.z0
    assert z0.shape == (64, 4)
    assert np.all(z0[:, [0, 1, 3]] == 0.0)
    assert np.all(np.abs(z0[:, 2]) <= 0.005) and z0[:, 2].min() < -0.004 \
        and z0[:, 2].max() > 0.004 and len(set(z0[:, 2])) == 64
    rn = np.diag([1e-10, 1e-5])
    again, *_ = _design_loop(sensor=sensor, runs=64, steps=200)
    other, *_ = _design_loop(sensor=sensor, runs=64, steps=200, seed=6)
    np.testing.assert_array_equal(again.z0, z0)
    np.testing.assert_array_equal(again.run(rn)[0], loop.run(rn)[0])
    np.testing.assert_array_equal(loop.run(rn)[0], loop.run(rn)[0])
    assert not np.array_equal(other.z0, z0)
    assert not np.array_equal(other.run(rn)[0], loop.run(rn)[0])

    def forces(log):
        # what the sampled model leaves of each increment, over Bd's rod entry: the force
        return [(log[k + 1][0] - a @ log[k][0] - b[:, 0] * log[k][2])[3] / b[3, 0]
                for k in range(len(log) - 1)]

    f1 = forces(loop.run(rn, record=True)[2])
    f2 = forces(loop.run(np.diag([1e-8, 1e-4]), record=True)[2])
    n = min(len(f1), len(f2))
    np.testing.assert_allclose(f1[:n], f2[:n], rtol=1e-6, atol=1e-9)


def test_the_tuning_loop_measures_about_the_targets_absolute_values_with_noise():
    """About a target off the encoders' grid, the counts are of the absolute coordinate
    ``round((target + z) / q) q``; an unquantised output is the state plus the sensor's
    noise of its standard deviation, a quantised one without noise its count exactly."""
    sensor = Sensor(outputs=("x", "theta"), resolution=(0.0, ROD_QUANTUM),
                    noise_std=(1e-3, 0.0))
    ref = np.array([0.3, 0.0, ROD_QUANTUM / 3.0, 0.0])
    loop, *_ = _design_loop(sensor=sensor, ref=ref, runs=2, steps=1500)
    _, _, log = loop.run(np.diag([1e-6, ROD_QUANTUM ** 2 / 12]), record=True)
    z = np.array([entry[0] for entry in log])
    y = np.array([entry[3] for entry in log])
    counts = np.round((ref[2] + z[:, 2]) / ROD_QUANTUM) * ROD_QUANTUM
    np.testing.assert_allclose(y[:, 1], counts, rtol=0.0, atol=1e-15)
    noise = y[:, 0] - (ref[0] + z[:, 0])
    assert np.std(noise) == pytest.approx(1e-3, rel=0.1)
    assert abs(np.mean(noise)) < 2e-4


def test_a_tuning_loop_on_a_state_covariance_draws_that_covariance():
    """A (4, 4) process noise on the sampled state (one of its variances zero): the filter's
    covariance is scipy's with ``G = I`` and the loop's increments ``z+ - Ad z - Bd u`` have
    that covariance, to the sampling error of 2 x 1500 samples."""
    qn = np.diag([0.0, 1e-6, 1e-8, 1e-4])
    rn = np.diag([1e-8, 1e-6])
    loop, a, b, gain, _ = _design_loop(qn=qn, runs=2, steps=1500)
    c = np.eye(4)[[0, 2]]
    P, M = steady_filter(a, np.eye(4), c, qn, rn)
    S, got_p, log = loop.run(rn, record=True)
    np.testing.assert_allclose(got_p, (np.eye(4) - M @ c) @ P, rtol=1e-7, atol=1e-18)
    w = np.array([log[k + 1][0] - a @ log[k][0] - b[:, 0] * log[k][2]
                  for k in range(len(log) - 1)])
    cov = w.T @ w / len(w)
    assert np.all(w[:, 0] == pytest.approx(0.0, abs=1e-15))
    np.testing.assert_allclose(np.diag(cov)[1:], np.diag(qn)[1:], rtol=0.12)
    assert abs(cov[1, 3]) < 0.1 * math.sqrt(cov[1, 1] * cov[3, 3])


# Equivalent mutants of controllers/estimators/kalman.py (no input tells them from the code):
# - _measured_floats: `not abs(z[i]) < MAGNITUDE_LIMIT` for `<=` (mutmut_12): at exactly the
#   limit it only calls `_measured` for its message, which accepts the limit and returns; the
#   call's own name argument left to its default "y" (mutmut_18); `np.array(index)` without
#   `dtype=np.intp` (mutmut_20, 22): the same integer indices.
# - _saturate: `type(None) is float` (mutmut_3) drops the fast path for a finite float only:
#   `check_real` returns the same float.
# - FullStateEstimator.update: the unused `u_prev` defaulting to 1.0 (mutmut_1).
# - _InfoMixin._init_info: `n=5` as the default (mutmut_1): every caller passes `n`.
# - _InfoMixin._record: the innovations iterated as the array itself, not its `tolist()`
#   (mutmut_11): the same values, as numpy floats (a subclass of float).
# - KalmanFilter._update_arrays and update: `self._started = 2.0` (mutmut_30, 53): only
#   `> 0.0` is read; `self._x = r[:5]` (update mutmut_55) and `ref = self._o[36:41]`
#   (mutmut_58): the fifth entry (the first innovation, the mask's first entry) is never read.
# - KalmanFilter.__init__: `dtype` dropped or None in `np.array(plant.target)` (mutmut_19,
#   21), `np.array(sysd.A)`, `np.array(sysd.B)` (mutmut_44, 46, 48, 50) and
#   `np.asarray(L)`, `np.asarray(P)` (mutmut_107, 109, 111, 113): every plant's target, the
#   sampled model and dlqe's results are float arrays already; `np.intp` dropped from the
#   wrapped rows and the measured indices (mutmut_172, 174, 181, 183): integer tuples give
#   integer arrays, and an empty tuple of angle rows (a float array) is never iterated;
#   `max|E| <= 1.0` for `< 1.0` (mutmut_120): only a pole of modulus exactly 1.0 tells them
#   apart, and dlqe's rounding does not land on it (1 + 3e-9 with no process noise).
# - default_noise: `dtype` dropped or None in `np.array(sysd.B)`, `np.array(sysd.A)`
#   (mutmut_28, 30, 40, 42): float arrays already.
# - _noise: `definite=None` for `False` (mutmut_26, 45): as falsy; `reshape(1)` (mutmut_35,
#   36): a 1-vector, which `_check_cov` takes as the diagonal of the same (1, 1); the input
#   `Bd` passed for a state covariance too (mutmut_68): `_quantised_cov` then uses `q` as
#   given and `g` only in its cache key.
# - _quantised_cov: `max_iter=201` as its default (mutmut_1) and the call of
#   `_quantisation_factors` without it (mutmut_15): every caller leaves it at 200, its
#   callee's own default.
# - _quantisation_factors: `max_iter=201` (mutmut_1): the fixed point stops within far fewer
#   steps (16 to 18 on the library's cart-poles, 119 on the slowest case above); `<=` for `<`
#   on the tolerance (mutmut_100): only a change of exactly 1e-4 tells them apart, and the
#   iteration's float changes do not land on it; the cache's bound `>= 256` or `> 257`
#   (mutmut_103, 104): the values are recomputed the same; `np.errstate` of the division
#   with either argument changed or dropped (mutmut_44-47): `cond`, the predicted variance
#   of a measured output, is positive and finite whenever the Riccati solution exists, so
#   no division warns; `invalid` changed or dropped in the over-relaxed step's errstate
#   (mutmut_64, 66): `k >= 1` and `ratio >= 0` are finite, so `k * ratio ** 1.5` can
#   overflow but not be NaN; `np.eye(a.shape[1])` (mutmut_13): `a` is square;
#   `g @ q @ g.T` also for a state covariance (mutmut_17): there `g` is the identity;
#   `quant >= 0.0` (mutmut_59): an unquantised output's ratio is then 0 and `max(1, k * 0)`
#   keeps its factor at 1 as the ratio 1 does; the ratio 2.0 for an unquantised output
#   (mutmut_62): its factor grows but multiplies a zero quantum, the same RN.
# - consistent_noise: `default_noise(plant, None)` or without the sensor for `QN` (mutmut_57,
#   59): the default force noise is the plant's alone; an unquantised sensor's model asked
#   of `default_noise` without `dt` (mutmut_67, 70): its factors are 1 at any sample time (a
#   zero quantum has nothing to inflate); `dtype` dropped or None in `np.array(plant.target)`,
#   `np.array(sysd.A)`, `np.array(sysd.B)` and `np.asarray(LQR(...).K)` (mutmut_73, 75,
#   87, 89, 91, 93, 98, 100): float arrays already; `linearize` without `s_eq=ref`
#   (mutmut_82, 84): its default point is the plant's target, which `ref` is; the bracket's
#   limit `> 65` (mutmut_196): `hi` is a power of 2, none of them in (64, 65]; Brent's method
#   called also where the NEES is exactly 4 at the bracket's end, or there and wherever the
#   excess is below 1 (mutmut_206, 221, 222): the bracket only ends where the excess is at
#   most 0, and brentq returns an end at which the function is exactly zero, from the
#   values already simulated; the cache's bound `>= 64` or `> 65` (mutmut_233, 234): the
#   values are recomputed the same.
# - _DesignLoop: `a.shape[1]` for the state's size in `__init__`, `start_up` and `gains`
#   (`__init__` mutmut_2, `start_up` mutmut_2, `gains` mutmut_16): the sampled model is
#   square; `dtype` dropped or None for the sensor's resolution and noise (`__init__`
#   mutmut_10, 12, 15, 17): a `Sensor` stores them as tuples of floats; `q >= 0.0` choosing
#   the quanta the start phases are drawn in (`__init__` mutmut_49): an unquantised output's
#   phase is its zero quantum times the draw either way; in `run`, the stand-in quantum 2.0
#   for an unquantised output (mutmut_25): it only keeps the division finite where the
#   rounding is not taken; `np.eye(qn.shape[1])` (mutmut_47): a covariance is square.
# Not killed, and not equivalent (they are another draw of the same noise, so only the
# seed's exact numbers tell them apart, and a test of those would copy the code's own
# output): _DesignLoop.run drawing the sensor noise also for a noiseless sensor (mutmut_29,
# 78) or the noise in blocks of 1001 samples (mutmut_55), which lays the seed's stream out
# differently, and the sign of a zero-mean Gaussian noise flipped: the sensor's (mutmut_84)
# and the force's, held or on the state (mutmut_119, 121); consistent_noise's Brent
# tolerances dropped (mutmut_215, 216: scipy's defaults, 2e-12 absolute and 4 eps relative),
# which find the root of "mean NEES = 4" closer than the 1e-3 in s asked (at most one more
# simulation on the curves of the tests above), a value no test can fault.
# - input_scale: `dtype` dropped from either `np.asarray` (mutmut_5, 7, 9, 11): the linear
#   system's matrices are float arrays already; `q - 1` for the rate rows (mutmut_23): the
#   state interleaves coordinates and rates, so the first coordinate's `-1` is the last rate
#   row and the set of rows visited is the same.
