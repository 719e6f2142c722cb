"""A user's controllers in compare and the report: specs, the factory adapter, plugins of the
``cartpole.controllers`` entry-point group, every page that applies, and errors as rows."""
from __future__ import annotations

import math
import sys
import textwrap
from types import MappingProxyType

import numpy as np
import pytest

from analysis import simulate
from analysis.experiments import lineup
from analysis.experiments.compare import compare
from controllers.factories import Factory
from analysis.experiments.lineup import (controller_description, pid_factory, plugin_names,
                                         quick_names, resolve_controllers)
from analysis.experiments.plugins import (UserFactory, build_controller, load_spec,
                              parse_controller_option)
from analysis.scenarios.scenario import Scenario
from controllers import LQR, PID
from controllers.pid import PAPER_GAIN_SETS
from plant import PAPER, CartPole
from reports.cli import main

PLANT = CartPole(PAPER)
SC = Scenario(name="short", s0=(0.0, 0.0, 0.2, 0.0), t_final=1.5)
SC2 = Scenario(name="other", s0=(0.0, 0.0, -0.1, 0.0), t_final=1.0)
MINE_SOURCE = textwrap.dedent('''
    class Mine:
        dt = 0.01
        def reset(self): pass
        def __call__(self, t, s): return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]
''')


class Mine:
    """The controller of docs/controllers.md (the file written by :func:`mine_file` holds the same)."""

    dt = 0.01

    def reset(self):
        pass

    def __call__(self, t, s):
        return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]


def _rmse(traj):
    return math.sqrt(np.mean(traj.s[1:, 2] ** 2))


@pytest.fixture
def mine_file(tmp_path):
    path = tmp_path / "plg_mine_file.py"
    path.write_text(MINE_SOURCE)
    return path


# -- specs ------------------------------------------------------------------------------------
def test_a_spec_names_a_module_a_file_or_a_module_in_the_current_directory(
        mine_file, tmp_path, monkeypatch):
    import controllers.lqr

    assert load_spec("controllers.lqr:LQR") is controllers.lqr.LQR
    cls = load_spec(f"{mine_file}:Mine")
    assert cls.__name__ == "Mine" and cls.dt == 0.01
    (tmp_path / "plg_mine_cwd.py").write_text(MINE_SOURCE)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.chdir(tmp_path)
    assert load_spec("plg_mine_cwd:Mine")().dt == 0.01
    assert sys.path[-1] == str(tmp_path)         # appended: never shadows an installed one


@pytest.mark.parametrize("spec,message", [
    ("nocolon", "module:callable"), ("math:", "module:callable"), (":pi", "module:callable"),
    ("math:1x", "module:callable"), ("no_such_module_q:X", "no module named 'no_such_module_q'"),
    ("math:nope", "'math' has no 'nope'"), ("math:pi", "names a float, not a factory"),
    ("nowhere/mine.py:Mine", "no such file 'nowhere/mine.py'"),
])
def test_a_bad_spec_is_a_value_error_naming_it(spec, message):
    with pytest.raises(ValueError, match=message):
        load_spec(spec)


def test_the_controller_option():
    assert parse_controller_option("Mine=mine:Mine") == ("Mine", "mine:Mine")
    assert parse_controller_option(" Mine = a/b.py:Mine ") == ("Mine", "a/b.py:Mine")
    for bad in ("Mine", "=mine:Mine", "Mine=", "Mine=mine"):
        with pytest.raises(ValueError, match="NAME=module:callable|module:callable"):
            parse_controller_option(bad)


# -- the factory adapter ----------------------------------------------------------------------
def test_a_class_is_built_with_the_plant_or_with_nothing():
    np.testing.assert_array_equal(build_controller(LQR, PLANT).K, LQR(PLANT).K)
    fast = build_controller(LQR, PLANT, dt=0.02)
    assert fast.dt == 0.02
    np.testing.assert_array_equal(fast.K, LQR(PLANT, dt=0.02).K)
    mine = build_controller(Mine, PLANT, dt=0.05)       # takes no dt: keeps its own
    assert isinstance(mine, Mine) and mine.dt == 0.01


def test_a_factory_gets_dt_only_if_it_takes_it():
    seen = []

    def with_dt(plant, dt=None):
        seen.append((plant, dt))
        return PID(-200.0, -20.0, -100.0, dt=1e-3 if dt is None else dt)

    def without(plant):
        seen.append((plant, "none"))
        return PID(-200.0, -20.0, -100.0)

    assert build_controller(with_dt, PLANT, dt=0.01).dt == 0.01
    assert build_controller(without, PLANT, dt=0.01).dt == 1e-3       # PID's own default
    assert seen == [(PLANT, 0.01), (PLANT, "none")]
    with pytest.raises(TypeError, match="returned a str, not a Controller"):
        build_controller(lambda plant: "u", PLANT)


# -- one resolution rule ----------------------------------------------------------------------
def test_the_shapes_of_a_choice(mine_file):
    std = resolve_controllers(None, best_pid=False)
    default = lineup.default_names()          # the line-up less what runs only when named
    assert tuple(std)[:len(default) - 1] == tuple(n for n in default if n != "PID-best")
    assert tuple(resolve_controllers(None, quick=True))[:len(quick_names())] == quick_names()
    got = resolve_controllers(["LQR", f"Mine={mine_file}:Mine", "PID-RMSE"])
    assert list(got) == ["LQR", "Mine", "PID-RMSE"]
    assert got["LQR"] == Factory(LQR, estimator="KF") and got["PID-RMSE"] == pid_factory(
        PAPER_GAIN_SETS["RMSE"])
    assert isinstance(got["Mine"], UserFactory) and got["Mine"].spec == f"{mine_file}:Mine"
    got = resolve_controllers({"Mine": Mine, "base": "LQR", "f": lambda plant: Mine(),
                               "s": "controllers.lqr:LQR"})
    assert list(got) == ["Mine", "base", "f", "s"]
    assert got["base"] == Factory(LQR, estimator="KF")
    assert all(isinstance(got[k], UserFactory) for k in ("Mine", "f", "s"))
    assert controller_description("LQR", Factory(LQR)).startswith("LQR; reads the full state")
    assert controller_description("s", got["s"]) == \
        "a user's controller, controllers.lqr:LQR"


@pytest.mark.parametrize("choice,error,message", [
    ("LQR", TypeError, r"not a single string \('LQR': give \['LQR'\]\)"),
    (["LQR", "Bang"], ValueError, "unknown controller 'Bang'; available here: P, PD"),
    (["LQR", "LQR"], ValueError, "the name 'LQR' is given twice"),
    ({"x": 3.0}, ValueError, r"controllers\['x'\] must be a factory"),
    ([], ValueError, "at least one"),
    ([3], TypeError, "a sequence holds names"),
    (["Mine=no_such_module_q:Mine"], ValueError, "no module named 'no_such_module_q'"),
    (5, TypeError, "got int"),
])
def test_a_bad_choice_is_refused_before_any_work(choice, error, message):
    with pytest.raises(error, match=message):
        resolve_controllers(choice)
    with pytest.raises(error, match=message):
        compare(choice, [SC], progress=False)


# -- compare ----------------------------------------------------------------------------------
def test_a_file_spec_and_a_class_run_in_worker_processes(mine_file):
    """Four pairs: compare's worker processes (the spec is loaded again in each worker)."""
    res = compare({"file": f"{mine_file}:Mine", "class": Mine}, [SC, SC2], progress=False)
    for sc in (SC, SC2):
        ref = simulate(sc.plant(), Mine(), sc.s0, sc.t_final)
        for name in ("file", "class"):
            assert res.row(sc.name, name).rmse == pytest.approx(_rmse(ref), rel=1e-12)
            np.testing.assert_array_equal(res.trajectories[(sc.name, name)].s, ref.s)


def test_a_scenario_sample_time_reaches_a_factory_that_takes_it():
    slow = Scenario(name="slow", s0=(0.0, 0.0, 0.2, 0.0), t_final=1.0, controller_dt=0.02)
    res = compare({"LQR class": LQR, "Mine": Mine}, [slow], progress=False)
    row = res.row("slow", "LQR class")
    assert row.controller_dt == 0.02
    ref = simulate(slow.plant(), LQR(PLANT, dt=0.02), slow.s0, 1.0)
    assert row.rmse == pytest.approx(_rmse(ref), rel=1e-12)
    mine = res.row("slow", "Mine")
    assert not mine.success and not mine.applicable         # not at the scenario's rate: N/A
    assert mine.reason == ("N/A: runs at its own rate (100 Hz), not the scenario's "
                           "50 Hz")


class _Base:
    dt = None

    def reset(self):
        pass


class _NaN(_Base):
    def __call__(self, t, s):
        return math.nan


class _NaNLater(_Base):
    def __call__(self, t, s):
        return math.nan if t >= 0.5 else 0.0


class _Word(_Base):
    def __call__(self, t, s):
        return "push"


class _Raises(_Base):
    def __call__(self, t, s):
        raise RuntimeError("sensor cable unplugged\nsecond line")


def _raises_at_build(plant):
    raise KeyError("no such gain table")


BAD = {"raises at build": _raises_at_build, "raises when called": _Raises,
       "NaN": _NaN, "NaN later": _NaNLater, "a string": _Word,
       "not a controller": lambda plant: 3.0}
BAD_REASONS = {
    "raises at build": "design failed: KeyError: 'no such gain table'",
    "raises when called": "run failed: RuntimeError: sensor cable unplugged",
    "NaN": "stopped: the controller returned a non-finite force at t = 0 s",
    "NaN later": "stopped: the controller returned a non-finite force at t = 0.5 s",
    "a string": "run failed: TypeError: controller must return a real force (N), got 'push'",
    "not a controller": "design failed: TypeError: <lambda> returned a float, not a "
                        "Controller (dt, reset(), __call__(t, s))",
}


@pytest.mark.parametrize("serial", [True, False])
def test_each_error_of_a_users_controller_is_a_row_with_its_reason(serial):
    res = compare({**BAD, "LQR": "LQR"}, [SC], progress=False,
                  executor=_Serial() if serial else None)
    for name, reason in BAD_REASONS.items():
        row = res.row("short", name)
        assert not row.success and row.reason == reason, name
    assert res.row("short", "NaN").duration == 0.0
    assert res.row("short", "NaN later").duration == pytest.approx(0.5)
    lqr = simulate(PLANT, LQR(PLANT), SC.s0, SC.t_final)
    assert res.row("short", "LQR").rmse == pytest.approx(_rmse(lqr), rel=1e-12)


class _Serial:
    def map(self, fn, items):
        return map(fn, items)


# -- plugins ----------------------------------------------------------------------------------
PLUGIN_MODULE = MINE_SOURCE + textwrap.dedent('''
    from analysis.experiments.lineup import Entry
    from controllers.factories import Factory
    from controllers.lqr import LQR

    ENTRY = Entry("Demo-entry", "a demo entry: the LQR again", factory=Factory(LQR))
    NOT_CALLABLE = 3
''')


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "plgdemo_pkg.py").write_text(PLUGIN_MODULE)
    info = tmp_path / "plgdemo-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plgdemo\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(textwrap.dedent('''
        [cartpole.controllers]
        Demo = plgdemo_pkg:Mine
        Demo-broken = plgdemo_missing_module:Thing
        Demo-entry = plgdemo_pkg:ENTRY
        Demo-number = plgdemo_pkg:NOT_CALLABLE
        LQR = plgdemo_pkg:Mine

        [some.other.group]
        Other = plgdemo_pkg:Mine
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    return ("Demo", "Demo-broken", "Demo-entry", "Demo-number")


def test_plugins_join_the_line_up_by_name(plugins):
    assert tuple(n for n in plugin_names() if n.startswith("Demo")) == plugins
    assert "LQR" not in plugin_names() and "Other" not in plugin_names()
    every = resolve_controllers(None, best_pid=False)
    assert tuple(every)[-len(plugins):] == plugins
    assert every["LQR"] == Factory(LQR, estimator="KF")                       # the standard name wins
    quick = resolve_controllers(None, quick=True)
    assert "Demo" in quick and "Demo-entry" not in quick      # its Entry is not quick
    got = resolve_controllers(["Demo-entry"])
    assert controller_description("Demo-entry", got["Demo-entry"]) == \
        "a demo entry: the LQR again"


def test_a_wrapped_factory_keeps_its_estimator_rate_and_cost():
    """A plugin's Entry names a Factory, which the line-up wraps to keep the Entry's
    description: the comparison still reads the Factory's own fields through the wrapper
    (a plain factory function has none: the readers' defaults apply)."""
    import pickle

    from analysis.experiments.compare import run_cost
    from analysis.experiments.plugins import UserFactory

    inner = Factory(LQR, estimator="KF", sample_time=0.02, run_cost=7.0,
                    offers_linear_loop=False)
    wrapped = UserFactory(target=inner, description="an LQR behind a KF at 20 ms")
    assert (wrapped.estimator, wrapped.sample_time, wrapped.run_cost,
            wrapped.offers_linear_loop, wrapped.design) == ("KF", 0.02, 7.0, False, LQR)
    assert run_cost((SC, "x", wrapped)) == 7.0 * SC.t_final
    assert pickle.loads(pickle.dumps(wrapped)) == wrapped        # ships to a worker
    plain = UserFactory(target=Mine)
    assert getattr(plain, "estimator", None) is None and run_cost((SC, "x", plain)) == SC.t_final
    with pytest.raises(AttributeError):
        wrapped.anything_else


def test_plugins_run_in_compare_and_a_broken_one_is_a_row(plugins):
    res = compare(["Demo", "Demo-broken", "Demo-entry", "Demo-number", "LQR"], [SC],
                  progress=False)
    ref = simulate(SC.plant(), Mine(), SC.s0, SC.t_final)
    assert res.row("short", "Demo").rmse == pytest.approx(_rmse(ref), rel=1e-12)
    assert res.row("short", "Demo-entry").rmse == res.row("short", "LQR").rmse
    broken = res.row("short", "Demo-broken").reason
    assert broken.startswith("design failed: RuntimeError: plugin 'Demo-broken' could not be "
                             "loaded: ModuleNotFoundError: No module named "
                             "'plgdemo_missing_module'")
    assert "plgdemo_pkg:NOT_CALLABLE is a int, not a factory" in \
        res.row("short", "Demo-number").reason


# -- the report's pages -----------------------------------------------------------------------
class _LinearUser:
    """A user's LQR wrapper: offers the linear loop, not the compiled law."""

    def __init__(self, plant):
        self._lqr = LQR(plant)
        self.dt = None

    def reset(self):
        self._lqr.reset()

    def __call__(self, t, s):
        return self._lqr(t, s)

    def linear_loop(self, derivative_filter=None):
        return self._lqr.linear_loop(derivative_filter)


class _BrokenLoop(_LinearUser):
    def linear_loop(self, derivative_filter=None):
        raise RuntimeError("no loop today")


class _Solver(_Base):
    """Reports a solve time (s) and a solver status in last_info."""

    last_info = MappingProxyType({"solve_time": 0.004, "solver_status": 0.0})
    K = LQR(PLANT).K[0]

    def __call__(self, t, s):
        return float(-self.K @ np.asarray(s))


def test_the_margins_take_a_users_linear_loop():
    from analysis import margins
    from analysis.linear.stability import Margins
    from reports.pages.comparison import margins_of

    got = margins_of(PLANT, resolve_controllers(
        {"mine": _LinearUser, "broken": _BrokenLoop, "plain": Mine, **BAD}))
    assert [n for n, m in got.items() if isinstance(m, Margins)] == ["mine"]
    assert all(isinstance(m, str) and m for n, m in got.items() if n != "mine")
    want = margins(PLANT, LQR(PLANT))
    assert got["mine"].gain_margins == pytest.approx(want.gain_margins, rel=1e-12)
    assert got["mine"].phase_margin == pytest.approx(want.phase_margin, rel=1e-12)


def test_the_solve_time_page_takes_a_users_solve_time():
    from reports.pages.mpc import mpc_pages

    res = compare({"solver": _Solver, "plain": Mine}, [SC], progress=False)
    row = res.row("short", "solver")
    assert row.solve_time_median == row.solve_time_max == 0.004
    assert row.fallbacks == 0.0
    assert math.isnan(res.row("short", "plain").solve_time_median)
    main, appendix = mpc_pages(res)
    text = " ".join(t.get_text() for page in main + appendix for t in page.texts)
    assert "solver" in text and "plain" not in text


def test_robustness_takes_a_compiled_law_into_the_fused_study_and_others_generic():
    from analysis.robustness.sweeps import is_success
    from analysis.robustness.sampled import SamplingSettings, monte_carlo, rerun_sample
    from reports.pages.user import user_robustness

    rmse = PAPER_GAIN_SETS["RMSE"]
    std = monte_carlo({"PID-RMSE": pid_factory(rmse)}, PLANT, 12,
                      sampling=SamplingSettings(spread=0.2, seed=0), progress=False)
    users = resolve_controllers({"my PID": lambda plant: PID(*rmse), "Mine": Mine, **BAD})
    grid = np.linspace(-1.2, 1.2, 5), np.linspace(-3.0, 3.0, 5)
    mc, fused_roas, (g_mc, g_roas), notes = user_robustness(
        users, PLANT, std, *grid, 3, {"samples": 12, "spread": 0.2, "seed": 0})
    assert list(mc.results) == ["PID-RMSE", "my PID"]
    mine_pid = mc.results["my PID"]
    assert mine_pid.fused and mine_pid.n == 12
    np.testing.assert_array_equal(mine_pid.success, mc.results["PID-RMSE"].success)
    assert [r.name for r in fused_roas] == ["my PID"] and fused_roas[0].success.shape == (5, 5)
    # the generic path: 3 samples, a 3 x 3 region; each sample is the run simulate gives
    assert g_mc.n == 3 and set(g_mc.results) == {"Mine", "NaN", "NaN later"}
    assert not g_mc.results["Mine"].fused
    for i in range(3):
        tr = rerun_sample(lambda plant: Mine(), PLANT, i,
                          sampling=SamplingSettings(spread=0.2, seed=0))
        assert bool(g_mc.results["Mine"].success[i]) == bool(is_success(tr))
    assert not g_mc.results["NaN"].success.any()
    assert [r.name for r in g_roas] == ["Mine", "NaN", "NaN later"]
    assert g_roas[0].success.shape == (3, 3)
    said = " ".join(notes)
    for name in ("raises at build", "not a controller"):
        assert f"{name} is not in the robustness pages: its design failed" in said
    for name in ("raises when called", "a string"):
        assert f"{name} is not in the robustness pages: its study failed" in said


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from reports.pages.comparison import build_report

    out = tmp_path_factory.mktemp("plugins") / "r.pdf"
    res = build_report(out, scenarios=(SC,), quick=True, progress=False,
                       robustness_samples=3,
                       controllers={**BAD, "mine": _LinearUser, "solver": _Solver,
                                    "PID-RMSE": "PID-RMSE"})
    import pypdf

    return res, [" ".join(p.extract_text().split()) for p in pypdf.PdfReader(out).pages]


def test_the_report_is_written_with_every_error_as_a_row(report):
    res, texts = report
    for name, reason in BAD_REASONS.items():
        assert res.comparison.row("short", name).reason == reason
    titles = res.pages
    assert "Margins, |S|, |T| and internal stability" in titles
    assert any(t.startswith("MPC solve times") for t in titles)
    assert "Robustness: success over sampled plants and regions of attraction" in titles
    assert any(t.startswith("Robustness (generic path, 3 samples): regions of attraction")
               for t in titles)
    findings = " ".join(t for t, title in zip(texts, titles) if title.startswith("Findings"))
    assert "raises at build is not in the robustness pages: its design failed" in findings
    assert "mine: a user's controller, tests.test_plugins._LinearUser" in findings
    margins = " ".join(t for t, title in zip(texts, titles) if title.startswith("Margins"))
    # the user's linear loop is analysed; a controller without one is a row saying so
    assert "mine" in margins and "PID-RMSE" in margins
    assert "solver n/a" in margins


# -- the command line -------------------------------------------------------------------------
def test_cli_compare_takes_a_controller_spec(mine_file, capsys):
    rc = main(["compare", "--only", "paper", "--controllers", "LQR", "--controller",
               f"Mine={mine_file}:Mine", "--quiet", "--workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = [line for line in out.splitlines() if line.startswith("paper")]
    assert [line.split()[1] for line in lines] == ["LQR", "Mine"]
    ref = simulate(PLANT, Mine(), (0.0, 0.0, math.pi / 4, 0.0), 15.0)
    assert f"{_rmse(ref):.4f}" in lines[1]
    assert "of 2 runs succeed" in out


@pytest.mark.parametrize("argv,message", [
    (["compare", "--controller", "Mine"], "--controller 'Mine' must be NAME=module:callable"),
    (["compare", "--only", "paper", "--controller", "Mine=no_such_module_q:Mine"],
     "no module named 'no_such_module_q'"),
    (["report", "--robustness-samples", "-1"], "--robustness-samples must be >= 0"),
    (["report", "--quick", "--controller", "M=math:pi"], "names a float, not a factory"),
])
def test_cli_bad_controller_options_exit_2_with_one_line(argv, message, capsys, tmp_path):
    if argv[0] == "report":
        argv = argv + ["--out", str(tmp_path / "r.pdf"), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "r.pdf").exists()
