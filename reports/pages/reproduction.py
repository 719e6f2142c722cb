"""``cartpole reproduce``: the paper's results, regenerated.

Runs the paper's gain sets on the paper's plant with the paper's update scheme (figures 2-7),
prints a metrics table, and writes one PNG per figure (rod angle, cart position and force
against time) plus a PDF with the table and every figure. With the tuning module present it
also reruns the paper's two optimisations live (figures 5 and 7), unless ``--skip-tuning``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from analysis import compute_metrics, simulate
from controllers import PID
from controllers.pid import PAPER_GAIN_SETS
from plant import PAPER, CartPole
from plant.validation import check_bool

from reports.figures.plots import response_figure, save_figure
from reports.document.layout import table_pages
from reports.document.writer import write_pdf


@dataclass(frozen=True)
class PaperCase:
    """One of the paper's figures: gains, initial angle and what the paper reports."""

    figure: str
    name: str
    gains: tuple[float, float, float]
    theta0: float
    paper_says: str


#: The paper's gain sets as published (figures 2-7).
PAPER_CASES = (
    PaperCase("fig2", "P", PAPER_GAIN_SETS["P"], math.pi / 4,
              "rod angle oscillates around the target angle of 0"),
    PaperCase("fig3", "PD", PAPER_GAIN_SETS["PD"], math.pi / 4,
              "minimal oscillation but there is steady-state error"),
    PaperCase("fig4", "PID", PAPER_GAIN_SETS["PID"], math.pi / 4,
              "minimal oscillation with no steady-state error"),
    PaperCase("fig5", "PID RMSE-optimised", PAPER_GAIN_SETS["RMSE"], math.pi / 4,
              "the error quickly decreases to zero and stays at 0"),
    PaperCase("fig6", "PID RMSE-optimised, theta0 = pi/6", PAPER_GAIN_SETS["RMSE"],
              math.pi / 6, "also stabilises from a different starting angle"),
    PaperCase("fig7", "PID MAE-optimised", PAPER_GAIN_SETS["MAE"], math.pi / 4,
              "error approaches zero quicker, stays slightly above zero"),
)

HEADER = ("figure", "controller", "Kp", "Ki", "Kd", "theta0", "RMSE", "MAE", "eq.32",
          "final x (m)", "final x_dot (m/s)", "peak |u| (N)", "settle (s)")


def run_case(case: PaperCase, t_final: float = 15.0):
    """Simulate one case on the PAPER plant with the paper's integrator and PID."""
    pid = PID(*case.gains, dt=1e-3)
    traj = simulate(CartPole(PAPER), pid, [0.0, 0.0, case.theta0, 0.0], t_final, dt=1e-3,
                    integrator="paper")
    return traj, compute_metrics(traj)


def _row(case: PaperCase, m) -> tuple:
    obj = m.rmse + 1e-4 * sum(abs(g) for g in case.gains)
    return (case.figure, case.name, f"{case.gains[0]:g}", f"{case.gains[1]:g}",
            f"{case.gains[2]:g}", f"{case.theta0:.4f}", f"{m.rmse:.5f}", f"{m.mae:.5f}",
            f"{obj:.5f}", f"{m.final_cart_position:.2f}", f"{m.final_cart_speed:.3f}",
            f"{m.peak_force:.1f}", f"{m.settling_time:.2f}")


def paper_cases(t_final: float = 15.0, progress: bool = True,
                runs: list | None = None) -> tuple[list, list]:
    """Run the paper's figures 2-7: ``(rows, figures)``, the metrics table rows (see
    :data:`HEADER`) and one response figure per case (nothing written).

    Parameters
    ----------
    t_final : float
        Simulated time (s).
    progress : bool
        A progress bar over the cases.
    runs : list, optional
        If given, ``(title, [trajectory], [label])`` of every case is appended to it (for
        :func:`run_grid_pages`).
    """
    rows, figs = [], []
    for case in tqdm(PAPER_CASES, desc="paper cases", disable=not progress, leave=False):
        traj, m = run_case(case, t_final)
        rows.append(_row(case, m))
        title = (f"{case.figure}: {case.name}, (Kp, Ki, Kd) = {case.gains}, "
                 f"theta0 = {case.theta0:.4f} rad\npaper: {case.paper_says}")
        figs.append(response_figure(traj, title=title))
        if runs is not None:
            runs.append((title, [traj], [case.name]))
    return rows, figs


def run_grid_pages(runs, title: str, per_page: int = 3) -> list:
    """Runs as small multiples on the report's pages: a row per run (its title above it),
    columns theta, x and u, ``per_page`` rows a page.

    Parameters
    ----------
    runs : sequence of (str, sequence of Trajectory, sequence of str)
        Each row's title, trajectories and their labels.
    title : str
        The pages' title.
    per_page : int
        Rows per page (1 to 6).

    Returns
    -------
    list of Figure
    """
    from reports.figures.plots import envelope
    from reports.document.layout import MARGIN, PAGE_SIZE, page_figure

    if isinstance(per_page, bool) or not isinstance(per_page, int) or not 1 <= per_page <= 6:
        raise ValueError(f"per_page must be an integer in [1, 6], got {per_page!r}")
    runs = list(runs)
    W, H = PAGE_SIZE
    pages = []
    for start in range(0, len(runs), per_page):
        chunk = runs[start:start + per_page]
        fig = page_figure(title + (" (continued)" if start else ""))
        top, bottom = H - MARGIN - 0.55, MARGIN + 0.35
        row_h = (top - bottom) / per_page
        col_w = (W - 2 * MARGIN - 0.45 - 2 * 0.55) / 3
        for r, (head, trajs, labels) in enumerate(chunk):
            y0 = top - (r + 1) * row_h
            fig.text(MARGIN / W, (y0 + row_h - 0.14) / H, head, fontsize=7.5, va="top")
            for c, (col, name) in enumerate(((2, "theta (rad)"), (0, "x (m)"),
                                             (None, "u (N)"))):
                ax = fig.add_axes(((MARGIN + 0.45 + c * (col_w + 0.55)) / W,
                                   (y0 + 0.35) / H, col_w / W, (row_h - 0.98) / H))
                for k, (tr, lab) in enumerate(zip(trajs, labels)):
                    t, y = (tr.t[:-1], tr.u) if col is None else (tr.t, tr.s[:, col])
                    ax.plot(*envelope(t, y), lw=0.9, color=f"C{k}",
                            label=lab if c == 0 else None)
                ax.set_ylabel(name, fontsize=7)
                ax.set_xlabel("time (s)", fontsize=7)
                ax.tick_params(labelsize=6.5)
                ax.grid(True, alpha=0.3)
                if c == 0 and len(trajs) > 1:
                    ax.legend(fontsize=6.5, loc="upper right")
        pages.append(fig)
    return pages


#: Title of the reproduction's metrics table.
CASES_TITLE = "Paper's gain sets on the paper's plant (dt = 1 ms, paper integrator)"
#: Title of the paper-vs-ours table of the optimised gains.
TUNING_TITLE = ("Optimised gains: paper vs this toolkit (paper times as published, on "
                "other hardware)")


def tuning_table(tuning_rows) -> tuple:
    """``(header, rows)`` of the paper-vs-ours gains table from
    :func:`reports.pages.reproduction_tuning.run`'s rows (a cell with nothing to compare is "-")."""
    header = tuple(tuning_rows[0].keys())
    return header, [tuple("-" if v is None else str(v) for v in r.values())
                    for r in tuning_rows]


def reproduce(out_dir="reports", *, t_final: float = 15.0, pdf: bool = True,
              tuning: bool = True, progress: bool = True) -> dict:
    """Regenerate the paper's figures and metrics into ``out_dir``.

    Returns a dictionary with the table ``rows`` (and ``tuning_rows`` when the optimisations
    ran) and the ``files`` written.
    """
    pdf, tuning, progress = (check_bool(n, v) for n, v in
                             (("pdf", pdf), ("tuning", tuning), ("progress", progress)))
    out = Path(out_dir)
    rows, figs = paper_cases(t_final, progress)
    files = [save_figure(fig, out / f"{case.figure}.png")
             for case, fig in zip(PAPER_CASES, figs)]
    result = {"rows": rows, "files": files}
    tables = [(CASES_TITLE, HEADER, rows)]
    if tuning:
        try:
            from reports.pages import reproduction_tuning as reproduce_tuning
        except ImportError:
            reproduce_tuning = None
        if reproduce_tuning is not None:
            from analysis.common.result_cache import bypassed

            tuned = []
            with bypassed():        # live, as the command promises (the report reads the cache)
                tuning_rows = reproduce_tuning.run(out, progress=progress, collect=tuned)
            files += [path for path, _ in tuned]
            figs += [fig for _, fig in tuned]
            result["tuning_rows"] = tuning_rows
            if tuning_rows:
                tables.append((TUNING_TITLE, *tuning_table(tuning_rows)))
    if pdf:
        pages = [page for title, header, body in tables
                 for page in table_pages(body, header, title=title)]
        files.append(write_pdf(out / "reproduction.pdf", pages + figs,
                               {"Title": "reproduction of the paper"}))
    result["tables"] = tables
    return result
