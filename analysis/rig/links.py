"""Links to a rig: the :class:`RigLink` interface, its UDP and serial transports, and
:func:`open_link` (a link from a URL such as ``udp://127.0.0.1:9000``).

A link speaks the records of :mod:`analysis.rig.protocol`. ``read()`` asks the rig for a
measurement (a request record) and waits for the answer to *that* request; a record that is
malformed (size, magic, kind or CRC), stale (the answer to an earlier request, arriving late)
or out of order (a rig time not after the last one accepted) is counted in :attr:`counts`
and dropped, never raised. ``read`` returns ``None`` when no valid answer came within its
timeout: the runner's watchdog decides what that means.
"""
from __future__ import annotations

import math
import socket
import time
from typing import Protocol, runtime_checkable
from urllib.parse import parse_qs, urlsplit

from analysis.rig import protocol
from plant.actuator import actuator_command
from plant.params import PlantParams

__all__ = ["RigLink", "UdpLink", "SerialLink", "ActuatorLink", "open_link", "DROP_REASONS"]

#: Why a received record was dropped, the keys of a link's ``counts``.
DROP_REASONS = ("malformed", "stale", "out_of_order")


@runtime_checkable
class RigLink(Protocol):
    """What the runner needs of a rig.

    ``read(timeout)`` returns ``(t, y)``: the rig's time of the measurement (s) and the
    measurement in the state's layout ``[x, x_dot, theta, theta_dot]``, NaN where not
    measured; or ``None`` when no valid measurement arrived within ``timeout`` seconds.
    ``write(command)`` sends the force (N) to apply until the next command; ``close()``
    ends the session (the transports send the stop command, zero force held, first) and
    releases the transport.
    ``counts`` maps each of :data:`DROP_REASONS` to the records dropped so far.
    """

    counts: dict

    def read(self, timeout: float):
        """A measurement ``(t, y)``, or ``None`` when none came in time.

        Parameters
        ----------
        timeout : float
            Seconds to wait for it.
        """

    def write(self, command: float) -> None:
        """Send the force command.

        Parameters
        ----------
        command : float
            The force (N) to apply until the next command.
        """

    def close(self) -> None:
        """End the session (zero force held) and release the transport."""


def _check_timeout(timeout) -> float:
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) \
            or not math.isfinite(timeout) or timeout <= 0:
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    return float(timeout)


class _RequestReply:
    """The request/answer logic both transports share; a transport provides ``_send(bytes)``
    and ``_receive(wait) -> list of Record`` (records received within ``wait`` seconds, maybe
    none, malformed ones counted by the transport)."""

    def __init__(self, timeout: float):
        self.timeout = _check_timeout(timeout)
        self.counts = {r: 0 for r in DROP_REASONS}
        self._seq = 0
        self._last_t = -math.inf

    def read(self, timeout: float | None = None):
        """Ask the rig for a measurement and wait for its answer.

        Parameters
        ----------
        timeout : float or None
            Seconds to wait (default: the link's :attr:`timeout`).

        Returns
        -------
        tuple of (float, ndarray (4,)) or None
            The rig's time and the measurement, or ``None`` when no valid answer came.
        """
        wait = self.timeout if timeout is None else _check_timeout(timeout)
        self._seq = (self._seq + 1) % 2 ** 32
        seq = self._seq
        deadline = time.perf_counter() + wait
        self._send(protocol.encode_request(seq))
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            for rec in self._receive(left):
                if rec.kind != protocol.MEASUREMENT:
                    self.counts["malformed"] += 1
                elif rec.seq != seq:
                    self.counts["stale"] += 1
                elif not rec.t > self._last_t:
                    self.counts["out_of_order"] += 1
                else:
                    self._last_t = rec.t
                    return rec.t, rec.y

    def write(self, command: float) -> None:
        """Send the force command (N) for the last sample.

        Parameters
        ----------
        command : float
            Finite.
        """
        u = float(command)
        if not math.isfinite(u):
            raise ValueError(f"command must be a finite force, got {command!r}")
        self._send(protocol.encode_command(self._seq, u))

    def _stop(self) -> None:
        """Send the stop command (zero force, held by the rig), ignoring a dead transport."""
        try:
            self._send(protocol.encode_command(self._seq, 0.0, stop=True))
        except OSError:
            pass


class UdpLink(_RequestReply):
    """A rig over UDP: one record per datagram.

    Parameters
    ----------
    host : str
        The rig's address.
    port : int
        Its UDP port, 1 to 65535.
    timeout : float
        Default seconds :meth:`read` waits for an answer (default 5 ms).
    """

    def __init__(self, host: str, port: int, *, timeout: float = 5e-3):
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(f"port must be an integer in 1..65535, got {port!r}")
        super().__init__(timeout)
        self.address = (str(host), port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect(self.address)

    def _send(self, data: bytes) -> None:
        try:
            self._sock.send(data)
        except ConnectionRefusedError:     # an earlier datagram found no rig: keep trying
            pass

    def _receive(self, wait: float) -> list:
        self._sock.settimeout(wait)
        try:
            data = self._sock.recv(256)
        except (socket.timeout, BlockingIOError):
            return []
        except ConnectionRefusedError:     # nothing listens on the port (yet)
            time.sleep(wait)
            return []
        try:
            return [protocol.decode(data)]
        except protocol.MalformedRecord:
            self.counts["malformed"] += 1
            return []

    def close(self) -> None:
        """Send the stop command, then close the socket."""
        self._stop()
        self._sock.close()

    def __repr__(self):
        return f"UdpLink({self.address[0]!r}, {self.address[1]})"


class SerialLink(_RequestReply):
    """A rig over a serial line (pyserial, the optional extra ``rig``): records back to back
    in the byte stream, framed by the magic bytes and the CRC (a corrupted or partial record
    is skipped and the stream resynchronises on the next valid one).

    Parameters
    ----------
    port : str
        The device (``/dev/ttyUSB0``, ``COM3``) or a pyserial URL.
    baudrate : int
        Bits per second (default 115200: a sample's three records take 5.6 ms of it).
    timeout : float
        Default seconds :meth:`read` waits for an answer (default 8 ms).
    """

    def __init__(self, port: str, *, baudrate: int = 115200, timeout: float = 8e-3):
        if isinstance(baudrate, bool) or not isinstance(baudrate, int) or baudrate <= 0:
            raise ValueError(f"baudrate must be a positive integer, got {baudrate!r}")
        try:
            import serial
        except ImportError:
            raise ImportError("SerialLink needs pyserial: pip install 'cartpole-control[rig]'"
                              ) from None
        super().__init__(timeout)
        self._port = serial.serial_for_url(port, baudrate=baudrate, timeout=0)
        self._decoder = protocol.StreamDecoder()
        self._pending = []

    def _send(self, data: bytes) -> None:
        self._port.write(data)

    def _receive(self, wait: float) -> list:
        if self._pending:
            out, self._pending = self._pending, []
            return out
        end = time.perf_counter() + wait
        while True:
            n = max(1, self._port.in_waiting)
            self._port.timeout = max(0.0, end - time.perf_counter())
            data = self._port.read(n)
            seen = self._decoder.malformed
            recs = self._decoder.feed(data) if data else []
            self.counts["malformed"] += self._decoder.malformed - seen
            if recs or time.perf_counter() >= end:
                return recs

    def close(self) -> None:
        """Send the stop command, then close the port."""
        self._stop()
        self._port.close()

    def __repr__(self):
        return f"SerialLink({self._port.port!r})"


def open_link(url: str, *, timeout: float | None = None) -> RigLink:
    """A link from a URL: ``udp://HOST:PORT`` or ``serial://DEVICE?baud=115200`` (the device
    a path such as ``serial:///dev/ttyUSB0`` or a name such as ``serial://COM3``).

    Parameters
    ----------
    url : str
    timeout : float or None
        :meth:`read`'s default wait (default: the transport's).

    Raises
    ------
    ValueError
        For another scheme, a missing host or port, or a bad baud rate, naming the URL.
    """
    if not isinstance(url, str):
        raise TypeError(f"link must be a URL string, got {type(url).__name__}")
    parts = urlsplit(url)
    kw = {} if timeout is None else {"timeout": timeout}
    if parts.scheme == "udp":
        try:
            port = parts.port
        except ValueError:
            port = None
        if not parts.hostname or port is None:
            raise ValueError(f"link {url!r}: a UDP link is udp://HOST:PORT")
        return UdpLink(parts.hostname, port, **kw)
    if parts.scheme == "serial":
        device = parts.netloc + parts.path
        if not device:
            raise ValueError(f"link {url!r}: a serial link is serial://DEVICE[?baud=N]")
        query = parse_qs(parts.query)
        try:
            baud = int(query.get("baud", ["115200"])[0])
        except ValueError:
            raise ValueError(f"link {url!r}: baud must be an integer") from None
        return SerialLink(device, baudrate=baud, **kw)
    raise ValueError(f"link {url!r}: the scheme must be udp:// or serial://")


class ActuatorLink:
    """A rig whose actuator takes a voltage or a normalised command, behind the force the
    controllers compute: :meth:`write` sends :func:`plant.actuator.actuator_command` of the
    force, with the back-EMF term's cart velocity taken as the backward difference of the
    last two positions read (the rig measures no velocity). Zero force, the safe stop, is
    sent as a zero command (no current), not as the command that would hold zero force
    against the back-EMF.

    Parameters
    ----------
    link : RigLink
        The rig's link (its ``read``, ``close`` and ``counts`` are passed through).
    params : plant.PlantParams
        The rig's plant file: its ``actuator``, ``k_v`` and ``k_e`` (an identified plant
        records them; ``"force"`` sends the force unchanged).

    See Also
    --------
    plant.actuator.actuator_command : the force-to-command conversion.
    analysis.rig.runner.run_on_rig : what drives a link.
    """

    def __init__(self, link, params):
        if not isinstance(link, RigLink):
            raise TypeError(f"link must be a RigLink (read, write, close, counts), got "
                            f"{type(link).__name__}")
        if not isinstance(params, PlantParams):
            raise TypeError(f"params must be a PlantParams, got {type(params).__name__}")
        self.link, self.params = link, params
        self._last = None                  # (t, x) of the last measurement read
        self.x_dot = 0.0                   # the velocity estimate the next command uses
        self.last_command = 0.0            # in the actuator's units

    @property
    def counts(self) -> dict:
        """The wrapped link's counts of dropped records."""
        return self.link.counts

    def read(self, timeout: float):
        """The wrapped link's measurement; its position updates the velocity estimate.

        Parameters
        ----------
        timeout : float
            Seconds to wait for it.
        """
        got = self.link.read(timeout)
        if got is not None:
            t, y = float(got[0]), float(got[1][0])
            if self._last is not None and t > self._last[0] and math.isfinite(y):
                self.x_dot = (y - self._last[1]) / (t - self._last[0])
            if math.isfinite(y):
                self._last = (t, y)
        return got

    def write(self, command: float) -> None:
        """Send the command that applies the force ``command`` (N).

        Parameters
        ----------
        command : float
            The force (N); 0 sends a zero command.
        """
        force = float(command)
        out = 0.0 if force == 0.0 else float(actuator_command(self.params, force, self.x_dot))
        self.last_command = out
        self.link.write(out)

    def close(self) -> None:
        """Close the wrapped link."""
        self.link.close()

    def __repr__(self):
        return f"ActuatorLink({self.link!r}, actuator={self.params.actuator!r})"

