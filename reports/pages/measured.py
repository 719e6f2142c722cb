"""The report's page "measured run on the rig": a run the rig runner logged
(:func:`analysis.rig.runner.run_on_rig`, the identification log format plus the sample's
lateness and solve time) drawn against :func:`analysis.simulate` of the identified plant
with the same controller.

The simulation runs under the conditions of the logged run, as far as the log tells them:
the plant of ``params`` at 1 ms steps (RK4), the controller built as the rig runner builds
it (:func:`analysis.rig.runner.rig_controller`: the line-up's controller at the log's sample
period, behind its estimator where the sensor does not measure what it reads), the rig's
sensor, and the log's first state: the measured ``x`` and ``theta`` with velocities from a
least-squares parabola through the first :data:`START_SAMPLES` samples. The page gives the RMS
difference of ``x``, ``theta`` and ``u`` between the log and the simulation, beside the
log's median lateness and solve time; a difference near the sensor's quantum says the model
and the controller behave on the rig as designed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from reports.figures.plots import envelope
from reports.figures.style import controller_style

__all__ = ["MeasuredRun", "measured_run", "measured_run_page", "START_SAMPLES"]

#: Samples of the log through which the initial velocities are fitted.
START_SAMPLES = 5


@dataclass(frozen=True)
class MeasuredRun:
    """A logged run on the rig beside its simulation (frozen).

    Attributes
    ----------
    controller : str
        The controller's name (its colour on the page).
    t, x, theta, u : ndarray
        The log's columns (time from the log's first sample).
    simulated : Trajectory
        :func:`analysis.simulate` of the identified plant with the same controller.
    difference_rms : mapping
        RMS of log minus simulation at the log's samples, ``{"x": m, "theta": rad,
        "u": N}``.
    lateness_median, solve_time_median : float
        Medians of the log's ``lateness`` and ``solve_time`` columns (s); NaN when the log
        has none.
    """

    controller: str
    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    simulated: object = field(repr=False)
    difference_rms: Mapping = field(default_factory=lambda: MappingProxyType({}))
    lateness_median: float = float("nan")
    solve_time_median: float = float("nan")


def _slope(t, y) -> float:
    """The slope at ``t[0]`` of a least-squares parabola through ``(t, y)`` (a line's
    slope would be the mean velocity over the samples, biased by the start's
    acceleration)."""
    return float(np.polyfit(t - t[0], y, 2)[1])


def measured_run(log, params, controller: str, *, sensor=None) -> MeasuredRun:
    """Simulate the identified plant with the controller of a logged rig run.

    Parameters
    ----------
    log : str, os.PathLike or mapping
        A rig run's log (CSV as :func:`analysis.identification.logfile.read_log` reads it,
        or its columns ``t, x, theta, u`` and optionally ``lateness``, ``solve_time``); at
        least :data:`START_SAMPLES` + 1 samples at one sample period.
    params : PlantParams
        The identified plant.
    controller : str
        The controller the rig ran, by name (``"LQG"``, ``"LQR"``, ...).
    sensor : plant.Sensor or None
        What the rig measures; default the encoders (:data:`plant.ENCODERS`).

    Returns
    -------
    MeasuredRun

    Raises
    ------
    ValueError
        For a log too short or not at one sample period, or a controller the rig runner
        cannot build for this sensor, before the simulation.
    TypeError
        For ``params`` that is not a :class:`plant.PlantParams`.
    """
    from analysis import simulate
    from analysis.identification.logfile import read_log
    from analysis.rig.runner import RIG_COLUMNS, rig_controller
    from plant import ENCODERS, CartPole, PlantParams

    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
    cols = read_log(log, extra=RIG_COLUMNS) if not isinstance(log, Mapping) else log
    if "u" not in cols:
        raise ValueError("log: the measured run needs the applied force, a column u (N); "
                         f"this log has {', '.join(cols)}")
    t = np.asarray(cols["t"], dtype=float)
    if t.ndim != 1 or len(t) < START_SAMPLES + 1:
        raise ValueError(f"log: need at least {START_SAMPLES + 1} samples, got {len(t)}")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0 or np.max(np.abs(steps - dt)) > 0.05 * dt:
        raise ValueError(f"log: the samples must be at one period (median {dt:g} s, spread "
                         f"{np.ptp(steps):g} s)")
    x = np.asarray(cols["x"], dtype=float)
    theta = np.asarray(cols["theta"], dtype=float)
    u = np.asarray(cols["u"], dtype=float)
    sensor = ENCODERS if sensor is None else sensor
    plant = CartPole(params)
    ctrl = rig_controller(controller, plant, sensor, dt)
    head = slice(0, START_SAMPLES)
    s0 = np.array([x[0], _slope(t[head], x[head]), theta[0], _slope(t[head], theta[head])])
    tr = simulate(plant, ctrl, s0, t_final=float(t[-1] - t[0]), dt=1e-3, integrator="rk4",
                  sensor=sensor, seed=0)
    rel = t - t[0]
    sim_x = np.interp(rel, tr.t, tr.s[:, 0])
    sim_th = np.interp(rel, tr.t, tr.s[:, 2])
    sim_u = np.interp(rel, tr.t[:-1], tr.u) if len(tr.u) else np.zeros_like(rel)
    done = rel <= tr.t[-1] + 1e-12
    diff = {name: float(np.sqrt(np.mean((a[done] - b[done]) ** 2)))
            for name, a, b in (("x", x, sim_x), ("theta", theta, sim_th), ("u", u, sim_u))}

    def median(name):
        return float(np.median(cols[name])) if name in cols else float("nan")

    return MeasuredRun(controller=controller, t=rel, x=x, theta=theta, u=u, simulated=tr,
                       difference_rms=MappingProxyType(diff),
                       lateness_median=median("lateness"),
                       solve_time_median=median("solve_time"))


def measured_run_page(run: MeasuredRun, max_points: int = 4000):
    """The page "measured run on the rig": ``x``, ``theta`` and ``u`` of the log (grey)
    and of the simulation (the controller's colour, :func:`controller_style`).

    Parameters
    ----------
    run : MeasuredRun
    max_points : int
        Most points per line (decimated keeping the extrema).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from reports.document.layout import MARGIN, PAGE_SIZE, page_figure

    d = run.difference_rms
    sub = (f"{run.controller} on the rig (grey, the log) and in simulation of the identified "
           f"plant with the same controller from the log's first state (coloured). RMS "
           f"difference: x {1e3 * d['x']:.3g} mm, theta {d['theta']:.3g} rad, u "
           f"{d['u']:.3g} N. Median lateness {1e3 * run.lateness_median:.3g} ms, median "
           f"solve time {1e3 * run.solve_time_median:.3g} ms.")
    fig = page_figure("Measured run on the rig", sub)
    style = controller_style(run.controller)
    tr = run.simulated
    W, H = PAGE_SIZE
    left, width = (MARGIN + 0.5) / W, 1 - (2 * MARGIN + 0.6) / W
    panels = ((run.x, tr.s[:, 0], tr.t, "cart position x (m)"),
              (run.theta, tr.s[:, 2], tr.t, "rod angle theta (rad)"),
              (run.u, tr.u, tr.t[:-1], "force u (N)"))
    axes = []
    for i, (meas, sim, ts, label) in enumerate(panels):
        ax = fig.add_axes([left, 0.66 - 0.29 * i, width, 0.23])
        ax.plot(*envelope(run.t, meas, max_points), color="0.55", lw=1.6, label="measured")
        ax.plot(*envelope(ts, sim, max_points), lw=1.0, label=f"simulated ({run.controller})",
                **style)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        axes.append(ax)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    return fig
