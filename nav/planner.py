"""Path planning on an inflated occupancy grid with OMPL (RRTConnect in a 2D RealVector space).

Speed: the state validity callback is the part OMPL calls from Python (tens of thousands of times
per plan), so it is one flat lookup in a precomputed ``bytes`` free mask (~0.5 us per call). OMPL's
own discrete motion validator checks every motion at half-cell spacing. Before planning, an
8-connected component test answers "no path" at once when start and goal lie in different free
regions (a continuous path cannot join two 8-disconnected regions), instead of spending the whole
time limit. After OMPL's path simplification the result is re-checked densely (every half cell)
against the grid, and the unsimplified path is returned if the simplified one fails.

Starting inside the inflation zone: a robot that ends up closer than its footprint radius to an
obstacle (pose error, a map update) would otherwise be stuck with START_OCCUPIED. When ``raw`` (the
uninflated grid) is given and the start is free there, the path begins with a straight escape segment
to the nearest cell free in the inflated grid whose segment crosses no raw obstacle cell; a start
inside a raw obstacle is START_OCCUPIED.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

ou.setLogLevel(ou.LogLevel.LOG_WARN)

START_OCCUPIED, GOAL_OCCUPIED, NO_VALID_PATH = "START_OCCUPIED", "GOAL_OCCUPIED", "NO_VALID_PATH"
_ESCAPE_CANDIDATES = 64  # nearest free cells tried as the end of a start-escape segment


@dataclass
class PlanResult:
    """path (M, 2) map-frame xy from start to goal (None unless ok); error one of START_OCCUPIED,
    GOAL_OCCUPIED, NO_VALID_PATH (None when ok); message says why in words."""

    ok: bool
    path: np.ndarray | None
    error: str | None
    planning_ms: float
    message: str = ""


def traversable_mask(grid: OccupancyGrid, *, allow_unknown: bool = False) -> np.ndarray:
    """(H, W) bool: cells the robot's centre may occupy (free, plus unknown if allowed)."""
    ok = grid.data == FREE
    if allow_unknown:
        ok |= grid.data == UNKNOWN
    return ok


def segment_clear(grid: OccupancyGrid, mask: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """True when every point of segment a -> b (xy) sampled every half cell lies on a True cell of
    ``mask`` (H, W) bool; points outside the grid are not clear."""
    return bool(path_clear(grid, mask, np.stack([np.asarray(a, float), np.asarray(b, float)])))


def path_clear(grid: OccupancyGrid, mask: np.ndarray, path: np.ndarray) -> bool:
    """True when the polyline ``path`` (M, 2) sampled every half cell stays on True cells of ``mask``."""
    pts = densify(path, grid.resolution / 2)
    rc = grid.world_to_cell(pts)
    inside = grid.in_bounds(rc)
    return bool(inside.all() and mask[rc[:, 0], rc[:, 1]].all())


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Polyline (M, 2) -> points (K, 2) no farther apart than ``step``, vertices included."""
    path = np.asarray(path, float).reshape(-1, 2)
    if len(path) < 2:
        return path.copy()
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + (b - a) * t)
    return np.vstack(out)


def _escape_point(
    grid: OccupancyGrid, raw: OccupancyGrid, ok: np.ndarray, start: np.ndarray
) -> np.ndarray | None:
    """Nearest traversable cell centre reachable from ``start`` by a straight segment that crosses no
    occupied cell of ``raw``; None if none of the nearest candidates qualifies."""
    if raw.data.shape != grid.data.shape or raw.origin != grid.origin or raw.resolution != grid.resolution:
        raise ValueError("raw must be the grid the inflated grid was made from (same shape and origin)")
    cells = np.argwhere(ok)
    if len(cells) == 0:
        return None
    centres = grid.cell_to_world(cells)
    d2 = ((centres - start) ** 2).sum(axis=1)
    k = min(_ESCAPE_CANDIDATES, len(d2))
    order = np.argpartition(d2, k - 1)[:k]
    not_hard = raw.data != OCCUPIED
    for i in order[np.argsort(d2[order])]:
        if segment_clear(grid, not_hard, start, centres[i]):
            return centres[i]
    return None


def plan_path(
    grid: OccupancyGrid,
    start_xy: np.ndarray | tuple[float, float],
    goal_xy: np.ndarray | tuple[float, float],
    *,
    time_limit_s: float = 1.0,
    allow_unknown: bool = False,
    raw: OccupancyGrid | None = None,
    simplify: bool = True,
) -> PlanResult:
    """Collision-free path for the robot's centre on ``grid`` (already inflated by the footprint).

    start_xy, goal_xy: (2,) map-frame metres. Unknown cells are not traversable unless
    ``allow_unknown``. ``raw``: the uninflated grid, enabling the escape from a start inside the
    inflation zone (module docstring). ``simplify=False`` returns RRTConnect's raw path.
    """
    t0 = time.perf_counter()
    start = np.asarray(start_xy, float).reshape(2)
    goal = np.asarray(goal_xy, float).reshape(2)
    ok = traversable_mask(grid, allow_unknown=allow_unknown)

    def fail(code: str, msg: str) -> PlanResult:
        return PlanResult(False, None, code, (time.perf_counter() - t0) * 1e3, msg)

    def cell_ok(xy: np.ndarray) -> bool:
        rc = grid.world_to_cell(xy)
        return bool(grid.in_bounds(rc)) and bool(ok[rc[0], rc[1]])

    if not np.isfinite(start).all() or not np.isfinite(goal).all():
        raise ValueError(f"start {start.tolist()} and goal {goal.tolist()} must be finite")
    prefix: list[np.ndarray] = []
    if not cell_ok(start):
        rc = grid.world_to_cell(start)
        hard = not grid.in_bounds(rc) or raw is None or raw.data[rc[0], rc[1]] == OCCUPIED
        escape = None if hard else _escape_point(grid, raw, ok, start)
        if escape is None:
            where = "outside the map" if not grid.in_bounds(rc) else f"on a cell of value {grid.data[*rc]}"
            return fail(START_OCCUPIED, f"start ({start[0]:.2f}, {start[1]:.2f}) is {where}")
        prefix, start = [start], escape
    if not cell_ok(goal):
        return fail(GOAL_OCCUPIED, f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is not on a traversable cell")

    _, labels = cv2.connectedComponents(ok.astype(np.uint8), connectivity=8)
    rs, rg = grid.world_to_cell(start), grid.world_to_cell(goal)
    if labels[rs[0], rs[1]] != labels[rg[0], rg[1]]:
        return fail(NO_VALID_PATH, "start and goal lie in disconnected free regions")

    if segment_clear(grid, ok, start, goal):  # open space: no sampling needed
        path = np.stack([start, goal])
    else:
        path_or_none = _ompl_plan(grid, ok, start, goal, time_limit_s, simplify)
        if path_or_none is None:
            return fail(NO_VALID_PATH, f"OMPL found no path within {time_limit_s:.2f} s")
        path = path_or_none
    if prefix:
        path = np.vstack([prefix, path])
    return PlanResult(True, path, None, (time.perf_counter() - t0) * 1e3)


def _ompl_plan(
    grid: OccupancyGrid,
    ok: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    time_limit_s: float,
    simplify: bool,
) -> np.ndarray | None:
    """RRTConnect from start to goal (both on traversable cells); (M, 2) path or None."""
    w = ok.shape[1]
    res = grid.resolution
    x0, y0, x1, y1 = grid.extent
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, x0)
    bounds.setHigh(0, x1 - 1e-6 * res)
    bounds.setLow(1, y0)
    bounds.setHigh(1, y1 - 1e-6 * res)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    free = ok.tobytes()  # row-major: index row * w + col; bytes indexing is the cheapest lookup
    inv = 1.0 / res

    def valid(s: ob.State) -> bool:
        return free[int((s[1] - y0) * inv) * w + int((s[0] - x0) * inv)] == 1

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    # OMPL's discrete motion validator samples at a fraction of the space's extent: half a cell.
    si.setStateValidityCheckingResolution(0.5 * res / space.getMaximumExtent())
    s, g = si.allocState(), si.allocState()
    s[0], s[1], g[0], g[1] = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
    setup.setStartAndGoalStates(s, g)
    setup.setPlanner(og.RRTConnect(si))
    setup.solve(time_limit_s)
    if not setup.haveExactSolutionPath():
        return None
    sol = setup.getSolutionPath()
    raw_path = _states(sol)
    if not simplify:
        return raw_path
    og.PathSimplifier(si).simplify(sol, max(0.0, min(0.05, time_limit_s / 10)))
    simple = _states(sol)
    # OMPL's simplifier checks motions at its own resolution; re-check at half a cell on the grid.
    return simple if path_clear(grid, ok, simple) else raw_path


def _states(path: og.PathGeometric) -> np.ndarray:
    """(M, 2) xy of a PathGeometric's states."""
    return np.array([(st[0], st[1]) for st in path.getStates()], float).reshape(-1, 2)


def centre_path(
    grid: OccupancyGrid,
    path: np.ndarray,
    target_m: float,
    *,
    step_m: float = 0.10,
    iterations: int = 40,
) -> np.ndarray:
    """Push a planned path (M, 2) away from the non-traversable cells of ``grid`` (the inflated grid it
    was planned on) until each point is ``target_m`` inside the free space, where the room allows.

    RRTConnect's simplified path hugs the inflation's edge: the base's centre then passes exactly the
    footprint (plus padding) from the furniture, and a few centimetres of pose error, path following
    or a thin shelf board mapped short put it against them. This moves the path up the free space's
    distance field (toward a corridor's middle), half a cell per iteration, with a little smoothing
    so it stays a drivable curve. Its ends stay put (the robot, a standoff), and so does a start
    escape (:func:`plan_path`: the points before the first free one). A point moves only onto a
    free cell and never to lower clearance than it had (or ``target_m``), so the result never gets
    closer to obstacles than the input; if it is not clear (checked every half cell) the input path
    is returned. Returns (K, 2) points about ``step_m`` apart, ends included.
    """
    path = np.asarray(path, float).reshape(-1, 2)
    if target_m <= 0 or len(path) < 2:
        return path
    ok = traversable_mask(grid)
    clear = grid.clearance()
    gy, gx = np.gradient(clear)
    dense = densify(path, step_m)
    on_free = grid.lookup(ok, dense)
    if not on_free.any():
        return path
    first = int(np.argmax(on_free))
    escape, pts = dense[:first], dense[first:].copy()
    if len(pts) < 3:
        return path
    cap = 0.5 * grid.resolution  # largest push per iteration: a rough distance field stays stable
    for _ in range(iterations):
        p = pts[1:-1].copy()
        c = grid.lookup(clear, p)
        g = np.stack([grid.lookup(gx, p), grid.lookup(gy, p)], axis=1)
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        uphill = np.where(norm > 1e-9, g / np.maximum(norm, 1e-9), 0.0)
        push = uphill * np.clip(target_m - c, 0.0, cap)[:, None]
        smooth = 0.5 * (0.5 * (pts[:-2] + pts[2:]) - p)  # halfway to the neighbours' midpoint
        new = p + push + smooth
        free = grid.lookup(ok, new)
        accept = free & (grid.lookup(clear, new) >= np.minimum(c, target_m) - 1e-9)
        if not accept.any():
            break
        pts[1:-1][accept] = new[accept]
    return np.vstack([escape, pts]) if path_clear(grid, ok, pts) else path
