"""benchmarks/bench_coloured_quantisation.py: the sawtooth correlation of quantisation errors,
the filter's error covariance under a coloured measurement noise, and the derived factor.

Each is checked against a reference computed another way: a Monte Carlo of the rounding, the
exact augmented-state Lyapunov solution of an AR(1) noise, the Riccati solution for white
noise, a hand-summed scalar model, and (slow) the closed loop's own measured errors.
"""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from controllers import KalmanFilter
from plant import ENCODERS, CartPole

_ROOT = Path(__file__).resolve().parent.parent
if "bench_coloured_quantisation" in sys.modules:          # loaded by benchmarks/doc_results.py
    cq = sys.modules["bench_coloured_quantisation"]
else:
    _spec = importlib.util.spec_from_file_location(
        "bench_coloured_quantisation", _ROOT / "benchmarks" / "bench_coloured_quantisation.py")
    cq = importlib.util.module_from_spec(_spec)
    sys.modules["bench_coloured_quantisation"] = cq       # dataclasses look it up there
    _spec.loader.exec_module(cq)

C = np.eye(4)[[0, 2]]


def test_the_sawtooth_correlation_is_one_at_no_increment():
    """``sum 6 / (pi^2 n^2) = 1`` (Basel): at ``s = 0`` the series is its partial sum, short of
    1 by the tail ``6 / pi^2 sum_{n > N} 1 / n^2``, between ``6 / (pi^2 (N + 1))`` and
    ``6 / (pi^2 N)``."""
    n = cq.TERMS
    short = 1.0 - float(cq.sawtooth_correlation(0.0))
    assert 6.0 / (math.pi ** 2 * (n + 1)) < short < 6.0 / (math.pi ** 2 * n)


@pytest.mark.parametrize("s", [0.05, 0.1, 0.2, 0.4])
def test_the_sawtooth_correlation_is_that_of_rounding_a_uniform_position(s):
    """A Monte Carlo of the definition: a position uniform in one quantum, a Gaussian
    increment of ``s`` quanta, both rounded; the correlation of the two rounding errors over
    ``q^2 / 12`` (two million samples: a standard error near 1e-3)."""
    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, 1.0, 2_000_000)
    y = x + rng.normal(0.0, s, x.size)
    e1, e2 = np.round(x) - x, np.round(y) - y
    assert float(cq.sawtooth_correlation(s)) == pytest.approx(np.mean(e1 * e2) * 12.0, abs=5e-3)


def test_the_sawtooth_correlation_refuses_a_negative_or_infinite_increment():
    with pytest.raises(ValueError, match="^s: "):
        cq.sawtooth_correlation(-0.1)
    with pytest.raises(ValueError, match="^s: "):
        cq.sawtooth_correlation([0.1, math.inf])


def test_the_increment_variance_of_a_scalar_model_is_its_geometric_sum():
    """``x[n+1] = a x[n] + w``: the increment over ``l`` samples from a known state has the
    variance ``s2 (1 - a^2l) / (1 - a^2)``; from an estimate of variance ``pc`` add
    ``pc (a^l - 1)^2``."""
    a, s2, pc = 0.9, 0.25, 0.3
    got = cq.increment_variance(np.array([[a]]), np.eye(1), np.array([[s2]]), np.eye(1), 6)
    lags = np.arange(6)
    np.testing.assert_allclose(got[:, 0], s2 * (1 - a ** (2 * lags)) / (1 - a * a), rtol=1e-12)
    got = cq.increment_variance(np.array([[a]]), np.eye(1), np.array([[s2]]), np.eye(1), 6,
                                np.array([[pc]]))
    np.testing.assert_allclose(got[:, 0], s2 * (1 - a ** (2 * lags)) / (1 - a * a)
                               + pc * (a ** lags - 1) ** 2, rtol=1e-12)


def _paper_filter():
    plant = CartPole(cq.PLANTS["PAPER, mu = 0"])
    kf = KalmanFilter(plant, ENCODERS, cq.DT)
    return plant, kf, np.array(kf.A), np.array(kf.B), np.asarray(kf.QN, dtype=float)


def test_the_error_covariance_under_white_noise_is_the_filters_own():
    """Under white measurement noise of the filter's ``RN`` the Lyapunov sum is the
    steady-state filter's corrected covariance ``(I - M C) P`` (``P`` from the Riccati
    equation python-control's ``dlqe`` solves)."""
    _, kf, ad, bd, qn = _paper_filter()
    got = cq.error_covariance(ad, bd, qn, C, kf.M, np.diag(kf.RN)[None, :])
    want = kf.P - kf.M @ C @ kf.P
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9 * np.abs(want).max())


def test_the_error_covariance_under_ar1_noise_is_the_augmented_lyapunov_solution():
    """An AR(1) noise ``v[n] = a v[n-1] + eta[n]`` on each output, of autocovariance
    ``sigma^2 a^l``: with the state ``[e; v]`` the error is exactly ``[e; v][n] = [[Phi,
    -a M], [0, a I]] [e; v][n-1] + [[(I - M C) G, -M], [0, I]] [w; eta][n]``, whose
    stationary covariance is one Lyapunov solution; the lag sum gives its ``e`` block."""
    _, kf, ad, bd, qn = _paper_filter()
    m = np.array(kf.M)
    a = np.array([0.5, 0.9])
    sigma2 = np.diag(kf.RN) * np.array([1.0, 5.0])
    eta = sigma2 * (1.0 - a * a)
    imc = np.eye(4) - m @ C
    big_a = np.block([[imc @ ad, -m * a], [np.zeros((2, 4)), np.diag(a)]])
    big_g = np.block([[imc @ bd, -m], [np.zeros((2, 1)), np.eye(2)]])
    noise = np.diag(np.concatenate([np.diag(qn), eta]))
    want = solve_discrete_lyapunov(big_a, big_g @ noise @ big_g.T)[:4, :4]
    autocov = sigma2 * a ** np.arange(cq.LAGS)[:, None]
    got = cq.error_covariance(ad, bd, qn, C, m, autocov)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9 * np.abs(want).max())


def test_the_error_covariance_refuses_an_autocovariance_of_the_wrong_outputs():
    _, kf, ad, bd, qn = _paper_filter()
    with pytest.raises(ValueError, match=r"^autocov: one column per output \(2\)"):
        cq.error_covariance(ad, bd, qn, C, kf.M, np.ones((5, 3)))


def test_the_derived_factor_makes_the_model_consistent_in_theta():
    """At the derived factor the computed variance of theta equals the claimed one; below
    it the filter claims too little, above it too much (the root is bracketed)."""
    plant, *_ = _paper_filter()
    k = cq.derived_factor(plant, "noise")
    assert cq.claimed_over_computed(plant, k, "noise") == pytest.approx(1.0, abs=1e-5)
    assert cq.claimed_over_computed(plant, 0.8 * k, "noise") > 1.0
    assert cq.claimed_over_computed(plant, 1.25 * k, "noise") < 1.0
    # the prediction's uncertainty adds to the increments, so the error decorrelates sooner
    assert cq.derived_factor(plant, "prediction") < k
    with pytest.raises(ValueError, match="^increments: "):
        cq.claimed_over_computed(plant, k, "closed loop")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(cq.PLANTS))
def test_the_error_covariance_with_the_measured_noise_is_the_measured_error(name):
    """On the closed loop with the default KF, the Lyapunov sum fed the encoders' measured
    quantisation-error autocovariance gives each state's measured error variance to 3 %:
    the computation holds, so where the derived model misses it is its noise model (the
    variance and the correlation of the errors it assumes) that misses."""
    m = cq.measured(CartPole(cq.PLANTS[name]))
    np.testing.assert_allclose(m.predicted, 1.0, atol=0.03)
    assert m.variance > 1.2          # the rod's error: more than the uniform q^2 / 12
