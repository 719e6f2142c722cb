"""The figures of a system identification: measured against fitted trajectories, and a
held-out log against the model's prediction."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from analysis.identification.fit import Identification, Validation

from reports.figures.plots import envelope


def _run_time(t, run_starts) -> np.ndarray:
    """Several runs end to end on one time axis: each run's time continues the previous
    run's end (one run: its own time)."""
    out = np.array(t, dtype=float)
    end = None
    for a, b in zip(run_starts[:-1], run_starts[1:]):
        if end is not None:
            out[a:b] = t[a:b] - t[a] + end + (t[a + 1] - t[a] if b - a > 1 else 0.0)
        end = out[b - 1]
    return out


_DRIVE_LABEL = {"force": "applied force u (N)", "voltage": "motor voltage (V)",
                "command": "normalised command"}


def _draw(t, measured, model, u, residual_rms, starts, runs, label, title, max_points,
          actuator="force") -> Figure:
    """Five panels: ``x`` and ``theta`` measured and modelled with their residuals below
    each, and the logged force; thin grey lines mark the segments, dashed ones the runs."""
    t = _run_time(t, runs)
    fig = Figure(figsize=(8.0, 9.0), layout="constrained")
    ax_x, ax_rx, ax_th, ax_rth, ax_u = fig.subplots(5, 1, sharex=True,
                                                    height_ratios=[3, 1.2, 3, 1.2, 2])
    for ax, meas, mod, unit, name in (
            (ax_x, measured[:, 0], model[:, 0], "m", "cart position x"),
            (ax_th, measured[:, 1], model[:, 2], "rad", "rod angle theta")):
        ax.plot(*envelope(t, meas, max_points), color="0.55", lw=1.6, label="measured")
        ax.plot(*envelope(t, mod, max_points), color="C0", lw=0.8, label=label)
        ax.set_ylabel(f"{name} ({unit})")
        ax.legend(loc="upper right", fontsize=7)
    key = {"x": ax_rx, "theta": ax_rth}
    for name, ax, res in (("x", ax_rx, model[:, 0] - measured[:, 0]),
                          ("theta", ax_rth, model[:, 2] - measured[:, 1])):
        ax.plot(*envelope(t, res, max_points), color="C3", lw=0.6)
        ax.set_ylabel(f"residual\n(RMS {residual_rms[name]:.2g})", fontsize=8)
    ax_u.plot(*envelope(t, u, max_points), color="C2", lw=0.6)
    ax_u.set_ylabel(_DRIVE_LABEL[actuator])
    ax_u.set_xlabel("time (s)" if len(runs) <= 2 else "time (s; runs end to end)")
    inner = np.asarray(starts[1:-1])
    for ax in (ax_x, ax_rx, ax_th, ax_rth, ax_u):
        ax.grid(True, alpha=0.3)
        for i in runs[1:-1]:
            ax.axvline(t[i], color="0.3", lw=0.8, ls="--", zorder=0)
    if len(inner) <= 200:
        for ax in key.values():
            for i in inner:
                ax.axvline(t[i], color="0.85", lw=0.5, zorder=0)
    fig.suptitle(title, fontsize=9)
    return fig


def identification_figure(ident: Identification, title: str = "",
                          max_points: int = 4000) -> Figure:
    """Measured and fitted ``x`` and ``theta``, their residuals, and the logged force.

    The fitted curves are the model run segment by segment (each segment from its own fitted
    initial state, :func:`analysis.identify`); thin vertical lines mark the segments, dashed
    ones the start of each further run (the runs drawn end to end).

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
    if not title:
        parts = [f"{n} = {ident.estimates[n]:.4g} +- {1.96 * ident.stderr[n]:.2g}"
                 for n in ident.fit]
        half = (len(parts) + 1) // 2
        title = ("identified (95 % intervals): " + ", ".join(parts[:half]) + "\n"
                 + ", ".join(parts[half:]))
    return _draw(ident.t, ident.measured, ident.fitted, ident.u, ident.residual_rms,
                 ident.segment_starts, ident.run_starts, "fitted model", title, max_points,
                 ident.params.actuator)


def validation_figure(val: Validation, title: str = "", max_points: int = 4000) -> Figure:
    """A held-out log against the fixed model's prediction: ``x`` and ``theta`` measured
    and predicted, the prediction's error, and the logged force.

    The prediction is the model run segment by segment, each segment from its own fitted
    initial state and nothing else fitted (:func:`analysis.validate`).

    Parameters
    ----------
    val : Validation
        The result of :func:`analysis.validate`.
    title : str
        Figure title (default: the model's name, the fit in percent and the residual's
        ratio to the log's noise per channel).
    max_points : int
        Points per line after :func:`reports.figures.plots.envelope`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(val, Validation):
        raise TypeError(f"val must be a Validation, got {type(val).__name__}")
    if not title:
        ratio = val.noise_ratio
        title = (f"'{val.params.name}' on a held-out log (parameters fixed): fit "
                 f"x {val.fit_percent['x']:.1f} %, theta {val.fit_percent['theta']:.1f} %; "
                 f"residual / noise x {ratio['x']:.3g}, theta {ratio['theta']:.3g}")
    return _draw(val.t, val.measured, val.predicted, val.u, val.residual_rms,
                 val.segment_starts, val.run_starts, "predicted (model fixed)", title,
                 max_points, val.params.actuator)
