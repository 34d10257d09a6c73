"""``legs eval recall``: object recall of the language field, with the LEGS / LERF protocol.

The map is built by the online mapper from a live scene traversal (the robot software sees only its
sensor records) or loaded from a folder an earlier run saved. Then, per scene:
- 15 queries, the scene's required objects (:data:`sim.scene.REQUIRED_OBJECTS`) by their plain names
  (all 3 words or fewer); for each, a random novel view in which the object is visible (a random
  robot pose 0.8-3.5 m from the object, facing it within ~0.3 rad, random torso height; the object
  covers >= ``min_box_pixels`` of the true segmentation at the tracking camera's native / 4, and the
  centre of its 3D box projects inside its 2D box: a view that cuts the object's centre off, where a
  perfect answer would fail, is no test);
  success when the query's argmax point (the best candidate, whether or not it clears the NOT_FOUND
  threshold) projects inside the object's ground-truth 2D box in that view;
- 10 queries for objects absent from the scene (other scenes' required objects this scene lacks,
  under any of its objects' names and descriptions: the grocery's "bottled water" is a water
  bottle); a false positive is one answered ``found``.

Map and world frames: the mapper's map frame is its odometry frame; points are moved into the
simulator's world frame with the SE(3) Umeyama alignment of the tracking camera's keyframe positions
to their true positions (as ``legs eval recon``), stored as ``eval_alignment.json`` in a saved map.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hardware.config import RobotConfig
from mapping.language.crop_evidence import CropEvidence, index_keyframes, with_crop_evidence
from mapping.metrics import Alignment, ate
from skills.cli import EXIT_OK, UsageError, print_json

if TYPE_CHECKING:
    from mapping.language.query import LanguageMap

Log = Callable[[str], None]
ALIGNMENT_FILE = "eval_alignment.json"


@dataclass(frozen=True)
class RecallSettings:
    seed: int = 0
    n_absent: int = 10
    min_box_pixels: int = 60
    min_distance_m: float = 0.8
    max_distance_m: float = 3.5
    view_downscale: int = 4
    max_view_tries: int = 500


def _stems(text: str) -> frozenset[str]:
    """Lower-case words of ``text`` with a plural or participle ending cut ("bottled" and "bottle"
    -> "bottl", "rolls" -> "roll"); digits dropped ("toilet paper 4")."""
    out = set()
    for w in re.findall(r"[a-z]+", text.lower()):
        for suffix in ("ed", "es", "s", "e"):
            if len(w) > 4 and w.endswith(suffix):
                w = w[: -len(suffix)]
                break
        out.add(w)
    return frozenset(out)


def names_present(name: str, phrases: list[str]) -> bool:
    """Whether the query ``name`` names something a scene with objects described by ``phrases``
    (their names and descriptions) has: every word of it is in one phrase ("water bottle" in
    "bottled water", "cereal box" in a cereal's descriptions, "keyboard" in "laptop with a screen and
    keyboard")."""
    words = _stems(name)
    return any(words <= _stems(p) for p in phrases)


def absent_pool(scene_name: str, present: list[str]) -> list[str]:
    """Other scenes' required object names that scene ``scene_name`` does not contain: none
    :func:`names_present` in ``present`` (the scene's object names and descriptions), sorted."""
    from sim.scene import REQUIRED_OBJECTS

    others = {o for s, objs in REQUIRED_OBJECTS.items() if s != scene_name for o in objs}
    return sorted(o for o in others if not names_present(o, present))


def absent_objects(scene_name: str, present: list[str], n: int, rng: np.random.Generator) -> list[str]:
    """``n`` names drawn from :func:`absent_pool`."""
    pool = absent_pool(scene_name, present)
    if len(pool) < n:
        raise ValueError(f"only {len(pool)} absent object names for scene {scene_name!r}, need {n}")
    return [pool[i] for i in rng.choice(len(pool), n, replace=False)]


def random_view(world, scene, name: str, cfg: RobotConfig, rng: np.random.Generator, s: RecallSettings):
    """(T_world_cam (4, 4), K (3, 3), box (u0, v0, u1, v1)) of a random tracking-camera view in which
    object ``name`` is visible with its centre in view (see the module docstring), or None after
    ``max_view_tries``. Moves the simulated robot (evaluation)."""
    from sim.ground_truth import boxes_2d, object_box_3d
    from sim.world import PoseInCollision

    cam = cfg.camera(cfg.mapping.tracking_camera)
    w, h = cam.width // s.view_downscale, cam.height // s.view_downscale
    K = cam.intrinsics.matrix(1.0 / s.view_downscale)
    lo, hi = object_box_3d(scene.object(name))
    c = (lo + hi) / 2
    for _ in range(s.max_view_tries):
        d, a = rng.uniform(s.min_distance_m, s.max_distance_m), rng.uniform(0, 2 * math.pi)
        x, y = c[0] + d * math.cos(a), c[1] + d * math.sin(a)
        yaw = math.atan2(c[1] - y, c[0] - x) + rng.normal(0.0, 0.3)
        try:
            world.set_base_pose(x, y, yaw)
        except (PoseInCollision, ValueError):
            continue
        world.set_torso_height(float(rng.uniform(cfg.torso.min_height_m, cfg.torso.max_height_m)))
        r = world.render(cam.name, w, h)
        box = boxes_2d(r.seg, scene, min_pixels=s.min_box_pixels).get(name)
        if box is not None and _inside(project(c, r.T_world_cam, K), box):
            return r.T_world_cam, K, box
    return None


def project(point_world: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> tuple[int, int] | None:
    """Pixel (col, row) of a world point, None behind the camera. K is in the pixel-centre convention
    (:meth:`hardware.config.Intrinsics.matrix`): pixel i spans [i - 0.5, i + 0.5)."""
    p = np.linalg.inv(T_world_cam) @ np.append(point_world, 1.0)
    if p[2] <= 1e-6:
        return None
    u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
    return int(math.floor(u + 0.5)), int(math.floor(v + 0.5))


def _inside(pixel: tuple[int, int] | None, box: tuple[int, int, int, int]) -> bool:
    return pixel is not None and box[0] <= pixel[0] <= box[2] and box[1] <= pixel[1] <= box[3]


def evaluate_recall(
    cfg: RobotConfig,
    scene_name: str,
    lmap: LanguageMap,
    align: Alignment,
    s: RecallSettings,
    log: Log | None,
    evidence: tuple[CropEvidence, dict] | None = None,
) -> dict:
    """Run the protocol of the module docstring on ``lmap`` (map frame; ``align`` maps it to the world),
    each answer merged with the crop ``evidence`` (index, keyframe poses) when given, as the skill's
    world model does."""

    def query(name: str):
        res = lmap.query(name)
        if evidence is None:
            return res
        return with_crop_evidence(res, *evidence, cfg.language.found_threshold)

    from sim.scene import REQUIRED_OBJECTS, load_scene
    from sim.world import SimWorld

    scene = load_scene(scene_name)
    names = REQUIRED_OBJECTS.get(scene.name)
    if not names:
        raise KeyError(f"scene {scene.name!r} has no required objects; scenes are {sorted(REQUIRED_OBJECTS)}")
    rng = np.random.default_rng(s.seed)
    queries, latencies = [], []
    with SimWorld(scene, cfg) as world:
        for name in names:
            res = query(name)
            latencies.append(res.latency_ms)
            best = res.candidates[0]
            p_world = align.apply(best.point[None])[0]
            view = random_view(world, scene, name, cfg, rng, s)
            entry = {
                "query": name, "object": name, "found": res.found, "score": res.score, "scale": res.scale,
                "source": best.source,
                "point_world": p_world.tolist(), "latency_ms": res.latency_ms,
            }  # fmt: skip
            if view is None:
                entry |= {"success": False, "error": "no view with the object visible"}
            else:
                T, K, box = view
                px = project(p_world, T, K)
                entry |= {"success": _inside(px, box), "pixel": px, "box": list(box)}
            queries.append(entry)
            if log is not None:
                log(f"{name!r}: success {entry['success']} found {res.found} score {res.score:.3f}")
    absent = []
    # a generator of their own: the absent names must not change with how many tries the views took
    absent_rng = np.random.default_rng([s.seed, 1])
    phrases = [p for o in scene.objects for p in (o.name, *o.descriptions)]
    for name in absent_objects(scene.name, phrases, s.n_absent, absent_rng):
        res = query(name)
        latencies.append(res.latency_ms)
        source = res.candidates[0].source if res.candidates else None
        absent.append({"query": name, "found": res.found, "score": res.score, "source": source})
    return {
        "scene": scene.name,
        "successes": sum(q["success"] for q in queries),
        "total": len(queries),
        "found": sum(q["found"] for q in queries),
        "false_positive_rate": sum(a["found"] for a in absent) / len(absent),
        "found_threshold": lmap.lang.found_threshold,
        "queries": queries,
        "absent": absent,
        "query_latency_ms": {"median": float(np.median(latencies)), "max": float(np.max(latencies))},
        "n_gaussians": len(lmap),
        "crop_evidence": evidence is not None,
        "cache_energy": lmap.cache_energy,
    }


def _alignment_json(align: Alignment) -> dict:
    return {"R": align.R.tolist(), "t": align.t.tolist(), "scale": align.scale}


def load_alignment(map_dir: Path) -> Alignment:
    path = Path(map_dir) / ALIGNMENT_FILE
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} missing: --map takes a folder saved by `legs eval recall --save-map`"
        )
    d = json.loads(path.read_text())
    return Alignment(np.array(d["R"]), np.array(d["t"]), float(d["scale"]))


def build_map(
    cfg: RobotConfig,
    records,
    *,
    train_s: float,
    save_to: Path | None,
    log: Callable[[str], None] = lambda line: None,
) -> tuple[LanguageMap, Alignment, dict, tuple[CropEvidence, dict]]:
    """Map ``records`` (robot records with :class:`~sim.frame_source.CaptureTruth` interleaved, from a
    live traversal or a recording) with language on, train ``train_s`` more, align the map to the
    truth; optionally save it with the alignment; also index the keyframes' crop evidence (with their
    poses). Progress goes to ``log``."""
    from hardware.bag import TorsoReading
    from hardware.interfaces import Odometry, RigFrames
    from mapping.language.query import LanguageMap
    from mapping.mapper import Mapper
    from sim.frame_source import CaptureTruth
    from skills.world_model import WorldModelSettings

    with tempfile.TemporaryDirectory(prefix="legs-recall-") as work:
        mapper = Mapper(cfg, work)
        truth: dict[float, CaptureTruth] = {}
        t0 = time.monotonic()
        n_frames = 0
        mapper.start_training()
        try:
            for rec in records:
                if isinstance(rec, CaptureTruth):
                    truth[rec.stamp] = rec
                elif isinstance(rec, Odometry):
                    mapper.add_odometry(rec)
                elif isinstance(rec, RigFrames):
                    mapper.add_frames(rec)
                    n_frames += 1
                    if n_frames % 25 == 0:
                        st = mapper.stats()
                        log(
                            f"mapped {n_frames} captures in {time.monotonic() - t0:.0f} s: {st.keyframes} "
                            f"keyframes, {st.gaussians} Gaussians, {mapper.language.step_count} field steps"
                        )
                elif not isinstance(rec, TorsoReading):
                    raise TypeError(f"unexpected record {type(rec).__name__}")
            stream_s = time.monotonic() - t0
            mapper.finish()
            mapper.language.pyramid.wait()
            log(
                f"all {n_frames} captures mapped in {time.monotonic() - t0:.0f} s; "
                f"training {train_s:.0f} s more"
            )
            steps0, lang0, t1 = mapper.trainer.step_count, mapper.language.step_count, time.monotonic()
            # As the skill does while the robot stands still: the splat has little new to learn.
            mapper.trainer.co_trainer_repeat = WorldModelSettings().still_language_repeat
            time.sleep(train_s)
            train_rates = {
                "splat_it_per_s": (mapper.trainer.step_count - steps0) / max(time.monotonic() - t1, 1e-9),
                "language_it_per_s": (mapper.language.step_count - lang0) / max(time.monotonic() - t1, 1e-9),
            }
        finally:
            mapper.stop_training()
        lang = mapper.language
        if lang.field is None:
            raise RuntimeError(f"the language field never trained ({mapper.stats().to_dict()})")
        cam = cfg.mapping.tracking_camera
        poses, stamps = mapper.backend.camera_poses(), mapper.keyframe_stamps()
        pairs = [
            (poses[k][cam], truth[stamps[k]].T_world_cam[cam]) for k in sorted(poses) if stamps[k] in truth
        ]
        if len(pairs) < 3:
            raise RuntimeError(f"only {len(pairs)} keyframes with ground truth: cannot align the map")
        err, align = ate(np.array([p for p, _ in pairs]), np.array([r for _, r in pairs]))
        if save_to is not None:
            mapper.save(save_to)
            (Path(save_to) / ALIGNMENT_FILE).write_text(json.dumps(_alignment_json(align)))
        st = mapper.stats()
        info = {
            "stream_s": stream_s, "train_s": train_s, "keyframes": st.keyframes, "gaussians": st.gaussians,
            "splat_steps": st.training_steps, "language_steps": lang.step_count, "ate_cm": 100 * err.rmse,
            **train_rates,
        }  # fmt: skip
        lmap = LanguageMap(mapper.gaussians(), lang.field, lang.encoder, cfg.language)
        evidence = CropEvidence(lang.encoder, list(cfg.language.negatives))
        poses = index_keyframes(evidence, lang.pyramid, dict(mapper.trainer.store.keyframes))
        lang.stop()
    return lmap, align, info, (evidence, poses)


def register_recall(esub: argparse._SubParsersAction) -> None:
    """The ``recall`` subcommand of ``legs eval``."""
    p = esub.add_parser(
        "recall",
        help="object recall of the language field (15 queries, novel views), absent-object false positives",
        description="Map a scene traversal live with the language field (or load --map, saved by an earlier "
        "--save-map), then query the scene's 15 required objects and 10 absent ones; see sim/eval_recall.py "
        "for the protocol. Progress goes to stderr.",
    )
    p.add_argument("--scene", required=True, help="scene name (see `legs sim scenes`)")
    p.add_argument("--map", type=Path, help="evaluate this saved map (from --save-map) instead of mapping")
    p.add_argument(
        "--recording",
        type=Path,
        help="map a `legs sim record` folder (bag + ground_truth) instead of driving",
    )
    p.add_argument("--save-map", type=Path, help="save the map built here (with its alignment)")
    p.add_argument("--traversal", help="traversal name (default: the scene's default)")
    p.add_argument("--max-duration", type=float, default=None, help="end the traversal after S seconds")
    p.add_argument(
        "--train-seconds", type=float, default=60.0, help="training after the last frame (default 60)"
    )
    p.add_argument("--capture-hz", type=float, default=5.0, help="camera capture rate (default 5)")
    p.add_argument("--downscale", type=int, default=2, help="render at native / N (default 2)")
    p.add_argument("--seed", type=int, default=0, help="view and absent-object sampling seed")
    p.add_argument(
        "--field-only",
        action="store_true",
        help="answer from the language field alone (default: merged with the keyframes' crop evidence)",
    )
    p.add_argument(
        "--visible-only",
        action="store_true",
        help="only the keyframes that see a crop cluster's point vote on it (EvidenceConfig.visible_only)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=run_recall)


def run_recall(args: argparse.Namespace) -> int:
    import sys

    from hardware.config import load_robot_config

    if args.map is not None and (
        args.save_map is not None or args.traversal or args.max_duration is not None
    ):
        raise UsageError("--map evaluates a saved map: --save-map, --traversal and --max-duration build one")
    if not (math.isfinite(args.train_seconds) and args.train_seconds >= 0):
        raise UsageError(f"--train-seconds must be a finite number >= 0, got {args.train_seconds}")
    cfg = load_robot_config()

    def log(line: str) -> None:
        print(f"[eval recall] {line}", file=sys.stderr, flush=True)

    if args.map is not None:
        from mapping.language.encoders import load_encoder
        from mapping.language.persistence import load_crop_evidence, load_language_map

        if not args.map.is_dir():
            raise UsageError(f"--map {args.map} is not a folder")
        align = load_alignment(args.map)
        encoder = load_encoder(cfg.language)
        lmap = load_language_map(args.map, cfg.language, encoder)
        evidence = load_crop_evidence(args.map, cfg.language, encoder)
        info = {"map": str(args.map)}
    else:
        ended: list[str] = []
        if args.recording is not None:
            from sim.eval_recon import recording_records

            summary = args.recording / "summary.json"
            rec_scene = json.loads(summary.read_text()).get("scene") if summary.is_file() else None
            if rec_scene not in (None, args.scene):
                raise UsageError(f"--recording {args.recording} is of scene {rec_scene!r}, not {args.scene}")

            records = recording_records(args.recording, cfg)
        else:
            from sim.frame_source import scene_frames

            records = scene_frames(
                cfg, scene=args.scene, traversal=args.traversal, capture_hz=args.capture_hz,
                downscale=args.downscale, max_duration_s=args.max_duration, with_truth=True, log=log,
                on_end=ended.append,
            )  # fmt: skip
        lmap, align, info, evidence = build_map(
            cfg, records, train_s=args.train_seconds, save_to=args.save_map, log=log
        )
        # why the live traversal ended ("completed", "time limit", "hardware fault: ..."): a map of
        # a traversal cut short must not pass for a complete one
        info["traversal_end"] = ended[0] if ended else None
    settings = RecallSettings(seed=args.seed)
    evidence = None if args.field_only else evidence
    if evidence is not None and args.visible_only:
        evidence[0].config = replace(evidence[0].config, visible_only=True)
    result = evaluate_recall(cfg, args.scene, lmap, align, settings, log, evidence)
    result["mapping"] = info
    if args.json:
        print_json(result)
    else:
        print(
            f"{result['scene']}: {result['successes']}/{result['total']} localized, "
            f"false-positive rate {result['false_positive_rate']:.2f}"
        )
    return EXIT_OK
