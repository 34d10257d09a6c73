"""ROS 2 message conversions round-trip exactly (no ROS graph needed: messages are plain objects)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from hardware.interfaces import Odometry  # noqa: E402
from mapping.splat.model import GaussianSnapshot  # noqa: E402
from nav.occupancy import OccupancyGrid  # noqa: E402
from skills.ros2 import conversions as c  # noqa: E402

STAMP = 1797215923.123456789  # wall-clock-sized: float64 keeps ~0.2 us here


@pytest.fixture
def rng():
    return np.random.default_rng(7)


@pytest.mark.parametrize(
    ("dtype", "shape", "encoding"),
    [
        (np.uint8, (120, 212, 3), "rgb8"),
        (np.uint16, (120, 212), "16UC1"),
        (np.float32, (45, 80), "32FC1"),
        (np.uint8, (45, 80), "mono8"),
    ],
)
def test_image_round_trip(rng, dtype, shape, encoding):
    if dtype is np.float32:
        img = rng.standard_normal(shape).astype(np.float32)
        img[0, 0] = np.nan  # invalid depth survives too
    else:
        img = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True, dtype=dtype)
    msg = c.image_msg(img, STAMP, "front_optical_frame")
    assert (msg.encoding, msg.height, msg.width, msg.header.frame_id) == (
        encoding,
        shape[0],
        shape[1],
        "front_optical_frame",
    )
    back = c.image_from_msg(msg)
    assert back.dtype == img.dtype and back.shape == img.shape
    assert np.array_equal(back, img, equal_nan=True)
    assert abs(c.from_time(msg.header.stamp) - STAMP) < 1e-6


def test_image_honours_padding_and_big_endian(rng):
    img = rng.integers(0, 65535, (6, 5), dtype=np.uint16)
    msg = c.image_msg(img, 0.0, "f")
    # another driver's layout: big-endian rows padded to 16 bytes
    raw = np.zeros((6, 16), np.uint8)
    raw[:, :10] = img.astype(">u2").view(np.uint8).reshape(6, 10)
    msg.is_bigendian, msg.step = 1, 16
    msg.data = c._bytes_field(raw.tobytes())
    assert np.array_equal(c.image_from_msg(msg), img)


def test_image_rejects_what_has_no_encoding():
    with pytest.raises(ValueError, match="no ROS encoding"):
        c.image_msg(np.zeros((4, 4, 3), np.float64), 0.0, "f")
    msg = c.image_msg(np.zeros((4, 4), np.uint8), 0.0, "f")
    msg.encoding = "bayer_rggb8"
    with pytest.raises(ValueError, match="bayer_rggb8"):
        c.image_from_msg(msg)


def test_camera_info_round_trip(robot_cfg):
    cam = robot_cfg.cameras[1]
    cal = c.CameraCalibration(
        cam.intrinsics.matrix(0.25), cam.width // 4, cam.height // 4, (0.1, -0.02, 1e-3, 0, 3e-4)
    )
    msg = c.camera_info_msg(cal, STAMP, "left_optical_frame")
    assert msg.distortion_model == "plumb_bob" and list(msg.p[:3]) == list(cal.K[0])
    back = c.camera_info_from_msg(msg)
    assert np.array_equal(back.K, cal.K)
    assert (back.width, back.height, back.distortion) == (cal.width, cal.height, cal.distortion)


def test_odometry_and_joint_state_round_trip():
    for yaw in (0.0, 1.0, -2.9, np.pi - 1e-9):
        odo = Odometry(STAMP, 1.5, -2.25, yaw, 0.3, -0.4)
        back = c.odometry_from_msg(c.odometry_msg(odo))
        assert (back.x, back.y, back.v, back.omega) == (odo.x, odo.y, odo.v, odo.omega)
        assert back.yaw == pytest.approx(yaw, abs=1e-12) and abs(back.stamp - STAMP) < 1e-6
    msg = c.torso_joint_msg(0.1234, STAMP)
    assert c.torso_height_from_msg(msg) == 0.1234
    msg.name = ["head_pan_joint"]
    assert c.torso_height_from_msg(msg) is None


def test_gaussian_cloud_round_trip(rng):
    n = 1000
    snap = GaussianSnapshot(
        means=rng.standard_normal((n, 3)).astype(np.float32),
        scales=rng.random((n, 3), dtype=np.float32) * 0.1,
        quats=rng.standard_normal((n, 4)).astype(np.float32),
        opacities=rng.random(n, dtype=np.float32),
        colors=rng.random((n, 3), dtype=np.float32),
    )
    relevancy = rng.random(n, dtype=np.float32)
    msg = c.gaussians_cloud_msg(snap, relevancy, STAMP)
    assert msg.width == n and msg.header.frame_id == "map"
    assert [f.name for f in msg.fields] == list(c.GAUSSIAN_FIELDS)
    back, rel = c.gaussians_from_cloud(msg)
    for name in ("means", "scales", "quats", "opacities", "colors"):
        assert np.array_equal(getattr(back, name), getattr(snap, name)), name
    assert np.array_equal(rel, relevancy)
    # the packed RViz colour is the 8-bit rounding of the exact one
    packed = c.cloud_from_msg(msg)["rgb"].view(np.uint32)
    assert np.array_equal(packed >> 16 & 255, np.round(snap.colors[:, 0] * 255).astype(np.uint32))
    _, rel = c.gaussians_from_cloud(c.gaussians_cloud_msg(snap, None, STAMP))
    assert np.isnan(rel).all()
    with pytest.raises(ValueError, match="relevancy must be"):
        c.gaussians_cloud_msg(snap, relevancy[:-1], STAMP)


def test_occupancy_grid_round_trip(rng):
    data = rng.choice(np.array([-1, 0, 100], np.int8), (37, 53))
    grid = OccupancyGrid(data, 0.05, (-1.234, 2.5))
    msg = c.occupancy_grid_msg(grid, STAMP)
    assert (msg.info.width, msg.info.height, msg.header.frame_id) == (53, 37, "map")
    # ROS layout: row-major from the origin cell, x along a row
    assert msg.data[1] == data[0, 1] and msg.data[53] == data[1, 0]
    back = c.occupancy_grid_from_msg(msg)
    assert np.array_equal(back.data, grid.data) and back.data.dtype == np.int8
    assert back.resolution == 0.05 and back.origin == grid.origin  # float32 field, same decimal back
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = 0.3826834, 0.9238795
    with pytest.raises(ValueError, match="rotated"):
        c.occupancy_grid_from_msg(msg)


def test_path_and_pose_round_trip(rng):
    xy = rng.standard_normal((9, 2))
    msg = c.path_msg(xy, STAMP)
    assert np.array_equal(c.path_from_msg(msg), xy)
    yaw0 = c.quaternion_yaw(msg.poses[0].pose.orientation)
    assert yaw0 == pytest.approx(np.arctan2(*(xy[1] - xy[0])[::-1]))
    assert c.path_from_msg(c.path_msg(np.zeros((0, 2)), STAMP)).shape == (0, 2)
    x, y, yaw = c.pose2d_from_msg(c.pose_stamped(1.0, -2.0, 0.7, STAMP))
    assert (x, y) == (1.0, -2.0) and yaw == pytest.approx(0.7, abs=1e-12)
    p = c.point_stamped(np.array([0.1, 0.2, 0.3]), STAMP)
    assert (p.point.x, p.point.y, p.point.z, p.header.frame_id) == (0.1, 0.2, 0.3, "map")
