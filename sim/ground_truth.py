"""Ground truth of a scene, for evaluation only (robot code never imports :mod:`sim`).

3D boxes come from the same geoms :mod:`sim.world` puts into the MuJoCo model, each transformed into
the map frame before taking bounds, so they are tight around what the cameras see. 2D boxes come
from the segmentation images of :meth:`sim.world.SimWorld.render`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim.assets import geoms_bounds, object_geoms, quat_axis_angle, quat_matrix, quat_mul
from sim.scene import Scene, SceneObject

Box3D = tuple[np.ndarray, np.ndarray]  # (lo (3,), hi (3,)) metres, map frame
Box2D = tuple[int, int, int, int]  # (u_min, v_min, u_max, v_max) pixels, inclusive


def object_box_3d(obj: SceneObject) -> Box3D:
    """Axis-aligned map-frame box of ``obj``: the union of its geoms' bounds after the object's yaw."""
    q_yaw = quat_axis_angle((0.0, 0.0, 1.0), math.radians(obj.yaw_deg))
    R = quat_matrix(q_yaw)
    pos = np.asarray(obj.pos, float)
    placed = [
        replace(g, pos=tuple(R @ np.asarray(g.pos) + pos), quat=quat_mul(q_yaw, g.quat))
        for g in object_geoms(obj)
    ]
    return geoms_bounds(placed)


def object_boxes_3d(scene: Scene) -> dict[str, Box3D]:
    """:func:`object_box_3d` of every object of ``scene``, by object name."""
    return {o.name: object_box_3d(o) for o in scene.objects}


def boxes_2d(seg: np.ndarray, scene: Scene, min_pixels: int = 20) -> dict[str, Box2D]:
    """2D boxes of the objects visible in ``seg``.

    seg: (H, W) int index into ``scene.objects``, -1 elsewhere (from :meth:`SimWorld.render`).
    Returns ``{name: (u_min, v_min, u_max, v_max)}`` (inclusive pixel bounds; u = column, v = row) for
    each object covering at least ``min_pixels`` pixels.
    """
    if seg.ndim != 2:
        raise ValueError(f"seg must be a (H, W) image, got shape {seg.shape}")
    n = len(scene.objects)
    if seg.size and (seg.max() >= n or seg.min() < -1):
        raise ValueError(f"seg holds ids outside [-1, {n - 1}]: is it from scene {scene.name!r}?")
    counts = np.bincount(seg.ravel() + 1, minlength=n + 1)[1:]
    out: dict[str, Box2D] = {}
    for i in np.nonzero(counts >= min_pixels)[0]:
        vs, us = np.nonzero(seg == i)
        out[scene.objects[i].name] = (int(us.min()), int(vs.min()), int(us.max()), int(vs.max()))
    return out
