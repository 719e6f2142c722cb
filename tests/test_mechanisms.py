"""plant.Mechanism and the library (plant.mechanisms): the derivation against independent
references (the hand-written cart-pole, Gymnasium's Acrobot-v1, hand-derived linear models
of the double pendulum and the Quanser QUBE-Servo 2), energy conservation, the generated
compiled step against the CasADi step, and the refusal of bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant import Actuation, CartPole, Mechanism, PlantParams
from plant.mechanisms import acrobot, cart_pole, double_cart_pole, furuta
from plant.mechanisms.lagrangian import MECHANISM_INTEGRATORS, MechanismParams

RNG_SEED = 20251224


def random_states(mech, n, rng, spread=math.pi, speed=4.0):
    s = np.empty((n, mech.n_states))
    for i, name in enumerate(mech.state_names):
        if name.endswith("_dot"):
            s[:, i] = rng.uniform(-speed, speed, n)
        elif name in mech.angles:
            s[:, i] = rng.uniform(-spread, spread, n)
        else:
            s[:, i] = rng.uniform(-2.0, 2.0, n)
    return s


# -- the derived cart-pole is the hand-written one ----------------------------------------
@pytest.mark.parametrize("values", [
    dict(M=5.0, m=5.0, l=1.0, J=0.0, b=0.0, g=9.8),            # the paper's, no dead zone
    dict(M=0.5, m=0.2, l=0.3, J=0.006, b=0.1, g=9.8),          # Michigan's CTMS
    dict(M=1.0, m=0.1, l=0.5, J=0.1 / 12.0, b=0.0, g=9.8),     # Gymnasium's CartPole-v1
], ids=["paper", "ctms", "gym"])
def test_derived_cart_pole_equals_hand_written_dynamics(values):
    """To 1e-12 (relative, or absolute below 1) at random states, away from a horizontal rod:
    there the hand-written kernel's eq. (31) divides by ``m l cos(theta)`` and loses up to
    three digits itself (so near it both are compared with exact rational arithmetic)."""
    mech = cart_pole(**values)
    hand = CartPole(PlantParams(**values, friction="none"))
    rng = np.random.default_rng(RNG_SEED)
    states = random_states(mech, 300, rng, speed=6.0)
    forces = rng.uniform(-50.0, 50.0, len(states))
    worst = worst_exact = 0.0
    for s, u in zip(states, forces):
        got = mech.derivative(s, u)
        exact = exact_cart_pole(values, s, u)
        worst_exact = max(worst_exact, relative_error(got, exact))
        if abs(math.cos(s[2])) > 0.01:
            worst = max(worst, relative_error(got, hand.derivative(s, u)))
    assert worst <= 1e-12
    assert worst_exact <= 1e-13


def relative_error(got, ref):
    return float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))))


def exact_cart_pole(values, s, u):
    """The cart-pole's ds/dt solved in exact rational arithmetic (from the floats of the
    state, the force, the parameters and of sin/cos of theta), by Cramer's rule on
    ``(M+m) x'' - m l c th'' = u - b x' - m l th'^2 s``, ``-m l c x'' + (J + m l^2) th'' =
    m g l s``."""
    from fractions import Fraction as Q

    M, m, l, J, b, g = (Q(values[k]) for k in ("M", "m", "l", "J", "b", "g"))
    c, sn = Q(math.cos(s[2])), Q(math.sin(s[2]))
    xd, td, u = Q(s[1]), Q(s[3]), Q(u)
    a11, a12, a22 = M + m, -m * l * c, J + m * l * l
    r1, r2 = u - b * xd - m * l * td * td * sn, m * g * l * sn
    det = a11 * a22 - a12 * a12
    return np.array([s[1], float((r1 * a22 - a12 * r2) / det), s[3],
                     float((a11 * r2 - a12 * r1) / det)])


def test_cart_pole_energy_is_the_hand_written_energy():
    mech = cart_pole(M=0.5, m=0.2, l=0.3, J=0.006, g=9.8)
    hand = CartPole(PlantParams(M=0.5, m=0.2, l=0.3, J=0.006, g=9.8))
    for s in random_states(mech, 20, np.random.default_rng(1)):
        assert mech.energy(s) == pytest.approx(hand.energy(s), rel=1e-13, abs=1e-13)


# -- the acrobot is Gymnasium's ----------------------------------------------------------
def test_acrobot_equals_gymnasium_book_dynamics():
    acro_mod = pytest.importorskip("gymnasium.envs.classic_control.acrobot",
                                   reason="gymnasium (the 'gym' extra) is not installed")
    env = acro_mod.AcrobotEnv()
    assert env.book_or_nips == "book"
    mech = acrobot()
    assert mech.state_names == ("theta1", "theta1_dot", "theta2", "theta2_dot")
    rng = np.random.default_rng(RNG_SEED)
    for s in random_states(mech, 300, rng, speed=8.0):
        tau = rng.uniform(-3.0, 3.0)
        # gymnasium's order: theta1, theta2, dtheta1, dtheta2, then the torque
        ref = env._dsdt(np.array([s[0], s[2], s[1], s[3], tau]))
        got = mech.derivative(s, tau)
        expect = np.array([ref[0], ref[2], ref[1], ref[3]])
        assert np.all(np.abs(got - expect) <= 1e-12 * np.maximum(1.0, np.abs(expect)))


def test_acrobot_target_is_upright_and_an_equilibrium():
    mech = acrobot()
    np.testing.assert_array_equal(mech.target, [math.pi, 0.0, 0.0, 0.0])
    assert np.max(np.abs(mech.derivative(mech.target, 0.0))) < 1e-14
    tip = mech.link_points(mech.target)[-1]
    np.testing.assert_allclose(tip, [0.0, 2.0], atol=1e-12)


# -- energy ------------------------------------------------------------------------------
CONSERVATIVE = {
    "cart_pole": lambda: cart_pole(b=0.0),
    "double_cart_pole": lambda: double_cart_pole(b=0.0),
    "furuta": lambda: furuta(Dr=0.0, Dp=0.0),
    "acrobot": acrobot,
}


@pytest.mark.parametrize("name", CONSERVATIVE)
def test_energy_is_conserved_without_input_or_friction(name):
    """RK4 at 1 ms for 10 s, no input, no friction: the energy drifts below 1e-6 of its
    initial value, on a motion large enough to mean something (an angle swings > 0.5 rad)."""
    mech = CONSERVATIVE[name]()
    s0 = mech.target.copy()
    for i, a in enumerate(mech.angles):
        s0[mech.state_index(a)] += 0.4 * (-1) ** i
        s0[mech.state_index(a + "_dot")] = 0.5
    traj = mech.rollout(s0, np.zeros(10_000), 1e-3, "rk4")
    assert len(traj) == 10_001
    e = np.array([mech.energy(s) for s in traj[::10]])
    assert abs(e[0]) > 1e-3
    drift = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drift < 1e-6, drift
    swing = max(np.ptp(traj[:, mech.state_index(a)]) for a in mech.angles)
    assert swing > 0.5


@pytest.mark.parametrize("mech", [cart_pole(b=0.5), double_cart_pole(b=0.5), furuta()],
                         ids=["cart_pole", "double_cart_pole", "furuta"])
def test_dissipation_only_removes_energy(mech):
    s0 = mech.target.copy()
    s0[1::2] = 1.0
    traj = mech.rollout(s0, np.zeros(2000), 1e-3)
    e = np.array([mech.energy(s) for s in traj[::20]])
    assert np.all(np.diff(e) < 0.0)


# -- linear models against hand derivations ----------------------------------------------
def test_double_cart_pole_linearisation_is_the_hand_derivation():
    """About upright: M0 q'' = K0 q + e_x u with the rods' inertias about their centres
    (m L^2 / 12), derived by hand."""
    M, m1, L1, m2, L2, g = 1.5, 0.5, 0.5, 0.75, 0.75, 9.81
    mech = double_cart_pole()
    h1, h2 = L1 / 2, L2 / 2
    J1, J2 = m1 * L1 ** 2 / 12, m2 * L2 ** 2 / 12
    a = m1 * h1 + m2 * L1
    M0 = np.array([[M + m1 + m2, -a, -m2 * h2],
                   [-a, m1 * h1 ** 2 + J1 + m2 * L1 ** 2, m2 * L1 * h2],
                   [-m2 * h2, m2 * L1 * h2, m2 * h2 ** 2 + J2]])
    K0 = np.diag([0.0, g * a, g * m2 * h2])
    acc_q = np.linalg.solve(M0, K0)
    acc_u = np.linalg.solve(M0, [1.0, 0.0, 0.0])
    A = np.zeros((6, 6))
    A[0::2, 1::2] = np.eye(3)
    A[1::2, 0::2] = acc_q
    B = np.zeros((6, 1))
    B[1::2, 0] = acc_u
    a_got, b_got = mech.jacobians()
    np.testing.assert_allclose(a_got, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b_got, B, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mech.mass_matrix([0.0, 0.0, 0.0]), M0, rtol=1e-14)


def test_double_cart_pole_energy_is_that_of_its_rods():
    """The library writes T collected by hand; here it is summed rod by rod from the
    centres' velocities and the rotations (inertia m L^2 / 12 about each centre)."""
    M, m1, L1, m2, L2, g = 1.5, 0.5, 0.5, 0.75, 0.75, 9.81
    mech = double_cart_pole()
    for x, xd, t1, w1, t2, w2 in random_states(mech, 50, np.random.default_rng(11)):
        v1 = np.array([xd - L1 / 2 * math.cos(t1) * w1, -L1 / 2 * math.sin(t1) * w1])
        v2 = np.array([xd - L1 * math.cos(t1) * w1 - L2 / 2 * math.cos(t2) * w2,
                       -L1 * math.sin(t1) * w1 - L2 / 2 * math.sin(t2) * w2])
        kinetic = (0.5 * M * xd ** 2 + 0.5 * m1 * v1 @ v1 + 0.5 * m2 * v2 @ v2
                   + 0.5 * m1 * L1 ** 2 / 12 * w1 ** 2 + 0.5 * m2 * L2 ** 2 / 12 * w2 ** 2)
        potential = g * (m1 * L1 / 2 * math.cos(t1)
                         + m2 * (L1 * math.cos(t1) + L2 / 2 * math.cos(t2)))
        assert mech.energy([x, xd, t1, w1, t2, w2]) == pytest.approx(kinetic + potential,
                                                                     rel=1e-13, abs=1e-13)


def test_double_cart_pole_jacobians_match_finite_differences_of_derivative():
    mech = double_cart_pole(b=0.2)
    rng = np.random.default_rng(3)
    for s in random_states(mech, 5, rng, spread=1.0, speed=1.0):
        a, b = mech.jacobians(s, 0.7)
        h = 1e-6
        fd = np.column_stack([(mech.derivative(s + h * e, 0.7) - mech.derivative(s - h * e, 0.7))
                              / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(a, fd, rtol=1e-6, atol=1e-6)
        fdu = (mech.derivative(s, 0.7 + h) - mech.derivative(s, 0.7 - h)) / (2 * h)
        np.testing.assert_allclose(b[:, 0], fdu, rtol=1e-6, atol=1e-6)


def test_furuta_linearisation_is_quanser_workbook_form():
    """The QUBE-Servo 2 workbook's linear model about upright: with
    Jt = Jr Jp + Mp (Lp/2)^2 Jr + Jp Mp Lr^2 (inertias as the workbook takes them) the rows
    of phi'' and theta'' are written out term by term."""
    Mr, Lr, Mp, Lp, Dr, Dp, g = 0.095, 0.085, 0.024, 0.129, 0.0015, 0.0005, 9.81
    Jr, Jp = Mr * Lr ** 2 / 12, Mp * Lp ** 2 / 12
    Jt = Jr * Jp + Mp * (Lp / 2) ** 2 * Jr + Jp * Mp * Lr ** 2
    # Quanser's state (theta_arm, alpha, theta_arm_dot, alpha_dot) -> ours (phi, phi_dot,
    # theta, theta_dot); their alpha is our theta
    a_q = np.array([
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [0, Mp ** 2 * (Lp / 2) ** 2 * Lr * g / Jt, -Dr * (Jp + Mp * (Lp / 2) ** 2) / Jt,
         -Mp * (Lp / 2) * Lr * Dp / Jt],
        [0, Mp * g * (Lp / 2) * (Jr + Mp * Lr ** 2) / Jt, -Mp * (Lp / 2) * Lr * Dr / Jt,
         -Dp * (Jr + Mp * Lr ** 2) / Jt]])
    b_q = np.array([0, 0, (Jp + Mp * (Lp / 2) ** 2) / Jt, Mp * (Lp / 2) * Lr / Jt])
    order = [0, 2, 1, 3]       # ours from theirs
    a, b = furuta().jacobians()
    np.testing.assert_allclose(a, a_q[np.ix_(order, order)], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b[:, 0], b_q[order], rtol=1e-12)
    assert furuta().state_names == ("phi", "phi_dot", "theta", "theta_dot")


def test_furuta_voltage_input_is_the_motor_torque():
    torque, volt = furuta(), furuta(input="voltage")
    Rm, kt, km = 8.4, 0.042, 0.042
    assert volt.input_name == "V" and volt.force_limit == 10.0
    for s in random_states(torque, 20, np.random.default_rng(5)):
        v = 3.0 * math.sin(s[0])
        tau = kt * (v - km * s[1]) / Rm
        np.testing.assert_allclose(volt.derivative(s, v), torque.derivative(s, tau),
                                   rtol=1e-12, atol=1e-12)


# -- the compiled step is the CasADi step ------------------------------------------------
@pytest.mark.parametrize("integrator", MECHANISM_INTEGRATORS)
@pytest.mark.parametrize("factory", [cart_pole, double_cart_pole, furuta, acrobot],
                         ids=lambda f: f.__name__)
def test_generated_step_equals_casadi_step(factory, integrator):
    mech = factory()
    step = mech.casadi_step(integrator, 1e-3)
    rng = np.random.default_rng(7)
    for s in random_states(mech, 50, rng):
        u = rng.uniform(-2.0, 2.0)
        ref = np.array(step(s, u), dtype=float).ravel()
        np.testing.assert_allclose(mech.step(s, u, 1e-3, integrator), ref, rtol=1e-13,
                                   atol=1e-13)
        ds = np.array(mech.casadi_dynamics(s, u), dtype=float).ravel()
        np.testing.assert_allclose(mech.derivative(s, u), ds, rtol=1e-13, atol=1e-13)


def test_rollout_stops_at_a_non_finite_state():
    mech = cart_pole()
    traj = mech.rollout([0.0, 0.0, 0.1, 0.0], np.full(100, 1e308), 1e-3)
    assert len(traj) < 101 and np.all(np.isfinite(traj))


def test_with_params_shares_the_derivation_and_changes_the_values():
    base = double_cart_pole()
    heavy = base.with_params(M=3.0)
    assert heavy.params.M == 3.0 and base.params.M == 1.5
    s = [0.1, 0.2, 0.3, -0.1, -0.2, 0.4]
    np.testing.assert_allclose(heavy.derivative(s, 1.0),
                               double_cart_pole(M=3.0).derivative(s, 1.0), rtol=1e-14)
    assert heavy._derivation is base._derivation


def test_link_points_follow_the_rods():
    mech = double_cart_pole()
    pts = mech.link_points([0.3, 0.0, 0.2, 0.0, -0.5, 0.0])
    np.testing.assert_allclose(pts[0], [0.3, 0.0])
    np.testing.assert_allclose(np.linalg.norm(pts[1] - pts[0]), 0.5)
    np.testing.assert_allclose(np.linalg.norm(pts[2] - pts[1]), 0.75)
    assert pts[1][0] < 0.3          # theta1 > 0 leans towards -x (x - l sin theta)


# -- a user's mechanism and bad input ----------------------------------------------------
def spring_pendulum(potential_scale=1.0, **changes):
    """A user's mechanism: a pendulum on a cart held by a spring to x = 0."""
    kw = dict(parameters={"M": 1.0, "m": 0.5, "l": 0.4, "k": 20.0, "g": 9.81},
              actuated="x", angles=["theta"])
    kw.update(changes)

    def kinetic(q, qd, p):
        vx = qd.x - p.l * np.cos(q.theta) * qd.theta
        vy = -p.l * np.sin(q.theta) * qd.theta
        return 0.5 * p.M * qd.x ** 2 + 0.5 * p.m * (vx ** 2 + vy ** 2)

    return Mechanism("spring", ["x", "theta"], kinetic,
                     lambda q, p: potential_scale * (0.5 * p.k * q.x ** 2
                                                     + p.m * p.g * p.l * np.cos(q.theta)),
                     **kw)


def test_a_users_mechanism_linearises_to_its_hand_derivation():
    M, m, l, k, g = 1.0, 0.5, 0.4, 20.0, 9.81
    M0 = np.array([[M + m, -m * l], [-m * l, m * l * l]])
    K0 = np.array([[-k, 0.0], [0.0, m * g * l]])
    a, b = spring_pendulum().jacobians()
    np.testing.assert_allclose(a[1::2, 0::2], np.linalg.solve(M0, K0), rtol=1e-12)
    np.testing.assert_allclose(b[1::2, 0], np.linalg.solve(M0, [1.0, 0.0]), rtol=1e-12)


def test_a_singular_mass_matrix_is_refused():
    with pytest.raises(ValueError, match="mass matrix"):
        Mechanism("point", ["x", "theta"],
                  lambda q, qd, p: 0.5 * p.m * ((qd.x - p.l * np.cos(q.theta) * qd.theta) ** 2
                                                + (p.l * np.sin(q.theta) * qd.theta) ** 2),
                  lambda q, p: p.m * p.g * p.l * np.cos(q.theta),
                  {"m": 1.0, "l": 1.0, "g": 9.8}, actuated="x")


@pytest.mark.parametrize("changes,match", [
    (dict(actuated="y"), "actuated must be one of"),
    (dict(angles=["phi"]), "angles must be one of"),
    (dict(target={"y": 1.0}), "target names unknown coordinates"),
    (dict(parameters={"M": 1.0, "m": math.nan, "l": 0.4, "k": 1.0, "g": 9.81}),
     "parameter m must be finite"),
    (dict(parameters={"M": 1.0, "m": "1", "l": 0.4, "k": 1.0, "g": 9.81}),
     "parameter m must be a real"),
    (dict(parameters={"M": 1.0, "m": 1.0, "l": 0.4, "g": 9.81}), "potential.*'k'"),
    (dict(target={"theta": 1.0}), "target must be an equilibrium"),
    (dict(actuated=42), "actuated must be a coordinate"),
])
def test_bad_mechanism_arguments_are_refused_by_name(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        spring_pendulum(**changes)


def test_a_bad_actuation_is_refused_by_name():
    with pytest.raises(ValueError, match="force_limit must be > 0"):
        Actuation("x", limit=-1.0)
    with pytest.raises(ValueError, match="name must be a Python identifier"):
        Actuation("x", name="two words")
    with pytest.raises(TypeError, match="gain must be a callable"):
        Actuation("x", gain=2.0)
    limited = spring_pendulum(actuated=Actuation("x", name="F", limit=20.0))
    assert limited.input_name == "F" and limited.force_limit == 20.0


def test_bad_call_arguments_are_refused_by_name():
    mech = furuta()
    with pytest.raises(ValueError, match=r"s must have shape \(4,\)"):
        mech.derivative([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="s must be finite"):
        mech.derivative([0.0, math.inf, 0.0, 0.0], 0.0)
    with pytest.raises(TypeError, match="u must be a real number"):
        mech.derivative([0.0] * 4, None)
    with pytest.raises(ValueError, match="integrator must be one of"):
        mech.step([0.0] * 4, 0.0, 1e-3, "paper")
    with pytest.raises(ValueError, match="dt must be > 0"):
        mech.rollout([0.0] * 4, [0.0], 0.0)
    with pytest.raises(ValueError, match="unknown parameter 'mass'"):
        mech.with_params(mass=1.0)
    with pytest.raises(ValueError, match="Mr must be finite"):
        furuta(Mr=math.nan)
    with pytest.raises(ValueError, match="input must be one of"):
        furuta(input="current")
    with pytest.raises(ValueError, match="name must be one of"):
        mech.state_index("x")
    with pytest.raises(TypeError, match="parameters must be a mapping"):
        MechanismParams([1.0])


def test_generated_kernels_are_cached_by_a_hash_of_their_source(monkeypatch, tmp_path):
    """The generated module is written once into the cache folder, named by its source's
    hash: new parameter values reuse it, a changed mechanism gets another."""
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    # a structure no other test compiles (the process keeps the modules it loaded)
    mech = spring_pendulum(potential_scale=1.234567)
    mech.derivative(mech.target, 0.0)
    first = sorted(tmp_path.glob("mechanism_*.py"))
    assert len(first) == 1
    stamp = first[0].stat().st_mtime_ns
    mech.with_params(k=30.0).derivative(mech.target, 0.0)
    assert sorted(tmp_path.glob("mechanism_*.py")) == first
    assert first[0].stat().st_mtime_ns == stamp
    other = spring_pendulum(potential_scale=2.345678)
    other.derivative(other.target, 0.0)
    assert len(list(tmp_path.glob("mechanism_*.py"))) == 2
