"""The ``sim`` robot provider (entry point ``legs.robots: sim``) and its evaluation hooks.

The session hands the robot software only the hardware interfaces (``base``, ``torso``, ``rig``).
Everything else here reads ground truth and exists for evaluation and reports: the true base
trajectory, sampled on a background thread, and :meth:`SimSession.evaluate_goal`, which measures
where the robot ended up relative to the object a query names.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter

import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import Base, CameraRig, Torso
from sim.camera_rig import DepthNoise
from sim.ground_truth import object_boxes_3d
from sim.robot import SimRobot
from sim.scene import Scene, load_scene

TRAJECTORY_HZ = 10.0


def match_object(scene: Scene, query: str) -> str | None:
    """The scene object a query names: exact name, else the object sharing the most query words
    (ties or no shared word: None). Evaluation only."""
    q = query.lower().strip()
    names = [o.name for o in scene.objects]
    if q in names:
        return q
    words = set(q.replace("-", " ").split())
    scores = {n: len(words & set(n.replace("-", " ").split())) for n in names}
    best = max(scores.values(), default=0)
    winners = [n for n, s in scores.items() if s == best]
    return winners[0] if best > 0 and len(winners) == 1 else None


def floor_distance_to_box(xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Distance in the floor plane from ``xy`` (2,) to the box ``lo``/``hi`` (3,) (0 inside)."""
    d = np.maximum(np.maximum(lo[:2] - xy, xy - hi[:2]), 0.0)
    return float(np.hypot(*d))


class SimSession:
    """A started :class:`SimRobot` plus ground-truth bookkeeping; close() stops everything."""

    def __init__(
        self,
        cfg: RobotConfig,
        scene: str | Scene,
        *,
        start: tuple[float, float, float] | None = None,
        downscale: int = 4,
        depth_noise: DepthNoise | None = None,
        seed: int = 0,
    ) -> None:
        self.scene = scene if isinstance(scene, Scene) else load_scene(scene)
        self.name = f"sim:{self.scene.name}"
        self._robot = SimRobot(
            self.scene, cfg, start=start, downscale=downscale, depth_noise=depth_noise, seed=seed
        )
        self._trajectory: list[tuple[float, float, float, float]] = []  # (t, x, y, yaw) true
        self._contacts: Counter[str] = Counter()  # truth samples in which the base touched each thing
        self._stop = threading.Event()
        self._sampler: threading.Thread | None = None

    # --- what the robot software gets -------------------------------------------------------
    @property
    def base(self) -> Base:
        return self._robot.base

    @property
    def torso(self) -> Torso:
        return self._robot.torso

    @property
    def rig(self) -> CameraRig:
        return self._robot.rig

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> SimSession:
        self._robot.start()
        self._start_pose = self._robot.world.base_pose()  # the robot's map frame: odometry starts here
        self._sampler = threading.Thread(target=self._sample, name="sim-truth", daemon=True)
        self._sampler.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._sampler is not None:
            self._sampler.join(timeout=2.0)
        self._robot.close()

    def __enter__(self) -> SimSession:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _sample(self) -> None:
        while not self._stop.wait(1.0 / TRAJECTORY_HZ):
            self._trajectory.append((time.monotonic(), *self._robot.world.base_pose()))
            self._contacts.update(self._robot.world.base_contacts())

    # --- evaluation (ground truth) ------------------------------------------------------------
    def true_pose(self) -> tuple[float, float, float]:
        return self._robot.world.base_pose()

    def true_trajectory(self) -> np.ndarray:
        """(T, 4) rows (t monotonic s, x, y, yaw) of the true base pose, sampled at 10 Hz."""
        return np.array(self._trajectory, float).reshape(-1, 4)

    def base_contacts(self) -> dict[str, float]:
        """Seconds (at the 10 Hz truth sampling) the base spent touching each piece of furniture, object
        or the room boundary so far: the driven path should never touch anything."""
        return {label: n / TRAJECTORY_HZ for label, n in sorted(self._contacts.items())}

    def device_diagnostics(self) -> dict:
        """See :meth:`sim.robot.SimRobot.device_diagnostics` (for reports)."""
        return self._robot.device_diagnostics()

    def inject_fault(self, device: str, fault: str) -> None:
        """Make an emulated device fail (tests of the fault paths): ``device`` is "left_drive",
        "right_drive" or "torso"; ``fault`` a fault name the emulator knows."""
        emulators = {
            "left_drive": self._robot.left_drive,
            "right_drive": self._robot.right_drive,
            "torso": self._robot.torso_controller,
        }
        if device not in emulators:
            raise KeyError(f"unknown device {device!r}; devices are {sorted(emulators)}")
        emulators[device].inject_fault(fault)

    def map_to_world(self, xyz: np.ndarray) -> np.ndarray:
        """(..., 3) points from the robot's map frame (its start pose, where odometry began) to the
        simulator's world frame."""
        x0, y0, yaw0 = self._start_pose
        c, s = math.cos(yaw0), math.sin(yaw0)
        p = np.asarray(xyz, float)
        out = p.copy()
        out[..., 0] = x0 + c * p[..., 0] - s * p[..., 1]
        out[..., 1] = y0 + s * p[..., 0] + c * p[..., 1]
        return out

    def world_to_map(self, xyz: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`map_to_world` (..., 3) (reports draw the true path on the robot's map)."""
        x0, y0, yaw0 = self._start_pose
        c, s = math.cos(yaw0), math.sin(yaw0)
        p = np.asarray(xyz, float)
        out = p.copy()
        dx, dy = p[..., 0] - x0, p[..., 1] - y0
        out[..., 0] = c * dx + s * dy
        out[..., 1] = -s * dx + c * dy
        return out

    def evaluate_goal(
        self,
        query: str,
        object_point: np.ndarray | None = None,
        final_pose: tuple[float, float, float] | None = None,
    ) -> dict:
        """Where the robot stands relative to the object ``query`` names (ground truth), how far the
        robot's ``object_point`` (map frame) lies from that object's box, and how far the robot's own
        estimate ``final_pose`` (x, y, yaw; map frame) is from its true pose (a corrupted map shows as
        metres and tens of degrees here).

        Returns ``{"object", "gt_object_center", "distance_to_object_m", "facing_error_deg",
        "object_point_error_m", "true_final_pose", "localization_error_m", "localization_error_deg"}``;
        the object fields are None when the query names no scene object, the localization ones
        without ``final_pose``.
        """
        x, y, yaw = self.true_pose()
        out: dict = {
            "object": None,
            "gt_object_center": None,
            "distance_to_object_m": None,
            "facing_error_deg": None,
            "object_point_error_m": None,
            "true_final_pose": [x, y, yaw],
            "localization_error_m": None,
            "localization_error_deg": None,
        }
        if final_pose is not None:
            true_xy = self.world_to_map(np.array([x, y, 0.0]))[:2]
            true_yaw = yaw - self._start_pose[2]
            d_yaw = (float(final_pose[2]) - true_yaw + math.pi) % (2 * math.pi) - math.pi
            out["localization_error_m"] = float(np.linalg.norm(np.asarray(final_pose[:2], float) - true_xy))
            out["localization_error_deg"] = abs(math.degrees(d_yaw))
        name = match_object(self.scene, query)
        if name is None:
            return out
        lo, hi = object_boxes_3d(self.scene)[name]
        center = (lo + hi) / 2
        bearing = math.atan2(center[1] - y, center[0] - x)
        err = (bearing - yaw + math.pi) % (2 * math.pi) - math.pi
        out.update(
            object=name,
            gt_object_center=center.tolist(),
            distance_to_object_m=floor_distance_to_box(np.array([x, y]), lo, hi),
            facing_error_deg=abs(math.degrees(err)),
        )
        if object_point is not None:
            p = self.map_to_world(np.asarray(object_point, float))
            out["object_point_error_m"] = float(np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0)))
        return out


def open_robot(
    cfg: RobotConfig,
    *,
    scene: str | Scene,
    start: tuple[float, float, float] | None = None,
    downscale: int = 4,
    depth_noise: DepthNoise | None = None,
    seed: int = 0,
    separate_process: bool = True,
):  # noqa: ANN201 - SimSession or RemoteSimSession (same surface)
    """Entry point ``legs.robots: sim``: an unstarted session (start it with ``with``).

    ``separate_process`` (default) runs the robot in a child process (:mod:`sim.remote`), so the
    robot software's CPU load cannot delay the emulated drives' real-time traffic.
    """
    options = dict(start=start, downscale=downscale, depth_noise=depth_noise, seed=seed)
    if separate_process:
        from sim.remote import RemoteSimSession

        return RemoteSimSession(cfg, scene, **options)
    return SimSession(cfg, scene, **options)
