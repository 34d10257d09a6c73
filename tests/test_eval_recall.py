"""The recall protocol's geometry (sim.eval_recall): the novel views it picks and how it projects an
answer into them. The map-building part is exercised by the mission and map tests."""

from __future__ import annotations

import numpy as np
import pytest

from sim.eval_recall import RecallSettings, absent_objects, names_present, project, random_view
from sim.ground_truth import object_box_3d
from sim.scene import REQUIRED_OBJECTS, load_scene


def _unproject(u: float, v: float, z: float, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    x = np.array([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z, 1.0])
    return (T_world_cam @ x)[:3]


def test_project_uses_the_pixel_centre_convention_of_the_intrinsics(robot_cfg):
    K = robot_cfg.camera("front").intrinsics.matrix(0.25)
    T = np.eye(4)
    for u, v in [(10, 20), (100, 60), (0, 0)]:
        for du, dv in [(-0.45, -0.45), (0.0, 0.0), (0.45, 0.45), (-0.45, 0.45)]:
            # pixel (u, v) spans [u - 0.5, u + 0.5) x [v - 0.5, v + 0.5)
            assert project(_unproject(u + du, v + dv, 2.0, K, T), T, K) == (u, v)
    assert project(np.array([0.0, 0.0, -1.0]), T, K) is None  # behind the camera


@pytest.fixture(scope="module")
def kitchen_world(robot_cfg):
    from sim.world import SimWorld

    scene = load_scene("kitchen")
    with SimWorld(scene, robot_cfg) as world:
        yield scene, world


def test_novel_views_show_the_object_centre_and_project_like_the_renderer(kitchen_world, robot_cfg):
    scene, world = kitchen_world
    s = RecallSettings()
    cam = robot_cfg.camera(robot_cfg.mapping.tracking_camera)
    w, h = cam.width // s.view_downscale, cam.height // s.view_downscale
    rng = np.random.default_rng(5)  # a seed whose views would cut two centres off without the rule
    for name in REQUIRED_OBJECTS["kitchen"]:
        view = random_view(world, scene, name, robot_cfg, rng, s)
        assert view is not None, name
        T_world_cam, K, (u0, v0, u1, v1) = view
        # a perfect answer, the centre of the object's 3D box, would succeed in this view
        lo, hi = object_box_3d(scene.object(name))
        u, v = project((lo + hi) / 2, T_world_cam, K)
        assert u0 <= u <= u1 and v0 <= v <= v1, (name, (u, v), (u0, v0, u1, v1))
        # The world still stands at the view's pose: a surface point of the object, back-projected
        # from a pixel of its segmentation with the rendered depth, projects onto that pixel.
        r = world.render(cam.name, w, h)
        idx = scene.objects.index(scene.object(name))
        vs, us = np.nonzero((r.seg == idx) & (r.depth > 0))
        assert len(us) >= s.min_box_pixels
        assert us.min() == u0 and us.max() <= u1 and vs.min() >= v0 and vs.max() <= v1
        for k in np.linspace(0, len(us) - 1, 8).astype(int):
            p = _unproject(us[k], vs[k], float(r.depth[vs[k], us[k]]), K, T_world_cam)
            assert project(p, T_world_cam, K) == (us[k], vs[k])


def test_absent_objects_come_from_other_scenes_only():
    present = [o.name for o in load_scene("kitchen").objects]
    names = absent_objects("kitchen", present, 10, np.random.default_rng(0))
    assert len(set(names)) == 10 and not set(names) & set(present)
    with pytest.raises(ValueError, match="absent object names"):
        absent_objects("kitchen", present, 10_000, np.random.default_rng(0))


def test_absent_objects_are_not_present_under_another_name():
    """The grocery has "bottled water" and cereals described as "cereal box": neither "water bottle"
    nor "cereal box" is absent there, whatever the draw."""
    scene = load_scene("grocery")
    phrases = [p for o in scene.objects for p in (o.name, *o.descriptions)]
    assert names_present("water bottle", phrases) and names_present("cereal box", phrases)
    assert names_present("paper towel roll", phrases)  # "pack of paper towel rolls"
    assert not names_present("printer", phrases) and not names_present("red mug", phrases)
    for seed in range(20):
        names = absent_objects("grocery", phrases, 10, np.random.default_rng(seed))
        assert not {"water bottle", "cereal box", "paper towel roll"} & set(names)
