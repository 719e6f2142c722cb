"""The success verdict: one rule, judged alike on a trajectory and on the kernels' statistics,
with a criterion that changes in one place."""
import math

import numpy as np
import pytest

from analysis import BatchSettings, rollout_batch
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import (BALANCE_TOLERANCE, BALANCE_WINDOW, DEFAULT_TRACK, Criterion,
                              balance_window_start, failure_masks, judge, success, success_mask,
                              tail_max_abs_theta)
from controllers import LQR
from plant import PAPER, CartPole

DT = 1e-3


def _traj(theta, x=None, completed=True):
    n = len(theta) - 1
    s = np.zeros((n + 1, 4))
    s[:, 2] = theta
    if x is not None:
        s[:, 0] = x
    return Trajectory(t=np.arange(n + 1) * DT, s=s, u=np.zeros(n), completed=completed,
                      message="completed" if completed else "diverged: test", dt=DT)


def test_the_balance_window_is_the_last_round_window_over_dt_states():
    assert balance_window_start(5000, 1e-3) == 4001           # states 4001 .. 5000: 1000
    assert balance_window_start(1000, 1e-3) == 1              # never s0
    assert balance_window_start(300, 1e-3) == 1
    assert balance_window_start(5000, 1e-3, window=0.5) == 4501
    assert (BALANCE_TOLERANCE, BALANCE_WINDOW) == (0.01, 1.0)


def test_a_criterion_changes_the_verdict_in_one_place():
    theta = np.r_[np.full(2501, 0.2), np.full(500, 0.001)]    # balanced only in the last 0.5 s
    tr = _traj(theta)
    assert not success(tr).ok and "last 1 s" in success(tr).reason
    assert success(tr, criterion=Criterion(window=0.5)).ok
    assert success(_traj(np.full(3001, 0.02)), criterion=Criterion(tolerance=0.05)).ok
    on = _traj(np.zeros(3001), x=np.minimum(np.linspace(0.0, 3.0, 3001), 2.0))   # at rest
    assert success(on).ok and not success(on, criterion=Criterion(track=1.5)).ok
    assert success(on, 2.0).ok and not success(on, 1.99).ok     # |x| <= track


@pytest.mark.parametrize("kw,name", [({"tolerance": 0.0}, "tolerance"),
                                     ({"window": -1.0}, "window"), ({"track": 0.0}, "track"),
                                     ({"tolerance": math.nan}, "tolerance")])
def test_a_bad_criterion_names_its_field(kw, name):
    with pytest.raises(ValueError, match=name):
        Criterion(**kw)


def test_judge_names_every_failed_test():
    v = judge(False, "diverged: x", math.nan, 9.0, math.nan, Criterion(track=3.0))
    assert not v.ok and v.reason == "diverged: x; left the track: max |x| = 9 m > 3 m"
    v = judge(True, "completed", 0.5, 1.0, 0.0, Criterion(track=3.0))
    assert not v.ok and v.reason.startswith("not balanced: max |theta| = 0.5 rad")
    assert judge(True, "completed", 0.0099, 3.0, 0.0, Criterion(track=3.0)) == (True,
                                                                                 "balanced")
    # four significant figures: 0.01003 is not printed as 0.0100, 3.011 m not as 3.01
    v = judge(True, "completed", 0.01003, 3.011, 0.02, Criterion(track=3.0))
    assert v.reason == ("not balanced: max |theta| = 0.01003 rad in the last 1 s (needs < "
                        "0.01); cart not settled: 0.02 m/s (needs < 0.01); left the track: "
                        "max |x| = 3.011 m > 3 m")


def test_the_kernels_statistics_and_the_trajectory_are_judged_alike():
    """The LQR from 0.3 rad (balanced, 0.54 m out), 1.0 rad (falls past the theta limit)
    and 0.05 rad (rocks in the friction dead zone by about 0.02 rad), in one fused batch."""
    plant = CartPole(PAPER)
    batch = rollout_batch(plant, LQR(plant), [[0, 0, 0.3, 0], [0, 0, 1.0, 0], [0, 0, 0.05, 0]],
                          4.0, settings=BatchSettings(theta_limit=1.2))
    for track in (None, 0.5, math.inf):
        crit = Criterion(track=track)
        mask = success_mask(batch.completed, batch.tail_max_abs_theta, batch.max_abs_x,
                            batch.end_speed, crit)
        expect = [success(batch.trajectory(i), criterion=crit).ok for i in range(3)]
        np.testing.assert_array_equal(mask, expect)
    assert [success(batch.trajectory(i)).reason.split(":")[0] for i in range(3)] == [
        "balanced", "diverged", "not balanced"]
    assert success(batch.trajectory(0), 0.5).reason.startswith("left the track")
    fails = failure_masks(batch.completed, batch.tail_max_abs_theta, batch.max_abs_x,
                          batch.end_speed, Criterion(track=0.5))
    assert [list(fails[k]) for k in ("diverged", "not balanced", "off track")] == [
        [False, True, False], [False, False, True], [True, True, False]]


def test_success_refuses_what_is_not_a_trajectory():
    with pytest.raises(TypeError, match="traj"):
        success(np.zeros((3, 4)))
    with pytest.raises(TypeError, match="criterion"):
        success(_traj(np.zeros(3)), criterion=0.01)


def test_the_trajectory_tail_and_the_kernels_differ_by_a_rounding_at_most():
    """The rule takes an in-range angle as it is; the kernel wraps with wrap_angle,
    (a + pi) - pi, which can move it by one rounding of pi (2 ** -51 rad at most)."""
    from analysis.evaluation.verdict import tail_max_abs_theta
    from controllers.pid import wrap_angle

    plant = CartPole(PAPER)
    s0 = [[0, 0, a, w] for a in (0.3, -0.7, 0.05) for w in (0.0, 1.5)]
    batch = rollout_batch(plant, LQR(plant), s0, 3.0)
    for i in range(len(s0)):
        tr = batch.trajectory(i)
        mine = tail_max_abs_theta(tr, batch.t.size - 1)
        assert abs(mine - batch.tail_max_abs_theta[i]) <= 2.0 ** -51
    assert abs(wrap_angle(0.01)) < 0.01                        # the knife edge the rule avoids
    assert not success(_traj(np.full(301, 0.01))).ok


def test_every_experiment_judges_the_cart_on_the_default_track():
    """DEFAULT_TRACK is 5 m and a Scenario without a track has it; the paper's rod-only rule
    (an unlimited track) says so when the cart ends beyond it."""
    from analysis.scenarios.scenario import Scenario
    from analysis.evaluation.verdict import DEFAULT_TRACK

    assert DEFAULT_TRACK == 5.0
    assert Scenario().track == 5.0 and Scenario(track=None).track == math.inf
    t = np.arange(3001) * DT
    away = _traj(np.zeros(3001), x=2.0 * t)              # rod up, cart ends 6 m away
    assert success(away, 5.0) == (False, "cart not settled: 2 m/s (needs < 0.01); left the "
                                         "track: max |x| = 6 m > 5 m")
    v = success(away, math.inf)
    assert v.ok and v.reason == ("balances the rod; the cart ends 6 m away; a success by the "
                                 "paper's criterion only")
    near = _traj(np.zeros(3001), x=1.5 * t)              # ends at 4.5 m: plainly balanced
    assert success(near, math.inf) == (True, "balanced")


def test_a_bounded_persistent_oscillation_is_named_a_limit_cycle():
    """0.02 rad at 2 Hz (4 sign changes a second, not decaying) is a limit cycle; the same
    oscillation decaying, or a slow one-signed drift, is only 'not balanced'."""
    from analysis.evaluation.verdict import limit_cycle

    n = 5000
    t = np.arange(n + 1) * DT
    cycle = _traj(0.02 * np.sin(2 * math.pi * 2.0 * t + 0.3))
    text = limit_cycle(cycle)
    assert text is not None and text.startswith("limit cycle of 0.02 rad")
    # with a dead zone named and the force inside it, the cause is named
    u = np.full(n, 5.0)
    inside = Trajectory(t=cycle.t, s=cycle.s, u=u, completed=True, dt=DT)
    assert "from the friction dead zone" in limit_cycle(inside, dead_zone=29.4)
    assert "100 % of the time" in limit_cycle(inside, dead_zone=29.4)
    v = success(inside, 5.0, dead_zone=29.4)
    assert not v.ok and v.reason.startswith("not balanced: limit cycle of 0.02 rad from the "
                                            "friction dead zone")
    decaying = _traj(0.2 * np.exp(-0.4 * t) * np.sin(2 * math.pi * 2.0 * t + 0.3))
    tail = np.max(np.abs(decaying.s[-1000:, 2]))
    assert tail > BALANCE_TOLERANCE and limit_cycle(decaying) is None     # it decays
    drift = _traj(0.02 + 0.0 * t)
    assert limit_cycle(drift) is None                                       # no sign change
    fall = _traj(0.5 * np.sin(2 * math.pi * 2.0 * t))
    assert limit_cycle(fall) is None                    # beyond LIMIT_CYCLE_BOUND: no cycle
    assert success(fall, 5.0).reason.startswith("not balanced: max |theta|")


def test_wrap_keeps_angles_in_range_bit_for_bit():
    from analysis.evaluation.verdict import wrap

    a = np.array([-math.pi, -1.0, 0.0, 1e-17, 3.0, math.pi, 2 * math.pi - 0.01, -7.0])
    w = wrap(a)
    assert np.array_equal(w[:5], a[:5])
    assert w[5] == -math.pi and w[6] == pytest.approx(-0.01, abs=1e-15)
    assert w[7] == pytest.approx(-7.0 + 2 * math.pi, abs=1e-15)


def test_a_drifting_cart_fails_alike_in_the_kernels_and_on_the_trajectory():
    """The paper's PID balances the rod while its cart runs away at metres per second: on a
    (long) track that is a failure by the settled-cart test, in the fused batch and on the
    recorded trajectory alike; end_speed is the last second's displacement over 1 s."""
    from analysis.evaluation.verdict import SETTLED_SPEED, end_speed
    from controllers import PID
    from controllers.pid import PAPER_GAIN_SETS

    plant = CartPole(PAPER)
    batch = rollout_batch(plant, PID(*PAPER_GAIN_SETS["RMSE"]),
                          [[0, 0, math.pi / 4, 0], [0, 0, -0.3, 0]], 12.0,
                          settings=BatchSettings(record=True))
    crit = Criterion(track=1e4)
    mask = success_mask(batch.completed, batch.tail_max_abs_theta, batch.max_abs_x,
                        batch.end_speed, crit)
    for i in range(2):
        tr = batch.trajectory(i)
        by_hand = abs(tr.s[12000, 0] - tr.s[11000, 0]) / (1000 * 1e-3)
        assert batch.end_speed[i] == end_speed(tr) == pytest.approx(by_hand, rel=1e-12)
        assert batch.end_speed[i] > SETTLED_SPEED and batch.tail_max_abs_theta[i] < 0.01
        v = success(tr, criterion=crit)
        assert not v.ok and v.reason.startswith("cart not settled: ")
        assert mask[i] == v.ok
        assert success(tr).ok                     # no track: the rod-only rule passes it
    fails = failure_masks(batch.completed, batch.tail_max_abs_theta, batch.max_abs_x,
                          batch.end_speed, crit)
    assert list(fails["not settled"]) == [True, True]
    assert not fails["not balanced"].any() and not fails["off track"].any()


@pytest.mark.parametrize("field", ["tolerance", "window", "track"])
def test_the_criterion_stores_each_field_checked_as_a_float_and_names_it(field):
    """An integer or numpy number is kept as the float the check returns (in the field
    itself), and a bad value's message begins with the field's own name."""
    c = Criterion(**{field: np.int64(2)})
    assert type(getattr(c, field)) is float and getattr(c, field) == 2.0
    with pytest.raises(ValueError, match=rf"^{field} must be > 0"):
        Criterion(**{field: -1.0})


def test_the_rod_must_stay_strictly_below_the_tolerance_and_the_cart_end_counts():
    """The criterion is ``max |theta| < tolerance`` over the window: exactly at the tolerance
    is not balanced, the next float below is. A balanced run on an unlimited track whose
    cart ends beyond the default track (judged on the final state itself, not the one before
    it; on the boundary is within) is a success by the paper's criterion only."""
    at = _traj(np.full(3001, BALANCE_TOLERANCE))
    below = _traj(np.full(3001, np.nextafter(BALANCE_TOLERANCE, 0.0)))
    assert not success(at).ok and success(below).ok
    assert tail_max_abs_theta(below, 5) == np.nextafter(BALANCE_TOLERANCE, 0.0)
    x = np.zeros(3001)
    x[-1] = DEFAULT_TRACK * 1.5                  # only the final state is off the track
    assert success(_traj(np.zeros(3001), x=x)) == (
        True, "balances the rod; the cart ends 7.5 m away; a success by the paper's "
              "criterion only")
    x[-1] = DEFAULT_TRACK                        # on the boundary: still on the track
    assert success(_traj(np.zeros(3001), x=x)) == (True, "balanced")
