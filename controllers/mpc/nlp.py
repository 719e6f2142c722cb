"""The MPC's NLP solvers (``solver="sqp"`` and ``"ipopt"``): building them (shared within a
process for the same problem), evaluating them in place, and the deadline callback.

:class:`NlpSolvers` is a base class of :class:`controllers.mpc.controller.MPC` and reads the problem
the MPC built (as :class:`controllers.mpc.rti.RealTimeIteration` does for the RTI).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from controllers.mpc import codegen as _codegen
from plant import _codegen as _cache

#: Built CasADi solvers of this process, keyed by the problem (its NLP function serialised),
#: the method and the options: an MPC built again on the same design model, horizon, weights
#: and limits (every scenario of a comparison on the same plant) takes the solver already
#: built instead of building it again (about 0.5 s each). The solver is a pure function of
#: its inputs, so the shared one gives the same results; solvers with an iteration callback
#: (``deadline``) hold a reference to their MPC and are never shared.
SOLVER_CACHE_SIZE = 32
_SOLVERS: dict = {}


class NlpSolvers:
    """The SQP and IPOPT solvers of :class:`controllers.mpc.controller.MPC` (not used on its own)."""

    def _make_nlpsol(self, nlp, method, extra=True):
        """The NLP solver of ``method`` (``"ipopt"`` or ``"sqp"``); ``extra=False`` builds the
        SQP's IPOPT fallback (``retry`` iterations, no user options)."""
        if method == "ipopt":
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.max_iter": self._max_iter if extra else self._retry,
                    "ipopt.tol": 1e-10,
                    "error_on_fail": False, "show_eval_warnings": False}
            if self._callback is not None:
                opts["ipopt.max_wall_time"] = self._deadline
                opts["iteration_callback"] = self._callback
            if extra:
                opts.update(self._solver_options)
            if self._callback is not None:
                return ca.nlpsol("mpc", "ipopt", nlp, opts)
            return self._shared_nlpsol("ipopt", nlp, opts)
        opts = {"qpsol": "qrqp", "hessian_approximation": "exact",
                "max_iter": self._max_iter,
                "tol_pr": 1e-9, "tol_du": 1e-9,
                "print_header": False, "print_iteration": False, "print_status": False,
                "print_time": False, "error_on_fail": False, "show_eval_warnings": False,
                "qpsol_options": {"print_iter": False, "print_header": False,
                                  "print_info": False, "error_on_fail": False}}
        if self._qp_max_iter is not None:
            opts["qpsol_options"]["max_iter"] = self._qp_max_iter
        opts.update(self._solver_options)
        if not self._codegen:
            if self._callback is not None:
                return ca.nlpsol("mpc", "sqpmethod", nlp,
                                 {**opts, "iteration_callback": self._callback})
            return self._shared_nlpsol("sqpmethod", nlp, opts)
        solver = ca.nlpsol("mpc", "sqpmethod", nlp, opts)
        key = _cache.problem_key(self._nlp_function.serialize(), "sqp", repr(sorted(
            (k, repr(v)) for k, v in opts.items())))
        if self._callback is not None:
            opts["iteration_callback"] = self._callback
        lib, self._compiled = _cache.build("mpc_sqp", key,
                                           _codegen.dependencies_writer(solver))
        return ca.nlpsol("mpc", "sqpmethod", str(lib), opts)

    def _shared_nlpsol(self, method, nlp, opts):
        """``ca.nlpsol("mpc", method, nlp, opts)``, or the same solver built earlier in this
        process for the same problem and options (:data:`SOLVER_CACHE_SIZE`)."""
        key = (method, self._nlp_function.serialize(), repr(sorted(
            (k, repr(v)) for k, v in opts.items())))
        solver = _SOLVERS.pop(key, None)
        if solver is None:
            solver = ca.nlpsol("mpc", method, nlp, opts)
            while len(_SOLVERS) >= SOLVER_CACHE_SIZE:
                _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = solver            # most recently used last
        return solver

    def _evaluator(self, solver):
        """An in-place :class:`controllers.mpc.codegen.Evaluator` of an NLP solver, its constant
        bounds set once."""
        ev = _codegen.Evaluator(solver)
        for name, b in (("lbx", self._lbw), ("ubx", self._ubw), ("lbg", self._lbg),
                        ("ubg", self._ubg)):
            ev.arg[name][:] = b
        return ev

    def _solve(self, ev, w0, par):
        arg = ev.arg
        arg["x0"][:] = w0
        arg["p"][:] = par
        arg["lam_x0"][:] = self._lam_x
        arg["lam_g0"][:] = self._lam_g
        try:
            ev()
            st = ev.stats()
        except RuntimeError:
            # CasADi raises on some internal failures (seen: reading the stats of an
            # sqpmethod solve that broke off); that is a failed solve, not a crash
            return False, math.nan, w0, self._lam_x, self._lam_g
        ok = bool(st.get("success", False))
        if not ok and st.get("return_status") == "Search_Direction_Becomes_Too_Small":
            # Near the optimum the SQP's absolute dual-infeasibility test can sit at
            # round-off level; a vanishing step at a primal-feasible point is then the
            # optimum (checked against IPOPT: costs agree to 1e-11). Accept it.
            g = ev.out["g"]
            ok = bool(np.all(g >= self._lbg - 1e-8) and np.all(g <= self._ubg + 1e-8))
        # the outputs are the evaluator's arrays (overwritten by its next solve)
        out = ev.out
        return (ok, float(st.get("iter_count", math.nan)), out["x"], out["lam_x"],
                out["lam_g"])

    def _ipopt(self):
        """The SQP's IPOPT fallback (its evaluator), built on first use."""
        if self._ipopt_solver is None:
            self._ipopt_solver = self._make_nlpsol(
                {"x": self._w, "p": self._p, "f": self._J, "g": self._g}, "ipopt", extra=False)
            self._ipopt_eval = self._evaluator(self._ipopt_solver)
        return self._ipopt_eval


class _DeadlineCallback(ca.Callback):
    """CasADi iteration callback that stops a solve once the clock passes the MPC's
    ``_stop_at`` (returning 1 asks the solver to stop); it records that the solve was cut."""

    def __init__(self, mpc):
        ca.Callback.__init__(self)
        self._mpc = mpc
        self.construct("mpc_deadline", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name, m = ca.nlpsol_out(i), self._mpc
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(m._nw)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(m._lbg.size)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        m = self._mpc
        if m._clock() >= m._stop_at:
            m._cut = True
            return [1]
        return [0]
