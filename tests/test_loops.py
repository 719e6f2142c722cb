"""The linear loops of analysis.linear.loops against the plant's matrices and the controllers'
laws written out here: ``L = -C P`` for a PID, ``L = K (sI - A)^-1 B`` for a state feedback,
the sampled PID's ``C(z)`` from its difference equation, and the closed loop's names and
matrices. The plant's ``A`` and ``B`` come from ``tests/reference.py``."""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.linear.loops import (SampledPID, closed_loop_system, loop_transfer_function,
                                   pid_transfer_function)
from controllers import LQG, LQR, PID
from plant import CTMS, PAPER, CartPole

from .reference import linear_model, zoh

PLANT = CartPole(PAPER)
POINTS_S = (0.3 + 2.0j, -1.5 + 0.7j, 5.0j, 11.0 - 3.0j)
POINTS_Z = (0.5 + 0.5j, -0.3 + 0.8j, 1.2 - 0.1j, 0.9j)


def plant_response(A, B, s, row):
    """``e_row (sI - A)^-1 B`` at the complex point ``s``."""
    return complex(np.linalg.solve(s * np.eye(4) - A, B)[row, 0])




def pid_c(kp, ki, kd, s, n_filter=None):
    deriv = kd * s if n_filter is None else kd * n_filter * s / (s + n_filter)
    return kp + ki / s + deriv


def test_the_pids_transfer_function_is_kp_plus_ki_over_s_plus_kd_s():
    c = pid_transfer_function(PID(-200.0, -20.0, -100.0))
    assert (c.input_labels, c.output_labels, c.name) == (["e"], ["u"], "pid")
    for s in POINTS_S:
        assert complex(c(s)) == pytest.approx(pid_c(-200.0, -20.0, -100.0, s), rel=1e-12)
    filt = pid_transfer_function(PID(-200.0, -20.0, -100.0), derivative_filter=50.0)
    for s in POINTS_S:
        assert complex(filt(s)) == pytest.approx(pid_c(-200.0, -20.0, -100.0, s, 50.0),
                                                 rel=1e-12)
    with pytest.raises(TypeError, match=r"^pid must offer an output-feedback linear loop "
                                        r"\(linear_loop\(\), e\.g\. a controllers\.PID\), got "
                                        r"LQR$"):
        pid_transfer_function(LQR(PLANT))


@pytest.mark.parametrize("params", [PAPER, CTMS], ids=["paper", "ctms"])
def test_a_pids_loop_is_minus_c_times_the_angle_over_the_force(params):
    """``L(s) = -C(s) P(s)``, ``P = theta / u = e_3 (sI - A)^-1 B``; the filter N asked for
    overrides the PID's own; continuous, with the names of a loop broken at the input."""
    A, B = linear_model(params)
    plant = CartPole(params)
    gains = (-300.0, -60.0, -90.0)
    for n_filter in (None, 40.0):
        L = loop_transfer_function(plant, PID(*gains, derivative_filter=10.0),
                                   derivative_filter=n_filter)
        assert L.isctime(strict=True)
        assert (L.input_labels, L.output_labels, L.name) == (["u_in"], ["u_out"], "L")
        for s in POINTS_S:
            expected = -pid_c(*gains, s, 10.0 if n_filter is None else n_filter) * \
                plant_response(A, B, s, 2)
            assert complex(L(s)) == pytest.approx(expected, rel=1e-9)


def test_a_state_feedbacks_loop_is_k_times_the_resolvent_times_b():
    """Continuous: ``L(s) = K (sI - A)^-1 B``; discrete at 10 ms: ``L(z) = K (zI - Ad)^-1 Bd``
    on the zero-order-hold model, with that sample time."""
    A, B = linear_model(PAPER)
    lqr = LQR(PLANT)
    L = loop_transfer_function(PLANT, lqr)
    assert L.isctime(strict=True)
    for s in POINTS_S:
        expected = complex((lqr.K @ np.linalg.solve(s * np.eye(4) - A, B))[0, 0])
        assert complex(L(s)) == pytest.approx(expected, rel=1e-8)
    Ad, Bd = zoh(A, B, 0.01)
    dlqr = LQR(PLANT, dt=0.01)
    Lz = loop_transfer_function(PLANT, dlqr)
    assert Lz.dt == 0.01 and (Lz.input_labels, Lz.output_labels) == (["u_in"], ["u_out"])
    for z in POINTS_Z:
        expected = complex((dlqr.K @ np.linalg.solve(z * np.eye(4) - Ad, Bd))[0, 0])
        assert complex(Lz(z)) == pytest.approx(expected, rel=1e-7)


def test_the_sampled_pid_is_its_difference_equation():
    """``C(z) = Kp + Ki dt z / (z - 1) + Kd (z - 1) / (dt z)``, filtered
    ``Kd N (z - 1) / ((1 + N dt) z - 1)`` (pid_law's backward Euler), at the PID's own dt, on
    its measured state, with the reference at the origin; its label says so."""
    kp, ki, kd, dt = -200.0, -20.0, -100.0, 0.01
    for n_filter, own in ((None, None), (50.0, None), (30.0, 30.0)):
        pid = PID(kp, ki, kd, dt=dt, derivative_filter=own)
        sampled = SampledPID(pid)
        assert sampled.pid is pid and sampled.dt == dt
        loop = sampled.linear_loop(None if own else n_filter)
        assert tuple(loop.measured_index) == (2,) and loop.dt == dt
        np.testing.assert_array_equal(loop.s_ref, np.zeros(4))
        c = loop.controller
        assert c.dt == dt
        for z in POINTS_Z:
            d = (z - 1.0) / (dt * z) if n_filter is None else \
                n_filter * (z - 1.0) / ((1.0 + n_filter * dt) * z - 1.0)
            expected = kp + ki * dt * z / (z - 1.0) + kd * d
            assert complex(c(z)) == pytest.approx(expected, rel=1e-9)
        filt = "" if n_filter is None else f", N={n_filter:g}"
        assert loop.label == f"PID(kp=-200, ki=-20, kd=-100{filt}, dt=0.01) on theta, sampled"
    # P alone, on the cart position: a constant; PI: no derivative part
    p_loop = SampledPID(PID(4.0, 0.0, 0.0, dt=0.02)).linear_loop(derivative_filter=5.0)
    assert p_loop.label == "PID(kp=4, ki=0, kd=0, dt=0.02) on theta, sampled"
    assert complex(p_loop.controller(0.3 + 0.2j)) == pytest.approx(4.0, rel=1e-12)
    pi_loop = SampledPID(PID(4.0, 3.0, 0.0, dt=0.02)).linear_loop()
    z = 0.3 + 0.2j
    assert complex(pi_loop.controller(z)) == pytest.approx(4.0 + 3.0 * 0.02 * z / (z - 1.0),
                                                           rel=1e-12)
    pd_loop = SampledPID(PID(4.0, 0.0, 2.0, dt=0.02)).linear_loop()
    assert complex(pd_loop.controller(z)) == pytest.approx(
        4.0 + 2.0 * (z - 1.0) / (0.02 * z), rel=1e-12)
    with pytest.raises(ValueError, match=r"^derivative_filter must be > 0"):
        SampledPID(PID(1.0, 0.0, 1.0)).linear_loop(derivative_filter=-1.0)
    with pytest.raises(TypeError, match=r"^pid must be a controllers\.PID, got LQR$"):
        SampledPID(LQR(PLANT))


def test_the_closed_loop_of_a_state_feedback_names_its_signals_and_outputs_the_force():
    """``x' = (A - B K) x + B d``; outputs the four states and ``u = -K x`` (the disturbance
    is not part of u: the D matrix is zero)."""
    A, B = linear_model(PAPER)
    lqr = LQR(PLANT)
    cl = closed_loop_system(PLANT, lqr)
    assert cl.name == "closed_loop"
    assert cl.state_labels == ["x", "x_dot", "theta", "theta_dot"]
    assert cl.input_labels == ["d"]
    assert cl.output_labels == ["x", "x_dot", "theta", "theta_dot", "u"]
    np.testing.assert_allclose(cl.A, A - B @ lqr.K, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cl.B, B, rtol=1e-12)
    np.testing.assert_allclose(cl.C, np.vstack([np.eye(4), -lqr.K]), rtol=1e-15)
    np.testing.assert_array_equal(cl.D, np.zeros((5, 1)))


def test_the_closed_loop_of_a_filtered_pid_gives_the_force_the_loop_predicts():
    """``u = C P (u + d)``, so ``u / d = C P / (1 - C P)`` and ``theta / d = P / (1 - C P)``
    with ``P = theta / u``; one controller state per pole of C (s and s + N)."""
    A, B = linear_model(PAPER)
    gains, n_filter = (-300.0, -60.0, -90.0), 20.0
    cl = closed_loop_system(PLANT, PID(*gains, derivative_filter=n_filter))
    assert cl.state_labels == ["x", "x_dot", "theta", "theta_dot", "c0", "c1"]
    assert cl.input_labels == ["d"] and cl.output_labels[-1] == "u"
    np.testing.assert_array_equal(cl.D, np.zeros((5, 1)))
    for s in POINTS_S:
        p = plant_response(A, B, s, 2)
        c = pid_c(*gains, s, n_filter)
        response = np.linalg.solve(s * np.eye(6) - cl.A, cl.B)
        y = cl.C @ response
        assert complex(y[4, 0]) == pytest.approx(c * p / (1.0 - c * p), rel=1e-8)
        assert complex(y[2, 0]) == pytest.approx(p / (1.0 - c * p), rel=1e-8)
    p_only = closed_loop_system(PLANT, PID(-300.0, 0.0, 0.0))
    assert p_only.state_labels == ["x", "x_dot", "theta", "theta_dot"]
    np.testing.assert_allclose(p_only.A, A + B @ (-300.0 * np.eye(4)[[2]]), rtol=1e-12)


def test_the_closed_loop_refuses_what_it_cannot_realise_by_its_words():
    with pytest.raises(ValueError, match=r"^derivative_filter: an unfiltered PID \(kd != 0\) is "
                                         r"improper and has no state-space realisation; give a "
                                         r"derivative_filter N > 0$"):
        closed_loop_system(PLANT, PID(-300.0, -60.0, -90.0))
    for lqr in (LQR(PLANT, dt=0.01), LQR(PLANT, integral_action=True)):
        with pytest.raises(ValueError, match=r"^controller: closed_loop_system takes a "
                                             r"continuous state feedback without integral "
                                             r"action$"):
            closed_loop_system(PLANT, lqr)
    with pytest.raises(ValueError, match=r"^controller: closed_loop_system takes a PID or a "
                                         r"continuous state feedback; for an observer-based "
                                         r"controller use margins\(\) \(its "
                                         r"closed_loop_poles\) or the loop from "
                                         r"loop_transfer_function$"):
        closed_loop_system(PLANT, LQG(PLANT, dt=0.01))


def test_the_sampled_pids_loop_keeps_its_poles_in_both_operators():
    """The paper's PID at 10 ms on theta: the loop on theta hides the cart's two modes; its
    open-loop poles are the rod's exp(+-sqrt(19.6) dt) and the controller's z = 1 (integral,
    the structural factor z - 1) and z = 0 (derivative), and in the delta operator
    (z - 1) / dt the others: expm1(+-sqrt(19.6) dt) / dt and -1 / dt."""
    from analysis.linear.loops import build_loop

    dt = 0.01
    lam = math.sqrt((PAPER.M + PAPER.m) * PAPER.g / (PAPER.M * PAPER.l))
    pid = PID(-200.0, -20.0, -100.0, dt=dt)
    lp = build_loop(PLANT, SampledPID(pid), None)
    assert (lp.kind, lp.hidden, lp.dt, lp.n_boundary) == ("dynamic", 2, dt, 1)
    assert lp.label == "PID(kp=-200, ki=-20, kd=-100, dt=0.01) on theta, sampled"
    np.testing.assert_allclose(np.sort(np.roots(lp.den_rest).real),
                               [0.0, math.exp(-lam * dt), math.exp(lam * dt)], atol=1e-9)
    np.testing.assert_allclose(np.sort(np.roots(lp.delta_den_rest).real),
                               [-1.0 / dt, math.expm1(-lam * dt) / dt,
                                math.expm1(lam * dt) / dt], rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("index, name", [(0, "x"), (1, "x_dot"), (3, "theta_dot")])
def test_the_sampled_pid_names_its_measured_state(index, name):
    from controllers import PIDSettings

    pid = PID(1.0, 0.0, 0.0, dt=0.01, settings=PIDSettings(measured_index=index, wrap=False))
    loop = SampledPID(pid).linear_loop()
    assert loop.label == f"PID(kp=1, ki=0, kd=0, dt=0.01) on {name}, sampled"
    assert tuple(loop.measured_index) == (index,)


def test_a_loop_sampled_at_one_second_stays_discrete_and_the_filter_reaches_the_closed_loop():
    """An LQR designed at dt = 1 s gives L(z) with that sample time (not a continuous L); the
    closed loop of an unfiltered PID is realised with the filter asked for; a hanging
    reference is linearised about hanging (the closed loop is that A - B K)."""
    from plant import linearize

    assert loop_transfer_function(PLANT, LQR(PLANT, dt=1.0)).dt == 1.0
    cl = closed_loop_system(PLANT, PID(-300.0, -60.0, -90.0), derivative_filter=20.0)
    assert cl.name == "closed_loop" and cl.nstates == 6
    hanging = LQR(PLANT, s_ref=[0.0, 0.0, math.pi, 0.0])
    sys = linearize(PLANT, s_eq=[0.0, 0.0, math.pi, 0.0])
    np.testing.assert_allclose(closed_loop_system(PLANT, hanging).A,
                               np.asarray(sys.A) - np.asarray(sys.B) @ hanging.K,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(TypeError, match=r"^pid must offer an output-feedback linear loop .+, "
                                        r"got object$"):
        pid_transfer_function(object())


@pytest.mark.parametrize("index", [0, 1, 3])
def test_a_pid_on_another_state_sees_that_states_response(index):
    """``L = -C P`` with ``P = e_index (sI - A)^-1 B``: the cart's position, its speed, the
    rod's rate (the speed's and the rate's responses are s times the position's and the
    angle's)."""
    from controllers import PIDSettings

    A, B = linear_model(PAPER)
    gains = (3.0, 0.5, 0.2)
    pid = PID(*gains, derivative_filter=15.0,
              settings=PIDSettings(measured_index=index, wrap=False))
    L = loop_transfer_function(PLANT, pid)
    for s in POINTS_S:
        expected = -pid_c(*gains, s, 15.0) * plant_response(A, B, s, index)
        assert complex(L(s)) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("index", [2, 3])
def test_the_sampled_pids_loop_is_minus_c_of_z_times_the_sampled_plant(index):
    """``L(z) = -C(z) e_index (zI - Ad)^-1 Bd`` on the zero-order-hold plant at the PID's dt
    (the rod's angle or its rate), and the delta-operator closed loop is the z-domain one
    mapped by (z - 1) / dt."""
    from analysis.linear.loops import build_loop
    from controllers import PIDSettings

    dt = 0.01
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, dt)
    kp, ki, kd = (-200.0, -20.0, -100.0) if index == 2 else (-50.0, 0.0, -1.0)
    pid = PID(kp, ki, kd, dt=dt, settings=PIDSettings(measured_index=index))
    lp = build_loop(PLANT, SampledPID(pid), None)
    for z in POINTS_Z:
        c = kp + ki * dt * z / (z - 1.0) + kd * (z - 1.0) / (dt * z)
        p = complex(np.linalg.solve(z * np.eye(4) - Ad, Bd)[index, 0])
        assert complex(np.polyval(lp.num, z) / np.polyval(lp.den, z)) == \
            pytest.approx(-c * p, rel=1e-7)
    cl = np.roots(np.polyadd(lp.den, lp.num))
    np.testing.assert_allclose(np.sort_complex(np.roots(lp.delta_cl)),
                               np.sort_complex((cl - 1.0) / dt), rtol=1e-6, atol=1e-6)


class _Dynamic:
    """A controller offering a hand-made dynamic loop (a user's observer-based law)."""

    def __init__(self, controller, index=(2,), dt=0.01):
        from controllers.base import DynamicOutputFeedbackLoop

        self.loop = DynamicOutputFeedbackLoop(controller, index, np.zeros(4), dt, "user")

    def linear_loop(self, derivative_filter=None):
        return self.loop


def test_a_malformed_dynamic_loop_is_refused_by_its_words():
    """The controller must be a StateSpace from the measured outputs to u, on the loop's
    own time base (equal sample times to 1e-12 relative)."""
    import control as ct

    from analysis.linear.loops import build_loop

    gain = ct.ss([], [], [], [[2.0]], 0.01)
    shape = (r"^controller: the dynamic loop's controller must be a control\.StateSpace from "
             r"the {} measured outputs to u$")
    for bad, index in ((ct.tf([2.0], [1.0], 0.01), (2,)), (ct.ss([], [], [], [[1.0], [2.0]],
                                                                  0.01), (2,)),
                       (gain, (0, 2))):
        with pytest.raises(ValueError, match=shape.format(len(index))):
            build_loop(PLANT, _Dynamic(bad, index), None)
    with pytest.raises(ValueError, match=r"^dt: the dynamic loop's controller has dt=0\.02, the "
                                         r"loop says 0\.01 \("):
        build_loop(PLANT, _Dynamic(ct.ss([], [], [], [[2.0]], 0.02)), None)
    with pytest.raises(ValueError, match=r"^dt: the dynamic loop's controller has dt=0, the loop "
                                         r"says 0\.01 \("):
        build_loop(PLANT, _Dynamic(ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])), None)
    with pytest.raises(ValueError, match=r"^dt: the dynamic loop's controller has dt="):
        build_loop(PLANT, _Dynamic(ct.ss([], [], [], [[2.0]], 0.01 * (1 + 1e-10))), None)
    for unstated in (None, True):       # python-control's unspecified time bases
        with pytest.raises(ValueError, match=rf"^dt: the dynamic loop's controller has "
                                             rf"dt={unstated}, the loop says 0\.01 \(a "
                                             r"controller's time base must be stated"):
            build_loop(PLANT, _Dynamic(ct.ss([], [], [], [[2.0]], unstated)), None)
    near = build_loop(PLANT, _Dynamic(ct.ss([], [], [], [[2.0]], 0.01 * (1 + 1e-13))), None)
    assert near.kind == "dynamic" and near.label == "user" and near.dt == 0.01


def test_a_transfer_function_controller_is_read_as_u_equals_c_of_s_theta():
    """A SISO continuous ``C(s)`` is the PID's convention: the same L as the PID with those
    coefficients; anything else is refused by its words."""
    import control as ct

    from analysis.linear.loops import build_loop, linear_loop_of

    c = ct.tf([-100.0, -200.0, -20.0], [1.0, 0.0], name="paper")
    A, B = linear_model(PAPER)
    L = loop_transfer_function(PLANT, c)
    for s in POINTS_S:
        expected = -pid_c(-200.0, -20.0, -100.0, s) * plant_response(A, B, s, 2)
        assert complex(L(s)) == pytest.approx(expected, rel=1e-9)
    loop = linear_loop_of(c)
    np.testing.assert_array_equal(loop.num, [-100.0, -200.0, -20.0])
    np.testing.assert_array_equal(loop.den, [1.0, 0.0])
    assert loop.measured_index == 2 and loop.label == "C(s) = paper on theta"
    lp = build_loop(PLANT, c, None)
    assert (lp.kind, lp.hidden, lp.dt, lp.label) == ("output", 2, 0.0, "C(s) = paper on theta")
    np.testing.assert_allclose(np.sort_complex(lp.cl_poles),
                               np.sort_complex(np.roots(np.polyadd(lp.den, lp.num))))
    with pytest.raises(ValueError, match=r"^derivative_filter applies to a PID controller only$"):
        linear_loop_of(c, 10.0)
    with pytest.raises(ValueError, match=r"^controller: a transfer-function controller must be "
                                         r"SISO \(theta -> u\)$"):
        linear_loop_of(ct.tf([[[1.0], [2.0]]], [[[1.0, 1.0], [1.0, 2.0]]]))
    with pytest.raises(ValueError, match=r"^controller: a transfer-function controller must be "
                                         r"continuous-time$"):
        linear_loop_of(ct.tf([1.0], [1.0, 0.5], 0.01))
    with pytest.raises(ValueError, match=r"^controller must offer a linear loop \(linear_loop\(\), "
                                         r"e\.g\. a controllers\.PID or controllers\.LQR\) or be "
                                         r"a SISO control\.TransferFunction \(u = C\(s\) theta\); "
                                         r"got str$"):
        linear_loop_of("PID")
    with pytest.raises(ValueError, match=r"^derivative_filter must be > 0"):
        linear_loop_of(PID(1.0, 0.0, 1.0), -1.0)


@pytest.mark.parametrize("dt", [None, 0.01])
def test_an_lqr_with_integral_action_is_analysed_on_the_augmented_model(dt):
    """``L = [K k_i] (sI - Aa)^-1 Ba`` with ``z' = x`` (``z+ = z + dt x`` on the ZOH model);
    its closed-loop poles are the augmented ``Aa - Ba [K k_i]``'s; the cart's double pole and
    the integral's are the loop's three structural ones."""
    from analysis.linear.loops import build_loop

    A, B = linear_model(PAPER)
    lqr = LQR(PLANT, dt=dt, integral_action=True)
    if dt is None:
        Aa = np.block([[A, np.zeros((4, 1))], [np.eye(1, 4), np.zeros((1, 1))]])
        Ba = np.vstack([B, [[0.0]]])
        points = POINTS_S
    else:
        Ad, Bd = zoh(A, B, dt)
        Aa = np.block([[Ad, np.zeros((4, 1))], [dt * np.eye(1, 4), np.ones((1, 1))]])
        Ba = np.vstack([Bd, [[0.0]]])
        points = POINTS_Z
    gain = np.hstack([lqr.K, [[lqr.integral_gain]]])
    L = loop_transfer_function(PLANT, lqr)
    for p in points:
        expected = complex((gain @ np.linalg.solve(p * np.eye(5) - Aa, Ba))[0, 0])
        assert complex(L(p)) == pytest.approx(expected, rel=1e-6)
    lp = build_loop(PLANT, lqr, None)
    assert (lp.kind, lp.hidden, lp.n_boundary) == ("state", 0, 3)
    assert lp.label == lqr.linear_loop().label
    np.testing.assert_allclose(np.sort_complex(lp.cl_poles),
                               np.sort_complex(np.linalg.eigvals(Aa - Ba @ gain)),
                               rtol=1e-8, atol=1e-10)


def test_loop_polynomials_beyond_the_float_range_are_refused_by_their_words():
    """Refused as a ValueError, not as an overflow warning on the way."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^derivative_filter / controller gains: the loop's "
                                         r"polynomial coefficients overflow the float range; use "
                                             r"gains and a filter N of moderate size$"):
            loop_transfer_function(PLANT, PID(-1e300, -1e300, -1e300, derivative_filter=1e300))


def test_the_loops_structural_and_other_poles_are_kept_apart():
    """The PID on theta: one exact s (its integrator) beside the rod's +-sqrt(19.6); the LQR:
    the cart's double s beside them, and at 10 ms the rod's in the delta operator,
    expm1(+-sqrt(19.6) dt) / dt; a hanging reference's loop is K (sI - A_hanging)^-1 B."""
    from analysis.linear.loops import build_loop
    from plant import linearize

    lam = math.sqrt((PAPER.M + PAPER.m) * PAPER.g / (PAPER.M * PAPER.l))
    pid_lp = build_loop(PLANT, PID(-200.0, -20.0, -100.0), None)
    assert pid_lp.n_boundary == 1
    np.testing.assert_allclose(np.sort(np.roots(pid_lp.den_rest).real), [-lam, lam], rtol=1e-9)
    lqr_lp = build_loop(PLANT, LQR(PLANT), None)
    assert lqr_lp.n_boundary == 2
    np.testing.assert_allclose(np.sort(np.roots(lqr_lp.den_rest).real), [-lam, lam], rtol=1e-9)
    dt = 0.01
    d_lp = build_loop(PLANT, LQR(PLANT, dt=dt), None)
    np.testing.assert_allclose(np.sort(np.roots(d_lp.delta_den_rest).real),
                               [math.expm1(-lam * dt) / dt, math.expm1(lam * dt) / dt],
                               rtol=1e-7)
    assert d_lp.delta_cl is not None
    hanging = LQR(PLANT, s_ref=[0.0, 0.0, math.pi, 0.0])
    sys = linearize(PLANT, s_eq=[0.0, 0.0, math.pi, 0.0])
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    L = loop_transfer_function(PLANT, hanging)
    for s in POINTS_S:
        expected = complex((hanging.K @ np.linalg.solve(s * np.eye(4) - A, B))[0, 0])
        assert complex(L(s)) == pytest.approx(expected, rel=1e-8)


def test_a_transfer_function_without_a_time_base_is_not_taken_for_continuous():
    import control as ct

    from analysis.linear.loops import linear_loop_of

    with pytest.raises(ValueError, match=r"must be continuous-time$"):
        linear_loop_of(ct.tf([1.0], [1.0, 1.0], None))



@pytest.mark.parametrize("dt", [0.01, 0.005, 0.002, 0.001])
def test_a_sampled_pids_integrator_is_an_exact_factor_of_the_loop(dt):
    """C(z) = Kp + Ki dt z / (z - 1) + Kd (z - 1) / (dt z) has its poles at exactly z = 1 and
    z = 0: the loop's denominator keeps the integrator as the structural factor (z - 1), and
    the rest are z = 0 and the rod's exp(+-lambda dt) (lambda from the reference model), so
    exactly one open-loop pole is unstable at every sample time (a root found a hair
    outside z = 1 had made it two, and the Nyquist check inconsistent, at 5 and 1 ms)."""
    from analysis import margins
    from analysis.linear.loops import build_loop

    a, _ = linear_model(PAPER)
    lam = max(np.linalg.eigvals(a).real)                # the rod's unstable pole
    sampled = SampledPID(PID(-200.0, -20.0, -100.0, dt=dt))
    lp = build_loop(PLANT, sampled, None)
    assert lp.n_boundary == 1
    np.testing.assert_allclose(np.sort(np.roots(lp.den_rest).real),
                               [0.0, math.exp(-lam * dt), math.exp(lam * dt)], atol=1e-9)
    m = margins(PLANT, sampled)
    assert m.open_loop_rhp_poles == 1 and m.nyquist_encirclements == -1
    assert m.closed_loop_rhp_poles == 0 and "Nyquist consistent" in str(m)

# Equivalent mutants of analysis/linear/loops.py (no input tells them from the code):
# - SampledPID.linear_loop: ``dt`` of the integral's and the derivative's tf made None (an
#   unspecified time base takes the sum's discrete dt); the ``minreal`` of C(z) dropped,
#   forced, or its verbosity changed: C(z)'s numerator has no root at z = 1 (it is Ki dt^2
#   there) nor at z = 0 (Kd there), so there is nothing to cancel.
# - loop_transfer_function: a continuous loop given ``dt=0.0`` explicitly (continuous too).
# - _structural_polynomials: the branches for a loop without poles other than the
#   structural ones (np.poly of no roots is [1.0] already): every cart-pole loop has the
#   rod's poles.
# - _dynamic_loop: the dtype of float matrices, the empty controller blocks stacked anyway
#   (a static C), and the plant linearised about the default upright point where the loop's
#   reference is that point.
# - Left, not reachable by the library's controllers (every dynamic loop they offer is
#   discrete): the continuous branches of _dynamic_loop (its dt, its rest_d, the
#   discretisation skipped). (A controller with an unspecified time base, dt=None, met a
#   TypeError from ``float(None)``; the time base is now checked by ``_same_time_base``
#   and refused by its words, tested above.)
# - build_loop: the dtype of K and of python-control's coefficient arrays, K reshaped with
#   -2 for -1 (numpy takes any negative as the unknown dimension), the augmented B of the
#   continuous structure (only its A is read).
# - Left: build_loop's ``isfinite(cl_poly) and isfinite(num)`` made ``or``: they differ only
#   when the numerator is finite and the closed-loop sum overflows, at coefficients within a
#   factor 2 of the float range; and its ``np.errstate(over=..., invalid=...)`` dropped or
#   changed: no test makes the polynomial arithmetic warn (numpy's convolution does not, and
#   the overflowing gains above stay of one sign).
# - linear_loop_of: the dtype of a transfer function's coefficients (floats already).
# - output_tf: the dtype of the closed forms' coefficient lists, which are floats.
# - closed_loop_system: the dtype of python-control's float matrices, the controller's state
#   count from its square A's other dimension, and the stack of an empty controller block.
