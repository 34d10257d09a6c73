"""The mapper-side ROS 2 node: the ``find_object`` action server and the map's visualisation topics.

Process layout (``legs ros2 mapper``)::

    RobotClient (robot_adapter.py)  ── Base / Torso / CameraRig over the robot node's topics
        └─▶ WorldModel (online mapping + language field)  ─▶ FindObjectSkill
                                                               └─▶ MapperNode: action server + topics

Action ``/find_object`` (legs_interfaces/action/FindObject). Goals are validated before acceptance
(skills/ros2/protocol.py): ``query`` stripped, 1..robot.yaml ``ros2.max_query_length`` printable
characters (no control characters or newlines); ``standoff_m`` and ``timeout`` finite and >= 0
(0 = default); one goal at a time; the robot node must be reporting. A rejected goal's reason is
published on ``/find_object/rejected`` (std_msgs/String JSON ``{"query", "reason"}``; the action
protocol itself carries no reason) and logged. Canceling a goal cancels the skill, which stops the
base before it returns.

Published (frame ``map``):

| topic                         | type                           | when                                    |
|-------------------------------|--------------------------------|-----------------------------------------|
| ``/legs/gaussians``           | sensor_msgs/PointCloud2        | every ``ros2.map_publish_period_s``     |
| ``/map``                      | nav_msgs/OccupancyGrid         | same (transient local, as map_server)   |
| ``/plan``                     | nav_msgs/Path                  | when the skill plans a new path         |
| ``/find_object/object_point`` | geometry_msgs/PointStamped     | at each result with a localized object  |
| ``/find_object/markers``      | visualization_msgs/MarkerArray | object, label, standoff pose            |

The Gaussian cloud carries the relevancy of the last query (``relevancy`` field; NaN where the map
changed since that query or before any query). Cloud and grid are only computed while someone
subscribes.
"""

from __future__ import annotations

import json
import math
import threading
import time
import traceback
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Protocol

import numpy as np
from geometry_msgs.msg import PointStamped, Pose, PoseStamped
from legs_interfaces.action import FindObject
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from hardware.config import RobotConfig
from skills.find_object import ErrorCode, FindObjectGoal, FindObjectResult, FindObjectSkill, Progress
from skills.ros2.conversions import (
    MAP_FRAME,
    gaussians_cloud_msg,
    header,
    occupancy_grid_msg,
    path_msg,
    point_stamped,
    pose_stamped,
)
from skills.ros2.protocol import ACTION_NAME, REJECTED_QOS, TOPIC_REJECTED, goal_problem
from skills.ros2.robot_adapter import RobotClient
from skills.world_model import WorldModel

if TYPE_CHECKING:
    from mapping.language.query import QueryResult

TOPIC_GAUSSIANS = "/legs/gaussians"
TOPIC_MAP = "/map"
TOPIC_PLAN = "/plan"
TOPIC_OBJECT_POINT = "/find_object/object_point"
TOPIC_MARKERS = "/find_object/markers"

LATCHED_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
CLOUD_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


class Skill(Protocol):
    """What the server runs: :class:`skills.find_object.FindObjectSkill` (or a stand-in in tests);
    ``last_path`` (M, 2) is the path it last planned (published on ``/plan``)."""

    last_path: np.ndarray | None

    def run(self, goal: FindObjectGoal, on_progress=None) -> FindObjectResult: ...  # noqa: ANN001

    def cancel(self) -> None: ...


def skill_goal(msg: FindObject.Goal) -> FindObjectGoal:
    """The skill's goal of a validated action goal (0 = default for standoff_m and timeout)."""
    kw: dict = {"query": msg.query.strip(), "explore_if_not_found": bool(msg.explore_if_not_found)}
    if msg.standoff_m > 0:
        kw["standoff_m"] = float(msg.standoff_m)
    if msg.timeout > 0:
        kw["timeout_s"] = float(msg.timeout)
    return FindObjectGoal(**kw)


def _nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _pose_or_empty(pose: tuple[float, float, float] | None, t: float) -> PoseStamped:
    if pose is None:
        return PoseStamped()  # frame_id "": no pose
    return pose_stamped(*pose, t)


def feedback_msg(p: Progress) -> FindObject.Feedback:
    t = time.time()
    return FindObject.Feedback(
        phase=p.phase,
        message=p.message,
        best_score=_nan(p.best_score),
        current_pose=_pose_or_empty(p.pose, t),
        distance_remaining=_nan(p.distance_remaining),
        eta_s=_nan(p.eta_s),
        frames=int(p.frames),
        keyframes=int(p.keyframes),
        gaussians=int(p.gaussians),
        psnr=_nan(p.psnr),
    )


def result_msg(r: FindObjectResult) -> FindObject.Result:
    t = time.time()
    msg = FindObject.Result(
        error_code=getattr(FindObject.Result, r.error_code.name),
        error_msg=r.message,
        goal_pose=_pose_or_empty(r.goal_pose, t),
        score=_nan(r.score),
        verified=bool(r.verified),
        final_pose=_pose_or_empty(r.final_pose, t),
    )
    if r.object_point is not None:
        msg.object_point = point_stamped(r.object_point, t)
    return msg


class RecordingWorldModel(WorldModel):
    """A :class:`WorldModel` that keeps its last query result (for the cloud's relevancy field)."""

    last_query: QueryResult | None = None

    def query(self, text: str, **kw) -> QueryResult:  # noqa: ANN003 - WorldModel.query's options
        result = super().query(text, **kw)
        self.last_query = result
        return result


def _markers(result: FindObjectResult, t: float) -> MarkerArray:
    out = MarkerArray(markers=[Marker(action=Marker.DELETEALL, ns="find_object")])
    if result.object_point is None:
        return out
    p = point_stamped(result.object_point, t).point
    colour = (
        ColorRGBA(r=0.1, g=0.9, b=0.2, a=0.9) if result.success else ColorRGBA(r=1.0, g=0.6, b=0.0, a=0.9)
    )
    sphere = Marker(
        header=header(t, MAP_FRAME), ns="find_object", id=0, type=Marker.SPHERE, action=Marker.ADD
    )
    sphere.pose = Pose(position=p)
    sphere.scale.x = sphere.scale.y = sphere.scale.z = 0.15
    sphere.color = colour
    label = Marker(header=header(t, MAP_FRAME), ns="find_object", id=1, type=Marker.TEXT_VIEW_FACING)
    label.pose = Pose(position=p)
    label.pose.position.z += 0.25
    label.scale.z = 0.12
    label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    score = "" if result.score is None else f" {result.score:.2f}"
    label.text = f"{result.query}{score} ({result.error_code.name})"
    out.markers += [sphere, label]
    if result.goal_pose is not None:
        arrow = Marker(header=header(t, MAP_FRAME), ns="find_object", id=2, type=Marker.ARROW)
        arrow.pose = pose_stamped(*result.goal_pose, t).pose
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.4, 0.06, 0.06
        arrow.color = ColorRGBA(r=0.2, g=0.5, b=1.0, a=0.9)
        out.markers.append(arrow)
    return out


class MapperNode(Node):
    """Serves ``/find_object`` with ``skill`` and publishes ``world``'s map (see the module docstring).

    robot: the link to the robot node (goals are rejected while it is silent); world: the skill's
    world model (None: nothing map-related is published, e.g. for a stand-in skill).
    """

    def __init__(
        self,
        cfg: RobotConfig,
        skill: Skill,
        robot: RobotClient,
        world: RecordingWorldModel | None = None,
        *,
        name: str = "legs_mapper",
    ) -> None:
        super().__init__(name)
        self.cfg = cfg
        self.skill = skill
        self.robot = robot
        self.world = world
        self._lock = threading.Lock()
        self._active: bool = False
        self._goals = ReentrantCallbackGroup()
        self._server = ActionServer(
            self,
            FindObject,
            ACTION_NAME,
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel,
            callback_group=self._goals,
        )
        self._rejected = self.create_publisher(String, TOPIC_REJECTED, REJECTED_QOS)
        self._point_pub = self.create_publisher(PointStamped, TOPIC_OBJECT_POINT, LATCHED_QOS)
        self._marker_pub = self.create_publisher(MarkerArray, TOPIC_MARKERS, LATCHED_QOS)
        self._plan_pub = self.create_publisher(Path, TOPIC_PLAN, LATCHED_QOS)
        self._cloud_pub = self.create_publisher(PointCloud2, TOPIC_GAUSSIANS, CLOUD_QOS)
        self._map_pub = self.create_publisher(OccupancyGrid, TOPIC_MAP, LATCHED_QOS)
        self._last_path: np.ndarray | None = None
        if world is not None:
            self.create_timer(
                cfg.ros2.map_publish_period_s,
                self._publish_map,
                callback_group=MutuallyExclusiveCallbackGroup(),
            )

    # --- action -------------------------------------------------------------------------------
    def _reject(self, query: str, reason: str) -> GoalResponse:
        self.get_logger().warning(f"rejected find_object goal {query!r}: {reason}")
        self._rejected.publish(String(data=json.dumps({"query": query, "reason": reason})))
        return GoalResponse.REJECT

    def _on_goal(self, goal: FindObject.Goal) -> GoalResponse:
        problem = goal_problem(goal.query, goal.standoff_m, goal.timeout, self.cfg.ros2.max_query_length)
        if problem is None:
            try:
                skill_goal(goal)
            except ValueError as e:  # the skill's own checks
                problem = str(e)
        if problem is None:
            problem = self.robot.link_problem()
        if problem is not None:
            return self._reject(goal.query, problem)
        with self._lock:
            if self._active:
                return self._reject(goal.query, "another find_object goal is active (one at a time)")
            self._active = True
        self.get_logger().info(f"accepted find_object goal {goal.query.strip()!r}")
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        with self._lock:
            if not self._active:  # finished meanwhile: a cancel now would stop the *next* run
                return CancelResponse.REJECT
            self.get_logger().info("cancel requested: stopping the skill")
            self.skill.cancel()
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle: ServerGoalHandle) -> FindObject.Result:
        goal = skill_goal(goal_handle.request)
        self._marker_pub.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL, ns="find_object")]))

        def on_progress(p: Progress) -> None:
            goal_handle.publish_feedback(feedback_msg(p))
            self._publish_plan()

        try:
            result = self.skill.run(goal, on_progress=on_progress)
        except Exception as e:  # a bug in the skill: the client still gets a result, the log the trace
            self.get_logger().error(f"find_object crashed: {traceback.format_exc()}")
            result = FindObjectResult(
                goal.query, ErrorCode.HARDWARE_FAULT, f"internal error: {type(e).__name__}: {e}"
            )
        finally:
            with self._lock:
                self._active = False
        self._publish_result(result)
        if result.error_code is ErrorCode.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        self.get_logger().info(f"find_object {goal.query!r}: {result.error_code.name}: {result.message}")
        return result_msg(result)

    # --- topics -------------------------------------------------------------------------------
    def _publish_result(self, result: FindObjectResult) -> None:
        t = time.time()
        if result.object_point is not None:
            self._point_pub.publish(point_stamped(result.object_point, t))
        self._marker_pub.publish(_markers(result, t))
        self._publish_plan()

    def _publish_plan(self) -> None:
        path = self.skill.last_path
        if path is not None and path is not self._last_path:
            self._last_path = path
            self._plan_pub.publish(path_msg(path, time.time()))

    def _publish_map(self) -> None:
        world = self.world
        t = time.time()
        if self._cloud_pub.get_subscription_count() > 0:
            snap = world.mapper.gaussians()
            q = world.last_query
            relevancy = q.relevancy if q is not None and len(q.relevancy) == len(snap.means) else None
            self._cloud_pub.publish(gaussians_cloud_msg(snap, relevancy, t))
        if self._map_pub.get_subscription_count() > 0:
            raw, _ = world.occupancy()
            self._map_pub.publish(occupancy_grid_msg(raw, t))


def build_mapper(cfg: RobotConfig, workdir: FsPath | str) -> tuple[RobotClient, MapperNode]:
    """The mapper side's two nodes: the robot client and the server running the real skill on a
    world model that maps from the robot's topics (trainer files in ``workdir``)."""
    client = RobotClient(cfg)
    world = RecordingWorldModel(cfg, client.base, client.torso, client.rig, workdir)
    skill = FindObjectSkill(cfg, client.base, client.torso, client.rig, world)
    return client, MapperNode(cfg, skill, client, world)
