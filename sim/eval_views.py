"""View-level evaluation of an encoder the way the mapper uses it: whole crop pyramids of rendered views.

The held-out crop metrics of ``scripts/train_compact_encoder.py`` score crops cut around objects and
labelled only where the object dominates; the language field and the crop evidence instead see a
keyframe's whole crop pyramid (a grid of squares at 7 scales, most of them not centred on anything).
This module renders random views (:func:`sim.crops.random_views`, a seed of its own), embeds each
view's pyramid with the robot's crop-pyramid settings and scores every queried name of the scene
with LERF relevancy against the canonical negatives. Per visible queried object (at least
``MIN_OBJECT_PIXELS`` pixels) and view:

- ``own``: the best relevancy of the object's name over the crops centred inside its 2D box that are
  at most 3x its box's larger side (the crop evidence's vote of that keyframe);
- ``other``: the best relevancy of the scene's other queried names over the same crops (would a query
  for something else fire on this object?);

and per view and queried name *not* visible in it, whether the name's best relevancy anywhere in the
view reaches the evidence's ``min_relevancy`` (a false alarm); likewise for the other scenes'
queried names that this scene lacks (the absent objects of ``legs eval recall``: an absent false
alarm). Evaluation only: the segmentation image picks the boxes; the encoder sees pixels.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from hardware.config import RobotConfig
from mapping.language.encoders.base import Encoder
from mapping.language.pyramid import embed_pyramid
from mapping.language.relevancy import relevancy_from_dots
from sim.crops import MIN_OBJECT_PIXELS, object_centres, random_views
from sim.eval_recall import absent_pool
from sim.ground_truth import boxes_2d
from sim.scene import REQUIRED_OBJECTS, Scene
from sim.world import SimWorld

DISTANCE_BINS_M = ((0.0, 2.0), (2.0, 3.2), (3.2, 4.5), (4.5, 99.0))
EXTENT_BINS_PX = ((0, 10), (10, 20), (20, 40), (40, 10_000))


@dataclass(frozen=True)
class ObjectView:
    """One queried object seen in one view: its name, camera-to-centre ``distance_m``, 2D box larger
    side ``extent_px``, and the ``own`` / ``other`` best relevancies (see the module docstring)."""

    scene: str
    name: str
    distance_m: float
    extent_px: int
    own: float
    other: float


@dataclass(frozen=True)
class ViewResult:
    """Per-view outcome: the visible queried objects and, for each queried name not visible and for
    each other scene's queried name this scene lacks (``foreign``), whether it fired (best relevancy
    >= ``min_relevancy`` somewhere in the view)."""

    objects: list[ObjectView]
    absent_names: int
    false_alarms: int
    foreign_names: int = 0
    foreign_false_alarms: int = 0


def evaluate_views(
    encoder: Encoder,
    scene: Scene,
    robot: RobotConfig,
    n_views: int,
    *,
    seed: int,
    max_distance_m: float = 5.0,
    min_relevancy: float = 0.5,
    see_queried: int = 0,
    progress: Callable[[int], None] | None = None,
) -> list[ViewResult]:
    """Render ``n_views`` random views of ``scene`` and score their crop pyramids (module docstring);
    ``see_queried``: see :func:`sim.crops.random_views`."""
    cp = robot.language.crop_pyramid
    names = list(REQUIRED_OBJECTS[scene.name])
    # The absent names of `legs eval recall`: none that names something here ("water bottle" where
    # there is "bottled water"), judged on the objects' names and descriptions alike.
    foreign = absent_pool(scene.name, [p for o in scene.objects for p in (o.name, *o.descriptions)])
    q = torch.from_numpy(np.asarray(encoder.encode_text(names + foreign), np.float32))  # (Q + F, D)
    neg = torch.from_numpy(np.asarray(encoder.encode_text(list(robot.language.negatives)), np.float32))
    index = {o.name: i for i, o in enumerate(scene.objects)}
    centres = object_centres(scene)
    out: list[ViewResult] = []
    with SimWorld(scene, robot) as world:
        rng = np.random.default_rng(seed)
        for view in random_views(world, robot, n_views, rng, max_distance_m, see_queried=see_queried):
            r = view.render
            pyr = embed_pyramid(r.rgb, encoder, cp.n_scales, cp.min_scale, cp.max_scale)
            u, v, side, emb = [], [], [], []
            for lv, grid in zip(pyr.levels, pyr.grids, strict=True):
                uu, vv = np.meshgrid(lv.centers_u, lv.centers_v)
                u.append(uu.ravel())
                v.append(vv.ravel())
                side.append(np.full(uu.size, lv.kernel))
                emb.append(torch.as_tensor(grid).reshape(-1, grid.shape[-1]).float())
            u_a, v_a, side_a = map(np.concatenate, (u, v, side))
            e = torch.cat(emb)
            rel = relevancy_from_dots(e @ q.T, (e @ neg.T).max(1, keepdim=True).values).numpy()
            rel, rel_foreign = rel[:, : len(names)], rel[:, len(names) :]  # (n, Q), (n, F)
            boxes = boxes_2d(r.seg, scene, MIN_OBJECT_PIXELS)
            objects = []
            for j, name in enumerate(names):
                if name not in boxes:
                    continue
                u0, v0, u1, v1 = boxes[name]
                extent = max(u1 - u0 + 1, v1 - v0 + 1)
                inside = (u_a >= u0) & (u_a <= u1) & (v_a >= v0) & (v_a <= v1) & (side_a <= 3 * extent)
                if not inside.any():
                    continue
                others = np.delete(rel[inside], j, axis=1)
                dist = float(np.linalg.norm(centres[index[name]] - r.T_world_cam[:3, 3]))
                objects.append(
                    ObjectView(
                        scene.name, name, dist, extent, float(rel[inside, j].max()), float(others.max())
                    )
                )
            absent = [j for j in range(len(names)) if names[j] not in boxes]
            fired = int((rel[:, absent].max(0) >= min_relevancy).sum()) if absent else 0
            foreign_fired = int((rel_foreign.max(0) >= min_relevancy).sum()) if foreign else 0
            out.append(ViewResult(objects, len(absent), fired, len(foreign), foreign_fired))
            if progress is not None and len(out) % 25 == 0:
                progress(len(out))
    return out


def _stats(obs: list[ObjectView], threshold: float) -> dict:
    own = np.array([o.own for o in obs])
    other = np.array([o.other for o in obs])
    return {
        "n": len(obs),
        "own_mean": float(own.mean()),
        "own_ge_threshold": float((own >= threshold).mean()),
        "other_ge_0.5": float((other >= 0.5).mean()),
    }


def summarize(results: list[ViewResult], threshold: float) -> dict:
    """Totals, by distance and by box size, per object, and the false-alarm rates, of the scene's
    names not in view and of the other scenes' names (``threshold`` is the query's found threshold:
    ``own_ge_threshold`` is the share of views whose vote alone would pass)."""
    obs = [o for r in results for o in r.objects]
    if not obs:
        return {"views": len(results), "object_views": 0}
    out: dict = {"views": len(results), **_stats(obs, threshold)}
    out["false_alarm_rate"] = sum(r.false_alarms for r in results) / max(
        sum(r.absent_names for r in results), 1
    )
    out["absent_false_alarm_rate"] = sum(r.foreign_false_alarms for r in results) / max(
        sum(r.foreign_names for r in results), 1
    )
    for key, bins, attr in (
        ("by_distance_m", DISTANCE_BINS_M, "distance_m"),
        ("by_extent_px", EXTENT_BINS_PX, "extent_px"),
    ):
        out[key] = {
            f"{lo:g}-{hi:g}": _stats(sel, threshold)
            for lo, hi in bins
            if (sel := [o for o in obs if lo <= getattr(o, attr) < hi])
        }
    names = sorted({(o.scene, o.name) for o in obs})
    out["per_object_own_mean"] = {
        f"{s}/{n}": round(float(np.mean([o.own for o in obs if (o.scene, o.name) == (s, n)])), 3)
        for s, n in names
    }
    return out


def records(results: list[ViewResult]) -> list[dict]:
    """The per-object-view records as plain dicts (for a JSON report)."""
    return [asdict(o) for r in results for o in r.objects]
