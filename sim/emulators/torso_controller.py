"""Emulator of the torso lift controller: the serial protocol of ``docs/torso_protocol.md`` on a pty.

``TorsoControllerEmulator(robot_cfg).port`` is the slave side of a pseudo-terminal; the driver opens it
like the real ``/dev/ttyUSB0``. A reader thread parses request frames and answers them at once;
:meth:`update` moves the carriage with the robot.yaml speed and acceleration limits (trapezoidal
profile) and runs the controller's host watchdog. Faults can be injected (:data:`FAULTS`).
"""

from __future__ import annotations

import math
import os
import random
import select
import threading
import time
import tty
from collections import Counter

from hardware.config import RobotConfig
from hardware.torso_protocol import (
    HOST_WATCHDOG_S,
    Command,
    Frame,
    FrameParser,
    Result,
    StatusFlag,
    TorsoStatus,
    decode_move_to,
    encode_frame,
    metres_to_um,
)

FAULTS = ("corrupt_frames", "disconnect", "stuck")
_EPS_M = 0.5e-6  # half the protocol's micrometre resolution
_IDLE_GAP_S = 0.02  # a silent line for this long ends any partial frame (see FrameParser.flush)


def profile_step(
    pos: float, vel: float, target: float, v_max: float, a_max: float, dt: float
) -> tuple[float, float, bool]:
    """One step of a time-optimal trapezoidal approach to ``target``: returns (pos, vel, arrived).

    Velocity is limited to ``v_max`` and changes by at most ``a_max * dt`` per step. The braking curve
    is the discrete one (the speed from which whole steps of ``a_max * dt`` less speed stop exactly at
    the target), so the carriage arrives at rest without a velocity jump; arrival snaps to the target.
    """
    err = target - pos
    if dt <= 0.0:
        return pos, vel, False
    if abs(err) <= _EPS_M and abs(vel) <= a_max * dt:
        return target, 0.0, True
    step_dv = a_max * dt
    v_brake = step_dv * (math.sqrt(0.25 + 2.0 * abs(err) / (step_dv * dt)) - 0.5)
    v_des = math.copysign(min(v_max, v_brake), err)
    v_new = vel + min(max(v_des - vel, -step_dv), step_dv)
    new_pos = pos + v_new * dt
    if (err > 0 and new_pos >= target) or (err < 0 and new_pos <= target):
        return target, 0.0, True
    return new_pos, v_new, False


class TorsoControllerEmulator:
    """The torso lift controller behind a pseudo-terminal.

    Physical state (read by the simulator): :attr:`height` (m, carriage height above its lower
    limit), :attr:`velocity` (m/s, up positive). ``initial_height`` is where the carriage is at power-on
    (default the lower limit); the controller is unhomed until it receives HOME.
    """

    def __init__(self, robot_cfg: RobotConfig, initial_height: float | None = None, seed: int = 0) -> None:
        t = robot_cfg.torso
        self.min_height, self.max_height = t.min_height_m, t.max_height_m
        self.max_velocity, self.max_acceleration = t.max_velocity, t.max_acceleration
        h0 = self.min_height if initial_height is None else float(initial_height)
        if not self.min_height <= h0 <= self.max_height:
            raise ValueError(
                f"initial_height {h0} m outside the torso travel [{self.min_height}, {self.max_height}] m"
            )
        self._lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._rng = random.Random(seed)
        self._height = h0
        self._velocity = 0.0
        self._encoder_offset = h0  # reported position = height - offset until homed
        self._homed = False
        self._mode = "idle"  # idle | move | home | stop
        self._target: float | None = None
        self._at_target = False
        self._watchdog_tripped = False
        self._silence_s = 0.0
        self._faults: set[str] = set()
        self._garble_next = 0
        self._drop_next = 0
        self._last_request: tuple[int, int, bytes] | None = None
        self._last_result = Result.OK
        # Diagnostics: valid frames parsed, commands acted on per command (retries answered from the
        # cache excluded), replies written, bytes lost (silent line or host not reading).
        self.frames_received = 0
        self.commands_executed: Counter[Command] = Counter()
        self.replies_sent = 0
        self.bytes_dropped = 0
        self.max_serve_gap_s = 0.0  # longest time between two serve-loop wake-ups (idle: ~_IDLE_GAP_S)

        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: a byte-transparent line
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._parser = FrameParser()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="torso-controller-emulator", daemon=True)
        self._thread.start()

    # -- physical state ---------------------------------------------------------------------------

    @property
    def height(self) -> float:
        with self._lock:
            return self._height

    @property
    def velocity(self) -> float:
        with self._lock:
            return self._velocity

    @property
    def moving(self) -> bool:
        """True while the controller drives the motor (a move, homing, or a stop's deceleration)."""
        with self._lock:
            return self._mode != "idle"

    @property
    def faults(self) -> frozenset[str]:
        with self._lock:
            return frozenset(self._faults)

    def update(self, dt: float) -> None:
        """Advance the carriage ``dt`` seconds and run the host watchdog."""
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt}")
        with self._lock:
            self._silence_s += dt
            if self._mode in ("move", "home") and self._silence_s > HOST_WATCHDOG_S:
                self._mode, self._target, self._watchdog_tripped = "stop", None, True
            if "stuck" in self._faults:  # motor powered, carriage does not move
                self._velocity = 0.0
                if self._mode == "stop":
                    self._mode = "idle"
                return
            if self._mode in ("move", "home"):
                assert self._target is not None
                self._height, self._velocity, arrived = profile_step(
                    self._height, self._velocity, self._target, self.max_velocity, self.max_acceleration, dt
                )
                if arrived:
                    if self._mode == "home":
                        self._homed, self._encoder_offset, self._target = True, 0.0, None
                    else:
                        self._at_target = True
                    self._mode = "idle"
            elif self._mode == "stop":
                v = self._velocity
                dv = min(abs(v), self.max_acceleration * dt)
                v_new = v - math.copysign(dv, v)
                self._height += 0.5 * (v + v_new) * dt
                self._velocity = v_new
                if v_new == 0.0:
                    self._mode = "idle"
            # The mechanical end stops bound the carriage whatever the profile does.
            if not self.min_height <= self._height <= self.max_height:
                self._height = min(max(self._height, self.min_height), self.max_height)
                self._velocity = 0.0

    # -- faults -----------------------------------------------------------------------------------

    def inject_fault(self, name: str) -> None:
        """Start a fault: "corrupt_frames" (every reply garbled and preceded by garbage bytes),
        "disconnect" (the line goes silent both ways; the host watchdog then stops the motor),
        "stuck" (the carriage stops moving while the controller still drives it)."""
        if name not in FAULTS:
            raise ValueError(f"unknown torso fault {name!r}; valid faults are {list(FAULTS)}")
        with self._lock:
            self._faults.add(name)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults.clear()
            self._garble_next = self._drop_next = 0

    def garble_next(self, n: int) -> None:
        """Corrupt the next ``n`` replies (one flipped bit each): exercises the driver's retries."""
        with self._lock:
            self._garble_next = int(n)

    def drop_next(self, n: int) -> None:
        """Lose the next ``n`` requests on the wire (no execution, no reply): exercises timeouts."""
        with self._lock:
            self._drop_next = int(n)

    def send_raw(self, data: bytes) -> None:
        """Put raw bytes on the controller-to-host line (line noise)."""
        self._write(data)

    def close(self) -> None:
        """Stop serving and close the pty (the driver then sees the device vanish)."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._thread.join(timeout=1.0)
        with self._write_lock:
            for fd in (self._master, self._slave):
                os.close(fd)

    def __enter__(self) -> TorsoControllerEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- protocol ---------------------------------------------------------------------------------

    def _serve(self) -> None:
        last = time.monotonic()
        while not self._closed.is_set():
            now = time.monotonic()
            self.max_serve_gap_s, last = max(self.max_serve_gap_s, now - last), now
            try:
                ready, _, _ = select.select([self._master], [], [], _IDLE_GAP_S)
                data = os.read(self._master, 4096) if ready else b""
            except BlockingIOError:
                continue
            except OSError:  # EIO while no one holds the slave open, or the pty was closed
                if self._closed.wait(0.01):
                    return
                continue
            with self._lock:
                silent = "disconnect" in self._faults
            if silent:  # the cable is cut: nothing arrives
                self._parser.reset()
                self.bytes_dropped += len(data)
            elif data:
                self._answer(self._parser.feed(data))
            else:  # idle line: release bytes held behind a garbage start byte
                self._answer(self._parser.flush())

    def _answer(self, frames: list[Frame]) -> None:
        for frame in frames:
            reply = self._handle(frame)
            if reply is not None:
                self._write(reply)

    def _handle(self, frame: Frame) -> bytes | None:
        with self._lock:
            self.frames_received += 1
            if self._drop_next > 0:
                self._drop_next -= 1
                return None
            self._silence_s = 0.0
            key = (frame.seq, frame.cmd, frame.payload)
            if key == self._last_request:  # a retry of a command already executed: answer, don't redo
                result = self._last_result
            else:
                result = self._execute(frame)
                self._last_request, self._last_result = key, result
            reply = encode_frame(frame.seq, frame.cmd | 0x80, self._status(result).pack())
            if "corrupt_frames" in self._faults:
                garbage = bytes(self._rng.randrange(256) for _ in range(self._rng.randint(1, 8)))
                reply = garbage + self._flip_bit(reply)
            elif self._garble_next > 0:
                self._garble_next -= 1
                reply = self._flip_bit(reply)
            self.replies_sent += 1
            return reply

    def _execute(self, frame: Frame) -> Result:
        """Apply one request (lock held); returns the result code of the reply."""
        try:
            cmd = Command(frame.cmd)
        except ValueError:
            return Result.UNKNOWN_COMMAND
        if len(frame.payload) != (4 if cmd is Command.MOVE_TO else 0):
            return Result.BAD_LENGTH
        self.commands_executed[cmd] += 1
        if cmd is Command.HOME:
            self._mode, self._target, self._homed = "home", self.min_height, False
            self._at_target = self._watchdog_tripped = False
        elif cmd is Command.MOVE_TO:
            target = decode_move_to(frame.payload)
            if not self._homed:
                return Result.NOT_HOMED
            lo, hi = metres_to_um(self.min_height), metres_to_um(self.max_height)
            if not lo <= metres_to_um(target) <= hi:
                return Result.OUT_OF_RANGE
            self._mode, self._target = "move", target
            self._at_target = self._watchdog_tripped = False
        elif cmd is Command.STOP:
            if self._mode != "idle":
                self._mode = "stop"
            self._target, self._at_target = None, False
        return Result.OK

    def _status(self, result: Result) -> TorsoStatus:
        flags = StatusFlag(0)
        if self._homed:
            flags |= StatusFlag.HOMED
        if self._mode in ("move", "stop"):
            flags |= StatusFlag.MOVING
        if self._mode == "home":
            flags |= StatusFlag.HOMING
        if self._at_target:
            flags |= StatusFlag.AT_TARGET
        if self._height <= self.min_height + _EPS_M:
            flags |= StatusFlag.LOWER_LIMIT
        if self._height >= self.max_height - _EPS_M:
            flags |= StatusFlag.UPPER_LIMIT
        if self._watchdog_tripped:
            flags |= StatusFlag.WATCHDOG_STOP
        pos = self._height - self._encoder_offset
        target = pos if self._target is None else self._target - self._encoder_offset
        return TorsoStatus(result, flags, pos, self._velocity, target)

    def _flip_bit(self, frame: bytes) -> bytes:
        """``frame`` with one bit flipped after the length byte (so the CRC check fails)."""
        out = bytearray(frame)
        i = self._rng.randrange(2, len(out))
        out[i] ^= 1 << self._rng.randrange(8)
        return bytes(out)

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            if self._closed.is_set():
                return
            try:
                written = os.write(self._master, data)
            except (BlockingIOError, OSError):
                written = 0  # host not reading: the bytes are lost, as on a real UART overrun
            self.bytes_dropped += len(data) - written
