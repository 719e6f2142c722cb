"""Internal stability: every pole of the full linearised loop, the cart's included.

The references are closed loops built here from the plant's linear model
(``tests.reference.linear_model``) and the controller's gains, and their eigenvalues from
``numpy.linalg.eig``; nothing is read back from the loop the analysis builds.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analysis import margins, simulate
from analysis.linear.loops import SampledPID
from analysis.linear.stability import margins_table, short_verdict
from controllers import LQR, PID
from controllers.pid import PAPER_GAIN_SETS
from plant import CTMS, PAPER, CartPole

from .reference import linear_model


def full_pid_loop(p, gains, n_filter):
    """The closed loop of the full plant (x, x_dot, theta, theta_dot) and a filtered PID on
    theta, ``u = kp e + ki z + kd N (e - w)``, ``z' = e``, ``w' = N (e - w)``, ``e = theta``."""
    A, B = linear_model(p)
    kp, ki, kd = gains
    c = np.array([0.0, 0.0, 1.0, 0.0])
    # states: s (4), z, w
    top = np.hstack([A + B @ ((kp + kd * n_filter) * c)[None, :], B * ki, -B * kd * n_filter])
    z_row = np.hstack([c, [0.0, 0.0]])
    w_row = np.hstack([n_filter * c, [0.0, -n_filter]])
    return np.vstack([top, z_row, w_row])


@pytest.mark.parametrize("name", ["PD", "PID", "RMSE", "MAE"])
def test_pd_and_pid_on_theta_are_not_internally_stable_and_name_the_cart_poles(name):
    plant = CartPole(PAPER)
    gains = PAPER_GAIN_SETS[name]
    n_f = 100.0
    mr = margins(plant, PID(*gains, derivative_filter=n_f))
    assert mr.loop_stable and not mr.stable
    assert mr.verdict.startswith("rod loop stable; cart modes 0, 0 uncontrolled: not "
                                 "internally stable")
    assert short_verdict(mr) == "not internally stable: cart s = 0, 0"
    a = full_pid_loop(PAPER, gains, n_f)
    if gains[1] == 0.0:                     # no integrator: drop its state
        keep = [0, 1, 2, 3, 5]
        a = a[np.ix_(keep, keep)]
    ref = np.linalg.eig(a).eigenvalues
    np.testing.assert_allclose(np.sort_complex(mr.internal_poles), np.sort_complex(ref),
                               rtol=1e-6, atol=1e-6)
    # the cart's pair at 0 is a Jordan block: eigenvalue 0 twice, one eigenvector
    assert np.sum(np.abs(ref) < 1e-6) == 2
    assert np.linalg.matrix_rank(a, tol=1e-9) == a.shape[0] - 1
    # the simulated cart drifts without bound (the linear loop, no friction)
    lin = CartPole(dataclasses.replace(PAPER, friction="none", mu=0.0))
    tr = simulate(lin, PID(*gains, derivative_filter=n_f), [0, 0, 0.1, 0], 60.0,
                  integrator="rk4", record_info=False)
    v = tr.s[:, 1]
    assert abs(v[-1]) > 1e-3 and abs(v[-1] - v[-5000]) < 1e-3 * abs(v[-1])  # constant drift


@pytest.mark.parametrize("preset", [PAPER, CTMS], ids=["paper", "ctms"])
def test_lqr_is_internally_stable_with_the_poles_of_a_minus_bk(preset):
    plant = CartPole(preset)
    lqr = LQR(plant)
    A, B = linear_model(preset)
    ref = np.linalg.eig(A - B @ np.array(lqr.K).reshape(1, 4)).eigenvalues
    mr = margins(plant, lqr)
    assert mr.stable and mr.loop_stable and mr.uncontrolled_modes.size == 0
    np.testing.assert_allclose(np.sort_complex(mr.internal_poles), np.sort_complex(ref),
                               rtol=1e-9)
    assert np.all(ref.real < 0)
    assert mr.verdict.startswith("stable (internally: all 4 closed-loop poles")
    assert short_verdict(mr) == "stable"


def test_a_pid_on_theta_with_viscous_friction_leaves_one_cart_mode_out():
    """CTMS (b > 0): the cart's velocity is damped and enters theta/u; only its position
    stays outside the loop (one mode at s = 0)."""
    mr = margins(CartPole(CTMS), PID(-100.0, -1.0, -20.0))
    assert mr.uncontrolled_modes.size == 1 and not mr.stable
    assert "cart modes 0 uncontrolled" in mr.verdict


def test_the_table_prints_the_internal_verdict():
    plant = CartPole(PAPER)
    table = margins_table([margins(plant, PID(*PAPER_GAIN_SETS["PID"])),
                           margins(plant, LQR(plant))])
    lines = table.splitlines()
    assert lines[2].rstrip().endswith("not internally stable: cart s = 0, 0")
    assert lines[3].rstrip().endswith("stable")


def test_the_p_loop_marginal_in_continuous_time_grows_as_its_sampled_analysis_predicts():
    """The P loop is an undamped oscillator in continuous time (poles +-j sqrt(20.4)); the
    law it runs holds each output for a step, a lag of w dt / 2 that makes it unstable. The
    sampled analysis (``SampledPID``) predicts a growth rate ``ln|z| / dt``; an accurate
    integrator (RK4) on the linear plant (no dry friction) measures it from the envelope over
    15 s to 5 %. The paper's integrator adds lag of its own and grows faster, as the report
    says; at a controller sampled every step the semi-implicit one adds lead that cancels
    the hold's lag (no growth)."""
    plant = CartPole(PAPER)
    mc = margins(plant, PID(*PAPER_GAIN_SETS["P"]))
    assert not mc.loop_stable and mc.closed_loop_rhp_poles == 0
    assert short_verdict(mc) == "marginal: 2 poles on the axis"
    lin = CartPole(dataclasses.replace(PAPER, friction="none", mu=0.0))
    for dt in (1e-3, 1e-2):
        ms = margins(plant, SampledPID(PID(*PAPER_GAIN_SETS["P"], dt=dt)))
        assert not ms.loop_stable and ms.closed_loop_rhp_poles == 2
        predicted = math.log(np.max(np.abs(ms.closed_loop_poles))) / dt
        assert predicted == pytest.approx(20.4 * dt / 2, rel=0.05)        # w0^2 dt / 2
        rates = {}
        for integ in ("rk4", "paper", "semi-implicit"):
            tr = simulate(lin, PID(*PAPER_GAIN_SETS["P"], dt=dt), [0, 0, 0.01, 0], 15.0,
                          integrator=integ, record_info=False)
            th, t = np.abs(tr.s[:, 2]), tr.t
            early, late = t < 2.0, t > 13.0
            rates[integ] = (math.log(th[late].max() / th[early].max())
                            / (t[late].mean() - t[early].mean()))
        assert rates["rk4"] == pytest.approx(predicted, rel=0.05)
        assert rates["paper"] > rates["rk4"]
        if dt == 1e-3:          # a controller at every step: the scheme's lead cancels the lag
            assert abs(rates["semi-implicit"]) < 0.2 * predicted
