"""Emulator of a CiA 402 wheel drive (profile velocity mode) and its wheel, on a python-can bus.

This is the device's firmware, written from the standards (CiA 301, CiA 402) independently of the
master side in ``hardware/``, so protocol tests compare two readings of them:

- NMT slave (start, stop, pre-operational, reset node, reset communication; boot-up message),
  heartbeat producer (0x1017), EMCY producer (0x080 + node id).
- SDO server: expedited download, expedited and segmented upload, aborts with CiA 301 codes, checks of
  access, length, value and PDO-mapping rules.
- Two RPDOs and two TPDOs with dynamic mapping (0x1400/0x1600, 0x1800/0x1A00), event-driven TPDOs
  (sent when the statusword changes, after the inhibit time, and on the event timer), RPDO deadline
  monitoring (0x1400:5: no RPDO for that long -> fault 0x8250, the drive's own command watchdog).
- The CiA 402 state machine, quick stop (0x605A option codes 0, 1, 2, 5, 6), fault reaction
  (0x605E: 0 power off, 1 profile deceleration, 2 quick-stop ramp; default 1) and fault reset,
  profile acceleration, deceleration and quick-stop ramps, the max profile velocity.
- Wheel dynamics: velocity follows the ramp, position integrates; encoder counts at the wheel.

Units on the bus: counts and counts/s of the motor shaft at the wheel. ``mount_sign`` says how the
motor is mounted: +1 when positive counts roll the robot forward (left side of the simulated Fetch),
-1 when mirrored (right side). :attr:`wheel_velocity` and :attr:`wheel_position` are the physical
wheel motion, positive = robot forward, for the simulator.

Faults (:meth:`inject_fault`): ``drive_fault`` (over-current: fault reaction, then FAULT; the cause
clears with :meth:`clear_faults` but the fault stays latched until the master's fault reset),
``heartbeat_lost`` (the heartbeat producer stops), ``bus_error`` (a burst of CAN error frames, then
the drive's controller is bus-off: it neither sends nor receives until cleared, so its RPDO deadline
trips), ``corrupt_frames`` (every TPDO goes out with a wrong length and random bytes).
"""

from __future__ import annotations

import enum
import logging
import math
import random
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import can

from hardware.config import RobotConfig

log = logging.getLogger(__name__)

FAULTS = {
    "drive_fault": "the power stage trips on over-current (EMCY 0x2310)",
    "heartbeat_lost": "the heartbeat producer stops",
    "bus_error": "a burst of CAN error frames, then the drive is bus-off (silent, deaf)",
    "corrupt_frames": "every TPDO is sent with a wrong length and random bytes",
}

# Data types: name -> (struct format, bits)
_TYPES = {
    "u8": ("<B", 8),
    "u16": ("<H", 16),
    "u32": ("<I", 32),
    "i8": ("<b", 8),
    "i16": ("<h", 16),
    "i32": ("<i", 32),
}

# NMT states (heartbeat byte) and commands
NMT_INITIALISING, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0x00, 0x04, 0x05, 0x7F
_NMT_NAMES = {0x00: "INITIALISING", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
_NMT_COMMANDS = {
    0x01: "start",
    0x02: "stop",
    0x80: "enter pre-operational",
    0x81: "reset node",
    0x82: "reset communication",
}

# SDO abort codes (CiA 301)
ABORT_TOGGLE = 0x05030000
ABORT_COMMAND = 0x05040001
ABORT_UNSUPPORTED = 0x06010000
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_CANNOT_MAP = 0x06040041
ABORT_PDO_TOO_LONG = 0x06040042
ABORT_LENGTH = 0x06070010
ABORT_NO_SUBINDEX = 0x06090011
ABORT_INVALID_VALUE = 0x06090030
ABORT_VALUE_TOO_LOW = 0x06090032
ABORT_DEVICE_STATE = 0x08000022

# EMCY error codes
EMCY_RESET = 0x0000
EMCY_OVERCURRENT = 0x2310
EMCY_NMT_LEFT_OPERATIONAL = 0x8100
EMCY_BUS_OFF_RECOVERED = 0x8140
EMCY_PDO_LENGTH = 0x8210
EMCY_RPDO_TIMEOUT = 0x8250

PDO_INVALID = 1 << 31
_ZERO_SPEED = 1.0  # counts/s: below this the wheel is at standstill (statusword bit 12)
_ERROR_FRAMES_PER_BUS_ERROR = 16
_CAN_ERR_PROT = 0x008  # SocketCAN error class: protocol violation
_CAN_ERR_BUSERROR = 0x080


class DriveState(enum.Enum):
    NOT_READY_TO_SWITCH_ON = 0x0000
    SWITCH_ON_DISABLED = 0x0040
    READY_TO_SWITCH_ON = 0x0021
    SWITCHED_ON = 0x0023
    OPERATION_ENABLED = 0x0027
    QUICK_STOP_ACTIVE = 0x0007
    FAULT_REACTION_ACTIVE = 0x000F
    FAULT = 0x0008


_POWERED = {
    DriveState.READY_TO_SWITCH_ON,
    DriveState.SWITCHED_ON,
    DriveState.OPERATION_ENABLED,
    DriveState.QUICK_STOP_ACTIVE,
    DriveState.FAULT_REACTION_ACTIVE,
}
_TORQUE = {DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT_REACTION_ACTIVE}


@dataclass
class _Entry:
    dtype: str  # key of _TYPES, or "str"
    access: str  # "ro", "rw" or "const"
    default: int | str
    mappable: bool = False
    value: int | str = field(init=False)

    def __post_init__(self) -> None:
        self.value = self.default

    @property
    def bits(self) -> int:
        return _TYPES[self.dtype][1] if self.dtype in _TYPES else 8 * len(str(self.value))


@dataclass(frozen=True)
class RxFrame:
    """One frame addressed to this drive, as the drive decoded it. ``error`` is None when valid."""

    t: float  # time.monotonic() when the drive handled it
    stamp: float  # the bus timestamp (python-can's; one value for all receivers on the virtual bus)
    can_id: int
    data: bytes
    service: str  # "nmt", "sync", "sdo", "rpdo1", "rpdo2"
    decoded: dict[str, Any]
    error: str | None = None


def _int32(x: float) -> int:
    return (int(round(x)) + (1 << 31)) % (1 << 32) - (1 << 31)


class Cia402DriveEmulator:
    """One CiA 402 wheel drive on ``channel`` (python-can ``interface``, default the in-process virtual
    bus). Protocol I/O runs on the emulator's own thread; :meth:`update` advances the wheel."""

    FAULTS = FAULTS

    def __init__(
        self,
        node_id: int,
        *,
        channel: str,
        counts_per_rev: int,
        mount_sign: int = 1,
        interface: str = "virtual",
        name: str | None = None,
        max_velocity: float = 150_000.0,
        max_acceleration: float = 400_000.0,
        coast_deceleration: float = 8_000.0,
        seed: int | None = None,
    ) -> None:
        """``max_velocity`` (counts/s) and ``max_acceleration`` (counts/s^2) are the motor's own limits;
        ``coast_deceleration`` (counts/s^2) is the rolling friction that slows an unpowered wheel."""
        if not 1 <= node_id <= 127:
            raise ValueError(f"node_id must be 1..127, got {node_id}")
        if mount_sign not in (1, -1):
            raise ValueError(f"mount_sign must be +1 or -1, got {mount_sign}")
        self.node_id = node_id
        self.name = name or f"drive{node_id}"
        self.counts_per_rev = int(counts_per_rev)
        self.mount_sign = mount_sign
        self.max_velocity = float(max_velocity)
        self.max_acceleration = float(max_acceleration)
        self.coast_deceleration = float(coast_deceleration)
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self._tx_lock = threading.Lock()
        self._bus = can.Bus(interface=interface, channel=channel)

        self._vel = 0.0  # counts/s
        self._pos = 0.0  # counts
        self._state = DriveState.NOT_READY_TO_SWITCH_ON
        self._nmt = NMT_INITIALISING
        self._od: dict[tuple[int, int], _Entry] = {}
        self._faults: set[str] = set()
        self._error_code = 0
        self._last_cw = 0
        self._internal_limit = False
        self._upload: list[Any] | None = None  # segmented upload: [index, sub, data, offset, toggle]
        self._next_heartbeat: float | None = None
        self._tpdo_next_timer: list[float | None] = [None, None]
        self._tpdo_last_sent = [-math.inf, -math.inf]
        self._tpdo_pending = [False, False]
        self._rpdo_deadline: list[float | None] = [None, None]
        self._last_statusword: int | None = None
        self._bus_off = False
        self._syncs = 0
        self._rx_stamp = 0.0

        self.rx_log: deque[RxFrame] = deque(maxlen=50_000)
        self.protocol_errors: list[RxFrame] = []
        self.sdo_aborts: list[tuple[int, int, int]] = []  # (index, subindex, abort code) it answered
        self.emcy_sent: list[tuple[float, int]] = []
        self.state_log: deque[tuple[float, DriveState]] = deque(maxlen=10_000)
        self.last_heartbeat_at: float | None = None
        # (sent at, seconds after it was due) for heartbeats sent over one period late: the emulator
        # itself was held up (CPU, VM), so a heartbeat loss the driver reports then is not its error.
        self.late_heartbeats: deque[tuple[float, float]] = deque(maxlen=1_000)
        self.motion_stop_at: float | None = None  # since when it is not driving (None while driving)
        self.standstill_at: float | None = None  # since when the wheel is at rest (None while moving)
        self.max_observed_acceleration = 0.0  # counts/s^2, the largest |dv/dt| of any update

        now = time.monotonic()
        with self._lock:
            self._reset_application()
            self._reset_communication(now)
            self._set_state(DriveState.SWITCH_ON_DISABLED, now)
            self._update_markers(now)
        self._running = True
        self._thread = threading.Thread(target=self._io_loop, name=f"cia402-{self.name}", daemon=True)
        self._thread.start()

    # --- simulator side ---------------------------------------------------------------------------
    @property
    def wheel_velocity(self) -> float:
        """Wheel rate in rad/s, positive = robot forward."""
        return self.mount_sign * self._vel * 2.0 * math.pi / self.counts_per_rev

    @property
    def wheel_position(self) -> float:
        """Wheel angle in rad since power-up, positive = robot forward."""
        return self.mount_sign * self._pos * 2.0 * math.pi / self.counts_per_rev

    @property
    def state(self) -> DriveState:
        return self._state

    @property
    def nmt_state(self) -> str:
        return _NMT_NAMES[self._nmt]

    @property
    def target_velocity(self) -> int:
        """The target velocity (counts/s) last received (0x60FF)."""
        return int(self._od[(0x60FF, 0)].value)

    @property
    def statusword(self) -> int:
        with self._lock:
            return self._statusword()

    @property
    def error_code(self) -> int:
        return self._error_code

    @property
    def active_faults(self) -> set[str]:
        return set(self._faults)

    def rx_frames(self) -> list[RxFrame]:
        """A snapshot of :attr:`rx_log` (the I/O thread keeps appending to the live one)."""
        with self._lock:
            return list(self.rx_log)

    def update(self, dt: float) -> None:
        """Advance the wheel by ``dt`` seconds: ramp the velocity, integrate the position."""
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt}")
        now = time.monotonic()
        with self._lock:
            target, accel = self._motion_law()
            dv = target - self._vel
            step = accel * dt
            v_old = self._vel
            self._vel = target if abs(dv) <= step else self._vel + math.copysign(step, dv)
            self._pos += 0.5 * (v_old + self._vel) * dt
            if dt > 0:
                self.max_observed_acceleration = max(
                    self.max_observed_acceleration, abs(self._vel - v_old) / dt
                )
            if abs(self._vel) < _ZERO_SPEED and target == 0.0:
                self._vel = 0.0
                if self._state is DriveState.FAULT_REACTION_ACTIVE:
                    self._set_state(DriveState.FAULT, now)
                elif self._state is DriveState.QUICK_STOP_ACTIVE and self._option(0x605A) in (1, 2):
                    self._set_state(DriveState.SWITCH_ON_DISABLED, now)
            self._update_markers(now)
            self._statusword_event(now)

    def inject_fault(self, name: str) -> None:
        if name not in FAULTS:
            raise ValueError(f"unknown fault {name!r}; valid faults are {sorted(FAULTS)}")
        now = time.monotonic()
        with self._lock:
            if name in self._faults:
                return
            if name == "bus_error":
                for _ in range(_ERROR_FRAMES_PER_BUS_ERROR):
                    self._send_error_frame()
                self._bus_off = True
            self._faults.add(name)
            if name == "drive_fault":
                self._enter_fault(EMCY_OVERCURRENT, now)

    def clear_faults(self) -> None:
        """Remove every injected cause. A latched drive FAULT stays until the master's fault reset."""
        now = time.monotonic()
        with self._lock:
            was_bus_off = self._bus_off
            self._faults.clear()
            self._bus_off = False
            if was_bus_off:
                self._send_emcy(EMCY_BUS_OFF_RECOVERED, now)

    def close(self) -> None:
        self._running = False
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._bus.shutdown()

    def __enter__(self) -> Cia402DriveEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- object dictionary ------------------------------------------------------------------------
    def _reset_communication(self, now: float) -> None:
        """NMT reset communication: restore 0x1000-0x1FFF, send the boot-up, enter PRE-OPERATIONAL."""
        nid = self.node_id
        od = {key: e for key, e in self._od.items() if key[0] >= 0x2000}
        od[(0x1000, 0)] = _Entry("u32", "ro", 0x0002_0192)  # CiA 402 servo drive
        od[(0x1001, 0)] = _Entry("u8", "ro", 0)
        od[(0x1008, 0)] = _Entry("str", "const", "LEGS CiA 402 wheel drive emulator")
        od[(0x1017, 0)] = _Entry("u16", "rw", 0)
        od[(0x1018, 0)] = _Entry("u8", "ro", 4)
        for sub, value in enumerate((0x4C454753, 0x0402, 0x0001_0000, nid), 1):
            od[(0x1018, sub)] = _Entry("u32", "ro", value)
        for k in range(2):
            invalid = PDO_INVALID if k else 0
            od[(0x1400 + k, 0)] = _Entry("u8", "ro", 5)
            od[(0x1400 + k, 1)] = _Entry("u32", "rw", (0x200 + 0x100 * k + nid) | invalid)
            od[(0x1400 + k, 2)] = _Entry("u8", "rw", 255)
            od[(0x1400 + k, 3)] = _Entry("u16", "rw", 0)
            od[(0x1400 + k, 5)] = _Entry("u16", "rw", 0)
            od[(0x1800 + k, 0)] = _Entry("u8", "ro", 6)
            od[(0x1800 + k, 1)] = _Entry("u32", "rw", (0x180 + 0x100 * k + nid) | invalid)
            od[(0x1800 + k, 2)] = _Entry("u8", "rw", 255)
            od[(0x1800 + k, 3)] = _Entry("u16", "rw", 0)
            od[(0x1800 + k, 5)] = _Entry("u16", "rw", 0)
            od[(0x1800 + k, 6)] = _Entry("u8", "rw", 0)
            # CiA 402 default mapping: RPDO1 = controlword, TPDO1 = statusword; the rest empty.
            od[(0x1600 + k, 0)] = _Entry("u8", "rw", 0 if k else 1)
            od[(0x1A00 + k, 0)] = _Entry("u8", "rw", 0 if k else 1)
            for sub in range(1, 9):
                od[(0x1600 + k, sub)] = _Entry("u32", "rw", 0x6040_0010 if (k, sub) == (0, 1) else 0)
                od[(0x1A00 + k, sub)] = _Entry("u32", "rw", 0x6041_0010 if (k, sub) == (0, 1) else 0)
        self._od = od
        self._upload = None
        self._next_heartbeat = None
        self._tpdo_next_timer = [None, None]
        self._tpdo_pending = [False, False]
        self._rpdo_deadline = [None, None]
        self._set_nmt(NMT_INITIALISING, now)
        self._send(0x700 + nid, b"\x00")  # boot-up
        self._set_nmt(NMT_PRE_OPERATIONAL, now)

    def _reset_application(self) -> None:
        """Power-up values of the device profile objects (0x6000-0x9FFF)."""
        od = {key: e for key, e in self._od.items() if key[0] < 0x2000}
        for key, entry in {
            (0x603F, 0): _Entry("u16", "ro", 0, mappable=True),
            (0x6040, 0): _Entry("u16", "rw", 0, mappable=True),
            (0x6041, 0): _Entry("u16", "ro", 0, mappable=True),
            (0x605A, 0): _Entry("i16", "rw", 2),
            (0x605E, 0): _Entry("i16", "rw", 1),  # fault reaction: profile deceleration ramp
            (0x6060, 0): _Entry("i8", "rw", 0, mappable=True),
            (0x6061, 0): _Entry("i8", "ro", 0, mappable=True),
            (0x6064, 0): _Entry("i32", "ro", 0, mappable=True),
            (0x606C, 0): _Entry("i32", "ro", 0, mappable=True),
            (0x607F, 0): _Entry("u32", "rw", int(self.max_velocity)),
            (0x6083, 0): _Entry("u32", "rw", 10_000),
            (0x6084, 0): _Entry("u32", "rw", 10_000),
            (0x6085, 0): _Entry("u32", "rw", 50_000),
            (0x60FF, 0): _Entry("i32", "rw", 0, mappable=True),
            (0x6502, 0): _Entry("u32", "ro", 1 << 2),  # profile velocity only
        }.items():
            od[key] = entry
        self._od = od
        self._last_cw = 0

    def _option(self, index: int) -> int:
        return int(self._od[(index, 0)].value)

    def _statusword(self) -> int:
        sw = self._state.value | 0x0200  # bit 9 remote: controlled over the bus
        if self._state in _POWERED:
            sw |= 0x0010  # voltage enabled
        if self._state is DriveState.OPERATION_ENABLED:
            target, _ = self._motion_law()
            if abs(self._vel - target) < _ZERO_SPEED:
                sw |= 0x0400  # target reached
            if self._internal_limit:
                sw |= 0x0800
        if abs(self._vel) < _ZERO_SPEED:
            sw |= 0x1000  # speed = 0
        return sw

    def _value(self, index: int, sub: int) -> int | str:
        """Current value of an object (live values are computed)."""
        if (index, sub) == (0x6041, 0):
            return self._statusword()
        if (index, sub) == (0x6064, 0):
            return _int32(self._pos)
        if (index, sub) == (0x606C, 0):
            return _int32(self._vel)
        if (index, sub) == (0x603F, 0):
            return self._error_code
        if (index, sub) == (0x1001, 0):
            return self._error_register()
        return self._od[(index, sub)].value

    def _error_register(self) -> int:
        if not self._error_code:
            return 0
        reg = 0x01  # generic
        if self._error_code & 0xF000 == 0x2000:
            reg |= 0x02  # current
        if self._error_code & 0xF000 == 0x8000:
            reg |= 0x10  # communication
        return reg

    def _pack(self, index: int, sub: int) -> bytes:
        entry = self._od[(index, sub)]
        value = self._value(index, sub)
        if entry.dtype == "str":
            return str(value).encode("ascii")
        return struct.pack(_TYPES[entry.dtype][0], int(value))

    # --- frame handling ---------------------------------------------------------------------------
    def _io_loop(self) -> None:
        while self._running:
            with self._lock:
                wait = self._time_to_next_timer(time.monotonic())
            try:
                msg = self._bus.recv(timeout=max(0.0005, min(wait, 0.02)))
            except can.CanError:
                if not self._running:
                    return
                raise
            now = time.monotonic()
            with self._lock:
                if msg is not None and not (msg.is_error_frame or msg.is_remote_frame or self._bus_off):
                    self._rx_stamp = msg.timestamp
                    self._handle(msg.arbitration_id, bytes(msg.data), now)
                self._run_timers(now)

    def _handle(self, can_id: int, data: bytes, now: float) -> None:
        nid = self.node_id
        if can_id == 0x000:
            self._on_nmt(data, now)
        elif can_id == 0x080:
            self._on_sync(data, now)
        elif can_id == 0x600 + nid:
            self._on_sdo(data, now)
        else:
            for k in range(2):
                cob = int(self._od[(0x1400 + k, 1)].value)
                if not cob & PDO_INVALID and can_id == cob & 0x7FF:
                    self._on_rpdo(k, data, now)

    def _record(
        self,
        now: float,
        can_id: int,
        data: bytes,
        service: str,
        decoded: dict[str, Any],
        error: str | None = None,
    ) -> None:
        frame = RxFrame(now, self._rx_stamp, can_id, data, service, decoded, error)
        self.rx_log.append(frame)
        if error is not None:
            self.protocol_errors.append(frame)
            log.warning("%s: %s frame 0x%03X %s: %s", self.name, service, can_id, data.hex(), error)

    def _on_nmt(self, data: bytes, now: float) -> None:
        if len(data) != 2:
            self._record(now, 0, data, "nmt", {}, f"NMT frame has {len(data)} bytes, expected 2")
            return
        cs, target = data[0], data[1]
        if target not in (0, self.node_id):
            return
        if cs not in _NMT_COMMANDS:
            self._record(now, 0, data, "nmt", {"cs": cs}, f"unknown NMT command specifier 0x{cs:02X}")
            return
        self._record(now, 0, data, "nmt", {"command": _NMT_COMMANDS[cs], "node": target})
        if cs == 0x01:
            self._set_nmt(NMT_OPERATIONAL, now)
        elif cs == 0x02:
            self._set_nmt(NMT_STOPPED, now)
        elif cs == 0x80:
            self._set_nmt(NMT_PRE_OPERATIONAL, now)
        else:
            self._set_nmt(NMT_INITIALISING, now)
            if cs == 0x81:
                self._reset_application()
                self._set_state(DriveState.SWITCH_ON_DISABLED, now)
                if "drive_fault" in self._faults:
                    self._enter_fault(EMCY_OVERCURRENT, now)
            self._reset_communication(now)

    def _set_nmt(self, state: int, now: float) -> None:
        if state == self._nmt:
            return
        if self._nmt == NMT_OPERATIONAL and self._state in _TORQUE - {DriveState.FAULT_REACTION_ACTIVE}:
            # Losing the PDO link while the motor holds torque: stop (CiA 402 abort connection).
            self._enter_fault(EMCY_NMT_LEFT_OPERATIONAL, now)
        self._nmt = state
        if state == NMT_OPERATIONAL:
            for k in range(2):
                timer = int(self._od[(0x1800 + k, 5)].value)
                self._tpdo_next_timer[k] = now + timer / 1000.0 if timer else None
                self._tpdo_pending[k] = self._event_driven(k)  # announce the current values once
        else:
            self._tpdo_next_timer = [None, None]
            self._rpdo_deadline = [None, None]
        if state in (NMT_OPERATIONAL, NMT_PRE_OPERATIONAL, NMT_STOPPED):
            period = int(self._od[(0x1017, 0)].value)
            if period and self._next_heartbeat is None:
                self._next_heartbeat = now + period / 1000.0

    def _on_sdo(self, data: bytes, now: float) -> None:
        can_id = 0x600 + self.node_id
        if self._nmt not in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
            self._record(now, can_id, data, "sdo", {}, f"SDO request in NMT {self.nmt_state}")
            return
        if len(data) != 8:
            self._record(now, can_id, data, "sdo", {}, f"SDO request has {len(data)} bytes, expected 8")
            return
        ccs = data[0] >> 5
        index, sub = struct.unpack_from("<HB", data, 1)
        if ccs == 1:  # initiate download
            if not data[0] & 0x02:
                self._record(
                    now,
                    can_id,
                    data,
                    "sdo",
                    {"ccs": "download", "index": index, "sub": sub},
                    "segmented download is not supported by this drive",
                )
                self._abort(index, sub, ABORT_UNSUPPORTED)
                return
            n = (data[0] >> 2) & 0x3 if data[0] & 0x01 else 0
            payload = data[4 : 8 - n]
            decoded = {"ccs": "download", "index": index, "sub": sub, "data": payload.hex()}
            self._record(now, can_id, data, "sdo", decoded)
            code = self._write(index, sub, payload, now)
            if code:
                self._abort(index, sub, code)
            else:
                self._send(0x580 + self.node_id, struct.pack("<BHB4x", 0x60, index, sub))
        elif ccs == 2:  # initiate upload
            self._record(now, can_id, data, "sdo", {"ccs": "upload", "index": index, "sub": sub})
            entry = self._od.get((index, sub))
            if entry is None:
                self._abort(index, sub, self._missing(index))
                return
            raw = self._pack(index, sub)
            if len(raw) <= 4:
                cmd = 0x43 | ((4 - len(raw)) << 2)
                self._send(0x580 + self.node_id, struct.pack("<BHB", cmd, index, sub) + raw.ljust(4, b"\0"))
            else:
                self._upload = [index, sub, raw, 0, 0]
                self._send(0x580 + self.node_id, struct.pack("<BHBI", 0x41, index, sub, len(raw)))
        elif ccs == 3:  # upload segment
            self._record(now, can_id, data, "sdo", {"ccs": "upload segment"})
            if self._upload is None:
                self._abort(0, 0, ABORT_COMMAND)
                return
            index, sub, raw, offset, toggle = self._upload
            if (data[0] >> 4) & 1 != toggle:
                self._upload = None
                self._abort(index, sub, ABORT_TOGGLE)
                return
            chunk = raw[offset : offset + 7]
            last = offset + 7 >= len(raw)
            cmd = (toggle << 4) | ((7 - len(chunk)) << 1) | int(last)
            self._send(0x580 + self.node_id, bytes([cmd]) + chunk.ljust(7, b"\0"))
            self._upload = None if last else [index, sub, raw, offset + 7, toggle ^ 1]
        elif ccs == 4:  # abort from the client
            (code,) = struct.unpack_from("<I", data, 4)
            self._record(now, can_id, data, "sdo", {"ccs": "abort", "index": index, "sub": sub, "code": code})
            self._upload = None
        else:
            self._record(now, can_id, data, "sdo", {"ccs": ccs}, f"unsupported SDO command specifier {ccs}")
            self._abort(index, sub, ABORT_COMMAND)

    def _missing(self, index: int) -> int:
        return ABORT_NO_SUBINDEX if any(i == index for i, _ in self._od) else ABORT_NO_OBJECT

    def _abort(self, index: int, sub: int, code: int) -> None:
        self.sdo_aborts.append((index, sub, code))
        self._send(0x580 + self.node_id, struct.pack("<BHBI", 0x80, index, sub, code))

    def _write(self, index: int, sub: int, payload: bytes, now: float) -> int:
        """Write an SDO download into the dictionary; returns 0 or an abort code."""
        entry = self._od.get((index, sub))
        if entry is None:
            return self._missing(index)
        if entry.access != "rw":
            return ABORT_READ_ONLY
        if entry.dtype == "str" or len(payload) != entry.bits // 8:
            return ABORT_LENGTH
        (value,) = struct.unpack(_TYPES[entry.dtype][0], payload)
        code = self._check(index, sub, value)
        if code:
            return code
        self._store(index, sub, value, now)
        return 0

    def _check(self, index: int, sub: int, value: int) -> int:
        """Validate a write against the device's rules; 0 when acceptable."""
        if index == 0x6060 and value not in (0, 3):
            return ABORT_INVALID_VALUE  # only profile velocity (3) is implemented
        if index == 0x605A and value not in (0, 1, 2, 5, 6):
            return ABORT_INVALID_VALUE
        if index == 0x605E and value not in (0, 1, 2):
            return ABORT_INVALID_VALUE
        if index in (0x6083, 0x6084, 0x6085, 0x607F) and value <= 0:
            return ABORT_VALUE_TOO_LOW
        if index in (0x1400, 0x1401, 0x1800, 0x1801):
            current = int(self._od[(index, 1)].value)
            if sub == 1 and not current & PDO_INVALID and (value & 0x7FF) != (current & 0x7FF):
                return ABORT_INVALID_VALUE  # the COB-ID of a valid PDO cannot change
            if sub == 2 and not (1 <= value <= 240 or value in (254, 255)):
                return ABORT_INVALID_VALUE  # synchronous (every n-th SYNC) or event-driven
        if index in (0x1600, 0x1601, 0x1A00, 0x1A01):
            comm = 0x1400 + (index - 0x1600) if index < 0x1A00 else 0x1800 + (index - 0x1A00)
            if not int(self._od[(comm, 1)].value) & PDO_INVALID:
                return ABORT_DEVICE_STATE  # mapping changes need the PDO disabled
            if sub == 0:
                return self._check_mapping(index, value)
            if int(self._od[(index, 0)].value) != 0:
                return ABORT_DEVICE_STATE  # entries change only while the count is 0
        return 0

    def _check_mapping(self, map_index: int, count: int) -> int:
        if count > 8:
            return ABORT_INVALID_VALUE
        receive = map_index < 0x1A00
        bits = 0
        for sub in range(1, count + 1):
            m = int(self._od[(map_index, sub)].value)
            key, length = (m >> 16, (m >> 8) & 0xFF), m & 0xFF
            entry = self._od.get(key)
            if entry is None or not entry.mappable or entry.bits != length:
                return ABORT_CANNOT_MAP
            if receive and entry.access != "rw":
                return ABORT_CANNOT_MAP
            bits += length
        return ABORT_PDO_TOO_LONG if bits > 64 else 0

    def _store(self, index: int, sub: int, value: int, now: float) -> None:
        self._od[(index, sub)].value = value
        if index == 0x6040:
            self._on_controlword(value, now)
        elif index == 0x6060:
            self._od[(0x6061, 0)].value = value
        elif index == 0x1017:
            self._next_heartbeat = now + value / 1000.0 if value else None
        elif index in (0x1800, 0x1801) and sub == 5:
            k = index - 0x1800
            on = self._nmt == NMT_OPERATIONAL and value
            self._tpdo_next_timer[k] = now + value / 1000.0 if on else None
        elif index in (0x1400, 0x1401) and sub == 5:
            self._rpdo_deadline[index - 0x1400] = None  # armed again by the next RPDO

    def _mapping(self, map_index: int) -> list[tuple[int, int, int]]:
        out = []
        for sub in range(1, int(self._od[(map_index, 0)].value) + 1):
            m = int(self._od[(map_index, sub)].value)
            out.append((m >> 16, (m >> 8) & 0xFF, m & 0xFF))
        return out

    def _on_sync(self, data: bytes, now: float) -> None:
        """SYNC: synchronous TPDOs (transmission type n = 1..240) sample and send on every n-th SYNC."""
        if len(data) > 1:
            self._record(now, 0x080, data, "sync", {}, f"SYNC has {len(data)} bytes, expected 0 or 1")
            return
        self._record(now, 0x080, data, "sync", {"counter": data[0]} if data else {})
        if self._nmt != NMT_OPERATIONAL:
            return
        self._syncs += 1
        for k in range(2):
            n = int(self._od[(0x1800 + k, 2)].value)
            if 1 <= n <= 240 and self._syncs % n == 0:
                self._send_tpdo(k, now)

    def _on_rpdo(self, k: int, data: bytes, now: float) -> None:
        can_id = 0x200 + 0x100 * k + self.node_id
        service = f"rpdo{k + 1}"
        if self._nmt != NMT_OPERATIONAL:
            self._record(now, can_id, data, service, {}, f"RPDO in NMT {self.nmt_state} (ignored)")
            return
        mapping = self._mapping(0x1600 + k)
        size = sum(bits for _, _, bits in mapping) // 8
        if len(data) != size:
            self._record(now, can_id, data, service, {}, f"RPDO has {len(data)} bytes, mapping needs {size}")
            self._send_emcy(EMCY_PDO_LENGTH, now)
            return
        decoded: dict[str, Any] = {}
        offset = 0
        values = []
        for index, sub, bits in mapping:
            fmt = _TYPES[self._od[(index, sub)].dtype][0]
            (value,) = struct.unpack_from(fmt, data, offset)
            offset += bits // 8
            decoded[f"0x{index:04X}"] = value
            values.append((index, sub, value))
        self._record(now, can_id, data, service, decoded)
        # Apply the target before the controlword, so "enable + target" in one frame acts at once.
        for index, sub, value in sorted(values, key=lambda v: v[0] == 0x6040):
            self._store(index, sub, value, now)
        deadline = int(self._od[(0x1400 + k, 5)].value)
        self._rpdo_deadline[k] = now + deadline / 1000.0 if deadline else None
        self._update_markers(now)
        self._statusword_event(now)

    # --- CiA 402 state machine --------------------------------------------------------------------
    def _on_controlword(self, cw: int, now: float) -> None:
        rising_reset = bool(cw & 0x80) and not self._last_cw & 0x80
        self._last_cw = cw
        state = self._state
        if state is DriveState.FAULT:
            if rising_reset and "drive_fault" not in self._faults:
                self._error_code = 0
                self._send_emcy(EMCY_RESET, now)
                self._set_state(DriveState.SWITCH_ON_DISABLED, now)
            return
        if state is DriveState.FAULT_REACTION_ACTIVE:
            return
        S = DriveState
        if not cw & 0x02:  # disable voltage
            nxt = {S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE}
            if state in nxt:
                self._set_state(S.SWITCH_ON_DISABLED, now)
        elif not cw & 0x04:  # quick stop
            if state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self._set_state(S.SWITCH_ON_DISABLED, now)
            elif state is S.OPERATION_ENABLED:
                option = self._option(0x605A)
                self._set_state(S.SWITCH_ON_DISABLED if option == 0 else S.QUICK_STOP_ACTIVE, now)
        elif not cw & 0x01:  # shutdown
            if state in (S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED):
                self._set_state(S.READY_TO_SWITCH_ON, now)
        elif not cw & 0x08:  # switch on / disable operation
            if state in (S.READY_TO_SWITCH_ON, S.OPERATION_ENABLED):
                self._set_state(S.SWITCHED_ON, now)
        else:  # enable operation (from READY TO SWITCH ON it passes SWITCHED ON)
            if state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self._set_state(S.OPERATION_ENABLED, now)
            elif state is S.QUICK_STOP_ACTIVE and self._option(0x605A) in (5, 6):
                self._set_state(S.OPERATION_ENABLED, now)

    def _enter_fault(self, code: int, now: float) -> None:
        if self._state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            return
        self._error_code = code
        self._send_emcy(code, now)
        # 0x605E = 0: the power stage drops at once and the wheel rolls out; 1, 2: braked to rest.
        braked = self._state in _TORQUE and abs(self._vel) >= _ZERO_SPEED and self._option(0x605E) != 0
        self._set_state(DriveState.FAULT_REACTION_ACTIVE if braked else DriveState.FAULT, now)

    def _set_state(self, state: DriveState, now: float) -> None:
        if state is self._state:
            return
        self._state = state
        self.state_log.append((now, state))
        self._update_markers(now)
        self._statusword_event(now)

    def _motion_law(self) -> tuple[float, float]:
        """(target velocity counts/s, acceleration bound counts/s^2) the wheel follows now."""
        state = self._state
        if state is DriveState.OPERATION_ENABLED:
            if self._last_cw & 0x100:  # halt: stop on the profile deceleration
                return 0.0, min(self._option(0x6084), self.max_acceleration)
            limit = min(self._option(0x607F), self.max_velocity)
            raw = float(self._option(0x60FF))
            target = max(-limit, min(limit, raw))
            self._internal_limit = target != raw
            speeding_up = abs(target) > abs(self._vel) and target * self._vel >= 0
            accel = self._option(0x6083 if speeding_up else 0x6084)
            return target, min(accel, self.max_acceleration)
        if state is DriveState.QUICK_STOP_ACTIVE:
            ramp = 0x6084 if self._option(0x605A) in (1, 5) else 0x6085
            return 0.0, min(self._option(ramp), self.max_acceleration)
        if state is DriveState.FAULT_REACTION_ACTIVE:
            ramp = 0x6084 if self._option(0x605E) == 1 else 0x6085
            return 0.0, min(self._option(ramp), self.max_acceleration)
        return 0.0, self.coast_deceleration  # power stage off: the wheel rolls out

    def _update_markers(self, now: float) -> None:
        target, _ = self._motion_law()
        driving = self._state is DriveState.OPERATION_ENABLED and target != 0.0
        if driving:
            self.motion_stop_at = None
        elif self.motion_stop_at is None:
            self.motion_stop_at = now
        if abs(self._vel) >= _ZERO_SPEED:
            self.standstill_at = None
        elif self.standstill_at is None:
            self.standstill_at = now

    # --- transmission -----------------------------------------------------------------------------
    def _send(self, can_id: int, data: bytes) -> None:
        if self._bus_off:
            return
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        with self._tx_lock:
            try:
                self._bus.send(msg)
            except can.CanError as e:
                if self._running:
                    log.warning("%s: send of 0x%03X failed: %s", self.name, can_id, e)

    def _send_error_frame(self) -> None:
        msg = can.Message(
            arbitration_id=_CAN_ERR_PROT | _CAN_ERR_BUSERROR,
            is_error_frame=True,
            data=bytes(8),
            is_extended_id=False,
        )
        with self._tx_lock:
            self._bus.send(msg)

    def _send_emcy(self, code: int, now: float) -> None:
        self.emcy_sent.append((now, code))
        self._send(0x080 + self.node_id, struct.pack("<HB5x", code, self._error_register()))

    def _statusword_event(self, now: float) -> None:
        sw = self._statusword()
        if sw == self._last_statusword:
            return
        self._last_statusword = sw
        for k in range(2):
            if self._event_driven(k) and any(index == 0x6041 for index, _, _ in self._mapping(0x1A00 + k)):
                self._tpdo_pending[k] = True
        self._run_timers(now)

    def _event_driven(self, k: int) -> bool:
        return int(self._od[(0x1800 + k, 2)].value) >= 254

    def _send_tpdo(self, k: int, now: float) -> None:
        cob = int(self._od[(0x1800 + k, 1)].value)
        self._tpdo_pending[k] = False
        self._tpdo_last_sent[k] = now
        if cob & PDO_INVALID or self._nmt != NMT_OPERATIONAL:
            return
        data = b"".join(self._pack(index, sub) for index, sub, _ in self._mapping(0x1A00 + k))
        if "corrupt_frames" in self._faults:
            length = self._rng.choice([n for n in range(9) if n != len(data)])
            data = bytes(self._rng.randrange(256) for _ in range(length))
        self._send(cob & 0x7FF, data)

    def _time_to_next_timer(self, now: float) -> float:
        times = [self._next_heartbeat] if self._next_heartbeat is not None else []
        if self._nmt == NMT_OPERATIONAL:
            times += [t for t in self._rpdo_deadline if t is not None]
            for k in range(2):
                if not self._event_driven(k):
                    continue
                if self._tpdo_next_timer[k] is not None:
                    times.append(self._tpdo_next_timer[k])
                if self._tpdo_pending[k]:
                    times.append(self._tpdo_last_sent[k] + int(self._od[(0x1800 + k, 3)].value) / 10_000.0)
        return max(0.0, min(times) - now) if times else 0.02

    def _run_timers(self, now: float) -> None:
        if self._next_heartbeat is not None and now >= self._next_heartbeat:
            period = int(self._od[(0x1017, 0)].value) / 1000.0
            late = now - self._next_heartbeat
            self._next_heartbeat = max(self._next_heartbeat + period, now) if period else None
            if "heartbeat_lost" not in self._faults and not self._bus_off:
                self._send(0x700 + self.node_id, bytes([self._nmt]))
                self.last_heartbeat_at = now
                if late > period:
                    self.late_heartbeats.append((now, late))
        if self._nmt != NMT_OPERATIONAL:
            return
        for k in range(2):
            deadline = self._rpdo_deadline[k]
            if deadline is not None and now > deadline:
                self._rpdo_deadline[k] = None
                self._enter_fault(EMCY_RPDO_TIMEOUT, now)
            if not self._event_driven(k):
                continue
            timer_at = self._tpdo_next_timer[k]
            inhibit = int(self._od[(0x1800 + k, 3)].value) / 10_000.0
            if timer_at is not None and now >= timer_at:
                period = int(self._od[(0x1800 + k, 5)].value) / 1000.0
                self._tpdo_next_timer[k] = max(timer_at + period, now) if period else None
                self._send_tpdo(k, now)
            elif self._tpdo_pending[k] and now >= self._tpdo_last_sent[k] + inhibit:
                self._send_tpdo(k, now)


def wheel_drive_emulators(
    cfg: RobotConfig, channel: str, interface: str = "virtual"
) -> tuple[Cia402DriveEmulator, Cia402DriveEmulator]:
    """The simulated Fetch's two wheel drives on ``channel``: (left, right).

    The motors are mounted mirrored: positive counts roll the left wheel forward and the right wheel
    backward. This is the physical build; robot.yaml's ``left_polarity``/``right_polarity`` must agree.
    """
    hw = cfg.hardware.base
    left = Cia402DriveEmulator(
        hw.left_node_id,
        channel=channel,
        interface=interface,
        name="left",
        counts_per_rev=hw.encoder_counts_per_rev,
        mount_sign=1,
    )
    try:
        right = Cia402DriveEmulator(
            hw.right_node_id,
            channel=channel,
            interface=interface,
            name="right",
            counts_per_rev=hw.encoder_counts_per_rev,
            mount_sign=-1,
        )
    except Exception:
        left.close()
        raise
    return left, right
