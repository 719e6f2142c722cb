"""Linearisation: exact Jacobians vs finite differences and closed forms, transfer functions
vs the hand derivation and the Michigan tutorial, ZOH sampling, equilibria, bad input."""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm

from plant import (
    CTMS,
    GYM,
    PAPER,
    CartPole,
    PlantParams,
    cart_tf,
    check_equilibrium,
    discretize,
    is_equilibrium,
    linearize,
    pendulum_tf,
)
from plant.linearization import DISCRETIZE_METHODS, frictionless, jacobians

from .reference import linear_model as closed_form_ab

PRESETS = {"paper": PAPER, "ctms": CTMS, "gym": GYM}


def tf_value(num, den, s):
    return np.polyval(num, s) / np.polyval(den, s)


def tf_of(sys):
    return np.array(sys.num[0][0], dtype=float), np.array(sys.den[0][0], dtype=float)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("s_eq", [[0, 0, 0, 0], [0.7, 0, 0, 0], [0, 0, math.pi, 0]])
def test_exact_jacobians_match_python_control_finite_differences(name, s_eq, ref):
    """python-control's forward-difference linearize of the independent reference physics."""
    p = PRESETS[name]
    frictionless = PlantParams(**{**p.as_dict(), "friction": "none"})
    nl = ct.nlsys(lambda t, x, u, params: ref.deriv(frictionless, x, float(u[0])),
                  None, inputs=1, outputs=4, states=4)
    fd = ct.linearize(nl, np.array(s_eq, dtype=float), [0.0])
    sys = linearize(CartPole(p), s_eq=s_eq)
    scale = 1.0 + np.abs(fd.A)
    assert np.all(np.abs(sys.A - fd.A) <= 2e-5 * scale)
    assert np.all(np.abs(sys.B - fd.B) <= 2e-5 * (1.0 + np.abs(fd.B)))


@pytest.mark.parametrize("name", PRESETS)
def test_jacobians_equal_the_closed_form_to_rounding(name):
    A, B = closed_form_ab(PRESETS[name])
    sys = linearize(CartPole(PRESETS[name]))
    np.testing.assert_allclose(sys.A, A, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(sys.B, B, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(sys.C, np.eye(4))
    np.testing.assert_array_equal(sys.D, np.zeros((4, 1)))


def test_hanging_equilibrium_is_stable_and_upright_is_not():
    up = np.linalg.eigvals(linearize(CartPole(PAPER)).A)
    down = np.linalg.eigvals(linearize(CartPole(PAPER), s_eq=[0, 0, math.pi, 0]).A)
    w = math.sqrt((PAPER.M + PAPER.m) * PAPER.g / (PAPER.M * PAPER.l))
    np.testing.assert_allclose(np.sort(up.real), [-w, 0, 0, w], atol=1e-12)
    np.testing.assert_allclose(np.sort(np.abs(down.imag)), [0, 0, w, w], atol=1e-12)
    np.testing.assert_allclose(down.real, 0, atol=1e-12)


def test_names_and_chosen_outputs():
    sys = linearize(CartPole(PAPER), outputs=["theta", "x"])
    assert sys.state_labels == ["x", "x_dot", "theta", "theta_dot"]
    assert sys.input_labels == ["u"]
    assert sys.output_labels == ["theta", "x"]
    np.testing.assert_array_equal(sys.C, [[0, 0, 1, 0], [1, 0, 0, 0]])
    assert linearize(CartPole(PAPER), outputs=[3]).output_labels == ["theta_dot"]


def test_dry_friction_is_left_out_and_viscous_friction_kept():
    base = linearize(CartPole(PAPER))
    for fric in ("none", "coulomb"):
        other = linearize(CartPole(PAPER).with_params(friction=fric))
        np.testing.assert_array_equal(other.A, base.A)
        np.testing.assert_array_equal(other.B, base.B)
    viscous = linearize(CartPole(PAPER).with_params(b=2.0))
    a = PAPER.J + PAPER.m * PAPER.l ** 2
    d = (PAPER.M + PAPER.m) * a - (PAPER.m * PAPER.l) ** 2
    assert viscous.A[1, 1] == pytest.approx(-2.0 * a / d, rel=1e-14)


def test_paper_pendulum_tf_is_the_issue_closed_form():
    """theta/u = 1 / (M l s^2 - (M+m) g) for J = b = 0."""
    p = PAPER
    num, den = tf_of(pendulum_tf(CartPole(p)))
    expected_den = np.array([p.M * p.l, 0.0, -(p.M + p.m) * p.g])
    # same rational function: num/den == 1/expected_den with den monic
    np.testing.assert_allclose(num * expected_den[0], [1.0], rtol=1e-15)
    np.testing.assert_allclose(den * expected_den[0], expected_den, rtol=1e-15)
    assert den[1] == 0.0                                   # exactly, not 1e-16


def general_closed_form(p):
    """The general theta/u and x/u, derived by hand (Laplace of the linear equations)."""
    ml = p.m * p.l
    a = p.J + ml * p.l
    d = (p.M + p.m) * a - ml ** 2
    c = (p.M + p.m) * ml * p.g
    den3 = np.array([d, p.b * a, -c, -p.b * ml * p.g])
    return (np.array([ml, 0.0]), den3), (np.array([a, 0.0, -ml * p.g]), np.append(den3, 0.0))


@pytest.mark.parametrize("name", PRESETS)
def test_transfer_functions_equal_the_general_closed_form(name):
    p = PRESETS[name]
    (tn, td), (xn, xd) = general_closed_form(p)
    s = np.array([0.3j, 1.7 + 2j, -0.4 + 5j, 11j, 3.0])
    for sys, out, (n, d) in ((pendulum_tf(p), "theta", (tn, td)), (cart_tf(p), "x", (xn, xd))):
        assert sys.output_labels == [out] and sys.input_labels == ["u"]
        got_n, got_d = tf_of(sys)
        assert got_d[0] == 1.0                              # monic
        np.testing.assert_allclose(tf_value(got_n, got_d, s), tf_value(n, d, s), rtol=1e-12)
        # and both agree with the state-space model's frequency response
        ss = linearize(p, outputs=[out])
        for z in s:
            h = (ss.C @ np.linalg.solve(z * np.eye(4) - ss.A, ss.B))[0, 0]
            assert h == pytest.approx(tf_value(got_n, got_d, z), rel=1e-10)


@pytest.mark.parametrize("name", PRESETS)
def test_no_junk_coefficients_and_no_hidden_cancellations(name):
    p = PRESETS[name]
    tn, td = tf_of(pendulum_tf(p))
    xn, xd = tf_of(cart_tf(p))
    if p.b == 0.0:
        # s cancels analytically: second-order pendulum, and the exact zeros stay zeros
        assert len(td) == 3 and td[1] == 0.0 and len(tn) == 1
        assert xd[1] == 0.0 and xd[3] == 0.0 and xd[4] == 0.0 and xn[1] == 0.0
    else:
        assert len(td) == 4 and tn[-1] == 0.0 and xd[-1] == 0.0
    for coeffs in (tn, td, xn, xd):
        nz = coeffs[coeffs != 0.0]
        assert np.all(np.abs(nz) > 1e-6)                   # nothing like 1e-16 left over
    # coprime: no zero of the pendulum TF is also a pole
    if len(tn) > 1:
        for z in np.roots(tn):
            assert abs(np.polyval(td, z)) > 1e-6


def test_ctms_matches_the_michigan_tutorial():
    """Control Tutorials for MATLAB and Simulink, "Inverted Pendulum: System Modeling":
    P_pend = 4.545 s / (s^3 + 0.1818 s^2 - 31.18 s - 4.455) and
    P_cart = (1.818 s^2 - 44.55) / (s^4 + 0.1818 s^3 - 31.18 s^2 - 4.455 s).
    Its phi is the deviation from upright (theta_tutorial = pi + phi, measured from hanging
    down, ball at x + l sin(theta_tutorial) = x - l sin(phi)): this toolkit's theta, with the
    same force input, so the signs carry over unchanged."""
    tn, td = tf_of(pendulum_tf(CTMS))
    np.testing.assert_allclose(tn, [4.545, 0.0], rtol=2e-4)
    np.testing.assert_allclose(td, [1.0, 0.1818, -31.18, -4.455], rtol=2e-4)
    xn, xd = tf_of(cart_tf(CTMS))
    np.testing.assert_allclose(xn, [1.818, 0.0, -44.55], rtol=2e-4)
    np.testing.assert_allclose(xd, [1.0, 0.1818, -31.18, -4.455, 0.0], rtol=2e-4)


@pytest.mark.parametrize("dt", [1e-3, 0.01, 0.05])
def test_zoh_discretisation_matches_the_matrix_exponential(dt):
    sys = linearize(CartPole(CTMS))
    A, B = closed_form_ab(CTMS)
    big = np.zeros((5, 5))
    big[:4, :4] = A
    big[:4, 4:] = B
    e = expm(big * dt)
    d = discretize(sys, dt)
    assert d.dt == dt
    np.testing.assert_allclose(d.A, e[:4, :4], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(d.B, e[:4, 4:], rtol=1e-10, atol=1e-16)
    assert d.state_labels == sys.state_labels and d.output_labels == sys.output_labels
    # a discretised transfer function too
    tfd = discretize(pendulum_tf(CTMS), dt)
    assert tfd.dt == dt


def test_tustin_and_euler_sampling_match_their_formulas_and_methods_are_checked():
    A, B = closed_form_ab(CTMS)
    dt = 0.02
    sys = linearize(CartPole(CTMS))
    eye = np.eye(4)
    inv = np.linalg.inv(eye - A * dt / 2)
    tustin = discretize(sys, dt, method="tustin")
    np.testing.assert_allclose(tustin.A, inv @ (eye + A * dt / 2), rtol=1e-10, atol=1e-14)
    euler = discretize(sys, dt, method="euler")
    np.testing.assert_allclose(euler.A, eye + A * dt, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(euler.B, B * dt, rtol=1e-12, atol=1e-15)
    for method in DISCRETIZE_METHODS:
        assert discretize(pendulum_tf(PAPER), dt, method=method).dt == dt
        if method != "matched":
            assert discretize(sys, dt, method=method).dt == dt
    for bad in ("gbt", "ZOH", "bogus", 3):
        with pytest.raises(ValueError, match="method"):
            discretize(sys, dt, method=bad)
    with pytest.raises(ValueError, match="method"):
        discretize(sys, dt, method="matched")            # transfer functions only


def test_frictionless_model_is_built_once_per_parameter_set():
    from dataclasses import replace

    a, b = frictionless(PAPER), frictionless(CartPole(PAPER))
    assert a is b and a.params == replace(PAPER, friction="none")
    assert a.casadi_dynamics is b.casadi_dynamics        # the symbolic model is reused
    free = CartPole(GYM)
    assert GYM.friction == "none" and frictionless(free) is free


def test_equilibria():
    plant = CartPole(CTMS)
    assert is_equilibrium(plant)
    assert is_equilibrium(plant, [3.0, 0, 0, 0])
    assert is_equilibrium(plant, [0, 0, math.pi, 0])
    assert is_equilibrium(plant, [0, 0, -2 * math.pi, 0])
    assert not is_equilibrium(plant, [0, 0.1, 0, 0])         # viscous drag decelerates
    assert not is_equilibrium(plant, [0, 0, 0.1, 0])
    assert not is_equilibrium(plant, [0, 0, 0, 0], 1.0)
    check_equilibrium(plant)
    with pytest.raises(ValueError, match="s_eq"):
        check_equilibrium(plant, [0, 0, 0.2, 0])
    with pytest.raises(ValueError, match="s_eq"):
        linearize(plant, s_eq=[0, 0, 0.2, 0])
    # away from an equilibrium on request: still the exact Jacobian there
    sys = linearize(plant, s_eq=[0, 0, 0.2, 0], check=False)
    a, _ = jacobians(plant, [0, 0, 0.2, 0])
    np.testing.assert_array_equal(sys.A, a)


def test_bad_input():
    plant = CartPole(PAPER)
    with pytest.raises(ValueError, match="outputs"):
        linearize(plant, outputs=["phi"])
    with pytest.raises(ValueError, match="outputs"):
        linearize(plant, outputs=[4])
    with pytest.raises(ValueError, match="outputs"):
        linearize(plant, outputs=[])
    with pytest.raises(ValueError, match="s_eq"):
        linearize(plant, s_eq=[0, 0, 0])
    with pytest.raises(ValueError, match="u_eq"):
        linearize(plant, u_eq=math.nan)
    with pytest.raises(TypeError, match="plant"):
        linearize("paper")
    with pytest.raises(ValueError, match="dt"):
        discretize(linearize(plant), 0.0)
    with pytest.raises(ValueError, match="continuous"):
        discretize(discretize(linearize(plant), 0.01), 0.01)
    with pytest.raises(TypeError, match="sys"):
        discretize(np.eye(4), 0.01)
    with pytest.raises(ValueError, match="atol"):
        is_equilibrium(plant, atol=0.0)
    with pytest.raises(ValueError, match="atol"):
        check_equilibrium(plant, atol=math.nan)
