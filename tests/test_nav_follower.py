"""Path follower on a fake kinematic base (a unicycle honouring robot.yaml limits) in simulated time:
arrival, final heading, limits, blocked/cancel/timeout/fault paths leaving the base stopped."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

import nav.follower as follower_mod
from hardware.errors import DriveFault
from hardware.interfaces import Base, DeviceStatus, DriveState, Odometry
from nav.follower import PathFollower, rotate_in_place


class FakeClock:
    """Stands in for ``time`` in nav.follower: sleeping advances the clock and the base."""

    def __init__(self) -> None:
        self.t = 0.0
        self.bases: list[UnicycleBase] = []

    def monotonic(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        steps = max(1, int(math.ceil(dt / 0.005)))
        for _ in range(steps):
            self.t += dt / steps
            for b in self.bases:
                b.step(dt / steps)


class UnicycleBase(Base):
    """Kinematic differential base: velocities ramp to the command within the acceleration limits
    (like the drives), one control period of latency, a watchdog, optional fault after N commands."""

    def __init__(self, cfg, clock: FakeClock, pose=(0.0, 0.0, 0.0), fault_after: int | None = None):
        self.b = cfg.base
        self.clock = clock
        clock.bases.append(self)
        self.x, self.y, self.yaw = pose
        self.v = self.omega = 0.0
        self.target = (0.0, 0.0)
        self.last_cmd_t = 0.0
        self.n_commands = 0
        self.fault_after = fault_after
        self.stopped_calls = 0
        self.limit_violations: list[tuple[float, float]] = []
        self.max_v = self.max_omega = 0.0

    def step(self, dt: float) -> None:
        tv, tw = self.target
        if self.clock.t - self.last_cmd_t > self.b.command_timeout_s:
            tv = tw = 0.0
        dv, dw = self.b.max_linear_acceleration * dt, self.b.max_angular_acceleration * dt
        self.v += float(np.clip(tv - self.v, -dv, dv))
        self.omega += float(np.clip(tw - self.omega, -dw, dw))
        self.x += self.v * math.cos(self.yaw) * dt
        self.y += self.v * math.sin(self.yaw) * dt
        self.yaw = (self.yaw + self.omega * dt + math.pi) % (2 * math.pi) - math.pi
        self.max_v, self.max_omega = max(self.max_v, abs(self.v)), max(self.max_omega, abs(self.omega))

    def enable(self) -> None:
        pass

    def command(self, v: float, omega: float) -> None:
        self.n_commands += 1
        if self.fault_after is not None and self.n_commands > self.fault_after:
            self.target = (0.0, 0.0)
            raise DriveFault("left drive: overcurrent (fault latched, drives stopped)")
        if abs(v) > self.b.max_linear_velocity + 1e-9 or abs(omega) > self.b.max_angular_velocity + 1e-9:
            self.limit_violations.append((v, omega))
        self.target = (v, omega)
        self.last_cmd_t = self.clock.t

    def stop(self) -> None:
        self.stopped_calls += 1
        self.target = (0.0, 0.0)

    def odometry(self) -> Odometry:
        return Odometry(self.clock.t, self.x, self.y, self.yaw, self.v, self.omega)

    def status(self) -> DeviceStatus:
        return DeviceStatus(DriveState.READY)

    def estop(self) -> None:
        self.stop()

    def reset_estop(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def pose(self):
        return (self.x, self.y, self.yaw)


@pytest.fixture
def clock(monkeypatch) -> FakeClock:
    c = FakeClock()
    monkeypatch.setattr(follower_mod, "time", c)
    return c


def distance_to_polyline(p: np.ndarray, path: np.ndarray) -> float:
    a, b = path[:-1], path[1:]
    t = np.clip(((p - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
    return float(np.linalg.norm(a + t[:, None] * (b - a) - p, axis=1).min())


def test_follows_an_l_shaped_path_and_turns_to_the_final_yaw(robot_cfg, clock):
    base = UnicycleBase(robot_cfg, clock, pose=(0.0, 0.0, 0.0))
    progress: list[dict] = []
    track: list[np.ndarray] = []
    f = PathFollower(base, robot_cfg, lambda: (track.append(np.array([base.x, base.y])), base.pose())[1])
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5]])
    r = f.follow(path, final_yaw=math.pi, on_progress=progress.append)
    fc = robot_cfg.navigation.follower
    assert r.status == "ARRIVED", r.message
    assert math.hypot(base.x - 2.0, base.y - 1.5) <= fc.goal_tolerance_m + 0.02
    yaw_err = abs((base.yaw - math.pi + math.pi) % (2 * math.pi) - math.pi)
    assert math.degrees(yaw_err) <= fc.yaw_tolerance_deg + 1.0  # + what the ramp-down coasts
    assert base.limit_violations == [] and base.max_v <= fc.cruise_speed + 1e-6
    assert base.max_omega <= fc.max_angular_speed + 1e-6
    assert base.stopped_calls >= 1 and base.target == (0.0, 0.0)
    # it took about as long as driving 3.5 m at cruise speed, plus turns
    assert 3.5 / fc.cruise_speed < clock.t < 3.5 / fc.cruise_speed + 12.0
    assert progress and progress[0]["distance_remaining"] == pytest.approx(3.5, abs=0.1)
    # the sharp corner is driven to and turned on the spot, not cut (the path bends round an obstacle)
    assert max(distance_to_polyline(p, path) for p in track) < 0.05
    assert progress[-1]["distance_remaining"] < 0.2 and {p["phase"] for p in progress} == {"drive", "rotate"}


def test_stays_close_to_the_path(robot_cfg, clock):
    base = UnicycleBase(robot_cfg, clock, pose=(0.0, 0.0, math.pi / 2))  # starts facing away (+y)
    track: list[tuple[float, float]] = []
    f = PathFollower(base, robot_cfg, lambda: (track.append((base.x, base.y)), base.pose())[1])
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    r = f.follow(path, final_yaw=None)
    assert r.status == "ARRIVED"
    deviation = max(abs(y) for _, y in track)
    assert deviation < 0.1  # turned on the spot first, then drove the line


def test_blocked_path_returns_blocked_with_the_remaining_path(robot_cfg, clock):
    base = UnicycleBase(robot_cfg, clock)
    seen: list[np.ndarray] = []

    def is_blocked(remaining: np.ndarray) -> bool:
        seen.append(remaining)
        return clock.t > 2.0

    r = PathFollower(base, robot_cfg, base.pose).follow(
        np.array([[0, 0], [5.0, 0]]), None, is_blocked=is_blocked
    )
    assert r.status == "BLOCKED" and base.target == (0.0, 0.0) and base.stopped_calls == 1
    assert 0.4 < base.x < 2.0
    first, last = seen[0], seen[-1]
    assert np.allclose(first[-1], [5.0, 0.0]) and np.allclose(last[0], [base.x, base.y], atol=0.05)


def test_cancel_timeout_lost_pose_and_fault_stop_the_base(robot_cfg, clock):
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    base = UnicycleBase(robot_cfg, clock)
    cancel = threading.Event()
    f = PathFollower(base, robot_cfg, lambda: (cancel.set() if clock.t > 1.0 else None, base.pose())[1])
    r = f.follow(path, None, cancel=cancel)
    assert r.status == "CANCELED" and base.target == (0.0, 0.0) and 1.0 <= clock.t < 1.2

    base = UnicycleBase(robot_cfg, clock)
    r = PathFollower(base, robot_cfg, base.pose).follow(path, None, timeout_s=2.0)
    assert r.status == "TIMEOUT" and base.target == (0.0, 0.0) and base.x < 5.0

    base = UnicycleBase(robot_cfg, clock)
    r = PathFollower(base, robot_cfg, lambda: None).follow(path, None, timeout_s=1.0)
    assert r.status == "TIMEOUT" and r.final_pose is None and base.max_v == 0.0  # no pose: no motion

    base = UnicycleBase(robot_cfg, clock, fault_after=10)
    r = PathFollower(base, robot_cfg, base.pose).follow(path, None)
    assert r.status == "FAULT" and "overcurrent" in r.message and base.stopped_calls == 1

    def boom():
        raise RuntimeError("tracker crashed")

    base = UnicycleBase(robot_cfg, clock)
    with pytest.raises(RuntimeError, match="tracker"):
        PathFollower(base, robot_cfg, boom).follow(path, None)
    assert base.stopped_calls == 1  # stopped on exceptions too


def test_rotate_in_place_turns_the_requested_angle(robot_cfg, clock):
    base = UnicycleBase(robot_cfg, clock, pose=(1.0, 2.0, 3.0))
    r = rotate_in_place(base, base.pose, 2 * math.pi, 0.8, cfg=robot_cfg)
    assert r.status == "ARRIVED", r.message
    assert abs((base.yaw - 3.0 + math.pi) % (2 * math.pi) - math.pi) < math.radians(6)
    assert (base.x, base.y) == (1.0, 2.0) and base.max_omega <= 0.8 + 1e-6
    assert 2 * math.pi / 0.8 < clock.t < 2 * math.pi / 0.8 + 4.0
    r = rotate_in_place(base, base.pose, -math.pi / 2, 0.8, cfg=robot_cfg)
    assert (
        r.status == "ARRIVED"
        and abs((base.yaw - (3.0 - math.pi / 2) + math.pi) % (2 * math.pi) - math.pi) < 0.1
    )
    with pytest.raises(ValueError, match="omega"):
        rotate_in_place(base, base.pose, 1.0, 99.0, cfg=robot_cfg)
    faulty = UnicycleBase(robot_cfg, clock, fault_after=3)
    assert rotate_in_place(faulty, faulty.pose, 3.0, 0.8, cfg=robot_cfg).status == "FAULT"
    assert faulty.stopped_calls == 1


def test_bad_input_is_named(robot_cfg, clock):
    base = UnicycleBase(robot_cfg, clock)
    f = PathFollower(base, robot_cfg, base.pose)
    with pytest.raises(ValueError, match="path"):
        f.follow(np.zeros((0, 2)), None)
    with pytest.raises(ValueError, match="timeout_s"):
        f.follow(np.zeros((2, 2)), None, timeout_s=0)
