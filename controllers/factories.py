"""The line-up's factory: :class:`Factory`, one frozen, module-level recipe (so it pickles
into worker processes) that designs one controller for a plant, ``factory(plant)`` or
``factory(plant, dt=...)``, from a controller class or a module-level design function and its
options; the design functions of the controllers that are not a class called with the plant
(:func:`fixed_pid`, :func:`lineup_mpc`, :func:`lineup_offset_free_mpc`,
:func:`observed_swing_up`); :func:`observe`, the estimator the comparison puts in front of a
full-state controller. :mod:`analysis.experiments.lineup` holds the line-up itself.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

from plant.disturbances import FrozenDict
from plant.validation import check_bool, check_positive

from controllers.pid import PID

__all__ = ["Factory", "fixed_pid", "lineup_mpc", "lineup_offset_free_mpc",
           "observed_swing_up", "MPC_MAX_HORIZON", "LINEUP_QP_ITER", "ESTIMATORS", "observe",
           "named_estimator"]

#: The estimators :func:`observe` puts in front of a full-state controller whose sensor lacks
#: what it reads: the line-up's Kalman filter (linear laws) and its EKF (the MPC, the
#: swing-up), each by the short name a row carries.
ESTIMATORS = ("KF", "EKF")


def named_estimator(factory, missing, sensor) -> str:
    """The estimator (:data:`ESTIMATORS`) a factory's controllers run behind when ``sensor``
    does not measure the states ``missing`` that they read: the factory's ``estimator``.

    Parameters
    ----------
    factory : callable
        A line-up factory (a :class:`Factory`, or any callable: one without an
        ``estimator`` names none).
    missing : sequence of str
        The states the controller reads that the sensor does not measure (not empty).
    sensor : plant.Sensor

    Returns
    -------
    str

    Raises
    ------
    ValueError
        The factory names no estimator: the message says what is missing and the remedy.
    """
    kind = getattr(factory, "estimator", None)
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"reads {', '.join(missing)}, which the sensor {sensor.name!r} does "
                         "not measure, and has no estimator (put one in front: "
                         "controllers.Observed)")
    return kind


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
    plant : CartPole or Mechanism
        The design model the filter predicts with.
    sensor : plant.Sensor
        What is measured, by the plant's state names (it is bound to ``plant``,
        :meth:`plant.Sensor.on`).

    Returns
    -------
    controllers.Observed
    """
    from controllers import EKFSettings, ExtendedKalmanFilter, KalmanFilter, Observed

    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    dt = getattr(controller, "dt", None)
    if dt is None:
        raise ValueError("controller: an estimator needs a controller with a sample time "
                         "(dt is None)")
    sensor = sensor.on(plant)
    if estimator == "KF":
        return Observed(controller, KalmanFilter(plant, sensor, dt))
    substeps = getattr(controller, "substeps", None) or max(1, round(dt / 0.005))
    return Observed(controller, ExtendedKalmanFilter(plant, sensor, dt,
                                                     settings=EKFSettings(substeps=substeps)))


@dataclass(frozen=True)
class Factory:
    """Designs one controller for a plant: ``factory(plant)`` or ``factory(plant, dt=...)``
    calls ``design(plant, **options)``, with ``dt=`` added where the design takes one.

    Frozen and made of module-level objects, so it pickles into worker processes and two
    factories of the same recipe are equal.

    Attributes
    ----------
    design : callable
        A controller class or a module-level design function, called as ``design(plant,
        **options)`` (and ``dt=`` when :attr:`takes_dt`).
    options : mapping
        Its keyword arguments (kept as a read-only :class:`plant.disturbances.FrozenDict`).
    takes_dt : bool
        ``design`` takes a sample time ``dt=``: a scenario's ``controller_dt``, else
        :attr:`default_dt`; ``False``: the controller runs at its own rate.
    default_dt : float or None
        The sample time (s) when the caller gives none; ``None``: the design's own default
        (no ``dt=`` is passed).
    sample_time : float or None
        A variant with its own rate (s): built at it whatever the caller's ``dt``
        (:func:`analysis.experiments.compare.run_pair` reports its rate as it is); ``None``:
        the caller's rate.
    estimator : str
        The estimator (:data:`ESTIMATORS`) :func:`analysis.experiments.compare.run_pair`
        puts in front of it where the sensor lacks a state it reads; ``""``: none (the run
        is then N/A).
    run_cost : float
        Relative cost of one run, > 0 (:func:`analysis.experiments.compare.run_cost` runs
        costly ones first).
    offers_linear_loop : bool
        Its controllers may have a linear loop (``False``: no margins to build).

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> from controllers import LQR
    >>> Factory(LQR, {"friction_compensation": True})(CartPole(PAPER), dt=0.01).dt
    0.01
    """

    design: Callable
    options: Mapping = FrozenDict()
    takes_dt: bool = True
    default_dt: float | None = None
    sample_time: float | None = None
    estimator: str = ""
    run_cost: float = 1.0
    offers_linear_loop: bool = True

    def __post_init__(self):
        if not callable(self.design):
            raise TypeError(f"design must be a controller class or a design function, got "
                            f"{type(self.design).__name__}")
        if not isinstance(self.options, Mapping) or not all(
                isinstance(k, str) for k in self.options):
            raise TypeError("options must be a mapping of keyword names to values, got "
                            f"{type(self.options).__name__}")
        object.__setattr__(self, "options", FrozenDict(self.options))
        object.__setattr__(self, "takes_dt", check_bool("takes_dt", self.takes_dt))
        for name in ("default_dt", "sample_time"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.estimator and self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be '' or one of {', '.join(ESTIMATORS)}, got "
                             f"{self.estimator!r}")
        object.__setattr__(self, "run_cost", check_positive("run_cost", self.run_cost))
        object.__setattr__(self, "offers_linear_loop",
                           check_bool("offers_linear_loop", self.offers_linear_loop))

    def __call__(self, plant, dt=None):
        """A fresh controller designed on ``plant``.

        Parameters
        ----------
        plant : CartPole
            The design model.
        dt : float or None
            Its sample time (ignored when :attr:`sample_time` is set or the design takes
            none); ``None``: :attr:`default_dt`.
        """
        kw = dict(self.options)
        if self.takes_dt:
            if self.sample_time is not None:
                dt = self.sample_time
            if dt is None:
                dt = self.default_dt
            if dt is not None:
                kw["dt"] = dt
        return self.design(plant, **kw)

    def with_options(self, **options):
        """The same recipe with ``options`` added to (or replacing) its own.

        Parameters
        ----------
        **options
            Keyword arguments of :attr:`design`.
        """
        return replace(self, options={**self.options, **options})


def fixed_pid(plant, *, gains, dt=1e-3):
    """The paper's PID with fixed gains on the plant's pendulum angle: ``PID(*gains, dt=dt)``
    on the cart-pole's theta (error = theta), and on another plant
    ``PID(*gains, dt=dt, plant=plant)``, on its first angle that is not actuated (the
    double pendulum's ``theta1``, the Furuta's ``theta``, the acrobot's ``theta1``), its
    error measured from the plant's target of it.

    The gains are the paper's, tuned on its cart-pole: on another mechanism the run is a
    valid experiment (a single-angle PID does not balance a double pendulum), not a refusal.

    Parameters
    ----------
    plant : CartPole or Mechanism
        The plant whose state the PID reads (a plant with no unactuated angle is refused
        with a ``ValueError`` saying so).
    gains : tuple of 3 floats
        ``(Kp, Ki, Kd)``.
    dt : float
        Its sample time (s), default 1 ms (the paper's).
    """
    from plant.sensors import STATE_NAMES, plant_state_names

    if plant_state_names(plant) == STATE_NAMES:
        return PID(*gains, dt=dt)
    return PID(*gains, dt=dt, plant=plant)


#: Longest MPC horizon (steps) :func:`lineup_mpc` builds when it rescales the horizon for a
#: faster sample time (a solve's cost grows with the horizon: at 100 Hz, 100 steps are far
#: slower than real time).
MPC_MAX_HORIZON = 50

#: Active-set iterations of one QP of the line-up's MPCs (:class:`controllers.MPCSettings`'
#: ``qp_max_iter``, the bound its ``deadline`` mode uses): a real-time MPC bounds its work per
#: sample. Warm-started QPs need a few, so where the MPC works the runs are the same as with
#: ``qrqp``'s own limit of 1000; the bound matters where the QPs fail from a poor guess (the
#: balancing MPCs on the swing-up, hanging down), where one unbounded call took seconds.
LINEUP_QP_ITER = 50


def _mpc_keywords(options, dt, window, own_dt, qp_max_iter, deadline):
    """The keyword arguments of an MPC the line-up builds: ``window`` is its prediction
    window (s), ``own_dt`` its sample time when no rate is given."""
    from controllers.mpc.controller import MPCSettings

    kw = dict(options)
    settings = kw.get("settings") or MPCSettings()
    if dt is not None:
        kw["dt"] = dt
        if "horizon" not in kw:
            kw["horizon"] = max(5, min(MPC_MAX_HORIZON, int(round(window / dt))))
    if qp_max_iter is not None and settings.qp_max_iter is None:
        settings = replace(settings, qp_max_iter=qp_max_iter)
    if deadline and settings.deadline is None:
        settings = replace(settings, deadline=kw.get("dt", own_dt))
    kw["settings"] = settings
    return kw


def lineup_mpc(plant, dt=None, *, qp_max_iter=LINEUP_QP_ITER, deadline=True, **options):
    """:class:`controllers.MPC` as the line-up runs it: a real-time MPC whose work per sample
    is bounded.

    Rebuilt for a scenario's ``controller_dt``, the MPC samples *and predicts* at that rate
    and keeps its default prediction window (:data:`controllers.mpc.controller.DEFAULT_HORIZON`
    x :data:`controllers.mpc.controller.DEFAULT_DT`, 20 x 50 ms = 1 s) as far as
    :data:`MPC_MAX_HORIZON` steps allow: 1 s at 20 Hz, 0.5 s (50 steps) at 100 Hz. A fixed
    20-step horizon at 100 Hz would look only 0.2 s ahead, too short to catch the rod.

    Parameters
    ----------
    plant : CartPole
        The design model.
    dt : float or None
        Its sample (and prediction) step; ``None``: the MPC's own.
    qp_max_iter : int or None
        The settings' ``qp_max_iter`` unless ``options``' settings set one:
        :data:`LINEUP_QP_ITER`; ``None``: the MPC's own default.
    deadline : bool
        A real-time MPC: a ``deadline`` equal to its sample time (unless ``options``'
        settings set one), so a call that takes longer is counted as a miss (and, for the
        SQP, cut short and replaced by its fallback).
    **options
        Keyword arguments of :class:`controllers.MPC` (``x_max``, ``settings``, ...); a
        ``horizon`` given here is kept as it is.
    """
    import controllers
    from controllers.mpc.controller import DEFAULT_DT, DEFAULT_HORIZON

    return controllers.MPC(plant, **_mpc_keywords(
        options, dt, DEFAULT_HORIZON * DEFAULT_DT, DEFAULT_DT, qp_max_iter, deadline))


def lineup_offset_free_mpc(plant, dt=None, *, qp_max_iter=LINEUP_QP_ITER, deadline=True,
                           **options):
    """:class:`controllers.OffsetFreeMPC` (the offset-free MPC behind its
    disturbance-estimating EKF, on the encoders) as the line-up runs it: its 1 s prediction
    window kept as far as :data:`MPC_MAX_HORIZON` steps allow, and bounded as
    :func:`lineup_mpc` (a deadline equal to its sample time cuts its SQP, so its runs depend
    on the machine and its load).

    Parameters
    ----------
    plant : CartPole
        The design model.
    dt : float or None
        Its sample time; ``None``: its own (20 ms).
    qp_max_iter : int or None
        As :func:`lineup_mpc`'s.
    deadline : bool
        As :func:`lineup_mpc`'s.
    **options
        Keyword arguments of :class:`controllers.OffsetFreeMPC`.
    """
    from controllers.mpc.offset_free import (OFFSET_FREE_DT, OFFSET_FREE_HORIZON,
                                             OffsetFreeMPC)

    return OffsetFreeMPC(plant, **_mpc_keywords(
        options, dt, OFFSET_FREE_HORIZON * OFFSET_FREE_DT, OFFSET_FREE_DT, qp_max_iter,
        deadline))


def observed_swing_up(plant, dt=0.01):
    """``Observed(SwingUp, ExtendedKalmanFilter)``: the swing-up controller from the encoders
    (x, theta), its state estimated by the EKF on the plant's own nonlinear step (a Kalman
    filter linearised at upright is no estimator for a rod that starts hanging; the EKF's
    angle innovation is wrapped, so it follows the rod round).

    Parameters
    ----------
    plant : CartPole
        The design model.
    dt : float
        Its sample time (s), default 10 ms.
    """
    from controllers import SwingUp
    from plant import ENCODERS

    return observe(SwingUp(plant, dt=dt), "EKF", plant, ENCODERS)
