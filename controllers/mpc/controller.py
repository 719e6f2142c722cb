"""Nonlinear model predictive control on the plant's own CasADi model.

Optimal control problem (multiple shooting, ``casadi.SX``), solved at every sample::

    min  sum_{k<N} (s_k - r)' Q (s_k - r) + R F_k^2  +  (s_N - r)' P (s_N - r)
    s.t. s_0 = s_measured,   s_{k+1} = Phi(s_k, F_k),   |F_k| <= F_max
         [|x| <= x_max - margin at every node and every integrator substep]
         [|F_k - F_{k-1}| <= du_max dt]

with ``r = [x_ref, 0, 0, 0]``. ``Phi`` is ``substeps`` steps of the plant's own RK4
(:meth:`plant.CartPole.casadi_step`, the same source as the compiled rollout step) on its
*frictionless* part (:func:`plant.linearization.frictionless`: dry friction removed, viscous ``b``
kept).

Any plant of the plant protocol is taken the same way: a :class:`plant.Mechanism`'s state
has ``n_states`` entries, ``Phi`` is its own :meth:`~plant.Mechanism.casadi_step` (the step its
compiled code is generated from; its dissipation is smooth, so there is no dry friction to
invert and ``F`` is its input), ``r`` is its ``target`` with ``x_ref`` added on its track
coordinate (the actuated coordinate if it is a position, else its first position; a
mechanism of angles only takes neither ``x_ref`` nor ``x_max``), every angle of the
measurement is wrapped to within half a turn of its target, the default weights come from the
plant's own scales (:func:`controllers.lqr.default_weights`) and the force bound is the plant's
own limit (:func:`default_force_limit`: none when the plant has none). The decision variable is
the *net* force ``F`` on the cart; the dry friction is inverted exactly afterwards
(:mod:`controllers.friction`: ``u = F + c sign(F)`` for the paper's dead zone), so ``F_max =
force_limit - c`` keeps ``|u| <= force_limit`` (``F_max = inf``, no bound, on a plant without a
limit). ``P`` is the discrete Riccati solution (python-control ``dlqr`` on the ZOH
discretisation of the linearisation), so near upright with inactive constraints the first move
is the discrete LQR law with the same ``Q``, ``R``, ``dt``.

The NLP is built once in ``__init__``; each call sets the measured state (its angle wrapped to
``[-pi, pi)`` about the target), ``x_ref`` and the previous force as parameters and warm-starts from the
previous solution shifted one sample (primal and both multipliers; the new last stage is the
LQR law applied to the old last state).
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca
import numpy as np

from plant import discretize, linearize
from plant.disturbances import FrozenDict
from plant.validation import (check_bool, check_choice, check_int, check_options, check_positive,
                              check_real, check_state)
from plant.mechanisms.lagrangian import Mechanism
from plant.model import CartPole, check_plant
from plant.params import PlantParams
from plant.linearization import frictionless

from controllers.mpc import codegen as _codegen
from controllers.mpc.nlp import NlpSolvers, _DeadlineCallback
from controllers.mpc.rti import RealTimeIteration
from controllers.friction import FrictionCompensation
from controllers.lqr import _check_q, _check_r, default_weights, plant_scales
from controllers.pid import wrap_angle

SOLVERS = ("sqp", "ipopt", "rti")
#: Default prediction horizon (steps) and step (s): a 1 s window.
DEFAULT_HORIZON = 20
DEFAULT_DT = 0.05
INFO_KEYS = ("solver_status", "iterations", "solve_time", "feedback_time", "cost", "net_force",
             "deadline_missed")
#: ``last_info["solver_status"]`` codes.
STATUS_SOLVED, STATUS_SHIFTED, STATUS_LQR = 0, 1, 2
#: The longest integrator substep (s) of the default ``substeps`` (RK4 local error
#: ~(w h)^5 / 120 ~ 1e-7 at the pendulum frequency w = sqrt((M+m) g / (M l)) = 4.4 rad/s).
MAX_SUBSTEP = 0.025
#: Bounds of the NLP's size: samples in the horizon, RK4 steps per sample and their product.
MAX_HORIZON, MAX_SUBSTEPS, MAX_MODEL_STEPS = 1000, 100, 5000
#: Most iterations of ``max_iter``, ``qp_max_iter`` and ``retry``.
MAX_ITER = 100_000
#: Default track margin (m): the position constraint is tightened by it, so that the plant,
#: stepped at 1 ms between the prediction's substeps (h <= 25 ms), stays inside ``x_max``:
#: between two constrained points the cart overshoots by up to a h^2 / 8 (3.9 mm at the
#: actuator's 50 m/s^2 on the paper's 10 kg), so 1 cm leaves a margin (tests/test_mpc.py
#: checks that the simulated cart stays on the track).
DEFAULT_MARGIN = 0.01
#: With a ``deadline``, the SQP's QP solver (``qrqp``) stops after this many active-set
#: iterations: the deadline is checked between SQP iterations, and one QP from a poor guess
#: can take 1000 iterations (130 ms for the default problem on a 2020s laptop core), while a
#: warm-started one needs a few; 50 bound a QP at about 7 ms there.
DEADLINE_QP_ITER = 50


def default_force_limit(plant) -> float:
    """Force bound the MPC plans with unless its settings give one: the plant's own
    ``force_limit``, ``inf`` when the plant has none (the plan's force is then unbounded).

    So the MPC plans within the actuator that every other controller of a comparison drives
    (the plant's limit saturates every command, :mod:`analysis.experiments.lineup`): an MPC
    held to a bound the plant does not have would be ranked against controllers with a
    stronger actuator. The unbounded problem is well posed (the force weight ``R > 0`` keeps
    the objective strictly convex in the forces): IPOPT and ``qrqp`` (the SQP's and the RTI's
    QPs) take infinite bounds, and CasADi folds the infinite clips of the LQR guess and of
    the shifted last stage away, in generated code too. Checked on CTMS (5 s at 100 Hz from
    0.1 and 0.6 rad: every SQP, IPOPT and RTI sample solved, with and without generated
    code) and on the library mechanisms (the line-up's MPCs balance each, as before); so
    the other equal condition, one finite limit imposed on every controller, is not needed.
    One start needed care: from hanging, the unbounded LQR law rolled out as the cold
    start's guess runs off to non-finite states, so the guess is then that law saturated at
    the plant's input scale (:func:`controllers.lqr.plant_scales`; only the guess, the plan
    stays unbounded), and the swing-up settings (:data:`SWINGUP_OPTIONS`) swing CTMS up. A
    tighter actuator is ``MPCSettings(force_limit=...)``; the report states each
    controller's bound.

    Parameters
    ----------
    plant : CartPole or PlantParams or Mechanism
        Any of the three; its ``force_limit`` (N, > 0, may be ``inf``) is read.

    Returns
    -------
    float
        ``plant.force_limit``, possibly ``inf``.

    Examples
    --------
    >>> from plant import CTMS, PAPER
    >>> default_force_limit(PAPER), default_force_limit(CTMS)
    (500.0, inf)
    """
    if not isinstance(plant, (PlantParams, CartPole, Mechanism)):
        raise TypeError(f"plant must be a PlantParams, CartPole or Mechanism, got "
                        f"{type(plant).__name__}")
    return float(plant.force_limit)


@dataclass(frozen=True)
class MPCSettings:
    """How an :class:`MPC` solves its problem: the solver, its iterations and time budget,
    and the force and track limits beside the weights (frozen; validated when made, so a bad
    value is refused before any NLP is built).

    Attributes
    ----------
    du_max : float or None
        Limit on the rate of the net force (N/s), ``|F_k - F_{k-1}| <= du_max dt`` (the
        first against the previous call's force); ``None``: none.
    solver : {"sqp", "ipopt", "rti"}
        ``"sqp"``: CasADi ``sqpmethod`` with the ``qrqp`` QP solver and the exact Hessian,
        iterated to convergence. ``"ipopt"``: IPOPT (reference). ``"rti"``: real-time
        iteration, one Gauss-Newton SQP step per sample, split into a preparation phase (run
        after the previous call, before the measurement is known) and a feedback phase (one
        QP when the state arrives).
    codegen : bool
        Generate C code for the solver's functions (``"sqp"``: the NLP's derivatives, loaded
        by ``sqpmethod``; ``"rti"``: the per-call function that expands, shifts and prepares,
        the preparation alone and the QP solver, :mod:`controllers.mpc.rti`), compile it
        with the system C compiler into a cache (:mod:`plant._codegen`) keyed by a hash
        of the problem, and reuse it in later processes. Not available for ``"ipopt"``.
    substeps : int or None
        RK4 steps per sample in the prediction model, in 1..:data:`MAX_SUBSTEPS`; default
        ``ceil(dt / 0.025)`` (substeps of at most 25 ms: 2 for the default 50 ms sample).
        ``horizon * substeps`` is at most :data:`MAX_MODEL_STEPS`.
    max_iter : int or None
        Iteration limit of ``"sqp"`` (default 30; warm-started solves take 1-3) and
        ``"ipopt"`` (default 200; the retry of a failed SQP solve: ``retry``); ``"rti"`` does
        one iteration by design.
    force_limit : float or None
        Actuator bound (N), finite; default :func:`default_force_limit` (the plant's limit,
        none when the plant has none). The net force is bounded by it minus ``c``. A bound
        tighter than the plant's is an MPC with a weaker actuator than the plant's other
        controllers drive (the report states each controller's bound).
    margin : float or None
        Tightening of the track limit (m, >= 0), default :data:`DEFAULT_MARGIN`.
    retry : bool or int
        ``"sqp"`` only: when an SQP solve fails, solve the same NLP from the same guess with
        IPOPT (built on first use), with at most 50 iterations (``True``) or the given number.
        The exact-Hessian SQP is fast near its solution but its QPs can fail from a poor
        guess far from upright (e.g. a cold start against the track limit); IPOPT is slower
        and robust there. ``iterations`` then counts both. ``False``: no retry.
    solver_options : dict or None
        Extra options merged into the CasADi solver's (e.g. tolerances); an option CasADi
        does not know is a ``ValueError`` with CasADi's error as its cause.
    offset_free : bool
        Offset-free MPC (``"sqp"`` and ``"ipopt"``): the controller is handed ``[x, x_dot,
        theta, theta_dot, d]`` (a mechanism's state and ``d``), with ``d`` an estimate of a
        constant force (N) acting on the cart (a mechanism's actuated coordinate) beside the
        actuator (e.g. from :class:`controllers.ExtendedKalmanFilter` with
        ``disturbance=True``; :class:`controllers.OffsetFreeMPC` composes the two). ``d`` is a
        parameter of the NLP: the prediction steps the plant's own model under ``F_k + d``,
        and the force is weighted about its steady-state target, ``R (F_k + d)^2``, so that a
        constant ``d`` leaves no steady-state error. ``d`` acts before the dry friction (as
        the harness adds a disturbance), so the dead zone is inverted on the cart's whole
        force: ``u = comp(F + d) - d``. A state without ``d`` (4 entries, or ``n_states``)
        means ``d = 0``.
    deadline : float or None
        Wall-clock budget (s) of one call's optimisation. ``"sqp"``: a CasADi iteration
        callback stops the SQP once the clock passes the deadline (checked after every
        iteration; the IPOPT retry is skipped when no time is left, and stopped the same way);
        ``"ipopt"``: the same callback and IPOPT's ``max_wall_time``; ``"rti"``: one QP by
        design (not cut). With a deadline the SQP's QPs are capped at
        :data:`DEADLINE_QP_ITER` iterations, so that one iteration stays short. A solve cut short falls back as a failed one does (the shifted
        plan, then LQR). ``None``: no limit (a miss is then counted against ``dt``).
    qp_max_iter : int or None
        Active-set iterations of one QP (``qrqp``, in ``"sqp"`` and ``"rti"``), >= 1; a QP
        that reaches it fails, and the SQP solve with it (then the IPOPT retry, the shifted
        plan, the LQR, as for any failed solve). ``None``: :data:`DEADLINE_QP_ITER` with a
        ``deadline``, else ``qrqp``'s own limit (1000). A warm-started QP needs a few; a QP
        from a poor guess far from upright can run into the hundreds, each a QP step of the
        whole horizon (``benchmarks/bench_deadline.py`` times them), so a bound makes the
        worst call deterministic and short.

    Examples
    --------
    >>> MPCSettings(solver="rti", qp_max_iter=50).solver
    'rti'
    """

    du_max: float | None = None
    solver: str = "sqp"
    codegen: bool = False
    substeps: int | None = None
    max_iter: int | None = None
    force_limit: float | None = None
    margin: float | None = None
    retry: bool | int = True
    solver_options: Mapping = FrozenDict()
    offset_free: bool = False
    deadline: float | None = None
    qp_max_iter: int | None = None

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        solver = check_choice("solver", self.solver, SOLVERS)
        put("codegen", check_bool("codegen", self.codegen))
        if self.codegen and solver == "ipopt":
            raise ValueError("codegen: not available for solver='ipopt' (use 'sqp' or 'rti')")
        put("offset_free", check_bool("offset_free", self.offset_free))
        if self.offset_free and solver == "rti":
            raise ValueError("offset_free: available for solver='sqp' or 'ipopt', not 'rti'")
        if self.deadline is not None:
            put("deadline", check_positive("deadline", self.deadline))
        if self.substeps is not None:
            put("substeps", check_int("substeps", self.substeps, 1, MAX_SUBSTEPS))
        if self.max_iter is not None:
            put("max_iter", check_int("max_iter", self.max_iter, 1, MAX_ITER))
        if self.force_limit is not None:
            put("force_limit", check_positive("force_limit", self.force_limit))
        if self.margin is not None:
            put("margin", check_real("margin", self.margin, low=0.0))
        if self.du_max is not None:
            put("du_max", check_positive("du_max", self.du_max))
        opts = self.solver_options
        put("solver_options", FrozenDict(check_options("solver_options",
                                                       {} if opts is None else opts)))
        if self.qp_max_iter is not None:
            put("qp_max_iter", check_int("qp_max_iter", self.qp_max_iter, 1, MAX_ITER))
        if not isinstance(self.retry, (bool, np.bool_)):
            put("retry", check_int("retry", self.retry, 1, MAX_ITER))
        else:
            put("retry", bool(self.retry))


#: The MPC's swing-up settings (keyword arguments of :class:`MPC`, see its notes): a 3 s
#: horizon (60 steps of 50 ms), a light cart-speed weight, the 3 m track and a 300-iteration
#: IPOPT solve for the cold start from hanging.
SWINGUP_OPTIONS = FrozenDict(horizon=60, dt=0.05, Q=(10.0, 1.0, 100.0, 1.0), R=1e-3,
                             x_max=3.0, settings=MPCSettings(retry=300))


def prediction_substeps(dt, substeps=None) -> int:
    """RK4 steps per sample of the MPC's prediction: ``substeps``, or by default
    ``ceil(dt / MAX_SUBSTEP)`` (substeps of at most :data:`MAX_SUBSTEP`).

    Parameters
    ----------
    dt : float
        Sample time (s), > 0.
    substeps : int or None
        Given substeps (validated by :class:`MPCSettings`), or ``None`` for the default.

    Returns
    -------
    int
    """
    dt = check_positive("dt", dt)
    if substeps is not None:
        return substeps
    ns = math.ceil(min(dt / MAX_SUBSTEP, 1e9) - 1e-9)
    if ns > MAX_SUBSTEPS:
        raise ValueError(f"dt must be at most {MAX_SUBSTEPS * MAX_SUBSTEP:g} s (the "
                         f"prediction's RK4 steps of at most {MAX_SUBSTEP} s, at most "
                         f"{MAX_SUBSTEPS} a sample), got {dt!r}")
    return max(1, ns)


def _track_row(plant):
    """The state index of the coordinate ``x_ref`` and ``x_max`` apply to: the actuated one
    if it is a position (the cart), else the first position, else ``None`` (all angles)."""
    if plant.actuated in plant.positions:
        return plant.state_index(plant.actuated)
    if plant.positions:
        return plant.state_index(plant.positions[0])
    return None


class MPC(RealTimeIteration, NlpSolvers):
    """Nonlinear MPC of the cart-pole or any mechanism (multiple shooting, CasADi,
    warm-started).

    Parameters
    ----------
    plant : CartPole or Mechanism
        Model and limits; only its model is kept (a cart-pole's frictionless part is the
        prediction model and its friction is inverted; a mechanism's own step; module
        notes).
    horizon : int
        Number of samples ``N``, in 1..:data:`MAX_HORIZON`.
    dt : float
        Sample time (s), > 0; the harness calls the controller every ``dt`` (it must be a
        whole multiple of the plant step).
    Q : array_like (n, n) or (n,) or None
        State weight (symmetric positive semi-definite, ``n = plant.n_states``); default
        :func:`controllers.lqr.default_weights`.
    R : float or array_like (1, 1) or None
        Weight of the net force, > 0; default :func:`controllers.lqr.default_weights`.
    x_max : float or None
        Track half-length (m), > ``margin``: ``|x| <= x_max - margin`` at every prediction
        node after the first and at every integrator substep (``x``: a mechanism's track
        coordinate, module notes). ``None``: no track limit.
    x_ref : float
        Cart position to hold (m), added to the target's; settable later through
        :attr:`x_ref`.
    settings : MPCSettings or None
        The solver and its limits (solver, generated code, substeps, iterations, retry,
        deadline, force and rate limits, offset-free form); default ``MPCSettings()``.

    See Also
    --------
    OffsetFreeMPC : with a disturbance estimate
    LQR : the unconstrained counterpart and its fallback
    MPCSettings : the solver and its limits

    Notes
    -----
    ``last_info`` (floats): ``status`` 0 solved, 1 not converged or failed with a previous
    plan available (its shifted next force is applied), 2 failed without one (the discrete
    LQR law with the same ``Q``, ``R`` is applied); ``iterations``; ``solve_time`` (s, wall
    clock of the whole call's optimisation work); ``feedback_time`` (s, for ``"rti"`` the QP
    after the measurement only, otherwise equal to ``solve_time``); ``cost`` (the objective
    of the plan); ``net_force`` (the planned ``F`` before friction compensation);
    ``deadline_missed`` (1 when the call took longer than ``deadline``, or ``dt`` without one,
    or its solve was cut at the deadline; else 0). The output is always finite and within
    ``+-force_limit``.

    Swing-up: ``MPC(plant, **SWINGUP_OPTIONS)`` (:data:`SWINGUP_OPTIONS`: ``horizon=60,
    dt=0.05, Q=[10, 1, 100, 1], R=1e-3, x_max=3.0`` and a 300-iteration retry) swings the
    paper's rod up from hanging at rest and balances it (the line-up's run of these settings,
    MPC-swingup, is measured in docs/results.md): the 3 s horizon sees the whole manoeuvre, the
    light cart-speed weight lets the cart pump, and the cold start from hanging (where the
    SQP fails) gets a 300-iteration IPOPT solve; later samples are warm-started SQP solves.
    With the default weights it stays in the local minimum hanging down.

    Examples
    --------
    >>> from plant import CartPole, PAPER
    >>> mpc = MPC(CartPole(PAPER), horizon=10)
    >>> u = mpc(0.0, [0.0, 0.0, 0.1, 0.0])
    >>> bool(u < 0), mpc.last_info["solver_status"], mpc.predicted_states.shape
    (True, 0.0, (11, 4))
    """

    def __init__(self, plant, horizon=DEFAULT_HORIZON, dt=DEFAULT_DT, Q=None, R=None, *,
                 x_max=None, x_ref=0.0, settings=None):
        mech = isinstance(plant, Mechanism)
        if not mech:
            check_plant(plant)
        if settings is None:
            settings = MPCSettings()
        elif not isinstance(settings, MPCSettings):
            raise TypeError(f"settings must be an MPCSettings, got {type(settings).__name__}")
        self._settings = settings
        solver, substeps, max_iter = settings.solver, settings.substeps, settings.max_iter
        force_limit, margin, retry = settings.force_limit, settings.margin, settings.retry
        deadline, qp_max_iter, offset_free = (settings.deadline, settings.qp_max_iter,
                                              settings.offset_free)
        self._n = n = plant.n_states
        self._angle_rows = tuple(plant.state_index(a) for a in plant.angles)
        self._target = plant.target
        self._target.setflags(write=False)
        self._track_row = _track_row(plant)
        self._N = check_int("horizon", horizon, 1, MAX_HORIZON)
        self._dt = dt = check_positive("dt", dt)
        self._Q = None if Q is None else _check_q(Q, n)
        self._R = None if R is None else _check_r(R)
        if self._Q is None or self._R is None:
            q_def, r_def, _ = default_weights(plant)
            self._Q = q_def if self._Q is None else self._Q
            self._R = r_def if self._R is None else self._R
        self._solver_name = solver
        self._codegen = settings.codegen
        self._offset_free = offset_free
        self._deadline = deadline
        # the clock of the deadline and of solve_time (a private seam: the tests drive the
        # deadline logic with a clock of their own)
        self._clock = time.perf_counter
        self._stop_at = math.inf          # _clock() time at which a solve is cut
        self._cut = False
        self._callback = None               # built with the NLP (it needs its sizes)
        self._ns = ns = prediction_substeps(dt, substeps)
        if self._N * ns > MAX_MODEL_STEPS:
            raise ValueError(f"horizon, substeps: horizon x substeps = {self._N * ns} model "
                             f"steps, more than the {MAX_MODEL_STEPS} an NLP is built with "
                             "(it would take minutes and gigabytes); shorten the horizon")
        if max_iter is None:
            max_iter = 200 if solver == "ipopt" else 30
        self._max_iter = max_iter
        lim = default_force_limit(plant) if force_limit is None else force_limit
        self._force_limit = lim
        # a mechanism's dissipation is smooth (in its model): no dry friction to invert
        self._comp = FrictionCompensation(0.0 if mech else plant.params)
        c = self._comp.force
        if lim <= c:
            raise ValueError(f"force_limit {lim} N must exceed the dry friction {c} N")
        self._f_max = lim - c
        # with no bound, the saturation of the cold start's fallback guess (_initial_guess):
        # the plant's input scale; only the guess, the plan itself stays unbounded
        self._guess_limit = (self._f_max if math.isfinite(self._f_max)
                             else plant_scales(plant)[2])
        self._margin = DEFAULT_MARGIN if margin is None else margin
        if self._track_row is None and (x_max is not None or x_ref != 0.0):
            raise ValueError(f"x_max, x_ref: a track limit and a position set-point apply to "
                             f"a position coordinate, and {plant.name} has none (coordinates "
                             f"{', '.join(plant.coordinates)} are angles)")
        if x_max is not None:
            x_max = check_positive("x_max", x_max)
            if x_max <= self._margin:
                raise ValueError(f"x_max must exceed the margin {self._margin} m, got {x_max}")
        self._x_max = x_max
        self._du_max = settings.du_max
        self._solver_options = dict(settings.solver_options)
        self._qp_max_iter = qp_max_iter
        if self._qp_max_iter is None and self._deadline is not None and solver != "rti":
            self._qp_max_iter = DEADLINE_QP_ITER
        self._retry = (50 if retry else 0) if isinstance(retry, bool) else retry
        self._x_ref = check_real("x_ref", x_ref)
        self._plant_name = plant.name

        # terminal weight and fallback law: the discrete LQR on the ZOH model
        import control as ct

        sysd = discretize(linearize(plant, s_eq=self._target), dt)
        try:
            k, s, _ = ct.dlqr(sysd.A, sysd.B, self._Q, self._R)
        except Exception as exc:   # python-control / slycot raise several types
            raise ValueError(f"Q, R: no stabilising discrete LQR solution ({exc})") from exc
        self._K = np.asarray(k, dtype=float).reshape(1, n)
        self._P = np.asarray(s, dtype=float)
        for arr in (self._K, self._P, self._Q, self._R):
            arr.setflags(write=False)

        self._model = plant if mech else frictionless(plant)
        self._step = self._model.casadi_step("rk4", dt / ns)
        xs, fs = ca.SX.sym("s", n), ca.SX.sym("u")
        ds = [ca.SX.sym("d")] if offset_free else []
        fd = fs + ds[0] if offset_free else fs
        xk = xs
        for _ in range(ns):
            xk = self._step(xk, fd)
        self._sample_step = ca.Function("mpc_sample", [xs, fs, *ds], [xk])   # one sample
        self._d = 0.0
        self._build()
        self._info = dict.fromkeys(INFO_KEYS, 0.0)
        self._info_view = MappingProxyType(self._info)
        self.reset()

    # -- problem construction --------------------------------------------------------------
    def _reference(self, x_ref):
        """The reference state (CasADi): the target, ``x_ref`` added on the track's
        position coordinate (a zero target entry is the symbol itself, not ``0 + x_ref``)."""
        entries = []
        for i, v in enumerate(self._target):
            if i == self._track_row:
                entries.append(x_ref if v == 0.0 else x_ref + float(v))
            else:
                entries.append(float(v))
        return ca.vertcat(*entries)

    def _state_bounds(self, xb):
        """``(lower, upper)`` bounds of one node's state: ``+-xb`` on the track row."""
        lo, hi = [-math.inf] * self._n, [math.inf] * self._n
        if self._track_row is not None:
            lo[self._track_row], hi[self._track_row] = -xb, xb
        return lo, hi

    def _rollout(self, limit):
        """The cold start's guess as a CasADi function ``(s0, x_ref[, d]) -> w``: the
        prediction model under the LQR law saturated at ``+-limit`` (N, may be inf)."""
        N, ns, n = self._N, self._ns, self._n
        s0, xr = ca.SX.sym("s0", n), ca.SX.sym("xr")
        ds = [ca.SX.sym("d")] if self._offset_free else []
        xs, roll = s0, []
        K = ca.DM(self._K)
        for k in range(N):
            e = xs - self._reference(xr)
            fk = -ca.mtimes(K, e) - ds[0] if ds else -ca.mtimes(K, e)
            fk = ca.fmin(ca.fmax(fk, -limit), limit)
            roll += [xs, fk]
            for j in range(ns):
                xs = self._step(xs, fk + ds[0] if ds else fk)
        roll.append(xs)
        return ca.Function("mpc_guess", [s0, xr, *ds], [ca.vertcat(*roll)])

    def _build(self):
        N, ns, n = self._N, self._ns, self._n
        track = self._x_max is not None
        xb = (self._x_max - self._margin) if track else math.inf
        nt = (ns - 1) if track else 0
        nd = 1 if self._du_max is not None else 0
        tr = self._track_row
        X = [ca.SX.sym(f"X{k}", n) for k in range(N + 1)]
        F = [ca.SX.sym(f"F{k}") for k in range(N)]
        # measured state (n), x_ref, previous net force[, the disturbance estimate]
        par = ca.SX.sym("p", n + 3 if self._offset_free else n + 2)
        ref = self._reference(par[n])
        Q, R, P = ca.DM(self._Q), float(self._R[0, 0]), ca.DM(self._P)
        w, lbw, ubw = [], [], []
        g, lbg, ubg = [X[0] - par[:n]], [0.0] * n, [0.0] * n
        J = 0
        first_lo, first_hi = self._state_bounds(math.inf)
        node_lo, node_hi = self._state_bounds(xb)
        for k in range(N):
            w += [X[k], F[k]]
            lbw += (node_lo if k > 0 else first_lo) + [-self._f_max]
            ubw += (node_hi if k > 0 else first_hi) + [self._f_max]
            e = X[k] - ref
            fk = F[k] + par[n + 2] if self._offset_free else F[k]   # the actuator's force
            J += ca.bilin(Q, e, e) + R * fk ** 2
            xk = X[k]
            for j in range(ns):
                xk = self._step(xk, fk)
                if track and j < ns - 1:
                    g.append(xk[tr])
                    lbg.append(-xb)
                    ubg.append(xb)
            g.append(X[k + 1] - xk)
            lbg += [0.0] * n
            ubg += [0.0] * n
            if nd:
                g.append(F[k] - (par[n + 1] if k == 0 else F[k - 1]))
                lbg.append(-self._du_max * self._dt)
                ubg.append(self._du_max * self._dt)
        w.append(X[N])
        lbw += node_lo
        ubw += node_hi
        e = X[N] - ref
        J += ca.bilin(P, e, e)
        self._w = ca.vertcat(*w)
        self._g = ca.vertcat(*g)
        # initial guess without a previous plan: the model under the saturated LQR law (and,
        # with no bound, the same saturated at the plant's input scale, for the starts from
        # which the unbounded one runs off: _initial_guess)
        self._lqr_rollout = self._rollout(self._f_max)
        self._lqr_rollout_scaled = (None if math.isfinite(self._f_max)
                                    else self._rollout(self._guess_limit))
        self._p = par
        self._J = J
        self._lbw, self._ubw = np.array(lbw), np.array(ubw)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._block = nt + n + nd           # constraints per stage (after the first n)
        self._nw = self._w.shape[0]
        if self._deadline is not None and self._solver_name != "rti":
            self._callback = _DeadlineCallback(self)
        nlp = {"x": self._w, "p": par, "f": J, "g": self._g}
        self._nlp_function = ca.Function("mpc_nlp", [self._w, par], [J, self._g])
        self._cost_function = ca.Function("mpc_cost", [self._w, par], [J])   # no dynamics
        self._cost_eval = _codegen.Evaluator(self._cost_function)
        self._step_eval = _codegen.Evaluator(self._sample_step)
        self._build_time = 0.0
        self._compiled = False
        self._ipopt_solver = None
        t0 = time.perf_counter()
        try:
            if self._solver_name == "rti":
                self._build_rti()
            else:
                self._solver = self._make_nlpsol(nlp, self._solver_name)
                self._solver_eval = self._evaluator(self._solver)
                if self._deadline is not None and self._solver_name == "sqp" and self._retry:
                    self._ipopt()      # built now: building it inside a call takes ~0.1 s
        except (RuntimeError, NotImplementedError) as exc:
            if not self._solver_options:
                raise
            first = str(exc).strip().splitlines()
            raise ValueError(f"solver_options: CasADi refused them ("
                             f"{first[0] if first else type(exc).__name__})") from exc
        self._build_time = time.perf_counter() - t0

    # -- the Controller interface ----------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm start, the previous plan, the previous force and the disturbance
        estimate."""
        self._d = 0.0
        self._guess = None
        self._lam_x = np.zeros(self._nw)
        self._lam_g = np.zeros(self._lbg.size)
        self._plan_age = None            # samples since the last successful plan
        self._prepared = None            # RTI preparation for the next call
        self._turns = 0
        if self._solver_name == "rti":
            self._lam_cx = np.zeros(self._N)
            self._lam_ca = np.zeros(self._rlo.size)
        self._f_prev = 0.0
        self._plan_states = np.full((self._N + 1, self._n), np.nan)
        self._plan_inputs = np.full(self._N, np.nan)
        self._info.update(dict.fromkeys(INFO_KEYS, 0.0))

    def __call__(self, t: float, s) -> float:
        n = self._n
        if self._offset_free and np.size(s) == n + 1:
            s = np.asarray(s, dtype=float).ravel()
            self._d = check_real(f"s[{n}] (the disturbance estimate)", s[n])
            s = s[:n]
        s = check_state("s", s, n).copy()
        for i in self._angle_rows:       # each angle within half a turn of its target
            c = self._target[i]
            s[i] = wrap_angle(s[i]) if c == 0.0 else c + wrap_angle(s[i] - c)
        par = [*s, self._x_ref, self._f_prev]
        par = np.array(par + [self._d] if self._offset_free else par)
        self._cut = False
        if self._deadline is not None:     # the budget counts from the call's start
            self._stop_at = self._clock() + self._deadline
        w0 = self._initial_guess(s)
        t0 = self._clock()
        if self._solver_name == "rti":
            status, f, iters, t_fb, cost = self._rti_call(s, w0, par)
        else:
            status, f, iters, w_cost = self._nlp_call(s, w0, par)
            t_fb = None
        elapsed = self._clock() - t0
        if self._offset_free:   # the dead zone acts on u + d: invert it there (class notes)
            u = self._comp(f + self._d, s[1]) - self._d
        else:
            u = self._comp(f, s[1])
        u = min(max(u, -self._force_limit), self._force_limit)
        info = self._info
        info["solver_status"] = float(status)
        info["iterations"] = iters
        info["solve_time"] = elapsed
        info["feedback_time"] = elapsed if t_fb is None else t_fb
        if t_fb is None:        # the RTI has its plan's cost from its merged function
            cost = math.nan if w_cost is None else self._cost(w_cost, par)
        info["cost"] = cost
        info["net_force"] = f
        limit = self._dt if self._deadline is None else self._deadline
        info["deadline_missed"] = float(self._cut or elapsed > limit)
        return u

    @property
    def last_info(self):
        """Read-only mapping: ``solver_status``, ``iterations``, ``solve_time``, ``feedback_time``,
        ``cost``, ``net_force`` of the last call (class notes)."""
        return self._info_view

    # -- internals -------------------------------------------------------------------------
    def _nlp_call(self, s, w0, par):
        """One SQP or IPOPT sample: ``(status, f, iterations, plan to cost or None)``; sets
        the plan, the warm start and the previous force."""
        ok, iters, w, lam_x, lam_g = self._solve(self._solver_eval, w0, par)
        if not ok and self._solver_name == "sqp" and self._retry and \
                self._clock() < self._stop_at:
            # the SQP's exact Hessian is indefinite far from upright and its QPs can fail
            # from a poor (e.g. track-violating) guess; IPOPT is robust there
            ok, more, w, lam_x, lam_g = self._solve(self._ipopt(), w0, par)
            iters = (0.0 if math.isnan(iters) else iters) + more
        ok = ok and bool(np.isfinite(w).all())
        if ok:
            status, w_cost = STATUS_SOLVED, w
            self._store(w, lam_x, lam_g)
            self._plan_age = 0
            f = float(self._plan_inputs[0])
        elif self._plan_age is not None and self._plan_age < self._N and self._guess_ok:
            status, w_cost = STATUS_SHIFTED, w0        # keep the shifted previous plan (w0)
            self._store(w0, self._lam_x, self._lam_g)
            f = float(self._plan_inputs[0])
        else:
            status, w_cost = STATUS_LQR, None
            f = self._lqr_force(s)
            self._plan_age = None
            self._guess = None
        if not math.isfinite(f):
            f = self._lqr_force(s)
            status, w_cost = STATUS_LQR, None
        f = min(max(f, -self._f_max), self._f_max)
        self._f_prev = f
        return status, f, iters, w_cost

    def _lqr_force(self, s) -> float:
        e = np.asarray(s, dtype=float) - self._target
        if self._track_row is not None:
            e[self._track_row] -= self._x_ref
        for i in self._angle_rows:
            e[i] = wrap_angle(e[i])
        f = float(-(self._K @ e)[0])
        if self._offset_free:
            f -= self._d                     # cancel the estimated disturbance
        if not math.isfinite(f):
            return 0.0
        return min(max(f, -self._f_max), self._f_max)

    def _cost(self, w, par) -> float:
        ev = self._cost_eval
        ev.args[0][:] = w
        ev.args[1][:] = par
        return float(ev()[0][0])

    def _initial_guess(self, s):
        """The shifted previous plan with each angle moved by whole turns to meet the new
        (wrapped) measurement, or else the prediction model rolled out under the (saturated)
        LQR law from the measured state (with no force bound, when that runs off to
        non-finite states, the same law saturated at the plant's input scale)."""
        self._guess_ok = False
        self._turns = 0
        if self._guess is None or not np.all(np.isfinite(self._guess)):
            args = (s, self._x_ref, self._d) if self._offset_free else (s, self._x_ref)
            w0 = np.array(self._lqr_rollout(*args)).ravel()
            if self._lqr_rollout_scaled is not None and not np.all(np.isfinite(w0)):
                # unbounded, the LQR law from far away (hanging) runs off to non-finite
                # states and no solve starts from there: saturate it at the input scale
                w0 = np.array(self._lqr_rollout_scaled(*args)).ravel()
            return w0
        w0 = self._guess.copy()
        stride = self._n + 1
        for i in self._angle_rows:
            turns = round((s[i] - w0[i]) / (2 * math.pi))
            if turns:
                w0[i::stride] += 2 * math.pi * turns
                self._turns += abs(turns)
        w0[:self._n] = s
        self._guess_ok = True
        return w0

    def _store(self, w, lam_x, lam_g):
        """Keep the plan ``w`` and prepare the warm start: everything shifted one sample."""
        N, n = self._N, self._n
        m = n + 1                           # one stage: the state and the force
        stages = w[:m * N].reshape(N, m)
        xN = w[m * N:]
        self._plan_states = np.vstack([stages[:, :n], xN])
        self._plan_inputs = stages[:, n].copy()
        fN = self._lqr_force(xN)
        x_next = self._step_sample(xN, fN)
        shifted = np.concatenate([w[m:m * N], [*xN, fN], x_next])
        self._guess = shifted
        self._lam_x = np.concatenate([lam_x[m:m * N], lam_x[m * (N - 1):m * N],
                                      lam_x[m * N:]])
        b = self._block
        body = lam_g[n:]
        nt = b - n - (1 if self._du_max is not None else 0)
        # the new first node is the old second one: its multiplier (the costate) is that of
        # the old first continuity constraint, which has the same +I on that node
        head = body[nt:nt + n]
        self._lam_g = np.concatenate([head, body[b:], body[-b:]])
        if self._plan_age is not None:
            self._plan_age += 1

    def _step_sample(self, s, f):
        """One sample of the prediction model from ``s`` under ``f`` (a new array)."""
        ev = self._step_eval
        ev.args[0][:] = s
        ev.args[1][0] = f
        if self._offset_free:
            ev.args[2][0] = self._d
        return ev()[0].copy()

    # -- configuration and plan ------------------------------------------------------------
    @property
    def x_ref(self) -> float:
        """Cart position held (m); assign to move the set-point (takes effect next call)."""
        return self._x_ref

    @x_ref.setter
    def x_ref(self, value) -> None:
        self._x_ref = check_real("x_ref", value)

    def set_reference(self, x_ref) -> None:
        """Move the cart set-point.

        Parameters
        ----------
        x_ref : float
            New cart position to hold (m).
        """
        self.x_ref = x_ref

    @property
    def predicted_states(self) -> np.ndarray:
        """States of the last plan, (N+1, n_states), angles wrapped as the measurement (NaN
        before the first successful plan)."""
        return self._plan_states.copy()

    @property
    def predicted_inputs(self) -> np.ndarray:
        """Net forces of the last plan (N,), before friction compensation."""
        return self._plan_inputs.copy()

    dt = property(lambda self: self._dt, doc="Sample time (s).")
    horizon = property(lambda self: self._N, doc="Number of samples in the horizon.")
    substeps = property(lambda self: self._ns, doc="RK4 steps per sample in the model.")
    solver = property(lambda self: self._solver_name, doc="``'sqp'``, ``'ipopt'`` or ``'rti'``.")
    codegen = property(lambda self: self._codegen, doc="Whether the solver runs generated C.")
    compiled = property(lambda self: self._compiled,
                        doc="True when this instance compiled C (a codegen cache miss).")
    build_time = property(lambda self: self._build_time,
                          doc="Seconds spent creating the solver (incl. code generation).")
    x_max = property(lambda self: self._x_max, doc="Track half-length (m) or None.")
    margin = property(lambda self: self._margin, doc="Track tightening (m).")
    du_max = property(lambda self: self._du_max, doc="Net-force rate limit (N/s) or None.")
    force_limit = property(lambda self: self._force_limit, doc="Actuator bound (N).")
    net_force_limit = property(lambda self: self._f_max,
                               doc="Bound of the planned net force (N), limit minus friction.")
    Q = property(lambda self: self._Q, doc="State weight (n_states, n_states).")
    R = property(lambda self: self._R, doc="Input weight (1, 1).")
    P = property(lambda self: self._P, doc="Terminal weight: the discrete Riccati solution.")
    K = property(lambda self: self._K,
                 doc="Discrete LQR gain (1, n_states) of the same Q, R, dt.")
    offset_free = property(lambda self: self._offset_free,
                           doc="Whether the state carries a disturbance estimate (one more "
                               "entry).")
    deadline = property(lambda self: self._deadline, doc="Budget (s) of a solve, or None.")

    def __repr__(self) -> str:
        extra = "" if self._x_max is None else f", x_max={self._x_max!r}"
        return (f"MPC({self._plant_name}, horizon={self._N}, dt={self._dt!r}, "
                f"solver={self._solver_name!r}{extra})")
