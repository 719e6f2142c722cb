"""The MPC's real-time iteration (``solver="rti"``): condensed Gauss-Newton, one QP per sample.

:class:`RealTimeIteration` holds the RTI half of :class:`controllers.mpc.controller.MPC`: building the
condensed preparation and QP functions (optionally as generated C code), the feedback phase
run when the state is measured, and the preparation of the next sample run right after it.
It is a base class of ``MPC`` and reads the problem the MPC built.

A call is the feedback (a few numpy products of size ``N``, or one QP when a constraint is
active) and then *one* evaluation of ``rti_next``: the plan expanded from the QP step, its
cost, the guess shifted one sample and the whole preparation about that guess (linearisation,
condensing and the unconstrained minimiser's affine law, an LDL' solve in the same
function), every result written in place into preallocated arrays
(:class:`controllers.mpc.codegen.Evaluator`). With ``codegen=True`` ``rti_next`` and the QP are
one generated C library.
"""
from __future__ import annotations

import math
import os
import time

import casadi as ca
import numpy as np

from controllers.mpc import codegen as _codegen
from plant import _codegen as _cache

#: Generated RTI libraries kept per process (most recently built last): an MPC of the same
#: problem (model, sizes, weights, limits, QP options) loads the library instead of building
#: its symbolic functions again (about 4 s for 50 steps).
RTI_CACHE_SIZE = 32
_BUILT: dict = {}
#: The generated functions, by name, in the order of :meth:`RealTimeIteration._rti_evaluators`.
_RTI_FUNCTIONS = ("rti_prep", "rti_next", "rti_from_plan", "rti_qp")

#: ``rti_prep`` and the preparation part of ``rti_next`` / ``rti_from_plan``, in this order.
PREP_OUTPUTS = ("H", "g0", "G", "C", "C_dense", "D", "r0", "a", "B", "lin")


def _wrap(a):
    """:func:`controllers.pid.wrap_angle` on ``casadi.SX`` (Python's float ``%`` as fmod)."""
    b = a + math.pi
    r = ca.fmod(b, 2 * math.pi)
    r = ca.if_else(r < 0, r + 2 * math.pi, r)
    return ca.if_else(ca.logic_and(b >= 0, b < 2 * math.pi), b, r) - math.pi


class _Prepared:
    """Views of one evaluator's preparation outputs (dense ones reshaped, column-major),
    valid until that evaluator runs again; ``wl`` is the guess they linearise about."""

    def __init__(self, wl, res, N, nr, n):
        H, g0, G, C, Cd, D, r0, a, B, lin = res
        self.wl, self.H, self.C, self.lin = wl, H, C, lin
        self.g0, self.r0, self.a = g0, r0, a
        self.G, self.B = G.reshape((N, n), order="F"), B.reshape((N, n), order="F")
        self.Cd, self.D = Cd.reshape((nr, N), order="F"), D.reshape((nr, n), order="F")
        self.finite = self.free = False
        self.x_ref = self.f_prev = math.nan

    def check(self, x_ref, f_prev):
        """Record what the preparation was made for and whether it is usable."""
        self.x_ref, self.f_prev = x_ref, f_prev
        self.finite = bool(np.isfinite(self.g0).all() and np.isfinite(self.G).all()
                           and np.isfinite(self.r0).all())
        # the unconstrained minimiser dF = a + B ds (H is positive definite: R > 0)
        self.free = bool(np.isfinite(self.a).all() and np.isfinite(self.B).all())
        return self


class RealTimeIteration:
    """The RTI solver of :class:`controllers.mpc.controller.MPC` (not used on its own)."""

    def _build_rti(self):
        """Condensed Gauss-Newton RTI.

        The preparation ``rti_prep(w, p)`` linearises the dynamics about the guess ``w`` and
        eliminates the state deviations: with ``dX_0 = ds`` (measured minus guessed initial
        state) and ``dX_{k+1} = A_k dX_k + B_k dF_k + c_k``, the cost and the track and rate
        rows become functions of the force deviations ``dF`` (N) alone, affine in ``ds``. The
        feedback phase then solves one dense N-variable QP: ``min 1/2 dF' H dF + (g0 + G ds)'
        dF`` s.t. ``lb <= r0 + D ds + C dF <= ub``. The cost is quadratic, so this is exactly
        the Gauss-Newton SQP step. The preparation also gives the unconstrained minimiser
        ``dF = a + B ds`` (``a = -H^-1 g0``, ``B = -H^-1 G``, by a sparse LDL' solve): when it
        meets every constraint it is the QP's solution, and the feedback is two products.
        ``rti_next(wl, lin, dF, ds, x_ref, f)`` expands the step into the plan (with ``lin``,
        the dynamics' linearisation the preparation at ``wl`` returned), takes its cost,
        shifts it one sample (as :meth:`MPC._store`) and prepares the next sample about the
        shifted guess, in one function; ``rti_from_plan(w, x_ref, f)`` does the same from a
        given plan (the fallback keeping the previous one).
        """
        memo = self._rti_memo_key() if self._codegen else None
        if memo is not None and memo in _BUILT:
            # the same problem was built (and compiled) in this process: load its library
            (lo, hi, self._nrow_stage, self._prep, self._expand, self._rti_next_fn,
             self._rti_plan_fn, self._qp, lib) = _BUILT[memo]
            self._rlo, self._rhi = lo.copy(), hi.copy()
            self._compiled = False
            self._rti_evaluators(*(ca.external(n, str(lib)) for n in _RTI_FUNCTIONS), len(lo))
            return
        N, ns, nw, n = self._N, self._ns, self._nw, self._n
        m = n + 1                           # one stage of the plan: the state and the force
        nl = n + n * n + n                  # one stage of the linearisation: phi, A, B
        track = self._x_max is not None
        tr = self._track_row
        xb = (self._x_max - self._margin) if track else math.inf
        nd = self._du_max is not None
        wb = ca.SX.sym("w", nw)
        par = ca.SX.sym("p", n + 2)
        dF = ca.SX.sym("dF", N)
        ds = ca.SX.sym("ds", n)
        xs, fs = ca.SX.sym("x", n), ca.SX.sym("f")
        xk, subs = xs, []
        for j in range(ns):
            xk = self._step(xk, fs)
            if j < ns - 1:          # the track row's substeps (used with a track limit)
                subs.append(xk[0 if tr is None else tr])
        sub = ca.vertcat(*subs) if subs else ca.SX(0, 1)
        lin = ca.Function("rti_lin", [xs, fs], [xk, ca.jacobian(xk, xs), ca.jacobian(xk, fs),
                                                  sub, ca.jacobian(sub, xs),
                                                  ca.jacobian(sub, fs)])
        Q, R, P = ca.DM(self._Q), float(self._R[0, 0]), ca.DM(self._P)
        ref = self._reference(par[n])
        Xb = [wb[m * k:m * k + n] for k in range(N)] + [wb[m * N:m * N + n]]
        Fb = [wb[m * k + n] for k in range(N)]
        dX, J, rows, lo, hi, dws, lins = ds, 0, [], [], [], [], []
        for k in range(N):
            phi, A, B, sb, Sx, Sf = lin(Xb[k], Fb[k])
            lins += [phi, ca.vec(A), B]
            e = Xb[k] + dX - ref
            J += ca.bilin(Q, e, e) + R * (Fb[k] + dF[k]) ** 2
            dws += [dX, dF[k]]
            if track and ns > 1:
                rows.append(sb + ca.mtimes(Sx, dX) + Sf * dF[k])
                lo += [-xb] * (ns - 1)
                hi += [xb] * (ns - 1)
            dX = phi + ca.mtimes(A, dX) + B * dF[k] - Xb[k + 1]
            if track:
                rows.append(Xb[k + 1][tr] + dX[tr])
                lo.append(-xb)
                hi.append(xb)
            if nd:
                prev = par[n + 1] if k == 0 else Fb[k - 1] + dF[k - 1]
                rows.append(Fb[k] + dF[k] - prev)
                lo.append(-self._du_max * self._dt)
                hi.append(self._du_max * self._dt)
        e = Xb[N] + dX - ref
        J += ca.bilin(P, e, e)
        dws.append(dX)
        grad = ca.gradient(J, dF)
        r = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        H, g0 = ca.jacobian(grad, dF), ca.substitute(grad, ca.vertcat(dF, ds), 0)
        G, C = ca.jacobian(grad, ds), ca.jacobian(r, dF)
        core = ca.Function("rti_core", [wb, par], [
            H, ca.densify(g0), ca.densify(G), C, ca.densify(C), ca.densify(ca.jacobian(r, ds)),
            ca.densify(ca.substitute(r, ca.vertcat(dF, ds), 0)), ca.densify(ca.vertcat(*lins))])
        # the affine law by a sparse LDL' solve (CasADi's "ldl": a loop in generated code,
        # not thousands of unrolled operations)
        Wm, Pm = ca.MX.sym("w", nw), ca.MX.sym("p", n + 2)
        Hm, g0m, Gm, *rest, lnm = core(Wm, Pm)
        law = -ca.solve(Hm, ca.horzcat(g0m, Gm), "ldl")
        prep = ca.Function("rti_prep", [Wm, Pm], [Hm, g0m, Gm, *rest, law[:, 0], law[:, 1:], lnm],
                           ["w", "p"], list(PREP_OUTPUTS))
        expand = ca.Function("rti_expand", [wb, dF, ds], [wb + ca.vertcat(*dws)])
        # the same expansion from the dynamics' linearisation the preparation returned
        ln = ca.SX.sym("lin", nl * N)
        dX, dws = ds, []
        for k in range(N):
            o = nl * k
            phi, A, B = ln[o:o + n], ln[o + n:o + n + n * n], ln[o + n + n * n:o + nl]
            dws += [dX, dF[k]]
            dX = phi + ca.mtimes(ca.reshape(A, n, n), dX) + B * dF[k] - Xb[k + 1]
        expand_lin = ca.Function("rti_expand_lin", [wb, ln, dF, ds],
                                 [wb + ca.vertcat(*dws, dX)])
        # the shift of MPC._store, the new last stage under the saturated LQR law
        xr, fp = ca.SX.sym("x_ref"), ca.SX.sym("f_prev")
        xN = wb[m * N:]
        err = ca.vertcat(*(self._deviation(xN, i, xr) for i in range(n)))
        fN = ca.fmin(ca.fmax(-ca.mtimes(ca.DM(self._K), err), -self._f_max), self._f_max)
        guess = ca.vertcat(wb[m:m * N], xN, fN, self._sample_step(xN, fN))
        cost = self._cost_function(wb, ca.vertcat(*([0] * n), xr, fp))
        shift = ca.Function("rti_shift", [wb, xr, fp],
                            [cost, guess, ca.vertcat(guess[:n], xr, fp)])
        # the merged functions: MX, calling the SX ones (generated once, called twice)
        W, WL, LN, XR, FP = (ca.MX.sym(n, m) for n, m in (
            ("w", nw), ("wl", nw), ("lin", nl * N), ("x_ref", 1), ("f_prev", 1)))
        DF, DS = ca.MX.sym("dF", N), ca.MX.sym("ds", n)

        def merged(name, ins, names, w):
            c, gs, pn = shift(w, XR, FP)
            return ca.Function(name, ins, [w, c, gs, *prep(gs, pn)], names,
                               ["plan", "cost", "guess", *PREP_OUTPUTS])

        nxt = merged("rti_next", [WL, LN, DF, DS, XR, FP],
                     ["wl", "lin_wl", "dF", "ds", "x_ref", "f_prev"], expand_lin(WL, LN, DF, DS))
        plan = merged("rti_from_plan", [W, XR, FP], ["w", "x_ref", "f_prev"], W)
        self._rlo, self._rhi = np.array(lo), np.array(hi)
        self._nrow_stage = len(lo) // N if N else 0
        qp_opts = {"print_iter": False, "print_header": False, "print_info": False,
                   "error_on_fail": False,
                   "max_iter": 1000 if self._qp_max_iter is None else self._qp_max_iter}
        qp_opts.update(self._solver_options)
        qp = ca.conic("rti_qp", "qrqp", {"h": H.sparsity(), "a": C.sparsity()}, qp_opts)
        self._prep, self._expand, self._rti_next_fn, self._rti_plan_fn = prep, expand, nxt, plan
        self._qp = qp
        if self._codegen:
            key = _cache.problem_key(prep.serialize(), nxt.serialize(), plan.serialize(),
                                     qp.serialize(), "rti-c2")

            def generate(path):
                folder, name = os.path.split(path)
                gen = ca.CodeGenerator(name)
                for f in (prep, nxt, plan, qp):
                    gen.add(f)
                gen.generate(folder + os.sep)

            lib, self._compiled = _cache.build("mpc_rti", key, generate)
            if memo is not None:
                while len(_BUILT) >= RTI_CACHE_SIZE:
                    _BUILT.pop(next(iter(_BUILT)))
                _BUILT[memo] = (self._rlo.copy(), self._rhi.copy(), self._nrow_stage,
                                self._prep, self._expand, self._rti_next_fn,
                                self._rti_plan_fn, self._qp, lib)
            prep, nxt, plan, qp = (ca.external(f.name(), str(lib))
                                   for f in (prep, nxt, plan, qp))
        self._rti_evaluators(prep, nxt, plan, qp, len(lo))

    def _deviation(self, x, i, x_ref):
        """Entry ``i`` of ``x`` minus the reference (CasADi), an angle's wrapped (as
        :meth:`MPC._lqr_force`); a zero target entry is not subtracted."""
        c = float(self._target[i])
        if i == self._track_row:
            return x[i] - (x_ref if c == 0.0 else x_ref + c)
        e = x[i] if c == 0.0 else x[i] - c
        return _wrap(e) if i in self._angle_rows else e

    def _rti_memo_key(self) -> tuple:
        """Everything the RTI's functions depend on: the model (its name, parameters and
        integrator step), the sizes, the weights, the terminal weight and fallback gain, the
        limits and the QP options."""
        return (self._model.name, repr(self._model.params), self._step.serialize(), self._N, self._ns, float(self._dt),
                self._Q.tobytes(), self._R.tobytes(), self._P.tobytes(), self._K.tobytes(),
                float(self._f_max), self._x_max, float(self._margin), self._du_max,
                self._qp_max_iter, repr(sorted(self._solver_options.items())))

    def _rti_evaluators(self, prep, nxt, plan, qp, nr):
        """This controller's own evaluators (and their preallocated arrays) of the four
        functions."""
        N, n = self._N, self._n
        self._ev_prep, self._ev_next = _codegen.Evaluator(prep), _codegen.Evaluator(nxt)
        self._ev_plan, self._ev_qp = _codegen.Evaluator(plan), _codegen.Evaluator(qp)
        self._prep_views = {
            "prep": _Prepared(self._ev_prep.args[0], self._ev_prep.res, N, nr, n),
            "next": _Prepared(self._ev_next.out["guess"], self._ev_next.res[3:], N, nr, n),
            "plan": _Prepared(self._ev_plan.out["guess"], self._ev_plan.res[3:], N, nr, n)}
        self._lam_cx = np.zeros(N)
        self._lam_ca = np.zeros(nr)

    # -- the call --------------------------------------------------------------------------
    def _rti_call(self, s, w0, par):
        """One RTI sample: ``(status, f, iterations, feedback_time, cost)``; sets the plan,
        the next guess and its preparation."""
        prep = self._prepared
        n = self._n
        if (prep is None or prep.x_ref != self._x_ref or prep.f_prev != par[n + 1]
                or not self._guess_ok or self._turns):
            # no preparation, or it is stale (new x_ref, or the guess moved by whole turns)
            ev = self._ev_prep
            ev.args[0][:] = w0
            ev.args[1][:] = par
            ev()
            prep = self._prep_views["prep"].check(self._x_ref, par[n + 1])
        dF, t_fb = self._feedback(prep, par)
        self._prepared = None
        if dF is not None:
            f = min(max(float(prep.wl[n] + dF[0]), -self._f_max), self._f_max)  # plan w[n]
            ev = self._ev_next
            a = ev.args
            a[0][:] = prep.wl
            a[1][:] = prep.lin
            a[2][:] = dF
            a[3][:] = par[:n] - prep.wl[:n]
            a[4][0] = self._x_ref
            a[5][0] = f
            ev()
            w = ev.res[0]
            if np.isfinite(w).all() and math.isfinite(f):
                self._keep_plan(w, ev.res[2], "next", f)
                self._plan_age = 0
                return 0, f, 1.0, t_fb, float(ev.res[1][0])
        if self._plan_age is not None and self._plan_age < self._N and self._guess_ok \
                and math.isfinite(w0[n]):
            # keep the shifted previous plan (w0) and prepare the next sample from its shift
            f = min(max(float(w0[n]), -self._f_max), self._f_max)
            ev = self._ev_plan
            ev.args[0][:] = w0
            ev.args[1][0] = self._x_ref
            ev.args[2][0] = f
            ev()
            self._keep_plan(w0, ev.res[2], "plan", f)
            self._plan_age += 1
            return 1, f, 1.0, t_fb, float(ev.res[1][0])
        self._plan_age = None
        self._guess = None
        self._f_prev = f = self._lqr_force(s)
        return 2, f, 1.0, t_fb, math.nan

    def _keep_plan(self, w, guess, which, f):
        N, n = self._N, self._n
        stages = w[:(n + 1) * N].reshape(N, n + 1)
        self._plan_states = np.vstack([stages[:, :n], w[(n + 1) * N:]])
        self._plan_inputs = stages[:, n].copy()
        self._guess = guess                # overwritten only by the next evaluation
        self._f_prev = f
        self._prepared = self._prep_views[which].check(self._x_ref, f)

    def _feedback(self, prep, par):
        """The feedback phase: ``(dF, seconds)``, ``dF`` None when the step failed; on
        success the QP's multipliers, shifted one stage, are the next warm start."""
        t0 = time.perf_counter()
        if not prep.finite:
            return None, 0.0        # the linearisation point is numerically unusable
        wl = prep.wl
        n = self._n
        ds = par[:n] - wl[:n]
        fb = wl[n:(n + 1) * self._N:n + 1]
        shift = prep.r0 + prep.D @ ds
        lbx, ubx = -self._f_max - fb, self._f_max - fb
        dF = None
        if prep.free:
            dF = prep.a + prep.B @ ds
            ad = prep.Cd @ dF + shift
            if not ((dF >= lbx).all() and (dF <= ubx).all() and (ad >= self._rlo).all()
                    and (ad <= self._rhi).all()):
                dF = None       # a constraint is active: solve the QP
        qp = None
        if dF is None:
            qp = self._ev_qp
            arg = qp.arg
            arg["h"][:] = prep.H
            arg["g"][:] = prep.g0 + prep.G @ ds
            arg["a"][:] = prep.C
            arg["lba"][:] = self._rlo - shift
            arg["uba"][:] = self._rhi - shift
            arg["lbx"][:] = lbx
            arg["ubx"][:] = ubx
            arg["lam_x0"][:] = self._lam_cx
            arg["lam_a0"][:] = self._lam_ca
            try:
                qp()
            except RuntimeError:    # an ill-posed QP is a failed iteration, not a crash
                return None, time.perf_counter() - t0
            dF = qp.out["x"]
        ok = bool(np.isfinite(dF).all())
        if ok and qp is not None and not self._codegen:
            ok = bool(qp.stats().get("success", False))
        if ok and qp is not None:
            # an infeasible QP can come back "solved": check its constraints (also the only
            # check for generated code, which reports no status)
            ad = prep.Cd @ dF + shift
            ok = bool((ad >= self._rlo - 1e-6).all() and (ad <= self._rhi + 1e-6).all()
                      and (dF >= lbx - 1e-6).all() and (dF <= ubx + 1e-6).all())
        t_fb = time.perf_counter() - t0
        if not ok:
            return None, t_fb
        if qp is None:          # unconstrained minimiser: every multiplier is zero
            self._lam_cx = np.zeros(self._N)
            self._lam_ca = np.zeros(self._rlo.size)
        else:
            lx, la = qp.out["lam_x"], qp.out["lam_a"]
            m = self._nrow_stage      # shift the duals one stage for the next warm start
            self._lam_cx = np.r_[lx[1:], lx[-1:]]
            self._lam_ca = np.r_[la[m:], la[len(la) - m:]] if m else la.copy()
        return dF, t_fb
