"""`legs mission` end to end in the simulated kitchen: the report folder, NOT_FOUND for an absent
object, and a drive fault injected mid-mission (HARDWARE_FAULT with the robot stopped).

The two live missions are marked slow (`make bench`): on a loaded 2-core machine the emulated drives
sometimes miss their real-time deadlines while the mapper trains (a spurious HARDWARE_FAULT), which
would make the default suite flaky; see the README's status."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from nav.occupancy import OccupancyGrid
from skills.cli import UsageError
from skills.find_object import Progress
from skills.mission_cmd import execute_mission, format_progress
from skills.report import MissionRecord, write_report


def test_unknown_command_is_bad_input_before_the_robot_starts(robot_cfg, tmp_path):
    with pytest.raises(UsageError, match="get a stain remover spray"):
        execute_mission(robot_cfg, "sing a song", out=tmp_path / "m")
    assert not (tmp_path / "m").exists()


def test_progress_line_shows_phase_map_and_eta():
    p = Progress("navigate", "following the path", 120, 40, 35000, 21.5, 0.8, (1.0, 2.0, 0.0), 3.2, 9.0)
    line = format_progress(p, 65.0)
    for part in (
        "navigate",
        "frames 120",
        "kf 40",
        "gaussians 35000",
        "PSNR 21.5 dB",
        "3.2 m to go",
        "ETA 9s",
    ):
        assert part in line


def test_report_writes_the_true_trajectory_for_the_tracking_log(tmp_path):
    grid = OccupancyGrid(np.zeros((20, 20), np.int8), 0.05, (0.0, 0.0))
    true = np.array([[10.0, 0.1, 0.2, 0.0], [10.1, 0.2, 0.2, 0.1], [10.2, 0.3, 0.25, 0.2]])
    rec = MissionRecord(summary={"query": "mug", "success": False}, grid=grid, true_trajectory=true)
    write_report(rec, tmp_path)
    rows = np.loadtxt(tmp_path / "true_trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows, true, atol=1e-4)
    assert (tmp_path / "true_trajectory.csv").read_text().startswith("t,x,y,yaw\n")
    assert (tmp_path / "occupancy.png").is_file()


def true_at(true: np.ndarray, t: float) -> np.ndarray:
    """(x, y) of a true_trajectory.csv table (rows t, x, y, yaw) at time t."""
    return np.array([np.interp(t, true[:, 0], true[:, k]) for k in (1, 2)])


@pytest.mark.slow
def test_absent_object_is_not_found_and_the_report_is_complete(tmp_path):
    out = tmp_path / "mission"
    cmd = [sys.executable, "-m", "skills", "mission", "find the volleyball", "--scene", "kitchen"]
    cmd += ["--out", str(out), "--timeout", "150", "--attempts", "1", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 1, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary["error_code"] == "NOT_FOUND" and summary["success"] is False
    assert summary["query"] == "volleyball" and summary["object_point"] is None
    assert summary["distance_to_object_m"] is None  # the kitchen has no volleyball to measure against
    assert "scan" in summary["phases"] and summary["elapsed_s"] > 0
    assert summary["device_diagnostics"]["torso_link"]["requests"] > 0  # the devices' counters, reported
    assert summary["mapping"]["keyframes"] > 0 and "segments" in summary["mapping"]
    # the estimate against the truth (evaluation only): scanning and exploring keep the map sound
    assert summary["localization_error_m"] < 0.3 and summary["localization_error_deg"] < 5.0, summary
    assert summary["contacts"] == {}, summary["contacts"]  # the base touched nothing (ground truth)
    report = (out / "report.md").read_text()
    assert "## Devices" in report and "## Mapping" in report and "estimate is off by" in report
    assert "scan" in proc.stderr and "gaussians" in proc.stderr  # progress was shown
    for name in ("report.md", "result.json", "occupancy.png", "final_view.png", "map.yaml", "map.pgm"):
        assert (out / name).is_file(), name
    assert json.loads((out / "result.json").read_text()) == summary
    assert summary["events"][-1][1:] == ["result", summary["message"]]  # the skill's steps, in the report
    assert "## Skill steps" in (out / "report.md").read_text()
    took = [float(m.split("(query ")[1].split(" s)")[0]) for _, _, m in summary["events"] if "(query " in m]
    assert took and all(0 <= t < 60 for t in took), summary["events"]  # each map query says how long it took
    grid = OccupancyGrid.load_nav2(out / "map.yaml")
    assert (grid.data == 100).sum() > 100 and (grid.data == 0).sum() > 1000  # the scan mapped the room
    assert (out / "map" / "gaussians.ply").is_file()
    assert not (out / "work").exists()  # the scratch folder is removed once the map is saved
    # The map's tracking log and the true trajectory share a clock and a frame (for diagnosis).
    log = list(csv.DictReader((out / "map" / "tracking.csv").open()))
    true = np.loadtxt(out / "true_trajectory.csv", delimiter=",", skiprows=1)
    assert len(log) == summary["mapping"]["tracked"]
    last = log[-1]
    assert true[0, 0] <= float(last["stamp"]) <= true[-1, 0] + 1.0
    est = np.array([float(last["x"]), float(last["y"])])
    assert np.linalg.norm(est - true_at(true, float(last["stamp"]))) < 0.3


@pytest.mark.slow
def test_drive_fault_mid_mission_returns_hardware_fault_with_the_robot_stopped(robot_cfg, tmp_path):
    seen: dict[str, object] = {}

    def inject(robot) -> None:  # evaluation side: the skill only sees the fault through its drivers
        time.sleep(12.0)
        robot.inject_fault("left_drive", "drive_fault")
        time.sleep(1.5)
        a = robot.true_pose()
        time.sleep(1.0)
        seen["poses"] = (a, robot.true_pose())

    summary = execute_mission(
        robot_cfg,
        "get a stain remover spray",
        out=tmp_path / "m",
        timeout_s=120,
        attempts=1,
        during=inject,
        robot_options={"scene": "kitchen"},
    )
    assert summary["error_code"] == "HARDWARE_FAULT", summary["message"]
    assert "over-current" in summary["message"]  # the injected fault, not a spurious deadline miss
    assert summary["device_diagnostics"]["torso_link"]["failures"] == 0  # the torso link stayed up
    (x0, y0, yaw0), (x1, y1, yaw1) = seen["poses"]
    assert math.hypot(x1 - x0, y1 - y0) < 0.01 and abs(yaw1 - yaw0) < math.radians(1.0)
    assert (tmp_path / "m" / "report.md").is_file() and (tmp_path / "m" / "map").is_dir()
    assert np.isfinite(summary["elapsed_s"])
