"""The plant as a Gymnasium environment: :class:`CartPoleLagrangianEnv`.

Importing this module registers the id ``"CartPoleLagrangian-v0"``, so that::

    import gymnasium
    env = gymnasium.make("plant.env:CartPoleLagrangian-v0", preset="paper", dt=1e-3,
                         control_dt=0.01, integrator="rk4")

works without importing anything first (Gymnasium imports ``plant.env`` for the
``module:`` prefix). ``gymnasium`` is an optional dependency (``pip install -e ".[gym]"``):
``import plant`` never imports it; only this module does.

No physics is copied here: every plant step is :meth:`plant.Simulator.step`, the same
compiled step :func:`analysis.simulate` takes, so an LQR run through the env equals
``simulate`` with the same settings (tests/test_env.py).

Reward
------
The episode's options (reward, termination limits, truncation, action bound, reset noise)
are one :class:`EpisodeSettings`, the env's ``episode=`` keyword (also through
``gymnasium.make(..., episode=EpisodeSettings(...))``).

``reward="paper"`` (the default) is the per-step term of the paper's objective (eq. 32),
negated. The paper scores a run by the RMSE of ``theta`` over the ``N`` states after each
plant step, ``sqrt(sum theta_k^2 / N)``; its additive per-step term is ``theta_k^2`` (raw
angle, target 0). An env step holds the action over ``r = control_dt / dt`` plant steps and
earns ``-sum theta_k^2`` over the ``r`` states it reaches, so an episode's return ``G``
gives the paper's RMSE as ``sqrt(-G / N)`` (:func:`paper_step_cost`; its agreement with
:func:`analysis.evaluation.metrics.rmse_from_sums` is a test). The gain penalty of eq. 32 has no
counterpart for a policy. Alternatives:

* ``reward="alive"``: Gymnasium CartPole's ``+1`` per env step (use it with the termination
  limits, so that staying up longer earns more);
* ``reward=callable``: ``reward(states, force) -> float`` with ``states`` the ``(r, 4)``
  plant states the step reached and ``force`` the applied (clipped) force.

A cost-type reward (the default) with termination limits makes ending an episode early
*pay*; the limits are therefore off by default and episodes end by truncation after
``max_episode_steps`` (the paper's 15 s). A callable reward must return a finite real; any
other value (NaN, an integer too large for a float, a string) raises ``ValueError`` or
``TypeError`` naming ``reward``.

Vector env
----------
:class:`CartPoleLagrangianVectorEnv` is Gymnasium's :class:`gymnasium.vector.VectorEnv`: it
steps ``num_envs`` plants in one compiled call, a numba loop (on the calling thread, or with
``parallel=True`` on numba's threads) around :func:`plant.simulator.advance`, the very
compiled step :meth:`plant.Simulator.step` takes. It is the id's ``vector_entry_point``, so that::

    envs = gymnasium.make_vec("plant.env:CartPoleLagrangian-v0", num_envs=1024,
                              vectorization_mode="vector_entry_point", preset="gym")

builds it (``vectorization_mode=None`` does the same; ``"sync"`` builds Gymnasium's
``SyncVectorEnv`` of single envs). It autoresets in Gymnasium's default ``NEXT_STEP`` mode,
seeds sub-env ``i`` with ``seed + i`` as ``SyncVectorEnv`` does, and its observations,
rewards, terminations and truncations equal those of ``SyncVectorEnv`` over
:class:`CartPoleLagrangianEnv` to the bit (tests/test_env.py).

Any mechanism
-------------
``preset`` may be a :class:`plant.Mechanism` (e.g. ``plant.mechanisms.furuta()``), through
the same plant protocol: the action is its input (``input_name``, within its
``force_limit``, or ``action_bound`` for an unlimited one), the observation what the sensor
measures of it by its ``state_names`` (:func:`plant.sensors.check_sensor` with the plant:
the full state by default, ``Sensor.encoders(mechanism)`` for its quantised coordinates),
the default integrator ``"rk4"`` (the paper's scheme is the cart-pole's
own), the reset draws about its :attr:`~plant.Mechanism.target`, the ``"paper"`` reward is
``-sum`` over the plant steps of the squared deviations of every angle from its target
(wrapped to ``[-pi, pi)``; :func:`angle_step_cost`), ``theta_threshold`` bounds every angle's
deviation and ``x_threshold`` every position coordinate's, and ``render()`` draws its links
from :meth:`~plant.Mechanism.link_points` (:class:`plant.render.LinkCanvas`). The vector env
steps the cart-pole's compiled kernel only.

A delayed sensor keeps the states of the last ``delay`` in a ring buffer that is written in
place, never rolled; it holds at most ``min(delay, episode) / dt + 1`` states per plant (a
delay longer than the episode shows the initial state throughout), and an env whose buffers
would exceed :data:`MAX_DELAY_STATES` states is refused. A step after the episode's end
(terminated or truncated) raises ``RuntimeError``: call ``reset()``.
"""
from __future__ import annotations

import dataclasses
import math
import types

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from plant import dynamics as _dynamics
from plant import simulator as _simulator
from plant import validation as _validation
from plant._kernel_cache import invalidate_stale
from plant.model import CartPole
from plant.params import PlantParams, preset as _preset
from plant.mechanisms.lagrangian import Mechanism
from plant.render import CartPoleCanvas, LinkCanvas
from plant.sensors import FULL_STATE, DelayLine, Sensor, check_sensor
from plant.simulator import (STATUS_COMPLETED, STATUS_NONFINITE, Simulator, advance,
                             compiled_entry, hold_steps)
from plant.validation import (check_bool, check_int, check_positive, check_real,
                         check_state, real_array)

__all__ = ["CartPoleLagrangianEnv", "CartPoleLagrangianVectorEnv", "EpisodeSettings", "ENV_ID",
           "REWARDS",
           "MAX_DELAY_STATES", "paper_step_cost", "angle_step_cost", "default_action_bound"]

#: The id under which importing this module registers the env (and its vector form).
ENV_ID = "CartPoleLagrangian-v0"
#: The named rewards (see the module notes).
REWARDS = ("paper", "alive")
#: The paper's run: 15 s.
PAPER_DURATION = 15.0
#: Most delayed states an env keeps for its sensor, all its plants together (``2**22``
#: states of 4 floats: 128 MiB).
MAX_DELAY_STATES = 2 ** 22
#: Most env steps an episode may last (``max_episode_steps``, also its 15 s default).
MAX_EPISODE_STEPS = 2 ** 53


def paper_step_cost(states) -> float:
    """The paper's per-step cost summed over ``states``: ``sum theta_k^2`` (raw angle),
    added in time order (the order in which an env step reaches the states).

    Restated from the paper's eq. 32 (``analysis.evaluation.metrics`` keeps the same sum for the RMSE,
    ``sqrt(sum theta_k^2 / N)``; the env may not import analysis, and a test checks that the
    two agree).

    Parameters
    ----------
    states : array_like, shape (k, 4)
        Plant states, one per row (none: 0).
    """
    total = 0.0
    for th in np.asarray(states, dtype=float)[:, 2].tolist():
        total += th * th                     # a running sum: the vector env's kernel order
    return total


def angle_step_cost(states, angle_index, target) -> float:
    """A mechanism's per-step cost summed over ``states``: the squared deviation of every
    angle from its target, wrapped to ``[-pi, pi)``, summed over the angles and the states
    (in time order): the cart-pole's :func:`paper_step_cost` with every link's angle in
    place of ``theta``.

    Parameters
    ----------
    states : array_like, shape (k, n)
        Plant states, one per row (none: 0).
    angle_index : sequence of int
        The angles' indices in the state.
    target : array_like, shape (n,)
        The target state.
    """
    s = np.asarray(states, dtype=float)
    idx = np.asarray(angle_index, dtype=int)
    if s.size == 0 or idx.size == 0:
        return 0.0
    e = s[:, idx] - np.asarray(target, dtype=float)[idx]
    e = (e + math.pi) % (2.0 * math.pi) - math.pi
    total = 0.0
    for v in (e * e).sum(axis=1).tolist():
        total += v
    return total


def default_action_bound(params: PlantParams) -> float:
    """The action bound (N): ``params.force_limit``, or ten times the weight ``10 (M + m) g``
    for a plant without a finite force limit (e.g. the CTMS preset: 68.6 N).

    Parameters
    ----------
    params : PlantParams
    """
    if math.isfinite(params.force_limit):
        return float(params.force_limit)
    return 10.0 * (params.M + params.m) * params.g


@dataclasses.dataclass(frozen=True)
class EpisodeSettings:
    """What ends an episode, what it earns and how it starts, validated once (the limits
    that depend on the plant, the action bound's force limit and the default length's
    ``control_dt``, are checked by the env).

    Attributes
    ----------
    x_threshold, theta_threshold : float or None
        Termination limits on ``|x|`` (m) and ``|theta|`` (rad), > 0; ``None``: none. On a
        mechanism: on every position coordinate's and every angle's (wrapped) deviation
        from its target.
    max_episode_steps : int or None
        Truncation (>= 1); ``None``: the paper's 15 s, ``round(15 / control_dt)``.
    reward : {"paper", "alive"} or callable
        See the module notes.
    action_bound : float or None
        The action's bound (N, > 0), default :func:`default_action_bound`; it may not
        exceed a finite force limit. On a mechanism (its input's units) the default is its
        force limit, and an unlimited input needs one.
    reset_noise : float or sequence of 4 floats
        Half-widths (>= 0) of the uniform draw of the initial state about upright at rest
        when ``reset`` gets no ``options={"state": ...}`` (default 0.05 on each entry, as
        Gymnasium's CartPole); kept as 4 floats. On a mechanism one value (4 equal ones)
        spreads over every state; 4 different ones need a mechanism of 4 states.
    """

    x_threshold: float | None = None
    theta_threshold: float | None = None
    max_episode_steps: int | None = None
    reward: object = "paper"
    action_bound: float | None = None
    reset_noise: object = 0.05

    def __post_init__(self):
        def set_(name, value):                     # frozen: set once, validated
            object.__setattr__(self, name, value)

        for name in ("x_threshold", "theta_threshold", "action_bound"):
            value = getattr(self, name)
            if value is not None:
                set_(name, check_positive(name, value))
        if self.max_episode_steps is not None:
            set_("max_episode_steps", check_int("max_episode_steps", self.max_episode_steps,
                                                1, MAX_EPISODE_STEPS))
        reward = self.reward
        if not (callable(reward) or (isinstance(reward, str) and reward in REWARDS)):
            raise ValueError(f"reward must be one of {', '.join(map(repr, REWARDS))} or a "
                             f"callable reward(states, force), got {reward!r}")
        reset_noise = self.reset_noise
        try:
            noise = np.broadcast_to(np.asarray(reset_noise, dtype=float), (4,)) \
                if np.ndim(reset_noise) <= 1 and np.size(reset_noise) in (1, 4) else None
        except (TypeError, ValueError, OverflowError):
            noise = None
        if noise is None or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"reset_noise must be one or 4 finite values >= 0, got "
                             f"{reset_noise!r}")
        set_("reset_noise", tuple(float(v) for v in noise))


def _episode(episode) -> EpisodeSettings:
    """``episode`` as an :class:`EpisodeSettings` (``None``: the defaults), or a
    ``TypeError``."""
    if episode is None:
        return EpisodeSettings()
    if not isinstance(episode, EpisodeSettings):
        raise TypeError("episode must be a plant.env.EpisodeSettings or None, got "
                        f"{type(episode).__name__}")
    return episode


def _plant(preset):
    if isinstance(preset, (CartPole, Mechanism)):
        return preset
    if isinstance(preset, PlantParams):
        return CartPole(preset)
    if isinstance(preset, str):
        return CartPole(_preset(preset))
    raise TypeError(f"preset must be a preset name, a PlantParams, a CartPole or a Mechanism, "
                    f"got {type(preset).__name__}")


def _mechanism_options(plant, episode) -> tuple:
    """What a mechanism's env needs and cannot take, as one-line errors; returns
    ``(action bound, reset noise per state)``."""
    bound = plant.force_limit if episode.action_bound is None else episode.action_bound
    if not math.isfinite(bound):
        raise ValueError(f"action_bound: the {plant.name} mechanism's input is unlimited; "
                         "give EpisodeSettings(action_bound=...) in its units")
    if bound > plant.force_limit:
        raise ValueError(f"action_bound must be <= the force limit {plant.force_limit:g}, "
                         f"got {bound:g}")
    noise = np.array(episode.reset_noise)
    if np.all(noise == noise[0]):
        noise = np.full(plant.n_states, noise[0])
    elif noise.size != plant.n_states:
        raise ValueError(f"reset_noise: the {plant.name} mechanism has {plant.n_states} "
                         "states; give one half-width for all of them")
    return float(bound), noise


def _delay_buffer(sensor: Sensor, dt: float, episode: int, plants: int) -> tuple:
    """``(delay, capacity)`` in plant steps of a sensor's delay ring buffer: the delay ``D``
    (capped at ``episode + 1``: any longer delay shows the initial state throughout an
    episode of ``episode`` plant steps) and the ring's length ``min(D, episode) + 1`` (1
    without delay). Refuses buffers of more than :data:`MAX_DELAY_STATES` states in all."""
    ratio = sensor.delay / dt
    if not ratio >= 0.5:                 # rounds to no delay (NaN cannot occur: both finite)
        return 0, 1
    delay = episode + 1 if not (math.isfinite(ratio) and ratio <= episode) \
        else sensor.delay_steps(dt)
    capacity = min(delay, episode) + 1
    if capacity * plants > MAX_DELAY_STATES:
        raise ValueError(
            f"sensor.delay = {sensor.delay:g} s needs a history of {capacity} states per plant "
            f"({plants} plant{'s' if plants > 1 else ''}); the env keeps at most "
            f"{MAX_DELAY_STATES} states in all: shorten the delay or max_episode_steps")
    return delay, capacity


def _force_command(action, bound: float) -> float:
    """One force command from an action (a real number or shape (1,)), clipped to the
    bound; a ``ValueError``/``TypeError`` naming ``action`` otherwise."""
    if type(action) is np.ndarray and action.dtype == np.float64 and action.size == 1:
        u = action.item()                    # the common case, without the general checks
        if not math.isfinite(u):
            raise ValueError(f"action must be finite, got {u!r}")
    else:
        a = real_array("action", action, "one force in N (a real number or shape (1,))"
                       ).reshape(-1)
        if a.size != 1:
            raise ValueError(f"action must be one force (shape (1,)), got shape "
                             f"{np.shape(action)}")
        u = check_real("action", a[0])
    return min(max(u, -bound), bound)


class CartPoleLagrangianEnv(gym.Env):
    """The paper's Lagrangian cart-pole as a Gymnasium 1.x environment.

    ==========  ==================================================================
    action      ``Box([-F], [F], (1,), float64)``: the force on the cart (N), held
                for ``control_dt``; ``F`` is :func:`default_action_bound`. Actions
                outside are clipped; a non-numeric or non-finite action raises
                ``ValueError``/``TypeError`` naming ``action``.
    observation ``Box(-inf, inf, (n,), float64)``: what ``sensor`` measures, in state
                order, only the measured outputs (``n = 4`` for the full state
                ``[x, x_dot, theta, theta_dot]``, ``n = 2``, ``[x, theta]``, for
                :data:`plant.ENCODERS`); see :attr:`observation_names`.
    reward      ``-sum theta_k^2`` over the plant steps of the env step (the paper's
                objective's term), or ``"alive"``, or a callable (module notes).
    terminated  ``|x| > x_threshold`` or ``|theta| > theta_threshold`` (both off by
                default), or the simulation diverged (``info["message"]`` says why).
    truncated   after ``max_episode_steps`` env steps.
    ==========  ==================================================================

    On a :class:`plant.Mechanism` the action is its input and the observation what
    ``sensor`` measures of it, by its ``state_names`` (the full state by default,
    ``Sensor.encoders(mechanism)`` for its coordinates; :attr:`observation_names`); see the
    module notes.

    Parameters
    ----------
    preset : str, PlantParams, CartPole or Mechanism
        The plant: a preset name (``"paper"``, ``"ctms"``, ``"gym"``), parameters, or any
        mechanism.
    dt : float
        Plant step (s), > 0.
    control_dt : float or None
        Env step (s): the action is held (zero-order hold) for ``control_dt / dt`` plant
        steps, which must be a whole number; ``None``: one plant step.
    integrator : {"paper", "euler", "semi-implicit", "rk4"} or None
        The plant's update scheme; ``None``: ``"paper"`` for the cart-pole, ``"rk4"`` for a
        mechanism.
    sensor : Sensor
        What the observation is (default :data:`plant.FULL_STATE`), as it measures the
        plant (:meth:`plant.Sensor.on`: outputs by the plant's state names). Noise is drawn from
        the env's ``np_random``; a delay is honoured in whole plant steps (the initial
        state before it), kept in a ring buffer bounded by the episode's length.
    episode : EpisodeSettings or None
        Termination limits, truncation, reward, action bound and reset noise (``None``: the
        defaults: no limits, the paper's 15 s, the paper's reward).
    render_mode : {"rgb_array"} or None
        ``"rgb_array"``: :meth:`render` returns the picture of :class:`plant.render.
        CartPoleCanvas` (track limits at ``x_threshold``).

    See Also
    --------
    CartPoleLagrangianVectorEnv : ``num_envs`` of these stepped in one compiled call.
    plant.Simulator : the plant step this env takes.

    Examples
    --------
    >>> env = CartPoleLagrangianEnv("paper", control_dt=0.01)
    >>> obs, info = env.reset(seed=0, options={"state": [0.0, 0.0, 0.1, 0.0]})
    >>> obs, reward, terminated, truncated, info = env.step(np.array([0.0]))
    >>> round(-reward, 2)          # ten plant steps of theta^2 near 0.1^2
    0.1
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, preset="paper", dt: float = 1e-3, control_dt: float | None = 0.01,
                 integrator: str | None = None, sensor: Sensor = FULL_STATE, *,
                 episode: EpisodeSettings | None = None, render_mode: str | None = None):
        self._configure(preset, dt, control_dt, integrator, sensor, episode, render_mode,
                        plants=1)
        n = self.plant.n_states
        self._line = DelayLine(self._delay_steps, np.zeros((self._ring_size, n)))
        self._states = np.empty((self.hold, n))
        self._steps = 0
        self._force = 0.0

    def _configure(self, preset, dt, control_dt, integrator, sensor, episode, render_mode,
                   plants):
        """Validate the options (every one before any work) and set the attributes that the
        single and the vector env share; ``plants`` sizes the delay buffer's bound."""
        episode = _episode(episode)
        self.episode = episode
        plant = _plant(preset)
        self.plant = plant
        mech = self._mechanism = isinstance(plant, Mechanism)
        if mech:
            bound, noise = _mechanism_options(plant, episode)
            self._angle_index = [plant.state_index(a) for a in plant.angles]
            self._position_index = [plant.state_index(c) for c in plant.positions]
            self._target = plant.target
        self.dt = check_positive("dt", dt)
        self.hold = hold_steps("control_dt", control_dt, self.dt)
        self.control_dt = self.dt if control_dt is None else float(control_dt)
        if integrator is None:
            integrator = "rk4" if mech else "paper"
        self._sim = Simulator(plant, self.dt, integrator)
        # the sensor as it measures this plant (the cart-pole's own sensors are themselves)
        sensor = self.sensor = check_sensor(sensor, self.dt, plant=plant)
        self._index = list(sensor.index)
        self._passthrough = sensor.passthrough
        self.x_threshold = episode.x_threshold
        self.theta_threshold = episode.theta_threshold
        max_episode_steps = episode.max_episode_steps
        if max_episode_steps is None:
            default = PAPER_DURATION / self.control_dt
            if not default <= MAX_EPISODE_STEPS:
                raise ValueError(f"control_dt = {self.control_dt:g} s makes the default 15 s "
                                 f"episode longer than {MAX_EPISODE_STEPS} steps: give "
                                 "max_episode_steps")
            max_episode_steps = max(1, int(round(default)))
        self.max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1,
                                           MAX_EPISODE_STEPS)
        self._delay_steps, self._ring_size = _delay_buffer(
            sensor, self.dt, self.max_episode_steps * self.hold, plants)
        self._reward = episode.reward
        if not mech:
            p = plant.params
            bound = default_action_bound(p) if episode.action_bound is None else \
                episode.action_bound
            if bound > p.force_limit:
                raise ValueError(f"action_bound must be <= the force limit "
                                 f"{p.force_limit:g} N, got {bound:g}")
            noise = np.array(episode.reset_noise)
        self.action_bound = bound
        self.reset_noise = noise
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=max(1, int(round(1.0 / self.control_dt))))
        self.action_space = spaces.Box(np.array([-bound]), np.array([bound]), (1,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(self._index),), np.float64)
        self._canvas = None

    # -- description ---------------------------------------------------------------------
    @property
    def observation_names(self) -> tuple:
        """Names of the observation's entries (the sensor's outputs, in the order of the
        plant's ``state_names``)."""
        return tuple(self.sensor.state_names[i] for i in self.sensor.index)

    @property
    def simulator(self) -> Simulator:
        """The :class:`plant.Simulator` the env steps."""
        return self._sim

    @property
    def state(self) -> np.ndarray:
        """A copy of the true plant state."""
        return self._sim.state

    # -- the Gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode.

        Parameters
        ----------
        seed : int or None
            Seeds ``np_random`` (initial-state draw and sensor noise).
        options : dict or None
            ``{"state": [x, x_dot, theta, theta_dot]}`` for an exact initial state (a
            mechanism's in its ``state_names`` order); without it, each entry is drawn
            uniformly within ``+-reset_noise`` of upright at rest (a mechanism's target).

        Returns
        -------
        observation : ndarray
        info : dict
            ``state`` (the true state), ``t``.
        """
        super().reset(seed=seed)
        if options and "state" in options:
            s0 = check_state("options['state']", options["state"], self.plant.n_states)
        else:
            s0 = self.np_random.uniform(-self.reset_noise, self.reset_noise)
            if self._mechanism:
                s0 = s0 + self._target
        s = self._sim.reset(s0)
        self._line.reset(s)
        self._steps = 0
        self._force = 0.0
        return self._observe(s), {"state": s, "t": 0.0}

    def step(self, action):
        """Hold ``action`` (N, clipped to the action bound) for ``control_dt``.

        Parameters
        ----------
        action : array_like, shape (1,) or float
            The force command: a finite real number (strings, booleans and integers too
            large for a float are refused).

        Returns
        -------
        observation, reward, terminated, truncated, info
            ``info`` holds ``state`` (true), ``t``, ``force`` (applied) and ``message``
            (``"completed"`` or why the simulation stopped).

        Raises
        ------
        ValueError, TypeError
            For a bad ``action``, or a ``reward`` callable returning anything but a finite
            real number.
        RuntimeError
            After the episode's end (terminated or truncated): call :meth:`reset`.
        """
        u = _force_command(action, self.action_bound)
        sim = self._sim
        if not sim.completed:
            raise RuntimeError(f"the episode has terminated ({sim.message}); call reset()")
        if self._steps >= self.max_episode_steps:
            raise RuntimeError(f"the episode was truncated after max_episode_steps = "
                               f"{self.max_episode_steps} steps; call reset()")
        states = self._states
        record = self._line.record if self._delay_steps else None   # else: the state itself
        done = 0
        for j in range(self.hold):
            s = sim.step(u)
            if sim.status != STATUS_COMPLETED:
                break
            states[j] = s
            done = j + 1
            if record is not None:
                record(sim.steps, s)
        self._force = sim.applied_force
        self._steps += 1
        s = sim.state
        if self._reward == "paper":
            reward = (-angle_step_cost(states[:done], self._angle_index, self._target)
                      if self._mechanism else -paper_step_cost(states[:done]))
        elif self._reward == "alive":
            reward = 1.0
        else:
            reward = check_real("reward(states, force)",
                                self._reward(states[:done].copy(), self._force))
        x, th = self._excursions(s)
        terminated = (not sim.completed
                      or (self.x_threshold is not None and x > self.x_threshold)
                      or (self.theta_threshold is not None and th > self.theta_threshold))
        truncated = not terminated and self._steps >= self.max_episode_steps
        info = {"state": s, "t": sim.t, "force": self._force, "message": sim.message}
        return self._observe(s), reward, bool(terminated), bool(truncated), info

    def render(self):
        """The picture of the current state (``render_mode="rgb_array"``), else ``None``.

        Returns
        -------
        ndarray (200, 320, 3) uint8 or None
        """
        if self.render_mode != "rgb_array":
            return None
        return self._draw(self._sim.state, self._force)

    # -- helpers -------------------------------------------------------------------------
    def _excursions(self, s) -> tuple:
        """``(|x|, |theta|)``; a mechanism's largest position and (wrapped) angle deviation
        from its target (0 where it has none)."""
        if not self._mechanism:
            return abs(s[0]), abs(s[2])
        e = s - self._target
        x = float(np.max(np.abs(e[self._position_index]))) if self._position_index else 0.0
        a = (e[self._angle_index] + math.pi) % (2.0 * math.pi) - math.pi
        return x, float(np.max(np.abs(a))) if a.size else 0.0

    def _draw(self, s, force) -> np.ndarray:
        if self._mechanism:
            if self._canvas is None:
                pts = self.plant.link_points(self._target)
                reach = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) or 1.0
                span = max(1.5 * reach, 1.2 * (self.x_threshold or 0.0))
                self._canvas = LinkCanvas(320, 200, half_span=span, reach=reach,
                                          cart=bool(self._position_index),
                                          track=self.x_threshold,
                                          force_scale=self.action_bound)
            return self._canvas.draw(self.plant.link_points(s), force, center=None)
        if self._canvas is None:
            l = self.plant.params.l
            span = max(2.5 * l, 1.2 * (self.x_threshold or 0.0))
            self._canvas = CartPoleCanvas(320, 200, half_span=span, rod_length=l,
                                          track=self.x_threshold, force_scale=self.action_bound)
        return self._canvas.draw(s, force)

    def _observe(self, s) -> np.ndarray:
        if self._delay_steps:
            s = self._line.at(self._sim.steps)
        if self._passthrough:
            return s.copy()
        y = self.sensor.measure(self._sim.t, s, self.np_random)
        return np.array(y, dtype=np.float64)[self._index]


def _env_step(S, acc, k, steps, actions, done, force, rewards, terminated, truncated, status,
              reached, ring, states, p, friction, integrator, dt, theta_limit, hold, clip,
              x_threshold, theta_threshold, max_steps, alive, blocks):
    """:meth:`CartPoleLagrangianEnv.step` for every plant ``i`` of a vector env, compiled.

    A plant with ``done[i]`` (reset by the caller) is not stepped: reward 0, both flags
    false. Every other plant holds ``min(max(actions[i], -clip), clip)`` for ``hold`` calls
    of :func:`advance` on its state ``S[i, 0]`` and accelerations ``acc[i]`` (copied into a
    ``(2, 4)`` work array laid out as :class:`Simulator` keeps its own), stopping at a
    divergence; counts plant steps in ``k`` and env steps in ``steps``; writes the delay ring
    ``ring[i]`` (length > 1 only with a delay) and, when ``states`` has ``hold`` columns, the
    states reached (their number in ``reached``); and sets ``force``, ``status``, the reward
    (``-sum theta^2`` over the states reached, a running sum, or 1 with ``alive``),
    ``terminated`` (diverged, or beyond a threshold: ``inf`` for none), ``truncated`` (after
    ``max_steps``) and ``done``. The plants are dealt out in ``blocks`` contiguous blocks (a
    few per thread; 1 on the calling thread)."""
    n = S.shape[0]
    size = ring.shape[1]
    keep = states.shape[1] > 0
    blocks = max(1, min(n, blocks))
    for b in numba.prange(blocks):
        W = np.empty((2, 4))
        a = np.empty(2)
        for i in range(b * n // blocks, (b + 1) * n // blocks):
            if done[i]:
                rewards[i] = 0.0
                terminated[i] = False
                truncated[i] = False
                done[i] = False
                reached[i] = 0
                continue
            u = min(max(actions[i], -clip), clip)
            c = 0.0
            got = 0
            st = 0
            for e in range(4):
                W[0, e] = S[i, 0, e]
            a[0] = acc[i, 0]
            a[1] = acc[i, 1]
            for j in range(hold):
                st = advance(W, 0, a, u, p, friction, integrator, dt, theta_limit)
                if st != STATUS_NONFINITE:      # Simulator.step keeps the last finite state
                    for e in range(4):
                        W[0, e] = W[1, e]
                    k[i] += 1
                if st != STATUS_COMPLETED:
                    break
                th = W[0, 2]
                c += th * th
                if keep:
                    for e in range(4):
                        states[i, j, e] = W[0, e]
                got = j + 1
                if size > 1:
                    r = k[i] % size
                    for e in range(4):
                        ring[i, r, e] = W[0, e]
            for e in range(4):
                S[i, 0, e] = W[0, e]
            acc[i, 0] = a[0]
            acc[i, 1] = a[1]
            force[i] = u
            status[i] = st
            reached[i] = got
            rewards[i] = 1.0 if alive else -c
            term = (st != STATUS_COMPLETED or abs(W[0, 0]) > x_threshold
                    or abs(W[0, 2]) > theta_threshold)
            steps[i] += 1
            trunc = not term and steps[i] >= max_steps
            terminated[i] = term
            truncated[i] = trunc
            done[i] = term or trunc


def _twin(fn, name: str):
    """A copy of the plain function ``fn`` under another name (so that numba caches its
    compilations apart)."""
    twin = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__,
                              fn.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = fn.__doc__
    return twin


#: :func:`_env_step` compiled to run the plants on numba's threads (``prange``) ...
_env_step_parallel = numba.njit(parallel=True, cache=True, nogil=True)(
    _twin(_env_step, "_env_step_parallel"))
#: ... and on the calling thread alone (the same source; ``prange`` is ``range`` there).
_env_step_serial = numba.njit(cache=True, nogil=True)(_twin(_env_step, "_env_step_serial"))

# the kernels inline the plant's step: recompile when one of their sources changes
invalidate_stale("plant.env", [_env_step_parallel, _env_step_serial],
                 [__file__, _simulator.__file__, _dynamics.__file__, _validation.__file__])




class CartPoleLagrangianVectorEnv(VectorEnv):
    """``num_envs`` :class:`CartPoleLagrangianEnv` plants as one Gymnasium ``VectorEnv``,
    stepped in one compiled call.

    Every sub-env has the single env's spaces, reward, termination and truncation; the
    batched spaces are Gymnasium's ``batch_space`` of them (observations ``(num_envs, n)``,
    actions ``(num_envs, 1)``, float64). Sub-env ``i`` draws its initial states (and sensor
    noise) from its own generator, seeded ``seed + i`` by ``reset(seed=seed)`` as
    ``SyncVectorEnv`` seeds its envs, so that the two give the same observations, rewards,
    terminations and truncations to the bit. A sub-env that ended (terminated or truncated)
    is reset by the next :meth:`step`, which ignores its action and returns its first
    observation with reward 0 and both flags false (``AutoresetMode.NEXT_STEP``).

    Parameters
    ----------
    num_envs : int
        Number of plants, >= 1.
    preset, dt, control_dt, integrator, sensor
        As for :class:`CartPoleLagrangianEnv`.
    episode : EpisodeSettings or None
        As for :class:`CartPoleLagrangianEnv` (a callable reward is called once per plant
        and step, in Python).
    render_mode : {"rgb_array"} or None
        ``"rgb_array"``: :meth:`render` returns one picture per plant.
    parallel : bool
        Run the plants on numba's threads (``numba.set_num_threads`` sets how many) instead
        of the calling thread (the default); the results are the same to the bit. Threads
        pay on idle cores; on cores busy with other work (a learner beside the env, other
        jobs) OpenMP threads that spin while they wait for each other make a step many times
        slower, unless ``OMP_WAIT_POLICY=passive`` is set before the first step.

    Notes
    -----
    The plant steps run compiled; a sensor other than the exact full state
    (noise, bias, quantisation or partial outputs) is applied per plant by
    :meth:`plant.Sensor.measure`, in Python, and so is a callable reward. ``info`` holds
    ``state`` ``(num_envs, 4)`` (true), ``t``, and after a step ``force`` (applied, 0 for a
    sub-env reset) and ``status`` (0, or a code of :data:`plant.simulator.STATUS_MESSAGES`
    for a plant whose simulation diverged).

    See Also
    --------
    CartPoleLagrangianEnv : one plant.
    gymnasium.make_vec : ``make_vec("plant.env:CartPoleLagrangian-v0", num_envs=N)`` builds
        this class.

    Examples
    --------
    >>> envs = CartPoleLagrangianVectorEnv(3, "gym", control_dt=None)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (3, 4)
    >>> obs, rewards, terminated, truncated, info = envs.step(np.zeros((3, 1)))
    >>> rewards.shape, terminated.dtype
    ((3,), dtype('bool'))
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, preset="paper", dt: float = 1e-3,
                 control_dt: float | None = 0.01, integrator: str = "paper",
                 sensor: Sensor = FULL_STATE, *, episode: EpisodeSettings | None = None,
                 render_mode: str | None = None, parallel: bool = False):
        n = check_int("num_envs", num_envs, 1, MAX_DELAY_STATES)
        parallel = check_bool("parallel", parallel)
        if isinstance(preset, Mechanism):
            raise ValueError(f"preset: the vector env steps the cart-pole's compiled kernel; "
                             f"for the {preset.name} mechanism use CartPoleLagrangianEnv (or "
                             "gymnasium's SyncVectorEnv of it)")
        one = CartPoleLagrangianEnv.__new__(CartPoleLagrangianEnv)
        one._configure(preset, dt, control_dt, integrator, sensor, episode, render_mode,
                       plants=n)
        self._one = one
        self.num_envs = n
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=one.metadata["render_fps"])
        self.single_action_space = one.action_space
        self.single_observation_space = one.observation_space
        self.action_space = batch_space(one.action_space, n)
        self.observation_space = batch_space(one.observation_space, n)
        sim = one.simulator
        self._args = sim.advance_arguments      # (p, friction, integrator, dt, theta_limit)
        self._clip = min(one.action_bound, sim.force_limit)
        self._S = np.zeros((n, 2, 4))
        self._acc = np.zeros((n, 2))
        self._k = np.zeros(n, dtype=np.int64)
        self._steps = np.zeros(n, dtype=np.int64)
        self._status = np.zeros(n, dtype=np.int64)
        self._force = np.zeros(n)
        self._reached = np.zeros(n, dtype=np.int64)
        self._line = DelayLine(one._delay_steps, np.zeros((n, one._ring_size, 4)))
        self._ring = self._line.ring        # written by the compiled step
        kept = one.hold if callable(one._reward) else 0      # the states a callable reads
        if n * kept > MAX_DELAY_STATES:
            raise ValueError(f"a callable reward reads the {kept} states of each plant's step: "
                             f"{n} plants make more than {MAX_DELAY_STATES} states; use fewer "
                             "plants or a shorter control_dt, or reward='paper'/'alive'")
        self._states = np.zeros((n, kept, 4))
        self._done = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._rngs = [None] * n
        self._started = False
        self.parallel = parallel
        p, friction, integrator, dt, theta_limit = self._args
        inf = math.inf
        self._limits = (self._clip,
                        inf if one.x_threshold is None else one.x_threshold,
                        inf if one.theta_threshold is None else one.theta_threshold,
                        one.max_episode_steps, one._reward == "alive")
        flags = np.zeros(n, dtype=bool)
        self._kernel = compiled_entry(
            _env_step_parallel if parallel else _env_step_serial, self._S, self._acc,
            self._k, self._steps, self._force, self._done, self._force, np.zeros(n), flags,
            flags, self._status, self._reached, self._ring, self._states, p, friction,
            integrator, dt, theta_limit, one.hold, *self._limits, 1)

    # -- description ---------------------------------------------------------------------
    @property
    def single_env(self) -> CartPoleLagrangianEnv:
        """A :class:`CartPoleLagrangianEnv` with this env's options (its settings and
        spaces; it is never stepped)."""
        return self._one

    @property
    def states(self) -> np.ndarray:
        """A copy of the true plant states, shape ``(num_envs, 4)``."""
        return self._S[:, 0].copy()

    # -- the VectorEnv API ---------------------------------------------------------------
    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every sub-env (or those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int, sequence of int/None, or None
            ``seed``: sub-env ``i`` is seeded ``seed + i``; a sequence gives one seed (or
            ``None``) per sub-env; ``None`` keeps each sub-env's generator.
        options : dict or None
            ``"state"``: the initial state, shape ``(4,)`` for all or ``(num_envs, 4)``;
            without it each sub-env draws its own (as :meth:`CartPoleLagrangianEnv.reset`).
            ``"reset_mask"``: a bool array ``(num_envs,)``, the sub-envs to reset.

        Returns
        -------
        observations : ndarray (num_envs, n)
        info : dict
            ``state`` ``(num_envs, 4)``, ``t`` ``(num_envs,)``.
        """
        n = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=None if seed is None else int(seed))
            seeds = [None] * n if seed is None else [int(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple)) and len(seed) == n:
            seeds = list(seed)
        else:
            raise ValueError(f"seed must be None, an integer or {n} seeds, got {seed!r}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = self._all
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_
                  and mask.shape == (n,) and mask.any()):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) "
                             f"with at least one True, got {mask!r}")
        elif not self._started and not mask.all():
            raise RuntimeError("reset every sub-env (no reset_mask) before a partial reset")
        s0 = None
        if "state" in options:
            given = real_array("options['state']", options["state"])
            rows = given.reshape(1, -1) if given.ndim == 1 else given
            if rows.ndim != 2 or rows.shape[0] not in (1, n):
                raise ValueError(f"options['state'] must have shape (4,) or ({n}, 4), got "
                                 f"shape {given.shape}")
            s0 = np.array([check_state("options['state']", r) for r in rows])
            s0 = np.broadcast_to(s0, (n, 4))
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            self._reset_one(i, None if s0 is None else s0[i])
        self._done[mask] = False
        self._started = True
        return self._observe(), {"state": self._S[:, 0].copy(), "t": self._k * self._args[3]}

    def step(self, actions):
        """Hold each sub-env's action for ``control_dt``; reset the sub-envs that ended at
        the previous step instead (their action is ignored).

        Parameters
        ----------
        actions : array_like, shape (num_envs, 1) or (num_envs,)
            Force commands (N), finite; clipped to the action bound.

        Returns
        -------
        observations, rewards, terminations, truncations, info
            Arrays over the sub-envs (see the class notes for ``info``).

        Raises
        ------
        ValueError, TypeError
            For bad ``actions`` (before any plant moves), or a ``reward`` callable returning
            anything but a finite real number.
        RuntimeError
            Before the first :meth:`reset`.
        """
        n, one = self.num_envs, self._one
        if type(actions) is np.ndarray and actions.dtype == np.float64:
            a = actions
        else:
            a = real_array("actions", actions, "force commands in N, shape (num_envs, 1)")
        if a.shape != (n, 1) and a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1) or ({n},), got shape "
                             f"{np.shape(actions)}")
        a = np.ascontiguousarray(a.reshape(n))      # the compiled entry reads it as C-ordered
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a[~np.isfinite(a)][0]!r} at index "
                             f"{int(np.flatnonzero(~np.isfinite(a))[0])}")
        if not self._started:
            raise RuntimeError("call reset() before step()")
        resetting = self._done
        if resetting.any():
            resetting = resetting.copy()
            for i in np.flatnonzero(resetting):
                self._reset_one(i, None)
        else:
            resetting = None
        rewards = np.empty(n)
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        p, friction, integrator, dt, theta_limit = self._args
        self._kernel(self._S, self._acc, self._k, self._steps, a, self._done, self._force,
                     rewards, terminated, truncated, self._status, self._reached, self._ring,
                     self._states, p, friction, integrator, dt, theta_limit, one.hold,
                     *self._limits, 4 * numba.get_num_threads() if self.parallel else 1)
        if callable(one._reward):
            for i in range(n) if resetting is None else np.flatnonzero(~resetting):
                rewards[i] = check_real("reward(states, force)", one._reward(
                    self._states[i, :self._reached[i]].copy(), float(self._force[i])))
        S0 = self._S[:, 0]
        status = self._status
        info = {"state": S0.copy(), "t": self._k * dt, "force": self._force.copy(),
                "status": status.copy()}
        return self._observe(), rewards, terminated, truncated, info

    def render(self):
        """One picture per plant (``render_mode="rgb_array"``), else ``None``.

        Returns
        -------
        tuple of ndarray (200, 320, 3) uint8, or None
        """
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._one._draw(s, f) for s, f in zip(self._S[:, 0], self._force))

    # -- helpers -------------------------------------------------------------------------
    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i] = seeding.np_random()[0]
        return self._rngs[i]

    def _reset_one(self, i: int, s0) -> None:
        """Sub-env ``i`` as :meth:`CartPoleLagrangianEnv.reset` leaves its env."""
        if s0 is None:
            noise = self._one.reset_noise
            s0 = self._rng(i).uniform(-noise, noise)
        self._S[i, 0] = s0
        self._acc[i] = 0.0
        self._k[i] = 0
        self._steps[i] = 0
        self._status[i] = STATUS_COMPLETED
        self._force[i] = 0.0
        self._ring[i, 0] = s0

    def _observe(self) -> np.ndarray:
        one = self._one
        S0 = self._S[:, 0]
        if one._delay_steps:
            S0 = self._ring[np.arange(self.num_envs), self._line.row(self._k)]
        if one._passthrough:
            return S0.copy()
        dt = self._args[3]
        out = np.empty((self.num_envs, len(one._index)))
        for i in range(self.num_envs):
            y = one.sensor.measure(int(self._k[i]) * dt, S0[i], self._rng(i))
            out[i] = np.array(y, dtype=np.float64)[one._index]
        return out


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point="plant.env:CartPoleLagrangianEnv",
                 vector_entry_point="plant.env:CartPoleLagrangianVectorEnv")
