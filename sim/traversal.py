"""Scripted traversals: the simulated "operator" that drives the robot along a scene's passes.

Like the paper's data collection, a person (here a script) steers the robot through the room. The
operator sees the room, so it steers by the simulator's true pose; its commands still go only through
the robot's :class:`~hardware.interfaces.Base` and :class:`~hardware.interfaces.Torso` drivers (and so
through their safety layer and the device emulators).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from hardware.interfaces import Base, Torso
from sim.scene import Pass, Traversal

Pose2D = tuple[float, float, float]  # x, y (m), yaw (rad) in the map frame
C = TypeVar("C")


@dataclass(frozen=True)
class OperatorParams:
    """Pure-pursuit operator settings (the robot's own limits are enforced by its drivers)."""

    speed: float = 0.4  # m/s cruise
    lookahead_m: float = 0.5
    max_omega: float = 1.2  # rad/s
    turn_in_place_rad: float = 1.0  # rotate on the spot when the heading error exceeds this
    goal_tolerance_m: float = 0.15
    rate_hz: float = 20.0
    torso_tolerance_m: float = 0.01


def pass_polyline(p: Pass, step_m: float = 0.05) -> np.ndarray:
    """(N, 2) points every ``step_m`` along the pass's waypoints (closed passes return to the start)."""
    pts = np.asarray(p.waypoints, float)
    if p.closed:
        pts = np.vstack([pts, pts[:1]])
    out = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step_m)))
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.asarray(out)


def traversal_length_m(t: Traversal) -> float:
    return float(sum(np.linalg.norm(np.diff(pass_polyline(p), axis=0), axis=1).sum() for p in t.passes))


def pursuit_command(
    pose: Pose2D, path: np.ndarray, progress: int, params: OperatorParams
) -> tuple[float, float, int]:
    """(v, omega, new_progress) steering ``pose`` along ``path`` (N, 2) from index ``progress``."""
    x, y, yaw = pose
    here = np.array([x, y])
    # Advance progress to the closest point ahead (never backwards, so loops are followed in order).
    window = path[progress : progress + 40]
    progress += int(np.argmin(np.linalg.norm(window - here, axis=1)))
    ahead = np.linalg.norm(path[progress:] - here, axis=1)
    idx = (
        progress + int(np.argmax(ahead >= params.lookahead_m))
        if (ahead >= params.lookahead_m).any()
        else len(path) - 1
    )
    tx, ty = path[idx]
    err = math.atan2(ty - y, tx - x) - yaw
    err = (err + math.pi) % (2 * math.pi) - math.pi
    dist_to_end = float(np.linalg.norm(path[-1] - here))
    if abs(err) > params.turn_in_place_rad:
        return 0.0, math.copysign(params.max_omega, err), progress
    v = params.speed * max(0.2, math.cos(err)) * min(1.0, dist_to_end / 0.5 + 0.2)
    omega = float(
        np.clip(2.0 * v * math.sin(err) / max(params.lookahead_m, 1e-3), -params.max_omega, params.max_omega)
    )
    return v, omega, progress


class TraversalAborted(RuntimeError):
    """The operator gave up (timeout or no progress); the robot was stopped."""


def drive_traversal(
    traversal: Traversal,
    base: Base,
    torso: Torso,
    true_pose: Callable[[], Pose2D],
    *,
    params: OperatorParams = OperatorParams(),
    on_tick: Callable[[float], None] | None = None,
    hold: Callable[[], bool] | None = None,
    max_duration_s: float | None = None,
    stuck_timeout_s: float = 10.0,
) -> float:
    """Drive every pass of ``traversal``; returns the elapsed seconds.

    ``on_tick(t)`` is called every control period; keep it short, the base hears no command while it
    runs. While ``hold()`` is true the operator stands still (zero commands keep the base's watchdog
    fed; held time is not "no progress"). The base is stopped on return and on any exception. Raises
    :class:`TraversalAborted` if the robot makes no progress for ``stuck_timeout_s`` (e.g. it is
    blocked) or ``max_duration_s`` passes.
    """
    t0 = time.monotonic()
    period = 1.0 / params.rate_hz

    def tick() -> float:
        now = time.monotonic() - t0
        if on_tick is not None:
            on_tick(now)
        if max_duration_s is not None and now > max_duration_s:
            raise TraversalAborted(f"traversal exceeded {max_duration_s:.0f} s")
        return now

    try:
        for p in traversal.passes:
            base.stop()
            torso.move_to(p.torso_m)
            while abs(torso.height() - p.torso_m) > params.torso_tolerance_m:
                base.command(0.0, 0.0)  # keep the watchdog fed while waiting
                tick()
                time.sleep(period)
            path = pass_polyline(p)
            progress, best, last_gain = 0, -1, time.monotonic()
            while True:
                pose = true_pose()
                if (
                    np.linalg.norm(path[-1] - pose[:2]) < params.goal_tolerance_m
                    and progress > len(path) - 20
                ):
                    break
                if hold is not None and hold():
                    base.command(0.0, 0.0)
                    last_gain = time.monotonic()
                    tick()
                    time.sleep(period)
                    continue
                v, omega, progress = pursuit_command(pose, path, progress, params)
                base.command(v, omega)
                if progress > best:
                    best, last_gain = progress, time.monotonic()
                elif time.monotonic() - last_gain > stuck_timeout_s:
                    raise TraversalAborted(f"no progress for {stuck_timeout_s:.0f} s at {pose[:2]}")
                tick()
                time.sleep(period)
        return time.monotonic() - t0
    finally:
        base.stop()


class _Ended(Exception):
    """The capture side failed or was interrupted: the operator stops."""


class _CameraPace:
    """When captures are due, and whether the operator must wait for a late one."""

    def __init__(self, capture_hz: float) -> None:
        if not capture_hz > 0:
            raise ValueError(f"capture_hz must be positive, got {capture_hz}")
        self.period = 1.0 / capture_hz
        self.last_start = time.monotonic() - self.period  # the first capture is due at once

    def due_in(self) -> float:
        return self.last_start + self.period - time.monotonic()

    def overdue(self) -> bool:
        """More than half a period late: the robot would drive past the next capture's place."""
        return time.monotonic() - self.last_start > 1.5 * self.period


def drive_with_captures(
    traversal: Traversal,
    base: Base,
    torso: Torso,
    true_pose: Callable[[], Pose2D],
    capture: Callable[[], C],
    on_capture: Callable[[C], None],
    *,
    capture_hz: float,
    params: OperatorParams = OperatorParams(),
    on_tick: Callable[[float], None] | None = None,
    max_duration_s: float | None = None,
    stuck_timeout_s: float = 10.0,
) -> float:
    """:func:`drive_traversal` on an operator thread while this thread calls ``capture()`` at
    ``capture_hz`` and hands each result to ``on_capture``; returns the elapsed seconds.

    Captures run on the calling thread (call from the thread that owns the GL context), so a slow
    render (0.07-0.8 s for three cameras here) never delays a base command: the base's watchdog stops
    a robot that hears none for ``base.command_timeout_s``. The operator waits for the camera: it
    stands still while a capture is over half a period late, so captures stay about
    ``speed / capture_hz`` apart along the path however long rendering takes. ``on_tick(t)`` (operator
    thread) and ``on_capture`` (this thread) never run at the same time. An exception on either side
    ends both and is raised here, with the base stopped.
    """
    pace = _CameraPace(capture_hz)
    finished, ended, callbacks = threading.Event(), threading.Event(), threading.Lock()
    outcome: list[float | BaseException] = []

    def tick(t: float) -> None:
        if ended.is_set():
            raise _Ended
        if on_tick is not None:
            with callbacks:
                on_tick(t)

    def operate() -> None:
        try:
            outcome.append(
                drive_traversal(
                    traversal,
                    base,
                    torso,
                    true_pose,
                    params=params,
                    on_tick=tick,
                    hold=pace.overdue,
                    max_duration_s=max_duration_s,
                    stuck_timeout_s=stuck_timeout_s,
                )
            )
        except BaseException as e:  # re-raised on the calling thread
            outcome.append(e)
        finally:
            finished.set()

    operator = threading.Thread(target=operate, name="sim-operator", daemon=True)
    operator.start()
    try:
        while not finished.is_set():
            wait = pace.due_in()
            if wait > 0:
                finished.wait(wait)
                continue
            pace.last_start = time.monotonic()
            result = capture()
            with callbacks:
                on_capture(result)
    finally:
        ended.set()
        operator.join()
    (result_or_error,) = outcome
    if isinstance(result_or_error, BaseException):
        raise result_or_error
    return result_or_error
