"""What the benchmarks share for timing: a controller wrapper that records each call's wall
and CPU time, and an empty result cache for timing a cold build.

Imported by the benchmark scripts, which run from this folder (``python benchmarks/x.py``
puts it first on the path).
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time


class Timed:
    """A controller wrapper that records each call's wall-clock (``perf_counter``) and CPU
    (``thread_time``) time, in seconds, for every call since it was made (a reset of the
    wrapped controller keeps them, so one wrapper may time several runs).

    Parameters
    ----------
    controller : Controller
    """

    def __init__(self, controller):
        self.controller, self.dt = controller, controller.dt
        self.wall, self.cpu = [], []

    def reset(self):
        """Reset the wrapped controller (the records are kept)."""
        self.controller.reset()

    @property
    def last_info(self):
        """The wrapped controller's (empty for one without it)."""
        return getattr(self.controller, "last_info", {})

    def __call__(self, t, s):
        w, c = time.perf_counter(), time.thread_time()
        u = self.controller(t, s)
        self.cpu.append(time.thread_time() - c)
        self.wall.append(time.perf_counter() - w)
        return u


@contextlib.contextmanager
def empty_result_cache():
    """Point ``CARTPOLE_CACHE_DIR`` at a new empty folder for the block (so a generated
    solver is compiled, not loaded), and remove it afterwards."""
    cache = tempfile.mkdtemp(prefix="cartpole-bench-cache-")
    old = os.environ.get("CARTPOLE_CACHE_DIR")
    os.environ["CARTPOLE_CACHE_DIR"] = cache
    try:
        yield cache
    finally:
        if old is None:
            os.environ.pop("CARTPOLE_CACHE_DIR", None)
        else:
            os.environ["CARTPOLE_CACHE_DIR"] = old
        shutil.rmtree(cache, ignore_errors=True)
