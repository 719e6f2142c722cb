"""The extended Kalman filter: on the plant's own CasADi step and its exact Jacobians.

Part of :mod:`controllers.estimators.kalman` (the interface, the noise defaults and the notes on
the filter form live there); kept in a module of its own for its length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant.linearization import frictionless
from plant.validation import check_bool, check_choice, check_int, check_positive, check_state

from controllers.estimators.kalman import (_MAG, KalmanFilter, _check_cov, _check_dt, _check_sensor,
                         _InfoMixin, _is_cart_pole, _measured, _noise, _saturate, angle_rows,
                         check_design_plant, input_scale)

__all__ = ["ExtendedKalmanFilter", "EKFSettings", "default_disturbance_variance",
           "DISTURBANCE_STD", "INTEGRATORS"]

#: Default random-walk step of the disturbance estimate, per sample: this fraction of the
#: plant's weight ``(M+m) g`` as a force (N).
DISTURBANCE_STD = 0.1


#: The EKF's prediction schemes (the paper's scheme carries stored accelerations as extra
#: state and is not offered).
INTEGRATORS = ("rk4", "euler", "semi-implicit")

# The labels of the filter's CasADi graph: its symbols, its three functions and their ports.
# They name the graph for a reader of it (``print(f)``, generated code); the filter
# evaluates the functions by position through its buffers, so no value depends on them.
_SYMBOLS = ("s", "u", "P", "z")        # the state, the command, the covariance, the measurement
_PREDICT = ("ekf_predict", ["s", "u"], ["s_next", "F", "G"])
_UPDATE = ("ekf_update", ["s", "P", "u", "z"], ["s_new", "P_new", "innovation"])
_CORRECT = ("ekf_correct", ["s", "P", "z"], ["s_new", "P_new", "innovation"])


def default_disturbance_variance(plant) -> float:
    """The default ``QD`` (N^2): ``(DISTURBANCE_STD (M+m) g)^2`` on the cart-pole;
    ``(DISTURBANCE_STD s)^2`` with ``s`` the :func:`~controllers.estimators.kalman.input_scale`
    of another plant (the weight's counterpart).

    Parameters
    ----------
    plant : CartPole or Mechanism

    Returns
    -------
    float
    """
    plant = check_design_plant(plant)
    if _is_cart_pole(plant):
        p = plant.params
        return (DISTURBANCE_STD * p.total_mass * p.g) ** 2
    return (DISTURBANCE_STD * input_scale(plant)) ** 2


def _correlation_condition(p_flat, n) -> float:
    """The condition number of the correlation matrix of the covariance ``p_flat`` (n x n,
    flattened): 1 for uncorrelated errors, growing as the covariance nears singular (inf
    for a zero variance)."""
    P = p_flat.reshape(n, n)
    var = np.diag(P)
    if not np.all(var > 0.0):                # a zero, negative or NaN variance
        return float("inf")
    d = np.sqrt(var)
    ev = np.linalg.eigvalsh(P / np.outer(d, d))
    return float(ev[-1] / ev[0]) if ev[0] > 0.0 else float("inf")


@dataclass(frozen=True)
class EKFSettings:
    """How an :class:`ExtendedKalmanFilter` predicts: its integration scheme and substeps,
    the force limit it saturates the previous command with, and the optional disturbance
    state (frozen; validated when made).

    Attributes
    ----------
    integrator : {"rk4", "euler", "semi-implicit"}
        The step's scheme (the paper's scheme carries stored accelerations as extra state and
        is not offered).
    substeps : int
        Steps per sample (>= 1).
    force_limit : float or None
        Saturation applied to ``u_prev``; default the plant's force limit.
    disturbance : bool
        Augment the state with a constant force ``d`` (N) on the cart, added to the
        commanded force *before* the plant's friction (as the harness adds a disturbance):
        ``s_next = Phi(s, u + d)``, ``d_next = d`` (a random walk of variance ``QD`` per
        sample). The estimate then has 5 entries ``[x, x_dot, theta, theta_dot, d]``
        (``last_info`` gains ``xhat[4]``; on a mechanism of ``n`` states, ``d`` is the
        input's disturbance, entry ``n``), which is what an offset-free
        :class:`~controllers.MPC` reads. It absorbs a constant push, a mass or friction
        mismatch as far as a force can stand for it.
    QD : float or None
        Variance (N^2) of the disturbance's change per sample, > 0; default
        :func:`default_disturbance_variance`.
    D0 : float or None
        Variance (N^2) of the initial disturbance estimate ``d = 0``; default ``100 QD``.

    Examples
    --------
    >>> EKFSettings(substeps=2, disturbance=True).QD is None     # the plant's default
    True
    """

    integrator: str = "rk4"
    substeps: int = 1
    force_limit: float | None = None
    disturbance: bool = False
    QD: float | None = None
    D0: float | None = None

    def __post_init__(self):
        put = object.__setattr__
        check_choice("integrator", self.integrator, INTEGRATORS)
        put(self, "substeps", check_int("substeps", self.substeps, 1, 10_000))
        if self.force_limit is not None:
            put(self, "force_limit", check_positive("force_limit", self.force_limit,
                                                    allow_inf=True))
        put(self, "disturbance", check_bool("disturbance", self.disturbance))
        if not self.disturbance and (self.QD is not None or self.D0 is not None):
            raise ValueError("QD, D0: only with disturbance=True")
        for name in ("QD", "D0"):
            if getattr(self, name) is not None:
                put(self, name, check_positive(name, getattr(self, name)))


class ExtendedKalmanFilter(_InfoMixin):
    """Extended Kalman filter on the plant's own CasADi step and its exact Jacobians.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Its model (friction included) predicts: ``substeps`` calls of
        ``plant.casadi_step(integrator, dt / substeps)`` with the force held. The Jacobian
        ``F = ds_next/ds`` comes from ``casadi.jacobian`` of that step; the process noise
        enters through ``G = ds_next/du`` of the frictionless model's step (inside the dead
        zone the friction model's ``ds_next/du`` is zero, yet a disturbance still moves the
        cart; a mechanism has no dry friction, its own step serves).
    sensor : plant.Sensor or None
        Which outputs ``y`` holds, by the plant's state names; default the plant's encoders
        (:meth:`plant.Sensor.encoders`, :data:`plant.ENCODERS` on the cart-pole).
    dt : float
        Sample time (s), > 0.
    QN, RN : as in :class:`KalmanFilter`
        Default :func:`default_noise`.
    x0 : array_like of n or None
        Initial estimate, default the plant's target at rest (the cart-pole: upright).
    P0 : array_like (n, n) or None
        Initial covariance of ``x0``, positive semi-definite; default the steady-state
        prediction covariance of the :class:`KalmanFilter` with the same ``QN``, ``RN``
        (so near upright the EKF starts where the KF stays).
    settings : EKFSettings or None
        The prediction's scheme and substeps, the force limit and the disturbance state;
        default ``EKFSettings()``.

    Attributes
    ----------
    P : ndarray (4, 4) or (5, 5)
        The covariance of the current estimate (after the last correction).

    See Also
    --------
    KalmanFilter : on the linearised model
    Observed : a controller behind an estimator

    Notes
    -----
    A prediction that leaves the float range, or a covariance with a negative variance (its
    rounding residue, in a filter driven far outside its model's validity), restarts the
    filter at ``x0`` with the measured entries read from ``y`` and the covariance ``P0``;
    ``last_info["restarted"]`` is 1 on that update (0 otherwise), beside
    ``xhat[i]`` and ``innovation[i]``. ``last_info["cov_condition"]`` is the condition number
    of the covariance's correlation matrix after the update (1: uncorrelated errors; its
    growth shows the covariance losing positive definiteness to rounding).
    """

    INTEGRATORS = INTEGRATORS

    def __init__(self, plant, sensor=None, dt=0.01, QN=None, RN=None, *, x0=None,
                 P0=None, settings=None):
        import casadi as ca

        if settings is None:
            settings = EKFSettings()
        elif not isinstance(settings, EKFSettings):
            raise TypeError(f"settings must be an EKFSettings, got {type(settings).__name__}")
        integrator, n, disturbance = settings.integrator, settings.substeps, settings.disturbance
        plant = check_design_plant(plant)
        names = tuple(plant.state_names)
        ns = len(names)
        self._names = names
        self._sensor = _check_sensor(sensor, plant)
        self._dt = _check_dt(dt)
        q, r = _noise(plant, self._sensor, QN, RN)
        nx = ns + 1 if disturbance else ns
        self._nx = nx
        if disturbance:
            qd = default_disturbance_variance(plant) if settings.QD is None else settings.QD
            d0 = 100.0 * qd if settings.D0 is None else settings.D0
            self._QD = qd
        idx = self._sensor.index
        self._idx = idx
        self._ia = np.array(idx, dtype=np.intp)
        self._wrap = angle_rows(plant, idx)
        self._C = np.eye(nx)[list(idx)]
        if RN is None or P0 is None:     # the default RN is fixed on the KF's sampled model
            kf = KalmanFilter(plant, self._sensor, self._dt, q, None if RN is None else r)
            r = kf.RN
            P0 = kf.P if P0 is None else P0
        self._QN, self._RN = q, r
        self._P0 = _check_cov("P0", P0, ns, definite=False)
        self._x0 = np.array(plant.target, dtype=float) if x0 is None else \
            check_state("x0", x0, ns)
        if disturbance:
            self._P0 = np.block([[self._P0, np.zeros((ns, 1))], [np.zeros((1, ns)), d0]])
            self._x0 = np.append(self._x0, 0.0)
        lim = plant.force_limit if settings.force_limit is None else settings.force_limit
        self._limit = float(lim)
        h = self._dt / n
        step = plant.casadi_step(integrator, h)
        step_free = frictionless(plant).casadi_step(integrator, h) if _is_cart_pole(plant) \
            else step
        label_s, label_u, label_p, label_z = _SYMBOLS
        s = ca.SX.sym(label_s, nx)
        u = ca.SX.sym(label_u, 1)
        uf = u + s[ns] if disturbance else u         # the force on the cart, before friction
        xs, xf = s[:ns], s[:ns]
        for _ in range(n):
            xs = step(xs, uf)
            xf = step_free(xf, uf)
        G = ca.jacobian(xf, u) if q.shape == (1, 1) else ca.DM.eye(ns)
        Q = ca.DM(q)
        jac = ca.jacobian(xs, s)
        if disturbance:                              # d: a random walk of variance QD
            # d's column from the frictionless step, as G's (inside the dead zone the
            # friction model's sensitivity to the force is zero: d would never move)
            jac = ca.vertcat(ca.horzcat(jac[:, :ns], ca.jacobian(xf, u)),
                             ca.horzcat(ca.DM.zeros(1, ns), ca.DM(1.0)))
            xs = ca.vertcat(xs, s[ns])
            G = ca.diagcat(G, ca.DM(1.0))
            Q = ca.diagcat(Q, ca.DM(self._QD))
        outs = [xs, jac, G]
        name, ins, outs_ = _PREDICT
        self._f = ca.Function(name, [s, u], outs, ins, outs_)
        # the whole update as one CasADi function (one call per sample): predict, correct
        P = ca.SX.sym(label_p, nx, nx)
        z = ca.SX.sym(label_z, len(idx))
        C, R = ca.DM(self._C), ca.DM(r)
        F, G = outs[1], outs[2]
        full = self._correct(ca, xs, F @ P @ F.T + G @ Q @ G.T, z, C, R)
        first = self._correct(ca, s, P, z, C, R)
        name, ins, outs_ = _UPDATE
        self._full = ca.Function(name, [s, P, u, z], list(full), ins, outs_)
        name, ins, outs_ = _CORRECT
        self._first = ca.Function(name, [s, P, z], list(first), ins, outs_)
        # evaluated through CasADi's buffer interface on arrays kept here (P column-major,
        # flattened): a tenth of the cost of a call that converts numpy arguments
        p = len(idx)
        self._io_full = ([np.zeros(nx), np.zeros(nx * nx), np.zeros(1), np.zeros(p)],
                         [np.zeros(nx), np.zeros(nx * nx), np.zeros(p)])
        self._io_first = ([np.zeros(nx), np.zeros(nx * nx), np.zeros(p)],
                          [np.zeros(nx), np.zeros(nx * nx), np.zeros(p)])
        self._eval_full = self._bind(self._full, *self._io_full)
        self._eval_first = self._bind(self._first, *self._io_first)
        self._integrator, self._substeps = integrator, n
        self._init_info(idx, ns)
        if disturbance:
            self._keys_x.append(f"xhat[{ns}]")
            self._info[f"xhat[{ns}]"] = 0.0
        self.reset()

    dt = property(lambda self: self._dt, doc="Sample time (s).")

    @property
    def reads(self) -> tuple:
        """The sensor outputs the filter reads."""
        return self._sensor.outputs

    def reset(self) -> None:
        """Back to ``x0`` and ``P0``; the next update only corrects."""
        self._x = self._x0.copy()
        self._Pk = self._P0.ravel(order="F")          # column-major, as CasADi stores it
        self._started = False
        self._record(self._x, np.zeros(len(self._idx)))
        self._info["restarted"] = 0.0
        self._info["cov_condition"] = _correlation_condition(self._Pk, self._nx)

    @staticmethod
    def _bind(fn, ins, outs):
        """``fn`` evaluated in place on the arrays ``ins`` -> ``outs``: returns a callable."""
        buf, run = fn.buffer()
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        return lambda: (buf, run())[1]         # keeps the buffer object alive

    def _correct(self, ca, x, P, z, C, R):
        """Symbolic correction of the prediction ``(x, P)`` by ``z``: Joseph form (stays
        symmetric positive semi-definite), every angle's innovation wrapped to [-pi, pi)."""
        e = z - C @ x
        for j in self._wrap:
            b = e[j] + np.pi
            e[j] = b - 2 * np.pi * ca.floor(b / (2 * np.pi)) - np.pi
        S = C @ P @ C.T + R
        K = ca.solve(S, C @ P).T                     # P C^T S^-1 (S, P symmetric)
        ikc = ca.DM.eye(self._nx) - K @ C
        return x + K @ e, ikc @ P @ ikc.T + K @ R @ K.T, e

    def predict(self, x, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One model step: ``(x_next, F, G)`` from ``x`` under the held force ``u``.

        Parameters
        ----------
        x : array_like (n,)
        u : float
            Force (N), already saturated.
        """
        xn, F, G = self._f(x, u)
        return (np.asarray(xn, dtype=float).ravel(), np.asarray(F, dtype=float),
                np.asarray(G, dtype=float).reshape(self._nx, -1))

    def update(self, t, y, u_prev=0.0) -> np.ndarray:
        """Predict with the plant's step under ``u_prev`` (saturated), correct with ``y``.

        Parameters
        ----------
        t : float
            Time (s), unused (the model is time-invariant).
        y : array_like (n,)
            Measurement in the state's layout, NaN where not measured.
        u_prev : float
            Force (N) commanded at the previous update; ignored at the first.

        Returns
        -------
        ndarray (n,) or (n + 1,)
            The estimate (with the disturbance last when ``disturbance=True``).

        Raises
        ------
        ValueError
            For a measured output that is NaN, infinite or beyond
            ``+-plant.validation.MAGNITUDE_LIMIT`` (refused before the estimate changes,
            so that no estimate leaves the filter non-finite).
        """
        z = _measured(y, self._ia, names=self._names)
        u = _saturate(u_prev, self._limit)
        restart = 0.0
        if self._started:
            ins, outs = self._io_full
            ins[0][:] = self._x
            ins[1][:] = self._Pk
            ins[2][0] = u
            ins[3][:] = z
            self._eval_full()
            if not (np.all(np.abs(outs[0]) <= _MAG) and np.all(np.abs(outs[1]) <= _MAG)
                    and np.all(outs[1][::self._nx + 1] >= 0.0)):
                restart = 1.0          # diverged, or a variance below zero: start again from y
        if not self._started or restart:
            ins, outs = self._io_first
            ins[0][:] = self._x0
            if restart:
                ins[0][self._ia] = z
            ins[1][:] = self._P0.ravel(order="F")
            ins[2][:] = z
            self._eval_first()
        self._started = True
        self._x, self._Pk = outs[0].copy(), outs[1].copy()
        self._record(self._x, outs[2])
        self._info["restarted"] = restart
        self._info["cov_condition"] = _correlation_condition(self._Pk, self._nx)
        return self._x.copy()

    sensor = property(lambda self: self._sensor, doc="The sensor it reads.")
    P = property(lambda self: self._Pk.reshape(self._nx, self._nx, order="F").copy(),
                 doc="Covariance of the current estimate.")
    P0 = property(lambda self: self._P0.copy(), doc="Initial covariance.")
    QN = property(lambda self: self._QN, doc="Process-noise covariance.")
    RN = property(lambda self: self._RN, doc="Measurement covariance.")
    force_limit = property(lambda self: self._limit, doc="Saturation of ``u_prev`` (N).")
    disturbance = property(lambda self: self._nx == len(self._names) + 1,
                           doc="Whether the estimate carries a force disturbance.")

    def __repr__(self) -> str:
        return (f"ExtendedKalmanFilter(dt={self._dt!r}, reads={self.reads}, "
                f"integrator={self._integrator!r}, substeps={self._substeps})")
