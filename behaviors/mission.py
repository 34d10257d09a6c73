"""The "get X" mission tree, and how to extend it.

::

    mission  (Sequence, memory)
    ├── parse       ParseCommand: /mission/text -> /mission/query ("get a spray" -> "spray")
    ├── find        FailureIsSuccess(RetryIf(FindObject)): up to ``attempts`` tries while the error code
    │               is retryable (a planning or verification failure; never a fault, cancel or timeout)
    └── report      Report: hands /mission/result to ``on_report``; SUCCESS iff the object was reached

The root's status is the mission's: SUCCESS when the object was reached, FAILURE otherwise (the
command was not understood: /mission/error; or the skill failed: /mission/result says why).

Extending: the factory returns a plain :class:`py_trees.composites.Sequence`; insert behaviours into
it (``root.insert_child(b, index)`` or ``root.add_child(b)``), e.g. park the torso first with
:class:`~behaviors.actions.SetTorso`, or drive home after reporting with
:class:`~behaviors.actions.NavigateTo` (its goal from /mission/goal_pose). Or compose your own tree from
:func:`find_subtree` and the behaviours in :mod:`behaviors.actions`. Tick it with :func:`run_tree`
(or a :class:`py_trees.trees.BehaviourTree` of your own).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import py_trees
from py_trees.common import Status

from behaviors.actions import NAMESPACE, FindObject, ParseCommand, Report
from skills.find_object import ErrorCode, FindObjectResult, FindObjectSkill

# Worth another attempt: the map has grown meanwhile (new views, more training), so a new plan or a
# new look may succeed. Faults, cancels and timeouts are final; NOT_FOUND already explored.
RETRYABLE = frozenset(
    {
        ErrorCode.NO_VALID_PATH,
        ErrorCode.START_OCCUPIED,
        ErrorCode.GOAL_OCCUPIED,
        ErrorCode.VERIFICATION_FAILED,
    }
)


class RetryIf(py_trees.decorators.Retry):
    """:class:`py_trees.decorators.Retry` that re-runs its child only while ``should_retry()`` says the
    failure is worth another attempt (up to ``num_failures`` attempts in all)."""

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        num_failures: int,
        should_retry: Callable[[], bool],
    ) -> None:
        super().__init__(name=name, child=child, num_failures=num_failures)
        self.should_retry = should_retry

    def update(self) -> Status:
        if self.decorated.status == Status.FAILURE and not self.should_retry():
            self.feedback_message = "final failure (not retryable)"
            return Status.FAILURE
        return super().update()


def find_subtree(
    skill: FindObjectSkill, *, attempts: int = 2, query: str | None = None, **goal_options
) -> py_trees.behaviour.Behaviour:
    """FindObject for /mission/query (or ``query``) with retries of retryable failures."""
    if attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {attempts}")
    find = FindObject("find_object", skill, query=query, **goal_options)

    def retryable() -> bool:
        return find.result is not None and find.result.error_code in RETRYABLE

    return RetryIf("retry", find, attempts, retryable)


def mission_tree(
    skill: FindObjectSkill,
    *,
    text: str | None = None,
    attempts: int = 2,
    on_report: Callable[[FindObjectResult], None] | None = None,
    **goal_options,
) -> py_trees.composites.Sequence:
    """The "get X" tree (module docstring) for command ``text`` (default: read /mission/text)."""
    return py_trees.composites.Sequence(
        "mission",
        memory=True,
        children=[
            ParseCommand("parse", text=text),
            py_trees.decorators.FailureIsSuccess(
                "find", find_subtree(skill, attempts=attempts, **goal_options)
            ),
            Report("report", on_report),
        ],
    )


def run_tree(
    root: py_trees.behaviour.Behaviour, *, period_s: float = 0.1, timeout_s: float | None = None
) -> Status:
    """Tick ``root`` every ``period_s`` until it is no longer RUNNING; on KeyboardInterrupt (re-raised)
    or after ``timeout_s`` (FAILURE) the tree is stopped: running behaviours are terminated, which
    cancels them and stops the robot."""
    tree = py_trees.trees.BehaviourTree(root)
    t_end = None if timeout_s is None else time.monotonic() + timeout_s
    try:
        while True:
            tree.tick()
            if root.status != Status.RUNNING:
                return root.status
            if t_end is not None and time.monotonic() > t_end:
                root.stop(Status.INVALID)  # terminate(INVALID) down the running branch: cancels
                return Status.FAILURE
            time.sleep(period_s)
    except BaseException:
        root.stop(Status.INVALID)
        raise


def blackboard(key: str):  # noqa: ANN201 - any blackboard value
    """Read ``/mission/<key>`` (e.g. "result", "progress", "error"); KeyError when unset."""
    return py_trees.blackboard.Blackboard.get(f"{NAMESPACE}/{key}")
