"""Backend: GTSAM keyframe pose graph (iSAM2), loop closure, periodic global bundle adjustment."""

from mapping.backend.backend import Backend, to_base_frame
from mapping.backend.bundle_adjustment import (
    BundleAdjustmentResult,
    BundleAdjustmentSettings,
    Observation,
    build_tracks,
    bundle_adjust,
    global_bundle_adjustment,
    reprojection_rmse,
)
from mapping.backend.loop_closure import (
    KeyframeFeatures,
    LoopClosure,
    LoopClosureDetector,
    LoopClosureSettings,
    Verification,
    extract_features,
    verify,
)
from mapping.backend.pose_graph import OdometryNoise, PoseGraph, pose_key, to_pose3

__all__ = [
    "Backend",
    "BundleAdjustmentResult",
    "BundleAdjustmentSettings",
    "KeyframeFeatures",
    "LoopClosure",
    "LoopClosureDetector",
    "LoopClosureSettings",
    "Observation",
    "OdometryNoise",
    "PoseGraph",
    "Verification",
    "build_tracks",
    "bundle_adjust",
    "extract_features",
    "global_bundle_adjustment",
    "pose_key",
    "reprojection_rmse",
    "to_base_frame",
    "to_pose3",
    "verify",
]
