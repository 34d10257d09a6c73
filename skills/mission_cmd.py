"""``legs mission TEXT``: the main job. Parse the command, run the "get X" mission tree on a robot,
print progress, write a report folder, print the result (``--json``).

The robot comes from a provider (:mod:`skills.robots`; ``--robot sim --scene NAME`` is the simulated
Fetch). Evaluation fields (``distance_to_object_m``, ``facing_error_deg``, ``gt_object_center``) come
from the provider's ground truth when it has one and are never seen by the skill.
"""

from __future__ import annotations

import argparse
import math
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from behaviors.mission import blackboard, mission_tree, run_tree
from hardware.config import RobotConfig, load_robot_config
from mapping.language.encoders import load_encoder
from skills.cli import EXIT_FAILED, EXIT_OK, UsageError, print_json
from skills.commands import UnknownCommand, parse_command
from skills.find_object import FindObjectResult, FindObjectSkill, Progress
from skills.report import MissionRecord, write_report
from skills.robots import open_robot
from skills.world_model import WorldModel

PROGRESS_PERIOD_S = 1.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mission",
        help="run a 'get X' mission (text or voice) and write a report",
        description="Parse a command ('get a stain remover spray'), find the object and drive to it.",
    )
    p.add_argument("text", nargs="?", help="the command, e.g. 'get a stain remover spray'")
    p.add_argument("--audio", type=Path, help="a WAV file with the spoken command (instead of TEXT)")
    p.add_argument("--robot", default="sim", help="robot provider (default: sim)")
    p.add_argument("--scene", default="kitchen", help="simulated scene (with --robot sim; default kitchen)")
    p.add_argument(
        "--start", type=float, nargs=3, metavar=("X", "Y", "YAW"), help="sim start pose (m, m, rad)"
    )
    p.add_argument(
        "--out", type=Path, default=Path("mission_out"), help="report folder (default mission_out)"
    )
    p.add_argument("--timeout", type=float, default=600.0, help="skill timeout in seconds (default 600)")
    p.add_argument("--attempts", type=int, default=2, help="tries for retryable failures (default 2)")
    p.add_argument("--seed", type=int, default=0, help="sim sensor-noise seed")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=run_mission)


def command_text(args: argparse.Namespace) -> str:
    """TEXT, or the transcription of ``--audio``; UsageError when neither or both are given."""
    if (args.text is None) == (args.audio is None):
        raise UsageError("give the command as TEXT or as --audio FILE (exactly one)")
    if args.audio is None:
        return args.text
    from skills.voice import transcribe_file  # pocketsphinx loads only for voice commands

    text = transcribe_file(args.audio)
    print(f"heard: {text!r}", file=sys.stderr)
    return text


class ProgressPrinter:
    """Prints the mission's latest progress to stderr once per period (one line each)."""

    def __init__(self, log: list[str]) -> None:
        self.log = log
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
        self._t0 = time.monotonic()

    def __enter__(self) -> ProgressPrinter:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        last = None
        while not self._stop.wait(PROGRESS_PERIOD_S):
            try:
                p: Progress = blackboard("progress")
            except KeyError:
                continue
            line = format_progress(p, time.monotonic() - self._t0)
            if line != last:
                print(line, file=sys.stderr, flush=True)
                self.log.append(line)
                last = line


def format_progress(p: Progress, elapsed_s: float) -> str:
    parts = [
        f"[{elapsed_s:6.1f}s] {p.phase:<8}",
        f"frames {p.frames}",
        f"kf {p.keyframes}",
        f"gaussians {p.gaussians}",
    ]
    if p.psnr is not None:
        parts.append(f"PSNR {p.psnr:.1f} dB")
    if p.language_steps is not None:
        parts.append(f"lang {p.language_steps}")
    if p.best_score is not None:
        parts.append(f"score {p.best_score:.2f}")
    if p.distance_remaining is not None:
        parts.append(f"{p.distance_remaining:.1f} m to go")
    if p.eta_s is not None:
        parts.append(f"ETA {p.eta_s:.0f}s")
    return " | ".join(parts) + (f" | {p.message}" if p.message else "")


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def run_mission(args: argparse.Namespace) -> int:
    text = command_text(args)
    options: dict[str, Any] = {"scene": args.scene, "seed": args.seed}
    if args.start is not None:
        options["start"] = tuple(args.start)
    # A service manager stops with SIGTERM: end like Ctrl-C, so the report and the map are still written.
    signal.signal(signal.SIGTERM, _interrupt)
    summary = execute_mission(
        load_robot_config(),
        text,
        robot_kind=args.robot,
        robot_options=options,
        out=args.out,
        timeout_s=args.timeout,
        attempts=args.attempts,
    )
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['error_code']}: {summary['message']} (report: {args.out / 'report.md'})")
    return EXIT_OK if summary["success"] else EXIT_FAILED


def execute_mission(
    cfg: RobotConfig,
    text: str,
    *,
    robot_kind: str = "sim",
    robot_options: dict[str, Any] | None = None,
    out: Path,
    timeout_s: float = 600.0,
    attempts: int = 2,
    during: Callable[[Any], None] | None = None,
) -> dict[str, Any]:
    """Run the mission tree for command ``text`` on a robot from provider ``robot_kind`` and write the
    report folder ``out``; returns the JSON summary. ``during(robot)`` runs on a thread once the
    mission started (tests inject faults with it). UsageError for an unknown command."""
    try:
        call = parse_command(text)
    except UnknownCommand as e:
        raise UsageError(str(e)) from e
    out.mkdir(parents=True, exist_ok=True)
    log: list[str] = []
    t0 = time.monotonic()
    encoder = load_encoder(cfg.language)  # before the drives come up: loading takes seconds
    with open_robot(robot_kind, cfg, **(robot_options or {})) as robot:
        world = WorldModel(cfg, robot.base, robot.torso, robot.rig, out / "work", encoder=encoder)
        skill = FindObjectSkill(cfg, robot.base, robot.torso, robot.rig, world)
        root = mission_tree(skill, text=text, attempts=attempts, timeout_s=timeout_s)
        print(f"mission {call.query!r} on {robot.name}; report in {out}/", file=sys.stderr)
        if during is not None:
            threading.Thread(target=during, args=(robot,), name="mission-during", daemon=True).start()
        try:
            with ProgressPrinter(log):
                run_tree(root, timeout_s=timeout_s * attempts + 60.0)
        finally:  # a report (and the map) even when interrupted: nothing is lost
            summary = _summary(call.query, robot, time.monotonic() - t0)
            summary["mapping"] = world.mapper.stats().to_dict()  # tracker and backend counters
            record = _record(summary, world, skill, robot, log)
            world.save(out / "map")
            world.close()
            write_report(record, out)
            shutil.rmtree(out / "work", ignore_errors=True)  # scratch images and pyramids; map/ keeps the map
    return summary


def _summary(query: str, robot: Any, elapsed_s: float) -> dict[str, Any]:
    try:
        result: FindObjectResult = blackboard("result")
        d = result.to_dict()
    except KeyError:  # the tree stopped before the skill reported (e.g. interrupted)
        d = {"query": query, "success": False, "error_code": "CANCELED", "message": "mission did not finish"}
    summary = {
        "success": d["success"],
        "error_code": d["error_code"],
        "query": query,
        "message": d.get("message", ""),
        "object_point": d.get("object_point"),
        "goal_pose": d.get("goal_pose"),
        "final_pose": d.get("final_pose"),
        "score": d.get("score"),
        "verified": d.get("verified", False),
        "elapsed_s": round(elapsed_s, 2),
        "phases": d.get("phases", {}),
        "events": d.get("events", []),
        "distance_to_object_m": None,
        "facing_error_deg": None,
        "gt_object_center": None,
    }
    evaluate = getattr(robot, "evaluate_goal", None)
    if evaluate is not None:
        point = None if summary["object_point"] is None else np.asarray(summary["object_point"], float)
        final = None if summary["final_pose"] is None else tuple(summary["final_pose"])
        ev = evaluate(query, point, final)
        for key in (
            "distance_to_object_m",
            "facing_error_deg",
            "gt_object_center",
            "object_point_error_m",
            "localization_error_m",
            "localization_error_deg",
        ):
            summary[key] = ev[key]
        summary["true_final_pose"] = ev["true_final_pose"]
    contacts = getattr(robot, "base_contacts", None)
    if contacts is not None:  # evaluation: seconds the base touched each thing (should be none)
        summary["contacts"] = contacts()
    diagnostics = getattr(robot, "device_diagnostics", None)
    if diagnostics is not None:  # emulated devices' counters: tells a spurious fault from a real one
        summary["device_diagnostics"] = diagnostics()
    return summary


def _record(
    summary: dict, world: WorldModel, skill: FindObjectSkill, robot: Any, log: list[str]
) -> MissionRecord:
    rec = MissionRecord(summary=summary, events=log)
    rec.grid = world.occupancy(fresh=True)[0]
    rec.planned_path = skill.last_path
    rec.trajectory = world.trajectory()
    true_traj = getattr(robot, "true_trajectory", None)
    to_map = getattr(robot, "world_to_map", None)
    if true_traj is not None and to_map is not None:  # evaluation only: in the robot's map frame
        t_xy_yaw = true_traj()
        xy = to_map(np.c_[t_xy_yaw[:, 1:3], np.zeros(len(t_xy_yaw))])[:, :2]
        axis = to_map(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
        turn = math.atan2(axis[1, 1] - axis[0, 1], axis[1, 0] - axis[0, 0])  # world -> map heading
        yaw = np.remainder(t_xy_yaw[:, 3] + turn + math.pi, 2 * math.pi) - math.pi
        rec.true_trajectory = np.c_[t_xy_yaw[:, 0], xy, yaw]
    if summary["object_point"] is not None:
        rec.object_point = np.asarray(summary["object_point"], float)
    if summary["goal_pose"] is not None:
        rec.goal_pose = tuple(summary["goal_pose"])
    view = world.latest_view(skill.camera)
    if view is not None:
        rec.final_rgb = view.frame.rgb
        h, w = view.frame.rgb.shape[:2]
        rec.heatmap = world.heatmap(summary["query"], view.T_world_cam, np.asarray(view.frame.K, float), w, h)
    return rec
