"""Standoff goals (distance, facing, free, line of sight, reachability) and frontier detection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nav.frontier import find_frontiers, frontier_mask
from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from nav.planner import plan_path
from nav.standoff import floor_lookout, line_of_sight, roomiest_near, standoff_goal, unseen_standoff_poses

RES = 0.05


def room(w_m: float = 6.0, h_m: float = 5.0) -> OccupancyGrid:
    h, w = int(round(h_m / RES)), int(round(w_m / RES))
    data = np.full((h, w), FREE, np.int8)
    data[:2], data[-2:], data[:, :2], data[:, -2:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    return OccupancyGrid(data, RES, (0.0, 0.0))


def fill(g: OccupancyGrid, x0: float, y0: float, x1: float, y1: float, value: int = OCCUPIED) -> None:
    g.data[int(round(y0 / RES)) : int(round(y1 / RES)), int(round(x0 / RES)) : int(round(x1 / RES))] = value


def check_pose(pose, obj, inflated, nav):
    x, y, yaw = pose
    d = math.hypot(obj[0] - x, obj[1] - y)
    lo, hi = nav.standoff_m
    assert lo - 1e-9 <= d <= hi + 1e-9
    facing = math.atan2(obj[1] - y, obj[0] - x)
    assert abs((yaw - facing + math.pi) % (2 * math.pi) - math.pi) < 1e-6
    assert int(inflated.values_at(np.array([x, y]))) == FREE


def test_object_on_a_counter_gets_a_pose_in_front_facing_it(robot_cfg):
    nav = robot_cfg.navigation
    raw = room()
    fill(raw, 0.0, 1.0, 0.65, 4.0)  # counter along the west wall, front edge at x = 0.65
    obj = np.array([0.35, 2.5, 0.95])  # on the counter, 0.3 m behind its front edge
    inflated = raw.inflate(robot_cfg.base.footprint_radius_m)
    pose = standoff_goal(inflated, raw, obj, np.array([4.0, 2.5]), nav)
    assert pose is not None
    check_pose(pose, obj, inflated, nav)
    assert pose[0] > 0.65 + robot_cfg.base.footprint_radius_m - RES  # in front of the counter


def test_prefers_a_pose_with_clearance_over_one_at_the_inflation_edge(robot_cfg):
    nav = robot_cfg.navigation
    raw = room()
    fill(raw, 0.0, 1.0, 0.65, 4.0)  # counter along the west wall
    obj = np.array([0.35, 2.5, 0.95])
    inflated = raw.inflate(robot_cfg.base.footprint_radius_m)
    clearance = inflated.clearance()
    robot = np.array([1.0, 0.5])  # south along the counter: the nearest band poses hug its inflation

    def clearance_at(pose) -> float:
        rc = inflated.world_to_cell(np.array(pose[:2]))
        return float(clearance[rc[0], rc[1]])

    edge = standoff_goal(inflated, raw, obj, robot, nav.model_copy(update={"standoff_clearance_m": 0.0}))
    pose = standoff_goal(inflated, raw, obj, robot, nav)
    assert edge is not None and pose is not None
    assert clearance_at(edge) < nav.standoff_clearance_m <= clearance_at(pose)
    check_pose(pose, obj, inflated, nav)


def island(robot_cfg) -> tuple[OccupancyGrid, np.ndarray, OccupancyGrid]:
    """(raw grid, object point, inflated grid): a 0.6 m island in the room, the object on it."""
    raw = room()
    fill(raw, 2.7, 2.2, 3.3, 2.8)
    return raw, np.array([3.0, 2.5, 0.9]), raw.inflate(robot_cfg.base.footprint_radius_m)


def test_prefers_the_side_nearest_the_robot_and_reachable(robot_cfg):
    nav = robot_cfg.navigation
    raw, obj, inflated = island(robot_cfg)
    east = standoff_goal(inflated, raw, obj, np.array([5.5, 2.5]), nav)
    west = standoff_goal(inflated, raw, obj, np.array([0.5, 2.5]), nav)
    assert east is not None and west is not None
    assert east[0] > 3.3 and west[0] < 2.7
    check_pose(east, obj, inflated, nav)
    # A closed closet west of the island: its poses are nearest to a robot further west, but it
    # cannot get in, so a pose outside the closet wins, and it is plannable.
    closet = room()
    fill(closet, 2.7, 2.2, 3.3, 2.8)
    for x0, y0, x1, y1 in ((1.2, 1.4, 2.7, 1.5), (1.2, 3.5, 2.7, 3.6), (1.2, 1.4, 1.3, 3.6)):
        fill(closet, x0, y0, x1, y1)
    fill(closet, 2.6, 1.4, 2.7, 3.6)  # the closet's east wall against the island
    inflated = closet.inflate(robot_cfg.base.footprint_radius_m)
    robot = np.array([0.6, 2.5])
    pose = standoff_goal(inflated, closet, obj, robot, nav)
    assert pose is not None
    check_pose(pose, obj, inflated, nav)

    def in_closet(p) -> bool:
        return 1.3 < p[0] < 2.6 and 1.5 < p[1] < 3.5

    assert not in_closet(pose) and plan_path(inflated, robot, pose[:2]).ok
    inside = standoff_goal(inflated, closet, obj, np.array([1.9, 2.5]), nav)  # a robot in the closet
    assert inside is not None and in_closet(inside)


def test_a_side_the_object_was_hidden_from_is_avoided(robot_cfg):
    nav = robot_cfg.navigation
    raw, obj, inflated = island(robot_cfg)
    robot = np.array([5.5, 2.5])
    east = standoff_goal(inflated, raw, obj, robot, nav)
    assert east is not None and east[0] > 3.3
    hidden = math.atan2(east[1] - obj[1], east[0] - obj[0])
    other = standoff_goal(inflated, raw, obj, robot, nav, avoid_bearing=hidden)
    assert other is not None
    check_pose(other, obj, inflated, nav)
    bearing = math.atan2(other[1] - obj[1], other[0] - obj[0])
    assert abs(math.remainder(bearing - hidden, 2 * math.pi)) > math.radians(60)
    # the nearest of the other sides to the robot: north or south of the island, not west
    assert other[0] > 2.7
    # nothing left once every side is excluded
    assert standoff_goal(inflated, raw, obj, robot, nav, avoid_bearing=hidden, avoid_sep_rad=math.pi) is None


def test_line_of_sight_ignores_the_objects_own_cells_but_not_a_wall(robot_cfg):
    raw = room()
    fill(raw, 2.9, 2.4, 3.1, 2.6)  # the object's own blob
    obj = np.array([3.0, 2.5])
    poses = np.array([[3.65, 2.5], [2.35, 2.5]])
    assert line_of_sight(raw, poses, obj).all()
    fill(raw, 2.55, 1.5, 2.6, 3.5)  # a thin wall west of the object, not touching it
    assert line_of_sight(raw, poses, obj).tolist() == [True, False]
    # unknown cells do not block (the arrival check looks again)
    fill(raw, 3.3, 2.0, 3.4, 3.0, UNKNOWN)
    assert line_of_sight(raw, poses[:1], obj).all()


def test_none_when_the_object_is_boxed_in(robot_cfg):
    nav = robot_cfg.navigation
    raw = room()
    fill(raw, 1.6, 1.1, 4.4, 3.9)  # a 2.8 m block: the farthest ring (1.3 m) fits no footprint either
    inflated = raw.inflate(robot_cfg.base.footprint_radius_m)
    assert standoff_goal(inflated, raw, np.array([3.0, 2.5, 0.9]), np.array([0.5, 0.5]), nav) is None
    with pytest.raises(ValueError, match="finite"):
        standoff_goal(inflated, raw, np.array([np.nan, 0, 0]), np.array([0.5, 0.5]), nav)


def test_frontiers_are_free_cells_next_to_unknown_clustered(robot_cfg):
    g = room(6.0, 4.0)
    g.data[:, 80:] = UNKNOWN  # the east part of the map is unseen
    g.data[2, 2] = UNKNOWN  # one unseen cell in the corner: 3 frontier cells, noise
    fronts = find_frontiers(g, min_size_cells=robot_cfg.navigation.frontier_min_cells)
    assert len(fronts) == 1
    f = fronts[0]
    assert f.centroid_xy[0] == pytest.approx(79.5 * RES, abs=1e-9)  # the column just west of x = 4 m
    assert f.centroid_xy[1] == pytest.approx(2.0, abs=0.05)
    assert f.size == len(f.cells) == (g.data[:, 79] == FREE).sum()
    assert (g.data[f.cells[:, 0], f.cells[:, 1]] == FREE).all()
    small = [x for x in find_frontiers(g, min_size_cells=1) if x.size < 5]
    assert len(small) == 1 and small[0].size == 3
    mask = frontier_mask(g)
    assert mask.sum() == f.size + 3
    assert find_frontiers(room()) == []  # fully known: nothing to explore


def test_object_deep_on_a_wide_island_gets_the_nearest_ring_beyond_the_band(robot_cfg):
    nav = robot_cfg.navigation
    raw = room()
    fill(raw, 1.8, 2.0, 4.2, 3.0)  # a 1 m deep island: its middle is > 0.7 m from any free pose
    obj = np.array([3.0, 2.5, 0.95])
    inflated = raw.inflate(robot_cfg.base.footprint_radius_m)
    pose = standoff_goal(inflated, raw, obj, np.array([3.0, 0.6]), nav)
    assert pose is not None
    d = math.hypot(pose[0] - obj[0], pose[1] - obj[1])
    assert nav.standoff_m[1] < d <= nav.standoff_m[1] + nav.standoff_extra_m + 1e-9
    # The nearest ring that fits the footprint with clearance: 0.5 m to the island's edge plus the
    # inflation plus the clearance margin.
    reach = 0.5 + robot_cfg.base.footprint_radius_m + nav.standoff_clearance_m
    assert d <= reach + 2 * raw.resolution, d
    assert pose[1] < 2.0 and int(inflated.values_at(np.array(pose[:2]))) == FREE  # the robot's side


def test_unseen_standoff_poses_are_the_unknown_ones_clear_of_obstacles(robot_cfg):
    # An island 2 m x 1.1 m; its far (north) side never observed.
    raw = room()
    fill(raw, 2.0, 1.5, 4.0, 2.6)
    fill(raw, 0.1, 2.6, 5.9, 4.9, UNKNOWN)
    obj = np.array([3.0, 2.35, 0.9])
    inflation = robot_cfg.inflation_radius_m
    unseen = unseen_standoff_poses(raw, obj, np.linspace(0.6, 1.05, 10), inflation)
    assert len(unseen) > 0
    assert (raw.values_at(unseen) == UNKNOWN).all()
    assert (unseen[:, 1] > 2.6 + inflation - RES).all()  # clear of the island's inflation (cell centres)
    d = np.linalg.norm(unseen - obj[:2], axis=1)
    assert (d >= 0.6 - 1e-9).all() and (d <= 1.05 + 1e-9).all()
    # nothing unseen once that floor is mapped
    fill(raw, 0.1, 2.6, 5.9, 4.9, FREE)
    assert len(unseen_standoff_poses(raw, obj, np.linspace(0.6, 1.05, 10), inflation)) == 0


def test_a_floor_lookout_sees_the_floor_past_the_island_not_through_it():
    raw = room()
    fill(raw, 2.0, 1.5, 4.0, 2.6)
    fill(raw, 0.1, 2.6, 5.9, 4.9, UNKNOWN)
    targets = raw.inflate(0.35)
    floor = np.array([[3.0, 3.0]])
    robot = np.array([3.0, 0.5])  # south of the island: the nearest ring cells there look through it
    found = floor_lookout(targets, raw, floor, robot, (1.3, 2.0))
    assert found is not None
    look, seen = found
    assert seen.tolist() == [3.0, 3.0]
    assert 1.3 <= np.linalg.norm(look - floor[0]) <= 2.0
    assert line_of_sight(raw, look[None], floor[0], own_run=False).all()
    assert not (2.0 - 0.35 < look[0] < 4.0 + 0.35), look  # beside the island, not behind it
    assert np.linalg.norm(look - robot) < 3.0  # the nearer end, not the far side of the room
    # a floor point walled in on every side has no lookout
    fill(raw, 0.1, 2.6, 5.9, 4.9, OCCUPIED)
    raw.data[60, 60] = UNKNOWN
    assert (
        floor_lookout(raw.inflate(0.35), raw, raw.cell_to_world(np.array([[60, 60]])), robot, (1.3, 2.0))
        is None
    )


def test_a_stop_at_the_inflation_edge_moves_to_the_aisles_middle():
    g = room(8.0, 5.0)
    fill(g, 1.0, 1.0, 5.0, 1.9)  # two shelves, a 1.3 m aisle between them (y 1.9 - 3.2)
    fill(g, 1.0, 3.2, 5.0, 4.1)
    inflated = g.inflate(0.35)
    allowed = inflated.data == FREE
    edge = np.array([3.0, 1.9 + 0.35 + 0.05])  # the first free cells past the inflation
    moved = roomiest_near(inflated, allowed, edge, 0.4, 0.35)
    assert abs(moved[1] - 2.55) <= 0.05 and abs(moved[0] - 3.0) <= 0.05
    assert inflated.clearance()[tuple(inflated.world_to_cell(moved))] > 0.2
    # Only allowed cells count, and with none within reach the stop stays where it was.
    assert np.array_equal(roomiest_near(inflated, np.zeros_like(allowed), edge, 0.4, 0.35), edge)
    in_open = np.array([6.46, 2.51])  # over 1 m from everything: already roomy enough, it stays
    assert np.linalg.norm(roomiest_near(inflated, allowed, in_open, 0.4, 0.35) - in_open) <= 0.04
