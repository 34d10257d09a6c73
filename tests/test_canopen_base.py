"""CanopenBase against two CiA 402 drive emulators on a private virtual CAN bus.

Protocol level: every frame the driver sends is decoded by the emulator (which implements the device
side of CiA 301/402 independently) and must decode cleanly; the configuration written by SDO and the
PDO contents are checked value by value. Then motion, limits, odometry, the watchdog, the e-stop and
each fault path, with stop latencies measured at the emulated devices.
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import can
import canopen
import pytest

from hardware import cia402
from hardware.canopen_base import CONTROL_PERIOD_S, CanopenBase
from hardware.errors import BusError, DriveFault, EStopActive, HeartbeatLost
from hardware.interfaces import DriveState
from sim.emulators.cia402 import Cia402DriveEmulator, wheel_drive_emulators
from sim.emulators.cia402 import DriveState as EmuState
from sim.emulators.host import EmulatorHost


@dataclass
class Rig:
    base: CanopenBase
    left: Cia402DriveEmulator
    right: Cia402DriveEmulator
    host: EmulatorHost
    channel: str
    truth: list[tuple[float, float, float]]  # (t, v, omega) of base_link from the emulated wheels


def _channel() -> str:
    return f"test-{uuid.uuid4().hex}"


@contextmanager
def make_rig(robot_cfg) -> Iterator[Rig]:
    """Two drive emulators on a fresh virtual bus, their host (200 Hz), and a CanopenBase on it."""
    channel = _channel()
    left, right = wheel_drive_emulators(robot_cfg, channel)
    truth: list[tuple[float, float, float]] = []
    r, b = robot_cfg.base.wheel_radius_m, robot_cfg.base.track_width_m

    def on_tick(dt: float) -> None:
        wl, wr = left.wheel_velocity, right.wheel_velocity
        truth.append((time.monotonic(), r * (wl + wr) / 2, r * (wr - wl) / b))

    host = EmulatorHost([left, right], on_tick=on_tick).start()
    try:
        base = CanopenBase(robot_cfg, can_interface="virtual", can_channel=channel)
        try:
            yield Rig(base, left, right, host, channel, truth)
        finally:
            base.close()
    finally:
        host.stop()
        left.close()
        right.close()


@pytest.fixture
def rig(robot_cfg) -> Iterator[Rig]:
    with make_rig(robot_cfg) as r:
        yield r


def _drive(base: CanopenBase, v: float, omega: float, seconds: float) -> float:
    """Command (v, omega) at 50 Hz for ``seconds``; returns the time of the last command."""
    end = time.monotonic() + seconds
    while True:
        base.command(v, omega)
        t = time.monotonic()
        if t >= end:
            return t
        time.sleep(0.02)


def _until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


def _sdo_writes(emu: Cia402DriveEmulator) -> dict[tuple[int, int], list[int]]:
    """Every SDO download the drive decoded: (index, sub) -> the little-endian values, in order."""
    out: dict[tuple[int, int], list[int]] = {}
    for f in emu.rx_frames():
        if f.service == "sdo" and f.decoded.get("ccs") == "download":
            key = (f.decoded["index"], f.decoded["sub"])
            out.setdefault(key, []).append(int.from_bytes(bytes.fromhex(f.decoded["data"]), "little"))
    return out


def _assert_clean(*emus: Cia402DriveEmulator) -> None:
    for emu in emus:
        assert emu.protocol_errors == [], f"{emu.name}: frames the drive could not decode"
        assert emu.sdo_aborts == [], f"{emu.name}: SDO requests the drive refused"


# --- protocol ---------------------------------------------------------------------------------------
def test_enable_configures_each_drive_as_documented(rig, robot_cfg):
    base = rig.base
    base.enable()
    assert base.status().state is DriveState.READY
    hw = robot_cfg.hardware.base
    for emu in (rig.left, rig.right):
        assert emu.state is EmuState.OPERATION_ENABLED and emu.nmt_state == "OPERATIONAL"
        nmt = [f.decoded["command"] for f in emu.rx_frames() if f.service == "nmt"]
        assert nmt == ["reset communication", "start"]
        w = {k: v[-1] for k, v in _sdo_writes(emu).items()}
        assert w[(0x6060, 0)] == 3  # profile velocity
        assert w[(0x60FF, 0)] == 0
        assert w[(0x1017, 0)] == hw.heartbeat_period_ms
        assert w[(0x607F, 0)] == base.max_wheel_counts
        assert w[(0x6083, 0)] == w[(0x6084, 0)] == base.profile_accel_counts
        assert w[(0x6085, 0)] == base.quick_stop_decel_counts
        assert w[(0x605A, 0)] == 6  # quick stop ramp, then hold
        assert w[(0x605E, 0)] == 2  # a fault reaction brakes on the quick-stop ramp too
        nid = emu.node_id
        assert w[(0x1400, 1)] == 0x200 + nid and w[(0x1400, 5)] == base.rpdo_deadline_ms
        assert [w[(0x1600, s)] for s in (1, 2)] == [0x6040_0010, 0x60FF_0020] and w[(0x1600, 0)] == 2
        assert [w[(0x1A00, s)] for s in (1, 2)] == [0x6041_0010, 0x606C_0020] and w[(0x1A00, 0)] == 2
        assert w[(0x1A01, 1)] == 0x6064_0020 and w[(0x1801, 2)] == 1  # positions on every SYNC
        assert w[(0x1801, 1)] == 0x280 + nid and w[(0x1401, 1)] & (1 << 31)  # RPDO2 left disabled
    assert base.identities()["left"]["device_name"] == "LEGS CiA 402 wheel drive emulator"
    assert base.startup_s is not None and base.startup_s < 1.0
    assert base.sdo_transfers > 30 and len(base.pdo_round_trips) >= 6
    _assert_clean(rig.left, rig.right)


def test_rpdo_targets_follow_the_kinematics_and_polarity(rig, robot_cfg):
    base = rig.base
    base.enable()
    v, omega = 0.2, 0.5
    _drive(base, v, omega, 1.0)  # long enough to finish the ramp
    wl, wr = base.kinematics.wheel_rates(v, omega)
    cpr = robot_cfg.hardware.base.encoder_counts_per_rev
    expected = {"left": math.trunc(wl * cpr / (2 * math.pi)), "right": -math.trunc(wr * cpr / (2 * math.pi))}
    for emu in (rig.left, rig.right):
        rpdos = [f.decoded for f in emu.rx_frames() if f.service == "rpdo1"]
        assert rpdos[-1] == {"0x6040": 0x0F, "0x60FF": expected[emu.name]}
        assert emu.target_velocity == expected[emu.name]
        # Physical wheel: positive = robot forward on both sides (mirrored motors).
        assert emu.wheel_velocity == pytest.approx((wl if emu.name == "left" else wr), rel=1e-3)
    syncs = [f for f in rig.left.rx_frames() if f.service == "sync"]
    assert len(syncs) > 40  # one per control cycle
    _assert_clean(rig.left, rig.right)


def test_odometry_matches_the_emulated_wheels(rig):
    base = rig.base
    base.enable()
    _drive(base, 0.3, 0.8, 1.5)
    base.stop()
    assert _until(lambda: rig.left.standstill_at and rig.right.standstill_at, 3.0)
    time.sleep(0.05)
    # Truth: the exact arc of the emulators' wheel angles (no slip in the emulator).
    r, b = base.kinematics.wheel_radius, base.kinematics.track_width
    dl, dr = rig.left.wheel_position * r, rig.right.wheel_position * r
    yaw = (dr - dl) / b
    odo = base.odometry()
    assert odo.yaw == pytest.approx(yaw, abs=2e-3)
    chord = (dl + dr) / 2 * (2 * math.sin(yaw / 2) / yaw)  # arc length -> chord of a constant-curvature path
    assert math.hypot(odo.x, odo.y) == pytest.approx(chord, abs=0.02)
    assert odo.v == 0.0 and odo.omega == 0.0


def test_limits_hold_at_the_wheels_even_for_excessive_commands(rig, robot_cfg):
    base = rig.base
    base.enable()
    _drive(base, 5.0, 0.0, 2.0)
    _drive(base, -5.0, 20.0, 1.5)
    lim = robot_cfg.base
    assert max(abs(v) for _, v, _ in rig.truth) == pytest.approx(lim.max_linear_velocity, rel=1e-3)
    check_limits(rig, robot_cfg)
    assert base.status().detail["clamped_commands"] > 0


def commanded_body_velocities(rig: Rig) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Pairs of consecutive-cycle (v, omega) setpoints the drives were told, as decoded by the
    emulators: each cycle is a SYNC (identified by its bus timestamp) and the RPDO1 that follows it,
    converted through the emulated mounting to physical wheel rates."""
    per_side = []
    for emu in (rig.left, rig.right):
        cycles: dict[float, int] = {}
        sync: float | None = None
        for f in emu.rx_frames():
            if f.service == "sync":
                sync = f.stamp
            elif f.service == "rpdo1" and sync is not None and f.decoded["0x6040"] == 0x0F:
                cycles[sync] = f.decoded["0x60FF"] * emu.mount_sign
        per_side.append(cycles)
    enc, kin = rig.base.encoder, rig.base.kinematics
    stamps = sorted(set(per_side[0]) & set(per_side[1]))
    body = {
        t: kin.body_velocity(enc.counts_to_rad(per_side[0][t]), enc.counts_to_rad(per_side[1][t]))
        for t in stamps
    }
    # Consecutive cycles only: a halt or a reset in between restarts the ramp from rest.
    syncs = sorted({f.stamp for f in rig.left.rx_frames() if f.service == "sync"})
    following = dict(zip(syncs, syncs[1:], strict=False))
    return [(body[t], body[following[t]]) for t in stamps if following.get(t) in body]


def check_limits(rig: Rig, robot_cfg) -> dict[str, float]:
    """Assert the limits at the drives; returns the measured maxima.

    - Velocity of the emulated wheels' motion: within the limits. The one allowance: two drives never
      begin a stop at exactly the same instant, and while one brakes and the other not yet, the turn
      rate grows by (quick-stop deceleration x skew) / track; a skew of one control period is allowed.
    - Commanded setpoints, cycle to cycle: within the acceleration limits (plus one count of
      quantisation), so the driver never asks for more than robot.yaml allows.
    - Each wheel's actual acceleration: within the drive's profile acceleration, the bound that holds
      even when late frames make a drive catch up with its setpoints.
    """
    lim = robot_cfg.base
    v_max = max(abs(v) for _, v, _ in rig.truth)
    w_max = max(abs(w) for _, _, w in rig.truth)
    kin = rig.base.kinematics
    stop_skew = rig.base.limits.safe_wheel_deceleration(kin) * kin.wheel_radius * CONTROL_PERIOD_S
    assert v_max <= lim.max_linear_velocity + 1e-6
    assert w_max <= lim.max_angular_velocity + stop_skew / kin.track_width + 1e-6
    pairs = commanded_body_velocities(rig)
    assert len(pairs) > 10
    q = rig.base.encoder.counts_to_rad(1) * rig.base.kinematics.wheel_radius  # one count/s at the rim
    dv = max(abs(b[0] - a[0]) for a, b in pairs)
    dw = max(abs(b[1] - a[1]) for a, b in pairs)
    assert dv <= lim.max_linear_acceleration * CONTROL_PERIOD_S + 2 * q
    assert dw <= lim.max_angular_acceleration * CONTROL_PERIOD_S + 4 * q / rig.base.kinematics.track_width
    wheel_accel = rig.base.encoder.counts_to_rad(rig.base.profile_accel_counts)
    for emu in (rig.left, rig.right):
        assert emu.max_observed_acceleration <= rig.base.profile_accel_counts * (1 + 1e-9)
    a_win, alpha_win = _max_accelerations(rig.truth, window=0.1)
    return {
        "max_v": v_max,
        "max_omega": w_max,
        "max_setpoint_accel": dv / CONTROL_PERIOD_S,
        "max_setpoint_alpha": dw / CONTROL_PERIOD_S,
        "max_accel_100ms": a_win,
        "max_alpha_100ms": alpha_win,
        "wheel_accel_bound": wheel_accel,
    }


def _max_accelerations(truth: list[tuple[float, float, float]], window: float) -> tuple[float, float]:
    """Largest |dv/dt|, |domega/dt| of the emulated base over spans of at least ``window`` seconds."""
    a = alpha = 0.0
    j = 0
    for i in range(len(truth)):
        while j < i and truth[i][0] - truth[j + 1][0] >= window:
            j += 1
        span = truth[i][0] - truth[j][0]
        if span >= window:
            a = max(a, abs(truth[i][1] - truth[j][1]) / span)
            alpha = max(alpha, abs(truth[i][2] - truth[j][2]) / span)
    return a, alpha


# --- watchdog and e-stop ----------------------------------------------------------------------------
def test_watchdog_ramps_down_after_the_command_timeout(rig, robot_cfg):
    base = rig.base
    base.enable()
    t_last = _drive(base, 0.3, 0.0, 0.8)
    cruise = rig.left.target_velocity
    assert _until(lambda: abs(rig.left.target_velocity) < abs(cruise), 1.0)
    rpdos = [f for f in rig.left.rx_frames() if f.service == "rpdo1" and f.t > t_last]
    first_lower = next(f.t for f in rpdos if abs(f.decoded["0x60FF"]) < abs(cruise))
    timeout = robot_cfg.base.command_timeout_s
    # Never before the timeout; after it within a few cycles (85 ms late once, on a loaded 2-core CI
    # run: the latency itself is a benchmark figure, README "Watchdog stop after the last command").
    assert timeout < first_lower - t_last < timeout + 15 * CONTROL_PERIOD_S
    assert _until(lambda: base.status().state is DriveState.READY, 2.0)  # stopped, not faulted
    assert rig.left.standstill_at is not None and base.status().detail["watchdog_trips"] == 1
    base.command(0.1, 0.0)  # no fault: commands are accepted again at once


def test_estop_is_latched_until_reset_estop(rig):
    base = rig.base
    base.enable()
    _drive(base, 0.5, 0.0, 1.0)
    t0 = time.monotonic()
    base.estop()
    assert _until(lambda: rig.left.state is EmuState.QUICK_STOP_ACTIVE, 0.1)
    assert _until(lambda: rig.right.state is EmuState.QUICK_STOP_ACTIVE, 0.1)
    assert max(rig.left.motion_stop_at, rig.right.motion_stop_at) - t0 < 2 * CONTROL_PERIOD_S
    with pytest.raises(EStopActive):
        base.command(0.1, 0.0)
    with pytest.raises(EStopActive):
        base.reset()  # the e-stop is released first, then faults
    assert base.status().state is DriveState.ESTOP
    assert _until(lambda: rig.left.standstill_at and rig.right.standstill_at, 3.0)
    time.sleep(0.3)  # the latch holds with no commands and no timeout
    with pytest.raises(EStopActive):
        base.command(0.1, 0.0)
    base.reset_estop()
    assert base.status().state is DriveState.READY
    _drive(base, 0.2, 0.0, 0.3)
    assert rig.left.wheel_velocity > 0
    states = [s for t, s in rig.left.state_log if t >= t0]
    assert states == [EmuState.QUICK_STOP_ACTIVE, EmuState.OPERATION_ENABLED]  # held, then released
    _assert_clean(rig.left, rig.right)


# --- faults -----------------------------------------------------------------------------------------
FAULT_CASES = [
    ("drive_fault", "left", DriveFault, "0x2310"),
    ("heartbeat_lost", "right", HeartbeatLost, "no heartbeat"),
    ("bus_error", "left", BusError, "error frames"),
    ("corrupt_frames", "right", BusError, "malformed TPDO"),
]


@pytest.mark.parametrize(("fault", "side", "exc", "text"), FAULT_CASES)
def test_each_fault_stops_both_drives_and_needs_reset(rig, robot_cfg, fault, side, exc, text):
    base = rig.base
    base.enable()
    _drive(base, 0.4, 0.0, 0.8)
    emu = getattr(rig, side)
    t_inject = time.monotonic()
    emu.inject_fault(fault)
    onset = t_inject
    if fault == "heartbeat_lost":  # detectable only once the heartbeat is overdue
        onset = emu.last_heartbeat_at + robot_cfg.hardware.base.heartbeat_timeout_ms / 1000
    assert _until(lambda: base.status().state is DriveState.FAULT, 1.0)
    with pytest.raises(exc, match=text):
        base.command(0.1, 0.0)
    # Both drives stop (quick stop from the driver, or their own RPDO deadline) within the timeout.
    assert _until(lambda: rig.left.motion_stop_at and rig.right.motion_stop_at, 1.0)
    latency = max(rig.left.motion_stop_at, rig.right.motion_stop_at) - onset
    assert latency < robot_cfg.base.command_timeout_s
    assert abs(rig.left.motion_stop_at - rig.right.motion_stop_at) < 2 * CONTROL_PERIOD_S  # together
    assert _until(lambda: rig.left.standstill_at and rig.right.standstill_at, base.stop_bound_s)
    emu.clear_faults()
    time.sleep(0.1)
    with pytest.raises(exc):  # clearing the cause does not clear the latch
        base.command(0.1, 0.0)
    base.reset()
    assert base.status().state is DriveState.READY
    _drive(base, 0.2, 0.0, 0.4)
    assert rig.left.wheel_velocity > 0 and rig.right.wheel_velocity > 0
    for e in (rig.left, rig.right):  # the driver's own frames stayed valid through it all
        assert e.protocol_errors == []


def test_a_drive_cut_off_while_turning_at_the_limit_does_not_make_the_robot_swerve(rig, robot_cfg):
    """At (v_max, omega_max) the right wheel runs ~12x faster than the left. If the right drive goes
    bus-off and the left one braked at once, the turn rate would grow past omega_max until the right
    drive's own deadline stops it; the driver holds the left wheel until then, so both brake together."""
    base = rig.base
    base.enable()
    lim = robot_cfg.base
    _drive(base, lim.max_linear_velocity, lim.max_angular_velocity, 2.0)
    n = len(rig.truth)
    rig.right.inject_fault("bus_error")
    assert _until(lambda: rig.left.standstill_at and rig.right.standstill_at, base.stop_bound_s)
    assert isinstance(base.safety.fault, BusError)
    assert abs(rig.left.motion_stop_at - rig.right.motion_stop_at) < 2 * CONTROL_PERIOD_S
    figures = check_limits(rig, robot_cfg)
    assert max(abs(w) for _, _, w in rig.truth[n:]) <= figures["max_omega"]
    rig.right.clear_faults()
    base.reset()
    assert base.status().state is DriveState.READY


def test_enable_refuses_a_drive_that_is_already_in_fault(rig):
    rig.left.inject_fault("drive_fault")
    with pytest.raises(DriveFault, match="left drive .* FAULT: 0x2310.*reset"):
        rig.base.enable()
    assert rig.base.status().state is DriveState.FAULT
    with pytest.raises(DriveFault, match="stayed in fault after FAULT_RESET"):
        rig.base.reset()  # the cause is still present: the drive refuses the fault reset
    rig.left.clear_faults()
    rig.base.reset()
    assert rig.base.status().state is DriveState.READY
    assert rig.left.state is EmuState.OPERATION_ENABLED
    assert [code for _, code in rig.left.emcy_sent] == [0x2310, 0x0000]  # the fault, then its reset


def test_external_nmt_reset_is_a_drive_fault(rig):
    base = rig.base
    base.enable()
    _drive(base, 0.3, 0.0, 0.5)
    with can.Bus(interface="virtual", channel=rig.channel) as other:  # another master resets node 1
        other.send(can.Message(arbitration_id=0, data=[0x81, rig.left.node_id], is_extended_id=False))
    assert _until(lambda: base.status().state is DriveState.FAULT, 1.0)
    with pytest.raises(DriveFault):
        base.command(0.1, 0.0)
    assert _until(lambda: rig.right.motion_stop_at is not None, 0.1)


def test_send_failure_is_a_bus_error(rig, monkeypatch):
    base = rig.base
    base.enable()

    def broken(msg, timeout=None):
        raise can.CanOperationError("Transmit buffer full")

    monkeypatch.setattr(base._network.bus, "send", broken)
    assert _until(lambda: base.status().state is DriveState.FAULT, 0.5)
    with pytest.raises(BusError, match="Transmit buffer full"):
        base.command(0.1, 0.0)


def test_no_drive_on_the_bus_is_a_clear_bus_error(robot_cfg):
    with CanopenBase(robot_cfg, can_interface="virtual", can_channel=_channel()) as base:
        with pytest.raises(BusError, match=r"left drive \(node 1\) sent no boot-up"):
            base.enable()
        assert base.status().state is DriveState.FAULT


def test_unopenable_interface_is_a_bus_error(robot_cfg):
    with pytest.raises(BusError, match="cannot open CAN interface 'socketcan' channel 'nocan9'"):
        CanopenBase(robot_cfg, can_interface="socketcan", can_channel="nocan9")


def test_command_before_enable_and_after_close(rig):
    with pytest.raises(DriveFault, match="enable"):
        rig.base.command(0.1, 0.0)
    rig.base.enable()
    rig.base.close()
    rig.base.close()  # idempotent
    with pytest.raises(BusError, match="closed"):
        rig.base.command(0.1, 0.0)


def test_close_leaves_the_drives_powered_off_and_silent(rig):
    base = rig.base
    base.enable()
    _drive(base, 0.4, 0.0, 0.6)
    base.close()
    for emu in (rig.left, rig.right):
        # close() returns once the disable command is on the bus; the drive applies it on its own thread.
        assert _until(lambda e=emu: e.state is EmuState.SWITCH_ON_DISABLED, 0.2), emu.state
        assert emu.standstill_at is not None
        assert _until(lambda e=emu: e.nmt_state == "PRE-OPERATIONAL", 0.2)
    time.sleep(0.4)  # longer than the RPDO deadline: communication was reset, so no fault follows
    assert rig.left.state is EmuState.SWITCH_ON_DISABLED and rig.left.error_code == 0
    _assert_clean(rig.left, rig.right)


# --- the emulator's side of the protocol ------------------------------------------------------------
def test_emulator_sdo_server_refuses_invalid_requests():
    channel = _channel()
    with Cia402DriveEmulator(5, channel=channel, counts_per_rev=16384) as emu:
        net = canopen.Network()
        net.connect(interface="virtual", channel=channel)
        try:
            node = net.add_node(5, cia402.drive_object_dictionary())
            with pytest.raises(canopen.SdoAbortedError, match="0x06090030"):
                node.sdo[cia402.MODES_OF_OPERATION].raw = 1  # profile position: not supported
            with pytest.raises(canopen.SdoAbortedError, match="0x06010002"):
                node.sdo[cia402.STATUSWORD].raw = 0  # read-only
            with pytest.raises(canopen.SdoAbortedError, match="0x06020000"):
                node.sdo.download(0x2000, 0, b"\x01")  # no such object
            with pytest.raises(canopen.SdoAbortedError, match="0x08000022"):
                node.sdo[cia402.TPDO_MAP][1].raw = 0x6064_0020  # mapping while TPDO1 is valid
            assert node.sdo[cia402.DEVICE_TYPE].raw & 0xFFFF == 402
        finally:
            net.disconnect()
        assert emu.protocol_errors == []


def test_emulator_rejects_unknown_fault_names():
    with Cia402DriveEmulator(6, channel=_channel(), counts_per_rev=16384) as emu:
        with pytest.raises(ValueError, match="valid faults are .*bus_error"):
            emu.inject_fault("gremlins")
