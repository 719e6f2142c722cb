"""``Observed`` and ``LQG`` of :mod:`controllers.estimators.observed` against their
definitions written out here.

The composition is checked with recording stand-ins (an estimator and a controller that
log what they are handed), so the order of the calls and the remembered command are read
directly; the observer-based controller's matrices are the module's formulas computed here
with numpy (``(A - B K)(I - M C)``, ``(A - B K) M``, ``-K (I - M C)``, ``-K M``); the
estimator's slowest pole from python-control's ``dlqe`` on a zero-order hold computed with
``scipy.linalg.expm``; the refusals by their exact words.

Equivalent mutants of ``observed.py`` (mutmut 3.8.1), no input tells them from the code:

- ``_same_dt``'s ``max(abs(a), abs(b))`` made ``min(...)``: the two differ by a factor
  within ``1 + 1e-12`` wherever the test ``|a - b| <= 1e-12 max`` is close, so the tolerance
  moves by ``1e-24`` relative, below a float's resolution of ``|a - b|``.
- ``observer_controller``: ``np.asarray(v, dtype=float)`` made ``dtype=None`` or dropped:
  integer or float inputs give the same products (``np.eye`` makes every result float);
  ``n = A.shape[0]`` made ``A.shape[1]``: ``A`` is square.
- ``Observed.__init__``: ``self._u = 0.0`` made ``None`` or ``1.0``: the ``reset()`` that
  ends the constructor sets it to ``0.0``; ``self._dt = c_dt if c_dt is not None else
  e_dt`` made ``c_dt`` always: a controller without a sample time behind an estimator
  with one is refused above, so ``c_dt is None`` leaves ``e_dt`` None too.
"""
from __future__ import annotations

import math
from types import MappingProxyType

import control as ct
import numpy as np
import pytest

from controllers import LQG, LQR, ExtendedKalmanFilter, KalmanFilter, Observed
from controllers import friction, lqr, pid
from controllers.estimators import kalman
from controllers.estimators import observed as observed_module
from controllers.estimators.observed import (OBSERVED_MEMORY, observed_state_feedback_law,
                                             observer_controller)
from controllers.lqr import state_feedback_law
from plant import ENCODERS, PAPER, CartPole, Sensor

from .reference import linear_model, zoh

PLANT = CartPole(PAPER)
DT = 0.01
C_XTH = np.eye(4)[[0, 2]]




class Recorder:
    """An estimator that returns ``y`` doubled and logs ``(t, y, u_prev)``."""

    def __init__(self, dt=DT, reads=("x", "theta"), info=None):
        self.dt, self.reads, self.calls, self.resets = dt, list(reads), [], 0
        self.last_info = {"xhat[0]": 0.0} if info is None else info

    def reset(self):
        self.resets += 1

    def update(self, t, y, u_prev):
        self.calls.append((t, list(y), u_prev))
        self.last_info = {"xhat[0]": 2.0 * y[0], "shared": "estimator"}
        return 2.0 * np.asarray(y, dtype=float)


class Law:
    """A controller returning the commands given, one per call; logs ``(t, x_hat)``."""

    def __init__(self, commands, dt=DT):
        self.dt, self.commands, self.calls, self.resets = dt, list(commands), [], 0
        self.last_info = {}

    def reset(self):
        self.resets += 1

    def __call__(self, t, x):
        self.calls.append((t, np.array(x)))
        self.last_info = {"u": self.commands[len(self.calls) - 1], "shared": "controller"}
        return self.commands[len(self.calls) - 1]


# --- the sample times ------------------------------------------------------------------------
def test_same_dt_is_a_relative_tolerance_of_1e_12_and_none_fits_any():
    same = observed_module._same_dt
    assert observed_module._DT_RTOL == 1e-12
    assert same(None, 0.01) and same(0.01, None) and same(None, None)
    assert same(0.01, 0.01) and same(0.0, 0.0)           # equal values, even at zero
    assert same(0.01, 0.01 * (1 + 5e-13)) and same(0.01 * (1 + 5e-13), 0.01)
    assert not same(0.01, 0.01 * (1 + 3e-12)) and not same(0.01 * (1 + 3e-12), 0.01)
    assert not same(0.01, 0.02)
    assert same(-0.01, -0.01 * (1 + 5e-13))       # by magnitude
    assert not same(0.01, -0.01)


def test_the_sample_times_must_agree_in_words():
    with pytest.raises(ValueError) as info:
        Observed(Law([0.0], dt=0.02), Recorder(dt=0.01))
    assert str(info.value) == ("dt: the estimator's sample time (0.01 s) and the "
                               "controller's (0.02 s) must agree")
    with pytest.raises(ValueError) as info:
        Observed(Law([0.0], dt=None), Recorder(dt=0.01))
    assert str(info.value) == ("dt: the estimator's sample time (0.01 s) and the "
                               "controller's (None s) must agree")
    assert Observed(Law([0.0], dt=0.01), Recorder(dt=0.01 * (1 + 5e-13))).dt == 0.01
    assert Observed(Law([0.0], dt=0.02), Recorder(dt=None)).dt == 0.02
    assert Observed(Law([0.0], dt=None), Recorder(dt=None)).dt is None


class NoReset:
    dt = DT

    def __call__(self, t, x):
        return 0.0


class NotCallable:
    dt = DT
    __call__ = None

    def reset(self):
        pass


def test_what_is_not_a_controller_or_an_estimator_is_refused_by_type():
    for bad in (NoReset(), NotCallable(), object()):
        with pytest.raises(TypeError) as info:
            Observed(bad, Recorder())
        assert str(info.value) == ("controller must be a Controller (dt, reset(), "
                                   f"__call__(t, s)), got {type(bad).__name__}")

    def without(name):
        est = Recorder()
        if name in ("update", "reset"):
            setattr(est, name, None)            # present, not callable
        else:
            delattr(est, name)
        return est
    for name in ("update", "reset", "reads", "dt"):
        with pytest.raises(TypeError) as info:
            Observed(Law([0.0]), without(name))
        assert str(info.value) == ("estimator must be an Estimator (dt, reads, reset(), "
                                   "update(t, y, u_prev)), got Recorder")
    for missing in (NoUpdate(), NoEstimatorReset()):            # absent, not only None
        with pytest.raises(TypeError) as info:
            Observed(Law([0.0]), missing)
        assert str(info.value) == ("estimator must be an Estimator (dt, reads, reset(), "
                                   f"update(t, y, u_prev)), got {type(missing).__name__}")


class NoUpdate:
    dt, reads = DT, ("x", "theta")

    def reset(self):
        pass


class NoEstimatorReset:
    dt, reads = DT, ("x", "theta")

    def update(self, t, y, u_prev):
        return np.zeros(4)


class NoDt:
    """A controller without a ``dt`` attribute at all: continuous."""

    def reset(self):
        pass

    def __call__(self, t, x):
        return 0.0


def test_a_controller_without_dt_is_continuous():
    assert Observed(NoDt(), Recorder(dt=None)).dt is None
    with pytest.raises(ValueError) as info:
        Observed(NoDt(), Recorder(dt=0.01))
    assert str(info.value) == ("dt: the estimator's sample time (0.01 s) and the "
                               "controller's (None s) must agree")


# --- the composition -------------------------------------------------------------------------
def test_each_sample_updates_with_the_previous_command_then_calls_the_controller():
    est, law = Recorder(), Law([3.0, -2.5, math.nan, 1.0])
    obs = Observed(law, est)
    assert obs.controller is law and obs.estimator is est
    assert obs.reads == ("x", "theta") and type(obs.reads) is tuple
    y = [0.1, 0.0, 0.2, 0.0]
    out = [obs(k * DT, y) for k in range(4)]
    assert out[:2] == [3.0, -2.5] and math.isnan(out[2]) and out[3] == 1.0
    assert all(type(u) is float for u in out)
    # the command remembered: the previous one; a non-finite one is remembered as 0
    assert [c[2] for c in est.calls] == [0.0, 3.0, -2.5, 0.0]
    assert [c[0] for c in est.calls] == [0.0, DT, 2 * DT, 3 * DT]
    # the controller reads the estimate at the same time
    assert [c[0] for c in law.calls] == [0.0, DT, 2 * DT, 3 * DT]
    np.testing.assert_array_equal(law.calls[0][1], [0.2, 0.0, 0.4, 0.0])


def test_reset_resets_both_parts_and_forgets_the_command():
    est, law = Recorder(), Law([4.0, 5.0])
    obs = Observed(law, est)
    assert (est.resets, law.resets) == (1, 1)        # made reset
    obs(0.0, [0.0] * 4)
    obs.reset()
    assert (est.resets, law.resets) == (2, 2)
    obs(DT, [0.0] * 4)
    assert est.calls[-1][2] == 0.0


def test_last_info_merges_the_estimators_then_the_controllers_read_only():
    est, law = Recorder(info={}), Law([3.0])
    obs = Observed(law, est)
    assert dict(obs.last_info) == {}
    assert isinstance(obs.last_info, MappingProxyType)
    obs(0.0, [0.25, 0.0, 0.0, 0.0])
    assert dict(obs.last_info) == {"xhat[0]": 0.5, "u": 3.0, "shared": "controller"}
    with pytest.raises(TypeError):
        obs.last_info["u"] = 1.0                               # type: ignore[index]
    # a part whose last_info is empty or absent adds nothing and keeps what is there
    est.update = lambda t, y, u: np.zeros(4)
    est.last_info = {}
    law.commands.append(7.0)
    obs(DT, [0.0] * 4)
    assert obs.last_info["xhat[0]"] == 0.5 and obs.last_info["u"] == 7.0
    plain = Observed(Offer(None), Recorder(info={}))       # a controller without last_info
    plain(0.0, [0.25, 0.0, 0.0, 0.0])
    assert dict(plain.last_info) == {"xhat[0]": 0.5, "shared": "estimator"}


def test_the_repr_names_both_parts():
    law, est = LQR(PLANT, dt=DT), KalmanFilter(PLANT, ENCODERS, DT)
    assert repr(Observed(law, est)) == f"Observed({law!r}, {est!r})"


# --- the observer-based controller -----------------------------------------------------------
def test_observer_controller_is_the_filter_form_written_out():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 1))
    C, M, K = C_XTH, rng.normal(size=(4, 2)), rng.normal(size=(1, 4))
    ss = observer_controller(A, B, C, M, K, 0.05, ["x", "theta"])
    abk, imc = A - B @ K, np.eye(4) - M @ C
    np.testing.assert_allclose(ss.A, abk @ imc, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ss.B, abk @ M, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ss.C, -K @ imc, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ss.D, -K @ M, rtol=1e-14, atol=1e-14)
    assert ss.dt == 0.05
    assert ss.state_labels == ["xi[0]", "xi[1]", "xi[2]", "xi[3]"]
    assert ss.input_labels == ["x", "theta"] and ss.output_labels == ["u"]
    assert ss.name == "observer_controller"
    default = observer_controller(A.tolist(), B.tolist(), C, M, K[0].tolist(), 0.05)
    assert default.input_labels == ["y[0]", "y[1]"]
    np.testing.assert_allclose(default.D, -K @ M, rtol=1e-14, atol=1e-14)


def test_the_lqg_loop_is_the_observer_controller_on_the_kalman_filter():
    A, B = linear_model(PAPER)
    Ad, Bd = zoh(A, B, DT)
    lqg = LQG(PLANT)
    kf = lqg.estimator
    loop = lqg.linear_loop()
    K, M = np.asarray(lqg.K), np.asarray(kf.M)
    abk, imc = Ad - Bd @ K, np.eye(4) - M @ C_XTH
    np.testing.assert_allclose(loop.controller.A, abk @ imc, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(loop.controller.B, abk @ M, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(loop.controller.C, -K @ imc, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(loop.controller.D, -K @ M, rtol=1e-8, atol=1e-8)
    assert loop.controller.input_labels == ["x", "theta"]
    assert loop.measured_index == (0, 2)
    np.testing.assert_array_equal(loop.s_ref, np.zeros(4))
    assert loop.dt == DT and type(loop.dt) is float
    assert loop.controller.dt == DT                       # a discrete controller
    L = ct.dlqe(Ad, Bd, C_XTH, kf.QN, kf.RN)[0]
    slow = np.max(np.abs(np.linalg.eigvals(Ad - L @ C_XTH)))
    assert loop.label == f"LQG(dt=0.01, encoders, estimator max|z|={slow:.4g})"
    fc = LQG(PLANT, friction_compensation=True).linear_loop()
    assert fc.label == f"LQG(dt=0.01, encoders, fc, estimator max|z|={slow:.4g})"


def test_the_observed_loop_is_labelled_by_both_parts():
    law, kf = LQR(PLANT, dt=DT), KalmanFilter(PLANT, ENCODERS, DT)
    loop = Observed(law, kf).linear_loop()
    assert loop.label == f"{law.linear_loop().label} + {kf.label}"


class Unlabelled:
    """A KF without its label: the loop names the outputs it reads."""

    def __init__(self, kf):
        self.kf, self.dt, self.reads = kf, kf.dt, kf.reads

    def reset(self):
        self.kf.reset()

    def update(self, t, y, u_prev):
        return self.kf.update(t, y, u_prev)

    def linear_estimator(self):
        return self.kf.linear_estimator()


def test_an_unlabelled_estimators_loop_names_its_outputs():
    law = LQR(PLANT, dt=DT)
    loop = Observed(law, Unlabelled(KalmanFilter(PLANT, ENCODERS, DT))).linear_loop()
    assert loop.label == f"{law.linear_loop().label} + estimator(x, theta)"


class Offer:
    """A controller offering a given linear loop (and the estimator's dt)."""

    def __init__(self, loop, dt=DT):
        self._loop, self.dt = loop, dt

    def reset(self):
        pass

    def __call__(self, t, x):
        return 0.0

    def linear_loop(self):
        return self._loop


def test_a_loop_the_observer_cannot_take_is_refused_in_words():
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    lqr_loop = LQR(PLANT, dt=DT).linear_loop()

    def words(ctrl, est=kf, **kw):
        with pytest.raises(ValueError) as info:
            Observed(ctrl, est).linear_loop(**kw)
        return str(info.value)
    assert words(LQR(PLANT, dt=DT), derivative_filter=0.01) == \
        "derivative_filter applies to a PID controller only"
    needs = ("controller, estimator: a linear loop needs a linear controller (linear_loop()) "
             "and a linear estimator (linear_estimator(), e.g. KalmanFilter)")
    assert words(LQR(PLANT, dt=DT), ExtendedKalmanFilter(PLANT, ENCODERS, DT)) == needs
    assert words(Law([0.0])) == needs
    static = ("controller: the observed loop takes a static state feedback (an LQR without "
              "integral action)")
    assert words(LQR(PLANT, dt=DT, integral_action=True)) == static
    assert words(Offer(kf.linear_estimator())) == static
    cont = LQR(PLANT).linear_loop()
    assert words(Offer(cont)) == ("dt: the state feedback must be a discrete design at the "
                                  "estimator's sample time 0.01 s, got None")
    other = LQR(PLANT, dt=0.02).linear_loop()
    assert words(Offer(other)) == ("dt: the state feedback must be a discrete design at the "
                                   "estimator's sample time 0.01 s, got 0.02")
    shifted = LQR(PLANT, dt=DT, s_ref=[0.1, 0.0, 0.0, 0.0])
    assert words(shifted) == ("s_ref: the controller's reference and the estimator's "
                              "operating point must be the same")
    # within 1e-12 of the operating point: the same
    from dataclasses import replace
    near = replace(lqr_loop, s_ref=np.array([5e-13, 0.0, 0.0, 0.0]))
    assert Observed(Offer(near), kf).linear_loop().measured_index == (0, 2)
    far = replace(lqr_loop, s_ref=np.array([2e-12, 0.0, 0.0, 0.0]))
    assert words(Offer(far)).startswith("s_ref:")
    # the tolerance is absolute, also away from the origin: 1e-9 m off at x = 0.3 m differs
    kf_off = KalmanFilter(PLANT, ENCODERS, DT, s_eq=[0.3, 0.0, 0.0, 0.0])
    off = replace(lqr_loop, s_ref=np.array([0.3 + 1e-9, 0.0, 0.0, 0.0]))
    assert words(Offer(off), kf_off).startswith("s_ref:")
    on = replace(lqr_loop, s_ref=np.array([0.3, 0.0, 0.0, 0.0]))
    assert Observed(Offer(on), kf_off).linear_loop().measured_index == (0, 2)
    with pytest.raises(ValueError) as info:
        LQG(PLANT).linear_loop(derivative_filter=0.01)
    assert str(info.value) == "derivative_filter applies to a PID controller only"


# --- the compiled law ------------------------------------------------------------------------
def test_the_compiled_law_is_the_filter_step_then_the_state_feedback():
    law, kf = LQR(PLANT, dt=DT), KalmanFilter(PLANT, ENCODERS, DT)
    compiled = Observed(law, kf).compiled_law()
    inner = law.compiled_law()
    assert compiled.law is observed_state_feedback_law
    np.testing.assert_array_equal(compiled.gains, inner.gains)
    np.testing.assert_array_equal(compiled.options, [*kf.step_options, *inner.options])
    assert compiled.memory_size == len(OBSERVED_MEMORY) == 6
    assert compiled.sample_time == DT
    assert compiled.sources == (observed_module.__file__, kalman.__file__, lqr.__file__,
                                pid.__file__, friction.__file__)
    # one call by hand: the KF's first update from the measurement, then u = -K x_hat
    y = np.array([0.01, 0.0, 0.02, 0.0])
    u, mem = compiled.law(0.0, *y, compiled.gains, compiled.options, (0.0,) * 6)
    xhat = kf.update(0.0, np.array([0.01, np.nan, 0.02, np.nan]), 0.0)
    assert u == pytest.approx(float(-(law.K @ xhat)[0]), rel=1e-12)
    np.testing.assert_allclose(mem[:4], xhat, rtol=1e-12, atol=1e-15)
    assert mem[4] == u and mem[5] == 1.0
    assert inner.law is state_feedback_law


class NoLaw(Offer):
    def compiled_law(self):
        return None


class OtherLaw(Offer):
    """The LQR's compiled law with another function in its place."""

    def compiled_law(self):
        from dataclasses import replace
        return replace(LQR(PLANT, dt=DT).compiled_law(), law=observed_state_feedback_law)


def test_no_compiled_law_without_both_parts_compiled():
    kf = KalmanFilter(PLANT, ENCODERS, DT)
    loop = LQR(PLANT, dt=DT).linear_loop()
    assert Observed(LQR(PLANT, dt=DT), ExtendedKalmanFilter(PLANT)).compiled_law() is None
    assert Observed(Offer(loop), kf).compiled_law() is None          # no compiled_law
    assert Observed(NoLaw(loop), kf).compiled_law() is None          # it offers None
    assert Observed(LQR(PLANT, dt=DT, integral_action=True), kf).compiled_law() is None
    assert Observed(LQR(PLANT, dt=DT), KalmanFilter(PLANT, x0=[0.1, 0, 0, 0])) \
        .compiled_law() is None
    other = OtherLaw(loop)                                           # not the state feedback
    assert other.compiled_law().law is not state_feedback_law
    assert Observed(other, kf).compiled_law() is None


# --- LQG ---------------------------------------------------------------------------------------
def test_lqg_is_the_lqr_behind_the_kalman_filter():
    lqg = LQG(PLANT, QN=4.0, friction_compensation=True)
    law = LQR(PLANT, dt=DT, friction_compensation=True)
    kf = KalmanFilter(PLANT, ENCODERS, DT, 4.0)
    np.testing.assert_array_equal(lqg.K, law.K)
    np.testing.assert_array_equal(lqg.L, kf.L)
    np.testing.assert_array_equal(lqg.M, kf.M)
    assert lqg.sensor is lqg.estimator.sensor and lqg.sensor.outputs == ("x", "theta")
    assert lqg.friction_compensation is True and LQG(PLANT).friction_compensation is False
    assert lqg.dt == DT and lqg.reads == ("x", "theta")
    np.testing.assert_allclose(lqg.closed_loop_poles,
                               np.concatenate([law.closed_loop_poles, kf.poles]),
                               rtol=1e-12)
    assert repr(lqg) == (f"LQG(dt=0.01, reads=('x', 'theta'), "
                         f"K={np.round(law.K, 4).tolist()}, friction_compensation=True)")
    assert repr(LQG(PLANT)) == (f"LQG(dt=0.01, reads=('x', 'theta'), "
                                f"K={np.round(LQR(PLANT, dt=DT).K, 4).tolist()})")


def test_lqg_passes_its_weights_and_reference_on():
    Q, R = np.diag([1.0, 2.0, 3.0, 4.0]), 0.5
    lqg = LQG(PLANT, None, 0.02, Q, R, RN=np.diag([1e-4, 1e-4]))
    np.testing.assert_array_equal(lqg.K, LQR(PLANT, Q, R, dt=0.02).K)
    np.testing.assert_array_equal(lqg.estimator.RN, np.diag([1e-4, 1e-4]))
    assert lqg.dt == 0.02
    ref = [0.3, 0.0, 0.0, 0.0]
    shifted = LQG(PLANT, s_ref=ref)
    np.testing.assert_array_equal(shifted.estimator.linear_estimator().s_eq, ref)
    np.testing.assert_array_equal(shifted.linear_loop().s_ref, ref)


def test_lqg_reads_the_sensor_it_is_given():
    sensor = Sensor(("x", "x_dot", "theta"), resolution=(1e-4, 1e-3, 2 * math.pi / 4096))
    lqg = LQG(PLANT, sensor)
    kf = KalmanFilter(PLANT, sensor, DT)
    assert lqg.reads == ("x", "x_dot", "theta")
    np.testing.assert_array_equal(lqg.M, kf.M)
    assert lqg.linear_loop().measured_index == (0, 1, 2)


def test_lqg_refuses_in_words():
    with pytest.raises(ValueError) as info:
        LQG(PLANT, dt=None)
    assert str(info.value) == "dt must be a sample time > 0 (s): the Kalman filter is discrete"
    with pytest.raises(TypeError, match="plant"):
        LQG(PAPER)
