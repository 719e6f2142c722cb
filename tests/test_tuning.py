"""PID tuning (analysis.tuning.tune, cartpole tune, the reproduction of the paper's optimisations).

Oracles: a plain-Python rollout written here (the paper's scheme with the reference physics
of conftest.py, solved by LU), scipy's own finite differences and optimisers run on the same
objective, python-free closed forms for the scenario grid and the stabilising box, and the
exact linearisation of the plant for closed-loop stability.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.optimize as so
from scipy.optimize._numdiff import approx_derivative

from analysis import BatchSettings, SearchSettings, simulate, simulate_pid_batch, tune_pid
from analysis.simulation.fused import ST_SUM_ABS_TH, ST_SUM_TH2
from analysis.tuning.objective import (FD_STEP, PAPER_MAE_GAINS, PAPER_RMSE_GAINS,
                                       evaluate_objective, fd_points, margins_ms)
from analysis.scenarios.scenario import Scenario, scenario_grid
from analysis.tuning.tune import TuningResult, stabilising_bounds
from tests.flat_options import tune
from controllers import PID
from plant import PAPER, CartPole, Loop
from plant.dynamics import accel_kernel
from plant.linearization import jacobians
from reports.cli import main

PLANT = CartPole(PAPER)
S0 = (0.0, 0.0, math.pi / 4, 0.0)


# -- independent references -------------------------------------------------------------------
def python_rollout(ref, params, gains, s0=S0, n=2000, dt=1e-3):
    """The paper's scheme written out: stored accelerations move the state, then the
    accelerations of the old state under the new force are stored; PID per REPRODUCTION.md.
    Returns recorded theta, x (s_1..s_N) and the applied forces."""
    kp, ki, kd = gains
    x, xv, th, tv = s0
    xa = ta = 0.0
    integ = prev = 0.0
    ths, xs, us = [], [], []
    for _ in range(n):
        e = ref.wrap(th)
        integ += dt * e
        u = kp * e + ki * integ + kd * (e - prev) / dt
        prev = e
        u = min(max(u, -params.force_limit), params.force_limit)
        nxa, nta = ref.accel(params, xv, th, tv, u)
        x, xv = x + xv * dt + xa * dt * dt / 2, xv + xa * dt
        th, tv = th + tv * dt + ta * dt * dt / 2, tv + ta * dt
        xa, ta = nxa, nta
        ths.append(th)
        xs.append(x)
        us.append(u)
    return np.array(ths), np.array(xs), np.array(us)


def python_objective(kind, th, u, x, gains, dt, gain_weight, effort_weight=0.0,
                     cart_weight=0.0):
    n = th.size
    t = dt * np.arange(1, n + 1)
    err = {"rmse": math.sqrt(sum(v * v for v in th) / n),
           "mae": sum(abs(v) for v in th) / n,
           "ise": sum(v * v for v in th) * dt,
           "iae": sum(abs(v) for v in th) * dt,
           "itae": sum(tk * abs(v) for tk, v in zip(t, th)) * dt}[kind]
    extra = effort_weight * math.sqrt(sum(v * v for v in u) / n) \
        + cart_weight * max(abs(v) for v in x)
    return err + extra + gain_weight * sum(abs(g) for g in gains)


def test_kernel_follows_the_papers_arithmetic_to_the_bit():
    """The paper's optimum sits on a rounding-sensitive cliff: late in the rollout the integral
    parks the force at the dead-zone edge, the loop is effectively open and the rod's motion
    grows from rounding errors. BFGS reaches the published gains to 0.01 only if the compiled
    accelerations evaluate eqs. 28-31 in the paper's operation order, checked here to the bit
    against the paper's formulas written out."""
    rng = np.random.default_rng(7)
    p = PAPER
    c = p.mu * p.g * (p.M + p.m)                      # the published code's order
    for _ in range(2000):
        xd, th, thd = rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), rng.uniform(-5, 5)
        u = rng.uniform(-500, 500)
        f = 0.0 if abs(u) < c else (u - c if u > 0 else u + c)
        A, B, C = p.M + p.m, -p.m * p.l * math.cos(th), p.m * p.l * thd ** 2 * math.sin(th) - f
        D, E, F = -math.cos(th), p.l, -p.g * math.sin(th)
        xdd = (F * B - C * E) / (A * E - D * B)
        thdd = -(C + A * xdd) / B
        assert accel_kernel(xd, th, thd, u, *p.kernel_args(), p.friction_code) == (xdd, thdd)


def closed_loop_poles(plant, gains):
    """Poles of the PID (error = theta) on the exact linearisation (frictionless part)."""
    A, B = jacobians(plant)
    kp, ki, kd = gains
    # states [x, x_dot, theta, theta_dot, integral of theta]; u = kp th + ki I + kd th_dot
    Acl = np.zeros((5, 5))
    Acl[:4, :4] = A
    Acl[:4, 2] += B[:, 0] * kp
    Acl[:4, 3] += B[:, 0] * kd
    Acl[:4, 4] = B[:, 0] * ki
    Acl[4, 2] = 1.0
    ev = np.linalg.eigvals(Acl)
    return ev[np.abs(ev) > 1e-9]          # x itself is a pure integrator the PID ignores


# -- the paper's optimisations -------------------------------------------------------------
@pytest.fixture(scope="module")
def rmse_run():
    return tune_pid(PLANT)


@pytest.fixture(scope="module")
def mae_run():
    """The paper's exact MAE procedure: BFGS alone."""
    return tune_pid(PLANT, objective="mae", search=SearchSettings(refine=None))


@pytest.fixture(scope="module")
def mae_refined():
    """The default MAE tuning: BFGS, then a Nelder-Mead pass on the non-smooth measure."""
    return tune_pid(PLANT, objective="mae")


def test_default_call_returns_the_papers_rmse_gains(rmse_run):
    assert np.allclose(rmse_run.gains, PAPER_RMSE_GAINS, atol=0.01, rtol=0)


def test_default_call_lands_in_the_papers_rmse_optimum(ref, rmse_run):
    # the objective at our optimum equals eq. 32 at the published (2-decimal) gains, which
    # a plain Python rollout written in this test evaluates independently
    assert np.allclose(rmse_run.gains, PAPER_RMSE_GAINS, atol=0.5, rtol=0)
    th, x, u = python_rollout(ref, PAPER, PAPER_RMSE_GAINS, n=15000)
    paper_f = python_objective("rmse", th, u, x, PAPER_RMSE_GAINS, 1e-3, 1e-4)
    assert paper_f == pytest.approx(0.166, abs=5e-4)
    assert rmse_run.fun == pytest.approx(paper_f, abs=1e-5)
    assert rmse_run.method == "BFGS" and rmse_run.objective == "rmse"
    assert rmse_run.history.shape == (rmse_run.n_rollouts, 4)
    row = np.nonzero(np.all(rmse_run.history[:, :3] == rmse_run.gains, axis=1))[0]
    assert row.size and rmse_run.history[row[0], 3] == rmse_run.fun


@pytest.mark.xfail(strict=True,
                   reason="the MAE optimum is flat and on the same rounding-sensitive cliff: "
                          "BFGS stops beyond 2 % of the published Kd (docs/results.md, MAE "
                          "tunings, has the gains)")
def test_mae_variant_returns_the_papers_mae_gains(mae_run):
    assert np.allclose(mae_run.gains, PAPER_MAE_GAINS, rtol=0.02, atol=0)


def test_mae_variant_lands_in_the_papers_mae_valley(mae_run):
    assert np.allclose(mae_run.gains, PAPER_MAE_GAINS, rtol=0.1, atol=0)
    start = evaluate_objective(PLANT, (-300.0, 0.0, -100.0), objective="mae")[0]
    paper = evaluate_objective(PLANT, PAPER_MAE_GAINS, objective="mae")[0]
    assert mae_run.fun < start
    assert mae_run.fun == pytest.approx(paper, rel=0.02)


def test_default_mae_tuning_beats_the_papers_mae_gains(mae_run, mae_refined, ref):
    # the MAE of theta over the 15 000 states plus 1e-4 sum |K|, by the plain Python rollout
    th, x, u = python_rollout(ref, PAPER, PAPER_MAE_GAINS, n=15000)
    paper_f = python_objective("mae", th, u, x, PAPER_MAE_GAINS, 1e-3, 1e-4)
    th, x, u = python_rollout(ref, PAPER, mae_refined.gains, n=15000)
    ours_f = python_objective("mae", th, u, x, mae_refined.gains, 1e-3, 1e-4)
    assert ours_f == pytest.approx(mae_refined.fun, rel=1e-9)
    assert mae_refined.fun < paper_f and mae_refined.fun < mae_run.fun
    assert "refined with Nelder-Mead" in mae_refined.message
    assert mae_refined.nfev > mae_run.nfev


def test_refine_leaves_the_papers_rmse_tuning_alone(rmse_run):
    # RMSE is smooth: "auto" does not refine it, so the reproduction is the paper's BFGS
    assert "Nelder-Mead" not in rmse_run.message


@pytest.mark.parametrize("bad", ["nm", 1, True])
def test_refine_refuses_unknown_values(bad):
    with pytest.raises(ValueError, match="refine"):
        tune_pid(PLANT, search=SearchSettings(refine=bad))


def test_batched_gradient_follows_scipys_own_finite_differences(rmse_run):
    # the same objective, with scipy differencing it itself (jac=None)
    f = lambda g: float(evaluate_objective(PLANT, g)[0])  # noqa: E731
    ref = so.minimize(f, np.array([-300.0, 0.0, -100.0]))
    assert np.array_equal(ref.x, np.array(rmse_run.gains))
    assert ref.fun == rmse_run.fun
    assert (ref.nfev, ref.nit) == (rmse_run.nfev, rmse_run.nit)
    assert ref.message == rmse_run.message


def test_bounded_lbfgsb_follows_scipys_own_finite_differences():
    # start on the upper bound of Ki so that scipy's bound-adjusted steps are exercised
    bounds = [(-600.0, -150.0), (-100.0, 0.0), (-150.0, -20.0)]
    kw = dict(t_final=3.0, objective="iae")
    res = tune_pid(PLANT, method="L-BFGS-B", bounds=bounds, search=SearchSettings(refine=None),
                   **kw)
    f = lambda g: float(evaluate_objective(PLANT, g, **kw)[0])  # noqa: E731
    ref = so.minimize(f, np.array([-300.0, 0.0, -100.0]), method="L-BFGS-B", bounds=bounds)
    assert np.array_equal(ref.x, np.array(res.gains))
    assert (ref.nfev, ref.nit) == (res.nfev, res.nit)
    assert all(lo <= g <= hi for g, (lo, hi) in zip(res.gains, bounds))


@pytest.mark.parametrize("x0,lb,ub", [
    ((-300.0, 0.0, -100.0), None, None),
    ((1e12, -3e-9, 0.5), None, None),                       # a step that vanishes
    ((-300.0, 0.0, -100.0), (-400, -50, -200), (-200, 0.0, -100.0)),
    ((-400.0, -1e-9, -100.0), (-400, -50, -200), (-200, 0.0, -100.0 + 5e-9)),
])
@pytest.mark.parametrize("step", [FD_STEP["BFGS"], FD_STEP["L-BFGS-B"]])
def test_fd_points_reproduce_scipys_two_point_rule(x0, lb, ub, step):
    fun = lambda x: math.sin(x[0] * 1e-3) + x[1] ** 2 * 0.37 + math.exp(-abs(x[2]))  # noqa
    x0 = np.array(x0)
    bounds = (-np.inf, np.inf) if lb is None else (np.array(lb, float), np.array(ub, float))
    expected = approx_derivative(fun, x0, method="2-point", abs_step=step, bounds=bounds)
    X, dx = fd_points(x0, step, None if lb is None else bounds)
    f0 = fun(x0)
    got = np.array([(fun(X[i]) - f0) / dx[i] for i in range(3)])
    assert np.array_equal(got, expected)


# -- the objective against a plain loop -----------------------------------------------------
@pytest.mark.parametrize("kind", ["rmse", "mae", "ise", "iae", "itae"])
def test_objectives_match_a_plain_python_loop(ref, kind):
    gains = [(-308.08, -63.55, -94.96), (-200.0, -20.0, -100.0), (-450.0, -55.0, -40.0)]
    got = evaluate_objective(PLANT, gains, t_final=2.0, objective=kind, gain_weight=3e-4,
                             effort_weight=2e-4, cart_weight=0.05)
    for g, value in zip(gains, got):
        th, x, u = python_rollout(ref, PAPER, g, n=2000)
        want = python_objective(kind, th, u, x, g, 1e-3, 3e-4, 2e-4, 0.05)
        assert value == pytest.approx(want, rel=1e-10)


def test_pairwise_statistics_equal_numpys_sums():
    # several lengths (leaf sizes of numpy's pairwise tree) and a rollout stopped early
    for t_final in (0.005, 0.128, 0.129, 1.0, 15.0):
        res = simulate_pid_batch(PLANT, [PAPER_RMSE_GAINS, (-50.0, 0.0, 0.0)], S0, t_final=t_final,
                                 settings=BatchSettings(theta_limit=1.0))
        for i in range(2):
            th = res.s[i, 1:res.n_done[i] + 1, 2]
            if res.completed[i]:
                assert res.stats[i, ST_SUM_TH2] == np.sum(th * th)
                assert res.stats[i, ST_SUM_ABS_TH] == np.sum(np.abs(th))
            else:
                assert res.stats[i, ST_SUM_TH2] == pytest.approx(np.sum(th * th), rel=1e-13)


def test_a_callable_objective_sees_the_recorded_rollout():
    seen = []

    def rmse(traj):
        seen.append(traj.n_steps)
        return float(np.sqrt(np.mean(traj.s[1:, 2] ** 2)))

    gains = [PAPER_RMSE_GAINS, (-200.0, -20.0, -100.0)]
    got = evaluate_objective(PLANT, gains, t_final=3.0, objective=rmse)
    want = evaluate_objective(PLANT, gains, t_final=3.0, objective="rmse")
    assert np.array_equal(got, want)        # np.mean and the kernel's pairwise sums agree
    assert seen == [3000, 3000]


def test_failed_rollouts_get_a_finite_penalty():
    gains = (50.0, 0.0, 0.0)                       # positive gain: the rod falls
    traj = simulate(PLANT, PID(*gains), S0, 5.0, loop=Loop(theta_limit=1.2))
    assert not traj.completed
    done = traj.n_steps
    got = evaluate_objective(PLANT, gains, t_final=5.0, theta_limit=1.2,
                             failure_penalty=100.0)[0]
    assert got == pytest.approx(100.0 * (2 - done / 5000) + 1e-4 * 50.0, rel=1e-12)
    nan_fn = evaluate_objective(PLANT, PAPER_RMSE_GAINS, t_final=1.0,
                                objective=lambda tr: math.nan, failure_penalty=7.0)[0]
    assert math.isfinite(nan_fn) and nan_fn == pytest.approx(7.0 + 1e-4 * sum(
        abs(g) for g in PAPER_RMSE_GAINS))


def test_maximum_sensitivity_hook():
    calls = []

    def ms(gains):
        calls.append(gains)
        return 3.5

    base = evaluate_objective(PLANT, PAPER_RMSE_GAINS, t_final=2.0)[0]
    with_ms = evaluate_objective(PLANT, PAPER_RMSE_GAINS, t_final=2.0, ms=ms, ms_max=2.0,
                                 ms_weight=0.1)[0]
    assert with_ms - base == pytest.approx(0.15, rel=1e-12)
    assert calls == [tuple(PAPER_RMSE_GAINS)]
    under = evaluate_objective(PLANT, PAPER_RMSE_GAINS, t_final=2.0, ms=lambda g: 1.5)[0]
    assert under == base
    unstable = evaluate_objective(PLANT, PAPER_RMSE_GAINS, t_final=2.0, ms=lambda g: math.inf,
                                  failure_penalty=9.0)[0]
    assert unstable == pytest.approx(base + 9.0)


def test_margins_hook_computes_ms_of_the_tuned_pid():
    from analysis import margins

    # the template's filter is the tuned controller's: Ms of that PID, as margins() has it
    hook = margins_ms(PLANT, PID(0.0, 0.0, 0.0, derivative_filter=100.0))
    want = margins(PLANT, PID(*PAPER_RMSE_GAINS, derivative_filter=100.0)).ms
    assert hook(PAPER_RMSE_GAINS) == pytest.approx(want, rel=1e-9)
    assert 1.0 < want < 3.0
    # unfiltered (the paper's PID): the loop is still proper and |S| <= 1 here, so Ms = 1
    assert margins_ms(PLANT)(PAPER_RMSE_GAINS) == pytest.approx(1.0, abs=1e-9)
    assert margins_ms(PLANT)((200.0, 20.0, 100.0)) == math.inf        # unstable loop


# -- robust tuning -----------------------------------------------------------------------------
def test_scenario_grid_counts_and_values():
    one = scenario_grid(PLANT, theta0=(0.5, 0.7), vary=("m", "M", "l", "mu"), spread=0.2)
    assert len(one) == 2 * (1 + 2 * 4)
    masses = sorted(sc.params["m"] for sc in one if set(sc.params) == {"m"})
    assert masses == pytest.approx([4.0, 4.0, 6.0, 6.0])
    corners = scenario_grid(PLANT, vary=("m", "l"), spread=0.1, corners=True)
    assert len(corners) == 1 + 4
    assert {(sc.params["m"], sc.params["l"]) for sc in corners[1:]} == {
        (4.5, 0.9), (4.5, 1.1), (5.5, 0.9), (5.5, 1.1)}
    assert all(sc.s0 == (0.0, 0.0, math.pi / 4, 0.0) for sc in corners)


def test_robust_objective_is_the_mean_or_worst_over_scenarios(ref):
    scen = [Scenario(s0=(0, 0, math.pi / 4, 0)), Scenario(s0=(0, 0, math.pi / 6, 0)),
            Scenario(params={"m": 6.0}), {"s0": (0, 0, 0.3, 0), "m": 6.0, "mu": 0.24}]
    gains = [PAPER_RMSE_GAINS, (-450.0, -55.0, -40.0)]
    kw = dict(t_final=2.0, gain_weight=0.0)
    singles = np.column_stack([
        evaluate_objective(PLANT, gains, s0=(0, 0, math.pi / 4, 0), **kw),
        evaluate_objective(PLANT, gains, s0=(0, 0, math.pi / 6, 0), **kw),
        evaluate_objective(PLANT.with_params(m=6.0), gains, **kw),
        evaluate_objective(PLANT.with_params(m=6.0, mu=0.24), gains, s0=(0, 0, 0.3, 0), **kw)])
    # the parameter variant really is applied: check it against the plain loop
    th, x, u = python_rollout(ref, PLANT.with_params(m=6.0).params, gains[1], n=2000)
    assert singles[1, 2] == pytest.approx(python_objective("rmse", th, u, x, gains[1], 1e-3,
                                                           0.0), rel=1e-10)
    mean = evaluate_objective(PLANT, gains, scenarios=scen, robust="mean", **kw)
    worst = evaluate_objective(PLANT, gains, scenarios=scen, robust="worst", **kw)
    assert mean == pytest.approx(singles.mean(axis=1), rel=1e-14)
    assert np.array_equal(worst, singles.max(axis=1))


def test_robust_tuning_improves_the_worst_case():
    scen = scenario_grid(PLANT, theta0=(math.pi / 4, math.pi / 6), vary=("m", "l"),
                         spread=0.2)
    kw = dict(t_final=5.0, scenarios=scen, robust="worst")
    res = tune_pid(PLANT, method="Nelder-Mead", search=SearchSettings(options={"maxfev": 150}),
                   **kw)
    start = evaluate_objective(PLANT, (-300.0, 0.0, -100.0), **kw)[0]
    assert res.fun < start
    assert res.n_rollouts == len(scen) * res.nfev


# -- global and multi-start search ---------------------------------------------------------
@pytest.fixture(scope="module")
def global_run():
    return tune_pid(PLANT, method="differential_evolution", seed=0)


def test_global_search_beats_the_papers_optimum(ref, global_run):
    th, x, u = python_rollout(ref, PAPER, PAPER_RMSE_GAINS, n=15000)
    paper_f = python_objective("rmse", th, u, x, PAPER_RMSE_GAINS, 1e-3, 1e-4)
    assert global_run.fun < paper_f - 0.01
    assert global_run.fun <= 0.149
    # the objective it reports is the plain loop's at its gains
    th, x, u = python_rollout(ref, PAPER, global_run.gains, n=15000)
    assert global_run.fun == pytest.approx(
        python_objective("rmse", th, u, x, global_run.gains, 1e-3, 1e-4), rel=1e-9)
    box = stabilising_bounds(PLANT)
    assert all(lo <= g <= hi for g, (lo, hi) in zip(global_run.gains, box))
    assert np.all(np.isfinite(global_run.history))


@pytest.mark.parametrize("theta0", [math.pi / 4, math.pi / 6])
def test_global_optimum_stabilises_the_nonlinear_plant(global_run, theta0):
    traj = simulate(PLANT, PID(*global_run.gains), (0, 0, theta0, 0), 40.0)
    assert traj.completed
    th = traj.s[:, 2]
    assert np.max(np.abs(th[20000:])) < 0.01           # small after 20 s
    assert abs(th[-1]) < 2e-3 and np.max(np.abs(th[-5000:])) <= np.max(np.abs(th[-10000:]))
    assert np.all(closed_loop_poles(PLANT, global_run.gains).real < 0)


def test_multi_start_keeps_the_best_local_run():
    starts = [(-300.0, 0.0, -100.0), (-450.0, -50.0, -40.0), (-250.0, -30.0, -80.0)]
    res = tune_pid(PLANT, method="multi-start", initial_gains=starts, t_final=5.0)
    assert len(res.runs) == 3 and isinstance(res.runs[0], TuningResult)
    assert res.fun == min(r.fun for r in res.runs)
    assert res.nfev == sum(r.nfev for r in res.runs)
    assert res.n_rollouts == sum(r.n_rollouts for r in res.runs)
    for r, x0 in zip(res.runs, starts):
        assert r.fun <= evaluate_objective(PLANT, x0, t_final=5.0)[0]
    filled = tune_pid(PLANT, method="multi-start", seed=3, t_final=1.0,
                      search=SearchSettings(n_starts=3, local_method="Powell", options={"maxfev": 30}))
    assert len(filled.runs) == 3
    box = np.array(stabilising_bounds(PLANT))
    assert all(np.all((box[:, 0] <= r.gains) & (r.gains <= box[:, 1])) for r in filled.runs)


@pytest.mark.parametrize("method", ["Nelder-Mead", "Powell", "L-BFGS-B"])
def test_local_methods_improve_on_the_start(method):
    res = tune_pid(PLANT, method=method, t_final=3.0,
                   search=SearchSettings(options={"maxiter": 20}))
    assert res.fun < evaluate_objective(PLANT, (-300.0, 0.0, -100.0), t_final=3.0)[0]
    box = stabilising_bounds(PLANT)
    assert all(lo <= g <= hi for g, (lo, hi) in zip(res.gains, box))


def test_stabilising_bounds_are_the_linear_necessary_conditions():
    box = stabilising_bounds(PLANT)
    p = PAPER
    assert box[0][1] == pytest.approx(-(p.M + p.m) * p.g)     # Kp < -(M+m) g
    assert box[1][1] == 0.0 and box[2][1] == 0.0
    # just inside the Kp bound the linear loop is stable, just outside it is not
    assert np.all(closed_loop_poles(PLANT, (box[0][1] - 1.0, -1.0, -20.0)).real < 0)
    assert np.any(closed_loop_poles(PLANT, (box[0][1] + 1.0, -1.0, -20.0)).real > 0)
    assert np.any(closed_loop_poles(PLANT, (-300.0, -1.0, +1.0)).real > 0)   # Kd > 0
    assert np.any(closed_loop_poles(PLANT, (-300.0, 1.0, -20.0)).real > 0)   # Ki > 0


# -- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,match", [
    ({"initial_gains": []}, "initial_gains"),
    ({"initial_gains": (-300.0, math.nan, -100.0)}, "initial_gains"),
    ({"initial_gains": (-300.0, math.inf, -100.0)}, "initial_gains"),
    ({"initial_gains": (-300.0, 0.0)}, "initial_gains"),
    ({"objective": "rms"}, "objective"),
    ({"method": "newton"}, "method"),
    ({"method": "L-BFGS-B", "bounds": [(-100.0, -400.0), (-50, 0), (-200, 0)]}, "bounds"),
    ({"method": "differential_evolution", "bounds": [(-400, -100), (0, -50), (-200, 0)]},
     "bounds"),
    ({"method": "differential_evolution", "bounds": [(-400, None), (-50, 0), (-200, 0)]},
     "bounds"),
    ({"bounds": [(-400, -100), (-50, 0), (-200, 0)]}, "bounds"),        # BFGS takes none
    ({"gain_weight": -1e-4}, "gain_weight"),
    ({"effort_weight": -1.0}, "effort_weight"),
    ({"cart_weight": -0.1}, "cart_weight"),
    ({"ms_weight": -1.0, "ms": lambda g: 1.0}, "ms_weight"),
    ({"failure_penalty": 0.0}, "failure_penalty"),
    ({"robust": "median"}, "robust"),
    ({"local_method": "multi-start", "method": "multi-start"}, "local_method"),
    ({"n_starts": 0, "method": "multi-start"}, "n_starts"),
    ({"method": "Powell", "initial_gains": (10.0, 0.0, -100.0)}, "initial_gains"),
    ({"scenarios": [{"m": -1.0}]}, "m"),
    ({"scenarios": [{"mass": 1.0}]}, "mass"),
    ({"scenarios": []}, "scenarios"),
    ({"t_final": -1.0}, "t_final"),
])
def test_bad_input_raises_value_error_naming_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tune(PLANT, **kwargs)


def test_bad_input_fails_before_any_rollout():
    calls = []
    with pytest.raises(ValueError, match="gain_weight"):
        tune_pid(PLANT, objective=lambda tr: calls.append(1) or 0.0, gain_weight=-1.0)
    assert calls == []
    with pytest.raises(TypeError, match="plant"):
        tune_pid(PAPER)
    with pytest.raises(ValueError, match="spread"):
        scenario_grid(PLANT, vary=("m",), spread=1.5)
    with pytest.raises(ValueError, match="vary"):
        scenario_grid(PLANT, vary=("force_limit",))


# -- command line and report --------------------------------------------------------------
def test_cli_tune_writes_json_and_plot(tmp_path, capsys):
    out_json, out_png = tmp_path / "res.json", tmp_path / "res.png"
    rc = main(["tune", "--t-final", "2", "--method", "Nelder-Mead", "--json", str(out_json),
               "--plot", str(out_png), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "nfev" in printed and "final x" in printed
    doc = json.loads(out_json.read_text())
    want = evaluate_objective(PLANT, doc["gains"], t_final=2.0)[0]
    assert doc["fun"] == pytest.approx(want, rel=1e-12)
    assert doc["method"] == "Nelder-Mead" and doc["settings"]["t_final"] == 2.0
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_tune_robust_scenarios_from_toml(tmp_path, capsys):
    toml = tmp_path / "sc.toml"
    toml.write_text('[[scenario]]\nname = "light"\nm = 4.0\n\n[[scenario]]\n'
                    's0 = [0.0, 0.0, 0.5, 0.0]\nmu = 0.36\n')
    out_json = tmp_path / "r.json"
    rc = main(["tune", "--t-final", "1", "--method", "Powell", "--scenarios", str(toml),
               "--robust", "worst", "--json", str(out_json), "--quiet"])
    assert rc == 0
    doc = json.loads(out_json.read_text())
    assert [s["name"] for s in doc["settings"]["scenarios"]] == ["light", ""]
    assert "2 scenario(s) (worst)" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["tune", "--objective", "rms"],
    ["tune", "--bounds", "0", "-1", "0", "0", "0", "0", "--method", "L-BFGS-B"],
    ["tune", "--gain-weight", "-1"],
    ["tune", "--plot", "out.txt"],
])
def test_cli_tune_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        rc = main(argv)
        raise SystemExit(rc)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err


def test_reproduce_tuning_rows_and_figures(tmp_path):
    from reports.pages.reproduction_tuning import run

    rows = run(tmp_path, progress=False)
    assert len(rows) == 3 and all(r.keys() == rows[0].keys() for r in rows)
    for name in ("fig5_tuned.png", "fig7_tuned.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    rmse, mae, glob = rows
    assert rmse["paper f"] == pytest.approx(0.166, abs=5e-4)
    assert rmse["our f"] == pytest.approx(rmse["paper f"], abs=1e-5)
    assert glob["our f"] < rmse["paper f"] - 0.01
    assert rmse["paper time (s)"] == 167.023 and mae["paper time (s)"] == 236.14
    # the paper ran no global search: its row has no paper time; no row divides our time by
    # the paper's, which ran on other hardware
    assert glob["paper time (s)"] is None and "speed-up" not in rows[0]
    assert mae["our f"] <= mae["paper f"] and "Nelder-Mead" in mae["case"]
    assert rmse["nfev"] > 100 and rmse["our time (s)"] > 0
