"""The standard line-up: one entry per controller, read by compare, the report and robustness."""
import pytest

from analysis.experiments import lineup
from analysis.experiments.lineup import (LINEUP, Entry, pid_gain_sets, quick_names,
                                         robustness_names, standard_controllers, standard_names)
from controllers.factories import Factory
from controllers.lqr import LQR
from controllers.base import compiled_law_of
from controllers.pid import PAPER_GAIN_SETS
from plant import PAPER, CartPole

PLANT = CartPole(PAPER)


def test_the_names_come_from_the_entries_in_report_order():
    assert standard_names() == ("P", "PD", "PID", "PID-RMSE", "PID-MAE", "PID-best", "LQR",
                                "LQR-fc", "LQR-integral", "LQG", "LQG-fc", "MPC", "MPC-track",
                                "MPC @ 20 Hz", "MPC-EKF @ 50 Hz", "MPC-swingup", "SwingUp", "SwingUp-EKF")
    # the variants with their own rate (and the MPC's swing-up settings, only on the
    # swing-up) run only when named; SwingUp-EKF is the SwingUp's row on an encoder sensor
    assert lineup.default_names() == tuple(
        n for n in standard_names()
        if n not in ("LQR-integral", "MPC @ 20 Hz", "MPC-EKF @ 50 Hz", "MPC-swingup",
                     "SwingUp-EKF"))
    assert tuple(standard_controllers(PLANT, best_pid=False)) == tuple(
        n for n in lineup.default_names() if n != "PID-best")
    assert lineup.only_on(standard_names()) == {"MPC-swingup": ("swing-up",)}
    assert quick_names() == ("PID", "PID-RMSE", "LQR", "LQR-fc", "LQG", "MPC-track",
                             "SwingUp")
    assert robustness_names() == ("PID-RMSE", "PID-MAE", "LQR", "LQR-fc", "LQG", "LQG-fc")
    assert set(lineup.CONTROLLER_DESCRIPTIONS) == set(standard_names())


def test_the_report_and_compare_read_the_line_up():
    from reports.pages.comparison import QUICK, ROBUSTNESS

    assert QUICK["controllers"] == quick_names()
    assert ROBUSTNESS["controllers"] == robustness_names()


def test_robustness_entries_run_in_the_fused_kernel():
    std = standard_controllers(PLANT, names=robustness_names())
    for name, factory in std.items():
        assert compiled_law_of(factory(PLANT)) is not None, name


def test_pid_gain_sets_are_the_fixed_gain_entries_only():
    sets = pid_gain_sets(["P", "PID-RMSE", "LQR", "Mine"], PLANT)
    assert sets == {"P": tuple(PAPER_GAIN_SETS["P"]), "PID-RMSE": tuple(PAPER_GAIN_SETS["RMSE"])}


def test_unknown_names_and_the_tuned_entry():
    assert "PID-best" not in standard_controllers(PLANT, best_pid=False)
    with pytest.raises(ValueError, match="controllers"):
        standard_controllers(PLANT, names=["PID", "nope"])


def test_adding_a_controller_is_one_entry(monkeypatch):
    extra = Entry("LQR-slow", "an LQR designed for 50 ms", factory=Factory(LQR), quick=True)
    monkeypatch.setattr(lineup, "LINEUP", LINEUP + (extra,))
    assert standard_names()[-1] == "LQR-slow" and quick_names()[-1] == "LQR-slow"
    assert standard_controllers(PLANT, names=["LQR-slow"])["LQR-slow"] == Factory(LQR)


def test_the_estimating_entries_read_the_encoders():
    from controllers import LQG, OffsetFreeMPC, Observed

    std = standard_controllers(PLANT, names=["LQG", "LQG-fc", "MPC-EKF @ 50 Hz",
                                             "SwingUp-EKF"])
    lqg, fc = std["LQG"](PLANT), std["LQG-fc"](PLANT)
    assert isinstance(lqg, LQG) and lqg.reads == ("x", "theta") and lqg.dt == 0.01
    assert fc.friction_compensation and not lqg.friction_compensation
    assert std["LQG"](PLANT, dt=0.02).dt == 0.02
    mpc = std["MPC-EKF @ 50 Hz"](PLANT)
    assert isinstance(mpc, OffsetFreeMPC) and mpc.reads == ("x", "theta")
    assert mpc.controller.horizon * mpc.dt == pytest.approx(1.0)
    # a variant with its own rate keeps it whatever rate it is asked for, deadline included
    fixed = std["MPC-EKF @ 50 Hz"](PLANT, dt=0.01)
    assert fixed.dt == 0.02 and fixed.controller.horizon == 50
    assert fixed.controller.deadline == 0.02
    swing = std["SwingUp-EKF"](PLANT)
    assert isinstance(swing, Observed) and swing.reads == ("x", "theta")


def test_every_description_says_what_the_controller_reads_and_knows():
    """The legend states what each controller reads; the model-based ones name the friction
    they know; the MPC names LQR-fc as its fair baseline."""
    d = lineup.CONTROLLER_DESCRIPTIONS
    for name, text in d.items():
        assert "reads" in text or name in ("MPC-track", "MPC-swingup", "MPC @ 20 Hz"), name
    for name in ("P", "PD", "PID", "PID-RMSE", "PID-MAE", "PID-best"):
        assert "reads theta only" in d[name] and "no friction" in d[name]
    assert "does not know the dry friction" in d["LQR"]
    assert "knows the friction model" in d["LQR-fc"]
    assert "LQR-fc" in d["MPC"] and "dead zone" in d["MPC"]
    from controllers.mpc.controller import SWINGUP_OPTIONS

    opts = dict(SWINGUP_OPTIONS)
    assert (opts["horizon"], opts["dt"], opts["Q"], opts["R"], opts["x_max"],
            opts["settings"].retry) == (
        60, 0.05, (10.0, 1.0, 100.0, 1.0), 1e-3, 3.0, 300)     # the MPC docstring's settings


def test_the_line_up_mpcs_are_real_time_at_the_rate_they_are_built_for():
    """Deadline = sample time (the MPC's own ``dt``), prediction step = sample time, a 1 s
    window of at most MPC_MAX_HORIZON steps; the variants at their own rate."""
    std = standard_controllers(PLANT, names=["MPC", "MPC-track", "MPC @ 20 Hz", "MPC-swingup"])
    for dt, horizon in ((0.01, 50), (0.05, 20), (0.02, 50)):
        for name in ("MPC", "MPC-track"):
            mpc = std[name](PLANT, dt=dt)
            assert mpc.dt == dt and mpc.deadline == dt and mpc.horizon == horizon, (name, dt)
    assert std["MPC-track"](PLANT, dt=0.01).x_max == 3.0
    slow = std["MPC @ 20 Hz"](PLANT, dt=0.01)
    assert (slow.dt, slow.deadline, slow.horizon) == (0.05, 0.05, 20)
    swing = std["MPC-swingup"](PLANT, dt=0.01)       # its documented settings, no deadline
    assert (swing.dt, swing.horizon, swing.deadline) == (0.05, 60, None)


def test_every_entry_states_what_it_knows_and_the_setup_reads_the_rows():
    import dataclasses
    import math

    from analysis.experiments.compare import Comparison, Row

    by = {e.name: e for e in LINEUP}
    assert all(e.model in ("none", "linearised", "nonlinear") for e in LINEUP)
    assert [n for n, e in by.items() if e.model == "none"] == [
        "P", "PD", "PID", "PID-RMSE", "PID-MAE", "PID-best"]
    assert not by["LQR"].friction and by["LQR-fc"].friction and not by["LQR"].force_limit
    assert by["MPC"].friction and by["MPC"].force_limit and by["LQG"].estimator == "KF"
    rows = (Row("a", "LQR", True, "balanced", controller_dt=0.01, measures="full state"),
            Row("b", "LQR", True, "balanced", controller_dt=0.01, measures="full state"),
            Row("c", "LQR", True, "balanced", controller_dt=0.05, measures="full state"),
            Row("d", "LQR", False, "x", controller_dt=0.01, estimator="KF",
                measures="x, theta (encoders)"),
            Row("e", "LQR", False, "N/A: y", applicable=False),
            Row("a", "Mine", True, "balanced", measures="full state"))
    cmp = Comparison(scenarios=(), controllers=("LQR", "Mine"), rows=rows, trajectories={})
    lqr, mine = lineup.controller_setup(cmp)
    assert lqr.rate_hz == (100.0, 20.0) and lqr.rate == "100 Hz; 20 Hz on c"
    assert lqr.measures == "full state; x, theta on d"
    assert lqr.estimator == "none; KF on d"             # the N/A row "e" is left out
    assert (lqr.model, lqr.friction, lqr.force_limit) == ("linearised", False, False)
    assert mine.rate_hz == (math.inf,) and mine.rate == "every plant step"
    assert (mine.model, mine.friction) == ("unknown", None)
    assert dataclasses.is_dataclass(lqr)


# -- the one factory and the one list of names -----------------------------------------------
def test_every_line_up_factory_is_one_generic_picklable_factory():
    import pickle

    from controllers.factories import Factory

    std = standard_controllers(PLANT, best_pid=False, names=[
        n for n in standard_names() if n != "PID-best"])
    for name, factory in std.items():
        assert type(factory) is Factory, name
        assert pickle.loads(pickle.dumps(factory)) == factory, name
    with pytest.raises(TypeError, match="read-only"):
        std["LQR-fc"].options["friction_compensation"] = False


def test_the_generic_factory_builds_what_the_design_call_builds():
    """Gains and sample times against the controllers built by hand."""
    import numpy as np

    from controllers import LQG, LQR, PID, SwingUp

    std = standard_controllers(PLANT, best_pid=False, names=[
        "PID-RMSE", "LQR", "LQR-fc", "LQR-integral", "LQG", "SwingUp"])
    pid = std["PID-RMSE"](PLANT)
    assert (pid.kp, pid.ki, pid.kd, pid.dt) == (-308.08, -63.55, -94.96, 1e-3)
    assert std["PID-RMSE"](PLANT, dt=0.01).dt == 0.01
    for name, kw in (("LQR", {}), ("LQR-fc", {"friction_compensation": True}),
                     ("LQR-integral", {"integral_action": True})):
        for dt in (None, 0.01):
            got = std[name](PLANT) if dt is None else std[name](PLANT, dt=dt)
            want = LQR(PLANT, dt=dt, **kw)
            assert got.dt == dt
            np.testing.assert_array_equal(np.asarray(got.K), np.asarray(want.K))
    assert std["LQG"](PLANT).dt == 0.01 == LQG(PLANT).dt      # LQG's own 10 ms
    assert std["SwingUp"](PLANT, dt=0.01).dt == SwingUp(PLANT, dt=0.01).dt == 0.01
    assert isinstance(std["PID-RMSE"](PLANT), PID)


def test_names_match_in_any_case_and_unknown_ones_list_the_line_up():
    assert lineup.canonical_name("pid-rmse") == "PID-RMSE"
    assert lineup.canonical_name("mpc @ 20 hz") == "MPC @ 20 Hz"
    with pytest.raises(ValueError, match="PID-RMSE, PID-MAE"):
        lineup.canonical_name("PID (paper RMSE)")
    with pytest.raises(TypeError, match="string"):
        lineup.canonical_name(3)
    assert set(lineup.STUDY_NAMES) <= set(standard_names())
    assert tuple(lineup.study_controllers()) == lineup.STUDY_NAMES
