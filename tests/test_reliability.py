"""Regression tests of the reliability issue, one group per numbered defect (9 is not here:
it belongs to the margin analysis)."""
from __future__ import annotations

import json
import math
import os
import re
import signal
import stat
import subprocess
import sys
import time
import tracemalloc
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import analysis.simulation.batch as batch_module
import analysis.tuning.objective as objective_module
from analysis import (BatchSettings, Trajectory, compute_metrics, simulate,
                      simulate_feedback_batch, simulate_pid_batch, tune_pid)
from analysis.simulation.harness import MAX_RECORD_BYTES, MAX_STEPS
from plant.storage import atomic_write_bytes
from controllers import LQR, PID, PIDSettings
from analysis import SearchSettings
from plant import PAPER, CartPole, PlantParams, linearize, pendulum_tf, Loop
from plant.validation import MAGNITUDE_LIMIT, check_bool, check_real, check_state
from reports.cli import main
from reports.figures.plots import response_figure, save_figure

PLANT = CartPole(PAPER)
S0 = [0.0, 0.0, 0.1, 0.0]
ROOT = Path(__file__).resolve().parents[1]


def names(exc_info, *names_):
    msg = str(exc_info.value)
    assert any(re.search(rf"(?<![A-Za-z_]){re.escape(n)}(?![A-Za-z_])", msg) for n in names_), msg
    return msg


# -- 1. huge integers ------------------------------------------------------------------------
@pytest.mark.parametrize("field", ["M", "m", "l", "J", "b", "mu", "g", "force_limit"])
def test_huge_integer_parameter_is_a_value_error(field):
    with pytest.raises(ValueError) as exc:
        PlantParams(**{field: 10 ** 400})
    names(exc, field)


def test_huge_integer_state_entry_is_a_value_error():
    with pytest.raises(ValueError) as exc:
        simulate(PLANT, PID(-200, -20, -100), [0, 0, 10 ** 400, 0], 0.01)
    names(exc, "s0")
    with pytest.raises(ValueError) as exc:
        simulate_pid_batch(PLANT, [-200, -20, 10 ** 400], S0, 0.01)
    names(exc, "gains")
    with pytest.raises(ValueError) as exc:
        PID(10 ** 400, 0, 0)
    names(exc, "kp")
    with pytest.raises(ValueError) as exc:
        check_real("x", Fraction(10 ** 400, 3))
    names(exc, "x")


def test_validators_refuse_bools_strings_complex_but_take_numpy_and_fractions():
    for bad in (True, np.bool_(False), "1.0", None, 1j):
        with pytest.raises(TypeError, match="x"):
            check_real("x", bad)
    assert check_real("x", np.float32(0.5)) == 0.5
    assert check_real("x", Fraction(1, 4)) == 0.25
    assert check_real("x", np.int64(3)) == 3.0
    for bad in (["0", 0, 0, 0], [True, 0, 0, 0], [1j, 0, 0, 0], "abcd", [[0, 0], [0]]):
        with pytest.raises(ValueError, match="s"):
            check_state("s", bad)
    np.testing.assert_array_equal(check_state("s", [Fraction(1, 2)] * 4), [0.5] * 4)


# -- 2. derived quantities -------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, named", [
    (dict(m=1e-200, l=1e-200, J=1.0), ("m", "l")),
    (dict(l=1e308), ("l",)),
    (dict(M=1e308, m=1e308), ("M", "m")),
    (dict(M=1e-20, m=1.0, l=1.0), ("M",)),           # det of the mass matrix rounds to 0
    (dict(M=5e-324), ("M",)),
    (dict(g=1e308, m=10.0), ("g",)),
])
def test_derived_quantities_are_validated(kwargs, named):
    with pytest.raises(ValueError) as exc:
        PlantParams(**kwargs)
    msg = names(exc, *named)
    assert any(w in msg for w in ("overflows", "must be", "determinant")), msg


@pytest.mark.parametrize("kwargs", [dict(M=1e-6, m=1.0), dict(m=1e-6, l=1e-3, J=1e-9),
                                    dict(M=1e6, m=1e6, l=100.0), dict(b=1e3, J=10.0)])
def test_extreme_but_valid_parameters_give_finite_models(kwargs):
    plant = CartPole(PlantParams(**kwargs))
    assert all(map(math.isfinite, plant.accelerations([0, 0.1, 0.2, 0.3], 1.0)))
    sys_ = linearize(plant)
    assert np.all(np.isfinite(sys_.A)) and np.all(np.isfinite(sys_.B))
    tf = pendulum_tf(plant)
    assert np.all(np.isfinite(tf.num[0][0])) and np.all(np.isfinite(tf.den[0][0]))


# -- 3. batch timing validated before the sample time ---------------------------------------
@pytest.mark.parametrize("dt, kind", [(0.0, ValueError), (math.nan, ValueError),
                                      ("0.001", TypeError), (-1e-3, ValueError),
                                      (None, TypeError)])
def test_batch_validates_dt_before_the_template(dt, kind):
    with pytest.raises(kind) as exc:
        simulate_pid_batch(PLANT, [-200, -20, -100], S0, 0.01, dt=dt, pid=PID(0, 0, 0))
    names(exc, "dt")
    with pytest.raises(kind) as exc:
        simulate_feedback_batch(PLANT, LQR(PLANT).K, S0, 0.01, dt=dt, controller_dt=0.01)
    names(exc, "dt")


def test_huge_controller_dt_is_a_value_error():
    with pytest.raises(ValueError, match="dt"):
        simulate_feedback_batch(PLANT, LQR(PLANT).K, S0, 0.01, dt=1e-3, controller_dt=1e308)


# -- 4. bounded step count and memory, interruptible batches ---------------------------------
@pytest.mark.parametrize("t_final, dt", [(1e12, 1e-3), (1.0, 5e-324), (1e300, 1e-3),
                                         (MAX_STEPS * 1e-3 * 1.01, 1e-3)])
def test_runs_beyond_the_step_limit_are_refused_before_work(t_final, dt):
    pid = PID(-200, -20, -100, dt=dt if dt >= 1e-300 else 1e-3)
    k = LQR(PLANT).K
    for run in (lambda: simulate(PLANT, pid, S0, t_final, dt),
                lambda: simulate_pid_batch(PLANT, [-200, -20, -100], S0, t_final, dt,
                                           settings=BatchSettings(record=False)),
                lambda: simulate_feedback_batch(PLANT, k, S0, t_final, dt,
                                                settings=BatchSettings(record=False))):
        with pytest.raises(ValueError) as exc:
            run()
        # refused by the timing check itself, which every entry point runs before it
        # allocates or steps (a structural check: a time bound would depend on the load)
        assert exc.traceback[-1].name == "check_timing"
        msg = names(exc, "t_final", "dt")
        assert str(MAX_STEPS) in msg


def test_recorded_memory_beyond_the_limit_is_refused():
    n = 64
    steps = MAX_RECORD_BYTES // (40 * n) + 1000
    with pytest.raises(ValueError) as exc:
        simulate_pid_batch(PLANT, np.tile([-200, -20, -100], (n, 1)), S0, steps * 1e-3,
                           settings=BatchSettings(record=True))
    assert "GiB" in names(exc, "record")


def test_generic_path_refuses_a_record_beyond_the_memory_limit():
    class ManyKeys:
        dt = None
        last_info = {f"k{i}": 0.0 for i in range(20)}

        def reset(self):
            raise AssertionError("work started before the memory check")

        def __call__(self, t, s):
            return 0.0

    with pytest.raises(ValueError) as exc:
        simulate(PLANT, ManyKeys(), S0, 9000.0)
    assert "GiB" in names(exc, "t_final", "dt") and "record_info=False" in str(exc.value)


def test_chunked_batch_equals_one_call(monkeypatch):
    gains = np.array([[-200, -20, -100], [-300, -60, -90], [-250, 0, -80], [-220, -5, -70],
                      [-210, -30, -110]], dtype=float)
    whole = simulate_pid_batch(PLANT, gains, S0, 0.5, settings=BatchSettings(record=True))
    monkeypatch.setattr(batch_module, "CHUNK_STEPS", 1000)     # two rows per call
    calls = []
    real_kernels = batch_module.kernels

    def counting_kernels(law):
        serial, parallel = real_kernels(law)

        def counting(*args):
            calls.append(args[0].shape[0])
            return serial(*args)

        return counting, parallel

    monkeypatch.setattr(batch_module, "kernels", counting_kernels)
    parts = simulate_pid_batch(PLANT, gains, S0, 0.5,
                               settings=BatchSettings(record=True, parallel=False))
    assert calls == [2, 2, 1]
    np.testing.assert_array_equal(parts.stats, whole.stats)
    np.testing.assert_array_equal(parts.s, whole.s)


@pytest.mark.slow
def test_ctrl_c_interrupts_a_long_batch_between_chunks(monkeypatch):
    """64 rollouts of the longest allowed run would take many seconds; Ctrl-C is seen
    after the current chunk (one rollout here).

    The interrupt comes from the process's own CPU-time clock (``ITIMER_PROF``), armed when
    the kernels are looked up just before the loop: 0.3 s of this process's CPU is well
    inside the first chunk's 10^7 steps on any machine, and the machine's load does not
    move it (a wall-clock timer would land before the loop on a busy machine)."""
    seen = []

    def raise_interrupt(signum, frame):
        seen.append((frame.f_code.co_name, dict(frame.f_locals)))
        raise KeyboardInterrupt

    real_kernels = batch_module.kernels

    def arming_kernels(*args, **kwargs):
        found = real_kernels(*args, **kwargs)
        signal.setitimer(signal.ITIMER_PROF, 0.3)
        return found

    simulate_pid_batch(PLANT, [-200, -20, -100], S0, 0.01,
                       settings=BatchSettings(record=False, parallel=False))
    monkeypatch.setattr(batch_module, "kernels", arming_kernels)
    old = signal.signal(signal.SIGPROF, raise_interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            simulate_pid_batch(PLANT, np.tile([-200, -20, -100], (64, 1)), S0, MAX_STEPS * 1e-3,
                               settings=BatchSettings(record=False, parallel=False))
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0)
        signal.signal(signal.SIGPROF, old)
    # seen between two chunks of the batch's loop, with rows left to run (not at its end)
    (where, local), = seen
    assert where == "rollout_law"
    assert local["b"] - local["a"] == 1 and local["b"] < 64


def test_cli_tune_with_a_huge_t_final_is_refused_at_once(capsys, monkeypatch):
    import reports.cli.tune as tune_command

    def no_work(*args, **kwargs):
        raise AssertionError("the tuning started before the refusal")

    for name in ("tune_pid", "response", "margins_ms"):
        monkeypatch.setattr(tune_command, name, no_work)
    assert main(["tune", "--t-final", "1e9", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(MAX_STEPS) in err and "t_final" in err


# -- 5. controllers called directly ----------------------------------------------------------
@pytest.mark.parametrize("s", [[0.0], {"a": 1.0}, [0, 0, math.nan, 0], "abcd", None,
                               [0, 0, 0.1], np.zeros((4, 1)), [0, 0, math.inf, 0]])
def test_pid_call_validates_s(s):
    pid = PID(-200, -20, -100)
    with pytest.raises(ValueError) as exc:
        pid(0.0, s)
    names(exc, "s", "s[2]")
    fresh = PID(-200, -20, -100)
    assert pid(0.0, np.array(S0)) == fresh(0.0, np.array(S0))    # memory untouched


def test_pid_update_and_saturate_refuse_nan():
    pid = PID(-200, -20, -100)
    with pytest.raises(ValueError, match="error"):
        pid.update(math.nan)
    with pytest.raises(ValueError, match="measurement"):
        PID(1, 0, 1, settings=PIDSettings(derivative_on="measurement")).update(0.1, math.nan)
    with pytest.raises(ValueError) as exc:
        PLANT.saturate(math.nan)
    names(exc, "u")
    assert pid.update(0.1) == PID(-200, -20, -100).update(0.1)


def test_pid_with_subnormal_dt_or_overflowing_command():
    with pytest.raises(ValueError) as exc:
        PID(-20, 0, -100, dt=5e-324)
    names(exc, "dt")
    pid = PID(-20, 0, -100, dt=1e-300)
    with pytest.raises(ValueError, match="error"):
        pid.update(1e10)
    assert pid.components == (0.0, 0.0, 0.0)


def test_lqr_call_validates_s():
    lqr = LQR(PLANT)
    for s in ([0, 0, math.nan, 0], [0.0, 0.0], "abcd", [math.inf, 0, 0, 0]):
        with pytest.raises(ValueError) as exc:
            lqr(0.0, s)
        names(exc, "s")


def test_harness_names_a_controller_or_disturbance_returning_no_number():
    class Silent:
        dt = None
        last_info = {}

        def reset(self):
            pass

        def __call__(self, t, s):
            return None

    with pytest.raises(TypeError, match="controller"):
        simulate(PLANT, Silent(), S0, 0.01)
    with pytest.raises(TypeError, match="disturbance"):
        simulate(PLANT, PID(0, 0, 0), S0, 0.01, loop=Loop(disturbance=lambda t: "1 N"))


# -- 6. Trajectory and metrics ---------------------------------------------------------------
def test_trajectory_refuses_nan_states_and_bad_dt_when_successful():
    t, u = np.arange(4) * 1e-3, np.zeros(3)
    s = np.zeros((4, 4))
    s[2, 2] = math.nan
    with pytest.raises(ValueError) as exc:
        Trajectory(t=t, s=s, u=u, completed=True)
    names(exc, "s")
    failed = Trajectory(t=t, s=s, u=u, completed=False, message="diverged")
    assert not failed.completed
    for dt, kind in (("0.001", TypeError), (math.nan, ValueError), (0.0, ValueError)):
        with pytest.raises(kind) as exc:
            Trajectory(t=t, s=np.zeros((4, 4)), u=u, dt=dt)
        names(exc, "dt")
    with pytest.raises(TypeError, match="completed"):
        Trajectory(t=t, s=np.zeros((4, 4)), u=u, completed="yes")


def test_batch_s0_beyond_the_magnitude_limit_is_refused():
    with pytest.raises(ValueError) as exc:
        simulate_pid_batch(PLANT, [-200, -20, -100], [0, 0, 1e308, 0], 0.01)
    names(exc, "s0")


def test_states_beyond_the_limit_count_as_diverged_in_both_paths():
    """A start just inside the bound overflows the squares' range within a step or two:
    both paths stop (status 1) and nothing claims success with an infinite metric."""
    s0 = [0.0, 0.0, 0.9 * MAGNITUDE_LIMIT, 1e149]
    plant = CartPole(PlantParams(force_limit=10.0))
    tr = simulate(plant, PID(-1, 0, 0), s0, 0.01)
    res = simulate_pid_batch(plant, [-1, 0, 0], s0, 0.01)
    assert not tr.completed and res.status[0] == 1 and "non-finite" in tr.message
    assert res.rmse[0] == math.inf and int(res.n_done[0]) == tr.n_steps
    ok = simulate_pid_batch(PLANT, [-200, -20, -100], [0, 0, 0.1, 0], 0.1)
    assert ok.completed[0] and math.isfinite(ok.rmse[0])


def test_compute_metrics_never_returns_nan_for_a_successful_run():
    tr = simulate(PLANT, PID(-200, -20, -100), S0, 0.2)
    m = compute_metrics(tr)
    assert m.success and all(math.isfinite(v) for k, v in m.as_dict().items()
                             if k not in ("settling_time", "success"))
    huge = Trajectory(t=[0.0, 1e300], s=[[0, 0, 0.1, 0], [0, 0, 1e150, 0]], u=[0.0],
                      dt=1e300)
    with pytest.raises(ValueError) as exc:
        compute_metrics(huge)
    names(exc, "traj")


# -- 7. tune_pid checks the template's sample time up front ----------------------------------
@pytest.mark.parametrize("method", ["differential_evolution", "BFGS", "Nelder-Mead"])
def test_tune_pid_checks_the_template_sample_time_before_rollouts(method, monkeypatch):
    def no_rollouts(*args, **kwargs):
        raise AssertionError("a rollout ran before the template was checked")

    monkeypatch.setattr(objective_module, "simulate_pid_batch", no_rollouts)   # the objective rolls out
    with pytest.raises(ValueError) as exc:
        tune_pid(PLANT, method=method, pid=PID(0, 0, 0), dt=0.01)
    names(exc, "dt")


def test_tune_pid_seed_range():
    with pytest.raises(ValueError) as exc:
        tune_pid(PLANT, seed=-1)
    names(exc, "seed")


# -- 8. flags ---------------------------------------------------------------------------------
def test_flags_accept_bools_only():
    with pytest.raises(TypeError, match="wrap"):
        PID(0, 0, 0, settings=PIDSettings(wrap="False"))
    with pytest.raises(TypeError, match="integral_action"):
        LQR(PLANT, integral_action="no")
    with pytest.raises(TypeError, match="record_info"):
        simulate(PLANT, PID(0, 0, 0), S0, 0.01, record_info="False")
    with pytest.raises(TypeError, match="record"):
        simulate_pid_batch(PLANT, [0, 0, 0], S0, 0.01, settings=BatchSettings(record="no"))
    with pytest.raises(TypeError, match="parallel"):
        simulate_pid_batch(PLANT, [0, 0, 0], S0, 0.01, settings=BatchSettings(parallel=1))
    with pytest.raises(TypeError, match="polish"):
        tune_pid(PLANT, search=SearchSettings(polish="no"))
    assert PID(0, 0, 0, settings=PIDSettings(wrap=np.bool_(False))).wrap is False
    assert check_bool("flag", np.bool_(True)) is True
    assert simulate_pid_batch(PLANT, [0, 0, 0], S0, 0.01,
                              settings=BatchSettings(record=np.bool_(False))).s is None


# -- 10. command line ------------------------------------------------------------------------
def _one_line_exit_2(capsys, argv):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.strip().count("\n") == 0, err
    return out, err


@pytest.mark.parametrize("argv", [
    ["margins", "--out", "{file}/sub"],
    ["tune", "--json", "{file}/r.json", "--t-final", "0.05"],
    ["tune", "--plot", "/proc/cartpole_test.png", "--t-final", "0.05"],
    ["simulate", "--npz", "{file}/x.npz", "--t-final", "0.05"],
    ["simulate", "--plot", "/proc/cartpole_test.png", "--t-final", "0.05"],
    ["reproduce", "--out", "{file}", "--t-final", "0.05", "--skip-tuning", "--quiet"],
])
def test_unwritable_output_is_refused_before_the_work(argv, tmp_path, capsys):
    a_file = tmp_path / "plain.txt"
    a_file.write_text("x")
    argv = [a.replace("{file}", str(a_file)) for a in argv]
    out, err = _one_line_exit_2(capsys, argv)
    assert out == "", "the work ran before the output path was checked"
    assert "error" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_read_only_folder_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        out, err = _one_line_exit_2(capsys, ["margins", "--out", str(ro / "figs")])
        assert out == "" and "--out" in err
    finally:
        ro.chmod(0o700)


def test_negative_numbers_in_exponent_form(capsys):
    assert main(["simulate", "--gains", "-3e2", "0", "-1e2", "--theta0", "-1e-1",
                 "--t-final", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "(-300.0, 0.0, -100.0)" in out and "-0.1000" in out


@pytest.mark.parametrize("argv, word", [
    (["simulate", "--t-final", "1e300"], str(MAX_STEPS)),
    (["margins", "--lqr-dt", "1e300"], "dt"),
    (["tune", "--seed", "-1", "--t-final", "0.05"], "seed"),
])
def test_cli_messages_name_the_problem(argv, word, capsys):
    _, err = _one_line_exit_2(capsys, argv)
    assert word in err, err


def test_cli_says_what_it_runs_when_t_final_is_not_whole_steps(capsys):
    assert main(["simulate", "--dt", "0.003", "--t-final", "1"]) == 0
    out = capsys.readouterr().out
    assert "334 steps" in out and "1.002 s" in out
    assert main(["simulate", "--dt", "0.002", "--t-final", "0.1"]) == 0
    assert "note:" not in capsys.readouterr().out


# -- 11. file modes, SIGTERM and start-up interrupts -----------------------------------------
@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield 0o644
    os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_written_files_get_the_umask_mode(tmp_path, umask022):
    tr = simulate(PLANT, PID(-200, -20, -100), S0, 0.05)
    fig = response_figure(tr)
    paths = [save_figure(fig, tmp_path / "f.png"), save_figure(fig, tmp_path / "f.pdf"),
             tr.to_npz(tmp_path / "t.npz"),
             atomic_write_bytes(tmp_path / "r.json", json.dumps({"a": 1}).encode())]
    assert [_mode(p) for p in paths] == [0o644] * 4
    existing = tmp_path / "old.png"
    existing.write_bytes(b"x")
    existing.chmod(0o600)
    save_figure(fig, existing)                       # replacing keeps the umask's mode
    assert _mode(existing) == 0o644
    os.umask(0o077)
    assert _mode(tr.to_npz(tmp_path / "private.npz")) == 0o600


def test_cli_files_get_the_umask_mode(tmp_path, umask022):
    assert main(["simulate", "--t-final", "0.05", "--plot", str(tmp_path / "a.png"),
                 "--npz", str(tmp_path / "a.npz")]) == 0
    assert main(["tune", "--t-final", "0.05", "--json", str(tmp_path / "t.json"),
                 "--quiet"]) == 0
    assert {p.name: _mode(p) for p in tmp_path.iterdir()} == \
        {"a.png": 0o644, "a.npz": 0o644, "t.json": 0o644}


def _cli(args, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "reports.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            preexec_fn=lambda: os.umask(0o022), **kw)


def _wait_for_handlers(p, timeout=60.0):
    """Wait until the command's main() has installed its SIGTERM handler (Linux: the caught
    mask in /proc); before that the interpreter itself is still starting, which no Python
    code can guard."""
    status = Path(f"/proc/{p.pid}/status")
    if not status.exists():
        time.sleep(0.5)
        return
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout and p.poll() is None:
        try:
            caught = next(int(line.split()[1], 16) for line in status.read_text().splitlines()
                          if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            return
        if caught & (1 << (signal.SIGTERM - 1)):
            return
        time.sleep(0.005)


STARTING_COMMAND = """
import sys, time
import reports.cli as cli

class SlowImport:
    # the first subcommand's import takes a minute (numba's, scipy's and matplotlib's first
    # imports are where a start-up spends its time): it says so, then the signal comes
    def find_spec(self, name, path=None, target=None):
        if name.startswith("reports.cli."):
            sys.meta_path.remove(self)
            print("importing", name, flush=True)
            time.sleep(60)
        return None

sys.meta_path.insert(0, SlowImport())
sys.argv = ["cartpole", "simulate", "--t-final", "0.05"]
sys.exit(cli.main())
"""


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_start_up_is_one_line(sig, code):
    """A signal while the command imports its modules, after main() installed its handlers:
    the import blocks until the signal (the command says when it is importing), so the signal
    always arrives during start-up, whatever the machine's load."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-c", STARTING_COMMAND], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    assert p.stdout.readline().decode().startswith("importing reports.cli.")
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == code, err.decode()
    lines = err.decode().strip().splitlines()
    # the parser is being built: the subcommand is not known yet
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert lines == [f"cartpole: {word}; no partial files were left"], lines


SWALLOWING_COMMAND = """
import ctypes, os, signal, sys, time
import reports.cli.simulate as command
import reports.cli as cli

def swallowing(args):
    def body():                       # numba's compiler calls Python like this (llvmlite)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)
    ctypes.CFUNCTYPE(None)(body)()    # the KeyboardInterrupt is swallowed by ctypes
    time.sleep(20)                    # the interrupt must still end the command
    print("slept through", flush=True)
    return 0

command._main = swallowing
sys.argv = ["cartpole", "simulate"]
sys.exit(cli.main())
"""


@pytest.mark.slow
def test_interrupt_swallowed_by_a_c_callback_still_ends_the_command():
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-c", SWALLOWING_COMMAND], capture_output=True,
                         text=True, env=env, timeout=60)
    # the interrupt ended the command during its 20 s sleep (a time bound would depend on
    # the load): nothing after the sleep ran
    assert "slept through" not in res.stdout
    assert res.returncode == 130, res.stderr
    assert res.stderr.strip().splitlines() == \
        ["cartpole simulate: interrupted; no partial files were left"], res.stderr


def _complete(path: Path) -> bool:
    data = path.read_bytes()
    if path.suffix == ".png":
        return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")
    if path.suffix == ".pdf":
        return data.startswith(b"%PDF") and data.rstrip().endswith(b"%%EOF")
    if path.suffix == ".npz":
        return Trajectory.from_npz(path).n_steps > 0
    return False


@pytest.mark.slow
def test_killing_report_and_figure_commands_leaves_no_partial_files(tmp_path):
    """12 runs of `reproduce --skip-tuning` and `simulate --plot --npz`, each sent SIGINT or
    SIGTERM at a random moment: only complete files, all with the umask's mode, no
    temporaries, and one line with exit 130/143 whenever the signal arrived in time."""
    rng = np.random.default_rng(20261215)
    counts = {"interrupted": 0, "completed": 0}
    for i in range(12):
        out = tmp_path / f"run{i}"
        out.mkdir()
        if i % 2 == 0:
            args = ["reproduce", "--skip-tuning", "--quiet", "--out", str(out)]
        else:
            args = ["simulate", "--plot", str(out / "F.png"), "--npz", str(out / "F.npz")]
        sig = (signal.SIGINT, signal.SIGTERM)[(i // 2) % 2]
        p = _cli(args)
        _wait_for_handlers(p)
        time.sleep(float(rng.uniform(0.0, 2.5)))
        p.send_signal(sig)
        _, err = p.communicate(timeout=120)
        lines = err.decode().strip().splitlines()
        files = sorted(out.iterdir())
        assert not [f.name for f in files if f.name.startswith(".")], (args, files)
        for f in files:
            assert _mode(f) == 0o644, (f, oct(_mode(f)))
            assert _complete(f), f"partial file {f.name} after {sig.name}"
        if p.returncode == 0:
            counts["completed"] += 1
            continue
        counts["interrupted"] += 1
        assert p.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], lines
        assert len(lines) == 1, lines
    print(f"kill test: {counts}")
    assert counts["interrupted"] >= 1


# -- 12. memory of the generic path -----------------------------------------------------------
def test_generic_path_keeps_info_in_preallocated_arrays():
    n = 30_000
    simulate(PLANT, PID(-200, -20, -100), S0, 0.01)           # warm up
    tracemalloc.start()
    try:
        tr = simulate(PLANT, PID(-200, -20, -100), S0, n * 1e-3)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert tr.n_steps == n and set(tr.info) >= {"p", "i", "d", "u_cmd"}
    # states 32 B, forces 24 B, five info keys 40 B per step, and the result's copies
    assert peak / n < 250, f"{peak / n:.0f} bytes per step"


def test_info_is_held_between_controller_samples():
    pid = PID(-200, -20, -100, dt=5e-3)
    tr = simulate(PLANT, pid, S0, 0.1)
    p = tr.info["p"]
    assert p.shape == (100,)
    np.testing.assert_array_equal(p.reshape(20, 5), np.repeat(p[::5, None], 5, axis=1))
    ref = PID(-200, -20, -100, dt=5e-3)
    ref(0.0, np.array(S0))
    assert p[0] == ref.last_info["p"]
