"""Reconstruction evaluation: the live scene frame source, the PSNR-vs-time protocol, the frame
alignment used for novel views, and short end-to-end runs of ``legs eval recon`` on a scene and on
7-Scenes."""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import pytest
from test_tracking import planar, rig

from hardware.bag import TorsoReading
from hardware.interfaces import Odometry, RigFrames
from mapping.metrics import Alignment
from mapping.splat.trainer import Trainer, TrainerConfig
from sim import eval_cli
from sim.eval_recon import ReconSettings, eval_recon_7scenes, spread_ids, to_map_frame, train_until
from sim.frame_source import CaptureTruth, scene_frames

KEYS = {
    "psnr_train", "psnr_novel", "ate_cm", "rpe_cm", "n_keyframes", "n_gaussians", "time_to_psnr20_s",
    "offline_time_to_psnr20_s", "tracking_fps", "train_it_per_s",
}  # fmt: skip


def test_scene_frame_source_streams_robot_records_in_order_without_truth(robot_cfg):
    recs = list(scene_frames(robot_cfg, scene="kitchen", max_duration_s=2.0, downscale=4, capture_hz=3))
    assert {type(r) for r in recs} == {RigFrames, Odometry, TorsoReading}  # no CaptureTruth
    rigs = [r for r in recs if isinstance(r, RigFrames)]
    odo = [r.stamp for r in recs if isinstance(r, Odometry)]
    # An odometry reading every control tick (20 Hz), captures at 3 Hz on their own thread.
    assert len(rigs) >= 4 and len(odo) >= 2 * len(rigs)
    assert np.all(np.diff([r.stamp for r in rigs]) > 0) and np.all(np.diff(odo) > 0)
    assert set(rigs[0].frames) == set(robot_cfg.camera_names)
    front = rigs[0].frames["front"]
    assert front.rgb.shape == (120, 212, 3) and front.depth.dtype == np.float32


def test_scene_frame_source_gives_truth_on_request_and_stops_when_closed(robot_cfg):
    stream = scene_frames(robot_cfg, scene="kitchen", downscale=4, capture_hz=3, with_truth=True)
    rig_stamps = []
    for rec in stream:
        if isinstance(rec, RigFrames):
            rig_stamps.append(rec.stamp)
        if isinstance(rec, CaptureTruth):
            truth = rec
            break
    t0 = time.monotonic()
    stream.close()  # the whole traversal would take minutes; closing stops the robot now
    assert time.monotonic() - t0 < 10.0
    assert truth.stamp in rig_stamps
    assert set(truth.T_world_cam) == set(robot_cfg.camera_names)
    assert truth.T_world_cam["front"].shape == (4, 4) and len(truth.base_pose) == 3


def test_unknown_traversal_is_named_before_the_robot_starts(robot_cfg):
    with pytest.raises(KeyError, match="nope"):
        next(scene_frames(robot_cfg, scene="kitchen", traversal="nope"))


def test_spread_ids_and_map_frame_alignment():
    assert spread_ids([5, 1, 3], 10) == [1, 3, 5]
    assert spread_ids(list(range(100)), 3) == [0, 50, 99]
    # x_world = R x_map + t: a camera at the map origin is at t in the world.
    R = planar(0, 0, 0.7)[:3, :3]
    align = Alignment(R=R, t=np.array([1.0, 2.0, 0.0]), scale=1.0)
    T_world_cam = planar(1.0, 2.0, 0.7)
    np.testing.assert_allclose(to_map_frame(align, T_world_cam), np.eye(4), atol=1e-12)


@pytest.fixture()
def small_trainer(robot_cfg, tmp_path):
    trainer = Trainer(TrainerConfig(seeds_per_keyframe=300, max_gaussians=5000), tmp_path)
    for i in range(3):
        f = rig(robot_cfg, 0.1 * i, planar(0.05 * i)).frames["front"]
        T = planar(0.05 * i) @ robot_cfg.T_base_cam("front", 0.1)
        trainer.add_keyframe(f.rgb, f.depth, f.K, T)
    return trainer


def test_train_until_times_the_first_check_at_the_target(small_trainer):
    small_trainer.start()
    try:
        low = train_until(small_trainer, [0, 1], 5.0, 0.2, target=0.0, stop_at_target=True)
        assert low.time_to_target_s is not None and low.time_to_target_s < 1.0 and len(low.points) == 1
        high = train_until(small_trainer, [0, 1], 1.5, 0.5, target=99.0, stop_at_target=True)
    finally:
        small_trainer.stop()
    assert high.time_to_target_s is None
    assert high.points[-1][0] >= 1.5 and high.steps >= 1 and 1.5 <= high.train_s < 5.0
    assert all(b[0] > a[0] for a, b in zip(high.points, high.points[1:], strict=False))


def _legs_eval(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="legs")
    eval_cli.register(parser.add_subparsers(dest="group", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_eval_recon_on_a_short_scene_run(capsys):
    argv = ["eval", "recon", "--scene", "kitchen", "--max-duration", "4", "--downscale", "4"]
    argv += ["--capture-hz", "3", "--cameras", "front", "--max-train-s", "2", "--eval-every-s", "1"]
    argv += ["--eval-views", "2", "--novel-views", "2", "--json"]
    assert _legs_eval(argv) == 0
    r = json.loads(capsys.readouterr().out)
    assert KEYS <= set(r) and r["cameras"] == ["front"]
    assert r["n_keyframes"] >= 3 and r["n_gaussians"] > 0
    assert math.isfinite(r["ate_cm"]) and math.isfinite(r["psnr_novel"]) and r["tracking_fps"] > 0
    assert r["psnr_curve"][-1][0] >= 2.0 and r["offline_psnr_curve"] is not None
    assert r["n_objects"] == len(r["objects"]) and 0 <= r["objects_seen_well"] <= r["objects_seen"]


def test_eval_recon_bad_arguments_are_named(tmp_path):
    with pytest.raises(eval_cli.UsageError, match="--format"):
        _legs_eval(["eval", "recon", "--dataset", str(tmp_path)])
    with pytest.raises(KeyError, match="nope"):
        _legs_eval(["eval", "recon", "--scene", "kitchen", "--cameras", "front,nope"])


def test_eval_recon_on_7scenes_frames(shared_data, robot_cfg):
    s = ReconSettings(max_train_s=2.0, offline_max_train_s=0.0, eval_every_s=1.0, eval_views=2, novel_views=2)
    r = eval_recon_7scenes(robot_cfg, shared_data / "7scenes-redkitchen", s, frames=100)
    assert KEYS <= set(r) and r["held_out"] == 10
    assert r["n_keyframes"] >= 3 and r["ate_cm"] <= 4.0
    assert math.isfinite(r["psnr_novel"]) and r["offline_time_to_psnr20_s"] is None


def test_eval_recon_on_a_recording(tmp_path, capsys):
    """The same protocol on a `legs sim record` folder: truth comes from its ground-truth bag."""
    import subprocess
    import sys

    from conftest import REPO

    rec = tmp_path / "rec"
    cmd = [sys.executable, "-m", "skills", "sim", "record", "--scene", "kitchen", "--out", str(rec)]
    cmd += ["--max-duration", "4", "--downscale", "4", "--capture-hz", "3"]
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, timeout=180)
    argv = ["eval", "recon", "--recording", str(rec), "--cameras", "front", "--max-train-s", "1"]
    argv += ["--offline-max-train-s", "0", "--eval-views", "2", "--novel-views", "1", "--json"]
    assert _legs_eval(argv) == 0
    r = json.loads(capsys.readouterr().out)
    assert KEYS <= set(r) and r["recording"] == str(rec) and r["offline_time_to_psnr20_s"] is None
    assert r["n_keyframes"] >= 3 and math.isfinite(r["ate_cm"]) and r["ate_cm"] < 5.0
    assert r["n_objects"] == len(r["objects"])
