"""Tracking: RGB-D visual odometry of the tracking camera, keyframe selection, wheel-odometry fusion."""

from mapping.tracking.keyframes import KeyframeDecision, KeyframeSelector, ViewGate, estimate_overlap
from mapping.tracking.rgbd_odometry import RgbdOdometry, VoEstimate
from mapping.tracking.tracker import Tracker, TrackerSettings, TrackerStats, TrackResult

__all__ = [
    "KeyframeDecision",
    "KeyframeSelector",
    "RgbdOdometry",
    "TrackResult",
    "Tracker",
    "TrackerSettings",
    "TrackerStats",
    "ViewGate",
    "VoEstimate",
    "estimate_overlap",
]
