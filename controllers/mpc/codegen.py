"""The MPC's generated solvers: their C code, and their evaluation in place.

:func:`write_dependencies` writes the C code of an NLP solver's functions, which
:func:`plant._codegen.build` compiles into the cache shared by later processes (its folder
and hashing live there, beside the mechanisms' generated kernels). :class:`Evaluator` runs a
CasADi function (generated or not) in place on preallocated numpy arrays, without the
conversion of every argument and result to and from ``casadi.DM``.
"""
from __future__ import annotations

import os
from pathlib import Path

import casadi as ca
import numpy as np


def write_dependencies(solver, path) -> Path:
    """Write the C code of an NLP solver's dependencies (its oracle and every function it
    calls), the same file ``solver.generate_dependencies`` writes, to ``path`` without
    changing the working folder (CasADi's own method writes into the working folder).

    Parameters
    ----------
    solver : casadi.Function
        An ``nlpsol``.
    path : str or Path
        The ``.c`` file to write; its folder must exist.
    """
    folder, name = os.path.split(os.fspath(path))
    gen = ca.CodeGenerator(name)
    gen.add(solver.oracle())
    for fname in solver.get_function():
        gen.add(solver.get_function(fname))
    gen.generate(os.path.join(folder, ""))
    return Path(path)


def dependencies_writer(solver):
    """``generate(path)`` for :func:`build`: :func:`write_dependencies` of ``solver``.

    Parameters
    ----------
    solver : casadi.Function
        An ``nlpsol``.
    """
    def generate(path):
        write_dependencies(solver, path)
    return generate


class Evaluator:
    """A CasADi function evaluated in place on preallocated numpy arrays.

    ``args[i]`` and ``res[i]`` hold the nonzeros of input and output ``i`` (column-major for a
    dense matrix). Write the inputs in place (``args[i][:] = ...``; an input keeps its value
    until it is written again), call the evaluator, read the outputs; the next call overwrites
    them. This is the same numeric evaluation as ``function(...)``, without converting every
    argument and result to and from ``casadi.DM`` (for the MPC's solvers that conversion cost
    more than a warm-started solve).

    Parameters
    ----------
    function : casadi.Function
        Any CasADi function: an SX or MX function, an ``nlpsol``, a ``conic`` or an
        ``external`` (generated code).
    """

    def __init__(self, function):
        self.function = function
        self._buf, self._eval = function.buffer()
        self.args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))
        self.arg = dict(zip(function.name_in(), self.args))
        self.out = dict(zip(function.name_out(), self.res))

    def __call__(self):
        """Evaluate; returns the list of outputs :attr:`res`."""
        self._eval()
        return self.res

    def stats(self):
        """The solver statistics of the last evaluation (``function.stats()`` of this
        evaluator's own memory)."""
        return self._buf.stats()
