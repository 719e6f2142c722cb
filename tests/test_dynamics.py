"""plant.dynamics: the pieces its other tests (test_plant, test_step, test_integrators,
test_friction_models) leave open, found by mutation testing (docs/testing.md).

The mutation run reaches the plain functions of plant/dynamics.py with numba's JIT switched
off (``NUMBA_DISABLE_JIT=1``: the kernels are then these very functions), so every test here
holds in both modes.

Expected values come from the reference physics of ``conftest.py``, hand calculations written
out here, or the defining identities (an RK4 step written out).

``_compile`` runs at import, before mutmut switches a mutant on, so its mutants were run by
hand (``MUTANT_UNDER_TEST`` set before the import; docs/testing.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from plant import dynamics

# Equivalent mutants of plant/dynamics.py (no input tells them from the code):
# - casadi_dynamics, casadi_step: the SX symbols' names ("s" made "S" or "XXsXX", "u" made
#   "U" or "XXuXX"): they name nothing outside a printed expression; the functions' inputs
#   and outputs are named by the lists given to ``ca.Function`` (tested above).
# - the same: ``ca.SX.sym("u", 1)`` made ``ca.SX.sym("u")``: both are one 1x1 symbol.
# - the same: ``warnings.simplefilter("ignore", FutureWarning)`` made ``simplefilter("ignore")``:
#   the trace emits no other warning to silence.
# - casadi_step: the stored pair ``(0.0, 0.0)`` of the 4-entry schemes made ``(1.0, 0.0)`` or
#   ``(0.0, 1.0)``: only the paper scheme reads it (``test_the_textbook_schemes_record_...``).
# - step: any change to the first argument of a ``derivative`` call (``x``, ``x + h2 * k1[0]``
#   and the other stages made ``None``, ``x - h2 * k1[0]``, ``x + h2 / k1[0]``,
#   ``x + h2 * k1[1]``, the same in the k3 and k4 stages): the derivative does not read the cart position (``x`` does not enter
#   the dynamics), and the position's own update uses ``k[0]``, the speed, not the argument.
# - accelerations: ``use31 = abs(cos) > 1e-3`` made ``>= 1e-3``: eq. (31) and the rod's own
#   equation give the same quantity; they differ at most by rounding at exactly 1e-3.
# - accelerations: ``Bs = B + (1 - use31) (1 - B)`` made ``B - (1 - use31) (1 - B)``,
#   ``... (1 + B)`` or ``... (2 - B)``: where ``use31`` is true all are ``B``; elsewhere ``Bs``
#   is only multiplied by 0, which could give 0 * inf only if it were 0: at ``B = +-0.5`` with
#   ``|cos| < 1e-3``, i.e. ``m l > 500 kg m`` (never for ``2 - B``). (``... / (1 - B)`` is not
#   equivalent: 0 / 0 where ``B`` is exactly 1, ``test_the_rods_equation_is_finite_...``.)
# - _compile: the twin's ``fn.__defaults__`` / ``fn.__closure__`` made ``None`` or dropped:
#   ``derivative`` and ``step`` have neither (both are ``None``).
from plant.dynamics import (accel_kernel, accelerations, deriv_kernel, derivative, step,
                            step_kernel)


def _plain(kernel):
    """The Python function a kernel runs (itself when numba's JIT is off)."""
    return getattr(kernel, "py_func", kernel)


@pytest.mark.parametrize("kernel, fn, calls, args", [
    (deriv_kernel, derivative, {"accelerations": accel_kernel},
     (0.1, 0.2, 0.3, 0.4, 60.0)),
    (step_kernel, step, {"accelerations": accel_kernel, "derivative": deriv_kernel},
     (0.1, 0.2, 0.3, 0.4, 1.5, -2.0, 60.0)),
])
def test_a_compiled_twin_runs_the_same_source_calling_the_kernels(kernel, fn, calls, args):
    """``_compile``: the twin shares the plain function's code object (one source, numba's
    cache keyed on this file), its globals name the compiled kernels, it is named
    ``<name>_kernel`` with the plain function's docstring, and it computes what the plain
    function does."""
    from plant import PAPER

    twin = _plain(kernel)
    assert twin.__code__ is fn.__code__
    assert twin.__name__ == fn.__name__ + "_kernel"
    assert twin.__qualname__ == fn.__qualname__ + "_kernel"
    assert twin.__doc__ == fn.__doc__ and twin.__doc__.strip()
    for name, compiled in calls.items():
        assert twin.__globals__[name] is compiled
    assert twin.__defaults__ == fn.__defaults__ and twin.__closure__ == fn.__closure__
    tail = (PAPER.kernel_args(), PAPER.friction_code) + ((3, 1e-3) if fn is step else ())
    assert kernel(*args, *tail) == fn(*args, *tail)


def test_the_compiled_twins_are_cached_on_disk_and_release_the_gil():
    """(Compiled mode only: with numba's JIT off a kernel is its plain function.)"""
    for kernel in (deriv_kernel, step_kernel):
        if hasattr(kernel, "targetoptions"):
            assert kernel.targetoptions["nogil"] is True
            assert kernel._cache.__class__.__name__ == "FunctionCache"


def _rk4_by_hand(ref, params, s, u, dt):
    """One classical RK4 step of the reference physics, the force held."""
    s = np.asarray(s, dtype=float)
    k1 = ref.deriv(params, s, u)
    k2 = ref.deriv(params, s + dt / 2 * k1, u)
    k3 = ref.deriv(params, s + dt / 2 * k2, u)
    k4 = ref.deriv(params, s + dt * k3, u)
    return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_casadi_steps_defaults_are_one_rk4_step_of_a_millisecond(ref):
    """``casadi_step(params)`` is RK4 with dt = 1e-3 on the 4-entry state, named
    ``cartpole_step`` with inputs ``s, u`` and output ``s_next``."""
    from plant import CTMS, casadi_step

    f = casadi_step(CTMS)
    assert f.name() == "cartpole_step"
    assert f.name_in() == ["s", "u"] and f.name_out() == ["s_next"]
    assert f.size_in(0) == (4, 1)
    s, u = [0.1, -0.4, 0.3, 0.7], 2.5
    got = np.array(f(s, u)).ravel()
    np.testing.assert_allclose(got, _rk4_by_hand(ref, CTMS, s, u, 1e-3), rtol=1e-13,
                               atol=1e-15)
    assert casadi_step(CTMS, name="other").name() == "other"


def test_casadi_dynamics_is_the_reference_derivative(ref):
    from plant import CTMS, PAPER
    from plant.dynamics import casadi_dynamics

    f = casadi_dynamics(CTMS)
    assert f.name() == "cartpole" and f.name_in() == ["s", "u"] and f.name_out() == ["ds"]
    assert casadi_dynamics(CTMS, "mine").name() == "mine"
    for params, u in ((CTMS, 2.5), (PAPER, 80.0)):
        s = [0.1, -0.4, 0.3, 0.7]
        np.testing.assert_allclose(np.array(casadi_dynamics(params)(s, u)).ravel(),
                                   ref.deriv(params, s, u), rtol=1e-13, atol=1e-13)


def test_casadi_steps_refusals_in_their_words():
    from plant import PAPER, casadi_step

    with pytest.raises(ValueError) as info:
        casadi_step(PAPER, "midpoint")
    assert str(info.value) == ("integrator must be one of 'paper', 'euler', "
                               "'semi-implicit', 'rk4'; got 'midpoint'")
    with pytest.raises(ValueError) as info:
        casadi_step(PAPER, 4)
    assert str(info.value).endswith("; got 4")
    with pytest.raises(ValueError) as info:
        casadi_step(PAPER, "rk4", 0.0)
    assert str(info.value) == "dt must be > 0.0, got 0.0"


def test_the_papers_scheme_traced_moves_with_the_stored_accelerations(ref):
    """The paper's step on six entries: positions and speeds moved with the stored pair
    (eqs. 2-3), then the new pair is the reference accelerations at the *old* state."""
    from plant import PAPER, casadi_step

    dt = 1e-3
    f = casadi_step(PAPER, "paper", dt)
    assert f.size_in(0) == (6, 1) and f.size_out(0) == (6, 1)
    s = [0.2, 0.5, 0.3, -0.6, 1.5, -2.0]
    got = np.array(f(s, 120.0)).ravel()
    xdd, thdd = ref.accel(PAPER, s[1], s[2], s[3], 120.0)
    want = [0.2 + 0.5 * dt + 0.5 * 1.5 * dt * dt, 0.5 + 1.5 * dt,
            0.3 - 0.6 * dt + 0.5 * -2.0 * dt * dt, -0.6 - 2.0 * dt, xdd, thdd]
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("kernel", [derivative, deriv_kernel])
def test_the_derivative_and_the_papers_step_hand_every_parameter_to_the_physics(kernel, ref):
    """A moving cart under the asymmetric Stribeck model reads all eleven parameters: the
    friction by hand (level ``c (1 + asym)`` in +x, decayed from ``r_s`` times it with
    ``v_s``, plus ``b v``), then the reference equations of motion with that net force."""
    from dataclasses import replace

    from plant import CTMS

    p = replace(CTMS, friction="stribeck", mu=0.2, b=0.3, stiction_ratio=1.6,
                stribeck_velocity=0.05, mu_asymmetry=0.25)
    x, v, th, w, u = 0.4, 0.08, 0.3, -0.7, 3.0
    c = p.mu * (p.M + p.m) * p.g * (1 + p.mu_asymmetry)
    level = c * (1 + (p.stiction_ratio - 1) * math.exp(-v / p.stribeck_velocity))
    none = replace(p, friction="none", mu=0.0, b=0.0)
    xdd, thdd = ref.accel(none, v, th, w, u - p.b * v - level)
    got = kernel(x, v, th, w, u, p.kernel_args(), p.friction_code)
    np.testing.assert_allclose(got, (v, xdd, w, thdd), rtol=1e-12, atol=1e-14)
    # the paper's scheme stores the same accelerations of the old state
    stepper = step if kernel is derivative else step_kernel
    out = stepper(x, v, th, w, 0.0, 0.0, u, p.kernel_args(), p.friction_code, 0, 1e-3)
    np.testing.assert_allclose(out[4:], (xdd, thdd), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("kernel", [step, step_kernel])
@pytest.mark.parametrize("code", [1, 2, 3])
def test_the_textbook_schemes_record_the_accelerations_at_the_old_state(kernel, code, ref):
    """Euler, semi-implicit Euler and RK4 ignore the stored pair and return, besides the new
    state, the reference accelerations at the state they started from."""
    from plant import CTMS

    s, u = (0.1, 0.5, 0.3, -0.4), 2.0
    for stored in ((0.0, 0.0), (7.0, -9.0)):
        out = kernel(*s, *stored, u, CTMS.kernel_args(), CTMS.friction_code, code, 1e-2)
        np.testing.assert_allclose(out[4:], ref.accel(CTMS, s[1], s[2], s[3], u),
                                   rtol=1e-13, atol=1e-15)
    again = kernel(*s, 0.0, 0.0, u, CTMS.kernel_args(), CTMS.friction_code, code, 1e-2)
    assert out[:4] == again[:4]


@pytest.mark.parametrize("kernel", [accelerations, accel_kernel])
@pytest.mark.parametrize("model", ["coulomb", "stiction", "stribeck"])
def test_a_cart_exactly_at_the_stiction_velocity_is_sticking(kernel, model, ref):
    """The band is closed: ``|x_dot| <= v_stick`` sticks. At exactly ``x_dot = v_stick``
    a push below the dry-friction force leaves the cart unaccelerated (the reference
    physics' verbal rule, ``conftest.net_force``), where sliding would decelerate it."""
    from dataclasses import replace

    from plant import PAPER

    p = replace(PAPER, friction=model)
    v = p.stiction_velocity
    for sign in (1.0, -1.0):
        args = (sign * v, 0.0, 0.0, 0.3 * p.coulomb_force * sign)
        xdd, thdd = kernel(*args, *p.kernel_args(), p.friction_code)
        assert xdd == 0.0 and thdd == 0.0
        if model == "coulomb":
            assert (xdd, thdd) == pytest.approx(ref.accel(p, *args), abs=1e-12)


@pytest.mark.parametrize("kernel", [accelerations, accel_kernel])
def test_the_rods_equation_is_finite_where_b_is_exactly_one(kernel, ref):
    """``B = -m l cos(theta)`` is exactly 1 for m l = 1.6 at theta = 2.2459278597319283 (found
    by stepping through the floats near ``acos(-1/1.6)``): eq. (31) still gives the reference
    accelerations there (the selection between eq. (31) and the rod's equation never divides
    by ``1 - B``)."""
    from dataclasses import replace

    from plant import CTMS

    p = replace(CTMS, m=1.6, l=1.0)
    th = 2.2459278597319283
    assert -(p.m * p.l) * np.cos(th) == 1.0
    got = kernel(0.2, th, 0.5, 3.0, *p.kernel_args(), p.friction_code)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, ref.accel(p, 0.2, th, 0.5, 3.0), rtol=1e-12, atol=1e-12)
