"""SimWorld geometry, physics and ground truth; SimCameraRig; the kitchen scene file."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from hardware.config import ConfigError
from sim.assets import support_surfaces
from sim.camera_rig import DepthNoise, SimCameraRig, check_downscale
from sim.ground_truth import boxes_2d, object_box_3d, object_boxes_3d
from sim.scene import REQUIRED_OBJECTS, SceneObject, load_scene, scene_names
from sim.traversal import pass_polyline
from sim.world import PoseInCollision, SimWorld

DS = 4  # the mapping resolution (native / 4)
START = (6.5, 3.6, math.pi)  # kitchen: open floor, facing west towards the island and the sink counter


@pytest.fixture(scope="module")
def kitchen():
    return load_scene("kitchen")


@pytest.fixture(scope="module")
def world(kitchen, robot_cfg):
    w = SimWorld(kitchen, robot_cfg, start=START)
    yield w
    w.close()


@pytest.fixture()
def at_start(world):
    world.set_base_pose(*START)
    world.set_torso_height(0.0)
    return world


def backproject(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W, 3) map-frame points of every pixel (invalid depth gives the camera centre)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(depth)], axis=-1)
    pts_cam = rays * depth[..., None]
    return pts_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


def render(world, cam: str, ds: int = DS):
    c = world.robot.camera(cam)
    return world.render(cam, c.width // ds, c.height // ds), c.intrinsics.matrix(1.0 / ds)


# -- rendering geometry ---------------------------------------------------------------------------


def test_floor_pixels_backproject_to_z0(at_start):
    at_start.set_base_pose(6.0, 5.0, 0.0)  # facing east along open floor
    out, K = render(at_start, "front")
    pts = backproject(out.depth, K, out.T_world_cam)
    floor = pts[-30:, 53:-53]  # the bottom rows' middle half sees open floor 1.1-1.7 m ahead
    assert (out.depth[-30:, 53:-53] > 0).all()
    assert np.abs(floor[..., 2]).max() < 0.01


def _eroded(mask: np.ndarray) -> np.ndarray:
    """``mask`` minus its 1-pixel border (edge pixels mix object and background)."""
    m = mask.copy()
    m[1:] &= mask[:-1]
    m[:-1] &= mask[1:]
    m[:, 1:] &= mask[:, :-1]
    m[:, :-1] &= mask[:, 1:]
    return m


@pytest.mark.parametrize("cam", ["front", "right"])
def test_object_pixels_lie_in_their_3d_boxes(at_start, kitchen, cam):
    out, K = render(at_start, cam, ds=2)
    pts = backproject(out.depth, K, out.T_world_cam)
    boxes = object_boxes_3d(kitchen)
    checked = 0
    for i in np.unique(out.seg[out.seg >= 0]):
        mask = _eroded(out.seg == i) & (out.depth > 0)
        if mask.sum() < 10:
            continue
        lo, hi = boxes[kitchen.objects[i].name]
        p = pts[mask]
        assert (p >= lo - 0.02).all() and (p <= hi + 0.02).all(), kitchen.objects[i].name
        checked += 1
    assert checked >= 5


def test_3d_box_centres_project_into_2d_boxes(at_start, kitchen):
    out, K = render(at_start, "front", ds=2)
    b2 = boxes_2d(out.seg, kitchen, min_pixels=30)
    assert len(b2) >= 5
    T_cam_world = np.linalg.inv(out.T_world_cam)
    for name, (u0, v0, u1, v1) in b2.items():
        lo, hi = object_box_3d(kitchen.object(name))
        pc = T_cam_world[:3, :3] @ ((lo + hi) / 2) + T_cam_world[:3, 3]
        u, v = (K @ (pc / pc[2]))[:2]
        assert u0 <= u <= u1 and v0 <= v <= v1, name


def _probe_world(kitchen, robot_cfg, pose, cam: str, p_cam: np.ndarray, r: float) -> SimWorld:
    """A world with the robot at ``pose`` and a sphere of radius ``r`` centred at ``p_cam`` (optical
    frame of ``cam`` at torso 0)."""
    T = np.eye(4)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [pose[0], pose[1], 0]
    p = (T @ robot_cfg.T_base_cam(cam, 0.0) @ np.append(p_cam, 1.0))[:3]
    probe = SceneObject(
        name="probe", shape="sphere", pos=(p[0], p[1], p[2] - r), size_m=(2 * r,) * 3, color=(1, 0, 0)
    )
    scene = kitchen.model_copy(update={"objects": [*kitchen.objects, probe]})
    return SimWorld(scene, robot_cfg, start=pose)


@pytest.mark.parametrize(("cam", "pose"), [("front", (6.0, 5.0, 0.0)), ("left", (6.0, 5.0, math.pi))])
def test_native_intrinsics_are_exact(kitchen, robot_cfg, cam, pose):
    """Small spheres in free air image where K projects their centres (to 0.15 px at native size;
    the principal point convention alone is worth 0.5 px)."""
    c = robot_cfg.camera(cam)
    K = c.intrinsics.matrix()
    for p_cam in (np.array([0.0, 0.0, 1.0]), np.array([0.3, -0.2, 1.2]), np.array([-0.25, 0.2, 1.0])):
        with _probe_world(kitchen, robot_cfg, pose, cam, p_cam, r=0.025) as world:
            out = world.render(cam, c.width, c.height)
        vs, us = np.nonzero(out.seg == len(kitchen.objects))
        expect = (K @ (p_cam / p_cam[2]))[:2]
        assert len(us) > 100
        assert np.abs([us.mean() - expect[0], vs.mean() - expect[1]]).max() < 0.15, (
            us.mean(),
            vs.mean(),
            expect,
        )


def test_camera_poses_follow_robot_yaml_and_torso(at_start, robot_cfg):
    x, y, yaw = START
    T_wb = np.eye(4)
    T_wb[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    T_wb[:3, 3] = [x, y, 0]
    low = {n: render(at_start, n, ds=8)[0].T_world_cam for n in robot_cfg.camera_names}
    at_start.set_torso_height(0.3)
    high = {n: render(at_start, n, ds=8)[0].T_world_cam for n in robot_cfg.camera_names}
    for n in robot_cfg.camera_names:
        np.testing.assert_allclose(low[n], T_wb @ robot_cfg.T_base_cam(n, 0.0), atol=1e-6)
        np.testing.assert_allclose(high[n], T_wb @ robot_cfg.T_base_cam(n, 0.3), atol=1e-6)
        np.testing.assert_allclose(high[n][:3, 3] - low[n][:3, 3], [0, 0, 0.3], atol=1e-9)
        np.testing.assert_allclose(high[n][:3, :3], low[n][:3, :3], atol=1e-12)
    assert at_start.torso_height() == pytest.approx(0.3)


def test_torso_is_clamped_to_its_range(at_start, robot_cfg):
    at_start.step(0.01, (0.0, 0.0), 5.0)
    assert at_start.torso_height() == pytest.approx(robot_cfg.torso.max_height_m)


def test_robot_body_is_not_rendered(at_start, robot_cfg):
    """No camera sees the base: nothing closer than the footprint edge shows in depth."""
    for n in robot_cfg.camera_names:
        out, K = render(at_start, n, ds=8)
        pts = backproject(out.depth, K, out.T_world_cam)[out.depth > 0]
        d = np.hypot(pts[:, 0] - START[0], pts[:, 1] - START[1])
        assert d.min() > robot_cfg.base.footprint_radius_m


def test_render_output_types_and_errors(at_start):
    out, _ = render(at_start, "left", ds=8)
    assert out.rgb.shape == (90, 160, 3) and out.rgb.dtype == np.uint8
    assert out.depth.dtype == np.float32 and out.seg.dtype == np.int32
    with pytest.raises(KeyError, match=r"cameras are \['front', 'left', 'right'\]"):
        at_start.render("rear", 64, 48)
    with pytest.raises(ValueError, match="at most 1280x720"):
        at_start.render("front", 2000, 480)


def test_render_from_another_thread_is_refused(at_start):
    render(at_start, "front", ds=8)
    errors = []

    def other():
        try:
            at_start.render("front", 106, 60)
        except RuntimeError as e:
            errors.append(str(e))

    t = threading.Thread(target=other)
    t.start()
    t.join()
    assert errors and "thread" in errors[0]


def test_physics_thread_and_render_thread_run_together(at_start):
    stop = threading.Event()

    def physics():
        while not stop.is_set():
            at_start.step(0.01, (1.0, -1.0), 0.1)

    t = threading.Thread(target=physics)
    t.start()
    try:
        stamps = [render(at_start, "front", ds=8)[0].stamp for _ in range(10)]
    finally:
        stop.set()
        t.join()
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]


# -- physics --------------------------------------------------------------------------------------


def test_equal_wheel_speeds_drive_straight(at_start, robot_cfg):
    w = 3.0  # rad/s
    at_start.set_base_pose(6.5, 3.6, 0.0)  # facing east: 1.5 m free ahead
    t0 = at_start.sim_time
    at_start.step(1.0, (w, w), 0.0)
    x, y, yaw = at_start.base_pose()
    assert at_start.sim_time - t0 == pytest.approx(1.0)
    assert x - 6.5 == pytest.approx(robot_cfg.base.wheel_radius_m * w * 1.0, rel=0.02)
    assert abs(y - 3.6) < 1e-4 and abs(yaw) < 1e-4
    v, omega = at_start.base_velocity()
    assert v == pytest.approx(robot_cfg.base.wheel_radius_m * w, rel=0.01) and abs(omega) < 1e-3


def test_opposite_wheel_speeds_turn_in_place(at_start, robot_cfg):
    w = 2.0
    at_start.step(1.0, (-w, w), 0.0)
    x, y, yaw = at_start.base_pose()
    rate = 2 * robot_cfg.base.wheel_radius_m * w / robot_cfg.base.track_width_m
    assert math.remainder(yaw - START[2], 2 * math.pi) == pytest.approx(rate * 1.0, rel=0.02)
    assert math.hypot(x - START[0], y - START[1]) < 1e-3


def test_many_small_steps_keep_time(at_start):
    t0 = at_start.sim_time
    for _ in range(100):
        at_start.step(0.0033, (0.0, 0.0), 0.0)  # not a multiple of the 2 ms timestep
    assert at_start.sim_time - t0 == pytest.approx(0.33, abs=0.0021)


@pytest.mark.parametrize(
    ("pose", "axis", "limit"),
    [
        ((3.0, 1.0, -math.pi / 2), 1, 0.30),  # towards the south wall (y = 0)
        ((4.0, 2.2, math.pi / 2), 1, 3.1 - 0.30),  # towards the island's south face (y = 3.1)
    ],
)
def test_obstacles_stop_the_base(at_start, robot_cfg, pose, axis, limit):
    at_start.set_base_pose(*pose)
    at_start.step(0.01, (0.0, 0.0), 0.0)
    assert at_start.base_contacts() == []  # evaluation's contact check: nothing touched yet
    w = 0.8 / robot_cfg.base.wheel_radius_m  # 0.8 m/s
    for _ in range(300):  # 3 s: would travel 2.4 m without the obstacle
        at_start.step(0.01, (w, w), 0.0)
    p = at_start.base_pose()
    gap = abs(p[axis] - limit)
    assert gap < 0.02, p  # stopped at the obstacle, not through it
    assert abs(at_start.base_velocity()[0]) < 0.05
    touched = at_start.base_contacts()
    assert touched, "pressed against the obstacle, the base reports no contact"
    if axis == 1 and limit > 1.0:
        assert any("island" in t for t in touched), touched


def test_set_base_pose_rejects_collisions(at_start):
    with pytest.raises(PoseInCollision, match="island"):
        at_start.set_base_pose(4.0, 3.6, 0.0)
    with pytest.raises(PoseInCollision, match="room boundary"):
        at_start.set_base_pose(0.1, 3.0, 0.0)
    assert at_start.base_pose() == pytest.approx(START[:2] + (math.remainder(START[2], 2 * math.pi),))


def test_bad_start_and_distortion_are_rejected(kitchen, robot_cfg):
    with pytest.raises(PoseInCollision, match="dining table"):
        SimWorld(kitchen, robot_cfg, start=(8.8, 2.6, 0.0))
    cams = [
        c.model_copy(update={"distortion": (0.1, 0, 0, 0, 0)}) if c.name == "left" else c
        for c in robot_cfg.cameras
    ]
    with pytest.raises(ConfigError, match=r"cameras\[1\]\.distortion"):
        SimWorld(kitchen, robot_cfg.model_copy(update={"cameras": cams}))


def test_step_rejects_bad_input(at_start):
    with pytest.raises(ValueError, match="dt"):
        at_start.step(-0.1, (0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        at_start.step(0.1, (math.nan, 0.0), 0.0)


# -- ground truth ---------------------------------------------------------------------------------


def test_boxes_2d_from_segmentation(kitchen):
    seg = np.full((40, 60), -1, np.int32)
    seg[5:10, 20:31] = 3  # 55 pixels
    seg[30:32, 0:5] = 7  # 10 pixels
    boxes = boxes_2d(seg, kitchen, min_pixels=20)
    assert boxes == {kitchen.objects[3].name: (20, 5, 30, 9)}
    assert len(boxes_2d(seg, kitchen, min_pixels=1)) == 2
    seg[0, 0] = len(kitchen.objects)
    with pytest.raises(ValueError, match="outside"):
        boxes_2d(seg, kitchen)


def test_3d_boxes_are_tight_after_yaw(kitchen):
    obj = kitchen.object("microwave")  # yaw -90: its 0.38 m depth runs along y
    lo, hi = object_box_3d(obj)
    ext = hi - lo
    assert ext[1] == pytest.approx(obj.size_m[0], abs=0.02) and ext[0] == pytest.approx(
        obj.size_m[1], abs=0.02
    )
    assert lo[2] == pytest.approx(obj.pos[2]) and hi[2] <= obj.pos[2] + obj.size_m[2] + 1e-9
    turned = obj.model_copy(update={"yaw_deg": 45.0})
    lo45, hi45 = object_box_3d(turned)
    assert (hi45 - lo45)[0] > ext[0]  # a diagonal footprint is wider


# -- camera rig -----------------------------------------------------------------------------------


def test_rig_frames(at_start, robot_cfg):
    at_start.set_torso_height(0.2)
    rig = SimCameraRig(at_start, robot_cfg, downscale=DS)
    frames, truth = rig.capture_with_truth()
    assert frames.stamp == pytest.approx(at_start.sim_time) and frames.torso_height == pytest.approx(0.2)
    assert set(frames.frames) == set(robot_cfg.camera_names) == set(truth.seg)
    for n, f in frames.frames.items():
        c = robot_cfg.camera(n)
        assert f.rgb.shape == (c.height // DS, c.width // DS, 3) and f.depth.shape == truth.seg[n].shape
        np.testing.assert_allclose(f.K, c.intrinsics.matrix(1 / DS))
        valid = f.depth[f.depth > 0]
        assert valid.min() >= c.depth.min_m and valid.max() <= c.depth.max_m
        assert f.stamp == frames.stamp
    assert truth.base_pose == pytest.approx(at_start.base_pose())
    with pytest.raises(ValueError, match="does not divide"):
        check_downscale(robot_cfg, 7)


def test_rig_depth_range_cuts_far_and_near(at_start, robot_cfg):
    rig = SimCameraRig(at_start, robot_cfg, downscale=8)
    raw, _ = render(at_start, "left", ds=8)
    got = rig.capture().frames["left"].depth
    c = robot_cfg.camera("left")
    inside = (raw.depth >= c.depth.min_m) & (raw.depth <= c.depth.max_m)
    np.testing.assert_array_equal(got[inside], raw.depth[inside])
    assert (got[~inside] == 0).all()


def test_depth_noise_model():
    rng = np.random.default_rng(1)
    depth = np.full((200, 200), 2.0, np.float32)
    depth[:, 100:] = 4.0  # an edge between columns 99 and 100
    noisy = DepthNoise(sigma_rel=0.01, dropout=0.1, edge_jump_rel=0.05).apply(depth, rng)
    assert (noisy[:, 99:101] == 0).all()  # edge pixels dropped
    left = noisy[:, :99][noisy[:, :99] > 0]
    assert left.std() == pytest.approx(0.02, rel=0.1)  # 1 % of 2 m
    assert np.mean(noisy[:, :99] == 0) == pytest.approx(0.1, abs=0.02)
    with pytest.raises(ValueError, match="dropout"):
        DepthNoise(dropout=1.5)


# -- the kitchen scene ----------------------------------------------------------------------------


def _footprint_distance(p: np.ndarray, item) -> float:
    """Distance from floor point ``p`` (2,) to the yawed footprint rectangle of ``item`` (0 inside)."""
    c, s = math.cos(math.radians(item.yaw_deg)), math.sin(math.radians(item.yaw_deg))
    d = p - np.asarray(item.pos[:2])
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    excess = np.maximum(np.abs(local) - np.asarray(item.size_m[:2]) / 2, 0.0)
    return float(np.hypot(*excess))


def test_kitchen_layout(kitchen, robot_cfg):
    assert kitchen.room.area_m2 >= 70
    assert set(REQUIRED_OBJECTS["kitchen"]) <= {o.name for o in kitchen.objects}
    for name in REQUIRED_OBJECTS["kitchen"]:
        assert 2 <= len(kitchen.object(name).descriptions) <= 4, name
    W, D = kitchen.room.size_m
    obstacles = [*kitchen.furniture, *(o for o in kitchen.objects if o.pos[2] == 0)]
    r = robot_cfg.base.footprint_radius_m
    for tname, trav in kitchen.traversals.items():
        for p in trav.passes:
            for wp in np.asarray(p.waypoints):
                wall = min(wp[0], W - wp[0], wp[1], D - wp[1])
                furn = min(_footprint_distance(wp, f) for f in obstacles)
                assert min(wall, furn) >= 0.45, (tname, wp.tolist())
            for q in pass_polyline(p):  # the straight segments between waypoints stay clear too
                clear = min(min(_footprint_distance(q, f) for f in obstacles), q[0], W - q[0], q[1], D - q[1])
                assert clear >= r + 0.1, (tname, q.tolist())
    assert {"default", "lines", "loop"} <= set(kitchen.traversals)


def test_kitchen_objects_stand_on_surfaces(kitchen):
    W, D = kitchen.room.size_m
    for o in kitchen.objects:
        if o.shape in ("board", "clock"):  # wall items: the back (local -x face) touches a wall
            assert min(o.pos[0], W - o.pos[0], o.pos[1], D - o.pos[1]) <= o.size_m[0] / 2 + 1e-6, o.name
            continue
        if o.pos[2] == 0:
            assert all(_footprint_distance(np.asarray(o.pos[:2]), f) > 0 for f in kitchen.furniture), o.name
            continue
        ok = False
        for f in kitchen.furniture:
            c, s = math.cos(math.radians(f.yaw_deg)), math.sin(math.radians(f.yaw_deg))
            d = np.asarray(o.pos[:2]) - np.asarray(f.pos[:2])
            lx, ly = c * d[0] + s * d[1], -s * d[0] + c * d[1]
            for sup in support_surfaces(f):
                x0, x1, y0, y1 = sup.rect
                if x0 <= lx <= x1 and y0 <= ly <= y1 and abs(f.pos[2] + sup.z - o.pos[2]) < 1e-6:
                    ok = True
        assert ok, f"{o.name} at {o.pos} stands on no surface"


def test_kitchen_default_traversal_sees_every_object(kitchen, robot_cfg):
    """Every required object shows up (>= 20 pixels at native / 8) in some camera along the route."""
    world = SimWorld(kitchen, robot_cfg)
    seen: set[str] = set()
    with world:
        for p in kitchen.traversal().passes:
            world.set_torso_height(p.torso_m)
            path = pass_polyline(p, step_m=0.75)
            for a, b in zip(path[:-1], path[1:], strict=True):
                yaw = math.atan2(b[1] - a[1], b[0] - a[0])
                world.set_base_pose(float(a[0]), float(a[1]), yaw)
                outs = world.render_many([(c.name, c.width // 8, c.height // 8) for c in robot_cfg.cameras])
                for o in outs.values():
                    seen |= set(boxes_2d(o.seg, kitchen, min_pixels=20))
    assert set(REQUIRED_OBJECTS["kitchen"]) <= seen, set(REQUIRED_OBJECTS["kitchen"]) - seen


@pytest.mark.parametrize("name", scene_names())
def test_every_bundled_scene_builds_and_renders(name, robot_cfg):
    """Each scene compiles, its robot start is in free space, and the front camera sees an object."""
    scene = load_scene(name)
    with SimWorld(scene, robot_cfg) as world:
        out, _ = render(world, "front", ds=8)
    assert (out.depth > 0).mean() > 0.9  # walls, floor and ceiling enclose the view
    assert out.seg.max() >= 0
