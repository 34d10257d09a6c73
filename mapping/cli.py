"""``legs map ...``: build a splat map offline from a recorded bag with the online mapper."""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from hardware.bag import read_bag
from hardware.config import DEFAULT_ROBOT_YAML, load_robot_config
from hardware.interfaces import Odometry, RigFrames
from mapping.mapper import Mapper
from skills.cli import EXIT_FAILED, EXIT_OK, UsageError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="build and inspect splat maps")
    msub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)
    build = msub.add_parser(
        "build",
        help="replay a recorded bag through the online mapper and save the map",
        description="Replay a rosbag2 folder (e.g. `legs sim record`'s OUT/bag) through the mapper "
        "(tracker, pose-graph backend, splat trainer training in the background as frames arrive), "
        "keep training for --train-seconds after the last frame, and save the map folder OUT.",
    )
    build.add_argument("--bag", required=True, type=Path, help="rosbag2 folder (holds metadata.yaml)")
    build.add_argument("--out", required=True, type=Path, help="map folder to write (replaced if present)")
    build.add_argument(
        "--train-seconds", type=float, default=30.0, help="training after the last frame (default 30)"
    )
    build.add_argument(
        "--camera", nargs="+", metavar="NAME", help="cameras whose images train the map (default: all)"
    )
    build.add_argument("--robot-yaml", default=str(DEFAULT_ROBOT_YAML), help="robot description to use")
    build.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    build.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    if not (args.bag / "metadata.yaml").is_file():
        raise UsageError(f"--bag {args.bag} is not a rosbag2 folder (no metadata.yaml)")
    if not (math.isfinite(args.train_seconds) and args.train_seconds >= 0):
        raise UsageError(f"--train-seconds must be a finite number >= 0, got {args.train_seconds}")
    cfg = load_robot_config(args.robot_yaml)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="legs-map-") as workdir:  # save_map copies the images out
        mapper = Mapper(cfg, workdir, cameras=args.camera)
        mapper.start_training()
        try:
            for rec in read_bag(args.bag):
                if isinstance(rec, Odometry):
                    mapper.add_odometry(rec)
                elif isinstance(rec, RigFrames):
                    mapper.add_frames(rec)
            replay_s = time.monotonic() - t0
            time.sleep(args.train_seconds)
        finally:
            mapper.stop_training()
        stats = mapper.stats()
        if stats.trainer_keyframes == 0:
            print(f"legs map build: no keyframes from {args.bag} ({stats.to_dict()})", file=sys.stderr)
            return EXIT_FAILED
        psnr = mapper.trainer.evaluate_psnr()
        path = mapper.save(args.out)
    summary = {
        "map": str(path),
        "n_frames": stats.frames,
        "n_keyframes": stats.keyframes,
        "n_trainer_keyframes": stats.trainer_keyframes,
        "n_gaussians": stats.gaussians,
        "training_steps": stats.training_steps,
        "psnr_train": psnr,
        "loop_closures": stats.loop_closures,
        "lost": stats.lost,
        "rejected": stats.rejected,
        "replay_s": replay_s,
        "elapsed_s": time.monotonic() - t0,
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"map {path}: {stats.keyframes} keyframes ({stats.trainer_keyframes} training views) from "
            f"{stats.frames} frames, {stats.gaussians} Gaussians, {stats.training_steps} steps, "
            f"train PSNR {psnr:.2f} dB, {summary['elapsed_s']:.1f} s"
        )
    return EXIT_OK
