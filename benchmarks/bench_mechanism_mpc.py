"""Benchmark: the MPC on the double pendulum on a cart (issue 25's numbers).

The problem: :func:`plant.mechanisms.double_cart_pole` (default parameters, no force limit,
so the MPC's plan has no force bound either: :func:`controllers.mpc.controller.default_force_limit`),
the default weights (:func:`controllers.lqr.default_weights`), N = 20 samples of 20 ms, one
RK4 substep per sample, a 10 s closed loop from 0.1 rad on both links (plant at 1 ms, RK4,
:func:`analysis.simulate`). Targets: the RTI with generated code at most 1 ms per call
(median) and its feedback phase (the QP after the measurement) at most 0.1 ms (median).

Timed, interleaved over :data:`ROUNDS` rounds (each round runs every controller's closed
loop once; the machine is shared and noisy): per controller call, the wall time
(``time.perf_counter``) and this thread's CPU time (``time.thread_time``, which a preempted
call is not charged for) of the whole ``__call__``, and the RTI's feedback phase from its
``last_info["feedback_time"]`` (wall; for the SQP, its whole solve). Beside the target, the same RTI without generated code
and the SQP (iterated to convergence), and the cold start (construction with an empty code
cache, and again with it filled). The load average is printed: on a loaded machine the wall
medians are upper bounds, the CPU medians are the code's own cost.

Run: ``python benchmarks/bench_mechanism_mpc.py [--rounds R] [--t-final S]``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import simulate  # noqa: E402
from controllers import MPC, MPCSettings  # noqa: E402
from plant.mechanisms import double_cart_pole  # noqa: E402
from timing import Timed, empty_result_cache  # noqa: E402

PLANT = double_cart_pole()
S0 = (0.0, 0.0, 0.1, 0.0, 0.1, 0.0)
N, DT = 20, 0.02
T_FINAL = 10.0
ROUNDS = 5
#: The issue's targets (s): a whole call, and the feedback phase, median.
CALL_TARGET, FEEDBACK_TARGET = 1e-3, 1e-4


def build(**settings):
    """``(seconds to construct, the MPC)``."""
    t0 = time.perf_counter()
    mpc = MPC(PLANT, N, DT, settings=MPCSettings(**settings))
    return time.perf_counter() - t0, mpc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--t-final", type=float, default=T_FINAL)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    print(f"double_cart_pole from 0.1 rad on both links, {args.t_final:g} s closed loop, "
          f"N = {N} x {DT * 1e3:g} ms, default weights, plant at 1 ms (RK4); "
          f"{args.rounds} interleaved rounds; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores\n")
    with empty_result_cache():          # the cold compile timed
        _run(args.rounds, args.t_final)


def _run(rounds, t_final):
    colds = {}
    colds["RTI + codegen, empty cache"], _ = build(solver="rti", codegen=True)
    colds["RTI + codegen, warm cache"], rti_c = build(solver="rti", codegen=True)
    colds["RTI"], rti = build(solver="rti")
    colds["SQP"], sqp = build(solver="sqp")
    ctrls = {"RTI + codegen": rti_c, "RTI": rti, "SQP": sqp}
    wall = {k: [] for k in ctrls}
    cpu = {k: [] for k in ctrls}
    fb = {k: [] for k in ctrls}
    runs = {}
    ratio = int(round(DT / 1e-3))
    for _ in range(rounds):
        for name, ctrl in ctrls.items():
            timed = Timed(ctrl)
            tr = simulate(PLANT, timed, S0, t_final, integrator="rk4")
            runs[name] = tr
            wall[name].append(np.array(timed.wall))
            cpu[name].append(np.array(timed.cpu))
            fb[name].append(np.asarray(tr.info["feedback_time"])[::ratio])

    print(f"{'controller':16s} {'call wall ms':>13s} {'p95':>7s} {'call CPU ms':>12s} "
          f"{'feedback ms':>12s} {'p95':>7s}  balanced  solved")
    for name in ctrls:
        w, c, f = (np.concatenate(x[name]) for x in (wall, cpu, fb))
        tr = runs[name]
        rows = [PLANT.state_index(a) for a in PLANT.angles]
        last = tr.s[tr.t >= tr.t[-1] - 1.0][:, rows]
        ok = tr.completed and np.max(np.abs(last)) < 0.01
        solved = float(np.mean(np.asarray(tr.info["solver_status"])[::ratio] == 0.0))
        print(f"{name:16s} {1e3 * np.median(w):13.3f} {1e3 * np.percentile(w, 95):7.3f} "
              f"{1e3 * np.median(c):12.3f} {1e3 * np.median(f):12.4f} "
              f"{1e3 * np.percentile(f, 95):7.4f}  "
              f"{'yes' if ok else 'NO':8s}  {100 * solved:5.1f} %")
    w = np.concatenate(wall["RTI + codegen"])
    c = np.concatenate(cpu["RTI + codegen"])
    f = np.concatenate(fb["RTI + codegen"])
    per_round = [float(np.median(x)) for x in wall["RTI + codegen"]]
    print(f"\nRTI + codegen, per-round call medians (wall): "
          f"{', '.join(f'{1e3 * v:.3f}' for v in per_round)} ms")
    print(f"target: call median <= {1e3 * CALL_TARGET:g} ms: wall {1e3 * np.median(w):.3f} ms "
          f"({'met' if np.median(w) <= CALL_TARGET else 'NOT met'}), CPU "
          f"{1e3 * np.median(c):.3f} ms ({'met' if np.median(c) <= CALL_TARGET else 'NOT met'})")
    print(f"target: feedback median <= {1e3 * FEEDBACK_TARGET:g} ms: "
          f"{1e3 * np.median(f):.4f} ms wall "
          f"({'met' if np.median(f) <= FEEDBACK_TARGET else 'NOT met'})")
    print("\ncold start (construction):")
    for name, t in colds.items():
        print(f"  {name:28s} {t:8.2f} s")


if __name__ == "__main__":
    main()
