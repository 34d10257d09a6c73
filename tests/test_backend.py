"""Backend: pose graph (iSAM2) drift and loop closure, robust rejection of wrong closures, geometric
verification, bundle adjustment, listeners, and the tracker + backend on 7-Scenes frames."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from synthetic_room import ray_cast_room

from hardware.interfaces import Odometry
from mapping.backend import (
    Backend,
    BundleAdjustmentSettings,
    LoopClosureDetector,
    LoopClosureSettings,
    Observation,
    PoseGraph,
    bundle_adjust,
    extract_features,
    reprojection_rmse,
    verify,
)
from mapping.backend.bundle_adjustment import solve_in_worker
from mapping.datasets import SevenScenesSequence
from mapping.metrics import ate
from mapping.tracking import Tracker
from mapping.tracking.keyframes import rotation_deg


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Pose3 exponential of (rx, ry, rz, tx, ty, tz)."""
    return gtsam.Pose3.Expmap(np.asarray(xi, float)).matrix()


def planar(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:3, 3] = (x, y, z)
    return T


def circle(n: int, radius: float = 3.0) -> list[np.ndarray]:
    """n base poses on a circle, driving forward (x) and turning left; the last is one step short."""
    return [
        planar(radius * np.sin(a), radius * (1 - np.cos(a)), a) for a in np.linspace(0, 2 * np.pi, n + 1)[:-1]
    ]


def noisy_chain(truth: list[np.ndarray], seed: int = 0, **kw) -> tuple[PoseGraph, list[np.ndarray]]:
    """A pose graph with VO between-factors of ``truth`` corrupted by noise and a yaw bias (drift)."""
    rng = np.random.default_rng(seed)
    g = PoseGraph(**kw)
    g.add_keyframe(0, truth[0])
    dead = [truth[0]]
    for k in range(1, len(truth)):
        noise = np.r_[rng.normal(0, 0.003, 3), rng.normal(0, 0.005, 3)] + [0, 0, 0.006, 0, 0, 0]
        step = np.linalg.inv(truth[k - 1]) @ truth[k] @ se3_exp(noise)
        dead.append(dead[-1] @ step)
        g.add_keyframe(k, dead[-1])
        g.add_odometry(k - 1, k, step, "vo", inlier_ratio=0.95)
        g.update()
    return g, dead


def ate_of(poses: dict[int, np.ndarray], truth: list[np.ndarray]) -> float:
    return ate(np.array([poses[k] for k in range(len(truth))]), np.array(truth))[0].rmse


def test_odometry_drifts_and_true_loop_closure_removes_it():
    truth = circle(60)
    g, dead = noisy_chain(truth)
    drift = ate_of(g.poses(), truth)
    assert np.allclose(g.pose(59), dead[-1], atol=1e-6)  # a chain alone reproduces dead reckoning
    assert drift > 0.2
    print(f"\niSAM2 update per keyframe (60 poses): {1e3 * np.median(g.update_times_s):.2f} ms median")
    true_closure = np.linalg.inv(truth[59]) @ truth[0]
    d2 = g.closure_mahalanobis_sq(59, 0, true_closure, np.eye(6) * 1e-4)
    print(f"true closure: squared Mahalanobis distance {d2:.1f}")
    assert g.add_loop_closure(59, 0, true_closure, np.eye(6) * 1e-4)
    t = g.update(extra_iterations=2)
    closed = ate_of(g.poses(), truth)
    print(f"ATE drift {drift:.3f} m -> {closed:.3f} m with the loop closure ({1e3 * t:.1f} ms)")
    assert closed < drift / 5


def test_wrong_loop_closure_is_gated_out_or_down_weighted():
    truth = circle(60)
    wrong = planar(1.5, 0.5, 0.8)  # keyframe 30 is really ~6 m from keyframe 0
    cov = np.diag([1e-3] * 3 + [4e-4] * 3)
    g, _ = noisy_chain(truth)
    drift = ate_of(g.poses(), truth)
    assert not g.add_loop_closure(30, 0, wrong, cov) and g.rejected_loop_closures == 1
    # Without the gate the Huber kernel still limits the damage a plain Gaussian factor does.
    g1, _ = noisy_chain(truth, loop_gate_chi2=np.inf)
    assert g1.add_loop_closure(30, 0, wrong, cov)
    g1.update(extra_iterations=5)
    robust = ate_of(g1.poses(), truth)
    g2, _ = noisy_chain(truth)
    g2.add_between(30, 0, wrong, np.sqrt(np.diag(cov)))
    g2.update(extra_iterations=5)
    plain = ate_of(g2.poses(), truth)
    print(f"\nATE drift {drift:.3f} m, ungated wrong closure: Huber {robust:.3f} m, Gaussian {plain:.3f} m")
    assert plain > 4 * drift
    assert robust < 0.5 * plain


# --- geometric verification on rendered images -------------------------------------------------
H, W = 240, 320
K_SYN = np.array([[240.0, 0.0, 159.5], [0.0, 240.0, 119.5], [0.0, 0.0, 1.0]])


def render_room(T_world_cam: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast a box room whose walls carry random 8 cm blocks: rgb (H, W, 3) uint8, depth (H, W)."""
    p, depth = ray_cast_room(T_world_cam, K_SYN, W, H)
    cells = np.floor(p / 0.08).astype(np.int64)
    h = (cells[..., 0] * 73856093) ^ (cells[..., 1] * 19349663) ^ (cells[..., 2] * 83492791) ^ seed
    gray = (np.random.default_rng(seed).integers(0, 255, 4096)[h % 4096]).astype(np.uint8)
    return np.repeat(gray[..., None], 3, axis=2), depth


def cam_pose(xyz, yaw: float) -> np.ndarray:
    """Optical frame looking along world +x rotated by yaw about z (x right, y down, z forward)."""
    R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T = np.eye(4)
    T[:3, :3] = planar(0, 0, yaw)[:3, :3] @ R0
    T[:3, 3] = xyz
    return T


def test_geometric_verification_accepts_a_revisit_and_rejects_another_place():
    s = LoopClosureSettings()
    det = LoopClosureDetector(s)
    Ta, Tb = cam_pose((0.0, 0.0, 1.2), 0.0), cam_pose((0.3, 0.2, 1.2), 0.15)
    fa = extract_features(det.orb, *render_room(Ta, 1), K_SYN, s)
    fb = extract_features(det.orb, *render_room(Tb, 1), K_SYN, s)
    v = verify(fa, fb, s)
    assert v is not None
    truth = np.linalg.inv(Ta) @ Tb
    t_err = v.T_a_b[:3, 3] - truth[:3, 3]
    assert np.linalg.norm(t_err) < 0.08 and rotation_deg(v.T_a_b[:3, :3] @ truth[:3, :3].T) < 1.5
    assert np.all(np.abs(t_err) < 3 * np.sqrt(np.diag(v.covariance)[3:]))  # the covariance is honest
    # A different room (other wall pattern) seen from the same pose: no consistent geometry.
    fc = extract_features(det.orb, *render_room(Ta, 2), K_SYN, s)
    assert verify(fa, fc, s) is None
    # The right pixels, but depth that is not the surface a saw (40% too far): ICP rejects it.
    rgb_b, depth_b = render_room(Tb, 1)
    assert verify(fa, extract_features(det.orb, rgb_b, 1.4 * depth_b, K_SYN, s), s) is None
    assert verify(fa, extract_features(det.orb, rgb_b, 1.4 * depth_b, K_SYN, s), s, refine=False) is not None


def test_detector_finds_only_keyframes_far_enough_back():
    s = LoopClosureSettings(min_keyframe_gap=3)
    det = LoopClosureDetector(s)
    poses = [cam_pose((0.1 * i, 0.0, 1.2), 0.05 * i) for i in range(4)] + [cam_pose((0.05, 0.02, 1.2), 0.02)]
    found = [det.add_keyframe(k, *render_room(T, 1), K_SYN) for k, T in enumerate(poses)]
    assert all(not f for f in found[:3])  # nothing is 3 keyframes back yet
    assert {lc.match for lc in found[4]} <= {0, 1} and found[4]
    lc = found[4][0]
    truth = np.linalg.inv(poses[lc.match]) @ poses[4]
    assert np.linalg.norm(lc.T_match_query[:3, 3] - truth[:3, 3]) < 0.08


# --- bundle adjustment -------------------------------------------------------------------------
def small_ba_problem():
    """(pose graph, cameras, observations, landmarks, true poses, noisy poses): 12 keyframes, 300 points."""
    rng = np.random.default_rng(3)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = cam_pose((0, 0, 0), 0.0)[:3, :3]
    T_base_cam[:3, 3] = (0.2, 0.0, 1.1)
    truth = [planar(0.15 * k, 0.02 * k**1.5, 0.03 * k) for k in range(12)]
    pts = np.c_[rng.uniform(4, 7, 300), rng.uniform(-3, 3, 300), rng.uniform(0.2, 2.5, 300)]
    obs, cams = [], {k: (K, T_base_cam) for k in range(len(truth))}
    for k, T in enumerate(truth):
        T_cw = np.linalg.inv(T @ T_base_cam)
        p = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
        uv = p[:, :2] / p[:, 2:] * 300.0 + [160, 120]
        seen = (uv[:, 0] > 0) & (uv[:, 0] < 320) & (uv[:, 1] > 0) & (uv[:, 1] < 240)
        obs += [Observation(k, j, uv[j] + rng.normal(0, 0.5, 2)) for j in np.flatnonzero(seen)]
    g = PoseGraph()
    noisy = {}
    for k, T in enumerate(truth):
        noisy[k] = (
            T
            if k == 0
            else noisy[k - 1]
            @ np.linalg.inv(truth[k - 1])
            @ T
            @ se3_exp(np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.02, 3)])
        )
        g.add_keyframe(k, noisy[k])
        if k:
            g.add_odometry(k - 1, k, np.linalg.inv(noisy[k - 1]) @ noisy[k], "vo")
    g.update()
    landmarks = {j: pts[j] + rng.normal(0, 0.05, 3) for j in {o.landmark for o in obs}}
    return g, cams, obs, landmarks, truth, noisy


def test_bundle_adjustment_reduces_pose_error_and_reprojection_rmse():
    g, cams, obs, landmarks, truth, noisy = small_ba_problem()
    res = bundle_adjust(g.factor_graph(), g.poses(), cams, obs, landmarks)

    def pose_err(poses):
        return np.mean([np.linalg.norm(poses[k][:3, 3] - truth[k][:3, 3]) for k in poses])

    print(
        f"\nBA {len(truth)} poses, {len(landmarks)} landmarks, {res.n_observations} obs: pose error "
        f"{pose_err(noisy):.4f} -> {pose_err(res.poses):.4f} m, RMSE {res.rmse_before_px:.2f} -> "
        f"{res.rmse_after_px:.2f} px in {res.time_s:.2f} s"
    )
    assert pose_err(res.poses) < 0.5 * pose_err(noisy)  # scale comes only from the odometry factors
    assert res.rmse_after_px < 1.0 < res.rmse_before_px
    assert reprojection_rmse(res.poses, res.landmarks, cams, obs) == pytest.approx(res.rmse_after_px)


def test_bundle_adjustment_in_the_worker_process_matches_in_process():
    """The worker gets the same problem (observations as arrays, octaves included) and the same answer."""
    g, cams, obs, landmarks, _, _ = small_ba_problem()
    obs = [dataclasses.replace(o, octave=o.landmark % 3) for o in obs]
    here = bundle_adjust(g.factor_graph(), g.poses(), cams, obs, landmarks)
    there = solve_in_worker(g.factor_graph(), g.poses(), cams, obs, landmarks)
    assert there.iterations == here.iterations and there.n_observations == here.n_observations
    for k, T in here.poses.items():
        np.testing.assert_allclose(there.poses[k], T, atol=1e-9)
    assert there.rmse_after_px == pytest.approx(here.rmse_after_px)


def test_a_dead_bundle_adjustment_worker_raises_and_the_next_solve_starts_another():
    import mapping.backend.bundle_adjustment as ba

    g, cams, obs, landmarks, _, _ = small_ba_problem()
    solve_in_worker(g.factor_graph(), g.poses(), cams, obs, landmarks)  # the worker is up
    for proc in list(ba._worker._processes.values()):
        proc.kill()
        proc.join()
    with pytest.raises(RuntimeError, match="worker process died; the pose graph is unchanged"):
        solve_in_worker(g.factor_graph(), g.poses(), cams, obs, landmarks)
    res = solve_in_worker(g.factor_graph(), g.poses(), cams, obs, landmarks)
    assert res.rmse_after_px < 1.0


def test_bundle_adjustment_trusts_coarse_pyramid_features_less():
    """Half the features come from ORB pyramid level 6 (about 3x the pixel noise of level 0): weighting
    them by their level gives better poses than treating every feature alike."""
    rng = np.random.default_rng(5)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = cam_pose((0, 0, 0), 0.0)[:3, :3]
    T_base_cam[:3, 3] = (0.2, 0.0, 1.1)
    truth = [planar(0.15 * k, 0.0, 0.03 * k) for k in range(10)]
    pts = np.c_[rng.uniform(4, 7, 200), rng.uniform(-3, 3, 200), rng.uniform(0.2, 2.5, 200)]
    coarse = rng.random(len(pts)) < 0.5
    obs, cams = [], {k: (K, T_base_cam) for k in range(len(truth))}
    for k, T in enumerate(truth):
        T_cw = np.linalg.inv(T @ T_base_cam)
        p = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
        uv = p[:, :2] / p[:, 2:] * 300.0 + [160, 120]
        for j in np.flatnonzero((uv[:, 0] > 0) & (uv[:, 0] < 320) & (uv[:, 1] > 0) & (uv[:, 1] < 240)):
            octave = 6 if coarse[j] else 0
            obs.append(Observation(k, j, uv[j] + rng.normal(0, 0.3 * 1.2**octave, 2), octave))
    g = PoseGraph()
    for k, T in enumerate(truth):
        g.add_keyframe(k, T @ se3_exp(np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.03, 3)]) if k else T)
        if k:
            g.add_odometry(k - 1, k, np.linalg.inv(truth[k - 1]) @ T, "vo", 0.5)  # loose
    g.update()
    landmarks = {j: pts[j] + rng.normal(0, 0.05, 3) for j in {o.landmark for o in obs}}

    def pose_err(settings: BundleAdjustmentSettings) -> float:
        res = bundle_adjust(g.factor_graph(), g.poses(), cams, obs, landmarks, settings)
        return float(np.mean([np.linalg.norm(T[:3, 3] - truth[k][:3, 3]) for k, T in res.poses.items()]))

    weighted, flat = (
        pose_err(BundleAdjustmentSettings()),
        pose_err(BundleAdjustmentSettings(octave_scale=1.0)),
    )
    print(f"\nBA pose error: weighted by pyramid level {weighted * 1e3:.2f} mm, flat {flat * 1e3:.2f} mm")
    assert weighted < 0.85 * flat


def test_listeners_receive_every_keyframe_after_each_update():
    truth = circle(20)
    g = PoseGraph()
    got: list[dict[int, np.ndarray]] = []
    g.on_poses_updated(got.append)
    for k, T in enumerate(truth):
        g.add_keyframe(k, T)
        if k:
            g.add_odometry(k - 1, k, np.linalg.inv(truth[k - 1]) @ T, "wheel")
        g.update()
        assert sorted(got[-1]) == list(range(k + 1))
    g.add_loop_closure(19, 0, np.linalg.inv(truth[19]) @ truth[0], np.eye(6) * 1e-4)
    g.update()
    assert len(got) == 21 and all(np.allclose(got[-1][k], g.pose(k)) for k in range(20))
    g.replace_estimate({k: T @ planar(0.01, 0, 0) for k, T in enumerate(truth)}, np.full(6, 0.01))
    assert len(got) == 22 and np.allclose(got[-1][5], truth[5] @ planar(0.01, 0, 0), atol=1e-6)


def test_bad_input_is_named():
    g = PoseGraph()
    g.add_keyframe(0, np.eye(4))
    with pytest.raises(ValueError, match="already"):
        g.add_keyframe(0, np.eye(4))
    with pytest.raises(KeyError, match="keyframe 3"):
        g.add_odometry(0, 3, np.eye(4), "vo")
    g.add_keyframe(1, np.eye(4))
    with pytest.raises(ValueError, match="source"):
        g.add_odometry(0, 1, np.eye(4), "gps")
    with pytest.raises(ValueError, match="positive-definite"):
        g.add_loop_closure(0, 1, np.eye(4), np.zeros((6, 6)))
    with pytest.raises(ValueError, match="rotation"):
        g.add_keyframe(2, np.diag([2.0, 1, 1, 1]))


# --- real frames -------------------------------------------------------------------------------
def test_tracker_plus_backend_not_worse_than_tracker_on_7scenes(shared_data, robot_cfg):
    seq = SevenScenesSequence(shared_data / "7scenes-redkitchen", downscale=2)
    cam = robot_cfg.mapping.tracking_camera
    tr = Tracker(robot_cfg)
    loops = LoopClosureSettings(min_keyframe_gap=4)  # the 400 frames revisit places only briefly
    be = Backend(robot_cfg, ba_every_n_keyframes=8, loop_settings=loops)
    updates = []
    be.on_poses_updated(updates.append)
    tracked, ref = [], []
    for i in range(0, 400, 2):
        frames, T_ref = seq.rig_frames(i, cam)
        res = tr.track(frames)
        if res.keyframe.is_keyframe:
            be.add_keyframe(res, frames)
            tracked.append(res.T_world_cam[cam])
            ref.append(T_ref)
    assert be.ba_results, "BA never ran"
    final = be.camera_poses()
    est = np.array([final[k][cam] for k in range(len(ref))])
    e_tr, e_be = ate(np.array(tracked), np.array(ref))[0].rmse, ate(est, np.array(ref))[0].rmse
    ba = be.ba_results[-1]
    print(
        f"\n7-Scenes {len(ref)} keyframes: ATE tracker {e_tr:.4f} m, backend {e_be:.4f} m; "
        f"{len(be.loop_closures)} loop closures; last BA {ba.n_observations} obs, "
        f"RMSE {ba.rmse_before_px:.2f} -> {ba.rmse_after_px:.2f} px, {ba.time_s:.2f} s"
    )
    assert e_be <= e_tr and be.loop_closures
    assert ba.rmse_after_px < ba.rmse_before_px
    assert sorted(updates[-1]) == list(range(len(ref))) and set(updates[-1][0]) == set(robot_cfg.camera_names)


@pytest.mark.parametrize("enabled", [True, False])
def test_bundle_adjustment_switch(robot_cfg, enabled):
    """The --no-ba baseline: without BA the pose graph still runs but global BA never does."""
    from test_tracking import planar as base_pose
    from test_tracking import rig

    tr = Tracker(robot_cfg)
    be = Backend(robot_cfg, ba_every_n_keyframes=2, bundle_adjustment=enabled)
    for i in range(4):
        frames = rig(robot_cfg, 0.1 * i, base_pose(0.12 * i))
        res = tr.track(frames)
        assert res.keyframe.is_keyframe
        be.add_keyframe(res, frames)
    assert be.num_keyframes == 4 and len(be.poses()) == 4
    assert len(be.ba_results) == (2 if enabled else 0)
    np.testing.assert_allclose(be.tracked_pose(3), res.T_world_base)


def test_a_periodic_ba_lost_to_a_dead_worker_leaves_the_pose_graph_and_mapping_going(robot_cfg, monkeypatch):
    from test_tracking import planar as base_pose
    from test_tracking import rig

    import mapping.backend.backend as backend_module
    from mapping.backend.bundle_adjustment import WorkerDied

    def died(*args, **kwargs):
        raise WorkerDied("the bundle-adjustment worker process died; the pose graph is unchanged")

    monkeypatch.setattr(backend_module, "global_bundle_adjustment", died)
    tr = Tracker(robot_cfg)
    be = Backend(robot_cfg, ba_every_n_keyframes=2)
    for i in range(3):
        frames = rig(robot_cfg, 0.1 * i, base_pose(0.12 * i))
        be.add_keyframe(tr.track(frames), frames)
        if i == 1:
            before = be.poses()
    assert be.num_keyframes == 3 and not be.ba_results
    assert len(be.ba_failures) == 1 and be.ba_failures[0].startswith("keyframe 1: ")
    for k, T in before.items():  # the BA's keyframe kept the pose graph's estimate
        np.testing.assert_allclose(be.poses()[k], T, atol=1e-6)


def test_a_wheel_slip_keyframe_gets_no_wheel_factor(robot_cfg):
    """Furniture turned the base 4 degrees while the wheels turned 0.2 (the tracker's wheel_slip): the
    backend keeps the visual heading instead of pulling it towards the wheels' (~3.2 degrees)."""
    from test_tracking import planar as base_pose
    from test_tracking import rig

    tr = Tracker(robot_cfg)
    be = Backend(robot_cfg, bundle_adjustment=False)
    yaw = np.radians(4.0)
    for i, (true_yaw, odo_yaw) in enumerate([(0.0, 0.0), (yaw, np.radians(0.2))]):
        tr.add_odometry(Odometry(0.1 * i, 0.0, 0.0, odo_yaw, 0.0, 0.0))
        frames = rig(robot_cfg, 0.1 * i, base_pose(0.0, 0.0, true_yaw))
        res = tr.track(frames)
        be.add_keyframe(res, frames, tr.wheel_pose_at(0.1 * i))
    assert res.keyframe.reason == "wheel_slip"
    T = be.poses()[1]
    assert np.degrees(np.arctan2(T[1, 0], T[0, 0])) == pytest.approx(4.0, abs=0.3)
