"""Keyframe selection from robot.yaml's ``mapping.keyframe`` policy, with overlap by depth reprojection.

A frame becomes a keyframe when, relative to the current keyframe, the camera has moved at least
``min_translation_m``, or turned at least ``min_rotation_deg``, or the view overlap has dropped to
``max_overlap`` or below (any one suffices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.config import KeyframePolicy as KeyframePolicyConfig
from mapping.metrics import rotation_angle


@dataclass(frozen=True)
class Reprojection:
    """Valid source depth pixels moved into the destination camera.

    u, v: (M,) destination pixel coordinates; z: (M,) depth in the destination optical frame (m);
    in_view: (M,) bool, in front of the camera and inside the destination image.
    """

    u: np.ndarray
    v: np.ndarray
    z: np.ndarray
    in_view: np.ndarray


def reproject_depth(
    depth: np.ndarray, K: np.ndarray, T_dst_src: np.ndarray, dst_shape: tuple[int, int], stride: int = 4
) -> Reprojection:
    """Back-project every ``stride``-th valid pixel of ``depth`` (H, W, metres) with ``K`` (3, 3),
    move it by ``T_dst_src`` (4, 4, source optical to destination optical) and project it with the
    same K into an image of ``dst_shape`` (H, W)."""
    d = depth[::stride, ::stride]
    vs, us = np.nonzero(d > 0)
    z = d[vs, us].astype(np.float64)
    us, vs = us * stride, vs * stride
    x = (us - K[0, 2]) / K[0, 0] * z
    y = (vs - K[1, 2]) / K[1, 1] * z
    p = np.stack([x, y, z], axis=1) @ T_dst_src[:3, :3].T + T_dst_src[:3, 3]
    zd = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[:, 0] / zd + K[0, 2]
        v = K[1, 1] * p[:, 1] / zd + K[1, 2]
    h, w = dst_shape
    in_view = (zd > 1e-6) & (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    return Reprojection(u=u, v=v, z=zd, in_view=in_view)


def estimate_overlap(depth: np.ndarray, K: np.ndarray, T_dst_src: np.ndarray, stride: int = 4) -> float:
    """Fraction (0..1) of the valid depth pixels of the source view that land inside the destination
    view (same intrinsics and size). 0 when the source has no valid depth."""
    r = reproject_depth(depth, K, T_dst_src, depth.shape, stride)
    return float(r.in_view.mean()) if r.in_view.size else 0.0


@dataclass(frozen=True)
class KeyframeDecision:
    """``reason`` is "translation", "rotation" or "overlap" (the first that triggered) or None."""

    is_keyframe: bool
    reason: str | None
    translation_m: float
    rotation_deg: float
    overlap: float


def rotation_deg(R: np.ndarray) -> float:
    """Angle of a (3, 3) rotation in degrees."""
    return float(np.degrees(rotation_angle(R)))


class KeyframeSelector:
    """Applies the robot.yaml keyframe policy to the motion since the current keyframe."""

    def __init__(self, policy: KeyframePolicyConfig) -> None:
        self.policy = policy

    def decide(self, T_kf_cam: np.ndarray, overlap: float) -> KeyframeDecision:
        """``T_kf_cam`` (4, 4): the current camera in the keyframe's optical frame; ``overlap``: the
        keyframe view's overlap with the current one (:func:`estimate_overlap`)."""
        t = float(np.linalg.norm(T_kf_cam[:3, 3]))
        r = rotation_deg(T_kf_cam[:3, :3])
        reason = None
        if t >= self.policy.min_translation_m:
            reason = "translation"
        elif r >= self.policy.min_rotation_deg:
            reason = "rotation"
        elif overlap <= self.policy.max_overlap:
            reason = "overlap"
        return KeyframeDecision(reason is not None, reason, t, r, overlap)


class ViewGate:
    """Admits a camera view when the policy says it differs enough from the last admitted one (the
    first always passes): which tracker keyframes train the splat, which of those embed a crop pyramid."""

    def __init__(self, policy: KeyframePolicyConfig) -> None:
        self.selector = KeyframeSelector(policy)
        # T_world_cam (4, 4), depth (H, W, m, 0 = invalid) and K (3, 3) of the last admitted view
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def admit(self, T_world_cam: np.ndarray, depth: np.ndarray, K: np.ndarray) -> bool:
        """Whether the view at ``T_world_cam`` (4, 4) with ``depth`` (H, W, m) and ``K`` (3, 3) passes;
        a view that passes becomes the reference for the next."""
        if self._last is not None:
            T_last, depth_last, K_last = self._last
            T_last_cur = np.linalg.inv(T_last) @ T_world_cam
            overlap = estimate_overlap(depth_last, K_last, np.linalg.inv(T_last_cur))
            if not self.selector.decide(T_last_cur, overlap).is_keyframe:
                return False
        self._last = (T_world_cam, depth, K)
        return True
