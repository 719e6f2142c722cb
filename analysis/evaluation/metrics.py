"""Performance metrics of a rollout.

The paper's convention: errors are taken over the N states *after* each step
(``s[1:]``, not ``s0``), the error being the rod angle itself (target 0). Integral measures
use the rectangle rule on the same samples, ``ISE = sum(theta_k^2) dt`` for k = 1..N, with
``t_k = k dt`` for ITAE.

The comparison adds one cost for every controller and scenario, :func:`quadratic_cost`
(``J = integral of s'Qs + R u^2 dt`` with the fixed weights :data:`COST_Q`, :data:`COST_R`),
the time spent at the force limit (:func:`time_saturated`), and the time to balance
(:func:`time_to_balance`, the settling time on the success tolerance). Where the rod may turn
over, angles are measured wrapped to ``[-pi, pi)`` (``compute_metrics(traj, wrap=True)``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from analysis.evaluation.coordinates import Coordinates, angle_error
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import BALANCE_TOLERANCE, wrap as _wrap

__all__ = ["Metrics", "compute_metrics", "time_to_balance", "WEIGHTINGS",
           "quadratic_cost", "time_saturated", "COST_Q", "COST_R", "describe_cost",
           "error_measure", "ERROR_MEASURES", "rmse_from_sums", "mae_from_sums",
           "ise_from_sums", "iae_from_sums", "itae_from_sums", "CoordinateMetrics",
           "coordinate_metrics", "cost_weights"]

#: State weights of the comparison's common cost :func:`quadratic_cost`, on ``[x, x_dot,
#: theta, theta_dot]``: Bryson's rule with 1 m of cart, 1 m/s, 0.1 rad of rod and 1 rad/s as
#: the deviations that cost 1 per second each (so the rod counts 100 times the cart).
COST_Q = (1.0, 1.0, 100.0, 1.0)
#: Force weight of :func:`quadratic_cost` (1/N^2): 100 N held for 1 s costs 1, as 0.1 rad
#: held for 1 s does.
COST_R = 1e-4
#: The weightings a ranking is checked under: name -> ``(Q, R)`` of :func:`quadratic_cost`.
#: ``"common"`` is the comparison's cost; ``"cart x10"`` weights the cart's position and
#: speed ten times; ``"force x10"`` weights the force ten times. A ranking that holds under
#: all three does not hang on the choice of weights.
WEIGHTINGS = {
    "common": (COST_Q, COST_R),
    "cart x10": ((10.0, 10.0, 100.0, 1.0), COST_R),
    "force x10": (COST_Q, 10 * COST_R),
}

# --------------------------------------------------------------------------------------------
# The error measures of theta, each defined once, from the sums every rollout path keeps:
# sum theta_k^2, sum |theta_k| and sum t_k |theta_k| over k = 1..N. compute_metrics, the batch
# results and the tuning objective all call these.
# --------------------------------------------------------------------------------------------


def rmse_from_sums(sum_sq, n):
    """The paper's RMSE, ``sqrt(sum theta_k^2 / N)``.

    Parameters
    ----------
    sum_sq : float or ndarray
        ``sum theta_k^2`` over the N recorded states.
    n : int
        N.
    """
    return np.sqrt(sum_sq / n)


def mae_from_sums(sum_abs, n):
    """The paper's MAE, ``sum |theta_k| / N``.

    Parameters
    ----------
    sum_abs : float or ndarray
        ``sum |theta_k|``.
    n : int
        N.
    """
    return sum_abs / n


def ise_from_sums(sum_sq, dt):
    """Integral of squared error by the rectangle rule, ``sum theta_k^2 dt`` (rad^2 s).

    Parameters
    ----------
    sum_sq : float or ndarray
        ``sum theta_k^2``.
    dt : float
        Step (s).
    """
    return sum_sq * dt


def iae_from_sums(sum_abs, dt):
    """Integral of absolute error, ``sum |theta_k| dt`` (rad s).

    Parameters
    ----------
    sum_abs : float or ndarray
        ``sum |theta_k|``.
    dt : float
        Step (s).
    """
    return sum_abs * dt


def itae_from_sums(sum_t_abs, dt):
    """Integral of time-weighted absolute error, ``sum t_k |theta_k| dt`` (rad s^2).

    Parameters
    ----------
    sum_t_abs : float or ndarray
        ``sum t_k |theta_k|`` with ``t_k = k dt``.
    dt : float
        Step (s).
    """
    return sum_t_abs * dt


#: error measure -> (function, the sum it reads: "sq", "abs" or "t_abs", the scale: "n"/"dt")
ERROR_MEASURES = {
    "rmse": (rmse_from_sums, "sq", "n"),
    "mae": (mae_from_sums, "abs", "n"),
    "ise": (ise_from_sums, "sq", "dt"),
    "iae": (iae_from_sums, "abs", "dt"),
    "itae": (itae_from_sums, "t_abs", "dt"),
}


def error_measure(name, sums, n, dt):
    """The error measure ``name`` from ``sums = {"sq": .., "abs": .., "t_abs": ..}``.

    Parameters
    ----------
    name : {"rmse", "mae", "ise", "iae", "itae"}
    sums : mapping
        The three sums (floats or arrays).
    n : int
        Number of recorded states N.
    dt : float
        Step (s).
    """
    fn, key, scale = ERROR_MEASURES[name]
    return fn(sums[key], n if scale == "n" else dt)


@dataclass(frozen=True)
class Metrics:
    """Scalar measures of one rollout (angles in rad, forces in N, SI throughout).

    Attributes
    ----------
    rmse, mae : float
        Root-mean-square and mean absolute theta over ``s[1:]`` (the paper's RMSE/MAE).
    ise, iae, itae : float
        Integral of squared, absolute and time-weighted absolute theta (rad^2 s, rad s,
        rad s^2).
    settling_time : float
        The time to balance (:func:`time_to_balance`): the first time after which wrapped
        ``|theta|`` stays below the success tolerance; ``inf`` if it never does. The
        toolkit's one settling time.
    overshoot : float
        Largest excursion of theta past zero, opposite to its initial sign, in % of
        ``|theta0|`` (0 when theta0 = 0; ``inf`` only when that ratio exceeds the float
        range, for a subnormal theta0). All other measures of a successful run are finite.
    peak_force, rms_force : float
        ``max |u|`` and RMS of the applied force.
    control_energy : float
        ``sum(u^2) dt`` (N^2 s).
    max_cart_excursion : float
        ``max |x|`` over the run (m).
    final_cart_position, final_cart_speed, final_theta : float
        The last state's x, x_dot and theta.
    success : bool
        Whether the rollout completed.

    See Also
    --------
    compute_metrics : computes them
    """

    rmse: float
    mae: float
    ise: float
    iae: float
    itae: float
    settling_time: float
    overshoot: float
    peak_force: float
    rms_force: float
    control_energy: float
    max_cart_excursion: float
    final_cart_position: float
    final_cart_speed: float
    final_theta: float
    success: bool

    def as_dict(self) -> dict:
        """The metrics as a plain dictionary."""
        return asdict(self)


def time_to_balance(traj: Trajectory, tolerance: float = BALANCE_TOLERANCE,
                    coordinates: Coordinates | None = None) -> float:
    """The first time after which ``|theta|`` (wrapped to ``[-pi, pi)``) stays strictly
    below ``tolerance`` to the end of the run: the comparison's settling time, on the same
    band as the success test (``inf`` if the last state is outside it, or the run stopped
    early). The toolkit's one settling time: the comparison's rows, :class:`Metrics` and
    the batch kernels (:attr:`analysis.simulation.batch.BatchResult.settling_time`) all use it.

    Parameters
    ----------
    traj : Trajectory
    tolerance : float
        Band (rad), default :data:`analysis.evaluation.verdict.BALANCE_TOLERANCE`.
    coordinates : analysis.evaluation.coordinates.Coordinates or None
        On a plant other than the cart-pole, the band holds every angle's wrapped deviation
        from its target (:func:`analysis.evaluation.coordinates.angle_error`), as the
        verdict judges it.
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    if not traj.completed:
        return math.inf
    if coordinates is not None and not coordinates.is_cart_pole:
        error = angle_error(traj.s, coordinates)
    else:
        error = np.abs(_wrap(traj.s[:, 2]))
    outside = np.nonzero(~(error < tolerance))[0]
    if outside.size == 0:
        return float(traj.t[0])
    last = outside[-1]
    return math.inf if last == traj.s.shape[0] - 1 else float(traj.t[last + 1])


def quadratic_cost(traj: Trajectory, Q=COST_Q, R: float = COST_R,
                   coordinates: Coordinates | None = None) -> float:
    """The common cost ``J = sum_k (s_k' Q s_k + R u_{k-1}^2) dt`` over k = 1..N, the
    rectangle rule of ``integral of s'Qs + R u^2 dt`` on the same samples as the paper's
    errors (theta wrapped to ``[-pi, pi)``; ``u`` the applied force).

    Parameters
    ----------
    traj : Trajectory
    Q : sequence of floats
        Diagonal state weights, one per state (default :data:`COST_Q`; a mechanism's from
        :func:`cost_weights`).
    R : float
        Force weight (default :data:`COST_R`).
    coordinates : analysis.evaluation.coordinates.Coordinates or None
        On a plant other than the cart-pole, ``s`` is the deviation from the target, each
        angle's wrapped.

    Returns
    -------
    float
        ``nan`` for a run that did not complete (its cost over a shorter time would look
        cheap).
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    n_states = traj.s.shape[1]
    q = np.asarray(Q, dtype=float)
    if q.shape != (n_states,) or not np.all(np.isfinite(q)) or np.any(q < 0):
        raise ValueError(f"Q must be {n_states} finite weights >= 0, got {Q!r}")
    if not (isinstance(R, (int, float)) and math.isfinite(R) and R >= 0):
        raise ValueError(f"R must be a finite weight >= 0, got {R!r}")
    if not traj.completed or traj.n_steps == 0:
        return math.nan
    if coordinates is not None and not coordinates.is_cart_pole:
        s = np.stack([coordinates.deviation(traj.s[1:], name)
                      for name in coordinates.state_names], axis=1)
        return float((np.sum(s * s * q) + R * np.sum(traj.u * traj.u)) * traj.dt)
    s = np.array(traj.s[1:], dtype=float)
    s[:, 2] = _wrap(s[:, 2])
    return float((np.sum(s * s * q) + R * np.sum(traj.u * traj.u)) * traj.dt)


def describe_cost(Q=COST_Q, R: float = COST_R) -> str:
    """The cost in words, for captions.

    Parameters
    ----------
    Q : sequence of 4 floats
    R : float

    Examples
    --------
    >>> describe_cost()
    "J = integral of s'Qs + R u^2 dt, Q = diag(1, 1, 100, 1), R = 0.0001"
    """
    return (f"J = integral of s'Qs + R u^2 dt, Q = diag({', '.join(f'{v:g}' for v in Q)}), "
            f"R = {R:g}")


def time_saturated(traj: Trajectory, force_limit: float) -> float:
    """Time (s) the applied force spends at the actuator limit, ``|u| >= force_limit``
    (to one part in 1e9); 0 for an unlimited actuator.

    Parameters
    ----------
    traj : Trajectory
    force_limit : float
        The plant's ``force_limit`` (N), > 0, may be inf.
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    if not (isinstance(force_limit, (int, float)) and force_limit > 0):
        raise ValueError(f"force_limit must be > 0 (N), got {force_limit!r}")
    if not math.isfinite(force_limit):
        return 0.0
    return float(np.count_nonzero(np.abs(traj.u) >= force_limit * (1 - 1e-9)) * traj.dt)


def compute_metrics(traj: Trajectory, *, wrap: bool = False) -> Metrics:
    """All :class:`Metrics` of a :class:`Trajectory`.

    Parameters
    ----------
    traj : Trajectory
    wrap : bool
        Measure theta wrapped to ``[-pi, pi)`` (for a rod that may turn over: a rod that ends
        near 2 pi is upright). Angles already in that range are unchanged, so a run that never
        turns over gives the same numbers either way.

    See Also
    --------
    Metrics : the record it returns
    success : the verdict on the same run
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    if wrap and np.any(np.abs(traj.s[:, 2]) >= math.pi):
        s = np.array(traj.s, dtype=float)
        s[:, 2] = _wrap(s[:, 2])
        traj = replace(traj, s=s)
    th = traj.s[1:, 2]
    u = traj.u
    dt = traj.dt
    n = th.size
    if n == 0:
        raise ValueError("traj has no steps to measure")
    t = traj.t[1:]
    a = np.abs(th)
    th0 = traj.s[0, 2]
    if th0 != 0.0:
        opposite = -np.sign(th0) * traj.s[:, 2]
        overshoot = max(0.0, float(opposite.max())) / abs(th0) * 100.0
    else:
        overshoot = 0.0
    with np.errstate(over="ignore", invalid="ignore"):    # reported below, naming traj
        out = _metrics(traj, th, u, dt, t, a, n, overshoot)
    if traj.completed:
        # Trajectory bounds a completed run's states and forces, so only a user-built one
        # with a huge dt or t can get here
        bad = [k for k, v in out.as_dict().items()
               if k not in ("settling_time", "overshoot", "success") and not math.isfinite(v)]
        if bad or math.isnan(out.overshoot):
            raise ValueError(f"traj: its metrics {', '.join(bad) or 'overshoot'} are not finite "
                             "(dt or t too large for the float range)")
    return out


def _metrics(traj, th, u, dt, t, a, n, overshoot) -> Metrics:
    """The measures from the prepared arrays (see :func:`compute_metrics`)."""
    sums = {"sq": np.sum(th * th), "abs": np.sum(a), "t_abs": np.sum(t * a)}
    err = {name: float(error_measure(name, sums, n, dt)) for name in ERROR_MEASURES}
    return Metrics(
        **err,
        settling_time=time_to_balance(traj),
        overshoot=overshoot,
        peak_force=float(np.max(np.abs(u))),
        rms_force=float(np.sqrt(np.mean(u * u))),
        control_energy=float(np.sum(u * u) * dt),
        max_cart_excursion=float(np.max(np.abs(traj.s[:, 0]))),
        final_cart_position=float(traj.s[-1, 0]),
        final_cart_speed=float(traj.s[-1, 1]),
        final_theta=float(traj.s[-1, 2]),
        success=traj.completed,
    )


def cost_weights(coordinates: Coordinates, force_limit: float,
                 weighting: str = "common") -> tuple:
    """The weights ``(Q, R)`` of :func:`quadratic_cost` on a plant's named coordinates, by
    the rule :data:`COST_Q` and :data:`COST_R` follow for the cart-pole: Bryson's rule with
    0.1 rad of every angle, 1 m of every position and 1 unit/s of every velocity costing 1
    per second, and a fifth of the actuator's limit held for 1 s costing 1 (100 N of the
    paper's 500 N; :data:`COST_R` for an unlimited actuator). On the cart-pole's coordinates
    this is :data:`WEIGHTINGS` itself.

    Parameters
    ----------
    coordinates : analysis.evaluation.coordinates.Coordinates
    force_limit : float
        The plant's input limit (> 0, may be inf).
    weighting : str
        A key of :data:`WEIGHTINGS`: ``"cart x10"`` weights every position and its velocity
        ten times, ``"force x10"`` the input ten times.

    Returns
    -------
    tuple
        ``(Q, R)``, ``Q`` one weight per state.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {', '.join(map(repr, WEIGHTINGS))}; got "
                         f"{weighting!r}")
    if coordinates.is_cart_pole:
        return WEIGHTINGS[weighting]
    if not (isinstance(force_limit, (int, float)) and force_limit > 0):
        raise ValueError(f"force_limit must be > 0, got {force_limit!r}")
    cart = 10.0 if weighting == "cart x10" else 1.0
    q = []
    for name in coordinates.state_names:
        coord = name[:-4] if name.endswith("_dot") and name[:-4] in coordinates.coordinates \
            else name
        if name == coord and coord in coordinates.angles:
            q.append(100.0)
        else:
            q.append(cart if coord in coordinates.positions else 1.0)
    r = COST_R if not math.isfinite(force_limit) else (5.0 / force_limit) ** 2
    return tuple(q), (10.0 * r if weighting == "force x10" else r)


@dataclass(frozen=True)
class CoordinateMetrics:
    """Measures of one named coordinate's deviation from its target over a run (an angle's
    wrapped to ``[-pi, pi)``), on the samples ``s[1:]`` as the paper's errors.

    Attributes
    ----------
    name : str
        The coordinate.
    kind : str
        ``"angle"`` (rad) or ``"position"`` (m).
    rms : float
        Root-mean-square deviation.
    iae : float
        Integral of the absolute deviation, ``sum |e_k| dt``.
    max_abs : float
        Largest ``|e|`` over the run.
    tail_max_abs : float
        Largest ``|e|`` over the closing :data:`analysis.evaluation.verdict.BALANCE_WINDOW`.
    final : float
        The deviation at the last state.
    """

    name: str
    kind: str
    rms: float
    iae: float
    max_abs: float
    tail_max_abs: float
    final: float


def coordinate_metrics(traj: Trajectory, coordinates: Coordinates) -> tuple:
    """:class:`CoordinateMetrics` of every named coordinate of a run, in state order. On
    the cart-pole, ``theta``'s ``rms`` and ``iae`` are :class:`Metrics`' ``rmse`` and
    ``iae``.

    Parameters
    ----------
    traj : Trajectory
    coordinates : analysis.evaluation.coordinates.Coordinates
        Of the plant the run was made on (its number of states).

    Returns
    -------
    tuple of CoordinateMetrics
    """
    from analysis.evaluation.verdict import balance_window_start

    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj must be a Trajectory, got {type(traj).__name__}")
    if not isinstance(coordinates, Coordinates):
        raise TypeError(f"coordinates must be a Coordinates, got {type(coordinates).__name__}")
    if traj.s.shape[1] != coordinates.n_states:
        raise ValueError(f"traj has {traj.s.shape[1]} states, but {coordinates.plant} has "
                         f"{coordinates.n_states}")
    if traj.n_steps == 0:
        raise ValueError("traj has no steps to measure")
    start = balance_window_start(traj.n_steps, traj.dt)
    out = []
    for name in coordinates.coordinates:
        e = coordinates.deviation(traj.s, name)
        after = e[1:]
        out.append(CoordinateMetrics(
            name=name, kind="angle" if name in coordinates.angles else "position",
            rms=float(np.sqrt(np.sum(after * after) / after.size)),
            iae=float(np.sum(np.abs(after)) * traj.dt),
            max_abs=float(np.max(np.abs(e))),
            tail_max_abs=float(np.max(np.abs(e[start:]))),
            final=float(e[-1])))
    return tuple(out)
