"""Benchmark: ``cartpole report`` end to end, each run in a fresh process.

1. ``cartpole report --quick`` (target <= 15 s) and ``cartpole report`` (target <= 60 s on
   2 cores), warm: the compiled kernels are already in numba's on-disk cache (one untimed
   warm-up run fills it). The wall time is measured from the process start, so interpreter
   start-up and imports are included; the report's own per-section table shows where the
   time goes.
2. The same full report cold: an empty numba cache (``NUMBA_CACHE_DIR`` pointed at a new
   folder), so every kernel is compiled first.

Run: ``python benchmarks/bench_report.py [--skip-cold] [--repeats N]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(args, env=None) -> tuple[float, str]:
    """Wall time of ``python -m reports.cli report ARGS`` in a new process, and its output."""
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "reports.cli", "report", "--quiet", *args],
                         env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"report failed ({out.returncode}):\n{out.stderr}")
    return wall, out.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per case")
    parser.add_argument("--skip-cold", action="store_true", help="skip the cold-cache run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pdf = os.path.join(tmp, "comparison.pdf")
        run(["--quick", "--out", pdf])                       # warm the numba cache
        for label, extra, target in (("quick", ["--quick"], 15.0), ("full", [], 60.0)):
            times, text = [], ""
            for _ in range(args.repeats):
                wall, text = run([*extra, "--out", pdf])
                times.append(wall)
            med = statistics.median(times)
            print(f"cartpole report {' '.join(extra) or '(full)'}: {med:.1f} s wall, warm "
                  f"(target <= {target:g} s: {'met' if med <= target else 'MISSED'}; "
                  f"{med / target:.2f} of the target)")
            print(text)
        if not args.skip_cold:
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache)
                wall, text = run(["--out", pdf], env=env)
            print(f"cartpole report (full), cold numba cache: {wall:.1f} s wall")
            print(text)


if __name__ == "__main__":
    main()
