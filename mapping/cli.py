"""``legs map ...``: build a splat map with the online mapper from a recorded bag or a live robot stream,
or continue training a saved map.

Live streams come from ``legs.frame_sources`` entry points (pyproject.toml); "scene" is the simulated
robot driving a scene traversal (the robot software never imports the simulator itself).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from importlib.metadata import entry_points
from pathlib import Path

from hardware.bag import read_bag
from hardware.config import DEFAULT_ROBOT_YAML, load_robot_config
from hardware.interfaces import Odometry, RigFrames
from mapping.map_io import load_map, save_map
from mapping.mapper import Mapper, MapperStats
from mapping.splat.trainer import Trainer
from skills.cli import EXIT_FAILED, EXIT_OK, UsageError, print_json

PROGRESS_PERIOD_S = 2.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="build and inspect splat maps")
    msub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)
    build = msub.add_parser(
        "build",
        help="map a recorded bag or a live (simulated) traversal, or resume training a saved map",
        description="Run the online mapper (tracker, pose-graph backend, splat trainer training in the "
        "background as frames arrive) on a rosbag2 folder (--bag, e.g. `legs sim record`'s OUT/bag) or on "
        "the simulated robot driving a scene traversal live (--scene), keep training for --train-seconds "
        "after the last frame, and save the map folder OUT. --resume MAP loads a saved map and continues "
        "its training (same step count and optimizer state) for --train-seconds. Progress goes to stderr.",
    )
    src = build.add_mutually_exclusive_group(required=True)
    src.add_argument("--bag", type=Path, help="rosbag2 folder (holds metadata.yaml)")
    src.add_argument("--scene", help="drive this scene's traversal live with the simulated robot")
    src.add_argument("--resume", type=Path, metavar="MAP", help="continue training a saved map folder")
    build.add_argument("--traversal", help="with --scene: traversal name (default: the scene's default)")
    build.add_argument(
        "--max-duration", type=float, default=None, help="with --scene: end the traversal after S seconds"
    )
    build.add_argument(
        "--capture-hz", type=float, default=5.0, help="with --scene: camera capture rate (default 5)"
    )
    build.add_argument(
        "--downscale", type=int, default=2, help="with --scene: render at native / N (default 2)"
    )
    build.add_argument("--out", required=True, type=Path, help="map folder to write (replaced if present)")
    build.add_argument(
        "--train-seconds", type=float, default=30.0, help="training after the last frame (default 30)"
    )
    build.add_argument(
        "--camera", nargs="+", metavar="NAME", help="cameras whose images train the map (default: all)"
    )
    build.add_argument("--no-ba", action="store_true", help="no global bundle adjustment")
    build.add_argument("--robot-yaml", default=str(DEFAULT_ROBOT_YAML), help="robot description to use")
    build.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    build.set_defaults(func=run_build)


def frame_source(name: str) -> Callable[..., Iterable]:
    """The ``legs.frame_sources`` entry point ``name`` (KeyError listing the installed ones)."""
    eps = {ep.name: ep for ep in entry_points(group="legs.frame_sources")}
    if name not in eps:
        raise KeyError(f"no frame source {name!r}; installed: {sorted(eps)}")
    return eps[name].load()


class Progress:
    """One stderr line every ``PROGRESS_PERIOD_S``: frames, keyframes, Gaussians, PSNR and rates."""

    def __init__(self, stats: Callable[[], object], enabled: bool = True) -> None:
        self.stats, self.enabled = stats, enabled
        self.t0 = self._last_t = time.monotonic()
        self._last_frames = self._last_steps = 0
        self._next = self.t0 + PROGRESS_PERIOD_S

    def tick(self, phase: str, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (now < self._next and not force):
            return
        self._next = now + PROGRESS_PERIOD_S
        s = self.stats()
        dt = max(now - self._last_t, 1e-9)
        fps = (s.frames - self._last_frames) / dt
        its = (s.training_steps - self._last_steps) / dt
        self._last_t, self._last_frames, self._last_steps = now, s.frames, s.training_steps
        psnr = "  -  " if s.last_step_psnr is None else f"{s.last_step_psnr:5.2f}"
        print(
            f"[map {phase} {now - self.t0:6.1f} s] frames {s.frames} ({fps:4.1f}/s)  "
            f"keyframes {s.keyframes}  gaussians {s.gaussians}  steps {s.training_steps} ({its:4.1f} it/s)  "
            f"psnr {psnr} dB  "
            f"loops {s.loop_closures}  lost {sum(s.lost.values())}  rejected {sum(s.rejected.values())}",
            file=sys.stderr,
            flush=True,
        )


def _check(args: argparse.Namespace) -> None:
    if not (math.isfinite(args.train_seconds) and args.train_seconds >= 0):
        raise UsageError(f"--train-seconds must be a finite number >= 0, got {args.train_seconds}")
    if args.bag is not None and not (args.bag / "metadata.yaml").is_file():
        raise UsageError(f"--bag {args.bag} is not a rosbag2 folder (no metadata.yaml)")
    if args.scene is None and (args.traversal or args.max_duration is not None):
        raise UsageError("--traversal and --max-duration go with --scene")
    if args.resume is not None and (args.camera or args.no_ba):
        raise UsageError("--camera and --no-ba set how a map is built; a resumed map keeps its own")
    if not args.capture_hz > 0:
        raise UsageError(f"--capture-hz must be positive, got {args.capture_hz}")


def run_build(args: argparse.Namespace) -> int:
    _check(args)
    if args.resume is not None:
        return _run_resume(args)
    cfg = load_robot_config(args.robot_yaml)
    if args.bag is not None:
        records: Iterable = read_bag(args.bag)
        source = str(args.bag)
    else:
        scene_frames = frame_source("scene")
        try:
            records = scene_frames(
                cfg, scene=args.scene, traversal=args.traversal, capture_hz=args.capture_hz,
                downscale=args.downscale, max_duration_s=args.max_duration,
                log=lambda line: print(f"[robot] {line}", file=sys.stderr, flush=True),
            )  # fmt: skip
        except ValueError as e:
            raise UsageError(str(e)) from e
        source = f"scene {args.scene}"
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="legs-map-") as workdir:  # save_map copies the images out
        mapper = Mapper(cfg, workdir, cameras=args.camera, bundle_adjustment=not args.no_ba)
        progress = Progress(mapper.stats)
        mapper.start_training()
        try:
            for rec in records:
                if isinstance(rec, Odometry):
                    mapper.add_odometry(rec)
                elif isinstance(rec, RigFrames):
                    mapper.add_frames(rec)
                    progress.tick("frames")
            mapper.finish()
            replay_s = time.monotonic() - t0
            end = time.monotonic() + args.train_seconds
            while time.monotonic() < end:
                time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
                progress.tick("train")
        finally:
            mapper.stop_training()
        stats = mapper.stats()
        progress.tick("done", force=True)
        if stats.trainer_keyframes == 0:
            print(f"legs map build: no keyframes from {source} ({stats.to_dict()})", file=sys.stderr)
            return EXIT_FAILED
        psnr = mapper.trainer.evaluate_psnr()
        path = mapper.save(args.out)
    summary = {
        "map": str(path),
        "source": source,
        "n_frames": stats.frames,
        "n_keyframes": stats.keyframes,
        "n_trainer_keyframes": stats.trainer_keyframes,
        "n_gaussians": stats.gaussians,
        "training_steps": stats.training_steps,
        "psnr_train": psnr,
        "loop_closures": stats.loop_closures,
        "bundle_adjustments": stats.bundle_adjustments,
        "lost": stats.lost,
        "rejected": stats.rejected,
        "tracking_fps": stats.tracked / stats.tracking_s if stats.tracking_s > 0 else None,
        "replay_s": replay_s,
        "elapsed_s": time.monotonic() - t0,
    }
    _print_summary(summary, args.json)
    return EXIT_OK


def _run_resume(args: argparse.Namespace) -> int:
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="legs-map-") as workdir:
        try:
            trainer: Trainer = load_map(args.resume, workdir)
        except (FileNotFoundError, ValueError) as e:
            raise UsageError(f"--resume {args.resume}: {e}") from e
        steps0 = trainer.step_count

        def stats() -> MapperStats:
            r = trainer.last_result
            n = len(trainer.store)
            return MapperStats(
                keyframes=n, trainer_keyframes=n, gaussians=len(trainer.model),
                training_steps=trainer.step_count, last_step_psnr=None if r is None else r.psnr,
            )  # fmt: skip

        progress = Progress(stats)
        trainer.start()
        try:
            end = time.monotonic() + args.train_seconds
            while time.monotonic() < end:
                time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
                progress.tick("resume")
        finally:
            trainer.stop()
        psnr = trainer.evaluate_psnr()
        path = save_map(trainer, args.out)
    summary = {
        "map": str(path),
        "source": f"resumed {args.resume}",
        "n_trainer_keyframes": len(trainer.store),
        "n_keyframes": len(trainer.store),
        "n_gaussians": len(trainer.model),
        "steps_before": steps0,
        "training_steps": trainer.step_count,
        "psnr_train": psnr,
        "elapsed_s": time.monotonic() - t0,
    }
    _print_summary(summary, args.json)
    return EXIT_OK


def _print_summary(summary: dict, as_json: bool) -> None:
    if as_json:
        print_json(summary)
        return
    print(
        f"map {summary['map']}: {summary['n_trainer_keyframes']} training views, "
        f"{summary['n_gaussians']} Gaussians, {summary['training_steps']} steps, "
        f"train PSNR {summary['psnr_train']:.2f} dB, {summary['elapsed_s']:.1f} s"
    )
