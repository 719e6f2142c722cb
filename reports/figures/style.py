"""One look per controller: the colour and line style every figure of the report draws it with.

A standard controller keeps its colour on every page (:data:`COLOURS`); a controller family
keeps its line style (PIDs solid, LQR/LQG dashed, MPCs dash-dot, swing-up dotted), so a reader
who has learnt one legend reads every figure. A name outside the line-up (a user's controller,
a named variant such as ``"MPC @ 20 Hz"`` or ``"LQR + KF"``) takes its base name's colour with
a lighter shade where it has one, else a colour of :data:`SPARE` chosen from the name, stable
from run to run (no colour is drawn from the order of a legend).
"""
from __future__ import annotations

import zlib

__all__ = ["COLOURS", "SPARE", "controller_style", "family"]

#: Colour of each standard controller (no two share one).
COLOURS = {
    "P": "#9e9e9e", "PD": "#6d4c41", "PID": "#2e7d32", "PID-RMSE": "#66bb6a",
    "PID-MAE": "#00897b", "PID-best": "#827717",
    "LQR": "#1565c0", "LQR-fc": "#42a5f5", "LQG": "#5e35b1", "LQG-fc": "#9575cd",
    "MPC": "#c62828", "MPC-track": "#ef6c00", "MPC-EKF": "#ad1457", "MPC-swingup": "#f06292",
    "SwingUp": "#000000", "SwingUp-EKF": "#546e7a",
}
#: Colours for names outside the line-up, none of them in :data:`COLOURS`.
SPARE = ("#fbc02d", "#26c6da", "#8d6e63", "#d81b60", "#7cb342", "#3949ab", "#ff7043",
         "#00acc1", "#c0ca33", "#5c6bc0")

_STYLES = {"pid": "-", "lqr": "--", "mpc": "-.", "swingup": ":", "other": (0, (5, 1, 1, 1))}


def family(name: str) -> str:
    """The family of a controller name: ``"pid"``, ``"lqr"`` (LQR and LQG), ``"mpc"``,
    ``"swingup"`` or ``"other"``.

    Parameters
    ----------
    name : str
    """
    base = _base(name)
    if base in ("P", "PD") or base.startswith("PID"):
        return "pid"
    if base.startswith(("LQR", "LQG")):
        return "lqr"
    if base.startswith("MPC"):
        return "mpc"
    if base.startswith("SwingUp"):
        return "swingup"
    return "other"


def _base(name: str) -> str:
    """The line-up name a variant is written from ("LQR + KF" -> "LQR", "MPC @ 20 Hz" ->
    "MPC")."""
    for sep in (" + ", " @ ", " (", " = "):
        if sep in name:
            name = name.split(sep, 1)[0]
    return name.strip()


def _lighter(colour: str, share: float = 0.45) -> str:
    r, g, b = (int(colour[i:i + 2], 16) for i in (1, 3, 5))
    mix = (round(c + (255 - c) * share) for c in (r, g, b))
    return "#" + "".join(f"{c:02x}" for c in mix)


def controller_style(name: str) -> dict:
    """Keyword arguments for ``Axes.plot`` that draw controller ``name``: ``color`` and
    ``ls``.

    Parameters
    ----------
    name : str
        A standard name, a variant of one ("LQR + KF", "MPC @ 20 Hz") or any other label.

    Returns
    -------
    dict
        ``{"color": ..., "ls": ...}``; the same for the same name in every call and process.
    """
    if not isinstance(name, str):
        raise TypeError(f"name must be a str, got {type(name).__name__}")
    colour = COLOURS.get(name)
    if colour is None:
        base = _base(name)
        colour = (_lighter(COLOURS[base]) if base in COLOURS
                  else SPARE[zlib.crc32(name.encode()) % len(SPARE)])
    return {"color": colour, "ls": _STYLES[family(name)]}
