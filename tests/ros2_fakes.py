"""Test doubles for the ROS 2 tests: a Base / Torso / CameraRig that record what they are told, and
a stand-in skill that drives the base until canceled. Also the processes of the two-process tests,
run as ``python tests/ros2_fakes.py ROLE DOMAIN [DOWNSCALE]`` (they print "ready" once their nodes
exist; DOWNSCALE: the fake rig's images are native / DOWNSCALE, default 8):

- ``robot``: a RobotNode on FakeBase / FakeTorso / FakeRig;
- ``mapper``: MapperNode serving DriveUntilCanceled through the robot topics;
- ``robot-kinematic``: a RobotNode on skill_fakes' kinematic base and torso (the room of
  test_find_object, start (-1.5, -1.5, 0));
- ``mapper-skill``: MapperNode serving the real FindObjectSkill, whose world model is skill_fakes'
  room with perfect localization from the robot's /odom, and an object at (2.0, 1.0, 0.8) that only
  queries naming a "spray" find.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque

import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import (
    Base,
    CameraFrame,
    CameraRig,
    DeviceStatus,
    DriveState,
    Odometry,
    RigFrames,
    Torso,
)


class FakeBase(Base):
    """Velocity follows the last command instantly; every call is logged as (monotonic t, name, v, w)."""

    def __init__(self) -> None:
        self.log: list[tuple[float, str, float, float]] = []
        self.v = self.omega = 0.0
        self.x = self.y = self.yaw = 0.0
        self._t = time.monotonic()
        self._lock = threading.Lock()

    def _integrate(self) -> None:
        now = time.monotonic()
        dt, self._t = now - self._t, now
        self.yaw += self.omega * dt
        self.x += self.v * math.cos(self.yaw) * dt
        self.y += self.v * math.sin(self.yaw) * dt

    def enable(self) -> None:
        self.log.append((time.monotonic(), "enable", 0.0, 0.0))

    def command(self, v: float, omega: float) -> None:
        with self._lock:
            self._integrate()
            self.v, self.omega = v, omega
            self.log.append((time.monotonic(), "command", v, omega))

    def stop(self) -> None:
        with self._lock:
            self._integrate()
            self.v = self.omega = 0.0
            self.log.append((time.monotonic(), "stop", 0.0, 0.0))

    def odometry(self) -> Odometry:
        with self._lock:
            self._integrate()
            return Odometry(time.monotonic(), self.x, self.y, self.yaw, self.v, self.omega)

    def status(self) -> DeviceStatus:
        return DeviceStatus(DriveState.MOVING if self.v or self.omega else DriveState.READY)

    def estop(self) -> None:
        self.stop()

    def reset_estop(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def calls(self, name: str) -> list[tuple[float, str, float, float]]:
        return [e for e in self.log if e[1] == name]


class FakeTorso(Torso):
    def __init__(self, height: float = 0.1) -> None:
        self.h = height
        self.targets: list[float] = []
        self.resets = 0

    def home(self) -> None:
        pass

    def move_to(self, height: float) -> None:
        self.targets.append(height)
        self.h = height

    def height(self) -> float:
        return self.h

    def stop(self) -> None:
        pass

    def reset(self) -> None:
        self.resets += 1

    def status(self) -> DeviceStatus:
        return DeviceStatus(DriveState.READY)


class FakeRig(CameraRig):
    """Random images (seeded per capture) at each robot.yaml camera's native size / ``downscale``;
    keeps the last captures it returned in ``captured``."""

    def __init__(self, cfg: RobotConfig, torso: Torso, downscale: int = 8) -> None:
        self.cfg, self.torso, self.downscale = cfg, torso, downscale
        self.captured: deque[RigFrames] = deque(maxlen=10)  # the latest captures
        self._n = 0

    @property
    def camera_names(self) -> list[str]:
        return list(self.cfg.camera_names)

    def capture(self) -> RigFrames:
        rng = np.random.default_rng(self._n)
        self._n += 1
        images = {}
        for cam in self.cfg.cameras:
            w, h = cam.width // self.downscale, cam.height // self.downscale
            rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
            depth = (rng.integers(0, 6000, (h, w)) / 1000.0).astype(np.float32)  # whole mm, 0 = invalid
            images[cam.name] = (rgb, depth, cam.intrinsics.matrix(1.0 / self.downscale))
        t = time.monotonic()  # the "exposure": after making the images, so latency is the link's alone
        frames = {name: CameraFrame(name, t, *img) for name, img in images.items()}
        rig = RigFrames(t, frames, self.torso.height())
        self.captured.append(rig)
        return rig


class DriveUntilCanceled:
    """Stands in for FindObjectSkill: reports progress and drives the base forward until canceled
    (then stops it and returns CANCELED), or returns NOT_FOUND after ``duration_s``."""

    def __init__(self, base: Base, duration_s: float = 30.0) -> None:
        self.base = base
        self.duration_s = duration_s
        self.last_path = None
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def run(self, goal, on_progress=None):  # noqa: ANN001, ANN201 - FindObjectSkill's signature
        from skills.find_object import ErrorCode, FindObjectResult, Progress

        t_end = time.monotonic() + min(self.duration_s, goal.timeout_s)
        code = ErrorCode.NOT_FOUND
        try:
            while time.monotonic() < t_end:
                if self._cancel.is_set():
                    code = ErrorCode.CANCELED
                    break
                self.base.command(0.3, 0.0)
                if on_progress is not None:
                    o = self.base.odometry()
                    on_progress(
                        Progress("scan", "driving", 1, 0, 0, None, 0.25, (o.x, o.y, o.yaw), None, None)
                    )
                time.sleep(0.05)
        finally:
            self.base.stop()
            self._cancel.clear()
        return FindObjectResult(goal.query, code, code.name.lower(), final_pose=(0.0, 0.0, 0.0))


SKILL_START = (-1.5, -1.5, 0.0)
SKILL_OBJECT = (2.0, 1.0, 0.8)
SKILL_TABLE = (1.85, 0.85, 2.15, 1.15)


def _skill_world(cfg: RobotConfig, client):  # noqa: ANN001, ANN202 - a RobotClient
    """skill_fakes' FakeWorldModel over the remote robot (imported here: only the skill roles need it)."""
    from skill_fakes import FakeQuery, FakeWorldModel, Room

    class OdomPose:
        """The pose FakeWorldModel reads, from the robot's wheel odometry over ROS."""

        def planar(self) -> tuple[float, float, float]:
            o = client.base.odometry()
            return o.x, o.y, o.yaw

    class SprayWorld(FakeWorldModel):
        def query(self, text: str) -> FakeQuery:
            if "spray" in text:
                return super().query(text)
            self.queries.append(text)
            return FakeQuery(text, False, None, self.score_missing)

    room = Room()
    room.add_box(SKILL_TABLE)
    return SprayWorld(cfg, OdomPose(), client.torso, room, object_point=SKILL_OBJECT)


def main(argv: list[str]) -> int:
    import signal

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from hardware.config import load_robot_config
    from hardware.ros2_robot import RobotNode, init_ros

    role, domain = argv[0], int(argv[1])
    downscale = int(argv[2]) if len(argv) > 2 else 8  # the fake rig's image size: native / downscale
    cfg = load_robot_config()
    if role.endswith(("kinematic", "skill")):
        from skill_fakes import fast_cfg

        cfg = fast_cfg(cfg, speedup=2.5)
    init_ros(cfg, domain)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        if role.startswith("robot"):
            if role == "robot":
                torso = FakeTorso()
                base = FakeBase()
            else:
                import skill_fakes

                torso = skill_fakes.FakeTorso(cfg)
                base = skill_fakes.FakeBase(cfg, SKILL_START)
            node = RobotNode(cfg, base, torso, FakeRig(cfg, torso, downscale))
            print("ready", flush=True)
            node.run(stop)
        else:
            from skills.ros2.mapper_node import MapperNode
            from skills.ros2.robot_adapter import RobotClient

            client = RobotClient(cfg)
            if role == "mapper":
                mapper = MapperNode(cfg, DriveUntilCanceled(client.base), client)
            else:
                from skills.find_object import FindObjectSettings, FindObjectSkill

                settings = FindObjectSettings(scan_omega=3.0, torso_timeout_s=3.0, grid_wait_s=2.0)
                world = _skill_world(cfg, client)
                skill = FindObjectSkill(cfg, client.base, client.torso, client.rig, world, settings)
                mapper = MapperNode(cfg, skill, client)
            ex = MultiThreadedExecutor(num_threads=4)
            ex.add_node(client)
            ex.add_node(mapper)
            threading.Thread(target=ex.spin, daemon=True).start()
            deadline = time.monotonic() + 60.0  # ready = the robot's status reaches us
            while client.link_problem() and time.monotonic() < deadline:
                time.sleep(0.05)
            print("ready", flush=True)
            stop.wait()
            ex.shutdown(timeout_sec=1.0)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
