"""The push, noise and delay sweeps (:mod:`analysis.robustness.stress`)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analysis import simulate
from analysis.linear.stability import margins
from analysis.robustness.stress import (SWEEP_DT, delay_sweep, noise_sweep, push_state, push_sweep)
from analysis.evaluation.verdict import success
from controllers import LQR
from plant import PAPER, CartPole, Loop

#: The paper plant without dry friction: the linear loop's own assumptions.
LINEAR = CartPole(dataclasses.replace(PAPER, friction="none", mu=0.0, name="paper, no friction"))


def lqr_factory(plant, dt=None):
    return LQR(plant, dt=dt)


def test_push_state_is_the_impulse_through_the_inverse_mass_matrix():
    """Paper plant at upright: M(q) = [[M + m, -m l], [-m l, m l^2]] = [[10, -5], [-5, 5]],
    so an impulse J on the cart gives x_dot = theta_dot = J / 5 (by hand)."""
    s = push_state(CartPole(PAPER), 20.0)
    np.testing.assert_allclose(s, [0.0, 4.0, 0.0, 4.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(push_state(CartPole(PAPER), -5.0), [0, -1.0, 0, -1.0],
                               rtol=1e-12, atol=1e-12)


def test_the_lqr_fails_near_its_predicted_delay_margin():
    """The discrete LQR at 100 Hz on the frictionless plant: the sweep's failure delay (1 ms
    resolution) lies within 10 % of the delay margin of its sampled loop. The tolerance: the
    delay is whole 1 ms plant steps (4 % of a 25 ms margin), the margin is that of the
    discrete loop, which treats the extra delay as a phase lag on its sampled frequency
    response (a delay that is not a whole number of samples also changes the aliased part,
    small here because the plant rolls off as 1/s^2), and the 0.1 rad start is nonlinear at
    the percent level. Beyond the failure the harness's pure input delay (compute_delay)
    fails too, and below it balances: the measurement delay the kernel applies is the same
    loop delay."""
    r = delay_sweep(LINEAR, {"LQR": lqr_factory}, levels=(0.0, 0.01, 0.02, 0.04, 0.08))
    pred = r.predicted_margin["LQR"]
    m = margins(LINEAR, LQR(LINEAR, dt=SWEEP_DT))
    assert pred == m.delay_margin and 0.015 < pred < 0.04
    fail = r.failure_level["LQR"]
    assert abs(fail - pred) <= 0.1 * pred, (fail, pred)
    i = r.row("LQR")
    assert r.success_rate[i, 0] == 1.0 and r.success_rate[i, -1] == 0.0
    assert np.all(r.runs[i] == 1)
    s0 = (0.0, 0.0, 0.1, 0.0)
    for lag, ok in ((fail - 0.003, True), (fail + 0.003, False)):
        tr = simulate(LINEAR, LQR(LINEAR, dt=SWEEP_DT), s0, 10.0, record_info=False,
                      loop=Loop(compute_delay=lag, theta_limit=math.pi / 2))
        assert success(tr, track=5.0).ok is ok, lag


def test_the_noise_sweep_is_monotone_for_the_lqr():
    """With full-state noise of std sigma the LQR's force is u = -K (s + n): its RMS grows
    with sigma (sqrt(u_0^2 + sigma^2 K diag(unit)^2 K')), and the loop stays successful at
    small noise; every noisy level ran five seeds."""
    r = noise_sweep(LINEAR, {"LQR": lqr_factory}, levels=(0.0, 1.0, 4.0, 16.0))
    i = r.row("LQR")
    assert np.all(np.diff(r.force_rms[i]) > 0), r.force_rms[i]
    assert r.success_rate[i, 0] == 1.0
    assert np.all(np.diff(r.success_rate[i]) <= 0)
    assert list(r.runs[i]) == [1, 5, 5, 5]
    assert np.all(np.diff(r.cost[i][np.isfinite(r.cost[i])]) > 0)


def test_the_push_sweep_recovers_later_from_larger_pushes():
    r = push_sweep(LINEAR, {"LQR": lqr_factory}, levels=(5.0, 20.0, 2000.0))
    i = r.row("LQR")
    assert list(r.success_rate[i]) == [1.0, 1.0, 0.0]      # 2000 N s: 400 m/s, beyond 500 N
    assert r.recovery[i, 1] > r.recovery[i, 0] > 0.0
    assert r.failure_level["LQR"] == 2000.0


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="levels"):
        delay_sweep(LINEAR, {"LQR": lqr_factory}, levels=(0.02, 0.01))
    with pytest.raises(ValueError, match="levels"):
        push_sweep(LINEAR, {"LQR": lqr_factory}, levels=(0.0, 1.0))
    with pytest.raises(TypeError, match="factories"):
        noise_sweep(LINEAR, {})
    with pytest.raises(TypeError, match="plant"):
        noise_sweep(PAPER, {"LQR": lqr_factory})
    with pytest.raises(ValueError, match="seed"):
        noise_sweep(LINEAR, {"LQR": lqr_factory}, seed=-1)
    with pytest.raises(ValueError, match="name"):
        push_sweep(LINEAR, {"LQR": lqr_factory}, levels=(5.0,)).row("MPC")
