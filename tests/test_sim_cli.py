"""``legs sim scenes`` and ``legs sim render``: outputs and error paths."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from sim.scene import REQUIRED_OBJECTS, SCENES_DIR, load_scene, scene_names
from skills.cli import EXIT_BAD_INPUT, main


def test_scenes_json(capsys):
    assert main(["sim", "scenes", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [s["name"] for s in out] == scene_names()
    kitchen = next(s for s in out if s["name"] == "kitchen")
    assert kitchen["area_m2"] == pytest.approx(77.0)
    names = [o["name"] for o in kitchen["objects"]]
    assert set(REQUIRED_OBJECTS["kitchen"]) <= set(names)
    ext = next(o for o in kitchen["objects"] if o["name"] == "fire extinguisher")
    assert ext["bbox_min"][2] == pytest.approx(0.0) and 0.3 < ext["bbox_max"][2] <= 0.6
    for o in kitchen["objects"]:
        assert all(lo < hi for lo, hi in zip(o["bbox_min"], o["bbox_max"], strict=True)), o["name"]


def test_scenes_text(capsys):
    assert main(["sim", "scenes"]) == 0
    assert "kitchen: 77.0 m^2" in capsys.readouterr().out


def test_render_writes_images_poses_and_intrinsics(tmp_path, capsys, robot_cfg):
    out = tmp_path / "render"
    argv = ["sim", "render", "--scene", "kitchen", "--out", str(out), "--pose", "6.5", "3.6", "180"]
    assert main([*argv, "--torso", "0.2", "--downscale", "4"]) == 0
    assert "rendered front, left, right" in capsys.readouterr().out
    intr = json.loads((out / "intrinsics.json").read_text())
    kitchen = load_scene("kitchen")
    for cam in robot_cfg.cameras:
        n = cam.name
        K = cam.intrinsics.matrix(0.25)
        assert intr[n]["width"] == cam.width // 4 and intr[n]["height"] == cam.height // 4
        assert [intr[n][k] for k in ("fx", "fy", "cx", "cy")] == pytest.approx(
            [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
        )
        assert intr[n]["distortion"] == list(cam.distortion)
        rgb = cv2.imread(str(out / f"{n}_rgb.png"))
        depth = cv2.imread(str(out / f"{n}_depth.png"), cv2.IMREAD_UNCHANGED)
        seg = cv2.imread(str(out / f"{n}_seg.png"), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (cam.height // 4, cam.width // 4, 3)
        assert (
            depth.dtype == np.uint16 and seg.dtype == np.uint16 and depth.shape == seg.shape == rgb.shape[:2]
        )
        valid = depth[depth > 0]
        assert valid.min() >= cam.depth.min_m * 1000 - 1 and valid.max() <= cam.depth.max_m * 1000 + 1
        assert seg.max() <= len(kitchen.objects)
        T = np.loadtxt(out / f"{n}_pose.txt")
        yaw = math.pi
        T_wb = np.eye(4)
        T_wb[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
        T_wb[:3, 3] = [6.5, 3.6, 0.0]
        np.testing.assert_allclose(T, T_wb @ robot_cfg.T_base_cam(n, 0.2), atol=1e-6)
    front_seg = cv2.imread(str(out / "front_seg.png"), cv2.IMREAD_UNCHANGED)
    assert kitchen.objects.index(kitchen.object("water bottle")) + 1 in np.unique(front_seg)


def test_render_one_camera(tmp_path):
    assert (
        main(
            [
                "sim",
                "render",
                "--scene",
                "kitchen",
                "--out",
                str(tmp_path),
                "--camera",
                "left",
                "--downscale",
                "8",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "intrinsics.json",
        "left_depth.png",
        "left_pose.txt",
        "left_rgb.png",
        "left_seg.png",
    ]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scene", "attic"], "unknown scene 'attic'; scenes are"),
        (
            ["--scene", "kitchen", "--camera", "rear"],
            "unknown camera 'rear'; cameras are ['front', 'left', 'right']",
        ),
        (
            ["--scene", "kitchen", "--pose", "4.0", "3.6", "0"],
            "not in free space: the base (radius 0.3 m) overlaps furniture 'island'",
        ),
        (["--scene", "kitchen", "--pose", "20", "3", "0"], "room boundary"),
        (["--scene", "kitchen", "--downscale", "3"], "--downscale: downscale 3 does not divide"),
        (["--scene", "kitchen", "--torso", "0.5"], "--torso 0.5: must be within [0.0, 0.386] m"),
    ],
)
def test_render_bad_input_exits_2(tmp_path, capsys, args, message):
    assert main(["sim", "render", "--out", str(tmp_path / "o"), *args]) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_render_invalid_scene_file_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "broken.yaml"
    text = (SCENES_DIR / "kitchen.yaml").read_text().replace("wall_height_m: 2.7", "wall_height_m: -1")
    bad.write_text(text)
    assert main(["sim", "render", "--scene", str(bad), "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{bad}: room.wall_height_m" in err


def test_render_works_without_gl_environment(tmp_path):
    """The installed command picks headless EGL itself (no MUJOCO_GL / PYOPENGL_PLATFORM needed)."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    cmd = [sys.executable, "-m", "skills", "sim", "render", "--scene", "kitchen", "--out", str(tmp_path)]
    r = subprocess.run(
        [*cmd, "--camera", "front", "--downscale", "8"], env=env, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "front_rgb.png").exists()
