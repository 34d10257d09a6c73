"""ROS 2 messages (rclpy) <-> numpy arrays and the project's types.

Every pair round-trips exactly: pixels, depth, cell values, Gaussian parameters, positions and
path points bit for bit; stamps to the nanosecond; yaw through its quaternion to ~1e-16 rad; float32
message fields (OccupancyGrid resolution) back to the shortest decimal of their float32 value
(0.05 -> 0.05). Encodings and frames follow hardware/bag.py,
so a live stream and a recorded bag carry the same messages:

- colour ``rgb8`` (H, W, 3) uint8; depth ``16UC1`` (H, W) uint16 millimetres, 0 = invalid (also
  ``32FC1`` (H, W) float32 metres and ``mono8``); frame ``<cam>_optical_frame`` (OpenCV axes).
- wheel odometry ``odom`` -> ``base_link``; torso ``sensor_msgs/JointState`` joint ``torso_lift_joint``.
- map products (Gaussians, occupancy, paths, goals) in ``map`` (z up, floor z = 0).
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PointStamped, Pose, PoseStamped, Quaternion
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from nav_msgs.msg import Odometry as OdometryMsg
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from std_msgs.msg import Header

from hardware.bag import TORSO_JOINT
from hardware.interfaces import Odometry
from nav.occupancy import OccupancyGrid as Grid

if TYPE_CHECKING:
    from mapping.splat.model import GaussianSnapshot

MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"

# encoding -> (numpy dtype, channels)
_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "16UC1": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
}


def optical_frame(camera: str) -> str:
    """The optical frame id of a robot.yaml camera."""
    return f"{camera}_optical_frame"


# ---- stamps and headers --------------------------------------------------------------------------
def to_time(t: float) -> Time:
    """builtin_interfaces/Time of ``t`` seconds (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp: Time) -> float:
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def header(t: float, frame_id: str) -> Header:
    return Header(stamp=to_time(t), frame_id=frame_id)


def _bytes_field(buf: bytes | np.ndarray) -> array.array:
    """A uint8[] message field from raw bytes (array('B') takes the setter's fast path)."""
    out = array.array("B")
    out.frombytes(buf if isinstance(buf, bytes) else np.ascontiguousarray(buf).tobytes())
    return out


# ---- images --------------------------------------------------------------------------------------
def image_msg(img: np.ndarray, t: float, frame_id: str) -> Image:
    """sensor_msgs/Image of (H, W, 3) uint8 (rgb8), (H, W) uint8 (mono8), (H, W) uint16 (16UC1) or
    (H, W) float32 (32FC1); little-endian, rows unpadded."""
    img = np.asarray(img)
    # (dtype, ndim, channels) -> encoding; only (H, W, 3) is a colour layout
    layout = (img.dtype, img.ndim, img.shape[2] if img.ndim == 3 else 1)
    encoding = {(dt, 3 if ch == 3 else 2, ch): e for e, (dt, ch) in _ENCODINGS.items()}.get(layout)
    if encoding is None:
        raise ValueError(
            f"image of shape {img.shape} and dtype {img.dtype} has no ROS encoding; expected (H, W, 3) "
            "uint8, (H, W) uint8, (H, W) uint16 or (H, W) float32"
        )
    dtype, ch = _ENCODINGS[encoding]
    h, w = img.shape[:2]
    data = np.ascontiguousarray(img, dtype=img.dtype.newbyteorder("<"))
    return Image(
        header=header(t, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * ch * dtype.itemsize,
        data=_bytes_field(data),
    )


def image_from_msg(msg: Image) -> np.ndarray:
    """The array of a sensor_msgs/Image (a copy; honours ``step`` padding and ``is_bigendian``)."""
    if msg.encoding not in _ENCODINGS:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}; supported: {sorted(_ENCODINGS)}")
    dtype, ch = _ENCODINGS[msg.encoding]
    dtype = dtype.newbyteorder(">" if msg.is_bigendian else "<")
    row = msg.width * ch * dtype.itemsize
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ValueError(
            f"image {msg.width}x{msg.height} {msg.encoding}: step {msg.step} / {len(msg.data)} data bytes "
            f"too small (need step >= {row})"
        )
    raw = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    px = raw[:, :row].copy().view(dtype).astype(dtype.newbyteorder("="))
    return px.reshape(msg.height, msg.width, ch) if ch > 1 else px.reshape(msg.height, msg.width)


@dataclass(frozen=True)
class CameraCalibration:
    """What a sensor_msgs/CameraInfo says: K (3, 3) pinhole intrinsics at (width, height) pixels,
    plumb-bob distortion (k1, k2, p1, p2, k3)."""

    K: np.ndarray
    width: int
    height: int
    distortion: tuple[float, ...]


def camera_info_msg(cal: CameraCalibration, t: float, frame_id: str) -> CameraInfo:
    """sensor_msgs/CameraInfo of an unrectified pinhole camera (R = I, P = [K | 0])."""
    K = np.asarray(cal.K, np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got {K.shape}")
    P = np.zeros((3, 4))
    P[:, :3] = K
    msg = CameraInfo(header=header(t, frame_id), height=int(cal.height), width=int(cal.width))
    msg.distortion_model = "plumb_bob"
    msg.d = array.array("d", cal.distortion)
    msg.k = K.reshape(-1)
    msg.r = np.eye(3).reshape(-1)
    msg.p = P.reshape(-1)
    return msg


def camera_info_from_msg(msg: CameraInfo) -> CameraCalibration:
    return CameraCalibration(
        K=np.array(msg.k, np.float64).reshape(3, 3),
        width=int(msg.width),
        height=int(msg.height),
        distortion=tuple(float(v) for v in msg.d),
    )


# ---- odometry and joints -------------------------------------------------------------------------
def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw (rad) of a quaternion (rotation about z; roll and pitch are ignored)."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def odometry_msg(odo: Odometry) -> OdometryMsg:
    """nav_msgs/Odometry: pose of ``base_link`` in ``odom``, twist in ``base_link``."""
    msg = OdometryMsg(header=header(odo.stamp, ODOM_FRAME), child_frame_id=BASE_FRAME)
    msg.pose.pose.position = Point(x=float(odo.x), y=float(odo.y), z=0.0)
    msg.pose.pose.orientation = yaw_quaternion(odo.yaw)
    msg.twist.twist.linear.x = float(odo.v)
    msg.twist.twist.angular.z = float(odo.omega)
    return msg


def odometry_from_msg(msg: OdometryMsg) -> Odometry:
    p, tw = msg.pose.pose.position, msg.twist.twist
    yaw = quaternion_yaw(msg.pose.pose.orientation)
    return Odometry(from_time(msg.header.stamp), p.x, p.y, yaw, tw.linear.x, tw.angular.z)


def torso_joint_msg(height: float, t: float, velocity: float | None = None) -> JointState:
    """sensor_msgs/JointState of the torso lift (``torso_lift_joint`` position in metres)."""
    msg = JointState(header=header(t, BASE_FRAME), name=[TORSO_JOINT])
    msg.position = array.array("d", [float(height)])
    if velocity is not None:
        msg.velocity = array.array("d", [float(velocity)])
    return msg


def torso_height_from_msg(msg: JointState) -> float | None:
    """The torso height (m) in a JointState, None when it does not name ``torso_lift_joint``."""
    names = list(msg.name)
    if TORSO_JOINT not in names or len(msg.position) != len(names):
        return None
    return float(msg.position[names.index(TORSO_JOINT)])


# ---- point clouds --------------------------------------------------------------------------------
_NP_TO_FIELD = {
    np.dtype(np.int8): PointField.INT8,
    np.dtype(np.uint8): PointField.UINT8,
    np.dtype(np.int16): PointField.INT16,
    np.dtype(np.uint16): PointField.UINT16,
    np.dtype(np.int32): PointField.INT32,
    np.dtype(np.uint32): PointField.UINT32,
    np.dtype(np.float32): PointField.FLOAT32,
    np.dtype(np.float64): PointField.FLOAT64,
}
_FIELD_TO_NP = {v: k for k, v in _NP_TO_FIELD.items()}


def cloud_msg(points: np.ndarray, t: float, frame_id: str) -> PointCloud2:
    """sensor_msgs/PointCloud2 (unorganized: height 1) of a structured array (N,) of scalar fields."""
    if points.dtype.names is None:
        raise ValueError("cloud_msg needs a structured array (named fields)")
    fields = []
    for name in points.dtype.names:
        dt, offset = points.dtype.fields[name][:2]
        if dt.base.newbyteorder("=") not in _NP_TO_FIELD or dt.shape:
            raise ValueError(f"point field {name!r} has unsupported dtype {dt}")
        datatype = _NP_TO_FIELD[dt.newbyteorder("=")]
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=1))
    data = np.ascontiguousarray(points).view(np.uint8)
    return PointCloud2(
        header=header(t, frame_id),
        height=1,
        width=len(points),
        fields=fields,
        is_bigendian=False,
        point_step=points.dtype.itemsize,
        row_step=points.dtype.itemsize * len(points),
        data=_bytes_field(data.tobytes()),
        is_dense=True,
    )


def cloud_from_msg(msg: PointCloud2) -> np.ndarray:
    """The structured array (height * width,) of a PointCloud2 (a copy)."""
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if f.datatype not in _FIELD_TO_NP or f.count != 1:
            raise ValueError(f"point field {f.name!r}: datatype {f.datatype} count {f.count} unsupported")
        names.append(f.name)
        formats.append(_FIELD_TO_NP[f.datatype].newbyteorder(">" if msg.is_bigendian else "<"))
        offsets.append(f.offset)
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step})
    n = msg.width * msg.height
    raw = np.frombuffer(msg.data, np.uint8, count=msg.row_step * msg.height)
    rows = raw.reshape(msg.height, msg.row_step)
    return rows[:, : msg.point_step * msg.width].copy().view(dt).reshape(n)


# x y z, packed rgb (PCL/RViz convention: 0x00RRGGBB bits in a float32), exact colours, opacity,
# scales (std-devs, m), rotation wxyz, relevancy of the last query (NaN before any query).
GAUSSIAN_FIELDS = (
    "x", "y", "z", "rgb", "r", "g", "b", "opacity",
    "scale_x", "scale_y", "scale_z", "rot_w", "rot_x", "rot_y", "rot_z", "relevancy",
)  # fmt: skip
_GAUSSIAN_DTYPE = np.dtype([(n, "<f4") for n in GAUSSIAN_FIELDS])


def gaussians_cloud_msg(snap: GaussianSnapshot, relevancy: np.ndarray | None, t: float) -> PointCloud2:
    """The map's Gaussians as a PointCloud2 in ``map`` (fields GAUSSIAN_FIELDS, float32).

    relevancy: (N,) per-Gaussian relevancy of the last query, or None (the field is NaN).
    """
    n = len(snap.means)
    if relevancy is not None and np.shape(relevancy) != (n,):
        raise ValueError(f"relevancy must be ({n},) like the Gaussians, got {np.shape(relevancy)}")
    pts = np.empty(n, _GAUSSIAN_DTYPE)
    for i, c in enumerate("xyz"):
        pts[c] = snap.means[:, i]
    rgb8 = np.clip(np.round(np.asarray(snap.colors, np.float64) * 255.0), 0, 255).astype(np.uint32)
    pts["rgb"] = ((rgb8[:, 0] << 16) | (rgb8[:, 1] << 8) | rgb8[:, 2]).view(np.float32)
    for i, c in enumerate("rgb"):
        pts[c] = snap.colors[:, i]
    pts["opacity"] = snap.opacities
    for i, c in enumerate("xyz"):
        pts[f"scale_{c}"] = snap.scales[:, i]
    for i, c in enumerate("wxyz"):
        pts[f"rot_{c}"] = snap.quats[:, i]
    pts["relevancy"] = np.nan if relevancy is None else relevancy
    return cloud_msg(pts, t, MAP_FRAME)


def gaussians_from_cloud(msg: PointCloud2) -> tuple[GaussianSnapshot, np.ndarray]:
    """(snapshot, relevancy (N,) float32) of a cloud made by :func:`gaussians_cloud_msg`."""
    # Imported here: the robot-side node uses this module and must not load torch (mapping.splat).
    from mapping.splat.model import GaussianSnapshot

    pts = cloud_from_msg(msg)
    missing = [n for n in GAUSSIAN_FIELDS if n not in (pts.dtype.names or ())]
    if missing:
        raise ValueError(f"point cloud lacks the Gaussian fields {missing}")

    def cols(*names: str) -> np.ndarray:
        return np.stack([pts[n] for n in names], axis=1).astype(np.float32)

    snap = GaussianSnapshot(
        means=cols("x", "y", "z"),
        scales=cols("scale_x", "scale_y", "scale_z"),
        quats=cols("rot_w", "rot_x", "rot_y", "rot_z"),
        opacities=pts["opacity"].astype(np.float32),
        colors=cols("r", "g", "b"),
    )
    return snap, pts["relevancy"].astype(np.float32)


# ---- occupancy grids, paths, poses ---------------------------------------------------------------
def _from_float32(v: float) -> float:
    """The shortest decimal that a float32 field holds (float32(0.05) -> 0.05)."""
    return float(str(np.float32(v)))


def occupancy_grid_msg(grid: Grid, t: float) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid in ``map``: row-major from the origin cell, row = y, col = x, like Grid."""
    data = np.asarray(grid.data)
    if data.ndim != 2 or data.dtype != np.int8:
        raise ValueError(f"grid data must be (H, W) int8, got {data.shape} {data.dtype}")
    h, w = data.shape
    info = MapMetaData(resolution=float(grid.resolution), width=w, height=h)
    info.map_load_time = to_time(t)
    info.origin = Pose(position=Point(x=float(grid.origin[0]), y=float(grid.origin[1]), z=0.0))
    msg = OccupancyGrid(header=header(t, MAP_FRAME), info=info)
    out = array.array("b")
    out.frombytes(np.ascontiguousarray(data).tobytes())
    msg.data = out
    return msg


def occupancy_grid_from_msg(msg: OccupancyGrid) -> Grid:
    q = msg.info.origin.orientation
    if abs(quaternion_yaw(q)) > 1e-9 or abs(q.x) > 1e-9 or abs(q.y) > 1e-9:
        raise ValueError("occupancy grid origin is rotated; only axis-aligned grids are supported")
    h, w = msg.info.height, msg.info.width
    if len(msg.data) != h * w:
        raise ValueError(f"occupancy grid {w}x{h} carries {len(msg.data)} cells")
    data = np.frombuffer(msg.data, np.int8, count=h * w).reshape(h, w).copy()
    o = msg.info.origin.position
    return Grid(data=data, resolution=_from_float32(msg.info.resolution), origin=(o.x, o.y))


def pose_stamped(x: float, y: float, yaw: float, t: float, z: float = 0.0) -> PoseStamped:
    """A planar pose (x, y, yaw) in ``map`` as PoseStamped."""
    return PoseStamped(
        header=header(t, MAP_FRAME),
        pose=Pose(position=Point(x=float(x), y=float(y), z=float(z)), orientation=yaw_quaternion(float(yaw))),
    )


def pose2d_from_msg(msg: PoseStamped) -> tuple[float, float, float]:
    p = msg.pose.position
    return (p.x, p.y, quaternion_yaw(msg.pose.orientation))


def point_stamped(xyz: np.ndarray, t: float) -> PointStamped:
    x, y, z = (float(v) for v in xyz)
    return PointStamped(header=header(t, MAP_FRAME), point=Point(x=x, y=y, z=z))


def path_msg(xy: np.ndarray, t: float) -> Path:
    """nav_msgs/Path in ``map`` of waypoints (M, 2); each pose faces the next waypoint (the last
    keeps the previous heading)."""
    xy = np.asarray(xy, np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"path must be (M, 2), got {xy.shape}")
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)[: len(xy)]
    poses = [pose_stamped(x, y, a, t) for (x, y), a in zip(xy, yaw, strict=True)]
    return Path(header=header(t, MAP_FRAME), poses=poses)


def path_from_msg(msg: Path) -> np.ndarray:
    """Waypoints (M, 2) of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], np.float64).reshape(-1, 2)
