"""Swing-up from hanging: the energy-based SwingUp with its LQR catch, and the MPC alone.

Closed loops on the paper's plant at 1 ms with ``integrator="rk4"`` (analysis.simulate).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from controllers import LQR, MPC, SwingUp, wrap_angle
from controllers.mpc.controller import SWINGUP_OPTIONS
from plant import PAPER, CartPole, Loop

PLANT = CartPole(PAPER)
HANGING = [0.0, 0.0, math.pi, 0.0]


def balanced_since(tr, tol=0.01):
    """First time after which |wrap(theta)| < tol for the rest of the run (None: never)."""
    th = np.abs((tr.s[:, 2] + math.pi) % (2 * math.pi) - math.pi)
    bad = np.nonzero(th >= tol)[0]
    if bad.size == 0:
        return 0.0
    if bad[-1] + 1 >= th.size:
        return None
    return float(tr.t[bad[-1] + 1])


@pytest.fixture(scope="module")
def swing_run():
    return simulate(PLANT, SwingUp(PLANT), HANGING, 12.0, integrator="rk4")


def test_swings_up_and_balances(swing_run):
    """Balanced well before the end, the cart on a 3 m track, the force within the limit;
    docs/results.md has the run's measured numbers. The bounds below leave margin."""
    tr = swing_run
    assert tr.completed, tr.message
    t_bal = balanced_since(tr)
    assert t_bal is not None and t_bal < 8.0
    assert abs(wrap_angle(tr.s[-1, 2])) < 0.01 and abs(tr.s[-1, 0]) < 0.05
    assert np.abs(tr.s[:, 0]).max() <= 1.5                   # a 3 m track suffices
    assert np.all(np.abs(tr.u) <= PAPER.force_limit)


def test_hands_over_once_without_chatter(swing_run):
    mode = swing_run.info["mode"]
    assert mode[0] == 0.0 and mode[-1] == 1.0
    assert np.count_nonzero(np.diff(mode)) == 1
    # the energy was pumped to the upright value (0) before the catch
    k = int(np.argmax(mode > 0.5))
    assert abs(swing_run.info["energy"][k]) < 0.1 * 2 * PAPER.m * PAPER.g * PAPER.l


def test_starts_from_exact_rest_with_a_push_along_plus_x():
    ctrl = SwingUp(PLANT)
    assert ctrl(0.0, HANGING) > 0.0
    assert ctrl.last_info["mode"] == 0.0


def test_balance_phase_is_the_lqr_with_wrapped_angle():
    ctrl = SwingUp(PLANT)
    s = np.array([0.01, 0.0, 2 * math.pi + 0.05, 0.0])     # upright after one full turn
    u = ctrl(0.0, s)
    assert ctrl.mode == 1
    ref = ctrl.lqr
    ref.reset()
    assert u == ref(0.0, s)
    assert ctrl.lqr.friction_compensation


def test_validation():
    with pytest.raises(ValueError, match="release_angle"):
        SwingUp(PLANT, catch_angle=0.5, release_angle=0.4)
    with pytest.raises(ValueError, match="energy_gain"):
        SwingUp(PLANT, energy_gain=0.0)
    with pytest.raises(TypeError, match="plant"):
        SwingUp(PAPER)


#: The MPC configuration that swings the rod up by itself (controllers.mpc.controller notes): a 3 s
#: horizon, the benchmark's weights (a light cart-speed weight leaves the cart free to pump)
#: and a generous IPOPT budget for the cold start from hanging, where the SQP fails.


@pytest.mark.slow
def test_mpc_swings_up_by_itself():
    """Balanced (|theta| < 0.01 rad) before 6 s, the cart on a 3 m track, every sample
    solved (the line-up's run of these settings is measured in docs/results.md)."""
    mpc = MPC(PLANT, **SWINGUP_OPTIONS)
    tr = simulate(PLANT, mpc, HANGING, 7.0, integrator="rk4")
    assert tr.completed, tr.message
    t_bal = balanced_since(tr)
    assert t_bal is not None and t_bal < 6.0
    assert np.abs(tr.s[:, 0]).max() <= 3.0
    assert np.all(np.abs(tr.u) <= PAPER.force_limit)
    assert np.all(tr.info["solver_status"] == 0)


@pytest.mark.parametrize("theta0", [math.pi / 6, math.pi / 4])
def test_catches_a_rod_released_tilted(theta0):
    """From a tilted start the LQR catches at once (catch_angle 0.8 rad): no swing phase,
    balanced on a 3 m track."""
    from analysis.evaluation.verdict import success

    tr = simulate(PLANT, SwingUp(PLANT), [0.0, 0.0, theta0, 0.0], 15.0, integrator="rk4",
                  loop=Loop(theta_limit=math.pi / 2))
    assert success(tr, 3.0).ok
    assert np.all(tr.info["mode"] == 1.0)


def test_a_sample_time_makes_the_catch_a_discrete_design():
    ctrl = SwingUp(PLANT, dt=0.01)
    assert ctrl.dt == 0.01
    tr = simulate(PLANT, ctrl, [0.0, 0.0, math.pi / 6, 0.0], 10.0, integrator="rk4")
    assert tr.completed and abs(tr.s[-1, 2]) < 0.01
    with pytest.raises(ValueError, match="dt"):
        SwingUp(PLANT, dt=0.01, lqr=LQR(PLANT))
