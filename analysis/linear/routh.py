"""The exact Routh-Hurwitz stability region of the PID on the linearised pendulum."""
from __future__ import annotations

import numpy as np

from controllers.pid import pid_coefficients
from plant.validation import check_positive, real_array
from plant.model import check_plant

from analysis.linear.loops import build_loop, output_tf

__all__ = ["routh_hurwitz", "pid_characteristic_polynomial", "pid_stability_region"]


def routh_hurwitz(coeffs) -> np.ndarray:
    """Hurwitz test by the Routh array: all roots strictly in the open left half-plane.

    Parameters
    ----------
    coeffs : array_like, shape (..., n+1)
        Polynomial coefficients, highest power first, along the last axis (vectorised over
        the leading axes); the leading coefficient must be non-zero.

    Returns
    -------
    ndarray of bool, shape (...)
        True iff every entry of the first column of the Routh array has the sign of the
        leading coefficient (a zero entry means a root on or right of the imaginary axis).
    """
    c = np.asarray(coeffs, dtype=float)
    if c.ndim == 0 or c.shape[-1] < 1:
        raise ValueError("coeffs must have at least one coefficient along the last axis")
    if np.any(c[..., 0] == 0):
        raise ValueError("coeffs must have a non-zero leading coefficient")
    c = c * np.sign(c[..., :1])
    n = c.shape[-1] - 1
    if n == 0:
        return np.ones(c.shape[:-1], dtype=bool)
    width = n // 2 + 1
    shape = c.shape[:-1]
    r0 = np.zeros(shape + (width,))
    r1 = np.zeros(shape + (width,))
    r0[..., :len(range(0, n + 1, 2))] = c[..., 0::2]
    r1[..., :len(range(1, n + 1, 2))] = c[..., 1::2]
    ok = np.ones(shape, dtype=bool)
    for _ in range(n):
        ok &= r1[..., 0] > 0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):   # huge gains
            lead = np.where(r1[..., 0] > 0, r1[..., 0], 1.0)
            nxt = np.zeros_like(r0)
            nxt[..., :-1] = (lead[..., None] * r0[..., 1:] - r0[..., :1] * r1[..., 1:]) \
                / lead[..., None]
        r0, r1 = r1, nxt
    return ok


def pid_characteristic_polynomial(plant, kp, ki, kd, derivative_filter=None) -> np.ndarray:
    """Closed-loop characteristic polynomial ``d_C d_P - n_C n_P`` of the PID on theta.

    Parameters
    ----------
    plant : CartPole
    kp, ki, kd : float
        Gains in the paper's convention (``u = C(s) theta``, stabilising gains negative).
    derivative_filter : float or None
        Filter N (rad/s); ``None`` for the ideal derivative.

    Returns
    -------
    ndarray
        Coefficients, highest power first. Without viscous friction and filter, and with
        ``D = (M+m)(J+ml^2) - (ml)^2``, ``c = (M+m) m g l``::

            ki != 0:  s^3 - (ml/D) kd s^2 - (c + ml kp)/D s - (ml/D) ki
            ki == 0:  s^2 - (ml/D) kd s   - (c + ml kp)/D

        so the exact stability region is ``kd < 0``, ``kp < -(M+m) g``, ``ki <= 0`` and,
        for ``ki < 0``, ``kd (c + ml kp) > -D ki`` (the Routh condition a2 a1 > a0).
    """
    from controllers import PID

    pid = PID(kp, ki, kd, derivative_filter=derivative_filter)
    lp = build_loop(plant, pid, None)
    return np.polyadd(lp.den, lp.num)


def pid_stability_region(plant, kp, ki, kd, derivative_filter=None) -> np.ndarray:
    """Exact Routh-Hurwitz stability of the linearised PID loop on theta, vectorised.

    Parameters
    ----------
    plant : CartPole
    kp, ki, kd : array_like
        Gains (broadcast together), the paper's sign convention.
    derivative_filter : float or None
        Filter N (rad/s) or ``None`` (ideal derivative).

    Returns
    -------
    ndarray of bool
        True where all closed-loop poles of the theta loop are in the open left half-plane.
        ``ki == 0`` exactly is the PD loop (no integrator). With viscous friction ``b > 0``
        the plant has a zero at ``s = 0``: without ``ki`` the closed loop keeps a real pole
        in the right half-plane, and the integrator cancels that zero, leaving a closed-loop
        pole at 0, so the region is empty (the CTMS cart-pole needs the cart in the loop).

    See Also
    --------
    margins : the margins of one loop
    tune_pid : tunes within the region
    """
    check_plant(plant)
    n_f = None if derivative_filter is None else check_positive("derivative_filter",
                                                                derivative_filter)
    arrays = [real_array(name, v, "a real number or an array of them")
              for name, v in (("kp", kp), ("ki", ki), ("kd", kd))]
    try:
        kp, ki, kd = np.broadcast_arrays(*arrays)
    except ValueError:
        raise ValueError("kp, ki, kd must broadcast to one shape, got shapes "
                         f"{[a.shape for a in arrays]}") from None
    if not (np.all(np.isfinite(kp)) and np.all(np.isfinite(ki)) and np.all(np.isfinite(kd))):
        raise ValueError("kp, ki, kd must be finite")
    n_p, d_p, _ = output_tf(plant.params, 2)
    out = np.zeros(kp.shape, dtype=bool)
    for has_i in (False, True):
        mask = (ki != 0.0) if has_i else (ki == 0.0)
        if not np.any(mask):
            continue
        gains = np.stack([kp[mask], ki[mask], kd[mask]], axis=-1)         # (k, 3)
        # d_C d_P - n_C n_P: d_C is fixed by the structure and n_C is linear in the gains,
        # so n_C n_P = gains @ (the products n_C(unit gain) n_P)
        # (np.convolve, not np.polymul: the products must keep their leading zeros to stack)
        d_c = pid_coefficients(0.0, 0.0, 0.0, n_f, has_i)[1]
        a = np.convolve(d_c, d_p)
        b = gains @ np.stack([np.convolve(pid_coefficients(*unit, n_f, has_i)[0], n_p)
                              for unit in np.eye(3)])
        coeffs = np.broadcast_to(a, (gains.shape[0], a.size)).copy()
        coeffs[:, a.size - b.shape[1]:] -= b
        out[mask] = routh_hurwitz(coeffs)
    return out

