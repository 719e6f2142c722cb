"""Linear-quadratic regulator on the linearised cart-pole (continuous or discrete design).

The gain comes from python-control: ``control.lqr`` on the linearisation
(:func:`plant.linearize`) for a continuous design, or ``control.dlqr`` on its zero-order-hold
discretisation for a discrete design with sample time ``dt``. The law is plain state feedback,

    u = u_ref - K (s - s_ref)        (theta deviation wrapped to [-pi, pi))

optionally with integral action on the cart position, ``- k_i z`` with ``z = int (x - x_ref)``,
saturated at the plant's force limit. The static part is written once, in
:func:`state_feedback_law` (with the optional dry-friction compensation): :class:`LQR` calls
it and, without integral action, offers it through :meth:`LQR.compiled_law`, so the fused
batch kernel (:func:`analysis.rollout_batch`) and the generic harness run the same
operations and give the same trajectory.
"""
from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
from numba.extending import register_jitable

from plant import discretize, linearize
from plant.mechanisms.lagrangian import Mechanism
from plant.validation import check_bool, check_positive, check_real, check_state, real_array
from plant.model import check_plant
from plant.params import PlantParams

from controllers import pid as _pid
from controllers import friction as _friction
from controllers.base import CompiledLaw, StateFeedbackLoop
from controllers.friction import FrictionCompensation, compensate
from controllers.pid import wrap_angle

INFO_KEYS = ("u_unsat", "integral")

#: Bryson's-rule maxima of the default weights, in units of the plant's own scales
#: (length ``l``, speed ``sqrt(g l)``, rate ``sqrt(g / l)``, force ``(M+m) g``).
DEFAULT_SCALES = {"x": 0.1, "x_dot": 1.0 / 30.0, "theta": 0.1, "theta_dot": 1.0,
                  "u": 0.3, "integral": 0.1}


_NO_MEMORY = (0.0,)

#: Layout of the state-feedback :class:`~controllers.base.CompiledLaw`: ``gains = K`` (4),
#: ``options = (x_ref, x_dot_ref, theta_ref, theta_dot_ref, u_ref, force_limit,
#: friction_force, friction_model, stiction_velocity)`` (friction force 0: no compensation).
LAW_OPTIONS = ("x_ref", "x_dot_ref", "theta_ref", "theta_dot_ref", "u_ref", "force_limit",
               "friction_force", "friction_model", "stiction_velocity")
# the positions of LAW_OPTIONS, as the law reads them (numba folds them into constants)
(_X_REF, _X_DOT_REF, _THETA_REF, _THETA_DOT_REF, _U_REF, _FORCE_LIMIT, _FRICTION_FORCE,
 _FRICTION_MODEL, _STICTION_VELOCITY) = range(len(LAW_OPTIONS))


@register_jitable
def state_feedback_law(t, x, x_dot, theta, theta_dot, g, o, mem):
    """``u = u_ref - K (s - s_ref)``, the angle deviation wrapped, the dry friction
    compensated when its ``friction_force`` option is > 0
    (:func:`controllers.friction.compensate`), clipped at ``force_limit`` (``o`` in the
    order of :data:`LAW_OPTIONS`).

    Written once: :class:`LQR` calls it, and the fused batch kernel compiles it (the law is
    static: ``mem`` is returned as it came).
    """
    u = (o[_U_REF] - g[0] * (x - o[_X_REF]) - g[1] * (x_dot - o[_X_DOT_REF])
         - g[2] * wrap_angle(theta - o[_THETA_REF]) - g[3] * (theta_dot - o[_THETA_DOT_REF]))
    if o[_FRICTION_FORCE] > 0.0:
        u = compensate(u, x_dot, o[_FRICTION_FORCE], int(o[_FRICTION_MODEL]),
                       o[_STICTION_VELOCITY])
    return min(max(u, -o[_FORCE_LIMIT]), o[_FORCE_LIMIT]), mem


def state_feedback_compiled_law(K, s_ref, u_ref=0.0, dt=None, force_limit=math.inf,
                                friction=None) -> CompiledLaw:
    """:func:`state_feedback_law` with gain ``K`` as a :class:`~controllers.base.CompiledLaw`.

    Parameters
    ----------
    K : array_like of 4
        State gain.
    s_ref : array_like of 4
        Reference state.
    u_ref : float
        Feed-forward force.
    dt : float or None
        Sample time.
    force_limit : float
        Clip of the output (N).
    friction : FrictionCompensation or None
        Dry friction to invert (``None``: none).
    """
    comp = (0.0, 0.0, 0.0) if friction is None else \
        (friction.force, float(friction.model), friction.stiction_velocity)
    return CompiledLaw(state_feedback_law, np.asarray(K, dtype=float).ravel(),
                       (*(float(v) for v in s_ref), float(u_ref), float(force_limit), *comp),
                       1, dt, (__file__, _pid.__file__, _friction.__file__))



def default_weights(plant) -> tuple[np.ndarray, np.ndarray, float]:
    """The default ``(Q, R, integral_weight)`` of a plant (Bryson's rule on its own scales).

    ``Q = diag(1 / s_i^2)``, ``R = 1 / u_max^2``, ``integral_weight = 1 / z_max^2``, with the
    maxima in units of a length ``L``, a time ``T`` and a force ``F`` of the plant
    (:data:`DEFAULT_SCALES`): an angle ``0.1 rad``, an angular rate ``1 rad / T``, a position
    ``L / 10``, a speed ``L / (30 T)``, the input ``u_max = 0.3 F``, the integral of the
    actuated position ``0.1 L s``.

    * A cart-pole (:class:`plant.CartPole` or its :class:`plant.PlantParams`): ``L = l``,
      ``T = sqrt(l / g)``, ``F = (M+m) g`` (so ``x_max = l / 10``, ``x_dot_max = sqrt(g l)
      / 30``, ``theta_dot_max = sqrt(g / l)``, ``u_max = 0.3 (M+m) g``), in closed form.
    * Any other plant of the plant protocol (a :class:`plant.Mechanism`), derived from its
      model, nothing tuned per mechanism: ``T = 1 / lambda`` with ``lambda`` the fastest
      unstable pole of its linearisation at the target (the time in which a deflection grows
      e-fold; without an unstable pole, the largest pole magnitude); ``L`` the extent of its
      geometry at the target (the largest distance of a :meth:`link_points` point from the
      first, the base), needed only when it has position coordinates; ``F = lambda^2 /
      |b|``, the input whose angular acceleration is ``1 rad / T^2`` (``b``: the input
      column's rows of the angular rates, or of every rate without angles). For the
      cart-pole's linearisation ``lambda^2 / |b| = (M+m) g`` exactly, the cart-pole's ``F``;
      its ``T`` differs (``sqrt(M l / ((M+m) g))`` against ``sqrt(l / g)``), so the derived
      :func:`plant.mechanisms.cart_pole` has weights of the same size, not the same bits.
      The force limit is not a scale: saturation is the controller's clip (and the MPC's
      constraint).

    Parameters
    ----------
    plant : CartPole or PlantParams or Mechanism
        The plant (a :class:`plant.PlantParams` stands for its cart-pole).

    Returns
    -------
    (Q, R, integral_weight) : (ndarray (n, n), ndarray (1, 1), float)
        ``n = plant.n_states``; ``integral_weight`` is NaN for a plant without a position
        coordinate (no integral to weight).

    Raises
    ------
    ValueError
        When a weight is not positive and finite (an extreme ``g``, ``l`` or mass: ``g =
        1e-300`` underflows ``u_max^2`` to 0), or a scale cannot be had (a linearisation
        with only zero poles, an input that moves no angle, a mechanism with positions but no
        geometry); an :class:`LQR` given ``Q``, ``R`` (and ``integral_weight`` with integral
        action) never computes these defaults.

    Notes
    -----
    Scaling by the plant's own length, speed and force lets one default serve every preset.
    The cart's speed is weighted heavily on purpose: from the paper's 45 degree start the
    actuator saturates for a fraction of a second, and a weakly damped cart loop then drags
    the pendulum over. ``u_max`` trades the cart's final offset under the paper's dead zone
    against robustness: the closed loop settles where the command ``|K_x x|`` drops below
    ``mu (M+m) g``, and ``|K_x| = sqrt(q_x / R) = u_max / x_max``, so the offset is
    ``mu (M+m) g x_max / u_max`` (0.1 m for ``PAPER``) while the delay margin is about
    23 ms; with ``u_max = (M+m) g`` the offset would be 3 cm but the delay margin 8 ms.

    Examples
    --------
    >>> from plant.mechanisms import double_cart_pole
    >>> Q, R, qi = default_weights(double_cart_pole())
    >>> Q.shape, round(float(Q[2, 2]), 6)       # an angle: 1 / 0.1^2
    ((6, 6), 100.0)
    """
    if isinstance(plant, PlantParams) or isinstance(getattr(plant, "params", None),
                                                    PlantParams):
        return _cart_pole_weights(plant if isinstance(plant, PlantParams) else plant.params)
    return _protocol_weights(plant)


def _cart_pole_weights(params) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`default_weights` of a cart-pole's parameters, in closed form."""
    l, g = params.l, params.g
    sc = DEFAULT_SCALES
    maxima = np.array([sc["x"] * l, sc["x_dot"] * math.sqrt(g * l), sc["theta"],
                       sc["theta_dot"] * math.sqrt(g / l)])
    u_max = sc["u"] * params.total_mass * g
    with np.errstate(divide="ignore", over="ignore"):
        q = 1.0 / maxima ** 2
    r, qi = _inverse_square(u_max), _integral_weight(l)
    weights = (*q, r, qi)
    if not all(0.0 < w < math.inf for w in weights):
        # e.g. g = 1e-300: u_max ** 2 underflows to 0 and sqrt(g l) leaves the float range
        raise ValueError(f"plant parameters: the default LQR weights are not positive and "
                         f"finite for g={g!r}, l={l!r}, M+m={params.total_mass!r} (Q diag "
                         f"{q.tolist()}, R {r!r}, integral weight {qi!r}); give Q, R and "
                         "integral_weight explicitly")
    return np.diag(q), np.array([[r]]), qi


def plant_scales(plant) -> tuple[float, float, float]:
    """The time ``T`` (s), length ``L`` (m; NaN without position coordinates) and input
    ``F`` scales :func:`default_weights` derives from a plant's model (its notes).

    Parameters
    ----------
    plant : Mechanism or CartPole
        Any plant of the plant protocol (its linearisation :func:`plant.linearize` at its
        target, its geometry :meth:`link_points`).

    Returns
    -------
    (T, L, F) : (float, float, float)
    """
    sys = linearize(plant, s_eq=plant.target)
    a, b = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    poles = np.linalg.eigvals(a)
    lam = float(np.max(poles.real)) if np.max(poles.real) > 0.0 else float(np.max(np.abs(poles)))
    if not (0.0 < lam < math.inf):
        raise ValueError(f"plant: the default weights need a time scale, and the "
                         f"linearisation of {plant.name} at its target has only zero poles "
                         f"({poles.tolist()}); give Q and R explicitly")
    names = plant.angles or plant.coordinates
    rows = [plant.state_index(c) + 1 for c in names]       # each velocity follows its coordinate
    gain = float(np.linalg.norm(b.ravel()[rows]))
    if not (0.0 < gain < math.inf):
        raise ValueError(f"plant: the default weights need an input scale, and the input "
                         f"of {plant.name} moves none of {', '.join(names)} at the target; "
                         "give Q and R explicitly")
    length = math.nan
    if plant.positions:
        try:
            pts = np.asarray(plant.link_points(plant.target), dtype=float)
        except ValueError as exc:
            raise ValueError(f"plant: the default weights take a length scale from the "
                             f"geometry ({exc}); give Q and R explicitly") from None
        length = float(np.max(np.linalg.norm(pts - pts[0], axis=1)))
        if not (0.0 < length < math.inf):
            raise ValueError(f"plant: the geometry of {plant.name} at its target has no "
                             f"extent ({pts.tolist()}) to scale positions by; give Q and R "
                             "explicitly")
    return 1.0 / lam, length, lam ** 2 / gain


def _protocol_weights(plant) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`default_weights` of any plant of the protocol, from :func:`plant_scales`."""
    T, L, F = plant_scales(plant)
    sc = DEFAULT_SCALES
    maxima = np.empty(plant.n_states)
    for c in plant.coordinates:
        i = plant.state_index(c)
        if c in plant.angles:
            maxima[i], maxima[i + 1] = sc["theta"], sc["theta_dot"] / T
        else:
            maxima[i], maxima[i + 1] = sc["x"] * L, sc["x_dot"] * L / T
    with np.errstate(divide="ignore", over="ignore"):
        q = 1.0 / maxima ** 2
    r = _inverse_square(sc["u"] * F)
    qi = _integral_weight(L) if plant.positions else math.nan
    weights = (*q, r) + ((qi,) if plant.positions else ())
    if not all(0.0 < w < math.inf for w in weights):
        raise ValueError(f"plant parameters: the default LQR weights of {plant.name} are not "
                         f"positive and finite (T={T!r} s, L={L!r} m, F={F!r}: Q diag "
                         f"{q.tolist()}, R {r!r}); give Q, R and integral_weight explicitly")
    return np.diag(q), np.array([[r]]), qi


def _integral_weight(length: float) -> float:
    """Bryson's weight of the integral of the position error: ``1 / z_max^2`` with ``z_max``
    the scale ``DEFAULT_SCALES["integral"]`` times the plant's length (m s)."""
    return _inverse_square(DEFAULT_SCALES["integral"] * length)


def _inverse_square(v: float) -> float:
    """``1 / v**2``; 0 when the square overflows, ``inf`` when it underflows to 0."""
    try:
        sq = v ** 2
    except OverflowError:
        return 0.0
    return 1.0 / sq if sq > 0.0 else math.inf


def augment_integral(a, b, dt=None, row=0) -> tuple[np.ndarray, np.ndarray]:
    """The model with the integral of a position (by default the cart's, state 0) as one
    more state ``z``.

    Continuous: ``z' = s[row]``; discrete (sample time ``dt``): ``z_{k+1} = z_k + dt
    s[row]_k``, the rectangle rule :class:`LQR` integrates with. (``s`` is the deviation from
    the reference.)

    Parameters
    ----------
    a : array_like (n, n)
        State matrix (continuous, or the sampled one for a discrete model).
    b : array_like (n, 1)
        Input matrix.
    dt : float or None
        ``None`` for a continuous model, else its sample time (s).
    row : int
        The state whose integral is added (``0``: the cart position ``x``).

    Returns
    -------
    (A, B) : (ndarray (n+1, n+1), ndarray (n+1, 1))
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    h, z_self = (1.0, 0.0) if dt is None else (dt, 1.0)
    a = np.block([[a, np.zeros((n, 1))],
                  [h * np.eye(1, n, row), np.full((1, 1), z_self)]])
    return a, np.vstack([np.asarray(b, dtype=float), np.zeros((1, 1))])


def _check_q(Q, n) -> np.ndarray:
    q = real_array("Q", Q, f"a square ({n}, {n}) matrix of real numbers")
    if q.ndim == 1 and q.shape == (n,):
        q = np.diag(q)
    if q.ndim != 2 or q.shape[0] != q.shape[1]:
        raise ValueError(f"Q must be a square ({n}, {n}) matrix (or {n} diagonal entries), "
                         f"got shape {q.shape}")
    if q.shape != (n, n):
        raise ValueError(f"Q must be ({n}, {n}) for the state [x, x_dot, theta, theta_dot], "
                         f"got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("Q must be finite")
    if not np.allclose(q, q.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(q).max())):
        raise ValueError("Q must be symmetric")
    q = 0.5 * (q + q.T)
    try:
        ev = np.linalg.eigvalsh(q)
    except np.linalg.LinAlgError as exc:       # entries near the float range
        raise ValueError(f"Q must be a positive semi-definite matrix of moderate size ({exc})")\
            from None
    if ev.min() < -1e-12 * max(1.0, np.abs(ev).max()):
        raise ValueError(f"Q must be positive semi-definite, its smallest eigenvalue is "
                         f"{ev.min():.3g}")
    return q


def _check_r(R) -> np.ndarray:
    r = real_array("R", R, "a positive number or a (1, 1) matrix")
    if r.size != 1 or r.ndim > 2:
        raise ValueError(f"R must be a positive number or a (1, 1) matrix (one input), got "
                         f"shape {r.shape}")
    r = r.reshape(1, 1)
    if not np.isfinite(r[0, 0]) or r[0, 0] <= 0.0:
        raise ValueError(f"R must be positive definite (> 0), got {float(r[0, 0])!r}")
    return r


def _check_mechanism_options(plant, integral_action, friction_compensation) -> None:
    """What an LQR on a :class:`plant.Mechanism` cannot take, as one-line errors."""
    if check_bool("integral_action", integral_action) and plant.actuated not in plant.positions:
        raise ValueError(f"integral_action: the integral is of the actuated position, and "
                         f"the input of {plant.name} acts on the angle {plant.actuated!r}")
    if check_bool("friction_compensation", friction_compensation):
        raise ValueError("friction_compensation: a Mechanism has no dry friction to invert")


class LQR:
    """Linear-quadratic regulator, ``u = u_ref - K (s - s_ref) [- k_i z]``, saturated.

    Parameters
    ----------
    plant : CartPole or Mechanism
        The gain is designed on ``plant.linearize`` about ``s_ref`` (frictionless part:
        the paper's dead zone is not in the design model). Only the linear model and the
        force limit are kept, not the plant. A :class:`plant.Mechanism` is held at its
        target by default, with the default weights of its own scales
        (:func:`default_weights`),
        wraps the deviation of each of its angles, integrates its actuated coordinate under
        integral action (when that is a position) and takes no friction compensation (a
        mechanism has no dry friction); its law runs on the generic path only (no compiled
        law; its linear loop for the margins is over all its states).
    Q : array_like (n, n) or (n,) or None
        State weight, symmetric positive semi-definite (a vector is its diagonal; ``n =
        plant.n_states``). Default: :func:`default_weights` (Bryson's rule on the plant's own
        scales).
    R : float or array_like (1, 1) or None
        Input weight, > 0. Default: :func:`default_weights`.
    dt : float or None
        ``None``: continuous design (``control.lqr``), the controller runs every plant step.
        A sample time (s): discrete design (``control.dlqr``) on the zero-order-hold model,
        and the harness calls the controller every ``dt``.
    s_ref : array_like of 4 or None
        Equilibrium to hold, default upright at ``x = 0``; any ``x`` is allowed, ``theta``
        must be a multiple of pi and the velocities zero.
    integral_action : bool
        Add the integral of the cart-position error (a mechanism's actuated position) as one
        more state, so a constant push
        cannot leave the cart away from ``x_ref``. It does not cure the paper's dead zone:
        there it turns the rest point into a hunting limit cycle (a few cm from 30 degrees),
        and from 45 degrees its larger gains make the saturated first swing diverge.
    integral_weight : float or None
        Weight of that integral state in the cost (> 0); default :func:`default_weights`.
    friction_compensation : bool
        Treat the law's output as the wanted *net* force and invert the plant's dry friction
        (:mod:`controllers.friction`: ``u = F + c sign(F)`` for the paper's dead zone), so the
        cart does not stall ``c / |K_x|`` from ``x_ref``. Off by default (the paper's
        behaviour); a no-op for a plant without dry friction. The compiled law includes it.

    Attributes
    ----------
    K : ndarray (1, n)
        State gain, ``u = -K (s - s_ref)``.
    integral_gain : float
        ``k_i`` (0 without integral action).
    S : ndarray
        Riccati solution (5x5 with integral action).
    closed_loop_poles : ndarray
        Eigenvalues of the linear closed loop (``z``-plane for a discrete design).

    See Also
    --------
    LQG : the same gain behind a Kalman filter
    MPC : the constrained counterpart
    FrictionCompensation : cancels the dead zone it meets

    Notes
    -----
    The integral is the rectangle rule over the times passed to ``__call__`` (the sample
    time ``dt`` of a discrete design, whose augmented model is ``z_{k+1} = z_k + dt e_k``);
    it stops integrating while the output saturates and the error would push it further
    (clamping anti-windup). ``last_info`` holds ``u_unsat`` (after friction compensation,
    before saturation) and ``integral``.

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> lqr = LQR(CartPole(PAPER))
    >>> lqr.K.shape, bool(abs(lqr(0.0, [0.0, 0.0, 0.0, 0.0])) == 0.0)
    ((1, 4), True)
    """

    def __init__(self, plant, Q=None, R=None, *, dt=None, s_ref=None, integral_action=False,
                 integral_weight=None, friction_compensation=False):
        self._mechanism = mech = isinstance(plant, Mechanism)
        if mech:
            _check_mechanism_options(plant, integral_action, friction_compensation)
        else:
            check_plant(plant)
        n_s = plant.n_states if mech else 4
        p = plant.params
        self._Q = None if Q is None else _check_q(Q, n_s)
        self._R = None if R is None else _check_r(R)
        self._dt = None if dt is None else check_positive("dt", dt)
        self._integral = check_bool("integral_action", integral_action)
        comp = FrictionCompensation(p) if check_bool("friction_compensation",
                                                     friction_compensation) else None
        self._comp = comp if comp is not None and comp.active else None
        self._qi = (None if integral_weight is None
                    else check_positive("integral_weight", integral_weight))
        if self._Q is None or self._R is None or (self._integral and self._qi is None):
            q_def, r_def, qi_def = default_weights(plant)    # only the defaults that are used
            self._Q = q_def if self._Q is None else self._Q
            self._R = r_def if self._R is None else self._R
            self._qi = qi_def if self._qi is None else self._qi
        if self._qi is None and not mech:       # unused without integral action
            self._qi = _integral_weight(p.l)
        if s_ref is None:
            ref = plant.target if mech else np.zeros(4)
        else:
            ref = check_state("s_ref", s_ref, n_s)
        try:
            sys = linearize(plant, s_eq=ref)
        except ValueError as exc:
            raise ValueError(f"s_ref must be an equilibrium: {exc}") from None
        self._ref = ref
        self._u_ref = 0.0
        self._force_limit = plant.force_limit if mech else p.force_limit
        self._plant_name = plant.name if mech else p.name
        self._angle_rows = (np.array([plant.state_index(a) for a in plant.angles], dtype=int)
                            if mech else None)
        self._sys = sys if self._dt is None else discretize(sys, self._dt)
        a, b = self._sys.A, self._sys.B
        q, n = self._Q, n_s
        self._int_row = plant.state_index(plant.actuated) if mech else 0
        if self._integral:
            n = n_s + 1
            a, b = augment_integral(a, b, self._dt, self._int_row)
            q = np.block([[q, np.zeros((n_s, 1))],
                          [np.zeros((1, n_s)), np.full((1, 1), self._qi)]])
        import control as ct  # lazily: importing python-control is slow, PID users skip it

        try:
            if self._dt is None:
                k, s, e = ct.lqr(a, b, q, self._R)
            else:
                k, s, e = ct.dlqr(a, b, q, self._R)
        except Exception as exc:   # python-control / slycot raise several types
            raise ValueError(f"Q, R: no stabilising LQR solution ({exc})") from exc
        e = np.asarray(e)
        margin = (-e.real if self._dt is None else 1.0 - np.abs(e)) / np.maximum(1.0, np.abs(e))
        if np.any(margin <= 1e-9):
            raise ValueError("Q, R: the LQR closed loop is not asymptotically stable (poles "
                             f"{np.round(e, 6).tolist()}); Q must weight every state whose mode "
                             "is not stable by itself, e.g. the cart position")
        self._design = (np.array(a, dtype=float), np.array(b, dtype=float))
        k = np.asarray(k, dtype=float).reshape(1, n)
        self._K = k[:, :n_s].copy()
        self._ki = float(k[0, n_s]) if self._integral else 0.0
        self._S = np.asarray(s, dtype=float)
        self._E = np.asarray(e)
        for arr in (self._K, self._S, self._Q, self._R, self._E, self._ref, *self._design):
            arr.setflags(write=False)
        self._gains = tuple(float(v) for v in self._K[0])
        if mech:
            self._law_o = self._law_o_free = None
        else:
            self._init_compiled_law()
        self._z = 0.0
        self._t_prev = None
        self._e_prev = 0.0
        self._info = dict.fromkeys(INFO_KEYS, 0.0)
        self._info_view = MappingProxyType(self._info)

    def _init_compiled_law(self):
        self._law_o = state_feedback_compiled_law(self._gains, self._ref, self._u_ref,
                                                  self._dt, self._force_limit,
                                                  self._comp).options
        self._law_o_free = tuple(self._law_o[:5]) + (math.inf, 0.0, 0.0, 0.0)

    def _mechanism_law(self, s) -> float:
        """``u_ref - K (s - s_ref)`` for a mechanism, each angle's deviation wrapped."""
        e = s - self._ref
        for i in self._angle_rows:
            e[i] = wrap_angle(e[i])
        return self._u_ref - float(self._K[0] @ e)

    # -- the Controller interface ----------------------------------------------------------
    def __call__(self, t: float, s) -> float:
        if self._mechanism:
            s = check_state("s", s, self._ref.size)
            u = self._mechanism_law(s)
        else:
            # the static part is the compiled law itself (unclipped here: u_unsat is recorded)
            try:
                if len(s) != 4:
                    raise ValueError
                u = state_feedback_law(t, float(s[0]), float(s[1]), float(s[2]), float(s[3]),
                                       self._gains, self._law_o_free, _NO_MEMORY)[0]
            except (TypeError, ValueError, IndexError, KeyError, OverflowError):
                raise ValueError("s must be a state vector of 4 real numbers, got "
                                 f"{s!r}") from None
            if not math.isfinite(u):        # NaN/inf in, NaN/inf out: say which
                check_state("s", s)
        if self._integral:
            t = check_real("t", t)
            row = self._int_row
            e = float(s[row] - self._ref[row])
            if self._t_prev is not None:
                h = self._dt if self._dt is not None else float(t) - self._t_prev
                z_new = self._z + h * self._e_prev
                u_new = u - self._ki * z_new
                # clamping anti-windup: skip the step that would push deeper into saturation
                deeper = abs(u_new) > self._force_limit and \
                    abs(u_new) > abs(u - self._ki * self._z)
                if not deeper:
                    self._z = z_new
            self._t_prev = float(t)
            self._e_prev = e
            u = u - self._ki * self._z
        if self._comp is not None:
            u = self._comp(u, float(s[1]))
        self._info["u_unsat"] = u
        self._info["integral"] = self._z
        lim = self._force_limit
        return min(max(u, -lim), lim)

    def reset(self) -> None:
        """Clear the integral of the cart-position error."""
        self._z = 0.0
        self._t_prev = None
        self._e_prev = 0.0
        self._info.update(dict.fromkeys(INFO_KEYS, 0.0))

    @property
    def last_info(self):
        """Read-only mapping: ``u_unsat`` (before saturation) and ``integral`` (z)."""
        return self._info_view

    # -- configuration (read-only) ---------------------------------------------------------
    dt = property(lambda self: self._dt, doc="Sample time (s), ``None`` for continuous.")
    K = property(lambda self: self._K, doc="State gain (1, n), ``u = -K (s - s_ref)``.")
    integral_gain = property(lambda self: self._ki, doc="Gain on the position integral.")
    integral_action = property(lambda self: self._integral, doc="Whether z is used.")
    integral_weight = property(lambda self: self._qi, doc="Cost weight of z.")
    friction_compensation = property(lambda self: self._comp is not None,
                                     doc="Whether the plant's dry friction is inverted.")
    Q = property(lambda self: self._Q, doc="State weight (n, n).")
    R = property(lambda self: self._R, doc="Input weight (1, 1).")
    S = property(lambda self: self._S, doc="Riccati solution.")
    closed_loop_poles = property(lambda self: self._E, doc="Eigenvalues of A - B K.")
    s_ref = property(lambda self: self._ref, doc="Equilibrium held (n,).")
    u_ref = property(lambda self: self._u_ref, doc="Force at the equilibrium (0).")
    force_limit = property(lambda self: self._force_limit, doc="Output saturation (N).")
    linearization = property(lambda self: self._sys,
                             doc="The design model (discretised for a discrete design).")

    @property
    def design_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` the gain was computed on: the linearisation (ZOH-discretised for a
        discrete design), augmented with the position integral under integral action."""
        return self._design

    @property
    def gain(self) -> np.ndarray:
        """Full gain row: ``K`` with ``k_i`` appended under integral action (1, 4 or 5)."""
        if not self._integral:
            return self._K
        return np.hstack([self._K, [[self._ki]]])

    # -- optional seams ---------------------------------------------------------------------
    def compiled_law(self) -> CompiledLaw | None:
        """The static law :func:`state_feedback_law` for the fused batch kernel; ``None``
        under integral action (which keeps a time-stamped integral the kernel does not run)."""
        if self._integral or self._mechanism:
            return None
        return state_feedback_compiled_law(self._gains, self._ref, self._u_ref, self._dt,
                                           self._force_limit, self._comp)

    def linear_loop(self, derivative_filter=None) -> StateFeedbackLoop:
        """The state-feedback loop (with the integral gain under integral action).

        Parameters
        ----------
        derivative_filter : None
            Must be ``None``: an LQR has no derivative to filter.
        """
        if derivative_filter is not None:
            raise ValueError("derivative_filter applies to a PID controller only")
        k = self._K
        label = (f"LQR(K={np.array2string(k[0], precision=4, separator=', ')}"
                 f"{'' if self._dt is None else f', dt={self._dt:g}'})")
        return StateFeedbackLoop(np.array(k), np.array(self._ref), self._dt,
                                 self._ki if self._integral else None, label)

    def feedback_args(self) -> dict:
        """Keyword arguments for :func:`analysis.simulate_feedback_batch` reproducing this
        controller (``K``, ``s_ref``, ``u_ref``, ``controller_dt``).

        Raises
        ------
        ValueError
            Under integral action or friction compensation, which
            :func:`analysis.simulate_feedback_batch` (plain linear feedback) does not take;
            :func:`analysis.rollout_batch` runs the compensated law through
            :meth:`compiled_law`.
        """
        if self._mechanism:
            raise ValueError(f"feedback_args: the fused fast path runs the cart-pole; this "
                             f"LQR holds the {self._plant_name} mechanism")
        if self._integral:
            raise ValueError("integral_action: the fused fast path runs static state "
                             "feedback only; use analysis.simulate for this LQR")
        if self._comp is not None:
            raise ValueError("friction_compensation: simulate_feedback_batch runs linear "
                             "state feedback only; use analysis.rollout_batch for this LQR")
        return {"K": np.array(self._K), "s_ref": np.array(self._ref), "u_ref": self._u_ref,
                "controller_dt": self._dt}

    def __repr__(self) -> str:
        kind = "continuous" if self._dt is None else f"dt={self._dt!r}"
        extra = ", integral_action=True" if self._integral else ""
        extra += ", friction_compensation=True" if self._comp is not None else ""
        return f"LQR({self._plant_name}, {kind}, K={np.round(self._K, 4).tolist()}{extra})"
