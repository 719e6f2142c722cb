"""The plant's own stepping object, :class:`Simulator` (``reset(s0)``, ``step(u) -> s``), and
the stages of the closed loop around it.

The closed loop, stage by stage, each written once here or in :mod:`plant.sensors` and read
by every loop (the rollout harness :func:`analysis.simulate`, the Gymnasium env
:mod:`plant.env`, a :class:`Simulator` driven by hand):

1. the sensor: :meth:`plant.Sensor.measure` (noise, bias, quantisation, outputs) on the
   state of :class:`plant.sensors.DelayLine` (the measurement delay);
2. the zero-order hold: a command is held for :func:`hold_steps` plant steps;
3. the compute delay: :class:`CommandQueue` applies each command whole plant steps after
   its sample, in order;
4. the saturation: :meth:`Simulator.saturate` (the force limit);
5. the disturbance: an external force added to the saturated one for a step;
6. the plant step and the divergence check: :func:`advance` (status codes
   :data:`STATUS_MESSAGES`).

The fused batch kernel (:mod:`analysis.simulation.fused`) and the vector env's kernel keep a
compiled copy of the stages they run; tests hold each equal to these to the bit.

Everything that advances the nonlinear plant in time goes through :func:`advance`, the one
compiled step of the generic path: the rollout harness (:func:`analysis.simulate`), the
Gymnasium environment (:mod:`plant.env`) and system identification drive it. The fused batch
kernels of :mod:`analysis.simulation.batch` keep their own compiled loop around the same
:data:`plant.dynamics.step_kernel`.

A step applies the actuator's saturation (``params.force_limit``, and in any case
``+-MAGNITUDE_LIMIT``), adds an optional external force, and integrates one ``dt`` with the
chosen scheme. The paper's scheme needs the previous step's accelerations: they are part of
the simulator's state, cleared by :meth:`Simulator.reset`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

from plant import dynamics as _dynamics
from plant import validation as _validation
from plant._kernel_cache import invalidate_stale
from plant.dynamics import INTEGRATOR_CODES, INTEGRATORS, step_kernel
from plant.mechanisms.lagrangian import MECHANISM_INTEGRATORS, Mechanism
from plant.model import CartPole
from plant.validation import MAGNITUDE_LIMIT, check_choice, check_positive, check_real, check_state

#: ``Loop(compute_delay="measured")``: each command's latency is the controller's own report.
MEASURED = "measured"
from plant.model import check_plant

__all__ = ["Simulator", "Loop", "CommandQueue", "hold_steps", "MEASURED", "advance", "advance_packed", "compiled_entry", "STATUS_MESSAGES",
           "STATUS_COMPLETED", "STATUS_NONFINITE",
           "STATUS_THETA_LIMIT", "STATUS_BAD_FORCE"]

#: Status of a run (or of a simulator) that has not diverged.
STATUS_COMPLETED = 0
#: The state became non-finite or left ``+-MAGNITUDE_LIMIT``.
STATUS_NONFINITE = 1
#: ``|theta|`` exceeded the run's ``theta_limit``.
STATUS_THETA_LIMIT = 2
#: The controller returned a non-finite force (set by the harness, never by a step).
STATUS_BAD_FORCE = 3

STATUS_MESSAGES = {
    STATUS_COMPLETED: "completed",
    STATUS_NONFINITE: "diverged: the state became non-finite (or left +-1e150)",
    STATUS_THETA_LIMIT: "diverged: |theta| exceeded theta_limit",
    STATUS_BAD_FORCE: "stopped: the controller returned a non-finite force",
}

_MAG = MAGNITUDE_LIMIT


@numba.njit(cache=True, nogil=True)
def advance(S, k, acc, u, p, friction, integrator, dt, theta_limit):
    """Step from ``S[k]`` to ``S[k+1]`` in place; return :data:`STATUS_COMPLETED` (0), or
    :data:`STATUS_NONFINITE` (1) or :data:`STATUS_THETA_LIMIT` (2).

    ``acc`` holds the previous step's accelerations (the paper's scheme reads them) and is
    updated in place; ``p`` is :meth:`plant.PlantParams.kernel_args` as an array and ``u`` the
    net force on the cart before friction (already saturated).
    """
    pt = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10])
    x, xd, th, thd, acc[0], acc[1] = step_kernel(S[k, 0], S[k, 1], S[k, 2], S[k, 3], acc[0],
                                                 acc[1], u, pt, friction, integrator, dt)
    S[k + 1, 0] = x
    S[k + 1, 1] = xd
    S[k + 1, 2] = th
    S[k + 1, 3] = thd
    if not (abs(x) <= _MAG and abs(xd) <= _MAG and abs(th) <= _MAG and abs(thd) <= _MAG):
        return 1        # non-finite, or beyond MAGNITUDE_LIMIT (NaN fails every comparison)
    if abs(th) > theta_limit:
        return 2
    return 0


@numba.njit(cache=True, nogil=True)
def advance_packed(S, k, u, c):
    """:func:`advance` with its other arguments packed in one float vector ``c``:
    ``[acc (2), p (11), friction, integrator, dt, theta_limit]`` (``acc`` updated in place
    there; see :meth:`Simulator.packed_arguments`). Fewer arguments to hand over per call
    from Python, the same step."""
    return advance(S, k, c[0:2], u, c[2:13], int(c[13]), int(c[14]), c[15], c[16])


# advance inlines the physics: recompile when its source changes
invalidate_stale("plant.simulator", [advance, advance_packed],
                 [__file__, _dynamics.__file__, _validation.__file__])


def compiled_entry(dispatcher, *example):
    """The compiled entry of a numba ``dispatcher`` for arguments typed as ``example``: a
    callable that skips the dispatcher's per-call type resolution (a few microseconds, which
    count in a loop that calls it once per plant step). The caller must pass arguments of
    exactly those types (float64 C-contiguous arrays, ints and floats as in ``example``);
    the dispatcher itself is returned where numba offers no such entry.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
    *example
        Arguments of the types the caller will pass.
    """
    try:
        sig = tuple(numba.typeof(a) for a in example)
        if sig not in dispatcher.overloads:
            dispatcher.compile(sig)
        entry = dispatcher.overloads[sig].entry_point
    except Exception:           # an interface numba may change: keep the dispatcher
        return dispatcher
    return entry if callable(entry) else dispatcher


def check_integrator(integrator) -> int:
    """The integer code of an integrator name, or a ``ValueError`` listing the names."""
    if not isinstance(integrator, str) or integrator not in INTEGRATOR_CODES:
        raise ValueError(f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}; "
                         f"got {integrator!r}")
    return INTEGRATOR_CODES[integrator]


def hold_steps(name: str, period, dt: float, most: int | None = None) -> int:
    """The zero-order hold's length: plant steps of ``dt`` per sample of ``period`` (1 for
    ``None``: a sample every plant step). ``period`` must be a whole multiple of ``dt`` (to a
    relative 1e-6), at most ``most`` of them; else a ``ValueError`` naming ``name``.

    Parameters
    ----------
    name : str
        The parameter, for the message (``"controller dt"``, ``"control_dt"``).
    period : float or None
        The sample period (s).
    dt : float
        The plant step (s), > 0.
    most : int or None
        Most plant steps per sample (``None``: no bound).
    """
    if period is None:
        return 1
    period = check_positive(name, period)
    ratio = period / dt
    if most is not None and ratio > most:
        raise ValueError(f"{name} must be at most {most} plant steps of dt={dt}, got {period}")
    r = int(round(ratio)) if math.isfinite(ratio) else 0
    if r < 1 or abs(ratio - r) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"{name} must be a whole multiple of the plant step dt={dt:g} s, got "
                         f"{period:g} s ({ratio:.6g} steps)")
    return r


@dataclass(frozen=True)
class Loop:
    """The closed loop's stages between the controller's command and the plant, and its
    stop rule: what a rollout (:func:`analysis.simulate`) runs besides the sensor (its own
    argument), the zero-order hold (the controller's ``dt``) and the saturation (the
    plant's force limit). Frozen and validated.

    Parameters
    ----------
    compute_delay : None, float or "measured"
        The computer's latency between a sample and its new force (:class:`CommandQueue`):
        ``None``, the force applies at once; a number ``L >= 0`` (s), each command applies
        ``ceil(L / dt)`` plant steps after its sample; ``"measured"`` (:data:`MEASURED`),
        ``L`` is the controller's own ``last_info["solve_time"]`` of that call.
    disturbance : callable or None
        ``disturbance(t) -> float``: an external force (N) on the cart added to the
        saturated actuator force, held over each plant step.
    theta_limit : float or None
        The divergence limit: a run stops once ``|theta|`` exceeds it (rad, > 0; ``None``:
        no limit). A non-finite state always stops it.

    Raises
    ------
    ValueError
        For a negative or non-finite compute delay, an unknown word, or a theta limit that
        is not > 0, naming the field.
    TypeError
        For a ``disturbance`` that is not callable.

    Examples
    --------
    >>> Loop(compute_delay=0.004, theta_limit=1.0)
    Loop(compute_delay=0.004, disturbance=None, theta_limit=1.0)
    """

    compute_delay: float | str | None = None
    disturbance: object = None
    theta_limit: float | None = None

    def __post_init__(self):
        lag = self.compute_delay
        if lag is not None and not (isinstance(lag, str) and lag == MEASURED):
            if isinstance(lag, str):
                raise ValueError(f"compute_delay must be None, a latency (s) >= 0 or "
                                 f"'measured', got {lag!r}")
            object.__setattr__(self, "compute_delay",
                               check_real("compute_delay", lag, low=0.0))
        if self.disturbance is not None and not callable(self.disturbance):
            raise TypeError("disturbance must be a callable disturbance(t) -> force, or None")
        if self.theta_limit is not None:
            object.__setattr__(self, "theta_limit",
                               check_positive("theta_limit", self.theta_limit,
                                              allow_inf=True))


class CommandQueue:
    """The compute-delay stage: force commands that apply whole plant steps after their
    sample, in the order they were computed (a command never overtakes an older one).

    Examples
    --------
    >>> q = CommandQueue()
    >>> q.submit(0, 3, 5.0)          # computed at step 0, applies from step 3
    >>> q.applied(2, 0.0), q.applied(3, 0.0)
    (0.0, 5.0)
    """

    __slots__ = ("_pending",)

    def __init__(self):
        self._pending = deque()

    def __bool__(self) -> bool:
        return bool(self._pending)

    def submit(self, k: int, lag: int, u: float) -> None:
        """Queue the command ``u`` computed at plant step ``k`` to apply ``lag`` steps later
        (or with the newest queued command, if that one is due later)."""
        pending = self._pending
        due = k + lag
        if pending and pending[-1][0] > due:
            due = pending[-1][0]
        pending.append((due, u))

    def applied(self, k: int, u: float) -> float:
        """The force at plant step ``k``: the newest queued command due by then, else ``u``
        (the one applied so far); the commands it passes leave the queue."""
        pending = self._pending
        while pending and pending[0][0] <= k:
            u = pending.popleft()[1]
        return u


class Simulator:
    """Advance a :class:`CartPole` (or a :class:`plant.Mechanism`) one plant step at a time.

    Parameters
    ----------
    plant : CartPole or Mechanism
        A mechanism is stepped by its compiled step (:meth:`plant.Mechanism.kernels`), its
        state as long as its :attr:`~plant.Mechanism.state_names`; the input is saturated at
        its ``force_limit`` and a ``disturbance`` adds to it (a force or torque on the
        actuated coordinate).
    dt : float
        Plant step (s), > 0.
    integrator : {"paper", "euler", "semi-implicit", "rk4"}
        ``"paper"`` is the paper's scheme (accelerations act one step late); it is the
        cart-pole's own, not offered for a mechanism.
    theta_limit : float or None
        A step that leaves ``|theta| <= theta_limit`` ends the run (status 2); ``None``: no
        limit. For a mechanism: every angle's distance from its target. A non-finite state
        (or one beyond ``+-1e150``) always ends it (status 1).

    See Also
    --------
    CartPole : the plant it steps
    Sensor : what a controller measures of it
    analysis.simulate : the closed loop that drives it

    Notes
    -----
    After a step that ends the run, :attr:`completed` is False, :attr:`message` says why and
    further steps raise ``RuntimeError`` until :meth:`reset`. A step that left the state
    non-finite does not replace :attr:`state` (the last finite state is kept).

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> sim = Simulator(CartPole(PAPER), dt=1e-3, integrator="rk4")
    >>> s = sim.reset([0.0, 0.0, 0.1, 0.0])
    >>> s = sim.step(0.0)
    >>> round(sim.t, 6)
    0.001
    """

    def __init__(self, plant, dt: float = 1e-3, integrator: str = "paper", *,
                 theta_limit: float | None = None):
        self._mechanism = isinstance(plant, Mechanism)
        if self._mechanism:
            check_choice("integrator", integrator, MECHANISM_INTEGRATORS)
        else:
            check_plant(plant)
        self._plant = plant
        self._dt = check_positive("dt", dt)
        self._integrator = integrator
        self._icode = check_integrator(integrator)
        self._theta_limit = (math.inf if theta_limit is None
                             else check_positive("theta_limit", theta_limit, allow_inf=True))
        p = plant.params
        if self._mechanism:
            self._args = tuple(p.vector())
            self._fcode = 0
            self._flim = min(plant.force_limit, MAGNITUDE_LIMIT)
            self._kernel = plant.kernels(integrator).step
            self._angles = np.array([plant.state_index(a) for a in plant.angles], dtype=int)
            self._target_angles = plant.target[self._angles]
            self._angle_names = tuple(plant.angles)
            self._n = plant.n_states
        else:
            self._args = np.array(p.kernel_args())
            self._fcode = p.friction_code
            self._flim = min(p.force_limit, MAGNITUDE_LIMIT)
            self._n = 4
        self._S = np.zeros((2, self._n))
        self._acc = np.zeros(2)
        self._k = 0
        self._status = STATUS_COMPLETED
        self._u = 0.0
        self._crossed = ""          # the angle whose limit the last mechanism step crossed

    # -- read-only description ---------------------------------------------------------
    @property
    def plant(self) -> CartPole:
        """The simulated plant."""
        return self._plant

    @property
    def dt(self) -> float:
        """The plant step (s)."""
        return self._dt

    @property
    def integrator(self) -> str:
        """The integrator's name."""
        return self._integrator

    @property
    def force_limit(self) -> float:
        """The actuator's saturation (N) a step applies."""
        return self._flim

    def _cart_pole_only(self, what: str) -> None:
        if self._mechanism:
            raise ValueError(f"{what}: the compiled cart-pole step runs a CartPole only; "
                             f"step a {self._plant.name} mechanism with Simulator.step")

    def _advance_mechanism(self, u: float) -> int:
        """One compiled mechanism step from ``S[0]`` into ``S[1]``; the status."""
        S = self._S
        self._kernel(S[0], u, self._args, self._dt, S[1])
        if not np.all(np.abs(S[1]) <= _MAG):
            return STATUS_NONFINITE
        if self._angles.size:
            dev = np.abs(S[1, self._angles] - self._target_angles)
            worst = int(np.argmax(dev))
            if dev[worst] > self._theta_limit:
                self._crossed = self._angle_names[worst]
                return STATUS_THETA_LIMIT
        return STATUS_COMPLETED

    def describe(self, status: int) -> str:
        """The words of a run-ending ``status`` on this plant: :data:`STATUS_MESSAGES`'s,
        except that on a mechanism the angle limit names the angle that crossed it in the
        last step (``"diverged: |theta2 - target| exceeded theta_limit"``).

        Parameters
        ----------
        status : int
            A code of :data:`STATUS_MESSAGES`.
        """
        if status == STATUS_THETA_LIMIT and self._mechanism and self._crossed:
            return f"diverged: |{self._crossed} - target| exceeded theta_limit"
        return STATUS_MESSAGES[status]

    @property
    def advance_arguments(self) -> tuple:
        """``(p, friction, integrator, dt, theta_limit)``: the arguments after
        ``(S, k, acc, u)`` with which :meth:`step` calls :func:`advance`. A loop that keeps
        its own history array (the rollout harness) calls ``advance(S, k, acc, u, *args)``
        with them, so that it steps the plant exactly as this simulator does."""
        self._cart_pole_only("advance_arguments")
        return self._args, self._fcode, self._icode, self._dt, self._theta_limit

    def packed_arguments(self) -> np.ndarray:
        """A fresh vector ``c`` for :func:`advance_packed` (``advance_packed(S, k, u, c)``
        steps as :meth:`step` does), its accelerations cleared (a run's start)."""
        self._cart_pole_only("packed_arguments")
        return np.concatenate([np.zeros(2), self._args,
                               [float(self._fcode), float(self._icode), self._dt,
                                self._theta_limit]])

    # -- the run so far ----------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """A copy of the current state ``[x, x_dot, theta, theta_dot]`` (a mechanism's:
        in the order of its ``state_names``)."""
        return self._S[0].copy()

    @property
    def t(self) -> float:
        """Time of the current state (s): steps taken since :meth:`reset` times ``dt``."""
        return self._k * self._dt

    @property
    def steps(self) -> int:
        """Steps taken since :meth:`reset`."""
        return self._k

    @property
    def applied_force(self) -> float:
        """The saturated actuator force (N) of the last step."""
        return self._u

    @property
    def status(self) -> int:
        """0 while the run goes on; else a code of :data:`STATUS_MESSAGES`."""
        return self._status

    @property
    def completed(self) -> bool:
        """True while no step has diverged."""
        return self._status == STATUS_COMPLETED

    @property
    def message(self) -> str:
        """Why the run ended, or ``"completed"``."""
        msg = self.describe(self._status)
        return msg if self.completed else f"{msg} at t = {self._k * self._dt:.6g} s"

    # -- stepping ----------------------------------------------------------------------
    def reset(self, s0) -> np.ndarray:
        """Start a run from ``s0`` (shape (4,), or a mechanism's state); clear the
        remembered accelerations. Returns a copy of the state."""
        self._S[0] = check_state("s0", s0, self._n)
        self._acc[:] = 0.0
        self._k = 0
        self._status = STATUS_COMPLETED
        self._u = 0.0
        self._crossed = ""
        return self._S[0].copy()

    def saturate(self, u: float) -> float:
        """The force the actuator applies for a command ``u`` (finite)."""
        return min(max(u, -self._flim), self._flim)

    def step(self, u, disturbance: float = 0.0) -> np.ndarray:
        """Apply the force command ``u`` (N; saturated at the force limit) plus an external
        ``disturbance`` force (N) for one step; return a copy of the new state.

        Raises
        ------
        ValueError
            For a non-finite ``u`` or ``disturbance``.
        RuntimeError
            When the run has already ended (see :attr:`completed`).
        """
        if self._status:
            raise RuntimeError(f"the simulator's run has ended ({self.message}); call "
                               "reset(s0) to start another")
        u = check_real("u", u)
        d = check_real("disturbance", disturbance)
        self._u = self.saturate(u)
        S = self._S
        if self._mechanism:
            status = self._advance_mechanism(self._u + d)
        else:
            status = advance(S, 0, self._acc, self._u + d, self._args, self._fcode,
                             self._icode, self._dt, self._theta_limit)
        self._status = status
        if status == STATUS_NONFINITE:
            return S[0].copy()
        self._k += 1
        S[0] = S[1]
        return S[0].copy()
