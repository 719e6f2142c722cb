"""A planar mechanism with one actuated input, from its Lagrangian: :class:`Mechanism`.

The user writes the kinetic energy ``T(q, q_dot)``, the potential ``V(q)``, optionally a
Rayleigh dissipation ``D(q, q_dot)``, with CasADi symbols (``np.sin`` and ``np.cos`` work
too: numpy dispatches them to CasADi), and says which coordinate the input acts on. The
equations of motion are derived once, symbolically, from the Euler-Lagrange equations

    d/dt dL/dq_dot - dL/dq + dD/dq_dot = e_a g u,        L = T - V,

(``e_a`` the actuated coordinate, ``g`` the input's gain), i.e.

    M(q) q_ddot = f(q, q_dot, u),   M = d2L/dq_dot2,
    f = dL/dq - (d2L/dq_dot dq) q_dot - dD/dq_dot + e_a g u,

and ``q_ddot = M^-1 f`` is solved symbolically (``casadi.solve``). From that one derivation
come the CasADi model and step (:attr:`Mechanism.casadi_dynamics`,
:meth:`Mechanism.casadi_step`: linearisation, MPC, EKF) and the compiled step
(:mod:`plant.mechanisms.codegen`: numba code generated from the CasADi step's graph). The
parameters are inputs of the derived functions, so :meth:`Mechanism.with_params` reuses the
derivation and the compiled code.

The state interleaves each coordinate with its velocity: ``(q_0, q_0_dot, q_1, q_1_dot,
...)``, as :attr:`Mechanism.state_names` names them.
"""
from __future__ import annotations

import math
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import numpy as np

from plant.dynamics import INTEGRATORS
from plant.validation import check_choice, check_name, check_positive, check_real, check_state

#: Integrators a mechanism is stepped with (the paper's scheme is the cart-pole's own).
MECHANISM_INTEGRATORS = tuple(i for i in INTEGRATORS if i != "paper")

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _identifier(what: str, value) -> str:
    if not isinstance(value, str) or not _IDENT.match(value):
        raise ValueError(f"{what} must be a Python identifier (letters, digits, _), "
                         f"got {value!r}")
    return value


class MechanismParams(Mapping):
    """The parameters of a mechanism: a frozen, validated mapping of names to finite floats,
    read as ``p["m"]`` or ``p.m``.

    Parameters
    ----------
    values : Mapping[str, float]
        Parameter names (Python identifiers) and their values (finite real numbers).
    """

    __slots__ = ("_values",)

    def __init__(self, values):
        if not isinstance(values, Mapping):
            raise TypeError(f"parameters must be a mapping of names to numbers, got "
                            f"{type(values).__name__}")
        checked = {}
        for k, v in values.items():
            _identifier("parameter names", k)
            checked[k] = check_real(f"parameter {k}", v)
        object.__setattr__(self, "_values", MappingProxyType(checked))

    def __getitem__(self, key):
        return self._values[key]

    def __getattr__(self, key):
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"no parameter {key!r}; parameters are "
                                 f"{', '.join(self._values)}") from None

    def __setattr__(self, key, value):
        raise AttributeError("MechanismParams is frozen; use replace(**changes)")

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __hash__(self):
        return hash(tuple(self._values.items()))

    def __eq__(self, other):
        return isinstance(other, MechanismParams) and tuple(self._values.items()) == \
            tuple(other._values.items())

    def __repr__(self):
        return "MechanismParams(" + ", ".join(f"{k}={v!r}" for k, v in self.items()) + ")"

    def replace(self, **changes) -> "MechanismParams":
        """A copy with some values replaced (validated).

        Parameters
        ----------
        **changes : float
            New values of existing parameters.

        Raises
        ------
        ValueError
            For a name that is not a parameter, or a value that is not a finite number.
        """
        unknown = sorted(set(changes) - set(self._values))
        if unknown:
            raise ValueError(f"unknown parameter {', '.join(map(repr, unknown))}; parameters "
                             f"are {', '.join(self._values)}")
        return MechanismParams({**self._values, **changes})

    def vector(self) -> np.ndarray:
        """The values in their order, as the derived functions' ``p`` input."""
        return np.array(list(self._values.values()), dtype=float)


class _Symbols:
    """Named access to a CasADi vector: ``v.theta`` or ``v["theta"]`` or ``v[1]``."""

    __slots__ = ("_names", "_vector")

    def __init__(self, names, vector):
        object.__setattr__(self, "_names", tuple(names))
        object.__setattr__(self, "_vector", vector)

    def __getitem__(self, key):
        if isinstance(key, str):
            if key not in self._names:
                raise KeyError(f"no symbol {key!r} among {', '.join(self._names)}")
            key = self._names.index(key)
        return self._vector[key]

    def __getattr__(self, key):
        if key not in self._names:
            raise AttributeError(f"no symbol {key!r} among {', '.join(self._names)}")
        return self._vector[self._names.index(key)]

    def __len__(self):
        return len(self._names)


def _trace(what, fn, *args):
    """Call a user's energy function on symbols, as a clear error when it fails."""
    import casadi as ca

    with warnings.catch_warnings():   # casadi notes that numpy ufuncs dispatch to it; intended
        warnings.simplefilter("ignore", FutureWarning)
        try:
            out = fn(*args)
        except Exception as exc:
            raise ValueError(f"{what} failed on symbolic arguments ({type(exc).__name__}: "
                             f"{exc}); write it with arithmetic, np.sin/np.cos or casadi "
                             "functions") from exc

    def flat(v):
        return [e for item in v for e in flat(item)] if isinstance(v, (list, tuple)) \
            else [ca.SX(v)]

    try:
        return ca.vertcat(*flat(out)) if isinstance(out, (list, tuple)) else ca.SX(out)
    except Exception as exc:
        raise ValueError(f"{what} must return a CasADi expression or a number, got "
                         f"{type(out).__name__}") from exc


#: Options of the derived functions: common subexpressions evaluated once (the generated
#: code follows the function's algorithm, so it shares them too).
_CSE = {"cse": True}


def ldl_solve(mass, rhs):
    """``mass^-1 rhs`` for a symmetric positive definite ``mass``, written out symbolically
    as an LDL^T factorisation and two triangular solves (fewer operations than the QR of
    ``casadi.solve``, and no square roots).

    Parameters
    ----------
    mass : casadi.SX
        Symmetric (n, n), positive definite wherever it is evaluated.
    rhs : casadi.SX
        (n, 1).

    Returns
    -------
    casadi.SX
        (n, 1).
    """
    import casadi as ca

    n = mass.shape[0]
    low = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        d[j] = mass[j, j]
        for k in range(j):
            d[j] = d[j] - low[j][k] * low[j][k] * d[k]
        for i in range(j + 1, n):
            v = mass[i, j]
            for k in range(j):
                v = v - low[i][k] * low[j][k] * d[k]
            low[i][j] = v / d[j]
    y = [None] * n
    for i in range(n):
        y[i] = rhs[i]
        for k in range(i):
            y[i] = y[i] - low[i][k] * y[k]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / d[i]
        for k in range(i + 1, n):
            x[i] = x[i] - low[k][i] * x[k]
    return ca.vertcat(*x)


class _Derivation:
    """The symbolic equations of motion of one mechanism structure (parameters symbolic)."""

    def __init__(self, name, coordinates, param_names, kinetic, potential, dissipation,
                 actuated, input_gain, geometry):
        import casadi as ca

        n = len(coordinates)
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        u = ca.SX.sym("u")
        p = ca.SX.sym("p", len(param_names))
        Q = _Symbols(coordinates, q)
        QD = _Symbols(coordinates, qd)
        P = _Symbols(param_names, p)
        T = _trace("kinetic(q, q_dot, p)", kinetic, Q, QD, P)
        V = _trace("potential(q, p)", potential, Q, P)
        for what, e in (("kinetic", T), ("potential", V)):
            if e.shape != (1, 1):
                raise ValueError(f"{what} must return a scalar, got shape {e.shape}")
        L = T - V
        dl_dqd = ca.gradient(L, qd)
        mass = ca.jacobian(dl_dqd, qd)
        force = ca.gradient(L, q) - ca.mtimes(ca.jacobian(dl_dqd, q), qd)
        if dissipation is not None:
            D = _trace("dissipation(q, q_dot, p)", dissipation, Q, QD, P)
            if D.shape != (1, 1):
                raise ValueError(f"dissipation must return a scalar, got shape {D.shape}")
            force = force - ca.gradient(D, qd)
        gain = 1.0 if input_gain is None else _trace("input_gain(p)", input_gain, P)
        e_a = ca.SX.zeros(n, 1)
        e_a[coordinates.index(actuated)] = 1.0
        force = force + e_a * gain * u
        qdd = ldl_solve(mass, force)
        s = ca.SX.sym("s", 2 * n)
        qs, qds = s[0::2], s[1::2]
        ds = ca.SX.zeros(2 * n, 1)
        ds[0::2] = qd
        ds[1::2] = qdd
        sub = lambda e: ca.substitute([e], [q, qd], [qs, qds])[0]     # noqa: E731
        ds_s = ca.densify(sub(ds))
        self.n = n
        self.model = ca.Function(f"{name}_model", [s, u, p], [ds_s], ["s", "u", "p"], ["ds"],
                                 _CSE)
        self.energy = ca.Function(f"{name}_energy", [s, p], [sub(T + V)], ["s", "p"], ["E"])
        self.kinetic = ca.Function(f"{name}_kinetic", [s, p], [sub(T)], ["s", "p"], ["T"])
        self.mass = ca.Function(f"{name}_mass", [q, p], [ca.densify(mass)], ["q", "p"], ["M"])
        self.geometry = None
        if geometry is not None:
            pts = _trace("geometry(q, p)", geometry, Q, P)
            self.geometry = ca.Function(f"{name}_geometry", [q, p], [ca.densify(pts)],
                                        ["q", "p"], ["points"])
        self._steps = {}
        self._compiled = {}

    def step(self, integrator: str):
        """``(s, u, p, dt) -> s_next`` (SX) for one step of ``integrator``, u held."""
        import casadi as ca

        if integrator not in self._steps:
            n2 = 2 * self.n
            s = ca.SX.sym("s", n2)
            u = ca.SX.sym("u")
            p = ca.SX.sym("p", self.model.size1_in(2))
            dt = ca.SX.sym("dt")
            f = lambda x: self.model(x, u, p)        # noqa: E731
            k1 = f(s)
            if integrator == "euler":
                nxt = s + dt * k1
            elif integrator == "semi-implicit":     # velocities first, positions from them
                vel = s[1::2] + dt * k1[1::2]
                nxt = ca.SX.zeros(n2, 1)
                nxt[1::2] = vel
                nxt[0::2] = s[0::2] + dt * vel
            else:                                   # classical RK4
                k2 = f(s + 0.5 * dt * k1)
                k3 = f(s + 0.5 * dt * k2)
                k4 = f(s + dt * k3)
                nxt = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            self._steps[integrator] = ca.Function(f"step_{integrator.replace('-', '_')}",
                                                  [s, u, p, dt], [ca.densify(nxt)],
                                                  ["s", "u", "p", "dt"], ["s_next"], _CSE)
        return self._steps[integrator]

    @cached_property
    def jacobians(self):
        """``(s, u, p) -> (A, B)``, the model's exact Jacobians (``casadi.jacobian``)."""
        import casadi as ca

        s = ca.SX.sym("s", 2 * self.n)
        u = ca.SX.sym("u")
        p = ca.SX.sym("p", self.model.size1_in(2))
        ds = self.model(s, u, p)
        return ca.Function(f"{self.model.name()}_jacobians", [s, u, p],
                           [ca.jacobian(ds, s), ca.jacobian(ds, u)], ["s", "u", "p"],
                           ["A", "B"])

    def compiled(self, name: str, integrator: str):
        """The generated module (:mod:`plant.mechanisms.codegen`) for ``integrator``."""
        if integrator not in self._compiled:
            from plant.mechanisms.codegen import load

            self._compiled[integrator] = load(name, self.model, self.step(integrator))
        return self._compiled[integrator]


def _positive_definite(m) -> bool:
    """Whether the symmetric ``m`` is positive definite, each pivot of its LDL^T
    factorisation above ``1e-12`` of its diagonal entry (a test blind to the scale of each
    coordinate: a heavy cart beside a light rod is fine, a massless rod's row is not)."""
    n = m.shape[0]
    low = np.zeros((n, n))
    d = np.zeros(n)
    for j in range(n):
        d[j] = m[j, j] - np.sum(low[j, :j] ** 2 * d[:j])
        if not (m[j, j] > 0 and d[j] > 1e-12 * m[j, j]):
            return False
        for i in range(j + 1, n):
            low[i, j] = (m[i, j] - np.sum(low[i, :j] * low[j, :j] * d[:j])) / d[j]
    return True


@dataclass(frozen=True)
class Actuation:
    """The mechanism's one input: the coordinate its generalised force (or torque) acts on,
    how much of it one unit of input gives, the input's name and its saturation.

    Parameters
    ----------
    coordinate : str
        The actuated coordinate.
    gain : callable or None
        ``gain(p)``: the generalised force per unit of input (default 1: the input is the
        force or torque itself; e.g. ``kt / Rm`` for a motor's voltage).
    name : str
        The input's name (``"u"`` for a force, ``"tau"`` for a torque, ``"V"``, ...).
    limit : float
        The actuator's saturation (input units), > 0; default unlimited.

    Examples
    --------
    >>> Actuation("theta", name="tau", limit=2.0).limit
    2.0
    """

    coordinate: str
    gain: Callable | None = None
    name: str = "u"
    limit: float = math.inf

    def __post_init__(self):
        if not isinstance(self.coordinate, str):
            raise TypeError(f"coordinate must be a str, got {type(self.coordinate).__name__}")
        if self.gain is not None and not callable(self.gain):
            raise TypeError(f"gain must be a callable or None, got {type(self.gain).__name__}")
        object.__setattr__(self, "name", _identifier("name", self.name))
        object.__setattr__(self, "limit", check_positive("force_limit", self.limit,
                                                         allow_inf=True))


class Mechanism:
    """A planar mechanism with one actuated input, from its Lagrangian (module notes).

    Parameters
    ----------
    name : str
        A label (the library's function name for its mechanisms).
    coordinates : sequence of str
        The generalised coordinates' names (Python identifiers, unique), e.g.
        ``("x", "theta")``.
    kinetic : callable
        ``kinetic(q, q_dot, p)``: the kinetic energy (J). ``q`` and ``q_dot`` give the
        coordinates and velocities by name (``q.theta``, ``q_dot.theta``) or index, ``p``
        the parameters (``p.m``); all are CasADi symbols.
    potential : callable
        ``potential(q, p)``: the potential energy (J).
    parameters : Mapping[str, float] or MechanismParams
        Every parameter the energies read, with its value.
    actuated : str or Actuation
        The coordinate the input's generalised force (or torque) acts on, or an
        :class:`Actuation` that also gives the input's gain, name and saturation (a name
        alone: gain 1, input ``"u"``, unlimited).
    angles : sequence of str
        The coordinates that are angles (rad); the others are positions (m).
    dissipation : callable or None
        ``dissipation(q, q_dot, p)``: Rayleigh's dissipation function (W / 2, e.g.
        ``0.5 * p.b * q_dot.x ** 2`` for viscous friction ``b`` on ``x``); its velocity
        gradient is the friction's generalised force.
    target : Mapping[str, float] or sequence of float or None
        The equilibrium to balance at, as coordinate values (velocities are zero, the input
        is zero): a mapping (coordinates left out are 0) or one value per coordinate.
        Default all zeros. It must be an equilibrium.
    geometry : callable or None
        ``geometry(q, p)``: the points to draw, as a list of ``(horizontal, vertical)``
        pairs (m), joined in order by the links (e.g. the cart, then each link's end).

    Examples
    --------
    >>> import numpy as np
    >>> pend = Mechanism("pendulum", ["theta"],
    ...                  kinetic=lambda q, qd, p: 0.5 * p.m * p.l**2 * qd.theta**2,
    ...                  potential=lambda q, p: p.m * p.g * p.l * np.cos(q.theta),
    ...                  parameters={"m": 1.0, "l": 1.0, "g": 9.81}, actuated="theta",
    ...                  angles=["theta"])
    >>> pend.state_names
    ('theta', 'theta_dot')
    >>> [round(float(v), 6) for v in pend.derivative([0.1, 0.0], 0.0)]
    [0.0, 0.979366]
    """

    def __init__(self, name, coordinates, kinetic, potential, parameters, *, actuated,
                 angles=(), dissipation=None, target=None, geometry=None):
        name = check_name("name", name)
        if isinstance(coordinates, str):
            coordinates = (coordinates,)
        try:
            coords = tuple(coordinates)
        except TypeError:
            raise TypeError("coordinates must be a sequence of names, got "
                            f"{type(coordinates).__name__}") from None
        if not coords:
            raise ValueError("coordinates must name at least one coordinate")
        for c in coords:
            _identifier("coordinates", c)
        if len(set(coords)) != len(coords):
            raise ValueError(f"coordinates must be unique, got {coords}")
        for what, fn in (("kinetic", kinetic), ("potential", potential)):
            if not callable(fn):
                raise TypeError(f"{what} must be a callable, got {type(fn).__name__}")
        if isinstance(actuated, str):
            actuated = Actuation(actuated)
        if not isinstance(actuated, Actuation):
            raise TypeError("actuated must be a coordinate's name or an Actuation, got "
                            f"{type(actuated).__name__}")
        for what, fn in (("dissipation", dissipation), ("geometry", geometry)):
            if fn is not None and not callable(fn):
                raise TypeError(f"{what} must be a callable or None, got {type(fn).__name__}")
        params = parameters if isinstance(parameters, MechanismParams) \
            else MechanismParams(parameters)
        check_choice("actuated", actuated.coordinate, coords)
        angles = (angles,) if isinstance(angles, str) else tuple(angles)
        for a in angles:
            check_choice("angles", a, coords)
        self._name = name
        self._coords = coords
        self._angles = tuple(c for c in coords if c in angles)
        self._actuated = actuated.coordinate
        self._input_name = actuated.name
        self._force_limit = actuated.limit
        self._params = params
        self._target_q = self._check_target(target)
        self._derivation = _Derivation(name, coords, tuple(params), kinetic, potential,
                                       dissipation, actuated.coordinate, actuated.gain,
                                       geometry)
        self._check_model()

    def _check_target(self, target) -> np.ndarray:
        n = len(self._coords)
        if target is None:
            return np.zeros(n)
        if isinstance(target, Mapping):
            unknown = sorted(set(target) - set(self._coords))
            if unknown:
                raise ValueError(f"target names unknown coordinates {unknown}; coordinates "
                                 f"are {', '.join(self._coords)}")
            return np.array([check_real(f"target[{c!r}]", target.get(c, 0.0))
                             for c in self._coords])
        return check_state("target", target, n)

    def _check_model(self) -> None:
        """The mass matrix is positive definite and the target an equilibrium: its residual
        ``ds/dt`` is below ``1e-9`` times the model's own scale there (the largest entry of
        its Jacobian, at least 1), so that a large ``g`` times the rounding of ``sin(pi)``
        is not taken for a force."""
        q = self._target_q
        overflow = ValueError(f"parameters: the model overflows at the target with "
                              f"{self._params!r}")
        with np.errstate(all="ignore"):
            m = np.array(self._derivation.mass(q, self._params.vector()), dtype=float)
            if not np.all(np.isfinite(m)):
                raise overflow
            if not _positive_definite(m):
                raise ValueError(f"kinetic: the mass matrix d2T/dq_dot2 must be positive "
                                 f"definite; at the target it is {m.tolist()} (parameters "
                                 f"{self._params!r})")
            res = self._model_value(self.target, 0.0)
            a, _ = self.jacobians()
            if not (np.all(np.isfinite(res)) and np.all(np.isfinite(a))):
                raise overflow
        if not np.all(np.abs(res) <= 1e-9 * max(1.0, float(np.abs(a).max()))):
            raise ValueError(f"target must be an equilibrium (zero velocities, zero input), "
                             f"but there ds/dt = {res.tolist()}")

    def _model_value(self, s, u) -> np.ndarray:
        return np.array(self._derivation.model(s, u, self._params.vector()),
                        dtype=float).ravel()

    # -- description ---------------------------------------------------------------------
    @property
    def name(self) -> str:
        """The mechanism's label."""
        return self._name

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The generalised coordinates' names."""
        return self._coords

    @property
    def angles(self) -> tuple[str, ...]:
        """The coordinates that are angles (in coordinate order)."""
        return self._angles

    @property
    def positions(self) -> tuple[str, ...]:
        """The coordinates that are positions (not angles)."""
        return tuple(c for c in self._coords if c not in self._angles)

    @property
    def actuated(self) -> str:
        """The coordinate the input acts on."""
        return self._actuated

    @property
    def input_name(self) -> str:
        """The input's name."""
        return self._input_name

    @property
    def force_limit(self) -> float:
        """The actuator's saturation (input units)."""
        return self._force_limit

    @property
    def params(self) -> MechanismParams:
        """The parameter values."""
        return self._params

    @property
    def state_names(self) -> tuple[str, ...]:
        """Each coordinate followed by its velocity (``name_dot``)."""
        return tuple(n for c in self._coords for n in (c, f"{c}_dot"))

    @property
    def n_states(self) -> int:
        """Length of the state vector (twice the coordinates)."""
        return 2 * len(self._coords)

    @property
    def target(self) -> np.ndarray:
        """The equilibrium state to balance at (a copy; velocities zero)."""
        s = np.zeros(self.n_states)
        s[0::2] = self._target_q
        return s

    def state_index(self, name: str) -> int:
        """The index of a state in the state vector.

        Parameters
        ----------
        name : str
            One of :attr:`state_names`.
        """
        return self.state_names.index(check_choice("name", name, self.state_names))

    def with_params(self, **changes) -> "Mechanism":
        """The same mechanism with some parameters replaced (validated); the derivation and
        the compiled code are shared, not redone.

        Parameters
        ----------
        **changes : float
            New parameter values.
        """
        new = object.__new__(Mechanism)
        new.__dict__.update({k: v for k, v in self.__dict__.items()
                             if k.startswith("_") and k != "_casadi_steps"})
        new.__dict__.pop("casadi_dynamics", None)
        new._params = self._params.replace(**changes)
        new._check_model()
        return new

    def __repr__(self) -> str:
        return f"Mechanism({self._name!r}, {self.state_names}, {self._params!r})"

    # -- evaluation ----------------------------------------------------------------------
    def kernels(self, integrator: str = "rk4"):
        """The compiled functions generated from this mechanism's derivation for
        ``integrator`` (:mod:`plant.mechanisms.codegen`): a module with ``derivative(s, u,
        p, out)``, ``step(s, u, p, dt, out)`` (``p`` the parameter values as a tuple) and
        ``rollout(S, U, p, dt)`` (``p`` an array). Compiled on first use, cached on disk.

        Parameters
        ----------
        integrator : {"euler", "semi-implicit", "rk4"}
            The scheme of ``step`` and ``rollout``.
        """
        check_choice("integrator", integrator, MECHANISM_INTEGRATORS)
        return self._derivation.compiled(self._name, integrator)

    def derivative(self, s, u) -> np.ndarray:
        """``ds/dt`` (float64) at state ``s`` under input ``u`` (compiled).

        Parameters
        ----------
        s : array_like
            The state, in the order of :attr:`state_names`.
        u : float
            The input (not saturated here).
        """
        s = check_state("s", s, self.n_states)
        u = check_real("u", u)
        out = np.empty(self.n_states)
        with np.errstate(all="ignore"):
            self.kernels().derivative(s, u, tuple(self._params.vector()), out)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"s, u: the accelerations overflow at s={s.tolist()}, u={u!r}")
        return out

    def energy(self, s) -> float:
        """Total mechanical energy ``T + V`` (J) at state ``s``.

        Parameters
        ----------
        s : array_like
            The state.
        """
        s = check_state("s", s, self.n_states)
        e = float(self._derivation.energy(s, self._params.vector()))
        if not math.isfinite(e):
            raise ValueError(f"s: the energy overflows at s={s.tolist()}")
        return e

    def mass_matrix(self, q) -> np.ndarray:
        """``M(q) = d2T/dq_dot2`` at the coordinates ``q``.

        Parameters
        ----------
        q : array_like
            One value per coordinate.
        """
        q = check_state("q", q, len(self._coords))
        return np.array(self._derivation.mass(q, self._params.vector()), dtype=float)

    def link_points(self, s) -> np.ndarray:
        """The geometry's points ``(k, 2)`` (horizontal, vertical; m) at state ``s``.

        Parameters
        ----------
        s : array_like
            The state.

        Raises
        ------
        ValueError
            When the mechanism was given no geometry.
        """
        s = check_state("s", s, self.n_states)
        if self._derivation.geometry is None:
            raise ValueError(f"the mechanism {self._name!r} has no geometry to draw; pass "
                             "geometry=... to Mechanism")
        pts = np.array(self._derivation.geometry(s[0::2], self._params.vector()), dtype=float)
        return pts.reshape(-1, 2)

    def step(self, s, u, dt, integrator="rk4") -> np.ndarray:
        """One step of length ``dt`` with ``u`` held (compiled).

        Parameters
        ----------
        s : array_like
            The state.
        u : float
            The input (not saturated here).
        dt : float
            Step length (s), > 0.
        integrator : {"euler", "semi-implicit", "rk4"}
            The scheme.
        """
        s = check_state("s", s, self.n_states)
        u = check_real("u", u)
        dt = check_positive("dt", dt)
        check_choice("integrator", integrator, MECHANISM_INTEGRATORS)
        out = np.empty(self.n_states)
        with np.errstate(all="ignore"):
            self.kernels(integrator).step(s, u, tuple(self._params.vector()), dt, out)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"s, u, dt: the step overflows from s={s.tolist()}, u={u!r}, "
                             f"dt={dt!r}")
        return out

    def rollout(self, s0, u, dt, integrator="rk4") -> np.ndarray:
        """States from ``s0`` under the inputs ``u[k]`` held over step ``k`` (compiled).

        Parameters
        ----------
        s0 : array_like
            Initial state.
        u : array_like, shape (N,)
            Inputs, one per step (not saturated here).
        dt : float
            Step length (s), > 0.
        integrator : {"euler", "semi-implicit", "rk4"}
            The scheme.

        Returns
        -------
        ndarray, shape (K+1, n_states)
            ``s0`` and the states after each step; ``K < N`` when the state became
            non-finite (or left +-1e150) at step ``K + 1``: the rows end at the last valid
            state.
        """
        from plant.validation import real_array

        s0 = check_state("s0", s0, self.n_states)
        u = real_array("u", u)
        if u.ndim != 1 or not np.all(np.isfinite(u)):
            raise ValueError(f"u must be a finite 1-D array of inputs, got shape {u.shape}")
        dt = check_positive("dt", dt)
        check_choice("integrator", integrator, MECHANISM_INTEGRATORS)
        S = np.empty((u.size + 1, self.n_states))
        S[0] = s0
        k = self.kernels(integrator).rollout(S, u, self._params.vector(), dt)
        return S[:k + 1]

    # -- symbolic forms ------------------------------------------------------------------
    @property
    def casadi_model(self):
        """``casadi.Function`` ``(s, u, p) -> ds``, the parameters symbolic
        (:meth:`MechanismParams.vector` order): the derivation itself."""
        return self._derivation.model

    @cached_property
    def casadi_dynamics(self):
        """``casadi.Function`` ``(s, u) -> ds`` at this mechanism's parameter values."""
        import casadi as ca

        s = ca.SX.sym("s", self.n_states)
        u = ca.SX.sym("u")
        ds = self._derivation.model(s, u, self._params.vector())
        return ca.Function(self._name, [s, u], [ds], ["s", "u"], ["ds"])

    def casadi_step(self, integrator="rk4", dt=1e-3):
        """``casadi.Function`` ``(s, u) -> s_next`` of one step at these parameter values:
        the step the compiled code is generated from.

        Parameters
        ----------
        integrator : {"euler", "semi-implicit", "rk4"}
            The scheme.
        dt : float
            Step length (s), > 0.
        """
        import casadi as ca

        check_choice("integrator", integrator, MECHANISM_INTEGRATORS)
        dt = check_positive("dt", dt)
        cache = self.__dict__.setdefault("_casadi_steps", {})
        if (integrator, dt) not in cache:
            s = ca.SX.sym("s", self.n_states)
            u = ca.SX.sym("u")
            nxt = self._derivation.step(integrator)(s, u, self._params.vector(), dt)
            cache[integrator, dt] = ca.Function(f"{self._name}_step", [s, u], [nxt],
                                                ["s", "u"], ["s_next"])
        return cache[integrator, dt]

    def jacobians(self, s_eq=None, u_eq=0.0) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``A = d(ds/dt)/ds`` and ``B = d(ds/dt)/du`` (``casadi.jacobian``).

        Parameters
        ----------
        s_eq : array_like or None
            The operating point; default :attr:`target`.
        u_eq : float
            The input there.
        """
        s0 = self.target if s_eq is None else check_state("s_eq", s_eq, self.n_states)
        u0 = check_real("u_eq", u_eq)
        a, b = self._derivation.jacobians(s0, u0, self._params.vector())
        return (np.array(a, dtype=float) + 0.0,
                np.array(b, dtype=float).reshape(self.n_states, 1) + 0.0)
