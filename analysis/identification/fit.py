"""The cart-pole's fit: its parameters fitted to logged runs and a model checked on a
held-out run (what :func:`~analysis.identification.grey_box.identify` and
:func:`~analysis.identification.grey_box.validate` run for a cart-pole), and the method
that a mechanism's fit (:mod:`analysis.identification.mechanism_fit`) shares with it: the
segments and their first guesses, the two weighted passes of the Levenberg-Marquardt
iteration, the standard errors, the settings and the records.

The log holds time, cart position, rod angle and the force the actuator applied, or the
actuator's command (a voltage or a normalised command, :mod:`plant.actuator`; no
velocities); several runs are fitted together, sharing the physical parameters, each with
its own segments. What to fit and how is one frozen record, :class:`IdentificationSettings`
(with the log's angle convention: ``theta_offset``, ``theta_sign``). The fit is grey-box on the plant's own model: every prediction is a run of the
one compiled step, :func:`plant.simulator.advance`, with candidate parameters; the equations
of motion are not restated here.

Method: segmented output error (multiple shooting)
--------------------------------------------------
An upright cart-pole is open-loop unstable (and a hanging one barely damped), so a single
simulation of a long log drifts away from it whatever the parameters. The log is therefore
cut into segments of ``segment`` seconds (0.5 s by default). Each segment starts from its
own free initial state ``[x, x_dot, theta, theta_dot]`` (velocities first guessed from
differences of the measurements) and is simulated with the logged force held over each
sample interval (zero-order hold, the log's own time steps). The residuals are the
differences between simulated and measured ``x`` and ``theta`` at every sample. The
physical parameters (shared by every segment) and the segments' initial states are fitted
together by a Levenberg-Marquardt iteration (Marquardt's scaling; steps projected onto
bounds keeping masses and length positive and friction non-negative), with a Jacobian from
central differences grouped by segment: each segment's initial state moves only its own
residuals, so the whole Jacobian costs ``2 (p + 4)`` runs of the log for ``p`` fitted
parameters, and the normal equations are solved through the Schur complement of the
segments' 4 x 4 blocks.

Two passes: the first weighs ``x`` and ``theta`` by a scale of their motion, the second
reweighs each by the first pass's residual RMS (so each channel counts by its own noise) and
restarts from the first pass's estimate. Standard errors are the usual ``s^2 (J^T J)^-1``
of the final pass (the physical block of it); with quantised, correlated errors they are
indicative rather than exact.

The dead zone
-------------
The paper's friction (``"paper"``, eq. 21) is a dead zone on the input: no force moves the
cart while ``|u| < mu (M+m) g``. It depends on the logged ``u`` alone, never on the state,
so the model stays continuous in every parameter and is piecewise smooth in ``mu`` (its
derivative jumps only where a logged ``|u|`` crosses the threshold). It is fitted as a
parameter of the exact model: the sum over many samples with different ``|u|`` is smooth in
``mu``, and the central-difference step (1e-4 relative) is far larger than the spacing of
those kinks. When the forces seldom exceed the dead zone (fewer than
:data:`MIN_ABOVE_DEAD_ZONE` of the samples), ``mu`` (and, with no force reaching the cart,
``M`` and ``m``) cannot be identified: :func:`identify` warns with
:class:`IdentifiabilityWarning`.

Stick-slip friction
-------------------
The velocity-dependent dry-friction models (``"coulomb"``, ``"stiction"``, ``"stribeck"``,
each optionally asymmetric: Karnopp's stick-slip form, :func:`plant.dynamics.accelerations`)
are discontinuous in the state, not in the input: they are run exactly too, but their cost
is rough and a fit can stop in a local minimum. The cost is narrow (a fraction of a
per cent in ``mu`` or ``M`` moves x's residual by several times an encoder's noise) and not
convex in a segment's initial velocity: each reversal of the cart switches the friction's
sign at the step where the velocity enters the stiction band, and a stuck phase forgets the
velocity before it. The first pass weighed by the motion lets ``theta``'s residuals outweigh
``x``'s, so the channel that shows the friction hardly counts. So for these models the passes
run twice, the first pass weighed by the motion and by the log's noise, and the fit with the
lower ``sum((residual / noise)^2)`` is kept; shorter segments (0.25 s) help most.
docs/identification.md measures it on a Coulomb cart (the run and its numbers are in
docs/results.md). The friction's parameters come back within some per cent, not to their
standard errors. :class:`ModelFitWarning` says so whenever the
residuals stay far above the log's own noise (:func:`noise_rms`).

Validation
----------
:func:`validate` holds a model's parameters fixed and fits only each segment's initial state
to a held-out log, so its residuals measure the model; :func:`fit_percent` is MATLAB
``compare``'s normalised fit of the prediction. Which friction model explains a log best is
:func:`analysis.identification.friction.compare_friction`.

Any mechanism
-------------
A :class:`plant.Mechanism`'s log is fitted by the same method on the mechanism's own step:
:mod:`analysis.identification.mechanism_fit`.

Log files
---------
:func:`analysis.identification.logfile.read_log` reads the CSV (header ``t,x,theta,u`` in SI units) and
:func:`analysis.identification.logfile.check_log` checks a log's columns.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

import numba
import numpy as np

from plant import PAPER, PlantParams
from plant.dynamics import INTEGRATOR_CODES, accel_kernel
from plant.params import (ACTUATORS, FRICTION_CODES, FRICTION_MODELS, FRICTION_PARAMETERS,
                          STICTION_RATIO_MAX)
from plant.simulator import advance, check_integrator
from plant.validation import check_choice, check_int, check_real

from analysis.identification.logfile import check_log, column

__all__ = ["Identification", "IdentificationSettings", "Validation", "IdentifiabilityWarning",
           "ModelFitWarning", "noise_rms", "fit_percent", "FITTABLE", "MIN_ABOVE_DEAD_ZONE"]

#: Parameters :func:`identify` can fit (fields of :class:`plant.PlantParams`).
FITTABLE = ("M", "m", "l", "J", "b", "mu", "k_v", "k_e", "stiction_ratio",
            "stribeck_velocity", "mu_asymmetry")
#: The smallest fraction of samples with ``|u|`` above the dead zone that identifies ``mu``.
MIN_ABOVE_DEAD_ZONE = 0.02
#: A fitted parameter whose relative standard error exceeds this is reported unidentified.
MAX_RELATIVE_STDERR = 0.25
#: Residuals above this many times the measurement noise's estimate are a poor fit.
MAX_NOISE_RATIO = 3.0

_KERNEL_INDEX = {"M": 0, "m": 1, "l": 2, "J": 3, "b": 4, "mu": 5, "stiction_ratio": 8,
                 "stribeck_velocity": 9, "mu_asymmetry": 10}
#: Longest shooting segment (s) :func:`identify` accepts; one longer than the log is the
#: whole log (single shooting).
MAX_SEGMENT = 1000.0
#: Most iterations of each least-squares pass.
MAX_ITER = 10_000
#: Fewest samples of a shooting segment.
MIN_SEGMENT_ROWS = 10
#: Most rows of a log :func:`identify` fits: a fit takes some 300 to 2 000 evaluations of
#: the model, each about 1 us per row on one core, so 10^5 rows take up to a few minutes;
#: decimate (or cut) a longer log.
MAX_ROWS = 100_000
_LOWER = {"M": 1e-6, "m": 1e-6, "l": 1e-6, "J": 0.0, "b": 0.0, "mu": 0.0, "k_v": 1e-9,
          "k_e": 0.0, "stiction_ratio": 1.0, "stribeck_velocity": 1e-5, "mu_asymmetry": -1.0}
_UPPER = {"stiction_ratio": STICTION_RATIO_MAX, "mu_asymmetry": 1.0}
_FRICTION_ONLY = ("stiction_ratio", "stribeck_velocity", "mu_asymmetry")
_BIG = 1e6      # a diverged segment's residual entries are held at this size (finite)


class IdentifiabilityWarning(UserWarning):
    """The data cannot identify a parameter (no excitation of it, or a huge uncertainty).

    See Also
    --------
    identify : warns with it
    ModelFitWarning : the other warning of a fit
    """


class ModelFitWarning(UserWarning):
    """The fitted model does not explain the log: its residuals are far above the
    measurement noise (a wrong friction model, units, or a command logged as ``u`` instead
    of the applied force; or a local minimum from a poor start).

    See Also
    --------
    identify : warns with it
    IdentifiabilityWarning : the other warning of a fit
    """


# --------------------------------------------------------------------------- the model run
@numba.njit(cache=True, nogil=True)
def _shoot(p, X0, starts, uprev, t, u, friction, integrator, out):
    """Simulate every segment ``k`` from ``X0[k]`` at sample ``starts[k]`` up to (not
    including) ``starts[k+1]``, writing the states into ``out`` (N, 4); ``uprev[k]`` is the
    force before the segment (the paper's scheme starts from that step's accelerations). A
    diverged segment keeps its last finite state."""
    S = np.empty((2, 4))
    acc = np.empty(2)
    n_seg = starts.shape[0] - 1
    for k in range(n_seg):
        i0 = starts[k]
        i1 = starts[k + 1]
        for j in range(4):
            S[0, j] = X0[k, j]
            out[i0, j] = X0[k, j]
        acc[0], acc[1] = accel_kernel(S[0, 1], S[0, 2], S[0, 3], uprev[k], p[0], p[1], p[2],
                                      p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10],
                                      friction)
        dead = False
        for i in range(i0, i1 - 1):
            if not dead:
                status = advance(S, 0, acc, u[i], p, friction, integrator, t[i + 1] - t[i],
                                 np.inf)
                if status == 0:
                    for j in range(4):
                        S[0, j] = S[1, j]
                else:
                    dead = True
            for j in range(4):
                out[i + 1, j] = S[0, j] if not dead else _BIG
    return out


class _Problem:
    """The least-squares problem: parameter vector ``z = [fitted physical..., X0.ravel()]``.

    ``u`` is the logged drive: the force, or the actuator's command (a normalised one
    already saturated); the model's force is ``k_v u`` and the back-EMF ``k_e`` joins the
    viscous friction ``b`` (both damp the cart by its velocity)."""

    def __init__(self, base, fit, t, x, theta, u, starts, friction, integrator, uprev=None):
        self.base = np.array(base.kernel_args(), dtype=float)
        self.k_v, self.k_e = float(base.k_v), float(base.k_e)
        self.fit = fit
        self.idx = [_KERNEL_INDEX.get(n, -1) for n in fit]
        self.t, self.x, self.theta, self.u = t, x, theta, u
        self.starts = starts
        # the force before each segment: the sample before it, or its own at a run's start
        self.uprev = (np.asarray(uprev, dtype=float) if uprev is not None
                      else u[np.maximum(starts[:-1] - 1, 0)])
        self.n_seg = len(starts) - 1
        self.friction = FRICTION_CODES[friction]
        self.integrator = INTEGRATOR_CODES[integrator]
        self.out = np.empty((len(t), 4))
        self.rows = (0, 2)                 # the state columns of the measured x and theta
        self.w = np.ones(2)
        self.jacobian_runs = 2 * (len(self.idx) + 4)

    def unpack(self, z):
        """The kernel's parameters, the actuator's gain and the segments' initial states."""
        p = self.base.copy()
        k_v, k_e = self.k_v, self.k_e
        for name, i, v in zip(self.fit, self.idx, z[:len(self.idx)]):
            if name == "k_v":
                k_v = v
            elif name == "k_e":
                k_e = v
            else:
                p[i] = v
        p[4] += k_e
        return p, k_v, z[len(self.idx):].reshape(self.n_seg, 4)

    def simulate(self, z):
        p, k_v, X0 = self.unpack(z)
        u, uprev = (self.u, self.uprev) if k_v == 1.0 else (k_v * self.u, k_v * self.uprev)
        return _shoot(p, X0, self.starts, uprev, self.t, u, self.friction,
                      self.integrator, self.out).copy()

    def residuals(self, z):
        s = self.simulate(z)
        return np.concatenate([(s[:, 0] - self.x) * self.w[0],
                               (s[:, 2] - self.theta) * self.w[1]])

    def jacobian(self, z):
        """The Jacobian in its block form ``(Jp, D)``: ``Jp`` (2N, p) the derivatives by the
        physical parameters, ``D`` (2N, 4) those by the initial state of the row's own
        segment (zero for every other segment). Central differences: a parameter ``z_j``
        moved by ``1e-4 max(|z_j|, 1e-2)``, the ``c``-th initial state of every segment at
        once by ``1e-6 max(1, max_k |X0[k, c]|)`` (each segment's moves only its own
        rows)."""
        n_p = len(self.idx)
        Jp = np.empty((2 * len(self.t), n_p))
        for j in range(n_p):
            h = 1e-4 * max(abs(z[j]), 1e-2)
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            Jp[:, j] = (self.residuals(zp) - self.residuals(zm)) / (2 * h)
        D = np.empty((2 * len(self.t), 4))
        for c in range(4):
            h = 1e-6 * max(1.0, np.max(np.abs(z[n_p + c::4])))
            zp, zm = z.copy(), z.copy()
            zp[n_p + c::4] += h
            zm[n_p + c::4] -= h
            D[:, c] = (self.residuals(zp) - self.residuals(zm)) / (2 * h)
        return Jp, D

    def normal_equations(self, jac, r):
        """The blocks of ``J^T J`` and ``J^T r``, assembled from the block form without ever
        forming ``J``: ``P`` (p, p), ``B`` (K, p, 4), ``S`` (K, 4, 4) for the K segments,
        ``gp`` (p,) and ``gs`` (K, 4)."""
        Jp, D = jac
        n, n_p, K = len(self.t), Jp.shape[1], self.n_seg
        at = self.starts[:-1]
        S = np.zeros((K, 4, 4))
        B = np.zeros((K, n_p, 4))
        gs = np.zeros((K, 4))
        for half in (slice(0, n), slice(n, 2 * n)):
            d, jp, rr = D[half], Jp[half], r[half]
            S += np.add.reduceat(d[:, :, None] * d[:, None, :], at, axis=0)
            B += np.add.reduceat(jp[:, :, None] * d[:, None, :], at, axis=0)
            gs += np.add.reduceat(d * rr[:, None], at, axis=0)
        return Jp.T @ Jp, B, S, Jp.T @ r, gs


def _solve_blocks(P, B, S, gp, gs, lam):
    """Solve ``(A + lam diag(A)) dz = -g`` for the bordered block-diagonal ``A`` by the Schur
    complement on the physical parameters (only 4 x 4 and p x p solves); return ``dz`` and
    the Schur complement."""
    # Marquardt's scaling, floored so that a parameter the log does not move (a zero
    # column) stays put instead of making the system singular
    i4 = range(S.shape[1])
    ds = S[:, i4, i4]
    ds = np.maximum(ds, 1e-12 * max(float(ds.max()), 1e-300))
    dp = np.diag(P)
    dp = np.maximum(dp, 1e-12 * max(float(dp.max()) if dp.size else 0.0, 1e-300))
    Sd = S.copy()
    Sd[:, i4, i4] += (lam if lam > 0 else 1e-12) * ds
    Y = np.linalg.solve(Sd, np.transpose(B, (0, 2, 1)))        # (K, 4, p)
    y = np.linalg.solve(Sd, gs[:, :, None])[:, :, 0]           # (K, 4)
    schur = P + lam * np.diag(dp) - np.einsum("kpi,kiq->pq", B, Y)
    rhs = -gp + np.einsum("kpi,ki->p", B, y)
    step_p = np.linalg.solve(schur + (0.0 if lam > 0 else 1e-12) * np.diag(dp), rhs)
    step_s = -y - np.einsum("kip,p->ki", Y, step_p)
    return np.concatenate([step_p, step_s.ravel()]), schur


@dataclass
class _Fit:
    z: np.ndarray
    cost: float
    schur: np.ndarray       # J^T J reduced to the physical parameters (inverse: covariance)
    nfev: int
    success: bool
    message: str


def _levenberg_marquardt(prob, z, bounds, max_iter) -> _Fit:
    """Minimise ``0.5 |r(z)|^2`` subject to ``lo <= z <= hi`` (``bounds``) by
    Levenberg-Marquardt with Marquardt's scaling (``J^T J + lambda diag(J^T J)``), steps
    projected onto the bounds.
    The normal equations are small (fitted parameters plus four per segment) and assembled
    from the Jacobian's block structure, so each iteration costs one grouped Jacobian and a
    few trial runs of the log."""
    r = prob.residuals(z)
    cost = 0.5 * float(r @ r)
    lam = 1e-3
    nfev = 1
    message = f"stopped after {max_iter} iterations"
    success = False
    for _ in range(max_iter):
        blocks = prob.normal_equations(prob.jacobian(z), r)
        nfev += prob.jacobian_runs
        improved = False
        while lam < 1e12:
            try:
                step, _ = _solve_blocks(*blocks, lam)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            zn = np.clip(z + step, *bounds)
            rn = prob.residuals(zn)
            nfev += 1
            cn = 0.5 * float(rn @ rn)
            if np.isfinite(cn) and cn < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            success = True
            message = "no step reduces the residuals further (converged)"
            break
        rel = (cost - cn) / max(cost, 1e-300)
        z, r, cost = zn, rn, cn
        lam = max(lam / 10.0, 1e-12)
        if rel < 1e-10:
            success = True
            message = "relative reduction of the residuals below 1e-10 (converged)"
            break
    blocks = prob.normal_equations(prob.jacobian(z), r)
    nfev += prob.jacobian_runs
    try:
        _, schur = _solve_blocks(*blocks, 0.0)
    except np.linalg.LinAlgError:
        schur = np.zeros_like(blocks[0])
    return _Fit(z=z, cost=cost, schur=schur, nfev=nfev, success=success, message=message)


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify` (frozen).

    Attributes
    ----------
    params : PlantParams or MechanismParams
        The identified plant: the fitted values, the others as given (``known``; for a
        mechanism its parameter values, ``mechanism.with_params(**params)``).
    fit : tuple of str
        The fitted parameter names.
    estimates, stderr : mapping
        Fitted value and standard error per fitted name.
    residual_rms : mapping
        RMS of the final residuals per channel, ``{"x": m, "theta": rad}`` (for a
        mechanism, per coordinate).
    noise_rms : mapping
        The measurement noise per channel as estimated from the log alone
        (:func:`noise_rms`), the floor the residuals can reach.
    t : ndarray (N,)
        The log's time.
    measured : ndarray (N, 2)
        The logged ``x`` and ``theta`` (a mechanism's coordinates, in order).
    fitted : ndarray (N, 4)
        The fitted model's state at each sample (segment by segment).
    u : ndarray (N,)
        The logged force (or the actuator's command, in its units).
    segment_starts : ndarray
        Sample index where each segment starts (and the log's length last).
    run_starts : ndarray
        Sample index where each run starts (and the log's length last); ``t``,
        ``measured``, ``fitted`` and ``u`` hold the runs end to end.
    nfev : int
        Runs of the whole log the fit took.
    success : bool
        The optimiser's convergence flag.
    message : str
        The optimiser's message.

    See Also
    --------
    identify : makes one
    """

    params: PlantParams
    fit: tuple
    estimates: Mapping
    stderr: Mapping
    residual_rms: Mapping
    noise_rms: Mapping
    t: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    fitted: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    segment_starts: np.ndarray = field(repr=False)
    run_starts: np.ndarray = field(repr=False)
    nfev: int = 0
    success: bool = True
    message: str = ""

    def interval(self, name: str, level: float = 0.95) -> tuple:
        """The symmetric normal confidence interval ``(low, high)`` of a fitted parameter.

        Parameters
        ----------
        name : str
            A fitted parameter's name.
        level : float
            Confidence level in (0, 1).
        """
        if name not in self.estimates:
            raise ValueError(f"name must be one of the fitted {', '.join(self.fit)}; got "
                             f"{name!r}")
        if not (isinstance(level, float) and 0.0 < level < 1.0):
            raise ValueError(f"level must be a float in (0, 1), got {level!r}")
        from statistics import NormalDist

        z = NormalDist().inv_cdf(0.5 + level / 2.0)
        e, s = self.estimates[name], self.stderr[name]
        return (e - z * s, e + z * s)

    @property
    def intervals(self) -> dict:
        """95 % confidence intervals of every fitted parameter."""
        return {n: self.interval(n) for n in self.fit}

    def table(self) -> list:
        """Rows ``(name, estimate, stderr, low, high)`` of the fitted parameters (floats)."""
        return [(n, self.estimates[n], self.stderr[n], *self.interval(n)) for n in self.fit]


def _plant_base(known, friction) -> PlantParams:
    if known is None:
        base = PAPER
    elif isinstance(known, PlantParams):
        base = known
    elif isinstance(known, Mapping):
        names = {f for f in PlantParams.__dataclass_fields__}
        extra = sorted(set(known) - names)
        if extra:
            raise ValueError(f"known: unknown parameter {extra[0]!r}; the fields are "
                             f"{', '.join(sorted(names))}")
        base = replace(PAPER, **known)
    else:
        raise TypeError(f"known must be a PlantParams, a mapping or None, got "
                        f"{type(known).__name__}")
    if friction is not None:
        if not isinstance(friction, str) or friction not in FRICTION_MODELS:
            raise ValueError(f"friction must be one of {', '.join(map(repr, FRICTION_MODELS))}"
                             f" or None; got {friction!r}")
        base = replace(base, friction=friction)
    return base


def noise_rms(y) -> float:
    """The RMS of a measurement's noise estimated from the log alone: ``std(second
    difference) / sqrt(6)``, exact for white noise on a signal that is smooth at the
    sampling rate (too high for slow sampling), and at least ``q / sqrt(12)`` for a signal
    quantised to a step ``q`` (an encoder).

    Parameters
    ----------
    y : array_like (N,)
        A measured signal at its sampling rate.

    Returns
    -------
    float
    """
    y = np.asarray(y, dtype=float)
    d2 = np.diff(y, 2)
    est = float(np.sqrt(np.mean(d2 * d2) / 6.0)) if d2.size else 0.0
    # a quantised signal (every step a whole number of one quantum q) moving less than q per
    # sample is a staircase whose second differences undercount its error, RMS q / sqrt(12)
    steps = np.abs(np.diff(y))
    steps = steps[steps > 1e-12 * max(float(np.max(np.abs(y))), 1e-300)]
    if steps.size >= 10:
        q = float(np.min(steps))
        k = steps / q
        if np.all(np.abs(k - np.round(k)) < 1e-3):
            est = max(est, q / math.sqrt(12.0))
    return est


def _velocity(t, y, window, at):
    """Slope of ``y`` at the samples ``at`` by a least-squares line over about ``window``
    samples each side."""
    n = len(y)
    v = np.empty(len(at))
    for j, i in enumerate(at):
        a, b = max(0, i - window), min(n, i + window + 1)
        tt = t[a:b] - t[a:b].mean()
        v[j] = np.dot(tt, y[a:b] - y[a:b].mean()) / max(np.dot(tt, tt), 1e-300)
    return v


# --------------------------------------------------------------------------- the settings
@dataclass(frozen=True)
class IdentificationSettings:
    """How :func:`identify` and :func:`validate` read and fit a log, validated once.

    Attributes
    ----------
    fit : tuple of str
        The parameters to fit, from :data:`FITTABLE` (``J`` only with ``m`` or ``l`` known:
        the rod's equation sees ``l + J / (m l)`` alone). ``mu`` is dropped when the friction
        model is ``"none"``. :func:`validate` fits none. For a :class:`plant.Mechanism`
        (``identify(..., known=mechanism)``), names of its parameters, checked by
        :func:`identify`; a fit may not mix a name of :data:`FITTABLE` with one outside it
        (the cart-pole cannot fit the other).
    friction : {"paper", "coulomb", "stiction", "stribeck", "none"} or None
        The friction model to fit (None: ``known``'s). :func:`validate` runs the given
        plant's. The parameters of the dry-friction models (``stiction_ratio``,
        ``stribeck_velocity``, ``mu_asymmetry``) are fitted only when named in ``fit``, and
        only by a model that reads them (:data:`plant.params.FRICTION_PARAMETERS`; a fit of
        one the model does not read is refused, ``mu`` alone is dropped for ``"none"``).
    initial : mapping or None
        Starting values of fitted parameters (default: ``known``'s). A fitted ``mu`` whose
        dead zone would hide more than a quarter of the logged forces starts lower, where
        three samples in four exceed it (otherwise the model sees no force to fit).
    segment : float
        Length (s) of the shooting segments, in (0, :data:`MAX_SEGMENT`] (at least 10
        samples each; one longer than a run is the whole run).
    integrator : {"rk4", "semi-implicit", "euler", "paper"}
        The scheme the model runs at the log's time steps.
    max_iter : int
        Most iterations of each of the two least-squares passes, in 1..:data:`MAX_ITER`.
    theta_offset : float
        The logged angle (rad) at which the rod stands upright, in [-2 pi, 2 pi]: the model's
        angle is ``theta_sign * (theta_logged - theta_offset)`` (``pi`` for a log whose rod
        hangs at 0, ``2 pi`` for one that hangs at pi and balances at 2 pi).
    theta_sign : {1, -1}
        -1 for a log whose angle grows the other way (a positive force on the cart lowers
        it while the rod is up).
    actuator : {"force", "voltage", "command"} or None
        What the log's ``u`` column holds (:mod:`plant.actuator`): the force (N), a motor
        voltage (V, ``F = k_v V - k_e x_dot``) or a normalised command (saturated to
        [-1, 1], ``F = k_v sat(c) - k_e x_dot``); None: ``known``'s (for :func:`validate`,
        the model's). ``k_v`` and ``k_e`` are fitted when named in ``fit``, otherwise
        given by ``known``.
    """

    fit: tuple = ("M", "m", "l", "mu", "b")
    friction: str | None = None
    initial: Mapping | None = None
    segment: float = 0.5
    integrator: str = "rk4"
    max_iter: int = 100
    theta_offset: float = 0.0
    theta_sign: int = 1
    actuator: str | None = None

    def __post_init__(self):
        def set_(name, value):                     # frozen: set once, validated
            object.__setattr__(self, name, value)

        fit = self.fit
        if isinstance(fit, str) or not hasattr(fit, "__iter__"):
            raise TypeError(f"fit must be a sequence of names from {FITTABLE}, got {fit!r}")
        fit = tuple(fit)
        # a cart-pole fit names FITTABLE parameters; one naming none of them is a mechanism's,
        # checked against it by identify
        cart_pole = any(n in FITTABLE for n in fit)
        for n in fit:
            if not isinstance(n, str) or not n.isidentifier() or \
                    (cart_pole and n not in FITTABLE):
                raise ValueError(f"fit: cannot fit {n!r}; choose from {', '.join(FITTABLE)} "
                                 "(or, for a mechanism, names of its parameters)")
        if len(set(fit)) != len(fit) or not fit:
            raise ValueError(f"fit must name each parameter once (at least one), got {fit!r}")
        set_("fit", fit)
        if self.friction is not None and (not isinstance(self.friction, str)
                                          or self.friction not in FRICTION_MODELS):
            raise ValueError(f"friction must be one of {', '.join(map(repr, FRICTION_MODELS))}"
                             f" or None; got {self.friction!r}")
        if self.initial is not None:
            if not isinstance(self.initial, Mapping):
                raise TypeError(f"initial must be a mapping of names to values, got "
                                f"{type(self.initial).__name__}")
            bad = sorted(set(self.initial) - set(fit), key=str)    # keys of any type
            if bad:
                raise ValueError(f"initial: {bad[0]!r} is not a fitted parameter ({fit})")
            set_("initial", MappingProxyType(
                {k: check_real(f"initial[{k!r}]", v) for k, v in self.initial.items()}))
        set_("segment", check_real("segment", self.segment, low=0.0, low_open=True,
                                   high=MAX_SEGMENT))
        check_integrator(self.integrator)
        set_("max_iter", check_int("max_iter", self.max_iter, 1, MAX_ITER))
        set_("theta_offset", check_real("theta_offset", self.theta_offset, low=-2 * math.pi,
                                        high=2 * math.pi))
        if isinstance(self.theta_sign, (bool, np.bool_)) or self.theta_sign not in (1, -1):
            raise ValueError(f"theta_sign must be 1 or -1, got {self.theta_sign!r}")
        set_("theta_sign", int(self.theta_sign))
        if self.actuator is not None:
            check_choice("actuator", self.actuator, ACTUATORS)


def _check_settings(settings) -> IdentificationSettings:
    if settings is None:
        return IdentificationSettings()
    if not isinstance(settings, IdentificationSettings):
        raise TypeError(f"settings must be an IdentificationSettings or None, got "
                        f"{type(settings).__name__}")
    return settings


# --------------------------------------------------------------------------- the segments
def _segment_starts(n: int, step: float, segment: float) -> np.ndarray:
    """Where the shooting segments of one run of ``n`` samples at time step ``step`` start:
    every ``segment / step`` samples (rounded, at least :data:`MIN_SEGMENT_ROWS`), a short
    tail (under half a segment) joining the last segment."""
    per = max(MIN_SEGMENT_ROWS, int(round(segment / step)))
    s = np.arange(0, n, per)
    if 2 * (n - s[-1]) < per and len(s) > 1:
        s = s[:-1]
    return s


def _first_states(t, channels, velocities, at) -> np.ndarray:
    """First guesses of the initial states of the segments starting at the samples ``at``
    of one run: each measured coordinate (``channels``), then its velocity, measured
    (``velocities``, an array or None per coordinate) or the local slope over 10 ms each
    side (:func:`_velocity`); ``(len(at), 2 len(channels))``."""
    window = max(2, int(round(0.01 / float(np.median(np.diff(t))))))
    X0 = np.empty((len(at), 2 * len(channels)))
    for c, (y, given) in enumerate(zip(channels, velocities)):
        X0[:, 2 * c] = y[at]
        X0[:, 2 * c + 1] = _velocity(t, y, window, at) if given is None else given[at]
    return X0


# --------------------------------------------------------------------------- the log's runs
@dataclass(frozen=True)
class _Runs:
    """One or several logged runs laid end to end: the columns concatenated, ``bounds``
    the sample index where each run starts (and the total last)."""

    t: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    x_dot: list
    theta_dot: list
    bounds: np.ndarray

    @property
    def n(self) -> int:
        return len(self.t)

    def pieces(self, a):
        return [a[i:j] for i, j in zip(self.bounds[:-1], self.bounds[1:])]


def _is_runs(value) -> bool:
    """A list or tuple of columns (several runs) rather than one column of numbers."""
    return (isinstance(value, (list, tuple)) and len(value) > 0
            and all(np.ndim(v) == 1 for v in value))


def _read_runs(t, x, theta, u, x_dot, theta_dot, settings) -> _Runs:
    """Check the log (one run, or a list of runs per column) and put the angle in the
    model's convention; the errors name the run when there are several."""
    several = _is_runs(t)
    cols = {"t": t, "x": x, "theta": theta, "u": u, "x_dot": x_dot, "theta_dot": theta_dot}
    if several:
        k = len(t)
        for nm, v in cols.items():
            if v is None and nm in ("x_dot", "theta_dot"):
                continue
            if nm in ("x_dot", "theta_dot") and isinstance(v, (list, tuple)):
                # a velocity may be measured in some runs only: None for the others
                per_run = all(c is None or np.ndim(c) == 1 for c in v)
            else:
                per_run = _is_runs(v)
            if not per_run or len(v) != k:
                raise ValueError(f"{nm}: t is a list of {k} runs, so {nm} must be a list of "
                                 f"{k} columns too")
        per = [{nm: (None if v is None else v[i]) for nm, v in cols.items()} for i in range(k)]
    else:
        for nm, v in cols.items():
            if v is not None and _is_runs(v) and nm != "t":
                raise ValueError(f"{nm} is a list of runs but t is one column; give t as a "
                                 "list of runs too")
        per = [cols]
    out = {nm: [] for nm in cols}
    for i, run in enumerate(per):
        where = f"run {i + 1}: " if several else ""
        try:
            th = settings.theta_sign * (column("theta", run["theta"]) - settings.theta_offset)
            tt, xx, th, uu = check_log(run["t"], run["x"], th, run["u"])
            vel = {}
            for nm in ("x_dot", "theta_dot"):
                if run[nm] is None:
                    vel[nm] = None
                    continue
                v = column(nm, run[nm])
                if len(v) != len(tt):
                    raise ValueError(f"column {nm}: has {len(v)} rows, column t has {len(tt)}")
                vel[nm] = settings.theta_sign * v if nm == "theta_dot" else v
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
        for nm, a in (("t", tt), ("x", xx), ("theta", th), ("u", uu)):
            out[nm].append(a)
        out["x_dot"].append(vel["x_dot"])
        out["theta_dot"].append(vel["theta_dot"])
    bounds = np.cumsum([0] + [len(a) for a in out["t"]]).astype(np.int64)
    if bounds[-1] > MAX_ROWS:
        raise ValueError(f"t: the log has {bounds[-1]} rows, more than identify fits "
                         f"({MAX_ROWS}, a few minutes); decimate it or fit a part of it")
    return _Runs(t=np.concatenate(out["t"]), x=np.concatenate(out["x"]),
                 theta=np.concatenate(out["theta"]), u=np.concatenate(out["u"]),
                 x_dot=out["x_dot"], theta_dot=out["theta_dot"], bounds=bounds)


def _segments(runs: _Runs, segment: float) -> np.ndarray:
    """Segment starts over all runs (a run always starts a segment), the total last."""
    starts = [a + _segment_starts(b - a, float(np.median(np.diff(runs.t[a:b]))), segment)
              for a, b in zip(runs.bounds[:-1], runs.bounds[1:])]
    return np.append(np.concatenate(starts), runs.n).astype(np.int64)


def _initial_states(runs: _Runs, starts: np.ndarray) -> np.ndarray:
    """:func:`_first_states` of every segment, run by run."""
    X0 = np.empty((len(starts) - 1, 4))
    for r, (a, b) in enumerate(zip(runs.bounds[:-1], runs.bounds[1:])):
        k = np.flatnonzero((starts[:-1] >= a) & (starts[:-1] < b))
        X0[k] = _first_states(runs.t[a:b], (runs.x[a:b], runs.theta[a:b]),
                              (runs.x_dot[r], runs.theta_dot[r]), starts[k] - a)
    return X0


def _uprev(runs: _Runs, starts: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The drive before each segment: the previous sample's inside a run, the segment's own
    at a run's start."""
    i0 = starts[:-1]
    first = np.isin(i0, runs.bounds[:-1])
    return np.where(first, u[i0], u[np.maximum(i0 - 1, 0)])


def _drive(u: np.ndarray, actuator: str) -> np.ndarray:
    """The logged command as the model takes it: a normalised command saturated."""
    return np.clip(u, -1.0, 1.0) if actuator == "command" else u


def _with_actuator(base: PlantParams, actuator) -> PlantParams:
    """``base`` with the log's actuator (None: its own)."""
    if actuator is None or actuator == base.actuator:
        return base
    if actuator == "force":
        return replace(base, actuator="force", k_v=1.0, k_e=0.0)
    return replace(base, actuator=actuator)


def _check_actuator_fit(fit, base) -> None:
    """Refuse actuator parameters a log cannot identify."""
    act = [n for n in ("k_v", "k_e") if n in fit]
    if act and base.actuator == "force":
        raise ValueError(f"fit: {', '.join(act)} only with a voltage or command log (the "
                         "actuator is 'force': the log's u is the force); set actuator")
    if {"M", "m", "k_v"} <= set(fit):
        raise ValueError("fit: M, m and k_v together are not identifiable (scaling the masses, "
                         "the friction and the actuator's gain alike leaves the motion "
                         "unchanged); weigh the cart (M through known) or give k_v")
    if {"b", "k_e"} <= set(fit):
        raise ValueError("fit: b and k_e together are not identifiable (the back-EMF damps the "
                         "cart as viscous friction does: the log sees b + k_e); give one "
                         "through known")


def _noise(runs: _Runs) -> dict:
    """:func:`noise_rms` per channel, pooled over the runs (each estimated on its own)."""
    out = {}
    for ch, a in (("x", runs.x), ("theta", runs.theta)):
        pieces = runs.pieces(a)
        n = np.array([len(p) for p in pieces], dtype=float)
        r = np.array([noise_rms(p) for p in pieces])
        out[ch] = float(np.sqrt(np.sum(n * r * r) / np.sum(n)))
    return out


def _two_passes(prob, z0, bounds, measured, max_iter, warm=False, noise=None):
    """The two least-squares passes: the measured channels (``measured``, one array per
    channel, the problem's state columns ``prob.rows``; ``prob.w`` their weights) weighed by
    the size of their motion, then each by its own residual RMS (restarting from the first
    pass); returns ``(fit, nfev)``.

    ``warm``: ``z0`` is already a fit's solution (a simpler model's), so only the second
    pass runs, weighed by the residuals at ``z0``: the first pass's weights (the motion,
    where ``theta`` outweighs a fine encoder's ``x`` some 10^5 times) would lead it away
    from a solution that the second pass, on a stick-slip model's rough landscape, need not
    find again. ``noise`` (the log's noise per channel, for a stick-slip friction model):
    the two passes run a second time with the first weighed by the noise (so the friction
    that ``x`` shows counts from the start), and the fit with the lower ``sum((residual /
    noise)^2)`` is kept."""
    def run(w1):
        if warm:
            z1, n1 = z0, 0
        else:
            prob.w = w1
            fit1 = _levenberg_marquardt(prob, z0, bounds, max_iter)
            z1, n1 = fit1.z, fit1.nfev
        s = prob.simulate(z1)
        rms = np.sqrt([np.mean((s[:, r] - y) ** 2) for r, y in zip(prob.rows, measured)])
        prob.w = 1.0 / np.maximum(rms, 1e-12)
        res = _levenberg_marquardt(prob, z1, bounds, max_iter)
        return res, n1 + res.nfev, prob.w

    res, nfev, w = run(1.0 / np.array([max(np.std(y), 1e-3) for y in measured]))
    if noise is None or warm:
        return res, nfev
    floor = 1.0 / np.maximum(noise, 1e-12)

    def chi2(z):
        s = prob.simulate(z)
        return float(np.sum(sum(((s[:, r] - y) * f) ** 2
                                for r, y, f in zip(prob.rows, measured, floor))))

    other, n2, w2 = run(floor)
    if chi2(other.z) < chi2(res.z):
        res, w = other, w2
    prob.w = w                       # the weights of the fit kept (its covariance reads them)
    return res, nfev + n2


def _standard_errors(res: _Fit, n_residuals: int) -> np.ndarray:
    """The fitted physical parameters' standard errors, ``s^2 (J^T J)^-1`` of the final
    pass reduced to them (its Schur complement), ``s^2`` the residuals' sum of squares over
    their degrees of freedom; infinite for a parameter the log does not move."""
    dof = max(n_residuals - len(res.z), 1)
    sigma2 = float(2 * res.cost) / dof
    with np.errstate(all="ignore"):
        cov = np.linalg.pinv(res.schur) * sigma2
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se[np.diag(res.schur) <= 0.0] = np.inf
    return se


def _rms(s, x, theta) -> dict:
    return {"x": float(np.sqrt(np.mean((s[:, 0] - x) ** 2))),
            "theta": float(np.sqrt(np.mean((s[:, 2] - theta) ** 2)))}


# --------------------------------------------------------------------------- the fit
def _identify(t, x, theta, u, *, known, settings, x_dot, theta_dot, name, states):
    """:func:`~analysis.identification.grey_box.identify` on a cart-pole's log, its segments
    started from ``states`` ((K, 4), the segments' initial states of an earlier fit of the
    same log and segments) when given: a richer friction model fitted from a simpler one's
    solution starts where the simpler one ended."""
    settings = _check_settings(settings)
    other = [n for n in settings.fit if n not in FITTABLE]
    if other:          # a mechanism's names (IdentificationSettings cannot tell without it)
        raise ValueError(f"fit: cannot fit {', '.join(map(repr, other))} on the cart-pole; "
                         f"choose from {', '.join(FITTABLE)} (a mechanism's parameters need "
                         "known=mechanism)")
    runs = _read_runs(t, x, theta, u, x_dot, theta_dot, settings)
    fit = settings.fit
    base = _with_actuator(_plant_base(known, settings.friction), settings.actuator)
    if base.friction == "none":
        fit = tuple(n for n in fit if n != "mu")
    unread = [n for n in fit
              if n in _FRICTION_ONLY and n not in FRICTION_PARAMETERS[base.friction]]
    if unread:
        readers = [m for m, names in FRICTION_PARAMETERS.items() if unread[0] in names]
        raise ValueError(f"fit: {unread[0]} is read only by the friction models "
                         f"{', '.join(map(repr, readers))}, not by {base.friction!r}")
    _check_actuator_fit(fit, base)
    if "J" in fit and "m" in fit and "l" in fit:
        raise ValueError("fit: J, m and l together are not identifiable (the rod's equation "
                         "sees only l + J/(m l)); fix one of them through known")
    if not fit:
        raise ValueError("fit: nothing left to fit (mu alone with friction 'none')")
    base_start = replace(base, **settings.initial) if settings.initial else base
    if not isinstance(name, str):
        raise TypeError(f"name must be a str, got {type(name).__name__}")
    starts = _segments(runs, settings.segment)
    base_model = replace(base_start, force_limit=math.inf)
    X0 = _initial_states(runs, starts)
    if states is not None:
        X0 = np.array(states, dtype=float).reshape(X0.shape)
    x, theta, u = runs.x, runs.theta, _drive(runs.u, base.actuator)
    prob = _Problem(base_model, fit, runs.t, x, theta, u, starts, base.friction,
                    settings.integrator, uprev=_uprev(runs, starts, u))
    if "mu" in fit and base.friction == "paper":
        # a starting dead zone above most logged forces hides the force from the model (no
        # gradient to follow): start it where 3 in 4 samples pass it
        cap = (float(np.quantile(np.abs(base_start.k_v * u), 0.25))
               / (base_start.total_mass * base_start.g))
        if base_start.mu > cap:
            base_start = replace(base_start, mu=cap)
    p0 = np.array([getattr(base_start, nm) for nm in fit], dtype=float)
    z0 = np.concatenate([p0, X0.ravel()])
    lo = np.concatenate([[_LOWER[nm] for nm in fit], np.full(X0.size, -np.inf)])
    hi = np.concatenate([[_UPPER.get(nm, np.inf) for nm in fit], np.full(X0.size, np.inf)])
    z0 = np.clip(z0, lo, hi)
    try:
        stick_slip = "mu_asymmetry" in FRICTION_PARAMETERS[base.friction]
        res, nfev = _two_passes(prob, z0, (lo, hi), (x, theta), settings.max_iter,
                                warm=states is not None,
                                noise=(np.array(list(_noise(runs).values()))
                                       if stick_slip else None))
    except (ZeroDivisionError, FloatingPointError, OverflowError) as exc:
        raise ValueError(f"fit: the fit of {', '.join(fit)} reached a degenerate plant (a "
                         f"parameter at its lower bound: {type(exc).__name__}: {exc}); fix a "
                         "parameter through known or start nearer (initial=)") from exc
    z = res.z
    s = prob.simulate(z)
    rms = _rms(s, x, theta)
    se = _standard_errors(res, 2 * runs.n)
    est = {nm: float(v) for nm, v in zip(fit, z[:len(fit)])}
    errs = {nm: float(v) for nm, v in zip(fit, se)}
    values = dict(est)
    params = replace(base, **values, name=name)

    if params.friction == "paper" and ("mu" in fit or {"M", "m"} & set(fit)):
        c = params.coulomb_force
        above = float(np.mean(np.abs(params.k_v * u) > c))
        if above < MIN_ABOVE_DEAD_ZONE:
            affected = [nm for nm in ("mu", "M", "m") if nm in fit]
            warnings.warn(
                f"{', '.join(affected)}: only {100 * above:.2g} % of the samples have |u| "
                f"above the dead zone mu (M+m) g = {c:.4g} N; excite the cart with larger "
                "forces", IdentifiabilityWarning, stacklevel=3)
    for nm in fit:
        ref = max(abs(est[nm]), 1e-9)
        if not np.isfinite(errs[nm]) or errs[nm] / ref > MAX_RELATIVE_STDERR:
            warnings.warn(f"{nm}: not identified by this log (estimate {est[nm]:.4g}, "
                          f"standard error {errs[nm]:.3g}); excite it more or fix it through "
                          "known", IdentifiabilityWarning, stacklevel=3)
    noise = _noise(runs)
    poor = [f"{ch} {rms[ch]:.3g} (noise {noise[ch]:.3g})" for ch in ("x", "theta")
            if rms[ch] > MAX_NOISE_RATIO * noise[ch] + 1e-12]
    if poor:
        warnings.warn(f"the model does not explain the log: residual RMS {', '.join(poor)}; "
                      f"check the friction model ('{params.friction}'), the units, the angle's "
                      "convention (theta_offset, theta_sign), that u is the applied force, or "
                      "start nearer (initial=, known=)", ModelFitWarning, stacklevel=3)
    ro = _frozen
    return Identification(
        params=params, fit=fit, estimates=MappingProxyType(est),
        stderr=MappingProxyType(errs), residual_rms=MappingProxyType(rms),
        noise_rms=MappingProxyType(noise), t=ro(runs.t),
        measured=ro(np.column_stack([x, theta])), fitted=ro(s), u=ro(u),
        segment_starts=ro(starts), run_starts=ro(runs.bounds), nfev=int(nfev),
        success=bool(res.success), message=res.message)


# --------------------------------------------------------------------------- validation
def fit_percent(y, y_hat, bounds=None) -> float:
    """The normalised fit of a prediction, in percent (MATLAB ``compare``'s NRMSE fit):
    ``100 (1 - |y - y_hat| / |y - mean(y)|)`` with 2-norms; 100 is a perfect prediction, 0
    one no better than the mean, and it is negative for a worse one.

    Parameters
    ----------
    y, y_hat : array_like (N,)
        The measured and the predicted signal.
    bounds : array_like of int or None
        Where each run starts (and the total last) when ``y`` holds several runs end to end:
        each run's own mean is subtracted. None: one run.

    Returns
    -------
    float
        ``-inf`` for a constant ``y`` that the prediction misses, 100 when it meets it.
    """
    y = np.asarray(y, dtype=float)
    y_hat = np.asarray(y_hat, dtype=float)
    if y.shape != y_hat.shape or y.ndim != 1:
        raise ValueError(f"y and y_hat must be 1-D of one length, got {y.shape} and "
                         f"{y_hat.shape}")
    bounds = np.array([0, len(y)]) if bounds is None else np.asarray(bounds)
    centred = np.concatenate([y[a:b] - np.mean(y[a:b])
                              for a, b in zip(bounds[:-1], bounds[1:])])
    num = float(np.linalg.norm(y - y_hat))
    den = float(np.linalg.norm(centred))
    if den == 0.0:
        return 100.0 if num == 0.0 else -math.inf
    return 100.0 * (1.0 - num / den)


@dataclass(frozen=True)
class Validation:
    """The result of :func:`validate` (frozen): a fixed model against a held-out log.

    Attributes
    ----------
    params : PlantParams or MechanismParams
        The model validated (held fixed).
    residual_rms : mapping
        RMS of the prediction's error per channel, ``{"x": m, "theta": rad}`` (a
        mechanism's: per coordinate).
    noise_rms : mapping
        The log's measurement noise per channel (:func:`noise_rms`).
    fit_percent : mapping
        The normalised fit per channel (:func:`fit_percent`, in percent, 100 = perfect).
    t : ndarray (N,)
        The log's time (several runs end to end).
    measured : ndarray (N, 2)
        The logged ``x`` and ``theta`` (in the model's angle convention).
    predicted : ndarray (N, 4)
        The model's state at each sample, each segment from its own fitted initial state.
    u : ndarray (N,)
        The logged force (or the actuator's command, in its units).
    segment_starts : ndarray
        Sample index where each segment starts (and the log's length last).
    run_starts : ndarray
        Sample index where each run starts (and the log's length last).
    nfev : int
        Runs of the whole log the fit of the initial states took.
    success : bool
        The optimiser's convergence flag.
    message : str
        The optimiser's message.
    """

    params: PlantParams
    residual_rms: Mapping
    noise_rms: Mapping
    fit_percent: Mapping
    t: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    predicted: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    segment_starts: np.ndarray = field(repr=False)
    run_starts: np.ndarray = field(repr=False)
    nfev: int = 0
    success: bool = True
    message: str = ""

    @property
    def noise_ratio(self) -> dict:
        """Residual RMS over the log's noise per channel (1: the model explains the log to
        its noise; :data:`MAX_NOISE_RATIO` and beyond: it does not)."""
        return {ch: (self.residual_rms[ch] / self.noise_rms[ch] if self.noise_rms[ch] > 0
                     else math.inf) for ch in self.residual_rms}


def _validate(params, t, x, theta, u, *, settings, x_dot, theta_dot) -> Validation:
    """:func:`~analysis.identification.grey_box.validate` on a cart-pole's log (module
    notes): ``params`` held, each segment's initial state fitted by the two passes."""
    settings = _check_settings(settings)
    runs = _read_runs(t, x, theta, u, x_dot, theta_dot, settings)
    if settings.actuator is not None and settings.actuator != params.actuator:
        raise ValueError(f"settings.actuator: the log holds a {settings.actuator} but the model's "
                         f"actuator is {params.actuator!r}; validate a model of that actuator")
    starts = _segments(runs, settings.segment)
    X0 = _initial_states(runs, starts)
    drive = _drive(runs.u, params.actuator)
    prob = _Problem(replace(params, force_limit=math.inf), (), runs.t, runs.x, runs.theta,
                    drive, starts, params.friction, settings.integrator,
                    uprev=_uprev(runs, starts, drive))
    z0 = X0.ravel()
    free = np.full(z0.size, np.inf)
    res, nfev = _two_passes(prob, z0, (-free, free), (runs.x, runs.theta),
                            settings.max_iter)
    s = prob.simulate(res.z)
    fits = {"x": fit_percent(runs.x, s[:, 0], runs.bounds),
            "theta": fit_percent(runs.theta, s[:, 2], runs.bounds)}
    ro = _frozen
    return Validation(
        params=params, residual_rms=MappingProxyType(_rms(s, runs.x, runs.theta)),
        noise_rms=MappingProxyType(_noise(runs)), fit_percent=MappingProxyType(fits),
        t=ro(runs.t), measured=ro(np.column_stack([runs.x, runs.theta])), predicted=ro(s),
        u=ro(runs.u), segment_starts=ro(starts), run_starts=ro(runs.bounds),
        nfev=int(nfev), success=bool(res.success), message=res.message)


def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a
