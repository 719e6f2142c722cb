"""controllers.PolicyController: any observation -> action policy as a controller."""
import math
import pickle

import numpy as np
import pytest

from analysis import compute_metrics, simulate
from analysis.experiments.compare import compare
from analysis.scenarios.scenario import Scenario
from controllers import LQR, PolicyController, PolicyFactory, wrap_angle
from plant import ENCODERS, PAPER, CartPole

PLANT = CartPole(PAPER)
CDT = 0.01
S0 = [0.1, 0.0, math.pi / 4, 0.0]


class LinearPolicy:
    """``action = -K obs`` with numpy's matrix product (picklable: module level)."""

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, obs):
        return -self.K @ obs


class LeftToRightPolicy:
    """The LQR's own arithmetic: ``-(k0 x + k1 x_dot + k2 wrap(theta) + k3 theta_dot)``,
    summed left to right."""

    def __init__(self, K):
        self.k = [float(v) for v in np.ravel(K)]

    def __call__(self, obs):
        k = self.k
        return -(k[0] * obs[0] + k[1] * obs[1] + k[2] * wrap_angle(obs[2]) + k[3] * obs[3])


class PredictAgent:
    """Stable-Baselines3's calling convention: ``predict(obs, deterministic) -> (a, state)``."""

    def __init__(self, K):
        self.K = np.asarray(K, dtype=float)
        self.calls = []
        self.resets = 0

    def predict(self, obs, deterministic=False):
        self.calls.append(deterministic)
        return (-self.K @ obs).reshape(1), None

    def reset(self):
        self.resets += 1


def _lqr_run(t_final=6.0):
    lqr = LQR(PLANT, dt=CDT)
    return lqr, simulate(PLANT, lqr, S0, t_final)


def test_linear_policy_reproduces_the_lqr_to_1e_12():
    lqr, ref = _lqr_run()
    traj = simulate(PLANT, PolicyController(LinearPolicy(lqr.K), dt=CDT), S0, 6.0)
    assert traj.completed and ref.completed
    # not bit-for-bit: numpy's dot product sums in its own order and the LQR wraps theta
    # as (theta + pi) - pi, which moves the angle by up to half an ulp of pi
    assert np.max(np.abs(traj.s - ref.s)) <= 1e-12
    assert np.max(np.abs(traj.u - ref.u)) <= 1e-9 * max(1.0, np.max(np.abs(ref.u)))
    assert compute_metrics(traj).rmse == pytest.approx(compute_metrics(ref).rmse, rel=1e-12)


def test_the_lqrs_own_arithmetic_is_bit_for_bit():
    lqr, ref = _lqr_run()
    traj = simulate(PLANT, PolicyController(LeftToRightPolicy(lqr.K), dt=CDT), S0, 6.0)
    assert np.array_equal(traj.s, ref.s) and np.array_equal(traj.u, ref.u)


def test_predict_objects_are_called_deterministically_and_reset():
    lqr, ref = _lqr_run(2.0)
    agent = PredictAgent(lqr.K)
    ctrl = PolicyController(agent, dt=CDT)
    traj = simulate(PLANT, ctrl, S0, 2.0)
    assert len(agent.calls) == 200 and all(agent.calls) and agent.resets == 1
    assert np.max(np.abs(traj.s - ref.s)) <= 1e-12
    assert ctrl.last_info["action"] == pytest.approx(traj.u[-1], abs=1e-9)


def test_partial_observation_gets_only_what_it_reads():
    seen = []
    ctrl = PolicyController(lambda obs: seen.append(obs.copy()) or 0.0, reads=ENCODERS)
    assert ctrl.reads == ("x", "theta")
    ctrl(0.0, np.array([1.0, np.nan, 2.0, np.nan]))
    ctrl2 = PolicyController(lambda obs: seen.append(obs.copy()) or 0.0,
                             reads=["x_dot", "theta_dot"])
    ctrl2(0.0, [1.0, 2.0, 3.0, 4.0])
    assert [o.tolist() for o in seen] == [[1.0, 2.0], [2.0, 4.0]]
    assert seen[0].dtype == np.float64
    full = PolicyController(lambda obs: 0.0)
    assert full.reads == ("x", "x_dot", "theta", "theta_dot") and full.dt is None


def test_action_scale_and_observation_is_a_copy():
    s = np.array([0.0, 0.0, 0.2, 0.0])

    def mutating(obs):
        obs[:] = 99.0
        return 0.5

    ctrl = PolicyController(mutating, action_scale=200.0)
    assert ctrl(0.0, s) == 100.0 and s.tolist() == [0.0, 0.0, 0.2, 0.0]


def test_non_finite_action_stops_the_run_marked_not_completed():
    traj = simulate(PLANT, PolicyController(lambda obs: float("nan")), S0, 1.0)
    assert not traj.completed and "non-finite force" in traj.message


def test_policy_runs_in_compare_through_a_picklable_factory():
    lqr = LQR(PLANT, dt=CDT)
    factory = PolicyFactory(LinearPolicy(lqr.K), dt=CDT)
    assert pickle.loads(pickle.dumps(factory))(PLANT).dt == CDT
    sc = Scenario(name="pi/6", s0=(0.0, 0.0, math.pi / 6, 0.0), t_final=8.0)

    class Serial:
        def map(self, fn, items):
            return map(fn, items)

    res = compare({"policy": factory, "LQR": lambda plant, dt=None: LQR(plant, dt=CDT)},
                  [sc], progress=False, executor=Serial())
    row, ref = res.row("pi/6", "policy"), res.row("pi/6", "LQR")
    assert row.success == ref.success
    assert row.rmse == pytest.approx(ref.rmse, rel=1e-12)
    slow = PolicyFactory(LinearPolicy(lqr.K), dt=CDT)(PLANT, dt=0.02)
    assert slow.dt == 0.02                   # a scenario's controller_dt wins


@pytest.mark.parametrize("kwargs,exc,word", [
    ({"policy": 3}, TypeError, "policy"),
    ({"policy": abs, "dt": 0.0}, ValueError, "dt"),
    ({"policy": abs, "reads": ("theta", "x")}, ValueError, "reads"),
    ({"policy": abs, "reads": ("y",)}, ValueError, "reads"),
    ({"policy": abs, "reads": "theta"}, TypeError, "reads"),
    ({"policy": abs, "action_scale": -1.0}, ValueError, "action_scale"),
    ({"policy": abs, "name": 3}, TypeError, "name"),
])
def test_bad_arguments_name_themselves(kwargs, exc, word):
    with pytest.raises(exc, match=word):
        PolicyController(**kwargs)


def test_bad_actions_are_type_errors():
    with pytest.raises(TypeError, match="one action"):
        PolicyController(lambda obs: [1.0, 2.0])(0.0, [0, 0, 0, 0])
    with pytest.raises(TypeError, match="policy must return"):
        PolicyController(lambda obs: "left")(0.0, [0, 0, 0, 0])
    with pytest.raises(ValueError, match="4 numbers"):
        PolicyController(lambda obs: 0.0)(0.0, [0, 0, 0])
