"""``legs eval ...``: evaluation against ground truth (simulator truth or a dataset's reference poses).

Evaluation-side tooling: it may read ground truth; the robot software it measures may not.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sim.eval_recall import register_recall
from skills.cli import EXIT_OK, UsageError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate the robot software against ground truth")
    esub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)
    recon = esub.add_parser(
        "recon",
        help="reconstruction quality and speed of the online mapper",
        description="Map a scene traversal live (--scene; the simulated robot drives it) or a 7-Scenes "
        "sequence (--dataset) with the online mapper, keep training up to --max-train-s after the final "
        "frame, then report training/novel-view PSNR, ATE/RPE of the keyframe poses after SE(3) alignment, "
        "time to 20 dB after the final frame, the same for an offline baseline trained from scratch on the "
        "final keyframes, tracking fps and training it/s. See docs/mapping.md for the definitions.",
    )
    src = recon.add_mutually_exclusive_group(required=True)
    src.add_argument("--scene", help="scene name (see `legs sim scenes`)")
    src.add_argument("--dataset", type=Path, help="an RGB-D sequence folder (with --format)")
    src.add_argument("--recording", type=Path, help="a `legs sim record` folder (bag + ground truth)")
    recon.add_argument("--format", choices=["7scenes"], help="--dataset layout")
    recon.add_argument("--traversal", help="with --scene: traversal name (default: the scene's default)")
    recon.add_argument("--no-ba", action="store_true", help="no global bundle adjustment (the baseline)")
    recon.add_argument(
        "--cameras", help="comma-separated rig cameras that train the map (default: all), e.g. front,left"
    )
    recon.add_argument(
        "--max-train-s", type=float, default=600.0, help="training budget after the final frame (default 600)"
    )
    recon.add_argument(
        "--offline-max-train-s",
        type=float,
        default=None,
        help="budget of the offline baseline (default: --max-train-s; 0 skips it)",
    )
    recon.add_argument("--eval-every-s", type=float, default=10.0, help="PSNR check period (default 10)")
    recon.add_argument("--eval-views", type=int, default=12, help="training views in the PSNR subset")
    recon.add_argument("--novel-views", type=int, default=12, help="held-out views for psnr_novel")
    recon.add_argument(
        "--max-duration", type=float, default=None, help="with --scene: end the traversal early"
    )
    recon.add_argument("--capture-hz", type=float, default=5.0, help="with --scene: capture rate (default 5)")
    recon.add_argument("--downscale", type=int, default=2, help="with --scene: render at native / N")
    recon.add_argument("--frames", type=int, default=None, help="with --dataset: use the first N frames")
    recon.add_argument("--seed", type=int, default=0, help="novel-view sampling seed")
    recon.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    recon.set_defaults(func=run_recon)
    register_recall(esub)


def run_recon(args: argparse.Namespace) -> int:
    from hardware.config import load_robot_config
    from sim.eval_recon import ReconSettings, eval_recon_7scenes, eval_recon_recording, eval_recon_scene

    for name in ("max_train_s", "eval_every_s"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a finite number >= 0, got {v}")
    if args.dataset is not None and args.format is None:
        raise UsageError("--dataset needs --format (7scenes)")
    if args.scene is not None and (args.format or args.frames is not None):
        raise UsageError("--format and --frames go with --dataset")
    cfg = load_robot_config()
    cameras = None if args.cameras is None else [c.strip() for c in args.cameras.split(",") if c.strip()]
    if cameras is not None:
        for c in cameras:
            cfg.camera(c)  # KeyError naming the valid cameras
    settings = ReconSettings(
        bundle_adjustment=not args.no_ba,
        cameras=cameras,
        max_train_s=args.max_train_s,
        offline_max_train_s=args.max_train_s
        if args.offline_max_train_s is None
        else args.offline_max_train_s,
        eval_every_s=args.eval_every_s,
        eval_views=args.eval_views,
        novel_views=args.novel_views,
        seed=args.seed,
    )

    def log(line: str) -> None:
        print(f"[eval recon] {line}", file=sys.stderr, flush=True)

    if args.scene is not None:
        result = eval_recon_scene(
            cfg, args.scene, args.traversal, settings, capture_hz=args.capture_hz,
            downscale=args.downscale, max_duration_s=args.max_duration, log=log,
        )  # fmt: skip
    elif args.recording is not None:
        if not (args.recording / "summary.json").is_file():
            raise UsageError(
                f"--recording {args.recording} is not a `legs sim record` folder (no summary.json)"
            )
        result = eval_recon_recording(cfg, args.recording, settings, log=log)
    else:
        if not args.dataset.is_dir():
            raise UsageError(f"--dataset {args.dataset} is not a folder")
        result = eval_recon_7scenes(cfg, args.dataset, settings, frames=args.frames, log=log)
    if args.json:
        print_json(result)
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return EXIT_OK
