"""Robustness on a scenario with a sensor: the generic path runs every sample with the
scenario's sensor (and compute delay), and LQG runs in the fused kernel on exact
measurements."""
from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from analysis import simulate
from analysis.evaluation.metrics import compute_metrics
from analysis.robustness.sampled import SamplingSettings, monte_carlo, rerun_sample
from analysis.scenarios.scenario import Scenario
from analysis.robustness.sweeps import is_success
from controllers import LQG, LQR, PID
from controllers.base import compiled_law_of
from controllers.pid import PAPER_GAIN_SETS
from plant import ENCODERS, PAPER, CartPole, Loop

PLANT = CartPole(PAPER)
ENC = Scenario(name="enc", s0=(0.0, 0.0, 0.3, 0.0), t_final=4.0, sensor=ENCODERS,
               theta_limit=1.5)


def _pid(plant):
    return PID(*PAPER_GAIN_SETS["RMSE"])


def test_a_sensor_scenario_runs_every_sample_with_its_sensor():
    mc = monte_carlo({"LQG": LQG, "PID": _pid}, PLANT, 4,
                     sampling=SamplingSettings(spread=0.1, seed=2), scenario=ENC, progress=False)
    for name, factory in (("LQG", LQG), ("PID", _pid)):
        res = mc.results[name]
        assert res.fused                # quantised encoders: the kernel's sensor stage
        for i in range(4):
            tr = rerun_sample(factory, PLANT, i, sampling=SamplingSettings(spread=0.1, seed=2),
                              scenario=ENC)
            assert tr.meta.get("sensor") == "encoders"
            # the same run, by hand: the sample's plant under the scenario's sensor
            by_hand = simulate(CartPole(mc.samples[i].params), factory(PLANT), ENC.s0,
                               ENC.t_final, sensor=ENCODERS, seed=mc.samples[i].noise_seed,
                               loop=Loop(theta_limit=ENC.theta_limit))
            assert np.array_equal(tr.s, by_hand.s)
            assert res.metrics["rmse"][i] == pytest.approx(compute_metrics(tr).rmse,
                                                           rel=1e-12)
            assert bool(res.success[i]) == bool(is_success(tr))


def test_a_full_state_controller_under_encoders_is_refused_before_any_work():
    with pytest.raises(ValueError, match="'LQR'.*missing: x_dot, theta_dot"):
        monte_carlo({"LQR": LQR}, PLANT, 2, scenario=ENC, progress=False)


def test_lqg_runs_fused_with_per_row_plants_and_matches_the_harness():
    lqg = LQG(PLANT)
    assert compiled_law_of(lqg) is not None
    paper = Scenario(name="p", s0=(0.0, 0.0, 0.3, 0.0), t_final=4.0, theta_limit=1.5)
    mc = monte_carlo({"LQG": LQG}, PLANT, 6, sampling=SamplingSettings(seed=4), scenario=paper,
                     progress=False)
    res = mc.results["LQG"]
    assert res.fused
    for i in (0, 5):
        tr = simulate(CartPole(mc.samples[i].params), LQG(PLANT), paper.s0, paper.t_final,
                      loop=Loop(theta_limit=paper.theta_limit))
        assert res.metrics["rmse"][i] == pytest.approx(compute_metrics(tr).rmse, rel=1e-9)
