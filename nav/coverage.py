"""Close-range coverage of a room for object search: where to stand to see most of what is unseen.

A small object is recognised only from a few metres (a 10 cm object is a handful of pixels beyond
3 m in a 212 x 120 keyframe), so a search must bring the cameras within ``range_m`` of every
surface an object may sit on. The targets are the grid's occupied cells
(furniture, counters, shelves, walls) and its unknown cells next to free ones (the edge of the
unseen); a target is covered once the robot has scanned within ``range_m`` of it. The gain of a cell
is the number of uncovered targets within ``min_range_m``-``range_m`` of it (one FFT convolution
with an annulus), which a 360-degree scan from there would see from close by (line of sight is not
checked: an obstacle between may hide some of them).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, signal

from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def search_targets(raw: OccupancyGrid) -> np.ndarray:
    """(H, W) bool: occupied cells and unknown cells 8-adjacent to a free cell of ``raw``."""
    free_near = ndimage.binary_dilation(raw.data == FREE, structure=np.ones((3, 3), bool))
    return (raw.data == OCCUPIED) | ((raw.data == UNKNOWN) & free_near)


def coverage_gain(
    raw: OccupancyGrid, scanned_xy: np.ndarray, *, range_m: float, min_range_m: float = 0.5
) -> np.ndarray:
    """(H, W) float32: per cell of ``raw``, the uncovered search targets within ``min_range_m``-
    ``range_m`` of it. scanned_xy (M, 2): map-frame positions the robot scanned from (M may be 0);
    targets within ``range_m`` of one of them are covered."""
    if not 0 <= min_range_m < range_m:
        raise ValueError(f"need 0 <= min_range_m < range_m, got {min_range_m}, {range_m}")
    targets = search_targets(raw)
    spots = np.asarray(scanned_xy, float).reshape(-1, 2)
    if len(spots) and targets.any():
        cells = np.argwhere(targets)
        d = np.linalg.norm(raw.cell_to_world(cells)[:, None, :] - spots[None], axis=2).min(axis=1)
        covered = cells[d <= range_m]
        targets[covered[:, 0], covered[:, 1]] = False
    if not targets.any():
        return np.zeros(raw.data.shape, np.float32)
    r = int(np.ceil(range_m / raw.resolution))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1] * raw.resolution
    dist = np.hypot(yy, xx)
    ring = ((dist >= min_range_m) & (dist <= range_m)).astype(np.float32)
    gain = signal.fftconvolve(targets.astype(np.float32), ring, mode="same")
    return np.clip(np.rint(gain), 0, None).astype(np.float32)  # FFT round-off around zero
