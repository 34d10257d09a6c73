"""``legs query "TEXT" --map DIR``: localize an object in a saved language-embedded map."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from hardware.config import DEFAULT_ROBOT_YAML, load_robot_config
from skills.cli import EXIT_OK, UsageError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "query",
        help="localize an object by name in a saved map",
        description="Load a map folder written by `legs map build` (Gaussians + language field), answer "
        "'where is TEXT?' with a 3D point in the map frame (argmax of neighbour-smoothed LERF relevancy), "
        "its score and scale, and the top candidates; found is false when the score is under robot.yaml "
        "language.found_threshold. --heatmap writes the relevancy seen from --camera-pose as a PNG.",
    )
    p.add_argument("text", help="what to find, e.g. 'red mug'")
    p.add_argument("--map", required=True, type=Path, help="map folder (with language/field.safetensors)")
    p.add_argument("--top-k", type=int, default=5, help="distinct candidates to report (default 5)")
    p.add_argument("--heatmap", type=Path, metavar="PNG", help="write the relevancy heatmap here")
    p.add_argument(
        "--camera-pose", type=Path, metavar="FILE", help="4x4 camera-to-world matrix (text, OpenCV optical)"
    )
    p.add_argument(
        "--camera", default=None, help="robot.yaml camera for the heatmap intrinsics (default: tracking)"
    )
    p.add_argument(
        "--size", type=int, nargs=2, metavar=("W", "H"),
        help="heatmap size (default: the camera's native size / mapping.image_downscale)",
    )  # fmt: skip
    p.add_argument(
        "--field-only",
        action="store_true",
        help="answer from the language field alone (default: merged with the keyframes' crop evidence)",
    )
    p.add_argument("--robot-yaml", default=str(DEFAULT_ROBOT_YAML), help="robot description to use")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=run_query)


def _camera_pose(path: Path) -> np.ndarray:
    try:
        T = np.loadtxt(path, dtype=np.float64)
    except (OSError, ValueError) as e:
        raise UsageError(f"--camera-pose {path}: not a readable 4x4 text matrix ({e})") from e
    if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise UsageError(f"--camera-pose {path}: expected a 4x4 rigid transform, got shape {T.shape}")
    return T


def run_query(args: argparse.Namespace) -> int:
    from mapping.language.crop_evidence import with_crop_evidence
    from mapping.language.encoders import load_encoder
    from mapping.language.persistence import has_field, load_crop_evidence, load_language_map

    if not args.text.strip():
        raise UsageError("the query text is empty")
    if args.top_k < 1:
        raise UsageError(f"--top-k must be >= 1, got {args.top_k}")
    if (args.heatmap is None) != (args.camera_pose is None):
        raise UsageError("--heatmap and --camera-pose go together")
    if not args.map.is_dir():
        raise UsageError(f"--map {args.map} is not a folder")
    if not has_field(args.map):
        raise UsageError(f"--map {args.map} has no language field (build it with language enabled)")
    cfg = load_robot_config(args.robot_yaml)
    cam = cfg.camera(args.camera or cfg.mapping.tracking_camera)  # KeyError lists the cameras
    T = _camera_pose(args.camera_pose) if args.camera_pose is not None else None
    encoder = load_encoder(cfg.language)
    lmap = load_language_map(args.map, cfg.language, encoder)
    result = lmap.query(args.text, top_k=args.top_k)
    if not args.field_only:
        evidence, poses = load_crop_evidence(args.map, cfg.language, encoder)  # loading, not the query
        result = with_crop_evidence(result, evidence, poses, cfg.language.found_threshold)
        result.candidates = result.candidates[: args.top_k]
    out = result.to_json()
    if T is not None:
        w, h = args.size or (
            cam.width // cfg.mapping.image_downscale,
            cam.height // cfg.mapping.image_downscale,
        )
        if w < 1 or h < 1:
            raise UsageError(f"--size must be positive, got {w} {h}")
        K = cam.intrinsics.matrix(w / cam.width)
        hm = lmap.heatmap(args.text, T, K, w, h)
        img = cv2.applyColorMap(np.round(hm * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
        args.heatmap.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(args.heatmap), img):
            raise OSError(f"could not write {args.heatmap}")
        out["heatmap"] = str(args.heatmap)
    if args.json:
        print_json(out)
    else:
        where = (
            "not found" if not result.found else "at (" + ", ".join(f"{x:.2f}" for x in result.point) + ")"
        )
        print(f"{args.text!r}: {where}, score {result.score:.3f}, scale {result.scale:.2f} m, "
              f"{result.latency_ms:.1f} ms")  # fmt: skip
    return EXIT_OK
