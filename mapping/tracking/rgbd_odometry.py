"""Frame-to-keyframe RGB-D visual odometry with OpenCV 5's ``cv2.Odometry`` (RGB_DEPTH: photometric
plus ICP terms), and a depth-consistency check that says whether an estimate can be trusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mapping.tracking.keyframes import reproject_depth


@dataclass(frozen=True)
class VoFrame:
    """A frame prepared for odometry: depth (H, W) float32 m, K (3, 3), and OpenCV's pyramids."""

    depth: np.ndarray
    K: np.ndarray
    cv_frame: cv2.OdometryFrame


@dataclass(frozen=True)
class VoEstimate:
    """T_dst_src (4, 4): source optical frame to destination optical frame (None when the solver
    failed); inlier_ratio: fraction of reprojected source depth that agrees with the destination depth;
    overlap: fraction of valid source depth that lands in the destination view."""

    T_dst_src: np.ndarray | None
    inlier_ratio: float
    overlap: float


class RgbdOdometry:
    """RGB-D odometry for one camera with intrinsics ``K`` (3, 3) and depth range [min_depth, max_depth] m."""

    def __init__(
        self, K: np.ndarray, min_depth: float, max_depth: float, depth_tolerance_m: float = 0.03
    ) -> None:
        settings = cv2.OdometrySettings()
        settings.setCameraMatrix(np.asarray(K, np.float32))
        settings.setMinDepth(float(min_depth))
        settings.setMaxDepth(float(max_depth))
        self.K = np.asarray(K, float)
        self.depth_tolerance_m = depth_tolerance_m
        self._odo = cv2.Odometry(cv2.OdometryType_RGB_DEPTH, settings, cv2.OdometryAlgoType_COMMON)

    def prepare(self, rgb: np.ndarray, depth: np.ndarray) -> VoFrame:
        """Prepare rgb (H, W, 3) uint8 RGB and depth (H, W) float32 m (0 = invalid)."""
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        depth = np.ascontiguousarray(depth, np.float32)
        frame = cv2.OdometryFrame(depth, gray)
        self._odo.prepareFrame(frame)
        return VoFrame(depth=depth, K=self.K, cv_frame=frame)

    def estimate(self, src: VoFrame, dst: VoFrame) -> VoEstimate:
        """Motion between two prepared frames, with its depth consistency."""
        ok, Rt = self._odo.compute(src.cv_frame, dst.cv_frame)
        if not ok or Rt is None or not np.isfinite(Rt).all():
            return VoEstimate(None, 0.0, 0.0)
        T = np.asarray(Rt, float)
        inliers, overlap = self.consistency(src, dst, T)
        return VoEstimate(T, inliers, overlap)

    def consistency(self, src: VoFrame, dst: VoFrame, T_dst_src: np.ndarray) -> tuple[float, float]:
        """(inlier ratio, overlap) of ``src`` depth moved by ``T_dst_src`` against ``dst`` depth: a point
        is an inlier when it lands in view on valid destination depth within ``depth_tolerance_m``."""
        r = reproject_depth(src.depth, src.K, T_dst_src, dst.depth.shape)
        if not r.in_view.any():
            return 0.0, 0.0
        ui = np.rint(r.u[r.in_view]).astype(int)
        vi = np.rint(r.v[r.in_view]).astype(int)
        zd = dst.depth[vi, ui]
        seen = zd > 0
        if not seen.any():
            return 0.0, float(r.in_view.mean())
        agree = np.abs(zd[seen] - r.z[r.in_view][seen]) < self.depth_tolerance_m
        return float(agree.mean()), float(r.in_view.mean())
