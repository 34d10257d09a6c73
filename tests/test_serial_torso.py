"""The serial torso driver against the controller emulator on a real pseudo-terminal.

The emulator's dynamics run from a small local thread calling ``update(dt)`` with the measured wall
time, so speeds and latencies below are real-time figures.
"""

from __future__ import annotations

import math
import os
import random
import re
import threading
import time
import types
from collections.abc import Callable, Iterator

import pytest
import serial

from hardware.errors import SerialProtocolError, TorsoFault
from hardware.interfaces import DriveState
from hardware.serial_torso import SerialTorso
from hardware.torso_protocol import (
    HOST_WATCHDOG_S,
    SOF,
    Command,
    FrameParser,
    Result,
    TorsoStatus,
    encode_frame,
    move_to_payload,
)
from sim.emulators.torso_controller import TorsoControllerEmulator, profile_step


class _Dynamics:
    """Calls ``emu.update(dt)`` at about 200 Hz with the measured elapsed time."""

    def __init__(self, emu: TorsoControllerEmulator) -> None:
        self._emu, self._stop = emu, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(0.005):
            now = time.monotonic()
            self._emu.update(now - last)
            last = now

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def _until(cond: Callable[[], bool], timeout: float, step: float = 0.005) -> float:
    """Wait until ``cond()``; returns the time it took (fails the test after ``timeout`` s)."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"condition not met within {timeout} s")
        time.sleep(step)
    return time.monotonic() - t0


@pytest.fixture
def make_emu(robot_cfg) -> Iterator[Callable[..., TorsoControllerEmulator]]:
    made: list[tuple[TorsoControllerEmulator, _Dynamics]] = []

    def make(initial_height: float | None = None) -> TorsoControllerEmulator:
        emu = TorsoControllerEmulator(robot_cfg, initial_height=initial_height)
        made.append((emu, _Dynamics(emu)))
        return emu

    yield make
    for emu, dyn in made:
        dyn.stop()
        emu.close()


@pytest.fixture
def emu(make_emu) -> TorsoControllerEmulator:
    return make_emu()


@pytest.fixture
def torso(robot_cfg, emu) -> Iterator[SerialTorso]:
    t = SerialTorso(robot_cfg, emu.port)
    yield t
    t.close()


@pytest.fixture
def homed(torso) -> SerialTorso:
    torso.home()
    return torso


def _settled(emu: TorsoControllerEmulator) -> bool:
    return not emu.moving and emu.velocity == 0.0


# -- emulator on its own --------------------------------------------------------------------------


def test_profile_respects_speed_and_acceleration_limits_and_arrives_at_rest(robot_cfg):
    t = robot_cfg.torso
    dt, positions, arrived = 0.005, [0.0], False
    vel = 0.0
    while not arrived:
        pos, vel, arrived = profile_step(positions[-1], vel, 0.3, t.max_velocity, t.max_acceleration, dt)
        assert abs(vel) <= t.max_velocity
        positions.append(pos)
    assert (positions[-1], vel) == (0.3, 0.0)
    # Velocity and acceleration from the positions themselves: the carriage obeys the limits.
    v = [(b - a) / dt for a, b in zip(positions, positions[1:], strict=False)] + [0.0]
    assert max(v) <= t.max_velocity + 1e-12 and min(v) >= 0.0
    dv = [abs(b - a) for a, b in zip([0.0] + v, v, strict=False)]
    assert max(dv) <= t.max_acceleration * dt + 1e-9
    # Trapezoid: d / v + v / a = 3.0 + 0.2 s.
    took = (len(positions) - 1) * dt
    assert took == pytest.approx(0.3 / t.max_velocity + t.max_velocity / t.max_acceleration, abs=0.02)


def test_emulator_rejects_unknown_fault_names(emu):
    with pytest.raises(ValueError, match=r"unknown torso fault 'smoke'.*corrupt_frames.*disconnect.*stuck"):
        emu.inject_fault("smoke")


def test_emulator_speaks_the_protocol_on_the_pty(emu):
    """Raw frames: result codes, and a repeated request (same seq) answered without re-executing."""
    parser = FrameParser()
    with serial.Serial(emu.port, timeout=0.5) as line:

        def ask(seq: int, cmd: int, payload: bytes = b"") -> TorsoStatus:
            line.write(encode_frame(seq, cmd, payload))
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                for f in parser.feed(line.read(max(1, line.in_waiting))):
                    assert (f.seq, f.cmd) == (seq, cmd | 0x80)
                    return TorsoStatus.unpack(f.payload)
            pytest.fail("no reply")

        assert ask(1, 0x55).result is Result.UNKNOWN_COMMAND
        assert ask(2, Command.STATUS, b"\x00").result is Result.BAD_LENGTH
        assert ask(3, Command.MOVE_TO, move_to_payload(0.1)).result is Result.NOT_HOMED
        assert ask(4, Command.HOME).result is Result.OK
        _until(lambda: not emu.moving, 1.0)
        assert ask(5, Command.MOVE_TO, move_to_payload(0.5)).result is Result.OUT_OF_RANGE
        before = emu.commands_executed[Command.MOVE_TO]
        assert ask(9, Command.MOVE_TO, move_to_payload(0.01)).result is Result.OK
        assert ask(9, Command.MOVE_TO, move_to_payload(0.01)).result is Result.OK  # a retry
        assert emu.commands_executed[Command.MOVE_TO] == before + 1


# -- driver: opening, homing, motion ----------------------------------------------------------------


def test_default_port_comes_from_robot_yaml(robot_cfg):
    with pytest.raises(
        SerialProtocolError, match=f"cannot open the torso port {robot_cfg.hardware.torso.port}"
    ):
        SerialTorso(robot_cfg)


def test_silent_controller_fails_the_open_after_the_retries(robot_cfg, emu):
    emu.inject_fault("disconnect")
    hw = robot_cfg.hardware.torso
    t0 = time.monotonic()
    with pytest.raises(
        SerialProtocolError, match=rf"no valid reply to STATUS after {hw.retries + 1} attempt"
    ):
        SerialTorso(robot_cfg, emu.port)
    assert time.monotonic() - t0 == pytest.approx((hw.retries + 1) * hw.timeout_s, abs=0.1)


def test_home_from_an_unknown_position(robot_cfg, make_emu):
    emu = make_emu(initial_height=0.1)
    with SerialTorso(robot_cfg, emu.port) as torso:
        assert torso.status().state is DriveState.DISABLED
        with pytest.raises(TorsoFault, match="not homed"):
            torso.height()
        with pytest.raises(TorsoFault, match=r"rejected MOVE_TO 0\.2000 m: not homed"):
            torso.move_to(0.2)
        assert _settled(emu) and emu.height == 0.1
        t0 = time.monotonic()
        torso.home()
        took = time.monotonic() - t0
        assert torso.height() == 0.0 and emu.height == 0.0
        assert torso.status().state is DriveState.READY
    # 0.1 m at 0.1 m/s plus the 0.2 s acceleration ramp, plus at most a couple of status polls.
    assert 1.15 <= took <= 1.5


def test_moves_through_the_range_at_the_speed_limit(robot_cfg, emu, homed):
    t_cfg = robot_cfg.torso
    samples: list[tuple[float, float]] = []
    t0 = time.monotonic()
    homed.move_to(t_cfg.max_height_m)
    while homed.status().state is DriveState.MOVING:
        samples.append((time.monotonic() - t0, homed.height()))
        assert homed.status().detail["velocity_mps"] <= t_cfg.max_velocity
        time.sleep(0.01)
    up = time.monotonic() - t0
    assert homed.height() == t_cfg.max_height_m and emu.height == t_cfg.max_height_m
    # Speed on the cruise segment, least squares over the samples between 5 cm and 33 cm.
    cruise = [(t, h) for t, h in samples if 0.05 <= h <= 0.33]
    n = len(cruise)
    mt, mh = sum(t for t, _ in cruise) / n, sum(h for _, h in cruise) / n
    speed = sum((t - mt) * (h - mh) for t, h in cruise) / sum((t - mt) ** 2 for t, _ in cruise)
    assert speed == pytest.approx(t_cfg.max_velocity, rel=0.03)
    # The whole move takes d/v + v/a (4.06 s): a missing acceleration ramp would take 3.86 s.
    ramp = t_cfg.max_velocity / t_cfg.max_acceleration
    assert up == pytest.approx(t_cfg.max_height_m / t_cfg.max_velocity + ramp, abs=0.15)

    t0 = time.monotonic()
    homed.move_to(t_cfg.min_height_m)
    assert homed.wait() == t_cfg.min_height_m
    assert time.monotonic() - t0 == pytest.approx(up, abs=0.15)


@pytest.mark.parametrize("bad", [-0.001, 0.3861, 1.0, math.nan, math.inf])
def test_soft_limits_raise_and_send_nothing(robot_cfg, emu, homed, bad):
    sent = emu.commands_executed[Command.MOVE_TO]
    with pytest.raises(ValueError, match=r"soft limits \[0\.0, 0\.386\] m .*nothing was sent"):
        homed.move_to(bad)
    time.sleep(0.05)
    assert emu.commands_executed[Command.MOVE_TO] == sent and _settled(emu)


def test_stop_decelerates_at_the_limit(robot_cfg, emu, homed):
    homed.move_to(0.3)
    _until(lambda: emu.height > 0.05, 1.5)
    h_stop = homed.height()
    homed.stop()
    _until(lambda: _settled(emu), 0.5)
    t = robot_cfg.torso
    braking = t.max_velocity**2 / (2 * t.max_acceleration)  # 1 cm from 0.1 m/s at 0.5 m/s^2
    assert 0.0 < emu.height - h_stop <= braking + 0.002
    assert homed.status().state is DriveState.READY and homed.fault is None


# -- driver: faults --------------------------------------------------------------------------------


def test_stuck_torso_is_detected_stopped_and_latched(robot_cfg, emu, homed):
    hw = robot_cfg.hardware.torso
    homed.move_to(0.3)
    _until(lambda: emu.height > 0.02, 1.0)
    t_fault = time.monotonic()
    emu.inject_fault("stuck")
    with pytest.raises(TorsoFault, match=r"torso stuck: commanded to 0\.3000 m .*STOP confirmed") as exc:
        homed.wait()
    latency = time.monotonic() - t_fault
    # The stall window starts at the last progress sample, up to 2 mm (20 ms) and a poll before the jam.
    assert hw.stall_timeout_s - 0.1 <= latency <= hw.stall_timeout_s + 2 * hw.poll_period_s + 0.1
    assert re.search(r"moved \d\.\d mm in 0\.\d\d s \(less than 2\.0 mm", str(exc.value))
    _until(lambda: _settled(emu), 0.2)
    # Latched: motion and height raise, status reports it, until reset().
    with pytest.raises(TorsoFault, match="fault latched: torso stuck.*call reset"):
        homed.move_to(0.1)
    with pytest.raises(TorsoFault, match="fault latched"):
        homed.height()
    st = homed.status()
    assert st.state is DriveState.FAULT and "torso stuck" in st.fault
    emu.clear_faults()
    homed.reset()
    assert homed.status().state is DriveState.READY
    homed.move_to(0.1)
    assert homed.wait() == 0.1


def test_stuck_during_homing(robot_cfg, make_emu):
    emu = make_emu(initial_height=0.2)
    emu.inject_fault("stuck")
    with SerialTorso(robot_cfg, emu.port) as torso:
        with pytest.raises(TorsoFault, match=r"stuck: commanded to the lower limit \(homing\)"):
            torso.home()
        _until(lambda: _settled(emu), 0.2)
        assert emu.height == 0.2


def test_disconnect_latches_a_link_fault_and_the_controller_watchdog_stops(robot_cfg, emu, homed):
    hw = robot_cfg.hardware.torso
    homed.move_to(0.3)
    _until(lambda: emu.height > 0.02, 1.0)
    t_fault = time.monotonic()
    emu.inject_fault("disconnect")
    detect = _until(lambda: homed.fault is not None, 2.0)
    # The monitor's STATUS poll runs out of attempts ((retries + 1) x timeout_s after the cut), then
    # one unconfirmable STOP attempt (timeout_s) before the fault is latched with its final message.
    assert detect <= (hw.retries + 2) * hw.timeout_s + hw.poll_period_s + 0.15
    st = homed.status()
    assert st.state is DriveState.FAULT
    assert "no valid reply to STATUS after 4 attempt(s) of 100 ms" in st.fault
    assert "STOP could not be confirmed" in st.fault
    with pytest.raises(SerialProtocolError, match="fault latched: torso controller on .* no valid reply"):
        homed.height()
    # The controller, hearing nothing, stops on its own after HOST_WATCHDOG_S (then brakes 0.2 s).
    _until(lambda: _settled(emu), 2.0)
    assert HOST_WATCHDOG_S <= time.monotonic() - t_fault <= HOST_WATCHDOG_S + 0.5
    emu.clear_faults()
    homed.reset()
    assert homed.status().state is DriveState.READY
    homed.move_to(0.1)
    assert homed.wait() == 0.1


def test_corrupt_replies_raise_after_the_retries_and_the_stop_still_lands(robot_cfg, emu, homed):
    homed.move_to(0.3)
    _until(lambda: emu.height > 0.02, 1.0)
    stops = emu.commands_executed[Command.STOP]
    before = homed.link_stats
    emu.inject_fault("corrupt_frames")
    _until(lambda: homed.fault is not None, 2.0)
    assert "no valid reply to STATUS after 4 attempt(s)" in homed.fault
    assert re.search(r"[1-9]\d* CRC error\(s\)", homed.fault)
    after = homed.link_stats
    assert after.crc_errors - before.crc_errors >= 4 and after.failures > before.failures
    # Requests still reach the controller; only its replies are garbled. The STOP lands well before
    # the watchdog would have acted.
    _until(lambda: _settled(emu), HOST_WATCHDOG_S * 0.8)
    assert emu.commands_executed[Command.STOP] == stops + 1
    with pytest.raises(SerialProtocolError, match="fault latched"):
        homed.move_to(0.1)
    emu.clear_faults()
    homed.reset()
    assert homed.status().state is DriveState.READY


def test_retries_and_timeouts_are_counted(robot_cfg, emu, homed):
    hw = robot_cfg.hardware.torso
    s0 = homed.link_stats
    emu.garble_next(2)  # two corrupt replies, then a good one: the request succeeds on attempt 3
    _until(lambda: homed.link_stats.retries - s0.retries >= 2, 1.0)
    homed.height()
    s1 = homed.link_stats
    assert (s1.retries - s0.retries, s1.timeouts - s0.timeouts) == (2, 2)
    assert s1.crc_errors - s0.crc_errors >= 2
    emu.drop_next(hw.retries)  # as many lost requests as there are retries: still no failure
    _until(lambda: homed.link_stats.timeouts - s1.timeouts >= hw.retries, 1.5)
    homed.height()
    s2 = homed.link_stats
    assert (s2.retries - s1.retries, s2.timeouts - s1.timeouts, s2.failures) == (hw.retries, hw.retries, 0)
    assert homed.fault is None
    emu.drop_next(hw.retries + 1)  # one more: the request fails, the fault latches, the STOP gets through
    n = hw.retries + 1
    with pytest.raises(
        SerialProtocolError, match=f"no valid reply to STATUS after {n} attempt.*STOP confirmed"
    ):
        _until(lambda: homed.fault is not None, 1.5)
        homed.height()
    assert homed.link_stats.failures == 1


def test_garbage_on_the_line_is_survived(robot_cfg, emu, homed):
    """Random bytes, a third of them start bytes, injected in both directions during traffic."""
    rng = random.Random(7)
    to_host = 0

    def noise() -> None:
        nonlocal to_host
        # A second handle for host-to-controller noise: a plain write-only fd, because pyserial's
        # open flushes the tty's input queue, which the driver shares; a flush between the driver's
        # select and read made its read come back empty ("readiness to read but returned no data").
        second_writer = os.open(emu.port, os.O_WRONLY | os.O_NOCTTY)
        try:
            for _ in range(400):
                junk = bytes(
                    SOF if rng.random() < 0.3 else rng.randrange(256) for _ in range(rng.randint(1, 12))
                )
                if rng.random() < 0.5:
                    emu.send_raw(junk)
                    to_host += len(junk)
                else:
                    os.write(second_writer, junk)
                time.sleep(0.001)
        finally:
            os.close(second_writer)

    s0 = homed.link_stats
    thread = threading.Thread(target=noise, daemon=True)
    thread.start()
    heights = []
    while thread.is_alive():
        heights.append(homed.height())
    thread.join()
    homed.move_to(0.05)
    assert homed.wait() == 0.05
    s1 = homed.link_stats
    assert len(heights) > 100 and set(heights) == {0.0} and homed.fault is None and s1.failures == 0
    # Every garbage byte that reached the driver went through the resynchronising parser.
    assert s1.discarded_bytes - s0.discarded_bytes >= (to_host - emu.bytes_dropped) * 0.9 > 0


def test_a_reply_waiting_when_a_starved_thread_wakes_is_not_a_timeout(robot_cfg, emu, homed, monkeypatch):
    """The driver's thread loses the CPU right after each write for longer than the reply timeout
    (the mission process on a loaded 2-core machine): the controller answered in time, the reply
    waits in the port's buffer, and the driver must take it instead of declaring the link dead."""
    import hardware.serial_torso as st

    timeout_s = robot_cfg.hardware.torso.timeout_s
    skew = [0.0]
    # Skew only the driver's clock: patching ``time.monotonic`` itself would also move the
    # emulator's dynamics thread, whose clock would then run backwards when the patch is undone.
    driver_clock = types.SimpleNamespace(monotonic=lambda: time.monotonic() + skew[0], sleep=time.sleep)
    monkeypatch.setattr(st, "time", driver_clock)
    port = homed._serial
    real_write = port.write

    def starved_write(frame: bytes) -> int:
        n = real_write(frame)
        time.sleep(0.03)  # the reply arrives meanwhile
        skew[0] += 1.5 * timeout_s  # and the thread runs again past its deadline
        return n

    s0 = homed.link_stats
    monkeypatch.setattr(port, "write", starved_write)
    assert homed.status().state is not DriveState.FAULT and homed.height() == 0.0
    monkeypatch.setattr(port, "write", real_write)
    s1 = homed.link_stats
    assert s1.timeouts == s0.timeouts and s1.failures == s0.failures == 0 and homed.fault is None


def test_a_write_timeout_after_the_frame_went_out_is_not_a_link_fault(robot_cfg, emu, homed, monkeypatch):
    """pyserial raises "Write timeout" when its thread ran past write_timeout during a write, after
    os.write had sent the frame (a monitor's mission ended HARDWARE_FAULT so): the driver waits for the
    reply as usual instead of closing the port and latching a fault."""
    import serial

    port = homed._serial
    real_write = port.write

    def late_write(frame: bytes) -> int:
        real_write(frame)
        raise serial.SerialTimeoutException("Write timeout")

    s0 = homed.link_stats
    monkeypatch.setattr(port, "write", late_write)
    assert homed.status().state is not DriveState.FAULT and homed.height() == 0.0
    monkeypatch.setattr(port, "write", real_write)
    s1 = homed.link_stats
    assert s1.write_timeouts - s0.write_timeouts >= 1 and s1.timeouts == s0.timeouts
    assert s1.failures == s0.failures == 0 and homed.fault is None


def test_a_write_that_never_goes_out_still_fails_after_the_retries(robot_cfg, emu, homed, monkeypatch):
    """A line that takes nothing (every write times out and nothing is sent): the retries run out and
    the link fault latches, as with a silent controller."""
    import serial

    def stuck_write(frame: bytes) -> int:
        raise serial.SerialTimeoutException("Write timeout")

    monkeypatch.setattr(homed._serial, "write", stuck_write)
    with pytest.raises(SerialProtocolError, match="no valid reply to STATUS"):
        homed.height()
    assert homed.fault is not None and homed.link_stats.write_timeouts >= robot_cfg.hardware.torso.retries + 1


def test_port_vanishing_surfaces_as_a_link_fault(robot_cfg, emu, homed):
    emu.close()
    with pytest.raises(SerialProtocolError, match="serial link to the torso controller on .* failed|latched"):
        homed.height()
    st = homed.status()
    assert st.state is DriveState.FAULT and "failed during STATUS" in st.fault


def test_round_trip_time_over_the_pty(robot_cfg, homed):
    rtts = []
    for _ in range(300):
        t0 = time.perf_counter()
        homed.height()
        rtts.append(time.perf_counter() - t0)
    rtts.sort()
    assert rtts[len(rtts) * 99 // 100] < robot_cfg.hardware.torso.timeout_s / 4
    assert homed.link_stats.max_rtt_s < robot_cfg.hardware.torso.timeout_s
