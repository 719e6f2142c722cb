"""A controller behind an estimator: :class:`Observed`, and its shorthand :class:`LQG`.

``Observed(controller, estimator)`` is itself a Controller. At each sample it updates the
estimate with the measurement and the force it commanded at the previous sample, then calls
the controller on the estimate::

    x_hat = estimator.update(t, y, u_prev)
    u     = controller(t, x_hat)

It reads what the estimator reads (``reads``), so a full-state controller runs from a partial
sensor such as :data:`plant.ENCODERS`. It offers the seams where both parts can: a linear
loop for the margin analysis (:meth:`Observed.linear_loop`, a
:class:`~controllers.base.DynamicOutputFeedbackLoop` from the measured outputs to ``u``) when
the controller offers a static discrete state feedback and the estimator a
:class:`~controllers.estimators.kalman.LinearEstimator`.

LQG as a dynamic output feedback
--------------------------------
With the filter-form Kalman filter (gain ``M``, python-control's ``L = Ad M``) and
``u = -K x_hat``, the controller from the measured deviations ``y`` to ``u`` is, with the
state ``xi = x[n|n-1]`` (the prediction),

    xi[n+1] = (Ad - Bd K)(I - M C) xi[n] + (Ad - Bd K) M y[n]
    u[n]    =       -K (I - M C) xi[n]   -        K M y[n]

and the closed loop of the linear plant with it has the poles ``eig(Ad - Bd K)`` together
with ``eig(Ad - L C)`` (the separation principle).
"""
from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np


from numba.extending import register_jitable

from controllers.estimators import kalman as _estimators
from controllers import friction as _friction
from controllers import lqr as _lqr
from controllers import pid as _pid
from controllers.base import CompiledLaw, DynamicOutputFeedbackLoop, StateFeedbackLoop
from controllers.estimators.kalman import (KF_OPTIONS_SIZE, KF_S_EQ, KalmanFilter,
                                          check_design_plant, kalman_filter_step)
from controllers.lqr import LQR, state_feedback_law

__all__ = ["Observed", "LQG", "observer_controller", "observed_state_feedback_law",
           "OBSERVED_MEMORY"]

_DT_RTOL = 1e-12

#: Memory of :func:`observed_state_feedback_law`: the estimate (deviation from ``s_eq``,
#: 4), the previous command, the started flag.
OBSERVED_MEMORY = ("xhat0", "xhat1", "xhat2", "xhat3", "u_prev", "started")


@register_jitable
def observed_state_feedback_law(t, x, x_dot, theta, theta_dot, g, o, mem):
    """A Kalman filter feeding a state feedback, as one compiled law: ``x, ..., theta_dot``
    is the *measurement* (entries the filter does not read are ignored), ``g = K``,
    ``o`` = :func:`~controllers.estimators.kalman.kalman_filter_step`'s parameters followed by
    :data:`controllers.lqr.LAW_OPTIONS`, ``mem`` = :data:`OBSERVED_MEMORY`.

    The same operations as :class:`Observed` of a :class:`KalmanFilter` and an :class:`LQR`
    (``KalmanFilter.update`` calls the same step, ``LQR`` the same law).
    """
    n0, n1, n2, n3, e0, e1, e2, e3 = kalman_filter_step(mem[0], mem[1], mem[2], mem[3], x,
                                                        x_dot, theta, theta_dot, mem[4],
                                                        mem[5], o, 0)
    r = KF_S_EQ                         # the estimate is a deviation from s_eq
    u, _ = state_feedback_law(t, o[r] + n0, o[r + 1] + n1, o[r + 2] + n2, o[r + 3] + n3, g,
                              o[KF_OPTIONS_SIZE:], mem)
    return u, (n0, n1, n2, n3, u, 1.0)


def _same_dt(a, b) -> bool:
    return a is None or b is None or abs(a - b) <= _DT_RTOL * max(abs(a), abs(b))


def observer_controller(A, B, C, M, K, dt, outputs=None):
    """The controller ``y -> u`` of ``u = -K x_hat`` on a filter-form estimator (module notes).

    Parameters
    ----------
    A, B : array_like (n, n), (n, 1)
        The sampled model.
    C : array_like (p, n)
        Output rows.
    M : array_like (n, p)
        Filter gain.
    K : array_like (1, n)
        State gain.
    dt : float
        Sample time (s).
    outputs : sequence of str or None
        Names of the measured outputs (the controller's inputs).

    Returns
    -------
    control.StateSpace
        Discrete, inputs the measured deviations, output ``u``.
    """
    import control as ct

    A, B, C, M, K = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (A, B, C, M, K))
    n = A.shape[0]
    abk = A - B @ K
    imc = np.eye(n) - M @ C
    inputs = list(outputs) if outputs is not None else [f"y[{i}]" for i in range(C.shape[0])]
    return ct.ss(abk @ imc, abk @ M, -K @ imc, -K @ M, dt,
                 states=[f"xi[{i}]" for i in range(n)], inputs=inputs, outputs=["u"],
                 name="observer_controller")


class Observed:
    """A controller fed by an estimator; itself a Controller.

    Parameters
    ----------
    controller : Controller
        A state-feedback controller (``controller(t, x_hat) -> u``).
    estimator : controllers.estimators.kalman.Estimator
        Turns the measurement into ``x_hat``.

    Raises
    ------
    ValueError
        When the estimator's and the controller's sample times differ (an estimator without
        one, ``dt = None``, fits any controller).

    See Also
    --------
    KalmanFilter : a linear estimator
    ExtendedKalmanFilter : a nonlinear estimator
    LQG : LQR behind a Kalman filter

    Notes
    -----
    ``last_info`` merges the estimator's (``xhat[i]`` per state entry, ``innovation[i]``)
    with the controller's. The command remembered for the next prediction is the controller's output
    (the estimator saturates it at its force limit, as the actuator does).
    """

    def __init__(self, controller, estimator):
        for name in ("reset", "__call__"):
            if not callable(getattr(controller, name, None)):
                raise TypeError(f"controller must be a Controller (dt, reset(), __call__(t, s))"
                                f", got {type(controller).__name__}")
        if not (callable(getattr(estimator, "update", None))
                and callable(getattr(estimator, "reset", None))
                and hasattr(estimator, "reads") and hasattr(estimator, "dt")):
            raise TypeError("estimator must be an Estimator (dt, reads, reset(), "
                            f"update(t, y, u_prev)), got {type(estimator).__name__}")
        c_dt, e_dt = getattr(controller, "dt", None), estimator.dt
        if e_dt is not None and (c_dt is None or not _same_dt(c_dt, e_dt)):
            raise ValueError(f"dt: the estimator's sample time ({e_dt!r} s) and the "
                             f"controller's ({c_dt!r} s) must agree")
        self._ctrl, self._est = controller, estimator
        self._dt = c_dt if c_dt is not None else e_dt
        self._u = 0.0
        self._info = {}
        self._info_view = MappingProxyType(self._info)
        self.reset()

    # -- the Controller interface ----------------------------------------------------------
    dt = property(lambda self: self._dt, doc="Sample time (s) of both parts.")
    controller = property(lambda self: self._ctrl, doc="The inner controller.")
    estimator = property(lambda self: self._est, doc="The estimator.")

    @property
    def reads(self) -> tuple:
        """The sensor outputs it needs: the estimator's."""
        return tuple(self._est.reads)

    def reset(self) -> None:
        """Reset the estimator and the controller; forget the previous command."""
        self._est.reset()
        self._ctrl.reset()
        self._u = 0.0
        self._merge()

    def __call__(self, t: float, y) -> float:
        x_hat = self._est.update(t, y, self._u)
        u = float(self._ctrl(t, x_hat))
        self._u = u if math.isfinite(u) else 0.0
        self._merge()
        return u

    def _merge(self):
        for part in (self._est, self._ctrl):
            info = getattr(part, "last_info", None)
            if info:
                self._info.update(info)

    @property
    def last_info(self):
        """Read-only mapping: the estimate ``xhat[i]``, the innovation ``innovation[i]`` and
        the inner controller's diagnostics."""
        return self._info_view

    # -- optional seams ---------------------------------------------------------------------
    def linear_loop(self, derivative_filter=None) -> DynamicOutputFeedbackLoop:
        """The linear controller from the measured outputs to ``u``, for the margin analysis.

        Parameters
        ----------
        derivative_filter : None
            Must be ``None`` (no derivative to filter).

        Raises
        ------
        ValueError
            Unless the controller offers a static discrete state feedback (no integral
            action) and the estimator a linear model (``linear_estimator()``) at the same
            sample time and operating point.
        """
        if derivative_filter is not None:
            raise ValueError("derivative_filter applies to a PID controller only")
        offer_c = getattr(self._ctrl, "linear_loop", None)
        offer_e = getattr(self._est, "linear_estimator", None)
        if not (callable(offer_c) and callable(offer_e)):
            raise ValueError("controller, estimator: a linear loop needs a linear controller "
                             "(linear_loop()) and a linear estimator (linear_estimator(), "
                             "e.g. KalmanFilter)")
        loop, est = offer_c(), offer_e()
        if not isinstance(loop, StateFeedbackLoop) or loop.integral_gain is not None:
            raise ValueError("controller: the observed loop takes a static state feedback "
                             "(an LQR without integral action)")
        if loop.dt is None or not _same_dt(loop.dt, est.dt):
            raise ValueError(f"dt: the state feedback must be a discrete design at the "
                             f"estimator's sample time {est.dt!r} s, got {loop.dt!r}")
        if not np.allclose(loop.s_ref, est.s_eq, rtol=0.0, atol=1e-12):
            raise ValueError("s_ref: the controller's reference and the estimator's operating "
                             "point must be the same")
        names = est.state_names
        ss = observer_controller(est.A, est.B, est.C, est.M, loop.K, est.dt,
                                 [names[i] for i in est.index])
        outs = ", ".join(names[i] for i in est.index)
        name = getattr(self._est, "label", f"estimator({outs})")
        return DynamicOutputFeedbackLoop(ss, tuple(est.index), np.array(loop.s_ref),
                                         float(est.dt), f"{loop.label} + {name}")

    def compiled_law(self) -> CompiledLaw | None:
        """:func:`observed_state_feedback_law` when the estimator is a
        :class:`KalmanFilter` started at its operating point and the controller offers the
        static state-feedback law (an LQR without integral action); else ``None``.

        The fused kernel hands the law what the harness hands the controller: today the
        exact state, from which the filter reads its outputs."""
        step = getattr(self._est, "step_options", None)
        offer = getattr(self._ctrl, "compiled_law", None)
        if step is None or not callable(offer):
            return None
        law = offer()
        if law is None or law.law is not state_feedback_law or \
                not np.array_equal(self._est.x0, self._est.s_eq):
            return None
        return CompiledLaw(observed_state_feedback_law, law.gains,
                           (*step, *law.options), len(OBSERVED_MEMORY), self._dt,
                           (__file__, _estimators.__file__, _lqr.__file__, _pid.__file__,
                            _friction.__file__))

    def __repr__(self) -> str:
        return f"Observed({self._ctrl!r}, {self._est!r})"


class LQG(Observed):
    """``Observed(LQR(...), KalmanFilter(...))``: the linear-quadratic-Gaussian regulator.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Design model of both parts (linearised, frictionless part).
    sensor : plant.Sensor or None
        What the filter reads, by the plant's state names; default the plant's encoders
        (:meth:`plant.Sensor.encoders`: every coordinate, no velocity; on the cart-pole
        :data:`plant.ENCODERS`, x and theta).
    dt : float
        Sample time (s) of the discrete LQR and the filter, > 0.
    Q, R : as in :class:`~controllers.lqr.LQR`
        Regulator weights (default Bryson's rule, where the LQR offers one for the plant).
    QN, RN : as in :class:`~controllers.estimators.kalman.KalmanFilter`
        Noise covariances (default from the plant and the sensor).
    friction_compensation : bool
        Passed to the LQR (the filter still predicts with the commanded force).
    s_ref : array_like of n or None
        Equilibrium held, default the plant's target (the cart-pole: upright at ``x = 0``).

    Attributes
    ----------
    K : ndarray (1, n)
        Regulator gain, ``u = -K (x_hat - s_ref)``.
    L : ndarray (n, p)
        Estimator gain, python-control's ``dlqe`` (predictor) convention.
    M : ndarray (n, p)
        The filter gain actually used (``L = Ad M``).

    See Also
    --------
    LQR : the state-feedback gain
    KalmanFilter : the estimator
    Observed : the composition it is made of

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> lqg = LQG(CartPole(PAPER))
    >>> lqg.K.shape, lqg.L.shape, lqg.dt, lqg.reads
    ((1, 4), (4, 2), 0.01, ('x', 'theta'))
    """

    def __init__(self, plant, sensor=None, dt=0.01, Q=None, R=None, *, QN=None, RN=None,
                 friction_compensation=False, s_ref=None):
        check_design_plant(plant)
        if dt is None:
            raise ValueError("dt must be a sample time > 0 (s): the Kalman filter is discrete")
        lqr = LQR(plant, Q, R, dt=dt, s_ref=s_ref, friction_compensation=friction_compensation)
        kf = KalmanFilter(plant, sensor, dt, QN, RN, s_eq=s_ref)
        super().__init__(lqr, kf)

    K = property(lambda self: self._ctrl.K, doc="Regulator gain (1, n).")
    L = property(lambda self: self._est.L, doc="``dlqe`` estimator gain (n, p).")
    M = property(lambda self: self._est.M, doc="Filter gain (n, p).")
    sensor = property(lambda self: self._est.sensor, doc="The sensor the filter reads.")
    friction_compensation = property(lambda self: self._ctrl.friction_compensation,
                                     doc="Whether the LQR inverts the dry friction.")

    def linear_loop(self, derivative_filter=None) -> DynamicOutputFeedbackLoop:
        """:meth:`Observed.linear_loop`, labelled as an LQG.

        Parameters
        ----------
        derivative_filter : None
            Must be ``None``.
        """
        from dataclasses import replace

        loop = super().linear_loop(derivative_filter)
        slow = float(np.max(np.abs(self._est.poles)))
        fc = ", fc" if self.friction_compensation else ""
        return replace(loop, label=f"LQG(dt={self._dt:g}, {self.sensor.name}{fc}, "
                                   f"estimator max|z|={slow:.4g})")

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """The regulator's poles ``eig(Ad - Bd K)`` together with the estimator's
        ``eig(Ad - L C)`` (z-plane)."""
        return np.concatenate([self._ctrl.closed_loop_poles, self._est.poles])

    def __repr__(self) -> str:
        fc = ", friction_compensation=True" if self.friction_compensation else ""
        return (f"LQG(dt={self._dt!r}, reads={self.reads}, "
                f"K={np.round(self.K, 4).tolist()}{fc})")
