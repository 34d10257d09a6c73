"""The simulated robot end to end: real drivers -> emulated devices -> MuJoCo, recording and the demo."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bag import PoseReading, read_bag
from hardware.errors import EStopActive
from hardware.interfaces import Odometry, RigFrames
from sim.scene import Pass, Traversal, load_scene
from sim.traversal import OperatorParams, pass_polyline, pursuit_command, traversal_length_m

REPO = Path(__file__).resolve().parent.parent


def _hold(base, v: float, omega: float, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        base.command(v, omega)
        time.sleep(0.02)


@pytest.fixture(scope="module")
def robot(robot_cfg):
    from sim.robot import SimRobot

    with SimRobot(load_scene("kitchen"), robot_cfg, downscale=4) as r:
        yield r


@pytest.fixture(autouse=True)
def healthy_robot(request):
    """Each test that uses the shared robot starts it released and fault-free: a drive fault latched
    in an earlier test (a 0.22 s stall of this 2-core machine's control thread trips the drives' RPDO
    deadline) would otherwise fail every test after it."""
    if "robot" not in request.fixturenames:
        yield
        return
    r = request.getfixturevalue("robot")
    if r.base.safety.estop_latch.active:
        r.base.reset_estop()
    if r.base.safety.fault is not None:
        r.base.reset()
    yield


def test_robot_moves_only_through_its_drivers(robot):
    w = robot.world
    x0, y0, yaw0 = w.base_pose()
    time.sleep(0.5)  # no command: nothing moves
    assert np.allclose(w.base_pose(), (x0, y0, yaw0), atol=1e-4)
    odo0 = robot.base.odometry()
    _hold(robot.base, 0.3, 0.0, 1.5)
    robot.base.stop()
    time.sleep(0.6)
    x1, y1, _ = w.base_pose()
    moved = float(np.hypot(x1 - x0, y1 - y0))
    odo1 = robot.base.odometry()
    assert 0.25 < moved < 0.6
    # wheel odometry (from the emulated encoders over CAN) agrees with the true motion
    assert np.hypot(odo1.x - odo0.x, odo1.y - odo0.y) == pytest.approx(moved, abs=0.02)


def test_watchdog_stops_the_simulated_robot(robot):
    robot.base.command(0.3, 0.0)  # a single command, then silence
    time.sleep(1.2)
    v, _ = robot.world.base_velocity()
    assert abs(v) < 0.01


def test_estop_blocks_motion_until_reset(robot):
    robot.base.estop()
    p0 = robot.world.base_pose()
    with pytest.raises(EStopActive):
        robot.base.command(0.3, 0.0)
    time.sleep(0.3)
    assert np.allclose(robot.world.base_pose(), p0, atol=1e-4)
    robot.base.reset_estop()


def test_torso_lifts_the_cameras(robot):
    T0 = robot.rig.capture_with_truth()[1].T_world_cam["front"]
    robot.torso.move_to(0.15)
    deadline = time.monotonic() + 4.0
    while abs(robot.torso.height() - 0.15) > 0.002 and time.monotonic() < deadline:
        robot.base.command(0.0, 0.0)
        time.sleep(0.05)
    frames, truth = robot.rig.capture_with_truth()
    assert frames.torso_height == pytest.approx(0.15, abs=0.003)
    assert truth.T_world_cam["front"][2, 3] - T0[2, 3] == pytest.approx(0.15, abs=0.003)
    robot.torso.move_to(0.0)


def test_pure_pursuit_steers_toward_the_path():
    path = pass_polyline(Pass(waypoints=[(0.0, 0.0), (5.0, 0.0)]))
    params = OperatorParams()
    v, w, _ = pursuit_command((0.0, 0.2, 0.0), path, 0, params)  # left of the path: turn right
    assert v > 0 and w < 0
    v, w, _ = pursuit_command((0.0, -0.2, 0.0), path, 0, params)
    assert v > 0 and w > 0
    v, w, _ = pursuit_command((0.0, 0.0, np.pi), path, 0, params)  # facing away: turn on the spot
    assert v == 0 and abs(w) == params.max_omega
    closed = Traversal(passes=[Pass(waypoints=[(0, 0), (2, 0), (2, 2)], closed=True)])
    assert traversal_length_m(closed) == pytest.approx(4 + np.hypot(2, 2), rel=1e-6)


def _legs(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "skills", *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


def test_demo_records_a_bag_with_truth_kept_apart(tmp_path):
    out = tmp_path / "demo"
    r = _legs("sim", "demo", "--out", str(out), "--duration", "6", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(r.stdout)
    assert summary["captures"] >= 5 and summary["true_distance_m"] > 0.5
    for f in ("contact_sheet.png", "floor_plan.png", "summary.json", "robot.yaml"):
        assert (out / f).is_file(), f
    assert len(list((out / "frames").glob("*_rgb.png"))) == 3 * summary["captures"]
    records = list(read_bag(out / "bag"))
    rigs = [x for x in records if isinstance(x, RigFrames)]
    odos = [x for x in records if isinstance(x, Odometry)]
    assert len(rigs) == summary["captures"] and len(odos) > len(rigs)
    assert sorted(rigs[0].frames) == ["front", "left", "right"]
    assert not any(isinstance(x, PoseReading) for x in records), "ground truth leaked into the robot bag"
    truth = [x for x in read_bag(out / "ground_truth") if isinstance(x, PoseReading)]
    assert {t.topic for t in truth} >= {"/ground_truth/base_link", "/ground_truth/front/pose"}
    # one clock: every capture has wheel odometry stamped within half a second of it
    odo_t = np.array([o.stamp for o in odos])
    assert max(np.abs(odo_t - r.stamp).min() for r in rigs) < 0.5
    # odometry distance vs truth within 5 %
    assert summary["odometry_distance_m"] == pytest.approx(summary["true_distance_m"], rel=0.05)


def test_record_keeps_the_start_up_heap_out_of_the_collector(tmp_path, robot_cfg):
    # The drivers' threads share the recorder's process: two full collections of 223 and 269 ms, 95 s
    # into the grocery traversal, missed the drives' 220 ms RPDO deadline on every grocery recording.
    import gc

    from sim.recording import record

    frozen: list[int] = []
    summary = record(
        load_scene("kitchen"), robot_cfg, tmp_path / "rec", max_duration_s=1.5,
        on_capture=lambda frames, truth: frozen.append(gc.get_freeze_count()), log=lambda line: None,
    )  # fmt: skip
    assert summary.captures >= 1 and frozen and min(frozen) > 0
    assert gc.get_freeze_count() == 0  # handed back to the collector after the recording


def test_record_refuses_to_overwrite_and_rejects_unknown_names(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("earlier data")
    r = _legs("sim", "record", "--scene", "kitchen", "--out", str(tmp_path / "old"))
    assert r.returncode == 2 and "not empty" in r.stderr
    assert (tmp_path / "old" / "keep.txt").read_text() == "earlier data"
    r = _legs("sim", "record", "--scene", "kitchen", "--out", str(tmp_path / "new"), "--traversal", "zigzag")
    assert r.returncode == 2 and "default" in r.stderr and "zigzag" in r.stderr
    r = _legs("sim", "record", "--scene", "attic", "--out", str(tmp_path / "new2"))
    assert r.returncode == 2 and "kitchen" in r.stderr


def test_device_diagnostics_count_what_the_torso_link_lost(robot):
    d0 = robot.device_diagnostics()
    robot.torso_controller.drop_next(2)  # two requests lost on the wire: two driver timeouts, then a reply
    robot.torso.move_to(0.05)
    d1 = robot.device_diagnostics()
    link0, link1 = d0["torso_link"], d1["torso_link"]
    assert link1["timeouts"] - link0["timeouts"] == 2
    assert link1["retries"] - link0["retries"] >= 2
    assert link1["failures"] == link0["failures"]
    assert d1["torso_controller"]["replies_sent"] > d0["torso_controller"]["replies_sent"]
    assert d1["emulator_ticks"] > d0["emulator_ticks"]
    assert d1["emulator_max_tick_interval_ms"] >= 1000 / 200 - 1
    robot.torso.move_to(0.0)
