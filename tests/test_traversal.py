"""The scripted operator with captures on their own thread (sim.traversal.drive_with_captures), on a
kinematic stand-in for the base, so the timing is the operator's own and not the simulator's."""

from __future__ import annotations

import math
import threading
import time

import pytest

from sim.scene import Pass, Traversal
from sim.traversal import OperatorParams, drive_with_captures

PARAMS = OperatorParams(speed=0.5, rate_hz=50.0)


class _KinematicBase:
    """Unicycle integrated at each call; records when commands arrive and what they were."""

    def __init__(self) -> None:
        self.pose = [0.0, 0.0, 0.0]
        self.cmd = (0.0, 0.0)
        self.at = time.monotonic()
        self.commands: list[tuple[float, float, float]] = []  # (time, v, omega)
        self.lock = threading.Lock()

    def _advance(self) -> None:
        now = time.monotonic()
        dt, self.at = now - self.at, now
        v, w = self.cmd
        x, y, yaw = self.pose
        self.pose = [x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw + w * dt]

    def command(self, v: float, omega: float) -> None:
        with self.lock:
            self._advance()
            self.cmd = (v, omega)
            self.commands.append((time.monotonic(), v, omega))

    def stop(self) -> None:
        self.command(0.0, 0.0)

    def true_pose(self) -> tuple[float, float, float]:
        with self.lock:
            self._advance()
            return tuple(self.pose)


class _Torso:
    def move_to(self, height: float) -> None:
        self.h = height

    def height(self) -> float:
        return self.h


def _straight(length_m: float) -> Traversal:
    return Traversal(passes=[Pass(waypoints=[(0.0, 0.0), (length_m, 0.0)], torso_m=0.1)])


def test_a_slow_camera_never_starves_the_base_and_captures_stay_close_along_the_path():
    base = _KinematicBase()
    starts: list[tuple[float, float]] = []  # (time, x) at each capture's start

    def capture() -> float:
        starts.append((time.monotonic(), base.true_pose()[0]))
        time.sleep(0.25)  # a render 2.5 capture periods long
        return starts[-1][1]

    seen: list[float] = []
    drive_with_captures(
        _straight(1.5), base, _Torso(), base.true_pose, capture, seen.append, capture_hz=10.0, params=PARAMS
    )
    assert seen == [x for _, x in starts]
    gaps = [b[0] - a[0] for a, b in zip(base.commands, base.commands[1:], strict=False)]
    # Commands at the operator's 50 Hz throughout (the base's watchdog is 0.25 s); with the capture in
    # the operator's loop, each 0.25 s render would be a 0.25 s gap.
    assert max(gaps) < 0.15, max(gaps)
    # The operator waits for the camera: driving only until a capture is 1.5 periods late, the robot
    # covers about speed * 0.15 s (+ a tick or two) between capture starts, not speed * 0.25 s.
    steps = [b[1] - a[1] for a, b in zip(starts, starts[1:], strict=False)]
    assert max(steps) < PARAMS.speed * 0.2, max(steps)
    assert any(v == 0.0 for _, v, _ in base.commands[len(base.commands) // 4 :])  # it did hold
    assert base.true_pose()[0] > 1.3  # and it still reached the end
    assert base.commands[-1][1:] == (0.0, 0.0)


def test_a_failing_capture_stops_the_operator_and_the_base():
    base = _KinematicBase()
    calls = []

    def capture() -> None:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("render failed")

    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="render failed"):
        drive_with_captures(
            _straight(5.0), base, _Torso(), base.true_pose, capture, lambda _: None, capture_hz=20.0,
            params=PARAMS,
        )  # fmt: skip
    assert time.monotonic() - t0 < 2.0  # not the 10 s the path takes
    stopped_at = len(base.commands)
    assert base.commands[-1][1:] == (0.0, 0.0)
    time.sleep(0.1)
    assert len(base.commands) == stopped_at  # the operator thread has ended


def test_an_operator_error_ends_the_captures_and_is_raised_here():
    base = _KinematicBase()
    captures = []

    def on_tick(t: float) -> None:
        if t > 0.3:
            raise ConnectionError("bus off")

    with pytest.raises(ConnectionError, match="bus off"):
        drive_with_captures(
            _straight(5.0), base, _Torso(), base.true_pose, lambda: None, captures.append, capture_hz=20.0,
            params=PARAMS, on_tick=on_tick,
        )  # fmt: skip
    n = len(captures)
    assert 3 <= n <= 12  # ~0.3 s at 20 Hz
    assert base.commands[-1][1:] == (0.0, 0.0)


def test_capture_rate_must_be_positive():
    base = _KinematicBase()
    with pytest.raises(ValueError, match="capture_hz"):
        drive_with_captures(
            _straight(1.0), base, _Torso(), base.true_pose, lambda: None, print, capture_hz=0.0
        )
