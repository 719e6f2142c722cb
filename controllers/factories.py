"""The line-up's factories: frozen, module-level classes (so they pickle into worker
processes) that design one controller for a plant, ``factory(plant)`` or ``factory(plant,
dt=...)`` (:mod:`analysis.experiments.lineup` holds the line-up itself).
"""
from __future__ import annotations

from dataclasses import dataclass

from controllers.pid import PID

__all__ = ["PIDFactory", "LQRFactory", "MPCFactory", "SwingUpFactory", "LQGFactory",
           "OffsetFreeMPCFactory", "SwingUpEKFFactory", "MPC_MAX_HORIZON", "LINEUP_QP_ITER",
           "ESTIMATORS", "observe"]

#: The estimators :func:`observe` puts in front of a full-state controller whose sensor lacks
#: what it reads: the line-up's Kalman filter (linear laws) and its EKF (the MPC, the
#: swing-up), each by the short name a row carries.
ESTIMATORS = ("KF", "EKF")


def observe(controller, estimator: str, plant, sensor):
    """``controllers.Observed(controller, filter)``: ``controller`` behind the line-up's
    estimator of that name, reading ``sensor``'s outputs at the controller's sample time.

    ``"KF"`` is the steady-state Kalman filter on the ZOH linearisation
    (:class:`controllers.KalmanFilter`, as :class:`controllers.LQG` builds it); ``"EKF"`` the
    extended Kalman filter on the plant's own nonlinear step
    (:class:`controllers.ExtendedKalmanFilter`, with the MPC's prediction substeps, or 5 ms
    substeps). Both keep their default covariances, sized to the sensor's resolution and
    stated noise (:func:`controllers.estimators.kalman.default_noise`).

    Parameters
    ----------
    controller : Controller
        A full-state controller with a sample time (``dt`` not None).
    estimator : {"KF", "EKF"}
    plant : CartPole
        The design model the filter predicts with.
    sensor : plant.Sensor
        What is measured.

    Returns
    -------
    controllers.Observed
    """
    from controllers import ExtendedKalmanFilter, KalmanFilter, Observed

    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    dt = getattr(controller, "dt", None)
    if dt is None:
        raise ValueError("controller: an estimator needs a controller with a sample time "
                         "(dt is None)")
    if estimator == "KF":
        return Observed(controller, KalmanFilter(plant, sensor, dt))
    substeps = getattr(controller, "substeps", None) or max(1, round(dt / 0.005))
    return Observed(controller, ExtendedKalmanFilter(plant, sensor, dt, substeps=substeps))


@dataclass(frozen=True)
class PIDFactory:
    """Makes the paper's PID (on theta, error = theta) with fixed gains.

    Attributes
    ----------
    gains : tuple of 3 floats
        ``(Kp, Ki, Kd)``.
    """

    gains: tuple

    def __call__(self, plant, dt=None):
        """A fresh :class:`controllers.PID`; ``dt`` is its sample time (default 1 ms, the
        paper's; the gains do not depend on ``plant``).

        Parameters
        ----------
        plant : CartPole
            Unused: the gains are fixed.
        dt : float or None
        """
        return PID(*self.gains, dt=1e-3 if dt is None else dt)


@dataclass(frozen=True)
class LQRFactory:
    """Designs :class:`controllers.LQR` on the design model (continuous, or discrete at
    ``dt``).

    Attributes
    ----------
    options : tuple of (str, object)
        Keyword arguments of ``LQR`` (e.g. ``(("friction_compensation", True),)``).
    """

    options: tuple = ()
    estimator = "KF"     # in front of it where the sensor lacks a state (analysis.experiments.compare)

    def __call__(self, plant, dt=None):
        """A fresh LQR designed on ``plant``.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
            ``None``: continuous design run every plant step; else a discrete design.
        """
        from controllers import LQR

        return LQR(plant, dt=dt, **dict(self.options))


#: Longest MPC horizon (steps) :class:`MPCFactory` builds when it rescales the horizon for a
#: faster sample time (a solve's cost grows with the horizon: at 100 Hz, 100 steps are far
#: slower than real time).
MPC_MAX_HORIZON = 50

#: Active-set iterations of one QP of the line-up's MPCs (``controllers.MPC``'s
#: ``qp_max_iter``, the bound its ``deadline`` mode uses): a real-time MPC bounds its work per
#: sample. Warm-started QPs need a few, so where the MPC works the runs are the same as with
#: ``qrqp``'s own limit of 1000; the bound matters where the QPs fail from a poor guess (the
#: balancing MPCs on the swing-up, hanging down), where one unbounded call took seconds.
LINEUP_QP_ITER = 50


def _mpc_options(options, qp_max_iter, deadline, sample_time, dt, window, own_dt):
    """The keyword arguments of an MPC the line-up builds (:class:`MPCFactory`): ``window``
    is its prediction window (s), ``own_dt`` its sample time when no rate is given."""
    kw = dict(options)
    if qp_max_iter is not None:
        kw.setdefault("qp_max_iter", qp_max_iter)
    if sample_time is not None:
        dt = sample_time
    if dt is not None:
        kw["dt"] = dt
        if "horizon" not in kw:
            kw["horizon"] = max(5, min(MPC_MAX_HORIZON, int(round(window / dt))))
    if deadline and "deadline" not in kw:
        kw["deadline"] = kw.get("dt", own_dt)
    return kw


@dataclass(frozen=True)
class MPCFactory:
    """Builds ``controllers.MPC`` on the design model.

    Rebuilt for a scenario's ``controller_dt``, the MPC samples *and predicts* at that rate
    and keeps its default prediction window (:data:`controllers.mpc.controller.DEFAULT_HORIZON` x
    :data:`controllers.mpc.controller.DEFAULT_DT`, 20 x 50 ms = 1 s) as far as :data:`MPC_MAX_HORIZON`
    steps allow: 1 s at 20 Hz, 0.5 s (50 steps) at 100 Hz. A fixed 20-step horizon at 100 Hz
    would look only 0.2 s ahead, too short to catch the rod.

    Attributes
    ----------
    options : tuple of (str, object)
        Keyword arguments of ``MPC`` (e.g. ``(("x_max", 3.0),)``); a ``horizon`` given here
        is kept as it is.
    qp_max_iter : int or None
        ``MPC``'s ``qp_max_iter`` unless ``options`` set it: :data:`LINEUP_QP_ITER`;
        ``None``: the MPC's own default.
    deadline : bool
        A real-time MPC: ``MPC(deadline=)`` equal to its sample time (unless ``options`` set
        one), so a call that takes longer is counted as a miss (and, for the SQP, cut short
        and replaced by its fallback).
    sample_time : float or None
        A variant with its own rate (s): built at it whatever the scenario's
        ``controller_dt`` (:func:`analysis.experiments.compare.run_pair` reports its rate as it is);
        ``None``: the scenario's rate.
    """

    options: tuple = ()
    qp_max_iter: int | None = LINEUP_QP_ITER
    deadline: bool = True
    sample_time: float | None = None
    run_cost = 10.0         # relative cost of one run (analysis.experiments.compare runs costly ones first)
    offers_linear_loop = False      # its controllers have no linear loop: no margins to build
    estimator = "EKF"       # in front of it where the sensor lacks a state (analysis.experiments.compare)

    def __call__(self, plant, dt=None):
        """A fresh MPC; ``dt`` is its sample (and prediction) step, default the MPC's own.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
            Ignored when :attr:`sample_time` is set.
        """
        import controllers
        from controllers.mpc.controller import DEFAULT_DT, DEFAULT_HORIZON

        return controllers.MPC(plant, **_mpc_options(
            self.options, self.qp_max_iter, self.deadline, self.sample_time, dt,
            DEFAULT_HORIZON * DEFAULT_DT, DEFAULT_DT))


@dataclass(frozen=True)
class SwingUpFactory:
    """Builds ``controllers.SwingUp`` on the design model."""

    estimator = "EKF"    # a rod that swings needs the nonlinear filter

    def __call__(self, plant, dt=None):
        """A fresh swing-up controller.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
            Its sample time (its balancing LQR is then a discrete design).
        """
        from controllers import SwingUp

        return SwingUp(plant, dt=dt)


@dataclass(frozen=True)
class LQGFactory:
    """Designs :class:`controllers.LQG` (a discrete LQR behind a Kalman filter on the
    encoders, :data:`plant.ENCODERS`) on the design model.

    Attributes
    ----------
    options : tuple of (str, object)
        Keyword arguments of ``LQG`` (e.g. ``(("friction_compensation", True),)``).
    """

    options: tuple = ()

    def __call__(self, plant, dt=None):
        """A fresh LQG; ``dt`` is its sample time, default 10 ms (LQG's own).

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        from controllers import LQG

        return LQG(plant, dt=0.01 if dt is None else dt, **dict(self.options))


@dataclass(frozen=True)
class OffsetFreeMPCFactory:
    """Builds :class:`controllers.OffsetFreeMPC` (the offset-free MPC behind its
    disturbance-estimating EKF, on the encoders) on the design model.

    Rebuilt for a scenario's ``controller_dt``, it keeps its 1 s prediction window as far as
    :data:`MPC_MAX_HORIZON` steps allow (as :class:`MPCFactory`).

    Attributes
    ----------
    options : tuple of (str, object)
        Keyword arguments of ``OffsetFreeMPC``.
    qp_max_iter : int or None
        As :class:`MPCFactory`'s.
    deadline : bool
        As :class:`MPCFactory`'s: a deadline equal to its sample time (its SQP is then cut
        at the deadline, so its runs depend on the machine and its load).
    sample_time : float or None
        As :class:`MPCFactory`'s.
    """

    options: tuple = ()
    qp_max_iter: int | None = LINEUP_QP_ITER
    deadline: bool = True
    sample_time: float | None = None
    run_cost = 30.0         # an SQP solve per sample and an EKF step with it
    offers_linear_loop = False

    def __call__(self, plant, dt=None):
        """A fresh offset-free MPC with its EKF; ``dt`` default its own (20 ms).

        Parameters
        ----------
        plant : CartPole
        dt : float or None
            Ignored when :attr:`sample_time` is set.
        """
        from controllers.mpc.offset_free import (OFFSET_FREE_DT, OFFSET_FREE_HORIZON,
                                             OffsetFreeMPC)

        kw = _mpc_options(self.options, self.qp_max_iter, self.deadline, self.sample_time,
                          dt, OFFSET_FREE_HORIZON * OFFSET_FREE_DT, OFFSET_FREE_DT)
        return OffsetFreeMPC(plant, **kw)


@dataclass(frozen=True)
class SwingUpEKFFactory:
    """Builds ``Observed(SwingUp, ExtendedKalmanFilter)`` on the design model: the swing-up
    controller from the encoders (x, theta), its state estimated by the EKF on the plant's
    own nonlinear step (a Kalman filter linearised at upright is no estimator for a rod that
    starts hanging; the EKF's angle innovation is wrapped, so it follows the rod round)."""

    def __call__(self, plant, dt=None):
        """A fresh observed swing-up controller; ``dt`` default 10 ms.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        from controllers import SwingUp
        from plant import ENCODERS

        return observe(SwingUp(plant, dt=0.01 if dt is None else dt), "EKF", plant, ENCODERS)
