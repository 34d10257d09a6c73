"""Training-crop sampling (sim/crops.py): which objects of a crowded view get crops."""

from __future__ import annotations

import numpy as np

from mapping.language.encoders.compact import INPUT_SIZE
from sim.crops import _Sampler, build_classes
from sim.scene import REQUIRED_OBJECTS, load_scene


def test_a_crowded_view_keeps_the_queried_objects() -> None:
    """A store shelf shows far more items than a view's crop budget (``max_objects``); the queried
    objects must not be cut at random (a random 3 of these 12 keep both queried ones in 1 view of 22)."""
    scene = load_scene("grocery")
    classes = build_classes([scene])
    names = [o.name for o in scene.objects]
    queried = [names.index(n) for n in REQUIRED_OBJECTS["grocery"][:2]]
    others = [i for i, n in enumerate(names) if n not in REQUIRED_OBJECTS["grocery"]][:10]
    assert len(others) == 10
    H, W = 120, 400
    seg = np.full((H, W), -1, np.int32)
    for k, i in enumerate(others + queried):  # a shelf row: twelve 16 x 30 px items, 16 px apart
        seg[40:70, 8 + 32 * k : 24 + 32 * k] = i
    rgb = np.zeros((H, W, 3), np.uint8)
    reg = np.full((H, W), -1, np.int32)
    for seed in range(5):
        sampler = _Sampler(classes, scene, np.random.default_rng(seed))
        _, _, generic, objects = sampler.sample(rgb, seg, reg, 8, 0, 3, INPUT_SIZE)
        kept = {o for o, g in zip(objects, generic, strict=True) if not g}
        assert set(queried) <= kept, f"seed {seed}: kept {sorted(kept)}"
        assert len(kept) <= 3


def test_views_aimed_at_queried_objects_can_be_made_to_see_them() -> None:
    """Grocery items sit on shelves and in coolers, hidden from most bearings: the egg carton showed in
    2 of 200 views aimed at random. ``see_queried`` re-aims until the aimed object shows."""
    from hardware.config import load_robot_config
    from sim.crops import MIN_OBJECT_PIXELS, random_views
    from sim.world import SimWorld

    robot = load_robot_config()
    scene = load_scene("grocery")
    queried = [i for i, o in enumerate(scene.objects) if o.name in REQUIRED_OBJECTS["grocery"]]
    shown = {}
    for see in (0, 10):
        with SimWorld(scene, robot) as world:
            views = list(random_views(world, robot, 40, np.random.default_rng(3), 5.0, see_queried=see))
        counts = [np.bincount(v.render.seg[v.render.seg >= 0], minlength=len(scene.objects)) for v in views]
        shown[see] = sum(int((c[queried] >= MIN_OBJECT_PIXELS).any()) for c in counts)
        assert len(views) == 40
    # Half the views are aimed at a queried object: re-aimed, nearly all of those show one.
    assert shown[10] >= 0.65 * 40 and shown[10] > shown[0], shown
