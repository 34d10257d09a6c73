"""A live frame source: the simulated robot drives a scene traversal and streams what its sensors give.

``scene_frames`` is the ``legs.frame_sources`` entry point "scene": it yields the same records as
:func:`hardware.bag.read_bag` (RigFrames, Odometry, TorsoReading), while the robot drives: each kind in
time order, a capture after the wheel readings taken while it rendered (as a real camera's frame
arrives after its exposure). The simulator, its device emulators and the robot's drivers run in a
child process, as they would on the robot's own computer, so the mapper's work in this process
cannot starve the drivers' bus timing (and vice versa). The traversal's operator steers by the true
pose (it is the "person" driving the robot); nothing true reaches the stream unless evaluation asks
for it with ``with_truth`` (:class:`CaptureTruth` records, which :mod:`sim.eval_recon` keeps away
from the mapper).

Frames queue up without limit if the consumer is slower than the robot: nothing is dropped, so a run's
content does not depend on how loaded the machine is (a capture is ~0.5 MB at the default downscale).
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import queue
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hardware.bag import TorsoReading
from hardware.config import RobotConfig
from hardware.interfaces import Odometry, RigFrames

if TYPE_CHECKING:
    from sim.camera_rig import RigTruth
    from sim.robot import SimRobot

_END = "end"
_ERROR = "error"
_LOG = "log"


@dataclass(frozen=True)
class CaptureTruth:
    """Ground truth of one capture (evaluation only): T_world_cam (4, 4) per camera in the simulator's
    world frame, the true base pose (x, y, yaw) and the true torso height (m)."""

    stamp: float
    T_world_cam: dict[str, np.ndarray]
    base_pose: tuple[float, float, float]
    torso_height: float


class _Stop(Exception):
    """The consumer closed the stream: end the traversal (the base is stopped on the way out)."""


def _drive(
    cfg: RobotConfig,
    scene_name: str,
    traversal: str | None,
    capture_hz: float,
    downscale: int,
    max_duration_s: float | None,
    with_truth: bool,
    out: mp.Queue,
    stop: mp.Event,
) -> None:
    """Child process: drive the traversal, put records on ``out``, end with (_END, reason)."""
    from hardware.errors import HardwareFault
    from sim.remote import outrank_robot_software
    from sim.robot import SimRobot
    from sim.scene import load_scene
    from sim.traversal import TraversalAborted, drive_with_captures

    outrank_robot_software()  # as the mission's robot process does
    reason: str | None = None
    try:
        scene = load_scene(scene_name)
        trav = scene.traversal(traversal)
        state = {"captures": 0, "next_log": 5.0}
        with SimRobot(scene, cfg, downscale=downscale) as robot:
            gc.freeze()  # the start-up heap out of the cyclic collector, as in sim/remote.py (why: there)

            def on_tick(t: float) -> None:
                if stop.is_set():
                    raise _Stop
                out.put(robot.base.odometry())
                if t >= state["next_log"]:
                    state["next_log"] += 5.0
                    out.put((_LOG, f"t={t:.0f} s, {state['captures']} captures"))

            def on_capture(capture: tuple[RigFrames, RigTruth]) -> None:
                frames, truth = capture
                out.put(TorsoReading(frames.stamp, frames.torso_height))
                out.put(frames)
                state["captures"] += 1
                if with_truth:
                    out.put(
                        CaptureTruth(frames.stamp, truth.T_world_cam, truth.base_pose, truth.torso_height)
                    )

            try:
                drive_with_captures(trav, robot.base, robot.torso, robot.world.base_pose,
                                    robot.rig.capture_with_truth, on_capture, capture_hz=capture_hz,
                                    on_tick=on_tick, max_duration_s=max_duration_s)  # fmt: skip
                reason = "completed"
            except TraversalAborted as e:
                reason = "time limit" if max_duration_s is not None and "exceeded" in str(e) else str(e)
            except HardwareFault as e:  # the driver stopped the robot; the stream ends with what it has
                reason = f"hardware fault: {e}"
                out.put((_LOG, f"device diagnostics at the fault: {_diagnostics(robot)}"))
            except _Stop:
                reason = "stopped"
        out.put((_END, reason))
    except BaseException as e:  # the parent re-raises it; a dead robot must not look like a short run
        if reason is not None and reason != "completed":  # closing a faulted robot can fail too
            out.put((_END, f"{reason}; then {type(e).__name__} on close: {e}"))
        else:
            out.put((_ERROR, f"{type(e).__name__}: {e}"))


def _diagnostics(robot: SimRobot) -> dict:
    """The emulated devices' counters and the base driver's timing, to tell a spurious fault (a
    starved control loop) from a real one."""
    out = robot.device_diagnostics()
    try:
        out["base"] = {k: v for k, v in robot.base.status().detail.items() if not k.endswith("_rad_s")}
    except Exception as e:  # a faulted driver may not answer; the rest is still worth reporting
        out["base"] = f"status failed: {e}"
    return out


def scene_frames(
    cfg: RobotConfig,
    *,
    scene: str,
    traversal: str | None = None,
    capture_hz: float = 5.0,
    downscale: int = 2,
    max_duration_s: float | None = None,
    with_truth: bool = False,
    log: Callable[[str], None] | None = None,
    on_end: Callable[[str], None] | None = None,
) -> Iterator[RigFrames | Odometry | TorsoReading | CaptureTruth]:
    """Drive ``traversal`` (default: the scene's) of ``scene`` and yield the robot's records live.

    capture_hz: rig capture rate; downscale: render at native resolution / N; max_duration_s: end the
    traversal early. ``log(line)`` gets the child's progress lines (default: ignored); ``on_end(reason)``
    hears why the traversal ended ("completed", "time limit", "hardware fault: ...", ...). Closing the
    generator (or breaking out of the loop) stops the robot and the child. Raises RuntimeError if
    the simulated robot failed.
    """
    from sim.camera_rig import check_downscale
    from sim.scene import load_scene

    if not capture_hz > 0:
        raise ValueError(f"capture_hz must be positive, got {capture_hz}")
    check_downscale(cfg, downscale)
    load_scene(scene).traversal(traversal)  # unknown names fail here, listing the valid ones
    ctx = mp.get_context("spawn")  # no fork of this process's threads, GL or torch state
    out: mp.Queue = ctx.Queue()
    stop = ctx.Event()
    args = (cfg, scene, traversal, capture_hz, downscale, max_duration_s, with_truth, out, stop)
    proc = ctx.Process(target=_drive, args=args, name="legs-sim-robot", daemon=True)
    proc.start()
    try:
        while True:
            try:
                item = out.get(timeout=1.0)
            except queue.Empty:
                if not proc.is_alive():
                    raise RuntimeError(
                        f"the simulated robot process died (exit code {proc.exitcode})"
                    ) from None
                continue
            if isinstance(item, tuple):
                kind, text = item
                if kind == _END:
                    if log is not None:
                        log(f"traversal ended: {text}")
                    if on_end is not None:
                        on_end(text)
                    return
                if kind == _ERROR:
                    raise RuntimeError(f"simulated robot failed: {text}")
                if log is not None:
                    log(text)
                continue
            yield item
    finally:
        stop.set()
        deadline = time.monotonic() + 10.0
        while proc.is_alive() and time.monotonic() < deadline:
            try:  # drain, so the child's queue feeder can flush and exit
                out.get(timeout=0.1)
            except queue.Empty:
                pass
        proc.join(timeout=1.0)
        if proc.is_alive():
            print("legs: the simulated robot did not stop; terminating it", file=sys.stderr)
            proc.terminate()
            proc.join()
