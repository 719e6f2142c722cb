"""Animations of runs: :func:`animate` writes a GIF (Pillow) or an MP4 (ffmpeg) of one or more
trajectories, one panel per run side by side on one time base.

A run of a :class:`plant.Mechanism` (``plant=`` the mechanism) is drawn from its geometry:
:class:`plant.render.LinkCanvas` joins the points of :meth:`plant.Mechanism.link_points` by
its links, the base a cart on its rail when the mechanism has a position coordinate (else a
fixed pivot), the input an arrow under it; the view spans the links' reach and follows a
base that travels.

Each cart-pole panel is :class:`plant.render.CartPoleCanvas`'s picture (the cart, the rod,
the track limits, the force as an arrow; the same frames as the Gymnasium env's
``render()``) under a strip with the run's label and the time stamp. All panels share one
scale (and one force scale, the largest |u| of all runs), so the runs compare at a glance:
the view spans at most +-4 rod lengths (or the track), and follows a cart that goes further,
the rail's tick marks showing where it is. A run that ended early keeps its last picture
and says why.

Frames: ``n = round(duration * fps / speed)`` of them (at least 1), frame ``i`` showing the
runs at ``t_i = i * speed / fps`` (the state of the nearest plant step), where ``duration``
is the longest run's. A 1 ms trajectory is thus downsampled to ``fps / speed`` pictures per
simulated second. GIF frame times are whole centiseconds (the format's unit), so ``fps``
should divide 100 (10, 20, 25, 50) for the playback to keep time.

Size: a GIF stays under :data:`GIF_BYTES_PER_PANEL_FRAME` (4 kB) per panel and frame at the
default panel size, e.g. under 1.3 MB for the README's 8 s two-panel swing-up at 20 fps
(docs/animation.md states the committed file's size); :data:`MAX_FRAMES` bounds the count.

Files are written atomically (:func:`plant.storage.atomic_writer`: a temporary file in
the target folder, then a rename, with the user's umask); Ctrl-C leaves no partial file.
"""
from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from analysis.evaluation.trajectory import Trajectory
from plant.storage import atomic_writer
from plant import PRESETS
from plant.mechanisms.lagrangian import Mechanism
from plant.render import COLORS, CartPoleCanvas, LinkCanvas
from plant.validation import check_int, check_positive, check_real
from plant.model import check_plant

__all__ = ["animate", "render_frames", "frame_times", "Animation", "FORMATS", "MAX_FRAMES",
           "GIF_BYTES_PER_PANEL_FRAME"]

#: Output formats by file suffix.
FORMATS = (".gif", ".mp4")
#: Most frames one animation may have.
MAX_FRAMES = 20_000
#: Playback frame rates accepted (frames per s): a GIF stores a frame's delay in whole
#: centiseconds up to 65 535, so below 0.1 fps it cannot hold the delay as asked.
MIN_FPS, MAX_FPS = 0.1, 100.0
#: Documented GIF size bound per panel and frame at the default panel size (bytes).
GIF_BYTES_PER_PANEL_FRAME = 4096
#: Height of the text strip above each panel (pixels).
HEADER = 22
_GAP = 2
#: Text colours: labels, time stamps, the reason a run stopped.
TEXT, STAMP, STOPPED = (0, 0, 0), (60, 60, 60), (200, 30, 30)


@dataclass(frozen=True)
class Animation:
    """What :func:`animate` wrote.

    Attributes
    ----------
    path : Path
        The file.
    frames : int
        Number of frames.
    fps : float
        Frames per second of playback.
    speed : float
        Simulated seconds per second of playback.
    width, height : int
        Frame size in pixels.
    bytes : int
        File size.
    """

    path: Path
    frames: int
    fps: float
    speed: float
    width: int
    height: int
    bytes: int


def frame_times(duration: float, fps: float = 20.0, speed: float = 1.0) -> np.ndarray:
    """The simulated times shown: ``i * speed / fps`` for ``i < round(duration fps / speed)``.

    Parameters
    ----------
    duration : float
        Simulated time to show (s), > 0.
    fps : float
        Frames per second of playback, in [:data:`MIN_FPS`, :data:`MAX_FPS`].
    speed : float
        Playback speed (simulated s per s), > 0: 0.5 is slow motion.
    """
    duration = check_positive("duration", duration)
    fps = check_real("fps", fps, low=MIN_FPS, high=MAX_FPS)
    speed = check_real("speed", speed, low=0.0, low_open=True, high=1e6)
    n = duration * fps / speed
    if not n <= MAX_FRAMES:
        raise ValueError(f"duration x fps / speed = {n:.4g} frames is more than "
                         f"{MAX_FRAMES}; lower fps or raise speed")
    return np.arange(max(1, int(round(n)))) * (speed / fps)


def _runs(trajectories, labels) -> tuple[list, list]:
    if isinstance(trajectories, Trajectory):
        trajectories = [trajectories]
    if isinstance(trajectories, Mapping):
        labels = list(trajectories) if labels is None else labels
        trajectories = list(trajectories.values())
    trajs = list(trajectories)
    if not trajs or not all(isinstance(t, Trajectory) for t in trajs):
        raise TypeError("trajectories must be a Trajectory, a non-empty sequence of them or "
                        "a mapping label -> Trajectory")
    if len(trajs) > 8:
        raise ValueError(f"trajectories: at most 8 panels side by side, got {len(trajs)}")
    if labels is None:
        labels = [str(t.meta.get("controller", f"run {i + 1}"))[:40]
                  for i, t in enumerate(trajs)]
    labels = [str(lb) for lb in labels]
    if len(labels) != len(trajs):
        raise ValueError(f"labels must have one entry per trajectory ({len(trajs)}), got "
                         f"{len(labels)}")
    return trajs, labels


def _rod_length(plant, trajs) -> float:
    if plant is not None:
        return check_plant(plant, params=True).params.l
    name = str(trajs[0].meta.get("plant", "paper")).lower()
    return PRESETS[name].l if name in PRESETS else PRESETS["paper"].l


def _link_canvas(mech, trajs, track, w, h, force_scale) -> tuple:
    """``(canvas, height, picture)`` for runs of a mechanism: a :class:`LinkCanvas` whose
    span covers the links' reach about the base's travel (at most 4 reaches: a base beyond
    is followed), and ``picture(s, force, center)`` drawing a state's link points."""
    for i, tr in enumerate(trajs):
        if tr.s.shape[1] != mech.n_states:
            raise ValueError(f"plant: run {i + 1} has {tr.s.shape[1]} states, the "
                             f"{mech.name} mechanism {mech.n_states}; animate runs of it")
    base = mech.link_points(mech.target)
    reach = float(np.sum(np.hypot(*np.diff(base, axis=0).T))) or 1.0
    cart = bool(mech.positions)
    travel = 0.0
    if cart:
        col = mech.state_index(mech.positions[0])
        for tr in trajs:
            ends = (tr.s[0], tr.s[-1], tr.s[int(np.argmax(np.abs(tr.s[:, col])))])
            travel = max(travel, *(abs(float(mech.link_points(s)[0, 0])) for s in ends))
    span = min(max(travel + 1.2 * reach, 1.5 * reach), 4.0 * reach)
    if track is not None and cart:
        span = max(span, 1.15 * track)
    if h is None:                          # the links upright and hanging
        h = min(2048, max(48, int(math.ceil(2.0 * 1.2 * reach * w / (2.0 * span)))))
    h = check_int("panel_size[1]", h, 48, 2048)
    canvas = LinkCanvas(w, h, half_span=span, reach=reach, cart=cart,
                        track=track if cart else None, force_scale=force_scale)

    def picture(s, force, center=None):
        return canvas.draw(mech.link_points(s), force, center=center)

    return canvas, h, picture


def _panel_size(panel_size) -> tuple:
    """``(width, height or None)`` checked: a pair, the width in 64..2048 pixels, the height
    ``None`` or in 48..2048."""
    if isinstance(panel_size, (str, bytes)) or not hasattr(panel_size, "__len__") or \
            len(panel_size) != 2:
        raise TypeError(f"panel_size must be a pair (width, height or None) in pixels, got "
                        f"{panel_size!r}")
    w = check_int("panel_size[0]", panel_size[0], 64, 2048)
    h = None if panel_size[1] is None else check_int("panel_size[1]", panel_size[1], 48, 2048)
    return w, h


def _font(size=13):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):         # an old Pillow, or one without FreeType
        return ImageFont.load_default()


def _fit(draw, text, font, width):
    """``text`` cut (with an ellipsis) to ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "...", font=font) > width:
        text = text[:-1]
    return text + "..."


def render_frames(trajectories, *, fps: float = 20.0, speed: float = 1.0, labels=None,
                  plant=None, track: float | None = None, panel_size=(320, None)):
    """The animation's frames, one RGB array ``(height, width, 3)`` uint8 at a time.

    Parameters
    ----------
    trajectories : Trajectory, sequence of Trajectory or mapping label -> Trajectory
        The runs, one panel each (at most 8).
    fps, speed : float
        See :func:`frame_times`.
    labels : sequence of str or None
        Panel titles (default: the mapping's keys, or each run's controller).
    plant : CartPole, PlantParams, Mechanism or None
        Sizes the rod (default: the preset named in the first run's ``meta["plant"]``); a
        :class:`plant.Mechanism` draws its links from its geometry (every run must be of
        it: as many states as it has).
    track : float or None
        Draw the track limits at ``+-track`` (m).
    panel_size : (int, int or None)
        Width and height of one panel's picture (pixels, without the text strip); a height
        of ``None`` fits the rod upright and hanging at the panel's scale.

    Yields
    ------
    ndarray
        The frames, in order.
    """
    trajs, labels = _runs(trajectories, labels)
    if track is not None:
        track = check_positive("track", track)
    w, h = _panel_size(panel_size)
    duration = max(float(t.t[-1]) for t in trajs)
    times = frame_times(duration if duration > 0 else 1.0 / fps, fps, speed)
    peak = max((float(np.max(np.abs(t.u))) for t in trajs if t.u.size), default=1.0)
    if isinstance(plant, Mechanism):
        canvas, h, picture = _link_canvas(plant, trajs, track, w, h, max(peak, 1e-9))
    else:
        l = _rod_length(plant, trajs)
        reach = max(float(np.max(np.abs(t.s[:, 0]))) for t in trajs) + 1.3 * l
        span = min(max(reach, 2.5 * l), 4.0 * l)       # a cart beyond: the view follows it
        if track is not None:
            span = max(span, 1.15 * track)
        if h is None:                          # the rod, upright and hanging, and the arrow
            h = min(2048, max(48, int(math.ceil(2.0 * 1.3 * l * w / (2.0 * span)))))
        h = check_int("panel_size[1]", h, 48, 2048)
        canvas = CartPoleCanvas(w, h, half_span=span, rod_length=l, track=track,
                                force_scale=max(peak, 1e-9))
        picture = canvas.draw
    from PIL import Image, ImageDraw

    font = _font()
    n = len(trajs)
    width = n * w + (n - 1) * _GAP
    width += width % 2                     # even sizes (what MP4 encoders need)
    height = HEADER + h + (HEADER + h) % 2
    step = speed / fps
    decimals = max(1, min(4, math.ceil(-math.log10(step) - 1e-9))) if step < 1 else 1
    for t in times:
        frame = np.full((height, width, 3), 255, dtype=np.uint8)
        ended = []
        for j, tr in enumerate(trajs):
            k = min(int(round(t / tr.dt)), tr.u.size)
            force = float(tr.u[min(k, tr.u.size - 1)]) if tr.u.size else 0.0
            x0 = j * (w + _GAP)
            frame[HEADER:HEADER + h, x0:x0 + w] = picture(tr.s[k], force, center=None)
            if j:
                frame[:, x0 - _GAP:x0] = 180
            ended.append(t > tr.t[-1] + 0.5 * tr.dt and not tr.success)
        img = Image.fromarray(frame)
        draw = ImageDraw.Draw(img)
        stamp = f"t = {t:.{decimals}f} s"
        for j, (tr, label) in enumerate(zip(trajs, labels)):
            x0 = j * (w + _GAP)
            sw = draw.textlength(stamp, font=font)
            draw.text((x0 + 4, 4), _fit(draw, label, font, w - sw - 16), fill=TEXT, font=font)
            draw.text((x0 + w - 4 - sw, 4), stamp, fill=STAMP, font=font)
            if ended[j]:
                draw.text((x0 + 4, HEADER + 2), _fit(draw, tr.message, font, w - 8),
                          fill=STOPPED, font=font)
        yield np.asarray(img)


def animate(trajectories, out, *, fps: float = 20.0, speed: float = 1.0, labels=None,
            plant=None, track: float | None = None, panel_size=(320, None)) -> Animation:
    """Write an animation of ``trajectories`` to ``out`` (``.gif``, or ``.mp4`` with ffmpeg).

    Parameters
    ----------
    trajectories : Trajectory, sequence of Trajectory or mapping label -> Trajectory
        The runs, one panel each, side by side on one time base.
    out : str or Path
        The file; its suffix picks the format (:data:`FORMATS`).
    fps : float
        Frames per second of playback, in [:data:`MIN_FPS`, :data:`MAX_FPS`].
    speed : float
        Simulated seconds per second of playback (> 0).
    labels, plant, track, panel_size
        As for :func:`render_frames`.

    Returns
    -------
    Animation

    Raises
    ------
    ValueError
        For a bad argument or an unknown suffix, or ``.mp4`` without ffmpeg on the PATH,
        before any work.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"out must end in {' or '.join(FORMATS)}; got {out}")
    ffmpeg = shutil.which("ffmpeg") if suffix == ".mp4" else None
    if suffix == ".mp4" and ffmpeg is None:
        raise ValueError("out: writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
    trajs, labels = _runs(trajectories, labels)
    frames = render_frames(trajs, fps=fps, speed=speed, labels=labels, plant=plant,
                           track=track, panel_size=panel_size)
    first = next(frames)        # validates every option before a file is touched
    shape = first.shape
    count = [0]

    def all_frames():
        count[0] += 1
        yield first
        for f in frames:
            count[0] += 1
            yield f

    if suffix == ".gif":
        path = atomic_writer(out, lambda tmp: _write_gif(tmp, all_frames(), fps))
    else:
        path = atomic_writer(out, lambda tmp: _write_mp4(tmp, all_frames(), fps, shape,
                                                         ffmpeg))
    return Animation(path=path, frames=count[0], fps=float(fps), speed=float(speed),
                     width=shape[1], height=shape[0], bytes=path.stat().st_size)


def _palette() -> np.ndarray:
    """One fixed GIF palette, ``(k, 3)``: every colour of the picture and of the text, each
    with ramps towards white (the anti-aliased edges), so that no frame's colours depend on
    another's."""
    base = list(COLORS.values()) + [TEXT, STAMP, STOPPED, (0, 0, 0), (180, 180, 180)]
    cols = {(255, 255, 255)}
    for c in base:
        for a in (0.25, 0.5, 0.75, 1.0):
            cols.add(tuple(int(round(255 + (v - 255) * a)) for v in c))
    return np.array(sorted(cols), dtype=np.int32)


def _indexed(frame, palette):
    """A frame as a ``"P"`` image: each pixel the nearest palette colour (exact where the
    colour is in the palette; Pillow's own mapping rounds white to 249)."""
    from PIL import Image

    f = frame.reshape(-1, 3).astype(np.int32)
    keys, inverse = np.unique((f[:, 0] << 16) | (f[:, 1] << 8) | f[:, 2], return_inverse=True)
    colors = np.stack([keys >> 16, (keys >> 8) & 255, keys & 255], axis=1)
    d = ((colors[:, None, :] - palette[None, :, :]) ** 2).sum(axis=2)
    idx = np.argmin(d, axis=1).astype(np.uint8)[inverse.reshape(-1)]
    h, w = frame.shape[:2]
    img = Image.frombytes("P", (w, h), idx.tobytes())
    img.putpalette(palette.astype(np.uint8).ravel().tolist())
    return img


def _write_gif(tmp, frames, fps):
    """Frames to a GIF with one fixed palette (:func:`_palette`; no dithering: flat colours
    stay flat, and Pillow stores only the changed region of each frame)."""
    palette = _palette()
    images = [_indexed(f, palette) for f in frames]
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], loop=0,
                   duration=max(10, int(round(1000.0 / fps / 10.0)) * 10), optimize=False)


def _write_mp4(tmp, frames, fps, shape, ffmpeg):
    """Frames piped to ffmpeg (H.264, yuv420p)."""
    h, w = shape[:2]
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", "-f", "mp4", str(tmp)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for f in frames:
            proc.stdin.write(np.ascontiguousarray(f).tobytes())
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace").strip()
        if proc.wait() != 0:
            raise OSError(f"ffmpeg failed: {err.splitlines()[-1] if err else proc.returncode}")
    except BaseException:
        proc.kill()
        proc.wait()
        raise
