"""Backend speed and accuracy: iSAM2 update time up to 1,000 keyframe poses, global BA time for 150
keyframes (synthetic landmarks; solved here and in the BA worker process, each with the longest stall
a 1 ms ticker thread beside it saw: what the drives' threads of a robot process would see), and the
tracking camera's ATE on 7-Scenes redkitchen (320x240, every second frame) for the tracker alone,
tracker + pose graph, and tracker + pose graph + global BA.

Run as ``python benchmarks/bench_backend.py`` or ``pytest benchmarks/bench_backend.py -m slow -s``;
``python benchmarks/bench_backend.py --recording REC`` (a ``legs sim record`` folder) measures the same
three ATEs on a simulated traversal against the simulator's truth (the figures of docs/mapping.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import threading
import time
from collections.abc import Callable
from pathlib import Path

import gtsam
import numpy as np
import pytest

from hardware.config import load_robot_config
from hardware.interfaces import Odometry, RigFrames
from mapping.backend import Backend, LoopClosureSettings, Observation, PoseGraph, bundle_adjust
from mapping.backend.bundle_adjustment import solve_in_worker
from mapping.datasets import SevenScenesSequence
from mapping.metrics import ate
from mapping.tracking import Tracker

SEVEN_SCENES = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "7scenes-redkitchen"


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, no GPU used"


def _planar(x: float, y: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:2, 3] = (x, y)
    return T


def _noisy_step(rng: np.random.Generator, step: np.ndarray) -> np.ndarray:
    xi = np.r_[rng.normal(0, 0.003, 3), rng.normal(0, 0.005, 3)]
    return step @ gtsam.Pose3.Expmap(xi).matrix()


def isam2_scaling(n: int = 1000, lap: int = 250, closure_every: int = 25, seed: int = 0) -> dict:
    """Keyframes on repeated laps of a 3 m circle with noisy VO factors; from the second lap on, every
    ``closure_every``-th keyframe closes a loop to its twin one lap back. Times every iSAM2 update."""
    rng = np.random.default_rng(seed)
    truth = [_planar(3 * np.sin(a), 3 * (1 - np.cos(a)), a) for a in 2 * np.pi * np.arange(n) / lap]
    g = PoseGraph()
    g.add_keyframe(0, truth[0])
    g.update()
    plain, closing = [], []
    for k in range(1, n):
        step = _noisy_step(rng, np.linalg.inv(truth[k - 1]) @ truth[k])
        g.add_keyframe(k, g.pose(k - 1) @ step)
        g.add_odometry(k - 1, k, step, "vo", 0.95)
        closes = k >= lap and k % closure_every == 0
        if closes:
            g.update()  # the gate compares the closure with an up-to-date estimate
            T = np.linalg.inv(truth[k - lap]) @ truth[k]
            closes = g.add_loop_closure(k - lap, k, T, np.eye(6) * 1e-4)
        dt = g.update(extra_iterations=2 if closes else 0)
        (closing if closes else plain).append((k, dt))
    last = [dt for k, dt in plain if k >= n - 100]
    last_closing = [dt for k, dt in closing if k >= n - 250]
    poses = g.poses()
    err, _ = ate(np.array([poses[k] for k in range(n)]), np.array(truth))
    return {
        "poses": n,
        "loop_closures_accepted": len(closing),
        "loop_closures_gated_out": g.rejected_loop_closures,
        "update_ms_median_last_100": 1e3 * float(np.median(last)),
        "update_ms_p95_last_100": 1e3 * float(np.percentile(last, 95)),
        "loop_closure_update_ms_median_last_lap": 1e3 * float(np.median(last_closing)),
        "ate_rmse_m": err.rmse,
    }


def longest_stall_s(fn: Callable[[], object]) -> tuple[object, float]:
    """(fn(), the longest gap (s) between the wake-ups of a thread sleeping 1 ms while fn ran)."""
    gaps, done = [0.0], threading.Event()

    def tick() -> None:
        last = time.perf_counter()
        while not done.is_set():
            time.sleep(0.001)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    t = threading.Thread(target=tick, daemon=True)
    t.start()
    try:
        out = fn()
    finally:
        done.set()
        t.join()
    return out, max(gaps)


def ba_150(n: int = 150, n_points: int = 3000, seed: int = 1, solver: Callable = bundle_adjust) -> dict:
    """Global BA over ``n`` keyframes driving a 3 m circle inside a 10 x 10 m room whose walls carry
    ``n_points`` landmarks; 0.5 px pixel noise, noisy VO factors, landmarks seeded 5 cm off; solved by
    ``solver`` (:func:`bundle_adjust` or :func:`solve_in_worker`)."""
    rng = np.random.default_rng(seed)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    T_base_cam[:3, 3] = (0.2, 0.0, 1.1)
    truth = [_planar(3 * np.sin(a), 3 * (1 - np.cos(a)), a) for a in 2 * np.pi * np.arange(n) / n]
    wall = rng.integers(0, 4, n_points)
    s = rng.uniform(-5, 5, n_points)
    pts = np.c_[
        np.where(wall < 2, np.where(wall == 0, -5.0, 5.0), s),
        np.where(wall < 2, s, np.where(wall == 2, -2.0, 8.0)),
        rng.uniform(0.1, 2.5, n_points),
    ]
    obs = []
    for k, T in enumerate(truth):
        T_cw = np.linalg.inv(T @ T_base_cam)
        p = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
        z = np.maximum(p[:, 2], 1e-9)
        uv = p[:, :2] / z[:, None] * 300.0 + [160, 120]
        seen = (p[:, 2] > 0.3) & (uv[:, 0] > 0) & (uv[:, 0] < 320) & (uv[:, 1] > 0) & (uv[:, 1] < 240)
        obs += [Observation(k, j, uv[j] + rng.normal(0, 0.5, 2)) for j in np.flatnonzero(seen)]
    g = PoseGraph()
    noisy = {0: truth[0]}
    g.add_keyframe(0, truth[0])
    for k in range(1, n):
        step = _noisy_step(rng, np.linalg.inv(truth[k - 1]) @ truth[k])
        noisy[k] = noisy[k - 1] @ step
        g.add_keyframe(k, noisy[k])
        g.add_odometry(k - 1, k, step, "vo", 0.95)
    g.update()
    seen_ids = {o.landmark for o in obs}
    landmarks = {j: pts[j] + rng.normal(0, 0.05, 3) for j in seen_ids}
    cams = {k: (K, T_base_cam) for k in range(n)}
    t0 = time.perf_counter()
    res, stall = longest_stall_s(lambda: solver(g.factor_graph(), g.poses(), cams, obs, landmarks))
    wall = time.perf_counter() - t0

    def pose_err(poses: dict[int, np.ndarray]) -> float:
        return float(np.mean([np.linalg.norm(poses[k][:3, 3] - truth[k][:3, 3]) for k in range(n)]))

    return {
        "keyframes": n,
        "landmarks": len(landmarks),
        "observations": res.n_observations,
        "ba_time_s": res.time_s,
        "wall_s": wall,
        "longest_thread_stall_ms": 1000 * stall,
        "lm_iterations": res.iterations,
        "reprojection_rmse_px": [res.rmse_before_px, res.rmse_after_px],
        "mean_position_error_m": [pose_err(noisy), pose_err(res.poses)],
    }


def seven_scenes(root: Path = SEVEN_SCENES, downscale: int = 2, ba_every: int = 8, loop_gap: int = 4) -> dict:
    """Tracking-camera ATE over the keyframes: tracker alone, backend without BA, backend with a global
    BA every ``ba_every`` keyframes (7-Scenes has 400 frames, fewer keyframes than robot.yaml's N), and
    loop closures ``loop_gap`` keyframes back (the sequence revisits places only briefly)."""
    cfg = load_robot_config()
    cam = cfg.mapping.tracking_camera
    seq = SevenScenesSequence(root, downscale=downscale)
    tracker = Tracker(cfg)
    kfs = []
    for i in range(0, len(seq), 2):
        rig, T_ref = seq.rig_frames(i, cam)
        res = tracker.track(rig)
        if res is not None and res.keyframe.is_keyframe:
            kfs.append((res, rig, T_ref))
    ref = np.array([T for _, _, T in kfs])
    out = {
        "data": f"7-Scenes redkitchen, every 2nd of {len(seq)} frames at / {downscale}, loop gap {loop_gap}",
        "keyframes": len(kfs),
        "ate_tracker_m": ate(np.array([r.T_world_cam[cam] for r, _, _ in kfs]), ref)[0].rmse,
    }
    for name, every in (("no_ba", 10**9), (f"ba_every_{ba_every}", ba_every)):
        be = Backend(
            cfg, ba_every_n_keyframes=every, loop_settings=LoopClosureSettings(min_keyframe_gap=loop_gap)
        )
        t0 = time.perf_counter()
        for res, rig, _ in kfs:
            be.add_keyframe(res, rig)
        seconds = time.perf_counter() - t0
        final = be.camera_poses()
        out[f"ate_backend_{name}_m"] = ate(np.array([final[k][cam] for k in range(len(kfs))]), ref)[0].rmse
        out[f"backend_{name}_ms_per_keyframe"] = 1e3 * seconds / len(kfs)
        out[f"loop_closures_{name}"] = len(be.loop_closures)
        if be.ba_results:
            out[f"{name}_ba_times_s"] = [round(r.time_s, 3) for r in be.ba_results]
            out[f"{name}_last_ba_rmse_px"] = [
                be.ba_results[-1].rmse_before_px,
                be.ba_results[-1].rmse_after_px,
            ]
    return out


def sim_recording(rec: Path) -> dict:
    """Tracking-camera ATE (and RPE) over the keyframes of a ``legs sim record`` folder against its
    ground truth: tracker alone, backend without BA, backend with robot.yaml's BA period plus the final
    BA of ``Mapper.finish``. The tracker runs once; both backends get the same keyframes."""
    from mapping.metrics import rpe
    from sim.eval_recon import recording_records
    from sim.frame_source import CaptureTruth

    cfg = load_robot_config(rec / "robot.yaml")
    cam = cfg.mapping.tracking_camera
    tracker, truth, kfs = Tracker(cfg), {}, []
    for r in recording_records(rec, cfg):
        if isinstance(r, CaptureTruth):
            truth[r.stamp] = r.T_world_cam[cam]
        elif isinstance(r, Odometry):
            tracker.add_odometry(r)
        elif isinstance(r, RigFrames):
            T_odom = tracker.wheel_pose_at(r.stamp)
            res = tracker.track(r)
            if res is not None and res.keyframe.is_keyframe:
                kfs.append((res, RigFrames(r.stamp, {cam: r.frames[cam]}, r.torso_height), T_odom))
    ref = np.array([truth[rig.stamp] for _, rig, _ in kfs])

    def errors(est: np.ndarray) -> dict:
        return {"ate_cm": 100 * ate(est, ref)[0].rmse, "rpe_cm": 100 * rpe(est, ref)[0].rmse}

    out = {
        "recording": str(rec),
        "keyframes": len(kfs),
        "tracker": errors(np.array([r.T_world_cam[cam] for r, _, _ in kfs])),
    }
    for name, ba in (("no_ba", False), ("ba", True)):
        be = Backend(cfg, bundle_adjustment=ba)
        t0 = time.perf_counter()
        for res, rig, T_odom in kfs:
            be.add_keyframe(res, rig, T_odom)
        if ba:
            be.run_bundle_adjustment()
        poses = be.camera_poses()
        out[name] = errors(np.array([poses[k][cam] for k in range(len(kfs))]))
        out[name] |= {"loop_closures": len(be.loop_closures), "seconds": time.perf_counter() - t0}
        if ba:
            out[name]["ba_rmse_px"] = [[r.rmse_before_px, r.rmse_after_px] for r in be.ba_results]
    return out


def run() -> dict:
    solve_in_worker(gtsam.NonlinearFactorGraph(), {}, {}, [], {})  # start the worker: not timed
    report = {
        "machine": machine(),
        "isam2": isam2_scaling(),
        "ba": ba_150(),
        "ba_in_worker": ba_150(solver=solve_in_worker),
    }
    if SEVEN_SCENES.is_dir():
        report["seven_scenes"] = seven_scenes()
    return report


@pytest.mark.slow
def test_bench_backend():
    print(json.dumps(run(), indent=2))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, help="a `legs sim record` folder: only its ATE figures")
    args = ap.parse_args()
    print(json.dumps(sim_recording(args.recording) if args.recording else run(), indent=2))
