"""Bad input fails early with a ValueError (TypeError for a wrong kind of object) naming the
parameter; a hypothesis test throws random good and bad inputs at the constructors and the
harness, judging each input with validity rules written here from the documented ranges."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from analysis import (BatchSettings, Trajectory, simulate, simulate_feedback_batch,
                      simulate_pid_batch)
from controllers import PID
from plant import PAPER, CartPole, Loop, PlantParams, Sensor, preset

PLANT = CartPole(PAPER)
GOOD_S0 = [0.0, 0.0, 0.1, 0.0]


class Untouchable:
    """A controller that must never be used: validation has to fail first."""

    dt = None
    last_info = {}

    def reset(self):
        raise AssertionError("the harness started work before validating its arguments")

    def __call__(self, t, s):
        raise AssertionError("the harness started work before validating its arguments")


def names_in(message: str, names) -> bool:
    return any(re.search(rf"(?<![A-Za-z_]){re.escape(n)}(?![A-Za-z_])", message) for n in names)


# -- simulate -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    (dict(t_final=0.0), "t_final"), (dict(t_final=-1.0), "t_final"),
    (dict(t_final=math.nan), "t_final"), (dict(t_final=math.inf), "t_final"),
    (dict(dt=0.0), "dt"), (dict(dt=-1e-3), "dt"), (dict(dt=math.nan), "dt"),
    (dict(dt=math.inf), "dt"), (dict(dt=2.0, t_final=1.0), "dt"),
    (dict(s0=[0.0, 0.0, 0.1]), "s0"), (dict(s0=np.zeros((4, 1))), "s0"),
    (dict(s0=np.zeros((2, 4))), "s0"), (dict(s0=[0, 0, math.nan, 0]), "s0"),
    (dict(s0=[0, math.inf, 0, 0]), "s0"), (dict(s0=["a", 0, 0, 0]), "s0"), (dict(s0=None), "s0"),
    (dict(integrator="rk45"), "integrator"), (dict(integrator=None), "integrator"),
    (dict(integrator="RK4"), "integrator"),
    (dict(theta_limit=0.0), "theta_limit"), (dict(theta_limit=-1.0), "theta_limit"),
    (dict(theta_limit=math.nan), "theta_limit"),
    (dict(sensor=Sensor(delay=20.0), dt=1e-6), "sensor.delay"),
    (dict(seed=-1), "seed"), (dict(seed="abc"), "seed"),
])
def test_simulate_rejects_bad_input_before_work(kwargs, name):
    args = dict(plant=PLANT, controller=Untouchable(), s0=GOOD_S0, t_final=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError) as exc:
        _with_loop(args)
        simulate(**args)
    assert names_in(str(exc.value), [name]), str(exc.value)


@pytest.mark.parametrize("kwargs, name", [
    (dict(noise_std=-0.1), "noise_std"), (dict(noise_std=math.nan), "noise_std"),
    (dict(noise_std=[0.1, 0.1]), "noise_std"), (dict(noise_std=np.zeros((2, 4))), "noise_std"),
    (dict(noise_std="loud"), "noise_std"),
    (dict(delay=-1e-3), "delay"), (dict(delay=math.nan), "delay"),
])
def test_the_sensor_of_a_simulation_rejects_bad_noise_and_delay(kwargs, name):
    with pytest.raises((ValueError, TypeError)) as exc:
        simulate(PLANT, Untouchable(), GOOD_S0, 0.01, sensor=Sensor(**kwargs))
    assert names_in(str(exc.value), [name]), str(exc.value)


@pytest.mark.parametrize("kwargs, name", [
    (dict(plant=PAPER), "plant"), (dict(controller=lambda t, s: 0.0), "controller"),
    (dict(disturbance=3.0), "disturbance"), (dict(loop="fast"), "loop"),
    (dict(sensor="encoders"), "sensor"),
])
def test_simulate_rejects_wrong_kinds_of_object(kwargs, name):
    args = dict(plant=PLANT, controller=Untouchable(), s0=GOOD_S0, t_final=0.01)
    args.update(kwargs)
    with pytest.raises(TypeError, match=name):
        _with_loop(args)
        simulate(**args)


def _with_loop(args):
    """Move the loop's stages among ``args`` into ``args["loop"]`` (a Loop checks them)."""
    stages = {k: args.pop(k) for k in ("compute_delay", "disturbance", "theta_limit")
              if k in args}
    if stages:
        args["loop"] = Loop(**stages)


def test_controller_with_bad_dt():
    class BadDt(Untouchable):
        dt = 0.0
    with pytest.raises(ValueError, match="dt"):
        simulate(PLANT, BadDt(), GOOD_S0, 0.01)


# -- the fused paths ----------------------------------------------------------------------------
def _batch_call(fn, args):
    """``fn(**args)`` with the batch settings among ``args`` in a :class:`BatchSettings`."""
    fields = {k: args.pop(k) for k in ("integrator", "theta_limit", "record", "parallel")
              if k in args}
    return fn(**args, settings=BatchSettings(**fields))


@pytest.mark.parametrize("kwargs, name", [
    (dict(gains=[-200.0, math.nan, -100.0]), "gains"), (dict(gains=[1.0, math.inf, 0]), "gains"),
    (dict(gains=[1.0, 2.0]), "gains"), (dict(gains=[]), "gains"), (dict(gains="abc"), "gains"),
    (dict(gains=[[1, 2, 3], [4, 5]]), "gains"), (dict(gains=np.zeros((2, 2, 3))), "gains"),
    (dict(s0=[0, 0, 0]), "s0"), (dict(s0=[0, 0, "x", 0]), "s0"), (dict(s0=[0, math.nan, 0, 0]), "s0"),
    (dict(t_final=0.0), "t_final"), (dict(t_final=math.nan), "t_final"), (dict(dt=0.0), "dt"),
    (dict(dt=-1.0), "dt"), (dict(integrator="midpoint"), "integrator"),
    (dict(theta_limit=-1.0), "theta_limit"),
    (dict(gains=np.ones((2, 3)), s0=np.zeros((3, 4))), "rows"),
])
def test_pid_batch_rejects_bad_input(kwargs, name):
    args = dict(plant=PLANT, gains=[-200.0, -20.0, -100.0], s0=GOOD_S0, t_final=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError) as exc:
        _batch_call(simulate_pid_batch, args)
    assert names_in(str(exc.value), [name]), str(exc.value)


def test_pid_batch_wrong_kinds():
    with pytest.raises(TypeError, match="pid"):
        simulate_pid_batch(PLANT, [1, 0, 0], GOOD_S0, 0.01, pid="PID")
    with pytest.raises(TypeError, match="plant"):
        simulate_pid_batch(PAPER, [1, 0, 0], GOOD_S0, 0.01)
    with pytest.raises(ValueError, match="dt"):       # template sample time not a multiple
        simulate_pid_batch(PLANT, [1, 0, 0], GOOD_S0, 0.01, pid=PID(0, 0, 0, dt=0.0015))


@pytest.mark.parametrize("kwargs, name", [
    (dict(K=[1.0, 2.0, 3.0]), "K"), (dict(K=[1, 2, math.nan, 4]), "K"), (dict(K="abcd"), "K"),
    (dict(s_ref=[0, 0]), "s_ref"), (dict(s_ref=[0, math.inf, 0, 0]), "s_ref"),
    (dict(u_ref=math.nan), "u_ref"), (dict(u_ref=math.inf), "u_ref"),
    (dict(controller_dt=0.0), "dt"), (dict(controller_dt=0.0015), "dt"),
    (dict(t_final=-1.0), "t_final"),
])
def test_feedback_batch_rejects_bad_input(kwargs, name):
    args = dict(plant=PLANT, K=[1.0, 2.0, 3.0, 4.0], s0=GOOD_S0, t_final=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError) as exc:
        _batch_call(simulate_feedback_batch, args)
    assert names_in(str(exc.value), [name]), str(exc.value)


# -- constructors -------------------------------------------------------------------------------
def test_unknown_names():
    with pytest.raises(ValueError, match="preset"):
        preset("nope")
    with pytest.raises(ValueError, match="friction"):
        PlantParams(friction="dry")
    with pytest.raises(ValueError, match="integrator"):
        simulate(PLANT, Untouchable(), GOOD_S0, 0.01, integrator="leapfrog")


@pytest.mark.parametrize("field", ["M", "m", "l"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_non_positive_or_non_finite_masses_and_length(field, bad):
    with pytest.raises(ValueError) as exc:
        PlantParams(**{field: bad})
    assert names_in(str(exc.value), [field])


@pytest.mark.parametrize("gain", ["kp", "ki", "kd"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_gains(gain, bad):
    args = dict(kp=1.0, ki=1.0, kd=1.0)
    args[gain] = bad
    with pytest.raises(ValueError) as exc:
        PID(**args)
    assert names_in(str(exc.value), [gain])


# -- hypothesis: random good and bad inputs ----------------------------------------------------
BAD_NUMBERS = [math.nan, math.inf, -math.inf, 0.0, -1.0, -1e-9]


@st.composite
def mostly(draw, good, bad, p_good=0.85):
    """``good`` with probability ``p_good``, else ``bad``."""
    return draw(good) if draw(st.floats(0.0, 1.0)) < p_good else draw(bad)


def number(low, high):
    """Mostly good values in [low, high], sometimes a bad number or a wrong type."""
    return mostly(st.floats(low, high),
                  st.one_of(st.sampled_from(BAD_NUMBERS), st.sampled_from(["1.0", None])))


def is_real(v):
    return isinstance(v, float) and not isinstance(v, bool)


def positive(v):
    return is_real(v) and math.isfinite(v) and v > 0


def non_negative(v):
    return is_real(v) and math.isfinite(v) and v >= 0


def finite(v):
    return is_real(v) and math.isfinite(v)


def check_outcome(what, call, bad_names):
    """Either the call succeeds (and nothing was bad) or it fails naming one bad parameter."""
    try:
        result = call()
    except (ValueError, TypeError) as exc:
        assert bad_names, f"valid input rejected: {exc}"
        assert names_in(str(exc), bad_names), f"{exc!r} names none of {sorted(bad_names)}"
        event(f"{what}: rejected")
        return None
    assert not bad_names, f"invalid {sorted(bad_names)} accepted"
    event(f"{what}: accepted")
    return result


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    M=number(0.05, 20.0), m=number(0.05, 20.0), l=number(0.05, 3.0), J=number(0.0, 1.0),
    b=number(0.0, 2.0), mu=number(0.0, 0.5),
    friction=mostly(st.sampled_from(["none", "paper", "coulomb"]), st.sampled_from(["dry", ""])),
    kp=number(-500.0, 500.0), ki=number(-100.0, 100.0), kd=number(-200.0, 200.0),
    sample=mostly(st.sampled_from([1, 2, 3]), st.just(-1)),
    dt=mostly(st.sampled_from([1e-3, 2e-3, 5e-3]), st.sampled_from(BAD_NUMBERS)),
    t_final=mostly(st.floats(0.004, 0.05), st.sampled_from(BAD_NUMBERS)),
    s0=mostly(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
              st.one_of(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
                        st.just([0.0, math.nan, 0.0, 0.0]))),
    integrator=mostly(st.sampled_from(["paper", "euler", "semi-implicit", "rk4"]),
                      st.just("rk45")),
)
def test_random_inputs(M, m, l, J, b, mu, friction, kp, ki, kd, sample, dt, t_final, s0,
                       integrator):
    # -- the plant
    bad = {n for n, v in dict(M=M, m=m, l=l).items() if not positive(v)}
    bad |= {n for n, v in dict(J=J, b=b, mu=mu).items() if not non_negative(v)}
    if friction not in ("none", "paper", "coulomb"):
        bad.add("friction")
    params = check_outcome("PlantParams", lambda: PlantParams(M=M, m=m, l=l, J=J, b=b, mu=mu,
                                               friction=friction), bad)
    if params is None:
        params = PAPER
    # -- the controller: its sample time a whole multiple of the plant step (or a bad value)
    pid_dt = sample * dt if positive(dt) else dt
    bad = {n for n, v in dict(kp=kp, ki=ki, kd=kd).items() if not finite(v)}
    if not positive(pid_dt):
        bad.add("dt")
    pid = check_outcome("PID", lambda: PID(kp, ki, kd, dt=pid_dt), bad)
    if pid is None:
        pid = PID(-200.0, -20.0, -100.0, dt=dt if positive(dt) else 1e-3)
    # -- the rollout
    bad = set()
    if not positive(t_final):
        bad.add("t_final")
    if not positive(dt):
        bad.add("dt")
    elif positive(t_final) and dt > t_final:
        bad |= {"dt", "t_final"}
    elif not math.isclose(pid.dt / dt, round(pid.dt / dt)):
        bad.add("dt")
    if len(s0) != 4 or not all(math.isfinite(v) for v in s0):
        bad.add("s0")
    if integrator not in ("paper", "euler", "semi-implicit", "rk4"):
        bad.add("integrator")
    tr = check_outcome("simulate", lambda: simulate(CartPole(params), pid, s0, t_final, dt=dt,
                                        integrator=integrator), bad)
    if tr is not None:
        assert isinstance(tr, Trajectory)
        n = tr.u.size
        assert tr.t.shape == (n + 1,) and tr.s.shape == (n + 1, 4)
        assert n == math.ceil(t_final / dt - 1e-9) or not tr.completed
        assert isinstance(tr.completed, bool) and tr.message
        assert np.all(np.isfinite(tr.s))
        assert np.all(np.abs(tr.u) <= params.force_limit)
