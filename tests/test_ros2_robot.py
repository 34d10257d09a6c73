"""The robot-side node and the mapper-side robot adapter, in one process on an isolated ROS domain
(localhost discovery): sensor streams arrive intact, cmd_vel reaches the base and the base stops when
cmd_vel stops, torso commands respect the soft limits, a silent robot is a hardware fault."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from domain_coordinator import domain_id  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from ros2_fakes import FakeBase, FakeRig, FakeTorso  # noqa: E402

from hardware.bag import depth_to_mm  # noqa: E402
from hardware.errors import HardwareFault  # noqa: E402
from hardware.ros2_robot import RobotNode, init_ros  # noqa: E402
from skills.ros2.robot_adapter import RobotClient  # noqa: E402


@pytest.fixture
def ros(robot_cfg):
    with domain_id() as domain:
        init_ros(robot_cfg, domain)
        try:
            yield domain
        finally:
            rclpy.shutdown()


@pytest.fixture
def robot(robot_cfg, ros):
    """A RobotNode on fakes capturing on a background thread, and a spinning RobotClient."""
    base, torso = FakeBase(), FakeTorso(0.1)
    rig = FakeRig(robot_cfg, torso)
    node = RobotNode(robot_cfg, base, torso, rig)
    client = RobotClient(robot_cfg)
    ex = SingleThreadedExecutor()
    ex.add_node(client)
    stop = threading.Event()
    threads = [
        threading.Thread(target=node.run, args=(stop,), daemon=True),
        threading.Thread(target=ex.spin, daemon=True),
    ]
    for t in threads:
        t.start()
    try:
        yield node, client, base, torso, rig
    finally:
        stop.set()
        ex.shutdown(timeout_sec=1.0)
        for t in threads:
            t.join(timeout=3.0)
        node.destroy_node()
        client.destroy_node()


def test_captures_arrive_intact(robot, robot_cfg):
    node, client, _, torso, rig = robot
    got = [client.rig.capture() for _ in range(3)]
    stamps = [g.stamp for g in got]
    assert stamps == sorted(stamps) and len(set(stamps)) == 3
    for g in got:
        r = min(rig.captured, key=lambda r: abs(node.ros_stamp(r.stamp) - g.stamp))
        assert abs(node.ros_stamp(r.stamp) - g.stamp) < 1e-6
        assert g.torso_height == r.torso_height == torso.h
        assert sorted(g.frames) == sorted(robot_cfg.camera_names)
        for name, f in g.frames.items():
            assert np.array_equal(f.rgb, r.frames[name].rgb)
            assert np.array_equal(depth_to_mm(f.depth), depth_to_mm(r.frames[name].depth))
            assert np.array_equal(f.K, r.frames[name].K)
            assert f.depth.dtype == np.float32 and f.rgb.dtype == np.uint8
    odo = client.base.odometry()
    assert odo.stamp >= stamps[-1]  # capture() waited for odometry covering the capture


def test_base_stops_when_cmd_vel_stops(robot, robot_cfg):
    node, client, base, _, _ = robot
    client.base.odometry()  # the robot is up
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        client.base.command(0.3, 0.1)
        time.sleep(0.05)
    deadline = time.monotonic() + 2.0
    while not base.calls("stop") and time.monotonic() < deadline:
        time.sleep(0.01)
    commands, stops = base.calls("command"), base.calls("stop")
    assert len(commands) >= 8 and all((v, w) == (0.3, 0.1) for _, _, v, w in commands)
    assert len(stops) == 1 and node.watchdog_stops == 1, "exactly one stop, after the stream ended"
    delay = stops[0][0] - commands[-1][0]
    timeout = robot_cfg.base.command_timeout_s
    assert timeout <= delay <= timeout + 0.15, f"stopped {delay:.3f} s after the last cmd_vel"
    assert base.v == 0.0 and base.omega == 0.0
    client.base.stop()  # an explicit zero command: the base stands still, the watchdog has nothing to do
    time.sleep(0.6)
    assert base.calls("command")[-1][2:] == (0.0, 0.0) and node.watchdog_stops == 1


def test_torso_commands_respect_limits(robot, robot_cfg):
    _, client, _, torso, _ = robot
    client.torso.height()
    client.torso.move_to(0.25)
    deadline = time.monotonic() + 2.0
    while not torso.targets and time.monotonic() < deadline:
        time.sleep(0.01)
    assert torso.targets == [0.25]
    with pytest.raises(ValueError, match="outside the soft limits"):
        client.torso.move_to(robot_cfg.torso.max_height_m + 0.1)
    deadline = time.monotonic() + 1.0
    while abs(client.torso.height() - 0.25) > 1e-9 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert client.torso.height() == 0.25 and torso.targets == [0.25]
    client.torso.reset()  # the skill's recovery from a torso link fault, over /torso/control
    deadline = time.monotonic() + 2.0
    while not torso.resets and time.monotonic() < deadline:
        time.sleep(0.01)
    assert torso.resets == 1


def test_silent_robot_is_a_hardware_fault(robot_cfg, ros):
    cfg = robot_cfg.model_copy(update={"ros2": robot_cfg.ros2.model_copy(update={"frame_timeout_s": 0.3})})
    client = RobotClient(cfg)
    try:
        t0 = time.monotonic()
        with pytest.raises(HardwareFault, match="no camera capture from the robot node"):
            client.rig.capture()
        assert 0.3 <= time.monotonic() - t0 < 1.5
        with pytest.raises(HardwareFault, match="base reports a fault: no base status from the robot node"):
            client.base.command(0.1, 0.0)
        with pytest.raises(HardwareFault, match="odometry"):
            client.base.odometry()
    finally:
        client.destroy_node()


class FoundSkill:
    """Stands in for FindObjectSkill: finds the object at once and reports a path."""

    last_path = None

    def run(self, goal, on_progress=None):  # noqa: ANN001, ANN201
        from skills.find_object import ErrorCode, FindObjectResult

        self.last_path = np.array([[0.0, 0.0], [0.5, 1.0], [0.4, 2.0]])
        return FindObjectResult(
            goal.query, ErrorCode.NONE, "reached", np.array([1.0, 2.0, 0.5]), (0.4, 2.0, 0.0), 0.8, True,
            {}, (0.41, 2.01, 0.02),
        )  # fmt: skip

    def cancel(self) -> None:
        pass


def test_mapper_node_publishes_the_map_and_the_result(robot, robot_cfg):
    from types import SimpleNamespace

    from geometry_msgs.msg import PointStamped
    from nav_msgs.msg import OccupancyGrid, Path
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2
    from visualization_msgs.msg import MarkerArray

    from mapping.splat.model import GaussianSnapshot
    from nav.occupancy import OccupancyGrid as Grid
    from skills.ros2 import conversions as c
    from skills.ros2.action_client import FindObjectClient
    from skills.ros2.mapper_node import LATCHED_QOS, MapperNode

    _, client, _, _, _ = robot
    rng = np.random.default_rng(3)
    n = 50
    snap = GaussianSnapshot(
        *(rng.random(s, dtype=np.float32) for s in ((n, 3), (n, 3), (n, 4), (n,), (n, 3)))
    )
    relevancy = rng.random(n, dtype=np.float32)
    grid = Grid(rng.choice(np.array([-1, 0, 100], np.int8), (20, 30)), 0.05, (-0.5, -0.75))
    world = SimpleNamespace(
        mapper=SimpleNamespace(gaussians=lambda: snap),
        last_query=SimpleNamespace(relevancy=relevancy),
        occupancy=lambda: (grid, grid),
    )
    cfg = robot_cfg.model_copy(
        update={"ros2": robot_cfg.ros2.model_copy(update={"map_publish_period_s": 0.2})}
    )
    mapper = MapperNode(cfg, FoundSkill(), client, world)
    sub = Node("test_subscriber")
    got: dict[str, list] = {k: [] for k in ("cloud", "map", "plan", "point", "markers")}
    sub.create_subscription(PointCloud2, "/legs/gaussians", got["cloud"].append, 1)
    sub.create_subscription(OccupancyGrid, "/map", got["map"].append, LATCHED_QOS)
    sub.create_subscription(Path, "/plan", got["plan"].append, LATCHED_QOS)
    sub.create_subscription(PointStamped, "/find_object/object_point", got["point"].append, LATCHED_QOS)
    sub.create_subscription(MarkerArray, "/find_object/markers", got["markers"].append, LATCHED_QOS)
    ex = SingleThreadedExecutor()
    ex.add_node(mapper)
    ex.add_node(sub)
    threading.Thread(target=ex.spin, daemon=True).start()
    try:
        finder = FindObjectClient(sub)
        assert finder.wait_for_server(10.0)
        r = finder.find("red mug")
        assert r["success"] and r["error_code"] == "NONE" and r["object_point"] == [1.0, 2.0, 0.5]
        assert r["goal_pose"] == pytest.approx([0.4, 2.0, 0.0]) and r["final_pose"] == pytest.approx(
            [0.41, 2.01, 0.02]
        )
        deadline = time.monotonic() + 5.0
        while not all(got.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert all(got.values()), {k: len(v) for k, v in got.items()}
        back, rel = c.gaussians_from_cloud(got["cloud"][-1])
        assert np.array_equal(back.means, snap.means) and np.array_equal(rel, relevancy)
        assert np.array_equal(c.occupancy_grid_from_msg(got["map"][-1]).data, grid.data)
        assert np.array_equal(c.path_from_msg(got["plan"][-1]), [[0.0, 0.0], [0.5, 1.0], [0.4, 2.0]])
        p = got["point"][-1].point
        assert (p.x, p.y, p.z, got["point"][-1].header.frame_id) == (1.0, 2.0, 0.5, "map")
        texts = [m.text for m in got["markers"][-1].markers if m.text]
        assert texts == ["red mug 0.80 (NONE)"]
    finally:
        ex.shutdown(timeout_sec=1.0)
        mapper.destroy_node()
        sub.destroy_node()
