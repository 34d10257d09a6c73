"""The differential base on two CiA 402 wheel drives over CANopen (python-can + ``canopen``).

Start-up (:meth:`CanopenBase.enable`), per drive: NMT reset communication and the boot-up message;
SDO checks (device type CiA 402, profile velocity supported) and configuration (profile velocity
mode, max profile velocity, profile acceleration/deceleration, quick-stop deceleration and option,
heartbeat producer time, PDO mapping); NMT start; then the CiA 402 state machine over RPDO1
(shutdown -> switch on -> enable operation, or fault reset first when :meth:`reset` asks for it).

Cyclic traffic (:data:`CONTROL_PERIOD_S`): the control thread sends RPDO1 (controlword, target
velocity in counts/s) to each drive every cycle; each drive sends TPDO1 (statusword, velocity actual)
on every statusword change and every :data:`TPDO_PERIOD_MS`, TPDO2 (position actual) every
:data:`TPDO_PERIOD_MS`, and a heartbeat every ``heartbeat_period_ms``. RPDO1's event timer (deadline) is
``command_timeout_s`` less three control periods: a drive that hears no RPDO for that long (this process
hung, the cable is cut) faults and stops by itself, within ``command_timeout_s`` of the cut.

Safety, below every caller (:class:`hardware.safety.BaseSafety`): velocity and acceleration limits,
the command watchdog, the latched e-stop, and a fault latch. The control thread watches for faults
every cycle: statusword fault bit or EMCY, a drive leaving OPERATION ENABLED or OPERATIONAL,
heartbeat or TPDO older than ``heartbeat_timeout_ms``, malformed TPDOs, CAN error frames, bus-off,
send errors. The first fault is latched and raised (typed, from :mod:`hardware.errors`) by every later
:meth:`command`; all drives get a quick stop at once and every cycle after, until :meth:`reset`.

Units: the drives count at the wheel (``encoder_counts_per_rev``); ``left_polarity``/``right_polarity``
give the sign of each drive's counts for robot-forward motion. Quick stops decelerate each wheel at
:meth:`MotionLimits.safe_wheel_deceleration`, which keeps ``base_link`` within both acceleration
limits however the two wheels' stops overlap.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import canopen
from canopen.emcy import EmcyError
from canopen.pdo import PdoMap
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hardware import cia402
from hardware.cia402 import Cia402State, Controlword, decode_state, describe_error
from hardware.config import RobotConfig
from hardware.diff_drive import DiffDriveKinematics, WheelEncoder, WheelOdometry
from hardware.errors import BusError, DriveFault, EStopActive, HardwareFault, HeartbeatLost
from hardware.interfaces import Base, DeviceStatus, DriveState, Odometry
from hardware.safety import BaseSafety, MotionLimits

log = logging.getLogger(__name__)

CONTROL_PERIOD_S = 0.01  # control thread: one RPDO per drive per cycle
TPDO_PERIOD_MS = 10  # TPDO event timer (ms)
TPDO_INHIBIT_100US = 10  # 1 ms between change-driven statusword TPDOs
BOOT_TIMEOUT_S = 1.0  # NMT reset communication -> boot-up message
STATE_TIMEOUT_S = 0.5  # one CiA 402 transition, and the first TPDO after NMT start
MALFORMED_TPDO_LIMIT = 3  # malformed TPDOs in a row from one drive -> BusError
ERROR_FRAME_LIMIT, ERROR_FRAME_WINDOW_S = 8, 0.1  # CAN error frames in the window -> BusError
CAN_ERR_BUSOFF = 0x040  # SocketCAN error class: the local controller went bus-off
NMT_OPERATIONAL = 0x05
_NMT_NAMES = {0x00: "boot-up", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
_TORQUE_STATES = (Cia402State.OPERATION_ENABLED, Cia402State.QUICK_STOP_ACTIVE)


@dataclass
class _Drive:
    """What the master knows of one drive; fields change under the base's lock."""

    side: str
    node_id: int
    polarity: int
    node: canopen.RemoteNode
    statusword: int | None = None
    velocity: int = 0  # counts/s as the drive reports them (before polarity)
    position: int | None = None  # counts, int32, before polarity
    status_at: float | None = None
    position_at: float | None = None
    heartbeat_at: float | None = None
    nmt: int | None = None
    started_at: float | None = None  # NMT start sent
    booted: threading.Event = field(default_factory=threading.Event)
    emcy: EmcyError | None = None
    malformed_run: int = 0
    malformed_total: int = 0
    malformed_last: str = ""
    pdo_active: bool = False  # OPERATIONAL and configured: the control thread may send RPDO1
    cw: int = Controlword.DISABLE_VOLTAGE  # controlword while a sequence owns the drive
    cw_sent: int | None = None
    target_sent: int = 0  # counts/s in the last RPDO1
    tx_count: int = 0
    identity: dict[str, int | str] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{self.side} drive (node {self.node_id})"

    @property
    def state(self) -> Cia402State | None:
        return None if self.statusword is None else decode_state(self.statusword)

    def fault_text(self) -> str:
        if self.emcy is not None and self.emcy.code:
            return describe_error(self.emcy.code)
        return "no EMCY received"


class _ErrorFrameListener(can.Listener):
    """Feeds CAN error frames (which ``canopen`` drops) to the base."""

    def __init__(self, sink: Callable[[can.Message], None]) -> None:
        self._sink = sink

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self._sink(msg)


class CanopenBase(Base):
    """Two CiA 402 drives in profile velocity mode as a differential :class:`Base`.

    ``can_interface``/``can_channel`` override robot.yaml's ``hardware.base`` (e.g. ``virtual`` and a
    per-test channel in simulation, ``socketcan``/``can0`` on the robot). Opening the bus happens here;
    no frame is sent before :meth:`enable`. Raises :class:`BusError` when the interface cannot be opened.
    """

    def __init__(self, cfg: RobotConfig, *, can_interface: str | None = None, can_channel: str | None = None):
        hw = cfg.hardware.base
        self.cfg = cfg
        self.interface = can_interface or hw.can_interface
        self.channel = can_channel or hw.can_channel
        self.kinematics = DiffDriveKinematics.from_config(cfg)
        self.encoder = WheelEncoder(hw.encoder_counts_per_rev)
        self.limits = MotionLimits.from_config(cfg)
        self.safety = BaseSafety(self.limits, cfg.base.command_timeout_s)
        self.odom = WheelOdometry(self.kinematics, self.encoder)
        self.heartbeat_timeout_s = hw.heartbeat_timeout_ms / 1000.0
        self.heartbeat_period_ms = hw.heartbeat_period_ms
        # RPDO1 deadline: a drive cut off from the master starts its own stop within command_timeout_s
        # of the cut (its last RPDO came at most a control period before it; two more are margin for
        # scheduling).
        self.rpdo_deadline_ms = int(round((cfg.base.command_timeout_s - 3 * CONTROL_PERIOD_S) * 1000))
        if self.rpdo_deadline_ms <= 0:
            raise ValueError(
                f"base.command_timeout_s ({cfg.base.command_timeout_s}) must exceed three control periods "
                f"({3 * CONTROL_PERIOD_S} s)"
            )
        # Drive-side profile, in counts: the ramps a drive applies when the master's setpoints jump.
        enc, kin = self.encoder, self.kinematics
        self.max_wheel_counts = int(math.ceil(enc.rad_to_counts(self.limits.max_wheel_rate(kin))))
        self.profile_accel_counts = int(math.ceil(enc.rad_to_counts(self.limits.max_wheel_acceleration(kin))))
        self.quick_stop_decel_counts = int(enc.rad_to_counts(self.limits.safe_wheel_deceleration(kin)))
        # The longest a quick stop from full speed takes, plus margin.
        self.stop_bound_s = self.max_wheel_counts / self.quick_stop_decel_counts + 0.5

        self._lock = threading.RLock()
        self._cv = threading.Condition(self._lock)
        self._tx_lock = threading.Lock()  # held by the control thread for a whole cycle's frames
        self._wake = threading.Event()
        self._stop_loop = threading.Event()
        self._loop_thread: threading.Thread | None = None
        self._enabled = False  # all drives OPERATION ENABLED, setpoints flow
        self._sequencing = False  # a start-up / reset sequence owns the controlwords
        self._monitoring = False  # fault checks active
        self._closed = False
        self._estops = 0  # e-stop generation: a sequence aborts when it changes
        self._odom_stamp = 0.0
        self._sync_at: float | None = None  # when the last SYNC went out (positions are sampled then)
        self._setpoints_sent_at = 0.0  # the last cycle that sent motion setpoints
        self._hold_until = -math.inf  # after a cut-off fault: hold the setpoints until then
        self._setpoint = (0.0, 0.0)
        self._error_frames: deque[float] = deque(maxlen=256)
        self._error_frames_total = 0
        self._bus_off_seen = False
        self.cycles = 0
        self.late_cycles = 0
        self.max_cycle_gap_s = 0.0
        self.sdo_transfers = 0
        self.startup_s: float | None = None
        self.pdo_round_trips: deque[float] = deque(maxlen=256)  # controlword sent -> statusword seen (s)

        self._network = canopen.Network()
        self._network.listeners.append(_ErrorFrameListener(self._on_error_frame))
        try:
            self._network.connect(interface=self.interface, channel=self.channel, bitrate=hw.bitrate)
        except (can.CanError, OSError, ValueError) as e:
            raise BusError(
                f"cannot open CAN interface {self.interface!r} channel {self.channel!r}: {e}"
            ) from e
        self.drives = [
            self._add_drive("left", hw.left_node_id, hw.left_polarity),
            self._add_drive("right", hw.right_node_id, hw.right_polarity),
        ]

    def _add_drive(self, side: str, node_id: int, polarity: int) -> _Drive:
        node = canopen.RemoteNode(node_id, cia402.drive_object_dictionary())
        self._network.add_node(node)
        drive = _Drive(side, node_id, polarity, node)
        node.nmt.add_heartbeat_callback(lambda state: self._on_heartbeat(drive, state))
        node.emcy.add_callback(lambda entry: self._on_emcy(drive, entry))
        node.tpdo[1].add_callback(lambda pdo: self._on_tpdo(drive, 1, pdo))
        node.tpdo[2].add_callback(lambda pdo: self._on_tpdo(drive, 2, pdo))
        return drive

    # --- receive callbacks (CAN notifier thread) ------------------------------------------------------
    def _on_heartbeat(self, drive: _Drive, state: int) -> None:
        with self._lock:
            drive.heartbeat_at = time.monotonic()
            drive.nmt = state
            if state == 0x00:
                drive.booted.set()

    def _on_emcy(self, drive: _Drive, entry: EmcyError) -> None:
        with self._lock:
            drive.emcy = entry
        log.info("%s EMCY %s", drive.label, describe_error(entry.code))

    def _on_tpdo(self, drive: _Drive, k: int, pdo: PdoMap) -> None:
        now = time.monotonic()
        with self._cv:
            expected = pdo.length // 8
            if len(pdo.data) != expected:
                drive.malformed_run += 1
                drive.malformed_total += 1
                drive.malformed_last = f"TPDO{k} of {len(pdo.data)} bytes, mapping has {expected}"
                return
            drive.malformed_run = 0
            if k == 1:
                sw = int(pdo[cia402.STATUSWORD].raw)
                if drive.statusword is None or decode_state(sw) is not decode_state(drive.statusword):
                    self._wake.set()  # a state change (a fault, above all) is handled now, not next cycle
                drive.statusword = sw
                drive.velocity = int(pdo[cia402.VELOCITY_ACTUAL].raw)
                drive.status_at = now
                self._cv.notify_all()
            else:
                drive.position = int(pdo[cia402.POSITION_ACTUAL].raw)
                drive.position_at = now

    def _on_error_frame(self, msg: can.Message) -> None:
        with self._lock:
            self._error_frames.append(time.monotonic())
            self._error_frames_total += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self._bus_off_seen = True
        self._wake.set()

    # --- Base API -------------------------------------------------------------------------------------
    def enable(self) -> None:
        """Configure both drives and bring them to OPERATION ENABLED. A drive already in FAULT raises
        :class:`DriveFault` (clear it with :meth:`reset`); no answer raises :class:`BusError`."""
        with self._lock:
            self._check_open()
            if self._enabled and not self.safety.halted:
                return
            self.safety.check_motion_allowed()
            self._start_loop()
        self._bring_up(fault_reset=False)

    def command(self, v: float, omega: float) -> None:
        self._check_open()
        self.safety.check_motion_allowed()
        if not self._enabled:
            raise DriveFault("the drives are not enabled: call enable() first")
        self.safety.command(v, omega)

    def stop(self) -> None:
        self.safety.stop()

    def estop(self) -> None:
        with self._lock:
            self._estops += 1
            self.safety.estop("estop() called")
        self._wake.set()  # the quick stop goes out now, not at the next cycle

    def reset_estop(self) -> None:
        """Release the e-stop. The drives come back enabled and stopped, unless a fault is latched too
        (then they stay stopped until :meth:`reset`)."""
        self._check_open()
        if not self.safety.estop_latch.active:
            return
        if self.safety.fault is not None or not self._enabled:
            self.safety.reset_estop()
            return
        self._wait_standstill()
        generation = self._estops
        self._run_sequence(fault_reset=False, generation=generation, release_estop=True)

    def reset(self) -> None:
        """Clear a latched fault: wait for the wheels to stop, then re-initialise both drives (NMT reset
        communication, SDO configuration, fault reset, enable). The e-stop must be released first."""
        self._check_open()
        self.safety.estop_latch.check()
        with self._lock:
            if self.safety.fault is None and self._enabled:
                return
            self._start_loop()
        self._wait_standstill(only_fresh=True)
        self._bring_up(fault_reset=True)

    def odometry(self) -> Odometry:
        with self._lock:
            left, right = self._wheel_rates()
            v, omega = self.kinematics.body_velocity(left, right)
            return Odometry(self._odom_stamp, self.odom.x, self.odom.y, self.odom.yaw, v, omega)

    def status(self) -> DeviceStatus:
        with self._lock:
            left, right = self._wheel_rates()
            detail = {
                "left_wheel_rad_s": left,
                "right_wheel_rad_s": right,
                "v_setpoint": self._setpoint[0],
                "omega_setpoint": self._setpoint[1],
                "watchdog_trips": float(self.safety.watchdog_trips),
                "clamped_commands": float(self.safety.clamped_commands),
                "malformed_tpdos": float(sum(d.malformed_total for d in self.drives)),
                "error_frames": float(self._error_frames_total),
                "late_cycles": float(self.late_cycles),
                "max_cycle_gap_s": self.max_cycle_gap_s,
            }
            for d in self.drives:
                if d.statusword is not None:
                    detail[f"{d.side}_statusword"] = float(d.statusword)
            if self.safety.estop_latch.active:
                also = f"; fault latched too: {self.safety.fault}" if self.safety.fault is not None else ""
                return DeviceStatus(
                    DriveState.ESTOP, f"e-stop latched ({self.safety.estop_latch.reason}){also}", detail
                )
            if self.safety.fault is not None:
                return DeviceStatus(DriveState.FAULT, str(self.safety.fault), detail)
            if not self._enabled:
                return DeviceStatus(DriveState.DISABLED, None, detail)
            moving = self._setpoint != (0.0, 0.0) or not self._standstill()
            return DeviceStatus(DriveState.MOVING if moving else DriveState.READY, None, detail)

    def close(self) -> None:
        """Ramp to zero, power the drives off (disable voltage), reset their communication (PDOs and
        heartbeat off), stop the control thread and release the bus. Never raises; problems are logged."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            if self._loop_thread is not None:
                if self._enabled and not self.safety.halted:
                    self.safety.stop()
                    self._wait(lambda: self._setpoint == (0.0, 0.0) and self._standstill(), self.stop_bound_s)
                else:
                    self._wait_standstill(only_fresh=True, raise_on_timeout=False)
                with self._lock:
                    self._monitoring = False
                    self._enabled = False
                    self._sequencing = True
                    for d in self.drives:
                        d.cw = Controlword.DISABLE_VOLTAGE
                self._wait_sent([d for d in self.drives if d.pdo_active])
                self._stop_thread()
                for d in self.drives:
                    if d.pdo_active:
                        d.node.nmt.send_command(0x82)  # reset communication: PDOs, deadline, heartbeat off
        except (HardwareFault, can.CanError, RuntimeError) as e:
            log.warning("CanopenBase.close: %s", e)
        finally:
            self._stop_thread()
            try:
                self._network.disconnect()
            except (can.CanError, OSError, RuntimeError) as e:
                log.warning("CanopenBase.close: disconnect: %s", e)

    def __enter__(self) -> CanopenBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- diagnostics ----------------------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def fault_detected_at(self) -> float | None:
        """``time.monotonic()`` when the latched fault was detected; None when none is latched."""
        return self.safety.fault_at

    def identities(self) -> dict[str, dict[str, int | str]]:
        """Per side: device name, vendor id, product code, revision read at start-up."""
        return {d.side: dict(d.identity) for d in self.drives}

    # --- start-up and sequences -----------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BusError(f"the CAN bus {self.interface}/{self.channel} was closed")

    def _bring_up(self, *, fault_reset: bool) -> None:
        t0 = time.monotonic()
        generation = self._estops
        try:
            with self._lock:
                self._monitoring = False
                self._enabled = False
                self._sequencing = True
                self._bus_off_seen = False  # a recovered controller starts clean; the bring-up re-checks
                self._error_frames.clear()
                self._hold_until = -math.inf
                for d in self.drives:
                    d.cw = Controlword.DISABLE_VOLTAGE  # torque off before NMT reset (or the drive faults)
            self._wait_sent([d for d in self.drives if d.pdo_active])
            with self._tx_lock, self._lock:  # after this no cycle sends RPDOs: none reaches a node in reset
                for d in self.drives:
                    d.pdo_active = False
                    d.booted.clear()
            for d in self.drives:  # reset both at once: neither waits out the other's RPDO deadline
                self._nmt(d, 0x82)
            for d in self.drives:
                if not d.booted.wait(BOOT_TIMEOUT_S):
                    raise BusError(
                        f"{d.label} sent no boot-up within {BOOT_TIMEOUT_S:.1f} s of NMT reset "
                        f"communication: is it powered and on {self.interface}/{self.channel}?"
                    )
            for d in self.drives:
                self._configure(d)
            for d in self.drives:
                self._start(d)
            with self._lock:
                self.odom.reanchor()
            self.startup_s = time.monotonic() - t0
        except HardwareFault as e:
            with self._lock:
                self._sequencing = False
                self.safety.clear_fault()
                self.safety.latch_fault(e)
            raise
        self._run_sequence(fault_reset=fault_reset, generation=generation, release_estop=False)

    def _run_sequence(self, *, fault_reset: bool, generation: int, release_estop: bool) -> None:
        """Drive every drive to OPERATION ENABLED over RPDO1, then hand over to the setpoint loop."""
        try:
            with self._lock:
                for d in self.drives:  # hold what the loop sent so far until the sequence speaks
                    if not self._sequencing:
                        d.cw = Controlword.QUICK_STOP if self.safety.halted else Controlword.ENABLE_OPERATION
                self._sequencing = True
                self._enabled = False
            for d in self.drives:
                self._enable_operation(d, fault_reset, generation)
            with self._lock:
                if self._estops != generation:
                    raise EStopActive("e-stop pressed while the drives were being enabled")
                self.safety.clear_fault()
                if release_estop:
                    self.safety.reset_estop()
                self.safety.limiter.reset()
                self._setpoint = (0.0, 0.0)
                self._enabled = True
                self._monitoring = True
                self._sequencing = False
        except HardwareFault as e:
            with self._lock:
                self._sequencing = False
                self._monitoring = True
                if not isinstance(e, EStopActive):
                    self.safety.clear_fault()
                    self.safety.latch_fault(e)
            raise

    def _nmt(self, d: _Drive, command: int) -> None:
        try:
            d.node.nmt.send_command(command)
        except can.CanError as e:
            raise BusError(f"CAN send of NMT 0x{command:02X} to {d.label} failed: {e}") from e

    def _sdo(self, d: _Drive, what: str, fn: Callable[[], object]) -> object:
        """Run one SDO transaction, turning ``canopen``'s errors into typed faults that name the object."""
        try:
            result = fn()
        except SdoAbortedError as e:
            raise DriveFault(f"{d.label} rejected {what}: {e}") from e
        except SdoCommunicationError as e:
            raise BusError(f"{d.label}: no SDO answer for {what}: {e}") from e
        except can.CanError as e:
            raise BusError(f"{d.label}: CAN send failed for {what}: {e}") from e
        self.sdo_transfers += 1
        return result

    def _read(self, d: _Drive, index: int, sub: int | None = None) -> int | str:
        var = d.node.sdo[index] if sub is None else d.node.sdo[index][sub]
        what = f"read of 0x{index:04X}" + (f":{sub}" if sub is not None else "")
        return self._sdo(d, what, lambda: var.raw)

    def _write(self, d: _Drive, index: int, value: int) -> None:
        var = d.node.sdo[index]
        self._sdo(d, f"0x{index:04X} ({var.od.name}) = {value}", lambda: setattr(var, "raw", value))

    def _configure(self, d: _Drive) -> None:
        """SDO configuration in PRE-OPERATIONAL (see the module docstring and docs/hardware.md)."""
        device_type = int(self._read(d, cia402.DEVICE_TYPE))
        if device_type & 0xFFFF != cia402.CIA402_PROFILE:
            raise DriveFault(f"{d.label} is not a CiA 402 drive (device type 0x{device_type:08X})")
        if not int(self._read(d, cia402.SUPPORTED_DRIVE_MODES)) & cia402.SUPPORTED_MODE_PV:
            raise DriveFault(f"{d.label} does not support profile velocity mode (0x6502)")
        d.identity = {
            "device_name": str(self._read(d, cia402.DEVICE_NAME)),
            "vendor_id": int(self._read(d, cia402.IDENTITY, 1)),
            "product_code": int(self._read(d, cia402.IDENTITY, 2)),
            "revision": int(self._read(d, cia402.IDENTITY, 3)),
        }
        for index, value in (
            (cia402.TARGET_VELOCITY, 0),
            (cia402.MODES_OF_OPERATION, cia402.PROFILE_VELOCITY_MODE),
            (cia402.MAX_PROFILE_VELOCITY, self.max_wheel_counts),
            (cia402.PROFILE_ACCELERATION, self.profile_accel_counts),
            (cia402.PROFILE_DECELERATION, self.profile_accel_counts),
            (cia402.QUICK_STOP_DECELERATION, self.quick_stop_decel_counts),
            (cia402.QUICK_STOP_OPTION_CODE, cia402.QUICK_STOP_RAMP_AND_HOLD),
            (cia402.FAULT_REACTION_OPTION_CODE, cia402.FAULT_REACTION_QUICK_STOP_RAMP),
            (cia402.PRODUCER_HEARTBEAT_TIME, self.heartbeat_period_ms),
        ):
            self._write(d, index, value)
        node = d.node
        rpdo1 = [cia402.CONTROLWORD, cia402.TARGET_VELOCITY]
        self._map_pdo(d, node.rpdo[1], rpdo1, 0x200, event_timer=self.rpdo_deadline_ms)
        tpdo1 = [cia402.STATUSWORD, cia402.VELOCITY_ACTUAL]
        self._map_pdo(d, node.tpdo[1], tpdo1, 0x180, event_timer=TPDO_PERIOD_MS, inhibit=TPDO_INHIBIT_100US)
        # Positions on every SYNC: both wheels sampled at one instant, so odometry sees no skew.
        self._map_pdo(d, node.tpdo[2], [cia402.POSITION_ACTUAL], 0x280, trans_type=1)
        self._map_pdo(d, node.rpdo[2], [], 0x300)
        display = int(self._read(d, cia402.MODES_OF_OPERATION_DISPLAY))
        if display != cia402.PROFILE_VELOCITY_MODE:
            raise DriveFault(f"{d.label} runs mode {display}, not profile velocity mode (3)")

    def _map_pdo(
        self,
        d: _Drive,
        pdo: PdoMap,
        objects: list[int],
        cob_base: int,
        *,
        trans_type: int = 255,
        event_timer: int | None = None,
        inhibit: int | None = None,
    ) -> None:
        """Map ``objects`` into ``pdo`` (empty: disable it). Transmission type 255: event-driven,
        1..240: on every n-th SYNC. ``event_timer`` in ms, ``inhibit`` in 100 us."""
        pdo.clear()
        for index in objects:
            pdo.add_variable(index)
        pdo.cob_id = cob_base + d.node_id
        pdo.enabled = bool(objects)
        pdo.trans_type = trans_type if objects else None
        pdo.event_timer = event_timer
        pdo.inhibit_time = inhibit
        self._sdo(d, f"{pdo.name} mapping", pdo.save)

    def _start(self, d: _Drive) -> None:
        """NMT start, then wait for the first TPDO1 (the drive's statusword)."""
        with self._lock:
            d.statusword = None
            d.status_at = None
            d.position = None
            d.malformed_run = 0
            d.started_at = time.monotonic()
            d.heartbeat_at = d.started_at
        self._nmt(d, 0x01)
        if not self._wait(lambda: d.statusword is not None, STATE_TIMEOUT_S):
            raise BusError(f"{d.label} sent no TPDO1 within {STATE_TIMEOUT_S:.1f} s of NMT start")
        with self._lock:
            d.pdo_active = True

    def _enable_operation(self, d: _Drive, fault_reset: bool, generation: int) -> None:
        """Walk the CiA 402 state machine of ``d`` to OPERATION ENABLED (bounded number of steps)."""
        for _ in range(8):
            if self._estops != generation:
                raise EStopActive("e-stop pressed while the drives were being enabled")
            with self._lock:
                state, sw = d.state, d.statusword or 0
            if state is Cia402State.OPERATION_ENABLED:
                return
            if state in (Cia402State.FAULT_REACTION_ACTIVE, Cia402State.NOT_READY_TO_SWITCH_ON, None):
                # Transient states: the drive moves on by itself (a fault reaction ends at standstill).
                if not self._wait(lambda s=state: d.state is not s, self.stop_bound_s):
                    raise DriveFault(f"{d.label} stuck in {state} (statusword 0x{sw:04X})")
                continue
            if state is Cia402State.FAULT:
                if not fault_reset:
                    raise DriveFault(f"{d.label} is in FAULT: {d.fault_text()}; call reset() to clear it")
                self._set_cw(d, Controlword.DISABLE_VOLTAGE)
                self._wait_sent([d])
                command = Controlword.FAULT_RESET
            else:
                command = cia402.NEXT_COMMAND_TO_ENABLE[state]
            t0 = time.monotonic()
            self._set_cw(d, command)
            if not self._wait(lambda s=state: d.state is not s, STATE_TIMEOUT_S):
                with self._lock:
                    sw = d.statusword or 0
                detail = f": {d.fault_text()}" if state is Cia402State.FAULT else ""
                raise DriveFault(
                    f"{d.label} stayed in {state.value} after {command.name} (statusword 0x{sw:04X}){detail}"
                )
            self.pdo_round_trips.append(time.monotonic() - t0)
        raise DriveFault(f"{d.label} did not reach OPERATION ENABLED (now {d.state})")

    def _set_cw(self, d: _Drive, cw: int) -> None:
        with self._lock:
            d.cw = cw
        self._wake.set()

    def _wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        with self._cv:
            return self._cv.wait_for(predicate, timeout)

    def _wait_sent(self, drives: list[_Drive]) -> None:
        """Wait until each drive got at least one RPDO with its current controlword."""
        with self._lock:
            marks = [(d, d.tx_count) for d in drives]
        self._wake.set()
        if marks:
            self._wait(lambda: all(d.tx_count > n for d, n in marks), 5 * CONTROL_PERIOD_S)

    def _standstill(self) -> bool:
        return all(d.statusword is not None and d.statusword & cia402.SW_SPEED_ZERO for d in self.drives)

    def _wait_standstill(self, only_fresh: bool = False, raise_on_timeout: bool = True) -> None:
        """Wait until every drive reports speed zero (bit 12). ``only_fresh``: ignore drives whose
        statusword is stale (they cannot be observed; their RPDO deadline stops them)."""

        def stopped() -> bool:
            now = time.monotonic()
            for d in self.drives:
                fresh = d.status_at is not None and now - d.status_at < self.heartbeat_timeout_s
                if only_fresh and not fresh:
                    continue
                if not (d.statusword is not None and d.statusword & cia402.SW_SPEED_ZERO):
                    return False
            return True

        if not self._wait(stopped, self.stop_bound_s) and raise_on_timeout:
            raise DriveFault(f"the wheels did not come to rest within {self.stop_bound_s:.1f} s")

    # --- control thread -------------------------------------------------------------------------------
    def _start_loop(self) -> None:
        if self._loop_thread is None or not self._loop_thread.is_alive():
            self._stop_loop.clear()
            self._loop_thread = threading.Thread(target=self._loop, name="canopen-base", daemon=True)
            self._loop_thread.start()

    def _stop_thread(self) -> None:
        self._stop_loop.set()
        self._wake.set()
        thread = self._loop_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)

    def _loop(self) -> None:
        last = time.monotonic()
        deadline = last + CONTROL_PERIOD_S
        while not self._stop_loop.is_set():
            wake_at = deadline if self._hold_until <= time.monotonic() else min(deadline, self._hold_until)
            self._wake.wait(max(0.0, wake_at - time.monotonic()))  # a hold ends on time, not at a cycle
            self._wake.clear()
            if self._stop_loop.is_set():
                break
            now = time.monotonic()
            gap, last = now - last, now
            try:
                self._cycle(now, min(gap, CONTROL_PERIOD_S))
            except Exception as e:  # noqa: BLE001 - a bug here must stop the robot, not kill the thread
                log.exception("control cycle failed")
                self._latch(BusError(f"control cycle failed: {e!r}"))
            self.cycles += 1
            if gap > 1.5 * CONTROL_PERIOD_S:
                self.late_cycles += 1
            self.max_cycle_gap_s = max(self.max_cycle_gap_s, gap)
            if now >= deadline:
                deadline += CONTROL_PERIOD_S
                if deadline <= now:  # fell behind: resynchronise instead of bursting
                    deadline = now + CONTROL_PERIOD_S

    def _cycle(self, now: float, dt: float) -> None:
        with self._tx_lock:  # one cycle's frames go out together, never interleaved with a reset
            self._cycle_locked(now, dt)

    def _cycle_locked(self, now: float, dt: float) -> None:
        with self._lock:
            if self._monitoring:
                found = self._detect_fault(now)
                if found is not None:
                    self._latch(*found)
            frames: list[tuple[_Drive, int, int]] = []
            active = [d for d in self.drives if d.pdo_active]
            if self._sequencing:
                frames = [(d, d.cw, 0) for d in active]
            elif self.safety.halted:
                if now < self._hold_until and not self.safety.estop_latch.active:
                    # A drive may be cut off: keep everyone on the last setpoint until its own RPDO
                    # deadline stops it, so that both quick stops start together (no swerve).
                    frames = [(d, Controlword.ENABLE_OPERATION, d.target_sent) for d in active]
                else:
                    frames = [(d, Controlword.QUICK_STOP, 0) for d in active]
                self._setpoint = (0.0, 0.0)
            elif self._enabled:
                self._setpoint = self.safety.next_setpoint(dt)
                rates = self.kinematics.wheel_rates(*self._setpoint)
                frames = [
                    (d, Controlword.ENABLE_OPERATION, self._counts(d, rate))
                    for d, rate in zip(self.drives, rates, strict=True)
                ]
                self._setpoints_sent_at = now
            self._integrate_odometry()
            sync = bool(active)
            if sync:
                self._sync_at = now
        if sync:
            try:
                self._network.sync.transmit()
            except can.CanError as e:
                self._latch(BusError(f"CAN send of SYNC failed: {e}"), cut_off=True)
        for d, cw, target in frames:
            self._transmit(d, cw, target)

    def _integrate_odometry(self) -> None:
        """Integrate the positions both drives sampled at the last SYNC (skip a cycle that lacks one:
        the counters are absolute, so the next pair carries the whole increment)."""
        left, right = self.drives
        sync_at = self._sync_at
        if sync_at is None or left.position is None or right.position is None:
            return
        if (left.position_at or 0.0) > sync_at and (right.position_at or 0.0) > sync_at:
            self.odom.update(left.polarity * left.position, right.polarity * right.position)
            self._odom_stamp = sync_at

    def _counts(self, d: _Drive, rate: float) -> int:
        # Truncate towards zero: quantisation never pushes a wheel past the commanded (limited) rate.
        counts = math.trunc(self.encoder.rad_to_counts(rate)) * d.polarity
        return max(-self.max_wheel_counts, min(self.max_wheel_counts, counts))

    def _transmit(self, d: _Drive, cw: int, target: int) -> None:
        rpdo = d.node.rpdo[1]
        try:
            rpdo[cia402.CONTROLWORD].raw = int(cw)
            rpdo[cia402.TARGET_VELOCITY].raw = target
            rpdo.transmit()
        except can.CanError as e:
            self._latch(BusError(f"CAN send of RPDO1 to {d.label} failed: {e}"), cut_off=True)
            return
        with self._cv:
            d.target_sent = target
            d.cw_sent = int(cw)
            d.tx_count += 1
            self._cv.notify_all()

    def _latch(self, fault: HardwareFault, cut_off: bool = False) -> None:
        """Latch ``fault``; the next cycle quick-stops every drive. ``cut_off``: a drive may no longer
        hear the master (bus errors, send failures); it stops by itself at its RPDO deadline, so the
        others are held on their setpoints until then and stopped with it (see :meth:`_cycle_locked`)."""
        with self._lock:
            was_driving = self._enabled and not self.safety.halted
            if not self.safety.latch_fault(fault):
                return
            if cut_off and was_driving:
                self._hold_until = self._setpoints_sent_at + self.rpdo_deadline_ms / 1000.0
        log.warning("base fault: %s", fault)
        self._wake.set()

    def _detect_fault(self, now: float) -> tuple[HardwareFault, bool] | None:
        """The first fault condition present now: (the exception to latch, whether a drive may be cut
        off the bus and so stop on its own RPDO deadline), or None when healthy."""
        timeout = self.heartbeat_timeout_s
        exc = self._network.notifier.exception if self._network.notifier is not None else None
        if exc is not None:
            return BusError(f"the CAN receive thread stopped: {exc!r}"), False
        if self._bus_off_seen:
            return BusError(f"the CAN controller on {self.interface}/{self.channel} reports bus-off"), True
        recent = sum(1 for t in self._error_frames if now - t <= ERROR_FRAME_WINDOW_S)
        if recent >= ERROR_FRAME_LIMIT:
            where = f"{self.interface}/{self.channel}"
            msg = f"{recent} CAN error frames within {ERROR_FRAME_WINDOW_S * 1000:.0f} ms on {where}"
            return BusError(f"{msg}: wiring, termination or a failing node"), True
        for d in self.drives:
            fault = self._drive_fault(d, now, timeout)
            if fault is not None:
                return fault, False
        return None

    def _drive_fault(self, d: _Drive, now: float, timeout: float) -> HardwareFault | None:
        if d.malformed_run >= MALFORMED_TPDO_LIMIT:
            return BusError(f"{d.label}: {d.malformed_run} malformed TPDOs in a row ({d.malformed_last})")
        if d.heartbeat_at is not None and now - d.heartbeat_at > timeout:
            return HeartbeatLost(
                f"{d.label}: no heartbeat for {(now - d.heartbeat_at) * 1000:.0f} ms "
                f"(timeout {timeout * 1000:.0f} ms)"
            )
        started, beat = d.started_at, d.heartbeat_at
        heard_since_start = started is not None and beat is not None and beat > started
        if heard_since_start and d.nmt is not None and d.nmt != NMT_OPERATIONAL:
            name = _NMT_NAMES.get(d.nmt, f"0x{d.nmt:02X}")
            return DriveFault(f"{d.label} reports NMT {name} instead of OPERATIONAL (reset or rebooted)")
        if d.status_at is None or now - d.status_at > timeout:
            age = "never" if d.status_at is None else f"for {(now - d.status_at) * 1000:.0f} ms"
            return BusError(f"{d.label}: no TPDO1 (statusword) {age} (timeout {timeout * 1000:.0f} ms)")
        sw = d.statusword or 0
        state = decode_state(sw)
        if sw & cia402.SW_FAULT or state in (Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE):
            return DriveFault(f"{d.label} reports a fault: {d.fault_text()} (statusword 0x{sw:04X})")
        if state is None:
            return DriveFault(f"{d.label} sent an invalid statusword 0x{sw:04X}")
        if self._enabled and not self.safety.halted and state is not Cia402State.OPERATION_ENABLED:
            return DriveFault(f"{d.label} left OPERATION ENABLED: now {state.value} (statusword 0x{sw:04X})")
        return None

    def _wheel_rates(self) -> tuple[float, float]:
        """Measured (left, right) wheel rates in rad/s, forward-positive."""
        left, right = self.drives
        return (
            self.encoder.counts_to_rad(left.polarity * left.velocity),
            self.encoder.counts_to_rad(right.polarity * right.velocity),
        )
