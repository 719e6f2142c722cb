"""The PID: the paper's law and every engineering option against values computed by hand."""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest

from controllers import PID, PIDSettings, wrap_angle
from tests.flat_options import pid as make_pid


def state(theta=0.0, x=0.0, x_dot=0.0, theta_dot=0.0):
    return np.array([x, x_dot, theta, theta_dot])


# -- the paper's law ------------------------------------------------------------------------
def test_paper_law_first_steps():
    """I_k = I_{k-1} + dt e_k (current error included), D_k = (e_k - e_{k-1}) / dt, e_{-1} = 0."""
    pid = PID(-200.0, -20.0, -100.0)          # dt = 1 ms by default
    assert pid.dt == 0.001
    u = pid.update(0.1)
    # P = -200 * 0.1, I = -20 * (0.001 * 0.1), D = -100 * (0.1 - 0) / 0.001: the first-step kick
    assert u == pytest.approx(-20.0 - 0.002 - 10000.0, rel=1e-12)
    assert pid.components == pytest.approx((-20.0, -0.002, -10000.0), rel=1e-12)
    u = pid.update(0.08)
    assert u == pytest.approx(-16.0 - 20 * (1e-4 + 8e-5) + 2000.0, rel=1e-12)
    assert pid.components == pytest.approx((-16.0, -0.0036, 2000.0), rel=1e-12)
    u = pid.update(0.08)                      # constant error: no derivative, integral grows
    assert u == pytest.approx(-16.0 - 20 * (1e-4 + 1.6e-4), rel=1e-12)
    assert pid.components[2] == 0.0


def test_paper_law_unlimited_by_default():
    pid = PID(-200.0, -20.0, -100.0)
    assert pid.output_limits == (-math.inf, math.inf)
    assert pid.update(math.pi / 4) < -500.0           # clipping is the plant's job (500 N)


def test_call_reads_theta_and_uses_its_own_dt():
    pid = PID(3.0, 2.0, 0.5, dt=0.02)
    u1 = pid(0.0, state(theta=0.2, x=9.0, theta_dot=-4.0))
    assert u1 == pytest.approx(3 * 0.2 + 2 * 0.02 * 0.2 + 0.5 * 0.2 / 0.02, rel=1e-12)
    u2 = pid(0.02, state(theta=0.1))
    assert u2 == pytest.approx(3 * 0.1 + 2 * 0.02 * 0.3 + 0.5 * (0.1 - 0.2) / 0.02, rel=1e-12)
    # the harness's time argument is not used by the law (nothing reads a clock)
    a, b = PID(3.0, 2.0, 0.5, dt=0.02), PID(3.0, 2.0, 0.5, dt=0.02)
    assert a(0.0, state(0.3)) == b(123.0, state(0.3))


# -- output limits ----------------------------------------------------------------------------
def test_output_limits():
    pid = PID(-200.0, 0.0, 0.0, output_limits=(-50.0, 80.0))
    assert pid.update(0.1) == pytest.approx(-20.0)
    assert pid.update(1.0) == -50.0
    assert pid.last_info["u_unsat"] == pytest.approx(-200.0)
    assert pid.update(-1.0) == 80.0
    assert pid.last_info["u_unsat"] == pytest.approx(200.0)


def test_one_sided_limits():
    pid = PID(1.0, 0.0, 0.0, output_limits=(None, 10.0))
    assert pid.output_limits == (-math.inf, 10.0)
    assert pid.update(-1e6) == -1e6
    assert pid.update(1e6) == 10.0
    pid = PID(1.0, 0.0, 0.0, output_limits=(-2.0, None))
    assert pid.update(-5.0) == -2.0 and pid.update(5.0) == 5.0


# -- anti-windup ------------------------------------------------------------------------------
def run(pid, errors):
    out = []
    for e in errors:
        u = pid.update(e)
        out.append((u, pid.components[1]))
    return out


def test_without_anti_windup_the_integral_winds_up():
    pid = PID(1.0, 10.0, 0.0, dt=0.1, output_limits=(-1.0, 1.0))
    out = run(pid, [2.0, 2.0, -0.5])
    # I = 0.2, 0.4, 0.35 -> the I term 2, 4, 3.5 keeps the output saturated after the error flips
    assert [u for u, _ in out] == [1.0, 1.0, 1.0]
    assert [i for _, i in out] == pytest.approx([2.0, 4.0, 3.5])


def test_clamp_anti_windup():
    """Clamping: no integration while saturated and the error pushes further into saturation."""
    pid = PID(1.0, 10.0, 0.0, dt=0.1, output_limits=(-1.0, 1.0),
              settings=PIDSettings(anti_windup="clamp"))
    out = run(pid, [2.0, 2.0, -0.5])
    # steps 1-2: P = 2 alone saturates and Ki e > 0 pushes further: I stays 0.
    # step 3: I = 0 + 0.1 (-0.5) = -0.05, u = -0.5 + 10 (-0.05) = -1.0 (at, not past, the limit)
    assert [u for u, _ in out] == pytest.approx([1.0, 1.0, -1.0])
    assert [i for _, i in out] == pytest.approx([0.0, 0.0, -0.5])


def test_clamp_keeps_integrating_when_it_unsaturates():
    """Saturated high by P while the integral moves the output back: integrate normally."""
    pid = PID(-10.0, 1.0, 0.0, dt=0.1, output_limits=(-1.0, 1.0),
              settings=PIDSettings(anti_windup="clamp"))
    u = pid.update(-1.0)                 # P = 10, I term = 1 * 0.1 * (-1) = -0.1
    assert u == 1.0
    assert pid.components[1] == pytest.approx(-0.1)
    assert pid.last_info["u_unsat"] == pytest.approx(9.9)


def test_back_calculation_anti_windup():
    """I_k = I_{k-1} + dt e_k + dt kb (u_sat - u_raw)_{k-1} / Ki (tracking the saturation)."""
    pid = PID(1.0, 10.0, 0.0, dt=0.1, output_limits=(-1.0, 1.0),
              settings=PIDSettings(anti_windup="back-calculation", tracking_gain=2.0))
    assert pid.tracking_gain == 2.0
    out = run(pid, [2.0, 2.0, -0.5])
    # k=0: I = 0.2, u_raw = 2 + 2 = 4, excess u - u_raw = -3
    # k=1: I = 0.2 + 0.2 + 0.1 * 2 * (-3) / 10 = 0.34, u_raw = 2 + 3.4 = 5.4, excess -4.4
    # k=2: I = 0.34 - 0.05 + 0.1 * 2 * (-4.4) / 10 = 0.202, u_raw = -0.5 + 2.02 = 1.52
    assert [i for _, i in out] == pytest.approx([2.0, 3.4, 2.02], rel=1e-12)
    assert [u for u, _ in out] == [1.0, 1.0, 1.0]
    assert pid.last_info["u_unsat"] == pytest.approx(1.52, rel=1e-12)


def test_back_calculation_unwinds_faster_than_no_anti_windup():
    errors = [2.0] * 20 + [-0.5] * 120
    plain = run(PID(1.0, 10.0, 0.0, dt=0.1, output_limits=(-1, 1)), errors)
    bc = run(PID(1.0, 10.0, 0.0, dt=0.1, output_limits=(-1, 1),
                 settings=PIDSettings(anti_windup="back-calculation", tracking_gain=5.0)), errors)

    def first_unsaturated(out):
        return next(k for k, (u, _) in enumerate(out) if k >= 20 and u < 1.0)

    # plain: the I term reaches 40 after 20 steps and loses 0.5 per step: -0.5 + 40 - 0.5 (k - 19)
    # drops below 1 first at k = 97. Back-calculation: the I term settles at the fixed point of
    # I += 2 + 0.1 * 5 * (1 - (2 + I)), I = 3, so at k = 20 u_raw = -0.5 + 3 - 0.5 - 2 = 0 < 1.
    assert first_unsaturated(plain) == 97
    assert first_unsaturated(bc) == 20
    assert bc[19][1] == pytest.approx(3.0, abs=1e-5)     # converges by 1/2 per step


def test_default_tracking_gain():
    """kb = 1 / sqrt(Ti Td), Ti = Kp / Ki, Td = Kd / Kp; 1 / |Ti| without D; 0 without I or P."""
    assert PID(-200.0, -20.0, -100.0).tracking_gain == pytest.approx(1 / math.sqrt(10 * 0.5))
    assert PID(1.0, 10.0, 0.0).tracking_gain == pytest.approx(10.0)
    assert PID(1.0, 0.0, 1.0).tracking_gain == 0.0
    assert PID(0.0, 1.0, 1.0).tracking_gain == 0.0


# -- derivative filter ------------------------------------------------------------------------
def test_derivative_filter_backward_euler():
    """D_k = (D_{k-1} + N (e_k - e_{k-1})) / (1 + N dt), the backward-Euler form of N s/(s+N)."""
    N, dt = 50.0, 0.01
    pid = PID(0.0, 0.0, 2.0, dt=dt, derivative_filter=N)
    assert pid.derivative_filter == N
    errors = [1.0, 1.0, 1.0, 0.0, 0.5]
    d, prev, expected = 0.0, 0.0, []
    for e in errors:
        d = (d + N * (e - prev)) / (1 + N * dt)
        prev = e
        expected.append(2.0 * d)
    got = [pid.update(e) for e in errors]
    assert got == pytest.approx(expected, rel=1e-12)
    # by hand: 2 * 50 / 1.5, then / 1.5 twice, then (14.81 - 50) / 1.5
    assert got[:4] == pytest.approx([66.6667, 44.4444, 29.6296, -46.9136], rel=1e-5)


def test_derivative_filter_step_response_matches_continuous_filter():
    """A unit error step through Kd N s/(s+N) decays as Kd N exp(-N t); backward Euler gives
    Kd N / (1 + N dt)^(k+1), which tends to it as dt -> 0."""
    N, dt = 20.0, 1e-4
    pid = PID(0.0, 0.0, 1.0, dt=dt, derivative_filter=N)
    got = [pid.update(1.0) for _ in range(2000)]       # 0.2 s
    t = (np.arange(2000) + 1) * dt
    np.testing.assert_allclose(got, N * np.exp(-N * t), rtol=5e-3)


def test_huge_filter_is_unfiltered():
    a = PID(1.0, 1.0, 1.0, derivative_filter=1e12)
    b = PID(1.0, 1.0, 1.0)
    for e in (0.3, 0.1, -0.2):
        assert a.update(e) == pytest.approx(b.update(e), rel=1e-8)


# -- derivative on measurement, set-point, wrap, measured index -------------------------------
def test_derivative_on_measurement():
    pid = PID(0.0, 0.0, 1.0, dt=0.1,
              settings=PIDSettings(setpoint=0.5, derivative_on="measurement", wrap=False))
    out = [pid(0.0, state(theta=y)) for y in (1.0, 1.2, 1.1)]
    # no first-step kick; then (1.2 - 1.0) / 0.1 and (1.1 - 1.2) / 0.1
    assert out == pytest.approx([0.0, 2.0, -1.0], rel=1e-12)
    on_error = PID(0.0, 0.0, 1.0, dt=0.1, settings=PIDSettings(setpoint=0.5, wrap=False))
    assert on_error(0.0, state(theta=1.0)) == pytest.approx(5.0)     # (0.5 - 0) / 0.1 kick
    # update(error, measurement): the paper's call shape with a separate measurement
    pid2 = PID(0.0, 0.0, 1.0, dt=0.1, settings=PIDSettings(derivative_on="measurement"))
    assert pid2.update(0.5, 1.0) == 0.0
    assert pid2.update(0.7, 1.2) == pytest.approx(2.0, rel=1e-12)


def test_setpoint():
    pid = PID(2.0, 0.0, 0.0, settings=PIDSettings(setpoint=0.3))
    assert pid.setpoint == 0.3
    assert pid(0.0, state(theta=0.5)) == pytest.approx(2.0 * (0.5 - 0.3), rel=1e-12)
    assert pid.last_info["error"] == pytest.approx(0.2, rel=1e-12)


def test_measured_index():
    pid = PID(2.0, 0.0, 0.0, settings=PIDSettings(setpoint=1.0, measured_index=0, wrap=False))
    assert pid.measured_index == 0
    assert pid(0.0, state(x=1.5, theta=9.0)) == pytest.approx(1.0)
    pid = PID(1.0, 0.0, 0.0, settings=PIDSettings(measured_index=3))
    assert pid(0.0, state(theta=0.1, theta_dot=-0.7)) == pytest.approx(-0.7)


def test_wrap():
    pid = PID(1.0, 0.0, 0.0)
    assert pid.wrap is True
    assert pid(0.0, state(theta=0.1 + 2 * math.pi)) == pytest.approx(0.1, abs=1e-12)
    assert pid(0.0, state(theta=-4.0)) == pytest.approx(2 * math.pi - 4.0, abs=1e-12)
    assert pid(0.0, state(theta=math.pi)) == pytest.approx(-math.pi, abs=1e-12)
    raw = PID(1.0, 0.0, 0.0, settings=PIDSettings(wrap=False))
    assert raw(0.0, state(theta=0.1 + 2 * math.pi)) == pytest.approx(0.1 + 2 * math.pi)


@pytest.mark.parametrize("a", [0.0, 0.3, -0.3, math.pi, -math.pi, 3.5, -3.5, 7.0, -7.0, 100.0,
                               2 * math.pi, -2 * math.pi, 1e-17, -1e-17])
def test_wrap_angle(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    k = (a - w) / (2 * math.pi)
    assert k == pytest.approx(round(k), abs=1e-12)
    assert w == (a + math.pi) % (2 * math.pi) - math.pi       # the paper's formula, to the bit


# -- diagnostics, reset ----------------------------------------------------------------------
def test_components_and_last_info():
    pid = PID(-200.0, -20.0, -100.0)
    assert pid.components == (0.0, 0.0, 0.0)
    info = pid.last_info
    assert isinstance(info, Mapping)
    assert set(info) == {"error", "p", "i", "d", "u_unsat"}
    u = pid(0.0, state(theta=0.2))
    p, i, d = pid.components
    assert (p, i, d) == (info["p"], info["i"], info["d"])
    assert p + i + d == pytest.approx(u, rel=1e-15)
    assert info["u_unsat"] == u and info["error"] == pytest.approx(0.2, abs=1e-15)
    with pytest.raises(TypeError):
        info["p"] = 1.0                                          # read-only
    with pytest.raises(TypeError):
        pid.last_info["new"] = 1.0
    with pytest.raises(AttributeError):
        pid.kp = 1.0                                            # configuration is read-only
    assert pid.gains == (-200.0, -20.0, -100.0)


def test_reset_restores_the_initial_behaviour():
    pid = PID(-200.0, -20.0, -100.0, derivative_filter=100.0, output_limits=(-500, 500),
              settings=PIDSettings(anti_windup="back-calculation"))
    thetas = [0.3, 0.25, 0.2, -0.1, 0.05]
    first = [pid(k * 1e-3, state(theta=th)) for k, th in enumerate(thetas)]
    pid.reset()
    assert pid.components == (0.0, 0.0, 0.0)
    second = [pid(k * 1e-3, state(theta=th)) for k, th in enumerate(thetas)]
    assert first == second
    fresh = PID(-200.0, -20.0, -100.0, derivative_filter=100.0, output_limits=(-500, 500),
                settings=PIDSettings(anti_windup="back-calculation"))
    assert [fresh(0.0, state(theta=th)) for th in thetas] == first


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    (dict(kp=math.nan), "kp"), (dict(kp=math.inf), "kp"), (dict(ki=-math.inf), "ki"),
    (dict(kd=math.nan), "kd"), (dict(dt=0.0), "dt"), (dict(dt=-1e-3), "dt"),
    (dict(dt=math.nan), "dt"), (dict(dt=math.inf), "dt"), (dict(setpoint=math.nan), "setpoint"),
    (dict(output_limits=(1.0, -1.0)), "output_limits"),
    (dict(output_limits=(1.0, 1.0)), "output_limits"),
    (dict(output_limits=(math.nan, 1.0)), "output_limits"),
    (dict(output_limits=(1.0, 2.0, 3.0)), "output_limits"),
    (dict(output_limits=5.0), "output_limits"),
    (dict(anti_windup="integrate-less"), "anti_windup"),
    (dict(anti_windup="clamp"), "anti_windup"),                 # needs limits
    (dict(tracking_gain=-1.0), "tracking_gain"),
    (dict(tracking_gain=math.nan), "tracking_gain"),
    (dict(derivative_filter=0.0), "derivative_filter"),
    (dict(derivative_filter=-5.0), "derivative_filter"),
    (dict(derivative_filter=math.nan), "derivative_filter"),
    (dict(derivative_on="setpoint"), "derivative_on"),
    (dict(measured_index=4), "measured_index"), (dict(measured_index=-1), "measured_index"),
    (dict(measured_index=2.0), "measured_index"), (dict(measured_index=True), "measured_index"),
])
def test_bad_input_raises_value_error_naming_it(kwargs, name):
    args = dict(kp=1.0, ki=0.0, kd=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        make_pid(**args)


@pytest.mark.parametrize("kwargs, name", [(dict(kp="1"), "kp"), (dict(ki=None), "ki"),
                                          (dict(kd=[1.0]), "kd"), (dict(dt="fast"), "dt")])
def test_wrong_type_raises_type_error_naming_it(kwargs, name):
    args = dict(kp=1.0, ki=0.0, kd=0.0)
    args.update(kwargs)
    with pytest.raises(TypeError, match=name):
        PID(**args)


def test_numpy_scalars_are_accepted():
    pid = PID(np.float64(-200), np.int64(-20), np.float32(-100), dt=np.float64(1e-3))
    assert pid.gains == (-200.0, -20.0, -100.0)
    assert all(type(g) is float for g in pid.gains)


def test_degenerate_gains_do_not_break_the_default_tracking_gain():
    """Kp / Ki underflows to 0 for a subnormal Kp: the default 1 / Ti is then not finite.

    Without back-calculation the tracking gain is unused and the PID must still be valid; with
    it, the user has to choose a tracking gain."""
    pid = PID(5e-324, 2.0, 0.0)
    assert pid.update(1.0) == pytest.approx(2.0 * 1e-3, rel=1e-12)
    with pytest.raises(ValueError, match="tracking_gain"):
        PID(5e-324, 2.0, 0.0, output_limits=(-1, 1),
            settings=PIDSettings(anti_windup="back-calculation"))
    assert PID(5e-324, 2.0, 0.0, output_limits=(-1, 1),
               settings=PIDSettings(anti_windup="back-calculation", tracking_gain=1.0)).tracking_gain == 1.0


# -- back-calculation at its limits (the adversarial findings) --------------------------------
def test_a_tracking_gain_whose_anti_windup_loop_diverges_is_refused():
    """The reported shape: kb = 1e300 made the third call return NaN silently."""
    with pytest.raises(ValueError, match="tracking_gain must be < 2 / dt = 2000"):
        PID(-300, -1e-300, -100, output_limits=(-1, 1),
            settings=PIDSettings(anti_windup="back-calculation", tracking_gain=1e300))
    with pytest.raises(ValueError, match="tracking_gain"):
        PID(-300, -20, -100, output_limits=(-1, 1),
            settings=PIDSettings(anti_windup="back-calculation", tracking_gain=2000.0))
    PID(-300, -20, -100, output_limits=(-1, 1),
        settings=PIDSettings(anti_windup="back-calculation", tracking_gain=1999.0))
    # the bound is only about back-calculation: unused otherwise
    assert PID(-300, -20, -100, settings=PIDSettings(tracking_gain=1e300)).tracking_gain == 1e300


def test_back_calculation_excess_shrinks_by_one_minus_dt_kb():
    """Saturated at the low limit with a constant error e, the excess x = u_sat - u obeys
    x_k = (1 - dt kb) x_{k-1} - Ki dt e (derived by hand from I += dt e + dt kb x / Ki), so
    its distance to the fixed point -Ki dt e / (dt kb) shrinks by (1 - dt kb) per sample."""
    dt, kb, ki, e = 1e-3, 500.0, -50.0, 0.1           # 1 - dt kb = 0.5
    pid = PID(-20.0, ki, 0.0, dt, output_limits=(-1.0, 1.0),
              settings=PIDSettings(anti_windup="back-calculation", tracking_gain=kb))
    excess = []
    for _ in range(8):
        pid.update(e)
        raw = pid.last_info["u_unsat"]
        assert raw < -1.0                              # stays saturated at the low limit
        excess.append(-1.0 - raw)
    fixed = -ki * dt * e / (dt * kb)
    for a, b in zip(excess[1:], excess[2:]):
        assert (b - fixed) / (a - fixed) == pytest.approx(1.0 - dt * kb, rel=1e-6)


def test_a_subnormal_ki_keeps_the_integral_finite():
    pid = PID(-300, -1e-300, -100, output_limits=(-1, 1),
              settings=PIDSettings(anti_windup="back-calculation", tracking_gain=1000.0))
    s = np.array([0, 0, 0.1, 0], dtype=object)
    for k in range(20):
        u = pid(k * 1e-3, s)
        assert math.isfinite(u) and -1.0 <= u <= 1.0
        assert all(map(math.isfinite, pid.components))


# --- refusals by their exact words and the paper's call shape's branches ----------------------
@pytest.mark.parametrize("make, exc, message", [
    (lambda: PID("a", 0, 0), TypeError, r"^kp must be a real number, got str$"),
    (lambda: PID(1, "a", 0), TypeError, r"^ki must be a real number"),
    (lambda: PID(1, 0, "a"), TypeError, r"^kd must be a real number"),
    (lambda: PID(1, 0, 0, dt="a"), TypeError, r"^dt must be"),
    (lambda: PID(1, 0, 0, dt=1e-320), ValueError,
     r"^dt must be large enough for 1/dt to be finite, got 1e-320$"),
    (lambda: make_pid(1, 0, 0, setpoint="a"), TypeError, r"^setpoint must be a real number"),
    (lambda: PID(1, 0, 0, output_limits=5), ValueError,
     r"^output_limits must be a pair \(low, high\) or None$"),
    (lambda: PID(1, 0, 0, output_limits=("a", 1)), TypeError, r"^output_limits\[0\] must"),
    (lambda: PID(1, 0, 0, output_limits=(0, "b")), TypeError, r"^output_limits\[1\] must"),
    (lambda: PID(1, 0, 0).update("x"), TypeError, r"^error must be a real number, got str$"),
    (lambda: PID(1, 0, 0).update(math.nan), ValueError, r"^error must be finite, got nan$"),
    (lambda: PID(1, 0, 0).update(1.0, "x"), TypeError, r"^measurement must be a real number"),
    (lambda: PID(1e308, 0, 0).update(1e308), ValueError,
     r"^error: the command is not finite \(.+\) for error=1e\+308: the gains times the error "
     r"overflow$"),
    (lambda: PID(1, 0, 0)(0.0, "abc"), ValueError,
     r"^s must be a state vector of 4 real numbers, got 'abc'$"),
    (lambda: PID(1, 0, 0)(0.0, [1.0, 2.0, 3.0]), ValueError,
     r"^s must be a state vector of shape \(4,\), got shape \(3,\)$"),
])
def test_the_pid_refuses_bad_input_by_its_exact_words(make, exc, message):
    with pytest.raises(exc, match=message):
        make()


def test_the_smallest_step_whose_rate_is_finite_is_accepted():
    """``1 / dt`` finite is the rule: dt = 1 / 1.5e308 has 1/dt = 1.5e308 (finite), though
    2/dt would not be."""
    dt = 1.0 / 1.5e308
    assert math.isfinite(1.0 / dt) and not math.isfinite(2.0 / dt)
    assert PID(1.0, 0.0, 0.0, dt=dt).update(0.5) == 0.5


def test_update_uses_the_measurement_for_the_derivative_and_compensates_friction():
    """Derivative on measurement: the D term is kd (y_k - y_{k-1}) / dt of the measurement,
    whatever the error (2 * (2 - 1) / 1e-3 = 2000; none on the first sample); friction
    compensation adds c sign(u) to the law's output (the paper's rule, c = 29.4 N)."""
    pid = make_pid(1.0, 0.0, 2.0, dt=1e-3, derivative_on="measurement")
    assert pid.update(0.0, 1.0) == 0.0
    assert pid.update(0.0, 2.0) == pytest.approx(2000.0, rel=1e-12)
    assert pid.components == pytest.approx((0.0, 0.0, 2000.0), rel=1e-12)
    info = pid.last_info
    assert tuple(info.values()) == tuple(info[k] for k in info) == pytest.approx(
        (0.0, 0.0, 0.0, 2000.0, 2000.0), rel=1e-12)
    comp = PID(1.0, 0.0, 0.0, friction_compensation=29.4)
    assert comp.update(10.0) == pytest.approx(39.4, rel=1e-15)
    assert comp.update(-5.0) == pytest.approx(-34.4, rel=1e-15)


def test_the_default_tracking_gain_is_one_over_sqrt_ti_td():
    """Astrom & Hagglund's ``Tt = sqrt(Ti Td)``, here with ``Ti Td`` below 1: kp = 1, ki = 1,
    kd = 0.25 give Ti = 1, Td = 0.25, Tt = 0.5, a gain of 2 (not 1 / Ti = 1); without
    derivative action 1 / |Ti|; without integral action 0."""
    from controllers.pid import default_tracking_gain

    assert default_tracking_gain(1.0, 1.0, 0.25) == 2.0
    assert default_tracking_gain(2.0, -4.0, 0.0) == 2.0            # Ti = -0.5
    assert default_tracking_gain(1.0, 0.0, 1.0) == 0.0


def test_the_call_takes_any_form_of_a_state_and_any_time():
    """The same command (kp * theta = 2 * 0.1 on the first sample, no I or D yet) for a
    float64 array, a list of floats, a tuple of numpy floats and a list of integers, at a
    float, an integer or a string time (the law does not read the time); a measured entry
    that is not finite is named with its index."""
    states = [np.array([0.0, 0.0, 0.1, 0.0]), [0.0, 0.0, 0.1, 0.0],
              tuple(np.float64(v) for v in (0.0, 0.0, 0.1, 0.0)), np.array([0.0, 0.0, 0.1,
                                                                            0.0])[::1]]
    for s in states:
        for t in (0.0, 3, "t"):
            pid = PID(2.0, 0.0, 0.0)
            assert pid(t, s) == pytest.approx(0.2, rel=1e-15)
    assert PID(2.0, 0.0, 0.0)(0.0, [0, 0, 1, 0]) == 2.0
    pid = PID(2.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"^s\[2\], the measured state, must be finite, got "
                                         r"nan$"):
        pid(0.0, [0.0, 0.0, math.nan, 0.0])
    assert pid(0.0, [0.0, 0.0, 0.25, 0.0]) == 0.5        # the memory was left as it was


@pytest.mark.parametrize("kw, exc, message", [
    ({"anti_windup": "x"}, ValueError,
     r"^anti_windup must be one of 'none', 'clamp', 'back-calculation'; got 'x'$"),
    ({"anti_windup": "clamp"}, ValueError,
     r"^anti_windup needs finite output_limits to know when it saturates$"),
    ({"tracking_gain": "a"}, TypeError, r"^tracking_gain must be a real number"),
    ({"derivative_filter": -1.0}, ValueError, r"^derivative_filter must be > 0"),
    ({"derivative_on": "x"}, ValueError, r"^derivative_on must be one of"),
    ({"measured_index": 7}, ValueError, r"^measured_index must be an integer in 0\.\.3"),
    ({"wrap": "yes"}, TypeError, r"^wrap must be True or False"),
    ({"anti_windup": "back-calculation", "output_limits": (-1, 1), "tracking_gain": 5000.0},
     ValueError, r"^tracking_gain must be < 2 / dt = 2000 1/s for back-calculation \(beyond it "
                 r"the discrete anti-windup loop diverges\), got 5000\.0$"),
])
def test_the_pid_options_are_refused_by_their_exact_words(kw, exc, message):
    with pytest.raises(exc, match=message):
        make_pid(1.0, 1000.0, 1.0, **kw)


def test_one_finite_limit_is_enough_for_anti_windup_and_compensation_keeps_the_limits():
    """Anti-windup needs to know when the output saturates: one finite limit is enough.
    With friction compensation c = 30 N inside limits of +-100 N the law is limited to
    +-70 N, so the actuator's command stays within +-100 N (70 + 30) on both sides."""
    make_pid(1.0, 1.0, 0.0, anti_windup="clamp", output_limits=(None, 5.0))
    make_pid(1.0, 1.0, 0.0, anti_windup="clamp", output_limits=(-5.0, None))
    pid = PID(1.0, 0.0, 0.0, output_limits=(-100.0, 100.0), friction_compensation=30.0)
    assert pid.update(1000.0) == 100.0
    assert pid.update(50.0) == 80.0
    assert pid.update(-1000.0) == -100.0


# -- the seams other modules call: linear loop, coefficients, compiled law, options, repr ------
def _poly(coeffs, s):
    """A polynomial, highest power first, at ``s`` (Horner by hand, no numpy)."""
    out = 0.0
    for c in coeffs:
        out = out * s + c
    return out


@pytest.mark.parametrize("n_filter", [None, 40.0])
@pytest.mark.parametrize("integral", [True, False])
def test_pid_coefficients_are_the_controllers_transfer_function(n_filter, integral):
    """``C(s) = Kp + Ki/s + Kd s`` (or ``Kd N s / (s + N)``) evaluated directly at points
    of the complex plane equals the ratio of the coefficient lists there."""
    from controllers.pid import pid_coefficients

    kp, ki, kd = -3.0, (-7.0 if integral else 0.0), -0.5
    num, den = pid_coefficients(kp, ki, kd, n_filter, integral)
    for s in (0.3 + 2.0j, -1.5 + 0.7j, 5.0j, 11.0 - 3.0j):
        deriv = kd * s if n_filter is None else kd * n_filter * s / (s + n_filter)
        direct = kp + (ki / s if integral else 0.0) + deriv
        assert _poly(num, s) / _poly(den, s) == pytest.approx(direct, rel=1e-13)
    # the degrees: an integrator adds a pole at 0, the filter a pole at -N
    assert len(den) - 1 == int(integral) + (n_filter is not None)
    assert _poly(den, 0.0) == (0.0 if integral else (1.0 if n_filter is None else n_filter))


def test_pid_coefficients_by_hand():
    """Kd s^2 + Kp s + Ki over s; filtered: (Kp + Kd N) s^2 + (Kp N + Ki) s + Ki N over
    s^2 + N s (the sum over the common denominator, written out)."""
    from controllers.pid import pid_coefficients

    assert pid_coefficients(2.0, 3.0, 5.0, None, True) == ([5.0, 2.0, 3.0], [1.0, 0.0])
    assert pid_coefficients(2.0, 3.0, 5.0, None, False) == ([5.0, 2.0], [1.0])
    assert pid_coefficients(2.0, 3.0, 5.0, 10.0, True) == ([52.0, 23.0, 30.0],
                                                           [1.0, 10.0, 0.0])
    assert pid_coefficients(2.0, 3.0, 5.0, 10.0, False) == ([52.0, 20.0], [1.0, 10.0])


def test_the_linear_loop_is_the_pid_on_its_measured_state():
    """The paper's PID: ``C(s) = (-100 s^2 - 200 s - 20) / s`` on theta; the filter N = 50
    gives ``(-200 - 5000) s^2 + (-10000 - 20) s - 1000`` over ``s^2 + 50 s``; the loop's
    own override of the filter wins; a zero leading coefficient is trimmed."""
    loop = PID(-200.0, -20.0, -100.0).linear_loop()
    np.testing.assert_array_equal(loop.num, [-100.0, -200.0, -20.0])
    np.testing.assert_array_equal(loop.den, [1.0, 0.0])
    assert loop.measured_index == 2
    assert loop.label == "PID(kp=-200, ki=-20, kd=-100) on theta"
    filt = PID(-200.0, -20.0, -100.0).linear_loop(derivative_filter=50.0)
    np.testing.assert_array_equal(filt.num, [-5200.0, -10020.0, -1000.0])
    np.testing.assert_array_equal(filt.den, [1.0, 50.0, 0.0])
    assert filt.label == "PID(kp=-200, ki=-20, kd=-100, N=50) on theta"
    own = PID(-200.0, -20.0, -100.0, derivative_filter=50.0)
    np.testing.assert_array_equal(own.linear_loop().num, filt.num)
    np.testing.assert_array_equal(own.linear_loop(derivative_filter=10.0).den, [1.0, 10.0, 0.0])
    # no derivative: no filter pole, whatever filter is asked for
    pi_loop = make_pid(2.0, 3.0, 0.0, measured_index=0, wrap=False).linear_loop(
        derivative_filter=50.0)
    np.testing.assert_array_equal(pi_loop.num, [2.0, 3.0])
    np.testing.assert_array_equal(pi_loop.den, [1.0, 0.0])
    assert pi_loop.measured_index == 0 and pi_loop.label == "PID(kp=2, ki=3, kd=0) on x"
    # P alone on theta_dot: a constant; a pure I: the leading zeros trimmed to [Ki]
    p_loop = make_pid(4.0, 0.0, 0.0, measured_index=3).linear_loop()
    np.testing.assert_array_equal(p_loop.num, [4.0])
    np.testing.assert_array_equal(p_loop.den, [1.0])
    assert p_loop.label.endswith(" on theta_dot")
    i_loop = PID(0.0, 3.0, 0.0).linear_loop()
    np.testing.assert_array_equal(i_loop.num, [3.0])
    np.testing.assert_array_equal(i_loop.den, [1.0, 0.0])
    zero = PID(0.0, 0.0, 0.0).linear_loop()
    np.testing.assert_array_equal(zero.num, [0.0])
    assert zero.label == "PID(kp=0, ki=0, kd=0) on theta"
    assert make_pid(1.0, 0.0, 0.0, measured_index=1).linear_loop().label.endswith(" on x_dot")
    with pytest.raises(ValueError, match="^derivative_filter must be > 0"):
        PID(1.0, 0.0, 1.0).linear_loop(derivative_filter=-1.0)


def test_kernel_options_are_the_laws_arguments_after_the_gains():
    """(dt, N, low, high, anti-windup code, kb, derivative code) in pid_law's order: codes
    by their position in ANTI_WINDUP and DERIVATIVE_ON, inf for an unfiltered derivative."""
    pid = make_pid(1.0, 2.0, 3.0, dt=0.01, output_limits=(-5.0, 6.0), derivative_filter=40.0,
                   anti_windup="clamp", tracking_gain=0.5, derivative_on="measurement")
    assert pid.kernel_options() == (0.01, 40.0, -5.0, 6.0, 1, 0.5, 1)
    plain = PID(1.0, 2.0, 3.0)
    assert plain.kernel_options() == (0.001, math.inf, -math.inf, math.inf, 0,
                                      plain.tracking_gain, 0)
    bc = make_pid(1.0, 2.0, 0.0, output_limits=(None, 1.0), anti_windup="back-calculation",
                  tracking_gain=3.0)
    assert bc.kernel_options()[4:] == (2, 3.0, 0)
    with pytest.raises(ValueError, match=r"^friction_compensation: the plain PID options do not "
                                         r"describe this PID; use compiled_law\(\)$"):
        PID(1.0, 0.0, 0.0, friction_compensation=10.0).kernel_options()


def test_the_compiled_law_carries_the_pids_settings_by_name():
    """The options named by LAW_OPTIONS hold the PID's settings as given, the law's limits
    shrunk by the compensated force (limits +-100 N, c = 30 N: +-70 N), and one call of the
    law gives the hand-computed first command."""
    from controllers.pid import LAW_MEMORY, LAW_OPTIONS, pid_rollout_law

    pid = make_pid(-20.0, -4.0, -2.0, dt=0.01, output_limits=(-100.0, 100.0),
                   derivative_filter=25.0, anti_windup="back-calculation", tracking_gain=7.0,
                   derivative_on="measurement", setpoint=0.05, measured_index=2, wrap=False,
                   friction_compensation=30.0)
    law = pid.compiled_law()
    assert law.law is pid_rollout_law and law.memory_size == LAW_MEMORY == 10
    assert law.sample_time == 0.01
    assert tuple(law.gains) == (-20.0, -4.0, -2.0, 7.0)
    got = dict(zip(LAW_OPTIONS, law.options))
    assert len(law.options) == len(LAW_OPTIONS)
    assert got == {"dt": 0.01, "n_filter": 25.0, "low": -70.0, "high": 70.0,
                   "anti_windup": 2.0, "derivative_on": 1.0, "setpoint": 0.05,
                   "measured_index": 2.0, "wrap": 0.0, "friction_force": 30.0,
                   "friction_model": got["friction_model"], "stiction_velocity":
                   got["stiction_velocity"]}
    assert any(src.endswith("pid.py") for src in law.sources)
    assert any(src.endswith("friction.py") for src in law.sources)
    # first sample at theta = 0.15: e = 0.1, P = -2, I = -4 * 0.01 * 0.1 = -0.004, no D on
    # the first measurement; -2.004 N wanted net, plus the 30 N dead zone against it
    u, mem = law.law(0.0, 0.0, 0.0, 0.15, 0.0, tuple(law.gains), tuple(law.options),
                     (0.0,) * LAW_MEMORY)
    assert u == pytest.approx(-32.004, rel=1e-14)
    assert mem[0] == pytest.approx(0.001, rel=1e-14) and mem[1] == pytest.approx(0.1)
    assert mem[6:] == pytest.approx((-2.0, -0.004, 0.0, -2.004), rel=1e-14)
    plain = PID(1.0, 0.0, 0.0).compiled_law()
    assert dict(zip(LAW_OPTIONS, plain.options))["wrap"] == 1.0
    assert dict(zip(LAW_OPTIONS, plain.options))["friction_force"] == 0.0


def test_repr_names_the_gains_the_step_and_the_compensation():
    assert repr(PID(-200.0, -20.0, -100.0)) == "PID(kp=-200.0, ki=-20.0, kd=-100.0, dt=0.001)"
    assert repr(PID(1, 2, 3, dt=0.01, friction_compensation=29.4)) == \
        "PID(kp=1.0, ki=2.0, kd=3.0, dt=0.01, friction_compensation=29.4)"


def test_last_info_is_a_live_copyable_view_of_five_floats():
    """``len`` 5, the repr of a read-only mapping, and a copy (deepcopy, pickle) whose view
    reads the copy's own state, not the original's."""
    import copy
    import pickle

    pid = PID(2.0, 0.0, 0.0)
    pid.update(0.25)
    info = pid.last_info
    assert len(info) == 5 and list(info) == ["error", "p", "i", "d", "u_unsat"]
    assert repr(info) == ("mappingproxy({'error': 0.25, 'p': 0.5, 'i': 0.0, 'd': 0.0, "
                          "'u_unsat': 0.5})")
    for twin in (copy.deepcopy(pid), pickle.loads(pickle.dumps(pid))):
        twin.update(1.0)
        assert twin.last_info["p"] == 2.0 and twin.last_info.values()[1] == 2.0
        assert pid.last_info["p"] == 0.5 and pid.last_info.values()[1] == 0.5


def test_the_configuration_properties():
    """What the PID was given, read back: the friction force, the kernels' filter value."""
    pid = PID(1.0, 0.0, 1.0, derivative_filter=30.0, friction_compensation=12.5)
    assert pid.friction_compensation == 12.5 and pid.kernel_filter == 30.0
    plain = PID(1.0, 0.0, 1.0)
    assert plain.friction_compensation == 0.0 and plain.kernel_filter == math.inf
    assert plain.derivative_filter is None and plain.derivative_on == "error"
    assert plain.anti_windup == "none" and plain.tracking_gain_is_default
    assert not make_pid(1.0, 1.0, 0.0, tracking_gain=1.0).tracking_gain_is_default
    assert plain.reads == ("theta",)
    assert make_pid(1.0, 0.0, 0.0, measured_index=0).reads == ("x",)


def test_the_first_call_finds_the_compiled_entry_once(monkeypatch):
    """The first call of any PID replaces the module's entry (``_first_sample``) by the
    compiled entry of ``_pid_sample`` for the types the call passes (a float time, a float64
    vector of any layout, the contiguous state): not the dispatcher (which would resolve the
    types on every call) and not itself again. Every later call, a strided state included,
    runs that entry and gives the hand-computed command."""
    import controllers.pid as pid_module

    monkeypatch.setattr(pid_module, "_pid_sample_entry", pid_module._first_sample)
    pid = PID(2.0, 1.0, 0.0, dt=0.1)
    assert pid(0.0, np.array([0.0, 0.0, 0.1, 0.0])) == pytest.approx(0.2 + 0.1 * 0.1,
                                                                      rel=1e-15)
    entry = pid_module._pid_sample_entry
    assert entry is not pid_module._first_sample and entry is not pid_module._pid_sample
    assert callable(entry)
    strided = np.array([0.0, 9.0, 0.0, 9.0, 0.3, 9.0, 0.0, 9.0])[::2]
    # e = 0.3: P = 0.6, I = 1.0 * (0.01 + 0.1 * 0.3) = 0.04
    assert pid(0.1, strided) == pytest.approx(0.6 + 0.04, rel=1e-15)
    assert pid_module._pid_sample_entry is entry


def test_update_compensates_coulomb_friction_with_the_cart_at_rest():
    """``update`` has no state to read the cart's speed from: it assumes the cart at rest,
    where Coulomb compensation breaks away in the wanted direction (u = F + c sign(F), c =
    mu (M+m) g = 29.4 N); were the cart taken to move forwards, -5 N would become
    -5 + 29.4. ``__call__`` reads the speed: moving forwards, the same F gets +c. The PID
    then reads x_dot as well as theta."""
    from dataclasses import replace

    from plant import PAPER

    coulomb = replace(PAPER, friction="coulomb")
    pid = PID(1.0, 0.0, 0.0, friction_compensation=coulomb)
    assert pid.update(-5.0) == pytest.approx(-5.0 - 29.4, rel=1e-14)
    assert pid.update(5.0) == pytest.approx(5.0 + 29.4, rel=1e-14)
    moving = PID(1.0, 0.0, 0.0, friction_compensation=coulomb)
    assert moving(0.0, state(theta=-0.5, x_dot=1.0)) == pytest.approx(-0.5 + 29.4, rel=1e-14)
    assert pid.reads == ("x_dot", "theta")
    assert PID(1.0, 0.0, 0.0, friction_compensation=29.4).reads == ("theta",)


@pytest.mark.parametrize("s, message", [
    (["0", "0", "0.1", "0"], r"^s must be a state vector of 4 real numbers, got an array of "
                             r"dtype <U3$"),
    ([0.0, "0", "0.1", "0"], r"^s must be a state vector of 4 real numbers"),
    ([0.0, 0.0, "0.1", "0"], r"^s must be a state vector of 4 real numbers"),
    ([0.0, 0.0, 0.1, "0"], r"^s must be a state vector of 4 real numbers"),
    ([True, False, True, False], r"^s must be a state vector of 4 real numbers, got an array "
                                 r"of dtype bool$"),
    (np.zeros(5), r"^s must be a state vector of shape \(4,\), got shape \(5,\)$"),
    (np.zeros(3), r"^s must be a state vector of shape \(4,\), got shape \(3,\)$"),
    (np.zeros((4, 1)), r"^s must be a state vector of shape \(4,\), got shape \(4, 1\)$"),
])
def test_the_calls_fast_path_takes_only_what_the_full_check_takes(s, message):
    """The fast path (a float64 vector of 4, or four floats of one class) must not accept
    what the full check refuses: strings that numpy would convert, booleans, float64
    vectors of another length."""
    with pytest.raises(ValueError, match=message):
        PID(2.0, 0.0, 0.0)(0.0, s)


def test_the_call_converts_other_dtypes_before_the_compiled_law():
    """A float32 or an integer vector is converted to float64 (the compiled entry reads
    float64): 2 * float32(0.1) and 2 * 1."""
    assert PID(2.0, 0.0, 0.0)(0.0, np.array([0, 0, 0.1, 0], dtype=np.float32)) == \
        2.0 * float(np.float32(0.1))
    assert PID(2.0, 0.0, 0.0)(0.0, np.array([0, 0, 1, 0])) == 2.0


def test_settings_must_be_a_pid_settings_and_degenerate_gains_track_with_zero():
    """A mapping of options is not a PIDSettings (named by its type); with Kp / Ki
    underflowing (Ti = 0) and no back-calculation the unused tracking gain is 0, not inf."""
    with pytest.raises(TypeError, match=r"^settings must be a PIDSettings, got dict$"):
        PID(1.0, 0.0, 0.0, settings={"wrap": False})
    assert PID(5e-324, 2.0, 0.0).tracking_gain == 0.0
    assert PID(5e-324, 2.0, 0.0).tracking_gain_is_default is True


def test_a_default_tracking_gain_beyond_the_bound_is_refused_naming_its_origin():
    """kp = 1, ki = 1e7, kd = 1e-7: Ti = Td = 1e-7, the default 1 / sqrt(Ti Td) = 1e7 1/s, far
    beyond 2 / dt = 2000: the refusal says the gain is the default and how to choose one;
    the degenerate gains' default (inf) is refused by the tracking gain's own name."""
    with pytest.raises(ValueError, match=(
            r"^tracking_gain must be < 2 / dt = 2000 1/s for back-calculation \(beyond it the "
            r"discrete anti-windup loop diverges\), got 10000000\.0 \(the default "
            r"1/sqrt\(Ti Td\) of these gains; give tracking_gain explicitly\)$")):
        make_pid(1.0, 1e7, 1e-7, output_limits=(-1, 1), anti_windup="back-calculation")
    with pytest.raises(ValueError, match=(
            r"^tracking_gain: the default 1/sqrt\(Ti Td\) of kp=5e-324, ki=2\.0 is infinite "
            r"\(Ti = kp/ki underflows to 0\); give tracking_gain explicitly, 0 <= "
            r"tracking_gain < 2 / dt = 2000 1/s$")):
        make_pid(5e-324, 2.0, 0.0, output_limits=(-1, 1), anti_windup="back-calculation")
    # the same gains with an explicit tracking gain inside the bound are a law: e = 1 for
    # one sample, I = e dt = 0.001, u = Kp e + Ki I = 5e-324 + 0.002, inside the limits
    pid = make_pid(5e-324, 2.0, 0.0, output_limits=(-1, 1), anti_windup="back-calculation",
                   tracking_gain=100.0)
    assert pid.update(1.0) == pytest.approx(0.002, rel=1e-12)


def test_limits_that_leave_no_room_for_the_compensation_are_refused():
    """Limits +-30 N and a 30 N dead zone leave the law the single value 0: refused (the
    law's range must be open); +-30.5 N leaves +-0.5 N."""
    with pytest.raises(ValueError, match=r"^output_limits \(-30\.0, 30\.0\) leave no room for "
                                         r"the friction_compensation force 30\.0 N$"):
        PID(1.0, 0.0, 0.0, output_limits=(-30, 30), friction_compensation=30.0)
    pid = PID(1.0, 0.0, 0.0, output_limits=(-30.5, 30.5), friction_compensation=30.0)
    assert pid.update(10.0) == 30.5


def test_a_zero_compensation_is_no_compensation():
    """friction_compensation=0 (or a plant without dry friction) changes nothing: no
    compensation in the repr, the plain kernel options, zero friction options."""
    from dataclasses import replace

    from controllers.pid import LAW_OPTIONS
    from plant import PAPER

    for spec in (0.0, replace(PAPER, friction="none")):
        pid = PID(1.0, 2.0, 3.0, friction_compensation=spec)
        assert repr(pid) == "PID(kp=1.0, ki=2.0, kd=3.0, dt=0.001)"
        assert pid.friction_compensation == 0.0
        assert pid.kernel_options()[0] == 0.001
        opts = dict(zip(LAW_OPTIONS, pid.compiled_law().options))
        assert (opts["friction_force"], opts["friction_model"], opts["stiction_velocity"]) == \
            (0.0, 0.0, 0.0)


def test_an_overflowing_command_from_a_finite_measurement_is_returned_not_refused():
    """P = 1e308 * 1e308 = inf and D = -1e308 * 1e308 / dt = -inf: the command is NaN from a
    finite measurement, which the harness stops on (the call does not raise), also after a
    call that was refused for a non-finite measurement."""
    pid = make_pid(1e308, 0.0, -1e308, wrap=False)
    assert math.isnan(pid(0.0, state(theta=1e308)))
    pid = make_pid(1e308, 0.0, -1e308, wrap=False)
    with pytest.raises(ValueError, match="measured state, must be finite"):
        pid(0.0, state(theta=math.nan))
    assert math.isnan(pid(0.0, state(theta=1e308)))


def test_pid_settings_store_their_checked_values_and_refuse_on_their_own():
    """A PIDSettings holds the checked, plain Python values (numpy scalars made float, int,
    bool), and refuses a negative tracking gain or an index beyond 3 itself, not only when a
    PID reads it."""
    s = PIDSettings(setpoint=np.int64(1), tracking_gain=np.float32(2.0),
                    measured_index=np.int64(0), wrap=np.bool_(True))
    assert [(type(v), v) for v in (s.setpoint, s.tracking_gain, s.measured_index, s.wrap)] == \
        [(float, 1.0), (float, 2.0), (int, 0), (bool, True)]
    with pytest.raises(ValueError, match=r"^tracking_gain must be >= 0\.0, got -1\.0$"):
        PIDSettings(tracking_gain=-1.0)
    with pytest.raises(ValueError, match=r"^measured_index must be an integer in 0\.\.3, got 4$"):
        PIDSettings(measured_index=4)


# Equivalent mutants of controllers/pid.py (no input tells them from the code):
# - (PID.__init__ checked setpoint, anti_windup, derivative_on, the tracking gain and wrap a
#   second time, after PIDSettings, and stored the settings unread: 22 equivalent mutants
#   of the table in docs/testing.md. Those second checks and the unread attribute are gone.)
# - PID.update: the fast path's ``type(error) is float and isfinite`` made always false: the
#   full check_real returns the same float. The Coulomb compensation's cart speed is pinned
#   (test_update_compensates_coulomb_friction_with_the_cart_at_rest); under the paper's rule
#   it is not read.
# - PID.__call__: the cheap checks for a sequence (length 4, unpacking, one class that is
#   float or numpy float) only choose between np.array(..., dtype=float) and the full check,
#   which give the same vector whenever both accept it; the mutants that would let the fast
#   path accept what the full check refuses are caught by
#   test_the_calls_fast_path_takes_only_what_the_full_check_takes. The np.array's dtype
#   (four floats of one class give float64 anyway; np.array without its object raises a
#   TypeError that sends the state to the full check) and the time passed to the law
#   (0.0 or 1.0 for a time that is not a float: the law does not read it).
# - _first_sample: the example arguments' values (0.0 for 1.0, np.zeros(8)[::2] for
#   np.zeros(9)[::3]) have the same numba types, so the same compiled entry is found; None
#   for the time compiles an entry whose unused time argument is not read.
# - PID.linear_loop: the ``dtype=float`` of the coefficient lists, whose entries are floats
#   (the gains and N are checked floats) so the arrays are float64 without it.
