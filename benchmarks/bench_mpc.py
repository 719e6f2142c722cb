"""Benchmark: one optimal control problem solved by ours, by plain CasADi scripts of the same
problem, and (when installed) by do-mpc.

The OCP, identical for every solver: the paper's plant from theta0 = pi/4, a 5 s closed loop
(plant at 1 ms, RK4), N = 20 samples of 50 ms, :data:`SUBSTEPS` RK4 substeps per sample in
the prediction, Q = diag(10, 1, 100, 1) on [x, x_dot, theta, theta_dot], R = 1e-3 on the net
force, terminal weight from the discrete Riccati equation, |u| <= 500 N with the net force
planned and the dead zone inverted outside the solver (so |F| <= 500 - 29.4 N).

The references, in the same process:

* ``plain SQP``: a plain multiple-shooting script (:class:`PlainSQP`, about 60 lines):
  ``nlpsol("sqpmethod")`` with ``qrqp``, the exact Hessian and the same options as ours
  (``max_iter``, ``tol_pr``, ``tol_du``), warm-started from its previous solution shifted one
  sample (the new last stage under the LQR law, the multipliers shifted the same way), the
  first call from the LQR rollout, as ours does.
* ``plain RTI``: one Gauss-Newton QP per sample (:class:`PlainRTI`): the multiple-shooting
  constraints linearised about the shifted guess (its predicted first state, as ours
  prepares before the measurement), after the measurement, one sparse QP solved by
  ``ca.conic("qrqp")``, no condensing, no code generation.
* do-mpc with its own defaults (orthogonal collocation, IPOPT), skipped with a note when
  ``do_mpc`` is not importable.

The timed closed loops are interleaved: :data:`ROUNDS` rounds, each running every
controller's closed loop once; a ratio is the median over the rounds of the per-round ratio
of the median per-call times (the machine is shared and noisy). Reported: median and p95 wall
time per controller call (over all rounds), the ratios ours / plain, our RTI's feedback phase,
the closed-loop cost sum_k (s_k' Q s_k + R F_k^2) over the 100 samples and its difference to
the reference's, the first call's planned forces against the reference's, the real-time
factor of a 15 s closed loop, and cold starts (construction plus first call; for codegen with
an empty and with a warm cache).

Run: ``python benchmarks/bench_mpc.py [--rounds R] [--substeps S]``.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from analysis import simulate  # noqa: E402
from controllers import MPC, MPCSettings  # noqa: E402
from controllers.friction import FrictionCompensation  # noqa: E402
from plant import PAPER, CartPole, discretize, linearize  # noqa: E402
from plant.linearization import frictionless  # noqa: E402
from timing import Timed, empty_result_cache  # noqa: E402

PLANT = CartPole(PAPER)
S0 = (0.0, 0.0, math.pi / 4, 0.0)
Q = np.diag([10.0, 1.0, 100.0, 1.0])
R = 1e-3
N, DT = 20, 0.05
SUBSTEPS = 1
T_FINAL = 5.0
ROUNDS = 7
F_MAX = PAPER.force_limit - PAPER.coulomb_force
#: The options our SQP passes to sqpmethod (controllers/mpc/controller.py), given to the plain script.
SQP_OPTIONS = {"qpsol": "qrqp", "hessian_approximation": "exact", "max_iter": 30,
               "tol_pr": 1e-9, "tol_du": 1e-9, "print_header": False,
               "print_iteration": False, "print_status": False, "print_time": False,
               "error_on_fail": False, "show_eval_warnings": False,
               "qpsol_options": {"print_iter": False, "print_header": False,
                                 "print_info": False, "error_on_fail": False}}
QP_OPTIONS = {"print_iter": False, "print_header": False, "print_info": False,
              "error_on_fail": False, "max_iter": 1000}


def plain_ocp(substeps):
    """The OCP as a plain script writes it: w = [X_0, F_0, ..., X_{N-1}, F_{N-1}, X_N]."""
    import casadi as ca
    import control as ct

    step = frictionless(PLANT).casadi_step("rk4", DT / substeps)
    sysd = discretize(linearize(PLANT), DT)
    K, P, _ = ct.dlqr(sysd.A, sysd.B, Q, R)
    xs, fs = ca.SX.sym("xs", 4), ca.SX.sym("fs")
    xk = xs
    for _ in range(substeps):
        xk = step(xk, fs)
    sample = ca.Function("sample", [xs, fs], [xk])
    X, F, p = ca.SX.sym("X", 4, N + 1), ca.SX.sym("F", N), ca.SX.sym("p", 4)
    J, g, w = 0, [X[:, 0] - p], []
    for k in range(N):
        J += ca.bilin(ca.DM(Q), X[:, k], X[:, k]) + R * F[k] ** 2
        g.append(X[:, k + 1] - sample(X[:, k], F[k]))
        w += [X[:, k], F[k]]
    J += ca.bilin(ca.DM(P), X[:, N], X[:, N])
    lbw = np.r_[np.tile([-np.inf] * 4 + [-F_MAX], N), [-np.inf] * 4]
    nlp = {"x": ca.vertcat(*w, X[:, N]), "p": p, "f": J, "g": ca.vertcat(*g)}
    return nlp, sample, np.asarray(K).ravel(), lbw


class PlainSQP:
    """The plain CasADi script: sqpmethod + qrqp, shifted warm start, dead zone inverted."""

    def __init__(self, substeps=SUBSTEPS):
        import casadi as ca

        nlp, self.sample, self.K, self.lbw = plain_ocp(substeps)
        self.solver = ca.nlpsol("plain", "sqpmethod", nlp, SQP_OPTIONS)
        self.comp, self.dt, self.last_info = FrictionCompensation(PAPER), DT, {}
        self.reset()

    def reset(self):
        self.w = None
        self.lam_x, self.lam_g = np.zeros(5 * N + 4), np.zeros(4 * N + 4)

    def lqr(self, x):
        e = np.array([x[0], x[1], (x[2] + math.pi) % (2 * math.pi) - math.pi, x[3]])
        return min(max(-float(self.K @ e), -F_MAX), F_MAX)

    def guess(self, s, measured=True):
        """The shifted previous solution (its first state replaced by the measurement, or,
        ``measured=False``, the predicted one), or the LQR rollout on the first call."""
        if self.w is None:                    # the LQR rollout, as ours starts
            w, x = [], s
            for _ in range(N):
                f = self.lqr(x)
                w += [*x, f]
                x = np.array(self.sample(x, f)).ravel()
            return np.array(w + list(x))
        w = self.w.copy()
        w[2::5] += 2 * math.pi * round((s[2] - w[2]) / (2 * math.pi))
        if measured:
            w[:4] = s
        return w

    def shift(self, w, lam_x, lam_g):
        xN = w[5 * N:]
        f = self.lqr(xN)
        self.w = np.r_[w[5:5 * N], xN, f, np.array(self.sample(xN, f)).ravel()]
        self.lam_x = np.r_[lam_x[5:5 * N], lam_x[5 * N - 5:5 * N], lam_x[5 * N:]]
        self.lam_g = np.r_[lam_g[4:8], lam_g[8:], lam_g[-4:]]

    def solve(self, s):
        w0 = self.guess(s)
        sol = self.solver(x0=w0, p=s, lbx=self.lbw, ubx=-self.lbw, lbg=0, ubg=0,
                          lam_x0=self.lam_x, lam_g0=self.lam_g)
        w = np.array(sol["x"]).ravel()
        self.shift(w, np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel())
        return w

    def __call__(self, t, s):
        s = np.array(s, dtype=float)
        s[2] = (s[2] + math.pi) % (2 * math.pi) - math.pi
        f = self.solve(s)[4]
        return min(max(self.comp(f, s[1]), -PAPER.force_limit), PAPER.force_limit)


class PlainRTI(PlainSQP):
    """The plain RTI: one Gauss-Newton QP (sparse, qrqp) per sample about the shifted guess."""

    def __init__(self, substeps=SUBSTEPS):
        import casadi as ca

        nlp, self.sample, self.K, self.lbw = plain_ocp(substeps)
        w, p, g = nlp["x"], nlp["p"], nlp["g"]
        self.H = ca.DM(ca.hessian(nlp["f"], w)[0])           # constant: the cost is quadratic
        jac = ca.jacobian(g, w)
        self.lin = ca.Function("lin", [w, p], [g, jac, ca.gradient(nlp["f"], w)])
        self.qp = ca.conic("plain_qp", "qrqp", {"h": self.H.sparsity(),
                                                "a": jac.sparsity()}, QP_OPTIONS)
        self.comp, self.dt, self.last_info = FrictionCompensation(PAPER), DT, {}
        self.reset()

    def solve(self, s):
        w0 = self.guess(s, measured=False)    # the QP's first row moves X_0 onto s
        g, A, gf = self.lin(w0, s)
        sol = self.qp(h=self.H, g=gf, a=A, lba=-g, uba=-g, lbx=self.lbw - w0,
                      ubx=-self.lbw - w0, lam_x0=self.lam_x, lam_a0=self.lam_g)
        w = w0 + np.array(sol["x"]).ravel()
        self.shift(w, np.array(sol["lam_x"]).ravel(), np.array(sol["lam_a"]).ravel())
        return w


class DoMPC:
    """do-mpc with its default settings on the same OCP, with the same dead-zone inversion."""

    def __init__(self):
        import casadi as ca
        import control as ct
        import do_mpc

        model = do_mpc.model.Model("continuous", "SX")
        s = model.set_variable("_x", "s", (4, 1))
        f = model.set_variable("_u", "F", (1, 1))
        model.set_rhs("s", frictionless(PLANT).casadi_dynamics(s, f))
        model.setup()
        sysd = discretize(linearize(PLANT), DT)
        _, p_dare, _ = ct.dlqr(sysd.A, sysd.B, Q, np.array([[R]]))
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = DT
        mpc.settings.supress_ipopt_output()
        mpc.set_objective(lterm=ca.bilin(ca.DM(Q), s, s) + R * f ** 2,
                          mterm=ca.bilin(ca.DM(p_dare), s, s))
        mpc.bounds["lower", "_u", "F"] = -F_MAX
        mpc.bounds["upper", "_u", "F"] = F_MAX
        mpc.setup()
        self._mpc = mpc
        self._comp = FrictionCompensation(PAPER)
        self.dt = DT
        self.last_info = {}
        self._first = True

    def reset(self):
        self._first = True

    def __call__(self, t, s):
        x0 = np.asarray(s, dtype=float).reshape(4, 1).copy()
        x0[2] = (x0[2] + math.pi) % (2 * math.pi) - math.pi
        if self._first:
            self._mpc.x0 = x0
            self._mpc.set_initial_guess()
            self._first = False
        f = float(np.asarray(self._mpc.make_step(x0)).ravel()[0])
        return min(max(self._comp(f, float(s[1])), -PAPER.force_limit), PAPER.force_limit)


def closed_loop_cost(tr):
    """sum over the controller samples of s'Qs + R F^2 (F: the net force applied)."""
    k = np.arange(0, tr.u.size, int(round(DT / tr.dt)))
    s = tr.s[k].copy()
    s[:, 2] = (s[:, 2] + math.pi) % (2 * math.pi) - math.pi
    u = tr.u[k]
    c = PAPER.coulomb_force
    f = np.sign(u) * np.maximum(np.abs(u) - c, 0.0)        # the dead zone: net force
    return float(np.einsum("ki,ij,kj->", s, Q, s) + R * np.sum(f ** 2))


def cold(factory):
    t0 = time.perf_counter()
    ctrl = factory()
    ctrl(0.0, np.array(S0))
    return time.perf_counter() - t0, ctrl


def first_plan(ctrl):
    """Planned net forces (N,) of a first call from S0."""
    ctrl.reset()
    if isinstance(ctrl, PlainSQP):
        s = np.array(S0)
        return ctrl.solve(s)[4:5 * N:5]
    ctrl(0.0, np.array(S0))
    return ctrl.predicted_inputs


def closed_loops(ctrls, rounds):
    """Interleaved timed closed loops: per controller, the per-call times of every round
    (list of arrays), the trajectory and, for ours, the recorded feedback times."""
    out = {name: {"times": [], "fb": []} for name in ctrls}
    for _ in range(rounds):
        for name, ctrl in ctrls.items():
            timed = Timed(ctrl)
            tr = simulate(PLANT, timed, S0, T_FINAL, integrator="rk4")
            out[name]["times"].append(np.array(timed.wall))
            out[name]["tr"] = tr
            if "feedback_time" in tr.info:
                out[name]["fb"].append(tr.info["feedback_time"][::int(round(DT / tr.dt))])
    return out


def ratio(res, a, b):
    """Median over the rounds of median(a) / median(b)."""
    return float(np.median([np.median(x) / np.median(y)
                            for x, y in zip(res[a]["times"], res[b]["times"])]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--substeps", type=int, default=SUBSTEPS)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    print(f"OCP: theta0 = pi/4, {T_FINAL:g} s closed loop, N = {N} x {DT * 1e3:g} ms, "
          f"{args.substeps} RK4 substep(s), Q = diag(10, 1, 100, 1), R = {R:g}, terminal DARE, "
          f"net-force dead-zone inversion, |u| <= 500 N; plant at 1 ms, RK4; {args.rounds} "
          "interleaved rounds\n")
    with empty_result_cache():          # the cold compile timed
        _run(args.rounds, args.substeps)


def _run(rounds, ns):
    """Build every controller (cold starts timed), run the interleaved rounds, print."""
    def ours(**kw):
        return MPC(PLANT, N, DT, Q, R, settings=MPCSettings(substeps=ns, **kw))

    colds = {}
    ctrls = {}
    try:
        colds["do-mpc"], ctrls["do-mpc (collocation + IPOPT)"] = cold(DoMPC)
    except ImportError:
        print("do-mpc is not installed: its row is skipped (pip install do-mpc)\n")
    for name, factory in (("plain SQP", lambda: PlainSQP(ns)),
                          ("plain RTI", lambda: PlainRTI(ns)),
                          ("ours sqp", ours), ("ours IPOPT", lambda: ours(solver="ipopt")),
                          ("ours RTI", lambda: ours(solver="rti"))):
        colds[name], ctrls[name] = cold(factory)
    colds["ours sqp + codegen, empty cache"], _ = cold(lambda: ours(codegen=True))
    colds["ours sqp + codegen, warm cache"], ctrls["ours sqp + codegen"] = cold(
        lambda: ours(codegen=True))
    colds["ours RTI + codegen, empty cache"], _ = cold(lambda: ours(solver="rti", codegen=True))
    colds["ours RTI + codegen, warm cache"], ctrls["ours RTI + codegen"] = cold(
        lambda: ours(solver="rti", codegen=True))

    res = closed_loops(ctrls, rounds)
    ref_cost = closed_loop_cost(res["ours IPOPT"]["tr"])
    print(f"{'solver':34s} {'median ms':>10s} {'p95 ms':>9s} {'cost':>10s} {'vs IPOPT':>9s}"
          "  caught")
    for name, r in res.items():
        t = np.concatenate(r["times"])
        tr = r["tr"]
        r["cost"] = closed_loop_cost(tr)
        ok = tr.completed and abs(tr.s[-1, 2]) < 0.01
        print(f"{name:34s} {1e3 * np.median(t):10.3f} {1e3 * np.percentile(t, 95):9.3f} "
              f"{r['cost']:10.3f} {100 * (r['cost'] / ref_cost - 1):+8.3f}%  "
              f"{'yes' if ok else 'NO'}")
        if r["fb"] and "RTI" in name:         # ours: the feedback phase, from last_info
            fb = np.concatenate(r["fb"])
            print(f"{'  feedback phase only':34s} {1e3 * np.median(fb):10.3f} "
                  f"{1e3 * np.percentile(fb, 95):9.3f}")

    print("\nratios (median over rounds of the per-round ratio of median per-call times):")
    for a, b in (("ours sqp", "plain SQP"), ("ours sqp + codegen", "plain SQP"),
                 ("ours RTI + codegen", "plain RTI"), ("ours RTI", "plain RTI")):
        print(f"  {a:20s} / {b:10s} {ratio(res, a, b):6.2f}x")
    for name in ("ours RTI + codegen", "ours RTI"):
        fb = np.concatenate(res[name]["fb"])
        print(f"  {name} feedback phase: median {1e3 * np.median(fb):.3f} ms, "
              f"p95 {1e3 * np.percentile(fb, 95):.3f} ms")

    print("\nsame problem? (closed-loop cost and first call's planned forces, ours - plain):")
    for a, b in (("ours sqp", "plain SQP"), ("ours sqp + codegen", "plain SQP"),
                 ("ours RTI", "plain RTI"), ("ours RTI + codegen", "plain RTI")):
        dc = res[a]["cost"] - res[b]["cost"]
        df = np.max(np.abs(first_plan(ctrls[a]) - first_plan(ctrls[b])))
        print(f"  {a:20s} vs {b:10s} cost {dc:+.3e}, first plan max |dF| {df:.3e} N")

    print("\nreal-time factor, 15 s closed loop (simulated s per wall-clock s, incl. plant):")
    for name in ctrls:
        if name.startswith("ours IPOPT"):
            continue
        ctrl = ctrls[name]
        t0 = time.perf_counter()
        simulate(PLANT, ctrl, S0, 15.0, integrator="rk4")
        print(f"  {name:34s} {15.0 / (time.perf_counter() - t0):8.1f}x")

    print("\ncold start (construction + first call):")
    for name, t in colds.items():
        print(f"  {name:34s} {t:8.2f} s")


if __name__ == "__main__":
    main()
