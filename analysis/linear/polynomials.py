"""Real polynomial helpers of the frequency-domain analysis (highest power first).

Exact operations on coefficient arrays: trimming, cancelling factors ``s``, the real and
imaginary parts of ``p(jw)``, positive real roots polished by Newton's method, the bilinear
map of a discrete loop onto the ``s``-plane, and the structural poles of a state matrix.
"""
from __future__ import annotations

import numpy as np

#: relative imaginary part below which a root is taken as real
ROOT_IMAG_TOL = 1e-7


def trim(c) -> np.ndarray:
    """Strip exactly-zero leading coefficients (keep at least one)."""
    c = np.atleast_1d(np.asarray(c, dtype=float))
    nz = np.flatnonzero(c != 0.0)
    return c[nz[0]:] if nz.size else np.zeros(1)


def cancel_s(num, den):
    """Cancel common factors ``s`` (exact zero constant terms) of ``num / den``."""
    num, den = trim(num), trim(den)
    k = 0
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
        k += 1
    return num, den, k


def jw_parts(c):
    """Real and imaginary parts of ``c(jw)`` as polynomials in ``w`` (highest power first)."""
    c = np.asarray(c, dtype=float)
    n = c.size - 1
    powers = np.arange(n, -1, -1)
    unit = np.array([1.0, 0.0, -1.0, 0.0])[powers % 4]        # Re (j^k)
    unit_i = np.array([0.0, 1.0, 0.0, -1.0])[powers % 4]      # Im (j^k)
    return trim(c * unit), trim(c * unit_i)


def real_positive_roots(poly) -> np.ndarray:
    """Positive real roots of a real polynomial, polished by Newton's method."""
    poly = trim(poly)
    if poly.size < 2 or not np.any(poly):
        return np.zeros(0)
    r = np.roots(poly)
    r = r[np.abs(r.imag) <= ROOT_IMAG_TOL * np.maximum(1.0, np.abs(r))].real
    r = r[r > 0.0]
    der = np.polyder(poly)
    out = []
    for w in np.sort(r):
        for _ in range(4):
            dv = np.polyval(der, w)
            if dv == 0.0:
                break
            step = np.polyval(poly, w) / dv
            if not np.isfinite(step) or abs(step) > 0.1 * w:
                break
            w -= step
        if not out or abs(w - out[-1]) > 1e-9 * max(1.0, w):
            out.append(float(w))
    return np.array(out)


def bilinear_poly(c, deg, h):
    """``sum_i c_i (1 + h s)^p_i (1 - h s)^(deg - p_i)``: ``c(z)`` times ``(1 - h s)^deg`` at
    ``z = (1 + h s) / (1 - h s)``."""
    out = np.zeros(1)
    k = c.size - 1
    plus, minus = np.array([h, 1.0]), np.array([-h, 1.0])
    for i, ci in enumerate(c):
        p = k - i                                      # power of z
        term = np.array([ci])
        for _ in range(p):
            term = np.polymul(term, plus)
        for _ in range(deg - p):
            term = np.polymul(term, minus)
        out = np.polyadd(out, term)
    return trim(out)


def bilinear(num, den_rest, n_one, dt):
    """``L(z) = num / ((z - 1)^n_one den_rest)`` -> ``L_w(s) = L((1 + s dt/2) / (1 - s dt/2))``.

    Exact: it maps ``|z| = 1`` onto the imaginary axis and ``|z| > 1`` onto the right
    half-plane, and each factor ``z - 1`` onto an exact ``2 h s`` (so the cart's poles at
    ``z = 1`` land exactly on ``w = 0``).
    """
    h = dt / 2.0
    deg = max(num.size - 1, den_rest.size - 1 + n_one)
    den_w = bilinear_poly(den_rest, deg - n_one, h)
    for _ in range(n_one):
        den_w = np.polymul(den_w, [2.0 * h, 0.0])
    return bilinear_poly(num, deg, h), trim(den_w)


def structural_poles(a, dt):
    """Eigenvalues of the continuous ``a`` with its exact zero-column integrators deflated.

    A state whose column of ``A`` is zero contributes an exact factor ``s`` to
    ``det(sI - A)`` (the cart position; the velocity too without viscous friction; the
    integral state). Returns ``(n_boundary, other_poles)``; for ``dt`` the poles of the
    zero-order-hold model are ``exp(lambda dt)``, the boundary ones exactly ``z = 1``.
    """
    keep = list(range(a.shape[0]))
    changed = True
    while changed:
        changed = False
        for j in list(keep):
            sub = a[np.ix_(keep, keep)]
            if np.all(sub[:, keep.index(j)] == 0.0):
                keep.remove(j)
                changed = True
                break
    n_zero = a.shape[0] - len(keep)
    rest = np.linalg.eigvals(a[np.ix_(keep, keep)]) if keep else np.zeros(0)
    if dt:
        rest = np.exp(rest * dt)
    return n_zero, rest


def split_s(den):
    """``den = s^k rest`` with exact zero trailing coefficients: returns ``(k, rest)``."""
    k = 0
    while den.size > 1 and den[-1] == 0.0:
        den = den[:-1]
        k += 1
    return k, den
