"""The robot-side ROS 2 node: any :class:`Base`, :class:`Torso` and :class:`CameraRig` on topics.

Publishes (stamps: the hardware clock plus one offset fixed at start, so they read as wall-clock
time and every topic shares one clock; topics, encodings and frames as hardware/bag.py):

- ``/<cam>/color/image_raw`` sensor_msgs/Image rgb8, frame ``<cam>_optical_frame``;
  ``/<cam>/depth/image_raw`` 16UC1 millimetres (0 = invalid), registered to colour;
  ``/<cam>/color/camera_info`` and ``/<cam>/depth/camera_info`` (K, plumb bob, size).
- ``/odom`` nav_msgs/Odometry (wheel odometry, ``odom`` -> ``base_link``) at ``ros2.odom_rate_hz``.
- ``/joint_states`` sensor_msgs/JointState ``torso_lift_joint`` (m) at ``ros2.status_rate_hz``, and
  one per capture with the capture's stamp and the torso height at capture, sent before the images.
- ``/base/status``, ``/torso/status`` std_msgs/String JSON ``{"state", "fault", "detail"}`` at
  ``ros2.status_rate_hz``.

Subscribes: ``/cmd_vel`` (geometry_msgs/Twist: linear.x m/s, angular.z rad/s) into ``Base.command``
(the driver's safety layer clamps and ramps it); when no cmd_vel arrives for
``base.command_timeout_s`` the node stops the base itself, whatever driver it wraps.
``/torso_controller/command`` (std_msgs/Float64, target height m) into ``Torso.move_to``.
``/base/control`` (std_msgs/String: ``enable``, ``stop``, ``estop``, ``reset_estop``, ``reset``)
and ``/torso/control`` (``home``, ``stop``, ``reset``).

Captures run on the thread that calls :meth:`RobotNode.run` (a simulated rig renders with a GL
context bound to the thread that started it); ROS callbacks run on an executor thread.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable

import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry as OdometryMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64, String

from hardware.bag import depth_to_mm
from hardware.config import RobotConfig
from hardware.errors import HardwareFault
from hardware.interfaces import Base, CameraRig, DeviceStatus, Odometry, RigFrames, Torso
from hardware.safety import CommandWatchdog
from skills.ros2.conversions import (
    CameraCalibration,
    camera_info_msg,
    image_msg,
    odometry_msg,
    optical_frame,
    torso_joint_msg,
)

# Sensor streams keep a few samples: a slow subscriber loses the oldest frames, never stalls the robot.
SENSOR_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

TOPIC_CMD_VEL = "/cmd_vel"
TOPIC_ODOM = "/odom"
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_TORSO_COMMAND = "/torso_controller/command"
TOPIC_BASE_STATUS, TOPIC_TORSO_STATUS = "/base/status", "/torso/status"
TOPIC_BASE_CONTROL, TOPIC_TORSO_CONTROL = "/base/control", "/torso/control"
BASE_CONTROLS = ("enable", "stop", "estop", "reset_estop", "reset")
TORSO_CONTROLS = ("home", "stop", "reset")


def camera_topics(camera: str) -> dict[str, str]:
    """Topic names of one camera: ``color``, ``depth``, ``color_info``, ``depth_info``."""
    return {
        "color": f"/{camera}/color/image_raw",
        "depth": f"/{camera}/depth/image_raw",
        "color_info": f"/{camera}/color/camera_info",
        "depth_info": f"/{camera}/depth/camera_info",
    }


def status_json(status: DeviceStatus) -> str:
    return json.dumps({"state": status.state.value, "fault": status.fault, "detail": status.detail})


def init_ros(cfg: RobotConfig, domain_id: int | None = None) -> int:
    """Initialise rclpy with the robot.yaml privacy settings; returns the domain id used.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set from ``ros2.discovery_range`` (robot.yaml wins over the
    shell, so a stray environment cannot open the robot to the network); the domain id is
    ``domain_id`` when given, else ``ros2.domain_id``.
    """
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = cfg.ros2.discovery_range
    domain = cfg.ros2.domain_id if domain_id is None else int(domain_id)
    if not 0 <= domain <= 101:
        raise ValueError(f"ROS domain id must be in 0..101, got {domain}")
    # The caller owns SIGINT / SIGTERM (it stops the robot before shutting ROS down).
    rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    return domain


class RobotNode(Node):
    """Publishes the robot's sensors and executes cmd_vel / torso commands (see the module docstring).

    clock: the hardware clock of ``rig``/``base`` stamps (seconds); ROS stamps are
    ``stamp + (time.time() - clock())`` taken once at construction.
    """

    def __init__(
        self,
        cfg: RobotConfig,
        base: Base,
        torso: Torso,
        rig: CameraRig,
        *,
        name: str = "legs_robot",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(name)
        self.cfg, self.base, self.torso, self.rig = cfg, base, torso, rig
        self._offset = time.time() - clock()
        self._watchdog = CommandWatchdog(cfg.base.command_timeout_s)
        self._lock = threading.Lock()  # cmd_vel vs watchdog stop
        self.captures = 0
        self.watchdog_stops = 0
        self._cams: dict[str, dict[str, object]] = {}
        for cam in rig.camera_names:
            self._cams[cam] = {
                k: self.create_publisher(Image if k in ("color", "depth") else CameraInfo, topic, SENSOR_QOS)
                for k, topic in camera_topics(cam).items()
            }
        self._odom_pub = self.create_publisher(OdometryMsg, TOPIC_ODOM, SENSOR_QOS)
        self._joint_pub = self.create_publisher(JointState, TOPIC_JOINT_STATES, SENSOR_QOS)
        self._base_status_pub = self.create_publisher(String, TOPIC_BASE_STATUS, SENSOR_QOS)
        self._torso_status_pub = self.create_publisher(String, TOPIC_TORSO_STATUS, SENSOR_QOS)
        self.create_subscription(Twist, TOPIC_CMD_VEL, self._on_cmd_vel, COMMAND_QOS)
        self.create_subscription(Float64, TOPIC_TORSO_COMMAND, self._on_torso_command, COMMAND_QOS)
        self.create_subscription(String, TOPIC_BASE_CONTROL, self._on_base_control, COMMAND_QOS)
        self.create_subscription(String, TOPIC_TORSO_CONTROL, self._on_torso_control, COMMAND_QOS)
        self.create_timer(1.0 / cfg.ros2.odom_rate_hz, self._publish_odometry)
        self.create_timer(1.0 / cfg.ros2.status_rate_hz, self._publish_status)
        # Checked at 5x the expiry rate: the base stops within 1.2 command timeouts of the last cmd_vel.
        self.create_timer(cfg.base.command_timeout_s / 5, self._check_watchdog)

    def ros_stamp(self, hw_stamp: float) -> float:
        return hw_stamp + self._offset

    # --- sensors ------------------------------------------------------------------------------
    def publish_capture(self) -> RigFrames:
        """Capture once and publish every camera; the torso height at capture goes out first."""
        rig = self.rig.capture()
        t = self.ros_stamp(rig.stamp)
        self._joint_pub.publish(torso_joint_msg(rig.torso_height, t))
        for name, f in rig.frames.items():
            pubs, frame_id = self._cams[name], optical_frame(name)
            h, w = f.rgb.shape[:2]
            cal = CameraCalibration(f.K, w, h, self.cfg.camera(name).distortion)
            info = camera_info_msg(cal, t, frame_id)
            pubs["color"].publish(image_msg(f.rgb, t, frame_id))
            pubs["depth"].publish(image_msg(depth_to_mm(f.depth), t, frame_id))
            pubs["color_info"].publish(info)
            pubs["depth_info"].publish(info)
        self.captures += 1
        return rig

    def _publish_odometry(self) -> None:
        try:
            odo = self.base.odometry()
        except HardwareFault as e:  # the driver has stopped the base; /base/status says why
            self.get_logger().error(f"reading the odometry failed: {e}")
            return
        self._odom_pub.publish(
            odometry_msg(Odometry(self.ros_stamp(odo.stamp), odo.x, odo.y, odo.yaw, odo.v, odo.omega))
        )

    def _publish_status(self) -> None:
        # status() never raises for a device fault: a FAULT status carries the message
        self._base_status_pub.publish(String(data=status_json(self.base.status())))
        self._torso_status_pub.publish(String(data=status_json(self.torso.status())))
        try:
            self._joint_pub.publish(torso_joint_msg(self.torso.height(), time.time()))
        except HardwareFault as e:
            self.get_logger().error(f"reading the torso height failed: {e}")

    # --- commands -----------------------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist) -> None:
        v, omega = float(msg.linear.x), float(msg.angular.z)
        with self._lock:
            if v == 0.0 and omega == 0.0:
                self._watchdog.disarm()  # told to stand still: nothing can expire
            else:
                self._watchdog.feed()
            try:
                self.base.command(v, omega)
            except HardwareFault as e:
                self.get_logger().error(f"cmd_vel refused: {e}")

    def _check_watchdog(self) -> None:
        with self._lock:
            if not self._watchdog.expired():
                return
            self._watchdog.disarm()
            self.watchdog_stops += 1
            self.base.stop()
        self.get_logger().warning(f"no cmd_vel for {self.cfg.base.command_timeout_s} s: base stopped")

    def _on_torso_command(self, msg: Float64) -> None:
        try:
            self.torso.move_to(float(msg.data))
        except (ValueError, HardwareFault) as e:
            self.get_logger().error(f"torso command {msg.data} refused: {e}")

    def _on_base_control(self, msg: String) -> None:
        if msg.data not in BASE_CONTROLS:
            self.get_logger().error(f"unknown base control {msg.data!r}; valid: {list(BASE_CONTROLS)}")
            return
        try:
            with self._lock:
                self._watchdog.disarm()
                getattr(self.base, msg.data)()
        except HardwareFault as e:
            self.get_logger().error(f"base {msg.data} failed: {e}")

    def _on_torso_control(self, msg: String) -> None:
        if msg.data not in TORSO_CONTROLS:
            self.get_logger().error(f"unknown torso control {msg.data!r}; valid: {list(TORSO_CONTROLS)}")
            return
        try:
            getattr(self.torso, msg.data)()
        except HardwareFault as e:
            self.get_logger().error(f"torso {msg.data} failed: {e}")

    # --- main loop ----------------------------------------------------------------------------
    def run(self, stop: threading.Event, *, max_captures: int | None = None) -> None:
        """Spin the ROS callbacks on a background thread and capture at ``ros2.camera_rate_hz`` on this
        one until ``stop`` is set (or ``max_captures``); leaves the base and torso stopped."""
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        spinner = threading.Thread(target=executor.spin, name="ros2-robot-spin", daemon=True)
        spinner.start()
        period = 1.0 / self.cfg.ros2.camera_rate_hz
        next_at = time.monotonic()
        try:
            while not stop.is_set() and (max_captures is None or self.captures < max_captures):
                try:
                    self.publish_capture()
                except HardwareFault as e:
                    self.get_logger().error(f"capture failed: {e}")
                next_at = max(next_at + period, time.monotonic())  # late: skip, don't burst
                stop.wait(max(0.0, next_at - time.monotonic()))
        finally:
            try:
                self.base.stop()
                self.torso.stop()
            finally:
                executor.shutdown(timeout_sec=1.0)
                spinner.join(timeout=2.0)
