"""A mechanism's fit: the parameters of any :class:`plant.Mechanism` fitted to one logged run,
and a mechanism's model held on a held-out run (what
:func:`~analysis.identification.grey_box.identify` and
:func:`~analysis.identification.grey_box.validate` run for ``known=mechanism``).

``identify(log, known=mechanism, settings=IdentificationSettings(fit=(...)))`` fits the
named parameters of a :class:`plant.Mechanism` (names of its ``params``) to one logged run:
``log`` maps column names to arrays, ``"t"`` the time (s, uniformly sampled), one column
per coordinate named as in the mechanism's ``state_names`` (velocities ``<name>_dot``
optional: first guesses only) and the input under its ``input_name``. The method is the
cart-pole's (:mod:`analysis.identification.fit`: its segments, first guesses, two passes,
Levenberg-Marquardt iteration and standard errors are called from there) on the
mechanism's own generated step (:meth:`plant.Mechanism.kernels`, ``rollout``): segments of
free initial states, every coordinate's residual, two passes weighing each coordinate by
its own residual, the standard errors from the final pass. The friction models, the
actuator and the angle conventions are the cart-pole's options and do not apply (a
mechanism's dissipation and input gain are parameters of its own).
``validate(mechanism, log)`` holds the mechanism's parameters on a held-out log the same
way.
"""
from __future__ import annotations

import warnings
from types import MappingProxyType

import numpy as np

from analysis.identification.fit import (_BIG, MAX_NOISE_RATIO, MAX_RELATIVE_STDERR, MAX_ROWS,
                                         MIN_SEGMENT_ROWS, IdentifiabilityWarning,
                                         Identification, IdentificationSettings,
                                         ModelFitWarning, Validation, _check_settings,
                                         _first_states, _frozen, _segment_starts,
                                         _standard_errors, _two_passes, fit_percent,
                                         noise_rms)
from analysis.identification.logfile import column


class _MechanismProblem:
    """The least-squares problem of a mechanism: ``z = [fitted parameters..., X0.ravel()]``,
    residuals every coordinate's simulated minus measured value at every sample (weighed per
    coordinate by ``w``), each segment run by the mechanism's compiled ``rollout``."""

    def __init__(self, mech, fit, integrator, dt, y, u, starts):
        self.rollout = mech.kernels(integrator).rollout
        self.base = mech.params.vector()
        names = tuple(mech.params)
        self.idx = [names.index(n) for n in fit]
        self.n_s = mech.n_states
        self.rows = [2 * i for i in range(self.n_s // 2)]      # the coordinates
        self.dt, self.y, self.u, self.starts = dt, y, u, starts
        self.n_seg = len(starts) - 1
        self.w = np.ones(len(self.rows))
        self.jacobian_runs = 2 * (len(self.idx) + self.n_s)
        self.out = np.empty((len(y), self.n_s))

    def unpack(self, z):
        p = self.base.copy()
        p[self.idx] = z[:len(self.idx)]
        return p, z[len(self.idx):].reshape(self.n_seg, self.n_s)

    def simulate(self, z):
        p, X0 = self.unpack(z)
        out = self.out
        for k in range(self.n_seg):
            i0, i1 = self.starts[k], self.starts[k + 1]
            seg = out[i0:i1]
            seg[0] = X0[k]
            with np.errstate(all="ignore"):
                last = self.rollout(seg, self.u[i0:i1 - 1], p, self.dt)
            seg[last + 1:] = _BIG               # a diverged segment: held large (finite)
        return out.copy()

    def residuals(self, z):
        s = self.simulate(z)
        return np.concatenate([(s[:, r] - self.y[:, c]) * self.w[c]
                               for c, r in enumerate(self.rows)])

    def jacobian(self, z):
        """``(Jp, D)``: by the physical parameters, and by the initial state of each row's
        own segment (grouped: each segment moves only its own rows)."""
        n_p = len(self.idx)
        m = len(self.rows) * len(self.y)
        Jp = np.empty((m, n_p))
        for j in range(n_p):
            h = 1e-4 * max(abs(z[j]), 1e-2 * abs(self.base[self.idx[j]]), 1e-9)
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            Jp[:, j] = (self.residuals(zp) - self.residuals(zm)) / (2 * h)
        D = np.empty((m, self.n_s))
        for c in range(self.n_s):
            h = 1e-6 * max(1.0, np.max(np.abs(z[n_p + c::self.n_s])))
            zp, zm = z.copy(), z.copy()
            zp[n_p + c::self.n_s] += h
            zm[n_p + c::self.n_s] -= h
            D[:, c] = (self.residuals(zp) - self.residuals(zm)) / (2 * h)
        return Jp, D

    def normal_equations(self, jac, r):
        """The blocks of ``J^T J`` and ``J^T r`` (as the cart-pole's ``_Problem`` assembles
        them),
        over every coordinate's rows."""
        Jp, D = jac
        n, n_p, K, n_s = len(self.y), Jp.shape[1], self.n_seg, self.n_s
        at = self.starts[:-1]
        S = np.zeros((K, n_s, n_s))
        B = np.zeros((K, n_p, n_s))
        gs = np.zeros((K, n_s))
        for c in range(len(self.rows)):
            half = slice(c * n, (c + 1) * n)
            d, jp, rr = D[half], Jp[half], r[half]
            S += np.add.reduceat(d[:, :, None] * d[:, None, :], at, axis=0)
            B += np.add.reduceat(jp[:, :, None] * d[:, None, :], at, axis=0)
            gs += np.add.reduceat(d * rr[:, None], at, axis=0)
        return Jp.T @ Jp, B, S, Jp.T @ r, gs


def _mechanism_log(log, mech):
    """``(t, dt, y (N, coordinates), u, velocities or None per coordinate)`` of a
    mechanism's log, checked: every column finite, as long as ``t``, ``t`` increasing and
    uniformly sampled (to 1e-6 of its step)."""
    if not hasattr(log, "keys"):
        raise TypeError(f"t: for the {mech.name} mechanism give the log as a mapping of "
                        f"columns, got {type(log).__name__}")
    need = ("t",) + mech.coordinates + (mech.input_name,)
    missing = [c for c in need if c not in log]
    if missing:
        raise ValueError(f"t: the log lacks column {missing[0]!r}; a log of the {mech.name} "
                         f"mechanism has {', '.join(need)} (velocities "
                         f"{', '.join(c + '_dot' for c in mech.coordinates)} optional)")
    t = column("t", log["t"])
    if t.size < MIN_SEGMENT_ROWS * 2:
        raise ValueError(f"column t: has {t.size} rows; a fit needs at least "
                         f"{2 * MIN_SEGMENT_ROWS}")
    if t.size > MAX_ROWS:
        raise ValueError(f"t: the log has {t.size} rows, more than identify fits "
                         f"({MAX_ROWS}); decimate it or fit a part of it")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not (dt > 0 and np.all(np.abs(steps - dt) <= 1e-6 * dt)):
        raise ValueError("column t: a mechanism's log must be uniformly sampled (every step "
                         f"within 1e-6 of {dt:.6g} s) and increasing")
    cols = {}
    for c in mech.coordinates + (mech.input_name,) + tuple(
            c + "_dot" for c in mech.coordinates if c + "_dot" in log):
        v = column(c, log[c])
        if v.size != t.size:
            raise ValueError(f"column {c}: has {v.size} rows, column t has {t.size}")
        cols[c] = v
    y = np.column_stack([cols[c] for c in mech.coordinates])
    vel = [cols.get(c + "_dot") for c in mech.coordinates]
    return t, dt, y, cols[mech.input_name], vel


def _mechanism_settings(mech, settings) -> IdentificationSettings:
    """``settings`` checked for a mechanism: an integrator it runs, no cart-pole option."""
    settings = _check_settings(settings)
    if settings.integrator not in ("euler", "semi-implicit", "rk4"):
        raise ValueError(f"integrator: a mechanism runs euler, semi-implicit or rk4, got "
                         f"{settings.integrator!r}")
    changed = [f for f, default in (("friction", None), ("theta_offset", 0.0),
                                    ("theta_sign", 1), ("actuator", None))
               if getattr(settings, f) != default]
    if changed:
        raise ValueError(f"{changed[0]}: a cart-pole option; the {mech.name} mechanism's "
                         "friction and input gain are parameters of its own")
    return settings


def _mechanism_fit(mech, log, fit, settings) -> tuple:
    """The segmented output-error fit of ``fit`` (names, possibly none) and every segment's
    initial state to a mechanism's log: ``(problem, result, nfev, t, y, u, starts)``."""
    t, dt, y, u, vel = _mechanism_log(log, mech)
    n = t.size
    starts = np.append(_segment_starts(n, dt, settings.segment), n).astype(np.int64)
    channels = tuple(y[:, c] for c in range(y.shape[1]))
    X0 = _first_states(t, channels, vel, starts[:-1])
    prob = _MechanismProblem(mech, fit, settings.integrator, dt, y, u, starts)
    p0 = np.array([mech.params[nm] for nm in fit], dtype=float)
    lo = np.concatenate([[1e-6 * v if v > 0 else -np.inf for v in p0],
                         np.full(X0.size, -np.inf)])
    z0 = np.concatenate([p0, X0.ravel()])
    res, nfev = _two_passes(prob, z0, (lo, np.full(lo.size, np.inf)), channels,
                            settings.max_iter)
    return prob, res, nfev, t, y, u, starts


def _identify_mechanism(log, mech, settings, name) -> Identification:
    """:func:`~analysis.identification.grey_box.identify` on a :class:`plant.Mechanism`
    (module notes)."""
    if settings is None:
        raise ValueError(f"settings: name the parameters of the {mech.name} mechanism to fit, "
                         f"IdentificationSettings(fit=(...)) from {', '.join(mech.params)}")
    settings = _mechanism_settings(mech, settings)
    fit = settings.fit
    for nm in fit:
        if nm not in mech.params:
            raise ValueError(f"fit: {nm!r} is not a parameter of the {mech.name} mechanism "
                             f"({', '.join(mech.params)})")
    if not isinstance(name, str):
        raise TypeError(f"name must be a str, got {type(name).__name__}")
    if settings.initial:
        mech = mech.with_params(**settings.initial)
    prob, res, nfev, t, y, u, starts = _mechanism_fit(mech, log, fit, settings)
    z = res.z
    s = prob.simulate(z)
    resid = s[:, prob.rows] - y
    rms = {c: float(np.sqrt(np.mean(resid[:, i] ** 2)))
           for i, c in enumerate(mech.coordinates)}
    se = _standard_errors(res, y.size)
    est = {nm: float(v) for nm, v in zip(fit, z[:len(fit)])}
    errs = {nm: float(v) for nm, v in zip(fit, se)}
    for nm in fit:
        if not np.isfinite(errs[nm]) or errs[nm] / max(abs(est[nm]), 1e-300) > \
                MAX_RELATIVE_STDERR:
            warnings.warn(f"{nm}: not identified by this log (estimate {est[nm]:.4g}, "
                          f"standard error {errs[nm]:.3g}); excite it more or fix it",
                          IdentifiabilityWarning, stacklevel=3)
    noise = {c: noise_rms(y[:, i]) for i, c in enumerate(mech.coordinates)}
    poor = [f"{c} {rms[c]:.3g} (noise {noise[c]:.3g})" for c in mech.coordinates
            if rms[c] > MAX_NOISE_RATIO * noise[c] + 1e-12]
    if poor:
        warnings.warn(f"the model does not explain the log: residual RMS {', '.join(poor)}; "
                      "check the units, that the input column is the applied input, shorten "
                      "the segments, or start nearer (initial=)", ModelFitWarning,
                      stacklevel=3)
    ro = _frozen
    return Identification(
        params=mech.params.replace(**est), fit=fit, estimates=MappingProxyType(est),
        stderr=MappingProxyType(errs), residual_rms=MappingProxyType(rms),
        noise_rms=MappingProxyType(noise), t=ro(t), measured=ro(y), fitted=ro(s), u=ro(u),
        segment_starts=ro(starts), run_starts=ro(np.array([0, t.size], dtype=np.int64)),
        nfev=int(nfev), success=bool(res.success), message=res.message)


def _validate_mechanism(mech, log, settings) -> Validation:
    """:func:`~analysis.identification.grey_box.validate` of a :class:`plant.Mechanism` (its parameters held) on a log."""
    settings = _mechanism_settings(mech, settings)
    prob, res, nfev, t, y, u, starts = _mechanism_fit(mech, log, (), settings)
    s = prob.simulate(res.z)
    rms, fits, noise = {}, {}, {}
    for i, c in enumerate(mech.coordinates):
        pred = s[:, prob.rows[i]]
        rms[c] = float(np.sqrt(np.mean((pred - y[:, i]) ** 2)))
        fits[c] = fit_percent(y[:, i], pred)
        noise[c] = noise_rms(y[:, i])
    ro = _frozen
    return Validation(
        params=mech.params, residual_rms=MappingProxyType(rms),
        noise_rms=MappingProxyType(noise), fit_percent=MappingProxyType(fits), t=ro(t),
        measured=ro(y), predicted=ro(s), u=ro(u), segment_starts=ro(starts),
        run_starts=ro(np.array([0, t.size], dtype=np.int64)), nfev=int(nfev),
        success=bool(res.success), message=res.message)
