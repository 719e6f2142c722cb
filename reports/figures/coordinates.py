"""Time responses per named coordinate: one axis per coordinate of a plant (its deviation
from the target, an angle's wrapped) and one for the input, every controller in its
:func:`reports.figures.style.controller_style`.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from analysis.evaluation.coordinates import Coordinates
from analysis.evaluation.verdict import BALANCE_TOLERANCE

from reports.figures.plots import MAX_POINTS, envelope
from reports.figures.style import controller_style

__all__ = ["plot_coordinates", "coordinates_figure"]


def plot_coordinates(target, trajectories, labels, coordinates: Coordinates,
                     input_name: str = "u", *, max_points: int = MAX_POINTS,
                     legend_size: float = 7.0):
    """Draw each named coordinate's deviation from its target, and the applied input,
    against time into ``target`` (a Figure or SubFigure), one row each. Where some runs
    diverged, the completed ones set each axis's scale (a diverged run, marked so in the
    legend, leaves the axis).

    Parameters
    ----------
    target : matplotlib.figure.Figure or SubFigure
    trajectories : sequence of Trajectory
        Runs on the plant of ``coordinates`` (its number of states).
    labels : sequence of str
        The controllers, one per trajectory (their colours and line styles).
    coordinates : analysis.evaluation.coordinates.Coordinates
    input_name : str
        The input's name on its axis (``"u"`` N, ``"tau"`` N m, ``"V"``).
    max_points : int
        Points kept per line (:func:`reports.figures.plots.envelope`).
    legend_size : float
        Legend font size (pt).

    Returns
    -------
    list of Axes
        One per coordinate, then the input's.
    """
    trajectories = list(trajectories)
    labels = list(labels)
    if len(labels) != len(trajectories):
        raise ValueError(f"labels must give one name per trajectory ({len(trajectories)}), "
                         f"got {len(labels)}")
    for tr in trajectories:
        if tr.s.shape[1] != coordinates.n_states:
            raise ValueError(f"trajectories: a run has {tr.s.shape[1]} states, but "
                             f"{coordinates.plant} has {coordinates.n_states}")
    names = coordinates.coordinates
    axes = target.subplots(len(names) + 1, 1, sharex=True, squeeze=False)[:, 0]
    completed = [tr for tr in trajectories if tr.completed]
    for ax, name in zip(axes, names):
        unit = "rad" if name in coordinates.angles else "m"
        for tr, label in zip(trajectories, labels):
            ax.plot(*envelope(tr.t, coordinates.deviation(tr.s, name), max_points),
                    lw=0.9, label=label if tr.completed else f"{label} (diverged)",
                    **controller_style(label))
        if name in coordinates.angles:
            for sign in (-1, 1):
                ax.axhline(sign * BALANCE_TOLERANCE, color="0.6", lw=0.5, ls=":")
        if completed and len(completed) < len(trajectories):
            # the runs that completed set the scale; a diverged one leaves the axis
            dev = np.concatenate([coordinates.deviation(tr.s, name) for tr in completed])
            lo, hi = float(np.min(dev)), float(np.max(dev))
            floor = 2 * BALANCE_TOLERANCE if name in coordinates.angles else 0.01
            pad = max(0.1 * (hi - lo), floor)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{coordinates.label(name)} ({unit})", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.5)
    ax = axes[-1]
    for tr, label in zip(trajectories, labels):
        ax.plot(*envelope(tr.t[:-1], tr.u, max_points), lw=0.7, label=label,
                **controller_style(label))
    if completed and len(completed) < len(trajectories):
        u = np.concatenate([tr.u for tr in completed if tr.n_steps] or [np.zeros(1)])
        pad = max(0.1 * float(np.ptp(u)), 1e-3)
        ax.set_ylim(float(np.min(u)) - pad, float(np.max(u)) + pad)
    ax.set_ylabel(f"{input_name} applied", fontsize=8)
    ax.set_xlabel("t (s)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, lw=0.3, alpha=0.5)
    if trajectories:
        axes[0].legend(fontsize=legend_size, ncol=min(4, len(trajectories)), loc="best")
    return list(axes)


def coordinates_figure(trajectories, labels, coordinates: Coordinates,
                       input_name: str = "u", title: str = "") -> Figure:
    """:func:`plot_coordinates` in a figure of its own.

    Parameters
    ----------
    trajectories : sequence of Trajectory
    labels : sequence of str
    coordinates : analysis.evaluation.coordinates.Coordinates
    input_name : str
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(8.0, 2.0 * (len(coordinates.coordinates) + 1)),
                 layout="constrained")
    plot_coordinates(fig, trajectories, labels, coordinates, input_name)
    if title:
        fig.suptitle(title)
    return fig
