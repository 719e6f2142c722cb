"""The rig's message format: fixed little-endian binary records with a CRC-32.

Three records travel between the controller's computer (the runner) and the rig. Every record
starts with the two bytes ``b"CP"`` and a kind byte, and ends with the CRC-32
(:func:`zlib.crc32`, the polynomial of Ethernet and zip) of every byte before it:

==============  =====  ==============================================================
record          bytes  fields (little-endian, in order)
==============  =====  ==============================================================
request         12     ``"CP"``, kind ``b"R"``, flags (0), ``seq`` (uint32), CRC (uint32)
measurement     36     ``"CP"``, kind ``b"M"``, ``mask`` (uint8), ``seq`` (uint32),
                       ``t`` (float64, s, the rig's clock), ``x, x_dot, theta, theta_dot``
                       (4 x float32, SI units, NaN where not measured), CRC (uint32)
command         16     ``"CP"``, kind ``b"C"``, flags (bit 0: stop), ``seq`` (uint32),
                       ``u`` (float32, N, the force to apply), CRC (uint32)
==============  =====  ==============================================================

The runner sends a *request* at each sample; the rig answers with a *measurement* taken at
once, echoing the request's ``seq``; the runner then sends the *command* (echoing the same
``seq``), which the rig applies until the next one. ``mask`` has bit ``i`` set when state entry
``i`` (``x, x_dot, theta, theta_dot``) is measured. A command with the stop flag asks the rig to
hold zero force: the runner's last message. Cart positions and angles travel as float32: 6e-8
relative, far below any encoder's count (the IP02's cart encoder resolves 2.3e-5 m); the time
is a float64, so microseconds stay resolved over days.

Why binary and not a line of JSON: a record has one size, so a serial byte stream is framed
by the magic bytes and the CRC alone (a line of JSON has no checksum, and a corrupted byte
can still parse as a valid number); a microcontroller writes it with one ``memcpy`` and no
float formatting; and at 115200 baud a request, a measurement and a command (64 bytes, 5.6
ms) fit in a 10 ms sample, where the same numbers as JSON text (every number in decimal, 10
to 20 characters where a record holds 4 or 8 bytes) do not.
"""
from __future__ import annotations

import math
import struct
import zlib

import numpy as np

__all__ = ["MAGIC", "REQUEST", "MEASUREMENT", "COMMAND", "STOP", "RECORD_SIZES",
           "encode_request", "encode_measurement", "encode_command", "decode", "Record",
           "StreamDecoder", "MalformedRecord"]

#: The first two bytes of every record.
MAGIC = b"CP"
#: Kind bytes.
REQUEST, MEASUREMENT, COMMAND = b"R", b"M", b"C"
#: Command flag: hold zero force (the runner's last command).
STOP = 1

_REQUEST = struct.Struct("<2scBI")
_MEASUREMENT = struct.Struct("<2scBId4f")
_COMMAND = struct.Struct("<2scBIf")
_CRC = struct.Struct("<I")
_BODY = {REQUEST: _REQUEST, MEASUREMENT: _MEASUREMENT, COMMAND: _COMMAND}
#: Size in bytes of each kind of record, its CRC included.
RECORD_SIZES = {k: s.size + _CRC.size for k, s in _BODY.items()}
_SEQ_MAX = 2 ** 32 - 1


class MalformedRecord(ValueError):
    """Bytes that are not a valid record (wrong size, magic, kind or CRC)."""


def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def _seq(seq) -> int:
    seq = int(seq)
    if not 0 <= seq <= _SEQ_MAX:
        raise ValueError(f"seq must be in [0, {_SEQ_MAX}], got {seq}")
    return seq


def encode_request(seq: int) -> bytes:
    """A request record asking the rig for a measurement now.

    Parameters
    ----------
    seq : int
        The sample's number, 0 to 2**32 - 1; the measurement echoes it.
    """
    return _seal(_REQUEST.pack(MAGIC, REQUEST, 0, _seq(seq)))


def encode_measurement(seq: int, t: float, y) -> bytes:
    """A measurement record.

    Parameters
    ----------
    seq : int
        The request's ``seq`` it answers.
    t : float
        The rig's time of the measurement (s).
    y : array_like (4,)
        ``x, x_dot, theta, theta_dot``, NaN where not measured (the mask is set where finite).
    """
    y = np.asarray(y, dtype=float).reshape(4)
    mask = sum(1 << i for i in range(4) if math.isfinite(y[i]))
    return _seal(_MEASUREMENT.pack(MAGIC, MEASUREMENT, mask, _seq(seq), float(t), *y))


def encode_command(seq: int, u: float, *, stop: bool = False) -> bytes:
    """A command record.

    Parameters
    ----------
    seq : int
        The sample it answers.
    u : float
        The force (N) to apply until the next command.
    stop : bool
        Set the stop flag (the rig holds zero force; ``u`` should be 0).
    """
    return _seal(_COMMAND.pack(MAGIC, COMMAND, STOP if stop else 0, _seq(seq), float(u)))


class Record:
    """A decoded record: ``kind`` (:data:`REQUEST`, :data:`MEASUREMENT` or :data:`COMMAND`),
    ``seq``, and for a measurement ``t`` and ``y`` (ndarray (4,), NaN where the mask says not
    measured), for a command ``u`` and ``stop``."""

    __slots__ = ("kind", "seq", "t", "y", "u", "stop")

    def __init__(self, kind, seq, t=math.nan, y=None, u=math.nan, stop=False):
        self.kind, self.seq, self.t, self.y, self.u, self.stop = kind, seq, t, y, u, stop

    def __repr__(self):
        return (f"Record(kind={self.kind!r}, seq={self.seq}, t={self.t}, y={self.y}, "
                f"u={self.u}, stop={self.stop})")


def decode(data: bytes) -> Record:
    """The record in ``data`` (exactly one record's bytes).

    Parameters
    ----------
    data : bytes

    Raises
    ------
    MalformedRecord
        For a wrong size, magic, kind or CRC, or a measurement time that is not finite.
    """
    if len(data) < 3 or data[:2] != MAGIC:
        raise MalformedRecord("no record: the magic bytes are missing")
    kind = data[2:3]
    body = _BODY.get(kind)
    if body is None:
        raise MalformedRecord(f"unknown record kind {kind!r}")
    if len(data) != body.size + _CRC.size:
        raise MalformedRecord(f"a {kind!r} record has {body.size + _CRC.size} bytes, got "
                              f"{len(data)}")
    if _CRC.unpack_from(data, body.size)[0] != zlib.crc32(data[:body.size]):
        raise MalformedRecord("CRC mismatch")
    fields = body.unpack_from(data)
    if kind == MEASUREMENT:
        _, _, mask, seq, t, *y = fields
        if not math.isfinite(t):
            raise MalformedRecord("measurement time is not finite")
        y = np.array([v if mask >> i & 1 else math.nan for i, v in enumerate(y)])
        return Record(kind, seq, t=t, y=y)
    if kind == COMMAND:
        _, _, flags, seq, u = fields
        return Record(kind, seq, u=u, stop=bool(flags & STOP))
    return Record(kind, fields[3])


class StreamDecoder:
    """Records from a byte stream (a serial line): bytes are fed in as they come, whole
    records come out; bytes that do not start a valid record are skipped one at a time
    until the magic and a matching CRC frame a record again, and each skipped run counts as
    one malformed record (:attr:`malformed`)."""

    def __init__(self):
        self._buf = bytearray()
        self._skipping = False
        self.malformed = 0

    def feed(self, data: bytes) -> list:
        """Add ``data``; return the records completed, in order.

        Parameters
        ----------
        data : bytes
        """
        self._buf += data
        out = []
        buf = self._buf
        while len(buf) >= 3:
            size = RECORD_SIZES.get(bytes(buf[2:3])) if buf[:2] == MAGIC else None
            if size is not None and len(buf) < size:
                break                              # a record still arriving
            try:
                if size is None:
                    raise MalformedRecord("no magic")
                rec = decode(bytes(buf[:size]))
            except MalformedRecord:
                if not self._skipping:
                    self.malformed += 1
                    self._skipping = True
                del buf[0]
                continue
            self._skipping = False
            del buf[:size]
            out.append(rec)
        return out
