"""Cold and warm start of the compiled kernels: import + first call, in fresh processes.

Each measurement runs in a new Python process with ``NUMBA_CACHE_DIR`` pointing at a folder
of its own: the first process finds the folder empty (cold: every kernel is compiled and
written), the following ones load the kernels from it (warm). Prints medians over the warm
runs. Usage: ``python benchmarks/bench_cold_start.py [--warm-runs 5]``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

PROBE = r"""
import json, math, time
t0 = time.perf_counter()
import analysis
from controllers import LQR, PID
from plant import PAPER, CartPole
t1 = time.perf_counter()
plant = CartPole(PAPER)
s0 = [0.0, 0.0, math.pi / 4, 0.0]
analysis.simulate_pid_batch(plant, [[-308.08, -63.55, -94.96]], s0,
                            settings=analysis.BatchSettings(record=False))
t2 = time.perf_counter()
analysis.simulate(plant, PID(-308.08, -63.55, -94.96), s0, 1.0)
t3 = time.perf_counter()
lqr = LQR(plant)
analysis.simulate_feedback_batch(plant, lqr.K, s0, settings=analysis.BatchSettings(record=False))
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "pid batch": t2 - t1, "simulate": t3 - t2,
                  "lqr design + batch": t4 - t3, "total": t4 - t0}))
"""


def run(cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=root, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warm-runs", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cold = run(Path(tmp))
        warm = [run(Path(tmp)) for _ in range(args.warm_runs)]
    keys = list(cold)
    print(f"{'phase':<22}{'cold (s)':>10}{'warm median (s)':>18}")
    for k in keys:
        print(f"{k:<22}{cold[k]:>10.3f}{statistics.median(w[k] for w in warm):>18.3f}")


if __name__ == "__main__":
    main()
