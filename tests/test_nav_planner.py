"""OMPL planning on inflated grids: around a wall with clearance, error codes, escape, re-check."""

from __future__ import annotations

import numpy as np
import pytest

from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from nav.planner import centre_path, densify, path_clear, plan_path, traversable_mask

RES = 0.05
FOOTPRINT = 0.30


def room(w_m: float = 6.0, h_m: float = 4.0) -> OccupancyGrid:
    """Free room with a 0.1 m outer wall, origin (0, 0)."""
    h, w = int(round(h_m / RES)), int(round(w_m / RES))
    data = np.full((h, w), FREE, np.int8)
    data[:2], data[-2:], data[:, :2], data[:, -2:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    return OccupancyGrid(data, RES, (0.0, 0.0))


def with_wall(g: OccupancyGrid, x: float, y0: float, y1: float) -> OccupancyGrid:
    data = g.data.copy()
    c = int(x / RES)
    data[int(y0 / RES) : int(y1 / RES), c : c + 2] = OCCUPIED
    return OccupancyGrid(data, RES, g.origin)


def clearance(raw: OccupancyGrid, path: np.ndarray) -> float:
    """Smallest distance (m) from the densified path to an occupied cell centre of ``raw``."""
    occ = raw.cell_to_world(np.argwhere(raw.data == OCCUPIED))
    pts = densify(path, RES / 4)
    d = np.linalg.norm(pts[:, None, :] - occ[None, :, :], axis=2)
    return float(d.min())


def test_plans_around_a_wall_with_footprint_clearance():
    raw = with_wall(room(), 3.0, 0.0, 3.0)  # wall from the south wall up to y = 3 m; gap above
    inflated = raw.inflate(FOOTPRINT)
    start, goal = np.array([1.0, 1.0]), np.array([5.0, 1.0])
    r = plan_path(inflated, start, goal)
    assert r.ok and r.error is None and r.planning_ms > 0
    assert np.allclose(r.path[0], start) and np.allclose(r.path[-1], goal)
    assert r.path[:, 1].max() > 3.0 + FOOTPRINT - RES  # it went round the wall's end
    assert path_clear(inflated, traversable_mask(inflated), r.path)
    # the robot's centre keeps (about) the footprint radius from every raw obstacle cell
    assert clearance(raw, r.path) >= FOOTPRINT - RES
    length = np.linalg.norm(np.diff(r.path, axis=0), axis=1).sum()
    assert length < 1.3 * (np.hypot(2.0, 2.0 + FOOTPRINT) * 2)  # simplified: no wild detours


def aisle(width_m: float = 1.3) -> OccupancyGrid:
    """A 6 m room split by two 4 m shelves along x with a ``width_m`` aisle between them (y 2 +- w/2)."""
    data = room().data.copy()
    lo, hi = int(round((2.0 - width_m / 2) / RES)), int(round((2.0 + width_m / 2) / RES))
    data[lo - 10 : lo, 20:100] = OCCUPIED
    data[hi : hi + 10, 20:100] = OCCUPIED
    return OccupancyGrid(data, RES, (0.0, 0.0))


def test_centring_moves_an_aisle_path_to_the_middle_and_never_closer_to_obstacles():
    raw = aisle(1.3)
    inflated = raw.inflate(FOOTPRINT)
    # A path along the aisle at the inflation's edge (what a shortest path does), ends in the middle.
    edge_y = 2.0 - 0.65 + FOOTPRINT + RES
    path = np.array([[0.5, 2.0], [1.5, edge_y], [4.5, edge_y], [5.5, 2.0]])
    assert path_clear(inflated, traversable_mask(inflated), path)
    out = centre_path(inflated, path, target_m=0.35)
    assert np.allclose(out[0], path[0]) and np.allclose(out[-1], path[-1])
    assert path_clear(inflated, traversable_mask(inflated), out)
    in_aisle = out[(out[:, 0] > 2.0) & (out[:, 0] < 4.0)]
    assert np.abs(in_aisle[:, 1] - 2.0).max() <= 1.5 * RES  # the aisle's middle, not its edge
    assert clearance(raw, out) >= min(clearance(raw, path), 0.4)  # the ends: 0.425 m from the west wall
    assert clearance(raw, in_aisle) >= 0.65 - 1.5 * RES  # was 0.375: the footprint plus a cell
    length = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum()  # noqa: E731
    assert length(out) < 1.05 * length(path)
    # Where the room allows less than the target, the path still passes (the middle of a tight gap).
    tight = aisle(0.9).inflate(FOOTPRINT)
    path = np.array([[0.5, 2.0], [5.5, 2.0]])
    out = centre_path(tight, path, target_m=0.35)
    assert path_clear(tight, traversable_mask(tight), out) and np.abs(out[:, 1] - 2.0).max() <= 1.5 * RES


def test_centring_keeps_a_start_escape_and_leaves_a_path_alone_without_a_target():
    raw = aisle(1.3)
    inflated = raw.inflate(FOOTPRINT)
    start = np.array([3.0, 2.0 - 0.65 + 0.2])  # in the inflation zone, 0.2 m from the shelf
    r = plan_path(inflated, start, (5.5, 2.0), raw=raw)
    assert r.ok
    out = centre_path(inflated, r.path, target_m=0.35)
    assert np.allclose(out[0], start) and np.allclose(out[-1], (5.5, 2.0))
    first_free = np.argmax(inflated.values_at(out) == FREE)
    assert path_clear(inflated, traversable_mask(inflated), out[first_free:])
    assert np.array_equal(centre_path(inflated, r.path, target_m=0.0), r.path)


def test_straight_line_when_the_way_is_open():
    inflated = room().inflate(FOOTPRINT)
    r = plan_path(inflated, (1.0, 1.0), (5.0, 3.0))
    assert r.ok and len(r.path) == 2


def test_error_codes():
    raw = with_wall(room(), 3.0, 0.0, 4.0)  # wall across the room: two halves
    inflated = raw.inflate(FOOTPRINT)
    r = plan_path(inflated, (1.0, 1.0), (5.0, 1.0), time_limit_s=5.0)
    assert not r.ok and r.error == "NO_VALID_PATH" and r.path is None
    assert r.planning_ms < 500  # the connectivity test answers without spending the time limit
    r = plan_path(inflated, (3.02, 1.0), (5.0, 1.0))
    assert r.error == "START_OCCUPIED" and "start" in r.message
    r = plan_path(inflated, (1.0, 1.0), (3.02, 2.0))
    assert r.error == "GOAL_OCCUPIED"
    r = plan_path(inflated, (-5.0, 1.0), (1.0, 1.0))
    assert r.error == "START_OCCUPIED" and "outside" in r.message


def test_unknown_space_is_not_traversable_unless_allowed():
    raw = room()
    raw.data[:, 55:65] = UNKNOWN  # an unobserved band across the room
    inflated = raw.inflate(FOOTPRINT)
    assert plan_path(inflated, (1.0, 2.0), (5.0, 2.0)).error == "NO_VALID_PATH"
    r = plan_path(inflated, (1.0, 2.0), (5.0, 2.0), allow_unknown=True)
    assert r.ok and path_clear(inflated, traversable_mask(inflated, allow_unknown=True), r.path)


def test_start_inside_the_inflation_zone_escapes_only_with_the_raw_grid():
    raw = with_wall(room(), 3.0, 0.0, 3.0)
    inflated = raw.inflate(FOOTPRINT)
    start = np.array([2.85, 1.0])  # 0.15 m from the wall: in its inflation zone, not in it
    assert plan_path(inflated, start, (1.0, 1.0)).error == "START_OCCUPIED"
    r = plan_path(inflated, start, (1.0, 1.0), raw=raw)
    assert r.ok and np.allclose(r.path[0], start)
    # the escape moves away from the wall (west), never across it
    assert r.path[1][0] < start[0] and path_clear(raw, raw.data != OCCUPIED, r.path[:2])
    assert path_clear(inflated, traversable_mask(inflated), r.path[1:])
    r = plan_path(inflated, (3.02, 1.0), (1.0, 1.0), raw=raw)  # inside the wall itself
    assert r.error == "START_OCCUPIED"


def test_cluttered_room_paths_are_always_valid():
    rng = np.random.default_rng(7)
    raw = room(8.0, 8.0)
    for _ in range(25):
        r, c = rng.integers(5, 150, 2)
        raw.data[r : r + rng.integers(3, 12), c : c + rng.integers(3, 12)] = OCCUPIED
    inflated = raw.inflate(FOOTPRINT)
    ok = traversable_mask(inflated)
    cells = np.argwhere(ok)
    solved = 0
    for _ in range(10):
        a, b = inflated.cell_to_world(cells[rng.integers(len(cells), size=2)])
        res = plan_path(inflated, a, b)
        if res.ok:
            solved += 1
            assert path_clear(inflated, ok, res.path)
        else:
            assert res.error == "NO_VALID_PATH"
    assert solved >= 7


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="finite"):
        plan_path(room(), (np.nan, 1.0), (1.0, 1.0))
