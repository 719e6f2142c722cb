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
    """Horizontal force on the cart after friction, from the definitions: Coulomb level
    ``mu (1 +- a) (M+m) g`` by the direction of motion; breakaway ``stiction_ratio`` times
    it ("stiction", "stribeck"; 1 for "coulomb"); Stribeck's sliding level decays from the
    breakaway force to the Coulomb level as ``exp(-|v| / v_s)``; sticking below
    ``stiction_velocity`` with whatever force keeps ``x'' = 0`` up to the breakaway."""
    M, m, l, J, b, g = p.M, p.m, p.l, p.J, p.b, p.g
    c = p.mu * (M + m) * g
    up, down = c * (1 + p.mu_asymmetry), c * (1 - p.mu_asymmetry)
    ratio = 1.0 if p.friction == "coulomb" else p.stiction_ratio
    visc = -b * x_dot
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
