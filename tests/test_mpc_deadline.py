"""The MPC's deadline logic on a controlled clock: a solve is cut at the first iteration
callback that finds the clock past the deadline, the IPOPT retry is skipped after it, misses
are reported in ``last_info`` (against ``dt`` without a deadline), a stress of hard starts
(far-off initial states on perturbed plants) keeps every call within a bound derived from the
clock's ticks, and the force stays finite and within the limit.

The clock is the MPC's private seam ``_clock`` (``time.perf_counter`` by default): here a
clock that advances one tick per reading, so every outcome is the same on any machine under
any load. How long the real clock overshoots a deadline is a measurement, not a test:
``python benchmarks/bench_deadline.py`` prints it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from controllers import MPC, MPCSettings
from plant import PAPER, CartPole, Loop

NOMINAL = CartPole(PAPER)
TICK = 2.0 ** -8            # s per clock reading: binary fractions keep the sums exact
FAR_OFF = [0.9, -1.5, 1.1, 2.5]      # the cold SQP needs about 20 iterations from here


class TickingClock:
    """A clock that advances ``tick`` seconds at every reading (0: a frozen clock)."""

    def __init__(self, tick):
        self.tick, self.now, self.readings = tick, 0.0, 0

    def __call__(self):
        self.now += self.tick
        self.readings += 1
        return self.now


def on_clock(mpc, tick):
    """``mpc`` with its deadline clock replaced by a :class:`TickingClock`."""
    clock = TickingClock(tick)
    mpc._clock = clock
    return mpc, clock


def hard_starts(n, seed=0):
    """Perturbed plants (M, m, l within +-30 %) and far-off initial states."""
    low = np.array([-1.0, -2.0, -1.2, -3.0])
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        s0 = rng.uniform(low, -low)
        f = rng.uniform(0.7, 1.3, size=3)
        out.append((NOMINAL.with_params(M=PAPER.M * f[0], m=PAPER.m * f[1],
                                        l=PAPER.l * f[2]), s0))
    return out


def test_a_frozen_clock_never_cuts_the_solve():
    # the clock never passes the deadline: the cold far-off solve runs to convergence
    mpc, clock = on_clock(MPC(NOMINAL, settings=MPCSettings(deadline=4 * TICK)), 0.0)
    u = mpc(0.0, FAR_OFF)
    info = mpc.last_info
    assert info["solver_status"] == 0 and info["deadline_missed"] == 0.0
    assert info["solve_time"] == 0.0 and info["iterations"] > 3
    assert math.isfinite(u) and abs(u) <= PAPER.force_limit
    # the budget, the start, a callback after each iteration 0..n, the end
    assert clock.readings == 1 + 1 + (info["iterations"] + 1) + 1


def test_the_deadline_cuts_the_solve_at_the_first_callback_past_it():
    """Readings, one tick each: the budget's start (1: the deadline falls at 1 + 4 = 5
    ticks), the solve's start (2), the iteration callbacks at 3, 4 and 5 (the third finds the
    clock at the deadline and stops the SQP after its iterations 0, 1, 2), the check before
    an IPOPT retry (6: past the deadline, so no retry) and the end (7): 5 ticks of solve."""
    mpc, clock = on_clock(MPC(NOMINAL, settings=MPCSettings(deadline=4 * TICK)), TICK)
    u = mpc(0.0, FAR_OFF)
    info = mpc.last_info
    assert clock.readings == 7
    assert info["iterations"] == 2
    assert info["solve_time"] == 5 * TICK
    assert info["deadline_missed"] == 1.0
    assert info["solver_status"] != 0                       # it fell back
    assert math.isfinite(u) and abs(u) <= PAPER.force_limit


@pytest.mark.parametrize("ticks, missed", [(0.8, 0.0), (1.0, 0.0), (1.25, 1.0)])
def test_deadline_misses_are_counted_against_dt_without_one(ticks, missed):
    # no deadline, no callback: two readings, the solve takes one tick of ticks * dt
    mpc = MPC(NOMINAL, horizon=10)
    assert mpc.deadline is None
    mpc, clock = on_clock(mpc, ticks * mpc.dt)
    mpc(0.0, [0.0, 0.0, 0.05, 0.0])
    assert mpc.last_info["solver_status"] == 0 and clock.readings == 2
    assert mpc.last_info["solve_time"] == pytest.approx(ticks * mpc.dt, rel=1e-15)
    assert mpc.last_info["deadline_missed"] == missed


@pytest.mark.parametrize("tick, missed", [(0.0, 0.0), (TICK, 0.0), (8 * TICK, 1.0)])
def test_rti_is_not_cut_and_reports_misses(tick, missed):
    # the RTI's one QP is never cut; a call longer than its deadline (4 ticks) is a miss
    mpc, clock = on_clock(MPC(NOMINAL,
                              settings=MPCSettings(solver="rti", deadline=4 * TICK)), tick)
    mpc(0.0, [0.0, 0.0, 0.05, 0.0])
    assert mpc.last_info["solver_status"] == 0
    assert mpc.last_info["solve_time"] == tick
    assert mpc.last_info["deadline_missed"] == missed


@pytest.mark.slow
def test_every_call_ends_within_a_tick_of_the_deadline_under_hard_starts():
    """The cut comes at the callback reading the deadline; after it at most the retry check
    and the end are read, so no solve lasts longer than ``deadline + TICK`` on this clock
    (the solve's own start is a tick after the budget's)."""
    deadline = 8 * TICK
    mpc, _ = on_clock(MPC(NOMINAL, settings=MPCSettings(deadline=deadline)), TICK)
    missed, cut_solves, times = 0, 0, []
    for plant, s0 in hard_starts(8):
        tr = simulate(plant, mpc, s0, 1.0, integrator="rk4", loop=Loop(theta_limit=math.pi / 2))
        r = round(mpc.dt / tr.dt)
        st, dm = tr.info["solve_time"][::r], tr.info["deadline_missed"][::r]
        assert np.all(dm[st > deadline] == 1.0)             # every slow call is reported
        assert np.all(np.isfinite(tr.u)) and np.all(np.abs(tr.u) <= PAPER.force_limit)
        missed += int(dm.sum())
        cut_solves += int(np.sum((dm == 1.0) & (tr.info["solver_status"][::r] != 0)))
        times.append(st)
    assert max(np.concatenate(times)) <= deadline + TICK
    assert cut_solves > 0 and missed > 0          # the stress does reach the deadline


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_deadline_is_named(bad):
    with pytest.raises(ValueError, match="deadline"):
        MPC(NOMINAL, settings=MPCSettings(deadline=bad))


class _Misses:
    """A 10 ms controller that misses its deadline on every third call."""

    dt = 0.01

    def __init__(self):
        self.reset()

    def reset(self):
        self._k = 0
        self.last_info = {"solve_time": 0.0, "deadline_missed": 0.0}

    def __call__(self, t, s):
        self._k += 1
        self.last_info = {"solve_time": 1e-3, "deadline_missed": float(self._k % 3 == 0)}
        return 0.0


def _misses_factory(plant, dt=None):
    return _Misses()


def test_comparison_rows_count_the_misses_once_per_sample():
    from analysis.experiments.compare import format_value, run_pair
    from analysis.scenarios.scenario import Scenario

    sc = Scenario(name="misses", s0=(0.0, 0.0, 0.0, 0.0), t_final=1.0)
    row, _ = run_pair(sc, "m", _misses_factory)
    assert row.deadline_misses == 33                     # calls 3, 6, ..., 99 of 100
    assert format_value("deadline_misses", row.deadline_misses) == "33"
