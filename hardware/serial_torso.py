"""Driver of the serial torso lift controller (protocol: ``docs/torso_protocol.md``).

Safety lives here, below every caller:

- Soft limits: :meth:`SerialTorso.move_to` outside robot.yaml ``torso.min_height_m..max_height_m``
  raises ValueError naming the limits; nothing is sent.
- Request/reply: one request in flight at a time (a lock); each attempt waits ``timeout_s`` for a valid
  reply with the request's sequence number, and is repeated up to ``retries`` times with the *same*
  sequence number (the controller answers a repeated request without executing it twice). Garbage,
  corrupt and late frames on the line are skipped by the resynchronising parser. A reply already in
  the port's buffer when the wait ends counts: a starved host thread that reads it late saw no fault;
  nor is pyserial's "Write timeout" one (raised after the frame went out when the thread ran late).
- Supervision: a monitor thread polls STATUS every ``poll_period_s`` (which also keeps the
  controller's host watchdog fed). While a HOME or MOVE_TO is in progress, less than
  ``stall_min_progress_m`` of travel over ``stall_timeout_s`` is a stall.
- Faults: a stall, a controller watchdog stop, or a dead link (no valid reply after the retries, or the
  port failing) sends STOP and *latches*: :class:`~hardware.errors.TorsoFault` or
  :class:`~hardware.errors.SerialProtocolError` is raised, and every later call except
  :meth:`~SerialTorso.stop`, :meth:`~SerialTorso.status`, :meth:`~SerialTorso.reset` and
  :meth:`~SerialTorso.close` raises it again; :meth:`~SerialTorso.status` reports it. A rejected
  command (not homed) raises TorsoFault without latching.

Reconnection: the driver never reconnects or resumes motion by itself (a flapping cable must not
restart a lift). :meth:`SerialTorso.reset` reopens the port if it failed, confirms the link with a STOP,
and clears the latch; motion must then be commanded again.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import serial

from hardware.config import RobotConfig
from hardware.errors import HardwareFault, SerialProtocolError, TorsoFault
from hardware.interfaces import DeviceStatus, DriveState, Torso
from hardware.torso_protocol import (
    HOST_WATCHDOG_S,
    Command,
    Frame,
    FrameError,
    FrameParser,
    Result,
    StatusFlag,
    TorsoStatus,
    encode_frame,
    move_to_payload,
)

log = logging.getLogger(__name__)


def _where(st: TorsoStatus) -> str:
    """Where the carriage is, for messages: its height once homed, else that it is unknown."""
    return f"at {st.position_m:.4f} m" if StatusFlag.HOMED in st.flags else "height unknown: not homed"


@dataclass(frozen=True)
class LinkStats:
    """Counters of the serial link since the driver opened (a snapshot)."""

    requests: int  # transactions started
    attempts: int  # request frames written (requests + retries)
    retries: int
    timeouts: int  # attempts with no valid matching reply within timeout_s
    failures: int  # transactions that ran out of attempts or hit a port error
    write_timeouts: int  # writes pyserial reported as timed out (the attempt went on, see _transact_locked)
    crc_errors: int  # frames rejected by the CRC (from the parser)
    oversize_frames: int  # start bytes followed by an impossible length
    discarded_bytes: int  # bytes skipped while resynchronising
    stale_replies: int  # valid frames answering an earlier request (late replies)
    bad_replies: int  # valid frames whose payload did not decode
    last_rtt_s: float  # request written -> matching reply parsed, last successful attempt
    max_rtt_s: float
    # How late the driver's own thread got to look at the port after an attempt's deadline: a host
    # starved of CPU (or of the interpreter) shows here, not in the controller's replies.
    max_overrun_s: float = 0.0


@dataclass
class _Counters:
    requests: int = 0
    attempts: int = 0
    retries: int = 0
    timeouts: int = 0
    failures: int = 0
    write_timeouts: int = 0
    stale_replies: int = 0
    bad_replies: int = 0
    last_rtt_s: float = 0.0
    max_rtt_s: float = 0.0
    max_overrun_s: float = 0.0


@dataclass
class _Motion:
    """A HOME or MOVE_TO in progress, with the last point where it made progress."""

    kind: str  # "home" | "move"
    target_m: float
    ref_t: float = 0.0
    ref_pos: float = 0.0


class SerialTorso(Torso):
    """The torso lift behind a serial controller.

    ``port``: a device path or pyserial URL; default robot.yaml ``hardware.torso.port``. Opening sends
    STATUS and raises SerialProtocolError if the controller does not answer. Heights are metres above
    the lower limit switch, valid once homed.
    """

    def __init__(self, robot_cfg: RobotConfig, port: str | None = None) -> None:
        self._hw = robot_cfg.hardware.torso
        self.min_height = robot_cfg.torso.min_height_m
        self.max_height = robot_cfg.torso.max_height_m
        self._v_max = robot_cfg.torso.max_velocity
        self._a_max = robot_cfg.torso.max_acceleration
        self.port = port or self._hw.port
        self._io_lock = threading.Lock()  # one request in flight; guards the port, parser, seq, _motion
        self._state_lock = threading.Lock()  # guards _fault and _last for readers
        self._parser = FrameParser()
        self._n = _Counters()
        self._seq = 0
        self._motion: _Motion | None = None
        self._fault: tuple[type[HardwareFault], str] | None = None
        self._last: TorsoStatus | None = None
        self._closed = False
        self._serial: serial.SerialBase | None = self._open()
        try:
            with self._io_lock:
                self._last = self._transact_locked(Command.STATUS, b"", self._hw.retries + 1)
        except HardwareFault:
            if self._serial is not None:
                self._serial.close()
            raise
        self._stop_monitor = threading.Event()
        self._monitor = threading.Thread(target=self._monitor_loop, name="serial-torso-monitor", daemon=True)
        self._monitor.start()

    # -- the Torso interface ----------------------------------------------------------------------

    def home(self, timeout_s: float | None = None) -> None:
        """Home against the lower limit switch and block until homed (TorsoFault on stall or timeout)."""
        self._command(Command.HOME, b"", _Motion("home", self.min_height))
        self.wait(timeout_s)

    def move_to(self, height: float) -> None:
        """Start moving to ``height`` metres; returns once the controller accepted it (see :meth:`wait`)."""
        h = float(height)
        if not (math.isfinite(h) and self.min_height <= h <= self.max_height):
            raise ValueError(
                f"torso target {height!r} m is outside the soft limits "
                f"[{self.min_height}, {self.max_height}] m (robot.yaml torso.min_height_m / max_height_m); "
                "nothing was sent"
            )
        self._command(Command.MOVE_TO, move_to_payload(h), _Motion("move", h))

    def wait(self, timeout_s: float | None = None) -> float:
        """Block until the current HOME / MOVE_TO has finished; returns the height (m).

        Default timeout: the trapezoidal travel time of the remaining distance (the whole range for a
        HOME) plus the stall window and one second. A timeout stops the torso and raises TorsoFault.
        """
        with self._io_lock:
            motion = self._motion
        if motion is not None and timeout_s is None:
            dist = (
                self.max_height - self.min_height
                if motion.kind == "home"
                else abs(motion.target_m - motion.ref_pos)
            )
            timeout_s = dist / self._v_max + self._v_max / self._a_max + self._hw.stall_timeout_s + 1.0
        deadline = time.monotonic() + (timeout_s or 0.0)
        while True:
            st = self._request(Command.STATUS)
            with self._io_lock:
                motion = self._motion
            if motion is None:
                return st.position_m
            if time.monotonic() > deadline:
                what = "homing" if motion.kind == "home" else f"the move to {motion.target_m:.4f} m"
                with self._io_lock:
                    raise self._latch_locked(
                        TorsoFault,
                        f"torso timeout: {what} did not finish within {timeout_s:.2f} s ({_where(st)})",
                    )
            time.sleep(self._hw.poll_period_s)

    def height(self) -> float:
        """The measured height in metres (one STATUS round trip). TorsoFault if not homed or faulted."""
        st = self._request(Command.STATUS)
        if StatusFlag.HOMED not in st.flags:
            raise TorsoFault("torso height unknown: the controller is not homed; call home() first")
        return st.position_m

    def stop(self) -> None:
        """Decelerate to rest now (allowed while a fault is latched)."""
        self._request(Command.STOP)

    def status(self) -> DeviceStatus:
        """The controller's state; never raises for a device fault (a FAULT status carries the message)."""
        with self._state_lock:
            fault, last = self._fault, self._last
        if fault is None:
            try:
                last = self._request(Command.STATUS)
            except HardwareFault as e:
                with self._state_lock:
                    fault, last = (type(e), str(e)), self._last
        detail = self._detail(last)
        if fault is not None:
            return DeviceStatus(DriveState.FAULT, fault[1], detail)
        assert last is not None
        if last.flags & (StatusFlag.MOVING | StatusFlag.HOMING):
            return DeviceStatus(DriveState.MOVING, None, detail)
        if StatusFlag.HOMED not in last.flags:
            return DeviceStatus(DriveState.DISABLED, None, detail)
        return DeviceStatus(DriveState.READY, None, detail)

    def reset(self) -> None:
        """Clear a latched fault: reopen the port if it failed, send STOP, and require a valid reply."""
        with self._io_lock:
            if self._serial is None:
                self._serial = self._open()
            self._parser.reset()
            st = self._transact_locked(Command.STOP, b"", self._hw.retries + 1)
            self._motion = None
            with self._state_lock:
                self._fault, self._last = None, st
        log.info("torso on %s: fault cleared by reset()", self.port)

    def close(self) -> None:
        """Stop the monitor, send STOP (best effort), close the port. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop_monitor.set()
        self._monitor.join(timeout=2.0)
        with self._io_lock:
            self._stop_once_locked()
            if self._serial is not None:
                self._serial.close()
                self._serial = None

    def __enter__(self) -> SerialTorso:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def link_stats(self) -> LinkStats:
        n, p = self._n, self._parser
        return LinkStats(
            requests=n.requests,
            attempts=n.attempts,
            retries=n.retries,
            timeouts=n.timeouts,
            failures=n.failures,
            write_timeouts=n.write_timeouts,
            crc_errors=p.crc_errors,
            oversize_frames=p.oversize,
            discarded_bytes=p.discarded_bytes,
            stale_replies=n.stale_replies,
            bad_replies=n.bad_replies,
            last_rtt_s=n.last_rtt_s,
            max_rtt_s=n.max_rtt_s,
            max_overrun_s=n.max_overrun_s,
        )

    @property
    def fault(self) -> str | None:
        """The latched fault's message, or None."""
        with self._state_lock:
            return None if self._fault is None else self._fault[1]

    # -- requests ---------------------------------------------------------------------------------

    def _command(self, cmd: Command, payload: bytes, motion: _Motion) -> TorsoStatus:
        st = self._request(cmd, payload, motion)
        if st.result is not Result.OK:
            what = f"{cmd.name} {motion.target_m:.4f} m" if cmd is Command.MOVE_TO else cmd.name
            raise TorsoFault(f"torso controller rejected {what}: {st.result.description}")
        return st

    def _request(self, cmd: Command, payload: bytes = b"", motion: _Motion | None = None) -> TorsoStatus:
        """One transaction plus supervision; a link fault or a stall latches, stops and raises."""
        with self._io_lock:
            with self._state_lock:
                fault = self._fault
            if fault is not None and cmd is not Command.STOP:
                raise fault[0](f"torso fault latched: {fault[1]}; call reset() once the cause is fixed")
            try:
                st = self._transact_locked(cmd, payload, self._hw.retries + 1)
            except HardwareFault as e:
                raise self._latch_locked(type(e), str(e)) from e
            with self._state_lock:
                self._last = st
            if cmd is Command.STOP:
                self._motion = None
            elif motion is not None and st.result is Result.OK:
                motion.ref_t, motion.ref_pos = time.monotonic(), st.position_m
                self._motion = motion
            stall = self._supervise(st)
            if stall is not None:
                raise self._latch_locked(TorsoFault, stall)
            return st

    def _supervise(self, st: TorsoStatus) -> str | None:
        """Track progress of the motion in progress (io lock held); a message when it has failed."""
        m, f = self._motion, st.flags
        if m is None:
            return None
        target = "the lower limit (homing)" if m.kind == "home" else f"{m.target_m:.4f} m"
        if (m.kind == "move" and StatusFlag.AT_TARGET in f and StatusFlag.MOVING not in f) or (
            m.kind == "home" and StatusFlag.HOMED in f and StatusFlag.HOMING not in f
        ):
            self._motion = None
            return None
        if StatusFlag.WATCHDOG_STOP in f:
            return (
                f"torso controller's watchdog stopped the motion to {target}: no host frame for "
                f"{HOST_WATCHDOG_S:g} s ({_where(st)})"
            )
        if not f & (StatusFlag.MOVING | StatusFlag.HOMING):
            return f"torso controller stopped short of {target} ({_where(st)}, flags {f!r})"
        now = time.monotonic()
        if abs(st.position_m - m.ref_pos) >= self._hw.stall_min_progress_m:
            m.ref_t, m.ref_pos = now, st.position_m
        elif now - m.ref_t >= self._hw.stall_timeout_s:
            return (
                f"torso stuck: commanded to {target} but moved "
                f"{abs(st.position_m - m.ref_pos) * 1000:.1f} mm in {now - m.ref_t:.2f} s "
                f"(less than {self._hw.stall_min_progress_m * 1000:.1f} mm; {_where(st)})"
            )
        return None

    def _latch_locked(self, kind: type[HardwareFault], message: str) -> HardwareFault:
        """Send STOP and latch a fault (io lock held, so no command slips in between); returns the
        exception to raise, whose message says whether the STOP was confirmed."""
        self._motion = None
        if self._stop_once_locked():
            message += "; torso stopped (STOP confirmed)"
        else:
            message += (
                "; STOP could not be confirmed (the controller's watchdog stops the motor after "
                f"{HOST_WATCHDOG_S:g} s without host frames)"
            )
        with self._state_lock:
            self._fault = (kind, message)
        log.error("torso on %s: %s", self.port, message)
        return kind(message)

    def _stop_once_locked(self) -> bool:
        """One STOP attempt, no retries (io lock held); True if the controller confirmed it."""
        try:
            st = self._transact_locked(Command.STOP, b"", 1)
        except HardwareFault:
            return False
        with self._state_lock:
            self._last = st
        return st.result is Result.OK

    def _transact_locked(self, cmd: Command, payload: bytes, attempts: int) -> TorsoStatus:
        """Send ``cmd`` and return the reply's status, retrying with the same seq (io lock held)."""
        if self._closed and cmd is not Command.STOP:
            raise SerialProtocolError(f"torso driver on {self.port} is closed")
        if self._serial is None:
            raise SerialProtocolError(f"torso port {self.port} is closed after a failure; call reset()")
        self._seq = (self._seq + 1) & 0xFF
        seq, frame, n, p = self._seq, encode_frame(self._seq, cmd, payload), self._n, self._parser
        crc0, junk0 = p.crc_errors, p.discarded_bytes
        n.requests += 1
        try:
            for attempt in range(attempts):
                n.attempts += 1
                n.retries += attempt > 0
                t0 = time.monotonic()
                try:
                    self._serial.write(frame)
                except serial.SerialTimeoutException:
                    # pyserial checks its write timeout after os.write has taken the frame, so a
                    # thread that lost the CPU mid-call gets "Write timeout" with the frame sent (a
                    # monitor's mission ended HARDWARE_FAULT so). Wait for the reply as usual: a line
                    # that really is stuck answers nothing and the retries run out.
                    n.write_timeouts += 1
                st = self._await_reply(seq, cmd.reply, t0 + self._hw.timeout_s)
                if st is not None:
                    n.last_rtt_s = time.monotonic() - t0
                    n.max_rtt_s = max(n.max_rtt_s, n.last_rtt_s)
                    return st
                n.timeouts += 1
        except (serial.SerialException, OSError) as e:
            n.failures += 1
            self._serial.close()
            self._serial = None
            raise SerialProtocolError(
                f"serial link to the torso controller on {self.port} failed during {cmd.name}: {e}"
            ) from e
        n.failures += 1
        raise SerialProtocolError(
            f"torso controller on {self.port}: no valid reply to {cmd.name} after {attempts} attempt(s) of "
            f"{self._hw.timeout_s * 1000:.0f} ms ({p.crc_errors - crc0} CRC error(s), "
            f"{p.discarded_bytes - junk0} garbage byte(s) meanwhile)"
        )

    def _await_reply(self, seq: int, reply_cmd: int, deadline: float) -> TorsoStatus | None:
        assert self._serial is not None
        while (remaining := deadline - time.monotonic()) > 0:
            self._serial.timeout = remaining
            st = self._match(
                self._parser.feed(self._serial.read(max(1, self._serial.in_waiting))), seq, reply_cmd
            )
            if st is not None:
                return st
        # Past the deadline, a reply already waiting in the port's buffer is still taken: the thread
        # may have got the CPU late (a starved host process), which says nothing about the controller.
        self._n.max_overrun_s = max(self._n.max_overrun_s, time.monotonic() - deadline)
        self._serial.timeout = 0
        st = self._match(self._parser.feed(self._serial.read(self._serial.in_waiting)), seq, reply_cmd)
        if st is not None:
            return st
        # Timed out with the line idle: a garbage start byte may be holding the reply back.
        return self._match(self._parser.flush(), seq, reply_cmd)

    def _match(self, frames: list[Frame], seq: int, reply_cmd: int) -> TorsoStatus | None:
        for frame in frames:
            if frame.seq != seq or frame.cmd != reply_cmd:
                self._n.stale_replies += 1
                continue
            try:
                return TorsoStatus.unpack(frame.payload)
            except FrameError:
                self._n.bad_replies += 1
        return None

    def _open(self) -> serial.SerialBase:
        try:
            port = serial.serial_for_url(
                self.port,
                baudrate=self._hw.baudrate,
                timeout=self._hw.timeout_s,
                write_timeout=self._hw.timeout_s,
                exclusive=True,
            )
            port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as e:
            raise SerialProtocolError(f"cannot open the torso port {self.port}: {e}") from e
        return port

    def _monitor_loop(self) -> None:
        while not self._stop_monitor.wait(self._hw.poll_period_s):
            with self._state_lock:
                if self._fault is not None:  # paused until reset(): the fault is already reported
                    continue
            try:
                self._request(Command.STATUS)
            except HardwareFault:
                continue  # latched; callers see it on their next call

    @staticmethod
    def _detail(st: TorsoStatus | None) -> dict[str, float]:
        if st is None:
            return {}
        return {
            "height_m": st.position_m,
            "velocity_mps": st.velocity_mps,
            "target_m": st.target_m,
            "homed": float(StatusFlag.HOMED in st.flags),
            "flags": float(int(st.flags)),
        }
