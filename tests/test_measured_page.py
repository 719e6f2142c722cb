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


@pytest.mark.slow
def test_cartpole_report_log_opens_the_appendix_with_the_measured_run(tmp_path, capsys):
    """``cartpole report --log``: the page is the appendix's first section (after the
    divider, by the outline), with measured_run's own RMS differences."""
    import pypdf

    from reports.cli import main
    from reports.pages.measured import measured_run
    from tests.test_report import _suite

    log = _log(tmp_path / "run.csv", t_final=1.0)
    plant_file = tmp_path / "rig.toml"
    CTMS.to_toml(plant_file)
    out = tmp_path / "r.pdf"
    assert main(["report", "--quick", "--scenarios", str(_suite(tmp_path)), "--controllers",
                 "PID", "LQR", "--params", str(plant_file), "--log", str(log),
                 "--log-controller", "LQG", "--out", str(out), "--quiet",
                 "--workers", "1"]) == 0
    capsys.readouterr()
    reader = pypdf.PdfReader(out)
    def flat(items):
        for d in items:
            yield from flat(d) if isinstance(d, list) else (d,)

    marks = {d.title: reader.get_destination_page_number(d) for d in flat(reader.outline)}
    assert "Measured run on the rig" in marks, list(marks)
    page = marks["Measured run on the rig"]
    later = [t for t, k in marks.items() if k > page]
    assert all(k < page for t, k in marks.items() if t in ("The answer", "Limitations"))
    assert later and "Design data" in later
    text = reader.pages[page].extract_text()
    want = measured_run(log, CTMS, "LQG").difference_rms
    assert "Measured run on the rig" in text and f"{want['theta']:.3g}" in text


@pytest.mark.parametrize("argv, words", [
    (["--log", "run.csv", "--log-controller", "LQG"], "--log needs --params FILE.toml"),
    (["--params", "rig.toml", "--log", "run.csv"], "--log needs --log-controller NAME"),
    (["--log-controller", "LQG"], "--log-controller names the controller of a --log run"),
    (["--params", "rig.toml", "--log", "none.csv", "--log-controller", "LQG"],
     "--log: no such file"),
    (["--plant", "furuta", "--log", "run.csv"], "--log is a page of the cart-pole report"),
])
def test_cartpole_report_log_refusals_come_before_the_work(tmp_path, capsys, monkeypatch,
                                                          argv, words):
    """Each is a one-line usage error (exit 2); the report is never built (its builders are
    replaced by ones that fail if called)."""
    import reports.pages.comparison as comparison
    import reports.pages.mechanism as mechanism
    from reports.cli import main

    def never(*args, **kwargs):
        raise AssertionError("the report was built")

    monkeypatch.setattr(comparison, "build_report", never)
    monkeypatch.setattr(mechanism, "build_mechanism_report", never)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "run.csv").write_text("t,x,theta,u\n")
    CTMS.to_toml(tmp_path / "rig.toml")
    assert main(["report", *argv, "--out", "r.pdf", "--quiet"]) == 2
    assert words in capsys.readouterr().err
