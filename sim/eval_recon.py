"""``legs eval recon``: how well and how fast the online mapper reconstructs a scene.

The mapper (:class:`mapping.mapper.Mapper`) sees only the robot's records (frames, wheel odometry, torso
readings); the ground truth gathered here (true camera poses per capture, the scene's objects, renders
at true poses) is used only to score its output.

Definitions (all PSNRs in dB on RGB in [0, 1] at training resolution, robot.yaml ``image_downscale``):

- ``psnr_train``: mean PSNR of the map rendered at the mapper's final keyframe poses against those
  keyframes' images, over a fixed subset of ``eval_views`` training views spread evenly over the keyframes
  (the same subset for the online and the offline run), at the end of the online training budget.
- ``time_to_psnr20_s``: seconds from the final frame's arrival (the final BA included) until that
  subset's PSNR first reaches 20 dB, checked every ``eval_every_s`` of training; time spent in the PSNR
  checks themselves is not counted (training pauses while they run). None when not reached within
  ``max_train_s``.
- ``offline_time_to_psnr20_s``: a fresh trainer with the same config gets the final keyframe set (same
  images, final poses; seeding included in the time) and trains from scratch, timed the same way, up
  to ``offline_max_train_s`` (None when not reached, or skipped with a budget of 0).
- ``psnr_novel``: held-out views. Sim: ``novel_views`` renders of the true scene from random robot poses
  within 0.5 m of places the robot passed (random heading and torso height, a random training camera);
  7-Scenes: every 10th frame, withheld from the mapper. The true pose is moved into the map frame with
  a rigid fit of the keyframe poses (:func:`mapping.metrics.pose_alignment`, orientations included), so
  pose error counts against it.
- ``ate_cm`` / ``rpe_cm``: RMSE of the tracking camera's final keyframe positions against the truth
  after SE(3) Umeyama alignment, and the RMSE of the translation error of consecutive keyframe steps.
- ``tracking_fps``: tracked frames per second of :meth:`Tracker.track` time; ``train_it_per_s``: training
  steps per second during the online training after the final frame.
- Objects "seen well" (sim): an object is seen well when it covers at least ``seen_min_pixels`` pixels
  (true segmentation at the keyframe's true pose, training resolution) in at least ``seen_min_keyframes``
  training views, and the map rendered at the mapper's pose of the view where it is largest has PSNR
  >= ``seen_min_psnr`` inside the object's 2D box.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hardware.bag import TorsoReading
from hardware.config import RobotConfig
from hardware.interfaces import Odometry, RigFrames
from mapping.datasets import SevenScenesSequence
from mapping.mapper import Mapper
from mapping.metrics import Alignment, ate, pose_alignment, rpe
from mapping.splat.losses import psnr
from mapping.splat.trainer import Trainer, downscale_frame
from sim.frame_source import CaptureTruth, scene_frames

Log = Callable[[str], None]
NOVEL_RADIUS_M = 0.5


@dataclass(frozen=True)
class ReconSettings:
    """What to run and how to score it (see the module docstring)."""

    bundle_adjustment: bool = True
    cameras: list[str] | None = None
    max_train_s: float = 600.0
    offline_max_train_s: float = 600.0
    eval_every_s: float = 10.0
    eval_views: int = 12
    novel_views: int = 12
    seed: int = 0
    target_psnr: float = 20.0
    seen_min_pixels: int = 150
    seen_min_keyframes: int = 2
    seen_min_psnr: float = 20.0

    def __post_init__(self) -> None:
        for name in ("max_train_s", "offline_max_train_s", "eval_every_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ReconSettings.{name} must be finite and >= 0, got {v}")
        if self.eval_views < 1 or self.novel_views < 0:
            raise ValueError(
                f"eval_views must be >= 1 and novel_views >= 0, got {self.eval_views}, {self.novel_views}"
            )


@dataclass
class TrainCurve:
    """PSNR checks (training seconds, dB), the time the target was first reached (None if never),
    training steps and seconds of training (checks excluded)."""

    points: list[tuple[float, float]]
    time_to_target_s: float | None
    steps: int
    train_s: float


def train_until(
    trainer: Trainer,
    ids: list[int],
    budget_s: float,
    every_s: float,
    target: float,
    *,
    stop_at_target: bool,
    clock0: float | None = None,
    log: Log | None = None,
    label: str = "",
) -> TrainCurve:
    """Let ``trainer``'s background thread (already started) train, checking PSNR on ``ids`` every
    ``every_s`` of training, for ``budget_s`` of training (or until ``target`` when ``stop_at_target``).
    ``clock0``: the monotonic time the clock started (default now; time before the first check counts)."""
    start = time.monotonic() if clock0 is None else clock0
    paused = 0.0
    steps0 = trainer.step_count
    points: list[tuple[float, float]] = []
    reached: float | None = None
    while True:
        t = time.monotonic() - start - paused
        t_eval = time.monotonic()
        value = trainer.evaluate_psnr(ids)
        paused += time.monotonic() - t_eval
        points.append((t, value))
        if log is not None:
            log(
                f"{label} t={t:6.1f} s  psnr {value:5.2f} dB  steps {trainer.step_count}  "
                f"gaussians {len(trainer.model)}"
            )
        if reached is None and value >= target:
            reached = t
            if stop_at_target:
                break
        if t >= budget_s:
            break
        wake = time.monotonic() + min(every_s, budget_s - t)
        while time.monotonic() < wake:
            if not trainer.running:  # the thread died: stop() re-raises its error
                trainer.stop()
            time.sleep(0.05)
    return TrainCurve(points, reached, trainer.step_count - steps0, time.monotonic() - start - paused)


def spread_ids(ids: list[int], n: int) -> list[int]:
    """``n`` ids spread evenly over the sorted ``ids`` (all when fewer)."""
    ids = sorted(ids)
    if len(ids) <= n:
        return ids
    return [ids[int(round(i))] for i in np.linspace(0, len(ids) - 1, n)]


def offline_baseline(
    online: Trainer, workdir: Path, ids: list[int], s: ReconSettings, log: Log | None
) -> TrainCurve | None:
    """Train the online trainer's config from scratch on its final keyframes (images and poses)."""
    if s.offline_max_train_s <= 0:
        return None
    t0 = time.monotonic()
    trainer = Trainer(online.config, workdir)
    for kf_id in sorted(online.store.keyframes):
        kf = online.store.keyframes[kf_id]
        rgb, depth = online.store.images(kf_id)
        new_id = trainer.add_keyframe(rgb, depth, kf.K, kf.T_world_cam)
        assert new_id == kf_id  # both count from 0 in the same order, so ``ids`` mean the same views
    if log is not None:
        log(f"offline: {len(trainer.store)} keyframes added in {time.monotonic() - t0:.1f} s")
    trainer.start()
    try:
        return train_until(
            trainer, ids, s.offline_max_train_s, s.eval_every_s, s.target_psnr, stop_at_target=True,
            clock0=t0, log=log, label="offline",
        )  # fmt: skip
    finally:
        trainer.stop()


@dataclass
class OnlineRun:
    mapper: Mapper
    truth: dict[float, CaptureTruth]
    curve: TrainCurve
    eval_ids: list[int]
    stream_s: float


def run_online(
    cfg: RobotConfig,
    records: Iterable,
    s: ReconSettings,
    workdir: Path,
    *,
    cameras: list[str] | None,
    truth_of: Callable[[object], CaptureTruth | None],
    log: Log | None,
) -> OnlineRun:
    """Feed ``records`` to a fresh mapper (training meanwhile), then train for the budget.

    ``truth_of(record)`` returns the ground truth a record carries (kept here, never given to the
    mapper) or None for a robot record."""
    mapper = Mapper(cfg, workdir, cameras=cameras, bundle_adjustment=s.bundle_adjustment, language=False)
    truth: dict[float, CaptureTruth] = {}
    t0 = time.monotonic()
    next_log = t0 + 5.0
    mapper.start_training()
    try:
        for rec in records:
            gt = truth_of(rec)
            if gt is not None:
                truth[gt.stamp] = gt
            elif isinstance(rec, Odometry):
                mapper.add_odometry(rec)
            elif isinstance(rec, RigFrames):
                mapper.add_frames(rec)
            elif not isinstance(rec, TorsoReading):
                raise TypeError(f"unexpected record {type(rec).__name__}")
            if log is not None and time.monotonic() > next_log:
                next_log += 5.0
                st = mapper.stats()
                p = "-" if st.last_step_psnr is None else f"{st.last_step_psnr:.2f}"
                log(
                    f"stream {time.monotonic() - t0:6.1f} s  frames {st.frames}  keyframes {st.keyframes}  "
                    f"gaussians {st.gaussians}  steps {st.training_steps}  step psnr {p} dB  "
                    f"lost {sum(st.lost.values())}"
                )
        t_final = time.monotonic()  # the final frame has arrived
        stream_s = t_final - t0
        mapper.finish()
        if len(mapper.trainer.store) == 0:
            raise RuntimeError(f"the mapper made no keyframes ({mapper.stats().to_dict()})")
        eval_ids = spread_ids(list(mapper.trainer.store.keyframes), s.eval_views)
        curve = train_until(
            mapper.trainer, eval_ids, s.max_train_s, s.eval_every_s, s.target_psnr, stop_at_target=False,
            clock0=t_final, log=log, label="online",
        )  # fmt: skip
    finally:
        mapper.stop_training()
    return OnlineRun(mapper, truth, curve, eval_ids, stream_s)


def trajectory_errors(run: OnlineRun, camera: str) -> tuple[dict, Alignment | None]:
    """ATE / RPE (cm) of ``camera``'s final keyframe poses against the truth at their stamps."""
    poses = run.mapper.backend.camera_poses()
    stamps = run.mapper.keyframe_stamps()
    pairs = [
        (poses[k][camera], run.truth[stamps[k]].T_world_cam[camera])
        for k in sorted(poses)
        if stamps[k] in run.truth
    ]
    if len(pairs) < 3:
        return {"ate_cm": None, "ate_max_cm": None, "rpe_cm": None}, None
    est = np.array([p for p, _ in pairs])
    ref = np.array([r for _, r in pairs])
    err, _ = ate(est, ref)
    rpe_t, _ = rpe(est, ref)
    # Views are placed with the orientations too: a position-only fit leaves a straight trajectory's
    # roll free.
    align = pose_alignment(est, ref)
    return {"ate_cm": 100 * err.rmse, "ate_max_cm": 100 * err.max, "rpe_cm": 100 * rpe_t.rmse}, align


def to_map_frame(align: Alignment, T_world_cam: np.ndarray) -> np.ndarray:
    """A true camera pose (4, 4) in the map frame, through ``align`` (x_world = R x_map + t)."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = align.R, align.t
    return np.linalg.inv(T) @ T_world_cam


@torch.no_grad()
def render_psnr(trainer: Trainer, T_map_cam: np.ndarray, K: np.ndarray, rgb: np.ndarray, box=None) -> float:
    """PSNR of the map rendered at T_map_cam (4, 4) with K (3, 3) against rgb (H, W, 3) uint8, over the
    whole image or the inclusive pixel box (u0, v0, u1, v1)."""
    h, w = rgb.shape[:2]
    with trainer.lock:
        out = trainer.render(T_map_cam, K, w, h).features
    gt = torch.from_numpy(np.ascontiguousarray(rgb)).float() / 255.0
    if box is not None:
        u0, v0, u1, v1 = box
        out, gt = out[v0 : v1 + 1, u0 : u1 + 1], gt[v0 : v1 + 1, u0 : u1 + 1]
    return float(psnr(out, gt))


def _result(run: OnlineRun, traj: dict, offline: TrainCurve | None, psnr_novel: float | None) -> dict:
    st = run.mapper.stats()
    c = run.curve
    return {
        "psnr_train": c.points[-1][1],
        "psnr_novel": psnr_novel,
        "ate_cm": traj["ate_cm"],
        "rpe_cm": traj["rpe_cm"],
        "n_keyframes": st.keyframes,
        "n_gaussians": st.gaussians,
        "time_to_psnr20_s": c.time_to_target_s,
        "offline_time_to_psnr20_s": None if offline is None else offline.time_to_target_s,
        "tracking_fps": st.tracked / st.tracking_s if st.tracking_s > 0 else None,
        "train_it_per_s": c.steps / c.train_s if c.train_s > 0 else None,
        "ate_max_cm": traj["ate_max_cm"],
        "n_training_views": st.trainer_keyframes,
        "n_frames": st.frames,
        "training_steps": st.training_steps,
        "loop_closures": st.loop_closures,
        "bundle_adjustments": st.bundle_adjustments,
        "lost": st.lost,
        "rejected": st.rejected,
        "stream_s": run.stream_s,
        "psnr_curve": [[round(t, 1), round(p, 3)] for t, p in c.points],
        "offline_psnr_curve": None
        if offline is None
        else [[round(t, 1), round(p, 3)] for t, p in offline.points],
    }


# --- simulated scenes ------------------------------------------------------------------------------------


def eval_recon_scene(
    cfg: RobotConfig,
    scene_name: str,
    traversal: str | None,
    s: ReconSettings,
    *,
    capture_hz: float = 5.0,
    downscale: int = 2,
    max_duration_s: float | None = None,
    workdir: Path | None = None,
    log: Log | None = None,
) -> dict:
    """Map ``scene_name``'s traversal live and score it (see the module docstring)."""
    from sim.scene import load_scene

    scene = load_scene(scene_name)
    cameras = s.cameras or list(cfg.camera_names)
    with tempfile.TemporaryDirectory(prefix="legs-eval-") as tmp:
        work = Path(workdir or tmp)
        ended: list[str] = []
        records = scene_frames(
            cfg, scene=scene_name, traversal=traversal, capture_hz=capture_hz, downscale=downscale,
            max_duration_s=max_duration_s, with_truth=True, log=log, on_end=ended.append,
        )  # fmt: skip
        run = run_online(
            cfg, records, s, work / "online", cameras=s.cameras,
            truth_of=lambda r: r if isinstance(r, CaptureTruth) else None, log=log,
        )  # fmt: skip
        traj, align = trajectory_errors(run, cfg.mapping.tracking_camera)
        novel = seen = None
        if align is not None:
            novel, seen = _sim_views(cfg, scene, run, align, cameras, s, log)
        offline = offline_baseline(run.mapper.trainer, work / "offline", run.eval_ids, s, log)
    out = {"scene": scene.name, "traversal": traversal or scene.default_traversal, "cameras": cameras}
    out["traversal_end"] = ended[0] if ended else None
    out |= _result(run, traj, offline, novel)
    if seen is not None:
        out |= seen
    return out


def _sim_views(
    cfg: RobotConfig,
    scene,
    run: OnlineRun,
    align: Alignment,
    cameras: list[str],
    s: ReconSettings,
    log: Log | None,
) -> tuple[float | None, dict]:
    """psnr_novel and the objects-seen-well report, from renders of the true scene."""
    from sim.world import PoseInCollision, SimWorld

    trainer = run.mapper.trainer
    factor = cfg.mapping.image_downscale
    rng = np.random.default_rng(s.seed)
    truths = list(run.truth.values())
    with SimWorld(scene, cfg) as world:
        # Novel views: random poses near places the robot passed.
        values = []
        attempts = 0
        while len(values) < s.novel_views and attempts < 50 * max(s.novel_views, 1):
            attempts += 1
            g = truths[int(rng.integers(len(truths)))]
            r, a = NOVEL_RADIUS_M * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
            x, y = g.base_pose[0] + r * math.cos(a), g.base_pose[1] + r * math.sin(a)
            try:
                world.set_base_pose(x, y, rng.uniform(-math.pi, math.pi))
            except PoseInCollision:
                continue
            world.set_torso_height(rng.uniform(cfg.torso.min_height_m, cfg.torso.max_height_m))
            cam = cameras[int(rng.integers(len(cameras)))]
            c = cfg.camera(cam)
            o = world.render(cam, c.width // factor, c.height // factor, with_seg=False)
            K = c.intrinsics.matrix(1.0 / factor)
            values.append(render_psnr(trainer, to_map_frame(align, o.T_world_cam), K, o.rgb))
        novel = float(np.mean(values)) if values else None
        if log is not None:
            log(f"psnr_novel {novel} over {len(values)} views")
        # Objects seen well: true segmentation of every training view at its true pose.
        stamps = run.mapper.keyframe_stamps()
        pixels: dict[int, list[tuple[int, int, tuple]]] = {i: [] for i in range(len(scene.objects))}
        for kf, ids in run.mapper.trainer_keyframe_ids().items():
            g = run.truth.get(stamps[kf])
            if g is None:
                continue
            try:
                world.set_base_pose(*g.base_pose)
            except PoseInCollision:
                continue
            world.set_torso_height(g.torso_height)
            for cam, tid in ids.items():
                kfo = trainer.store.keyframes[tid]
                seg = world.render(cam, kfo.width, kfo.height).seg
                counts = np.bincount(seg.ravel() + 1, minlength=len(scene.objects) + 1)[1:]
                for i in np.nonzero(counts >= s.seen_min_pixels)[0]:
                    vs, us = np.nonzero(seg == i)
                    pixels[int(i)].append((int(counts[i]), tid, (us.min(), vs.min(), us.max(), vs.max())))
    objects = []
    for i, obj in enumerate(scene.objects):
        views = pixels[i]
        box_psnr = None
        if views:
            _, tid, box = max(views)
            kf = trainer.store.keyframes[tid]
            rgb, _ = trainer.store.images(tid)
            box_psnr = render_psnr(trainer, kf.T_world_cam, kf.K, rgb, box)
        well = len(views) >= s.seen_min_keyframes and box_psnr is not None and box_psnr >= s.seen_min_psnr
        objects.append({"name": obj.name, "views": len(views), "box_psnr": box_psnr, "seen_well": well})
    seen = {
        "objects_seen_well": sum(o["seen_well"] for o in objects),
        "objects_seen": sum(o["views"] >= s.seen_min_keyframes for o in objects),
        "n_objects": len(objects),
        "objects": objects,
    }
    return novel, seen


def recording_records(rec: Path, cfg: RobotConfig):
    """The records of a ``legs sim record`` folder: its bag, with a :class:`CaptureTruth` (from the
    separate ground-truth bag) before each capture that has one. The true torso height is not recorded;
    the torso driver's reading stands in for it (it tracks the true height within millimetres)."""
    from hardware.bag import PoseReading, read_bag

    poses: dict[float, dict[str, np.ndarray]] = {}
    for r in read_bag(rec / "ground_truth"):
        if isinstance(r, PoseReading):
            name = r.topic.strip("/").split("/")[1]  # /ground_truth/<camera>/pose or /ground_truth/base_link
            poses.setdefault(r.stamp, {})[name] = r.T
    for r in read_bag(rec / "bag"):
        if isinstance(r, RigFrames) and r.stamp in poses:
            p = poses[r.stamp]
            B = p["base_link"]
            base = (float(B[0, 3]), float(B[1, 3]), math.atan2(B[1, 0], B[0, 0]))
            cams = {n: T for n, T in p.items() if n in cfg.camera_names}
            yield CaptureTruth(r.stamp, cams, base, r.torso_height)
        yield r


def eval_recon_recording(
    cfg: RobotConfig, rec: Path, s: ReconSettings, *, workdir: Path | None = None, log: Log | None = None
) -> dict:
    """Like :func:`eval_recon_scene` on a ``legs sim record`` folder (bag + ground truth): the same input
    for every variant (BA or not, camera subsets), and no live robot to keep in time. ``cfg`` is the
    robot description under test (its cameras and extrinsics must match the recording's)."""
    import json

    from sim.scene import load_scene

    summary = json.loads((rec / "summary.json").read_text())
    scene = load_scene(summary["scene"])
    cameras = s.cameras or list(cfg.camera_names)
    with tempfile.TemporaryDirectory(prefix="legs-eval-") as tmp:
        work = Path(workdir or tmp)
        run = run_online(
            cfg, recording_records(rec, cfg), s, work / "online", cameras=s.cameras,
            truth_of=lambda r: r if isinstance(r, CaptureTruth) else None, log=log,
        )  # fmt: skip
        traj, align = trajectory_errors(run, cfg.mapping.tracking_camera)
        novel = seen = None
        if align is not None:
            novel, seen = _sim_views(cfg, scene, run, align, cameras, s, log)
        offline = offline_baseline(run.mapper.trainer, work / "offline", run.eval_ids, s, log)
    out = {"recording": str(rec), "scene": scene.name, "traversal": summary["traversal"], "cameras": cameras}
    out["traversal_end"] = summary["reason"]
    out |= _result(run, traj, offline, novel)
    if seen is not None:
        out |= seen
    return out


# --- 7-Scenes ----------------------------------------------------------------------------------------------

HOLDOUT_EVERY = 10  # every 10th frame (offset 5) is withheld from the mapper for psnr_novel


def eval_recon_7scenes(
    cfg: RobotConfig,
    root: Path,
    s: ReconSettings,
    *,
    frames: int | None = None,
    downscale: int = 2,
    workdir: Path | None = None,
    log: Log | None = None,
) -> dict:
    """Map a 7-Scenes sequence (at native / ``downscale``, the tracking camera only, no wheels) and score
    it against the reference poses."""
    seq = SevenScenesSequence(root, downscale=downscale)
    n = len(seq) if frames is None else min(frames, len(seq))
    if n < 3:
        raise ValueError(f"need at least 3 frames, got {n}")
    cam = cfg.mapping.tracking_camera
    held: list[int] = [i for i in range(n) if i % HOLDOUT_EVERY == HOLDOUT_EVERY // 2]

    def records():
        for i in range(n):
            if i in held:
                continue
            rig, T_ref = seq.rig_frames(i, cam)
            yield CaptureTruth(rig.stamp, {cam: T_ref}, (0.0, 0.0, 0.0), 0.0)
            yield rig

    with tempfile.TemporaryDirectory(prefix="legs-eval-") as tmp:
        work = Path(workdir or tmp)
        run = run_online(
            cfg, records(), s, work / "online", cameras=[cam],
            truth_of=lambda r: r if isinstance(r, CaptureTruth) else None, log=log,
        )  # fmt: skip
        traj, align = trajectory_errors(run, cam)
        novel = None
        if align is not None and held and s.novel_views > 0:
            trainer = run.mapper.trainer
            kf0 = next(iter(trainer.store.keyframes.values()))
            values = []
            for i in held[: s.novel_views]:
                f = seq[i]
                factor = max(1, f.rgb.shape[1] // kf0.width)  # the mapper's training downscale
                rgb, _, K = downscale_frame(f.rgb, f.depth, f.K, factor)
                values.append(render_psnr(trainer, to_map_frame(align, f.T_world_cam), K, rgb))
            novel = float(np.mean(values))
        offline = offline_baseline(run.mapper.trainer, work / "offline", run.eval_ids, s, log)
    return {"dataset": str(root), "frames": n, "held_out": len(held)} | _result(run, traj, offline, novel)
