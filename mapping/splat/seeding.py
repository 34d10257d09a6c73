"""Seeding new Gaussians from a keyframe's depth (LEGS: deproject 500 depth pixels per keyframe).

Pixels are drawn without replacement among those with valid depth, with probability proportional to
how badly the current map explains them: ``floor + (1 - alpha) + depth error + colour error`` of a
render of the current map from the keyframe's pose. Where nothing is rendered yet every valid pixel is
equally likely. The small ``floor`` keeps some seeds for well-explained regions too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Seeds:
    """points (M, 3) world frame, metres; rgb (M, 3) float in [0, 1]; scales (M,) metres (isotropic
    std-dev sized so the M seeds together cover the image); pixels (M, 2) int (u, v) drawn."""

    points: np.ndarray
    rgb: np.ndarray
    scales: np.ndarray
    pixels: np.ndarray


def seed_weights(
    depth: np.ndarray,
    rgb: np.ndarray,
    render_alpha: np.ndarray | None = None,
    render_depth: np.ndarray | None = None,
    render_rgb: np.ndarray | None = None,
    floor: float = 0.05,
) -> np.ndarray:
    """(H, W) float64 sampling weights: 0 where depth is invalid, else floor + unexplained-ness.

    depth (H, W) metres (0 = invalid); rgb (H, W, 3) uint8; render_* the current map's render from
    the same pose: alpha (H, W) in [0, 1], depth (H, W) metres, rgb (H, W, 3) float in [0, 1].
    """
    valid = depth > 0
    if render_alpha is None:
        return valid.astype(np.float64)
    w = floor + (1.0 - np.clip(render_alpha, 0.0, 1.0))
    if render_depth is not None:
        rel = np.abs(render_depth - depth) / np.maximum(depth, 1e-3)
        w = w + np.clip(np.where(render_alpha > 0.5, rel, 0.0), 0.0, 1.0)
    if render_rgb is not None:
        w = w + np.abs(render_rgb - rgb.astype(np.float64) / 255.0).mean(axis=2)
    return np.where(valid, w, 0.0)


def seed_from_depth(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    T_world_cam: np.ndarray,
    n: int,
    rng: np.random.Generator,
    weights: np.ndarray | None = None,
) -> Seeds:
    """Deproject ``n`` sampled depth pixels (fewer if fewer are valid) into world-frame seeds.

    rgb (H, W, 3) uint8; depth (H, W) float32 metres (0 = invalid); K (3, 3) with pixel centres at
    (u + 0.5, v + 0.5); T_world_cam (4, 4) camera-to-world, OpenCV optical frame; weights (H, W)
    from :func:`seed_weights` (None = uniform over valid depth).
    """
    h, w = depth.shape
    if rgb.shape != (h, w, 3):
        raise ValueError(f"rgb must be (H, W, 3) = ({h}, {w}, 3) to match depth, got {rgb.shape}")
    if K.shape != (3, 3) or T_world_cam.shape != (4, 4):
        raise ValueError(f"K must be (3, 3) and T_world_cam (4, 4), got {K.shape}, {T_world_cam.shape}")
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    p = (depth > 0).astype(np.float64) if weights is None else np.where(depth > 0, weights, 0.0)
    p = p.reshape(-1)
    candidates = np.flatnonzero(p > 0)
    m = min(n, candidates.size)
    if m == 0:
        empty = np.zeros((0, 3))
        return Seeds(empty, empty.copy(), np.zeros(0), np.zeros((0, 2), dtype=np.int64))
    pick = rng.choice(candidates, size=m, replace=False, p=p[candidates] / p[candidates].sum())
    v, u = np.divmod(pick, w)
    z = depth.reshape(-1)[pick].astype(np.float64)
    x = (u + 0.5 - K[0, 2]) / K[0, 0] * z
    y = (v + 0.5 - K[1, 2]) / K[1, 1] * z
    pts = np.stack([x, y, z], axis=1) @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    # Each seed stands for about h*w/n pixels; its std-dev is half that patch's side at its depth.
    side_px = np.sqrt(h * w / max(n, 1))
    scales = 0.5 * side_px * z / K[0, 0]
    colours = rgb.reshape(-1, 3)[pick].astype(np.float64) / 255.0
    return Seeds(pts, colours, scales, np.stack([u, v], axis=1))
