"""Any observation -> action policy as a controller: :class:`PolicyController`.

A policy trained on :mod:`plant.env` (or written by hand) runs wherever a controller runs:
:func:`analysis.simulate`, :func:`analysis.experiments.compare.compare` (through
:class:`PolicyFactory`, which pickles) and the report. Two shapes of policy are accepted:

* a callable ``policy(obs) -> action``;
* an object with ``predict(obs, deterministic=True) -> (action, state)``, as
  Stable-Baselines3 agents have (the first element is taken).

The observation is the measured state in the env's layout: all four entries
``[x, x_dot, theta, theta_dot]`` by default, or only the entries named by ``reads`` (in state
order), which is what :class:`plant.env.CartPoleLagrangianEnv` gives under a partial sensor
such as :data:`plant.ENCODERS`. The action is a force (N) times ``action_scale``.
"""
from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from plant.sensors import STATE_NAMES, Sensor, plant_state_names, state_names
from plant.validation import check_bool, check_number, check_positive, real_array

__all__ = ["PolicyController", "PolicyFactory"]


def _reads(reads, plant=None) -> tuple:
    """``reads`` (names, or a Sensor's outputs) as a tuple of state names of ``plant`` (the
    cart-pole's without one) in state order."""
    names = STATE_NAMES if plant is None else plant_state_names(plant)
    if reads is None:
        return names
    if isinstance(reads, Sensor):
        return tuple(reads.outputs if plant is None else reads.on(plant).outputs)
    if isinstance(reads, str) or not hasattr(reads, "__iter__"):
        raise TypeError(f"reads must be a sequence of names from {names} or a "
                        f"plant.Sensor, got {reads!r}")
    return state_names("reads", reads, states=names)


class PolicyController:
    """A policy ``obs -> action`` behind the :class:`controllers.Controller` interface.

    Parameters
    ----------
    policy : callable or object with ``predict``
        ``policy(obs)``, or ``policy.predict(obs, deterministic=...)`` returning
        ``(action, state)`` (Stable-Baselines3); the action is a number or an array of one.
    dt : float or None
        Sample time (s): the harness calls the policy every ``dt`` and holds the force (use
        the env's ``control_dt`` for a policy trained on the env); ``None``: every plant step.
    reads : sequence of str, Sensor or None
        The observed state entries, in state order (``None``: the full state). A Sensor
        stands for its outputs, e.g. ``reads=plant.ENCODERS`` for ``("x", "theta")``.
    plant : CartPole, Mechanism or None
        The plant whose state names ``reads`` are among and whose state the observation is
        taken from (only its ``state_names`` are kept); ``None``: the cart-pole.
    action_scale : float
        Force (N) per unit of action (> 0), for a policy whose actions are normalised.
    deterministic : bool
        Passed to ``predict``.
    name : str or None
        A label for tables (default: the policy's type).

    Attributes
    ----------
    reads : tuple of str
        What the controller reads (the convention of :mod:`plant.sensors`).

    See Also
    --------
    PolicyFactory : a picklable factory of it
    Controller : the protocol it implements

    Notes
    -----
    ``last_info`` holds ``action``, the policy's raw output. A non-finite action is returned
    as it is, and the harness stops the run, marked not completed. An action that is not a
    number (``None``, a string, a bool) is a ``TypeError``, one too large for a float (an
    integer such as ``10**400``) a ``ValueError``.

    Examples
    --------
    >>> ctrl = PolicyController(lambda obs: [-100.0 * obs[1]], dt=0.01, reads=("x", "theta"))
    >>> ctrl(0.0, [0.0, 0.0, 0.1, 0.0])
    -10.0
    """

    def __init__(self, policy, dt: float | None = None, *, reads=None,
                 action_scale: float = 1.0, deterministic: bool = True, name=None,
                 plant=None):
        predict = getattr(policy, "predict", None)
        if callable(predict):
            self._predict = True
        elif callable(policy):
            self._predict = False
        else:
            raise TypeError("policy must be a callable policy(obs) -> action or have "
                            f"predict(obs, deterministic=True); got {type(policy).__name__}")
        self.policy = policy
        self._dt = None if dt is None else check_positive("dt", dt)
        names = STATE_NAMES if plant is None else plant_state_names(plant)
        self.reads = _reads(reads, plant)
        self._index = [names.index(n) for n in self.reads]
        self._n = len(names)
        self._full = len(self._index) == self._n
        self.action_scale = check_positive("action_scale", action_scale)
        self.deterministic = check_bool("deterministic", deterministic)
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a string, got {type(name).__name__}")
        self.name = name or type(policy).__name__
        self._info = {"action": 0.0}
        self._info_view = MappingProxyType(self._info)

    @property
    def dt(self) -> float | None:
        """Sample time (s), ``None`` for every plant step."""
        return self._dt

    @property
    def last_info(self):
        """Read-only mapping: ``action``, the policy's last output."""
        return self._info_view

    def observation(self, s) -> np.ndarray:
        """The policy's observation of the measured state ``s`` (a new float64 array).

        Parameters
        ----------
        s : array_like, shape (4,) or (n,)
            The measurement in the state's layout (NaN where not measured).
        """
        n = self._n
        s = s.copy() if s.__class__ is np.ndarray and s.dtype == np.float64 else \
            real_array("s", s, f"a state vector of {n} numbers")
        if s.shape != (n,):
            raise ValueError(f"s must be a state vector of {n} numbers, got shape {s.shape}")
        return s if self._full else s[self._index]

    def __call__(self, t: float, s) -> float:
        obs = self.observation(s)
        out = (self.policy.predict(obs, deterministic=self.deterministic) if self._predict
               else self.policy(obs))
        if self._predict and isinstance(out, tuple):
            out = out[0]
        if isinstance(out, (np.ndarray, list, tuple)):
            a = real_array("policy action", out, "a number or an array of one")
            if a.size != 1:
                raise TypeError(f"policy must return one action (a force), got shape "
                                f"{a.shape}")
            act = float(a.reshape(-1)[0])
        else:       # None, a string or a bool is a TypeError; 10**400 a ValueError
            act = check_number("policy", out, "return a number or an array of one")
        self._info["action"] = act
        return act * self.action_scale if math.isfinite(act) else act

    def reset(self) -> None:
        """Call the policy's own ``reset()`` if it has one (a stateful policy)."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()
        self._info["action"] = 0.0

    def __repr__(self) -> str:
        reads = "" if self._full else f", reads={self.reads}"
        return f"PolicyController({self.name}, dt={self._dt!r}{reads})"


class PolicyFactory:
    """A picklable factory ``factory(plant, dt=None) -> PolicyController`` for
    :func:`analysis.experiments.compare.compare` (which runs pairs in worker processes).

    Parameters
    ----------
    policy : callable or object with ``predict``
        As for :class:`PolicyController`; it must pickle (a module-level function or an
        object) when compare runs in processes.
    dt : float or None
        The policy's sample time, used when the scenario does not set ``controller_dt``.
    **options
        Further :class:`PolicyController` options (``reads``, ``action_scale``, ...).

    See Also
    --------
    PolicyController : the controller it makes

    Notes
    -----
    A policy is not designed per scenario: the plant only names the states the observation
    is taken from (a plant with ``state_names``; the cart-pole's otherwise). A scenario's
    ``controller_dt`` replaces ``dt``.
    """

    def __init__(self, policy, dt: float | None = None, **options):
        PolicyController(policy, dt, **options)          # validate now, not per pair
        self.policy, self.dt, self.options = policy, dt, dict(options)

    def __call__(self, plant=None, dt=None) -> PolicyController:
        options = dict(self.options)
        if plant is not None and hasattr(plant, "state_names") and "plant" not in options:
            options["plant"] = plant
        return PolicyController(self.policy, self.dt if dt is None else dt, **options)
