"""The MPC's real-time iteration: the merged preparation (``rti_next``) against the two
steps it replaces, the unconstrained minimiser's affine law against a numpy solve, the
condensed step against an uncondensed Gauss-Newton QP built here from the MPC's own NLP, the
preparation made before the measurement being the one the next call uses, and the generated
code against the interpreted functions.
"""
from __future__ import annotations

import math
import shutil

import casadi as ca
import numpy as np
import pytest

from controllers import MPC, MPCSettings
from controllers.mpc.rti import PREP_OUTPUTS
from plant import PAPER, CartPole

from tests.flat_options import mpc as make_mpc

PLANT = CartPole(PAPER)
S0 = [0.0, 0.0, math.pi / 4, 0.0]
HAS_GCC = shutil.which("gcc") is not None
#: Small problems with every kind of constraint row: none, the track (substep rows too)
#: and the force rate.
VARIANTS = [dict(horizon=8), dict(horizon=8, x_max=2.0, substeps=3),
            dict(horizon=6, du_max=2000.0)]


def _states(mpc, n=4):
    """A short closed loop's measured states (the plant stepped by the MPC's own model)."""
    s, out = np.array(S0), []
    for k in range(n):
        out.append(s.copy())
        mpc(0.05 * k, s)
        s = mpc._step_sample(s, mpc.last_info["net_force"]) + [0.0, 0.01, -0.005, 0.02]
    return out


def _dense(fn_out):
    return np.array(ca.densify(fn_out))


@pytest.mark.parametrize("kw", VARIANTS)
def test_merged_preparation_equals_expand_shift_prepare(kw):
    """rti_next(wl, lin, dF, ds, x_ref, f) = rti_prep(shift(expand(wl, dF, ds))) to 1e-12,
    where the shift is MPC._store's numpy one (the SQP's warm start) and expand linearises
    about wl again instead of reading the preparation's lin."""
    mpc = make_mpc(PLANT, solver="rti", **kw)
    ref = make_mpc(PLANT, solver="sqp", **kw)          # its _store: the numpy shift
    rng = np.random.default_rng(3)
    for s in _states(mpc):
        wl = mpc._guess.copy()
        dF = rng.normal(scale=5.0, size=mpc.horizon)
        ds = rng.normal(scale=1e-2, size=4)
        f = float(wl[4] + dF[0])
        lin = mpc._prep(wl, np.r_[wl[:4], 0.0, mpc._f_prev])[-1]
        out = mpc._rti_next_fn(wl, lin, dF, ds, 0.0, f)
        w = np.array(mpc._expand(wl, dF, ds)).ravel()    # linearised about wl itself
        np.testing.assert_allclose(np.array(out[0]).ravel(), w, rtol=1e-13, atol=1e-12)
        ref._plan_age = None
        ref._store(w, np.zeros(ref._nw), np.zeros(ref._lbg.size))
        np.testing.assert_allclose(np.array(out[2]).ravel(), ref._guess, rtol=1e-12,
                                   atol=1e-12)
        assert float(out[1]) == pytest.approx(ref._cost(w, np.r_[s, 0.0, f]), rel=1e-12)
        par = np.r_[ref._guess[:4], 0.0, f]
        two_step = mpc._prep(ref._guess, par)
        for name, a, b in zip(PREP_OUTPUTS, out[3:], two_step):
            a, b = _dense(a), _dense(b)
            scale = max(1.0, np.abs(b).max(initial=0.0))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale, err_msg=name)


def test_affine_law_is_the_unconstrained_minimiser():
    """a = -H^-1 g0 and B = -H^-1 G (the LDL' solve inside rti_prep) against numpy's LU
    solve."""
    mpc = MPC(PLANT, horizon=12, settings=MPCSettings(solver="rti"))
    _states(mpc, 2)
    H, g0, G, *_, a, B, _ = mpc._prep(mpc._guess, np.r_[mpc._guess[:4], 0.0, 0.0])
    H, g0, G = _dense(H), _dense(g0), _dense(G)
    want = -np.linalg.solve(H, np.column_stack([g0, G]))
    np.testing.assert_allclose(_dense(a).ravel(), want[:, 0], rtol=1e-9,
                               atol=1e-12 * np.abs(want[:, 0]).max())
    np.testing.assert_allclose(_dense(B), want[:, 1:], rtol=1e-9,
                               atol=1e-12 * np.abs(want[:, 1:]).max())


def _sparse_gauss_newton_step(mpc, wl, s):
    """The RTI step solved here independently: the MPC's multiple-shooting NLP linearised
    about ``wl`` (its constraints, the exact Hessian of its quadratic cost), one sparse QP
    (qrqp) with the measurement in the first row; returns the plan's forces."""
    w, p, g, J = mpc._w, mpc._p, mpc._g, mpc._J
    lin = ca.Function("lin", [w, p], [g, ca.jacobian(g, w), ca.gradient(J, w),
                                      ca.hessian(J, w)[0]])
    par = np.r_[s, mpc.x_ref, mpc._f_prev]
    gv, A, gf, H = lin(wl, par)
    qp = ca.conic("check", "qrqp", {"h": H.sparsity(), "a": A.sparsity()},
                  {"print_iter": False, "print_header": False, "print_info": False})
    sol = qp(h=H, g=gf, a=A, lba=mpc._lbg - gv, uba=mpc._ubg - gv, lbx=mpc._lbw - wl,
             ubx=mpc._ubw - wl)
    return (wl + np.array(sol["x"]).ravel())[4:5 * mpc.horizon:5]


@pytest.mark.parametrize("kw", VARIANTS[:2])
def test_condensed_step_is_the_sparse_gauss_newton_step_about_the_shifted_guess(kw):
    """Each call's plan is one Gauss-Newton QP about the guess prepared before the
    measurement (the previous plan shifted, its *predicted* first state), solved here
    uncondensed: same forces to 1e-6 N (the QP solvers' tolerance; forces of ~400 N)."""
    mpc = make_mpc(PLANT, solver="rti", **kw)
    for k, s in enumerate([np.array(S0), np.array([0.05, 0.2, 0.5, -0.3]),
                           np.array([0.1, 0.3, 0.3, -0.6])]):
        wl = (np.array(mpc._lqr_rollout(s, 0.0)).ravel() if mpc._guess is None
              else mpc._guess.copy())
        want = _sparse_gauss_newton_step(mpc, wl, s)
        mpc(0.05 * k, s)
        assert mpc.last_info["solver_status"] == 0
        np.testing.assert_allclose(mpc.predicted_inputs, want, rtol=0, atol=1e-6)


def test_the_preparation_is_made_before_the_measurement_and_used():
    """In a closed loop only the first call prepares at the measured state; every later one
    uses the preparation made after the previous call. A new x_ref or a guess moved by a
    whole turn makes it stale, and the call prepares again."""
    mpc = MPC(PLANT, horizon=10, settings=MPCSettings(solver="rti"))
    count = [0]
    ev = mpc._ev_prep
    run = ev.__call__

    class Counting:
        def __init__(self):
            self.args, self.res = ev.args, ev.res

        def __call__(self):
            count[0] += 1
            return run()

    mpc._ev_prep = Counting()
    states = _states(mpc, 5)
    assert count[0] == 1
    assert mpc.last_info["solver_status"] == 0
    s = states[-1]
    mpc(0.25, s)
    assert count[0] == 1
    mpc.x_ref = 0.1
    mpc(0.3, s)
    assert count[0] == 2
    mpc(0.35, s)
    assert count[0] == 2
    mpc._guess[2::5] += 2 * math.pi                 # a guess a whole turn off is turned back
    mpc(0.4, s)
    assert count[0] == 3 and mpc.last_info["solver_status"] == 0
    mpc(0.45, s)
    assert count[0] == 3


def test_failed_step_keeps_the_shifted_plan_and_prepares_from_it():
    """A QP that cannot meet the track (cart far out) keeps the previous plan shifted
    (status 1) and the next preparation is made from its shift (rti_from_plan)."""
    mpc = MPC(PLANT, horizon=8, x_max=0.5, settings=MPCSettings(solver="rti"))
    mpc(0.0, [0.0, 0.0, 0.05, 0.0])
    plan = mpc.predicted_inputs
    assert mpc.last_info["solver_status"] == 0
    mpc(0.05, [0.49, 3.0, 0.0, 0.0])
    assert mpc.last_info["solver_status"] == 1
    assert mpc.last_info["net_force"] == pytest.approx(plan[1], rel=1e-12)
    np.testing.assert_array_equal(mpc._prepared.wl, mpc._ev_plan.out["guess"])
    assert mpc.last_info["cost"] == pytest.approx(
        mpc._cost(mpc._ev_plan.out["plan"], np.r_[np.zeros(4), 0.0, 0.0]), rel=1e-12)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_GCC, reason="gcc is not on PATH")
def test_generated_rti_matches_the_interpreted_one(monkeypatch, tmp_path):
    """The generated preparation and QP give the interpreted RTI's first control to 1e-9
    (relative; measured 1e-13) and the same plans along a short loop."""
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    kw = dict(solver="rti", horizon=6, x_max=2.0, substeps=2)
    gen, ref = make_mpc(PLANT, codegen=True, **kw), make_mpc(PLANT, **kw)
    assert gen(0.0, S0) == pytest.approx(ref(0.0, S0), rel=1e-9)
    for k, s in enumerate([[0.1, 0.5, 0.6, -1.0], [0.2, 0.6, 0.4, -1.5]]):
        assert gen(0.05 * (k + 1), s) == pytest.approx(ref(0.05 * (k + 1), s), rel=1e-9)
        np.testing.assert_allclose(gen.predicted_states, ref.predicted_states, rtol=1e-9,
                                   atol=1e-9)
        assert gen.last_info["solver_status"] == ref.last_info["solver_status"] == 0


def test_an_rti_mpc_of_the_same_problem_reuses_the_library_built_in_this_process():
    """The second MPC of one problem loads the generated library (no symbolic build) and runs
    the same samples to the bit; another problem (a track limit) gets its own."""
    import numpy as np

    from analysis import simulate
    from controllers.mpc import rti as mpc_rti
    from plant import PAPER, CartPole

    plant = CartPole(PAPER)
    kw = dict(horizon=12, dt=0.02, solver="rti", codegen=True, qp_max_iter=40)
    a = make_mpc(plant, **kw)
    n = len(mpc_rti._BUILT)
    b = make_mpc(plant, **kw)
    assert len(mpc_rti._BUILT) == n and not b._compiled
    ta = simulate(plant, a, [0.0, 0.0, 0.3, 0.0], 1.0)
    tb = simulate(plant, b, [0.0, 0.0, 0.3, 0.0], 1.0)
    assert np.array_equal(ta.s, tb.s) and np.array_equal(ta.u, tb.u)
    make_mpc(plant, x_max=3.0, **kw)
    assert len(mpc_rti._BUILT) == min(n + 1, mpc_rti.RTI_CACHE_SIZE)
