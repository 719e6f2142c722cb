"""The MPC's Monte Carlo: ``cartpole robustness --controllers MPC`` through the generic path.

The reference rows come from :func:`analysis.simulate` run sample by sample with a fresh MPC of
the standard line-up (its solver interpreted by CasADi), judged and measured here with numpy.
"""
from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest

from analysis import simulate
from analysis.experiments.lineup import standard_controllers
from plant.sampling import draw_sample
from analysis.robustness.sampled import SamplingSettings, monte_carlo
from analysis.robustness.sweeps import sweep_settings
from analysis.robustness.sweeps import SweepRows, run_rows, worker_controller
from analysis.evaluation.verdict import BALANCE_TOLERANCE, BALANCE_WINDOW
from plant import PAPER, CartPole
from analysis.robustness.study import with_codegen

PAPER_PLANT = CartPole(PAPER)
N = 4


def _lineup_mpc():
    return standard_controllers(PAPER_PLANT, names=["MPC"])["MPC"]


def _reference(n, t_final=None):
    """Per sample, from a fresh line-up MPC and ``simulate``: ``(success, status, rmse, max
    |x|, peak force, control energy)``; the verdict recomputed here (ran to the end, |theta|
    below the tolerance over the last second, |x| <= 5 m throughout)."""
    st = sweep_settings(None if t_final is None else {"t_final": t_final})
    rows = []
    for i in range(n):
        s = draw_sample(PAPER, 0, i, spread=0.2)
        tr = simulate(CartPole(s.params), _lineup_mpc()(PAPER_PLANT), st.s0, st.t_final, st.dt,
                      st.integrator, record_info=False)
        th = tr.s[1:, 2]
        k = int(round(BALANCE_WINDOW / st.dt))
        tail = np.abs((tr.s[-k:, 2] + math.pi) % (2 * math.pi) - math.pi).max()
        ok = tr.completed and tail < BALANCE_TOLERANCE and np.abs(tr.s[:, 0]).max() <= 5.0
        rows.append((ok, 0.0 if tr.completed else 1.0, math.sqrt(np.mean(th * th)),
                     np.abs(tr.s[:, 0]).max(), np.abs(tr.u).max(),
                     np.sum(tr.u * tr.u) * st.dt))
    return rows


@pytest.fixture(scope="module")
def reference():
    return _reference(N)


def _assert_rows(r, ref):
    assert r.finished.all()
    np.testing.assert_array_equal(r.success, [row[0] for row in ref])
    np.testing.assert_array_equal(r.status, [row[1] for row in ref])
    for j, m in enumerate(("rmse", "max_abs_x", "peak_force", "control_energy"), start=2):
        np.testing.assert_allclose(r.metrics[m], [row[j] for row in ref], rtol=1e-12,
                                   atol=0.0, err_msg=m)


def test_the_mpc_monte_carlo_gives_the_rows_of_simulate_sample_by_sample(reference):
    """Through worker processes, chunked, the solver compiled and re-used across samples."""
    fac = with_codegen(_lineup_mpc())
    mc = monte_carlo({"MPC": fac}, PAPER_PLANT, N, progress=False)
    r = mc.results["MPC"]
    assert not r.fused and r.workers >= 1
    _assert_rows(r, reference)
    assert r.wall_time > 0 and r.seconds_per_sample == pytest.approx(r.wall_time / N)


def test_cli_runs_the_mpc_and_prints_its_time_and_success_fraction(reference, capsys):
    from reports.cli import main

    assert main(["robustness", "--controllers", "MPC", "--samples", str(N),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert f"{N} samples" in text and "success = " in text
    line = next(s for s in text.splitlines() if s.startswith("MPC "))
    ok = sum(row[0] for row in reference)
    assert f"{100 * ok / N:.1f} %" in line and line.rstrip().endswith(f"{N}/{N}")
    timing = next(s for s in text.splitlines() if s.strip().startswith("MPC ")
                  and "samples in" in s)
    wall, per = re.search(r"in ([\d.]+) s \(([\d.]+) ms per sample", timing).groups()
    assert float(per) == pytest.approx(1e3 * float(wall) / N, rel=0.02, abs=0.1)
    assert "generic harness" in timing
    worst = text.split("worst samples")[1].split("wall time")[0]
    assert worst.splitlines()[1].strip().startswith("MPC ")
    assert len(re.findall(r"#\d+ (?:ok|failed): tail", worst)) == 3


def test_a_reused_mpc_gives_the_rows_of_fresh_ones():
    """One MPC object run over samples 0, 1, 0 (reset by the harness) repeats sample 0 to the
    bit; and chunks run one after the other in one process, the second re-using the first's
    design, give the rows of a fresh MPC per sample."""
    st = sweep_settings({"t_final": 3.0})
    mpc = _lineup_mpc()(PAPER_PLANT)
    plants = [CartPole(draw_sample(PAPER, 0, i, spread=0.2).params) for i in (0, 1, 0)]
    runs = [simulate(p, mpc, st.s0, st.t_final, st.dt, st.integrator) for p in plants]
    np.testing.assert_array_equal(runs[0].s, runs[2].s)
    np.testing.assert_array_equal(runs[0].u, runs[2].u)
    assert not np.array_equal(runs[0].s, runs[1].s)

    fac = _lineup_mpc()
    assert worker_controller(fac, PAPER) is worker_controller(fac, PAPER)
    params = tuple(draw_sample(PAPER, 0, i, spread=0.2).params for i in range(3))
    s0 = np.repeat(np.array(st.s0)[None, :], 3, axis=0)

    def chunk(a, b):
        return SweepRows(law=None, factory=fac, nominal=PAPER, settings=st, s0=s0[a:b],
                         params=params[a:b])

    rows = np.vstack([run_rows(chunk(0, 1)), run_rows(chunk(1, 3))])
    fresh = np.vstack([run_rows(SweepRows(law=None, factory=_FreshEveryTime(fac),
                                          nominal=PAPER, settings=st, s0=s0[i:i + 1],
                                          params=params[i:i + 1])) for i in range(3)])
    np.testing.assert_array_equal(rows, fresh)
    ref = _reference(3, t_final=3.0)
    np.testing.assert_array_equal(rows[:, 1], [r[0] for r in ref])
    np.testing.assert_allclose(rows[:, 2], [r[2] for r in ref], rtol=1e-12, atol=0.0)


class _FreshEveryTime:
    """A factory the cache cannot key (not picklable by the standard pickle): a new design
    at every call."""

    def __init__(self, fac):
        self.fac = fac
        self.hook = lambda: None                # lambdas do not pickle

    def __call__(self, plant, dt=None):
        return self.fac(plant)


def test_worst_samples_are_the_failed_ones_then_the_largest_tail_angle():
    from analysis.experiments.lineup import study_controllers

    f = study_controllers()
    mc = monte_carlo({"LQR": f["LQR"]}, PAPER_PLANT, 40, sampling=SamplingSettings(seed=1),
                     progress=False)
    r = mc.results["LQR"]
    tail = r.metrics["tail_max_abs_theta"]
    expect = sorted(range(40), key=lambda i: (bool(r.success[i]), -tail[i], i))[:5]
    assert r.worst(5) == tuple(expect)
    assert not r.success[list(r.worst(2))].any()            # the run has failures
    with pytest.raises(ValueError, match="metric"):
        r.worst(3, "bogus")
    with pytest.raises(ValueError, match="k"):
        r.worst(-1)


@pytest.mark.slow
def test_the_mpc_on_a_local_dask_cluster_gives_the_local_rows(reference, capsys):
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    from reports.cli import main

    argv = ["robustness", "--controllers", "mpc", "--samples", str(N), "--quiet"]
    assert main(argv + ["--workers", "dask"]) == 0
    dask = capsys.readouterr().out
    assert main(argv) == 0
    local = capsys.readouterr().out
    assert dask.split("\nwall time")[0] == local.split("\nwall time")[0]
    timing = dask.split("\nwall time")[1]
    workers = os.cpu_count() or 1           # the LocalCluster's worker processes
    assert f"{N} samples in" in timing
    assert f"generic harness on {workers} worker{'s' if workers > 1 else ''})" in timing
