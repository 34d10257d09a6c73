"""The online mapper on a short recorded sim bag: keyframes reach the trainer with the tracker's camera
poses, backend pose updates move the training views, background training runs, saved maps load."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bag import read_bag
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping import cli as map_cli
from mapping.map_io import load_map
from mapping.mapper import Mapper

REPO = Path(__file__).resolve().parent.parent
CAMERAS = ["front", "left"]


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "kitchen"
    cmd = [sys.executable, "-m", "skills", "sim", "record", "--scene", "kitchen", "--out", str(out)]
    cmd += ["--max-duration", "8", "--downscale", "4", "--capture-hz", "2"]
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, timeout=120)
    return out / "bag"


@pytest.fixture(scope="module")
def mapped(bag, robot_cfg, tmp_path_factory):
    """(mapper, events, rig captures) after replaying the bag."""
    mapper = Mapper(robot_cfg, tmp_path_factory.mktemp("work"), cameras=CAMERAS)
    events, rigs = [], []
    for rec in read_bag(bag):
        if isinstance(rec, Odometry):
            assert mapper.add_odometry(rec)
        elif isinstance(rec, RigFrames):
            rigs.append(rec)
            events.append(mapper.add_frames(rec))
    return mapper, events, rigs


def test_keyframes_reach_trainer_with_tracker_poses(mapped):
    mapper, events, rigs = mapped
    assert len(rigs) >= 10 and all(e is not None for e in events)
    kf_events = [e for e in events if e.backend_keyframe is not None]
    s = mapper.stats()
    assert s.frames == s.tracked == len(rigs)
    assert s.keyframes == len(kf_events) >= 3
    assert s.trainer_keyframes == len(CAMERAS) * s.keyframes
    assert s.gaussians > 0
    seen: set[int] = set()
    for e, rig in zip(events, rigs, strict=True):
        if e.backend_keyframe is None:
            assert e.trainer_keyframes == {}
            continue
        assert set(e.trainer_keyframes) == set(CAMERAS)
        for cam, tid in e.trainer_keyframes.items():
            kf = mapper.trainer.store.keyframes[tid]
            np.testing.assert_allclose(kf.T_world_cam, e.track.T_world_cam[cam], atol=1e-6)
            # Bag frames are native / 4 = robot.yaml image_downscale, so they train as given.
            h, w = rig.frames[cam].rgb.shape[:2]
            assert (kf.width, kf.height) == (w, h)
            np.testing.assert_allclose(kf.K, rig.frames[cam].K)
            seen.add(tid)
    assert len(seen) == s.trainer_keyframes
    assert mapper.trainer_keyframe_ids() == {e.backend_keyframe: e.trainer_keyframes for e in kf_events}


def test_backend_pose_update_moves_trainer_keyframes(mapped):
    mapper, _, _ = mapped
    original = mapper.backend.poses()
    shift = np.eye(4)
    shift[:3, 3] = (0.3, -0.2, 0.0)
    moved = {k: (shift @ T if k == 1 else T) for k, T in original.items()}
    before = {tid: kf.T_world_cam.copy() for tid, kf in mapper.trainer.store.keyframes.items()}
    mapper.backend._notify_cameras(moved)  # what the pose graph does after an update or BA
    try:
        ids = mapper.trainer_keyframe_ids()
        for kf, cams in ids.items():
            for tid in cams.values():
                after = mapper.trainer.store.keyframes[tid].T_world_cam
                expected = shift @ before[tid] if kf == 1 else before[tid]
                np.testing.assert_allclose(after, expected, atol=1e-6)
    finally:
        mapper.backend._notify_cameras(original)
    for tid, kf in mapper.trainer.store.keyframes.items():
        np.testing.assert_allclose(kf.T_world_cam, before[tid], atol=1e-6)


def test_background_training_and_saved_map_loads(mapped, tmp_path):
    mapper, _, _ = mapped
    steps0 = mapper.stats().training_steps
    mapper.start_training()
    try:
        deadline = time.monotonic() + 30.0
        while mapper.trainer.step_count < steps0 + 3 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        mapper.stop_training()
    s = mapper.stats()
    assert s.training_steps >= steps0 + 3
    path = mapper.save(tmp_path / "map")
    loaded = load_map(path, tmp_path / "loaded")
    assert len(loaded.model) == s.gaussians
    assert loaded.step_count == s.training_steps
    assert sorted(loaded.store.keyframes) == sorted(mapper.trainer.store.keyframes)
    for tid, kf in mapper.trainer.store.keyframes.items():
        np.testing.assert_allclose(loaded.store.keyframes[tid].T_world_cam, kf.T_world_cam)
    assert np.isfinite(loaded.evaluate_psnr([0]))


def _native_rig(robot_cfg, stamp: float) -> RigFrames:
    """A front-camera capture at robot.yaml's native resolution: textured wall 2 m ahead."""
    cam = robot_cfg.camera("front")
    w, h = cam.width, cam.height
    rgb = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    i = cam.intrinsics
    K = np.array([[i.fx, 0, i.cx], [0, i.fy, i.cy], [0, 0, 1.0]])
    frame = CameraFrame("front", stamp, rgb, np.full((h, w), 2.0, np.float32), K)
    return RigFrames(stamp, {"front": frame}, 0.0)


@pytest.mark.parametrize(("downscale", "width"), [(None, 848 // 4), (2, 848 // 2)])
def test_training_size_follows_image_downscale(robot_cfg, tmp_path, downscale, width):
    assert robot_cfg.camera("front").width == 848 and robot_cfg.mapping.image_downscale == 4
    mapper = Mapper(robot_cfg, tmp_path, cameras=["front"], downscale=downscale)
    event = mapper.add_frames(_native_rig(robot_cfg, 1.0))
    kf = mapper.trainer.store.keyframes[event.trainer_keyframes["front"]]
    assert kf.width == width
    assert kf.K[0, 0] == pytest.approx(446.9 * width / 848)


def test_bad_arguments_are_named(robot_cfg, tmp_path):
    with pytest.raises(KeyError, match="nope"):
        Mapper(robot_cfg, tmp_path, cameras=["front", "nope"])
    with pytest.raises(ValueError, match="downscale"):
        Mapper(robot_cfg, tmp_path, downscale=0)
    mapper = Mapper(robot_cfg, tmp_path)
    rig = _native_rig(robot_cfg, 1.0)
    assert mapper.add_frames(rig) is not None
    assert mapper.add_frames(rig) is None  # same stamp again: the tracker rejects it
    assert mapper.stats().rejected == {"stamp_not_increasing": 1}


def _legs_map(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="legs")
    map_cli.register(parser.add_subparsers(dest="group", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_map_build_cli_writes_a_loadable_map(bag, tmp_path, capsys):
    out = tmp_path / "map"
    argv = ["map", "build", "--bag", str(bag), "--out", str(out), "--train-seconds", "1"]
    assert _legs_map([*argv, "--camera", "front", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_keyframes"] >= 3 and summary["n_trainer_keyframes"] == summary["n_keyframes"]
    assert summary["training_steps"] >= 1 and np.isfinite(summary["psnr_train"])
    assert summary["elapsed_s"] >= summary["replay_s"] + 1.0
    loaded = load_map(out, tmp_path / "loaded")
    assert len(loaded.model) == summary["n_gaussians"]
    assert len(loaded.store) == summary["n_trainer_keyframes"]


def test_map_build_cli_rejects_bad_input(tmp_path):
    with pytest.raises(map_cli.UsageError, match="metadata.yaml"):
        _legs_map(["map", "build", "--bag", str(tmp_path), "--out", str(tmp_path / "m")])
