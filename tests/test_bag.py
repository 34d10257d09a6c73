"""ROS 2 bag recording: standard types, exact round trip, readable after an interrupted recording."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from hardware.bag import (
    BagWriter,
    PoseReading,
    TorsoReading,
    depth_to_mm,
    matrix_to_pose,
    pose_to_matrix,
    read_bag,
)
from hardware.config import rpy_to_matrix
from hardware.interfaces import CameraFrame, Odometry, RigFrames


def _rig(t: float, torso: float, rng: np.random.Generator) -> RigFrames:
    frames = {}
    for name, (w, h) in (("front", (32, 24)), ("left", (40, 20))):
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 8.0, (h, w)).astype(np.float32)
        depth[rng.random((h, w)) < 0.1] = 0.0
        K = np.array([[30.0, 0, w / 2 - 0.5], [0, 30.0, h / 2 - 0.5], [0, 0, 1]])
        frames[name] = CameraFrame(name, t, rgb, depth, K)
    return RigFrames(t, frames, torso)


def test_round_trip_is_exact_to_the_millimetre(tmp_path):
    rng = np.random.default_rng(0)
    rigs = [_rig(10.0 + 0.2 * i, 0.05 * i, rng) for i in range(4)]
    odos = [Odometry(10.0 + 0.1 * i, 0.1 * i, -0.05 * i, 0.3 - 0.2 * i, 0.5, -0.2) for i in range(8)]
    T_gt = np.eye(4)
    T_gt[:3, :3] = rpy_to_matrix(0.1, -0.4, 2.5)
    T_gt[:3, 3] = [1.0, 2.0, 0.5]
    with BagWriter(tmp_path / "bag") as w:
        for i, rig in enumerate(rigs):
            w.write_odometry(odos[2 * i])
            w.write_odometry(odos[2 * i + 1])
            w.write_rig(rig)
        w.write_pose("/ground_truth/base", 10.0, T_gt)
    out = list(read_bag(tmp_path / "bag"))
    got_rigs = [r for r in out if isinstance(r, RigFrames)]
    got_odo = [r for r in out if isinstance(r, Odometry)]
    assert len(got_rigs) == 4 and len(got_odo) == 8
    assert sum(isinstance(r, TorsoReading) for r in out) == 4
    for a, b in zip(rigs, got_rigs, strict=True):
        assert b.stamp == pytest.approx(a.stamp, abs=1e-9) and b.torso_height == pytest.approx(a.torso_height)
        for name in a.frames:
            fa, fb = a.frames[name], b.frames[name]
            assert np.array_equal(fa.rgb, fb.rgb)
            assert np.array_equal(depth_to_mm(fa.depth), depth_to_mm(fb.depth))
            assert np.abs(fa.depth - fb.depth).max() <= 0.0005 + 1e-6
            assert np.allclose(fa.K, fb.K)
    for a, b in zip(odos, got_odo, strict=True):
        assert (b.x, b.y, b.v, b.omega) == pytest.approx((a.x, a.y, a.v, a.omega))
        assert b.yaw == pytest.approx(a.yaw)
    (pose,) = [r for r in out if isinstance(r, PoseReading)]
    assert np.allclose(pose.T, T_gt, atol=1e-9)


def test_bag_uses_standard_types_and_mcap(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        w.write_rig(_rig(1.0, 0.1, np.random.default_rng(1)))
    assert list((tmp_path / "bag").glob("*.mcap"))
    with Reader(tmp_path / "bag") as r:
        types = {c.topic: c.msgtype for c in r.connections}
    assert types["/front/color/image_raw"] == "sensor_msgs/msg/Image"
    assert types["/front/color/camera_info"] == "sensor_msgs/msg/CameraInfo"
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"


def test_interrupted_recording_keeps_what_was_written(tmp_path):
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "bag") as w:
        w.write_rig(_rig(1.0, 0.0, np.random.default_rng(2)))
        raise RuntimeError("operator pressed ctrl-c")
    assert sum(isinstance(r, RigFrames) for r in read_bag(tmp_path / "bag")) == 1


@pytest.mark.parametrize("rpy", [(0, 0, 0), (np.pi, 0, 0), (0, np.pi, 0), (0, 0, np.pi), (0.3, -1.2, 2.9)])
def test_pose_conversion_round_trips_every_rotation(rpy):
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(*rpy)
    T[:3, 3] = [0.1, -2, 3]
    assert np.allclose(pose_to_matrix(matrix_to_pose(T)), T, atol=1e-12)


def test_depth_to_mm_handles_invalid_values():
    d = np.array([[0.0, np.nan, np.inf, -1.0, 1.2344, 70.0]], np.float32)
    assert depth_to_mm(d).tolist() == [[0, 0, 0, 0, 1234, 65535]]
