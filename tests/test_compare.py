"""compare(): every controller on every scenario, metrics recomputable from the trajectories,
failures shown with a reason, one success definition, executors that do not change results."""
import csv
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from functools import partial
from types import MappingProxyType

import numpy as np
import pytest

import controllers
from analysis import compute_metrics
from analysis.evaluation.verdict import BALANCE_TOLERANCE, success
from analysis.experiments.compare import COLUMNS, Comparison, Row, compare, run_pair
from controllers.factories import Factory
from analysis.experiments.lineup import pid_factory, standard_controllers
from analysis.scenarios.scenario import Scenario
from analysis.evaluation.trajectory import Trajectory
from controllers import LQR, PID
from controllers.pid import PAPER_GAIN_SETS
from plant import PAPER, CartPole

from .reference import ZeroForce

SHORT = Scenario(name="short", s0=(0.0, 0.0, 0.3, 0.0), t_final=4.0, track=3.0)
HANGING = Scenario(name="hanging", s0=(0.0, 0.0, math.pi, 0.0), t_final=3.0)
TWO = {"PID": pid_factory(PAPER_GAIN_SETS["PID"]), "LQR": Factory(LQR, estimator="KF")}


@pytest.fixture(scope="module")
def result():
    return compare(TWO, [SHORT, HANGING], progress=False)


def test_every_pair_runs_and_every_metric_comes_from_its_trajectory(result, tmp_path):
    assert [(r.scenario, r.controller) for r in result.rows] == [
        ("short", "PID"), ("short", "LQR"), ("hanging", "PID"), ("hanging", "LQR")]
    for r in result.rows:
        traj = result.trajectories[(r.scenario, r.controller)]
        path = traj.to_npz(tmp_path / f"{r.scenario}-{r.controller}.npz")
        saved = Trajectory.from_npz(path)
        sc = {"short": SHORT, "hanging": HANGING}[r.scenario]
        m = compute_metrics(saved)
        verdict = success(saved, sc.track, dead_zone=PAPER.coulomb_force)
        assert (r.success, r.reason) == (verdict.ok, verdict.reason)
        # errors on the wrapped angle: the raw one where the rod never turns over
        th = saved.s[1:, 2]
        wrapped = np.where(np.abs(th) < math.pi, th, np.angle(np.exp(1j * th)))
        assert r.rmse == pytest.approx(np.sqrt(np.mean(wrapped ** 2)), rel=1e-12)
        m_wrapped = compute_metrics(saved, wrap=True)
        if np.all(np.abs(saved.s[:, 2]) < math.pi):      # wrapping changes nothing then
            assert m_wrapped == m and r.rmse == m.rmse and r.mae == m.mae
        assert r.overshoot == m_wrapped.overshoot
        # the settling time is the time to balance on the success tolerance: from it on
        # |theta| < tol, and the sample before it is outside
        a = np.abs(np.angle(np.exp(1j * saved.s[:, 2])))
        if math.isinf(r.settling_time):
            assert not a[-1] < BALANCE_TOLERANCE
        else:
            k = int(round(r.settling_time / saved.dt))
            assert np.all(a[k:] < BALANCE_TOLERANCE) and (k == 0 or a[k - 1] >= BALANCE_TOLERANCE)
        # the common cost, recomputed from its stated weights
        if saved.completed:
            q = np.array([1.0, 1.0, 100.0, 1.0])
            ss = saved.s[1:].copy()
            ss[:, 2] = np.angle(np.exp(1j * ss[:, 2]))
            j = (np.sum(ss ** 2 * q) + 1e-4 * np.sum(saved.u ** 2)) * saved.dt
            assert r.cost == pytest.approx(j, rel=1e-9)
        assert r.time_saturated == pytest.approx(
            np.count_nonzero(np.abs(saved.u) >= 500.0 * (1 - 1e-9)) * saved.dt)
        tail = a[-1000:].max() if saved.completed else math.nan
        assert r.tail_abs_theta == pytest.approx(tail, rel=1e-12, nan_ok=True)
        assert r.peak_force == m.peak_force and r.rms_force == m.rms_force
        assert r.control_energy == m.control_energy
        assert r.max_abs_x == m.max_cart_excursion
        assert r.final_abs_x == abs(m.final_cart_position)
        assert r.final_abs_x_dot == abs(m.final_cart_speed)
        assert r.duration == saved.t[-1]
        assert math.isnan(r.solve_time_median)          # neither reports a solve time


def test_pid_from_hanging_is_present_and_fails_with_a_reason(result):
    r = result.row("hanging", "PID")
    assert not r.success
    assert r.reason.startswith("not balanced") and "theta" in r.reason
    assert result.trajectories[("hanging", "PID")] is not None


def test_lqr_balances_the_short_case(result):
    r = result.row("short", "LQR")
    assert r.success and r.reason == "balanced"
    assert r.max_abs_x <= 3.0


def test_executors_give_identical_results(result):
    serial = compare(TWO, [SHORT, HANGING], progress=False, executor=_Serial())
    with ThreadPoolExecutor(2) as pool:
        threads = compare(TWO, [SHORT, HANGING], progress=False, executor=pool)
    for other in (serial, threads):
        assert len(other.rows) == len(result.rows)
        for a, b in zip(other.rows, result.rows):
            assert _same_row(a, b)
        for key, traj in result.trajectories.items():
            assert np.array_equal(other.trajectories[key].s, traj.s)
            assert np.array_equal(other.trajectories[key].u, traj.u)


def _same_row(a, b):
    """Field by field, NaN equal to NaN (missing values in both)."""
    for (k, x), y in zip(a.as_dict().items(), b.as_dict().values()):
        if not (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))):
            return False
    return True


class _Serial:
    """An executor with map only (as a dask-like client might offer)."""

    def map(self, fn, items):
        return map(fn, items)


def _raising_factory(plant, dt=None):
    raise ValueError("no design exists for this plant\nsecond line")


def _broken_factory(plant, dt=None):
    raise RuntimeError("a bug in the factory\nsecond line")


def test_a_refusal_is_na_with_one_line_and_a_broken_factory_a_failed_row():
    res = compare({"refused": _raising_factory, "broken": _broken_factory,
                   "PID": pid_factory(PAPER_GAIN_SETS["PID"])}, [SHORT], progress=False)
    r = res.row("short", "refused")
    assert not r.success and not r.applicable
    assert r.reason == "N/A: refused: no design exists for this plant"
    assert "\n" not in r.reason and "Error" not in r.reason          # no exception text
    assert res.trajectories[("short", "refused")] is None
    assert math.isnan(r.rmse)
    b = res.row("short", "broken")
    assert not b.success and b.applicable                # a failure stays a failure
    assert b.reason == "design failed: RuntimeError: a bug in the factory"
    assert res.row("short", "PID").applicable
    titles, cells = res.cells(("controller", "success", "reason"))
    pid_ok = "yes" if res.row("short", "PID").success else "NO"
    assert [c[1] for c in cells] == ["N/A", "NO", pid_ok]


def test_controller_dt_rebuilds_the_controller_and_is_checked():
    sc = Scenario(name="slow", s0=(0.0, 0.0, 0.2, 0.0), t_final=2.0, controller_dt=0.01)
    row, traj = run_pair(sc, "PID", pid_factory(PAPER_GAIN_SETS["RMSE"]))
    assert row.controller_dt == 0.01
    assert np.all(traj.u[:10] == traj.u[0])                   # held for 10 plant steps
    assert traj.u[10] != traj.u[0]
    ignored = partial(_fixed_rate_pid)
    row, traj = run_pair(sc, "fixed", ignored)      # not at the scenario's rate: N/A
    assert not row.applicable and traj is None
    assert row.reason == "N/A: runs at its own rate (1000 Hz), not the scenario's 100 Hz"  # PID's 1 ms
    plain = lambda plant: PID(-200.0, -20.0, -100.0)      # noqa: E731 - takes no dt
    row, _ = run_pair(sc, "plain", plain)
    assert row.applicable and not row.success          # a broken factory: a failure
    assert row.reason.startswith("design failed: TypeError")


def _fixed_rate_pid(plant, dt=None):
    return PID(-200.0, -20.0, -100.0)


class _Solver:
    """A controller reporting a solver's diagnostics (as the MPC does)."""

    dt = 0.01

    def __init__(self):
        self._k = 0
        self._info = {"solver_status": 0.0, "solve_time": 0.0}

    def reset(self):
        self._k = 0

    def __call__(self, t, s):
        self._k += 1
        self._info = {"solver_status": 2.0 if self._k % 4 == 0 else 0.0,
                      "solve_time": 1e-3 * self._k}
        return float(-LQR(CartPole(PAPER)).K[0] @ np.asarray(s))

    @property
    def last_info(self):
        return MappingProxyType(self._info)


def _solver_factory(plant, dt=None):
    return _Solver()


def test_solve_time_statistics_are_taken_once_per_sample():
    sc = Scenario(name="mpc-like", s0=(0.0, 0.0, 0.1, 0.0), t_final=1.0)
    row, traj = run_pair(sc, "solver", _solver_factory)
    per_sample = 1e-3 * np.arange(1, 101)                     # 100 samples of 10 ms
    assert row.solve_time_median == pytest.approx(np.median(per_sample))
    assert row.solve_time_p95 == pytest.approx(np.percentile(per_sample, 95))
    assert row.solve_time_max == pytest.approx(0.1)
    assert row.fallbacks == 25                  # status 2 (a fallback) at every 4th sample
    assert np.median(np.asarray(traj.info["solve_time"])[::10]) == row.solve_time_median


def _traj(theta, x=None, ok=True, dt=0.01):
    theta = np.asarray(theta, dtype=float)
    s = np.zeros((theta.size, 4))
    s[:, 2] = theta
    if x is not None:
        s[:, 0] = x
    return Trajectory(t=np.arange(theta.size) * dt, s=s, u=np.zeros(theta.size - 1),
                      completed=ok, message="completed" if ok else "diverged: test", dt=dt)


def test_success_is_defined_once_with_a_wrapped_angle_and_the_track():
    tol = BALANCE_TOLERANCE
    n = 301                                                   # 3 s at 10 ms
    assert success(_traj(np.full(n, 0.5 * tol))).ok
    assert not success(_traj(np.full(n, tol))).ok              # strict: |theta| < 0.01
    assert success(_traj(np.full(n, 2 * math.pi - 0.5 * tol))).ok   # wrapped: a full turn
    early = np.full(n, 0.5 * tol)
    early[:150] = 1.0                                          # off only before the last 1 s
    assert success(_traj(early)).ok
    late = early.copy()
    late[-50] = 0.02
    v = success(_traj(late))
    assert not v.ok and "not balanced" in v.reason and "0.02" in v.reason
    x = np.zeros(n)
    x[10] = 3.2
    assert success(_traj(np.zeros(n), x)).ok                   # no track: anything goes
    v = success(_traj(np.zeros(n), x), track=3.0)
    assert not v.ok and v.reason.startswith("left the track") and "3.2" in v.reason
    v = success(_traj(np.zeros(n), ok=False))
    assert not v.ok and v.reason == "diverged: test"


def test_table_and_csv(result, tmp_path):
    text = result.table()
    lines = text.splitlines()
    assert len(lines) == 2 + len(result.rows)
    assert "RMSE" in lines[0] and "why not" in lines[0]
    assert f"{result.row('short', 'LQR').rmse:.4f}" in text
    path = result.to_csv(tmp_path / "cmp.csv")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == COLUMNS and len(rows) == len(result.rows)
    for got, r in zip(rows, result.rows):
        assert got["controller"] == r.controller and got["reason"] == r.reason
        assert (got["success"] == "True") == r.success
        assert got["same_as"] == r.same_as
        assert (got["applicable"] == "True") == r.applicable and r.applicable
        assert got["estimator"] == r.estimator and got["measures"] == r.measures != ""
        text_cols = ("same_as", "applicable", "estimator", "measures")
        for col in COLUMNS[4:]:                                  # every numeric column
            if col in text_cols:
                assert not isinstance(getattr(r, col), float), col
                continue
            want = getattr(r, col)
            if col in ("seeds", "seed_successes"):
                assert int(got[col]) == want
                continue
            assert type(want) is float, col
            assert float(got[col]) == want or (math.isnan(want) and got[col] == "nan")
    assert [p.name for p in tmp_path.iterdir()] == ["cmp.csv"]      # no temporary left


def test_bad_arguments():
    with pytest.raises(ValueError, match="controllers"):
        compare({}, [SHORT], progress=False)
    with pytest.raises(ValueError, match="scenarios"):
        compare(TWO, [], progress=False)
    with pytest.raises(ValueError, match="twice"):
        compare(TWO, [SHORT, SHORT], progress=False)
    with pytest.raises(ValueError, match="columns"):
        Comparison((SHORT,), ("PID",), (), {}).table(columns=("rmse", "colour"))


def test_standard_controllers_hold_the_paper_sets_and_the_lqr():
    std = standard_controllers(CartPole(PAPER), best_pid=False)
    for name, key in (("P", "P"), ("PD", "PD"), ("PID", "PID"), ("PID-RMSE", "RMSE"),
                      ("PID-MAE", "MAE")):
        assert std[name] == pid_factory(PAPER_GAIN_SETS[key])
    assert isinstance(std["LQR"](CartPole(PAPER)), LQR)
    assert "PID-best" not in std


@pytest.mark.slow
def test_best_pid_is_the_global_search_and_beats_the_paper():
    from analysis.tuning.objective import PAPER_RMSE_GAINS, evaluate_objective
    from analysis.tuning.tune import tune_pid

    plant = CartPole(PAPER)
    std = standard_controllers(plant)
    gains = std["PID-best"].options["gains"]
    assert gains == tune_pid(plant, method="differential_evolution", seed=0).gains
    assert evaluate_objective(plant, gains)[0] < evaluate_objective(plant, PAPER_RMSE_GAINS)[0]
    from analysis.experiments.lineup import _best_pid_gains

    hits = _best_pid_gains.cache_info().hits
    assert standard_controllers(CartPole(PAPER))["PID-best"].options["gains"] == gains   # same params
    assert _best_pid_gains.cache_info().hits == hits + 1                     # not re-tuned


def test_standard_mpc_entries_run_and_report_solve_times():
    std = standard_controllers(CartPole(PAPER), best_pid=False)
    assert std["MPC-track"](CartPole(PAPER)).dt == std["MPC"](CartPole(PAPER)).dt
    res = compare({k: std[k] for k in ("MPC", "MPC-track")},
                  [Scenario(name="m", s0=(0.0, 0.0, 0.3, 0.0), t_final=2.0, track=3.0)],
                  progress=False)
    for r in res.rows:
        assert r.solve_time_max >= r.solve_time_p95 >= r.solve_time_median > 0


def test_standard_swingup_entry_runs_from_hanging():
    std = standard_controllers(CartPole(PAPER), best_pid=False)
    row, traj = run_pair(HANGING, "SwingUp", std["SwingUp"])
    assert traj is not None and row.reason


def test_standard_compensated_lqr_entry():
    std = standard_controllers(CartPole(PAPER), best_pid=False)
    assert std["LQR-fc"](CartPole(PAPER)).friction_compensation


class _FakeMPC:
    """Stands in for controllers.MPC's signature only, to test the factory's arguments."""

    def __init__(self, plant, horizon=20, dt=0.05, *, x_max=None, settings=None):
        self.args = {"horizon": horizon, "dt": dt, "x_max": x_max}
        self.qp_max_iter = settings.qp_max_iter
        self.deadline = settings.deadline


def test_mpc_factory_keeps_the_prediction_window_when_rebuilt_for_a_rate(monkeypatch):
    from controllers.factories import MPC_MAX_HORIZON, Factory, lineup_mpc
    from controllers.mpc.controller import MPCSettings

    def mpc(**options):
        return Factory(lineup_mpc, options)

    monkeypatch.setattr(controllers, "MPC", _FakeMPC, raising=False)
    plant = CartPole(PAPER)
    assert mpc()(plant).args == {"horizon": 20, "dt": 0.05, "x_max": None}
    assert mpc()(plant, dt=0.05).args["horizon"] == 20
    assert mpc()(plant, dt=0.1).args["horizon"] == 10              # 1 s window
    assert mpc()(plant, dt=0.01).args["horizon"] == MPC_MAX_HORIZON   # capped
    track = mpc(x_max=3.0, horizon=30)(plant, dt=0.01).args
    assert track == {"horizon": 30, "dt": 0.01, "x_max": 3.0}
    # the line-up bounds each QP's iterations as a real-time MPC; settings or None override
    from controllers.factories import LINEUP_QP_ITER

    assert mpc()(plant).qp_max_iter == LINEUP_QP_ITER == 50
    assert mpc(settings=MPCSettings(qp_max_iter=7))(plant).qp_max_iter == 7
    assert mpc(qp_max_iter=None)(plant).qp_max_iter is None
    # a real-time MPC: its deadline is its sample time, unless it says otherwise
    assert mpc()(plant).deadline == 0.05
    assert mpc()(plant, dt=0.01).deadline == 0.01
    assert mpc(deadline=False)(plant, dt=0.01).deadline is None
    assert mpc(settings=MPCSettings(deadline=0.003))(plant, dt=0.01).deadline == 0.003
    fixed = Factory(lineup_mpc, sample_time=0.05)(plant, dt=0.01)   # a variant at its own rate
    assert fixed.args["dt"] == 0.05 and fixed.deadline == 0.05 and fixed.args["horizon"] == 20


# -- factories that the standard pickle cannot ship ------------------------------------------
class _ModuleMine:
    """The newcomer's controller (a module-level class: it pickles)."""

    dt = 0.01
    last_info = MappingProxyType({})

    def reset(self):
        pass

    def __call__(self, t, s):
        return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]


def _module_mine(plant, dt=None):
    return _ModuleMine()


def test_unpicklable_factories_run_in_worker_processes_with_the_same_rows():
    import pickle
    from concurrent.futures import ProcessPoolExecutor

    class Mine(_ModuleMine):            # defined here: pickle cannot find it by name
        pass

    gains = PAPER_GAIN_SETS["RMSE"]
    factories = {"lambda PID": lambda plant, dt=None: PID(*gains, dt=1e-3 if dt is None
                                                          else dt),
                 "module PID": pid_factory(gains),
                 "local class": lambda plant, dt=None: Mine(),
                 "module class": _module_mine}
    for name in ("lambda PID", "local class"):
        with pytest.raises((pickle.PicklingError, AttributeError)):
            pickle.dumps(factories[name])
    with ProcessPoolExecutor(2) as pool:
        res = compare(factories, [SHORT, HANGING], progress=False, executor=pool)
    for sc in (SHORT, HANGING):
        for a, b in (("lambda PID", "module PID"), ("local class", "module class")):
            ra = res.row(sc.name, a).as_dict()
            rb = res.row(sc.name, b).as_dict()
            ra.pop("controller"), rb.pop("controller")
            # b repeats a's run, so it names a (or the earlier run that a repeats)
            sa, sb = ra.pop("same_as"), rb.pop("same_as")
            assert sb == (sa or a)
            assert _same_row(Row(controller="", **ra), Row(controller="", **rb))
            assert not ra["reason"].startswith(("run failed", "design failed"))
            np.testing.assert_array_equal(res.trajectories[(sc.name, a)].s,
                                          res.trajectories[(sc.name, b)].s)
    assert res.row("short", "module PID").rmse == result_rmse_of_pid_rmse()


def result_rmse_of_pid_rmse():
    """The same pair run in this process, by run_pair directly (the reference)."""
    row, _ = run_pair(SHORT, "PID-RMSE", pid_factory(PAPER_GAIN_SETS["RMSE"]))
    return row.rmse


def test_without_cloudpickle_an_unpicklable_chunk_runs_in_this_process(monkeypatch):
    import sys

    from analysis.common import executors

    monkeypatch.setitem(sys.modules, "cloudpickle", None)      # import fails
    offset = 3.0
    fn = lambda chunk: [v + offset for v in chunk]              # noqa: E731 - unpicklable
    assert executors.shippable(fn, [[1.0]])[2] is True
    results, lost = executors.run_chunks(fn, [[1.0, 2.0], [5.0]], None)
    assert results == [[4.0, 5.0], [8.0]] and lost == {}


def test_identical_runs_are_marked_and_credited_to_each_controller():
    """A controller whose run repeats an earlier one's (to SAME_RUN_RTOL) names it in
    same_as; a different run does not; the repeat still counts for its own controller (one
    denominator for all)."""
    from analysis.experiments.compare import same_run

    twins = {"LQR": Factory(LQR, estimator="KF"), "LQR again": Factory(LQR, estimator="KF"), "PID": TWO["PID"]}
    cmp = compare(twins, [SHORT], progress=False, executor=_Serial())
    a, b = (cmp.trajectories[("short", n)] for n in ("LQR", "LQR again"))
    assert np.array_equal(a.s, b.s)                 # the same design: the same run
    assert cmp.row("short", "LQR again").same_as == "LQR"
    assert cmp.row("short", "LQR").same_as == "" and cmp.row("short", "PID").same_as == ""
    assert [r.controller for r in cmp.counted()] == ["LQR", "LQR again", "PID"]
    assert cmp.counted(controller="LQR again") == (cmp.row("short", "LQR again"),)
    assert cmp.score("LQR again").judged == cmp.score("LQR").judged == 1
    # a run that differs by more than the tolerance is not the same run
    s = a.s.copy()
    s[-1, 0] += 1e-6 * (1 + np.max(np.abs(a.s)))
    assert not same_run(a, Trajectory(a.t, s, a.u, completed=True, dt=a.dt))
    assert same_run(a, Trajectory(a.t, a.s.copy(), a.u.copy(), completed=True, dt=a.dt))


def test_only_runs_a_controller_on_its_named_scenarios():
    cmp = compare(TWO, [SHORT, HANGING], progress=False, executor=_Serial(),
                  only={"LQR": ("short",)})
    assert [(r.scenario, r.controller) for r in cmp.rows] == [
        ("short", "PID"), ("short", "LQR"), ("hanging", "PID")]


def test_every_scenario_judges_the_cart_unless_its_track_is_unlimited():
    """The default track is +-5 m; on an unlimited track (the paper's rod-only criterion) a
    balanced run whose cart ends beyond it says it succeeds by that criterion only."""
    pid = {"PID-RMSE": pid_factory(PAPER_GAIN_SETS["RMSE"])}
    judged = Scenario(name="judged", s0=(0.0, 0.0, math.pi / 4, 0.0), t_final=15.0)
    free = Scenario(name="free", s0=(0.0, 0.0, math.pi / 4, 0.0), t_final=15.0,
                    track=math.inf)
    assert judged.track == 5.0
    cmp = compare(pid, [judged, free], progress=False, executor=_Serial())
    traj = cmp.trajectories[("free", "PID-RMSE")]
    x_end = abs(traj.s[-1, 0])
    assert x_end > 5.0 and np.max(np.abs(traj.s[-1000:, 2])) < BALANCE_TOLERANCE
    r = cmp.row("judged", "PID-RMSE")
    assert not r.success and "; left the track: max |x| = 79.34 m > 5 m" in r.reason
    assert r.reason.startswith("cart not settled: 5.391 m/s (needs < 0.01)")
    r = cmp.row("free", "PID-RMSE")
    assert r.success and r.reason == (f"balances the rod; the cart ends {x_end:.3g} m away; "
                                      "a success by the paper's criterion only")


def test_run_cost_orders_the_costly_runs_first_and_ignores_nonsense():
    from analysis.experiments.compare import run_cost
    from analysis.experiments.lineup import standard_controllers
    from analysis.scenarios.scenario import Scenario

    sc = Scenario(name="s", t_final=4.0)

    class Odd:
        run_cost = float("nan")

    std = standard_controllers(None, names=["MPC", "MPC-EKF @ 50 Hz"])
    assert run_cost((sc, "MPC", std["MPC"])) == 40.0
    assert run_cost((sc, "MPC-EKF", std["MPC-EKF @ 50 Hz"])) == 120.0
    assert run_cost((sc, "PID", lambda plant: None)) == 4.0
    assert run_cost((sc, "odd", Odd())) == 4.0


# ---------------------------------------------------------------------------------------------
# honest scoring: one denominator, repeats, N/A, ties, margins, seeds, weightings
# ---------------------------------------------------------------------------------------------
def _run(theta_end, n=2000, dt=1e-3, x_end=0.0):
    """A hand-made run: the rod decays linearly to theta_end, the cart goes to x_end."""
    s = np.zeros((n + 1, 4))
    s[:, 2] = np.linspace(0.2, theta_end, n + 1)
    s[:, 0] = np.linspace(0.0, x_end, n + 1)
    return Trajectory(t=np.arange(n + 1) * dt, s=s, u=np.zeros(n), completed=True, dt=dt)


def _row(sc, c, ok=True, cost=10.0, **kw):
    base = dict(tail_abs_theta=0.001, end_speed=0.0, max_abs_x=0.5, cost=cost,
                cost_cart10=cost, cost_force10=cost, settling_time=1.0)
    base.update(kw)
    return Row(sc, c, ok, "balanced" if ok else "not balanced: x", **base)


def _cmp(rows, scenarios, trajectories=None, controllers=None):
    names = controllers or tuple(dict.fromkeys(r.controller for r in rows))
    return Comparison(scenarios=tuple(scenarios), controllers=tuple(names), rows=tuple(rows),
                      trajectories=trajectories or {})


A, B, C = (Scenario(name=n, t_final=2.0, track=3.0) for n in ("a", "b", "c"))


def test_every_controller_is_scored_on_the_same_scenarios_repeats_credited():
    """A run marked same_as counts for its own controller: 'Twin' (same run as 'LQR' in a
    and b) scores 2/3 like LQR, not 0/1; an N/A run is neither success nor failure."""
    rows = [_row("a", "LQR"), _row("a", "Twin", same_as="LQR"), _row("a", "PID", ok=False),
            _row("b", "LQR"), _row("b", "Twin", same_as="LQR"), _row("b", "PID"),
            _row("c", "LQR", ok=False), _row("c", "Twin", ok=False, same_as="LQR"),
            Row("c", "PID", False, "the sensor gives no velocities", applicable=False)]
    cmp = _cmp(rows, [A, B, C])
    assert cmp.score("Twin")[1:] == cmp.score("LQR")[1:] == (2, 1, 0, 0, 0, 0)
    pid = cmp.score("PID")
    assert (pid.successes, pid.failures, pid.not_applicable, pid.judged) == (1, 1, 1, 2)
    assert pid.text() == "1/2, 1 N/A" and cmp.score("LQR").text() == "2/3"
    assert len(cmp.counted(controller="Twin")) == 3 and len(cmp.counted(controller="PID")) == 2
    titles, cells = cmp.cells(("controller", "success"))
    assert cells[-1] == ["PID", "N/A"] and cells[2] == ["PID", "NO"]
    with pytest.raises(ValueError, match="controller"):
        cmp.score("nobody")


def test_a_scenario_whose_every_run_repeats_another_is_counted_once():
    """b repeats a run for run (same trajectories, same verdicts): counted once; c differs
    in one run, so it counts; the scores count a and c only."""
    t1, t2, t3 = _run(0.001), _run(0.002), _run(0.003)
    trajs = {("a", "P"): t1, ("a", "Q"): t2, ("b", "P"): t1, ("b", "Q"): t2,
             ("c", "P"): t1, ("c", "Q"): t3}
    rows = [_row(n, c) for n in "abc" for c in "PQ"]
    cmp = _cmp(rows, [A, B, C], trajs)
    assert cmp.repeated_scenarios() == {"b": "a"}
    assert cmp.counted_scenarios() == ("a", "c")
    assert cmp.score("P").judged == 2
    # the same trajectories but another verdict (another track) is not a repeat
    rows2 = [r if r.scenario != "b" or r.controller != "Q" else _row("b", "Q", ok=False)
             for r in rows]
    assert _cmp(rows2, [A, B, C], trajs).repeated_scenarios() == {}


def test_ties_inside_the_band_are_ties_and_best_is_said_only_outside_it():
    from analysis.experiments.compare import TIE_BAND

    assert TIE_BAND == 0.02
    cmp = _cmp([_row("a", "P", cost=100.0), _row("a", "Q", cost=101.9),
                _row("a", "R", cost=150.0), _row("a", "S", ok=False, cost=1.0)], [A])
    b = cmp.best("a")
    assert b.tie and b.winners == ("P", "Q") and b.runner_up == "R"
    assert b.gap == pytest.approx(0.5) and b.text().startswith("tie of P, Q (within 2 %")
    cmp = _cmp([_row("a", "P", cost=100.0), _row("a", "Q", cost=102.1)], [A])
    b = cmp.best("a")
    assert not b.tie and b.winners == ("P",) and b.gap == pytest.approx(0.021)
    assert b.text() == "P (J 100; next Q +2.1 %)"


def test_the_cheapest_successful_run_is_the_minimum_of_the_successes():
    """A failed run's lower cost does not win, and the best is the minimum, not the
    maximum, of the successful runs' costs."""
    from reports.pages.summary import key_findings

    cmp = _cmp([_row("a", "Dear", cost=40.0), _row("a", "Cheap", cost=10.0),
                _row("a", "Failed", ok=False, cost=1.0)], [A])
    b = cmp.best("a")
    assert b.winners == ("Cheap",) and b.value == 10.0 and b.runner_up == "Dear"
    assert "Cheap in 1 (a)" in key_findings(cmp)[2]


def test_a_swing_up_has_one_criterion_the_time_to_balance():
    from analysis.experiments.compare import winner_criterion

    up = Scenario(name="up", s0=(0.0, 0.0, math.pi, 0.0), t_final=2.0)
    assert winner_criterion(up) == "settling_time" and winner_criterion(A) == "cost"
    cmp = _cmp([_row("up", "Fast", cost=90.0, settling_time=3.0),
                _row("up", "Cheap", cost=30.0, settling_time=6.0)], [up])
    b = cmp.best("up")
    assert b.criterion == "settling_time" and b.winners == ("Fast",)
    assert cmp.best("up", "force x10").winners == ("Fast",)     # weights do not change it


def test_verdicts_within_five_percent_of_a_limit_are_marginal():
    """Margins as printed: 0.01003 vs 0.01 rad fails by 0.3 % (marginal); 0.0096 passes by
    4 % (marginal); 0.009 passes by 10 % (not); 3.011 m on a 3 m track (marginal); a run
    failing by 1 % on theta but 33 % on the track is not marginal."""
    rows = [_row("a", "P", ok=False, tail_abs_theta=0.01003),
            _row("a", "Q", tail_abs_theta=0.0096),
            _row("a", "R", tail_abs_theta=0.009), _row("a", "S", ok=False, max_abs_x=3.011),
            _row("a", "T", ok=False, tail_abs_theta=0.0101, max_abs_x=4.0)]
    cmp = _cmp(rows, [A])
    assert [cmp.is_marginal(r) for r in rows] == [True, True, False, True, False]
    assert [m.text() for m in cmp.margins(rows[0])] == ["0.01003 vs 0.01 rad",
                                                       "0 vs 0.01 m/s", "0.5 vs 3 m"]
    assert cmp.margins(rows[3])[2].relative == pytest.approx(-0.011 / 3)
    assert cmp.score("P").marginal == 1 and cmp.score("T").marginal == 0


def test_rankings_under_the_three_weightings():
    """P is cheaper by the common cost and with the force weighted; Q with the cart
    weighted: the winners and the order change with the weighting, and say so."""
    from analysis.evaluation.metrics import WEIGHTINGS

    assert WEIGHTINGS["cart x10"] == ((10.0, 10.0, 100.0, 1.0), 1e-4)
    assert WEIGHTINGS["force x10"] == ((1.0, 1.0, 100.0, 1.0), 1e-3)
    rows = [_row("a", "P", cost=10.0, cost_cart10=50.0, cost_force10=12.0),
            _row("a", "Q", cost=20.0, cost_cart10=25.0, cost_force10=30.0)]
    cmp = _cmp(rows, [A])
    assert cmp.best("a").winners == ("P",) and cmp.best("a", "cart x10").winners == ("Q",)
    assert [c for c, _, _ in cmp.ranking()] == ["P", "Q"]
    assert [(c, m) for c, _, m in cmp.ranking("cart x10")] == [("Q", 1.0), ("P", 2.0)]
    with pytest.raises(ValueError, match="weighting"):
        cmp.best("a", "cart")


def test_the_costs_of_a_row_follow_the_weightings():
    """A row's three costs are quadratic_cost of its trajectory under each weighting."""
    from analysis.evaluation.metrics import WEIGHTINGS, quadratic_cost

    cmp = compare({"LQR": Factory(LQR, estimator="KF")}, [SHORT], progress=False, executor=_Serial())
    r, tr = cmp.rows[0], cmp.trajectories[("short", "LQR")]
    s = tr.s[1:]
    for w, col in (("common", "cost"), ("cart x10", "cost_cart10"),
                   ("force x10", "cost_force10")):
        q, rr = WEIGHTINGS[w]
        by_hand = float((np.sum(s * s * np.asarray(q)) + rr * np.sum(tr.u ** 2)) * tr.dt)
        assert getattr(r, col) == pytest.approx(by_hand, rel=1e-12)
        assert getattr(r, col) == quadratic_cost(tr, q, rr)
    assert r.cost_cart10 > r.cost and r.cost_force10 > r.cost


def test_a_noisy_scenario_runs_five_seeds_and_reports_the_success_rate():
    """Each seed's run is the scenario run with that noise_seed; the row keeps the
    scenario's own seed's trajectory and counts the seeds that succeed."""
    from dataclasses import replace

    from analysis.experiments.compare import N_SEEDS

    noisy = Scenario(name="noisy", s0=(0.0, 0.0, 0.2, 0.0), t_final=2.0, track=3.0,
                     noise_std=(0.0, 0.0, 0.004, 0.02), noise_seed=7)
    facs = {"LQR": Factory(LQR, estimator="KF"), "PID": TWO["PID"]}
    cmp = compare(facs, [noisy, SHORT], progress=False, executor=_Serial())
    assert N_SEEDS == 5
    for name, fac in facs.items():
        r = cmp.row("noisy", name)
        ok = [success(replace(noisy, noise_seed=7 + k).simulate(fac(noisy.controller_plant())),
                      noisy.track).ok for k in range(N_SEEDS)]
        assert r.seeds == N_SEEDS and r.seed_successes == sum(ok) and r.success == ok[0]
        assert r.seed_dependent == (0 < sum(ok) < N_SEEDS)
        own = noisy.simulate(fac(noisy.controller_plant()))
        assert np.array_equal(cmp.trajectories[("noisy", name)].s, own.s)
        assert cmp.row("short", name).seeds == 0             # no noise: one run
    assert len(cmp.rows) == 4


# -- equal conditions: one rate per scenario, the same measurements, N/A ---------------------
def test_every_default_row_of_the_suite_runs_at_its_scenarios_rate():
    """Each shipped scenario, shortened to two of its samples, with the default line-up (but
    the tuned PID, whose factory is a pid_factory as the others'): every row ran (none N/A) at
    the scenario's controller rate, 100 Hz or the 20 Hz scenario's (the push's disturbance, which
    comes later, is left out)."""
    import dataclasses

    from analysis.experiments.lineup import LINEUP_DT, default_names
    from analysis.scenarios.scenario import load_scenarios
    from analysis import SUITE_DIR

    suite = load_scenarios(SUITE_DIR)
    short = [dataclasses.replace(sc, t_final=2 * sc.controller_dt, disturbances=())
             for sc in suite]
    names = [n for n in default_names() if n != "PID-best"]
    res = compare(names, short, progress=False)
    for sc in short:
        assert sc.controller_dt == (0.05 if sc.name == "20 Hz" else LINEUP_DT), sc.name
        rows = res.rows_for(sc.name)
        assert [r.controller for r in rows] == names
        for r in rows:
            assert r.applicable, (sc.name, r.controller, r.reason)
            assert r.controller_dt == sc.controller_dt, (sc.name, r.controller)


def test_an_encoder_scenario_runs_every_full_state_controller_behind_an_estimator():
    from analysis.scenarios.scenario import Scenario as Sc

    enc = Sc(name="enc", s0=(0.0, 0.0, 0.1, 0.0), t_final=0.2, sensor="encoders",
             controller_dt=0.01)
    full = Sc(name="full", s0=(0.0, 0.0, 0.1, 0.0), t_final=0.2, controller_dt=0.01)
    names = ["PID", "LQR", "LQR-fc", "LQG", "MPC", "SwingUp"]
    res = compare(names, [enc, full], progress=False)
    label = {r.controller: r.label for r in res.rows_for("enc")}
    assert label == {"PID": "PID", "LQR": "LQR + KF", "LQR-fc": "LQR-fc + KF", "LQG": "LQG",
                     "MPC": "MPC + EKF", "SwingUp": "SwingUp + EKF"}
    assert all(r.applicable for r in res.rows)
    enc_rows = {r.controller: r for r in res.rows_for("enc")}
    assert enc_rows["LQR"].measures == "x, theta (encoders)"
    assert enc_rows["PID"].measures == "theta (encoders)"
    # the LQR behind the line-up's KF is the LQG: the same run, marked as such
    assert enc_rows["LQG"].same_as == "LQR"
    assert {r.controller: r.estimator for r in res.rows_for("full")} == dict.fromkeys(names, "")
    assert res.row("full", "LQR").measures == "full state"
    # the estimate feeds the controller: the KF's estimate is in the run's diagnostics
    traj = res.trajectories[("enc", "MPC")]
    assert "xhat[1]" in traj.info and np.all(np.isfinite(traj.info["xhat[1]"]))
    titles, cells = res.cells(("controller",), res.rows_for("enc"))
    assert [c[0] for c in cells] == list(label.values())


class _FullState:
    """A user's full-state controller (no estimator offered by its factory)."""

    dt = 0.01

    def reset(self):
        pass

    def __call__(self, t, s):
        return float(-LQR(CartPole(PAPER), dt=0.01).K[0] @ np.asarray(s))


def _full_state(plant, dt=None):
    return _FullState()


def test_a_full_state_controller_without_an_estimator_is_na_on_encoders(tmp_path):
    enc = Scenario(name="enc", s0=(0.0, 0.0, 0.1, 0.0), t_final=0.2, sensor="encoders",
                   controller_dt=0.01)
    row, traj = run_pair(enc, "mine", _full_state)
    assert traj is None and not row.applicable and not row.success
    assert row.reason == ("N/A: reads x_dot, theta_dot, which the sensor 'encoders' does not "
                          "measure, and has no estimator (put one in front: "
                          "controllers.Observed)")
    cmp = Comparison(scenarios=(enc,), controllers=("mine",), rows=(row,), trajectories={})
    path = cmp.to_csv(tmp_path / "na.csv")
    with open(path) as f:
        got = next(csv.DictReader(f))
    assert got["applicable"] == "False" and got["estimator"] == "" and got["cost"] == "nan"


# ---------------------------------------------------------------------------------------------
# the scoring and the findings, pinned by hand-built tables (mutation testing, docs/testing.md)
#
# Every expected value below is worked out by hand from the rows written in the test (the
# ranking, the ties, the counts, the printed text), never taken from the scorer's own output.
#
# Equivalent mutants of analysis/experiments/compare.py (no input tells them from the code):
# - ``Comparison.to_csv``: ``repr(float(v)) if isinstance(v, float) else v`` made
#   ``... if isinstance(v, float) and False else v``: the csv writer writes a float with
#   ``str``, which is ``repr`` for a Python float and for numpy's float64 alike.
# - ``Comparison.margins``: ``Criterion(track=None if track == math.inf else track)`` made
#   ``... if track == math.inf and False ...``: a ``Criterion`` reads ``track=inf`` as it reads
#   ``None``, an unlimited track (its docstring; the rod-only criterion).
# - ``format_value``: ``"inf" if v > 0`` made ``v >= 0`` or ``v > 1``: ``v`` is infinite there.
# - ``row_from_trajectory``: ``cost=quadratic_cost(traj, *WEIGHTINGS["common"])`` made
#   ``quadratic_cost(traj)``: the common weighting is the cost's default weights.
# - ``compare``: ``own_bar = True`` made ``None`` or ``False`` (its own bar left unclosed):
#   tqdm closes a bar when it is collected, which CPython does as ``compare`` returns; the
#   output is the same.
# - ``run_pair``: ``math.isclose(own_dt, want, rel_tol=1e-9)`` made ``math.isclose(own_dt,
#   want)``: 1e-9 is ``math.isclose``'s default; ``scenario.simulate(ctrl, record_info=...)``
#   made ``simulate(ctrl)`` or ``record_info=compiled_law_of(None) is None``: both record,
#   which a compiled law run in the fused kernel does not read (its rows take no per-step
#   diagnostics).
# - ``run_cost``: ``getattr(factory, "run_cost", 1.0)`` made ``..., None)``: a missing cost
#   then fails the type test and becomes 1.0 all the same.
# ---------------------------------------------------------------------------------------------
UP = Scenario(name="up", s0=(0.0, 0.0, math.pi, 0.0), t_final=2.0)


def _two_sample_run(s_last, u):
    """A hand-made two-sample run: the state 0 then ``s_last``, the forces ``u``."""
    u = np.asarray(u, dtype=float)
    s = np.zeros((u.size + 1, 4))
    if u.size:
        s[-1] = s_last
    return Trajectory(t=np.arange(u.size + 1) * 1e-3, s=s, u=u, completed=True, dt=1e-3)


def test_a_swing_up_starts_more_than_a_right_angle_from_upright_on_every_plant():
    """|theta0| > pi/2 on the cart-pole (the boundary itself, and 1.2 rad, are not a swing-up;
    2 rad either way is); on a mechanism the largest angle's distance from its target: the
    acrobot is upright at theta1 = pi, and its index 2 is theta2, not theta1."""
    from analysis.experiments.compare import is_swing_up, winner_criterion

    def cart(th):
        return Scenario(name="c", s0=(0.0, 0.0, th, 0.0), t_final=1.0)

    def acrobot(th1):
        return Scenario(name="a", mechanism="acrobot", s0={"theta1": th1, "theta2": 0.0},
                        t_final=1.0)

    assert [is_swing_up(cart(th)) for th in (1.2, math.pi / 2, 2.0, -2.0)] == [
        False, False, True, True]
    # pi - pi/2 is pi/2 exactly in binary: the boundary is excluded here too
    assert [is_swing_up(acrobot(th)) for th in (0.0, math.pi - 1.2, math.pi - 2.0,
                                                 math.pi / 2)] == [True, False, True, False]
    two = Scenario(name="d", mechanism="double_cart_pole", s0={"theta2": 2.0}, t_final=1.0)
    assert is_swing_up(two) and winner_criterion(two) == "settling_time"
    assert winner_criterion(acrobot(math.pi - 0.1)) == "cost"


def test_a_score_names_its_not_applicable_and_not_run_scenarios_in_words():
    """Q succeeds on a, does not run on b, is N/A on c: 1 of 1 judged, 1 N/A, 1 not run."""
    rows = [_row("a", "P"), _row("a", "Q"), _row("b", "P", ok=False), _row("c", "P"),
            Row("c", "Q", False, "N/A: reads x_dot", applicable=False)]
    cmp = _cmp(rows, [A, B, C])
    q = cmp.score("Q")
    assert tuple(q) == ("Q", 1, 0, 1, 1, 0, 0) and q.judged == 1
    assert q.text() == "1/1, 1 N/A, 1 not run"
    assert cmp.score("P").text() == "2/3"
    with pytest.raises(ValueError) as err:
        cmp.score("R")
    assert str(err.value) == "controller: 'R' is not in this comparison; have P, Q"


def test_the_best_run_is_stated_with_its_criterion_unit_and_the_next_one():
    """The verdict's words and every field of the record, worked out from the costs."""
    from analysis.experiments.compare import Best

    # one winner, the next 50 % dearer (150 / 100 - 1); the failed run never counts
    cmp = _cmp([_row("a", "P", cost=100.0, cost_force10=7.0), _row("a", "R", cost=150.0,
                                                                     cost_force10=9.0),
                _row("a", "F", ok=False, cost=1.0)], [A])
    b = cmp.best("a")
    assert tuple(b) == ("a", "cost", "common", ("P",), 100.0, "R", 0.5)
    assert b.text() == "P (J 100; next R +50.0 %)"
    b = cmp.best("a", "force x10")
    assert (b.weighting, b.value, b.winners, b.runner_up) == ("force x10", 7.0, ("P",), "R")
    # alone in its scenario: no runner-up, no gap, no "next"
    b = _cmp([_row("a", "P", cost=100.0)], [A]).best("a", "cart x10")
    assert tuple(b)[:6] == ("a", "cost", "cart x10", ("P",), 100.0, "") and math.isnan(b.gap)
    assert b.text() == "P (J 100)" and isinstance(b, Best)
    # no success at all
    b = _cmp([_row("a", "P", ok=False)], [A]).best("a", "force x10")
    assert tuple(b)[:4] == ("a", "cost", "force x10", ()) and b.runner_up == ""
    assert math.isnan(b.value) and math.isnan(b.gap) and b.text() == "no success"
    # a swing-up is judged by the time to balance, in seconds
    cmp = _cmp([_row("up", "Slow", cost=30.0, settling_time=6.0),
                _row("up", "Fast", cost=90.0, settling_time=3.0)], [UP])
    b = cmp.best("up")
    assert tuple(b) == ("up", "settling_time", "common", ("Fast",), 3.0, "Slow", 1.0)
    assert b.text() == "Fast (t 3 s; next Slow +100.0 %)"
    b = _cmp([_row("up", "Fast", settling_time=3.0)], [UP]).best("up")
    assert b.text() == "Fast (t 3 s)" and b.runner_up == "" and math.isnan(b.gap)
    with pytest.raises(ValueError) as err:
        cmp.best("up", "cart")
    assert str(err.value) == ("weighting must be one of 'common', 'cart x10', 'force x10'; "
                              "got 'cart'")


def test_the_tie_band_includes_its_edge_and_equal_values_keep_the_line_up_order():
    """100 + 0.02 * 100 is 102 exactly in binary: a run at 102 ties, one at 102.5 is next;
    equal costs keep the line-up's order (Zed before Abe), not the names' order; a best
    cost of 0 has an infinite gap to the next."""
    assert 100.0 + 0.02 * 100.0 == 102.0
    cmp = _cmp([_row("a", "P", cost=100.0), _row("a", "Q", cost=102.0),
                _row("a", "R", cost=102.5)], [A])
    b = cmp.best("a")
    assert b.winners == ("P", "Q") and b.runner_up == "R"
    assert b.gap == pytest.approx(0.025, abs=1e-12)
    assert b.text() == "tie of P, Q (within 2 %, J 100)"
    b = _cmp([_row("a", "P", cost=100.0), _row("a", "Q", cost=102.0)], [A]).best("a")
    assert b.winners == ("P", "Q") and b.runner_up == "" and math.isnan(b.gap)
    cmp = _cmp([_row("a", "Zed", cost=10.0), _row("a", "Abe", cost=10.0)], [A])
    assert cmp.best("a").winners == ("Zed", "Abe")
    b = _cmp([_row("a", "P", cost=0.0), _row("a", "Q", cost=5.0)], [A]).best("a")
    assert b.winners == ("P",) and b.runner_up == "Q" and b.gap == math.inf


def test_the_ranking_by_hand_over_cost_swing_up_and_unsolved_scenarios():
    """Line-up Q, P, F, N over five scenarios (z first: nobody succeeds there):

    - a: P 0.5, Q 1.0 succeed, F fails at 0.1 (does not count): ratios P 1, Q 2;
    - b: Q 10, P 20, F 40 succeed: ratios Q 1, P 2, F 4;
    - up (a swing-up, by the time to balance): P 2 s, Q 4 s: ratios P 1, Q 2 (their costs,
      90 and 30, would say the opposite);
    - zero: P alone succeeds, at cost 0: no ratio can be taken, the scenario is skipped.

    Successes P 4, Q 3, F 1, N 0; medians P (1, 2, 1) -> 1, Q (2, 1, 2) -> 2, F 4, N none
    (inf)."""
    z = Scenario(name="z", t_final=2.0)
    zero = Scenario(name="zero", t_final=2.0)
    rows = [_row("z", c, ok=False) for c in "QPFN"]
    rows += [_row("a", "Q", cost=1.0), _row("a", "P", cost=0.5),
             _row("a", "F", ok=False, cost=0.1), _row("a", "N", ok=False)]
    rows += [_row("b", "Q", cost=10.0), _row("b", "P", cost=20.0), _row("b", "F", cost=40.0),
             _row("b", "N", ok=False)]
    rows += [_row("up", "Q", cost=30.0, settling_time=4.0),
             _row("up", "P", cost=90.0, settling_time=2.0),
             _row("up", "F", ok=False), _row("up", "N", ok=False)]
    rows += [_row("zero", "Q", ok=False), _row("zero", "P", cost=0.0),
             _row("zero", "F", ok=False), _row("zero", "N", ok=False)]
    cmp = _cmp(rows, [z, A, B, UP, zero], controllers=("Q", "P", "F", "N"))
    assert cmp.ranking() == (("P", 4, 1.0), ("Q", 3, 2.0), ("F", 1, 4.0), ("N", 0, math.inf))


def test_a_scenario_repeats_another_only_with_the_same_controllers_and_a_made_run():
    """Repeats need the same controller set (b lacks Q, d has one more), at least one run
    made in each (all N/A is no evidence), and every made run the same: one made run and an
    N/A row after it is a repeat."""
    t1 = _run(0.001)
    D = Scenario(name="d", t_final=2.0)
    rows = [_row("a", "P"), _row("a", "Q"), _row("b", "P")]
    cmp = _cmp(rows, [A, B], {("a", "P"): t1, ("a", "Q"): _run(0.002), ("b", "P"): t1})
    assert cmp.repeated_scenarios() == {} and cmp.counted_scenarios() == ("a", "b")
    cmp = _cmp([_row("a", "P"), _row("d", "P"), _row("d", "Q")], [A, D],
               {("a", "P"): t1, ("d", "P"): t1, ("d", "Q"): _run(0.002)})
    assert cmp.repeated_scenarios() == {}
    na = [Row(n, "P", False, "N/A: x", applicable=False) for n in "ab"]
    assert _cmp(na, [A, B]).repeated_scenarios() == {}
    rows = [_row("a", "P"), Row("a", "Q", False, "N/A: x", applicable=False),
            _row("b", "P"), Row("b", "Q", False, "N/A: x", applicable=False)]
    cmp = _cmp(rows, [A, B], {("a", "P"): t1, ("b", "P"): t1})
    assert cmp.repeated_scenarios() == {"b": "a"} and cmp.counted_scenarios() == ("a",)


def test_the_same_run_tolerance_by_hand():
    """scale = 1 + the larger of the two arrays' largest magnitudes, and the runs agree when
    the largest difference is <= rtol * scale: u = 0 vs 1 at rtol 0.5 is 1 <= 0.5 * 2 (the
    same run, at the edge); u = 0.5 vs -0.5 at rtol 0.6 is 1 > 0.6 * 1.5 = 0.9 (not); runs
    of no step compare their single state; a completed run is not an unfinished one."""
    from analysis.experiments.compare import same_run

    zero, one = _two_sample_run(0.0, [0.0]), _two_sample_run(0.0, [1.0])
    assert same_run(zero, one, rtol=0.5) and not same_run(zero, one, rtol=0.49)
    assert not same_run(_two_sample_run(0.0, [0.5]), _two_sample_run(0.0, [-0.5]), rtol=0.6)
    assert same_run(_two_sample_run(0.0, [0.5]), _two_sample_run(0.0, [-0.5]), rtol=2 / 3)
    assert same_run(_two_sample_run(0.0, []), _two_sample_run(0.0, []))
    a = _two_sample_run(0.0, [0.0])
    unfinished = Trajectory(t=a.t, s=a.s, u=a.u, completed=False, dt=a.dt)
    assert not same_run(a, unfinished)
    assert not same_run(a, _two_sample_run(0.0, [0.0, 0.0]))


def test_a_rows_margins_only_for_a_made_and_completed_run_and_none_for_an_unlimited_track():
    """An N/A row has no margins even with a number in it, nor a run that did not complete
    (NaN balance input); an unlimited track is the paper's rod-only criterion: only the
    rod is graded, not the cart's speed nor its excursion."""
    free = Scenario(name="free", t_final=2.0, track=math.inf)
    rows = [Row("a", "N", False, "N/A: x", applicable=False, tail_abs_theta=0.001,
                end_speed=0.0, max_abs_x=0.5),
            Row("a", "D", False, "diverged", end_speed=0.0, max_abs_x=0.5),
            _row("free", "P", tail_abs_theta=0.002, end_speed=0.004, max_abs_x=7.0)]
    cmp = _cmp(rows, [A, free])
    assert cmp.margins(rows[0]) == () and cmp.margins(rows[1]) == ()
    assert [m.text() for m in cmp.margins(rows[2])] == ["0.002 vs 0.01 rad"]


def test_lookups_name_what_is_missing():
    cmp = _cmp([_row("a", "P")], [A])
    with pytest.raises(KeyError) as err:
        cmp.row("a", "nobody")
    assert err.value.args == (("a", "nobody"),)
    with pytest.raises(KeyError) as err:
        cmp.scenario("nowhere")
    assert err.value.args == ("nowhere",)


def test_the_text_table_of_one_scenario_written_out(tmp_path):
    """Columns two spaces apart, each as wide as its widest cell, names left and verdicts
    and numbers right; an N/A row's verdict "N/A" and its missing cost "-"."""
    from dataclasses import fields

    rows = [_row("a", "P", cost=10.0), _row("b", "P", cost=12.5),
            Row("b", "Quick", False, "N/A: x", applicable=False)]
    cmp = _cmp(rows, [A, B])
    cols = ("scenario", "controller", "success", "cost")
    assert cmp.table(cols, scenario="b") == "\n".join([
        "scenario  controller   ok  cost J",
        "--------  ----------  ---  ------",
        "b         P           yes    12.5",
        "b         Quick       N/A       -"])
    assert cmp.table(("reason", "cost"), scenario="b") == "\n".join([
        "why not   cost J", "--------  ------", "balanced    12.5", "N/A: x         -"])
    assert cmp.table(cols).splitlines()[2] == "a         P           yes      10"
    assert len(cmp.table(cols).splitlines()) == 5
    titles, cells = cmp.cells(("controller", "cost"), rows=rows[1:2])
    assert titles == ["controller", "cost J"] and cells == [["P", "12.5"]]
    with pytest.raises(ValueError) as err:
        cmp.cells(("controller", "bogus"))
    assert str(err.value) == ("columns: unknown column 'bogus'; allowed "
                              + ", ".join(f.name for f in fields(Row)))
    path = cmp.to_csv(tmp_path / "rows.csv")
    data = path.read_bytes()
    assert b"\r" not in data and data.count(b"\n") == 4
    assert data.split(b"\n")[0] == ",".join(f.name for f in fields(Row)).encode()


def test_a_comparison_keeps_a_read_only_copy_of_its_trajectories():
    trajs = {("a", "P"): _run(0.001)}
    cmp = _cmp([_row("a", "P")], [A], trajs)
    trajs[("a", "P")] = None
    assert cmp.trajectories[("a", "P")] is not None
    with pytest.raises(TypeError):
        cmp.trajectories[("a", "P")] = None


def test_noise_on_the_measurements_alone_makes_a_scenario_noisy():
    from analysis.experiments.compare import is_noisy

    assert is_noisy(Scenario(name="n", t_final=1.0, noise_std=(0.0, 0.0, 1e-3, 0.0)))
    assert not is_noisy(Scenario(name="q", t_final=1.0))


def test_a_controller_without_a_rate_is_na_where_the_scenario_sets_one():
    """A controller with no ``dt`` runs at every plant step; asked for 100 Hz it is N/A,
    saying both rates in words."""
    class Free:
        def __call__(self, state, t=0.0):
            return 0.0

    row, traj = run_pair(Scenario(name="r", t_final=1.0, controller_dt=0.01), "Free",
                         lambda plant, dt=None: Free())
    assert traj is None and not row.applicable
    assert row.reason == "N/A: runs at its own rate (every plant step), not the scenario's 100 Hz"
    assert (row.scenario, row.controller) == ("r", "Free")


def test_cells_are_printed_by_their_columns_rules():
    """Each rule of format_value on a value whose printed form is worked out by hand."""
    from analysis.experiments.compare import format_value as fv

    assert [fv("success", True), fv("success", False)] == ["yes", "NO"]
    assert [fv("applicable", True), fv("applicable", False)] == ["yes", "N/A"]
    assert [fv("seeds", 5), fv("seeds", 0), fv("seed_successes", 3.0)] == ["5", "-", "3"]
    assert [fv("same_as", "LQR"), fv("same_as", "")] == ["= LQR", ""]
    assert [fv("reason", "balanced"), fv("estimator", "KF")] == ["balanced", "KF"]
    assert [fv("cost", math.nan), fv("cost", math.inf), fv("cost", -math.inf)] == [
        "-", "inf", "-inf"]
    # solver times in ms, 3 significant digits: 1.2345 ms -> "1.23"
    assert [fv(c, 0.0012345) for c in ("solve_time_median", "solve_time_p95",
                                       "solve_time_max")] == ["1.23"] * 3
    assert [fv("fallbacks", 3.4), fv("deadline_misses", 2.4)] == ["3", "2"]
    assert [fv("rmse", 0.0123456), fv("mae", 0.5), fv("tail_abs_theta", 0.01)] == [
        "0.0123", "0.5000", "0.0100"]
    assert [fv("cost", 123.456), fv("cost", 1234567.0), fv("peak_force", 7)] == [
        "123.5", "1.235e+06", "7"]
    rows = [Row("a", "LQR", True, "balanced", estimator="KF", same_as="PID", seeds=5,
                seed_successes=4),
            Row("a", "MPC", False, "N/A: x", applicable=False)]
    cmp = _cmp(rows, [A])
    cols = ("controller", "success", "applicable", "same_as", "seeds", "seed_successes")
    assert cmp.cells(cols)[1] == [["LQR + KF", "yes", "yes", "= PID", "5", "4"],
                                  ["MPC", "N/A", "N/A", "", "-", "-"]]


def test_a_refusal_is_told_in_its_first_sentence_within_110_characters():
    from analysis.experiments.compare import _error_text, _one_line

    assert _one_line(ValueError("Q must be symmetric. Got x.\nmore")) == "Q must be symmetric"
    assert _one_line(ValueError("  no design.  ")) == "no design"
    assert _one_line(ValueError("gain too large for MAX.")) == "gain too large for MAX"
    assert _one_line(ValueError("")) == "ValueError"
    assert _one_line(TypeError("\n")) == "TypeError"
    assert _one_line(ValueError("a" * 110)) == "a" * 110
    assert _one_line(ValueError("a" * 111)) == "a" * 107 + "..."
    assert _one_line(ValueError("a" * 105 + "  " + "b" * 10)) == "a" * 105 + "..."
    assert _one_line(ValueError("a" * 30), limit=20) == "a" * 17 + "..."
    assert _error_text(RuntimeError("boom\nsecond")) == "RuntimeError: boom"
    assert _error_text(KeyError()) == "KeyError" and _error_text(ValueError("")) == "ValueError"


def test_an_na_row_is_one_line_and_keeps_its_fields():
    from analysis.experiments.compare import not_applicable

    r = not_applicable(A, "X", "reads  x_dot,\n theta_dot", controller_dt=0.01, estimator="KF")
    assert (r.scenario, r.controller, r.success, r.reason, r.applicable, r.controller_dt,
            r.estimator) == ("a", "X", False, "N/A: reads x_dot, theta_dot", False, 0.01, "KF")
    assert math.isnan(r.cost) and r.measures == ""


def test_a_run_cost_below_one_is_kept_and_a_zero_one_is_nonsense():
    from analysis.experiments.compare import run_cost

    sc = Scenario(name="s", t_final=4.0)

    class Cheap:
        run_cost = 0.5

    class Free:
        run_cost = 0

    assert run_cost((sc, "c", Cheap())) == 2.0 and run_cost((sc, "f", Free())) == 4.0


def test_the_seeds_after_the_scenarios_own_and_their_successes_folded_in():
    """Seed 7 is followed by 8..11 (fresh noise, None, without a seed); the extra seeds'
    successes are added to the row's own: P 1 + 2 of 4 = 3 of 5, Q 0 + 1 = 1 of 5; an N/A
    row and a row without extra seeds are left alone."""
    from analysis.experiments.compare import N_SEEDS, _extra_seeds, _with_seeds

    assert N_SEEDS == 5
    assert _extra_seeds(replace(A, noise_seed=7)) == [8, 9, 10, 11]
    assert _extra_seeds(replace(A, noise_seed=None)) == [None] * 4
    main = [(_row("a", "P"), "tp"), (_row("a", "Q", ok=False), None),
            (Row("a", "N", False, "N/A: x", applicable=False), None), (_row("b", "P"), None)]
    extra = [(_row("a", "P", ok=k < 2), None) for k in range(4)]
    extra += [(_row("a", "Q", ok=k == 3), None) for k in range(4)]
    extra += [(Row("a", "N", False, "N/A: x", applicable=False), None)] * 4
    out = _with_seeds(main, extra)
    assert [(r.controller, r.scenario, r.seeds, r.seed_successes) for r, _ in out] == [
        ("P", "a", 5, 3), ("Q", "a", 5, 1), ("N", "a", 0, 0), ("P", "b", 0, 0)]
    assert [t for _, t in out] == ["tp", None, None, None]
    assert out[0][0].seed_dependent and out[1][0].seed_dependent


def test_solver_statistics_once_per_controller_sample_by_hand():
    """Ten plant steps of 1 ms, a controller of 2 ms: samples 0, 2, .., 8 hold solve times
    1..5 ms (median 3, 95th percentile 4 + 0.8 = 4.8 by linear interpolation, max 5), two
    non-zero statuses and one missed deadline among them (the held steps' values are
    ignored)."""
    from analysis.experiments.compare import _solver_statistics

    st = np.repeat([1e-3, 2e-3, 3e-3, 4e-3, 5e-3], 2)
    st[1::2] = 1.0                                           # held steps: never read
    status = np.array([0, 9, 1, 9, 0, 9, 2, 9, 0, 9])
    missed = np.array([0, 1, 0, 1, 1, 1, 0, 1, 0.5, 1])
    info = {"solve_time": st, "solver_status": status, "deadline_missed": missed}
    traj = Trajectory(t=np.arange(11) * 1e-3, s=np.zeros((11, 4)), u=np.zeros(10), info=info)
    got = _solver_statistics(traj, 2e-3)
    assert set(got) == {"solve_time_median", "solve_time_p95", "solve_time_max",
                        "fallbacks", "deadline_misses"}
    assert got["solve_time_median"] == pytest.approx(3e-3, rel=1e-12)
    assert got["solve_time_p95"] == pytest.approx(4.8e-3, rel=1e-12)
    assert got["solve_time_max"] == 5e-3
    assert (got["fallbacks"], got["deadline_misses"]) == (2.0, 1.0)
    every = _solver_statistics(traj, None)                   # every plant step a sample
    assert (every["solve_time_max"], every["fallbacks"], every["deadline_misses"]) == (
        1.0, 7.0, 6.0)
    assert _solver_statistics(traj, 4e-4) == every           # faster than the plant: every step
    assert _solver_statistics(replace(traj, info={}), 2e-3) == {}
    empty = Trajectory(t=np.zeros(1), s=np.zeros((1, 4)), u=np.zeros(0),
                       info={k: v[:0] for k, v in info.items()})
    assert _solver_statistics(empty, None) == {}


def test_a_mechanisms_row_reads_every_coordinate_by_hand():
    """A hand-made 2 s run of the double cart-pole (100 Hz): theta1 decays from 0.1 rad,
    theta2 swings at 0.05 rad, the cart drifts to 0.2 m. The theta columns are those of the
    larger wrapped angle error at each sample, the x columns the cart's, the forces' by
    their definitions; the verdict, the settling time and the costs are those of the
    evaluation modules on the mechanism's coordinates."""
    from analysis.evaluation.coordinates import coordinates_of
    from analysis.evaluation.metrics import (WEIGHTINGS, cost_weights, quadratic_cost,
                                             time_saturated, time_to_balance)
    from analysis.experiments.compare import row_from_trajectory

    sc = Scenario(name="m", mechanism="double_cart_pole", s0={"theta1": 0.1}, t_final=2.0)
    plant = sc.plant()
    coords = coordinates_of(plant)
    n, dt = 200, 0.01
    t = np.arange(n + 1) * dt
    s = np.zeros((n + 1, 6))
    s[:, 0] = np.linspace(0.0, 0.2, n + 1)
    s[:, 1] = 0.1
    s[-1, 1] = 0.15                                            # the last speed apart
    s[:, 2] = 0.1 * np.exp(-3.0 * t)
    s[:, 4] = 2 * math.pi + 0.05 * np.sin(7.0 * t)             # a full turn: wrapped away
    u = np.linspace(-3.0, 5.0, n)
    st = np.full(n, 2e-3)
    st[1::2] = 9e-3                                            # held steps of a 20 ms law
    info = {"solve_time": st}
    traj = Trajectory(t=t, s=s, u=u, info=info, completed=True, dt=dt)
    row = row_from_trajectory(sc, "K", traj, 0.02)
    e = np.maximum(np.abs(s[1:, 2]), np.abs(s[1:, 4] - 2 * math.pi))   # wrapped by hand
    verdict = success(traj, sc.track, coordinates=coords)
    assert (row.scenario, row.controller, row.success, row.reason) == (
        "m", "K", verdict.ok, verdict.reason)
    assert row.rmse == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-12)
    assert row.mae == pytest.approx(np.mean(e), rel=1e-12)
    assert row.settling_time == time_to_balance(traj, coordinates=coords)
    assert row.peak_force == 5.0
    assert row.rms_force == pytest.approx(np.sqrt(np.mean(u * u)), rel=1e-12)
    assert row.control_energy == pytest.approx(np.sum(u * u) * dt, rel=1e-12)
    assert row.max_abs_x == pytest.approx(0.2, rel=1e-12)
    assert row.final_abs_x == pytest.approx(0.2, rel=1e-12) and row.final_abs_x_dot == 0.15
    assert (row.duration, row.controller_dt) == (2.0, 0.02)
    last = t[1:] >= 1.0 - 1e-9                                 # the last second's samples
    assert row.tail_abs_theta == pytest.approx(np.max(e[last]), rel=1e-12)
    assert row.end_speed == pytest.approx(0.1, abs=1e-3)
    assert row.time_saturated == time_saturated(traj, plant.force_limit)
    for w, column in (("common", "cost"), ("cart x10", "cost_cart10"),
                      ("force x10", "cost_force10")):
        assert w in WEIGHTINGS
        want = quadratic_cost(traj, *cost_weights(coords, plant.force_limit, w),
                              coordinates=coords)
        assert getattr(row, column) == want and math.isfinite(want)
        # the turned angle counts by its wrapped error: a cost far below 2 pi's square
        assert want < quadratic_cost(traj, *cost_weights(coords, plant.force_limit, w))
    assert row.cost != row.cost_cart10 != row.cost_force10
    assert row.solve_time_median == row.solve_time_max == 2e-3   # once per 20 ms sample
    assert math.isnan(row.overshoot) and math.isnan(row.limit_cycle)
    assert math.isnan(row_from_trajectory(sc, "K", traj).controller_dt)
    stopped = Trajectory(t=t[:1], s=s[:1], u=u[:0], completed=False, dt=dt)
    r = row_from_trajectory(sc, "K", stopped, 0.02)
    want = success(stopped, sc.track, coordinates=coords)
    assert (r.scenario, r.controller, r.success, r.reason, r.duration, r.controller_dt) == (
        "m", "K", False, want.reason, 0.0, 0.02)
    assert math.isnan(r.rmse) and math.isnan(row_from_trajectory(sc, "K", stopped).controller_dt)
    # a mechanism without a cart (the acrobot, actuated at its elbow): no end position
    ac = Scenario(name="ac", mechanism="acrobot", s0={"theta2": 0.05}, t_final=2.0)
    s4 = np.zeros((n + 1, 4))
    s4[:, 0] = math.pi
    r = row_from_trajectory(ac, "K", Trajectory(t=t, s=s4, u=np.zeros(n), dt=dt))
    assert r.success and math.isnan(r.final_abs_x) and math.isnan(r.final_abs_x_dot)


def test_a_cart_poles_row_from_a_hand_made_run():
    """A hand-made 2 s run of the paper's plant (100 Hz): the rod decays from 0.2 rad, the
    cart drifts to 0.2 m, the force sits at the 500 N limit for its first ten steps (0.1
    s). Columns by their definitions; the verdict, the settling time, the last second's
    inputs and the costs are those of the evaluation modules, on the paper's dead zone
    (its Coulomb force, 29.4 N)."""
    from analysis.evaluation.metrics import WEIGHTINGS, quadratic_cost, time_to_balance
    from analysis.evaluation.verdict import end_speed, limit_cycle_amplitude, tail_max_abs_theta
    from analysis.experiments.compare import row_from_trajectory

    sc = Scenario(name="c", s0=(0.0, 0.0, 0.2, 0.0), t_final=2.0, track=3.0)
    assert (sc.plant().params.coulomb_force, sc.plant().params.force_limit) == (29.4, 500.0)
    n, dt = 200, 0.01
    t = np.arange(n + 1) * dt
    s = np.zeros((n + 1, 4))
    s[:, 0] = np.linspace(0.0, 0.2, n + 1)
    s[:, 1] = 0.1
    s[-1, 1] = -0.15
    s[:, 2] = 0.2 * np.exp(-3.0 * t) - 0.002
    u = np.linspace(-3.0, 5.0, n)
    u[:10] = 500.0
    st = np.full(n, 2e-3)
    st[1::2] = 9e-3
    traj = Trajectory(t=t, s=s, u=u, info={"solve_time": st}, completed=True, dt=dt)
    row = row_from_trajectory(sc, "K", traj, 0.02)
    th = s[1:, 2]
    v = success(traj, 3.0, dead_zone=29.4)
    assert (row.scenario, row.controller, row.success, row.reason) == ("c", "K", v.ok, v.reason)
    assert row.rmse == pytest.approx(np.sqrt(np.mean(th * th)), rel=1e-12)
    assert row.mae == pytest.approx(np.mean(np.abs(th)), rel=1e-12)
    # theta0 = 0.198 rad crosses zero and ends at its lowest, 0.2 exp(-6) - 0.002 rad
    assert row.overshoot == pytest.approx(100 * (0.002 - 0.2 * math.exp(-6.0)) / 0.198,
                                          rel=1e-9)
    assert row.settling_time == time_to_balance(traj)
    assert (row.peak_force, row.time_saturated) == (500.0, pytest.approx(0.1, rel=1e-9))
    assert row.rms_force == pytest.approx(np.sqrt(np.mean(u * u)), rel=1e-12)
    assert row.control_energy == pytest.approx(np.sum(u * u) * dt, rel=1e-12)
    assert row.max_abs_x == pytest.approx(0.2) and row.final_abs_x == pytest.approx(0.2)
    assert row.final_abs_x_dot == 0.15 and (row.duration, row.controller_dt) == (2.0, 0.02)
    assert row.tail_abs_theta == tail_max_abs_theta(traj)
    assert row.end_speed == end_speed(traj)
    assert row.limit_cycle == limit_cycle_amplitude(traj)
    for w, column in (("common", "cost"), ("cart x10", "cost_cart10"),
                      ("force x10", "cost_force10")):
        assert getattr(row, column) == quadratic_cost(traj, *WEIGHTINGS[w])
    assert row.cost != row.cost_cart10 != row.cost_force10
    assert row.solve_time_median == row.solve_time_max == 2e-3   # once per 20 ms sample
    assert math.isnan(row_from_trajectory(sc, "K", traj).controller_dt)
    # the angle is measured wrapped: a full turn more changes no error
    turned = s.copy()
    turned[:, 2] += 2 * math.pi
    r = row_from_trajectory(sc, "K", Trajectory(t=t, s=turned, u=u, completed=True, dt=dt))
    assert (r.rmse, r.mae) == (pytest.approx(row.rmse, rel=1e-9), pytest.approx(row.mae, rel=1e-9))
    # a run that did not complete: no last-second inputs
    cut = Trajectory(t=t, s=s, u=u, completed=False, dt=dt)
    r = row_from_trajectory(sc, "K", cut)
    assert not r.success and r.reason == success(cut, 3.0, dead_zone=29.4).reason
    assert math.isnan(r.tail_abs_theta) and math.isnan(r.end_speed)
    assert math.isnan(r.limit_cycle)
    # stopped at its first step
    stopped = Trajectory(t=t[:1], s=s[:1], u=u[:0], completed=False, dt=dt)
    r = row_from_trajectory(sc, "K", stopped, 0.02)
    assert (r.scenario, r.controller, r.success, r.duration, r.controller_dt) == (
        "c", "K", False, 0.0, 0.02)
    assert r.reason == success(stopped, 3.0).reason and math.isnan(r.rmse)
    assert math.isnan(row_from_trajectory(sc, "K", stopped).controller_dt)
    # a frictionless plant without a force limit: no dead zone, never saturated
    free = Scenario(name="f", preset="ctms", s0=(0.0, 0.0, 0.2, 0.0), t_final=2.0, track=3.0)
    r = row_from_trajectory(free, "K", traj)
    assert r.time_saturated == 0.0 and r.reason == success(traj, 3.0, dead_zone=0.0).reason


def test_a_rows_verdict_names_the_paper_plants_dead_zone_in_a_limit_cycle():
    """A rod cycling at 0.02 rad, 1 Hz, for 6 s under a 0.5 N force: on the paper's plant
    (Coulomb friction, 29.4 N) the row's verdict blames the dead zone, the force inside it
    all the time; a frictionless plant has none to blame: CTMS, the paper's plant with its
    friction switched off (its Coulomb force still set), the cart-pole as a mechanism."""
    from analysis.experiments.compare import row_from_trajectory

    n, dt = 600, 0.01
    t = np.arange(n + 1) * dt
    s = np.zeros((n + 1, 4))
    s[:, 2] = 0.02 * np.sin(2 * math.pi * t)
    traj = Trajectory(t=t, s=s, u=np.full(n, 0.5), completed=True, dt=dt)
    paper = Scenario(name="p", s0=(0.0, 0.0, 0.0, 0.0), t_final=6.0, track=3.0)
    r = row_from_trajectory(paper, "K", traj)
    assert not r.success and r.reason.startswith("not balanced: limit cycle of 0.02 rad "
                                                 "from the friction dead zone")
    assert "|u| inside the 29.4 N dead zone 100 % of the time" in r.reason
    for free in (Scenario(name="c", preset="ctms", s0=(0.0, 0.0, 0.0, 0.0), t_final=6.0,
                          track=3.0),
                 Scenario(name="n", params={"friction": "none"}, s0=(0.0, 0.0, 0.0, 0.0),
                          t_final=6.0, track=3.0),
                 Scenario(name="m", mechanism="cart_pole", s0=[0.0, 0.0, 0.0, 0.0],
                          t_final=6.0, track=3.0)):
        r = row_from_trajectory(free, "K", traj)
        assert r.reason.startswith("not balanced: limit cycle of 0.02 rad (")
        assert "dead zone" not in r.reason


def _zero_design(plant):
    return ZeroForce()


class _Costed:
    """A factory of :class:`ZeroForce` that says what its runs cost and records its calls."""

    def __init__(self, cost, calls):
        self.run_cost, self.calls = cost, calls

    def __call__(self, plant):
        self.calls.append(self.run_cost)
        return ZeroForce()


class _Recorder:
    """An executor with map only, recording the order it is handed the tasks in."""

    def __init__(self):
        self.seen = []

    def map(self, fn, items):
        items = list(items)
        self.seen.append(items)
        return map(fn, items)


class _Bar:
    """A caller's progress bar: counts, has no close."""

    def __init__(self):
        self.n = 0

    def update(self, k):
        self.n += k


def test_compare_refuses_bad_arguments_by_their_words():
    with pytest.raises(ValueError) as err:
        compare({}, [A])
    assert str(err.value) == "controllers must be a non-empty mapping of name -> factory"
    for bad in ([], [A, "b"]):
        with pytest.raises(ValueError) as err:
            compare({"Z": lambda plant: ZeroForce()}, bad)
        assert str(err.value) == "scenarios must be a non-empty sequence of Scenario objects"
    with pytest.raises(ValueError) as err:
        compare({"Z": lambda plant: ZeroForce()}, [C, A, replace(B, name="a")])
    assert str(err.value) == "scenarios: the name 'a' is used twice"


def test_compare_runs_the_costliest_first_and_returns_the_tasks_order():
    """Three line-up factories that cost 1, 30 and 10 on two 0.05 s scenarios (six runs): the
    executor is handed them costliest first (30, 30, 10, 10, 1, 1, the earlier task first
    among equals), the rows come back scenario-major in the line-up's order, and a caller's
    bar is advanced once per run and left open."""
    fac = {"one": Factory(_zero_design, run_cost=1.0),
           "thirty": Factory(_zero_design, run_cost=30.0),
           "ten": Factory(_zero_design, run_cost=10.0)}
    s1 = Scenario(name="s1", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05)
    s2 = Scenario(name="s2", s0=(0.0, 0.0, 0.02, 0.0), t_final=0.05)
    ex, bar = _Recorder(), _Bar()
    cmp = compare(fac, [s1, s2], progress=bar, executor=ex)
    handed = [(sc.name, name) for chunk in ex.seen for sc, name, _ in chunk]
    assert handed == [("s1", "thirty"), ("s2", "thirty"), ("s1", "ten"), ("s2", "ten"),
                      ("s1", "one"), ("s2", "one")]
    assert [(r.scenario, r.controller) for r in cmp.rows] == [
        (s, c) for s in ("s1", "s2") for c in ("one", "thirty", "ten")]
    assert cmp.scenarios == (s1, s2) and cmp.controllers == ("one", "thirty", "ten")
    assert bar.n == 6
    traj = cmp.trajectories[("s2", "ten")]
    assert traj.s[0, 2] == 0.02 and traj.t[-1] == pytest.approx(0.05)
    # the rows are those of the runs: each its own scenario's, none lost
    assert all(r.duration == pytest.approx(0.05) and r.reason for r in cmp.rows)


def test_compare_runs_few_pairs_in_this_process_and_noisy_ones_five_times():
    """Two pairs and no executor run here (the factory's calls are seen in this process);
    given an executor, compare uses it even for two; a scenario with measurement noise runs
    each controller N_SEEDS = 5 times: 2 + 2 * 4 runs on the bar, the row saying 5 seeds."""
    calls = []
    quiet = Scenario(name="q", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05)
    noisy = Scenario(name="n", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05,
                     noise_std=(0.0, 0.0, 1e-3, 0.0), noise_seed=3)
    cmp = compare({"a": _Costed(1.0, calls), "b": _Costed(1.0, calls)}, [quiet],
                  progress=False)
    assert len(calls) == 2 and len(cmp.rows) == 2
    assert all(r.duration == pytest.approx(0.05) and r.applicable for r in cmp.rows)
    ex = _Recorder()
    compare({"a": _Costed(1.0, calls)}, [quiet], progress=False, executor=ex)
    assert len(ex.seen) == 1 and len(calls) == 3
    bar, ex = _Bar(), _Recorder()
    cmp = compare({"a": _Costed(1.0, calls), "b": _Costed(1.0, calls)}, [noisy],
                  progress=bar, executor=ex)
    assert bar.n == 10 and len(calls) == 13
    # each controller on the scenario's own seed 3, then 4, 5, 6, 7
    handed = sorted((name, sc.noise_seed) for chunk in ex.seen for sc, name, _ in chunk)
    assert handed == [(c, k) for c in "ab" for k in (3, 4, 5, 6, 7)]
    assert [(r.seeds, r.controller) for r in cmp.rows] == [(5, "a"), (5, "b")]
    assert all(0 <= r.seed_successes <= 5 for r in cmp.rows)


def test_compare_shows_its_own_bar_only_when_asked():
    """progress=True draws a bar named "compare" counting runs out of 2 and clears it at the
    end; progress=False draws nothing."""
    import contextlib
    import io as _io

    sc = Scenario(name="q", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05)
    fac = {"a": lambda plant: ZeroForce(), "b": lambda plant: ZeroForce()}
    for progress in (True, False):
        err = _io.StringIO()
        with contextlib.redirect_stderr(err):
            compare(fac, [sc], progress=progress)
        text = err.getvalue()
        if progress:
            assert "compare:" in text and "0/2 " in text and "run/s" in text
            assert "\n" not in text and text.endswith("\r")   # closed and cleared, not kept
        else:
            assert text == ""
    err = _io.StringIO()
    with contextlib.redirect_stderr(err):
        compare(fac, [sc])                          # a bar by default
    assert "compare:" in err.getvalue()


class _LostWorker(ThreadPoolExecutor):
    """An executor whose every worker is lost (its futures fail as a broken pool's do)."""

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        fut = Future()
        fut.set_exception(BrokenProcessPool("gone"))
        return fut


def test_a_run_whose_worker_is_lost_is_a_failed_row_saying_so():
    sc = Scenario(name="q", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05)
    with _LostWorker(max_workers=1) as ex:
        cmp = compare({"a": lambda plant: ZeroForce(), "b": lambda plant: ZeroForce()}, [sc],
                      progress=False, executor=ex)
    assert [(r.scenario, r.controller, r.success, r.reason) for r in cmp.rows] == [
        ("q", c, False, "run failed: the worker was lost (BrokenProcessPool)") for c in "ab"]
    assert cmp.trajectories == {("q", "a"): None, ("q", "b"): None}


def test_four_pairs_without_an_executor_run_in_worker_processes_on_two_cores():
    """PARALLEL_MIN_PAIRS = 4: three pairs run here, four in worker processes where there
    are two cores or more (the factory's calls are then made in the workers, not seen
    here); the caller's bar counts each run either way."""
    import os

    from analysis.experiments.compare import PARALLEL_MIN_PAIRS

    assert PARALLEL_MIN_PAIRS == 4
    sc = Scenario(name="q", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.05)
    calls, bar = [], _Bar()
    compare({n: _Costed(1.0, calls) for n in "abc"}, [sc], progress=bar)
    assert len(calls) == 3 and bar.n == 3
    calls, bar = [], _Bar()
    cmp = compare({n: _Costed(1.0, calls) for n in "abcd"}, [sc], progress=bar)
    assert len(calls) == (4 if (os.cpu_count() or 1) < 2 else 0) and bar.n == 4
    assert [(r.scenario, r.controller) for r in cmp.rows] == [("q", n) for n in "abcd"]
    assert all(r.duration == pytest.approx(0.05) and r.applicable for r in cmp.rows)
    # a system that cannot say how many cores it has is taken to have one
    from unittest import mock

    calls = []
    with mock.patch("os.cpu_count", return_value=None):
        compare({n: _Costed(1.0, calls) for n in "abcd"}, [sc], progress=False)
    assert len(calls) == 4


def test_what_a_controller_is_fed_in_words():
    """The measured outputs it reads, in the sensor's order, named "full state" when they
    are all the plant's states; the sensor's name when it lacks states, "(noisy)" when the
    measurement is not the exact state (a noisy sensor, measurement noise, a delay)."""
    from types import SimpleNamespace

    from analysis.experiments.compare import _measures

    states = ("x", "x_dot", "theta", "theta_dot")
    quiet = Scenario(name="q", t_final=1.0)
    noisy = Scenario(name="n", t_final=1.0, noise_std=(0.0, 0.0, 1e-3, 0.0))
    late = Scenario(name="d", t_final=1.0, delay=0.01)
    assert _measures(states, quiet, states, None) == "full state"
    assert _measures(("theta", "x"), quiet, states, None) == "theta, x"
    assert _measures(states, noisy, states, None) == "full state (noisy)"
    assert _measures(states, late, states, None) == "full state (noisy)"
    enc = SimpleNamespace(outputs=("x", "theta"), full_state=False, exact=True, name="enc")
    assert _measures(states, quiet, states, enc) == "x, theta (enc)"
    assert _measures(("theta", "theta_dot"), quiet, states, enc) == "theta (enc)"
    full = SimpleNamespace(outputs=states, full_state=True, exact=True, name="all")
    assert _measures(states, quiet, states, full) == "full state"
    assert _measures(("theta",), quiet, states, full) == "theta"
    rough = SimpleNamespace(outputs=states, full_state=True, exact=False, name="rough")
    assert _measures(states, quiet, states, rough) == "full state (noisy)"
    assert _measures(states, noisy, states, full) == "full state (noisy)"


class _Timed(ZeroForce):
    """A zero-force law at a sample time, reading what it is told, reporting a solve time
    (or failing on its first call)."""

    def __init__(self, dt=0.02, reads=None, fail=False):
        self.dt, self.fail = dt, fail
        if reads is not None:
            self.reads = reads
        self.last_info = {"solve_time": 1.5e-3}

    def __call__(self, t, s):
        if self.fail:
            raise RuntimeError("the law broke\nsecond line")
        return 0.0


def _timed_design(plant, dt=0.02, reads=None, fail=False):
    return _Timed(dt, reads, fail)


def test_run_pair_by_hand_rates_refusals_and_failures():
    """Each of run_pair's outcomes, its row written out: a factory with its own sample time
    (20 ms) is built at it on a 10 ms scenario; a refusal on a mechanism is N/A "not
    applicable to <plant>"; a TypeError of a cart-pole design is a failed design; a
    controller that reads an unknown state is N/A; one whose law raises is a failed run."""
    sc = Scenario(name="r", s0=(0.0, 0.0, 0.01, 0.0), t_final=0.1, controller_dt=0.01)
    row, traj = run_pair(sc, "own", Factory(_timed_design, sample_time=0.02))
    assert traj is not None and row.applicable and row.controller_dt == 0.02
    assert (row.estimator, row.measures, row.solve_time_max) == ("", "full state", 1.5e-3)
    row, _ = run_pair(sc, "asked", Factory(_timed_design))
    assert row.controller_dt == 0.01 and row.applicable
    noisy = replace(sc, noise_std=(0.0, 0.0, 1e-3, 0.0), noise_seed=1)
    assert run_pair(noisy, "asked", Factory(_timed_design))[0].measures == "full state (noisy)"
    plain = replace(sc, controller_dt=None)
    row, _ = run_pair(plain, "free", lambda plant: _Timed(None))   # takes no dt: not given one
    assert math.isnan(row.controller_dt) and row.applicable and row.duration == 0.1

    class Odd:
        sample_time = True                          # not a sample time: the scenario's rate

        def __call__(self, plant, dt=0.02):
            return _Timed(dt)

    assert run_pair(sc, "odd", Odd())[0].controller_dt == 0.01
    # on the Furuta pendulum a law reads the arm's angle by its name
    fur = Scenario(name="f", mechanism="furuta", s0=[0.0, 0.0, 0.1, 0.0], t_final=0.1)
    row, _ = run_pair(fur, "arm", lambda plant: _Timed(None, reads=("phi",)))
    assert row.applicable and row.measures == "phi"

    def refuse(plant, dt=None):
        raise ValueError("no design for this plant. Try another")

    def wrong(plant, dt=None):
        raise TypeError("takes a CartPole only\nmore")

    fur = Scenario(name="f", mechanism="furuta", s0=[0.0, 0.0, 0.1, 0.0], t_final=0.1)
    for fac, why in ((refuse, "no design for this plant"), (wrong, "takes a CartPole only")):
        row, traj = run_pair(fur, "X", fac)
        assert traj is None and (row.scenario, row.controller, row.success, row.reason,
                                 row.applicable) == (
            "f", "X", False, f"N/A: not applicable to furuta: {why}", False)
    row, _ = run_pair(sc, "B", _broken_factory)
    assert row.success is False and row.reason == "design failed: RuntimeError: a bug in the factory"
    row, traj = run_pair(sc, "X", wrong)
    assert traj is None and (row.scenario, row.controller, row.success, row.reason,
                             row.applicable) == (
        "r", "X", False, "design failed: TypeError: takes a CartPole only", True)
    assert row.success is False
    row, traj = run_pair(sc, "Y", lambda plant, dt=None: _Timed(dt, reads=("x", "phi")))
    assert traj is None and (row.scenario, row.controller, row.applicable, row.controller_dt,
                             row.reason) == (
        "r", "Y", False, 0.01, "N/A: controller.reads: unknown state name 'phi'; the names "
                               "are x, x_dot, theta, theta_dot")
    row, traj = run_pair(sc, "Z", lambda plant, dt=None: _Timed(dt, fail=True))
    assert traj is None and (row.scenario, row.controller, row.success, row.reason,
                             row.controller_dt, row.estimator, row.applicable) == (
        "r", "Z", False, "run failed: RuntimeError: the law broke", 0.01, "", True)
    assert row.success is False


class _Offers:
    """A full-state factory (its controller reads every state) that names an estimator."""

    def __init__(self, estimator):
        self.estimator = estimator

    def __call__(self, plant, dt=None):
        return _Timed(dt)


def test_run_pair_puts_the_named_estimator_in_front_on_encoders():
    """On encoders (x and theta measured) a full-state law runs behind the estimator its
    factory names; one that names none, or a name that is not a string, is N/A saying so;
    one that names an estimator there is none of is N/A saying which."""
    enc = Scenario(name="enc", s0=(0.0, 0.0, 0.1, 0.0), t_final=0.1, sensor="encoders",
                   controller_dt=0.01)
    row, traj = run_pair(enc, "K", Factory(LQR, estimator="KF"))
    assert traj is not None and (row.controller, row.estimator, row.label, row.measures,
                                 row.controller_dt, row.applicable) == (
        "K", "KF", "K + KF", "x, theta (encoders)", 0.01, True)
    assert traj.meta.get("sensor") == "encoders"
    none = ("N/A: reads x_dot, theta_dot, which the sensor 'encoders' does not measure, and "
            "has no estimator (put one in front: controllers.Observed)")
    for kind in ("", 1, None):
        row, traj = run_pair(enc, "mine", _Offers(kind))
        assert traj is None and (row.scenario, row.controller, row.reason, row.controller_dt,
                                 row.applicable) == ("enc", "mine", none, 0.01, False)
    row, traj = run_pair(enc, "odd", _Offers("XYZ"))
    assert traj is None and not row.applicable and row.estimator == "XYZ"
    assert (row.scenario, row.controller, row.controller_dt) == ("enc", "odd", 0.01)
    assert row.reason == ("N/A: no XYZ for this plant and sensor: estimator must be one of "
                          "KF, EKF, got 'XYZ'")
