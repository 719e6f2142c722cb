"""The robustness study's parts: intervals, one-at-a-time sweeps and the b = 0 rule, the
grid-edge flag of a region of attraction, the MPC at 100 Hz in the Monte Carlo against
``simulate`` one plant at a time, the standard responses, the head-to-head and the machine
note.

Reference values are computed here independently of the code under test: interval bounds in
closed form, sampled plants redrawn from the documented generator, verdicts recomputed with
numpy.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from analysis import simulate
from analysis.robustness.attraction import ROA
from analysis.experiments.head_to_head import HeadToHead
from analysis.experiments.lineup import standard_controllers
from analysis.common.machine import machine
from analysis.experiments.responses import cart_step, push_response
from analysis.robustness.sampled import (AtRate, SamplingSettings, clopper_pearson_interval,
                                         monte_carlo, one_at_a_time, wilson_interval)
from analysis.robustness.study import generic_samples, interval_note
from plant.sampling import draw_sample, sweepable_parameters
from analysis.evaluation.verdict import BALANCE_TOLERANCE, BALANCE_WINDOW
from controllers import PID
from plant import PAPER, CartPole
from plant.disturbances import Disturbance

from .reference import ZeroForce

PAPER_PLANT = CartPole(PAPER)


# -- intervals -------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 4, 12, 40])
def test_clopper_pearson_at_the_extremes_is_the_closed_form(n):
    # all n succeed: P(X = n | p) = p^n = alpha/2 at the lower bound
    lo, hi = clopper_pearson_interval(n, n)
    assert lo == pytest.approx(0.025 ** (1 / n), rel=1e-10) and hi == 1.0
    lo, hi = clopper_pearson_interval(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-10)


def test_clopper_pearson_in_between_solves_its_binomial_tail_equations():
    # 3 of 10: the bounds are where P(X >= 3 | lo) = 0.025 and P(X <= 3 | hi) = 0.025,
    # summed here term by term
    lo, hi = clopper_pearson_interval(3, 10)

    def pmf(k, p):
        return math.comb(10, k) * p ** k * (1 - p) ** (10 - k)

    assert sum(pmf(k, lo) for k in range(3, 11)) == pytest.approx(0.025, abs=1e-9)
    assert sum(pmf(k, hi) for k in range(0, 4)) == pytest.approx(0.025, abs=1e-9)
    # the published table value (e.g. Clopper & Pearson 1934's charts): 0.0667-0.6525
    assert (round(lo, 4), round(hi, 4)) == (0.0667, 0.6525)
    # exact intervals are wider than Wilson's
    w = wilson_interval(3, 10)
    assert lo < w[0] and hi > w[1]


@pytest.mark.parametrize("args, name", [((11, 10), "successes"), ((-1, 10), "successes"),
                                        ((1, -2), "n"), ((1, 2, 1.0), "level")])
def test_bad_interval_input_names_the_argument(args, name):
    with pytest.raises(ValueError, match=name):
        clopper_pearson_interval(*args)


def test_the_small_sample_note_states_its_interval():
    assert interval_note(12) == ("even 12 of 12 successes give a 95 % Clopper-Pearson "
                                 f"interval of {100 * 0.025 ** (1 / 12):.1f}-100 %")


def test_generic_sample_counts_follow_the_run_cost():
    line = standard_controllers(PAPER_PLANT, best_pid=False,
                                names=["MPC", "MPC-EKF @ 50 Hz", "SwingUp"])
    assert generic_samples(line["MPC"], 120, 40, 4) == 12           # run_cost 10
    assert generic_samples(line["MPC-EKF @ 50 Hz"], 120, 40, 4) == 4    # run_cost 30
    assert generic_samples(line["SwingUp"], 120, 40, 4) == 40       # run_cost 1, capped
    # the study's own budget, as docs/robustness.md states it: the MPC gets as many plants
    # as the swing-up controllers (the cap), the MPC-EKF 400 / 30 of them
    assert generic_samples(line["MPC"]) == generic_samples(line["SwingUp"]) == 40
    assert generic_samples(line["MPC-EKF @ 50 Hz"]) == 13


# -- one at a time, and b = 0 ----------------------------------------------------------------
def test_b_is_not_offered_when_its_nominal_is_zero():
    assert PAPER.b == 0.0
    assert sweepable_parameters(PAPER) == ("M", "m", "l", "mu")
    assert "b" in sweepable_parameters(replace(PAPER, b=0.1))
    pid = {"PID": lambda plant: PID(-308.08, -63.55, -94.96)}
    with pytest.raises(ValueError, match="b is 0 on the nominal plant"):
        monte_carlo(pid, PAPER_PLANT, 2, vary=("b",), progress=False)
    with pytest.raises(ValueError, match="b is 0"):
        one_at_a_time(pid, PAPER_PLANT, 2, parameters=("m", "b"))
    sweeps = one_at_a_time(pid, PAPER_PLANT, 3, scenario={"t_final": 0.5})
    assert list(sweeps) == ["M", "m", "l", "mu"]


def test_a_one_at_a_time_sample_varies_that_parameter_alone():
    joint = draw_sample(PAPER, 4, 7, spread=0.2)
    one = draw_sample(PAPER, 4, 7, spread=0.2, vary=("l",))
    assert one.params.l == joint.params.l != PAPER.l
    for k in ("M", "m", "mu", "b"):
        assert getattr(one.params, k) == getattr(PAPER, k)
    # the documented generator: M, m, l, ... drawn in that order, uniform on 1 +/- spread
    rng = np.random.default_rng([4, 7])
    factors = [1 + 0.2 * rng.uniform(-1, 1) for _ in range(3)]
    assert one.params.l == PAPER.l * factors[2]


# -- the MPC at 100 Hz in the Monte Carlo ----------------------------------------------------
def test_the_mpc_at_100_hz_in_the_monte_carlo_is_simulate_one_plant_at_a_time():
    """Three plants with m sampled alone, 3 s from pi/4: the generic path's rows are the
    rows of ``simulate`` run here on plants redrawn from the documented generator."""
    mpc = AtRate(standard_controllers(PAPER_PLANT, names=["MPC"])["MPC"], 0.01)
    t_final, n = 3.0, 3
    mc = monte_carlo({"MPC": mpc}, PAPER_PLANT, n, sampling=SamplingSettings(seed=2), vary=("m",),
                     scenario={"t_final": t_final}, progress=False)
    r = mc.results["MPC"]
    assert not r.fused and r.n == n
    k = int(round(BALANCE_WINDOW / 1e-3))
    for i in range(n):
        rng = np.random.default_rng([2, i])
        rng.uniform(-1, 1)                              # M's draw
        plant = CartPole(replace(PAPER, m=PAPER.m * (1 + 0.2 * rng.uniform(-1, 1))))
        tr = simulate(plant, mpc(PAPER_PLANT), (0, 0, math.pi / 4, 0), t_final,
                      record_info=False)
        tail = np.abs((tr.s[-k:, 2] + math.pi) % (2 * math.pi) - math.pi).max()
        ok = tr.completed and tail < BALANCE_TOLERANCE and np.abs(tr.s[:, 0]).max() <= 5.0
        assert r.success[i] == ok
        assert r.metrics["max_abs_x"][i] == np.abs(tr.s[:, 0]).max()
        assert r.metrics["peak_force"][i] == np.abs(tr.u).max()


# -- regions of attraction -------------------------------------------------------------------
def _roa(success):
    s = np.asarray(success, bool)
    th, td = np.linspace(-1, 1, s.shape[0]), np.linspace(-2, 2, s.shape[1])
    return ROA(theta0=th, theta_dot0=td, success=s, finished=np.ones_like(s),
               cell_area=np.full(s.shape, 0.5 * 1.0), name="c", x0=0.0, t_final=5.0,
               track=5.0)


def test_a_region_that_reaches_the_grid_edge_says_its_area_is_a_lower_bound():
    inner = np.zeros((5, 5), bool)
    inner[1:4, 1:4] = True
    r = _roa(inner)
    assert not r.touches_edge and r.area == 9 * 0.5
    assert r.area_label == "area 4.5 rad^2/s"
    for edge in ((0, 2), (4, 2), (2, 0), (2, 4)):
        s = inner.copy()
        s[edge] = True
        r = _roa(s)
        assert r.touches_edge and r.area == 10 * 0.5
        assert r.area_label.startswith("area >= 5 rad^2/s") and "lower bound" in r.area_label
    assert not _roa(np.zeros((3, 3), bool)).touches_edge


# -- standard responses ----------------------------------------------------------------------
def test_a_controller_that_does_not_read_x_cannot_take_a_cart_step():
    s = cart_step(lambda p: PID(-308.08, -63.55, -94.96), PAPER_PLANT)
    assert not s.tracks and "does not read x" in s.reason and math.isnan(s.rise_time)


def test_the_lqr_fc_cart_step_and_push_on_a_frictionless_plant():
    plant = CartPole(replace(PAPER, friction="none"))
    lqr = standard_controllers(plant, names=["LQR-fc"])["LQR-fc"]
    s = cart_step(AtRate(lqr, 0.01), plant, step=0.5, t_final=10.0)
    assert s.tracks and s.completed
    assert s.final_error < 1e-3 and s.x_band_time < 10.0
    assert s.undershoot > 0.0            # non-minimum phase: the cart first moves away
    p = push_response(AtRate(lqr, 0.01), plant, push=Disturbance("impulse", 1.0, 10.0, 0.1),
                      t_final=8.0)
    assert p.completed and 0.0 < p.recovery_time < 7.0 and p.peak_abs_theta > BALANCE_TOLERANCE


def test_no_control_does_not_recover_from_a_push():
    p = push_response(lambda plant: ZeroForce(), CartPole(replace(PAPER, friction="none")),
                      push=Disturbance("impulse", 1.0, 5.0, 0.1), t_final=3.0,
                      theta_limit=1.5)
    assert p.recovery_time == math.inf


@pytest.mark.parametrize("kw, name", [({"step": 0.0}, "step"), ({"t_final": -1}, "t_final")])
def test_bad_step_input_names_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        cart_step(lambda p: PID(1, 0, 0), PAPER_PLANT, **kw)


# -- head to head and the machine ------------------------------------------------------------
def test_head_to_head_wins_ties_and_losses():
    a = np.array
    h = HeadToHead(names=("A", "B"), theta0=a([0.1, 0.2, 0.3, 0.4]), force_limits=a([1.0]),
                   theta0_force=0.1, nominal_force_limit=500.0,
                   success_theta={"A": a([True, True, False, True]),
                                  "B": a([True, False, False, True])},
                   cost_theta={"A": a([1.0, 2.0, 9.0, 1.5]), "B": a([1.01, 9.0, 9.0, 1.0])},
                   tail_theta={}, success_force={"A": a([True]), "B": a([True])},
                   cost_force={"A": a([1.0]), "B": a([1.0])}, tail_force={},
                   controller_dt=0.01, t_final=10.0)
    # 1 % apart: a tie; A alone succeeds: a win; both fail: a tie; B 33 % cheaper: a loss
    np.testing.assert_array_equal(h.wins("A", "B"), [0, 1, 0, -1])
    np.testing.assert_array_equal(h.wins("B", "A"), [0, -1, 0, 1])
    with pytest.raises(ValueError, match="sweep"):
        h.wins("A", "B", "x")


def test_the_machine_note_names_cpu_cores_and_load():
    m = machine()
    assert m.cores >= 1 and m.cpu
    assert f"{m.cores} core" in m.note and m.cpu in m.note
    if m.load is not None:
        assert f"load average {m.load[0]:.1f}" in m.note


# -- the pages -------------------------------------------------------------------------------
def test_the_robustness_pages_state_counts_intervals_and_the_b_rule():
    from analysis.robustness.study import robustness_study
    from reports.document.layout import PAGE_SIZE
    from reports.figures.robustness import robustness_pages

    line = standard_controllers(PAPER_PLANT, names=["LQR-fc", "PID-RMSE"])
    study = robustness_study(PAPER_PLANT, line, quick=True, cache=False)
    assert study.fused == ("PID-RMSE", "LQR-fc") and study.generic == ()
    assert study.not_swept == ("b",) and list(study.sweeps) == ["M", "m", "l", "mu"]
    assert study.head_to_head is None            # no MPC in the line-up given
    main, appendix = robustness_pages(study)
    assert len(main) == 1 and appendix
    assert all(tuple(p.get_size_inches()) == pytest.approx(PAGE_SIZE) for p in main + appendix)
    text = " ".join(" ".join(t.get_text() for t in main[0].texts).split())
    assert "Not swept: b (0 on the nominal plant" in text
    assert "100 Hz" in text and "40 plants" in text
    table = " ".join(" ".join(t.get_text() for p in appendix for t in p.texts).split())
    r = study.joint.results["LQR-fc"]
    lo, hi = wilson_interval(r.successes, r.n)
    assert f"{100 * r.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]" in table
    assert "does not read x" in table            # the PID cannot take a cart step
