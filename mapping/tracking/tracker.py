"""The tracker: RigFrames + wheel odometry + torso height in, T_world_base and every rig camera's
T_world_cam out, with keyframe decisions, counted input rejections and counted tracking losses.

Fusion with wheel odometry (base_link in ``odom``, planar):
- ``map`` is the ``odom`` frame: the first accepted frame is placed at the wheel pose of its stamp
  (identity where no odometry has arrived), so map and odom agree until VO corrects wheel drift.
- The tracking camera is tracked frame-to-keyframe with RGB-D VO; where that fails (cv2.Odometry
  converges only within ~5 deg), it is retried from the previous frame and the frame becomes a
  keyframe ("tracking_weak"); where that fails too (fast turns), ORB features of the keyframe and the
  frame are matched and the pose solved by PnP-RANSAC on the keyframe's depth, refined by ICP of the
  two depth maps (wide basin, ~10x slower; "tracking_pnp", also a keyframe). Each estimate is
  checked for depth consistency (inlier ratio), plausible size, and, where wheel odometry covers both
  stamps (interpolated, or extrapolated with the reading's v and omega), agreement with the wheel
  motion over the same interval. A frame none of that tracks is relocalized by PnP against the
  ``reloc_keyframes`` keyframes before the current one ("relocalized", a keyframe). cv2.Odometry
  takes no initial guess, so in the tracker the wheels act as a gate and a fallback; the backend
  weighs them against VO as between-factors.
- Where the wheels alone disagree with VO, the base may have slipped (touching furniture turns it
  without the wheels turning): VO is kept when PnP confirms it and the motion stays on the floor
  ("wheel_slip", a keyframe; the backend then adds no wheel factor for the step).
- When VO fails any check, the step is flagged lost (reason counted) and the wheel motion since the
  keyframe is used instead (the pose is held where there is no odometry); the frame then starts a new
  keyframe segment so tracking resumes from it rather than drifting silently.
- Other cameras follow from T_world_base and robot.yaml extrinsics at the frame's torso height.
"""

from __future__ import annotations

import threading
from bisect import bisect_left
from collections import Counter, deque
from dataclasses import dataclass, field
from operator import attrgetter

import cv2
import numpy as np

from hardware.config import RobotConfig
from hardware.diff_drive import planar_pose
from hardware.interfaces import CameraFrame, Odometry, RigFrames
from mapping.tracking.keyframes import KeyframeDecision, KeyframeSelector, estimate_overlap, rotation_deg
from mapping.tracking.rgbd_odometry import RgbdOdometry, VoFrame


@dataclass(frozen=True)
class TrackerSettings:
    """Loss and validation thresholds (tracker internals, not robot properties).

    min_valid_depth: fraction of valid depth pixels a tracking frame needs.
    min_inlier_ratio: depth-consistent fraction below which a VO estimate is rejected.
    max_step_translation_m / max_step_rotation_deg: largest plausible motion from the keyframe.
    wheel_max_translation_diff_m / wheel_max_rotation_diff_deg (+ wheel_relative_tolerance times the
    wheel motion itself): largest VO-vs-wheel disagreement since the keyframe.
    max_odometry_gap_s: wheel readings are extrapolated at most this far to a frame stamp.
    depth_tolerance_m: depth agreement for an inlier.
    pnp_features: ORB features per image for the PnP fallback; pnp_min_inliers: PnP inliers it needs.
    reloc_keyframes: earlier keyframes a lost frame is relocalized against.
    slip_*: wheel slip (see :meth:`Tracker._is_wheel_slip`): VO that disagrees with the wheels is
    still taken when its inlier ratio is at least slip_min_inlier_ratio, the PnP estimate (ORB
    features, independent of VO's photometric/depth alignment) agrees with it within
    slip_max_vision_diff_m / slip_max_vision_diff_deg, and the base motion they imply stays on the
    floor (height change <= slip_max_z_m, tilt <= slip_max_tilt_deg).
    """

    min_valid_depth: float = 0.2
    min_inlier_ratio: float = 0.85
    max_step_translation_m: float = 0.5
    max_step_rotation_deg: float = 30.0
    wheel_max_translation_diff_m: float = 0.02
    wheel_max_rotation_diff_deg: float = 2.0
    wheel_relative_tolerance: float = 0.2
    max_odometry_gap_s: float = 0.4
    depth_tolerance_m: float = 0.03
    pnp_features: int = 800
    pnp_min_inliers: int = 30
    reloc_keyframes: int = 5
    slip_min_inlier_ratio: float = 0.95
    slip_max_vision_diff_m: float = 0.03
    slip_max_vision_diff_deg: float = 1.5
    slip_max_z_m: float = 0.02
    slip_max_tilt_deg: float = 1.0


@dataclass(frozen=True)
class TrackResult:
    """Output for one accepted frame. Poses are 4x4 X-to-world: T_world_base (base_link),
    T_world_cam[name] (each rig camera's optical frame). source: "init", "vo" or "wheel"/"hold"
    (fallbacks when VO was lost, ``loss_reason`` says why)."""

    stamp: float
    T_world_base: np.ndarray
    T_world_cam: dict[str, np.ndarray]
    keyframe: KeyframeDecision
    segment: int
    source: str
    loss_reason: str | None
    inlier_ratio: float


@dataclass
class TrackerStats:
    accepted: int = 0
    keyframes: int = 0
    segments: int = 0
    keyframe_retries: int = 0
    pnp_recoveries: int = 0
    relocalizations: int = 0
    wheel_slips: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    lost: Counter[str] = field(default_factory=Counter)


@dataclass
class _Keyframe:
    stamp: float
    frame: VoFrame
    T_world_cam: np.ndarray
    torso_height: float
    T_odom_base: np.ndarray | None
    rgb: np.ndarray
    features: object | None = None  # ORB features for the PnP fallback, computed when first needed


_DISAGREES = "disagrees_with_wheel_odometry"
_MAX_ODOMETRY = 8192  # buffered wheel readings (minutes at the feed rate)
_STAMP = attrgetter("stamp")


class Tracker:
    """Tracks the rig's ``mapping.tracking_camera``; see the module docstring for the fusion."""

    def __init__(self, cfg: RobotConfig, settings: TrackerSettings | None = None) -> None:
        self.cfg = cfg
        self.settings = settings or TrackerSettings()
        # Imported here: mapping.backend imports this module (TrackResult).
        from mapping.backend import loop_closure

        self._lc = loop_closure
        s = self.settings
        self._pnp_settings = loop_closure.LoopClosureSettings(
            n_features=s.pnp_features, min_inliers=s.pnp_min_inliers
        )
        self._orb = cv2.ORB_create(s.pnp_features)
        self.camera = cfg.mapping.tracking_camera
        self.selector = KeyframeSelector(cfg.mapping.keyframe)
        self.stats = TrackerStats()
        self._odo: list[Odometry] = []
        self._odo_lock = threading.Lock()  # wheel readings may come from another thread than frames
        self._vo: RgbdOdometry | None = None
        self._shape: tuple[int, int] | None = None
        self._K: np.ndarray | None = None
        self._kf: _Keyframe | None = None
        self._last_stamp: float | None = None
        self._prev: _Keyframe | None = None  # the last accepted frame
        self._recent: deque[_Keyframe] = deque(maxlen=self.settings.reloc_keyframes + 1)

    # --- wheel odometry -------------------------------------------------------------------------
    def add_odometry(self, odo: Odometry) -> bool:
        """Buffer a wheel reading; non-finite values or a stamp not after the last are rejected."""
        vals = (odo.stamp, odo.x, odo.y, odo.yaw, odo.v, odo.omega)
        if not all(np.isfinite(v) for v in vals):
            return self._reject("odometry_non_finite")
        with self._odo_lock:
            if self._odo and odo.stamp <= self._odo[-1].stamp:
                return self._reject("odometry_stamp_not_increasing")
            self._odo.append(odo)
            del self._odo[:-_MAX_ODOMETRY]  # a robot standing still makes no keyframe to prune at
        return True

    def wheel_pose_at(self, stamp: float) -> np.ndarray | None:
        """T_odom_base (4, 4) at ``stamp``: interpolated between the buffered readings around it, or
        extrapolated with the nearest reading's (v, omega) up to ``max_odometry_gap_s`` beyond them
        (wheel readings may arrive slower than, and before, the frames). None when not covered."""
        with self._odo_lock:  # the two readings around the stamp (no copy of the buffer)
            i = bisect_left(self._odo, stamp, key=_STAMP)
            a = self._odo[i - 1] if i > 0 else None
            b = self._odo[i] if i < len(self._odo) else None
        if a is None and b is None:
            return None
        gap = self.settings.max_odometry_gap_s
        if a is not None and b is not None:
            if b.stamp - a.stamp > 2 * gap:
                return None
            w = (stamp - a.stamp) / (b.stamp - a.stamp)
            dyaw = np.arctan2(np.sin(b.yaw - a.yaw), np.cos(b.yaw - a.yaw))
            return planar_pose(a.x + w * (b.x - a.x), a.y + w * (b.y - a.y), a.yaw + w * dyaw)
        o = b if a is None else a
        dt = stamp - o.stamp
        if abs(dt) > gap:
            return None
        heading = o.yaw + 0.5 * o.omega * dt  # midpoint rule for a constant-(v, omega) arc
        return planar_pose(
            o.x + o.v * dt * np.cos(heading), o.y + o.v * dt * np.sin(heading), o.yaw + o.omega * dt
        )

    def _prune_odometry(self) -> None:
        """Drop readings no frame can need any more: those before the keyframe's (the oldest
        reference) stamp, keeping one earlier reading to interpolate from."""
        assert self._kf is not None
        with self._odo_lock:
            keep_from = max(bisect_left(self._odo, self._kf.stamp, key=_STAMP) - 1, 0)
            del self._odo[:keep_from]

    # --- frames ---------------------------------------------------------------------------------
    def _reject(self, reason: str) -> bool:
        self.stats.rejected[reason] += 1
        return False

    def _validate(self, rig: RigFrames) -> str | None:
        """The rejection reason for ``rig``, or None when it is usable."""
        if not np.isfinite(rig.stamp):
            return "stamp_non_finite"
        if self._last_stamp is not None and rig.stamp <= self._last_stamp:
            return "stamp_not_increasing"
        if not np.isfinite(rig.torso_height):
            return "torso_height_non_finite"
        cam: CameraFrame | None = rig.frames.get(self.camera)
        if cam is None:
            return "tracking_camera_missing"
        if cam.depth is None or cam.depth.ndim != 2 or cam.rgb is None:
            return "depth_missing"
        if cam.rgb.ndim != 3 or cam.rgb.shape[2] != 3 or cam.rgb.dtype != np.uint8:
            return "rgb_not_hxwx3_uint8"
        if cam.rgb.shape[:2] != cam.depth.shape or (self._shape and cam.depth.shape != self._shape):
            return "image_size_mismatch"
        K = np.asarray(cam.K, float)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
            return "intrinsics_invalid"
        if self._K is not None and not np.allclose(K, self._K):
            return "intrinsics_changed"
        depth = cam.depth
        valid = np.isfinite(depth) & (depth > 0)
        if valid.mean() < self.settings.min_valid_depth:
            return "too_little_valid_depth"
        return None

    def T_world_cams(self, T_world_base: np.ndarray, torso_height: float) -> dict[str, np.ndarray]:
        """Every rig camera's T_world_cam (4, 4) for a base pose and torso height."""
        return {n: T_world_base @ self.cfg.T_base_cam(n, torso_height) for n in self.cfg.camera_names}

    def track(self, rig: RigFrames) -> TrackResult | None:
        """Track one rig capture; returns None (and counts the reason) when the input is rejected."""
        reason = self._validate(rig)
        if reason is not None:
            self._reject(reason)
            return None
        cam = rig.frames[self.camera]
        depth = np.where(np.isfinite(cam.depth), cam.depth, 0.0).astype(np.float32)
        if self._vo is None:
            c = self.cfg.camera(self.camera)
            self._vo = RgbdOdometry(cam.K, c.depth.min_m, c.depth.max_m, self.settings.depth_tolerance_m)
            self._shape, self._K = depth.shape, np.asarray(cam.K, float)
        frame = self._vo.prepare(cam.rgb, depth)
        h = float(rig.torso_height)
        T_base_cam = self.cfg.T_base_cam(self.camera, h)
        T_odom_base = self.wheel_pose_at(rig.stamp)

        loss: str | None = None
        inliers = 1.0
        if self._kf is None:
            T_world_base = T_odom_base if T_odom_base is not None else np.eye(4)
            T_world_cam, source = T_world_base @ T_base_cam, "init"
            decision = KeyframeDecision(True, "first", 0.0, 0.0, 0.0)
        else:
            kf = self._kf
            T_kf_cam_wheel = None  # wheel motion since the keyframe, in the keyframe's optical frame
            if T_odom_base is not None and kf.T_odom_base is not None:
                T_kf_base = np.linalg.inv(kf.T_odom_base) @ T_odom_base
                T_kf_cam_wheel = np.linalg.inv(self.cfg.T_base_cam(self.camera, kf.torso_height)) @ (
                    T_kf_base @ T_base_cam
                )
            T_kf_cam, loss, inliers, overlap = self._estimate(kf.frame, np.eye(4), frame, T_kf_cam_wheel)
            source, reason = "vo", None
            # VO that only the wheels disagree with: a wheel slip, if PnP confirms it (below).
            slip = (T_kf_cam, inliers) if loss == _DISAGREES else None
            prev = self._prev
            if loss is not None and prev is not None and prev.frame is not kf.frame:
                # Beyond cv2.Odometry's basin from the keyframe (~5 deg): track from the previous frame
                # and make this frame the keyframe, so the next frames track from it.
                self.stats.keyframe_retries += 1
                T_kf_prev = np.linalg.inv(kf.T_world_cam) @ prev.T_world_cam
                T_kf_cam2, loss2, inliers2, _ = self._estimate(prev.frame, T_kf_prev, frame, T_kf_cam_wheel)
                if loss2 is None:
                    T_kf_cam, loss, inliers, reason = T_kf_cam2, None, inliers2, "tracking_weak"
                elif loss2 == _DISAGREES and slip is None:
                    slip = (T_kf_cam2, inliers2)
            if loss is not None:
                T_kf_cam3, loss3, inliers3, overlap3 = self._estimate_pnp(kf, cam.rgb, frame, T_kf_cam_wheel)
                if loss3 is None:
                    self.stats.pnp_recoveries += 1
                    T_kf_cam, loss, inliers, reason = T_kf_cam3, None, inliers3, "tracking_pnp"
                elif (
                    loss3 == _DISAGREES
                    and slip is not None
                    and self._is_wheel_slip(*slip, T_kf_cam3, kf.torso_height, T_base_cam)
                ):
                    self.stats.wheel_slips += 1
                    (T_kf_cam, inliers), loss, reason = slip, None, "wheel_slip"
            for old in reversed(self._recent if loss is not None else []):
                if old is kf:
                    continue
                T_old_cam, loss4, inliers4, _ = self._estimate_pnp(old, cam.rgb, frame, None)
                if T_old_cam is None or loss4 is not None:
                    continue
                T_kf_cam4 = np.linalg.inv(kf.T_world_cam) @ old.T_world_cam @ T_old_cam
                if self._loss_reason(False, inliers4, T_kf_cam4, T_kf_cam_wheel) is None:
                    self.stats.relocalizations += 1
                    T_kf_cam, loss, inliers, reason = T_kf_cam4, None, inliers4, "relocalized"
                    break
            if loss is not None:
                if T_kf_cam_wheel is not None:
                    T_kf_cam, source = T_kf_cam_wheel, "wheel"
                else:
                    assert prev is not None  # a keyframe exists, so a previous frame does
                    T_kf_cam, source = np.linalg.inv(kf.T_world_cam) @ prev.T_world_cam, "hold"
                self.stats.lost[loss] += 1
                self.stats.segments += 1
                reason = "new_segment"
            T_world_cam = kf.T_world_cam @ T_kf_cam
            if reason is None:
                decision = self.selector.decide(T_kf_cam, overlap)
            else:
                decision = KeyframeDecision(
                    True,
                    reason,
                    float(np.linalg.norm(T_kf_cam[:3, 3])),
                    rotation_deg(T_kf_cam[:3, :3]),
                    estimate_overlap(kf.frame.depth, kf.frame.K, np.linalg.inv(T_kf_cam)),
                )
            T_world_base = T_world_cam @ np.linalg.inv(T_base_cam)

        current = _Keyframe(rig.stamp, frame, T_world_cam, h, T_odom_base, cam.rgb)
        if decision.is_keyframe:
            self._kf = current
            self._recent.append(current)
            self.stats.keyframes += 1
        self._last_stamp = rig.stamp
        self._prev = current
        self.stats.accepted += 1
        self._prune_odometry()
        return TrackResult(
            stamp=rig.stamp,
            T_world_base=T_world_base,
            T_world_cam=self.T_world_cams(T_world_base, h),
            keyframe=decision,
            segment=self.stats.segments,
            source=source,
            loss_reason=loss,
            inlier_ratio=inliers,
        )

    def _estimate(
        self, src: VoFrame, T_kf_src: np.ndarray, frame: VoFrame, T_kf_cam_wheel: np.ndarray | None
    ) -> tuple[np.ndarray | None, str | None, float, float]:
        """VO from ``src`` (at ``T_kf_src`` in the keyframe's optical frame) to ``frame``: returns
        (T_kf_cam or None, loss reason or None, inlier ratio, overlap of src with frame)."""
        assert self._vo is not None
        est = self._vo.estimate(src, frame)
        T_kf_cam = None if est.T_dst_src is None else T_kf_src @ np.linalg.inv(est.T_dst_src)
        loss = self._loss_reason(est.T_dst_src is None, est.inlier_ratio, T_kf_cam, T_kf_cam_wheel)
        return T_kf_cam, loss, est.inlier_ratio, est.overlap

    def _estimate_pnp(
        self, kf: _Keyframe, rgb: np.ndarray, frame: VoFrame, T_kf_cam_wheel: np.ndarray | None
    ) -> tuple[np.ndarray | None, str | None, float, float]:
        """ORB + PnP-RANSAC (ICP-refined) from keyframe ``kf`` to the current ``frame`` (rgb (H, W, 3));
        same outputs and checks as :meth:`_estimate`."""
        assert self._vo is not None
        lc, ps = self._lc, self._pnp_settings
        if kf.features is None:
            kf.features = lc.extract_features(self._orb, kf.rgb, kf.frame.depth, kf.frame.K, ps)
        cur = lc.extract_features(self._orb, rgb, frame.depth, frame.K, ps)
        v = lc.verify(kf.features, cur, ps)
        if v is None:
            return None, "vo_failed", 0.0, 0.0
        inliers, overlap = self._vo.consistency(kf.frame, frame, np.linalg.inv(v.T_a_b))
        return v.T_a_b, self._loss_reason(False, inliers, v.T_a_b, T_kf_cam_wheel), inliers, overlap

    def _loss_reason(
        self, failed: bool, inliers: float, T_kf_cam: np.ndarray | None, T_kf_cam_wheel: np.ndarray | None
    ) -> str | None:
        s = self.settings
        if failed or T_kf_cam is None:
            return "vo_failed"
        if inliers < s.min_inlier_ratio:
            return "too_few_inliers"
        if (
            np.linalg.norm(T_kf_cam[:3, 3]) > s.max_step_translation_m
            or rotation_deg(T_kf_cam[:3, :3]) > s.max_step_rotation_deg
        ):
            return "implausible_motion"
        if T_kf_cam_wheel is not None:
            D = np.linalg.inv(T_kf_cam_wheel) @ T_kf_cam
            t_wheel = np.linalg.norm(T_kf_cam_wheel[:3, 3])
            r_wheel = rotation_deg(T_kf_cam_wheel[:3, :3])
            if np.linalg.norm(
                D[:3, 3]
            ) > s.wheel_max_translation_diff_m + s.wheel_relative_tolerance * t_wheel or (
                rotation_deg(D[:3, :3]) > s.wheel_max_rotation_diff_deg + s.wheel_relative_tolerance * r_wheel
            ):
                return _DISAGREES
        return None

    def _is_wheel_slip(
        self,
        T_kf_cam_vo: np.ndarray,
        vo_inliers: float,
        T_kf_cam_pnp: np.ndarray,
        kf_torso_height: float,
        T_base_cam: np.ndarray,
    ) -> bool:
        """Is a VO estimate T_kf_cam (4, 4; the frame's optical frame in the keyframe's) that only the
        wheel odometry disagrees with a wheel slip, so vision should win? The base touching furniture
        turns or pushes it without the wheels turning (a dining chair turned the base 15 degrees;
        the wheels said 0.2) and wheels spin against an obstacle. Yes when VO is nearly all inliers,
        the PnP estimate (ORB features: independent of VO) agrees with it, and the base motion both
        imply stays on the floor; a vision error, such as a camera moved by a torso whose reading lags,
        moves the base off the floor and leaves the wheels in charge."""
        s = self.settings
        if vo_inliers < s.slip_min_inlier_ratio:
            return False
        D = np.linalg.inv(T_kf_cam_pnp) @ T_kf_cam_vo
        apart_m, apart_deg = np.linalg.norm(D[:3, 3]), rotation_deg(D[:3, :3])
        if apart_m > s.slip_max_vision_diff_m or apart_deg > s.slip_max_vision_diff_deg:
            return False
        T_kf_base_cam = self.cfg.T_base_cam(self.camera, kf_torso_height)
        T_kf_base = T_kf_base_cam @ T_kf_cam_vo @ np.linalg.inv(T_base_cam)
        tilt = np.degrees(np.arccos(np.clip(T_kf_base[2, 2], -1.0, 1.0)))
        return abs(T_kf_base[2, 3]) <= s.slip_max_z_m and tilt <= s.slip_max_tilt_deg
