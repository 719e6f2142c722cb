"""Benchmark: one 15 s paper rollout (15 000 steps, PID) through each path.

References, measured in the same process:

* a plain-Python transcription of the paper's loop (REPRODUCTION.md), once with the ``math``
  module and once with numpy's scalar functions as the paper's published code uses them, the
  reference of the generic path (:func:`analysis.simulate` with a PID object);
* a hand-specialised compiled kernel (:func:`hand_kernel`): the same loop written for exactly
  this case (the paper's plant and update scheme, the paper's PID, no law seam, no options),
  keeping what the fused path keeps with ``record=False`` (its statistics vector), the
  reference of the fused path.

All are checked to reproduce the fast path's RMSE to the bit.

Run: ``python benchmarks/bench_rollout.py [--repeats N]``. Prints medians and ratios.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import statistics
import time

import numba
import numpy as np

from analysis import BatchSettings, simulate, simulate_pid_batch
from controllers import PID
from plant import PAPER, CartPole

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.reference import paper_loop  # noqa: E402  (the plain-Python reference loop)

GAINS = (-308.08, -63.55, -94.96)
S0 = (0.0, 0.0, math.pi / 4, 0.0)


@numba.njit(cache=True)
def latency_floor(n):
    """A dependent chain of one sin, one cos and one division per step: the least any
    compiled rollout of these equations can take per step on this CPU."""
    a = 0.1
    acc = 0.0
    for _ in range(n):
        acc += np.sin(a) / (1.5 + np.cos(a))
        a += 1e-7 * acc
    return acc


@numba.njit(cache=True)
def hand_kernel(kp, ki, kd, theta0, n, dt, tail_from, stats, sq, ab):
    """The paper's loop on its plant with its PID, compiled as one would write it by hand.

    Keeps what the fused kernel keeps without arrays: ``theta^2`` and ``|theta|`` per step
    (``sq``, ``ab``: summed with ``np.sum`` by the caller, numpy's pairwise order), the sums
    of ``t |theta|`` and ``u^2``, max ``|u|``, max ``|x|``, the largest wrapped ``|theta|``
    from state ``tail_from`` on, the last state outside the 2 % band and the final state."""
    M = m = 5.0
    L, mu, g = 1.0, 0.3, 9.8
    fric = mu * g * (M + m)
    pi = math.pi
    x = xv = xa = 0.0
    th, tv, ta = theta0, 0.0, 0.0
    integ = prev = 0.0
    sum_tabs = sum_u2 = max_u = max_x = tail_max = 0.0
    thr = 0.02 * abs(theta0)
    last_out = 0 if abs(theta0) > thr else -1
    for k in range(n):
        e = th + pi
        e = e - pi if 0.0 <= e < 2 * pi else e % (2 * pi) - pi
        deriv = (e - prev) / dt
        integ += dt * e
        prev = e
        u = kp * e + ki * integ + kd * deriv
        u = -500.0 if u < -500.0 else (500.0 if u > 500.0 else u)
        if fric > abs(u):
            f = 0.0
        elif u > 0:
            f = u - fric
        else:
            f = u + fric
        nx, nxv = x + xv * dt + 0.5 * xa * (dt * dt), xv + xa * dt
        nth, ntv = th + tv * dt + 0.5 * ta * (dt * dt), tv + ta * dt
        sn, cs = math.sin(th), math.cos(th)
        A, B, C = M + m, -m * L * cs, m * L * (tv * tv) * sn - f
        D, E, F = -cs, L, -g * sn
        xa = (F * B - C * E) / (A * E - D * B)
        ta = -(C + A * xa) / B
        x, xv, th, tv = nx, nxv, nth, ntv
        a = abs(th)
        sq[k] = th * th
        ab[k] = a
        sum_tabs += (k + 1) * dt * a
        sum_u2 += u * u
        max_u = max(max_u, abs(u))
        max_x = max(max_x, abs(x))
        if a > thr:
            last_out = k + 1
        if k + 1 >= tail_from:
            w = th + pi
            w = abs(w - pi if 0.0 <= w < 2 * pi else w % (2 * pi) - pi)
            tail_max = max(tail_max, w)
    stats[0] = sum_tabs
    stats[1] = sum_u2
    stats[2] = max_u
    stats[3] = max_x
    stats[4] = tail_max
    stats[5] = last_out
    stats[6] = x
    stats[7] = xv
    stats[8] = th
    stats[9] = tv


def hand_rollout(gains, n=15000, dt=1e-3):
    """:func:`hand_kernel` on the paper's run; returns ``(RMSE, stats)``."""
    stats = np.empty(10)
    sq = np.empty(n)
    ab = np.empty(n)
    hand_kernel(gains[0], gains[1], gains[2], S0[2], n, dt, n - 1000 + 1, stats, sq, ab)
    return math.sqrt(np.sum(sq) / n), np.sum(ab), stats


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="timed runs of each slow path")
    args = ap.parse_args(argv)
    plant = CartPole(PAPER)

    # warm up (compile or load the cached kernels)
    fast = simulate_pid_batch(plant, GAINS, S0, settings=BatchSettings(record=False))
    simulate(plant, PID(*GAINS), S0, 15.0)
    rmse_fast = float(fast.rmse[0])
    rmse_math = math.sqrt(np.mean(np.square(paper_loop(*GAINS)[0])))
    rmse_np = math.sqrt(np.mean(np.square(paper_loop(*GAINS, sin=np.sin, cos=np.cos)[0])))
    print(f"RMSE: fast path {rmse_fast:.12f}, plain loop (math) {rmse_math:.12f}, "
          f"plain loop (numpy scalars) {rmse_np:.12f}")
    assert rmse_fast == rmse_math, "the fast path must reproduce the paper's loop exactly"
    rmse_hand, sum_abs_hand, hand_stats = hand_rollout(GAINS)
    print(f"RMSE: hand-specialised kernel {rmse_hand:.12f}")
    assert rmse_hand == rmse_fast, "the hand kernel must reproduce the fast path exactly"
    assert sum_abs_hand == fast.sums["abs"][0]
    assert np.array_equal(hand_stats[6:], fast.final_state[0])
    assert hand_stats[4] == fast.tail_max_abs_theta[0] and hand_stats[3] == fast.max_abs_x[0]

    gains = np.random.default_rng(0).uniform([-400, -100, -150], [-250, -10, -50], (256, 3))
    simulate_pid_batch(plant, gains, S0, settings=BatchSettings(record=False))
    latency_floor(10)
    paths = {
        "latency floor: sin+cos+div chain, 15 000 steps": (lambda: latency_floor(15000), 20),
        "hand-specialised kernel (fused reference)": (lambda: hand_rollout(GAINS), 20),
        "plain-Python loop, math module (reference)": (lambda: paper_loop(*GAINS), 1),
        "plain-Python loop, numpy scalar sin/cos":
            (lambda: paper_loop(*GAINS, sin=np.sin, cos=np.cos), 1),
        "fast path, 1 rollout, no arrays kept":
            (lambda: simulate_pid_batch(plant, GAINS, S0,
                                        settings=BatchSettings(record=False)), 20),
        "fast path, 1 rollout, arrays kept":
            (lambda: simulate_pid_batch(plant, GAINS, S0,
                                        settings=BatchSettings(record=True)), 20),
        "fast path, 256-rollout batch, per rollout":
            (lambda: simulate_pid_batch(plant, gains, S0,
                                        settings=BatchSettings(record=False)), 1),
        "fast path, 256-rollout batch, serial, per rollout":
            (lambda: simulate_pid_batch(plant, gains, S0,
                                        settings=BatchSettings(record=False, parallel=False)), 1),
        "hand kernel, the same 256 rows, per rollout":
            (lambda: [hand_rollout(g) for g in gains], 1),
        "generic path (PID object), info recorded":
            (lambda: simulate(plant, PID(*GAINS), S0, 15.0), 1),
        "generic path (PID object), no info":
            (lambda: simulate(plant, PID(*GAINS), S0, 15.0, record_info=False), 1),
    }
    per_call = {"fast path, 256-rollout batch, per rollout": 256,
                "fast path, 256-rollout batch, serial, per rollout": 256,
                "hand kernel, the same 256 rows, per rollout": 256}
    # interleaved rounds: every path runs in every round, so all see the same machine load;
    # a round's ratios are paired, and the medians over rounds are reported
    times = {name: [] for name in paths}
    for _ in range(args.repeats):
        for name, (fn, inner) in paths.items():
            times[name].append(median_time(fn, inner) / per_call.get(name, 1))
    ref = times["plain-Python loop, math module (reference)"]
    ref_np = times["plain-Python loop, numpy scalar sin/cos"]
    print(f"\n15 s paper rollout (15 000 steps): medians over {args.repeats} interleaved "
          f"rounds; ratios are medians of the per-round ratios")
    print(f"{'path':52s} {'median':>10s} {'min':>10s} {'vs math loop':>13s} "
          f"{'vs numpy loop':>14s}")
    for name, ts in times.items():
        r_math = statistics.median(a / b for a, b in zip(ref, ts))
        r_np = statistics.median(a / b for a, b in zip(ref_np, ts))
        print(f"{name:52s} {statistics.median(ts) * 1e3:7.3f} ms {min(ts) * 1e3:7.3f} ms "
              f"{r_math:12.1f}x {r_np:13.1f}x")


    def ratio(num, den):
        return statistics.median(a / b for a, b in zip(times[num], times[den]))

    print("\nTargets (median of per-round ratios, lower is better):")
    hand1 = "hand-specialised kernel (fused reference)"
    for name in ("fast path, 1 rollout, no arrays kept", "fast path, 1 rollout, arrays kept"):
        print(f"  {name:50s} / hand kernel: {ratio(name, hand1):5.2f}x"
              + ("   (target <= 1.5x)" if "no arrays" in name else ""))
    for name in ("fast path, 256-rollout batch, serial, per rollout",
                 "fast path, 256-rollout batch, per rollout"):
        print(f"  {name:50s} / hand kernel on the same rows: "
              f"{ratio(name, 'hand kernel, the same 256 rows, per rollout'):5.2f}x")
    for name in ("generic path (PID object), no info", "generic path (PID object), info recorded"):
        r = ratio(name, "plain-Python loop, math module (reference)")
        print(f"  {name:50s} / math loop:   {r:5.2f}x   (target <= 2x)")


if __name__ == "__main__":
    main()
