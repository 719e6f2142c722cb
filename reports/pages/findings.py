"""The findings page of the comparison report: sentences generated from the numbers.

Every sentence is computed from a :class:`analysis.experiments.compare.Comparison`: who stays on the
track, by how much the best PID improves the paper's objective, who fails which scenario and
why, the cheapest success per scenario by the common cost, the MPC's solve times.
"""
from __future__ import annotations

import math

from analysis.experiments import lineup
from analysis.evaluation.metrics import describe_cost
from analysis.evaluation.verdict import BALANCE_TOLERANCE, DEFAULT_TRACK, describe

from reports.pages.summary import _kind, _swingup_mpc

__all__ = ["findings"]


def findings(cmp, plant, factories) -> list:
    """Sentences generated from the comparison's numbers (the findings page).

    Every controller is scored on the same counted scenarios (:meth:`Comparison.score`): a
    run that repeats another controller's (``Row.same_as``) is named and counts for each, a
    scenario whose every run repeats another scenario's is counted once, and N/A runs count
    as neither. Each scenario's best run is chosen by its one criterion
    (:func:`analysis.experiments.compare.winner_criterion`: the common cost; a swing-up's time to
    balance), runs within :data:`analysis.experiments.compare.TIE_BAND` of it tied.

    Parameters
    ----------
    cmp : analysis.experiments.compare.Comparison
    plant : CartPole
        The plant of the paper's objective.
    factories : mapping
        The controllers that ran (names of :mod:`analysis.experiments.lineup`; "PID-best" adds the
        tuned PID's gains).
    """
    from analysis.tuning.objective import PAPER_RMSE_GAINS, evaluate_objective

    from analysis.experiments.compare import N_SEEDS, TIE_BAND

    out = []
    counted = cmp.counted()
    same = [r for r in cmp.rows if r.same_as]
    na = [r for r in cmp.rows if not r.applicable]
    repeats = cmp.repeated_scenarios()
    out.append(f"{len(cmp.rows)} runs ({len(cmp.scenarios)} scenarios x "
               f"{len(cmp.controllers)} controllers, some run on their own task only); "
               f"{len(same)} repeat another controller's run and count for each; "
               f"{len(na)} cannot be made (N/A); {sum(r.success for r in counted)} of the "
               f"{len(counted)} judged runs of the {len(cmp.counted_scenarios())} counted "
               f"scenarios succeed by the definition ({describe()}; the track is "
               f"+-{DEFAULT_TRACK:g} m unless the scenario sets its own; only scenario paper "
               "keeps the paper's rod-only criterion). A scenario with noise runs "
               f"{N_SEEDS} seeds per controller.")
    if repeats:
        out.append("Scenarios counted once (every run and verdict repeats an earlier "
                   "scenario's): " + "; ".join(f"{b} repeats {a}" for b, a in repeats.items())
                   + ".")
    if same:
        pairs = {}
        for r in same:
            pairs.setdefault((r.controller, r.same_as), []).append(r.scenario)
        why = {("MPC-track", "MPC"): "its track constraint never binds there",
               ("SwingUp", "LQR-fc"): "it never has to swing there",
               ("LQR-fc", "LQR"): "those plants have no dry friction"}
        out.append("Identical runs (each counts for its own controller): " + "; ".join(
            f"{a} repeats {b} in {len(v)} scenario(s)"
            + (f" ({why[(a, b)]})" if (a, b) in why else "") for (a, b), v in pairs.items())
            + ".")
    for r in cmp.rows:
        if r.success and "criterion only" in r.reason:
            out.append(f"{r.controller} in scenario {r.scenario}: {r.reason}.")
    for sc in cmp.scenarios:
        if not math.isfinite(sc.track):
            continue
        rows = [r for r in cmp.counted(scenario=sc.name) if not math.isnan(r.max_abs_x)]
        good = [r for r in rows if r.success]
        on = [r for r in rows if not r.success and r.max_abs_x <= sc.track]
        off = [r for r in rows if r.max_abs_x > sc.track]
        parts = [f"Scenario {sc.name} (track |x| <= {sc.track:g} m):"]
        parts.append("Balanced on the track: " + (", ".join(
            f"{r.controller} (max |x| {r.max_abs_x:.2f} m)" for r in good) or "none") + ".")
        if on:
            parts.append("On the track but failing otherwise: " + ", ".join(
                f"{r.controller} ({_kind(r.reason)})" for r in on) + ".")
        if off:
            parts.append("Leaving the track: " + ", ".join(
                f"{r.controller} (max |x| {r.max_abs_x:.3g} m)" for r in off) + ".")
        out.append(" ".join(parts))
    if "PID-best" in factories:
        best = lineup.pid_gain_sets(["PID-best"], plant)["PID-best"]
        f_paper = float(evaluate_objective(plant, PAPER_RMSE_GAINS)[0])
        f_best = float(evaluate_objective(plant, best)[0])
        out.append(f"Our best PID (differential evolution, seed 0) has gains "
                   f"({best[0]:.2f}, {best[1]:.2f}, {best[2]:.2f}) and lowers the paper's "
                   f"objective (eq. 32) from {f_paper:.5f} (the paper's RMSE optimum) to "
                   f"{f_best:.5f}, by {100 * (f_paper - f_best) / f_paper:.1f} %.")
    for name in cmp.controllers:
        s = cmp.score(name)
        if not s.judged:
            out.append(f"{name} has no judged run in the counted scenarios ({s.text()}).")
            continue
        bad = [r for r in cmp.counted(controller=name) if not r.success]
        if not bad:
            out.append(f"{name} succeeds in all {s.judged} judged counted scenarios "
                       f"({s.text()}).")
        else:
            out.append(f"{name} succeeds in {s.text()} counted scenarios; fails in "
                       + "; ".join(f"{r.scenario} ({_kind(r.reason)})" for r in bad) + ".")
    for name in cmp.counted_scenarios():
        rows = cmp.counted(scenario=name)
        b = cmp.best(name)
        n_ok = sum(r.success for r in rows)
        if not b.winners:
            out.append(f"No controller succeeds in scenario {name}.")
            continue
        how = ("a swing-up, ranked by the time to balance, the cart judged"
               if b.criterion == "settling_time" else "ranked by the common cost")
        top = cmp.row(name, b.winners[0])
        detail = (f"{top.settling_time:.3g} s, max |x| {top.max_abs_x:.3g} m"
                  if b.criterion == "settling_time" else
                  f"J = {top.cost:.4g}; RMSE {top.rmse:.4f} rad")
        if b.tie:
            out.append(f"Scenario {name} ({how}): a tie within {100 * TIE_BAND:g} % of "
                       f"{', '.join(b.winners)} ({b.winners[0]}: {detail}); {n_ok} of "
                       f"{len(rows)} succeed.")
        else:
            nxt = (f", {100 * b.gap:.1f} % ahead of {b.runner_up}" if b.runner_up else "")
            out.append(f"Scenario {name} ({how}): best {b.winners[0]} ({detail}{nxt}); "
                       f"{n_ok} of {len(rows)} succeed.")
    out.append("Common cost: " + describe_cost() + ", on the wrapped angle, the same weights "
               "for every controller and scenario; RMSE and MAE are also on the wrapped "
               "angle, and the settling time is the time to balance on the success "
               f"tolerance ({BALANCE_TOLERANCE:g} rad).")
    out += _swingup_mpc(cmp)
    mpc = [r for r in cmp.rows if not math.isnan(r.solve_time_median)]
    if mpc:
        worst = max(mpc, key=lambda r: r.solve_time_max)
        med = sorted(r.solve_time_median for r in mpc)[len(mpc) // 2]
        out.append(f"MPC solve times: median of the per-run medians {1e3 * med:.3g} ms; the "
                   f"slowest solve took {1e3 * worst.solve_time_max:.3g} ms "
                   f"({worst.controller} in {worst.scenario}).")
    return out
