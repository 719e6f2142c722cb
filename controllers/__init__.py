"""Controllers behind one interface: ``u = controller(t, s)``, ``reset()``, ``dt``,
``last_info``; estimators and the observed controllers they feed (``Observed``, ``LQG``)."""
from controllers.base import Controller
from controllers.estimators.ekf import EKFSettings, ExtendedKalmanFilter
from controllers.estimators.kalman import FullStateEstimator, KalmanFilter
from controllers.friction import FrictionCompensation, compensate
from controllers.lqr import LQR
from controllers.mpc.controller import MPC, MPCSettings
from controllers.estimators.observed import LQG, Observed
from controllers.mpc.offset_free import OffsetFreeMPC
from controllers.pid import PID, PIDSettings, wrap_angle
from controllers.policy import PolicyController, PolicyFactory
from controllers.swingup import SwingUp

__all__ = ["Controller", "PID", "PIDSettings", "LQR", "MPC", "MPCSettings", "SwingUp",
           "PolicyController", "PolicyFactory", "FrictionCompensation", "compensate",
           "wrap_angle", "KalmanFilter", "ExtendedKalmanFilter", "EKFSettings",
           "FullStateEstimator", "Observed", "LQG", "OffsetFreeMPC"]
