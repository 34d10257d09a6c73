"""A box room ray-cast in numpy: synthetic RGB-D views with exact depth, for tracking/backend tests."""

from __future__ import annotations

import numpy as np

ROOM_LO, ROOM_HI = np.array([-3.0, -2.5, 0.0]), np.array([3.5, 2.5, 2.6])


def ray_cast_room(
    T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """Hit points (H, W, 3) in the map frame and z-depth (H, W) float32 m of the room's inner walls,
    seen by an OpenCV camera with pose ``T_world_cam`` (4, 4) and intrinsics ``K`` (3, 3)."""
    v, u = np.mgrid[0:height, 0:width].astype(float)
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = d_cam @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    with np.errstate(divide="ignore"):
        t_axis = np.where(d > 0, (ROOM_HI - o) / d, (ROOM_LO - o) / d)
    t = np.min(np.where(np.isfinite(t_axis), t_axis, np.inf), axis=-1)  # z-depth: d_cam has z = 1
    return o + t[..., None] * d, t.astype(np.float32)
