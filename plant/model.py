"""The :class:`CartPole` model: one parameter set, its dynamics, energy and symbolic form."""
from __future__ import annotations

import math
from dataclasses import replace
from functools import cached_property

import numpy as np

from plant import dynamics as _dyn
from plant.validation import check_choice, check_real, check_state
from plant.params import PlantParams
from plant.sensors import STATE_NAMES


class CartPole:
    """Inverted pendulum on a cart (nonlinear, Lagrangian).

    ============ =========== ================================================
    state index  name        meaning
    ============ =========== ================================================
    0            ``x``       cart position (m)
    1            ``x_dot``   cart velocity (m/s)
    2            ``theta``   rod angle from upright (rad), ball at x - l sin
    3            ``theta_dot`` rod angular velocity (rad/s)
    ============ =========== ================================================

    The input ``u`` is the actuator force on the cart (N), saturated at
    ``params.force_limit`` by :meth:`saturate` (the rollout harness applies it).

    Parameters
    ----------
    params : PlantParams
        The physical parameters; use :func:`dataclasses.replace` for variants, or
        :meth:`with_params`.

    See Also
    --------
    PlantParams : its parameters
    Simulator : steps it in time
    linearize : its linearisation about upright
    """

    def __init__(self, params: PlantParams):
        if not isinstance(params, PlantParams):
            raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
        self._params = params

    @property
    def params(self) -> PlantParams:
        """The frozen :class:`PlantParams`."""
        return self._params

    def with_params(self, **changes) -> "CartPole":
        """A new plant with some parameters replaced (validated)."""
        return CartPole(replace(self._params, **changes))

    def __repr__(self) -> str:
        return f"CartPole({self._params!r})"

    # -- description: the plant protocol it shares with plant.Mechanism ---------------
    @property
    def name(self) -> str:
        """The parameter set's label."""
        return self._params.name

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The generalised coordinates' names: ``("x", "theta")``."""
        return ("x", "theta")

    @property
    def angles(self) -> tuple[str, ...]:
        """The coordinates that are angles: ``("theta",)``."""
        return ("theta",)

    @property
    def positions(self) -> tuple[str, ...]:
        """The coordinates that are positions: ``("x",)`` (the cart on its track)."""
        return ("x",)

    @property
    def actuated(self) -> str:
        """The coordinate the force acts on: ``"x"``."""
        return "x"

    @property
    def input_name(self) -> str:
        """The input's name: ``"u"`` (force on the cart, N)."""
        return "u"

    @property
    def force_limit(self) -> float:
        """The actuator's saturation (N)."""
        return self._params.force_limit

    @property
    def state_names(self) -> tuple[str, ...]:
        """``("x", "x_dot", "theta", "theta_dot")``."""
        return STATE_NAMES

    @property
    def n_states(self) -> int:
        """Length of the state vector: 4."""
        return 4

    @property
    def target(self) -> np.ndarray:
        """The upright equilibrium state ``[0, 0, 0, 0]`` (a new array)."""
        return np.zeros(4)

    def state_index(self, name: str) -> int:
        """The index of a state in the state vector.

        Parameters
        ----------
        name : str
            One of :attr:`state_names`.
        """
        return STATE_NAMES.index(check_choice("name", name, STATE_NAMES))

    def link_points(self, s) -> np.ndarray:
        """The cart and the ball ``(2, 2)`` (horizontal, vertical; m) at state ``s``.

        Parameters
        ----------
        s : array_like
            The state.
        """
        s = check_state("s", s)
        l = self._params.l
        return np.array([[s[0], 0.0], [s[0] - l * math.sin(s[2]), l * math.cos(s[2])]])

    def saturate(self, u: float) -> float:
        """Clip a force command to ``[-force_limit, force_limit]`` (``u`` must be finite:
        clipping cannot make a NaN command safe)."""
        lim = self._params.force_limit
        return min(max(check_real("u", u), -lim), lim)

    def accelerations(self, s, u) -> tuple[float, float]:
        """``(x'', theta'')`` at state ``s`` under force ``u`` (friction model applied)."""
        s = check_state("s", s)
        u = check_real("u", u)
        p = self._params
        xdd, thdd = _dyn.accel_kernel(s[1], s[2], s[3], u, *p.kernel_args(), p.friction_code)
        if not (math.isfinite(xdd) and math.isfinite(thdd)):
            raise ValueError(f"s, u: the accelerations overflow at s={s.tolist()}, u={u!r}")
        return xdd, thdd

    def derivative(self, s, u) -> np.ndarray:
        """Continuous-time ``ds/dt`` at state ``s`` under actuator force ``u``.

        Parameters
        ----------
        s : array_like
            The state ``[x, x_dot, theta, theta_dot]``.
        u : float
            The force (N; not saturated here).
        """
        xdd, thdd = self.accelerations(s, u)
        s = np.asarray(s, dtype=float)
        return np.array([s[1], xdd, s[3], thdd])

    def energy(self, s) -> float:
        """Total mechanical energy (J), zero potential at the pivot height."""
        s = check_state("s", s)
        p = self._params
        e = float(_dyn.energy(s[1], s[2], s[3], p.M, p.m, p.l, p.J, p.g))
        if not math.isfinite(e):
            raise ValueError(f"s: the energy overflows at s={s.tolist()}")
        return e

    @cached_property
    def casadi_dynamics(self):
        """``casadi.Function`` ``(s[4], u[1]) -> ds/dt[4]`` from the same equations."""
        return _dyn.casadi_dynamics(self._params)

    def casadi_step(self, integrator="rk4", dt=1e-3):
        """``casadi.Function`` ``(s, u) -> s_next`` of one integrator step (cached).

        Parameters
        ----------
        integrator : {"paper", "euler", "semi-implicit", "rk4"}
            The scheme; ``"paper"`` carries the stored accelerations as state entries 4-5
            (:func:`plant.dynamics.casadi_step`).
        dt : float
            Step length (s), > 0.

        Returns
        -------
        casadi.Function
        """
        key = (integrator, dt)
        cache = self.__dict__.setdefault("_casadi_steps", {})
        if key not in cache:
            cache[key] = _dyn.casadi_step(self._params, integrator, dt)
        return cache[key]


def check_plant(value, name: str = "plant", *, params: bool = False, mechanism: bool = False):
    """A :class:`plant.CartPole` (or, with ``params``, also a :class:`plant.PlantParams`,
    returned as a ``CartPole``; with ``mechanism``, also a :class:`plant.Mechanism`), else a
    ``TypeError`` naming ``name``.

    Parameters
    ----------
    value : object
        The plant.
    name : str
        The parameter's name, for the message.
    params : bool
        Accept a ``PlantParams`` too (wrapped in a ``CartPole``).
    mechanism : bool
        Accept a :class:`plant.Mechanism` too (code written against the plant protocol).

    Returns
    -------
    CartPole or Mechanism
    """
    if isinstance(value, CartPole):
        return value
    if mechanism:
        from plant.mechanisms.lagrangian import Mechanism

        if isinstance(value, Mechanism):
            return value
        if not params:
            raise TypeError(f"{name} must be a CartPole or a Mechanism, got "
                            f"{type(value).__name__}")
    if params:
        if isinstance(value, PlantParams):
            return CartPole(value)
        raise TypeError(f"{name} must be a CartPole or PlantParams, got "
                        f"{type(value).__name__}")
    raise TypeError(f"{name} must be a CartPole, got {type(value).__name__}")
