"""The equations of motion, written once.

:func:`accelerations` is the only place where the cart-pole's physics is written. It uses
nothing but ``np.sin``, ``np.cos``, ``np.abs``, ``np.sign``, ``np.fmax``/``np.fmin``,
comparisons and arithmetic, so the *same* Python source

* evaluates on ``casadi.SX`` symbols (exact Jacobians, the MPC model:
  :func:`casadi_dynamics`), and
* compiles with ``numba.njit`` into the kernels used for fast rollouts (:data:`accel_kernel`).

The integrator step :func:`step` is written the same way, once: :data:`step_kernel` is its
numba compilation and :func:`casadi_step` its CasADi trace.

State-dependent branches are written as arithmetic selections (``c * a + (1 - c) * b``) so
that they trace symbolically; the friction model is an integer code chosen before tracing.

Lagrangian derivation (cart mass ``M``, pendulum mass ``m`` at distance ``l`` from the pivot,
inertia ``J`` about its centre of mass, net horizontal force ``F`` on the cart)::

    (M+m) x'' - m l cos(th) th'' + m l th'^2 sin(th) = F
    -m l cos(th) x'' + (J + m l^2) th''  - m g l sin(th) = 0

With ``J = 0`` these are the paper's eqs. (20) and (27).
"""
from __future__ import annotations

import types

import numba
import numpy as np

FRICTION_NONE = 0
FRICTION_PAPER = 1
FRICTION_COULOMB = 2
FRICTION_STICTION = 3
FRICTION_STRIBECK = 4

INTEGRATORS = ("paper", "euler", "semi-implicit", "rk4")
INTEGRATOR_CODES = {name: code for code, name in enumerate(INTEGRATORS)}


def accelerations(x_dot, theta, theta_dot, u, M, m, l, J, b, mu, g, v_stick, r_s, v_s, asym,
                  friction):
    """Cart and pendulum accelerations ``(x'', theta'')``.

    Parameters
    ----------
    x_dot, theta, theta_dot : float or casadi.SX
        Cart velocity (m/s), rod angle from upright (rad), rod angular velocity (rad/s).
        The cart position does not enter the dynamics.
    u : float or casadi.SX
        Force applied by the actuator to the cart (N), before friction.
    M, m, l, J, b, mu, g, v_stick, r_s, v_s, asym : float
        Parameters as in :class:`plant.PlantParams` (``v_stick`` is its
        ``stiction_velocity``, ``r_s`` its ``stiction_ratio``, ``v_s`` its
        ``stribeck_velocity``, ``asym`` its ``mu_asymmetry``).
    friction : int
        0 none, 1 the paper's eq. (21) dead zone, 2 Coulomb, 3 Coulomb with a breakaway
        force above it, 4 Stribeck (2 to 4 stick-slip in Karnopp's form, below).

    Returns
    -------
    (x_ddot, theta_ddot) : tuple

    Notes
    -----
    The dry-friction models 2 to 4 share one stick-slip form (Karnopp's): with ``c = mu
    (M+m) g`` and the Coulomb level ``c (1 + asym)`` while the cart moves in ``+x`` and
    ``c (1 - asym)`` while it moves in ``-x``,

    * moving (``|x_dot| > v_stick``): the friction opposes the velocity with the kinetic
      level: the Coulomb level (2, 3), or for Stribeck (4) ``level (1 + (r_s - 1)
      exp(-|x_dot| / v_s))``, which decays from the breakaway force at rest to the Coulomb
      level with the Stribeck velocity ``v_s``;
    * sticking (``|x_dot| <= v_stick``): the friction is whatever force keeps ``x'' = 0``,
      up to the breakaway force (``r_s`` times the level in the direction the cart is
      pushed; ``r_s`` is 1 for model 2); a larger push breaks the cart away.

    Stick-slip rather than a smooth ``tanh`` form: a smooth law lets the cart creep under
    any force below the breakaway force, which is the very behaviour stiction is about,
    and its slope ``c / v`` at rest makes the equations stiff for a fixed step. The
    stick-slip form is discontinuous in the velocity; a fixed-step integrator handles it
    honestly as long as the band ``2 v_stick`` is wider than the change of velocity in one
    step (``|x''| dt``), otherwise a cart that should stick chatters through the band at
    that amplitude. The switch of the friction's sign at a reversal then lands on the step
    (or the RK4 stage) where the velocity enters the band, not at the exact instant of
    ``x_dot = 0``: an error of up to ``2 c`` over one stage, which matters to a fit of a
    fine encoder's log (see :mod:`analysis.identification.fit`).
    """
    sn = np.sin(theta)
    cs = np.cos(theta)
    ml = m * l
    # The paper's eqs. (28)-(29), generalised with J and b:
    #   A x'' + B th'' + C = 0  (cart),   D x'' + E th'' + F = 0  (rod, divided by m l).
    # The operations follow the paper's order so that its optimisation path is reproduced.
    A = M + m
    B = -ml * cs
    D = -cs
    E = l + J / ml
    F = -g * sn
    h = ml * (theta_dot * theta_dot) * sn   # centripetal term of the cart equation
    c = mu * g * (M + m)                    # dry-friction force magnitude
    if friction == FRICTION_PAPER:
        # eq. (21): no net force while |u| < c, else u -/+ c (a dead zone on u)
        force = np.sign(u) * np.fmax(np.abs(u) - c, 0.0) - b * x_dot
    elif friction >= FRICTION_COULOMB:
        # Karnopp's stick-slip form (see Notes); with asym = 0 the Coulomb model's arithmetic
        # is unchanged (c + 0 sgn = c, 1.0 * c = c)
        free = u - b * x_dot
        hold = h - B * F / E - free          # friction that keeps x'' = 0 (sticking)
        moving = np.abs(x_dot) > v_stick
        sgn = np.sign(x_dot)
        skew = c * asym
        kinetic = c + skew * sgn             # the Coulomb level in the direction of motion
        peak = 1.0 if friction == FRICTION_COULOMB else r_s
        if friction == FRICTION_STRIBECK:
            kinetic = kinetic * (1.0 + (r_s - 1.0) * np.exp(-np.abs(x_dot) / v_s))
        force = (moving * (free - sgn * kinetic)
                 + (1 - moving) * (free + np.fmin(np.fmax(hold, -peak * (c + skew)),
                                                  peak * (c - skew))))
    else:
        force = u - b * x_dot
    C = h - force
    x_ddot = (F * B - C * E) / (A * E - D * B)             # eq. (30); A E - D B > 0
    # eq. (31) divides by B = -m l cos(theta). Near a horizontal rod that is ill-conditioned,
    # so there the rod's own equation gives theta'' (the same quantity). Bs is B where eq.
    # (31) is used and 1 elsewhere, so no branch ever divides by ~0 (also on CasADi symbols).
    use31 = np.abs(cs) > 1e-3
    Bs = B + (1 - use31) * (1.0 - B)
    theta_ddot = use31 * (-(C + A * x_ddot) / Bs) + (1 - use31) * (-(F + D * x_ddot) / E)
    return x_ddot, theta_ddot


def energy(x_dot, theta, theta_dot, M, m, l, J, g):
    """Total mechanical energy (J): kinetic energy of cart and pendulum plus
    ``m g l cos(theta)``."""
    return (0.5 * (M + m) * x_dot * x_dot - m * l * x_dot * theta_dot * np.cos(theta)
            + 0.5 * (J + m * l * l) * theta_dot * theta_dot + m * g * l * np.cos(theta))


def derivative(x, x_dot, theta, theta_dot, u, p, friction):
    """The state derivative ``(x', x'', theta', theta'')`` from :func:`accelerations`.

    Parameters
    ----------
    x, x_dot, theta, theta_dot : float or casadi.SX
        The state (``x`` does not enter the dynamics; it is here for a uniform signature).
    u : float or casadi.SX
        Actuator force (N), before friction.
    p : tuple of 11 floats
        :meth:`plant.PlantParams.kernel_args`.
    friction : int
        Friction model code.

    Returns
    -------
    tuple of 4
    """
    xdd, thdd = accelerations(x_dot, theta, theta_dot, u, p[0], p[1], p[2], p[3], p[4], p[5],
                              p[6], p[7], p[8], p[9], p[10], friction)
    return x_dot, xdd, theta_dot, thdd


def step(x, xd, th, thd, ax, ath, u, p, friction, integrator, dt):
    """Advance one step of length ``dt`` with the force ``u`` held.

    Written once for floats *and* ``casadi.SX`` symbols: :data:`step_kernel` is this very
    function compiled by numba, :func:`casadi_step` traces it. ``integrator`` (an int code of
    :data:`INTEGRATORS`) and ``friction`` select branches before tracing.

    Parameters
    ----------
    x, xd, th, thd : float or casadi.SX
        The state ``[x, x_dot, theta, theta_dot]``.
    ax, ath : float or casadi.SX
        The stored accelerations, which only the ``"paper"`` scheme reads: it moves positions
        and velocities with the *stored* accelerations and then stores the accelerations of
        the *old* state under the new force (REPRODUCTION.md). The other schemes ignore them
        and return the accelerations at the old state for the record.
    u : float or casadi.SX
        Actuator force (N), held over the step.
    p : tuple of 11 floats
        :meth:`plant.PlantParams.kernel_args`.
    friction : int
        Friction model code (:attr:`plant.PlantParams.friction_code`).
    integrator : int
        0 ``"paper"``, 1 ``"euler"``, 2 ``"semi-implicit"``, 3 ``"rk4"``.
    dt : float
        Step length (s).

    Returns
    -------
    tuple of 6
        The new ``(x, x_dot, theta, theta_dot, a_x, a_theta)``.
    """
    if integrator == 0:      # paper
        dt2 = dt * dt
        nx = x + xd * dt + 0.5 * ax * dt2           # eqs. (2)-(3), the paper's operation order
        nxd = xd + ax * dt
        nth = th + thd * dt + 0.5 * ath * dt2
        nthd = thd + ath * dt
        nax, nath = accelerations(xd, th, thd, u, p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                                  p[7], p[8], p[9], p[10], friction)
        return nx, nxd, nth, nthd, nax, nath
    k1 = derivative(x, xd, th, thd, u, p, friction)
    if integrator == 1:      # explicit Euler
        return (x + dt * k1[0], xd + dt * k1[1], th + dt * k1[2], thd + dt * k1[3],
                k1[1], k1[3])
    if integrator == 2:      # semi-implicit (symplectic) Euler: velocities first
        nxd = xd + dt * k1[1]
        nthd = thd + dt * k1[3]
        return x + dt * nxd, nxd, th + dt * nthd, nthd, k1[1], k1[3]
    h2 = 0.5 * dt            # classical RK4, force held over the step
    k2 = derivative(x + h2 * k1[0], xd + h2 * k1[1], th + h2 * k1[2], thd + h2 * k1[3], u, p,
                    friction)
    k3 = derivative(x + h2 * k2[0], xd + h2 * k2[1], th + h2 * k2[2], thd + h2 * k2[3], u, p,
                    friction)
    k4 = derivative(x + dt * k3[0], xd + dt * k3[1], th + dt * k3[2], thd + dt * k3[3], u, p,
                    friction)
    w = dt / 6.0
    return (x + w * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            xd + w * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            th + w * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
            thd + w * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
            k1[1], k1[3])


def _compile(fn, **kernels):
    """``numba.njit`` a copy of the plain function ``fn`` whose globals name the compiled
    ``kernels`` instead of their plain twins (a compiled kernel cannot call plain Python).
    The copy shares ``fn``'s code object, so the source is written once and numba's on-disk
    cache (keyed on this file) stays valid."""
    twin = types.FunctionType(fn.__code__, {**fn.__globals__, **kernels},
                              fn.__name__ + "_kernel", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_kernel"
    twin.__doc__ = fn.__doc__
    return numba.njit(cache=True, nogil=True)(twin)


#: :func:`accelerations`, compiled.
accel_kernel = numba.njit(cache=True, nogil=True)(accelerations)
#: :func:`derivative`, compiled (calls :data:`accel_kernel`).
deriv_kernel = _compile(derivative, accelerations=accel_kernel)
#: :func:`step`, compiled (calls :data:`accel_kernel` and :data:`deriv_kernel`).
step_kernel = _compile(step, accelerations=accel_kernel, derivative=deriv_kernel)


def casadi_dynamics(params, name: str = "cartpole"):
    """``casadi.Function`` ``(s[4], u[1]) -> ds/dt[4]`` built from :func:`accelerations`.

    See Also
    --------
    casadi_step : one integrator step on the same symbols
    linearize : its Jacobians at an equilibrium
    """
    import warnings

    import casadi as ca

    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u", 1)
    with warnings.catch_warnings():   # casadi notes that numpy ufuncs dispatch to it; intended
        warnings.simplefilter("ignore", FutureWarning)
        xdd, thdd = accelerations(s[1], s[2], s[3], u, *params.kernel_args(),
                                  params.friction_code)
    return ca.Function(name, [s, u], [ca.vertcat(s[1], xdd, s[3], thdd)], ["s", "u"], ["ds"])


def casadi_step(params, integrator="rk4", dt=1e-3, name: str = "cartpole_step"):
    """``casadi.Function`` ``(s, u) -> s_next``: one integrator step traced from :func:`step`.

    The same source as the compiled :data:`step_kernel`, evaluated on ``casadi.SX`` symbols,
    so the symbolic and the compiled step agree to rounding.

    Parameters
    ----------
    params : PlantParams
        Physical parameters (the friction model is traced as given; pass a frictionless copy,
        :func:`plant.linearization.frictionless`, for a smooth model).
    integrator : {"paper", "euler", "semi-implicit", "rk4"}
        The scheme. For ``"euler"``, ``"semi-implicit"`` and ``"rk4"`` the state ``s`` has
        the 4 entries ``[x, x_dot, theta, theta_dot]``. The ``"paper"`` scheme moves the
        state with the accelerations stored at the previous step, so they are carried as
        extra state: ``s`` has 6 entries ``[x, x_dot, theta, theta_dot, a_x, a_theta]``
        (the simulation starts them at 0) and ``s_next`` returns the new stored pair.
    dt : float
        Step length (s), > 0.
    name : str
        Name of the CasADi function.

    Returns
    -------
    casadi.Function
        Inputs ``s`` (4 or 6) and ``u`` (1), output ``s_next`` (same size as ``s``).

    See Also
    --------
    casadi_dynamics : the continuous-time dynamics it integrates
    Simulator : the compiled step of the same scheme
    """
    import warnings

    import casadi as ca

    from plant.validation import check_positive

    if not isinstance(integrator, str) or integrator not in INTEGRATOR_CODES:
        raise ValueError(f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}; "
                         f"got {integrator!r}")
    dt = check_positive("dt", dt)
    code = INTEGRATOR_CODES[integrator]
    n = 6 if integrator == "paper" else 4
    s = ca.SX.sym("s", n)
    u = ca.SX.sym("u", 1)
    ax, ath = (s[4], s[5]) if n == 6 else (0.0, 0.0)
    with warnings.catch_warnings():   # casadi notes that numpy ufuncs dispatch to it; intended
        warnings.simplefilter("ignore", FutureWarning)
        out = step(s[0], s[1], s[2], s[3], ax, ath, u, params.kernel_args(),
                   params.friction_code, code, dt)
    return ca.Function(name, [s, u], [ca.vertcat(*out[:n])], ["s", "u"], ["s_next"])
