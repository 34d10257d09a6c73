"""Client of the ``/find_object`` action: send a goal, follow its feedback, get the result as a dict.

The dicts are JSON-ready (``legs ros2 find --json`` prints them): poses as ``[x, y, yaw]`` and points
as ``[x, y, z]`` in the map frame, NaN fields as None, ``error_code`` as the skill's code name.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable

from geometry_msgs.msg import PoseStamped
from legs_interfaces.action import FindObject
from rclpy.action import ActionClient
from rclpy.node import Node
from std_msgs.msg import String

from skills.ros2.conversions import pose2d_from_msg
from skills.ros2.protocol import ACTION_NAME, CODE_NAMES, REJECTED_QOS, TOPIC_REJECTED

_STATUS = {4: "SUCCEEDED", 5: "CANCELED", 6: "ABORTED"}  # action_msgs/GoalStatus
REASON_WAIT_S = 1.0  # how long to wait for the server's rejection reason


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
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self._client = ActionClient(node, FindObject, ACTION_NAME)
        self._reasons: list[tuple[float, dict]] = []
        self._cond = threading.Condition()
        node.create_subscription(String, TOPIC_REJECTED, self._on_rejected, REJECTED_QOS)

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
        sent_at = time.monotonic()

        def fb(msg) -> None:  # noqa: ANN001 - FeedbackMessage
            if on_feedback is not None:
                on_feedback(feedback_dict(msg.feedback))

        handle = self._wait(self._request(self._client.send_goal_async, goal, feedback_callback=fb))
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
        res = self._wait(
            self._request(handle.get_result_async),
            cancel=cancel,
            on_cancel=lambda: self._request(handle.cancel_goal_async),
        )
        return result_dict(query, _STATUS.get(res.status, str(res.status)), res.result)

    def _request(self, send: Callable, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - a Future
        """Run ``send(*args, **kwargs)`` (an ``*_async`` request) in the executor's thread and return
        the request's future, so the spinning thread cannot take the response before it is registered."""
        executor = self.node.executor
        if executor is None:
            raise RuntimeError("FindObjectClient: the node is not in an executor (spin it in a thread)")
        return self._wait(executor.create_task(send, *args, **kwargs))

    @staticmethod
    def _wait(future, *, cancel: threading.Event | None = None, on_cancel=None):  # noqa: ANN001, ANN205
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        canceled = False
        while not done.wait(0.05):
            if cancel is not None and cancel.is_set() and not canceled and on_cancel is not None:
                on_cancel()
                canceled = True
        return future.result()
