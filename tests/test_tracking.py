"""Tracking: RGB-D odometry, keyframe policy, the Tracker's validation, fusion and rig poses, metrics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synthetic_room import ray_cast_room

from hardware.config import KeyframePolicy, rpy_to_matrix
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping.datasets import SevenScenesSequence
from mapping.metrics import ate, pose_alignment, rpe, umeyama
from mapping.tracking import KeyframeSelector, RgbdOdometry, Tracker, ViewGate, estimate_overlap
from mapping.tracking.keyframes import rotation_deg

H, W = 120, 160
K_SYN = np.array([[120.0, 0.0, 79.5], [0.0, 120.0, 59.5], [0.0, 0.0, 1.0]])
_rng = np.random.default_rng(7)
_FREQ = _rng.uniform(-14.0, 14.0, size=(12, 3))
_PHASE = _rng.uniform(0, 2 * np.pi, size=12)


def render_room(T_world_cam: np.ndarray, texture_seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast the inside of a textured box room: rgb (H, W, 3) uint8, depth (H, W) float32 m."""
    p, depth = ray_cast_room(T_world_cam, K_SYN, W, H)
    freq = _FREQ if texture_seed == 0 else np.random.default_rng(texture_seed).uniform(-14, 14, (12, 3))
    tex = np.sin(p @ freq.T + _PHASE).sum(-1)
    gray = np.clip(128 + 30 * tex, 0, 255)
    rgb = np.stack([gray, 0.9 * gray + 10, 0.8 * gray + 20], -1).astype(np.uint8)
    return rgb, depth


def pose(xyz=(0.0, 0.0, 1.2), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A camera-to-world pose: optical axis along world +x (level) turned by rpy, at xyz."""
    R_look = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # optical -> x-forward, z-up
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(*rpy) @ R_look
    T[:3, 3] = xyz
    return T


def rig(cfg, stamp: float, T_world_base: np.ndarray, torso: float = 0.1, **changes) -> RigFrames:
    """A RigFrames of the tracking camera rendered where the robot is; ``changes`` override CameraFrame."""
    name = cfg.mapping.tracking_camera
    rgb, depth = render_room(T_world_base @ cfg.T_base_cam(name, torso))
    fields = dict(camera=name, stamp=stamp, rgb=rgb, depth=depth, K=K_SYN.copy()) | changes
    return RigFrames(stamp=stamp, frames={name: CameraFrame(**fields)}, torso_height=torso)


def planar(x: float, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(0.0, 0.0, yaw)
    T[:3, 3] = (x, y, 0.0)
    return T


# --- RGB-D odometry -----------------------------------------------------------------------------


def test_vo_recovers_known_synthetic_motion():
    T0 = pose()
    T1 = pose((0.04, 0.02, 1.21), (0.0, 0.02, 0.05))
    vo = RgbdOdometry(K_SYN, 0.3, 8.0)
    f0, f1 = vo.prepare(*render_room(T0)), vo.prepare(*render_room(T1))
    est = vo.estimate(f0, f1)
    truth = np.linalg.inv(T1) @ T0  # source optical -> destination optical
    assert est.T_dst_src is not None
    assert np.linalg.norm(est.T_dst_src[:3, 3] - truth[:3, 3]) < 0.005
    assert rotation_deg(est.T_dst_src[:3, :3] @ truth[:3, :3].T) < 0.3
    assert est.inlier_ratio > 0.95 and est.overlap > 0.9


def test_vo_on_real_7scenes_pair(shared_data):
    seq = SevenScenesSequence(shared_data / "7scenes-redkitchen", downscale=2)
    a, b = seq[0], seq[8]
    vo = RgbdOdometry(a.K, 0.4, 6.0)
    est = vo.estimate(vo.prepare(a.rgb, a.depth), vo.prepare(b.rgb, b.depth))
    truth = np.linalg.inv(b.T_world_cam) @ a.T_world_cam
    assert est.T_dst_src is not None
    assert np.linalg.norm(est.T_dst_src[:3, 3] - truth[:3, 3]) < 0.01
    assert rotation_deg(est.T_dst_src[:3, :3] @ truth[:3, :3].T) < 1.0


# --- keyframes ----------------------------------------------------------------------------------


def test_keyframe_policy_triggers_on_translation_rotation_and_overlap():
    policy = KeyframePolicy(min_translation_m=0.10, min_rotation_deg=10.0, max_overlap=0.85)
    sel = KeyframeSelector(policy)
    small = np.eye(4)
    small[:3, 3] = (0.05, 0.0, 0.0)
    assert not sel.decide(small, overlap=0.95).is_keyframe
    far = np.eye(4)
    far[:3, 3] = (0.0, 0.0, 0.11)
    assert sel.decide(far, overlap=0.95).reason == "translation"
    turned = np.eye(4)
    turned[:3, :3] = rpy_to_matrix(0.0, np.radians(11.0), 0.0)
    d = sel.decide(turned, overlap=0.95)
    assert d.reason == "rotation" and d.rotation_deg == pytest.approx(11.0)
    assert sel.decide(small, overlap=0.80).reason == "overlap"


def test_view_gate_measures_from_the_last_view_it_admitted():
    gate = ViewGate(KeyframePolicy(min_translation_m=0.30, min_rotation_deg=20.0, max_overlap=0.6))
    T0 = pose()
    _, depth = render_room(T0)
    assert gate.admit(T0, depth, K_SYN)  # the first view always passes
    # Steps of 0.12 m sideways: each is under the policy, but they add up from the last admitted view.
    steps = [pose(xyz=(0.0, 0.12 * i, 1.2)) for i in (1, 2, 3, 4, 5)]
    passed = [gate.admit(T, render_room(T)[1], K_SYN) for T in steps]
    assert passed == [False, False, True, False, False]
    # A 25 deg pan where the last admitted view was (0.36 m) passes on rotation alone.
    assert gate.admit(pose(xyz=(0.0, 0.36, 1.2), rpy=(0.0, 0.0, np.radians(25.0))), depth, K_SYN)


def test_overlap_by_depth_reprojection():
    T0 = pose()
    _, depth = render_room(T0)
    assert estimate_overlap(depth, K_SYN, np.eye(4)) == pytest.approx(1.0)
    T_turn = pose(rpy=(0.0, 0.0, np.radians(25.0)))
    partial = estimate_overlap(depth, K_SYN, np.linalg.inv(T_turn) @ T0)
    # HFOV is 67 deg: a 25 deg pan keeps roughly (67 - 25) / 67 of the view
    assert 0.5 < partial < 0.75
    assert estimate_overlap(np.zeros_like(depth), K_SYN, np.eye(4)) == 0.0


# --- tracker ------------------------------------------------------------------------------------


def test_tracker_follows_synthetic_motion_and_gives_rig_poses(robot_cfg):
    tr = Tracker(robot_cfg)
    for i in range(6):
        res = tr.track(rig(robot_cfg, 0.1 * i, planar(0.02 * i, 0.0, 0.01 * i)))
        assert res is not None and res.source in ("init", "vo")
    assert np.allclose(res.T_world_base[:3, 3], (0.10, 0.0, 0.0), atol=0.01)
    assert rotation_deg(res.T_world_base[:3, :3] @ planar(0, 0, 0.05)[:3, :3].T) < 0.5
    assert set(res.T_world_cam) == set(robot_cfg.camera_names)
    for name, T in res.T_world_cam.items():
        assert np.allclose(T, res.T_world_base @ robot_cfg.T_base_cam(name, 0.1))
    assert tr.stats.accepted == 6 and not tr.stats.lost


def test_rig_camera_poses_follow_torso_height(robot_cfg):
    """The torso rises 5 cm with the base still: the base stays put and torso cameras rise 5 cm."""
    tr = Tracker(robot_cfg)
    first = tr.track(rig(robot_cfg, 0.0, np.eye(4), torso=0.10))
    second = tr.track(rig(robot_cfg, 0.1, np.eye(4), torso=0.15))
    assert second.source == "vo"
    assert np.allclose(second.T_world_base, first.T_world_base, atol=0.005)
    for name in robot_cfg.camera_names:
        rise = second.T_world_cam[name][:3, 3] - first.T_world_cam[name][:3, 3]
        expected = 0.05 if robot_cfg.camera(name).parent == "torso_lift_link" else 0.0
        assert rise == pytest.approx([0.0, 0.0, expected], abs=0.005)


def _good_start(cfg) -> tuple[Tracker, list[RigFrames]]:
    frames = [rig(cfg, 0.1 * i, planar(0.02 * i)) for i in range(3)]
    tr = Tracker(cfg)
    for f in frames[:2]:
        assert tr.track(f) is not None
    return tr, frames


def _bad_input(cfg, case: str) -> RigFrames:
    name = cfg.mapping.tracking_camera
    good = rig(cfg, 0.2, planar(0.04))
    cam = good.frames[name]
    half = dict(rgb=cam.rgb[::2, ::2].copy(), depth=cam.depth[::2, ::2].copy())
    cases = {
        "zero_depth": lambda: rig(cfg, 0.2, planar(0.04), depth=np.zeros((H, W), np.float32)),
        "nan_depth": lambda: rig(cfg, 0.2, planar(0.04), depth=np.full((H, W), np.nan, np.float32)),
        "rgb_depth_sizes_differ": lambda: rig(
            cfg, 0.2, planar(0.04), rgb=np.zeros((H * 2, W * 2, 3), np.uint8)
        ),
        "size_changed": lambda: RigFrames(0.2, {name: dataclasses.replace(cam, **half)}, 0.1),
        "gray_image": lambda: rig(cfg, 0.2, planar(0.04), rgb=cam.rgb[..., 0].copy()),
        "repeated_stamp": lambda: rig(cfg, 0.1, planar(0.04)),
        "out_of_order_stamp": lambda: rig(cfg, 0.05, planar(0.04)),
        "camera_missing": lambda: RigFrames(0.2, {"left": dataclasses.replace(cam, camera="left")}, 0.1),
        "nan_torso": lambda: dataclasses.replace(good, torso_height=float("nan")),
        "nan_intrinsics": lambda: rig(cfg, 0.2, planar(0.04), K=np.full((3, 3), np.nan)),
        "changed_intrinsics": lambda: rig(cfg, 0.2, planar(0.04), K=K_SYN * [[2], [2], [1]]),
    }
    return cases[case]()


@pytest.mark.parametrize(
    ("case", "reason"),
    [
        ("zero_depth", "too_little_valid_depth"),
        ("nan_depth", "too_little_valid_depth"),
        ("rgb_depth_sizes_differ", "image_size_mismatch"),
        ("size_changed", "image_size_mismatch"),
        ("gray_image", "rgb_not_hxwx3_uint8"),
        ("repeated_stamp", "stamp_not_increasing"),
        ("out_of_order_stamp", "stamp_not_increasing"),
        ("camera_missing", "tracking_camera_missing"),
        ("nan_torso", "torso_height_non_finite"),
        ("nan_intrinsics", "intrinsics_invalid"),
        ("changed_intrinsics", "intrinsics_changed"),
    ],
)
def test_bad_frame_is_rejected_with_reason_and_leaves_state_unchanged(robot_cfg, case, reason):
    tr, frames = _good_start(robot_cfg)
    ref, _ = _good_start(robot_cfg)
    assert tr.track(_bad_input(robot_cfg, case)) is None
    assert tr.stats.rejected == {reason: 1} and tr.stats.accepted == 2
    after, expected = tr.track(frames[2]), ref.track(frames[2])
    assert np.array_equal(after.T_world_base, expected.T_world_base)
    assert after.keyframe == expected.keyframe


def test_bad_odometry_is_rejected_and_not_used(robot_cfg):
    tr = Tracker(robot_cfg)
    assert tr.add_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert not tr.add_odometry(Odometry(0.05, float("nan"), 0.0, 0.0, 0.0, 0.0))
    assert not tr.add_odometry(Odometry(0.0, 5.0, 0.0, 0.0, 0.0, 0.0))  # repeated stamp
    assert not tr.add_odometry(Odometry(0.1, 0.0, float("inf"), 0.0, 0.0, 0.0))
    assert tr.stats.rejected == {"odometry_non_finite": 2, "odometry_stamp_not_increasing": 1}
    res = tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    assert np.allclose(res.T_world_base, np.eye(4))  # the NaN/5 m readings never reached the state


def test_map_starts_at_wheel_pose_and_vo_agrees_with_wheels(robot_cfg):
    tr = Tracker(robot_cfg)
    for i in range(4):
        x = 0.5 + 0.02 * i
        tr.add_odometry(Odometry(0.1 * i, x, 0.2, 0.0, 0.2, 0.0))
        res = tr.track(rig(robot_cfg, 0.1 * i, planar(x, 0.2)))
        assert res.source in ("init", "vo")
    assert np.allclose(res.T_world_base[:3, 3], (0.56, 0.2, 0.0), atol=0.01)


def test_vision_moving_the_base_off_the_floor_is_flagged_and_wheels_used(robot_cfg):
    """The camera rose 6 cm that neither the wheels nor the torso reading account for (a lagging
    torso reading, not a slip: the base cannot leave the floor): flagged, the wheel pose used."""
    tr = Tracker(robot_cfg)
    tr.add_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    tr.add_odometry(Odometry(0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    raised = np.eye(4)
    raised[2, 3] = 0.04
    res = tr.track(rig(robot_cfg, 0.1, raised))
    assert res.loss_reason == "disagrees_with_wheel_odometry" and res.source == "wheel"
    assert np.allclose(res.T_world_base, np.eye(4), atol=1e-9)
    assert tr.stats.lost == {"disagrees_with_wheel_odometry": 1} and tr.stats.wheel_slips == 0
    assert res.keyframe.is_keyframe and res.keyframe.reason == "new_segment" and res.segment == 1


def test_wheels_spinning_against_an_obstacle_are_a_slip_and_vision_wins(robot_cfg):
    """Images say the robot stands still; the wheels say it drove 8 cm (spinning against a wall):
    VO, confirmed by PnP, keeps the pose."""
    tr = Tracker(robot_cfg)
    tr.add_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    tr.add_odometry(Odometry(0.1, 0.18, 0.0, 0.0, 0.8, 0.0))
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    res = tr.track(rig(robot_cfg, 0.1, np.eye(4)))
    assert res.source == "vo" and res.loss_reason is None
    assert res.keyframe.is_keyframe and res.keyframe.reason == "wheel_slip" and res.segment == 0
    assert np.allclose(res.T_world_base, np.eye(4), atol=0.005)
    assert tr.stats.wheel_slips == 1 and not tr.stats.lost


def test_a_base_turned_by_a_bump_keeps_the_visual_heading(robot_cfg):
    """Furniture turned the base 4 degrees while the wheels turned 0.2: the pose follows the images,
    and the frames after it track on from there."""
    tr = Tracker(robot_cfg)
    yaw = np.radians(4.0)
    for i, (true_yaw, odo_yaw) in enumerate([(0.0, 0.0), (yaw, np.radians(0.2)), (yaw, np.radians(0.2))]):
        tr.add_odometry(Odometry(0.1 * i, 0.0, 0.0, odo_yaw, 0.0, 0.0))
        res = tr.track(rig(robot_cfg, 0.1 * i, planar(0.0, 0.0, true_yaw)))
        if i == 1:
            assert res.keyframe.reason == "wheel_slip", res
    assert res.source == "vo" and res.loss_reason is None
    got = np.degrees(np.arctan2(res.T_world_base[1, 0], res.T_world_base[0, 0]))
    assert got == pytest.approx(4.0, abs=0.3)
    assert tr.stats.wheel_slips == 1 and not tr.stats.lost


def test_unrelated_view_is_a_counted_loss_not_silent_drift(robot_cfg):
    name = robot_cfg.mapping.tracking_camera
    tr = Tracker(robot_cfg)
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    rgb2, depth2 = render_room(pose((1.5, 1.0, 0.5), (0.0, -0.4, 2.0)), texture_seed=3)
    frame = CameraFrame(name, 0.1, rgb2, depth2, K_SYN.copy())
    res = tr.track(RigFrames(0.1, {name: frame}, 0.1))
    assert res.loss_reason in ("vo_failed", "too_few_inliers", "implausible_motion")
    assert res.source == "hold" and np.allclose(res.T_world_base, np.eye(4), atol=1e-9)
    assert sum(tr.stats.lost.values()) == 1 and tr.stats.segments == 1


def test_tracker_ate_on_first_100_7scenes_frames(shared_data, robot_cfg):
    seq = SevenScenesSequence(shared_data / "7scenes-redkitchen", downscale=2)
    tr = Tracker(robot_cfg)
    est, ref = [], []
    for i in range(0, 100, 2):
        frames, T_ref = seq.rig_frames(i, robot_cfg.mapping.tracking_camera)
        res = tr.track(frames)
        est.append(res.T_world_cam[robot_cfg.mapping.tracking_camera])
        ref.append(T_ref)
    err, _ = ate(np.array(est), np.array(ref))
    assert err.rmse <= 0.04
    assert not tr.stats.lost and tr.stats.keyframes >= 3


def test_seven_scenes_loader(shared_data):
    seq = SevenScenesSequence(shared_data / "7scenes-redkitchen", downscale=2)
    assert len(seq) == 400
    f = seq[3]
    assert f.rgb.shape == (240, 320, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (240, 320) and f.depth.dtype == np.float32
    assert 0.05 < (f.depth == 0).mean() < 0.3 and f.depth.max() < 10.0
    assert f.K[0, 0] == pytest.approx(292.5) and f.K[0, 2] == pytest.approx(159.75)
    assert f.T_world_cam.shape == (4, 4) and np.allclose(f.T_world_cam[3], (0, 0, 0, 1))
    assert f.stamp == pytest.approx(3 / 30)


def test_seven_scenes_loader_names_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no frame-"):
        SevenScenesSequence(tmp_path)


# --- metrics ------------------------------------------------------------------------------------


def _trajectory(n: int = 40) -> np.ndarray:
    s = np.linspace(0, 2 * np.pi, n)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = np.stack([np.cos(s), 0.5 * np.sin(2 * s), 0.1 * s], 1)
    for i, a in enumerate(s):
        T[i, :3, :3] = rpy_to_matrix(0.1 * a, 0.0, a)
    return T


def test_ate_is_zero_under_a_known_rigid_offset_and_recovers_it():
    ref = _trajectory()
    G = np.eye(4)
    G[:3, :3] = rpy_to_matrix(0.3, -0.2, 1.0)
    G[:3, 3] = (2.0, -1.0, 0.5)
    est = G @ ref
    err, align = ate(est, ref)
    assert err.rmse < 1e-9 and err.max < 1e-9
    assert np.allclose(align.R, G[:3, :3].T) and align.scale == 1.0
    assert np.allclose(align.apply(est[:, :3, 3]), ref[:, :3, 3])
    t_err, r_err = rpe(est, ref)
    assert t_err.max < 1e-9 and r_err.max < 1e-6


def test_ate_sim3_handles_scale_and_se3_does_not():
    ref = _trajectory()
    est = ref.copy()
    est[:, :3, 3] *= 2.0
    assert ate(est, ref)[0].rmse > 0.1
    err, align = ate(est, ref, sim3=True)
    assert err.rmse < 1e-9 and align.scale == pytest.approx(0.5)


def test_pose_alignment_fixes_the_rotation_a_straight_trajectory_leaves_free():
    n = 30
    ref = np.tile(np.eye(4), (n, 1, 1))
    ref[:, :3, 3] = np.c_[np.linspace(0, 2, n), np.zeros(n), np.zeros(n)]  # a straight line along x
    ref[:, :3, :3] = rpy_to_matrix(0.0, 0.3, 0.0)  # cameras looking down, sideways of the line
    G = np.eye(4)
    G[:3, :3] = rpy_to_matrix(0.4, 0.0, 0.0)  # a roll about the line: positions hardly see it
    G[:3, 3] = (0.5, 0.2, -0.1)
    est = np.linalg.inv(G) @ ref
    est[:, :3, 3] += np.random.default_rng(0).normal(0, 1e-3, (n, 3))  # 1 mm of tracking noise
    A = pose_alignment(est, ref)
    assert np.allclose(A.R, G[:3, :3], atol=1e-9) and np.allclose(A.t, G[:3, 3], atol=1e-3)
    U = ate(est, ref)[1]  # the position-only fit gets the positions right but not the roll
    assert np.allclose(U.apply(est[:, :3, 3]), ref[:, :3, 3], atol=5e-3)
    assert np.degrees(np.arccos((np.trace(U.R.T @ G[:3, :3]) - 1) / 2)) > 5.0


def test_ate_and_rpe_measure_a_known_error():
    ref = _trajectory()
    est = ref.copy()
    est[20:, :3, 3] += (0.0, 0.0, 0.1)  # a 10 cm jump at frame 20
    t_err, _ = rpe(est, ref)
    assert t_err.max == pytest.approx(0.1) and np.isclose(t_err.median, 0.0)
    assert 0.02 < ate(est, ref)[0].rmse < 0.1
    with pytest.raises(ValueError, match="equal shape"):
        ate(est[:5], ref)
    with pytest.raises(ValueError, match=r"\(N>=3, 3\)"):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))


def test_wheel_pose_is_extrapolated_with_its_velocity_between_slow_readings(robot_cfg):
    """A reading at t=0 driving 0.3 m/s, frames at 0 and 0.3 s: the wheel prior for the second frame
    is 9 cm ahead, and VO, which sees the 9 cm, agrees with it (no disagreement, no slip)."""
    tr = Tracker(robot_cfg)
    tr.add_odometry(Odometry(0.0, 0.0, 0.0, 0.0, 0.3, 0.0))
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    assert np.allclose(tr.wheel_pose_at(0.3), planar(0.09), atol=1e-9)
    res = tr.track(rig(robot_cfg, 0.3, planar(0.09)))
    assert res.source == "vo" and res.loss_reason is None and res.keyframe.reason != "wheel_slip"
    assert np.allclose(res.T_world_base, planar(0.09), atol=0.01)
    late = tr.track(rig(robot_cfg, 0.3 + tr.settings.max_odometry_gap_s, planar(0.09)))
    assert late.source in ("vo", "hold")  # beyond the gap the wheels give no prior at all


# --- wide-basin fallbacks: PnP and relocalization -------------------------------------------------


def test_fast_turn_beyond_vo_basin_is_tracked_by_pnp(robot_cfg):
    """A 17 deg turn between frames (cv2.Odometry converges within ~5 deg): ORB + PnP-RANSAC + ICP
    tracks it instead of losing the frame."""
    tr = Tracker(robot_cfg)
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    truth = planar(0.03, 0.0, 0.3)
    res = tr.track(rig(robot_cfg, 0.1, truth))
    assert res.source == "vo" and res.loss_reason is None
    assert res.keyframe.is_keyframe and res.keyframe.reason == "tracking_pnp"
    E = np.linalg.inv(truth) @ res.T_world_base
    # The box room is nearly degenerate for sideways translation (two planes share the axis), so the
    # translation bound is loose; the rotation is what cv2.Odometry could not recover.
    assert rotation_deg(E[:3, :3]) < 0.5 and np.linalg.norm(E[:3, 3]) < 0.05
    assert tr.stats.pnp_recoveries == 1 and not tr.stats.lost


def test_pnp_recovers_a_large_7scenes_step(shared_data, robot_cfg):
    seq = SevenScenesSequence(shared_data / "7scenes-redkitchen", downscale=2)
    cam = robot_cfg.mapping.tracking_camera
    (a, Ta), (b, Tb) = seq.rig_frames(150, cam), seq.rig_frames(180, cam)  # 19 deg, 13 cm apart
    tr = Tracker(robot_cfg)
    first = tr.track(a)
    res = tr.track(b)
    assert res.keyframe.reason == "tracking_pnp" and res.source == "vo"
    est = np.linalg.inv(first.T_world_cam[cam]) @ res.T_world_cam[cam]
    E = np.linalg.inv(np.linalg.inv(Ta) @ Tb) @ est
    assert np.linalg.norm(E[:3, 3]) < 0.04 and rotation_deg(E[:3, :3]) < 1.5


def test_lost_frame_then_relocalized_against_an_earlier_keyframe(robot_cfg):
    """An unrelated view is a counted loss (pose held, new segment); when the robot's view returns,
    the frame is relocalized by PnP against an earlier keyframe rather than continuing from the hold."""
    name = robot_cfg.mapping.tracking_camera
    tr = Tracker(robot_cfg)
    tr.track(rig(robot_cfg, 0.0, np.eye(4)))
    tr.track(rig(robot_cfg, 0.1, planar(0.12)))  # a translation keyframe
    rgb2, depth2 = render_room(pose((1.5, 1.0, 0.5), (0.0, -0.4, 2.0)), texture_seed=3)
    lost = tr.track(RigFrames(0.2, {name: CameraFrame(name, 0.2, rgb2, depth2, K_SYN.copy())}, 0.1))
    assert lost.source == "hold" and lost.keyframe.reason == "new_segment"
    truth = planar(0.02, 0.0, 0.05)
    res = tr.track(rig(robot_cfg, 0.3, truth))
    assert res.keyframe.reason == "relocalized" and res.source == "vo"
    assert tr.stats.relocalizations == 1
    E = np.linalg.inv(truth) @ res.T_world_base
    assert np.linalg.norm(E[:3, 3]) < 0.05 and rotation_deg(E[:3, :3]) < 1.0
