"""Recording and replaying robot data as ROS 2 bags (MCAP, standard message types, via rosbags).

A bag holds what the robot's sensors give, nothing more:

| topic                          | type                    | content                                   |
|--------------------------------|-------------------------|-------------------------------------------|
| ``/<cam>/color/image_raw``     | sensor_msgs/Image       | rgb8, frame ``<cam>_optical_frame``       |
| ``/<cam>/depth/image_raw``     | sensor_msgs/Image       | 16UC1 millimetres, 0 = invalid            |
| ``/<cam>/color/camera_info``   | sensor_msgs/CameraInfo  | K, plumb-bob distortion, size             |
| ``/odom``                      | nav_msgs/Odometry       | wheel odometry, ``odom`` -> ``base_link`` |
| ``/joint_states``              | sensor_msgs/JointState  | ``torso_lift_joint`` position (m)         |

Frames of one rig capture share a stamp. Poses (e.g. simulator ground truth, written by evaluation
code into a *separate* bag) use geometry_msgs/PoseStamped via :meth:`BagWriter.write_pose`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hardware.interfaces import CameraFrame, Odometry, RigFrames

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types
TORSO_JOINT = "torso_lift_joint"


def _stamp(t: float):
    sec = int(np.floor(t))
    return _T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def _header(t: float, frame_id: str):
    return _T["std_msgs/msg/Header"](stamp=_stamp(t), frame_id=frame_id)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def matrix_to_pose(T: np.ndarray):
    """geometry_msgs/Pose of a 4x4 rigid transform."""
    R = T[:3, :3]
    # Shepperd's method: numerically stable for every rotation.
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    x, y, z = (float(v) for v in T[:3, 3])
    return _T["geometry_msgs/msg/Pose"](
        position=_T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=_T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def pose_to_matrix(pose) -> np.ndarray:
    """4x4 rigid transform of a geometry_msgs/Pose."""
    o, p = pose.orientation, pose.position
    x, y, z, w = o.x, o.y, o.z, o.w
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [p.x, p.y, p.z]
    return T


def image_msg(t: float, frame_id: str, img: np.ndarray, encoding: str):
    """sensor_msgs/Image from (H, W, 3) uint8 (``rgb8``) or (H, W) uint16 (``16UC1``)."""
    h, w = img.shape[:2]
    data = np.ascontiguousarray(img)
    return _T["sensor_msgs/msg/Image"](
        header=_header(t, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * data.itemsize * (3 if data.ndim == 3 else 1),
        data=data.view(np.uint8).reshape(-1),
    )


def image_from_msg(msg) -> np.ndarray:
    """(H, W, 3) uint8 for rgb8, (H, W) uint16 for 16UC1 (little-endian); other encodings raise."""
    if msg.encoding == "rgb8":
        return np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, 3).copy()
    if msg.encoding == "16UC1":
        dt = np.dtype(">u2" if msg.is_bigendian else "<u2")
        return np.asarray(msg.data, np.uint8).view(dt).reshape(msg.height, msg.width).astype(np.uint16)
    raise ValueError(f"unsupported image encoding {msg.encoding!r} (expected rgb8 or 16UC1)")


def depth_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) float32 metres (0 = invalid) -> uint16 millimetres (0 = invalid, saturating at 65.535 m)."""
    d = np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.round(d * 1000.0), 0, 65535).astype(np.uint16)


def camera_info_msg(t: float, frame_id: str, K: np.ndarray, width: int, height: int, distortion) -> object:
    P = np.zeros((3, 4))
    P[:, :3] = K
    return _T["sensor_msgs/msg/CameraInfo"](
        header=_header(t, frame_id),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.asarray(distortion, np.float64),
        k=np.asarray(K, np.float64).reshape(-1),
        r=np.eye(3).reshape(-1),
        p=P.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=_T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def odometry_msg(odo: Odometry):
    c, s = np.cos(odo.yaw / 2), np.sin(odo.yaw / 2)
    V3 = _T["geometry_msgs/msg/Vector3"]
    return _T["nav_msgs/msg/Odometry"](
        header=_header(odo.stamp, "odom"),
        child_frame_id="base_link",
        pose=_T["geometry_msgs/msg/PoseWithCovariance"](
            pose=_T["geometry_msgs/msg/Pose"](
                position=_T["geometry_msgs/msg/Point"](x=odo.x, y=odo.y, z=0.0),
                orientation=_T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(s), w=float(c)),
            ),
            covariance=np.zeros(36),
        ),
        twist=_T["geometry_msgs/msg/TwistWithCovariance"](
            twist=_T["geometry_msgs/msg/Twist"](
                linear=V3(x=odo.v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=odo.omega)
            ),
            covariance=np.zeros(36),
        ),
    )


def odometry_from_msg(msg) -> Odometry:
    q = msg.pose.pose.orientation
    yaw = float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))
    p, tw = msg.pose.pose.position, msg.twist.twist
    return Odometry(_seconds(msg.header.stamp), p.x, p.y, yaw, tw.linear.x, tw.angular.z)


class BagWriter:
    """Writes a rosbag2 folder (MCAP storage) at ``path``; the folder must not exist yet.

    Use as a context manager: the bag's metadata is written on exit, also after an exception, so a
    recording that is interrupted keeps everything written so far.
    """

    def __init__(self, path: Path | str, distortion: dict[str, tuple[float, ...]] | None = None):
        self.path = Path(path)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._distortion = distortion or {}
        self._conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        self._writer.open()
        return self

    def __exit__(self, *exc) -> None:
        self._writer.close()

    def _write(self, topic: str, msgtype: str, t: float, msg) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        self._writer.write(conn, _ns(t), TYPESTORE.serialize_cdr(msg, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write_rig(self, rig: RigFrames) -> None:
        """All cameras of one capture (colour, depth, camera info) plus the torso height (written
        first, so a reader knows the height when the capture completes)."""
        self.write_torso(rig.stamp, rig.torso_height)
        for name, f in rig.frames.items():
            frame_id = f"{name}_optical_frame"
            h, w = f.rgb.shape[:2]
            self._write(
                f"/{name}/color/image_raw",
                "sensor_msgs/msg/Image",
                rig.stamp,
                image_msg(rig.stamp, frame_id, f.rgb, "rgb8"),
            )
            self._write(
                f"/{name}/depth/image_raw",
                "sensor_msgs/msg/Image",
                rig.stamp,
                image_msg(rig.stamp, frame_id, depth_to_mm(f.depth), "16UC1"),
            )
            info = camera_info_msg(rig.stamp, frame_id, f.K, w, h, self._distortion.get(name, (0.0,) * 5))
            self._write(f"/{name}/color/camera_info", "sensor_msgs/msg/CameraInfo", rig.stamp, info)

    def write_odometry(self, odo: Odometry) -> None:
        self._write("/odom", "nav_msgs/msg/Odometry", odo.stamp, odometry_msg(odo))

    def write_torso(self, t: float, height: float) -> None:
        msg = _T["sensor_msgs/msg/JointState"](
            header=_header(t, "base_link"),
            name=[TORSO_JOINT],
            position=np.array([height], np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self._write("/joint_states", "sensor_msgs/msg/JointState", t, msg)

    def write_pose(self, topic: str, t: float, T: np.ndarray, frame_id: str = "map") -> None:
        """A 4x4 pose as geometry_msgs/PoseStamped (e.g. ground truth in an evaluation bag)."""
        msg = _T["geometry_msgs/msg/PoseStamped"](header=_header(t, frame_id), pose=matrix_to_pose(T))
        self._write(topic, "geometry_msgs/msg/PoseStamped", t, msg)


@dataclass(frozen=True)
class TorsoReading:
    stamp: float
    height: float


@dataclass(frozen=True)
class PoseReading:
    topic: str
    stamp: float
    T: np.ndarray  # (4, 4)


BagRecord = RigFrames | Odometry | TorsoReading | PoseReading


def read_bag(path: Path | str) -> Iterator[BagRecord]:
    """Replay a bag in time order: RigFrames (one per capture, depth back in float32 metres),
    Odometry, TorsoReading and PoseReading records. A capture is emitted once all its cameras'
    colour, depth and info messages have arrived."""
    pending: dict[float, dict[str, dict[str, object]]] = {}
    cams: set[str] = set()
    with Reader(Path(path)) as reader:
        for conn in reader.connections:
            parts = conn.topic.strip("/").split("/")
            if len(parts) == 3 and parts[1] in ("color", "depth"):
                cams.add(parts[0])
        last_torso = 0.0
        for conn, _, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            if conn.msgtype == "nav_msgs/msg/Odometry":
                yield odometry_from_msg(msg)
            elif conn.msgtype == "sensor_msgs/msg/JointState":
                if TORSO_JOINT in msg.name:
                    last_torso = float(msg.position[list(msg.name).index(TORSO_JOINT)])
                    yield TorsoReading(_seconds(msg.header.stamp), last_torso)
            elif conn.msgtype == "geometry_msgs/msg/PoseStamped":
                yield PoseReading(conn.topic, _seconds(msg.header.stamp), pose_to_matrix(msg.pose))
            elif conn.msgtype in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"):
                cam, kind, _ = conn.topic.strip("/").split("/")
                key = "info" if conn.msgtype.endswith("CameraInfo") else kind
                t = _seconds(msg.header.stamp)
                slot = pending.setdefault(t, {}).setdefault(cam, {})
                slot[key] = msg
                if len(pending[t]) == len(cams) and all(len(v) == 3 for v in pending[t].values()):
                    frames = {}
                    for c, parts in sorted(pending.pop(t).items()):
                        depth = image_from_msg(parts["depth"]).astype(np.float32) / 1000.0
                        K = np.asarray(parts["info"].k, np.float64).reshape(3, 3)
                        frames[c] = CameraFrame(c, t, image_from_msg(parts["color"]), depth, K)
                    yield RigFrames(t, frames, last_torso)
