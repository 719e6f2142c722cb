"""State estimators: what turns a rig's measurement into the state a controller needs.

An estimator runs on the controller's computer, at the controller's sample time. It
implements :class:`Estimator`::

    x_hat = estimator.update(t, y, u_prev)

``y`` is the sensor's measurement at time ``t`` in the state's layout (the cart-pole's
``[x, x_dot, theta, theta_dot]``, a mechanism's ``state_names``) with NaN where the sensor
measures nothing (:meth:`plant.Sensor.measure`); the
estimator reads only the entries ``sensor.index``. ``u_prev`` is the force commanded at the
previous sample, which the actuator held since (the estimator saturates it at the force limit
the way the actuator does). The first call after :meth:`Estimator.reset` has no previous
sample: it corrects the initial estimate with ``y`` and does not predict.

Three estimators:

* :class:`FullStateEstimator` -- the identity, for a sensor that measures the whole state (so
  "no estimator" is just another estimator);
* :class:`KalmanFilter` -- discrete, steady state, on the zero-order-hold linearisation
  (:func:`plant.discretize` of :func:`plant.linearize`), its gain from python-control's
  ``dlqe``;
* :class:`ExtendedKalmanFilter` -- on the plant's own CasADi integrator step
  (:meth:`plant.CartPole.casadi_step`) and its exact Jacobians (``casadi.jacobian``): no copy
  of the model.

Both filters are in the *filter* (current-estimator) form: predict with the held force, then
correct with the measurement of the same instant,

    x_pred = f(x_hat, u_prev)                  (KF: Ad x_hat + Bd u_prev)
    x_hat  = x_pred + M (z - C x_pred)         (z = y[sensor.index]; angle innovation wrapped)

python-control's ``dlqe`` returns the *predictor* gain ``L = Ad M`` of
``x[n+1|n] = Ad x[n|n-1] + Bd u[n] + L (y[n] - C x[n|n-1])``, and ``P``, the covariance of
the prediction ``x[n|n-1]``; the filter gain is ``M = P C^T (C P C^T + RN)^-1``. Both forms
have the estimation-error poles ``eig(Ad - L C)`` (``(I - M C) Ad`` and ``Ad (I - M C) =
Ad - L C`` have the same eigenvalues).

Noise model and defaults
------------------------
``QN`` is the process-noise covariance. A scalar (or (1, 1)) is the variance (N^2) of a random
force added to the actuator's and held over each sample, ``G = Bd``; a (4, 4) matrix is a
covariance on the sampled state itself (``G = I``). The default is a force of standard
deviation ``max(c, 0.01 (M+m) g)`` with ``c = mu (M+m) g`` the plant's dry-friction force
(:data:`DEFAULT_FORCE_STD`): the paper's dead zone is the largest force the linear model
leaves out (29.4 N for ``PAPER``), and a frictionless plant keeps 1 % of its weight.

``RN`` is the measurement-noise covariance of the measured outputs (in the sensor's order):
a (p, p) matrix, or p variances. The default is diagonal, per output, the sensor's
``noise_std^2`` plus the quantisation's ``k_i resolution^2 / 12``, and at least
``MIN_MEASUREMENT_STD^2`` (an exact sensor would make the Riccati equation singular).

The factor ``k_i >= 1`` makes the model honest on quantised encoders. Rounding to a quantum
``q`` has the variance ``q^2 / 12`` of a uniform error, but it is white only while the output
moves many quanta per sample; a balanced rod stays within a count or two of its rest (its
angle's standard deviation is under 1 count), and its quantisation error stays nearly the
same for many samples. A filter that takes it as white averages it over its memory and
believes it knows the output better than the quantiser allows: on :data:`plant.ENCODERS` its
errors are several times the standard deviations it predicts (docs/estimation-consistency.md
measures both).
Its prediction carries the quantisation error of the samples before, which does not average
away, so the default asks the prediction to claim no more than that error's variance:
``k_i`` is the smallest factor at which the filter's predicted variance of each quantised
output, given the other outputs (``1 / [(C P C^T)^-1]_ii``, ``P`` the steady-state prediction
covariance), is at least ``q_i^2 / 12`` (a fixed point on the filter's own sampled model, to
:data:`QUANTISATION_TOLERANCE`). An output already predicted no better than its quantum keeps
``k_i = 1``; an unquantised output has nothing to inflate.
:func:`default_noise` with a ``dt`` gives it; docs/estimation-consistency.md measures what it
changes (NEES, the LQG loop's margins), and why the factor is a bound rather than computed
from a coloured model of the quantisation error: on a balanced rod that error's variance and
correlation are the closed loop's (the angle stays within about a count, where the loop holds
it while the count toggles), which the filter's model does not know. Where the loop is known,
:func:`consistent_noise` tunes the factors on it instead (a truth-model simulation of the
filter's own linear model, the quantiser and the state feedback): the mean NEES of the loop
is then the number of states, neither conservative nor over-confident.

For the ``PAPER`` plant, :data:`plant.ENCODERS` and ``dt = 10 ms`` the default filter's poles
are a pair at ``|z| = 0.969`` (about 0.3 s), one at ``z = -0.914`` and one near 0: the cart's
encoder is so much finer than the force noise that the filter all but inverts the sampled
``x/u``, whose zero-order hold puts a sampling zero near ``z = -1`` (the estimate then rings
at the Nyquist frequency for a few tens of samples after a kick). With a noise model at the
plant input and near-exact outputs the LQG nearly recovers the LQR's loop (loop transfer
recovery); smaller ``QN`` or noisier outputs slow the filter and cost margin.

Any plant
---------
The filters take a :class:`plant.Mechanism` as they take the cart-pole, through the plant
protocol: the state is the plant's (``state_names``, ``n`` entries), the default operating
point its ``target``, the default sensor its encoders (:meth:`plant.Sensor.encoders`: every
coordinate), and the innovation of every measured angle is wrapped. The default process
noise is a held input of :func:`default_force_std`: on the cart-pole the rule above; on
another plant ``DEFAULT_FORCE_STD`` times its :func:`input_scale`, the input whose
acceleration matches gravity's stiffness at one radian of deflection (the counterpart of the
cart-pole's weight, which it equals there). The default ``RN`` is per output in its own unit
(m or rad), from the sensor's noise and resolution as above.

Friction
--------
The paper's dead zone (no net force while ``|u| < mu (M+m) g``) is in the EKF's model (the
plant's own step), not in the KF's linear one: the KF takes every commanded newton as a net
force, so inside the dead zone it expects motion that does not come, and with the dead zone
inverted by a controller's friction compensation (``u = F + c sign(F)``) it sees ``c`` more
than the cart does. Its innovation corrects both; the force noise ``QN`` above is sized to
that model error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Protocol, runtime_checkable

import numpy as np
from numba.extending import register_jitable

from plant import Mechanism, Sensor, discretize, linearize
from plant.sensors import STATE_NAMES, plant_state_names
from plant.validation import (MAGNITUDE_LIMIT, check_int, check_positive, check_real,
                              check_state, real_array)
from plant.model import CartPole, check_plant

from controllers.pid import wrap_angle

__all__ = ["Estimator", "FullStateEstimator", "KalmanFilter", "LinearEstimator", "default_noise",
           "default_force_std", "input_scale", "angle_rows", "check_design_plant",
           "kalman_filter_step", "KF_OPTIONS_SIZE", "DEFAULT_FORCE_STD", "MIN_MEASUREMENT_STD",
           "QUANTISATION_TOLERANCE", "consistent_noise", "steady_state_filter",
           "CONSISTENCY_RUNS",
           "CONSISTENCY_DURATION", "CONSISTENCY_SEED"]

#: The default process noise: a force (N) of this many times ``(M+m) g``, at least, or the
#: dry-friction force ``mu (M+m) g`` when that is larger (see the module notes).
DEFAULT_FORCE_STD = 0.01
#: Smallest measurement standard deviation of the default ``RN`` (SI units of each output).
MIN_MEASUREMENT_STD = 1e-6
#: Relative change of the quantisation factors ``k_i`` at which their fixed point stops.
QUANTISATION_TOLERANCE = 1e-4
#: :func:`consistent_noise`'s closed loops, the seconds each is averaged over, and their seed.
CONSISTENCY_RUNS = 32
CONSISTENCY_DURATION = 200.0
CONSISTENCY_SEED = 20_260

_MAG = MAGNITUDE_LIMIT


@runtime_checkable
class Estimator(Protocol):
    """A state estimator, ``x_hat = estimator.update(t, y, u_prev)``.

    Attributes
    ----------
    dt : float or None
        Sample time (s) it is designed for; ``None``: any (the identity).
    reads : tuple of str
        The sensor outputs it needs (names of :data:`plant.sensors.STATE_NAMES`).
    last_info : Mapping[str, float]
        Optional: the estimate ``xhat[i]`` and the innovation ``innovation[i]`` (``i`` the
        state index of a measured output) of the last update.
    """

    dt: float | None
    reads: tuple

    def reset(self) -> None:
        """Forget the past: the next update starts from the initial estimate."""

    def update(self, t: float, y: np.ndarray, u_prev: float) -> np.ndarray:
        """The state estimate (4,) at time ``t`` from the measurement ``y`` and the force
        ``u_prev`` held since the previous update."""


@dataclass(frozen=True, eq=False)
class LinearEstimator:
    """A linear current estimator, the seam the margin analysis of an observed controller
    reads: ``x_hat = x_pred + M (y - C x_pred)``, ``x_pred = A x_hat_prev + B u_prev`` on
    deviations from ``s_eq``.

    Attributes
    ----------
    A, B : ndarray (4, 4), (4, 1)
        The sampled model.
    C : ndarray (p, 4)
        Rows of the measured outputs.
    M : ndarray (4, p)
        Filter gain (python-control's predictor gain is ``A M``).
    dt : float
        Sample time (s).
    index : tuple of int
        State indices of the measured outputs.
    s_eq : ndarray (4,)
        Operating point of the linear model.
    state_names : tuple of str
        Names of the state entries (the plant's; default the cart-pole's).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    M: np.ndarray
    dt: float
    index: tuple
    s_eq: np.ndarray
    state_names: tuple = STATE_NAMES


# --------------------------------------------------------------------------------------------
# shared checks
# --------------------------------------------------------------------------------------------
def check_design_plant(plant):
    """``plant`` when it is a :class:`plant.CartPole` or a :class:`plant.Mechanism` (the
    plants an estimator is designed on), else a ``TypeError`` naming ``plant``.

    Parameters
    ----------
    plant : CartPole or Mechanism
    """
    if isinstance(plant, Mechanism):
        return plant
    return check_plant(plant)


def _check_sensor(sensor, plant) -> Sensor:
    """``sensor`` as it measures ``plant`` (``None``: the plant's encoders)."""
    if sensor is None:
        return Sensor.encoders(plant)
    if not isinstance(sensor, Sensor):
        raise TypeError(f"sensor must be a plant.Sensor (e.g. plant.ENCODERS), got "
                        f"{type(sensor).__name__}")
    return sensor.on(plant)


def _is_cart_pole(plant) -> bool:
    """True for the hand-written cart-pole, whose friction and weight give the defaults."""
    return isinstance(plant, CartPole)


def _fused_layout(plant) -> bool:
    """True when the plant's state is the cart-pole's ``[x, x_dot, theta, theta_dot]`` with
    theta its one angle: the compiled 4-state filter step serves it."""
    return tuple(plant.state_names) == STATE_NAMES and tuple(plant.angles) == ("theta",)


def angle_rows(plant, index) -> tuple:
    """Positions in ``index`` (state indices of measured outputs) of the plant's angle
    coordinates: the innovations a filter wraps to ``[-pi, pi)``.

    Parameters
    ----------
    plant : CartPole or Mechanism
    index : sequence of int
    """
    angles = {plant.state_index(a) for a in plant.angles}
    return tuple(j for j, i in enumerate(index) if i in angles)


def input_scale(plant) -> float:
    """The input (N or N m) whose acceleration of some coordinate equals the stiffness
    acceleration of a unit deflection, on the linearisation about the target:
    ``max |A[v, q]| / |B[v]|`` over the velocity rows ``v`` the input drives and the
    coordinates ``q`` (angles, per radian; positions, per metre, only when no angle
    couples). On the cart-pole it is its weight ``(M+m) g`` (the theta row). ``1`` when no
    coordinate is stiff (a free mass): there is no scale to take.

    Parameters
    ----------
    plant : CartPole or Mechanism
    """
    sys = linearize(plant)
    a, b = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)[:, 0]
    coords = [plant.state_index(c) for c in plant.coordinates]
    angles = {plant.state_index(c) for c in plant.angles}
    best = {True: 0.0, False: 0.0}
    rates = [q + 1 for q in coords]        # the state interleaves coordinates and rates
    for q in coords:
        for row in rates:
            if b[row] != 0.0:
                best[q in angles] = max(best[q in angles], abs(a[row, q]) / abs(b[row]))
    scale = best[True] or best[False]
    return float(scale) if scale > 0.0 else 1.0


def _check_cov(name: str, value, n: int, *, definite: bool) -> np.ndarray:
    """A symmetric positive (semi-)definite ``(n, n)`` covariance; ``n`` variances are its
    diagonal (and a scalar is accepted when ``n == 1``)."""
    what = f"a ({n}, {n}) covariance matrix or {n} variances"
    c = real_array(name, value, what)
    if c.ndim == 0 or (c.ndim == 1 and c.shape == (n,)):
        c = np.diag(np.atleast_1d(c))
    if c.shape != (n, n):
        raise ValueError(f"{name} must be {what}, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must be finite")
    if not np.allclose(c, c.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(c).max())):
        raise ValueError(f"{name} must be symmetric")
    c = 0.5 * (c + c.T)
    ev = np.linalg.eigvalsh(c)
    scale = max(1.0, float(np.abs(ev).max()))
    if definite and ev.min() <= 1e-15 * scale:
        raise ValueError(f"{name} must be positive definite (every variance > 0), its "
                         f"smallest eigenvalue is {ev.min():.3g}")
    if ev.min() < -1e-12 * scale:
        raise ValueError(f"{name} must be positive semi-definite (variances >= 0), its "
                         f"smallest eigenvalue is {ev.min():.3g}")
    return c


def default_force_std(plant) -> float:
    """The default process noise's standard deviation (N, or N m for a torque): the
    cart-pole's ``max(mu (M+m) g, DEFAULT_FORCE_STD (M+m) g)`` (module notes); for another
    plant ``DEFAULT_FORCE_STD`` times its :func:`input_scale` (its weight's counterpart; a
    mechanism has no dry friction).

    Parameters
    ----------
    plant : CartPole or Mechanism
    """
    if _is_cart_pole(plant):
        p = plant.params
        weight = p.total_mass * p.g
        c = p.coulomb_force if p.friction != "none" else 0.0
        return max(c, DEFAULT_FORCE_STD * weight)
    return DEFAULT_FORCE_STD * input_scale(plant)


def default_noise(plant, sensor=None, dt=None) -> tuple[np.ndarray, np.ndarray]:
    """The default ``(QN, RN)`` of the filters for a plant and a sensor (module notes).

    Parameters
    ----------
    plant : CartPole or Mechanism
    sensor : plant.Sensor or None
        Default the plant's encoders (:meth:`plant.Sensor.encoders`; :data:`plant.ENCODERS`
        on the cart-pole).
    dt : float or None
        Sample time (s) of the filter. With one, the quantisation variances are inflated to
        the filter's own model sampled at ``dt`` about upright (module notes); ``None``: the
        white model, ``k_i = 1``.

    Returns
    -------
    (QN, RN) : (ndarray (1, 1), ndarray (p, p))
        The variance (N^2) of the held force disturbance (:func:`default_force_std`); the
        measurement covariance, ``diag(max(noise_std^2 + k_i resolution^2 / 12,
        MIN_MEASUREMENT_STD^2))`` in each output's unit (m or rad).
    """
    plant = check_design_plant(plant)
    sensor = _check_sensor(sensor, plant)
    sd = default_force_std(plant)
    qn = np.array([[sd * sd]])
    if dt is None:
        return qn, _measurement_cov(sensor, np.ones(len(sensor.index)))
    sysd = discretize(linearize(plant), _check_dt(dt))
    b = np.array(sysd.B, dtype=float)
    return qn, _quantised_cov(np.array(sysd.A, dtype=float), b, sensor, qn)


def _measurement_cov(sensor, k) -> np.ndarray:
    """``diag(max(noise_std^2 + k resolution^2 / 12, MIN_MEASUREMENT_STD^2))``."""
    return np.diag([max(n * n + ki * q * q / 12.0, MIN_MEASUREMENT_STD ** 2)
                    for n, q, ki in zip(sensor.noise_std, sensor.resolution, k)])


def _quantised_cov(a, g, sensor, q, max_iter=200) -> np.ndarray:
    """The default ``RN`` on the sampled model ``(a, g)`` with the process noise ``q``: the
    quantisation factors ``k_i`` at their fixed point (module notes)."""
    return _measurement_cov(sensor, _quantisation_factors(a, g, sensor, q, max_iter))


def _quantisation_factors(a, g, sensor, q, max_iter=200) -> np.ndarray:
    """The default model's factors ``k_i`` on the sampled model ``(a, g)`` with the process
    noise ``q``, at their fixed point (module notes)."""
    key = (a.tobytes(), g.tobytes(), q.tobytes(), sensor.index, sensor.resolution,
           sensor.noise_std)
    hit = _QUANTISED_CACHE.get(key)
    if hit is not None:
        return hit.copy()
    from scipy.linalg import solve_discrete_are

    quant = np.array([r * r / 12.0 for r in sensor.resolution])
    c = np.eye(a.shape[0])[list(sensor.index)]
    gq = g @ q @ g.T if q.shape == (1, 1) else q
    k = np.ones(len(quant))
    for _ in range(max_iter):
        r = _measurement_cov(sensor, k)
        try:
            P = solve_discrete_are(a.T, c.T, gq, r)
        except (ValueError, np.linalg.LinAlgError):
            break                            # the filter's own check names the problem
        cond = 1.0 / np.diag(np.linalg.inv(c @ P @ c.T))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(quant > 0.0, quant / cond, 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            new = np.maximum(1.0, k * ratio ** 1.5)  # over-relaxed: the plain step is slow
        if not np.all(np.isfinite(new)):
            raise ValueError("QN: the default RN has no quantisation fixed point for this "
                             "process noise (the factors grow without bound: the model is "
                             "trusted over the encoders at any measurement variance); give "
                             "RN, or a larger QN")
        done = np.all(np.abs(new / k - 1.0) < QUANTISATION_TOLERANCE)
        k = new
        if done:
            break
    if len(_QUANTISED_CACHE) > 256:
        _QUANTISED_CACHE.clear()
    _QUANTISED_CACHE[key] = k
    return k.copy()


_QUANTISED_CACHE: dict = {}


def consistent_noise(plant, sensor=None, dt=0.01, gain=None, *, runs=CONSISTENCY_RUNS,
                     duration=CONSISTENCY_DURATION, seed=CONSISTENCY_SEED
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(QN, RN)`` at which the steady-state filter is consistent on the closed loop it runs in.

    The default model's quantisation factors are a bound, set without the controller
    (module notes): a filter of it errs on the safe side by as much as the loop decorrelates
    the quantisation error. Given the loop, the error can be measured instead. This tunes the
    filter on a truth model, the classical way (P. S. Maybeck, *Stochastic Models, Estimation
    and Control*, vol. 1, 1979, sec. 6.8): ``runs`` closed loops of the filter's own sampled
    model, its quantised outputs and its own held force noise, the state feedback ``u = -gain
    x_hat`` on the filter's estimate, each ``duration`` seconds after a start-up; the mean
    over them of the NEES ``e^T P^-1 e`` (``e`` the state's error after each correction,
    ``P`` the filter's covariance of it) is the trace of ``P^-1`` times the errors' measured
    covariance. The quantisation factors are ``k_i(s) = 1 + s (b_i - 1)``, ``b_i`` the
    default's bound (``s = 0`` the white model ``q^2 / 12``, ``s = 1`` the default), and ``s``
    is the root of "mean NEES = number of states" (Brent's method on common random numbers,
    so the mean is a deterministic function of ``s``). Where the white model is already no
    more confident than its errors, ``s = 0``: the quantisation's variance ``q^2 / 12`` is
    a floor. An unquantised sensor gets :func:`default_noise`'s model unchanged.

    The loop is the filter's linear model about the plant's target (no dry friction, no
    force limit reached): the model the filter itself believes. The result holds for the
    loop it was tuned on; another controller, sample time or force noise moves the
    quantisation error's correlation and needs its own (docs/estimation-consistency.md
    measures both on the nonlinear plant).

    Parameters
    ----------
    plant : CartPole or Mechanism
    sensor : plant.Sensor or None
        Default the plant's encoders, as :class:`KalmanFilter`.
    dt : float
        Sample time (s) of the filter and the controller, > 0.
    gain : array_like of n or (1, n), or None
        The state feedback on the estimate (deviation from the plant's target), ``u = -gain
        x_hat``; default the discrete LQR at ``dt`` (:class:`controllers.LQR`, its default
        weights). It must stabilise the sampled model.
    runs : int
        Independent closed loops, 2 to 1024.
    duration : float
        Seconds each loop is averaged over, after its start-up (the filter's and the loop's
        slowest mode decayed to 1e-3); ``runs duration / dt`` at most 2e7 samples, and at
        least 1000.
    seed : int
        Seed of the loops' force noise, sensor noise and quantiser phases.

    Returns
    -------
    (QN, RN) : (ndarray (1, 1), ndarray (p, p))
        As :func:`default_noise`: the same ``QN``, the quantisation factors of ``RN``
        tuned.

    Raises
    ------
    ValueError
        On a bad argument (naming it), a gain that does not stabilise the sampled model, or
        a loop whose filter is over-confident even at 64 times the default's inflation.

    Examples
    --------
    >>> import numpy as np
    >>> from plant import CTMS, ENCODERS, CartPole
    >>> plant = CartPole(CTMS)
    >>> qn, rn = consistent_noise(plant, ENCODERS, 0.01, runs=8, duration=50.0)
    >>> bound = default_noise(plant, ENCODERS, 0.01)[1]
    >>> bool(rn[0, 0] == bound[0, 0] and 1.0 < rn[1, 1] / (ENCODERS.resolution[1] ** 2 / 12)
    ...      < bound[1, 1] / (ENCODERS.resolution[1] ** 2 / 12))
    True
    """
    plant = check_design_plant(plant)
    sensor = _check_sensor(sensor, plant)
    dt = _check_dt(dt)
    runs = check_int("runs", runs, low=2, high=1024)
    duration = check_positive("duration", duration)
    steps = int(round(duration / dt))
    if not 1000 <= steps * runs <= 20_000_000 or steps < 10:
        raise ValueError(f"duration, runs: runs * duration / dt must be 1000 to 2e7 samples "
                         f"(and duration at least 10 samples), got {runs} x {steps}")
    seed = check_int("seed", seed, low=0)
    if not any(q > 0.0 for q in sensor.resolution):
        return default_noise(plant, sensor, dt)
    qn = default_noise(plant, sensor)[0]
    n = len(plant.state_names)
    ref = np.array(plant.target, dtype=float)
    sysd = discretize(linearize(plant, s_eq=ref), dt)
    a, b = np.array(sysd.A, dtype=float), np.array(sysd.B, dtype=float)
    if gain is None:
        from controllers.lqr import LQR
        k_fb = np.asarray(LQR(plant, dt=dt).K, dtype=float).reshape(n)
    else:
        k_fb = real_array("gain", gain, f"a state feedback gain of {n} entries")
        if k_fb.shape not in ((n,), (1, n)):
            raise ValueError(f"gain: a state feedback gain of {n} entries (1, {n}), got "
                             f"{np.shape(gain)}")
        k_fb = k_fb.reshape(n)
    radius = _loop_radius(a, b, k_fb)
    if not radius < 1.0:
        raise ValueError(f"gain: u = -gain x does not stabilise the plant's model sampled at "
                         f"dt = {dt:g} s (closed-loop spectral radius {radius:.4g})")
    bound = _quantisation_factors(a, b, sensor, qn)
    key = (a.tobytes(), b.tobytes(), qn.tobytes(), k_fb.tobytes(), ref.tobytes(),
           sensor.index, sensor.resolution, sensor.noise_std, runs, steps, seed)
    hit = _CONSISTENT_CACHE.get(key)
    if hit is None:
        loop = _DesignLoop(a, b, k_fb, sensor, qn, ref, runs, steps, seed)

        seen = {}

        def excess(s):
            if s not in seen:
                seen[s] = loop.nees(_measurement_cov(sensor, 1.0 + s * (bound - 1.0))) - n
            return seen[s]

        from scipy.optimize import brentq
        hi = 1.0
        if excess(0.0) <= 0.0:
            s = 0.0
        else:
            while excess(hi) > 0.0:
                hi *= 2.0
                if hi > 64.0:
                    raise ValueError("sensor, QN: the filter stays over-confident on its loop "
                                     "at 64 times the default's inflation; give RN")
            s = brentq(excess, 0.0, hi, xtol=1e-3, rtol=1e-4) if excess(hi) < 0.0 else hi
        hit = _measurement_cov(sensor, 1.0 + s * (bound - 1.0))
        if len(_CONSISTENT_CACHE) > 64:
            _CONSISTENT_CACHE.clear()
        _CONSISTENT_CACHE[key] = hit
    return qn.copy(), hit.copy()


_CONSISTENT_CACHE: dict = {}


def _loop_radius(a, b, gain) -> float:
    """Spectral radius of the state feedback's sampled loop ``Ad - Bd gain``."""
    return float(np.max(np.abs(np.linalg.eigvals(a - b @ gain.reshape(1, a.shape[0])))))


def steady_state_filter(a, gq, c, rn) -> tuple[np.ndarray, np.ndarray]:
    """The steady-state Kalman filter of a sampled model: the prediction covariance and the
    filter gain, as :class:`KalmanFilter` forms its gain.

    Parameters
    ----------
    a : ndarray (n, n)
        The sampled state matrix ``Ad``.
    gq : ndarray (n, n)
        The process noise's covariance on the sampled state (``G QN G^T``).
    c : ndarray (p, n)
        The measured rows.
    rn : ndarray (p, p)
        The measurement covariance.

    Returns
    -------
    (P, M) : (ndarray (n, n), ndarray (n, p))
        ``P`` the stabilising solution of the discrete Riccati equation (scipy's
        ``solve_discrete_are``), ``M = P C^T (C P C^T + RN)^-1``; the corrected covariance
        is ``(I - M C) P``.
    """
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(a.T, c.T, gq, rn)
    return P, P @ c.T @ np.linalg.inv(c @ P @ c.T + rn)


class _DesignLoop:
    """Closed loops of the steady-state filter on its own sampled model, for
    :func:`consistent_noise`: the plant's deviation ``z`` from the target, the filter's
    prediction and correction exactly as :class:`KalmanFilter` computes them (its gain ``M``
    from the same Riccati solution), the outputs rounded to the sensor's quanta about the
    target's absolute values, the force ``-gain z_hat`` (unsaturated: the loop stays near the
    target) plus the held force noise. Common random numbers: every call of
    :meth:`nees` replays the same noise."""

    def __init__(self, a, b, gain, sensor, qn, ref, runs, steps, seed):
        n = a.shape[0]
        self.a, self.b, self.gain = a, b, gain
        self.idx = list(sensor.index)
        self.c = np.eye(n)[self.idx]
        self.q = np.array(sensor.resolution, dtype=float)
        self.sd = np.array(sensor.noise_std, dtype=float)
        self.ref_out = ref[self.idx]
        self.qn = qn
        self.g = b if qn.shape == (1, 1) else np.eye(n)
        rng = np.random.default_rng(seed)
        self.runs, self.steps = runs, steps
        self.z0 = np.zeros((runs, n))
        # each loop starts at its own place within the quanta: their phases differ
        self.z0[:, self.idx] = (rng.uniform(-0.5, 0.5, (runs, len(self.idx)))
                                * np.where(self.q > 0.0, self.q, 0.0))
        self.rng_state = rng.bit_generator.state
        self.loop_radius = _loop_radius(a, b, gain)     # the state feedback's, for start_up

    def gains(self, rn):
        """The filter's ``(M, P_corrected, Phi)`` for the measurement covariance ``rn``."""
        P, M = steady_state_filter(self.a, self.g @ self.qn @ self.g.T, self.c, rn)
        ident = np.eye(self.a.shape[0])
        return M, (ident - M @ self.c) @ P, (ident - M @ self.c) @ self.a

    def start_up(self, phi):
        """Samples until the filter's and the loop's slowest mode decay to 1e-3."""
        radius = max(float(np.max(np.abs(np.linalg.eigvals(phi)))), self.loop_radius)
        return int(math.ceil(math.log(1e-3) / math.log(radius))) if radius > 0.0 else 1

    def run(self, rn, steps=None, record=False):
        """The errors' mean outer product after the start-up, ``(S, corrected P)``; with
        ``record``, also every sample's ``(z, z_hat, u, y)`` of the first loop."""
        M, P_plus, phi = self.gains(rn)
        burn = self.start_up(phi)
        steps = self.steps if steps is None else steps
        rng = np.random.default_rng()
        rng.bit_generator.state = self.rng_state
        a_t, b_row, m_t, k = self.a.T, self.b[:, 0], M.T, self.gain
        q, sd, ref_out, idx = self.q, self.sd, self.ref_out, self.idx
        quantised = q > 0.0
        q_safe = np.where(quantised, q, 1.0)
        noisy = bool(np.any(sd > 0.0))
        force = self.qn.shape == (1, 1)
        chol = (math.sqrt(float(self.qn[0, 0])) if force
                else np.linalg.cholesky(self.qn + 1e-300 * np.eye(self.qn.shape[0])).T)
        z, zp = self.z0.copy(), np.zeros_like(self.z0)
        S, log = np.zeros((z.shape[1], z.shape[1])), []
        block = 1000
        for start in range(0, burn + steps, block):
            m = min(block, burn + steps - start)
            w = rng.standard_normal((m, self.runs) if force else (m, self.runs, z.shape[1]))
            v = rng.standard_normal((m, self.runs, len(idx))) if noisy else None
            for j in range(m):
                y = ref_out + z[:, idx]
                if noisy:
                    y = y + sd * v[j]
                y = np.where(quantised, q_safe * np.rint(y / q_safe), y) - ref_out
                zh = zp + (y - zp[:, idx]) @ m_t
                u = -(zh @ k)
                if start + j >= burn:
                    e = z - zh
                    S += e.T @ e
                if record:
                    log.append((z[0].copy(), zh[0].copy(), float(u[0]), y[0] + ref_out))
                step = (u + chol * w[j])[:, None] * b_row if force else \
                    u[:, None] * b_row + w[j] @ chol
                z = z @ a_t + step
                zp = zh @ a_t + u[:, None] * b_row
        S /= steps * self.runs
        return (S, P_plus, log) if record else (S, P_plus)

    def nees(self, rn) -> float:
        """The loops' mean NEES: ``trace(P^-1 S)``."""
        S, P_plus = self.run(rn)
        return float(np.trace(np.linalg.solve(P_plus, S)))


def _noise(plant, sensor, qn, rn, model=None):
    """``(QN, RN)`` checked, the defaults where ``None``; ``model = (Ad, Bd)``: the sampled
    model the default ``RN``'s quantisation factors are fixed on."""
    q_def, r_def = default_noise(plant, sensor)
    n = len(plant.state_names)
    qn = q_def if qn is None else qn
    arr = real_array("QN", qn, f"a force variance (N^2) or a ({n}, {n}) covariance")
    if arr.size == 1:
        q = _check_cov("QN", arr.reshape(1, 1), 1, definite=False)
    else:
        q = _check_cov("QN", arr, n, definite=False)
    if rn is None:
        rn = r_def if model is None else _quantised_cov(
            model[0], model[1] if q.shape == (1, 1) else np.eye(n), sensor, q)
    r = _check_cov("RN", rn, len(sensor.index), definite=True)
    return q, r


def _measured(y, index, name="y", names=STATE_NAMES) -> np.ndarray:
    """``y[index]`` as floats, finite, or a ValueError naming the outputs (``index`` an
    integer array; ``names`` the plant's state names)."""
    n = len(names)
    try:
        arr = np.asarray(y, dtype=float)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != (n,):
        raise ValueError(f"{name} must be a measurement of {n} entries in the state's layout "
                         f"(NaN where not measured), got {y!r}")
    z = arr[index]
    if not (np.abs(z) <= MAGNITUDE_LIMIT).all():     # False for NaN too
        bad = [names[i] for i, v in zip(index, z) if not abs(v) <= MAGNITUDE_LIMIT]
        raise ValueError(f"{name}: the measured output(s) {', '.join(bad)} must be finite "
                         f"and within +-{MAGNITUDE_LIMIT:g}, got {z.tolist()}")
    return z


def _measured_floats(y, index, name="y") -> tuple:
    """The 4 entries of ``y`` as floats (the measured ones finite), or a ValueError."""
    try:
        y0, y1, y2, y3 = y
        z = (float(y0), float(y1), float(y2), float(y3))
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a measurement of 4 entries in the state's layout "
                         f"(NaN where not measured), got {y!r}") from None
    for i in index:
        if not abs(z[i]) <= MAGNITUDE_LIMIT:
            _measured(z, np.array(index, dtype=np.intp), name)       # the message
    return z


class _InfoMixin:
    """``last_info``: ``xhat[0..n-1]`` and ``innovation[i]`` per measured state index ``i``."""

    def _init_info(self, index, n=4):
        self._keys_x = [f"xhat[{i}]" for i in range(n)]
        self._keys_e = [f"innovation[{i}]" for i in index]
        self._info = dict.fromkeys(self._keys_x + self._keys_e, 0.0)
        self._info_view = MappingProxyType(self._info)

    def _record(self, x, e):
        info = self._info
        for k, v in zip(self._keys_x, x.tolist()):
            info[k] = v
        for k, v in zip(self._keys_e, e.tolist() if isinstance(e, np.ndarray) else e):
            info[k] = v

    @property
    def last_info(self) -> Mapping[str, float]:
        """Read-only: the estimate ``xhat[i]`` and the innovation ``innovation[i]`` (``i``
        the state index of each measured output) of the last update."""
        return self._info_view


def _check_dt(dt):
    return check_positive("dt", dt)


def _saturate(u, limit) -> float:
    if not (type(u) is float and math.isfinite(u)):
        u = check_real("u_prev", u)
    return min(max(u, -limit), limit)


# --------------------------------------------------------------------------------------------
# the identity
# --------------------------------------------------------------------------------------------
class FullStateEstimator(_InfoMixin):
    """The estimate is the measurement: for a sensor that measures the whole state.

    Parameters
    ----------
    dt : float or None
        Sample time (s); ``None`` (the default) fits any controller.
    plant : CartPole, Mechanism or None
        Whose state it passes on (only its state names are kept); ``None``: the
        cart-pole's.

    See Also
    --------
    Observed : a controller behind an estimator
    KalmanFilter : an estimator for a partial sensor

    Notes
    -----
    ``reads`` is the full state; ``last_info`` holds ``xhat[0..n-1]`` (no innovation).
    """

    def __init__(self, dt=None, *, plant=None):
        self._dt = None if dt is None else _check_dt(dt)
        self._names = STATE_NAMES if plant is None else plant_state_names(plant)
        self._all = np.arange(len(self._names))
        self._init_info((), len(self._names))

    dt = property(lambda self: self._dt, doc="Sample time (s) or ``None`` (any).")
    reads = property(lambda self: self._names, doc="Every state name of its plant.")

    def reset(self) -> None:
        """Nothing to forget."""
        self._record(np.zeros(len(self._names)), ())

    def update(self, t, y, u_prev=0.0) -> np.ndarray:
        """``y`` itself, as a float array (4,).

        Parameters
        ----------
        t : float
            Time (s), unused.
        y : array_like (n,)
            The full state.
        u_prev : float
            Unused.
        """
        x = _measured(y, self._all, names=self._names)
        self._record(x, ())
        return x

    def __repr__(self) -> str:
        return f"FullStateEstimator(dt={self._dt!r})"


# --------------------------------------------------------------------------------------------
# the steady-state Kalman filter
# --------------------------------------------------------------------------------------------
#: Layout of :func:`kalman_filter_step`'s parameters ``o`` (from offset ``base``): ``Ad`` row
#: by row (16), ``Bd`` (4), the filter gain in the state's layout ``M4`` (16, zero columns
#: for unmeasured outputs), ``s_eq`` (4), the measured mask (4), the force limit (1).
KF_OPTIONS_SIZE = 45
#: Offsets in that layout: ``Ad``, ``Bd``, ``M4``, ``s_eq``, the mask, the force limit.
KF_AD, KF_BD, KF_GAIN, KF_S_EQ, KF_MASK, KF_FORCE_LIMIT = 0, 16, 20, 36, 40, 44


@register_jitable
def kalman_filter_step(x0, x1, x2, x3, z0, z1, z2, z3, u, started, o, base):
    """One filter-form Kalman update on floats, written once: :class:`KalmanFilter` calls it
    and a fused kernel can compile it (the numba-compilable law of an observed controller).

    ``x0..x3``: the previous estimate (deviation from ``s_eq``); ``z0..z3``: the measurement
    in the state's layout (entries outside the mask are not read); ``u``: the held force
    (saturated here); ``started``: 0 at the first update (no prediction); ``o[base:]``:
    :data:`KF_OPTIONS_SIZE` parameters. Returns the new estimate (deviation) and the
    innovation in the state's layout (0 where not measured), the angle's wrapped.
    """
    A, b, M, r, mk = base + KF_AD, base + KF_BD, base + KF_GAIN, base + KF_S_EQ, base + KF_MASK
    lim = o[base + KF_FORCE_LIMIT]
    u = min(max(u, -lim), lim)
    if started > 0.0:
        p0 = o[A] * x0 + o[A + 1] * x1 + o[A + 2] * x2 + o[A + 3] * x3 + o[b] * u
        p1 = o[A + 4] * x0 + o[A + 5] * x1 + o[A + 6] * x2 + o[A + 7] * x3 + o[b + 1] * u
        p2 = o[A + 8] * x0 + o[A + 9] * x1 + o[A + 10] * x2 + o[A + 11] * x3 + o[b + 2] * u
        p3 = o[A + 12] * x0 + o[A + 13] * x1 + o[A + 14] * x2 + o[A + 15] * x3 + o[b + 3] * u
    else:
        p0, p1, p2, p3 = x0, x1, x2, x3
    e0 = z0 - o[r] - p0 if o[mk] > 0.0 else 0.0
    e1 = z1 - o[r + 1] - p1 if o[mk + 1] > 0.0 else 0.0
    e2 = wrap_angle(z2 - o[r + 2] - p2) if o[mk + 2] > 0.0 else 0.0
    e3 = z3 - o[r + 3] - p3 if o[mk + 3] > 0.0 else 0.0
    n0 = p0 + (o[M] * e0 + o[M + 1] * e1 + o[M + 2] * e2 + o[M + 3] * e3)
    n1 = p1 + (o[M + 4] * e0 + o[M + 5] * e1 + o[M + 6] * e2 + o[M + 7] * e3)
    n2 = p2 + (o[M + 8] * e0 + o[M + 9] * e1 + o[M + 10] * e2 + o[M + 11] * e3)
    n3 = p3 + (o[M + 12] * e0 + o[M + 13] * e1 + o[M + 14] * e2 + o[M + 15] * e3)
    return n0, n1, n2, n3, e0, e1, e2, e3


class KalmanFilter(_InfoMixin):
    """Discrete steady-state Kalman filter on the zero-order-hold linearisation.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Linearised about ``s_eq`` (frictionless part, :func:`plant.linearize`) and sampled
        with a zero-order hold at ``dt`` (:func:`plant.discretize`). Only the matrices, the
        state names, the angles and the force limit are kept.
    sensor : plant.Sensor or None
        Which outputs ``y`` holds (``sensor.index``, by the plant's state names,
        :meth:`plant.Sensor.on`); its resolution and noise give the default ``RN``.
        Default the plant's encoders (:meth:`plant.Sensor.encoders`: every coordinate; on
        the cart-pole :data:`plant.ENCODERS`, x and theta).
    dt : float
        Sample time (s), > 0.
    QN : float or array_like or None
        Process noise: the variance (N^2, or (N m)^2 for a torque) of a held input
        disturbance, or an (n, n) state covariance. Default :func:`default_noise`.
    RN : array_like or None
        Measurement covariance (p, p), or p variances, positive definite. Default
        :func:`default_noise`.
    s_eq : array_like of n or None
        Operating point (an equilibrium), default the plant's target (the cart-pole's:
        upright at ``x = 0``).
    x0 : array_like of n or None
        Initial estimate (absolute state), default ``s_eq``.
    force_limit : float or None
        Saturation applied to ``u_prev`` before predicting (the actuator's); default the
        plant's force limit.

    Attributes
    ----------
    L : ndarray (4, p)
        python-control's ``dlqe`` gain, predictor form.
    M : ndarray (4, p)
        Filter gain used by :meth:`update`.
    P : ndarray (4, 4)
        Steady-state covariance of the prediction.
    poles : ndarray
        ``eig(Ad - L C)``, the estimation-error poles.

    See Also
    --------
    ExtendedKalmanFilter : on the nonlinear model
    Observed : a controller behind an estimator
    LQG : LQR behind this filter

    Notes
    -----
    The linear model leaves the dry friction out (module notes). The innovation of every
    measured angle is wrapped to ``[-pi, pi)``. On a plant whose state is the cart-pole's
    ``[x, x_dot, theta, theta_dot]`` the update is the compiled :func:`kalman_filter_step`
    (which an observed controller's compiled law runs too); on another it is the same
    arithmetic on arrays, and :attr:`step_options` is ``None``.

    Examples
    --------
    >>> from plant.mechanisms import double_cart_pole
    >>> kf = KalmanFilter(double_cart_pole(), dt=0.01)
    >>> kf.reads, kf.M.shape
    (('x', 'theta1', 'theta2'), (6, 3))
    """

    def __init__(self, plant, sensor=None, dt=0.01, QN=None, RN=None, *, s_eq=None,
                 x0=None, force_limit=None):
        import control as ct

        plant = check_design_plant(plant)
        names = tuple(plant.state_names)
        n = len(names)
        self._names = names
        self._sensor = _check_sensor(sensor, plant)
        self._dt = _check_dt(dt)
        ref = np.array(plant.target, dtype=float) if s_eq is None else \
            check_state("s_eq", s_eq, n)
        try:
            sysc = linearize(plant, s_eq=ref)
        except ValueError as exc:
            raise ValueError(f"s_eq must be an equilibrium: {exc}") from None
        sysd = discretize(sysc, self._dt)
        a, b = np.array(sysd.A, dtype=float), np.array(sysd.B, dtype=float)
        idx = self._sensor.index
        c = np.eye(n)[list(idx)]
        if RN is None and self._sensor.full_state and not any(self._sensor.resolution) \
                and not any(self._sensor.noise_std):
            raise ValueError(f"sensor: {self._sensor.name!r} measures the whole state exactly "
                             "(no noise, no quantisation), so a Kalman filter has nothing to "
                             "weigh; pass the measurement on (controllers.FullStateEstimator) "
                             "or give RN")
        q, r = _noise(plant, self._sensor, QN, RN, model=(a, b))
        g = b if q.shape == (1, 1) else np.eye(n)
        try:
            L, P, E = ct.dlqe(a, g, c, q, r)
        except Exception as exc:    # python-control / slycot raise several types
            raise ValueError(f"QN, RN, sensor: no stabilising Kalman gain ({exc}); the "
                             f"outputs {self._sensor.outputs} must make every unstable or "
                             "marginal mode observable (the cart's position needs x)") from exc
        L, P = np.asarray(L, dtype=float), np.asarray(P, dtype=float)
        if not (np.all(np.isfinite(L)) and np.max(np.abs(E)) < 1.0):
            raise ValueError("QN, RN: the estimator is not asymptotically stable (poles "
                             f"{np.round(E, 6).tolist()})")
        M = P @ c.T @ np.linalg.inv(c @ P @ c.T + r)
        self._A, self._B, self._C, self._M, self._L, self._P = a, b, c, M, L, P
        self._E = np.asarray(E)
        self._QN, self._RN, self._G = q, r, g
        for arr in (a, b, c, M, L, P, self._E, q, r, ref):
            arr.setflags(write=False)
        self._ref = ref
        self._idx = idx
        self._x0 = (ref.copy() if x0 is None else check_state("x0", x0, n)) - ref
        lim = plant.force_limit if force_limit is None else \
            check_positive("force_limit", force_limit, allow_inf=True)
        self._limit = float(lim)
        self._wrap = np.array(angle_rows(plant, idx), dtype=np.intp)
        self._ia = np.array(idx, dtype=np.intp)
        self._o = None
        if _fused_layout(plant):
            m4 = np.zeros((4, 4))
            m4[:, list(idx)] = M
            mask = np.zeros(4)
            mask[list(idx)] = 1.0
            self._o = tuple(float(v) for v in np.concatenate(
                [a.ravel(), b.ravel(), m4.ravel(), ref, mask, [self._limit]]))
        self._init_info(idx, n)
        self.reset()

    # -- the Estimator interface ----------------------------------------------------------
    dt = property(lambda self: self._dt, doc="Sample time (s).")

    @property
    def reads(self) -> tuple:
        """The sensor outputs the filter reads."""
        return self._sensor.outputs

    def reset(self) -> None:
        """Back to the initial estimate; the next update only corrects."""
        self._x = tuple(float(v) for v in self._x0)
        self._started = 0.0
        self._record(self._x0 + self._ref, np.zeros(len(self._idx)))

    def _update_arrays(self, y, u_prev) -> np.ndarray:
        """The filter's update on arrays (a plant of any state length): the same steps as
        :func:`kalman_filter_step`."""
        z = _measured(y, self._ia, names=self._names)
        u = _saturate(u_prev, self._limit)
        x = np.array(self._x)
        if self._started > 0.0:
            x = self._A @ x + self._B[:, 0] * u
        e = z - self._ref[self._ia] - x[self._ia]
        for j in self._wrap:
            e[j] = wrap_angle(float(e[j]))
        x = x + self._M @ e
        self._started = 1.0
        self._x = tuple(x.tolist())
        out = self._ref + x
        self._record(out, e)
        return out

    def update(self, t, y, u_prev=0.0) -> np.ndarray:
        """Predict with the held force ``u_prev`` (saturated), correct with ``y``.

        Parameters
        ----------
        t : float
            Time (s), unused (the filter is time-invariant).
        y : array_like (n,)
            Measurement in the state's layout, NaN where not measured.
        u_prev : float
            Force (N) commanded at the previous update; ignored at the first.

        Returns
        -------
        ndarray (n,)
            The estimate of the absolute state.

        Raises
        ------
        ValueError
            For a measured output that is NaN, infinite or beyond
            ``+-plant.validation.MAGNITUDE_LIMIT`` (refused before the estimate changes,
            so that no estimate leaves the filter non-finite).
        """
        if self._o is None:
            return self._update_arrays(y, u_prev)
        z = _measured_floats(y, self._idx)
        u = _saturate(u_prev, self._limit)
        x = self._x
        r = kalman_filter_step(x[0], x[1], x[2], x[3], z[0], z[1], z[2], z[3], u,
                               self._started, self._o, 0)
        self._started = 1.0
        self._x = r[:4]
        ref = self._o[36:40]
        out = [ref[0] + r[0], ref[1] + r[1], ref[2] + r[2], ref[3] + r[3]]
        info = self._info
        for k, v in zip(self._keys_x, out):
            info[k] = v
        for k, i in zip(self._keys_e, self._idx):
            info[k] = r[4 + i]
        return np.array(out)

    # -- configuration (read-only) ------------------------------------------------------
    sensor = property(lambda self: self._sensor, doc="The sensor it reads.")
    L = property(lambda self: self._L, doc="``dlqe`` gain (predictor form) (4, p).")
    M = property(lambda self: self._M, doc="Filter gain (4, p), ``L = Ad M``.")
    P = property(lambda self: self._P, doc="Steady-state prediction covariance (4, 4).")
    poles = property(lambda self: self._E, doc="Estimator poles ``eig(Ad - L C)``.")
    QN = property(lambda self: self._QN, doc="Process-noise covariance (1x1 force or 4x4).")
    RN = property(lambda self: self._RN, doc="Measurement covariance (p, p).")
    G = property(lambda self: self._G, doc="Process-noise input matrix (``Bd`` or ``I``).")
    A = property(lambda self: self._A, doc="Sampled state matrix ``Ad`` (4, 4).")
    B = property(lambda self: self._B, doc="Sampled input matrix ``Bd`` (4, 1).")
    C = property(lambda self: self._C, doc="Output rows (p, 4).")
    s_eq = property(lambda self: self._ref, doc="Operating point (4,).")
    force_limit = property(lambda self: self._limit, doc="Saturation of ``u_prev`` (N).")

    @property
    def x0(self) -> np.ndarray:
        """The initial estimate (absolute state)."""
        return self._x0 + self._ref

    state_names = property(lambda self: self._names, doc="The plant's state names.")

    @property
    def step_options(self) -> tuple | None:
        """The parameters of :func:`kalman_filter_step` (:data:`KF_OPTIONS_SIZE` floats);
        ``None`` for a plant whose state is not the cart-pole's (no compiled step)."""
        return self._o

    @property
    def label(self) -> str:
        """Short description for tables: what it reads and its slowest pole."""
        return (f"KF({', '.join(self._sensor.outputs)} from {self._sensor.name}, "
                f"max|z|={np.max(np.abs(self._E)):.4g})")

    def linear_estimator(self) -> LinearEstimator:
        """The filter as a :class:`LinearEstimator` (the margin analysis' seam)."""
        return LinearEstimator(np.array(self._A), np.array(self._B), np.array(self._C),
                               np.array(self._M), self._dt, self._idx, np.array(self._ref),
                               self._names)

    def __repr__(self) -> str:
        return (f"KalmanFilter(dt={self._dt!r}, reads={self.reads}, "
                f"poles |z| <= {np.max(np.abs(self._E)):.4g})")


# the EKF lives in its own module; it is part of this one's interface
