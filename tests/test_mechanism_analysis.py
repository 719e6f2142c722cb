"""Analysis and tools on any plant: the margins of a state feedback on a mechanism, Monte Carlo
and regions of attraction over its parameters and states, identification of its parameters
from a log, the Gymnasium env and the animation on its geometry.

The references are computed independently of the code under test: python-control's
``stability_margins`` on ``L = K (sI - A)^-1 B`` built here from the linearisation, the
Kalman inequality of a continuous LQR (``|1 + L(jw)| >= 1``), a Pade-approximated delay in
the closed loop, and logs simulated here with known parameters."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import LQR
from plant import linearize
from plant.mechanisms import double_cart_pole, furuta

DOUBLE_Q = np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0])
FURUTA_Q = np.diag([1.0, 0.01, 10.0, 0.01])


@pytest.fixture(scope="module")
def double():
    return double_cart_pole()


@pytest.fixture(scope="module")
def rotary():
    return furuta()


def _lqr_cases(double, rotary):
    return [(double, LQR(double, Q=DOUBLE_Q, R=0.1)), (rotary, LQR(rotary, Q=FURUTA_Q, R=400.0))]


# --------------------------------------------------------------------------- margins
def test_lqr_margins_on_mechanisms_match_python_control(double, rotary):
    """GM, PM and their frequencies equal python-control's on L = K (sI - A)^-1 B built
    directly; the closed-loop poles are eig(A - B K); the open-loop unstable poles are
    encircled once each counter-clockwise (N = -P, Z = 0)."""
    import control as ct

    from analysis.linear import margins

    for mech, lqr in _lqr_cases(double, rotary):
        sys = linearize(mech)
        a, b, k = np.array(sys.A), np.array(sys.B), np.array(lqr.K)
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.ss(a, b, k, 0.0), returnall=True)
        mr = margins(mech, lqr)
        assert mr.stable and mr.consistent, mr.verdict
        # an open-loop unstable loop: the gain may fall to the lower margin, rise forever
        assert mr.gain_margins[1] == math.inf
        lower = [g for g in gm if g < 1.0]
        assert len(lower) == 1
        assert mr.gain_margins[0] == pytest.approx(lower[0], rel=1e-6)
        assert mr.gain_margin_frequencies[0] == pytest.approx(wpc[list(gm).index(lower[0])],
                                                              rel=1e-6)
        i = int(np.argmin(np.abs(pm)))
        assert mr.phase_margin == pytest.approx(pm[i], rel=1e-6)
        assert mr.gain_crossover_frequency == pytest.approx(wgc[i], rel=1e-6)
        np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles),
                                   np.sort_complex(np.linalg.eigvals(a - b @ k)), rtol=1e-8)
        p_ol = int(np.sum(np.linalg.eigvals(a).real > 1e-9))
        assert p_ol >= 1 and mr.open_loop_rhp_poles == p_ol
        assert mr.nyquist_encirclements == -p_ol and mr.closed_loop_rhp_poles == 0


def test_discrete_lqr_margins_on_a_mechanism_match_python_control(rotary):
    """A discrete LQR at 200 Hz: L(z) = K (zI - Ad)^-1 Bd on the zero-order-hold
    linearisation, built directly; the lower gain margin and the phase margin are
    python-control's, and an upper gain margin exists (the sampled loop has one)."""
    import control as ct

    from analysis.linear import margins
    from plant import discretize

    lqr = LQR(rotary, Q=FURUTA_Q, R=400.0, dt=0.005)
    sd = discretize(linearize(rotary), 0.005)
    gm, pm, _, _, wgc, _ = ct.stability_margins(ct.ss(sd.A, sd.B, lqr.K, 0.0, 0.005),
                                                returnall=True)
    mr = margins(rotary, lqr)
    assert mr.stable and mr.dt == 0.005
    # python-control's frequency search finds it to ~1e-6; at the exact margin a pole of
    # Ad - k Bd K sits on the unit circle (to 1e-9 here)
    assert mr.gain_margins[0] == pytest.approx(min(gm), rel=1e-5)
    assert 1.0 < mr.gain_margins[1] < math.inf
    a, b, k = np.array(sd.A), np.array(sd.B), np.array(lqr.K)
    for gain, limit in ((mr.gain_margins[0], 0.0), (mr.gain_margins[1], math.inf)):
        assert abs(np.max(np.abs(np.linalg.eigvals(a - gain * b @ k))) - 1.0) < 1e-9
        for factor, stable in ((1.01, limit == 0.0), (0.99, limit == math.inf)):
            radius = np.max(np.abs(np.linalg.eigvals(a - factor * gain * b @ k)))
            assert bool(radius < 1.0) is stable, (gain, factor)
    i = int(np.argmin(np.abs(pm)))
    assert mr.phase_margin == pytest.approx(pm[i], rel=1e-6)
    assert mr.gain_crossover_frequency == pytest.approx(wgc[i], rel=1e-6)
    np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles),
                               np.sort_complex(np.linalg.eigvals(sd.A - sd.B @ lqr.K)),
                               rtol=1e-8)


def test_lqr_margins_on_mechanisms_obey_the_kalman_inequality(double, rotary):
    """A continuous LQR has |1 + L(jw)| >= 1: Ms <= 1, the lower gain margin <= 1/2 and the
    phase margin >= 60 degrees, whatever the mechanism."""
    from analysis.linear import margins

    for mech, lqr in _lqr_cases(double, rotary):
        mr = margins(mech, lqr)
        assert mr.ms <= 1.0 + 1e-9
        assert mr.gain_margins[0] <= 0.5
        assert mr.phase_margin >= 60.0 - 1e-9


def test_delay_margin_of_a_mechanism_loop_is_where_a_delay_destabilises(double):
    """A delay 5 % below the delay margin keeps the closed loop stable, 5 % above it does
    not (the delay as a 10th-order Pade approximant in the loop L = K (sI - A)^-1 B)."""
    import control as ct

    from analysis.linear import margins

    lqr = LQR(double, Q=DOUBLE_Q, R=0.1)
    mr = margins(double, lqr)
    sys = linearize(double)
    loop = ct.ss(sys.A, sys.B, lqr.K, 0.0)
    for factor, stable in ((0.95, True), (1.05, False)):
        num, den = ct.pade(factor * mr.delay_margin, 10)
        closed = ct.feedback(ct.series(ct.tf(num, den), loop), 1)
        assert bool(np.all(closed.poles().real < 0)) is stable, factor


def test_closed_loop_system_of_a_mechanism_is_a_minus_b_k(rotary):
    from analysis.linear.loops import closed_loop_system, loop_transfer_function

    lqr = LQR(rotary, Q=FURUTA_Q, R=400.0)
    cl = closed_loop_system(rotary, lqr)
    sys = linearize(rotary)
    np.testing.assert_allclose(cl.A, sys.A - sys.B @ lqr.K, rtol=1e-12)
    assert cl.state_labels == list(rotary.state_names)
    assert cl.output_labels == list(rotary.state_names) + ["u"]
    L = loop_transfer_function(rotary, lqr)
    w = 3.7
    direct = (lqr.K @ np.linalg.solve(1j * w * np.eye(4) - sys.A, sys.B))[0, 0]
    assert complex(L(1j * w)) == pytest.approx(direct, rel=1e-9)


def test_margins_refuse_a_controller_designed_on_another_plant(double, rotary):
    from analysis.linear import margins

    with pytest.raises(ValueError, match="loop is for a plant of 4 states"):
        margins(double, LQR(rotary, Q=FURUTA_Q, R=400.0))
    with pytest.raises(TypeError, match="plant must be a CartPole or a Mechanism"):
        margins("furuta", LQR(rotary, Q=FURUTA_Q, R=400.0))


# --------------------------------------------------------------------------- the env
def _wrapped(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def test_env_on_a_mechanism_holds_the_input_and_earns_the_angles_cost(rotary):
    """Each env step equals ten compiled plant steps of the mechanism with the action held
    (clipped to its bound), and its reward is minus the sum over those steps of every
    angle's squared deviation from the target."""
    from plant.env import CartPoleLagrangianEnv, EpisodeSettings

    env = CartPoleLagrangianEnv(rotary, dt=1e-3, control_dt=0.01,
                                episode=EpisodeSettings(action_bound=0.05,
                                                        max_episode_steps=50))
    assert env.observation_names == rotary.state_names
    assert env.action_space.high[0] == 0.05 and env.observation_space.shape == (4,)
    s = np.array([0.2, 0.0, 0.15, -0.3])
    obs, _ = env.reset(seed=0, options={"state": s})
    np.testing.assert_array_equal(obs, s)
    lqr = LQR(rotary, Q=FURUTA_Q, R=400.0)
    angles = [rotary.state_index(a) for a in rotary.angles]
    for _ in range(20):
        u = lqr(0.0, obs)
        obs, reward, terminated, truncated, info = env.step(np.array([u]))
        held = min(max(u, -0.05), 0.05)
        cost = 0.0
        for _ in range(10):
            s = rotary.step(s, held, 1e-3, "rk4")
            cost += float(np.sum(_wrapped(s[angles] - rotary.target[angles]) ** 2))
        np.testing.assert_array_equal(obs, s)
        assert reward == pytest.approx(-cost, rel=1e-12)
        assert info["force"] == held and not (terminated or truncated)


def test_env_on_the_acrobot_judges_angles_from_its_target():
    """The acrobot balances at theta1 = pi: there it is not terminated by an angle limit,
    0.6 rad away from it it is; the reset draws about the target."""
    from gymnasium.utils.env_checker import check_env

    from plant.env import CartPoleLagrangianEnv, EpisodeSettings
    from plant.mechanisms import acrobot

    mech = acrobot()
    episode = EpisodeSettings(theta_threshold=0.5, action_bound=1.0, reset_noise=0.01,
                              max_episode_steps=20)
    env = CartPoleLagrangianEnv(mech, episode=episode)
    obs, _ = env.reset(seed=3)
    assert np.max(np.abs(obs - mech.target)) <= 0.01 and obs[0] > 3.0
    assert not env.step(np.array([0.0]))[2]
    env.reset(options={"state": mech.target + np.array([0.6, 0.0, 0.0, 0.0])})
    assert env.step(np.array([0.0]))[2]
    env.reset(options={"state": mech.target + np.array([2 * math.pi, 0.0, 0.0, 0.0])})
    assert not env.step(np.array([0.0]))[2]          # one turn away is the target itself
    check_env(CartPoleLagrangianEnv(mech, episode=episode), skip_render_check=True)


def test_env_on_a_mechanism_says_what_it_cannot_take(double):
    from plant import ENCODERS
    from plant.env import CartPoleLagrangianEnv, CartPoleLagrangianVectorEnv, EpisodeSettings

    with pytest.raises(ValueError, match="action_bound: the double_cart_pole mechanism's "
                                         "input is unlimited"):
        CartPoleLagrangianEnv(double)
    bounded = EpisodeSettings(action_bound=10.0)
    # the cart-pole's encoders (x, theta) name a state the double pendulum does not have
    with pytest.raises(ValueError, match="output.s. theta are not states of the "
                                         "double_cart_pole plant"):
        CartPoleLagrangianEnv(double, sensor=ENCODERS, episode=bounded)
    with pytest.raises(ValueError, match="reset_noise: the double_cart_pole mechanism has 6"):
        CartPoleLagrangianEnv(double, episode=EpisodeSettings(action_bound=10.0,
                                                              reset_noise=[0.1, 0, 0, 0]))
    with pytest.raises(ValueError, match="preset: the vector env steps the cart-pole's"):
        CartPoleLagrangianVectorEnv(2, double, episode=bounded)
    with pytest.raises(ValueError, match=r"options\['state'\] must have shape \(6,\)"):
        CartPoleLagrangianEnv(double, episode=bounded).reset(options={"state": [0.0] * 4})


def _pixel(img, canvas, x, y, center=0.0):
    c, r = canvas.to_pixels(x, y, center)
    return tuple(int(v) for v in img[int(r), int(c)])


def test_env_renders_a_mechanism_from_its_link_points():
    """The acrobot upright: the bob is drawn 2 m (l1 + l2) above the pivot; bent, at the
    end point of Gymnasium's geometry."""
    from plant.env import CartPoleLagrangianEnv, EpisodeSettings
    from plant.mechanisms import acrobot
    from plant.render import COLORS

    mech = acrobot()
    env = CartPoleLagrangianEnv(mech, episode=EpisodeSettings(action_bound=1.0),
                                render_mode="rgb_array")
    env.reset(options={"state": mech.target})
    img = env.render()
    assert img.shape == (200, 320, 3)
    canvas = env._canvas
    assert _pixel(img, canvas, 0.0, 2.0) == COLORS["bob"]
    assert _pixel(img, canvas, 0.0, -1.5) == COLORS["background"]
    th1, th2 = 0.5, 0.7                  # Gymnasium: p2 = (l1 sin t1 + l2 sin(t1 + t2), ...)
    env.reset(options={"state": [th1, 0.0, th2, 0.0]})
    img = env.render()
    end = (math.sin(th1) + math.sin(th1 + th2), -math.cos(th1) - math.cos(th1 + th2))
    assert _pixel(img, canvas, *end) == COLORS["bob"]


# --------------------------------------------------------------------------- the animation
def test_animation_draws_a_mechanisms_links(rotary, tmp_path):
    from analysis.evaluation.trajectory import Trajectory
    from plant import Simulator
    from plant.render import COLORS
    from reports.animation import animate, frame_times, render_frames

    lqr = LQR(rotary, Q=FURUTA_Q, R=400.0)
    sim = Simulator(rotary, 1e-3, "rk4")
    S, U = [sim.reset([0.5, 0.0, 0.3, 0.0])], []
    for _ in range(1000):
        S.append(sim.step(lqr(sim.t, S[-1])))
        U.append(sim.applied_force)
    tr = Trajectory(t=np.arange(1001) * 1e-3, s=np.array(S), u=np.array(U), info={},
                    completed=True, message="completed", dt=1e-3, meta={})
    frames = list(render_frames(tr, plant=rotary, fps=10))
    assert len(frames) == frame_times(1.0, 10.0).size
    from reports.animation import HEADER

    panel = frames[0][HEADER:, :320]
    # the pendulum's end at the first state, seen from the front (the geometry's last point),
    # from the pivot: the same direction and, against the arm's tip, the same proportions
    phi, th = 0.5, 0.3
    tip = 0.085 * math.sin(phi)
    end = np.array([tip - 0.129 * math.sin(th) * math.cos(phi), 0.129 * math.cos(th)])

    def centroid(color):
        rows, cols = np.nonzero(np.all(panel == np.array(color, dtype=np.uint8), axis=2))
        assert rows.size > 0, color
        return np.array([cols.mean() + 0.5, -(rows.mean() + 0.5)])

    seen = centroid(COLORS["bob"]) - centroid(COLORS["rail"])     # the fixed pivot's disc
    assert math.atan2(seen[1], seen[0]) == pytest.approx(math.atan2(end[1], end[0]), abs=0.02)
    out = animate({"LQR": tr}, tmp_path / "furuta.gif", plant=rotary, fps=10)
    assert out.frames == len(frames) and out.path.stat().st_size == out.bytes
    with pytest.raises(ValueError, match="plant: run 1 has 4 states, the double_cart_pole "
                                         "mechanism 6"):
        next(render_frames(tr, plant=double_cart_pole()))


# --------------------------------------------------------------------------- robustness
def _furuta_lqr(plant):
    return LQR(plant, Q=FURUTA_Q, R=400.0)


def test_monte_carlo_samples_a_mechanisms_parameters_by_name(rotary):
    """Sample i's factors are those of numpy.random.default_rng([seed, i]) drawn in the
    parameters' order (uniform on 1 +- spread), only the named ones applied; a sample whose
    linearised closed loop A_i - B_i K (the nominal design) is unstable fails, one whose
    slowest pole decays fast succeeds: the verdict agrees with the linear prediction."""
    from analysis import monte_carlo
    from analysis.robustness.sampled import SamplingSettings

    mc = monte_carlo({"LQR": _furuta_lqr}, rotary, 12,
                     sampling=SamplingSettings(spread=0.3, seed=1),
                     scenario={"t_final": 5.0, "dt": 2e-3}, vary=("Mr", "Lr", "Mp", "Lp"))
    names = tuple(rotary.params)
    assert mc.vary == ("Mr", "Lr", "Mp", "Lp") and mc.nominal == rotary.params
    k = np.array(_furuta_lqr(rotary).K)
    verdict = mc.results["LQR"].success
    stable_seen = unstable_seen = 0
    for i, sample in enumerate(mc.samples):
        rng = np.random.default_rng([1, i])
        drawn = 1.0 + 0.3 * rng.uniform(-1.0, 1.0, size=len(names))
        for j, name in enumerate(names):
            expected = drawn[j] if name in mc.vary else 1.0
            assert sample.factors[name] == pytest.approx(expected, rel=1e-15)
            assert sample.params[name] == pytest.approx(rotary.params[name] * expected,
                                                        rel=1e-15)
        sys = linearize(rotary.with_params(**sample.params))
        worst = float(np.max(np.linalg.eigvals(np.array(sys.A) - np.array(sys.B) @ k).real))
        if worst > 0.0:
            unstable_seen += 1
            assert not verdict[i], i
        elif worst < -1.0:
            stable_seen += 1
            assert verdict[i], i
    assert stable_seen >= 5 and unstable_seen >= 1
    r = mc.results["LQR"]
    reasons = r.failure_reasons()
    assert reasons["diverged"] + reasons["not balanced"] >= r.n - r.successes > 0
    assert reasons["off track"] == 0 and reasons["not settled"] == 0   # no position to judge
    assert mc.factors().shape == (12, len(names))
    assert r.median("tail_max_abs_angle") < 0.01
    assert r.worst(1)[0] in r.failed


def test_monte_carlo_on_a_mechanism_says_what_it_cannot_take(double, rotary):
    from analysis import monte_carlo

    f = {"LQR": _furuta_lqr}
    with pytest.raises(ValueError, match="vary: 'm' is not a parameter of the furuta"):
        monte_carlo(f, rotary, 2, vary=("m",))
    with pytest.raises(ValueError, match="vary: b is 0 on the nominal double_cart_pole"):
        monte_carlo({"LQR": lambda p: LQR(p, Q=DOUBLE_Q, R=0.1)}, double, 2, vary=("b",))
    with pytest.raises(ValueError, match="executor: a Monte Carlo on the furuta mechanism"):
        monte_carlo(f, rotary, 2, executor="threads")
    with pytest.raises(ValueError, match="controllers: the robustness line-up is the "
                                         "cart-pole's"):
        monte_carlo(None, rotary, 2)
    with pytest.raises(ValueError, match="scenario: unknown field 'theta0'"):
        monte_carlo(f, rotary, 2, scenario={"theta0": 0.1})
    with pytest.raises(ValueError, match=r"s0 must have shape \(4,\)"):
        monte_carlo(f, rotary, 2, scenario={"s0": [0.0] * 6})


def test_rerun_sample_on_a_mechanism_replays_its_row(rotary):
    """Each row replayed by itself: its verdict is the row's, its closing-second angle is the
    largest wrapped deviation of phi or theta over the last 500 states (computed here), and
    a sample drawn unstable (A_i - B_i K) is the one that fails."""
    from analysis import monte_carlo
    from analysis.robustness.sampled import SamplingSettings, rerun_sample

    kw = dict(sampling=SamplingSettings(spread=0.3, seed=1),
              scenario={"t_final": 3.0, "dt": 2e-3}, vary=("Mr", "Lr", "Mp", "Lp"))
    mc = monte_carlo({"LQR": _furuta_lqr}, rotary, 6, **kw)
    r = mc.results["LQR"]
    assert 0 < r.successes < r.n
    for i in range(6):
        tr = rerun_sample(_furuta_lqr, rotary, i, **kw)
        np.testing.assert_array_equal(tr.s[0], [0.05, 0.0, 0.05, 0.0])
        assert tr.meta["plant"] == "furuta" and tr.s.shape[1] == 4
        if tr.completed:
            tail = np.max(np.abs(_wrapped(tr.s[-500:, [0, 2]])))
            assert r.metrics["tail_max_abs_angle"][i] == pytest.approx(tail, rel=1e-12)
            assert bool(r.success[i]) == bool(tail < 0.01), i
        else:
            assert not r.success[i] and r.metrics["tail_max_abs_angle"][i] == math.inf
    with pytest.raises(ValueError, match="index must be"):
        rerun_sample(_furuta_lqr, rotary, -1, **kw)


def test_verdict_leaves_an_unjudged_speed_unjudged():
    """A criterion that does not judge the speed (settled_speed = inf, as on a plant whose
    actuated coordinate is an angle, whose speed is NaN) passes a balanced run on its track,
    in the rule and in its per-row masks alike."""
    from analysis.evaluation.verdict import Criterion, failure_masks, judge

    crit = Criterion(track=5.0, settled_speed=math.inf)
    assert judge(True, "completed", 0.001, 1.0, math.nan, crit).ok
    masks = failure_masks([True], [0.001], [1.0], [math.nan], crit)
    assert not masks["not settled"][0]
    assert not judge(True, "completed", 0.001, 1.0, 0.02, Criterion(track=5.0)).ok


def test_region_of_attraction_on_a_slice_of_the_double_pendulum(double):
    """The slice (theta1, theta2) about upright: the origin is attracted, the corners of
    +-0.3 rad with the force limited to 20 N are not, the map is symmetric under the
    mirror s -> -s (the mechanism's and the linear law's symmetry), and a cell's verdict is
    that of its own run judged here."""
    from analysis import region_of_attraction
    from analysis.robustness.attraction import AttractionSettings
    from plant import Simulator

    mech = double_cart_pole(force_limit=20.0)
    grid = np.array([-0.3, 0.0, 0.3])
    settings = AttractionSettings(t_final=6.0, dt=2e-3, theta_limit=1.5)
    factory = lambda p: LQR(p, Q=DOUBLE_Q, R=0.1)            # noqa: E731
    roa = region_of_attraction(factory, mech, grid, grid, settings=settings,
                               axes=("theta1", "theta2"), progress=False)
    assert roa.axes == ("theta1", "theta2") and roa.success.shape == (3, 3)
    assert roa.success[1, 1] and not roa.success[2, 2] and not roa.success[0, 0]
    np.testing.assert_array_equal(roa.success, roa.success[::-1, ::-1])
    assert "theta1 x theta2" in roa.area_label
    # one cell, judged here: every angle within 0.01 rad of upright over the last second,
    # the cart within 5 m and at rest (under 1 cm/s) at the end
    lqr = factory(mech)
    for i, j in ((2, 1), (1, 2)):
        sim = Simulator(mech, 2e-3, "rk4", theta_limit=1.5)
        S = [sim.reset([0.0, 0.0, grid[i], 0.0, grid[j], 0.0])]
        while sim.completed and len(S) <= 3000:
            S.append(sim.step(lqr(sim.t, S[-1])))
        S = np.array(S)
        ok = (sim.completed and np.max(np.abs(S[-500:, [2, 4]])) < 0.01
              and np.max(np.abs(S[:, 0])) <= 5.0 and abs(S[-1, 0] - S[-501, 0]) < 0.01)
        assert roa.success[i, j] == ok, (i, j)
    with pytest.raises(ValueError, match="axes: name the two states of the double_cart_pole"):
        region_of_attraction(factory, mech, grid, grid, settings=settings)
    with pytest.raises(ValueError, match="axes must be one of"):
        region_of_attraction(factory, mech, grid, grid, settings=settings,
                             axes=("theta1", "phi"))
    with pytest.raises(ValueError, match="integrator must be one of"):
        region_of_attraction(factory, mech, grid, grid, axes=("theta1", "theta2"),
                             settings=AttractionSettings(integrator="paper"))


# --------------------------------------------------------------------------- identification
def _furuta_log(mech, sigma, seed, n=5000, dt=2e-3):
    """A 10 s log of the Furuta pendulum balanced by an LQR with a sum of sines added to
    its torque, the encoders' angles with white noise of ``sigma`` rad."""
    from plant import Simulator

    lqr = LQR(mech, Q=FURUTA_Q, R=400.0)
    t = np.arange(n) * dt
    excitation = 0.01 * (np.sin(2 * np.pi * 0.7 * t) + np.sin(2 * np.pi * 2.3 * t + 1.0)
                         + np.sin(2 * np.pi * 5.1 * t + 2.0))
    sim = Simulator(mech, dt, "rk4")
    S, U = [sim.reset([0.0, 0.0, 0.05, 0.0])], []
    for k in range(n - 1):
        S.append(sim.step(lqr(k * dt, S[-1]) + excitation[k]))
        U.append(sim.applied_force)
    S = np.array(S)
    rng = np.random.default_rng(seed)
    return {"t": t, "phi": S[:, 0] + sigma * rng.standard_normal(n),
            "theta": S[:, 2] + sigma * rng.standard_normal(n), "tau": np.array(U + [0.0])}


def test_identify_recovers_a_mechanisms_parameters_from_a_noisy_log(rotary):
    """From a start 25 % off, the pendulum's mass and length and the arm's damping come back
    within four standard errors, the standard errors are a fraction of a percent (the noise
    is small and the log rich), and the residuals are the encoders' noise itself."""
    from analysis import IdentificationSettings, identify

    sigma = 2e-4
    log = _furuta_log(rotary, sigma, seed=7)
    start = rotary.with_params(Mp=0.03, Lp=0.11, Dr=0.002)
    r = identify(log, known=start, settings=IdentificationSettings(fit=("Mp", "Lp", "Dr"),
                                                                   segment=0.2))
    assert r.success and r.fit == ("Mp", "Lp", "Dr")
    for name in r.fit:
        true = rotary.params[name]
        assert abs(r.estimates[name] - true) < 4.0 * r.stderr[name], name
        assert r.stderr[name] < 0.01 * true, name
        assert r.params[name] == r.estimates[name]
    for c in ("phi", "theta"):
        assert r.residual_rms[c] == pytest.approx(sigma, rel=0.1)
    assert r.params["Mr"] == rotary.params["Mr"]             # not fitted: as known
    assert r.measured.shape == (5000, 2) and r.fitted.shape == (5000, 4)


def test_identify_on_a_mechanism_checks_its_log_and_names(rotary):
    from analysis import IdentificationSettings, identify

    log = _furuta_log(rotary, 1e-4, seed=1, n=400)
    fit = IdentificationSettings(fit=("Mp",))
    with pytest.raises(ValueError, match="settings: name the parameters of the furuta"):
        identify(log, known=rotary)
    with pytest.raises(ValueError, match="fit: 'Rm' is not a parameter of the furuta"):
        identify(log, known=rotary, settings=IdentificationSettings(fit=("Rm",)))
    with pytest.raises(ValueError, match="the log lacks column 'tau'"):
        identify({k: v for k, v in log.items() if k != "tau"}, known=rotary, settings=fit)
    uneven = np.full(399, 2e-3) * (1 + 0.1 * (np.arange(399) % 2))
    bad_t = dict(log, t=np.cumsum(np.r_[0.0, uneven]))
    with pytest.raises(ValueError, match="uniformly sampled"):
        identify(bad_t, known=rotary, settings=fit)
    with pytest.raises(ValueError, match="column theta: has 399 rows"):
        identify(dict(log, theta=log["theta"][:-1]), known=rotary, settings=fit)
    with pytest.raises(ValueError, match="theta_offset: a cart-pole option"):
        identify(log, known=rotary, settings=IdentificationSettings(fit=("Mp",),
                                                                    theta_offset=1.0))
    with pytest.raises(ValueError, match="fit: cannot fit 'Mp'"):
        IdentificationSettings(fit=("M", "Mp"))             # a cart-pole name beside another
    with pytest.raises(ValueError, match="give the whole log as t"):
        identify(log, log["phi"], known=rotary, settings=fit)


def test_one_at_a_time_on_a_mechanism_varies_each_parameter_alone(rotary):
    """The sweep of ``Lp`` draws the ``Lp`` factor of the joint sample of the same seed and
    index and leaves every other parameter nominal."""
    from analysis.robustness.sampled import SamplingSettings, one_at_a_time

    sweeps = one_at_a_time({"LQR": _furuta_lqr}, rotary, 3, parameters=("Lp", "Dr"),
                           sampling=SamplingSettings(spread=0.2, seed=4),
                           scenario={"t_final": 2.0, "dt": 2e-3})
    names = tuple(rotary.params)
    assert tuple(sweeps) == ("Lp", "Dr")
    for p, mc in sweeps.items():
        assert mc.vary == (p,)
        for i, sample in enumerate(mc.samples):
            joint = 1.0 + 0.2 * np.random.default_rng([4, i]).uniform(-1, 1, len(names))
            for j, name in enumerate(names):
                assert sample.factors[name] == (joint[j] if name == p else 1.0)


def test_observer_based_loop_on_a_mechanism_obeys_the_separation_principle(rotary):
    """An LQR on a Kalman estimate from the two encoders (phi, theta), offered as a dynamic
    output feedback: its closed-loop poles are eig(A - B K) and eig(A - L C) together, and
    its loop L = -C P is that of the output feedback evaluated directly."""
    import control as ct

    from analysis.linear import margins
    from analysis.linear.loops import loop_transfer_function
    from controllers.base import DynamicOutputFeedbackLoop

    sys = linearize(rotary)
    a, b = np.array(sys.A), np.array(sys.B)
    c = np.eye(4)[[0, 2]]
    k = np.array(LQR(rotary, Q=FURUTA_Q, R=400.0).K)
    gain, _, _ = ct.lqe(a, np.eye(4), c, np.eye(4) * 1e-2, np.eye(2) * 1e-6)
    observer = ct.ss(a - b @ k - gain @ c, gain, -k, np.zeros((1, 2)))

    class Estimated:
        dt = None

        def linear_loop(self, derivative_filter=None):
            return DynamicOutputFeedbackLoop(observer, (0, 2), rotary.target, None, "LQG")

    mr = margins(rotary, Estimated())
    expected = np.concatenate([np.linalg.eigvals(a - b @ k), np.linalg.eigvals(a - gain @ c)])
    np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles),
                               np.sort_complex(expected), rtol=1e-7)
    assert mr.stable and mr.consistent
    w = 5.0
    plant_jw = c @ np.linalg.solve(1j * w * np.eye(4) - a, b)
    ctrl_jw = -k @ np.linalg.solve(1j * w * np.eye(4) - observer.A, gain)
    direct = -(ctrl_jw @ plant_jw)[0, 0]
    L = loop_transfer_function(rotary, Estimated())
    assert complex(L(1j * w)) == pytest.approx(direct, rel=1e-7)


def test_validate_holds_a_mechanisms_parameters_on_a_held_out_log(rotary):
    """On a held-out log (another noise draw) the true model predicts to the noise itself
    (fit above 99 %), one with the pendulum 20 % longer does not: its residuals are many
    times the noise."""
    from analysis import validate

    sigma = 2e-4
    log = _furuta_log(rotary, sigma, seed=11, n=2500)
    right = validate(rotary, log)
    wrong = validate(rotary.with_params(Lp=1.2 * rotary.params["Lp"]), log)
    for c in ("phi", "theta"):
        assert right.residual_rms[c] == pytest.approx(sigma, rel=0.15)
        assert right.fit_percent[c] > 99.0
        assert wrong.noise_ratio[c] > 5.0
    assert right.params == rotary.params and right.predicted.shape == (2500, 4)
