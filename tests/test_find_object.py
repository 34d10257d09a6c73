"""The find_object skill against fakes: a kinematic base, a fast torso and a world model over a synthetic
room (skill_fakes.py). The real nav stack (planner, standoff, follower, frontiers) runs on its grids.
Every error code, cancel, faults (base stopped), progress events and verification accept/reject."""

from __future__ import annotations

import math
import re
import threading
import time
from dataclasses import replace

import cv2
import numpy as np
import pytest
from skill_fakes import (
    FakeBase,
    FakeCandidate,
    FakeRig,
    FakeTorso,
    FakeWorldModel,
    Room,
    check_stopped,
    fast_cfg,
)

from hardware.errors import DriveFault
from nav.occupancy import FREE, OCCUPIED, OccupancyGrid
from nav.planner import densify
from skills.find_object import (
    ErrorCode,
    FindObjectGoal,
    FindObjectSettings,
    FindObjectSkill,
    Progress,
    best_torso_height,
    clear_footprint,
    heatmap_peak_point,
    nearest_free_ring,
    open_blind_zone,
    path_blocked,
    point_in_view,
)

START = (-1.5, -1.5, 0.0)
OBJECT = (2.0, 1.0, 0.8)  # on a table
TABLE = (1.85, 0.85, 2.15, 1.15)
SETTINGS = FindObjectSettings(scan_omega=6.0, torso_timeout_s=3.0, grid_wait_s=2.0)
ONE_TURN = FindObjectSettings(scan_omega=6.0, scan_torso_heights=(0.0,), grid_wait_s=2.0)  # shorter scans


@pytest.fixture
def cfg(robot_cfg):
    return fast_cfg(robot_cfg)


class Setup:
    def __init__(self, cfg, *, start=START, settings=SETTINGS, **world_kw) -> None:
        self.cfg = cfg
        self.room = Room()
        self.room.add_box(TABLE)
        self.base = FakeBase(cfg, start)
        self.torso = FakeTorso(cfg)
        world_kw.setdefault("object_point", OBJECT)
        self.world = FakeWorldModel(cfg, self.base, self.torso, self.room, **world_kw)
        self.skill = FindObjectSkill(cfg, self.base, self.torso, FakeRig(cfg), self.world, settings)
        self.events: list[Progress] = []
        self.hooks: list = []  # called with each progress event (inject faults, cancel, ...)

    def on_progress(self, p: Progress) -> None:
        self.events.append(p)
        for hook in self.hooks:
            hook(p)

    def run(self, **goal_kw):
        goal_kw.setdefault("timeout_s", 60.0)
        try:
            return self.skill.run(FindObjectGoal("stain remover spray", **goal_kw), self.on_progress)
        finally:
            check_stopped(self.base)
            self.base.close()

    def phases(self) -> list[str]:
        out: list[str] = []
        for e in self.events:
            if not out or out[-1] != e.phase:
                out.append(e.phase)
        return out


def after_scan(w: FakeWorldModel) -> bool:
    return w.base.turned >= 1.9 * math.pi


def test_scans_localizes_drives_and_verifies(cfg):
    s = Setup(cfg, visible=after_scan)
    r = s.run()
    assert r.error_code is ErrorCode.NONE, r.message
    assert r.success and r.verified
    x, y, yaw = s.base.planar()
    d = math.hypot(OBJECT[0] - x, OBJECT[1] - y)
    lo, hi = cfg.navigation.standoff_m
    tol = cfg.navigation.follower.goal_tolerance_m
    assert lo - tol <= d <= hi + tol, d
    bearing = math.atan2(OBJECT[1] - y, OBJECT[0] - x)
    assert abs(math.remainder(bearing - yaw, 2 * math.pi)) < math.radians(15)
    np.testing.assert_allclose(r.object_point, OBJECT)
    assert r.goal_pose is not None and r.final_pose is not None
    assert r.score == pytest.approx(0.8)
    # scan turns at both torso limits, then a verify height; the scan turned at least twice round
    t = cfg.torso
    assert s.torso.targets[:2] == [t.min_height_m, t.max_height_m]
    assert len(s.torso.targets) >= 3
    assert s.base.turned >= 2 * 1.9 * math.pi
    # phase order and timings
    order = s.phases()
    idx = [order.index(p) for p in ("scan", "localize", "plan", "navigate", "verify", "result")]
    assert idx == sorted(idx), order
    assert order[-1] == "result"
    assert set(r.phases) >= {"scan", "localize", "plan", "navigate", "verify"}
    assert all(v >= 0 for v in r.phases.values())
    nav = [e for e in s.events if e.phase == "navigate"]
    assert any(e.distance_remaining is not None for e in nav)
    assert all(e.frames > 0 and e.pose is not None for e in s.events)
    assert s.events[-1].best_score == pytest.approx(0.8)
    assert s.world.starts == s.world.stops == 1
    # the run's steps, for the report: every distinct step once, in time order, ending with the result
    steps = r.events
    assert steps[0][1] == "scan" and steps[-1][1:] == ("result", r.message)
    assert [t for t, _, _ in steps] == sorted(t for t, _, _ in steps)
    assert all(a[1:] != b[1:] for a, b in zip(steps, steps[1:], strict=False))
    assert {ph for _, ph, _ in steps} >= {"scan", "localize", "plan", "navigate", "verify", "result"}


NEAR = (0.5, 0.0, 0.0)  # 1.8 m from the object: short drives for tests about what happens there


def test_known_object_skips_the_scan(cfg):
    s = Setup(cfg, start=NEAR)
    r = s.run()
    assert r.error_code is ErrorCode.NONE, r.message
    assert "scan" not in r.phases or r.phases["scan"] < 0.5
    assert s.base.turned < 1.5 * math.pi  # no full turn: only the path's heading changes


def test_not_found_without_exploring(cfg):
    s = Setup(cfg, visible=lambda w: False, settings=ONE_TURN)
    r = s.run(explore_if_not_found=False)
    assert r.error_code is ErrorCode.NOT_FOUND
    assert "0.30" in r.message and str(cfg.language.found_threshold) in r.message
    assert r.object_point is None and not r.verified
    assert s.base.turned >= 1.9 * math.pi


def test_not_found_when_the_exploration_stops_are_used_up(cfg):
    # The whole room is known (no frontiers): the skill tries two viewpoints, then gives up.
    s = Setup(cfg, visible=lambda w: False, settings=replace(ONE_TURN, max_frontiers=2))
    r = s.run(explore_if_not_found=True, timeout_s=120.0)
    assert r.error_code is ErrorCode.NOT_FOUND, r.message
    assert len({e.message for e in s.events if "exploring viewpoint" in e.message}) == 2


def test_time_running_out_while_exploring_is_not_found_with_the_base_stopped(cfg):
    s = Setup(cfg, visible=lambda w: False, settings=ONE_TURN)
    r = s.run(explore_if_not_found=True, timeout_s=5.0)
    assert r.error_code is ErrorCode.NOT_FOUND, r.message
    assert "before the time limit" in r.message
    assert any("exploring viewpoint" in e.message for e in s.events)  # it was searching, not scanning


def test_visits_viewpoints_when_no_frontier_is_left_and_the_object_needs_a_closer_look(cfg):
    # The room is fully mapped from the start, but the object is recognised only from within 2.5 m.
    def near(w):
        return math.dist(w.base.pose[:2], OBJECT[:2]) < 2.5

    s = Setup(cfg, start=(-2.5, -2.5, 0.0), visible=near, settings=ONE_TURN)
    # The floor 0.4-1.0 m around the start is below the cameras: a never-observed ring that walls the
    # robot in unless the planner may cross it, and whose frontier no scan can clear.
    ring = np.linalg.norm(s.room._xy - np.array([-2.5, -2.5]), axis=2)
    s.room.known[(ring > 0.4) & (ring < 1.0)] = False
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE, r.message
    assert not any("frontier" in e.message for e in s.events)
    stops = {e.message for e in s.events if "exploring viewpoint" in e.message}
    spots = [(-2.5, -2.5)] + [tuple(map(float, re.findall(r"-?\d+\.\d+", m)[-2:])) for m in sorted(stops)]
    assert len(spots) >= 2
    assert all(math.dist(p, q) >= 2.0 - 0.05 for i, p in enumerate(spots) for q in spots[:i])


@pytest.mark.parametrize("candidate_score", [0.35, 0.1])
def test_a_promising_candidate_gets_a_closer_look_first_a_weak_one_does_not(cfg, candidate_score):
    # Recognised only from within 2 m; from afar the map has it as a sub-threshold candidate.
    def near(w):
        return math.dist(w.base.pose[:2], OBJECT[:2]) < 2.0

    s = Setup(
        cfg,
        start=(-2.5, -2.5, 0.0),
        visible=near,
        settings=ONE_TURN,
        score_missing=candidate_score,
        missing_candidate=True,
    )
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE, r.message
    stops = [e.message for e in s.events if e.message.startswith("exploring")]
    if candidate_score < ONE_TURN.lookout_score:  # under lookout_score: coverage viewpoints instead
        assert stops and not any("closer look" in m for m in stops), set(stops)
        assert any("exploring viewpoint" in m for m in stops)
        return
    assert stops and all("closer look at a candidate (score 0.35)" in m for m in stops), set(stops)
    xy = [float(v) for v in re.findall(r"-?\d+\.\d+", stops[0])[-2:]]
    assert math.dist(xy, OBJECT[:2]) == pytest.approx(ONE_TURN.lookout_m, abs=0.35)


@pytest.mark.parametrize(("candidate_score", "second_look"), [(0.5, True), (0.35, False)])
def test_a_candidate_near_the_threshold_gets_a_second_look_from_another_side(
    cfg, candidate_score, second_look
):
    # Recognised only once it has been seen from close by from two places 0.9 m apart (a mug among
    # other mugs: one stop's close views did not lift its mean over every view above the threshold).
    scans: list[tuple[float, float]] = []

    def two_sides(w) -> bool:
        near = [p for p in scans if math.dist(p, OBJECT[:2]) < 1.6]
        return any(math.dist(p, q) >= 0.9 for p in near for q in near)

    s = Setup(
        cfg,
        start=(-2.5, -2.5, 0.0),
        visible=two_sides,
        settings=replace(ONE_TURN, max_frontiers=3),
        score_missing=candidate_score,
        missing_candidate=True,
    )
    s.hooks.append(lambda p: scans.append(s.base.planar()[:2]) if p.message == "scanning" else None)
    r = s.run(timeout_s=120.0)
    looks = [e.message for e in s.events if "closer look" in e.message and e.message.startswith("exploring")]
    assert (candidate_score >= ONE_TURN.relook_score) is second_look  # relook_score 0.45
    if not second_look:
        assert len(looks) == 1, looks  # one closer look, then the search goes elsewhere
        return
    assert r.error_code is ErrorCode.NONE, r.message
    assert len(looks) == 2, looks
    spots = [[float(v) for v in re.findall(r"-?\d+\.\d+", m)[-2:]] for m in looks]
    assert math.dist(*spots) >= ONE_TURN.relook_apart_m - 0.05
    for xy in spots:
        assert math.dist(xy, OBJECT[:2]) == pytest.approx(ONE_TURN.lookout_m, abs=0.35)


def test_a_candidate_near_the_threshold_next_to_a_scan_gets_a_look_from_another_side(cfg):
    # The robot scans 1.4 m from the object: that scan was the candidate's closer look. Recognised only
    # once seen from close by from two places 0.9 m apart: the first stop is the other side.
    start = (1.0, 0.0, 0.0)
    scans: list[tuple[float, float]] = [start[:2]]  # the first scan's turns are "scanning at torso ..."

    def two_sides(w) -> bool:
        near = [p for p in scans if math.dist(p, OBJECT[:2]) < 1.6]
        return any(math.dist(p, q) >= 0.9 for p in near for q in near)

    s = Setup(
        cfg,
        start=start,
        visible=two_sides,
        settings=replace(ONE_TURN, max_frontiers=3),
        score_missing=0.5,
        missing_candidate=True,
    )
    s.hooks.append(lambda p: scans.append(s.base.planar()[:2]) if p.message == "scanning" else None)
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE, r.message
    stops = [e.message for e in s.events if e.message.startswith("exploring")]
    assert len(stops) == 1 and "closer look at a candidate (score 0.50)" in stops[0], stops
    xy = [float(v) for v in re.findall(r"-?\d+\.\d+", stops[0])[-2:]]
    assert math.dist(xy, start[:2]) >= ONE_TURN.relook_apart_m - 0.05
    assert math.dist(xy, OBJECT[:2]) == pytest.approx(ONE_TURN.lookout_m, abs=0.35)


def test_an_exploration_stop_queries_once_the_scans_crops_are_embedded(cfg):
    # At the stop (a closer look at a candidate) the object is recognised only once the crop pyramids
    # of the stop's scan are embedded, a few seconds after the scan turn began.
    ready = [math.inf]

    def near(w) -> bool:
        return math.dist(w.base.pose[:2], OBJECT[:2]) < 2.0 and time.monotonic() >= ready[0]

    s = Setup(cfg, start=(-2.5, -2.5, 0.0), visible=near, settings=ONE_TURN, missing_candidate=True)
    s.world.crops_pending = lambda: int(time.monotonic() < ready[0] < math.inf)

    def crops_arrive(p: Progress) -> None:
        if p.message == "scanning" and ready[0] == math.inf:  # the stop's scan (the first has a height)
            ready[0] = time.monotonic() + 5.0

    s.hooks.append(crops_arrive)
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE, r.message
    assert len({e.message for e in s.events if e.message.startswith("exploring")}) == 1, s.events
    assert any(e.message.startswith("embedding the crops of 1 keyframe") for e in s.events)


def test_explores_a_frontier_when_the_scan_does_not_find_it(cfg):
    s = Setup(cfg, start=(-1.0, 0.0, 0.0), visible=lambda w: bool(w.room.known.all()), settings=ONE_TURN)
    s.room.set_known((-3.5, -3.5, 0.0, 3.5))  # the right half is unknown: a frontier at x = 0

    def reveal(pose):
        if pose[0] > -0.7:
            s.room.set_known(None)

    s.world.on_pose = reveal
    r = s.run()
    assert r.error_code is ErrorCode.NONE, r.message
    assert any("frontier" in e.message for e in s.events)


def test_a_frontier_the_robot_cannot_reach_is_not_tried(cfg):
    only_frontiers = replace(ONE_TURN, max_frontiers=2, min_view_gain_m2=1e9)  # no viewpoint qualifies
    s = Setup(cfg, start=(-2.5, 0.0, 0.0), visible=lambda w: False, settings=only_frontiers)
    s.room.set_known((-3.5, -3.5, 0.0, 3.5))  # a frontier at x = 0 ...
    s.room.add_box((-2.0, -3.5, -1.9, 3.5))  # ... behind a wall across the room, 2 m from it
    r = s.run(explore_if_not_found=True, timeout_s=60.0)
    assert r.error_code is ErrorCode.NOT_FOUND and "after 0 exploration stops" in r.message, r.message
    assert not any("frontier" in m or "planning" in m for _, _, m in r.events), r.events
    # Without the wall the same frontier is reachable and tried.
    s = Setup(cfg, start=(-2.5, 0.0, 0.0), visible=lambda w: False, settings=only_frontiers)
    s.room.set_known((-3.5, -3.5, 0.0, 3.5))
    r = s.run(explore_if_not_found=True, timeout_s=60.0)
    assert any(m.startswith("exploring frontier") for _, _, m in r.events), r.events


def test_a_frontier_walled_off_on_the_way_is_skipped_with_the_reason(cfg):
    only_frontiers = replace(ONE_TURN, max_frontiers=2, min_view_gain_m2=1e9)
    s = Setup(cfg, start=(-2.5, 0.0, 0.0), visible=lambda w: False, settings=only_frontiers)
    s.room.set_known((-3.5, -3.5, 0.0, 3.5))  # a frontier at x = 0
    walled: list[bool] = []

    def wall_off(pose):  # once the robot heads for the frontier, a wall closes the room in front of it
        if not walled and pose[0] > -2.3:
            s.room.add_box((-1.0, -3.5, -0.9, 3.5))
            walled.append(True)

    s.world.on_pose = wall_off
    r = s.run(explore_if_not_found=True, timeout_s=60.0)
    assert walled, "the wall was never placed"
    skipped = [m for _, _, m in r.events if m.startswith("skipped frontier")]
    assert skipped and any(code in skipped[0] for code in ("NO_VALID_PATH", "GOAL_OCCUPIED")), r.events
    assert r.error_code is ErrorCode.NOT_FOUND and "after 0 exploration stops" in r.message, r.message
    check_stopped(s.base)


def test_goal_occupied_when_no_free_standoff(cfg):
    s = Setup(cfg)
    s.room.add_box((0.5, -0.7, 3.0, 3.0))  # the object sits deep inside a large obstacle (1.5 m)
    r = s.run()
    assert r.error_code is ErrorCode.GOAL_OCCUPIED, r.message
    assert r.goal_pose is None


def test_a_robot_in_range_looks_from_where_it_stands_when_the_map_blocks_every_line_of_sight(cfg):
    # A counter's front edge with floor mapped between it and the object (a kitchen dish soap: the
    # front camera saw it from 0.86 m, the mission ended GOAL_OCCUPIED): a thin ring 0.3 m outside
    # the table blocks every ray on the 2-D grid, so no standoff qualifies.
    s = Setup(cfg)
    for box in (
        (1.45, 0.45, 2.55, 0.55),
        (1.45, 1.45, 2.55, 1.55),
        (1.45, 0.45, 1.55, 1.55),
        (2.45, 0.45, 2.55, 1.55),
    ):
        s.room.add_box(box)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("looking from here" in e.message for e in s.events), [e.message for e in s.events]
    x, y, yaw = s.base.planar()
    d = math.dist((x, y), OBJECT[:2])
    lo, hi = cfg.navigation.standoff_m
    assert lo <= d <= hi + cfg.navigation.standoff_extra_m, f"looked from {d:.2f} m"
    assert abs(math.remainder(math.atan2(OBJECT[1] - y, OBJECT[0] - x) - yaw, 2 * math.pi)) < math.radians(20)


def test_start_occupied_when_the_robot_stands_in_an_obstacle(cfg):
    # Obstacle cells under the footprint are cleared (nothing stands where the base stands), but
    # this block reaches 0.3 m beyond it all round: no escape from the inflation zone.
    s = Setup(cfg)
    r_m = cfg.base.footprint_radius_m + 0.3
    s.room.add_box((START[0] - r_m, START[1] - r_m, START[0] + r_m, START[1] + r_m))
    r = s.run()
    assert r.error_code is ErrorCode.START_OCCUPIED, r.message
    check_stopped(s.base)


def test_an_obstacle_mapped_under_the_robot_does_not_stop_it(cfg):
    # A blob mapped where the base stands (a pose or mapping error) is cleared under the footprint.
    s = Setup(cfg)
    s.room.add_box((START[0] - 0.15, START[1] - 0.15, START[0] + 0.15, START[1] + 0.15))
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    check_stopped(s.base)


def test_no_valid_path_into_a_closed_pocket(cfg):
    s = Setup(cfg)
    # a closed ring of wall around the object's corner of the room, free inside
    for box in ((0.6, -0.6, 3.0, -0.5), (0.6, -0.6, 0.7, 3.0)):
        s.room.add_box(box)
    r = s.run()
    assert r.error_code is ErrorCode.NO_VALID_PATH, r.message
    assert r.goal_pose is not None  # a standoff pose exists inside the pocket; no path leads there


def _clearance_to(path: np.ndarray, box: tuple[float, float, float, float]) -> float:
    """Least distance (m) of the densified path (M, 2) to the rectangle ``box``."""
    pts = densify(np.asarray(path, float), 0.01)
    dx = np.maximum.reduce([box[0] - pts[:, 0], np.zeros(len(pts)), pts[:, 0] - box[2]])
    dy = np.maximum.reduce([box[1] - pts[:, 1], np.zeros(len(pts)), pts[:, 1] - box[3]])
    return float(np.hypot(dx, dy).min())


def test_paths_keep_a_margin_beyond_the_footprint_where_there_is_room(cfg):
    # A wall between the robot and the object, open at its south end: the path rounds the end
    # clearing it by the footprint radius plus navigation.path_clearance_m (without the margin: 0.29 m,
    # the shortest path hugs the inflation; a dining path that did so scraped a chair).
    s = Setup(cfg)
    wall = (-0.6, -1.0, -0.3, 3.0)
    s.room.add_box(wall)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    nav, radius = cfg.navigation, cfg.base.footprint_radius_m
    assert nav.path_clearance_m > 0
    assert _clearance_to(s.skill.last_path, wall) >= radius + nav.path_clearance_m - 0.05
    # ... and is then pushed further out, toward the middle of the free space (path_centring_m).
    assert nav.path_centring_m > 0  # (0.62 m measured; 0.44 without the push)
    assert _clearance_to(s.skill.last_path, wall) >= cfg.inflation_radius_m + nav.path_centring_m - 0.15


def test_a_gap_too_narrow_for_the_margin_is_still_driven_through(cfg):
    # A wall across the room with one gap only 0.18 m wider than the footprint: planned at the
    # footprint alone.
    s = Setup(cfg)
    radius = cfg.base.footprint_radius_m
    half_gap = radius + 0.09
    for box in ((-0.05, -3.0, 0.05, -half_gap), (-0.05, half_gap, 0.05, 3.0)):
        s.room.add_box(box)
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    x, _, _ = s.base.planar()
    assert x > 0.05  # through the gap
    check_stopped(s.base)


@pytest.mark.parametrize(
    ("known_x", "table_known", "reveal_x"),
    [
        # The object's table and the floor round it are mapped, the floor between is not: no path
        # leads to any standoff until the robot drives to the edge of what it knows and scans.
        (0.0, True, -0.5),
        # Only the near half of the room is mapped: the object is found, but no standoff cell round it
        # is known free (GOAL_OCCUPIED 62 s into a desk monitor's mission, 540 s left).
        (0.5, False, -0.2),
    ],
    ids=["no-path-to-a-standoff", "no-free-standoff"],
)
def test_a_standoff_mapped_from_afar_is_reached_by_getting_closer_first(cfg, known_x, table_known, reveal_x):
    s = Setup(cfg, start=(-2.0, -1.5, 0.0), settings=ONE_TURN)
    s.room.set_known((-3.5, -3.5, known_x, 3.5))
    if table_known:
        s.room.reveal((1.0, 0.2, 3.5, 1.8))

    def reveal(pose):
        if pose[0] > reveal_x:
            s.room.set_known(None)

    s.world.on_pose = reveal
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any(m.startswith("getting closer first") for _, _, m in r.events), r.events
    check_stopped(s.base)


def test_a_standoff_beyond_the_band_moves_into_it_once_the_floor_there_is_mapped(cfg):
    # The floor within 0.8 m of the object is unknown at first, so the standoff lies on a ring beyond
    # the band; driving there maps it (a kitchen toaster was verified from 1.17 m with a free pose at
    # 0.70 m on the final map).
    s = Setup(cfg)
    s.room.hide((1.2, 0.2, 2.8, 1.8))
    s.room.reveal(TABLE)

    def reveal(pose):
        if math.dist(pose[:2], OBJECT[:2]) < 1.2:
            s.room.set_known(None)

    s.world.on_pose = reveal
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("moving closer" in e.message for e in s.events), [e.message for e in s.events]
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.dist((x, y), OBJECT[:2]) <= hi + 0.1
    assert r.goal_pose is not None and math.dist(r.goal_pose[:2], OBJECT[:2]) <= hi + 1e-6


def test_a_standoff_whose_floor_was_never_seen_is_looked_at_from_beyond_the_blind_ring(cfg):
    # The object lies near the far edge of a wide island whose far side was hidden from every place
    # the robot had been, so the only known standoff lies 1.23 m away on the near side (bananas deep
    # on a kitchen island were verified from 1.02 m three times). The far side's floor shows once
    # the robot stands beside the island's east end.
    island, obj = (-2.5, 0.45, -0.5, 1.6), (-1.5, 1.33, 0.9)
    s = Setup(cfg, start=(-1.5, -2.0, 0.0), object_point=obj)
    s.room.add_box(island)
    s.room.hide((-3.0, 1.6, 0.0, 3.0))

    def reveal(pose):
        if pose[0] > island[2] and pose[1] > island[1]:
            s.room.set_known(None)

    s.world.on_pose = reveal
    r = s.run(timeout_s=200.0)
    messages = [e.message for e in s.events]
    assert r.error_code is ErrorCode.NONE and r.verified, "\n".join(m for _, _, m in r.events)
    assert any(m.startswith("floor nearer the object is unmapped") for m in messages), messages
    assert any("moving closer" in m for m in messages), "\n".join(messages)
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert y > island[3] and lo - 0.1 <= math.dist((x, y), obj[:2]) <= hi + 0.1, (x, y)


def test_an_object_verified_from_beyond_the_band_is_verified_again_from_a_nearer_standoff(cfg):
    # The map's first point lies 0.3 m short of the object; from its standoff, verification's re-query
    # finds the real one (0.3 m on: within reapproach_m, so no re-approach) about 0.9 m away (bananas
    # were verified from 1.02 m, their re-queried point at least 0.18 m farther than the one planned for).
    first = (OBJECT[0] - 0.25, OBJECT[1] - 0.15, OBJECT[2])
    s = Setup(cfg, object_point=first)

    def refine(p: Progress) -> None:
        if p.message.startswith("checking"):
            s.world.object_point = np.asarray(OBJECT, float)

    s.hooks.append(refine)
    r = s.run()
    messages = [m for _, _, m in r.events]
    assert r.error_code is ErrorCode.NONE and r.verified, "\n".join(messages)
    assert any("moving closer" in m for m in messages), "\n".join(messages)
    assert sum(m.startswith("checking") for m in messages) == 2, "\n".join(messages)
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.dist((x, y), OBJECT[:2]) <= hi + 0.1, (x, y)


def test_a_get_closer_drive_stopped_on_the_way_scans_there_and_tries_again(cfg):
    """No standoff is known free, and the cell the robot drives to for a closer look turns out occupied
    on the way: it scans where it stopped and tries again (this ended a printer's mission
    GOAL_OCCUPIED 60 s in, 5 m short of it and 540 s left)."""
    s = Setup(cfg, start=(-2.0, -1.5, 0.0), settings=ONE_TURN)
    s.room.set_known((-3.5, -3.5, 0.5, 3.5))
    blocked: list[tuple[float, float]] = []

    def occupy_then_reveal(pose):
        if pose[0] > -0.2:
            s.room.set_known(None)
        closer = [e.message for e in s.events if e.message.startswith("getting closer first")]
        if blocked or not closer or math.hypot(pose[0] + 2.0, pose[1] + 1.5) < 0.7:
            return
        gx, gy = (float(v) for v in re.findall(r"-?\d+\.\d+", closer[0])[:2])
        s.room.add_box((gx - 0.3, gy - 0.3, gx + 0.3, gy + 0.3))
        blocked.append((gx, gy))

    s.world.on_pose = occupy_then_reveal
    r = s.run(timeout_s=120.0)
    assert blocked, "the get-closer cell was never occupied"
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any(m.startswith("stopped on the way") for _, _, m in r.events), r.events
    check_stopped(s.base)


def test_timeout_stops_the_base(cfg):
    s = Setup(cfg, visible=lambda w: False, settings=FindObjectSettings(scan_omega=0.5, grid_wait_s=2.0))
    t0 = time.monotonic()
    r = s.run(timeout_s=1.5)
    assert r.error_code is ErrorCode.TIMEOUT, r.message
    assert time.monotonic() - t0 < 4.0


def test_cancel_while_navigating(cfg):
    s = Setup(cfg)
    fired = threading.Event()

    def cancel_on_navigate(p: Progress) -> None:
        if p.phase == "navigate" and not fired.is_set():
            fired.set()
            threading.Timer(0.3, s.skill.cancel).start()

    s.hooks.append(cancel_on_navigate)
    r = s.run()
    assert fired.is_set()
    assert r.error_code is ErrorCode.CANCELED, r.message
    assert s.events[-1].phase == "result"


def test_cancel_before_run_returns_at_once_and_is_cleared(cfg):
    s = Setup(cfg)
    s.skill.cancel()
    t0 = time.monotonic()
    r = s.run()
    assert r.error_code is ErrorCode.CANCELED
    assert time.monotonic() - t0 < 1.0
    assert not s.skill._cancel.is_set()  # the next run is not canceled by this one's request


def test_drive_fault_mid_navigation_is_hardware_fault_with_base_stopped(cfg):
    s = Setup(cfg)

    def fault_on_navigate(p: Progress) -> None:
        if p.phase == "navigate" and s.base.fault_after_commands is None:
            s.base.fault_after_commands = s.base.commands + 5

    s.hooks.append(fault_on_navigate)
    r = s.run()
    assert r.error_code is ErrorCode.HARDWARE_FAULT, r.message
    assert "fault" in r.message.lower()


def test_a_torso_link_fault_is_reset_once_and_the_mission_goes_on(cfg):
    s = Setup(cfg, start=NEAR)
    s.torso.link_faults = 1  # the verification's torso move finds the link fault latched
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert s.torso.resets == 1
    assert any("resetting the torso" in m for _, _, m in r.events), r.events


@pytest.mark.parametrize("dead_link", [True, False])
def test_a_torso_link_that_stays_down_is_hardware_fault_with_the_base_stopped(cfg, dead_link):
    s = Setup(cfg, start=NEAR)
    s.torso.dead_link = dead_link  # the reset gets no reply either
    s.torso.link_faults = 1 if dead_link else 2  # or: the link fails again after its one reset
    r = s.run()
    assert r.error_code is ErrorCode.HARDWARE_FAULT and "SerialProtocolError" in r.message, r.message
    assert s.torso.resets == 1
    check_stopped(s.base)


def test_world_model_fault_is_hardware_fault(cfg):
    s = Setup(cfg, visible=lambda w: False)

    def fail_in_scan(p: Progress) -> None:
        if p.phase == "scan":
            s.world.error = DriveFault("heartbeat lost on node 1")

    s.hooks.append(fail_in_scan)
    r = s.run()
    assert r.error_code is ErrorCode.HARDWARE_FAULT
    assert "heartbeat" in r.message


def test_no_fresh_frames_at_verification_is_hardware_fault_after_a_patient_wait(cfg):
    s = Setup(cfg)
    s.world.frames_available = False  # the cameras (or the capture thread) stopped delivering
    r = s.run()
    assert r.error_code is ErrorCode.HARDWARE_FAULT and "no fresh camera frames" in r.message, r.message
    check_stopped(s.base)
    # It waited as long as the settings allow (the run has more time left than that): the capture
    # thread seeds its keyframes itself and was seen stalling 17 s in grocery missions.
    assert s.world.frame_waits and s.world.frame_waits[-1] == FindObjectSettings().frame_wait_s >= 20.0


def test_no_pose_is_hardware_fault(cfg):
    s = Setup(cfg, settings=FindObjectSettings(grid_wait_s=0.3))
    s.world.pose_available = False
    r = s.run()
    assert r.error_code is ErrorCode.HARDWARE_FAULT
    assert "pose" in r.message


def test_a_floor_object_is_verified_from_farther_back_and_the_robot_returns_to_the_standoff(cfg):
    low = (2.0, -1.5, 0.2)  # below the front camera's view from 0.6-0.7 m at every torso height
    s = Setup(cfg, object_point=low)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("out of the front view" in m for _, _, m in r.events), r.events
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.hypot(x - low[0], y - low[1]) <= hi + 0.1  # back in the band
    check_stopped(s.base)


def check_seen_from_farther_and_back(cfg, s: Setup, r, point, farther_than_m: float) -> None:
    """``r`` verified from a back-off pose more than ``farther_than_m`` from ``point``, the robot then
    back in the standoff band and stopped."""
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    looks = [m for _, _, m in r.events if "looking from" in m]
    assert looks and float(re.search(r"from (\d+\.\d+) m", looks[0]).group(1)) > farther_than_m, looks
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.hypot(x - point[0], y - point[1]) <= hi + 0.1  # back in the band
    check_stopped(s.base)


def test_a_wall_clock_above_the_view_is_verified_from_across_the_room(cfg):
    high = (2.9, 0.0, 1.85)  # on the east wall, above the front camera's view within ~2.4 m
    s = Setup(cfg, object_point=high)
    check_seen_from_farther_and_back(cfg, s, s.run(), high, 2.0)


def test_a_clock_whose_straight_back_off_is_blocked_is_seen_from_one_side(cfg):
    """A clock 2.1 m up (the dining clock's re-queried height) needs ~3.5 m to come into the front
    view; a table fills the line straight back from the standoff there, so the robot backs off along
    a line to one side of it."""
    high = (2.9, 0.0, 2.1)
    s = Setup(cfg, start=NEAR, object_point=high)
    table = (-1.6, -0.5, -0.2, 0.5)
    s.room.add_box(table)
    poses: list = []
    s.world.on_pose = lambda pose: poses.append(pose[:2])
    check_seen_from_farther_and_back(cfg, s, s.run(), high, 3.0)
    xy = np.array(poses)
    far = xy[np.argmin(xy[:, 0])]  # the back-off pose: beside the table, not on the line through it
    assert far[0] < 0.0 and abs(far[1]) > 0.5 + cfg.base.footprint_radius_m, far


def test_a_clock_whose_peak_no_pose_in_the_room_has_in_view_is_seen_from_the_farthest_back(cfg):
    """The dining wall clock: the re-query's peak lay 2.35 m up, 0.4 m above the clock's middle (its
    crops formed a cluster there and one on the clock), and no back-off within reach had it inside
    the front image. From where the peak is just above the image, the clock's own candidate is in
    view, and that verifies it."""
    peak, middle = (2.9, 0.0, 2.4), (2.9, 0.0, 2.05)
    s = Setup(cfg, start=NEAR, object_point=peak)
    s.world.also_candidates = [FakeCandidate(np.asarray(middle), 0.75)]
    r = s.run()
    check_seen_from_farther_and_back(cfg, s, r, peak, 3.0)
    assert any("a candidate 0.35 m from it (0.75) is in view" in m for _, _, m in r.events), r.events


def test_a_candidate_in_view_beyond_the_match_distance_does_not_verify(cfg):
    peak = (2.9, 0.0, 2.4)
    s = Setup(cfg, start=NEAR, object_point=peak)
    s.world.also_candidates = [FakeCandidate(np.array([2.9, 0.0, 1.9]), 0.75)]  # 0.5 m: another thing
    r = s.run()
    assert r.error_code is ErrorCode.VERIFICATION_FAILED, r.message
    check_stopped(s.base)


def test_the_robot_faces_the_middle_of_a_wide_object_not_the_peak_it_was_found_at(cfg):
    """A board whose query point is 0.5 m from its middle, sideways: the robot ends facing the middle."""
    middle = (OBJECT[0] - 0.5 * 0.6, OBJECT[1] - 0.5 * 0.8, OBJECT[2])  # 0.5 m from the point
    s = Setup(cfg, object_middle=middle)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("to face the object" in m for _, _, m in r.events), r.events
    x, y, yaw = s.base.planar()
    to_middle = math.atan2(middle[1] - y, middle[0] - x)
    assert abs(math.remainder(to_middle - yaw, 2 * math.pi)) < math.radians(SETTINGS.reface_deg)
    np.testing.assert_allclose(r.object_point, OBJECT)  # the reported point is still the query's


def test_the_robot_turns_to_face_the_point_the_verification_found(cfg):
    s = Setup(cfg)
    moved: list[np.ndarray] = []

    def refine_near_the_goal(pose):  # from close by the map places the object 0.2 m to one side
        d = np.asarray(OBJECT[:2]) - np.asarray(pose[:2])
        if not moved and np.linalg.norm(d) < 1.5:
            side = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            moved.append(np.array([*(np.asarray(OBJECT[:2]) + 0.2 * side), OBJECT[2]]))
            s.world.object_point = moved[0]

    s.world.on_pose = refine_near_the_goal
    r = s.run()
    assert moved and r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("to face the object" in m for _, _, m in r.events), r.events
    x, y, yaw = s.base.planar()
    to_point = math.atan2(moved[0][1] - y, moved[0][0] - x)
    assert abs(math.remainder(to_point - yaw, 2 * math.pi)) < math.radians(SETTINGS.reface_deg)
    check_stopped(s.base)


def test_a_match_not_confirmed_from_close_by_is_dropped_and_the_search_goes_on(cfg):
    decoy = np.array([-2.0, 1.8, 0.8])  # what the map took for the object from the start
    s = Setup(cfg, object_point=tuple(decoy), settings=ONE_TURN)
    state = {"near_decoy": False}

    def close_look(pose):  # from close by the decoy no longer scores; the real object shows up later
        if not state["near_decoy"] and math.dist(pose[:2], decoy[:2]) < 1.2:
            state["near_decoy"] = True
            s.world.object_point = None

    def reveal(p: Progress) -> None:
        if state["near_decoy"] and p.message.startswith("exploring"):
            s.world.object_point = np.asarray(OBJECT, float)

    s.world.on_pose = close_look
    s.hooks.append(reveal)
    r = s.run(timeout_s=120.0)
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert any("not confirmed from close by" in m for _, _, m in r.events), r.events
    assert np.linalg.norm(np.asarray(r.object_point) - OBJECT) < 0.05
    check_stopped(s.base)
    # Without exploring, the same decoy ends the run.
    s = Setup(cfg, object_point=tuple(decoy), settings=ONE_TURN)
    s.world.on_pose = close_look
    state["near_decoy"] = False
    r = s.run(explore_if_not_found=False, timeout_s=120.0)
    assert r.error_code is ErrorCode.VERIFICATION_FAILED, r.message


@pytest.mark.parametrize(
    ("later", "second_close", "code"),
    [
        (0.62, None, ErrorCode.NONE),  # 0.10 above the dropping re-query: looked at again, confirmed
        (0.56, None, ErrorCode.NOT_FOUND),  # within reverify_margin of it: stays dropped
        (0.62, 0.50, ErrorCode.NOT_FOUND),  # dropped a second time: stays out, however high it scores
    ],
)
def test_a_dropped_match_is_looked_at_again_once_when_later_views_lift_its_score(
    cfg, later, second_close, code
):
    # The real object, found from afar at 0.60; from close by the re-query scores 0.52 (a hair under
    # the threshold on a real map) and the match is dropped; the views of the search raise it again.
    s = Setup(cfg, score_found=0.6, settings=replace(ONE_TURN, max_frontiers=2))
    state = {"close_looks": 0, "dropped": False, "away": True}
    close_scores = [0.52, second_close]

    def close_look(pose):  # on each arrival near the object (after having been away from it)
        d = math.dist(pose[:2], OBJECT[:2])
        state["away"] |= d > 1.5
        if d < 1.2 and state["away"] and not state["dropped"] and state["close_looks"] < 2:
            score = close_scores[state["close_looks"]]
            state["close_looks"] += 1
            state["away"] = False
            if score is not None:
                s.world.score_found, state["dropped"] = score, True

    def raise_score(p: Progress) -> None:
        if state["dropped"] and "searching on" in p.message:
            s.world.score_found, state["dropped"] = (later if state["close_looks"] == 1 else 0.9), False

    s.world.on_pose = close_look
    s.hooks.append(raise_score)
    r = s.run(timeout_s=120.0)
    assert r.error_code is code, r.message
    dropped = [m for _, _, m in r.events if m.startswith("not confirmed from close by")]
    assert len(dropped) == (1 if second_close is None else 2), r.events
    if code is ErrorCode.NONE:
        assert r.verified and np.linalg.norm(np.asarray(r.object_point) - OBJECT) < 0.05
    else:
        assert "not confirmed from close by" in r.message, r.message
        assert any("one close views did not confirm" in m for _, _, m in r.events), r.events
    check_stopped(s.base)


@pytest.mark.parametrize("max_reapproaches", [2, 1])
def test_an_object_seen_far_beyond_the_match_planned_for_is_approached_before_it_counts(
    cfg, max_reapproaches
):
    # The map's first match is a decoy on the way; from its standoff the re-query places the object at
    # a second decoy farther on, in view, and from there at the real one. Seen from there is not
    # reached: the robot plans again each time and ends at the object's standoff (a kitchen mission
    # reported success 4.7 m from the kettle this way); with one re-approach only, it fails.
    start, obj = np.asarray(START[:2]), np.asarray(OBJECT[:2])
    direction = (obj - start) / np.linalg.norm(obj - start)
    chain = [np.array([*(start + d * direction), OBJECT[2]]) for d in (1.5, 2.9)] + [np.asarray(OBJECT)]
    s = Setup(
        cfg, object_point=tuple(chain[0]), settings=replace(ONE_TURN, max_reapproaches=max_reapproaches)
    )

    def next_one_from_close_by(pose):
        k = next(i for i, p in enumerate(chain) if np.array_equal(p, s.world.object_point))
        if k + 1 < len(chain) and math.dist(pose[:2], chain[k][:2]) < 1.2:
            s.world.object_point = chain[k + 1]

    s.world.on_pose = next_one_from_close_by
    r = s.run(timeout_s=120.0)
    check_stopped(s.base)
    moves = [m for _, _, m in r.events if m.endswith("from the point planned for")]
    if max_reapproaches == 1:
        assert r.error_code is ErrorCode.VERIFICATION_FAILED and "again" in r.message, r.message
        assert len(moves) == 1, r.events
        return
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert len(moves) == 2, r.events
    x, y, _ = s.base.planar()
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.hypot(OBJECT[0] - x, OBJECT[1] - y) <= hi + 0.1


def test_verification_fails_when_the_view_is_occluded(cfg):
    s = Setup(cfg, start=NEAR, view_depth=0.2)  # something right in front of the camera
    r = s.run()
    assert r.error_code is ErrorCode.VERIFICATION_FAILED, r.message
    assert not r.verified and "occluded" in r.message
    assert s.skill.last_verification is not None and not s.skill.last_verification.accepted
    assert any("looking over it" in m for _, _, m in r.events), r.events  # it tried from higher up
    assert any("looking from another side" in m for _, _, m in r.events), r.events  # and elsewhere
    check_stopped(s.base)


def test_an_occluded_object_is_looked_at_again_from_higher_up(cfg):
    # Hidden behind something nearer (a chair back before a ball on its seat) unless the cameras
    # look from higher up than the first look (the highest height that keeps the object in view
    # depends on where the robot stopped).
    s = Setup(cfg, start=NEAR)
    first: list[float] = []

    def depth_by_height() -> float:
        if not first:
            first.append(s.torso.height())
        return 8.0 if s.torso.height() > first[0] + 0.05 else 0.3

    class OverTheTop(FakeWorldModel):
        def latest_view(self, camera):  # noqa: ANN001, ANN202
            v = super().latest_view(camera)
            v.frame.depth[:] = depth_by_height()
            return v

    s.world = OverTheTop(cfg, s.base, s.torso, s.room, object_point=OBJECT)
    s.skill = FindObjectSkill(cfg, s.base, s.torso, FakeRig(cfg), s.world, SETTINGS)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    over = [m for _, _, m in r.events if "looking over it" in m]
    assert len(over) == 1 and "occluded" in over[0], r.events
    assert s.torso.height() > first[0] + 0.05  # verified from up there
    assert not [m for _, _, m in r.events if "another side" in m], r.events


def test_an_object_hidden_from_one_side_is_looked_at_from_another(cfg):
    # Hidden at every torso height from the first standoff's side (a chair back before a ball on its
    # seat, seen from behind the chair), in view from well around the object.
    s = Setup(cfg, start=NEAR)
    obj = np.asarray(OBJECT[:2])
    first: list[float] = []

    def bearing() -> float:
        x, y, _ = s.base.planar()
        return math.atan2(y - obj[1], x - obj[0])

    class HiddenFromOneSide(FakeWorldModel):
        def latest_view(self, camera):  # noqa: ANN001, ANN202
            v = super().latest_view(camera)
            if not first:
                first.append(bearing())
            hidden = abs(math.remainder(bearing() - first[0], 2 * math.pi)) < math.radians(30)
            v.frame.depth[:] = 0.3 if hidden else 8.0
            return v

    s.world = HiddenFromOneSide(cfg, s.base, s.torso, s.room, object_point=OBJECT)
    s.skill = FindObjectSkill(cfg, s.base, s.torso, FakeRig(cfg), s.world, SETTINGS)
    r = s.run()
    assert r.error_code is ErrorCode.NONE and r.verified, r.message
    assert [m for _, _, m in r.events if "looking from another side" in m], r.events
    x, y, _ = s.base.planar()
    assert abs(math.remainder(bearing() - first[0], 2 * math.pi)) > math.radians(45)  # goal: > 60
    lo, hi = cfg.navigation.standoff_m
    assert lo - 0.1 <= math.hypot(obj[0] - x, obj[1] - y) <= hi + 0.1
    assert r.goal_pose is not None and math.dist(r.goal_pose[:2], (x, y)) < 0.2  # reported as the goal
    check_stopped(s.base)


def test_verification_fails_when_the_requery_does_not_find_it(cfg):
    def seen_from_afar(w: FakeWorldModel) -> bool:
        x, y, _ = w.base.planar()
        return math.hypot(OBJECT[0] - x, OBJECT[1] - y) > 1.2

    s = Setup(cfg, start=NEAR, visible=seen_from_afar)
    r = s.run(explore_if_not_found=False)  # exploring, the search would go on (test above)
    assert r.error_code is ErrorCode.VERIFICATION_FAILED, r.message
    assert "threshold" in r.message


def test_replans_when_a_new_obstacle_blocks_the_path(cfg):
    s = Setup(cfg)
    added: list[tuple[float, float]] = []

    def block_ahead(pose):
        if added or math.hypot(pose[0] - START[0], pose[1] - START[1]) < 0.3:
            return
        # the robot drives straight at its goal across the open room: block that line 1 m ahead
        at = (pose[0] + math.cos(pose[2]), pose[1] + math.sin(pose[2]))
        s.room.add_box((at[0] - 0.3, at[1] - 0.3, at[0] + 0.3, at[1] + 0.3))
        added.append(at)

    s.world.on_pose = block_ahead
    r = s.run()
    assert added, "the obstacle was never placed"
    assert r.error_code is ErrorCode.NONE, r.message
    assert any("replan" in e.message for e in s.events)


def test_a_standoff_goal_found_occupied_on_the_way_is_replaced(cfg):
    # Coming closer reveals an obstacle on the chosen standoff pose: the skill picks another one.
    s = Setup(cfg)
    blocked: list[tuple[float, float]] = []

    def occupy_goal(pose):
        if blocked or math.hypot(pose[0] - START[0], pose[1] - START[1]) < 0.3:
            return
        goals = [e.message for e in s.events if e.phase == "navigate" and "driving to" in e.message]
        if goals:
            gx, gy = (float(v) for v in re.findall(r"-?\d+\.\d+", goals[-1].split("driving to")[1])[:2])
            s.room.add_box((gx - 0.1, gy - 0.1, gx + 0.1, gy + 0.1))
            blocked.append((gx, gy))

    s.world.on_pose = occupy_goal
    r = s.run()
    assert blocked, "the goal was never occupied"
    assert r.error_code is ErrorCode.NONE, r.message
    assert any("choosing another standoff" in e.message for e in s.events)
    assert math.dist(r.goal_pose[:2], blocked[0]) > 0.2


# -- pure helpers ----------------------------------------------------------------------------------


def test_point_in_view_accepts_rejects_and_detects_occlusion():
    K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    T = np.eye(4)  # camera at the origin looking along +z
    depth = np.full((80, 100), 5.0, np.float32)
    ok, px, _, hidden = point_in_view(np.array([0.0, 0.0, 2.0]), T, K, depth, 0.2)
    assert ok and not hidden and px == pytest.approx((50.0, 40.0))
    assert not point_in_view(np.array([0.0, 0.0, -2.0]), T, K, depth, 0.2)[0]  # behind
    assert not point_in_view(np.array([5.0, 0.0, 2.0]), T, K, depth, 0.2)[0]  # off to the side
    near = np.full((80, 100), 1.0, np.float32)
    ok, _, why, hidden = point_in_view(np.array([0.0, 0.0, 2.0]), T, K, near, 0.2)
    assert not ok and hidden and "occluded" in why
    invalid = np.zeros((80, 100), np.float32)  # no depth: nothing says it is hidden
    assert point_in_view(np.array([0.0, 0.0, 2.0]), T, K, invalid, 0.2)[0]


def test_best_torso_height_follows_the_object_height(robot_cfg):
    t = robot_cfg.torso
    high = best_torso_height(robot_cfg, "front", (0.0, 0.0, 0.0), np.array([0.6, 0.0, 1.6]), 9)
    low = best_torso_height(robot_cfg, "front", (0.0, 0.0, 0.0), np.array([1.0, 0.0, 0.4]), 9)
    assert high == pytest.approx(t.max_height_m)
    assert low == pytest.approx(t.min_height_m)


def test_path_blocked_ignores_the_inflation_around_the_robot():
    data = np.zeros((40, 40), np.int8)
    data[20, 30] = OCCUPIED
    raw = OccupancyGrid(data, 0.05, (0.0, 0.0))
    inflated = raw.inflate(0.3)
    path = np.array([[0.2, 1.0], [1.9, 1.0]])
    assert path_blocked(raw, inflated, path, (0.2, 1.0, 0.0), 0.3)  # runs through the obstacle
    clear = np.array([[0.2, 0.2], [0.6, 0.2]])
    assert not path_blocked(raw, inflated, clear, (0.2, 0.2, 0.0), 0.3)
    # a path that starts inside the inflation (planner escape) and leaves it is not blocked
    escape = np.array([[1.3, 1.0], [1.3, 0.2], [0.5, 0.2]])
    assert inflated.values_at(escape[:1])[0] == OCCUPIED
    assert not path_blocked(raw, inflated, escape, (1.3, 1.0, 0.0), 0.3)
    # nor is one that starts on an obstacle cell under the robot's footprint
    assert not path_blocked(raw, inflated, np.array([[1.5, 1.0], [1.5, 0.2]]), (1.5, 1.0, 0.0), 0.3)


def test_clear_footprint_frees_only_the_cells_under_the_robot():
    data = np.zeros((40, 40), np.int8)
    data[18:23, 18:23] = OCCUPIED  # a 0.25 m blob round (1.0, 1.0)
    data[20, 35] = OCCUPIED  # an obstacle 0.75 m away
    raw = OccupancyGrid(data, 0.05, (0.0, 0.0))
    cleared = clear_footprint(raw, np.array([1.0, 1.0]), 0.3)
    assert (cleared.data[18:23, 18:23] == FREE).all() and cleared.data[20, 35] == OCCUPIED
    assert (raw.data[18:23, 18:23] == OCCUPIED).all()  # a copy


def test_heatmap_peak_point_back_projects_the_peak_pixel():
    K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = (1.0, 2.0, 3.0)
    heat = np.zeros((80, 100), np.float32)
    heat[40, 70] = 0.9
    depth = np.full((80, 100), 2.0, np.float32)
    np.testing.assert_allclose(heatmap_peak_point(heat, depth, K, T), [1.0 + 0.4, 2.0, 5.0])
    depth[40, 70] = 0.0
    assert heatmap_peak_point(heat, depth, K, T) is None  # no depth under the peak


# -- the world model (real Mapper, synthetic camera, stand-in encoder) -----------------------------


class RoomRig(FakeRig):
    """The tracking camera of the synthetic box room (tests/test_tracking.py), seen from the fake base."""

    def __init__(self, cfg, base: FakeBase, torso: FakeTorso) -> None:
        super().__init__(cfg)
        self.base, self.torso = base, torso
        self.fail: Exception | None = None

    @property
    def camera_names(self) -> list[str]:
        return [self.cfg.mapping.tracking_camera]

    def capture(self):
        from test_tracking import planar, rig

        if self.fail is not None:
            raise self.fail
        x, y, yaw = self.base.planar()
        return rig(self.cfg, time.monotonic(), planar(x, y, yaw), torso=self.torso.height())


def test_world_model_maps_online_and_serves_the_skill(robot_cfg, tmp_path):
    import torch
    from language_standin import StandInEncoder

    from skills.world_model import WorldModel, WorldModelSettings

    base = FakeBase(robot_cfg, (0.2, 0.1, 0.0))
    torso = FakeTorso(robot_cfg)
    rig = RoomRig(robot_cfg, base, torso)
    threads_before = torch.get_num_threads()
    world = WorldModel(
        robot_cfg, base, torso, rig, tmp_path, settings=WorldModelSettings(capture_hz=10.0, train_duty=0.3),
        encoder=StandInEncoder(),
    )  # fmt: skip
    assert world.base_pose() is None and world.latest_view("front") is None
    world.start()
    world.start()  # nested: one more user
    try:
        assert torch.get_num_threads() == 1
        assert world.wait_for_frames(3, timeout_s=20.0)
        for _ in range(20):  # creep forward so the tracker makes keyframes and a trail
            base.command(0.2, 0.0)
            time.sleep(0.05)
        assert world.wait_for_frames(2, timeout_s=20.0)
        x, y, yaw = world.base_pose()
        bx, by, byaw = base.planar()
        assert math.hypot(x - bx, y - by) < 0.1 and abs(yaw - byaw) < 0.05  # tracked + wheel odometry
        view = world.latest_view("front")
        assert view.frame.rgb.ndim == 3 and view.T_world_cam.shape == (4, 4)
        assert view.T_world_cam[2, 3] > 1.0  # the head camera, ~1.1 m up
        st = world.stats()
        assert st.frames >= 5 and st.keyframes >= 1 and st.gaussians > 0
        # A grid of the map now (the background one may predate the last moves on a loaded machine:
        # it once held the trail only up to an earlier pose and read "unknown" here).
        raw, inflated = world.occupancy(fresh=True)
        here = np.array([[bx, by]])
        assert raw.values_at(here)[0] == 0  # where the robot has been is free
        assert inflated.shape == raw.shape
        # Planning keeps the padded footprint off mapped obstacles: the cells just beyond the bare
        # footprint's reach (mapped edges lie a few cm inside the real ones) are occupied too.
        free = (raw.data != OCCUPIED).astype(np.uint8)
        away = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * raw.resolution
        rim = (raw.data == FREE) & (away > robot_cfg.base.footprint_radius_m + 1e-3)
        rim &= away <= robot_cfg.inflation_radius_m + 1e-6  # along a straight wall: the 7th cell only
        assert rim.any() and (inflated.data[rim] == OCCUPIED).all()
        q = world.query("red")
        assert q.query == "red" and (q.found is False or q.point is not None)
        # Standing still for training: captures slow to still_capture_hz, the field takes several
        # steps per splat step on more threads; moving again restores all of it at once.
        world.set_training_duty(1.0)
        assert world.wait_for_frames(1, timeout_s=3.0)  # a capture at the still rate: 2 s to the next
        n0 = world.stats().frames
        time.sleep(0.8)
        assert world.stats().frames - n0 <= 1  # 0.5 Hz instead of 10 Hz
        assert world.mapper.trainer.co_trainer_repeat == WorldModelSettings().still_language_repeat
        assert torch.get_num_threads() == WorldModelSettings().still_torch_threads
        world.set_training_duty(None)
        assert world.wait_for_frames(2, timeout_s=0.8)  # at once, not after the rest of the 2 s period
        assert world.mapper.trainer.co_trainer_repeat == 1 and torch.get_num_threads() == 1
        world.stop()
        assert world.running  # the first user still holds it
    finally:
        world.close()
        base.close()
    assert not world.running
    assert torch.get_num_threads() == threads_before


class LateRig(RoomRig):
    """Each capture reaches the world model ``late_s`` after its stamp, as over ROS 2, where the newest
    complete capture arrived a while before it is read and the loop is slow."""

    late_s = 0.9

    def capture(self):
        frames = super().capture()
        time.sleep(self.late_s)
        return frames


def test_world_model_tracks_captures_that_arrive_late(robot_cfg, tmp_path):
    # The wheel readings read around each capture no longer bracket its stamp closely enough to
    # interpolate; without readings fed in between, tracking lost the wheel prior and held the pose
    # when visual odometry failed, so a scan turn counted half the rotation (found over ROS 2).
    from language_standin import StandInEncoder

    from skills.world_model import WorldModel

    base = FakeBase(robot_cfg, (0.2, 0.1, 0.0))
    torso = FakeTorso(robot_cfg)
    world = WorldModel(
        robot_cfg, base, torso, LateRig(robot_cfg, base, torso), tmp_path, encoder=StandInEncoder()
    )
    world.start()
    try:
        assert world.wait_for_frames(1, timeout_s=20.0)
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end:  # ~30 deg between captures: beyond visual odometry alone
            base.command(0.0, 0.6)
            time.sleep(0.05)
        base.command(0.0, 0.0)
        assert world.wait_for_frames(2, timeout_s=20.0)
        yaw, true_yaw = world.base_pose()[2], base.planar()[2]
        assert abs(math.remainder(yaw - true_yaw, math.tau)) < 0.05, (yaw, true_yaw)
    finally:
        world.close()
        base.close()


def test_world_model_surfaces_a_capture_fault(robot_cfg, tmp_path):
    from language_standin import StandInEncoder

    from skills.world_model import WorldModel

    base = FakeBase(robot_cfg, (0.0, 0.0, 0.0))
    torso = FakeTorso(robot_cfg)
    rig = RoomRig(robot_cfg, base, torso)
    world = WorldModel(robot_cfg, base, torso, rig, tmp_path, encoder=StandInEncoder())
    rig.fail = DriveFault("camera bus gone")
    world.start()
    try:
        assert not world.wait_for_frames(1, timeout_s=2.0)
        with pytest.raises(DriveFault, match="camera bus gone"):
            world.check()
    finally:
        with pytest.raises(DriveFault):
            world.close()  # the crop-pyramid worker stops too
        base.close()


def test_world_model_answers_queries_with_the_still_robots_threads(robot_cfg, tmp_path):
    # The moving robot's one intra-op thread left the second core idle during a query's cache rebuild
    # (9-17 s per exploration stop on mission maps), with training paused and the robot waiting.
    import torch
    from language_standin import StandInEncoder

    from skills.world_model import WorldModel

    base = FakeBase(robot_cfg, (0.0, 0.0, 0.0))
    torso = FakeTorso(robot_cfg)
    world = WorldModel(
        robot_cfg, base, torso, RoomRig(robot_cfg, base, torso), tmp_path, encoder=StandInEncoder()
    )
    seen: list[int] = []

    def language_map():
        seen.append(torch.get_num_threads())
        return None

    world.language_map = language_map
    world.start()
    try:
        moving = torch.get_num_threads()
        assert moving == world.settings.torch_threads
        world.query("a mug")
        world.heatmap("a mug", np.eye(4), np.eye(3), 4, 3)
        world.object_center("a mug", np.zeros(3))
        assert seen == [world.settings.still_torch_threads] * 3
        assert torch.get_num_threads() == moving
    finally:
        world.close()
        base.close()


# -- integration in simulation (slow: MuJoCo, the emulated drives and online mapping on the CPU) ---


@pytest.mark.slow
def test_find_object_in_the_simulated_kitchen(robot_cfg, tmp_path):
    """The real stack: CANopen/serial drivers against the emulators, rendered cameras, online mapping
    with the compact encoder, nav, the skill. The robot starts 1.65 m from the spray, facing it."""
    from mapping.language.encoders import load_encoder
    from skills.robots import open_robot
    from skills.world_model import WorldModel

    query = "stain remover spray"
    # Loading the encoder holds the interpreter for seconds: do it before the drives are up.
    encoder = load_encoder(robot_cfg.language)
    with open_robot("sim", robot_cfg, scene="kitchen", start=(2.0, 1.6, math.pi)) as session:
        world = WorldModel(
            robot_cfg, session.base, session.torso, session.rig, tmp_path / "work", encoder=encoder
        )
        skill = FindObjectSkill(robot_cfg, session.base, session.torso, session.rig, world)
        events: list[Progress] = []
        try:
            result = skill.run(FindObjectGoal(query, timeout_s=400.0), events.append)
            truth = session.evaluate_goal(query)  # ground truth: evaluation only
            world.save(tmp_path / "map")
        finally:
            world.close()
    assert result.error_code is ErrorCode.NONE, result.message
    assert {e.phase for e in events} >= {"scan", "localize", "plan", "navigate", "verify", "result"}
    lo, hi = robot_cfg.navigation.standoff_m
    # distance_to_object_m is to the object's box (the standoff is to its localized point): a margin
    assert lo - 0.25 - 0.1 <= truth["distance_to_object_m"] <= hi + 0.25, truth
    assert truth["facing_error_deg"] <= 20.0, truth
    assert (tmp_path / "map").is_dir()


class TrainingWorld(FakeWorldModel):
    """A world model whose language field trains at 100 steps/s once started and finds the object
    only after 60 steps; records the training duty the skill asks for."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, visible=lambda w: w.language_steps() >= 60, **kw)
        self.t0: float | None = None
        self.duties: list[float | None] = []

    def language_steps(self) -> int:
        return 0 if self.t0 is None else int((time.monotonic() - self.t0) * 100)

    def set_training_duty(self, duty: float | None) -> None:
        self.duties.append(duty)
        if duty is not None and self.t0 is None:
            self.t0 = time.monotonic()

    def stats(self):
        return replace(super().stats(), language_steps=self.language_steps())


def test_waits_for_the_language_field_to_train_before_answering(cfg):
    settings = FindObjectSettings(
        scan_omega=6.0,
        torso_timeout_s=3.0,
        grid_wait_s=2.0,
        language_steps_per_scan=500,
        train_wait_s=10.0,
        requery_s=0.2,
    )
    s = Setup(cfg, settings=settings)
    s.world = TrainingWorld(cfg, s.base, s.torso, s.room, object_point=OBJECT)
    s.skill = FindObjectSkill(cfg, s.base, s.torso, FakeRig(cfg), s.world, settings)
    r = s.run()
    assert r.error_code is ErrorCode.NONE, r.message
    assert s.world.duties[:2] == [1.0, None]  # full CPU for training while standing, then restored
    assert s.world.language_steps() >= 60
    assert any("training the language field" in e.message for e in s.events)


@pytest.mark.parametrize(
    "train_wait_s, give_up_steps",
    [(1.0, 150), (20.0, 50)],  # the wait runs out first / give_up_steps (when exploring) comes first
)
def test_not_found_after_the_training_wait_when_the_field_never_finds_it(cfg, train_wait_s, give_up_steps):
    settings = FindObjectSettings(
        scan_omega=6.0,
        torso_timeout_s=3.0,
        grid_wait_s=2.0,
        language_steps_per_scan=10**6,
        train_wait_s=train_wait_s,
        requery_s=0.2,
        give_up_steps=give_up_steps,
        max_frontiers=0,  # nothing to explore: NOT_FOUND right after the wait
    )
    s = Setup(cfg, settings=settings)
    s.world = TrainingWorld(cfg, s.base, s.torso, s.room, object_point=None)
    s.skill = FindObjectSkill(cfg, s.base, s.torso, FakeRig(cfg), s.world, settings)
    t0 = time.monotonic()
    r = s.run(explore_if_not_found=True)
    elapsed = time.monotonic() - t0
    assert r.error_code is ErrorCode.NOT_FOUND, r.message
    assert s.world.duties[-1] is None
    if train_wait_s < 2.0:
        assert elapsed >= train_wait_s  # it did wait for training
    else:  # gave up after give_up_steps (100 steps/s), long before train_wait_s
        assert s.world.language_steps() >= give_up_steps and elapsed < 10.0


def test_the_blind_ring_around_the_robot_is_plannable_but_obstacles_stay_blocked():
    from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
    from nav.planner import plan_path

    # Free room; a never-observed ring 0.3-1.0 m around the robot (below the cameras); an inflated
    # obstacle reaching into the ring.
    data = np.full((80, 80), FREE, np.int8)
    grid = OccupancyGrid(data, 0.05, (-2.0, -2.0))
    centres = grid.cell_to_world(np.argwhere(np.ones_like(data, bool))).reshape(80, 80, 2)
    r = np.linalg.norm(centres, axis=2)
    data[(r > 0.3) & (r < 1.0)] = UNKNOWN
    data[(np.abs(centres[..., 0] - 0.8) < 0.15) & (np.abs(centres[..., 1]) < 0.15)] = OCCUPIED
    walled = OccupancyGrid(data, 0.05, (-2.0, -2.0))
    assert not plan_path(walled, (0.0, 0.0), (1.6, 1.6), time_limit_s=0.5).ok
    opened = open_blind_zone(walled, np.zeros(2), 1.2)
    assert plan_path(opened, (0.0, 0.0), (1.6, 1.6), time_limit_s=0.5).ok
    assert int(opened.values_at(np.array([0.8, 0.0]))) == OCCUPIED  # obstacles are kept
    assert int(opened.values_at(np.array([0.0, 0.6]))) == FREE
    assert (walled.data == UNKNOWN).any()  # the input is not modified
    far = open_blind_zone(walled, np.array([1.5, 1.5]), 0.5)
    assert int(far.values_at(np.array([0.0, 0.6]))) == UNKNOWN


def test_nearest_free_ring_keeps_apart_from_the_places_to_avoid():
    from nav.occupancy import FREE

    grid = OccupancyGrid(np.full((80, 80), FREE, np.int8), 0.05, (-2.0, -2.0))
    target, robot = np.zeros(2), np.array([-1.8, 0.0])
    near = nearest_free_ring(grid, target, robot, 1.0)
    assert near[0] < -1.2 and abs(near[1]) < 0.1  # the ring's cell nearest the robot: its outer edge
    other = nearest_free_ring(grid, target, robot, 1.0, avoid=[near], apart_m=1.0)
    assert abs(np.linalg.norm(other) - 1.0) <= 0.3 + 1e-9 and np.linalg.norm(other - near) >= 1.0
    assert nearest_free_ring(grid, target, robot, 1.0, avoid=[target], apart_m=2.0) is None


def test_world_model_rebuilds_the_query_cache_only_as_the_field_trains(robot_cfg, tmp_path, monkeypatch):
    # A 5 s maximum age rebuilt the per-Gaussian cache at nearly every query: 8-20 s each on grocery
    # mission maps (the robot standing, training paused) for a field a few steps older.
    from language_standin import StandInEncoder

    from mapping.language.field import FieldConfig, HashGridConfig, LanguageField
    from mapping.language.query import LanguageMap
    from mapping.splat.model import GaussianSnapshot
    from skills.world_model import WorldModel, WorldModelSettings

    builds: list[int] = []
    refresh = LanguageMap.refresh

    def counted(self, snap, field_):
        builds.append(len(snap.means))
        refresh(self, snap, field_)

    monkeypatch.setattr(LanguageMap, "refresh", counted)
    means = np.random.default_rng(0).uniform(-1, 1, (200, 3)).astype(np.float32)

    def snapshot(n: int) -> GaussianSnapshot:
        quats = np.tile(np.float32([1, 0, 0, 0]), (n, 1))
        ones = np.ones((n, 3), np.float32)
        return GaussianSnapshot(means[:n], 0.03 * ones, quats, np.full(n, 0.9, np.float32), 0.5 * ones)

    base = FakeBase(robot_cfg, (0.0, 0.0, 0.0))
    torso = FakeTorso(robot_cfg)
    encoder = StandInEncoder()
    world = WorldModel(
        robot_cfg, base, torso, RoomRig(robot_cfg, base, torso), tmp_path,
        settings=WorldModelSettings(language_refresh_steps=10), encoder=encoder,
    )  # fmt: skip
    try:
        sizes = iter([100, 150, 200])
        world.mapper.gaussians = lambda: snapshot(next(sizes))
        assert world.language_map() is None  # no field trained yet
        small = FieldConfig(grids=(HashGridConfig(4, 4, 16, 12, 2),), hidden_width=16)
        world.language.field = LanguageField(encoder.dim, np.full(3, -1.0), np.ones(3), small)
        world.language.step_count = 3
        first = world.language_map()
        assert builds == [100] and len(first) == 100
        world.language.step_count = 12  # 9 steps since the build: the cached map answers
        assert world.language_map() is first and builds == [100]
        world.language.step_count = 13  # 10 steps: rebuilt over the map's current Gaussians
        assert world.language_map() is first and builds == [100, 150] and len(first) == 150
        assert world.language_map() is first and builds == [100, 150]
    finally:
        world.close()
        base.close()
