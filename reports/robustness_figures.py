"""Figures and report pages of the robustness study, as pure functions (results in,
``Figure`` out).

Success-rate bars with their Wilson intervals, box plots of the metrics over the sampled
plants, and regions of attraction side by side on one scale. :func:`robustness_pages` returns
the pages (each with a findings sentence written from the numbers) for a PDF report.
"""
from __future__ import annotations

import math
import textwrap
from typing import Mapping, Sequence

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from analysis.robustness import ROA, MonteCarlo
from analysis.verdict import describe

__all__ = ["success_rate_figure", "metric_boxplot_figure", "roa_figure", "robustness_pages",
           "monte_carlo_rows", "constant_metrics", "MONTE_CARLO_HEADER"]

#: Box-plot panels: metric -> axis label.
BOX_METRICS = {"rmse": "RMSE of theta (rad)", "max_abs_x": "max |x| (m)",
               "peak_force": "peak |u| (N)",
               "settling_time": "settling time (s), |theta| < 0.01 rad",
               "control_energy": "control energy (N^2 s)"}
#: The panels of the report's box-plot page (those whose values all agree are left out).
REPORT_METRICS = ("rmse", "max_abs_x", "peak_force", "control_energy", "settling_time")

#: Columns of :func:`monte_carlo_rows`.
MONTE_CARLO_HEADER = ("controller", "success", "95 % interval", "median RMSE (rad)",
                      "median max |x| (m)", "samples")


def _check_mc(mc) -> MonteCarlo:
    if not isinstance(mc, MonteCarlo):
        raise TypeError(f"mc must be a MonteCarlo result, got {type(mc).__name__}")
    return mc


def _check_roas(roas) -> list[ROA]:
    if isinstance(roas, ROA):
        return [roas]
    out = list(roas.values()) if isinstance(roas, Mapping) else list(roas)
    if not out or not all(isinstance(r, ROA) for r in out):
        raise TypeError("roas must be an ROA, or a non-empty sequence or mapping of them")
    return out


def _pct(v: float) -> str:
    return "n/a" if math.isnan(v) else f"{100 * v:.1f} %"


def _num(v: float) -> str:
    return f"{v:.4g}" if math.isfinite(v) else str(v)


def monte_carlo_rows(mc: MonteCarlo) -> list[tuple[str, ...]]:
    """One row of strings per controller (columns :data:`MONTE_CARLO_HEADER`).

    Parameters
    ----------
    mc : MonteCarlo
    """
    rows = []
    for name, r in _check_mc(mc).results.items():
        lo, hi = r.interval
        rows.append((name, _pct(r.rate), f"[{_pct(lo)}, {_pct(hi)}]", _num(r.median("rmse")),
                     _num(r.median("max_abs_x")), f"{r.n}/{mc.n}"))
    return rows


def _caption(mc: MonteCarlo) -> str:
    return (f"{mc.n} plants, {mc.distribution} spread {100 * mc.spread:g} % on M, m, l, mu, b "
            f"(seed {mc.seed})\nsuccess = {describe(track=mc.settings.track)}")


def _findings(fig: Figure, text: str) -> None:
    """Put the findings sentence under the axes (room kept free of the constrained layout)."""
    w, h = fig.get_size_inches()
    lines = textwrap.wrap(text, width=max(40, int(w * 72 / (0.52 * 8))))
    share = min(0.45, (0.22 + len(lines) * 8 * 1.35 / 72) / h)     # clear of the page number
    fig.get_layout_engine().set(rect=(0.0, share, 1.0, 1.0 - share))
    fig.text(0.01, share - 0.02 / h, "\n".join(lines), ha="left", va="top", fontsize=8)


def success_rate_figure(mc: MonteCarlo, title: str = "") -> Figure:
    """Success rate per controller with its Wilson 95 % interval.

    Parameters
    ----------
    mc : MonteCarlo
    title : str
        Figure title (default: the run's description).
    """
    mc = _check_mc(mc)
    names = list(mc.results)
    rates = np.array([mc.results[k].rate for k in names]) * 100
    iv = np.array([mc.results[k].interval for k in names]) * 100
    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.subplots()
    pos = np.arange(len(names))
    ax.bar(pos, rates, color="tab:blue", alpha=0.75)
    ax.errorbar(pos, rates, yerr=[np.maximum(rates - iv[:, 0], 0.0),
                                    np.maximum(iv[:, 1] - rates, 0.0)], fmt="none",
                ecolor="k", capsize=5, lw=1.2)
    for p, r, top in zip(pos, rates, iv[:, 1]):
        ax.text(p + 0.08, min(top + 1.5, 104), f"{r:.1f} %", ha="left", va="bottom",
                fontsize=8)
    ax.set_xticks(pos, names, rotation=15, ha="right")
    ax.set_ylim(0, 110)
    ax.set_ylabel("success rate (%), Wilson 95 % interval")
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title(title or _caption(mc), fontsize=9)
    return fig


def constant_metrics(mc: MonteCarlo, metrics: Sequence[str] = REPORT_METRICS) -> dict:
    """The metrics whose finite values are the same in every sampled run of every
    controller (to 1e-9 relative), with that value: a box plot of them is one flat line.

    Parameters
    ----------
    mc : MonteCarlo
    metrics : sequence of str
        Keys of :data:`BOX_METRICS`.
    """
    mc = _check_mc(mc)
    out = {}
    for m in metrics:
        vals = np.concatenate([np.asarray(r.metrics[m], dtype=float)
                               for r in mc.results.values()])
        vals = vals[np.isfinite(vals)]
        if vals.size and np.ptp(vals) <= 1e-9 * max(1.0, float(np.max(np.abs(vals)))):
            out[m] = float(vals[0])
    return out


def metric_boxplot_figure(mc: MonteCarlo, metrics: Sequence[str] = tuple(BOX_METRICS)[:4],
                          title: str = "") -> Figure:
    """Box plots of metrics over the sampled plants, one panel per metric (finite values
    only: a rollout that stopped has none).

    Parameters
    ----------
    mc : MonteCarlo
    metrics : sequence of str
        Keys of :data:`BOX_METRICS`.
    title : str
        Figure title.
    """
    mc = _check_mc(mc)
    for m in metrics:
        if m not in BOX_METRICS:
            raise ValueError(f"metrics: {m!r} is not one of {', '.join(BOX_METRICS)}")
    names = list(mc.results)
    fig = Figure(figsize=(4.0 * len(metrics), 4.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    for ax, m in zip(axes, metrics):
        data = []
        for k in names:
            v = mc.results[k].metrics[m]
            data.append(v[np.isfinite(v)])
        ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=30, ha="right",
                      fontsize=7)
        ax.set_ylabel(BOX_METRICS[m])
        if all(d.size and np.all(d > 0) for d in data) and \
                max(d.max() for d in data) > 30 * min(d.min() for d in data):
            ax.set_yscale("log")
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title or _caption(mc), fontsize=9)
    return fig


def roa_figure(roas, title: str = "") -> Figure:
    """Regions of attraction side by side, on one scale (the union of the grids' extents).

    Parameters
    ----------
    roas : ROA, sequence of ROA or mapping name -> ROA
    title : str
        Figure title.
    """
    roas = _check_roas(roas)
    th_lo = min(r.theta0[0] for r in roas)
    th_hi = max(r.theta0[-1] for r in roas)
    td_lo = min(r.theta_dot0[0] for r in roas)
    td_hi = max(r.theta_dot0[-1] for r in roas)
    fig = Figure(figsize=(3.6 * len(roas) + 0.5, 4.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(roas), sharex=True, sharey=True))
    cmap = ListedColormap(["0.85", "tab:green", "tab:red"])
    for ax, r in zip(axes, roas):
        img = np.where(r.finished, r.success.astype(float), 2.0)
        # rasterized: a 41 x 41 grid is 1681 vector cells per panel, slow to draw and print
        ax.pcolormesh(r.theta0, r.theta_dot0, img.T, cmap=cmap, vmin=0, vmax=2,
                      shading="nearest", rasterized=True)
        ax.set_xlim(th_lo, th_hi)
        ax.set_ylim(td_lo, td_hi)
        ax.set_title(f"{r.name}\narea {r.area:.3g} rad^2/s", fontsize=8)
        ax.set_xlabel("theta0 (rad)")
        ax.grid(True, alpha=0.2)
    axes[0].set_ylabel("theta_dot0 (rad/s)")
    fig.suptitle(title or f"region of attraction (green: success; {roas[0].t_final:g} s, "
                          f"|x| <= {roas[0].track:g} m)", fontsize=9)
    return fig


def _telltale(mc: MonteCarlo) -> str:
    """For each controller with failures and successes, the sampled parameter whose mean
    differs most between the two groups (as a sentence, or ``""``)."""
    from analysis.robustness import SAMPLED

    factors = mc.factors()
    parts = []
    for name, r in mc.results.items():
        ok, bad = r.success & r.finished, r.finished & ~r.success
        if ok.sum() < 2 or bad.sum() < 2:
            continue
        diff = factors[bad].mean(axis=0) - factors[ok].mean(axis=0)
        diff[~np.isfinite(diff)] = 0.0
        j = int(np.argmax(np.abs(diff[:5])))          # the plant parameters
        if abs(diff[j]) < 0.01:
            continue
        parts.append(f"{name}'s failures have {SAMPLED[j]} at "
                     f"{100 * (factors[bad, j].mean() - 1):+.1f} % of nominal on average "
                     f"(successes {100 * (factors[ok, j].mean() - 1):+.1f} %)")
    return (" " + "; ".join(parts) + ".") if parts else ""


def robustness_pages(mc: MonteCarlo | None = None, roas=None) -> list[Figure]:
    """Report pages: success rates, metric box plots and regions of attraction, each with a
    findings sentence computed from the results.

    Parameters
    ----------
    mc : MonteCarlo or None
    roas : ROA, sequence or mapping of ROA, or None
    """
    pages = []
    if mc is not None:
        mc = _check_mc(mc)
        res = sorted(mc.results.values(), key=lambda r: (-r.rate, r.median("rmse")))
        best = res[0]
        lo, hi = best.interval
        text = (f"Findings: {best.name} succeeds on {_pct(best.rate)} of the {best.n} sampled "
                f"plants (95 % interval {_pct(lo)} to {_pct(hi)})")
        if len(res) > 1:
            text += "; " + ", ".join(f"{r.name} on {_pct(r.rate)} ({_pct(r.interval[0])} to "
                                     f"{_pct(r.interval[1])})" for r in res[1:])
        causes = [(r.name, r.failure_reasons(mc.settings.track)) for r in res if r.failed]
        if causes:
            text += ". Failures by cause: " + "; ".join(
                f"{name} " + ", ".join(f"{k} {v}" for k, v in why.items() if v)
                for name, why in causes)
        text += "." + _telltale(mc)
        fig = success_rate_figure(mc)
        _findings(fig, text)
        pages.append(fig)
        flat = constant_metrics(mc)
        fig = metric_boxplot_figure(mc, [m for m in REPORT_METRICS if m not in flat])
        far = max(res, key=lambda r: r.median("max_abs_x"))
        fail_x = [r for r in res if r.n and np.mean(r.metrics["max_abs_x"][r.finished]
                                                   > mc.settings.track) > 0.5]
        text = (f"Findings: median RMSE from {min(r.median('rmse') for r in res):.3g} to "
                f"{max(r.median('rmse') for r in res):.3g} rad; {far.name} moves the cart "
                f"furthest (median max |x| {far.median('max_abs_x'):.3g} m).")
        if fail_x:
            text += (" Most samples of " + ", ".join(r.name for r in fail_x)
                     + f" leave the +/-{mc.settings.track:g} m track.")
        for m, v in flat.items():
            text += (f" Not drawn: {BOX_METRICS[m].split(' (')[0]} is {v:.4g} "
                     f"{BOX_METRICS[m].split('(')[-1].rstrip(')')} in every sampled run"
                     + (" (the actuator's force limit)." if m == "peak_force" and
                        math.isclose(v, mc.nominal.force_limit, rel_tol=1e-9) else "."))
        _findings(fig, text)
        pages.append(fig)
    if roas is not None:
        roas = _check_roas(roas)
        fig = roa_figure(roas)
        big = max(roas, key=lambda r: r.area)
        text = (f"Findings: the largest region is {big.name}'s, {big.area:.3g} rad^2/s ("
                f"{int(big.success.sum())} of {big.success.size} cells)")
        others = [r for r in roas if r is not big]
        if others:
            text += "; " + ", ".join(f"{r.name} {r.area:.3g} rad^2/s ({int(r.success.sum())} "
                                     f"of {r.success.size} cells)" for r in others)
        text += "."
        _findings(fig, text)
        pages.append(fig)
    if not pages:
        raise ValueError("robustness_pages needs mc or roas")
    return pages
