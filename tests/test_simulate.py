"""The rollout harness and the fused compiled paths.

The generic harness is checked against what a test controller observes (sample times, held
outputs, noise, delay) and against hand-made disturbance-equivalent runs; the fused paths are
checked against the generic harness (the brief's "proven equal") and their in-kernel
statistics against sums over the recorded arrays.
"""
from __future__ import annotations

import math
from dataclasses import FrozenInstanceError, replace
from types import MappingProxyType

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from analysis import (BatchSettings,
    BatchResult,
    Trajectory,
    simulate,
    simulate_feedback_batch,
    simulate_pid_batch,
)
from analysis.simulation.fused import (ST_DONE, ST_MAX_ABS_U, ST_MAX_ABS_X, ST_STATUS,
                                       ST_SUM_ABS_TH, ST_SUM_T_ABS_TH, ST_SUM_TH2, ST_SUM_U2,
                                       ST_THD, ST_X)
from controllers import PID, PIDSettings
from tests.flat_options import pid as make_pid
from plant import CTMS, PAPER, CartPole, Loop, Sensor
from plant.sensors import noise_sensor

PAPER_GAINS = [(-200.0, 0.0, 0.0), (-200.0, 0.0, -100.0), (-200.0, -20.0, -100.0),
               (-308.08, -63.55, -94.96)]
INTEGRATORS = ("paper", "euler", "semi-implicit", "rk4")


class Recorder:
    """A test controller that records every call; its output is ``law(t, s)``."""

    def __init__(self, law=lambda t, s: 0.0, dt=None):
        self.law = law
        self.dt = dt
        self.calls = []
        self.n_reset = 0
        self._info = {"calls": 0.0}

    def reset(self):
        self.calls = []
        self.n_reset += 1
        self._info["calls"] = 0.0

    def __call__(self, t, s):
        self.calls.append((t, np.array(s, dtype=float)))
        self._info["calls"] = float(len(self.calls))
        return self.law(t, s)

    @property
    def last_info(self):
        return MappingProxyType(self._info)


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


class LinearFeedback:
    """u = u_ref - K (s - s_ref), the angle deviation wrapped; written independently here."""

    def __init__(self, K, s_ref=(0, 0, 0, 0), u_ref=0.0, dt=None):
        self.K = [float(k) for k in K]
        self.s_ref = [float(r) for r in s_ref]
        self.u_ref = float(u_ref)
        self.dt = dt
        self.last_info = MappingProxyType({})

    def reset(self):
        pass

    def __call__(self, t, s):
        d = [s[0] - self.s_ref[0], s[1] - self.s_ref[1], wrap(s[2] - self.s_ref[2]),
             s[3] - self.s_ref[3]]
        u = self.u_ref
        for k, di in zip(self.K, d):
            u -= k * di
        return u


def lqr_gain(params):
    """LQR on the upright linearisation, from the mass matrix written out here."""
    M, m, l, J, b, g = params.M, params.m, params.l, params.J, params.b, params.g
    Mm = np.array([[M + m, -m * l], [-m * l, J + m * l * l]])
    Minv = np.linalg.inv(Mm)
    # [x'', th''] = Minv @ ([u - b xd, m g l th])
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[[1, 3], 1] = Minv[:, 0] * -b
    A[[1, 3], 2] = Minv[:, 1] * m * g * l
    B = np.zeros((4, 1))
    B[[1, 3], 0] = Minv[:, 0]
    Q = np.diag([10.0, 1.0, 100.0, 1.0])
    R = np.array([[0.01]])
    P = solve_continuous_are(A, B, Q, R)
    return (np.linalg.solve(R, B.T @ P)).ravel()


# -- Trajectory -------------------------------------------------------------------------------
def small_traj(**kw):
    t = np.arange(4) * 0.5
    s = np.arange(16, dtype=float).reshape(4, 4)
    u = np.array([1.0, -2.0, 3.0])
    args = dict(t=t, s=s, u=u, info={"p": [0.1, 0.2, 0.3]}, completed=True, message="completed",
                dt=0.5, meta={"integrator": "paper", "gains": (1.0, 2.0)})
    args.update(kw)
    return Trajectory(**args)


def test_simulate_shapes_and_clock():
    tr = simulate(CartPole(PAPER), PID(-200, -20, -100), [0, 0, 0.1, 0], 0.0105, dt=1e-3)
    n = math.ceil(0.0105 / 1e-3)                        # 11 steps
    assert tr.t.shape == (n + 1,) and tr.s.shape == (n + 1, 4) and tr.u.shape == (n,)
    np.testing.assert_allclose(tr.t, np.arange(n + 1) * 1e-3, rtol=0, atol=1e-15)
    assert tr.n_steps == n and tr.dt == 1e-3 and tr.completed and tr.message
    np.testing.assert_array_equal(tr.x, tr.s[:, 0])
    np.testing.assert_array_equal(tr.theta, tr.s[:, 2])
    for key in ("error", "p", "i", "d", "u_unsat", "u_cmd", "disturbance"):
        assert tr.info[key].shape == (n,)
    assert tr.meta["integrator"] == "paper" and tr.meta["plant"] == "paper"
    # exact multiples are not rounded up by floating-point noise
    assert simulate(CartPole(PAPER), PID(1, 0, 0, dt=0.1), np.zeros(4), 0.3, dt=0.1).n_steps == 3


def test_trajectory_is_immutable():
    s_in = np.arange(16, dtype=float).reshape(4, 4)
    tr = small_traj(s=s_in)
    s_in[0, 0] = 99.0                                   # the trajectory kept its own copy
    assert tr.s[0, 0] == 0.0
    for arr in (tr.t, tr.s, tr.u, tr.info["p"]):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(FrozenInstanceError):
        tr.completed = False
    with pytest.raises(TypeError):
        tr.info["q"] = np.zeros(3)
    with pytest.raises(TypeError):
        tr.meta["x"] = 1


def test_a_batch_marks_the_rollout_that_hit_the_angle_limit_as_not_completed():
    batch = simulate_pid_batch(CartPole(PAPER), [[-200, -20, -100], [-1, 0, 0]], [0, 0, 0.1, 0],
                               1.0, settings=BatchSettings(theta_limit=0.5))
    assert list(batch.completed) == [True, False]


def test_a_trajectory_pickles_whole():
    import pickle

    tr = small_traj(completed=False, message="diverged")
    back = pickle.loads(pickle.dumps(tr))
    assert (back.completed, back.message, back.dt, dict(back.meta)) == (
        tr.completed, tr.message, tr.dt, dict(tr.meta))
    for name in ("t", "s", "u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    np.testing.assert_array_equal(back.info["p"], tr.info["p"])


def test_a_rollout_names_its_status_apart_from_a_solver_status():
    tr = simulate(CartPole(PAPER), PID(-1, 0, 0), [0, 0, 0.1, 0], 1.0, loop=Loop(theta_limit=0.5))
    assert not tr.completed and tr.meta["rollout_status"] == 2      # STATUS_THETA_LIMIT
    assert "status" not in tr.meta


@pytest.mark.parametrize("kw", [dict(s=np.zeros((4, 3))), dict(u=np.zeros(4)),
                                dict(t=np.zeros((4, 1))), dict(info={"p": [1.0, 2.0]})])
def test_trajectory_rejects_inconsistent_shapes(kw):
    with pytest.raises(ValueError):
        small_traj(**kw)


def test_npz_round_trip_is_atomic(tmp_path):
    tr = small_traj(completed=False, message="diverged: |theta| exceeded theta_limit at t = 1 s")
    path = tmp_path / "run.npz"
    assert tr.to_npz(path) == path
    back = Trajectory.from_npz(path)
    for name in ("t", "s", "u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert set(back.info) == {"p"}
    np.testing.assert_array_equal(back.info["p"], tr.info["p"])
    assert (back.completed, back.message, back.dt) == (tr.completed, tr.message, tr.dt)
    assert back.meta["integrator"] == "paper" and list(back.meta["gains"]) == [1.0, 2.0]
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]        # no temporary left
    # overwriting replaces the file whole
    small_traj(u=np.array([7.0, 8.0, 9.0])).to_npz(path)
    np.testing.assert_array_equal(Trajectory.from_npz(path).u, [7.0, 8.0, 9.0])
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]


def test_npz_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "taken"
    target.mkdir()                          # a folder where the file should go: rename fails
    with pytest.raises(OSError):
        small_traj().to_npz(target)
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]
    assert list(target.iterdir()) == []


def test_simulated_trajectory_round_trip(tmp_path):
    tr = simulate(CartPole(PAPER), PID(-200, -20, -100), [0, 0, 0.2, 0], 0.05)
    tr.to_npz(tmp_path / "a.npz")
    back = Trajectory.from_npz(tmp_path / "a.npz")
    np.testing.assert_array_equal(back.s, tr.s)
    assert set(back.info) == set(tr.info)
    for k in tr.info:
        np.testing.assert_array_equal(back.info[k], tr.info[k])


# -- sampling, hold, disturbance, noise, delay ------------------------------------------------
def test_zero_order_hold_with_a_slower_controller():
    ctrl = Recorder(law=lambda t, s: 10.0 * (1 + len(ctrl.calls)), dt=0.005)
    tr = simulate(CartPole(CTMS), ctrl, [0, 0, 0.05, 0], 0.02, dt=0.001, integrator="rk4")
    assert ctrl.n_reset == 1
    times = [t for t, _ in ctrl.calls]
    np.testing.assert_allclose(times, [0.0, 0.005, 0.010, 0.015], atol=1e-15)
    for j, (_, s) in enumerate(ctrl.calls):
        np.testing.assert_array_equal(s, tr.s[5 * j])   # it sees the state at its sample time
    # the law returns 20, 30, 40, 50 (1 + number of calls so far, times 10), each held 5 steps
    np.testing.assert_array_equal(tr.u, np.repeat([20.0, 30.0, 40.0, 50.0], 5))
    np.testing.assert_array_equal(tr.info["calls"], np.repeat([1.0, 2.0, 3.0, 4.0], 5))


@pytest.mark.parametrize("cdt", [0.0015, 0.0005, 0.00333])
def test_controller_dt_must_be_a_multiple(cdt):
    ctrl = Recorder(dt=cdt)
    with pytest.raises(ValueError, match="dt"):
        simulate(CartPole(CTMS), ctrl, np.zeros(4), 0.01, dt=0.001)
    assert ctrl.n_reset == 0 and ctrl.calls == []


def test_force_saturates_at_the_plant_limit():
    tr = simulate(CartPole(PAPER), Recorder(lambda t, s: 1e4 * math.sin(100 * t)), [0, 0, 0.1, 0],
                  0.1)
    assert np.max(np.abs(tr.u)) == 500.0
    np.testing.assert_allclose(tr.info["u_cmd"], 1e4 * np.sin(100 * tr.t[:-1]), rtol=1e-15)
    np.testing.assert_array_equal(tr.u, np.clip(tr.info["u_cmd"], -500, 500))


def test_disturbance_is_an_external_force_added_after_saturation():
    d = lambda t: 100.0 + 30.0 * math.sin(7 * t)       # noqa: E731
    plant = CartPole(PAPER)
    a = simulate(plant, Recorder(lambda t, s: 1e4), [0, 0, 0.1, 0], 0.5, loop=Loop(disturbance=d))
    # same net force from an unlimited actuator that pushes 500 + d(t)
    unlimited = CartPole(replace(PAPER, force_limit=math.inf))
    b = simulate(unlimited, Recorder(lambda t, s: 500.0 + d(t)), [0, 0, 0.1, 0], 0.5)
    np.testing.assert_array_equal(a.s, b.s)
    np.testing.assert_array_equal(a.u, 500.0)
    np.testing.assert_array_equal(a.info["disturbance"], [d(t) for t in a.t[:-1]])


def test_disturbance_moves_a_cart_at_rest():
    plant = CartPole(replace(CTMS, b=0.0))
    tr = simulate(plant, Recorder(), np.zeros(4), 0.001, dt=0.001, integrator="euler",
                  loop=Loop(disturbance=lambda t: 2.0))
    # at theta = 0 the cart equation gives x'' = F J' / (J' (M+m) - m^2 l^2), J' = J + m l^2
    jp = 0.006 + 0.2 * 0.3 ** 2
    assert tr.s[1, 1] == pytest.approx(1e-3 * 2.0 * jp / (jp * 0.7 - (0.2 * 0.3) ** 2), rel=1e-12)


def test_sensor_noise_reproducible_and_with_the_right_spread():
    def run(seed, std):
        ctrl = Recorder(lambda t, s: -50.0 * s[2])
        tr = simulate(CartPole(CTMS), ctrl, [0, 0, 0.01, 0], 2.0, sensor=noise_sensor(std),
                      seed=seed)
        meas = np.array([s for _, s in ctrl.calls])
        return tr, meas

    tr1, m1 = run(7, 0.01)
    tr2, m2 = run(7, 0.01)
    tr3, m3 = run(8, 0.01)
    np.testing.assert_array_equal(tr1.s, tr2.s)
    np.testing.assert_array_equal(m1, m2)
    assert not np.array_equal(m1, m3)
    noise = m1 - tr1.s[:-1]
    assert noise.shape == (2000, 4)
    np.testing.assert_allclose(noise.std(axis=0), 0.01, rtol=0.1)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * 0.01 / math.sqrt(2000))
    # per-entry standard deviations: only theta is noisy
    tr4, m4 = run(7, [0.0, 0.0, 0.02, 0.0])
    noise = m4 - tr4.s[:-1]
    np.testing.assert_array_equal(noise[:, [0, 1, 3]], 0.0)
    assert noise[:, 2].std() == pytest.approx(0.02, rel=0.1)
    # no noise: the controller sees the true state
    tr5, m5 = run(7, 0.0)
    np.testing.assert_array_equal(m5, tr5.s[:-1])


def test_measurement_delay():
    ctrl = Recorder(lambda t, s: -30.0 * s[2] - 5.0 * s[3])
    tr = simulate(CartPole(CTMS), ctrl, [0, 0, 0.1, 0], 0.05, dt=1e-3,
                  sensor=Sensor(delay=0.0031))
    for k, (_, s) in enumerate(ctrl.calls):      # 0.0031 s rounds to 3 steps
        np.testing.assert_array_equal(s, tr.s[max(k - 3, 0)])
    assert not np.array_equal(tr.s, simulate(CartPole(CTMS), ctrl, [0, 0, 0.1, 0], 0.05).s)


# -- divergence -----------------------------------------------------------------------------
def test_theta_limit_stops_the_run():
    plant = CartPole(replace(PAPER, friction="none"))
    tr = simulate(plant, Recorder(), [0, 0, 0.1, 0], 5.0, loop=Loop(theta_limit=1.0))
    assert not tr.completed
    assert "theta_limit" in tr.message
    assert abs(tr.s[-1, 2]) > 1.0 and np.all(np.abs(tr.s[:-1, 2]) <= 1.0)
    assert tr.t.size == tr.s.shape[0] == tr.u.size + 1 < 5001
    assert f"{tr.t[-1]:.6g}" in tr.message


def test_non_finite_state_stops_the_run():
    """An unlimited actuator fed 1e300 N overflows the state within a few steps."""
    plant = CartPole(CTMS)                       # no force limit
    tr = simulate(plant, Recorder(lambda t, s: 1e300), [0, 0, 0.1, 0], 1.0)
    assert not tr.completed
    assert "non-finite" in tr.message and "state" in tr.message
    assert np.all(np.isfinite(tr.s)) and tr.n_steps < 1000
    assert tr.s.shape == (tr.n_steps + 1, 4)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_stops_the_run(bad):
    ctrl = Recorder(lambda t, s: bad if len(ctrl.calls) > 10 else 1.0)
    tr = simulate(CartPole(PAPER), ctrl, [0, 0, 0.1, 0], 1.0)
    assert not tr.completed and "non-finite force" in tr.message
    assert tr.n_steps == 10 and np.all(np.isfinite(tr.s))


def test_non_finite_first_command():
    tr = simulate(CartPole(PAPER), Recorder(lambda t, s: math.nan), [0, 0, 0.1, 0], 1.0)
    assert not tr.completed and tr.n_steps == 0 and tr.s.shape == (1, 4)


# -- the fused PID path equals the generic path ---------------------------------------------
def test_fused_pid_equals_generic_exactly_on_the_papers_runs():
    plant = CartPole(PAPER)
    for theta0 in (math.pi / 4, math.pi / 6):
        s0 = [0.0, 0.0, theta0, 0.0]
        batch = simulate_pid_batch(plant, PAPER_GAINS, s0, 15.0)
        assert batch.s.shape == (4, 15001, 4) and batch.u.shape == (4, 15000)
        for i, g in enumerate(PAPER_GAINS):
            tr = simulate(plant, PID(*g), s0, 15.0)
            np.testing.assert_array_equal(batch.s[i], tr.s)
            np.testing.assert_array_equal(batch.u[i], tr.u)


PID_OPTIONS = {
    "default": {},
    "filter": dict(derivative_filter=50.0),
    "clamp": dict(output_limits=(-100.0, 100.0), anti_windup="clamp"),
    "back-calculation": dict(output_limits=(-150.0, 150.0), anti_windup="back-calculation",
                             tracking_gain=3.0),
    # the default tracking gain follows each row's gains in the batch too
    "back-calculation-default": dict(output_limits=(-150.0, 150.0),
                                     anti_windup="back-calculation"),
    "controller-dt": dict(dt=0.005),
    "measurement": dict(derivative_on="measurement", setpoint=0.02),
}


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("option", list(PID_OPTIONS))
def test_fused_pid_equals_generic_with_options(integrator, option):
    opts = PID_OPTIONS[option]
    plant = CartPole(PAPER)
    s0s = np.array([[0.0, 0.0, math.pi / 4, 0.0], [0.5, -0.2, 0.1, 0.3]])
    gains = np.array([PAPER_GAINS[2], PAPER_GAINS[3]])
    batch = simulate_pid_batch(plant, gains, s0s, 3.0, pid=make_pid(0.0, 0.0, 0.0, **opts),
                               settings=BatchSettings(integrator=integrator))
    for i in range(2):
        tr = simulate(plant, make_pid(*gains[i], **opts), s0s[i], 3.0, integrator=integrator)
        assert tr.completed == batch.completed[i]
        np.testing.assert_allclose(batch.s[i], tr.s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.u[i], tr.u, rtol=1e-12, atol=1e-12)
        tb = batch.trajectory(i)
        np.testing.assert_array_equal(tb.s, batch.s[i])


def test_fused_pid_other_plants_and_measured_index():
    plant = CartPole(CTMS)
    pid = PID(0.0, 0.0, 0.0, dt=0.002,
              settings=PIDSettings(measured_index=0, setpoint=0.1, wrap=False))
    gains = [(20.0, 1.0, 5.0), (5.0, 0.0, 1.0)]
    batch = simulate_pid_batch(plant, gains, [0, 0, 0, 0], 1.0, pid=pid,
                               settings=BatchSettings(integrator="rk4"))
    for i, g in enumerate(gains):
        tr = simulate(plant, PID(*g, dt=0.002,
                                 settings=PIDSettings(measured_index=0, setpoint=0.1, wrap=False)),
                      np.zeros(4), 1.0, integrator="rk4")
        np.testing.assert_allclose(batch.s[i], tr.s, rtol=1e-12, atol=1e-12)


def test_fused_pid_divergence_matches_generic():
    plant = CartPole(PAPER)
    g = (-20.0, 0.0, 0.0)                       # too weak: the rod falls
    batch = simulate_pid_batch(plant, [g], [0, 0, 0.3, 0], 5.0,
                               settings=BatchSettings(theta_limit=1.2))
    tr = simulate(plant, PID(*g), [0, 0, 0.3, 0], 5.0, loop=Loop(theta_limit=1.2))
    assert not tr.completed and not batch.completed[0] and batch.status[0] == 2
    assert batch.n_done[0] == tr.n_steps
    assert batch.messages[0] in tr.message
    np.testing.assert_array_equal(batch.trajectory(0).s, tr.s)
    assert np.all(np.isnan(batch.s[0, tr.n_steps + 1:])) and np.all(np.isnan(batch.u[0, tr.n_steps:]))
    assert batch.rmse[0] == math.inf and batch.mae[0] == math.inf


def test_fused_non_finite_state_reports_the_last_valid_state():
    """A plant without a force limit and an absurd gain overflows to inf within a few steps;
    the batch stops like the generic path and reports the last finite state."""
    plant = CartPole(replace(PAPER, force_limit=math.inf))
    g = (-1e300, 0.0, -1e300)
    batch = simulate_pid_batch(plant, [g], [0, 0, 0.3, 0], 1.0)
    tr = simulate(plant, PID(*g), [0, 0, 0.3, 0], 1.0)
    assert not tr.completed and batch.status[0] == 1 and "non-finite" in tr.message
    m = int(batch.n_done[0])
    assert m == tr.n_steps
    assert np.all(np.isfinite(batch.final_state[0]))
    np.testing.assert_array_equal(batch.final_state[0], tr.s[-1])


# -- batch broadcasting and statistics ------------------------------------------------------
def test_batch_broadcasting():
    plant = CartPole(PAPER)
    gains = np.array(PAPER_GAINS[1:])
    s0 = [0, 0, 0.3, 0]
    a = simulate_pid_batch(plant, gains, s0, 1.0)           # (n, 3) with (4,)
    assert isinstance(a, BatchResult) and len(a) == 3 and a.s0.shape == (3, 4)
    for i in range(3):
        np.testing.assert_array_equal(a.s[i], simulate(plant, PID(*gains[i]), s0, 1.0).s)
    s0s = np.array([[0, 0, 0.3, 0], [0, 0, -0.2, 0.5], [1.0, 0.3, 0.1, 0]])
    b = simulate_pid_batch(plant, gains[1], s0s, 1.0)       # (3,) with (n, 4)
    assert len(b) == 3 and b.gains.shape == (3, 3)
    for i in range(3):
        np.testing.assert_array_equal(b.s[i], simulate(plant, PID(*gains[1]), s0s[i], 1.0).s)
    c = simulate_pid_batch(plant, gains, s0s, 1.0)          # (n, 3) with (n, 4): paired
    for i in range(3):
        np.testing.assert_array_equal(c.s[i], simulate(plant, PID(*gains[i]), s0s[i], 1.0).s)
    with pytest.raises(ValueError, match="rows"):
        simulate_pid_batch(plant, gains[:2], s0s, 1.0)


def test_batch_stats_equal_sums_over_the_recorded_arrays():
    plant = CartPole(PAPER)
    s0s = np.array([[0, 0, math.pi / 4, 0], [0.3, 0, math.pi / 6, -0.2], [0, 0, 0.3, 0],
                    [0, 0, 0.5, 0]])
    gains = np.array(PAPER_GAINS[:3] + [(-20.0, 0.0, 0.0)])   # the last one falls
    res = simulate_pid_batch(plant, gains, s0s, 5.0, settings=BatchSettings(theta_limit=1.5))
    assert list(res.completed) == [True, True, True, False]
    dt = res.dt
    for i in range(4):
        m = int(res.n_done[i])
        th = res.s[i, 1:m + 1, 2]
        x = res.s[i, 1:m + 1, 0]
        u = res.u[i, :m]
        st = res.stats[i]
        assert st[ST_DONE] == m and st[ST_STATUS] == res.status[i]
        assert st[ST_SUM_TH2] == np.sum(th * th)              # numpy's order, to the bit
        assert st[ST_SUM_ABS_TH] == np.sum(np.abs(th))
        t = (np.arange(m) + 1) * dt
        assert st[ST_SUM_T_ABS_TH] == pytest.approx(np.sum(t * np.abs(th)), rel=1e-12)
        assert st[ST_SUM_U2] == pytest.approx(np.sum(u ** 2), rel=1e-12)
        assert st[ST_MAX_ABS_U] == np.max(np.abs(u))
        assert st[ST_MAX_ABS_X] == np.max(np.abs(res.s[i, :m + 1, 0]))   # s0 included
        assert st[ST_MAX_ABS_X] >= np.max(np.abs(x))
        np.testing.assert_array_equal(st[ST_X:ST_THD + 1], res.s[i, m])
        np.testing.assert_array_equal(res.final_state[i], res.s[i, m])
    n = res.t.size - 1
    ok = res.completed
    np.testing.assert_allclose(res.rmse[ok], np.sqrt(np.mean(res.s[ok, 1:, 2] ** 2, axis=1)),
                               rtol=1e-12)
    np.testing.assert_allclose(res.mae[ok], np.mean(np.abs(res.s[ok, 1:, 2]), axis=1), rtol=1e-12)
    assert n == 5000


def test_batch_without_recording_and_in_parallel():
    plant = CartPole(PAPER)
    rng = np.random.default_rng(0)
    gains = np.column_stack([rng.uniform(-400, -150, 8), rng.uniform(-80, 0, 8),
                             rng.uniform(-120, -40, 8)])
    full = simulate_pid_batch(plant, gains, [0, 0, math.pi / 4, 0], 2.0,
                              settings=BatchSettings(parallel=False))
    lean = simulate_pid_batch(plant, gains, [0, 0, math.pi / 4, 0], 2.0,
                              settings=BatchSettings(record=False, parallel=True))
    assert lean.s is None and lean.u is None
    np.testing.assert_array_equal(lean.stats, full.stats)
    with pytest.raises(ValueError, match="record"):
        lean.trajectory(0)


# -- the fused linear-feedback path ---------------------------------------------------------
@pytest.mark.parametrize("params, s_ref, u_ref, cdt, integrator", [
    (CTMS, (0.2, 0.0, 0.0, 0.0), 0.0, None, "rk4"),
    (CTMS, (0.0, 0.0, 0.0, 0.0), 0.05, 0.01, "semi-implicit"),
    # the paper's dead zone (29.4 N) leaves the linear law without authority near upright:
    # a bounded wander, not regulation, but the two paths must still agree
    (PAPER, (0.0, 0.0, 0.0, 0.0), 0.0, None, "paper"),
    (PAPER, (0.0, 0.0, 2 * math.pi, 0.0), 0.0, 0.005, "euler"),      # wrapped deviation
])
def test_feedback_batch_equals_generic(params, s_ref, u_ref, cdt, integrator):
    plant = CartPole(params)
    K = lqr_gain(params)
    Ks = np.array([K, 0.7 * K])
    s0s = np.array([[0.0, 0.0, 0.2, 0.0], [0.1, 0.0, -0.1, 0.2]])
    res = simulate_feedback_batch(plant, Ks, s0s, 3.0, s_ref=s_ref, u_ref=u_ref, controller_dt=cdt,
                                  settings=BatchSettings(integrator=integrator))
    for i in range(2):
        tr = simulate(plant, LinearFeedback(Ks[i], s_ref, u_ref, dt=cdt), s0s[i], 3.0,
                      integrator=integrator)
        assert tr.completed and res.completed[i]
        np.testing.assert_allclose(res.s[i], tr.s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.u[i], tr.u, rtol=1e-12, atol=1e-12)
    # a meaningful run: the rod stays up; without the dead zone LQR brings x to its reference
    assert np.all(np.abs(res.s[:, :, 2] - wrap(s_ref[2])) < 0.5)
    if params.friction == "none":
        np.testing.assert_allclose(res.s[0, -1, [0, 2]], [s_ref[0], 0.0], atol=0.01)


def test_feedback_batch_input_checks():
    plant = CartPole(CTMS)
    with pytest.raises(ValueError, match="K"):
        simulate_feedback_batch(plant, [1.0, 2.0, 3.0], np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="u_ref"):
        simulate_feedback_batch(plant, np.ones(4), np.zeros(4), 1.0, u_ref=math.nan)
    with pytest.raises(ValueError, match="dt"):
        simulate_feedback_batch(plant, np.ones(4), np.zeros(4), 1.0, controller_dt=0.0015)


# -- one plant per rollout in the fused kernels -----------------------------------------------
@pytest.mark.parametrize("friction", ["paper", "coulomb", "none"])
def test_batch_with_a_plant_per_row_equals_simulate_row_by_row(friction):
    from controllers import LQR, PID

    base = CartPole(PAPER).with_params(friction=friction)
    rng = np.random.default_rng(3)
    rows = [base.params.__class__(**{**base.params.as_dict(),
                                     "M": base.params.M * f1, "m": base.params.m * f2,
                                     "l": base.params.l * f3, "mu": base.params.mu * f4})
            for f1, f2, f3, f4 in rng.uniform(0.8, 1.2, (4, 4))]
    s0 = [0.0, 0.0, math.pi / 8, 0.0]
    gains = [-308.08, -63.55, -94.96]
    pid_batch = simulate_pid_batch(base, gains, s0, 3.0, params=rows,
                                   settings=BatchSettings(parallel=True))
    lqr = LQR(base)
    fb_batch = simulate_feedback_batch(base, lqr.K, s0, 3.0, params=rows)
    for j, row in enumerate(rows):
        plant = CartPole(row)
        tr = simulate(plant, PID(*gains), s0, 3.0)
        np.testing.assert_array_equal(pid_batch.trajectory(j).s, tr.s)
        np.testing.assert_array_equal(pid_batch.trajectory(j).u, tr.u)
        tr = simulate(plant, lqr, s0, 3.0)                 # designed on the nominal plant
        np.testing.assert_array_equal(fb_batch.trajectory(j).s, tr.s)


def test_batch_params_are_validated():
    plant = CartPole(PAPER)
    with pytest.raises(TypeError, match="params"):
        simulate_pid_batch(plant, [-200, -20, -100], [0, 0, 0.1, 0], 1.0, params=[1.0])
    with pytest.raises(ValueError, match="params"):
        simulate_pid_batch(plant, [-200, -20, -100], [0, 0, 0.1, 0], 1.0, params=[])
    mixed = [PAPER, plant.with_params(friction="none").params]
    with pytest.raises(ValueError, match="friction"):
        simulate_pid_batch(plant, [-200, -20, -100], [0, 0, 0.1, 0], 1.0, params=mixed)
    with pytest.raises(ValueError, match="rows"):
        simulate_pid_batch(plant, [[-200, -20, -100]] * 2, [0, 0, 0.1, 0], 1.0,
                           params=[PAPER] * 3)


def test_batch_keeps_the_closing_window_and_settling_statistics():
    from analysis.evaluation.verdict import BALANCE_WINDOW
    from analysis.simulation.fused import ST_END_SPEED, ST_LAST_OUTSIDE, ST_TAIL_MAX_ABS_TH
    from analysis.simulation.batch import _stats_of
    from analysis.evaluation.verdict import end_speed
    from analysis.evaluation.metrics import time_to_balance
    from analysis import rollout_batch
    from controllers import LQR
    from controllers.pid import PAPER_GAIN_SETS as SETS

    plant = CartPole(PAPER)
    s0s = np.array([[0, 0, math.pi / 4, 0], [0.2, 0, -0.3, 0.5], [0, 0, 0.3, 0],
                    [0, 0, 3.0, 0]])          # the last starts near hanging
    gains = np.array([SETS["RMSE"], SETS["MAE"], (-20.0, 0.0, 0.0), SETS["RMSE"]])
    res = simulate_pid_batch(plant, gains, s0s, 4.0)
    n_tail = int(round(BALANCE_WINDOW / res.dt))
    for i in range(len(res)):
        tr = res.trajectory(i)
        th = res.s[i, 1:, 2]
        wrapped = np.abs((th[-n_tail:] + math.pi) % (2 * math.pi) - math.pi)
        done = res.completed[i]
        if done:
            assert res.tail_max_abs_theta[i] == pytest.approx(np.max(wrapped), abs=1e-15)
            assert res.settling_time[i] == time_to_balance(tr)
            assert res.end_speed[i] == end_speed(tr, res.t.size - 1)
        else:
            assert res.settling_time[i] == math.inf
        # the generic path computes the same two statistics from a trajectory
        gen = _stats_of(simulate(plant, PID(*gains[i]), s0s[i], 4.0), res.t.size - 1)
        assert gen[ST_TAIL_MAX_ABS_TH] == res.stats[i, ST_TAIL_MAX_ABS_TH]
        assert gen[ST_LAST_OUTSIDE] == res.stats[i, ST_LAST_OUTSIDE]
        assert gen[ST_END_SPEED] == res.stats[i, ST_END_SPEED]
    assert res.settling_time[2] == math.inf                   # Kp too small: it falls
    stopped = simulate_pid_batch(plant, gains[2], s0s[2], 4.0,
                                 settings=BatchSettings(theta_limit=1.0))
    assert not stopped.completed[0] and stopped.settling_time[0] == math.inf
    # an LQR start at theta0 = 0 needs no reference angle: the band is the tolerance
    lqr = rollout_batch(plant, LQR(plant), [0.5, 0, 0, 0], 6.0,
                        settings=BatchSettings(record=True))
    assert lqr.settling_time[0] == time_to_balance(lqr.trajectory(0))
