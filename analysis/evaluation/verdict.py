"""The success verdict: the one rule that says whether a balancing run succeeded.

A run succeeds when all four hold:

* it *completed* (no divergence: :attr:`analysis.evaluation.trajectory.Trajectory.completed`);
* the rod is *balanced*: the largest ``|theta|`` (wrapped to ``[-pi, pi)``) over the closing
  :attr:`Criterion.window` seconds is below :attr:`Criterion.tolerance`;
* the cart has *settled* (judged with a track): its mean speed over the same window,
  ``|x(T) - x(T - window)| / window`` (:func:`end_speed`), is below
  :attr:`Criterion.settled_speed`
  (:data:`SETTLED_SPEED`): a cart still creeping at the end is one a longer run would lose.
  The mean speed measures drift, not the jitter that sensor noise drives;
* the cart stayed *on the track*: ``max |x| <= track`` throughout. Every experiment has a
  track (:data:`DEFAULT_TRACK`, +-5 m, unless it sets its own); only an explicitly unlimited
  track (``inf``, the paper's own rod-only criterion) leaves the cart unjudged, and the
  verdict then says so (:func:`success`'s reason names how far the cart ended).

One tolerance serves the balance test and the comparison's settling time
(:func:`analysis.evaluation.metrics.time_to_balance`): the time after which ``|theta|`` stays below
:attr:`Criterion.tolerance`. A run that fails the balance test while the rod stays bounded
and keeps oscillating is named a limit cycle, with its amplitude (:func:`limit_cycle`).

Each test compares a measured value with a limit; :func:`margins` gives the three graded
inputs beside their limits, and a verdict whose value lies within :data:`MARGINAL_FRACTION`
of a limit is *marginal* (:func:`is_marginal`): a knife-edge pass or failure, printed as such.

The rule lives in :func:`judge` alone. :func:`success` applies it to a recorded
:class:`~analysis.evaluation.trajectory.Trajectory`; :func:`success_mask` applies it to the per-rollout
statistics the batch kernels compute on the fly (the largest wrapped ``|theta|`` and the
cart's mean speed over the window, and ``max |x|``), so that a comparison, a Monte Carlo
and a region of attraction judge alike. To change the criterion, change :data:`DEFAULT_CRITERION` (or pass a
:class:`Criterion`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from plant.validation import check_positive

__all__ = ["Criterion", "DEFAULT_CRITERION", "Verdict", "success", "judge", "success_mask",
           "failure_masks", "tail_max_abs_theta", "describe", "balance_window_start",
           "BALANCE_TOLERANCE", "BALANCE_WINDOW", "DEFAULT_TRACK", "wrap", "limit_cycle",
           "LIMIT_CYCLE_BOUND", "LIMIT_CYCLE_SPAN", "paper_only_reason", "SETTLED_SPEED",
           "end_speed", "MARGINAL_FRACTION", "Margin", "margins", "is_marginal",
           "limit_cycle_amplitude", "LIMIT_CYCLE_FLOOR", "coordinate_inputs", "criterion_on"]

#: |theta| (rad, wrapped) the rod must stay below over the last :data:`BALANCE_WINDOW` s.
BALANCE_TOLERANCE = 0.01
#: Length (s) of the closing window over which the rod must be balanced.
BALANCE_WINDOW = 1.0
#: Mean cart speed (m/s) over the closing window, ``|x(T) - x(T - window)| / window``, below
#: which the cart has settled. At 1 cm/s a cart still covers 0.6 m a minute; the paper PID's
#: carts on the CTMS and Gym plants drift at 0.014-0.085 m/s at the end (their cart modes
#: uncontrolled), while a state-feedback cart has come to rest to well under 1 mm/s.
SETTLED_SPEED = 0.01
#: A verdict whose graded value lies within this fraction of its limit (``|value - limit|
#: <= MARGINAL_FRACTION * limit``) is marginal: 0.0105 rad against 0.01 fails by 5 %, 2.9 m
#: against a 3 m track passes by 3 %; both are flagged.
MARGINAL_FRACTION = 0.05
#: Half-length (m) of the track every experiment judges the cart on unless it sets its own
#: (a lab cart-pole's rail is a metre or a few; 5 m is generous for the paper's 10 kg plant,
#: whose state-feedback controllers stay within 2.5 m from pi/4).
DEFAULT_TRACK = 5.0
#: Largest last-window ``|theta|`` (rad) a failed run may have to be called a limit cycle
#: (a bounded oscillation about upright, not a fall).
LIMIT_CYCLE_BOUND = 0.1
#: Span (s) over which :func:`limit_cycle` counts sign changes: the paper plant's dead-zone
#: cycle under LQR has a period near 2 s, longer than the balance window.
LIMIT_CYCLE_SPAN = 3.0
#: Smallest amplitude (rad) :func:`limit_cycle_amplitude` reports: a tenth of a milliradian,
#: below the rig encoders' 1.5 mrad step and far below the tolerance.
LIMIT_CYCLE_FLOOR = 1e-4


@dataclass(frozen=True)
class Criterion:
    """What success asks of a run (frozen).

    Attributes
    ----------
    tolerance : float
        Wrapped ``|theta|`` (rad) the rod must stay strictly below over the window.
    window : float
        Length (s) of the closing window (the last ``round(window / dt)`` states).
    track : float or None
        Half-length (m) of the cart's track, ``max |x| <= track``; ``None`` (or ``inf``)
        for an unlimited track.
    settled_speed : float
        Mean cart speed over the window (m/s, :func:`end_speed`) that must be strictly
        below it (``inf``: the cart's speed is not judged).
    """

    tolerance: float = BALANCE_TOLERANCE
    window: float = BALANCE_WINDOW
    track: float | None = None
    settled_speed: float = SETTLED_SPEED

    def __post_init__(self):
        object.__setattr__(self, "tolerance", check_positive("tolerance", self.tolerance))
        object.__setattr__(self, "window", check_positive("window", self.window))
        object.__setattr__(self, "settled_speed", check_positive(
            "settled_speed", self.settled_speed, allow_inf=True))
        if self.track is not None:
            object.__setattr__(self, "track", check_positive("track", self.track,
                                                             allow_inf=True))


#: The toolkit's criterion (no track: each experiment adds its own).
DEFAULT_CRITERION = Criterion()


class Verdict(NamedTuple):
    """Outcome of :func:`success`: ``ok`` and, when not, why (``reason``).

    See Also
    --------
    success : makes one
    """

    ok: bool
    reason: str


def describe(criterion: Criterion = DEFAULT_CRITERION, track: float | None = None) -> str:
    """The rule in words, for captions and command-line output.

    Parameters
    ----------
    criterion : Criterion
    track : float or None
        The track half-length to name (default: the criterion's; ``inf``: the rod-only rule;
        ``None`` on both: the rule in general, the cart judged where there is a track).

    Examples
    --------
    >>> describe(track=math.inf)
    'no divergence, |theta| < 0.01 rad over the last second'
    >>> describe(track=5.0)  # doctest: +NORMALIZE_WHITESPACE
    'no divergence, |theta| < 0.01 rad and mean cart speed < 0.01 m/s over the last second,
    |x| <= 5 m throughout'
    """
    track = criterion.track if track is None else track
    last = "second" if criterion.window == 1.0 else f"{criterion.window:g} s"
    text = f"no divergence, |theta| < {criterion.tolerance:g} rad"
    speed = criterion.settled_speed != math.inf
    if track is None:           # the rule in general: the cart judged where there is a track
        text += f" over the last {last}"
        if speed:
            return (text + f"; on a track also a settled cart (mean speed < "
                    f"{criterion.settled_speed:g} m/s over the last {last}) and |x| <= track "
                    "throughout")
        return text + "; on a track also |x| <= track throughout"
    if track != math.inf and speed:
        text += f" and mean cart speed < {criterion.settled_speed:g} m/s"
    text += f" over the last {last}"
    if track != math.inf:
        text += f", |x| <= {track:g} m throughout"
    return text


def balance_window_start(n_steps, dt, window: float = BALANCE_WINDOW) -> int:
    """First state index of the closing window: the last ``round(window / dt)`` states (at
    least state 1). The one convention of :func:`success`, the kernels and the generic path.

    Parameters
    ----------
    n_steps : int
        Steps of the run (states ``0 .. n_steps``).
    dt : float
        Step (s).
    window : float
        Length of the window (s), default :data:`BALANCE_WINDOW`.
    """
    return max(1, n_steps - int(round(window / dt)) + 1)


def _criterion(criterion, track) -> Criterion:
    if criterion is None:
        criterion = DEFAULT_CRITERION
    elif not isinstance(criterion, Criterion):
        raise TypeError(f"criterion must be a Criterion or None, got "
                        f"{type(criterion).__name__}")
    if track is not None:
        criterion = Criterion(criterion.tolerance, criterion.window, track,
                              criterion.settled_speed)
    return criterion


def _judges_cart(criterion: Criterion) -> bool:
    """Whether the criterion judges the cart (a finite track): an unlimited track is the
    paper's rod-only rule, which judges neither where the cart goes nor how fast."""
    return criterion.track is not None and criterion.track != math.inf


def _judges_speed(criterion: Criterion) -> bool:
    """Whether the criterion judges the cart's speed: on a finite track, with a finite
    :attr:`Criterion.settled_speed` (``inf``: not judged, whatever the speed measured, NaN
    for a plant whose actuated coordinate is an angle)."""
    return _judges_cart(criterion) and criterion.settled_speed != math.inf


def judge(completed: bool, message: str, tail_max_abs_theta: float, max_abs_x: float,
          end_speed: float, criterion: Criterion = DEFAULT_CRITERION, *,
          names: tuple = ("theta", "cart", "x")) -> Verdict:
    """The rule itself, on its inputs.

    Parameters
    ----------
    completed : bool
        Whether the run finished without diverging.
    message : str
        Why it ended (the reason given when it did not complete).
    tail_max_abs_theta : float
        Largest wrapped ``|theta|`` (rad) over the closing window (read only when completed).
    max_abs_x : float
        Largest ``|x|`` (m) over the run.
    end_speed : float
        The cart's mean speed (m/s) over the closing window (:func:`end_speed`; read only
        when completed).
    criterion : Criterion
    names : tuple of 3 str
        How the reasons name the angle, the settling coordinate and the position (the
        cart-pole's ``theta``, ``cart`` and ``x``; on a mechanism the worst angle's deviation,
        the actuated coordinate and the worst position, :func:`success`).

    Returns
    -------
    Verdict
        ``reason`` names every test that failed (``"balanced"`` on success), each with its
        value and limit to four significant figures (0.01003 is not printed "0.0100").
    """
    angle, cart, position = names
    reasons = []
    if not completed:
        reasons.append(message)
    else:
        if not tail_max_abs_theta < criterion.tolerance:
            reasons.append(f"not balanced: max |{angle}| = {tail_max_abs_theta:.4g} rad in the "
                           f"last {criterion.window:g} s (needs < {criterion.tolerance:g})")
        if _judges_speed(criterion) and not end_speed < criterion.settled_speed:
            reasons.append(f"{cart} not settled: {end_speed:.4g} m/s (needs < "
                           f"{criterion.settled_speed:g})")
    track = criterion.track
    if track is not None and max_abs_x > track:
        reasons.append(f"left the track: max |{position}| = {max_abs_x:.4g} m > {track:g} m")
    return Verdict(not reasons, "; ".join(reasons) if reasons else "balanced")


def wrap(theta):
    """``theta`` wrapped to ``[-pi, pi)``; values already there are returned unchanged (bit
    for bit), so a rod that never turns over is measured on its raw angle.

    Parameters
    ----------
    theta : array_like
        Angles (rad).

    Returns
    -------
    ndarray
    """
    a = np.asarray(theta, dtype=float)
    return np.where((a >= -math.pi) & (a < math.pi), a,
                    (a + math.pi) % (2 * math.pi) - math.pi)


def _cycle(traj, criterion):
    """``(amplitude, sign changes, span steps, window steps)`` of a persistent oscillation
    over the closing window, or None (see :func:`limit_cycle_amplitude`)."""
    n = traj.n_steps
    k = int(round(criterion.window / traj.dt))
    span = max(k, int(round(LIMIT_CYCLE_SPAN / traj.dt)))
    if not traj.completed or n < k + span or k < 2:
        return None
    th = wrap(traj.s[:, 2])
    last, before = th[n - k + 1:], th[n - k - span + 1:n - k + 1]
    recent = th[n - span + 1:]
    amp = float(np.max(np.abs(last)))
    changes = int(np.count_nonzero(np.diff(np.signbit(recent[recent != 0.0]))))
    if not (LIMIT_CYCLE_FLOOR <= amp < LIMIT_CYCLE_BOUND) or changes < 2 \
            or amp < 0.8 * float(np.max(np.abs(before))):
        return None
    return amp, changes, span, k


def limit_cycle_amplitude(traj, criterion: Criterion = DEFAULT_CRITERION) -> float:
    """The amplitude (rad) of a persistent oscillation of the rod about upright, reported
    apart from the verdict: the largest wrapped ``|theta|`` of the closing window when the
    rod stays within :data:`LIMIT_CYCLE_BOUND`, changes sign at least twice over the last
    :data:`LIMIT_CYCLE_SPAN` seconds and does not decay (the window's peak is at least 80 %
    of the peak over the span before it); 0.0 otherwise (and below
    :data:`LIMIT_CYCLE_FLOOR`). A success may hold a cycle below the tolerance.

    Parameters
    ----------
    traj : Trajectory
    criterion : Criterion
        Its window is the one examined.

    Returns
    -------
    float
    """
    cycle = _cycle(traj, criterion)
    return 0.0 if cycle is None else cycle[0]


def limit_cycle(traj, criterion: Criterion = DEFAULT_CRITERION, dead_zone: float = 0.0):
    """Whether a completed run that is not balanced is a *limit cycle*: over the closing
    window the rod stays within :data:`LIMIT_CYCLE_BOUND` of upright; it changes sign at
    least twice over the last :data:`LIMIT_CYCLE_SPAN` seconds; and it does not decay (the
    window's peak is at least 80 % of the peak over the span before it).

    Parameters
    ----------
    traj : Trajectory
    criterion : Criterion
        Its window is the one examined.
    dead_zone : float
        The plant's dry-friction dead zone (N, ``mu (M+m) g``; 0: none). When the applied
        force sits inside it for part of the window, the text names it as the cause.

    Returns
    -------
    str or None
        The reason text (e.g. ``"limit cycle of 0.0205 rad from the friction dead zone (3
        sign changes in the last 3 s, not decaying, |u| inside the 29.4 N dead zone 44 % of
        the time)"``), or ``None``.
    """
    cycle = _cycle(traj, criterion)
    if cycle is None or cycle[0] < criterion.tolerance:
        return None
    amp, changes, span, k = cycle
    n = traj.n_steps
    detail = (f"{changes} sign changes in the last {span * traj.dt:g} s, not decaying")
    cause = ""
    if dead_zone > 0.0:
        inside = float(np.mean(np.abs(traj.u[n - k:]) < dead_zone))
        if inside > 0.0:
            cause = " from the friction dead zone"
            detail += (f", |u| inside the {dead_zone:.3g} N dead zone {100 * inside:.0f} % "
                       "of the time")
    return f"limit cycle of {amp:.3g} rad{cause} ({detail})"


def paper_only_reason(final_abs_x: float) -> str:
    """The verdict's words for a run balanced on an unlimited track (the paper's rod-only
    criterion) whose cart ends beyond :data:`DEFAULT_TRACK`.

    Parameters
    ----------
    final_abs_x : float
        ``|x|`` of the last state (m).

    Examples
    --------
    >>> paper_only_reason(79.3)
    "balances the rod; the cart ends 79.3 m away; a success by the paper's criterion only"
    """
    return (f"balances the rod; the cart ends {final_abs_x:.3g} m away; a success by the "
            "paper's criterion only")


def tail_max_abs_theta(traj, n_steps: int | None = None,
                       window: float = BALANCE_WINDOW) -> float:
    """The largest ``|theta|``, wrapped to ``[-pi, pi)``, over the closing window of a
    trajectory: the balance input of :func:`judge`.

    An angle already in ``[-pi, pi)`` is taken as it is, so ``|theta| = 0.01`` exactly is not
    below a 0.01 tolerance. The fused kernels compute the same input on the fly with
    :func:`controllers.pid.wrap_angle`, whose ``(a + pi) - pi`` can differ from ``a`` by one
    rounding (about 4e-16 rad); only a run within that of the tolerance can be judged
    differently there.

    Parameters
    ----------
    traj : Trajectory
    n_steps : int or None
        Steps the run was asked for (default: those it took); the window counts back from
        there, so a run that stopped before the window has none (0.0, as the kernels say).
    window : float
        Length of the window (s).
    """
    n = traj.n_steps if n_steps is None else int(n_steps)
    a = traj.s[balance_window_start(n, traj.dt, window):, 2]
    if a.size == 0:
        return 0.0
    return float(np.max(np.abs(wrap(a))))


def end_speed(traj, n_steps: int | None = None, window: float = BALANCE_WINDOW) -> float:
    """The cart's mean speed over the closing window: ``|x_n - x_j| / ((n - j) dt)`` with
    ``j = balance_window_start(n) - 1`` the state just before the window, the settled-cart
    input of :func:`judge`. A mean over the window measures drift and not the jitter that
    noise drives (a noisy LQG cart's estimated ``|x_dot|`` peaks at tenths of a metre per
    second while the cart stays put).

    The fused kernels compute the same expression on the fly (``ST_END_SPEED``); a run that
    stopped before the window's end has none (0.0, as the kernels say).

    Parameters
    ----------
    traj : Trajectory
    n_steps : int or None
        Steps the run was asked for (default: those it took).
    window : float
        Length of the window (s).
    """
    n = traj.n_steps if n_steps is None else int(n_steps)
    j = balance_window_start(n, traj.dt, window) - 1
    if traj.n_steps < n or n <= j:
        return 0.0
    return float(abs(traj.s[n, 0] - traj.s[j, 0]) / ((n - j) * traj.dt))


class Margin(NamedTuple):
    """One graded test of the verdict: its measured ``value`` against its ``limit``.

    Attributes
    ----------
    test : str
        ``"balanced"`` (|theta| of the window, rad), ``"settled"`` (the cart's mean speed
        over the window, m/s) or ``"on track"`` (max |x|, m).
    value, limit : float
    unit : str
    """

    test: str
    value: float
    limit: float
    unit: str

    @property
    def passed(self) -> bool:
        """Whether the value meets the limit (strictly below; ``<=`` for the track)."""
        return self.value <= self.limit if self.test == "on track" else self.value < self.limit

    @property
    def relative(self) -> float:
        """``(limit - value) / limit``: the share of the limit to spare (negative: by how
        much it is exceeded)."""
        return (self.limit - self.value) / self.limit

    def text(self) -> str:
        """``"0.01003 vs 0.01 rad"``: the value to four significant figures beside its
        limit."""
        return f"{self.value:.4g} vs {self.limit:g} {self.unit}"


def margins(tail_max_abs_theta: float, end_speed: float, max_abs_x: float,
            criterion: Criterion = DEFAULT_CRITERION) -> tuple:
    """The graded inputs of a completed run's verdict beside their limits.

    Parameters
    ----------
    tail_max_abs_theta, end_speed, max_abs_x : float
        As in :func:`judge`.
    criterion : Criterion
        Its track is judged only when finite.

    Returns
    -------
    tuple of Margin
        ``balanced``, ``settled`` (when the criterion judges the speed) and ``on track``
        (with a finite track); values that are NaN are left out.

    Examples
    --------
    >>> [m.text() for m in margins(0.01003, 0.002, 3.011, Criterion(track=3.0))]
    ['0.01003 vs 0.01 rad', '0.002 vs 0.01 m/s', '3.011 vs 3 m']
    """
    out = []
    if not math.isnan(tail_max_abs_theta):
        out.append(Margin("balanced", float(tail_max_abs_theta), criterion.tolerance, "rad"))
    if _judges_speed(criterion) and not math.isnan(end_speed):
        out.append(Margin("settled", float(end_speed), criterion.settled_speed,
                          "m/s"))
    track = criterion.track
    if track is not None and track != math.inf and not math.isnan(max_abs_x):
        out.append(Margin("on track", float(max_abs_x), float(track), "m"))
    return tuple(out)


def is_marginal(tests, fraction: float = MARGINAL_FRACTION) -> bool:
    """Whether a completed run's verdict is marginal: a change of at most ``fraction`` of a
    limit would flip it. A success is marginal when one of its tests lies within
    ``fraction`` of its limit; a failure when every test it fails does.

    Parameters
    ----------
    tests : sequence of Margin
        :func:`margins` of the run.
    fraction : float
        Default :data:`MARGINAL_FRACTION`, in (0, 1).

    Examples
    --------
    >>> is_marginal([Margin("balanced", 0.01003, 0.01, "rad")])     # fails by 0.3 %
    True
    >>> is_marginal([Margin("balanced", 0.002, 0.01, "rad"), Margin("on track", 2.9, 3.0, "m")])
    True
    >>> is_marginal([Margin("balanced", 0.0101, 0.01, "rad"), Margin("on track", 4.0, 3.0, "m")])
    False
    """
    if not (isinstance(fraction, (int, float)) and 0.0 < fraction < 1.0):
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    tests = tuple(tests)
    near = [abs(m.relative) <= fraction for m in tests]
    failed = [k for k, m in zip(near, tests) if not m.passed]
    return all(failed) if failed else any(near)


def success(traj, track: float | None = None, *, criterion: Criterion | None = None,
            dead_zone: float = 0.0, coordinates=None) -> Verdict:
    """The toolkit's one definition of a successful run, on a recorded trajectory.

    Parameters
    ----------
    traj : Trajectory
    track : float or None
        Half-length of the cart's track (m); ``None`` for an unlimited track (or the
        criterion's own track).
    criterion : Criterion or None
        Default :data:`DEFAULT_CRITERION`.
    dead_zone : float
        The plant's dry-friction dead zone (N), named in a limit cycle's reason
        (:func:`limit_cycle`).
    coordinates : analysis.evaluation.coordinates.Coordinates or None
        What the state's columns are (:func:`analysis.evaluation.coordinates.coordinates_of`
        of the plant); ``None`` or the cart-pole's (``is_cart_pole``): the cart-pole's rule
        as below. On another
        plant the same rule (:func:`judge`) reads every named coordinate: *balanced* when
        every angle's wrapped deviation from its target stays below the tolerance over the
        window (the reason names the worst angle), *settled* when the actuated coordinate
        is a position whose mean speed over the window is below the limit (an actuated
        angle is judged as an angle), and *on the track* when every position coordinate
        keeps ``|q| <= track`` throughout; a plant without positions has no track (the
        verdict judges its angles alone).

    Returns
    -------
    Verdict
        ``ok`` is True when the run completed without divergence, ``|theta|`` wrapped to
        ``[-pi, pi)`` stays below the tolerance at every sample of the window, and
        ``|x| <= track`` throughout (with a track); see :func:`judge`. A bounded, persistent
        oscillation is named (:func:`limit_cycle`); a success on an unlimited track whose
        cart ends beyond :data:`DEFAULT_TRACK` says it is one by the paper's rod-only
        criterion only (:func:`paper_only_reason`).

    See Also
    --------
    Verdict : the record it returns
    compute_metrics : the metrics of the same run
    """
    from analysis.evaluation.trajectory import Trajectory

    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    crit = _criterion(criterion, track)
    if coordinates is not None and not coordinates.is_cart_pole:
        return _success_on(traj, crit, coordinates)
    tail = tail_max_abs_theta(traj, window=crit.window) if traj.completed else math.nan
    speed = end_speed(traj, window=crit.window) if traj.completed else math.nan
    x_max = float(np.max(np.abs(traj.s[:, 0]))) if crit.track is not None else math.nan
    verdict = judge(traj.completed, traj.message, tail, x_max, speed, crit)
    if verdict.ok:
        x_end = abs(float(traj.s[-1, 0]))
        if (crit.track is None or crit.track == math.inf) and x_end > DEFAULT_TRACK:
            return Verdict(True, paper_only_reason(x_end))
        return verdict
    if traj.completed and not tail < crit.tolerance:
        cycle = limit_cycle(traj, crit, dead_zone)
        if cycle is not None:
            pieces = verdict.reason.split("; ")
            pieces[0] = "not balanced: " + cycle
            return Verdict(False, "; ".join(pieces))
    return verdict


def coordinate_inputs(traj, coordinates, window: float = BALANCE_WINDOW) -> dict:
    """The graded inputs of the verdict on a plant's named coordinates (see :func:`success`):
    ``tail`` (the largest wrapped angle deviation over the closing window) and ``angle`` (whose),
    ``max_abs_x`` (the largest ``|q|`` of a position coordinate over the run) and
    ``position`` (whose), ``end_speed`` (the actuated position's mean speed over the window,
    :func:`end_speed` on its column; NaN when the actuated coordinate is an angle).

    Parameters
    ----------
    traj : Trajectory
    coordinates : analysis.evaluation.coordinates.Coordinates
    window : float
        Length of the closing window (s).

    Returns
    -------
    dict
    """
    if traj.s.shape[1] != coordinates.n_states:
        raise ValueError(f"traj has {traj.s.shape[1]} states, but {coordinates.plant} has "
                         f"{coordinates.n_states} ({', '.join(coordinates.state_names)})")
    n = traj.n_steps
    out = {"tail": math.nan, "angle": "", "max_abs_x": math.nan, "position": "",
           "end_speed": math.nan}
    if traj.completed:
        window_states = traj.s[balance_window_start(n, traj.dt, window):]
        tail, angle = 0.0, ""
        for name in coordinates.angles:
            v = float(np.max(np.abs(coordinates.deviation(window_states, name))))
            if not angle or v > tail:
                tail, angle = v, name
        out.update(tail=tail, angle=angle)
        if coordinates.settles:
            j = balance_window_start(n, traj.dt, window) - 1
            col = coordinates.index(coordinates.actuated)
            out["end_speed"] = (0.0 if n <= j else
                                float(abs(traj.s[n, col] - traj.s[j, col]) / ((n - j) * traj.dt)))
    for name in coordinates.positions:
        v = float(np.max(np.abs(traj.s[:, coordinates.index(name)])))
        if math.isnan(out["max_abs_x"]) or v > out["max_abs_x"]:
            out.update(max_abs_x=v, position=name)
    return out


def criterion_on(criterion: Criterion, coordinates) -> Criterion:
    """``criterion`` as it applies to a plant's named coordinates: without a position
    coordinate nothing runs on a track (no track, the angles alone); with an actuated angle
    nothing is to settle (the speed unjudged, the angle judged as every angle); otherwise
    ``criterion`` itself.

    Parameters
    ----------
    criterion : Criterion
    coordinates : analysis.evaluation.coordinates.Coordinates
    """
    if not coordinates.positions:       # nothing runs on a track: the angles alone
        return Criterion(criterion.tolerance, criterion.window, None, criterion.settled_speed)
    if not coordinates.settles:         # an actuated angle is judged as an angle
        return Criterion(criterion.tolerance, criterion.window, criterion.track, math.inf)
    return criterion


def _success_on(traj, crit: Criterion, coords) -> Verdict:
    """:func:`success` on a plant's named coordinates (not the cart-pole's)."""
    crit = criterion_on(crit, coords)
    got = coordinate_inputs(traj, coords, crit.window)
    angle = coords.label(got["angle"]) if got["angle"] else "angle"
    names = (angle, coords.actuated, got["position"] or "x")
    verdict = judge(traj.completed, traj.message, got["tail"], got["max_abs_x"],
                    got["end_speed"], crit, names=names)
    if verdict.ok and (crit.track is None or crit.track == math.inf) and coords.settles:
        x_end = abs(float(traj.s[-1, coords.index(coords.actuated)]))
        if crit.track == math.inf and x_end > DEFAULT_TRACK:
            return Verdict(True, paper_only_reason(x_end))
    return verdict


def failure_masks(completed, tail_max_abs_theta, max_abs_x, end_speed,
                  criterion: Criterion = DEFAULT_CRITERION) -> dict:
    """Which rollouts fail which test of the rule, from per-rollout statistics (arrays).

    Parameters
    ----------
    completed : array_like of bool
    tail_max_abs_theta, max_abs_x, end_speed : array_like
        As in :func:`judge`, one per rollout.
    criterion : Criterion

    Returns
    -------
    dict
        ``"diverged"``, ``"not balanced"`` and ``"not settled"`` (completed but failing that
        test) and ``"off track"`` boolean arrays; a rollout may fail several.
    """
    completed = np.asarray(completed, dtype=bool)
    tail = np.asarray(tail_max_abs_theta, dtype=float)
    x = np.asarray(max_abs_x, dtype=float)
    speed = np.asarray(end_speed, dtype=float)
    track = math.inf if criterion.track is None else criterion.track
    return {"diverged": ~completed,
            "not balanced": completed & ~(tail < criterion.tolerance),
            "not settled": completed & ~(speed < criterion.settled_speed)
            & _judges_speed(criterion),
            "off track": ~(x <= track)}


def success_mask(completed, tail_max_abs_theta, max_abs_x, end_speed,
                 criterion: Criterion = DEFAULT_CRITERION) -> np.ndarray:
    """:func:`judge`'s ``ok`` for many rollouts at once, from their statistics.

    Parameters
    ----------
    completed, tail_max_abs_theta, max_abs_x, end_speed : array_like
        One per rollout (see :func:`failure_masks`).
    criterion : Criterion

    Returns
    -------
    ndarray of bool
    """
    fails = failure_masks(completed, tail_max_abs_theta, max_abs_x, end_speed,
                          criterion)
    return ~(fails["diverged"] | fails["not balanced"] | fails["not settled"]
             | fails["off track"])
