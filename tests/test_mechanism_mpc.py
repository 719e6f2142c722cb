"""LQR's default weights and the MPC on any plant: Bryson's rule on the scales a mechanism's
model yields (checked against a finite-difference linearisation and the geometry's closed
form), the LQR and the MPC balancing the double pendulum, the Furuta pendulum and the
acrobot from a small deflection in the closed loop of ``analysis.simulate`` (full state),
integral action on the cart of the double pendulum, the track limit, angle wrapping about
the target, and the refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from controllers import LQR, MPC
from controllers.lqr import default_weights, plant_scales
from controllers.mpc.controller import MPCSettings, default_force_limit
from plant import Loop, discretize, linearize
from plant.mechanisms import acrobot, cart_pole, double_cart_pole, furuta

# a small deflection of every plant: 0.1 rad on each link (the acrobot, whose torque acts
# on its elbow only, 0.05 rad on each joint)
CASES = {
    "double_cart_pole": (double_cart_pole, [0.0, 0.0, 0.1, 0.0, 0.1, 0.0]),
    "furuta": (furuta, [0.0, 0.0, 0.1, 0.0]),
    "acrobot": (acrobot, [math.pi + 0.05, 0.0, -0.05, 0.0]),
}


def finite_difference_model(mech, h=1e-6):
    """``(A, B)`` at the target by central differences of ``mech.derivative`` (independent
    of the symbolic Jacobians the controllers use)."""
    s0, n = mech.target, mech.n_states
    a = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        a[:, j] = (mech.derivative(s0 + e, 0.0) - mech.derivative(s0 - e, 0.0)) / (2 * h)
    b = (mech.derivative(s0, h) - mech.derivative(s0, -h)) / (2 * h)
    return a, b


def angles_settled(mech, tr, tol):
    """The largest distance of an angle from its target over the last second."""
    rows = [mech.state_index(a) for a in mech.angles]
    last = tr.s[tr.t >= tr.t[-1] - 1.0]
    return float(np.max(np.abs(last[:, rows] - mech.target[rows])))


# -- the default weights ---------------------------------------------------------------------
def test_default_weights_of_the_double_pendulum_follow_brysons_rule_on_its_scales():
    mech = double_cart_pole()
    a, b = finite_difference_model(mech)
    lam = float(np.max(np.linalg.eigvals(a).real))           # the unstable pole
    T = 1.0 / lam
    L = 0.5 + 0.75                                           # the links, upright, end to end
    F = lam ** 2 / math.hypot(b[3], b[5])                    # on theta1_dot, theta2_dot
    q, r, qi = default_weights(mech)
    expected = [1 / (0.1 * L) ** 2, 1 / (L / (30 * T)) ** 2, 100.0, T ** 2, 100.0, T ** 2]
    np.testing.assert_allclose(np.diag(q), expected, rtol=1e-6)
    assert np.count_nonzero(q - np.diag(np.diag(q))) == 0
    assert r[0, 0] == pytest.approx(1 / (0.3 * F) ** 2, rel=1e-6)
    assert qi == pytest.approx(1 / (0.1 * L) ** 2, rel=1e-12)
    assert plant_scales(mech) == pytest.approx((T, L, F), rel=1e-6)


def test_the_derived_input_scale_of_a_cart_pole_is_its_weight():
    """On the cart-pole's linearisation ``lambda^2 / |b_theta| = (M+m) g`` exactly, at any
    rod inertia: the rule's force scale is the cart-pole's closed form."""
    for kw in ({}, {"M": 0.5, "m": 0.2, "l": 0.3, "J": 0.006, "b": 0.0, "g": 9.8}):
        mech = cart_pole(**kw)
        p = mech.params
        T, L, F = plant_scales(mech)
        assert F == pytest.approx((p.M + p.m) * p.g, rel=1e-12)
        assert L == pytest.approx(p.l, rel=1e-15)
        D = (p.M + p.m) * (p.J + p.m * p.l ** 2) - (p.m * p.l) ** 2
        assert T == pytest.approx(math.sqrt(D / ((p.M + p.m) * p.m * p.g * p.l)), rel=1e-12)
    # the hand-written cart-pole's model yields the same scales as its derivation
    from plant import PAPER, CartPole

    assert plant_scales(CartPole(PAPER)) == pytest.approx(plant_scales(cart_pole()), rel=1e-12)


def test_angles_only_plants_have_no_position_scale_and_no_integral_weight():
    for mech in (furuta(), acrobot()):
        T, L, F = plant_scales(mech)
        assert math.isnan(L) and T > 0 and F > 0
        q, r, qi = default_weights(mech)
        assert q.shape == (4, 4) and math.isnan(qi)
        np.testing.assert_allclose(np.diag(q)[0::2], [100.0, 100.0], rtol=1e-14)  # 0.1 rad


def test_default_force_limit_is_the_plants_limit():
    """The MPC plans within the actuator the plant has, the one the LQR beside it drives: a
    given limit, the Furuta motor's 10 V, the paper's 500 N, and none (inf) on the library's
    unlimited mechanisms and CTMS."""
    from plant import CTMS, PAPER, CartPole

    assert default_force_limit(double_cart_pole(force_limit=30.0)) == 30.0
    assert default_force_limit(furuta(input="voltage")) == 10.0
    assert default_force_limit(PAPER) == 500.0 and default_force_limit(CartPole(PAPER)) == 500.0
    for plant in (double_cart_pole(), furuta(), acrobot(), CTMS, CartPole(CTMS)):
        assert default_force_limit(plant) == math.inf
    mpc = MPC(double_cart_pole(), horizon=5, dt=0.02)
    assert mpc.force_limit == math.inf and mpc.net_force_limit == math.inf
    with pytest.raises(TypeError, match="plant"):
        default_force_limit(500.0)


# -- LQR with the defaults -------------------------------------------------------------------
@pytest.mark.parametrize("name", CASES)
def test_lqr_with_default_weights_balances_each_mechanism(name):
    factory, s0 = CASES[name]
    mech = factory()
    lqr = LQR(mech)
    assert np.all(lqr.closed_loop_poles.real < 0)
    tr = simulate(mech, lqr, s0, 8.0, integrator="rk4")
    assert tr.completed, tr.message
    assert np.max(np.abs(tr.s[0] - mech.target)) >= 0.05            # it started deflected
    assert angles_settled(mech, tr, 0.01) < 0.01
    if mech.positions:
        assert np.max(np.abs(tr.s[:, 0])) < 5.0                      # on a +-5 m track


def test_lqr_integral_action_removes_the_offset_of_a_constant_push_on_the_double_pendulum():
    """A constant 10 N push on the cart: static state feedback settles the cart away from 0
    (at rest the links are upright and the command cancels the push, so the rest point of
    the linear loop is exact), the integral of the cart position brings it back."""
    mech = double_cart_pole()
    push = Loop(disturbance=lambda t: 10.0)
    plain, integral = LQR(mech), LQR(mech, integral_action=True)
    assert integral.gain.shape == (1, 7) and integral.integral_gain != 0.0
    s0 = [0.0, 0.0, 0.05, 0.0, 0.05, 0.0]
    tr_p = simulate(mech, plain, s0, 20.0, integrator="rk4", loop=push)
    tr_i = simulate(mech, integral, s0, 20.0, integrator="rk4", loop=push)
    assert tr_p.completed and tr_i.completed
    # the plain loop's rest point: A s + B (-K s + d) = 0
    a, b = linearize(mech).A, linearize(mech).B
    rest = np.linalg.solve(a - b @ plain.K, -b[:, 0] * 10.0)
    np.testing.assert_allclose(tr_p.s[-1], rest, atol=1e-4)
    assert abs(rest[0]) > 0.05
    assert abs(tr_i.s[-1, 0]) < 1e-3
    assert angles_settled(mech, tr_i, 0.01) < 1e-3


# -- the MPC ---------------------------------------------------------------------------------
@pytest.mark.parametrize("solver", ["sqp", "rti"])
@pytest.mark.parametrize("name", CASES)
def test_mpc_balances_each_mechanism_from_a_small_deflection(name, solver):
    factory, s0 = CASES[name]
    mech = factory()
    mpc = MPC(mech, horizon=20, dt=0.02, settings=MPCSettings(solver=solver))
    tr = simulate(mech, mpc, s0, 5.0, integrator="rk4")
    assert tr.completed, tr.message
    assert np.all(tr.info["solver_status"] == 0.0)
    assert np.max(np.abs(tr.u)) <= mpc.force_limit
    assert angles_settled(mech, tr, 0.01) < 0.01
    assert mpc.predicted_states.shape == (21, mech.n_states)


def test_mpc_first_move_near_the_target_is_the_discrete_lqr_law():
    """Near the target with no constraint active, the NLP's first move is the discrete LQR
    law of the same Q, R, dt (its terminal weight is that Riccati solution): computed here
    from python-control's dlqr on the ZOH model of the linearisation."""
    import control as ct

    mech = double_cart_pole()
    mpc = MPC(mech, horizon=20, dt=0.02)
    sysd = discretize(linearize(mech), 0.02)
    k, _, _ = ct.dlqr(sysd.A, sysd.B, mpc.Q, mpc.R)
    e = np.array([1e-4, 0.0, 2e-4, 0.0, -1e-4, 0.0])
    u = mpc(0.0, mech.target + e)
    assert u == pytest.approx(-float(np.asarray(k)[0] @ e), rel=2e-3)


def test_mpc_keeps_the_double_pendulums_cart_on_a_short_track():
    """Unconstrained, the cart travels 0.23 m from 0.1 rad on both links (the LQR's run);
    with x_max = 0.2 m the planned track limit holds in the simulated loop and the links
    balance. It takes a 1 s window (50 x 20 ms): with 20 x 20 ms the plan sees the wall too
    late, keeps the cart on the track and lets the links fall (measured)."""
    mech = double_cart_pole()
    s0 = CASES["double_cart_pole"][1]
    free = simulate(mech, LQR(mech), s0, 5.0, integrator="rk4")
    assert np.max(np.abs(free.s[:, 0])) > 0.21
    mpc = MPC(mech, horizon=50, dt=0.02, x_max=0.2)
    tr = simulate(mech, mpc, s0, 5.0, integrator="rk4")
    assert tr.completed and np.max(np.abs(tr.s[:, 0])) <= 0.2
    assert np.all(tr.info["solver_status"] == 0.0)
    assert angles_settled(mech, tr, 0.01) < 0.01


def test_mpc_wraps_every_angle_about_its_target():
    """The acrobot's target is theta1 = pi: a state turned by whole turns on both joints is
    the same state to the MPC (fresh controllers, the same first move)."""
    mech = acrobot()
    s = np.array([math.pi + 0.05, 0.1, -0.05, 0.2])
    turned = s + np.array([-2 * math.pi, 0.0, 4 * math.pi, 0.0])
    u = MPC(mech, horizon=10, dt=0.02)(0.0, s)
    assert MPC(mech, horizon=10, dt=0.02)(0.0, turned) == pytest.approx(u, abs=1e-9)
    assert u != 0.0


def test_mpc_on_a_mechanism_refuses_what_it_cannot_take():
    with pytest.raises(ValueError, match="x_max, x_ref: .* acrobot has none"):
        MPC(acrobot(), x_max=1.0)
    with pytest.raises(ValueError, match="x_max, x_ref"):
        MPC(furuta(), x_ref=0.1)
    with pytest.raises(ValueError, match=r"Q must be \(6, 6\)"):
        MPC(double_cart_pole(), Q=np.eye(4))
    with pytest.raises(ValueError, match=r"s must have shape \(4,\)"):
        MPC(furuta(), horizon=5, dt=0.02)(0.0, [0.0] * 6)


class _KnownDisturbance:
    """The offset-free MPC handed the true constant disturbance beside the exact state (an
    oracle in place of the estimator: the MPC's own part of the offset-free scheme)."""

    def __init__(self, mpc, d):
        self.mpc, self.d, self.dt = mpc, d, mpc.dt

    def reset(self):
        self.mpc.reset()

    def __call__(self, t, s):
        return self.mpc(t, np.append(s, self.d))


def test_offset_free_mpc_on_a_mechanism_cancels_a_known_constant_push():
    """A constant 10 N push on the double pendulum's cart: the MPC planning without it
    settles the cart off its reference (where the command cancels the push, the links
    upright); given the push as its disturbance parameter, it holds x = 0."""
    mech = double_cart_pole()
    push = Loop(disturbance=lambda t: 10.0)
    s0 = [0.0, 0.0, 0.05, 0.0, 0.05, 0.0]
    plain = MPC(mech, horizon=20, dt=0.02)
    informed = MPC(mech, horizon=20, dt=0.02, settings=MPCSettings(offset_free=True))
    tr_p = simulate(mech, plain, s0, 10.0, integrator="rk4", loop=push)
    tr_i = simulate(mech, _KnownDisturbance(informed, 10.0), s0, 10.0, integrator="rk4",
                    loop=push)
    assert tr_p.completed and tr_i.completed
    assert abs(tr_p.s[-1, 0]) > 0.05
    assert tr_p.u[-1] == pytest.approx(-10.0, abs=1e-3)          # it cancels the push
    assert abs(tr_i.s[-1, 0]) < 1e-3
    assert angles_settled(mech, tr_i, 0.01) < 1e-3
    # a state without d means d = 0: the same first move as the plain MPC
    s = np.array([0.0, 0.0, 0.02, 0.0, 0.01, 0.0])
    assert MPC(mech, horizon=20, dt=0.02, settings=MPCSettings(offset_free=True))(0.0, s) \
        == pytest.approx(MPC(mech, horizon=20, dt=0.02)(0.0, s), abs=1e-9)


@pytest.mark.slow
def test_generated_rti_code_of_a_mechanism_is_the_same_controller():
    """The RTI's generated C (sized by the mechanism's state, compiled once into the cache)
    gives the forces of its CasADi functions over a closed loop, to round-off."""
    mech = acrobot()
    s0 = CASES["acrobot"][1]
    runs = [simulate(mech, MPC(mech, horizon=10, dt=0.02,
                               settings=MPCSettings(solver="rti", codegen=code)),
                     s0, 1.0, integrator="rk4") for code in (False, True)]
    assert all(tr.completed for tr in runs)
    np.testing.assert_allclose(runs[1].u, runs[0].u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[1].s, runs[0].s, rtol=0, atol=1e-9)
