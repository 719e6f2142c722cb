"""Generated code, compiled once into a cache shared by later processes.

The cache folder is ``$CARTPOLE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/cartpole-control``
(``~/.cache/cartpole-control``; :func:`plant.storage.cache_dir`). A file is named by a hash of everything that determines
its code (the caller passes a key: the serialised CasADi functions or the generated source,
solver options, CasADi version and compiler flags), so a changed problem never loads stale
machine code. Files enter the folder atomically (written aside, then renamed), with the
user's umask, so a concurrent process sees all of a file or none of it.

:func:`build` compiles CasADi-generated C code with the system compiler (the MPC's solvers);
:func:`cached_source` keeps generated Python source (the mechanisms' numba kernels, which
numba then caches next to it).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from plant.storage import atomic_write_text, atomic_writer, cache_dir, digest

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


def _folder() -> Path:
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RuntimeError(f"cannot create the codegen cache folder {folder}: {exc}; set "
                           "CARTPOLE_CACHE_DIR to a writable folder") from exc
    return folder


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
    lib = cache_dir() / f"{name}_{key}.so"
    if lib.exists():
        return lib, False
    cc = compiler()
    folder = _folder()
    with tempfile.TemporaryDirectory(prefix="cartpole-codegen-") as tmp:
        src = Path(tmp) / f"{name}.c"
        generate(str(src))
        out = Path(tmp) / lib.name
        res = subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling the generated solver failed:\n{res.stderr[-2000:]}")
        # atomic: a concurrent process sees all or nothing
        atomic_writer(folder / lib.name, lambda part: shutil.copyfile(out, part), mode=0o755)
    return lib, True


def cached_source(name: str, key: str, text: str) -> tuple[Path, bool]:
    """The Python module ``name_key.py`` holding ``text``, from the cache or written now.

    Parameters
    ----------
    name : str
        Stem of the file (a valid Python identifier, so the file imports as a module).
    key : str
        :func:`problem_key` of the source.
    text : str
        The module's source (written only on a cache miss).

    Returns
    -------
    (path, written) : (pathlib.Path, bool)
        The file, and whether it was written in this call.

    Raises
    ------
    RuntimeError
        When the cache folder cannot be created.
    """
    path = cache_dir() / f"{name}_{key}.py"
    if path.exists():
        return path, False
    folder = _folder()
    atomic_write_text(folder / path.name, text)
    return path, True
