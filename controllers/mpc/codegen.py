"""Compile CasADi-generated C code once, into a cache shared by later processes.

:class:`Evaluator` runs a CasADi function (generated or not) in place on preallocated numpy
arrays, without the conversion of every argument and result to and from ``casadi.DM``.

The libraries live in the toolkit's cache folder (:func:`plant.storage.cache_dir`). A library is named by a hash of everything that determines
its code (the caller passes a key: the serialised CasADi functions, solver options, CasADi
version and compiler flags), so a changed problem never loads stale machine code.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from plant.storage import atomic_writer, cache_dir, digest

#: Flags the generated code is compiled with (part of the cache key).
CFLAGS = ("-O1", "-fPIC", "-shared", "-fno-math-errno")


def compiler() -> str:
    """Path of the C compiler (``$CC`` or ``gcc``).

    Raises
    ------
    RuntimeError
        When no compiler is found.
    """
    name = os.environ.get("CC", "gcc")
    path = shutil.which(name)
    if path is None:
        raise RuntimeError(f"codegen=True needs a C compiler, but {name!r} is not on PATH; "
                           "install gcc (or set CC), or use codegen=False")
    return path


def problem_key(*parts) -> str:
    """SHA-256 (hex, first 24 digits) over ``parts`` (bytes or str) and the CasADi version
    and compiler flags."""
    return digest(ca.__version__, " ".join(CFLAGS), *parts)[:24]


def build(name: str, key: str, generate) -> tuple[Path, bool]:
    """The shared library ``name_key.so`` from the cache, compiling it first if needed.

    Parameters
    ----------
    name : str
        Stem of the library file.
    key : str
        :func:`problem_key` of the code.
    generate : callable
        ``generate(c_file_path)`` writes the C source (called only on a cache miss).

    Returns
    -------
    (path, compiled) : (pathlib.Path, bool)
        The library, and whether it was compiled in this call.

    Raises
    ------
    RuntimeError
        Without a C compiler, or when compilation fails (the compiler's message included).
    """
    folder = cache_dir()
    lib = folder / f"{name}_{key}.so"
    if lib.exists():
        return lib, False
    cc = compiler()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RuntimeError(f"cannot create the codegen cache folder {folder}: {exc}; set "
                           "CARTPOLE_CACHE_DIR to a writable folder") from exc
    with tempfile.TemporaryDirectory(prefix="cartpole-codegen-") as tmp:
        src = Path(tmp) / f"{name}.c"
        generate(str(src))
        out = Path(tmp) / lib.name
        res = subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling the generated solver failed:\n{res.stderr[-2000:]}")
        # atomic: a concurrent process sees all or nothing
        atomic_writer(lib, lambda part: shutil.copyfile(out, part), mode=0o755)
    return lib, True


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
