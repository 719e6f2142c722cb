"""Discrete PID controller: the paper's law by default, engineering options on request.

The update law is written once, in :func:`pid_law`, a plain function of floats. The
:class:`PID` class calls it directly; the fused rollout kernels compile the same function with
numba, so the fast path and the generic path run the same controller.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numba
import numpy as np
from numba.extending import register_jitable

from plant._kernel_cache import invalidate_stale
from plant.simulator import compiled_entry

from plant.validation import (check_bool, check_choice, check_int, check_positive, check_real,
                              real_array)

from plant.dynamics import FRICTION_COULOMB
from plant.sensors import STATE_NAMES, plant_state_names

from controllers import friction as _friction
from controllers.base import CompiledLaw, OutputFeedbackLoop
from controllers.friction import FrictionCompensation, compensate

_NPFLOAT = np.float64
_FLOAT_MAX = 1.7976931348623157e308
_SHAPE4 = (4,)

ANTI_WINDUP = ("none", "clamp", "back-calculation")
DERIVATIVE_ON = ("error", "measurement")
_AW_CODE = {name: i for i, name in enumerate(ANTI_WINDUP)}
_DON_CODE = {name: i for i, name in enumerate(DERIVATIVE_ON)}

#: Initial controller memory: (integral, previous error, previous measurement, filtered
#: derivative, previous saturation excess, started flag).
MEMORY0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
INFO_KEYS = ("error", "p", "i", "d", "u_unsat")

#: The paper's gain sets ``(Kp, Ki, Kd)`` (error = theta, so stabilising gains are negative):
#: its P, PD and PID examples and its optima for the RMSE (figure 5) and the MAE (figure 7).
PAPER_GAIN_SETS = MappingProxyType({
    "P": (-200.0, 0.0, 0.0),
    "PD": (-200.0, 0.0, -100.0),
    "PID": (-200.0, -20.0, -100.0),
    "RMSE": (-308.08, -63.55, -94.96),
    "MAE": (-289.57, -77.18, -60.65),
})


@register_jitable
def wrap_angle(a):
    """Wrap an angle to ``[-pi, pi)`` exactly as the paper does: ``(a + pi) % 2 pi - pi``.

    For ``0 <= a + pi < 2 pi`` the remainder is the identity, so it is skipped there (the
    same result to the bit, without a floating-point remainder per step).

    See Also
    --------
    SwingUp : a controller that works on wrapped angles
    """
    b = a + math.pi
    if 0.0 <= b < 2 * math.pi:
        return b - math.pi
    return b % (2 * math.pi) - math.pi


@register_jitable
def pid_law(e, y, mem, kp, ki, kd, dt, n_filter, lo, hi, anti_windup, kb, d_on):
    """One PID update from the memory tuple ``mem`` (see :data:`MEMORY0`).

    Returns ``(u, p_term, i_term, d_term, u_unsaturated, new_mem)``.

    With the defaults (no filter: ``n_filter = inf``; no limits; no anti-windup; derivative on
    the error) it is the paper's law: ``I_k = I_{k-1} + dt e_k``, ``D_k = (e_k - e_{k-1}) / dt``
    with ``e_{-1} = 0``, ``u_k = Kp e_k + Ki I_k + Kd D_k``.

    ``d_on = 1`` differentiates the measurement ``y`` instead (no kick from set-point steps;
    the first derivative is zero). ``n_filter`` is the derivative filter coefficient N (rad/s),
    ``D(s) = N s / (s + N)``, discretised by backward Euler. ``anti_windup`` 1 stops
    integrating while the output is saturated and the error pushes further into saturation;
    2 is back-calculation, ``I += dt kb (u_sat - u) / Ki`` with the previous step's excess;
    a correction that would leave ``I`` beyond the float range (a subnormal ``Ki``, an
    overflowed excess) is skipped for that sample, so the integral stays finite.
    """
    integ0, prev_e, prev_y, dfilt, sat_err, started = mem
    if d_on == 1:
        diff = y - (prev_y if started > 0.0 else y)
    else:
        diff = e - prev_e
    if n_filter == math.inf:
        deriv = diff / dt
    else:
        deriv = (dfilt + n_filter * diff) / (1.0 + n_filter * dt)
    integ = integ0 + dt * e
    if anti_windup == 2 and ki != 0.0:
        corrected = integ + dt * kb * sat_err / ki
        if abs(corrected) <= _FLOAT_MAX:    # an overflowing correction is skipped (NaN too)
            integ = corrected
    p_term = kp * e
    d_term = kd * deriv
    u_raw = p_term + ki * integ + d_term
    u = lo if u_raw < lo else (hi if u_raw > hi else u_raw)
    if anti_windup == 1 and u != u_raw and (ki * e) * (u_raw - u) > 0.0:
        integ = integ0                      # clamp: do not integrate into saturation
        u_raw = p_term + ki * integ + d_term
        u = lo if u_raw < lo else (hi if u_raw > hi else u_raw)
    return u, p_term, ki * integ, d_term, u_raw, (integ, e, y, deriv, u - u_raw, 1.0)


#: Layout of the PID's :class:`~controllers.base.CompiledLaw`: ``gains = (kp, ki, kd, kb)``;
#: ``options`` as below; ``memory`` = the six entries of :data:`MEMORY0`, then the last
#: update's P, I and D terms and unsaturated output (diagnostics, not read back).
LAW_OPTIONS = ("dt", "n_filter", "low", "high", "anti_windup", "derivative_on", "setpoint",
               "measured_index", "wrap", "friction_force", "friction_model", "stiction_velocity")
# the positions of LAW_OPTIONS, as the law reads them (numba folds them into constants)
(_DT, _N_FILTER, _LOW, _HIGH, _ANTI_WINDUP, _DERIVATIVE_ON, _SETPOINT, _MEASURED_INDEX, _WRAP,
 _FRICTION_FORCE, _FRICTION_MODEL, _STICTION_VELOCITY) = range(len(LAW_OPTIONS))
LAW_MEMORY = 10


@register_jitable
def pid_rollout_law(t, x, x_dot, theta, theta_dot, g, o, mem):
    """The PID as a :class:`~controllers.base.CompiledLaw`: measure, wrap, :func:`pid_law`.

    ``g = (kp, ki, kd, kb)``, ``o`` in the order of :data:`LAW_OPTIONS`, ``mem`` a tuple of
    :data:`LAW_MEMORY` floats; returns ``(u, new_mem)``. :class:`PID` calls it on every sample
    and the fused batch kernel compiles it, so both rollout paths run the same operations.
    """
    idx = int(o[_MEASURED_INDEX])
    if idx == 2:
        y = theta
    elif idx == 0:
        y = x
    elif idx == 1:
        y = x_dot
    else:
        y = theta_dot
    e = y - o[_SETPOINT]
    if o[_WRAP] != 0.0:
        e = wrap_angle(e)
    u, p_term, i_term, d_term, u_raw, m = pid_law(
        e, y, (mem[0], mem[1], mem[2], mem[3], mem[4], mem[5]), g[0], g[1], g[2], o[_DT],
        o[_N_FILTER], o[_LOW], o[_HIGH], int(o[_ANTI_WINDUP]), g[3], int(o[_DERIVATIVE_ON]))
    if o[_FRICTION_FORCE] > 0.0:        # friction compensation: u is the wanted net force
        u = compensate(u, x_dot, o[_FRICTION_FORCE], int(o[_FRICTION_MODEL]),
                       o[_STICTION_VELOCITY])
    return u, (m[0], m[1], m[2], m[3], m[4], m[5], p_term, i_term, d_term, u_raw)


#: Layout of a :class:`PID`'s compiled state, one float vector: the gains, the options
#: (:data:`LAW_OPTIONS`), the memory (:data:`LAW_MEMORY` floats), a flag set when the
#: last call's measured state was not finite, and the diagnostics (:data:`INFO_KEYS`).
_G0, _O0 = 0, 4
_M0 = _O0 + len(LAW_OPTIONS)
_BAD = _M0 + LAW_MEMORY
_INFO0 = _BAD + 1               # the last call's INFO_KEYS, in order (what last_info reads)
_STATE_SIZE = _INFO0 + len(INFO_KEYS)


@numba.njit(cache=True, nogil=True)
def _pid_sample(t, s, state):
    """:func:`pid_rollout_law` on the state vector ``s``, with the gains, options and memory
    of ``state`` (see ``_STATE_SIZE``), its memory updated in place; returns ``u``.

    A non-finite measured entry leaves the memory as it was, sets the flag and returns NaN.
    :meth:`PID.__call__` runs the law compiled (the same operations as in Python and in the
    fused kernel, to the bit), so that a rollout through the generic harness pays little
    for each sample."""
    g = state[_G0:_O0]
    o = state[_O0:_M0]
    idx = int(o[_MEASURED_INDEX])
    if not math.isfinite(s[idx]):
        state[_BAD] = 1.0
        return math.nan
    m0 = _M0
    u, m = pid_rollout_law(t, s[0], s[1], s[2], s[3], g, o,
                           (state[m0], state[m0 + 1], state[m0 + 2], state[m0 + 3],
                            state[m0 + 4], state[m0 + 5], state[m0 + 6], state[m0 + 7],
                            state[m0 + 8], state[m0 + 9]))
    for i in range(LAW_MEMORY):
        state[m0 + i] = m[i]
    state[_INFO0] = m[1]
    for i in range(4):
        state[_INFO0 + 1 + i] = m[6 + i]
    return u


# _pid_sample inlines the law, pid_law and the friction compensation
invalidate_stale("controllers.pid", [_pid_sample], [__file__, _friction.__file__])
_F64 = np.dtype(np.float64)
_NDARRAY = np.ndarray


def _first_sample(t, s, state):
    """The first call: find ``_pid_sample``'s compiled entry for the argument types
    :meth:`PID.__call__` passes it (a float, a float64 vector of any layout and the
    contiguous state), which skips the dispatcher's type resolution on every later call."""
    global _pid_sample_entry
    _pid_sample_entry = compiled_entry(_pid_sample, 0.0, np.zeros(8)[::2], state)
    return _pid_sample_entry(t, s, state)


_pid_sample_entry = _first_sample


#: Where :data:`INFO_KEYS` live in a PID's compiled state (copies of the memory's previous
#: error, then the P, I and D terms and the unsaturated output of the last update).
_INFO_AT = {key: _INFO0 + i for i, key in enumerate(INFO_KEYS)}
_INFO1 = _INFO0 + len(INFO_KEYS)


class _PIDInfo(Mapping):
    """A PID's ``last_info``: a read-only, live view of the diagnostics in its compiled
    state (nothing is copied per call; ``values()`` is a tuple of floats)."""

    __slots__ = ("_s", "_view")

    def __init__(self, state):
        self._s = state
        self._view = memoryview(state)[_INFO0:_INFO1]     # a live window, read per sample

    def __reduce__(self):
        return (_PIDInfo, (self._s,))       # the window is rebuilt on the copy's own state

    def __getitem__(self, key):
        return float(self._s[_INFO_AT[key]])

    def __iter__(self):
        return iter(INFO_KEYS)

    def __len__(self):
        return len(INFO_KEYS)

    def values(self):
        return tuple(self._view.tolist())

    def __repr__(self):
        return f"mappingproxy({dict(self)!r})"


def _state_arg(s) -> np.ndarray:
    """``s`` as a float vector of 4 entries, or a ``ValueError`` naming ``s``."""
    arr = real_array("s", s, "a state vector of 4 real numbers")
    if arr.shape != _SHAPE4:
        raise ValueError(f"s must be a state vector of shape (4,), got shape {arr.shape}")
    return arr


def default_tracking_gain(kp: float, ki: float, kd: float) -> float:
    """Back-calculation gain ``1 / Tt`` with ``Tt = sqrt(Ti Td)``, ``Ti = Kp/Ki``,
    ``Td = Kd/Kp`` (Astrom & Hagglund), or ``1 / |Ti|`` without derivative action; 0 without
    integral action, ``inf`` when ``Kp/Ki`` underflows to 0."""
    if ki == 0.0 or kp == 0.0:
        return 0.0
    ti = kp / ki
    td = kd / kp
    t_track = math.sqrt(ti * td) if ti * td > 0 else abs(ti)
    return 1.0 / t_track if t_track > 0.0 else math.inf


def pid_coefficients(kp, ki, kd, n_filter, integral):
    """Numerator and denominator coefficient lists of ``C(s) = Kp + Ki/s + Kd s`` (or with
    the filtered derivative ``Kd N s / (s + N)``), highest power first, untrimmed and linear
    in the gains (so the gains may be arrays).

    Parameters
    ----------
    kp, ki, kd : float or ndarray
        Gains.
    n_filter : float or None
        Derivative filter N (rad/s), ``None`` for the ideal derivative.
    integral : bool
        The structure with the integrator's pole at ``s = 0``.
    """
    if n_filter is None:
        return ([kd, kp, ki], [1.0, 0.0]) if integral else ([kd, kp], [1.0])
    n = n_filter
    if integral:
        return [kp + kd * n, kp * n + ki, ki * n], [1.0, n, 0.0]
    return [kp + kd * n, kp * n], [1.0, n]




_THETA = STATE_NAMES.index("theta")


def _named_output(output, plant, measured_index) -> tuple:
    """``(index, state names, reference)`` of the PID's measured state: ``output`` by name
    among the plant's state names (the cart-pole's without a plant), the default when
    ``None`` (see :class:`PID`), and the plant's target of it (0 without a plant)."""
    names = STATE_NAMES if plant is None else plant_state_names(plant)
    default_index = PIDSettings.measured_index
    if output is None:
        if names == STATE_NAMES:
            index = measured_index
        else:
            if measured_index != default_index:
                raise ValueError(f"settings.measured_index indexes the cart-pole's state; on "
                                 f"the {plant.name} plant name the output (one of "
                                 f"{', '.join(names)})")
            actuated = getattr(plant, "actuated", None)
            free = [a for a in plant.angles if a != actuated]
            if not free:
                raise ValueError(f"output: the {plant.name} plant has no unactuated angle to "
                                 f"default to; name one of {', '.join(names)}")
            index = names.index(free[0])
    else:
        if not isinstance(output, str):
            raise TypeError(f"output must be a state name (one of {', '.join(names)}), got "
                            f"{output!r}")
        if output not in names:
            hint = (" (another plant's state: pass plant=)" if plant is None else "")
            raise ValueError(f"output must be one of the plant's states {', '.join(names)}, "
                             f"got {output!r}{hint}")
        index = names.index(output)
        if measured_index != default_index and index != measured_index:
            raise ValueError(f"output {output!r} and settings.measured_index="
                             f"{measured_index} name different states; give one of them")
    reference = 0.0 if plant is None else float(np.asarray(plant.target)[index])
    return index, names, reference


@dataclass(frozen=True)
class PIDSettings:
    """How a :class:`PID` forms its error and protects its integrator (frozen; validated when
    made). The defaults are the paper's law: error = theta, unwrapped set-point 0, no
    anti-windup.

    Attributes
    ----------
    setpoint : float
        Target of the measured state (rad for the angle).
    anti_windup : {"none", "clamp", "back-calculation"}
        Integrator protection while the output saturates; needs ``output_limits``.
    tracking_gain : float or None
        Back-calculation gain ``kb`` (1/s); default ``1 / sqrt(Ti Td)`` with ``Ti = Kp/Ki`` and
        ``Td = Kd/Kp`` (Astrom & Hagglund), or ``1 / Ti`` without derivative action. With
        back-calculation it must satisfy ``0 <= kb < 2 / dt``: each sample moves the I term by
        ``dt kb (u_sat - u)``, so the excess over the limit shrinks by ``1 - dt kb`` per
        sample and diverges beyond that bound.
    derivative_on : {"error", "measurement"}
        Differentiate the error (paper) or the measurement (no set-point kick).
    measured_index : int
        Which state entry of the cart-pole's ``[x, x_dot, theta, theta_dot]`` is measured
        (0..3, default 2 = theta); a PID on another plant names its output instead
        (``PID(..., output=..., plant=...)``).
    wrap : bool
        Wrap the error to ``[-pi, pi)`` (paper, for angles).

    Examples
    --------
    >>> PIDSettings(anti_windup="clamp").measured_index
    2
    """

    setpoint: float = 0.0
    anti_windup: str = "none"
    tracking_gain: float | None = None
    derivative_on: str = "error"
    measured_index: int = 2
    wrap: bool = True

    def __post_init__(self):
        put = object.__setattr__
        put(self, "setpoint", check_real("setpoint", self.setpoint))
        check_choice("anti_windup", self.anti_windup, ANTI_WINDUP)
        if self.tracking_gain is not None:
            put(self, "tracking_gain", check_real("tracking_gain", self.tracking_gain, low=0.0))
        check_choice("derivative_on", self.derivative_on, DERIVATIVE_ON)
        put(self, "measured_index", check_int("measured_index", self.measured_index, 0, 3))
        put(self, "wrap", check_bool("wrap", self.wrap))


class PID:
    """PID on one measured state (the rod angle by default), the paper's sign convention.

    The error is ``e = wrap(y - setpoint)`` with ``y = s[measured_index]``: the angle itself for
    the paper's set-point 0, which is why the paper's gains are negative (a positive angle needs
    a negative force). The output is ``u = Kp e + Ki I + Kd D``.

    Parameters
    ----------
    kp, ki, kd : float
        Proportional, integral (1/s) and derivative (s) gains, finite.
    dt : float
        Sample period (s), > 0. The harness calls the controller every ``dt`` seconds.
    output_limits : (float or None, float or None) or None
        Output clip ``(low, high)``; ``None`` or a ``None`` side means unlimited. The plant's
        own actuator limit applies in the harness as well.
    derivative_filter : float or None
        Filter coefficient N (rad/s) of ``Kd N s / (s + N)``; ``None`` = unfiltered (paper).
    friction_compensation : PlantParams or float or None
        ``None`` (default, the paper's law): the output goes to the actuator as it is.
        Otherwise the law's output is the wanted *net* force and the dry friction is inverted
        (:mod:`controllers.friction`): a :class:`plant.PlantParams` gives the friction model
        and ``c = mu (M+m) g`` (the Coulomb model reads the cart speed ``s[1]`` in
        ``__call__``; :meth:`update` has no state and assumes the cart at rest); a number is a
        dead-zone force ``c`` (N) of the paper's rule. With ``output_limits`` the law's own
        limits shrink by ``c`` so the compensated output stays within them. The compiled law
        includes the compensation, so the fused batch kernel runs it too.
    settings : PIDSettings or None
        The set-point, the anti-windup scheme and its gain, what is differentiated, which
        state is measured and whether its error is wrapped; default ``PIDSettings()`` (the
        paper's law on theta).
    output : str or None
        The measured state by name, one of the plant's ``state_names`` (``"theta1"`` of
        :func:`plant.mechanisms.double_cart_pole`). ``None``: ``settings.measured_index``
        on the cart-pole (theta by default); on another plant its first angle that is not
        the actuated coordinate (the pendulum: ``theta1`` of the double pendulum,
        ``theta`` of the Furuta pendulum, ``theta1`` of the acrobot).
    plant : CartPole, Mechanism or None
        The plant whose state the PID reads (only its state names, angles, actuated
        coordinate and target are kept); ``None``: the cart-pole. On a plant, the
        set-point is measured from the plant's target of the output (``theta1 = pi`` on
        the acrobot), so ``settings.setpoint = 0`` holds the target.

    See Also
    --------
    LQR : state feedback on the whole state
    analysis.tune_pid : tunes its gains
    analysis.margins : its loop's stability margins

    Notes
    -----
    :attr:`reads` names the state the PID needs: its measured state (``"theta"`` by
    default), and ``"x_dot"`` as well under Coulomb friction compensation. So the PID on
    theta runs from :data:`plant.ENCODERS` unchanged, and its derivative is then the paper's
    finite difference of a quantised angle: zero while the count stands still, and
    ``Kd q / dt`` per count changed (q = 1.534e-3 rad). On the paper's run (RMSE gains,
    theta0 = pi/4, 15 s) the run still completes and its RMSE is about the same (the first
    second dominates), but the rod no longer settles; a derivative filter
    (``derivative_filter=100``) spreads the kicks but does not settle the rod either. The
    measured D term, full state against encoders, is in docs/results.md.

    A PID on another plant (``plant=`` a :class:`plant.Mechanism`) reads its state vector
    by the output's name; the fused batch kernel runs the cart-pole, so it offers no
    :meth:`compiled_law` there, and dry-friction compensation (the cart-pole's) is refused.

    Examples
    --------
    >>> pid = PID(-200.0, -20.0, -100.0)          # the paper's manual gains
    >>> round(pid.update(0.1), 6)                 # e = 0.1: P + I + D with e_{-1} = 0
    -10020.002
    >>> from plant.mechanisms import double_cart_pole
    >>> PID(-200.0, -20.0, -100.0, plant=double_cart_pole()).reads
    ('theta1',)
    """

    def __init__(self, kp, ki, kd, dt=0.001, *, output_limits=None, derivative_filter=None,
                 friction_compensation=None, settings=None, output=None, plant=None):
        if settings is None:
            settings = PIDSettings()
        elif not isinstance(settings, PIDSettings):
            raise TypeError(f"settings must be a PIDSettings, got {type(settings).__name__}")
        index, names, reference = _named_output(output, plant, settings.measured_index)
        self._names = names
        self._cart_layout = names == STATE_NAMES
        if not self._cart_layout and friction_compensation is not None:
            raise ValueError("friction_compensation: the dry-friction compensation is the "
                             f"cart-pole's; this PID reads the {plant.name} plant")
        # the options a frozen PIDSettings has validated already are taken as they are
        anti_windup, tracking_gain = settings.anti_windup, settings.tracking_gain
        self._kp = check_real("kp", kp)
        self._ki = check_real("ki", ki)
        self._kd = check_real("kd", kd)
        self._dt = check_positive("dt", dt)
        if not math.isfinite(1.0 / self._dt):
            raise ValueError(f"dt must be large enough for 1/dt to be finite, got {dt!r}")
        self._setpoint = settings.setpoint
        if reference:                   # measured from the plant's target of the output
            self._setpoint += reference
        lo, hi = -math.inf, math.inf
        if output_limits is not None:
            try:
                lo_in, hi_in = output_limits
            except (TypeError, ValueError) as exc:
                raise ValueError("output_limits must be a pair (low, high) or None") from exc
            lo = -math.inf if lo_in is None else check_real("output_limits[0]", lo_in)
            hi = math.inf if hi_in is None else check_real("output_limits[1]", hi_in)
            if lo >= hi:
                raise ValueError(f"output_limits must have low < high, got ({lo}, {hi})")
        self._limits = (lo, hi)
        self._anti_windup = anti_windup
        if anti_windup != "none" and not (math.isfinite(lo) or math.isfinite(hi)):
            raise ValueError("anti_windup needs finite output_limits to know when it saturates")
        self._kb_default = tracking_gain is None
        if tracking_gain is None:
            tracking_gain = default_tracking_gain(self._kp, self._ki, self._kd)
            if not math.isfinite(tracking_gain):
                if anti_windup == "back-calculation":
                    raise ValueError(
                        f"tracking_gain: the default 1/sqrt(Ti Td) of kp={self._kp!r}, "
                        f"ki={self._ki!r} is infinite (Ti = kp/ki underflows to 0); give "
                        f"tracking_gain explicitly, 0 <= tracking_gain < 2 / dt = "
                        f"{2.0 / self._dt:.6g} 1/s")
                tracking_gain = 0.0     # degenerate gains (Ti -> 0); unused without it
        self._kb = tracking_gain
        if self._anti_windup == "back-calculation" and not self._kb * self._dt < 2.0:
            # each sample moves the I term by dt kb (u_sat - u): the excess over the limit
            # shrinks by (1 - dt kb) per sample, and grows without bound (to inf, then NaN)
            # once dt kb >= 2
            origin = (" (the default 1/sqrt(Ti Td) of these gains; give tracking_gain "
                      "explicitly)") if self._kb_default else ""
            raise ValueError(f"tracking_gain must be < 2 / dt = {2.0 / self._dt:.6g} 1/s for "
                             "back-calculation (beyond it the discrete anti-windup loop "
                             f"diverges), got {self._kb!r}{origin}")
        self._n = (None if derivative_filter is None
                   else check_positive("derivative_filter", derivative_filter))
        self._d_on = settings.derivative_on
        self._index = index
        self._wrap = settings.wrap
        comp = (None if friction_compensation is None
                else FrictionCompensation(friction_compensation))
        self._comp = comp if comp is not None and comp.active else None
        law_lo, law_hi = lo, hi
        if self._comp is not None:
            law_lo, law_hi = lo + self._comp.force, hi - self._comp.force
            if not law_lo < law_hi:
                raise ValueError(f"output_limits ({lo}, {hi}) leave no room for the "
                                 f"friction_compensation force {self._comp.force} N")
        c = (0.0, 0.0, 0.0) if self._comp is None else \
            (self._comp.force, float(self._comp.model), self._comp.stiction_velocity)
        # the compiled law's parameters (LAW_OPTIONS), fixed at construction
        self._law_g = (self._kp, self._ki, self._kd, self._kb)
        self._law_o = (self._dt, self.kernel_filter, law_lo, law_hi,
                       float(_AW_CODE[self._anti_windup]), float(_DON_CODE[self._d_on]),
                       self._setpoint, float(self._index if self._cart_layout else _THETA),
                       1.0 if self._wrap else 0.0, *c)
        # pid_law's arguments after the memory, for update(): read off the compiled law's
        o = self._law_o
        self._law_args = (*self._law_g[:3], o[_DT], o[_N_FILTER], o[_LOW], o[_HIGH],
                          int(o[_ANTI_WINDUP]), self._law_g[3], int(o[_DERIVATIVE_ON]))
        self._slot = np.zeros(4)    # another plant's output, in the law's angle slot
        self._state = np.zeros(_STATE_SIZE)     # updated in place by the compiled law
        self._state[_G0:_O0] = self._law_g
        self._state[_O0:_M0] = self._law_o
        self._info_view = _PIDInfo(self._state)

    # -- the paper's call shape --------------------------------------------------------------
    def update(self, error: float, measurement: float | None = None) -> float:
        """Advance one sample with a given error (and, for derivative on measurement, the
        measurement); return the force command.

        Raises ``ValueError`` for a non-finite ``error`` or ``measurement``, and when the
        command overflows (the memory is then left as it was)."""
        e = error if type(error) is float and math.isfinite(error) else \
            check_real("error", error)
        y = e if measurement is None else check_real("measurement", measurement)
        u, p, i, d, raw, new = pid_law(e, y, tuple(self._mem[:6].tolist()), *self._law_args)
        if not math.isfinite(u):
            raise ValueError(f"error: the command is not finite ({u!r}) for error={e!r}: "
                             "the gains times the error overflow")
        self._mem[:] = (*new, p, i, d, raw)
        self._state[_INFO0:_INFO1] = (e, p, i, d, raw)          # what last_info reads
        if self._comp is not None:
            u = self._comp(u, 0.0)
        return u

    # -- the shared Controller interface -----------------------------------------------------
    def __call__(self, t: float, s) -> float:
        """The command for the measured state ``s`` (4 real numbers) at time ``t``.

        ``ValueError`` for an ``s`` that is not 4 real numbers or whose measured entry is
        not finite (the memory is then left as it was). A finite measurement whose command
        overflows returns the non-finite command: the rollout harness stops on it. On
        another plant ``s`` is its state (``len(state_names)`` entries)."""
        if not self._cart_layout:
            return self._call_named(t, s)
        if not (s.__class__ is _NDARRAY and s.dtype is _F64 and s.shape == _SHAPE4):
            try:    # cheap checks for a sequence of floats, the full ones otherwise
                if len(s) != 4:
                    raise ValueError
                x, xd, th, thd = s
                if not (x.__class__ is xd.__class__ is th.__class__ is thd.__class__
                        and (x.__class__ is _NPFLOAT or x.__class__ is float)):
                    raise ValueError
                s = np.array((x, xd, th, thd), dtype=float)
            except (TypeError, ValueError, KeyError, IndexError):
                s = _state_arg(s)
        state = self._state
        # the PID's law does not read the time: any t runs (a huge int, a string) unconverted
        u = _pid_sample_entry(t if t.__class__ is float else 0.0, s, state)
        if u != u and state[_BAD]:              # NaN: the measured entry was not finite
            state[_BAD] = 0.0
            raise ValueError(f"s[{self._index}], the measured state, must be finite, got "
                             f"{float(s[self._index])!r}")
        return u

    def _call_named(self, t, s) -> float:
        """:meth:`__call__` on another plant's state: its output, by name, is handed to the
        same compiled law in the angle's slot."""
        n = len(self._names)
        if not (s.__class__ is _NDARRAY and s.dtype is _F64 and s.shape == (n,)):
            s = real_array("s", s, f"a state vector of {n} real numbers")
            if s.shape != (n,):
                raise ValueError(f"s must be a state vector of shape ({n},) "
                                 f"({', '.join(self._names)}), got shape {s.shape}")
        y = float(s[self._index])
        if not math.isfinite(y):
            raise ValueError(f"s[{self._index}] ({self._names[self._index]}), the measured "
                             f"state, must be finite, got {y!r}")
        s4 = self._slot
        s4[_THETA] = y
        return _pid_sample_entry(t if t.__class__ is float else 0.0, s4, self._state)

    def reset(self) -> None:
        """Forget the integral, the previous error and the derivative filter state."""
        self._state[_M0:] = 0.0                 # memory, flag and diagnostics

    @property
    def reads(self) -> tuple:
        """State names this PID reads (see the class notes): its measured state, and the
        cart speed when it compensates Coulomb friction."""
        names = {self._names[self._index]}
        if self._comp is not None and self._comp.model == FRICTION_COULOMB:
            names.add("x_dot")
        return tuple(n for n in self._names if n in names)

    @property
    def components(self) -> tuple[float, float, float]:
        """``(P, I, D)`` contributions of the last update (0 before the first)."""
        info = self._info_view
        return (info["p"], info["i"], info["d"])

    @property
    def last_info(self):
        """Read-only mapping: ``error``, ``p``, ``i``, ``d``, ``u_unsat`` of the last call
        (a live view of the law's memory)."""
        return self._info_view

    @property
    def _mem(self) -> np.ndarray:
        """The law's memory (:data:`LAW_MEMORY` floats), a view of the compiled state."""
        return self._state[_M0:_BAD]

    # -- configuration (read-only: make a new PID to change it) --------------------------
    kp = property(lambda self: self._kp, doc="Proportional gain.")
    ki = property(lambda self: self._ki, doc="Integral gain (1/s).")
    kd = property(lambda self: self._kd, doc="Derivative gain (s).")
    dt = property(lambda self: self._dt, doc="Sample period (s).")
    setpoint = property(lambda self: self._setpoint, doc="Target of the measured state.")
    output_limits = property(lambda self: self._limits, doc="``(low, high)`` output clip.")
    anti_windup = property(lambda self: self._anti_windup, doc="Anti-windup scheme.")
    tracking_gain = property(lambda self: self._kb, doc="Back-calculation gain (1/s).")
    tracking_gain_is_default = property(
        lambda self: self._kb_default,
        doc="True when the tracking gain follows the gains (:func:`default_tracking_gain`).")
    derivative_filter = property(lambda self: self._n, doc="Derivative filter N or None.")
    derivative_on = property(lambda self: self._d_on, doc="``'error'`` or ``'measurement'``.")
    measured_index = property(lambda self: self._index, doc="Index of the measured state.")
    output = property(lambda self: self._names[self._index], doc="Name of the measured state.")
    wrap = property(lambda self: self._wrap, doc="Whether the error is wrapped to [-pi, pi).")

    @property
    def gains(self) -> tuple[float, float, float]:
        """``(kp, ki, kd)``."""
        return (self._kp, self._ki, self._kd)

    @property
    def kernel_filter(self) -> float:
        """Derivative filter coefficient as the kernels take it (``inf`` = unfiltered)."""
        return math.inf if self._n is None else self._n

    @property
    def friction_compensation(self) -> float:
        """Dry-friction force (N) the output compensates, 0 without compensation."""
        return 0.0 if self._comp is None else self._comp.force

    def kernel_options(self) -> tuple:
        """Options after the gains, in the order :func:`pid_law` takes them.

        Raises
        ------
        ValueError
            Under friction compensation, whose law is :meth:`compiled_law` (not these
            options alone), and for a PID on another plant than the cart-pole (the kernels
            that take these options run the cart-pole).
        """
        if not self._cart_layout:
            raise ValueError(f"kernel_options: the compiled kernels run the cart-pole; this "
                             f"PID reads {self.output} of another plant")
        if self._comp is not None:
            raise ValueError("friction_compensation: the plain PID options do not describe "
                             "this PID; use compiled_law()")
        return (self._dt, self.kernel_filter, *self._limits, _AW_CODE[self._anti_windup],
                self._kb, _DON_CODE[self._d_on])

    # -- optional seams ---------------------------------------------------------------------
    def compiled_law(self) -> CompiledLaw | None:
        """This PID as the fused batch kernel runs it (:func:`pid_rollout_law`); ``None``
        for a PID on another plant than the cart-pole (the kernel runs the cart-pole)."""
        if not self._cart_layout:
            return None
        return CompiledLaw(pid_rollout_law, self._law_g, self._law_o, LAW_MEMORY, self._dt,
                           (__file__, _friction.__file__))

    def linear_loop(self, derivative_filter=None) -> OutputFeedbackLoop:
        """``u = C(s) y`` with the exact polynomials of :func:`pid_coefficients`.

        Parameters
        ----------
        derivative_filter : float or None
            Filter N (rad/s) of the derivative, overriding the PID's own (``None``: its own,
            which may be the ideal, improper ``Kd s``).
        """
        n_f = (self._n if derivative_filter is None
               else check_positive("derivative_filter", derivative_filter))
        if self._kd == 0.0:
            n_f = None
        num, den = pid_coefficients(self._kp, self._ki, self._kd, n_f, self._ki != 0.0)
        nz = np.flatnonzero(np.asarray(num, dtype=float) != 0.0)
        num = np.asarray(num, dtype=float)[nz[0]:] if nz.size else np.zeros(1)
        filt = "" if n_f is None else f", N={n_f:g}"
        label = (f"PID(kp={self._kp:g}, ki={self._ki:g}, kd={self._kd:g}{filt}) on "
                 f"{self._names[self._index]}")
        return OutputFeedbackLoop(num, np.array(den, dtype=float), self._index, label)

    def __repr__(self) -> str:
        extra = "" if self._comp is None else f", friction_compensation={self._comp.force!r}"
        return (f"PID(kp={self._kp!r}, ki={self._ki!r}, kd={self._kd!r}, dt={self._dt!r}"
                f"{extra})")
