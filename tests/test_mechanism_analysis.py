"""Analysis and tools on any plant: the margins of a state feedback on a mechanism, Monte Carlo
and regions of attraction over its parameters and states, identification of its parameters
from a log, the Gymnasium env and the animation on its geometry.

The references are computed independently of the code under test: python-control's
``stability_margins`` on ``L = K (sI - A)^-1 B`` built here from the linearisation, the
Kalman inequality of a continuous LQR (``|1 + L(jw)| >= 1``), a Pade-approximated delay in
the closed loop, and logs simulated here with known parameters."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import LQR
from plant import linearize
from plant.mechanisms import double_cart_pole, furuta

DOUBLE_Q = np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0])
FURUTA_Q = np.diag([1.0, 0.01, 10.0, 0.01])


@pytest.fixture(scope="module")
def double():
    return double_cart_pole()


@pytest.fixture(scope="module")
def rotary():
    return furuta()


def _lqr_cases(double, rotary):
    return [(double, LQR(double, Q=DOUBLE_Q, R=0.1)), (rotary, LQR(rotary, Q=FURUTA_Q, R=400.0))]


# --------------------------------------------------------------------------- margins
def test_lqr_margins_on_mechanisms_match_python_control(double, rotary):
    """GM, PM and their frequencies equal python-control's on L = K (sI - A)^-1 B built
    directly; the closed-loop poles are eig(A - B K); the open-loop unstable poles are
    encircled once each counter-clockwise (N = -P, Z = 0)."""
    import control as ct

    from analysis.linear import margins

    for mech, lqr in _lqr_cases(double, rotary):
        sys = linearize(mech)
        a, b, k = np.array(sys.A), np.array(sys.B), np.array(lqr.K)
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.ss(a, b, k, 0.0), returnall=True)
        mr = margins(mech, lqr)
        assert mr.stable and mr.consistent, mr.verdict
        # an open-loop unstable loop: the gain may fall to the lower margin, rise forever
        assert mr.gain_margins[1] == math.inf
        lower = [g for g in gm if g < 1.0]
        assert len(lower) == 1
        assert mr.gain_margins[0] == pytest.approx(lower[0], rel=1e-6)
        assert mr.gain_margin_frequencies[0] == pytest.approx(wpc[list(gm).index(lower[0])],
                                                              rel=1e-6)
        i = int(np.argmin(np.abs(pm)))
        assert mr.phase_margin == pytest.approx(pm[i], rel=1e-6)
        assert mr.gain_crossover_frequency == pytest.approx(wgc[i], rel=1e-6)
        np.testing.assert_allclose(np.sort_complex(mr.closed_loop_poles),
                                   np.sort_complex(np.linalg.eigvals(a - b @ k)), rtol=1e-8)
        p_ol = int(np.sum(np.linalg.eigvals(a).real > 1e-9))
        assert p_ol >= 1 and mr.open_loop_rhp_poles == p_ol
        assert mr.nyquist_encirclements == -p_ol and mr.closed_loop_rhp_poles == 0


def test_lqr_margins_on_mechanisms_obey_the_kalman_inequality(double, rotary):
    """A continuous LQR has |1 + L(jw)| >= 1: Ms <= 1, the lower gain margin <= 1/2 and the
    phase margin >= 60 degrees, whatever the mechanism."""
    from analysis.linear import margins

    for mech, lqr in _lqr_cases(double, rotary):
        mr = margins(mech, lqr)
        assert mr.ms <= 1.0 + 1e-9
        assert mr.gain_margins[0] <= 0.5
        assert mr.phase_margin >= 60.0 - 1e-9


def test_delay_margin_of_a_mechanism_loop_is_where_a_delay_destabilises(double):
    """A delay 5 % below the delay margin keeps the closed loop stable, 5 % above it does
    not (the delay as a 10th-order Pade approximant in the loop L = K (sI - A)^-1 B)."""
    import control as ct

    from analysis.linear import margins

    lqr = LQR(double, Q=DOUBLE_Q, R=0.1)
    mr = margins(double, lqr)
    sys = linearize(double)
    loop = ct.ss(sys.A, sys.B, lqr.K, 0.0)
    for factor, stable in ((0.95, True), (1.05, False)):
        num, den = ct.pade(factor * mr.delay_margin, 10)
        closed = ct.feedback(ct.series(ct.tf(num, den), loop), 1)
        assert bool(np.all(closed.poles().real < 0)) is stable, factor


def test_closed_loop_system_of_a_mechanism_is_a_minus_b_k(rotary):
    from analysis.linear.loops import closed_loop_system, loop_transfer_function

    lqr = LQR(rotary, Q=FURUTA_Q, R=400.0)
    cl = closed_loop_system(rotary, lqr)
    sys = linearize(rotary)
    np.testing.assert_allclose(cl.A, sys.A - sys.B @ lqr.K, rtol=1e-12)
    assert cl.state_labels == list(rotary.state_names)
    assert cl.output_labels == list(rotary.state_names) + ["u"]
    L = loop_transfer_function(rotary, lqr)
    w = 3.7
    direct = (lqr.K @ np.linalg.solve(1j * w * np.eye(4) - sys.A, sys.B))[0, 0]
    assert complex(L(1j * w)) == pytest.approx(direct, rel=1e-9)


def test_margins_refuse_a_controller_designed_on_another_plant(double, rotary):
    from analysis.linear import margins

    with pytest.raises(ValueError, match="loop is for a plant of 4 states"):
        margins(double, LQR(rotary, Q=FURUTA_Q, R=400.0))
    with pytest.raises(TypeError, match="plant must be a CartPole or a Mechanism"):
        margins("furuta", LQR(rotary, Q=FURUTA_Q, R=400.0))
