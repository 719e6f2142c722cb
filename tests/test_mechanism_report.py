"""The comparison on any mechanism: a scenario names its plant, the verdict and the metrics
read every named coordinate, the line-up runs what applies and says why the rest does not."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from analysis.evaluation.coordinates import CART_POLE, Coordinates, coordinates_of
from analysis.evaluation.metrics import (WEIGHTINGS, compute_metrics, coordinate_metrics,
                                         cost_weights, quadratic_cost, time_to_balance)
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import success
from analysis.scenarios.scenario import Scenario
from plant import PAPER, CartPole
from plant.mechanisms import acrobot, double_cart_pole, furuta

DT = 0.01


def run(states, u=None, completed=True, dt=DT):
    """A hand-made trajectory of the given states (one row per sample)."""
    s = np.asarray(states, dtype=float)
    n = s.shape[0] - 1
    return Trajectory(t=np.arange(n + 1) * dt, s=s, u=np.zeros(n) if u is None else u,
                      completed=completed, dt=dt)


def held(state, n=300):
    """``n + 1`` samples of one state (3 s at 10 ms)."""
    return np.tile(np.asarray(state, dtype=float), (n + 1, 1))


# -- the scenario names its plant ------------------------------------------------------------
def test_a_scenario_names_a_library_mechanism_with_parameter_overrides():
    table = {"name": "b", "plant": "double_cart_pole", "s0": {"theta1": 0.1, "theta2": -0.1},
             "t_final": 2.0, "params": {"m2": 0.8}, "model_params": {"m2": 0.75}}
    sc = Scenario.from_mapping(table)
    assert sc.mechanism == "double_cart_pole" and sc.integrator == "rk4"
    assert sc.s0 == (0.0, 0.0, 0.1, 0.0, -0.1, 0.0)
    assert sc.noise_std == (0.0,) * 6
    assert sc.plant().params.m2 == 0.8 and sc.plant().params.m1 == 0.5   # library default
    assert sc.controller_plant().params.m2 == 0.75 and sc.mismatch
    back = Scenario.from_mapping(tomllib.loads(sc.to_toml()))
    assert back == sc and 'plant = "double_cart_pole"' in sc.to_toml()
    # a named entry of s0 is absolute; the others sit at the target (acrobot: theta1 = pi)
    ac = Scenario(mechanism="acrobot", s0={"theta2": 0.05})
    assert ac.s0 == (math.pi, 0.0, 0.05, 0.0)


def test_the_cart_pole_presets_keep_their_defaults():
    sc = Scenario()
    assert sc.mechanism is None and sc.integrator == "paper"
    assert sc.noise_std == (0.0,) * 4 and isinstance(sc.plant(), CartPole)
    assert "plant" not in sc.to_dict()


@pytest.mark.parametrize("table,key", [
    ({"plant": "triple_pendulum", "s0": [0.0]}, "plant: unknown plant 'triple_pendulum'"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "params": {"m": 1.0}},
     "params: unknown parameter 'm' of furuta; allowed Mr, Lr, Mp, Lp, Dr, Dp, g"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "model_params": {"Lq": 1.0}},
     "model_params: unknown parameter 'Lq'"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "params": {"Mp": -1.0}}, "params: "),
    ({"plant": "furuta"}, "s0: a scenario on 'furuta' needs its initial state"),
    ({"plant": "furuta", "s0": [0, 0, 0]}, r"s0 must have shape \(4,\)"),
    ({"plant": "furuta", "s0": {"x": 0.1}}, "s0: unknown state 'x' of furuta"),
    ({"plant": "furuta", "s0": [0, 0, 0.1, 0], "integrator": "paper"},
     "integrator: 'paper' is the cart-pole's own scheme"),
    ({"plant": "furuta", "theta0": 0.1}, "theta0: the cart-pole's shorthand"),
    ({"plant": "furuta", "preset": "ctms", "s0": [0, 0, 0, 0]},
     "plant: give either a cart-pole preset"),
    ({"plant": "no_such_module:f", "s0": [0.0]}, "plant: plant spec 'no_such_module:f'"),
    ({"plant": "math:pi", "s0": [0.0]}, "plant: plant spec 'math:pi' names a float"),
    ({"plant": "builtins:dict", "s0": [0.0]}, "plant: builtins:dict returned a dict, not a plant"),
    ({"plant": "double_cart_pole", "s0": [0.0] * 6, "noise_std": [0.1] * 5},
     "noise_std must be one number or 6 numbers"),
])
def test_a_bad_plant_or_override_is_a_value_error_naming_the_key(table, key):
    with pytest.raises(ValueError, match=key):
        Scenario.from_mapping(table)


def test_a_users_function_names_the_plant(tmp_path, monkeypatch):
    (tmp_path / "my_rig.py").write_text(
        "from plant.mechanisms import furuta\n"
        "def heavy():\n    return furuta().with_params(Mp=0.03)\n")
    monkeypatch.chdir(tmp_path)
    sc = Scenario(mechanism="my_rig:heavy", s0=[0.0, 0.0, 0.05, 0.0])
    assert sc.plant().params.Mp == 0.03 and sc.plant().name == "furuta"


# -- the verdict on named coordinates --------------------------------------------------------
def test_coordinates_of_every_plant():
    assert coordinates_of(CartPole(PAPER)) is CART_POLE
    dp = coordinates_of(double_cart_pole())
    assert (dp.angles, dp.positions, dp.actuated, dp.settles) == (
        ("theta1", "theta2"), ("x",), "x", True)
    ac = coordinates_of(acrobot())
    assert ac.target == (math.pi, 0.0, 0.0, 0.0) and not ac.positions and not ac.settles
    assert ac.label("theta1") == "theta1 - 3.142" and ac.label("theta2") == "theta2"
    with pytest.raises(TypeError, match="plant protocol"):
        coordinates_of(PAPER)
    with pytest.raises(ValueError, match="angles: 'phi'"):
        Coordinates("p", ("x", "x_dot"), ("phi",), (), "x", (0.0, 0.0))


def test_every_angle_must_be_near_its_target_and_the_worst_is_named():
    c = coordinates_of(double_cart_pole())
    assert success(run(held([0.0, 0.0, 0.004, 0.0, -0.009, 0.0])), 5.0,
                   coordinates=c) == (True, "balanced")
    v = success(run(held([0.0, 0.0, 0.004, 0.0, -0.02, 0.0])), 5.0, coordinates=c)
    assert not v.ok and v.reason == ("not balanced: max |theta2| = 0.02 rad in the last 1 s "
                                     "(needs < 0.01)")
    # only the closing second counts: a link far off before it is not judged
    s = held([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    s[:150, 2] = 0.5
    assert success(run(s), 5.0, coordinates=c).ok


def test_angles_are_judged_wrapped_against_a_target_of_pi():
    c = coordinates_of(acrobot())
    up = held([math.pi + 0.005, 0.0, -0.005, 0.0])
    assert success(run(up), coordinates=c).ok
    turned = up + np.array([2 * math.pi, 0.0, -2 * math.pi, 0.0])    # one turn each
    assert success(run(turned), coordinates=c).ok
    hanging = held([0.0, 0.0, 0.0, 0.0])
    v = success(run(hanging), coordinates=c)
    assert not v.ok and "max |theta1 - 3.142| = 3.142 rad" in v.reason


def test_positions_stay_on_the_track_and_the_actuated_one_settles():
    c = coordinates_of(double_cart_pole())
    s = held([0.0] * 6)
    s[100, 0] = -5.5
    v = success(run(s), 5.0, coordinates=c)
    assert not v.ok and v.reason == "left the track: max |x| = 5.5 m > 5 m"
    assert success(run(s), math.inf, coordinates=c).ok        # an unlimited track
    creep = held([0.0] * 6)
    creep[:, 0] = 0.02 * np.arange(creep.shape[0]) * DT         # 2 cm/s to the end
    v = success(run(creep), 5.0, coordinates=c)
    assert not v.ok and v.reason.startswith("x not settled: 0.02 m/s (needs < 0.01)")


def test_a_mechanism_without_positions_is_judged_on_its_angles_alone():
    c = coordinates_of(furuta())
    # the arm (phi, actuated) spinning at 5 rad/s: no track, no settling test for an angle,
    # but phi itself must be near its target
    s = held([0.0] * 4)
    s[:, 0] = 0.003 * np.sin(np.arange(s.shape[0]))
    assert success(run(s), 5.0, coordinates=c).ok
    s[-50:, 0] = 0.2
    v = success(run(s), 5.0, coordinates=c)
    assert not v.ok and v.reason.startswith("not balanced: max |phi| = 0.2 rad")
    diverged = run(held([0.0] * 4, 10), completed=False)
    assert success(diverged, coordinates=c) == (False, "")


def test_the_generic_rule_on_the_cart_poles_coordinates_is_the_cart_poles_rule():
    """The cart-pole's runs go through its own rule (bit-exact); the generic one, read on the
    same coordinates, reaches the same verdicts for the same reasons (its words name the
    actuated coordinate, x, where the cart-pole's say cart)."""
    from analysis.evaluation.verdict import Criterion, _success_on

    assert coordinates_of(CartPole(PAPER)) is CART_POLE
    rng = np.random.default_rng(4)
    verdicts = set()
    for k in range(40):
        s = held([0.0] * 4, 200) + rng.normal(0, [0.5, 0.1, 0.0, 0.1], (201, 4))
        s[:, 2] = rng.uniform(-1, 1, 201) * rng.choice([0.005, 0.012])
        s[:, 0] += rng.choice([0.0, 0.3]) * rng.normal() * np.arange(201) * DT   # drifting
        s[rng.integers(201), 0] = rng.choice([0.0, 3.5])
        tr = run(s)
        for track in (3.0, math.inf):
            own = success(tr, track)
            generic = _success_on(tr, Criterion(track=track), CART_POLE)
            assert own.ok == generic.ok
            if "limit cycle" not in own.reason:
                assert generic.reason == own.reason.replace("cart not", "x not")
            verdicts.add(own.ok)
    assert verdicts == {True, False}


# -- the metrics per named coordinate ---------------------------------------------------------
def test_coordinate_metrics_by_hand():
    c = coordinates_of(acrobot())
    s = held([math.pi + 0.1, 0.0, -0.2, 0.0], 100)
    s[0] = [math.pi, 0.0, 0.0, 0.0]                 # s0 is not measured (the paper's rule)
    m = {cm.name: cm for cm in coordinate_metrics(run(s), c)}
    assert list(m) == ["theta1", "theta2"]
    assert m["theta1"].rms == pytest.approx(0.1, rel=1e-12)
    assert m["theta1"].iae == pytest.approx(0.1 * 100 * DT, rel=1e-12)
    assert m["theta2"].final == pytest.approx(-0.2) and m["theta2"].max_abs == pytest.approx(0.2)
    assert m["theta2"].kind == "angle" and m["theta1"].tail_max_abs == pytest.approx(0.1)


def test_the_cart_poles_theta_metrics_are_the_papers():
    rng = np.random.default_rng(1)
    s = rng.normal(0, 0.05, (501, 4))
    tr = run(s, u=rng.normal(0, 10, 500))
    by = {cm.name: cm for cm in coordinate_metrics(tr, CART_POLE)}
    m = compute_metrics(tr)
    assert by["theta"].rms == m.rmse and by["theta"].iae == m.iae
    assert by["x"].max_abs == m.max_cart_excursion


def test_the_cost_weights_follow_the_cart_poles_rule():
    assert cost_weights(CART_POLE, 500.0) == WEIGHTINGS["common"]
    assert cost_weights(CART_POLE, 10.0, "cart x10") == WEIGHTINGS["cart x10"]
    dp = coordinates_of(double_cart_pole())
    q, r = cost_weights(dp, 100.0)
    assert q == (1.0, 1.0, 100.0, 1.0, 100.0, 1.0) and r == pytest.approx(0.0025, rel=1e-12)
    assert cost_weights(dp, math.inf, "cart x10") == ((10.0, 10.0, 100.0, 1.0, 100.0, 1.0),
                                                     1e-4)
    assert cost_weights(dp, 100.0, "force x10")[1] == pytest.approx(0.025)
    ac = coordinates_of(acrobot())
    tr = run(held([math.pi + 0.1, 0.0, 0.0, 0.2], 100))
    # on the deviation from the target: 100 * 0.1^2 + 1 * 0.2^2 per second, for 1 s
    assert quadratic_cost(tr, *cost_weights(ac, math.inf), coordinates=ac) == \
        pytest.approx(1.0 + 0.04, rel=1e-12)
    assert time_to_balance(tr, coordinates=ac) == math.inf
    assert time_to_balance(run(held([math.pi + 0.001, 0.0, 0.0, 0.0])), coordinates=ac) == 0.0


def test_an_lqr_balances_the_double_pendulum_in_its_scenario():
    from controllers import LQR

    sc = Scenario(name="balance", mechanism="double_cart_pole",
                  s0={"theta1": 0.1, "theta2": 0.1}, t_final=8.0, controller_dt=0.01)
    lqr = LQR(sc.controller_plant(), Q=np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0]), R=0.1,
              dt=0.01)
    tr = sc.simulate(lqr)
    assert tr.s.shape == (8001, 6) and tr.meta["plant"] == "double_cart_pole"
    assert success(tr, sc.track, coordinates=coordinates_of(sc.plant())) == (True, "balanced")
    assert np.max(np.abs(tr.s[-1000:, [2, 4]])) < 0.01
