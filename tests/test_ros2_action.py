"""The FindObject interface package and the action between processes: the robot side (a RobotNode on
fakes) and the mapper side (MapperNode serving a stand-in skill that drives the remote base) run as
two processes on an isolated ROS domain with localhost discovery; this process is the client."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("legs_interfaces", reason="run scripts/build_ros_interfaces.sh")

from domain_coordinator import domain_id  # noqa: E402
from legs_interfaces.action import FindObject  # noqa: E402
from nav_msgs.msg import Odometry as OdometryMsg  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from hardware.ros2_robot import SENSOR_QOS, TOPIC_ODOM, init_ros  # noqa: E402
from skills.find_object import ErrorCode  # noqa: E402
from skills.ros2.action_client import FindObjectClient  # noqa: E402
from skills.ros2.protocol import CODE_NAMES  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def test_interface_build_is_idempotent_and_codes_match_the_skill():
    t0 = time.monotonic()
    r = subprocess.run(["bash", "scripts/build_ros_interfaces.sh"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "building" not in r.stdout and time.monotonic() - t0 < 20, "the stamp should skip the build"
    assert sorted(CODE_NAMES.values()) == sorted(c.name for c in ErrorCode)
    assert len(CODE_NAMES) == len(ErrorCode)  # distinct values
    fields = FindObject.Goal.get_fields_and_field_types()
    assert fields == {
        "query": "string",
        "standoff_m": "float",
        "explore_if_not_found": "boolean",
        "timeout": "float",
    }
    result = FindObject.Result.get_fields_and_field_types()
    assert result["object_point"] == "geometry_msgs/PointStamped" and result["error_code"] == "uint8"
    feedback = FindObject.Feedback.get_fields_and_field_types()
    assert {"phase", "best_score", "current_pose", "distance_remaining"} <= set(feedback)


def _start(role: str, domain: int, log: Path) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, str(REPO / "tests" / "ros2_fakes.py"), role, str(domain)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=log.open("w"),
        text=True,
    )
    assert p.stdout.readline().strip() == "ready", f"{role} did not start: {log.read_text()[-2000:]}"
    return p


@pytest.fixture
def two_processes(robot_cfg, tmp_path):
    with domain_id() as domain:
        procs = [_start(r, domain, tmp_path / f"{r}.log") for r in ("robot", "mapper")]
        init_ros(robot_cfg, domain)
        node = Node("test_client")
        odom: list[tuple[float, float]] = []  # (received monotonic, v)
        node.create_subscription(
            OdometryMsg,
            TOPIC_ODOM,
            lambda m: odom.append((time.monotonic(), m.twist.twist.linear.x)),
            SENSOR_QOS,
        )
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        threading.Thread(target=ex.spin, daemon=True).start()
        client = FindObjectClient(node)
        try:
            assert client.wait_for_server(20.0), "no /find_object server"
            yield client, odom, procs, tmp_path
        finally:
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.shutdown()
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=10)


def test_action_round_trip_rejections_and_cancel_stops_the_robot(two_processes, robot_cfg):
    client, odom, procs, logs = two_processes

    # invalid goals are rejected with a reason
    r = client.find("")
    assert (r["accepted"], r["status"]) == (False, "REJECTED") and "empty" in r["error_msg"]
    r = client.find("x" * (robot_cfg.ros2.max_query_length + 1))
    assert not r["accepted"] and "max_query_length" in r["error_msg"]
    r = client.find("spray\x07")
    assert not r["accepted"] and "non-printable" in r["error_msg"]

    # a goal runs to its end with feedback: the stand-in skill ends NOT_FOUND after its timeout
    feedback: list[dict] = []
    r = client.find("stain remover spray", timeout_s=3.0, on_feedback=feedback.append)
    assert r["accepted"] and r["status"] == "ABORTED" and r["error_code"] == "NOT_FOUND", r
    assert len(feedback) >= 3 and feedback[-1]["phase"] == "scan" and feedback[-1]["best_score"] == 0.25
    assert feedback[-1]["current_pose"][0] > 0.0, "the remote base drove forward"
    assert r["object_point"] is None and r["final_pose"] == [0.0, 0.0, 0.0]

    # cancel: the second goal is refused while the first runs, the first ends CANCELED, robot stopped
    cancel = threading.Event()
    out: dict = {}
    fb: list[dict] = []
    t = threading.Thread(
        target=lambda: out.update(client.find("mug", timeout_s=30.0, on_feedback=fb.append, cancel=cancel))
    )
    t.start()
    deadline = time.monotonic() + 10
    while len(fb) < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    busy = client.find("another mug")
    assert not busy["accepted"] and "another find_object goal is active" in busy["error_msg"]
    assert odom and odom[-1][1] == pytest.approx(0.3), "the robot drives while the goal runs"
    t_cancel = time.monotonic()
    cancel.set()
    t.join(timeout=10)
    assert out["status"] == "CANCELED" and out["error_code"] == "CANCELED", out
    deadline = time.monotonic() + 2.0
    while (stopped_at := next((t for t, v in odom if t > t_cancel and v == 0.0), None)) is None:
        if time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert stopped_at is not None, (
        f"no stop in the robot's odometry: {[(round(t - t_cancel, 2), v) for t, v in odom[-5:]]}"
    )
    assert stopped_at - t_cancel < 1.0, f"robot stopped {stopped_at - t_cancel:.2f} s after cancel"
    time.sleep(0.3)
    assert all(v == 0.0 for t, v in odom if t > stopped_at + 0.1), "the robot moved again after cancel"
    assert all(p.poll() is None for p in procs), (logs / "mapper.log").read_text()[-2000:]


class _Lossy:
    """The action client's rcl handle, misbehaving as a network can: ``slow`` requests pause 0.3 s
    after being sent (the window in which rclpy 7.1 has sent a request but not yet registered its
    future, rclpy#1308); the first ``drop[name]`` calls of ``send_*_request`` are never sent and
    those of ``take_*_response`` lose what they took."""

    def __init__(self, handle, *, slow: tuple[str, ...] = (), drop: dict[str, int] | None = None) -> None:  # noqa: ANN001
        self._handle = handle
        self._slow = slow
        self._drop = dict(drop or {})
        self._fake_seq = 0

    def __getattr__(self, name: str):  # noqa: ANN204
        attr = getattr(self._handle, name)
        if name not in self._slow and name not in self._drop:
            return attr

        def call(*args):  # noqa: ANN002, ANN202
            if self._drop.get(name, 0) > 0:
                self._drop[name] -= 1
                if name.startswith("send_"):
                    self._fake_seq -= 1
                    return self._fake_seq  # a sequence number no response will carry
                attr(*args)
                return (None, None)
            out = attr(*args)
            if name in self._slow:
                time.sleep(0.3)  # the server's response arrives in this window
            return out

        return call


def _goals_accepted(logs: Path, query: str) -> int:
    return (logs / "mapper.log").read_text().count(f"accepted find_object goal {query!r}")


def _find_in_thread(client: FindObjectClient, query: str, limit_s: float = 30.0, **kw) -> dict:  # noqa: ANN003
    out: dict = {}
    t = threading.Thread(target=lambda: out.update(client.find(query, **kw)), daemon=True)
    t.start()
    t.join(timeout=limit_s)
    assert not t.is_alive(), f"find({query!r}) never returned"
    return out


def test_a_response_faster_than_the_clients_bookkeeping_is_not_lost(two_processes):
    """A goal's acceptance arriving before rclpy registers the request must still complete the goal
    (requests are made from the executor's thread; from the caller's thread this hangs forever)."""
    client, _, _, _ = two_processes
    handle = client._client._client_handle
    client._client._client_handle = _Lossy(handle, slow=("send_goal_request", "send_result_request"))
    out = _find_in_thread(client, "mug", timeout_s=1.0)
    assert out["accepted"] and out["error_code"] == "NOT_FOUND", out


def test_lost_requests_and_answers_are_resent_and_never_run_a_goal_twice(two_processes):
    """Each of the action's messages lost once: the goal still runs exactly once to its result, and a
    cancel still stops it; a server that never answers gives a clear error, not a hang."""
    client, _, _, logs = two_processes
    cases = {
        "lost goal": {"send_goal_request": 1},
        "lost acceptance": {"take_goal_response": 1},  # the resend is refused as a known goal id
        "lost result request": {"send_result_request": 1},
        "lost result": {"take_result_response": 1},
    }
    for i, (case, drop) in enumerate(cases.items()):
        c = FindObjectClient(client.node, answer_wait_s=1.0)
        c._client._client_handle = _Lossy(c._client._client_handle, drop=drop)
        query = f"mug {i}"
        out = _find_in_thread(c, query, timeout_s=1.0)
        assert out["accepted"] and out["error_code"] == "NOT_FOUND", (case, out)
        assert _goals_accepted(logs, query) == 1, case
        assert c._client._client_handle._drop == {k: 0 for k in drop}, f"{case}: nothing was lost"

    c = FindObjectClient(client.node, answer_wait_s=1.0)
    c._client._client_handle = _Lossy(c._client._client_handle, drop={"send_cancel_request": 1})
    cancel = threading.Event()
    threading.Timer(2.0, cancel.set).start()
    out = _find_in_thread(c, "mug to cancel", timeout_s=30.0, cancel=cancel)
    assert out["status"] == "CANCELED" and out["error_code"] == "CANCELED", out

    c = FindObjectClient(client.node, answer_wait_s=0.5, sends=2)
    c._client._client_handle = _Lossy(c._client._client_handle, drop={"send_goal_request": 2})
    out = _find_in_thread(c, "mug never sent", timeout_s=1.0)
    assert out["status"] == "NO_ANSWER" and not out["accepted"], out
    assert "did not answer the goal (sent 2 times" in out["error_msg"]
    assert _goals_accepted(logs, "mug never sent") == 0


def test_goals_are_refused_while_the_robot_is_silent(robot_cfg):
    """No robot node on the domain: the server refuses goals, naming the silent robot (in-process)."""
    from ros2_fakes import DriveUntilCanceled

    from skills.ros2.mapper_node import MapperNode
    from skills.ros2.robot_adapter import RobotClient

    cfg = robot_cfg.model_copy(update={"ros2": robot_cfg.ros2.model_copy(update={"frame_timeout_s": 0.3})})
    with domain_id() as domain:
        init_ros(cfg, domain)
        robot = RobotClient(cfg)
        skill = DriveUntilCanceled(robot.base)
        nodes = [robot, MapperNode(cfg, skill, robot), Node("test_client")]
        ex = SingleThreadedExecutor()
        for n in nodes:
            ex.add_node(n)
        threading.Thread(target=ex.spin, daemon=True).start()
        try:
            client = FindObjectClient(nodes[2])
            assert client.wait_for_server(10.0)
            r = client.find("red mug")
            assert not r["accepted"] and "no base status from the robot node" in r["error_msg"], r
        finally:
            ex.shutdown(timeout_sec=1.0)
            for n in nodes:
                n.destroy_node()
            rclpy.shutdown()


def test_find_cli_checks_the_goal_before_sending(capsys):
    from skills.cli import EXIT_BAD_INPUT, main

    assert main(["ros2", "find", "   ", "--json"]) == EXIT_BAD_INPUT
    assert "the query is empty" in capsys.readouterr().err
    assert main(["ros2", "find", "mug", "--timeout", "-1"]) == EXIT_BAD_INPUT
    assert "timeout must be finite and >= 0" in capsys.readouterr().err
