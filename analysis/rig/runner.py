"""Running a controller on a rig in real time: :func:`run_on_rig`, its :class:`Safety`
settings and its result :class:`RigRun`; :func:`rig_controller` builds a line-up controller
for a rig's sensor.

The loop, once per sample ``k`` at ``t0 + k dt`` on a monotonic clock: wait for the tick
(sleep, then spin the last ``spin`` seconds; a loop that wakes a whole period late skips to
the latest tick passed and counts the overrun), read the link's measurement, check it, call the
controller on it, clip the force, check the deadline, send the command, log the sample. Every
sample goes to the toolkit's log format (:mod:`analysis.identification.logfile`: ``t, x,
theta, u`` with the rig's time of each measurement, plus the columns :data:`RIG_COLUMNS`), so
the log goes straight back into :func:`analysis.identify`.

Safety first. The run stops, commanding zero force, on the first of: the cart beyond the
track limit; no valid measurement for ``Safety.watchdog`` samples in a row; a command not
ready by the deadline; SIGINT or SIGTERM; a controller that raises or returns a non-finite
force; a link that fails. The log is written atomically when the run ends, however it ends.
"""
from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np

__all__ = ["Safety", "RigRun", "run_on_rig", "rig_controller", "ENDINGS", "RIG_COLUMNS",
           "RealTimePriority", "wait_until"]

#: How a run on the rig ended (:attr:`RigRun.ended`).
ENDINGS = ("duration", "track", "watchdog", "deadline", "signal", "controller", "link")
#: The columns a rig's log has beside ``t, x, theta, u``: the sample's lateness (s, its
#: start after its tick) and the controller's solve time (s).
RIG_COLUMNS = ("lateness", "solve_time")


def _positive(name, value, *, allow_none=False, integer=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    if integer and (not float(value).is_integer() or value < 1):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return int(value) if integer else float(value)


@dataclass(frozen=True)
class Safety:
    """The limits a run on a rig keeps (frozen, validated).

    Parameters
    ----------
    force_limit : float
        N, > 0: every command is clipped to ``+-force_limit`` (the clipped samples are
        counted, :attr:`RigRun.clipped`).
    track_limit : float
        m, > 0: a measured ``|x|`` beyond it commands zero force and stops the run.
    watchdog : int
        Sample periods, >= 1 (default 2): a sample without a valid measurement when none
        has come for this many periods (since the last valid one, or the run's start)
        commands zero force and stops the run.
    deadline : float or None
        s after a sample's tick by which its command must be sent, > 0 (default ``None``:
        the sample period); a later command is not sent: zero force, and the run stops.
    read_timeout : float or None
        s a read waits for the rig's answer, > 0 (default ``None``: half the sample period).

    Raises
    ------
    ValueError, TypeError
        For a value out of range or not a number, naming the field.
    """

    force_limit: float
    track_limit: float
    watchdog: int = 2
    deadline: float | None = None
    read_timeout: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "force_limit", _positive("force_limit", self.force_limit))
        object.__setattr__(self, "track_limit", _positive("track_limit", self.track_limit))
        object.__setattr__(self, "watchdog", _positive("watchdog", self.watchdog,
                                                       integer=True))
        for name in ("deadline", "read_timeout"):
            object.__setattr__(self, name, _positive(name, getattr(self, name),
                                                     allow_none=True))


def _frozen(values) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RigRun:
    """A run on a rig, sample by sample (one entry per logged sample, i.e. per sample with a
    valid measurement).

    Attributes
    ----------
    t : ndarray
        The rig's time of each measurement (s).
    x, theta : ndarray
        The measured cart position (m) and rod angle (rad).
    u : ndarray
        The force command sent for the sample (N, after clipping; 0 on the stopping sample).
    lateness : ndarray
        The sample's start after its tick (s).
    solve_time : ndarray
        The controller's call (s).
    read_time : ndarray
        From the request to the rig's answer (s).
    ended : str
        One of :data:`ENDINGS`: ``"duration"`` when the run lasted its duration.
    message : str
        How it ended, in a sentence.
    dt : float
        The sample period (s).
    samples : int
        Ticks the run reached (with or without a measurement).
    missed : int
        Ticks without a valid measurement.
    overruns : int
        Ticks skipped because the loop woke a whole period or more after them (the next
        sample is taken at the latest tick passed, not every missed one back to back).
    clipped : int
        Commands clipped to the force limit.
    realtime : bool
        The loop ran at a real-time priority.
    dropped : mapping
        Records the link dropped, by reason (:data:`analysis.rig.links.DROP_REASONS`).
    log_path : pathlib.Path or None
        Where the log was written.
    """

    t: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    lateness: np.ndarray
    solve_time: np.ndarray
    read_time: np.ndarray
    ended: str
    message: str
    dt: float
    samples: int
    missed: int
    overruns: int
    clipped: int
    realtime: bool = False
    dropped: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    log_path: Path | None = None

    @property
    def completed(self) -> bool:
        """True when the run lasted its whole duration without a safety stop."""
        return self.ended == "duration"

    def log(self) -> dict:
        """The run as a log mapping for :func:`analysis.identification.logfile.write_log`:
        ``t, x, theta, u`` and :data:`RIG_COLUMNS`."""
        return {"t": self.t, "x": self.x, "theta": self.theta, "u": self.u,
                "lateness": self.lateness, "solve_time": self.solve_time}


def wait_until(target: float, clock, sleep, spin: float) -> float:
    """Wait until ``clock() >= target``: sleep while more than ``spin`` seconds are left,
    then spin; return the clock's time on waking.

    Parameters
    ----------
    target : float
        The clock's time to wait for.
    clock : callable
        ``clock() -> float`` seconds, monotonic.
    sleep : callable
        ``sleep(seconds)``.
    spin : float
        Seconds, >= 0, spent spinning rather than sleeping (a sleep's wake-up is late by
        a scheduler's tick; a spin is not).
    """
    while True:
        now = clock()
        left = target - now
        if left <= 0:
            return now
        if left > spin:
            sleep(left - spin)


class RealTimePriority:
    """A context that asks the OS to schedule the calling thread in real time (Linux
    ``SCHED_FIFO`` at ``priority``) and restores its policy on exit; :attr:`granted` says
    whether the OS agreed (it needs the privilege: root, ``CAP_SYS_NICE`` or an ``rtprio``
    limit; elsewhere, and on systems without ``sched_setscheduler``, nothing changes).

    Parameters
    ----------
    enabled : bool
        Ask at all.
    priority : int
        The real-time priority, 1 (lowest) to 99 (default 10: above every ordinary process,
        below the kernel's own real-time threads).
    """

    def __init__(self, enabled: bool = True, priority: int = 10):
        self.enabled, self.priority, self.granted = enabled, priority, False
        self._previous = None

    def __enter__(self):
        import os

        if self.enabled and hasattr(os, "sched_setscheduler"):
            try:
                self._previous = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                self.granted = True
            except OSError:
                self._previous = None
        return self

    def __exit__(self, *exc):
        import os

        if self.granted:
            policy, param = self._previous
            os.sched_setscheduler(0, policy, param)
        return False


class _StopSignals:
    """SIGINT and SIGTERM set a flag for the loop (in the main thread; elsewhere signals
    stay as they are)."""

    def __init__(self, enabled: bool):
        self.received = None
        self._previous = {}
        if enabled and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._on)

    def _on(self, signum, frame):
        if self.received is None:
            self.received = signum

    def restore(self):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


def run_on_rig(controller, link, duration: float, *, safety: Safety, log=None,
               clock=time.perf_counter, sleep=time.sleep, spin: float = 5e-4,
               handle_signals: bool = True, realtime: bool = False) -> RigRun:
    """Run ``controller`` on the rig behind ``link`` in real time for ``duration`` seconds.

    Parameters
    ----------
    controller : Controller
        With a sample period ``dt`` (s); called ``controller(k dt, y)`` with the link's
        measurement ``y`` (NaN where not measured), so it must read only what the rig
        measures (a full-state controller goes behind an estimator first:
        :func:`rig_controller`).
    link : RigLink
        The rig (:class:`analysis.rig.links.UdpLink`, :class:`~analysis.rig.links.SerialLink`
        or your own with ``read``, ``write``, ``close`` and ``counts``). It is not closed here.
    duration : float
        s, > 0: the run has ``ceil(duration / dt)`` samples.
    safety : Safety
        The limits (no defaults: a rig's limits are its own).
    log : str, os.PathLike or None
        Write the log here (CSV, atomically) when the run ends, however it ends.
    clock : callable
        ``clock() -> float`` seconds on a monotonic clock (default ``time.perf_counter``).
    sleep : callable
        ``sleep(seconds)`` (default ``time.sleep``).
    spin : float
        s, >= 0: the last part of each wait spent spinning (default 0.5 ms).
    handle_signals : bool
        Catch SIGINT and SIGTERM during the run (main thread only): zero force, and the run
        ends as ``"signal"``.
    realtime : bool
        Run the loop at a real-time priority (:class:`RealTimePriority`, where the OS grants
        it; :attr:`RigRun.realtime` says whether it did). On a loaded machine this is what
        keeps the deadline: an ordinary process waits its turn behind every other one.

    Returns
    -------
    RigRun

    Raises
    ------
    ValueError, TypeError
        Before any work, for a controller without a positive ``dt``, a bad ``duration``,
        ``spin`` or ``safety``, or a ``log`` in a folder that does not exist.
    """
    from analysis.identification.logfile import write_log
    from analysis.simulation.harness import controller_reads
    from plant.sensors import STATE_NAMES

    if not callable(controller):
        raise TypeError(f"controller must be callable, got {type(controller).__name__}")
    dt = getattr(controller, "dt", None)
    if dt is None:
        raise ValueError("controller: a rig runs a controller at its sample period; this one "
                         "has dt = None (every plant step): give it a dt")
    dt = _positive("controller.dt", dt)
    duration = _positive("duration", duration)
    if not isinstance(safety, Safety):
        raise TypeError(f"safety must be a Safety, got {type(safety).__name__}")
    if isinstance(spin, bool) or not isinstance(spin, (int, float)) or not 0 <= spin < dt:
        raise ValueError(f"spin must be in [0, dt = {dt:g}) s, got {spin!r}")
    for name in ("read", "write", "close"):
        if not callable(getattr(link, name, None)):
            raise TypeError(f"link must have read, write and close (a RigLink); it has no "
                            f"{name}")
    if log is not None and not Path(log).parent.is_dir():
        raise ValueError(f"log: the folder {Path(log).parent} does not exist")
    reads = [STATE_NAMES.index(n) for n in controller_reads(controller)]
    n_samples = max(1, math.ceil(duration / dt - 1e-9))
    deadline = safety.deadline if safety.deadline is not None else dt
    timeout = safety.read_timeout if safety.read_timeout is not None else 0.5 * dt
    rows = []                         # (t, x, theta, u, lateness, solve, read)
    missed = clipped = samples = overruns = 0
    ended, message = "duration", f"ran the whole {duration:g} s"
    stop_signals = _StopSignals(handle_signals)
    priority = RealTimePriority(realtime)
    t0 = None
    try:
        # a first call on a measurement before the clock starts: the controller's first call
        # may compile code (seconds), which no sample's deadline could absorb
        got = link.read(max(timeout, 0.5))
        try:
            if got is not None and all(math.isfinite(got[1][i]) for i in reads):
                controller.reset()
                controller(0.0, np.asarray(got[1], dtype=float))
            controller.reset()
        except Exception as exc:               # a controller's failure is a safe stop
            ended = "controller"
            message = f"the controller raised {type(exc).__name__} before the run: {exc}"
        priority.__enter__()
        t0 = last_good = clock()
        k = -1
        while k + 1 < n_samples and ended == "duration":
            k += 1
            tick = t0 + k * dt
            woke = wait_until(tick, clock, sleep, spin)
            behind = math.floor((woke - t0) / dt + 1e-9)
            if behind > k:                 # whole periods passed while late: skip their
                overruns += min(behind, n_samples) - k       # ticks rather than run them
                k = behind                                   # back to back
                if k >= n_samples:
                    break
                tick = t0 + k * dt
            samples = k + 1
            if stop_signals.received is not None:
                ended = "signal"
                message = (f"stopped by {signal.Signals(stop_signals.received).name} at "
                           f"sample {k}")
                break
            got = link.read(timeout)
            read_done = clock()
            if got is None:
                missed += 1
                quiet = read_done - last_good
                if quiet >= safety.watchdog * dt - 1e-12:
                    ended = "watchdog"
                    message = (f"no valid measurement for {1e3 * quiet:.3g} ms, "
                               f"{safety.watchdog} sample periods or more (at sample {k})")
                    break
                continue
            last_good = read_done
            t_rig, y = got
            y = np.asarray(y, dtype=float)
            row = [float(t_rig), float(y[0]), float(y[2]), 0.0, woke - tick, 0.0,
                   read_done - woke]
            if not math.isfinite(y[0]):
                ended, message = "controller", "the rig does not measure x: no track limit"
                break
            if abs(y[0]) > safety.track_limit:
                rows.append(row)
                ended = "track"
                message = (f"|x| = {abs(y[0]):.4g} m beyond the track limit "
                           f"{safety.track_limit:g} m at sample {k}")
                break
            bad = [STATE_NAMES[i] for i in reads if not math.isfinite(y[i])]
            if bad:
                ended = "controller"
                message = (f"the controller reads {', '.join(bad)}, which the rig does not "
                           "measure (put an estimator in front: rig_controller)")
                break
            try:
                u = float(controller(k * dt, y))
            except Exception as exc:           # a controller's failure is a safe stop
                rows.append(row)
                ended = "controller"
                message = f"the controller raised {type(exc).__name__}: {exc}"
                break
            done = clock()
            row[5] = done - read_done
            if not math.isfinite(u):
                rows.append(row)
                ended, message = "controller", f"the controller returned u = {u!r}"
                break
            if done - tick > deadline:
                rows.append(row)
                ended = "deadline"
                message = (f"the command of sample {k} was ready {1e3 * (done - tick):.3g} "
                           f"ms after its tick, past the {1e3 * deadline:.3g} ms deadline")
                break
            uc = min(max(u, -safety.force_limit), safety.force_limit)
            clipped += uc != u
            link.write(uc)
            row[3] = uc
            rows.append(row)
    except OSError as exc:
        ended, message = "link", f"the link failed: {exc}"
    finally:
        try:
            link.write(0.0)                # whatever happened: zero force
        except Exception:                  # noqa: BLE001 - a dead link cannot be told more
            pass
        priority.__exit__()
        stop_signals.restore()
        cols = np.array(rows, dtype=float).reshape(-1, 7).T
        run = RigRun(*(_frozen(c) for c in cols), ended=ended, message=message, dt=dt,
                     samples=samples, missed=missed, overruns=overruns,
                     clipped=int(clipped), realtime=priority.granted,
                     dropped=MappingProxyType(dict(getattr(link, "counts", {}) or {})))
        if log is not None:
            path = write_log(log, run.log(), extra=RIG_COLUMNS)
            run = replace(run, log_path=path)
    return run


def rig_controller(name: str, plant, sensor, dt: float):
    """A controller of the line-up (or a plugin or ``NAME=module:callable`` spec, as
    :func:`analysis.experiments.lineup.resolve_controllers` reads them) designed on ``plant``
    at the sample period ``dt``, behind its estimator when ``sensor`` does not measure what
    it reads (as :func:`analysis.experiments.compare.run_pair` does).

    Parameters
    ----------
    name : str
        ``"LQG"``, ``"LQR"``, ``"PID"``, ...
    plant : CartPole
        The design model (the identified rig).
    sensor : plant.Sensor
        What the rig measures.
    dt : float
        The sample period (s).

    Returns
    -------
    Controller

    Raises
    ------
    ValueError
        For an unknown name, a controller that runs at another rate, or one that reads what
        the sensor does not measure and has no estimator.
    """
    from controllers.factories import named_estimator, observe
    from analysis.experiments.lineup import resolve_controllers
    from analysis.simulation.harness import controller_reads
    from plant.sensors import missing_outputs

    dt = _positive("dt", dt)
    factories = resolve_controllers([name], plant)
    (factory,) = factories.values()
    ctrl = factory(plant, dt=dt)
    own = getattr(ctrl, "dt", None)
    if own is None or not math.isclose(own, dt, rel_tol=1e-9):
        raise ValueError(f"controller {name!r} runs at dt = {own!r}, not the rig's {dt:g} s")
    missing = () if sensor.full_state else missing_outputs(controller_reads(ctrl), sensor)
    if missing:
        try:
            kind = named_estimator(factory, missing, sensor)
        except ValueError as exc:
            raise ValueError(f"controller {name!r} {exc}") from None
        ctrl = observe(ctrl, kind, plant, sensor)
    return ctrl
