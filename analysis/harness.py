"""The generic rollout harness: any :class:`controllers.Controller` on a :class:`plant.CartPole`.

The harness owns the clock, the zero-order hold between controller samples, sensor noise and
delay, disturbance forces and all history; the controller only maps ``(t, s)`` to a force.
"""
from __future__ import annotations

import itertools
import math

import numba
import numpy as np

from plant import CartPole
from plant import dynamics as _dynamics
from plant._kernel_cache import invalidate_stale
from plant.dynamics import INTEGRATOR_CODES, INTEGRATORS, step_kernel
from plant.validation import check_positive, check_real, check_state

from .trajectory import Trajectory

STATUS_MESSAGES = {
    0: "completed",
    1: "diverged: the state became non-finite",
    2: "diverged: |theta| exceeded theta_limit",
    3: "stopped: the controller returned a non-finite force",
}


def check_run(plant, s0, t_final, dt, integrator, theta_limit):
    """Validate the arguments every rollout takes; return ``(s0, n_steps, code, limit)``."""
    if not isinstance(plant, CartPole):
        raise TypeError(f"plant must be a CartPole, got {type(plant).__name__}")
    s0 = check_state("s0", s0)
    t_final = check_positive("t_final", t_final)
    dt = check_positive("dt", dt)
    if dt > t_final:
        raise ValueError(f"dt must be <= t_final, got dt={dt} > t_final={t_final}")
    if not isinstance(integrator, str) or integrator not in INTEGRATOR_CODES:
        raise ValueError(f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}; "
                         f"got {integrator!r}")
    n_steps = int(math.ceil(t_final / dt - 1e-9))
    limit = math.inf if theta_limit is None else check_positive("theta_limit", theta_limit,
                                                                allow_inf=True)
    return s0, n_steps, INTEGRATOR_CODES[integrator], limit


def sample_ratio(controller_dt, dt) -> int:
    """Plant steps per controller sample; ``controller_dt`` must be a multiple of ``dt``."""
    if controller_dt is None:
        return 1
    cdt = check_positive("controller dt", controller_dt)
    ratio = cdt / dt
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"controller dt must be a whole multiple of the plant dt={dt}, "
                         f"got {cdt}")
    return r


@numba.njit(cache=True, nogil=True)
def _advance(S, k, acc, u, p, friction, integrator, dt, theta_limit):
    """Step from ``S[k]`` to ``S[k+1]`` in place; return 0, or a status code of
    :data:`STATUS_MESSAGES` (1 non-finite, 2 theta limit)."""
    pt = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7])
    x, xd, th, thd, acc[0], acc[1] = step_kernel(S[k, 0], S[k, 1], S[k, 2], S[k, 3], acc[0],
                                                 acc[1], u, pt, friction, integrator, dt)
    S[k + 1, 0] = x
    S[k + 1, 1] = xd
    S[k + 1, 2] = th
    S[k + 1, 3] = thd
    if not (math.isfinite(x) and math.isfinite(xd) and math.isfinite(th)
            and math.isfinite(thd)):
        return 1
    if abs(th) > theta_limit:
        return 2
    return 0


# _advance inlines the physics: recompile when its source changes
invalidate_stale("analysis.harness", [_advance], [__file__, _dynamics.__file__])


def simulate(plant, controller, s0, t_final, dt=1e-3, integrator="paper", *,
             disturbance=None, noise_std=0.0, seed=None, delay=0.0, theta_limit=None,
             record_info=True) -> Trajectory:
    """Roll a controller out on the nonlinear plant.

    Parameters
    ----------
    plant : CartPole
    controller : Controller
        Called as ``controller(t, s_measured)`` every ``controller.dt`` seconds (every step if
        ``None``); its output is held in between and saturated at the plant's force limit.
    s0 : array_like, shape (4,)
        Initial state ``[x, x_dot, theta, theta_dot]``.
    t_final : float
        Duration (s), > 0; ``N = ceil(t_final / dt)`` steps.
    dt : float
        Plant step (s), > 0.
    integrator : {"paper", "euler", "semi-implicit", "rk4"}
        ``"paper"`` is the paper's scheme (accelerations act one step late, REPRODUCTION.md).
    disturbance : callable or None
        ``disturbance(t) -> float``, an external force (N) on the cart added to the actuator's,
        held over each step.
    noise_std : float or array_like of 4
        Standard deviation of additive Gaussian sensor noise on each state entry.
    seed : int or None
        Seed of the noise generator (reproducible runs).
    delay : float
        Measurement delay (s), rounded to whole steps; before t = delay the sensor reads s0.
    theta_limit : float or None
        Stop with ``success=False`` once ``|theta|`` exceeds it (None: no limit). Non-finite
        states always stop the run.
    record_info : bool
        Record the controller's ``last_info`` per step.

    Returns
    -------
    Trajectory
    """
    s0, n, icode, limit = check_run(plant, s0, t_final, dt, integrator, theta_limit)
    if not callable(controller) or not hasattr(controller, "reset"):
        raise TypeError("controller must implement the Controller interface "
                        "(__call__(t, s), reset(), dt)")
    ratio = sample_ratio(getattr(controller, "dt", None), dt)
    if disturbance is not None and not callable(disturbance):
        raise TypeError("disturbance must be a callable disturbance(t) -> force, or None")
    try:
        noise = np.broadcast_to(np.asarray(noise_std, dtype=float), (4,)).copy() \
            if np.ndim(noise_std) <= 1 else None
    except (TypeError, ValueError):     # wrong length or not numbers
        noise = None
    if noise is None or noise.shape != (4,) or not np.all(np.isfinite(noise)) \
            or np.any(noise < 0):
        raise ValueError("noise_std must be a finite non-negative scalar or 4 values")
    delay = check_real("delay", delay, low=0.0)
    delay_steps = int(round(delay / dt))
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}") from exc
    noisy = bool(np.any(noise > 0))

    p = plant.params
    args = np.array(p.kernel_args())
    fcode = p.friction_code
    flim = p.force_limit
    S = np.empty((n + 1, 4))
    S[0] = s0
    U = np.empty(n)
    UC = np.empty(n)
    D = np.zeros(n)
    acc = np.zeros(2)
    rows = []               # the controller's last_info values, one tuple per step
    keys = None

    controller.reset()
    u = u_cmd = 0.0
    vals = ()
    status = 0
    done = n
    hold = 0
    for k in range(n):
        t = k * dt
        if hold == 0:
            hold = ratio
            meas = S[k - delay_steps] if k >= delay_steps else S[0]
            if noisy:
                meas = meas + noise * rng.standard_normal(4)
            u_cmd = float(controller(t, meas))
            if record_info:
                info = controller.last_info
                if keys is None:
                    keys = tuple(info)
                vals = tuple(info.values())
                if len(vals) != len(keys):      # a controller whose keys vary per call
                    vals = tuple(info.get(key, math.nan) for key in keys)
            if not math.isfinite(u_cmd):
                status, done = 3, k
                break
            u = min(max(u_cmd, -flim), flim)
        hold -= 1
        if record_info:
            rows.append(vals)
        U[k] = u
        UC[k] = u_cmd
        if disturbance is not None:
            D[k] = d = float(disturbance(t))
            status = _advance(S, k, acc, u + d, args, fcode, icode, dt, limit)
        else:
            status = _advance(S, k, acc, u, args, fcode, icode, dt, limit)
        if status:
            done = k if status == 1 else k + 1     # a non-finite state is not kept
            break
    m = done
    info_arrays = {}
    if keys:
        table = np.fromiter(itertools.chain.from_iterable(rows[:m]), dtype=float,
                            count=m * len(keys)).reshape(m, len(keys))
        info_arrays = {key: table[:, j] for j, key in enumerate(keys)}
    info_arrays["u_cmd"] = UC[:m]
    info_arrays["disturbance"] = D[:m]
    msg = STATUS_MESSAGES[status]
    if status:
        msg += f" at t = {m * dt:.6g} s"
    return Trajectory(t=np.arange(m + 1) * dt, s=S[:m + 1], u=U[:m], info=info_arrays,
                      success=status == 0, message=msg, dt=dt,
                      meta={"integrator": integrator, "plant": p.name, "status": status,
                            "controller": repr(controller)})
