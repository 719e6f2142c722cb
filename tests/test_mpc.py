"""The nonlinear MPC: closed loop on the paper's plant, track limit, LQR equivalence near
upright, solver agreement, fallbacks, code generation, input validation.

Closed loops run on the plant at 1 ms with ``integrator="rk4"`` through
:func:`analysis.simulate`.
"""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from analysis import simulate
from controllers import LQR, MPC, MPCSettings
from controllers.mpc import codegen as _codegen
from plant import CTMS, PAPER, CartPole

from tests.flat_options import mpc

PLANT = CartPole(PAPER)
S0 = [0.0, 0.0, math.pi / 4, 0.0]
HAS_GCC = shutil.which("gcc") is not None


def run(ctrl, s0=S0, t_final=5.0):
    return simulate(PLANT, ctrl, s0, t_final, integrator="rk4")


@pytest.fixture(scope="module")
def default_run():
    return run(MPC(PLANT))


# -- closed loop ------------------------------------------------------------------------------
def test_catches_the_paper_start(default_run):
    tr = default_run
    assert tr.completed, tr.message
    assert abs(tr.s[-1, 2]) < 0.01 and abs(tr.s[-1, 0]) < 0.05        # at t = 5 s
    assert np.all(np.abs(tr.u) <= PAPER.force_limit)
    assert np.all(tr.info["solver_status"] == 0)
    assert np.all(np.isfinite(tr.info["solve_time"]))


@pytest.mark.slow
def test_track_limit_holds_at_every_plant_step():
    """Without a limit the catch from pi/4 swings the cart out to 2.27 m; with x_max = 2.2
    and 2.05 the limit binds and must hold at every 1 ms step, not only at the nodes and
    substeps (the default 1 cm margin covers the overshoot between substeps). 2.05 m is
    about the smallest track this MPC catches from pi/4 on (with 1.9 m the rod falls)."""
    free = run(MPC(PLANT), t_final=2.0)
    assert np.abs(free.s[:, 0]).max() > 2.25
    for x_max in (3.0, 2.2, 2.05):
        tr = run(MPC(PLANT, x_max=x_max))
        assert tr.completed, tr.message
        assert np.abs(tr.s[:, 0]).max() <= x_max
        assert abs(tr.s[-1, 2]) < 0.01 and abs(tr.s[-1, 0]) < 0.05
        assert np.abs(tr.s[:, 0]).max() > min(x_max, 2.27) - 0.03   # it used the track


def test_set_point_step():
    mpc = MPC(PLANT)
    assert mpc.x_ref == 0.0
    mpc.x_ref = 0.5
    tr = run(mpc, s0=[0.0, 0.0, 0.05, 0.0], t_final=8.0)
    assert tr.completed
    assert abs(tr.s[-1, 0] - 0.5) < 0.02 and abs(tr.s[-1, 2]) < 0.01
    mpc.set_reference(-1.0)
    assert mpc.x_ref == -1.0
    with pytest.raises(ValueError, match="x_ref"):
        mpc.x_ref = math.nan


def test_rti_catches_and_reports_feedback_time():
    tr = run(MPC(PLANT, settings=MPCSettings(solver="rti")))
    assert tr.completed
    assert abs(tr.s[-1, 2]) < 0.01 and abs(tr.s[-1, 0]) < 0.05
    assert np.all(tr.info["iterations"] == 1)
    assert np.all(tr.info["feedback_time"] <= tr.info["solve_time"])


def test_rti_step_is_the_qp_solution():
    """Near upright no constraint is active and the RTI feedback uses the QP's unconstrained
    minimiser: the first move is then the discrete LQR law (one Gauss-Newton step on a
    nearly linear problem; same tolerance reasoning as the SQP test). From pi/4 the force
    bound is active and the QP itself gives the bound."""
    lqr = LQR(PLANT, dt=0.05)
    rti = MPC(PLANT, settings=MPCSettings(solver="rti", substeps=5))
    s = np.array([1e-3, -2e-3, 1.5e-3, 1e-3])
    rti(0.0, s)
    f_lqr = float(-(lqr.K @ s)[0])
    assert rti.last_info["net_force"] == pytest.approx(f_lqr, rel=1e-4)
    rti.reset()
    rti(0.0, S0)
    assert rti.last_info["solver_status"] == 0
    assert abs(rti.last_info["net_force"]) == pytest.approx(rti.net_force_limit, rel=1e-9)


@pytest.mark.slow
def test_force_rate_limit():
    """Slow: with the rate limit binding the exact-Hessian SQP often fails and the IPOPT
    retry solves the sample."""
    du_max = 2000.0           # N/s: 100 N per 50 ms sample
    mpc = MPC(PLANT, settings=MPCSettings(du_max=du_max))
    tr = run(mpc, s0=[0.0, 0.0, 0.3, 0.0], t_final=1.5)
    assert tr.completed
    f = tr.info["net_force"][::50]
    assert np.any(np.abs(np.diff(f)) > 0.99 * du_max * mpc.dt)     # the limit binds
    assert np.all(np.abs(np.diff(np.r_[0.0, f])) <= du_max * mpc.dt * (1 + 1e-6) + 1e-6)


# -- optimality -------------------------------------------------------------------------------
def test_first_move_near_upright_is_the_discrete_lqr_law():
    """With inactive constraints and the DARE terminal weight the finite-horizon problem on
    the *linearised* model is solved exactly by the discrete LQR law; the MPC's model is
    the nonlinear RK4 one. Their first moves therefore differ by the linearisation error,
    which is quadratic in |s| (the dynamics are odd in (s, F), so in fact cubic), plus the
    RK4-vs-ZOH discretisation error: a local error ~(w h)^5 / 120 per substep (w = 4.4 rad/s,
    h = 10 ms: 1.4e-9) over the 100 substeps of the horizon, ~1.4e-7 relative, independent
    of |s|. Checked: the relative gap is below 1e-5 at |s| ~ 1e-3 and, dividing |s| by 10,
    shrinks by the quadratic factor 100 (with a 2x allowance) down to that 1.4e-7 floor."""
    lqr = LQR(PLANT, dt=0.05)
    mpc = MPC(PLANT,
              settings=MPCSettings(substeps=5))          # 10 ms RK4 substeps: a low discretisation floor
    np.testing.assert_allclose(mpc.K, lqr.K, rtol=1e-12)
    rng = np.random.default_rng(4)
    for _ in range(5):
        d = rng.normal(size=4) * [1e-3, 1e-3, 1e-3, 1e-3]
        gaps = []
        for scale in (1.0, 0.1):
            s = d * scale
            mpc.reset()
            mpc(0.0, s)
            f_lqr = float(-(lqr.K @ s)[0])
            f_mpc = mpc.last_info["net_force"]
            assert mpc.last_info["solver_status"] == 0
            gaps.append(abs(f_mpc - f_lqr) / abs(f_lqr))
        assert gaps[0] < 1e-5
        assert gaps[1] < max(gaps[0] / 50, 1.4e-7)


def test_sqp_and_ipopt_agree_on_random_states():
    sqp = MPC(PLANT)
    ipopt = MPC(PLANT, settings=MPCSettings(solver="ipopt"))
    rng = np.random.default_rng(5)
    for _ in range(20):
        s = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5),
                      rng.uniform(-1, 1)])
        sqp.reset()
        ipopt.reset()
        sqp(0.0, s)
        ipopt(0.0, s)
        assert sqp.last_info["solver_status"] == 0 and ipopt.last_info["solver_status"] == 0
        a, b = sqp.last_info["cost"], ipopt.last_info["cost"]
        assert abs(a - b) <= 1e-6 * abs(b)


def test_plan_properties_and_warm_start():
    mpc = MPC(PLANT, horizon=10)
    assert np.all(np.isnan(mpc.predicted_states))
    mpc(0.0, [0.0, 0.0, 0.2, 0.0])
    xs, fs = mpc.predicted_states, mpc.predicted_inputs
    assert xs.shape == (11, 4) and fs.shape == (10,)
    np.testing.assert_allclose(xs[0], [0.0, 0.0, 0.2, 0.0])
    assert np.all(np.abs(fs) <= mpc.net_force_limit + 1e-9)
    first = mpc.last_info["iterations"]
    # the next state as predicted: the shifted plan (the warm start) is nearly optimal
    # again (exactly so for a linear model with the DARE terminal weight)
    mpc(0.05, xs[1])
    assert mpc.last_info["iterations"] <= first
    np.testing.assert_allclose(mpc.predicted_states[:-1], xs[1:], atol=1e-2)
    np.testing.assert_allclose(mpc.predicted_inputs[:-1], fs[1:], atol=2.0)
    # the angle is wrapped: a state one turn further gives the same move
    mpc.reset()
    u0 = mpc(0.0, [0.0, 0.0, 0.2, 0.0])
    mpc.reset()
    assert mpc(0.0, [0.0, 0.0, 0.2 + 2 * math.pi, 0.0]) == pytest.approx(u0, rel=1e-9)


# -- failures ---------------------------------------------------------------------------------
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_injected_failure_gives_a_bounded_force(solver):
    """Cart 1 m out on a 0.1 m track: infeasible from the first node on."""
    mpc = MPC(PLANT, x_max=0.1, settings=MPCSettings(max_iter=1, solver=solver))
    for k, s in enumerate([[1.0, 0.5, 0.3, 0.0], [1.0, 2.0, -0.3, 1.0], [5.0, 0.0, 2.0, 0.0]]):
        u = mpc(0.05 * k, s)
        assert math.isfinite(u) and abs(u) <= PAPER.force_limit
        assert mpc.last_info["solver_status"] in (1.0, 2.0)


def test_not_converged_uses_the_shifted_plan():
    """At rest upright the guess is optimal (0 iterations); far away one SQP iteration (and
    no IPOPT retry) is not enough, so the previous plan's next force is applied."""
    mpc = MPC(PLANT, settings=MPCSettings(max_iter=1, retry=False))
    mpc(0.0, [0.0, 0.0, 0.0, 0.0])
    plan = mpc.predicted_inputs
    assert mpc.last_info["solver_status"] == 0
    u = mpc(0.05, [1.0, 2.0, -0.5, 3.0])
    assert mpc.last_info["solver_status"] == 1
    assert mpc.last_info["net_force"] == pytest.approx(plan[1])
    assert math.isfinite(u) and abs(u) <= PAPER.force_limit


@pytest.mark.parametrize("solver", ["sqp", "ipopt", "rti"])
def test_an_unlimited_plant_leaves_the_plan_unbounded(solver):
    """CTMS has no force limit, and the LQR beside the MPC commands what its law asks: the
    MPC plans with no bound either. From theta = 0.2 rad, theta_dot = 1 rad/s the discrete
    LQR law asks for more than three times CTMS's weight (M+m) g = 6.86 N (the bound the MPC
    once planned within, 69 % short of it). No constraint is active, so the MPC's first move
    is that law up to the rod's nonlinearity, a gap quadratic in the excursion: 1.0e-3 from
    0.1 rad at rest, so about 4e-3 here (the plan stays within 0.2 rad); 1e-2 allows 2.5x."""
    plant = CartPole(CTMS)
    weight = CTMS.total_mass * CTMS.g
    assert weight == pytest.approx((0.5 + 0.2) * 9.8, rel=1e-15)
    ctrl = MPC(plant, settings=MPCSettings(solver=solver, substeps=5))
    assert ctrl.force_limit == math.inf and ctrl.net_force_limit == math.inf
    s = np.array([0.0, 0.0, 0.2, 1.0])
    f_lqr = float(-(LQR(plant, dt=0.05).K @ s)[0])
    assert abs(f_lqr) > 3 * weight
    u = ctrl(0.0, s)
    assert ctrl.last_info["solver_status"] == 0
    assert u == pytest.approx(f_lqr, rel=1e-2)      # CTMS has no dry friction: u is F


def test_the_cold_start_from_hanging_solves_on_an_unlimited_plant():
    """With no force bound, the unbounded LQR law rolled out from hanging (the cold start's
    guess) runs off to non-finite states, and every solve from it failed (the LQR fallback
    then diverged); that guess is then the law saturated at the plant's input scale (6.8 N
    on CTMS, about its weight (M+m) g = 6.86 N). The swing-up settings' first solve from
    hanging succeeds, and its plan is unbounded (it asks for more than that weight)."""
    from controllers.mpc.controller import SWINGUP_OPTIONS

    ctrl = MPC(CartPole(CTMS), **SWINGUP_OPTIONS)
    u = ctrl(0.0, [0.0, 0.0, math.pi, 0.0])
    assert ctrl.last_info["solver_status"] == 0
    assert math.isfinite(u) and np.all(np.isfinite(ctrl.predicted_states))
    assert np.max(np.abs(ctrl.predicted_inputs)) > CTMS.total_mass * CTMS.g


def test_an_explicit_force_limit_still_bounds_the_plan_on_an_unlimited_plant():
    ctrl = MPC(CartPole(CTMS), settings=MPCSettings(force_limit=5.0))
    assert ctrl.force_limit == 5.0 and ctrl.net_force_limit == 5.0
    assert ctrl(0.0, [0.0, 0.0, 0.2, 1.0]) == -5.0       # the law asks for -22 N


# -- validation -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    ({"horizon": 0}, "horizon"), ({"horizon": 2.5}, "horizon"), ({"dt": 0.0}, "dt"),
    ({"dt": -0.05}, "dt"), ({"Q": [1, 1, -1, 1]}, "Q"), ({"Q": [[1, 2, 0, 0], [0, 1, 0, 0],
                                                            [0, 0, 1, 0], [0, 0, 0, 1]]}, "Q"),
    ({"R": -1.0}, "R"), ({"R": [[1.0, 0.0]]}, "R"), ({"x_max": 0.0}, "x_max"),
    ({"x_max": -1.0}, "x_max"), ({"solver": "osqp"}, "solver"), ({"substeps": 0}, "substeps"),
    ({"max_iter": 0}, "max_iter"), ({"du_max": 0.0}, "du_max"),
    ({"force_limit": 10.0}, "force_limit"), ({"codegen": True, "solver": "ipopt"}, "codegen"),
])
def test_bad_arguments_name_the_parameter(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=name):
        mpc(PLANT, **kwargs)


def test_sample_time_must_be_a_multiple_of_the_plant_step():
    with pytest.raises(ValueError, match="multiple"):
        simulate(PLANT, MPC(PLANT, horizon=5, dt=0.0015), S0, 0.1)


def test_bad_state_is_rejected():
    with pytest.raises(ValueError, match="s"):
        MPC(PLANT, horizon=5)(0.0, [0.0, math.nan, 0.0, 0.0])


# -- code generation --------------------------------------------------------------------------
def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.raises(RuntimeError, match="compiler"):
        MPC(PLANT, horizon=3, settings=MPCSettings(codegen=True))


@pytest.mark.slow
@pytest.mark.skipif(not HAS_GCC, reason="gcc is not on PATH")
@pytest.mark.parametrize("solver", ["sqp", "rti"])
def test_codegen_matches_and_is_cached(solver, monkeypatch, tmp_path):
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    kw = dict(horizon=5, dt=0.05, substeps=2, solver=solver)
    gen = mpc(PLANT, codegen=True, **kw)
    assert gen.compiled and len(list(tmp_path.glob("*.so"))) == 1
    again = mpc(PLANT, codegen=True, **kw)
    assert not again.compiled                      # served from the cache
    ref = mpc(PLANT, **kw)
    for k, s in enumerate([[0.0, 0.0, 0.3, 0.0], [0.1, -0.2, 0.2, -0.5], [0.2, 0.1, 0.0, 0.1]]):
        u_ref = ref(0.05 * k, s)
        assert gen(0.05 * k, s) == pytest.approx(u_ref, rel=1e-7, abs=1e-7)
        assert again(0.05 * k, s) == pytest.approx(u_ref, rel=1e-7, abs=1e-7)
    other = mpc(PLANT, codegen=True, **dict(kw, horizon=4))
    assert other.compiled                          # a different problem, a different key


def test_generated_code_is_written_to_its_folder_without_changing_the_working_folder(
        tmp_path, monkeypatch):
    """write_dependencies writes what CasADi's generate_dependencies writes (into the working
    folder), but into the folder it is given, and leaves the working folder alone."""
    import filecmp
    import os

    solver = MPC(CartPole(PAPER), horizon=4)._solver
    ref, out = tmp_path / "ref", tmp_path / "out"
    ref.mkdir()
    out.mkdir()
    monkeypatch.chdir(ref)
    solver.generate_dependencies("mpc_sqp.c")                # CasADi's own, into the cwd
    monkeypatch.chdir(tmp_path)
    _codegen.write_dependencies(solver, out / "mpc_sqp.c")
    assert os.getcwd() == str(tmp_path) and sorted(os.listdir(tmp_path)) == ["out", "ref"]
    assert os.listdir(out) == ["mpc_sqp.c"]
    assert filecmp.cmp(ref / "mpc_sqp.c", out / "mpc_sqp.c", shallow=False)


def test_in_place_solve_is_the_solver_call():
    """The SQP runs its nlpsol on preallocated arrays (controllers.mpc.codegen.Evaluator): the
    same numbers, to the bit, as the solver called with the same inputs the usual way, on a
    cold and on a warm-started solve."""
    mpc = MPC(PLANT, horizon=8)
    for s in ([0.1, 0.2, 0.3, 0.1], [0.12, 0.3, 0.25, -0.2]):
        s = np.array(s)
        w0 = mpc._initial_guess(s)
        par = np.r_[s, mpc.x_ref, mpc._f_prev]
        sol = mpc._solver(x0=w0, p=par, lbx=mpc._lbw, ubx=mpc._ubw, lbg=mpc._lbg,
                          ubg=mpc._ubg, lam_x0=mpc._lam_x, lam_g0=mpc._lam_g)
        iters = mpc._solver.stats()["iter_count"]
        ok, n, w, lam_x, lam_g = mpc._solve(mpc._solver_eval, w0, par)
        assert ok and n == iters > 0
        for name, got in (("x", w), ("lam_x", lam_x), ("lam_g", lam_g)):
            np.testing.assert_array_equal(got, np.array(sol[name]).ravel())
        assert mpc._cost(w, par) == float(sol["f"])
        mpc(0.0, s)                       # moves the warm start on
        np.testing.assert_array_equal(mpc.predicted_inputs, w[4:40:5])
