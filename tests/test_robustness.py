"""Robustness sweeps: Monte Carlo over sampled plants and regions of attraction."""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from analysis import margins, simulate
from analysis.robustness.sweeps import METRICS, is_success
from analysis.robustness.attraction import ROA, AttractionSettings, region_of_attraction
from analysis.experiments.lineup import study_controllers
from plant.sampling import draw_sample
from plant.sensors import noise_sensor
from analysis.robustness.sampled import (SamplingSettings, monte_carlo, rerun_sample,
                                         wilson_interval)
from controllers import LQR, PID
from plant import PAPER, CartPole

PAPER_PLANT = CartPole(PAPER)
FRICTIONLESS = CartPole(replace(PAPER, friction="none"))
SHORT = {"t_final": 2.0}          # generic-path rollouts in tests: short, the same code path


def _pid(gains, plant):
    """Factory ``plant -> PID`` (picklable through ``functools.partial``)."""
    return PID(*gains)


def _fused_pair():
    f = study_controllers()
    return {"PID (paper RMSE)": f["PID-RMSE"], "LQR": f["LQR"]}


def _assert_same_mc(a, b):
    assert list(a.results) == list(b.results)
    for name in a.results:
        ra, rb = a.results[name], b.results[name]
        np.testing.assert_array_equal(ra.success, rb.success)
        np.testing.assert_array_equal(ra.status, rb.status)
        for m in METRICS:
            np.testing.assert_array_equal(ra.metrics[m], rb.metrics[m])


# -- statistics ------------------------------------------------------------------------------
def test_wilson_interval_closed_form():
    # p = 0.5, n = 100: centre 0.5, half-width z sqrt(0.25/100 + z^2/40000) / (1 + z^2/100)
    z = 1.959963984540054
    half = z * math.sqrt(0.0025 + z * z / 40000) / (1 + z * z / 100)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.5 - half, rel=1e-12) and hi == pytest.approx(0.5 + half)
    lo, hi = wilson_interval(0, 30)
    assert lo == 0.0 and hi == pytest.approx(z * z / 30 / (1 + z * z / 30), rel=1e-12)
    assert wilson_interval(30, 30)[1] == 1.0


def test_samples_follow_the_stated_distributions():
    uni = np.array([[draw_sample(PAPER, 3, i, spread=0.2).factors[k] for k in ("M", "l")]
                    for i in range(400)])
    assert uni.min() >= 0.8 and uni.max() <= 1.2 and uni.min() < 0.82 and uni.max() > 1.18
    nor = [draw_sample(PAPER, 3, i, spread=0.8, distribution="normal") for i in range(400)]
    assert all(s.params.M > 0 and s.params.l > 0 and s.params.mu >= 0 for s in nor)
    f = np.array([s.factors["M"] for s in nor])
    assert 0.5 < np.std(f) < 0.8                 # truncation at 0 narrows the normal a little
    s = draw_sample(PAPER, 3, 7, spread=0.2, noise_std=0.01, delay=0.02)
    assert s.noise_std == pytest.approx(0.01 * s.factors["noise_std"])
    assert s.delay == pytest.approx(0.02 * s.factors["delay"])
    assert s.params.b == 0.0                     # a zero nominal stays zero


# -- Monte Carlo -----------------------------------------------------------------------------
def test_monte_carlo_is_reproducible_from_the_seed():
    a = monte_carlo(_fused_pair(), PAPER_PLANT, 24, sampling=SamplingSettings(seed=5),
                    progress=False)
    b = monte_carlo(_fused_pair(), PAPER_PLANT, 24, sampling=SamplingSettings(seed=5),
                    progress=False)
    c = monte_carlo(_fused_pair(), PAPER_PLANT, 24, sampling=SamplingSettings(seed=6),
                    progress=False)
    _assert_same_mc(a, b)
    assert not np.array_equal(a.factors(), c.factors())
    # each sample depends on (seed, index) alone: a longer run starts with the same plants
    longer = monte_carlo(_fused_pair(), PAPER_PLANT, 30, sampling=SamplingSettings(seed=5),
                         progress=False)
    np.testing.assert_array_equal(longer.factors()[:24], a.factors())
    np.testing.assert_array_equal(longer.results["LQR"].metrics["rmse"][:24],
                                  a.results["LQR"].metrics["rmse"])
    r = a.results["LQR"]
    assert r.fused and r.n == 24 and a.complete and a.message == ""
    lo, hi = r.interval
    assert lo <= r.rate <= hi


def test_monte_carlo_findings_on_the_paper_plant():
    mc = monte_carlo(_fused_pair(), PAPER_PLANT, 40, sampling=SamplingSettings(seed=0),
                     progress=False)
    pid, lqr = mc.results["PID (paper RMSE)"], mc.results["LQR"]
    # the paper's PID keeps the rod up (balanced within 0.01 rad on most samples, never
    # diverging) but its cart leaves a 5 m track on every sample
    assert pid.successes == 0
    assert np.all(pid.status == 0)
    assert np.all(pid.metrics["max_abs_x"] > 5.0)
    assert np.mean(pid.metrics["tail_max_abs_theta"] < 0.01) > 0.75
    assert lqr.rate > 0.9 and lqr.median("max_abs_x") < 5.0


def test_a_failed_sample_rerun_from_its_seed_alone_fails_the_same_way():
    f = study_controllers()
    controllers = {"PID (paper RMSE)": f["PID-RMSE"],
                   "LQR + integral": f["LQR-integral"]}      # fused and generic paths
    mc = monte_carlo(controllers, PAPER_PLANT, 6, sampling=SamplingSettings(seed=11),
                     scenario=SHORT, track=1.0, progress=False)
    for name, res in mc.results.items():
        assert res.failed, name
        i = res.failed[-1]
        traj = rerun_sample(controllers[name], PAPER_PLANT, i, sampling=SamplingSettings(seed=11),
                            scenario=SHORT, track=1.0)
        assert not is_success(traj, track=1.0)
        assert np.max(np.abs(traj.s[:, 0])) == res.metrics["max_abs_x"][i]
        th = traj.s[1:, 2]
        assert math.sqrt(np.sum(th * th) / th.size) == res.metrics["rmse"][i]
        assert traj.meta["rollout_status"] == res.status[i]
    assert not mc.results["LQR + integral"].fused


def test_noise_and_delay_are_sampled_and_run_fused_as_the_harness_runs_them():
    scen = {"t_final": 1.0, "noise_std": 1e-3, "delay": 0.004}
    mc = monte_carlo({"PID": partial(_pid, (-308.08, -63.55, -94.96))}, PAPER_PLANT, 3,
                     sampling=SamplingSettings(seed=2), scenario=scen, track=math.inf,
                     progress=False)
    r = mc.results["PID"]
    assert r.fused                  # the fused kernel has the measurement stage
    for i, s in enumerate(mc.samples):      # each sample equals the harness's run of it
        tr = simulate(CartPole(s.params), PID(-308.08, -63.55, -94.96),
                      (0, 0, math.pi / 4, 0), 1.0, sensor=noise_sensor(s.noise_std, s.delay),
                      seed=s.noise_seed)
        th = tr.s[1:, 2]
        assert r.metrics["rmse"][i] == math.sqrt(np.sum(th * th) / th.size)
        assert r.metrics["max_abs_x"][i] == np.max(np.abs(tr.s[:, 0]))


def test_process_executor_gives_the_local_result():
    f = study_controllers()
    controllers = {"PID (paper MAE)": f["PID-MAE"],
                   "LQR + integral": f["LQR-integral"]}
    local = monte_carlo(controllers, PAPER_PLANT, 8, sampling=SamplingSettings(seed=4),
                        scenario=SHORT, progress=False)
    with ProcessPoolExecutor(max_workers=2) as pool:
        other = monte_carlo(controllers, PAPER_PLANT, 8, sampling=SamplingSettings(seed=4),
                            scenario=SHORT, executor=pool, progress=False)
    _assert_same_mc(local, other)


# -- region of attraction --------------------------------------------------------------------
def test_roa_of_the_paper_pid_agrees_with_linear_theory_near_the_origin():
    # dry friction is a dead zone at the origin, outside linear theory: left out here; the
    # PID leaves the cart uncontrolled, so no track either (linear theory is about theta)
    th = np.linspace(-0.2, 0.2, 9)
    thd = np.linspace(-0.5, 0.5, 9)
    disc = (th[:, None] / 0.2) ** 2 + (thd[None, :] / 0.5) ** 2 <= 1.0
    gains = {"stable": (-308.08, -63.55, -94.96), "unstable": (-20.0, 0.0, 0.0)}
    verdict = {k: margins(FRICTIONLESS, PID(*g)).loop_stable for k, g in gains.items()}
    assert verdict == {"stable": True, "unstable": False}
    roa = {k: region_of_attraction(partial(_pid, g), FRICTIONLESS, th, thd, progress=False,
                                   settings=AttractionSettings(t_final=10.0, track=math.inf)) for k, g in gains.items()}
    assert np.all(roa["stable"].success[disc])
    origin = np.zeros_like(disc)
    origin[4, 4] = True                           # at rest upright nothing ever moves
    np.testing.assert_array_equal(roa["unstable"].success, origin)
    assert roa["stable"].area == pytest.approx(
        disc.sum() * (0.05 * 0.125) + np.sum(roa["stable"].success & ~disc) * 0.05 * 0.125)


def test_lqr_region_contains_the_pid_region_on_the_same_grid():
    th = np.linspace(-0.6, 0.6, 13)
    thd = np.linspace(-1.5, 1.5, 13)
    f = study_controllers()
    pid = region_of_attraction(f["PID-RMSE"], FRICTIONLESS, th, thd, progress=False)
    lqr = region_of_attraction(f["LQR"], FRICTIONLESS, th, thd, progress=False)
    assert isinstance(pid, ROA) and pid.success.shape == (13, 13)
    assert pid.success[6, 6] and pid.area > 0
    assert lqr.contains(pid) and lqr.area > 3 * pid.area
    # cell area x successful cells, rad^2/s
    assert lqr.area == pytest.approx(lqr.success.sum() * 0.1 * 0.25)
    # with dry friction (the paper's plant) both fail near the origin: the commands fall into
    # the dead zone and the rod rocks by about 0.02 rad, more than the 0.01 rad of success
    near = region_of_attraction(f["LQR"], PAPER_PLANT, [-0.05, 0.05], [-0.1, 0.1],
                                progress=False)
    assert not near.success.any()
    assert near.tolerance == 0.01
    # the final amplitude says how near: the limit cycle, bounded near 0.02 rad
    assert np.all((near.tail_max_abs_theta > 0.01) & (near.tail_max_abs_theta < 0.05))
    # judged on a neighbourhood the limit cycle does not leave, the rods pass; the carts rock
    # with them (a mean speed over the last second of 1 cm/s or more), and a cart that has
    # not settled fails the verdict (analysis.evaluation.verdict.SETTLED_SPEED) on any tolerance
    wide = region_of_attraction(f["LQR"], PAPER_PLANT, [-0.05, 0.05], [-0.1, 0.1], progress=False,
                                settings=AttractionSettings(tolerance=0.05))
    assert wide.tolerance == 0.05 and np.all(wide.tail_max_abs_theta < 0.05)
    assert not wide.success.any()
    np.testing.assert_array_equal(wide.tail_max_abs_theta, near.tail_max_abs_theta)
    with pytest.raises(ValueError, match="tolerance"):
        region_of_attraction(f["LQR"], PAPER_PLANT, [-0.05, 0.05], [-0.1, 0.1], progress=False,
                             settings=AttractionSettings(tolerance=0.0))


def _dying(plant):
    return _DiesAbove(0.5)


class _DiesAbove:
    """A PD on theta without a compiled law whose process dies when started above a limit."""

    dt = None

    def __init__(self, limit):
        self._pid = PID(-200.0, 0.0, -100.0)
        self._limit = limit

    def reset(self):
        self._pid.reset()

    @property
    def last_info(self):
        return self._pid.last_info

    def __call__(self, t, s):
        if t == 0.0 and s[2] > self._limit:
            os._exit(3)
        return self._pid(t, s)


def _pd_generic(plant):
    return _DiesAbove(math.inf)


def test_a_worker_that_dies_is_reported_and_the_finished_chunks_kept():
    th = np.linspace(-0.4, 0.8, 7)
    thd = np.array([-0.2, 0.2])
    with ProcessPoolExecutor(max_workers=2) as pool, pytest.warns(RuntimeWarning,
                                                                   match="missing"):
        roa = region_of_attraction(_dying, FRICTIONLESS, th, thd, executor=pool, progress=False,
                                   settings=AttractionSettings(t_final=1.0, track=math.inf))
    assert "lost" in roa.message and "missing" in roa.message
    assert not roa.finished[th > 0.5].any()
    full = region_of_attraction(_pd_generic, FRICTIONLESS, th, thd, progress=False,
                                settings=AttractionSettings(t_final=1.0, track=math.inf))
    assert full.finished.all()
    np.testing.assert_array_equal(roa.success[roa.finished], full.success[roa.finished])


# -- Dask ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed "
                                                            "(pip install -e \".[dask]\")")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    client = distributed.Client(cluster, set_as_default=False)   # used only when passed
    yield client
    client.close()
    cluster.close()


@pytest.mark.slow
def test_dask_cluster_gives_the_local_monte_carlo(dask_client):
    f = study_controllers()
    controllers = {"PID (paper RMSE)": f["PID-RMSE"], "LQR": f["LQR"],
                   "LQR + integral": f["LQR-integral"]}
    local = monte_carlo(controllers, PAPER_PLANT, 40, sampling=SamplingSettings(seed=9),
                        scenario=SHORT, progress=False)
    remote = monte_carlo(controllers, PAPER_PLANT, 40, sampling=SamplingSettings(seed=9),
                         scenario=SHORT, executor=dask_client, progress=False)
    _assert_same_mc(local, remote)
    assert remote.complete


@pytest.mark.slow
def test_dask_cluster_gives_the_local_region_of_attraction(dask_client):
    th = np.linspace(-0.6, 0.6, 9)
    thd = np.linspace(-1.5, 1.5, 9)
    f = study_controllers()
    for factory in (f["PID-RMSE"], f["LQR-integral"]):
        t_final = 15.0 if factory is f["PID-RMSE"] else 2.0
        local = region_of_attraction(factory, FRICTIONLESS, th, thd, progress=False,
                                     settings=AttractionSettings(t_final=t_final))
        remote = region_of_attraction(factory, FRICTIONLESS, th, thd, executor=dask_client, progress=False,
                                      settings=AttractionSettings(t_final=t_final))
        np.testing.assert_array_equal(local.success, remote.success)
        assert remote.finished.all() and local.area == remote.area


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,name", [
    ({"n": 0}, "n"), ({"n": 2.5}, "n"), ({"spread": -0.1}, "spread"),
    ({"spread": 1.0}, "spread"), ({"distribution": "cauchy"}, "distribution"),
    ({"seed": -1}, "seed"), ({"controllers": {}}, "controllers"),
])
def test_bad_monte_carlo_input_names_the_argument(kwargs, name):
    args = {"controllers": _fused_pair(), "n": 4, **kwargs}
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        controllers, n = args.pop("controllers"), args.pop("n")
        monte_carlo(controllers, PAPER_PLANT, n, progress=False,
                    sampling=SamplingSettings(**args) if args else None)


@pytest.mark.parametrize("grids,name", [
    (([], [0.0, 1.0]), "theta0_grid"), (([0.0, 1.0], []), "theta_dot0_grid"),
    (([0.0], [0.0, 1.0]), "theta0_grid"), (([1.0, 0.0], [0.0, 1.0]), "theta0_grid"),
])
def test_bad_grid_names_the_argument(grids, name):
    with pytest.raises(ValueError, match=name):
        region_of_attraction(LQR, PAPER_PLANT, *grids, progress=False)


def test_unreachable_scheduler_is_a_quick_value_error():
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    from analysis.common.executors import CONNECT_TIMEOUT

    with pytest.raises(ValueError, match="executor") as exc:
        monte_carlo(_fused_pair(), PAPER_PLANT, 4, executor="tcp://127.0.0.1:9",
                    progress=False)
    # quick by construction: the connection is given up within the bounded timeout (a time
    # bound on the test would depend on the machine's load)
    assert f"within {CONNECT_TIMEOUT:g} s" in str(exc.value) and CONNECT_TIMEOUT <= 10.0


def test_is_success_judges_a_trajectory_and_a_batch_alike():
    from analysis import simulate_pid_batch

    s0 = [[0, 0, math.pi / 4, 0], [0, 0, 0.1, 0]]
    batch = simulate_pid_batch(FRICTIONLESS, (-308.08, -63.55, -94.96), s0, 15.0)
    for track in (math.inf, 3.0, 1.0):
        expect = [is_success(batch.trajectory(i), track=track) for i in range(2)]
        np.testing.assert_array_equal(is_success(batch, track=track), expect)
    assert list(is_success(batch, track=math.inf)) == [True, True]
    assert list(is_success(batch, track=3.0)) == [False, True]    # pi/4: x reaches 26 m
    with pytest.raises(TypeError, match="result"):
        is_success([1, 2, 3])


# -- command line and report pages -----------------------------------------------------------
def test_cli_prints_the_table_and_writes_figures(tmp_path, capsys):
    from reports.cli import main

    out = tmp_path / "rob"
    assert main(["robustness", "--samples", "6", "--controllers", "pid-rmse", "lqr", "--roa",
                 "--roa-grid", "5", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "PID-RMSE" in text and "95 % interval" in text and "area" in text
    lqr_line = next(line for line in text.splitlines() if line.startswith("LQR "))
    assert "6/6" in lqr_line
    assert sorted(p.name for p in out.iterdir()) == ["metrics_boxplot.png", "roa.png",
                                                     "success_rate.png"]


@pytest.mark.parametrize("argv,needle", [
    (["--samples", "0"], "--samples"), (["--spread", "-0.2"], "spread"),
    (["--controllers", "bogus"], "--controllers"),
    (["--samples", "2", "--workers", "tcp://127.0.0.1:9"], "executor"),
    (["--controllers", "MPC", "--samples", "0"], "--samples"),
    (["--controllers", "MPC", "--samples", "-3"], "--samples"),
    (["--controllers", "MPC-fast"], "--controllers"),
    (["--controllers", "lqr", "nmpc"], "--controllers"),
])
def test_cli_bad_input_is_one_line_exit_2(argv, needle, capsys):
    from reports.cli import main

    try:
        code = main(["robustness", "--quiet", *argv])
    except SystemExit as exc:               # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_robustness_pages_state_findings_from_the_numbers():
    from reports.figures.robustness import monte_carlo_rows, study_pages

    mc = monte_carlo(_fused_pair(), PAPER_PLANT, 40, sampling=SamplingSettings(seed=1),
                     progress=False)
    th, thd = np.linspace(-0.3, 0.3, 3), np.linspace(-0.5, 0.5, 3)
    roas = {k: region_of_attraction(f, FRICTIONLESS, th, thd, progress=False, name=k,
                                    settings=AttractionSettings(t_final=5.0)) for k, f in _fused_pair().items()}
    pages = study_pages(mc, roas)
    assert len(pages) == 3
    texts = [" ".join(" ".join(t.get_text() for t in fig.texts).split()) for fig in pages]
    lqr = mc.results["LQR"]
    assert f"{100 * lqr.rate:.1f} %" in texts[0] and "LQR" in texts[0]
    assert f"{max(r.area for r in roas.values()):.3g} rad^2/s" in texts[2]
    rows = monte_carlo_rows(mc)
    assert [r[0] for r in rows] == ["PID (paper RMSE)", "LQR"] and rows[1][-1] == "40/40"
    # the LQR's failures: the parameter that differs most from its successes is named
    assert 2 <= len(lqr.failed) <= 38
    F = mc.factors()[:, :5]
    gap = F[~lqr.success].mean(axis=0) - F[lqr.success].mean(axis=0)
    j = int(np.argmax(np.abs(gap)))
    worst = ("M", "m", "l", "mu", "b")[j]
    assert (f"LQR's failures have {worst} at {100 * (F[~lqr.success, j].mean() - 1):+.1f} %"
            in texts[0])


def test_failure_reasons_add_up_with_the_success_test():
    f = study_controllers()
    mc = monte_carlo({"PID": f["PID-RMSE"], "LQR": f["LQR"]}, PAPER_PLANT, 30,
                     sampling=SamplingSettings(seed=3), progress=False)
    for r in mc.results.values():
        why = r.failure_reasons(mc.settings.track)
        ok = ((r.status == 0) & (r.metrics["max_abs_x"] <= 5.0)
              & (r.metrics["tail_max_abs_theta"] < 0.01))
        np.testing.assert_array_equal(ok, r.success)
        assert max(why.values()) <= len(r.failed) <= sum(why.values())
    assert mc.results["PID"].failure_reasons()["off track"] == 30


@pytest.mark.slow
def test_a_dask_worker_that_dies_is_reported_and_the_finished_chunks_kept():
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed")
    import dask

    th = np.linspace(-0.4, 0.8, 7)
    thd = np.array([-0.2, 0.2])
    # one retry: a chunk whose worker died twice is given up (the default is three)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client, \
            pytest.warns(RuntimeWarning, match="missing"):
        roa = region_of_attraction(_dying, FRICTIONLESS, th, thd, executor=client, progress=False,
                                   settings=AttractionSettings(t_final=1.0, track=math.inf))
    assert "KilledWorker" in roa.message and roa.name == "_DiesAbove"
    assert not roa.finished[th > 0.5].any() and roa.finished.any()
    full = region_of_attraction(_pd_generic, FRICTIONLESS, th, thd, progress=False,
                                settings=AttractionSettings(t_final=1.0, track=math.inf))
    np.testing.assert_array_equal(roa.success[roa.finished], full.success[roa.finished])


@pytest.mark.slow
def test_cli_on_a_local_dask_cluster_matches_the_local_run(capsys):
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    from reports.cli import main

    argv = ["robustness", "--samples", "12", "--controllers", "pid-mae", "lqr",
            "--quiet"]

    def results(text):          # everything but the wall times
        return text.split("\nwall time")[0]

    assert main(argv) == 0
    local = capsys.readouterr().out
    assert main(argv + ["--workers", "dask"]) == 0
    dask = capsys.readouterr().out
    assert "wall time" in local and results(dask) == results(local)


def test_an_unpicklable_factory_runs_the_generic_path_in_processes_alike():
    """A lambda (the standard pickle refuses it) is shipped by analysis.common.executors and gives
    the rows of the equivalent partial."""
    import pickle

    lam = lambda plant: LQR(plant, integral_action=True)          # noqa: E731
    with pytest.raises((pickle.PicklingError, AttributeError)):
        pickle.dumps(lam)
    mc = monte_carlo({"lambda": lam, "partial": partial(LQR, integral_action=True)}, PAPER_PLANT,
                     4, sampling=SamplingSettings(seed=2), scenario={"t_final": 0.5},
                     progress=False)
    a, b = mc.results["lambda"], mc.results["partial"]
    assert not a.fused and a.finished.all() and b.finished.all()
    for m in METRICS:
        np.testing.assert_array_equal(a.metrics[m], b.metrics[m])
