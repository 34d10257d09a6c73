"""The path follower drives the simulated Fetch (real CANopen driver -> emulated drives -> MuJoCo)
along a two-segment path in the kitchen on wheel odometry; the true pose checks the arrival."""

from __future__ import annotations

import math
import time

import numpy as np

from nav.follower import PathFollower
from sim.scene import load_scene


def test_follower_drives_the_simulated_robot_along_a_two_segment_path(robot_cfg):
    from sim.robot import SimRobot

    scene = load_scene("kitchen")
    start = (6.5, 3.6, math.pi)  # facing west, towards the island (its east end at x = 5.2)
    path = np.array([[6.5, 3.6], [5.75, 3.6], [5.75, 2.4]])  # west, then south along the island
    final_yaw = -math.pi / 2
    with SimRobot(scene, robot_cfg, start=start, downscale=8) as robot:
        base = robot.base
        # Anchor wheel odometry (odom frame) to the map with the start pose: the test knows it.
        o0 = base.odometry()
        dyaw = start[2] - o0.yaw
        c, s = math.cos(dyaw), math.sin(dyaw)

        def pose_fn() -> tuple[float, float, float]:
            o = base.odometry()
            dx, dy = o.x - o0.x, o.y - o0.y
            return (start[0] + c * dx - s * dy, start[1] + s * dx + c * dy, o.yaw + dyaw)

        t0 = time.monotonic()
        result = PathFollower(base, robot_cfg, pose_fn).follow(path, final_yaw, timeout_s=30.0)
        elapsed = time.monotonic() - t0
        time.sleep(0.3)  # let the drives ramp to a stop
        x, y, yaw = robot.world.base_pose()
        v, _ = robot.world.base_velocity()
    assert result.status == "ARRIVED", result.message
    assert math.hypot(x - path[-1, 0], y - path[-1, 1]) < 0.15
    assert abs((yaw - final_yaw + math.pi) % (2 * math.pi) - math.pi) < math.radians(10)
    assert abs(v) < 0.02  # left stopped
    assert elapsed < 25.0
