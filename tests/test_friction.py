"""Dry-friction compensation (controllers.friction) and its use by LQR and PID."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from analysis import simulate, simulate_pid_batch
from controllers import LQR, PID, PIDSettings
from controllers.friction import FrictionCompensation, compensate, compensate_kernel
from plant import CTMS, PAPER, CartPole
from tests.conftest import net_force

COULOMB = replace(PAPER, friction="coulomb")


@pytest.mark.parametrize("params", [PAPER, COULOMB], ids=["paper", "coulomb"])
def test_compensation_inverts_the_friction(params):
    """The reference friction rules (conftest) applied to the compensated command give back
    the wanted net force (to rounding: one addition and one subtraction of c)."""
    rng = np.random.default_rng(0)
    comp = FrictionCompensation(params)
    c = params.coulomb_force
    for _ in range(500):
        f = rng.uniform(-400, 400) if rng.random() < 0.7 else rng.uniform(-2, 2)
        xd = rng.choice([0.0, rng.uniform(-3, 3)])
        if params.friction == "coulomb" and abs(xd) <= params.stiction_velocity and f != 0:
            # at rest the cart breaks away in the wanted direction with net force f
            assert math.copysign(1, comp(f, xd)) == math.copysign(1, f)
            assert abs(comp(f, xd)) == pytest.approx(abs(f) + c, abs=1e-12)
            continue
        net = net_force(params, xd, 0.0, 0.0, comp(f, xd))
        assert net == pytest.approx(f, abs=1e-12 * (1 + c))


def test_sign_of_zero_is_zero_and_kernel_is_the_same_function():
    assert compensate(0.0, 0.0, 29.4, 1, 0.0) == 0.0
    assert compensate(1e-12, 0.0, 29.4, 1, 0.0) == 29.4 + 1e-12
    assert compensate(5.0, 1.0, 29.4, 0, 0.0) == 5.0
    rng = np.random.default_rng(1)
    for f, xd, model in zip(rng.normal(0, 50, 200), rng.normal(0, 1e-3, 200),
                            rng.integers(0, 3, 200)):
        assert compensate_kernel(f, xd, 29.4, model, 1e-3) == compensate(f, xd, 29.4, model,
                                                                         1e-3)


def test_compensation_spec_validation():
    assert not FrictionCompensation(CTMS).active
    assert FrictionCompensation(12.5).force == 12.5
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="friction_compensation"):
            FrictionCompensation(bad)
    for bad in (True, None, "paper"):
        with pytest.raises((TypeError, ValueError), match="friction_compensation"):
            FrictionCompensation(bad)
    with pytest.raises(TypeError, match="friction_compensation"):
        LQR(CartPole(PAPER), friction_compensation=29.4)


def test_lqr_with_compensation_brings_the_cart_home():
    """Without compensation the cart stalls where |K_x x| = c (0.1 m for the default
    weights, lqr.default_weights); with it the closed loop is the linear one and x -> 0."""
    plant = CartPole(PAPER)
    s0 = [0.0, 0.0, math.pi / 6, 0.0]
    plain = simulate(plant, LQR(plant), s0, 15.0, integrator="rk4")
    comp = simulate(plant, LQR(plant, friction_compensation=True), s0, 15.0,
                    integrator="rk4")
    assert plain.completed and comp.completed
    assert abs(plain.s[-1, 0]) == pytest.approx(0.100, abs=2e-3)
    assert abs(comp.s[-1, 0]) < 5e-3
    assert np.all(np.abs(comp.u) <= PAPER.force_limit)


def test_compensated_controllers_run_in_the_fused_path_bit_for_bit():
    """The compensation is part of the compiled laws: the batch kernel and simulate agree."""
    from analysis import rollout_batch

    plant = CartPole(PAPER)
    with pytest.raises(ValueError, match="friction_compensation"):
        LQR(plant, friction_compensation=True).feedback_args()
    LQR(CartPole(CTMS), friction_compensation=True).feedback_args()   # nothing to compensate
    pid = PID(-200.0, -20.0, -100.0, friction_compensation=PAPER)
    with pytest.raises(ValueError, match="friction_compensation"):
        pid.kernel_options()
    s0 = [0.0, 0.0, 0.3, 0.0]
    fast = simulate_pid_batch(plant, [-200.0, -20.0, -100.0], s0, 2.0, pid=pid)
    ref = simulate(plant, pid, s0, 2.0)
    np.testing.assert_array_equal(fast.trajectory(0).s, ref.s)
    for friction in ("paper", "coulomb"):
        p = plant.with_params(friction=friction)
        lqr = LQR(p, friction_compensation=True)
        fast = rollout_batch(p, lqr, s0, 2.0)
        ref = simulate(p, lqr, s0, 2.0)
        np.testing.assert_array_equal(fast.trajectory(0).s, ref.s)
        np.testing.assert_array_equal(fast.trajectory(0).u, ref.u)


def test_pid_compensation_keeps_the_output_limits():
    pid = PID(-200.0, -20.0, -100.0, output_limits=(-250.0, 250.0), friction_compensation=PAPER,
              settings=PIDSettings(anti_windup="clamp"))
    plain = PID(-200.0, -20.0, -100.0, output_limits=(-250.0 + 29.4, 250.0 - 29.4),
                settings=PIDSettings(anti_windup="clamp"))
    rng = np.random.default_rng(2)
    for k in range(200):
        s = np.array([0.0, rng.normal(), rng.normal(0, 0.3), rng.normal()])
        u, f = pid(k * 1e-3, s), plain(k * 1e-3, s)
        assert -250.0 <= u <= 250.0
        assert u == pytest.approx(f + math.copysign(29.4, f) if f != 0 else 0.0, abs=1e-9)
    with pytest.raises(ValueError, match="output_limits"):
        PID(1.0, 0.0, 0.0, output_limits=(-20.0, 20.0), friction_compensation=PAPER)
