"""plant.Sensor: validation, quantisation, the NaN layout, noise, presets, and the loop.

Reference values are computed here by hand (the nearest whole count, the seeded normal draws
of numpy's generator, the published encoder figures), never read off the sensor itself.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from analysis import simulate
from controllers import PID
from plant import ENCODERS, FULL_STATE, PAPER, CartPole, Sensor
from plant.sensors import noise_sensor
from plant.sensors import (CART_ENCODER_RESOLUTION, PRESET_SENSORS, ROD_ENCODER_RESOLUTION,
                           STATE_NAMES, missing_outputs, sensor_from)

S = np.array([0.123456789, -0.5, 0.0123456789, 2.5])


# -- validation -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    (dict(outputs=("x", "phi"), states=STATE_NAMES), "outputs"),
    (dict(outputs=("theta", "x")), "outputs"),            # not in state order
    (dict(outputs=("x", "x")), "outputs"),
    (dict(outputs=()), "outputs"),
    (dict(resolution=-1e-3), "resolution"),
    (dict(resolution=math.nan), "resolution"),
    (dict(resolution=math.inf), "resolution"),
    (dict(outputs=("x", "theta"), resolution=(1e-3, -1e-3)), "resolution[theta]"),
    (dict(outputs=("x", "theta"), resolution=(1e-3, 1e-3, 1e-3)), "resolution"),
    (dict(noise_std=-0.1), "noise_std"),
    (dict(noise_std=math.nan), "noise_std"),
    (dict(bias=math.nan), "bias"),
    (dict(delay=-1.0), "delay"),
    (dict(delay=math.nan), "delay"),
])
def test_a_bad_sensor_is_a_value_error_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        Sensor(**kwargs)


def test_outputs_of_another_plant_are_checked_when_the_sensor_meets_its_plant():
    """("x", "phi") names no cart-pole state: the sensor is made (it may measure another
    plant), and meeting the cart-pole is a ValueError naming the output and the states."""
    sensor = Sensor(outputs=("x", "phi"))
    with pytest.raises(ValueError, match=r"phi are not states of the .* x, x_dot, theta, "
                                         r"theta_dot"):
        sensor.on(CartPole(PAPER))
    with pytest.raises(ValueError, match=r"sensor\.on\(plant\)"):
        sensor.measure(0.0, S)
    with pytest.raises(ValueError, match="phi"):
        simulate(CartPole(PAPER), PID(-200.0, 0.0, 0.0), [0.0, 0.0, 0.1, 0.0], 0.01,
                 sensor=sensor)


@pytest.mark.parametrize("kwargs", [dict(outputs="theta"), dict(outputs=3),
                                    dict(resolution="0.1"), dict(name=3)])
def test_a_sensor_of_the_wrong_type_is_a_type_error(kwargs):
    with pytest.raises(TypeError):
        Sensor(**kwargs)


def test_sensor_is_frozen_and_hashable():
    with pytest.raises(AttributeError):
        ENCODERS.delay = 1.0
    assert hash(ENCODERS) == hash(Sensor(outputs=["x", "theta"],
                                         resolution=ENCODERS.resolution, name="encoders"))


# -- what it measures -------------------------------------------------------------------------
def test_quantisation_to_the_resolution_and_the_nan_layout():
    q = (1e-3, 0.01)
    y = Sensor(outputs=("x", "theta"), resolution=q).measure(0.0, S)
    assert y.shape == (4,)
    assert np.isnan(y[1]) and np.isnan(y[3])
    assert y[0] == pytest.approx(0.123, abs=1e-15)       # nearest whole count, by hand
    assert y[2] == pytest.approx(0.01, abs=1e-15)
    # every value is a whole number of counts, within half a count of the truth
    rng = np.random.default_rng(0)
    sens = Sensor(outputs=("x", "x_dot", "theta", "theta_dot"), resolution=(1e-3, 0, 2e-3, 0))
    for s in rng.uniform(-3, 3, (200, 4)):
        y = sens.measure(0.0, s)
        for i, qi in ((0, 1e-3), (2, 2e-3)):
            assert abs(y[i] - s[i]) <= qi / 2 + 1e-15
            assert abs(y[i] / qi - round(y[i] / qi)) < 1e-9
        assert y[1] == s[1] and y[3] == s[3]             # resolution 0: exact


def test_bias_then_quantisation():
    before = S.copy()
    y = Sensor(outputs=("theta",), resolution=0.01, bias=0.004).measure(0.0, S)
    Sensor(bias=0.1, resolution=0.1).measure(0.0, S)
    np.testing.assert_array_equal(S, before)             # the true state is never written
    assert y[2] == pytest.approx(0.02, abs=1e-15)        # 0.0123 + 0.004 = 0.0163 -> 0.02
    assert np.isnan(y[[0, 1, 3]]).all()


def test_noise_is_seeded_and_draws_four_normals_per_call():
    sens = Sensor(noise_std=(0.0, 0.1, 0.2, 0.0))
    rng, ref = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(3):
        y = sens.measure(0.0, S, rng)
        n = ref.standard_normal(4)
        np.testing.assert_array_equal(y, S + np.array([0.0, 0.1, 0.2, 0.0]) * n)
    with pytest.raises(ValueError, match="rng"):
        sens.measure(0.0, S)


def test_full_state_returns_the_state_itself():
    assert FULL_STATE.exact and FULL_STATE.passthrough and not FULL_STATE.noisy
    assert FULL_STATE.measure(0.0, S) is S
    delayed = Sensor(delay=0.01)
    assert delayed.passthrough and not delayed.exact     # the delay is the harness's part


def test_encoder_resolutions_are_the_ip02s():
    """Quanser's published figures: 22.7485 um and 0.0015 rad per count (4096 counts)."""
    assert CART_ENCODER_RESOLUTION == pytest.approx(22.7485e-6, rel=1e-5)
    assert ROD_ENCODER_RESOLUTION == pytest.approx(0.00153398, rel=1e-5)
    assert ENCODERS.outputs == ("x", "theta") and ENCODERS.resolution == (
        CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION)
    assert missing_outputs(STATE_NAMES, ENCODERS) == ("x_dot", "theta_dot")


def test_mapping_round_trip_and_presets():
    sens = Sensor(outputs=("x", "theta"), resolution=(1e-4, 2e-3), noise_std=(0.0, 1e-3),
                  bias=(0.0, -1e-3), delay=0.002, name="rig")
    assert Sensor.from_mapping(sens.to_dict()) == sens
    assert sensor_from("encoders") is ENCODERS and sensor_from("full_state") is FULL_STATE
    assert sensor_from("Full-State") is FULL_STATE
    assert set(PRESET_SENSORS) == {"encoders", "full_state"}
    assert sensor_from(None) is None and sensor_from(sens) is sens
    with pytest.raises(ValueError, match="encoders"):
        sensor_from("camera")
    with pytest.raises(ValueError, match="unknown key 'gain'"):
        Sensor.from_mapping({"outputs": ["theta"], "gain": 2})
    with pytest.raises(ValueError, match="resolution"):
        sensor_from({"resolution": -1})


# -- in the loop ------------------------------------------------------------------------------
class Seen:
    """Records the measurements it is handed; reads only theta."""

    reads = ("theta",)
    dt = None

    def __init__(self):
        self.seen = []

    def reset(self):
        self.seen = []

    def __call__(self, t, y):
        self.seen.append(np.array(y))
        return -200.0 * y[2]


def test_noise_in_the_loop_is_identical_to_noise_sensor():
    a, b = Seen(), Seen()
    ta = simulate(CartPole(PAPER), a, [0, 0, 0.1, 0], 0.5, sensor=noise_sensor(0.01), seed=3)
    tb = simulate(CartPole(PAPER), b, [0, 0, 0.1, 0], 0.5, sensor=Sensor(noise_std=0.01),
                  seed=3)
    np.testing.assert_array_equal(ta.s, tb.s)
    np.testing.assert_array_equal(np.array(a.seen), np.array(b.seen))
    # and the draws are numpy's generator seeded with 3, 4 per sample, on the true state
    rng = np.random.default_rng(3)
    for k, y in enumerate(b.seen[:50]):
        np.testing.assert_array_equal(y, tb.s[k] + np.full(4, 0.01) * rng.standard_normal(4))


def test_delay_is_honoured():
    c = Seen()
    tr = simulate(CartPole(PAPER), c, [0, 0, 0.1, 0], 0.1,
                  sensor=Sensor(outputs=("theta",), delay=0.0049))     # 5 steps
    for k, y in enumerate(c.seen):
        assert y[2] == tr.s[max(k - 5, 0), 2]


def test_full_state_sensor_is_bit_identical_to_no_sensor():
    pid = lambda: PID(-308.08, -63.55, -94.96)  # noqa: E731
    a = simulate(CartPole(PAPER), pid(), [0, 0, math.pi / 4, 0], 2.0)
    b = simulate(CartPole(PAPER), pid(), [0, 0, math.pi / 4, 0], 2.0, sensor=FULL_STATE)
    assert a.s.tobytes() == b.s.tobytes() and a.u.tobytes() == b.u.tobytes()
    for key in a.info:
        assert a.info[key].tobytes() == b.info[key].tobytes()


def test_pid_runs_from_encoders_and_sees_whole_counts():
    pid = PID(-308.08, -63.55, -94.96)
    tr = simulate(CartPole(PAPER), pid, [0, 0, math.pi / 4, 0], 2.0, sensor=ENCODERS)
    assert tr.completed
    q = ROD_ENCODER_RESOLUTION
    err = tr.info["error"]                  # the angle the PID saw, one per step (dt = 1 ms)
    assert np.all(np.abs(err / q - np.round(err / q)) < 1e-6)
    # its derivative moves in whole counts per sample: Kd * n q / dt
    d = tr.info["d"][1:]
    n = d / (-94.96 * q / 1e-3)
    assert np.all(np.abs(n - np.round(n)) < 1e-6)


@pytest.mark.parametrize("q", [5e-324, 1e-200, 9.9e-151])
def test_a_resolution_too_fine_to_divide_by_is_refused(q):
    # |y| / q must stay finite for every state the toolkit accepts (up to 1e150)
    with pytest.raises(ValueError, match=r"resolution\[x\] must be 0 \(none\) or at least"):
        Sensor(outputs=("x", "theta"), resolution=q)
    s = Sensor(outputs=("x",), resolution=1e-150)
    y = s.measure(0.0, np.array([1e150, 0.0, 0.0, 0.0]))
    assert np.isfinite(y[0]) and y[0] == pytest.approx(1e150, rel=1e-15)
