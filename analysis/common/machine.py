"""The machine behind a measured time: its CPU, its cores and its load when it was measured.

A solve time or a wall time says little without the machine that measured it; every page
that prints one states :func:`machine` taken when the numbers were measured (a shared
machine's load average can double a solve time).
"""
from __future__ import annotations

import datetime
import os
import platform
from dataclasses import dataclass

__all__ = ["Machine", "machine"]


@dataclass(frozen=True)
class Machine:
    """The CPU and the load at one moment.

    Attributes
    ----------
    cpu : str
        The CPU's model name (``/proc/cpuinfo``'s, else ``platform.processor()``, else the
        architecture).
    cores : int
        Logical cores (``os.cpu_count()``).
    load : tuple of 3 floats or None
        The load average over 1, 5 and 15 minutes (``os.getloadavg()``), ``None`` where the
        system has none.
    when : str
        UTC time of the reading (ISO 8601, seconds).
    """

    cpu: str
    cores: int
    load: tuple | None
    when: str

    @property
    def note(self) -> str:
        """One line for a page: ``"AMD EPYC, 2 cores, load average 1.9 / 1.4 / 0.7 (1, 5,
        15 min) at 2026-12-24 18:30 UTC"``."""
        load = ("load average unknown" if self.load is None else
                "load average " + " / ".join(f"{v:.1f}" for v in self.load)
                + " (1, 5, 15 min)")
        return (f"{self.cpu}, {self.cores} core{'s' if self.cores != 1 else ''}, {load} at "
                f"{self.when.replace('T', ' ')[:16]} UTC")


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine() -> Machine:
    """The machine now: CPU model, logical cores and the load average."""
    try:
        load = tuple(float(v) for v in os.getloadavg())
    except (AttributeError, OSError):
        load = None
    now = datetime.datetime.now(datetime.timezone.utc).replace(tzinfo=None)
    return Machine(cpu=_cpu_name(), cores=os.cpu_count() or 1, load=load,
                   when=now.isoformat(timespec="seconds"))
