"""Client of the ``/find_object`` action: send a goal, follow its feedback, get the result as a dict.

The dicts are JSON-ready (``legs ros2 find --json`` prints them): poses as ``[x, y, yaw]`` and points
as ``[x, y, z]`` in the map frame, NaN fields as None, ``error_code`` as the skill's code name.
"""

from __future__ import annotations

import json
import math
import threading
import time
import uuid
from collections.abc import Callable

from action_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import PoseStamped
from legs_interfaces.action import FindObject
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.node import Node
from rclpy.qos import qos_profile_action_status_default
from std_msgs.msg import String
from unique_identifier_msgs.msg import UUID

from skills.ros2.conversions import pose2d_from_msg
from skills.ros2.protocol import ACTION_NAME, CODE_NAMES, REJECTED_QOS, TOPIC_REJECTED

_STATUS = {4: "SUCCEEDED", 5: "CANCELED", 6: "ABORTED"}  # action_msgs/GoalStatus
_TERMINAL = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED)
REASON_WAIT_S = 1.0  # how long to wait for the server's rejection reason
ANSWER_WAIT_S = 5.0  # a request unanswered this long (and not visible in the goal's status) is resent
SENDS = 3  # a request is sent at most this many times


def _num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _pose(p: PoseStamped) -> list[float] | None:
    return list(pose2d_from_msg(p)) if p.header.frame_id else None


def feedback_dict(f: FindObject.Feedback) -> dict:
    return {
        "phase": f.phase,
        "message": f.message,
        "best_score": _num(f.best_score),
        "current_pose": _pose(f.current_pose),
        "distance_remaining": _num(f.distance_remaining),
        "eta_s": _num(f.eta_s),
        "frames": f.frames,
        "keyframes": f.keyframes,
        "gaussians": f.gaussians,
        "psnr": _num(f.psnr),
    }


def result_dict(query: str, status: str, r: FindObject.Result) -> dict:
    p = r.object_point
    return {
        "query": query,
        "accepted": True,
        "status": status,
        "success": status == "SUCCEEDED" and r.error_code == FindObject.Result.NONE,
        "error_code": CODE_NAMES.get(r.error_code, f"UNKNOWN({r.error_code})"),
        "error_msg": r.error_msg,
        "object_point": [p.point.x, p.point.y, p.point.z] if p.header.frame_id else None,
        "goal_pose": _pose(r.goal_pose),
        "score": _num(r.score),
        "verified": bool(r.verified),
        "final_pose": _pose(r.final_pose),
    }


class FindObjectClient:
    """Sends FindObject goals from ``node``, which must be spinning in a SingleThreadedExecutor in
    another thread (the caller's thread blocks in :meth:`find`).

    Every action request is made from the executor's thread: rclpy 7.1 (Jazzy) registers a request's
    future only after sending it, so a response that the spinning thread takes in between is dropped
    and the future never completes (ros2/rclpy#1308; fixed upstream by a lock in later releases).

    A request or response lost on the way (DDS can drop the first requests of a client whose
    endpoints the server has not matched yet) must not hang the caller: an unanswered request is
    resent after ``answer_wait_s``, at most ``sends`` times, and the action's status topic tells
    what the server already has. The goal keeps its UUID across resends, so the server never runs
    it twice (rclpy rejects a known goal id); a resend rejected while the status shows the goal is
    the goal accepted earlier, whose answer was lost. A result request is resent once the status
    says the goal has ended and no result came; a cancel, while the goal shows neither canceling
    nor ended.
    """

    def __init__(self, node: Node, *, answer_wait_s: float = ANSWER_WAIT_S, sends: int = SENDS) -> None:
        if not (answer_wait_s > 0 and sends >= 1):
            raise ValueError(f"answer_wait_s must be > 0 and sends >= 1, got {answer_wait_s}, {sends}")
        self.node = node
        self.answer_wait_s = answer_wait_s
        self.sends = sends
        self._client = ActionClient(node, FindObject, ACTION_NAME)
        self._reasons: list[tuple[float, dict]] = []
        self._status: dict[bytes, int] = {}  # goal id -> its latest GoalStatus, from the status topic
        self._cond = threading.Condition()
        node.create_subscription(String, TOPIC_REJECTED, self._on_rejected, REJECTED_QOS)
        status_topic, status_qos = f"{ACTION_NAME}/_action/status", qos_profile_action_status_default
        node.create_subscription(GoalStatusArray, status_topic, self._on_status, status_qos)

    def _on_status(self, msg: GoalStatusArray) -> None:
        with self._cond:
            for st in msg.status_list:
                self._status[bytes(st.goal_info.goal_id.uuid)] = int(st.status)
            self._cond.notify_all()

    def _goal_status(self, goal_id: UUID) -> int | None:
        with self._cond:
            return self._status.get(bytes(goal_id.uuid))

    def _on_rejected(self, msg: String) -> None:
        with self._cond:
            self._reasons.append((time.monotonic(), json.loads(msg.data)))
            self._cond.notify_all()

    def _rejection_reason(self, query: str, since: float) -> str:
        deadline = time.monotonic() + REASON_WAIT_S
        with self._cond:
            while True:
                for t, d in self._reasons:
                    if t >= since and d.get("query") == query:
                        return str(d.get("reason"))
                left = deadline - time.monotonic()
                if left <= 0:
                    return "rejected by the server (no reason received; see the mapper's log)"
                self._cond.wait(left)

    def wait_for_server(self, timeout_s: float) -> bool:
        if not self._client.wait_for_server(timeout_sec=timeout_s):
            return False
        # let the rejection topic match too, so a rejection's reason reaches us
        deadline = time.monotonic() + REASON_WAIT_S
        while self.node.count_publishers(TOPIC_REJECTED) == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        return True

    def find(
        self,
        query: str,
        *,
        standoff_m: float = 0.0,
        explore_if_not_found: bool = True,
        timeout_s: float = 0.0,
        on_feedback: Callable[[dict], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> dict:
        """Run one goal to its end and return the result dict (``accepted`` False with ``error_msg``
        = the server's reason when it rejects the goal). Setting ``cancel`` cancels the goal; the
        result then comes back (status CANCELED) once the robot has stopped."""
        goal = FindObject.Goal(
            query=query,
            standoff_m=float(standoff_m),
            explore_if_not_found=explore_if_not_found,
            timeout=float(timeout_s),
        )
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        sent_at = time.monotonic()

        def fb(msg) -> None:  # noqa: ANN001 - FeedbackMessage
            if on_feedback is not None:
                on_feedback(feedback_dict(msg.feedback))

        handle = self._goal_handle(goal, goal_id, fb)
        if handle is None:
            return self._unanswered(query, "the goal")
        if not handle.accepted:
            reason = self._rejection_reason(query, sent_at)
            return {
                "query": query,
                "accepted": False,
                "status": "REJECTED",
                "success": False,
                "error_code": None,
                "error_msg": reason,
            }
        res = self._result(handle, goal_id, cancel)
        if res is None:
            return self._unanswered(query, "the result request")
        return result_dict(query, _STATUS.get(res.status, str(res.status)), res.result)

    def _unanswered(self, query: str, what: str) -> dict:
        return {
            "query": query,
            "accepted": False,
            "status": "NO_ANSWER",
            "success": False,
            "error_code": None,
            "error_msg": f"the server did not answer {what} (sent {self.sends} times, "
            f"{self.answer_wait_s:g} s apart; see the mapper's log)",
        }

    def _goal_handle(self, goal: FindObject.Goal, goal_id: UUID, fb: Callable) -> ClientGoalHandle | None:
        """Send the goal until the server answers it: its goal handle (accepted or not), or None."""
        futures = []
        for n in range(self.sends):
            if n:
                self._warn(f"no answer to the goal within {self.answer_wait_s:g} s: sending it again")
            futures.append(
                self._request(self._client.send_goal_async, goal, feedback_callback=fb, goal_uuid=goal_id)
            )
            deadline = time.monotonic() + self.answer_wait_s
            while time.monotonic() < deadline:
                answered = next((f.result() for f in futures if f.done()), None)
                if answered is not None:
                    resent = len(futures) > 1
                    if answered.accepted or not resent or not self._status_within(goal_id, REASON_WAIT_S):
                        return answered
                    return self._accepted_handle(goal_id)  # a resend refused as a known id: see the class
                if self._goal_status(goal_id) is not None:  # accepted, but the answer did not reach us
                    if n:
                        self._warn("the goal's status shows it accepted: going on without its answer")
                    return self._accepted_handle(goal_id)
                time.sleep(0.02)
        return None

    def _warn(self, text: str) -> None:
        self.node.get_logger().warning(text)

    def _status_within(self, goal_id: UUID, wait_s: float) -> bool:
        deadline = time.monotonic() + wait_s
        with self._cond:
            while bytes(goal_id.uuid) not in self._status:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def _accepted_handle(self, goal_id: UUID) -> ClientGoalHandle:
        """The handle of a goal the server accepted although its answer did not reach us."""
        response = FindObject.Impl.SendGoalService.Response(accepted=True)
        return ClientGoalHandle(self._client, goal_id, response)

    def _result(self, handle: ClientGoalHandle, goal_id: UUID, cancel: threading.Event | None):  # noqa: ANN202
        """Wait for the goal's result (None if the server never answers its request); ``cancel``
        set cancels the goal."""
        futures = [self._request(handle.get_result_async)]
        ended_at = None  # when the status first showed the goal ended
        cancel_sent_at = None
        cancels = 0
        while not any(f.done() for f in futures):
            time.sleep(0.05)
            now = time.monotonic()
            status = self._goal_status(goal_id)
            if status in _TERMINAL:
                ended_at = ended_at or now
                if now - ended_at > self.answer_wait_s * len(futures):
                    if len(futures) >= self.sends:
                        return None
                    self._warn("the goal has ended but its result did not come: asking again")
                    futures.append(self._request(handle.get_result_async))
            if cancel is None or not cancel.is_set() or status in (GoalStatus.STATUS_CANCELING, *_TERMINAL):
                continue
            if cancels < self.sends and (cancel_sent_at is None or now - cancel_sent_at > self.answer_wait_s):
                if cancels:
                    self._warn("the cancel was not acknowledged: sending it again")
                self._request(handle.cancel_goal_async)
                cancel_sent_at, cancels = now, cancels + 1
        return next(f.result() for f in futures if f.done())

    def _request(self, send: Callable, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - a Future
        """Run ``send(*args, **kwargs)`` (an ``*_async`` request) in the executor's thread and return
        the request's future, so the spinning thread cannot take the response before it is registered."""
        executor = self.node.executor
        if executor is None:
            raise RuntimeError("FindObjectClient: the node is not in an executor (spin it in a thread)")
        return self._wait(executor.create_task(send, *args, **kwargs))

    @staticmethod
    def _wait(future):  # noqa: ANN001, ANN205
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        done.wait()
        return future.result()
