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

from analysis.robustness.attraction import ROA
from analysis.robustness.sampled import MonteCarlo
from analysis.evaluation.verdict import describe

__all__ = ["success_rate_figure", "metric_boxplot_figure", "roa_figure", "study_pages",
           "robustness_pages", "monte_carlo_rows", "constant_metrics", "MONTE_CARLO_HEADER",
           "robustness_rows", "ROBUSTNESS_HEADER", "response_rows", "RESPONSE_HEADER"]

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
        ax.set_title(f"{r.name}\n{r.area_label}", fontsize=8)
        ax.set_xlabel("theta0 (rad)")
        ax.grid(True, alpha=0.2)
    axes[0].set_ylabel("theta_dot0 (rad/s)")
    fig.suptitle(title or f"region of attraction (green: success; {roas[0].t_final:g} s, "
                          f"|x| <= {roas[0].track:g} m)", fontsize=9)
    return fig


def _telltale(mc: MonteCarlo) -> str:
    """For each controller with failures and successes, the sampled parameter whose mean
    differs most between the two groups (as a sentence, or ``""``)."""
    from plant.sampling import SAMPLED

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


def study_pages(mc: MonteCarlo | None = None, roas=None) -> list[Figure]:
    """Pages of one Monte Carlo and its regions of attraction (a user's controllers): success
    rates, metric box plots and regions of attraction, each with a findings sentence
    computed from the results.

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
        raise ValueError("study_pages needs mc or roas")
    return pages


# --------------------------------------------------------------------------------------------
# the report's robustness study (analysis.robustness.study): one main page, the rest appendix
# --------------------------------------------------------------------------------------------
#: Columns of :func:`robustness_rows`.
ROBUSTNESS_HEADER = ("controller", "path", "joint: success [95 % CI]", "n", "failures",
                     "median RMSE rad", "one at a time: success [95 % CI] (n)")
#: Columns of :func:`response_rows`.
RESPONSE_HEADER = ("controller", "step: rise s", "overshoot", "wrong way", "x in 2 % band s",
                   "end |x| m", "peak |theta| rad", "push: peak |theta| rad", "peak |x| m",
                   "recovery s", "end |x| m ")
#: Marker of each swept parameter on the main page.
_SWEEP_MARKERS = {"M": "s", "m": "o", "l": "^", "mu": "D", "b": "v"}


def _ci(r) -> str:
    lo, hi = r.interval
    return f"{100 * r.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]" if r.n else "n/a"


def _check_study(study):
    from analysis.robustness.study import RobustnessStudy

    if not isinstance(study, RobustnessStudy):
        raise TypeError(f"study must be a RobustnessStudy, got {type(study).__name__}")
    return study


def robustness_rows(study) -> list[tuple[str, ...]]:
    """One row of strings per controller of the study (columns :data:`ROBUSTNESS_HEADER`).

    Parameters
    ----------
    study : analysis.robustness.study.RobustnessStudy
    """
    study = _check_study(study)
    rows = []
    for name, r in study.joint.results.items():
        why = ", ".join(f"{k} {v}" for k, v in r.failure_reasons(study.joint.settings.track)
                        .items() if v) or "none"
        one = "; ".join(f"{p} {_ci(m.results[name])} ({m.results[name].n})"
                        for p, m in study.sweeps.items() if name in m.results) or \
            "joint run only (generic harness)"
        path = "fused kernel" if r.fused else "generic harness"
        if r.cached is not None:
            path += ", cached"
        rows.append((name, path, _ci(r), str(r.n), why, _num(r.median("rmse")), one))
    return rows


def _fmt(v, pct=False):
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if pct:
        return f"{100 * v:.0f} %"
    return f"{v:.3g}" if math.isfinite(v) else "never"


def response_rows(study) -> list[tuple[str, ...]]:
    """The standard responses, one row per controller (columns :data:`RESPONSE_HEADER`): a
    controller that cannot track ``x`` says so in place of the step's numbers.

    Parameters
    ----------
    study : analysis.robustness.study.RobustnessStudy
    """
    study = _check_study(study)
    rows = []
    for s, p in zip(study.steps, study.pushes):
        if s.tracks and s.completed:
            step = (_fmt(s.rise_time), _fmt(s.overshoot, True), _fmt(s.undershoot, True),
                    _fmt(s.x_band_time), _fmt(s.final_error), _fmt(s.peak_abs_theta))
        else:
            step = (s.reason,) + ("",) * 5
        push = ((_fmt(p.peak_abs_theta), _fmt(p.peak_abs_x), _fmt(p.recovery_time),
                 _fmt(p.final_abs_x)) if p.completed else ("diverged", "", "", ""))
        rows.append((s.name,) + step + push)
    return rows


def _roa_panel(ax, r, extent):
    from reports.figures.style import controller_style

    colour = controller_style(r.name)["color"]
    cmap = ListedColormap(["0.9", colour, "white"])
    img = np.where(r.finished, r.success.astype(float), 2.0)
    ax.pcolormesh(r.theta0, r.theta_dot0, img.T, cmap=cmap, vmin=0, vmax=2,
                  shading="nearest", rasterized=True)
    (t_lo, t_hi), (d_lo, d_hi) = extent
    ax.set_xlim(t_lo, t_hi)
    ax.set_ylim(d_lo, d_hi)
    k = r.theta0.size
    area = f">= {r.area:.3g}" if r.touches_edge else f"{r.area:.3g}"
    ax.set_title(f"{r.name} ({k} x {k})\narea {area} rad^2/s", fontsize=6.5)
    ax.tick_params(labelsize=6)
    ax.grid(True, alpha=0.2)


def _success_panel(ax, study):
    from reports.figures.style import controller_style

    names = list(study.joint.results)
    pos = np.arange(len(names))[::-1]
    for y, name in zip(pos, names):
        r = study.joint.results[name]
        st = controller_style(name)
        lo, hi = r.interval
        ax.barh(y, 100 * r.rate, height=0.55, color=st["color"], alpha=0.85)
        ax.errorbar(100 * r.rate, y, xerr=[[100 * (r.rate - lo)], [100 * (hi - r.rate)]],
                    fmt="none", ecolor="k", capsize=3, lw=1)
        ax.text(101, y, f"{100 * r.rate:.0f} % of {r.n}", va="center", fontsize=6.5)
        for j, (p, m) in enumerate(study.sweeps.items()):
            if name not in m.results:
                continue
            q = m.results[name]
            ax.plot(100 * q.rate, y + 0.3, _SWEEP_MARKERS.get(p, "x"), ms=4, mfc="white",
                    mec="k", mew=0.7, label=f"{p} alone" if y == pos[0] else None)
    ax.set_yticks(pos, names, fontsize=7)
    ax.set_xlim(0, 118)
    ax.set_xlabel("success rate (%): bar = joint spread, whisker = its Wilson 95 % interval; "
                  "markers = one parameter alone", fontsize=7)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(True, axis="x", alpha=0.3)
    if study.sweeps:
        ax.legend(fontsize=6.5, loc="lower center", bbox_to_anchor=(0.5, 1.0),
                  ncol=len(study.sweeps), frameon=False)


def robustness_pages(study) -> tuple[list[Figure], list[Figure]]:
    """The robustness study's pages: ``(main, appendix)``.

    ``main`` is one page: the success rate of every controller over the jointly sampled
    plants with its Wilson 95 % interval, the one-at-a-time sweeps beside it, and the
    regions of attraction in small multiples (one panel per controller, its colour, one
    scale), with the sample counts, the interval and the limits of a small sample stated.
    ``appendix`` holds the numbers: the success table (failures by cause, each sweep's
    interval) and the standard responses (cart step, push).

    Parameters
    ----------
    study : analysis.robustness.study.RobustnessStudy
    """
    from analysis.robustness.study import ROA_NEIGHBOURHOOD, STUDY, interval_note

    from reports.document.layout import MARGIN, PAGE_SIZE, page_figure, stacked_table_pages

    study = _check_study(study)
    mc = study.joint
    fused_n = sorted({mc.results[n].n for n in study.fused}) if study.fused else []
    gen = {n: mc.results[n].n for n in study.generic}
    swept = ", ".join(study.sweeps) or "none"
    sweep_n = "/".join(sorted({str(r.n) for m in study.sweeps.values()
                               for r in m.results.values()})) or "0"
    sub = (f"Every controller at {1 / study.rate:g} Hz, designed on the nominal plant, run on "
           f"plants with M, m, l, mu, b each scaled by a factor uniform on 1 +/- "
           f"{100 * mc.spread:g} % (seed {mc.seed}), {mc.settings.t_final:g} s from theta = "
           f"{mc.settings.s0[2]:.3g} rad. Success = {describe(track=mc.settings.track)}.")
    fig = page_figure("Robustness: success over sampled plants and regions of attraction", sub)
    W, H = PAGE_SIZE
    top = 1 - 1.7 / H
    n = len(mc.results)
    h_bar = min(3.2, 0.22 * n + 0.5) / H
    ax = fig.add_axes((MARGIN / W + 0.1, top - h_bar, 1 - 2 * MARGIN / W - 0.12, h_bar))
    _success_panel(ax, study)
    roas = list(study.roas)
    notes = [
        f"Samples: {'/'.join(map(str, fused_n)) or 'none'} plants for each controller with a "
        f"compiled law (fused kernel); "
        + ", ".join(f"{k} {v}" for k, v in gen.items())
        + " for those without (generic harness, 100-1000x the cost of a fused rollout; "
        + (interval_note(min(gen.values())) + "). " if gen else "none). "),
        f"One at a time ({swept}; the others nominal): {sweep_n} plants each, for the "
        "controllers with a compiled law." + (
            f" Not swept: {', '.join(study.not_swept)} (0 on the nominal plant: a relative "
            f"spread leaves it 0)." if study.not_swept else ""),
        "An area marked >= reaches its grid's edge: the region goes on past the map, and the "
        "area is a lower bound. Generic-path maps are coarser (fewer cells), so their areas "
        "are rougher.",
    ]
    weak = []
    for name in study.fused:
        alone = {p: m.results[name] for p, m in study.sweeps.items() if name in m.results}
        if not alone:
            continue
        p, r = min(alone.items(), key=lambda kv: kv[1].rate)
        if r.n and r.rate < 1.0 and mc.results[name].rate >= 0.5:
            weak.append(f"{name}: {p} ({100 * r.rate:.0f} % of {r.n} alone, "
                        f"{100 * mc.results[name].rate:.0f} % joint)")
    if weak:
        notes.insert(0, "Findings: the parameter each controller is most sensitive to, "
                        "alone: " + "; ".join(weak) + ".")
    hits = [r.name for r in mc.results.values() if r.cached is not None] + \
        [f"{r.name} map" for r in roas if r.cached is not None]
    if hits:
        notes.append("Read from the result cache (computed by an earlier run of the same "
                     "code): " + ", ".join(hits) + ".")
    wrapped = [textwrap.wrap(line, 120) for line in notes]
    height = sum(0.16 * len(w) + 0.06 for w in wrapped)
    y = MARGIN + height + 0.05
    for w in wrapped:
        fig.text(MARGIN / W, y / H, "\n".join(w), fontsize=7, va="top")
        y -= 0.16 * len(w) + 0.06
    roas = list(study.roas)
    cols = 5 if len(roas) > 6 else 3
    rows_ = math.ceil(len(roas) / cols)
    extent = STUDY["roa_extent"]
    grid_top = top - h_bar - 0.85 / H
    notes_top = MARGIN + height + 0.4           # in, from the bottom edge
    row_h = (grid_top * H - notes_top) / max(rows_, 1)
    ax_h = max(0.6, row_h - 0.62)
    cell_w = (1 - 2 * MARGIN / W - 0.1) / cols
    for i, r in enumerate(roas):
        c, k = i % cols, i // cols
        bottom = grid_top * H - (k + 1) * row_h + 0.42
        a = fig.add_axes((MARGIN / W + 0.07 + c * cell_w, bottom / H, cell_w * 0.74,
                          ax_h / H))
        _roa_panel(a, r, extent)
        if i + cols >= len(roas):
            a.set_xlabel("theta0 (rad)", fontsize=6.5, labelpad=1)
        if c == 0:
            a.set_ylabel("theta_dot0 (rad/s)", fontsize=6.5)
    fig.text(MARGIN / W, grid_top + 0.12 / H,
             f"Regions of attraction: coloured cells converge to |theta| < "
             f"{ROA_NEIGHBOURHOOD:g} rad over the last second of {roas[0].t_final:g} s "
             f"(cart within +-{roas[0].track:g} m); grey cells do not.", fontsize=7.5)
    appendix = stacked_table_pages("Robustness in numbers", [
        ("Success by controller, joint and one at a time. 95 % intervals: Wilson score; "
         "failures by cause over the joint run (a sample may fail several ways).",
         ROBUSTNESS_HEADER, robustness_rows(study)),
        ("Standard responses, a 0.5 m cart step and a 20 N s push. Step: the rod upright at "
         "rest, the cart at x = -0.5 m, the reference x = 0 (a reference step for a law that "
         "reads x - x_ref); rise 10-90 %, overshoot and the initial move the wrong way as "
         "shares of the step. Push: 20 N s over 0.1 s at t = 1 s on the upright rod; "
         "recovery = from the push until |theta| stays below 0.01 rad. At "
         f"{1 / study.rate:g} Hz, on the nominal plant.", RESPONSE_HEADER,
         response_rows(study))])
    return [fig], appendix
