"""The ``find_object`` skill: find the object a text query names in an unseen room and drive to it.

Phases (each reported through :class:`Progress` events)::

    scan ──▶ localize ──▶ plan ──▶ navigate ──▶ verify ──▶ result
     ▲  (not found)  │              │ BLOCKED: replan
     └── explore ◀───┘              └──────────▶ plan

- **scan**: when the map is empty or the query is not found, rotate in place a full turn at each scan
  torso height (default robot.yaml's lowest and highest) while the :class:`~skills.world_model.WorldModel`
  maps online; when the object is still not found and ``goal.explore_if_not_found``, drive to
  frontiers of the occupancy grid (nearest first), and once none is left to viewpoints (the reachable
  free cell farthest from every place scanned from, while that is at least ``viewpoint_spacing_m``:
  small objects need a closer look), and turn a full circle at each.
- **localize**: :meth:`WorldModel.query` (argmax of language relevancy over the Gaussians); NOT_FOUND
  when the best score stays under robot.yaml ``language.found_threshold`` after scanning/exploring.
- **plan**: :func:`nav.standoff.standoff_goal` (a free pose 0.6–0.7 m from the object, facing it) and
  :func:`nav.planner.plan_path` on the inflated grid; the planner's error names become error codes.
- **navigate**: :class:`nav.follower.PathFollower` with the world model's pose; the path is re-checked
  against the live grid, and a path blocked by newly mapped obstacles is replanned.
- **verify**: raise the torso so the object sits nearest the front camera's optical axis, wait for
  fresh frames, query again and accept when the relevancy peak projects into the front camera's view
  without being occluded in its depth image (the language heatmap of that view is kept for reports);
  an occluded object gets a look from higher up, then one from another side.

The robot moves only through :class:`~hardware.interfaces.Base` and :class:`~hardware.interfaces.Torso`;
every return path leaves the base stopped. ``cancel()`` may be called from any thread.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from hardware.config import RobotConfig
from hardware.diff_drive import planar_pose
from hardware.errors import HardwareFault, SerialProtocolError
from hardware.interfaces import Base, CameraRig, Torso
from nav.coverage import coverage_gain
from nav.follower import PathFollower, rotate_in_place
from nav.frontier import find_frontiers
from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from nav.planner import centre_path, densify, plan_path
from nav.standoff import floor_lookout, roomiest_near, standoff_goal, unseen_standoff_poses

if TYPE_CHECKING:
    from mapping.language.query import Candidate
    from skills.world_model import View, WorldModel

Pose2D = tuple[float, float, float]
MAX_EVENTS = 1000  # FindObjectResult.events kept per run (the latest)
SCAN_MIN_OMEGA = 0.15  # rad/s: slower turns stall in the drives' deadband (nav.follower's creep rate)
PHASES = ("scan", "localize", "plan", "navigate", "verify", "result")


class ErrorCode(enum.Enum):
    """How a find_object run ended (values = names, as the CLI and ROS 2 report them)."""

    NONE = "NONE"
    NOT_FOUND = "NOT_FOUND"
    NO_VALID_PATH = "NO_VALID_PATH"
    START_OCCUPIED = "START_OCCUPIED"
    GOAL_OCCUPIED = "GOAL_OCCUPIED"
    TIMEOUT = "TIMEOUT"
    VERIFICATION_FAILED = "VERIFICATION_FAILED"
    HARDWARE_FAULT = "HARDWARE_FAULT"
    CANCELED = "CANCELED"


@dataclass
class FindObjectGoal:
    """query: what to find ("stain remover spray"); standoff_m: distance to stop from the object
    (default robot.yaml ``navigation.standoff_m``); timeout_s: wall-clock limit of the whole run."""

    query: str
    standoff_m: float | None = None
    explore_if_not_found: bool = True
    timeout_s: float = 600.0

    def __post_init__(self) -> None:
        if not isinstance(self.query, str) or not self.query.strip():
            raise ValueError(f"FindObjectGoal.query must be a non-empty string, got {self.query!r}")
        if self.standoff_m is not None and not (math.isfinite(self.standoff_m) and self.standoff_m > 0):
            raise ValueError(f"FindObjectGoal.standoff_m must be a positive distance, got {self.standoff_m}")
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"FindObjectGoal.timeout_s must be positive, got {self.timeout_s}")


@dataclass
class Progress:
    """One progress event. phase: one of PHASES; frames / keyframes / gaussians / psnr (dB, None before
    training): the map so far; best_score: the query's best relevancy so far; pose: (x, y, yaw) map
    frame; distance_remaining (m) and eta_s: along the path while navigating, else None;
    language_steps: language-field training steps so far (None without a language field)."""

    phase: str
    message: str
    frames: int
    keyframes: int
    gaussians: int
    psnr: float | None
    best_score: float | None
    pose: Pose2D | None
    distance_remaining: float | None
    eta_s: float | None
    language_steps: int | None = None


@dataclass
class FindObjectResult:
    """object_point: (3,) map frame; goal_pose / final_pose: (x, y, yaw) map frame (the world model's
    estimate, not ground truth); phases: seconds spent per phase (a repeated phase accumulates);
    events: (seconds since the start, phase, message) of every distinct step the run took (the
    last ``MAX_EVENTS``), so a report can say why a search ended where it did."""

    query: str
    error_code: ErrorCode
    message: str
    object_point: np.ndarray | None = None
    goal_pose: Pose2D | None = None
    score: float | None = None
    verified: bool = False
    phases: dict[str, float] = field(default_factory=dict)
    final_pose: Pose2D | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.error_code is ErrorCode.NONE

    def to_dict(self) -> dict:
        """JSON-ready: error_code as its name, arrays as lists."""
        d = asdict(self)
        d["error_code"] = self.error_code.name
        d["object_point"] = None if self.object_point is None else [float(v) for v in self.object_point]
        d["success"] = self.success
        return d


@dataclass(frozen=True)
class FindObjectSettings:
    """Skill tuning (robot properties come from robot.yaml).

    scan_omega: turn rate of the scan (rad/s), slow enough that visual odometry keeps up.
    scan_torso_heights: torso heights of the scan turns (default: robot.yaml min and max).
    max_frontiers: exploration stops (closer looks, frontiers, viewpoints) per run before NOT_FOUND
    (targets that cannot be planned to do not count, up to three times as many tries).
    viewpoint_spacing_m: a viewpoint lies at least this far from every place the robot scanned from.
    look_range_m: small objects are recognised from at most about this far (a 10 cm object is a
    handful of pixels at 3 m in a 212 x 120 keyframe): exploration stops are chosen to bring the
    cameras this close to the surfaces not yet seen from nearby (:func:`nav.coverage.coverage_gain`).
    min_view_gain_m2: a viewpoint must bring at least this much unseen surface (grid area) into range.
    lookout_score: a map candidate scoring at least this (but under the found threshold) is worth a
    closer look: the next stop is a free cell ``lookout_m`` from it, before any other stop.
    relook_score / relook_apart_m: a candidate that still scores at least ``relook_score`` after its
    closer look gets one more, from a free cell ``lookout_m`` from it and at least ``relook_apart_m``
    from every place scanned from (another side): its score is the mean over every view that looks at
    it, far ones included, so one stop's close views may not lift it over the threshold (a white mug
    among other mugs: 0.50 after one look from 1.3 m, its 12 close views 0.69 on average).
    give_up_steps: when exploring is allowed, stop waiting for the field after a scan once it has
    taken this many steps: a closer look at a candidate (the crop evidence finds one within seconds)
    or another stop pays more than waiting for the field to learn a far, small object (the crop
    evidence answers within seconds of the scan; on a CPU the field rarely does within 150 steps).
    max_replans: replans after BLOCKED per approach.
    approach_attempts: standoff goals tried per approach when the one chosen becomes occupied or
    unreachable on the way (the map near the object improves as the robot comes closer).
    grid_wait_s: how long to wait for the world model's first pose (first tracked frame) at the start.
    verify_frames: fresh captures to integrate after the torso moved, before verifying;
    frame_wait_s: how long to wait for them before HARDWARE_FAULT (the capture thread seeds the
    keyframes it adds when the trainer is free, as back-pressure, and stalled up to 17 s in grocery
    missions: at 10 s two robots that stood 0.60 and 0.83 m from their object, facing it, failed).
    verify_depth_tolerance_m: how far in front of the object an observed depth may be before the
    object counts as occluded in the front view.
    reapproach_m / max_reapproaches: when the verify re-query moves the object by more than
    ``reapproach_m``, plan again to the new point, up to ``max_reapproaches`` times (an accepted
    verification counts only within ``reapproach_m`` of the point planned for, after a re-approach
    within ``verify_match_m``: from a decoy's standoff the real kettle was in view 4.7 m farther on,
    from a second decoy's too).
    verify_backoff_m: how much farther than the standoff the robot may back off to see an object
    that is below (or above) the front camera's view there at every torso height (a wall clock 2 m
    up needs ~3.5 m in all); backoff_fan_deg / backoff_fan_steps: back-off poses are looked for on
    the line from the object through the standoff and on this many lines each side of it, up to
    this far round (a table behind the robot blocks the straight line); backoff_attempts: how many
    of them (nearest first) the robot tries to drive to before it verifies where it stands;
    verify_match_m: how close the 3D point under the front view's relevancy peak must be to the
    re-queried object point for the peak to count as seeing it; also how near a match must be to
    one that close views did not confirm to count as that match.
    reverify_margin: a match close views did not confirm is dropped, but approached once more when a
    later query scores it at least this much above the re-query that dropped it (the views since
    added evidence: a volleyball dropped at 0.549 against the 0.55 threshold scored 0.57-0.68 on the
    next five queries while the search went on to NOT_FOUND); dropped a second time, it stays out.
    other_side_deg: an object still hidden in the front view after looking over from higher up is
    looked at once more from a standoff at least this far around it from the first one.
    torso_link_resets: torso link faults (no valid reply in time) reset per run before one ends it.
    reface_deg: after an accepted verification the robot turns to face the re-queried point when its
    heading is more than this off (the follower's yaw tolerance: at 10, a pizza box's point 9.4 deg
    off plus that point's offset from the box's centre left the robot 21 deg off the box).
    language_steps_per_scan / train_wait_s / requery_s: after the first scan the robot stands still
    and lets the language field train (full CPU) until it has taken this many more steps or
    ``train_wait_s`` passed, querying every ``requery_s`` and moving on as soon as the object is found
    (an online field answers only after it has trained; on a CPU a scan alone is too short).
    closer_min_m: after reaching a standoff beyond the band, a pose at least this much nearer the
    object is worth driving to (or, when its floor was never observed, looking at first).
    band_look_reserve_s / band_look_range_m: that look is from a free cell up to
    ``band_look_range_m`` beyond the cameras' blind ring (``navigation.blind_radius_m``), with a scan
    there, if at least ``band_look_reserve_s`` of the run is left.
    stop_shift_m: an exploration stop moves up to this far to the reachable cell with the most room
    (up to ``navigation.path_centring_m`` inside the inflated free space): chosen for what they see,
    stops lay at the inflation's edge, and scans there left the base against grocery shelves.
    crop_wait_s: after an exploration stop's scan, how long to wait for the scan's keyframes' crop
    pyramids before the one query there (the field's share after the first wait is small on a CPU,
    while a stop's waits were half its time: stops are what find small objects).
    """

    scan_omega: float = 0.4
    scan_torso_heights: tuple[float, ...] | None = None
    max_frontiers: int = 8
    viewpoint_spacing_m: float = 2.0
    look_range_m: float = 3.0
    min_view_gain_m2: float = 0.5
    lookout_score: float = 0.25
    lookout_m: float = 1.0
    relook_score: float = 0.45
    relook_apart_m: float = 1.0
    give_up_steps: int = 60
    max_replans: int = 4
    approach_attempts: int = 5
    plan_time_limit_s: float = 1.0
    torso_tolerance_m: float = 0.01
    torso_timeout_s: float = 15.0
    grid_wait_s: float = 20.0
    verify_frames: int = 3
    frame_wait_s: float = 30.0
    verify_depth_tolerance_m: float = 0.25
    verify_torso_candidates: int = 9
    reapproach_m: float = 0.3
    max_reapproaches: int = 2
    verify_match_m: float = 0.4
    reverify_margin: float = 0.05
    other_side_deg: float = 60.0
    torso_link_resets: int = 1
    verify_backoff_m: float = 3.5
    backoff_fan_deg: float = 40.0
    backoff_fan_steps: int = 2
    backoff_attempts: int = 3
    reface_deg: float = 5.0
    language_steps_per_scan: int = 400
    train_wait_s: float = 120.0
    requery_s: float = 15.0
    crop_wait_s: float = 15.0
    stop_shift_m: float = 0.4
    closer_min_m: float = 0.15
    band_look_reserve_s: float = 120.0
    band_look_range_m: float = 0.8
    progress_period_s: float = 1.0


class _Stop(Exception):
    """Ends a run early with an error code (internal control flow)."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


_PLAN_ERRORS = {
    "START_OCCUPIED": ErrorCode.START_OCCUPIED,
    "GOAL_OCCUPIED": ErrorCode.GOAL_OCCUPIED,
    "NO_VALID_PATH": ErrorCode.NO_VALID_PATH,
}
_PLAN_CODES = frozenset(_PLAN_ERRORS.values())
_FOLLOW_CODES = {
    "ARRIVED": ErrorCode.NONE,
    "CANCELED": ErrorCode.CANCELED,
    "TIMEOUT": ErrorCode.TIMEOUT,
    "FAULT": ErrorCode.HARDWARE_FAULT,
}


def _follow_code(status: str) -> ErrorCode:
    """The error code of a follower / rotation status (BLOCKED and anything else: NO_VALID_PATH)."""
    return _FOLLOW_CODES.get(status, ErrorCode.NO_VALID_PATH)


@dataclass
class Verification:
    """What the verify phase saw: the front view, the re-query's point, its projection (u, v) in the
    front image (None when behind the camera), the language heatmap (H, W) of that view, the
    re-query's best score, and whether something nearer hid the point in the front depth image."""

    view: View
    point: np.ndarray | None
    pixel: tuple[float, float] | None
    heatmap: np.ndarray | None
    accepted: bool
    reason: str
    score: float = 0.0
    occluded: bool = False


@dataclass
class _Rejection:
    """A match (point (3,), map frame) that close views did not confirm: the best score of the re-query
    that dropped it, and how many times that happened."""

    point: np.ndarray
    score: float
    times: int = 1


class FindObjectSkill:
    """See the module docstring. ``world_model`` maps online while :meth:`run` runs (it is started on
    entry and stopped on return, keeping its map for the next run)."""

    def __init__(
        self,
        cfg: RobotConfig,
        base: Base,
        torso: Torso,
        rig: CameraRig,
        world_model: WorldModel,
        settings: FindObjectSettings | None = None,
    ) -> None:
        self.cfg = cfg
        self.base = base
        self.torso = torso
        self.world = world_model
        self.settings = settings or FindObjectSettings()
        self.camera = cfg.mapping.tracking_camera  # the front camera verifies
        if self.camera not in rig.camera_names:
            raise KeyError(f"the rig has no camera {self.camera!r} to verify with; it has {rig.camera_names}")
        heights = self.settings.scan_torso_heights or (cfg.torso.min_height_m, cfg.torso.max_height_m)
        bad = [h for h in heights if not cfg.torso.min_height_m <= h <= cfg.torso.max_height_m]
        if bad:
            raise ValueError(
                f"scan torso heights {bad} outside robot.yaml torso limits "
                f"[{cfg.torso.min_height_m}, {cfg.torso.max_height_m}]"
            )
        self._scan_heights = tuple(heights)
        self.follower = PathFollower(base, cfg, self.world.base_pose)
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self.last_verification: Verification | None = None
        self.last_path: np.ndarray | None = None

    # -- public API ------------------------------------------------------------------------------
    def cancel(self) -> None:
        """Ask the running (or the next) :meth:`run` to stop: it returns CANCELED with the base stopped."""
        self._cancel.set()

    def run(
        self, goal: FindObjectGoal, on_progress: Callable[[Progress], None] | None = None
    ) -> FindObjectResult:
        """Find ``goal.query`` and drive to it; blocks until done. The robot is stopped on return.

        ``on_progress`` is called from the skill's threads (at phase changes and every
        ``progress_period_s``); an exception in it is not caught.
        """
        run = _Run(self, goal, on_progress)
        try:
            return run.execute()
        finally:
            self._cancel.clear()


class _Run:
    """State of one :meth:`FindObjectSkill.run`."""

    def __init__(
        self, skill: FindObjectSkill, goal: FindObjectGoal, on_progress: Callable[[Progress], None] | None
    ) -> None:
        self.skill = skill
        self.s = skill.settings
        self.cfg = skill.cfg
        self.world = skill.world
        self.goal = goal
        self.on_progress = on_progress
        self.cancel = skill._cancel
        self.deadline = time.monotonic() + goal.timeout_s
        self.phases: dict[str, float] = {}
        self.phase = "scan"
        self._t0 = self._phase_t0 = time.monotonic()
        self.events: deque[tuple[float, str, str]] = deque(maxlen=MAX_EVENTS)
        self.best_score: float | None = None
        self.nav: dict[str, float | None] = {"distance_remaining": None, "eta_s": None}
        self.message = ""
        self.result_point: np.ndarray | None = None
        self.result_goal: Pose2D | None = None
        self.visited: list[np.ndarray] = []  # frontier centroids and viewpoints tried
        self.looked_at: list[np.ndarray] = []  # (x, y) of the candidates given a closer look
        self.scanned_from: list[np.ndarray] = []  # (x, y) of every scan
        self.candidates: list = []  # the last query's candidates (point (3,), score), best first
        self.rejected: list[_Rejection] = []  # matches that close views did not confirm
        self.stops = 0  # exploration stops made
        self.torso_resets = 0  # torso link faults reset (_recover_torso)
        self.drive_failure = ""  # why the last exploring drive could not start
        nav = self.cfg.navigation
        if goal.standoff_m is not None:  # a requested standoff: keep the band's width around it
            half = (nav.standoff_m[1] - nav.standoff_m[0]) / 2
            nav = nav.model_copy(update={"standoff_m": (goal.standoff_m - half, goal.standoff_m + half)})
        self.nav_cfg = nav

    # -- bookkeeping -----------------------------------------------------------------------------
    def enter(self, phase: str, message: str) -> None:
        now = time.monotonic()
        self.phases[self.phase] = self.phases.get(self.phase, 0.0) + now - self._phase_t0
        self.phase, self._phase_t0, self.message = phase, now, message
        if not self.events or self.events[-1][1:] != (phase, message):
            self.events.append((round(now - self._t0, 1), phase, message))
        if phase != "navigate":
            self.nav = {"distance_remaining": None, "eta_s": None}
        self.emit()

    def emit(self) -> None:
        if self.on_progress is None:
            return
        st = self.world.stats()
        self.on_progress(
            Progress(
                phase=self.phase,
                message=self.message,
                frames=st.frames,
                keyframes=st.keyframes,
                gaussians=st.gaussians,
                psnr=st.psnr,
                best_score=self.best_score,
                pose=self.world.base_pose(),
                distance_remaining=self.nav["distance_remaining"],
                language_steps=st.language_steps,
                eta_s=self.nav["eta_s"],
            )
        )

    def check(self) -> None:
        """Raise _Stop on cancel or when the run's deadline has passed (and a world model fault)."""
        self.world.check()
        if self.cancel.is_set():
            raise _Stop(ErrorCode.CANCELED, f"canceled during {self.phase}")
        if time.monotonic() > self.deadline:
            raise _Stop(ErrorCode.TIMEOUT, f"timed out after {self.goal.timeout_s:.0f} s during {self.phase}")

    def remaining_s(self) -> float:
        return max(0.0, self.deadline - time.monotonic())

    def pose(self) -> Pose2D:
        p = self.world.base_pose()
        if p is None:
            raise _Stop(ErrorCode.HARDWARE_FAULT, "the world model lost the robot's pose")
        return p

    # -- the run ---------------------------------------------------------------------------------
    def execute(self) -> FindObjectResult:
        stop_ticker = threading.Event()
        ticker = threading.Thread(target=self._tick, args=(stop_ticker,), name="find-object-progress")
        code, message, verified = ErrorCode.NONE, "", False
        started = False
        try:
            self.world.start()
            started = True
            ticker.start()
            self.enter("scan", f"looking for {self.goal.query!r}")
            verified = self._find_and_approach()
            message = f"reached {self.goal.query!r} and saw it in the front camera"
        except _Stop as e:
            code, message = e.code, e.message
        except HardwareFault as e:
            code, message = ErrorCode.HARDWARE_FAULT, f"{type(e).__name__}: {e}"
        finally:  # also on an unexpected error, which then propagates
            self._stop_base()
            stop_ticker.set()
            if ticker.is_alive():
                ticker.join()
            final_pose = self.world.base_pose()
            if started:
                try:
                    self.world.stop()
                except HardwareFault as e:  # the capture thread saw a fault the skill had not
                    if code is ErrorCode.NONE:
                        code, message, verified = ErrorCode.HARDWARE_FAULT, f"{type(e).__name__}: {e}", False
        self.message = message
        self.enter("result", message)
        self.phases.pop("result", None)
        return FindObjectResult(
            query=self.goal.query,
            error_code=code,
            message=message,
            object_point=self.result_point,
            goal_pose=self.result_goal,
            score=self.best_score,
            verified=verified,
            phases={k: round(v, 3) for k, v in self.phases.items()},
            final_pose=final_pose,
            events=list(self.events),
        )

    def _tick(self, stop: threading.Event) -> None:
        while not stop.wait(self.s.progress_period_s):
            self.emit()

    def _stop_base(self) -> None:
        try:
            self.skill.base.stop()
        except HardwareFault:
            pass  # a faulted driver has already stopped its drives

    def _find_and_approach(self) -> bool:
        """Scan/explore until found, then plan, drive and verify; True when verified."""
        self._wait_for_pose()
        point = None if self.world.stats().gaussians == 0 else self._localize(final=False)
        if point is None:
            point = self._scan_and_explore()
        reapproaches = 0  # when verification moves the object (max_reapproaches)
        approach = True
        while True:
            self.result_point = point
            if approach:
                self._approach(point)
            approach = True
            self.enter("verify", f"checking {self.goal.query!r} in the front camera")
            v = self._verify_here(point)
            if not v.accepted and v.occluded:
                v = self._look_from_another_side(v.point if v.point is not None else point, v)
            self.skill.last_verification = v
            moved_m = 0.0 if v.point is None else float(np.linalg.norm(v.point - point))
            # Accepted where the standoff was planned for (the object is in view from here, but from
            # a standoff 4.7 m off the kettle it was in view too: the decoy planned for was not).
            limit = self.s.verify_match_m if reapproaches else self.s.reapproach_m
            if v.accepted and moved_m <= limit:
                self.enter("verify", f"seen: {v.reason}")
                # Seen, but from beyond the band: the point planned for was off (bananas verified from
                # 1.02 m, their re-queried point at least 0.18 m farther than the one planned for).
                closer = reapproaches < self.s.max_reapproaches and v.point is not None
                if closer and self._move_nearer(v.point, self.pose()):
                    point, reapproaches, approach = v.point, reapproaches + 1, False
                    continue  # verify again from the nearer standoff
                if v.point is not None:
                    self._face(self.world.object_center(self.goal.query, v.point))
                return True
            if reapproaches < self.s.max_reapproaches and moved_m > self.s.reapproach_m:
                self.enter("plan", f"the re-query places it {moved_m:.2f} m from the point planned for")
                point, reapproaches = v.point, reapproaches + 1
                continue
            if v.accepted:
                raise _Stop(
                    ErrorCode.VERIFICATION_FAILED,
                    f"verification failed: the re-query moved the object again, by {moved_m:.2f} m",
                )
            if v.point is None and self.goal.explore_if_not_found:
                # With the views from close by the map no longer finds it there: a match from afar
                # that was something else. Search on (the exploration budget carries over).
                self._reject(point, v.score)
                self.enter("scan", f"not confirmed from close by ({v.reason}): searching on")
                point, reapproaches = self._explore(), 0
                continue
            raise _Stop(ErrorCode.VERIFICATION_FAILED, f"verification failed: {v.reason}")

    def _wait_for_pose(self) -> None:
        t_end = time.monotonic() + self.s.grid_wait_s
        while self.world.base_pose() is None:
            self.check()
            if time.monotonic() > t_end:
                raise _Stop(
                    ErrorCode.HARDWARE_FAULT, f"no pose from the world model in {self.s.grid_wait_s} s"
                )
            time.sleep(0.05)

    # -- scan / explore / localize ---------------------------------------------------------------
    def _scan_and_explore(self) -> np.ndarray:
        self._scan(self.skill._scan_heights)
        point = self._train_and_localize(final=not self.goal.explore_if_not_found, wait_s=self.s.train_wait_s)
        if point is not None:
            return point
        return self._explore()

    def _explore(self) -> np.ndarray:
        """Exploration stops until the object is found (its point (3,)); NOT_FOUND when the stops
        (``max_frontiers`` per run) or the time run out."""
        try:
            for _ in range(3 * self.s.max_frontiers):  # targets that cannot be reached do not count as stops
                if self.stops >= self.s.max_frontiers:
                    break
                # A promising candidate is looked at from closer first; otherwise the stop that brings
                # the most unseen surface within recognition range (a frontier's or a viewpoint's).
                self.check()
                raw, inflated = self.world.occupancy(fresh=True)  # one grid build serves all candidates
                reachable = self._reachable(inflated)
                options = {"candidate": self._next_lookout(inflated)}
                if options["candidate"] is None:
                    gain = coverage_gain(
                        raw, np.array(self.scanned_from, float), range_m=self.s.look_range_m
                    ) * raw.resolution**2  # fmt: skip
                    options = {
                        "frontier": self._next_frontier(raw, inflated, reachable, gain),
                        "viewpoint": self._next_viewpoint(inflated, reachable, gain),
                    }
                options = {k: t for k, t in options.items() if t is not None}
                if not options:
                    break
                kind = max(options, key=lambda k: options[k][2])
                goal_xy, look_xy, value = options[kind]
                goal_xy = roomiest_near(
                    inflated, reachable, goal_xy, self.s.stop_shift_m,
                    self.cfg.navigation.path_centring_m,
                )  # fmt: skip
                what = f"a closer look at a candidate (score {value:.2f})" if kind == "candidate" else kind
                where = f"({goal_xy[0]:.2f}, {goal_xy[1]:.2f})"
                self.enter("scan", f"exploring {what} {self.stops + 1} at {where}")
                self.visited.append(goal_xy if kind == "viewpoint" else look_xy)
                if kind == "candidate":
                    self.looked_at.append(np.asarray(look_xy, float))
                yaw = math.atan2(look_xy[1] - goal_xy[1], look_xy[0] - goal_xy[0])
                if not self._drive((float(goal_xy[0]), float(goal_xy[1]), yaw), optional=True, phase="scan"):
                    self.enter("scan", f"skipped {what} at {where}: {self.drive_failure}")
                    continue
                self.stops += 1
                self._scan((None,))
                point = self._localize_after_stop()
                if point is not None:
                    return point
        except _Stop as stop:  # the time ran out while searching: the answer is "not found"
            if stop.code is not ErrorCode.TIMEOUT:
                raise
            raise self._not_found(f"before the time limit ({self.stops} exploration stops)") from None
        raise self._not_found(f"after {self.stops} exploration stops")

    def _not_found(self, when: str) -> _Stop:
        """The NOT_FOUND stop, saying ``when`` and the best relevancy seen against the threshold."""
        best = "none" if self.best_score is None else f"{self.best_score:.2f}"
        why = f"best relevancy {best} < threshold {self.cfg.language.found_threshold}"
        if self.rejected:
            why = f"{len(self.rejected)} match(es) scoring up to {best} not confirmed from close by"
        return _Stop(ErrorCode.NOT_FOUND, f"{self.goal.query!r} not found {when}: {why}")

    def _scan(self, heights: tuple[float | None, ...]) -> None:
        self.check()
        self.scanned_from.append(np.asarray(self.pose()[:2], float))
        code, message = scan_in_place(
            self.skill.base,
            self.skill.torso,
            self.world,
            heights,
            self.s.scan_omega,
            cancel=self.cancel,
            timeout_s=self.remaining_s(),
            torso_timeout_s=self.s.torso_timeout_s,
            on_phase=lambda msg: self.enter("scan", msg),
            recover_torso=self._recover_torso,
        )
        if code is not ErrorCode.NONE:
            self.check()  # a timeout of the run itself, or a world model fault, says so first
            raise _Stop(code, f"scan: {message}")

    def _train_and_localize(self, *, final: bool, wait_s: float) -> np.ndarray | None:
        """:meth:`_localize` after letting the language field train for up to ``wait_s`` with the robot
        standing still (see FindObjectSettings); world models without a language field are queried at
        once."""
        start = self.world.stats().language_steps
        if start is None:
            return self._localize(final=final)
        t_end = time.monotonic() + wait_s
        self.world.set_training_duty(1.0)
        try:
            while True:
                steps = self.world.stats().language_steps or 0
                done = steps - start >= self.s.language_steps_per_scan or time.monotonic() >= t_end
                point = self._localize(final=final and done)
                if point is not None or done:
                    return point
                if not final and steps - start >= self.s.give_up_steps:
                    return None  # a closer look or another stop now pays more than waiting for the field
                self.enter("localize", f"training the language field ({steps - start} steps since the scan)")
                t_next = min(t_end, time.monotonic() + self.s.requery_s)
                while time.monotonic() < t_next:
                    self.check()
                    if (self.world.stats().language_steps or 0) - start >= self.s.language_steps_per_scan:
                        break
                    time.sleep(0.5)
        finally:
            self.world.set_training_duty(None)

    def _localize_after_stop(self) -> np.ndarray | None:
        """:meth:`_localize` once the scan's keyframes have their crop pyramids (or ``crop_wait_s``
        passed); the field keeps training all the while."""
        t_end = time.monotonic() + self.s.crop_wait_s
        pending = self.world.stats().crops_pending
        if pending:
            self.enter("localize", f"embedding the crops of {pending} keyframe(s)")
        while (self.world.stats().crops_pending or 0) > 0 and time.monotonic() < t_end:
            self.check()
            time.sleep(0.25)
        return self._localize(final=False)

    def _localize(self, *, final: bool) -> np.ndarray | None:
        """The object point (3,) when found; None (or NOT_FOUND when ``final``) otherwise."""
        self.check()
        self.enter("localize", f"querying the map for {self.goal.query!r}")
        q = self.world.query(self.goal.query)
        self.best_score = q.score if self.best_score is None else max(self.best_score, q.score)
        thr = self.cfg.language.found_threshold
        self.candidates = [c for c in q.candidates if not self._was_rejected(c.point, c.score)]
        took = f"query {q.latency_ms / 1000:.1f} s"
        dropped = q.found and q.point is not None and self._was_rejected(q.point, q.score)
        if dropped:  # the next match, if any
            best = next((c for c in self.candidates if c.score >= thr), None)
            if best is None:
                q = replace(q, found=False, point=None)
            else:
                q = replace(q, found=True, point=best.point, score=best.score)
        if q.found and q.point is not None:
            self.message = (
                f"found {self.goal.query!r} at {np.round(q.point, 2).tolist()} (score {q.score:.2f}, {took})"
            )
            self.emit()
            return np.asarray(q.point, float)
        if dropped:
            self.enter("localize", f"best match {q.score:.2f}: one close views did not confirm ({took})")
        else:
            self.enter("localize", f"best match {q.score:.2f} < {thr} ({took})")
        if final:
            raise self._not_found("in the map")
        return None

    def _was_rejected(self, point: np.ndarray, score: float) -> bool:
        """Is a match at ``point`` (3,) scoring ``score`` one that close views did not confirm (within
        ``verify_match_m`` of it), not worth another look (see ``reverify_margin``)?"""
        p = np.asarray(point, float)
        return any(
            np.linalg.norm(p - r.point) <= self.s.verify_match_m
            and (r.times > 1 or score < r.score + self.s.reverify_margin)
            for r in self.rejected
        )

    def _reject(self, point: np.ndarray, score: float) -> None:
        """Record that close views did not confirm the match at ``point`` (3,) (re-query score ``score``)."""
        p = np.asarray(point, float)
        for r in self.rejected:
            if np.linalg.norm(p - r.point) <= self.s.verify_match_m:
                r.times, r.score = r.times + 1, max(r.score, score)
                return
        self.rejected.append(_Rejection(p, score))

    def _next_lookout(self, inflated: OccupancyGrid) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(free cell (2,) ``lookout_m`` from it, candidate xy (2,), score) of the best candidate of the
        last query scoring at least ``lookout_score`` that no scan or tried stop has been within
        ``lookout_m`` + 0.5 m of, or of one scoring at least ``relook_score`` that has had one closer
        look (then the cell lies ``relook_apart_m`` from every scan position); None if none. A scan
        that close counts as the candidate's closer look, so a near-threshold candidate beside a scan
        position still gets its look from another side (before, it got none at all).
        inflated: the world model's inflated occupancy grid."""
        for c in self.candidates:
            if c.score < self.s.lookout_score:
                break
            xy = np.asarray(c.point, float)[:2]
            looks = sum(float(np.linalg.norm(xy - p)) <= 0.5 for p in self.looked_at)
            near_scan = float(self._gap(xy, include_robot=False)) <= self.s.lookout_m + 0.5
            if looks == 0 and near_scan and c.score >= self.s.relook_score:
                self.looked_at.append(xy)  # its look was that scan: the next is from another side
                looks = 1
            if looks == 1 and c.score >= self.s.relook_score:
                goal = nearest_free_ring(
                    inflated,
                    xy,
                    self.pose()[:2],
                    self.s.lookout_m,
                    avoid=self.scanned_from,
                    apart_m=self.s.relook_apart_m,
                )
                if goal is None:
                    self.looked_at.append(xy)  # no other side to look from: counts as the second look
                    continue
                return goal, xy, float(c.score)
            if looks or near_scan:
                continue
            goal = nearest_free_ring(inflated, xy, self.pose()[:2], self.s.lookout_m)
            if goal is None:
                self.visited.append(xy)
                continue
            return goal, xy, float(c.score)
        return None

    def _gap(self, xy: np.ndarray, *, include_robot: bool = True) -> np.ndarray:
        """Distance (...,) of points xy (..., 2) from every scan position and tried stop (and the robot)."""
        here = [self.pose()[:2]] if include_robot else []
        seen = np.array([*here, *self.scanned_from, *self.visited], float).reshape(-1, 2)
        if len(seen) == 0:
            return np.full(np.shape(xy)[:-1], np.inf)
        return np.linalg.norm(np.asarray(xy, float)[..., None, :] - seen, axis=-1).min(axis=-1)

    def _next_frontier(
        self, raw: OccupancyGrid, inflated: OccupancyGrid, reachable: np.ndarray, gain: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(free cell centre (2,) near it, frontier centroid (2,), value) of the unvisited frontier whose
        free cell has the highest coverage ``gain`` (m^2 of unseen surface in range, per cell of
        ``raw``); None if none. raw / inflated: the world model's occupancy grids; reachable: (H, W)
        bool, :meth:`_reachable` of ``inflated``."""
        frontiers = find_frontiers(raw, min_size_cells=self.cfg.navigation.frontier_min_cells)
        # A frontier lying wholly in the blind ring around a scan position (floor below the cameras)
        # cannot be seen by turning there again: skip it.
        blind = self.cfg.navigation.blind_radius_m
        spots = np.array(self.scanned_from, float).reshape(-1, 2)

        def in_blind_ring(f) -> bool:
            xy = raw.cell_to_world(f.cells)
            return len(spots) > 0 and bool(
                (np.linalg.norm(xy[:, None] - spots[None], axis=2).min(axis=1) <= blind).all()
            )

        fresh = [
            f
            for f in frontiers
            if all(np.linalg.norm(np.asarray(f.centroid_xy) - v) > 0.5 for v in self.visited)
            and not in_blind_ring(f)
        ]
        # Only frontiers whose free cell the robot can reach: one walled off by the map as it stands
        # would cost a failed plan each (and a map that fragments used up every try that way).
        targets = _only(inflated, reachable)
        best = None
        for f in fresh:
            c = np.asarray(f.centroid_xy, float)
            free = nearest_free(targets, c, max_m=1.5)
            if free is None:
                continue
            rc = raw.world_to_cell(free)
            value = float(gain[rc[0], rc[1]])
            if best is None or value > best[2]:
                best = (free, c, value)
        return best

    def _reachable(self, inflated: OccupancyGrid) -> np.ndarray:
        """(H, W) bool: exploration targets, the FREE cells of ``inflated`` in the robot's free region
        as the planner sees it (the blind zone around the robot opened), keeping only those at least
        ``navigation.standoff_clearance_m`` inside the free space when there are any (a target at the
        inflation edge turned untraversable on the first replan); all False when the robot has no
        free cell near."""
        here = np.asarray(self.pose()[:2], float)
        opened = open_blind_zone(inflated, here, self.cfg.navigation.blind_radius_m)
        labels, _ = ndimage.label(opened.data == FREE)
        start = nearest_free(opened, here, max_m=1.0)  # the robot may stand in an inflation zone
        if start is None:
            return np.zeros(inflated.shape, bool)
        rc = opened.world_to_cell(start)
        free = inflated.data == FREE
        region = (labels == labels[rc[0], rc[1]]) & free
        roomy = region & (inflated.clearance() >= self.cfg.navigation.standoff_clearance_m)
        return roomy if roomy.any() else region

    def _next_viewpoint(
        self, inflated: OccupancyGrid, reachable: np.ndarray, gain: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(free cell centre (2,), a point 1 m beyond it along the way there, value) of the free cell
        reachable from the robot, at least ``viewpoint_spacing_m`` from every scan position and tried
        stop, with the highest coverage ``gain`` (m^2 of unseen surface within ``look_range_m``, per
        cell of the grid), if that is at least ``min_view_gain_m2``; else None. inflated: the world
        model's inflated occupancy grid; reachable: (H, W) bool, :meth:`_reachable` of it."""
        here = np.asarray(self.pose()[:2], float)
        free = np.argwhere(reachable)
        if len(free) == 0:
            return None
        centres = inflated.cell_to_world(free)
        value = np.where(self._gap(centres) >= self.s.viewpoint_spacing_m, gain[free[:, 0], free[:, 1]], -1.0)
        # Among equal gains the nearest: a metre of driving costs far less than a scan.
        best = int(np.argmax(value - 1e-3 * np.linalg.norm(centres - here, axis=1)))
        if value[best] < self.s.min_view_gain_m2:
            return None
        goal = centres[best]
        heading = (goal - here) / max(float(np.linalg.norm(goal - here)), 1e-6)
        return goal, goal + heading, float(value[best])

    # -- plan / navigate -------------------------------------------------------------------------
    def _approach(self, point: np.ndarray) -> None:
        """Plan to a standoff pose of ``point`` and drive there. Driving closer maps the goal's
        surroundings better: when the goal turns out occupied or unreachable on the way, the object is
        queried again and another standoff is chosen on the fresh grid (``approach_attempts`` in all)."""
        for attempt in range(self.s.approach_attempts):
            self.enter("plan", f"planning to {self.goal.query!r}")
            raw, inflated = self.world.occupancy(fresh=True)
            x, y, _ = self.pose()
            goal = standoff_goal(inflated, raw, point, np.array([x, y]), self.nav_cfg)
            last = attempt == self.s.approach_attempts - 1
            if goal is None:
                # Seen from afar, the floor round a desk was speckled with obstacles and unknown
                # cells (a monitor's mission ended GOAL_OCCUPIED 62 s in, 540 s left): look closer.
                if last or not self._get_closer(point):
                    lo, far = (
                        self.nav_cfg.standoff_m[0],
                        self.nav_cfg.standoff_m[1] + self.nav_cfg.standoff_extra_m,
                    )
                    if self._look_from_here(point, lo, far):
                        return
                    raise _Stop(
                        ErrorCode.GOAL_OCCUPIED,
                        f"no free pose with line of sight {lo:.2f}-{far:.2f} m from the object at "
                        f"{np.round(point, 2).tolist()}",
                    )
            else:
                self.result_goal = (float(goal[0]), float(goal[1]), float(goal[2]))
                try:
                    self._drive(self.result_goal)
                    self._move_nearer(point, self.result_goal)
                    return
                except _Stop as stop:
                    if stop.code not in _PLAN_CODES or last:
                        raise
                    self.enter("plan", f"{stop.message}: choosing another standoff")
                    if stop.code is ErrorCode.NO_VALID_PATH:
                        self._get_closer(point)
            newer = self._localize(final=False)
            if newer is not None:
                point = newer
                self.result_point = point

    def _move_nearer(self, point: np.ndarray, reached: Pose2D) -> bool:
        """``reached``: a standoff on the rings beyond ``standoff_m`` (none in the band was free) the
        robot has just driven to, or where it verified the object at ``point`` (3,). The views on the
        way in mapped the floor near ``point``, so choose again on a fresh grid and drive there when
        that pose is at least ``closer_min_m`` nearer the object (a kitchen toaster was verified from
        1.17 m; the mission's final map had a free pose with line of sight at 0.70 m). When it is
        not, but floor nearer than that was never seen, look at it first
        (:meth:`_look_at_unseen_standoffs`) and choose again; from there the robot drives back to
        ``reached`` when nothing nearer turned up. A drive that cannot be planned leaves the robot
        where it is. True when it drove to a nearer standoff."""
        lo, hi = self.nav_cfg.standoff_m
        far = math.hypot(point[0] - reached[0], point[1] - reached[1]) - self.s.closer_min_m

        def nearer(pose: Pose2D | None) -> bool:
            return pose is not None and math.hypot(point[0] - pose[0], point[1] - pose[1]) <= far

        if far < hi:
            return False
        raw, inflated = self.world.occupancy(fresh=True)
        goal = self._standoff(point, raw, inflated)
        goals = [goal] if nearer(goal) else []
        radii = np.arange(lo, far + 1e-6, self.nav_cfg.grid_resolution_m)
        if not goals and self._look_at_unseen_standoffs(point, radii, raw, inflated):
            goal = self._standoff(point, *self.world.occupancy(fresh=True))  # the grid after the look
            goals = [goal, reached] if nearer(goal) else [reached]
        for goal in goals:
            what = "a nearer standoff is free now: moving closer" if nearer(goal) else "back to the standoff"
            self.enter("plan", what)
            if self._drive(goal, optional=True):
                self.result_goal = goal
                return nearer(goal)
        return False

    def _standoff(self, point: np.ndarray, raw: OccupancyGrid, inflated: OccupancyGrid) -> Pose2D | None:
        """The standoff pose of ``point`` (3,) on the world model's ``raw`` / ``inflated`` grids, from
        where the robot stands."""
        goal = standoff_goal(inflated, raw, point, np.asarray(self.pose()[:2]), self.nav_cfg)
        return None if goal is None else (float(goal[0]), float(goal[1]), float(goal[2]))

    def _look_at_unseen_standoffs(
        self, point: np.ndarray, radii: np.ndarray, raw: OccupancyGrid, inflated: OccupancyGrid
    ) -> bool:
        """Some standoff poses on rings ``radii`` (m) round ``point`` (3,) were never observed (a
        kitchen island's far side, hidden behind it: bananas deep on it were verified from 1.02 m
        three times, a free pose 0.75 m from them unseen): drive to the nearest place that sees that
        floor from beyond the cameras' blind ring and scan there once. True when it set off (the
        robot may have stopped on the way); False when nothing is unseen, no such place is
        reachable, or less than ``band_look_reserve_s`` of the run is left. raw / inflated: the world
        model's current grids."""
        if self.remaining_s() < self.s.band_look_reserve_s:
            return False
        unseen = unseen_standoff_poses(raw, point, radii, self.cfg.inflation_radius_m)
        if len(unseen) == 0:
            return False
        blind = self.cfg.navigation.blind_radius_m
        found = floor_lookout(
            _only(inflated, self._reachable(inflated)),
            raw,
            unseen,
            np.asarray(self.pose()[:2]),
            (blind + 0.1, blind + self.s.band_look_range_m),
        )
        if found is None:
            return False
        (x, y), (fx, fy) = found
        self.enter("plan", f"floor nearer the object is unmapped: looking at it from ({x:.2f}, {y:.2f})")
        if not self._drive((float(x), float(y), math.atan2(fy - y, fx - x)), optional=True):
            self.enter("plan", f"no look at the unmapped band ({self.drive_failure})")
            return True
        self._scan((None,))
        return True

    def _look_from_here(self, point: np.ndarray, lo: float, far: float) -> bool:
        """No standoff passes the grid's checks, but the robot stands ``lo``-``far`` m (floor plane) from
        ``point`` (3,): face it and let the camera decide (True). The grid's line of sight is 2-D and
        errs on the safe side: a counter's front edge with floor mapped behind it blocked every ray to
        a dish soap that the front camera saw from 0.86 m, and the mission ended GOAL_OCCUPIED."""
        x, y, _ = self.pose()
        d = math.hypot(point[0] - x, point[1] - y)
        if not lo <= d <= far:
            return False
        self.enter(
            "plan", f"no standoff has a clear line of sight on the map: looking from here, {d:.2f} m away"
        )
        self._face(point)
        x, y, yaw = self.pose()
        self.result_goal = (float(x), float(y), float(yaw))
        return True

    def _get_closer(self, point: np.ndarray) -> bool:
        """No standoff of ``point`` (3,) is free, or no path leads to one: the map between here and
        there is not yet known well (a first aid kit mapped from 7 m across a kitchen lay in a free
        region of its own). Drive to the reachable free cell nearest to the object and scan there
        once, so the map joins up; True when it did. A drive that stops on the way (that cell or the
        path to it turned out occupied: a printer's mission ended GOAL_OCCUPIED 60 s in, 5 m short
        of it) scans where the robot stands. Nothing when the robot is already within 0.5 m of that
        cell (a closed pocket stays closed) or gets less than 0.5 m on its way there."""
        _, inflated = self.world.occupancy(fresh=True)
        start = np.asarray(self.pose()[:2])
        goal = nearest_free(_only(inflated, self._reachable(inflated)), point[:2], max_m=np.inf)
        if goal is None or np.linalg.norm(goal - start) < 0.5:
            return False
        yaw = math.atan2(point[1] - goal[1], point[0] - goal[0])
        self.enter("plan", f"getting closer first, to ({goal[0]:.2f}, {goal[1]:.2f})")
        if not self._drive((float(goal[0]), float(goal[1]), yaw), optional=True):
            if np.linalg.norm(np.asarray(self.pose()[:2]) - start) < 0.5:
                return False
            self.enter("plan", f"stopped on the way ({self.drive_failure}): scanning here")
        self._scan((None,))
        return True

    def _drive(self, goal: Pose2D, *, optional: bool = False, phase: str | None = None) -> bool:
        """Drive to ``goal``. An ``optional`` goal (an exploration stop, a back-off pose) that cannot be
        planned to returns False instead of ending the run (cancel, timeout and faults always end it).
        ``phase`` reports the drive's planning and driving as that phase (default: plan, navigate)."""
        outcome = drive_to(
            self.skill.follower,
            self.world,
            goal,
            cancel=self.cancel,
            timeout_s=self.remaining_s(),
            max_replans=self.s.max_replans,
            plan_time_limit_s=self.s.plan_time_limit_s,
            on_phase=lambda step, msg: self.enter(phase or step, msg),
            on_progress=self._on_nav_progress,
        )
        if outcome.path is not None:
            self.skill.last_path = outcome.path
        if outcome.code is ErrorCode.NONE:
            return True
        if optional and outcome.code in _PLAN_CODES:
            self.drive_failure = f"{outcome.code.name}: {outcome.message}"
            return False
        raise _Stop(outcome.code, outcome.message)

    def _on_nav_progress(self, info: dict) -> None:
        self.nav = {"distance_remaining": info.get("distance_remaining"), "eta_s": info.get("eta_s")}

    # -- verify ----------------------------------------------------------------------------------
    def _move_torso(self, height: float) -> None:
        code, message = move_torso(
            self.skill.torso,
            height,
            cancel=self.cancel,
            timeout_s=min(self.s.torso_timeout_s, self.remaining_s()),
            recover=self._recover_torso,
        )
        if code is not ErrorCode.NONE:
            self.check()
            raise _Stop(code, message)

    def _recover_torso(self, fault: SerialProtocolError) -> None:
        """A torso link fault (no valid reply in time; on this 2-core machine a starved process, not a
        cut cable) gets ``torso_link_resets`` resets per run, with the base stopped; past that, or when
        the reset gets no reply either, it ends the run (HARDWARE_FAULT)."""
        if self.torso_resets >= self.s.torso_link_resets:
            raise fault
        self.torso_resets += 1
        self._stop_base()
        self.enter(self.phase, f"torso link fault, resetting the torso ({fault})")
        self.skill.torso.reset()

    def _face(self, point: np.ndarray) -> None:
        """Turn in place to face ``point`` (3,) when the heading is more than ``reface_deg`` off: the
        middle of the object the verification's re-query found (made with the close views from the
        standoff, it places the object better than the point the standoff was planned for: a first
        aid kit's point 0.28 m off left the robot 23 degrees off its centre; and the re-query's point
        is one peak on the object: the end of a whiteboard left it 35 degrees off)."""
        x, y, yaw = self.pose()
        err = math.remainder(math.atan2(point[1] - y, point[0] - x) - yaw, 2 * math.pi)
        if abs(err) <= math.radians(self.s.reface_deg):
            return
        self.enter("verify", f"turning {math.degrees(err):.0f} deg to face the object")
        result = rotate_in_place(
            self.skill.base,
            self.world.base_pose,
            err,
            self.s.scan_omega,
            cfg=self.cfg,
            cancel=self.cancel,
            timeout_s=min(15.0, self.remaining_s()),
        )
        code = _follow_code(result.status)
        if code is not ErrorCode.NONE:
            self.check()
            raise _Stop(code, f"turning to face the object: {result.status.lower()}: {result.message}")

    def _verify_from_farther(self, point: np.ndarray) -> Verification | None:
        """An object too low (or high) for the front camera at the standoff, at any torso height, is
        verified from the nearest pose farther back from it that sees it (up to ``verify_backoff_m``
        more; see :meth:`_backoff_poses`), and the robot then returns to the standoff goal. None when
        the object is in view from here, or no such pose is free and reachable (verify here then)."""
        cam, n = self.skill.camera, self.s.verify_torso_candidates
        pose = self.pose()
        if in_front_view(self.cfg, cam, pose, point, best_torso_height(self.cfg, cam, pose, point, n)):
            return None
        _, inflated = self.world.occupancy(fresh=True)
        for d, look in self._backoff_poses(point, pose, inflated)[: self.s.backoff_attempts]:
            self.enter("verify", f"the object is out of the front view here: looking from {d:.2f} m")
            if self._drive(look, optional=True, phase="verify"):
                break
        else:
            return None
        v = self._verify(point)
        if v.accepted and self.result_goal is not None:
            self.enter("navigate", f"seen from {d:.2f} m: back to the standoff")
            self._drive(self.result_goal)
        return v

    def _backoff_poses(
        self, point: np.ndarray, pose: Pose2D, inflated: OccupancyGrid
    ) -> list[tuple[float, Pose2D]]:
        """(distance from the object, pose facing it) of the free poses that have ``point`` (3,) in the
        front view, on the line from it through the robot or up to ``backoff_fan_deg`` either side of
        that line, nearest first (then the straighter). Those well inside the image (a fifth of it: the
        re-query's point, the tracked camera pose and where the robot stops all differ a little from
        this plan; a 5 % margin still missed a floor object) when there are any, else a tenth, else
        5 % (a wall clock 2 m up, 0.5 m above the camera at full torso height, is a fifth inside the
        image only from far beyond any room; at 2.6 m only its lower rim was in the image, too little
        for the re-query), else up to a tenth outside it: ``point`` is the map's relevancy peak, which
        for a dining wall clock lay 0.3 m above the clock's middle, 2.3 m up; no pose in that room
        had it in the image, while the clock itself was in view from the farthest ones."""
        cam, n = self.skill.camera, self.s.verify_torso_candidates
        here, obj = np.asarray(pose[:2], float), np.asarray(point[:2], float)
        d0 = float(np.linalg.norm(here - obj))
        bearing = math.atan2(here[1] - obj[1], here[0] - obj[0])
        dists = np.arange(d0 + 0.05, d0 + self.s.verify_backoff_m + 1e-9, 0.05)
        fan = math.radians(self.s.backoff_fan_deg)
        offsets = sorted(np.linspace(-fan, fan, 2 * self.s.backoff_fan_steps + 1), key=abs)
        looks: list[tuple[float, float, Pose2D]] = []
        for off in offsets:
            a = bearing + off
            xys = obj + dists[:, None] * np.array([math.cos(a), math.sin(a)])
            free = inflated.values_at(xys) == FREE
            yaw = math.atan2(-math.sin(a), -math.cos(a))
            looks += [
                (float(d), abs(off), (float(xy[0]), float(xy[1]), yaw))
                for d, xy, ok in zip(dists, xys, free, strict=True)
                if ok
            ]
        looks.sort(key=lambda c: (round(c[0], 3), c[1]))
        heights = [best_torso_height(self.cfg, cam, look, point, n) for _, _, look in looks]
        for margin in (0.2, 0.1, 0.05, -0.1):
            seen = [
                (d, look)
                for (d, _, look), h in zip(looks, heights, strict=True)
                if in_front_view(self.cfg, cam, look, point, h, margin=margin)
            ]
            if seen:
                return seen
        return []

    def _look_over(self, point: np.ndarray, hidden: Verification) -> Verification:
        """The object at ``point`` (3,) was hidden behind something nearer (a chair back in front of a
        volleyball on its seat: a mission stood 0.60 m from the ball, facing it, and failed): look
        again from the highest torso height that keeps it in the front view, when that is higher
        than the one ``hidden`` looked from; else ``hidden`` stands."""
        cam, pose = self.skill.camera, self.pose()
        t = self.cfg.torso
        for h in np.linspace(t.max_height_m, t.min_height_m, self.s.verify_torso_candidates):
            if h <= hidden.view.torso_height + 0.05:
                break
            if in_front_view(self.cfg, cam, pose, point, float(h)):
                self.enter("verify", f"{hidden.reason}: looking over it from torso height {h:.2f} m")
                return self._verify(point, torso_height=float(h))
        return hidden

    def _look_from_another_side(self, point: np.ndarray, hidden: Verification) -> Verification:
        """The object at ``point`` (3,) is still hidden from here at every torso height (a volleyball on
        a chair's seat, behind its back, from a standoff 0.14 m from the back-off pose): drive to a
        standoff at least ``other_side_deg`` around the object from this one and verify there (from
        farther back when it is out of the front view there, looking over from higher up again if need
        be); ``hidden`` stands when no such standoff is free or it cannot be reached."""
        here = np.asarray(self.pose()[:2], float)
        raw, inflated = self.world.occupancy(fresh=True)
        bearing = math.atan2(here[1] - point[1], here[0] - point[0])
        goal = standoff_goal(
            inflated, raw, point, here, self.nav_cfg,
            avoid_bearing=bearing, avoid_sep_rad=math.radians(self.s.other_side_deg),
        )  # fmt: skip
        if goal is None:
            return hidden
        self.enter("verify", f"{hidden.reason}: looking from another side")
        if not self._drive(goal, optional=True, phase="verify"):
            return hidden
        self.result_goal = goal
        # As at the first standoff (a volleyball on a seat 0.52 m away projected below the image).
        return self._verify_here(point)

    def _verify_here(self, point: np.ndarray) -> Verification:
        """Verify ``point`` (3,) from the standoff the robot stands at: from farther back when it is out
        of the front view here, and once more from higher up when something nearer hides it."""
        v = self._verify_from_farther(point)
        if v is None:
            v = self._verify(point)
        if not v.accepted and v.occluded:
            v = self._look_over(v.point if v.point is not None else point, v)
        return v

    def _verify(self, point: np.ndarray, torso_height: float | None = None) -> Verification:
        """Query again from here and check the object in the front view, with the torso at
        ``torso_height`` (default: the height that puts ``point`` (3,) nearest the image centre)."""
        pose = self.pose()
        if torso_height is None:
            n = self.s.verify_torso_candidates
            torso_height = best_torso_height(self.cfg, self.skill.camera, pose, point, n)
        self._move_torso(torso_height)
        if not self.world.wait_for_frames(
            self.s.verify_frames, timeout_s=min(self.s.frame_wait_s, self.remaining_s())
        ):
            self.check()
            raise _Stop(ErrorCode.HARDWARE_FAULT, "no fresh camera frames for verification")
        self.check()
        view = self.world.latest_view(self.skill.camera)
        if view is None:
            raise _Stop(ErrorCode.HARDWARE_FAULT, f"no tracked {self.skill.camera} frame for verification")
        q = self.world.query(self.goal.query)
        self.best_score = q.score if self.best_score is None else max(self.best_score, q.score)
        K = view.frame.K
        h, w = view.frame.depth.shape
        heatmap = self.world.heatmap(self.goal.query, view.T_world_cam, K, w, h)
        if not q.found or q.point is None:
            why = f"the re-query's score {q.score:.2f} is under the threshold"
            return Verification(view, None, None, heatmap, False, why, q.score)
        p = np.asarray(q.point, float)
        self.result_point = p
        tol = self.s.verify_depth_tolerance_m
        ok, pixel, reason, occluded = point_in_view(p, view.T_world_cam, K, view.frame.depth, tol)
        if not ok:  # e.g. a low object whose 3D peak lies below the view while its top is seen
            seen = heatmap_peak_point(heatmap, view.frame.depth, K, view.T_world_cam)
            peak = float(heatmap.max()) if heatmap.size else 0.0
            if (
                seen is not None
                and peak >= self.cfg.language.found_threshold
                and np.linalg.norm(seen - p) <= self.s.verify_match_m
            ):
                ok, reason = True, f"the view's relevancy peak ({peak:.2f}) lies on the object ({reason})"
        if not ok:  # e.g. a wall clock whose peak lay 0.35 m above it, just above the view
            part = self._part_in_view(q.candidates, p, view)
            if part is not None:
                pixel, why = part
                ok, reason = True, f"{why} ({reason})"
        return Verification(view, p, pixel, heatmap, ok, reason, q.score, occluded and not ok)

    def _part_in_view(
        self, candidates: Sequence[Candidate], point: np.ndarray, view: View
    ) -> tuple[tuple[float, float], str] | None:
        """(pixel, why) of the best re-query candidate other than ``point`` (3,) that scores above the
        threshold, lies within ``verify_match_m`` of it (the same object: the dining wall clock's
        crops formed clusters 2.0 m and 2.35 m up, and the peak was the upper one) and is in the
        front ``view``, unoccluded; None when there is none."""
        K, tol = view.frame.K, self.s.verify_depth_tolerance_m
        for c in candidates:
            cp = np.asarray(c.point, float)
            d = float(np.linalg.norm(cp - point))
            if c.score < self.cfg.language.found_threshold or not 0.0 < d <= self.s.verify_match_m:
                continue
            ok, pixel, _, _ = point_in_view(cp, view.T_world_cam, K, view.frame.depth, tol)
            if ok:
                return pixel, f"a candidate {d:.2f} m from it ({c.score:.2f}) is in view"
        return None


# -- driving (shared with behaviors.NavigateTo) --------------------------------------------------


@dataclass
class DriveOutcome:
    """code NONE on arrival; path: the last planned path (M, 2) or None."""

    code: ErrorCode
    message: str
    path: np.ndarray | None


def drive_to(
    follower: PathFollower,
    world: WorldModel,
    goal: Pose2D,
    *,
    cancel: threading.Event,
    timeout_s: float,
    max_replans: int = 4,
    plan_time_limit_s: float = 1.0,
    on_phase: Callable[[str, str], None] | None = None,
    on_progress: Callable[[dict], None] | None = None,
) -> DriveOutcome:
    """Plan on the world model's inflated grid to ``goal`` (x, y, yaw) and follow the path, replanning
    (up to ``max_replans`` times) when newly mapped obstacles block it. The base is stopped on return.

    on_phase(phase, message) is called with "plan" before each plan and "navigate" before each follow.
    """
    t_end = time.monotonic() + timeout_s
    path: np.ndarray | None = None
    radius = world.cfg.base.footprint_radius_m

    def blocked(remaining: np.ndarray) -> bool:
        raw, inflated = world.occupancy()
        return path_blocked(raw, inflated, remaining, world.base_pose(), world.cfg.inflation_radius_m)

    for attempt in range(max_replans + 1):
        if cancel.is_set():
            return DriveOutcome(ErrorCode.CANCELED, "canceled while planning", path)
        if on_phase:
            on_phase("plan", f"planning to ({goal[0]:.2f}, {goal[1]:.2f})" + (" (replan)" if attempt else ""))
        raw, inflated = world.occupancy(fresh=True)
        pose = world.base_pose()
        if pose is None:
            return DriveOutcome(ErrorCode.HARDWARE_FAULT, "the world model has no pose of the robot", path)
        plannable = open_blind_zone(inflated, pose[:2], world.cfg.navigation.blind_radius_m)
        raw = clear_footprint(raw, pose[:2], radius)
        margin = world.cfg.navigation.path_clearance_m
        res = plan_path(
            with_clearance(raw, plannable, (pose[:2], goal[:2]), radius, margin),
            pose[:2], goal[:2], time_limit_s=plan_time_limit_s, raw=raw,
        )  # fmt: skip
        if not res.ok:  # a gap narrower than the footprint plus the margin: the footprint alone
            res = plan_path(plannable, pose[:2], goal[:2], time_limit_s=plan_time_limit_s, raw=raw)
        if not res.ok or res.path is None:
            code = _PLAN_ERRORS.get(res.error or "", ErrorCode.NO_VALID_PATH)
            return DriveOutcome(
                code, f"planning to ({goal[0]:.2f}, {goal[1]:.2f}): {res.message or res.error}", path
            )
        path = centre_path(plannable, res.path, world.cfg.navigation.path_centring_m)
        left = t_end - time.monotonic()
        if left <= 0:
            return DriveOutcome(ErrorCode.TIMEOUT, "timed out before driving", path)
        if on_phase:
            on_phase("navigate", f"driving to ({goal[0]:.2f}, {goal[1]:.2f}), {path_length(path):.1f} m")
        result = follower.follow(
            path, goal[2], cancel=cancel, is_blocked=blocked, timeout_s=left, on_progress=on_progress
        )
        if result.status != "BLOCKED":
            code = _follow_code(result.status)
            return DriveOutcome(code, f"{result.status.lower()}: {result.message}", path)
    return DriveOutcome(ErrorCode.NO_VALID_PATH, f"the path stayed blocked after {max_replans} replans", path)


def move_torso(
    torso: Torso,
    height: float,
    *,
    cancel: threading.Event,
    timeout_s: float,
    tolerance_m: float = 0.01,
    recover: Callable[[SerialProtocolError], None] | None = None,
) -> tuple[ErrorCode, str]:
    """Move the torso to ``height`` m and wait until it is within ``tolerance_m``. (NONE, message) on
    arrival; CANCELED (the torso is stopped) or HARDWARE_FAULT when it does not get there in time.

    recover: called once with a torso link fault (no valid reply in time), to reset the torso or
    raise; the move is then tried once more. Without it the fault propagates.
    """
    t_end = time.monotonic() + timeout_s
    try:
        return _move_torso_until(torso, height, cancel, t_end, timeout_s, tolerance_m)
    except SerialProtocolError as e:
        if recover is None:
            raise
        recover(e)
    return _move_torso_until(torso, height, cancel, t_end, timeout_s, tolerance_m)


def _move_torso_until(
    torso: Torso, height: float, cancel: threading.Event, t_end: float, timeout_s: float, tolerance_m: float
) -> tuple[ErrorCode, str]:
    torso.move_to(height)
    while abs((h := torso.height()) - height) > tolerance_m:
        if cancel.is_set():
            torso.stop()
            return ErrorCode.CANCELED, "canceled while moving the torso"
        if time.monotonic() > t_end:
            torso.stop()
            return (
                ErrorCode.HARDWARE_FAULT,
                f"torso did not reach {height:.3f} m in {timeout_s:.1f} s (at {h:.3f} m)",
            )
        time.sleep(0.05)
    return ErrorCode.NONE, f"torso at {height:.3f} m"


def scan_in_place(
    base: Base,
    torso: Torso,
    world: WorldModel,
    heights: Sequence[float | None],
    omega: float,
    *,
    cancel: threading.Event,
    timeout_s: float,
    torso_timeout_s: float = 15.0,
    deg_per_capture: float = 20.0,
    on_phase: Callable[[str], None] | None = None,
    recover_torso: Callable[[SerialProtocolError], None] | None = None,
) -> tuple[ErrorCode, str]:
    """Turn a full circle in place at each torso height (None: where it is) while the world model
    maps, at ``omega`` rad/s or slower, so that the base turns at most ``deg_per_capture`` between
    the world model's captures (on a loaded CPU they come slowly). (NONE, message) when every turn
    completed; the base is stopped on return. recover_torso: as :func:`move_torso`'s ``recover``."""
    t_end = time.monotonic() + timeout_s
    for h in heights:
        if h is not None:
            if on_phase:
                on_phase(f"scanning at torso {h:.2f} m")
            code, message = move_torso(
                torso,
                h,
                cancel=cancel,
                timeout_s=min(torso_timeout_s, max(0.0, t_end - time.monotonic())),
                recover=recover_torso,
            )
            if code is not ErrorCode.NONE:
                return code, message
        elif on_phase:
            on_phase("scanning")
        rate = world.stats().capture_hz
        if rate is None and world.wait_for_frames(3, timeout_s=min(10.0, max(0.0, t_end - time.monotonic()))):
            rate = world.stats().capture_hz
        if rate is not None:  # (known after 3 captures) at most deg_per_capture between captures
            omega = min(omega, max(SCAN_MIN_OMEGA, rate * math.radians(deg_per_capture)))
        left = t_end - time.monotonic()
        if left <= 0:
            return ErrorCode.TIMEOUT, "timed out before the scan turn"
        result = rotate_in_place(
            base, world.base_pose, 2 * math.pi, omega, cfg=world.cfg, cancel=cancel, timeout_s=left
        )
        code = _follow_code(result.status)
        if code is not ErrorCode.NONE:
            return code, f"scan turn {result.status.lower()}: {result.message}"
    return ErrorCode.NONE, f"scanned {len(heights)} turn(s)"


def with_clearance(
    raw: OccupancyGrid,
    plannable: OccupancyGrid,
    ends: tuple[np.ndarray, np.ndarray],
    radius_m: float,
    margin_m: float,
) -> OccupancyGrid:
    """``plannable`` (the inflated grid as planned on) with the raw grid's obstacles grown by
    ``margin_m`` beyond the footprint ``radius_m``, except within ``radius_m + margin_m`` of the path's
    ``ends`` (start, goal: (2,) each; a standoff or the robot may stand closer than that). A shortest
    path hugs the inflation's edge, and a few centimetres of map or pose error then put the base
    against the furniture (a dining chair scraped this way turned the base 15 degrees, which the
    wheels never saw)."""
    if margin_m <= 0:
        return plannable
    wide = raw.inflate(radius_m + margin_m).data == OCCUPIED
    cells = np.argwhere(wide & (plannable.data == FREE))
    if len(cells) == 0:
        return plannable
    xy = plannable.cell_to_world(cells)
    keep = np.ones(len(cells), bool)
    for end in ends:
        keep &= np.linalg.norm(xy - np.asarray(end, float), axis=1) > radius_m + margin_m
    data = plannable.data.copy()
    data[cells[keep, 0], cells[keep, 1]] = OCCUPIED
    return replace(plannable, data=data)


def open_blind_zone(inflated: OccupancyGrid, xy: np.ndarray, radius_m: float) -> OccupancyGrid:
    """A copy of ``inflated`` whose UNKNOWN cells within ``radius_m`` of ``xy`` are FREE.

    The floor right around the robot is below every camera's view, so after a scan in place the robot
    stands in a ring of never-observed cells that would wall it in; obstacles there stick up into the
    view (and their inflation stays OCCUPIED), so crossing the ring is safe (Nav2's planners allow
    unknown space for the same reason).
    """
    return _free_near(inflated, UNKNOWN, xy, radius_m)


def clear_footprint(raw: OccupancyGrid, xy: np.ndarray, radius_m: float) -> OccupancyGrid:
    """A copy of the raw grid ``raw`` whose OCCUPIED cells within ``radius_m`` of the robot's position
    ``xy`` (2,) are FREE: nothing stands where the robot's base stands (Nav2's footprint clearing).
    Mapped there, an obstacle is a pose or mapping error (a dining mission ended START_OCCUPIED
    under a mapped blob, with the object 1 m away); the planner then escapes the inflation zone
    along raw-free cells, and a robot hemmed in by obstacles beyond its footprint stays
    START_OCCUPIED."""
    return _free_near(raw, OCCUPIED, xy, radius_m)


def _free_near(grid: OccupancyGrid, value: int, xy: np.ndarray, radius_m: float) -> OccupancyGrid:
    """A copy of ``grid`` whose cells of ``value`` within ``radius_m`` of ``xy`` (2,) are FREE."""
    data = grid.data.copy()
    rc = np.argwhere(data == value)
    if len(rc):
        near = np.linalg.norm(grid.cell_to_world(rc) - np.asarray(xy, float), axis=1) <= radius_m
        data[rc[near, 0], rc[near, 1]] = FREE
    return replace(grid, data=data)


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(path, float), axis=0), axis=1).sum())


# -- geometry helpers (pure functions, unit-tested) ----------------------------------------------


def _only(grid: OccupancyGrid, mask: np.ndarray) -> OccupancyGrid:
    """``grid`` with only the cells of ``mask`` (H, W) bool free (targets the robot can reach)."""
    return replace(grid, data=np.where(mask, FREE, OCCUPIED).astype(grid.data.dtype))


def nearest_free(grid: OccupancyGrid, xy: np.ndarray, *, max_m: float) -> np.ndarray | None:
    """Centre (2,) of the free cell nearest to ``xy`` within ``max_m``, or None."""
    free = np.argwhere(grid.data == 0)
    if len(free) == 0:
        return None
    centres = grid.cell_to_world(free)
    d = np.linalg.norm(centres - np.asarray(xy, float), axis=1)
    i = int(np.argmin(d))
    return centres[i] if d[i] <= max_m else None


def nearest_free_ring(
    grid: OccupancyGrid,
    xy: np.ndarray,
    from_xy: np.ndarray,
    radius_m: float,
    width_m: float = 0.3,
    *,
    avoid: Sequence[np.ndarray] = (),
    apart_m: float = 0.0,
) -> np.ndarray | None:
    """Centre (2,) of the free cell ``radius_m`` (+- ``width_m``) from ``xy`` nearest to ``from_xy``
    and at least ``apart_m`` from every point (2,) of ``avoid``, or None when there is none."""
    free = np.argwhere(grid.data == FREE)
    if len(free) == 0:
        return None
    centres = grid.cell_to_world(free)
    ring = np.abs(np.linalg.norm(centres - np.asarray(xy, float), axis=1) - radius_m) <= width_m
    centres = centres[ring]
    if len(avoid) and len(centres):
        away = np.asarray(avoid, float).reshape(1, -1, 2)
        centres = centres[np.linalg.norm(centres[:, None] - away, axis=2).min(axis=1) >= apart_m]
    if len(centres) == 0:
        return None
    return centres[int(np.argmin(np.linalg.norm(centres - np.asarray(from_xy, float), axis=1)))]


def path_blocked(
    raw: OccupancyGrid,
    inflated: OccupancyGrid,
    path: np.ndarray,
    pose: Pose2D | None,
    radius_m: float,
) -> bool:
    """Is the remaining path (M, 2) blocked by what the map now holds?

    Blocked: an obstacle cell, raw or inflated, on it farther than ``radius_m`` from the robot's
    position (a path may start inside the inflation zone: the planner's escape segment; under the
    robot's footprint nothing stands: :func:`clear_footprint`). Unknown and out-of-grid cells do not
    block (the path was planned on free ones).
    """
    pts = densify(np.asarray(path, float).reshape(-1, 2), raw.resolution / 2)
    if pose is not None:
        pts = pts[np.linalg.norm(pts - np.asarray(pose[:2]), axis=1) > radius_m]
    if len(pts) == 0:
        return False
    return bool((raw.values_at(pts) == OCCUPIED).any() or (inflated.values_at(pts) == OCCUPIED).any())


def project(point: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> tuple[float, float, float]:
    """(u, v, z) pixel and optical-axis depth of map point (3,) in an OpenCV camera."""
    p = np.linalg.inv(T_world_cam) @ np.append(np.asarray(point, float), 1.0)
    z = float(p[2])
    if z <= 1e-6:
        return math.nan, math.nan, z
    uvw = K @ p[:3]
    return float(uvw[0] / z), float(uvw[1] / z), z


def point_in_view(
    point: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, depth: np.ndarray, tolerance_m: float
) -> tuple[bool, tuple[float, float] | None, str, bool]:
    """Is map point (3,) inside the image of a camera at T_world_cam with intrinsics K and not hidden?

    depth: (H, W) float32 metres of that camera (0 = invalid). The point counts as occluded when the
    median valid depth in a 5x5 window at its pixel is more than ``tolerance_m`` nearer than the
    point. Returns (accepted, (u, v) or None, reason in words, occluded).
    """
    u, v, z = project(point, T_world_cam, K)
    if not z > 0:
        return False, None, "the object is behind the front camera", False
    h, w = depth.shape
    if not (-0.5 <= u < w - 0.5 and -0.5 <= v < h - 0.5):
        return False, (u, v), f"the object projects outside the front image at ({u:.0f}, {v:.0f})", False
    r, c = min(int(round(v)), h - 1), min(int(round(u)), w - 1)
    win = depth[max(0, r - 2) : r + 3, max(0, c - 2) : c + 3]
    valid = win[np.isfinite(win) & (win > 0)]
    if len(valid) and float(np.median(valid)) < z - tolerance_m:
        why = f"the object is occluded (depth {float(np.median(valid)):.2f} m < {z:.2f} m)"
        return False, (u, v), why, True
    return True, (u, v), f"the object is in view at ({u:.0f}, {v:.0f}), {z:.2f} m away", False


def heatmap_peak_point(
    heatmap: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray
) -> np.ndarray | None:
    """Map point (3,) under the heatmap's (H, W) peak pixel, back-projected with the camera's depth
    (H, W) metres (same size); None when the depth there is invalid."""
    if heatmap.size == 0 or heatmap.shape != depth.shape:
        return None
    r, c = np.unravel_index(int(np.argmax(heatmap)), heatmap.shape)
    d = float(depth[r, c])
    if not (math.isfinite(d) and d > 0):
        return None
    ray = np.linalg.solve(np.asarray(K, float), np.array([c, r, 1.0]))  # pixel centres: integer (u, v)
    return (np.asarray(T_world_cam, float) @ np.append(ray * d, 1.0))[:3]


def in_front_view(
    cfg: RobotConfig, camera: str, pose: Pose2D, point: np.ndarray, height: float, margin: float = 0.05
) -> bool:
    """Does map point (3,) project into ``camera``'s image, ``margin`` (a fraction of the image) inside
    its edges, for a base at planar ``pose`` and the torso at ``height``?"""
    cam = cfg.camera(camera)
    u, v, z = project(
        point, planar_pose(*pose) @ cfg.T_base_cam(camera, float(height)), cam.intrinsics.matrix()
    )
    mu, mv = margin * cam.width, margin * cam.height
    return bool(z > 0 and mu <= u < cam.width - mu and mv <= v < cam.height - mv)


def best_torso_height(cfg: RobotConfig, camera: str, pose: Pose2D, point: np.ndarray, n: int) -> float:
    """The torso height (of ``n`` evenly spaced within the limits) that puts map point (3,) nearest the
    image centre of ``camera`` for a base at planar ``pose`` (x, y, yaw)."""
    T_world_base = planar_pose(*pose)
    cam = cfg.camera(camera)
    K = cam.intrinsics.matrix()
    best, best_err = cfg.torso.min_height_m, math.inf
    for h in np.linspace(cfg.torso.min_height_m, cfg.torso.max_height_m, max(1, n)):
        u, v, z = project(point, T_world_base @ cfg.T_base_cam(camera, float(h)), K)
        err = math.inf if not z > 0 else math.hypot((u - K[0, 2]) / cam.width, (v - K[1, 2]) / cam.height)
        if err < best_err:
            best, best_err = float(h), err
    return best
