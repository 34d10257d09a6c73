"""py_trees behaviours and the mission tree, ticked with fakes: RUNNING then SUCCESS/FAILURE, the result
on the blackboard, terminate cancels, retries only retryable failures, unknown commands fail cleanly."""

from __future__ import annotations

import math
import threading
import time

import py_trees
import pytest
from py_trees.common import Status
from skill_fakes import FakeBase, FakeTorso, FakeWorldModel, Room, check_stopped, fast_cfg

from behaviors.actions import FindObject, NavigateTo, ScanRoom, SetTorso
from behaviors.mission import blackboard, mission_tree, run_tree
from skills.find_object import ErrorCode, FindObjectGoal, FindObjectResult, Progress


class ScriptedSkill:
    """Stands in for FindObjectSkill: each run takes ``duration_s`` (or until canceled) and returns
    the next code of ``codes``; it reports one progress event per run."""

    def __init__(self, codes: list[ErrorCode], duration_s: float = 0.3) -> None:
        self.codes = list(codes)
        self.duration_s = duration_s
        self.goals: list[FindObjectGoal] = []
        self.canceled = threading.Event()

    def run(self, goal: FindObjectGoal, on_progress=None) -> FindObjectResult:
        self.goals.append(goal)
        if on_progress:
            on_progress(Progress("scan", "scanning", 3, 1, 500, 12.0, None, (0.0, 0.0, 0.0), None, None))
        if self.canceled.wait(self.duration_s):
            self.canceled.clear()
            return FindObjectResult(goal.query, ErrorCode.CANCELED, "canceled during scan")
        code = self.codes.pop(0)
        return FindObjectResult(goal.query, code, code.name.lower())

    def cancel(self) -> None:
        self.canceled.set()


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def tick_until_done(root, timeout_s: float = 10.0) -> list[Status]:
    tree = py_trees.trees.BehaviourTree(root)
    statuses = []
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        tree.tick()
        statuses.append(root.status)
        if root.status != Status.RUNNING:
            return statuses
        time.sleep(0.02)
    raise AssertionError(f"tree still running after {timeout_s} s")


def test_find_object_is_running_then_succeeds_with_the_result_on_the_blackboard():
    skill = ScriptedSkill([ErrorCode.NONE])
    b = FindObject("find", skill, query="first aid kit", timeout_s=30.0)
    statuses = tick_until_done(b)
    assert statuses[0] == Status.RUNNING and statuses[-1] == Status.SUCCESS
    assert skill.goals[0].query == "first aid kit" and skill.goals[0].timeout_s == 30.0
    result = blackboard("result")
    assert result.error_code is ErrorCode.NONE and result.query == "first aid kit"
    assert blackboard("progress").phase == "scan"


def test_find_object_failure_is_failure():
    b = FindObject("find", ScriptedSkill([ErrorCode.NOT_FOUND]), query="unicorn")
    assert tick_until_done(b)[-1] == Status.FAILURE
    assert blackboard("result").error_code is ErrorCode.NOT_FOUND


def test_terminate_cancels_the_skill():
    skill = ScriptedSkill([ErrorCode.NONE], duration_s=30.0)
    b = FindObject("find", skill, query="volleyball")
    tree = py_trees.trees.BehaviourTree(b)
    tree.tick()
    assert b.status == Status.RUNNING
    t0 = time.monotonic()
    b.stop(Status.INVALID)  # preempted: terminate(INVALID)
    assert time.monotonic() - t0 < 2.0
    assert b.status == Status.INVALID
    assert blackboard("result").error_code is ErrorCode.CANCELED


def test_mission_retries_a_retryable_failure_then_succeeds():
    skill = ScriptedSkill([ErrorCode.VERIFICATION_FAILED, ErrorCode.NONE], duration_s=0.1)
    reports: list[FindObjectResult] = []
    root = mission_tree(skill, text="get a stain remover spray", attempts=3, on_report=reports.append)
    statuses = tick_until_done(root)
    assert Status.RUNNING in statuses and statuses[-1] == Status.SUCCESS
    assert [g.query for g in skill.goals] == ["stain remover spray"] * 2
    assert blackboard("query") == "stain remover spray"
    assert len(reports) == 1 and reports[0].success


def test_mission_does_not_retry_a_hardware_fault_and_still_reports():
    skill = ScriptedSkill([ErrorCode.HARDWARE_FAULT, ErrorCode.NONE], duration_s=0.05)
    reports: list[FindObjectResult] = []
    root = mission_tree(skill, text="find the first aid kit", attempts=3, on_report=reports.append)
    assert tick_until_done(root)[-1] == Status.FAILURE
    assert len(skill.goals) == 1
    assert [r.error_code for r in reports] == [ErrorCode.HARDWARE_FAULT]


def test_mission_gives_up_after_the_attempts():
    skill = ScriptedSkill([ErrorCode.NO_VALID_PATH] * 3, duration_s=0.05)
    root = mission_tree(skill, text="go to the wet floor sign", attempts=2)
    assert tick_until_done(root)[-1] == Status.FAILURE
    assert len(skill.goals) == 2
    assert blackboard("result").error_code is ErrorCode.NO_VALID_PATH


def test_find_object_without_a_query_fails_cleanly():
    b = FindObject("find", ScriptedSkill([ErrorCode.NONE]))  # nothing on /mission/query
    assert tick_until_done(b)[-1] == Status.FAILURE
    assert "query" in b.feedback_message


def test_mission_with_an_unknown_command_fails_before_the_skill():
    skill = ScriptedSkill([ErrorCode.NONE])
    root = mission_tree(skill, text="sing me a song")
    assert tick_until_done(root)[-1] == Status.FAILURE
    assert skill.goals == []
    assert blackboard("error")


def test_run_tree_interrupt_cancels(monkeypatch):
    skill = ScriptedSkill([ErrorCode.NONE], duration_s=30.0)
    root = mission_tree(skill, text="get a stain remover spray")
    t0 = time.monotonic()
    assert run_tree(root, period_s=0.02, timeout_s=0.5) == Status.FAILURE
    assert time.monotonic() - t0 < 3.0
    assert blackboard("result").error_code is ErrorCode.CANCELED


def test_set_torso_runs_until_there(robot_cfg):
    torso = FakeTorso(robot_cfg, speed=0.5)
    b = SetTorso("torso up", torso, 0.3)
    statuses = tick_until_done(b)
    assert statuses[0] == Status.RUNNING and statuses[-1] == Status.SUCCESS
    assert torso.height() == pytest.approx(0.3, abs=0.01)  # within the tolerance


def test_set_torso_fails_when_stuck_or_out_of_range(robot_cfg):
    torso = FakeTorso(robot_cfg)
    torso.stuck = True
    assert tick_until_done(SetTorso("stuck", torso, 0.3, timeout_s=0.2))[-1] == Status.FAILURE
    bad = SetTorso("too high", FakeTorso(robot_cfg), 5.0)
    assert tick_until_done(bad)[-1] == Status.FAILURE
    assert "outside" in bad.feedback_message


def _world(robot_cfg, start=(0.0, 0.0, 0.0)):
    cfg = fast_cfg(robot_cfg)
    base = FakeBase(cfg, start)
    torso = FakeTorso(cfg)
    return cfg, base, torso, FakeWorldModel(cfg, base, torso, Room())


def test_scan_room_turns_at_each_height(robot_cfg):
    cfg, base, torso, world = _world(robot_cfg)
    try:
        b = ScanRoom("scan", base, torso, world, heights=(0.0, 0.2), omega=3.0)
        assert tick_until_done(b, timeout_s=15.0)[-1] == Status.SUCCESS
        assert base.turned >= 2 * 1.9 * math.pi
        assert torso.targets == [0.0, 0.2]
        assert world.starts == world.stops == 1
        check_stopped(base)
    finally:
        base.close()


def test_navigate_to_reaches_the_pose_and_can_be_preempted(robot_cfg):
    cfg, base, torso, world = _world(robot_cfg, start=(-1.0, -1.0, 0.0))
    try:
        b = NavigateTo("go", base, world, pose=(1.0, 0.5, math.pi / 2))
        assert tick_until_done(b, timeout_s=20.0)[-1] == Status.SUCCESS
        x, y, yaw = base.planar()
        assert math.hypot(x - 1.0, y - 0.5) <= cfg.navigation.follower.goal_tolerance_m + 0.02
        check_stopped(base)
        # preempt a second drive: the follower is canceled and the base stops
        back = NavigateTo("back", base, world, pose=(-2.0, -2.0, 0.0))
        tree = py_trees.trees.BehaviourTree(back)
        tree.tick()
        time.sleep(0.5)
        back.stop(Status.INVALID)
        check_stopped(base)
        assert math.hypot(base.planar()[0] + 2.0, base.planar()[1] + 2.0) > 0.5
    finally:
        base.close()
