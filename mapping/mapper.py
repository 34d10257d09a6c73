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
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping.backend.backend import Backend
from mapping.map_io import save_map
from mapping.splat.trainer import Trainer, TrainerConfig, downscale_frame
from mapping.tracking import Tracker, TrackResult


@dataclass(frozen=True)
class MapperEvent:
    """A tracked capture. ``backend_keyframe`` is None unless the tracker made it a keyframe;
    ``trainer_keyframes`` maps each camera added to the trainer to its trainer keyframe id."""

    track: TrackResult
    backend_keyframe: int | None
    trainer_keyframes: dict[str, int]


@dataclass
class MapperStats:
    """Counts so far: captures given, tracker-accepted captures, backend keyframes, trainer keyframes,
    Gaussians, training steps, loop closures, and the tracker's lost / rejected reasons."""

    frames: int = 0
    tracked: int = 0
    keyframes: int = 0
    trainer_keyframes: int = 0
    gaussians: int = 0
    training_steps: int = 0
    loop_closures: int = 0
    lost: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


class Mapper:
    """Tracker + backend + splat trainer for one mapping session; trainer files live in ``workdir``.

    cameras: rig cameras whose keyframe images train the splat (default: every robot.yaml camera).
    downscale: fixed training downscale of the given frames (default: see the module docstring).
    """

    def __init__(
        self,
        cfg: RobotConfig,
        workdir: Path | str,
        *,
        cameras: list[str] | None = None,
        downscale: int | None = None,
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
        self.tracker = Tracker(cfg)
        self.backend = Backend(cfg)
        # The mapper downscales per camera itself (cameras differ in native size), so the trainer doesn't.
        self.trainer = Trainer(TrainerConfig.from_mapping(cfg.mapping, image_downscale=1), workdir)
        self._trainer_ids: dict[int, dict[str, int]] = {}  # backend keyframe -> camera -> trainer id
        self._latest: dict[int, dict[str, np.ndarray]] = {}  # the backend's last camera poses
        self._frames = 0
        self.backend.on_poses_updated(self._on_poses_updated)

    def add_odometry(self, odo: Odometry) -> bool:
        """Pass a wheel reading to the tracker; False when it rejects it (counted in stats)."""
        return self.tracker.add_odometry(odo)

    def add_frames(self, rig: RigFrames) -> MapperEvent | None:
        """Track one capture; on a keyframe feed the backend and the trainer. None when rejected."""
        self._frames += 1
        T_odom_base = self.tracker.wheel_pose_at(rig.stamp)  # before track() prunes the buffer
        result = self.tracker.track(rig)
        if result is None:
            return None
        if not result.keyframe.is_keyframe:
            return MapperEvent(result, None, {})
        kf = self.backend.add_keyframe(result, rig, T_odom_base)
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
        self._trainer_ids[kf] = ids
        return MapperEvent(result, kf, ids)

    def _training_images(self, frame: CameraFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb (h, w, 3) uint8, depth (h, w) float32 m with 0 for invalid, K (3, 3)) at training size."""
        factor = self.downscale
        if factor is None:
            native = self.cfg.camera(frame.camera).width
            factor = max(1, round(frame.rgb.shape[1] * self.cfg.mapping.image_downscale / native))
        depth = np.where(np.isfinite(frame.depth), frame.depth, 0.0).astype(np.float32)
        return downscale_frame(frame.rgb, depth, np.asarray(frame.K, float), factor)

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
            lost=dict(t.lost),
            rejected=dict(t.rejected),
        )

    def save(self, path: Path | str) -> Path:
        """Save the splat map to folder ``path`` (:func:`mapping.map_io.save_map`; safe while training)."""
        return save_map(self.trainer, path)
