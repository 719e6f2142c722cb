"""The report's margins summary page and its appendix of Bode and Nyquist small multiples.

:func:`margins_summary_page` is one page for the main part: per controller its sample time,
both gain margins, the phase and delay margins, ``Ms`` and ``Mt``, the Nyquist check and the
internal-stability verdict (every pole of the full linearised loop, the cart's included:
:attr:`analysis.linear.stability.Margins.stable`), with ``|S|`` and ``|T|`` of the loops under it.
:func:`margin_appendix_pages` draws the Bode and Nyquist curves of every distinct loop as small
multiples on two pages. Each controller keeps its :func:`reports.figures.style.controller_style`.
"""
from __future__ import annotations

import math

import numpy as np

from analysis.linear.stability import Margins, short_verdict

from reports.figures.plots import envelope
from reports.figures.margins import (_distinct, draw_nyquist, _freq, _nyquist_cell, nyquist_label,
                             plot_sensitivity)
from reports.figures.style import controller_style

__all__ = ["margins_summary_page", "margin_appendix_pages", "SUMMARY_HEADER", "SUMMARY_NOTE",
           "MARGINS_NOTE", "summary_rows"]

#: Columns of :func:`summary_rows`.
SUMMARY_HEADER = ("controller", "Ts ms", "GM low", "GM high", "PM deg", "DM ms", "Ms", "Mt",
                  "N+P=Z", "internal stability")
#: What the summary page's numbers are.
_COLUMNS = ("loop broken at the plant input. GM gain margins (factors), PM phase margin, DM "
            "delay margin = min (PM mod 360) / w over the crossovers. 'stable' = internally "
            "stable: every pole of the full loop")
#: The summary's note on any plant (a mechanism's report).
MARGINS_NOTE = ("Each controller as the sampled law it runs, linearised about the plant's "
                f"target, {_COLUMNS} included.")
#: The summary's note on the cart-pole: the columns, and what its PID loops leave out.
SUMMARY_NOTE = ("Each controller as the sampled law it runs, linearised about upright, "
                f"{_COLUMNS}, cart included. PD and PID on theta leave the cart's double pole "
                "z = 1 (a Jordan pair) outside their loop: the rod loop has margins, the cart "
                "drifts. P: undamped, its hold makes it unstable (as simulated).")


def _check_named(named):
    items = list(named.items()) if hasattr(named, "items") else list(named)
    if not items:
        raise ValueError("named must hold at least one (name, Margins or reason)")
    for entry in items:
        if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], str)
                and isinstance(entry[1], (Margins, str))):
            raise TypeError("named must be a mapping or pairs name -> Margins (or a one-line "
                            "reason why there is none)")
    return items


def _cell(v, fmt="{:.3g}"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return {math.inf: "inf", -math.inf: "-inf"}.get(v) or fmt.format(v)


def summary_rows(named) -> list:
    """One row of strings per controller (columns :data:`SUMMARY_HEADER`); a controller
    without a linear loop gets ``n/a`` and its reason in the verdict column.

    Parameters
    ----------
    named : Mapping[str, Margins or str] or sequence of (str, Margins or str)
        E.g. :func:`analysis.linear.stability.sampled_margins`.
    """
    rows = []
    for name, mr in _check_named(named):
        if isinstance(mr, str):
            rows.append((name,) + ("n/a",) * 8 + (mr,))
            continue
        rows.append((name, _cell(mr.dt * 1e3, "{:g}") if mr.dt else "cont.",
                     _cell(mr.gain_margins[0]), _cell(mr.gain_margins[1]),
                     _cell(mr.phase_margin, "{:.1f}"), _cell(mr.delay_margin * 1e3, "{:.1f}"),
                     _cell(mr.ms, "{:.2f}"), _cell(mr.mt, "{:.2f}"), _nyquist_cell(mr),
                     short_verdict(mr)))
    return rows


def margins_summary_page(named, title: str = "Margins, |S|, |T| and internal stability",
                         note: str = SUMMARY_NOTE):
    """One page: the margins table of :func:`summary_rows` and ``|S|``, ``|T|`` of every loop
    that is stable at the plant input.

    Parameters
    ----------
    named : Mapping[str, Margins or str] or sequence of (str, Margins or str)
    title : str
    note : str
        The page's note under the title (default: the cart-pole's, :data:`SUMMARY_NOTE`;
        :data:`MARGINS_NOTE` says what the columns are on any plant).

    Returns
    -------
    matplotlib.figure.Figure
        Of :data:`reports.document.layout.PAGE_SIZE`.
    """
    from reports.document.layout import (MARGIN, PAGE_SIZE, TABLE_FONT, draw_table, page_figure,
                                         table_height)

    items = _check_named(named)
    rows = summary_rows(items)
    fig = page_figure(title, note)
    W, H = PAGE_SIZE
    top = H - MARGIN - 1.2
    need = table_height(SUMMARY_HEADER, rows, TABLE_FONT)
    drawn = draw_table(fig, SUMMARY_HEADER, rows, top, bottom=max(H / 2, top - need - 0.1))
    if drawn < len(rows):
        raise ValueError(f"named: {len(rows)} controllers do not fit one summary page")
    low = top - need - 0.15
    loops = [(n, m) for n, m in items if isinstance(m, Margins) and m.loop_stable]
    if loops:
        gap = 0.5
        plot_h = (low - gap - MARGIN - 0.35) / 2
        rect = [MARGIN / W + 0.07, (MARGIN + 0.35 + plot_h) / H, 1 - 2 * MARGIN / W - 0.07,
                (plot_h - 0.25) / H]
        ax_s = fig.add_axes(rect)
        rect[1] = (MARGIN + 0.35) / H
        ax_t = fig.add_axes(rect, sharex=ax_s)
        plot_sensitivity(ax_s, ax_t, [m for _, m in loops], [n for n, _ in loops],
                         compact=True)
        for ax in (ax_s, ax_t):
            ax.tick_params(labelsize=7)
            ax.yaxis.label.set_size(8)
        ax_s.tick_params(labelbottom=False)
        ax_s.set_title("|S| and |T| of the loops stable at the plant input (dots: Ms, Mt); "
                       "a loop repeated is drawn once, its label naming both", fontsize=8.5)
    return fig


def _grid(fig, n, top, bottom, cols=2):
    from reports.document.layout import MARGIN, PAGE_SIZE

    W, H = PAGE_SIZE
    rows = max(1, math.ceil(n / cols))
    h = (top - bottom) / rows
    w = (W - 2 * MARGIN - 0.3) / cols
    return [((MARGIN + 0.55 + (k % cols) * w) / W, (top - (k // cols + 1) * h + 0.45) / H,
             (w - 0.75) / W, (h - 0.75) / H) for k in range(n)]


def _bode_panel(fig, rect, name, mr):
    x0, y0, w, h = rect
    ax_m = fig.add_axes([x0, y0 + h * 0.52, w, h * 0.48])
    ax_p = fig.add_axes([x0, y0, w, h * 0.48], sharex=ax_m)
    wv, lv, _, _ = _freq(mr)
    # two decades below the lowest crossing: further down a sampled loop with the cart's
    # double pole at z = 1 is rounding noise
    marks = [w for w, _ in tuple(mr.gain_crossovers) + tuple(mr.phase_crossovers)
             if 0 < w < math.inf]
    lo = min(marks) / 100.0 if marks else wv[0]
    ok = np.isfinite(lv) & (np.abs(lv) > 0) & (wv >= lo)
    wv, lv = wv[ok], lv[ok]
    colour = controller_style(name.split(" = ")[0])
    with np.errstate(divide="ignore"):
        ax_m.semilogx(*envelope(wv, 20 * np.log10(np.abs(lv))), lw=1.1, **colour)
    phase = np.degrees(np.unwrap(np.angle(lv)))
    if mr.gain_crossovers:
        i = int(np.argmin(np.abs(wv - mr.gain_crossovers[0][0])))
        phase -= 360.0 * round((phase[i] + 180.0 - mr.gain_crossovers[0][1]) / 360.0)
    ax_p.semilogx(*envelope(wv, phase), lw=1.1, **colour)
    ax_m.axhline(0.0, color="k", lw=0.6)
    for k in range(-3, 3):
        if phase.min() - 30 <= -180 + 360 * k <= phase.max() + 30:
            ax_p.axhline(-180 + 360 * k, color="k", lw=0.5, ls=":")
    if math.isfinite(mr.gain_crossover_frequency):
        for ax in (ax_m, ax_p):
            ax.axvline(mr.gain_crossover_frequency, color="0.5", lw=0.6, ls="--")
    if mr.dt:
        for ax in (ax_m, ax_p):
            ax.axvline(math.pi / mr.dt, color="k", lw=0.6, ls="--")
    gm = "/".join(_cell(v) for v in mr.gain_margins)
    ax_m.set_title(f"{name}: GM {gm}, PM {_cell(mr.phase_margin, '{:.1f}')} deg",
                   fontsize=7.5)
    ax_m.set_ylabel("|L| dB", fontsize=7)
    ax_p.set_ylabel("phase deg", fontsize=7)
    ax_p.set_xlabel("rad/s", fontsize=7)
    ax_m.tick_params(labelsize=6.5, labelbottom=False)
    ax_p.tick_params(labelsize=6.5)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)


def _nyquist_panel(fig, rect, name, mr, radius=3.0):
    ax = fig.add_axes(rect)
    draw_nyquist(ax, mr, radius, controller_style(name.split(" = ")[0])["color"])
    ax.set_title(name, fontsize=7.5)
    ax.text(0.02, 0.02, f"{nyquist_label(mr).split(';')[0]}\n{short_verdict(mr)}",
            transform=ax.transAxes, fontsize=6.5, va="bottom")
    ax.tick_params(labelsize=6.5)


def margin_appendix_pages(named, radius: float = 3.0) -> list:
    """The Bode and Nyquist curves of every distinct loop, as two pages of small multiples
    (a loop repeated is drawn once, its title naming both: ``"LQR = LQR-fc"``).

    Parameters
    ----------
    named : Mapping[str, Margins or str] or sequence of (str, Margins or str)
        Controllers without a linear loop (a reason instead of Margins) are left out.
    radius : float
        Nyquist panels: beyond this ``|L|`` the curve is squeezed into the outer ring.

    Returns
    -------
    list of matplotlib.figure.Figure
        ``[Bode page, Nyquist page]`` (empty when no controller has a linear loop); at most 10
        loops per page.
    """
    from plant.validation import check_positive

    from reports.document.layout import MARGIN, PAGE_SIZE, page_figure

    radius = check_positive("radius", radius)
    items = [(n, m) for n, m in _check_named(named) if isinstance(m, Margins)]
    if not items:
        return []
    loops, names = _distinct([m for _, m in items], [n for n, _ in items])
    if len(loops) > 10:
        raise ValueError(f"named: {len(loops)} distinct loops do not fit two pages (at most "
                         "10)")
    _, H = PAGE_SIZE
    top, bottom = H - MARGIN - 0.9, MARGIN
    bode = page_figure("Appendix: Bode plots of the loops at the plant input",
                       "|L| and its phase; dashed grey: the gain crossover, dashed black: the "
                       "Nyquist frequency of a sampled loop, dotted: -180 deg (mod 360).")
    for rect, name, mr in zip(_grid(bode, len(loops), top, bottom), names, loops):
        _bode_panel(bode, rect, name, mr)
    nyq = page_figure("Appendix: Nyquist curves of the loops at the plant input",
                      f"Solid w > 0, dashed w < 0; + = -1; |L| > {radius:g} squeezed into the "
                      f"outer ring (infinity); a sampled loop drawn as its bilinear image, on "
                      "which the count N is made. N clockwise, P open-loop unstable poles, Z "
                      "closed-loop ones (of the loop; the cart's free modes are not in it).")
    for rect, name, mr in zip(_grid(nyq, len(loops), top, bottom), names, loops):
        _nyquist_panel(nyq, rect, name, mr, radius)
    return [bode, nyq]
