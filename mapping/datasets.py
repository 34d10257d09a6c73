"""Loader for RGB-D sequences in the Microsoft 7-Scenes layout (evaluation data, never robot input).

Folder layout: ``frame-NNNNNN.color.jpg`` (640x480 colour), ``frame-NNNNNN.depth.png`` (uint16 mm,
0 = invalid, 65535 = no reading), ``frame-NNNNNN.pose.txt`` (4x4 camera-to-world) and
``camera-intrinsics.txt`` (3x3 K). Colour and depth are not registered in 7-Scenes; the small offset
between them is left as is (the tracker must tolerate it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hardware.interfaces import CameraFrame, RigFrames

SEVEN_SCENES_FPS = 30.0  # Kinect v1 frame rate; the files carry no timestamps
_NO_READING_MM = 65535


@dataclass(frozen=True)
class PosedFrame:
    """One frame: rgb (H, W, 3) uint8 RGB, depth (H, W) float32 m (0 = invalid), K (3, 3),
    T_world_cam (4, 4) reference camera-to-world pose, stamp in seconds."""

    index: int
    stamp: float
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray


class SevenScenesSequence:
    """The frames of one 7-Scenes sequence folder, optionally downscaled by an integer factor.

    Colour is resized with area averaging; depth is subsampled (nearest) so invalid pixels never mix
    with valid ones. K is scaled with the pixel-centre convention of ``Intrinsics.matrix``.
    """

    def __init__(self, root: Path | str, downscale: int = 1) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"7-Scenes folder {self.root} does not exist")
        if downscale < 1:
            raise ValueError(f"downscale must be a positive integer, got {downscale}")
        self.downscale = downscale
        self._indices = sorted(int(p.name[6:12]) for p in self.root.glob("frame-*.color.jpg"))
        if not self._indices:
            raise FileNotFoundError(f"no frame-NNNNNN.color.jpg files in {self.root}")
        K = np.loadtxt(self.root / "camera-intrinsics.txt")
        if K.shape != (3, 3):
            raise ValueError(f"{self.root / 'camera-intrinsics.txt'}: expected a 3x3 matrix, got {K.shape}")
        s = 1.0 / downscale
        self.K = np.array(
            [
                [K[0, 0] * s, 0.0, (K[0, 2] + 0.5) * s - 0.5],
                [0.0, K[1, 1] * s, (K[1, 2] + 0.5) * s - 0.5],
                [0, 0, 1],
            ]
        )

    def __len__(self) -> int:
        return len(self._indices)

    def __getitem__(self, i: int) -> PosedFrame:
        idx = self._indices[i]
        stem = self.root / f"frame-{idx:06d}"
        bgr = cv2.imread(f"{stem}.color.jpg", cv2.IMREAD_COLOR)
        depth_mm = cv2.imread(f"{stem}.depth.png", cv2.IMREAD_UNCHANGED)
        if bgr is None or depth_mm is None or depth_mm.dtype != np.uint16:
            raise ValueError(f"{stem}: unreadable colour jpg or depth png that is not 16-bit")
        depth_mm = depth_mm.copy()
        depth_mm[depth_mm == _NO_READING_MM] = 0
        depth = depth_mm.astype(np.float32) / 1000.0
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        if self.downscale > 1:
            h, w = depth.shape
            size = (w // self.downscale, h // self.downscale)
            rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
            depth = np.ascontiguousarray(depth[:: self.downscale, :: self.downscale][: size[1], : size[0]])
        pose = np.loadtxt(f"{stem}.pose.txt")
        return PosedFrame(idx, idx / SEVEN_SCENES_FPS, rgb, depth, self.K.copy(), pose)

    def rig_frames(self, i: int, camera: str, torso_height: float = 0.0) -> tuple[RigFrames, np.ndarray]:
        """Frame ``i`` as the robot's RigFrames for ``camera``, plus its reference T_world_cam (4, 4)."""
        f = self[i]
        cam = CameraFrame(camera=camera, stamp=f.stamp, rgb=f.rgb, depth=f.depth, K=f.K)
        return RigFrames(stamp=f.stamp, frames={camera: cam}, torso_height=torso_height), f.T_world_cam
