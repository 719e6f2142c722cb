"""Independent references for the tests and the benchmarks (not the code under test).

* :func:`paper_loop`: REPRODUCTION.md written out in plain Python, the paper's formulas
  (eqs. 2-3, 21, 28-31) and PID as stated, with no import from the toolkit.
* :func:`linear_model`: ``A, B`` about upright, solved by hand from the linearised equations
  ``(M+m) x'' - m l th'' = u - b x'`` and ``-m l x'' + (J + m l^2) th'' = m g l th``.
"""
from __future__ import annotations

import math

import numpy as np


def paper_loop(kp, ki, kd, theta0=math.pi / 4, n=15000, dt=0.001, sin=math.sin, cos=math.cos):
    """The paper's simulation loop on its plant (M = m = 5, L = 1, mu = 0.3, g = 9.8).

    Returns the lists of the recorded theta and x (states s_1 .. s_N) and the forces u_k.
    ``sin``/``cos`` may be swapped for numpy's scalar functions, as the published code uses.
    """
    M = m = 5.0
    L, mu, g = 1.0, 0.3, 9.8
    fric = mu * g * (M + m)
    x = xv = xa = 0.0
    th, tv, ta = theta0, 0.0, 0.0
    integ = prev = 0.0
    ths, xs, us = [], [], []
    for _ in range(n):
        e = (th + math.pi) % (2 * math.pi) - math.pi
        deriv = (e - prev) / dt
        integ += dt * e
        prev = e
        u = kp * e + ki * integ + kd * deriv
        u = -500.0 if u < -500.0 else (500.0 if u > 500.0 else u)
        if fric > abs(u):
            f = 0.0
        elif u > 0:
            f = u - fric
        else:
            f = u + fric
        nx, nxv = x + xv * dt + 0.5 * xa * dt ** 2, xv + xa * dt
        nth, ntv = th + tv * dt + 0.5 * ta * dt ** 2, tv + ta * dt
        A, B, C = M + m, -m * L * cos(th), m * L * tv ** 2 * sin(th) - f
        D, E, F = -cos(th), L, -g * sin(th)
        xa = (F * B - C * E) / (A * E - D * B)
        ta = -(C + A * xa) / B
        x, xv, th, tv = nx, nxv, nth, ntv
        ths.append(th)
        xs.append(x)
        us.append(u)
    return ths, xs, us


def paper_objective(gains, kind="rmse", weight=1e-4, **kw) -> float:
    """Eq. 32 (or its MAE variant) from :func:`paper_loop`, with numpy's mean."""
    th = np.array(paper_loop(*gains, **kw)[0])
    err = math.sqrt(np.mean(th ** 2)) if kind == "rmse" else float(np.mean(np.abs(th)))
    return err + weight * sum(abs(g) for g in gains)


def linear_model(p):
    """``A`` (4, 4) and ``B`` (4, 1) of the cart-pole about upright for parameters ``p``."""
    ml = p.m * p.l
    a = p.J + ml * p.l
    d = (p.M + p.m) * a - ml ** 2
    A = np.array([[0, 1, 0, 0],
                  [0, -a * p.b / d, ml * ml * p.g / d, 0],
                  [0, 0, 0, 1],
                  [0, -ml * p.b / d, (p.M + p.m) * ml * p.g / d, 0]], dtype=float)
    B = np.array([[0], [a / d], [0], [ml / d]], dtype=float)
    return A, B


def zoh(A, B, dt):
    """The zero-order-hold sampling ``(Ad, Bd)`` of ``(A, B)`` at ``dt``: the matrix exponential
    of ``[[A, B], [0, 0]] dt`` (scipy's ``expm``; the code under test discretises through
    python-control)."""
    from scipy.linalg import expm

    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.asarray(B, dtype=float)
    B = B.reshape(A.shape[0], -1)
    n = A.shape[0]
    big = np.zeros((n + B.shape[1], n + B.shape[1]))
    big[:n, :n], big[:n, n:] = A, B
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


class ZeroForce:
    """A controller that commands nothing, at every plant step (no ``dt``, no compiled law):
    the uncontrolled plant, run through the generic harness."""

    dt = None

    def reset(self):
        pass

    def __call__(self, t, s):
        return 0.0
