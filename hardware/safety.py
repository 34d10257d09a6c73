"""Motion safety for velocity-commanded devices, reusable by any driver.

- :class:`VelocityLimiter`: clamps (v, omega) to the robot.yaml velocity limits and ramps towards
  them at the acceleration limits, changing both components in step so an arc keeps its curvature.
- :class:`CommandWatchdog`: says when the last command is older than ``command_timeout_s``.
- :class:`EStopLatch`: a latched e-stop that only an explicit reset clears.
- :class:`BaseSafety`: the three together with a fault latch, as a differential base driver uses
  them: commands go in, one limited setpoint per control cycle comes out, and any latched e-stop or
  fault forces the setpoint to zero and makes new commands raise a typed exception.

All classes are thread-safe: commands arrive on the caller's thread, setpoints are taken on the
driver's control thread. Units SI.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from hardware.config import RobotConfig
from hardware.diff_drive import DiffDriveKinematics
from hardware.errors import EStopActive, HardwareFault

Clock = Callable[[], float]


@dataclass(frozen=True)
class MotionLimits:
    """Velocity (m/s, rad/s) and acceleration (m/s^2, rad/s^2) limits of ``base_link``."""

    max_v: float
    max_omega: float
    max_accel: float
    max_alpha: float

    def __post_init__(self) -> None:
        for name in ("max_v", "max_omega", "max_accel", "max_alpha"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MotionLimits.{name} must be a positive number, got {value!r}")

    @classmethod
    def from_config(cls, cfg: RobotConfig) -> MotionLimits:
        b = cfg.base
        return cls(
            b.max_linear_velocity,
            b.max_angular_velocity,
            b.max_linear_acceleration,
            b.max_angular_acceleration,
        )

    def max_wheel_rate(self, kin: DiffDriveKinematics) -> float:
        """Largest wheel rate (rad/s) any (v, omega) within the limits needs."""
        return (self.max_v + self.max_omega * kin.track_width / 2.0) / kin.wheel_radius

    def max_wheel_acceleration(self, kin: DiffDriveKinematics) -> float:
        """Largest wheel acceleration (rad/s^2) a limited (v, omega) ramp needs (both limits at once)."""
        return (self.max_accel + self.max_alpha * kin.track_width / 2.0) / kin.wheel_radius

    def safe_wheel_deceleration(self, kin: DiffDriveKinematics) -> float:
        """Wheel deceleration (rad/s^2) that keeps ``base_link`` within both acceleration limits when
        each wheel ramps to zero on its own (a drive's quick stop): with |a_left|, |a_right| <= a,
        |a_linear| <= a and |alpha| <= 2a / track, so a = min(max_accel, max_alpha * track / 2)."""
        return min(self.max_accel, self.max_alpha * kin.track_width / 2.0) / kin.wheel_radius


class VelocityLimiter:
    """Clamp (v, omega) to the velocity limits and slew towards it within the acceleration limits."""

    def __init__(self, limits: MotionLimits) -> None:
        self.limits = limits
        self.v = 0.0
        self.omega = 0.0

    def reset(self, v: float = 0.0, omega: float = 0.0) -> None:
        self.v, self.omega = float(v), float(omega)

    def clamp(self, v: float, omega: float) -> tuple[float, float]:
        lim = self.limits
        return max(-lim.max_v, min(lim.max_v, v)), max(-lim.max_omega, min(lim.max_omega, omega))

    def step(self, v: float, omega: float, dt: float) -> tuple[float, float]:
        """The setpoint ``dt`` seconds later on the way to (v, omega); returns (v m/s, omega rad/s)."""
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt}")
        v, omega = self.clamp(v, omega)
        dv, dw = v - self.v, omega - self.omega
        # One common scale for both components: the change keeps its direction in (v, omega).
        scale = 1.0
        if abs(dv) > 0:
            scale = min(scale, self.limits.max_accel * dt / abs(dv))
        if abs(dw) > 0:
            scale = min(scale, self.limits.max_alpha * dt / abs(dw))
        self.v += dv * scale
        self.omega += dw * scale
        return self.v, self.omega


class CommandWatchdog:
    """Expires when no :meth:`feed` arrived for ``timeout_s`` seconds (``clock`` time)."""

    def __init__(self, timeout_s: float, clock: Clock = time.monotonic) -> None:
        if not timeout_s > 0:
            raise ValueError(f"watchdog timeout must be positive, got {timeout_s}")
        self.timeout_s = float(timeout_s)
        self._clock = clock
        self._last: float | None = None

    def feed(self) -> None:
        self._last = self._clock()

    def disarm(self) -> None:
        self._last = None

    def age(self) -> float | None:
        """Seconds since the last feed; None when disarmed."""
        return None if self._last is None else self._clock() - self._last

    def expired(self) -> bool:
        age = self.age()
        return age is not None and age > self.timeout_s


class EStopLatch:
    """A latched e-stop: :meth:`trigger` sets it, only :meth:`reset` clears it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._reason: str | None = None

    def trigger(self, reason: str) -> None:
        with self._lock:
            if self._reason is None:
                self._reason = reason

    def reset(self) -> None:
        with self._lock:
            self._reason = None

    @property
    def active(self) -> bool:
        return self._reason is not None

    @property
    def reason(self) -> str | None:
        return self._reason

    def check(self) -> None:
        """Raise :class:`EStopActive` when latched."""
        reason = self._reason
        if reason is not None:
            raise EStopActive(f"e-stop latched ({reason}): motion refused until reset_estop()")


def rebuild_fault(fault: HardwareFault) -> HardwareFault:
    """A fresh exception of the same type and message (re-raising one instance grows its traceback)."""
    return type(fault)(str(fault))


class BaseSafety:
    """The safety layer of a velocity-commanded base: limits, command watchdog, e-stop and fault latch.

    The caller's thread calls :meth:`command`; the driver's control thread calls :meth:`next_setpoint`
    once per cycle and sends the result to the motors. While an e-stop or fault is latched the
    setpoint is zero (the driver also quick-stops the hardware) and :meth:`command` raises.
    """

    def __init__(self, limits: MotionLimits, command_timeout_s: float, clock: Clock = time.monotonic) -> None:
        self.limits = limits
        self.limiter = VelocityLimiter(limits)
        self.watchdog = CommandWatchdog(command_timeout_s, clock)
        self.estop_latch = EStopLatch()
        self._clock = clock
        self._lock = threading.RLock()
        self._target = (0.0, 0.0)
        self._fault: HardwareFault | None = None
        self._fault_at: float | None = None
        self.watchdog_trips = 0
        self.last_watchdog_trip_at: float | None = None
        self.clamped_commands = 0

    # --- caller side -------------------------------------------------------------------------------
    def check_motion_allowed(self) -> None:
        """Raise the latched e-stop (:class:`EStopActive`) or the latched fault, if any."""
        self.estop_latch.check()
        fault = self._fault
        if fault is not None:
            raise rebuild_fault(fault)

    def command(self, v: float, omega: float) -> None:
        """Set the target (v m/s, omega rad/s) and feed the watchdog. Non-finite input is a ValueError."""
        v, omega = float(v), float(omega)
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"velocity command must be finite, got v={v}, omega={omega}")
        with self._lock:
            self.check_motion_allowed()
            clamped = self.limiter.clamp(v, omega)
            if clamped != (v, omega):
                self.clamped_commands += 1
            self._target = clamped
            self.watchdog.feed()

    def stop(self) -> None:
        """Ramp to zero at the acceleration limits."""
        with self._lock:
            self._target = (0.0, 0.0)
            self.watchdog.disarm()

    def estop(self, reason: str) -> None:
        with self._lock:
            self.estop_latch.trigger(reason)
            self._halt()

    def reset_estop(self) -> None:
        with self._lock:
            self.estop_latch.reset()

    def latch_fault(self, fault: HardwareFault) -> bool:
        """Latch ``fault`` unless one is latched already (the first cause is the one reported).
        Returns True when this call latched it."""
        with self._lock:
            if self._fault is not None:
                return False
            self._fault = fault
            self._fault_at = self._clock()
            self._halt()
            return True

    def clear_fault(self) -> None:
        with self._lock:
            self._fault = None
            self._fault_at = None

    @property
    def fault(self) -> HardwareFault | None:
        return self._fault

    @property
    def fault_at(self) -> float | None:
        return self._fault_at

    @property
    def halted(self) -> bool:
        """True while an e-stop or a fault is latched."""
        return self._fault is not None or self.estop_latch.active

    @property
    def target(self) -> tuple[float, float]:
        return self._target

    # --- control-thread side -------------------------------------------------------------------------
    def next_setpoint(self, dt: float) -> tuple[float, float]:
        """The limited setpoint for a cycle of ``dt`` seconds: (v m/s, omega rad/s)."""
        with self._lock:
            if self.halted:
                return 0.0, 0.0
            if self.watchdog.expired():
                # Stale command: ramp to zero, and count it (the caller went silent while moving).
                self.watchdog.disarm()
                if self._target != (0.0, 0.0):
                    self.watchdog_trips += 1
                    self.last_watchdog_trip_at = self._clock()
                self._target = (0.0, 0.0)
            return self.limiter.step(*self._target, dt)

    def _halt(self) -> None:
        self._target = (0.0, 0.0)
        self.watchdog.disarm()
        self.limiter.reset()
