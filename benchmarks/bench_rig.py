"""Benchmark: the rig runner's loop at 100 Hz against the simulated rig over UDP.

The simulated rig (``cartpole rig serve``, the paper's plant, encoders) runs in a process of
its own, as a hardware rig would be a machine of its own; the runner (:func:`run_on_rig`,
LQG from the encoders at 10 ms) runs here for ``duration`` seconds, once at normal priority
and once asking for a real-time one (``realtime=True``, granted to root or ``CAP_SYS_NICE``;
the server is asked for the same in the second run). Printed per run: the median and
99th-percentile lateness (a sample's start after its tick), the answer's round trip, the
controller's solve time, the time from the tick to the command sent, the ticks skipped (overruns: woken a whole period late) and the
deadline misses (commands later than their 10 ms deadline; the benchmark's deadline is set
to 1 s so that a miss is counted rather than ending the run), and the machine's load.
Target: median lateness under 1 ms.

Run: ``python benchmarks/bench_rig.py [duration]`` (default 10 s).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from analysis.common.machine import machine  # noqa: E402
from analysis.rig.links import open_link  # noqa: E402
from analysis.rig.runner import Safety, rig_controller, run_on_rig  # noqa: E402
from plant import ENCODERS, PAPER, CartPole  # noqa: E402

DT = 0.01


def serve(realtime: bool):
    """Start ``cartpole rig serve`` on a free port; return the process and its URL."""
    cmd = [sys.executable, "-m", "reports.cli", "rig", "serve", "--port", "0"]
    proc = subprocess.Popen(cmd + (["--realtime"] if realtime else []), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    url = next(w for w in line.split() if w.startswith("udp://")).rstrip(",")
    return proc, url


def one_run(duration: float, realtime: bool) -> dict:
    proc, url = serve(realtime)
    plant = CartPole(PAPER)
    link = open_link(url)
    try:
        ctrl = rig_controller("LQG", plant, ENCODERS, DT)
        run = run_on_rig(ctrl, link, duration, realtime=realtime,
                         safety=Safety(force_limit=500.0, track_limit=2.0, deadline=1.0,
                                       watchdog=10))
    finally:
        link.close()
        proc.terminate()
        proc.wait()
    late = run.lateness
    work = late + run.read_time + run.solve_time           # from the tick to the command
    return {"run": run, "late_med": np.median(late), "late_p99": np.percentile(late, 99),
            "read_med": np.median(run.read_time), "solve_med": np.median(run.solve_time),
            "misses": int(np.sum(work > DT)), "samples": run.samples,
            "work_med": np.median(work), "work_p99": np.percentile(work, 99)}


def main():
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    print(f"rig runner, LQG at 100 Hz over UDP to a simulated rig in another process, "
          f"{duration:g} s per run")
    print(machine().note)
    for realtime in (False, True):
        r = one_run(duration, realtime)
        run = r["run"]
        prio = ("real-time priority" if run.realtime else
                "normal priority" + (" (real-time refused)" if realtime else ""))
        print(f"{prio}: {run.ended}; {len(run.t)} samples of {r['samples']}; lateness median "
              f"{1e6 * r['late_med']:.1f} us, 99th percentile {1e6 * r['late_p99']:.1f} us; "
              f"round trip median {1e3 * r['read_med']:.3f} ms; solve median "
              f"{1e3 * r['solve_med']:.3f} ms; tick to command median "
              f"{1e3 * r['work_med']:.3f} ms, 99th percentile {1e3 * r['work_p99']:.3f} ms; "
              f"ticks skipped {run.overruns}; deadline misses "
              f"{r['misses']}; no measurement {run.missed}; dropped {dict(run.dropped)}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on "
          f"{os.cpu_count()} cores")


if __name__ == "__main__":
    main()
