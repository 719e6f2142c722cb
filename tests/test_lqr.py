"""LQR: gains vs scipy's Riccati solvers, closed-loop stability, both rollout paths, the
paper's 45 degree start with and without the dead zone, integral action, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are, solve_discrete_are

from analysis import (BatchSettings,
    compute_metrics,
    simulate,
    simulate_feedback_batch,
    simulate_pid_batch,
)
from controllers import LQR
from plant import CTMS, GYM, PAPER, CartPole, Loop

from .reference import linear_model, zoh

PRESETS = {"paper": PAPER, "ctms": CTMS, "gym": GYM}
PAPER_RMSE_GAINS = (-308.08, -63.55, -94.96)
S45 = [0.0, 0.0, math.pi / 4, 0.0]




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


def test_integral_action_loses_the_rod_from_the_papers_45_degrees():
    """The other documented limitation: from the paper's 45 degrees the integral action's
    larger gains saturate the first swing, and the rod goes over, where the LQR without it
    balances from the same start."""
    plant = CartPole(PAPER)
    s0 = [0, 0, math.pi / 4, 0]
    with_integral = simulate(plant, LQR(plant, integral_action=True), s0, 15.0)
    without = simulate(plant, LQR(plant), s0, 15.0)
    assert np.abs(with_integral.s[:, 2]).max() > math.pi            # over the top
    assert np.abs(without.s[:, 2]).max() <= math.pi / 4 + 1e-9
    assert np.abs(without.s[-1000:, 2]).max() < 0.01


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


# --- refusals by their exact words, the weights' tolerances, the seams ------------------------
PLANT = CartPole(PAPER)


@pytest.mark.parametrize("kw, exc, message", [
    ({"Q": "a"}, ValueError, r"^Q must be a square \(4, 4\) matrix of real numbers, got 'a'$"),
    ({"Q": np.ones((2, 2, 2))}, ValueError,
     r"^Q must be a square \(4, 4\) matrix \(or 4 diagonal entries\), got shape \(2, 2, 2\)$"),
    ({"Q": np.ones((4, 3))}, ValueError,
     r"^Q must be a square \(4, 4\) matrix \(or 4 diagonal entries\), got shape \(4, 3\)$"),
    ({"Q": np.ones(3)}, ValueError,
     r"^Q must be a square \(4, 4\) matrix \(or 4 diagonal entries\), got shape \(3,\)$"),
    ({"Q": np.eye(3)}, ValueError,
     r"^Q must be \(4, 4\) for the state \[x, x_dot, theta, theta_dot\], got shape \(3, 3\)$"),
    ({"Q": np.diag([1.0, math.inf, 1.0, 1.0])}, ValueError, r"^Q must be finite$"),
    ({"Q": np.diag([1.0, math.nan, 1.0, 1.0])}, ValueError, r"^Q must be finite$"),
    ({"Q": np.full((4, 4), 1e308)}, ValueError,
     r"^Q must be a positive semi-definite matrix of moderate size \(.+\)$"),
    ({"Q": np.diag([1.0, -1e-3, 1.0, 1.0])}, ValueError,
     r"^Q must be positive semi-definite, its smallest eigenvalue is -0\.001$"),
    ({"R": "a"}, ValueError, r"^R must be a positive number or a \(1, 1\) matrix, got 'a'$"),
    ({"R": [1.0, 2.0]}, ValueError,
     r"^R must be a positive number or a \(1, 1\) matrix \(one input\), got shape \(2,\)$"),
    ({"R": np.ones((1, 1, 1))}, ValueError,
     r"^R must be a positive number or a \(1, 1\) matrix \(one input\), got shape \(1, 1, 1\)$"),
    ({"R": math.nan}, ValueError, r"^R must be positive definite \(> 0\), got nan$"),
    ({"R": math.inf}, ValueError, r"^R must be positive definite \(> 0\), got inf$"),
    ({"R": 0.0}, ValueError, r"^R must be positive definite \(> 0\), got 0\.0$"),
    ({"Q": np.zeros((4, 4))}, ValueError,
     r"^Q, R: the LQR closed loop is not asymptotically stable \(poles .+\); Q must weight "
     r"every state whose mode is not stable by itself, e.g\. the cart position$"),
    ({"s_ref": [0.0, 0.0, 0.3, 0.0]}, ValueError, r"^s_ref must be an equilibrium: "),
    ({"integral_action": "yes"}, TypeError, r"^integral_action must be True or False"),
    ({"friction_compensation": 1}, TypeError, r"^friction_compensation must be True or False"),
])
def test_the_lqr_refuses_bad_input_by_its_exact_words(kw, exc, message):
    with pytest.raises(exc, match=message):
        LQR(PLANT, **kw)


def test_q_is_symmetric_within_a_relative_tolerance_and_made_exactly_symmetric():
    """An asymmetry of 0.5 in entries of size 2 is refused (relative or absolute alike); one
    of 1e-14 is rounding, accepted, and Q is stored as (Q + Q^T) / 2; a negative eigenvalue
    of -1e-13 next to eigenvalues of 20 is rounding too (the bound is 1e-12 of the largest)."""
    q = np.array(Q_TEST)
    q[0, 1], q[1, 0] = 2.0, 1.5
    with pytest.raises(ValueError, match="^Q must be symmetric$"):
        LQR(PLANT, q, R_TEST)
    q = np.array(Q_TEST)
    q[0, 1], q[1, 0] = 0.3 + 1e-14, 0.3
    lqr = LQR(PLANT, q, R_TEST)
    assert lqr.Q[0, 1] == lqr.Q[1, 0] == pytest.approx(0.3 + 5e-15, abs=1e-16)
    # the bounds: 1e-12 relative plus 1e-12 of the largest entry (20) absolute, 2.03e-11 here
    for upper, lower, accepted in ((0.3 + 1e-12, 0.3, True),       # within both
                                   (0.3 * (1 + 1e-7), 0.3, False),   # 3e-8: beyond
                                   (3e-9, 0.0, False),               # beyond the absolute
                                   (1.5e-11, 0.0, True)):            # within the absolute
        q = np.array(Q_TEST)
        q[0, 1], q[1, 0] = upper, lower
        if accepted:
            assert LQR(PLANT, q, R_TEST).Q[0, 1] == pytest.approx((upper + lower) / 2,
                                                                  rel=1e-15, abs=1e-25)
        else:
            with pytest.raises(ValueError, match="^Q must be symmetric$"):
                LQR(PLANT, q, R_TEST)
    assert LQR(PLANT, np.diag([3.0, 0.5, 20.0, -1e-13]), R_TEST).Q[3, 3] == -1e-13
    with pytest.raises(ValueError, match="positive semi-definite"):
        LQR(PLANT, np.diag([3.0, 0.5, 20.0, -1e-10]), R_TEST)
    # with every entry and eigenvalue below 1 the bounds are 1e-12 themselves: an asymmetry
    # of 1.5e-12 is refused, a smallest eigenvalue of exactly -1e-12 accepted (the bound is
    # strict), one of -1.5e-12 refused
    q = np.eye(4)
    q[0, 1] = 1.5e-12
    with pytest.raises(ValueError, match="^Q must be symmetric$"):
        LQR(PLANT, q, R_TEST)
    assert LQR(PLANT, np.diag([1.0, -1e-12, 1.0, 1.0]), R_TEST).Q[1, 1] == -1e-12
    with pytest.raises(ValueError, match=r"^Q must be positive semi-definite, its smallest "
                                         r"eigenvalue is -1\.5e-12$"):
        LQR(PLANT, np.diag([1.0, -1.5e-12, 1.0, 1.0]), R_TEST)
    # four diagonal entries are the diagonal matrix; a (1, 1) R is the number
    a, b = LQR(PLANT, np.diag(Q_TEST), [[R_TEST]]), LQR(PLANT, Q_TEST, R_TEST)
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.Q, Q_TEST)
    assert a.R.shape == (1, 1) and a.R[0, 0] == R_TEST


def test_augment_integral_by_hand():
    """Continuous ``z' = x``: a row (1, 0, 0, 0, 0); discrete ``z+ = z + dt x``: a row
    (dt, 0, 0, 0, 1); B gains a zero row."""
    from controllers.lqr import augment_integral

    A = np.arange(16.0).reshape(4, 4)
    B = np.array([[1.0], [2.0], [3.0], [4.0]])
    Ac, Bc = augment_integral(A, B)
    np.testing.assert_array_equal(Ac[:4, :4], A)
    np.testing.assert_array_equal(Ac[:4, 4], 0.0)
    np.testing.assert_array_equal(Ac[4], [1.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(Bc, [[1.0], [2.0], [3.0], [4.0], [0.0]])
    Ad, Bd = augment_integral(A, B, dt=0.01)
    np.testing.assert_array_equal(Ad[4], [0.01, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(Ad[:4], Ac[:4])
    np.testing.assert_array_equal(Bd, Bc)


def test_repr_names_the_plant_the_design_and_the_options():
    """K as the continuous Riccati solution gives it, rounded to 4 decimals."""
    A, B = linear_model(PAPER)
    K = np.linalg.solve([[R_TEST]], B.T @ solve_continuous_are(A, B, Q_TEST, R_TEST))
    assert repr(LQR(PLANT, Q_TEST, R_TEST)) == \
        f"LQR(paper, continuous, K={np.round(K, 4).tolist()})"
    assert repr(LQR(PLANT, Q_TEST, R_TEST, dt=0.01)).startswith("LQR(paper, dt=0.01, K=[[")
    assert repr(LQR(PLANT, Q_TEST, R_TEST, integral_action=True)).endswith(
        "]], integral_action=True)")
    assert repr(LQR(PLANT, Q_TEST, R_TEST, friction_compensation=True)).endswith(
        "]], friction_compensation=True)")
    assert repr(LQR(CartPole(CTMS), Q_TEST, R_TEST)).startswith("LQR(ctms, continuous, K=")


def test_feedback_args_reproduce_the_static_law_and_refuse_what_it_cannot_run():
    lqr = LQR(PLANT, Q_TEST, R_TEST, dt=0.02, s_ref=[0.5, 0.0, 0.0, 0.0])
    args = lqr.feedback_args()
    assert set(args) == {"K", "s_ref", "u_ref", "controller_dt"}
    np.testing.assert_array_equal(args["K"], lqr.K)
    np.testing.assert_array_equal(args["s_ref"], [0.5, 0.0, 0.0, 0.0])
    assert args["u_ref"] == 0.0 and args["controller_dt"] == 0.02
    assert LQR(PLANT, Q_TEST, R_TEST).feedback_args()["controller_dt"] is None
    with pytest.raises(ValueError, match=r"^integral_action: the fused fast path runs static "
                                         r"state feedback only; use analysis\.simulate for "
                                         r"this LQR$"):
        LQR(PLANT, integral_action=True).feedback_args()
    with pytest.raises(ValueError, match=r"^friction_compensation: simulate_feedback_batch runs "
                                         r"linear state feedback only; use "
                                         r"analysis\.rollout_batch for this LQR$"):
        LQR(PLANT, friction_compensation=True).feedback_args()


def test_the_compiled_law_and_the_linear_loop_carry_the_design():
    """The compiled law's options by name (the reference, the force limit, the paper's dead
    zone mu (M+m) g = 29.4 N under compensation), one call of it by hand; the loop's gain,
    reference, sample time, integral gain and label."""
    from controllers.lqr import LAW_OPTIONS, state_feedback_law

    lqr = LQR(PLANT, Q_TEST, R_TEST, dt=0.02, s_ref=[0.5, 0.0, 0.0, 0.0],
              friction_compensation=True)
    law = lqr.compiled_law()
    assert law.law is state_feedback_law and law.sample_time == 0.02
    np.testing.assert_array_equal(law.gains, lqr.K[0])
    opts = dict(zip(LAW_OPTIONS, law.options))
    assert (opts["x_ref"], opts["x_dot_ref"], opts["theta_ref"], opts["theta_dot_ref"],
            opts["u_ref"], opts["force_limit"]) == (0.5, 0.0, 0.0, 0.0, 0.0, 500.0)
    assert opts["friction_force"] == pytest.approx(0.3 * 10.0 * 9.8, rel=1e-15)
    K = lqr.K[0]
    s = (0.6, 0.1, 0.01, -0.02)
    net = -(K[0] * 0.1 + K[1] * 0.1 + K[2] * 0.01 + K[3] * -0.02)
    u, _ = law.law(0.0, *s, tuple(law.gains), tuple(law.options), (0.0,))
    assert u == pytest.approx(min(max(net + math.copysign(29.4, net), -500.0), 500.0),
                              rel=1e-12)
    assert lqr(0.0, s) == pytest.approx(u, rel=1e-12)
    assert LQR(PLANT, integral_action=True).compiled_law() is None
    loop = LQR(PLANT, Q_TEST, R_TEST, dt=0.02).linear_loop()
    np.testing.assert_array_equal(loop.K, LQR(PLANT, Q_TEST, R_TEST, dt=0.02).K)
    np.testing.assert_array_equal(loop.s_ref, np.zeros(4))
    assert loop.dt == 0.02 and loop.integral_gain is None
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, 0.02)
    P = solve_discrete_are(Ad, Bd, Q_TEST, R_TEST)
    K = np.linalg.solve(R_TEST + Bd.T @ P @ Bd, Bd.T @ P @ Ad)[0]
    # four decimals (numpy pads the columns to one width: compared with single spaces)
    assert " ".join(loop.label.split()) == \
        f"LQR(K=[{', '.join(f'{v:.4f}'.rstrip('0') for v in K)}], dt=0.02)"
    cont = LQR(PLANT, Q_TEST, R_TEST).linear_loop()
    assert cont.dt is None and cont.label.endswith("])")
    integ = LQR(PLANT, Q_TEST, R_TEST, integral_action=True, integral_weight=7.0)
    assert integ.linear_loop().integral_gain == integ.integral_gain != 0.0
    with pytest.raises(ValueError, match="^derivative_filter applies to a PID controller only$"):
        LQR(PLANT).linear_loop(derivative_filter=10.0)


def test_the_call_refuses_a_state_that_is_not_four_finite_numbers():
    lqr = LQR(PLANT)
    with pytest.raises(ValueError, match=r"^s must be a state vector of 4 real numbers, got "
                                         r"\[1, 2, 3\]$"):
        lqr(0.0, [1, 2, 3])
    with pytest.raises(ValueError, match=r"^s must be a state vector of 4 real numbers, got "
                                         r"'abcd'$"):
        lqr(0.0, "abcd")
    with pytest.raises(ValueError, match=r"^s must be finite, got \[1\.0, 2\.0, nan, 0\.0\]$"):
        lqr(0.0, [1, 2, math.nan, 0])
    with pytest.raises(TypeError, match="^t must be a real number"):
        LQR(PLANT, integral_action=True)("a", [0.0, 0.0, 0.0, 0.0])


def test_the_integral_is_clamped_only_when_it_would_push_deeper_into_saturation():
    """A continuous design sampled at 1 s, the cart 2 m off with the rod upright: the static
    law asks |K_x| 2 m, beyond the 500 N limit, so a step that would grow the integral's push
    is skipped; one that brings the command back towards the limit is taken. Expected values
    written out from z += h e_prev (h the time since the last call) and u = -K s - k_i z."""
    lqr = LQR(PLANT, integral_action=True)
    K, ki = lqr.K[0], lqr.integral_gain
    assert K[0] < -500.0 / 2.0 and ki < 0.0       # -K_x 2 m beyond +500 N; k_i pushes along
    zs, raws = [], []
    for t, x in ((0.0, 2.0), (1.0, 2.0), (2.0, -2.0), (3.0, -2.0)):
        assert abs(lqr(t, [x, 0.0, 0.0, 0.0])) == 500.0
        zs.append(lqr.last_info["integral"])
        raws.append(lqr.last_info["u_unsat"])
    # t = 1: z would be 2 and push from -2 K_x further out: skipped; t = 2: z = 2 brings the
    # command from -(-2 K_x) towards 0: taken; t = 3: back to 0 would push deeper: skipped
    assert zs == [0.0, 0.0, 2.0, 2.0]
    assert raws == pytest.approx([-2.0 * K[0], -2.0 * K[0], 2.0 * K[0] - 2.0 * ki,
                                  2.0 * K[0] - 2.0 * ki], rel=1e-12)
    lqr.reset()
    near = [0.01, 0.0, 0.0, 0.0]
    lqr(0.0, near)
    u = lqr(1.0, near)     # z = 0.01, |u| well inside the limit: integrated
    assert lqr.last_info["integral"] == pytest.approx(0.01, rel=1e-15)
    assert u == pytest.approx(-K[0] * 0.01 - ki * 0.01, rel=1e-12)
    lqr(3.0, near)         # h = 3 - 1 = 2 s of the previous error
    assert lqr.last_info["integral"] == pytest.approx(0.01 + 2 * 0.01, rel=1e-15)
    lqr.reset()
    assert (lqr.last_info["u_unsat"], lqr.last_info["integral"]) == (0.0, 0.0)
    lqr(5.0, near)         # after a reset: the first sample integrates nothing
    assert lqr.last_info["integral"] == 0.0


# --- the LQR on a mechanism ----------------------------------------------------------------
def test_the_lqr_on_a_mechanism_refuses_by_its_exact_words():
    """What a mechanism's LQR cannot take is refused by name: integral action where the
    input acts on an angle (the Furuta arm), friction compensation (no dry friction), and
    flags that are not booleans, checked before they are refused. Either weight alone is
    completed by the default (its own scales), so a missing one is no refusal."""
    from controllers.lqr import default_weights
    from plant.mechanisms import double_cart_pole, furuta

    mech = double_cart_pole()
    q_def, r_def, _ = default_weights(mech)
    np.testing.assert_array_equal(LQR(mech, Q=np.eye(6)).R, r_def)
    np.testing.assert_array_equal(LQR(mech, R=1.0).Q, q_def)
    with pytest.raises(ValueError, match=r"^integral_action: the integral is of the actuated "
                                         r"position, and the input of furuta acts on the "
                                         r"angle 'phi'$"):
        LQR(furuta(), integral_action=True)
    with pytest.raises(ValueError, match=r"^friction_compensation: a Mechanism has no dry "
                                         r"friction to invert$"):
        LQR(mech, np.eye(6), 1.0, friction_compensation=True)
    with pytest.raises(TypeError, match=r"^integral_action must be True or False"):
        LQR(mech, np.eye(6), 1.0, integral_action="no")
    with pytest.raises(TypeError, match=r"^friction_compensation must be True or False"):
        LQR(mech, np.eye(6), 1.0, friction_compensation="no")


def test_the_lqr_on_a_mechanism_holds_a_reference_off_the_origin():
    """The law is u = -K (s - s_ref): with the cart held at x = 0.5 m the deviation, not the
    state plus the reference, is fed back; the command is recorded (this mechanism has no
    force limit)."""
    from plant.mechanisms import double_cart_pole

    mech = double_cart_pole()
    ref = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    lqr = LQR(mech, np.eye(6), 1.0, s_ref=ref)
    s = np.array([0.52, 0.01, 0.003, -0.002, 0.001, 0.0])
    expected = -float(lqr.K[0] @ (s - ref))
    assert lqr(0.0, s) == pytest.approx(expected, rel=1e-12)
    assert lqr.last_info["u_unsat"] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match=r"^feedback_args: the fused fast path runs the "
                                         r"cart-pole; this LQR holds the double_cart_pole "
                                         r"mechanism$"):
        lqr.feedback_args()
    loop = lqr.linear_loop()           # the margins take a mechanism's loop about s_ref
    np.testing.assert_array_equal(loop.K, lqr.K)
    np.testing.assert_array_equal(loop.s_ref, ref)


def test_default_weights_scale_with_the_plants_own_length_speed_and_force():
    """Bryson's rule on the plant's scales, written out for CTMS (l = 0.3 m, M + m = 0.7 kg,
    g = 9.8; a length other than 1 m shows where l multiplies and where it divides):
    x_max = s_x l, x_dot_max = s_v sqrt(g l), theta_max = s_theta, theta_dot_max =
    s_w sqrt(g / l), u_max = s_u (M+m) g, integral max = s_i l, each weight 1 / max^2."""
    from controllers.lqr import DEFAULT_SCALES as sc
    from controllers.lqr import default_weights

    l, g, mass = 0.3, 9.8, 0.7
    q, r, qi = default_weights(CTMS)
    expected = [1.0 / (sc["x"] * l) ** 2, 1.0 / (sc["x_dot"] ** 2 * g * l),
                1.0 / sc["theta"] ** 2, l / (sc["theta_dot"] ** 2 * g)]
    np.testing.assert_allclose(np.diag(q), expected, rtol=1e-14)
    np.testing.assert_array_equal(q, np.diag(np.diag(q)))
    assert r.shape == (1, 1) and r[0, 0] == pytest.approx(1.0 / (sc["u"] * mass * g) ** 2,
                                                          rel=1e-14)
    assert qi == pytest.approx(1.0 / (sc["integral"] * l) ** 2, rel=1e-14)


def test_default_weights_beyond_the_float_range_warn_nothing_and_name_the_remedy():
    """g = 5e-324: g l underflows to 0 (a zero maximum, 1/0) and g / l's maximum squared
    underflows (1/x overflows): no RuntimeWarning, one ValueError saying what to give."""
    import warnings

    from controllers.lqr import default_weights
    from plant import PlantParams

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^plant parameters: the default LQR weights are "
                                             r"not positive and finite for g=5e-324, .+; give "
                                             r"Q, R and integral_weight explicitly$"):
            default_weights(PlantParams(g=5e-324))


def test_the_state_feedback_compiled_law_defaults():
    """No feed-forward force and no friction: u_ref 0, the three friction options 0."""
    from controllers.lqr import LAW_OPTIONS, state_feedback_compiled_law

    law = state_feedback_compiled_law([1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 0.0])
    opts = dict(zip(LAW_OPTIONS, law.options))
    assert opts == {"x_ref": 0.0, "x_dot_ref": 0.0, "theta_ref": 0.0, "theta_dot_ref": 0.0,
                    "u_ref": 0.0, "force_limit": math.inf, "friction_force": 0.0,
                    "friction_model": 0.0, "stiction_velocity": 0.0}
    assert law.sample_time is None and law.memory_size == 1


def test_the_integral_integrates_the_deviation_from_the_reference_over_the_sample_time():
    """x_ref = 0.5 m: the error is x - 0.5 (not x + 0.5, not x_dot); a discrete design
    integrates with its own dt whatever times the calls carry (0, 0.5 and 0.7 s here),
    z = dt (e0 + e1) = 0.01 (0.1 + 0.2)."""
    lqr = LQR(PLANT, Q_TEST, R_TEST, dt=0.01, s_ref=[0.5, 0.0, 0.0, 0.0],
              integral_action=True, integral_weight=7.0)
    for t, x in ((0.0, 0.6), (0.5, 0.7), (0.7, 0.55)):
        lqr(t, [x, 0.3, 0.0, 0.0])
    assert lqr.last_info["integral"] == pytest.approx(0.01 * (0.1 + 0.2), rel=1e-12)


def test_the_clamp_takes_a_step_that_ends_exactly_at_the_limit():
    """The step is skipped only when it ends beyond the limit: a continuous design, the
    first call at x0 = 500 / -k_i (nudged to the float where -k_i x0 is exactly 500), the
    second at the origin one second later: z = x0 and u = -k_i x0 = 500 N, at the limit,
    so the step is taken."""
    lqr = LQR(PLANT, integral_action=True)
    ki = lqr.integral_gain
    x0 = 500.0 / -ki
    while -ki * x0 > 500.0:
        x0 = np.nextafter(x0, 0.0)
    while -ki * x0 < 500.0:
        x0 = np.nextafter(x0, math.inf)
    assert 0.0 - ki * x0 == 500.0
    lqr(0.0, [x0, 0.0, 0.0, 0.0])
    assert lqr(1.0, [0.0, 0.0, 0.0, 0.0]) == 500.0
    assert lqr.last_info["integral"] == x0 and lqr.last_info["u_unsat"] == 500.0


def test_coulomb_compensation_reads_the_cart_speed():
    """Coulomb friction (c = mu (M+m) g = 29.4 N): with the cart moving forwards at 1 m/s the
    law adds +c whatever the sign of the wanted force, at rest c sign(F). The state has the
    rod tilted so that F < 0 and the speed in s[1], not s[2]."""
    from dataclasses import replace

    plant = CartPole(replace(PAPER, friction="coulomb"))
    lqr = LQR(plant, Q_TEST, R_TEST, friction_compensation=True)
    K = lqr.K[0]
    for x_dot in (1.0, 0.0):
        s = np.array([0.0, x_dot, 0.2, 0.0])
        net = -float(K @ s)
        assert net < 0.0
        expected = net + 29.4 if x_dot > 0.0 else net - 29.4
        assert lqr(0.0, s) == pytest.approx(expected, rel=1e-12)


def test_given_weights_are_kept_and_the_defaults_fill_only_what_is_missing():
    """R given with Q left to the default stays R; an integral weight given stays; without
    integral action the (unused) integral weight is the default 1 / (s_i l)^2, here on CTMS
    (l = 0.3 m) and PAPER (l = 1 m); a plant whose defaults leave the float range is not
    asked for them when Q, R and the integral weight are given."""
    from controllers.lqr import DEFAULT_SCALES
    from plant import PlantParams

    assert LQR(PLANT, R=0.5).R[0, 0] == 0.5
    assert LQR(PLANT, integral_action=True, integral_weight=7.0).integral_weight == 7.0
    assert LQR(PLANT, Q_TEST, R_TEST, integral_action=True,
               integral_weight=7.0).integral_weight == 7.0
    si = DEFAULT_SCALES["integral"]
    assert LQR(CartPole(CTMS), Q_TEST, R_TEST).integral_weight == pytest.approx(
        1.0 / (si * 0.3) ** 2, rel=1e-14)
    assert LQR(PLANT, Q_TEST, R_TEST).integral_weight == pytest.approx(1.0 / si ** 2,
                                                                       rel=1e-14)
    with pytest.raises(ValueError) as refused:
        LQR(CartPole(PlantParams(g=1e-300)), Q_TEST, R_TEST, integral_action=True,
            integral_weight=7.0)
    assert "default LQR weights" not in str(refused.value)


def test_compensation_of_a_plant_without_dry_friction_is_none():
    """friction_compensation=True on a frictionless plant changes nothing: not reported, the
    plain fused path's arguments offered, no ``friction_compensation`` in the repr."""
    plant = CartPole(PAPER).with_params(friction="none")
    lqr = LQR(plant, Q_TEST, R_TEST, friction_compensation=True)
    assert lqr.friction_compensation is False
    assert set(lqr.feedback_args()) == {"K", "s_ref", "u_ref", "controller_dt"}
    assert "friction_compensation" not in repr(lqr)


def test_the_step_and_the_integral_weight_are_refused_by_their_own_names():
    with pytest.raises(ValueError, match=r"^dt must be > 0"):
        LQR(PLANT, dt=-0.01)
    with pytest.raises(ValueError, match=r"^integral_weight must be > 0"):
        LQR(PLANT, integral_action=True, integral_weight=0.0)


def test_the_compiled_laws_gains_are_floats_and_its_sources_named():
    """Integer gains become a float64 row (the kernel is compiled for it); the sources are
    the law's own file and those it inlines (wrap_angle, the compensation)."""
    from controllers.lqr import state_feedback_compiled_law

    law = state_feedback_compiled_law([1, 2, 3, 4], [0, 0, 0, 0])
    assert law.gains.dtype == np.float64 and law.gains.tolist() == [1.0, 2.0, 3.0, 4.0]
    names = sorted(src.replace("\\", "/").rsplit("/", 1)[-1] for src in law.sources)
    assert names == ["friction.py", "lqr.py", "pid.py"]


def test_an_unweighted_cart_leaves_its_poles_on_the_boundary_and_is_refused():
    """Q = 0: the cart's double pole stays at s = 0 (z = 1) and the rod's unstable pole
    sqrt((M+m) g / (M l)) = sqrt(19.6) is mirrored to -4.427189 (z = exp(-4.427189 dt)):
    the design is refused, its poles named to six decimals, continuous and discrete."""
    mirrored = math.sqrt((PAPER.M + PAPER.m) * PAPER.g / (PAPER.M * PAPER.l))
    assert round(mirrored, 6) == 4.427189
    with pytest.raises(ValueError, match=r"^Q, R: the LQR closed loop is not asymptotically "
                                         r"stable \(poles \[-4\.427189, -4\.427189, -?0\.0, "
                                         r"-?0\.0\]\)"):
        LQR(PLANT, Q=np.zeros((4, 4)))
    z = round(math.exp(-mirrored * 0.01), 6)
    assert z == 0.956694
    with pytest.raises(ValueError, match=r"^Q, R: the LQR closed loop is not asymptotically "
                                         r"stable \(poles \[\(1\+0j\), \(1\+0j\), "
                                         r"\(0\.956694\+0j\), \(0\.956694-0j\)\]\)"):
        LQR(PLANT, Q=np.zeros((4, 4)), dt=0.01)


def test_a_fresh_lqr_reports_zeros_and_no_integral_gain():
    lqr = LQR(PLANT, Q_TEST, R_TEST)
    assert dict(lqr.last_info) == {"u_unsat": 0.0, "integral": 0.0}
    assert lqr.integral_gain == 0.0 and lqr.linear_loop().integral_gain is None
    with pytest.raises(ValueError, match=r"^s_ref must have shape \(4,\), got shape \(3,\)$"):
        LQR(PLANT, s_ref=[0.0, 0.0, 0.0])


# Equivalent mutants of controllers/lqr.py (no input tells them from the code):
# - augment_integral: ``np.asarray(a, dtype=float)`` (and b's) without the dtype: np.block
#   and np.vstack with the float zeros give a float matrix whatever the input's dtype.
# - LQR.__call__: the time and the memory passed to state_feedback_law (None for t or for
#   _NO_MEMORY): the static law reads neither and returns the memory it was given, of which
#   only the force is used.
# - LQR.reset: the previous error's reset value (None, 1.0): the first call after a reset
#   has no previous time, so it stores the current error before any read.
# - LQR.__init__: ``n_s`` and ``ref`` read from the plant protocol for a CartPole too
#   (n_states is 4, target the zero state); the default integral weight's first assignment
#   dropped (None, or the given None kept): the line after it assigns the same 1 / (s_i l)^2.
# - LQR._init_compiled_law: the gains, the step and the compensation passed to build the
#   options, and the friction entries of the free options (a force with model 0, or a model
#   or stiction speed with force 0): __call__ reads only the first five options (the
#   references and u_ref) and compensates after the law, so the rest is never read.
# - state_feedback_compiled_law: ``np.asarray(K, dtype=float)`` without the dtype: the
#   CompiledLaw makes its gains a float64 row itself.
# - LQR.__init__ on a CartPole: the force limit, the name and the angle rows read from the
#   plant protocol (the same values; the rows are not used on the cart-pole's path), the
#   dtype of the design matrices, K and S (python-control returns float arrays), the
#   mechanism's "" for None as its unused compiled options, the previous error's initial
#   value (as for reset).
# - Left, not equivalent but not reachable by any plant of the library: the stability
#   margin's ``/ max(1, |e|)`` made ``* max(1, |e|)`` or ``/ max(2, |e|)``, and its
#   ``<= 1e-9`` made ``< 1e-9``: they differ only for a pole within 1e-9 of the boundary
#   that is also far (|e| > 1) from the origin, an undamped fast mode left out of Q; the
#   cart-pole's unweighted modes sit at s = 0 (z = 1) and are refused either way.
# - LQR.__call__: the clamp's ``abs(u_new) > abs(u - k_i z)`` made ``>=``: equality means
#   z_new = z (no error to add), so skipping the step or taking it leaves the same z.
