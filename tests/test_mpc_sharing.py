"""The MPC's per-process solver sharing and its QP iteration bound."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from controllers import MPC, MPCSettings
from controllers.mpc import nlp as mpc_module
from plant import PAPER, CartPole

S0 = [0.0, 0.0, math.pi / 4, 0.0]


def _run(ctrl):
    tr = simulate(CartPole(PAPER), ctrl, S0, 2.0)
    return tr.s, tr.u


def test_an_mpc_built_again_shares_the_solver_and_its_results():
    plant = CartPole(PAPER)
    mpc_module._SOLVERS.clear()
    a = MPC(plant, horizon=10)
    b = MPC(plant, horizon=10)
    assert b._solver is a._solver                   # built once in this process
    other = MPC(plant, horizon=11)                  # another problem: its own solver
    assert other._solver is not a._solver
    sa, ua = _run(a)
    mpc_module._SOLVERS.clear()
    c = MPC(plant, horizon=10)                      # built from scratch
    assert c._solver is not a._solver
    sb, ub = _run(b)
    sc, uc = _run(c)
    assert np.array_equal(sa, sb) and np.array_equal(ua, ub)
    assert np.array_equal(sa, sc) and np.array_equal(ua, uc)


def test_the_cache_is_bounded():
    plant = CartPole(PAPER)
    mpc_module._SOLVERS.clear()
    for n in range(2, 2 + mpc_module.SOLVER_CACHE_SIZE + 3):
        MPC(plant, horizon=n, settings=MPCSettings(retry=False))
    assert len(mpc_module._SOLVERS) == mpc_module.SOLVER_CACHE_SIZE


def test_a_deadline_solver_is_never_shared():
    plant = CartPole(PAPER)
    a = MPC(plant, horizon=10, settings=MPCSettings(deadline=0.5))
    b = MPC(plant, horizon=10, settings=MPCSettings(deadline=0.5))
    assert a._solver is not b._solver                # its callback holds its own MPC


def test_qp_max_iter_bounds_the_qp_and_leaves_warm_started_runs_alone():
    plant = CartPole(PAPER)
    free, capped = MPC(plant, horizon=10), MPC(plant, horizon=10,
                                               settings=MPCSettings(qp_max_iter=50))
    assert capped._solver is not free._solver
    # from pi/4 every QP needs far fewer than 50 iterations: the same run
    s1, u1 = _run(free)
    s2, u2 = _run(capped)
    assert np.array_equal(s1, s2) and np.array_equal(u1, u2)
    # far from upright a cold QP takes many iterations: one is not enough (the solve fails
    # and the LQR fallback acts), 50 reach the same optimum as qrqp's own 1000
    far = [0.0, 0.0, math.pi - 0.3, 0.0]
    ref = MPC(plant, horizon=10, settings=MPCSettings(retry=False))
    u_ref = ref(0.0, far)
    assert ref.last_info["solver_status"] == 0
    one = MPC(plant, horizon=10, settings=MPCSettings(qp_max_iter=1, retry=False))
    one(0.0, far)
    assert one.last_info["solver_status"] != 0
    fifty = MPC(plant, horizon=10, settings=MPCSettings(qp_max_iter=50, retry=False))
    assert fifty(0.0, far) == pytest.approx(u_ref, rel=1e-9)
    assert fifty.last_info["solver_status"] == 0


@pytest.mark.parametrize("bad", [0, -3, 2.5, "10"])
def test_qp_max_iter_is_checked(bad):
    with pytest.raises((ValueError, TypeError), match="qp_max_iter"):
        MPC(CartPole(PAPER), horizon=5, settings=MPCSettings(qp_max_iter=bad))
