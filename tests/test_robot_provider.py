"""The robot provider plugin: robot software opens the simulated robot by name, never by import."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hardware.errors import HardwareFault
from hardware.interfaces import DriveState
from sim.provider import floor_distance_to_box, match_object
from sim.scene import load_scene
from skills.robots import open_robot, robot_kinds


def test_sim_kind_is_installed_and_unknown_kind_names_the_valid_ones(robot_cfg):
    assert "sim" in robot_kinds()
    with pytest.raises(KeyError, match="installed kinds are"):
        open_robot("warp-drive", robot_cfg)


def test_match_object_exact_then_unique_overlap():
    scene = load_scene("kitchen")
    assert match_object(scene, "stain remover spray") == "stain remover spray"
    assert match_object(scene, "the kettle") == "kettle"
    assert match_object(scene, "spray") is None  # two sprays: ambiguous
    assert match_object(scene, "volleyball") is None


def test_floor_distance_to_box():
    lo, hi = np.array([1.0, 1.0, 0.0]), np.array([2.0, 2.0, 1.0])
    assert floor_distance_to_box(np.array([1.5, 1.5]), lo, hi) == 0.0
    assert floor_distance_to_box(np.array([0.0, 1.5]), lo, hi) == pytest.approx(1.0)
    assert floor_distance_to_box(np.array([3.0, 3.0]), lo, hi) == pytest.approx(math.sqrt(2))


@pytest.mark.parametrize("separate_process", [True, False])
def test_session_exposes_hardware_and_measures_the_goal(robot_cfg, separate_process):
    with open_robot(
        "sim", robot_cfg, scene="kitchen", start=(2.0, 2.0, 0.0), separate_process=separate_process
    ) as robot:
        rig = robot.rig.capture()
        assert set(rig.frames) == set(robot_cfg.camera_names)
        assert robot.base.odometry() is not None
        ev = robot.evaluate_goal("kettle")
        x, y, _ = ev["true_final_pose"]
        assert (x, y) == pytest.approx((2.0, 2.0), abs=0.02)
        assert ev["localization_error_m"] is None  # no estimate given
        # The robot's own estimate (map frame = its start pose) against the truth.
        good = robot.evaluate_goal("kettle", final_pose=(0.0, 0.0, 0.0))
        assert good["localization_error_m"] < 0.02 and good["localization_error_deg"] < 1.0
        bad = robot.evaluate_goal("kettle", final_pose=(1.0, 1.0, math.radians(-40.0)))
        assert bad["localization_error_m"] == pytest.approx(math.sqrt(2), abs=0.02)
        assert bad["localization_error_deg"] == pytest.approx(40.0, abs=1.0)
        assert ev["object"] == "kettle" and ev["distance_to_object_m"] > 0.5
        assert 0.0 <= ev["facing_error_deg"] <= 180.0
        assert robot.evaluate_goal("volleyball")["distance_to_object_m"] is None
        # The robot's map frame starts at its start pose: a map point is compared in the world frame.
        assert robot.map_to_world(np.array([1.0, 0.0, 0.5])) == pytest.approx([3.0, 2.0, 0.5])
        p = np.array([[0.3, -1.2, 0.5], [2.0, 4.0, 1.0]])
        assert robot.world_to_map(robot.map_to_world(p)) == pytest.approx(p)
        c = np.array(ev["gt_object_center"])
        assert robot.evaluate_goal("kettle", c - [2.0, 2.0, 0.0])["object_point_error_m"] == 0.0
        far = robot.evaluate_goal("kettle", c - [2.0, 2.0, 0.0] + [0.0, 0.0, 3.0])["object_point_error_m"]
        assert far > 2.0
        assert robot.base_contacts() == {}  # standing in free space: nothing touched (evaluation)


def test_remote_robot_drives_and_reports_faults_in_the_caller(robot_cfg):
    """Through the process boundary: commands move the robot, odometry follows, and an injected
    drive fault surfaces as a HardwareFault in the robot software with the base stopped."""
    with open_robot("sim", robot_cfg, scene="kitchen", start=(2.0, 2.0, 0.0)) as robot:
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            robot.base.command(0.3, 0.0)
            time.sleep(0.05)
        robot.base.stop()
        time.sleep(0.3)
        odo = robot.base.odometry()
        x, y, _ = robot.true_pose()
        assert x - 2.0 == pytest.approx(odo.x, abs=0.03) and odo.x > 0.2
        robot.inject_fault("left_drive", "drive_fault")
        with pytest.raises(HardwareFault):
            for _ in range(40):
                robot.base.command(0.1, 0.0)
                time.sleep(0.05)
        assert robot.base.status().state is DriveState.FAULT
        with pytest.raises(KeyError, match="devices are"):
            robot.inject_fault("flux_capacitor", "drive_fault")
