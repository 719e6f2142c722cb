"""plant.env: the Gymnasium environment, against the rollout harness and Gymnasium's checker."""
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from analysis import compute_metrics, simulate  # noqa: E402
from analysis.evaluation.metrics import rmse_from_sums  # noqa: E402
from controllers import LQR  # noqa: E402
from plant import CTMS, ENCODERS, FULL_STATE, PAPER, CartPole, Sensor  # noqa: E402
from plant.env import (ENV_ID, CartPoleLagrangianEnv, EpisodeSettings,  # noqa: E402
                       default_action_bound,
                       paper_step_cost)

ROOT = Path(__file__).resolve().parent.parent


def _run(code):
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_import_plant_does_not_import_gymnasium():
    res = _run("import sys, plant, plant.simulator, plant.sensors, plant.render; "
               "print('gymnasium' in sys.modules)")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"


def test_make_by_module_id_without_prior_import():
    res = _run("import gymnasium as gym\n"
               "env = gym.make('plant.env:CartPoleLagrangian-v0', preset='paper', dt=1e-3, "
               "control_dt=0.01, integrator='rk4')\n"
               "u = env.unwrapped\n"
               "print(type(u).__name__, u.hold, u.simulator.integrator, "
               "env.action_space.high[0])")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["CartPoleLagrangianEnv", "10", "rk4", "500.0"]


def test_make_vec_by_module_id_without_prior_import():
    res = _run("import gymnasium as gym\n"
               "envs = gym.make_vec('plant.env:CartPoleLagrangian-v0', num_envs=3, "
               "vectorization_mode='vector_entry_point', preset='gym', control_dt=None)\n"
               "print(type(envs).__name__, envs.reset(seed=0)[0].shape)")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["CartPoleLagrangianVectorEnv", "(3,", "4)"]


@pytest.mark.parametrize("sensor", [FULL_STATE, ENCODERS], ids=["full", "encoders"])
def test_check_env_passes(sensor):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("plant.env:CartPoleLagrangian-v0", sensor=sensor, render_mode="rgb_array",
                   episode=EpisodeSettings(x_threshold=2.4)).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert env.spec is not None and env.spec.id == ENV_ID
    texts = [str(w.message) for w in caught]
    # what remains are Gymnasium's advice on unbounded observations and an action space
    # not scaled to [-1, 1] (the action is the force in N, as the issue specifies)
    for t in texts:
        assert "infinity" in t or "symmetric and normalized" in t, t


@pytest.mark.parametrize("integrator", ["paper", "rk4"])
def test_lqr_through_env_equals_simulate(integrator):
    plant = CartPole(PAPER)
    cdt, dt, t_final = 0.01, 1e-3, 3.0
    s0 = [0.1, 0.0, 0.4, -0.2]
    traj = simulate(plant, LQR(plant, dt=cdt), s0, t_final, dt=dt, integrator=integrator)
    env = CartPoleLagrangianEnv(plant, dt=dt, control_dt=cdt, integrator=integrator)
    lqr = LQR(plant, dt=cdt)
    obs, _ = env.reset(options={"state": s0})
    n_env = int(round(t_final / cdt))
    worst = 0.0
    for k in range(n_env):
        assert np.all(np.abs(obs - traj.s[k * 10]) <= 1e-9), k
        worst = max(worst, float(np.max(np.abs(obs - traj.s[k * 10]))))
        u = lqr(k * cdt, obs)
        assert abs(u - traj.u[k * 10]) <= 1e-9
        obs, reward, terminated, truncated, info = env.step(np.array([u]))
        assert not terminated and not truncated
    assert np.all(np.abs(obs - traj.s[-1]) <= 1e-9)
    assert worst <= 1e-9


def test_paper_reward_is_the_papers_rmse():
    plant = CartPole(PAPER)
    env = CartPoleLagrangianEnv(plant, control_dt=0.01,
                                episode=EpisodeSettings(max_episode_steps=200))
    lqr = LQR(plant, dt=0.01)
    obs, _ = env.reset(options={"state": [0, 0, math.pi / 6, 0]})
    ret, states = 0.0, []
    for _ in range(200):
        obs, r, term, trunc, _ = env.step([lqr(0.0, obs)])
        ret += r
        states.append(obs)
    assert trunc and not term
    traj = simulate(plant, LQR(plant, dt=0.01), [0, 0, math.pi / 6, 0], 2.0)
    n = traj.n_steps
    assert n == 2000
    # the paper's RMSE from the return, against the metric and a hand-written sum
    assert math.sqrt(-ret / n) == pytest.approx(compute_metrics(traj).rmse, rel=1e-12)
    by_hand = sum(float(th) ** 2 for th in traj.s[1:, 2])
    assert paper_step_cost(traj.s[1:]) == pytest.approx(by_hand, rel=1e-13)
    assert float(rmse_from_sums(paper_step_cost(traj.s[1:]), n)) == \
        pytest.approx(math.sqrt(by_hand / n), rel=1e-13)


def test_alive_and_callable_rewards_and_termination():
    env = CartPoleLagrangianEnv("paper",
                                episode=EpisodeSettings(reward="alive", theta_threshold=0.2))
    env.reset(options={"state": [0, 0, 0.15, 0]})
    steps, term = 0, False
    while not term:
        _, r, term, trunc, info = env.step([0.0])
        assert r == 1.0 and not trunc
        steps += 1
    assert abs(info["state"][2]) > 0.2 and steps < 100
    seen = []
    env = CartPoleLagrangianEnv("paper", control_dt=0.005,
                                episode=EpisodeSettings(
                                    reward=lambda states, f: seen.append((states.shape, f))
                                    or 2.5))
    env.reset(options={"state": [0, 0, 0, 0]})
    _, r, *_ = env.step([600.0])
    assert r == 2.5 and seen == [((5, 4), 500.0)]      # clipped to the action bound
    env = CartPoleLagrangianEnv("paper", episode=EpisodeSettings(x_threshold=0.01))
    env.reset(options={"state": [0, 0, 0, 0]})
    for _ in range(100):
        _, _, term, _, info = env.step([500.0])
        if term:
            break
    assert term and abs(info["state"][0]) > 0.01


def test_truncation_at_max_episode_steps_and_paper_default():
    env = CartPoleLagrangianEnv("paper", control_dt=0.05)
    assert env.max_episode_steps == 300                 # 15 s
    env = CartPoleLagrangianEnv("paper", episode=EpisodeSettings(max_episode_steps=3))
    env.reset(seed=0)
    flags = [env.step([0.0])[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_divergence_terminates_with_a_message():
    plant = CartPole(PAPER).with_params(force_limit=1e300)
    env = CartPoleLagrangianEnv(plant, dt=0.1, control_dt=0.1, integrator="euler",
                                episode=EpisodeSettings(action_bound=1e300))
    env.reset(options={"state": [0, 0, 0, 0]})
    for _ in range(50):
        obs, r, term, _, info = env.step([1e300])
        if term:
            break
    assert term and "diverged" in info["message"]
    assert np.all(np.isfinite(obs)) and math.isfinite(r)
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0])
    env.reset(options={"state": [0, 0, 0, 0]})
    assert env.step([0.0])[2] is False


def test_encoders_observe_quantised_x_and_theta():
    env = CartPoleLagrangianEnv("paper", sensor=ENCODERS)
    assert env.observation_space.shape == (2,) and env.observation_names == ("x", "theta")
    obs, info = env.reset(options={"state": [0.123456, 0.5, 0.0987654, -0.3]})
    q_x, q_th = 0.01 / 6.01 * 56 / 4096, 2 * math.pi / 4096     # the IP02 encoders
    assert obs[0] == pytest.approx(round(0.123456 / q_x) * q_x, abs=1e-15)
    assert obs[1] == pytest.approx(round(0.0987654 / q_th) * q_th, abs=1e-15)
    assert obs.dtype == np.float64


def test_delayed_sensor_sees_the_state_of_delay_earlier():
    env = CartPoleLagrangianEnv("paper", control_dt=0.002, sensor=Sensor(delay=0.006))
    obs, _ = env.reset(options={"state": [0, 0, 0.3, 0]})
    truth = [env.state]
    seen = [obs]
    for _ in range(10):
        obs, *_ = env.step([0.0])
        truth.append(env.state)
        seen.append(obs)
    # 0.006 s = 3 env steps of 2 plant steps: obs k is the true state at step max(0, k - 3)
    for k in range(11):
        assert np.array_equal(seen[k], truth[max(0, k - 3)]), k


def test_random_reset_is_seeded_and_bounded():
    env = CartPoleLagrangianEnv("paper",
                                episode=EpisodeSettings(reset_noise=[0.1, 0.0, 0.05, 0.0]))
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    c, _ = env.reset(seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert abs(a[0]) <= 0.1 and a[1] == 0.0 and abs(a[2]) <= 0.05 and a[3] == 0.0


def test_action_bound_of_a_plant_without_force_limit():
    assert math.isinf(CTMS.force_limit)
    assert default_action_bound(CTMS) == pytest.approx(10 * 0.7 * 9.8)
    env = CartPoleLagrangianEnv("ctms")
    assert env.action_space.high[0] == pytest.approx(68.6)
    assert env.action_space.dtype == np.float64 and env.observation_space.dtype == np.float64


@pytest.mark.parametrize("kwargs,word", [
    ({"control_dt": 0.0105}, "control_dt"), ({"dt": -1.0}, "dt"),
    ({"reward": "fast"}, "reward"), ({"action_bound": 600.0}, "action_bound"),
    ({"max_episode_steps": 0}, "max_episode_steps"), ({"x_threshold": 0.0}, "x_threshold"),
    ({"reset_noise": [1, 2]}, "reset_noise"),
    ({"reset_noise": "wide"}, "reset_noise"), ({"render_mode": "human"}, "render_mode"),
    ({"integrator": "leapfrog"}, "integrator"),
])
def test_bad_options_name_themselves(kwargs, word):
    with pytest.raises(ValueError, match=word):
        episode = {k: kwargs.pop(k) for k in [k for k in kwargs
                                              if k in EpisodeSettings.__dataclass_fields__]}
        CartPoleLagrangianEnv("paper", episode=EpisodeSettings(**episode), **kwargs)


def test_bad_plant_and_sensor_types():
    with pytest.raises(TypeError, match="preset"):
        CartPoleLagrangianEnv(3)
    with pytest.raises(TypeError, match="sensor"):
        CartPoleLagrangianEnv("paper", sensor="encoders")
    with pytest.raises(ValueError, match="preset"):
        CartPoleLagrangianEnv("nope")
    env = CartPoleLagrangianEnv("paper")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step([float("nan")])
    with pytest.raises(ValueError, match="action"):
        env.step([1.0, 2.0])


def test_render_draws_the_state():
    env = CartPoleLagrangianEnv("paper", render_mode="rgb_array",
                                episode=EpisodeSettings(x_threshold=2.0))
    env.reset(options={"state": [0, 0, 0.0, 0]})
    a = env.render()
    env.reset(options={"state": [0.5, 0, 1.0, 0]})
    b = env.render()
    assert a.shape == (200, 320, 3) and a.dtype == np.uint8
    assert np.count_nonzero(np.any(a != b, axis=2)) > 200
    assert CartPoleLagrangianEnv("paper").render() is None
    assert ENV_ID in gym.registry


# -- the vector env ------------------------------------------------------------------------
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402
from gymnasium.vector.utils import batch_space  # noqa: E402

from plant.env import MAX_DELAY_STATES, CartPoleLagrangianVectorEnv  # noqa: E402

DIVERGING = CartPole(PAPER).with_params(force_limit=1e300)
VECTOR_CASES = {
    "gym-alive": dict(preset="gym", control_dt=None,
                      episode=EpisodeSettings(x_threshold=2.4, theta_threshold=0.2,
                                              max_episode_steps=50, reward="alive")),
    "paper-hold10": dict(preset="paper", control_dt=0.01,
                         episode=EpisodeSettings(theta_threshold=0.3, max_episode_steps=30)),
    "rk4-noisy-delayed": dict(preset="paper", control_dt=0.005, integrator="rk4",
                              sensor=Sensor(noise_std=0.01, bias=0.002, delay=0.013),
                              episode=EpisodeSettings(theta_threshold=0.3, max_episode_steps=40)),
    "encoders-callable": dict(preset="ctms", control_dt=0.002, sensor=ENCODERS,
                              episode=EpisodeSettings(
                                  x_threshold=0.05, max_episode_steps=40,
                                  reward=lambda st, f: float(np.sum(st[:, 0])) + 1e-3 * f)),
    "diverging": dict(preset=DIVERGING, dt=0.1, control_dt=0.2, integrator="euler",
                      episode=EpisodeSettings(action_bound=1e300, max_episode_steps=25,
                                              reset_noise=0.5)),
}


def _bits(a):
    a = np.ascontiguousarray(a)
    return a.dtype, a.shape, a.view(np.uint8).tobytes()


@pytest.mark.parametrize("parallel", [False, True], ids=["serial", "parallel"])
@pytest.mark.parametrize("case", list(VECTOR_CASES))
def test_vector_env_equals_sync_vector_env_of_single_envs_to_the_bit(case, parallel):
    kw = VECTOR_CASES[case]
    n = 6
    vec = CartPoleLagrangianVectorEnv(n, **kw, parallel=parallel)
    assert vec.parallel is parallel
    sync = SyncVectorEnv([lambda: CartPoleLagrangianEnv(**kw) for _ in range(n)])
    assert sync.metadata["autoreset_mode"] == vec.metadata["autoreset_mode"] \
        == AutoresetMode.NEXT_STEP
    (ov, iv), (os_, is_) = vec.reset(seed=11), sync.reset(seed=11)
    assert _bits(ov) == _bits(os_) and np.array_equal(iv["state"], is_["state"])
    rng = np.random.default_rng(7)
    bound = vec.single_env.action_bound
    ends = diverged = 0
    for k in range(240):
        # actions beyond the bound (clipped) and, for the diverging plant, the largest pushes
        a = rng.uniform(-1.5, 1.5, (n, 1)) * (bound if case != "diverging" else 1e300)
        got, want = vec.step(a), sync.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), got, want):
            assert _bits(x) == _bits(y), (case, k, name, x, y)
        assert np.array_equal(got[4]["state"], want[4]["state"])
        assert _bits(got[4]["t"]) == _bits(want[4]["t"])
        ends += int(np.sum(got[2] | got[3]))
        diverged += int(np.sum(got[4]["status"] != 0))
    assert ends >= n                          # every sub-env autoreset at least once
    if case == "diverging":
        assert diverged > 0 and np.all(np.isfinite(got[0]))


def test_make_vec_builds_the_vector_env_and_its_checks_pass():
    envs = gym.make_vec("plant.env:CartPoleLagrangian-v0", num_envs=5,
                        vectorization_mode="vector_entry_point", preset="gym",
                        control_dt=None)
    assert isinstance(envs, CartPoleLagrangianVectorEnv) and envs.num_envs == 5
    assert type(gym.make_vec("plant.env:CartPoleLagrangian-v0", num_envs=2)) \
        is CartPoleLagrangianVectorEnv                     # the default mode
    assert isinstance(gym.make_vec("plant.env:CartPoleLagrangian-v0", num_envs=2,
                                   vectorization_mode="sync"), SyncVectorEnv)
    # the checks Gymnasium's own vector envs pass (there is no vector check_env)
    single = CartPoleLagrangianEnv("gym", control_dt=None)
    assert envs.single_action_space == single.action_space
    assert envs.single_observation_space == single.observation_space
    assert envs.action_space == batch_space(single.action_space, 5)
    assert envs.observation_space == batch_space(single.observation_space, 5)
    obs, info = envs.reset(seed=3)
    again, _ = envs.reset(seed=3)
    assert np.array_equal(obs, again) and obs in envs.observation_space
    assert not np.array_equal(obs[0], obs[1])               # seeds 3 + i differ
    envs.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
        assert obs in envs.observation_space and obs.dtype == np.float64
        assert rew.shape == term.shape == trunc.shape == (5,)
        assert rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
        assert info["state"].shape == (5, 4) and info["t"].shape == (5,)
    assert envs.spec.id == ENV_ID and envs.spec.kwargs["num_envs"] == 5
    envs.close()
    assert envs.closed


def test_vector_reset_mask_seeds_and_given_states_as_sync():
    kw = dict(preset="paper", control_dt=0.01, episode=EpisodeSettings(max_episode_steps=5))
    n = 4
    vec = CartPoleLagrangianVectorEnv(n, **kw)
    sync = SyncVectorEnv([lambda: CartPoleLagrangianEnv(**kw) for _ in range(n)])
    seeds = [5, 9, 7, 1]
    assert np.array_equal(vec.reset(seed=seeds)[0], sync.reset(seed=seeds)[0])
    seeds = [None, 9, None, None]           # None: each keeps drawing from its generator
    assert np.array_equal(vec.reset(seed=seeds)[0], sync.reset(seed=seeds)[0])
    for _ in range(3):
        vec.step(np.ones((n, 1)))
        sync.step(np.ones((n, 1)))
    mask = np.array([True, False, True, False])
    got = vec.reset(seed=20, options={"reset_mask": mask.copy()})[0]
    want = sync.reset(seed=20, options={"reset_mask": mask.copy()})[0]
    assert np.array_equal(got, want)
    states = np.arange(16.0).reshape(4, 4) / 100
    obs, info = vec.reset(options={"state": states})
    assert np.array_equal(obs, states) and np.array_equal(info["state"], states)
    obs, _ = vec.reset(options={"state": [0.0, 0.0, 0.2, 0.0]})
    assert np.array_equal(obs, np.tile([0.0, 0.0, 0.2, 0.0], (4, 1)))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True] * 4})
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="options\\['state'\\]"):
        vec.reset(options={"state": np.zeros((3, 4))})


def test_vector_env_bad_actions_name_themselves_before_any_step():
    vec = CartPoleLagrangianVectorEnv(3, "gym", control_dt=None)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((3, 1)))
    vec.reset(seed=0)
    before = vec.states
    for bad in (["1.0", "2.0", "3.0"], np.zeros((2, 1)), [0.0, float("nan"), 0.0],
                [[10 ** 400], [0], [0]], None, [True, False, True]):
        with pytest.raises((TypeError, ValueError), match="actions"):
            vec.step(bad)
    assert np.array_equal(vec.states, before)
    with pytest.raises(ValueError, match="num_envs"):
        CartPoleLagrangianVectorEnv(0)
    with pytest.raises(TypeError, match="parallel"):
        CartPoleLagrangianVectorEnv(2, parallel="yes")
    with pytest.raises(ValueError, match="callable reward"):    # 2**22 + states of 32 bytes
        CartPoleLagrangianVectorEnv(4096, dt=1e-3, control_dt=1.1,
                                    episode=EpisodeSettings(reward=lambda s, f: 0.0))


def test_vector_env_renders_one_picture_per_plant():
    vec = CartPoleLagrangianVectorEnv(2, "paper", render_mode="rgb_array",
                                      episode=EpisodeSettings(x_threshold=2.0))
    vec.reset(options={"state": np.array([[0.0, 0, 0.0, 0], [0.5, 0, 1.0, 0]])})
    a, b = vec.render()
    assert a.shape == (200, 320, 3) and np.count_nonzero(np.any(a != b, axis=2)) > 200
    assert CartPoleLagrangianVectorEnv(2).render() is None


# -- the env's own bad inputs (issue 24, item 7) ------------------------------------------
@pytest.mark.parametrize("bad", ["1.0", b"1", np.array(["1.0"]), True, None, 1j, [None]],
                         ids=["str", "bytes", "str-array", "bool", "none", "complex",
                              "none-list"])
def test_non_numeric_action_is_refused_naming_action(bad):
    env = CartPoleLagrangianEnv("paper")
    env.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match="action"):
        env.step(bad)
    assert env.simulator.steps == 0


@pytest.mark.parametrize("bad", [10 ** 400, [10 ** 400], np.array([10 ** 400], dtype=object)],
                         ids=["int", "list", "object-array"])
def test_integer_too_large_for_a_float_is_a_value_error(bad):
    env = CartPoleLagrangianEnv("paper")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    # an integer that is a float is an ordinary force, clipped to the bound
    assert env.step(10 ** 300)[4]["force"] == env.action_bound


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 10 ** 400, "1.0", None],
                         ids=["nan", "inf", "huge-int", "str", "none"])
def test_reward_callable_returning_a_non_finite_or_non_number_is_refused(value):
    env = CartPoleLagrangianEnv("paper",
                                episode=EpisodeSettings(reward=lambda states, force: value))
    env.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match="reward"):
        env.step([0.0])
    vec = CartPoleLagrangianVectorEnv(2, "paper",
                                      episode=EpisodeSettings(reward=lambda states, force: value))
    vec.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match="reward"):
        vec.step(np.zeros((2, 1)))


def test_a_delay_longer_than_the_episode_is_bounded_and_shows_the_initial_state():
    env = CartPoleLagrangianEnv("paper", control_dt=0.01, sensor=Sensor(delay=1e6),
                                episode=EpisodeSettings(max_episode_steps=50))
    obs0, _ = env.reset(options={"state": [0.0, 0.0, 0.2, 0.0]})
    for k in range(50):
        obs, _, term, trunc, info = env.step([0.0])
        assert np.array_equal(obs, obs0)               # 1e6 s ago: before the episode
    assert trunc and not np.array_equal(info["state"], obs0)
    # a history of 50 env steps of 10 plant steps, not 1e9 states (32 GB, hours to roll):
    # the bound is the history's size, not a wall-clock time
    assert env._line.ring.shape == (50 * 10 + 1, 4)
    with pytest.raises(RuntimeError, match="truncated"):
        env.step([0.0])                                # past its end the history is gone
    # a history that would be too long is refused before any work, naming the option
    with pytest.raises(ValueError, match="sensor.delay"):
        CartPoleLagrangianEnv("paper", sensor=Sensor(delay=1e6),
                              episode=EpisodeSettings(max_episode_steps=10 ** 9))
    with pytest.raises(ValueError, match="sensor.delay"):
        CartPoleLagrangianVectorEnv(1024, "paper", sensor=Sensor(delay=1e6))
    assert (1500 * 10 + 1) * 1024 > MAX_DELAY_STATES >= 1500 * 10 + 1


def test_delayed_ring_buffer_equals_a_plain_history():
    # the ring buffer (written in place) against the full list of true states
    n_delay = 7
    env = CartPoleLagrangianEnv("paper", control_dt=0.001, sensor=Sensor(delay=0.007))
    truth = [env.reset(options={"state": [0.0, 0.0, 0.4, 0.0]})[1]["state"]]
    for k in range(40):
        obs, *_ , info = env.step([30.0 * math.sin(k)])
        truth.append(info["state"])
        assert np.array_equal(obs, truth[max(0, len(truth) - 1 - n_delay)]), k
    assert env._line.ring.shape == (n_delay + 1, 4)


def test_env_on_a_mechanism_observes_through_its_encoders():
    """The double pendulum seen by its encoders: the observation is (x, theta1, theta2) of
    the true state, each rounded to its encoder's quantum (computed here), no velocity; the
    env is a valid Gymnasium env."""
    from gymnasium.utils.env_checker import check_env

    from plant.mechanisms import double_cart_pole
    from plant.sensors import CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION

    mech = double_cart_pole()
    episode = EpisodeSettings(action_bound=20.0, max_episode_steps=30)
    env = CartPoleLagrangianEnv(mech, control_dt=0.01, sensor=Sensor.encoders(mech),
                                episode=episode)
    assert env.observation_names == ("x", "theta1", "theta2")
    assert env.observation_space.shape == (3,)
    q = np.array([CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION])
    obs, _ = env.reset(options={"state": [0.01, 0.0, 0.0123, 0.0, -0.02, 0.0]})
    rng = np.random.default_rng(5)
    for _ in range(30):
        s = env.state
        np.testing.assert_array_equal(obs, q * np.round(s[[0, 2, 4]] / q))
        assert np.all(np.abs(obs - s[[0, 2, 4]]) <= q / 2)
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, 1))
        if terminated or truncated:
            break
    check_env(CartPoleLagrangianEnv(mech, sensor=Sensor.encoders(mech), episode=episode),
              skip_render_check=True)
