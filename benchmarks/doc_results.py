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
* the slow results (``--slow``: minutes; the MPC's swing-up and the MAE tunings);
* the timings (``--timings``: wall times of ``cartpole report`` and of the MPC's Monte Carlo,
  measured on the machine that runs this, named on the page; not tested).

Run: ``python benchmarks/doc_results.py [--slow] [--timings] [--out docs/results.md]``.
"""
from __future__ import annotations

import argparse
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

    plant = _paper_plant()
    out = []
    for key, name, c in (("lqr_10ms", "LQR(plant, dt=0.01)", LQR(plant, dt=0.01)),
                         ("lqg", "LQG(plant)", LQG(plant))):
        m = margins(plant, c)
        out += [Result(f"margins.{key}.phase_margin", f"phase margin of {name}",
                       m.phase_margin, "deg", ".1f"),
                Result(f"margins.{key}.ms", f"Ms of {name}", m.ms, "", ".2f")]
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


#: The fast sections (the test reruns them) and the slow ones, in page order.
FAST = (swing_up, pid_on_encoders, paper_run, margins_section, sampled_p_loop, stress,
        kalman_poles, policy_match)
SLOW = (mpc_swing_up, mae_tunings)


NUMBER = r"(-?\d+(?:\.\d+)?(?:e-?\d+)?)"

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
)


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
    sections : iterable of Section
    """
    return (PART_MARK.format("slow") + "\n\n# Slow results\n\nMinutes each: checked by "
            "`tests/test_doc_results.py` only against the pages that quote them; rerun by "
            f"`{COMMAND} --slow`.\n\n" + render_sections(sections))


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


def write_page(path=PAGE, *, slow: bool = False, timings: bool = False,
               repeats: int = 1) -> Path:
    """Run the results (and, when asked, the slow ones and the timings) and write the page
    atomically; a part not rerun is kept from the page at ``path``.

    Parameters
    ----------
    path : path-like
    slow : bool
        Rerun the slow results.
    timings : bool
        Measure the timings.
    repeats : int
        Timed runs per timing.
    """
    from plant.storage import atomic_write_bytes

    path = Path(path)
    old = split_parts(path.read_text()) if path.exists() else {}
    parts = {"results": results_part(results())}
    parts["slow"] = slow_part(results(SLOW)) if slow else old.get("slow", "")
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
    parser.add_argument("--slow", action="store_true", help="also rerun the slow results")
    parser.add_argument("--timings", action="store_true", help="also measure the timings")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per timing")
    parser.add_argument("--out", type=Path, default=PAGE, help="the page to write")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    out = write_page(args.out, slow=args.slow, timings=args.timings, repeats=args.repeats)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
