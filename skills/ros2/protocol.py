"""The ``/find_object`` action's protocol, shared by the server (mapper_node.py) and clients without
loading the mapping stack: names, the rejection-reason topic, goal validation and the result codes."""

from __future__ import annotations

import math

from legs_interfaces.action import FindObject
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

ACTION_NAME = "/find_object"
# A rejected goal's reason (std_msgs/String JSON {"query", "reason"}): the action protocol has no field
# for it. Transient local, so a client that has just matched still receives it.
TOPIC_REJECTED = "/find_object/rejected"
REJECTED_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)

# uint8 error_code -> the skill's ErrorCode name (the constants of FindObject.Result)
CODE_NAMES: dict[int, str] = {
    getattr(FindObject.Result, n): n
    for n in dir(FindObject.Result)
    if n.isupper() and isinstance(getattr(FindObject.Result, n), int)
}


def goal_problem(query: str, standoff_m: float, timeout: float, max_query_length: int) -> str | None:
    """Why a FindObject goal is invalid, in words (None when it is valid)."""
    q = query.strip()
    if not q:
        return "the query is empty"
    if len(q) > max_query_length:
        return f"the query has {len(q)} characters, more than ros2.max_query_length = {max_query_length}"
    bad = sorted({c for c in q if not c.isprintable()})
    if bad:
        return f"the query contains non-printable characters {[hex(ord(c)) for c in bad]}"
    if not (math.isfinite(standoff_m) and standoff_m >= 0):
        return f"standoff_m must be a finite distance >= 0 (0 = robot.yaml default), got {standoff_m}"
    if not (math.isfinite(timeout) and timeout >= 0):
        return f"timeout must be finite and >= 0 seconds (0 = the skill's default), got {timeout}"
    return None
