"""Scenario.simulate(record_info=False): a compiled law runs in the fused kernel, the same run
as the harness's to the bit, and compare's rows do not change with the path."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.simulation.batch import simulate_compiled
from analysis.experiments.compare import row_from_trajectory, run_pair
from analysis.experiments.lineup import pid_factory
from controllers.estimators.observed import LQG
from controllers.factories import Factory
from controllers.lqr import LQR
from analysis.scenarios.scenario import load_scenarios
from plant import PAPER, CartPole
from analysis import SUITE_DIR

from .reference import ZeroForce

SUITE = {s.name: dataclasses.replace(s, t_final=min(s.t_final, 3.0))
         for s in load_scenarios(SUITE_DIR)}
FACTORIES = {"PID": pid_factory((-308.08, -63.55, -94.96)), "LQR": Factory(LQR, estimator="KF"),
             "LQR-fc": Factory(LQR, {"friction_compensation": True}, estimator="KF"),
             "LQG": Factory(LQG, default_dt=0.01)}


def _design(sc, factory):
    cdt = sc.controller_dt
    plant = sc.controller_plant()
    return factory(plant) if cdt is None else factory(plant, dt=cdt)


@pytest.mark.parametrize("scenario", sorted(SUITE))
@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_the_fused_route_is_the_harness_run(scenario, name):
    sc = SUITE[scenario]
    if name != "LQG" and sc.sensor is not None and not sc.sensor.full_state:
        pytest.skip("a full-state controller is refused by this sensor")
    ref = sc.simulate(_design(sc, FACTORIES[name]))
    fast = sc.simulate(_design(sc, FACTORIES[name]), record_info=False)
    assert np.array_equal(fast.t, ref.t)
    assert np.array_equal(fast.s, ref.s, equal_nan=True)
    assert np.array_equal(fast.u, ref.u, equal_nan=True)
    assert (fast.completed, fast.message) == (ref.completed, ref.message)
    assert fast.meta["rollout_status"] == ref.meta["rollout_status"]
    if sc.needs_harness:            # disturbances or a computation delay: the harness ran
        assert "path" not in fast.meta
    else:
        assert fast.meta["path"] == "fused" and dict(fast.info) == {}
    # the row is computed from the trajectory alone: the same either way
    assert row_from_trajectory(sc, name, fast) == row_from_trajectory(sc, name, ref)


def test_compare_runs_a_compiled_law_fused_and_keeps_the_mpc_diagnostics():
    sc = SUITE["paper"]
    row, traj = run_pair(sc, "PID", FACTORIES["PID"])
    assert traj.meta["path"] == "fused" and row.success is not None
    from controllers.factories import lineup_mpc

    sc_short = dataclasses.replace(sc, t_final=0.5)
    row, traj = run_pair(sc_short, "MPC", Factory(lineup_mpc, run_cost=10.0,
                                                  offers_linear_loop=False, estimator="EKF"))
    assert "path" not in traj.meta and "solve_time" in traj.info
    assert row.solve_time_median > 0


def test_no_compiled_law_means_no_fused_route():
    assert simulate_compiled(CartPole(PAPER), ZeroForce(), [0, 0, 0.1, 0], 0.1) is None
    traj = SUITE["paper"].simulate(ZeroForce(), record_info=False)
    assert "path" not in traj.meta and traj.n_steps == 3000
