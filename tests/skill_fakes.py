"""Fakes for the find_object skill and behaviour tests: a kinematic base, an instant torso, a camera-less
rig and a world model over a synthetic occupancy grid with programmable language queries.

The fake world model implements the interface the skill uses (see skills.world_model.WorldModel):
start/stop/check, base_pose, occupancy, query, heatmap, latest_view, wait_for_frames, stats.
Localization is perfect (the base's integrated pose), so tests isolate the skill's logic.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hardware.config import RobotConfig
from hardware.diff_drive import planar_pose
from hardware.errors import DriveFault, SerialProtocolError
from hardware.interfaces import (
    Base,
    CameraFrame,
    CameraRig,
    DeviceStatus,
    DriveState,
    Odometry,
    RigFrames,
    Torso,
)
from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from skills.world_model import View, WorldStats


class FakeBase(Base):
    """Integrates (v, omega) at 200 Hz; the watchdog zeroes a command older than command_timeout_s.
    ``fault()`` latches a DriveFault: later commands raise it and the base stands still."""

    def __init__(self, cfg: RobotConfig, pose: tuple[float, float, float]) -> None:
        self.cfg = cfg
        self.pose = list(pose)
        self.v = self.omega = 0.0
        self._last_cmd = 0.0
        self.commands = 0
        self.faulted: str | None = None
        self.fault_after_commands: int | None = None
        self.turned = 0.0  # total |yaw| travelled (rad)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        dt = 0.005
        t = time.monotonic()
        while not self._stop.wait(dt):
            now = time.monotonic()
            h = now - t
            t = now
            with self._lock:
                if now - self._last_cmd > self.cfg.base.command_timeout_s or self.faulted:
                    self.v = self.omega = 0.0
                x, y, yaw = self.pose
                mid = yaw + 0.5 * self.omega * h
                self.pose = [
                    x + self.v * h * math.cos(mid),
                    y + self.v * h * math.sin(mid),
                    yaw + self.omega * h,
                ]
                self.turned += abs(self.omega) * h

    def planar(self) -> tuple[float, float, float]:
        with self._lock:
            x, y, yaw = self.pose
        return x, y, math.atan2(math.sin(yaw), math.cos(yaw))

    @property
    def moving(self) -> bool:
        with self._lock:
            return self.v != 0.0 or self.omega != 0.0

    def fault(self, message: str = "injected drive fault") -> None:
        with self._lock:
            self.faulted = message
            self.v = self.omega = 0.0

    def enable(self) -> None:
        pass

    def command(self, v: float, omega: float) -> None:
        if self.fault_after_commands is not None and self.commands >= self.fault_after_commands:
            self.fault()
        if self.faulted:
            raise DriveFault(self.faulted)
        b = self.cfg.base
        with self._lock:
            self.v = float(np.clip(v, -b.max_linear_velocity, b.max_linear_velocity))
            self.omega = float(np.clip(omega, -b.max_angular_velocity, b.max_angular_velocity))
            self._last_cmd = time.monotonic()
            self.commands += 1

    def stop(self) -> None:
        with self._lock:
            self.v = self.omega = 0.0

    def odometry(self) -> Odometry:
        x, y, yaw = self.planar()
        return Odometry(time.monotonic(), x, y, yaw, self.v, self.omega)

    def status(self) -> DeviceStatus:
        return DeviceStatus(DriveState.FAULT if self.faulted else DriveState.READY, self.faulted)

    def estop(self) -> None:
        self.fault("e-stop")

    def reset_estop(self) -> None:
        self.faulted = None

    def reset(self) -> None:
        self.faulted = None

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


class FakeTorso(Torso):
    """Moves at ``speed`` m/s (fast, so tests stay short); records the targets it was sent.

    ``link_faults``: this many move_to calls raise a link fault (SerialProtocolError) and latch it
    until reset(); ``dead_link``: reset() raises too. ``resets`` counts reset() calls."""

    def __init__(self, cfg: RobotConfig, speed: float = 2.0) -> None:
        self.cfg = cfg
        self.speed = speed
        self._h0, self._target, self._t0 = 0.0, 0.0, time.monotonic()
        self.targets: list[float] = []
        self.stuck = False
        self.link_faults, self.dead_link, self.resets = 0, False, 0
        self._latched = False

    def home(self) -> None:
        self.move_to(self.cfg.torso.min_height_m)

    def move_to(self, height: float) -> None:
        if self._latched or self.link_faults > 0:
            self._latched, self.link_faults = True, max(0, self.link_faults - 1)
            raise SerialProtocolError("torso fault latched: no valid reply to STATUS (fake link)")
        t = self.cfg.torso
        if not t.min_height_m <= height <= t.max_height_m:
            raise ValueError(f"torso height {height} outside [{t.min_height_m}, {t.max_height_m}]")
        self._h0, self._target, self._t0 = self.height(), height, time.monotonic()
        self.targets.append(height)

    def height(self) -> float:
        if self.stuck:
            return self._h0
        step = self.speed * (time.monotonic() - self._t0)
        d = self._target - self._h0
        return self._target if abs(d) <= step else self._h0 + math.copysign(step, d)

    def stop(self) -> None:
        self._h0 = self._target = self.height()
        self._t0 = time.monotonic()

    def status(self) -> DeviceStatus:
        return DeviceStatus(DriveState.FAULT if self._latched else DriveState.READY)

    def reset(self) -> None:
        self.resets += 1
        if self.dead_link:
            raise SerialProtocolError("no valid reply to STOP after 4 attempt(s) (fake link)")
        self._latched = False
        self.stop()


class FakeRig(CameraRig):
    def __init__(self, cfg: RobotConfig) -> None:
        self.cfg = cfg

    @property
    def camera_names(self) -> list[str]:
        return self.cfg.camera_names

    def capture(self) -> RigFrames:
        raise AssertionError("the skill must not capture: the world model owns the rig")


@dataclass
class FakeQuery:
    """The fields of mapping.language.query.QueryResult the skill reads."""

    query: str
    found: bool
    point: np.ndarray | None
    score: float
    candidates: list[FakeCandidate] = field(default_factory=list)
    latency_ms: float = 1.0


@dataclass
class FakeCandidate:
    point: np.ndarray
    score: float


class Room:
    """A square room (walls occupied) with rectangular obstacles; cells outside ``known`` are unknown.

    Coordinates in metres, map frame. ``walls`` at |x|, |y| = half; obstacles: (xmin, ymin, xmax, ymax).
    """

    def __init__(self, half: float = 3.0, res: float = 0.05) -> None:
        self.half, self.res = half, res
        n = int(round(2 * (half + 0.2) / res))
        self.origin = (-half - 0.2, -half - 0.2)
        self.truth = np.full((n, n), FREE, np.int8)
        self.known = np.ones((n, n), bool)
        grid = OccupancyGrid(self.truth, res, self.origin)
        xy = grid.cell_to_world(np.argwhere(np.ones((n, n), bool))).reshape(n, n, 2)
        self._xy = xy
        wall = (np.abs(xy[..., 0]) >= half) | (np.abs(xy[..., 1]) >= half)
        self.truth[wall] = OCCUPIED

    def add_box(self, box: tuple[float, float, float, float]) -> None:
        self.truth[self._mask(box)] = OCCUPIED

    def set_known(self, box: tuple[float, float, float, float] | None) -> None:
        """Only ``box`` is known (None: everything)."""
        self.known[:] = True if box is None else self._mask(box)

    def reveal(self, box: tuple[float, float, float, float]) -> None:
        self.known |= self._mask(box)

    def hide(self, box: tuple[float, float, float, float]) -> None:
        self.known &= ~self._mask(box)

    def _mask(self, box: tuple[float, float, float, float]) -> np.ndarray:
        x0, y0, x1, y1 = box
        x, y = self._xy[..., 0], self._xy[..., 1]
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    def raw(self) -> OccupancyGrid:
        data = np.where(self.known, self.truth, UNKNOWN).astype(np.int8)
        return OccupancyGrid(data, self.res, self.origin)


class FakeWorldModel:
    """Perfect localization (the fake base's pose) over a :class:`Room`.

    ``visible(world) -> bool`` says when the object at ``object_point`` has been seen (e.g. after the
    scan has turned); the query then scores ``score_found``, else ``score_missing`` (with the object as
    a candidate of that score when ``missing_candidate``). ``on_pose``:
    called with the pose on each occupancy() call (tests reveal map parts or add obstacles there).
    ``view_depth``: the front camera's depth image value (m) for verification (small = occluded).
    ``crops_pending``: stats()'s count of keyframes waiting for their crop pyramid (tests set it).
    ``object_middle``: object_center()'s answer (a wide object's middle; None: the point itself).
    ``also_candidates``: more candidates of a found query (other parts of the object, decoys).
    """

    def __init__(
        self,
        cfg: RobotConfig,
        base: FakeBase,
        torso: FakeTorso,
        room: Room,
        *,
        object_point: tuple[float, float, float] | None = None,
        visible: Callable[[FakeWorldModel], bool] = lambda w: True,
        score_found: float = 0.8,
        score_missing: float = 0.3,
        missing_candidate: bool = False,
        view_depth: float = 8.0,
        object_middle: tuple[float, float, float] | None = None,
    ) -> None:
        self.cfg, self.base, self.torso, self.room = cfg, base, torso, room
        self.object_middle = object_middle
        self.object_point = None if object_point is None else np.asarray(object_point, float)
        self.visible = visible
        self.score_found, self.score_missing = score_found, score_missing
        self.missing_candidate = missing_candidate
        self.view_depth = view_depth
        self.on_pose: Callable[[tuple[float, float, float]], None] | None = None
        self.error: BaseException | None = None
        self.pose_available = True
        self.frames_available = True
        self.frame_waits: list[float] = []  # timeout_s of each wait_for_frames call
        self.starts = self.stops = 0
        self.queries: list[str] = []
        self.plans_seen = 0
        self.frames = 0
        self.crops_pending: Callable[[], int] = lambda: 0
        self.also_candidates: list[FakeCandidate] = []

    # lifecycle
    def start(self) -> None:
        self.starts += 1

    def stop(self) -> None:
        self.stops += 1
        self.check()

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    # what the skill reads
    def base_pose(self) -> tuple[float, float, float] | None:
        return self.base.planar() if self.pose_available else None

    def occupancy(self, *, fresh: bool = False) -> tuple[OccupancyGrid, OccupancyGrid]:
        if self.on_pose is not None:
            self.on_pose(self.base.planar())
        raw = self.room.raw()
        return raw, raw.inflate(self.cfg.inflation_radius_m)

    def query(self, text: str) -> FakeQuery:
        self.queries.append(text)
        if self.object_point is not None and self.visible(self):
            return FakeQuery(
                text,
                self.score_found >= self.cfg.language.found_threshold,
                self.object_point,
                self.score_found,
                list(self.also_candidates),
            )
        cands = []
        if self.missing_candidate and self.object_point is not None:
            cands = [FakeCandidate(self.object_point, self.score_missing)]
        return FakeQuery(text, False, None, self.score_missing, cands)

    def heatmap(
        self, text: str, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int
    ) -> np.ndarray:
        return np.zeros((height, width), np.float32)

    def object_center(self, text: str, point: np.ndarray) -> np.ndarray:
        """``object_middle`` when set (a wide object whose query point is one end of it), else the point."""
        return np.asarray(point if self.object_middle is None else self.object_middle, float)

    def stats(self) -> WorldStats:
        self.frames += 1
        return WorldStats(
            frames=self.frames,
            keyframes=self.frames // 3,
            gaussians=100 * self.frames,
            psnr=20.0,
            crops_pending=self.crops_pending(),
        )

    def latest_view(self, camera: str) -> View:
        T = planar_pose(*self.base.planar())
        h = self.torso.height()
        cam = self.cfg.camera(camera)
        w, hh = cam.width // 4, cam.height // 4
        frame = CameraFrame(
            camera,
            time.monotonic(),
            np.zeros((hh, w, 3), np.uint8),
            np.full((hh, w), self.view_depth, np.float32),
            cam.intrinsics.matrix(0.25),
        )
        return View(frame, T @ self.cfg.T_base_cam(camera, h), h)

    def wait_for_frames(self, n: int, timeout_s: float) -> bool:
        self.frame_waits.append(timeout_s)
        return self.frames_available


def fast_cfg(cfg: RobotConfig, speedup: float = 5.0) -> RobotConfig:
    """robot.yaml with a base and follower ``speedup`` times as quick, so unit tests drive their few
    metres in seconds.

    Speeds and accelerations scale by ``speedup``. Blocked checks come ``speedup`` times as often, so
    each covers as much ground as robot.yaml's; the control rate scales by ``speedup / 2`` (never
    below robot.yaml's), so at 5x a control period covers twice the ground. Over ROS 2 (odometry a
    DDS hop behind) use 2.5: at 5x the final turns oscillated.
    """
    b = cfg.base
    base = b.model_copy(
        update={
            "max_linear_velocity": b.max_linear_velocity * speedup,
            "max_angular_velocity": b.max_angular_velocity * speedup,
            "max_linear_acceleration": b.max_linear_acceleration * speedup,
            "max_angular_acceleration": b.max_angular_acceleration * speedup,
        }
    )
    nav = cfg.navigation
    f = nav.follower
    follower = f.model_copy(
        update={
            "cruise_speed": f.cruise_speed * speedup,
            "max_angular_speed": f.max_angular_speed * speedup,
            "rate_hz": f.rate_hz * max(1.0, speedup / 2),
            "blocked_check_period_s": f.blocked_check_period_s / speedup,
        }
    )
    return cfg.model_copy(update={"base": base, "navigation": nav.model_copy(update={"follower": follower})})


def check_stopped(base: FakeBase) -> None:
    """The base stands still now and stays still (no late command from a leftover thread)."""
    assert not base.moving, "the base is still moving"
    n = base.commands
    time.sleep(0.3)
    assert base.commands == n, "commands kept arriving after the skill returned"
    assert not base.moving
