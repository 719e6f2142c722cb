"""Offset-free MPC: the MPC fed by an EKF that also estimates a constant force on the cart.

``OffsetFreeMPC(plant, ...)`` is ``Observed(MPC(plant, ...,
settings=MPCSettings(offset_free=True)), ExtendedKalmanFilter(plant, ...,
settings=EKFSettings(disturbance=True)))``: at each sample the filter estimates ``[x, x_dot,
theta, theta_dot, d]`` from the measurement (by default the encoders, x and
theta) and the force commanded at the previous sample, and the MPC plans with the
disturbance estimate ``d`` as a parameter of its NLP (:class:`controllers.MPC`,
``offset_free``). Both use the plant's own CasADi step, with ``d`` added to the force; there
is no second model. On a :class:`plant.Mechanism` the same holds with its state and ``d``
added to its input (the filter reads ``Sensor.encoders(mechanism)`` by default): the double
pendulum under a constant push on its cart holds the cart at its target, where the plain
MPC comes to rest off it (tests/test_offset_free.py).

Why it removes the offset: a constant force ``d_true`` on the cart, or a model error that a
force can stand for (a heavier rod, more dry friction than designed for), makes the filter's
innovation non-zero until ``d`` has absorbed it; the MPC's steady-state force target is then
``-d``, so the equilibrium it steers to is the reference itself (the standard
disturbance-model argument for offset-free MPC: Pannocchia and Rawlings, AIChE J. 49(2),
2003; Maeder, Borrelli and Morari, Automatica 45(10), 2009).
"""
from __future__ import annotations

from dataclasses import replace

from plant import Sensor

from controllers.estimators.ekf import EKFSettings, ExtendedKalmanFilter
from controllers.mpc.controller import MPC, MPCSettings, prediction_substeps

#: Default sample time (s) and horizon (steps): a 1 s window at 50 Hz. At the MPC's own 20 Hz
#: the dead-zone mismatch of the model-mismatch scenario (twice the designed dry friction)
#: leaves a limit cycle of the rod; at 50 Hz the rod settles (tests/test_offset_free.py).
OFFSET_FREE_DT = 0.02
OFFSET_FREE_HORIZON = 50
from controllers.estimators.observed import Observed

__all__ = ["OffsetFreeMPC", "OFFSET_FREE_DT", "OFFSET_FREE_HORIZON"]


class OffsetFreeMPC(Observed):
    """The offset-free MPC behind its disturbance-estimating EKF (module notes).

    Parameters
    ----------
    plant : CartPole or Mechanism
        The design model of both parts; a plant the filter (and its ``sensor``) cannot take
        is refused by the filter, which is built first, before the NLP.
    sensor : plant.Sensor or None
        What the filter reads; default ``Sensor.encoders(plant)``, the plant's encoders
        (:data:`plant.ENCODERS` on the cart-pole: its x and theta).
    dt : float
        Sample time (s) of both, > 0; default :data:`OFFSET_FREE_DT`.
    QN, RN : as in :class:`~controllers.ExtendedKalmanFilter`
        The filter's noise covariances (defaults from the plant and the sensor).
    QD : float or None
        Variance (N^2) of the disturbance's change per sample (default
        :func:`controllers.estimators.ekf.default_disturbance_variance`).
    **mpc_options
        Keyword arguments of :class:`controllers.MPC` (``horizon``, default
        :data:`OFFSET_FREE_HORIZON`; ``x_max``, ``settings``, ...); the settings'
        ``offset_free`` is always True.

    See Also
    --------
    MPC : the controller it extends

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> c = OffsetFreeMPC(CartPole(PAPER), horizon=10)
    >>> c.reads, c.dt, c.controller.offset_free
    (('x', 'theta'), 0.02, True)
    """

    def __init__(self, plant, sensor=None, dt=OFFSET_FREE_DT, *, QN=None, RN=None,
                 QD=None, **mpc_options):
        if sensor is None:
            sensor = Sensor.encoders(plant)
        settings = mpc_options.pop("settings", None)
        if settings is None:
            settings = MPCSettings()
        elif not isinstance(settings, MPCSettings):
            raise TypeError(f"settings must be an MPCSettings, got {type(settings).__name__}")
        mpc_options.setdefault("horizon", OFFSET_FREE_HORIZON)
        # the filter first: it checks the plant and the sensor in moments, the NLP takes
        # seconds to build; both predict with the MPC's substeps
        ekf = ExtendedKalmanFilter(plant, sensor, dt, QN, RN, settings=EKFSettings(
            substeps=prediction_substeps(dt, settings.substeps), disturbance=True, QD=QD))
        mpc = MPC(plant, dt=dt, settings=replace(settings, offset_free=True), **mpc_options)
        super().__init__(mpc, ekf)
        # the estimate's last entry, after the plant's states (xhat[4] on the cart-pole)
        self._disturbance_key = f"xhat[{len(plant.state_names)}]"

    sensor = property(lambda self: self._est.sensor, doc="The sensor the filter reads.")

    @property
    def disturbance(self) -> float:
        """The current disturbance estimate (N; on a mechanism in its input's units)."""
        return float(self._info.get(self._disturbance_key, 0.0))

    def __repr__(self) -> str:
        return f"OffsetFreeMPC({self._ctrl!r}, reads={self.reads})"
