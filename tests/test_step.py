"""The integrator step is written once: the numba kernel and the CasADi trace agree.

:func:`plant.dynamics.step` is compiled by numba (:data:`plant.dynamics.step_kernel`, which
the rollouts run) and traced on ``casadi.SX`` (:func:`plant.casadi_step`, which the MPC
predicts with). Both must give the same next state.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from plant import INTEGRATORS, CartPole, casadi_step
from plant.dynamics import step_kernel
from plant.params import PAPER
from tests.test_plant import ALL_VARIANTS, PRESETS, SEEDS, random_inputs, variant


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name, friction", ALL_VARIANTS)
def test_compiled_step_matches_casadi_step(name, friction, integrator):
    """Same ~200-operation expression evaluated twice in double precision.

    Tolerance: the step is ``s + dt * (weighted accelerations)``; the accelerations agree to a
    few ulps (``test_plant.test_kernel_matches_casadi``) and CasADi may reorder sums, so the
    states agree to ~1e-15 relative; 1e-12 relative + 1e-12 absolute keeps a 1000x margin.
    """
    params = variant(PRESETS[name], friction)
    s, u = random_inputs(params, 400, seed=SEEDS[name, friction])
    rng = np.random.default_rng(3)
    acc = rng.uniform(-20, 20, (s.shape[0], 2))       # stored accelerations (paper scheme)
    dt = 1e-3 if integrator != "rk4" else 0.01
    f = casadi_step(params, integrator, dt)
    n = 6 if integrator == "paper" else 4
    assert f.size_in(0) == (n, 1) and f.size_out(0) == (n, 1)
    s_in = np.hstack([s, acc])[:, :n]
    sym = np.array(f.map(s.shape[0])(s_in.T, u[None, :])).T
    args = params.kernel_args()
    code = INTEGRATORS.index(integrator)
    kern = np.array([step_kernel(*si[:4], ai[0], ai[1], ui, args, params.friction_code, code,
                                 dt) for si, ai, ui in zip(s, acc, u)])
    np.testing.assert_allclose(sym, kern[:, :n], rtol=1e-12, atol=1e-12)


def test_model_method_is_cached_and_validates():
    plant = CartPole(PAPER)
    f = plant.casadi_step("rk4", 0.01)
    assert isinstance(f, ca.Function) and plant.casadi_step("rk4", 0.01) is f
    assert plant.casadi_step("euler", 0.01) is not f
    with pytest.raises(ValueError, match="integrator"):
        casadi_step(PAPER, "midpoint", 0.01)
    with pytest.raises(ValueError, match="dt"):
        casadi_step(PAPER, "rk4", 0.0)


def test_casadi_step_is_differentiable_on_the_frictionless_model():
    """The smooth model gives finite exact Jacobians (what the MPC's SQP uses)."""
    from plant.linearization import frictionless

    f = frictionless(CartPole(PAPER)).casadi_step("rk4", 0.05)
    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u")
    jac = ca.Function("j", [s, u], [ca.jacobian(f(s, u), ca.vertcat(s, u))])
    j = np.array(jac([0.1, 0.2, 0.3, 0.4], 5.0))
    assert j.shape == (4, 5) and np.all(np.isfinite(j))
