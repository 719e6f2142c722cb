"""The plant: compiled vs symbolic evaluation, physics invariants, closed forms, friction, presets.

Expected values come from closed forms derived here, from published references (the Michigan
Control Tutorials state-space matrices, Gymnasium's cart-pole equations) or from the reference
physics in ``conftest.py`` (the issue's equations solved by ``numpy.linalg.solve``).
"""
from __future__ import annotations

import math
from dataclasses import FrozenInstanceError, replace

import casadi as ca
import numpy as np
import pytest

from analysis import simulate
from plant import CTMS, GYM, PAPER, CartPole, PlantParams, preset
from plant.dynamics import accel_kernel

PRESETS = {"paper": PAPER, "ctms": CTMS, "gym": GYM}
FRICTIONS = ("none", "paper", "coulomb")


def variant(base: PlantParams, friction: str) -> PlantParams:
    """``base`` with the given friction model; mu > 0 so that dry friction matters."""
    mu = base.mu if base.mu > 0 else 0.2
    return replace(base, friction=friction, mu=mu)


ALL_VARIANTS = [pytest.param(name, fr, id=f"{name}-{fr}") for name in PRESETS for fr in FRICTIONS]
SEEDS = {(name, fr): i for i, (name, fr) in enumerate((n, f) for n in PRESETS for f in FRICTIONS)}


class ZeroForce:
    """A controller that never pushes (dt None: called every plant step)."""

    dt = None
    last_info = {}

    def reset(self):
        pass

    def __call__(self, t, s):
        return 0.0


class ConstantForce(ZeroForce):
    def __init__(self, force):
        self.force = force

    def __call__(self, t, s):
        return self.force


def random_inputs(params: PlantParams, n: int, seed: int):
    """States and forces that visit every branch of every friction model.

    A third of the cart speeds lie strictly inside the stiction band (a few exactly 0), the
    rest well outside it; the forces straddle the dry-friction threshold ``c`` (a few exactly
    +-c) and reach the actuator range.
    """
    rng = np.random.default_rng(seed)
    v = params.stiction_velocity
    c = params.coulomb_force
    s = np.empty((n, 4))
    s[:, 0] = rng.uniform(-5, 5, n)
    kind = rng.integers(0, 3, n)
    s[:, 1] = np.where(kind == 0, rng.uniform(-0.99 * v, 0.99 * v, n),
                       rng.choice([-1, 1], n) * rng.uniform(1.01 * v, 5.0, n))
    s[:5, 1] = 0.0
    s[:, 2] = rng.uniform(-2 * math.pi, 2 * math.pi, n)
    s[:, 3] = rng.uniform(-10, 10, n)
    u = np.where(rng.random(n) < 0.5, rng.uniform(-3 * c, 3 * c, n),
                 rng.uniform(-600, 600, n))
    u[5:10] = [c, -c, 0.0, 0.5 * c, -0.5 * c]
    return s, u


# -- compiled kernel vs CasADi ----------------------------------------------------------------
@pytest.mark.parametrize("name, friction", ALL_VARIANTS)
def test_kernel_matches_casadi(name, friction):
    """Both evaluations of the one equations-of-motion function agree to 1e-12.

    Tolerance: each is the same ~40-operation expression in double precision, the 2x2 mass
    matrix is well conditioned (det = J (M+m) + M m l^2 > 0 is not a near-cancellation), so
    the two differ by a few ulps (~1e-15 relative) at most; 1e-12 relative plus 1e-12 absolute
    (the absolute part for accelerations that are exactly or nearly 0) leaves a 1000x margin
    while still catching any real difference in the physics.
    """
    params = variant(PRESETS[name], friction)
    plant = CartPole(params)
    s, u = random_inputs(params, 1000, seed=SEEDS[name, friction])
    f = plant.casadi_dynamics.map(s.shape[0])
    sym = np.array(f(s.T, u[None, :])).T
    args = params.kernel_args()
    code = params.friction_code
    kern = np.array([accel_kernel(si[1], si[2], si[3], ui, *args, code) for si, ui in zip(s, u)])
    np.testing.assert_allclose(sym[:, 0], s[:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(sym[:, 2], s[:, 3], rtol=0, atol=0)
    np.testing.assert_allclose(kern[:, 0], sym[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kern[:, 1], sym[:, 3], rtol=1e-12, atol=1e-12)
    # the public method is that same kernel
    dyn = np.array([plant.derivative(si, ui) for si, ui in zip(s, u)])
    np.testing.assert_allclose(dyn[:, [1, 3]], kern, rtol=0, atol=0)


@pytest.mark.parametrize("name, friction", ALL_VARIANTS)
def test_kernel_matches_reference_equations(name, friction, ref):
    params = variant(PRESETS[name], friction)
    plant = CartPole(params)
    s, u = random_inputs(params, 300, seed=7)
    for si, ui in zip(s, u):
        expected = ref.accel(params, si[1], si[2], si[3], ui)
        got = plant.accelerations(si, ui)
        scale = 1.0 + max(abs(expected[0]), abs(expected[1]))
        assert abs(got[0] - expected[0]) <= 1e-11 * scale
        assert abs(got[1] - expected[1]) <= 1e-11 * scale


def test_casadi_function_signature():
    f = CartPole(PAPER).casadi_dynamics
    assert isinstance(f, ca.Function)
    assert f.n_in() == 2 and f.n_out() == 1
    assert f.size_in(0) == (4, 1) and f.size_in(1) == (1, 1) and f.size_out(0) == (4, 1)


# -- physics invariants -----------------------------------------------------------------------
@pytest.mark.parametrize("name, friction", ALL_VARIANTS)
def test_upright_equilibrium(name, friction):
    plant = CartPole(variant(PRESETS[name], friction))
    np.testing.assert_array_equal(plant.derivative(np.zeros(4), 0.0), np.zeros(4))
    np.testing.assert_array_equal(plant.target, np.zeros(4))


@pytest.mark.parametrize("name, friction", ALL_VARIANTS)
def test_mirror_symmetry(name, friction):
    """(s, u) -> (-s, -u) gives -ds/dt: the physics has no preferred side."""
    params = variant(PRESETS[name], friction)
    plant = CartPole(params)
    s, u = random_inputs(params, 200, seed=3)
    for si, ui in zip(s, u):
        np.testing.assert_allclose(plant.derivative(-si, -ui), -plant.derivative(si, ui),
                                   rtol=1e-14, atol=1e-14)


def test_hanging_equilibrium():
    """The rod hanging straight down (theta = pi) is also at rest without force."""
    for params in PRESETS.values():
        plant = CartPole(replace(params, friction="none"))
        d = plant.derivative([0.3, 0.0, math.pi, 0.0], 0.0)
        np.testing.assert_allclose(d, 0.0, atol=1e-14)


@pytest.mark.parametrize("name", list(PRESETS))
def test_energy_conserved_under_rk4(name):
    """No force and no friction: the mechanical energy is a constant of the motion.

    RK4's global error is O(dt^4). For a swing from theta0 = 1 rad through the bottom the
    rod's angular speed stays below w ~ 10 rad/s for these presets, so at dt = 1 ms the
    energy error is of order (w dt)^4 ~ 1e-8 of the energy scale m g l (the constant in front
    of the rate is below 1 here: we measure 4e-12 .. 1.3e-10 over 3 s). We hold the drift to
    1e-8 m g l and check that halving dt shrinks it by more than 12x (16x for a fourth-order
    method; a first- or second-order drift would shrink by 2x or 4x).
    """
    params = replace(PRESETS[name], friction="none", b=0.0, mu=0.0, force_limit=math.inf)
    plant = CartPole(params)
    s0 = [0.0, 0.0, 1.0, 0.0]
    scale = params.m * params.g * params.l
    drifts = []
    for dt in (2e-3, 1e-3):
        tr = simulate(plant, ZeroForce(), s0, 3.0, dt=dt, integrator="rk4")
        assert tr.completed
        e = np.array([plant.energy(si) for si in tr.s])
        drifts.append(np.max(np.abs(e - e[0])) / scale)
        assert np.max(np.abs(tr.s[:, 2])) > 2.0      # it really swung through the bottom
    assert drifts[1] < 1e-8
    assert drifts[0] / drifts[1] > 12.0


def test_energy_closed_form():
    """E = 1/2 (M+m) xd^2 - m l xd thd cos + 1/2 (J + m l^2) thd^2 + m g l cos (eqs. 13-14)."""
    p = CTMS
    s = [0.4, 1.3, 0.7, -2.1]
    M, m, l, J, g = p.M, p.m, p.l, p.J, p.g
    xd, th, thd = s[1], s[2], s[3]
    # kinetic energy of the cart, the rod's centre of mass (eqs. 10-11) and its spin
    vxm = xd - l * thd * math.cos(th)
    vym = -l * thd * math.sin(th)
    expected = 0.5 * M * xd ** 2 + 0.5 * m * (vxm ** 2 + vym ** 2) + 0.5 * J * thd ** 2 \
        + m * g * l * math.cos(th)
    assert CartPole(p).energy(s) == pytest.approx(expected, rel=1e-14)


# -- closed forms for the paper's point mass (J = b = 0) ------------------------------------
def paper_closed_form(M, m, l, g, theta, theta_dot, F):
    """Eliminating th'' = (g sin + x'' cos) / l (eq. 27) from eq. (20):

        x'' (M + m - m cos^2) = F - m l th'^2 sin + m g sin cos
    """
    sn, cs = math.sin(theta), math.cos(theta)
    xdd = (F - m * l * theta_dot ** 2 * sn + m * g * sn * cs) / (M + m * sn ** 2)
    thdd = (g * sn + xdd * cs) / l
    return xdd, thdd


def test_paper_closed_form_accelerations():
    rng = np.random.default_rng(11)
    params = replace(PAPER, friction="none")
    plant = CartPole(params)
    for _ in range(200):
        xd, th, thd, u = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-8, 8), \
            rng.uniform(-500, 500)
        expected = paper_closed_form(5.0, 5.0, 1.0, 9.8, th, thd, u)
        got = plant.accelerations([0.0, xd, th, thd], u)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_paper_dead_zone_eq21():
    """F = 0 while |u| < mu (M+m) g (strict); else u -/+ mu (M+m) g; whatever the speed."""
    plant = CartPole(PAPER)
    c = 0.3 * (5.0 + 5.0) * 9.8
    assert PAPER.coulomb_force == pytest.approx(c, rel=1e-15)
    th, thd = 0.3, -0.7
    for x_dot in (0.0, 2.5, -4.0):
        for u, F in [(0.0, 0.0), (0.999 * c, 0.0), (-0.999 * c, 0.0), (c, 0.0), (-c, 0.0),
                     (c + 1.0, 1.0), (-(c + 5.0), -5.0), (500.0, 500.0 - c),
                     (-500.0, -500.0 + c)]:
            expected = paper_closed_form(5.0, 5.0, 1.0, 9.8, th, thd, F)
            np.testing.assert_allclose(plant.accelerations([0.0, x_dot, th, thd], u), expected,
                                       rtol=1e-12, atol=1e-12)
    # upright and at rest, a push inside the dead zone moves nothing, even for a moving cart
    for x_dot in (0.0, 3.0):
        np.testing.assert_array_equal(plant.derivative([0.0, x_dot, 0.0, 0.0], 0.9 * c),
                                      [x_dot, 0.0, 0.0, 0.0])
    # just past the threshold the cart accelerates as a point mass cart would: x'' = F / M
    xdd, thdd = plant.accelerations([0, 0, 0, 0], c + 2.0)
    assert xdd == pytest.approx(2.0 / 5.0, rel=1e-9)
    assert thdd == pytest.approx(2.0 / 5.0 / 1.0, rel=1e-9)


def test_viscous_friction_adds_minus_b_xdot(ref):
    """CTMS has b = 0.1: the net force is u - b x_dot."""
    plant = CartPole(CTMS)
    s = [0.0, 2.0, 0.4, 1.0]
    F = 3.0 - 0.1 * 2.0
    no_b = CartPole(replace(CTMS, b=0.0))
    np.testing.assert_allclose(plant.accelerations(s, 3.0), no_b.accelerations(s, F),
                               rtol=1e-14, atol=1e-15)


# -- Coulomb friction with stiction -----------------------------------------------------------
COULOMB = replace(PAPER, friction="coulomb", name="coulomb")


def test_coulomb_cart_at_rest_stays_at_rest():
    plant = CartPole(COULOMB)
    c = COULOMB.coulomb_force
    for u in (0.0, 10.0, -0.99 * c):
        xdd, thdd = plant.accelerations([0.0, 0.0, 0.0, 0.0], u)
        assert xdd == 0.0 and thdd == 0.0
    # a tilted rod pushes on the cart; friction (< c) still holds it
    xdd, thdd = plant.accelerations([0.0, 0.0, 0.05, 0.0], 5.0)
    assert abs(xdd) < 1e-13
    assert thdd == pytest.approx(9.8 * math.sin(0.05) / 1.0, rel=1e-12)   # rod on a fixed pivot
    tr = simulate(CartPole(COULOMB), ConstantForce(10.0), [0, 0, 0, 0], 1.0, integrator="rk4")
    np.testing.assert_array_equal(tr.s, 0.0)


def test_coulomb_breakaway_and_sliding():
    plant = CartPole(COULOMB)
    c = COULOMB.coulomb_force
    # at rest, upright, pushed past the friction limit: net force u - c, x'' = F / M
    xdd, _ = plant.accelerations([0, 0, 0, 0], c + 10.0)
    assert xdd == pytest.approx(10.0 / 5.0, rel=1e-12)
    # moving: friction opposes the velocity with c regardless of the push
    for v in (1.0, -1.0):
        xdd, _ = plant.accelerations([0, v, 0, 0], 0.0)
        assert xdd == pytest.approx(-math.copysign(c, v) / 5.0, rel=1e-12)
        xdd, _ = plant.accelerations([0, v, 0, 0], 10.0)
        assert xdd == pytest.approx((10.0 - math.copysign(c, v)) / 5.0, rel=1e-12)


def test_coulomb_moving_cart_decelerates_and_stops():
    """A sliding block (rod mass negligible) stops at t = v0 / (mu g) after v0^2 / (2 mu g).

    The stiction band (1 cm/s) is wider than one step's change of speed (mu g dt = 3 mm/s), so
    the speed cannot jump over it and the cart sticks instead of chattering.
    """
    params = replace(COULOMB, m=1e-9, force_limit=math.inf, stiction_velocity=0.01)
    v0 = 1.0
    tr = simulate(CartPole(params), ZeroForce(), [0, v0, 0, 0], 0.6, dt=1e-3, integrator="rk4")
    a = 0.3 * 9.8
    t_stop = v0 / a
    xd = tr.s[:, 1]
    moving = xd > params.stiction_velocity
    n_moving = int(np.argmin(moving))                       # first sample inside the band
    assert np.all(moving[:n_moving]) and not np.any(moving[n_moving:])
    assert np.all(np.diff(xd[:n_moving]) < 0)                # decelerating while moving
    np.testing.assert_allclose(xd[:n_moving], v0 - a * tr.t[:n_moving], atol=1e-6)
    # it enters the band when v0 - a t = v_stick, then sticks: the speed no longer changes
    assert tr.t[n_moving] == pytest.approx(t_stop - params.stiction_velocity / a, abs=1.5e-3)
    assert np.ptp(xd[n_moving:]) < 1e-9
    assert tr.s[-1, 0] == pytest.approx(v0 ** 2 / (2 * a), abs=4e-3)


# -- published references ---------------------------------------------------------------------
def test_ctms_linearisation_matches_published_matrices():
    """The Michigan Control Tutorials' state-space model (Inverted Pendulum: System Modeling):
    A = [0 1 0 0; 0 -0.1818 2.6727 0; 0 0 0 1; 0 -0.4545 31.1818 0], B = [0; 1.8182; 0; 4.5455].
    """
    f = CartPole(CTMS).casadi_dynamics
    s, u = ca.SX.sym("s", 4), ca.SX.sym("u", 1)
    ds = f(s, u)
    jac = ca.Function("lin", [s, u], [ca.jacobian(ds, s), ca.jacobian(ds, u)])
    A, B = (np.array(m) for m in jac(np.zeros(4), 0.0))
    A_pub = np.array([[0, 1, 0, 0], [0, -0.1818, 2.6727, 0], [0, 0, 0, 1],
                      [0, -0.4545, 31.1818, 0]])
    B_pub = np.array([[0], [1.8182], [0], [4.5455]])
    np.testing.assert_allclose(A, A_pub, atol=6e-5)
    np.testing.assert_allclose(B, B_pub, atol=6e-5)


def test_gym_preset_matches_gymnasium_equations():
    """Gymnasium's CartPole-v1 (half-length l, uniform rod, its theta = -ours)::

        temp = (F + m l thd^2 sin) / (M + m)
        thdd = (g sin - cos temp) / (l (4/3 - m cos^2 / (M + m)))
        xdd  = temp - m l thdd cos / (M + m)
    """
    plant = CartPole(GYM)
    M, m, l, g = 1.0, 0.1, 0.5, 9.8
    rng = np.random.default_rng(5)
    for _ in range(100):
        xd, th, thd, F = rng.uniform(-2, 2), rng.uniform(-1, 1), rng.uniform(-3, 3), \
            rng.uniform(-10, 10)
        thg, thdg = -th, -thd
        temp = (F + m * l * thdg ** 2 * math.sin(thg)) / (M + m)
        thdd_g = (g * math.sin(thg) - math.cos(thg) * temp) / (
            l * (4.0 / 3.0 - m * math.cos(thg) ** 2 / (M + m)))
        xdd_g = temp - m * l * thdd_g * math.cos(thg) / (M + m)
        xdd, thdd = plant.accelerations([0.0, xd, th, thd], F)
        assert xdd == pytest.approx(xdd_g, rel=1e-12, abs=1e-12)
        assert thdd == pytest.approx(-thdd_g, rel=1e-12, abs=1e-12)


# -- parameters, presets, validation ----------------------------------------------------------
def test_preset_values_from_design():
    assert (PAPER.M, PAPER.m, PAPER.l, PAPER.J, PAPER.b, PAPER.mu, PAPER.g) == \
        (5.0, 5.0, 1.0, 0.0, 0.0, 0.3, 9.8)
    assert PAPER.friction == "paper" and PAPER.force_limit == 500.0
    assert (CTMS.M, CTMS.m, CTMS.l, CTMS.J, CTMS.b, CTMS.g) == (0.5, 0.2, 0.3, 0.006, 0.1, 9.8)
    assert CTMS.friction == "none" or CTMS.mu == 0.0
    assert (GYM.M, GYM.m, GYM.l, GYM.g) == (1.0, 0.1, 0.5, 9.8)
    assert GYM.J == pytest.approx(0.1 * (2 * 0.5) ** 2 / 12, rel=1e-15)   # uniform rod, length 2 l
    assert GYM.b == 0.0 and (GYM.friction == "none" or GYM.mu == 0.0)


def test_derived_properties():
    assert PAPER.total_mass == 10.0
    assert PAPER.pivot_inertia == 5.0
    assert PAPER.coulomb_force == pytest.approx(29.4, rel=1e-15)
    assert CTMS.pivot_inertia == pytest.approx(0.006 + 0.2 * 0.09, rel=1e-15)
    assert len({PlantParams(friction=f).friction_code for f in FRICTIONS}) == 3
    assert PAPER.kernel_args()[:7] == (5.0, 5.0, 1.0, 0.0, 0.0, 0.3, 9.8)


def test_preset_lookup():
    assert preset("paper") is PAPER and preset("CTMS") is CTMS and preset("Gym") is GYM
    with pytest.raises(ValueError, match="preset"):
        preset("nope")
    with pytest.raises(ValueError, match="preset"):
        preset(3)


def test_params_frozen_and_replace_validates():
    with pytest.raises(FrozenInstanceError):
        PAPER.M = 1.0
    with pytest.raises(ValueError, match=r"\bM\b"):
        replace(PAPER, M=-1.0)
    plant = CartPole(PAPER).with_params(m=2.0)
    assert plant.params.m == 2.0 and plant.params.M == 5.0
    with pytest.raises(ValueError, match=r"\bl\b"):
        CartPole(PAPER).with_params(l=0.0)


@pytest.mark.parametrize("field, bad", [
    ("M", 0.0), ("M", -1.0), ("M", math.nan), ("M", math.inf),
    ("m", 0.0), ("m", -0.1), ("m", math.nan),
    ("l", 0.0), ("l", -1.0), ("l", math.inf),
    ("g", 0.0), ("g", math.nan),
    ("J", -1e-3), ("J", math.nan), ("b", -0.1), ("b", math.inf), ("mu", -0.3), ("mu", math.nan),
    ("force_limit", 0.0), ("force_limit", -5.0), ("force_limit", math.nan),
    ("stiction_velocity", 0.0), ("stiction_velocity", -1.0),
    ("friction", "viscous"), ("friction", None),
])
def test_params_validation_names_the_field(field, bad):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        PlantParams(**{field: bad})


@pytest.mark.parametrize("field, bad", [("M", "5"), ("l", None), ("mu", [0.3]), ("name", 3)])
def test_params_wrong_type(field, bad):
    with pytest.raises(TypeError, match=rf"\b{field}\b"):
        PlantParams(**{field: bad})


def test_params_accept_good_edges():
    p = PlantParams(J=0.0, b=0.0, mu=0.0, force_limit=math.inf, M=np.float64(2.0), m=1)
    assert p.M == 2.0 and isinstance(p.m, float) and p.force_limit == math.inf


def test_cartpole_input_checks():
    with pytest.raises(TypeError, match="params"):
        CartPole({"M": 1.0})
    plant = CartPole(PAPER)
    with pytest.raises(ValueError, match=r"\bs\b"):
        plant.derivative([0.0, 0.0, 0.1], 0.0)
    with pytest.raises(ValueError, match=r"\bs\b"):
        plant.derivative([0.0, 0.0, math.nan, 0.0], 0.0)
    with pytest.raises(ValueError, match=r"\bu\b"):
        plant.derivative(np.zeros(4), math.inf)


def test_saturate():
    plant = CartPole(PAPER)
    assert plant.saturate(600.0) == 500.0
    assert plant.saturate(-1e9) == -500.0
    assert plant.saturate(123.5) == 123.5
    assert CartPole(CTMS).saturate(1e9) == 1e9


# -- plant files ------------------------------------------------------------------------
@pytest.mark.parametrize("params", [
    PAPER, CTMS, GYM,
    PlantParams(M=0.1 + 0.2, m=1 / 3, l=math.pi / 7, J=2.0 ** -40, b=1e-300, mu=0.123456789012345,
                g=9.80665, friction="coulomb", force_limit=math.inf,
                stiction_velocity=7.5e-5, name='bench "A" \u00e9 \\ 1'),
])
def test_plant_file_round_trip_is_exact(tmp_path, params):
    path = params.to_toml(tmp_path / "rig.toml")
    back = PlantParams.from_toml(path)
    assert back == params and back.name == params.name
    for name, value in params.as_dict().items():       # bit for bit, not approximately
        assert getattr(back, name) == value and type(getattr(back, name)) is type(value)
    import tomllib
    assert tomllib.loads(path.read_text())["M"] == params.M     # plain TOML for any reader
    assert [p.name for p in tmp_path.iterdir()] == ["rig.toml"]   # no temporary left


def test_plant_file_gets_the_umask(tmp_path):
    import os
    old = os.umask(0o027)
    try:
        path = PAPER.to_toml(tmp_path / "p.toml")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640


def test_plant_file_by_hand_and_bad_files(tmp_path):
    f = tmp_path / "lab.toml"
    f.write_text("[plant]\nM = 2\nm = 0.25\nl = 0.4\nfriction = 'paper'\nmu = 0.1\n")
    p = PlantParams.from_toml(f)
    assert (p.M, p.m, p.l, p.mu, p.friction, p.name) == (2.0, 0.25, 0.4, 0.1, "paper", "lab")
    assert p.g == PlantParams().g                     # left out: the class's default
    f.write_text("M = 2\nmass = 3\n")
    with pytest.raises(ValueError, match=r"lab.toml: unknown key 'mass'"):
        PlantParams.from_toml(f)
    f.write_text("M = -2\n")
    with pytest.raises(ValueError, match=r"lab.toml: M must be > 0"):
        PlantParams.from_toml(f)
    f.write_text("M = = 2\n")
    with pytest.raises(ValueError, match=r"lab.toml: not a valid TOML"):
        PlantParams.from_toml(f)
