"""The mapping backend: tracker keyframes in, optimized keyframe poses (and their rig cameras) out.

Per keyframe: a pose variable seeded from the previous optimized pose and the tracker's step, the
tracker's step as an odometry factor (its source and inlier ratio set the noise), a separate wheel
factor where wheel poses are given and the step was visual, an iSAM2 update, then the tracking
camera's verified loop closures that pass the pose graph's gate (and another update), and every
``cfg.mapping.ba_every_n_keyframes`` keyframes a global bundle adjustment whose poses replace the
estimate. Listeners get every keyframe's T_world_base and T_world_cam per rig camera.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import gtsam
import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import RigFrames
from mapping.backend.bundle_adjustment import (
    BundleAdjustmentResult,
    BundleAdjustmentSettings,
    WorkerDied,
    global_bundle_adjustment,
)
from mapping.backend.loop_closure import LoopClosure, LoopClosureDetector, LoopClosureSettings
from mapping.backend.pose_graph import OdometryNoise, PoseGraph
from mapping.tracking import TrackResult

_log = logging.getLogger(__name__)

CameraListener = Callable[[dict[int, dict[str, np.ndarray]]], None]


def to_base_frame(
    lc: LoopClosure, T_base_cam_match: np.ndarray, T_base_cam_query: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A camera-frame loop closure as (T_match_query between base poses (4, 4), covariance (6, 6)).

    T_bm_bq = A T_cm_cq B with A = T_base_cam_match, B = T_cam_base_query; a right perturbation xi of
    T_cm_cq becomes Ad(B^-1) xi on T_bm_bq, so the covariance is carried by that adjoint."""
    T = T_base_cam_match @ lc.T_match_query @ np.linalg.inv(T_base_cam_query)
    Ad = gtsam.Pose3(gtsam.Rot3(T_base_cam_query[:3, :3]), T_base_cam_query[:3, 3]).AdjointMap()
    return T, Ad @ lc.covariance @ Ad.T


@dataclass(frozen=True)
class _KeyframeInfo:
    T_world_base_tracked: np.ndarray
    T_odom_base: np.ndarray | None
    torso_height: float


class Backend:
    """Pose graph + loop closure + periodic global BA for the tracker's keyframes."""

    def __init__(
        self,
        cfg: RobotConfig,
        noise: OdometryNoise | None = None,
        loop_settings: LoopClosureSettings | None = None,
        ba_settings: BundleAdjustmentSettings | None = None,
        ba_every_n_keyframes: int | None = None,
        bundle_adjustment: bool = True,
    ) -> None:
        """``bundle_adjustment=False`` leaves out the periodic global BA (the pose graph and loop
        closures still run): the ``--no-ba`` baseline of the evaluation."""
        self.cfg = cfg
        self.bundle_adjustment = bundle_adjustment
        self.camera = cfg.mapping.tracking_camera
        self.graph = PoseGraph(noise)
        self.loops = LoopClosureDetector(loop_settings)
        self.ba_settings = ba_settings or BundleAdjustmentSettings()
        self.ba_every = ba_every_n_keyframes or cfg.mapping.ba_every_n_keyframes
        if self.ba_every < 1:
            raise ValueError(f"ba_every_n_keyframes must be >= 1, got {self.ba_every}")
        self.loop_closures: list[LoopClosure] = []
        self.ba_results: list[BundleAdjustmentResult] = []
        self.ba_failures: list[str] = []  # periodic BAs lost to a dead worker (the map went on without)
        self._kf: dict[int, _KeyframeInfo] = {}
        self._T_base_cam: dict[int, np.ndarray] = {}
        self._camera_listeners: list[CameraListener] = []
        self.graph.on_poses_updated(self._notify_cameras)

    def add_keyframe(self, result: TrackResult, rig: RigFrames, T_odom_base: np.ndarray | None = None) -> int:
        """Add a tracker keyframe (``result.keyframe.is_keyframe``) with its rig capture and, optionally,
        the wheel pose T_odom_base (4, 4) at its stamp. Returns the keyframe id (0, 1, ...)."""
        if not result.keyframe.is_keyframe:
            raise ValueError("Backend.add_keyframe got a frame the tracker did not make a keyframe")
        cam = rig.frames.get(self.camera)
        if cam is None or cam.depth is None:
            raise KeyError(f"rig capture lacks the tracking camera {self.camera!r} with depth")
        kf = len(self._kf)
        h = float(rig.torso_height)
        T_base_cam = self.cfg.T_base_cam(self.camera, h)
        if kf == 0:
            self.graph.add_keyframe(kf, result.T_world_base)
        else:
            prev = self._kf[kf - 1]
            step = np.linalg.inv(prev.T_world_base_tracked) @ result.T_world_base
            self.graph.add_keyframe(kf, self.graph.pose(kf - 1) @ step)
            self.graph.add_odometry(kf - 1, kf, step, result.source, result.inlier_ratio)
            slipped = result.keyframe.reason == "wheel_slip"  # the wheels were wrong over this step
            wheels = T_odom_base is not None and prev.T_odom_base is not None
            if result.source == "vo" and not slipped and wheels:
                wheel = np.linalg.inv(prev.T_odom_base) @ T_odom_base
                self.graph.add_odometry(kf - 1, kf, wheel, "wheel")
        self._kf[kf] = _KeyframeInfo(result.T_world_base, T_odom_base, h)
        self._T_base_cam[kf] = T_base_cam
        depth = np.where(np.isfinite(cam.depth), cam.depth, 0.0).astype(np.float32)
        self.graph.update()
        accepted = []
        for lc in self.loops.add_keyframe(kf, cam.rgb, depth, cam.K):
            T, cov = to_base_frame(lc, self._T_base_cam[lc.match], T_base_cam)
            if self.graph.add_loop_closure(lc.match, lc.query, T, cov):
                accepted.append(lc)
        if accepted:
            self.graph.update(extra_iterations=2)
        self.loop_closures.extend(accepted)
        if self.bundle_adjustment and (kf + 1) % self.ba_every == 0:
            try:
                self.run_bundle_adjustment()
            except WorkerDied as exc:  # mapping goes on with the pose graph's estimate; the next BA retries
                self.ba_failures.append(f"keyframe {kf}: {exc}")
                _log.warning("global BA at keyframe %d skipped: %s", kf, exc)
        return kf

    @property
    def num_keyframes(self) -> int:
        return len(self._kf)

    def tracked_pose(self, kf: int) -> np.ndarray:
        """The tracker's T_world_base (4, 4) of keyframe ``kf`` (before any optimization)."""
        return self._kf[kf].T_world_base_tracked.copy()

    def run_bundle_adjustment(self) -> BundleAdjustmentResult:
        """Global BA over every keyframe so far; its poses replace the pose graph's estimate."""
        res = global_bundle_adjustment(self.graph, self.loops.features, self._T_base_cam, self.ba_settings)
        self.ba_results.append(res)
        return res

    def poses(self) -> dict[int, np.ndarray]:
        """Optimized T_world_base (4, 4) per keyframe id."""
        return self.graph.poses()

    def camera_poses(self, poses: dict[int, np.ndarray] | None = None) -> dict[int, dict[str, np.ndarray]]:
        """T_world_cam (4, 4) of every rig camera of every keyframe (at its torso height)."""
        poses = self.graph.poses() if poses is None else poses
        return {
            k: {n: T @ self.cfg.T_base_cam(n, self._kf[k].torso_height) for n in self.cfg.camera_names}
            for k, T in poses.items()
        }

    def on_poses_updated(self, listener: CameraListener) -> None:
        """Register ``listener(dict[kf_id, dict[camera, T_world_cam (4, 4)]])``, called after every
        pose-graph update and BA (for the splat's training cameras); base poses come from
        ``graph.on_poses_updated``."""
        self._camera_listeners.append(listener)

    def _notify_cameras(self, poses: dict[int, np.ndarray]) -> None:
        if self._camera_listeners:
            cams = self.camera_poses(poses)
            for listener in self._camera_listeners:
                listener(cams)
