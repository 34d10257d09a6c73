"""Safety layer (hardware/safety.py): limits, watchdog, e-stop and fault latches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.diff_drive import DiffDriveKinematics
from hardware.errors import DriveFault, EStopActive, HeartbeatLost
from hardware.safety import BaseSafety, CommandWatchdog, EStopLatch, MotionLimits, VelocityLimiter

LIMITS = MotionLimits(max_v=1.0, max_omega=4.5, max_accel=0.75, max_alpha=3.0)
KIN = DiffDriveKinematics(0.0605, 0.37476)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_limits_from_config_and_validation(robot_cfg):
    lim = MotionLimits.from_config(robot_cfg)
    assert (lim.max_v, lim.max_omega, lim.max_accel, lim.max_alpha) == (1.0, 4.5, 0.75, 3.0)
    with pytest.raises(ValueError, match="max_accel"):
        MotionLimits(1.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="max_v"):
        MotionLimits(math.nan, 1.0, 1.0, 1.0)


def test_limiter_clamps_and_ramps_within_acceleration():
    lim = VelocityLimiter(LIMITS)
    dt = 0.01
    v_prev, w_prev = 0.0, 0.0
    for _ in range(400):
        v, w = lim.step(5.0, -20.0, dt)  # far beyond both velocity limits
        assert abs(v - v_prev) <= LIMITS.max_accel * dt + 1e-12
        assert abs(w - w_prev) <= LIMITS.max_alpha * dt + 1e-12
        v_prev, w_prev = v, w
    assert (v, w) == pytest.approx((1.0, -4.5))


def test_limiter_keeps_the_direction_of_change():
    """Both components arrive together, so a turn started from rest keeps its curvature."""
    lim = VelocityLimiter(LIMITS)
    for _ in range(20):
        v, w = lim.step(0.5, 1.0, 0.01)
        assert w == pytest.approx(2.0 * v)


def test_limiter_random_sequences_never_exceed_limits():
    rng = np.random.default_rng(1)
    lim = VelocityLimiter(LIMITS)
    v_prev = w_prev = 0.0
    for _ in range(3000):
        dt = float(rng.uniform(0.0, 0.03))
        v, w = lim.step(*rng.uniform(-3, 3, 2) * [1.0, 6.0], dt)
        assert abs(v) <= LIMITS.max_v and abs(w) <= LIMITS.max_omega
        assert abs(v - v_prev) <= LIMITS.max_accel * dt + 1e-12
        assert abs(w - w_prev) <= LIMITS.max_alpha * dt + 1e-12
        v_prev, w_prev = v, w


def test_wheel_bounds_cover_the_limits():
    a_max = LIMITS.max_wheel_acceleration(KIN)
    rng = np.random.default_rng(2)
    for dv, dw in rng.uniform(-1, 1, size=(200, 2)):
        dv, dw = dv * LIMITS.max_accel, dw * LIMITS.max_alpha  # any admissible (a, alpha)
        assert max(abs(x) for x in KIN.wheel_rates(dv, dw)) <= a_max + 1e-9
    assert LIMITS.max_wheel_rate(KIN) == pytest.approx(max(abs(x) for x in KIN.wheel_rates(1.0, 4.5)))


def test_independent_wheel_stops_at_the_safe_deceleration_respect_body_limits():
    """Two drives quick-stopping on their own, from any speeds, keep base_link within both limits."""
    a = LIMITS.safe_wheel_deceleration(KIN)
    rng = np.random.default_rng(3)
    for wl, wr in rng.uniform(-30, 30, size=(200, 2)):
        al, ar = -math.copysign(a, wl), -math.copysign(a, wr)  # each decelerates until it stops
        for left_on, right_on in ((1, 1), (1, 0), (0, 1)):
            acc, alpha = KIN.body_velocity(al * left_on, ar * right_on)
            assert abs(acc) <= LIMITS.max_accel + 1e-9
            assert abs(alpha) <= LIMITS.max_alpha + 1e-9


def test_watchdog_expiry_with_a_fake_clock():
    clock = FakeClock()
    wd = CommandWatchdog(0.25, clock)
    assert not wd.expired() and wd.age() is None
    wd.feed()
    clock.t += 0.25
    assert not wd.expired()
    clock.t += 0.001
    assert wd.expired()
    with pytest.raises(ValueError):
        CommandWatchdog(0.0)


def test_estop_latch_needs_explicit_reset():
    latch = EStopLatch()
    latch.check()
    latch.trigger("button")
    latch.trigger("second press")  # the first reason is kept
    with pytest.raises(EStopActive, match="button"):
        latch.check()
    assert latch.active
    latch.reset()
    latch.check()


def test_base_safety_rejects_non_finite_commands():
    s = BaseSafety(LIMITS, 0.25)
    for bad in ((math.nan, 0.0), (0.0, math.inf)):
        with pytest.raises(ValueError, match="finite"):
            s.command(*bad)


def test_base_safety_watchdog_ramps_to_zero_and_counts_the_trip():
    clock = FakeClock()
    s = BaseSafety(LIMITS, 0.25, clock)
    s.command(0.5, 0.0)
    for _ in range(100):  # 1 s of cycles while commands keep coming
        clock.t += 0.01
        s.command(0.5, 0.0)
        v, _ = s.next_setpoint(0.01)
    assert v == pytest.approx(0.5)
    t_last = clock.t
    while clock.t - t_last <= 0.25:
        clock.t += 0.01
        v, _ = s.next_setpoint(0.01)
    assert s.watchdog_trips == 1 and 0.25 < s.last_watchdog_trip_at - t_last <= 0.26 + 1e-9
    prev = v
    for _ in range(100):
        clock.t += 0.01
        v, _ = s.next_setpoint(0.01)
        assert v <= prev and prev - v <= LIMITS.max_accel * 0.01 + 1e-12
        prev = v
    assert v == 0.0


def test_base_safety_estop_and_fault_latches():
    s = BaseSafety(LIMITS, 0.25)
    s.command(0.5, 1.0)
    s.next_setpoint(0.01)
    s.estop("test")
    assert s.next_setpoint(0.01) == (0.0, 0.0)
    with pytest.raises(EStopActive):
        s.command(0.1, 0.0)
    s.reset_estop()
    s.command(0.1, 0.0)

    assert s.latch_fault(HeartbeatLost("node 2 silent"))
    assert not s.latch_fault(DriveFault("later"))  # the first cause is the one reported
    for _ in range(2):  # raised again on every command, same type and message
        with pytest.raises(HeartbeatLost, match="node 2 silent"):
            s.command(0.1, 0.0)
    assert s.next_setpoint(0.01) == (0.0, 0.0) and s.target == (0.0, 0.0)
    s.clear_fault()
    s.command(0.1, 0.0)
    assert s.next_setpoint(0.01)[0] > 0.0


def test_clamped_commands_are_counted():
    s = BaseSafety(LIMITS, 0.25)
    s.command(3.0, 0.0)
    assert s.target == (1.0, 0.0) and s.clamped_commands == 1
