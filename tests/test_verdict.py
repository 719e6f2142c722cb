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


def test_the_batch_masks_judge_the_tolerance_strictly_as_the_verdict_does():
    """Three hand-built runs whose window holds ``|theta|`` exactly at the tolerance, one
    float below it and one float above it: by the rule's definition (``max |theta| <
    tolerance``) only the one below is balanced. Their statistics, computed by hand from the
    constant angle (the window's maximum is the constant itself), go through the batch masks,
    which must say the same as the rule on the recorded runs; the same at the settled speed's
    and the track's boundaries (``speed < settled_speed``, ``|x| <= track``)."""
    tol = BALANCE_TOLERANCE
    angles = [tol, np.nextafter(tol, 0.0), np.nextafter(tol, 1.0)]
    runs = [_traj(np.full(3001, a)) for a in angles]
    completed = np.ones(3, dtype=bool)
    tail = np.array(angles)                       # a constant angle is its own maximum
    zeros = np.zeros(3)
    fails = failure_masks(completed, tail, zeros, zeros)
    assert fails["not balanced"].tolist() == [True, False, True]
    ok = success_mask(completed, tail, zeros, zeros)
    assert ok.tolist() == [False, True, False]
    assert ok.tolist() == [success(r).ok for r in runs]
    # the settled speed: exactly at it is not settled (strict), as judge says
    crit = Criterion(track=5.0)
    speed = np.array([crit.settled_speed, np.nextafter(crit.settled_speed, 0.0)])
    fails = failure_masks([True, True], [0.0, 0.0], [0.0, 0.0], speed, crit)
    assert fails["not settled"].tolist() == [True, False]
    assert [judge(True, "", 0.0, 0.0, v, crit).ok for v in speed] == [False, True]
    # the track: on the boundary is on it, the next float beyond is off
    x = np.array([5.0, np.nextafter(5.0, 6.0)])
    fails = failure_masks([True, True], [0.0, 0.0], x, [0.0, 0.0], crit)
    assert fails["off track"].tolist() == [False, True]
    # completion given as integers 1/0 is read as booleans (not a bitwise not of 1 and 0)
    fails = failure_masks([1, 0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert fails["diverged"].dtype == bool and fails["diverged"].tolist() == [False, True]
    assert fails["not balanced"].tolist() == [False, False]


def _square(n, amp, flips=(3200, 3400), before=None):
    """``theta`` over states ``0 .. n``: ``+amp`` with the states ``flips[0] .. flips[1] - 1``
    at ``-amp`` (two sign changes there); ``before`` (when given) is the peak put at state 1,
    inside the span before the closing window."""
    th = np.full(n + 1, amp)
    if flips:
        th[flips[0]:flips[1]] = -amp
    if before is not None:
        th[1] = before
    return th


def test_the_limit_cycle_rule_at_each_of_its_boundaries():
    """Hand-built square waves against each clause of the limit-cycle rule (``dt`` = 1 ms,
    a 1 s window of 1000 states, a 3 s span of 3000): the run must hold the window and the
    span before it (n >= 4000 steps); the window's peak must be in ``[LIMIT_CYCLE_FLOOR,
    LIMIT_CYCLE_BOUND)``; at least two sign changes over the last 3 s (a zero sample is no
    sign); the window's peak at least 0.8 of the span before's (0.05 against 0.0625 is
    exactly 0.8); the text only from the tolerance up, with the dead zone's share counted
    strictly inside it."""
    from analysis.evaluation.verdict import (LIMIT_CYCLE_BOUND, LIMIT_CYCLE_FLOOR, limit_cycle,
                                             limit_cycle_amplitude)

    amp = 0.05
    assert limit_cycle_amplitude(_traj(_square(4000, amp))) == amp       # just long enough
    assert limit_cycle_amplitude(_traj(_square(3999, amp, (3199, 3399)))) == 0.0
    assert limit_cycle(_traj(_square(4000, amp))) == (
        "limit cycle of 0.05 rad (2 sign changes in the last 3 s, not decaying)")
    assert limit_cycle_amplitude(_traj(_square(4000, amp, (3200, 4001)))) == 0.0  # one change
    minus = _square(4000, -amp, None)
    minus[3500] = 0.0                                    # a zero between two negatives
    assert limit_cycle_amplitude(_traj(minus)) == 0.0
    # the window's peak against the span before: 0.8 exactly is not decaying
    assert limit_cycle_amplitude(_traj(_square(4000, amp, before=0.0625))) == amp
    assert limit_cycle_amplitude(_traj(_square(4000, amp, before=np.nextafter(0.0625, 1.0)))) \
        == 0.0
    # the bound (excluded) and the floor (included)
    assert limit_cycle_amplitude(_traj(_square(4000, LIMIT_CYCLE_BOUND))) == 0.0
    below = np.nextafter(LIMIT_CYCLE_BOUND, 0.0)
    assert limit_cycle_amplitude(_traj(_square(4000, below))) == below
    assert limit_cycle_amplitude(_traj(_square(4000, LIMIT_CYCLE_FLOOR))) == LIMIT_CYCLE_FLOOR
    assert limit_cycle_amplitude(_traj(_square(4000, np.nextafter(LIMIT_CYCLE_FLOOR, 0.0)))) \
        == 0.0
    # below the tolerance a cycle is reported by its amplitude but is no failure's reason
    assert limit_cycle(_traj(_square(4000, BALANCE_TOLERANCE))) is not None
    small = np.nextafter(BALANCE_TOLERANCE, 0.0)
    assert limit_cycle(_traj(_square(4000, small))) is None
    assert limit_cycle_amplitude(_traj(_square(4000, small))) == small
    # a run that did not complete has no cycle
    assert limit_cycle_amplitude(_traj(_square(4000, amp), completed=False)) == 0.0
    # the dead zone's share: |u| strictly inside it over the window's 1000 forces
    tr = _traj(_square(4000, amp))
    u = np.full(4000, 29.4)                              # on the dead zone's edge: outside
    u[-250:] = 10.0                                      # a quarter of the window inside
    with_u = Trajectory(t=tr.t, s=tr.s, u=u, completed=True, dt=DT)
    assert limit_cycle(with_u, dead_zone=29.4) == (
        "limit cycle of 0.05 rad from the friction dead zone (2 sign changes in the last 3 s, "
        "not decaying, |u| inside the 29.4 N dead zone 25 % of the time)")
    u[-250:] = 29.4
    assert limit_cycle(Trajectory(t=tr.t, s=tr.s, u=u, completed=True, dt=DT),
                       dead_zone=29.4) == limit_cycle(tr)
    # a longer window (2 s) moves both the window and the span before it
    crit = Criterion(window=2.0)
    assert limit_cycle_amplitude(_traj(_square(5000, amp, (4200, 4400))), crit) == amp
    assert limit_cycle_amplitude(_traj(_square(4999, amp, (4200, 4400))), crit) == 0.0


def test_the_masks_read_the_speed_and_the_criterion_settled_speed_field():
    """``success_mask`` judges the speed it is given (exactly at the settled speed: not
    settled) on a track; an unlimited settled speed is accepted and stored as ``inf``, and a
    bad one is named. The ``dtype=float`` conversions of ``failure_masks``' statistics are
    equivalent to none for what callers pass (numbers compare the same as integers or
    floats): their mutants are equivalent."""
    crit = Criterion(track=5.0)
    speed = [crit.settled_speed, np.nextafter(crit.settled_speed, 0.0)]
    ok = success_mask([True, True], [0.0, 0.0], [0.0, 0.0], speed, crit)
    assert ok.tolist() == [False, True]
    assert Criterion(settled_speed=math.inf).settled_speed == math.inf
    c = Criterion(settled_speed=np.int64(2))
    assert type(c.settled_speed) is float and c.settled_speed == 2.0
    with pytest.raises(ValueError, match=r"^settled_speed must be > 0"):
        Criterion(settled_speed=-1.0)


def test_the_rule_in_words_for_each_kind_of_track():
    """The caption's sentence, written out for each case: the rod-only rule (unlimited
    track), a finite track (speed and track named), the rule in general (no track known),
    without a speed test, with a window that is not a second, and the criterion's own track."""
    from analysis.evaluation.verdict import describe

    rod = "no divergence, |theta| < 0.01 rad"
    assert describe(track=math.inf) == rod + " over the last second"
    assert describe(track=5.0) == (rod + " and mean cart speed < 0.01 m/s over the last "
                                   "second, |x| <= 5 m throughout")
    assert describe() == (rod + " over the last second; on a track also a settled cart (mean "
                          "speed < 0.01 m/s over the last second) and |x| <= track throughout")
    no_speed = Criterion(settled_speed=math.inf)
    assert describe(no_speed) == rod + " over the last second; on a track also |x| <= track " \
                                       "throughout"
    assert describe(no_speed, track=3.0) == rod + " over the last second, |x| <= 3 m throughout"
    assert describe(Criterion(window=0.5, tolerance=0.02), track=math.inf) == (
        "no divergence, |theta| < 0.02 rad over the last 0.5 s")
    assert describe(Criterion(track=2.0)) == (rod + " and mean cart speed < 0.01 m/s over the "
                                              "last second, |x| <= 2 m throughout")


def test_the_margins_of_a_verdict_beside_their_limits():
    """Each graded test with its value, limit and unit; the speed only where the cart is
    judged (a finite track and a finite settled speed), the track only where finite, NaN
    values left out; ``passed`` strictly below the limit except on the track (``<=``) and
    ``relative`` the share of the limit to spare, by hand."""
    from analysis.evaluation.verdict import Margin, margins

    got = margins(0.01003, 0.002, 3.011, Criterion(track=3.0))
    assert got == (Margin("balanced", 0.01003, 0.01, "rad"),
                   Margin("settled", 0.002, 0.01, "m/s"), Margin("on track", 3.011, 3.0, "m"))
    assert [m.text() for m in got] == ["0.01003 vs 0.01 rad", "0.002 vs 0.01 m/s",
                                       "3.011 vs 3 m"]
    assert margins(0.005, 0.002, 3.0) == (Margin("balanced", 0.005, 0.01, "rad"),)
    assert margins(0.005, 0.002, 3.0, Criterion(track=math.inf)) == (
        Margin("balanced", 0.005, 0.01, "rad"),)
    assert margins(0.005, 0.002, 3.0, Criterion(track=4.0, settled_speed=math.inf)) == (
        Margin("balanced", 0.005, 0.01, "rad"), Margin("on track", 3.0, 4.0, "m"))
    assert margins(math.nan, math.nan, math.nan, Criterion(track=3.0)) == ()
    assert margins(math.nan, 0.002, 1.0, Criterion(track=3.0))[0].test == "settled"
    assert all(type(v) is float for m in got for v in (m.value, m.limit))
    assert Margin("on track", 3.0, 3.0, "m").passed and not Margin("on track", 3.5, 3.0,
                                                                   "m").passed
    assert not Margin("balanced", 0.01, 0.01, "rad").passed
    assert Margin("balanced", 0.0075, 0.01, "rad").passed
    assert Margin("on track", 3.75, 3.0, "m").relative == -0.25      # (3 - 3.75) / 3


def test_a_verdict_is_marginal_within_the_fraction_of_a_limit():
    """With values exact in binary (relative 0.25 of a limit of 1): a success is marginal
    when one of its tests is within the fraction (on the boundary counts), a failure when
    every test it fails is; the fraction must lie in (0, 1)."""
    from analysis.evaluation.verdict import Margin, is_marginal

    near_pass = Margin("balanced", 0.75, 1.0, "rad")            # relative 0.25
    far_pass = Margin("on track", 0.25, 1.0, "m")               # relative 0.75
    near_fail = Margin("balanced", 1.25, 1.0, "rad")            # relative -0.25
    far_fail = Margin("on track", 2.0, 1.0, "m")                # relative -1
    assert is_marginal([near_pass], 0.25) and not is_marginal([near_pass], 0.125)
    assert is_marginal([far_pass, near_pass], 0.25)
    assert not is_marginal([far_pass], 0.5)
    assert is_marginal([near_fail, far_pass], 0.25)             # the only failure is near
    assert not is_marginal([near_fail, far_fail], 0.25)         # one failure is far
    assert is_marginal([near_fail, Margin("settled", 1.25, 1.0, "m/s")], 0.25)
    assert not is_marginal([], 0.25)
    assert is_marginal([Margin("balanced", 0.0096, 0.01, "rad")])  # 4 % < the default 5 %
    for bad in (0.0, 1.0, -0.1, "0.1", None):
        with pytest.raises(ValueError, match=r"^fraction must be in \(0, 1\)"):
            is_marginal([near_pass], bad)


def test_the_window_statistics_count_back_from_the_steps_asked_for():
    """``end_speed`` and ``tail_max_abs_theta`` by hand on ``x = t^2`` and ``theta = t /
    100`` over 3 s at 1 ms: the window of the last 1000 steps starts after state 2000, so the
    speed is ``(3^2 - 2^2) / 1 = 5``; over 0.5 s it is ``(9 - 2.5^2) / 0.5 = 5.5``; asked for
    2000 steps, ``(2^2 - 1^2) / 1 = 3``; a run asked for more steps than it took, or for none,
    has no window (0.0)."""
    from analysis.evaluation.verdict import end_speed

    t = np.arange(3001) * DT
    tr = _traj(t / 100.0, x=t * t)
    assert end_speed(tr) == pytest.approx(5.0, rel=1e-12)
    assert end_speed(tr, window=0.5) == pytest.approx(5.5, rel=1e-12)
    assert end_speed(tr, n_steps=2000) == pytest.approx(3.0, rel=1e-12)
    assert end_speed(tr, n_steps=np.int64(2000)) == pytest.approx(3.0, rel=1e-12)
    assert end_speed(tr, n_steps=4000) == 0.0
    assert end_speed(tr, n_steps=0) == 0.0
    assert tail_max_abs_theta(tr) == pytest.approx(0.03, rel=1e-12)
    assert tail_max_abs_theta(tr, n_steps=5000) == 0.0            # the window is past the end
    assert tail_max_abs_theta(tr, n_steps=3999) == pytest.approx(0.03, rel=1e-12)  # one state


def test_the_limit_cycle_windows_are_the_ones_stated():
    """Which states each part of the rule reads (n = 4000, a window of k = 1000 states
    ``n-k+1 .. n``, the span before it ``n-k-span+1 .. n-k``, the sign changes over the last
    ``span`` states ``n-span+1 .. n``): a peak on the window's first state counts, one on the
    state before it is the span's; the sign changes are counted from state 1001 on, in the
    text. Equivalent: extending the span before into the window (its peak is then the larger
    of the two, and the window's peak is at least 0.8 of itself)."""
    from analysis.evaluation.verdict import limit_cycle, limit_cycle_amplitude

    n, k = 4000, 1000
    first = _square(n, 0.05)
    first[n - k + 1] = 0.06                          # the window's first state
    assert limit_cycle_amplitude(_traj(first)) == 0.06
    before = _square(n, 0.05)
    before[n - k] = 0.0625                           # the span's last state: 0.05 / 0.0625 = 0.8
    assert limit_cycle_amplitude(_traj(before)) == 0.05
    before[n - k] = np.nextafter(0.0625, 1.0)        # beyond 0.8: decaying
    assert limit_cycle_amplitude(_traj(before)) == 0.0
    assert limit_cycle_amplitude(_traj(_square(n, 0.05, before=0.0625))) == 0.05   # state 1
    count = _square(n, 0.05, flips=(3500, 3501))
    count[1001] = -0.05                              # the span's first state: one more change
    assert "3 sign changes" in limit_cycle(_traj(count))
    count[1001] = 0.05
    count[999:1001] = -0.05                          # before the span: not counted
    assert "2 sign changes" in limit_cycle(_traj(count))
    # a window of two states is enough to judge, of one is not
    two = _square(3002, 0.05, flips=(2000, 2100))
    assert limit_cycle_amplitude(_traj(two), Criterion(window=0.002)) == 0.05
    assert limit_cycle_amplitude(_traj(two), Criterion(window=0.001)) == 0.0
    # a dead zone below 1 N is still named (a zero one never is: |u| < 0 cannot hold, so
    # ``dead_zone >= 0`` for ``> 0`` is equivalent)
    cyc = _traj(_square(n, 0.05))
    u = Trajectory(t=cyc.t, s=cyc.s, u=np.full(n, 0.1), completed=True, dt=DT)
    assert "from the friction dead zone" in limit_cycle(u, dead_zone=0.5)


def test_a_track_given_beside_a_criterion_keeps_its_other_fields():
    """``success(traj, track, criterion=...)``: the track replaces the criterion's own, its
    settled speed stays (a cart at 0.1 m/s passes 0.5 m/s and fails the default 0.01); a
    criterion that is not one is named by its type."""
    t = np.arange(3001) * DT
    tr = _traj(np.zeros(3001), x=0.1 * t)            # 0.1 m/s throughout
    assert success(tr, 5.0, criterion=Criterion(settled_speed=0.5)).ok
    assert not success(tr, 5.0).ok
    with pytest.raises(TypeError, match=r"^criterion must be a Criterion or None, got float$"):
        success(tr, criterion=0.01)


# Equivalent mutants of ``success`` (mutmut): computing the window's statistics or ``max |x|``
# also for a run that did not complete or has no track (``judge`` reads them only when
# completed, and ``max |x|`` only with a track), and looking for a limit cycle also when the
# rod is balanced (``limit_cycle`` returns None below the tolerance: its amplitude is the same
# window maximum as the balance input).
def test_the_verdict_on_a_recorded_run_names_each_failure_in_order():
    """``success`` on hand-built runs: a diverged run's reason is its message; a cycle of
    exactly the tolerance is a limit cycle (not balanced, ``max |theta| < tolerance`` fails),
    named before the track's failure and without a dead zone unless one is given; the speed
    is judged over the criterion's own window (a cart that stops 0.6 s before the end is
    settled over 0.5 s, not over 1 s)."""
    diverged = _traj(np.zeros(11), completed=False)
    assert success(diverged) == (False, "diverged: test")
    with pytest.raises(TypeError, match=r"^traj must be a Trajectory, got ndarray$"):
        success(np.zeros((3, 4)))
    n = 4000
    s = _traj(_square(n, BALANCE_TOLERANCE)).s.copy()
    s[:, 0] = 6.0                                          # off a 5 m track throughout
    cyc = Trajectory(t=np.arange(n + 1) * DT, s=s, u=np.full(n, 0.1), completed=True, dt=DT)
    v = success(cyc, 5.0)
    assert v.ok is False
    assert v.reason == ("not balanced: limit cycle of 0.01 rad (2 sign changes in the last "
                        "3 s, not decaying); left the track: max |x| = 6 m > 5 m")
    t = np.arange(3001) * DT
    x = np.minimum(t, 2.4)                                 # 1 m/s until 2.4 s, then still
    stops = _traj(np.zeros(3001), x=x)
    assert success(stops, 5.0, criterion=Criterion(window=0.5)).ok
    assert not success(stops, 5.0).ok
