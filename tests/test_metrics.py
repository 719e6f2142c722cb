"""Metrics against a hand-built trajectory with values worked out by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import Trajectory, compute_metrics, simulate, simulate_pid_batch
from analysis.simulation.fused import ST_SUM_T_ABS_TH
from analysis.evaluation.metrics import Metrics
from controllers import PID
from plant import PAPER, CartPole

DT = 0.5


def make_traj(theta, x=None, x_dot_final=-0.1, u=None, completed=True):
    theta = np.asarray(theta, dtype=float)
    n = theta.size - 1
    s = np.zeros((n + 1, 4))
    s[:, 2] = theta
    if x is not None:
        s[:, 0] = x
    s[-1, 1] = x_dot_final
    u = np.zeros(n) if u is None else np.asarray(u, dtype=float)
    return Trajectory(t=np.arange(n + 1) * DT, s=s, u=u, completed=completed, dt=DT)


THETA = [1.0, 0.5, -0.2, 0.1, 0.01, 0.005, 0.0]          # s0 first, then N = 6 states
X = [0.0, 0.3, -0.8, 0.2, 0.1, 0.05, 0.02]
U = [10.0, -20.0, 5.0, 0.0, 1.0, -1.0]


def test_hand_built_trajectory():
    m = compute_metrics(make_traj(THETA, X, -0.1, U))
    # sums over the N = 6 states after each step (s0 = 1.0 excluded)
    sq = 0.25 + 0.04 + 0.01 + 0.0001 + 0.000025 + 0.0            # 0.300125
    ab = 0.5 + 0.2 + 0.1 + 0.01 + 0.005 + 0.0                    # 0.815
    assert m.rmse == pytest.approx(math.sqrt(sq / 6), rel=1e-12)
    assert m.mae == pytest.approx(ab / 6, rel=1e-12)
    assert m.ise == pytest.approx(sq * DT, rel=1e-12)
    assert m.iae == pytest.approx(ab * DT, rel=1e-12)
    # t_k = k dt = 0.5, 1, 1.5, 2, 2.5, 3
    assert m.itae == pytest.approx((0.25 + 0.2 + 0.15 + 0.02 + 0.0125 + 0.0) * DT, rel=1e-12)
    # the time to balance: |theta| >= 0.01 rad last at t = 2.0 (0.01), below from t = 2.5 on
    assert m.settling_time == 2.5
    # largest swing past zero: -0.2 against theta0 = +1 -> 20 %
    assert m.overshoot == pytest.approx(20.0, rel=1e-12)
    assert m.peak_force == 20.0
    assert m.rms_force == pytest.approx(math.sqrt(527.0 / 6), rel=1e-12)
    assert m.control_energy == pytest.approx(527.0 * DT, rel=1e-12)
    assert m.max_cart_excursion == 0.8
    assert m.final_cart_position == 0.02
    assert m.final_cart_speed == -0.1
    assert m.final_theta == 0.0
    assert m.success is True
    assert isinstance(m, Metrics)
    d = m.as_dict()
    assert d["rmse"] == m.rmse and len(d) == 15


def test_paper_rmse_convention_excludes_s0():
    """The paper averages over the N states after each step: s0 does not count."""
    m = compute_metrics(make_traj([3.0, 0.0, 0.0, 0.0]))
    assert m.rmse == 0.0 and m.mae == 0.0 and m.ise == 0.0
    m = compute_metrics(make_traj([0.0, 0.3, -0.4]))
    assert m.rmse == pytest.approx(math.sqrt((0.09 + 0.16) / 2), rel=1e-12)
    assert m.mae == pytest.approx(0.35, rel=1e-12)


def test_negative_initial_angle_overshoot():
    m = compute_metrics(make_traj([-0.5, -0.2, 0.1, 0.05, -0.01]))
    assert m.overshoot == pytest.approx(0.1 / 0.5 * 100, rel=1e-12)
    m = compute_metrics(make_traj([-0.5, -0.2, -0.1]))
    assert m.overshoot == 0.0


def test_zero_initial_angle():
    """theta0 = 0: no overshoot defined (0); the settling band (0.01 rad) needs no reference."""
    m = compute_metrics(make_traj([0.0, 1.0, -0.5, 0.015, 0.009, 0.0]))
    assert m.overshoot == 0.0
    assert m.settling_time == 2.0                 # 0.015 at t = 1.5 is the last outside


def test_settling_time_edge_cases():
    """One settling time, the time to balance on 0.01 rad (strictly below), wrapped."""
    assert compute_metrics(make_traj([0.5, 0.4, 0.3, 0.2, 0.1])).settling_time == math.inf
    assert compute_metrics(make_traj([1.0, 0.01, 0.0, 0.0])).settling_time == 1.0  # 0.01 out
    assert compute_metrics(make_traj([0.0, 0.0, 0.0])).settling_time == 0.0
    assert compute_metrics(make_traj([0.1, 0.05, 0.08, 0.09])).settling_time == math.inf
    # a rod that turned over once and stands at 2 pi has settled
    up = compute_metrics(make_traj([3.0, 5.0, 2 * math.pi + 0.001, 2 * math.pi]), wrap=True)
    assert up.settling_time == 1.0
    assert compute_metrics(make_traj([0.0, 0.0], completed=False)).settling_time == math.inf


def test_failed_run_is_reported():
    m = compute_metrics(make_traj([0.1, 0.2, 0.4], completed=False))
    assert m.success is False


def test_bad_input():
    with pytest.raises(TypeError, match="traj"):
        compute_metrics({"s": np.zeros((3, 4))})
    empty = Trajectory(t=[0.0], s=np.zeros((1, 4)), u=np.zeros(0), completed=False)
    with pytest.raises(ValueError, match="traj"):
        compute_metrics(empty)


def test_metrics_of_a_real_run_agree_with_the_fused_statistics():
    plant = CartPole(PAPER)
    s0 = [0.0, 0.0, math.pi / 4, 0.0]
    tr = simulate(plant, PID(-308.08, -63.55, -94.96), s0, 15.0)
    batch = simulate_pid_batch(plant, [(-308.08, -63.55, -94.96)], s0, 15.0)
    m = compute_metrics(tr)
    th = tr.s[1:, 2]
    assert th.size == 15000
    assert m.rmse == pytest.approx(float(np.sqrt(np.sum(th ** 2) / 15000)), rel=1e-12)
    assert m.rmse == pytest.approx(batch.rmse[0], rel=1e-12)
    assert m.mae == pytest.approx(batch.mae[0], rel=1e-12)
    assert m.itae == pytest.approx(batch.stats[0, ST_SUM_T_ABS_TH] * tr.dt, rel=1e-12)
    assert m.peak_force == 500.0                       # the derivative kick saturates
    assert m.final_cart_position == tr.s[-1, 0]


def _rollout(theta, u, x=None, dt=1e-3):
    n = len(u)
    s = np.zeros((n + 1, 4))
    s[:, 2] = theta
    if x is not None:
        s[:, 0] = x
    return Trajectory(t=np.arange(n + 1) * dt, s=s, u=np.asarray(u, dtype=float),
                      completed=True, dt=dt)


def test_the_common_cost_is_the_stated_quadratic_form():
    """J = sum over k >= 1 of (s'Qs + R u^2) dt, on the wrapped angle: a constant state and
    force give it in closed form."""
    from analysis.evaluation.metrics import COST_Q, COST_R, describe_cost, quadratic_cost

    assert COST_Q == (1.0, 1.0, 100.0, 1.0) and COST_R == 1e-4
    n, dt = 2000, 1e-3
    tr = _rollout(np.full(n + 1, 0.1), np.full(n, 100.0), x=np.full(n + 1, 1.0))
    # per second: x 1 m -> 1, theta 0.1 rad -> 100 * 0.01 = 1, u 100 N -> 1e-4 * 1e4 = 1
    assert quadratic_cost(tr) == pytest.approx(3.0 * n * dt, rel=1e-12)
    turned = _rollout(np.full(n + 1, 2 * math.pi + 0.1), np.full(n, 100.0),
                      x=np.full(n + 1, 1.0))
    assert quadratic_cost(turned) == pytest.approx(3.0 * n * dt, rel=1e-9)   # wrapped
    assert "Q = diag(1, 1, 100, 1), R = 0.0001" in describe_cost()
    with pytest.raises(ValueError, match="Q"):
        quadratic_cost(tr, Q=(1, 2, 3))
    with pytest.raises(ValueError, match="R"):
        quadratic_cost(tr, R=-1.0)
    stopped = Trajectory(t=tr.t, s=tr.s, u=tr.u, completed=False, message="diverged",
                         dt=dt)
    assert math.isnan(quadratic_cost(stopped))


def test_time_to_balance_uses_the_success_tolerance():
    """The first time after which |theta| stays strictly below 0.01 rad: theta = 0.02 e^-t
    crosses 0.01 at t = ln 2."""
    from analysis.evaluation.metrics import time_to_balance

    n, dt = 5000, 1e-3
    t = np.arange(n + 1) * dt
    tr = _rollout(0.02 * np.exp(-t), np.zeros(n))
    assert time_to_balance(tr) == pytest.approx(math.log(2.0), abs=dt)
    assert time_to_balance(tr, tolerance=0.03) == 0.0
    assert math.isinf(time_to_balance(_rollout(np.full(n + 1, 0.01), np.zeros(n))))
    # one definition: the metrics' settling time is this time
    assert compute_metrics(tr).settling_time == time_to_balance(tr)


def test_time_saturated_counts_the_steps_at_the_limit():
    from analysis.evaluation.metrics import time_saturated

    u = np.array([500.0, -500.0, 499.0, 0.0, 500.0])
    tr = _rollout(np.zeros(6), u)
    assert time_saturated(tr, 500.0) == pytest.approx(3e-3)
    assert time_saturated(tr, math.inf) == 0.0
    with pytest.raises(ValueError, match="force_limit"):
        time_saturated(tr, 0.0)


def test_wrapped_metrics_equal_the_raw_ones_unless_the_rod_turns_over():
    n = 1000
    th = np.linspace(0.5, 0.0, n + 1)
    tr = _rollout(th, np.zeros(n))
    assert compute_metrics(tr, wrap=True) == compute_metrics(tr)
    over = _rollout(th + 2 * math.pi, np.zeros(n))
    assert compute_metrics(over, wrap=True).rmse == pytest.approx(compute_metrics(tr).rmse,
                                                                  rel=1e-9)
    assert compute_metrics(over).rmse > 6.0


# --- boundaries and refusals, each against a hand calculation --------------------------------
# Equivalent mutants (mutmut, analysis/evaluation/metrics.py): the ``dtype=float`` of
# ``quadratic_cost``'s ``np.asarray(Q)`` (integer weights give the same products and
# comparisons) and of the copies of ``traj.s`` in ``quadratic_cost`` and ``compute_metrics``
# (a Trajectory's states are floats already); "success" dropped from the names exempt from the
# finiteness check (a bool is finite); the text ``'overshoot'`` after ``or`` (shown only for a
# NaN overshoot, which cannot occur: it is a bounded angle over a nonzero finite one); the
# ``invalid="ignore"`` of the ``np.errstate`` around the measures (no operation there makes a
# NaN from finite states and a finite ``dt``: sums of squares and of absolute values times a
# positive step overflow to inf, never to NaN).


def test_the_metrics_refuse_what_is_not_a_trajectory_by_name():
    from analysis.evaluation.metrics import quadratic_cost, time_saturated, time_to_balance

    for call in (compute_metrics, time_to_balance, quadratic_cost,
                 lambda tr: time_saturated(tr, 500.0)):
        with pytest.raises(TypeError, match=r"^traj must be a Trajectory, got dict$"):
            call({"s": np.zeros((3, 4))})
    empty = Trajectory(t=[0.0], s=np.zeros((1, 4)), u=np.zeros(0), completed=False)
    with pytest.raises(ValueError, match=r"^traj has no steps to measure$"):
        compute_metrics(empty)


def test_the_cost_weights_at_their_boundaries():
    """Zero and fractional weights are allowed (``>= 0``), a negative one is not; one step
    costs ``(s_1' Q s_1 + R u_0^2) dt`` by hand; a completed run without steps costs NaN
    (nothing to sum)."""
    from analysis.evaluation.metrics import quadratic_cost

    s = np.array([[0.0, 0.0, 0.0, 0.0], [2.0, 1.0, 0.1, -1.0]])
    one = Trajectory(t=[0.0, 0.5], s=s, u=[10.0], completed=True, dt=0.5)
    # 0.5 * (0.5 * 4 + 0 * 1 + 100 * 0.01 + 1 * 1 + 0.0 * 100) = 0.5 * 4 = 2
    assert quadratic_cost(one, Q=(0.5, 0.0, 100.0, 1.0), R=0.0) == pytest.approx(2.0,
                                                                                 rel=1e-12)
    with pytest.raises(ValueError, match=r"^Q must be 4 finite weights >= 0"):
        quadratic_cost(one, Q=(1.0, 1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match=r"^Q must be"):
        quadratic_cost(one, Q=(1.0, math.inf, 1.0, 1.0))
    none = Trajectory(t=[0.0], s=np.zeros((1, 4)), u=np.zeros(0), completed=True)
    assert math.isnan(quadratic_cost(none))


def test_time_saturated_at_its_tolerance_and_for_a_small_limit():
    """A force exactly ``force_limit (1 - 1e-9)`` is at the limit; any positive limit is
    valid (0.5 N: two of four forces reach it)."""
    from analysis.evaluation.metrics import time_saturated

    edge = 500.0 * (1 - 1e-9)
    tr = _rollout(np.zeros(4), [edge, np.nextafter(edge, 0.0), 0.0])
    assert time_saturated(tr, 500.0) == pytest.approx(1e-3, rel=1e-12)
    small = _rollout(np.zeros(5), [0.5, -0.7, 0.2, 0.0])
    assert time_saturated(small, 0.5) == pytest.approx(2e-3, rel=1e-12)


def test_the_final_angle_and_the_wrap_at_pi():
    """``final_theta`` is the last state's angle (not its rate); with ``wrap`` an angle of
    exactly pi is outside ``[-pi, pi)`` and is measured as -pi."""
    s = np.zeros((3, 4))
    s[:, 2] = [0.2, 0.1, 0.05]
    s[:, 3] = [0.0, -1.0, -2.0]
    tr = Trajectory(t=[0.0, 0.5, 1.0], s=s, u=[0.0, 0.0], completed=True, dt=0.5)
    assert compute_metrics(tr).final_theta == 0.05
    s = s.copy()
    s[-1, 2] = math.pi
    turned = Trajectory(t=[0.0, 0.5, 1.0], s=s, u=[0.0, 0.0], completed=True, dt=0.5)
    assert compute_metrics(turned).final_theta == math.pi
    assert compute_metrics(turned, wrap=True).final_theta == -math.pi


def test_metrics_beyond_the_float_range_are_named_without_a_warning():
    """``dt = 1e300``: ITAE = dt * sum(t_k |theta_k|) = 1e300 * 1e300 * (0.2 + 2 * 0.1 + 3 *
    0.05) overflows, ISE = 1e300 * 0.0525 does not; the error names ITAE alone, and the
    overflow on the way is not a warning (warnings are errors here)."""
    import warnings

    n, dt = 3, 1e300
    s = np.zeros((n + 1, 4))
    s[:, 2] = [0.1, 0.2, 0.1, 0.05]
    tr = Trajectory(t=np.array([0.0, 1.0, 2.0, 3.0]) * dt, s=s, u=np.zeros(n),
                    completed=True, dt=dt)
    # an overshoot beyond the float range is inf, not an error: 0.5 rad past a start of 1e-310
    th = [1e-310, -0.5, 0.0]
    with np.errstate(over="ignore"):         # the overshoot's own division warns (numpy)
        m = compute_metrics(Trajectory(t=[0.0, 0.5, 1.0], s=np.c_[np.zeros((3, 2)), th,
                                                                np.zeros(3)],
                                       u=[0.0, 0.0], completed=True, dt=0.5))
    assert m.overshoot == math.inf and m.peak_force == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^traj: its metrics itae are not finite \(dt "
                                             r"or t too large for the float range\)$"):
            compute_metrics(tr)
        # theta = 1e5 at state 2: ISE = 1e300 * (0.04 + 1e10 + 0.0025) overflows too, IAE =
        # 1e300 * (0.2 + 1e5 + 0.05) does not; both named, in the order of the measures
        s[2, 2] = 1e5
        big = Trajectory(t=tr.t, s=s, u=np.zeros(n), completed=True, dt=dt)
        with pytest.raises(ValueError, match=r"^traj: its metrics ise, itae are not finite"):
            compute_metrics(big)
