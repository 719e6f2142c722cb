"""LQR: gains vs scipy's Riccati solvers, closed-loop stability, both rollout paths, the
paper's 45 degree start with and without the dead zone, integral action, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from analysis import (BatchSettings,
    compute_metrics,
    simulate,
    simulate_feedback_batch,
    simulate_pid_batch,
)
from controllers import LQR
from plant import CTMS, GYM, PAPER, CartPole, Loop

from .reference import linear_model

PRESETS = {"paper": PAPER, "ctms": CTMS, "gym": GYM}
PAPER_RMSE_GAINS = (-308.08, -63.55, -94.96)
S45 = [0.0, 0.0, math.pi / 4, 0.0]


def zoh(A, B, dt):
    n = A.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = A
    big[:n, n:] = B
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


Q_TEST = np.diag([3.0, 0.5, 20.0, 1.0])
R_TEST = 0.01


@pytest.mark.parametrize("name", PRESETS)
def test_continuous_gain_equals_the_riccati_solution(name):
    p = PRESETS[name]
    A, B = linear_model(p)
    for q, r in ((Q_TEST, R_TEST), (None, None)):
        lqr = LQR(CartPole(p), q, r)
        qq, rr = lqr.Q, lqr.R                       # the defaults when None
        P = solve_continuous_are(A, B, qq, rr)
        K = np.linalg.solve(rr, B.T @ P)
        np.testing.assert_allclose(lqr.K, K, rtol=1e-8)
        np.testing.assert_allclose(lqr.S, P, rtol=1e-8)
        eig = np.linalg.eigvals(A - B @ K)
        assert np.all(eig.real < 0)
        np.testing.assert_allclose(np.sort_complex(lqr.closed_loop_poles), np.sort_complex(eig),
                                   rtol=1e-8)


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.02])
def test_discrete_gain_equals_the_discrete_riccati_solution(dt):
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, dt)
    lqr = LQR(CartPole(PAPER), Q_TEST, R_TEST, dt=dt)
    P = solve_discrete_are(Ad, Bd, Q_TEST, R_TEST)
    K = np.linalg.solve(R_TEST + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(lqr.K, K, rtol=1e-7)
    assert lqr.dt == dt
    assert np.all(np.abs(np.linalg.eigvals(Ad - Bd @ K)) < 1)


@pytest.mark.parametrize("dt", [None, 0.01])
def test_integral_action_gain_equals_the_augmented_riccati_solution(dt):
    A, B = linear_model(PAPER)
    qi = 7.0
    if dt is None:
        Aa = np.block([[A, np.zeros((4, 1))], [np.eye(1, 4), np.zeros((1, 1))]])
        Ba = np.vstack([B, [[0.0]]])
    else:
        Ad, Bd = zoh(A, B, dt)
        Aa = np.block([[Ad, np.zeros((4, 1))], [dt * np.eye(1, 4), np.ones((1, 1))]])
        Ba = np.vstack([Bd, [[0.0]]])
    Qa = np.diag([*np.diag(Q_TEST), qi])
    lqr = LQR(CartPole(PAPER), Q_TEST, R_TEST, dt=dt, integral_action=True, integral_weight=qi)
    np.testing.assert_allclose(lqr.design_matrices[0], Aa, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(lqr.design_matrices[1], Ba, rtol=1e-10, atol=1e-14)
    if dt is None:
        P = solve_continuous_are(Aa, Ba, Qa, R_TEST)
        K = Ba.T @ P / R_TEST
    else:
        P = solve_discrete_are(Aa, Ba, Qa, R_TEST)
        K = np.linalg.solve(R_TEST + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
    np.testing.assert_allclose(lqr.gain, K, rtol=1e-7)
    np.testing.assert_allclose(lqr.K, K[:, :4], rtol=1e-7)
    assert lqr.integral_gain == pytest.approx(K[0, 4], rel=1e-7)


def test_law_is_u_equals_minus_k_s_saturated():
    lqr = LQR(CartPole(PAPER), Q_TEST, R_TEST)
    K = lqr.K[0]
    rng = np.random.default_rng(4)
    for s in rng.normal(scale=0.05, size=(20, 4)):
        u = -float(K @ s)
        assert lqr(0.0, s) == pytest.approx(min(max(u, -500.0), 500.0), rel=1e-14)
        assert lqr.last_info["u_unsat"] == pytest.approx(u, rel=1e-14)
    # the angle deviation is wrapped: a full turn is the same state
    s = np.array([0.01, 0.0, 0.02, 0.0])
    assert lqr(0.0, s + [0, 0, 2 * math.pi, 0]) == pytest.approx(lqr(0.0, s), rel=1e-12)
    assert lqr(0.0, [0, 0, 3.0, 0]) == (-500.0 if K[2] > 0 else 500.0)   # saturated


def test_s_ref_moves_the_cart_to_the_reference():
    plant = CartPole(PAPER).with_params(friction="none")
    lqr = LQR(plant, s_ref=[1.0, 0, 0, 0])
    tr = simulate(plant, lqr, [0, 0, 0, 0], 20.0)
    assert tr.s[-1, 0] == pytest.approx(1.0, abs=1e-6)
    assert abs(tr.s[-1, 2]) < 1e-7


@pytest.mark.parametrize("friction", ["paper", "none"])
@pytest.mark.parametrize("dt", [None, 0.01])
def test_fused_fast_path_and_generic_harness_agree(friction, dt):
    plant = CartPole(PAPER).with_params(friction=friction)
    lqr = LQR(plant, dt=dt)
    tr = simulate(plant, lqr, S45, 10.0)
    args = lqr.feedback_args()
    fast = simulate_feedback_batch(plant, args["K"], S45, 10.0, s_ref=args["s_ref"],
                                   u_ref=args["u_ref"], controller_dt=args["controller_dt"])
    ft = fast.trajectory(0)
    # the same law, term by term, and the same compiled physics: identical to the bit
    np.testing.assert_array_equal(ft.s, tr.s)
    np.testing.assert_array_equal(ft.u, tr.u)


def test_balances_the_paper_plant_from_45_degrees_and_returns_the_cart():
    plant = CartPole(PAPER)
    lqr = LQR(plant)
    tr = simulate(plant, lqr, S45, 15.0)
    m = compute_metrics(tr)
    assert tr.completed
    assert m.peak_force <= PAPER.force_limit
    assert abs(m.final_theta) < 1e-6 and abs(m.final_cart_speed) < 1e-6
    # The dead zone: while |K s| < mu (M+m) g the cart gets no force. The trajectory reaches
    # the rest state from the side where force is applied, where the net force is the LQR law
    # shifted by the dead zone, so it stops exactly where -K_x x = +-mu (M+m) g.
    stop = PAPER.mu * (PAPER.M + PAPER.m) * PAPER.g / abs(lqr.K[0, 0])
    assert abs(m.final_cart_position) == pytest.approx(stop, rel=1e-4)
    assert abs(m.final_cart_position) <= 0.11
    # frictionless, the same controller returns the cart to 0
    free = simulate(plant.with_params(friction="none"), lqr, S45, 15.0)
    assert abs(free.s[-1, 0]) < 1e-6
    # ... whereas the paper's PID balances the rod but lets the cart run away
    pid = simulate_pid_batch(plant, PAPER_RMSE_GAINS, S45, 15.0,
                             settings=BatchSettings(record=False))
    assert pid.completed[0] and abs(pid.final_state[0, 2]) < 1e-6
    assert abs(pid.final_state[0, 0]) > 10.0
    assert abs(pid.final_state[0, 1]) > 1.0


def test_integral_action_rejects_a_constant_push():
    plant = CartPole(PAPER).with_params(friction="none")
    push = 20.0
    plain = simulate(plant, LQR(plant), [0, 0, 0, 0], 40.0, loop=Loop(disturbance=lambda t: push))
    lqr_i = LQR(plant, integral_action=True)
    integ = simulate(plant, lqr_i, [0, 0, 0, 0], 40.0, loop=Loop(disturbance=lambda t: push))
    # without integral: at rest u = -K_x x must cancel the push, x = push / K_x
    assert plain.s[-1, 0] == pytest.approx(push / LQR(plant).K[0, 0], rel=1e-4)
    assert abs(integ.s[-1, 0]) < 1e-4
    assert integ.info["integral"][-1] == pytest.approx(push / lqr_i.integral_gain, rel=1e-3)


def test_integral_state_resets_and_info_is_read_only():
    lqr = LQR(CartPole(PAPER), integral_action=True)
    s = np.array([0.2, 0.0, 0.0, 0.0])
    first = [lqr(k * 1e-3, s) for k in range(5)]
    assert lqr.last_info["integral"] == pytest.approx(4e-3 * 0.2, rel=1e-12)
    lqr.reset()
    assert lqr.last_info["integral"] == 0.0
    assert [lqr(k * 1e-3, s) for k in range(5)] == first
    with pytest.raises(TypeError):
        lqr.last_info["u_unsat"] = 0.0
    with pytest.raises(AttributeError):
        lqr.K = np.zeros((1, 4))
    with pytest.raises(ValueError):
        lqr.K[0, 0] = 1.0
    with pytest.raises(ValueError, match="integral_action"):
        lqr.feedback_args()


def test_importing_the_controllers_does_not_import_python_control():
    """python-control is imported when an LQR is designed, not by ``import controllers``
    (every PID user and the fused fast path would pay its import time)."""
    import subprocess
    import sys

    code = "import sys, controllers, analysis; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"


def test_bad_input():
    plant = CartPole(PAPER)
    with pytest.raises(ValueError, match="Q"):
        LQR(plant, Q=np.ones((4, 3)))
    with pytest.raises(ValueError, match="Q"):
        LQR(plant, Q=np.eye(3))
    with pytest.raises(ValueError, match="Q"):
        LQR(plant, Q=np.diag([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="Q"):
        LQR(plant, Q=[[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    with pytest.raises(ValueError, match="R"):
        LQR(plant, R=0.0)
    with pytest.raises(ValueError, match="R"):
        LQR(plant, R=-1.0)
    with pytest.raises(ValueError, match="R"):
        LQR(plant, R=np.eye(2))
    with pytest.raises(ValueError, match="dt"):
        LQR(plant, dt=-0.01)
    with pytest.raises(ValueError, match="s_ref"):
        LQR(plant, s_ref=[0, 0, 0.3, 0])
    with pytest.raises(ValueError, match="s_ref"):
        LQR(plant, s_ref=[0, 0, 0])
    with pytest.raises(ValueError, match="integral_weight"):
        LQR(plant, integral_action=True, integral_weight=0.0)
    with pytest.raises(TypeError, match="plant"):
        LQR(PAPER)
    with pytest.raises(ValueError, match="Q, R"):
        LQR(plant, Q=np.zeros((4, 4)))           # theta unobservable in the cost


def test_integral_action_hunts_against_the_dead_zone():
    """A documented limitation: under the paper's dead zone the integral keeps pushing the
    command through the dead band, so the cart never comes to rest (a limit cycle)."""
    plant = CartPole(PAPER)
    tr = simulate(plant, LQR(plant, integral_action=True), [0, 0, math.pi / 6, 0], 30.0)
    last = tr.s[-5000:]
    assert tr.completed and np.abs(last[:, 2]).max() < 0.1          # balanced ...
    assert np.ptp(last[:, 0]) > 0.01                               # ... but the cart hunts
    assert np.abs(last[:, 0]).max() < 0.5


def test_defaults_that_leave_the_float_range_are_a_value_error():
    """The reported shape: g = 1e-300 underflowed u_max**2 and raised ZeroDivisionError."""
    import warnings

    from controllers.lqr import default_weights
    from plant import PlantParams

    with pytest.raises(ValueError, match="plant parameters"):
        default_weights(PlantParams(g=1e-300))
    with pytest.raises(ValueError, match="plant parameters"):
        default_weights(PlantParams(g=1e300))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="Q, R"):
            LQR(CartPole(PlantParams(g=1e-300)), np.zeros((4, 4)), 1.0, dt=None,
                integral_action=True, integral_weight=np.uint8(200))
    # the defaults of a normal plant are unchanged: Bryson's rule by hand
    q, r, qi = default_weights(PAPER)
    assert r[0, 0] == pytest.approx(1.0 / (0.3 * 10.0 * 9.8) ** 2, rel=1e-15)
    assert qi == pytest.approx(1.0 / (0.1 * 1.0) ** 2, rel=1e-15)


def test_the_integral_accumulates_the_previous_samples_error():
    """The discrete augmented model is ``z[k+1] = z[k] + dt e[k]``: at sample k the law
    uses ``z[k] = dt (e[0] + ... + e[k-1])``, not the current error. A changing state shows
    the order (a constant one cannot): the expected forces are written out here."""
    dt = 0.01
    lqr = LQR(CartPole(PAPER), dt=dt, integral_action=True)
    K, ki = np.asarray(lqr.K)[0], lqr.integral_gain
    errors = [0.01, 0.03, -0.02, 0.05, 0.04]            # cart positions, x_ref = 0
    z, expected_u, expected_z = 0.0, [], []
    for k, e in enumerate(errors):
        if k > 0:
            z += dt * errors[k - 1]
        s = np.array([e, 0.1 * k, 0.001 * k, -0.002 * k])
        expected_z.append(z)
        expected_u.append(-(K @ s) - ki * z)
    got_u, got_z = [], []
    for k, e in enumerate(errors):
        got_u.append(lqr(k * dt, [e, 0.1 * k, 0.001 * k, -0.002 * k]))
        got_z.append(lqr.last_info["integral"])
    assert max(abs(u) for u in expected_u) < PAPER.force_limit      # no clamping here
    np.testing.assert_allclose(got_z, expected_z, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got_u, expected_u, rtol=1e-12, atol=1e-12)
    # the current-error order would give z[1] = dt (e0 + e1) = 4e-4, not dt e0 = 1e-4
    assert got_z[1] == pytest.approx(1e-4, rel=1e-12)
