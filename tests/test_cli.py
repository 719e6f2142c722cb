"""The ``cartpole`` command line: exit codes, messages and the files it writes."""
import subprocess
import sys

import numpy as np
import pytest

from analysis.evaluation.trajectory import Trajectory
from reports.cli import build_parser, main


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("simulate", "reproduce"):
        assert name in out


def test_every_option_has_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.dest != "help":
                assert action.help, f"cartpole {name} {action.option_strings} has no help"


def _options():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return {name: {o for a in p._actions for o in a.option_strings}
            for name, p in sub.choices.items()}


def test_one_spelling_for_progress_and_parallelism():
    """--quiet wherever progress bars are shown, --workers wherever work runs in parallel,
    and none of the other spellings anywhere."""
    opts = _options()
    for name, flags in opts.items():
        assert not flags & {"--serial", "--no-progress", "--scheduler", "--render-workers"}, name
    assert {n for n, f in opts.items() if "--quiet" in f} == {
        "report", "compare", "reproduce", "tune", "robustness"}
    assert {n for n, f in opts.items() if "--workers" in f} == {"report", "compare",
                                                                 "robustness"}


@pytest.mark.parametrize("argv, allowed", [
    (["compare", "--workers", "0"], "1..1024"),
    (["compare", "--workers", "two"], "an integer"),
    (["compare", "--workers", "dask"], "an integer"),          # no Dask for compare
    (["robustness", "--workers", "2000"], "1..1024"),
    (["robustness", "--workers", "many"], "'dask' or a scheduler address"),
])
def test_bad_workers_are_one_line_exit_2(argv, allowed, capsys):
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--workers" in err and allowed in err, err


def test_report_writes_into_the_current_folder_by_default():
    parser = build_parser()
    args = parser.parse_args(["report"])
    assert str(args.out) == "comparison.pdf"       # relative: the folder it is run from


def test_bad_argument_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--gains", "1", "2", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--gains" in err


def test_library_value_error_is_exit_2_naming_parameter(capsys):
    assert main(["simulate", "--dt", "-0.001", "--t-final", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "dt" in err


def test_simulate_writes_npz_and_plot(tmp_path, capsys):
    npz, png = tmp_path / "run.npz", tmp_path / "run.png"
    rc = main(["simulate", "--gains", "-200", "-20", "-100", "--t-final", "0.5",
               "--npz", str(npz), "--plot", str(png)])
    assert rc == 0
    traj = Trajectory.from_npz(npz)
    assert traj.s.shape == (501, 4) and traj.completed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temp files
    assert "rmse" in capsys.readouterr().out


def test_simulate_reports_divergence_with_exit_1(capsys):
    rc = main(["simulate", "--gains", "200", "0", "0", "--t-final", "3",
               "--theta-limit", "1.5"])
    assert rc == 1
    assert "theta_limit" in capsys.readouterr().out


def test_reproduce_quick_run(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path), "--t-final", "0.2", "--skip-tuning",
               "--quiet"])
    assert rc == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {"fig2.png", "fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig7.png",
            "reproduction.pdf"} <= names
    assert (tmp_path / "reproduction.pdf").read_bytes()[:4] == b"%PDF"
    out = capsys.readouterr().out
    assert "fig5" in out and "RMSE" in out


def test_console_script_runs():
    """The installed entry point (what the README's command calls)."""
    res = subprocess.run([sys.executable, "-m", "reports.cli", "simulate", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "--integrator" in res.stdout


# -- cartpole simulate --controller ------------------------------------------------------------
@pytest.mark.parametrize("argv,label", [
    (["--controller", "lqr", "--t-final", "2"], "LQR"),
    (["--controller", "lqr", "--friction-compensation", "--t-final", "2"],
     "LQR + friction compensation"),
    (["--controller", "pid", "--friction-compensation", "--t-final", "2"],
     "+ friction compensation"),
    (["--controller", "mpc", "--t-final", "1", "--integrator", "rk4", "--x-max", "3",
      "--horizon", "10", "--mpc-dt", "0.05", "--solver", "sqp"],
     "MPC (sqp, N = 10 x 0.05 s, |x| <= 3 m"),
    (["--controller", "MPC-track", "--t-final", "0.5"], "MPC-track (rti, N = 20 x 0.05 s, "
                                                        "|x| <= 3 m, codegen"),
    (["--controller", "LQR-fc", "--t-final", "2"], "LQR-fc"),
    (["--controller", "swingup", "--theta0", "3.14159", "--t-final", "1"], "SwingUp"),
])
def test_simulate_runs_every_controller(argv, label, capsys, tmp_path):
    npz = tmp_path / "run.npz"
    assert main(["simulate", *argv, "--npz", str(npz)]) == 0
    out = capsys.readouterr().out
    assert label in out and "completed" in out
    traj = Trajectory.from_npz(npz)
    assert np.all(np.abs(traj.u) <= 500.0) and traj.completed


@pytest.mark.parametrize("argv,match", [
    (["--controller", "pid", "--x-max", "3"], "--x-max applies to the MPCs"),
    (["--controller", "lqr", "--codegen"], "--codegen applies"),
    (["--controller", "mpc", "--filter", "100"], "--filter applies to the PIDs"),
    (["--controller", "PID (paper RMSE)"], "--controller: unknown controller"),
    (["--controller", "mpc", "--horizon", "0"], "horizon"),
    (["--controller", "mpc", "--mpc-dt", "0.0015"], "dt"),
])
def test_simulate_controller_options_are_checked(argv, match, capsys):
    assert main(["simulate", *argv, "--t-final", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


# -- cartpole identify ----------------------------------------------------------------------
def _rig_csv(path, t_final=4.0):
    from analysis.identification.excitation import excitation_log
    from analysis.identification.logfile import write_log
    from plant import PAPER, PlantParams

    rig = PlantParams(M=6.0, m=4.0, l=0.9, b=1.0, mu=0.25, friction="paper",
                      force_limit=500.0, name="rig")
    return rig, write_log(path, excitation_log(rig, t_final=t_final, design=PAPER))


def test_identify_writes_a_plant_file_and_a_figure(tmp_path, capsys):
    from plant import PlantParams

    rig, log = _rig_csv(tmp_path / "log.csv")
    out, fig = tmp_path / "rig.toml", tmp_path / "fit.png"
    rc = main(["identify", str(log), "--out", str(out), "--plot", str(fig)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "95 % interval" in text and f"wrote {out}" in text and fig.stat().st_size > 10_000
    got = PlantParams.from_toml(out)
    assert got.name == "rig" and got.friction == "paper"
    for n in ("M", "m", "l"):
        assert abs(getattr(got, n) / getattr(rig, n) - 1) < 0.03, text
    assert abs(got.mu / rig.mu - 1) < 0.10, text
    rc = main(["identify", str(log), "--out", str(tmp_path / "l.toml"), "--fit", "l",
               "--known", str(out)])
    assert rc == 0 and "parameter" in capsys.readouterr().out


def test_identify_validates_on_a_held_out_log(tmp_path, capsys):
    """Fit on one run, validate on another of the same rig: the table shows the residual at
    the log's noise (ratio near 1) and a fit near 100 %, and the figure is written."""
    from analysis.identification.excitation import excitation_log
    from analysis.identification.logfile import write_log

    rig, log = _rig_csv(tmp_path / "a.csv")
    held = write_log(tmp_path / "b.csv", excitation_log(rig, t_final=3.0, seed=5))
    fig = tmp_path / "val.png"
    rc = main(["identify", str(log), "--out", str(tmp_path / "rig.toml"), "--validate",
               str(held), "--validate-plot", str(fig)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "validation on" in text and "fit %" in text and fig.stat().st_size > 10_000
    rows = {ln.split()[0]: ln.split() for ln in text.splitlines()
            if ln.split() and ln.split()[0] in ("x", "theta") and len(ln.split()) == 6}
    assert float(rows["x"][4]) < 1.5 and float(rows["x"][5]) > 99.0, text


def test_identify_reads_another_angle_convention(tmp_path, capsys):
    """A log whose rod hangs at 0 (the angle shifted by pi): identify says which convention
    it looks like; with --theta-offset pi it reads the log and says nothing."""
    import math

    from analysis.identification.excitation import excitation_log
    from analysis.identification.logfile import write_log
    from plant import PAPER, PlantParams

    rig = PlantParams(M=6.0, m=4.0, l=0.9, b=1.0, mu=0.25, friction="paper",
                      force_limit=500.0, name="rig")
    log = excitation_log(rig, t_final=2.0, design=PAPER)
    log["theta"] = log["theta"] + math.pi
    path = write_log(tmp_path / "hang0.csv", log)
    main(["identify", str(path), "--out", str(tmp_path / "a.toml"), "--fit", "l"])
    text = capsys.readouterr().out
    assert "warning: column theta: the log looks like a rod upright at +-pi" in text, text
    assert "--theta-offset pi --theta-sign 1" in text
    rc = main(["identify", str(path), "--out", str(tmp_path / "b.toml"), "--theta-offset",
               "pi"])
    text = capsys.readouterr().out
    assert rc == 0 and "looks like" not in text, text
    assert abs(PlantParams.from_toml(tmp_path / "b.toml").l / rig.l - 1) < 0.03, text


def test_identify_fits_two_logs_together(tmp_path, capsys):
    from analysis.identification.excitation import excitation_log
    from analysis.identification.logfile import write_log
    from plant import PlantParams

    rig, a = _rig_csv(tmp_path / "a.csv", t_final=2.0)
    b = write_log(tmp_path / "b.csv", excitation_log(rig, t_final=2.0, seed=4))
    out = tmp_path / "rig.toml"
    rc = main(["identify", str(a), str(b), "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "2 runs" in text and "4002 samples" in text, text
    got = PlantParams.from_toml(out)
    for n in ("M", "m", "l"):
        assert abs(getattr(got, n) / getattr(rig, n) - 1) < 0.03, text


@pytest.mark.parametrize("argv,match", [
    (["--out", "r.toml", "--validate-plot", "v.png"], "--validate-plot needs --validate"),
    (["--out", "r.toml", "--theta-offset", "half"], "--theta-offset must be a number"),
    (["--out", "r.toml", "--validate", "none.csv"], "--validate none.csv: no such file"),
    (["--out", "rig.json"], "--out must end in .toml"),
    (["--out", "r.toml", "--plot", "f.gif"], "--plot must end in"),
    (["--out", "r.toml", "--fit", "M", "M"], "--fit names a parameter twice"),
    (["--out", "/proc/r.toml"], "--out /proc/r.toml: cannot write"),
])
def test_identify_bad_arguments_are_one_line_exit_2(tmp_path, capsys, argv, match, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "log.csv").write_text("t,x,theta,u\n0,0,0,0\n")
    assert main(["identify", "log.csv", *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_identify_bad_log_names_the_column(tmp_path, capsys):
    bad = tmp_path / "log.csv"
    bad.write_text("time,x,theta,u\n0,0,0,0\n")
    assert main(["identify", str(bad), "--out", str(tmp_path / "r.toml")]) == 2
    err = capsys.readouterr().err
    assert "missing column 't'" in err and err.count("\n") == 1
    assert not (tmp_path / "r.toml").exists()
    assert main(["identify", str(tmp_path / "none.csv"), "--out", str(tmp_path / "r.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


# -- --params: a plant file everywhere a preset goes ---------------------------------------
@pytest.fixture
def rig_file(tmp_path):
    from dataclasses import replace

    from plant import PAPER

    rig = replace(PAPER, M=6.5, m=3.5, l=0.8, b=1.5, mu=0.22, name="rig")
    return rig, rig.to_toml(tmp_path / "rig.toml")


def test_params_file_is_the_plant_of_simulate_and_margins(rig_file, capsys):
    import math

    from analysis import compute_metrics, simulate
    from controllers import LQR
    from plant import CartPole

    rig, path = rig_file
    assert main(["simulate", "--controller", "lqr", "--params", str(path), "--t-final",
                 "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("plant rig,")
    plant = CartPole(rig)
    ref = compute_metrics(simulate(plant, LQR(plant), [0, 0, math.pi / 4, 0], 2.0))
    rmse = float(next(line.split()[1] for line in out.splitlines()
                      if line.strip().startswith("rmse ")))
    assert rmse == pytest.approx(ref.rmse, rel=1e-9)
    assert main(["margins", "--lqr", "--params", str(path)]) == 0
    assert "plant rig:" in capsys.readouterr().out
    assert main(["robustness", "--params", str(path), "--samples", "2", "--controllers", "lqr",
                 "--quiet"]) in (0, 1)
    assert capsys.readouterr().out.startswith("plant rig: 2 samples")


def test_params_and_preset_together_or_a_missing_file_are_exit_2(rig_file, capsys, tmp_path):
    _, path = rig_file
    assert main(["margins", "--lqr", "--params", str(path), "--preset", "ctms"]) == 2
    assert "--preset and --params" in capsys.readouterr().err
    for cmd in (["simulate"], ["compare", "--quiet"], ["report", "--quiet", "--out",
                                                       str(tmp_path / "r.pdf")]):
        assert main([*cmd, "--params", str(tmp_path / "none.toml")]) == 2
        err = capsys.readouterr().err
        assert "no such file" in err and err.count("\n") == 1
    assert not (tmp_path / "r.pdf").exists()


def test_compare_on_a_plant_file_designs_and_simulates_on_it(rig_file, capsys, tmp_path):
    import csv
    import math

    from analysis import compute_metrics, simulate
    from controllers import LQR
    from plant import CartPole

    rig, path = rig_file
    out = tmp_path / "c.csv"
    assert main(["compare", "--params", str(path), "--only", "paper", "CTMS",
                 "--controllers", "LQR", "--workers", "1", "--quiet", "--csv", str(out)]) == 0
    rows = {r["scenario"]: r for r in csv.DictReader(out.open())}
    plant = CartPole(rig)
    # the paper scenario runs its controllers at the comparison's 100 Hz: a discrete LQR
    ref = compute_metrics(simulate(plant, LQR(plant, dt=0.01), [0, 0, math.pi / 4, 0], 15.0))
    assert float(rows["paper"]["rmse"]) == pytest.approx(ref.rmse, rel=1e-9)
    assert float(rows["paper"]["max_abs_x"]) == pytest.approx(ref.max_cart_excursion, rel=1e-9)
    assert float(rows["CTMS"]["rmse"]) != pytest.approx(ref.rmse, rel=1e-3)   # own preset


def test_identify_reads_a_voltage_log_and_records_the_actuator(tmp_path, capsys):
    """A log with a voltage column: the actuator goes into the plant file, k_v and k_e are
    fitted (the cart's mass given in --known)."""
    from dataclasses import replace

    from analysis.identification.logfile import read_log, write_log
    from plant import PlantParams
    from tests.test_identify import MOTOR_RIG, _actuator_experiment

    t, x, th, v = _actuator_experiment(MOTOR_RIG, t_final=3.0)
    log = write_log(tmp_path / "volt.csv", {"t": t, "x": x, "theta": th, "voltage": v})
    assert log.read_text().splitlines()[0] == "t,x,theta,voltage"
    assert np.array_equal(read_log(log)["voltage"], v)
    known = replace(MOTOR_RIG, k_v=6.0, k_e=9.0).to_toml(tmp_path / "known.toml")
    out = tmp_path / "motor.toml"
    rc = main(["identify", str(log), "--out", str(out), "--known", str(known), "--fit",
               "m", "l", "k_v", "k_e"])
    text = capsys.readouterr().out
    assert rc == 0, text
    got = PlantParams.from_toml(out)
    assert got.actuator == "voltage"
    assert abs(got.k_v / 8.0 - 1) < 5e-3 and abs(got.k_e / 12.0 - 1) < 5e-3, text
    (tmp_path / "two.csv").write_text("t,x,theta,u,voltage\n0,0,0,0,0\n")
    assert main(["identify", str(tmp_path / "two.csv"), "--out", str(out)]) == 2
    assert "one actuator column" in capsys.readouterr().err


def test_identify_friction_best_prints_the_models_and_keeps_the_best(tmp_path, capsys):
    from plant import PlantParams

    rig, log = _rig_csv(tmp_path / "log.csv", t_final=2.0)
    out = tmp_path / "rig.toml"
    rc = main(["identify", str(log), "--out", str(out), "--friction", "best"])
    text = capsys.readouterr().out
    assert rc == 0 and "friction models compared" in text, text
    line = next(ln for ln in text.splitlines() if ln.startswith("paper "))
    assert line.rstrip().endswith("best"), text
    assert PlantParams.from_toml(out).friction == "paper"
