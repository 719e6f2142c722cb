"""Benchmark: the paper's PID optimisation, end to end, and the global search.

1. ``tune_pid(CartPole(PAPER))`` (the paper's RMSE optimisation: BFGS from (-300, 0, -100),
   scipy's default finite differences), warm (compiled code loaded), median of several runs.
   References measured in the same process:

   * a plain-Python transcription of the paper's loop (REPRODUCTION.md, eq. 32 with
     ``np.mean``), in two flavours: the ``math`` module, and numpy's scalar functions as the
     paper's published code uses them. Python is timed on a few objective evaluations only and
     extrapolated per evaluation to the ``nfev`` of the optimisation (stated in the output);
   * the same objective differenced by scipy itself (``jac=None``, one rollout per call), to
     show what the batched finite-difference points buy;
   * the paper's reported 167 s (2017 MacBook Pro), for the record.
2. ``tune_pid(..., method="differential_evolution")`` until its objective is <= 0.149, median
   over seeds (target <= 5 s on 2 cores).
3. The first call in a fresh process, numba compilation included (an empty on-disk cache),
   and a second fresh process that loads the compiled kernels from that cache.

Run: ``python benchmarks/bench_tuning.py [--repeats N] [--python-evals K]``.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.optimize as so

from analysis.tuning.objective import PAPER_RMSE_GAINS, evaluate_objective
from analysis.tuning.tune import SearchSettings, tune_pid
from plant import PAPER, CartPole

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.reference import paper_objective  # noqa: E402  (the plain-Python reference loop)

PAPER_SECONDS = 167.023


def timed(fn, repeats):
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, times


FRESH = """
import time
t0 = time.perf_counter()
from analysis import tune_pid
from plant import CartPole, PAPER
t1 = time.perf_counter()
r = tune_pid(CartPole(PAPER))
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {r.elapsed:.3f} {r.gains[0]:.6f} {r.nfev}")
"""


def fresh_process(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FRESH], env=env, capture_output=True,
                         text=True, check=True)
    wall = time.perf_counter() - t0
    imp, call, elapsed, kp, nfev = out.stdout.split()
    return wall, float(imp), float(call), float(kp), int(nfev)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed runs per measurement")
    ap.add_argument("--python-evals", type=int, default=3,
                    help="objective evaluations timed in plain Python (extrapolated)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds of the global search")
    args = ap.parse_args(argv)
    plant = CartPole(PAPER)
    print(f"machine: {os.cpu_count()} cores, numba threads "
          f"{__import__('numba').get_num_threads()}, load average "
          f"{', '.join(f'{v:.2f}' for v in os.getloadavg())} (shared: timings are noisy)")

    # -- 1. the paper's optimisation --------------------------------------------------------
    f = lambda g: float(evaluate_objective(plant, g, parallel=False)[0])  # noqa: E731
    x0 = np.array([-300.0, 0.0, -100.0])
    tune_pid(plant)                                     # warm: load the compiled kernels
    so.minimize(f, x0)
    times, st = [], []
    for _ in range(args.repeats):                       # interleaved: same machine load
        res, t = timed(lambda: tune_pid(plant), 1)
        times += t
        ref, t = timed(lambda: so.minimize(f, x0), 1)
        st += t
    fast = statistics.median(times)
    scipy_fd = statistics.median(st)
    same = np.array_equal(ref.x, np.array(res.gains)) and ref.nfev == res.nfev
    print("\n1. paper's RMSE tuning (BFGS, eq. 32), warm")
    print(f"   gains {tuple(round(g, 4) for g in res.gains)}, f = {res.fun:.6f}, "
          f"nfev = {res.nfev}, nit = {res.nit}, rollouts {res.n_rollouts}")
    print(f"   tune_pid (batched FD points): median {fast * 1e3:.1f} ms over {args.repeats} "
          f"runs (min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}); target <= 250 ms")
    print(f"   scipy differencing the same objective itself (jac=None, one serial rollout per "
          f"call): median {scipy_fd * 1e3:.1f} ms (min {min(st) * 1e3:.1f}); same gains and "
          f"nfev: {same}; ratio {scipy_fd / fast:.2f}")
    for label, sin, cos in (("math", math.sin, math.cos), ("numpy scalars", np.sin, np.cos)):
        gains = [tuple(np.array(PAPER_RMSE_GAINS) + 0.1 * k) for k in range(args.python_evals)]
        vals, pt = timed(lambda: [paper_objective(g, sin=sin, cos=cos) for g in gains], 1)
        per_eval = pt[0] / args.python_evals
        est = per_eval * res.nfev
        print(f"   plain Python ({label}): {per_eval * 1e3:.1f} ms per evaluation, timed on "
              f"{args.python_evals} evaluations and extrapolated x {res.nfev} = {est:.1f} s; "
              f"tune_pid is {est / fast:.0f}x faster")
    check = paper_objective(PAPER_RMSE_GAINS)
    print(f"   (plain Python eq. 32 at the paper's gains {check:.6f}; kernel "
          f"{evaluate_objective(plant, PAPER_RMSE_GAINS)[0]:.6f})")
    print(f"   paper's reported time {PAPER_SECONDS} s: {PAPER_SECONDS / fast:.0f}x")

    # -- 2. the global search ------------------------------------------------------------------
    print("\n2. differential evolution over the stabilising box (vectorised batched rollouts)")
    tune_pid(plant, method="differential_evolution", seed=0, search=SearchSettings(maxiter=2))
    de_times, de_vals = [], []
    for seed in range(args.seeds):
        r = tune_pid(plant, method="differential_evolution", seed=seed,
                     theta_limit=math.pi / 2)
        de_times.append(r.elapsed)
        de_vals.append(r.fun)
        print(f"   seed {seed}: f = {r.fun:.6f} at {tuple(round(g, 2) for g in r.gains)}, "
              f"nfev {r.nfev}, {r.nit} generations, {r.elapsed:.2f} s")
    print(f"   median {statistics.median(de_times):.2f} s; all <= 0.149: "
          f"{all(v <= 0.149 for v in de_vals)}; target <= 5 s")

    # -- 3. fresh processes -----------------------------------------------------------------
    print("\n3. fresh processes (import + tune_pid(CartPole(PAPER)))")
    with tempfile.TemporaryDirectory() as cache:
        for label in ("empty numba cache (compiles)", "second process, on-disk cache"):
            wall, imp, call, kp, nfev = fresh_process(cache)
            print(f"   {label}: process {wall:.2f} s, import {imp:.2f} s, first tune_pid "
                  f"{call:.2f} s (Kp {kp:.4f}, nfev {nfev})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
