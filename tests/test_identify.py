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
import sys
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


@pytest.mark.slow
def test_the_experiment_stays_on_a_1p5_m_track_and_passes_the_dead_zone(rig_log):
    t, x, th, u, S = rig_log
    assert t[-1] == pytest.approx(20.0)
    assert np.max(np.abs(S[:, 0])) <= 0.75
    assert np.max(np.abs(S[:, 2])) < 0.3
    assert np.mean(np.abs(u) > RIG.mu * (RIG.M + RIG.m) * RIG.g) > 0.3


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_identification_is_frozen(rig_fit):
    with pytest.raises(dataclasses.FrozenInstanceError):
        rig_fit.params = PAPER
    with pytest.raises(TypeError):
        rig_fit.estimates["M"] = 1.0
    with pytest.raises(ValueError):
        rig_fit.fitted[0, 0] = 1.0


@pytest.mark.slow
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


@pytest.mark.slow
def test_the_simulated_rig_keeps_its_cart_on_a_1p5_m_track():
    log = excitation_log(RIG, t_final=20.0, design=PAPER)
    assert log["completed"] and log["max_abs_x"] <= 0.75
    assert len(log["t"]) == 20001 and np.all(np.diff(log["t"]) > 0)
    q = ROD_ENCODER_RESOLUTION
    assert np.allclose(log["theta"] / q, np.round(log["theta"] / q), atol=1e-6)
    assert np.mean(np.abs(log["u"]) > RIG.coulomb_force) > 0.3


@pytest.mark.slow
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


@pytest.mark.slow
def test_without_quantisation_the_fit_is_exact():
    """The model is the reference physics itself: with exact measurements the parameters come
    back to rounding (the 0.1-0.2 % errors above are the encoders' quantisation)."""
    exact = Sensor(outputs=("x", "theta"), name="exact encoders")
    t, x, th, u, _ = _experiment(RIG, t_final=5.0, sensor=exact)
    r = identify(t, x, th, u)
    for n in r.fit:
        assert r.estimates[n] == pytest.approx(getattr(RIG, n), rel=1e-6), n
    assert r.residual_rms["theta"] < 1e-9 and r.residual_rms["x"] < 1e-9


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_an_identified_model_validates_on_another_run(rig_fit, held_out):
    t, x, th, u, _ = held_out
    v = validate(rig_fit.params, t, x, th, u)
    assert v.noise_ratio["x"] < 1.5 and v.noise_ratio["theta"] < 1.5
    assert v.fit_percent["x"] > 99.5


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


# -- short logs: the method pinned by hand values (the mutation run's selection) ------------
# Equivalent mutants of analysis/identification/fit.py (mutmut 3.8.1, docs/testing.md), each
# named with the reason no input tells it from the code:
# - _Problem.__init__: np.array(base.kernel_args(), dtype=float) with the dtype dropped or
#   None: PlantParams validates its fields to Python floats, so the array is float64 anyway.
# - _Problem.__init__: the default -1 of _KERNEL_INDEX.get(n, -1) changed or dropped: only
#   k_v and k_e take it, and unpack sets those two by name without reading their index.
# - _Problem.__init__: self.w = None or np.ones(3): _two_passes sets the weights before any
#   residual is computed.
# - _Problem.simulate: the k_v == 1.0 fast path never taken (made "and False"): a product
#   with 1.0 is exact, the same force.
# - _velocity: y - mean(y) made y + mean(y): the centred times sum to zero, so a constant
#   added to y leaves the slope.
# - fit_percent: dtype=float dropped (or None) in the conversion of y or of y_hat alone: the
#   other one is converted, so every difference is a float difference anyway.
# - _validate and _identify: replace(params, force_limit=math.inf) left out: the compiled
#   model's parameters (kernel_args) hold no force limit, the logged force is applied as
#   logged either way (test_the_logged_force_is_applied_whatever_the_model_s_force_limit).
# - _levenberg_marquardt: improved = None for False: both are false; rel < 1e-10 made <=:
#   differs only for a reduction of exactly 1e-10.
# - _solve_blocks: S.shape[1] made S.shape[2] (the blocks are square); the empty parameter
#   block's 0.0 in the floor of its scaling changed (with no parameter there is nothing to
#   floor); einsum's subscripts in capitals (the same letters); the final call's (lam = 0)
#   regularisation of the parameter step changed in sign or size: that step is discarded,
#   only the Schur block is kept. (The floors' sizes are pinned by
#   test_marquardt_s_scaling_is_floored_at_1e_12_of_each_block_s_largest.)
# - _identify: the start's dtype=float dropped or None (p0, and the given states): the
#   PlantParams fields are floats, and the states enter z0 only through a concatenation
#   with that float p0; the given states' reshape(X0.shape) made reshape(None): they enter
#   only raveled, so their shape is never read.
# - _identify: mu > cap made >=: at equality the start is replaced by the cap, its value.
# - _identify: the start's clip to the upper bounds dropped: the start is a PlantParams's
#   values, which its own validation keeps within them (stiction_ratio <= STICTION_RATIO_MAX,
#   mu_asymmetry <= 1); the lower bounds are tighter than the plant's (M > 1e-6 ...) and are
#   tested.
# - _identify: errs / ref > MAX_RELATIVE_STDERR made >=, and the poor fit's rms > 3 noise +
#   1e-12 made >=: they differ only for a ratio exactly at the threshold.
# - _two_passes: the first pass's weight 1.0 made 2.0 (the motion's, or the noise's, which
#   the chi-square reads too): scaling every weight by 2 scales the residuals, J^T J, the
#   gradient, the cost and both chi-squares by exact powers of two, so every iterate, the
#   choice and the second pass (weighed by the RMS) are the same to the last bit;
#   chi2(other) < chi2(res) made <=: differs only for two chi-squares equal to the last
#   bit.
# - noise_rms: steps > 1e-12 max|y| made >=, and |k - round(k)| < 1e-3 made <=: they differ
#   only for a step of exactly 1e-12 of the signal, or one exactly 1e-3 off a whole number
#   of quanta.
# - _uprev: np.maximum(i0 - 1, 0) made (i0 - 1, 1): the previous sample is taken only for a
#   segment that does not start a run, which starts at MIN_SEGMENT_ROWS (10) or later, so
#   i0 - 1 >= 9 and the floor is never reached.
# - _noise: the lengths' dtype=float dropped or None: integer lengths are exact either way,
#   and their products with the float RMS are floats.
# - _Problem.normal_equations: slice(0, n) as slice(None, n) or slice(n), slice(n, 2 n) as
#   slice(n, None) or slice(n, 3 n) (the residuals have 2 n rows), and reduceat's axis=0
#   dropped (its default): the same sums.
# - _levenberg_marquardt: the trial's lam *= 10 made lam /= 10 never ends (lam falls to
#   zero while no step lowers the cost): mutmut times it out, counted as killed.
# Left (not equivalent, not killed) in the fitting core (the segments, the passes, the
# iteration, the problem, the warnings, the records): none.
# These run in seconds: a hanging rod shaken by a multisine, simulated without feedback by
# the reference physics and the plain RK4 above, logged exactly (no quantisation), so the
# model is the log's physics itself and every expected value below is the rig's own or a
# hand calculation written in the test.
def _hanging_log(params=RIG, n=241, dt=5e-3, amplitude=45.0, seed=3,
                 s0=(0.0, 0.0, math.pi - 0.3, 0.0), drive=None):
    """``(t, x, theta, u, states)``: ``n`` samples at ``dt`` of the rod hanging and swinging
    under a multisine force of RMS ``amplitude`` (N) held over each step; ``drive(s, u)``,
    if given, maps the logged ``u`` and the state to the force (an actuator)."""
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0, 2 * np.pi, len(TONES_HZ))
    t = np.arange(n) * dt
    u = amplitude / math.sqrt(len(TONES_HZ) / 2) * np.sin(
        2 * np.pi * TONES_HZ * t[:, None] + phases).sum(axis=1)
    S = np.empty((n, 4))
    S[0] = s0
    for k in range(n - 1):
        if drive is None:
            S[k + 1] = _rk4(params, S[k], u[k], dt)
        else:
            def f(s, c=u[k]):
                return ref_deriv(params, s, drive(s, c))
            k1 = f(S[k])
            k2 = f(S[k] + 0.5 * dt * k1)
            k3 = f(S[k] + 0.5 * dt * k2)
            k4 = f(S[k] + dt * k3)
            S[k + 1] = S[k] + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return t, S[:, 0].copy(), S[:, 2].copy(), u, S


@pytest.fixture(scope="module")
def short_log():
    return _hanging_log()


def test_a_short_exact_log_gives_the_rig_back_to_rounding(short_log):
    """From PAPER (every parameter 20-100 % off, b = 0) the five parameters come back to
    1e-10 and the residuals to rounding; 241 samples of 5 ms cut into 0.5 s segments start
    at 0 and 100 (the 41-sample tail, under half a segment, joins the second)."""
    t, x, th, u, S = short_log
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = identify(t, x, th, u)
    for n in ("M", "m", "l", "mu", "b"):
        assert r.estimates[n] == pytest.approx(getattr(RIG, n), rel=1e-10), n
    assert r.residual_rms["x"] < 1e-12 and r.residual_rms["theta"] < 1e-12
    assert r.success and "(converged)" in r.message
    assert list(r.segment_starts) == [0, 100, 241] and list(r.run_starts) == [0, 241]
    assert r.params == dataclasses.replace(PAPER, **r.estimates, name="identified")
    assert np.array_equal(r.measured, np.column_stack([x, th]))
    assert np.array_equal(r.u, u) and np.array_equal(r.t, t)
    assert np.allclose(r.fitted, S, rtol=0, atol=1e-9)       # every state, velocities too
    # the parameters are pinned far below their standard errors' 25 % warning
    assert all(0 < r.stderr[n] < 1e-6 * getattr(RIG, n) for n in r.fit)
    with pytest.raises(ValueError, match=r"^name must be one of the fitted M, m, l, mu, b; "
                                         r"got 'g'$"):
        r.interval("g")


def test_the_segments_start_every_segment_length_and_a_short_tail_joins_the_last():
    from analysis.identification.fit import MIN_SEGMENT_ROWS, _segment_starts

    assert MIN_SEGMENT_ROWS == 10
    assert list(_segment_starts(1001, 1e-3, 0.3)) == [0, 300, 600]     # tail 101 < 150
    assert list(_segment_starts(1049, 1e-3, 0.3)) == [0, 300, 600]     # tail 149 < 150
    assert list(_segment_starts(1050, 1e-3, 0.3)) == [0, 300, 600, 900]   # 150: its own
    assert list(_segment_starts(1001, 1e-3, 0.35)) == [0, 350, 700]    # 301 >= 175
    assert list(_segment_starts(1001, 1e-3, 0.3496)) == [0, 350, 700]  # 349.6 rounds up
    assert list(_segment_starts(120, 1e-3, 0.3)) == [0]            # shorter than a segment
    assert list(_segment_starts(35, 1e-3, 0.001)) == [0, 10, 20, 30]   # at least 10; 5: own
    assert list(_segment_starts(34, 1e-3, 0.001)) == [0, 10, 20]   # 4 < 5: joins


def test_first_guesses_are_the_measurements_and_least_squares_slopes():
    """Each coordinate as measured at the segment's start; its velocity the slope of a line
    fitted over 10 ms each side (10 samples at 1 kHz, 2 at most coarse rates), or the
    measured velocity when given. On a cubic ``y = (k h)^3`` about sample ``k = 0`` the
    fitted slope is ``h^2 sum k^4 / sum k^2`` over the window, 0 is ``-w..w``."""
    from analysis.identification.fit import _first_states

    h = 1e-3
    t = np.arange(100) * h
    line = 3.0 * t + 1.0
    k = np.arange(100) - 50
    cubic = (k * h) ** 3
    given = np.linspace(-1.0, 1.0, 100)
    X0 = _first_states(t, (line, cubic), (None, None), np.array([0, 50, 99]))
    assert X0.shape == (3, 4)
    assert np.array_equal(X0[:, 0], line[[0, 50, 99]])
    assert np.allclose(X0[:, 1], 3.0, rtol=1e-9)                  # edges too: a line
    w = np.arange(-10, 11)
    assert X0[1, 3] == pytest.approx(h ** 2 * np.sum(w ** 4.0) / np.sum(w ** 2.0), rel=1e-9)
    # at the first sample the window is the 11 samples 0..10 (k = -50..-40) alone
    kk = np.arange(-50, -39) * h
    tt = kk - kk.mean()
    assert X0[0, 3] == pytest.approx(np.dot(tt, kk ** 3) / np.dot(tt, tt), rel=1e-9)
    X1 = _first_states(t, (line, cubic), (given, None), np.array([7]))
    assert X1[0, 1] == given[7] and X1[0, 0] == line[7]
    # at 10 ms a sample the window is 2 samples each side (10 ms would be 1)
    t10 = np.arange(100) * 1e-2
    X2 = _first_states(t10, ((k * 1e-2) ** 3,), (None,), np.array([50]))
    w2 = np.arange(-2, 3)
    assert X2[0, 1] == pytest.approx(1e-4 * np.sum(w2 ** 4.0) / np.sum(w2 ** 2.0), rel=1e-9)


def test_the_drive_before_each_segment_is_the_previous_sample_inside_a_run():
    from analysis.identification.fit import _Runs, _uprev

    t = np.arange(200) * 1e-3
    runs = _Runs(t=t, x=t, theta=t, u=t, x_dot=[None, None], theta_dot=[None, None],
                 bounds=np.array([0, 100, 200]))
    starts = np.array([0, 50, 100, 150, 200])
    u = np.arange(200.0) + 1.0
    # a run's start has no sample before it in the run: its own drive
    assert list(_uprev(runs, starts, u)) == [1.0, 50.0, 101.0, 150.0]
    assert runs.n == 200 and [list(p) for p in runs.pieces(np.arange(4 * 50))[:1]][0][-1] == 99


def test_noise_rms_by_hand():
    """``std(second difference) / sqrt(6)``, and one quantum over sqrt(12) as a floor only
    for a staircase of at least 10 steps each a whole number of the smallest."""
    spike = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])     # d2 = 0 1 -2 1 0: 6/5
    assert noise_rms(spike) == pytest.approx(math.sqrt(6.0 / 5.0 / 6.0), rel=1e-12)
    assert noise_rms([1.0, 2.0]) == 0.0                      # no second difference
    q = 1e-3
    nine = q * (np.arange(50) // 5)          # 9 steps of q: 18 of 48 d2 are +-q, no floor
    assert noise_rms(nine) == pytest.approx(q * math.sqrt(18 / 48 / 6), rel=1e-12)
    ten = q * (np.arange(55) // 5)           # 10 steps: sqrt(20/53/6) q < q / sqrt(12)
    assert noise_rms(ten) == pytest.approx(q / math.sqrt(12.0), rel=1e-12)
    # steps of 1 and 1.5 quanta are no staircase of one quantum: no floor
    gap = np.zeros(9)
    odd = np.cumsum(np.r_[0.0, np.tile(np.r_[q, gap, 1.5 * q, gap], 6)])     # 12 steps
    d2 = np.diff(odd, 2)
    assert noise_rms(odd) == pytest.approx(math.sqrt(np.mean(d2 ** 2) / 6), rel=1e-12)
    assert noise_rms(odd) < q / math.sqrt(12.0)
    # steps of 1.0005 quanta are whole to 1e-3: a staircase
    near = np.cumsum(np.r_[0.0, np.tile(np.r_[q, gap, 1.0005 * q, gap], 6)])
    assert noise_rms(near) == pytest.approx(q / math.sqrt(12.0), rel=1e-12)
    # jitter a 1e-13 of the signal's size is no step: the staircase keeps its quantum
    jitter = ten + 1e-16 * (np.arange(55) % 2)
    assert noise_rms(jitter) == pytest.approx(q / math.sqrt(12.0), rel=1e-9)


def test_fit_percent_refuses_and_meets_a_constant_signal():
    from analysis.identification.fit import fit_percent

    y = np.full(4, 2.0)
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, y + 1e-9) == -math.inf
    with pytest.raises(ValueError, match=r"^y and y_hat must be 1-D of one length, got \(4,\) "
                                         r"and \(3,\)$"):
        fit_percent(y, y[:3])
    with pytest.raises(ValueError, match=r"got \(2, 2\) and \(2, 2\)$"):
        fit_percent(np.eye(2), np.eye(2))
    ramp = np.arange(4.0)                  # |ramp - 1.5| = sqrt(5), error 0.5 everywhere: 1
    assert fit_percent(ramp, ramp + 0.5) == pytest.approx(100 * (1 - 1 / math.sqrt(5)))


def test_the_settings_keep_their_defaults_and_refuse_by_their_words():
    from analysis.identification.fit import FITTABLE, MAX_ITER, MAX_SEGMENT

    s = Settings()
    assert (s.fit, s.friction, s.initial, s.segment, s.integrator, s.max_iter,
            s.theta_offset, s.theta_sign, s.actuator) == (
        ("M", "m", "l", "mu", "b"), None, None, 0.5, "rk4", 100, 0.0, 1, None)
    assert FITTABLE == ("M", "m", "l", "J", "b", "mu", "k_v", "k_e", "stiction_ratio",
                        "stribeck_velocity", "mu_asymmetry")
    assert MAX_SEGMENT == 1000.0 and MAX_ITER == 10_000
    s = Settings(fit=["l", "mu"], initial={"l": 1}, segment=2, max_iter=7, theta_sign=-1,
                 theta_offset=1, actuator="voltage")
    assert s.fit == ("l", "mu") and dict(s.initial) == {"l": 1.0}
    assert type(s.initial["l"]) is float and type(s.segment) is float and s.segment == 2.0
    assert s.max_iter == 7 and s.theta_sign == -1 and type(s.theta_offset) is float
    with pytest.raises(TypeError):
        s.initial["l"] = 2.0                                       # read-only
    assert Settings(fit=("Mp", "Lp")).fit == ("Mp", "Lp")         # a mechanism's names
    assert Settings(segment=MAX_SEGMENT).segment == MAX_SEGMENT
    assert Settings(max_iter=MAX_ITER).max_iter == MAX_ITER
    assert Settings(theta_offset=2 * math.pi).theta_offset == 2 * math.pi
    assert Settings(theta_offset=-2 * math.pi).theta_offset == -2 * math.pi
    names = ", ".join(FITTABLE)
    cases = [
        (dict(fit="M"), TypeError, f"fit must be a sequence of names from {FITTABLE}, got 'M'"),
        (dict(fit=3), TypeError, f"fit must be a sequence of names from {FITTABLE}, got 3"),
        (dict(fit=("M", "g")), ValueError,
         f"fit: cannot fit 'g'; choose from {names} (or, for a mechanism, names of its "
         "parameters)"),
        (dict(fit=("M", 3)), ValueError, "fit: cannot fit 3; choose from"),
        (dict(fit=("a b",)), ValueError, "fit: cannot fit 'a b'; choose from"),
        (dict(fit=("M", "M")), ValueError,
         "fit must name each parameter once (at least one), got ('M', 'M')"),
        (dict(fit=()), ValueError, "fit must name each parameter once (at least one), got ()"),
        (dict(friction="sticky"), ValueError,
         "friction must be one of 'none', 'paper', 'coulomb', 'stiction', 'stribeck' or None; "
         "got 'sticky'"),
        (dict(friction=3), ValueError, "friction must be one of"),
        (dict(initial=[("M", 1.0)]), TypeError,
         "initial must be a mapping of names to values, got list"),
        (dict(initial={"g": 1.0}), ValueError,
         "initial: 'g' is not a fitted parameter (('M', 'm', 'l', 'mu', 'b'))"),
        (dict(initial={"M": float("nan")}), ValueError, "initial['M'] must be finite"),
        (dict(segment=0.0), ValueError, "segment must be > 0.0, got 0.0"),
        (dict(segment=MAX_SEGMENT * 1.01), ValueError, "segment must be <= 1000.0"),
        (dict(integrator="leapfrog"), ValueError, "integrator must be one of"),
        (dict(max_iter=0), ValueError, "max_iter must be an integer in 1..10000, got 0"),
        (dict(max_iter=MAX_ITER + 1), ValueError, "max_iter must be an integer in 1..10000"),
        (dict(theta_offset=7.0), ValueError, "theta_offset must be <= 6.28"),
        (dict(theta_offset=-7.0), ValueError, "theta_offset must be >= -6.28"),
        (dict(theta_sign=2), ValueError, "theta_sign must be 1 or -1, got 2"),
        (dict(theta_sign=True), ValueError, "theta_sign must be 1 or -1, got True"),
        (dict(theta_sign=np.bool_(True)), ValueError, "theta_sign must be 1 or -1, got "),
        (dict(actuator="pwm"), ValueError, "actuator must be one of"),
    ]
    for kwargs, kind, words in cases:
        with pytest.raises(kind) as info:
            Settings(**kwargs)
        assert str(info.value).startswith(words), (kwargs, str(info.value))
    with pytest.raises(TypeError, match="^settings must be an IdentificationSettings or None, "
                                        "got dict$"):
        identify(*_good(), settings={"fit": ("l",)})


def test_known_is_paper_a_plant_or_a_mapping_over_paper():
    from analysis.identification.fit import _plant_base

    assert _plant_base(None, None) is PAPER
    assert _plant_base(RIG, None) is RIG
    assert _plant_base({"M": 2.0}, None) == dataclasses.replace(PAPER, M=2.0)
    assert _plant_base(RIG, "coulomb") == dataclasses.replace(RIG, friction="coulomb")
    fields = ", ".join(sorted(PlantParams.__dataclass_fields__))
    with pytest.raises(ValueError) as info:
        _plant_base({"M": 1.0, "mass": 1.0, "zeta": 0.0}, None)
    assert str(info.value) == f"known: unknown parameter 'mass'; the fields are {fields}"
    with pytest.raises(TypeError, match="^known must be a PlantParams, a mapping or None, got "
                                        "list$"):
        _plant_base([1.0], None)
    with pytest.raises(ValueError, match="^friction must be one of 'none', 'paper', "
                                         "'coulomb', 'stiction', 'stribeck' or None; got 3$"):
        _plant_base(None, 3)


def test_the_actuator_as_logged_drives_the_model():
    from analysis.identification.fit import _drive, _with_actuator

    c = np.array([-3.0, -1.0, 0.5, 1.0, 2.0])
    assert list(_drive(c, "command")) == [-1.0, -1.0, 0.5, 1.0, 1.0]
    assert _drive(c, "voltage") is c and _drive(c, "force") is c
    motor = MOTOR_RIG
    assert _with_actuator(motor, None) is motor and _with_actuator(motor, "voltage") is motor
    assert _with_actuator(motor, "force") == dataclasses.replace(motor, actuator="force",
                                                                  k_v=1.0, k_e=0.0)
    assert _with_actuator(RIG, "command") == dataclasses.replace(RIG, actuator="command")


def test_actuator_fits_a_log_cannot_identify_are_refused_by_their_words():
    t, x, th, u = _good()
    cases = [
        (dict(settings=Settings(fit=("m", "k_v", "k_e"))),
         "fit: k_v, k_e only with a voltage or command log (the actuator is 'force': the "
         "log's u is the force); set actuator"),
        (dict(settings=Settings(fit=("m", "k_e"))), "fit: k_e only with a voltage"),
        (dict(known=MOTOR_RIG, settings=Settings(fit=("M", "m", "k_v"))),
         "fit: M, m and k_v together are not identifiable (scaling the masses, the friction "
         "and the actuator's gain alike leaves the motion unchanged); weigh the cart (M "
         "through known) or give k_v"),
        (dict(known=MOTOR_RIG, settings=Settings(fit=("b", "k_e"))),
         "fit: b and k_e together are not identifiable (the back-EMF damps the cart as "
         "viscous friction does: the log sees b + k_e); give one through known"),
        (dict(settings=Settings(fit=("J", "m", "l"))),
         "fit: J, m and l together are not identifiable (the rod's equation sees only l + "
         "J/(m l)); fix one of them through known"),
        (dict(settings=Settings(fit=("mu",), friction="none")),
         "fit: nothing left to fit (mu alone with friction 'none')"),
        (dict(settings=Settings(fit=("l", "stiction_ratio"), friction="coulomb")),
         "fit: stiction_ratio is read only by the friction models 'stiction', 'stribeck', "
         "not by 'coulomb'"),
        (dict(settings=Settings(fit=("Mp",))),
         "fit: cannot fit 'Mp' on the cart-pole; choose from M, m, l, J, b, mu, k_v, k_e, "
         "stiction_ratio, stribeck_velocity, mu_asymmetry (a mechanism's parameters need "
         "known=mechanism)"),
    ]
    for kwargs, words in cases:
        with pytest.raises(ValueError) as info:
            identify(t, x, th, u, **kwargs)
        assert str(info.value).startswith(words), (kwargs, str(info.value))
    # each of the pair alone is fitted (refused by nothing): M and m with a given k_v
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert identify(t, x, th, u, known=MOTOR_RIG,
                        settings=Settings(fit=("m", "k_v"), max_iter=1)).fit == ("m", "k_v")


def test_the_noise_of_several_runs_is_pooled_by_their_lengths():
    from analysis.identification.fit import _noise, _Runs

    rng = np.random.default_rng(4)
    a, b = 0.01 * rng.standard_normal(300), 0.03 * rng.standard_normal(100)
    ta = np.arange(400) * 1e-3
    runs = _Runs(t=ta, x=np.r_[a, b], theta=np.r_[b[:50], a, b[50:]], u=ta,
                 x_dot=[None, None], theta_dot=[None, None], bounds=np.array([0, 300, 400]))
    ra, rb = noise_rms(a), noise_rms(b)
    assert _noise(runs)["x"] == pytest.approx(math.sqrt((300 * ra ** 2 + 100 * rb ** 2) / 400),
                                              rel=1e-12)
    ta_, tb_ = noise_rms(np.r_[b[:50], a[:250]]), noise_rms(np.r_[a[250:], b[50:]])
    assert _noise(runs)["theta"] == pytest.approx(
        math.sqrt((300 * ta_ ** 2 + 100 * tb_ ** 2) / 400), rel=1e-12)


def test_a_fit_that_runs_out_of_iterations_says_so(short_log):
    t, x, th, u, _ = short_log
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(t, x, th, u, settings=Settings(max_iter=1))
    assert not r.success and r.message == "stopped after 1 iterations"
    assert r.estimates["M"] != PAPER.M                    # one step was taken in each pass
    v = validate(dataclasses.replace(RIG, l=0.7), t, x, th, u, settings=Settings(max_iter=1))
    assert not v.success and v.message == "stopped after 1 iterations"


def test_the_standard_error_is_the_least_squares_covariance_written_out():
    """One segment over the whole log (single shooting) and ``l`` fitted alone: ``z`` is
    ``l`` and the initial state, and the standard error of ``l`` is ``sqrt(s^2 [(J^T
    J)^-1]_ll)`` with ``s^2 = |r|^2 / (2 N - 5)``, the residuals weighed per channel by the
    inverse of their RMS. J is built here by central differences of the reference physics,
    r from the noisy log."""
    from scipy.optimize import least_squares

    t, x0, th0, u, _ = _hanging_log(n=201, dt=1e-2, amplitude=40.0, seed=5)
    rng = np.random.default_rng(8)
    x = x0 + 1e-4 * rng.standard_normal(x0.size)
    th = th0 + 1e-3 * rng.standard_normal(th0.size)
    r = identify(t, x, th, u, known=dataclasses.replace(RIG, l=0.9),
                 settings=Settings(fit=("l",), segment=10.0))
    assert list(r.segment_starts) == [0, 201]

    def simulate(z):
        p = dataclasses.replace(RIG, l=z[0])
        s = np.empty((len(t), 4))
        s[0] = z[1:]
        for k in range(len(t) - 1):
            s[k + 1] = _rk4(p, s[k], u[k], 1e-2)
        return s

    def residuals(z, w):
        s = simulate(z)
        return np.concatenate([(s[:, 0] - x) * w[0], (s[:, 2] - th) * w[1]])

    # the two passes by SciPy: weighed by the motion, then by the first pass's RMS
    w1 = 1.0 / np.array([np.std(x), np.std(th)])
    first = least_squares(residuals, np.r_[0.9, x[0], 0.0, th[0], 0.0], args=(w1,),
                          xtol=1e-14, ftol=1e-14, gtol=1e-14)
    s1 = simulate(first.x)
    w = 1.0 / np.sqrt([np.mean((s1[:, 0] - x) ** 2), np.mean((s1[:, 2] - th) ** 2)])
    second = least_squares(residuals, first.x, args=(w,), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert r.estimates["l"] == pytest.approx(second.x[0], rel=1e-7)
    assert r.estimates["l"] == pytest.approx(RIG.l, rel=5e-3)
    z = second.x
    res = residuals(z, w)
    J = np.empty((res.size, 5))
    for j in range(5):
        h = 1e-6 * max(abs(z[j]), 1.0)
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (residuals(zp, w) - residuals(zm, w)) / (2 * h)
    s2 = float(res @ res) / (2 * len(t) - 5)
    expected = math.sqrt(s2 * np.linalg.inv(J.T @ J)[0, 0])
    assert r.stderr["l"] == pytest.approx(expected, rel=1e-5)
    lo, hi = r.interval("l")
    assert (lo, hi) == pytest.approx((r.estimates["l"] - 1.959963984540054 * r.stderr["l"],
                                      r.estimates["l"] + 1.959963984540054 * r.stderr["l"]),
                                     rel=1e-12)
    lo90 = r.interval("l", 0.9)[0]
    assert lo90 == pytest.approx(r.estimates["l"] - 1.6448536269514722 * r.stderr["l"],
                                 rel=1e-12)
    assert r.intervals == {"l": (lo, hi)}
    assert r.table() == [("l", r.estimates["l"], r.stderr["l"], lo, hi)]
    with pytest.raises(ValueError, match=r"^name must be one of the fitted l; got 'M'$"):
        r.interval("M")
    for level in (0.0, 1.0, 1, "0.9"):
        with pytest.raises(ValueError, match=r"^level must be a float in \(0, 1\), got "):
            r.interval("l", level)


def test_too_few_samples_beyond_the_dead_zone_are_named_with_their_fraction():
    """Fitting a mass with fewer than 2 % of the samples beyond the dead zone says so, with
    their fraction; at 2 % it does not."""
    c = RIG.coulomb_force
    t, x, th, u, S = _hanging_log(amplitude=0.3 * c)
    assert np.max(np.abs(u)) < c
    # four samples of 60 N among 241 (1.7 %): too few to identify the masses
    spikes = u.copy()
    spikes[[20, 80, 140, 200]] = 60.0
    t2, x2, th2, u2, _ = _spiked_log(spikes)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        identify(t2, x2, th2, u2, known=dataclasses.replace(RIG, M=6.0),
                 settings=Settings(fit=("M", "l")))
    dead = [str(w.message) for w in caught if "dead zone" in str(w.message)]
    assert dead == [f"M: only 1.7 % of the samples have |u| above the dead zone mu (M+m) g = "
                    f"{RIG.coulomb_force:.4g} N; excite the cart with larger forces"]
    spikes[230] = -60.0                                 # five: 2.07 % >= 2 %
    t2, x2, th2, u2, _ = _spiked_log(spikes)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        identify(t2, x2, th2, u2, known=dataclasses.replace(RIG, M=6.0),
                 settings=Settings(fit=("M", "l")))
    assert not [w for w in caught if "dead zone" in str(w.message)]


def _spiked_log(u, params=RIG, dt=5e-3, s0=(0.0, 0.0, math.pi - 0.3, 0.0)):
    """The rod hanging under the given force sequence (reference physics, exact)."""
    S = np.empty((len(u), 4))
    S[0] = s0
    for k in range(len(u) - 1):
        S[k + 1] = _rk4(params, S[k], u[k], dt)
    return np.arange(len(u)) * dt, S[:, 0].copy(), S[:, 2].copy(), u, S


def test_a_wrong_friction_model_on_a_short_log_is_named_in_the_warning(short_log):
    t, x, th, u, _ = short_log
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(t, x, th, u, settings=Settings(fit=("M", "l"), friction="none"),
                     known=RIG)
    poor = [str(w.message) for w in caught if w.category is ModelFitWarning]
    words = (f"the model does not explain the log: residual RMS x {r.residual_rms['x']:.3g} "
             f"(noise {r.noise_rms['x']:.3g}), theta {r.residual_rms['theta']:.3g} (noise "
             f"{r.noise_rms['theta']:.3g}); check the friction model ('none'), the units, the "
             "angle's convention (theta_offset, theta_sign), that u is the applied force, or "
             "start nearer (initial=, known=)")
    assert poor == [words]
    assert r.params.friction == "none" and r.fit == ("M", "l")
    assert r.noise_rms == {"x": noise_rms(x), "theta": noise_rms(th)}
    s = r.fitted
    assert r.residual_rms["x"] == pytest.approx(math.sqrt(np.mean((s[:, 0] - x) ** 2)),
                                                rel=1e-12)
    assert r.residual_rms["theta"] == pytest.approx(math.sqrt(np.mean((s[:, 2] - th) ** 2)),
                                                    rel=1e-12)


def test_the_true_model_validates_a_short_exact_log_to_rounding(short_log):
    t, x, th, u, S = short_log
    v = validate(RIG, t, x, th, u)
    assert v.params is RIG and v.success and "(converged)" in v.message
    assert v.residual_rms["x"] < 1e-12 and v.residual_rms["theta"] < 1e-12
    assert np.allclose(v.predicted, S, rtol=0, atol=1e-9)
    assert v.fit_percent["x"] == pytest.approx(100.0, abs=1e-9)
    assert v.fit_percent["theta"] == pytest.approx(100.0, abs=1e-9)
    assert list(v.segment_starts) == [0, 100, 241] and list(v.run_starts) == [0, 241]
    assert np.array_equal(v.measured, np.column_stack([x, th])) and np.array_equal(v.u, u)
    assert np.array_equal(v.t, t) and v.nfev > 0
    assert v.noise_rms == {"x": noise_rms(x), "theta": noise_rms(th)}
    assert v.noise_ratio == {ch: v.residual_rms[ch] / v.noise_rms[ch] for ch in ("x", "theta")}
    wrong = validate(dataclasses.replace(RIG, l=0.7), t, x, th, u,
                     settings=Settings(segment=0.25))
    assert list(wrong.segment_starts) == [0, 50, 100, 150, 200, 241]     # 41 >= 25
    assert wrong.residual_rms["theta"] > 1e-4
    fits = {ch: 100 * (1 - np.linalg.norm(m - wrong.predicted[:, c]) / np.linalg.norm(m - m.mean()))
            for ch, m, c in (("x", x, 0), ("theta", th, 2))}
    assert wrong.fit_percent == pytest.approx(fits, rel=1e-12)
    none = dataclasses.replace(v, noise_rms={"x": 0.0, "theta": 1.0})
    assert none.noise_ratio == {"x": math.inf, "theta": v.residual_rms["theta"]}


def test_a_voltage_and_a_command_log_drive_the_model_through_the_actuator():
    """Noise-free logs of the motor rig (``F = k_v V - k_e x_dot``): k_v and k_e come back
    to rounding; a command saturated at +-1 validates to rounding on its own model."""
    motor = MOTOR_RIG
    t, x, th, v, S = _hanging_log(motor, amplitude=2.0,
                                  drive=lambda s, c: motor.k_v * c - motor.k_e * s[1])
    r = identify(t, x, th, v, known=dataclasses.replace(motor, k_v=6.0, k_e=8.0),
                 settings=Settings(fit=("k_v", "k_e")))
    assert r.estimates["k_v"] == pytest.approx(8.0, rel=1e-9)
    assert r.estimates["k_e"] == pytest.approx(12.0, rel=1e-9)
    assert r.params.k_v == r.estimates["k_v"] and r.params.actuator == "voltage"
    cmd = dataclasses.replace(motor, actuator="command", k_v=25.0, k_e=3.0)
    t, x, th, c, S = _hanging_log(cmd, amplitude=1.5,
                                  drive=lambda s, c: 25.0 * min(max(c, -1.0), 1.0) - 3.0 * s[1])
    assert np.mean(np.abs(c) > 1.0) > 0.1
    val = validate(cmd, t, x, th, c)
    assert val.residual_rms["x"] < 1e-12 and val.residual_rms["theta"] < 1e-12
    r = identify(t, x, th, c, known=dataclasses.replace(cmd, k_v=20.0),
                 settings=Settings(fit=("k_v",)))
    assert r.estimates["k_v"] == pytest.approx(25.0, rel=1e-9)
    assert np.array_equal(r.u, np.clip(c, -1.0, 1.0))            # the drive as modelled
    # the force the log holds, read as a voltage of gain 1 and no back-EMF
    t, x, th, u, S = _hanging_log()
    forced = validate(dataclasses.replace(RIG, actuator="voltage", k_v=1.0, k_e=0.0),
                      t, x, th, u)
    assert forced.residual_rms["x"] < 1e-12


def test_two_short_runs_share_the_parameters_and_keep_their_own_segments():
    a = _hanging_log(seed=3)
    b = _hanging_log(n=301, seed=9, s0=(0.1, 0.0, math.pi + 0.2, 0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = identify(*[[a[i], b[i]] for i in range(4)], known=dataclasses.replace(RIG, M=6.0),
                     settings=Settings(fit=("M", "l", "b")))
    for n in r.fit:
        assert r.estimates[n] == pytest.approx(getattr(RIG, n), rel=1e-9), n
    assert list(r.run_starts) == [0, 241, 542]
    assert list(r.segment_starts) == [0, 100, 241, 341, 441, 542]   # b: tail 101 >= 50
    assert np.allclose(r.fitted, np.r_[a[4], b[4]], rtol=0, atol=1e-9)
    assert np.array_equal(r.t, np.r_[a[0], b[0]])
    v = validate(RIG, *[[a[i], b[i]] for i in range(4)],
                 x_dot=[a[4][:, 1], None], theta_dot=[None, b[4][:, 3]])
    assert v.residual_rms["x"] < 1e-12 and list(v.run_starts) == [0, 241, 542]
    # a wrong model's fit: each run's prediction against that run's own mean
    wrong = validate(dataclasses.replace(RIG, l=0.7), *[[a[i], b[i]] for i in range(4)])
    for ch, col in (("x", 0), ("theta", 2)):
        y = np.r_[a[1 + col // 2], b[1 + col // 2]]
        centred = np.r_[a[1 + col // 2] - a[1 + col // 2].mean(),
                        b[1 + col // 2] - b[1 + col // 2].mean()]
        expected = 100 * (1 - np.linalg.norm(y - wrong.predicted[:, col])
                          / np.linalg.norm(centred))
        assert wrong.fit_percent[ch] == pytest.approx(expected, rel=1e-12), ch


def test_the_log_is_read_in_the_model_s_angle_convention():
    from analysis.identification.fit import _read_runs

    t, x, th, u = _good()
    xd, thd = np.cos(t), np.sin(t)
    s = Settings(theta_offset=math.pi, theta_sign=-1)
    runs = _read_runs(t, x, math.pi - th, u, xd, thd, s)
    assert np.allclose(runs.theta, th, rtol=0, atol=1e-15)
    assert np.array_equal(runs.x, x) and np.array_equal(runs.u, u) and np.array_equal(runs.t, t)
    assert np.array_equal(runs.x_dot[0], xd) and np.array_equal(runs.theta_dot[0], -thd)
    assert list(runs.bounds) == [0, 400] and runs.bounds.dtype == np.int64
    two = _read_runs([t, t[:300]], [x, x[:300]], [th, th[:300]], [u, u[:300]], None, None,
                     Settings())
    assert list(two.bounds) == [0, 400, 700] and two.x_dot == [None, None]
    assert two.theta_dot == [None, None] and np.array_equal(two.theta, np.r_[th, th[:300]])
    with pytest.raises(ValueError, match=r"^column theta_dot: has 399 rows, column t has 400$"):
        _read_runs(t, x, th, u, None, thd[:-1], Settings())
    with pytest.raises(ValueError, match=r"^run 2: column x_dot: has 299 rows, column t has "
                                         r"300$"):
        _read_runs([t, t[:300]], [x, x[:300]], [th, th[:300]], [u, u[:300]],
                   [None, xd[:299]], None, Settings())
    with pytest.raises(ValueError, match=r"^u: t is a list of 2 runs, so u must be a list of 2 "
                                         r"columns too$"):
        _read_runs([t, t], [x, x], [th, th], [u], None, None, Settings())
    with pytest.raises(ValueError, match=r"^theta is a list of runs but t is one column; give t "
                                         r"as a list of runs too$"):
        _read_runs(t, x, [th, th], u, None, None, Settings())
    with pytest.raises(ValueError, match=r"^x_dot is a list of runs but t is one column"):
        _read_runs(t, x, th, u, [xd, xd], None, Settings())


class _LinearProblem:
    """A least-squares problem ``r(z) = A z - b`` in the fit's block form: ``n_p``
    physical parameters and one segment of four initial states (the columns after them)."""

    jacobian_runs = 7

    def __init__(self, A, b, n_p):
        self.A, self.b, self.n_p = A, b, n_p

    def residuals(self, z):
        return self.A @ z - self.b

    def jacobian(self, z):
        return self.A[:, :self.n_p], self.A[:, self.n_p:]

    def normal_equations(self, jac, r):
        Jp, D = jac
        return Jp.T @ Jp, (Jp.T @ D)[None], (D.T @ D)[None], Jp.T @ r, (D.T @ r)[None]


def _marquardt_by_hand(A, b, z, lo, hi, max_iter, runs=7, singular_below=0.0):
    """Levenberg-Marquardt as the fit's notes state it, on the whole matrix: the step solves
    ``(J^T J + lam diag(J^T J)) dz = -J^T r`` projected onto the bounds; lam starts at 1e-3,
    is multiplied by 10 until a step lowers the cost (up to 1e12) and divided by 10 (down
    to 1e-12) after one that does; it stops when no step lowers the cost or the cost's
    relative reduction is below 1e-10. Counts the runs: one a trial, ``runs`` a Jacobian,
    one for the start and a last Jacobian for the covariance. A system taken as singular
    (lam below ``singular_below``) is retried with lam ten times larger, without a run."""
    r = A @ z - b
    cost, lam, nfev = 0.5 * float(r @ r), 1e-3, 1
    H = A.T @ A
    for _ in range(max_iter):
        nfev += runs
        g = A.T @ r
        while lam < 1e12:
            if lam < singular_below:
                lam *= 10.0
                continue
            zn = np.clip(z + np.linalg.solve(H + lam * np.diag(np.diag(H)), -g), lo, hi)
            rn = A @ zn - b
            nfev += 1
            cn = 0.5 * float(rn @ rn)
            if cn < cost:
                break
            lam *= 10.0
        else:
            return z, cost, nfev + runs, True, "no step reduces the residuals further (converged)"
        rel = (cost - cn) / cost
        z, r, cost, lam = zn, rn, cn, max(lam / 10.0, 1e-12)
        if rel < 1e-10:
            return (z, cost, nfev + runs, True,
                    "relative reduction of the residuals below 1e-10 (converged)")
    return z, cost, nfev + runs, False, f"stopped after {max_iter} iterations"


def test_levenberg_marquardt_follows_its_iteration_written_out():
    """On a linear problem with a residual left at the optimum, the fit's block solver gives
    the iterates, cost, run count and words of the whole-matrix iteration written out, and
    its covariance block is the Schur complement ``P - B S^-1 B^T``."""
    from analysis.identification.fit import _levenberg_marquardt

    rng = np.random.default_rng(2)
    A = rng.standard_normal((40, 6)) * np.array([1.0, 3.0, 0.5, 2.0, 1.0, 0.2])
    b = rng.standard_normal(40)
    z0 = np.full(6, 5.0)
    free = np.full(6, np.inf)
    for max_iter in (1, 2, 100):
        fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (-free, free), max_iter)
        z, cost, nfev, ok, words = _marquardt_by_hand(A, b, z0.copy(), -free, free, max_iter)
        assert fit.z == pytest.approx(z, rel=1e-9, abs=1e-12), max_iter
        assert fit.cost == pytest.approx(cost, rel=1e-9)
        assert (fit.nfev, fit.success, fit.message) == (nfev, ok, words), max_iter
    assert fit.success and fit.z == pytest.approx(np.linalg.lstsq(A, b, rcond=None)[0],
                                                  rel=1e-8)
    P, D, Jp = A[:, :2].T @ A[:, :2], A[:, 2:], A[:, :2]
    schur = P - Jp.T @ D @ np.linalg.inv(D.T @ D) @ D.T @ Jp
    assert fit.schur == pytest.approx(schur, rel=1e-9)
    # bounds: the first parameter held at 4.5 above its optimum, the rest free
    lo = np.r_[4.5, -free[1:]]
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (lo, free), 100)
    z, cost, nfev, ok, words = _marquardt_by_hand(A, b, z0.copy(), lo, free, 100)
    assert fit.z[0] == 4.5 and fit.z == pytest.approx(z, rel=1e-9)
    assert (fit.nfev, fit.message) == (nfev, words)
    # a system singular below lam = 0.05 (the solve raises): lam grows without a run
    import analysis.identification.fit as ident

    solve = ident._solve_blocks

    def singular_below(*blocks):
        if blocks[-1] < 0.05 and blocks[-1] > 0.0:
            raise np.linalg.LinAlgError("singular")
        return solve(*blocks)

    for max_iter in (1, 100):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(ident, "_solve_blocks", singular_below)
            fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (-free, free),
                                       max_iter)
        z, cost, nfev, ok, words = _marquardt_by_hand(A, b, z0.copy(), -free, free, max_iter,
                                                      singular_below=0.05)
        assert fit.z == pytest.approx(z, rel=1e-9, abs=1e-12), max_iter
        assert (fit.nfev, fit.success, fit.message) == (nfev, ok, words), max_iter
    # a cost below 1: the relative reduction is relative to the cost itself
    small = _LinearProblem(1e-3 * A, 1e-3 * b, 2)
    fit = _levenberg_marquardt(small, z0.copy(), (-free, free), 100)
    z, cost, nfev, ok, words = _marquardt_by_hand(1e-3 * A, 1e-3 * b, z0.copy(), -free, free,
                                                  100)
    assert cost < 1e-3 and fit.z == pytest.approx(z, rel=1e-9, abs=1e-12)
    assert (fit.nfev, fit.message) == (nfev, words)
    # a covariance the final solve cannot give is all zeros (every error infinite)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ident, "_solve_blocks", lambda *blocks: solve(*blocks) if blocks[-1] > 0
                   else (_ for _ in ()).throw(np.linalg.LinAlgError("singular")))
        fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (-free, free), 100)
    assert isinstance(fit.schur, np.ndarray) and fit.schur.shape == (2, 2)
    assert not fit.schur.any()
    # every unknown held at its bound: each step projects back onto the start, so none
    # lowers the cost: lam climbs from 1e-3 to 1e11 (15 trials) and reaches 1e12, where the
    # fit stops: one run for the start, a Jacobian (7), the 15 trials, the last Jacobian
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (z0, z0), 100)
    assert fit.success and fit.message == "no step reduces the residuals further (converged)"
    assert fit.nfev == 1 + 7 + 15 + 7 and np.array_equal(fit.z, z0)
    assert fit.cost == 0.5 * float((A @ z0 - b) @ (A @ z0 - b))
    # started at the optimum: it stays there (whichever way rounding ends it)
    best = np.linalg.lstsq(A, b, rcond=None)[0]
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), best, (-free, free), 100)
    assert fit.success and fit.z == pytest.approx(best, rel=1e-12)


def test_a_parameter_the_residuals_do_not_depend_on_stays_put():
    """A zero column (a parameter the log does not move): the scaling's floor keeps the
    system solvable, the parameter keeps its start and its Schur block is zero, which the
    fit reports as an infinite standard error."""
    from analysis.identification.fit import _levenberg_marquardt, _standard_errors

    rng = np.random.default_rng(5)
    A = rng.standard_normal((30, 6))
    A[:, 1] = 0.0
    b = rng.standard_normal(30)
    free = np.full(6, np.inf)
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), np.full(6, 2.0), (-free, free), 100)
    assert fit.z[1] == 2.0 and fit.success
    keep = [0, 2, 3, 4, 5]
    assert fit.z[keep] == pytest.approx(np.linalg.lstsq(A[:, keep], b, rcond=None)[0],
                                        rel=1e-8)
    assert fit.schur[1, 1] == 0.0 and fit.schur[0, 1] == 0.0
    se = _standard_errors(fit, 30)
    assert se[1] == math.inf
    # as many residuals as unknowns and one: one degree of freedom, and never fewer
    for n in (7, 6, 3):
        assert _standard_errors(fit, n)[0] == pytest.approx(se[0] * math.sqrt(24 / 1),
                                                            rel=1e-12), n
    import analysis.identification.fit as ident

    # by hand: s^2 = 2 cost / (13 - 3) = 0.2, a Schur block of 0.5 gives sqrt(0.2 / 0.5)
    small = ident._Fit(z=np.zeros(3), cost=1.0, schur=np.diag([0.5, 0.0]), nfev=1,
                       success=True, message="")
    assert list(_standard_errors(small, 13)) == [pytest.approx(math.sqrt(0.4), rel=1e-12),
                                                 math.inf]
    # an infinite cost gives infinite errors without a warning

    lost = ident._Fit(z=fit.z, cost=math.inf, schur=fit.schur, nfev=1, success=False,
                      message="")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert list(_standard_errors(lost, 30)) == [math.inf, math.inf]
    P, D, Jp = A[:, :1].T @ A[:, :1], A[:, 2:], A[:, :1]
    s2 = 2 * fit.cost / (30 - 6)
    reduced = (P - Jp.T @ D @ np.linalg.inv(D.T @ D) @ D.T @ Jp).item()
    assert se[0] == pytest.approx(math.sqrt(s2 / reduced), rel=1e-9)


def test_fit_percent_reads_any_numbers_as_floats():
    """Booleans (a logged switch) are numbers: 1 and 0, so the fit of [1, 0, 1] by ones is
    ``100 (1 - 1 / sqrt(2/3))``."""
    from analysis.identification.fit import fit_percent

    expected = 100.0 * (1.0 - 1.0 / math.sqrt(2.0 / 3.0))
    assert fit_percent([True, False, True], [True, True, True]) == pytest.approx(expected)
    assert fit_percent([1.0, 0.0, 1.0], [True, True, True]) == pytest.approx(expected)


def test_the_measured_velocities_are_the_first_guesses(short_log):
    """With one iteration a pass, the fit ends near its start: from the true velocities the
    log is met to rounding, from velocities 0.5 off it is not yet, whichever velocity is
    given off (a velocity not read would be guessed from the slopes instead)."""
    t, x, th, u, S = short_log
    one = Settings(max_iter=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for check in (lambda **v: validate(RIG, t, x, th, u, settings=one, **v),
                      lambda **v: identify(t, x, th, u, known=RIG,
                                           settings=Settings(fit=("l",), max_iter=1), **v)):
            right = check(x_dot=S[:, 1], theta_dot=S[:, 3])
            assert right.residual_rms["x"] < 1e-12 and right.residual_rms["theta"] < 1e-12
            for off in ({"x_dot": S[:, 1] + 0.5, "theta_dot": S[:, 3]},
                        {"x_dot": S[:, 1], "theta_dot": S[:, 3] + 0.5}):
                r = check(**off)
                assert max(r.residual_rms["x"], r.residual_rms["theta"]) > 1e-7, off


def test_a_second_run_starts_from_its_own_drive_as_the_first_does():
    """The paper's integrator starts a segment from the accelerations of the force before
    it; at a run's start there is none in the run, so its own is used. Two copies of one run
    fitted together are then two identical problems: their fits are equal."""
    a = _hanging_log(n=201)
    b = list(a[:4])
    b[3] = b[3].copy()
    two = [[a[i], b[i]] for i in range(4)]
    paper = Settings(integrator="paper", fit=("l",), segment=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = validate(RIG, *two, settings=paper)
        r = identify(*two, known=RIG, settings=paper)
    n = len(a[0])
    assert v.predicted[n:] == pytest.approx(v.predicted[:n], rel=1e-9, abs=1e-12)
    assert r.fitted[n:] == pytest.approx(r.fitted[:n], rel=1e-9, abs=1e-12)


def test_the_logged_force_is_applied_whatever_the_model_s_force_limit():
    """The log holds the force the actuator applied: a model whose force limit (30 N) is
    below the logged forces (up to 80 N) still meets the log to rounding."""
    t, x, th, u, S = _hanging_log()
    assert np.max(np.abs(u)) > 60.0
    low = dataclasses.replace(RIG, force_limit=30.0)
    v = validate(low, t, x, th, u)
    assert v.residual_rms["x"] < 1e-12 and v.residual_rms["theta"] < 1e-12
    r = identify(t, x, th, u, known=dataclasses.replace(low, l=0.9),
                 settings=Settings(fit=("l",)))
    assert r.estimates["l"] == pytest.approx(RIG.l, rel=1e-10)
    assert r.params.force_limit == 30.0


def test_the_problem_without_a_drive_before_takes_the_previous_sample_s():
    from analysis.identification.fit import _Problem

    t = np.arange(150) * 1e-3
    u = np.arange(150.0) + 1.0
    starts = np.array([0, 50, 100, 150])
    prob = _Problem(RIG, ("l",), t, t, t, u, starts, "paper", "rk4")
    assert list(prob.uprev) == [1.0, 50.0, 100.0]      # the first start: its own sample
    given = _Problem(RIG, ("l",), t, t, t, u, starts, "paper", "rk4", uprev=[7, 8, 9])
    assert list(given.uprev) == [7.0, 8.0, 9.0] and given.uprev.dtype == float


def test_the_model_runs_the_integrator_the_settings_name():
    """A log stepped by explicit Euler (``s + dt f(s)``, the reference physics) is met to
    rounding by the model run with ``integrator="euler"``, and not by RK4."""
    n, dt = 241, 5e-3
    t, _, _, u, _ = _hanging_log(n=n, dt=dt)
    S = np.empty((n, 4))
    S[0] = (0.0, 0.0, math.pi - 0.3, 0.0)
    for k in range(n - 1):
        S[k + 1] = S[k] + dt * ref_deriv(RIG, S[k], u[k])
    x, th = S[:, 0].copy(), S[:, 2].copy()
    euler = validate(RIG, t, x, th, u, settings=Settings(integrator="euler"))
    assert euler.residual_rms["x"] < 1e-12 and euler.residual_rms["theta"] < 1e-12
    rk4 = validate(RIG, t, x, th, u)
    assert rk4.residual_rms["theta"] > 1e-6
    r = identify(t, x, th, u, known=dataclasses.replace(RIG, l=0.9),
                 settings=Settings(fit=("l",), integrator="euler"))
    assert r.estimates["l"] == pytest.approx(RIG.l, rel=1e-10)


def test_the_run_count_is_every_run_of_the_model_the_iteration_made(short_log, monkeypatch):
    """``nfev`` counts the model's runs of the whole log inside the least-squares passes:
    each residual evaluation, ``2 (p + 4)`` of them a Jacobian (central differences by the
    p parameters and the four initial states); counted here by wrapping the residuals."""
    from analysis.identification.fit import _Problem

    calls = []
    inner = _Problem.residuals

    def counted(self, z):
        calls.append(1)
        return inner(self, z)

    monkeypatch.setattr(_Problem, "residuals", counted)
    t, x, th, u, _ = short_log
    r = identify(t, x, th, u, known=dataclasses.replace(RIG, l=0.9, M=6.0),
                 settings=Settings(fit=("l", "M")))
    assert r.nfev == len(calls) and r.nfev > 2 * 2 * (2 + 4)
    calls.clear()
    v = validate(RIG, t, x, th, u)
    assert v.nfev == len(calls)
    # both run the two passes: two least-squares iterations each
    import analysis.identification.fit as ident

    passes = []
    lm = ident._levenberg_marquardt
    monkeypatch.setattr(ident, "_levenberg_marquardt",
                        lambda *a: passes.append(1) or lm(*a))
    validate(RIG, t, x, th, u)
    assert len(passes) == 2
    identify(t, x, th, u, known=RIG, settings=Settings(fit=("l",)))
    assert len(passes) == 4


def test_a_voltage_of_gain_k_v_drives_the_model_as_the_force_k_v_times_it(short_log):
    """With no back-EMF the force is ``k_v V``: a log of ``V = F / 2`` on a gain of 2 is the
    force log itself, for every integrator (the paper's also starts each segment from the
    force before it)."""
    t, x, th, u, _ = short_log
    volt = dataclasses.replace(RIG, actuator="voltage", k_v=2.0, k_e=0.0)
    for integrator in ("paper", "rk4"):
        settings = Settings(integrator=integrator, max_iter=3)
        a = validate(volt, t, x, th, u / 2.0, settings=settings)
        b = validate(RIG, t, x, th, u, settings=settings)
        assert a.predicted == pytest.approx(b.predicted, rel=1e-9, abs=1e-12), integrator


def test_an_initial_state_the_residuals_do_not_depend_on_leaves_the_covariance_defined():
    """A zero column among a segment's initial states: its step is zero, and the covariance
    block of the physical parameters is the Schur complement over the other states."""
    from analysis.identification.fit import _levenberg_marquardt

    rng = np.random.default_rng(6)
    A = rng.standard_normal((30, 6))
    A[:, 4] = 0.0
    b = rng.standard_normal(30)
    free = np.full(6, np.inf)
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), np.full(6, 1.5), (-free, free), 100)
    assert fit.z[4] == 1.5 and fit.success
    Jp, D = A[:, :2], A[:, [2, 3, 5]]
    schur = Jp.T @ Jp - Jp.T @ D @ np.linalg.inv(D.T @ D) @ D.T @ Jp
    assert fit.schur == pytest.approx(schur, rel=1e-9)


# -- the fitting core's remaining choices, each by its words or a hand calculation ----------
def test_the_refusals_of_identify_name_every_name_and_the_type(short_log):
    from analysis.identification.fit import _plant_base

    t, x, th, u, _ = short_log
    with pytest.raises(ValueError) as info:
        identify(t, x, th, u, settings=Settings(fit=("Mp", "Lp")))
    assert str(info.value) == (
        "fit: cannot fit 'Mp', 'Lp' on the cart-pole; choose from M, m, l, J, b, mu, k_v, "
        "k_e, stiction_ratio, stribeck_velocity, mu_asymmetry (a mechanism's parameters need "
        "known=mechanism)")
    with pytest.raises(TypeError, match=r"^name must be a str, got int$"):
        identify(t, x, th, u, known=RIG, settings=Settings(fit=("l",)), name=3)
    # a friction that is a string but no model is refused by the fit's words too
    with pytest.raises(ValueError, match=r"^friction must be one of 'none', 'paper', "
                                         r"'coulomb', 'stiction', 'stribeck' or None; got "
                                         r"'sticky'$"):
        _plant_base(RIG, "sticky")


def test_a_fit_that_reaches_a_degenerate_plant_is_refused_naming_the_cause(short_log,
                                                                            monkeypatch):
    """A division by zero inside the model (a parameter driven to its bound) is a
    ValueError naming the fitted parameters and the cause, chained to it (compare_friction
    tells it from a bad log by that chain)."""
    import analysis.identification.fit as ident

    def degenerate(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(ident, "_two_passes", degenerate)
    t, x, th, u, _ = short_log
    with pytest.raises(ValueError) as info:
        identify(t, x, th, u, settings=Settings(fit=("M", "l")))
    assert str(info.value) == (
        "fit: the fit of M, l reached a degenerate plant (a parameter at its lower bound: "
        "ZeroDivisionError: float division by zero); fix a parameter through known or start "
        "nearer (initial=)")
    assert isinstance(info.value.__cause__, ZeroDivisionError)


class _Stop(Exception):
    """Raised by a spy once it has seen what it was called with."""


def _start_of(monkeypatch, *args, **kwargs):
    """What identify hands to its two passes: ``(z0, (lo, hi), warm, noise)``."""
    import analysis.identification.fit as ident

    seen = {}

    def spy(prob, z0, bounds, measured, max_iter, warm=False, noise=None):
        seen.update(z0=z0.copy(), bounds=bounds, warm=warm, noise=noise, prob=prob)
        raise _Stop

    monkeypatch.setattr(ident, "_two_passes", spy)
    with pytest.raises(_Stop):
        identify(*args, **kwargs)
    return seen


def test_the_start_lies_within_the_plant_s_ranges_and_a_hiding_dead_zone_starts_lower(
        short_log, monkeypatch):
    """The fit starts from ``known`` (or ``initial``) projected onto the bounds, which are
    the plant's own ranges (stiction_ratio in [1, STICTION_RATIO_MAX], mu_asymmetry in
    [-1, 1], masses and length positive, friction non-negative); a paper dead zone above
    most logged forces starts where three samples in four exceed it."""
    from plant.params import STICTION_RATIO_MAX

    t, x, th, u, _ = short_log
    fit = ("M", "l", "mu", "stiction_ratio", "stribeck_velocity", "mu_asymmetry")
    start = dataclasses.replace(RIG, friction="stribeck", M=1e-9, stribeck_velocity=1e-9,
                                stiction_ratio=2.0, mu_asymmetry=0.5)
    seen = _start_of(monkeypatch, t, x, th, u, known=start, settings=Settings(fit=fit))
    lo, hi = seen["bounds"]
    k = len(fit)
    assert list(hi[:k]) == [math.inf, math.inf, math.inf, STICTION_RATIO_MAX, math.inf, 1.0]
    assert lo[3] == 1.0 and lo[5] == -1.0 and lo[2] == 0.0
    assert lo[0] > 0.0 and lo[1] > 0.0 and lo[4] > 0.0
    assert np.all(np.isinf(lo[k:])) and np.all(np.isinf(hi[k:]))
    z0 = seen["z0"]
    raw = np.array([1e-9, RIG.l, RIG.mu, 2.0, 1e-9, 0.5])
    assert np.array_equal(z0[:k], np.clip(raw, lo[:k], hi[:k]))
    assert z0[0] > 1e-9 and z0[4] > 1e-9                # below their bounds: raised to them
    # a stick-slip model's passes weigh by the log's own noise; the paper's do not
    assert list(seen["noise"]) == [noise_rms(x), noise_rms(th)] and seen["warm"] is False
    for friction in ("coulomb", "stiction"):
        seen = _start_of(monkeypatch, t, x, th, u, known=RIG,
                         settings=Settings(fit=("l",), friction=friction))
        assert list(seen["noise"]) == [noise_rms(x), noise_rms(th)], friction
    seen = _start_of(monkeypatch, t, x, th, u, known=RIG, settings=Settings(fit=("l",)))
    assert seen["noise"] is None
    # mu = 0.5: a dead zone of 49 N that hides most of the forces (RMS 45 N)
    high = dataclasses.replace(RIG, mu=0.5)
    weight = high.total_mass * high.g
    assert np.mean(np.abs(u) > high.mu * weight) < 0.5
    seen = _start_of(monkeypatch, t, x, th, u, known=high, settings=Settings(fit=("mu", "l")))
    mu0 = seen["z0"][0]
    assert mu0 < high.mu
    n = len(u)
    assert abs(np.sum(np.abs(u) > mu0 * weight) - 0.75 * n) <= 1.0    # 3 in 4 exceed it
    # initial= is the start, over known's value, and it is lowered as well
    seen = _start_of(monkeypatch, t, x, th, u, known=RIG,
                     settings=Settings(fit=("mu", "l"), initial={"mu": 0.5, "l": 0.7}))
    assert seen["z0"][0] == mu0 and seen["z0"][1] == 0.7
    # a dead zone the forces pass stays; a Coulomb cart has no dead zone on the input
    seen = _start_of(monkeypatch, t, x, th, u, known=dataclasses.replace(RIG, mu=0.01),
                     settings=Settings(fit=("mu", "l")))
    assert seen["z0"][0] == 0.01
    seen = _start_of(monkeypatch, t, x, th, u, known=high,
                     settings=Settings(fit=("mu", "l"), friction="coulomb"))
    assert seen["z0"][0] == 0.5
    # through a voltage: the dead zone compares with the force k_v V
    volt = dataclasses.replace(high, actuator="voltage", k_v=2.0, k_e=0.0)
    seen = _start_of(monkeypatch, t, x, th, u / 2.0, known=volt,
                     settings=Settings(fit=("mu", "l")))
    assert seen["z0"][0] == pytest.approx(mu0, rel=1e-12)


def test_a_fit_from_given_states_runs_only_the_second_pass(short_log, monkeypatch):
    """Given the segments' initial states (a simpler model's solution), the fit starts its
    segments there and runs only the second, residual-weighed pass: from the true states
    and l off by 0.1, l comes back; the run count is the model's runs of that pass."""
    import analysis.identification.fit as ident

    t, x, th, u, S = short_log
    passes, calls = [], []
    lm, inner = ident._levenberg_marquardt, ident._Problem.residuals
    monkeypatch.setattr(ident, "_levenberg_marquardt",
                        lambda prob, z, *a: passes.append(z.copy()) or lm(prob, z, *a))
    monkeypatch.setattr(ident._Problem, "residuals",
                        lambda self, z: calls.append(1) or inner(self, z))
    starts = [0, 100]
    states = S[starts].ravel().tolist()           # flat: read as (segments, 4)
    r = ident._identify(t, x, th, u, known=dataclasses.replace(RIG, l=0.9),
                        settings=Settings(fit=("l",)), x_dot=None, theta_dot=None,
                        name="warm", states=states)
    assert len(passes) == 1
    assert np.array_equal(passes[0], np.r_[0.9, S[starts].ravel()])
    assert r.estimates["l"] == pytest.approx(RIG.l, rel=1e-10)
    assert r.nfev == len(calls)
    assert r.params.name == "warm"


def test_the_dead_zone_warning_names_what_is_fitted_and_only_under_the_paper_s_friction():
    """A hanging rod shaken inside the dead zone (21.6 N) with three pulses of 60 N among
    242 samples (1.2 %): a fit of mu, or of a mass, warns naming them with the fraction; a
    fit of l alone, or a model without friction, has no dead zone to warn of; at exactly
    2 % (5 of 250) there is no warning. The warning points at the caller's line."""
    c = RIG.coulomb_force
    t, _, _, u, _ = _hanging_log(n=242, amplitude=0.3 * c)
    assert np.max(np.abs(u)) < c
    u[[20, 100, 180]] = 60.0
    log = _spiked_log(u)[:4]

    def dead(fit, known=RIG, friction=None, data=log):
        settings = Settings(fit=fit, friction=friction)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = identify(*data, known=known, settings=settings)
            line = sys._getframe().f_lineno - 1               # the line of the call
        said = [w for w in caught if "dead zone" in str(w.message)]
        for w in said:
            assert w.category is IdentifiabilityWarning
            assert (w.filename, w.lineno) == (__file__, line)
        return r, [str(w.message) for w in said]

    for fit, named in ((("mu", "l"), "mu"), (("m", "l"), "m"), (("M", "m"), "M, m")):
        r, said = dead(fit)
        zone = r.params.coulomb_force
        assert zone == pytest.approx(c, rel=1e-6), fit          # the rig's, fitted
        assert said == [f"{named}: only 1.2 % of the samples have |u| above the dead zone "
                        f"mu (M+m) g = {zone:.4g} N; excite the cart with larger forces"], fit
    assert dead(("l",))[1] == []
    assert dead(("M", "l"), friction="none")[1] == []
    t5, _, _, u5, _ = _hanging_log(n=250, amplitude=0.3 * c)
    u5[[20, 70, 120, 170, 220]] = 60.0
    assert np.mean(np.abs(u5) > c) == 0.02
    assert dead(("M", "l"), data=_spiked_log(u5)[:4])[1] == []
    # no dry friction (mu = 0): only the samples with a force at all count, |u| > 0
    free = dataclasses.replace(RIG, mu=0.0)
    u0 = np.zeros(242)
    u0[[20, 100, 180]] = 60.0
    r, said = dead(("M", "l"), known=free, data=_spiked_log(u0, params=free)[:4])
    assert said == ["M: only 1.2 % of the samples have |u| above the dead zone mu (M+m) g = "
                    "0 N; excite the cart with larger forces"]


def test_a_parameter_the_log_hardly_moves_is_named_with_its_estimate_and_error():
    """Noisy encoders (3 mm, 0.03 rad) on a log whose forces seldom pass the dead zone: mu's
    standard error is over a quarter of mu (and under 0.25 itself, so it is the relative
    error that counts); l, pinned by the rod's swing, is not named."""
    c = RIG.coulomb_force
    t, _, _, u, _ = _hanging_log(n=242, amplitude=0.3 * c)
    u[[20, 100, 180]] = 60.0
    t, x, th, u, _ = _spiked_log(u)
    rng = np.random.default_rng(1)
    x = x + 3e-3 * rng.standard_normal(x.size)
    th = th + 3e-2 * rng.standard_normal(th.size)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(t, x, th, u, known=RIG, settings=Settings(fit=("mu", "l")))
    mu, se = r.estimates["mu"], r.stderr["mu"]
    assert 0.25 * mu < se < 0.25 and r.stderr["l"] < 0.25 * r.estimates["l"]
    said = [w for w in caught if "not identified" in str(w.message)]
    assert [str(w.message) for w in said] == [
        f"mu: not identified by this log (estimate {mu:.4g}, standard error {se:.3g}); excite "
        "it more or fix it through known"]
    assert said[0].category is IdentifiabilityWarning and said[0].filename == __file__


def test_a_still_log_is_explained_and_its_parameters_are_not_identified():
    """The rod balanced exactly upright, the cart at rest, no force: the model meets the
    log exactly (no ModelFitWarning, though the log's noise is zero too), and no sample
    moves l, whose standard error is infinite: named as not identified."""
    t = np.arange(200) * 5e-3
    z = np.zeros(200)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(t, z, z, z, known=RIG, settings=Settings(fit=("l",)))
    assert r.residual_rms == {"x": 0.0, "theta": 0.0} and r.noise_rms == {"x": 0.0,
                                                                          "theta": 0.0}
    assert r.stderr["l"] == math.inf
    assert [(w.category, str(w.message)) for w in caught] == [
        (IdentifiabilityWarning, "l: not identified by this log (estimate 0.8, standard error "
                                 "inf); excite it more or fix it through known")]


def test_a_poor_fit_warning_points_at_the_caller(short_log):
    t, x, th, u, _ = short_log
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        identify(t, x, th, u, settings=Settings(fit=("M", "l"), friction="none"), known=RIG)
    poor = [w for w in caught if w.category is ModelFitWarning]
    assert len(poor) == 1 and poor[0].filename == __file__


def test_the_records_arrays_are_read_only(short_log):
    t, x, th, u, _ = short_log
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(t, x, th, u, known=RIG, settings=Settings(fit=("l",), max_iter=2))
        v = validate(RIG, t, x, th, u, settings=Settings(max_iter=2))
    for a in (r.t, r.measured, r.fitted, r.u, r.segment_starts, r.run_starts, v.t,
              v.measured, v.predicted, v.u, v.segment_starts, v.run_starts):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1


def test_the_segments_join_a_tail_under_half_a_segment_and_keep_one_at_least():
    from analysis.identification.fit import _segment_starts

    # 35 samples a segment: a tail of 17 (under 17.5) joins, one of 18 is its own
    assert list(_segment_starts(87, 1e-3, 0.035)) == [0, 35]
    assert list(_segment_starts(88, 1e-3, 0.035)) == [0, 35, 70]
    # one segment and a short tail: one segment
    assert list(_segment_starts(14, 1e-3, 0.01)) == [0]
    assert list(_segment_starts(15, 1e-3, 0.01)) == [0, 10]


def test_the_cart_s_mass_and_the_gain_k_v_without_m_are_fitted():
    """Only M, m and k_v together scale away; M and k_v, with m known, are refused by
    nothing."""
    t, x, th, u = _good()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = identify(t, x, th, u, known=MOTOR_RIG, settings=Settings(fit=("M", "k_v"),
                                                                     max_iter=1))
    assert r.fit == ("M", "k_v")


def test_noise_rms_reads_booleans_and_counts_steps_above_1e_12_of_the_signal():
    """A logged switch is 1 and 0: ``[0, 1, 0, 1, ...]`` has second differences +-2, RMS
    ``2 / sqrt(6)``. A step of 1e-11 of the signal's size is a step (so a staircase with it
    is none), one of 1e-13 is not."""
    flips = np.arange(40) % 2 == 1
    assert noise_rms(flips) == pytest.approx(2.0 / math.sqrt(6.0), rel=1e-12)
    q = 1e-3
    ten = q * (np.arange(55) // 5)                      # the staircase of ten steps
    assert noise_rms(ten) == pytest.approx(q / math.sqrt(12.0), rel=1e-12)
    size = float(np.max(ten))
    for jitter, floor in ((1e-11, False), (1e-13, True)):
        y = ten + jitter * size * (np.arange(55) % 2)
        d2 = np.diff(y, 2)
        plain = math.sqrt(np.mean(d2 * d2) / 6.0)
        assert plain < q / math.sqrt(12.0)
        assert noise_rms(y) == pytest.approx(q / math.sqrt(12.0) if floor else plain,
                                             rel=1e-9), jitter


class _TwoChannels(_LinearProblem):
    """Two measured channels of a linear model, ``A0 z`` and ``A1 z`` (the state columns 0
    and 2 of ``simulate``), each residual weighed by its channel's ``w``: the problem
    :func:`_two_passes` reweighs, in the fit's block form (``n_p`` parameters, one
    segment of four)."""

    rows = (0, 2)

    def __init__(self, A0, A1, y0, y1, n_p):
        super().__init__(np.vstack([A0, A1]), np.r_[y0, y1], n_p)
        self.A0, self.A1, self.y0, self.y1 = A0, A1, y0, y1
        self.w = np.ones(2)
        self.calls = self.jacobians = 0

    def simulate(self, z):
        s = np.zeros((len(self.y0), 4))
        s[:, 0], s[:, 2] = self.A0 @ z, self.A1 @ z
        return s

    def residuals(self, z):
        self.calls += 1
        return np.r_[(self.A0 @ z - self.y0) * self.w[0], (self.A1 @ z - self.y1) * self.w[1]]

    @property
    def runs(self):
        """The model's runs so far: one a residual, ``jacobian_runs`` a Jacobian."""
        return self.calls + self.jacobian_runs * self.jacobians

    def jacobian(self, z):
        self.jacobians += 1
        A = np.vstack([self.A0 * self.w[0], self.A1 * self.w[1]])
        return A[:, :self.n_p], A[:, self.n_p:]


def _weighted_lstsq(A0, A1, y0, y1, w):
    return np.linalg.lstsq(np.vstack([A0 * w[0], A1 * w[1]]), np.r_[y0 * w[0], y1 * w[1]],
                           rcond=None)[0]


def _two_passes_by_hand(A0, A1, y0, y1, w1):
    """The weighted least-squares solution for ``w1``, then for the inverse RMS of its
    residuals per channel: ``(z, w)`` of the second."""
    z1 = _weighted_lstsq(A0, A1, y0, y1, w1)
    w = 1.0 / np.array([math.sqrt(np.mean((A0 @ z1 - y0) ** 2)),
                        math.sqrt(np.mean((A1 @ z1 - y1) ** 2))])
    return _weighted_lstsq(A0, A1, y0, y1, w), w


@pytest.mark.parametrize("seed,noise,kept", [
    (0, (0.1, 1e-3), "noise"),     # the noise-weighed start wins by far (chi^2 1e4 lower)
    (2, (1e-3, 0.1), "noise"),     # by 1.6e-8 of chi^2
    (0, (1e-3, 0.1), "motion"),    # the motion-weighed start wins by 1.0e-8
])
def test_the_stick_slip_passes_keep_the_start_of_lower_chi_square(seed, noise, kept):
    """Two channels the model cannot both meet (``y0`` and ``y1`` from different ``z``):
    the two passes run from the weights of the motion (``1 / std``) and from those of the
    noise (``1 / noise``), each followed by the pass weighed by its own residual RMS; the
    fit kept is the one of lower ``sum((residual / noise)^2)``, with its weights, and the
    run count is both runs'. The expected fits are weighted least squares by lstsq."""
    from analysis.identification.fit import _two_passes

    rng = np.random.default_rng(seed)
    A0, A1 = rng.standard_normal((20, 6)), rng.standard_normal((20, 6))
    za, zb = rng.standard_normal(6), rng.standard_normal(6)
    y0, y1 = 1e-2 * A0 @ za, A1 @ zb
    noise = np.array(noise)
    motion = 1.0 / np.array([np.std(y0), np.std(y1)])
    runs = {"motion": _two_passes_by_hand(A0, A1, y0, y1, motion),
            "noise": _two_passes_by_hand(A0, A1, y0, y1, 1.0 / noise)}

    def chi2(z):
        return float(np.sum(((A0 @ z - y0) / noise[0]) ** 2)
                     + np.sum(((A1 @ z - y1) / noise[1]) ** 2))

    assert min(runs, key=lambda k: chi2(runs[k][0])) == kept
    other = "motion" if kept == "noise" else "noise"
    z_kept, w_kept = runs[kept]
    gap = np.max(np.abs(runs[other][0] - z_kept) / np.abs(z_kept))
    assert gap > 1e-6                                  # the two fits are told apart
    prob = _TwoChannels(A0, A1, y0, y1, 2)
    free = np.full(6, np.inf)
    res, nfev = _two_passes(prob, np.zeros(6), (-free, free), (y0, y1), 100,
                            noise=noise.copy())
    assert res.success
    assert np.max(np.abs(res.z - z_kept) / np.abs(z_kept)) < 0.1 * gap
    assert prob.w == pytest.approx(w_kept, rel=1e-6)
    assert nfev == prob.runs
    # without the noise: one run, from the motion
    prob = _TwoChannels(A0, A1, y0, y1, 2)
    res, nfev = _two_passes(prob, np.zeros(6), (-free, free), (y0, y1), 100)
    assert np.max(np.abs(res.z - runs["motion"][0]) / np.abs(z_kept)) < 0.1 * gap
    assert nfev == prob.runs


def test_a_warm_start_runs_the_second_pass_alone_weighed_at_the_start():
    """``warm``: z0 is already a solution, so only the pass weighed by the residual RMS at
    z0 runs (whatever the noise), and the run count is that pass's alone."""
    from analysis.identification.fit import _two_passes

    rng = np.random.default_rng(3)
    A0, A1 = rng.standard_normal((20, 6)), rng.standard_normal((20, 6))
    y0, y1 = A0 @ rng.standard_normal(6), A1 @ rng.standard_normal(6)
    z0 = _weighted_lstsq(A0, A1, y0, y1, np.array([1.0, 1.0]))
    w = 1.0 / np.array([math.sqrt(np.mean((A0 @ z0 - y0) ** 2)),
                        math.sqrt(np.mean((A1 @ z0 - y1) ** 2))])
    free = np.full(6, np.inf)
    for noise in (None, np.array([1e-3, 1e-1])):
        prob = _TwoChannels(A0, A1, y0, y1, 2)
        res, nfev = _two_passes(prob, z0, (-free, free), (y0, y1), 100, warm=True,
                                noise=noise)
        assert res.z == pytest.approx(_weighted_lstsq(A0, A1, y0, y1, w), rel=1e-9)
        assert prob.w == pytest.approx(w, rel=1e-12)
        assert nfev == prob.runs == res.nfev


def test_the_jacobian_is_central_differences_grouped_by_segment():
    """On residuals linear in ``z`` (``A z``) the grouped central differences are exact:
    ``Jp`` the parameters' columns, ``D[:, c]`` the sum over the segments of their ``c``-th
    state's columns. Each pair of runs moves one parameter by ``1e-4 |z_j|`` either way, or
    the ``c``-th state of every segment by ``1e-6 max(1, max |X0[:, c]|)``."""
    from analysis.identification.fit import _Problem

    t = np.arange(30) * 1e-3
    starts = np.array([0, 15, 30])
    prob = _Problem(RIG, ("M", "l"), t, t, t, t, starts, "paper", "rk4")
    rng = np.random.default_rng(7)
    A = rng.standard_normal((60, 2 + 8))
    seen = []

    def linear(z):
        seen.append(z.copy())
        return A @ z

    prob.residuals = linear
    z = np.r_[6.5, 0.5, 1.5, -3.0, 0.5, 0.2, -1.0, 2.0, 0.1, -0.1]
    Jp, D = prob.jacobian(z)
    assert Jp == pytest.approx(A[:, :2], rel=1e-6, abs=1e-9)
    assert D == pytest.approx(A[:, 2:6] + A[:, 6:10], rel=1e-6, abs=1e-9)
    steps = [1e-4 * 6.5, 1e-4 * 0.5, 1.5e-6, 3e-6, 1e-6, 1e-6]
    moved = [[0], [1], [2, 6], [3, 7], [4, 8], [5, 9]]
    assert len(seen) == prob.jacobian_runs == 2 * (2 + 4)
    for j, (h, where) in enumerate(zip(steps, moved)):
        plus, minus = seen[2 * j], seen[2 * j + 1]
        expected = np.zeros(10)
        expected[where] = h
        assert plus - z == pytest.approx(expected, rel=1e-9, abs=1e-15), j
        assert minus - z == pytest.approx(-expected, rel=1e-9, abs=1e-15), j


def test_marquardt_s_scaling_is_floored_at_1e_12_of_each_block_s_largest():
    """Orthogonal columns of squared norms ``d`` decouple the step: ``dz_j = -g_j / (d_j +
    lam max(d_j, 1e-12 max d))``, the floor taken over the parameters' block and over the
    states' block apart (``lam`` = 1e-3 at the first step). Columns of 1e-11 of their
    block's largest keep their own scaling; one of 1e-13 takes the floor."""
    from analysis.identification.fit import _levenberg_marquardt

    rng = np.random.default_rng(11)
    Q = np.linalg.qr(rng.standard_normal((30, 6)))[0]
    d = np.array([0.01, 1e-13, 0.01, 1e-13, 1e-15, 0.002])
    A = Q * np.sqrt(d)
    b = rng.standard_normal(30)
    free = np.full(6, np.inf)
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), np.zeros(6), (-free, free), 1)
    g = -(A.T @ b)
    scale = np.r_[np.maximum(d[:2], 1e-12 * d[:2].max()), np.maximum(d[2:], 1e-12 * d[2:].max())]
    assert scale[4] == 1e-14 and scale[1] == d[1]
    assert fit.z == pytest.approx(-g / (d + 1e-3 * scale), rel=1e-9)


def test_a_slow_descent_below_a_cost_of_one_is_judged_relative_to_the_cost():
    """An ill-conditioned linear problem (one singular value 1e-4 of the others) of cost
    2e-5: the reductions along the weak direction are some 1e-9 of the cost, so the
    iteration goes on for nine steps as written out (a reduction taken relative to a cost
    of one would stop it at the second, short of the optimum)."""
    from analysis.identification.fit import _levenberg_marquardt

    rng = np.random.default_rng(2)
    Q = np.linalg.qr(rng.standard_normal((40, 6)))[0]
    V = np.linalg.qr(rng.standard_normal((6, 6)))[0]
    A = 1e-3 * (Q * np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1e-4])) @ V.T
    b = 1e-3 * rng.standard_normal(40)
    z0 = np.full(6, 5.0)
    free = np.full(6, np.inf)
    fit = _levenberg_marquardt(_LinearProblem(A, b, 2), z0.copy(), (-free, free), 100)
    z, cost, nfev, ok, words = _marquardt_by_hand(A, b, z0.copy(), -free, free, 100)
    assert cost < 1e-4 and (fit.nfev, fit.message) == (nfev, words)
    assert nfev > 1 + 7 * 9
    assert fit.z == pytest.approx(z, rel=1e-9, abs=1e-12)
    assert fit.cost == pytest.approx(0.5 * float(b @ b - b @ A @ np.linalg.lstsq(A, b,
                                                                                rcond=None)[0]),
                                     rel=1e-6)
