"""Figures of the stability analysis, as pure functions (data in, ``Figure`` out).

Bode with the margins marked, Nyquist with the -1 point and the encirclement count, the root
locus of the PID loop against an overall gain, the pole-zero map of closed loops, ``|S|`` and
``|T|``, and slices of the PID's Routh-Hurwitz stability region in the Kp-Kd plane (one panel
each, or merged into one); and the rows of the margins table (:func:`margin_rows`: what each
loop leaves out, its disk margins; the report's pages are :mod:`reports.pages.margins`). Nothing
touches pyplot's global state: figures are :class:`matplotlib.figure.Figure` objects for the
Agg canvas, saved by the caller (atomically).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from analysis.linear.loops import loop_transfer_function
from analysis.linear.routh import pid_stability_region
from analysis.linear.stability import Margins, frequency_grid, short_verdict
from controllers.pid import PAPER_GAIN_SETS

from reports.figures.plots import envelope
from reports.figures.style import controller_style

__all__ = ["bode_figure", "nyquist_figure", "root_locus_figure", "pole_zero_figure",
           "sensitivity_figure", "stability_region_figure", "distance_to_minus_one",
           "nyquist_label", "draw_nyquist", "same_loop", "plot_sensitivity", "margin_rows",
           "MARGIN_HEADER", "MARGIN_NOTE", "THROUGH_MINUS_ONE"]


def _check_results(results) -> list[Margins]:
    if isinstance(results, Margins):
        return [results]
    out = list(results)
    if not out or not all(isinstance(r, Margins) for r in out):
        raise TypeError("results must be a Margins or a non-empty sequence of Margins")
    return out


def _check_one(mr) -> Margins:
    if not isinstance(mr, Margins):
        raise TypeError(f"mr must be one Margins (sensitivity_figure and pole_zero_figure "
                        f"take several), got {type(mr).__name__}")
    return mr


def _freq(mr: Margins):
    num = np.array(mr.loop.num[0][0], dtype=float)
    den = np.array(mr.loop.den[0][0], dtype=float)
    extra = [w for w, _ in mr.phase_crossovers] + [w for w, _ in mr.gain_crossovers]
    w = frequency_grid(num, den, np.asarray(mr.closed_loop_poles), extra, mr.dt)
    x = np.exp(1j * w * mr.dt) if mr.dt else 1j * w
    with np.errstate(divide="ignore", invalid="ignore"):
        lv = np.polyval(num, x) / np.polyval(den, x)
    return w, lv, num, den


def bode_figure(mr: Margins, title: str = "") -> Figure:
    """Bode plot of ``L`` with the gain margins, the phase margin and crossovers marked.

    Parameters
    ----------
    mr : Margins
    title : str
        Figure title (default: the controller).
    """
    mr = _check_one(mr)
    w, lv, _, _ = _freq(mr)
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    with np.errstate(divide="ignore"):
        mag_db = 20 * np.log10(np.abs(lv))
    phase = np.degrees(np.unwrap(np.angle(lv)))
    # show the phase on the branch where the critical -180 deg line is nearest the crossover
    if mr.gain_crossovers:
        wc = mr.gain_crossovers[0][0]
        i = int(np.argmin(np.abs(w - wc)))
        phase -= 360.0 * round((phase[i] + 180.0 - mr.gain_crossovers[0][1]) / 360.0)
    ax_m.semilogx(*envelope(w, mag_db), lw=1.3)
    ax_m.axhline(0.0, color="k", lw=0.7)
    ax_p.semilogx(*envelope(w, phase), lw=1.3)
    fin = phase[np.isfinite(phase)]
    for k in range(int(np.floor((fin.min() + 180) / 360)), int(np.ceil((fin.max() + 180) / 360))
                   + 1):
        if fin.min() - 45.0 <= -180.0 + 360.0 * k <= fin.max() + 45.0:
            ax_p.axhline(-180.0 + 360.0 * k, color="k", lw=0.6, ls=":")
    for (w_k, k), lbl in ((((mr.gain_margin_frequencies[0], mr.gain_margins[0])), "lower GM"),
                          ((mr.gain_margin_frequencies[1], mr.gain_margins[1]), "upper GM")):
        if math.isfinite(w_k) and w_k > 0 and math.isfinite(k) and k > 0:
            db = -20 * math.log10(k)
            ax_m.annotate("", xy=(w_k, db), xytext=(w_k, 0.0),
                          arrowprops={"arrowstyle": "<->", "color": "C3"})
            # the label at the arrow's far end: the lower margin's above 0 dB, the upper's
            # below, so the two never meet
            ax_m.text(w_k, db, f" {lbl} {k:.3g} ({20 * math.log10(k):.1f} dB)",
                      color="C3", fontsize=8, va="bottom" if db > 0 else "top")
    if math.isfinite(mr.gain_crossover_frequency):
        wc = mr.gain_crossover_frequency
        i = int(np.argmin(np.abs(w - wc)))
        crit = phase[i] - mr.phase_margin
        ax_p.annotate("", xy=(wc, phase[i]), xytext=(wc, crit),
                      arrowprops={"arrowstyle": "<->", "color": "C2"})
        ax_p.text(wc, (phase[i] + crit) / 2, f" PM {mr.phase_margin:.1f} deg", color="C2",
                  fontsize=8)
        ax_m.axvline(wc, color="C2", lw=0.6, ls="--")
    ax_m.set_ylabel("|L| (dB)")
    ax_p.set_ylabel("phase L (deg)")
    ax_p.set_xlabel("frequency (rad/s)")
    if mr.dt:
        for ax in (ax_m, ax_p):
            ax.axvline(math.pi / mr.dt, color="k", lw=0.6, ls="--")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or f"Bode: {mr.controller}", fontsize=10)
    return fig


def _compress(z, radius):
    """Keep ``|z| <= radius`` as it is and squeeze larger magnitudes into
    ``(radius, 2 radius)`` (``r -> radius (2 - exp(1 - r / radius))``, angle kept), so curves
    through infinity stay on the page and encirclements stay visible."""
    r = np.abs(z)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        squeezed = radius * (2.0 - np.exp(1.0 - r / radius)) / r
        scale = np.where(r > radius, squeezed, 1.0)
    return np.where(np.isfinite(z), z * scale, 2 * radius * np.exp(1j * np.angle(z)))


#: A Nyquist curve closer than this to -1 (``min |1 + L|``) passes through it.
THROUGH_MINUS_ONE = 1e-6


def distance_to_minus_one(mr: Margins) -> float:
    """``min |1 + L|`` along the Nyquist curve: over the drawn samples and at the
    frequencies of the closed-loop poles nearest the stability boundary (where ``1 + L = 0``
    if such a pole is on it; the samples alone come no closer than their spacing).

    Parameters
    ----------
    mr : Margins
    """
    mr = _check_one(mr)
    curve = np.asarray(mr.nyquist_response.response, dtype=complex)
    d = float(np.min(np.abs(1.0 + curve[np.isfinite(curve)]))) if curve.size else math.inf
    num = np.array(mr.loop.num[0][0], dtype=float)
    den = np.array(mr.loop.den[0][0], dtype=float)
    poles = np.asarray(mr.closed_loop_poles, dtype=complex)
    if poles.size:
        if mr.dt:
            pts = np.exp(1j * np.abs(np.angle(poles)))          # the nearest point on |z| = 1
        else:
            pts = 1j * np.abs(poles.imag)                        # ... on the imaginary axis
        with np.errstate(divide="ignore", invalid="ignore"):
            lv = np.polyval(num, pts) / np.polyval(den, pts)
        lv = lv[np.isfinite(lv)]
        if lv.size:
            d = min(d, float(np.min(np.abs(1.0 + lv))))
    return d


def nyquist_label(mr: Margins) -> str:
    """The encirclement line of :func:`nyquist_figure`: ``N = .., P = .., Z = ..``, or
    ``marginal: passes through -1`` when :func:`distance_to_minus_one` is below
    :data:`THROUGH_MINUS_ONE` (then no encirclement count exists and ``Z = N + P`` does not
    apply).

    Parameters
    ----------
    mr : Margins
    """
    mr = _check_one(mr)
    d = distance_to_minus_one(mr)
    if d < THROUGH_MINUS_ONE:
        return (f"marginal: passes through -1 (min |1 + L| = {d:.1e}), P = "
                f"{mr.open_loop_rhp_poles}; no encirclement count")
    return (f"N = {mr.nyquist_encirclements} (clockwise), P = {mr.open_loop_rhp_poles}, "
            f"Z = {mr.closed_loop_rhp_poles}; min |1 + L| = {d:.3g}")


def draw_nyquist(ax, mr: Margins, radius: float, color, *, lw=(1.1, 0.8), marker=(10, 1.6),
                 grid_lw=(0.5, 0.4), labels=(None, None)) -> np.ndarray:
    """The Nyquist curve of ``mr`` on ``ax``: ``w > 0`` solid, ``w < 0`` dashed, beyond
    ``|L| = radius`` squeezed into the ring ``(radius, 2 radius)`` (:func:`_compress`), the
    -1 point, the two rings and the axes; returns the squeezed curve.

    Parameters
    ----------
    ax : Axes
    mr : Margins
    radius : float
    color : colour of the curve
    lw, marker, grid_lw : pairs
        Line widths of the two branches, the -1 marker's size and edge width, the rings' and
        the axes' line widths.
    labels : pair of str or None
        Legend labels of the two branches.
    """
    z = _compress(np.asarray(mr.nyquist_response.response), radius)
    ax.plot(z.real, z.imag, lw=lw[0], color=color, label=labels[0])
    ax.plot(z.real, -z.imag, lw=lw[1], ls="--", color=color, label=labels[1])
    ax.plot([-1], [0], marker="+", ms=marker[0], mew=marker[1], color="C3")
    t = np.linspace(0, 2 * np.pi, 200)
    for r in (radius, 2 * radius):
        ax.plot(r * np.cos(t), r * np.sin(t), color="0.8", lw=grid_lw[0])
    ax.axhline(0, color="k", lw=grid_lw[1])
    ax.axvline(0, color="k", lw=grid_lw[1])
    ax.set_aspect("equal", adjustable="datalim")
    return z


def nyquist_figure(mr: Margins, radius: float = 3.0, title: str = "") -> Figure:
    """Nyquist curve of ``L`` along python-control's indented contour, with -1 marked.

    The curve drawn is ``mr.nyquist_response``, the one the encirclement count ``N`` is made
    on: for a discrete loop that is the bilinear image of ``L(z)`` (the same values on the
    unit circle; only the indentation around the cart's poles at ``z = 1`` differs from a
    z-plane contour, which would circle -1 a different number of times).

    Parameters
    ----------
    mr : Margins
    radius : float
        Beyond this magnitude the curve is squeezed into ``(radius, 2 radius)`` (> 0); the
        grey circles mark both.
    title : str
    """
    from plant.validation import check_positive

    mr = _check_one(mr)
    radius = check_positive("radius", radius)
    fig = Figure(figsize=(6.5, 6.0), layout="constrained")
    ax = fig.subplots()
    z = draw_nyquist(ax, mr, radius, "C0", lw=(1.3, 1.0), marker=(14, 2), grid_lw=(0.6, 0.5),
                     labels=("w > 0", "w < 0"))
    n = len(z)
    for i in (n // 4, n // 2, 3 * n // 4):
        if i + 1 < n:
            ax.annotate("", xy=(z[i + 1].real, z[i + 1].imag), xytext=(z[i].real, z[i].imag),
                        arrowprops={"arrowstyle": "->", "color": "C0"})
    name = "L_w" if mr.dt else "L"
    squeeze = f"|{name}| > {radius:g} squeezed into ({radius:g}, {2 * radius:g})"
    ax.set_xlabel(f"Re {name}  ({squeeze})")
    ax.set_ylabel(f"Im {name}  (outer ring = infinity)")
    ax.legend(loc="lower right", fontsize=8)
    ax.text(0.02, 0.98, f"{nyquist_label(mr)}\n{short_verdict(mr)}",
            transform=ax.transAxes, va="top", fontsize=8)
    image = (f"; L_w(s) = L((1 + s dt/2) / (1 - s dt/2)), dt = {mr.dt:g} s" if mr.dt else "")
    fig.suptitle(title or f"Nyquist: {mr.controller}\n(|{name}| > {radius:g} squeezed into the "
                 f"outer ring{image})", fontsize=10)
    return fig


def root_locus_figure(plant, controller, gains=None, derivative_filter=None,
                      title: str = "") -> Figure:
    """Closed-loop poles of ``1 + k L`` as the overall gain ``k`` varies (``k = 1`` marked).

    Parameters
    ----------
    plant : CartPole
    controller : controllers.PID or controllers.LQR
        ``k`` scales the whole controller (all three PID gains together).
    gains : array_like or None
        Values of ``k`` (> 0); default ``logspace(-2, 2, 600)`` plus 1.
    derivative_filter : float or None
        PID only, as in :func:`analysis.linear.stability.margins`.
    title : str
    """
    import control as ct

    loop = loop_transfer_function(plant, controller, derivative_filter)
    k = np.logspace(-2, 2, 600) if gains is None else np.asarray(gains, dtype=float).ravel()
    if k.size == 0 or not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise ValueError("gains must be finite positive values of the overall gain k")
    k = np.unique(np.append(k, 1.0))
    rl = ct.root_locus_map(loop, gains=k)
    loci = np.asarray(rl.loci)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.subplots()
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, lw=1.0, color="C0")
    poles = np.asarray(loop.poles())
    zeros = np.asarray(loop.zeros())
    ax.plot(poles.real, poles.imag, "x", ms=9, mew=2, color="C3", label="open-loop poles")
    if zeros.size:
        ax.plot(zeros.real, zeros.imag, "o", ms=8, mfc="none", mew=1.5, color="C3",
                label="zeros")
    nominal = loci[int(np.argmin(np.abs(k - 1.0)))]
    ax.plot(nominal.real, nominal.imag, "s", ms=7, color="C2", label="k = 1")
    if loop.dt:
        t = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(t), np.sin(t), color="k", lw=0.6)
    else:
        ax.axvline(0, color="k", lw=0.6)
    ax.axhline(0, color="k", lw=0.4)
    finite = np.concatenate([poles, zeros, nominal])
    span = max(1.0, 1.5 * float(np.max(np.abs(finite)))) if finite.size else 10.0
    ax.set_xlim(-span, span * 0.6)
    ax.set_ylim(-span * 0.8, span * 0.8)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(True, alpha=0.3)
    fig.suptitle(title or f"Root locus of 1 + k L, k from {k.min():.3g} to {k.max():.3g}",
                 fontsize=10)
    return fig


def pole_zero_figure(results, labels: Sequence[str] | None = None, title: str = "") -> Figure:
    """Pole-zero map of the closed loops ``T = L / (1 + L)`` of several controllers.

    Continuous loops go in an s-plane panel (symmetric-log real axis, so fast and slow poles
    are both visible), discrete ones in a z-plane panel with the unit circle.

    Parameters
    ----------
    results : Margins or sequence of Margins
    labels : sequence of str or None
        Legend entries (default: the controllers).
    title : str
    """
    results = _check_results(results)
    if labels is not None and len(labels) != len(results):
        raise ValueError(f"labels must have {len(results)} entries, got {len(labels)}")
    groups = [g for g in (("s", [i for i, r in enumerate(results) if not r.dt]),
                          ("z", [i for i, r in enumerate(results) if r.dt])) if g[1]]
    fig = Figure(figsize=(7.5 * len(groups), 6.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(groups), squeeze=False)).ravel()
    for ax, (plane, idx) in zip(axes, groups):
        for i in idx:
            mr = results[i]
            lbl = labels[i] if labels is not None else mr.controller
            p = np.asarray(mr.closed_loop_poles)
            z = np.roots(np.array(mr.loop.num[0][0], dtype=float))
            ax.plot(p.real, p.imag, "x", ms=9, mew=2, color=f"C{i}", label=lbl)
            if z.size:
                ax.plot(z.real, z.imag, "o", ms=8, mfc="none", mew=1.5, color=f"C{i}")
        if plane == "z":
            t = np.linspace(0, 2 * np.pi, 400)
            ax.plot(np.cos(t), np.sin(t), color="k", lw=0.6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("Re z")
        else:
            ax.axvline(0, color="k", lw=0.6)
            ax.set_xscale("symlog", linthresh=1.0)
            ax.set_xlabel("Re s (symmetric log scale beyond |Re| = 1)")
        ax.axhline(0, color="k", lw=0.4)
        ax.set_ylabel(f"Im {plane}")
        ax.set_title(f"{plane}-plane", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or "Closed-loop poles (x) and zeros (o)", fontsize=10)
    return fig


def same_loop(a: Margins, b: Margins) -> bool:
    """Whether two results are of the same loop (equal polynomials and sample time), so
    that their curves coincide.

    Parameters
    ----------
    a, b : Margins
    """
    pa = [np.array(v[0][0], dtype=float) for v in (a.loop.num, a.loop.den)]
    pb = [np.array(v[0][0], dtype=float) for v in (b.loop.num, b.loop.den)]
    return a.dt == b.dt and all(x.shape == y.shape and np.array_equal(x, y)
                                for x, y in zip(pa, pb))


def _distinct(results, labels):
    """``(results, labels)`` with repeated loops drawn once, the label naming the others
    (``"LQR = LQR-fc"``)."""
    keep, names = [], []
    for mr, lbl in zip(results, labels):
        for k, other in enumerate(keep):
            if same_loop(mr, other):
                names[k] += f" = {lbl}"
                break
        else:
            keep.append(mr)
            names.append(lbl)
    return keep, names


def sensitivity_figure(results, labels: Sequence[str] | None = None, title: str = "") -> Figure:
    """``|S|`` and ``|T|`` against frequency, their peaks Ms and Mt marked; a loop given
    twice is drawn once, its label naming both (``"LQR = LQR-fc"``).

    Parameters
    ----------
    results : Margins or sequence of Margins
    labels : sequence of str or None
    title : str
    """
    results = _check_results(results)
    if labels is not None and len(labels) != len(results):
        raise ValueError(f"labels must have {len(results)} entries, got {len(labels)}")
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax_s, ax_t = fig.subplots(2, 1, sharex=True)
    plot_sensitivity(ax_s, ax_t, results, labels)
    fig.suptitle(title or "Sensitivity and complementary sensitivity", fontsize=10)
    return fig


def plot_sensitivity(ax_s, ax_t, results, labels=None, compact: bool = False) -> None:
    """Draw ``|S|`` into ``ax_s`` and ``|T|`` into ``ax_t`` (see :func:`sensitivity_figure`).

    Parameters
    ----------
    ax_s, ax_t : matplotlib.axes.Axes
    results : Margins or sequence of Margins
    labels : sequence of str or None
    compact : bool
        One legend of names only (the peaks are in a table), in columns, for many loops, each
        in its controller's colour (:func:`reports.figures.style.controller_style`); a continuous
        loop solid, a sampled one dashed (dotted beyond 20 ms).
    """
    results = _check_results(results)
    if labels is not None and len(labels) != len(results):
        raise ValueError(f"labels must have {len(results)} entries, got {len(labels)}")
    results, labels = _distinct(results, labels if labels is not None
                                else [r.controller for r in results])
    for i, mr in enumerate(results):
        lbl = labels[i]
        base = lbl.split(" @ ")[0]
        color = controller_style(base.split(" = ")[0])["color"] if compact else f"C{i}"
        ls = "-" if not compact or not mr.dt else ("--" if mr.dt < 0.02 else ":")
        w, lv, _, _ = _freq(mr)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.abs(1.0 / (1.0 + lv))
            t = np.abs(lv / (1.0 + lv))
        s = np.where(np.isfinite(lv), s, 0.0)
        t = np.where(np.isfinite(lv), t, 1.0)
        ax_s.loglog(*envelope(w, s), lw=1.2, color=color, ls=ls,
                    label=lbl if compact else f"{lbl}: Ms = {mr.ms:.3g}")
        ax_t.loglog(*envelope(w, t), lw=1.2, color=color, ls=ls,
                    label=None if compact else f"{lbl}: Mt = {mr.mt:.3g}")
        if math.isfinite(mr.ms_frequency):
            ax_s.plot([mr.ms_frequency], [mr.ms], "o", color=color)
        if math.isfinite(mr.mt_frequency):
            ax_t.plot([mr.mt_frequency], [mr.mt], "o", color=color)
    # the frequencies where |S| and |T| differ from 0 and 1: two decades either side of the
    # crossovers and peaks (a discrete loop's grid reaches far below them, where |S| of a
    # loop with the cart's double pole is rounding noise)
    marks = [w for mr in results for w in (mr.gain_crossover_frequency, mr.ms_frequency,
                                           mr.mt_frequency) if math.isfinite(w) and w > 0]
    if marks:           # ... and not beyond the Nyquist frequency pi/dt of sampled loops
        top = max(math.pi / mr.dt if mr.dt else math.inf for mr in results)
        ax_s.set_xlim(min(marks) / 100.0, min(max(marks) * 100.0, top))
    for ax, name in ((ax_s, "|S| = |1/(1+L)|"), (ax_t, "|T| = |L/(1+L)|")):
        lo, hi = ax.get_ylim()
        ax.set_ylim(max(lo, 1e-3), hi)
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
        if not compact:
            ax.legend(fontsize=7, loc="lower left")
    if compact:
        ax_s.legend(fontsize=6.5, loc="lower right", ncol=2 if len(results) > 5 else 1)
    ax_t.set_xlabel("frequency (rad/s)")


def stability_region_figure(plant, ki_values, kp_range=(-800.0, 50.0), kd_range=(-250.0, 25.0),
                            gain_sets=None, derivative_filter=None, resolution=301,
                            title: str = "", merge: bool = False) -> Figure:
    """Slices of the PID's exact Routh-Hurwitz stability region in the Kp-Kd plane.

    One panel per ``Ki``, or (``merge``) one panel with each slice's boundary drawn in its
    own colour, the gains stable for every ``Ki`` shaded, and every gain set marked in the
    colour of its ``Ki``: slices that hardly differ are then seen to, on one page.

    Parameters
    ----------
    plant : CartPole
    ki_values : sequence of float
        One panel per integral gain.
    kp_range, kd_range : (float, float)
        Axis ranges.
    gain_sets : mapping of str to (kp, ki, kd), or None
        Marked on the panel whose ``Ki`` is nearest (default: the paper's five sets,
        :data:`controllers.pid.PAPER_GAIN_SETS`).
    derivative_filter : float or None
        Filter N of the analysed PID (None: ideal derivative).
    resolution : int
        Grid points per axis (>= 20).
    title : str
    merge : bool
        One panel for all slices.
    """
    ki_values = [float(v) for v in np.atleast_1d(np.asarray(ki_values, dtype=float))]
    if not ki_values or not all(math.isfinite(v) for v in ki_values):
        raise ValueError("ki_values must be a non-empty sequence of finite gains")
    for name, rng in (("kp_range", kp_range), ("kd_range", kd_range)):
        if len(rng) != 2 or not (rng[0] < rng[1]) or not all(map(math.isfinite, rng)):
            raise ValueError(f"{name} must be a pair (low, high) with low < high")
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 20:
        raise ValueError(f"resolution must be an integer >= 20, got {resolution!r}")
    if gain_sets is None:
        gain_sets = PAPER_GAIN_SETS
    kp = np.linspace(*kp_range, resolution)
    kd = np.linspace(*kd_range, resolution)
    KP, KD = np.meshgrid(kp, kd)
    filt = "" if derivative_filter is None else f", derivative filter N = {derivative_filter:g}"
    if merge:
        return _merged_region(plant, ki_values, KP, KD, gain_sets, derivative_filter,
                              title or f"Routh-Hurwitz stability region of the PID on theta "
                                       f"({plant.params.name}{filt})")
    n = len(ki_values)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.3 * cols, 3.9 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, ki in zip(axes, ki_values):
        region = pid_stability_region(plant, KP, np.full_like(KP, ki), KD, derivative_filter)
        ax.contourf(KP, KD, region.astype(float), levels=[0.5, 1.5], colors=["#b8e0b8"])
        if region.any() and not region.all():
            ax.contour(KP, KD, region.astype(float), levels=[0.5], colors="C2",
                       linewidths=1.0)
        points = {}             # gain sets at one point share one label
        for name, (gp, gi, gd) in gain_sets.items():
            nearest = min(ki_values, key=lambda v: abs(v - gi))
            if nearest != ki:
                continue
            ok = bool(pid_stability_region(plant, gp, gi, gd, derivative_filter))
            ax.plot([gp], [gd], "o" if ok else "X", ms=7, color="C0" if ok else "C3")
            points.setdefault((gp, gd), []).append(f"{name} ({gp:g}, {gi:g}, {gd:g})")
        _label_points(ax, points)
        ax.set_title(f"Ki = {ki:g}" + ("" if region.any() else " (no stable gains)"),
                     fontsize=9)
        ax.set_xlabel("Kp")
        ax.set_ylabel("Kd")
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.axis("off")
    fig.suptitle(title or f"Routh-Hurwitz stability region of the PID on theta "
                 f"({plant.params.name}{filt}); green = rod loop stable (the cart's poles at "
                 f"s = 0 stay outside: never internally stable)", fontsize=10)
    return fig


def _label_points(ax, points) -> None:
    """One label per marked point (``{(kp, kd): [lines]}``), placed at the first of four
    corners (above right, below right, above left, below left) where its estimated box
    meets no label placed before (7 pt DejaVu Sans: 0.6 em a character, 1.3 em a line)."""
    scale = ax.figure.dpi / 72.0
    placed = []
    for (gp, gd), names in sorted(points.items()):
        text = "\n".join(names)
        w = 0.6 * 7 * max(len(n) for n in names) * scale
        h = 1.3 * 7 * len(names) * scale
        px, py = ax.transData.transform((gp, gd))
        choice = None
        for dx, dy in ((5, 4), (5, -4), (-5, 4), (-5, -4)):
            x0 = px + dx * scale - (w if dx < 0 else 0)
            y0 = py + dy * scale - (h if dy < 0 else 0)
            box = (x0, y0, x0 + w, y0 + h)
            if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3]
                       for b in placed):
                choice = (dx, dy, box)
                break
        dx, dy, box = choice or (5, 4, (px, py, px + w, py + h))
        placed.append(box)
        ax.annotate(text, (gp, gd), fontsize=7, xytext=(dx, dy), textcoords="offset points",
                    va="bottom" if dy > 0 else "top", ha="left" if dx > 0 else "right")


def _merged_region(plant, ki_values, KP, KD, gain_sets, derivative_filter, title):
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax = fig.subplots()
    regions = [pid_stability_region(plant, KP, np.full_like(KP, ki), KD, derivative_filter)
               for ki in ki_values]
    every = np.logical_and.reduce(regions)
    ax.contourf(KP, KD, every.astype(float), levels=[0.5, 1.5], colors=["#b8e0b8"])
    handles = [Line2D([], [], color="#b8e0b8", lw=8, label="rod loop stable for every Ki shown "
                      "(cart modes 0, 0 outside: not internally stable)")]
    points = {}
    for k, (ki, region) in enumerate(zip(ki_values, regions)):
        color = f"C{k % 10}"
        if region.any() and not region.all():
            ax.contour(KP, KD, region.astype(float), levels=[0.5], colors=color,
                       linewidths=1.2, linestyles="-" if k < 10 else "--")
        share = 100.0 * region.mean()
        handles.append(Line2D([], [], color=color, lw=1.2,
                              label=f"boundary, Ki = {ki:g} ({share:.1f} % of the plane)"))
        for name, (gp, gi, gd) in gain_sets.items():
            if min(ki_values, key=lambda v: abs(v - gi)) != ki:
                continue
            ok = bool(pid_stability_region(plant, gp, gi, gd, derivative_filter))
            ax.plot([gp], [gd], "o" if ok else "X", ms=7, color=color)
            points.setdefault((gp, gd), []).append(f"{name} ({gp:g}, {gi:g}, {gd:g})")
    _label_points(ax, points)
    ax.set_xlabel("Kp")
    ax.set_ylabel("Kd")
    ax.grid(True, alpha=0.3)
    ax.legend(handles=handles, fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------
# the report's margin pages
# ---------------------------------------------------------------------------------------------
#: Columns of :func:`margin_rows`.
MARGIN_HEADER = ("controller", "Ts ms", "GM low", "GM high", "PM deg", "DM ms", "Ms", "Mt",
                 "disk alpha", "disk GM dB", "disk PM deg", "N+P=Z", "outside the loop",
                 "verdict")
#: What the margin table leaves out and when Ms = 1 holds.
MARGIN_NOTE = ("Loop broken at the plant input, linearised about upright. GM = gain margins "
               "(factors), PM phase, DM delay margin; disk margins balanced (skew 0). 'outside "
               "the loop': plant modes the loop does not see (the PID's loop on theta leaves "
               "the cart's two poles at s = 0 uncontrolled, a Jordan pair, so the cart drifts). "
               "'stable' = internally stable: every pole of the full linearised loop, cart "
               "included; the margins are those of the loop at the plant input. Ms = 1 only "
               "for a loop of relative degree 1 (state feedback, or an ideal derivative) with "
               "a perfect measurement: a derivative filter, sampling, delay or an estimator "
               "raise it.")


def _cell(v, fmt="{:.3g}") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return {math.inf: "inf", -math.inf: "-inf"}.get(v) or fmt.format(v)


def _outside(mr: Margins) -> str:
    modes = np.asarray(mr.uncontrolled_modes)
    if not modes.size:
        return "none"
    if np.all(np.isclose(modes, 1.0 if mr.dt else 0.0)):
        return f"cart: {modes.size} at {'z = 1' if mr.dt else 's = 0'}"
    return f"{modes.size} modes"


def _nyquist_cell(mr: Margins) -> str:
    if mr.consistent is None:
        return "n/a"
    return (f"{mr.nyquist_encirclements}+{mr.open_loop_rhp_poles}"
            f"{'=' if mr.consistent else '!='}{mr.closed_loop_rhp_poles}")


def margin_rows(named) -> list[tuple[str, ...]]:
    """One row of strings per ``(name, Margins)`` (columns :data:`MARGIN_HEADER`); a loop
    equal to an earlier one says so in its verdict (``"stable (= LQR)"``).

    Parameters
    ----------
    named : sequence of (str, Margins)
    """
    rows = []
    seen = []
    for name, mr in named:
        mr = _check_one(mr)
        twin = next((n for n, m in seen if same_loop(m, mr)), None)
        seen.append((name, mr))
        if distance_to_minus_one(mr) < THROUGH_MINUS_ONE:
            verdict = "marginal: passes through -1"
        else:
            verdict = short_verdict(mr)
        if twin is not None:
            verdict += f" (= {twin})"
        rows.append((name, _cell(mr.dt * 1e3, "{:g}") if mr.dt else "cont.",
                     _cell(mr.gain_margins[0]), _cell(mr.gain_margins[1]),
                     _cell(mr.phase_margin, "{:.1f}"), _cell(mr.delay_margin * 1e3, "{:.1f}"),
                     _cell(mr.ms, "{:.3f}"), _cell(mr.mt, "{:.3f}"),
                     _cell(mr.disk_margin, "{:.3f}"), _cell(mr.disk_gain_margin_db, "{:.2f}"),
                     _cell(mr.disk_phase_margin, "{:.1f}"), _nyquist_cell(mr),
                     _outside(mr), verdict))
    return rows

