"""Benchmark of the robustness sweeps.

1. 1000 PID rollouts of 15 s on 1000 sampled plants in one fused call (record off), against
   1000 rollouts on one plant in the same run; and the whole ``monte_carlo`` call for the PID.
2. The PID's region of attraction on a 101 x 101 grid, 15 s per cell.
3. 100 generic-path rollouts (the LQR with integral action, which has no compiled law) as a
   Monte Carlo: local processes against a Dask LocalCluster of 1 and 2 workers, the speed-up
   from 1 to 2 workers, and Dask's per-task overhead (no-op tasks).
4. The MPC's Monte Carlo, exactly what ``cartpole robustness --controllers MPC`` computes
   (the line-up's MPC, its solver compiled to C, over 100 sampled plants of 15 s in local
   worker processes), against its 60 s target; with ``--mpc-interpreted`` also the same run
   with the solver interpreted by CasADi (about four times slower).

5. The report's robustness study (``analysis.robustness.study.robustness_study`` on the
   default line-up, full or ``--study-quick`` sizes), warm: one untimed run fills the result
   cache with the generic-path rows, then the median wall time and this process's and its
   workers' CPU time, per part, with the machine and its load (``--only-study``).

Run: ``python benchmarks/bench_robustness.py [--repeats N] [--generic N] [--no-dask]
[--only-generic | --only-mpc | --only-study] [--mpc-samples N] [--mpc-interpreted]
[--study-quick]``.
Prints medians and ratios; the targets are for a 2-core machine.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import time
import numpy as np

from analysis import BatchSettings, simulate_pid_batch
from analysis.common.executors import chunk_size
from analysis.experiments.lineup import standard_controllers, study_controllers
from plant.sampling import draw_sample
from analysis.robustness.sampled import monte_carlo
from analysis.robustness.attraction import region_of_attraction
from controllers.pid import PAPER_GAIN_SETS
from plant import PAPER, CartPole
from analysis.robustness.study import with_codegen
from reports.cli.robustness import MPC_SAMPLES

#: Wall-time target (s) of the MPC's Monte Carlo of MPC_SAMPLES plants on 2 cores.
MPC_TARGET = 60.0

GAINS = PAPER_GAIN_SETS["RMSE"]
S0 = (0.0, 0.0, math.pi / 4, 0.0)


CPU = {}


def _median_time(fn, repeats):
    """Median wall time of ``fn()`` and its result; the median CPU time of this process (all
    its threads) goes to ``CPU[fn]``: on an idle machine the wall time of a kernel spread
    over both cores is about half of it."""
    times = []
    cpus = []
    out = None
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    CPU[fn] = statistics.median(cpus)
    return statistics.median(times), out


def _cpu(fn) -> str:
    return f"cpu {CPU[fn]:6.3f} s"


def _noop(x):
    return x


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--generic", type=int, default=100, help="generic-path rollouts")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--only-generic", action="store_true", help="run part 3 only")
    ap.add_argument("--only-mpc", action="store_true", help="run part 4 only")
    ap.add_argument("--only-study", action="store_true", help="run part 5 only")
    ap.add_argument("--study-quick", action="store_true",
                    help="part 5 with the --quick report's sizes")
    ap.add_argument("--mpc-samples", type=int, default=MPC_SAMPLES,
                    help="samples of part 4 (default: %(default)s, the command's)")
    ap.add_argument("--mpc-interpreted", action="store_true",
                    help="part 4 also with the MPC's solver interpreted (no codegen)")
    args = ap.parse_args(argv)
    plant = CartPole(PAPER)
    print(f"cores: {os.cpu_count()}, load average at start {os.getloadavg()[0]:.1f} (other "
          "processes share the cores: wall times scale with it, ratios less)")

    if args.only_study:
        _study(plant, args.repeats, args.study_quick)
        return
    if not (args.only_generic or args.only_mpc):
        _fused(plant, args.repeats)
    if not args.only_mpc:
        _generic(plant, args.generic, args.no_dask)
    if not args.only_generic:
        _mpc(plant, args.mpc_samples, args.mpc_interpreted)
    if not (args.only_generic or args.only_mpc):
        _study(plant, args.repeats, args.study_quick)


def _study(plant, repeats, quick):
    """Part 5: the report's robustness study, warm."""
    from analysis.experiments.lineup import resolve_controllers
    from analysis.robustness.study import robustness_study

    factories = resolve_controllers(None, plant)
    t0, c0 = time.perf_counter(), time.process_time() + _children_cpu()
    robustness_study(plant, factories, quick=quick)          # fills the result cache
    print(f"5. robustness study ({'quick' if quick else 'full'} sizes): first run "
          f"{time.perf_counter() - t0:.1f} s wall, "
          f"{time.process_time() + _children_cpu() - c0:.1f} s CPU")
    walls, cpus, parts = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time() + _children_cpu()
        st = robustness_study(plant, factories, quick=quick)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() + _children_cpu() - c0)
        parts.append(st.timings)
    print(f"   warm: median {statistics.median(walls):.2f} s wall, "
          f"{statistics.median(cpus):.2f} s CPU (this process and its workers) over "
          f"{repeats} runs; on {st.machine.note}")
    for k in parts[0]:
        print(f"   {k:24s} {statistics.median(p[k] for p in parts):7.2f} s wall")


def _fused(plant, repeats):
    """Parts 1 and 2."""
    # -- 1. fused Monte Carlo ---------------------------------------------------------------
    params = [draw_sample(PAPER, 0, i, spread=0.2).params for i in range(1000)]
    simulate_pid_batch(plant, GAINS, S0, 15.0, params=params[:8],
                       settings=BatchSettings(record=False))  # compile
    many = lambda: simulate_pid_batch(plant, GAINS, S0, 15.0, params=params,  # noqa: E731
                                      settings=BatchSettings(record=False))
    one = lambda: simulate_pid_batch(plant, [GAINS] * 1000, S0, 15.0,  # noqa: E731
                                     settings=BatchSettings(record=False))
    pid = {"PID": study_controllers()["PID-RMSE"]}
    whole = lambda: monte_carlo(pid, plant, 1000, progress=False)  # noqa: E731
    t_many, res = _median_time(many, repeats)
    t_one, _ = _median_time(one, repeats)
    t_mc, mc = _median_time(whole, repeats)
    print("\n1. 1000 PID rollouts of 15 s (15 000 steps each), record off")
    print(f"   1000 sampled plants, one fused call   {t_many:7.3f} s   {_cpu(many)}   "
          "(target <= 0.6 s wall)")
    print(f"   1000 rollouts on one plant            {t_one:7.3f} s   {_cpu(one)}   "
          f"ratio sampled/one {t_many / t_one:.2f}")
    print(f"   monte_carlo(PID, n=1000) end to end   {t_mc:7.3f} s   {_cpu(whole)}   "
          f"({mc.results['PID'].successes} successes)")
    print(f"   cpu per rollout-step                  {CPU[many] / 1000 / 15000 * 1e9:7.1f} ns")

    # -- 2. region of attraction ------------------------------------------------------------
    grid_th = np.linspace(-1.2, 1.2, 101)
    grid_thd = np.linspace(-3.0, 3.0, 101)
    region = lambda: region_of_attraction(pid["PID"], plant, grid_th,  # noqa: E731
                                          grid_thd, progress=False)
    t_roa, roa = _median_time(region, max(1, repeats - 1))
    print("\n2. region of attraction of the PID, 101 x 101 grid, 15 s per cell")
    print(f"   10 201 rollouts                       {t_roa:7.3f} s   {_cpu(region)}   "
          f"(target <= 8 s wall); area {roa.area:.4g} rad^2/s")



def _generic(plant, n, no_dask):
    """Part 3."""
    # -- 3. generic path --------------------------------------------------------------------
    lqri = {"LQR + integral": study_controllers()["LQR-integral"]}
    print(f"\n3. {n} generic-path rollouts of 15 s (LQR with integral action, no compiled "
          "law) as a Monte Carlo")
    t_local, ref = _median_time(lambda: monte_carlo(lqri, plant, n, progress=False), 1)
    print(f"   local process pool ({os.cpu_count()} processes)     {t_local:7.2f} s   "
          f"({t_local / n * 1e3:.0f} ms per rollout)")
    if no_dask:
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("   dask.distributed not installed: skipped (pip install -e \".[dask]\")")
        return
    walls = {}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0") as cluster, Client(cluster) as client:
            client.run(lambda: __import__("analysis.robustness.sampled"))     # warm the workers
            monte_carlo(lqri, plant, 2 * workers, scenario={"t_final": 0.1},
                        executor=client, progress=False)               # load the kernels
            before = client.run(time.process_time)
            t, out = _median_time(lambda: monte_carlo(lqri, plant, n, executor=client,
                                                      progress=False), 1)
            after = client.run(time.process_time)
            split = sorted(after[w] - before[w] for w in after)
            used = sum(split) / t
            same = all(np.array_equal(out.results[k].metrics["rmse"],
                                      ref.results[k].metrics["rmse"]) for k in lqri)
            walls[workers] = t
            print(f"   Dask LocalCluster, {workers} worker{'s' if workers > 1 else ' '}         "
                  f"{t:7.2f} s   (same results as local: {same}); the workers got "
                  f"{used:.2f} cores on average (CPU s per worker: "
                  f"{', '.join(f'{c:.1f}' for c in split)})")
            if workers == 2:
                m = 400
                client.gather(client.map(_noop, range(8), pure=False))
                t0 = time.perf_counter()
                client.gather(client.map(_noop, range(m), pure=False))
                per = (time.perf_counter() - t0) / m
                t0 = time.perf_counter()
                for i in range(50):
                    client.submit(_noop, i, pure=False).result()
                rt = (time.perf_counter() - t0) / 50
    print(f"   load average now {os.getloadavg()[0]:.1f}")
    speed = walls[1] / walls[2]
    print(f"   speed-up 1 -> 2 workers               {speed:7.2f} x   (expected >= 1.6 x: "
          f"{'met' if speed >= 1.6 else 'NOT met'}; bounded by the cores the workers got)")
    print(f"   Dask per-task overhead: {per * 1e3:.2f} ms per task in a batch of {m} no-op "
          f"tasks, {rt * 1e3:.2f} ms per submit-and-wait round trip")
    size = chunk_size(n, 2, per_worker=4)
    chunks = math.ceil(n / size)
    print(f"   ({chunks} chunks of {size} rollouts for 2 workers: overhead "
          f"~{chunks * per * 1e3:.0f} ms against {walls[2]:.1f} s of work)")


def _mpc(plant, n, interpreted):
    """Part 4: ``cartpole robustness --controllers MPC --samples n``, run as the command."""
    import contextlib
    import io

    from reports.cli import main as cli

    print(f"\n4. the MPC's Monte Carlo: {n} sampled plants of 15 s through the generic harness "
          "in local worker processes (cartpole robustness --controllers MPC)")
    # warm caches: the compiled solver (a cold compile takes about a minute), CasADi's plugins
    with_codegen(standard_controllers(None, names=["MPC"])["MPC"])(plant)
    runs = [("compiled solver (the command)", [])]
    if interpreted:
        runs.append(("interpreted solver (--no-codegen)", ["--no-codegen"]))
    first = None
    for label, extra in runs:
        out = io.StringIO()
        c0 = _children_cpu()
        t = time.perf_counter()
        with contextlib.redirect_stdout(out):
            code = cli(["robustness", "--controllers", "MPC", "--samples", str(n),
                        "--quiet", *extra])
        t = time.perf_counter() - t
        cpu = _children_cpu() - c0
        lines = out.getvalue().splitlines()
        row = next(x for x in lines if x.startswith("MPC "))
        timing = next(x.strip() for x in lines if x.strip().startswith("MPC ")
                      and "samples in" in x)
        same = "" if first is None else f"; same table row as compiled: {row == first}"
        print(f"   {label:34s} {t:7.2f} s   ({1e3 * t / n:.0f} ms per sample, exit {code}{same})")
        print(f"      CPU of the worker processes {cpu:.1f} s ({1e3 * cpu / n:.0f} ms per "
              f"sample): at least {cpu / 2:.1f} s of wall on 2 idle cores")
        print(f"      row:    {' '.join(row.split())}")
        print(f"      timing: {' '.join(timing.split()[1:])}")
        if first is None:
            first = row
            target = MPC_TARGET * n / MPC_SAMPLES
            print(f"   target <= {target:.0f} s wall on 2 cores: "
                  f"{'met' if t <= target else 'MISSED'} (ratio {t / target:.2f})")
    print(f"   load average now {os.getloadavg()[0]:.1f}")


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished child processes (a process
    pool's workers, once it has shut down)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


if __name__ == "__main__":
    main()
