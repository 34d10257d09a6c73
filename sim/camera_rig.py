"""The simulated camera rig: the robot.yaml cameras rendered from a :class:`~sim.world.SimWorld`.

:meth:`SimCameraRig.capture` returns exactly what the real rig returns (images, depth, K, stamps,
torso height); :meth:`SimCameraRig.capture_with_truth` adds ground truth (segmentation, true camera
poses, true base pose) in a separate :class:`RigTruth`, for evaluation code only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import CameraFrame, CameraRig, RigFrames
from sim.world import RenderOutput, SimWorld


@dataclass(frozen=True)
class DepthNoise:
    """Depth sensor noise: Gaussian with sigma = ``sigma_rel`` * z + ``sigma_quad`` * z^2 metres
    (ToF-like and stereo-like terms), a random ``dropout`` fraction of pixels set to 0, and pixels at
    depth edges (a 4-neighbour differs by more than ``edge_jump_rel`` * z) set to 0 (None: keep them)."""

    sigma_rel: float = 0.005
    sigma_quad: float = 0.0
    dropout: float = 0.0
    edge_jump_rel: float | None = 0.05

    def __post_init__(self) -> None:
        if self.sigma_rel < 0 or self.sigma_quad < 0:
            raise ValueError(f"DepthNoise: sigmas must be >= 0, got {self.sigma_rel}, {self.sigma_quad}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"DepthNoise: dropout must be in [0, 1), got {self.dropout}")
        if self.edge_jump_rel is not None and self.edge_jump_rel <= 0:
            raise ValueError(f"DepthNoise: edge_jump_rel must be > 0 or None, got {self.edge_jump_rel}")

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of ``depth`` (H, W) float32 metres (0 = invalid stays 0)."""
        valid = depth > 0
        out = depth.astype(np.float32, copy=True)
        if self.edge_jump_rel is not None:
            z, k = depth, self.edge_jump_rel
            dv = np.abs(z[1:] - z[:-1]) > k * np.minimum(z[1:], z[:-1])
            dh = np.abs(z[:, 1:] - z[:, :-1]) > k * np.minimum(z[:, 1:], z[:, :-1])
            edge = np.zeros(z.shape, bool)
            edge[1:] |= dv
            edge[:-1] |= dv
            edge[:, 1:] |= dh
            edge[:, :-1] |= dh
            valid &= ~edge
        sigma = self.sigma_rel * out + self.sigma_quad * out * out
        out += (rng.standard_normal(out.shape) * sigma).astype(np.float32)
        if self.dropout > 0:
            valid &= rng.random(out.shape) >= self.dropout
        out[~valid | (out <= 0)] = 0.0
        return out


@dataclass(frozen=True)
class RigTruth:
    """Ground truth for one capture (evaluation only).

    seg: per camera (H, W) int32 index into ``scene.objects`` (-1 elsewhere). T_world_cam: per camera
    (4, 4) optical frame to map. base_pose: true (x, y, yaw) of ``base_link`` and torso_height (m) at
    capture.
    """

    stamp: float
    seg: dict[str, np.ndarray]
    T_world_cam: dict[str, np.ndarray]
    base_pose: tuple[float, float, float]
    torso_height: float


def check_downscale(robot: RobotConfig, downscale: int) -> None:
    """Raise ValueError unless ``downscale`` is a positive integer dividing every camera's resolution
    (then ``Intrinsics.matrix(1 / downscale)`` is exact)."""
    if not isinstance(downscale, int) or downscale < 1:
        raise ValueError(f"downscale must be a positive integer, got {downscale!r}")
    bad = [
        f"{c.name} {c.width}x{c.height}" for c in robot.cameras if c.width % downscale or c.height % downscale
    ]
    if bad:
        raise ValueError(f"downscale {downscale} does not divide the resolution of cameras {bad}")


class SimCameraRig(CameraRig):
    """All robot.yaml cameras (or the ``cameras`` given) rendered at native resolution / ``downscale``.

    Depth outside each camera's [min_m, max_m] is 0 (invalid), as the real sensors report it; an
    optional :class:`DepthNoise` is applied with a generator seeded by ``seed``. Stamps are sim time,
    or ``clock()`` when given (the simulated robot passes the drivers' clock so that frames and wheel
    odometry share one time base, as on the robot). The torso height reported with the frames is the
    simulator's, or ``torso_height()`` when given (the simulated robot passes its torso driver's
    reading: the robot software must see only what the robot measures).
    """

    def __init__(
        self,
        world: SimWorld,
        robot_cfg: RobotConfig,
        downscale: int = 1,
        depth_noise: DepthNoise | None = None,
        seed: int = 0,
        cameras: Sequence[str] | None = None,
        clock: Callable[[], float] | None = None,
        torso_height: Callable[[], float] | None = None,
    ) -> None:
        check_downscale(robot_cfg, downscale)
        self.world, self.robot, self.downscale, self.depth_noise = world, robot_cfg, downscale, depth_noise
        self._cams = [
            robot_cfg.camera(n) for n in (cameras if cameras is not None else robot_cfg.camera_names)
        ]
        if not self._cams:
            raise ValueError("SimCameraRig needs at least one camera")
        self._rng = np.random.default_rng(seed)
        self._clock = clock
        self._torso_height = torso_height

    @property
    def camera_names(self) -> list[str]:
        return [c.name for c in self._cams]

    def intrinsics(self, name: str) -> np.ndarray:
        """(3, 3) K of camera ``name`` at this rig's resolution."""
        return self.robot.camera(name).intrinsics.matrix(1.0 / self.downscale)

    def capture(self) -> RigFrames:
        frames, _ = self._capture(with_seg=False)
        return frames

    def capture_with_truth(self) -> tuple[RigFrames, RigTruth]:
        frames, outs = self._capture(with_seg=True)
        first = next(iter(outs.values()))
        truth = RigTruth(
            stamp=frames.stamp,
            seg={n: o.seg for n, o in outs.items()},
            T_world_cam={n: o.T_world_cam for n, o in outs.items()},
            base_pose=first.base_pose,
            torso_height=first.torso_height,
        )
        return frames, truth

    def _capture(self, with_seg: bool) -> tuple[RigFrames, dict[str, RenderOutput]]:
        s = self.downscale
        # The exposure instant is the world snapshot at the start of render_many, not its end: rendering
        # takes 50-300 ms, which at 0.4 m/s would misplace the frame against the wheel odometry by cm.
        clock_stamp = self._clock() if self._clock is not None else None
        outs = self.world.render_many(
            [(c.name, c.width // s, c.height // s) for c in self._cams], with_seg=with_seg
        )
        first = next(iter(outs.values()))
        stamp = clock_stamp if clock_stamp is not None else first.stamp
        frames = {}
        for cam in self._cams:
            o = outs[cam.name]
            depth = o.depth
            if self.depth_noise is not None:
                depth = self.depth_noise.apply(depth, self._rng)
            depth = np.where((depth >= cam.depth.min_m) & (depth <= cam.depth.max_m), depth, 0.0).astype(
                np.float32
            )
            frames[cam.name] = CameraFrame(cam.name, stamp, o.rgb, depth, self.intrinsics(cam.name))
        torso = self._torso_height() if self._torso_height is not None else first.torso_height
        return RigFrames(stamp=stamp, frames=frames, torso_height=torso), outs
