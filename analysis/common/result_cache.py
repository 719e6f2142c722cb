"""Results that take seconds to compute and never change for the same inputs, kept on disk
between runs: the report's best-PID search and the paper's re-run optimisations.

An entry lives in ``<cache>/results/<kind>/<key>.json``, where ``<cache>`` is the folder the
generated MPC code is compiled into (:func:`plant.storage.cache_dir`:
``$CARTPOLE_CACHE_DIR``, else ``$XDG_CACHE_HOME/cartpole-control``). Its key
(:func:`result_key`) is a SHA-256 over the caller's inputs (plant parameters, tuning
settings, scenario), the package's version, the versions of the numerical libraries and a
digest of the source of the packages that compute the result (:func:`code_digest`), so an
edited objective or integrator never returns a stale result.

Entries are JSON (floats written as ``repr``, which reads back to the same double, so a
cached result equals the computed one bit for bit), written atomically. A missing, corrupted
or unreadable entry, or a cache folder that cannot be written, means the result is computed;
the cache never raises. :func:`bypassed` turns reading and writing off for a block (the
command line's ``--no-cache``).
"""
from __future__ import annotations

import contextlib
import contextvars
import datetime
import functools
import json
from dataclasses import dataclass
from pathlib import Path

from plant.storage import atomic_write_bytes, cache_dir, digest

__all__ = ["CacheHit", "cache_root", "result_key", "code_digest", "package_version", "load",
           "store", "cached", "bypassed", "enabled", "SUBFOLDER"]

#: The sub-folder of the cache root that holds the results (beside the compiled MPC code).
SUBFOLDER = "results"
#: The packages whose source decides a cached result (part of every key).
CODE_PACKAGES = ("plant", "controllers", "analysis")

_ENABLED = contextvars.ContextVar("cartpole_result_cache", default=True)


@dataclass(frozen=True)
class CacheHit:
    """Where a result read from the cache comes from.

    Attributes
    ----------
    kind : str
        The kind of result (the sub-folder).
    key : str
        Its key (hex).
    created : str
        When it was computed (UTC, ISO 8601, seconds).
    """

    kind: str
    key: str
    created: str

    @property
    def note(self) -> str:
        """``"from the cache of 2026-12-17 21:40 UTC, key 3f2a9c1d0b7e"``: what a page says
        of a result it did not compute."""
        when = self.created.replace("T", " ")[:16]
        return f"from the cache of {when} UTC, key {self.key[:12]}"


def cache_root() -> Path:
    """The folder of the cached results (not created here)."""
    return cache_dir() / SUBFOLDER


def package_version() -> str:
    """The installed version of this package (``"unknown"`` when it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version("cartpole-control")
    except metadata.PackageNotFoundError:
        return "unknown"


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 (hex) over the source files of :data:`CODE_PACKAGES`, in path order (read
    once per process)."""
    root = Path(__file__).resolve().parent.parent
    return digest(*(part for package in CODE_PACKAGES
                     for path in sorted((root / package).rglob("*.py"))
                     for part in (str(path.relative_to(root)), path.read_bytes())))


def _library_versions() -> str:
    import numba
    import numpy
    import scipy

    return f"numpy {numpy.__version__}, scipy {scipy.__version__}, numba {numba.__version__}"


def result_key(kind: str, *inputs) -> str:
    """The key (SHA-256, hex) of a result of ``kind`` computed from ``inputs``.

    Parameters
    ----------
    kind : str
        The kind of result (e.g. ``"best-pid"``).
    *inputs : object
        What the result depends on, each given by its ``repr`` (plant parameters, settings,
        scenario); the package version, the numerical libraries' versions and
        :func:`code_digest` are added here.
    """
    return digest(kind, package_version(), _library_versions(), code_digest(),
                  *(repr(x) for x in inputs))


def enabled() -> bool:
    """Whether the cache is read and written here (``False`` inside :func:`bypassed`)."""
    return _ENABLED.get()


@contextlib.contextmanager
def bypassed(active: bool = True):
    """A block in which every cached result is computed and nothing is written.

    Parameters
    ----------
    active : bool
        ``False`` leaves the cache as it is (for ``with bypassed(not use_cache):``).
    """
    token = _ENABLED.set(False) if active else None
    try:
        yield
    finally:
        if token is not None:
            _ENABLED.reset(token)


def _path(kind: str, key: str) -> Path:
    if not kind or "/" in kind or kind.startswith("."):
        raise ValueError(f"kind must be a plain folder name, got {kind!r}")
    return cache_root() / kind / f"{key}.json"


def load(kind: str, key: str):
    """``(value, CacheHit)`` of the entry, or ``None`` when there is none, it cannot be read
    or it is not a well-formed entry of that kind and key (then it will be computed again and
    overwritten), or the cache is bypassed.

    Parameters
    ----------
    kind : str
    key : str
    """
    if not enabled():
        return None
    try:
        entry = json.loads(_path(kind, key).read_text(encoding="utf-8"))
        if entry["kind"] != kind or entry["key"] != key:
            return None
        created = str(entry["created"])
        datetime.datetime.fromisoformat(created)
        return entry["value"], CacheHit(kind, key, created)
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None


def store(kind: str, key: str, value) -> Path | None:
    """Write ``value`` (JSON-ready: numbers, strings, lists, dicts, ``None``) as the entry,
    atomically; the path, or ``None`` when the cache is bypassed or cannot be written.

    Parameters
    ----------
    kind : str
    key : str
    value : object
    """
    if not enabled():
        return None
    created = datetime.datetime.now(datetime.timezone.utc).replace(tzinfo=None)
    entry = {"kind": kind, "key": key, "created": created.isoformat(timespec="seconds"),
             "version": package_version(), "value": value}
    try:
        data = json.dumps(entry, allow_nan=True).encode("utf-8")
        return atomic_write_bytes(_path(kind, key), data)
    except (OSError, TypeError, ValueError):
        return None


def cached(kind: str, inputs: tuple, compute, *, encode=lambda v: v, decode=lambda v: v):
    """``(result, CacheHit or None)``: the cached result of ``compute()`` for ``inputs``,
    computing and storing it on a miss.

    Parameters
    ----------
    kind : str
        The kind of result (the entry's sub-folder).
    inputs : tuple
        What the result depends on (see :func:`result_key`).
    compute : callable
        ``compute() -> result``.
    encode, decode : callable
        ``result -> JSON-ready value`` and back; a value ``decode`` refuses (any exception)
        counts as a corrupted entry.

    Returns
    -------
    result : object
    hit : CacheHit or None
        Where the result came from; ``None`` when it was computed here.
    """
    key = result_key(kind, *inputs)
    found = load(kind, key)
    if found is not None:
        try:
            return decode(found[0]), found[1]
        except Exception:       # noqa: BLE001 - a malformed entry is recomputed
            pass
    result = compute()
    store(kind, key, encode(result))
    return result, None
