"""Contract tests: every controller goes through the same checks.

To enrol a controller, append a zero-argument factory to :data:`CONTROLLER_FACTORIES` (each
call must return a fresh, independent instance designed for the ``PAPER`` plant).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Real

import numpy as np
import pytest

from analysis import BatchSettings, margins, rollout_batch, simulate
from controllers import (LQG, LQR, MPC, PID, Controller, ExtendedKalmanFilter, MPCSettings,
                         PIDSettings,
                         FullStateEstimator, Observed, OffsetFreeMPC, PolicyController,
                         SwingUp)
from controllers.base import CompiledLaw, StateFeedbackLoop
from plant import PAPER, CartPole


def toy_law(t, x, x_dot, theta, theta_dot, g, o, mem):
    """A saturated linear law written here, outside the library: u = sat(-g . s)."""
    u = -(g[0] * x + g[1] * x_dot + g[2] * theta + g[3] * theta_dot)
    return min(max(u, -o[0]), o[0]), (mem[0] + 1.0,)     # counts samples (per rollout)


class ToySaturatedFeedback:
    """A controller the library has never seen: it offers both seams and nothing else."""

    def __init__(self, gains=(-294.0, -476.0, 2558.0, 796.0), limit=300.0, dt=None):
        self.gains = tuple(float(v) for v in gains)
        self.limit = float(limit)
        self.dt = dt
        self._mem = (0.0,)
        self._info = {"samples": 0.0}

    def reset(self):
        self._mem = (0.0,)
        self._info["samples"] = 0.0

    def __call__(self, t, s):
        u, self._mem = toy_law(t, float(s[0]), float(s[1]), float(s[2]), float(s[3]),
                               self.gains, (self.limit,), self._mem)
        self._info["samples"] = self._mem[0]
        return u

    @property
    def last_info(self):
        from types import MappingProxyType
        return MappingProxyType(self._info)

    def compiled_law(self):
        return CompiledLaw(toy_law, self.gains, (self.limit,), 1, self.dt, (__file__,))

    def linear_loop(self, derivative_filter=None):
        if derivative_filter is not None:
            raise ValueError("derivative_filter: the toy law has no derivative")
        return StateFeedbackLoop(np.array([self.gains]), np.zeros(4), self.dt, None,
                                 "toy saturated feedback")

class _LinearPolicy:
    """``action = -K obs``, a policy as an RL library would hand it over."""

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, obs):
        return -self.K @ obs


#: name -> zero-argument factory returning a fresh controller for the PAPER plant
CONTROLLER_FACTORIES = {
    "pid-paper": lambda: PID(-200.0, -20.0, -100.0),
    "pid-rmse-optimum": lambda: PID(-308.08, -63.55, -94.96),
    "pid-limited": lambda: PID(-308.08, -63.55, -94.96, output_limits=(-300.0, 300.0)),
    "pid-clamp": lambda: PID(-200.0, -20.0, -100.0, output_limits=(-250.0, 250.0),
                             settings=PIDSettings(anti_windup="clamp")),
    "pid-back-calculation": lambda: PID(-200.0, -20.0, -100.0, output_limits=(-250.0, 250.0),
                                        settings=PIDSettings(anti_windup="back-calculation")),
    "pid-filtered": lambda: PID(-308.08, -63.55, -94.96, derivative_filter=100.0),
    "pid-on-measurement": lambda: PID(-308.08, -63.55, -94.96,
                                      settings=PIDSettings(derivative_on="measurement")),
    "pid-slow-sample": lambda: PID(-300.0, -30.0, -90.0, dt=0.005),
    "lqr": lambda: LQR(CartPole(PAPER)),
    "lqr-integral": lambda: LQR(CartPole(PAPER), integral_action=True),
    "toy-saturated-feedback": lambda: ToySaturatedFeedback(),
    "lqr-friction-compensated": lambda: LQR(CartPole(PAPER), friction_compensation=True),
    "pid-friction-compensated": lambda: PID(-308.08, -63.55, -94.96,
                                            friction_compensation=PAPER),
    "pid-compensated-limited": lambda: PID(-200.0, -20.0, -100.0, output_limits=(-250.0, 250.0), friction_compensation=PAPER.coulomb_force,
                                           settings=PIDSettings(anti_windup="clamp")),
    "mpc": lambda: MPC(CartPole(PAPER)),
    "mpc-track": lambda: MPC(CartPole(PAPER), x_max=3.0),
    "mpc-rti": lambda: MPC(CartPole(PAPER), settings=MPCSettings(solver="rti")),
    "swingup": lambda: SwingUp(CartPole(PAPER)),
    "policy-linear": lambda: PolicyController(_LinearPolicy(LQR(CartPole(PAPER), dt=0.01).K),
                                              dt=0.01),
    # the harness hands these the exact state: the filters read x and theta from it
    "lqg": lambda: LQG(CartPole(PAPER)),
    "lqg-friction-compensated": lambda: LQG(CartPole(PAPER), friction_compensation=True),
    "lqr-ekf": lambda: Observed(LQR(CartPole(PAPER), dt=0.01),
                                ExtendedKalmanFilter(CartPole(PAPER))),
    "observed-full-state": lambda: Observed(LQR(CartPole(PAPER)), FullStateEstimator()),
    "mpc-offset-free-ekf": lambda: OffsetFreeMPC(CartPole(PAPER), horizon=10),
}

#: ``last_info`` keys that are wall-clock measurements (solver timings): reported, but not
#: reproducible from run to run, so the identical-runs check skips them.
TIMING_KEYS = ("solve_time", "feedback_time", "deadline_missed")

PLANT = CartPole(PAPER)
S0 = np.array([0.0, 0.0, math.pi / 12, 0.0])


def names():
    return list(CONTROLLER_FACTORIES)


def probe_states(seed=0, n=30):
    rng = np.random.default_rng(seed)
    s = np.zeros((n, 4))
    s[:, 0] = rng.uniform(-0.5, 0.5, n)
    s[:, 1] = rng.uniform(-0.5, 0.5, n)
    s[:, 2] = rng.uniform(-0.3, 0.3, n)
    s[:, 3] = rng.uniform(-1.0, 1.0, n)
    return s


def drive(ctrl, states):
    period = ctrl.dt if ctrl.dt is not None else 1e-3
    return [float(ctrl(k * period, s.copy())) for k, s in enumerate(states)]


def limits_of(ctrl):
    lo, hi = getattr(ctrl, "output_limits", None) or (-math.inf, math.inf)
    return (-math.inf if lo is None else lo), (math.inf if hi is None else hi)


@pytest.mark.parametrize("name", names())
def test_interface(name):
    ctrl = CONTROLLER_FACTORIES[name]()
    assert isinstance(ctrl, Controller)
    assert ctrl.dt is None or (isinstance(ctrl.dt, Real) and math.isfinite(ctrl.dt)
                               and ctrl.dt > 0)
    assert CONTROLLER_FACTORIES[name]() is not ctrl


@pytest.mark.parametrize("name", names())
def test_reset_restores_the_initial_behaviour(name):
    states = probe_states(0)
    first = drive(CONTROLLER_FACTORIES[name](), states)
    ctrl = CONTROLLER_FACTORIES[name]()
    drive(ctrl, probe_states(1))              # some unrelated history ...
    ctrl.reset()                              # ... forgotten
    assert drive(ctrl, states) == first
    ctrl.reset()
    assert drive(ctrl, states) == first


@pytest.mark.parametrize("name", names())
def test_identical_runs_give_identical_results(name):
    ctrl = CONTROLLER_FACTORIES[name]()
    a = simulate(PLANT, ctrl, S0, 2.0)
    b = simulate(PLANT, ctrl, S0, 2.0)                     # the harness resets it
    c = simulate(PLANT, CONTROLLER_FACTORIES[name](), S0, 2.0)
    for other in (b, c):
        np.testing.assert_array_equal(other.s, a.s)
        np.testing.assert_array_equal(other.u, a.u)
        assert set(other.info) == set(a.info)
        for key in a.info:
            if key not in TIMING_KEYS:
                np.testing.assert_array_equal(other.info[key], a.info[key])


@pytest.mark.parametrize("name", names())
def test_output_within_limits(name):
    ctrl = CONTROLLER_FACTORIES[name]()
    lo, hi = limits_of(ctrl)
    big = probe_states(2) * 20.0               # far from upright: commands saturate
    for u in drive(ctrl, big) + drive(ctrl, probe_states(3)):
        assert math.isfinite(u) and lo <= u <= hi
    tr = simulate(PLANT, CONTROLLER_FACTORIES[name](), [0, 0, math.pi / 4, 0], 3.0)
    assert tr.completed, tr.message
    assert np.all(np.abs(tr.u) <= PAPER.force_limit)
    assert np.all((tr.info["u_cmd"] >= lo) & (tr.info["u_cmd"] <= hi))


@pytest.mark.parametrize("name", names())
def test_last_info_is_a_read_only_mapping(name):
    ctrl = CONTROLLER_FACTORIES[name]()
    ctrl(0.0, S0.copy())
    info = ctrl.last_info
    assert isinstance(info, Mapping)
    keys = set(info)
    for key in keys:
        assert isinstance(key, str)
        assert isinstance(info[key], Real)
    with pytest.raises(TypeError):
        info["injected"] = 1.0
    if keys:
        with pytest.raises(TypeError):
            info[next(iter(keys))] = 1.0
    ctrl(0.001 if ctrl.dt is None else ctrl.dt, S0.copy())
    assert set(ctrl.last_info) == keys                 # stable keys: the harness records them


@pytest.mark.parametrize("name", names())
def test_does_not_modify_the_state_it_reads(name):
    ctrl = CONTROLLER_FACTORIES[name]()
    s = S0.copy()
    ctrl(0.0, s)
    np.testing.assert_array_equal(s, S0)


@pytest.mark.parametrize("name", names())
def test_batch_entry_point_equals_the_generic_harness(name):
    """rollout_batch takes every controller: the fused kernel where a compiled law is
    offered (bit-identical to simulate), simulate per row otherwise."""
    s0 = np.array([[0.0, 0.0, math.pi / 12, 0.0], [0.1, 0.0, -math.pi / 16, 0.2]])
    batch = rollout_batch(PLANT, CONTROLLER_FACTORIES[name](), s0, 2.0,
                          settings=BatchSettings(parallel=False))
    for j in range(2):
        tr = simulate(PLANT, CONTROLLER_FACTORIES[name](), s0[j], 2.0)
        bt = batch.trajectory(j)
        np.testing.assert_array_equal(bt.s, tr.s)
        np.testing.assert_array_equal(bt.u, tr.u)
        assert bool(batch.completed[j]) == tr.completed


def test_a_new_controller_needs_no_change_outside_its_module():
    """The toy law, written in this file, runs in simulate, in the fused batch kernel (with
    its gains varied per row) and in the margin analysis, which reads its linear loop."""
    toy = ToySaturatedFeedback()
    tr = simulate(PLANT, toy, S0, 3.0)
    assert tr.completed and abs(tr.s[-1, 2]) < 0.01
    assert tr.info["samples"][-1] == tr.n_steps        # the info the toy reports is recorded
    rows = np.array([toy.gains, [-250.0, -450.0, 2400.0, 750.0]])
    batch = rollout_batch(PLANT, toy, S0, 3.0, gains=rows)
    np.testing.assert_array_equal(batch.trajectory(0).s, tr.s)
    other = simulate(PLANT, ToySaturatedFeedback(rows[1]), S0, 3.0)
    np.testing.assert_array_equal(batch.trajectory(1).s, other.s)
    m = margins(PLANT, toy)
    # the same loop through LQR's path: u = -K s with K = -gains (sign of the toy law)
    assert m.stable
    poles = np.sort_complex(np.asarray(m.closed_loop_poles))
    from plant import linearize
    sys = linearize(PLANT)
    expect = np.sort_complex(np.linalg.eigvals(np.asarray(sys.A)
                                               - np.asarray(sys.B) @ np.array([toy.gains])))
    np.testing.assert_allclose(poles, expect, rtol=1e-9)
