"""Figures as pure functions: trajectories in, ``matplotlib.figure.Figure`` out.

Nothing here touches pyplot's global state; figures are built with
:class:`matplotlib.figure.Figure` and render with the Agg canvas, so they work headless.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from analysis.evaluation.trajectory import Trajectory
from plant.storage import atomic_writer


#: The most points a plotted line keeps (:func:`envelope`): a 15 000-sample run drawn on a
#: 7-inch axis is sub-pixel detail beyond this, and rendering time grows with the points.
MAX_POINTS = 2000


def response_figure(trajectories: Trajectory | Sequence[Trajectory],
                    labels: Sequence[str] | None = None, title: str = "") -> Figure:
    """Rod angle, cart position and applied force against time, one row each.

    Parameters
    ----------
    trajectories : Trajectory or sequence of Trajectory
        Overlaid on the same axes.
    labels : sequence of str, optional
        Legend entries, one per trajectory.
    title : str
        Figure title.
    """
    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    plot_response(fig, trajectories, labels)
    if title:
        fig.suptitle(title)
    return fig


def envelope(t, y, max_points: int = MAX_POINTS):
    """``(t, y)`` reduced to at most about ``max_points`` points that keep every extreme:
    each bucket of samples is replaced by its minimum and maximum, in time order (so a
    chattering force still shows its full band)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.size
    k = int(math.ceil(2 * n / max_points)) if n > max_points else 1
    if k <= 1:
        return t, y
    m = n // k
    yb = y[:m * k].reshape(m, k)
    tb = t[:m * k].reshape(m, k)
    i_lo, i_hi = np.argmin(yb, axis=1), np.argmax(yb, axis=1)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    rows = np.arange(m)
    tt = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    yy = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return np.concatenate([tt, t[m * k:]]), np.concatenate([yy, y[m * k:]])


def plot_response(target, trajectories, labels=None, *, max_points: int = MAX_POINTS,
                  legend_size: float = 7.0):
    """Draw theta, x and u against time into ``target`` (a Figure or SubFigure).

    Parameters
    ----------
    target : matplotlib.figure.Figure or SubFigure
    trajectories : Trajectory or sequence of Trajectory
    labels : sequence of str, optional
    max_points : int
        Points per line after :func:`envelope` (keeps PDFs small, extremes exact).
    legend_size : float
        Legend font size (pt).

    Returns
    -------
    tuple of 3 Axes
    """
    if isinstance(trajectories, Trajectory):
        trajectories = [trajectories]
    trajectories = list(trajectories)
    if not trajectories or not all(isinstance(t, Trajectory) for t in trajectories):
        raise TypeError("trajectories must be a Trajectory or a non-empty sequence of them")
    if labels is not None and len(labels) != len(trajectories):
        raise ValueError(f"labels must have {len(trajectories)} entries, got {len(labels)}")
    ax_th, ax_x, ax_u = target.subplots(3, 1, sharex=True)
    # a run identical to an earlier one is drawn once, its label naming both ("A = B")
    runs, names = [], []
    for i, tr in enumerate(trajectories):
        label = labels[i] if labels is not None else None
        twin = next((k for k, r in enumerate(runs) if same_run(r, tr)), None)
        if twin is not None:
            if label is not None:
                names[twin] = f"{names[twin]} = {label}"
            continue
        runs.append(tr)
        names.append(label)
    many = len(runs) > 10
    x_span = 0.0
    peaks = [float(np.max(np.abs(tr.u))) if tr.u.size else 0.0 for tr in runs]
    u_lim = force_axis_limit([tr.u for tr in runs], completed=[tr.completed for tr in runs])
    for i, tr in enumerate(runs):
        label = names[i]
        if label is not None and u_lim is not None and peaks[i] > 1.1 * u_lim:
            label = f"{label} (u clipped, peak {peaks[i]:.3g} N)"
        style = {"lw": 1.1, "label": label, "color": f"C{i % 10}",
                 "ls": "-" if not many or i < 10 else "--"}
        ax_th.plot(*envelope(tr.t, tr.s[:, 2], max_points), **style)
        ax_x.plot(*envelope(tr.t, tr.s[:, 0], max_points), **style)
        t_u = tr.t[:-1]
        band = chatter_band(t_u, tr.u)
        if band is None:
            ax_u.plot(*envelope(t_u, tr.u, max_points), **{**style, "lw": 0.8})
        else:               # a chattering force: its min-max band and its moving mean
            tb, lo, hi, mean = band
            ax_u.fill_between(tb, lo, hi, color=style["color"], alpha=0.12, lw=0)
            ax_u.plot(tb, mean, **{**style, "lw": 0.9, "zorder": 3})
        x_span = max(x_span, float(np.max(np.abs(tr.s[:, 0]))))
        if not tr.completed:
            ax_th.axvline(tr.t[-1], color=style["color"], ls=":", lw=1)
    ax_th.axhline(0.0, color="0.6", lw=0.8)
    ax_th.set_ylabel("rod angle theta (rad)")
    if x_span > 20.0:           # a run-away cart would flatten every other curve
        ax_x.set_yscale("symlog", linthresh=1.0)
        ax_x.set_ylabel("cart position x (m, symlog)")
        # at most about three decades labelled on each side, so that the labels of a short
        # panel do not run into each other
        _symlog_ticks(ax_x, x_span)
    else:
        ax_x.set_ylabel("cart position x (m)")
    if u_lim is not None:
        ax_u.set_ylim(-1.1 * u_lim, 1.1 * u_lim)
        ax_u.set_ylabel(f"applied force u (N, clipped at {1.1 * u_lim:.3g})")
    else:
        ax_u.set_ylabel("applied force u (N)")
    ax_u.set_xlabel("time (s)")
    for ax in (ax_th, ax_x, ax_u):
        ax.grid(True, alpha=0.3)
    if labels is not None:
        ax_th.legend(loc="upper right", fontsize=legend_size, ncol=2 if many else 1)
    return ax_th, ax_x, ax_u


#: The rows of :func:`plot_families`, in order: a family and its heading.
FAMILY_TITLES = {"pid": "PID family (theta only, no model)", "lqr": "LQR and LQG",
                 "mpc": "MPC", "swingup": "swing-up", "other": "other controllers"}


def _wrapped(t, theta):
    """``(t, theta)`` with theta wrapped to ``[-pi, pi)`` and a NaN at each wrap-around, so
    that a line drawn through it does not jump across the axis."""
    from analysis.evaluation.verdict import wrap

    t = np.asarray(t, dtype=float)
    w = np.asarray(wrap(np.asarray(theta, dtype=float)), dtype=float)
    jumps = np.flatnonzero(np.abs(np.diff(w)) > np.pi) + 1
    return np.insert(t, jumps, np.nan), np.insert(w, jumps, np.nan)


def _symlog_ticks(ax, span: float) -> None:
    """At most about three decades labelled on each side of a symlog axis."""
    top = int(math.ceil(math.log10(span)))
    step = max(1, int(math.ceil((top + 1) / 3)))
    ticks = [10.0 ** k for k in range(step if step > 1 else 0, top + 1, step)]
    ax.set_yticks([-v for v in ticks[::-1]] + [0.0] + ticks)
    ax.set_yticks([], minor=True)


def plot_families(target, trajectories, labels, *, max_points: int = MAX_POINTS,
                  fontsize: float = 7.0):
    """Small multiples of a scenario's runs: a row per controller family (PIDs, LQR/LQG,
    MPCs, swing-up, others), columns theta, x and u, each controller drawn in its own
    colour and line style (:func:`reports.figures.style.controller_style`).

    The angle is drawn wrapped to ``[-pi, pi)`` when some run turns the rod over (a
    swing-up), so that its axis stays in radians of one turn. A cart position beyond 20 m
    goes to a symmetric log axis. A force axis clipped for brief spikes says so (and each
    clipped run's peak is in its legend). Runs identical to an earlier one are drawn once
    and named together (``"A = B"``). A run that ended early (diverged) ends in a cross.

    Parameters
    ----------
    target : matplotlib.figure.Figure or SubFigure
    trajectories : sequence of Trajectory
    labels : sequence of str
        The controllers' names (the same length).
    max_points : int
        Points per line (:func:`envelope`).
    fontsize : float
        Tick, label and legend size (pt).

    Returns
    -------
    list of tuple of 3 Axes
        One ``(theta, x, u)`` triple per family row drawn.

    See Also
    --------
    plot_response : every run overlaid in one column.
    """
    from reports.figures.style import controller_style, family

    trajectories = list(trajectories)
    if not trajectories or not all(isinstance(t, Trajectory) for t in trajectories):
        raise TypeError("trajectories must be a non-empty sequence of Trajectory")
    labels = list(labels)
    if len(labels) != len(trajectories) or not all(isinstance(n, str) for n in labels):
        raise ValueError(f"labels must be {len(trajectories)} names (str), got {labels!r}")
    runs, names = [], []
    for tr, label in zip(trajectories, labels):
        twin = next((k for k, r in enumerate(runs) if same_run(r, tr)), None)
        if twin is not None:
            names[twin] = f"{names[twin]} = {label}"
            continue
        runs.append(tr)
        names.append(label)
    order = list(FAMILY_TITLES)
    rows = {}
    for tr, name in zip(runs, names):
        rows.setdefault(family(name.split(" = ")[0]), []).append((name, tr))
    fams = [f for f in order if f in rows]
    turned = any(float(np.max(np.abs(tr.s[:, 2]))) > np.pi for tr in runs)
    # theta and u share their scales across the rows (comparable at a glance); x is scaled
    # per row, so that one family's run-away cart does not flatten another's; so is u when
    # the rows' forces differ more than FORCE_ROWS_RATIO times (a 40 kN chatter would flatten
    # a 7 N swing-up)
    row_u = {f: force_axis_limit([tr.u for _, tr in rows[f]],
                                 completed=[tr.completed for _, tr in rows[f]]) for f in fams}
    spans = [v for v in (_force_span([tr for _, tr in rows[f]], row_u[f]) for f in fams)
             if math.isfinite(v) and v > 0.0]
    shared_u = not (len(spans) > 1 and max(spans) > FORCE_ROWS_RATIO * min(spans))
    u_lim = (force_axis_limit([tr.u for tr in runs], completed=[tr.completed for tr in runs])
             if shared_u else None)
    axes = target.subplots(len(fams), 3, sharex=True, squeeze=False)
    for c in (0, 2) if shared_u else (0,):
        for ax in axes[1:, c]:
            ax.sharey(axes[0, c])
    out = []
    for r, fam in enumerate(fams):
        ax_th, ax_x, ax_u = axes[r]
        if not shared_u:
            u_lim = row_u[fam]
        x_span = max(float(np.max(np.abs(tr.s[:, 0]))) for _, tr in rows[fam])
        for name, tr in rows[fam]:
            style = {"lw": 1.0, **controller_style(name.split(" = ")[0])}
            peak = float(np.max(np.abs(tr.u))) if tr.u.size else 0.0
            label = name if u_lim is None or peak <= 1.1 * u_lim else \
                f"{name} (peak {peak:.3g} N)"
            if turned:
                ax_th.plot(*_wrapped(*envelope(tr.t, tr.s[:, 2], max_points)), **style,
                           label=label)
            else:
                ax_th.plot(*envelope(tr.t, tr.s[:, 2], max_points), **style, label=label)
            ax_x.plot(*envelope(tr.t, tr.s[:, 0], max_points), **style)
            band = chatter_band(tr.t[:-1], tr.u)
            if band is None:
                ax_u.plot(*envelope(tr.t[:-1], tr.u, max_points), **{**style, "lw": 0.8})
            else:
                tb, lo, hi, mean = band
                ax_u.fill_between(tb, lo, hi, color=style["color"], alpha=0.15, lw=0)
                ax_u.plot(tb, mean, **{**style, "lw": 0.9})
            if not tr.completed:
                for ax, y in ((ax_th, tr.s[-1, 2]), (ax_x, tr.s[-1, 0])):
                    ax.plot([tr.t[-1]], [y if np.isfinite(y) else 0.0], "x",
                            color=style["color"], ms=5, mew=1.5)
        ax_th.axhline(0.0, color="0.6", lw=0.6)
        if x_span > 20.0:
            ax_x.set_yscale("symlog", linthresh=1.0)
            _symlog_ticks(ax_x, x_span)
        ax_th.set_ylabel("theta, wrapped (rad)" if turned else "theta (rad)",
                         fontsize=fontsize)
        ax_x.set_ylabel("x (m, symlog)" if x_span > 20.0 else "x (m)", fontsize=fontsize)
        ax_u.set_ylabel("u (N)" if u_lim is None else
                        f"u (N, clipped at {1.1 * u_lim:.3g})", fontsize=fontsize)
        for ax in (ax_th, ax_x, ax_u):
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=fontsize - 0.5)
        handles, labs = ax_th.get_legend_handles_labels()
        ax_th.legend(handles, labs, loc="lower left", bbox_to_anchor=(0.0, 1.0),
                     fontsize=fontsize - 0.5, frameon=False, borderaxespad=0.1,
                     ncol=max(1, min(len(labs), int(120 // (max(map(len, labs)) + 6)))),
                     title=FAMILY_TITLES[fam], title_fontsize=fontsize, alignment="left",
                     handlelength=2.2, columnspacing=1.0)
        if not shared_u and u_lim is not None:
            ax_u.set_ylim(-1.1 * u_lim, 1.1 * u_lim)
        out.append((ax_th, ax_x, ax_u))
    if turned:
        axes[0, 0].set_ylim(-np.pi * 1.05, np.pi * 1.05)
        axes[0, 0].set_yticks([-np.pi, -np.pi / 2, 0.0, np.pi / 2, np.pi],
                              ["-pi", "-pi/2", "0", "pi/2", "pi"])
    if shared_u and u_lim is not None:
        axes[0, 2].set_ylim(-1.1 * u_lim, 1.1 * u_lim)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=fontsize)
    return out


#: Rows of :func:`plot_families` whose forces differ more than this many times get force
#: axes of their own.
FORCE_ROWS_RATIO = 20.0


def _force_span(runs, limit) -> float:
    """The half range a row's force axis needs: its clipping limit, or its largest finite
    ``|u|``."""
    if limit is not None:
        return float(limit)
    peaks = [float(np.max(np.abs(u[np.isfinite(u)]))) for u in (tr.u for tr in runs)
             if np.any(np.isfinite(u))]
    return max(peaks) if peaks else 0.0


def same_run(a: Trajectory, b: Trajectory) -> bool:
    """Whether two trajectories are the same run (equal times, states and forces), so that
    their curves coincide.

    Parameters
    ----------
    a, b : Trajectory
    """
    return (a.t.shape == b.t.shape and a.u.shape == b.u.shape and np.array_equal(a.t, b.t)
            and np.array_equal(a.s, b.s) and np.array_equal(a.u, b.u))


def force_axis_limit(forces, share: float = 0.005, ratio: float = 20.0, completed=None):
    """The force axis' half range when brief spikes would flatten every curve (a derivative
    kick of 20 000 N against forces of tens of N, a diverged run's 1e25 N): the largest
    ``(1 - share)`` quantile of ``|u|`` over the runs that completed, when some run's peak
    exceeds it more than ``ratio`` times; ``None`` (no clipping) otherwise. A run that
    diverged sets no range (its force grows with its state until it stops); it is clipped
    with the others.

    Parameters
    ----------
    forces : sequence of array_like
        The force of each run (N).
    share : float
        The share of each run's samples allowed beyond the axis.
    ratio : float
        How much a peak must exceed the robust range before the axis is clipped.
    completed : sequence of bool or None
        Whether each run completed (``Trajectory.completed``); None: all did. When none
        did, every run sets the range.
    """
    arrays = [np.abs(np.asarray(u, dtype=float)) for u in forces]
    arrays = [a[np.isfinite(a)] for a in arrays]
    done = [True] * len(arrays) if completed is None else [bool(c) for c in completed]
    if len(done) != len(arrays):
        raise ValueError(f"completed: one flag per run ({len(arrays)}), got {len(done)}")
    ranged = [a for a, c in zip(arrays, done) if a.size and c] or [a for a in arrays if a.size]
    arrays = [a for a in arrays if a.size]
    if not arrays:
        return None
    robust = max(float(np.quantile(a, 1.0 - share)) for a in ranged)
    peak = max(float(a.max()) for a in arrays)
    return robust if robust > 0 and peak > ratio * robust else None


def chatter_band(t, u, windows: int = 300, share: float = 0.1):
    """``(t, low, high, mean)`` per time window when the force chatters, else ``None``.

    The force chatters when, in more than ``share`` of ``windows`` equal windows, its
    spread (max - min) exceeds a quarter of its whole range and it changes direction more
    than four times: drawn as a line it would be a solid band hiding the other runs.

    Parameters
    ----------
    t, u : array_like
        Times and forces (same length).
    windows : int
        Number of windows.
    share : float
        Share of chattering windows above which the band is drawn.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    k = u.size // windows
    if k < 8 or not np.all(np.isfinite(u)):
        return None
    m = k * windows
    ub = u[:m].reshape(windows, k)
    lo, hi = ub.min(axis=1), ub.max(axis=1)
    span = float(u.max() - u.min())
    if span <= 0:
        return None
    du = np.diff(ub, axis=1)
    turns = np.sum(np.sign(du[:, 1:]) * np.sign(du[:, :-1]) < 0, axis=1)
    chatter = (hi - lo > 0.25 * span) & (turns > 4)
    if np.mean(chatter) <= share:
        return None
    return t[:m].reshape(windows, k).mean(axis=1), lo, hi, ub.mean(axis=1)


def save_figure(fig: Figure, path, dpi: int = 120) -> Path:
    """Write a figure atomically; the format follows the file suffix (PNG, PDF, SVG)."""
    path = Path(path)
    fmt = path.suffix[1:].lower()
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"path must end in a figure format ({', '.join(sorted(supported))}); "
                         f"got {str(path)!r}")
    return atomic_writer(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt))
