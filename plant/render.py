"""Pictures of the cart-pole: :class:`CartPoleCanvas` draws one state as an RGB image, and
:class:`LinkCanvas` draws any mechanism's links from its geometry
(:meth:`plant.Mechanism.link_points`).

Pure numpy, no drawing library and no text: the Gymnasium environment
(:mod:`plant.env`, ``render_mode="rgb_array"``) and the animations of
:mod:`reports.animation` (which add the time stamps and titles) draw the same frames.

Every shape is rasterised from its distance to the pixel centres, with one pixel of
anti-aliasing at the edges: the cart (a box), the rod (a capsule from the pivot to the
pendulum's centre of mass at ``x - l sin(theta)``, ``l cos(theta)``, the paper's convention),
the bob at its end, the rail with tick marks, the track limits (red bars) and the actuator
force (an arrow under the cart, its length proportional to the force, full length at
``force_scale``). World and picture share one scale (metres per pixel) in both directions;
the view may follow a cart that leaves it (:meth:`CartPoleCanvas.follow`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plant.validation import MAGNITUDE_LIMIT, check_int, check_positive, check_real, check_state

__all__ = ["CartPoleCanvas", "LinkCanvas", "COLORS"]

#: Colours (RGB, 0-255) of the picture's parts.
COLORS = {
    "background": (255, 255, 255),
    "rail": (120, 120, 120),
    "limit": (200, 30, 30),
    "cart": (40, 70, 140),
    "rod": (200, 140, 40),
    "bob": (90, 50, 20),
    "pivot": (230, 230, 230),
    "force": (20, 150, 60),
}


@dataclass(frozen=True)
class CartPoleCanvas:
    """The geometry of a picture of the cart-pole; :meth:`draw` renders one state.

    Parameters
    ----------
    width, height : int
        Picture size in pixels (16 to 4096).
    half_span : float
        Metres of track visible on each side of ``x = 0`` (> 0). The vertical scale is the
        same; if the rod (upright or hanging) would not fit the height, the scale shrinks
        and more track is visible.
    rod_length : float
        Pivot to the pendulum's centre of mass ``l`` (m), > 0; it also sizes the cart.
    track : float or None
        Draw the track limits at ``x = +-track`` (m); ``None``: none.
    force_scale : float
        The force (N) drawn as an arrow of ``0.8 rod_length``; larger forces are drawn at
        that length (> 0).

    Examples
    --------
    >>> canvas = CartPoleCanvas(160, 100, half_span=2.0, rod_length=1.0, track=1.5)
    >>> canvas.draw([0.0, 0.0, 0.3, 0.0], force=100.0).shape
    (100, 160, 3)
    """

    width: int = 320
    height: int = 200
    half_span: float = 2.5
    rod_length: float = 1.0
    track: float | None = None
    force_scale: float = 500.0
    _scale: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "width", check_int("width", self.width, 16, 4096))
        object.__setattr__(self, "height", check_int("height", self.height, 16, 4096))
        object.__setattr__(self, "half_span", check_real("half_span", self.half_span,
                                                         low=1e-9, high=1e9))
        object.__setattr__(self, "rod_length", check_real("rod_length", self.rod_length,
                                                          low=1e-9, high=1e9))
        if self.track is not None:
            object.__setattr__(self, "track", check_positive("track", self.track))
        object.__setattr__(self, "force_scale", check_real("force_scale", self.force_scale,
                                                           low=1e-300, high=MAGNITUDE_LIMIT))
        by_width = self.width / (2.0 * self.half_span)
        # the rod upright and hanging, plus the bob, the cart and the arrow below it
        by_height = self.height / (2.0 * 1.25 * self.rod_length)
        object.__setattr__(self, "_scale", min(by_width, by_height))

    @property
    def pixels_per_metre(self) -> float:
        """The picture's scale (pixels per metre, both directions)."""
        return self._scale

    @property
    def tick_spacing(self) -> float:
        """Distance (m) between the rail's tick marks: 1, 2 or 5 times a power of ten, about
        a quarter of the visible half-span."""
        visible = self.width / (2.0 * self._scale)
        raw = visible / 4.0
        p = 10.0 ** math.floor(math.log10(raw))
        return next(m * p for m in (1.0, 2.0, 5.0, 10.0) if m * p >= raw)

    def follow(self, x: float) -> float:
        """The view's centre (m) that keeps a cart at ``x`` in the picture: 0 while the cart
        is within the visible span less a margin, else the cart held at that margin.

        Parameters
        ----------
        x : float
            Cart position (m).
        """
        reach = self.width / (2.0 * self._scale) - 1.0 * self.rod_length
        return 0.0 if abs(x) <= reach else x - math.copysign(reach, x)

    def to_pixels(self, x: float, y: float, center: float = 0.0) -> tuple[float, float]:
        """Pixel coordinates (column, row; row 0 at the top) of the world point ``(x, y)``
        (m; ``y = 0`` is the pivot's height, up is positive).

        Parameters
        ----------
        x, y : float
            World coordinates (m).
        center : float
            The world ``x`` at the picture's centre (m).
        """
        return (self.width / 2.0 + (x - center) * self._scale,
                self.height / 2.0 - y * self._scale)

    def draw(self, s, force: float = 0.0, center: float | None = 0.0) -> np.ndarray:
        """The picture of state ``s = [x, x_dot, theta, theta_dot]`` with ``force`` (N).

        Parameters
        ----------
        s : array_like, shape (4,)
            The state (only ``x`` and ``theta`` are drawn).
        force : float
            The actuator force (N) drawn as an arrow (positive: to the right).
        center : float or None
            The world ``x`` (m) at the picture's centre; ``None``: :meth:`follow` the cart.
            The rail's tick marks show where the view is.

        Returns
        -------
        ndarray, shape (height, width, 3), uint8
        """
        s = check_state("s", s)
        force = check_real("force", force)
        x, theta = float(s[0]), float(s[2])
        center = self.follow(x) if center is None else check_real("center", center)
        img = np.empty((self.height, self.width, 3), dtype=np.float32)
        img[:] = COLORS["background"]
        k, l = self._scale, self.rod_length
        cx, cy = self.to_pixels(x, 0.0, center)
        # rail, its tick marks and the track limits
        rail_y = cy + 0.1 * l * k
        _box(img, self.width / 2.0, rail_y, self.width, max(1.0, 0.012 * l * k),
             COLORS["rail"])
        tick = self.tick_spacing
        half = self.width / (2.0 * k)
        for i in range(math.floor((center - half) / tick), math.ceil((center + half) / tick) + 1):
            px, _ = self.to_pixels(i * tick, 0.0, center)
            _box(img, px, rail_y + 0.04 * l * k, 1.0, 0.08 * l * k, COLORS["rail"])
        _track_limits(img, self, 0.0, cy, l, k, center)
        # the force under the cart
        _force_arrow(img, force / self.force_scale, cx, cy, l, k, reach=0.8, head=0.12,
                     width=0.02, half_width=0.06)
        # cart, rod, bob, pivot
        _box(img, cx, cy, 0.5 * l * k, 0.2 * l * k, COLORS["cart"])
        bx, by = self.to_pixels(x - l * math.sin(theta), l * math.cos(theta), center)
        _segment(img, (cx, cy), (bx, by), max(1.0, 0.025 * l * k), COLORS["rod"])
        _disc(img, bx, by, max(2.0, 0.08 * l * k), COLORS["bob"])
        _disc(img, cx, cy, max(1.0, 0.03 * l * k), COLORS["pivot"])
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class LinkCanvas:
    """The geometry of a picture of a planar mechanism; :meth:`draw` renders the points of
    one state (:meth:`plant.Mechanism.link_points`), joined in order by its links.

    The first point is the base: a cart on its rail when the mechanism has a position
    coordinate (``cart=True``), else a fixed pivot. Each link is a capsule, each joint a
    disc, the last point a bob; the input is an arrow under the base, its length
    proportional to the input (full length at ``force_scale``).

    Parameters
    ----------
    width, height : int
        Picture size in pixels (16 to 4096).
    half_span : float
        Metres visible on each side of the view's centre (> 0).
    reach : float
        The links' total length (m, > 0): the picture's height fits the links upright and
        hanging; it also sizes the base and the arrow.
    cart : bool
        Draw the base as a cart on a rail (else a pivot).
    track : float or None
        Draw the track limits at ``+-track`` (m, cart only); ``None``: none.
    force_scale : float
        The input drawn as an arrow of ``0.5 reach`` (> 0).

    Examples
    --------
    >>> canvas = LinkCanvas(160, 100, half_span=1.5, reach=1.0)
    >>> canvas.draw([[0.0, 0.0], [0.3, 0.5], [0.2, 0.9]]).shape
    (100, 160, 3)
    """

    width: int = 320
    height: int = 200
    half_span: float = 2.5
    reach: float = 1.0
    cart: bool = False
    track: float | None = None
    force_scale: float = 1.0
    _scale: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        put = object.__setattr__
        put(self, "width", check_int("width", self.width, 16, 4096))
        put(self, "height", check_int("height", self.height, 16, 4096))
        put(self, "half_span", check_real("half_span", self.half_span, low=1e-9, high=1e9))
        put(self, "reach", check_real("reach", self.reach, low=1e-9, high=1e9))
        if not isinstance(self.cart, bool):
            raise TypeError(f"cart must be a bool, got {type(self.cart).__name__}")
        if self.track is not None:
            put(self, "track", check_positive("track", self.track))
        put(self, "force_scale", check_real("force_scale", self.force_scale, low=1e-300,
                                            high=MAGNITUDE_LIMIT))
        put(self, "_scale", min(self.width / (2.0 * self.half_span),
                                self.height / (2.0 * 1.2 * self.reach)))

    @property
    def pixels_per_metre(self) -> float:
        """The picture's scale (pixels per metre, both directions)."""
        return self._scale

    def to_pixels(self, x: float, y: float, center: float = 0.0) -> tuple[float, float]:
        """Pixel coordinates (column, row; row 0 at the top) of the world point ``(x, y)``
        (m; up is positive, ``y = 0`` at the picture's middle).

        Parameters
        ----------
        x, y : float
            World coordinates (m).
        center : float
            The world ``x`` at the picture's centre (m).
        """
        return (self.width / 2.0 + (x - center) * self._scale,
                self.height / 2.0 - y * self._scale)

    def follow(self, x: float) -> float:
        """The view's centre (m) that keeps a base at ``x`` in the picture (0 while it is
        within the visible span less the reach).

        Parameters
        ----------
        x : float
            The base's horizontal position (m).
        """
        room = self.width / (2.0 * self._scale) - self.reach
        return 0.0 if abs(x) <= max(room, 0.0) else x - math.copysign(max(room, 0.0), x)

    def draw(self, points, force: float = 0.0, center: float | None = 0.0) -> np.ndarray:
        """The picture of the points ``(k, 2)`` (horizontal, vertical; m) with ``force``.

        Parameters
        ----------
        points : array_like, shape (k, 2)
            The base, then each joint or link end (k >= 1), finite.
        force : float
            The input (its units) drawn as an arrow (positive: to the right).
        center : float or None
            The world ``x`` (m) at the picture's centre; ``None``: :meth:`follow` the base.

        Returns
        -------
        ndarray, shape (height, width, 3), uint8
        """
        try:
            pts = np.asarray(points, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("points must be an array of (horizontal, vertical) pairs") \
                from None
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1 or \
                not np.all(np.isfinite(pts)):
            raise ValueError(f"points must be a finite array of shape (k, 2), k >= 1; got "
                             f"shape {pts.shape}")
        force = check_real("force", force)
        bx, by = float(pts[0, 0]), float(pts[0, 1])
        center = self.follow(bx) if center is None else check_real("center", center)
        img = np.empty((self.height, self.width, 3), dtype=np.float32)
        img[:] = COLORS["background"]
        k, r = self._scale, self.reach
        cx, cy = self.to_pixels(bx, by, center)
        if self.cart:
            _box(img, self.width / 2.0, cy + 0.1 * r * k, self.width,
                 max(1.0, 0.012 * r * k), COLORS["rail"])
            _track_limits(img, self, by, cy, r, k, center)
        _force_arrow(img, force / self.force_scale, cx, cy, r, k, reach=0.5, head=0.08,
                     width=0.015, half_width=0.04)
        if self.cart:
            _box(img, cx, cy, 0.4 * r * k, 0.16 * r * k, COLORS["cart"])
        pix = [self.to_pixels(float(x), float(y), center) for x, y in pts]
        for p0, p1 in zip(pix[:-1], pix[1:]):
            _segment(img, p0, p1, max(1.0, 0.02 * r * k), COLORS["rod"])
        for p in pix[1:-1]:
            _disc(img, p[0], p[1], max(1.5, 0.03 * r * k), COLORS["pivot"])
        if len(pix) > 1:
            _disc(img, pix[-1][0], pix[-1][1], max(2.0, 0.05 * r * k), COLORS["bob"])
        _disc(img, cx, cy, max(1.5, 0.03 * r * k), COLORS["pivot"] if self.cart
              else COLORS["rail"])
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _track_limits(img, canvas, y, cy, size, k, center):
    """The red bars at ``+-canvas.track`` (m) on a canvas's rail (none without a track),
    sized by the canvas's length ``size`` (m) at ``k`` pixels per metre."""
    if canvas.track is None:
        return
    for side in (-1.0, 1.0):
        px, _ = canvas.to_pixels(side * canvas.track, y, center)
        _box(img, px, cy, max(2.0, 0.03 * size * k), 0.5 * size * k, COLORS["limit"])


def _force_arrow(img, ratio, cx, cy, size, k, *, reach, head, width, half_width):
    """The actuator's input as an arrow under the base at ``(cx, cy)`` (pixels): ``ratio``
    of the full scale (clipped to +-1) times ``reach`` of the canvas's length ``size`` (m),
    its head, shaft width and head half-width as fractions of that length."""
    frac = max(-1.0, min(1.0, ratio))
    if frac == 0.0:
        return
    ay = cy + 0.3 * size * k
    length = frac * reach * size * k
    tip = math.copysign(min(abs(length), head * size * k + 3.0), length)
    _segment(img, (cx, ay), (cx + length - tip, ay), max(1.0, width * size * k),
             COLORS["force"])
    hw = min(half_width * size * k + 2.0, 0.8 * abs(tip) + 1.0)
    _triangle(img, ((cx + length, ay), (cx + length - tip, ay - hw),
                    (cx + length - tip, ay + hw)), COLORS["force"])


# ---------------------------------------------------------------------------------------------
# rasterising: coverage from the distance to each pixel centre (1 px of anti-aliasing)
# ---------------------------------------------------------------------------------------------
def _window(img, x0, x1, y0, y1):
    """Rows, columns and pixel-centre grids of the picture inside a bounding box (or None)."""
    h, w = img.shape[:2]
    c0, c1 = max(0, int(math.floor(x0)) - 1), min(w, int(math.ceil(x1)) + 1)
    r0, r1 = max(0, int(math.floor(y0)) - 1), min(h, int(math.ceil(y1)) + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    px = np.arange(c0, c1, dtype=np.float32)[None, :] + 0.5
    py = np.arange(r0, r1, dtype=np.float32)[:, None] + 0.5
    return slice(r0, r1), slice(c0, c1), px, py


def _paint(img, win, dist, color):
    rows, cols, _, _ = win
    alpha = np.clip(0.5 - dist, 0.0, 1.0)[..., None]
    region = img[rows, cols]
    region += (np.asarray(color, dtype=np.float32) - region) * alpha


def _box(img, cx, cy, w, h, color):
    """An axis-aligned box centred at ``(cx, cy)``, ``w`` x ``h`` pixels."""
    win = _window(img, cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2)
    if win is not None:
        _, _, px, py = win
        _paint(img, win, np.maximum(np.abs(px - cx) - w / 2, np.abs(py - cy) - h / 2), color)


def _disc(img, cx, cy, r, color):
    """A disc of radius ``r`` pixels."""
    win = _window(img, cx - r, cx + r, cy - r, cy + r)
    if win is not None:
        _, _, px, py = win
        _paint(img, win, np.hypot(px - cx, py - cy) - r, color)


def _segment(img, p0, p1, r, color):
    """A capsule of half-width ``r`` pixels from ``p0`` to ``p1``."""
    (x0, y0), (x1, y1) = p0, p1
    win = _window(img, min(x0, x1) - r, max(x0, x1) + r, min(y0, y1) - r, max(y0, y1) + r)
    if win is None:
        return
    _, _, px, py = win
    dx, dy = x1 - x0, y1 - y0
    n2 = dx * dx + dy * dy
    u = np.clip(((px - x0) * dx + (py - y0) * dy) / n2, 0.0, 1.0) if n2 > 0 else 0.0
    _paint(img, win, np.hypot(px - x0 - u * dx, py - y0 - u * dy) - r, color)


def _triangle(img, pts, color):
    """A filled triangle (the largest signed distance to its three edges' lines)."""
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    win = _window(img, min(xs), max(xs), min(ys), max(ys))
    if win is None:
        return
    _, _, px, py = win
    area = (xs[1] - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (ys[1] - ys[0])
    if area == 0:
        return
    orient = 1.0 if area > 0 else -1.0
    dist = None
    for i in range(3):
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % 3]
        ex, ey = bx - ax, by - ay
        n = math.hypot(ex, ey)
        d = orient * ((px - ax) * ey - (py - ay) * ex) / n
        dist = d if dist is None else np.maximum(dist, d)
    _paint(img, win, dist, color)
