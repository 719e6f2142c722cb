"""The line-up's factories: frozen, module-level classes (so they pickle into worker
processes) that design one controller for a plant, ``factory(plant)`` or ``factory(plant,
dt=...)`` (:mod:`analysis.lineup` holds the line-up itself and re-exports them).
"""
from __future__ import annotations

from dataclasses import dataclass

from controllers.pid import PID

__all__ = ["PIDFactory", "LQRFactory", "MPCFactory", "SwingUpFactory", "LQGFactory",
           "OffsetFreeMPCFactory", "SwingUpEKFFactory", "MPC_MAX_HORIZON", "LINEUP_QP_ITER"]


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


@dataclass(frozen=True)
class MPCFactory:
    """Builds ``controllers.MPC`` on the design model.

    Rebuilt for a scenario's ``controller_dt``, the MPC keeps its default prediction window
    (:data:`controllers.mpc.DEFAULT_HORIZON` x :data:`controllers.mpc.DEFAULT_DT`, 20 x 50 ms
    = 1 s) as far as :data:`MPC_MAX_HORIZON` steps allow: 1 s at 20 Hz, 0.5 s (50 steps) at
    100 Hz. A fixed 20-step horizon at 100 Hz would look only 0.2 s ahead, too short to
    catch the rod.

    Attributes
    ----------
    options : tuple of (str, object)
        Keyword arguments of ``MPC`` (e.g. ``(("x_max", 3.0),)``); a ``horizon`` given here
        is kept as it is.
    qp_max_iter : int or None
        ``MPC``'s ``qp_max_iter`` unless ``options`` set it: :data:`LINEUP_QP_ITER`;
        ``None``: the MPC's own default.
    """

    options: tuple = ()
    qp_max_iter: int | None = LINEUP_QP_ITER
    run_cost = 10.0         # relative cost of one run (analysis.compare runs costly ones first)
    offers_linear_loop = False      # its controllers have no linear loop: no margins to build

    def __call__(self, plant, dt=None):
        """A fresh MPC; ``dt`` is its sample (and prediction) step, default the MPC's own.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        import controllers
        from controllers.mpc import DEFAULT_DT, DEFAULT_HORIZON

        kw = dict(self.options)
        if self.qp_max_iter is not None:
            kw.setdefault("qp_max_iter", self.qp_max_iter)
        if dt is not None:
            kw["dt"] = dt
            if "horizon" not in kw:
                window = DEFAULT_HORIZON * DEFAULT_DT
                kw["horizon"] = max(5, min(MPC_MAX_HORIZON, int(round(window / dt))))
        return controllers.MPC(plant, **kw)


@dataclass(frozen=True)
class SwingUpFactory:
    """Builds ``controllers.SwingUp`` on the design model."""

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
    """

    options: tuple = ()
    qp_max_iter: int | None = LINEUP_QP_ITER
    run_cost = 30.0         # an SQP solve at 50 Hz and an EKF step with it
    offers_linear_loop = False

    def __call__(self, plant, dt=None):
        """A fresh offset-free MPC with its EKF; ``dt`` default its own (20 ms).

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        from controllers.offset_free import (OFFSET_FREE_DT, OFFSET_FREE_HORIZON,
                                             OffsetFreeMPC)

        kw = dict(self.options)
        if self.qp_max_iter is not None:
            kw.setdefault("qp_max_iter", self.qp_max_iter)
        if dt is not None:
            kw["dt"] = dt
            if "horizon" not in kw:
                window = OFFSET_FREE_HORIZON * OFFSET_FREE_DT
                kw["horizon"] = max(5, min(MPC_MAX_HORIZON, int(round(window / dt))))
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
        from controllers import ExtendedKalmanFilter, Observed, SwingUp
        from plant import ENCODERS

        dt = 0.01 if dt is None else dt
        ekf = ExtendedKalmanFilter(plant, ENCODERS, dt, substeps=max(1, round(dt / 0.005)))
        return Observed(SwingUp(plant, dt=dt), ekf)
