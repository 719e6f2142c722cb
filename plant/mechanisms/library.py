"""The library of classic mechanisms, each derived from its Lagrangian by
:class:`~plant.mechanisms.lagrangian.Mechanism`.

=====================  ======================================================================
function               mechanism
=====================  ======================================================================
:func:`cart_pole`      the toolkit's cart-pole (the hand-written :mod:`plant.dynamics` without
                       dry friction), force on the cart
:func:`double_cart_pole` a double inverted pendulum on a cart, force on the cart
:func:`furuta`         the rotary (Furuta) pendulum with the Quanser QUBE-Servo 2's
                       parameters, torque (or motor voltage) on the arm
:func:`acrobot`        Gymnasium's Acrobot-v1 (Sutton and Barto's book dynamics), torque on
                       the second joint
=====================  ======================================================================

Every angle of an inverted link is measured from upright with the cart-pole's sign
convention (a link's centre of mass at ``x - l sin(theta)`` horizontally, so a positive force
on the cart raises the links' angular velocities), except the acrobot's, which keeps
Gymnasium's coordinates (``theta1`` from hanging, ``theta2`` relative to link 1).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from plant.validation import check_choice, check_positive, check_real
from plant.mechanisms.lagrangian import Actuation, Mechanism


def _values(positive, nonnegative=()) -> dict:
    """The parameters by name: masses, lengths and constants > 0, the rest (inertias about a
    centre, damping, gravity) >= 0; a bad value is a ``ValueError`` naming it."""
    out = {}
    for name, value in positive.items():
        out[name] = check_positive(name, value)
    for name, value in dict(nonnegative).items():
        out[name] = check_real(name, value, low=0.0)
    return out


def _cart_pole_kinetic(q, qd, p):
    return (0.5 * (p.M + p.m) * qd.x ** 2 - p.m * p.l * qd.x * qd.theta * np.cos(q.theta)
            + 0.5 * (p.J + p.m * p.l ** 2) * qd.theta ** 2)


def cart_pole(*, M=5.0, m=5.0, l=1.0, J=0.0, b=0.0, g=9.8, force_limit=500.0) -> Mechanism:
    """The cart-pole of :mod:`plant.dynamics`, derived from its Lagrangian.

    ``T = (M+m) x_dot^2 / 2 - m l x_dot theta_dot cos(theta) + (J + m l^2) theta_dot^2 / 2``,
    ``V = m g l cos(theta)``, viscous cart friction ``b`` as Rayleigh dissipation, the force
    on ``x``. No dry friction (a Lagrangian mechanism's dissipation is smooth): the defaults
    are the paper's plant (:data:`plant.PAPER`) without its dead zone.

    Parameters
    ----------
    M, m : float
        Cart and pendulum mass (kg).
    l : float
        Pivot to the pendulum's centre of mass (m).
    J : float
        Pendulum inertia about its centre of mass (kg m^2).
    b : float
        Viscous cart friction (N s/m).
    g : float
        Gravity (m/s^2).
    force_limit : float
        Actuator saturation (N).

    Returns
    -------
    Mechanism
        States ``('x', 'x_dot', 'theta', 'theta_dot')``, target upright at ``x = 0``.
    """
    return Mechanism(
        "cart_pole", ("x", "theta"), _cart_pole_kinetic,
        lambda q, p: p.m * p.g * p.l * np.cos(q.theta),
        _values({"M": M, "m": m, "l": l}, {"J": J, "b": b, "g": g}),
        actuated=Actuation("x", limit=force_limit), angles=("theta",),
        dissipation=lambda q, qd, p: 0.5 * p.b * qd.x ** 2,
        geometry=lambda q, p: [(q.x, 0.0), (q.x - p.l * np.sin(q.theta),
                                            p.l * np.cos(q.theta))])


def _double_kinetic(q, qd, p):
    # the rods' centres move at (x_dot - h1 c1 th1_dot, -h1 s1 th1_dot) and (x_dot - L1 c1
    # th1_dot - h2 c2 th2_dot, -L1 s1 th1_dot - h2 s2 th2_dot), h_i = L_i / 2; with
    # sin^2 + cos^2 = 1 their energy collects into (c1 c2 + s1 s2 = cos(theta1 - theta2),
    # kept as a product: no third angle to take the sine and cosine of)
    c1, s1, c2, s2 = np.cos(q.theta1), np.sin(q.theta1), np.cos(q.theta2), np.sin(q.theta2)
    h1, h2 = 0.5 * p.L1, 0.5 * p.L2
    a1 = p.m1 * h1 + p.m2 * p.L1
    i1 = p.m1 * h1 ** 2 + p.m1 * p.L1 ** 2 / 12 + p.m2 * p.L1 ** 2
    i2 = p.m2 * h2 ** 2 + p.m2 * p.L2 ** 2 / 12
    return (0.5 * (p.M + p.m1 + p.m2) * qd.x ** 2
            - a1 * c1 * qd.x * qd.theta1 - p.m2 * h2 * c2 * qd.x * qd.theta2
            + 0.5 * i1 * qd.theta1 ** 2 + 0.5 * i2 * qd.theta2 ** 2
            + p.m2 * p.L1 * h2 * (c1 * c2 + s1 * s2) * qd.theta1 * qd.theta2)


def _double_potential(q, p):
    return p.g * (p.m1 * 0.5 * p.L1 * np.cos(q.theta1)
                  + p.m2 * (p.L1 * np.cos(q.theta1) + 0.5 * p.L2 * np.cos(q.theta2)))


def _double_geometry(q, p):
    jx, jy = q.x - p.L1 * np.sin(q.theta1), p.L1 * np.cos(q.theta1)
    return [(q.x, 0.0), (jx, jy), (jx - p.L2 * np.sin(q.theta2), jy + p.L2 * np.cos(q.theta2))]


def double_cart_pole(*, M=1.5, m1=0.5, L1=0.5, m2=0.75, L2=0.75, b=0.0, g=9.81,
                     force_limit=math.inf) -> Mechanism:
    """A double inverted pendulum on a cart: two uniform rods in a chain, absolute angles
    from upright (link ``i``'s centre of mass at ``x - L_i/2 sin(theta_i)`` from its lower
    joint, the second link's lower joint at the first one's end).

    Parameters
    ----------
    M : float
        Cart mass (kg).
    m1, L1 : float
        First (lower) rod's mass (kg) and length (m); inertia ``m1 L1^2 / 12`` about its
        centre.
    m2, L2 : float
        Second rod's mass (kg) and length (m).
    b : float
        Viscous cart friction (N s/m).
    g : float
        Gravity (m/s^2).
    force_limit : float
        Actuator saturation (N); default unlimited.

    Returns
    -------
    Mechanism
        States ``('x', 'x_dot', 'theta1', 'theta1_dot', 'theta2', 'theta2_dot')``, force on
        the cart, target upright at ``x = 0``.
    """
    return Mechanism(
        "double_cart_pole", ("x", "theta1", "theta2"), _double_kinetic, _double_potential,
        _values({"M": M, "m1": m1, "L1": L1, "m2": m2, "L2": L2}, {"b": b, "g": g}),
        actuated=Actuation("x", limit=force_limit),
        angles=("theta1", "theta2"), dissipation=lambda q, qd, p: 0.5 * p.b * qd.x ** 2,
        geometry=_double_geometry)


def _furuta_kinetic(q, qd, p):
    lp = 0.5 * p.Lp
    Jr, Jp = p.Mr * p.Lr ** 2 / 12, p.Mp * p.Lp ** 2 / 12
    st, ct = np.sin(q.theta), np.cos(q.theta)
    # the pendulum's centre: Lr e_r(phi) - lp sin(theta) e_t(phi) + lp cos(theta) e_z
    v2 = ((lp * st * qd.phi) ** 2 + (p.Lr * qd.phi - lp * ct * qd.theta) ** 2
          + (lp * st * qd.theta) ** 2)
    # a thin rod turns about its centre at theta_dot and, across the rod, phi_dot sin(theta)
    return (0.5 * Jr * qd.phi ** 2 + 0.5 * p.Mp * v2
            + 0.5 * Jp * (qd.theta ** 2 + (st * qd.phi) ** 2))


def _furuta_geometry(q, p):
    # seen from the front (along the arm at phi = 0): the arm's tip, then the pendulum's end
    tip = p.Lr * np.sin(q.phi)
    return [(0.0, 0.0), (tip, 0.0),
            (tip - p.Lp * np.sin(q.theta) * np.cos(q.phi), p.Lp * np.cos(q.theta))]


#: The QUBE-Servo 2's motor: resistance (ohm), torque constant (N m/A), back-EMF constant
#: (V s/rad).
QUBE_MOTOR = MappingProxyType({"Rm": 8.4, "kt": 0.042, "km": 0.042})


def furuta(*, input="torque", Mr=0.095, Lr=0.085, Mp=0.024, Lp=0.129, Dr=0.0015, Dp=0.0005,
           g=9.81, motor=QUBE_MOTOR, force_limit=None) -> Mechanism:
    """The rotary inverted (Furuta) pendulum, with the Quanser QUBE-Servo 2's parameters.

    The arm (angle ``phi`` about the vertical motor axis) has inertia ``Mr Lr^2 / 12`` about
    that axis (as Quanser's workbook takes it); the pendulum (angle ``theta`` from upright),
    a uniform rod pivoted at the arm's tip, has its centre at ``Lp / 2`` and inertia
    ``Mp Lp^2 / 12`` about it. A positive torque on the arm raises ``theta_dot`` (the
    cart-pole's convention; Quanser's linear model has the same signs).

    Parameters
    ----------
    input : {"torque", "voltage"}
        The input: the torque on the arm (N m), or the motor's voltage (V), whose torque is
        ``kt (V - km phi_dot) / Rm`` (the back-EMF term adds ``kt km / Rm`` to the arm's
        damping).
    Mr, Lr : float
        Arm mass (kg) and length (m).
    Mp, Lp : float
        Pendulum mass (kg) and length (m).
    Dr, Dp : float
        Viscous damping of the arm and the pendulum (N m s/rad); Quanser's values.
    g : float
        Gravity (m/s^2).
    motor : Mapping[str, float]
        The motor's ``Rm`` (ohm), ``kt`` (N m/A) and ``km`` (V s/rad); default
        :data:`QUBE_MOTOR` (a mapping with some of them overrides those).
    force_limit : float or None
        Input saturation; default unlimited for a torque, 10 V for the voltage.

    Returns
    -------
    Mechanism
        States ``('phi', 'phi_dot', 'theta', 'theta_dot')``, target upright at ``phi = 0``.
    """
    check_choice("input", input, ("torque", "voltage"))
    voltage = input == "voltage"
    params = _values({"Mr": Mr, "Lr": Lr, "Mp": Mp, "Lp": Lp}, {"Dr": Dr, "Dp": Dp, "g": g})
    if not isinstance(motor, Mapping):
        raise TypeError(f"motor must be a mapping of Rm, kt, km, got {type(motor).__name__}")
    unknown = sorted(set(motor) - set(QUBE_MOTOR))
    if unknown:
        raise ValueError(f"motor: unknown parameter(s) {unknown}; allowed Rm, kt, km")
    motor = _values({**QUBE_MOTOR, **motor})
    if voltage:
        params.update(motor)

    def dissipation(q, qd, p):
        arm = p.Dr + (p.kt * p.km / p.Rm if voltage else 0.0)
        return 0.5 * arm * qd.phi ** 2 + 0.5 * p.Dp * qd.theta ** 2

    limit = (10.0 if voltage else math.inf) if force_limit is None else force_limit
    return Mechanism(
        "furuta", ("phi", "theta"), _furuta_kinetic,
        lambda q, p: p.Mp * p.g * 0.5 * p.Lp * np.cos(q.theta), params,
        actuated=Actuation("phi", gain=(lambda p: p.kt / p.Rm) if voltage else None,
                           name="V" if voltage else "tau", limit=limit),
        angles=("phi", "theta"), dissipation=dissipation, geometry=_furuta_geometry)


def _acrobot_kinetic(q, qd, p):
    w2 = qd.theta1 + qd.theta2
    return (0.5 * (p.m1 * p.lc1 ** 2 + p.I1) * qd.theta1 ** 2
            + 0.5 * p.m2 * (p.l1 ** 2 * qd.theta1 ** 2 + p.lc2 ** 2 * w2 ** 2
                            + 2 * p.l1 * p.lc2 * np.cos(q.theta2) * qd.theta1 * w2)
            + 0.5 * p.I2 * w2 ** 2)


def _acrobot_potential(q, p):
    return -p.g * (p.m1 * p.lc1 * np.cos(q.theta1)
                   + p.m2 * (p.l1 * np.cos(q.theta1) + p.lc2 * np.cos(q.theta1 + q.theta2)))


def _acrobot_geometry(q, p):
    ex, ey = p.l1 * np.sin(q.theta1), -p.l1 * np.cos(q.theta1)
    return [(0.0, 0.0), (ex, ey), (ex + p.l2 * np.sin(q.theta1 + q.theta2),
                                   ey - p.l2 * np.cos(q.theta1 + q.theta2))]


def acrobot(*, m1=1.0, m2=1.0, l1=1.0, l2=1.0, lc1=0.5, lc2=0.5, I1=1.0, I2=1.0, g=9.8,
            force_limit=math.inf) -> Mechanism:
    """Gymnasium's Acrobot-v1: two links, the torque on the second (elbow) joint.

    Gymnasium's coordinates and parameters: ``theta1`` is the first link's angle from
    hanging straight down, ``theta2`` the second link's angle relative to the first;
    ``I1``, ``I2`` are the links' inertias about their centres of mass (Sutton and Barto's
    book dynamics, ``AcrobotEnv._dsdt``). The balancing target is upright, ``theta1 = pi``,
    ``theta2 = 0``. Gymnasium clips the velocities and offers torques of -1, 0, 1 only; this
    mechanism is the continuous dynamics, any torque.

    Parameters
    ----------
    m1, m2 : float
        Link masses (kg).
    l1, l2 : float
        Link lengths (m) (``l2`` is drawn only).
    lc1, lc2 : float
        Joint to centre of mass (m).
    I1, I2 : float
        Inertias about the centres of mass (kg m^2).
    g : float
        Gravity (m/s^2).
    force_limit : float
        Torque saturation (N m); default unlimited.

    Returns
    -------
    Mechanism
        States ``('theta1', 'theta1_dot', 'theta2', 'theta2_dot')``.
    """
    return Mechanism(
        "acrobot", ("theta1", "theta2"), _acrobot_kinetic, _acrobot_potential,
        _values({"m1": m1, "m2": m2, "l1": l1, "l2": l2}, {"lc1": lc1, "lc2": lc2, "I1": I1,
                                                           "I2": I2, "g": g}),
        actuated=Actuation("theta2", name="tau", limit=force_limit),
        angles=("theta1", "theta2"), target={"theta1": math.pi, "theta2": 0.0},
        geometry=_acrobot_geometry)
