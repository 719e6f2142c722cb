"""Benchmark: what the default measurement model on quantised encoders costs and buys.

For each plant (the paper's without its dry friction, the CTMS pendulum, the CTMS pendulum
without its viscous friction, the paper's as published) and :data:`plant.ENCODERS` at
``dt = 10 ms``, the steady-state Kalman filter with the quantisation taken as white noise
(``RN = diag(q^2 / 12)``) beside the default model (its variances inflated, see
:mod:`controllers.estimators.kalman`): the inflation factors ``k``, the NEES of the KF and the EKF
(mean of ``e^T P^-1 e`` over ``N_SAMPLES`` samples of a closed loop driven by the filter's own
force noise, the LQR on the estimate; every ``EVERY``-th sample after the filter's start-up,
:func:`start_up`,
with the chi-square 95 % band of that count; 4 is consistent), the share of samples beyond
the 95 % bound of chi-square(4), and the LQG loop's phase margin (degrees, at the plant
input; :func:`analysis.margins`). Results, not timings: they are the same on any machine.
Run: ``python benchmarks/bench_estimation_consistency.py``.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import replace

import numpy as np
from scipy.stats import chi2

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import margins  # noqa: E402
from controllers import LQG, LQR, ExtendedKalmanFilter, KalmanFilter  # noqa: E402
from plant import CTMS, ENCODERS, PAPER, CartPole, Simulator, discretize, linearize  # noqa: E402

DT = 0.01
N_SAMPLES = 20_000
EVERY = 50
#: NEES share (1 % of the mean 4) below which the start-up error has decayed.
START_UP_NEES = 0.04
C = np.eye(4)[[0, 2]]
WHITE = np.diag([q * q / 12.0 for q in ENCODERS.resolution])
PLANTS = {"PAPER, mu = 0": replace(PAPER, mu=0.0), "CTMS": CTMS,
          "CTMS, b = 0": replace(CTMS, b=0.0), "PAPER": PAPER}


def start_up(plant, rn, e0):
    """Samples until the first sample's error ``e0`` has decayed to a NEES share below
    :data:`START_UP_NEES` under the steady-state KF's error dynamics ``(I - M C) Ad`` (the
    steady-state covariance is not that of the filter's first seconds)."""
    kf = KalmanFilter(plant, ENCODERS, DT, RN=rn)
    ad = np.asarray(discretize(linearize(plant), DT).A, dtype=float)
    phi = (np.eye(4) - kf.M @ C) @ ad
    P = kf.P - kf.M @ C @ kf.P
    e, n = np.asarray(e0, dtype=float), 0
    while float(e @ np.linalg.solve(P, e)) > START_UP_NEES:
        e, n = phi @ e, n + 1
    return n


def nees(plant, est, rn, seed=0):
    """(mean NEES of every EVERY-th sample after the start-up, its count, share of those
    samples beyond the chi-square(4) 95 % bound, the start-up's samples)."""
    K = np.asarray(LQR(plant, dt=DT).K)[0]
    sim = Simulator(plant, DT, "rk4")
    rng = np.random.default_rng(seed)
    s = sim.reset([0.0, 0.0, 0.02, 0.0])
    est.reset()
    sd = math.sqrt(float(np.asarray(est.QN)[0, 0]))
    u, out, skip = 0.0, [], None
    for k in range(N_SAMPLES):
        xh = est.update(k * DT, ENCODERS.measure(k * DT, s), u)
        if skip is None:
            skip = start_up(plant, rn, s - xh)
        if k >= skip:
            P = est.P - est.M @ C @ est.P if isinstance(est, KalmanFilter) else est.P
            e = s - xh
            out.append(float(e @ np.linalg.solve(P, e)))
        u = float(-K @ xh)
        s = sim.step(u, rng.normal(0.0, sd))
    out = np.array(out)
    sub = out[::EVERY]
    return sub.mean(), sub.size, float(np.mean(out > chi2.ppf(0.95, 4))), skip


def main():
    print(f"ENCODERS, dt = {DT * 1e3:g} ms, {N_SAMPLES} samples (NEES: every {EVERY}th after "
          f"the start-up)")
    print(f"{'plant':<15} {'model':<8} {'k_x':>6} {'k_theta':>8} {'start':>6} {'NEES KF':>8} "
          f"{'EKF':>6} {'band':>12} {'KF > 95%':>9} {'PM LQG':>7}")
    for name, params in PLANTS.items():
        plant = CartPole(params)
        frictionless = params.friction == "none" or params.mu == 0.0
        for model, rn in (("white", WHITE), ("default", None)):
            kf = KalmanFilter(plant, ENCODERS, DT, RN=rn)
            k = (np.diag(kf.RN)) / np.diag(WHITE)
            pm = margins(plant, LQG(plant, RN=rn)).phase_margin
            if frictionless:
                m_kf, n, beyond, skip = nees(plant, kf, rn)
                m_ekf = nees(plant, ExtendedKalmanFilter(plant, ENCODERS, DT, RN=rn), rn)[0]
                lo, hi = chi2.ppf(0.025, 4 * n) / n, chi2.ppf(0.975, 4 * n) / n
                cols = (f"{skip * DT:>5.2f}s {m_kf:>8.2f} {m_ekf:>6.2f} {lo:>5.2f}-{hi:<6.2f} "
                        f"{beyond:>8.1%}")
            else:
                cols = f"{'(dry friction: not a Gaussian model)':>45}"
            print(f"{name:<15} {model:<8} {k[0]:>6.2f} {k[1]:>8.2f} {cols} {pm:>6.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
