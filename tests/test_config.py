"""robot.yaml: loads, derives extrinsics correctly, and rejects bad input naming file and key."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hardware.config import ConfigError, load_robot_config

REPO = Path(__file__).resolve().parent.parent


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load((REPO / "robot.yaml").read_text())
    mutate(data)
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_repository_robot_yaml_matches_the_fetch(robot_cfg):
    b, t = robot_cfg.base, robot_cfg.torso
    assert (b.wheel_radius_m, b.track_width_m, b.footprint_radius_m) == (0.0605, 0.37476, 0.30)
    assert (b.max_linear_velocity, b.max_angular_velocity) == (1.0, 4.5)
    assert (b.max_linear_acceleration, b.max_angular_acceleration, b.command_timeout_s) == (0.75, 3.0, 0.25)
    assert (t.min_height_m, t.max_height_m, t.max_velocity, t.max_acceleration) == (0.0, 0.386, 0.1, 0.5)
    assert robot_cfg.camera_names == ["front", "left", "right"]
    assert robot_cfg.camera("front").resolution == (848, 480)
    assert robot_cfg.camera("front").hfov_deg() == pytest.approx(87.0, abs=1.0)
    assert robot_cfg.camera("left").hfov_deg() == pytest.approx(110.0, abs=1.0)
    assert robot_cfg.mapping.ba_every_n_keyframes == 150


def test_optical_frames_point_where_the_cameras_look(robot_cfg):
    for name, direction in (("front", [1, 0]), ("left", [0, 1]), ("right", [0, -1])):
        T = robot_cfg.T_base_cam(name, 0.0)
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        z = R[:, 2]  # optical axis in base_link
        assert np.dot(z[:2], direction) > 0.9, name
        assert z[2] < 0, f"{name} should look slightly down"
        assert R[:, 1][2] < 0, f"{name}: image y must point down"


def test_torso_height_lifts_torso_cameras_and_is_clamped(robot_cfg):
    z0 = robot_cfg.T_base_cam("front", 0.0)[2, 3]
    assert robot_cfg.T_base_cam("front", 0.3)[2, 3] - z0 == pytest.approx(0.3)
    assert robot_cfg.T_base_cam("front", 5.0)[2, 3] - z0 == pytest.approx(0.386)


def test_intrinsics_scale_with_the_pixel_centre_convention(robot_cfg):
    K = robot_cfg.camera("front").intrinsics.matrix(0.25)
    assert K[0, 0] == pytest.approx(446.9 / 4)
    assert K[0, 2] == pytest.approx((424.0 + 0.5) / 4 - 0.5)


def test_unknown_camera_lists_valid_ones(robot_cfg):
    with pytest.raises(KeyError, match=r"front.*left.*right"):
        robot_cfg.camera("rear")


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (
            lambda d: d["cameras"][1]["intrinsics"].update(fx=-3),
            r"cameras\[1\]\.intrinsics\.fx: .*greater than 0",
        ),
        (lambda d: d["base"].pop("wheel_radius_m"), r"base\.wheel_radius_m: Field required"),
        (lambda d: d["base"].update(max_linear_velocty=2.0), r"base\.max_linear_velocty: Extra inputs"),
        (lambda d: d["torso"].update(min_height_m=0.5), r"torso: min_height_m .* must be below"),
        (lambda d: d["mapping"].update(tracking_camera="rear"), r"mapping.tracking_camera: unknown camera"),
        (lambda d: d["cameras"][0].update(role="sideways"), r"cameras\[0\]\.role: Input should be"),
        (lambda d: d["cameras"][2].update(name="left"), r"duplicate camera names \['left'\]"),
        (lambda d: d["hardware"]["base"].update(right_node_id=1), r"hardware\.base: .*both 1"),
        (lambda d: d["cameras"][0]["intrinsics"].update(cx=900.0), r"cameras\[0\]: intrinsics: principal"),
    ],
)
def test_invalid_config_names_file_and_key(tmp_path, mutate, expected):
    p = _write(tmp_path, mutate)
    with pytest.raises(ConfigError, match=expected) as e:
        load_robot_config(p)
    assert str(p) in str(e.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_robot_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("cameras: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_robot_config(bad)
    bad.write_text("- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_robot_config(bad)


def _legs(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "skills", *args], cwd=REPO, capture_output=True, text=True, timeout=120
    )


def test_cli_config_check_prints_extrinsics():
    r = _legs("config", "check", "--json", "--torso", "0.2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["valid"] and [c["name"] for c in out["cameras"]] == ["front", "left", "right"]
    T = np.array(out["cameras"][0]["T_base_cam"])
    assert T.shape == (4, 4) and T[2, 3] == pytest.approx(1.297, abs=1e-3)


def test_cli_config_check_bad_file_exits_2_naming_the_key(tmp_path):
    p = _write(tmp_path, lambda d: d["torso"].update(max_velocity="fast"))
    r = _legs("config", "check", str(p))
    assert r.returncode == 2
    assert f"{p}: torso.max_velocity:" in r.stderr and "Traceback" not in r.stderr
