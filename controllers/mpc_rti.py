"""The MPC's real-time iteration (``solver="rti"``): condensed Gauss-Newton, one QP per sample.

:class:`RealTimeIteration` holds the RTI half of :class:`controllers.mpc.MPC`: building the
condensed preparation and QP functions (optionally as generated C code), the preparation
phase run after each sample about the shifted guess, and the feedback phase run when the
state is measured. It is a base class of ``MPC`` and reads the problem the MPC built.
"""
from __future__ import annotations

import math
import os
import time

import casadi as ca
import numpy as np

from . import _codegen


class RealTimeIteration:
    """The RTI solver of :class:`controllers.mpc.MPC` (not used on its own)."""

    def _build_rti(self):
        """Condensed Gauss-Newton RTI.

        The preparation function ``prep(w, p)`` linearises the dynamics about the guess
        ``w`` and eliminates the state deviations: with ``dX_0 = ds`` (measured minus
        guessed initial state) and ``dX_{k+1} = A_k dX_k + B_k dF_k + c_k``, the cost and
        the track and rate rows become functions of the force deviations ``dF`` (N) alone,
        affine in ``ds``. The feedback phase then solves one dense N-variable QP:
        ``min 1/2 dF' H dF + (g0 + G ds)' dF`` s.t. ``lb <= r0 + D ds + C dF <= ub``. The
        cost is quadratic, so this is exactly the Gauss-Newton SQP step. The preparation
        also inverts ``H``: when the unconstrained minimiser ``-H^-1 (g0 + G ds)`` meets every
        constraint it is the QP's solution, and the feedback phase is two small products.
        """
        N, ns = self._N, self._ns
        track = self._x_max is not None
        xb = (self._x_max - self._margin) if track else math.inf
        nd = self._du_max is not None
        wb = ca.SX.sym("w", self._nw)
        par = ca.SX.sym("p", 6)
        dF = ca.SX.sym("dF", N)
        ds = ca.SX.sym("ds", 4)
        xs, fs = ca.SX.sym("x", 4), ca.SX.sym("f")
        xk, subs = xs, []
        for j in range(ns):
            xk = self._step(xk, fs)
            if j < ns - 1:
                subs.append(xk[0])
        sub = ca.vertcat(*subs) if subs else ca.SX(0, 1)
        lin = ca.Function("rti_lin", [xs, fs], [xk, ca.jacobian(xk, xs), ca.jacobian(xk, fs),
                                                  sub, ca.jacobian(sub, xs),
                                                  ca.jacobian(sub, fs)])
        Q, R, P = ca.DM(self._Q), float(self._R[0, 0]), ca.DM(self._P)
        ref = ca.vertcat(par[4], 0, 0, 0)
        Xb = [wb[5 * k:5 * k + 4] for k in range(N)] + [wb[5 * N:5 * N + 4]]
        Fb = [wb[5 * k + 4] for k in range(N)]
        dX, J, rows, lo, hi, dws = ds, 0, [], [], [], []
        for k in range(N):
            phi, A, B, sb, Sx, Sf = lin(Xb[k], Fb[k])
            e = Xb[k] + dX - ref
            J += ca.bilin(Q, e, e) + R * (Fb[k] + dF[k]) ** 2
            dws += [dX, dF[k]]
            if track and ns > 1:
                rows.append(sb + ca.mtimes(Sx, dX) + Sf * dF[k])
                lo += [-xb] * (ns - 1)
                hi += [xb] * (ns - 1)
            dX = phi + ca.mtimes(A, dX) + B * dF[k] - Xb[k + 1]
            if track:
                rows.append(Xb[k + 1][0] + dX[0])
                lo.append(-xb)
                hi.append(xb)
            if nd:
                prev = par[5] if k == 0 else Fb[k - 1] + dF[k - 1]
                rows.append(Fb[k] + dF[k] - prev)
                lo.append(-self._du_max * self._dt)
                hi.append(self._du_max * self._dt)
        e = Xb[N] + dX - ref
        J += ca.bilin(P, e, e)
        dws.append(dX)
        grad = ca.gradient(J, dF)
        r = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        outs = [ca.jacobian(grad, dF), ca.substitute(grad, ca.vertcat(dF, ds), 0),
                ca.jacobian(grad, ds), ca.jacobian(r, dF), ca.jacobian(r, ds),
                ca.substitute(r, ca.vertcat(dF, ds), 0)]
        self._prep = ca.Function("rti_prep", [wb, par], outs)
        self._expand = ca.Function("rti_expand", [wb, dF, ds], [wb + ca.vertcat(*dws)])
        self._rlo, self._rhi = np.array(lo), np.array(hi)
        self._nrow_stage = len(lo) // N if N else 0
        h_sp, a_sp = outs[0].sparsity(), outs[3].sparsity()
        qp_opts = {"print_iter": False, "print_header": False, "print_info": False,
                   "error_on_fail": False,
                   "max_iter": 1000 if self._qp_max_iter is None else self._qp_max_iter}
        qp_opts.update(self._solver_options)
        self._qp = ca.conic("rti_qp", "qrqp", {"h": h_sp, "a": a_sp}, qp_opts)
        self._lam_cx = np.zeros(N)
        self._lam_ca = np.zeros(len(lo))
        if self._codegen:
            key = _codegen.problem_key(self._prep.serialize(), self._qp.serialize(), "rti-c")
            cg_prep, cg_qp = self._prep, self._qp

            def generate(path):
                folder, name = os.path.split(path)
                gen = ca.CodeGenerator(name)
                gen.add(cg_prep)
                gen.add(cg_qp)
                gen.generate(folder + os.sep)

            lib, self._compiled = _codegen.build("mpc_rti", key, generate)
            self._prep = ca.external("rti_prep", str(lib))
            self._qp = ca.external("rti_qp", str(lib))

    def _prepare(self, w0, par):
        H, g0, G, C, D, r0 = self._prep(w0, par)
        g0, G = np.array(g0).ravel(), np.array(G)
        # the QP's unconstrained minimiser is affine in ds: dF = a + B ds (H is positive
        # definite: R > 0); the feedback phase uses it whenever it satisfies every constraint
        try:
            Hi = np.linalg.inv(np.array(H))
            free = (-(Hi @ g0), -(Hi @ G))
        except np.linalg.LinAlgError:
            free = None
        return (w0, H, g0, G, C, np.array(D), np.array(r0).ravel(), np.array(C), free)

    def _prepare_next(self):
        """Preparation phase: linearise and condense about the shifted guess before the
        next state is known (it enters the feedback QP only through ``ds``)."""
        if self._guess is None:
            self._prepared = None
            return
        w0 = self._guess
        par = np.array([w0[0], w0[1], w0[2], w0[3], self._x_ref, self._f_prev])
        self._prepared = (self._prepare(w0, par), self._x_ref, self._f_prev)

    def _rti(self, w0, par):
        prepared = self._prepared
        if (prepared is None or prepared[1] != self._x_ref or prepared[2] != par[5]
                or not self._guess_ok or np.any(prepared[0][0][2::5] != w0[2::5])):
            # no preparation, or it is stale (new x_ref, or the guess moved by whole turns)
            prep = self._prepare(w0, par)
        else:
            prep = prepared[0]
        t0 = time.perf_counter()
        wl, H, g0, G, C, D, r0, Cn, free = prep
        ds = par[:4] - wl[:4]
        N = self._N
        fb = wl[4:5 * N:5]
        fail = (wl, False, 1.0, 0.0, self._lam_x, self._lam_g)
        if not (np.all(np.isfinite(g0)) and np.all(np.isfinite(G))
                and np.all(np.isfinite(r0))):
            return fail         # the linearisation point is numerically unusable
        shift = r0 + D @ ds
        lbx, ubx = -self._f_max - fb, self._f_max - fb
        sol = None
        if free is not None:
            dF = free[0] + free[1] @ ds
            ad = Cn @ dF + shift
            if not (np.all(dF >= lbx) and np.all(dF <= ubx) and np.all(ad >= self._rlo)
                    and np.all(ad <= self._rhi)):
                dF = None       # a constraint is active: solve the QP
        if free is None or dF is None:
            try:
                sol = self._qp(h=H, g=g0 + G @ ds, a=C, lba=self._rlo - shift,
                               uba=self._rhi - shift, lbx=lbx, ubx=ubx, lam_x0=self._lam_cx,
                               lam_a0=self._lam_ca)
            except RuntimeError:    # an ill-posed QP is a failed iteration, not a crash
                return fail
            dF = np.array(sol["x"]).ravel()
        ok = bool(np.all(np.isfinite(dF)))
        if ok and sol is not None and not self._codegen:
            ok = bool(self._qp.stats().get("success", False))
        if ok and sol is not None:
            # an infeasible QP can come back "solved": check its constraints (also the only
            # check for generated code, which reports no status)
            ad = Cn @ dF + shift
            ok = bool(np.all(ad >= self._rlo - 1e-6) and np.all(ad <= self._rhi + 1e-6)
                      and np.all(dF >= lbx - 1e-6) and np.all(dF <= ubx + 1e-6))
        t_fb = time.perf_counter() - t0
        if not ok:
            return fail[:3] + (t_fb,) + fail[4:]
        w = np.array(self._expand(wl, dF, ds)).ravel()
        if sol is None:         # unconstrained minimiser: every multiplier is zero
            lx, la = np.zeros(N), np.zeros(self._rlo.size)
        else:
            lx = np.array(sol["lam_x"]).ravel()
            la = np.array(sol["lam_a"]).ravel()
        m = self._nrow_stage      # shift the duals one stage for the next warm start
        self._lam_cx = np.r_[lx[1:], lx[-1:]]
        self._lam_ca = np.r_[la[m:], la[len(la) - m:]] if m else la
        return w, True, 1.0, t_fb, self._lam_x, self._lam_g
