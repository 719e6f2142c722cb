"""Scenario: validation of every field, TOML round trip, error messages naming key and file,
the disturbance force, and the shipped standard suite."""
import math
import pickle
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from analysis import simulate
from analysis.scenarios.scenario import DEFAULT_S0, Scenario, load_scenarios
from plant.disturbances import Disturbance, DisturbanceForce
from plant.sensors import noise_sensor
from controllers import PID
from plant import CTMS, PAPER, CartPole, Loop

SUITE = Path(__file__).resolve().parent.parent / "analysis" / "scenarios" / "suite"


def full_scenario():
    return Scenario(name="everything", description="all fields set", preset="paper",
                    params={"m": 6.5, "mu": 0.6, "friction": "coulomb"},
                    model_params={"m": 5.0}, s0=(0.1, -0.2, 0.3, 0.4), t_final=2.5, dt=0.002,
                    integrator="rk4", controller_dt=0.01, noise_std=(0.001, 0.0, 0.002, 0.0),
                    noise_seed=7, delay=0.004,
                    disturbances=[Disturbance("impulse", 0.5, 3.0, 0.1),
                                  {"kind": "step", "time": 1.0, "magnitude": -2.0},
                                  {"kind": "pulse", "time": 1.5, "magnitude": 4.0,
                                   "duration": 0.25}],
                    track=3.0, theta_limit=1.2)


def test_toml_round_trip_of_every_field():
    sc = full_scenario()
    text = sc.to_toml()
    back = Scenario.from_mapping(tomllib.loads(text), source="mem.toml")
    assert back == sc
    assert back.to_toml() == text
    for f in fields(Scenario):
        assert getattr(back, f.name) == getattr(sc, f.name), f.name
    # defaults round-trip too (None fields are omitted from the TOML)
    assert Scenario.from_mapping(tomllib.loads(Scenario().to_toml())) == Scenario()
    # and the object survives pickling (worker processes)
    assert pickle.loads(pickle.dumps(sc)) == sc


def test_strings_with_quotes_and_newlines_round_trip():
    sc = Scenario(name='a "quoted" name', description="two\nlines \\ and a tab\t")
    assert Scenario.from_mapping(tomllib.loads(sc.to_toml())) == sc


def test_plants_and_mismatch():
    sc = full_scenario()
    assert sc.plant().params.m == 6.5 and sc.plant().params.mu == 0.6
    assert sc.plant().params.friction == "coulomb"
    assert sc.controller_plant().params.m == 5.0
    assert sc.controller_plant().params.mu == 0.6         # on top of the simulated plant
    assert sc.mismatch
    plain = Scenario(preset="ctms")
    assert plain.plant().params == CTMS and not plain.mismatch
    assert plain.initial_state() == DEFAULT_S0


def test_shorthands_theta0_and_flat_plant_parameters():
    sc = Scenario.from_mapping({"name": "x", "theta0": 0.5, "m": 6.0, "params": {"mu": 0.2}})
    assert sc.s0 == (0.0, 0.0, 0.5, 0.0)
    assert dict(sc.params) == {"m": 6.0, "mu": 0.2}
    with pytest.raises(ValueError, match="theta0"):
        Scenario.from_mapping({"theta0": 0.5, "s0": [0, 0, 0.5, 0]})
    with pytest.raises(ValueError, match="'m'|m:"):
        Scenario.from_mapping({"m": 6.0, "params": {"m": 5.0}})


def test_overrides_are_read_only():
    sc = full_scenario()
    with pytest.raises(TypeError):
        sc.params["m"] = 1.0
    with pytest.raises(AttributeError):
        sc.t_final = 3.0


@pytest.mark.parametrize("key,value", [
    ("name", 3), ("description", None), ("preset", "mars"), ("params", {"mass": 1.0}),
    ("params", {"m": -1.0}), ("params", [1.0]), ("model_params", {"l": 0.0}),
    ("model_params", {"friction": "sticky"}), ("s0", (0.0, 0.0, 0.1)),
    ("s0", (0.0, 0.0, math.nan, 0.0)), ("t_final", 0.0), ("t_final", "long"),
    ("dt", -1e-3), ("dt", 100.0), ("integrator", "leapfrog"), ("controller_dt", 0.0015),
    ("controller_dt", -0.01), ("noise_std", -0.1), ("noise_std", (0.1, 0.1)),
    ("noise_std", "loud"), ("noise_seed", -1), ("noise_seed", 1.5), ("noise_seed", True),
    ("delay", -0.01), ("delay", math.inf), ("disturbances", {"kind": "impulse"}),
    ("disturbances", [{"kind": "kick", "time": 1.0, "magnitude": 1.0}]),
    ("disturbances", [{"kind": "pulse", "time": 1.0, "magnitude": 1.0}]),
    ("disturbances", [{"kind": "step", "time": 1.0, "magnitude": 1.0, "duration": 1.0}]),
    ("disturbances", [{"kind": "impulse", "time": 99.0, "magnitude": 1.0}]),
    ("disturbances", [{"kind": "impulse", "time": -1.0, "magnitude": 1.0}]),
    ("disturbances", [{"kind": "impulse", "time": 1.0, "magnitude": math.nan}]),
    ("disturbances", [{"kind": "impulse", "time": 1.0, "magnitude": 1.0, "force": 2}]),
    ("track", 0.0), ("track", -3.0), ("theta_limit", 0.0),
])
def test_every_field_is_validated(key, value):
    with pytest.raises(ValueError, match=key):
        Scenario(**{key: value})


def test_unknown_key_and_bad_value_name_key_and_file(tmp_path):
    bad_key = tmp_path / "bad_key.toml"
    bad_key.write_text('name = "a"\nt_final = 5.0\ncolour = "red"\n')
    with pytest.raises(ValueError, match=r"bad_key\.toml.*'colour'"):
        load_scenarios(bad_key)
    bad_value = tmp_path / "bad_value.toml"
    bad_value.write_text('[[scenario]]\nname = "ok"\n\n[[scenario]]\nname = "b"\n'
                         't_final = -5.0\n')
    with pytest.raises(ValueError, match=r"bad_value\.toml.*t_final"):
        load_scenarios(bad_value)
    nested = tmp_path / "nested.toml"
    nested.write_text('name = "c"\n[[disturbances]]\nkind = "impulse"\ntime = 1.0\n'
                      'magnitude = 2.0\nwhen = 3\n')
    with pytest.raises(ValueError, match=r"nested\.toml.*disturbances\[0\].*'when'"):
        load_scenarios(nested)
    beside = tmp_path / "beside.toml"
    beside.write_text('t_final = 3.0\n[[scenario]]\nname = "d"\n')
    with pytest.raises(ValueError, match=r"beside\.toml.*'t_final'"):
        load_scenarios(beside)
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    with pytest.raises(ValueError, match=r"broken\.toml"):
        load_scenarios(broken)


def test_folder_is_read_sorted_and_names_are_unique(tmp_path):
    (tmp_path / "b.toml").write_text('name = "second"\n')
    (tmp_path / "a.toml").write_text('[[scenario]]\nname = "first"\n[[scenario]]\n'
                                     'name = "first-b"\n')
    (tmp_path / "notes.txt").write_text("ignored")
    assert [s.name for s in load_scenarios(tmp_path)] == ["first", "first-b", "second"]
    (tmp_path / "u.toml").write_text('[[scenario]]\nm = 4.0\n[[scenario]]\nm = 6.0\n')
    assert [s.params["m"] for s in load_scenarios(tmp_path / "u.toml")] == [4.0, 6.0]
    (tmp_path / "c.toml").write_text('name = "second"\n')
    with pytest.raises(ValueError, match=r"c\.toml.*'second'"):
        load_scenarios(tmp_path)
    with pytest.raises(ValueError, match="no such"):
        load_scenarios(tmp_path / "missing.toml")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no .toml"):
        load_scenarios(tmp_path / "empty")


def test_disturbance_force_delivers_exact_impulse_and_pulse():
    dt = 1e-3
    force = DisturbanceForce([Disturbance("impulse", 0.5, 3.0, 0.1),
                              Disturbance("pulse", 1.0, 4.0, 0.25),
                              Disturbance("step", 1.5, -2.0)], dt)
    t = np.arange(2000) * dt
    f = np.array([force(tk) for tk in t])
    impulse = f[(t >= 0.5 - 1e-12) & (t < 0.6 - 1e-9)]
    assert impulse.size == 100 and np.sum(impulse) * dt == pytest.approx(3.0, rel=1e-12)
    assert np.sum(f[(t >= 1.0 - 1e-12) & (t < 1.25 - 1e-9)]) * dt == pytest.approx(1.0)
    assert np.all(f[t >= 1.5 - 1e-12] == -2.0)
    assert np.all(f[t < 0.5 - 1e-12] == 0.0)
    # a zero-length impulse acts over one plant step with the same momentum
    one = DisturbanceForce([Disturbance("impulse", 0.0, 3.0)], dt)
    assert one(0.0) == pytest.approx(3000.0) and one(dt) == 0.0


def test_scenario_simulate_applies_every_setting():
    sc = Scenario(preset="paper", s0=(0.0, 0.0, 0.1, 0.0), t_final=1.0, controller_dt=0.005,
                  noise_std=0.001, noise_seed=3, delay=0.002,
                  disturbances=[{"kind": "pulse", "time": 0.2, "magnitude": 50.0,
                                 "duration": 0.1}])
    pid = PID(-200.0, -20.0, -100.0, dt=0.005)
    got = sc.simulate(pid)
    want = simulate(CartPole(PAPER), PID(-200.0, -20.0, -100.0, dt=0.005), sc.s0, 1.0, sensor=noise_sensor(0.001, 0.002), seed=3,
                    loop=Loop(disturbance=sc.disturbance()))
    assert np.array_equal(got.s, want.s)
    assert np.sum(got.info["disturbance"]) * sc.dt == pytest.approx(5.0)


def test_shipped_suite_loads_and_covers_the_issue():
    suite = {s.name: s for s in load_scenarios(SUITE)}
    assert len(suite) == 14          # the eleven of the issue but "100 Hz" (the comparison's
    #                                  own rate now), three sensor/compute ones and "track
    #                                  limit active"
    assert suite["encoders"].sensor.outputs == ("x", "theta")
    assert suite["encoders"].s0[2] == pytest.approx(0.3)
    assert suite["encoders + noise"].sensor.noise_std == (0.0005, 0.002)
    assert suite["encoders + noise"].noise_seed is not None
    # a stated latency, the same for every controller: no verdict of the suite reads the
    # wall clock (a "measured" one would depend on the machine's load)
    assert suite["compute delay"].compute_delay == pytest.approx(0.005)
    assert all(sc.compute_delay != "measured" for sc in suite.values())
    assert all(suite[n].noisy for n in ("encoders", "encoders + noise", "compute delay"))
    paper = suite["paper"]
    assert paper.s0 == (0.0, 0.0, math.pi / 4, 0.0) and paper.t_final == 15.0
    assert paper.integrator == "paper" and paper.preset == "paper" and not paper.params
    assert suite["theta0=pi/6"].s0[2] == pytest.approx(math.pi / 6)
    assert suite["push"].disturbances[0].kind == "impulse"
    assert any(v > 0 for v in suite["sensor noise"].noise_std)
    assert suite["sensor noise"].noise_seed is not None
    # one controller rate per scenario: 100 Hz, or the 20 Hz scenario's 50 ms
    assert {n: sc.controller_dt for n, sc in suite.items() if sc.controller_dt != 0.01} == {
        "20 Hz": 0.05}
    assert "same for every controller" in suite["compute delay"].description
    mm = suite["model mismatch"]
    assert mm.plant().params.m == pytest.approx(1.3 * PAPER.m)
    assert mm.plant().params.mu == pytest.approx(2 * PAPER.mu)
    assert mm.controller_plant().params == PAPER
    assert suite["3 m track"].track == 3.0
    assert suite["swing-up"].s0[2] == pytest.approx(math.pi) and suite["swing-up"].t_final == 20
    assert suite["swing-up"].theta_limit is None
    assert suite["CTMS"].preset == "ctms" and suite["Gym plant"].preset == "gym"
    # one actuator limit per scenario, for every controller: CTMS gets a documented 10 N
    assert suite["CTMS"].plant().params.force_limit == 10.0
    assert all(math.isfinite(sc.plant().params.force_limit) for sc in suite.values())
    # every scenario judges the cart (+-5 m by default); only paper keeps the rod-only rule
    assert suite["paper"].track == math.inf and "criterion" in suite["paper"].description
    assert all(sc.track == 5.0 for n, sc in suite.items()
               if n not in ("paper", "3 m track", "Gym plant", "track limit active"))
    active = suite["track limit active"]
    assert active.track == 3.0 and active.s0[0] == -1.5
    for sc in suite.values():
        assert len(sc.description) > 60, sc.name           # each says why
        assert replace(sc) == sc


def test_suite_is_package_data():
    text = (SUITE.parent.parent.parent / "pyproject.toml").read_text()
    cfg = tomllib.loads(text)["tool"]["setuptools"]
    assert "scenarios/suite/*.toml" in cfg["package-data"]["analysis"]


# -- the sensor key ---------------------------------------------------------------------------
def test_sensor_by_preset_name_and_inline_table_round_trip():
    from plant import ENCODERS, FULL_STATE, Sensor

    enc = Scenario.from_mapping(tomllib.loads('name = "enc"\ntheta0 = 0.3\n'
                                              'sensor = "encoders"\n'))
    assert enc.sensor is ENCODERS
    assert Scenario(sensor="full_state").sensor is FULL_STATE
    table = tomllib.loads('sensor = {outputs = ["x", "theta"], resolution = [1e-4, 2e-3], '
                          'noise_std = [0, 1e-3], bias = [0, 0.01], delay = 0.002}')
    sc = Scenario.from_mapping(table)
    assert sc.sensor == Sensor(outputs=("x", "theta"), resolution=(1e-4, 2e-3),
                               noise_std=(0.0, 1e-3), bias=(0.0, 0.01), delay=0.002)
    for s in (enc, sc):
        text = s.to_toml()
        back = Scenario.from_mapping(tomllib.loads(text))
        assert back == s and back.to_toml() == text
        assert pickle.loads(pickle.dumps(s)) == s and hash(back) == hash(s)


@pytest.mark.parametrize("table, match", [
    ({"sensor": "camera"}, "sensor must be one of"),
    ({"sensor": {"outputs": ["x", "phi"]}}, "sensor: outputs: unknown output 'phi'"),
    ({"sensor": {"resolution": -1.0}}, "sensor: resolution"),
    ({"sensor": {"gain": 1.0}}, "sensor: unknown key 'gain'"),
    ({"sensor": 3}, "sensor"),
    ({"sensor": "encoders", "noise_std": 0.01}, "sensor: give the noise"),
    ({"sensor": "encoders", "delay": 0.01}, "sensor: give the noise"),
])
def test_bad_sensor_keys_name_the_sensor(table, match):
    with pytest.raises(ValueError, match=match):
        Scenario.from_mapping(table, source="s.toml")


def test_scenario_runs_its_sensor():
    from plant import ENCODERS

    sc = Scenario(sensor="encoders", s0=(0.0, 0.0, 0.2, 0.0), t_final=0.5)
    pid = PID(-308.08, -63.55, -94.96)
    tr = sc.simulate(pid)
    ref = simulate(sc.plant(), PID(-308.08, -63.55, -94.96), sc.initial_state(), 0.5,
                   sensor=ENCODERS)
    np.testing.assert_array_equal(tr.s, ref.s)
    assert tr.meta["sensor"] == "encoders"
    q = ENCODERS.resolution[1]
    assert np.all(np.abs(tr.info["error"] / q - np.round(tr.info["error"] / q)) < 1e-6)


# -- a plant file as the preset ------------------------------------------------------------
def test_preset_may_name_a_plant_file_relative_to_the_scenario_file(tmp_path):
    from plant import PlantParams

    rig = PlantParams(M=6.5, m=3.5, l=0.8, b=1.5, mu=0.22, friction="paper",
                      force_limit=500.0, name="rig")
    (tmp_path / "plants").mkdir()
    rig.to_toml(tmp_path / "plants" / "rig.toml")
    (tmp_path / "s.toml").write_text(
        'name = "on rig"\npreset = "plants/rig.toml"\ntheta0 = 0.1\n[params]\nm = 4.0\n'
        '[model_params]\nl = 0.9\n')
    sc, = load_scenarios(tmp_path / "s.toml")
    assert sc.plant().params == replace(rig, m=4.0)
    assert sc.plant().params.name == "rig-modified"
    assert sc.controller_plant().params == replace(rig, m=4.0, l=0.9)
    assert pickle.loads(pickle.dumps(sc)) == sc
    back = Scenario.from_mapping(tomllib.loads(sc.to_toml()))
    assert back.plant().params == sc.plant().params
    with pytest.raises(ValueError, match="no such plant file"):
        Scenario(name="x", preset=str(tmp_path / "none.toml"))
    with pytest.raises(ValueError, match=r"or a plant file \(\*.toml\)"):
        Scenario(name="x", preset="rig.json")


def test_on_plant_moves_only_the_default_preset(tmp_path):
    from analysis.scenarios.scenario import on_plant

    rig = replace(PAPER, M=7.0, l=0.7, name="rig")
    path = rig.to_toml(tmp_path / "rig.toml")
    suite = (Scenario(name="a"), Scenario(name="b", params={"m": 6.0}),
             Scenario(name="c", preset="ctms"))
    a, b, c = on_plant(suite, path)
    assert a.plant().params == rig and a.controller_plant().params == rig
    assert b.plant().params == replace(rig, m=6.0)
    assert c == suite[2] and c.plant().params == CTMS
    with pytest.raises(ValueError, match="no such plant file"):
        on_plant(suite, tmp_path / "missing.toml")


def test_an_unlimited_track_and_noisy_measurements_are_part_of_the_experiment():
    """A sweep's experiment is a Scenario too: inf is an unlimited track (None as well), and
    ``noisy`` says whether the fused kernel (no sensor noise or delay) can run it."""
    sc = Scenario(name="free", track=math.inf)
    assert sc.track == math.inf and Scenario.from_mapping(tomllib.loads(sc.to_toml())) == sc
    assert not sc.noisy
    assert Scenario(noise_std=1e-3).noisy and Scenario(delay=0.002).noisy
    assert not Scenario(noise_std=(0.0, 0.0, 0.0, 0.0)).noisy


def test_encoders_on_a_mechanism_are_its_own_and_round_trip():
    """``sensor = "encoders"`` on a mechanism is that plant's encoders (every coordinate,
    quantised, no velocity), written back as the preset's name; on the cart-pole it stays
    plant.ENCODERS."""
    from plant import ENCODERS, Sensor
    from plant.mechanisms import furuta

    sc = Scenario.from_mapping({"name": "e", "plant": "furuta", "s0": {"theta": 0.1},
                                "t_final": 1.0, "sensor": "encoders"})
    assert sc.sensor == Sensor.encoders(furuta())
    assert sc.sensor.outputs == ("phi", "theta")
    assert 'sensor = "encoders"' in sc.to_toml()
    assert Scenario.from_mapping(tomllib.loads(sc.to_toml())) == sc
    cart = Scenario.from_mapping({"name": "c", "t_final": 1.0, "sensor": "encoders"})
    assert cart.sensor == ENCODERS and 'sensor = "encoders"' in cart.to_toml()
