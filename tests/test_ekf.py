"""The extended Kalman filter of :mod:`controllers.estimators.ekf` against its equations
written out here with numpy.

Each expected value is computed independently of the filter's CasADi graph: the model's step
is the plant's own ``casadi_step`` (the plant's code, not the filter's), its Jacobians come
from central finite differences of that step (never from ``casadi.jacobian``), the
prediction ``F P F^T + G Q G^T`` and the Joseph-form correction
``(I - K C) P (I - K C)^T + K R K^T`` with ``K = P C^T (C P C^T + R)^-1`` are written out,
the angle innovations wrapped to ``[-pi, pi)`` by hand, the default disturbance variance
from ``(0.1 (M+m) g)^2``, and the refusals are checked by their exact words.

Equivalent mutants of ``ekf.py`` (mutmut 3.8.1), no input tells them from the code (the
labels of the CasADi graph are module constants, out of mutmut's reach: they name the graph,
which the filter evaluates by position through its buffers):

- ``reset`` and ``update``'s restart: ``P0.ravel(order="F")`` made ``order=None`` or
  ``order="f"``: ``P0`` is symmetric (``_check_cov`` symmetrises it, the disturbance block
  is symmetric), so the row-major vector is the column-major one; numpy reads ``"f"`` as
  ``"F"``.
- ``reset``: ``self._started = False`` made ``None``: only its truth is read.
- ``update``: the divergence test's ``np.abs(...) <= _MAG`` made ``< _MAG`` (either of its
  two): they differ only for an entry exactly ``1e150``, which a step and a correction
  of in-range values land on by no arithmetic the tests or the harness can set up (the
  restart tests sit at 1e157 and 1e198 against values below 1e140).
- ``predict``: ``np.asarray(..., dtype=float)`` made ``dtype=None`` or dropped (for ``x``,
  ``F`` and ``G``): CasADi's ``DM`` converts to a float64 array either way; ``G``'s
  ``reshape(nx, -1)`` made ``reshape(nx, -2)``: numpy takes any negative size as the one
  to infer.
- ``_correct``: the wrap's ``b = e + pi`` made ``b = e - pi``: the two shifts differ by
  ``2 pi``, which the floor's modulo removes (the interval ``[-pi, pi)`` and its end points
  are the same).
- ``__init__``: ``SX.sym(label_u, 1)`` without its size (a scalar by default);
  ``np.array(idx, dtype=np.intp)`` with ``dtype=None`` or without it (a tuple of Python
  ints is an ``intp`` array on a 64-bit platform) and ``np.array(plant.target,
  dtype=float)`` without ``dtype`` (every plant's target is a float array);
  ``_check_cov(..., definite=False)`` made ``definite=None`` (only its truth is read);
  the command's buffer ``np.zeros(1)`` made ``np.zeros(2)`` (CasADi reads its first entry,
  the only one written); the disturbance's ``last_info["xhat[n]"]`` started at ``None`` or
  ``1.0`` (the ``reset()`` ending the constructor records ``x0``'s ``0.0`` over it).
- ``_correlation_condition``: ``float("inf")`` made ``float("INF")`` (Python parses the
  spelling case-insensitively: the same infinity).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from controllers import EKFSettings, ExtendedKalmanFilter, KalmanFilter
from controllers.estimators import ekf as ekf_module
from plant import CTMS, ENCODERS, FULL_STATE, PAPER, CartPole, Sensor
from plant.linearization import frictionless, linearize
from plant.mechanisms import double_cart_pole, furuta

PLANT = CartPole(PAPER)
FREE = frictionless(PLANT)
FURUTA = furuta()
DT = 0.01
C_XTH = np.eye(4)[[0, 2]]
#: moderate noise and covariances (not the encoders' 1e-11), so every term of the update
#: is of the size of the others and a dropped or flipped term shows
QN_FORCE = 4.0                               # N^2
RN_XTH = np.diag([1e-4, 4e-4])
P0_XTH = np.diag([1e-2, 4e-2, 9e-2, 0.25]) + 1e-3 * (np.ones((4, 4)) - np.eye(4))


# --- the reference ---------------------------------------------------------------------------
def step_of(plant, integrator="rk4", substeps=1, dt=DT):
    """The plant's own CasADi step, ``substeps`` times at ``dt / substeps``, as numpy."""
    f = plant.casadi_step(integrator, dt / substeps)

    def step(x, u):
        x = np.asarray(x, dtype=float)
        for _ in range(substeps):
            x = np.asarray(f(x, u), dtype=float).ravel()
        return x
    return step


def fd_jacobian(fun, x, h=1e-6):
    """Central finite differences of ``fun`` at ``x`` (columns per entry of ``x``)."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h * max(1.0, abs(x[i]))
        cols.append((np.atleast_1d(fun(x + e)) - np.atleast_1d(fun(x - e))) / (2 * e[i]))
    return np.column_stack(cols)


def wrap(a):
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def correct(x, P, z, C, R, angle_rows):
    """Joseph-form correction of ``(x, P)`` by ``z``, the angle innovations wrapped."""
    e = z - C @ x
    for j in angle_rows:
        e[j] = wrap(e[j])
    S = C @ P @ C.T + R
    K = P @ C.T @ np.linalg.inv(S)
    ikc = np.eye(len(x)) - K @ C
    return x + K @ e, ikc @ P @ ikc.T + K @ R @ K.T, e


def predict(step, step_free, x, P, u, Q, *, full_q=False):
    """``x_next = step(x, u)``, ``F P F^T + G Q G^T`` with ``F``, ``G`` by finite differences
    (``G`` of the frictionless step, or the identity for a full ``Q``)."""
    F = fd_jacobian(lambda s: step(s, u), x)
    G = np.eye(len(x)) if full_q else fd_jacobian(lambda v: step_free(x, v[0]), [u])
    return step(x, u), F @ P @ F.T + G @ Q @ G.T


def y_of(z, index=(0, 2), n=4):
    y = np.full(n, np.nan)
    y[list(index)] = z
    return y


# --- the defaults and the settings ------------------------------------------------------------
def test_the_default_disturbance_variance_is_a_tenth_of_the_weight_squared():
    weight = (PAPER.M + PAPER.m) * PAPER.g
    assert ekf_module.DISTURBANCE_STD == 0.1
    assert ekf_module.default_disturbance_variance(PLANT) == pytest.approx(
        (0.1 * weight) ** 2, rel=1e-12)
    # exactly the weight's formula, not the linearisation's input scale (which on CTMS
    # rounds the weight to 6.859999999999994 N)
    p = CTMS
    assert ekf_module.default_disturbance_variance(CartPole(CTMS)) == \
        (0.1 * (p.M + p.m) * p.g) ** 2


def test_the_default_disturbance_variance_of_a_mechanism_is_from_its_stiffest_coordinate():
    """The Furuta pendulum: the input whose acceleration of some rate row equals that of a
    radian of an angle, ``max |A[v, q]| / |B[v]|`` over the linearisation, read here."""
    sys = linearize(FURUTA)
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)[:, 0]
    scale = max(abs(A[v, q]) / abs(B[v]) for v in (1, 3) for q in (0, 2) if B[v] != 0.0)
    assert scale > 0.0
    assert ekf_module.default_disturbance_variance(FURUTA) == pytest.approx(
        (0.1 * scale) ** 2, rel=1e-12)
    with pytest.raises(TypeError, match="plant"):
        ekf_module.default_disturbance_variance(PAPER)


def test_the_settings_defaults():
    s = EKFSettings()
    assert (s.integrator, s.substeps, s.force_limit, s.disturbance, s.QD, s.D0) == \
        ("rk4", 1, None, False, None, None)
    assert ekf_module.INTEGRATORS == ("rk4", "euler", "semi-implicit")
    assert ExtendedKalmanFilter.INTEGRATORS == ("rk4", "euler", "semi-implicit")


def test_the_settings_store_the_checked_plain_values():
    s = EKFSettings(substeps=np.int64(3), force_limit=7, disturbance=np.bool_(True), QD=2,
                    D0=5)
    assert type(s.substeps) is int and s.substeps == 3
    assert type(s.force_limit) is float and s.force_limit == 7.0
    assert s.disturbance is True
    assert type(s.QD) is float and s.QD == 2.0
    assert type(s.D0) is float and s.D0 == 5.0
    assert EKFSettings(force_limit=math.inf).force_limit == math.inf
    assert EKFSettings(substeps=10_000).substeps == 10_000
    assert EKFSettings(disturbance=True, QD=1.0).D0 is None
    assert EKFSettings(disturbance=True, D0=1.0).QD is None
    for name in ("euler", "semi-implicit"):
        assert EKFSettings(integrator=name).integrator == name


@pytest.mark.parametrize("kwargs, error, words", [
    ({"integrator": "paper"}, ValueError,
     "integrator must be one of 'rk4', 'euler', 'semi-implicit'; got 'paper'"),
    ({"substeps": 0}, ValueError, "substeps must be an integer in 1..10000, got 0"),
    ({"substeps": 10_001}, ValueError, "substeps must be an integer in 1..10000, got 10001"),
    ({"substeps": 2.0}, ValueError, "substeps must be an integer, got 2.0"),
    ({"force_limit": 0.0}, ValueError, "force_limit must be > 0.0, got 0.0"),
    ({"force_limit": math.nan}, ValueError, "force_limit must be finite, got nan"),
    ({"disturbance": "yes"}, TypeError, "disturbance must be True or False, got 'yes'"),
    ({"QD": 1.0}, ValueError, "QD, D0: only with disturbance=True"),
    ({"D0": 1.0}, ValueError, "QD, D0: only with disturbance=True"),
    ({"disturbance": True, "QD": -1.0}, ValueError, "QD must be > 0.0, got -1.0"),
    ({"disturbance": True, "D0": 0.0}, ValueError, "D0 must be > 0.0, got 0.0"),
    ({"disturbance": True, "QD": 1.0, "D0": math.inf}, ValueError,
     "D0 must be finite, got inf"),
])
def test_bad_settings_are_refused_in_words(kwargs, error, words):
    with pytest.raises(error) as info:
        EKFSettings(**kwargs)
    assert str(info.value) == words


def test_settings_that_are_not_ekf_settings_are_refused_by_type():
    with pytest.raises(TypeError) as info:
        ExtendedKalmanFilter(PLANT, ENCODERS, DT, settings={"substeps": 2})
    assert str(info.value) == "settings must be an EKFSettings, got dict"


def test_the_noise_defaults_are_the_kalman_filters():
    """``RN`` and ``P0`` default to the KF's own (the quantisation-aware RN and its
    steady-state prediction covariance) for the QN in use, and a given one is kept."""
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    np.testing.assert_array_equal(ekf.RN, kf.RN)
    np.testing.assert_array_equal(ekf.P0, kf.P)
    np.testing.assert_array_equal(ekf.P, kf.P)       # before an update: P0
    np.testing.assert_array_equal(ekf.QN, kf.QN)
    # a given RN: P0 from the KF with that RN
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH)
    kf = KalmanFilter(PLANT, ENCODERS, DT, QN_FORCE, RN_XTH)
    np.testing.assert_array_equal(ekf.RN, RN_XTH)
    np.testing.assert_array_equal(ekf.P0, kf.P)
    np.testing.assert_array_equal(ekf.QN, [[QN_FORCE]])
    # a given P0: RN still the KF's default for the QN
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, P0=P0_XTH)
    np.testing.assert_array_equal(ekf.RN, KalmanFilter(PLANT, ENCODERS, DT, QN_FORCE).RN)
    np.testing.assert_allclose(ekf.P0, P0_XTH, rtol=1e-15)
    # both given: both kept
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    np.testing.assert_array_equal(ekf.RN, RN_XTH)
    np.testing.assert_allclose(ekf.P0, P0_XTH, rtol=1e-15)


def test_the_default_rn_is_the_kalman_filters_for_the_sensor_read():
    sensor = Sensor(("x", "x_dot", "theta"), resolution=(1e-4, 1e-3, 2 * math.pi / 4096))
    kf = KalmanFilter(PLANT, sensor, DT)
    ekf = ExtendedKalmanFilter(PLANT, sensor, DT)
    assert ekf.reads == kf.reads == sensor.outputs
    np.testing.assert_array_equal(ekf.RN, kf.RN)
    np.testing.assert_array_equal(ekf.P0, kf.P)


def test_a_bad_initial_covariance_is_refused_by_its_name():
    with pytest.raises(ValueError) as info:
        ExtendedKalmanFilter(PLANT, ENCODERS, DT, P0=-np.eye(4))
    assert str(info.value) == ("P0 must be positive semi-definite (variances >= 0), its "
                               "smallest eigenvalue is -1")
    with pytest.raises(ValueError) as info:
        ExtendedKalmanFilter(PLANT, ENCODERS, DT, P0=np.eye(3))
    assert str(info.value) == ("P0 must be a (4, 4) covariance matrix or 4 variances, got "
                               "shape (3, 3)")
    # semi-definite is enough (a variance may be zero)
    assert ExtendedKalmanFilter(PLANT, ENCODERS, DT, RN=RN_XTH,
                                P0=np.diag([0.0, 1.0, 0.0, 1.0])).P0[0, 0] == 0.0
    with pytest.raises(ValueError) as info:
        ExtendedKalmanFilter(PLANT, ENCODERS, DT, x0=[0.0, 0.0, 0.0])
    assert str(info.value) == "x0 must have shape (4,), got shape (3,)"


def test_a_six_state_mechanism_takes_an_x0_of_six():
    """The double pendulum on a cart: ``x0`` is checked against its own 6 states."""
    x0 = [0.1, 0.0, 0.02, 0.0, -0.01, 0.0]
    noise = {"RN": 1e-4 * np.eye(3), "P0": 1e-2 * np.eye(6)}
    ekf = ExtendedKalmanFilter(double_cart_pole(), dt=DT, x0=x0, **noise)
    assert [ekf.last_info[f"xhat[{i}]"] for i in range(6)] == x0
    with pytest.raises(ValueError) as info:
        ExtendedKalmanFilter(double_cart_pole(), dt=DT, x0=x0[:4], **noise)
    assert str(info.value) == "x0 must have shape (6,), got shape (4,)"


def test_the_properties_and_repr():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, 0.02,
                               settings=EKFSettings(integrator="euler", substeps=3))
    assert ekf.dt == 0.02
    assert ekf.reads == ("x", "theta")
    assert ekf.sensor.outputs == ("x", "theta")
    assert ekf.force_limit == PAPER.force_limit == 500.0
    assert ekf.disturbance is False
    assert repr(ekf) == ("ExtendedKalmanFilter(dt=0.02, reads=('x', 'theta'), "
                         "integrator='euler', substeps=3)")
    assert repr(ExtendedKalmanFilter(FURUTA)) == ("ExtendedKalmanFilter(dt=0.01, "
                                                  "reads=('phi', 'theta'), integrator='rk4', "
                                                  "substeps=1)")
    # the covariances handed out are copies
    p, p0 = ekf.P, ekf.P0
    p[:] = 7.0
    p0[:] = 7.0
    assert not np.any(ekf.P == 7.0) and not np.any(ekf.P0 == 7.0)
    assert ExtendedKalmanFilter(PLANT, ENCODERS, DT,
                                settings=EKFSettings(force_limit=12.5)).force_limit == 12.5


def test_a_disturbance_state_extends_x0_and_p0_by_its_default_variances():
    qd = (0.1 * (PAPER.M + PAPER.m) * PAPER.g) ** 2
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH,
                               settings=EKFSettings(disturbance=True))
    assert ekf.disturbance is True
    expected = np.zeros((5, 5))
    expected[:4, :4] = P0_XTH
    expected[4, 4] = 100.0 * qd
    np.testing.assert_allclose(ekf.P0, expected, rtol=1e-15)
    assert set(ekf.last_info) >= {"xhat[4]", "restarted", "cov_condition"}
    assert ekf.last_info["xhat[4]"] == 0.0
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH,
                               settings=EKFSettings(disturbance=True, QD=3.0, D0=11.0))
    assert ekf.P0[4, 4] == 11.0
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH,
                               settings=EKFSettings(disturbance=True, QD=3.0))
    assert ekf.P0[4, 4] == 300.0


# --- the model ---------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator, substeps", [("rk4", 1), ("euler", 1),
                                                  ("semi-implicit", 1), ("rk4", 3)])
def test_predict_is_the_plants_step_and_its_finite_difference_jacobians(integrator, substeps):
    """Off the dead zone (the cart moving, 20 N): ``F`` is ``ds_next/ds`` of the plant's
    step, ``G`` is ``ds_next/du`` of the frictionless step, each by finite differences."""
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT,
                               settings=EKFSettings(integrator=integrator, substeps=substeps))
    step = step_of(PLANT, integrator, substeps)
    free = step_of(FREE, integrator, substeps)
    x, u = np.array([0.1, 0.3, 0.05, -0.2]), 20.0
    xn, F, G = ekf.predict(x, u)
    np.testing.assert_allclose(xn, step(x, u), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(F, fd_jacobian(lambda s: step(s, u), x), rtol=1e-6, atol=1e-8)
    assert G.shape == (4, 1)
    np.testing.assert_allclose(G, fd_jacobian(lambda v: free(x, v[0]), [u]), rtol=1e-6,
                               atol=1e-10)


def test_inside_the_dead_zone_the_noise_still_moves_the_cart():
    """At rest under a force inside the dead zone the friction model's ``ds_next/du`` is
    zero, the frictionless step's (which ``G`` is) is not: ``dt^2 / 2 / M``-sized."""
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    x, u = np.zeros(4), 0.5 * PAPER.coulomb_force
    free = step_of(FREE)
    G = ekf.predict(x, u)[2]
    np.testing.assert_allclose(G, fd_jacobian(lambda v: free(x, v[0]), [u]), rtol=1e-6,
                               atol=1e-12)
    assert G[1, 0] > 0.5 * DT / (PAPER.M + PAPER.m)
    step = step_of(PLANT)
    assert np.all(fd_jacobian(lambda v: step(x, v[0]), [u], h=1e-3) == 0.0)


def test_a_full_process_noise_enters_every_state_directly():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=np.diag([1e-6, 1e-4, 1e-6, 1e-4]),
                               RN=RN_XTH, P0=P0_XTH)
    G = ekf.predict(np.zeros(4), 0.0)[2]
    np.testing.assert_array_equal(G, np.eye(4))


def test_the_disturbance_is_a_force_added_before_the_friction():
    """``s_next = Phi(s, u + d)``, ``d_next = d``; ``F``'s ``d`` column and ``G``'s force
    column are the frictionless step's ``ds_next/du`` at ``u + d``, ``G``'s last column
    ``e_5``."""
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, settings=EKFSettings(disturbance=True))
    step, free = step_of(PLANT), step_of(FREE)
    x, u, d = np.array([0.1, 0.3, 0.05, -0.2]), 20.0, 7.0
    xn, F, G = ekf.predict(np.append(x, d), u)
    np.testing.assert_allclose(xn, np.append(step(x, u + d), d), rtol=1e-13, atol=1e-15)
    g = fd_jacobian(lambda v: free(x, v[0]), [u + d])[:, 0]
    expected_F = np.zeros((5, 5))
    expected_F[:4, :4] = fd_jacobian(lambda s: step(s, u + d), x)
    expected_F[:4, 4] = g
    expected_F[4, 4] = 1.0
    np.testing.assert_allclose(F, expected_F, rtol=1e-6, atol=1e-8)
    assert G.shape == (5, 2)
    expected_G = np.zeros((5, 2))
    expected_G[:4, 0] = g
    expected_G[4, 1] = 1.0
    np.testing.assert_allclose(G, expected_G, rtol=1e-6, atol=1e-10)


def test_a_mechanisms_noise_enters_through_its_own_step():
    """The Furuta pendulum has no dry friction: ``G`` is its own step's ``ds_next/du``."""
    ekf = ExtendedKalmanFilter(FURUTA, dt=DT)
    step = step_of(FURUTA)
    x, u = np.array([0.2, 0.1, 0.05, -0.3]), 0.01
    xn, F, G = ekf.predict(x, u)
    np.testing.assert_allclose(xn, step(x, u), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(F, fd_jacobian(lambda s: step(s, u), x), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(G, fd_jacobian(lambda v: step(x, v[0]), [u]), rtol=1e-6,
                               atol=1e-10)


# --- the update ---------------------------------------------------------------------------------
def test_the_first_update_only_corrects_and_ignores_the_command():
    x0 = np.array([0.02, 0.1, -0.03, 0.2])
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, x0=x0, P0=P0_XTH)
    z = np.array([0.035, -0.01])
    x1, P1, e1 = correct(x0, P0_XTH, z, C_XTH, RN_XTH, (1,))
    got = ekf.update(0.0, y_of(z), 100.0)
    np.testing.assert_allclose(got, x1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ekf.P, P1, rtol=1e-10, atol=1e-16)
    assert ekf.last_info["innovation[0]"] == pytest.approx(e1[0], abs=1e-15)
    assert ekf.last_info["innovation[2]"] == pytest.approx(e1[1], abs=1e-15)
    for i in range(4):
        assert ekf.last_info[f"xhat[{i}]"] == pytest.approx(x1[i], abs=1e-15)
    assert ekf.last_info["restarted"] == 0.0


@pytest.mark.parametrize("integrator, substeps", [("rk4", 1), ("semi-implicit", 2)])
def test_two_updates_are_the_predict_and_joseph_correct_written_out(integrator, substeps):
    x0 = np.array([0.02, 0.3, -0.03, 0.2])
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, x0=x0, P0=P0_XTH,
                               settings=EKFSettings(integrator=integrator, substeps=substeps))
    step, free = step_of(PLANT, integrator, substeps), step_of(FREE, integrator, substeps)
    z1, z2, u = np.array([0.035, -0.01]), np.array([0.04, -0.02]), 30.0
    x1, P1, _ = correct(x0, P0_XTH, z1, C_XTH, RN_XTH, (1,))
    xp, Pp = predict(step, free, x1, P1, u, np.array([[QN_FORCE]]))
    x2, P2, e2 = correct(xp, Pp, z2, C_XTH, RN_XTH, (1,))
    ekf.update(0.0, y_of(z1), 0.0)
    got = ekf.update(DT, y_of(z2), u)
    np.testing.assert_allclose(got, x2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ekf.P, P2, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose([ekf.last_info["innovation[0]"],
                                ekf.last_info["innovation[2]"]], e2, rtol=1e-6, atol=1e-12)
    assert ekf.last_info["restarted"] == 0.0
    # the covariance handed out is the symmetric matrix, as stored column-major
    np.testing.assert_allclose(ekf.P, ekf.P.T, rtol=0, atol=1e-15)


def test_a_full_process_noise_update_is_written_out():
    Q = np.diag([1e-6, 1e-3, 1e-6, 2e-3])
    x0 = np.array([0.02, 0.3, -0.03, 0.2])
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=Q, RN=RN_XTH, x0=x0, P0=P0_XTH)
    step = step_of(FREE)
    z1, z2 = np.array([0.035, -0.01]), np.array([0.04, -0.02])
    x1, P1, _ = correct(x0, P0_XTH, z1, C_XTH, RN_XTH, (1,))
    xp, Pp = predict(step, step, x1, P1, 5.0, Q, full_q=True)
    x2, P2, _ = correct(xp, Pp, z2, C_XTH, RN_XTH, (1,))
    ekf.update(0.0, y_of(z1))
    np.testing.assert_allclose(ekf.update(DT, y_of(z2), 5.0), x2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ekf.P, P2, rtol=1e-5, atol=1e-12)


def test_the_disturbance_update_is_written_out():
    qd, d0 = 9.0, 400.0
    x0 = np.array([0.02, 0.3, -0.03, 0.2, 0.0])
    P0 = np.zeros((5, 5))
    P0[:4, :4], P0[4, 4] = P0_XTH, d0
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, x0=x0[:4],
                               P0=P0_XTH, settings=EKFSettings(disturbance=True, QD=qd, D0=d0))
    step, free = step_of(PLANT), step_of(FREE)
    C = np.eye(5)[[0, 2]]
    z1, z2, u = np.array([0.035, -0.01]), np.array([0.04, -0.02]), 30.0
    x1, P1, _ = correct(x0, P0, z1, C, RN_XTH, (1,))
    # the augmented model by hand: s_next = Phi(s, u + d), d_next = d
    def aug(s, v):
        return np.append(step(s[:4], v + s[4]), s[4])

    def aug_free(s, v):
        return np.append(free(s[:4], v + s[4]), s[4])
    F = fd_jacobian(lambda s: aug(s, u), x1)
    F[:4, 4] = fd_jacobian(lambda s: aug_free(s, u), x1)[:4, 4]   # d's column: frictionless
    G = np.column_stack([fd_jacobian(lambda v: aug_free(x1, v[0]), [u])[:, 0], np.eye(5)[4]])
    Pp = F @ P1 @ F.T + G @ np.diag([QN_FORCE, qd]) @ G.T
    x2, P2, _ = correct(aug(x1, u), Pp, z2, C, RN_XTH, (1,))
    ekf.update(0.0, y_of(z1))
    got = ekf.update(DT, y_of(z2), u)
    np.testing.assert_allclose(got, x2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ekf.P, P2, rtol=1e-5, atol=1e-12)
    assert ekf.last_info["xhat[4]"] == pytest.approx(x2[4], rel=1e-6)


@pytest.mark.parametrize("theta_z, innovation", [
    (3.0, 3.0),                          # inside [-pi, pi): kept
    (3.3, 3.3 - 2 * math.pi),            # beyond pi: the short way, negative
    (-3.3, 2 * math.pi - 3.3),           # below -pi: the short way, positive
    (math.pi, -math.pi),                 # exactly pi: the half-open interval's lower end
    (7.0, 7.0 - 2 * math.pi),            # beyond a turn
])
def test_the_angle_innovation_is_wrapped_to_the_half_open_interval(theta_z, innovation):
    """From ``x0 = 0`` the innovation is the measurement itself, wrapped; the position's
    innovation (4 m, not an angle) is kept as it is."""
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    got = ekf.update(0.0, y_of([4.0, theta_z]))
    assert ekf.last_info["innovation[2]"] == pytest.approx(innovation, abs=1e-12)
    assert ekf.last_info["innovation[0]"] == 4.0
    K = P0_XTH @ C_XTH.T @ np.linalg.inv(C_XTH @ P0_XTH @ C_XTH.T + RN_XTH)
    np.testing.assert_allclose(got, K @ np.array([4.0, innovation]), rtol=1e-10, atol=1e-14)


def test_every_angle_of_a_mechanism_is_wrapped():
    """The Furuta pendulum's arm angle phi is an angle too: both innovations wrapped."""
    ekf = ExtendedKalmanFilter(FURUTA, dt=DT, RN=RN_XTH, P0=P0_XTH)
    ekf.update(0.0, y_of([3.5, -3.5]))
    assert ekf.last_info["innovation[0]"] == pytest.approx(3.5 - 2 * math.pi, abs=1e-12)
    assert ekf.last_info["innovation[2]"] == pytest.approx(2 * math.pi - 3.5, abs=1e-12)


def test_the_previous_command_is_saturated_at_the_force_limit():
    make = lambda: ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH,  # noqa: E731
                                        P0=P0_XTH, settings=EKFSettings(force_limit=15.0))
    z1, z2 = [0.01, 0.02], [0.012, 0.018]
    out = {}
    for u in (15.0, 40.0, -15.0, -40.0, 10.0):
        ekf = make()
        ekf.update(0.0, y_of(z1))
        out[u] = ekf.update(DT, y_of(z2), u)
    np.testing.assert_array_equal(out[40.0], out[15.0])
    np.testing.assert_array_equal(out[-40.0], out[-15.0])
    assert not np.array_equal(out[15.0], out[10.0])
    assert not np.array_equal(out[15.0], out[-15.0])
    ekf = make()
    with pytest.raises(TypeError, match="u_prev must be a real number, got str"):
        ekf.update(0.0, y_of(z1), "ten")


def test_reset_returns_to_x0_and_p0_and_the_next_update_only_corrects():
    x0 = np.array([0.02, 0.1, -0.03, 0.2])
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, x0=x0, P0=P0_XTH)
    for k in range(3):
        ekf.update(k * DT, y_of([0.01 * k, 0.02]), 5.0)
    ekf.reset()
    np.testing.assert_allclose(ekf.P, P0_XTH, rtol=1e-15)
    for i in range(4):
        assert ekf.last_info[f"xhat[{i}]"] == x0[i]
    assert ekf.last_info["innovation[0]"] == 0.0 and ekf.last_info["innovation[2]"] == 0.0
    assert ekf.last_info["restarted"] == 0.0
    d = np.sqrt(np.diag(P0_XTH))
    assert ekf.last_info["cov_condition"] == pytest.approx(
        np.linalg.cond(P0_XTH / np.outer(d, d)), rel=1e-9)
    z = np.array([0.035, -0.01])
    x1, P1, _ = correct(x0, P0_XTH, z, C_XTH, RN_XTH, (1,))
    np.testing.assert_allclose(ekf.update(0.5, y_of(z), 50.0), x1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ekf.P, P1, rtol=1e-10, atol=1e-16)


def test_the_default_previous_command_is_zero():
    """``update(t, y)`` predicts under no force: as ``u_prev=0.0``, not as 1 N (on the
    frictionless plant, where 1 N is not lost in a dead zone)."""
    make = lambda: ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH,  # noqa: E731
                                        P0=P0_XTH)
    got = []
    for u in (None, 0.0, 1.0):
        ekf = make()
        ekf.update(0.0, y_of([0.01, 0.02]))
        y = y_of([0.011, 0.021])
        got.append(ekf.update(DT, y) if u is None else ekf.update(DT, y, u))
    np.testing.assert_array_equal(got[0], got[1])
    assert not np.allclose(got[0], got[2], rtol=1e-9, atol=0.0)


def test_a_mechanisms_refused_measurement_names_its_own_output():
    ekf = ExtendedKalmanFilter(FURUTA, dt=DT)
    with pytest.raises(ValueError) as err:
        ekf.update(0.0, y_of([math.nan, 0.0]))
    assert str(err.value) == ("y: the measured output(s) phi must be finite and within "
                              "+-1e+150, got [nan, 0.0]")


def test_the_estimate_returned_is_a_copy():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    a = ekf.update(0.0, y_of([0.01, 0.02]))
    kept = a.copy()
    a[:] = 99.0
    b = ekf.update(DT, y_of([0.01, 0.02]))
    c = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    np.testing.assert_array_equal(c.update(0.0, y_of([0.01, 0.02])), kept)
    np.testing.assert_array_equal(c.update(DT, y_of([0.01, 0.02])), b)


def test_a_refused_measurement_leaves_the_filter_as_it_was():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    ekf.update(0.0, y_of([0.01, 0.02]))
    ekf.update(DT, y_of([0.01, 0.02]))
    P, info = ekf.P, dict(ekf.last_info)
    with pytest.raises(ValueError) as err:
        ekf.update(2 * DT, y_of([0.01, math.inf]))
    assert str(err.value) == ("y: the measured output(s) theta must be finite and within "
                              "+-1e+150, got [0.01, inf]")
    np.testing.assert_array_equal(ekf.P, P)
    assert dict(ekf.last_info) == info
    twin = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    twin.update(0.0, y_of([0.01, 0.02]))
    twin.update(DT, y_of([0.01, 0.02]))
    np.testing.assert_array_equal(ekf.update(3 * DT, y_of([0.0, 0.0])),
                                  twin.update(3 * DT, y_of([0.0, 0.0])))


# --- the restart ---------------------------------------------------------------------------------
def test_a_prediction_beyond_the_float_range_restarts_from_the_measurement():
    """theta_dot = 1e100 makes the step's centripetal term 1e198: beyond the +-1e150 range.
    The filter restarts at ``x0`` with the measured entries read from ``y`` (a zero
    innovation, so the estimate is that state) and the Joseph form of ``P0``."""
    x0 = np.array([0.0, 0.0, 0.0, 1e100])
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, x0=x0, P0=P0_XTH)
    ekf.update(0.0, y_of([0.0, 0.0]))
    assert ekf.last_info["restarted"] == 0.0
    z = np.array([0.25, -0.5])
    got = ekf.update(DT, y_of(z), 3.0)
    assert ekf.last_info["restarted"] == 1.0
    start = np.array([z[0], 0.0, z[1], 1e100])
    np.testing.assert_array_equal(got, start)
    _, P1, _ = correct(start, P0_XTH, z, C_XTH, RN_XTH, (1,))
    np.testing.assert_allclose(ekf.P, P1, rtol=1e-10, atol=1e-16)
    assert ekf.last_info["innovation[0]"] == 0.0 and ekf.last_info["innovation[2]"] == 0.0


def test_a_covariance_beyond_the_float_range_restarts_too():
    """An unmeasured cart speed of variance 1e200: the prediction and correction keep the
    state near 1 and its innovation at 0.02, while the corrected covariance's entries are
    the rounding residue of 1e200-sized terms (about 1e184, computed here with numpy the
    same way: ``P0 = diag(0.01, 1e200, 0.01, 0.01)``, one step), beyond the +-1e150 range:
    the covariance alone triggers the restart."""
    P0 = np.diag([1e-2, 1e200, 1e-2, 1e-2])
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=1.0, RN=RN_XTH, P0=P0)
    x1 = ekf.update(0.0, y_of([0.0, 0.0]))
    xp, Pp = predict(step_of(FREE), step_of(FREE), x1, ekf.P, 0.0, np.array([[1.0]]))
    x2, P2, e2 = correct(xp, Pp, np.array([0.01, 0.02]), C_XTH, RN_XTH, (1,))
    assert np.all(np.abs(x2) < 10.0) and np.all(np.abs(e2) < 0.1)
    assert np.max(np.abs(P2)) > 1e170
    got = ekf.update(DT, y_of([0.01, 0.02]))
    assert ekf.last_info["restarted"] == 1.0
    np.testing.assert_array_equal(got, [0.01, 0.0, 0.02, 0.0])


def test_a_state_beyond_the_float_range_restarts_alone():
    """An Euler step from theta = 0.5, theta_dot = 1e80 with covariances of 1e-200: the
    centripetal term ``m l theta_dot^2 sin(theta)`` puts the cart's speed near 1e157, beyond
    the +-1e150 range and still finite, while the covariance (``F``'s entries of the same
    size, squared, times 1e-200: about 1e114) stays inside it: the state alone triggers the
    restart."""
    x0 = np.array([0.0, 0.0, 0.5, 1e80])
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=1e-200, RN=RN_XTH, x0=x0,
                               P0=1e-200 * np.eye(4), settings=EKFSettings(integrator="euler"))
    x1 = ekf.update(0.0, y_of([0.0, 0.5]))
    xp, F, _ = ekf.predict(x1, 0.0)
    assert np.all(np.isfinite(xp)) and not np.all(np.abs(xp) <= 1e150)
    Pp = (F @ ekf.P) @ F.T
    assert np.all(np.isfinite(Pp)) and np.max(np.abs(Pp)) < 1e140
    got = ekf.update(DT, y_of([0.25, -0.5]))
    assert ekf.last_info["restarted"] == 1.0
    np.testing.assert_array_equal(got, [0.25, 0.0, -0.5, 1e80])


def test_a_negative_variance_restarts_the_filter():
    """A covariance whose cart-speed variance is -1 (a rounding residue's sign, set here by
    hand): x_dot is not measured, so the prediction and the correction leave it negative
    (computed below with the reference): the filter restarts from ``P0`` and the
    measurement, and says so. A variance of exactly zero is a covariance still (a state
    known exactly) and is kept."""
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    ekf.update(0.0, y_of([0.0, 0.0]))
    bad = ekf.P
    bad[1, 1] = -1.0
    xp, Pp = predict(step_of(FREE), step_of(FREE), ekf._x, bad, 0.0,
                     np.array([[QN_FORCE]]))
    _, P2, _ = correct(xp, Pp, np.array([0.01, 0.02]), C_XTH, RN_XTH, (1,))
    assert P2[1, 1] < 0.0                            # the reference keeps the sign
    ekf._Pk = bad.ravel(order="F").copy()
    got = ekf.update(DT, y_of([0.01, 0.02]))
    assert ekf.last_info["restarted"] == 1.0
    np.testing.assert_array_equal(got, [0.01, 0.0, 0.02, 0.0])
    assert np.all(np.diag(ekf.P) > 0.0)
    zero = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=np.diag([0.0, 1e-6, 1e-6, 1e-6]),
                                RN=RN_XTH, P0=np.diag([0.0, 1e-2, 1e-2, 1e-2]))
    for k in range(3):
        zero.update(k * DT, y_of([0.0, 0.0]))
        assert zero.last_info["restarted"] == 0.0


def test_a_healthy_run_after_a_restart_is_not_marked():
    ekf = ExtendedKalmanFilter(FREE, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    for k in range(5):
        ekf.update(k * DT, y_of([0.001 * k, 0.002 * k]), 1.0)
        assert ekf.last_info["restarted"] == 0.0


# --- the conditioning --------------------------------------------------------------------------
def test_the_correlation_condition_by_hand():
    """A 2 x 2 correlation matrix [[1, r], [r, 1]] has the eigenvalues 1 -+ r: condition
    (1 + r) / (1 - r); variances below 1 do not change it; a zero variance or a perfect
    correlation make it infinite."""
    cond = ekf_module._correlation_condition
    P = np.array([[0.25, 0.5 * 0.5 * 0.2], [0.5 * 0.5 * 0.2, 0.04]])     # r = 0.5
    assert cond(P.ravel(), 2) == pytest.approx(3.0, rel=1e-12)
    P = np.array([[4.0, 0.6 * 2 * 3], [0.6 * 2 * 3, 9.0]])               # r = 0.6
    assert cond(P.ravel(), 2) == pytest.approx(4.0, rel=1e-12)
    assert cond(np.diag([0.01, 0.04]).ravel(), 2) == 1.0
    assert cond(np.diag([0.0, 0.04]).ravel(), 2) == math.inf
    assert cond(np.diag([0.04, 0.0]).ravel(), 2) == math.inf
    assert cond(np.array([1.0, 1.0, 1.0, 1.0]), 2) == math.inf    # r = 1: eigenvalues 0, 2
    with warnings.catch_warnings():                  # a negative or NaN variance: no sqrt
        warnings.simplefilter("error")
        assert cond(np.diag([-1e-18, 0.04]).ravel(), 2) == math.inf
        assert cond(np.diag([0.04, math.nan]).ravel(), 2) == math.inf
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH,
                               P0=np.diag([0.0, 1.0, 1e-2, 1.0]))
    assert ekf.last_info["cov_condition"] == math.inf


def test_a_perfect_correlation_is_infinitely_ill_conditioned_without_a_warning():
    """The all-ones correlation matrix is singular: its smallest eigenvalue is 0 in exact
    arithmetic, computed as 0 (2 x 2) or a rounding error of either sign (3 x 3, about
    -6e-16 with LAPACK here). The condition is infinite (or, for a positive rounding error,
    beyond 1e15), never negative, and no division by zero warns."""
    cond = ekf_module._correlation_condition
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cond(np.outer([0.3, 0.7], [0.3, 0.7]).ravel(), 2) == math.inf
        c3 = cond(np.outer([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]).ravel(), 3)
    assert c3 == math.inf or c3 > 1e15


def test_the_condition_is_reported_after_each_update():
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT, QN=QN_FORCE, RN=RN_XTH, P0=P0_XTH)
    for k in range(2):
        ekf.update(k * DT, y_of([0.01, 0.02]), 1.0)
        P = ekf.P
        d = np.sqrt(np.diag(P))
        assert ekf.last_info["cov_condition"] == pytest.approx(
            np.linalg.cond(P / np.outer(d, d)), rel=1e-9)


def test_a_full_state_sensor_reads_and_corrects_every_entry():
    ekf = ExtendedKalmanFilter(PLANT, FULL_STATE, DT, QN=QN_FORCE, RN=np.diag([1e-4] * 4),
                               P0=P0_XTH)
    assert ekf.reads == ("x", "x_dot", "theta", "theta_dot")
    z = np.array([0.01, -0.2, 3.3, 0.4])
    got = ekf.update(0.0, z)
    x1, _, _ = correct(np.zeros(4), P0_XTH, z, np.eye(4), np.diag([1e-4] * 4), (2,))
    np.testing.assert_allclose(got, x1, rtol=1e-10, atol=1e-14)
    assert ekf.last_info["innovation[2]"] == pytest.approx(3.3 - 2 * math.pi, abs=1e-12)
    assert ekf.last_info["innovation[1]"] == pytest.approx(-0.2, abs=1e-15)
