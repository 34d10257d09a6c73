"""Missions through the ROS 2 action, robot side and mapper side as separate processes on an isolated
ROS domain (localhost discovery), the client being ``legs ros2 find --json``:

- fake room: the real FindObjectSkill (planner, standoff, follower, verification) in the mapper
  process, driving a kinematic base in the robot process through /cmd_vel and localizing from its
  /odom; the world model is the skill tests' synthetic room (tests/ros2_fakes.py ``mapper-skill``);
- slow (``-m slow``): ``legs ros2 launch --scene kitchen``, the simulated robot and the real mapping and
  language field, found and not found.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("legs_interfaces", reason="run scripts/build_ros_interfaces.sh")

from domain_coordinator import domain_id  # noqa: E402
from ros2_fakes import SKILL_OBJECT  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
LEGS = [sys.executable, "-m", "skills"]


def _find(domain: int, text: str, *extra: str, logs: Path, timeout: float = 120.0) -> tuple[int, dict, str]:
    """``legs ros2 find TEXT --json`` → (exit code, result dict, stderr); a hang fails with the logs."""
    try:
        r = subprocess.run(
            [*LEGS, "ros2", "find", text, "--json", "--domain-id", str(domain), "--server-wait", "60"]
            + list(extra),
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as e:
        sides = "".join(f"\n--- {p.name}:\n{p.read_text()[-1500:]}" for p in sorted(logs.glob("*.log")))
        pytest.fail(f"legs ros2 find {text!r} still running after {timeout} s; stderr: {e.stderr}{sides}")
    try:
        out = json.loads(r.stdout)
    except json.JSONDecodeError:
        pytest.fail(
            f"legs ros2 find printed no JSON (rc {r.returncode}): {r.stdout[-1000:]} {r.stderr[-2000:]}"
        )
    return r.returncode, out, r.stderr


def _start(cmd: list[str], log: Path, *, wait_ready: bool = False) -> subprocess.Popen:
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=log.open("w"), text=True)
    if wait_ready:
        assert p.stdout.readline().strip() == "ready", f"{cmd} did not start: {log.read_text()[-2000:]}"
    return p


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_mission_found_and_not_found_through_the_action(tmp_path):
    with domain_id() as domain:
        helper = [sys.executable, str(REPO / "tests" / "ros2_fakes.py")]
        procs = [
            _start([*helper, "robot-kinematic", str(domain)], tmp_path / "robot.log", wait_ready=True),
            _start([*helper, "mapper-skill", str(domain)], tmp_path / "mapper.log", wait_ready=True),
        ]
        try:
            rc, out, err = _find(domain, "stain remover spray", "--timeout", "60", logs=tmp_path)
            logs = err[-1500:] + (tmp_path / "mapper.log").read_text()[-1500:]
            assert rc == 0 and out["status"] == "SUCCEEDED" and out["error_code"] == "NONE", logs
            assert out["verified"] and out["success"]
            assert out["object_point"] == pytest.approx(list(SKILL_OBJECT))
            x, y, _ = out["final_pose"]
            d = math.dist((x, y), SKILL_OBJECT[:2])
            # robot.yaml standoff 0.6-0.7 m; verification may look from 0.55 m, within the 0.10 m goal
            # tolerance, and the odometry a DDS hop behind carries it a few cm on (0.447 m once in CI)
            assert 0.40 < d < 0.85, f"stopped {d:.2f} m from the object"
            gx, gy, gyaw = out["goal_pose"]
            bearing = math.atan2(SKILL_OBJECT[1] - gy, SKILL_OBJECT[0] - gx)
            assert abs(math.remainder(bearing - gyaw, 2 * math.pi)) < 0.2, "the goal pose faces the object"
            assert "navigate" in err and "verify" in err, "feedback printed every phase"

            rc, out, err = _find(domain, "unicorn", "--no-explore", "--timeout", "60", logs=tmp_path)
            assert rc == 1 and out["status"] == "ABORTED" and out["error_code"] == "NOT_FOUND", err[-1500:]
            assert out["object_point"] is None and not out["verified"]
            assert all(p.poll() is None for p in procs), "a side exited during the missions"
        finally:
            _stop(procs)


@pytest.mark.slow
@pytest.mark.timeout(2400)  # two missions of up to 900 s each (the suite's default is 300 s)
def test_mission_in_simulation(tmp_path):
    """The whole system: sim robot process, mapper process with online mapping and the language field."""
    with domain_id() as domain:
        launch = _start(
            [*LEGS, "ros2", "launch", "--scene", "kitchen", "--domain-id", str(domain)],
            tmp_path / "launch.log",
        )
        try:
            rc, out, err = _find(
                domain, "stain remover spray", "--timeout", "900", logs=tmp_path, timeout=1000
            )
            log = err[-3000:] + (tmp_path / "launch.log").read_text()[-3000:]
            assert rc == 0 and out["error_code"] == "NONE", log
            rc, out, err = _find(
                domain, "purple unicorn", "--no-explore", "--timeout", "900", logs=tmp_path, timeout=1000
            )
            assert rc == 1 and out["error_code"] == "NOT_FOUND", err[-3000:]
        finally:
            _stop([launch])
