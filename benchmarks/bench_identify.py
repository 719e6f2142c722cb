"""Benchmark: ``analysis.identify`` on 20 s of 1 ms data (20 001 samples, 40 segments).

The log comes from the simulated rig of ``reports/examples/rig_log.py`` (every one of M, m,
l and mu differs from the paper's plant, b = 1.5 N s/m; encoder quantisation, no velocities).
Reference, in the same run: one run of the model over the whole log (the unit every
iteration is counted in), so the fit's time reads as a number of log runs.

Run: ``python benchmarks/bench_identify.py [--repeats N]``. Prints the median of the
repeats, the estimates with 95 % intervals and the error against the truth.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from analysis import identify
from analysis.identification.fit import _Problem
from analysis.identification.excitation import excitation_log
from plant import PAPER
from reports.examples.rig_log import RIG


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed fits (default: 3)")
    args = ap.parse_args(argv)
    log = excitation_log(RIG, t_final=20.0, design=PAPER, seed=0)
    t, x, th, u = log["t"], log["x"], log["theta"], log["u"]
    identify(t[:2001], x[:2001], th[:2001], u[:2001])            # compile / load the kernels
    times, res = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        res = identify(t, x, th, u)
        times.append(time.perf_counter() - t0)
    # one run of the model over the whole log, the fit's unit of work
    starts = np.asarray(res.segment_starts)
    prob = _Problem(res.params, res.fit, t, x, th, u, starts, "paper", "rk4")
    z = np.concatenate([[res.estimates[n] for n in res.fit], res.fitted[starts[:-1]].ravel()])
    runs = []
    for _ in range(20):
        t0 = time.perf_counter()
        prob.residuals(z)
        runs.append(time.perf_counter() - t0)
    one = statistics.median(runs)
    med = statistics.median(times)
    print(f"identify on {len(t)} samples ({t[-1]:g} s at 1 ms, {len(starts) - 1} segments): "
          f"median {med:.2f} s over {args.repeats} runs (min {min(times):.2f} s)")
    print(f"one model run over the log: {one * 1e3:.2f} ms; the fit took {res.nfev} runs "
          f"(= {res.nfev * one:.2f} s of them, {100 * res.nfev * one / med:.0f} % of the time)")
    print(f"{'param':6s} {'true':>9s} {'estimate':>10s} {'95 % interval':>24s} {'error':>8s}")
    for n, e, s, lo, hi in res.table():
        true = getattr(RIG, n)
        print(f"{n:6s} {true:9.4f} {e:10.5f}   [{lo:9.5f}, {hi:9.5f}] "
              f"{100 * (e / true - 1):+7.3f} %")
    print(f"residual RMS: x {res.residual_rms['x']:.3g} m, theta "
          f"{res.residual_rms['theta']:.3g} rad (encoder q/sqrt(12): "
          f"{2 * math.pi * 0.0148 / 4096 / math.sqrt(12):.3g} m, "
          f"{2 * math.pi / 4096 / math.sqrt(12):.3g} rad)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
