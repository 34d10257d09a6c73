"""Whole-pyramid encoder evaluation (sim/eval_views.py) and the training crops' distances (sim/crops.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hardware.config import load_robot_config
from mapping.language.encoders.compact import INPUT_SIZE, CompactEncoder
from sim.crops import build_classes, object_centres, render_crops
from sim.eval_views import ObjectView, ViewResult, evaluate_views, summarize
from sim.scene import REQUIRED_OBJECTS, load_scene


class _Blind:
    """An encoder that sees nothing: every crop embeds to one vector, unlike any text."""

    def __init__(self, dim: int, text) -> None:
        self.dim, self._text = dim, text

    def encode_images(self, crops: np.ndarray) -> np.ndarray:
        out = np.zeros((len(crops), self.dim), np.float32)
        out[:, 0] = 1.0
        return out

    def encode_text(self, texts: list[str]) -> np.ndarray:
        return self._text(texts)


def test_summarize_bins_and_rates() -> None:
    obs = [
        ObjectView("s", "a", 1.0, 8, 0.9, 0.1),
        ObjectView("s", "a", 3.0, 30, 0.5, 0.6),
        ObjectView("s", "b", 5.0, 50, 0.2, 0.7),
    ]
    out = summarize([ViewResult(obs[:2], 4, 1, 20, 3), ViewResult(obs[2:], 6, 0, 20, 1)], threshold=0.55)
    assert out["n"] == 3 and out["views"] == 2
    assert out["own_ge_threshold"] == pytest.approx(1 / 3)
    assert out["other_ge_0.5"] == pytest.approx(2 / 3)
    assert out["false_alarm_rate"] == pytest.approx(0.1)
    assert out["absent_false_alarm_rate"] == pytest.approx(0.1)
    assert set(out["by_distance_m"]) == {"0-2", "2-3.2", "4.5-99"}
    assert out["by_extent_px"]["0-10"]["n"] == 1
    assert out["per_object_own_mean"] == {"s/a": 0.7, "s/b": 0.2}
    assert summarize([], 0.55) == {"views": 0, "object_views": 0}


def test_bundled_encoder_beats_a_blind_one_on_whole_pyramids() -> None:
    """The bundled encoder's vote for the seen object's name beats its votes for the other names, and
    a blind encoder's; the distances are real camera-to-object distances."""
    robot, scene = load_robot_config(), load_scene("kitchen")
    enc = CompactEncoder()
    res = evaluate_views(enc, scene, robot, 6, seed=3)
    obs = [o for r in res for o in r.objects]
    assert len(obs) >= 4
    assert {o.name for o in obs} <= set(REQUIRED_OBJECTS["kitchen"])
    assert all(0.5 < o.distance_m < 8 and o.extent_px > 0 for o in obs)
    s = summarize(res, robot.language.found_threshold)
    assert s["own_mean"] > 0.6 and s["own_ge_threshold"] > s["other_ge_0.5"]
    blind = summarize(evaluate_views(_Blind(enc.dim, enc.encode_text), scene, robot, 6, seed=3), 0.55)
    assert blind["n"] == s["n"]  # the same views
    assert blind["own_ge_threshold"] < s["own_ge_threshold"]
    # Every view scores all the other scenes' names this scene lacks.
    assert all(r.foreign_names > 20 for r in res) and 0 <= s["absent_false_alarm_rate"] < 0.5


def test_training_crops_record_their_distance() -> None:
    robot, scene = load_robot_config(), load_scene("kitchen")
    classes = build_classes([scene])
    near = render_crops(
        scene, robot, classes, 12, seed=1, size=INPUT_SIZE, heldout_fraction=0.25, max_distance_m=1.5
    )
    far = render_crops(
        scene, robot, classes, 12, seed=1, size=INPUT_SIZE, heldout_fraction=0.25, max_distance_m=5.0
    )
    for cs in (near, far):
        obj = ~cs.generic
        assert obj.any() and np.isfinite(cs.distance[obj]).all()
        assert np.isnan(cs.distance[cs.generic]).all()
        assert cs.heldout.any() and not cs.heldout.all()
    # Aimed views stand 0.8 m to max_distance_m from their target: farther views on average.
    assert np.median(far.distance[~far.generic]) > np.median(near.distance[~near.generic])
    assert object_centres(scene).shape == (len(scene.objects), 3)
