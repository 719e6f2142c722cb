"""Offset-free MPC: the disturbance estimate enters the NLP as a force, the EKF's augmented
state estimates a constant push, the steady-state error vanishes under one, and the
model-mismatch scenario succeeds.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from analysis.scenarios.scenario import load_scenarios
from analysis.evaluation.verdict import success, tail_max_abs_theta
from controllers import MPC, EKFSettings, ExtendedKalmanFilter, MPCSettings, OffsetFreeMPC
from controllers.estimators.ekf import default_disturbance_variance
from plant import ENCODERS, PAPER, CartPole, Loop
from analysis import SUITE_DIR
from tests.flat_options import mpc

from .reference import ZeroForce

PLANT = CartPole(PAPER)
PUSH = 60.0            # N, above the paper's dead zone c = 0.3 * 10 * 9.8 = 29.4 N


def _push(t):
    return PUSH if t >= 1.0 else 0.0


def test_the_disturbance_is_a_force_in_the_prediction():
    # unconstrained near upright: the plan with d is the plan without it shifted by -d
    # (the cost weighs F + d, the model steps F + d), so the net forces differ by d exactly
    s = [0.0, 0.0, 0.05, 0.0]
    plain, of = MPC(PLANT, horizon=10), MPC(PLANT, horizon=10,
                                            settings=MPCSettings(offset_free=True))
    plain(0.0, s)
    of(0.0, [*s, 7.5])
    assert of.last_info["solver_status"] == 0
    assert of.last_info["net_force"] + 7.5 == pytest.approx(plain.last_info["net_force"],
                                                            abs=1e-6)
    # a 4-entry state is d = 0: the same force as the plain MPC
    of.reset()
    assert of(0.0, s) == pytest.approx(plain(0.0, s), abs=1e-9)


def test_ekf_estimates_a_constant_push_in_open_loop():
    # the rod hanging, no dry friction: a 5 N push swings it and moves the cart; with no
    # command the only force is the push, so the filter's fifth state must find 5 N
    plant = CartPole(PAPER).with_params(mu=0.0)
    ekf = ExtendedKalmanFilter(plant, ENCODERS, 0.02, x0=[0.0, 0.0, math.pi, 0.0],
                               settings=EKFSettings(disturbance=True, QD=1.0))
    tr = simulate(plant, ZeroForce(), [0.0, 0.0, math.pi, 0.0], 3.0, integrator="rk4",
                  loop=Loop(disturbance=lambda t: 5.0))
    for k in range(0, 3001, 20):
        x = ekf.update(k * 1e-3, [tr.s[k, 0], np.nan, tr.s[k, 2], np.nan], 0.0)
    assert x.shape == (5,) and ekf.P.shape == (5, 5)
    assert x[4] == pytest.approx(5.0, rel=0.02)
    assert ekf.last_info["xhat[4]"] == x[4]


@pytest.mark.slow
def test_no_steady_state_error_under_a_constant_push():
    tr = simulate(PLANT, OffsetFreeMPC(PLANT), [0.0, 0.0, 0.1, 0.0], 15.0,
                  loop=Loop(disturbance=_push))
    assert tr.completed, tr.message
    last = slice(-1000, None)
    assert np.max(np.abs(tr.s[last, 0])) < 1e-4          # cart back at x_ref = 0
    assert np.max(np.abs(tr.s[last, 2])) < 1e-5
    assert tr.info["xhat[4]"][-1] == pytest.approx(PUSH, rel=1e-3)
    # without the disturbance state the same MPC is left oscillating about an offset
    plain = simulate(PLANT, MPC(PLANT, dt=0.02, horizon=50), [0.0, 0.0, 0.1, 0.0], 15.0,
                     loop=Loop(disturbance=_push))
    assert np.max(np.abs(plain.s[last, 0])) > 100 * np.max(np.abs(tr.s[last, 0]))


@pytest.mark.slow
def test_succeeds_on_model_mismatch_where_the_mpc_fails():
    suite = load_scenarios(SUITE_DIR)
    sc = next(s for s in suite if s.name == "model mismatch")
    tr = sc.simulate(OffsetFreeMPC(sc.controller_plant()))
    assert success(tr).ok, success(tr).reason
    assert tail_max_abs_theta(tr) < 1e-4
    plain = sc.simulate(MPC(sc.controller_plant()))
    assert not success(plain).ok and tail_max_abs_theta(plain) > 0.05


@pytest.mark.parametrize("kwargs, name", [
    (dict(offset_free=1), "offset_free"),
    (dict(offset_free=True, solver="rti"), "offset_free"),
])
def test_bad_mpc_arguments(kwargs, name):
    with pytest.raises((TypeError, ValueError), match=name):
        mpc(PLANT, **kwargs)


def test_bad_filter_arguments():
    with pytest.raises(ValueError, match="QD"):
        ExtendedKalmanFilter(PLANT, settings=EKFSettings(disturbance=True, QD=-1.0))
    with pytest.raises(ValueError, match="QD"):
        ExtendedKalmanFilter(PLANT, settings=EKFSettings(QD=1.0))
    with pytest.raises(TypeError, match="offset_free"):     # its settings always say True
        OffsetFreeMPC(PLANT, offset_free=False)
    with pytest.raises(ValueError, match="disturbance"):
        MPC(PLANT, settings=MPCSettings(offset_free=True))(0.0, [0.0, 0.0, 0.0, 0.0, math.nan])
    assert default_disturbance_variance(PLANT) == pytest.approx((0.1 * 10 * 9.8) ** 2)


def test_on_the_double_pendulum_a_constant_push_leaves_no_cart_offset():
    """A constant 5 N push on the double pendulum's cart. The plain MPC (exact state) comes
    to rest at its exact rest point: the links upright and the cart where the MPC's own
    command cancels the push, MPC(x*, 0, ..., 0) = -5 N, solved here by root finding on
    the controller alone; it is 5 cm off. The offset-free MPC, from the encoders
    (Sensor.encoders, its default), estimates the push and holds the cart at the target
    (0) to within the encoders' limit cycle of a few millimetres, and both links upright."""
    from scipy.optimize import brentq

    from plant import Sensor
    from plant.mechanisms import double_cart_pole

    mech = double_cart_pole()
    push = 5.0
    s0 = [0.0, 0.0, 0.02, 0.0, -0.02, 0.0]
    loop = Loop(disturbance=lambda t: push)
    plain = MPC(mech, dt=0.02, horizon=20)

    def command_at_rest(x):
        plain.reset()
        return plain(0.0, [x, 0.0, 0.0, 0.0, 0.0, 0.0]) + push

    x_rest = brentq(command_at_rest, 0.0, 0.5, xtol=1e-12)
    assert x_rest > 0.04
    tr = simulate(mech, plain, s0, 10.0, 1e-3, "rk4", loop=loop)
    assert tr.completed
    np.testing.assert_allclose(tr.s[-1], [x_rest, 0, 0, 0, 0, 0], atol=1e-5)

    of = OffsetFreeMPC(mech, horizon=20)
    assert of.sensor == Sensor.encoders(mech) and of.reads == ("x", "theta1", "theta2")
    tr = simulate(mech, of, s0, 10.0, 1e-3, "rk4", sensor=of.sensor, loop=loop)
    assert tr.completed
    last = tr.s[-2000:]                       # the closing 2 s
    assert np.max(np.abs(last[:, 0])) < 0.2 * x_rest
    assert abs(np.mean(last[:, 0])) < 0.1 * x_rest
    assert np.max(np.abs(last[:, [2, 4]])) < 0.01
    assert of.disturbance == pytest.approx(push, rel=0.1)
