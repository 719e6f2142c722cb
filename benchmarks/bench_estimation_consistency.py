"""Benchmark: what the default measurement model on quantised encoders costs and buys.

For each plant (the paper's without its dry friction, the CTMS pendulum, the CTMS pendulum
without its viscous friction, the paper's as published) and :data:`plant.ENCODERS` at
``dt = 10 ms``, the steady-state Kalman filter with the quantisation taken as white noise
(``RN = diag(q^2 / 12)``), the default model (its variances inflated, see
:mod:`controllers.estimators.kalman`) and an over-confident filter (the default ``RN / 4``):
the inflation factors ``k``, the NEES of the KF and the EKF with its 95 % band
(:func:`consistency`: the time average of ``e^T P^-1 e`` over every sample of a closed loop
driven by the filter's own force noise, the LQR on the estimate, counted from the end of the
filter's start-up, :func:`start_up`), the share of samples beyond the 95 % bound of
chi-square(4), and the LQG loop's phase margin (degrees, at the plant input;
:func:`analysis.margins`); then the tuned model's test repeated over eight seeds of the force
noise (:func:`seed_rows`). Results, not timings: they are the same on any machine.
Run: ``python benchmarks/bench_estimation_consistency.py``.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import chi2

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import margins  # noqa: E402
from controllers import LQG, LQR, ExtendedKalmanFilter, KalmanFilter  # noqa: E402
from controllers.estimators.kalman import consistent_noise  # noqa: E402
from plant import CTMS, ENCODERS, PAPER, CartPole, Simulator, discretize, linearize  # noqa: E402

DT = 0.01
N_SAMPLES = 20_000
#: NEES share (1 % of the mean 4) below which the start-up error has decayed.
START_UP_NEES = 0.04
C = np.eye(4)[[0, 2]]
WHITE = np.diag([q * q / 12.0 for q in ENCODERS.resolution])
PLANTS = {"PAPER, mu = 0": replace(PAPER, mu=0.0), "CTMS": CTMS,
          "CTMS, b = 0": replace(CTMS, b=0.0), "PAPER": PAPER}
#: The measurement models compared: ``model -> RN`` from the plant and the default filter's
#: ``RN``; "consistent" is tuned on the loop of :func:`closed_loop` (the discrete LQR),
#: :func:`controllers.estimators.kalman.consistent_noise`.
MODELS = {"white": lambda plant, default: WHITE, "default": lambda plant, default: default,
          "RN / 4": lambda plant, default: default / 4.0,
          "consistent": lambda plant, default: consistent_noise(plant, ENCODERS, DT)[1]}
#: Seeds of the force noise over which :func:`seed_rows` repeats the consistent model's test,
#: on these (frictionless) plants, for these filters.
SEEDS = tuple(range(8))
SEED_PLANTS = ("PAPER, mu = 0", "CTMS, b = 0")
SEED_FILTERS = (("KF", KalmanFilter), ("EKF", ExtendedKalmanFilter))


def start_up(plant, rn, e0):
    """Samples until the first sample's error has decayed out of the NEES.

    The filters are steady-state: their covariance is that of the error once the initial
    estimate is forgotten. Under the steady-state KF's error dynamics ``(I - M C) Ad`` (on the
    ZOH linearisation) the first sample's error ``e0`` contributes ``e_n^T P^-1 e_n`` at
    sample ``n`` with ``e_n = ((I - M C) Ad)^n e0``; the start-up ends where that share is
    below :data:`START_UP_NEES`.

    Parameters
    ----------
    plant : plant.CartPole
    rn : ndarray or None
        The filter's measurement covariance (None: the default).
    e0 : array_like
        The first sample's error, true state minus estimate.

    Returns
    -------
    int
        The number of samples of the start-up.
    """
    kf = KalmanFilter(plant, ENCODERS, DT, RN=rn)
    ad = np.asarray(discretize(linearize(plant), DT).A, dtype=float)
    phi = (np.eye(4) - kf.M @ C) @ ad
    P = kf.P - kf.M @ C @ kf.P
    e, n = np.asarray(e0, dtype=float), 0
    while float(e @ np.linalg.solve(P, e)) > START_UP_NEES:
        e, n = phi @ e, n + 1
    return n


def closed_loop(plant, est, seed=0, n=N_SAMPLES):
    """The closed loop every NEES of this benchmark is measured on, sample by sample.

    A loop at :data:`DT` (the discrete LQR on the estimate) on ``plant`` read by
    :data:`plant.ENCODERS`, RK4, from ``theta = 0.02`` rad with the estimate at rest at the
    origin, driven by the filter's own held force noise ``QN`` (seeded).

    Parameters
    ----------
    plant : plant.CartPole
    est : KalmanFilter or ExtendedKalmanFilter
        Built on ``plant``, ``ENCODERS`` and :data:`DT`.
    seed : int
        Seed of the force noise.
    n : int
        Samples of the run.

    Returns
    -------
    (ndarray, ndarray, ndarray, ndarray)
        Per sample: the true state (n, 4), the estimate (n, 4), the measured outputs
        ``(x, theta)`` (n, 2) and the covariance of the corrected estimate (n, 4, 4): the
        KF's ``(I - M C) P``, the EKF's own.
    """
    K = np.asarray(LQR(plant, dt=DT).K)[0]
    sim = Simulator(plant, DT, "rk4")
    rng = np.random.default_rng(seed)
    s = sim.reset([0.0, 0.0, 0.02, 0.0])
    est.reset()
    sd = math.sqrt(float(np.asarray(est.QN)[0, 0]))
    steady = isinstance(est, KalmanFilter)
    P_kf = est.P - est.M @ C @ est.P if steady else None
    u, states, estimates, outputs, covs = 0.0, [], [], [], []
    for k in range(n):
        y = ENCODERS.measure(k * DT, s)
        xh = est.update(k * DT, y, u)
        states.append(s)
        estimates.append(xh)
        outputs.append(y[[0, 2]])
        covs.append(P_kf if steady else est.P)
        u = float(-K @ xh)
        s = sim.step(u, rng.normal(0.0, sd))
    return np.array(states), np.array(estimates), np.array(outputs), np.array(covs)


def nees_series(plant, est, rn=None, seed=0, n=N_SAMPLES):
    """The NEES ``e^T P^-1 e`` of ``est`` at every sample after its start-up.

    On :func:`closed_loop`; ``P`` is the covariance of the corrected estimate: the KF's
    ``(I - M C) P``, the EKF's own.

    Parameters
    ----------
    plant : plant.CartPole
    est : KalmanFilter or ExtendedKalmanFilter
        Built on ``plant``, ``ENCODERS`` and :data:`DT`.
    rn : ndarray or None
        ``est``'s measurement covariance as given to it (None: the default), for
        :func:`start_up`.
    seed : int
        Seed of the force noise.
    n : int
        Samples of the run, the start-up included.

    Returns
    -------
    (ndarray, int)
        The NEES series and the start-up's length in samples.
    """
    states, estimates, _, covs = closed_loop(plant, est, seed, n)
    errors = states - estimates
    skip = start_up(plant, rn, errors[0])
    out = [float(e @ np.linalg.solve(P, e)) for e, P in zip(errors[skip:], covs[skip:])]
    return np.array(out), skip


def autocorrelation_time(series):
    """The integrated autocorrelation time ``tau = 1 + 2 sum_k rho_k`` of a series.

    Geyer's initial monotone sequence estimator (C. J. Geyer, "Practical Markov chain Monte
    Carlo", Statistical Science 7(4), 1992, sec. 3.3): the sums of adjacent pairs of sample
    autocorrelations ``Gamma_m = rho_2m + rho_2m+1`` are positive and decreasing for a
    stationary series, so the sum stops at the first that is not positive and each is
    capped by the one before; ``tau = 2 sum_m Gamma_m - 1``. The mean of ``n`` samples then
    has the variance of ``n / tau`` independent ones. 1 for white noise, ``(1 + a) / (1 - a)``
    for an AR(1) series of coefficient ``a``.

    Parameters
    ----------
    series : array_like
        One-dimensional, at least 4 samples, not constant.

    Returns
    -------
    float
    """
    x = np.asarray(series, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"series: a one-dimensional series of at least 4 samples, got "
                         f"shape {x.shape}")
    x = x - x.mean()
    n = x.size
    spectrum = np.fft.rfft(x, 2 * n)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), 2 * n)[:n]
    if not acov[0] > 0.0:
        raise ValueError("series: a constant series has no autocorrelation")
    rho = acov / acov[0]
    pairs = rho[: n - n % 2].reshape(-1, 2).sum(axis=1)
    stop = int(np.argmax(pairs <= 0.0)) if np.any(pairs <= 0.0) else pairs.size
    return float(2.0 * np.minimum.accumulate(pairs[:stop]).sum() - 1.0)


@dataclass(frozen=True)
class Consistency:
    """The time-averaged NEES of a series and its 95 % band.

    Attributes
    ----------
    mean : float
        The time average of the NEES.
    n : int
        Samples averaged.
    tau : float
        Their integrated autocorrelation time (:func:`autocorrelation_time`).
    n_eff : float
        The effective sample size ``n / tau``.
    lo, hi : float
        The band ``chi2(a, dof n_eff) / n_eff`` at ``a = 0.025, 0.975``.
    beyond : float
        Share of the samples beyond the chi-square(dof) 95 % bound (5 % when consistent).
    """

    mean: float
    n: int
    tau: float
    n_eff: float
    lo: float
    hi: float
    beyond: float

    @property
    def consistent(self) -> bool:
        """Whether the mean lies in the band."""
        return self.lo <= self.mean <= self.hi


def consistency(series, dof=4, level=0.95) -> Consistency:
    """The time-averaged NEES of ``series`` and the band it lies in for a consistent filter.

    Bar-Shalom's test (Y. Bar-Shalom, X. R. Li, T. Kirubarajan, "Estimation with
    Applications to Tracking and Navigation", Wiley 2001, sec. 5.4.2): for a consistent
    filter the NEES is chi-square with ``dof`` degrees of freedom, so the mean of ``n``
    independent samples times ``n`` is chi-square with ``dof n``. The samples of one run
    are not independent (the filter's error forgets over tens of samples), so ``n`` is the
    effective sample size ``n / tau`` of the series' own autocorrelation
    (:func:`autocorrelation_time`).

    Parameters
    ----------
    series : array_like
        NEES samples, one a sample period.
    dof : int
        Degrees of freedom (the number of states).
    level : float
        Two-sided probability of the band, in (0, 1).

    Returns
    -------
    Consistency
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: a probability in (0, 1), got {level!r}")
    x = np.asarray(series, dtype=float)
    tau = autocorrelation_time(x)
    n_eff = x.size / tau
    a = (1.0 - level) / 2.0
    return Consistency(float(x.mean()), int(x.size), tau, n_eff,
                       float(chi2.ppf(a, dof * n_eff) / n_eff),
                       float(chi2.ppf(1.0 - a, dof * n_eff) / n_eff),
                       float(np.mean(x > chi2.ppf(level, dof))))


@dataclass(frozen=True)
class Row:
    """One line of the table: a plant and a measurement model.

    Attributes
    ----------
    plant : str
        Name of the plant (a key of :data:`PLANTS`).
    model : str
        The measurement model (a key of :data:`MODELS`).
    k : tuple of float
        ``RN``'s diagonal over the white model's, per output (x, theta).
    phase_margin : float
        Of ``LQG(plant, RN=...)``, degrees.
    start_up : float or None
        The KF's start-up in seconds (None where the NEES is not measured).
    kf, ekf : Consistency or None
        The filters' NEES (None on a plant with dry friction: not a Gaussian model).
    """

    plant: str
    model: str
    k: tuple
    phase_margin: float
    start_up: float | None
    kf: Consistency | None
    ekf: Consistency | None


def rows(plants=PLANTS, models=MODELS) -> list:
    """Run every plant and model of the table.

    Parameters
    ----------
    plants : mapping of str to plant.PlantParams
    models : mapping of str to callable
        ``model -> RN`` from the plant and the default filter's ``RN``.

    Returns
    -------
    list of Row
    """
    out = []
    for name, params in plants.items():
        plant = CartPole(params)
        frictionless = params.friction == "none" or params.mu == 0.0
        default = KalmanFilter(plant, ENCODERS, DT).RN
        for model, make_rn in models.items():
            if not frictionless and model == "RN / 4":
                continue
            rn = make_rn(plant, default)
            kf = KalmanFilter(plant, ENCODERS, DT, RN=rn)
            k = tuple(float(v) for v in np.diag(kf.RN) / np.diag(WHITE))
            pm = margins(plant, LQG(plant, RN=rn)).phase_margin
            if frictionless:
                series, skip = nees_series(plant, kf, rn)
                ekf = ExtendedKalmanFilter(plant, ENCODERS, DT, RN=rn)
                out.append(Row(name, model, k, pm, skip * DT, consistency(series),
                               consistency(nees_series(plant, ekf, rn)[0])))
            else:
                out.append(Row(name, model, k, pm, None, None, None))
    return out


def table(table_rows) -> str:
    """The table as the benchmark prints it.

    Parameters
    ----------
    table_rows : iterable of Row
    """
    lines = [f"{'plant':<15} {'model':<10} {'k_x':>5} {'k_theta':>7} {'start':>6} "
             f"{'NEES KF':>7} {'n_eff':>5} {'band':>9} {'EKF':>6} {'n_eff':>5} {'band':>9} "
             f"{'KF > 95%':>8} {'PM LQG':>6}"]
    for r in table_rows:
        head = f"{r.plant:<15} {r.model:<10} {r.k[0]:>5.2f} {r.k[1]:>7.2f}"
        if r.kf is None:
            lines.append(f"{head} {'(dry friction: not a Gaussian model)':^73} "
                         f"{r.phase_margin:>6.1f}")
            continue
        cols = [f"{r.start_up:>5.2f}s"]
        for c in (r.kf, r.ekf):
            cols.append(f"{c.mean:>{7 if c is r.kf else 6}.2f} {c.n_eff:>5.0f} "
                        f"{c.lo:.2f}-{c.hi:.2f}")
        cols.append(f"{r.kf.beyond:>8.1%}")
        lines.append(f"{head} {' '.join(cols)} {r.phase_margin:>6.1f}")
    return "\n".join(lines)


def seed_rows(plants=SEED_PLANTS, seeds=SEEDS) -> dict:
    """The consistent model's test repeated over the force noise's seeds.

    A consistent filter's mean lies in its 95 % band on about 95 % of the seeds; a
    conservative or over-confident one on fewer, its means on one side of 4.

    Parameters
    ----------
    plants : sequence of str
        Keys of :data:`PLANTS` (frictionless).
    seeds : sequence of int

    Returns
    -------
    dict
        ``(plant, filter) -> list of Consistency``, one a seed; filter "KF" or "EKF".
    """
    out = {}
    for name in plants:
        plant = CartPole(PLANTS[name])
        rn = MODELS["consistent"](plant, None)
        for label, make in SEED_FILTERS:
            out[(name, label)] = [consistency(nees_series(plant, make(plant, ENCODERS, DT,
                                                                       RN=rn), rn, seed)[0])
                                  for seed in seeds]
    return out


def seed_table(results) -> str:
    """:func:`seed_rows` as the benchmark prints it: per plant and filter, the mean NEES of
    each seed, how many lie in their band, and the mean of the means.

    Parameters
    ----------
    results : dict
        As :func:`seed_rows` returns.
    """
    lines = []
    for (name, label), cs in results.items():
        means = " ".join(f"{c.mean:.2f}" for c in cs)
        inside = sum(c.consistent for c in cs)
        lines.append(f"{name:<15} {label:<3} {means}  in band {inside}/{len(cs)}  "
                     f"mean {np.mean([c.mean for c in cs]):.3f}")
    return "\n".join(lines)


def main():
    """Print the tables."""
    print(f"ENCODERS, dt = {DT * 1e3:g} ms, {N_SAMPLES} samples (NEES: every sample after "
          f"the start-up; band: 95 %, n_eff effective samples)")
    print(table(rows()), flush=True)
    print(f"\nThe consistent model over the force noise's seeds {SEEDS[0]}-{SEEDS[-1]} "
          f"(mean NEES per seed):")
    print(seed_table(seed_rows()), flush=True)


if __name__ == "__main__":
    main()
