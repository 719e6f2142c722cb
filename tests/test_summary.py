"""The answer pages: the recommendation and its caveats written from the numbers, and one
results matrix on one page (repeats collapsed, N/A apart from failure, marks for marginal
and seed-dependent verdicts)."""
import math

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from analysis.experiments.compare import Comparison, Row
from analysis.scenarios.scenario import Scenario
from reports.document.layout import PAGE_SIZE
from reports.pages.summary import (answer_paragraphs, failure_code, matrix_cell, matrix_pages,
                             weighting_sentence)


def _row(sc, c, ok=True, cost=10.0, reason=None, **kw):
    base = dict(tail_abs_theta=0.001, end_speed=0.0, max_abs_x=0.5, cost=cost,
                cost_cart10=cost, cost_force10=cost, settling_time=1.0)
    base.update(kw)
    return Row(sc, c, ok, reason or ("balanced" if ok else "not balanced: x"), **base)


SC = {n: Scenario(name=n, t_final=2.0, track=3.0)
      for n in ("paper", "push", "model mismatch", "encoders", "noise")}
NAMES = ("LQR-fc", "MPC", "PID")


def _cmp():
    rows = [
        _row("paper", "LQR-fc", cost=50.0), _row("paper", "MPC", cost=50.4),
        _row("paper", "PID", ok=False, reason="cart not settled: it moves at 0.08 m/s over "
             "the last 1 s (needs < 0.01)", end_speed=0.08, tail_abs_theta=0.002),
        _row("push", "LQR-fc", cost=1.58), _row("push", "MPC", cost=3.19),
        _row("push", "PID", ok=False, reason="left the track: max |x| = 3.011 m > 3 m",
             max_abs_x=3.011),
        _row("model mismatch", "LQR-fc", cost=20.0),
        _row("model mismatch", "MPC", ok=False, reason="not balanced: limit cycle of 0.11 rad",
             tail_abs_theta=0.11),
        _row("model mismatch", "PID", ok=False, tail_abs_theta=0.01003),
        Row("encoders", "LQR-fc", False, "the sensor gives no velocities", applicable=False),
        _row("encoders", "MPC", cost=7.0), _row("encoders", "PID", ok=False),
        _row("noise", "LQR-fc", cost=9.0, seeds=5, seed_successes=5),
        _row("noise", "MPC", cost=9.5, seeds=5, seed_successes=5),
        _row("noise", "PID", cost=30.0, seeds=5, seed_successes=3),
    ]
    return Comparison(scenarios=tuple(SC.values()), controllers=NAMES, rows=tuple(rows),
                      trajectories={})


def test_failure_codes():
    assert failure_code("diverged: |theta| > 1.2 rad") == "div"
    assert failure_code("not balanced: max |theta| = 0.02 rad") == "bal"
    assert failure_code("cart not settled: x; left the track: y") == "track+"
    assert failure_code("cart not settled: x") == "drift"


def test_the_answer_is_written_from_the_numbers():
    text = "\n".join(answer_paragraphs(_cmp()))
    # LQR-fc 4/4 (1 N/A) and MPC 4/5 have 4 successes each; LQR-fc has the lower ratio
    assert text.startswith("Recommendation: LQR-fc. It succeeds in 4/4, 1 N/A counted")
    assert "as many as MPC" in text
    # the MPC's losses to its fair baseline, from the numbers
    assert "it fails where LQR-fc succeeds in model mismatch (not balanced)" in text \
        or "it fails where LQR-fc succeeds in model mismatch (limit cycle of 0.11 rad)" in text
    assert "it costs more in push (2.02x)" in text
    assert "Ties (within 2 %): paper: LQR-fc, MPC" in text           # 0.8 % apart: a tie
    assert "PID in noise 3/5" in text                                 # seed-dependent
    assert "PID in push (fails: 3.011 vs 3 m)" in text               # marginal
    assert "PID in model mismatch (fails: 0.01003 vs 0.01 rad)" in text
    assert "PID in paper (0.08 m/s)" in text                          # the drifting cart
    assert "LQR-fc in encoders (the sensor gives no velocities)" in text
    assert "Under other weightings" in text


def test_a_changed_number_changes_the_answer():
    """Nothing is hard-coded: with the MPC cheaper on push, the sentence says so."""
    cmp = _cmp()
    rows = tuple(_row("push", "MPC", cost=0.79) if (r.scenario, r.controller) == ("push", "MPC")
                 else r for r in cmp.rows)
    cmp = Comparison(cmp.scenarios, cmp.controllers, rows, {})
    text = "\n".join(answer_paragraphs(cmp))
    assert "it costs less in push (0.50x)" in text and "costs more in push" not in text


def test_matrix_cells_mark_na_ties_margins_and_seeds():
    cmp = _cmp()
    assert matrix_cell(cmp, cmp.row("encoders", "LQR-fc"))[0] == "N/A"
    assert matrix_cell(cmp, cmp.row("paper", "LQR-fc"))[0] == "Y 50="      # tie
    assert matrix_cell(cmp, cmp.row("push", "LQR-fc"))[0] == "Y 1.6*"      # best
    assert matrix_cell(cmp, cmp.row("push", "PID"))[0] == "N track\nedge"  # marginal
    assert matrix_cell(cmp, cmp.row("noise", "PID"))[0] == "Y 30\n3/5"
    text, spare = matrix_cell(cmp, cmp.row("push", "PID"))
    assert spare == pytest.approx(-0.011 / 3)
    # the nearest limit: 0.5 m of a 3 m track (0.001 rad of 0.01 leaves 90 %)
    assert matrix_cell(cmp, cmp.row("paper", "MPC"))[1] == pytest.approx(1.0 - 0.5 / 3.0)


def test_the_matrix_fits_one_page_and_cuts_no_description():
    pages = matrix_pages(_cmp())
    assert len(pages) == 1
    fig = pages[0]
    assert tuple(fig.get_size_inches()) == pytest.approx(PAGE_SIZE)
    FigureCanvasAgg(fig).draw()
    texts = [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]
    joined = "\n".join(texts)
    assert "..." not in joined and "N/A" in joined and "3/5" in joined
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    for t in fig.findobj(lambda a: hasattr(a, "get_window_extent") and hasattr(a, "get_text")):
        if not t.get_text().strip():
            continue
        e = t.get_window_extent(renderer)
        assert e.x0 >= box.x0 - 1 and e.x1 <= box.x1 + 1 and e.y0 >= box.y0 - 1, t.get_text()


def test_the_weighting_sentence_says_whether_the_order_holds():
    text = weighting_sentence(_cmp())
    assert "cart x10: Q = diag(10, 10, 100, 1)" in text and "force x10" in text
    assert "stay the same" in text


def test_equal_successes_and_ratios_within_the_band_are_a_tie_not_a_recommendation():
    """Two controllers with the same successes whose median cost ratios lie within the tie
    band: the answer names a tie and where each fails, and ranks neither first by name."""
    rows = [_row("paper", "A", cost=10.0), _row("paper", "B", cost=10.1),
            _row("push", "A", cost=5.0), _row("push", "B", ok=False),
            _row("noise", "A", ok=False), _row("noise", "B", cost=7.0)]
    cmp = Comparison(scenarios=(SC["paper"], SC["push"], SC["noise"]), controllers=("A", "B"),
                     rows=tuple(rows), trajectories={})
    text = "\n".join(answer_paragraphs(cmp))
    assert text.startswith("Recommendation: a tie between A, B. Each succeeds in 2/3")
    assert "A in noise (not balanced); B in push (not balanced)" in text


def test_a_recommended_controller_that_missed_its_deadline_is_a_caveat_with_its_numbers():
    """The answer says when the recommended controller's solver missed its deadline: the
    late samples and the fallbacks summed over its counted runs, its slowest call and the
    sample time it had; a controller without misses (or without a solver) gets no line."""
    cmp = _cmp()
    rows = tuple(r if r.controller != "LQR-fc" or not r.applicable else Row(
        **{**r.__dict__, "deadline_misses": 3.0 if r.scenario == "paper" else 0.0,
           "fallbacks": 2.0 if r.scenario == "paper" else 1.0,
           "solve_time_max": 0.0123 if r.scenario == "paper" else 0.004,
           "controller_dt": 0.01}) for r in cmp.rows)
    text = "\n".join(answer_paragraphs(Comparison(cmp.scenarios, cmp.controllers, rows, {})))
    assert ("Real time, on this machine: LQR-fc missed its deadline in 3 samples of its "
            "counted runs (5 used the shifted plan or the LQR instead; slowest call 12.3 ms in "
            "paper, sample time 10 ms). Its verdicts include those fallbacks, but a late "
            "command that was not replaced is applied at its sample as if it had come on time "
            "(only a scenario's compute delay holds a command back)") in text
    assert "Real time" not in "\n".join(answer_paragraphs(_cmp()))


def test_the_answer_says_whether_the_first_place_holds_without_the_marginal_verdicts():
    """A first place won by a pass within 5 % of the track's edge: counted as neither
    success nor failure, that verdict leaves B alone in first place, and the answer says
    so; where the marginal verdicts decide nothing it says the first place stays."""
    rows = [_row("paper", "A"), _row("paper", "B"),
            _row("push", "A", max_abs_x=2.99),                       # passes by 1 cm
            _row("push", "B", ok=False, tail_abs_theta=0.5),
            _row("noise", "A"), _row("noise", "B"),
            _row("model mismatch", "A", ok=False, tail_abs_theta=0.5),
            _row("model mismatch", "B")]
    cmp = Comparison(scenarios=(SC["paper"], SC["push"], SC["noise"], SC["model mismatch"]),
                     controllers=("A", "B"), rows=tuple(rows), trajectories={})
    text = "\n".join(answer_paragraphs(cmp))
    assert text.startswith("Recommendation: a tie between A, B. Each succeeds in 3/4")
    assert ("Counting the 1 marginal verdict(s) as neither success nor failure changes the "
            "first place to B (B 3/4).") in text
    assert ("Counting the 2 marginal verdict(s) as neither success nor failure leaves the "
            "first place as it is (LQR-fc 4/4, 1 N/A).") in "\n".join(answer_paragraphs(_cmp()))


def test_the_answer_names_the_scenarios_where_estimators_differ():
    """Controllers behind different estimators on the same outputs: the scenarios with the
    same split are named together, each estimator with the controllers behind it; a
    scenario where every filtered row has the same estimator is not named."""
    cmp = _cmp()
    est = {("encoders", "MPC"): "EKF", ("encoders", "PID"): "KF", ("noise", "MPC"): "EKF",
           ("noise", "LQR-fc"): "KF", ("paper", "LQR-fc"): "KF", ("paper", "MPC"): "KF"}
    rows = tuple(Row(**{**r.__dict__, "estimator": est.get((r.scenario, r.controller), "")})
                 for r in cmp.rows)
    text = "\n".join(answer_paragraphs(Comparison(cmp.scenarios, cmp.controllers, rows, {})))
    assert ("Different estimators behind the same outputs (each knows its controller's model, "
            "so these rows compare controller + estimator): encoders: EKF behind MPC, KF behind "
            "PID; noise: EKF behind MPC, KF behind LQR-fc. A difference there may be the "
            "estimator's, not the controller's.") in text
    assert "Different estimators" not in "\n".join(answer_paragraphs(_cmp()))


# -- the design table's actuators --------------------------------------------------------------
def test_actuator_text_names_each_bound_against_the_plants():
    from reports.pages.summary import actuator_text

    assert actuator_text(500.0, 500.0) == "|u| <= 500 N"
    assert actuator_text(math.inf, math.inf) == "|u| unbounded (the plant has no force limit)"
    assert actuator_text(6.86, math.inf) == "|u| <= 6.86 N, tighter than the plant's (none)"
    assert actuator_text(100.0, 500.0) == "|u| <= 100 N, tighter than the plant's (500 N)"
    assert actuator_text(900.0, 500.0) == "|u| <= 900 N, looser than the plant's (500 N)"
    assert actuator_text(math.inf, 500.0) == "|u| unbounded in its plan, the plant clips at 500 N"
    for bad in (0.0, -1.0, math.nan, "500"):
        with pytest.raises(ValueError, match="limit"):
            actuator_text(bad, 500.0)


def test_the_design_table_states_each_controllers_actuator_on_an_unlimited_plant():
    """CTMS has no force limit: the LQR and the MPC of the line-up are both unbounded and the
    table says so; an MPC given a bound of its own is named as the weaker actuator."""
    from controllers import LQR, MPC, MPCSettings
    from plant import CTMS, PAPER, CartPole
    from reports.pages.summary import design_rows

    factories = {"LQR": LQR, "MPC": lambda p: MPC(p, horizon=5),
                 "MPC-100N": lambda p: MPC(p, horizon=5,
                                           settings=MPCSettings(force_limit=100.0))}
    rows = {r[0]: r[2] for r in design_rows(CartPole(CTMS), factories)}
    unbounded = "|u| unbounded (the plant has no force limit)"
    assert unbounded in rows["LQR"] and unbounded in rows["MPC"]
    assert "|u| <= 100 N, tighter than the plant's (none)" in rows["MPC-100N"]
    rows = {r[0]: r[2] for r in design_rows(CartPole(PAPER), factories)}
    assert "|u| <= 500 N" in rows["LQR"] and "|u| <= 500 N" in rows["MPC"]
    assert "|u| <= 100 N, tighter than the plant's (500 N)" in rows["MPC-100N"]


# -- the head-to-head's sentences --------------------------------------------------------------
def test_the_head_to_head_sentence_names_only_the_clauses_that_have_points():
    """Wins, losses, ties and double failures over the grid, from ``HeadToHead.wins``: a
    clause appears only with its points (no "at none"), each with its unit, the first
    clause naming the controller."""
    import numpy as np

    from analysis.experiments.head_to_head import HeadToHead
    from reports.pages.mpc import head_to_head_text

    grid = np.array([0.2, 0.4, 0.6])
    forces = np.array([60.0, 100.0, 200.0])
    h2h = HeadToHead(
        names=("MPC", "LQR-fc"), theta0=grid, force_limits=forces, theta0_force=0.785,
        nominal_force_limit=500.0,
        success_theta={"MPC": np.array([True, True, False]),
                       "LQR-fc": np.array([True, False, False])},
        cost_theta={"MPC": np.array([10.0, 20.0, np.nan]),
                    "LQR-fc": np.array([10.1, np.nan, np.nan])},
        tail_theta={}, success_force={"MPC": np.array([False, True, True]),
                                      "LQR-fc": np.array([False, True, True])},
        cost_force={"MPC": np.array([np.nan, 30.0, 40.0]),
                    "LQR-fc": np.array([np.nan, 20.0, 40.2])},
        tail_force={}, controller_dt=0.01, t_final=10.0)
    theta, force = head_to_head_text(h2h)
    assert theta == ("MPC wins at 0.4 rad, ties (both succeed, costs within 2 %) at 0.2 rad, "
                     "MPC and LQR-fc both fail at 0.6 rad")
    assert force == ("MPC loses at 100 N, ties (both succeed, costs within 2 %) at 200 N, "
                     "MPC and LQR-fc both fail at 60 N")
    assert "none" not in theta + force


def test_the_limitations_say_which_compute_delays_are_fixed_and_which_are_measured():
    """A fixed delay is the same on any computer, a measured one is this computer's; the
    sentence names each scenario with its kind (none: no sentence)."""
    from reports.pages.comparison import compute_delay_limitation

    fixed = Scenario(name="compute delay", t_final=2.0, compute_delay=0.005)
    measured = Scenario(name="real time", t_final=2.0, compute_delay="measured")
    assert compute_delay_limitation([SC["paper"]]) == ""
    assert compute_delay_limitation([SC["paper"], fixed]) == (
        "A fixed compute delay (compute delay: 5 ms) holds each command that long on any "
        "computer, whatever the solve takes.")
    both = compute_delay_limitation([fixed, measured])
    assert both.endswith("in real time each command waits for the call's measured solve "
                         "time, so those verdicts are this computer's.")
