"""Frontiers: free cells next to unknown ones, clustered, for exploring where the map is incomplete."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from nav.occupancy import FREE, UNKNOWN, OccupancyGrid


@dataclass(frozen=True)
class Frontier:
    """centroid_xy (2,) map-frame mean of the cluster's cell centres; size in cells; cells (K, 2)
    (row, col) of the cluster."""

    centroid_xy: np.ndarray
    size: int
    cells: np.ndarray


def frontier_mask(grid: OccupancyGrid) -> np.ndarray:
    """(H, W) bool: free cells with an unknown 8-neighbour (cells beyond the grid edge count as
    unknown: the map ends there because nothing was observed)."""
    unknown = np.pad(grid.data == UNKNOWN, 1, constant_values=True).astype(np.uint8)
    near_unknown = cv2.dilate(unknown, np.ones((3, 3), np.uint8))[1:-1, 1:-1].astype(bool)
    return (grid.data == FREE) & near_unknown


def find_frontiers(grid: OccupancyGrid, min_size_cells: int = 5) -> list[Frontier]:
    """8-connected clusters of frontier cells with at least ``min_size_cells`` cells, largest first.

    Use robot.yaml ``navigation.frontier_min_cells`` for ``min_size_cells``. The centroid may fall
    off the frontier (a curved one); callers that drive there should pick a reachable pose near it.
    """
    if min_size_cells < 1:
        raise ValueError(f"min_size_cells must be >= 1, got {min_size_cells}")
    mask = frontier_mask(grid)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n == 1:  # background only
        return []
    flat = np.flatnonzero(labels)
    lab = labels.ravel()[flat]
    order = np.argsort(lab, kind="stable")
    groups = np.split(flat[order], np.cumsum(np.bincount(lab, minlength=n)[1:])[:-1])
    out = []
    for i, idx in enumerate(groups, start=1):
        size = int(stats[i, cv2.CC_STAT_AREA])
        if size < min_size_cells:
            continue
        cells = np.stack(np.unravel_index(idx, labels.shape), axis=1)
        out.append(Frontier(grid.cell_to_world(cells).mean(axis=0), size, cells))
    out.sort(key=lambda f: -f.size)
    return out
