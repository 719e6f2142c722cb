"""The comparison on any mechanism: a scenario names its plant, the verdict and the metrics
read every named coordinate, the line-up runs what applies and says why the rest does not."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from analysis.evaluation.coordinates import CART_POLE, Coordinates, coordinates_of
from analysis.evaluation.metrics import (WEIGHTINGS, compute_metrics, coordinate_metrics,
                                         cost_weights, quadratic_cost, time_to_balance)
from analysis.evaluation.trajectory import Trajectory
from analysis.evaluation.verdict import success
from analysis.scenarios.scenario import Scenario
from plant import PAPER, CartPole, Sensor
from plant.mechanisms import acrobot, double_cart_pole, furuta

DT = 0.01


def run(states, u=None, completed=True, dt=DT):
    """A hand-made trajectory of the given states (one row per sample)."""
    s = np.asarray(states, dtype=float)
    n = s.shape[0] - 1
    return Trajectory(t=np.arange(n + 1) * dt, s=s, u=np.zeros(n) if u is None else u,
                      completed=completed, dt=dt)


def held(state, n=300):
    """``n + 1`` samples of one state (3 s at 10 ms)."""
    return np.tile(np.asarray(state, dtype=float), (n + 1, 1))


# -- the scenario names its plant ------------------------------------------------------------
def test_a_scenario_names_a_library_mechanism_with_parameter_overrides():
    table = {"name": "b", "plant": "double_cart_pole", "s0": {"theta1": 0.1, "theta2": -0.1},
             "t_final": 2.0, "params": {"m2": 0.8}, "model_params": {"m2": 0.75}}
    sc = Scenario.from_mapping(table)
    assert sc.mechanism == "double_cart_pole" and sc.integrator == "rk4"
    assert sc.s0 == (0.0, 0.0, 0.1, 0.0, -0.1, 0.0)
    assert sc.noise_std == (0.0,) * 6
    assert sc.plant().params.m2 == 0.8 and sc.plant().params.m1 == 0.5   # library default
    assert sc.controller_plant().params.m2 == 0.75 and sc.mismatch
    back = Scenario.from_mapping(tomllib.loads(sc.to_toml()))
    assert back == sc and 'plant = "double_cart_pole"' in sc.to_toml()
    # a named entry of s0 is absolute; the others sit at the target (acrobot: theta1 = pi)
    ac = Scenario(mechanism="acrobot", s0={"theta2": 0.05})
    assert ac.s0 == (math.pi, 0.0, 0.05, 0.0)


def test_the_cart_pole_presets_keep_their_defaults():
    sc = Scenario()
    assert sc.mechanism is None and sc.integrator == "paper"
    assert sc.noise_std == (0.0,) * 4 and isinstance(sc.plant(), CartPole)
    assert "plant" not in sc.to_dict()


@pytest.mark.parametrize("table,key", [
    ({"plant": "triple_pendulum", "s0": [0.0]}, "plant: unknown plant 'triple_pendulum'"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "params": {"m": 1.0}},
     "params: unknown parameter 'm' of furuta; allowed Mr, Lr, Mp, Lp, Dr, Dp, g"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "model_params": {"Lq": 1.0}},
     "model_params: unknown parameter 'Lq'"),
    ({"plant": "furuta", "s0": [0, 0, 0, 0], "params": {"Mp": -1.0}}, "params: "),
    ({"plant": "furuta"}, "s0: a scenario on 'furuta' needs its initial state"),
    ({"plant": "furuta", "s0": [0, 0, 0]}, r"s0 must have shape \(4,\)"),
    ({"plant": "furuta", "s0": {"x": 0.1}}, "s0: unknown state 'x' of furuta"),
    ({"plant": "furuta", "s0": [0, 0, 0.1, 0], "integrator": "paper"},
     "integrator: 'paper' is the cart-pole's own scheme"),
    ({"plant": "furuta", "theta0": 0.1}, "theta0: the cart-pole's shorthand"),
    ({"plant": "furuta", "preset": "ctms", "s0": [0, 0, 0, 0]},
     "plant: give either a cart-pole preset"),
    ({"plant": "no_such_module:f", "s0": [0.0]}, "^plant spec 'no_such_module:f': no module"),
    ({"plant": "math:pi", "s0": [0.0]}, "^plant spec 'math:pi' names a float, not a function"),
    ({"plant": "bad spec", "s0": [0.0]}, "^plant: unknown plant 'bad spec'"),
    ({"plant": "builtins:dict", "s0": [0.0]}, "plant: builtins:dict returned a dict, not a plant"),
    ({"plant": "double_cart_pole", "s0": [0.0] * 6, "noise_std": [0.1] * 5},
     "noise_std must be one number or 6 numbers"),
])
def test_a_bad_plant_or_override_is_a_value_error_naming_the_key(table, key):
    with pytest.raises(ValueError, match=key):
        Scenario.from_mapping(table)


def test_a_users_function_names_the_plant(tmp_path, monkeypatch):
    (tmp_path / "my_rig.py").write_text(
        "from plant.mechanisms import furuta\n"
        "def heavy():\n    return furuta().with_params(Mp=0.03)\n")
    monkeypatch.chdir(tmp_path)
    sc = Scenario(mechanism="my_rig:heavy", s0=[0.0, 0.0, 0.05, 0.0])
    assert sc.plant().params.Mp == 0.03 and sc.plant().name == "furuta"


# -- the verdict on named coordinates --------------------------------------------------------
def test_coordinates_of_every_plant():
    assert coordinates_of(CartPole(PAPER)) is CART_POLE
    dp = coordinates_of(double_cart_pole())
    assert (dp.angles, dp.positions, dp.actuated, dp.settles) == (
        ("theta1", "theta2"), ("x",), "x", True)
    ac = coordinates_of(acrobot())
    assert ac.target == (math.pi, 0.0, 0.0, 0.0) and not ac.positions and not ac.settles
    assert ac.label("theta1") == "theta1 - 3.142" and ac.label("theta2") == "theta2"
    with pytest.raises(TypeError, match="plant protocol"):
        coordinates_of(PAPER)
    with pytest.raises(ValueError, match="angles: 'phi'"):
        Coordinates("p", ("x", "x_dot"), ("phi",), (), "x", (0.0, 0.0))


def test_every_angle_must_be_near_its_target_and_the_worst_is_named():
    c = coordinates_of(double_cart_pole())
    assert success(run(held([0.0, 0.0, 0.004, 0.0, -0.009, 0.0])), 5.0,
                   coordinates=c) == (True, "balanced")
    v = success(run(held([0.0, 0.0, 0.004, 0.0, -0.02, 0.0])), 5.0, coordinates=c)
    assert not v.ok and v.reason == ("not balanced: max |theta2| = 0.02 rad in the last 1 s "
                                     "(needs < 0.01)")
    # only the closing second counts: a link far off before it is not judged
    s = held([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    s[:150, 2] = 0.5
    assert success(run(s), 5.0, coordinates=c).ok


def test_angles_are_judged_wrapped_against_a_target_of_pi():
    c = coordinates_of(acrobot())
    up = held([math.pi + 0.005, 0.0, -0.005, 0.0])
    assert success(run(up), coordinates=c).ok
    turned = up + np.array([2 * math.pi, 0.0, -2 * math.pi, 0.0])    # one turn each
    assert success(run(turned), coordinates=c).ok
    hanging = held([0.0, 0.0, 0.0, 0.0])
    v = success(run(hanging), coordinates=c)
    assert not v.ok and "max |theta1 - 3.142| = 3.142 rad" in v.reason


def test_positions_stay_on_the_track_and_the_actuated_one_settles():
    c = coordinates_of(double_cart_pole())
    s = held([0.0] * 6)
    s[100, 0] = -5.5
    v = success(run(s), 5.0, coordinates=c)
    assert not v.ok and v.reason == "left the track: max |x| = 5.5 m > 5 m"
    assert success(run(s), math.inf, coordinates=c).ok        # an unlimited track
    creep = held([0.0] * 6)
    creep[:, 0] = 0.02 * np.arange(creep.shape[0]) * DT         # 2 cm/s to the end
    v = success(run(creep), 5.0, coordinates=c)
    assert not v.ok and v.reason.startswith("x not settled: 0.02 m/s (needs < 0.01)")


def test_a_mechanism_without_positions_is_judged_on_its_angles_alone():
    c = coordinates_of(furuta())
    # the arm (phi, actuated) spinning at 5 rad/s: no track, no settling test for an angle,
    # but phi itself must be near its target
    s = held([0.0] * 4)
    s[:, 0] = 0.003 * np.sin(np.arange(s.shape[0]))
    assert success(run(s), 5.0, coordinates=c).ok
    s[-50:, 0] = 0.2
    v = success(run(s), 5.0, coordinates=c)
    assert not v.ok and v.reason.startswith("not balanced: max |phi| = 0.2 rad")
    diverged = run(held([0.0] * 4, 10), completed=False)
    assert success(diverged, coordinates=c) == (False, "")


def test_the_generic_rule_on_the_cart_poles_coordinates_is_the_cart_poles_rule():
    """The cart-pole's runs go through its own rule (bit-exact); the generic one, read on the
    same coordinates, reaches the same verdicts for the same reasons (its words name the
    actuated coordinate, x, where the cart-pole's say cart)."""
    from analysis.evaluation.verdict import Criterion, _success_on

    assert coordinates_of(CartPole(PAPER)) is CART_POLE
    rng = np.random.default_rng(4)
    verdicts = set()
    for k in range(40):
        s = held([0.0] * 4, 200) + rng.normal(0, [0.5, 0.1, 0.0, 0.1], (201, 4))
        s[:, 2] = rng.uniform(-1, 1, 201) * rng.choice([0.005, 0.012])
        s[:, 0] += rng.choice([0.0, 0.3]) * rng.normal() * np.arange(201) * DT   # drifting
        s[rng.integers(201), 0] = rng.choice([0.0, 3.5])
        tr = run(s)
        for track in (3.0, math.inf):
            own = success(tr, track)
            generic = _success_on(tr, Criterion(track=track), CART_POLE)
            assert own.ok == generic.ok
            if "limit cycle" not in own.reason:
                assert generic.reason == own.reason.replace("cart not", "x not")
            verdicts.add(own.ok)
    assert verdicts == {True, False}


# -- the metrics per named coordinate ---------------------------------------------------------
def test_coordinate_metrics_by_hand():
    c = coordinates_of(acrobot())
    s = held([math.pi + 0.1, 0.0, -0.2, 0.0], 100)
    s[0] = [math.pi, 0.0, 0.0, 0.0]                 # s0 is not measured (the paper's rule)
    m = {cm.name: cm for cm in coordinate_metrics(run(s), c)}
    assert list(m) == ["theta1", "theta2"]
    assert m["theta1"].rms == pytest.approx(0.1, rel=1e-12)
    assert m["theta1"].iae == pytest.approx(0.1 * 100 * DT, rel=1e-12)
    assert m["theta2"].final == pytest.approx(-0.2) and m["theta2"].max_abs == pytest.approx(0.2)
    assert m["theta2"].kind == "angle" and m["theta1"].tail_max_abs == pytest.approx(0.1)


def test_the_cart_poles_theta_metrics_are_the_papers():
    rng = np.random.default_rng(1)
    s = rng.normal(0, 0.05, (501, 4))
    tr = run(s, u=rng.normal(0, 10, 500))
    by = {cm.name: cm for cm in coordinate_metrics(tr, CART_POLE)}
    m = compute_metrics(tr)
    assert by["theta"].rms == m.rmse and by["theta"].iae == m.iae
    assert by["x"].max_abs == m.max_cart_excursion


def test_the_cost_weights_follow_the_cart_poles_rule():
    assert cost_weights(CART_POLE, 500.0) == WEIGHTINGS["common"]
    assert cost_weights(CART_POLE, 10.0, "cart x10") == WEIGHTINGS["cart x10"]
    dp = coordinates_of(double_cart_pole())
    q, r = cost_weights(dp, 100.0)
    assert q == (1.0, 1.0, 100.0, 1.0, 100.0, 1.0) and r == pytest.approx(0.0025, rel=1e-12)
    assert cost_weights(dp, math.inf, "cart x10") == ((10.0, 10.0, 100.0, 1.0, 100.0, 1.0),
                                                     1e-4)
    assert cost_weights(dp, 100.0, "force x10")[1] == pytest.approx(0.025)
    ac = coordinates_of(acrobot())
    tr = run(held([math.pi + 0.1, 0.0, 0.0, 0.2], 100))
    # on the deviation from the target: 100 * 0.1^2 + 1 * 0.2^2 per second, for 1 s
    assert quadratic_cost(tr, *cost_weights(ac, math.inf), coordinates=ac) == \
        pytest.approx(1.0 + 0.04, rel=1e-12)
    assert time_to_balance(tr, coordinates=ac) == math.inf
    assert time_to_balance(run(held([math.pi + 0.001, 0.0, 0.0, 0.0])), coordinates=ac) == 0.0


def test_an_lqr_balances_the_double_pendulum_in_its_scenario():
    from controllers import LQR

    sc = Scenario(name="balance", mechanism="double_cart_pole",
                  s0={"theta1": 0.1, "theta2": 0.1}, t_final=8.0, controller_dt=0.01)
    lqr = LQR(sc.controller_plant(), Q=np.diag([10.0, 1.0, 100.0, 1.0, 100.0, 1.0]), R=0.1,
              dt=0.01)
    tr = sc.simulate(lqr)
    assert tr.s.shape == (8001, 6) and tr.meta["plant"] == "double_cart_pole"
    assert success(tr, sc.track, coordinates=coordinates_of(sc.plant())) == (True, "balanced")
    assert np.max(np.abs(tr.s[-1000:, [2, 4]])) < 0.01


# -- the line-up on a mechanism ---------------------------------------------------------------
DP_Q = [10.0, 1.0, 100.0, 1.0, 100.0, 1.0]


class StateFeedback:
    """A user's controller: a discrete LQR from the plant's own linearisation, through
    python-control's ``c2d`` and ``dlqr``, on any mechanism (what a newcomer writes)."""

    def __init__(self, plant, dt=0.01):
        import control

        from plant import linearize

        sysd = control.c2d(linearize(plant), dt)
        self.K, _, _ = control.dlqr(sysd.A, sysd.B, np.diag(DP_Q), 0.1)
        self.target = np.asarray(plant.target)
        self.dt = dt

    def reset(self):
        pass

    def __call__(self, t, s):
        return float(-(self.K @ (np.asarray(s) - self.target))[0])


def short(sc, t_final=5.0):
    from dataclasses import replace

    return replace(sc, t_final=t_final, disturbances=tuple(
        d for d in sc.disturbances if d.time < t_final))


def test_the_line_up_on_a_mechanism_runs_what_applies_and_says_why_the_rest_does_not():
    from analysis.experiments.compare import compare
    from analysis.experiments.lineup import resolve_controllers
    from analysis.scenarios.scenario import mechanism_suite
    from controllers import LQR
    from controllers.factories import Factory

    suite = mechanism_suite("double_cart_pole")
    assert [s.name for s in suite] == ["balance", "push", "model mismatch", "sensor noise",
                                       "encoders"]
    factories = resolve_controllers(["PID", "SwingUp", "LQG"])
    factories["LQR (Q, R)"] = Factory(LQR, {"Q": DP_Q, "R": 0.1}, estimator="KF")
    factories["mine"] = StateFeedback
    cmp = compare(factories, [short(suite[0]), short(suite[2])], progress=False,
                  executor=None)
    for sc in ("balance", "model mismatch"):
        r = cmp.row(sc, "SwingUp")              # the cart-pole's energy law
        assert not r.applicable and not r.success
        assert r.reason.startswith("N/A: not applicable to double_cart_pole: ")
        # the paper's PID runs on the lower link's angle (a valid experiment: one angle's
        # PID cannot hold two links), and the LQG reads the encoders' coordinates
        pid = cmp.row(sc, "PID")
        assert pid.applicable and not pid.success and pid.measures == "theta1"
        lqg = cmp.row(sc, "LQG")
        assert lqg.applicable and lqg.measures == "x, theta1, theta2"
        for name in ("LQR (Q, R)", "mine"):
            r = cmp.row(sc, name)
            assert r.applicable and r.success, r.reason
            assert r.controller_dt == 0.01 and r.measures == "full state"
            # the row's columns are the verdict's inputs on the named coordinates
            traj = cmp.trajectories[(sc, name)]
            assert r.tail_abs_theta == pytest.approx(
                np.max(np.abs(traj.s[-1000:, [2, 4]])), rel=1e-12)
            assert r.max_abs_x == pytest.approx(np.max(np.abs(traj.s[:, 0])), rel=1e-12)
            assert np.isfinite(r.cost) and r.cost > 0
    score = cmp.score("mine")
    assert (score.successes, score.failures, score.not_applicable) == (2, 0, 0)
    assert cmp.score("SwingUp").not_applicable == 2 and cmp.score("SwingUp").judged == 0
    # the same discrete design through controllers.LQR and through python-control's dlqr
    a = cmp.trajectories[("balance", "LQR (Q, R)")]
    b = cmp.trajectories[("balance", "mine")]
    np.testing.assert_allclose(a.s, b.s, atol=1e-9)


def test_a_controller_that_breaks_on_the_cart_pole_still_fails_there():
    """The N/A for a refusing design is a mechanism's: on the cart-pole a TypeError of a
    factory is a broken factory, a failed row, as before."""
    from analysis.experiments.compare import run_pair

    def broken(plant, dt=None):
        raise TypeError("boom")

    row, traj = run_pair(Scenario(name="paper", t_final=1.0), "broken", broken)
    assert traj is None and row.applicable and not row.success
    assert row.reason == "design failed: TypeError: boom"
    row, _ = run_pair(Scenario(name="b", mechanism="furuta", s0=[0, 0, 0.1, 0],
                               t_final=1.0), "broken", broken)
    assert not row.applicable and row.reason == "N/A: not applicable to furuta: boom"


def test_a_users_plant_gets_a_generated_balance_scenario(tmp_path, monkeypatch):
    from analysis.scenarios.scenario import mechanism_suite

    (tmp_path / "rig.py").write_text("from plant.mechanisms import acrobot\n"
                                     "def mine():\n    return acrobot()\n")
    monkeypatch.chdir(tmp_path)
    (sc,) = mechanism_suite("rig:mine")
    # the acrobot's elbow is actuated: the shoulder starts 0.1 rad off its target (pi)
    assert sc.mechanism == "rig:mine" and sc.s0 == pytest.approx((math.pi + 0.1, 0, 0, 0))


def test_every_shipped_mechanism_suite_loads_on_its_plant():
    from analysis.scenarios.scenario import LIBRARY_PLANTS, mechanism_suite

    for name in LIBRARY_PLANTS:
        suite = mechanism_suite(name)
        assert {"balance", "push", "model mismatch", "sensor noise", "encoders"} <= {
            s.name for s in suite}
        for sc in suite:
            assert sc.mechanism == name and sc.integrator == "rk4"
            assert sc.controller_dt == 0.01 and len(sc.s0) == len(sc.plant().state_names)
        by = {s.name: s for s in suite}
        assert by["model mismatch"].mismatch
        plant = by["encoders"].plant()
        # the plant's own encoders: every coordinate (no velocity), quantised
        assert by["encoders"].sensor == Sensor.encoders(plant)
        assert by["encoders"].sensor.outputs == plant.state_names[::2]
        # the noise sensor speaks the plant's states, one std per state, so the loop that
        # binds it to the plant takes it as it is
        noise = by["sensor noise"].run_sensor
        assert noise.outputs == plant.state_names and noise.on(plant) == noise
        assert len(noise.noise_std) == len(plant.state_names) and all(noise.noise_std)


def test_a_mechanism_noise_run_measures_the_plants_own_states():
    """Sensor noise on a mechanism reaches the controller on every state, by the plant's
    names (a zero-force run: the measured states minus the true ones have the stated std)."""
    from analysis.simulation.harness import simulate

    class Probe:
        dt = 0.01

        def __init__(self):
            self.seen = []

        def reset(self):
            self.seen.clear()

        def __call__(self, t, s):
            self.seen.append(np.array(s))
            return 0.0

    sc = Scenario(mechanism="furuta", s0={"theta": 0.0}, t_final=4.0, controller_dt=0.01,
                  noise_std=[0.001, 0.01, 0.002, 0.02], noise_seed=3)
    probe = Probe()
    tr = simulate(sc.plant(), probe, sc.initial_state(), 4.0, sc.dt, sc.integrator,
                  sensor=sc.run_sensor, seed=3)
    seen = np.array(probe.seen)
    err = seen - tr.s[:-1:10][:len(seen)]
    np.testing.assert_allclose(err.std(axis=0), [0.001, 0.01, 0.002, 0.02], rtol=0.15)


# -- the command line and the report ----------------------------------------------------------
def test_cartpole_compare_on_a_plant(capsys):
    from reports.cli import main

    rc = main(["compare", "--plant", "furuta", "--only", "balance", "--controllers", "PID",
               "SwingUp", "LQG", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0
    # the cart-pole's energy law refuses the rotary pendulum in one line
    assert "N/A: not applicable to furuta: plant: SwingUp's energy law is the cart-pole's" in out
    lines = {ln.split()[1]: ln for ln in out.splitlines() if ln.startswith("balance")}
    assert "diverged" in lines["PID"]       # the paper's PID on the Furuta's theta: a run
    assert "balanced" in lines["LQG"]       # LQG from the arm and pendulum encoders
    assert "1 of 2 runs succeed; 1 cannot be made (N/A)" in out


@pytest.mark.parametrize("argv,words", [
    (["compare", "--plant", "triple"], "--plant: unknown plant 'triple'"),
    (["compare", "--plant", "furuta", "--params", "rig.toml"], "--params is a cart-pole"),
    (["report", "--plant", "furuta", "--preview", "p.png"], "--preview is a page of the "
                                                               "cart-pole report"),
])
def test_cartpole_refuses_a_bad_plant_in_one_line(argv, words, capsys):
    from reports.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_report_on_the_double_pendulum(tmp_path):
    import pypdf

    from controllers import LQR
    from controllers.factories import Factory
    from reports.pages.mechanism import build_mechanism_report

    controllers = {"PID": "PID", "LQR": "LQR", "SwingUp": "SwingUp",
                   "LQR (Q, R)": Factory(LQR, {"Q": DP_Q, "R": 0.1})}
    res = build_mechanism_report(tmp_path / "dp.pdf", "double_cart_pole", quick=True,
                                 controllers=controllers, progress=False)
    text = "\n".join(p.extract_text() for p in pypdf.PdfReader(res.path).pages)
    assert "Scenario: balance" in res.pages and "Verdicts on double_cart_pole" in res.pages
    assert "What does not apply to double_cart_pole" in res.pages
    assert "|theta1|, |theta2| < 0.01 rad over the last second" in text
    assert "not applicable to double_cart_pole" in text
    assert "theta2 (rad)" in text                      # a metric row per named coordinate
    assert "The paper's reproduction: not applicable to double_cart_pole" in text
    cmp = res.comparison
    assert cmp.row("balance", "LQR (Q, R)").success
    assert cmp.row("model mismatch", "LQR (Q, R)").success
    # cut to 5 s, the push at 2 s leaves 3 s: not yet settled (the full run succeeds)
    assert not cmp.row("push", "LQR (Q, R)").success


@pytest.mark.slow
def test_cartpole_report_on_a_plant_writes_a_pdf(tmp_path, capsys):
    import pypdf

    from reports.cli import main

    out = tmp_path / "acrobot.pdf"
    # neither applies to the acrobot (the cart-pole's energy law, its dry-friction
    # compensation): every scenario page says so instead of plotting
    assert main(["report", "--plant", "acrobot", "--quick", "--out", str(out),
                 "--controllers", "SwingUp", "LQR-fc", "--quiet"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    text = "\n".join(p.extract_text() for p in pypdf.PdfReader(out).pages)
    assert "controller comparison on acrobot" in text
    assert "|theta1 - 3.142|, |theta2| < 0.01 rad" in text
    assert "tau on theta2, no limit" in text            # the library acrobot has none
    assert "<= inf" not in text
    assert "No run: no controller of this comparison applies to acrobot" in text
    assert "No controller of this comparison applies to acrobot: no loop to analyse." in text


#: Per library mechanism: the angle the line-up's PID reads (its first unactuated one) and
#: whether it has a position on a track (MPC-track's constraint applies only there).
LINEUP_ON = {"cart_pole": ("theta", True), "double_cart_pole": ("theta1", True),
             "furuta": ("theta", False), "acrobot": ("theta1", False)}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(LINEUP_ON))
def test_the_line_up_applies_by_the_mechanisms_coordinates_and_balances_it(name):
    """On each library mechanism's shipped balance scenario: the PID runs on its angle, LQR,
    LQG and MPC apply and balance it, MPC-track applies where there is a track position and
    says why not in one line elsewhere, SwingUp (the cart-pole's energy law) is N/A."""
    from analysis.experiments.compare import compare
    from analysis.scenarios.scenario import mechanism_suite

    angle, has_track = LINEUP_ON[name]
    balance = next(s for s in mechanism_suite(name) if s.name == "balance")
    plant = balance.plant()
    assert (plant.state_names[::2].count("x") == 1) == has_track
    cmp = compare(["PID", "LQR", "LQG", "MPC", "MPC-track", "SwingUp"], [balance],
                  progress=False, executor=None)
    pid = cmp.row("balance", "PID")
    assert pid.applicable and pid.measures == angle
    for ctrl in ("LQR", "LQG", "MPC") + (("MPC-track",) if has_track else ()):
        r = cmp.row("balance", ctrl)
        assert r.applicable and r.success, (ctrl, r.reason)
        traj = cmp.trajectories[("balance", ctrl)]
        err = np.abs(traj.s[-1001:, 0::2] - np.asarray(plant.target)[0::2])
        angles = [plant.state_names[::2].index(a) for a in plant.angles]
        assert np.max(err[:, angles]) < 0.01           # every angle, the last second
    assert cmp.row("balance", "LQG").measures == ", ".join(plant.state_names[::2])
    refused = ("SwingUp",) + (() if has_track else ("MPC-track",))
    for ctrl in refused:
        r = cmp.row("balance", ctrl)
        assert not r.applicable and not r.success
        assert r.reason.startswith(f"N/A: not applicable to {name}: ")
        assert "\n" not in r.reason and len(r.reason) < 160


def test_the_report_says_which_analyses_take_the_mechanism_but_are_not_drawn():
    # "not applicable" is kept for what cannot apply; what the API does on a mechanism (its
    # Monte Carlo) is "not drawn yet", never called inapplicable; the margins are drawn
    from reports.pages.mechanism import NOT_APPLICABLE, NOT_DRAWN

    drawn_later = " ".join(w for w, _ in NOT_DRAWN)
    assert "Monte Carlo" in drawn_later and "margins" not in drawn_later.lower()
    assert not any("margins" in w or "Monte Carlo" in w for w, _ in NOT_APPLICABLE)


def test_the_mechanism_reports_margins_are_the_analysis_of_the_loops_that_ran(tmp_path):
    """The margins page of a mechanism's report: a row per controller that applies (the
    PID does not apply to the double cart-pole's line-up and has no row), each the
    analysis of its loop as it runs (the LQR at the line-up's 100 Hz), with the note of any
    plant, not the cart-pole's."""
    import pypdf

    from analysis import margins
    from controllers import LQR
    from plant.mechanisms import double_cart_pole
    from reports.pages.margins import MARGINS_NOTE
    from reports.pages.mechanism import build_mechanism_report

    res = build_mechanism_report(tmp_path / "dp.pdf", "double_cart_pole", quick=True,
                                 controllers=["LQR", "SwingUp"], progress=False)
    title = "Margins on double_cart_pole, |S|, |T| and internal stability"
    assert title in res.pages and not res.comparison.row("balance", "SwingUp").applicable
    page = pypdf.PdfReader(res.path).pages[res.pages.index(title)].extract_text()
    mech = double_cart_pole()
    m = margins(mech, LQR(mech, dt=0.01))
    row = next(line for line in page.splitlines() if line.startswith("LQR "))
    assert row.split()[:5] == ["LQR", "10", f"{m.gain_margins[0]:.3g}",
                               f"{m.gain_margins[1]:.3g}", f"{m.phase_margin:.1f}"]
    assert "SwingUp" not in page and "cart's double pole" not in page
    assert " ".join(MARGINS_NOTE.split()[:8]) in " ".join(page.split())
