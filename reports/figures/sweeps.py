"""The report's push, noise and delay sweep pages (:mod:`analysis.robustness.stress` results in, figures
out): at most two portrait pages of small multiples, one panel per controller family and
sweep, each controller in its :func:`reports.figures.style.controller_style`.

Page 1: the success rate against each stress level, with each controller's predicted delay
margin marked on the delay panels, and a table of the delay at failure beside the margin,
the force RMS under noise and the largest push recovered. Page 2: what each stress costs
(the common cost against the delay, the RMS force against the noise, the recovery time
against the push).
"""
from __future__ import annotations

import math

import numpy as np

from analysis.robustness.stress import StressSweep

from reports.figures.style import controller_style, family

__all__ = ["sweep_pages", "sweep_rows", "SWEEP_HEADER", "FAMILIES", "estimator_note",
           "ESTIMATOR_PAIRS", "largest_push"]

#: Families of the panels, in page order, with their titles.
FAMILIES = (("pid", "PID family"), ("lqr", "LQR and LQG"), ("mpc", "MPC"),
            ("swingup", "swing-up and others"))
#: Columns of :func:`sweep_rows`.
SWEEP_HEADER = ("controller", "predicted DM ms", "fails at delay ms", "F rms noise 0 N",
                "F rms noise x1 N", "F rms noise x4 N", "largest push N s")
#: (behind an estimator, its full-state twin) pairs the noise note compares.
ESTIMATOR_PAIRS = (("LQG", "LQR"), ("LQG-fc", "LQR-fc"), ("SwingUp-EKF", "SwingUp"),
                   ("MPC-EKF", "MPC"))
_OFFSET = 0.025         # vertical offset between curves of one panel (success rates coincide)


def _check(delay, noise, push):
    for name, r, kind in (("delay", delay, "delay"), ("noise", noise, "noise"),
                          ("push", push, "push")):
        if not isinstance(r, StressSweep) or r.kind != kind:
            raise TypeError(f"{name} must be the StressSweep of a {kind} sweep, got "
                            f"{type(r).__name__}")


def _family_of(name):
    fam = family(name)
    return "swingup" if fam == "other" else fam


def _x(r: StressSweep):
    """Plot abscissae and axis label of a sweep's levels."""
    if r.kind == "delay":
        return r.levels * 1e3, "loop delay (ms)"
    if r.kind == "noise":
        return r.levels, "sensor noise (x the noise scenario's std)"
    return r.levels, "impulse on the cart (N s)"


def _present_families(sweeps):
    names = {n for r in sweeps for n in r.controllers}
    return [(f, t) for f, t in FAMILIES if any(_family_of(n) == f for n in names)]


def _draw(ax, r: StressSweep, fam, values, ylabel, *, offset=False, log=False,
          margins=False):
    x, xlabel = _x(r)
    k = 0
    positive = False            # a log axis needs a value > 0 to place its ticks
    for i, name in enumerate(r.controllers):
        if _family_of(name) != fam:
            continue
        y = np.array(values[i], dtype=float)
        ran = r.runs[i] > 0
        if not ran.any():
            continue
        y = np.where(np.isfinite(y), y, np.nan)
        positive = positive or bool(np.any(y[ran] > 0.0))
        if offset:
            y = y + _OFFSET * k
        style = controller_style(name)
        ax.plot(x[ran], y[ran], marker="o", ms=3, lw=1.2, label=name, **style)
        pred = r.predicted_margin.get(name)
        if margins and pred is not None and math.isfinite(pred):
            ax.axvline(pred * 1e3, color=style["color"], lw=0.8, ls=":", alpha=0.9)
        k += 1
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter

    ax.set_xlabel(xlabel, fontsize=7)
    ax.set_ylabel(ylabel, fontsize=7)
    if r.kind == "push":
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(FixedLocator(list(x)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    span = (x[-1] - x[0]) or 1.0
    ax.set_xlim((x[0] / 1.3, x[-1] * 1.3) if r.kind == "push" else
                (x[0] - 0.04 * span, x[-1] + 0.04 * span))
    if log and not positive:    # no run of the panel completed (no value to draw)
        ax.text(0.5, 0.5, "no completed run to draw", transform=ax.transAxes, ha="center",
                va="center", fontsize=7, color="0.4")
    elif log:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(base=10.0))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.tick_params(labelsize=6.5)
    ax.grid(True, alpha=0.3, which="both")
    if k:
        ax.legend(fontsize=6, loc="best", ncol=1 if k < 4 else 2)


def _merged_notes(sweeps):
    """The sweeps' notes, one line per sweep kind: what a sparse controller ran."""
    out = []
    for r in sweeps:
        lines = [n for n in r.notes]
        if lines:
            out.append(f"{r.kind}: " + "; ".join(lines))
    return out


def _fmt(v, fmt="{:.0f}"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "none" if v == math.inf else fmt.format(v)


def sweep_rows(delay: StressSweep, noise: StressSweep, push: StressSweep) -> list:
    """One row of strings per controller (columns :data:`SWEEP_HEADER`): the predicted delay
    margin and the first delay at which the run fails, by any test of the verdict (the rod
    or the cart; 0 where it fails without delay; ``> 30``: it succeeded at every delay run,
    up to 30 ms),
    the median force RMS under no noise, level 1 and level 4 (``-`` where not run), and the
    largest push recovered (:func:`largest_push`).

    Parameters
    ----------
    delay, noise, push : StressSweep
        The three sweeps (:mod:`analysis.robustness.stress`).
    """
    _check(delay, noise, push)
    rows = []
    for name in delay.controllers:
        pred = delay.predicted_margin.get(name)
        fail = delay.failure_level.get(name)
        i = delay.row(name)
        ran = delay.levels[delay.runs[i] > 0]
        if fail == math.inf and ran.size:       # balanced at every delay it ran
            failed = f"> {ran[-1] * 1e3:.0f}"
        else:
            failed = _fmt(None if fail is None else fail * 1e3, "{:.0f}")
        cells = [name, _fmt(None if pred is None else pred * 1e3, "{:.1f}"), failed]
        if name in noise.controllers:
            j = noise.row(name)
            for lv in (0.0, 1.0, 4.0):
                hit = np.flatnonzero(np.isclose(noise.levels, lv))
                v = noise.force_rms[j, hit[0]] if hit.size and noise.runs[j, hit[0]] else None
                cells.append(_fmt(v, "{:.1f}"))
        else:
            cells += ["-"] * 3
        if name in push.controllers:
            k = push.row(name)
            cells.append(largest_push(push.levels, push.runs[k], push.success_rate[k]))
        else:
            cells.append("-")
        rows.append(tuple(cells))
    return rows


def largest_push(levels, runs, success_rate) -> str:
    """The largest impulse up to which every push level run was recovered (every run of it
    and of each smaller level succeeded), ``"none"`` when the smallest was not; a larger
    level recovered beyond the first failure is named apart (``"none; 40 only"``), since a
    controller that loses a small push and survives a large one has no push margin.

    Parameters
    ----------
    levels : array_like
        The impulses (N s), increasing.
    runs : array_like
        Runs per level (0: not run).
    success_rate : array_like
        Share of the runs of each level that succeeded.
    """
    ran = [(float(lv), float(s) == 1.0) for lv, n, s in zip(levels, runs, success_rate) if n]
    upto = None
    for lv, ok in ran:
        if not ok:
            break
        upto = lv
    beyond = [lv for lv, ok in ran if ok and (upto is None or lv > upto)]
    text = "none" if upto is None else f"{upto:g}"
    return text + (f"; {', '.join(f'{v:g}' for v in beyond)} only" if beyond else "")


def estimator_note(noise: StressSweep, level: float = 1.0) -> str:
    """A sentence comparing, at noise ``level``, the control energy (``sum u^2 dt``, from the
    median RMS force) of each controller behind an estimator with its full-state twin
    (:data:`ESTIMATOR_PAIRS`, those both run at that level); empty if none.

    Parameters
    ----------
    noise : StressSweep
        A noise sweep.
    level : float
        The noise level compared.
    """
    if not isinstance(noise, StressSweep) or noise.kind != "noise":
        raise TypeError("noise must the StressSweep of a noise sweep")
    hit = np.flatnonzero(np.isclose(noise.levels, level))
    if not hit.size:
        return ""
    li = int(hit[0])
    parts = []
    for est, full in ESTIMATOR_PAIRS:
        if est in noise.controllers and full in noise.controllers:
            a, b = noise.row(est), noise.row(full)
            if noise.runs[a, li] and noise.runs[b, li]:
                fa, fb = noise.force_rms[a, li], noise.force_rms[b, li]
                parts.append(f"{est} {fa:.0f} N vs {full} {fb:.0f} N "
                             f"({(fa / fb) ** 2:.0f}x the energy)")
    if not parts:
        return ""
    return (f"At noise x{level:g} the controllers behind an estimator spend far more control "
            f"energy than their full-state twins (median RMS force): " + "; ".join(parts) + ".")


def sweep_pages(delay: StressSweep, noise: StressSweep, push: StressSweep) -> list:
    """The push, noise and delay sweeps on two pages of small multiples.

    Parameters
    ----------
    delay, noise, push : StressSweep
        From :func:`analysis.robustness.stress.delay_sweep`, :func:`~analysis.robustness.stress.noise_sweep` and
        :func:`~analysis.robustness.stress.push_sweep`.

    Returns
    -------
    list of matplotlib.figure.Figure
        Two pages of :data:`reports.document.layout.PAGE_SIZE`.
    """
    from reports.document.layout import MARGIN, PAGE_SIZE, draw_table, page_figure

    _check(delay, noise, push)
    sweeps = (delay, noise, push)
    fams = _present_families(sweeps)
    W, H = PAGE_SIZE
    notes = _merged_notes(sweeps)
    rule = (f"Every controller rebuilt at 100 Hz; success = the comparison's rule (rod "
            f"balanced over the last second, cart on the 5 m track); delay and noise from "
            f"theta0 = 0.1 rad, push = an ideal impulse on the cart at rest upright; "
            f"{delay.levels.size}, {noise.levels.size} and {push.levels.size} levels. Dotted "
            f"verticals: the delay margin of each sampled linear loop. Curves of a panel are "
            f"offset by {_OFFSET:g} so that equal rates stay visible.")
    pages = []
    fig = page_figure("Push, noise and delay sweeps: success rate", rule)
    top, bottom = H - MARGIN - 1.25, 4.1
    n_r = len(fams)
    h = (top - bottom) / max(n_r, 1)
    w = (W - 2 * MARGIN - 0.5) / 3
    for ri, (fam, title) in enumerate(fams):
        for ci, r in enumerate(sweeps):
            rect = [(MARGIN + 0.45 + ci * w) / W, (top - (ri + 1) * h + 0.42) / H,
                    (w - 0.5) / W, (h - 0.62) / H]
            ax = fig.add_axes(rect)
            _draw(ax, r, fam, r.success_rate, "success rate", offset=True,
                  margins=r.kind == "delay")
            ax.set_ylim(-0.05, 1.05 + _OFFSET * 6)
            ax.set_title(f"{title}: {r.kind}", fontsize=8)
    draw_table(fig, SWEEP_HEADER, sweep_rows(delay, noise, push), 3.85,
               bottom=MARGIN + 0.1 * len(notes) + 0.2)
    import textwrap

    fig.text(MARGIN / W, (MARGIN - 0.1) / H,
             "\n".join(line for n in notes for line in textwrap.wrap(n, 150)),
             fontsize=6.5, va="bottom", color="0.3")
    pages.append(fig)

    fig = page_figure("Push, noise and delay sweeps: what each stress costs",
                      "Left: the common cost of the completed runs against the delay (log). "
                      "Middle: the median RMS force against the sensor noise. Right: the "
                      "median time to balance after the impulse (gaps: never balanced). "
                      + estimator_note(noise))
    top, bottom = H - MARGIN - 1.0, MARGIN + 0.2
    h = (top - bottom) / max(n_r, 1)
    for ri, (fam, title) in enumerate(fams):
        for ci, (r, values, label, log) in enumerate((
                (delay, delay.cost, "common cost", True),
                (noise, noise.force_rms, "force RMS (N)", True),
                (push, push.recovery, "time to balance (s)", False))):
            rect = [(MARGIN + 0.45 + ci * w) / W, (top - (ri + 1) * h + 0.42) / H,
                    (w - 0.5) / W, (h - 0.62) / H]
            ax = fig.add_axes(rect)
            _draw(ax, r, fam, values, label, log=log, margins=r.kind == "delay")
            ax.set_title(f"{title}: {r.kind}", fontsize=8)
    pages.append(fig)
    return pages
