"""The online mapper: glue from rig captures + wheel odometry to a trained, saveable splat map.

Per capture: the :class:`~mapping.tracking.Tracker` estimates T_world_base and every rig camera's
T_world_cam; on a tracker keyframe the capture goes to the :class:`~mapping.backend.backend.Backend`
(pose graph, loop closure, BA) and each selected camera's RGB-D image goes to the splat
:class:`~mapping.splat.trainer.Trainer` as one training keyframe. Every backend pose update is
forwarded to the trainer, mapped from (backend keyframe id, camera) to trainer keyframe id, so the
training views follow the optimized poses.

Training resolution: robot.yaml ``mapping.image_downscale`` is relative to each camera's native
``resolution``; frames that arrive already smaller (e.g. a bag recorded at native / 4) are reduced
only by what remains, ``max(1, round(frame_width * image_downscale / native_width))``. A ``downscale``
argument overrides this with a fixed factor applied to the frames as given.

Trainer backlog: a keyframe whose seeding (a render of the map) finds the trainer's lock busy waits
in its inbox, and the training thread seeds the backlog before its next step (see
:mod:`mapping.splat.trainer`). At most ``SEED_BACKLOG_RIGS`` captures' keyframes wait: with
``realtime`` (a live robot) a training view that arrives beyond that is tracked but not trained, so
the capture thread never waits (the next view is admitted once the backlog shrinks); without it (a
recording) :meth:`Mapper.add_frames` waits, so every training view trains.

Pose for other threads (navigation, the skill): :meth:`Mapper.base_pose` is the last tracked base pose,
corrected by the backend's latest optimization of the newest keyframe, composed with the wheel motion
since that frame; it is O(1) under a small lock. :meth:`Mapper.gaussians` copies the Gaussians under the
trainer's lock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from hardware.config import RobotConfig
from hardware.diff_drive import planar_pose
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping.backend.backend import Backend
from mapping.language.encoders import Encoder, load_encoder
from mapping.language.persistence import save_language
from mapping.language.trainer import LanguageTrainer
from mapping.map_io import save_map
from mapping.splat.model import GaussianSnapshot
from mapping.splat.trainer import Trainer, TrainerConfig, downscale_frame
from mapping.tracking import Tracker, TrackResult, ViewGate
from mapping.tracking_log import TrackRecord, write_tracking_csv

# Captures whose keyframes may wait to be seeded (see the module docstring). Seeding took 0.55-0.75 s per
# view at the 300k cap on a 2-core CPU in session 28 (50-70 ms since session 29), so a full backlog
# of three cameras' views held the training thread's lock ~7 s; an unbounded one (session 16: ~150
# views) held a verification query up for a minute.
SEED_BACKLOG_RIGS = 3


@dataclass(frozen=True)
class MapperEvent:
    """A tracked capture. ``backend_keyframe`` is None unless the tracker made it a keyframe;
    ``trainer_keyframes`` maps each camera added to the trainer to its trainer keyframe id (empty for
    a keyframe that is only a tracking reference, see ``Mapper._is_training_view``)."""

    track: TrackResult
    backend_keyframe: int | None
    trainer_keyframes: dict[str, int]


@dataclass
class MapperStats:
    """Counts so far: captures given, tracker-accepted captures, backend keyframes, trainer keyframes,
    Gaussians, training steps, loop closures (accepted, and rejected by the pose graph's gate), bundle
    adjustments, the tracker's lost / rejected reasons, new segments, relocalizations and wheel slips,
    seconds spent in tracking, the PSNR (dB) of the last training step (None before one), and the
    training views not trained because the trainer's seeding backlog was full (``realtime`` only)."""

    frames: int = 0
    tracked: int = 0
    keyframes: int = 0
    trainer_keyframes: int = 0
    gaussians: int = 0
    training_steps: int = 0
    loop_closures: int = 0
    rejected_loop_closures: int = 0
    bundle_adjustments: int = 0
    segments: int = 0
    relocalizations: int = 0
    wheel_slips: int = 0
    lost: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    tracking_s: float = 0.0
    last_step_psnr: float | None = None
    backlog_skipped: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


class Mapper:
    """Tracker + backend + splat trainer for one mapping session; trainer files live in ``workdir``.

    cameras: rig cameras whose keyframe images train the splat (default: every robot.yaml camera).
    downscale: fixed training downscale of the given frames (default: see the module docstring).
    bundle_adjustment: run the backend's periodic and final global BA (False: the --no-ba baseline).
    language: train the language field with the splat (:mod:`mapping.language.trainer`; its crop
    pyramids come from each keyframe's frame as given), with ``encoder`` (default: robot.yaml's).
    realtime: captures come from a live robot: never wait for the trainer's seeding backlog, skip
    training views instead (see the module docstring).
    """

    def __init__(
        self,
        cfg: RobotConfig,
        workdir: Path | str,
        *,
        cameras: list[str] | None = None,
        downscale: int | None = None,
        bundle_adjustment: bool = True,
        language: bool = True,
        encoder: Encoder | None = None,
        realtime: bool = False,
    ) -> None:
        names = list(cfg.camera_names) if cameras is None else list(cameras)
        unknown = [n for n in names if n not in cfg.camera_names]
        if unknown or not names:
            raise KeyError(f"Mapper cameras {unknown or names} are not robot.yaml cameras {cfg.camera_names}")
        if downscale is not None and downscale < 1:
            raise ValueError(f"Mapper downscale must be >= 1, got {downscale}")
        self.cfg = cfg
        self.cameras = names
        self.downscale = downscale
        self.realtime = realtime
        self._backlog_skipped = 0
        self.tracker = Tracker(cfg)
        self.backend = Backend(cfg, bundle_adjustment=bundle_adjustment)
        # The mapper downscales per camera itself (cameras differ in native size), so the trainer doesn't.
        self.trainer = Trainer(TrainerConfig.from_mapping(cfg.mapping, image_downscale=1), workdir)
        self._trainer_ids: dict[int, dict[str, int]] = {}  # backend keyframe -> camera -> trainer id
        self._latest: dict[int, dict[str, np.ndarray]] = {}  # the backend's last camera poses
        self._frames = 0
        self._tracking_s = 0.0
        self._stamps: dict[int, float] = {}  # backend keyframe -> capture stamp
        self._log: list[TrackRecord] = []  # the tracking log (mapping.tracking_log), under _log_lock
        self._log_lock = threading.Lock()
        # Tracking-camera views: which tracker keyframes train the splat, which of those embed crops.
        self._training_gate = ViewGate(cfg.mapping.keyframe)
        self._pyramid_gate = ViewGate(cfg.language.pyramid_keyframe)
        # base_pose() state, guarded by _pose_lock: last tracked T_world_base and its wheel pose, the
        # latest wheel pose, and the correction (optimized @ inv(tracked)) of the newest keyframe.
        self._pose_lock = threading.Lock()
        self._last_base: np.ndarray | None = None
        self._last_base_odom: np.ndarray | None = None
        self._odom: np.ndarray | None = None
        self._correction = np.eye(4)
        self.backend.on_poses_updated(self._on_poses_updated)
        self.language: LanguageTrainer | None = None
        if language:
            enc = encoder if encoder is not None else load_encoder(cfg.language)
            self.language = LanguageTrainer(cfg.language, enc, Path(workdir) / "language")
            self.language.attach(self.trainer)
        self.backend.graph.on_poses_updated(self._on_base_poses)

    def add_odometry(self, odo: Odometry) -> bool:
        """Pass a wheel reading to the tracker; False when it rejects it (counted in stats)."""
        if not self.tracker.add_odometry(odo):
            return False
        with self._pose_lock:
            self._odom = planar_pose(odo.x, odo.y, odo.yaw)
        return True

    def add_frames(self, rig: RigFrames) -> MapperEvent | None:
        """Track one capture; on a keyframe feed the backend and the trainer. None when rejected."""
        self._frames += 1
        T_odom_base = self.tracker.wheel_pose_at(rig.stamp)  # before track() prunes the buffer
        t0 = time.perf_counter()
        result = self.tracker.track(rig)
        self._tracking_s += time.perf_counter() - t0
        if result is None:
            return None
        with self._pose_lock:
            self._last_base, self._last_base_odom = result.T_world_base, T_odom_base
        if not result.keyframe.is_keyframe:
            self._append_log(TrackRecord.of(result, T_odom_base, None))
            return MapperEvent(result, None, {})
        self._stamps[self.backend.num_keyframes] = rig.stamp
        kf = self.backend.add_keyframe(result, rig, T_odom_base)
        self._append_log(TrackRecord.of(result, T_odom_base, kf))
        cam = self.tracker.camera
        view = (
            result.T_world_cam[cam],
            np.where(np.isfinite(rig.frames[cam].depth), rig.frames[cam].depth, 0.0),
            np.asarray(rig.frames[cam].K, float),
        )
        # The tracker makes extra keyframes as tracking references (retries, PnP, new segments: most
        # frames of a fast turn); training on each would add views faster than the trainer can seed
        # them without adding information.
        backlog = SEED_BACKLOG_RIGS * len(self.cameras)
        if self.realtime and self.trainer.pending_keyframes >= backlog:
            self._backlog_skipped += 1  # before the gate: the next view is compared with the last trained
            self._trainer_ids[kf] = {}
            return MapperEvent(result, kf, {})
        while not self.realtime and self.trainer.running and self.trainer.pending_keyframes >= backlog:
            time.sleep(0.005)
        if not self._training_gate.admit(*view):
            self._trainer_ids[kf] = {}
            return MapperEvent(result, kf, {})
        # A crop pyramid costs more CPU than a splat step (~0.2-0.4 s per view on 2 cores) and views a
        # keyframe step apart give nearly the same crops: embed only views the coarser policy passes.
        embed = self.language is not None and self._pyramid_gate.admit(*view)
        # The backend has already notified this keyframe's optimized poses (before the trainer had it).
        optimized = self._latest.get(kf, {})
        ids: dict[str, int] = {}
        for name in self.cameras:
            frame = rig.frames.get(name)
            if frame is None:
                continue  # a rig without this camera: nothing to train on
            rgb, depth, K = self._training_images(frame)
            T_world_cam = optimized.get(name, result.T_world_cam[name])
            ids[name] = self.trainer.add_keyframe(rgb, depth, K, T_world_cam)
            if embed:
                self.language.add_keyframe(ids[name], frame.rgb)
        self._trainer_ids[kf] = ids
        return MapperEvent(result, kf, ids)

    def _append_log(self, record: TrackRecord) -> None:
        with self._log_lock:
            self._log.append(record)

    def tracking_log(self) -> list[TrackRecord]:
        """Every tracked capture so far, oldest first (:mod:`mapping.tracking_log`)."""
        with self._log_lock:
            return list(self._log)

    def _training_images(self, frame: CameraFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb (h, w, 3) uint8, depth (h, w) float32 m with 0 for invalid, K (3, 3)) at training size."""
        factor = self.downscale
        if factor is None:
            native = self.cfg.camera(frame.camera).width
            factor = max(1, round(frame.rgb.shape[1] * self.cfg.mapping.image_downscale / native))
        depth = np.where(np.isfinite(frame.depth), frame.depth, 0.0).astype(np.float32)
        return downscale_frame(frame.rgb, depth, np.asarray(frame.K, float), factor)

    def _on_base_poses(self, poses: dict[int, np.ndarray]) -> None:
        """Pose-graph listener: the newest keyframe's correction from tracked to optimized pose."""
        if poses:
            k = max(poses)
            correction = poses[k] @ np.linalg.inv(self.backend.tracked_pose(k))
            with self._pose_lock:
                self._correction = correction

    def base_pose(self) -> np.ndarray | None:
        """Latest T_map_base (4, 4): the last tracked pose, corrected by the backend, composed with the
        wheel-odometry motion since that frame. None before the first tracked frame. Thread-safe."""
        with self._pose_lock:
            if self._last_base is None:
                return None
            T = self._correction @ self._last_base
            if self._odom is not None and self._last_base_odom is not None:
                T = T @ np.linalg.inv(self._last_base_odom) @ self._odom
            return T

    def gaussians(self) -> GaussianSnapshot:
        """A detached copy of the map's Gaussians, taken under the trainer's lock."""
        with self.trainer.lock:
            return self.trainer.model.snapshot()

    def finish(self) -> None:
        """End of the frame stream: a last global BA over every keyframe (unless disabled or no keyframe
        came after the last one), so the final keyframes get the same refinement as the earlier ones."""
        b = self.backend
        if b.bundle_adjustment and b.num_keyframes >= 2 and b.num_keyframes % b.ba_every != 0:
            b.run_bundle_adjustment()

    def keyframe_stamps(self) -> dict[int, float]:
        """Capture stamp (s) per backend keyframe id."""
        return dict(self._stamps)

    def _on_poses_updated(self, poses: dict[int, dict[str, np.ndarray]]) -> None:
        """Backend listener: T_world_cam (4, 4) per keyframe and camera -> the trainer's keyframes."""
        self._latest = poses
        update = {
            tid: poses[kf][name]
            for kf, ids in self._trainer_ids.items()
            if kf in poses
            for name, tid in ids.items()
        }
        if update:
            self.trainer.update_keyframe_poses(update)

    def start_training(self) -> None:
        """Train the splat on a background thread (idles until the first keyframe)."""
        self.trainer.start()

    def stop_training(self) -> None:
        """Stop background training; re-raises an error that ended it."""
        self.trainer.stop()

    def trainer_keyframe_ids(self) -> dict[int, dict[str, int]]:
        """Trainer keyframe id per backend keyframe id and camera."""
        return {kf: dict(ids) for kf, ids in self._trainer_ids.items()}

    def stats(self) -> MapperStats:
        t = self.tracker.stats
        return MapperStats(
            frames=self._frames,
            tracked=t.accepted,
            keyframes=len(self._trainer_ids),
            trainer_keyframes=len(self.trainer.store),
            gaussians=len(self.trainer.model),
            training_steps=self.trainer.step_count,
            loop_closures=len(self.backend.loop_closures),
            rejected_loop_closures=self.backend.graph.rejected_loop_closures,
            bundle_adjustments=len(self.backend.ba_results),
            segments=t.segments,
            relocalizations=t.relocalizations,
            wheel_slips=t.wheel_slips,
            lost=dict(t.lost),
            rejected=dict(t.rejected),
            tracking_s=self._tracking_s,
            last_step_psnr=None if self.trainer.last_result is None else self.trainer.last_result.psnr,
            backlog_skipped=self._backlog_skipped,
        )

    def save(self, path: Path | str) -> Path:
        """Save the splat map, the language field and the tracking log (``tracking.csv``) to folder
        ``path`` (:func:`mapping.map_io.save_map`; safe while training)."""
        extra = [self._write_tracking_log]
        if self.language is not None:
            extra.append(partial(save_language, self.language))
        return save_map(self.trainer, path, extra_writers=extra)

    def _write_tracking_log(self, folder: Path) -> None:
        loops = [(lc.match, lc.query) for lc in list(self.backend.loop_closures)]
        write_tracking_csv(self.tracking_log(), self.backend.poses(), loops, folder / "tracking.csv")
