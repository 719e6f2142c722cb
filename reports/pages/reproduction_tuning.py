"""The paper's two optimisations (figures 5 and 7), rerun live, and a global search.

:func:`run` tunes the paper's PID with the paper's settings (eq. 32: RMSE of theta plus
``1e-4 (|Kp| + |Ki| + |Kd|)``, BFGS with scipy's default finite differences from
``(-300, 0, -100)``) and with the MAE variant, plots each tuned response beside the response
of the paper's published gains (rod angle, cart position and force), and returns the rows of a
"paper vs ours" table. A third row is a differential-evolution search of the stabilising box,
which finds a lower eq. 32 than the paper's local optimum.

Both of the paper's optima are where BFGS stops with "precision loss", and both sit at the
edge of a cliff of the objective. After a few seconds the integral holds the command at the
edge of the friction dead zone, ``u -> -mu (M+m) g``, where the net force on the cart is
nearly zero: the loop is then effectively open and the pendulum open-loop unstable
(``sqrt((M+m) g / (M l))`` = 4.4 /s for the paper's plant), so the late part of every rollout
grows out of rounding-level differences. Slightly smaller gains fall over before t = 15 s.
Where BFGS stops therefore depends on the floating-point details of the simulation (the
arrangement of the equations of motion, the summation order of the mean). This toolkit
evaluates eqs. 28-31 in the paper's operation order and the mean in numpy's order, and lands
on the published RMSE gains to their two decimals; the flatter MAE optimum ends further away.
The table shows by how much (docs/results.md has both runs' gains).

The optimisations' numbers are kept in the result cache (:func:`optimisations`,
:mod:`analysis.common.result_cache`): the report reads them there when its inputs and code are
unchanged; ``cartpole reproduce`` reruns them live.
"""
from __future__ import annotations

import math
from pathlib import Path

from analysis.tuning.objective import (PAPER_MAE_GAINS, PAPER_RMSE_GAINS, PAPER_S0,
                                       evaluate_objective, response)
from analysis.tuning.tune import tune_pid
from plant import PAPER, CartPole

from reports.figures.plots import response_figure, save_figure

#: What the paper reports: optimised gains and wall time on a 2017 MacBook Pro.
PAPER_RUNS = {
    "rmse": {"figure": "fig5", "gains": PAPER_RMSE_GAINS, "time": 167.023},
    "mae": {"figure": "fig7", "gains": PAPER_MAE_GAINS, "time": 236.14},
}


def _fmt_gains(g) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in g) + ")"


def _optimisations(plant, progress: bool = False) -> dict:
    """The numbers of :func:`run`'s three optimisations (JSON-ready): per case its gains,
    objective, wall time, evaluations and message, and the paper gains' objective."""
    # load the compiled kernels before timing (the paper's times exclude start-up too)
    evaluate_objective(plant, PAPER_RMSE_GAINS, t_final=0.01)
    out = {}
    for kind in ("rmse", "mae"):
        res = tune_pid(plant, objective=kind)
        out[kind] = {"gains": [float(g) for g in res.gains], "fun": float(res.fun),
                     "elapsed": float(res.elapsed), "nfev": int(res.nfev),
                     "message": str(res.message),
                     "paper_f": float(evaluate_objective(plant, PAPER_RUNS[kind]["gains"],
                                                         objective=kind)[0])}
    glob = tune_pid(plant, method="differential_evolution", seed=0, progress=progress,
                    theta_limit=math.pi / 2)
    out["global"] = {"gains": [float(g) for g in glob.gains], "fun": float(glob.fun),
                     "elapsed": float(glob.elapsed), "nfev": int(glob.nfev),
                     "message": str(glob.message),
                     "paper_f": float(evaluate_objective(plant, PAPER_RMSE_GAINS)[0])}
    return out


def _decode(value) -> dict:
    """A cached :func:`_optimisations` result, checked (a malformed one raises)."""
    out = {}
    for case in ("rmse", "mae", "global"):
        v = value[case]
        gains = [float(g) for g in v["gains"]]
        if len(gains) != 3:
            raise ValueError("three gains expected")
        out[case] = {"gains": gains, "fun": float(v["fun"]), "elapsed": float(v["elapsed"]),
                     "nfev": int(v["nfev"]), "message": str(v["message"]),
                     "paper_f": float(v["paper_f"])}
    return out


def optimisations(plant=None, progress: bool = False):
    """``(numbers, hit)``: the paper's two optimisations and the global search on ``plant``
    (default the paper's), from the result cache (:mod:`analysis.common.result_cache`) when they
    were run before with the same inputs and code, else run now (seconds) and stored.

    Parameters
    ----------
    plant : CartPole or None
    progress : bool
        Show a progress bar for the global search when it runs.

    Returns
    -------
    numbers : dict
        ``"rmse"``, ``"mae"``, ``"global"`` -> ``gains``, ``fun``, ``elapsed`` (the wall time
        of the run that computed them), ``nfev``, ``message``, ``paper_f``.
    hit : analysis.common.result_cache.CacheHit or None
        Where they came from (``None``: computed in this call).
    """
    from analysis.common import result_cache

    plant = CartPole(PAPER) if plant is None else plant
    inputs = (plant.params, PAPER_RUNS, PAPER_S0, "BFGS rmse, mae; differential_evolution "
              "seed 0, theta_limit pi/2")
    return result_cache.cached("paper-tuning", inputs, lambda: _optimisations(plant, progress),
                               decode=_decode)


def run(out_dir, *, progress: bool = True, collect: list | None = None,
        source: list | None = None, runs: list | None = None) -> list[dict]:
    """Rerun the paper's RMSE and MAE optimisations and a global search; write the figures.

    The optimisations' numbers come from the result cache when they were computed before
    with the same inputs and code (:func:`optimisations`; their wall times are then those of
    that run).

    Parameters
    ----------
    out_dir : str or Path or None
        Folder for ``fig5_tuned.png`` and ``fig7_tuned.png`` (written atomically); ``None``
        writes nothing (the figures still go to ``collect``, with ``None`` paths).
    progress : bool
        Show a progress bar for the global search (when it runs).
    collect : list, optional
        If given, ``(path, figure)`` of every figure written is appended to it (for a PDF).
    source : list, optional
        If given, the :class:`analysis.common.result_cache.CacheHit` the numbers came from (or
        ``None`` when they were computed here) is appended to it.
    runs : list, optional
        If given, ``(title, trajectories, labels)`` of every figure is appended to it (for
        :func:`reports.pages.reproduction.run_grid_pages`).

    Returns
    -------
    list of dict
        One row per optimisation, all with the same keys: the case, the paper's and our
        gains, the eq. 32 / MAE objective of each (both evaluated on this toolkit's plant),
        the largest gain difference (absolute and in % of the paper's gain), the paper's and
        our wall time (side by side, not as a ratio: the paper's ran on other hardware), and
        our objective evaluations (``nfev``, counted as scipy counts them).
    """
    out = None if out_dir is None else Path(out_dir)
    plant = CartPole(PAPER)
    numbers, hit = optimisations(plant, progress)
    if source is not None:
        source.append(hit)
    rows = []
    for kind in ("rmse", "mae"):
        ref = PAPER_RUNS[kind]
        res = numbers[kind]
        gains = tuple(res["gains"])
        paper_f = res["paper_f"]
        diffs = [abs(a - b) for a, b in zip(gains, ref["gains"])]
        rel = [100.0 * d / abs(b) for d, b in zip(diffs, ref["gains"])]
        rows.append({
            "case": f"{ref['figure']} {kind.upper()} ("
                    f"{'BFGS + Nelder-Mead' if 'refined' in res['message'] else 'BFGS'})",
            "paper gains": _fmt_gains(ref["gains"]),
            "our gains": _fmt_gains(gains),
            "paper f": round(paper_f, 6),
            "our f": round(res["fun"], 6),
            "max |dK|": round(max(diffs), 4),
            "max |dK| %": round(max(rel), 2),
            "paper time (s)": ref["time"],
            "our time (s)": round(res["elapsed"], 3),
            "nfev": res["nfev"],
        })
        trajs = [response(plant, ref["gains"], PAPER_S0), response(plant, gains, PAPER_S0)]
        labels = [f"paper {_fmt_gains(ref['gains'])}", f"ours {_fmt_gains(gains)}"]
        head = (f"{ref['figure']}: {kind.upper()}-optimised PID, theta0 = pi/4 "
                f"(objective {paper_f:.5f} paper, {res['fun']:.5f} ours)")
        fig = response_figure(trajs, labels=labels, title=head)
        if runs is not None:
            runs.append((head, trajs, labels))
        path = None if out is None else save_figure(fig, out / f"{ref['figure']}_tuned.png")
        if collect is not None:
            collect.append((path, fig))
    glob = numbers["global"]
    gains = tuple(glob["gains"])
    rows.append({
        "case": "eq. 32, differential evolution",
        "paper gains": _fmt_gains(PAPER_RMSE_GAINS),
        "our gains": _fmt_gains(gains),
        "paper f": round(glob["paper_f"], 6),
        "our f": round(glob["fun"], 6),
        "max |dK|": round(max(abs(a - b) for a, b in zip(gains, PAPER_RMSE_GAINS)), 4),
        "max |dK| %": round(max(100 * abs(a - b) / abs(b)
                                for a, b in zip(gains, PAPER_RMSE_GAINS)), 2),
        "paper time (s)": None,         # the paper ran no global search: nothing to compare
        "our time (s)": round(glob["elapsed"], 3),
        "nfev": glob["nfev"],
    })
    return rows
