"""A simulated rig speaking the rig protocol over UDP: :class:`SimulatedRig`.

It runs ``plant.Simulator`` in real time: whenever a record arrives (and at least every few
milliseconds) the plant is stepped, with the command in force, up to the clock's present
(whole plant steps since the run started). A request is answered at once with a
``plant.Sensor``'s measurement of the state at that moment (its quantisation and noise); a
command takes effect from the next plant step and holds until the next command. So the
runner, its safety stops and a user's rehearsal meet the same messages and the same timing a
hardware rig would give them.

As on a bench, the rod is held at the initial state until a run begins: the plant stands
still at ``s0`` (answering requests with it) until the first command, and a stop command
ends the run and sets the rod up at ``s0`` again for the next one. The rig's clock (the
measurements' time) runs from the moment the rig starts serving.
"""
from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np

from analysis.rig import protocol
from plant.actuator import applied_force

__all__ = ["SimulatedRig"]

#: Longest wait for a record before the plant is stepped anyway (s).
_IDLE = 5e-3


class SimulatedRig:
    """A plant served in real time over UDP.

    Parameters
    ----------
    plant : CartPole
        The simulated rig (an identified plant file, ``PlantParams.from_toml``). A plant
        whose ``actuator`` is ``"voltage"`` or ``"command"`` takes its commands in those
        units (:func:`plant.actuator.applied_force` of the command and the cart's velocity
        at each plant step), as the hardware would; drive it through
        :class:`analysis.rig.links.ActuatorLink`.
    sensor : plant.Sensor
        What the rig measures (default :data:`plant.ENCODERS`), without a delay: the rig's
        latency is the real one.
    s0 : array_like (4,)
        The state when the rig starts (default: the rod 0.05 rad from upright, at rest).
    address : tuple of (str, int)
        ``(host, port)`` to listen on: the host (default ``127.0.0.1``) and the UDP port in
        0..65535, 0 for one the system picks (default 0; :attr:`address` tells).
    dt : float
        The plant step (s, default 1 ms).
    integrator : str
        The plant's update scheme (default ``"rk4"``).
    seed : int
        Seed of the sensor's noise.
    clock : callable
        ``clock() -> float`` seconds on a monotonic clock (default ``time.perf_counter``).
    record : bool
        Keep the true state after each plant step and the applied force (:meth:`history`).
    realtime : bool
        Serve at a real-time priority where the OS grants it
        (:class:`analysis.rig.runner.RealTimePriority`).
    """

    def __init__(self, plant, sensor=None, *, s0=(0.0, 0.0, 0.05, 0.0),
                 address=("127.0.0.1", 0), dt=1e-3, integrator="rk4", seed=0,
                 clock=time.perf_counter, record=False, realtime=False):
        from plant import ENCODERS, Simulator
        from plant.sensors import Sensor

        self.sensor = ENCODERS if sensor is None else sensor
        if not isinstance(self.sensor, Sensor):
            raise TypeError(f"sensor must be a plant.Sensor, got {type(sensor).__name__}")
        if self.sensor.delay:
            raise ValueError(f"sensor: delay must be 0 on the simulated rig (got "
                             f"{self.sensor.delay:g} s): its latency is the real one")
        if not isinstance(address, tuple) or len(address) != 2 \
                or not isinstance(address[0], str):
            raise TypeError(f"address must be a (host, port) tuple, got {address!r}")
        host, port = address
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port < 65536:
            raise ValueError(f"address: port must be an integer in 0..65535, got {port!r}")
        warm = Simulator(plant, dt, integrator)      # compile the step before serving
        warm.reset(s0)
        warm.step(0.0)
        self._sim = Simulator(plant, dt, integrator)
        self._s0 = self._sim.reset(s0)
        self._rng = np.random.default_rng(seed)
        self._clock = clock
        self._record = record
        self._realtime = realtime
        self._history = []
        self._u = 0.0
        self._params = plant.params
        self._actuator = plant.params.actuator != "force"
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._stop = threading.Event()
        self._thread = None
        self._t0 = None                    # the clock when serving began
        self._run_start = None             # the rig's time when the run began (None: held)
        self.requests = self.commands = self.malformed = self.runs = 0

    @property
    def address(self) -> tuple:
        """``(host, port)`` the rig listens on."""
        return self._sock.getsockname()

    @property
    def url(self) -> str:
        """The rig's link URL, ``udp://HOST:PORT``."""
        host, port = self.address
        return f"udp://{host}:{port}"

    @property
    def state(self) -> np.ndarray:
        """The plant's true state now (a copy)."""
        return self._sim.state

    def history(self) -> np.ndarray:
        """With ``record``: the last run, one row ``(t, x, x_dot, theta, theta_dot, u)`` per
        plant step on the rig's clock, the state after the step and the force applied during
        it (the first row: the initial state at the run's start, u = 0)."""
        return np.array(self._history, dtype=float).reshape(-1, 6)

    def _now(self) -> float:
        """The rig's time (s since serving began)."""
        return self._clock() - self._t0

    def _time(self) -> float:
        """The rig's time of the current state."""
        return self._now() if self._run_start is None else self._run_start + self._sim.t

    def _advance(self) -> None:
        """Step the plant with the command in force up to the present (held: nothing)."""
        if self._run_start is None:
            return
        target = math.floor((self._now() - self._run_start) / self._sim.dt + 1e-9)
        while self._sim.steps < target and self._sim.completed:
            u = self._u
            if self._actuator:             # the command is a voltage or a normalised one
                u = applied_force(self._params, u, self._sim.state[1])
            s = self._sim.step(u)
            if self._record:
                self._history.append((self._time(), *s, self._sim.applied_force))

    def _handle(self, data: bytes, sender) -> None:
        try:
            rec = protocol.decode(data)
        except protocol.MalformedRecord:
            self.malformed += 1
            return
        self._advance()
        if rec.kind == protocol.REQUEST:
            self.requests += 1
            t = self._time()
            y = self.sensor.measure(t, self._sim.state, self._rng)   # NaN where unmeasured
            self._sock.sendto(protocol.encode_measurement(rec.seq, t, y), sender)
        elif rec.kind == protocol.COMMAND:
            self.commands += 1
            if rec.stop:                   # the run is over: zero force, the rod set up again
                self._u = 0.0
                self._run_start = None
                self._sim.reset(self._s0)
                return
            if self._run_start is None:    # the first command starts the run
                self._run_start = self._now()
                self.runs += 1
                if self._record:
                    self._history = [(self._run_start, *self._s0, 0.0)]
            self._u = rec.u if math.isfinite(rec.u) else 0.0
        else:
            self.malformed += 1

    def serve(self, duration: float | None = None) -> None:
        """Serve in this thread until :meth:`stop` (or for ``duration`` seconds).

        Parameters
        ----------
        duration : float or None
            Seconds to serve (default: until stopped).
        """
        from analysis.rig.runner import RealTimePriority

        with RealTimePriority(self._realtime):
            self._serve(duration)

    def _serve(self, duration):
        self._t0 = self._clock()
        end = math.inf if duration is None else self._t0 + float(duration)
        self._sock.settimeout(_IDLE)
        while not self._stop.is_set() and self._clock() < end:
            try:
                data, sender = self._sock.recvfrom(256)
            except (socket.timeout, BlockingIOError):
                self._advance()
                continue
            except OSError:                # closed under us
                break
            self._handle(data, sender)

    def start(self) -> "SimulatedRig":
        """Serve in a background thread; return the rig."""
        self._thread = threading.Thread(target=self.serve, name="simulated-rig", daemon=True)
        self._thread.start()
        while self._t0 is None and self._thread.is_alive():
            time.sleep(1e-4)
        if self._t0 is None:
            raise RuntimeError("the simulated rig's serving thread ended before it began")
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._sock.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
