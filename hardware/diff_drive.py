"""Differential-drive kinematics and wheel-encoder odometry.

Frames: ``base_link`` x forward, y left, z up; ``omega`` and yaw are counter-clockwise seen from above.
Wheel rates are rad/s *at the wheel*, positive when that wheel rolls the robot forward (both sides);
mapping them to a drive's counts, including its mounting polarity, is the driver's job.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hardware.config import RobotConfig

_INT32_SPAN = 1 << 32


@dataclass(frozen=True)
class DiffDriveKinematics:
    """(v, omega) of ``base_link`` <-> wheel rates. ``wheel_radius`` and ``track_width`` in metres."""

    wheel_radius: float
    track_width: float

    def __post_init__(self) -> None:
        if not (self.wheel_radius > 0 and self.track_width > 0):
            raise ValueError(
                f"wheel_radius ({self.wheel_radius}) and track_width ({self.track_width}) must be positive"
            )

    @classmethod
    def from_config(cls, cfg: RobotConfig) -> DiffDriveKinematics:
        return cls(cfg.base.wheel_radius_m, cfg.base.track_width_m)

    def wheel_rates(self, v: float, omega: float) -> tuple[float, float]:
        """(left, right) wheel rates in rad/s for ``v`` m/s forward and ``omega`` rad/s CCW."""
        half = omega * self.track_width / 2.0
        return (v - half) / self.wheel_radius, (v + half) / self.wheel_radius

    def body_velocity(self, left: float, right: float) -> tuple[float, float]:
        """(v m/s, omega rad/s) of ``base_link`` for wheel rates ``left``, ``right`` in rad/s."""
        r = self.wheel_radius
        return r * (left + right) / 2.0, r * (right - left) / self.track_width


@dataclass(frozen=True)
class WheelEncoder:
    """An incremental encoder with ``counts_per_rev`` counts per revolution of the wheel."""

    counts_per_rev: int

    def counts_to_rad(self, counts: float) -> float:
        return counts * (2.0 * math.pi / self.counts_per_rev)

    def rad_to_counts(self, rad: float) -> float:
        return rad * (self.counts_per_rev / (2.0 * math.pi))


def int32_delta(new: int, old: int) -> int:
    """``new - old`` for readings of a wrapping 32-bit counter (valid while |true delta| < 2**31)."""
    return (new - old + (1 << 31)) % _INT32_SPAN - (1 << 31)


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def planar_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """4x4 pose of a frame at (x, y) on the floor with heading ``yaw`` (rad) about z."""
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T


def planar(T: np.ndarray) -> tuple[float, float, float]:
    """(x, y, yaw) of a 4x4 pose (yaw of its x axis in the floor plane): :func:`planar_pose`'s inverse."""
    return float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0]))


class WheelOdometry:
    """Integrates the ``base_link`` pose in ``odom`` from successive encoder readings of both wheels.

    Readings are forward-positive counts (the driver has applied each drive's polarity) from 32-bit
    counters that may wrap. Each step moves along the exact circular arc the two wheel increments
    describe, so a constant (v, omega) is integrated without error however coarse the steps.
    """

    def __init__(self, kinematics: DiffDriveKinematics, encoder: WheelEncoder) -> None:
        self.kinematics = kinematics
        self.encoder = encoder
        self._last: tuple[int, int] | None = None
        self.x = self.y = self.yaw = 0.0
        self.distance = 0.0  # path length travelled by base_link (m), for diagnostics

    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        """Set the pose; the next reading only re-anchors the counters."""
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.distance = 0.0
        self._last = None

    def reanchor(self) -> None:
        """Keep the pose; take the next reading as the new counter origin (a drive was re-initialised)."""
        self._last = None

    def update(self, left_counts: int, right_counts: int) -> tuple[float, float, float]:
        """Advance by the wheel travel since the last reading; returns (x m, y m, yaw rad in [-pi, pi))."""
        if self._last is not None:
            d_left = self.encoder.counts_to_rad(int32_delta(left_counts, self._last[0]))
            d_right = self.encoder.counts_to_rad(int32_delta(right_counts, self._last[1]))
            self.integrate(d_left, d_right)
        self._last = (int(left_counts), int(right_counts))
        return self.x, self.y, self.yaw

    def integrate(self, d_left: float, d_right: float) -> None:
        """Move along the arc of wheel rotations ``d_left``, ``d_right`` (rad, forward-positive)."""
        ds, dyaw = self.kinematics.body_velocity(d_left, d_right)  # (m, rad) for one "second" of travel
        if abs(dyaw) < 1e-9:
            # Straight segment: the arc formula divides by dyaw; its limit is the chord.
            mid = self.yaw + dyaw / 2.0
            self.x += ds * math.cos(mid)
            self.y += ds * math.sin(mid)
        else:
            radius = ds / dyaw
            self.x += radius * (math.sin(self.yaw + dyaw) - math.sin(self.yaw))
            self.y -= radius * (math.cos(self.yaw + dyaw) - math.cos(self.yaw))
        self.yaw = wrap_angle(self.yaw + dyaw)
        self.distance += abs(ds)
