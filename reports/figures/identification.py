"""The figure of a system identification: measured against fitted trajectories."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from analysis.identification.fit import Identification

from reports.figures.plots import envelope


def identification_figure(ident: Identification, title: str = "",
                          max_points: int = 4000) -> Figure:
    """Measured and fitted ``x`` and ``theta``, their residuals, and the logged force.

    The fitted curves are the model run segment by segment (each segment from its own fitted
    initial state, :func:`analysis.identify`); thin vertical lines mark the segments.

    Parameters
    ----------
    ident : Identification
        The result of :func:`analysis.identify`.
    title : str
        Figure title (default: the estimates with their 95 % intervals).
    max_points : int
        Points per line after :func:`reports.figures.plots.envelope`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(ident, Identification):
        raise TypeError(f"ident must be an Identification, got {type(ident).__name__}")
    t = ident.t
    fig = Figure(figsize=(8.0, 9.0), layout="constrained")
    ax_x, ax_rx, ax_th, ax_rth, ax_u = fig.subplots(5, 1, sharex=True,
                                                    height_ratios=[3, 1.2, 3, 1.2, 2])
    for ax, meas, fitted, unit, label in (
            (ax_x, ident.measured[:, 0], ident.fitted[:, 0], "m", "cart position x"),
            (ax_th, ident.measured[:, 1], ident.fitted[:, 2], "rad", "rod angle theta")):
        ax.plot(*envelope(t, meas, max_points), color="0.55", lw=1.6, label="measured")
        ax.plot(*envelope(t, fitted, max_points), color="C0", lw=0.8, label="fitted model")
        ax.set_ylabel(f"{label} ({unit})")
        ax.legend(loc="upper right", fontsize=7)
    key = {"x": ax_rx, "theta": ax_rth}
    for name, ax, res in (("x", ax_rx, ident.fitted[:, 0] - ident.measured[:, 0]),
                          ("theta", ax_rth, ident.fitted[:, 2] - ident.measured[:, 1])):
        ax.plot(*envelope(t, res, max_points), color="C3", lw=0.6)
        ax.set_ylabel(f"residual\n(RMS {ident.residual_rms[name]:.2g})", fontsize=8)
    ax_u.plot(*envelope(t, ident.u, max_points), color="C2", lw=0.6)
    ax_u.set_ylabel("applied force u (N)")
    ax_u.set_xlabel("time (s)")
    starts = np.asarray(ident.segment_starts[1:-1])
    for ax in (ax_x, ax_rx, ax_th, ax_rth, ax_u):
        ax.grid(True, alpha=0.3)
    if len(starts) <= 200:
        for ax in key.values():
            for i in starts:
                ax.axvline(t[i], color="0.85", lw=0.5, zorder=0)
    if not title:
        parts = [f"{n} = {ident.estimates[n]:.4g} +- {1.96 * ident.stderr[n]:.2g}"
                 for n in ident.fit]
        half = (len(parts) + 1) // 2
        title = ("identified (95 % intervals): " + ", ".join(parts[:half]) + "\n"
                 + ", ".join(parts[half:]))
    fig.suptitle(title, fontsize=9)
    return fig
