"""The controller a newcomer writes first runs everywhere: three members, no ``last_info``,
no ``reads``, no seams (the "Your own controller" class of docs/controllers.md, verbatim)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import BatchSettings, rollout_batch, simulate
from analysis.experiments.compare import compare
from analysis.scenarios.scenario import Scenario
from controllers import LQR
from plant import ENCODERS, PAPER, CartPole


class Mine:
    dt = 0.01
    def reset(self): pass  # noqa: E301, E704
    def __call__(self, t, s): return -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]  # noqa


PLANT = CartPole(PAPER)
S0 = [0.0, 0.0, 0.3, 0.0]


def law(s):
    """The class's law, written out here, saturated at the paper's 500 N."""
    u = -900 * s[2] - 120 * s[3] + 10 * s[0] + 25 * s[1]
    return min(500.0, max(-500.0, u))


def test_it_is_a_controller():
    from controllers import Controller

    assert isinstance(Mine(), Controller)


def test_it_runs_through_simulate():
    tr = simulate(PLANT, Mine(), S0, 15.0)
    assert tr.completed and tr.n_steps == 15000
    assert set(tr.info) == {"u_cmd", "disturbance"}          # no diagnostics of its own
    # held for 10 plant steps, computed from the state at each 10 ms sample
    for k in (0, 10, 500, 14990):
        assert tr.u[k] == pytest.approx(law(tr.s[k]), rel=1e-12, abs=1e-12)
        np.testing.assert_array_equal(tr.u[k:k + 10], tr.u[k])
    # the rod is caught from 0.3 rad: inside a few degrees after the first second
    assert np.max(np.abs(tr.s[1000:, 2])) < 0.1
    # record_info=False is the same run
    np.testing.assert_array_equal(simulate(PLANT, Mine(), S0, 15.0, record_info=False).s,
                                  tr.s)


def test_it_is_refused_under_encoders_with_the_remedy():
    with pytest.raises(ValueError, match="Mine reads x, x_dot, theta, theta_dot.*Observed"):
        simulate(PLANT, Mine(), S0, 1.0, sensor=ENCODERS)


@pytest.mark.parametrize("parallel", [False, True])
def test_it_runs_through_rollout_batch(parallel):
    s0 = np.array([[0, 0, 0.1, 0], [0, 0, -0.2, 0], [0.5, 0, 0.05, 0], [0, 0.3, 0, 0]])
    res = rollout_batch(PLANT, Mine(), s0, 3.0, settings=BatchSettings(parallel=parallel))
    assert res.gains.shape == (4, 0)                          # the generic path
    assert res.completed.all()
    for j in range(4):
        ref = simulate(PLANT, Mine(), s0[j], 3.0, record_info=False)
        np.testing.assert_array_equal(res.s[j], ref.s)
        np.testing.assert_array_equal(res.u[j], ref.u)
        assert res.rmse[j] == pytest.approx(math.sqrt(np.mean(ref.s[1:, 2] ** 2)), rel=1e-12)


def test_it_runs_through_compare_in_this_process():
    """Two pairs run in this process (below analysis.experiments.compare.PARALLEL_MIN_PAIRS)."""
    sc = Scenario(name="paper 0.3", s0=tuple(S0), t_final=5.0)
    result = compare({"Mine": lambda plant: Mine(), "LQR": LQR}, [sc], progress=False)
    row = result.row("paper 0.3", "Mine")
    ref = simulate(sc.plant(), Mine(), S0, 5.0)
    assert row.rmse == pytest.approx(math.sqrt(np.mean(ref.s[1:, 2] ** 2)), rel=1e-12)
    assert result.row("paper 0.3", "LQR").success


def test_it_runs_through_compare_in_worker_processes():
    scs = [Scenario(name=f"theta0 {th}", s0=(0.0, 0.0, th, 0.0), t_final=2.0)
           for th in (0.1, 0.2)]
    result = compare({"Mine": lambda plant: Mine(), "LQR": LQR}, scs, progress=False)
    for sc in scs:
        ref = simulate(sc.plant(), Mine(), sc.s0, 2.0)
        row = result.row(sc.name, "Mine")
        assert row.rmse == pytest.approx(math.sqrt(np.mean(ref.s[1:, 2] ** 2)), rel=1e-12)


def test_it_runs_through_the_quick_report(tmp_path):
    from reports.pages.comparison import build_report

    out = tmp_path / "r.pdf"
    res = build_report(out, quick=True, controllers={"Mine": lambda plant: Mine()},
                       progress=False, robustness_samples=4)
    assert out.stat().st_size > 0
    assert res.comparison.controllers == ("Mine",)
    # its rows are the runs simulate gives, scenario by scenario (the comparison measures
    # the angle wrapped to [-pi, pi): the rod may turn over)
    for sc in res.comparison.scenarios:
        ref = simulate(sc.plant(), Mine(), sc.initial_state(), sc.t_final)
        wrapped = np.mod(ref.s[1:, 2] + math.pi, 2 * math.pi) - math.pi
        assert res.comparison.row(sc.name, "Mine").rmse == pytest.approx(
            math.sqrt(np.mean(wrapped ** 2)), rel=1e-12)
    # no linear loop, no compiled law: no margins, the generic robustness pages
    assert not any(t.startswith("Stability margins") for t in res.pages)
    assert "Robustness (generic path, 4 samples): success rate over sampled plants" \
        in res.pages
