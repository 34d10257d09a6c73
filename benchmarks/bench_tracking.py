"""Tracking speed and accuracy: the Tracker on 7-Scenes redkitchen (320x240, native / 2) and, if given,
on a simulator recording.

Reports tracking frames per second (Tracker.track only; image loading excluded), ATE (SE(3)-aligned)
and RPE of the tracking camera on all 400 frames, with the machine. A sim recording made by
``legs sim record ... --out REC`` is tracked from REC/bag with its wheel odometry and torso readings;
its true poses (REC/ground_truth, read only here, for evaluation) give the tracking camera's ATE.

Run as ``python benchmarks/bench_tracking.py [--sim REC]`` or
``pytest benchmarks/bench_tracking.py -m slow -s``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bag import PoseReading, TorsoReading, read_bag
from hardware.config import load_robot_config
from hardware.interfaces import Odometry, RigFrames
from mapping.datasets import SevenScenesSequence
from mapping.metrics import ate, rpe
from mapping.tracking import Tracker

SEVEN_SCENES = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "7scenes-redkitchen"
GROUND_TRUTH_TOPIC = "/ground_truth/{camera}/pose"  # the recorder's true T_world_cam of each camera


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, no GPU used"


def _summary(est: list[np.ndarray], ref: list[np.ndarray], tracker: Tracker, seconds: float) -> dict:
    err, _ = ate(np.array(est), np.array(ref))
    rpe_t, rpe_r = rpe(np.array(est), np.array(ref))
    s = tracker.stats
    return {
        "frames": len(est),
        "fps": len(est) / seconds,
        "ms_per_frame": 1000 * seconds / len(est),
        "ate_rmse_m": err.rmse,
        "ate_max_m": err.max,
        "rpe_rmse_m_per_frame": rpe_t.rmse,
        "rpe_rmse_deg_per_frame": rpe_r.rmse,
        "keyframes": s.keyframes,
        "keyframe_retries": s.keyframe_retries,
        "segments": s.segments,
        "lost": dict(s.lost),
        "rejected": dict(s.rejected),
    }


def seven_scenes(root: Path = SEVEN_SCENES, downscale: int = 2) -> dict:
    """Track every frame of the sequence at native / ``downscale``."""
    cfg = load_robot_config()
    cam = cfg.mapping.tracking_camera
    seq = SevenScenesSequence(root, downscale=downscale)
    frames = [seq.rig_frames(i, cam) for i in range(len(seq))]
    tracker = Tracker(cfg)
    est, ref, seconds = [], [], 0.0
    for rig, T_ref in frames:
        t0 = time.perf_counter()
        res = tracker.track(rig)
        seconds += time.perf_counter() - t0
        est.append(res.T_world_cam[cam])
        ref.append(T_ref)
    h, w = frames[0][0].frames[cam].depth.shape
    return {"data": f"7-Scenes redkitchen, {w}x{h}"} | _summary(est, ref, tracker, seconds)


def sim_recording(rec: Path) -> dict:
    """Track a ``legs sim record`` bag (with the robot.yaml it was recorded with); ATE of the tracking
    camera against its recorded true poses."""
    cfg = load_robot_config(rec / "robot.yaml")
    cam = cfg.mapping.tracking_camera
    topic = GROUND_TRUTH_TOPIC.format(camera=cam)
    truth: dict[float, np.ndarray] = {}
    for r in read_bag(rec / "ground_truth"):
        if isinstance(r, PoseReading) and r.topic == topic:
            truth[r.stamp] = r.T
    tracker = Tracker(cfg)
    est, ref, wheel, seconds, size = [], [], [], 0.0, None
    for r in read_bag(rec / "bag"):
        if isinstance(r, Odometry):
            tracker.add_odometry(r)
        elif isinstance(r, RigFrames):
            t0 = time.perf_counter()
            res = tracker.track(r)
            seconds += time.perf_counter() - t0
            if res is not None and r.stamp in truth:
                est.append(res.T_world_cam[cam])
                ref.append(truth[r.stamp])
                size = r.frames[cam].depth.shape
                T_odom_base = tracker.wheel_pose_at(r.stamp)
                if T_odom_base is not None:
                    wheel.append((T_odom_base @ cfg.T_base_cam(cam, r.torso_height), truth[r.stamp]))
        elif not isinstance(r, TorsoReading):
            raise TypeError(f"unexpected bag record {type(r).__name__}")
    if len(est) < 3:
        raise ValueError(f"{rec}: only {len(est)} tracked frames have a true pose on {topic}")
    wheel_ate, _ = ate(np.array([w for w, _ in wheel]), np.array([t for _, t in wheel]))
    return {
        "data": f"sim recording {rec}, {size[1]}x{size[0]}",
        "wheel_only_ate_rmse_m": wheel_ate.rmse,
        "wheel_only_frames": len(wheel),
    } | _summary(est, ref, tracker, seconds)


@pytest.mark.slow
def test_bench_tracking_7scenes():
    if not SEVEN_SCENES.is_dir():
        pytest.skip(f"{SEVEN_SCENES} is absent")
    result = seven_scenes()
    print(json.dumps({"machine": machine()} | result, indent=2))
    assert result["ate_rmse_m"] <= 0.04


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", type=Path, help="a `legs sim record` output folder to track as well")
    args = ap.parse_args()
    results = {"machine": machine(), "seven_scenes": seven_scenes()}
    if args.sim is not None:
        results["sim"] = sim_recording(args.sim)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
