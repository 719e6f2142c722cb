"""Benchmark: the cost of one estimator update beside the controller call it feeds.

Measured on the paper's plant at dt = 10 ms from the encoders (x and theta), along a recorded
closed loop (the LQG from theta0 = 0.3, so every update sees a realistic measurement and
command): the median wall time of

* one ``LQR`` call (discrete, the state given);
* one ``KalmanFilter.update`` (steady-state gain, filter form);
* one ``ExtendedKalmanFilter.update`` (the plant's CasADi RK4 step and Jacobians, covariance
  propagated, Joseph-form correction);
* one ``LQG`` call (the filter and the LQR, as the harness calls it);

each the median of ``REPEATS`` interleaved passes over the recorded samples, in
microseconds, and their ratios to the LQR call. Then a Monte Carlo over ``MC_SAMPLES`` sampled plants
(:func:`analysis.robustness.sampled.monte_carlo`, the paper's scenario) of the LQG and of the
discrete LQR at the same sample time, both in the fused kernel (LQG through its compiled
law), as a ratio of median wall times over ``MC_REPEATS`` interleaved runs. The kernel has no sensor stage yet, so the filter there reads x
and theta from the exact state. Run: ``python benchmarks/bench_estimation.py``.
"""
from __future__ import annotations

import functools
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from controllers import LQG, LQR, ExtendedKalmanFilter, KalmanFilter  # noqa: E402
from plant import ENCODERS, PAPER, CartPole, Simulator  # noqa: E402

PLANT = CartPole(PAPER)
DT = 0.01
T_FINAL = 5.0
REPEATS = 15
MC_SAMPLES = 1000
MC_REPEATS = 3


def record():
    """Measurements, true states and commands of an LQG closed loop from encoders."""
    sim = Simulator(PLANT, 1e-3, "paper")
    s = sim.reset([0.0, 0.0, 0.3, 0.0])
    lqg = LQG(PLANT)
    lqg.reset()
    ys, xs, us = [], [], []
    every = int(round(DT / 1e-3))
    u = 0.0
    for k in range(int(round(T_FINAL / 1e-3))):
        if k % every == 0:
            y = ENCODERS.measure(k * 1e-3, s)
            u = lqg(k * 1e-3, y)
            ys.append(y)
            xs.append(s.copy())
            us.append(u)
        s = sim.step(u)
    return ys, xs, us


def per_call(fns, n) -> list:
    """Per function, the median over REPEATS of the mean time (us) of one pass of ``n``
    calls; the functions take turns in every repeat, so a shared machine's load shifts hit
    them alike."""
    out = [[] for _ in fns]
    for _ in range(REPEATS):
        for times, fn in zip(out, fns):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) / n * 1e6)
    return [float(np.median(t)) for t in out]


def main():
    ys, xs, us = record()
    n = len(ys)
    lqr = LQR(PLANT, dt=DT)
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    ekf = ExtendedKalmanFilter(PLANT, ENCODERS, DT)
    lqg = LQG(PLANT)
    prev = [0.0] + us[:-1]

    def run_lqr():
        for k in range(n):
            lqr(k * DT, xs[k])

    def run_filter(est):
        def go():
            est.reset()
            for k in range(n):
                est.update(k * DT, ys[k], prev[k])
        return go

    def run_lqg():
        lqg.reset()
        for k in range(n):
            lqg(k * DT, ys[k])

    fns = {"LQR call (reference)": run_lqr, "KalmanFilter.update": run_filter(kf),
           "ExtendedKalmanFilter.update": run_filter(ekf), "LQG call (KF + LQR)": run_lqg}
    for fn in fns.values():                                          # warm-up
        fn()
    rows = list(zip(fns, per_call(list(fns.values()), n)))
    ref = rows[0][1]
    print(f"One call, median of {REPEATS} passes over {n} recorded samples "
          f"(paper plant, encoders, dt = {DT * 1e3:g} ms)")
    print(f"{'':32s} {'us':>9s} {'x LQR':>8s}")
    for name, us_ in rows:
        print(f"{name:32s} {us_:9.2f} {us_ / ref:8.2f}")
    print(f"EKF / KF update: {rows[2][1] / rows[1][1]:.2f}")
    monte_carlo_ratio()


def monte_carlo_ratio():
    """Wall time and success rate of the fused Monte Carlo, LQG against LQR."""
    from analysis.robustness.sampled import monte_carlo

    factories = {"LQR dt=10 ms": functools.partial(LQR, dt=DT), "LQG": LQG,
                 "LQR-fc dt=10 ms": functools.partial(LQR, dt=DT, friction_compensation=True),
                 "LQG-fc": functools.partial(LQG, friction_compensation=True)}
    print(f"\nMonte Carlo over {MC_SAMPLES} sampled plants (spread 0.2, the paper's scenario, "
          "fused kernel, exact state: the kernel has no sensor stage yet)")
    times = {name: [] for name in factories}
    rate = {}
    for name, make in factories.items():
        monte_carlo({name: make}, PLANT, 2, progress=False)          # compile, warm
    for _ in range(MC_REPEATS):                                       # interleaved
        for name, make in factories.items():
            t0 = time.perf_counter()
            mc = monte_carlo({name: make}, PLANT, MC_SAMPLES, progress=False)
            times[name].append(time.perf_counter() - t0)
            rate[name] = mc.results[name].success.mean()
    times = {name: float(np.median(v)) for name, v in times.items()}
    for name in factories:
        print(f"{name:32s} {times[name]:7.2f} s   success {rate[name]:6.1%}")
    print(f"LQG / LQR wall time: {times['LQG'] / times['LQR dt=10 ms']:.2f}; "
          f"LQG-fc / LQR-fc: {times['LQG-fc'] / times['LQR-fc dt=10 ms']:.2f}")


if __name__ == "__main__":
    main()
