"""System identification (analysis.identification.fit): a rig's parameters come back from a
logged excitation experiment; bad logs are refused naming the row or column.

The test data are simulated with the independent reference physics of ``conftest.py`` (the
equations solved by LU, friction from its verbal definition) and a plain RK4 written here,
never with the plant's own kernel that :func:`analysis.identify` fits; the encoders quantise
them (:data:`plant.ENCODERS`).
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from analysis import (IdentifiabilityWarning, Identification, ModelFitWarning, identify,
                      validate)
from analysis import IdentificationSettings as Settings
from analysis.identification.fit import noise_rms
from analysis.identification.logfile import MIN_ROWS, read_log
from analysis.identification.excitation import excitation_log
from analysis.identification.logfile import write_log
from controllers import LQR
from plant import ENCODERS, PAPER, CartPole, PlantParams, Sensor
from plant.sensors import CART_ENCODER_RESOLUTION, ROD_ENCODER_RESOLUTION

from .conftest import ref_deriv

#: The rig: every one of M, m, l and mu differs from PAPER (and b is not 0).
RIG = PlantParams(M=6.5, m=3.5, l=0.8, J=0.0, b=1.5, mu=0.22, g=9.8, friction="paper",
                  force_limit=500.0, name="rig")
TONES_HZ = np.array([0.25, 0.45, 0.7, 1.1, 1.9, 3.1, 4.7])


def _rk4(params, s, u, dt):
    k1 = ref_deriv(params, s, u)
    k2 = ref_deriv(params, s + 0.5 * dt * k1, u)
    k3 = ref_deriv(params, s + 0.5 * dt * k2, u)
    k4 = ref_deriv(params, s + dt * k3, u)
    return s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _experiment(params, t_final=20.0, dt=1e-3, amplitude=45.0, s0=(0.0, 0.0, 0.0, 0.0),
                feedback=True, seed=3, design=PAPER, sensor=ENCODERS):
    """The excitation experiment: an LQR designed on ``design`` (the owner's first guess)
    holds the rod up while a multisine force of RMS ``amplitude`` shakes the cart; the
    encoders log x and theta at every step of ``dt``."""
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, len(TONES_HZ))
    lqr = LQR(CartPole(design))
    n = int(round(t_final / dt))
    s = np.array(s0, dtype=float)
    T, X, TH, U, S = [], [], [], [], []
    scale = amplitude / math.sqrt(len(TONES_HZ) / 2)
    for k in range(n + 1):
        t = k * dt
        u = scale * float(np.sum(np.sin(2 * np.pi * TONES_HZ * t + phases)))
        if feedback:
            u += lqr(t, s)
        u = min(max(u, -params.force_limit), params.force_limit)
        y = sensor.measure(t, s, rng)
        T.append(t)
        X.append(y[0])
        TH.append(y[2])
        U.append(u)
        S.append(s)
        s = _rk4(params, s, u, dt)
    return np.array(T), np.array(X), np.array(TH), np.array(U), np.array(S)


@pytest.fixture(scope="module")
def rig_log():
    return _experiment(RIG)


@pytest.fixture(scope="module")
def rig_fit(rig_log):
    t, x, th, u, _ = rig_log
    return identify(t, x, th, u)


def test_the_experiment_stays_on_a_1p5_m_track_and_passes_the_dead_zone(rig_log):
    t, x, th, u, S = rig_log
    assert t[-1] == pytest.approx(20.0)
    assert np.max(np.abs(S[:, 0])) <= 0.75
    assert np.max(np.abs(S[:, 2])) < 0.3
    assert np.mean(np.abs(u) > RIG.mu * (RIG.M + RIG.m) * RIG.g) > 0.3


def test_identify_recovers_every_parameter_of_the_rig(rig_fit):
    r = rig_fit
    assert isinstance(r, Identification)
    assert r.fit == ("M", "m", "l", "mu", "b")
    true = {n: getattr(RIG, n) for n in r.fit}
    rows = []
    for n in r.fit:
        lo, hi = r.interval(n)
        rows.append(f"{n:3s} true {true[n]:8.4f}  est {r.estimates[n]:8.4f}  "
                    f"95 % [{lo:.4f}, {hi:.4f}]")
    print("\n" + "\n".join(rows))
    for n in ("M", "m", "l"):
        assert abs(r.estimates[n] / true[n] - 1) < 0.03, rows
    assert abs(r.estimates["mu"] / true["mu"] - 1) < 0.10, rows
    assert abs(r.estimates["b"] - true["b"]) < 0.15, rows
    # the model is exact: the truth lies within a few standard errors of the estimate
    for n in r.fit:
        assert abs(r.estimates[n] - true[n]) < 6 * r.stderr[n] + 1e-3 * true[n], rows
    # the identified plant carries the fixed fields through
    assert r.params.friction == "paper" and r.params.g == 9.8 and r.params.J == 0.0
    assert r.params.M == r.estimates["M"]


def test_residuals_are_the_encoders_quantisation_noise(rig_fit):
    """With the right model only the quantisation is left: uniform on one count, RMS
    q / sqrt(12)."""
    r = rig_fit
    assert r.residual_rms["x"] == pytest.approx(CART_ENCODER_RESOLUTION / math.sqrt(12),
                                                rel=0.25)
    assert r.residual_rms["theta"] == pytest.approx(ROD_ENCODER_RESOLUTION / math.sqrt(12),
                                                    rel=0.25)
    n = len(r.t)
    assert r.measured.shape == (n, 2) and r.fitted.shape == (n, 4) and r.u.shape == (n,)
    assert r.segment_starts[0] == 0 and r.segment_starts[-1] == n


def test_identification_is_frozen(rig_fit):
    with pytest.raises(dataclasses.FrozenInstanceError):
        rig_fit.params = PAPER
    with pytest.raises(TypeError):
        rig_fit.estimates["M"] = 1.0
    with pytest.raises(ValueError):
        rig_fit.fitted[0, 0] = 1.0


def test_no_force_beyond_the_dead_zone_warns_that_mu_is_not_identified():
    """A hanging rod swinging freely under forces inside the dead zone: the cart never moves,
    so mu, M and m cannot be told apart; l still comes from the rod's period."""
    small = PlantParams(**{**RIG.as_dict(), "name": "rig"})
    c = small.coulomb_force
    t, x, th, u, _ = _experiment(small, t_final=3.0, amplitude=0.3 * c, feedback=False,
                                 s0=(0.0, 0.0, math.pi - 0.4, 0.0))
    assert np.max(np.abs(u)) < c
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        r = identify(t, x, th, u, settings=Settings(segment=1.0))
    said = " ".join(str(w.message) for w in caught if w.category is IdentifiabilityWarning)
    assert "mu, M, m: only 0 % of the samples have |u| above the dead zone" in said
    assert abs(r.estimates["l"] / RIG.l - 1) < 0.03


def _good(n=400):
    t = np.arange(n) * 1e-3
    return t, 0.01 * np.sin(t), 0.01 * np.cos(t), np.zeros(n)


@pytest.mark.parametrize("change,match", [
    (lambda c: c[0].__setitem__(7, c[0][6]),
     r"column t, row 8 \(sample index 7\): .* does not increase"),
    (lambda c: c[2].__setitem__(12, np.nan),
     r"column theta, row 13 \(sample index 12\): .* not finite"),
    (lambda c: c[3].__setitem__(3, np.inf), r"column u, row 4 \(sample index 3\)"),
    (lambda c: c[2].__setitem__(slice(None), np.degrees(c[2]) + 90.0),
     r"column theta, row \d+ \(sample index \d+\): .* degrees"),
    (lambda c: c[1].__setitem__(slice(None), 1000.0 * c[1] + 500.0),
     r"column x, row \d+ \(sample index \d+\): .* millimetres"),
    (lambda c: c[0].__setitem__(slice(None), 1000.0 * c[0]), r"column t: .* milliseconds"),
])
def test_bad_logs_are_one_line_errors_naming_the_row_or_column(change, match):
    cols = [a.copy() for a in _good()]
    change(cols)
    with pytest.raises(ValueError, match=match) as info:
        identify(*cols)
    assert "\n" not in str(info.value)


def test_a_log_too_short_or_of_unequal_columns_is_refused():
    t, x, th, u = _good(MIN_ROWS - 1)
    with pytest.raises(ValueError, match=f"too short.*{MIN_ROWS - 1} rows"):
        identify(t, x, th, u)
    t, x, th, u = _good()
    with pytest.raises(ValueError, match="column u: has 399 rows"):
        identify(t, x, th, u[:-1])


def test_bad_options_are_refused_before_any_work():
    t, x, th, u = _good()
    with pytest.raises(ValueError, match="fit: cannot fit 'g'"):
        Settings(fit=("M", "g"))
    with pytest.raises(ValueError, match="J, m and l together"):
        identify(t, x, th, u, settings=Settings(fit=("J", "m", "l")))
    with pytest.raises(ValueError, match="friction must be one of"):
        Settings(friction="sticky")
    with pytest.raises(ValueError, match="known: unknown parameter 'mass'"):
        identify(t, x, th, u, known={"mass": 1.0})
    with pytest.raises(ValueError, match="segment must be > 0"):
        Settings(segment=0.0)
    with pytest.raises(ValueError, match="initial: 'g' is not a fitted parameter"):
        Settings(initial={"g": 9.81})
    with pytest.raises(ValueError, match="integrator must be one of"):
        Settings(integrator="leapfrog")
    with pytest.raises(TypeError, match="name must be a str"):
        identify(t, x, th, u, name=3)


def test_log_csv_round_trip_and_missing_column(tmp_path):
    t, x, th, u = _good()
    path = write_log(tmp_path / "log.csv", {"t": t, "x": x, "theta": th, "u": u + 0.1})
    assert path.read_text().splitlines()[0] == "t,x,theta,u"
    back = read_log(path)
    for name, a in (("t", t), ("x", x), ("theta", th), ("u", u + 0.1)):
        assert np.array_equal(back[name], a)
    (tmp_path / "bad.csv").write_text("t,x,u\n0,0,0\n")
    with pytest.raises(ValueError, match="missing column 'theta'"):
        read_log(tmp_path / "bad.csv")
    (tmp_path / "bad2.csv").write_text("t,x,theta,u\n0,0,0,0\n0.001,0,zero,0\n")
    with pytest.raises(ValueError, match="row 2, column theta: 'zero' is not a number"):
        read_log(tmp_path / "bad2.csv")


def test_the_simulated_rig_keeps_its_cart_on_a_1p5_m_track():
    log = excitation_log(RIG, t_final=20.0, design=PAPER)
    assert log["completed"] and log["max_abs_x"] <= 0.75
    assert len(log["t"]) == 20001 and np.all(np.diff(log["t"]) > 0)
    q = ROD_ENCODER_RESOLUTION
    assert np.allclose(log["theta"] / q, np.round(log["theta"] / q), atol=1e-6)
    assert np.mean(np.abs(log["u"]) > RIG.coulomb_force) > 0.3


def test_warnings_are_not_raised_for_a_well_excited_rig(rig_log):
    t, x, th, u, _ = rig_log
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        warnings.simplefilter("error", ModelFitWarning)
        r = identify(t[:8001], x[:8001], th[:8001], u[:8001],
                     settings=Settings(fit=("l", "mu")),
                     known=dataclasses.replace(RIG, l=1.0, mu=0.3))
    assert abs(r.estimates["l"] / RIG.l - 1) < 0.03
    assert abs(r.estimates["mu"] / RIG.mu - 1) < 0.10


def test_without_quantisation_the_fit_is_exact():
    """The model is the reference physics itself: with exact measurements the parameters come
    back to rounding (the 0.1-0.2 % errors above are the encoders' quantisation)."""
    exact = Sensor(outputs=("x", "theta"), name="exact encoders")
    t, x, th, u, _ = _experiment(RIG, t_final=5.0, sensor=exact)
    r = identify(t, x, th, u)
    for n in r.fit:
        assert r.estimates[n] == pytest.approx(getattr(RIG, n), rel=1e-6), n
    assert r.residual_rms["theta"] < 1e-9 and r.residual_rms["x"] < 1e-9


def test_a_rig_ten_times_smaller_than_the_start_is_found():
    """Started from PAPER (5 kg + 5 kg, dead zone 29 N) on a 0.6 kg cart whose forces stay
    below 3 N: the dead zone's start is lowered under the logged forces and the fit finds
    the plant."""
    small = PlantParams(M=0.6, m=0.15, l=0.25, b=0.3, mu=0.05, friction="paper",
                        force_limit=20.0, name="small")
    t, x, th, u, S = _experiment(small, t_final=10.0, amplitude=1.5, design=small)
    assert np.max(np.abs(S[:, 0])) <= 0.75 and np.max(np.abs(u)) < 0.2 * PAPER.coulomb_force
    r = identify(t, x, th, u)
    for n in ("M", "m", "l"):
        assert abs(r.estimates[n] / getattr(small, n) - 1) < 0.03, r.estimates
    assert abs(r.estimates["mu"] / small.mu - 1) < 0.10, r.estimates


def test_a_wrong_friction_model_is_a_poor_fit_warning(rig_log):
    """The rig's dead zone fitted as no friction at all: the residuals stay far above the
    encoders' noise, and identify says so."""
    t, x, th, u, _ = rig_log
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)     # m runs to its bound too
        with pytest.warns(ModelFitWarning, match="does not explain the log.*'none'"):
            r = identify(t[:3001], x[:3001], th[:3001], u[:3001],
                         settings=Settings(friction="none"))
    assert r.residual_rms["x"] > 3 * r.noise_rms["x"]


def test_noise_rms_of_white_noise_and_of_an_encoder():
    rng = np.random.default_rng(0)
    t = np.arange(20000) * 1e-3
    smooth = 0.05 * np.sin(2 * np.pi * 0.5 * t)
    assert noise_rms(smooth + 0.01 * rng.standard_normal(t.size)) == pytest.approx(0.01,
                                                                                   rel=0.03)
    q = ROD_ENCODER_RESOLUTION
    assert noise_rms(q * np.round(smooth / q)) == pytest.approx(q / math.sqrt(12), rel=1e-9)
    assert noise_rms(smooth) < 1e-6


def test_identification_figure_draws_the_log_and_the_fit(rig_log):
    from reports.figures.identification import identification_figure

    t, x, th, u, _ = rig_log
    r = identify(t[:3001], x[:3001], th[:3001], u[:3001], settings=Settings(fit=("l",)),
                 known=dataclasses.replace(RIG, l=1.0))
    fig = identification_figure(r)
    axes = fig.axes
    assert len(axes) == 5
    measured, fitted = axes[0].lines[:2]
    assert np.array_equal(measured.get_ydata(), x[:3001])      # fewer than 4000 points: all
    assert np.array_equal(fitted.get_ydata(), r.fitted[:, 0])
    assert np.array_equal(axes[4].lines[0].get_ydata(), u[:3001])
    assert f"l = {r.estimates['l']:.4g} +- " in fig._suptitle.get_text()
    with pytest.raises(TypeError, match="ident must be an Identification"):
        identification_figure(r.params)


def test_rig_and_log_writer_refuse_bad_input(tmp_path):
    from plant import FULL_STATE

    with pytest.raises(TypeError, match="params must be a PlantParams"):
        excitation_log({"M": 1.0})
    with pytest.raises(ValueError, match="t_final must be > 0"):
        excitation_log(RIG, t_final=0.0)
    with pytest.raises(ValueError, match="sensor must measure x and theta"):
        excitation_log(RIG, sensor=Sensor(outputs=("x",)))
    assert excitation_log(RIG, t_final=0.5, sensor=FULL_STATE)["completed"]
    with pytest.raises(ValueError, match="log: missing column 'u'"):
        write_log(tmp_path / "l.csv", {"t": [0.0], "x": [0.0], "theta": [0.0]})
    with pytest.raises(ValueError, match="column x has shape"):
        write_log(tmp_path / "l.csv", {"t": [0.0, 1.0], "x": [0.0], "theta": [0, 0], "u": [0, 0]})
    assert not list(tmp_path.iterdir())


# -- validation on a held-out run -----------------------------------------------------------
@pytest.fixture(scope="module")
def held_out():
    """A second run of the rig: another excitation (phases from another seed), 6 s."""
    return _experiment(RIG, t_final=6.0, seed=11)


def _nrmse_fit(y, y_hat):
    return 100.0 * (1.0 - np.linalg.norm(y - y_hat) / np.linalg.norm(y - np.mean(y)))


def test_the_true_model_validates_to_the_encoders_noise(held_out):
    """The rig's own parameters on a held-out log: only the quantisation is left, so the
    residual is one count / sqrt(12) and the fit is ``100 (1 - (q / sqrt 12) / std(y))``."""
    t, x, th, u, _ = held_out
    v = validate(RIG, t, x, th, u)
    q = {"x": CART_ENCODER_RESOLUTION, "theta": ROD_ENCODER_RESOLUTION}
    meas = {"x": x, "theta": th}
    for ch, col in (("x", 0), ("theta", 2)):
        floor = q[ch] / math.sqrt(12)
        assert v.residual_rms[ch] == pytest.approx(floor, rel=0.25), ch
        assert v.noise_ratio[ch] < 1.5, ch
        expected = 100.0 * (1.0 - floor / np.std(meas[ch]))
        assert v.fit_percent[ch] == pytest.approx(expected, abs=1.0), ch
        assert v.fit_percent[ch] == pytest.approx(_nrmse_fit(meas[ch], v.predicted[:, col]),
                                                  abs=1e-9)
    assert v.fit_percent["x"] > 99.5 and v.fit_percent["theta"] > 90.0
    assert v.params is RIG and v.predicted.shape == (len(t), 4) and v.success


def test_a_wrong_mass_validates_clearly_worse(held_out):
    t, x, th, u, _ = held_out
    good = validate(RIG, t, x, th, u)
    bad = validate(dataclasses.replace(RIG, M=1.3 * RIG.M), t, x, th, u)
    print(f"\nfit % true model {dict(good.fit_percent)}, M + 30 % {dict(bad.fit_percent)}")
    for ch in ("x", "theta"):
        assert bad.fit_percent[ch] < good.fit_percent[ch] - 1.0, ch
        assert bad.noise_ratio[ch] > 3.0, ch
    # the heavier cart moves less for the logged force: its prediction misses the motion
    assert bad.fit_percent["theta"] < good.fit_percent["theta"] - 5.0


def test_an_identified_model_validates_on_another_run(rig_fit, held_out):
    t, x, th, u, _ = held_out
    v = validate(rig_fit.params, t, x, th, u)
    assert v.noise_ratio["x"] < 1.5 and v.noise_ratio["theta"] < 1.5
    assert v.fit_percent["x"] > 99.5


def test_validate_refuses_bad_input_before_any_work(held_out):
    t, x, th, u, _ = held_out
    with pytest.raises(TypeError, match="params must be a PlantParams"):
        validate({"M": 1.0}, t, x, th, u)
    with pytest.raises(TypeError, match="settings must be an IdentificationSettings"):
        validate(RIG, t, x, th, u, settings={"segment": 1.0})
    with pytest.raises(ValueError, match=r"column theta, row 4 \(sample index 3\)"):
        validate(RIG, t, x, np.where(np.arange(len(t)) == 3, np.nan, th), u)


def test_fit_percent_is_matlab_compare_s_normalised_fit():
    y = np.array([0.0, 1.0, 2.0, 3.0])                    # mean 1.5, |y - mean| = sqrt(5)
    from analysis.identification.fit import fit_percent
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 1.5)) == pytest.approx(0.0, abs=1e-12)
    assert fit_percent(y, y + 1.0) == pytest.approx(100.0 * (1 - 2 / math.sqrt(5)))
    # two runs end to end: each run's own mean
    two = np.concatenate([y, y + 10.0])
    assert fit_percent(two, np.concatenate([y, y + 10.0]) + 1.0, [0, 4, 8]) == pytest.approx(
        100.0 * (1 - math.sqrt(8) / math.sqrt(10)))


# -- several runs in one fit ----------------------------------------------------------------
def _rel_error(r):
    return math.sqrt(np.mean([(r.estimates[n] / getattr(RIG, n) - 1) ** 2 for n in r.fit]))


def test_two_runs_identify_the_rig_better_than_either():
    """Two 3 s runs of one rig with different excitations (the multisine's phases): fitted
    together (shared parameters, each run its own initial states) every standard error is
    below both single runs' (the information adds) and the estimate is nearer the truth
    than either run's alone."""
    a = _experiment(RIG, t_final=3.0, seed=3)
    b = _experiment(RIG, t_final=3.0, seed=7)
    ra, rb = identify(*a[:4]), identify(*b[:4])
    both = identify(*[[a[i], b[i]] for i in range(4)])
    print(f"\nRMS relative error: run a {_rel_error(ra):.2e}, run b {_rel_error(rb):.2e}, "
          f"both {_rel_error(both):.2e}")
    for n in both.fit:
        assert both.stderr[n] < min(ra.stderr[n], rb.stderr[n]), n
        assert abs(both.estimates[n] - getattr(RIG, n)) < 6 * both.stderr[n], n
    assert _rel_error(both) <= min(_rel_error(ra), _rel_error(rb))
    n_a = len(a[0])
    assert list(both.run_starts) == [0, n_a, n_a + len(b[0])]
    assert n_a in both.segment_starts                  # no segment runs across two runs
    assert np.array_equal(both.measured[n_a:, 0], b[1])


def test_several_runs_need_a_list_per_column_and_name_the_bad_run():
    t, x, th, u = _good()
    with pytest.raises(ValueError, match="t is a list of 2 runs, so u must be a list of 2"):
        identify([t, t], [x, x], [th, th], u)
    with pytest.raises(ValueError, match="x is a list of runs but t is one column"):
        identify(t, [x, x], th, u)
    bad = th.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match=r"^run 2: column theta, row 6 \(sample index 5\)"):
        identify([t, t], [x, x], [th, bad], [u, u])
    with pytest.raises(ValueError, match="x_dot: t is a list of 2 runs"):
        identify([t, t], [x, x], [th, th], [u, u], x_dot=x)


# -- angle conventions ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def swing_log():
    """The rod hanging and swinging (no feedback) while forces of twice the dead zone shake
    the cart: 5 s."""
    return _experiment(RIG, t_final=5.0, amplitude=2.0 * RIG.coulomb_force, feedback=False,
                       s0=(0.0, 0.0, math.pi - 0.4, 0.0))


@pytest.mark.parametrize("name,logged,convention", [
    ("the toolkit's", lambda th: th, (0.0, 1)),
    ("growing the other way", lambda th: -th, (0.0, -1)),
    ("hanging at 0", lambda th: th - math.pi, (math.pi, 1)),
    ("hanging at 0, the other way", lambda th: math.pi - th, (math.pi, -1)),
])
def test_angle_convention_is_read_from_the_rod_s_own_equation(swing_log, name, logged,
                                                              convention):
    from analysis.identification.logfile import angle_convention

    t, x, th, u, _ = swing_log
    assert angle_convention(t, x, logged(th)) == convention, name
    assert angle_convention(t[::10], x[::10], logged(th)[::10]) == convention, "at 100 Hz"
    offset, sign = convention          # reading it back gives the toolkit's angle (mod 2 pi)
    back = sign * (logged(th) - offset)
    assert np.allclose(np.angle(np.exp(1j * (back - th))), 0.0, atol=1e-12)


def test_a_log_that_shows_no_rod_dynamics_has_no_convention():
    from analysis.identification.logfile import angle_convention

    assert angle_convention(*_good()[:3]) is None


def test_check_log_says_which_convention_and_identify_reads_it(swing_log):
    from analysis.identification.logfile import LogConventionWarning, check_log

    t, x, th, u, _ = swing_log
    with pytest.warns(LogConventionWarning, match="upright at \\+-pi .*theta_offset = pi, "
                                                  "theta_sign = 1"):
        check_log(t, x, th - math.pi, u)
    with pytest.warns(LogConventionWarning, match="growing the other way.*theta_sign = -1"):
        check_log(t, x, -th, u)
    start = dataclasses.replace(RIG, l=1.0, mu=0.3)
    right = identify(t, x, th, u, known=start, settings=Settings(fit=("l", "mu")))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogConventionWarning)
        read = identify(t, x, math.pi - th, u, known=start,
                        settings=Settings(fit=("l", "mu"), theta_offset=math.pi,
                                          theta_sign=-1))
    for n in ("l", "mu"):
        assert read.estimates[n] == pytest.approx(right.estimates[n], rel=1e-6), n
    assert abs(read.estimates["l"] / RIG.l - 1) < 0.03


def test_a_rod_balancing_at_2_pi_is_named_not_taken_for_degrees(rig_log, swing_log):
    from analysis.identification.logfile import check_log

    t, x, th, u, _ = rig_log
    with pytest.raises(ValueError, match="upright at 2 pi \\(hanging at pi\\): read it with "
                                         "theta_offset = 2pi, theta_sign = 1"):
        check_log(t, x, th + 2 * math.pi, u)
    ts, xs, ths, us, _ = swing_log
    with pytest.raises(ValueError, match="looks like degrees"):
        check_log(ts, xs, np.degrees(ths), us)
    r = identify(t[:3001], x[:3001], th[:3001] + 2 * math.pi, u[:3001],
                 known=dataclasses.replace(RIG, l=1.0),
                 settings=Settings(fit=("l",), theta_offset=2 * math.pi))
    assert abs(r.estimates["l"] / RIG.l - 1) < 0.03


def test_angle_settings_are_checked():
    with pytest.raises(ValueError, match="theta_sign must be 1 or -1"):
        Settings(theta_sign=0)
    with pytest.raises(ValueError, match="theta_sign must be 1 or -1"):
        Settings(theta_sign=True)
    with pytest.raises(ValueError, match="theta_offset must be <= 6.28"):
        Settings(theta_offset=10.0)
    with pytest.raises(TypeError, match="settings must be an IdentificationSettings"):
        identify(*_good(), settings={"fit": ("l",)})


# -- the actuator as logged -----------------------------------------------------------------
#: A rig driven by a DC motor and rack (F = k_v V - k_e x_dot), viscous friction only.
MOTOR_RIG = PlantParams(M=6.5, m=3.5, l=0.8, b=0.5, mu=0.0, friction="none",
                        actuator="voltage", k_v=8.0, k_e=12.0, force_limit=500.0, name="motor")


def _actuator_experiment(params, t_final=6.0, dt=1e-3, amplitude=3.0, seed=3):
    """The excitation experiment logged at the actuator: an LQR designed on PAPER asks for a
    force, converted to the command by inverting the actuator at the true cart speed, plus a
    multisine of RMS ``amplitude`` in the command's units. The back-EMF acts continuously
    (inside every RK4 stage); a normalised command is saturated to [-1, 1]."""
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, len(TONES_HZ))
    lqr = LQR(CartPole(PAPER))
    scale = amplitude / math.sqrt(len(TONES_HZ) / 2)
    k_v, k_e = params.k_v, params.k_e

    def deriv(s, c):
        c = min(max(c, -1.0), 1.0) if params.actuator == "command" else c
        return ref_deriv(params, s, k_v * c - k_e * s[1])

    s = np.zeros(4)
    T, X, TH, C = [], [], [], []
    for k in range(int(round(t_final / dt)) + 1):
        t = k * dt
        c = scale * float(np.sum(np.sin(2 * np.pi * TONES_HZ * t + phases)))
        c += (lqr(t, s) + k_e * s[1]) / k_v
        y = ENCODERS.measure(t, s, rng)
        T.append(t)
        X.append(y[0])
        TH.append(y[2])
        C.append(c)
        k1 = deriv(s, c)
        k2 = deriv(s + 0.5 * dt * k1, c)
        k3 = deriv(s + 0.5 * dt * k2, c)
        k4 = deriv(s + dt * k3, c)
        s = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(T), np.array(X), np.array(TH), np.array(C)


def test_a_voltage_log_identifies_the_motor_s_k_v_and_k_e():
    """The cart weighed (M known), b known; m, l, k_v and k_e fitted from a start 25-35 %
    off: the motor's k_v and k_e come back within 0.5 %, m and l within 2 % (the encoders'
    quantisation, as above)."""
    t, x, th, v = _actuator_experiment(MOTOR_RIG)
    start = dataclasses.replace(MOTOR_RIG, m=3.0, l=1.0, k_v=6.0, k_e=8.0)
    r = identify(t, x, th, v, known=start, settings=Settings(fit=("m", "l", "k_v", "k_e")))
    print("\n" + ", ".join(f"{n} {r.estimates[n]:.4f} (true {getattr(MOTOR_RIG, n)})"
                           for n in r.fit))
    for n in r.fit:
        tol = 5e-3 if n in ("k_v", "k_e") else 2e-2
        assert r.estimates[n] == pytest.approx(getattr(MOTOR_RIG, n), rel=tol), n
    assert r.params.actuator == "voltage" and r.params.k_v == r.estimates["k_v"]
    assert r.residual_rms["x"] < 1.5 * r.noise_rms["x"]


def test_a_normalised_command_identifies_the_gain_through_its_saturation():
    """A command that often exceeds full scale (saturated to +-1): the gain comes back."""
    rig = dataclasses.replace(MOTOR_RIG, actuator="command", k_v=25.0, k_e=0.0)
    t, x, th, c = _actuator_experiment(rig, amplitude=3.0)
    assert np.mean(np.abs(c) > 1.0) > 0.1
    r = identify(t, x, th, c, known=dataclasses.replace(rig, k_v=20.0, l=1.0),
                 settings=Settings(fit=("l", "k_v")))
    assert r.estimates["k_v"] == pytest.approx(25.0, rel=5e-3)
    assert r.estimates["l"] == pytest.approx(0.8, rel=2e-2)


def test_the_identified_actuator_goes_into_the_plant_file(tmp_path):
    path = MOTOR_RIG.to_toml(tmp_path / "motor.toml")
    text = path.read_text()
    assert 'actuator = "voltage"' in text and "k_v = 8.0" in text and "k_e = 12.0" in text
    assert PlantParams.from_toml(path) == MOTOR_RIG


def test_actuator_parameters_a_log_cannot_identify_are_refused():
    t, x, th, u = _good()
    with pytest.raises(ValueError, match="k_v only with a voltage or command log"):
        identify(t, x, th, u, settings=Settings(fit=("m", "k_v")))
    with pytest.raises(ValueError, match="M, m and k_v together are not identifiable"):
        identify(t, x, th, u, known=MOTOR_RIG, settings=Settings(fit=("M", "m", "k_v")))
    with pytest.raises(ValueError, match="b and k_e together are not identifiable"):
        identify(t, x, th, u, settings=Settings(fit=("b", "k_e"), actuator="voltage"))
    with pytest.raises(ValueError, match="actuator must be one of"):
        Settings(actuator="pwm")
    with pytest.raises(ValueError, match="settings.actuator: the log holds a voltage"):
        validate(RIG, t, x, th, u, settings=Settings(actuator="voltage"))


# -- which friction model explains the log --------------------------------------------------
def test_compare_friction_names_the_rig_s_dead_zone():
    """The rig has the paper's dead zone: under it the residuals reach the encoders' noise
    (score near 1), under Coulomb or no friction they stay orders of magnitude above."""
    from analysis.identification.friction import compare_friction

    t, x, th, u, _ = _experiment(RIG, t_final=3.0)
    start = dataclasses.replace(RIG, M=6.0, m=3.0, l=0.9, mu=0.26, b=1.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        warnings.simplefilter("error", ModelFitWarning)
        c = compare_friction(t, x, th, u, known=start)
    print("\n" + ", ".join(f"{m} {s:.3g}" for m, s in c.scores.items()))
    assert c.best == "paper" and c.explained
    assert c.scores["paper"] < 1.5
    assert min(c.scores["none"], c.scores["coulomb"]) > 100 * c.scores["paper"]
    assert c.fits["paper"].estimates["mu"] == pytest.approx(RIG.mu, rel=0.02)
    assert c.table()[0][0] == "paper" and c.table()[0][4]


def test_a_tie_goes_to_the_model_with_fewer_parameters():
    """A rig without dry friction: the dead zone fits with mu near 0, as well as no friction
    at all, so the information criterion's penalty for mu names the simpler model."""
    import math

    from analysis.identification.friction import compare_friction

    rig = dataclasses.replace(RIG, friction="none", mu=0.0)
    t, x, th, u, _ = _experiment(rig, t_final=2.0)
    c = compare_friction(t, x, th, u, known=dataclasses.replace(rig, M=6.0, m=3.0, l=0.9,
                                                                 b=1.2, mu=0.1),
                         models=("paper", "none"))
    assert abs(c.scores["paper"] / c.scores["none"] - 1) < 0.02
    assert c.best == "none" and c.explained
    assert c.fits["paper"].estimates["mu"] < 1e-3
    # the dead zone's chi2 is no lower by the penalty of one parameter, ln(2 N)
    assert c.bic["paper"] - c.bic["none"] > 0.5 * math.log(2 * len(t))


def test_the_log_is_unexplained_only_when_no_model_explains_it():
    """The angle logged the other way (and not read so): no friction model explains it, and
    that is said once, naming every model's score."""
    from analysis.identification.friction import compare_friction
    from analysis.identification.logfile import LogConventionWarning

    t, x, th, u, _ = _experiment(RIG, t_final=2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        c = compare_friction(t, x, -th, u, known=RIG, models=("paper", "none"))
    said = [str(w.message) for w in caught if w.category is ModelFitWarning]
    assert len(said) == 1 and "under any friction model (paper " in said[0]
    assert not c.explained
    assert any(w.category is LogConventionWarning for w in caught)
    with pytest.raises(ValueError, match="models must name each of"):
        compare_friction(t, x, th, u, models=("sticky",))


def test_validation_figure_draws_the_held_out_log_and_the_prediction(held_out):
    from reports.figures.identification import validation_figure

    t, x, th, u, _ = held_out
    v = validate(RIG, t, x, th, u)
    fig = validation_figure(v)
    measured, predicted = fig.axes[2].lines[:2]          # theta, decimated keeping extrema
    assert len(measured.get_ydata()) <= 4000 < len(th)
    assert measured.get_ydata().max() == th.max() and measured.get_ydata().min() == th.min()
    assert predicted.get_ydata().max() == v.predicted[:, 2].max()
    assert predicted.get_label() == "predicted (model fixed)"
    assert f"theta {v.fit_percent['theta']:.1f} %" in fig._suptitle.get_text()
    with pytest.raises(TypeError, match="val must be a Validation"):
        validation_figure(RIG)


def test_a_mechanisms_parameter_name_is_refused_on_the_cart_pole_by_name():
    # IdentificationSettings cannot tell a mechanism's parameter from a typo without the
    # plant; identify on the cart-pole refuses it before any work, naming it
    from analysis import identify
    from analysis.identification.fit import IdentificationSettings

    t = np.arange(0.0, 2.0, 0.01)
    with pytest.raises(ValueError, match=r"fit: cannot fit 'q' on the cart-pole"):
        identify(t, 0 * t, 0 * t, 0 * t, settings=IdentificationSettings(fit=("q",)))
