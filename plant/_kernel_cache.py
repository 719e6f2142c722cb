"""Keep numba's on-disk cache honest across modules.

numba keys a cached kernel on the file that defines it (its timestamp and size) and on its
own bytecode. A kernel that inlines code from *other* modules (the fused rollouts inline the
equations of motion and the PID law) would therefore be loaded stale after those modules
change. :func:`invalidate_stale` records a digest of the sources a set of kernels is compiled
from, next to numba's own index files, and flushes the kernels' cache when it differs.
"""
from __future__ import annotations

from pathlib import Path

from plant.storage import atomic_write_text, digest


def invalidate_stale(name: str, dispatchers, sources) -> bool:
    """Flush the on-disk cache of ``dispatchers`` unless it was built from ``sources`` as they
    are now. Returns True when a flush happened. Best effort: an unwritable cache folder is
    left alone (numba then does not cache there either)."""
    dispatchers = list(dispatchers)
    stamped = digest(*(Path(f).read_bytes() for f in sources))
    try:
        folder = Path(dispatchers[0]._cache.cache_path)
    except AttributeError:      # caching disabled
        return False
    stamp = folder / f"{name}.sources.sha256"
    try:
        if stamp.read_text() == stamped:
            return False
    except OSError:
        pass
    for d in dispatchers:
        d._cache.flush()
    try:
        atomic_write_text(stamp, stamped)
    except OSError:
        pass
    return True
