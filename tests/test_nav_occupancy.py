"""Occupancy grid from Gaussians: obstacle band, floor, robot trail, footprints, inflation, Nav2 files."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest
import yaml

from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, grid_from_gaussians


@dataclass
class Snapshot:
    means: np.ndarray
    scales: np.ndarray
    quats: np.ndarray
    opacities: np.ndarray


def gaussians(means, scale=0.02, opacity=0.9, quats=None) -> Snapshot:
    means = np.asarray(means, np.float32).reshape(-1, 3)
    n = len(means)
    scales = np.broadcast_to(np.asarray(scale, np.float32), (n, 3)).copy()
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if quats is None else np.asarray(quats, float)
    return Snapshot(means, scales, q.astype(np.float32), np.full(n, opacity, np.float32))


def concat(*snaps: Snapshot) -> Snapshot:
    return Snapshot(
        *(np.concatenate([getattr(s, f) for s in snaps]) for f in ("means", "scales", "quats", "opacities"))
    )


def box(lo, hi, step=0.04, **kw) -> Snapshot:
    """Gaussians on a regular lattice filling the axis-aligned box lo..hi (m)."""
    axes = [np.arange(a, b + 1e-9, step) for a, b in zip(lo, hi, strict=True)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return gaussians(pts, **kw)


def floor(x0, x1, y0, y1, step=0.04) -> Snapshot:
    return box((x0, y0, 0.0), (x1, y1, 0.0), step=step, scale=(0.03, 0.03, 0.005))


BOUNDS = (0.0, 0.0, 4.0, 3.0)


def test_boxes_mark_occupied_floor_free_and_the_rest_unknown(robot_cfg):
    nav = robot_cfg.navigation
    snap = concat(floor(0.2, 2.8, 0.2, 2.8), box((1.0, 1.0, 0.0), (1.4, 1.6, 0.8)))
    g = grid_from_gaussians(snap, nav, bounds=BOUNDS)
    assert g.data.shape == (60, 80) and g.resolution == nav.grid_resolution_m and g.origin == (0.0, 0.0)
    v = lambda x, y: int(g.values_at(np.array([x, y])))  # noqa: E731
    assert v(1.2, 1.3) == OCCUPIED  # inside the box
    assert v(2.0, 2.0) == FREE  # observed floor
    assert v(0.5, 2.5) == FREE
    assert v(3.5, 1.5) == UNKNOWN  # never observed
    # The box's occupied cells cover its footprint and not much more (one cell of splat margin).
    occ = g.cell_to_world(np.argwhere(g.data == OCCUPIED))
    assert occ[:, 0].min() >= 1.0 - 0.1 and occ[:, 0].max() <= 1.4 + 0.1
    assert occ[:, 1].min() >= 1.0 - 0.1 and occ[:, 1].max() <= 1.6 + 0.1
    assert (g.data == OCCUPIED).sum() >= 0.9 * (0.4 * 0.6) / 0.05**2


def test_obstacle_band_opacity_and_vertical_extent(robot_cfg):
    nav = robot_cfg.navigation.model_copy(update={"min_obstacle_gaussians": 1})  # one Gaussian per case
    lo, hi = nav.obstacle_band_m
    k = nav.extent_sigma
    cases = {
        "in band": ((0.5, 0.5, 1.0), 0.02, 0.9, OCCUPIED),
        "floor": ((1.0, 0.5, 0.01), 0.01, 0.9, FREE),
        "above band (lamp)": ((1.5, 0.5, hi + 0.2), 0.02, 0.9, UNKNOWN),
        "floater (low opacity)": ((2.0, 0.5, 1.0), 0.02, nav.min_opacity / 2, UNKNOWN),
        # mean below the band, but mean + k sigma reaches into it: an obstacle (a low step)
        "low but tall": ((2.5, 0.5, lo - 0.03), 0.04 / k + 0.01, 0.9, OCCUPIED),
        # a fresh depth seed on the floor is round and several cm across: still floor
        "round floor seed": ((3.5, 0.5, 0.0), 0.1, 0.9, FREE),
        # mean above the band, lower tail reaches down into it: an overhang at head height
        "hanging into band": ((3.0, 0.5, hi + 0.05), 0.1 / k, 0.9, OCCUPIED),
    }
    for name, (mean, scale, opacity, expected) in cases.items():
        g = grid_from_gaussians(gaussians([mean], scale=scale, opacity=opacity), nav, bounds=BOUNDS)
        assert int(g.values_at(np.array(mean[:2]))) == expected, name


def test_rotation_sets_vertical_extent_and_footprint(robot_cfg):
    """The rotated covariance decides: a long thin Gaussian lying on the floor is floor (free);
    turned upright (90 deg about x) it is a post in the band with a tiny footprint; lying along x
    at table height its footprint is a line along x, capped at obstacle_splat_radius_m."""
    nav = robot_cfg.navigation.model_copy(update={"min_obstacle_gaussians": 1})  # one Gaussian per case
    s = np.sin(np.pi / 4)
    lying = gaussians([(1.0, 1.0, 0.02)], scale=(0.01, 0.25, 0.005))
    g = grid_from_gaussians(lying, nav, bounds=BOUNDS)
    assert (g.data == OCCUPIED).sum() == 0 and (g.data == FREE).sum() > 10
    upright = gaussians([(1.02, 1.02, 0.5)], scale=(0.01, 0.25, 0.01), quats=[(s, s, 0.0, 0.0)])
    occ = np.argwhere(grid_from_gaussians(upright, nav, bounds=BOUNDS).data == OCCUPIED)
    assert len(occ) == 1  # the y axis now points up: one cell
    long_x = gaussians([(1.025, 1.025, 0.5)], scale=(0.2, 0.01, 0.1))
    for cap in (nav.obstacle_splat_radius_m, 0.3):
        wide = nav.model_copy(update={"obstacle_splat_radius_m": cap})
        occ = np.argwhere(grid_from_gaussians(long_x, wide, bounds=BOUNDS).data == OCCUPIED)
        assert np.ptp(occ[:, 1]) * 0.05 == pytest.approx(2 * min(nav.extent_sigma * 0.2, cap), abs=0.051)
        assert np.ptp(occ[:, 0]) == 0


def test_a_lone_floater_occupies_no_cell_a_surface_does(robot_cfg):
    nav = robot_cfg.navigation
    assert nav.min_obstacle_gaussians == 2
    at = (1.0, 1.0, 0.8)
    lone = grid_from_gaussians(gaussians([at], scale=0.02), nav, bounds=BOUNDS)
    assert (lone.data == OCCUPIED).sum() == 0  # inflated, it would have blocked a 0.7 m wide passage
    pair = grid_from_gaussians(gaussians([at, (1.0, 1.0, 1.2)], scale=0.02), nav, bounds=BOUNDS)
    assert int(pair.values_at(np.array(at[:2]))) == OCCUPIED  # two at one place: a surface, e.g. a post


def test_sparse_seeds_along_a_board_edge_occupy_their_cells_two_lone_floaters_do_not(robot_cfg):
    nav = robot_cfg.navigation
    assert nav.obstacle_cluster_m == pytest.approx(0.20)
    step = 0.15  # a thin board's edge seen from afar: single seeds, each cell covered by one
    edge = [(1.0 + step * i, 1.0, 0.12) for i in range(5)]
    g = grid_from_gaussians(gaussians(edge, scale=0.01), nav, bounds=BOUNDS)
    assert all(int(g.values_at(np.array(p[:2]))) == OCCUPIED for p in edge)
    apart = [(1.0, 1.0, 0.8), (1.0 + nav.obstacle_cluster_m + 0.15, 1.0, 0.8)]
    g = grid_from_gaussians(gaussians(apart, scale=0.01), nav, bounds=BOUNDS)
    assert (g.data == OCCUPIED).sum() == 0


def test_robot_trail_is_free_but_never_overrides_obstacles(robot_cfg):
    nav = robot_cfg.navigation
    snap = box((2.0, 1.0, 0.2), (2.2, 1.2, 0.6))
    trail = np.array([[1.0, 1.1], [2.1, 1.1]])  # the second point lies inside the box
    g = grid_from_gaussians(snap, nav, free_xy=trail, bounds=BOUNDS)
    assert int(g.values_at(trail[0])) == FREE
    assert int(g.values_at(trail[0] + [nav.trail_free_radius_m - 0.05, 0])) == FREE
    assert int(g.values_at(trail[0] + [nav.trail_free_radius_m + 0.1, 0])) == UNKNOWN
    assert int(g.values_at(trail[1])) == OCCUPIED


def test_default_bounds_cover_the_map_and_snap_to_the_resolution(robot_cfg):
    nav = robot_cfg.navigation
    snap = box((-1.03, 2.01, 0.3), (0.51, 2.6, 0.5))
    g = grid_from_gaussians(snap, nav, free_xy=np.array([[3.0, -1.0]]))
    x0, y0, x1, y1 = g.extent
    assert x0 <= -1.03 and x1 >= 3.0 and y0 <= -1.0 and y1 >= 2.6
    assert x0 / nav.grid_resolution_m == pytest.approx(round(x0 / nav.grid_resolution_m))
    with pytest.raises(ValueError, match="nothing to bound"):
        grid_from_gaussians(gaussians(np.zeros((0, 3))), nav)


def test_cells_and_world_coordinates_round_trip():
    g = OccupancyGrid(np.zeros((30, 40), np.int8), 0.05, (-1.0, 2.0))
    rc = np.array([[0, 0], [29, 39], [10, 3]])
    assert np.array_equal(g.world_to_cell(g.cell_to_world(rc)), rc)
    assert np.array_equal(g.world_to_cell(np.array([-1.0, 2.0])), [0, 0])  # the corner of (0, 0)
    assert np.array_equal(g.world_to_cell(np.array([-1.001, 2.0])), [0, -1])  # outside
    assert np.allclose(g.cell_to_world(np.array([0, 0])), [-0.975, 2.025])
    with pytest.raises(ValueError, match="other than"):
        OccupancyGrid(np.full((2, 2), 50, np.int8), 0.05, (0, 0))


def test_inflation_grows_obstacles_by_the_radius_and_keeps_unknown():
    data = np.zeros((41, 41), np.int8)
    data[20, 20] = OCCUPIED
    data[:, :5] = UNKNOWN
    g = OccupancyGrid(data, 0.05, (0.0, 0.0))
    inf = g.inflate(0.30)
    rc = np.argwhere(inf.data == OCCUPIED)
    d = np.linalg.norm(rc - [20, 20], axis=1) * 0.05
    assert d.max() <= 0.30 + 1e-9
    all_cells = np.argwhere(np.ones_like(data, bool))
    within = np.linalg.norm(all_cells - [20, 20], axis=1) * 0.05 <= 0.30 + 1e-9
    assert (inf.data == OCCUPIED).sum() == within.sum() == 113  # the disc of radius 6 cells
    assert np.array_equal(inf.data[:, :5], data[:, :5])  # unknown stays unknown
    assert g.data[20, 21] == FREE  # the input is untouched
    # an obstacle next to unknown space: the unknown cells stay unknown, free ones become occupied
    data2 = data.copy()
    data2[10, 6] = OCCUPIED
    inf2 = OccupancyGrid(data2, 0.05, (0.0, 0.0)).inflate(0.30)
    assert (inf2.data[:, :5] == UNKNOWN).all() and inf2.data[10, 7] == OCCUPIED


def test_clearance_is_the_distance_to_the_nearest_non_free_cell():
    data = np.full((9, 9), FREE, np.int8)
    data[4, 0] = OCCUPIED
    data[0, 8] = UNKNOWN  # unknown space is no place to stand either
    c = OccupancyGrid(data, 0.05, (0.0, 0.0)).clearance()
    assert c[4, 0] == 0.0 and c[0, 8] == 0.0
    assert c[4, 1] == pytest.approx(0.05) and c[4, 3] == pytest.approx(0.15)
    assert c[1, 8] == pytest.approx(0.05) and c[0, 5] == pytest.approx(0.15)
    assert c[8, 8] == pytest.approx(0.4, abs=0.01)  # the grid's edge is not an obstacle


def test_nav2_export_round_trips_and_follows_the_map_server_format(tmp_path):
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], np.int8), size=(23, 37))
    g = OccupancyGrid(data, 0.05, (-2.5, 1.25))
    pgm, meta = g.save_nav2(tmp_path / "kitchen")
    assert pgm.read_bytes().startswith(b"P5")
    doc = yaml.safe_load(meta.read_text())
    assert doc["image"] == "kitchen.pgm" and doc["mode"] == "trinary" and doc["negate"] == 0
    assert doc["resolution"] == 0.05 and doc["origin"] == [-2.5, 1.25, 0.0]
    assert doc["occupied_thresh"] == 0.65
    img = cv2.imread(str(pgm), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (23, 37)
    # Nav2 convention: image row 0 is the top of the map (largest y); shades 254 / 0 / 205
    assert img[0, 0] == {FREE: 254, OCCUPIED: 0, UNKNOWN: 205}[int(data[-1, 0])]
    # Nav2's loader rule (occ = (255 - shade) / 255 against the thresholds) keeps all three classes
    occ = (255 - img.astype(float)) / 255
    assert ((occ > doc["occupied_thresh"]) == (np.flipud(data) == OCCUPIED)).all()
    assert ((occ < doc["free_thresh"]) == (np.flipud(data) == FREE)).all()
    back = OccupancyGrid.load_nav2(meta)
    assert np.array_equal(back.data, g.data) and back.resolution == g.resolution and back.origin == g.origin


def test_load_nav2_rejects_what_it_cannot_read(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: scale\n")
    with pytest.raises(ValueError, match="scale"):
        OccupancyGrid.load_nav2(tmp_path / "m.yaml")
    (tmp_path / "n.yaml").write_text("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match="missing.pgm"):
        OccupancyGrid.load_nav2(tmp_path / "n.yaml")
    (tmp_path / "o.yaml").write_text("image: m.pgm\n")
    with pytest.raises(ValueError, match="resolution"):
        OccupancyGrid.load_nav2(tmp_path / "o.yaml")
