"""The page "measured run on the rig" (reports.pages.measured): a rig run's log beside the
simulation of the identified plant with the same controller.

The log here is made as the rig runner makes one: LQG at 100 Hz from the encoders on the
plant, sampled at the controller's period and quantised by the encoders, written with the
rig's lateness and solve-time columns.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis import simulate
from analysis.identification.logfile import write_log
from analysis.rig.runner import rig_controller
from plant import CTMS, ENCODERS, CartPole

DT = 0.01


def _log(path, rig=CTMS, design=CTMS, t_final=3.0):
    """A log of LQG designed on ``design`` running the rig ``rig``."""
    ctrl = rig_controller("LQG", CartPole(design), ENCODERS, DT)
    tr = simulate(CartPole(rig), ctrl, [0.0, 0.0, 0.08, 0.0], t_final, dt=1e-3, integrator="rk4",
                  sensor=ENCODERS, seed=1)
    k = np.arange(0, len(tr.u), int(round(DT / 1e-3)))
    rng = np.random.default_rng(0)
    y = np.array([ENCODERS.measure(tr.t[i], tr.s[i], rng) for i in k])
    log = {"t": tr.t[k], "x": y[:, 0], "theta": y[:, 2], "u": tr.u[k],
           "lateness": np.full(len(k), 2e-4), "solve_time": np.full(len(k), 5e-5)}
    write_log(path, log, extra=("lateness", "solve_time"))
    return path


def test_the_simulation_meets_a_rig_the_model_describes_and_not_one_it_does_not(tmp_path):
    """The controller designed on CTMS, run on CTMS and on a rig with a rod 1.5 times as
    long; the page simulates CTMS with that controller both times."""
    from reports.pages.measured import measured_run

    same = measured_run(_log(tmp_path / "a.csv"), CTMS, "LQG")
    longer = dataclasses.replace(CTMS, l=1.5 * CTMS.l)
    other = measured_run(_log(tmp_path / "b.csv", rig=longer), CTMS, "LQG")
    # the model of the rig: a millimetre and a milliradian (the start's velocities are
    # fitted to quantised samples, the estimator sees another realisation of the encoders)
    assert same.difference_rms["theta"] < 1.5e-3 and same.difference_rms["x"] < 3e-3
    assert other.difference_rms["theta"] > 3 * same.difference_rms["theta"]
    assert other.difference_rms["x"] > 3 * same.difference_rms["x"]
    assert same.lateness_median == pytest.approx(2e-4) and same.solve_time_median == 5e-5


def test_the_page_draws_the_log_and_the_simulation_in_the_controller_s_colour(tmp_path):
    from matplotlib.colors import to_rgba

    from reports.figures.style import controller_style
    from reports.pages.measured import measured_run, measured_run_page

    run = measured_run(_log(tmp_path / "run.csv", t_final=1.0), CTMS, "LQG")
    fig = measured_run_page(run)
    axes = [ax for ax in fig.axes if ax.lines]
    assert len(axes) == 3
    want = to_rgba(controller_style("LQG")["color"])
    for ax in axes:
        measured, simulated = ax.lines[:2]
        assert to_rgba(simulated.get_color()) == want
        assert measured.get_label() == "measured"
    text = " ".join(t.get_text() for t in fig.texts)
    assert "Measured run on the rig" in text and "RMS difference" in text


def test_bad_logs_are_refused_naming_the_problem(tmp_path):
    from reports.pages.measured import measured_run

    t = np.arange(4) * DT
    with pytest.raises(ValueError, match="need at least 6 samples"):
        measured_run({"t": t, "x": t, "theta": t, "u": t}, CTMS, "LQG")
    t = np.array([0, 0.01, 0.02, 0.05, 0.06, 0.07, 0.08])
    with pytest.raises(ValueError, match="at one period"):
        measured_run({"t": t, "x": t, "theta": t, "u": t}, CTMS, "LQG")
    with pytest.raises(ValueError, match="needs the applied force, a column u"):
        measured_run({"t": t, "x": t, "theta": t, "voltage": t}, CTMS, "LQG")
    with pytest.raises(TypeError, match="params must be a PlantParams"):
        measured_run({"t": t, "x": t, "theta": t, "u": t}, "ctms", "LQG")


def test_cartpole_rig_check_writes_the_page_and_prints_the_differences(tmp_path, capsys):
    """The command line's 'rig check': the same numbers as measured_run, one PDF page; bad
    arguments are one-line refusals (exit 2) before any simulation."""
    import pypdf

    from reports.cli import main
    from reports.pages.measured import measured_run

    log = _log(tmp_path / "run.csv", t_final=1.0)
    plant_file = tmp_path / "rig.toml"
    CTMS.to_toml(plant_file)
    out = tmp_path / "m.pdf"
    assert main(["rig", "check", str(log), "--params", str(plant_file), "--controller", "LQG",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    want = measured_run(log, CTMS, "LQG").difference_rms
    assert f"x {1e3 * want['x']:.3g} mm" in printed and f"theta {want['theta']:.3g} rad" in printed
    pages = pypdf.PdfReader(out).pages
    assert len(pages) == 1 and "Measured run on the rig" in pages[0].extract_text()
    for bad in (["--out", str(tmp_path / "m.png")], ["--controller", "Nope"]):
        args = ["rig", "check", str(log), "--params", str(plant_file), "--controller", "LQG",
                "--out", str(tmp_path / "n.pdf")]
        for k in range(0, len(bad), 2):
            args[args.index(bad[k]) + 1] = bad[k + 1]
        assert main(args) == 2
    assert main(["rig", "check", str(tmp_path / "none.csv"), "--params", str(plant_file),
                 "--controller", "LQG"]) == 2
