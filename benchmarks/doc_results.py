"""Generate ``docs/results.md``: every result the documentation states, from the run that
produces it.

A *result* is a number a run produces (a balance time, a peak force, an RMSE, a margin, a
tuned gain); definitions and inputs (dt = 1 ms, the 500 N limit, the tolerances) are not.
Each section below is one run, described on the page, and returns its results as
:class:`Result` records; the page prints them in tables. ``tests/test_doc_results.py``
recomputes the fast sections and compares them with the page, and compares every number the
other pages state inline with the result it quotes, so a changed result fails a test
instead of leaving a stale claim.

Three parts, each regenerated only when asked (a part not asked for is kept from the page as
it stands):

* the results (fast, about half a minute: the test reruns them), always;
* the slow results (``--slow``: minutes; the MPC's swing-up, the MAE tunings and the
  filters' consistency on encoders; ``--slow NAME ...`` reruns only the sections of those
  function names and keeps the others from the page);
* the timings (``--timings``: wall times of ``cartpole report`` and of the MPC's Monte Carlo,
  measured on the machine that runs this, named on the page; not tested).

Run: ``python benchmarks/doc_results.py [--slow [NAME ...]] [--timings] [--out docs/results.md]``.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))                     # this checkout's packages, run as a script
sys.path.insert(1, str(ROOT / "benchmarks"))

import bench_coloured_quantisation as colour_bench  # noqa: E402
import bench_estimation_consistency as consistency_bench  # noqa: E402
PAGE = ROOT / "docs" / "results.md"
COMMAND = "python benchmarks/doc_results.py"
#: Marks the start of each part on the page (the text up to the next mark is the part).
PART_MARK = "<!-- part: {} -->"
PARTS = ("results", "slow", "timings")


@dataclass(frozen=True)
class Result:
    """One number a run produces.

    Attributes
    ----------
    key : str
        Stable identifier (``"swingup.rk4.balance_time"``): tests and pages refer to it.
    what : str
        What the number is, for the page.
    value : float
    unit : str
    fmt : str
        Format specification the page prints the value with.
    """

    key: str
    what: str
    value: float
    unit: str
    fmt: str

    @property
    def text(self) -> str:
        """The value as the page prints it."""
        return format(self.value, self.fmt)


@dataclass(frozen=True)
class Section:
    """One run and its results.

    Attributes
    ----------
    anchor : str
        Heading of the section on the page (its anchor is derived from it).
    run : str
        The run, as a reader would repeat it.
    results : tuple of Result
    """

    anchor: str
    run: str
    results: tuple


def _paper_plant():
    from plant import PAPER, CartPole
    return CartPole(PAPER)


def swing_up() -> Section:
    """``SwingUp`` on the paper's plant from hanging, with RK4 and the paper's integrator.

    Returns
    -------
    Section
    """
    from controllers import SwingUp
    from controllers.swingup import MODE_BALANCE, MODE_SWING

    from analysis import simulate
    from analysis.evaluation.metrics import time_saturated, time_to_balance

    plant = _paper_plant()
    limit = plant.params.force_limit
    out = []
    for integ in ("rk4", "paper"):
        tr = simulate(plant, SwingUp(plant), [0, 0, 3.14159, 0], 10.0, integrator=integ)
        mode, u, t = tr.info["mode"], tr.u, tr.t[:-1]
        key = f"swingup.{integ}."
        name = "RK4" if integ == "rk4" else "the paper's integrator"
        out += [
            Result(key + "balance_time", f"time to balance, |theta| < 0.01 rad for good "
                   f"({name})", time_to_balance(tr), "s", ".2f"),
            Result(key + "catch_time", f"hand-over to the LQR, |theta| < 0.8 rad ({name})",
                   float(t[mode == MODE_BALANCE][0]), "s", ".3f"),
            Result(key + "max_abs_x", f"largest cart excursion max |x| ({name})",
                   float(np.abs(tr.s[:, 0]).max()), "m", ".2f"),
            Result(key + "peak_force", f"peak force max |u| ({name})",
                   float(np.abs(u).max()), "N", ".0f"),
            Result(key + "swing_peak_force", f"peak force of the swing phase ({name})",
                   float(np.abs(u[mode == MODE_SWING]).max()), "N", ".0f"),
            Result(key + "peak_command", f"largest command before saturation, the LQR "
                   f"after the catch ({name})", float(np.abs(tr.info["u_unsat"]).max()),
                   "N", ".0f"),
            Result(key + "time_saturated", f"time at the {limit:g} N limit ({name})",
                   time_saturated(tr, limit), "s", ".3f"),
        ]
    return Section("Swing-up", "`simulate(CartPole(PAPER), SwingUp(plant), [0, 0, 3.14159, "
                   "0], 10.0, integrator=...)`, dt = 1 ms", tuple(out))


def pid_on_encoders() -> Section:
    """The paper's RMSE-optimal PID from pi/4, full state against encoders.

    Returns
    -------
    Section
    """
    from plant import ENCODERS, FULL_STATE
    from controllers import PID
    from controllers.pid import PAPER_GAIN_SETS

    from analysis import compute_metrics, simulate

    plant = _paper_plant()
    gains = PAPER_GAIN_SETS["RMSE"]
    quantum = ENCODERS.resolution[ENCODERS.outputs.index("theta")]
    out = [Result("pid.d_per_count", "D term per count of the angle, |Kd| q / dt",
                  abs(gains[2]) * quantum / 1e-3, "N", ".1f")]
    for label, sensor, extra in (("full", FULL_STATE, {}), ("encoders", ENCODERS, {}),
                                 ("filtered", ENCODERS, {"derivative_filter": 100.0})):
        tr = simulate(plant, PID(*gains, **extra), [0, 0, math.pi / 4, 0], 15.0,
                      sensor=sensor)
        d, t = tr.info["d"], tr.t[:-1]
        late = t >= 10.0
        name = {"full": "full state", "encoders": "encoders",
                "filtered": "encoders, derivative_filter=100"}[label]
        key = f"pid.{label}."
        out += [
            Result(key + "rmse", f"RMSE of theta ({name})", compute_metrics(tr).rmse,
                   "rad", ".4f"),
            Result(key + "late_max_theta", f"max |theta| over the last 5 s ({name})",
                   float(np.abs(tr.s[tr.t >= 10.0, 2]).max()), "rad", ".3g"),
            Result(key + "d_rms", f"D term RMS over the run ({name})",
                   float(np.sqrt(np.mean(d ** 2))), "N", ".1f"),
            Result(key + "d_peak", f"D term peak, Kd theta0 / dt at the first sample "
                   f"({name})", float(np.abs(d).max()), "N", ".0f"),
            Result(key + "d_rms_after_1s", f"D term RMS from t = 1 s ({name})",
                   float(np.sqrt(np.mean(d[t >= 1.0] ** 2))), "N", ".3g"),
            Result(key + "d_rms_late", f"D term RMS over the last 5 s ({name})",
                   float(np.sqrt(np.mean(d[late] ** 2))), "N", ".3g"),
            Result(key + "d_peak_late", f"D term peak over the last 5 s ({name})",
                   float(np.abs(d[late]).max()), "N", ".4g"),
            Result(key + "d_nonzero_late", f"samples with D != 0 in the last 5 s, of "
                   f"{int(late.sum())} ({name})", float(np.count_nonzero(d[late])), "",
                   ".0f"),
        ]
    return Section("The paper's PID on encoders",
                   "`simulate(CartPole(PAPER), PID(-308.08, -63.55, -94.96), [0, 0, pi/4, "
                   "0], 15.0, sensor=...)`: the paper's run, its RMSE-optimal gains, the "
                   "exact state against `ENCODERS`", tuple(out))


def paper_run() -> Section:
    """The paper's run: where its PID's cart goes, the LQRs' rest points, the tuning.

    Returns
    -------
    Section
    """
    from controllers import LQR, PID
    from controllers.pid import PAPER_GAIN_SETS

    from analysis import simulate, tune_pid

    plant = _paper_plant()
    s0 = [0, 0, math.pi / 4, 0]
    pid = simulate(plant, PID(*PAPER_GAIN_SETS["RMSE"]), s0, 15.0)
    lqr = LQR(plant)
    rest = simulate(plant, lqr, s0, 15.0).s[-1, 0]
    fc = simulate(plant, LQR(plant, friction_compensation=True), s0, 15.0).s[-1, 0]
    tuned = tune_pid(plant)
    out = [
        Result("paper.pid_max_abs_x", "the paper's RMSE PID: max |x| over 15 s",
               float(np.abs(pid.s[:, 0]).max()), "m", ".2f"),
        Result("paper.pid_end_abs_x", "the paper's RMSE PID: |x| at 15 s",
               abs(float(pid.s[-1, 0])), "m", ".2f"),
        Result("paper.lqr_rest_x", "LQR: x at 15 s", float(rest), "m", ".4f"),
        Result("paper.lqr_dead_zone_x", "LQR: the dead zone's reach mu (M+m) g / |K_x|",
               plant.params.mu * (plant.params.M + plant.params.m) * plant.params.g
               / abs(float(np.ravel(lqr.K)[0])), "m", ".4f"),
        Result("paper.lqr_fc_rest_x", "LQR-fc (friction compensation): |x| at 15 s",
               abs(float(fc)), "m", ".2e"),
    ] + [Result(f"paper.tuned_{k}", f"tune_pid(plant).gains: {k}", float(g), "",
                ".4f") for k, g in zip(("kp", "ki", "kd"), tuned.gains)] + [
        Result("paper.tuned_rmse", "tune_pid(plant).fun: RMSE at the tuned gains",
               float(tuned.fun), "rad", ".6f")]
    return Section("The paper's run", "the paper's plant and run (`CartPole(PAPER)`, "
                   "theta0 = pi/4, 15 s, the paper's integrator), and `tune_pid(plant)`",
                   tuple(out))


def margins_section() -> Section:
    """Phase margins of the discrete LQR and of the LQG that runs it behind a Kalman filter.

    Returns
    -------
    Section
    """
    from controllers import LQG, LQR

    from analysis import margins

    from controllers import PID
    from controllers.lqr import default_weights
    from controllers.pid import PAPER_GAIN_SETS

    plant = _paper_plant()
    out = []
    for key, name, c in (("lqr_10ms", "LQR(plant, dt=0.01)", LQR(plant, dt=0.01)),
                         ("lqg", "LQG(plant)", LQG(plant))):
        m = margins(plant, c)
        out += [Result(f"margins.{key}.phase_margin", f"phase margin of {name}",
                       m.phase_margin, "deg", ".1f"),
                Result(f"margins.{key}.ms", f"Ms of {name}", m.ms, "", ".2f")]
    q, r, _ = default_weights(plant)
    weight = plant.params.total_mass * plant.params.g
    for key, name, c in (("lqr", "LQR(plant)", LQR(plant)),
                         ("lqr_full_force", "LQR(plant) with u_max = (M+m) g",
                          LQR(plant, Q=q, R=np.array([[1.0 / weight ** 2]])))):
        out.append(Result(f"margins.{key}.delay_margin", f"delay margin of {name}",
                          1e3 * margins(plant, c).delay_margin, "ms", ".0f"))
    pid = margins(plant, PID(*PAPER_GAIN_SETS["RMSE"]))
    out += [Result("margins.pid_rmse.crossover", "gain crossover of the paper's RMSE PID "
                   "(continuous)", pid.gain_crossover_frequency, "rad/s", ".0f"),
            Result("margins.pid_rmse.sampling_lag", "phase lag w dt / 2 of its 1 ms sampling "
                   "at that crossover", math.degrees(pid.gain_crossover_frequency * 1e-3 / 2),
                   "deg", ".1f")]
    return Section("Margins", "`margins(CartPole(PAPER), controller)`, the loop broken at "
                   "the plant input", tuple(out))


def sampled_p_loop() -> Section:
    """The paper's P controller read as the sampled law it runs, and its simulated growth.

    Returns
    -------
    Section
    """
    from plant import PAPER, CartPole
    from controllers import PID
    from controllers.pid import PAPER_GAIN_SETS

    from analysis import margins, simulate
    from analysis.linear.loops import SampledPID

    plant = _paper_plant()
    gains = PAPER_GAIN_SETS["P"]
    ms = margins(plant, SampledPID(PID(*gains, dt=1e-3)))
    out = [Result("sampled_p.predicted_rate", "growth rate ln|z| / dt of the sampled P loop "
                  "at 1 ms", math.log(np.max(np.abs(ms.closed_loop_poles))) / 1e-3, "1/s",
                  ".3f")]
    linear = CartPole(replace(PAPER, friction="none", mu=0.0))
    for integ in ("rk4", "paper", "semi-implicit"):
        tr = simulate(linear, PID(*gains), [0, 0, 0.01, 0], 15.0, integrator=integ,
                      record_info=False)
        th, t = np.abs(tr.s[:, 2]), tr.t
        early, late = t < 2.0, t > 13.0
        rate = math.log(th[late].max() / th[early].max()) / (t[late].mean() - t[early].mean())
        out.append(Result(f"sampled_p.{integ}.rate", f"growth rate of the envelope, linear "
                          f"plant from 0.01 rad ({integ})", rate, "1/s",
                          ".1e" if integ == "semi-implicit" else ".3f"))
        tr = simulate(plant, PID(*gains), [0, 0, math.pi / 4, 0], 15.0, integrator=integ,
                      record_info=False)
        th, t = np.abs(tr.s[:, 2]), tr.t
        out += [Result(f"sampled_p.{integ}.first_peak", f"the paper's run from pi/4: max "
                       f"|theta| over the first 2 s ({integ})", float(th[t < 2.0].max()),
                       "rad", ".3f"),
                Result(f"sampled_p.{integ}.last_peak", f"the paper's run from pi/4: max "
                       f"|theta| over the last 2 s ({integ})", float(th[t > 13.0].max()),
                       "rad", ".3f")]
    rk4 = next(r for r in out if r.key == "sampled_p.rk4.rate")
    out.append(Result("sampled_p.rk4.rate_error", "RK4's growth rate against the predicted "
                      "one, relative", abs(rk4.value / out[0].value - 1.0), "", ".3f"))
    return Section("The sampled P loop", f"`SampledPID(PID{gains})` on `CartPole(PAPER)`; "
                   "simulated 15 s on the frictionless plant from 0.01 rad and on the "
                   "paper's plant from pi/4", tuple(out))


def stress() -> Section:
    """The report's delay and noise sweeps for the LQR-fc and the LQG.

    Returns
    -------
    Section
    """
    from analysis.experiments.lineup import standard_controllers
    from analysis.robustness.stress import delay_sweep, noise_sweep

    plant = _paper_plant()
    factories = standard_controllers(plant, names=["LQR-fc", "LQG"])
    delay = delay_sweep(plant, {"LQR-fc": factories["LQR-fc"]})
    noise = noise_sweep(plant, factories)
    level = int(np.flatnonzero(noise.levels == 1.0)[0])
    out = [Result("stress.lqr_fc.delay_failure", "LQR-fc: first loop delay that fails to "
                  "balance", delay.failure_level["LQR-fc"] * 1e3, "ms", ".0f"),
           Result("stress.lqr_fc.delay_margin", "LQR-fc: delay margin of the sampled loop",
                  delay.predicted_margin["LQR-fc"] * 1e3, "ms", ".1f")]
    for name in ("LQR-fc", "LQG"):
        out.append(Result(f"stress.{name.lower().replace('-', '_')}.noise1_force_rms",
                          f"{name}: median RMS force at noise level 1",
                          float(noise.force_rms[noise.row(name), level]), "N", ".0f"))
    return Section("Delay and noise sweeps", "`delay_sweep` and `noise_sweep` "
                   "(`analysis.robustness.stress`) on `CartPole(PAPER)` with the line-up's "
                   "factories, their default levels", tuple(out))


def kalman_poles() -> Section:
    """The default Kalman filter's error poles on the paper's plant from encoders at 10 ms.

    Returns
    -------
    Section
    """
    from plant import ENCODERS
    from controllers import KalmanFilter

    kf = KalmanFilter(_paper_plant(), ENCODERS, 0.01)
    pair = max(kf.poles, key=abs)                     # the slow complex pair
    real = [z.real for z in kf.poles if z.imag == 0.0]
    out = (Result("kalman.pair_abs", "|z| of the slow pair", abs(pair), "", ".3f"),
           Result("kalman.pair_time_constant", "its time constant -dt / ln|z|",
                  -0.01 / math.log(abs(pair)), "s", ".2f"),
           Result("kalman.negative_pole", "the real pole near z = -1", min(real), "", ".3f"),
           Result("kalman.fast_pole", "the pole near 0, |z|", min(abs(z) for z in real), "",
                  ".1e"))
    return Section("Kalman filter", "`KalmanFilter(CartPole(PAPER), ENCODERS, 0.01).poles`, "
                   "the default noise model", out)


def policy_match() -> Section:
    """A linear policy against the LQR it copies, 6 s from pi/4.

    Returns
    -------
    Section
    """
    from controllers import LQR, PolicyController

    from analysis import simulate

    plant = _paper_plant()
    lqr = LQR(plant, dt=0.01)
    policy = PolicyController(lambda obs: -lqr.K @ obs, dt=0.01)
    s0 = [0, 0, math.pi / 4, 0]
    a, b = simulate(plant, lqr, s0, 6.0), simulate(plant, policy, s0, 6.0)
    return Section("Policy controller", "`PolicyController(lambda obs: -lqr.K @ obs, dt=0.01)` "
                   "beside `LQR(plant, dt=0.01)`, `CartPole(PAPER)`, 6 s from pi/4",
                   (Result("policy.max_state_difference", "largest state difference",
                           float(np.abs(a.s - b.s).max()), "", ".1e"),))


def mechanism_models() -> Section:
    """The library mechanisms' scales and poles that the mechanism pages quote.

    Returns
    -------
    Section
    """
    from controllers.lqr import plant_scales
    from plant import linearize
    from plant.mechanisms import double_cart_pole, furuta

    double = double_cart_pole()
    T, L, F = plant_scales(double)
    p = double.params
    weight = (p["M"] + p["m1"] + p["m2"]) * p["g"]
    upright = max(z.real for z in np.asarray(linearize(furuta()).poles()))
    return Section("Mechanisms", "`controllers.lqr.plant_scales(double_cart_pole())` and the "
                   "poles of `plant.linearize(furuta())`", (
                       Result("mechanism.double.T", "double pendulum: the time scale T",
                              T, "s", ".4f"),
                       Result("mechanism.double.L", "double pendulum: the length scale L",
                              L, "m", ".2f"),
                       Result("mechanism.double.F", "double pendulum: the input scale F",
                              F, "N", ".1f"),
                       Result("mechanism.double.F_over_weight", "double pendulum: F over "
                              "the weight (M + m1 + m2) g", F / weight, "", ".1f"),
                       Result("mechanism.furuta.upright_pole", "Furuta pendulum: the "
                              "unstable pole of the upright linearisation", upright, "1/s",
                              ".1f")))


def measured_run_section() -> Section:
    """``measured_run`` on simulated rig logs: the model's rig and a longer rod.

    Returns
    -------
    Section
    """
    from analysis import simulate
    from analysis.rig.runner import rig_controller
    from plant import CTMS, ENCODERS, PAPER, CartPole
    from reports.pages.measured import measured_run

    dt, out = 0.01, []
    for key, name, rig in (("same", "a rig the model describes", CTMS),
                           ("longer", "a rig whose rod is 1.5 times as long",
                            replace(CTMS, l=1.5 * CTMS.l))):
        ctrl = rig_controller("LQG", CartPole(CTMS), ENCODERS, dt)
        tr = simulate(CartPole(rig), ctrl, [0.0, 0.0, 0.08, 0.0], 3.0, dt=1e-3,
                      integrator="rk4", sensor=ENCODERS, seed=1)
        k = np.arange(0, len(tr.u), int(round(dt / 1e-3)))
        rng = np.random.default_rng(0)
        y = np.array([ENCODERS.measure(tr.t[i], tr.s[i], rng) for i in k])
        log = {"t": tr.t[k], "x": y[:, 0], "theta": y[:, 2], "u": tr.u[k]}
        diff = measured_run(log, CTMS, "LQG").difference_rms
        out += [Result(f"measured.{key}.x_rms", f"RMS of log minus simulation, x ({name})",
                       1e3 * diff["x"], "mm", ".3g"),
                Result(f"measured.{key}.theta_rms", f"RMS of log minus simulation, theta "
                       f"({name})", 1e3 * diff["theta"], "mrad", ".3g")]
    ctrl = rig_controller("LQG", CartPole(PAPER), ENCODERS, dt)
    tr = simulate(CartPole(PAPER), ctrl, [0.0, 0.0, 0.08, 0.0], 10.0, dt=1e-3,
                  integrator="rk4", sensor=ENCODERS, seed=1)
    out.append(Result("measured.paper.limit_cycle", "the paper's plant (dry friction): max "
                      "|theta| over the last 5 of 10 s", float(np.abs(tr.s[tr.t >= 5.0, 2]).max()),
                      "rad", ".2f"))
    return Section("Measured run beside its simulation", "a 3 s log of `rig_controller(\"LQG\", "
                   "CartPole(CTMS), ENCODERS, 0.01)` from 0.08 rad on CTMS and on CTMS with a "
                   "rod 1.5 times as long (RK4, the encoders' samples at 100 Hz), read by "
                   "`reports.pages.measured.measured_run(log, CTMS, \"LQG\")`; and the same "
                   "LQG on the paper's plant for 10 s", tuple(out))


def mpc_swing_up() -> Section:
    """The line-up's MPC-swingup on the swing-up scenario (minutes).

    Returns
    -------
    Section
    """
    from analysis import SUITE_DIR, load_scenarios
    from analysis.evaluation.metrics import time_to_balance
    from analysis.experiments.compare import run_pair
    from analysis.experiments.lineup import standard_controllers

    plant = _paper_plant()
    suite = {s.name: s for s in load_scenarios(SUITE_DIR)}
    factory = standard_controllers(plant, names=["MPC-swingup"])["MPC-swingup"]
    row, tr = run_pair(suite["swing-up"], "MPC-swingup", factory)
    out = (Result("mpc_swingup.success", "a success (1) or not (0)", float(row.success), "",
                  ".0f"),
           Result("mpc_swingup.balance_time", "time to balance, |theta| < 0.01 rad for good",
                  time_to_balance(tr), "s", ".1f"),
           Result("mpc_swingup.max_abs_x", "largest cart excursion max |x|", row.max_abs_x,
                  "m", ".2f"),
           Result("mpc_swingup.peak_force", "peak force max |u|",
                  float(np.abs(tr.u).max()), "N", ".0f"))
    return Section("MPC swing-up", "the line-up's MPC-swingup on the swing-up scenario "
                   "(`cartpole compare --controllers MPC-swingup --only swing-up`, its QPs "
                   "bounded at 50 iterations)", out)


def mae_tunings() -> Section:
    """The paper's MAE tuning alone and with the Nelder-Mead refinement (minutes).

    Returns
    -------
    Section
    """
    from analysis import SearchSettings, tune_pid

    plant = _paper_plant()
    out = []
    for key, name, kwargs in (("paper", 'search=SearchSettings(refine=None)',
                               {"search": SearchSettings(refine=None)}),
                              ("refined", 'refine="auto"', {})):
        r = tune_pid(plant, objective="mae", **kwargs)
        out += [Result(f"mae.{key}_{k}", f'tune_pid(plant, objective="mae", {name}).gains: '
                       f"{k}", float(g), "", ".2f") for k, g in zip(("kp", "ki", "kd"),
                                                                     r.gains)]
        out.append(Result(f"mae.{key}_fun", f'tune_pid(plant, objective="mae", {name}).fun',
                          float(r.fun), "rad", ".6f"))
    return Section("MAE tunings", "`tune_pid(CartPole(PAPER), objective=\"mae\", ...)`",
                   tuple(out))


def identification_validation() -> Section:
    """``identify`` on 8 s of the simulated rig and ``validate`` on a held-out 3 s run, as
    docs/identification.md runs them (tens of seconds).

    Returns
    -------
    Section
    """
    from analysis import identify, validate
    from analysis.identification.excitation import excitation_log
    from plant import ENCODERS, PAPER
    from reports.examples.rig_log import RIG

    log = excitation_log(RIG, t_final=8.0, design=PAPER, seed=0)
    fit = identify(log["t"], log["x"], log["theta"], log["u"], known=PAPER)
    held = excitation_log(RIG, t_final=3.0, design=PAPER, seed=1)
    out = []
    for key, name, params in (("fit", "the identified model", fit.params),
                              ("heavier", "the cart 1.3 times as heavy",
                               replace(fit.params, M=1.3 * fit.params.M))):
        val = validate(params, held["t"], held["x"], held["theta"], held["u"])
        for ch in ("x", "theta"):
            out += [Result(f"validate.{key}.{ch}.fit_percent", f"fit of {ch}, % ({name})",
                           val.fit_percent[ch], "%", ".2f" if ch == "x" else ".1f"),
                    Result(f"validate.{key}.{ch}.noise_ratio", f"residual over the log's "
                           f"noise, {ch} ({name})", val.noise_ratio[ch], "",
                           ".2f" if key == "fit" else ".3g")]
    theta = held["theta"]
    quantum = ENCODERS.resolution[ENCODERS.outputs.index("theta")]
    out.append(Result("validate.theta_rms_counts", "the held-out run's theta, RMS about its "
                      "mean, in counts of the rod's encoder",
                      float(np.sqrt(np.mean((theta - theta.mean()) ** 2)) / quantum), "",
                      ".1f"))
    return Section("Identification and validation",
                   "`identify` on `excitation_log(RIG, t_final=8.0, design=PAPER, seed=0)` "
                   "with `known=PAPER`, then `validate` of its parameters (and of a cart 1.3 "
                   "times as heavy) on the held-out `seed=1` run of 3 s", tuple(out))


#: The Coulomb cart of the stick-slip section: the simulated rig with Karnopp's dry friction.
STICK_SLIP_MU = 0.05
#: Its start "off": each fitted parameter this factor of the truth (8 to 40 % off).
STICK_SLIP_OFF = {"M": 1.08, "m": 0.8, "l": 1.15, "mu": 1.4, "b": 0.7}


def stick_slip() -> Section:
    """``identify`` of a Coulomb cart (the rig with ``friction="coulomb"``, ``mu`` =
    :data:`STICK_SLIP_MU`) on a 3 s excitation log, from the truth and from a start
    :data:`STICK_SLIP_OFF`, with 0.5 s and 0.25 s segments, and ``validate`` of the true
    plant (tens of seconds).

    Returns
    -------
    Section
    """
    import warnings

    from analysis import identify, validate
    from analysis.identification.excitation import excitation_log
    from analysis.identification.fit import IdentificationSettings
    from plant import PAPER
    from reports.examples.rig_log import RIG

    true = replace(RIG, friction="coulomb", mu=STICK_SLIP_MU, name="coulomb rig")
    log = excitation_log(true, t_final=3.0, design=PAPER, seed=0)
    args = (log["t"], log["x"], log["theta"], log["u"])
    out = []
    for seg in (0.5, 0.25):
        val = validate(true, *args, settings=IdentificationSettings(segment=seg))
        out += [Result(f"stick.validate.{seg}.{ch}", f"the true plant, {seg} s segments: "
                       f"residual over the noise, {ch}", val.noise_ratio[ch], "", ".2f")
                for ch in ("x", "theta")]
    off = replace(true, **{k: f * getattr(true, k) for k, f in STICK_SLIP_OFF.items()})
    for start, where, known in (("truth", "the truth", true), ("off", "the start off", off)):
        for seg in (0.5, 0.25):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = identify(*args, known=known, settings=IdentificationSettings(
                    segment=seg, friction="coulomb"))
            for ch in ("x", "theta"):
                out.append(Result(f"stick.{start}.{seg}.{ch}", f"from {where}, {seg} s segments: "
                                  f"residual over the noise, {ch}",
                                  fit.residual_rms[ch] / fit.noise_rms[ch], "", ".2f"))
            out.append(Result(f"stick.{start}.{seg}.mu_error", f"from {where}, {seg} s segments: "
                              "the fitted mu's error, % of the truth",
                              100.0 * (fit.params.mu / true.mu - 1.0), "%", ".1f"))
    return Section("Stick-slip identification",
                   f"a Coulomb cart (`RIG` with `friction=\"coulomb\"`, `mu = {STICK_SLIP_MU}`) "
                   "on `excitation_log(..., t_final=3.0, design=PAPER, seed=0)`; `validate` "
                   "of the true plant, and `identify` with `friction=\"coulomb\"` from the "
                   "truth and from a start with M, m, l, mu, b at "
                   + ", ".join(f"{f:g}" for f in STICK_SLIP_OFF.values())
                   + " times the truth", tuple(out))


#: The worked example's commands (docs/identification.md), run in a fresh folder holding a
#: copy of ``reports/examples/mine.py``.
WORKED_EXAMPLE = (
    ("-m", "reports.examples.rig_log", "log.csv"),
    ("-m", "reports.cli", "identify", "log.csv", "--out", "rig.toml", "--plot", "fit.png"),
    ("-m", "reports.cli", "compare", "--params", "rig.toml", "--only", "paper", "3 m track",
     "--controllers", "PID-RMSE", "LQR", "LQR-fc", "MPC-track", "--controller",
     "Mine=mine:Mine"),
)
#: The worked example's comparison: its scenarios and controllers, in the order printed.
WORKED_SCENARIOS = ("paper", "3 m track")
WORKED_CONTROLLERS = ("PID-RMSE", "LQR", "LQR-fc", "MPC-track", "Mine")


def _worked_key(scenario: str, controller: str) -> str:
    return ("worked." + scenario.replace(" ", "_") + "." + controller.lower()
            .replace("-", "_") + ".")


@functools.lru_cache(maxsize=1)
def worked_output() -> str:
    """What the worked example's commands (:data:`WORKED_EXAMPLE`) print, run as a user runs
    them in a fresh folder holding a copy of ``reports/examples/mine.py`` (once per process:
    minutes).

    Returns
    -------
    str
    """
    import shutil
    import tempfile

    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), tmp, env.get("PYTHONPATH", "")])
        shutil.copy(ROOT / "reports" / "examples" / "mine.py", tmp)
        return "".join(subprocess.run([sys.executable, *cmd], env=env, cwd=tmp, check=True,
                                      capture_output=True, text=True).stdout
                       for cmd in WORKED_EXAMPLE)


def worked_example() -> Section:
    """The worked example of docs/identification.md, its commands run as a user runs them
    and their printed numbers read back (minutes).

    Returns
    -------
    Section
    """
    printed = worked_output()

    def one(pattern):
        found = re.findall(pattern, printed, flags=re.M)
        if len(found) != 1:
            raise RuntimeError(f"worked example: /{pattern}/ found {len(found)} times in "
                               f"the output:\n{printed}")
        return found[0]

    out = [Result("worked.log_max_abs_x", "the rig log's cart excursion",
                  float(one(rf"cart within {NUMBER} m")), "m", ".3f"),
           Result("worked.segments", "segments of the fit",
                  float(one(rf"samples, {NUMBER} segments")), "", ".0f")]
    for name in ("M", "m", "l", "mu", "b"):
        est, err = one(rf"^{name} +{NUMBER} +{NUMBER} ")
        out += [Result(f"worked.{name}.estimate", f"identified {name}", float(est), "",
                       ".6g"),
                Result(f"worked.{name}.stderr", f"standard error of {name}", float(err), "",
                       ".3g")]
    res = one(rf"residual RMS: x {NUMBER} m, theta {NUMBER} rad \(the log's noise: {NUMBER} m, "
              rf"{NUMBER} rad\)")
    out += [Result(f"worked.{k}", what, float(v), unit, ".3g") for (k, what, unit), v in zip(
        (("residual_x", "residual RMS of x", "m"), ("residual_theta", "residual RMS of theta",
                                                    "rad"),
         ("noise_x", "the log's noise in x", "m"), ("noise_theta", "the log's noise in theta",
                                                     "rad")), res)]
    for sc in WORKED_SCENARIOS:
        for ctrl in WORKED_CONTROLLERS:
            ok, cost, rmse, max_x = one(rf"^{re.escape(sc)} +{re.escape(ctrl)} +(yes|NO) +"
                                        rf"{_NUM} +{_NUM} +\S+ +\S+ +\S+ +{_NUM} ")
            key, name = _worked_key(sc, ctrl), f"({sc}, {ctrl})"
            out += [Result(key + "success", f"a success (1) or not (0) {name}",
                           float(ok == "yes"), "", ".0f"),
                    Result(key + "cost", f"cost J {name}", float(cost), "", ".4g"),
                    Result(key + "rmse", f"RMSE of theta {name}", float(rmse), "rad", ".4g"),
                    Result(key + "max_abs_x", f"max |x| {name}", float(max_x), "m", ".4g")]
    out.append(Result("worked.successes", "runs that succeed, of "
                      f"{len(WORKED_SCENARIOS) * len(WORKED_CONTROLLERS)}",
                      float(one(rf"^{NUMBER} of \d+ runs succeed")), "", ".0f"))
    return Section("Worked example", "the commands of docs/identification.md's worked example "
                   "(`python -m reports.examples.rig_log log.csv`, `cartpole identify log.csv "
                   "--out rig.toml --plot fit.png`, `cartpole compare --params rig.toml "
                   "--only paper \"3 m track\" --controllers PID-RMSE LQR LQR-fc MPC-track "
                   "--controller Mine=mine:Mine`), their printed numbers", tuple(out))


def _worked_claims(page: str) -> tuple:
    """The worked example's printed output on ``page``, each number tied to its result."""
    claims = [(page, rf"cart within {NUMBER} m of the centre", ("worked.log_max_abs_x",),
               "equal"),
              (page, rf"log.csv: 20001 samples, {NUMBER} segments", ("worked.segments",),
               "equal"),
              (page, rf"residual RMS: x {NUMBER} m, theta {NUMBER} rad \(the log's noise: "
                     rf"{NUMBER} m, {NUMBER} rad\)",
               ("worked.residual_x", "worked.residual_theta", "worked.noise_x",
                "worked.noise_theta"), "equal"),
              (page, rf"(?m)^{NUMBER} of 10 runs succeed", ("worked.successes",), "equal")]
    claims += [(page, rf"(?m)^{name} +{NUMBER} +{NUMBER} ",
                (f"worked.{name}.estimate", f"worked.{name}.stderr"), "equal")
               for name in ("M", "m", "l", "mu", "b")]
    for sc in WORKED_SCENARIOS:
        for ctrl in WORKED_CONTROLLERS:
            key = _worked_key(sc, ctrl)
            claims.append((page, rf"(?m)^{re.escape(sc)} +{re.escape(ctrl)} +\S+ +{_NUM} +"
                                 rf"{_NUM} +\S+ +\S+ +\S+ +{_NUM} ",
                           (key + "cost", key + "rmse", key + "max_abs_x"), "equal"))
    return tuple(claims)


#: Key of each plant and measurement model of the consistency table.
_NEES_PLANT_KEYS = {"PAPER, mu = 0": "paper_mu0", "CTMS": "ctms", "CTMS, b = 0": "ctms_b0",
                    "PAPER": "paper"}
_NEES_MODEL_KEYS = {"white": "white", "default": "default", "RN / 4": "rn4",
                    "consistent": "consistent"}


def _nees_key(plant: str, model: str) -> str:
    return f"nees.{_NEES_PLANT_KEYS[plant]}.{_NEES_MODEL_KEYS[model]}."


def estimation_consistency() -> Section:
    """The filters' NEES on quantised encoders: ``bench_estimation_consistency``'s table
    (minutes).

    Returns
    -------
    Section
    """
    out = []
    for r in consistency_bench.rows():
        key, name = _nees_key(r.plant, r.model), f"({r.plant}, {r.model})"
        out += [Result(key + "k_x", f"RN over the white model, x {name}", r.k[0], "", ".2f"),
                Result(key + "k_theta", f"RN over the white model, theta {name}", r.k[1], "",
                       ".2f")]
        if r.kf is not None:
            out.append(Result(key + "start_up", f"the KF's start-up {name}", r.start_up, "s",
                              ".2f"))
            for f, c in (("kf", r.kf), ("ekf", r.ekf)):
                label = f.upper()
                out += [Result(f"{key}{f}.mean", f"{label}: time-averaged NEES {name}",
                               c.mean, "", ".2f"),
                        Result(f"{key}{f}.n_eff", f"{label}: effective samples, of {c.n} "
                               f"{name}", c.n_eff, "", ".0f"),
                        Result(f"{key}{f}.lo", f"{label}: the 95 % band's lower end {name}",
                               c.lo, "", ".2f"),
                        Result(f"{key}{f}.hi", f"{label}: the 95 % band's upper end {name}",
                               c.hi, "", ".2f")]
            out.append(Result(key + "kf.beyond", f"KF: samples beyond chi2(4)'s 95 % bound "
                              f"{name}", 100.0 * r.kf.beyond, "%", ".1f"))
        out.append(Result(key + "phase_margin", f"LQG's phase margin {name}", r.phase_margin,
                          "deg", ".1f"))
    for (plant, f), cs in consistency_bench.seed_rows().items():
        key, name = _nees_seed_key(plant, f), f"({plant}, {f}, the consistent model)"
        out += [Result(f"{key}{seed}", f"time-averaged NEES, seed {seed} {name}", c.mean, "",
                       ".2f") for seed, c in zip(consistency_bench.SEEDS, cs)]
        out += [Result(key + "inside", f"seeds in their 95 % band {name}",
                       sum(c.consistent for c in cs), "", "d"),
                Result(key + "mean", f"mean over the seeds {name}",
                       float(np.mean([c.mean for c in cs])), "", ".3f")]
    return Section("Estimation consistency on encoders",
                   "`python benchmarks/bench_estimation_consistency.py`: the KF and the EKF on "
                   f"`ENCODERS` at {consistency_bench.DT * 1e3:g} ms, "
                   f"{consistency_bench.N_SAMPLES} samples of a closed loop driven by the "
                   "filter's own force noise", tuple(out))


def _nees_seed_key(plant: str, f: str) -> str:
    return f"nees.seeds.{_NEES_PLANT_KEYS[plant]}.{f.lower()}."


def _seed_claims(page: str) -> tuple:
    """A claim per line of the consistent model's table over the seeds on ``page``, as the
    benchmark prints it (:func:`bench_estimation_consistency.seed_table`)."""
    claims = []
    for plant in consistency_bench.SEED_PLANTS:
        for f, _ in consistency_bench.SEED_FILTERS:
            key = _nees_seed_key(plant, f)
            means = r"\s+".join([NUMBER] * len(consistency_bench.SEEDS))
            claims.append((page, rf"(?m)^{re.escape(plant)}\s+{f}\s+{means}\s+in band "
                                 rf"{NUMBER}/{len(consistency_bench.SEEDS)}\s+mean {NUMBER}$",
                           tuple(f"{key}{seed}" for seed in consistency_bench.SEEDS)
                           + (key + "inside", key + "mean"), "equal"))
    return tuple(claims)


def _consistency_claims(page: str) -> tuple:
    """A claim per line of the consistency table on ``page``, as the benchmark prints it
    (:func:`bench_estimation_consistency.table`), each number tied to its result."""
    claims = []
    for name, params in consistency_bench.PLANTS.items():
        frictionless = params.friction == "none" or params.mu == 0.0
        for model in consistency_bench.MODELS:
            if not frictionless and model == "RN / 4":
                continue
            key = _nees_key(name, model)
            head = rf"(?m)^{re.escape(name)}\s+{re.escape(model)}\s+{NUMBER}\s+{NUMBER}\s+"
            keys = [key + "k_x", key + "k_theta"]
            if frictionless:
                band = rf"{NUMBER}\s+{NUMBER}\s+{NUMBER}-{NUMBER}\s+"
                pattern = head + rf"{NUMBER}s\s+" + band + band + rf"{NUMBER}%\s+{NUMBER}$"
                keys += [key + "start_up"]
                keys += [f"{key}{f}.{v}" for f in ("kf", "ekf") for v in ("mean", "n_eff", "lo",
                                                                           "hi")]
                keys += [key + "kf.beyond"]
            else:
                pattern = head + rf"\(dry friction: not a Gaussian model\)\s+{NUMBER}$"
            claims.append((page, pattern, tuple(keys + [key + "phase_margin"]), "equal"))
    return tuple(claims)


def _colour_key(plant: str) -> str:
    return f"colour.{_NEES_PLANT_KEYS[plant]}."


def coloured_quantisation() -> Section:
    """The coloured quantisation model derived from the filter's model:
    ``bench_coloured_quantisation``'s tables (a minute).

    Returns
    -------
    Section
    """
    stats, table_rows = colour_bench.rows()
    out = []
    for name, m in stats.items():
        key, label = _colour_key(name), f"({name})"
        out += [Result(key + "theta_std", f"the rod's angle's standard deviation, quanta {label}",
                       m.theta_std, "", ".2f"),
                Result(key + "near_threshold", f"samples within a quarter quantum of a count's "
                       f"threshold {label}", 100.0 * m.near_threshold, "%", ".0f"),
                Result(key + "variance", f"the rod encoder's error variance over q^2 / 12 "
                       f"{label}", m.variance, "", ".2f")]
        for lag, r, rm in zip(colour_bench.SHOWN_LAGS, m.rho, m.rho_model):
            out += [Result(f"{key}rho.{lag}", f"its correlation at lag {lag}, measured {label}",
                           float(r), "", ".2f"),
                    Result(f"{key}rho_model.{lag}", f"its correlation at lag {lag}, the "
                           f"sawtooth series at the measured increment {label}", float(rm), "",
                           ".2f")]
        for state, pv, av in zip(("x", "x_dot", "theta", "theta_dot"), m.predicted, m.actual):
            out += [Result(f"{key}computed.{state}", f"{state}'s error variance computed with "
                           f"the measured autocovariance, over the measured {label}", float(pv),
                           "", ".3f"),
                    Result(f"{key}measured.{state}", f"{state}'s measured error variance over "
                           f"the claimed {label}", float(av), "", ".2f")]
    for r in table_rows:
        key, label = _colour_key(r.plant) + r.model + ".", f"({r.plant}, {r.model})"
        out.append(Result(key + "k_theta", f"the rod's factor {label}", r.k_theta, "", ".2f"))
        for f, c in (("kf", r.kf), ("ekf", r.ekf)):
            name = f.upper()
            out += [Result(f"{key}{f}.mean", f"{name}: time-averaged NEES {label}", c.mean, "",
                           ".2f"),
                    Result(f"{key}{f}.lo", f"{name}: the 95 % band's lower end {label}", c.lo,
                           "", ".2f"),
                    Result(f"{key}{f}.hi", f"{name}: the 95 % band's upper end {label}", c.hi,
                           "", ".2f")]
    return Section("Coloured quantisation model",
                   "`python benchmarks/bench_coloured_quantisation.py`: the rod encoder's "
                   "quantisation error on the closed loop with the default KF, and the "
                   "filters' NEES at the rod factor of the default and of the derived model",
                   tuple(out))


def _colour_claims(page: str) -> tuple:
    """A claim per line of ``bench_coloured_quantisation``'s tables on ``page``, as it prints
    them (:func:`bench_coloured_quantisation.table`)."""
    claims = []
    lags, states = colour_bench.SHOWN_LAGS, ("x", "x_dot", "theta", "theta_dot")
    for name in colour_bench.PLANTS:
        key = _colour_key(name)
        nums = r"\s+".join([NUMBER] * len(lags))
        pattern = (rf"(?m)^{re.escape(name)}\s+{NUMBER} q\s+{NUMBER}%\s+{NUMBER}\s+{nums}\s+"
                   rf"{nums}\s+"
                   + r"\s+".join([NUMBER] * 8) + "$")
        keys = [key + "theta_std", key + "near_threshold", key + "variance"]
        keys += [f"{key}rho.{lag}" for lag in lags] + [f"{key}rho_model.{lag}" for lag in lags]
        keys += [f"{key}computed.{s}" for s in states] + [f"{key}measured.{s}" for s in states]
        claims.append((page, pattern, tuple(keys), "equal"))
        for model in ("default",) + colour_bench.INCREMENTS:
            mkey = key + model + "."
            band = rf"{NUMBER}\s+{NUMBER}-{NUMBER}"
            claims.append((page, rf"(?m)^{re.escape(name)}\s+{model}\s+{NUMBER}\s+{band}\s+"
                                 rf"{band}\s+(?:yes|no), (?:yes|no)$",
                           (mkey + "k_theta",) + tuple(f"{mkey}{f}.{v}" for f in ("kf", "ekf")
                                                       for v in ("mean", "lo", "hi")),
                           "equal"))
    return tuple(claims)


#: The fast sections (the test reruns them) and the slow ones, in page order.
FAST = (swing_up, pid_on_encoders, paper_run, margins_section, sampled_p_loop, stress,
        kalman_poles, policy_match, mechanism_models, measured_run_section)
SLOW = (mpc_swing_up, mae_tunings, estimation_consistency, identification_validation,
        stick_slip, worked_example, coloured_quantisation)


NUMBER = r"(-?\d+(?:\.\d+)?(?:e-?\d+)?)"
#: A number as a table of the command line prints it (``2.959e+04`` too).
_NUM = r"(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"

#: Where other pages state a result inline: ``(page, pattern, keys, how)``. Each group of
#: ``pattern`` (a number as the page states it; the pattern matches exactly once) is the
#: result of its key, as ``tests/test_doc_results.py`` checks. ``how``: "equal" (to the
#: stated precision), "abs" (the magnitude, to the stated precision), "below" (the result is
#: below the stated bound), "percent below" (the result, as a percentage, is below it),
#: "order" ("about 1e-14": within a factor of ten).
CLAIMS = (
    ("README.md", rf"BFGS tuning: \({NUMBER}, {NUMBER}, {NUMBER}\)",
     ("paper.tuned_kp", "paper.tuned_ki", "paper.tuned_kd"), "equal"),
    ("docs/controllers.md", rf"for good \({NUMBER}\)", ("swingup.rk4.balance_time",), "equal"),
    ("docs/controllers.md", rf"the cart stays within {NUMBER} m", ("swingup.rk4.max_abs_x",),
     "equal"),
    ("docs/controllers.md", rf"the force reaches the plant's {NUMBER} N limit",
     ("swingup.rk4.peak_force",), "equal"),
    ("docs/estimation.md", rf"0 N, or {NUMBER} N per count", ("pid.d_per_count",), "equal"),
    ("docs/estimation.md", rf"N per count of the D term: {NUMBER}", ("pid.d_per_count",),
     "equal"),
    ("docs/estimation.md", rf"# {NUMBER} / {NUMBER} rad; {NUMBER} / {NUMBER} rad",
     ("pid.full.rmse", "pid.full.late_max_theta", "pid.encoders.rmse",
      "pid.encoders.late_max_theta"), "equal"),
    ("docs/estimation.md", rf"\({NUMBER} against {NUMBER} degrees of phase margin\)",
     ("margins.lqg.phase_margin", "margins.lqr_10ms.phase_margin"), "equal"),
    ("docs/report.md", rf"max \|x\| = {NUMBER} m > 3 m", ("paper.pid_max_abs_x",), "equal"),
    ("docs/report.md", rf"the cart ends {NUMBER} m away", ("paper.pid_end_abs_x",), "equal"),
    ("docs/stability.md", rf"\({NUMBER} /s at 1 ms\)", ("sampled_p.predicted_rate",), "equal"),
    ("docs/stability.md", rf"an RK4 simulation reproduces to {NUMBER} %",
     ("sampled_p.rk4.rate_error",), "percent below"),
    ("docs/stability.md", rf"grows at {NUMBER} /s", ("sampled_p.paper.rate",), "equal"),
    ("docs/stability.md", rf"\(peaks {NUMBER} -> {NUMBER} rad\)",
     ("sampled_p.paper.first_peak", "sampled_p.paper.last_peak"), "equal"),
    ("docs/stability.md", rf"decays slightly \({NUMBER} -> {NUMBER} rad\)",
     ("sampled_p.semi-implicit.first_peak", "sampled_p.semi-implicit.last_peak"), "equal"),
    ("docs/stability.md", rf"fails at {NUMBER} ms against a predicted {NUMBER} ms",
     ("stress.lqr_fc.delay_failure", "stress.lqr_fc.delay_margin"), "equal"),
    ("docs/stability.md", rf"spends {NUMBER} N RMS at level 1 where the full-state LQR-fc "
                          rf"spends {NUMBER} N",
     ("stress.lqg.noise1_force_rms", "stress.lqr_fc.noise1_force_rms"), "equal"),
    ("docs/reproduction.md", rf"returns \({NUMBER}, {NUMBER}, {NUMBER}\)",
     ("paper.tuned_kp", "paper.tuned_ki", "paper.tuned_kd"), "equal"),
    ("docs/reproduction.md", rf"rmse\.fun\) +# \({NUMBER}, {NUMBER}, {NUMBER}\)",
     ("paper.tuned_kp", "paper.tuned_ki", "paper.tuned_kd"), "equal"),
    ("docs/reproduction.md", rf"brings the cart to rest {NUMBER} m from the origin",
     ("paper.lqr_rest_x",), "abs"),
    ("docs/reproduction.md", rf"# {NUMBER} m, {NUMBER} m\n",
     ("paper.lqr_rest_x", "paper.lqr_dead_zone_x"), "equal"),
    ("docs/reproduction.md", rf"stops the cart within {NUMBER} m", ("paper.lqr_fc_rest_x",),
     "below"),
    ("docs/controllers.md", rf"print\(np.abs\(a.s - b.s\).max\(\)\) +# about {NUMBER}\n",
     ("policy.max_state_difference",), "order"),
    ("docs/controllers.md", rf"trajectory to about {NUMBER} \(states\)",
     ("policy.max_state_difference",), "order"),
    ("controllers/estimators/kalman.py", rf"are a pair at ``\|z\| = {NUMBER}`` \(about {NUMBER} s\)"
                                         rf", one at ``z = {NUMBER}``",
     ("kalman.pair_abs", "kalman.pair_time_constant", "kalman.negative_pole"), "equal"),
    ("controllers/lqr.py", rf"the delay margin is about\s+{NUMBER} ms; with ``u_max = "
                           rf"\(M\+m\) g`` the offset would be 3 cm but the delay margin "
                           rf"{NUMBER} ms",
     ("margins.lqr.delay_margin", "margins.lqr_full_force.delay_margin"), "equal"),
    ("analysis/linear/stability.py", rf"about {NUMBER} degrees at the crossover near {NUMBER} "
                                     rf"rad/s",
     ("margins.pid_rmse.sampling_lag", "margins.pid_rmse.crossover"), "equal"),
    ("analysis/linear/stability.py", rf"\({NUMBER} /s at\s+1 ms\)",
     ("sampled_p.predicted_rate",), "equal"),
    ("analysis/linear/stability.py", rf"\({NUMBER}\s+/s measured\)", ("sampled_p.paper.rate",),
     "equal"),
    ("docs/mechanism-control.md", rf"This prints `T = {NUMBER} s, L = {NUMBER} m, F = "
                                  rf"{NUMBER} N`",
     ("mechanism.double.T", "mechanism.double.L", "mechanism.double.F"), "equal"),
    ("docs/mechanism-control.md", rf"end to end, about {NUMBER} times the whole mechanism's",
     ("mechanism.double.F_over_weight",), "equal"),
    ("docs/mechanism-analysis.md", rf"upright pole is near {NUMBER} /s",
     ("mechanism.furuta.upright_pole",), "equal"),
    ("docs/rig.md", rf"the simulation of that plant stays within {NUMBER} mm and {NUMBER} mrad"
                    rf" RMS of the\s+log; on a rig whose rod is 1.5 times as long as the "
                    rf"model's, {NUMBER} mm and {NUMBER} mrad",
     ("measured.same.x_rms", "measured.same.theta_rms", "measured.longer.x_rms",
      "measured.longer.theta_rms"), "equal"),
    ("docs/rig.md", rf"limit cycle \(about\s+{NUMBER} rad\)", ("measured.paper.limit_cycle",),
     "equal"),
)

#: The same for the slow part, compared with this page's printed values.
SLOW_CLAIMS = (
    ("docs/mpc.md", rf"from {NUMBER} s, the cart within\n{NUMBER} m, the force at the "
                    rf"{NUMBER} N limit",
     ("mpc_swingup.balance_time", "mpc_swingup.max_abs_x", "mpc_swingup.peak_force"),
     "equal"),
    ("docs/reproduction.md", rf"ends at \({NUMBER}, {NUMBER}, {NUMBER}\), objective {NUMBER},",
     ("mae.paper_kp", "mae.paper_ki", "mae.paper_kd", "mae.paper_fun"), "equal"),
    ("docs/reproduction.md", rf"Nelder-Mead pass from the BFGS end point: \({NUMBER}, "
                             rf"{NUMBER}, {NUMBER}\), objective {NUMBER},",
     ("mae.refined_kp", "mae.refined_ki", "mae.refined_kd", "mae.refined_fun"), "equal"),
    ("docs/reproduction.md", rf"paper_mae.message\) +# \({NUMBER}, {NUMBER}, {NUMBER}\), "
                             rf"{NUMBER}\n",
     ("mae.paper_kp", "mae.paper_ki", "mae.paper_kd", "mae.paper_fun"), "equal"),
    ("docs/reproduction.md", rf"print\(mae.gains, mae.fun\) +# \({NUMBER}, {NUMBER}, {NUMBER}\), "
                             rf"{NUMBER}\n",
     ("mae.refined_kp", "mae.refined_ki", "mae.refined_kd", "mae.refined_fun"), "equal"),
    ("docs/identification.md", rf"\(noise ratio {NUMBER} and\s+{NUMBER}\): x fits to {NUMBER} "
                               rf"%, theta to {NUMBER} %",
     ("validate.fit.x.noise_ratio", "validate.fit.theta.noise_ratio",
      "validate.fit.x.fit_percent", "validate.fit.theta.fit_percent"), "equal"),
    ("docs/identification.md", rf"an RMS of\s+only {NUMBER} counts of its encoder",
     ("validate.theta_rms_counts",), "equal"),
    ("docs/identification.md", rf"drops the fits to {NUMBER} % and\s+{NUMBER} %, its residuals "
                               rf"{NUMBER} and {NUMBER} times the noise",
     ("validate.heavier.x.fit_percent", "validate.heavier.theta.fit_percent",
      "validate.heavier.x.noise_ratio", "validate.heavier.theta.noise_ratio"), "equal"),
    ("docs/identification.md", rf"leaves x at {NUMBER} times\s+the noise with 0.5 s segments "
                               rf"and at {NUMBER} with 0.25 s segments \(theta at {NUMBER} "
                               rf"and {NUMBER}\)",
     ("stick.validate.0.5.x", "stick.validate.0.25.x", "stick.validate.0.5.theta",
      "stick.validate.0.25.theta"), "equal"),
    ("docs/identification.md", rf"the fit from the truth stops at\s+{NUMBER} times the noise "
                               rf"in x and one from a start 8 to 40 % off at {NUMBER}, with "
                               rf"`mu` {NUMBER} % off;",
     ("stick.truth.0.5.x", "stick.off.0.5.x", "stick.off.0.5.mu_error"), "equal"),
    ("docs/identification.md", rf"they reach {NUMBER} and {NUMBER} times the noise in x, "
                               rf"theta at the noise, and\s+`mu` within {NUMBER} % and "
                               rf"{NUMBER} %",
     ("stick.truth.0.25.x", "stick.off.0.25.x", "stick.truth.0.25.mu_error",
      "stick.off.0.25.mu_error"), "abs"),
) + _consistency_claims("docs/estimation-consistency.md") + _seed_claims(
    "docs/estimation-consistency.md") + _worked_claims("docs/identification.md")
SLOW_CLAIMS += _colour_claims("docs/estimation-consistency.md") + tuple(
    (page, rf"standard deviation is under {NUMBER} count", (key,), "below")
    for page in ("docs/estimation-consistency.md", "controllers/estimators/kalman.py")
    for key in ("colour.paper_mu0.theta_std", "colour.ctms_b0.theta_std"))


def results(sections=FAST) -> list[Section]:
    """Run ``sections`` (default: the fast ones).

    Parameters
    ----------
    sections : sequence of callable
        Each returns a :class:`Section`.

    Returns
    -------
    list of Section
    """
    return [make() for make in sections]


def by_key(sections) -> dict:
    """``key -> Result`` over ``sections``.

    Parameters
    ----------
    sections : iterable of Section
    """
    return {r.key: r for s in sections for r in s.results}


def render_sections(sections) -> str:
    """Markdown of ``sections``: a heading, the run and a table each.

    Parameters
    ----------
    sections : iterable of Section
    """
    lines = []
    for s in sections:
        lines += [f"## {s.anchor}", "", f"Run: {s.run}.", "", "| key | result | value | unit |",
                  "| --- | --- | ---: | --- |"]
        lines += [f"| `{r.key}` | {_cell(r.what)} | {r.text} | {r.unit} |" for r in s.results]
        lines.append("")
    return "\n".join(lines)


def _cell(text: str) -> str:
    """``text`` inside a Markdown table cell (its pipes escaped)."""
    return text.replace("|", "\\|")


#: Table rows of a results part: key and printed value.
ROW = re.compile(r"^\| `([\w.\-]+)` \| .* \| ([^|]+?) \| [^|]* \|$", flags=re.M)


def page_values(text: str) -> dict:
    """``key -> printed value`` of every results table in ``text``.

    Parameters
    ----------
    text : str
    """
    return dict(ROW.findall(text))


def split_parts(text: str) -> dict:
    """``part name -> its text`` of a page written by :func:`write_page`.

    Parameters
    ----------
    text : str
    """
    marks = [(m.start(), m.group(1)) for m in re.finditer(r"<!-- part: (\w+) -->", text)]
    return {name: text[start:(marks[i + 1][0] if i + 1 < len(marks) else len(text))]
            for i, (start, name) in enumerate(marks)}


HEADER = f"""# Results

This page is generated: `{COMMAND}` runs what produces each number below and writes it
(`--slow` also reruns the slow part, `--timings` the timings; a part not rerun is kept).
Do not edit it by hand. Other pages quote these numbers with a link here, or state them
inline where `tests/test_doc_results.py` checks them against a run; that test also reruns
the first part and compares it with this page.
"""


def quoted_in(claims) -> dict:
    """``key -> pages`` that state the result of ``key`` inline, from ``claims``.

    Parameters
    ----------
    claims : iterable of (page, pattern, keys, how)
    """
    out = {}
    for page, _, keys, _ in claims:
        for key in keys:
            out.setdefault(key, [])
            if page not in out[key]:
                out[key].append(page)
    return out


def render_quotes(claims) -> str:
    """Markdown table of where other pages state the results inline.

    Parameters
    ----------
    claims : iterable of (page, pattern, keys, how)
    """
    lines = ["## Where other pages state these", "",
             "Each of these pages states the result inline; `tests/test_doc_results.py` "
             "parses the number from the page and compares it with the run.", "",
             "| key | stated in |", "| --- | --- |"]
    lines += [f"| `{k}` | {', '.join(f'`{p}`' for p in pages)} |"
              for k, pages in quoted_in(claims).items()]
    return "\n".join(lines) + "\n"


def results_part(sections) -> str:
    """The fast results' part of the page.

    Parameters
    ----------
    sections : iterable of Section
    """
    return (PART_MARK.format("results") + "\n\n" + render_sections(sections) + "\n"
            + render_quotes(CLAIMS + SLOW_CLAIMS))


def slow_part(sections) -> str:
    """The slow results' part of the page.

    Parameters
    ----------
    sections : iterable of Section or str
        A section, or the Markdown of one kept from the page (:func:`split_sections`).
    """
    body = "\n".join(s if isinstance(s, str) else render_sections([s]) for s in sections)
    return (PART_MARK.format("slow") + "\n\n# Slow results\n\nMinutes each: checked by "
            "`tests/test_doc_results.py` only against the pages that quote them; rerun by "
            f"`{COMMAND} --slow` (or `--slow NAME ...`, the sections of those names: "
            f"{', '.join(f.__name__ for f in SLOW)}).\n\n" + body)


def split_sections(part: str) -> dict:
    """``heading -> its Markdown`` of the sections of a part, in page order.

    Parameters
    ----------
    part : str
        A part of the page (:func:`split_parts`).
    """
    starts = [m.start() for m in re.finditer(r"^## ", part, flags=re.M)]
    chunks = [part[a:b] for a, b in zip(starts, starts[1:] + [len(part)])]
    return {c.splitlines()[0][3:]: c.rstrip("\n") + "\n" for c in chunks}


def rerun_slow(old_part: str, names) -> list:
    """The slow part's sections with those of ``names`` rerun: each rerun section replaces
    the page's section of its heading, or follows the kept ones if the page has none.

    Parameters
    ----------
    old_part : str
        The slow part as the page has it ("" for none).
    names : collection of str
        Names of functions of :data:`SLOW`; empty: all of them.

    Returns
    -------
    list of Section or str
        For :func:`slow_part`.
    """
    known = {f.__name__: f for f in SLOW}
    unknown = sorted(set(names) - set(known))
    if unknown:
        raise ValueError(f"slow sections: unknown {unknown}; known: {sorted(known)}")
    fresh = results([known[n] for n in (names or known)])
    if not names:
        return fresh
    kept = split_sections(old_part)
    by_anchor = {s.anchor: s for s in fresh}
    out = [by_anchor.pop(a, text) for a, text in kept.items()]
    return out + list(by_anchor.values())


def measure_timings(repeats: int = 1) -> list:
    """Measure the wall times the docs point to.

    The report (``--quick`` and full, warm: one untimed run of each first fills the numba
    and result caches) through ``benchmarks/bench_report.py``'s runner, and the MPC's Monte
    Carlo (``cartpole robustness --controllers mpc``, its default 100 samples), each in a
    fresh process, the median of ``repeats`` runs.

    Parameters
    ----------
    repeats : int
        Timed runs per case.

    Returns
    -------
    list of (str, float, str)
        What was run, its wall time (s), and the benchmark that also measures it.
    """
    import statistics
    import tempfile

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_report import run as run_report

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        pdf = os.path.join(tmp, "comparison.pdf")
        for label, extra in (("`cartpole report --quick`, warm", ["--quick"]),
                             ("`cartpole report`, warm", [])):
            run_report([*extra, "--out", pdf])
            walls = [run_report([*extra, "--out", pdf])[0] for _ in range(repeats)]
            rows.append((label, statistics.median(walls),
                         "`python benchmarks/bench_report.py --skip-cold --skip-render`"))
        env = dict(os.environ)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        cmd = [sys.executable, "-m", "reports.cli", "robustness", "--controllers", "mpc",
               "--out", os.path.join(tmp, "rob")]
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, cwd=ROOT, check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
        rows.append(("`cartpole robustness --controllers mpc`, 100 sampled plants",
                     statistics.median(walls), "`python benchmarks/bench_robustness.py "
                     "--only-mpc`"))
    return rows


def render_timings(rows, note: str, repeats: int) -> str:
    """The timings' part of the page.

    Parameters
    ----------
    rows : sequence of (str, float, str)
        From :func:`measure_timings`.
    note : str
        The machine and its load (:attr:`analysis.common.machine.Machine.note`).
    repeats : int
        Timed runs per case.
    """
    lines = [PART_MARK.format("timings"), "", "# Timings", "",
             f"Wall times, measured on {note} (the load when the last run ended) by "
             f"`{COMMAND} --timings`, each in a fresh process, median of {repeats}. They "
             "depend on the machine and its load, so no test checks them; rerun the command "
             "on yours.", "",
             "| what | wall time | also measured by |", "| --- | ---: | --- |"]
    lines += [f"| {label} | {wall:.1f} s | {how} |" for label, wall, how in rows]
    return "\n".join(lines) + "\n"


def write_page(path=PAGE, *, slow=False, timings: bool = False,
               repeats: int = 1) -> Path:
    """Run the results (and, when asked, the slow ones and the timings) and write the page
    atomically; a part not rerun is kept from the page at ``path``.

    Parameters
    ----------
    path : path-like
    slow : bool or collection of str
        Rerun the slow results: all of them (True), or the sections of :data:`SLOW` of
        these function names (the others kept from the page).
    timings : bool
        Measure the timings.
    repeats : int
        Timed runs per timing.
    """
    from plant.storage import atomic_write_bytes

    path = Path(path)
    old = split_parts(path.read_text()) if path.exists() else {}
    parts = {"results": results_part(results())}
    if slow is False:
        parts["slow"] = old.get("slow", "")
    else:
        names = () if slow is True else tuple(slow)
        parts["slow"] = slow_part(rerun_slow(old.get("slow", ""), names))
    if timings:
        from analysis.common.machine import machine

        rows = measure_timings(repeats)
        parts["timings"] = render_timings(rows, machine().note, repeats)
    else:
        parts["timings"] = old.get("timings", "")
    text = HEADER + "\n" + "\n".join(p.rstrip("\n") + "\n" for p in
                                     (parts[k] for k in PARTS) if p)
    return atomic_write_bytes(path, text.encode())


def main() -> None:
    """Command line: ``python benchmarks/doc_results.py [--slow] [--timings] [--out]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slow", nargs="*", default=None, metavar="NAME",
                        help="also rerun the slow results (or only the sections of these "
                             f"names: {', '.join(f.__name__ for f in SLOW)})")
    parser.add_argument("--timings", action="store_true", help="also measure the timings")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per timing")
    parser.add_argument("--out", type=Path, default=PAGE, help="the page to write")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    known = [f.__name__ for f in SLOW]
    unknown = sorted(set(args.slow or ()) - set(known))
    if unknown:
        parser.error(f"--slow: unknown sections {unknown}; known: {', '.join(known)}")
    slow = False if args.slow is None else (args.slow or True)
    out = write_page(args.out, slow=slow, timings=args.timings, repeats=args.repeats)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
