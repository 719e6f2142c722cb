"""The harness's ``compute_delay``: none, a fixed latency and the measured solve time; the
scenario key; input checks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from analysis.scenarios.scenario import Scenario
from controllers import LQR
from plant import PAPER, CartPole, Loop

PLANT = CartPole(PAPER)


class Counter:
    """Commands 1, 2, 3, ... N (one per call), reporting a chosen solve time per call."""

    def __init__(self, dt=0.01, solve_times=(0.0,)):
        self.dt = dt
        self._times = solve_times
        self.reset()

    def reset(self):
        self._n = 0
        self.last_info = {"solve_time": 0.0}

    def __call__(self, t, s):
        self.last_info = {"solve_time": self._times[self._n % len(self._times)]}
        self._n += 1
        return float(self._n)


def expected_forces(n_steps, ratio, lags):
    """The force applied at each step, computed from the rule: command i (value i + 1) is
    due at max(ratio i + lag_i, due of command i - 1); the latest due command applies."""
    due, prev = [], -1
    for i in range(-(-n_steps // ratio)):
        prev = max(ratio * i + lags[i % len(lags)], prev)
        due.append(prev)
    u = np.zeros(n_steps)
    for k in range(n_steps):
        ready = [i for i, d in enumerate(due) if d <= k]
        u[k] = ready[-1] + 1 if ready else 0.0
    return u


def test_none_and_zero_latency_are_the_harness_as_before():
    s0 = [0.0, 0.0, 0.3, 0.0]
    ctrl = LQR(PLANT, dt=0.01)
    a = simulate(PLANT, ctrl, s0, 3.0)
    b = simulate(PLANT, ctrl, s0, 3.0, loop=Loop(compute_delay=0.0))
    c = simulate(PLANT, ctrl, s0, 3.0, loop=Loop(compute_delay=None))
    assert np.array_equal(a.s, b.s) and np.array_equal(a.u, b.u)
    assert np.array_equal(a.s, c.s) and "compute_delay" not in c.meta


def test_fixed_latency_is_rounded_up_to_plant_steps():
    tr = simulate(PLANT, Counter(), [0.0, 0.0, 0.0, 0.0], 0.2, loop=Loop(compute_delay=0.0035))
    assert np.array_equal(tr.u, expected_forces(200, 10, [4]))
    assert tr.u[3] == 0.0 and tr.u[4] == 1.0 and tr.u[14] == 2.0
    assert tr.info["u_cmd"][5] == 1.0 and tr.info["u_cmd"][10] == 2.0   # the latest command


@pytest.mark.parametrize("times, lags", [
    ((0.0125,), [13]),                        # longer than the sample: commands queue up
    ((0.015, 0.001, 0.004), [15, 1, 4]),      # a fast solve does not overtake a slow one
])
def test_measured_latency_is_the_controllers_solve_time(times, lags):
    tr = simulate(PLANT, Counter(solve_times=times), [0.0, 0.0, 0.0, 0.0], 0.3,
                  loop=Loop(compute_delay="measured"))
    assert np.array_equal(tr.u, expected_forces(300, 10, lags))


def test_measured_latency_without_a_report_is_none():
    class Plain:
        dt = 0.01

        def reset(self):
            pass

        def __call__(self, t, s):
            return 2.0

    tr = simulate(PLANT, Plain(), [0.0, 0.0, 0.0, 0.0], 0.05, loop=Loop(compute_delay="measured"))
    assert np.all(tr.u == 2.0)


@pytest.mark.parametrize("bad", [-1e-3, math.nan, "later", math.inf])
def test_bad_compute_delay_is_named(bad):
    with pytest.raises(ValueError, match="compute_delay"):
        simulate(PLANT, Counter(), [0.0, 0.0, 0.0, 0.0], 0.05, loop=Loop(compute_delay=bad))


def test_scenario_key_round_trips_and_leaves_the_fused_kernel():
    import tomllib

    for value in (0.02, "measured"):
        sc = Scenario(name="lag", compute_delay=value, t_final=1.0)
        back = Scenario.from_mapping(tomllib.loads(sc.to_toml()))
        assert back == sc and back.noisy
    assert not Scenario(name="plain").noisy
    with pytest.raises(ValueError, match="compute_delay"):
        Scenario(compute_delay="soon")
    tr = Scenario(name="lag", compute_delay=0.0035, t_final=0.2).simulate(Counter())
    assert np.array_equal(tr.u, expected_forces(200, 10, [4]))
