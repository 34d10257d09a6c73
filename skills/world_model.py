"""The skill's world model: online mapping from the robot's sensors, and the views the skill needs.

A :class:`WorldModel` owns a :class:`mapping.mapper.Mapper`. While started, a capture thread feeds it
from the hardware interfaces (rig captures bracketed by wheel odometry; the torso height comes with
each capture) and a training thread trains the splat (and the language field) at a bounded duty cycle,
so the drivers' real-time threads and the path follower keep their share of the CPU. The skill reads:

- :meth:`base_pose`: the mapper's T_map_base as (x, y, yaw);
- :meth:`occupancy`: (raw, inflated) grids from the Gaussians (:func:`nav.occupancy.grid_from_gaussians`)
  with the robot's past positions as free space, inflated by the footprint radius; a background
  thread keeps a recent one, so reading it costs the path follower nothing;
- :meth:`query` / :meth:`heatmap`: a :class:`mapping.language.query.LanguageMap` built from the mapper's
  Gaussian snapshot and the trained field;
- :meth:`latest_view`: the last capture of a camera with its pose from the world model;
- :meth:`stats`: frames, keyframes, Gaussians, PSNR for progress events.

Every public method is thread-safe. The map persists across :meth:`start` / :meth:`stop` cycles.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from hardware.config import RobotConfig
from hardware.diff_drive import planar, planar_pose
from hardware.errors import HardwareFault
from hardware.interfaces import Base, CameraFrame, CameraRig, Odometry, RigFrames, Torso
from mapping.language.crop_evidence import CropEvidence, index_keyframes, with_crop_evidence
from mapping.language.encoders import Encoder
from mapping.language.query import LanguageMap, QueryResult
from mapping.language.trainer import LanguageTrainer
from mapping.mapper import Mapper
from nav.occupancy import OccupancyGrid, grid_from_gaussians


@dataclass(frozen=True)
class WorldModelSettings:
    """capture_hz: rig capture rate; train_duty: share of wall time the training thread may compute
    (it sleeps in between), in (0, 1]; torch_threads: intra-op threads while started (restored on
    stop); grid_period_s: how often the background thread refreshes the occupancy grids;
    language_refresh_steps: the language map's per-Gaussian cache is rebuilt once the field has trained
    this many steps since the last build (its answer changes only as it trains; a rebuild over 300k
    Gaussians costs a standing robot 8-20 s, and the crop evidence is current at every query);
    crop_evidence: queries also read the keyframes' crop embeddings directly
    (:mod:`mapping.language.crop_evidence`);
    trail_spacing_m: spacing of the recorded robot positions (free space for the grid);
    odometry_hz: how often wheel odometry is fed to the tracker, apart from the captures (a capture
    that arrived before it was read, as over ROS 2, needs readings around its stamp to interpolate);
    still_capture_hz / still_language_repeat / still_torch_threads: while the robot stands still for
    training (:meth:`set_training_duty`): capture rate (still frames add nothing to the map, and
    capturing and tracking them took most of the CPU), language-field steps per splat step (the splat
    of a still robot has little new to learn; the field needs hundreds of steps) and intra-op threads;
    queries (training paused) use ``still_torch_threads`` too."""

    capture_hz: float = 5.0
    still_capture_hz: float = 0.5
    still_language_repeat: int = 4
    still_torch_threads: int = 2
    train_duty: float = 0.5
    torch_threads: int = 1
    grid_period_s: float = 1.0
    language_refresh_steps: int = 50
    crop_evidence: bool = True
    trail_spacing_m: float = 0.05
    odometry_hz: float = 20.0

    def __post_init__(self) -> None:
        if not self.capture_hz > 0 or not self.still_capture_hz > 0 or not self.odometry_hz > 0:
            raise ValueError(
                f"WorldModelSettings.capture_hz, still_capture_hz and odometry_hz must be > 0, got "
                f"{self.capture_hz}, {self.still_capture_hz}, {self.odometry_hz}"
            )
        if not 0 < self.train_duty <= 1:
            raise ValueError(f"WorldModelSettings.train_duty must be in (0, 1], got {self.train_duty}")
        if self.still_language_repeat < 1 or self.still_torch_threads < 1:
            raise ValueError(
                f"WorldModelSettings.still_language_repeat and still_torch_threads must be >= 1, got "
                f"{self.still_language_repeat}, {self.still_torch_threads}"
            )
        if self.torch_threads < 1:
            raise ValueError(f"WorldModelSettings.torch_threads must be >= 1, got {self.torch_threads}")
        if self.language_refresh_steps < 1:
            raise ValueError(
                f"WorldModelSettings.language_refresh_steps must be >= 1, got {self.language_refresh_steps}"
            )


@dataclass(frozen=True)
class WorldStats:
    """frames: captures given to the mapper; keyframes: mapper keyframes; gaussians: map size; psnr:
    dB of the last training step (None before one); training_steps; capture_hz: measured rate."""

    frames: int
    keyframes: int
    gaussians: int
    psnr: float | None
    training_steps: int = 0
    capture_hz: float | None = None
    language_steps: int | None = None  # None: this world model has no language field
    crops_pending: int | None = None  # keyframes waiting for their crop pyramid (None: no language)


@dataclass(frozen=True)
class View:
    """One camera's last capture and T_world_cam (4, 4) from the world model's pose at that capture."""

    frame: CameraFrame
    T_world_cam: np.ndarray
    torso_height: float


class WorldModel:
    """Online map of the robot's surroundings; see the module docstring.

    workdir: the mapper's working folder (keyframe images, crop pyramids); encoder: the language
    encoder (default: robot.yaml's). The robot is only read (odometry, frames); the world model never
    commands it.
    """

    def __init__(
        self,
        cfg: RobotConfig,
        base: Base,
        torso: Torso,
        rig: CameraRig,
        workdir: Path | str,
        *,
        settings: WorldModelSettings | None = None,
        encoder: Encoder | None = None,
    ) -> None:
        self.cfg = cfg
        self.base = base
        self.torso = torso
        self.rig = rig
        self.settings = settings or WorldModelSettings()
        self._capture_hz = self.settings.capture_hz  # lowered while standing still for training
        self.mapper = Mapper(cfg, workdir, encoder=encoder, realtime=True)
        self.mapper.trainer.duty_cycle = self.settings.train_duty
        assert self.mapper.language is not None  # the Mapper trains the language field by default
        self.language: LanguageTrainer = self.mapper.language
        self._lmap: tuple[int, LanguageMap] | None = None  # (field steps at the build, the map)
        self._lmap_lock = threading.Lock()
        self._evidence = (
            CropEvidence(self.language.encoder, list(cfg.language.negatives))
            if self.settings.crop_evidence
            else None
        )
        self._evidence_lock = threading.Lock()
        self._cond = threading.Condition()
        self._frames: dict[str, View] = {}
        self._frame_count = 0
        self._capture_stamps: list[float] = []
        self._trail: list[np.ndarray] = []
        self._grids: tuple[float, OccupancyGrid, OccupancyGrid] | None = None
        self._grid_lock = threading.Lock()
        self._stop = threading.Event()
        self._wake_capture = threading.Event()  # a new capture rate or stop: do not sleep out the old period
        self._threads: list[threading.Thread] = []
        self._users = 0
        self._users_lock = threading.Lock()
        self._error: BaseException | None = None
        self._torch_threads_before: int | None = None
        self._odom_lock = threading.Lock()  # the mapper's pose and the odometry it has seen, together
        self._fed_odom: Odometry | None = None

    # -- lifecycle -------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return bool(self._threads)

    def start(self) -> None:
        """Start capturing and training. Calls nest: each start() needs its stop(), and the threads
        run until the last user stops (a mission tree and the skill inside it share one world model)."""
        with self._users_lock:
            self._users += 1
            if self._threads:
                return
            self._error = None
            self._stop.clear()
            self._torch_threads_before = torch.get_num_threads()
            torch.set_num_threads(self.settings.torch_threads)
            self._threads = [
                threading.Thread(target=self._guard(self._capture_loop), name="world-capture", daemon=True),
                threading.Thread(target=self._guard(self._grid_loop), name="world-grid", daemon=True),
                threading.Thread(target=self._guard(self._odometry_loop), name="world-odometry", daemon=True),
            ]
            self.mapper.start_training()
            for t in self._threads:
                t.start()

    def stop(self) -> None:
        """End one start(); the last stops capturing and training (the map is kept) and re-raises an
        error that ended a thread."""
        with self._users_lock:
            if self._users == 0:
                return
            self._users -= 1
            if self._users > 0:
                return
            self._stop.set()
            self._wake_capture.set()
            for t in self._threads:
                t.join()
            self._threads = []
            try:
                self.mapper.stop_training()  # re-raises a training error
            finally:
                if self._torch_threads_before is not None:
                    torch.set_num_threads(self._torch_threads_before)
        self.check()

    def check(self) -> None:
        """Re-raise the error that ended the capture or training thread (a HardwareFault as is)."""
        if self._error is not None:
            raise self._error

    def _guard(self, loop):  # noqa: ANN001, ANN202 - wraps a thread body
        def run() -> None:
            try:
                loop()
            except BaseException as e:  # surfaced by check()/stop(): a dead thread must not be silent
                self._error = e
                self._stop.set()
                self._wake_capture.set()
                with self._cond:
                    self._cond.notify_all()

        return run

    # -- threads ---------------------------------------------------------------------------------
    def _add_odometry(self) -> None:
        odo = self.base.odometry()
        with self._odom_lock:
            if self._fed_odom is None or odo.stamp > self._fed_odom.stamp:  # a repeat is not a new one
                if self.mapper.add_odometry(odo):
                    self._fed_odom = odo

    def _odometry_loop(self) -> None:
        period = 1.0 / self.settings.odometry_hz
        while not self._stop.wait(period):
            self._add_odometry()

    def _capture_loop(self) -> None:
        while not self._stop.is_set():
            t0 = time.monotonic()
            period = 1.0 / self._capture_hz
            self._add_odometry()
            rig = self.rig.capture()
            self._add_odometry()  # bracket the capture so its stamp interpolates
            self._integrate(rig)
            self._wake_capture.wait(max(0.0, period - (time.monotonic() - t0)))
            self._wake_capture.clear()

    def _integrate(self, rig: RigFrames) -> None:
        self.mapper.add_frames(rig)  # keyframes also go to the language field's crop-pyramid worker
        T = self.mapper.base_pose()
        views = {}
        if T is not None:
            xy = T[:2, 3].copy()
            if not self._trail or np.linalg.norm(self._trail[-1] - xy) >= self.settings.trail_spacing_m:
                with self._cond:
                    self._trail.append(xy)
            views = {
                name: View(frame, T @ self.cfg.T_base_cam(name, rig.torso_height), rig.torso_height)
                for name, frame in rig.frames.items()
            }
        with self._cond:
            self._frames.update(views)
            self._frame_count += 1
            self._capture_stamps = [*self._capture_stamps[-9:], time.monotonic()]
            self._cond.notify_all()

    # -- what the skill reads --------------------------------------------------------------------
    def base_pose(self) -> tuple[float, float, float] | None:
        """(x, y, yaw) of base_link in the map frame now, None before the first tracked frame.

        The mapper's estimate (last tracked frame + wheel motion it has been given) composed with the
        wheel motion since, read from the base now: captures may come seconds apart on a loaded CPU,
        while the path follower needs the pose at its control rate."""
        with self._odom_lock:
            T = self.mapper.base_pose()
            fed = self._fed_odom
        if T is None:
            return None
        if fed is not None:
            try:
                now = self.base.odometry()
            except HardwareFault:  # a faulted base stands still: the last reading holds
                now = fed
            T = T @ np.linalg.inv(planar_pose(fed.x, fed.y, fed.yaw)) @ planar_pose(now.x, now.y, now.yaw)
        return planar(T)

    def trajectory(self) -> np.ndarray:
        """(M, 2) positions the robot's centre has been (spaced ``trail_spacing_m``), map frame."""
        with self._cond:
            return np.array(self._trail, float).reshape(-1, 2)

    def occupancy(self, *, fresh: bool = False) -> tuple[OccupancyGrid, OccupancyGrid]:
        """(raw, inflated) grids of the map. By default the latest grid the background refresher made
        (at once: the path follower checks its path with it); ``fresh``: computed now from the current
        Gaussians (for planning). Before anything is mapped: a small unknown grid around the origin."""
        with self._grid_lock:
            grids = self._grids
        if fresh or grids is None:
            return self._compute_grids()
        return grids[1], grids[2]

    def _compute_grids(self) -> tuple[OccupancyGrid, OccupancyGrid]:
        t0 = time.monotonic()
        snap = self.mapper.gaussians()
        trail = self.trajectory()
        bounds = None if len(snap.means) or len(trail) else (-1.0, -1.0, 1.0, 1.0)
        raw = grid_from_gaussians(snap, self.cfg.navigation, free_xy=trail, bounds=bounds)
        inflated = raw.inflate(self.cfg.inflation_radius_m)
        with self._grid_lock:
            if self._grids is None or self._grids[0] <= t0:
                self._grids = (t0, raw, inflated)
        return raw, inflated

    def _grid_loop(self) -> None:
        """Refresh the grids every ``grid_period_s``, or less often when computing them takes long
        (at most a third of the time), so the path follower always has a recent grid at no cost."""
        while not self._stop.is_set():
            t0 = time.monotonic()
            self._compute_grids()
            busy = time.monotonic() - t0
            self._stop.wait(max(self.settings.grid_period_s - busy, 2.0 * busy))

    def stats(self) -> WorldStats:
        st = self.mapper.stats()
        with self._cond:
            frames, stamps = self._frame_count, list(self._capture_stamps)
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else None
        return WorldStats(
            frames=frames,
            keyframes=st.keyframes,
            gaussians=st.gaussians,
            psnr=st.last_step_psnr,
            training_steps=st.training_steps,
            capture_hz=rate,
            language_steps=self.language.step_count,
            crops_pending=self.language.pyramid.pending(),
        )

    def set_training_duty(self, duty: float | None) -> None:
        """The robot stands still: let training use ``duty`` of the wall time (in (0, 1]), capture at
        ``still_capture_hz``, take ``still_language_repeat`` language steps per splat step and use
        ``still_torch_threads``; None (moving again) restores the moving settings."""
        s, still = self.settings, duty is not None
        duty = s.train_duty if duty is None else duty
        if not 0 < duty <= 1:
            raise ValueError(f"training duty must be in (0, 1], got {duty}")
        self.mapper.trainer.duty_cycle = duty
        self.mapper.trainer.co_trainer_repeat = s.still_language_repeat if still else 1
        self._capture_hz = s.still_capture_hz if still else s.capture_hz
        self._wake_capture.set()  # moving again: the next capture is due now, not 2 s later
        torch.set_num_threads(s.still_torch_threads if still else s.torch_threads)

    def latest_view(self, camera: str) -> View | None:
        """The last capture of ``camera`` with its pose, None before one was tracked."""
        with self._cond:
            return self._frames.get(camera)

    def wait_for_frames(self, n: int, timeout_s: float) -> bool:
        """Block until ``n`` more captures were integrated; False on timeout or a stopped world model."""
        t_end = time.monotonic() + timeout_s
        with self._cond:
            target = self._frame_count + n
            while self._frame_count < target:
                left = t_end - time.monotonic()
                if left <= 0 or self._stop.is_set():
                    return False
                self._cond.wait(left)
            return True

    def language_map(self) -> LanguageMap | None:
        """The query structure over the Gaussians and field (rebuilt once the field has trained
        ``language_refresh_steps`` steps since the last build); None before the field has trained or
        while the map is empty."""
        with self._lmap_lock:
            with self.language.lock:  # a consistent copy; the cache is built outside the lock
                steps = self.language.step_count
                if self._lmap is not None and steps - self._lmap[0] < self.settings.language_refresh_steps:
                    return self._lmap[1]
                if self.language.field is None:
                    return None
                field = copy.deepcopy(self.language.field)
            snap = self.mapper.gaussians()
            if len(snap.means) == 0:
                return None
            if self._lmap is None:
                lmap = LanguageMap(snap, field, self.language.encoder, self.cfg.language)
            else:
                lmap = self._lmap[1]
                lmap.refresh(snap, field)
            self._lmap = (steps, lmap)
            return lmap

    def query(self, text: str) -> QueryResult:
        """Localize ``text`` in the map: the field's answer (:meth:`mapping.language.query.LanguageMap.query`;
        nothing before the field has trained) merged with the keyframes' crop evidence
        (:mod:`mapping.language.crop_evidence`, when ``settings.crop_evidence``).

        Training pauses meanwhile and the query takes ``still_torch_threads`` (:meth:`_answering`).
        ``latency_ms`` is this call's wall time, rebuild included."""
        t0 = time.perf_counter()
        with self._answering():
            lmap = self.language_map()
            if lmap is None:
                res = QueryResult(text, False, None, 0.0, 0.0, [], np.zeros(0, np.float32), 0.0)
            else:
                res = lmap.query(text)
            if self._evidence is not None:
                with self._evidence_lock:  # indexing new keyframes and reading them, one query at a time
                    poses = index_keyframes(
                        self._evidence, self.language.pyramid, dict(self.mapper.trainer.store.keyframes)
                    )
                    res = with_crop_evidence(res, self._evidence, poses, self.cfg.language.found_threshold)
        return replace(res, latency_ms=(time.perf_counter() - t0) * 1000.0)

    def heatmap(
        self, text: str, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int
    ) -> np.ndarray:
        """(height, width) float32 relevancy of ``text`` in [0, 1] seen from T_world_cam (4, 4) with
        intrinsics K (3, 3); zeros before the field has trained. Training pauses meanwhile, as for
        :meth:`query`."""
        with self._answering():
            lmap = self.language_map()
            if lmap is None:
                return np.zeros((height, width), np.float32)
            return lmap.heatmap(text, T_world_cam, K, width, height)

    def object_center(self, text: str, point: np.ndarray) -> np.ndarray:
        """(3,) map frame: the middle of the object ``text`` found at ``point`` (3,), which is one peak
        on it (:meth:`mapping.language.query.LanguageMap.extent_center`); ``point`` itself before the
        field has trained. Training pauses meanwhile, as for :meth:`query`."""
        with self._answering():
            lmap = self.language_map()
            return np.asarray(point, np.float64) if lmap is None else lmap.extent_center(text, point)

    @contextmanager
    def _answering(self) -> Iterator[None]:
        """Training paused and ``still_torch_threads`` intra-op threads on the calling thread while a
        caller waits for an answer: it is the critical path (a robot standing still for it), on a
        loaded CPU the language map's cache rebuild (the cost of a query on a changing map) took
        several times longer beside training, and the moving robot's one thread left the other core
        idle for it."""
        with self.mapper.trainer.paused():
            before = torch.get_num_threads()
            torch.set_num_threads(max(before, self.settings.still_torch_threads))
            try:
                yield
            finally:
                torch.set_num_threads(before)

    def save(self, path: Path | str) -> Path:
        """Save the map (Gaussians and the language field) to folder ``path`` (safe while running)."""
        return self.mapper.save(path)

    def close(self) -> None:
        """Stop everything, including the crop-pyramid worker (also when stopping re-raises a thread's
        error); the world model cannot restart after."""
        try:
            while self._users:
                self.stop()
        finally:
            self.language.stop()
