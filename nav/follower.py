"""Path following: regulated pure pursuit that sends (v, omega) through the hardware ``Base``.

Each control period (robot.yaml ``navigation.follower.rate_hz``) the follower reads the pose
(``pose_fn``: map-frame (x, y, yaw), e.g. the tracker's estimate), projects it onto the path
(never backwards), picks the lookahead point ``lookahead_m`` further along, and steers on the arc
through it (curvature 2 sin(alpha) / d). The speed is regulated (Nav2's RPP heuristics): at most
``cruise_speed``, scaled down on arcs tighter than ``regulate_radius_m``, and no faster than lets it
stop at the goal with half the base's deceleration. When the lookahead point is more than
``turn_in_place_deg`` off the heading it turns on the spot first. Commands ramp within
``base.max_linear_acceleration`` / ``max_angular_acceleration`` (the driver enforces the limits too).
Within ``goal_tolerance_m`` of the end it turns in place to ``final_yaw`` (within
``yaw_tolerance_deg``).

Every ``blocked_check_period_s`` the caller's ``is_blocked(path_remaining)`` runs; True ends the
follow with BLOCKED so the caller can replan. The base is stopped on every return and exception.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hardware.config import RobotConfig
from hardware.errors import HardwareFault
from hardware.interfaces import Base
from nav.planner import densify

Pose2D = tuple[float, float, float]
PoseFn = Callable[[], Pose2D | None]
Status = Literal["ARRIVED", "BLOCKED", "CANCELED", "TIMEOUT", "FAULT"]

_PATH_STEP_M = 0.05  # the path is resampled at this spacing for projection and lookahead
_PROJECTION_WINDOW_M = 1.5  # how far ahead of the last projection the next one may jump
_MIN_SPEED = 0.05  # m/s: creeping speed so the approach to the goal does not stall
_MIN_OMEGA = 0.15  # rad/s: least turn rate while a heading error remains (overcomes deadband)
_PROGRESS_PERIOD_S = 0.25


@dataclass(frozen=True)
class FollowResult:
    """status; message in words; final_pose (x, y, yaw) from ``pose_fn`` at the end (None if lost)."""

    status: Status
    message: str
    final_pose: Pose2D | None


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Drive:
    """Rate keeping, acceleration-limited commands and the in-place turn law, shared by the
    follower and :func:`rotate_in_place`."""

    def __init__(self, base: Base, cfg: RobotConfig) -> None:
        self.base = base
        self.f = cfg.navigation.follower
        self.b = cfg.base
        self.period = 1.0 / self.f.rate_hz
        self.v = 0.0
        self.omega = 0.0
        self._next = time.monotonic()

    def send(self, v: float, omega: float) -> None:
        """Command (v, omega), ramped from the last command within the base's accelerations."""
        dv = self.b.max_linear_acceleration * self.period
        dw = self.b.max_angular_acceleration * self.period
        self.v = float(np.clip(v, self.v - dv, self.v + dv))
        self.omega = float(np.clip(omega, self.omega - dw, self.omega + dw))
        self.base.command(self.v, self.omega)

    def hold(self) -> None:
        """Zero velocity, ramped (keeps the watchdog fed while waiting)."""
        self.send(0.0, 0.0)

    @property
    def stopped(self) -> bool:
        """The last command was zero."""
        return self.v == 0.0 and self.omega == 0.0

    def turn_rate(self, err: float, omega_max: float, tol: float = 0.0) -> float:
        """Turn rate for a remaining heading error ``err`` rad: the fastest that still stops in the
        middle of the tolerance ``tol`` with half the angular deceleration; at least a creeping
        rate, at most ``omega_max``."""
        brake = math.sqrt(self.b.max_angular_acceleration * max(abs(err) - tol / 2, 0.0))
        return math.copysign(max(_MIN_OMEGA, min(omega_max, brake)), err)

    def tick(self) -> None:
        """Sleep until the next control period (no catch-up after a slow cycle)."""
        self._next += self.period
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            self._next = time.monotonic()


class PathFollower:
    """Follows paths on ``base`` with poses from ``pose_fn`` (map frame; None = no estimate now)."""

    def __init__(self, base: Base, cfg: RobotConfig, pose_fn: PoseFn) -> None:
        self.base = base
        self.cfg = cfg
        self.pose_fn = pose_fn

    def follow(
        self,
        path: np.ndarray,
        final_yaw: float | None,
        *,
        cancel: threading.Event | None = None,
        is_blocked: Callable[[np.ndarray], bool] | None = None,
        timeout_s: float = 120.0,
        on_progress: Callable[[dict], None] | None = None,
    ) -> FollowResult:
        """Drive along ``path`` (M, 2) map-frame xy to its last point, then turn to ``final_yaw``
        (rad, map frame; None: keep the arrival heading).

        ``is_blocked(path_remaining (K, 2))`` (robot position first) -> True ends with BLOCKED.
        ``on_progress`` gets ``{"phase": "drive"|"rotate", "pose", "distance_remaining", "eta_s"}``
        a few times a second. Returns ARRIVED, BLOCKED, CANCELED, TIMEOUT or FAULT (a
        :class:`HardwareFault`); the base is stopped on return and on any exception.
        """
        f = self.cfg.navigation.follower
        track = _Track(path, math.radians(f.turn_in_place_deg), f.goal_tolerance_m)
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        drive = _Drive(self.base, self.cfg)
        yaw_tol = math.radians(f.yaw_tolerance_deg)
        t0 = time.monotonic()
        next_check = t0 + f.blocked_check_period_s
        next_progress = t0
        pose: Pose2D | None = None
        phase = "drive"
        try:
            while True:
                now = time.monotonic()
                pose = self.pose_fn()
                if cancel is not None and cancel.is_set():
                    return FollowResult("CANCELED", "canceled", pose)
                if now - t0 > timeout_s:
                    return FollowResult("TIMEOUT", f"goal not reached within {timeout_s:.0f} s", pose)
                if pose is None:  # no pose estimate: stand still until one arrives
                    drive.hold()
                    drive.tick()
                    continue
                here = np.array(pose[:2], float)
                track.update(here)
                to_goal = float(np.linalg.norm(track.pts[-1] - here))
                remaining = track.remaining(here)
                if phase == "drive" and to_goal <= f.goal_tolerance_m:
                    phase = "rotate"
                if is_blocked is not None and phase == "drive" and now >= next_check:
                    next_check = now + f.blocked_check_period_s
                    if is_blocked(np.vstack([here, track.pts[track.progress :]])):
                        return FollowResult("BLOCKED", "the path ahead is blocked", pose)
                if on_progress is not None and now >= next_progress:
                    next_progress = now + _PROGRESS_PERIOD_S
                    eta = remaining / f.cruise_speed
                    on_progress({"phase": phase, "pose": pose, "distance_remaining": remaining, "eta_s": eta})
                if phase == "rotate":
                    err = 0.0 if final_yaw is None else wrap_angle(final_yaw - pose[2])
                    if abs(err) <= yaw_tol:
                        drive.send(0.0, 0.0)
                        if drive.stopped:
                            return FollowResult("ARRIVED", f"arrived {to_goal:.2f} m from the goal", pose)
                    else:
                        drive.send(0.0, drive.turn_rate(err, f.max_angular_speed, yaw_tol))
                else:
                    drive.send(*self._pursuit(track, here, pose[2], drive))
                drive.tick()
        except HardwareFault as e:
            return FollowResult("FAULT", f"{type(e).__name__}: {e}", pose)
        finally:
            _stop(self.base)

    def _pursuit(self, track: _Track, here: np.ndarray, yaw: float, drive: _Drive) -> tuple[float, float]:
        """(v, omega) towards the lookahead point (never past the next sharp corner)."""
        f = self.cfg.navigation.follower
        stop = track.next_stop()
        target = track.pts[min(track.index_at(track.s[track.progress] + f.lookahead_m), stop)]
        dx, dy = target - here
        dist = math.hypot(dx, dy)
        alpha = wrap_angle(math.atan2(dy, dx) - yaw)
        if abs(alpha) > math.radians(f.turn_in_place_deg):
            return 0.0, drive.turn_rate(alpha, f.max_angular_speed)
        curvature = 2.0 * math.sin(alpha) / max(dist, 1e-3)
        v = f.cruise_speed
        if abs(curvature) * f.regulate_radius_m > 1.0:  # tighter than the regulation radius
            v /= abs(curvature) * f.regulate_radius_m
        # Arrive at the next stop (corner or goal) with half the base's deceleration.
        to_stop = float(track.s[stop] - track.s[track.progress]) + float(
            np.linalg.norm(track.pts[track.progress] - here)
        )
        v = max(_MIN_SPEED, min(v, math.sqrt(self.cfg.base.max_linear_acceleration * to_stop)))
        omega = v * curvature
        if abs(omega) > f.max_angular_speed:  # keep the arc, slow down
            omega = math.copysign(f.max_angular_speed, omega)
            v = abs(omega / curvature)
        return v, omega


class _Track:
    """The path resampled every ``_PATH_STEP_M`` with the robot's progress along it.

    pts (K, 2), s (K,) arc length. Interior vertices turning by more than ``corner_rad`` are stops:
    pure pursuit would cut them (towards the obstacle the path bends around), so the lookahead
    never passes one; within ``reach_m`` of it the robot has passed it and turns on the spot.
    """

    def __init__(self, path: np.ndarray, corner_rad: float, reach_m: float) -> None:
        v = np.asarray(path, float).reshape(-1, 2)
        if len(v) == 0 or not np.isfinite(v).all():
            raise ValueError(
                f"path must be a non-empty (M, 2) array of finite xy, got shape {np.shape(path)}"
            )
        v = v[np.concatenate([[True], np.linalg.norm(np.diff(v, axis=0), axis=1) > 1e-9])]
        self.pts = densify(v, _PATH_STEP_M)
        self.s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.pts, axis=0), axis=1))])
        seg = np.diff(v, axis=0)
        heading = np.arctan2(seg[:, 1], seg[:, 0])
        turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)  # at interior vertices 1..M-2
        s_vertex = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
        corners = s_vertex[1:-1][turn > corner_rad]
        self.stops = [*np.searchsorted(self.s, corners - 1e-9).tolist(), len(self.pts) - 1]
        self.reach_m = reach_m
        self.progress = 0
        self._window = max(1, int(_PROJECTION_WINDOW_M / _PATH_STEP_M))

    def index_at(self, s: float) -> int:
        return min(int(np.searchsorted(self.s, s)), len(self.pts) - 1)

    def next_stop(self) -> int:
        return next(k for k in self.stops if k >= self.progress)

    def update(self, here: np.ndarray) -> None:
        """Advance the progress to the closest point ahead (never backwards, never past a stop the
        robot has not reached)."""
        stop = self.next_stop()
        if stop < len(self.pts) - 1 and np.linalg.norm(self.pts[stop] - here) <= self.reach_m:
            self.progress = stop + 1  # corner reached: aim along the next segment
            stop = self.next_stop()
        hi = min(stop + 1, self.progress + self._window)
        self.progress += int(np.argmin(np.linalg.norm(self.pts[self.progress : hi] - here, axis=1)))

    def remaining(self, here: np.ndarray) -> float:
        """Path length (m) left from ``here``."""
        return float(self.s[-1] - self.s[self.progress]) + float(
            np.linalg.norm(self.pts[self.progress] - here)
        )


def rotate_in_place(
    base: Base,
    pose_fn: PoseFn,
    angle_rad: float,
    omega: float,
    *,
    cfg: RobotConfig,
    cancel: threading.Event | None = None,
    timeout_s: float | None = None,
    on_progress: Callable[[dict], None] | None = None,
) -> FollowResult:
    """Turn on the spot by ``angle_rad`` (relative, counter-clockwise positive, may exceed 2 pi for
    a scan) at up to ``|omega|`` rad/s, slowing down to stop within ``yaw_tolerance_deg``.

    The turned angle is the sum of yaw changes between consecutive ``pose_fn`` readings.
    ``timeout_s`` default: twice the nominal duration plus 5 s. ``on_progress`` gets
    ``{"phase": "rotate", "pose", "turned_rad", "remaining_rad"}``. Base stopped on return.
    """
    speed = abs(float(omega))
    if not 0 < speed <= cfg.base.max_angular_velocity:
        raise ValueError(f"omega must be in (0, {cfg.base.max_angular_velocity}] rad/s, got {omega}")
    if timeout_s is None:
        timeout_s = 2.0 * abs(angle_rad) / speed + 5.0
    drive = _Drive(base, cfg)
    tol = math.radians(cfg.navigation.follower.yaw_tolerance_deg)
    t0 = time.monotonic()
    next_progress = t0
    turned = 0.0
    last_yaw: float | None = None
    pose: Pose2D | None = None
    try:
        while True:
            pose = pose_fn()
            if cancel is not None and cancel.is_set():
                return FollowResult("CANCELED", f"canceled after {math.degrees(turned):.0f} deg", pose)
            if time.monotonic() - t0 > timeout_s:
                msg = f"turned {math.degrees(turned):.0f} deg in {timeout_s:.0f} s"
                return FollowResult("TIMEOUT", msg, pose)
            if pose is None:
                drive.hold()
                drive.tick()
                continue
            if last_yaw is not None:
                turned += wrap_angle(pose[2] - last_yaw)
            last_yaw = pose[2]
            err = angle_rad - turned
            if on_progress is not None and time.monotonic() >= next_progress:
                next_progress = time.monotonic() + _PROGRESS_PERIOD_S
                on_progress({"phase": "rotate", "pose": pose, "turned_rad": turned, "remaining_rad": err})
            if abs(err) <= tol:
                drive.send(0.0, 0.0)
                if drive.stopped:
                    return FollowResult("ARRIVED", f"turned {math.degrees(turned):.1f} deg", pose)
            else:
                drive.send(0.0, drive.turn_rate(err, speed, tol))
            drive.tick()
    except HardwareFault as e:
        return FollowResult("FAULT", f"{type(e).__name__}: {e}", pose)
    finally:
        _stop(base)


def _stop(base: Base) -> None:
    """Stop the base; a fault while stopping means the driver already stopped it (HardwareFault)."""
    try:
        base.stop()
    except HardwareFault:
        pass
