"""The robot as seen from the mapper side: :class:`Base`, :class:`Torso` and :class:`CameraRig` over
the robot node's topics (hardware/ros2_robot.py), so the skill and its world model drive a remote
robot exactly as they drive a local one.

- :class:`RemoteRig` assembles one :class:`RigFrames` per capture stamp from every camera's colour,
  depth (16UC1 mm -> float32 m, as hardware.bag.read_bag) and camera info, with the torso height
  the robot sent for that stamp. ``capture()`` returns the newest complete capture it has not
  returned yet (older ones are dropped, as a slow reader of a live camera does), waiting up to
  robot.yaml ``ros2.frame_timeout_s``; it also waits (as long) for a wheel odometry reading at or after
  the capture stamp, so the world model's odometry brackets every capture.
- :class:`RemoteBase` publishes ``/cmd_vel``; ``command`` raises the fault the robot reports (e-stop,
  drive fault) or a :class:`HardwareFault` when the robot node has gone silent, like a local driver.
- :class:`RemoteTorso` checks the robot.yaml soft limits locally (ValueError, nothing sent) and
  publishes the target; ``height()`` is the latest ``/joint_states`` reading.

Stamps are the robot's (ROS time); staleness is judged on this machine's clock at reception, so the
two machines' clocks need not agree.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64, String

from hardware.config import RobotConfig
from hardware.errors import DriveFault, EStopActive, HardwareFault, TorsoFault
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
from hardware.ros2_robot import (
    COMMAND_QOS,
    SENSOR_QOS,
    TOPIC_BASE_CONTROL,
    TOPIC_BASE_STATUS,
    TOPIC_CMD_VEL,
    TOPIC_JOINT_STATES,
    TOPIC_ODOM,
    TOPIC_TORSO_COMMAND,
    TOPIC_TORSO_CONTROL,
    TOPIC_TORSO_STATUS,
    camera_topics,
)
from skills.ros2.conversions import (
    camera_info_from_msg,
    image_from_msg,
    odometry_from_msg,
    torso_height_from_msg,
)

_PENDING_STAMPS = 8  # incomplete captures kept while their messages arrive (a few capture periods)


@dataclass
class LinkStats:
    """What arrived from the robot: complete captures, dropped (superseded) ones, image bytes, and
    per-capture latency (s) = arrival of the capture's last message (this clock) - capture stamp."""

    captures: int = 0
    dropped: int = 0
    image_bytes: int = 0
    latencies: list[float] = field(default_factory=list)
    first_at: float | None = None
    last_at: float | None = None


def _status_from_json(text: str) -> DeviceStatus:
    d = json.loads(text)
    return DeviceStatus(DriveState(d["state"]), d.get("fault"), {k: float(v) for k, v in d["detail"].items()})


class RobotClient(Node):
    """Subscribes to the robot node and exposes :attr:`base`, :attr:`torso`, :attr:`rig`.

    Add it to a spinning executor; the interfaces block (bounded) until the first readings arrive.
    """

    def __init__(self, cfg: RobotConfig, *, name: str = "legs_robot_client") -> None:
        super().__init__(name)
        self.cfg = cfg
        self.timeout_s = cfg.ros2.frame_timeout_s
        self._cond = threading.Condition()
        self._pending: OrderedDict[tuple[int, int], dict[str, dict[str, object]]] = OrderedDict()
        self._complete: tuple[tuple[int, int], dict[str, dict[str, object]]] | None = None
        self._returned: tuple[int, int] | None = None
        self._torso_at: OrderedDict[tuple[int, int], float] = OrderedDict()
        self._odom: tuple[float, Odometry] | None = None  # (received, reading)
        self._height: tuple[float, float] | None = None
        self._status: dict[str, tuple[float, DeviceStatus]] = {}
        self.stats = LinkStats()
        self.cameras = list(cfg.camera_names)
        for cam in self.cameras:
            t = camera_topics(cam)
            self.create_subscription(Image, t["color"], self._image_cb(cam, "color"), SENSOR_QOS)
            self.create_subscription(Image, t["depth"], self._image_cb(cam, "depth"), SENSOR_QOS)
            self.create_subscription(CameraInfo, t["color_info"], self._image_cb(cam, "info"), SENSOR_QOS)
        self.create_subscription(OdometryMsg, TOPIC_ODOM, self._on_odom, SENSOR_QOS)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self._on_joints, SENSOR_QOS)
        self.create_subscription(String, TOPIC_BASE_STATUS, self._status_cb("base"), SENSOR_QOS)
        self.create_subscription(String, TOPIC_TORSO_STATUS, self._status_cb("torso"), SENSOR_QOS)
        self.cmd_vel = self.create_publisher(Twist, TOPIC_CMD_VEL, COMMAND_QOS)
        self.torso_command = self.create_publisher(Float64, TOPIC_TORSO_COMMAND, COMMAND_QOS)
        self.base_control = self.create_publisher(String, TOPIC_BASE_CONTROL, COMMAND_QOS)
        self.torso_control = self.create_publisher(String, TOPIC_TORSO_CONTROL, COMMAND_QOS)
        self.base = RemoteBase(self)
        self.torso = RemoteTorso(self)
        self.rig = RemoteRig(self)

    # --- callbacks (executor threads) ---------------------------------------------------------
    def _image_cb(self, cam: str, kind: str):  # noqa: ANN202 - a subscription callback
        def cb(msg: Image | CameraInfo) -> None:
            key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            with self._cond:
                if kind != "info":
                    self.stats.image_bytes += len(msg.data)
                if self._returned is not None and key <= self._returned:
                    return  # a late message of a capture already handed out
                slot = self._pending.setdefault(key, {})
                slot.setdefault(cam, {})[kind] = msg
                while len(self._pending) > _PENDING_STAMPS:
                    self._pending.popitem(last=False)
                if len(slot) == len(self.cameras) and all(len(p) == 3 for p in slot.values()):
                    del self._pending[key]
                    for old in [k for k in self._pending if k < key]:  # superseded, never complete
                        del self._pending[old]
                    now = time.time()
                    st = self.stats
                    if self._complete is not None:
                        st.dropped += 1
                    self._complete = (key, slot)
                    st.captures += 1
                    st.latencies.append(now - (key[0] + key[1] * 1e-9))
                    st.first_at = now if st.first_at is None else st.first_at
                    st.last_at = now
                    self._cond.notify_all()

        return cb

    def _on_odom(self, msg: OdometryMsg) -> None:
        with self._cond:
            self._odom = (time.monotonic(), odometry_from_msg(msg))
            self._cond.notify_all()

    def _on_joints(self, msg: JointState) -> None:
        h = torso_height_from_msg(msg)
        if h is None:
            return
        with self._cond:
            self._height = (time.monotonic(), h)
            self._torso_at[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = h
            while len(self._torso_at) > 4 * _PENDING_STAMPS:
                self._torso_at.popitem(last=False)
            self._cond.notify_all()

    def _status_cb(self, device: str):  # noqa: ANN202 - a subscription callback
        def cb(msg: String) -> None:
            try:
                status = _status_from_json(msg.data)
            except (ValueError, KeyError, TypeError) as e:
                self.get_logger().error(f"bad {device} status {msg.data!r}: {e}")
                return
            with self._cond:
                self._status[device] = (time.monotonic(), status)
                self._cond.notify_all()

        return cb

    # --- readers (any thread) -----------------------------------------------------------------
    def _wait(self, ready, what: str):  # noqa: ANN001, ANN202 - ready() -> value | None, under the lock
        """Wait up to ``timeout_s`` for ``ready()`` to return a value; HardwareFault naming ``what``."""
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while (value := ready()) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise HardwareFault(
                        f"no {what} from the robot node for {self.timeout_s:.1f} s "
                        f"(is `legs ros2 robot` running on ROS domain {self.context.get_domain_id()}?)"
                    )
                self._cond.wait(left)
            return value

    def latest_odometry(self) -> Odometry:
        def fresh() -> Odometry | None:
            if self._odom is None or time.monotonic() - self._odom[0] > self.timeout_s:
                return None
            return self._odom[1]

        return self._wait(fresh, "wheel odometry (/odom)")

    def latest_height(self) -> float:
        def fresh() -> float | None:
            if self._height is None or time.monotonic() - self._height[0] > self.timeout_s:
                return None
            return self._height[1]

        return self._wait(fresh, "torso joint state (/joint_states)")

    def link_problem(self) -> str | None:
        """Why the robot node looks absent (no fresh base status within ``timeout_s``: this waits for
        one), None when it is there."""
        try:
            self._wait(lambda: self._fresh_status("base"), "base status")
        except HardwareFault as e:
            return str(e)
        return None

    def _fresh_status(self, device: str) -> DeviceStatus | None:
        got = self._status.get(device)
        return None if got is None or time.monotonic() - got[0] > self.timeout_s else got[1]

    def status(self, device: str) -> DeviceStatus:
        """The device's last reported status (waiting up to ``timeout_s`` for a fresh one); a FAULT
        status naming the silence when none comes."""
        try:
            return self._wait(lambda: self._fresh_status(device), f"{device} status")
        except HardwareFault as e:
            return DeviceStatus(DriveState.FAULT, str(e))

    def next_capture(self) -> RigFrames:
        """The newest complete capture not returned before (see the module docstring)."""

        def ready():  # noqa: ANN202
            if self._complete is None:
                return None
            key, slot = self._complete
            self._complete = None
            self._returned = key
            return key, slot, self._torso_at.get(key)

        key, slot, height = self._wait(ready, "camera capture")
        stamp = key[0] + key[1] * 1e-9
        if height is None:  # the capture's own joint state was lost: the latest reading
            height = self.latest_height()

        def odom_covers() -> bool | None:
            return True if self._odom is not None and self._odom[1].stamp >= stamp else None

        self._wait(odom_covers, "wheel odometry newer than the capture")
        frames = {}
        for cam in self.cameras:
            parts = slot[cam]
            cal = camera_info_from_msg(parts["info"])
            depth = image_from_msg(parts["depth"])
            if depth.dtype == np.uint16:  # millimetres, 0 = invalid
                depth = depth.astype(np.float32) / 1000.0
            frames[cam] = CameraFrame(cam, stamp, image_from_msg(parts["color"]), depth, cal.K)
        return RigFrames(stamp, frames, height)


class RemoteBase(Base):
    """A :class:`Base` whose commands go to the robot node's ``/cmd_vel``."""

    def __init__(self, client: RobotClient) -> None:
        self._c = client

    def _control(self, what: str) -> None:
        self._c.base_control.publish(String(data=what))

    def enable(self) -> None:
        self._control("enable")

    def command(self, v: float, omega: float) -> None:
        st = self._c.status("base")
        if st.state is DriveState.ESTOP:
            raise EStopActive(f"the robot's e-stop is latched: {st.fault or 'no reason given'}")
        if st.state is DriveState.FAULT:
            raise DriveFault(f"the robot's base reports a fault: {st.fault}")
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"base command must be finite, got v={v}, omega={omega}")
        msg = Twist()
        msg.linear.x, msg.angular.z = float(v), float(omega)
        self._c.cmd_vel.publish(msg)

    def stop(self) -> None:
        self._c.cmd_vel.publish(Twist())  # zero; the robot node also stops when cmd_vel ceases

    def odometry(self) -> Odometry:
        return self._c.latest_odometry()

    def status(self) -> DeviceStatus:
        return self._c.status("base")

    def estop(self) -> None:
        self._control("estop")

    def reset_estop(self) -> None:
        self._control("reset_estop")

    def reset(self) -> None:
        self._control("reset")


class RemoteTorso(Torso):
    """A :class:`Torso` commanded over ``/torso_controller/command``."""

    def __init__(self, client: RobotClient) -> None:
        self._c = client
        t = client.cfg.torso
        self.min_height, self.max_height = t.min_height_m, t.max_height_m

    def home(self) -> None:
        self._c.torso_control.publish(String(data="home"))

    def move_to(self, height: float) -> None:
        h = float(height)
        if not (math.isfinite(h) and self.min_height <= h <= self.max_height):
            raise ValueError(
                f"torso target {height!r} m is outside the soft limits [{self.min_height}, "
                f"{self.max_height}] m (robot.yaml torso.min_height_m / max_height_m); nothing was sent"
            )
        st = self._c.status("torso")
        if st.state is DriveState.FAULT:
            raise TorsoFault(f"the robot's torso reports a fault: {st.fault}")
        self._c.torso_command.publish(Float64(data=h))

    def height(self) -> float:
        return self._c.latest_height()

    def stop(self) -> None:
        self._c.torso_control.publish(String(data="stop"))

    def reset(self) -> None:
        self._c.torso_control.publish(String(data="reset"))

    def status(self) -> DeviceStatus:
        return self._c.status("torso")


class RemoteRig(CameraRig):
    """A :class:`CameraRig` fed by the robot node's camera topics (robot.yaml cameras)."""

    def __init__(self, client: RobotClient) -> None:
        self._c = client

    @property
    def camera_names(self) -> list[str]:
        return list(self._c.cameras)

    def capture(self) -> RigFrames:
        return self._c.next_capture()
