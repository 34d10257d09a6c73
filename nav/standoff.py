"""Standoff goal: where the robot should stop to look at an object.

Candidates lie on rings ``navigation.standoff_m`` around the object's xy (every 5 degrees, three
radii across the band), facing the object; when none of them qualifies (an object in the middle of a
wide island is farther than the band from any place the footprint fits), rings every cell out to
``standoff_extra_m`` beyond the band are tried (there the nearest ring wins, after reachability).
A candidate must be free in the inflated grid (the whole footprint fits) and have a clear line of
sight: the raw-grid ray from the candidate to the object may cross no occupied cell except the run
of non-free cells that holds the object itself (the object and the counter or shelf it stands on;
the cameras look over it). Unknown cells do not block the line of sight (the arrival check looks
again). Among the rest, poses reachable from the robot (same 8-connected free region of the inflated
grid as the robot, or as the nearest free cell to it) win, then poses at least
``standoff_clearance_m`` inside the free space (a pose at the very edge of the inflation zone turns
untraversable as soon as mapping thickens the obstacle's edge by a cell), then the nearest ring beyond
the band, then the shortest straight-line distance from the robot.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from hardware.config import Navigation
from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

_ANGLE_STEP_DEG = 5.0
_N_RADII = 3
_LOS_GAP_M = 0.2  # holes up to this wide in obstacle cells belong to the obstacle (line of sight)


def standoff_candidates(object_xy: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(C, 3) poses (x, y, yaw) on rings of ``radii`` (m) around ``object_xy`` (2,), each facing it."""
    ang = np.deg2rad(np.arange(0.0, 360.0, _ANGLE_STEP_DEG))
    r, a = (m.ravel() for m in np.meshgrid(radii, ang, indexing="ij"))
    x = object_xy[0] + r * np.cos(a)
    y = object_xy[1] + r * np.sin(a)
    yaw = np.arctan2(object_xy[1] - y, object_xy[0] - x)
    return np.stack([x, y, yaw], axis=1)


def line_of_sight(
    raw: OccupancyGrid, poses_xy: np.ndarray, object_xy: np.ndarray, *, own_run: bool = True
) -> np.ndarray:
    """(C,) bool: the ray pose -> object (sampled every half cell on ``raw``) crosses no occupied cell
    outside the object's own run (the non-free cells contiguous with the object end); with
    ``own_run=False`` (the target is a floor cell, not an object on a counter) none at all.

    Obstacle cells from sparse Gaussians have holes (floor evidence shows through a counter), so
    the occupied mask is first closed over gaps up to ``_LOS_GAP_M``: the counter under an object
    stays one run, while a wall that far from the object still blocks.
    """
    poses_xy = np.asarray(poses_xy, float).reshape(-1, 2)
    occupied = (raw.data == OCCUPIED).astype(np.uint8)
    r = max(1, math.ceil(_LOS_GAP_M / 2 / raw.resolution))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    closed = cv2.morphologyEx(occupied, cv2.MORPH_CLOSE, kernel).astype(bool)
    length = np.linalg.norm(poses_xy - object_xy, axis=1).max(initial=0.0)
    k = max(2, math.ceil(length / (raw.resolution / 2)) + 1)
    t = np.linspace(0.0, 1.0, k)  # 0 = object, 1 = pose
    pts = object_xy + (poses_xy[:, None, :] - object_xy) * t[None, :, None]  # (C, K, 2)
    rc = raw.world_to_cell(pts)
    inside = raw.in_bounds(rc)
    rr, cc = np.where(inside, rc[..., 0], 0), np.where(inside, rc[..., 1], 0)
    blocked = inside & closed[rr, cc]
    free = inside & (raw.data[rr, cc] == FREE) & ~blocked
    if not own_run:
        return ~blocked.any(axis=1)
    # Everything from the first free sample (walking away from the object) must be unblocked.
    past_object = np.cumsum(free, axis=1) > 0
    return ~(blocked & past_object).any(axis=1)


def standoff_goal(
    inflated: OccupancyGrid,
    raw: OccupancyGrid,
    object_xyz: np.ndarray,
    robot_xy: np.ndarray,
    nav_cfg: Navigation,
    *,
    avoid_bearing: float | None = None,
    avoid_sep_rad: float = math.radians(60.0),
) -> tuple[float, float, float] | None:
    """Best standoff pose (x, y, yaw) for the object at ``object_xyz`` (3,) map frame, for a robot at
    ``robot_xy`` (2,); None when no candidate is free with a line of sight. ``avoid_bearing``: the
    direction (rad, map frame) from the object to a side it was hidden from; candidates within
    ``avoid_sep_rad`` of it are left out (look from another side)."""
    obj = np.asarray(object_xyz, float).reshape(-1)[:2]
    robot = np.asarray(robot_xy, float).reshape(2)
    if not (np.isfinite(obj).all() and np.isfinite(robot).all()):
        raise ValueError(f"object {obj.tolist()} and robot {robot.tolist()} positions must be finite")
    lo, hi = nav_cfg.standoff_m
    # The band first; if nothing there is free (an object deep on a wide counter), the farther rings,
    # where a reachable pose on the nearest ring wins (stop as close to the band as the map allows).
    step = inflated.resolution
    farther = np.arange(hi + step, hi + nav_cfg.standoff_extra_m + 1e-9, step)
    for radii in (np.linspace(lo, hi, _N_RADII), farther):
        cand = standoff_candidates(obj, radii)
        if avoid_bearing is not None:
            bearing = np.arctan2(cand[:, 1] - obj[1], cand[:, 0] - obj[0])
            off = np.abs(np.remainder(bearing - avoid_bearing + math.pi, 2 * math.pi) - math.pi)
            cand = cand[off > avoid_sep_rad]
        cand = cand[inflated.values_at(cand[:, :2]) == FREE]
        cand = cand[line_of_sight(raw, cand[:, :2], obj)]
        if len(cand):
            break
    else:
        return None
    beyond = radii is farther
    ring = np.rint(np.linalg.norm(cand[:, :2] - obj, axis=1) / step) if beyond else np.zeros(len(cand))

    free = inflated.data == FREE
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
    rc = inflated.world_to_cell(cand[:, :2])
    cand_label = labels[rc[:, 0], rc[:, 1]]
    robot_label = _robot_region(inflated, labels, free, robot)
    unreachable = cand_label != robot_label
    tight = inflated.clearance()[rc[:, 0], rc[:, 1]] < nav_cfg.standoff_clearance_m
    dist = np.linalg.norm(cand[:, :2] - robot, axis=1)
    best = np.lexsort((dist, ring, tight, unreachable))[0]
    x, y, yaw = cand[best]
    return float(x), float(y), float(yaw)


def unseen_standoff_poses(
    raw: OccupancyGrid, object_xyz: np.ndarray, radii: np.ndarray, inflation_m: float
) -> np.ndarray:
    """(U, 2) xy of the standoff candidates on rings ``radii`` (m) round ``object_xyz`` (3,) that were
    never observed (UNKNOWN on ``raw``), lie farther than ``inflation_m`` from every occupied cell,
    and have a line of sight to it: where a standoff may lie once that floor is mapped (the far side
    of a kitchen island, hidden behind it from everywhere the robot had been)."""
    obj = np.asarray(object_xyz, float).reshape(-1)[:2]
    cand = standoff_candidates(obj, np.asarray(radii, float))[:, :2]
    rc = raw.world_to_cell(cand)
    inside = raw.in_bounds(rc)
    cand, rc = cand[inside], rc[inside]
    away = cv2.distanceTransform((raw.data != OCCUPIED).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    r, c = rc[:, 0], rc[:, 1]
    cand = cand[(raw.data[r, c] == UNKNOWN) & (away[r, c] * raw.resolution > inflation_m)]
    return cand[line_of_sight(raw, cand, obj)]


def floor_lookout(
    targets: OccupancyGrid,
    raw: OccupancyGrid,
    floor_xy: np.ndarray,
    from_xy: np.ndarray,
    range_m: tuple[float, float],
    *,
    max_floor: int = 12,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(lookout (2,), floor point (2,)): the FREE cell of ``targets`` (the cells the robot may drive
    to) nearest to ``from_xy`` that lies ``range_m`` (min, max; m) from one of the floor points
    ``floor_xy`` (F, 2) with a ray to it that crosses no occupied cell of ``raw`` (cameras see the
    floor from beyond their blind ring only); None when there is none. At most ``max_floor`` of the
    points, spread along ``floor_xy``, are tried."""
    floor_xy = np.asarray(floor_xy, float).reshape(-1, 2)
    if len(floor_xy) > max_floor:
        floor_xy = floor_xy[np.linspace(0, len(floor_xy) - 1, max_floor).round().astype(int)]
    cells = targets.cell_to_world(np.argwhere(targets.data == FREE))
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for f in floor_xy:
        d = np.linalg.norm(cells - f, axis=1)
        ring = cells[(d >= range_m[0]) & (d <= range_m[1])]
        ring = ring[line_of_sight(raw, ring, f, own_run=False)] if len(ring) else ring
        if len(ring) == 0:
            continue
        dist = np.linalg.norm(ring - np.asarray(from_xy, float), axis=1)
        i = int(np.argmin(dist))
        if best is None or dist[i] < best[0]:
            best = (float(dist[i]), ring[i], f)
    return None if best is None else (best[1], best[2])


def _robot_region(grid: OccupancyGrid, labels: np.ndarray, free: np.ndarray, robot: np.ndarray) -> int:
    """Label of the free region the robot is in, or of the free cell nearest to it (it may stand in
    the inflation zone); -1 when the grid has no free cell."""
    rc = grid.world_to_cell(robot)
    if grid.in_bounds(rc) and free[rc[0], rc[1]]:
        return int(labels[rc[0], rc[1]])
    cells = np.argwhere(free)
    if len(cells) == 0:
        return -1
    nearest = cells[np.argmin(((grid.cell_to_world(cells) - robot) ** 2).sum(axis=1))]
    return int(labels[nearest[0], nearest[1]])


def roomiest_near(
    grid: OccupancyGrid, allowed: np.ndarray, xy: np.ndarray, radius_m: float, target_m: float
) -> np.ndarray:
    """(2,) the centre of the ``allowed`` (H, W) bool cell within ``radius_m`` of ``xy`` (2,) with the
    most clearance in ``grid`` (:meth:`OccupancyGrid.clearance`, counted up to ``target_m`` and to a
    cell's precision), the nearest such; ``xy`` itself when no allowed cell is that near.

    A stop chosen for what it sees (a viewpoint, a frontier's free cell) often lies right at the
    inflation's edge; the base scans there turning in place, so pose or map error of a few
    centimetres puts it against the furniture, while a cell 0.3 m over, in the aisle's middle, sees
    the same."""
    xy = np.asarray(xy, float).reshape(2)
    cells = np.argwhere(allowed)
    if len(cells) == 0:
        return xy
    centres = grid.cell_to_world(cells)
    d = np.linalg.norm(centres - xy, axis=1)
    near = d <= radius_m
    if not near.any():
        return xy
    clear = grid.clearance()[cells[near, 0], cells[near, 1]]
    room = np.floor(np.minimum(clear, target_m) / grid.resolution + 1e-6)  # in whole cells
    best = np.lexsort((d[near], -room))[0]
    return centres[near][best]
