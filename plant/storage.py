"""Files on disk: atomic writing, TOML, the cache folder and content hashes.

Every file the toolkit writes goes through :func:`atomic_writer` (a temporary file in the
target folder, then a rename, so an interrupted write never leaves a broken file behind; the
folder is created; the file gets the user's umask, never ``mkstemp``'s private ``0600``).
Plant files and scenario files are read by :func:`read_toml` and written with
:func:`toml_value` / :func:`toml_document`. Compiled solvers, numba's staleness stamps and
cached results live under :func:`cache_dir`, named by :func:`digest`.

This module sits at the bottom of the layers (``plant``), so that every package above can
use it.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Mapping

__all__ = ["current_umask", "interrupt", "deferred_interrupts", "atomic_writer",
           "atomic_write_bytes", "atomic_write_text", "read_toml", "toml_value",
           "toml_document", "cache_dir", "digest", "CACHE_ENV"]

#: The environment variable that names the cache folder.
CACHE_ENV = "CARTPOLE_CACHE_DIR"


# -- atomic writing ------------------------------------------------------------------------

def current_umask() -> int:
    """The process's umask, read without changing it where the system allows
    (``/proc/self/status``), else by setting and restoring it.

    Returns
    -------
    int
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _Critical:
    """Whether the temporary file of :func:`atomic_writer` is being created, so that a
    signal handler using :func:`interrupt` defers its exception until the file's name is
    known (and it can be removed)."""

    depth = 0
    pending: BaseException | None = None


def interrupt(exc: BaseException) -> None:
    """Raise ``exc`` from a signal handler, unless :func:`atomic_writer` is creating its
    temporary file; then it is raised as soon as the file can be cleaned up.

    Parameters
    ----------
    exc : BaseException
        The exception the signal stands for (``KeyboardInterrupt``, a termination).
    """
    if _Critical.depth:
        _Critical.pending = exc
        return
    raise exc


@contextmanager
def deferred_interrupts():
    """A block during which a signal handler that uses :func:`interrupt` does not raise; its
    exception is raised when the (outermost) block ends. For the few statements between
    creating a file and knowing its name."""
    _Critical.depth += 1
    try:
        yield
    finally:
        _Critical.depth -= 1
    if _Critical.pending is not None and not _Critical.depth:
        exc, _Critical.pending = _Critical.pending, None
        raise exc


def atomic_writer(path, write, *, mode: int = 0o666) -> Path:
    """Call ``write(tmp_path)`` to produce the file at a temporary path in the target folder,
    then rename it to ``path``, so that an interrupted write never leaves a broken file
    behind. Works for libraries that insist on writing to a file name (matplotlib, PdfPages).

    Missing folders on the way are created. The file gets the mode a plain ``open()`` would
    give it (``mode`` less the umask, so ``0644`` under umask 022), not ``mkstemp``'s private
    ``0600``. The temporary file is removed on any exception, ``KeyboardInterrupt`` and
    ``SystemExit`` included (the command line turns SIGTERM into one, through
    :func:`interrupt`).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (replaced if it exists).
    write : callable
        ``write(tmp_path)`` writes the whole file at ``tmp_path`` (a ``str``).
    mode : int
        Permission bits before the umask (``0o755`` for a shared library).

    Returns
    -------
    pathlib.Path
        ``path``.

    See Also
    --------
    atomic_write_bytes, atomic_write_text
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with deferred_interrupts():
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix,
                                       dir=path.parent)
            try:
                os.fchmod(fd, mode & ~current_umask())
            finally:
                os.close(fd)
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        raise
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_writer`), synced to disk.

    Parameters
    ----------
    path : str or os.PathLike
    data : bytes

    Returns
    -------
    pathlib.Path
    """
    def write(tmp):
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return atomic_writer(path, write)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or os.PathLike
    text : str

    Returns
    -------
    pathlib.Path
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


# -- TOML ----------------------------------------------------------------------------------

def read_toml(path, what: str) -> dict:
    """The document in the TOML file ``path`` (read with the standard library's ``tomllib``).

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        What the file should be (``"plant file"``, ``"scenario file"``), for the messages.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        For a file that cannot be read, is not UTF-8 text, is not TOML or nests arrays or
        tables too deep to read, naming the file.
    """
    import tomllib

    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not a valid TOML {what} ({exc})") from None
    except RecursionError as exc:
        raise ValueError(f"{path}: not a {what} (arrays or tables nested too deep "
                         "to read)") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a {what} (not UTF-8 text: {exc})") from exc
    except OSError as exc:
        raise ValueError(f"{path}: cannot read this {what} ({exc.strerror or exc})") from exc


def toml_value(v) -> str:
    """``v`` (bool, int, float, str, or a list or tuple of them) as a TOML value; floats in
    full precision (``repr``: ``inf``, ``nan``, ``1e-05`` and ``0.5`` are TOML floats), so
    the file reads back to the same double.

    Parameters
    ----------
    v : bool, int, float, str, list or tuple

    Returns
    -------
    str

    Raises
    ------
    ValueError
        For any other type.
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        # a TOML basic string: JSON's escapes are TOML's, and DEL must be escaped too
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {v!r} to TOML")


def toml_document(values: Mapping, tables: Mapping = (), arrays: Mapping = (),
                  comment: str | None = None) -> str:
    """A TOML document: ``key = value`` lines, then ``[table]`` sections, then
    ``[[array]]`` sections, each in the order given.

    Parameters
    ----------
    values : Mapping
        Top-level keys and their values (see :func:`toml_value`).
    tables : Mapping
        Table name -> mapping of its keys and values.
    arrays : Mapping
        Array name -> sequence of mappings, one ``[[name]]`` section each.
    comment : str or None
        A first line, written as ``# comment``.

    Returns
    -------
    str
        The text, ending in a newline.
    """
    lines = [] if comment is None else [f"# {comment}"]
    lines += [f"{k} = {toml_value(v)}" for k, v in values.items()]
    for name, table in dict(tables).items():
        lines += ["", f"[{name}]"] + [f"{k} = {toml_value(v)}" for k, v in table.items()]
    for name, items in dict(arrays).items():
        for item in items:
            lines += ["", f"[[{name}]]"] + [f"{k} = {toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


# -- the cache folder and hashes -----------------------------------------------------------

def cache_dir() -> Path:
    """The folder of everything the toolkit caches between runs (not created here):
    ``$CARTPOLE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/cartpole-control``
    (``~/.cache/cartpole-control``).

    Returns
    -------
    pathlib.Path

    See Also
    --------
    digest
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cartpole-control"


def digest(*parts) -> str:
    """SHA-256 (hex) over ``parts``, each ``bytes`` as it is or else its ``str`` in UTF-8,
    each followed by a zero byte (so ``("ab", "c")`` and ``("a", "bc")`` differ).

    Parameters
    ----------
    *parts : bytes or object

    Returns
    -------
    str
        64 hex digits.
    """
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else str(part).encode())
        h.update(b"\0")
    return h.hexdigest()
