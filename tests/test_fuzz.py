"""Property-based fuzzing of every public constructor and function of the README.

Each case draws keyword arguments where any argument may be replaced by a bad or extreme
value (NaN, inf, 10**400, 5e-324, 1e308, bools, numpy scalars, strings, None, complex,
Fraction, wrong shapes, reversed limits, a dt that does not divide t_final) and sorts the
call into one outcome (:func:`classify`):

``ok``         returned, and nothing non-finite where success is claimed;
``clear``      ``ValueError``/``TypeError`` whose message names one of the arguments;
``other``      any other exception, or a ``ValueError``/``TypeError`` naming no argument;
``hang``       did not return within a time bound (only when one is given);
``nonfinite``  returned a non-finite value while claiming success.

The tests require ``ok`` or ``clear`` for every draw and read no clock: how long a call takes
depends on the machine's load, so a time bound would make a test's outcome depend on it.
``benchmarks/fuzz_report.py`` counts the outcomes per function with the same cases, calls
bounded by :data:`TIME_BOUND` seconds (its hangs are a measurement, not a test). The example counts are bounded so that the
whole module runs in about a minute.
"""
from __future__ import annotations

import math
import re
import signal
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis import (BatchSettings, SearchSettings, Trajectory, compute_metrics, margins,
                      pid_stability_region, simulate, simulate_feedback_batch,
                      simulate_pid_batch, tune_pid)
from controllers import LQR, PID
from tests.flat_options import pid as make_pid
from tests.flat_options import tune
from plant import (CTMS, ENCODERS, FULL_STATE, GYM, PAPER, CartPole, Loop, PlantParams, Sensor,
                   cart_tf, discretize, linearize, pendulum_tf, preset)

#: Seconds a single call may take in ``benchmarks/fuzz_report.py`` before it counts as a hang
#: (the harness refuses runs that would take longer); the tests give no bound.
TIME_BOUND = 20.0

PLANT = CartPole(PAPER)
LQR_PAPER = LQR(PLANT)
SYS = linearize(PLANT, outputs=["theta"])
PTF = pendulum_tf(PAPER)


class _Omitted:
    """Marks an argument left at its default."""

    def __repr__(self):
        return "<default>"


OMIT = _Omitted()


class _Opaque:
    def __repr__(self):
        return "<object>"


#: Bad or extreme scalars: some are valid numbers (numpy scalars, Fraction), most are not.
BAD_SCALARS = [math.nan, math.inf, -math.inf, 10 ** 400, -10 ** 400, 5e-324, -5e-324, 1e308,
               -1e308, 0.0, -1.0, 0, True, False, np.bool_(True), "1.0", "", None, 1j,
               complex(1, 0), Fraction(1, 3), Fraction(10 ** 400, 3), np.float64(math.nan),
               np.float64(1e-3), np.int64(-3), np.float32(1e38), np.float16(2.0), [1.0], (),
               _Opaque()]
#: Bad or extreme state vectors and arrays.
BAD_VECTORS = [[0.0, 0.0, math.nan, 0.0], [0.0, math.inf, 0.0, 0.0], [10 ** 400, 0, 0, 0],
               [0.0, 0.0, 1e308, 0.0], [0.0, 0.0, 5e-324, 0.0], [1e200, 0, 0, 0],
               [0.0, 0.0, 0.1], [0.0] * 5, [[0.0] * 4], [[0.0] * 4] * 2, np.zeros((4, 1)), [],
               "abcd", "0.1", None, {0: 1.0}, [True, False, True, False], [1j, 0, 0, 0],
               [Fraction(1, 3)] * 4, [np.float32(0.1)] * 4, [[1, 2], [3]], 0.1,
               np.array([0.0, 0.0, 0.1, 0.0], dtype=np.float32), [None] * 4, ["a", 0, 0, 0],
               # object-dtype arrays: numbers, a Fraction, a huge int, None, a string
               np.array([0, 0, 0.1, 0], dtype=object), np.array([-0.0, 0, 0.1, 0], dtype=object),
               np.array([0, 0, Fraction(1, 10), 0], dtype=object),
               np.array([0, 0, 10 ** 400, 0], dtype=object), np.array([0, 0, None, 0],
                                                                      dtype=object),
               np.array([0, 0, "0.1", 0], dtype=object)]
BAD_STRINGS = ["", "RK4", "none ", "dry", None, 3, b"paper", ["paper"], True]


@st.composite
def _arg(draw, good, bad, k):
    """The good strategy, or (with probability 1/k) a bad value, or (1/k) the default."""
    r = draw(st.integers(0, k - 1))
    if r == 0:
        return draw(st.sampled_from(bad))
    if r == 1:
        return OMIT
    return draw(good)


def _kwargs(spec: dict, k: int | None = None):
    """A strategy of keyword dictionaries: ``spec`` maps names to ``(good, bad)``."""
    k = k or max(3, len(spec) + 1)
    return st.fixed_dictionaries({name: _arg(good, bad, k) for name, (good, bad) in
                                  spec.items()}).map(
        lambda d: {n: v for n, v in d.items() if v is not OMIT})


def _simulate_call(kw):
    """``simulate`` with the fuzzed ``disturbance`` and ``theta_limit`` in its ``Loop``."""
    kw = dict(kw)
    stages = {k: kw.pop(k) for k in ("disturbance", "theta_limit") if k in kw}
    return simulate(**{"plant": PLANT, "controller": PID(-200, -20, -100, dt=1e-3),
                       "s0": [0, 0, 0.1, 0], "t_final": 0.02, "loop": Loop(**stages), **kw})


def _batch_call(fn, kw):
    """``fn`` with the fuzzed integrator, angle limit, recording and parallelism in its
    :class:`BatchSettings`."""
    kw = dict(kw)
    fields = {k: kw.pop(k) for k in ("integrator", "theta_limit", "record", "parallel")
              if k in kw}
    return fn(**kw, settings=BatchSettings(**fields))


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def state(lo=-0.5, hi=0.5):
    return st.lists(floats(lo, hi), min_size=4, max_size=4)


def real(lo, hi):
    return (floats(lo, hi), BAD_SCALARS)


STATE = (state(), BAD_VECTORS)
PLANTS = [PLANT, CartPole(CTMS), CartPole(GYM)]
GOOD_PLANT = st.sampled_from(PLANTS)
BAD_PLANTS = [PAPER, None, "paper", 1.0, LQR_PAPER]
T_FINAL = (st.sampled_from([0.01, 0.02, 0.05, 0.0301, 0.0155]),
           BAD_SCALARS + [1e12, 1e300, 1e-12])
DT = (st.sampled_from([1e-3, 2e-3, 3e-3, 5e-3]), BAD_SCALARS + [1e-12, 1e300, "0.001"])
INTEGRATOR = (st.sampled_from(["paper", "euler", "semi-implicit", "rk4"]), BAD_STRINGS)
FLAG = (st.booleans(), ["False", "no", 0, 1, None, 1.0, np.float64(1.0)])
OPT_FLAG = (st.one_of(st.none(), st.booleans()), ["yes", 0, 1, 2.0, np.int64(1)])
THETA_LIMIT = (st.one_of(st.none(), floats(0.5, 3.0)), BAD_SCALARS)
GAINS3 = (st.lists(floats(-400.0, 0.0), min_size=3, max_size=3), BAD_VECTORS + [
    [1e308, 1e308, 1e308], [-1e308, 0, -1e308], [[-200, -20, -100]] * 3, [1, 2]])


def _names_in(message: str, names) -> bool:
    return any(re.search(rf"(?<![A-Za-z_]){re.escape(n)}(?![A-Za-z_])", message)
               for n in names)


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


# -- result checks: None when fine, else what is non-finite --------------------------------
def _check_params(p):
    vals = [p.M, p.m, p.l, p.J, p.b, p.mu, p.g, p.stiction_velocity, p.total_mass,
            p.pivot_inertia, p.coulomb_force]
    return None if _finite(vals) else f"non-finite field in {p!r}"


def _check_float(v):
    return None if _finite(v) else f"returned {v!r}"


def _check_ss(sys):
    return None if _finite(sys.A, sys.B, sys.C, sys.D) else "non-finite state-space matrices"


def _check_tf(tf):
    parts = [np.asarray(c, dtype=float) for row in (*tf.num, *tf.den) for c in row]
    return None if _finite(*parts) else f"non-finite coefficients: {tf.num}, {tf.den}"


def _check_system(sys):
    import control as ct

    return _check_tf(sys) if isinstance(sys, ct.TransferFunction) else _check_ss(sys)


def _check_metrics(m):
    bad = [k for k, v in m.as_dict().items()
           if k not in ("success", "settling_time", "overshoot") and not math.isfinite(v)]
    if bad or math.isnan(m.settling_time) or math.isnan(m.overshoot):
        return f"non-finite metrics {bad} of a successful run"
    return None


def _check_traj(tr):
    if not isinstance(tr, Trajectory):
        return f"returned {type(tr).__name__}"
    if tr.completed:
        if not _finite(tr.t, tr.s, tr.u):
            return "non-finite arrays in a successful trajectory"
        if tr.n_steps:
            return _check_metrics(compute_metrics(tr))
    return None


def _check_batch(res):
    ok = res.completed
    if not _finite(res.rmse[ok], res.mae[ok], res.final_state[ok], res.stats[ok]):
        return "non-finite statistics of a successful rollout"
    if res.s is not None:
        for i in np.nonzero(ok)[0]:
            if not _finite(res.s[i], res.u[i]):
                return "non-finite recorded states of a successful rollout"
    return None


def _check_pid(pid):
    return None if _finite(pid.gains, pid.dt, pid.tracking_gain) else "non-finite settings"


def _check_lqr(c):
    return None if _finite(c.K, c.S, c.closed_loop_poles.real) else "non-finite LQR gain"


def _check_command(result, kwargs):
    """A controller's command: non-finite only for a finite measurement whose command
    overflows (the harness then stops the run as failed, status 3)."""
    u, s = result
    if math.isfinite(u):
        return None
    return None if _finite(s) else f"returned {u!r} for the non-finite measurement {s!r}"


def _check_tuning(res):
    return None if _finite(res.gains, res.fun) else f"non-finite result {res.gains}, {res.fun}"


def _check_margins(mr):
    return None if _finite(mr.closed_loop_poles.real) else "non-finite closed-loop poles"


def _check_region(out):
    return None if np.asarray(out).dtype == bool else "not a boolean array"


def _check_pid_calls(result):
    """Commands of repeated calls: within the output limits and finite, unless a gain times
    a finite quantity overflowed the float range (documented: the harness stops on it). The
    integral itself (the PID's memory) must stay finite: that is what back-calculation with
    an extreme tracking gain or a subnormal Ki used to overflow."""
    calls, pid = result
    lo, hi = pid.output_limits
    for u, terms, integral in calls:
        if not math.isfinite(integral):
            return f"the integral overflowed to {integral!r}"
        if math.isfinite(u):
            if not lo <= u <= hi:
                return f"command {u!r} outside the output limits {pid.output_limits}"
        elif all(map(math.isfinite, terms)):
            return f"non-finite command {u!r} from finite P, I, D terms {terms}"
    return _check_pid(pid)


def _check_sensor(result):
    sensor, y = result
    vals = (*sensor.resolution, *sensor.noise_std, *sensor.bias, sensor.delay)
    if not _finite(vals):
        return f"non-finite field in {sensor!r}"
    idx = list(sensor.index)
    if not _finite(y[idx]) or (len(idx) < 4 and not np.isnan(np.delete(y, idx)).all()):
        return f"measurement {y!r} is not finite where measured and NaN elsewhere"
    return None


# -- the cases ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One public function: argument strategy, how to call it, how to judge the result."""

    name: str
    names: tuple           # argument names an error message may name
    strategy: Any
    call: Callable
    check: Callable
    max_examples: int = 40
    #: predicate of argument values the test leaves out of its draws because of a known
    #: defect in code this suite does not own; the report (benchmarks/fuzz_report.py) still
    #: draws them and counts the outcome
    known: Callable | None = None


def _pid_update(kw):
    pid = make_pid(-200.0, -20.0, -100.0, **kw.get("pid", {}))
    args = {k: v for k, v in kw.items() if k != "pid"}
    return pid.update(**args)


def _pid_call(kw):
    pid = PID(-200.0, -20.0, -100.0)
    s = kw.get("s", [0.0, 0.0, 0.1, 0.0])
    u = pid(kw.get("t", 0.0), s)
    return u, s


def _pid_calls(kw):
    """A PID under back-calculation (by default) called six times with one state."""
    s = kw.pop("s", np.array([0, 0, 0.1, 0], dtype=object))
    pid = make_pid(**{"kp": -300.0, "ki": -1e-300, "kd": -100.0, "output_limits": (-1.0, 1.0),
                      "anti_windup": "back-calculation", **kw})
    calls = []
    for k in range(6):
        u = pid(-0.0 if k == 0 else k * 1e-3, s)
        # the integral is memory the PID does not publish; its finiteness is the invariant
        calls.append((u, pid.components, pid._mem[0]))
    return calls, pid


def _lqr_extreme_g(kw):
    g = kw.pop("g", 9.8)
    return LQR(CartPole(PlantParams(g=g)), **kw)


def _sensor_call(kw):
    sensor = Sensor(**kw)
    rng = np.random.default_rng(0)
    return sensor, sensor.measure(0.0, np.array([0.1, -0.2, 0.3, 0.4]), rng)


#: Gains from the subnormal to the overflowing, of both signs.
EXTREME_GAINS = [-300.0, -20.0, -100.0, 0.0, -1e-300, 1e-300, -5e-324, -1e300, 1e300, -1e150]


def _lqr_call(kw):
    s = kw.get("s", [0.0, 0.0, 0.1, 0.0])
    return LQR_PAPER(kw.get("t", 0.0), s), s


def _traj_kwargs(kw):
    n = kw.pop("n", 3)
    out = dict(t=np.arange(n + 1) * 1e-3, s=np.zeros((n + 1, 4)) + 0.1, u=np.zeros(n),
               dt=1e-3)
    out.update(kw)
    return out


def _metrics_call(kw):
    return compute_metrics(Trajectory(**_traj_kwargs(kw)))


def _check_metrics_result(m):
    return _check_metrics(m) if m.success else None


ARRAYS = [np.full(4, np.nan), np.full((4, 4), np.inf), np.full((4, 4), 1e308),
          np.zeros((3, 4)), np.arange(4.0), "abc", None, [[1, 2], [3]], np.zeros((4, 4), complex),
          np.full((4, 4), 10.0 ** 200), np.full((4, 4), 5e-324), [[True] * 4] * 4]
TRAJ_STATES = ARRAYS + [np.full((4, 4), np.nan), np.array([[0, 0, 1e308, 0]] * 4),
                        np.array([[0, 0, 1e200, 0]] * 4)]
BOUNDS = [[(-400, -100), (-100, 0), (-200, 0)], [(-100, -400), (-100, 0), (-200, 0)],
          [(math.nan, 0), (-1, 0), (-1, 0)], [(-math.inf, 0), (-1, 0), (-1, 0)], [(-1, 0)],
          [(10 ** 400, 0), (-1, 0), (-1, 0)], "abc", None, [(-1, 0, 1)] * 3]

CASES = [
    Case("PlantParams", ("M", "m", "l", "J", "b", "mu", "g", "friction", "force_limit",
                         "stiction_velocity", "name"),
         _kwargs({"M": real(0.01, 50.0), "m": real(0.01, 50.0), "l": real(0.01, 5.0),
                  "J": real(0.0, 2.0), "b": real(0.0, 2.0), "mu": real(0.0, 0.5),
                  "g": real(1.0, 20.0),
                  "friction": (st.sampled_from(["none", "paper", "coulomb"]), BAD_STRINGS),
                  "force_limit": (st.one_of(floats(1.0, 1e3), st.just(math.inf)),
                                  BAD_SCALARS),
                  "stiction_velocity": real(1e-6, 1e-2),
                  "name": (st.text(max_size=5), [None, 3, b"x"])}, k=8),
         lambda kw: PlantParams(**kw), _check_params, 120),
    Case("CartPole", ("params",),
         _kwargs({"params": (st.sampled_from([PAPER, CTMS, GYM]), BAD_PLANTS[1:] + [PLANT])},
                 k=3),
         lambda kw: CartPole(**kw) if kw else CartPole(PAPER), lambda p: None, 20),
    Case("CartPole.saturate", ("u",), _kwargs({"u": real(-1e3, 1e3)}, k=2),
         lambda kw: PLANT.saturate(kw.get("u", 0.0)), _check_float, 40),
    Case("CartPole.accelerations", ("s", "u"),
         _kwargs({"s": STATE, "u": real(-1e3, 1e3)}, k=3),
         lambda kw: PLANT.accelerations(kw.get("s", [0, 0, 0.1, 0]), kw.get("u", 0.0)),
         _check_float, 60),
    Case("CartPole.energy", ("s",), _kwargs({"s": STATE}, k=2),
         lambda kw: PLANT.energy(kw.get("s", [0, 0, 0.1, 0])), _check_float, 30),
    Case("preset", ("preset", "name"),
         _kwargs({"name": (st.sampled_from(["paper", "CTMS", "Gym"]), BAD_STRINGS)}, k=2),
         lambda kw: preset(kw.get("name", "paper")), _check_params, 20),
    Case("linearize", ("plant", "s_eq", "u_eq", "outputs", "check"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS[1:] + [PlantParams(M=10.0, m=1e-3)]),
                  "s_eq": (st.sampled_from([None, [0, 0, 0, 0], [1.0, 0, math.pi, 0]]),
                           BAD_VECTORS),
                  "u_eq": (st.just(0.0), BAD_SCALARS),
                  "outputs": (st.sampled_from([["theta"], ["x", "theta"], [0, 2], "theta"]),
                              [[], [4], ["phi"], [True], None, 2.5, [[0]]]),
                  "check": FLAG}),
         lambda kw: linearize(**{"plant": PLANT, **kw}), _check_ss, 40),
    Case("pendulum_tf", ("plant",),
         _kwargs({"plant": (st.sampled_from(PLANTS + [PAPER, CTMS]), BAD_PLANTS[1:])}, k=3),
         lambda kw: pendulum_tf(kw.get("plant", PLANT)), _check_tf, 20),
    Case("cart_tf", ("plant",),
         _kwargs({"plant": (st.sampled_from(PLANTS + [PAPER, CTMS]), BAD_PLANTS[1:])}, k=3),
         lambda kw: cart_tf(kw.get("plant", PLANT)), _check_tf, 20),
    Case("discretize", ("sys", "dt", "method"),
         _kwargs({"sys": (st.sampled_from([SYS, PTF]), [None, 1.0, PLANT, "sys"]),
                  "dt": (st.sampled_from([1e-3, 0.01, 0.1, 1.0]),
                         BAD_SCALARS + [1e300, 1e5, 100.0]),
                  "method": (st.sampled_from(["zoh", "foh", "tustin", "euler"]),
                             BAD_STRINGS + ["gbt"])}),
         lambda kw: discretize(**{"sys": SYS, "dt": 1e-3, **kw}), _check_system, 40),
    Case("PID", ("kp", "ki", "kd", "dt", "setpoint", "output_limits", "anti_windup",
                 "tracking_gain", "derivative_filter", "derivative_on", "measured_index",
                 "wrap"),
         _kwargs({"kp": real(-500, 500), "ki": real(-100, 100), "kd": real(-200, 200),
                  "dt": real(1e-4, 0.1), "setpoint": real(-1, 1),
                  "output_limits": (st.sampled_from([None, (-10, 10), (None, 5.0),
                                                     (-5.0, None)]),
                                    [(10, -10), (1, 1), (math.nan, 1), (0,), "ab", 5.0,
                                     (10 ** 400, None), (None, None, None), (True, 2)]),
                  "anti_windup": (st.sampled_from(["none"]), BAD_STRINGS + ["clamp"]),
                  "tracking_gain": (st.sampled_from([None, 0.0, 1.0]), BAD_SCALARS),
                  "derivative_filter": (st.sampled_from([None, 10.0, 100.0]), BAD_SCALARS),
                  "derivative_on": (st.sampled_from(["error", "measurement"]), BAD_STRINGS),
                  "measured_index": (st.integers(0, 3), [4, -1, 2.0, True, "2", None,
                                                         10 ** 400, np.int64(2)]),
                  "wrap": FLAG}, k=10),
         lambda kw: make_pid(**{"kp": -200.0, "ki": -20.0, "kd": -100.0, **kw}), _check_pid, 120),
    Case("PID.update", ("error", "measurement", "dt", "kp", "ki", "kd"),
         _kwargs({"error": real(-1, 1), "measurement": (st.one_of(st.none(), floats(-1, 1)),
                                                        BAD_SCALARS),
                  "pid": (st.just({}), [{"dt": 5e-324}, {"dt": 1e-300}, {"kp": 1e308},
                                        {"kd": -1e308, "dt": 1e-6}])}, k=3),
         _pid_update, _check_float, 60),
    Case("PID.__call__", ("s", "t"),
         _kwargs({"s": STATE, "t": (floats(0, 10), BAD_SCALARS)}, k=3),
         _pid_call, _check_command, 60),
    Case("LQR", ("plant", "Q", "R", "dt", "s_ref", "integral_action", "integral_weight"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "Q": (st.sampled_from([None, [1, 1, 10, 1], np.eye(4)]), ARRAYS),
                  "R": (st.sampled_from([None, 0.01, 1.0]), BAD_SCALARS),
                  "dt": (st.sampled_from([None, 0.01, 0.001]),
                         BAD_SCALARS + [1e300, 1e5, 1e-300]),
                  "s_ref": (st.sampled_from([None, [0.5, 0, 0, 0]]),
                            BAD_VECTORS + [[0, 0, 1.0, 0]]),
                  "integral_action": FLAG,
                  "integral_weight": (st.sampled_from([None, 1.0]), BAD_SCALARS)}),
         lambda kw: LQR(**{"plant": PLANT, **kw}), _check_lqr, 50),
    Case("PID back-calculation", ("kp", "ki", "kd", "tracking_gain", "output_limits",
                                  "anti_windup", "derivative_filter", "s", "error",
                                  "dt"),
         _kwargs({"kp": (st.sampled_from(EXTREME_GAINS), [math.nan]),
                  "ki": (st.sampled_from(EXTREME_GAINS), [math.inf]),
                  "kd": (st.sampled_from(EXTREME_GAINS), [np.float64(-1e308)]),
                  "tracking_gain": (st.sampled_from([None, 0.0, 1.0, 1e3, 1999.0, 2000.0,
                                                     1e300, 5e-324]), BAD_SCALARS),
                  "output_limits": (st.sampled_from([(-1.0, 1.0), (-500.0, 500.0),
                                                     (None, 5.0)]), [(1, -1)]),
                  "anti_windup": (st.sampled_from(["back-calculation", "clamp"]), ["none"]),
                  "derivative_filter": (st.sampled_from([None, 100.0]), [1e300]),
                  "dt": (st.sampled_from([1e-3, 0.01]), [1e-300]),
                  "s": (st.sampled_from([np.array([0, 0, 0.1, 0], dtype=object),
                                         np.array([0, 0, Fraction(-1, 2), 0], dtype=object),
                                         [0.0, 0.0, 3.0, 0.0]]), BAD_VECTORS)}, k=12),
         _pid_calls, _check_pid_calls, 120),
    Case("LQR extreme g", ("plant", "g", "Q", "R", "dt", "integral_action",
                           "integral_weight"),
         _kwargs({"g": (st.sampled_from([1e-300, 1e-30, 1e-3, 9.8, 1e3, 1e30, 1e300]),
                        [5e-324, 1e308, math.inf]),
                  "Q": (st.sampled_from([None, np.zeros((4, 4)), np.eye(4), [1, 1, 10, 1]]),
                        ARRAYS),
                  "R": (st.sampled_from([None, 1.0, 1e-300]), BAD_SCALARS),
                  "dt": (st.sampled_from([None, 0.01]), [1e-300]),
                  "integral_action": (st.booleans(), [1]),
                  "integral_weight": (st.sampled_from([None, np.uint8(200), 1.0, 1e300,
                                                       np.float32(1e-30)]), BAD_SCALARS)},
                 k=10),
         _lqr_extreme_g, _check_lqr, 60),
    Case("Sensor", ("outputs", "resolution", "noise_std", "bias", "delay", "name"),
         _kwargs({"outputs": (st.sampled_from([("x", "theta"), ("theta",),
                                               ("x", "x_dot", "theta", "theta_dot")]),
                              [("phi",), ("theta", "x"), (), "theta", None, ("x", "x"), 3,
                               [b"x"]]),
                  "resolution": (st.sampled_from([0.0, 1e-3]), BAD_SCALARS + [[-1e-3, 0.0]]),
                  "noise_std": (st.sampled_from([0.0, 1e-2]), BAD_SCALARS),
                  "bias": (st.sampled_from([0.0, -1e-3]), BAD_SCALARS),
                  "delay": (st.sampled_from([0.0, 0.01]), BAD_SCALARS),
                  "name": (st.just("rig"), [None, 3, b"x"])}, k=7),
         _sensor_call, _check_sensor, 80),
    Case("LQR.__call__", ("s", "t"),
         _kwargs({"s": STATE, "t": (floats(0, 10), BAD_SCALARS)}, k=3),
         _lqr_call, _check_command, 40),
    Case("simulate", ("plant", "controller", "s0", "t_final", "dt", "integrator",
                      "disturbance", "seed", "theta_limit", "record_info", "sensor",
                      "sensor.delay"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "controller": (st.sampled_from([PID(-200, -20, -100), LQR_PAPER]),
                                 [None, PLANT, "pid", lambda t, s: 0.0,
                                  PID(-200, -20, -100, dt=0.0015),
                                  PID(1e308, 1e308, 1e308)]),
                  "s0": STATE, "t_final": T_FINAL, "dt": DT, "integrator": INTEGRATOR,
                  "disturbance": (st.sampled_from([None, lambda t: 1.0]), [3.0, "f"]),
                  "seed": (st.sampled_from([None, 0, 7]), BAD_SCALARS + [-1, 2 ** 70]),
                  "theta_limit": THETA_LIMIT, "record_info": FLAG,
                  "sensor": (st.sampled_from([None, FULL_STATE, ENCODERS,
                                              Sensor(outputs=("theta",), noise_std=1e-3),
                                              Sensor(noise_std=[0, 0, 1e-3, 0], delay=0.002)]),
                             ["encoders", 3, Sensor(delay=1e6)])}, k=11),
         lambda kw: _simulate_call(kw),
         _check_traj, 150),
    Case("simulate_pid_batch", ("plant", "gains", "s0", "t_final", "dt", "integrator", "pid",
                                "theta_limit", "record", "parallel"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "gains": GAINS3,
                  "s0": (st.one_of(state(), st.lists(state(), min_size=2, max_size=2)),
                         BAD_VECTORS),
                  "t_final": T_FINAL, "dt": DT, "integrator": INTEGRATOR,
                  "pid": (st.sampled_from([None, PID(0, 0, 0, dt=2e-3)]),
                          [PID(0, 0, 0), PID(0, 0, 0, dt=1.5e-3), "pid", LQR_PAPER]),
                  "theta_limit": THETA_LIMIT, "record": FLAG, "parallel": OPT_FLAG}, k=10),
         lambda kw: _batch_call(simulate_pid_batch, {"plant": PLANT, "gains": [-200, -20, -100],
                                                     "s0": [0, 0, 0.1, 0], "t_final": 0.02,
                                                     **kw}),
         _check_batch, 150),
    Case("simulate_feedback_batch", ("plant", "K", "s0", "t_final", "dt", "integrator",
                                     "s_ref", "u_ref", "controller_dt", "controller dt",
                                     "theta_limit", "record", "parallel"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "K": (st.sampled_from([np.asarray(LQR_PAPER.K), [[1, 2, -300, -50]] * 2]),
                        BAD_VECTORS + [[1e308] * 4]),
                  "s0": STATE, "t_final": T_FINAL, "dt": DT, "integrator": INTEGRATOR,
                  "s_ref": (st.sampled_from([None, [0.1, 0, 0, 0]]), BAD_VECTORS),
                  "u_ref": real(-1, 1),
                  "controller_dt": (st.sampled_from([None, 0.01]),
                                    BAD_SCALARS + [1e300, 1.5e-3]),
                  "theta_limit": THETA_LIMIT, "record": FLAG, "parallel": OPT_FLAG}, k=10),
         lambda kw: _batch_call(simulate_feedback_batch,
                                {"plant": PLANT, "K": np.asarray(LQR_PAPER.K),
                                 "s0": [0, 0, 0.1, 0], "t_final": 0.02, **kw}),
         _check_batch, 100),
    Case("Trajectory", ("t", "s", "u", "info", "completed", "message", "dt", "meta"),
         _kwargs({"s": (st.just(np.zeros((4, 4)) + 0.1), TRAJ_STATES),
                  "u": (st.just(np.zeros(3)), ARRAYS + [np.full(3, np.nan),
                                                        np.full(3, 1e300)]),
                  "t": (st.just(np.arange(4) * 1e-3), ARRAYS + [np.full(4, np.inf)]),
                  "info": (st.just({"p": np.zeros(3)}), [{"p": np.zeros(2)}, None, 3.0,
                                                         {"p": "abc"}]),
                  "completed": FLAG, "message": (st.just("done"), [None, 3, b"x"]),
                  "dt": DT, "meta": (st.just({"a": 1}), [None, 3, "meta"])}, k=8),
         lambda kw: Trajectory(**_traj_kwargs(kw)), _check_traj, 100),
    Case("compute_metrics", ("traj", "t", "s", "u", "dt", "completed"),
         _kwargs({"s": (st.just(np.zeros((4, 4)) + 0.1), TRAJ_STATES),
                  "u": (st.just(np.zeros(3)), [np.full(3, 1e300), np.full(3, 1e150)]),
                  "dt": (st.sampled_from([1e-3, 0.1]), [1e300, 1e200, 5e-324]),
                  "completed": FLAG, "n": (st.sampled_from([1, 3]), [0])}, k=5),
         _metrics_call, _check_metrics_result, 60),
    Case("tune_pid", ("plant", "s0", "t_final", "dt", "objective", "gain_weight",
                      "initial_gains", "method", "bounds", "pid", "theta_limit", "seed",
                      "popsize", "maxiter", "tol", "polish", "progress", "options",
                      "controller dt"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "s0": STATE, "t_final": (st.sampled_from([0.05, 0.0305]),
                                           BAD_SCALARS + [1e12, 1e9]),
                  "dt": DT, "objective": (st.sampled_from(["rmse", "mae", "itae"]),
                                          BAD_STRINGS),
                  "gain_weight": real(0.0, 1e-3),
                  "initial_gains": GAINS3,
                  "method": (st.sampled_from(["BFGS", "Nelder-Mead",
                                              "differential_evolution"]), BAD_STRINGS),
                  "bounds": (st.just(None), BOUNDS),
                  "pid": (st.just(None), [PID(0, 0, 0), "pid", PID(0, 0, 0, dt=1.5e-3)]),
                  "seed": (st.sampled_from([None, 0, 3]), BAD_SCALARS + [-1, 2 ** 40]),
                  "popsize": (st.just(2), [0, -1, 2.0, 10 ** 9, True, None]),
                  "polish": FLAG, "progress": (st.just(False), ["no", 1, None])}, k=12),
         lambda kw: tune(**{"plant": PLANT, "t_final": 0.05, "maxiter": 2,
                                "options": {"maxiter": 2}, **kw}),
         _check_tuning, 50),
    Case("margins", ("plant", "controller", "derivative_filter"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "controller": (st.sampled_from([PID(-308.08, -63.55, -94.96),
                                                  PID(-200, 0, -100), LQR_PAPER]),
                                 [None, "pid", PLANT, 3.0]),
                  "derivative_filter": (st.sampled_from([None, 50.0]), BAD_SCALARS)}, k=4),
         lambda kw: margins(**{"plant": PLANT, "controller": PID(-200, -20, -100), **kw}),
         _check_margins, 30),
    Case("pid_stability_region", ("plant", "kp", "ki", "kd", "derivative_filter"),
         _kwargs({"plant": (GOOD_PLANT, BAD_PLANTS),
                  "kp": (st.sampled_from([-200.0, np.linspace(-400, 0, 5)]),
                         BAD_SCALARS + [np.full(3, np.nan)]),
                  "ki": real(-100, 0), "kd": real(-200, 0),
                  "derivative_filter": (st.sampled_from([None, 50.0]), BAD_SCALARS)}, k=6),
         lambda kw: pid_stability_region(**{"plant": PLANT, "kp": -200.0, "ki": -20.0,
                                            "kd": -100.0, **kw}),
         _check_region, 40),
]


def warm_up() -> None:
    """Compile (or load) every kernel the cases run, so that numba's first compilation,
    which can take tens of seconds on a cold cache, is not counted against the time bound."""
    k = np.asarray(LQR_PAPER.K)
    for parallel in (False, True):
        for record in (False, True):
            simulate_pid_batch(PLANT, [[-200, -20, -100]] * 4, [0, 0, 0.1, 0], 0.01,
                               settings=BatchSettings(record=record, parallel=parallel))
            simulate_feedback_batch(PLANT, np.vstack([k] * 4), [0, 0, 0.1, 0], 0.01,
                                    settings=BatchSettings(record=record, parallel=parallel))
    simulate(PLANT, PID(-200, -20, -100), [0, 0, 0.1, 0], 0.01)
    tune_pid(PLANT, t_final=0.01, search=SearchSettings(options={"maxiter": 1}))


@pytest.fixture(scope="module", autouse=True)
def _compiled_kernels():
    warm_up()


class _Hang(BaseException):
    pass


def _on_alarm(signum, frame):
    raise _Hang()


def _bounded_call(case: Case, kwargs: dict, time_bound: float | None):
    """``case.call(kwargs)``; with a ``time_bound`` (s of wall-clock time), ``_Hang`` when
    it has not returned by then."""
    if time_bound is None:
        return case.call(dict(kwargs))
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, time_bound)
    t0 = time.perf_counter()
    try:
        result = case.call(dict(kwargs))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
    if time.perf_counter() - t0 > time_bound:      # returned from C code after the bound
        raise _Hang()
    return result


def classify(case: Case, kwargs: dict, time_bound: float | None = None) -> tuple[str, str]:
    """``(outcome, detail)`` of one call (see the module notes); ``hang`` only when a
    ``time_bound`` (s of wall-clock time) is given, as the benchmark does, never in a test."""
    try:
        result = _bounded_call(case, kwargs, time_bound)
    except _Hang:
        return "hang", f"no return within {time_bound} s"
    except (ValueError, TypeError) as exc:
        if _names_in(str(exc), case.names):
            return "clear", f"{type(exc).__name__}: {exc}"
        return "other", f"{type(exc).__name__} naming no argument: {exc}"
    except Exception as exc:        # noqa: BLE001 - classified, not hidden
        return "other", f"{type(exc).__name__}: {exc}"
    try:
        problem = case.check(result, kwargs) if case.check is _check_command \
            else case.check(result)
    except (ValueError, TypeError) as exc:   # e.g. compute_metrics on a returned trajectory
        return "nonfinite", f"checking the result raised {exc!r}"
    return ("nonfinite", problem) if problem else ("ok", "")


def make_test(case: Case):
    """The property-based test of one case: every draw ends ``ok`` or ``clear``."""
    strategy = case.strategy
    if case.known is not None:
        strategy = strategy.filter(lambda kw: not any(map(case.known, kw.values())))

    @pytest.mark.slow
    @settings(max_examples=case.max_examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(kwargs=strategy)
    def test(kwargs):
        outcome, detail = classify(case, kwargs)
        assert outcome in ("ok", "clear"), f"{case.name}(**{kwargs!r}) -> {outcome}: {detail}"

    test.__name__ = f"test_fuzz_{re.sub(r'[^A-Za-z0-9]+', '_', case.name).strip('_')}"
    test.__doc__ = f"{case.name}: only clear errors naming an argument, finite results."
    return test


def install_tests(cases, namespace) -> None:
    """Put the test of each case (:func:`make_test`) into ``namespace``, a test module's
    globals, under its name."""
    for case in cases:
        test = make_test(case)
        namespace[test.__name__] = test


install_tests(CASES, globals())
