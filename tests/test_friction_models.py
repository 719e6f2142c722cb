"""The dry-friction models of the plant (plant.params, plant.dynamics): Coulomb with a
breakaway force ("stiction"), Stribeck, asymmetric levels; and the friction comparison of
the identification (analysis.identification.friction) on logs simulated with each.

The reference physics here is written from the models' verbal definitions (PlantParams'
docstring) and solved by LU, as ``conftest.py`` does for the older models; nothing here
calls the kernel to make an expected value.
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from plant import PlantParams, casadi_dynamics
from plant.dynamics import accel_kernel

#: A small rig with every dry-friction parameter away from its default.
BASE = PlantParams(M=1.2, m=0.25, l=0.4, J=0.002, b=0.3, mu=0.08, g=9.81,
                   friction="stiction", stiction_ratio=1.6, stribeck_velocity=0.05,
                   mu_asymmetry=0.2, stiction_velocity=1e-3, name="bench")


def ref_net_force(p, x_dot, theta, theta_dot, u):
    """Horizontal force on the cart after friction ("none" and the three velocity-dependent
    dry-friction models), from the definitions: viscous ``-b x_dot``; Coulomb level
    ``mu (1 +- a) (M+m) g`` by the direction of motion; breakaway ``stiction_ratio`` times
    it ("stiction", "stribeck"; 1 for "coulomb"); Stribeck's sliding level decays from the
    breakaway force to the Coulomb level as ``exp(-|v| / v_s)``; sticking below
    ``stiction_velocity`` with whatever force keeps ``x'' = 0`` up to the breakaway."""
    M, m, l, J, b, g = p.M, p.m, p.l, p.J, p.b, p.g
    c = p.mu * (M + m) * g
    up, down = c * (1 + p.mu_asymmetry), c * (1 - p.mu_asymmetry)
    ratio = 1.0 if p.friction == "coulomb" else p.stiction_ratio
    visc = -b * x_dot
    if p.friction == "none":
        return u + visc
    if abs(x_dot) > p.stiction_velocity:
        level = up if x_dot > 0 else down
        if p.friction == "stribeck":
            level = level + (ratio * level - level) * math.exp(-abs(x_dot)
                                                                 / p.stribeck_velocity)
        return u + visc - math.copysign(level, x_dot)
    th_dd = m * g * l * math.sin(theta) / (J + m * l * l)
    needed = -m * l * math.cos(theta) * th_dd + m * l * theta_dot ** 2 * math.sin(theta)
    friction = min(max(needed - (u + visc), -ratio * up), ratio * down)
    return u + visc + friction


def ref_accel(p, x_dot, theta, theta_dot, u):
    M, m, l, J, g = p.M, p.m, p.l, p.J, p.g
    F = ref_net_force(p, x_dot, theta, theta_dot, u)
    sn, cs = math.sin(theta), math.cos(theta)
    A = np.array([[M + m, -m * l * cs], [-m * l * cs, J + m * l * l]])
    rhs = np.array([F - m * l * theta_dot ** 2 * sn, m * g * l * sn])
    return tuple(float(v) for v in np.linalg.solve(A, rhs))


def _kernel(p, x_dot, theta, theta_dot, u):
    return accel_kernel(x_dot, theta, theta_dot, u, *p.kernel_args(), p.friction_code)


def _states(n, seed=1):
    """Random states, a third of them inside the stiction band."""
    rng = np.random.default_rng(seed)
    xd = rng.normal(0.0, 0.3, n)
    xd[::3] = rng.uniform(-9e-4, 9e-4, len(xd[::3]))
    return np.column_stack([xd, rng.uniform(-1.4, 1.4, n), rng.normal(0, 2, n),
                            rng.normal(0, 6, n)])


@pytest.mark.parametrize("model", ["coulomb", "stiction", "stribeck"])
@pytest.mark.parametrize("asym", [0.0, 0.2, -0.7])
def test_kernel_equals_the_reference_physics(model, asym):
    p = dataclasses.replace(BASE, friction=model, mu_asymmetry=asym)
    for xd, th, thd, u in _states(300):
        want = ref_accel(p, xd, th, thd, u)
        got = _kernel(p, xd, th, thd, u)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("model", ["stiction", "stribeck"])
def test_compiled_and_casadi_agree(model):
    p = dataclasses.replace(BASE, friction=model)
    f = casadi_dynamics(p)
    for xd, th, thd, u in _states(200, seed=2):
        ds = np.array(f([0.0, xd, th, thd], [u])).ravel()
        got = _kernel(p, xd, th, thd, u)
        assert abs(ds[1] - got[0]) <= 1e-12 * max(1.0, abs(got[0]))
        assert abs(ds[3] - got[1]) <= 1e-12 * max(1.0, abs(got[1]))


def test_with_neutral_parameters_the_new_models_are_the_coulomb_model_to_the_bit():
    """Breakaway ratio 1 and no asymmetry: stiction and Stribeck are Coulomb exactly, and
    the Coulomb model reads neither the ratio nor the Stribeck velocity."""
    c = dataclasses.replace(BASE, friction="coulomb", stiction_ratio=1.0, mu_asymmetry=0.0)
    for xd, th, thd, u in _states(200, seed=3):
        want = _kernel(c, xd, th, thd, u)
        for other in (dataclasses.replace(c, friction="stiction"),
                      dataclasses.replace(c, friction="stribeck", stribeck_velocity=0.2),
                      dataclasses.replace(c, stiction_ratio=3.0, stribeck_velocity=0.3)):
            assert _kernel(other, xd, th, thd, u) == want


def _bare(p):
    """The cart alone (a pendulum too light to matter): x'' M = net force."""
    return dataclasses.replace(p, m=1e-9, J=0.0, b=0.0)


def test_a_cart_at_rest_needs_the_breakaway_force_then_slides_at_the_coulomb_level():
    p = _bare(dataclasses.replace(BASE, mu_asymmetry=0.0))
    c = p.mu * p.total_mass * p.g
    brk = p.stiction_ratio * c
    assert _kernel(p, 0.0, 0.0, 0.0, 0.99 * brk)[0] == 0.0          # held
    assert _kernel(p, 0.0, 0.0, 0.0, -0.99 * brk)[0] == 0.0
    a = _kernel(p, 0.0, 0.0, 0.0, 1.01 * brk)[0]                      # breaks away
    assert a * p.total_mass == pytest.approx(0.01 * brk, rel=1e-6)
    # sliding: the Coulomb level, below the breakaway force
    a = _kernel(p, 0.05, 0.0, 0.0, 0.99 * brk)[0]
    assert a * p.total_mass == pytest.approx(0.99 * brk - c, rel=1e-6)


def test_the_stribeck_level_decays_from_breakaway_to_coulomb():
    p = _bare(dataclasses.replace(BASE, friction="stribeck", mu_asymmetry=0.0))
    c = p.mu * p.total_mass * p.g
    for v in (0.0011, p.stribeck_velocity, 1.0):
        want = c * (1 + (p.stiction_ratio - 1) * math.exp(-v / p.stribeck_velocity))
        a = _kernel(p, v, 0.0, 0.0, 0.0)[0]
        assert -a * p.total_mass == pytest.approx(want, rel=1e-6)
    # at one Stribeck velocity the surplus over Coulomb is 1/e of the breakaway's (to the
    # pendulum's 1e-9 kg)
    a = -_kernel(p, p.stribeck_velocity, 0.0, 0.0, 0.0)[0] * p.total_mass
    assert (a - c) / ((p.stiction_ratio - 1) * c) == pytest.approx(math.exp(-1), rel=1e-7)
    a = -_kernel(p, 2.0, 0.0, 0.0, 0.0)[0] * p.total_mass
    assert a == pytest.approx(c, rel=1e-8)


@pytest.mark.parametrize("model", ["coulomb", "stiction", "stribeck"])
def test_asymmetric_levels_by_direction(model):
    p = _bare(dataclasses.replace(BASE, friction=model, mu_asymmetry=0.25))
    c = p.mu * p.total_mass * p.g
    up = -_kernel(p, 3.0, 0.0, 0.0, 0.0)[0] * p.total_mass
    down = _kernel(p, -3.0, 0.0, 0.0, 0.0)[0] * p.total_mass
    assert up == pytest.approx(1.25 * c, rel=1e-6) and down == pytest.approx(0.75 * c,
                                                                              rel=1e-6)
    ratio = 1.0 if model == "coulomb" else p.stiction_ratio
    held = 0.99 * ratio * 0.75 * c                  # below the -x breakaway force
    assert _kernel(p, 0.0, 0.0, 0.0, -held)[0] == 0.0
    assert _kernel(p, 0.0, 0.0, 0.0, -1.02 * ratio * 0.75 * c)[0] < 0.0
    assert _kernel(p, 0.0, 0.0, 0.0, 1.02 * ratio * 0.75 * c)[0] == 0.0   # +x holds more


def test_a_simulated_cart_sticks_and_slips():
    """A ramp of force on a cart at rest: it stays put until the ramp reaches the breakaway
    force (within one step of the ramp), then slides; the stiction model's friction drops
    to the Coulomb level, so the cart jumps ahead of a Coulomb cart's."""
    from plant import CartPole, Simulator

    p = dataclasses.replace(_bare(BASE), mu_asymmetry=0.0, force_limit=math.inf)
    brk = p.stiction_ratio * p.coulomb_force
    dt, rate = 1e-3, 2.0            # N/s
    sim = Simulator(CartPole(p), dt=dt, integrator="rk4")
    sim.reset(np.zeros(4))
    moved_at = None
    for k in range(int(1.2 * brk / rate / dt)):
        s = sim.step(rate * k * dt)
        if moved_at is None and abs(s[1]) > 0.0:
            moved_at = k * dt
    assert moved_at == pytest.approx(brk / rate, abs=2 * dt)
    assert s[1] > 0.0


@pytest.mark.parametrize("field, value, words", [
    ("stiction_ratio", 0.9, "stiction_ratio must be >= 1"),
    ("stiction_ratio", math.nan, "stiction_ratio must be finite"),
    ("stiction_ratio", 1e3, "stiction_ratio must be <= 100"),
    ("stribeck_velocity", 0.0, "stribeck_velocity must be > 0"),
    ("stribeck_velocity", math.inf, "stribeck_velocity must be finite"),
    ("mu_asymmetry", 1.5, "mu_asymmetry must be <= 1"),
    ("mu_asymmetry", -1.01, "mu_asymmetry must be >= -1"),
    ("friction", "stick", "friction must be one of"),
])
def test_new_parameters_are_validated(field, value, words):
    with pytest.raises(ValueError, match=words):
        dataclasses.replace(BASE, **{field: value})
    with pytest.raises((TypeError, ValueError), match=field):
        dataclasses.replace(BASE, **{field: "x" if field != "friction" else 3})


def test_plant_file_round_trip_keeps_the_friction(tmp_path):
    path = BASE.to_toml(tmp_path / "rig.toml")
    assert PlantParams.from_toml(path) == BASE


# -- the comparison of friction models on logs simulated with each ------------------------
#: A rig of the size of the identification tests' (every parameter away from PAPER).
RIG = PlantParams(M=6.5, m=3.5, l=0.8, J=0.0, b=1.5, mu=0.05, g=9.8, friction="none",
                  force_limit=500.0, name="rig")
TONES_HZ = np.array([0.25, 0.45, 0.7, 1.1, 1.9, 3.1, 4.7])


def _rk4(p, s, u, dt):
    def f(s):
        xdd, thdd = ref_accel(p, s[1], s[2], s[3], u)
        return np.array([s[1], xdd, s[3], thdd])

    k1 = f(s)
    k2 = f(s + 0.5 * dt * k1)
    k3 = f(s + 0.5 * dt * k2)
    k4 = f(s + dt * k3)
    return s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def experiment(p, t_final=2.0, dt=1e-3, amplitude=30.0, seed=3):
    """An LQR (designed on the frictionless rig) holds the rod up while a multisine force
    shakes the cart; the encoders log x and theta every step. Returns ``t, x, theta, u``."""
    from controllers import LQR
    from plant import ENCODERS, CartPole

    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, len(TONES_HZ))
    lqr = LQR(CartPole(dataclasses.replace(p, friction="none", mu=0.0)))
    scale = amplitude / math.sqrt(len(TONES_HZ) / 2)
    s = np.zeros(4)
    rows = []
    for k in range(int(round(t_final / dt)) + 1):
        t = k * dt
        u = scale * float(np.sum(np.sin(2 * np.pi * TONES_HZ * t + phases))) + lqr(t, s)
        u = min(max(u, -p.force_limit), p.force_limit)
        y = ENCODERS.measure(t, s, rng)
        rows.append((t, y[0], y[2], u))
        s = _rk4(p, s, u, dt)
    return tuple(np.array(c) for c in zip(*rows))


def _start(p, off=0.05):
    """The owner's first guess: every physical parameter ``off`` away from the rig's, the
    dry friction at its neutral values."""
    return dataclasses.replace(p, M=p.M * (1 - off), m=p.m * (1 - off), l=p.l * (1 + off),
                               b=p.b * (1 - off), mu=p.mu * (1 + off), stiction_ratio=1.0,
                               mu_asymmetry=0.0, friction="none")


def _compare(p, **kw):
    from analysis import IdentificationSettings
    from analysis.identification.fit import IdentifiabilityWarning, ModelFitWarning
    from analysis.identification.friction import compare_friction

    t, x, th, u = experiment(p)
    with warnings.catch_warnings():
        # a stick-slip fit that stays above the noise says so; the tests assert the scores
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        warnings.simplefilter("ignore", ModelFitWarning)
        c = compare_friction(t, x, th, u, known=_start(p),
                             settings=IdentificationSettings(segment=0.25), **kw)
    print("\n" + "\n".join(f"{k}: score {c.scores[k]:.3g}, "
                           f"BIC {c.bic[k] - c.bic[c.best]:+.1f}, {dict(c.fits[k].estimates)}"
                           for k in c.fits))
    return c, len(t)


@pytest.mark.slow
def test_a_viscous_log_is_not_called_stribeck():
    """No dry friction on the rig: Stribeck (three more parameters, containing it at mu = 0)
    fits no better than viscous friction alone, and the information criterion's penalty
    names the viscous model, its parameters within three standard errors (the fit reaches
    the encoders' noise)."""
    c, n = _compare(RIG, models=("none", "stribeck"))
    assert c.best == "none" and c.explained
    assert c.scores["none"] < 1.1
    assert c.bic["stribeck"] - c.bic["none"] > 2 * math.log(2 * n)   # at least 2 of the 3
    f = c.fits["none"]
    for name in ("M", "m", "b"):
        true = getattr(RIG, name)
        assert abs(f.estimates[name] - true) < 3 * f.stderr[name] + 1e-3 * true


@pytest.mark.slow
def test_a_breakaway_log_is_named_stiction():
    """A cart that needs 1.8 times its Coulomb force to start: the breakaway model is named
    over Coulomb by a wide margin. The stick-slip fits stop some 2-3 times above the
    encoders' noise (analysis.identification.fit, 'Stick-slip friction'), so the
    tolerances are an engineer's, not the noise's: mu within 5 %, the ratio within 12 %."""
    rig = dataclasses.replace(RIG, friction="stiction", stiction_ratio=1.8)
    c, n = _compare(rig, models=("coulomb", "stiction"))
    assert c.best == "stiction"
    assert c.bic["coulomb"] - c.bic["stiction"] > 1000 * math.log(2 * n)
    assert c.scores["stiction"] < 0.2 * c.scores["coulomb"]
    est = c.fits["stiction"].estimates
    assert est["mu"] == pytest.approx(rig.mu, rel=0.05)
    assert est["stiction_ratio"] == pytest.approx(rig.stiction_ratio, rel=0.12)
    assert est["M"] == pytest.approx(rig.M, rel=0.02)


@pytest.mark.slow
def test_an_asymmetric_log_is_named_asymmetric():
    """Coulomb levels 30 % apart by direction: the asymmetric variant is named, the skew
    within 0.05 and the mean level within 5 %."""
    rig = dataclasses.replace(RIG, friction="coulomb", mu_asymmetry=0.3)
    c, n = _compare(rig, models=("coulomb", "coulomb asymmetric"))
    assert c.best == "coulomb asymmetric"
    assert c.scores["coulomb asymmetric"] < 0.1 * c.scores["coulomb"]
    est = c.fits["coulomb asymmetric"].estimates
    assert est["mu_asymmetry"] == pytest.approx(0.3, abs=0.05)
    assert est["mu"] == pytest.approx(rig.mu, rel=0.05)


@pytest.mark.slow
def test_a_stribeck_log_is_named_stribeck():
    """Sliding friction decaying from twice the Coulomb level with a Stribeck velocity of
    2 cm/s: Stribeck is named over the breakaway model. Its parameters are not asserted:
    from this log the fit leaves residuals some 10 times the noise and the Stribeck
    velocity near 0 (a limitation of the stick-slip fit, reported, not hidden here)."""
    rig = dataclasses.replace(RIG, friction="stribeck", stiction_ratio=2.0,
                              stribeck_velocity=0.02)
    c, n = _compare(rig, models=("stiction", "stribeck"))
    assert c.best == "stribeck"
    assert c.bic["stiction"] - c.bic["stribeck"] > 100 * math.log(2 * n)


def test_compare_friction_refuses_bad_options_before_any_fit():
    from analysis.identification.friction import compare_friction

    t, x, th, u = (np.arange(50) * 1e-2, np.zeros(50), np.zeros(50), np.zeros(50))
    with pytest.raises(TypeError, match="models must be a sequence"):
        compare_friction(t, x, th, u, models="coulomb")
    with pytest.raises(ValueError, match="models must name each of none, paper, coulomb, "
                                         "stiction, stribeck, coulomb asymmetric, "
                                         "stiction asymmetric, stribeck asymmetric"):
        compare_friction(t, x, th, u, models=("coulomb", "coulomb"))
    with pytest.raises(ValueError, match="models must name each of"):
        compare_friction(t, x, th, u, models=("paper asymmetric",))


def test_a_fit_of_a_parameter_the_model_does_not_read_is_refused():
    from analysis import IdentificationSettings, identify

    t, x, th, u = experiment(RIG, t_final=0.3)
    with pytest.raises(ValueError, match="fit: stribeck_velocity is read only by the friction "
                                         "models 'stribeck', not by 'stiction'"):
        identify(t, x, th, u, known=RIG,
                 settings=IdentificationSettings(friction="stiction",
                                                 fit=("M", "stribeck_velocity")))
    with pytest.raises(ValueError, match="fit: mu_asymmetry is read only by"):
        identify(t, x, th, u, known=RIG,
                 settings=IdentificationSettings(friction="paper", fit=("M", "mu_asymmetry")))
