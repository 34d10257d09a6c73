"""The online mapper on a short recorded sim bag: keyframes reach the trainer with the tracker's camera
poses, backend pose updates move the training views, background training runs, saved maps load."""

from __future__ import annotations

import argparse
import bisect
import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bag import read_bag
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping import cli as map_cli
from mapping import mapper as mapper_module
from mapping.map_io import load_map
from mapping.mapper import Mapper
from mapping.tracking.keyframes import rotation_deg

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
            mapper.add_odometry(rec)
        elif isinstance(rec, RigFrames):
            rigs.append(rec)
            events.append(mapper.add_frames(rec))
    # A loaded recorder can read the same wheel reading twice (same stamp): counted, nothing else.
    assert set(mapper.stats().rejected) <= {"odometry_stamp_not_increasing"}
    yield mapper, events, rigs
    mapper.language.stop()  # its crop-pyramid worker would go on embedding through later tests


def test_keyframes_reach_trainer_with_tracker_poses(mapped):
    mapper, events, rigs = mapped
    assert len(rigs) >= 10 and all(e is not None for e in events)
    kf_events = [e for e in events if e.backend_keyframe is not None]
    s = mapper.stats()
    assert s.frames == s.tracked == len(rigs)
    assert s.keyframes == len(kf_events) >= 3
    # Every tracker keyframe reaches the backend; those the keyframe policy passes (counted from the
    # last training view) also train the splat, with every camera; the first always does.
    training = [e for e in kf_events if e.trainer_keyframes]
    assert kf_events[0].trainer_keyframes and len(training) >= 3
    assert s.trainer_keyframes == len(CAMERAS) * len(training)
    assert s.gaussians > 0
    seen: set[int] = set()
    optimized = mapper.backend.camera_poses()
    for e, rig in zip(events, rigs, strict=True):
        if e.backend_keyframe is None:
            assert e.trainer_keyframes == {}
            continue
        if not e.trainer_keyframes:
            continue
        assert set(e.trainer_keyframes) == set(CAMERAS)
        for cam, tid in e.trainer_keyframes.items():
            kf = mapper.trainer.store.keyframes[tid]
            # The trainer holds the backend's current pose of the view (updates follow every
            # optimization), which stays close to what the tracker gave when it was added.
            np.testing.assert_allclose(kf.T_world_cam, optimized[e.backend_keyframe][cam], atol=1e-9)
            assert np.linalg.norm(kf.T_world_cam[:3, 3] - e.track.T_world_cam[cam][:3, 3]) < 0.02
            # Bag frames are native / 4 = robot.yaml image_downscale, so they train as given.
            h, w = rig.frames[cam].rgb.shape[:2]
            assert (kf.width, kf.height) == (w, h)
            np.testing.assert_allclose(kf.K, rig.frames[cam].K)
            seen.add(tid)
    assert len(seen) == s.trainer_keyframes
    assert mapper.trainer_keyframe_ids() == {e.backend_keyframe: e.trainer_keyframes for e in kf_events}


def test_crop_pyramids_only_for_training_views_the_coarser_policy_passes(mapped, robot_cfg):
    mapper, events, rigs = mapped
    mapper.language.pyramid.wait()
    embedded = set(mapper.language.pyramid.ready_ids())
    policy = robot_cfg.language.pyramid_keyframe
    cam = mapper.tracker.camera
    last, n_views = None, 0
    for e in events:
        if not e.trainer_keyframes:
            continue
        n_views += 1
        ids = set(e.trainer_keyframes.values())
        T = e.track.T_world_cam[cam]
        if not ids & embedded:
            # Left out: still close to the last embedded view (the bag's short drive keeps overlap high).
            T_last_cur = np.linalg.inv(last) @ T
            assert np.linalg.norm(T_last_cur[:3, 3]) < policy.min_translation_m
            assert rotation_deg(T_last_cur[:3, :3]) < policy.min_rotation_deg
            continue
        assert ids <= embedded  # every camera of an embedded view, or none
        last = T
    # The first view embeds; the gate left some out on this bag (views ~0.1 m apart), not all.
    assert 2 <= len(embedded) // len(CAMERAS) < n_views
    assert len(embedded) % len(CAMERAS) == 0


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


def test_background_training_and_saved_map_loads(mapped, bag, tmp_path):
    mapper, events, _ = mapped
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
    odometry = sorted(r.stamp for r in read_bag(bag) if isinstance(r, Odometry))
    check_tracking_log(mapper, events, path / "tracking.csv", odometry)


def _wheel_covered(stamps: list[float], t: float, gap: float) -> bool:
    """Whether wheel readings at ``stamps`` cover a capture at ``t`` (the tracker's rule: readings
    around it at most 2 gap apart, or the nearest within gap)."""
    i = bisect.bisect_left(stamps, t)
    a, b = (stamps[i - 1] if i > 0 else None), (stamps[i] if i < len(stamps) else None)
    if a is not None and b is not None:
        return b - a <= 2 * gap
    return abs(t - (a if b is None else b)) <= gap


def check_tracking_log(mapper, events, csv_path: Path, odometry: list[float]) -> None:
    """The saved tracking log has one row per tracked capture, in order, with the tracker's pose and
    source, the wheel pose wherever the bag's wheel readings (``odometry`` stamps) cover the capture
    (a loaded recorder can leave gaps), and the backend's optimized pose on keyframe rows."""
    rows = list(csv.DictReader(csv_path.open()))
    gap = mapper.tracker.settings.max_odometry_gap_s
    assert len(rows) == len(events) == mapper.stats().tracked
    optimized = mapper.backend.poses()
    for row, e in zip(rows, events, strict=True):
        assert float(row["stamp"]) == pytest.approx(e.track.stamp, abs=1e-4)
        T = e.track.T_world_base
        assert float(row["x"]) == pytest.approx(T[0, 3], abs=1e-4)
        assert float(row["yaw"]) == pytest.approx(np.arctan2(T[1, 0], T[0, 0]), abs=1e-4)
        assert row["source"] == e.track.source and row["loss_reason"] == (e.track.loss_reason or "")
        # Before the bag's first wheel reading, whether the tracker has it yet depends on which of the
        # two messages the player delivered first (a clean-clone CI run saw both).
        if not (odometry and e.track.stamp < odometry[0]):
            assert (row["odom_x"] != "") == _wheel_covered(odometry, e.track.stamp, gap), row
        if e.backend_keyframe is None:
            assert row["backend_keyframe"] == row["opt_x"] == ""
        else:
            assert int(row["backend_keyframe"]) == e.backend_keyframe
            assert float(row["opt_y"]) == pytest.approx(optimized[e.backend_keyframe][1, 3], abs=1e-4)
    assert rows[0]["source"] == "init" and rows[0]["keyframe_reason"] == "first"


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
    mapper.language.stop()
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
    mapper.language.stop()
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
    # The training gate may pass over a keyframe made only as a tracking reference.
    assert 3 <= summary["n_trainer_keyframes"] <= summary["n_keyframes"]
    assert summary["training_steps"] >= 1 and np.isfinite(summary["psnr_train"])
    assert summary["elapsed_s"] >= summary["replay_s"] + 1.0
    loaded = load_map(out, tmp_path / "loaded")
    assert len(loaded.model) == summary["n_gaussians"]
    assert len(loaded.store) == summary["n_trainer_keyframes"]


def test_map_build_cli_rejects_bad_input(tmp_path):
    with pytest.raises(map_cli.UsageError, match="metadata.yaml"):
        _legs_map(["map", "build", "--bag", str(tmp_path), "--out", str(tmp_path / "m")])


# --- pose and map for other threads ------------------------------------------------------------------


def _room_rig(cfg, stamp: float, T_world_base: np.ndarray) -> RigFrames:
    from test_tracking import rig

    return rig(cfg, stamp, T_world_base)


def test_base_pose_composes_tracking_correction_and_wheel_motion(robot_cfg, tmp_path):
    from hardware.diff_drive import planar_pose

    mapper = Mapper(robot_cfg, tmp_path, cameras=["front"], language=False)
    assert mapper.base_pose() is None
    mapper.add_odometry(Odometry(0.0, 0.5, 0.2, 0.0, 0.0, 0.0))
    event = mapper.add_frames(_room_rig(robot_cfg, 0.0, planar_pose(0.5, 0.2, 0.0)))
    np.testing.assert_allclose(mapper.base_pose(), event.track.T_world_base, atol=1e-9)
    # The wheels report 0.3 m forward and a 0.1 rad turn with no frame since: the pose follows them.
    mapper.add_odometry(Odometry(0.5, 0.8, 0.2, 0.1, 0.6, 0.2))
    np.testing.assert_allclose(mapper.base_pose(), planar_pose(0.8, 0.2, 0.1), atol=1e-6)
    # A backend correction of the newest keyframe (e.g. a loop closure) moves the estimate with it.
    shifted = planar_pose(0.1, -0.05, 0.0) @ mapper.backend.poses()[0]
    mapper._on_base_poses({0: shifted})
    np.testing.assert_allclose(mapper.base_pose(), planar_pose(0.1, -0.05, 0.0) @ planar_pose(0.8, 0.2, 0.1))


def test_base_pose_and_gaussians_are_safe_to_read_while_mapping(robot_cfg, tmp_path):
    import threading

    from hardware.diff_drive import planar_pose

    mapper = Mapper(robot_cfg, tmp_path, cameras=["front"], language=False)
    mapper.start_training()
    seen, errors, stop = [], [], threading.Event()

    def reader() -> None:
        try:
            while not stop.is_set():
                T = mapper.base_pose()
                if T is not None:
                    assert T.shape == (4, 4) and np.isfinite(T).all()
                    seen.append(T[0, 3])
                snap = mapper.gaussians()
                assert snap.means.shape == (len(snap), 3)
        except BaseException as e:
            errors.append(e)

    t = threading.Thread(target=reader)
    t.start()
    try:
        for i in range(6):
            mapper.add_odometry(Odometry(0.1 * i, 0.03 * i, 0.0, 0.0, 0.3, 0.0))
            mapper.add_frames(_room_rig(robot_cfg, 0.1 * i, planar_pose(0.03 * i, 0.0, 0.0)))
    finally:
        stop.set()
        t.join()
        mapper.stop_training()
    assert not errors and seen
    assert mapper.base_pose()[0, 3] == pytest.approx(0.15, abs=0.01)


def test_gaussians_snapshot_is_a_detached_activated_copy(mapped):
    mapper, _, _ = mapped
    snap = mapper.gaussians()
    m = mapper.trainer.model
    n = len(m)
    assert len(snap) == n > 0
    for name, shape in [("means", (n, 3)), ("scales", (n, 3)), ("quats", (n, 4)), ("opacities", (n,))]:
        arr = getattr(snap, name)
        assert arr.shape == shape and arr.dtype == np.float32
    assert snap.colors.shape == (n, 3) and 0.0 <= snap.colors.min() and snap.colors.max() <= 1.0
    assert 0.0 <= snap.opacities.min() and snap.opacities.max() <= 1.0
    np.testing.assert_allclose(np.linalg.norm(snap.quats, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(snap.scales, m.scales.detach().numpy(), rtol=1e-6)
    snap.means[:] = 1e6  # a reader scribbling on its copy leaves the map alone
    assert np.abs(m.means.detach().numpy()).max() < 1e5


def test_resume_continues_training_a_saved_map(bag, tmp_path, capsys):
    first, second = tmp_path / "map", tmp_path / "map2"
    argv = [
        "map",
        "build",
        "--bag",
        str(bag),
        "--out",
        str(first),
        "--train-seconds",
        "1",
        "--camera",
        "front",
    ]
    assert _legs_map([*argv, "--json"]) == 0
    built = json.loads(capsys.readouterr().out)
    argv = ["map", "build", "--resume", str(first), "--out", str(second), "--train-seconds", "2", "--json"]
    assert _legs_map(argv) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["steps_before"] == built["training_steps"]
    assert resumed["training_steps"] > built["training_steps"]
    loaded = load_map(second, tmp_path / "loaded")
    assert loaded.step_count == resumed["training_steps"]
    assert len(loaded.store) == built["n_trainer_keyframes"]
    with pytest.raises(map_cli.UsageError, match="--resume"):
        _legs_map(["map", "build", "--resume", str(tmp_path / "nope"), "--out", str(tmp_path / "x")])


def test_map_build_from_a_live_scene(tmp_path, capsys):
    out = tmp_path / "map"
    argv = ["map", "build", "--scene", "kitchen", "--max-duration", "3", "--downscale", "4"]
    argv += ["--capture-hz", "2", "--train-seconds", "0", "--camera", "front", "--out", str(out), "--json"]
    assert _legs_map(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["source"] == "scene kitchen" and summary["n_frames"] >= 4
    assert summary["n_keyframes"] >= 1 and set(summary["rejected"]) <= {"odometry_stamp_not_increasing"}
    assert len(load_map(out, tmp_path / "loaded").store) == summary["n_trainer_keyframes"]


def _replay_with_the_trainer_lock_held(mapper: Mapper, bag: Path, release_after_s: float) -> float:
    """Replay ``bag`` with training started while another thread holds the trainer's lock (a long
    step) for ``release_after_s``; returns the replay's seconds."""
    held, release = threading.Event(), threading.Event()

    def long_step() -> None:
        with mapper.trainer.lock:
            held.set()
            release.wait(release_after_s)

    holder = threading.Thread(target=long_step)
    mapper.start_training()
    holder.start()
    held.wait(5.0)
    t0 = time.monotonic()
    try:
        for rec in read_bag(bag):
            if isinstance(rec, Odometry):
                mapper.add_odometry(rec)
            elif isinstance(rec, RigFrames):
                mapper.add_frames(rec)
                assert mapper.trainer.pending_keyframes <= len(CAMERAS)  # one capture's views at most
        return time.monotonic() - t0
    finally:
        release.set()
        holder.join()
        mapper.stop_training()


def test_a_live_mapper_skips_training_views_while_the_seeding_backlog_is_full(
    bag, robot_cfg, tmp_path, monkeypatch
):
    monkeypatch.setattr(mapper_module, "SEED_BACKLOG_RIGS", 1)
    live = Mapper(robot_cfg, tmp_path / "live", cameras=CAMERAS, language=False, realtime=True)
    replay_s = _replay_with_the_trainer_lock_held(live, bag, release_after_s=60.0)
    s = live.stats()
    # Every capture was tracked at once; only the first keyframe's views wait, the others were skipped.
    assert replay_s < 30.0 and s.frames == s.tracked and s.keyframes >= 3
    assert s.backlog_skipped == s.keyframes - 1 and s.trainer_keyframes == len(CAMERAS)
    assert live.trainer.pending_keyframes == 0  # stop() seeded the backlog


def test_a_recording_replay_waits_for_the_seeding_backlog_and_trains_every_view(
    bag, robot_cfg, tmp_path, monkeypatch
):
    monkeypatch.setattr(mapper_module, "SEED_BACKLOG_RIGS", 1)
    replay = Mapper(robot_cfg, tmp_path / "replay", cameras=CAMERAS, language=False)
    replay_s = _replay_with_the_trainer_lock_held(replay, bag, release_after_s=2.0)
    s = replay.stats()
    assert replay_s >= 1.5 and s.backlog_skipped == 0
    assert s.trainer_keyframes == len(CAMERAS) * sum(
        1 for ids in replay.trainer_keyframe_ids().values() if ids
    )
    assert s.trainer_keyframes > len(CAMERAS)
