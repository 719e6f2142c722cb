"""Linearisation of the cart-pole as python-control objects.

The Jacobians are exact: they are taken symbolically (``casadi.jacobian``) on the CasADi model
that :func:`plant.dynamics.casadi_dynamics` builds from the single equations-of-motion function
:func:`plant.dynamics.accelerations`. Nothing is differenced numerically.

Friction
--------
The paper's dead zone (no net force while ``|u| < mu (M+m) g``) and the Coulomb model are not
differentiable at ``u = 0`` / ``x_dot = 0``, which is exactly where the upright equilibrium
sits. The linearisation therefore uses the *frictionless part* of the model: the same
parameters with ``friction="none"`` (:func:`frictionless`), which keeps the viscous term
``-b x_dot``. For the ``PAPER`` preset the linear model thus ignores the 29.4 N dead zone;
controllers designed on it must be checked on the nonlinear plant (the rollout harness does).

Closed forms
------------
About the upright point, with ``a = J + m l^2`` (inertia about the pivot),
``D = (M+m) a - (m l)^2`` and ``c = (M+m) m g l``::

    theta/u = m l s / (D s^3 + b a s^2 - c s - b m g l)
    x/u     = (a s^2 - m g l) / (s (D s^3 + b a s^2 - c s - b m g l))

For ``b = 0`` the factor ``s`` of ``theta/u`` cancels exactly, ``theta/u = m l / (D s^2 - c)``;
with ``J = 0`` as well (the paper's point mass) this is ``1 / (M l s^2 - (M+m) g)``.
:func:`pendulum_tf` and :func:`cart_tf` build the transfer functions from these formulas
(denominators made monic), so no round-off coefficients appear. They equal the Michigan
"Control Tutorials" ``P_pend`` and ``P_cart`` for its parameters: its ``phi`` (deviation from
upright, ``theta_ctms = pi + phi`` measured from hanging down) is this toolkit's ``theta`` (the
ball is at ``x - l sin`` in both), and its input ``u`` is the force on the cart.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from plant.validation import check_bool, check_choice, check_positive, check_real, check_state
from plant.mechanisms.lagrangian import Mechanism
from plant.model import check_plant
from plant.model import CartPole
from plant.params import PlantParams
from plant.sensors import STATE_NAMES

INPUT_NAME = "u"
#: Methods :func:`discretize` can pass to ``control.sample_system`` (``"gbt"`` needs an
#: ``alpha`` it does not take; ``"matched"`` is for transfer functions only).
DISCRETIZE_METHODS = ("zoh", "foh", "impulse", "bilinear", "tustin", "euler", "forward_diff",
                      "backward_diff", "matched")

__all__ = ["linearize", "jacobians", "frictionless", "equilibrium_residual", "is_equilibrium",
           "check_equilibrium", "pendulum_tf", "cart_tf", "tf_coefficients", "discretize",
           "INPUT_NAME", "DISCRETIZE_METHODS"]


def _params_of(plant) -> PlantParams:
    return plant if isinstance(plant, PlantParams) else check_plant(plant, params=True).params


def frictionless(plant) -> CartPole:
    """The plant with the dry-friction model removed (``friction="none"``); viscous ``b`` kept.

    Parameters
    ----------
    plant : CartPole or PlantParams

    Returns
    -------
    CartPole
        The model that :func:`linearize` differentiates: ``plant`` itself if it is a
        frictionless ``CartPole``, else one model per parameter set (cached), so its
        symbolic ``casadi_dynamics`` is built once, not at every call.
    """
    if isinstance(plant, CartPole) and plant.params.friction == "none":
        return plant
    return _frictionless_model(_params_of(plant))


@lru_cache(maxsize=64)
def _frictionless_model(params: PlantParams) -> CartPole:
    return CartPole(params if params.friction == "none" else replace(params, friction="none"))


def _point(s_eq, u_eq):
    s = np.zeros(4) if s_eq is None else check_state("s_eq", s_eq)
    u = check_real("u_eq", u_eq)
    return s, u


def equilibrium_residual(plant, s_eq=None, u_eq=0.0) -> np.ndarray:
    """``ds/dt`` of the frictionless model at ``(s_eq, u_eq)`` (zero at an equilibrium).

    Parameters
    ----------
    plant : CartPole or PlantParams
    s_eq : array_like of 4, optional
        State; default upright ``[0, 0, 0, 0]``.
    u_eq : float
        Force (N).

    Returns
    -------
    ndarray, shape (4,)
    """
    s, u = _point(s_eq, u_eq)
    return np.asarray(frictionless(plant).casadi_dynamics(s, u), dtype=float).ravel()


def is_equilibrium(plant, s_eq=None, u_eq=0.0, *, atol=1e-9) -> bool:
    """Whether ``(s_eq, u_eq)`` is an equilibrium: ``max |ds/dt| <= atol``.

    The cart-pole's equilibria are ``x`` arbitrary, ``x_dot = theta_dot = 0``, ``u = 0`` and
    ``theta`` a multiple of ``pi`` (upright or hanging).

    Parameters
    ----------
    plant : CartPole or PlantParams
    s_eq : array_like of 4, optional
        Default upright.
    u_eq : float
    atol : float
        Absolute tolerance on every component of ``ds/dt`` (> 0).

    Returns
    -------
    bool

    See Also
    --------
    check_equilibrium : the same test, raising on failure
    linearize : the model about an equilibrium
    """
    atol = check_positive("atol", atol)
    return bool(np.max(np.abs(equilibrium_residual(plant, s_eq, u_eq))) <= atol)


def check_equilibrium(plant, s_eq=None, u_eq=0.0, *, atol=1e-9) -> None:
    """Raise ``ValueError`` naming ``s_eq``/``u_eq`` unless the point is an equilibrium.

    Parameters
    ----------
    plant : CartPole or PlantParams
    s_eq : array_like of 4, optional
    u_eq : float
    atol : float

    Raises
    ------
    ValueError
        With the residual ``ds/dt`` in the message.

    See Also
    --------
    is_equilibrium : the same test as a bool
    """
    atol = check_positive("atol", atol)
    res = equilibrium_residual(plant, s_eq, u_eq)
    if np.max(np.abs(res)) > atol:
        raise ValueError("s_eq, u_eq must be an equilibrium (x_dot = theta_dot = 0, theta a "
                         f"multiple of pi, u = 0): ds/dt = {res.tolist()}")


def jacobians(plant, s_eq=None, u_eq=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``A = d(ds/dt)/ds`` (4x4) and ``B = d(ds/dt)/du`` (4x1) at ``(s_eq, u_eq)``.

    Taken with ``casadi.jacobian`` on the symbolic frictionless model (:func:`frictionless`).

    Parameters
    ----------
    plant : CartPole or PlantParams
    s_eq : array_like of 4, optional
        Default upright.
    u_eq : float

    Returns
    -------
    (A, B) : tuple of ndarray
    """
    import casadi as ca

    s0, u0 = _point(s_eq, u_eq)
    f = frictionless(plant).casadi_dynamics
    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u", 1)
    ds = f(s, u)       # a casadi.Function call: no numpy ufuncs, so no FutureWarning to hide
    jac = ca.Function("cartpole_jacobians", [s, u], [ca.jacobian(ds, s), ca.jacobian(ds, u)])
    a, b = jac(s0, u0)
    # "+ 0.0" turns the -0.0 entries CasADi produces for b = 0 into +0.0
    return np.array(a, dtype=float) + 0.0, np.array(b, dtype=float).reshape(4, 1) + 0.0


def _output_rows(outputs, names=STATE_NAMES) -> list[int]:
    if isinstance(outputs, (str, int, np.integer)):
        outputs = [outputs]
    last = len(names) - 1
    try:
        items = list(outputs)
    except TypeError as exc:
        raise ValueError("outputs must be a sequence of state names "
                         f"{', '.join(names)} or indices 0..{last}") from exc
    rows = []
    for item in items:
        if isinstance(item, str) and item in names:
            rows.append(names.index(item))
        elif isinstance(item, (int, np.integer)) and not isinstance(item, bool) \
                and 0 <= item <= last:
            rows.append(int(item))
        else:
            raise ValueError(f"outputs must name states among {', '.join(names)} "
                             f"(or indices 0..{last}); got {item!r}")
    if not rows:
        raise ValueError("outputs must name at least one state")
    return rows


def linearize(plant, s_eq=None, u_eq=0.0, outputs=None, *, check=True):
    """The linearised plant ``d(ds)/dt = A ds + B du``, ``y = C ds`` as a ``control.StateSpace``.

    Parameters
    ----------
    plant : CartPole or PlantParams or Mechanism
        A :class:`plant.Mechanism` is linearised on its own derivation
        (:meth:`~plant.Mechanism.jacobians`), about its target by default, with its state
        and input names.
    s_eq : array_like of 4, optional
        Operating point; default upright ``[0, 0, 0, 0]``.
    u_eq : float
        Force at the operating point (N).
    outputs : sequence of str or int or None
        Measured states (names ``x``, ``x_dot``, ``theta``, ``theta_dot`` or indices); default
        (``None``) all of them (``C = I``).
    check : bool
        Require ``(s_eq, u_eq)`` to be an equilibrium (:func:`check_equilibrium`); a
        linearisation elsewhere drops the drift term ``f(s_eq, u_eq)``.

    Returns
    -------
    control.StateSpace
        States ``x, x_dot, theta, theta_dot`` (deviations from ``s_eq``), input ``u``,
        outputs as chosen. The dry friction is left out (module notes); viscous ``b`` is in.

    See Also
    --------
    discretize : its zero-order-hold discretisation
    pendulum_tf : the angle's transfer function
    is_equilibrium : whether a state is an equilibrium

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> sys = linearize(CartPole(PAPER), outputs=["theta"])
    >>> [round(float(v), 6) for v in sys.A[3]]   # theta'' row: (M+m) g / (M l) on theta
    [0.0, 0.0, 19.6, 0.0]
    """
    import control as ct

    if isinstance(plant, Mechanism):
        return _linearize_mechanism(plant, s_eq, u_eq, outputs, check)
    p = _params_of(plant)
    rows = _output_rows(STATE_NAMES if outputs is None else outputs)
    s0, u0 = _point(s_eq, u_eq)
    if check_bool("check", check):
        check_equilibrium(p, s0, u0)
    a, b = jacobians(p, s0, u0)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f"s_eq, u_eq: the Jacobians overflow at s_eq={s0.tolist()}, "
                         f"u_eq={u0!r}")
    c = np.eye(4)[rows]
    d = np.zeros((len(rows), 1))
    return ct.ss(a, b, c, d, states=list(STATE_NAMES), inputs=[INPUT_NAME],
                 outputs=[STATE_NAMES[i] for i in rows], name=f"{p.name}_lin")


def _linearize_mechanism(mech, s_eq, u_eq, outputs, check):
    import control as ct

    names = mech.state_names
    rows = _output_rows(names if outputs is None else outputs, names)
    s0 = mech.target if s_eq is None else check_state("s_eq", s_eq, mech.n_states)
    u0 = check_real("u_eq", u_eq)
    if check_bool("check", check):
        res = mech.derivative(s0, u0)
        if np.max(np.abs(res)) > 1e-9:
            raise ValueError(f"s_eq, u_eq must be an equilibrium of {mech.name}: ds/dt = "
                             f"{res.tolist()}")
    a, b = mech.jacobians(s0, u0)
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f"s_eq, u_eq: the Jacobians overflow at s_eq={s0.tolist()}, "
                         f"u_eq={u0!r}")
    return ct.ss(a, b, np.eye(mech.n_states)[rows], np.zeros((len(rows), 1)),
                 states=list(names), inputs=[mech.input_name],
                 outputs=[names[i] for i in rows], name=f"{mech.name}_lin")


def tf_coefficients(plant) -> dict:
    """Closed-form numerator and denominator coefficients (highest power first, monic
    denominators) of ``theta/u`` and ``x/u`` about the upright point.

    Parameters
    ----------
    plant : CartPole or PlantParams

    Returns
    -------
    dict
        ``{"theta": (num, den), "x": (num, den)}`` as lists of floats; see the module notes
        for the formulas (the exact cancellation of ``s`` in ``theta/u`` when ``b = 0``).

    See Also
    --------
    pendulum_tf : the same model as a transfer function
    """
    p = _params_of(plant)
    ml = p.m * p.l
    a = p.pivot_inertia
    big_d = p.total_mass * a - ml * ml
    c = p.total_mass * ml * p.g
    if p.b == 0.0:
        th = ([ml / big_d], [1.0, 0.0, -c / big_d])
        x = ([a / big_d, 0.0, -ml * p.g / big_d], [1.0, 0.0, -c / big_d, 0.0, 0.0])
    else:
        den3 = [1.0, p.b * a / big_d, -c / big_d, -p.b * ml * p.g / big_d]
        th = ([ml / big_d, 0.0], den3)
        x = ([a / big_d, 0.0, -ml * p.g / big_d], den3 + [0.0])
    return {"theta": th, "x": x}


def pendulum_tf(plant):
    """``theta/u`` about the upright point as a ``control.TransferFunction`` (closed form).

    Parameters
    ----------
    plant : CartPole or PlantParams

    Returns
    -------
    control.TransferFunction
        ``m l s / (D s^3 + b a s^2 - c s - b m g l)`` made monic, or its exact reduction
        ``m l / (D s^2 - c)`` for ``b = 0`` (module notes).

    See Also
    --------
    cart_tf : the cart position's transfer function
    tf_coefficients : its polynomial coefficients
    linearize : the state-space model
    """
    import control as ct

    num, den = tf_coefficients(plant)["theta"]
    return ct.tf(num, den, inputs=INPUT_NAME, outputs="theta",
                 name=f"{_params_of(plant).name}_theta")


def cart_tf(plant):
    """``x/u`` about the upright point as a ``control.TransferFunction`` (closed form).

    Parameters
    ----------
    plant : CartPole or PlantParams

    Returns
    -------
    control.TransferFunction
        ``(a s^2 - m g l) / (s (D s^3 + b a s^2 - c s - b m g l))``, denominator monic.

    See Also
    --------
    pendulum_tf : the angle's transfer function
    linearize : the state-space model
    """
    import control as ct

    num, den = tf_coefficients(plant)["x"]
    return ct.tf(num, den, inputs=INPUT_NAME, outputs="x",
                 name=f"{_params_of(plant).name}_x")


def discretize(sys, dt, method="zoh"):
    """Sample a continuous-time linear model (zero-order hold by default).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous-time model, e.g. from :func:`linearize`.
    dt : float
        Sample time (s), > 0.
    method : str
        One of :data:`DISCRETIZE_METHODS` (``control.sample_system``'s methods that need
        no extra parameter; ``"matched"`` for a transfer function only).

    Returns
    -------
    control.StateSpace or control.TransferFunction
        Discrete-time model with ``dt`` set and the signal names kept. For ``"zoh"``,
        ``Ad = expm(A dt)`` and ``Bd = int_0^dt expm(A t) dt B``.

    See Also
    --------
    linearize : the continuous-time model
    """
    import control as ct

    if not isinstance(sys, (ct.StateSpace, ct.TransferFunction)):
        raise TypeError(f"sys must be a control.StateSpace or TransferFunction, got "
                        f"{type(sys).__name__}")
    if not sys.isctime(strict=True):
        raise ValueError("sys must be a continuous-time system (dt = 0)")
    dt = check_positive("dt", dt)
    check_choice("method", method, DISCRETIZE_METHODS if isinstance(sys, ct.TransferFunction)
                 else DISCRETIZE_METHODS[:-1])
    import warnings

    with warnings.catch_warnings():     # an overflow is reported below, naming dt
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            out = ct.sample_system(sys, dt, method=method, name=f"{sys.name}_d")
        except (ValueError, np.linalg.LinAlgError, ZeroDivisionError, OverflowError) as exc:
            raise ValueError(f"dt={dt!r} cannot sample this model ({exc})") from None
    if isinstance(out, ct.TransferFunction):
        parts = [np.asarray(c, dtype=float) for row in (*out.num, *out.den) for c in row]
    else:
        parts = [np.asarray(out.A), np.asarray(out.B), np.asarray(out.C), np.asarray(out.D)]
    if not all(np.all(np.isfinite(a)) for a in parts):
        raise ValueError(f"dt={dt!r} is too long for this model: the sampled model overflows "
                         "(exp(A dt) of an unstable plant)")
    return out
