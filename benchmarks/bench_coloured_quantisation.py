"""Benchmark: the rod encoder's quantisation as a coloured noise derived from the filter's model.

The default ``RN`` (:mod:`controllers.estimators.kalman`) inflates the rod encoder's
``q^2 / 12`` by the smallest factor at which the filter's predicted variance of theta is at
least ``q^2 / 12``: a bound, and the filters' mean NEES on the encoders is a few per cent
below 4 (:mod:`bench_estimation_consistency`). This benchmark tests the model that would
replace the bound by a calculation, and shows why it does not hold on a balanced rod.

The model. The quantisation error of a signal whose fractional position in its quantum is
uniform, and which moves by a Gaussian increment of ``s`` quanta between two samples, has
the correlation :func:`sawtooth_correlation` (the Fourier series of the sawtooth; B. Widrow
and I. Kollar, *Quantization Noise*, Cambridge University Press 2008). The filter-form
error ``e[n] = (I - M C)(Ad e[n-1] + G w[n-1]) - M v[n]`` is linear in the measurement
noise ``v``, so its steady-state covariance under a stationary ``v`` of any autocovariance
is a sum of Lyapunov solutions (:func:`error_covariance`). The derived factor
(:func:`derived_factor`) is the ``k_theta`` at which the filter's claimed variance of theta
(its corrected covariance, as the NEES reads it) equals that computed variance, with the
increments the filter's own model predicts (:func:`increment_variance`): from a known state,
driven by the process noise alone (``noise``; the smallest increments, the most correlated
error), or with the filter's uncertainty of the state added (``prediction``).

What a run shows (:func:`measured`): on the frictionless plants the rod's angle has a
standard deviation of less than half a quantum and sits near the count's thresholds more
often than a uniform position would (the loop holds it where the count toggles), so the
premise of the model (a uniform fractional position, increments independent of it) does not
hold: the quantisation error's variance is larger than ``q^2 / 12``, and its correlation
falls faster than the sawtooth series gives for the measured increments, dips below zero and
comes back at longer lags. :func:`error_covariance` with the error's *measured*
autocovariance reproduces the filter's measured error covariance (the computation is right;
the model's input is what fails), and the derived factors err on opposite sides on the two
plants. Results, not timings: the same on any machine.
Run: ``python benchmarks/bench_coloured_quantisation.py``.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import brentq

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(1, os.path.dirname(os.path.abspath(__file__)))

from bench_estimation_consistency import C, DT, closed_loop, consistency, nees_series  # noqa: E402
from controllers import ExtendedKalmanFilter, KalmanFilter  # noqa: E402
from controllers.estimators.kalman import steady_state_filter  # noqa: E402
from plant import CTMS, ENCODERS, PAPER, CartPole, discretize, linearize  # noqa: E402

#: Terms of the sawtooth's Fourier series summed (the tail beyond is below 6 / (pi^2 TERMS)).
TERMS = 200
#: Lags of the autocovariance summed: the filter's error forgets within a few hundred samples.
LAGS = 1000
#: The frictionless plants of ``tests/test_estimators.py``'s consistency test.
PLANTS = {"PAPER, mu = 0": replace(PAPER, mu=0.0), "CTMS, b = 0": replace(CTMS, b=0.0)}
#: Lags at which the measured and the model's correlations are printed.
SHOWN_LAGS = (1, 5, 10, 30)
#: The increments of :func:`increment_variance` the derived factors are computed with.
INCREMENTS = ("noise", "prediction")
QUANTA = np.array(ENCODERS.resolution)


def sawtooth_correlation(s, terms=TERMS):
    """Correlation of the quantisation errors of two samples ``s`` quanta apart (Gaussian).

    ``rho(s) = sum_{n>=1} 6 / (pi^2 n^2) exp(-2 pi^2 n^2 s^2)``: the rounding error is the
    sawtooth ``sum_n (-1)^n q / (pi n) sin(2 pi n x / q)``; with a uniform fractional
    position its autocovariance at a shift ``d`` is ``sum_n q^2 / (2 pi^2 n^2) cos(2 pi n
    d / q)``, and the mean of ``cos(a d)`` over ``d ~ N(0, (s q)^2)`` is ``exp(-a^2 (s
    q)^2 / 2)``. ``rho(0) = 1`` (``sum 1 / n^2 = pi^2 / 6``).

    Parameters
    ----------
    s : float or array_like
        Standard deviation of the increment, in quanta (>= 0).
    terms : int
        Terms of the series.

    Returns
    -------
    ndarray
        The correlation, the shape of ``s``.
    """
    s = np.asarray(s, dtype=float)
    if np.any(s < 0.0) or not np.all(np.isfinite(s)):
        raise ValueError(f"s: finite increment standard deviations >= 0, got {s!r}")
    n = np.arange(1, terms + 1, dtype=float).reshape((-1,) + (1,) * s.ndim)
    return (6.0 / (math.pi ** 2 * n ** 2) * np.exp(-2.0 * math.pi ** 2 * n ** 2 * s ** 2)
            ).sum(axis=0)


def increment_variance(ad, g, qn, c, lags=LAGS, pc=None):
    """Variance of each output's increment ``c x[n+l] - c x[n]`` on the sampled model.

    On ``x[n+1] = ad x[n] + g w[n]`` with ``w`` of covariance ``qn``: from a state known
    exactly (``pc`` None) the process noise's part ``sum_{j<l} diag(c ad^j g qn g^T ad^jT
    c^T)``; with ``pc`` the covariance of the state's estimate, plus ``diag(c (ad^l - I) pc
    (ad^l - I)^T c^T)``.

    Parameters
    ----------
    ad, g : ndarray (n, n), (n, m)
    qn : ndarray (m, m)
    c : ndarray (p, n)
    lags : int
        Lags ``l = 0 .. lags - 1``.
    pc : ndarray (n, n) or None

    Returns
    -------
    ndarray (lags, p)
    """
    n = ad.shape[0]
    out = np.zeros((lags, c.shape[0]))
    gq = g @ qn @ g.T
    noise, a_j = np.zeros(c.shape[0]), np.eye(n)
    for lag in range(1, lags):
        noise = noise + np.einsum("ij,jk,ik->i", c @ a_j, gq, c @ a_j)
        a_j = ad @ a_j                                   # ad^lag
        out[lag] = noise
        if pc is not None:
            d = c @ (a_j - np.eye(n))
            out[lag] += np.einsum("ij,jk,ik->i", d, pc, d)
    return out


def error_covariance(ad, g, qn, c, m, autocov):
    """Steady-state covariance of the filter-form error under a coloured measurement noise.

    ``e[n] = Phi e[n-1] + (I - m c) g w[n-1] - m v[n]``, ``Phi = (I - m c) ad``, with ``w``
    white of covariance ``qn`` and ``v`` stationary, its outputs uncorrelated with each
    other and with ``w``, output ``i`` of autocovariance ``r_i(l)``. Then ``e = sum_k Phi^k
    ((I - m c) g w - m v)[n - k]`` and its covariance is ``X_w + sum_i [r_i(0) W_i + sum_{l
    >= 1} r_i(l) (W_i Phi^lT + Phi^l W_i)]``, ``X_w`` and ``W_i`` the solutions of ``X =
    Phi X Phi^T + Q`` for ``Q = (I - m c) g qn g^T (I - m c)^T`` and ``m_i m_i^T``. For white
    ``v`` of the filter's ``RN`` it is the filter's own corrected covariance.

    Parameters
    ----------
    ad, g : ndarray (n, n), (n, q)
    qn : ndarray (q, q)
    c : ndarray (p, n)
    m : ndarray (n, p)
        The filter gain.
    autocov : ndarray (lags, p)
        ``r_i(l)`` for ``l = 0 .. lags - 1`` (zero beyond).

    Returns
    -------
    ndarray (n, n)
    """
    autocov = np.asarray(autocov, dtype=float)
    if autocov.ndim != 2 or autocov.shape[1] != c.shape[0]:
        raise ValueError(f"autocov: one column per output ({c.shape[0]}), got shape "
                         f"{autocov.shape}")
    n = ad.shape[0]
    imc = np.eye(n) - m @ c
    phi = imc @ ad
    gw = imc @ g
    out = solve_discrete_lyapunov(phi, gw @ qn @ gw.T)
    w = [solve_discrete_lyapunov(phi, np.outer(m[:, i], m[:, i])) for i in range(c.shape[0])]
    for i, wi in enumerate(w):
        out = out + autocov[0, i] * wi
    phi_l = np.eye(n)
    for lag in range(1, autocov.shape[0]):
        phi_l = phi_l @ phi
        for i, wi in enumerate(w):
            if autocov[lag, i] != 0.0:
                term = phi_l @ wi
                out = out + autocov[lag, i] * (term + term.T)
    return out


def _model(plant):
    sysd = discretize(linearize(plant), DT)
    return np.array(sysd.A, dtype=float), np.array(sysd.B, dtype=float)


def _filter(ad, bd, qn, rn):
    """Gain and corrected covariance of the steady-state filter (the KF's own design,
    :func:`controllers.estimators.kalman.steady_state_filter`)."""
    P, m = steady_state_filter(ad, bd @ qn @ bd.T, C, rn)
    return m, P - m @ C @ P


def claimed_over_computed(plant, k_theta, increments):
    """The filter's computed variance of theta over its claimed one at ``k_theta``.

    The filter of ``RN = diag(q_x^2 / 12, k_theta q_theta^2 / 12)`` (the default ``QN``);
    the quantisation errors of both encoders with variance ``q^2 / 12`` and the correlation
    :func:`sawtooth_correlation` of the increments ``increments`` (:data:`INCREMENTS`).

    Parameters
    ----------
    plant : plant.CartPole
    k_theta : float
        The rod encoder's factor (> 0).
    increments : {"noise", "prediction"}

    Returns
    -------
    float
        ``error_covariance[theta, theta] / P[theta, theta]`` (1: consistent in theta).
    """
    if increments not in INCREMENTS:
        raise ValueError(f"increments: one of {INCREMENTS}, got {increments!r}")
    ad, bd = _model(plant)
    qn = np.asarray(KalmanFilter(plant, ENCODERS, DT).QN, dtype=float)
    quant = QUANTA ** 2 / 12.0
    m, pc = _filter(ad, bd, qn, np.diag(quant * [1.0, k_theta]))
    inc = increment_variance(ad, bd, qn, C, LAGS, pc if increments == "prediction" else None)
    autocov = quant * sawtooth_correlation(np.sqrt(inc) / QUANTA)
    return float(error_covariance(ad, bd, qn, C, m, autocov)[2, 2] / pc[2, 2])


def derived_factor(plant, increments):
    """The rod encoder's ``k_theta`` at which the filter is consistent in theta under the model.

    The root of ``claimed_over_computed(plant, k, increments) = 1`` in ``k`` (the ratio
    falls as ``k`` grows: a larger ``RN`` claims more and averages the error less).

    Parameters
    ----------
    plant : plant.CartPole
    increments : {"noise", "prediction"}

    Returns
    -------
    float
    """
    def f(log_k):
        return math.log(claimed_over_computed(plant, math.exp(log_k), increments))

    return math.exp(brentq(f, 0.0, math.log(1e3), xtol=1e-6))


@dataclass(frozen=True)
class Measured:
    """The rod encoder's quantisation error on the closed loop with the default filter.

    Attributes
    ----------
    theta_std : float
        Standard deviation of the rod's angle, in quanta.
    near_threshold : float
        Share of the samples with the angle within a quarter quantum of a count's threshold
        (half a quantum off a count): 0.5 for the uniform position of the model's premise.
    variance : float
        Of the rod encoder's error, over ``q^2 / 12``.
    rho : ndarray
        The error's correlation at :data:`SHOWN_LAGS`.
    rho_model : ndarray
        :func:`sawtooth_correlation` of the angle's measured increments over those lags.
    predicted : ndarray (4,)
        :func:`error_covariance` with the errors' measured autocovariance (both encoders),
        over the measured error variance, per state.
    actual : ndarray (4,)
        The measured error variance over the filter's claimed one, per state.
    """

    theta_std: float
    near_threshold: float
    variance: float
    rho: np.ndarray
    rho_model: np.ndarray
    predicted: np.ndarray
    actual: np.ndarray


def measured(plant, skip=500, lags=LAGS):
    """Run :func:`~bench_estimation_consistency.closed_loop` with the default KF and measure
    its encoders' quantisation errors (samples after ``skip``).

    Parameters
    ----------
    plant : plant.CartPole
    skip : int
        Start-up samples left out.
    lags : int
        Lags of the measured autocovariance.

    Returns
    -------
    Measured
    """
    kf = KalmanFilter(plant, ENCODERS, DT)
    states, estimates, outputs, covs = closed_loop(plant, kf)
    states, estimates, outputs = states[skip:], estimates[skip:], outputs[skip:]
    v = outputs - states[:, [0, 2]]
    v = v - v.mean(axis=0)
    n = v.shape[0]
    autocov = np.array([(v[lag:] * v[:n - lag]).sum(axis=0) / n for lag in range(lags)])
    err = states - estimates
    err_var = np.var(err, axis=0)
    ad, bd = _model(plant)
    pred = error_covariance(ad, bd, np.asarray(kf.QN, dtype=float), C, kf.M, autocov)
    q, th = QUANTA[1], states[:, 2]
    steps = np.array([np.std(th[lag:] - th[:n - lag]) for lag in SHOWN_LAGS]) / q
    offset = np.abs(th / q - np.round(th / q))              # from the nearest count, in quanta
    return Measured(float(np.std(th) / q), float(np.mean(np.abs(offset - 0.5) < 0.25)),
                    float(autocov[0, 1] / (q * q / 12.0)),
                    autocov[list(SHOWN_LAGS), 1] / autocov[0, 1], sawtooth_correlation(steps),
                    np.diag(pred) / err_var, err_var / np.diag(covs[0]))


@dataclass(frozen=True)
class Row:
    """One plant and one rod factor: the filters' NEES at it.

    Attributes
    ----------
    plant, model : str
        The plant (a key of :data:`PLANTS`) and where the factor comes from (``default`` or
        one of :data:`INCREMENTS`).
    k_theta : float
    kf, ekf : Consistency
    """

    plant: str
    model: str
    k_theta: float
    kf: object
    ekf: object


def rows(plants=PLANTS) -> tuple:
    """The measured statistics per plant and the NEES at each factor.

    Parameters
    ----------
    plants : mapping of str to plant.PlantParams

    Returns
    -------
    (dict of str to Measured, list of Row)
    """
    stats, out = {}, []
    quant = QUANTA ** 2 / 12.0
    for name, params in plants.items():
        plant = CartPole(params)
        stats[name] = measured(plant)
        default = KalmanFilter(plant, ENCODERS, DT).RN[1, 1] / quant[1]
        factors = {"default": default} | {inc: derived_factor(plant, inc) for inc in INCREMENTS}
        for model, k in factors.items():
            rn = None if model == "default" else np.diag(quant * [1.0, k])
            kf = consistency(nees_series(plant, KalmanFilter(plant, ENCODERS, DT, RN=rn), rn)[0])
            ekf = consistency(nees_series(
                plant, ExtendedKalmanFilter(plant, ENCODERS, DT, RN=rn), rn)[0])
            out.append(Row(name, model, float(k), kf, ekf))
    return stats, out


def table(stats, table_rows) -> str:
    """Both tables as the benchmark prints them.

    Parameters
    ----------
    stats : mapping of str to Measured
    table_rows : iterable of Row
    """
    lags = ",".join(str(lag) for lag in SHOWN_LAGS)
    lines = [f"{'plant':<14} {'std theta':>9} {'near thr.':>9} {'var/(q2/12)':>11} "
             f"{'rho(' + lags + ') measured':>24} {'model':>19}  "
             f"{'computed/measured':>23}  {'measured/claimed':>19}"]
    for name, s in stats.items():
        lines.append(f"{name:<14} {s.theta_std:>7.2f} q {s.near_threshold:>9.0%} "
                     f"{s.variance:>11.2f} "
                     f"{' '.join(f'{v:5.2f}' for v in s.rho):>24} "
                     f"{' '.join(f'{v:4.2f}' for v in s.rho_model):>19}  "
                     f"{' '.join(f'{v:.3f}' for v in s.predicted):>23}  "
                     f"{' '.join(f'{v:.2f}' for v in s.actual):>19}")
    lines.append("")
    lines.append(f"{'plant':<14} {'k_theta from':<12} {'k_theta':>7} {'NEES KF':>7} "
                 f"{'band':>9} {'EKF':>5} {'band':>9}  in band (KF, EKF)")
    for r in table_rows:
        lines.append(f"{r.plant:<14} {r.model:<12} {r.k_theta:>7.2f} {r.kf.mean:>7.2f} "
                     f"{r.kf.lo:.2f}-{r.kf.hi:.2f} {r.ekf.mean:>5.2f} "
                     f"{r.ekf.lo:.2f}-{r.ekf.hi:.2f}  "
                     f"{'yes' if r.kf.consistent else 'no'}, "
                     f"{'yes' if r.ekf.consistent else 'no'}")
    return "\n".join(lines)


def main():
    """Print the tables."""
    print(f"ENCODERS, dt = {DT * 1e3:g} ms; the rod encoder's quantisation error on the "
          f"closed loop with the default KF: its correlation, measured and from the sawtooth "
          f"series at the angle's measured increments; the error variances computed with "
          f"the errors' measured autocovariance over the measured ones, and the measured "
          f"over the filter's claimed ones (x, x_dot, theta, theta_dot). Then the filters' "
          f"NEES at the rod's factor of the default rule and of the model with each kind of "
          f"increment.")
    print(table(*rows()), flush=True)


if __name__ == "__main__":
    main()
