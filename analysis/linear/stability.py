"""Stability margins of a linear controller on the linearised plant (the cart-pole, or any
:class:`plant.Mechanism` under a state feedback or an observer-based controller: its
``L = K (sI - A)^{-1} B`` on its own linearisation, :mod:`analysis.linear.loops`).

The loop is broken at the plant input (the force). For the paper's PID on the angle (error =
theta, negative gains, ``u = C(s) theta``) the loop transfer function is ``L = -C P`` with
``P = theta/u`` (:func:`plant.pendulum_tf`); for an LQR, ``u = -K s``, it is
``L = K (sI - A)^{-1} B``; for an observer-based controller (LQG: a Kalman filter on the
encoders' x and theta feeding the LQR), a dynamic output feedback ``u = C(z) y``, it is the
SISO ``L = -C P`` with ``P`` the plant from ``u`` to ``y``. The closed loop is stable iff ``1 + L`` has no zeros in the right
half-plane, i.e. iff ``d + n`` is Hurwitz for ``L = n / d`` written without cancelling the
controller against the plant.

Everything python-control's ``stability_margins`` leaves out is computed here: it does not
check closed-loop stability, gives one gain margin where an open-loop-unstable loop has a lower
*and* an upper one, and its "stability margin" ``sm`` is a local minimum of ``|1 + L|``
(for the paper's PD gains it returns none at all). So :func:`margins` reports

* both gain margins (the factors ``k < 1`` and ``k > 1`` by which the loop gain may change
  before a closed-loop pole reaches the imaginary axis, including crossings at ``w = 0`` and
  ``w = inf``), from the exact real-axis crossings of ``L(jw)`` (polynomial roots);
* the phase margin at every gain crossover and the delay margin ``min (PM_i mod 360) / w_i``;
* ``Ms = max |S|`` and ``Mt = max |T|`` on a dense logarithmic grid refined at the peak;
* python-control's disk margins (``control.disk_margins``);
* the open-loop right-half-plane poles ``P``, the Nyquist encirclement count ``N`` of -1
  (``control.nyquist_response(...).count``, clockwise positive), the closed-loop poles and
  the number ``Z`` in the right half-plane, and the verdict ``N + P = Z``.

Properness: the plant ``theta/u`` has relative degree 2, so even the unfiltered PID (relative
degree -1) gives a strictly proper ``L``; Ms, Mt and the delay margin are then well defined and
computed. Where a proper controller is genuinely needed -- a state-space realisation of the
closed loop (:func:`closed_loop_system`), a loop ``L`` that is itself improper -- the functions
raise ``ValueError`` naming ``derivative_filter``.

The PID is analysed in continuous time (its 1 ms sampling adds ``w dt / 2`` of phase lag,
about 0.5 degrees at the crossover near 18 rad/s); an LQR designed in discrete time is analysed
as the discrete loop ``L(z)`` on the zero-order-hold plant, its frequency axis up to ``pi/dt``.
The PID loop sees only the pendulum: the cart's position (and, without viscous friction, its
velocity) are modes at ``s = 0`` outside the loop (``uncontrolled_modes``), which is why the
cart drifts under the paper's PID.

"Stable" means *internal* stability: every closed-loop pole of the full linearised loop, the
cart's included (``internal_poles``), strictly inside the stability region. A PD or PID on
theta leaves the cart's double pole at ``s = 0`` (a Jordan pair: ``x`` drifts linearly) outside
its loop, so it is not internally stable however good its rod loop is; the verdict says
exactly that ("rod loop stable; cart modes 0, 0 uncontrolled: not internally stable"). The
margins (GM, PM, delay margin, Ms, Mt) are properties of the loop broken at the plant input
and are computed whenever that loop (``loop_stable``) is stable.

The P loop on theta (``kd = 0``) is an undamped oscillator, ``5 s^2 + 102 = 0``: marginal in
continuous time. Any phase lag destabilises it: sampled at ``dt`` (:class:`analysis.linear.loops.
SampledPID`) its poles sit at ``|z| = exp(sigma dt)`` with ``sigma ~ w0^2 dt / 2`` (0.010 /s at
1 ms), which the simulation reproduces (``tests/test_margins.py``); the paper's integrator
(positions from the previous step's acceleration) adds about another half step of lag (0.016
/s measured). Analyse a controller as the sampled law it runs for a verdict that agrees with
its simulation.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from analysis.linear.loops import build_loop
from analysis.linear.polynomials import (bilinear, cancel_s, jw_parts, real_positive_roots,
                          split_s, trim)

__all__ = ["Margins", "margins", "sensitivity_peak", "margins_table", "margins_rows",
           "frequency_grid", "disk_margins", "short_verdict", "sampled_margins"]

# relative distance below which a pole counts as on the stability boundary: a double pole
# (the cart's s = 0, z = 1) is only known to ~sqrt(eps) from an eigenvalue solver
_AXIS_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class Margins:
    """Stability margins of one loop (see :func:`margins`).

    Attributes
    ----------
    controller : str
        Description of the controller.
    loop : control.TransferFunction
        ``L`` (continuous, or discrete with ``dt``).
    dt : float
        0 for continuous time, else the sample time of ``L(z)``.
    gain_margins : (float, float)
        ``(lower, upper)``: the loop gain may be scaled by any ``k`` strictly between them
        before a closed-loop pole reaches the stability boundary. ``lower = 0`` and
        ``upper = inf`` where there is none; NaN when the loop is not stable
        (``loop_stable``).
    gain_margins_db : (float, float)
        The same in dB (``-inf``/``inf`` where none).
    gain_margin_frequencies : (float, float)
        Phase-crossover frequencies (rad/s) of the two gain margins (NaN where none).
    phase_margin : float
        Degrees, the gain crossover with the smallest ``|PM|`` (``inf`` without crossover;
        NaN when not stable).
    gain_crossover_frequency : float
        rad/s, where ``|L| = 1`` for that phase margin.
    delay_margin : float
        Smallest extra loop delay (s) that destabilises (``inf`` if none; NaN when not
        stable).
    ms, mt : float
        ``max |S|`` and ``max |T|``, ``S = 1/(1+L)``, ``T = L/(1+L)``, on a dense grid
        refined at the peak (``inf`` when the closed loop is not stable).
    ms_frequency, mt_frequency : float
        Where the peaks are (rad/s).
    disk_margin, disk_gain_margin_db, disk_phase_margin : float
        ``control.disk_margins`` (balanced, skew 0): alpha, dB, degrees.
    phase_crossovers : tuple of (float, float)
        Every ``(w, k)`` with ``k L(jw) = -1`` for a real ``k > 0`` (w may be 0 or inf).
    gain_crossovers : tuple of (float, float)
        Every ``(w, PM in degrees)`` with ``|L(jw)| = 1``.
    open_loop_poles, closed_loop_poles : ndarray
        Poles of ``L`` (unreduced) and zeros of ``1 + L`` (s-plane, or z-plane if ``dt``).
    open_loop_rhp_poles, closed_loop_rhp_poles : int
        How many are unstable (``Re > 0``, or ``|z| > 1``), boundary excluded.
    nyquist_encirclements : int
        ``nyquist_response.count``: clockwise encirclements of -1.
    nyquist_response : control.NyquistResponseData
        The Nyquist curve the count is made on: ``L(s)`` with exact factors ``s`` cancelled,
        or for a discrete loop its exact bilinear image ``L((1 + s dt/2) / (1 - s dt/2))``
        (the same values on the unit circle, with the contour indented around the cart's
        poles at ``z = 1`` on the side that keeps them out of the count).
    uncontrolled_modes : ndarray
        Plant modes the loop does not see (for a PID on theta: the cart at ``s = 0``, or
        ``z = 1`` for a sampled loop).
    internal_poles : ndarray
        Every closed-loop pole of the full linearised loop: ``closed_loop_poles`` and the
        ``uncontrolled_modes``.
    loop_stable : bool
        The loop broken at the plant input is stable: all ``closed_loop_poles`` strictly
        inside the stability region (the margins are computed when it is).
    stable : bool
        Internal stability: all ``internal_poles`` strictly inside the stability region
        (``loop_stable`` and no uncontrolled mode, which sits on the boundary).
    consistent : bool or None
        Whether ``nyquist_encirclements + open_loop_rhp_poles == closed_loop_rhp_poles``;
        ``None`` when closed-loop poles sit on the boundary (the Nyquist curve passes through
        -1, or a controller pole cancels a plant zero there): the count does not decide.
    verdict : str
        One line summarising the above.

    See Also
    --------
    margins : computes them
    """

    controller: str
    loop: object
    dt: float
    gain_margins: tuple
    gain_margins_db: tuple
    gain_margin_frequencies: tuple
    phase_margin: float
    gain_crossover_frequency: float
    delay_margin: float
    ms: float
    ms_frequency: float
    mt: float
    mt_frequency: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin: float
    phase_crossovers: tuple
    gain_crossovers: tuple
    open_loop_poles: np.ndarray
    open_loop_rhp_poles: int
    nyquist_encirclements: int
    nyquist_response: object
    closed_loop_poles: np.ndarray
    closed_loop_rhp_poles: int
    uncontrolled_modes: np.ndarray
    internal_poles: np.ndarray
    loop_stable: bool
    stable: bool
    consistent: object
    verdict: str

    def as_dict(self) -> dict:
        """Scalar fields as a plain dictionary (poles as lists of complex; the ``loop`` and
        ``nyquist_response`` objects left out)."""
        out = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name in ("loop", "nyquist_response"):
                continue
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    def __str__(self) -> str:
        f = _fmt_value
        lo, hi = self.gain_margins
        lo_db, hi_db = self.gain_margins_db
        wl, wh = self.gain_margin_frequencies
        dom = "z" if self.dt else "s"
        lines = [
            f"Margins of {self.controller} (loop broken at the plant input"
            f"{'' if not self.dt else f', discrete dt={self.dt:g} s'})",
            f"  verdict               {self.verdict}",
            f"  gain margin, lower    {f(lo)} ({f(lo_db, ' dB', '{:.2f}')})"
            f"{'' if math.isnan(wl) else f' at {wl:.4g} rad/s'}",
            f"  gain margin, upper    {f(hi)} ({f(hi_db, ' dB', '{:.2f}')})"
            f"{'' if math.isnan(wh) else f' at {wh:.4g} rad/s'}",
            f"  phase margin          {f(self.phase_margin, ' deg', '{:.2f}')}"
            f" at {f(self.gain_crossover_frequency, ' rad/s')}",
            f"  delay margin          {f(self.delay_margin * 1e3, ' ms')}",
            f"  Ms = max|S|           {f(self.ms)} at {f(self.ms_frequency, ' rad/s')}",
            f"  Mt = max|T|           {f(self.mt)} at {f(self.mt_frequency, ' rad/s')}",
            f"  disk margin           alpha {f(self.disk_margin)}, "
            f"{f(self.disk_gain_margin_db, ' dB', '{:.2f}')}, "
            f"{f(self.disk_phase_margin, ' deg', '{:.2f}')}",
            f"  open-loop poles       {_fmt_poles(self.open_loop_poles)} "
            f"({self.open_loop_rhp_poles} unstable)",
            f"  Nyquist count N       {self.nyquist_encirclements} (clockwise around -1)",
            f"  closed-loop poles     {_fmt_poles(self.closed_loop_poles)} "
            f"({self.closed_loop_rhp_poles} unstable)",
            f"  N + P = Z             {self.nyquist_encirclements} + {self.open_loop_rhp_poles}"
            f" {'=' if self.consistent else '!=' if self.consistent is False else '?'} "
            f"{self.closed_loop_rhp_poles}",
        ]
        if self.uncontrolled_modes.size:
            lines.append(f"  outside the loop      {_fmt_poles(self.uncontrolled_modes)} "
                         f"({dom}-plane: cart modes the controller does not see)")
        lines.append(f"  internally stable     {'yes' if self.stable else 'no'} (all "
                     f"{self.internal_poles.size} poles of the full loop, every plant mode "
                     "included)")
        return "\n".join(lines)


def _fmt_value(v, unit: str = "", fmt: str = "{:.4g}") -> str:
    """One margin for printing: ``n/a`` for None or NaN, ``inf``/``-inf``, else ``fmt``;
    ``unit`` appended to every number (infinities included)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return ("inf" if v == math.inf else "-inf" if v == -math.inf else fmt.format(v)) + unit


def _nyquist_check(r) -> str:
    """``N+P=Z`` as counted, ``!=`` where it fails, ``n/a`` where the count does not decide
    (closed-loop poles on the stability boundary)."""
    if r.consistent is None:
        return "n/a"
    return (f"{r.nyquist_encirclements}+{r.open_loop_rhp_poles}"
            f"{'=' if r.consistent else '!='}{r.closed_loop_rhp_poles}")


def _fmt_poles(p) -> str:
    p = np.asarray(p)
    if p.size == 0:
        return "none"
    items = []
    for z in sorted(p, key=lambda v: (v.real, v.imag)):
        if abs(z.imag) <= 1e-9 * max(1.0, abs(z)):
            items.append(f"{z.real + 0.0:.4g}")
        elif z.imag > 0:
            items.append(f"{z.real + 0.0:.4g}±{z.imag:.4g}j")
    return "[" + ", ".join(items) + "]"


def _closed_loop_counts(lp) -> tuple[int, int]:
    """(strictly unstable, on the boundary) closed-loop pole counts of a loop.

    A continuous loop is decided first by the Routh-Hurwitz test on the exact characteristic
    polynomial ``den + num``: a Hurwitz polynomial is stable whatever the scale of its roots
    (a slow pole at -1e-8 is not "on the axis"). Otherwise, and for a discrete loop, the
    closed-loop poles are counted with a relative tolerance (see :func:`_count_unstable`).
    """
    from analysis.linear.routh import routh_hurwitz

    if not lp.dt:
        cl = trim(np.polyadd(lp.den, lp.num))
        if np.all(np.isfinite(cl)) and cl[0] != 0.0 and bool(routh_hurwitz(cl)):
            return 0, 0
    # a discrete loop: its closed-loop eigenvalues are accurate (unlike the roots of its
    # z-polynomial), counted through w with a relative tolerance
    return _count_unstable(np.asarray(lp.cl_poles, dtype=complex), lp.dt)


def _nyquist_count(lp, rn, rd) -> float:
    """Clockwise encirclements of -1 by the loop ``L`` along the Nyquist D-contour.

    The argument principle, ``N = -(change of arg(1 + L)) / 2 pi``, on the upper half of the
    contour (the lower half mirrors it): a right indentation of radius ``eps`` around
    ``s = 0`` (where the cart's and the integrators' poles sit), the imaginary axis up to
    ``R``, the large arc back to the real axis. A discrete loop is followed on the same
    contour in the bilinear variable ``w`` (``|z| > 1 <-> Re w > 0``), evaluated through its
    delta-operator polynomials (``d = w / (1 - w dt/2)``), which keep their digits however
    fast the sampling. ``eps`` and ``R`` lie three decades inside and outside every root,
    so the count does not depend on the loop's frequency scale; the path is refined until no
    step turns the phase by more than 0.5 rad. NaN where a root lies on the path (other than
    the indented ones at ``s = 0``): nothing is decided.
    """
    dt = lp.dt
    if dt:
        den_rest, cl = lp.delta_den_rest, lp.delta_cl
        den = den_rest
        for _ in range(lp.n_boundary):
            den = np.polymul(den, [1.0, 0.0])
        num = np.polysub(cl, den)
    else:
        num, den = rn, rd
        den_rest = split_s(trim(den))[1]
        cl = np.polyadd(den, num)
    # the boundary poles are structural (den = s^k den_rest), only the others are found
    # numerically (a double root at z = 1 would come back as a pair 1e-7 off the circle)
    roots = np.concatenate([np.roots(q) for q in (num, den_rest, cl) if trim(q).size > 1]
                           or [np.zeros(0, dtype=complex)])
    h = dt / 2.0
    if dt:
        roots = roots[np.abs(1.0 + h * roots) > 0.0]
        roots = roots / (1.0 + h * roots)                  # their images in w
    rest = roots[roots != 0.0]
    mags = np.abs(rest)
    lo = float(mags.min()) / 1e3 if mags.size else 1e-3
    hi = float(mags.max()) * 1e3 if mags.size else 1e3
    if np.any(np.abs(rest.real) <= 1e-12 * mags) or trim(cl)[-1] == 0.0:
        return math.nan

    def phase(w):
        x = w / (1.0 - h * w) if dt else w
        return np.angle(np.polyval(cl, x)) - np.angle(np.polyval(den, x))

    n = 4000
    for _ in range(5):
        w = np.unique(np.concatenate([np.logspace(math.log10(lo), math.log10(hi), n),
                                      np.abs(rest.imag[np.abs(rest.imag) > lo])]))
        phi = np.linspace(0.0, math.pi / 2, n // 4)
        s = np.concatenate([lo * np.exp(1j * phi), 1j * w[1:], hi * np.exp(1j * phi[::-1])])
        ang = np.unwrap(phase(s))
        if np.all(np.isfinite(ang)) and np.max(np.abs(np.diff(ang))) < 0.5:
            return float(-(ang[-1] - ang[0]) / math.pi)
        n *= 4
    return math.nan


def _count_unstable(poles, dt) -> tuple[int, int]:
    """(strictly unstable, on the boundary) counts."""
    poles = np.asarray(poles, dtype=complex)
    if dt:
        # through w = (2/dt)(z - 1)/(z + 1), with a tolerance relative to |w|: a slow pole
        # of a fast loop (z = 1 - 1e-6) is inside the circle, not on it
        w = (poles - 1.0) / (poles + 1.0)
        on = np.abs(w.real) <= _AXIS_TOL * np.abs(w)
        return int(np.sum((w.real > 0) & ~on)), int(np.sum(on))
    scale = np.maximum(1.0, np.abs(poles))
    on = np.abs(poles.real) <= _AXIS_TOL * scale
    return int(np.sum((poles.real > 0) & ~on)), int(np.sum(on))


def _crossings(num, den):
    """Phase crossovers (w, k) and gain crossovers (w, L(jw)) of a continuous L = num/den."""
    nr, ni = jw_parts(num)
    dr, di = jw_parts(den)
    im_poly = np.polysub(np.polymul(ni, dr), np.polymul(nr, di))
    pcs = []

    def ev(w):
        s = 1j * w
        return np.polyval(num, s) / np.polyval(den, s)

    dscale = np.max(np.abs(den))
    for w in real_positive_roots(im_poly):
        if abs(np.polyval(den, 1j * w)) <= 1e-12 * dscale * max(1.0, w) ** (den.size - 1):
            continue                                   # an open-loop pole on the axis
        val = ev(w)
        if val.real < 0.0:
            pcs.append((float(w), float(-1.0 / val.real)))
    if den[-1] != 0.0:                                 # w = 0
        l0 = num[-1] / den[-1]
        if l0 < 0.0:
            pcs.append((0.0, float(-1.0 / l0)))
    if num.size == den.size:                           # w = inf
        linf = num[0] / den[0]
        if linf < 0.0:
            pcs.append((math.inf, float(-1.0 / linf)))
    mag_poly = np.polysub(np.polyadd(np.polymul(nr, nr), np.polymul(ni, ni)),
                          np.polyadd(np.polymul(dr, dr), np.polymul(di, di)))
    gcs = [(float(w), ev(w)) for w in real_positive_roots(mag_poly)]
    return sorted(pcs), gcs


def frequency_grid(num, den, cl, extra, dt):
    """Logarithmic frequency grid spanning the loop's features (poles, zeros, crossings)."""
    roots = [complex(v) for v in np.concatenate([np.roots(num) if num.size > 1 else [],
                                                  np.roots(den) if den.size > 1 else [],
                                                  cl]) if abs(v) > 1e-9]
    if dt:
        # z = exp(s dt): the feature's frequency is |log z| / dt, the angle of z included
        # (|log |z|| alone puts a lightly damped pole at e^{j w dt} near w = 0)
        feats = [abs(np.log(v)) / dt for v in roots if abs(np.log(v)) > 1e-12]
    else:
        feats = [abs(v) for v in roots]
    feats += [w for w in extra if 0 < w < math.inf]
    lo = min(feats) / 100 if feats else 1e-2
    hi = max(feats) * 100 if feats else 1e3
    if dt:
        hi = math.pi / dt
        lo = min(lo, hi / 1e4)
    n = max(4000, int(400 * math.log10(hi / lo)))
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _peak(fun, grid, hi_limit):
    """Maximum of ``fun(w)`` over the grid, refined between the peak's neighbours, and over
    its two ends: ``w = 0`` (below the logarithmic grid: a loop without integral action can
    peak there) and the limit ``hi_limit`` at ``w = inf``."""
    from scipy.optimize import minimize_scalar

    vals = fun(grid)
    i = int(np.argmax(vals))
    best_w, best = float(grid[i]), float(vals[i])
    with np.errstate(divide="ignore", invalid="ignore"):
        at_zero = float(fun(np.zeros(1))[0])
    if at_zero > best:                  # the magnitude falls from w = 0 to the grid
        best_w, best = 0.0, at_zero
    elif 0 < i < grid.size - 1:
        a, b = math.log(grid[i - 1]), math.log(grid[i + 1])
        res = minimize_scalar(lambda lw: -float(fun(np.array([math.exp(lw)]))[0]),
                              bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        if -res.fun > best:
            best_w, best = math.exp(res.x), float(-res.fun)
    if hi_limit is not None and hi_limit >= best:
        best_w, best = math.inf, hi_limit
    return best, best_w


def _sensitivity_peaks(rn, rd, dt, grid):
    """``((Ms, w_Ms), (Mt, w_Mt))`` of the stable loop ``L = rn / rd`` on a dense grid."""
    clp = np.polyadd(rd, rn)

    def resp(p, w):
        x = np.exp(1j * w * dt) if dt else 1j * w
        return np.polyval(p, x)

    def s_mag(w):
        return np.abs(resp(rd, w) / resp(clp, w))

    def t_mag(w):
        return np.abs(resp(rn, w) / resp(clp, w))

    lim_s = lim_t = None
    if not dt:                          # the limits at w = inf (S -> 1 if L -> 0)
        lim_s = abs(rd[0] / clp[0]) if rn.size == rd.size else 1.0
        lim_t = abs(rn[0] / clp[0]) if rn.size == rd.size else 0.0
    return _peak(s_mag, grid, lim_s), _peak(t_mag, grid, lim_t)


def disk_margins(num, den, dt, omega) -> tuple[float, float, float]:
    """The balanced (skew 0) disk margins of the SISO loop ``L = num / den`` on the grid
    ``omega``: ``control.disk_margins(L, omega, skew=0)`` without slycot, vectorised.

    For a SISO loop the structured singular value of ``S - 1/2`` is its magnitude, so
    ``alpha(w) = 1 / |S(jw) - 1/2|``; the disk's real-axis intercepts ``(1 -+ alpha/2) /
    (1 +- alpha/2)`` give the gain margin (dB) and phase margin (degrees) at each frequency,
    and the worst of each over the grid is returned, with python-control's rules (its
    ``disk_margins`` is the reference in ``tests/test_margins.py``). ``S`` is evaluated
    from the polynomials (``den / (den + num)`` at ``s = jw``, or ``z = exp(jw dt)``) instead
    of a state-space solve per frequency.

    Parameters
    ----------
    num, den : array_like
        Coefficients of ``L``, highest power first.
    dt : float
        0 for a continuous loop, else the sample time (s).
    omega : array_like
        Frequencies (rad/s).

    Returns
    -------
    alpha, gain_margin_db, phase_margin_deg : float
    """
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.size == 0:
        return math.inf, math.inf, math.inf
    x = np.exp(1j * w * dt) if dt else 1j * w
    dv = np.polyval(den, x)
    st = dv / (dv + np.polyval(num, x)) - 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        dm = 1.0 / np.abs(st)
        g_min = (1 - 0.5 * dm) / (1 + 0.5 * dm)
        g_max = (1 + 0.5 * dm) / (1 - 0.5 * dm)
        dgm = 20.0 * np.log10(np.minimum(1 / g_min, g_max))
        dgm[np.isnan(dgm)] = math.inf
        v = (1 + g_min * g_max) / (g_min + g_max)
        dpm = np.where(np.abs(v) >= 1.0, math.inf,
                       np.rad2deg(np.arccos(np.clip(v, -1.0, 1.0))))
        dpm = np.where(np.isinf(g_max), 90.0, dpm)
    gm = math.inf if np.isinf(dgm).all() else float(dgm[np.argmin(dgm)])
    return float(np.min(dm)), gm, float(dpm[np.argmin(dpm)])


def _proper_loop(lp):
    """The loop's polynomials with exact factors ``s`` cancelled; ValueError if improper."""
    num, den, dt = lp.num, lp.den, lp.dt
    if num.size > den.size:
        raise ValueError("derivative_filter: the loop L = -C P is improper (more zeros than "
                         "poles), so |S|, |T| and the delay margin are not defined; give the "
                         "derivative a filter N (derivative_filter) or roll the controller off")
    return cancel_s(num, den) if not dt else (num, den, 0)


def sensitivity_peak(plant, controller, derivative_filter=None) -> float:
    """The maximum sensitivity ``Ms = max |S|`` alone (``inf`` for an unstable closed loop).

    The part of :func:`margins` that tuning needs, without the crossings, the disk margins
    or the Nyquist count; the same loop, grid rule and peak search.

    Parameters
    ----------
    plant, controller, derivative_filter
        As in :func:`margins`.

    Returns
    -------
    float
    """
    lp = build_loop(plant, controller, derivative_filter)
    rn, rd, _ = _proper_loop(lp)
    z_cl, on_cl = _closed_loop_counts(lp)
    if z_cl or on_cl:
        return math.inf
    grid = frequency_grid(rn, rd, np.asarray(lp.cl_poles, dtype=complex), [], lp.dt)
    return float(_sensitivity_peaks(rn, rd, lp.dt, grid)[0][0])


def margins(plant, controller, derivative_filter=None) -> Margins:
    """The full margin suite of a linear controller on the linearised plant.

    Parameters
    ----------
    plant : CartPole or Mechanism
        Linearised about upright (the LQR's ``s_ref``; a mechanism about its target); the
        dry friction is not in the linear model (:mod:`plant.linearization`).
    controller : controllers.PID, controllers.LQR, controllers.LQG or control.TransferFunction
        See :func:`loop_transfer_function`. The PID is analysed in continuous time with its
        gains, its measured state and its derivative filter; an LQG (any controller whose
        ``linear_loop`` is a dynamic output feedback) as the discrete ``L(z) = -C P``.
    derivative_filter : float or None
        PID only: derivative filter N (rad/s), overriding the PID's own; ``None`` keeps the
        PID's (``None`` there = unfiltered, which still gives a proper loop here).

    Returns
    -------
    Margins
        Frozen; ``print()`` it for a table.

    Raises
    ------
    ValueError
        For an unknown controller kind, a ``derivative_filter`` with a non-PID, or a loop
        ``L`` that is improper (naming ``derivative_filter``: Ms, Mt and the delay margin
        need a proper loop).

    See Also
    --------
    Margins : the record it returns
    pid_stability_region : the PID gains that stabilise the loop
    """
    import control as ct

    lp = build_loop(plant, controller, derivative_filter)
    num, den, dt = lp.num, lp.den, lp.dt
    rn, rd, _ = _proper_loop(lp)
    kw = {} if not dt else {"dt": dt}
    loop = ct.tf(num, den, inputs="u_in", outputs="u_out", name="L", **kw)
    loop_red = ct.tf(rn, rd, name="L", **kw)

    boundary = np.full(lp.n_boundary, 1.0 if dt else 0.0, dtype=complex)
    rest = np.roots(lp.den_rest) if lp.den_rest.size > 1 else np.zeros(0, dtype=complex)
    ol_poles = np.concatenate([boundary, rest])
    cl_poles = np.asarray(lp.cl_poles, dtype=complex)
    p_ol, _ = _count_unstable(ol_poles, dt)
    z_cl, on_cl = _closed_loop_counts(lp)
    loop_stable = z_cl == 0 and on_cl == 0

    # crossings, exact (polynomials); discrete loops through the bilinear map z <-> w
    if dt:
        wn, wd = bilinear(rn, lp.den_rest, lp.n_boundary, dt)
        pcs_w, gcs_w = _crossings(wn, wd)

        def back(w):
            return math.pi / dt if w == math.inf else 2.0 / dt * math.atan(w * dt / 2.0)

        pcs = [(back(w), k) for w, k in pcs_w]
        gcs = [(back(w), v) for w, v in gcs_w]
    else:
        pcs, gcs = _crossings(rn, rd)
    pms = [(w, float(np.degrees(np.angle(-v)))) for w, v in gcs]    # angle(L) + 180, wrapped

    nan = math.nan
    if loop_stable:
        below = [(k, w) for w, k in pcs if k < 1.0]
        above = [(k, w) for w, k in pcs if k > 1.0]
        k_lo, w_lo = max(below) if below else (0.0, nan)
        k_hi, w_hi = min(above) if above else (math.inf, nan)
        if pms:
            w_pm, pm = min(pms, key=lambda t: abs(t[1]))
        else:
            w_pm, pm = nan, math.inf
        taus = [math.radians(p % 360.0) / w for w, p in pms]
        if not dt and rn.size == rd.size and abs(rn[0] / rd[0]) >= 1.0:
            taus.append(0.0)                  # |L(inf)| >= 1: any delay destabilises
        dm = min(taus) if taus else math.inf
    else:
        k_lo = k_hi = w_lo = w_hi = pm = w_pm = dm = nan
    with np.errstate(divide="ignore"):
        gm_db = (20 * math.log10(k_lo) if k_lo > 0 else (-math.inf if k_lo == 0 else nan),
                 20 * math.log10(k_hi) if not math.isnan(k_hi) else nan)

    grid = frequency_grid(rn, rd, cl_poles, [w for w, _ in pcs] + [w for w, _ in gcs], dt)
    if loop_stable:
        (ms, w_ms), (mt, w_mt) = _sensitivity_peaks(rn, rd, dt, grid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dmarg, dgm, dpm = disk_margins(rn, rd, dt, grid)
    else:
        ms = mt = math.inf
        w_ms = w_mt = nan
        dmarg, dgm, dpm = 0.0, 0.0, 0.0

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # a discrete loop is counted on its exact bilinear image (|z| > 1 <-> Re w > 0), where
        # the cart's poles at z = 1 become poles at w = 0 that the contour indents around
        nyq_sys = loop_red if not dt else ct.tf(wn, wd, name="L_w")
        nyq = ct.nyquist_response(nyq_sys, warn_encirclements=False, warn_nyquist=False)
    # the encirclement count: the argument principle on a contour scaled to the loop's own
    # roots (python-control's default frequency range misses the features of a fast discrete
    # loop's bilinear image); where it cannot decide, the verdict says so
    raw = _nyquist_count(lp, rn, rd)
    count = int(round(raw)) if math.isfinite(raw) and abs(raw - round(raw)) < 1e-3 else None
    consistent = None if (on_cl or count is None) else (count + p_ol == z_cl)
    if count is None:
        count = int(nyq.count)
    boundary_name = "unit circle" if dt else "imaginary axis"
    if on_cl:
        verdict = f"marginally stable: {on_cl} closed-loop pole(s) on the {boundary_name}"
    elif loop_stable:
        verdict = "stable" if not lp.hidden else "rod loop stable"
    else:
        verdict = f"unstable: {z_cl} closed-loop pole(s) in the " \
                  f"{'exterior of the unit circle' if dt else 'right half-plane'}"
    if lp.hidden:
        modes = ", ".join(["1" if dt else "0"] * lp.hidden)
        verdict += (f"; cart modes {'z = ' if dt else ''}{modes} uncontrolled: not internally "
                    "stable")
    elif loop_stable:
        verdict += (f" (internally: all {cl_poles.size} closed-loop poles "
                    f"{'inside the unit circle' if dt else 'in the open left half-plane'})")
    verdict += ("; Nyquist consistent (N + P = Z)" if consistent
                else "; Nyquist INCONSISTENT (N + P != Z)" if consistent is False
                else "" if on_cl else
                "; Nyquist count undecided (L has a pole or zero on the contour): the "
                "verdict rests on the closed-loop poles")
    hidden = np.zeros(lp.hidden, dtype=complex) if not dt else np.ones(lp.hidden, dtype=complex)
    # the uncontrolled modes sit on the boundary (s = 0, z = 1): never asymptotically stable
    stable = loop_stable and lp.hidden == 0
    return Margins(
        controller=lp.label, loop=loop, dt=dt, gain_margins=(k_lo, k_hi),
        gain_margins_db=gm_db, gain_margin_frequencies=(w_lo, w_hi), phase_margin=pm,
        gain_crossover_frequency=w_pm, delay_margin=dm, ms=ms, ms_frequency=w_ms, mt=mt,
        mt_frequency=w_mt, disk_margin=dmarg, disk_gain_margin_db=dgm, disk_phase_margin=dpm,
        phase_crossovers=tuple(pcs), gain_crossovers=tuple(pms),
        open_loop_poles=_frozen(ol_poles), open_loop_rhp_poles=p_ol,
        nyquist_encirclements=count, nyquist_response=nyq, closed_loop_poles=_frozen(cl_poles),
        closed_loop_rhp_poles=z_cl, uncontrolled_modes=_frozen(hidden),
        internal_poles=_frozen(np.concatenate([cl_poles, hidden])), loop_stable=loop_stable,
        stable=stable,
        consistent=consistent, verdict=verdict)


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=complex)
    arr.setflags(write=False)
    return arr


def short_verdict(mr: Margins) -> str:
    """The stability verdict of ``mr`` in a few words, for a table cell: ``"stable"``
    (internally), ``"not internally stable: cart s = 0, 0"`` (the rod loop stable, the cart's
    modes outside it), ``"marginal: 2 poles on the axis"`` or ``"unstable: 2 poles |z| > 1"``.

    Parameters
    ----------
    mr : Margins
    """
    if not isinstance(mr, Margins):
        raise TypeError(f"mr must be a Margins, got {type(mr).__name__}")
    if mr.stable:
        return "stable"
    n_free = mr.uncontrolled_modes.size
    if mr.loop_stable:
        at = ", ".join(["1" if mr.dt else "0"] * n_free)
        return f"not internally stable: cart {'z' if mr.dt else 's'} = {at}"
    n_on = _count_unstable(np.asarray(mr.closed_loop_poles), mr.dt)[1]
    if mr.closed_loop_rhp_poles == 0 and n_on:
        return f"marginal: {n_on} pole{'s' * (n_on > 1)} on the " \
               f"{'unit circle' if mr.dt else 'axis'}"
    z = mr.closed_loop_rhp_poles
    return f"unstable: {z} pole{'s' * (z > 1)} {'|z| > 1' if mr.dt else 'Re s > 0'}"


def margins_rows(results) -> tuple[tuple, list]:
    """``(header, rows)`` of :func:`margins_table`, the cells as strings (for reports).

    Parameters
    ----------
    results : sequence of Margins
    """
    results = list(results)
    for r in results:
        if not isinstance(r, Margins):
            raise TypeError(f"results must hold Margins, got {type(r).__name__}")
    header = ("controller", "GM low", "GM low dB", "GM high", "PM deg", "DM ms", "Ms", "Mt",
              "N+P=Z", "verdict")
    f = _fmt_value
    rows = [(r.controller, f(r.gain_margins[0], fmt="{:.3g}"),
             f(r.gain_margins_db[0], fmt="{:.2f}"), f(r.gain_margins[1], fmt="{:.3g}"),
             f(r.phase_margin, fmt="{:.2f}"), f(r.delay_margin * 1e3, fmt="{:.2f}"),
             f(r.ms, fmt="{:.3f}"), f(r.mt, fmt="{:.3f}"), _nyquist_check(r),
             short_verdict(r))
            for r in results]
    return header, rows


def margins_table(results) -> str:
    """A compact multi-controller table of :class:`Margins` (one row each).

    Parameters
    ----------
    results : sequence of Margins

    Returns
    -------
    str
        Controller and verdict left-aligned, numbers right-aligned; the ``N+P=Z`` column
        reads ``n/a`` where the Nyquist count does not decide (``consistent is None``).
    """
    from analysis.common.tables import format_table

    header, rows = margins_rows(results)
    return format_table(rows, header, left=(0, len(header) - 1))




def sampled_margins(plant, factories, dt) -> dict:
    """The margins of every controller of ``factories`` that offers a linear loop, built at
    the sample time ``dt`` and analysed as the sampled law it runs there.

    A controller whose seam is a continuous transfer function (a PID) is read through
    :class:`analysis.linear.loops.SampledPID` (its difference equation on the zero-order-hold
    plant); a discrete design (LQR, LQG at ``dt``) is analysed as it is. So a verdict, a
    delay margin and a simulation at that rate speak of the same loop.

    Parameters
    ----------
    plant : CartPole
        The design and analysis plant.
    factories : Mapping[str, callable]
        ``name -> factory``, called ``factory(plant, dt=dt)``.
    dt : float
        Controller sample time (s), > 0.

    Returns
    -------
    dict
        ``name -> Margins`` for the controllers that offer a linear loop, or ``name -> str``
        (a one-line reason) for those that cannot be analysed (no linear loop, a design that
        does not exist at that rate).
    """
    from controllers.base import OffersLinearLoop, OutputFeedbackLoop
    from plant.validation import check_positive

    from analysis.linear.loops import SampledPID

    dt = check_positive("dt", dt)
    out = {}
    for name, fac in dict(factories).items():
        if getattr(fac, "offers_linear_loop", True) is False:
            out[name] = "no linear loop (a nonlinear controller)"
            continue
        try:
            ctrl = fac(plant, dt=dt)
        except Exception as exc:        # a design that does not exist at this rate
            out[name] = f"not built at {1 / dt:g} Hz: {type(exc).__name__}"
            continue
        if not isinstance(ctrl, OffersLinearLoop):
            out[name] = "no linear loop (a nonlinear controller)"
            continue
        try:
            if isinstance(ctrl.linear_loop(None), OutputFeedbackLoop) and ctrl.dt is not None:
                ctrl = SampledPID(ctrl)
            out[name] = margins(plant, ctrl)
        except (TypeError, ValueError):
            out[name] = "no linear loop (its law or its estimator is nonlinear)"
    return out
