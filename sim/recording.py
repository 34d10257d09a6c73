"""Recording scripted traversals of the simulated robot (``legs sim record`` and ``legs sim demo``).

The robot drives through its real drivers (:mod:`sim.robot`); the recorder captures the rig at
``capture_hz`` and wheel odometry at the control rate into ``OUT/bag`` (ROS 2, MCAP), and the
simulator's true base and camera poses into ``OUT/ground_truth`` (a separate bag, for evaluation).
Both bags are closed properly on any exit, so an interrupted recording keeps what it captured.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from hardware.bag import BagWriter
from hardware.config import RobotConfig
from hardware.diff_drive import planar_pose
from hardware.errors import HardwareFault
from hardware.gc_pauses import frozen_heap
from hardware.interfaces import RigFrames
from sim.camera_rig import RigTruth
from sim.robot import SimRobot
from sim.scene import Scene, Traversal
from sim.traversal import TraversalAborted, drive_with_captures, traversal_length_m


@dataclass
class RecordingSummary:
    scene: str
    traversal: str
    completed: bool
    # why it ended: "completed", "time limit", "interrupted", "hardware fault: ...", or why it aborted
    reason: str
    captures: int = 0
    odometry_messages: int = 0
    duration_s: float = 0.0
    true_distance_m: float = 0.0
    odometry_distance_m: float = 0.0
    capture_hz: float = 0.0
    downscale: int = 1
    render_ms_mean: float = 0.0
    bag: str = ""
    ground_truth: str = ""


def prepare_out_dir(out: Path) -> None:
    """Create ``out``; refuse a non-empty folder so no earlier recording is overwritten."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"output folder {out} exists and is not empty; choose another --out")
    out.mkdir(parents=True, exist_ok=True)


def record(
    scene: Scene,
    cfg: RobotConfig,
    out: Path,
    *,
    traversal: str | None = None,
    capture_hz: float = 5.0,
    downscale: int = 2,
    max_duration_s: float | None = None,
    on_capture: Callable[[RigFrames, RigTruth], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> RecordingSummary:
    """Drive ``traversal`` (default: the scene's) and record it under ``out`` (must be new or empty).

    ``on_capture(frames, truth)`` sees every capture (the demo keeps images from it). ``log`` gets a
    progress line about once a second (default: stderr). Returns the summary, also written to
    ``out/summary.json``. Ctrl-C stops the robot and keeps the recording (reason "interrupted").
    """
    if capture_hz <= 0:
        raise ValueError(f"capture_hz must be positive, got {capture_hz}")
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    trav: Traversal = scene.traversal(traversal)
    trav_name = traversal or scene.default_traversal
    prepare_out_dir(out)
    # The robot description the recording was made with, so a replay uses the same extrinsics.
    (out / "robot.yaml").write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False))
    summary = RecordingSummary(scene.name, trav_name, False, "", capture_hz=capture_hz, downscale=downscale)
    summary.bag, summary.ground_truth = str(out / "bag"), str(out / "ground_truth")
    distortion = {c.name: c.distortion for c in cfg.cameras}
    length = traversal_length_m(trav)
    render_s: list[float] = []
    last_true: list[np.ndarray] = []
    last_odo: list[np.ndarray] = []
    state = {"next_log": 1.0}

    with (
        SimRobot(scene, cfg, downscale=downscale) as robot,
        BagWriter(out / "bag", distortion) as bag,
        BagWriter(out / "ground_truth") as gt,
        # The drivers' threads run in this process: two full collections of 223 and 269 ms, 95 s into
        # the grocery traversal, ended every grocery recording on an RPDO-deadline fault.
        frozen_heap(),
    ):

        def on_tick(t: float) -> None:
            odo = robot.base.odometry()
            bag.write_odometry(odo)
            summary.odometry_messages += 1
            o = np.array([odo.x, odo.y])
            if last_odo:
                summary.odometry_distance_m += float(np.linalg.norm(o - last_odo[-1]))
            last_odo[:] = [o]
            p = np.array(robot.world.base_pose()[:2])  # truth on the same ticks as the odometry
            if last_true:
                summary.true_distance_m += float(np.linalg.norm(p - last_true[-1]))
            last_true[:] = [p]
            if t >= state["next_log"]:
                state["next_log"] += 1.0
                log(
                    f"[record {scene.name}/{trav_name}] t={t:5.1f} s  captures {summary.captures}  "
                    f"driven {summary.true_distance_m:5.1f}/{length:.1f} m  "
                    f"torso {robot.torso.height():.2f} m"
                )

        def capture() -> tuple[RigFrames, RigTruth]:
            t0 = time.perf_counter()
            result = robot.rig.capture_with_truth()
            render_s.append(time.perf_counter() - t0)
            return result

        def write_capture(capture: tuple[RigFrames, RigTruth]) -> None:
            frames, truth = capture
            bag.write_rig(frames)
            gt.write_pose("/ground_truth/base_link", frames.stamp, planar_pose(*truth.base_pose))
            for name, T in truth.T_world_cam.items():
                gt.write_pose(f"/ground_truth/{name}/pose", frames.stamp, T)
            summary.captures += 1
            if on_capture is not None:
                on_capture(frames, truth)

        t_start = time.monotonic()
        try:
            drive_with_captures(
                trav,
                robot.base,
                robot.torso,
                robot.world.base_pose,
                capture,
                write_capture,
                capture_hz=capture_hz,
                on_tick=on_tick,
                max_duration_s=max_duration_s,
            )
            summary.completed, summary.reason = True, "completed"
        except TraversalAborted as e:
            limit = max_duration_s is not None and "exceeded" in str(e)
            summary.reason = "time limit" if limit else str(e)
        except HardwareFault as e:  # the driver already stopped the robot; keep what was recorded
            summary.reason = f"hardware fault: {e}"
        except KeyboardInterrupt:
            summary.reason = "interrupted"
        finally:
            summary.duration_s = time.monotonic() - t_start
    summary.render_ms_mean = 1000.0 * float(np.mean(render_s)) if render_s else 0.0
    (out / "summary.json").write_text(json.dumps(asdict(summary), indent=2))
    return summary
