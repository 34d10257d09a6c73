"""py_trees behaviours that wrap the robot's skills.

Long actions (:class:`FindObject`, :class:`ScanRoom`, :class:`NavigateTo`) run on a worker thread and
return RUNNING until it ends, so the tree keeps ticking (and can preempt them); preempting one
(``terminate(INVALID)``, e.g. a higher-priority branch takes over or the tree is interrupted) cancels
the work and waits for the robot to stop. :class:`SetTorso` polls the torso on each tick.

Blackboard keys live under ``/mission`` (:data:`KEYS`); workers never touch the blackboard, so all
writes happen on the ticking thread.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import py_trees
from py_trees.common import Access, Status

from hardware.errors import HardwareFault
from hardware.interfaces import Base, Torso
from nav.follower import PathFollower
from skills.commands import UnknownCommand, parse_command
from skills.find_object import (
    ErrorCode,
    FindObjectGoal,
    FindObjectResult,
    FindObjectSkill,
    Progress,
    drive_to,
    scan_in_place,
)
from skills.world_model import WorldModel

NAMESPACE = "/mission"
KEYS = {
    "text": "the command as spoken or typed (str)",
    "call": "the parsed skills.commands.SkillCall",
    "query": "what to find (str)",
    "progress": "the latest skills.find_object.Progress",
    "result": "the skills.find_object.FindObjectResult of the last attempt",
    "error": "why the mission failed before the skill ran (str)",
    "goal_pose": "(x, y, yaw) for NavigateTo",
}
JOIN_TIMEOUT_S = 30.0  # a canceled worker stops the base within a control period; queries take longer


def _client(behaviour: py_trees.behaviour.Behaviour, **keys: Access) -> py_trees.blackboard.Client:
    bb = behaviour.attach_blackboard_client(name=behaviour.name, namespace=NAMESPACE)
    for key, access in keys.items():
        bb.register_key(key=key, access=access)
    return bb


class ThreadedAction(py_trees.behaviour.Behaviour):
    """Runs :meth:`work` on a worker thread from :meth:`initialise`; RUNNING while it runs, then SUCCESS
    or FAILURE as it returned True or False. An exception in it is FAILURE with the message in
    ``feedback_message`` (and kept in ``error``). Subclasses implement :meth:`work` (which must honour
    ``cancel``) and may extend :meth:`cancel`."""

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._ok = False
        self.error: BaseException | None = None

    def work(self, cancel: threading.Event) -> bool:
        raise NotImplementedError

    def initialise(self) -> None:
        self._cancel = threading.Event()
        self._ok, self.error = False, None
        self.feedback_message = "started"
        self._thread = threading.Thread(target=self._run, name=f"bt-{self.name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._ok = bool(self.work(self._cancel))
        except Exception as e:  # reported as FAILURE; a crashed worker must not look like RUNNING
            self.error = e
            self.feedback_message = f"{type(e).__name__}: {e}"

    def update(self) -> Status:
        if self._thread is not None and self._thread.is_alive():
            return Status.RUNNING
        return Status.SUCCESS if self._ok else Status.FAILURE

    def cancel(self) -> None:
        self._cancel.set()

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._thread is not None and self._thread.is_alive():
            self.cancel()
            self._thread.join(JOIN_TIMEOUT_S)
            self.feedback_message = "canceled"


class FindObject(ThreadedAction):
    """Run :class:`~skills.find_object.FindObjectSkill` for the blackboard's ``query`` (or a fixed
    ``query``). Writes ``progress`` while running and ``result`` when done; SUCCESS iff the result's
    error code is NONE. ``goal_options`` go to :class:`FindObjectGoal` (standoff_m, timeout_s, ...)."""

    def __init__(
        self, name: str, skill: FindObjectSkill, *, query: str | None = None, **goal_options
    ) -> None:
        super().__init__(name)
        self.skill = skill
        self.query = query
        self.goal_options = goal_options
        self.bb = _client(self, query=Access.READ, progress=Access.WRITE, result=Access.WRITE)
        self.result: FindObjectResult | None = None
        self._progress: Progress | None = None
        self._goal: FindObjectGoal | None = None

    def initialise(self) -> None:
        self.result, self._progress = None, None
        try:  # a missing or bad query fails the behaviour (in work) instead of raising out of tick()
            self._goal = FindObjectGoal(query=self.query or self.bb.query, **self.goal_options)
            self._bad_goal: Exception | None = None
        except (KeyError, TypeError, ValueError) as e:
            self._goal, self._bad_goal = None, e
        super().initialise()

    def work(self, cancel: threading.Event) -> bool:
        def on_progress(p: Progress) -> None:
            self._progress = p

        if self._goal is None:
            raise ValueError(f"no valid goal: {self._bad_goal}")
        self.result = self.skill.run(self._goal, on_progress)
        return self.result.success

    def cancel(self) -> None:
        super().cancel()
        self.skill.cancel()

    def update(self) -> Status:
        status = super().update()
        if self._progress is not None:
            self.bb.progress = self._progress
            self.feedback_message = f"{self._progress.phase}: {self._progress.message}"
        if status != Status.RUNNING and self.result is not None:
            self.bb.result = self.result
            self.feedback_message = f"{self.result.error_code.name}: {self.result.message}"
        return status

    def terminate(self, new_status: Status) -> None:
        super().terminate(new_status)
        if new_status == Status.INVALID and self.result is not None:
            self.bb.result = self.result  # the CANCELED result of a preempted run


class ScanRoom(ThreadedAction):
    """Turn a full circle at each torso height (default robot.yaml min and max) while the world model
    maps; SUCCESS when every turn completed."""

    def __init__(
        self,
        name: str,
        base: Base,
        torso: Torso,
        world: WorldModel,
        *,
        heights: tuple[float, ...] | None = None,
        omega: float = 0.4,
        timeout_s: float = 120.0,
    ) -> None:
        super().__init__(name)
        self.base, self.torso, self.world = base, torso, world
        cfg = world.cfg
        self.heights = heights or (cfg.torso.min_height_m, cfg.torso.max_height_m)
        self.omega = omega
        self.timeout_s = timeout_s

    def work(self, cancel: threading.Event) -> bool:
        self.world.start()
        try:
            code, message = scan_in_place(
                self.base,
                self.torso,
                self.world,
                self.heights,
                self.omega,
                cancel=cancel,
                timeout_s=self.timeout_s,
            )
        finally:
            self.base.stop()
            self.world.stop()
        self.feedback_message = message
        return code is ErrorCode.NONE


class NavigateTo(ThreadedAction):
    """Plan on the world model's grid and drive to the blackboard's ``goal_pose`` (or a fixed ``pose``)
    (x, y, yaw), replanning when blocked; mapping stays online while driving."""

    def __init__(
        self,
        name: str,
        base: Base,
        world: WorldModel,
        *,
        pose: tuple[float, float, float] | None = None,
        timeout_s: float = 120.0,
    ) -> None:
        super().__init__(name)
        self.base, self.world = base, world
        self.pose = pose
        self.timeout_s = timeout_s
        self.follower = PathFollower(base, world.cfg, world.base_pose)
        self.bb = _client(self, goal_pose=Access.READ)
        self._goal: tuple[float, float, float] | None = None

    def initialise(self) -> None:
        try:
            goal = self.pose if self.pose is not None else self.bb.goal_pose
        except KeyError:
            goal = None
        ok = goal is not None and len(goal) == 3 and all(math.isfinite(float(v)) for v in goal)
        self._goal = (float(goal[0]), float(goal[1]), float(goal[2])) if ok else None
        self._bad_goal = goal
        super().initialise()

    def work(self, cancel: threading.Event) -> bool:
        if self._goal is None:
            raise ValueError(f"NavigateTo needs a finite (x, y, yaw) goal, got {self._bad_goal!r}")
        self.world.start()
        try:
            out = drive_to(self.follower, self.world, self._goal, cancel=cancel, timeout_s=self.timeout_s)
        finally:
            self.world.stop()
        self.feedback_message = f"{out.code.name}: {out.message}"
        return out.code is ErrorCode.NONE


class SetTorso(py_trees.behaviour.Behaviour):
    """Move the torso to ``height`` m: RUNNING until within ``tolerance_m``; FAILURE on a torso fault,
    a height outside the limits, or no arrival within ``timeout_s``. Preempted, it stops the torso."""

    def __init__(
        self, name: str, torso: Torso, height: float, *, tolerance_m: float = 0.01, timeout_s: float = 15.0
    ) -> None:
        super().__init__(name=name)
        self.torso, self.height = torso, height
        self.tolerance_m, self.timeout_s = tolerance_m, timeout_s
        self._t_end = 0.0
        self._failed: str | None = None

    def initialise(self) -> None:
        self._t_end = time.monotonic() + self.timeout_s
        self._failed = None
        try:
            self.torso.move_to(self.height)
        except (HardwareFault, ValueError) as e:
            self._failed = f"{type(e).__name__}: {e}"

    def update(self) -> Status:
        if self._failed:
            self.feedback_message = self._failed
            return Status.FAILURE
        try:
            h = self.torso.height()
        except HardwareFault as e:
            self.feedback_message = f"{type(e).__name__}: {e}"
            return Status.FAILURE
        if abs(h - self.height) <= self.tolerance_m:
            self.feedback_message = f"at {h:.3f} m"
            return Status.SUCCESS
        if time.monotonic() > self._t_end:
            self.feedback_message = f"did not reach {self.height:.3f} m in {self.timeout_s} s (at {h:.3f} m)"
            return Status.FAILURE
        self.feedback_message = f"moving: {h:.3f} -> {self.height:.3f} m"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            try:
                self.torso.stop()
            except HardwareFault:
                pass  # a faulted torso controller has stopped already


class ParseCommand(py_trees.behaviour.Behaviour):
    """Parse the blackboard's ``text`` (or a fixed ``text``) with :func:`skills.commands.parse_command`:
    writes ``call`` and ``query``; FAILURE with ``error`` set for a command it does not know."""

    def __init__(self, name: str, *, text: str | None = None) -> None:
        super().__init__(name=name)
        self.text = text
        self.bb = _client(self, text=Access.READ, call=Access.WRITE, query=Access.WRITE, error=Access.WRITE)

    def update(self) -> Status:
        text = self.text if self.text is not None else self.bb.text
        try:
            call = parse_command(text)
        except UnknownCommand as e:
            self.bb.error = str(e)
            self.feedback_message = str(e)
            return Status.FAILURE
        self.bb.call, self.bb.query = call, call.query
        self.feedback_message = f"{call.skill}(query={call.query!r})"
        return Status.SUCCESS


class Report(py_trees.behaviour.Behaviour):
    """Hand the blackboard's ``result`` to ``on_report`` (print it, speak it, publish it); SUCCESS iff
    the result is a success, so the tree's status is the mission's."""

    def __init__(self, name: str, on_report: Callable[[FindObjectResult], None] | None = None) -> None:
        super().__init__(name=name)
        self.on_report = on_report
        self.bb = _client(self, result=Access.READ)

    def update(self) -> Status:
        if not self.bb.exists("result"):
            self.feedback_message = "no result to report"
            return Status.FAILURE
        result: FindObjectResult = self.bb.result
        if self.on_report is not None:
            self.on_report(result)
        self.feedback_message = f"{result.error_code.name}: {result.message}"
        return Status.SUCCESS if result.success else Status.FAILURE
