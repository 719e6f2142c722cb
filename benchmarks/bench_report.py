"""Benchmark: ``cartpole report`` end to end, each run in a fresh process.

1. ``cartpole report --quick`` (target <= 8 s) and ``cartpole report`` (target <= 45 s on
   2 cores, with the sweeps and every model-based controller's robustness), warm: the compiled kernels are already in numba's on-disk cache and the
   best-PID search and the paper's optimisations in the result cache (one untimed warm-up
   run of each fills them). The wall time is measured from the process start, so
   interpreter start-up and imports are included; the report's own per-section table shows
   where the time goes.
2. The same full report as on a fresh install (target <= 60 s): an empty numba cache
   (``NUMBA_CACHE_DIR``) and an empty result cache (``CARTPOLE_CACHE_DIR``), so every kernel
   is compiled and every search run first.
3. The PDF of the quick report rendered in this process and in parallel over the cores
   (``render_workers`` 1 and default), as a ratio.

Each run also prints its page count and the main part's (at most 12 pages).

Run: ``python benchmarks/bench_report.py [--skip-cold] [--skip-render] [--repeats N]``.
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
    parser.add_argument("--skip-render", action="store_true",
                        help="skip the serial-vs-parallel render comparison")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pdf = os.path.join(tmp, "comparison.pdf")
        run(["--quick", "--out", pdf])                       # warm the numba cache
        run(["--out", pdf])                                  # ... and the result cache
        for label, extra, target in (("quick", ["--quick"], 8.0), ("full", [], 45.0)):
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
                env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"),
                           CARTPOLE_CACHE_DIR=os.path.join(cache, "cartpole"))
                wall, text = run(["--out", pdf], env=env)
            print(f"cartpole report (full), fresh install (empty numba and result caches): "
                  f"{wall:.1f} s wall (target <= 60 s: {'met' if wall <= 60 else 'MISSED'})")
            print(text)
        if not args.skip_render:
            render(os.path.join(tmp, "render.pdf"))


def render(pdf) -> None:
    """Wall time of writing the quick report's pages serially and in parallel."""
    sys.path.insert(0, ROOT)
    import reports.pages.comparison as comparison
    from reports.document.layout import PAGE_SIZE
    from reports.document.writer import render_workers, write_pdf

    captured = []
    real = comparison.write_pdf

    def keep(path, pages, metadata=None, **options):
        captured.extend(pages)
        return real(path, pages, metadata, **options)

    comparison.write_pdf = keep
    try:
        comparison.build_report(pdf, quick=True, progress=False)
    finally:
        comparison.write_pdf = real
    times = {}
    for workers in (1, None):
        t0 = time.perf_counter()
        write_pdf(pdf, captured, {"Title": "render benchmark"}, workers=workers,
                  page_size=PAGE_SIZE)
        times[workers] = time.perf_counter() - t0
    n = render_workers(len(captured))
    print(f"render {len(captured)} pages: {times[1]:.2f} s in one process, {times[None]:.2f} s "
          f"in {n} ({times[1] / times[None]:.2f}x)")


if __name__ == "__main__":
    main()
