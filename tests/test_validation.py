"""One regression test per example of bad input: each is a one-line ValueError/TypeError
naming the argument, raised before any work (a library's own error kept as the cause); a
broken user module is a failed row; the command line exits 2 with one line."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import AttractionSettings, SearchSettings, simulate
from analysis.experiments.compare import compare
from analysis.identification.fit import MAX_ROWS, IdentificationSettings
from analysis.identification.grey_box import identify
from analysis.experiments.lineup import resolve_controllers
from analysis.identification.logfile import read_log
from analysis.scenarios.scenario import Scenario
from controllers import (MPC, EKFSettings, ExtendedKalmanFilter, KalmanFilter, MPCSettings,
                         PIDSettings, PolicyController)
from plant import ENCODERS, PAPER, CartPole, PlantParams, Sensor, Loop
from plant.validation import MAGNITUDE_LIMIT, check_name, check_number, check_options
from plant.model import check_plant
from reports.cli import main

PLANT = CartPole(PAPER)
S = [0.0, 0.0, 0.1, 0.0]
HUGE = 10 ** 400


class User:
    """A user's controller returning ``out``, with ``last_info`` ``info``."""

    dt = None

    def __init__(self, out=0.0, info=None):
        self.out, self.info = out, {} if info is None else info

    def reset(self):
        pass

    def __call__(self, t, s):
        return self.out

    @property
    def last_info(self):
        return self.info


def one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


# -- the layer itself -------------------------------------------------------------------------
def test_check_number_converts_numbers_and_refuses_the_rest():
    assert check_number("u", 1) == 1.0 and check_number("u", np.array([2.5])) == 2.5
    assert math.isnan(check_number("u", math.nan))        # the caller judges NaN
    for bad in (None, "1.0", True, np.bool_(False), [1.0], np.zeros(2)):
        with pytest.raises(TypeError, match="^u must"):
            check_number("u", bad)
    with pytest.raises(ValueError, match="too large for a float"):
        check_number("u", HUGE)


def test_check_plant_is_the_one_plant_check():
    assert check_plant(PLANT) is PLANT
    assert check_plant(PAPER, params=True).params == PAPER
    with pytest.raises(TypeError, match="^plant must be a CartPole, got PlantParams$"):
        check_plant(PAPER)
    with pytest.raises(TypeError, match="^model must be a CartPole or PlantParams, got str"):
        check_plant("paper", "model", params=True)


def test_check_name_and_check_options():
    assert check_name("name", "rig 2") == "rig 2"
    for bad in ("a\x7fb", "a\nb", "\x00", "\ud800"):
        with pytest.raises(ValueError, match="name must not contain control"):
            check_name("name", bad)
    assert check_options("o", {"a": [1, 2.0, "x", {"b": True}]}) == {"a": [1, 2.0, "x",
                                                                           {"b": True}]}
    with pytest.raises(ValueError, match=r"o\['a'\] must be an integer within 64 bits"):
        check_options("o", {"a": 2 ** 63})
    with pytest.raises(TypeError, match="option names must be strings"):
        check_options("o", {1: 2})


# -- numbers too large for a float ------------------------------------------------------------
def test_a_policy_action_or_observation_too_large_for_a_float():
    with pytest.raises(ValueError, match="^policy must return .*too large for a float"):
        PolicyController(lambda obs: HUGE)(0.0, S)
    with pytest.raises(ValueError, match="^s must be finite"):
        PolicyController(lambda obs: 1.0)(0.0, [0, 0, HUGE, 0])


@pytest.mark.parametrize("kwargs, match", [
    ({"controller": User(HUGE)}, "^controller must return a real force"),
    ({"controller": User(0.0), "disturbance": lambda t: HUGE},
     "^disturbance must return a real force"),
    ({"controller": User(0.0, {"solve_time": HUGE}), "compute_delay": "measured"},
     r"^controller.last_info\['solve_time'\] must be"),
    ({"controller": User(0.0, {"a": HUGE}), "record_info": True},
     r"^controller.last_info\['a'\] must be a real number"),
])
def test_an_output_too_large_for_a_float_in_the_loop(kwargs, match):
    kwargs = dict(kwargs)
    loop = Loop(**{k: kwargs.pop(k) for k in ("compute_delay", "disturbance") if k in kwargs})
    with pytest.raises(ValueError, match=match) as exc:
        simulate(PLANT, s0=S, t_final=0.01, loop=loop, **kwargs)
    assert "too large for a float" in one_line(exc)


def test_a_bool_or_a_string_is_not_a_force():
    for out in (True, "1.0"):
        with pytest.raises(TypeError, match="^controller must return a real force"):
            simulate(PLANT, User(out), S, 0.01)


def test_a_log_column_too_large_for_a_float():
    t = np.arange(100) * 0.01
    u = np.array([HUGE] * 100, dtype=object)
    with pytest.raises(ValueError, match="^column u: a value is too large for a float"):
        identify(t, np.zeros(100), np.zeros(100), u)


def test_mpc_substeps_and_animate_fps_have_bounds():
    from reports.animation import MIN_FPS, animate

    with pytest.raises(ValueError, match="^substeps must be an integer in 1..100, got an "
                                         "integer of 401 digits"):
        MPC(PLANT, settings=MPCSettings(substeps=HUGE))
    tr = simulate(PLANT, User(), S, 0.05)
    with pytest.raises(ValueError, match=f"^fps must be >= {MIN_FPS}"):
        animate(tr, "never-written.gif", fps=0.001)


# -- shapes and types -------------------------------------------------------------------------
def test_sensor_measure_checks_the_state_and_the_generator():
    with pytest.raises(ValueError, match=r"^s must have shape \(4,\), got shape \(2,\)"):
        ENCODERS.measure(0.0, [0.0, 0.1])
    noisy = Sensor(noise_std=1e-3)
    with pytest.raises(TypeError, match="^rng must be a numpy.random.Generator .* got int"):
        noisy.measure(0.0, np.array(S), 42)
    y = noisy.measure(0.0, np.array(S), np.random.default_rng(42))
    assert np.all(np.isfinite(y))


def test_a_last_info_that_is_not_a_mapping():
    with pytest.raises(TypeError, match="^controller.last_info must be a mapping"):
        simulate(PLANT, User(0.0, [1.0]), S, 0.01, record_info=True)


def test_animate_panel_size_must_be_a_pair():
    from reports.animation import animate

    tr = simulate(PLANT, User(), S, 0.05)
    with pytest.raises(TypeError, match=r"^panel_size must be a pair"):
        animate(tr, "never-written.gif", panel_size=(320,))


def test_a_policy_returning_none():
    with pytest.raises(TypeError, match="^policy must return a number .* got None"):
        PolicyController(lambda obs: None)(0.0, S)
    with pytest.raises(ValueError, match="^policy action must be a number"):
        PolicyController(lambda obs: [None])(0.0, S)


# -- options with bounds ----------------------------------------------------------------------
def test_mpc_horizon_has_a_bound():
    with pytest.raises(ValueError, match="^horizon must be an integer in 1..1000"):
        MPC(PLANT, horizon=HUGE)
    with pytest.raises(ValueError, match="horizon x substeps = 6000 model steps"):
        MPC(PLANT, horizon=1000, settings=MPCSettings(substeps=6))


def test_identify_refuses_a_log_beyond_its_row_bound_before_any_work():
    n = MAX_ROWS + 1
    t = np.arange(n) * 1e-3
    with pytest.raises(ValueError, match=f"^t: the log has {n} rows, more than identify fits"):
        identify(t, np.zeros(n), 0.1 * np.sin(t), np.zeros(n))


def test_identify_segment_has_a_bound(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("t,x,theta,u\n" + "".join(f"{i * 0.01},0,{0.1 * math.cos(i / 5)},0\n"
                                             for i in range(300)))
    assert main(["identify", str(log), "--out", str(tmp_path / "r.toml"),
                 "--segment", "1e300"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "segment must be <= 1000" in err


# -- errors of the libraries underneath -------------------------------------------------------
def test_casadi_errors_are_ours_with_the_cause_kept():
    with pytest.raises(ValueError, match="^solver_options: CasADi refused them .*bogus_key") \
            as exc:
        MPC(PLANT, horizon=3, settings=MPCSettings(solver_options={"bogus_key": 1}))
    assert isinstance(exc.value.__cause__, RuntimeError)
    with pytest.raises(ValueError, match="^qp_max_iter must be an integer in 1..100000"):
        MPC(PLANT, horizon=3, settings=MPCSettings(qp_max_iter=HUGE))


def test_a_degenerate_fit_is_a_value_error_with_the_cause(monkeypatch):
    import analysis.identification.fit as ident

    def degenerate(*args, **kwargs):
        return 1.0 / 0.0

    monkeypatch.setattr(ident, "_levenberg_marquardt", degenerate)
    t = np.arange(300) * 0.01
    with pytest.raises(ValueError, match="^fit: the fit of m reached a degenerate plant") \
            as exc:
        identify(t, 0.01 * np.sin(t), 0.1 * np.cos(3 * t), np.sin(t),
                 settings=IdentificationSettings(fit=("m",)))
    assert isinstance(exc.value.__cause__, ZeroDivisionError)


def test_a_deeply_nested_toml_file(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("M = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ValueError, match="nested too deep") as exc:
        PlantParams.from_toml(path)
    assert isinstance(exc.value.__cause__, RecursionError)


# -- non-finite results -----------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: KalmanFilter(PLANT, dt=0.01),
                                  lambda: ExtendedKalmanFilter(PLANT, dt=0.01)])
@pytest.mark.parametrize("bad", [math.nan, 1e308, -2 * MAGNITUDE_LIMIT])
def test_an_estimator_refuses_a_measurement_it_cannot_use(make, bad):
    """Refused before the estimate changes: the filter goes on as if never given it."""
    good = [[0.0, math.nan, 0.1, math.nan], [0.001, math.nan, 0.09, math.nan]]
    est, ref = make(), make()
    est.update(0.0, good[0])
    with pytest.raises(ValueError, match="^y: the measured output.* x must be finite and "
                                         "within") as exc:
        est.update(0.01, [bad, math.nan, 0.1, math.nan])
    one_line(exc)
    x = est.update(0.01, good[1])
    ref.update(0.0, good[0])
    assert np.array_equal(x, ref.update(0.01, good[1]))
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(list(est.last_info.values())))


def test_a_sensor_refuses_a_state_beyond_the_magnitude_limit():
    with pytest.raises(ValueError, match="^s entries must lie within"):
        Sensor(resolution=1e-3).measure(0.0, np.array([1e308, 0.0, 0.0, 0.0]))


# -- files ------------------------------------------------------------------------------------
def test_a_plant_name_with_a_control_character_is_refused_as_on_reading(tmp_path):
    with pytest.raises(ValueError, match="^name must not contain control characters"):
        PlantParams(name="rig\x7f")
    path = tmp_path / "escaped.toml"
    path.write_text('name = "rig\\u0001"\n')
    with pytest.raises(ValueError, match="name must not contain control characters"):
        PlantParams.from_toml(path)


def test_to_toml_creates_missing_folders_as_animate_does(tmp_path):
    out = PAPER.to_toml(tmp_path / "new" / "sub" / "p.toml")
    assert PlantParams.from_toml(out) == PAPER
    with pytest.raises(ValueError, match="is a folder"):
        PAPER.to_toml(tmp_path / "new")


def test_identify_out_into_new_folders(tmp_path, capsys):
    from analysis.identification.excitation import excitation_log
    from analysis.identification.logfile import write_log

    log = write_log(tmp_path / "log.csv", excitation_log(PAPER, t_final=2.0))
    out = tmp_path / "new" / "sub" / "r.toml"
    assert main(["identify", str(log), "--out", str(out), "--fit", "m"]) in (0, 1)
    assert PlantParams.from_toml(out).name == "r"


def test_a_log_with_a_duplicated_header_is_refused(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text("t,x,theta,u,t\n" + "".join(f"{i * 0.01},0,0.1,0,{i}\n" for i in range(50)))
    with pytest.raises(ValueError, match="the header names column 't' twice"):
        read_log(path)


# -- user modules -----------------------------------------------------------------------------
BROKEN = {"a syntax error": ("def f(:\n", "SyntaxError"),
          "an exception at import": ("raise RuntimeError('no rig')\n",
                                     "RuntimeError: no rig"),
          "sys.exit at import": ("import sys\nsys.exit(3)\n", "SystemExit(3)")}


@pytest.mark.parametrize("what", list(BROKEN))
def test_a_broken_user_module_is_a_failed_row_with_the_reason(what, tmp_path):
    source, reason = BROKEN[what]
    path = tmp_path / f"broken_{what.replace(' ', '_').replace('.', '_')}.py"
    path.write_text(source)
    spec = f"{path}:f"
    res = compare({"Mine": spec, "LQR": "LQR"}, [Scenario(name="short", s0=S, t_final=1.5)],
                  progress=False)
    row = res.row("short", "Mine")
    assert not row.success and reason in row.reason and "importing" in row.reason
    assert math.isfinite(res.row("short", "LQR").rmse)      # the rest of the run goes on
    assert reason in resolve_controllers([f"X={spec}"])["X"].reason


def test_a_user_module_calling_sys_exit_does_not_end_the_command(tmp_path, capsys):
    path = tmp_path / "exits.py"
    path.write_text("import sys\nsys.exit(3)\n")
    from analysis import SUITE_DIR

    rc = main(["compare", "--scenarios", str(SUITE_DIR / "01_paper.toml"), "--quiet",
               "--controllers", "LQR", "--controller", f"X={path}:f"])
    out = capsys.readouterr().out
    assert rc in (0, 1) and "SystemExit(3)" in out


def test_a_controller_dt_of_more_steps_than_a_rollout_can_take():
    """The fuzz suite drew it: the ratio reached the compiled kernel as an int too large."""
    from analysis import simulate_feedback_batch
    from controllers import LQR

    with pytest.raises(ValueError, match="^controller dt must be at most 10000000 plant steps"):
        simulate_feedback_batch(PLANT, np.asarray(LQR(PLANT).K), S, 0.02, controller_dt=1e300)


@pytest.mark.parametrize("argv, match", [
    (["--samples", "1000000000000"], "--samples must be in 1..1000000"),
    (["--roa", "--roa-grid", "100000000"], "--roa-grid must be in 2..1000"),
])
def test_robustness_sizes_have_bounds(argv, match, capsys):
    """Both ran until memory or patience ran out."""
    assert main(["robustness", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err


# -- settings objects: frozen, picklable, checked when made ------------------------------------
@pytest.mark.parametrize("make, name", [
    (lambda: MPCSettings(qp_max_iter=10 ** 400), "qp_max_iter"),
    (lambda: MPCSettings(solver="osqp"), "solver"),
    (lambda: MPCSettings(codegen="yes"), "codegen"),
    (lambda: MPCSettings(solver_options={1: 2}), "solver_options"),
    (lambda: MPCSettings(retry=0), "retry"),
    (lambda: PIDSettings(measured_index=4), "measured_index"),
    (lambda: PIDSettings(anti_windup="integrate-less"), "anti_windup"),
    (lambda: PIDSettings(tracking_gain=-1.0), "tracking_gain"),
    (lambda: EKFSettings(QD=1.0), "QD"),
    (lambda: EKFSettings(integrator="paper"), "integrator"),
    (lambda: SearchSettings(refine="always"), "refine"),
    (lambda: SearchSettings(popsize=0), "popsize"),
    (lambda: AttractionSettings(tolerance=0.0), "tolerance"),
    (lambda: AttractionSettings(track=-1.0), "track"),
])
def test_a_settings_object_refuses_a_bad_field_when_made(make, name):
    with pytest.raises((ValueError, TypeError), match=name):
        make()


def test_settings_objects_are_frozen_and_pickle():
    import dataclasses
    import pickle

    for obj in (MPCSettings(solver="rti", solver_options={"print_time": False}),
                PIDSettings(anti_windup="clamp"), EKFSettings(disturbance=True, QD=2.0),
                SearchSettings(options={"maxfev": 10}), AttractionSettings(t_final=5.0)):
        assert pickle.loads(pickle.dumps(obj)) == obj
        with pytest.raises(dataclasses.FrozenInstanceError):
            obj.__setattr__(dataclasses.fields(obj)[0].name, None)
    with pytest.raises(TypeError, match="settings"):
        MPC(PLANT, settings={"solver": "rti"})
