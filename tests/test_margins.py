"""Stability margins against an independent dense frequency sweep written here, the Nyquist
verdict for the paper's gain sets, the Routh region against closed-loop eigenvalues."""
from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from analysis import margins, pid_stability_region
from analysis.linear.loops import closed_loop_system, loop_transfer_function
from analysis.linear.routh import pid_characteristic_polynomial, routh_hurwitz
from analysis.linear.stability import margins_table
from controllers import LQR, PID
from plant import CTMS, GYM, PAPER, CartPole

from .reference import linear_model

PAPER_SETS = {
    "P": (-200.0, 0.0, 0.0),
    "PD": (-200.0, 0.0, -100.0),
    "PID": (-200.0, -20.0, -100.0),
    "RMSE": (-308.08, -63.55, -94.96),
    "MAE": (-289.57, -77.18, -60.65),
}
WRONG_SIGN = (200.0, 20.0, 100.0)


def test_the_paper_gain_sets_are_kept_once_with_the_published_values():
    from analysis.tuning.objective import PAPER_MAE_GAINS, PAPER_RMSE_GAINS
    from controllers.pid import PAPER_GAIN_SETS

    assert dict(PAPER_GAIN_SETS) == PAPER_SETS and list(PAPER_GAIN_SETS) == list(PAPER_SETS)
    assert PAPER_RMSE_GAINS == PAPER_SETS["RMSE"] and PAPER_MAE_GAINS == PAPER_SETS["MAE"]
    with pytest.raises(TypeError):
        PAPER_GAIN_SETS["P"] = (0.0, 0.0, 0.0)


# --- an independent model and sweep ------------------------------------------------------------
def pendulum_rows(p):
    """For b = 0 the pendulum's rows do not involve the cart: theta'' = a th + b u."""
    A, B = linear_model(p)
    assert p.b == 0.0 and A[3, 0] == 0.0 and A[3, 1] == 0.0
    return A[3, 2], B[3, 0]


def pid_loop(p, gains, n_filter=None):
    """L(jw) = -C(jw) P(jw) with P = b / (s^2 - a) from the pendulum rows."""
    a, b = pendulum_rows(p)
    kp, ki, kd = gains

    def L(w):
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = kd * s if n_filter is None else kd * n_filter * s / (s + n_filter)
            c = kp + d + (ki / s if ki else 0.0)
        return -c * b / (s * s - a)
    return L


def ss_loop(A, B, K, dt=None):
    """L = K (sI - A)^-1 B, or K (zI - A)^-1 B on z = exp(j w dt)."""
    def L(w):
        w = np.atleast_1d(np.asarray(w, dtype=float))
        x = np.exp(1j * w * dt) if dt else 1j * w
        M = x[:, None, None] * np.eye(A.shape[0]) - A
        sol = np.linalg.solve(M, np.broadcast_to(B, (w.size,) + B.shape))
        return (K @ sol)[:, 0, 0]
    return L


def sweep(L, w_lo, w_hi, n=200_001, extra_candidates=(), proper_limit=None):
    """Margins from a dense logarithmic sweep, refined with brentq (no polynomial roots)."""
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    v = L(w)
    ks, gm_w = [], []
    im = v.imag
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        wc = brentq(lambda x: L(np.array([x]))[0].imag, w[i], w[i + 1], xtol=1e-14, rtol=1e-14)
        val = L(np.array([wc]))[0]
        if val.real < 0:
            ks.append(-1.0 / val.real)
            gm_w.append(wc)
    for wc, val in extra_candidates:                    # end points where L is real
        if val.real < 0:
            ks.append(-1.0 / val.real)
            gm_w.append(wc)
    mag = np.abs(v) - 1.0
    pms = []
    for i in np.nonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0)[0]:
        wc = brentq(lambda x: abs(L(np.array([x]))[0]) - 1.0, w[i], w[i + 1], xtol=1e-14,
                    rtol=1e-14)
        val = L(np.array([wc]))[0]
        pm = math.degrees(math.atan2(val.imag, val.real)) + 180.0
        pm = (pm + 180.0) % 360.0 - 180.0
        pms.append((wc, pm))
    lower = max([k for k in ks if k < 1], default=0.0)
    upper = min([k for k in ks if k > 1], default=math.inf)
    w_pm, pm = min(pms, key=lambda t: abs(t[1])) if pms else (math.nan, math.inf)
    dm = min((math.radians(p % 360.0) / wc for wc, p in pms), default=math.inf)
    s_mag = np.abs(1.0 / (1.0 + v))
    t_mag = np.abs(v / (1.0 + v))
    ms, mt = s_mag.max(), t_mag.max()
    for arr, name in ((s_mag, "ms"), (t_mag, "mt")):
        i = int(np.argmax(arr))
        if 0 < i < n - 1:                                # refine the peak on a finer grid
            fine = np.linspace(w[i - 1], w[i + 1], 2001)
            fv = L(fine)
            peak = (np.abs(1 / (1 + fv)) if name == "ms" else np.abs(fv / (1 + fv))).max()
            if name == "ms":
                ms = max(ms, peak)
            else:
                mt = max(mt, peak)
    if proper_limit is not None:                        # |S|, |T| at w -> inf
        ms = max(ms, proper_limit[0])
        mt = max(mt, proper_limit[1])
    alpha = 1.0 / np.abs(1.0 / (1.0 + v) - 0.5).max()
    return {"gm": (lower, upper), "pm": pm, "w_pm": w_pm, "dm": dm, "ms": ms, "mt": mt,
            "alpha": alpha}


def rel(a, b):
    if a == b:
        return 0.0
    return abs(a - b) / max(abs(b), 1e-300)


def pid_realisation(p, gains, n_filter=None):
    """Closed loop of the pendulum rows with the PID in state space:
    states (theta, theta_dot, z = int theta [, w filter state]), u = Kp th + Ki z + D."""
    a, b = pendulum_rows(p)
    kp, ki, kd = gains
    if n_filter is None:
        # u = kp th + kd th' + ki z
        rows = [[0, 1, 0], [a + b * kp, b * kd, b * ki], [1, 0, 0]]
        return np.array(rows, dtype=float)
    n = n_filter
    # D = kd N (th - N w), w' = -N w + th
    return np.array([[0, 1, 0, 0],
                     [a + b * (kp + kd * n), 0, b * ki, -b * kd * n * n],
                     [1, 0, 0, 0],
                     [1, 0, 0, -n]], dtype=float)


def loop_poles(p, gains, n_filter=None):
    """Eigenvalues of the realisation without the spurious integrator when ki = 0."""
    A = pid_realisation(p, gains, n_filter)
    if gains[1] == 0.0:
        keep = [0, 1] if n_filter is None else [0, 1, 3]
        A = A[np.ix_(keep, keep)]
    return np.linalg.eigvals(A)


# --- the paper's gain sets --------------------------------------------------------------------
@pytest.mark.parametrize("name", ["PD", "PID", "RMSE", "MAE"])
@pytest.mark.parametrize("n_filter", [None, 100.0])
def test_pid_margins_agree_with_a_dense_sweep(name, n_filter):
    gains = PAPER_SETS[name]
    mr = margins(CartPole(PAPER), PID(*gains), derivative_filter=n_filter)
    L = pid_loop(PAPER, gains, n_filter)
    extra = [(0.0, L(np.array([0.0]))[0])] if gains[1] == 0.0 else []
    # L strictly proper: |S| -> 1, |T| -> 0 at w -> inf
    ref = sweep(L, 1e-3, 1e5, extra_candidates=extra, proper_limit=(1.0, 0.0))
    assert mr.loop_stable and not mr.stable   # the cart stays outside
    assert rel(mr.gain_margins[0], ref["gm"][0]) < 1e-3
    assert mr.gain_margins[1] == ref["gm"][1] == math.inf
    assert rel(mr.phase_margin, ref["pm"]) < 1e-3
    assert rel(mr.gain_crossover_frequency, ref["w_pm"]) < 1e-3
    assert rel(mr.delay_margin, ref["dm"]) < 1e-3
    assert rel(mr.ms, ref["ms"]) < 1e-3
    assert rel(mr.mt, ref["mt"]) < 1e-3
    assert rel(mr.disk_margin, ref["alpha"]) < 1e-3
    assert mr.gain_margins_db[0] == pytest.approx(20 * math.log10(ref["gm"][0]), abs=1e-4)
    assert mr.gain_margins_db[1] == math.inf


def test_python_control_stability_margins_agree_where_it_is_right():
    """Its phase margin and its one gain margin (the lower one here) match for the paper's
    PID loops; what it lacks is the stability check, the second margin and Ms."""
    for gains in (PAPER_SETS["PID"], PAPER_SETS["RMSE"]):
        mr = margins(CartPole(PAPER), PID(*gains))
        gm, pm, _, _, _, _ = ct.stability_margins(mr.loop)
        assert gm == pytest.approx(mr.gain_margins[0], rel=1e-9)
        assert pm == pytest.approx(mr.phase_margin, rel=1e-9)


@pytest.mark.parametrize("name", list(PAPER_SETS))
def test_verdict_for_the_paper_gain_sets(name):
    gains = PAPER_SETS[name]
    mr = margins(CartPole(PAPER), PID(*gains))
    poles = loop_poles(PAPER, gains)
    np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles), np.sort_complex(poles),
                               rtol=1e-8, atol=1e-9)
    assert mr.open_loop_rhp_poles == 1                  # the upright pendulum, +sqrt(19.6)
    np.testing.assert_allclose(np.sort(mr.uncontrolled_modes.real), [0.0, 0.0])
    if name == "P":
        # u = kp theta: 5 s^2 + 102 = 0, poles +-j sqrt(20.4) -- the rod oscillates
        np.testing.assert_allclose(np.sort(poles.imag), [-math.sqrt(20.4), math.sqrt(20.4)])
        assert not mr.loop_stable and not mr.stable and mr.consistent is None
        assert mr.verdict.startswith("marginally stable") and "not internally stable" in mr.verdict
        assert mr.ms == math.inf and math.isnan(mr.gain_margins[0])
    else:
        assert np.all(poles.real < 0)
        assert mr.loop_stable and not mr.stable and mr.consistent is True
        assert mr.nyquist_encirclements == -1          # once counter-clockwise: Z = -1 + 1
        assert mr.closed_loop_rhp_poles == 0
        assert mr.verdict.startswith("rod loop stable; cart modes 0, 0 uncontrolled: "
                                      "not internally stable")


def test_wrong_sign_pid_is_reported_unstable():
    mr = margins(CartPole(PAPER), PID(*WRONG_SIGN))
    poles = loop_poles(PAPER, WRONG_SIGN)
    z = int(np.sum(poles.real > 0))
    assert z >= 1
    assert not mr.stable
    assert mr.closed_loop_rhp_poles == z
    assert mr.nyquist_encirclements + mr.open_loop_rhp_poles == z
    assert mr.consistent is True
    assert mr.verdict.startswith("unstable")
    assert mr.ms == math.inf and math.isnan(mr.phase_margin)


# --- LQR -----------------------------------------------------------------------------------
@pytest.mark.parametrize("preset", [PAPER, GYM, CTMS], ids=["paper", "gym", "ctms"])
def test_continuous_lqr_margins_agree_with_a_dense_sweep(preset):
    lqr = LQR(CartPole(preset))
    A, B = linear_model(preset)
    L = ss_loop(A, B, np.array(lqr.K))
    ref = sweep(L, 1e-3, 1e6, proper_limit=(1.0, 0.0))
    mr = margins(CartPole(preset), lqr)
    assert mr.stable and mr.consistent is True
    assert rel(mr.gain_margins[0], ref["gm"][0]) < 1e-3
    assert mr.gain_margins[1] == math.inf
    assert rel(mr.phase_margin, ref["pm"]) < 1e-3
    assert rel(mr.delay_margin, ref["dm"]) < 1e-3
    assert rel(mr.mt, ref["mt"]) < 1e-3
    # Kalman's inequality |1 + L| >= 1: Ms = 1, GM in [1/2, inf), PM >= 60 degrees
    assert mr.ms == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.abs(1 + L(np.logspace(-3, 5, 5000))) >= 1 - 1e-9)
    assert mr.gain_margins[0] <= 0.5 and mr.phase_margin >= 60.0
    np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles),
                               np.sort_complex(np.linalg.eigvals(A - B @ lqr.K)), rtol=1e-8)
    assert mr.uncontrolled_modes.size == 0


def test_discrete_lqr_margins_agree_with_a_sweep_on_the_unit_circle():
    dt = 0.01
    lqr = LQR(CartPole(PAPER), dt=dt)
    A, B = linear_model(PAPER)
    n = 4
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = A, B
    e = expm(big * dt)
    Ad, Bd = e[:n, :n], e[:n, n:]
    K = np.array(lqr.K)
    L = ss_loop(Ad, Bd, K, dt=dt)
    w_nyq = math.pi / dt
    at_nyquist = (K @ np.linalg.solve(-np.eye(n) - Ad, Bd))[0, 0]      # z = -1, real
    ref = sweep(L, 1e-3, w_nyq * (1 - 1e-12), extra_candidates=[(w_nyq, at_nyquist)])
    mr = margins(CartPole(PAPER), lqr)
    assert mr.dt == dt and mr.stable and mr.consistent is True
    assert rel(mr.gain_margins[0], ref["gm"][0]) < 1e-3
    assert rel(mr.gain_margins[1], ref["gm"][1]) < 1e-3
    assert math.isfinite(mr.gain_margins[1])              # sampling brings an upper margin
    assert rel(mr.phase_margin, ref["pm"]) < 1e-3
    assert rel(mr.delay_margin, ref["dm"]) < 1e-3
    assert rel(mr.ms, ref["ms"]) < 1e-3
    assert rel(mr.mt, ref["mt"]) < 1e-3
    assert np.all(np.abs(mr.closed_loop_poles) < 1)
    # open loop: the pendulum's exp(+sqrt(19.6) dt) outside the unit circle; the cart's z = 1
    # on it (not counted)
    assert mr.open_loop_rhp_poles == 1


def test_lqg_margins_agree_with_a_sweep_of_minus_c_p_on_the_unit_circle():
    """LQG broken at the plant input: L(z) = -C(z) P(z), P from u to (x, theta), C the
    observer-based controller, both written here from the filter's equations."""
    from controllers import LQG

    dt = 0.01
    lqg = LQG(CartPole(PAPER))
    A, B = linear_model(PAPER)
    n = 4
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = A, B
    e = expm(big * dt)
    Ad, Bd = e[:n, :n], e[:n, n:]
    Cy = np.eye(4)[[0, 2]]
    K = np.array(lqg.K)
    QN, RN = lqg.estimator.QN, lqg.estimator.RN
    _, P, _ = ct.dlqe(Ad, Bd, Cy, QN, RN)
    M = P @ Cy.T @ np.linalg.inv(Cy @ P @ Cy.T + RN)
    # xi+ = (Ad - Bd K)(I - M Cy) xi + (Ad - Bd K) M y,  u = -K (I - M Cy) xi - K M y
    Ac, Bc = (Ad - Bd @ K) @ (np.eye(4) - M @ Cy), (Ad - Bd @ K) @ M
    Cc, Dc = -K @ (np.eye(4) - M @ Cy), -K @ M

    def L(w):
        w = np.atleast_1d(np.asarray(w, dtype=float))
        out = np.empty(w.size, dtype=complex)
        for i, z in enumerate(np.exp(1j * w * dt)):
            p_y = Cy @ np.linalg.solve(z * np.eye(4) - Ad, Bd)
            c_y = Cc @ np.linalg.solve(z * np.eye(4) - Ac, Bc) + Dc
            out[i] = -(c_y @ p_y)[0, 0]
        return out

    w_nyq = math.pi / dt
    ref = sweep(L, 1e-2, w_nyq * (1 - 1e-12), n=40_001,
                extra_candidates=[(w_nyq, L(np.array([w_nyq]))[0].real + 0j)])
    mr = margins(CartPole(PAPER), lqg)
    assert mr.dt == dt and mr.stable and mr.consistent is True
    assert rel(mr.gain_margins[0], ref["gm"][0]) < 1e-3
    assert rel(mr.gain_margins[1], ref["gm"][1]) < 1e-3
    assert rel(mr.phase_margin, ref["pm"]) < 1e-3
    assert rel(mr.delay_margin, ref["dm"]) < 1e-3
    assert rel(mr.ms, ref["ms"]) < 1e-3
    w = np.array([0.5, 3.0, 20.0, 200.0])
    # the loop's z-polynomials (poles clustered at z = 1) keep about 6 digits at 0.5 rad/s
    np.testing.assert_allclose(ct.frequency_response(mr.loop, w).complex.ravel(), L(w),
                               rtol=1e-5)
    assert mr.open_loop_rhp_poles == 1 + int(np.sum(np.abs(np.linalg.eigvals(Ac)) > 1))


def test_lqr_with_integral_action_is_analysed_on_the_augmented_loop():
    lqr = LQR(CartPole(PAPER), integral_action=True)
    A, B = linear_model(PAPER)
    Aa = np.block([[A, np.zeros((4, 1))], [np.eye(1, 4), np.zeros((1, 1))]])
    Ba = np.vstack([B, [[0.0]]])
    L = ss_loop(Aa, Ba, np.array(lqr.gain))
    ref = sweep(L, 1e-3, 1e6, proper_limit=(1.0, 0.0))
    mr = margins(CartPole(PAPER), lqr)
    assert mr.stable and mr.consistent is True
    assert rel(mr.gain_margins[0], ref["gm"][0]) < 1e-3
    assert rel(mr.phase_margin, ref["pm"]) < 1e-3
    assert len(mr.closed_loop_poles) == 5


def test_discrete_frequency_grid_places_a_pole_at_its_own_frequency():
    """A pole z = exp(s0 dt) lies at |s0| rad/s, its angle included: for a lightly damped
    s0 = -0.05 + 5j the grid starts two decades below |s0|, not below |Re s0| = 0.05."""
    from analysis.linear.stability import frequency_grid

    dt, s0 = 1e-3, -0.05 + 5j
    z0 = np.exp(s0 * dt)
    den = np.real(np.poly([z0, np.conj(z0)]))
    w = frequency_grid(np.array([1.0]), den, np.zeros(0), [], dt)
    assert w[0] == pytest.approx(abs(s0) / 100, rel=1e-9)
    assert w[-1] == pytest.approx(math.pi / dt, rel=1e-12)


# --- Routh-Hurwitz region ---------------------------------------------------------------------
def random_gains(rng, n):
    g = np.column_stack([rng.uniform(-700, 100, n), rng.uniform(-200, 30, n),
                         rng.uniform(-250, 30, n)])
    g[: n // 5, 1] = 0.0                                    # some PD loops, exactly ki = 0
    return g


@pytest.mark.parametrize("preset", [PAPER, GYM], ids=["paper", "gym"])
@pytest.mark.parametrize("n_filter", [None, 40.0])
def test_routh_region_agrees_with_closed_loop_eigenvalues(preset, n_filter):
    rng = np.random.default_rng(11)
    g = random_gains(rng, 600)
    region = pid_stability_region(CartPole(preset), g[:, 0], g[:, 1], g[:, 2],
                                  derivative_filter=n_filter)
    checked = 0
    for (kp, ki, kd), inside in zip(g, region):
        worst = loop_poles(preset, (kp, ki, kd), n_filter).real.max()
        if abs(worst) < 1e-7:
            continue                                        # on the boundary: either answer
        assert inside == (worst < 0), (kp, ki, kd, worst)
        checked += 1
    assert checked > 550
    assert 0.1 < region.mean() < 0.9                       # both sides are exercised


def test_routh_region_equals_the_closed_form_conditions_for_the_paper_plant():
    """For b = 0, no filter: kd < 0, kp < -(M+m) g, and for ki != 0 also ki < 0 and
    kd (c + ml kp) > -D ki with D = M m l^2 (J = 0) and c = (M+m) m g l."""
    p = PAPER
    kp, ki, kd = np.meshgrid(np.linspace(-600, 50, 53), np.linspace(-150, 20, 35),
                             np.linspace(-200, 20, 45), indexing="ij")
    ml, big_d, c = p.m * p.l, p.M * p.m * p.l ** 2, (p.M + p.m) * p.m * p.g * p.l
    expected = (kd < 0) & (kp < -(p.M + p.m) * p.g)
    expected &= (ki == 0) | ((ki < 0) & (kd * (c + ml * kp) > -big_d * ki))
    got = pid_stability_region(CartPole(p), kp, ki, kd)
    np.testing.assert_array_equal(got, expected)
    for gains in list(PAPER_SETS.values())[1:]:
        assert pid_stability_region(CartPole(p), *gains)
    assert not pid_stability_region(CartPole(p), *PAPER_SETS["P"])   # on the boundary
    assert not pid_stability_region(CartPole(p), *WRONG_SIGN)


def test_viscous_friction_leaves_no_stable_pid_on_theta_alone():
    """CTMS (b > 0): theta/u has a zero at s = 0. Without ki the closed loop's constant
    coefficient is -b m g l / D < 0; with ki the integrator cancels the zero (a pole at 0)."""
    rng = np.random.default_rng(5)
    g = random_gains(rng, 300)
    assert not pid_stability_region(CartPole(CTMS), g[:, 0], g[:, 1], g[:, 2]).any()
    A, B = linear_model(CTMS)
    sub_a, sub_b = A[1:, 1:], B[1:]                 # x_dot, theta, theta_dot (x feeds nothing)
    for kp, ki, kd in g[:50]:
        k = np.array([[0.0, kp, kd]])
        acl = np.block([[sub_a + sub_b @ k, sub_b * ki], [np.array([[0.0, 1.0, 0.0, 0.0]])]])
        if ki == 0.0:
            acl = sub_a + sub_b @ k
        assert np.linalg.eigvals(acl).real.max() >= -1e-9
    mr = margins(CartPole(CTMS), PID(-100.0, -1.0, -20.0))
    assert not mr.stable and mr.consistent is None      # the pole at exactly 0
    assert np.min(np.abs(mr.closed_loop_poles)) == 0.0


def test_routh_hurwitz_against_numpy_roots():
    rng = np.random.default_rng(2)
    for _ in range(400):
        n = rng.integers(1, 7)
        c = rng.normal(size=n + 1)
        c[0] = abs(c[0]) + 0.1
        if rng.random() < 0.5:
            c = np.poly(rng.normal(-1.0, 1.0, n))       # many stable ones
        worst = np.roots(c).real.max()
        if abs(worst) < 1e-8:
            continue
        assert routh_hurwitz(c) == (worst < 0)
    assert not routh_hurwitz([1.0, 0.0, 1.0])            # +-j: not asymptotically stable
    assert routh_hurwitz([-1.0, -3.0, -2.0])             # overall sign does not matter
    np.testing.assert_array_equal(routh_hurwitz([[1, 3, 2], [1, -3, 2]]), [True, False])
    with pytest.raises(ValueError, match="leading"):
        routh_hurwitz([0.0, 1.0, 1.0])


def test_characteristic_polynomial_of_the_paper_pid():
    p = PAPER
    kp, ki, kd = PAPER_SETS["RMSE"]
    c = pid_characteristic_polynomial(CartPole(p), kp, ki, kd)
    # s (s^2 - 19.6) - 0.2 (kd s^2 + kp s + ki), monic
    np.testing.assert_allclose(c, [1.0, -0.2 * kd, -19.6 - 0.2 * kp, -0.2 * ki], rtol=1e-12)


# --- closed loops, objects, bad input ---------------------------------------------------------
def test_closed_loop_system_holds_the_loop_poles_and_the_cart_modes():
    pid = PID(*PAPER_SETS["RMSE"], derivative_filter=100.0)
    cl = closed_loop_system(CartPole(PAPER), pid)
    mr = margins(CartPole(PAPER), pid)
    expected = np.concatenate([mr.closed_loop_poles, [0.0, 0.0]])
    np.testing.assert_allclose(np.sort_complex(cl.poles()), np.sort_complex(expected),
                               atol=1e-6)
    lqr = LQR(CartPole(PAPER))
    A, B = linear_model(PAPER)
    np.testing.assert_allclose(np.sort_complex(closed_loop_system(CartPole(PAPER), lqr).poles()),
                               np.sort_complex(np.linalg.eigvals(A - B @ lqr.K)), rtol=1e-8)
    assert cl.input_labels == ["d"] and cl.output_labels[-1] == "u"


def test_closed_loop_output_u_is_the_controller_force_for_pid_and_lqr_alike():
    """From rest under a unit disturbance step, u starts at 0 for both controllers (d drives
    the plant, it is not part of u) and follows each one's own law on the state outputs:
    -K s for the LQR, kp theta + ki int theta for a PI."""
    plant = CartPole(PAPER)
    t = np.linspace(0.0, 1.0, 20001)
    kp, ki = -300.0, -40.0
    for ctrl, law in ((LQR(plant), None), (PID(kp, ki, 0.0), (kp, ki))):
        cl = closed_loop_system(plant, ctrl)
        np.testing.assert_array_equal(cl.D, np.zeros((5, 1)))
        resp = ct.forced_response(cl, T=t, U=np.ones_like(t))
        s, u = resp.outputs[:4], resp.outputs[4]
        assert u[0] == 0.0
        if law is None:
            want = -(np.array(ctrl.K) @ s)[0]
        else:
            th = s[2]
            integral = np.concatenate([[0.0], np.cumsum(0.5 * (th[1:] + th[:-1]) * np.diff(t))])
            want = law[0] * th + law[1] * integral
        np.testing.assert_allclose(u, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())


def test_loop_transfer_function_is_minus_c_p():
    gains = PAPER_SETS["PID"]
    L = loop_transfer_function(CartPole(PAPER), PID(*gains))
    ref = pid_loop(PAPER, gains)
    w = np.array([0.1, 1.0, 7.0, 40.0])
    np.testing.assert_allclose(L(1j * w), ref(w), rtol=1e-12)


def test_result_is_frozen_and_prints_a_table():
    mr = margins(CartPole(PAPER), PID(*PAPER_SETS["RMSE"]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        mr.phase_margin = 0.0
    text = str(mr)
    for key in ("gain margin, lower", "phase margin", "delay margin", "Ms", "Mt",
                "Nyquist", "closed-loop poles", "N + P = Z", "stable"):
        assert key in text
    table = margins_table([mr, margins(CartPole(PAPER), LQR(CartPole(PAPER)))])
    assert len(table.splitlines()) == 4 and "LQR" in table
    assert mr.as_dict()["loop_stable"] is True and mr.as_dict()["stable"] is False


def test_margins_table_columns_and_the_undecided_nyquist_check():
    """One row per result; the P controller's closed-loop poles sit on the imaginary axis,
    so its Nyquist count decides nothing and the N+P=Z column reads n/a."""
    import re

    plant = CartPole(PAPER)
    results = [margins(plant, PID(*PAPER_SETS["P"])), margins(plant, PID(*PAPER_SETS["RMSE"])),
               margins(plant, PID(*WRONG_SIGN))]
    lines = margins_table(results).splitlines()
    header = re.split(r"\s{2,}", lines[0])
    assert header[0] == "controller" and header[-1] == "verdict" and "N+P=Z" in header
    assert set(lines[1]) <= {"-", " "}
    col = header.index("N+P=Z")
    cells = [re.split(r"\s{2,}", ln) for ln in lines[2:]]
    assert [len(c) for c in cells] == [len(header)] * 3
    assert cells[0][col] == "n/a" and cells[0][-1].startswith("marginal: 2 poles")
    for c, r in zip(cells[1:], results[1:]):
        assert r.consistent is True
        assert c[col] == f"{r.nyquist_encirclements}+{r.open_loop_rhp_poles}=" \
                         f"{r.closed_loop_rhp_poles}"
        assert c[0] == r.controller
    assert float(cells[1][header.index("PM deg")]) == pytest.approx(results[1].phase_margin,
                                                                    abs=0.005)
    assert all(ln == ln.rstrip() for ln in lines)
    with pytest.raises(TypeError, match="results"):
        margins_table([results[0], "not a result"])


def test_format_table_aligns_numbers_right_and_chosen_columns_left():
    from analysis.common.tables import format_table

    text = format_table([("a", "1.5", "ok"), ("bbb", "10", "no")], ("name", "x", "note"),
                        left=(0, 2))
    assert text.splitlines() == ["name    x  note",
                                 "----  ---  ----",
                                 "a     1.5  ok",
                                 "bbb    10  no"]
    assert format_table([("1", "22")], ("a", "b")).splitlines()[2] == "1  22"
    with pytest.raises(ValueError, match="rows"):
        format_table([("1",)], ("a", "b"))


def test_bad_input():
    plant = CartPole(PAPER)
    with pytest.raises(ValueError, match="controller"):
        margins(plant, "pid")
    with pytest.raises(ValueError, match="controller"):
        margins(plant, lambda t, s: 0.0)
    with pytest.raises(ValueError, match="derivative_filter"):
        margins(plant, LQR(plant), derivative_filter=10.0)
    with pytest.raises(ValueError, match="derivative_filter"):
        margins(plant, PID(-300, -60, -90), derivative_filter=-5.0)
    # a controller steeper than the plant rolls off: L improper
    with pytest.raises(ValueError, match="derivative_filter"):
        margins(plant, ct.tf([-1.0, 0.0, 0.0, 0.0], [1.0]))
    with pytest.raises(ValueError, match="derivative_filter"):
        closed_loop_system(plant, PID(-300, -60, -90))
    with pytest.raises(TypeError, match="plant"):
        margins(PAPER, PID(-300, -60, -90))
    with pytest.raises(ValueError, match="kp, ki, kd"):
        pid_stability_region(plant, math.nan, 0.0, -1.0)


# --- figures and the command line -------------------------------------------------------------
def test_figures_are_pure_and_mark_the_margins():
    from matplotlib.figure import Figure

    from reports.figures.margins import (
        bode_figure,
        nyquist_figure,
        pole_zero_figure,
        root_locus_figure,
        sensitivity_figure,
        stability_region_figure,
    )

    plant = CartPole(PAPER)
    pid = PID(*PAPER_SETS["RMSE"])
    mr_pid = margins(plant, pid)
    mr_lqr = margins(plant, LQR(plant, dt=0.01))
    bode = bode_figure(mr_pid)
    assert isinstance(bode, Figure) and len(bode.axes) == 2
    w, mag = bode.axes[0].lines[0].get_data()
    i = int(np.argmin(np.abs(w - mr_pid.gain_crossover_frequency)))
    assert abs(mag[i]) < 0.1                              # 0 dB at the gain crossover
    ny = nyquist_figure(mr_pid)
    marks = [ln for ln in ny.axes[0].lines if list(ln.get_xdata()) == [-1]]
    assert marks and list(marks[0].get_ydata()) == [0]
    assert any("N = -1" in t.get_text() for t in ny.axes[0].texts)
    x, y = ny.axes[0].lines[0].get_data()
    assert np.all(np.hypot(x, y) <= 2 * 3.0 + 1e-9)       # squeezed into the outer ring
    rl = root_locus_figure(plant, pid)
    nominal = [ln for ln in rl.axes[0].lines if ln.get_label() == "k = 1"][0]
    np.testing.assert_allclose(np.sort(nominal.get_xdata()),
                               np.sort(mr_pid.closed_loop_poles.real), rtol=1e-6)
    pz = pole_zero_figure([mr_pid, mr_lqr])
    assert [ax.get_title() for ax in pz.axes] == ["s-plane", "z-plane"]
    sens = sensitivity_figure([mr_pid, mr_lqr])
    _, s_pid = sens.axes[0].lines[0].get_data()
    assert s_pid.max() <= mr_pid.ms * (1 + 1e-9)
    reg = stability_region_figure(plant, [0.0, -63.55], resolution=40)
    assert len([ax for ax in reg.axes if ax.axison]) == 2
    with pytest.raises(TypeError, match="results"):
        sensitivity_figure([])
    for one_loop_figure in (bode_figure, nyquist_figure):
        with pytest.raises(TypeError, match="mr"):
            one_loop_figure([mr_pid, mr_lqr])            # not silently only the first
    with pytest.raises(ValueError, match="resolution"):
        stability_region_figure(plant, [0.0], resolution=5)
    with pytest.raises(ValueError, match="kp_range"):
        stability_region_figure(plant, [0.0], kp_range=(1.0, -1.0))
    with pytest.raises(ValueError, match="gains"):
        root_locus_figure(plant, pid, gains=[-1.0])
    with pytest.raises(ValueError, match="labels"):
        pole_zero_figure([mr_pid], labels=["a", "b"])


def test_the_report_says_marginal_where_the_nyquist_curve_passes_through_minus_one():
    """P's closed-loop poles sit on the imaginary axis, so 1 + L(jw) = 0 there: its label
    says so instead of an N, P, Z that break Z = N + P. For a stable loop the distance of
    the curve to -1 is min |1 + L| = 1 / Ms."""
    from reports.figures.margins import (THROUGH_MINUS_ONE, distance_to_minus_one,
                                        nyquist_figure, nyquist_label)

    plant = CartPole(PAPER)
    mr_p = margins(plant, PID(*PAPER_SETS["P"]))
    # independently: P = theta/u of the linear model, L = -Kp P at w = |Im| of the pole
    A, B = linear_model(PAPER)
    w0 = float(np.max(np.abs(mr_p.closed_loop_poles.imag)))
    p_jw = (np.linalg.solve(1j * w0 * np.eye(4) - A, B))[2, 0]
    assert abs(1.0 - PAPER_SETS["P"][0] * p_jw) < 1e-9
    assert distance_to_minus_one(mr_p) < THROUGH_MINUS_ONE
    assert nyquist_label(mr_p).startswith("marginal: passes through -1")
    ny = nyquist_figure(mr_p)
    assert any("marginal: passes through -1" in t.get_text() for t in ny.axes[0].texts)
    assert "squeezed" in ny.axes[0].get_xlabel()
    for gains in (PAPER_SETS["PD"], PAPER_SETS["RMSE"]):
        mr = margins(plant, PID(*gains))
        assert distance_to_minus_one(mr) == pytest.approx(1.0 / mr.ms, rel=2e-3)
        assert nyquist_label(mr).startswith(f"N = {mr.nyquist_encirclements}")


def test_the_report_margin_rows_name_what_the_loop_leaves_out():
    from reports.figures.margins import MARGIN_HEADER, margin_rows

    plant = CartPole(PAPER)
    named = [("P", margins(plant, PID(*PAPER_SETS["P"]))),
             ("PD", margins(plant, PID(*PAPER_SETS["PD"]))),
             ("LQR", margins(plant, LQR(plant))), ("LQR again", margins(plant, LQR(plant))),
             ("LQR @ 20 Hz", margins(plant, LQR(plant, dt=0.05)))]
    rows = {r[0]: dict(zip(MARGIN_HEADER, r)) for r in margin_rows(named)}
    assert rows["P"]["verdict"] == "marginal: passes through -1"
    # the PID loop on theta leaves the cart's double pole at s = 0 outside (4 states, the
    # theta/u transfer function of order 2)
    assert rows["PD"]["outside the loop"] == "cart: 2 at s = 0"
    assert rows["LQR"]["outside the loop"] == "none"
    assert rows["LQR again"]["verdict"] == "stable (= LQR)"
    assert rows["LQR @ 20 Hz"]["Ts ms"] == "50" and rows["LQR"]["Ts ms"] == "cont."
    m20 = named[-1][1]
    assert float(rows["LQR @ 20 Hz"]["disk alpha"]) == pytest.approx(m20.disk_margin, rel=2e-3)
    assert float(rows["LQR @ 20 Hz"]["Ms"]) == pytest.approx(m20.ms, abs=5e-4) and m20.ms > 1
    # Kalman's inequality: the continuous LQR's |S| <= 1, so Ms = 1 to print precision
    assert rows["LQR"]["Ms"] == "1.000"


def test_the_sampled_pid_loses_the_phase_of_its_hold_and_its_backward_difference():
    """At sample time dt the zero-order hold lags by w dt / 2 and the backward-difference
    derivative by another w dt / 2, so the sampled PD's phase margin is the continuous one
    less w_c dt (rad) at the crossover; the cart's two modes stay outside the loop at z = 1;
    the undamped P loop, marginal in continuous time, is unstable once sampled."""
    from analysis.linear.loops import SampledPID

    plant = CartPole(PAPER)
    mc = margins(plant, PID(*PAPER_SETS["PD"]))
    for dt in (0.01, 0.05):
        md = margins(plant, SampledPID(PID(*PAPER_SETS["PD"], dt=dt)))
        assert md.dt == dt and md.loop_stable and not md.stable
        assert md.uncontrolled_modes.size == 2 and np.allclose(md.uncontrolled_modes, 1.0)
        if dt == 0.01:
            expected = mc.phase_margin - math.degrees(mc.gain_crossover_frequency * dt)
            assert md.phase_margin == pytest.approx(expected, abs=0.3)
        assert md.ms > 1.0 and md.gain_margins[1] < math.inf
        assert np.max(np.abs(md.closed_loop_poles)) < 1.0     # inside the unit circle
    mp = margins(plant, SampledPID(PID(*PAPER_SETS["P"], dt=0.01)))
    assert not mp.loop_stable and not mp.stable and mp.closed_loop_rhp_poles == 2
    with pytest.raises(TypeError, match="pid"):
        SampledPID(LQR(plant))


def clockwise_encirclements_of_minus_one(x, y):
    """Winding of the closed curve (w > 0 branch, then its mirror image run backwards) around
    -1, clockwise positive, from the summed angle increments of z + 1."""
    z = np.asarray(x) + 1j * np.asarray(y)
    closed = np.concatenate([z, np.conj(z[::-1])])
    steps = np.angle((closed[1:] + 1.0) / (closed[:-1] + 1.0))
    assert np.abs(steps).max() < 0.5 * math.pi             # sampled densely enough to count
    return -steps.sum() / (2 * math.pi)


@pytest.mark.parametrize("dt", [0.01, 0.05, None])
def test_nyquist_figure_draws_the_curve_the_count_is_made_on(dt):
    """For a discrete LQR a z-plane contour indented around the cart's double pole at z = 1
    circles -1 three times; the figure must show the curve N is counted on, and N + P = Z
    with P and Z from eigenvalues computed here."""
    from reports.figures.margins import nyquist_figure

    plant = CartPole(PAPER)
    lqr = LQR(plant, dt=dt)
    mr = margins(plant, lqr)
    fig = nyquist_figure(mr)
    x, y = fig.axes[0].lines[0].get_data()
    winding = clockwise_encirclements_of_minus_one(x, y)
    assert winding == pytest.approx(round(winding), abs=1e-6)
    assert round(winding) == mr.nyquist_encirclements
    A, B = linear_model(PAPER)
    if dt is not None:
        big = np.zeros((5, 5))
        big[:4, :4], big[:4, 4:] = A, B
        e = expm(big * dt)
        A, B = e[:4, :4], e[:4, 4:]
    ol, cl = np.linalg.eigvals(A), np.linalg.eigvals(A - B @ np.array(lqr.K))
    unstable = (lambda v: np.abs(v) > 1 + 1e-9) if dt else (lambda v: v.real > 1e-9)
    assert round(winding) == int(np.sum(unstable(cl))) - int(np.sum(unstable(ol))) == -1
    assert any(f"N = {mr.nyquist_encirclements} " in t.get_text() for t in fig.axes[0].texts)


def test_cli_prints_the_table_and_writes_the_figures(tmp_path, capsys):
    from reports.cli import main

    rc = main(["margins", "--pid", "-308.08", "-63.55", "-94.96", "--pid", "200", "20", "100",
               "--lqr", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert out.count("Margins of") == 3
    assert "unstable" in out and "GM low" in out
    pngs = sorted(p.name for p in tmp_path.iterdir())
    assert "stability_region.png" in pngs and "pole_zero.png" in pngs
    assert len(pngs) == 3 * 3 + 3
    assert all((tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in pngs)
    assert not [n for n in pngs if n.startswith(".")]     # no temporary files left


def test_cli_takes_the_shared_plant_options_and_leaves_its_arguments_alone(capsys):
    from reports.cli import build_parser

    args = build_parser().parse_args(["margins", "--integral", "--preset", "gym",
                                      "--friction", "coulomb"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"plant {GYM.name}:") and "friction 'coulomb'" in out
    assert out.count("Margins of LQR") == 1 and "Margins of PID" not in out
    assert args.lqr is False                              # --integral implied it locally


def test_saved_figure_format_follows_the_suffix(tmp_path):
    from reports.figures.plots import save_figure
    from reports.figures.margins import bode_figure

    fig = bode_figure(margins(CartPole(PAPER), PID(*PAPER_SETS["RMSE"])))
    assert save_figure(fig, tmp_path / "b.pdf").read_bytes()[:5] == b"%PDF-"
    assert save_figure(fig, tmp_path / "b.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="path"):
        save_figure(fig, tmp_path / "b.nope")
    assert not list(tmp_path.glob("*.nope")) and not list(tmp_path.glob(".*"))


def test_cli_bad_input_is_exit_2_with_one_line(capsys):
    from reports.cli import main

    assert main(["margins", "--pid", "-300", "-60", "-90", "--filter", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "derivative_filter" in err
    assert main(["margins", "--lqr-dt", "0"]) == 2
    assert "dt" in capsys.readouterr().err


def test_example_script_runs(tmp_path, monkeypatch, capsys):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "reports" / "examples" / \
        "margins_example.py"
    monkeypatch.setattr("sys.argv", [str(script), str(tmp_path)])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    assert "Margins of PID" in out and "Margins of LQR" in out
    assert (tmp_path / "lqr_bode.png").exists() and (tmp_path / "pid_nyquist.png").exists()


# -- scale-aware verdicts (a fast discrete loop, a tiny gain, a large gain) -------------------
@pytest.mark.parametrize("make", [
    lambda p: LQR(p, dt=1e-5), lambda p: LQR(p, dt=1e-6), lambda p: LQR(p, R=1e-8),
    lambda p: LQR(p, dt=1e-5, integral_action=True), lambda p: PID(-200.0, -1e-6, -20.0),
    lambda p: PID(-200.0, -1e-9, -100.0), lambda p: PID(-1e5, -1e3, -1e4),
], ids=["lqr-dt-1e-5", "lqr-dt-1e-6", "lqr-R-1e-8", "lqr-integral-dt-1e-5", "pid-ki-1e-6",
        "pid-ki-1e-9", "pid-huge"])
def test_verdict_is_consistent_whatever_the_scale(make):
    plant = CartPole(PAPER)
    ctrl = make(plant)
    m = margins(plant, ctrl)
    assert m.loop_stable and m.consistent is True, m.verdict
    assert m.stable == (not isinstance(ctrl, PID))      # a PID on theta leaves the cart out
    assert m.nyquist_encirclements + m.open_loop_rhp_poles == m.closed_loop_rhp_poles == 0
    if isinstance(ctrl, PID):
        assert bool(pid_stability_region(plant, ctrl.kp, ctrl.ki, ctrl.kd))


def test_verdict_agrees_with_the_routh_region_on_random_gains():
    plant = CartPole(PAPER)
    rng = np.random.default_rng(7)
    gains = np.column_stack([-10 ** rng.uniform(0, 4, 40), -10 ** rng.uniform(-8, 3, 40),
                             -10 ** rng.uniform(-2, 3, 40)])
    gains[::5] *= -1.0                                  # some destabilising sign choices
    for kp, ki, kd in gains:
        m = margins(plant, PID(kp, ki, kd))
        assert m.loop_stable == bool(pid_stability_region(plant, kp, ki, kd)), (kp, ki, kd, m.verdict)
        assert m.consistent is not False, (kp, ki, kd, m.verdict)


@pytest.mark.parametrize("case", ["pid", "lqr", "lqr-discrete", "filtered-pid"])
def test_disk_margins_equal_python_control(case):
    """The vectorised disk margins equal python-control's ``disk_margins`` (SISO, skew 0)
    on the loop and grid ``margins`` uses, for continuous and discrete loops."""
    from analysis.linear.loops import build_loop
    from analysis.linear.stability import _proper_loop, disk_margins, frequency_grid

    plant = CartPole(PAPER)
    ctrl = {"pid": PID(-308.08, -63.55, -94.96),
            "filtered-pid": PID(-200.0, -20.0, -100.0, derivative_filter=100.0),
            "lqr": LQR(plant), "lqr-discrete": LQR(plant, dt=0.02)}[case]
    lp = build_loop(plant, ctrl, None)
    rn, rd, _ = _proper_loop(lp)
    dt = lp.dt or 0
    m = margins(plant, ctrl)
    grid = frequency_grid(rn, rd, np.asarray(lp.cl_poles, dtype=complex), [], lp.dt)
    kw = {"dt": dt} if dt else {}
    ref = ct.disk_margins(ct.tf(rn, rd, **kw), grid, skew=0.0)
    ours = disk_margins(rn, rd, dt, grid)
    np.testing.assert_allclose(ours, [float(v) for v in ref], rtol=1e-9)
    assert 0 < ours[0] < 2 and ours[1] > 0 and 0 < ours[2] <= 90
    np.testing.assert_allclose(m.disk_margin, ours[0], rtol=1e-6)


# -- a conditionally stable loop: several phase and gain crossovers ---------------------------
def test_conditionally_stable_loop_takes_the_nearest_crossings_and_the_phase_mod_360():
    """A hand-written controller on a unit pendulum (M = m = l = 1, J = 0, g = 2: theta/u =
    1 / (s^2 - 4)) gives ``L = 1000 n / ((s^2 - 4) d)``, n = s^4 + 1.5 s^3 + 7.5 s^2 + 5.5 s
    + 9, d = s^4 + 7.7 s^3 + 300 s^2 + 770 s + 780. By hand at w = 0: L(0) = 9000 / (-4 *
    780), a phase crossing with k = 3120 / 9000 = 0.34667; a second one lies near 1 rad/s
    with k ~ 0.95. The closed loop is stable for k = 1 and unstable between the two, so the
    lower gain margin is the *largest* crossing below 1, not the smallest. Three gain
    crossovers, one with a negative phase margin (-176.4 deg near 3.1 rad/s): the delay it
    tolerates there is (PM mod 360) / w = 183.6 deg / w, about 1.03 s; the delay margin is the
    smallest over the crossovers, 12.26 deg at 35.48 rad/s = 6.03 ms."""
    plant = CartPole(dataclasses.replace(PAPER, M=1.0, m=1.0, l=1.0, J=0.0, g=2.0, mu=0.0,
                                         b=0.0, friction="none", name="unit"))
    n = np.array([1.0, 1.5, 7.5, 5.5, 9.0])
    d = np.array([1.0, 7.7, 300.0, 770.0, 780.0])
    den = np.polymul([1.0, 0.0, -4.0], d)
    mr = margins(plant, ct.tf(-1000.0 * n, d))

    def L(w):
        s = 1j * np.asarray(w, dtype=float)
        return 1000.0 * np.polyval(n, s) / np.polyval(den, s)

    # the crossings, found here by bracketing sign changes on a dense grid (no polynomials)
    w = np.logspace(-3, 3, 200_001)
    lv = L(w)
    pcs = [(0.0, -1.0 / L(0.0).real)]
    for i in np.flatnonzero(np.sign(lv.imag[:-1]) != np.sign(lv.imag[1:])):
        wc = brentq(lambda x: L(x).imag, w[i], w[i + 1], xtol=1e-14)
        if L(wc).real < 0:
            pcs.append((wc, -1.0 / L(wc).real))
    gcs = []
    mag = np.abs(lv) - 1.0
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        wc = brentq(lambda x: abs(L(x)) - 1.0, w[i], w[i + 1], xtol=1e-14)
        gcs.append((wc, math.degrees(np.angle(-L(wc)))))
    assert pcs[0][1] == pytest.approx(3120.0 / 9000.0, rel=1e-12)
    ks = sorted(k for _, k in pcs)
    assert len(ks) == 2 and ks[0] < ks[1] < 1.0
    assert mr.loop_stable
    assert mr.gain_margins[0] == pytest.approx(ks[1], rel=1e-9)        # the largest below 1
    assert mr.gain_margins[1] == math.inf
    assert sorted(k for _, k in mr.phase_crossovers) == pytest.approx(ks, rel=1e-9)

    def stable_at(k):
        return bool(np.all(np.roots(np.polyadd(den, k * 1000.0 * n)).real < 0))

    assert stable_at(1.0) and stable_at(ks[1] * 1.001) and not stable_at(ks[1] * 0.999)
    assert not stable_at(0.5 * (ks[0] + ks[1]))          # unstable between the two crossings
    # the delay margin: (PM mod 360) / w at each crossover, the smallest of them
    assert len(gcs) == 3 and any(pm < -170.0 for _, pm in gcs)
    taus = [math.radians(pm % 360.0) / wc for wc, pm in gcs]
    neg = next(t for (wc, pm), t in zip(gcs, taus) if pm < 0)
    assert neg == pytest.approx(math.radians(360.0 - 176.375) / 3.09686, rel=1e-3)
    assert mr.delay_margin == pytest.approx(min(taus), rel=1e-9)
    assert mr.delay_margin == pytest.approx(math.radians(12.2603) / 35.4789, rel=1e-4)
    # and that delay is where the loop turns unstable (a 12th-order Pade approximation)
    for factor, ok in ((0.98, True), (1.02, False)):
        num_d, den_d = ct.pade(mr.delay_margin * factor, 12)
        cl = np.polyadd(np.polymul(den, den_d), 1000.0 * np.polymul(n, num_d))
        assert bool(np.all(np.roots(cl).real < 0)) is ok, factor
