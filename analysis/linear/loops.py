"""The linear loop of a controller on the linearised plant, broken at the plant input.

A controller offers its linear loop through the optional ``linear_loop`` seam
(:class:`controllers.base.OutputFeedbackLoop` or :class:`controllers.base.StateFeedbackLoop`);
:func:`build_loop` turns it into the polynomials ``L = num / den`` the margin analysis reads.
For the paper's PID on the angle (error = theta, ``u = C(s) theta``) ``L = -C P`` with
``P = theta/u``; for a state feedback ``u = -K s``, ``L = K (sI - A)^{-1} B``; for a dynamic
output feedback on several measured states (LQG: ``u = C(z) y``, ``y = (x, theta)``),
``L = -C P`` with ``P`` the plant from ``u`` to ``y``, a SISO loop.

Any plant of the plant protocol serves: a :class:`plant.Mechanism` is linearised about the
loop's ``s_ref`` by :func:`plant.linearize` (its own Jacobians), and its state feedback
``u = -K s`` over all its states gives ``L = K (sI - A)^{-1} B`` as for the cart-pole. The
closed forms of a measured state's transfer function (:func:`output_tf`) are the
cart-pole's: on a mechanism a dynamic output feedback is analysed on the full linearised
state (no plant mode is left out of its loop), and a transfer-function controller on one
state (the PID) is refused with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.validation import check_positive
from plant.model import check_plant

from analysis.linear.polynomials import cancel_s, split_s, structural_poles, trim

#: Distance from ``z = 1`` (``s = 0``) within which a dynamic controller's pole is its
#: integrator, an exact factor of the loop's denominator.
_BOUNDARY_TOL = 1e-9

__all__ = ["Loop", "build_loop", "linear_loop_of", "loop_transfer_function",
           "pid_transfer_function", "SampledPID",
           "closed_loop_system"]


def output_tf(params, index):
    """Minimal ``y/u`` for state ``index`` from the closed forms; returns (num, den, hidden)."""
    from plant import tf_coefficients

    tfc = tf_coefficients(params)
    base = "x" if index in (0, 1) else "theta"
    num, den = (np.array(v, dtype=float) for v in tfc[base])
    if index in (1, 3):
        num = np.append(num, 0.0)                      # times s
    num, den, _ = cancel_s(num, den)
    hidden = 4 - (den.size - 1)                        # plant modes outside this output's TF
    return num, den, hidden


def pid_transfer_function(pid, derivative_filter=None):
    """``C(s)`` of a PID, ``u = C(s) e`` with ``e`` the measured state (theta).

    Parameters
    ----------
    pid : controller offering an output-feedback linear loop (e.g. controllers.PID)
    derivative_filter : float or None
        Filter coefficient N (rad/s) of ``Kd N s / (s + N)``; ``None`` uses the PID's own
        ``derivative_filter`` (``None`` there = the ideal, improper ``Kd s``).

    Returns
    -------
    control.TransferFunction
        Built from the exact polynomial coefficients (no integrator when ``Ki = 0``).
    """
    import control as ct

    from controllers.base import OffersLinearLoop, OutputFeedbackLoop

    loop = pid.linear_loop(derivative_filter) if isinstance(pid, OffersLinearLoop) else None
    if not isinstance(loop, OutputFeedbackLoop):
        raise TypeError("pid must offer an output-feedback linear loop (linear_loop(), e.g. "
                        f"a controllers.PID), got {type(pid).__name__}")
    return ct.tf(loop.num, loop.den, inputs="e", outputs="u", name="pid")


def linear_loop_of(controller, derivative_filter=None):
    """The loop a controller offers (``controller.linear_loop``), or that of a SISO
    continuous ``control.TransferFunction`` read as ``u = C(s) theta``.

    Parameters
    ----------
    controller : Controller offering ``linear_loop``, or control.TransferFunction
    derivative_filter : float or None
        Passed to the controller's ``linear_loop``.

    Returns
    -------
    controllers.base.OutputFeedbackLoop or controllers.base.StateFeedbackLoop
    """
    import control as ct

    from controllers.base import OutputFeedbackLoop

    if isinstance(controller, ct.TransferFunction):
        if derivative_filter is not None:
            raise ValueError("derivative_filter applies to a PID controller only")
        if not controller.issiso():
            raise ValueError("controller: a transfer-function controller must be SISO "
                             "(theta -> u)")
        if not controller.isctime(strict=True):
            raise ValueError("controller: a transfer-function controller must be "
                             "continuous-time")
        return OutputFeedbackLoop(trim(np.array(controller.num[0][0], dtype=float)),
                                  trim(np.array(controller.den[0][0], dtype=float)), 2,
                                  f"C(s) = {controller.name} on theta")
    offer = getattr(controller, "linear_loop", None)
    if not callable(offer):
        raise ValueError("controller must offer a linear loop (linear_loop(), e.g. a "
                         "controllers.PID or controllers.LQR) or be a SISO "
                         f"control.TransferFunction (u = C(s) theta); got "
                         f"{type(controller).__name__}")
    if derivative_filter is not None:
        derivative_filter = check_positive("derivative_filter", derivative_filter)
    return offer(derivative_filter)


@dataclass(frozen=True, eq=False)
class Loop:
    """A loop ``L = num / den`` broken at the plant input, as the margin analysis reads it.

    ``dt`` is 0 in continuous time; ``hidden`` counts plant modes outside the loop; the
    closed-loop characteristic polynomial is ``den + num`` (nothing cancelled).
    """

    num: np.ndarray            # unreduced L = num/den (closed loop: den + num)
    den: np.ndarray
    dt: float                  # 0 continuous
    label: str
    kind: str                  # "output" (u = C(s) y), "state" (u = -K s) or "dynamic"
    hidden: int
    cl_poles: np.ndarray
    n_boundary: int            # exact factors s (continuous) or z - 1 (discrete) of den
    den_rest: np.ndarray       # den without them
    # a discrete loop also in the delta operator d = (z - 1) / dt, well conditioned however
    # fast the sampling (the z-polynomials of poles clustered at z = 1 lose their digits):
    # den = d^n_boundary delta_den_rest, closed loop delta_cl
    delta_den_rest: np.ndarray | None = None
    delta_cl: np.ndarray | None = None


def _is_cart_pole(plant) -> bool:
    from plant import CartPole

    return isinstance(plant, CartPole)


def _cart_pole_output(plant, what: str) -> None:
    """Refuse a loop whose plant transfer function comes from the cart-pole's closed forms
    on another plant, saying so in one line."""
    if not _is_cart_pole(plant):
        raise ValueError(f"controller: {what} is analysed on the cart-pole's closed-form "
                         f"transfer functions; on the {plant.name} mechanism analyse a state "
                         "feedback (LQR) or an observer-based controller")


def _check_loop_size(plant, loop) -> None:
    """The loop's gain and reference have one entry per plant state."""
    from controllers.base import OutputFeedbackLoop

    if isinstance(loop, OutputFeedbackLoop):
        return
    n = plant.n_states
    ref = np.asarray(loop.s_ref, dtype=float).ravel()
    k = None if not hasattr(loop, "K") else np.asarray(loop.K, dtype=float).ravel()
    if ref.size != n or (k is not None and k.size != n):
        raise ValueError(f"controller: its loop is for a plant of {ref.size} states, the plant "
                         f"{plant.name!r} has {n} ({', '.join(plant.state_names)}); design "
                         "the controller on this plant")


def build_loop(plant, controller, derivative_filter) -> Loop:
    """The :class:`Loop` of ``controller`` on the linearised ``plant``.

    Parameters
    ----------
    plant : CartPole or Mechanism
    controller : Controller offering ``linear_loop``, or control.TransferFunction
    derivative_filter : float or None
        PID only: filter N (rad/s) overriding the PID's own.
    """
    from controllers.base import DynamicOutputFeedbackLoop, OutputFeedbackLoop
    from controllers.lqr import augment_integral
    from plant import discretize, linearize

    check_plant(plant, mechanism=True)
    loop = linear_loop_of(controller, derivative_filter)
    _check_loop_size(plant, loop)
    if isinstance(loop, DynamicOutputFeedbackLoop):
        return _dynamic_loop(plant, loop)
    if isinstance(loop, OutputFeedbackLoop):       # u = C(s) y: L = -C P
        _cart_pole_output(plant, "a transfer-function controller on one state")
        n_p, d_p, hidden = output_tf(plant.params, loop.measured_index)
        n_c, d_c = trim(loop.num), trim(loop.den)
        with np.errstate(over="ignore", invalid="ignore"):
            num = -np.polymul(n_c, n_p)
            den = np.polymul(d_c, d_p)
            cl_poly = np.polyadd(den, num)
        if not (np.all(np.isfinite(cl_poly)) and np.all(np.isfinite(num))):
            raise ValueError("derivative_filter / controller gains: the loop's polynomial "
                             "coefficients overflow the float range; use gains and a filter "
                             "N of moderate size")
        cl = np.roots(np.polyadd(den, num))
        return Loop(trim(num), trim(den), 0.0, loop.label, "output", hidden, cl,
                    *split_s(trim(den)))
    # state feedback u = -K (s - s_ref) [- k_i z]: L = K (sI - A)^-1 B
    sys_c = linearize(plant, s_eq=loop.s_ref)
    dt = loop.dt
    sys = sys_c if dt is None else discretize(sys_c, dt)
    a, b = np.array(sys.A), np.array(sys.B)
    a_c = np.array(sys_c.A)
    k = np.array(loop.K, dtype=float).reshape(1, -1)
    if loop.integral_gain is not None:
        a, b = augment_integral(a, b, dt)
        a_c = augment_integral(a_c, sys_c.B)[0]
        k = np.hstack([k, [[loop.integral_gain]]])
    acl = a - b @ k
    # open-loop poles from the continuous structure: the cart's (and the integral's)
    # poles are exactly s = 0 / z = 1, not the ~sqrt(eps)-perturbed double eigenvalue
    # an eigensolver finds for a Jordan block
    n_b, rest = structural_poles(a_c, dt)
    rest_d = None if dt is None else np.expm1(structural_poles(a_c, None)[1] * dt) / dt
    # 1 + K (sI - A)^-1 B = det(sI - A + B K) / det(sI - A)
    num, den, den_rest, delta = _structural_polynomials(acl, rest, n_b, dt, rest_d)
    return Loop(trim(num), trim(den), 0.0 if dt is None else float(dt), loop.label, "state",
                0, np.linalg.eigvals(acl), n_b, den_rest, **delta)


def _structural_polynomials(acl, rest, n_b, dt, rest_d):
    """``(num, den, den_rest, delta)`` of a loop whose closed loop is ``acl``: the open-loop
    denominator from its poles ``rest`` times ``n_b`` exact factors ``s`` / ``z - 1`` (the
    cart's and the integral's, kept structural rather than the ~sqrt(eps)-perturbed roots an
    eigensolver finds for a Jordan block), the numerator ``det(. - Acl) - den`` (its leading
    term cancels exactly), and for a discrete loop (``dt``) the delta-operator polynomials
    of ``rest_d`` (the poles other than the structural ones, as ``(z - 1) / dt``) and of the
    closed loop."""
    den_rest = trim(np.real(np.poly(rest))) if rest.size else np.ones(1)
    den = den_rest
    for _ in range(n_b):
        den = np.polymul(den, [1.0, 0.0] if dt is None else [1.0, -1.0])
    num = np.real(np.poly(acl)) - den
    delta = {}
    if dt is not None:
        delta = {"delta_den_rest": trim(np.real(np.poly(rest_d))) if rest_d.size
                 else np.ones(1),
                 "delta_cl": trim(np.real(np.poly((acl - np.eye(acl.shape[0])) / dt)))}
    return num, den, den_rest, delta


def _same_time_base(controller_dt, dt) -> bool:
    """Whether a python-control time base ``controller_dt`` is the loop's ``dt`` (``None``:
    continuous, else the sample time, equal to 1e-12 relative). An unspecified time base
    (``None`` or ``True``) is none of them."""
    if controller_dt is None or isinstance(controller_dt, bool):
        return False
    if dt is None:
        return controller_dt == 0
    return controller_dt > 0 and math.isclose(float(controller_dt), dt, rel_tol=1e-12)


def _dynamic_loop(plant, loop) -> Loop:
    """The :class:`Loop` of a dynamic output feedback ``u = C y`` on several measured states:
    ``L = -C P`` with ``P`` the plant from ``u`` to ``y = s[index]`` (continuous, or ZOH at
    the controller's ``dt``). Its denominator is ``det(sI - A) det(sI - Ac)`` (the cart's
    exact factors ``s`` / ``z - 1`` kept structural) and ``den + num`` the closed loop's
    characteristic polynomial, as for a state feedback."""
    import control as ct

    from plant import discretize, linearize

    css = loop.controller
    idx = [int(i) for i in loop.measured_index]
    if not isinstance(css, ct.StateSpace) or css.noutputs != 1 or css.ninputs != len(idx):
        raise ValueError(f"controller: the dynamic loop's controller must be a "
                         f"control.StateSpace from the {len(idx)} measured outputs to u")
    dt = loop.dt
    if not _same_time_base(css.dt, dt):
        raise ValueError(f"dt: the dynamic loop's controller has dt={css.dt!r}, the loop "
                         f"says {dt!r} (a controller's time base must be stated: 0 for a "
                         f"continuous loop, the sample time for a sampled one)")
    sys_c = linearize(plant, s_eq=loop.s_ref)
    cy = np.eye(plant.n_states)[idx]
    hidden = 0
    if len(idx) == 1 and _is_cart_pole(plant):   # one output: the modes it does not see
        # stay outside (from the cart-pole's closed forms; a mechanism keeps its full state)
        n_p, d_p, hidden = output_tf(plant.params, idx[0])
        if hidden:
            sys_c = ct.tf2ss(ct.tf(n_p, d_p))
            cy = np.array(sys_c.C, dtype=float)
            sys_c = ct.ss(sys_c.A, sys_c.B, np.eye(sys_c.nstates), 0.0)
    sys = sys_c if dt is None else discretize(sys_c, dt)
    a, b = np.array(sys.A), np.array(sys.B)
    ac, bc, cc, dc = (np.atleast_2d(np.array(m, dtype=float)) for m in
                      (css.A, css.B, css.C, css.D))
    nc = css.nstates
    # plant input u; u = Cc xc + Dc y, xc' = Ac xc + Bc y, y = Cy s
    acl = np.hstack([a + b @ dc @ cy, b @ cc]) if nc else a + b @ dc @ cy
    if nc:
        acl = np.vstack([acl, np.hstack([bc @ cy, ac])])
    n_b, rest = structural_poles(np.array(sys_c.A), dt)
    poles_c = np.linalg.eigvals(ac) if nc else np.zeros(0)
    # the controller's integrators (a pole at z = 1, or s = 0) are exact factors too: a root
    # found a hair outside the boundary would count as an unstable open-loop pole
    at_boundary = np.abs(poles_c - (0.0 if dt is None else 1.0)) <= _BOUNDARY_TOL
    n_b += int(np.sum(at_boundary))
    poles_c = poles_c[~at_boundary]
    allrest = np.concatenate([rest, poles_c])
    rest_d = None
    if dt is not None:
        lam = structural_poles(np.array(sys_c.A), None)[1]
        rest_d = np.concatenate([np.expm1(lam * dt) / dt, (poles_c - 1.0) / dt])
    num, den, den_rest, delta = _structural_polynomials(acl, allrest, n_b, dt, rest_d)
    return Loop(trim(num), trim(den), 0.0 if dt is None else float(dt), loop.label,
                "dynamic", hidden, np.linalg.eigvals(acl), n_b, den_rest, **delta)


class SampledPID:
    """A PID read as the sampled law it runs, for :func:`analysis.linear.stability.margins`.

    :class:`controllers.PID` offers its continuous ``C(s)``; this wrapper offers the
    difference equation of :func:`controllers.pid.pid_law` at the PID's own ``dt``,
    ``C(z) = Kp + Ki dt z / (z - 1) + Kd D(z)``, ``D(z) = (z - 1) / (dt z)`` (or, with the
    derivative filter N, ``N (z - 1) / ((1 + N dt) z - 1)``), as a
    :class:`controllers.base.DynamicOutputFeedbackLoop` on the zero-order-hold plant. The
    plant modes its measured state does not see (the cart's, for theta) stay outside the
    loop, as in the continuous analysis. Saturation, anti-windup and friction compensation
    are not linear and not in the loop.

    Parameters
    ----------
    pid : controllers.PID
    """

    def __init__(self, pid):
        from controllers.pid import PID

        if not isinstance(pid, PID):
            raise TypeError(f"pid must be a controllers.PID, got {type(pid).__name__}")
        self.pid = pid
        self.dt = pid.dt

    def linear_loop(self, derivative_filter=None):
        """The sampled loop (``derivative_filter`` overrides the PID's filter N, rad/s).

        Parameters
        ----------
        derivative_filter : float or None
        """
        import control as ct

        from controllers.base import DynamicOutputFeedbackLoop

        pid, dt = self.pid, float(self.pid.dt)
        kp, ki, kd = pid.gains
        n_f = pid.derivative_filter if derivative_filter is None else \
            check_positive("derivative_filter", derivative_filter)
        c = ct.tf([kp], [1.0], dt)
        if ki:
            c = c + ct.tf([ki * dt, 0.0], [1.0, -1.0], dt)
        if kd:
            d = (ct.tf([1.0, -1.0], [dt, 0.0], dt) if n_f is None else
                 ct.tf([n_f, -n_f], [1.0 + n_f * dt, -1.0], dt))
            c = c + kd * d
        c = ct.minreal(c, verbose=False) if ki and kd else c
        names = ("x", "x_dot", "theta", "theta_dot")
        filt = "" if n_f is None or not kd else f", N={n_f:g}"
        label = (f"PID(kp={kp:g}, ki={ki:g}, kd={kd:g}{filt}, dt={dt:g}) on "
                 f"{names[pid.measured_index]}, sampled")
        return DynamicOutputFeedbackLoop(ct.ss(c), (pid.measured_index,), np.zeros(4), dt,
                                         label)


def loop_transfer_function(plant, controller, derivative_filter=None):
    """The loop transfer function ``L`` broken at the plant input.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Linearised about the upright point (the LQR's ``s_ref``; a mechanism about its
        target), frictionless part.
    controller : controllers.PID, controllers.LQR, controllers.LQG or control.TransferFunction
        A PID gives ``L = -C P`` (``P`` the measured state over ``u``); an LQR gives
        ``L = K (sI - A)^{-1} B`` (``L(z)`` for a discrete design); an LQG ``L(z) = -C P``
        with ``P`` from ``u`` to its measured outputs; a SISO continuous transfer function
        ``C`` is read as ``u = C(s) theta`` (the PID's convention).
    derivative_filter : float or None
        PID only: filter N (rad/s) overriding the PID's own.

    Returns
    -------
    control.TransferFunction
        ``L`` as polynomials, the controller's poles not cancelled against plant zeros.
    """
    import control as ct

    lp = build_loop(plant, controller, derivative_filter)
    kw = {} if lp.dt == 0.0 else {"dt": lp.dt}
    return ct.tf(lp.num, lp.den, inputs="u_in", outputs="u_out", name="L", **kw)


def closed_loop_system(plant, controller, derivative_filter=None):
    """State-space closed loop of the full linearised plant (cart included) and controller.

    Input ``d``: a force disturbance added at the plant input; outputs: the four states and
    the controller's force ``u`` (the plant is driven by ``u + d``; ``d`` is not part of
    ``u``, so the ``u`` row of ``D`` is zero for every controller). The PID is realised in
    state space, which needs a proper controller: an unfiltered PID with ``kd != 0`` raises
    ``ValueError``.

    Parameters
    ----------
    plant : CartPole or Mechanism
        A mechanism takes a continuous state feedback only.
    controller : Controller offering ``linear_loop``
        A transfer function on one state (PID) or a continuous state feedback without
        integral action (LQR).
    derivative_filter : float or None
        PID only: filter N (rad/s) overriding the PID's own.

    Returns
    -------
    control.StateSpace
        Its poles are the loop's closed-loop poles plus the uncontrolled cart modes.
    """
    import control as ct

    from controllers.base import DynamicOutputFeedbackLoop, OutputFeedbackLoop
    from plant import linearize

    check_plant(plant, mechanism=True)
    names = list(plant.state_names)
    n = plant.n_states
    loop = linear_loop_of(controller, derivative_filter)
    _check_loop_size(plant, loop)
    if isinstance(loop, DynamicOutputFeedbackLoop):
        raise ValueError("controller: closed_loop_system takes a PID or a continuous state "
                         "feedback; for an observer-based controller use margins() (its "
                         "closed_loop_poles) or the loop from loop_transfer_function")
    if not isinstance(loop, OutputFeedbackLoop):
        if loop.dt is not None or loop.integral_gain is not None:
            raise ValueError("controller: closed_loop_system takes a continuous state "
                             "feedback without integral action")
        sys = linearize(plant, s_eq=loop.s_ref)
        a, b, k = np.array(sys.A), np.array(sys.B), np.array(loop.K).reshape(1, n)
        return ct.ss(a - b @ k, b, np.vstack([np.eye(n), -k]), np.vstack([np.zeros((n, 1)),
                                                                          [[0.0]]]),
                     states=names, inputs=["d"], outputs=names + ["u"], name="closed_loop")
    _cart_pole_output(plant, "a transfer-function controller on one state")
    if trim(loop.num).size > trim(loop.den).size:
        raise ValueError("derivative_filter: an unfiltered PID (kd != 0) is improper and has "
                         "no state-space realisation; give a derivative_filter N > 0")
    sys = linearize(plant)
    a, b = np.array(sys.A), np.array(sys.B)
    cy = np.eye(4)[[loop.measured_index]]
    c_ss = ct.ss(ct.tf(loop.num, loop.den))
    ac, bc, cc, dc = (np.array(m, dtype=float) for m in (c_ss.A, c_ss.B, c_ss.C, c_ss.D))
    nc = ac.shape[0]
    # plant input u + d; u = Cc xc + Dc y, xc' = Ac xc + Bc y, y = Cy s
    top = np.hstack([a + b @ dc @ cy, b @ cc])
    bottom = np.hstack([bc @ cy, ac])
    acl = np.vstack([top, bottom]) if nc else top
    bcl = np.vstack([b, np.zeros((nc, 1))])
    ccl = np.vstack([np.hstack([np.eye(4), np.zeros((4, nc))]), np.hstack([dc @ cy, cc])])
    dcl = np.zeros((5, 1))
    return ct.ss(acl, bcl, ccl, dcl, states=names + [f"c{i}" for i in range(nc)],
                 inputs=["d"], outputs=names + ["u"], name="closed_loop")


