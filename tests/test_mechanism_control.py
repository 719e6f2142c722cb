"""A mechanism in the loop: plant.Simulator steps it, plant.linearize linearises it to a
python-control StateSpace with its names, and an LQR designed on that balances it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import LQR
from plant import Simulator, linearize
from plant.mechanisms import acrobot, double_cart_pole, furuta
from plant.simulator import STATUS_NONFINITE, STATUS_THETA_LIMIT


def closed_loop(mech, lqr, s0, t_final, dt=1e-3, integrator="rk4"):
    sim = Simulator(mech, dt, integrator)
    states = [sim.reset(s0)]
    for _ in range(int(round(t_final / dt))):
        states.append(sim.step(lqr(sim.t, states[-1])))
        assert sim.completed, sim.message
    return np.array(states)


def test_linearize_names_the_mechanisms_states_and_input():
    mech = furuta(input="voltage")
    sys = linearize(mech, outputs=["phi", "theta"])
    assert sys.state_labels == list(mech.state_names)
    assert sys.input_labels == ["V"]
    assert sys.output_labels == ["phi", "theta"]
    np.testing.assert_array_equal(sys.C, np.eye(4)[[0, 2]])
    a, b = mech.jacobians()
    np.testing.assert_array_equal(sys.A, a)
    np.testing.assert_array_equal(sys.B, b)
    with pytest.raises(ValueError, match="s_eq, u_eq must be an equilibrium of furuta"):
        linearize(mech, s_eq=[0.0, 0.0, 0.3, 0.0])
    with pytest.raises(ValueError, match="outputs must name states among phi"):
        linearize(mech, outputs=["x"])


def test_lqr_balances_the_double_pendulum_from_a_tenth_of_a_radian():
    """Both links start 0.1 rad from upright: both angles are below 0.01 rad throughout the
    last second, the cart stays on a +-5 m track, and the design's closed-loop poles are
    the eigenvalues of A - B K of python-control's linearisation."""
    mech = double_cart_pole()
    lqr = LQR(mech, Q=np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0]), R=0.1)
    sys = linearize(mech)
    assert lqr.K.shape == (1, 6)
    np.testing.assert_allclose(np.sort_complex(lqr.closed_loop_poles),
                               np.sort_complex(np.linalg.eigvals(sys.A - sys.B @ lqr.K)),
                               rtol=1e-9)
    assert np.all(np.real(lqr.closed_loop_poles) < 0)
    S = closed_loop(mech, lqr, [0.0, 0.0, 0.1, 0.0, 0.1, 0.0], 10.0)
    last = S[-1000:]
    assert np.max(np.abs(last[:, 2])) < 0.01 and np.max(np.abs(last[:, 4])) < 0.01
    assert np.max(np.abs(S[:, 0])) < 5.0
    assert np.max(np.abs(S[:, 2])) >= 0.1          # it started where it should


@pytest.mark.parametrize("mech,Q,R,s0", [
    (furuta(), [1.0, 0.01, 10.0, 0.01], 400.0, [0.0, 0.0, 0.1, 0.0]),
    (acrobot(), [100.0, 1.0, 100.0, 1.0], 0.1, [math.pi + 0.05, 0.0, -0.05, 0.0]),
], ids=["furuta", "acrobot"])
def test_lqr_balances_furuta_and_acrobot_at_their_targets(mech, Q, R, s0):
    lqr = LQR(mech, Q=Q, R=R)
    np.testing.assert_array_equal(lqr.s_ref, mech.target)
    S = closed_loop(mech, lqr, s0, 5.0)
    assert np.max(np.abs(S[-500:] - mech.target)) < 1e-3


def test_lqr_wraps_each_angle_of_a_mechanism():
    mech = acrobot()
    lqr = LQR(mech, Q=[100.0, 1.0, 100.0, 1.0], R=0.1)
    s = np.array([math.pi + 0.05, 0.1, -0.05, 0.2])
    turned = s + np.array([2 * math.pi, 0.0, -2 * math.pi, 0.0])
    assert lqr(0.0, turned) == pytest.approx(lqr(0.0, s), abs=1e-9)
    e = s - mech.target
    assert lqr(0.0, s) == pytest.approx(-float(lqr.K[0] @ e), rel=1e-12)


def test_lqr_on_a_mechanism_refuses_what_is_the_cart_poles():
    mech = double_cart_pole()
    with pytest.raises(ValueError, match="integral_action: the integral is of the actuated "
                                         "position, and the input of furuta acts on the angle"):
        LQR(furuta(), integral_action=True)
    with pytest.raises(ValueError, match="friction_compensation"):
        LQR(mech, friction_compensation=True)
    with pytest.raises(ValueError, match=r"Q must be \(6, 6\)"):
        LQR(mech, Q=np.eye(4), R=1.0)
    lqr = LQR(mech, Q=np.eye(6), R=1.0)
    assert lqr.compiled_law() is None
    loop = lqr.linear_loop()            # the margin analysis reads a mechanism's loop
    np.testing.assert_array_equal(loop.K, lqr.K)
    np.testing.assert_array_equal(loop.s_ref, mech.target)
    with pytest.raises(ValueError, match=r"s must have shape \(6,\)"):
        lqr(0.0, [0.0] * 4)


def test_simulator_steps_a_mechanism_by_its_compiled_step():
    mech = double_cart_pole()
    for integrator in ("euler", "semi-implicit", "rk4"):
        sim = Simulator(mech, 2e-3, integrator)
        s = sim.reset([0.0, 0.1, 0.2, 0.0, -0.1, 0.3])
        nxt = sim.step(1.5, disturbance=0.5)
        np.testing.assert_array_equal(nxt, mech.step(s, 2.0, 2e-3, integrator))
        assert sim.t == pytest.approx(2e-3) and sim.applied_force == 1.5
    limited = Simulator(double_cart_pole(force_limit=1.0), 1e-3, "rk4")
    limited.reset(np.zeros(6))
    limited.step(50.0)
    assert limited.applied_force == 1.0


def test_simulator_ends_a_mechanisms_run_with_the_reason():
    mech = acrobot()
    sim = Simulator(mech, 1e-3, "rk4", theta_limit=0.5)
    sim.reset([math.pi - 0.3, 0.0, 0.0, 0.0])       # falls from 0.3 rad off upright
    while sim.completed:
        sim.step(0.0)
    assert sim.status == STATUS_THETA_LIMIT and "theta_limit" in sim.message
    assert 0.5 < abs(sim.state[0] - math.pi) < 0.51      # the step that crossed it is kept
    wild = Simulator(mech, 1.0, "euler")
    wild.reset([0.0, 1e149, 1.0, 1e149])
    wild.step(0.0)
    assert wild.status == STATUS_NONFINITE and np.all(np.isfinite(wild.state))
    with pytest.raises(RuntimeError, match="reset"):
        wild.step(0.0)


def test_simulator_refuses_bad_mechanism_arguments_by_name():
    mech = furuta()
    with pytest.raises(ValueError, match="integrator must be one of 'euler'"):
        Simulator(mech, 1e-3, "paper")
    sim = Simulator(mech, 1e-3, "rk4")
    with pytest.raises(ValueError, match=r"s0 must have shape \(4,\)"):
        sim.reset([0.0] * 6)
    with pytest.raises(ValueError, match="advance_arguments"):
        sim.advance_arguments
