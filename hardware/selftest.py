"""Hardware self-test: the real drivers, against the emulators (``sim=True``) or the robot.

Checks, in order (each a :class:`Check`: name, passed, detail, measured figures):

- ``base.enable``: start-up of both drives (NMT, SDO configuration, PDO mapping, CiA 402 enable);
  SDO start-up time and the controlword -> statusword round trip over RPDO1/TPDO1.
- ``base.square``: drive a square (side ``square_side`` m) closed on wheel odometry; the closure error,
  and in simulation the odometry error against the emulated wheels.
- ``base.watchdog``: stop commanding while moving; the time until the drives' setpoint falls.
- ``base.estop``: e-stop while moving; stop latency, time to rest, commands refused, release.
- ``base.fault.<name>`` (simulation only): each injected drive fault; detection and stop latency,
  the typed exception, recovery by ``reset()``.
- ``base.protocol`` (simulation only): every frame the driver sent decoded cleanly by the drives.
- ``torso.home``, ``torso.range`` (lower -> upper -> lower limit), ``torso.fault.<name>`` (simulation).

Latencies in simulation are measured at the emulated devices (when a drive stopped being driven),
on the robot from the driver's feedback. Whatever fails, everything is stopped and closed at the end.
The simulator is imported only for ``sim=True``: the robot path never loads ``sim``.
"""

from __future__ import annotations

import math
import statistics
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

from hardware.canopen_base import CanopenBase
from hardware.cia402 import Cia402State, decode_state
from hardware.config import RobotConfig
from hardware.diff_drive import WheelOdometry, wrap_angle
from hardware.errors import (
    BusError,
    DriveFault,
    EStopActive,
    HardwareFault,
    HeartbeatLost,
    SerialProtocolError,
    TorsoFault,
)
from hardware.gc_pauses import frozen_heap
from hardware.interfaces import DriveState
from hardware.serial_torso import SerialTorso

POLL_S = 0.002
COMMAND_PERIOD_S = 0.02  # 50 Hz, as a navigation stack would command
CRUISE_V = 0.3  # m/s for the watchdog, e-stop and fault checks
TURN_RATE = 1.0  # rad/s in the square's corners
BASE_FAULTS = {
    "drive_fault": DriveFault,
    "heartbeat_lost": HeartbeatLost,
    "bus_error": BusError,
    "corrupt_frames": BusError,
}
TORSO_FAULTS = {"stuck": TorsoFault, "disconnect": SerialProtocolError, "corrupt_frames": SerialProtocolError}


@dataclass
class Check:
    name: str
    passed: bool
    detail: str
    figures: dict[str, float | str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, "detail": self.detail, **self.figures}


class CheckFailed(Exception):
    """A check's expectation did not hold; the message says what was measured."""


def _wait_until(predicate: Callable[[], bool], timeout: float) -> float | None:
    """``time.monotonic()`` when ``predicate`` first held (polled every 2 ms), or None on timeout."""
    end = time.monotonic() + timeout
    while True:
        if predicate():
            return time.monotonic()
        if time.monotonic() > end:
            return None
        time.sleep(POLL_S)


def _ms(seconds: float | None) -> float | str:
    return "n/a" if seconds is None else round(seconds * 1000.0, 1)


class _Probe:
    """What the self-test can observe of the base: from the driver (robot) or the devices (sim)."""

    def __init__(self, base: CanopenBase) -> None:
        self.base = base

    def setpoint_speed(self) -> float:
        """|v| the drives are asked for (m/s)."""
        return abs(self.base.status().detail["v_setpoint"])

    def stopping(self) -> bool:
        """Every drive is being brought to rest: a zero setpoint, or each drive reports that it left
        OPERATION ENABLED (quick stop, fault reaction, fault)."""
        d = self.base.status().detail
        if not self.base.safety.halted:
            return d["v_setpoint"] == 0.0 and d["omega_setpoint"] == 0.0
        states = [decode_state(int(d.get(f"{side}_statusword", 0))) for side in ("left", "right")]
        return all(s is not Cia402State.OPERATION_ENABLED for s in states)

    def at_rest(self) -> bool:
        d = self.base.status().detail
        return d["left_wheel_rad_s"] == 0.0 and d["right_wheel_rad_s"] == 0.0

    def true_pose(self) -> tuple[float, float, float] | None:
        return None


class _SimProbe(_Probe):
    """Device-side observation: the emulated drives' own record of when they stopped being driven."""

    def __init__(self, base: CanopenBase, left: Any, right: Any) -> None:
        super().__init__(base)
        self.drives = (left, right)
        self._truth = WheelOdometry(base.kinematics, base.encoder)
        self._last = (left.wheel_position, right.wheel_position)

    def on_tick(self, dt: float) -> None:
        """Integrate the emulated wheels' true angles (float, 200 Hz): the simulated ground truth."""
        now = (self.drives[0].wheel_position, self.drives[1].wheel_position)
        self._truth.integrate(now[0] - self._last[0], now[1] - self._last[1])
        self._last = now

    def setpoint_speed(self) -> float:
        enc, kin = self.base.encoder, self.base.kinematics
        rates = [enc.counts_to_rad(d.target_velocity * d.mount_sign) for d in self.drives]
        return abs(kin.body_velocity(*rates)[0])

    def stopping(self) -> bool:
        return all(d.motion_stop_at is not None for d in self.drives)

    def stop_time(self) -> float | None:
        times = [d.motion_stop_at for d in self.drives]
        return None if None in times else max(times)

    def at_rest(self) -> bool:
        return all(d.standstill_at is not None for d in self.drives)

    def true_pose(self) -> tuple[float, float, float]:
        return self._truth.x, self._truth.y, self._truth.yaw


@dataclass
class _Rig:
    base: CanopenBase | None = None
    torso: SerialTorso | None = None
    probe: _Probe | None = None
    drive_emulators: dict[str, Any] = field(default_factory=dict)
    torso_emulator: Any = None
    emulator_host: Any = None  # sim only: sim.emulators.host.EmulatorHost
    open_errors: list[Check] = field(default_factory=list)


@contextmanager
def _sim_rig(cfg: RobotConfig, with_torso: bool) -> Iterator[_Rig]:
    from sim.emulators.cia402 import wheel_drive_emulators
    from sim.emulators.host import EmulatorHost
    from sim.emulators.torso_controller import TorsoControllerEmulator

    with ExitStack() as stack:
        channel = f"legs-selftest-{uuid.uuid4().hex[:12]}"
        left, right = wheel_drive_emulators(cfg, channel)
        stack.callback(right.close)
        stack.callback(left.close)
        emulators: list[Any] = [left, right]
        torso_emu = None
        if with_torso:
            torso_emu = TorsoControllerEmulator(cfg)
            stack.callback(torso_emu.close)
            emulators.append(torso_emu)
        rig = _Rig(drive_emulators={"left": left, "right": right}, torso_emulator=torso_emu)
        probe_box: list[_SimProbe] = []
        host = EmulatorHost(emulators, on_tick=lambda dt: probe_box and probe_box[0].on_tick(dt))
        host.start()
        stack.callback(host.stop)
        rig.emulator_host = host
        rig.base = CanopenBase(cfg, can_interface="virtual", can_channel=channel)
        stack.callback(rig.base.close)
        probe_box.append(_SimProbe(rig.base, left, right))
        rig.probe = probe_box[0]
        if torso_emu is not None:
            rig.torso = SerialTorso(cfg, port=torso_emu.port)
            stack.callback(rig.torso.close)
        yield rig


@contextmanager
def _robot_rig(
    cfg: RobotConfig,
    can_interface: str | None,
    can_channel: str | None,
    serial_port: str | None,
    with_torso: bool,
) -> Iterator[_Rig]:
    rig = _Rig()
    with ExitStack() as stack:
        try:
            rig.base = CanopenBase(cfg, can_interface=can_interface, can_channel=can_channel)
            stack.callback(rig.base.close)
            rig.probe = _Probe(rig.base)
        except HardwareFault as e:
            rig.open_errors.append(Check("base.open", False, str(e)))
        if with_torso:
            try:
                rig.torso = SerialTorso(cfg, port=serial_port)
                stack.callback(rig.torso.close)
            except HardwareFault as e:
                rig.open_errors.append(Check("torso.open", False, str(e)))
        yield rig


def run_selftest(
    cfg: RobotConfig,
    *,
    sim: bool,
    can_interface: str | None = None,
    can_channel: str | None = None,
    serial_port: str | None = None,
    square_side: float = 0.5,
    with_torso: bool = True,
    progress: Callable[[Check], None] | None = None,
) -> list[Check]:
    """Run the checks; returns them in order. Drivers, emulators and ports are closed on return."""
    if not square_side > 0:
        raise ValueError(f"square_side must be positive, got {square_side}")
    checks: list[Check] = []

    def record(check: Check) -> None:
        checks.append(check)
        if progress is not None:
            progress(check)

    rig_cm = (
        _sim_rig(cfg, with_torso)
        if sim
        else _robot_rig(cfg, can_interface, can_channel, serial_port, with_torso)
    )
    # The drivers' threads share this process (a CI run's drive-fault check failed on an RPDO timeout
    # of the other drive, the pause class frozen_heap explains).
    with rig_cm as rig, frozen_heap():
        for check in rig.open_errors:
            record(check)
        if rig.base is not None and rig.probe is not None:
            _base_checks(cfg, rig, square_side, sim, record)
        if rig.torso is not None:
            _torso_checks(cfg, rig, sim, record)
    return checks


def _run_sim_aware(
    rig: _Rig, name: str, fn: Callable[[], tuple[str, dict[str, float | str]]], recover: Callable[[], None]
) -> Check:
    """:func:`_run`; in simulation a check that fails while the emulator host stalled (the emulated
    devices froze with the VM or process, so they missed their own deadlines) is run once more, and
    its detail says so. On a robot, or without a stall, the first result stands."""
    host = rig.emulator_host
    stalls = host.stats.stalls if host is not None else 0
    check = _run(name, fn)
    if check.passed or host is None or host.stats.stalls == stalls:
        return check
    stalled = (
        f"{host.stats.stalls - stalls} emulator stall(s), the last {host.stats.last_stall_s * 1000:.0f} ms"
    )
    recover()
    again = _run(name, fn)
    return replace(
        again, detail=f"{again.detail} (second try: the first failed during {stalled}: {check.detail})"
    )


def _run(name: str, fn: Callable[[], tuple[str, dict[str, float | str]]]) -> Check:
    """One check: ``fn`` returns (detail, figures) or raises (CheckFailed, a HardwareFault, anything)."""
    try:
        detail, figures = fn()
        return Check(name, True, detail, figures)
    except CheckFailed as e:
        return Check(name, False, str(e))
    except Exception as e:  # noqa: BLE001 - a self-test reports every failure as a failed check
        return Check(name, False, f"{type(e).__name__}: {e}")


# --- base -------------------------------------------------------------------------------------------
def _base_checks(
    cfg: RobotConfig, rig: _Rig, side: float, sim: bool, record: Callable[[Check], None]
) -> None:
    base, probe = rig.base, rig.probe
    assert base is not None and probe is not None
    enable = _run("base.enable", lambda: _check_enable(base))
    record(enable)
    if not enable.passed:
        return
    checks: list[tuple[str, Callable[[], tuple[str, dict[str, float | str]]]]] = [
        ("base.square", lambda: _check_square(base, probe, side)),
        ("base.watchdog", lambda: _check_watchdog(cfg, base, probe)),
        ("base.estop", lambda: _check_estop(base, probe)),
    ]
    if sim:
        for fault in BASE_FAULTS:
            checks.append((f"base.fault.{fault}", lambda f=fault: _check_base_fault(cfg, rig, f)))
        checks.append(("base.protocol", lambda: _check_protocol(rig)))
    for name, fn in checks:
        record(_run_sim_aware(rig, name, fn, lambda: _recover_base(base)))
        _recover_base(base)


def _recover_base(base: CanopenBase) -> None:
    """Leave the base enabled and at rest for the next check (best effort: the next check reports)."""
    try:
        base.stop()
        if base.safety.estop_latch.active:
            base.reset_estop()
        if base.safety.fault is not None:
            base.reset()
    except HardwareFault:
        pass


def _cruise(base: CanopenBase, v: float, seconds: float) -> float:
    """Command (v, 0) at 50 Hz for ``seconds``; returns the time of the last command."""
    end = time.monotonic() + seconds
    while True:
        base.command(v, 0.0)
        t = time.monotonic()
        if t >= end:
            return t
        time.sleep(COMMAND_PERIOD_S)


def _check_enable(base: CanopenBase) -> tuple[str, dict[str, float | str]]:
    t0 = time.monotonic()
    try:
        base.enable()
        stale = ""
    except DriveFault as e:  # a fault left over from before the test: report it, then clear it
        stale = f"stale fault cleared by reset(): {e}; "
        base.reset()
    wall = time.monotonic() - t0
    rtt = list(base.pdo_round_trips)
    ident = base.identities()
    names = sorted({str(v.get("device_name", "?")) for v in ident.values()})
    return (
        f"{stale}both drives OPERATION ENABLED in profile velocity mode ({', '.join(names)})",
        {
            "enable_s": round(wall, 4),
            "sdo_startup_s": round(base.startup_s or 0.0, 4),
            "sdo_transfers": base.sdo_transfers,
            "pdo_round_trip_ms_median": _ms(statistics.median(rtt)) if rtt else "n/a",
            "pdo_round_trip_ms_max": _ms(max(rtt)) if rtt else "n/a",
        },
    )


def _wait_rest(base: CanopenBase, probe: _Probe) -> float:
    t = _wait_until(probe.at_rest, base.stop_bound_s)
    if t is None:
        raise CheckFailed(f"the wheels did not come to rest within {base.stop_bound_s:.1f} s")
    return t


def _check_square(base: CanopenBase, probe: _Probe, side: float) -> tuple[str, dict[str, float | str]]:
    """Drive ``side`` m, turn 90 deg left, four times, on odometry feedback with braking profiles."""
    lim = base.limits
    start = base.odometry()
    truth0 = probe.true_pose()
    t0 = time.monotonic()
    # Each side drives to a corner, and each corner turns to a heading, fixed relative to the start, so
    # an overshoot under a late command (a loaded machine) is corrected later, not summed.
    corner = (start.x, start.y)
    for k in range(4):
        heading = start.yaw + k * math.pi / 2
        corner = (corner[0] + side * math.cos(heading), corner[1] + side * math.sin(heading))
        _straight(base, corner, heading, CRUISE_V + 0.1, lim.max_accel)
        _turn_to(base, heading + math.pi / 2, TURN_RATE, lim.max_alpha)
    base.stop()
    _wait_rest(base, probe)
    end = base.odometry()
    # The odometry pose relative to the start, in the start frame.
    dx, dy = end.x - start.x, end.y - start.y
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    closure = math.hypot(c * dx + s * dy, -s * dx + c * dy)
    heading = abs(wrap_angle(end.yaw - start.yaw))
    figures: dict[str, float | str] = {
        "side_m": side,
        "duration_s": round(time.monotonic() - t0, 2),
        "odometry_closure_m": round(closure, 4),
        "odometry_heading_error_deg": round(math.degrees(heading), 2),
    }
    detail = (
        f"square of {side} m closed to {closure * 100:.1f} cm, {math.degrees(heading):.1f} deg on odometry"
    )
    truth1 = probe.true_pose()
    if truth0 is not None and truth1 is not None:
        # Odometry vs the emulated wheels: both as displacements from their own start.
        odo_rel = (end.x - start.x, end.y - start.y, wrap_angle(end.yaw - start.yaw))
        true_rel = (truth1[0] - truth0[0], truth1[1] - truth0[1], wrap_angle(truth1[2] - truth0[2]))
        err = math.hypot(odo_rel[0] - true_rel[0], odo_rel[1] - true_rel[1])
        yaw_err = abs(wrap_angle(odo_rel[2] - true_rel[2]))
        figures["odometry_vs_truth_m"] = round(err, 5)
        figures["odometry_vs_truth_deg"] = round(math.degrees(yaw_err), 3)
        detail += f"; odometry within {err * 1000:.2f} mm of the emulated wheels"
        if err > 0.01 or math.degrees(yaw_err) > 0.5:
            raise CheckFailed(f"odometry off the emulated wheels by {err * 1000:.1f} mm, {yaw_err:.4f} rad")
    if closure > 0.05 or math.degrees(heading) > 5.0:
        raise CheckFailed(f"square did not close: {closure * 100:.1f} cm, {math.degrees(heading):.1f} deg")
    return detail, figures


def _straight(
    base: CanopenBase, corner: tuple[float, float], yaw0: float, v_max: float, accel: float
) -> None:
    """Drive along heading ``yaw0`` until abeam of ``corner`` (odometry frame, m, rad), braking to stop there.

    Steers back onto the line through ``corner`` so a sideways offset left by the previous side closes.
    """
    c, s = math.cos(yaw0), math.sin(yaw0)
    o = base.odometry()
    dist = (corner[0] - o.x) * c + (corner[1] - o.y) * s
    deadline = time.monotonic() + 3 * abs(dist) / v_max + 5.0
    while time.monotonic() < deadline:
        o = base.odometry()
        remaining = (corner[0] - o.x) * c + (corner[1] - o.y) * s
        if remaining <= 0.002:
            break
        cross = -(o.x - corner[0]) * s + (o.y - corner[1]) * c  # left of the line, m
        v = min(v_max, math.sqrt(2 * 0.8 * accel * remaining) + 0.02)
        w = max(-0.5, min(0.5, 2.0 * wrap_angle(yaw0 - o.yaw) - 3.0 * cross))
        base.command(v, w)
        time.sleep(COMMAND_PERIOD_S)
    else:
        raise CheckFailed(f"driving {dist:.2f} m straight did not finish")
    base.command(0.0, 0.0)


def _turn_to(base: CanopenBase, target: float, w_max: float, alpha: float) -> None:
    """Turn in place to heading ``target`` (odometry frame, rad), braking so as to stop on it.

    The command is signed, so an overshoot (a late stop command) is turned back.
    """
    deadline = time.monotonic() + 3 * abs(wrap_angle(target - base.odometry().yaw)) / w_max + 5.0
    while time.monotonic() < deadline:
        error = wrap_angle(target - base.odometry().yaw)
        if abs(error) <= 0.003:
            break
        w = min(w_max, math.sqrt(2 * 0.8 * alpha * abs(error)) + 0.05)
        base.command(0.0, math.copysign(w, error))
        time.sleep(COMMAND_PERIOD_S)
    else:
        raise CheckFailed(f"turning to {math.degrees(target):.0f} deg did not finish")
    base.command(0.0, 0.0)


def _check_watchdog(cfg: RobotConfig, base: CanopenBase, probe: _Probe) -> tuple[str, dict[str, float | str]]:
    timeout = cfg.base.command_timeout_s
    trips = base.safety.watchdog_trips
    t_last = _cruise(base, CRUISE_V, 1.0)
    cruise = probe.setpoint_speed()
    t_drop = _wait_until(lambda: probe.setpoint_speed() < 0.98 * cruise, timeout + 1.0)
    if t_drop is None:
        raise CheckFailed(f"no stop within {timeout + 1.0:.2f} s after the last command")
    t_rest = _wait_rest(base, probe)
    trip = t_drop - t_last
    state = base.status().state
    figures: dict[str, float | str] = {
        "command_timeout_ms": _ms(timeout),
        "watchdog_stop_ms": _ms(trip),
        "time_to_rest_s": round(t_rest - t_last, 3),
    }
    if not timeout <= trip <= timeout + 0.05:
        raise CheckFailed(f"setpoint fell {trip * 1000:.0f} ms after the last command (timeout {timeout} s)")
    if state not in (DriveState.READY, DriveState.MOVING) or base.safety.watchdog_trips != trips + 1:
        raise CheckFailed(f"after the watchdog stop the base is {state.value}")
    return (
        f"ramp to zero began {trip * 1000:.0f} ms after the last command (timeout {timeout * 1000:.0f} ms)",
        figures,
    )


def _check_estop(base: CanopenBase, probe: _Probe) -> tuple[str, dict[str, float | str]]:
    _cruise(base, CRUISE_V, 0.8)
    t0 = time.monotonic()
    base.estop()
    t_stop = _wait_until(probe.stopping, 1.0)
    if t_stop is None:
        raise CheckFailed("the drives were still driven 1 s after estop()")
    try:
        base.command(CRUISE_V, 0.0)
        raise CheckFailed("a command was accepted while the e-stop was latched")
    except EStopActive:
        pass
    t_rest = _wait_rest(base, probe)
    time.sleep(0.3)  # the latch must hold by itself, past the command timeout
    if base.status().state is not DriveState.ESTOP:
        raise CheckFailed(f"e-stop did not stay latched: {base.status().state.value}")
    base.reset_estop()
    _cruise(base, 0.1, 0.3)
    base.stop()
    return (
        f"quick stop after {(t_stop - t0) * 1000:.1f} ms, at rest after {t_rest - t0:.2f} s; "
        "commands refused until reset_estop()",
        {"stop_latency_ms": _ms(t_stop - t0), "time_to_rest_s": round(t_rest - t0, 3)},
    )


def _check_base_fault(cfg: RobotConfig, rig: _Rig, fault: str) -> tuple[str, dict[str, float | str]]:
    base, probe = rig.base, rig.probe
    assert base is not None and isinstance(probe, _SimProbe)
    expected = BASE_FAULTS[fault]
    side = "left" if fault in ("drive_fault", "bus_error") else "right"
    emu = rig.drive_emulators[side]
    timeout = cfg.base.command_timeout_s
    _cruise(base, CRUISE_V, 0.8)
    injected = onset = time.monotonic()
    emu.inject_fault(fault)
    if fault == "heartbeat_lost":  # the fault exists once the heartbeat is overdue
        onset = emu.last_heartbeat_at + cfg.hardware.base.heartbeat_timeout_ms / 1000.0
    try:
        if _wait_until(lambda: base.status().state is DriveState.FAULT, 1.5) is None:
            raise CheckFailed(f"{fault} on the {side} drive was not detected within 1.5 s")
        stop_at = probe.stop_time() if _wait_until(probe.stopping, 1.0) is not None else None
        if stop_at is None:
            raise CheckFailed(f"a drive was still driven 1 s after {fault} was detected")
        latched = base.safety.fault
        try:
            base.command(0.1, 0.0)
            raise CheckFailed("a command was accepted with the fault latched")
        except HardwareFault as e:
            if not isinstance(e, expected):
                raise CheckFailed(f"{fault} surfaced as {type(e).__name__}: {e}") from e
        t_rest = _wait_rest(base, probe)
    finally:
        emu.clear_faults()
    detected_at = base.fault_detected_at or math.nan
    stopped = max(0.0, stop_at - onset)
    base.reset()
    _cruise(base, 0.1, 0.3)
    base.stop()
    figures: dict[str, float | str] = {
        "exception": type(latched).__name__,
        "inject_to_detect_ms": _ms(detected_at - injected),
        "detect_latency_ms": _ms(detected_at - onset),
        "stop_latency_ms": _ms(stopped),
        "time_to_rest_s": round(t_rest - onset, 3),
    }
    if stopped > timeout:
        raise CheckFailed(
            f"drives stopped {stopped * 1000:.0f} ms after {fault} (limit {timeout * 1000:.0f} ms)"
        )
    return f"{type(latched).__name__}: {latched}; stopped, then cleared by reset()", figures


def _check_protocol(rig: _Rig) -> tuple[str, dict[str, float | str]]:
    frames = errors = aborts = 0
    problems = []
    for side, emu in rig.drive_emulators.items():
        frames += len(emu.rx_log)
        errors += len(emu.protocol_errors)
        aborts += len(emu.sdo_aborts)
        problems += [f"{side}: {f.service} {f.data.hex()}: {f.error}" for f in emu.protocol_errors[:3]]
        problems += [f"{side}: SDO abort 0x{c:08X} on 0x{i:04X}:{s}" for i, s, c in emu.sdo_aborts[:3]]
    if problems:
        raise CheckFailed("; ".join(problems))
    return (
        f"{frames} frames to the drives, all decoded by the emulated devices",
        {"frames_decoded": frames, "protocol_errors": errors, "sdo_aborts": aborts},
    )


# --- torso ------------------------------------------------------------------------------------------
def _torso_checks(cfg: RobotConfig, rig: _Rig, sim: bool, record: Callable[[Check], None]) -> None:
    torso = rig.torso
    assert torso is not None
    home = _run("torso.home", lambda: _check_torso_home(torso))
    record(home)
    if not home.passed:
        return
    record(_run("torso.range", lambda: _check_torso_range(cfg, torso)))
    if sim:
        for fault in TORSO_FAULTS:
            record(_run(f"torso.fault.{fault}", lambda f=fault: _check_torso_fault(cfg, rig, f)))


def _check_torso_home(torso: SerialTorso) -> tuple[str, dict[str, float | str]]:
    t0 = time.monotonic()
    torso.home()
    return f"homed at {torso.height():.4f} m", {"home_s": round(time.monotonic() - t0, 3)}


def _check_torso_range(cfg: RobotConfig, torso: SerialTorso) -> tuple[str, dict[str, float | str]]:
    t = cfg.torso
    figures: dict[str, float | str] = {}
    for label, target in (("up", t.max_height_m), ("down", t.min_height_m)):
        t0 = time.monotonic()
        start = torso.height()
        torso.move_to(target)
        reached = torso.wait()
        took = time.monotonic() - t0
        dist = abs(target - start)
        ideal = dist / t.max_velocity + t.max_velocity / t.max_acceleration
        figures[f"{label}_s"] = round(took, 3)
        figures[f"{label}_error_mm"] = round(abs(reached - target) * 1000, 3)
        figures[f"{label}_mean_speed_m_s"] = round(dist / took, 4)
        if abs(reached - target) > 0.001:
            raise CheckFailed(f"moving {label} ended at {reached:.4f} m, target {target:.4f} m")
        if took > 1.25 * ideal + 0.3:
            raise CheckFailed(f"moving {label} took {took:.2f} s; the profile needs {ideal:.2f} s")
    return f"through the range {t.min_height_m}..{t.max_height_m} m and back", figures


def _check_torso_fault(cfg: RobotConfig, rig: _Rig, fault: str) -> tuple[str, dict[str, float | str]]:
    torso, emu = rig.torso, rig.torso_emulator
    assert torso is not None and emu is not None
    expected = TORSO_FAULTS[fault]
    torso.move_to(0.3 * cfg.torso.max_height_m + 0.7 * cfg.torso.min_height_m)
    _wait_until(lambda: emu.velocity > 0.5 * cfg.torso.max_velocity, 2.0)
    onset = time.monotonic()
    emu.inject_fault(fault)
    try:
        detected = _wait_until(lambda: torso.fault is not None, 3.0)
        if detected is None:
            raise CheckFailed(f"torso {fault} not detected within 3 s")
        at_rest = _wait_until(lambda: not emu.moving and emu.velocity == 0.0, 3.0)
        if at_rest is None:
            raise CheckFailed(f"the torso still moves 3 s after {fault}")
        try:
            torso.height()
            raise CheckFailed("the torso answered with the fault latched")
        except HardwareFault as e:
            if not isinstance(e, expected):
                raise CheckFailed(f"torso {fault} surfaced as {type(e).__name__}: {e}") from e
        message = torso.fault
    finally:
        emu.clear_faults()
    torso.reset()
    torso.move_to(cfg.torso.min_height_m)
    torso.wait()
    return (
        f"{expected.__name__}: {message}; stopped, cleared by reset()",
        {"detect_latency_ms": _ms(detected - onset), "time_to_rest_s": round(at_rest - onset, 3)},
    )
