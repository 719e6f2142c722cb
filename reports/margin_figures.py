"""Figures of the stability analysis, as pure functions (data in, ``Figure`` out).

Bode with the margins marked, Nyquist with the -1 point and the encirclement count, the root
locus of the PID loop against an overall gain, the pole-zero map of closed loops, ``|S|`` and
``|T|``, and slices of the PID's Routh-Hurwitz stability region in the Kp-Kd plane. Nothing
touches pyplot's global state: figures are :class:`matplotlib.figure.Figure` objects for the
Agg canvas, saved by the caller (atomically).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from analysis.loops import loop_transfer_function
from analysis.routh import pid_stability_region
from analysis.stability import Margins, frequency_grid
from controllers.pid import PAPER_GAIN_SETS

__all__ = ["bode_figure", "nyquist_figure", "root_locus_figure", "pole_zero_figure",
           "sensitivity_figure", "stability_region_figure"]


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
    ax_m.semilogx(w, mag_db, lw=1.3)
    ax_m.axhline(0.0, color="k", lw=0.7)
    ax_p.semilogx(w, phase, lw=1.3)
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
            ax_m.text(w_k, db / 2, f" {lbl} {k:.3g} ({20 * math.log10(k):.1f} dB)",
                      color="C3", fontsize=8)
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
    z = _compress(np.asarray(mr.nyquist_response.response), radius)
    fig = Figure(figsize=(6.5, 6.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(z.real, z.imag, lw=1.3, color="C0", label="w > 0")
    ax.plot(z.real, -z.imag, lw=1.0, ls="--", color="C0", label="w < 0")
    n = len(z)
    for i in (n // 4, n // 2, 3 * n // 4):
        if i + 1 < n:
            ax.annotate("", xy=(z[i + 1].real, z[i + 1].imag), xytext=(z[i].real, z[i].imag),
                        arrowprops={"arrowstyle": "->", "color": "C0"})
    ax.plot([-1], [0], marker="+", ms=14, mew=2, color="C3")
    t = np.linspace(0, 2 * np.pi, 200)
    for r in (radius, 2 * radius):
        ax.plot(r * np.cos(t), r * np.sin(t), color="0.8", lw=0.6)
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_aspect("equal", adjustable="datalim")
    name = "L_w" if mr.dt else "L"
    ax.set_xlabel(f"Re {name}")
    ax.set_ylabel(f"Im {name}")
    ax.legend(loc="lower right", fontsize=8)
    ax.text(0.02, 0.98,
            f"N = {mr.nyquist_encirclements} (clockwise), P = {mr.open_loop_rhp_poles}, "
            f"Z = {mr.closed_loop_rhp_poles}\n{mr.verdict.split(';')[0]}",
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
        PID only, as in :func:`analysis.stability.margins`.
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


def sensitivity_figure(results, labels: Sequence[str] | None = None, title: str = "") -> Figure:
    """``|S|`` and ``|T|`` against frequency, their peaks Ms and Mt marked.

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
    for i, mr in enumerate(results):
        lbl = labels[i] if labels is not None else mr.controller
        w, lv, _, _ = _freq(mr)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.abs(1.0 / (1.0 + lv))
            t = np.abs(lv / (1.0 + lv))
        s = np.where(np.isfinite(lv), s, 0.0)
        t = np.where(np.isfinite(lv), t, 1.0)
        ax_s.loglog(w, s, lw=1.2, color=f"C{i}", label=f"{lbl}: Ms = {mr.ms:.3g}")
        ax_t.loglog(w, t, lw=1.2, color=f"C{i}", label=f"{lbl}: Mt = {mr.mt:.3g}")
        if math.isfinite(mr.ms_frequency):
            ax_s.plot([mr.ms_frequency], [mr.ms], "o", color=f"C{i}")
        if math.isfinite(mr.mt_frequency):
            ax_t.plot([mr.mt_frequency], [mr.mt], "o", color=f"C{i}")
    for ax, name in ((ax_s, "|S| = |1/(1+L)|"), (ax_t, "|T| = |L/(1+L)|")):
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    ax_t.set_xlabel("frequency (rad/s)")
    fig.suptitle(title or "Sensitivity and complementary sensitivity", fontsize=10)
    return fig


def stability_region_figure(plant, ki_values, kp_range=(-800.0, 50.0), kd_range=(-250.0, 25.0),
                            gain_sets=None, derivative_filter=None, resolution=301,
                            title: str = "") -> Figure:
    """Slices of the PID's exact Routh-Hurwitz stability region in the Kp-Kd plane.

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
        for name, (gp, gi, gd) in gain_sets.items():
            nearest = min(ki_values, key=lambda v: abs(v - gi))
            if nearest != ki:
                continue
            ok = bool(pid_stability_region(plant, gp, gi, gd, derivative_filter))
            ax.plot([gp], [gd], "o" if ok else "X", ms=7, color="C0" if ok else "C3")
            ax.annotate(f"{name}\n({gp:g}, {gi:g}, {gd:g})", (gp, gd), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_title(f"Ki = {ki:g}" + ("" if region.any() else " (no stable gains)"),
                     fontsize=9)
        ax.set_xlabel("Kp")
        ax.set_ylabel("Kd")
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.axis("off")
    filt = "" if derivative_filter is None else f", derivative filter N = {derivative_filter:g}"
    fig.suptitle(title or f"Routh-Hurwitz stability region of the PID on theta "
                 f"({plant.params.name}{filt}); green = stable", fontsize=10)
    return fig
