"""Framing of the torso lift controller's serial protocol. Pure: no I/O, no clocks.

The byte layout, commands, replies, status bits, result codes and timing are specified in
``docs/torso_protocol.md``; this module is its executable form, shared by the driver
(:mod:`hardware.serial_torso`) and the controller emulator (``sim/emulators/torso_controller.py``).

Frame (all frames, both directions)::

    SOF(0xA5) | LEN | SEQ | CMD | PAYLOAD[LEN] | CRC_HI | CRC_LO

``LEN`` is the payload length (0..:data:`MAX_PAYLOAD`), ``SEQ`` the host's sequence number (echoed in
the reply), ``CMD`` the command (a reply carries ``CMD | 0x80``). The CRC is CRC-16/CCITT-FALSE over
``LEN..PAYLOAD``, sent big-endian. Payload integers are little-endian; positions are micrometres.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

SOF = 0xA5
MAX_PAYLOAD = 32
HEADER_LEN = 4  # SOF, LEN, SEQ, CMD
CRC_LEN = 2
REPLY_BIT = 0x80
UM_PER_M = 1_000_000
# The controller stops any motion when no valid frame has arrived for this long (it owns no host).
HOST_WATCHDOG_S = 1.0

_INT32 = (-(2**31), 2**31 - 1)


class FrameError(ValueError):
    """A frame or payload cannot be encoded or decoded; the message says which field is wrong."""


def _crc16_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc16_table()


def crc16_ccitt_false(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0 (check "123456789" = 0x29B1).

    ``crc`` continues a running CRC, so ``crc16(b, crc16(a)) == crc16(a + b)``.
    """
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


class Command(enum.IntEnum):
    """Host-to-controller commands. The reply to each carries ``cmd | REPLY_BIT`` and a status payload."""

    HOME = 0x01  # no payload: drive down to the lower limit switch, then zero the position there
    MOVE_TO = 0x02  # int32 target position, micrometres
    STOP = 0x03  # no payload: decelerate to rest at the acceleration limit, drop the target
    STATUS = 0x04  # no payload

    @property
    def reply(self) -> int:
        return self | REPLY_BIT


class Result(enum.IntEnum):
    """The first byte of every reply: whether the controller accepted the command."""

    OK = 0
    UNKNOWN_COMMAND = 1
    BAD_LENGTH = 2
    OUT_OF_RANGE = 3
    NOT_HOMED = 4

    @property
    def description(self) -> str:
        return _RESULT_TEXT[self]


_RESULT_TEXT = {
    Result.OK: "accepted",
    Result.UNKNOWN_COMMAND: "unknown command",
    Result.BAD_LENGTH: "wrong payload length for this command",
    Result.OUT_OF_RANGE: "target outside the controller's travel limits",
    Result.NOT_HOMED: "not homed; HOME first",
}


class StatusFlag(enum.IntFlag):
    """Status bits of the reply's flags byte."""

    HOMED = 0x01  # position is referenced to the lower limit switch
    MOVING = 0x02  # a MOVE_TO (or a STOP's deceleration) is in progress
    AT_TARGET = 0x04  # the last MOVE_TO finished at its target
    HOMING = 0x08  # a HOME is in progress
    LOWER_LIMIT = 0x10  # lower limit switch active
    UPPER_LIMIT = 0x20  # upper limit switch active
    WATCHDOG_STOP = 0x40  # motion was stopped because the host went silent (cleared by HOME / MOVE_TO)


@dataclass(frozen=True)
class Frame:
    """One decoded frame: ``seq`` 0..255, ``cmd`` 0..255, ``payload`` of at most MAX_PAYLOAD bytes."""

    seq: int
    cmd: int
    payload: bytes = b""

    def encode(self) -> bytes:
        return encode_frame(self.seq, self.cmd, self.payload)


def encode_frame(seq: int, cmd: int, payload: bytes = b"") -> bytes:
    """The wire bytes of one frame (``HEADER_LEN + len(payload) + CRC_LEN`` bytes)."""
    if not 0 <= seq <= 0xFF:
        raise FrameError(f"seq must be 0..255, got {seq}")
    if not 0 <= cmd <= 0xFF:
        raise FrameError(f"cmd must be 0..255, got {cmd}")
    if len(payload) > MAX_PAYLOAD:
        raise FrameError(f"payload is {len(payload)} bytes; at most {MAX_PAYLOAD} fit in a frame")
    body = bytes((len(payload), seq, cmd)) + bytes(payload)
    return bytes((SOF,)) + body + crc16_ccitt_false(body).to_bytes(2, "big")


def metres_to_um(value_m: float, what: str = "position") -> int:
    """``value_m`` metres as int32 micrometres (rounded); FrameError if not finite or beyond int32."""
    if not math.isfinite(value_m):
        raise FrameError(f"{what} must be finite, got {value_m}")
    um = round(value_m * UM_PER_M)
    if not _INT32[0] <= um <= _INT32[1]:
        raise FrameError(f"{what} {value_m} m does not fit an int32 of micrometres")
    return um


_I32 = struct.Struct("<i")


def move_to_payload(target_m: float) -> bytes:
    """MOVE_TO payload: the target in int32 little-endian micrometres."""
    return _I32.pack(metres_to_um(target_m, "target"))


def decode_move_to(payload: bytes) -> float:
    """Target in metres from a MOVE_TO payload (exactly 4 bytes)."""
    if len(payload) != _I32.size:
        raise FrameError(f"MOVE_TO payload must be {_I32.size} bytes, got {len(payload)}")
    return _I32.unpack(payload)[0] / UM_PER_M


@dataclass(frozen=True)
class TorsoStatus:
    """The payload of every reply: result, status flags, and the lift's state in SI units.

    position_m: measured carriage height (m; relative to power-on until HOMED).
    velocity_mps: measured velocity (m/s, positive up). target_m: the active target (m), or the
    position when there is none. All three travel as int32 micrometres (per second).
    """

    result: Result
    flags: StatusFlag
    position_m: float
    velocity_mps: float
    target_m: float

    _STRUCT = struct.Struct("<BBiii")
    SIZE = _STRUCT.size

    def pack(self) -> bytes:
        return self._STRUCT.pack(
            int(self.result),
            int(self.flags),
            metres_to_um(self.position_m),
            metres_to_um(self.velocity_mps, "velocity"),
            metres_to_um(self.target_m, "target"),
        )

    @classmethod
    def unpack(cls, payload: bytes) -> TorsoStatus:
        if len(payload) != cls.SIZE:
            raise FrameError(f"status payload must be {cls.SIZE} bytes, got {len(payload)}")
        result, flags, pos, vel, target = cls._STRUCT.unpack(payload)
        try:
            res = Result(result)
        except ValueError:
            raise FrameError(f"unknown result code {result}") from None
        return cls(res, StatusFlag(flags), pos / UM_PER_M, vel / UM_PER_M, target / UM_PER_M)


class FrameParser:
    """Streaming decoder: feed arbitrary chunks, get whole valid frames; resynchronises after garbage.

    On a bad length or CRC it drops only the start byte and rescans the bytes after it, so a valid
    frame that follows (or hides inside) a truncated or corrupt one is still found. A garbage start
    byte with a plausible length holds the bytes after it until the claimed length has arrived; when
    the line then goes idle, :meth:`flush` releases them. Counters say what was rejected. The pending
    buffer never exceeds one maximal frame.
    """

    def __init__(self, max_payload: int = MAX_PAYLOAD) -> None:
        if not 0 <= max_payload <= 0xFF:
            raise ValueError(f"max_payload must be 0..255, got {max_payload}")
        self.max_payload = max_payload
        self._buf = bytearray()
        self.frames = 0
        self.crc_errors = 0
        self.oversize = 0
        self.discarded_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Drop a partial frame (the counters are kept)."""
        self.discarded_bytes += len(self._buf)
        self._buf.clear()

    def flush(self) -> list[Frame]:
        """The line went idle, so the frame candidate at the head will never complete: drop its start
        byte and rescan the bytes after it (repeatedly). Returns the frames found; nothing stays pending.
        """
        out: list[Frame] = []
        while self._buf:
            self.discarded_bytes += 1
            del self._buf[0]
            out += self.feed(b"")
        return out

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        """Append ``data`` and return the frames it completed, in order."""
        buf = self._buf
        buf.extend(data)
        out: list[Frame] = []
        while buf:
            start = buf.find(SOF)
            if start < 0:
                self.discarded_bytes += len(buf)
                buf.clear()
                break
            if start:
                self.discarded_bytes += start
                del buf[:start]
            if len(buf) < 2:
                break
            length = buf[1]
            if length > self.max_payload:
                self.oversize += 1
                self.discarded_bytes += 1
                del buf[0]
                continue
            total = HEADER_LEN + length + CRC_LEN
            if len(buf) < total:
                break
            end = HEADER_LEN + length
            if crc16_ccitt_false(buf[1:end]) != int.from_bytes(buf[end:total], "big"):
                self.crc_errors += 1
                self.discarded_bytes += 1
                del buf[0]
                continue
            out.append(Frame(seq=buf[2], cmd=buf[3], payload=bytes(buf[HEADER_LEN:end])))
            self.frames += 1
            del buf[:total]
        return out
