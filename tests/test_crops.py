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
