"""Planning speed: OMPL RRTConnect on a 20 m x 20 m grid at 5 cm (400 x 400 cells) with clutter.

The map: outer walls, a 3 x 3 grid of rooms joined by 1.0 m doorways, and up to 6-11 pieces of
furniture (0.3-1.4 m boxes, none in front of a doorway) per room, inflated by the robot's footprint
radius (robot.yaml). 20 start/goal pairs at least 10 m apart, in the same free region; the figure is
the median of ``plan_path``'s ``planning_ms`` (everything: masks, connectivity, OMPL,
simplification, the dense re-check). Target: <= 50 ms.

Run as ``python benchmarks/bench_nav.py`` or ``pytest benchmarks/bench_nav.py -m slow -s``.
"""

from __future__ import annotations

import json
import os
import platform

import cv2
import numpy as np
import pytest

from hardware.config import load_robot_config
from nav.occupancy import FREE, OCCUPIED, OccupancyGrid
from nav.planner import path_clear, plan_path, traversable_mask

SIZE_M, RES = 20.0, 0.05
N_PLANS = 20
TARGET_MS = 50.0


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"


def cluttered_map(seed: int = 0) -> OccupancyGrid:
    """Raw 20 x 20 m grid: walls, 3 x 3 rooms with 1.0 m doorways, random furniture."""
    rng = np.random.default_rng(seed)
    n = int(round(SIZE_M / RES))
    data = np.full((n, n), FREE, np.int8)
    wall = 2  # cells (10 cm)
    data[:wall], data[-wall:], data[:, :wall], data[:, -wall:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    cuts = [int(round(n * k / 3)) for k in (1, 2)]
    keep_free = np.zeros_like(data, bool)
    door = int(round(1.0 / RES))
    for c in cuts:
        data[:, c : c + wall] = OCCUPIED
        data[c : c + wall, :] = OCCUPIED
    edges = [0, *cuts, n]
    for c in cuts:  # one doorway per wall segment between two neighbouring rooms
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            d = int(rng.integers(lo + wall + 5, hi - door - 5))
            data[d : d + door, c : c + wall] = FREE
            data[c : c + wall, d : d + door] = FREE
            keep_free[max(d - 10, 0) : d + door + 10, max(c - 30, 0) : c + wall + 30] = True
            keep_free[max(c - 30, 0) : c + wall + 30, max(d - 10, 0) : d + door + 10] = True
    for r0, r1 in zip(edges[:-1], edges[1:], strict=True):
        for c0, c1 in zip(edges[:-1], edges[1:], strict=True):
            for _ in range(int(rng.integers(6, 12))):
                h, w = (rng.uniform(0.3, 1.4, 2) / RES).astype(int)
                r = int(rng.integers(r0 + wall, r1 - h))
                c = int(rng.integers(c0 + wall, c1 - w))
                box = np.zeros_like(keep_free)
                box[r : r + h, c : c + w] = True
                if not (box & keep_free).any():
                    data[box] = OCCUPIED
    return OccupancyGrid(data, RES, (0.0, 0.0))


def query_pairs(grid: OccupancyGrid, n_pairs: int, seed: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """Start/goal pairs >= 10 m apart on traversable cells of one connected free region."""
    rng = np.random.default_rng(seed)
    ok = traversable_mask(grid)
    _, labels = cv2.connectedComponents(ok.astype(np.uint8), connectivity=8)
    cells = np.argwhere(ok)
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    while len(pairs) < n_pairs:
        a, b = cells[rng.integers(len(cells), size=2)]
        pa, pb = grid.cell_to_world(a), grid.cell_to_world(b)
        if labels[a[0], a[1]] == labels[b[0], b[1]] and np.linalg.norm(pa - pb) >= 10.0:
            pairs.append((pa, pb))
    return pairs


def run() -> dict:
    cfg = load_robot_config()
    inflated = cluttered_map().inflate(cfg.base.footprint_radius_m)
    times, lengths, ok_count = [], [], 0
    for start, goal in query_pairs(inflated, N_PLANS):
        r = plan_path(inflated, start, goal, time_limit_s=1.0)
        times.append(r.planning_ms)
        if r.ok:
            assert r.path is not None and path_clear(inflated, traversable_mask(inflated), r.path)
            ok_count += 1
            lengths.append(float(np.linalg.norm(np.diff(r.path, axis=0), axis=1).sum()))
    return {
        "map": f"{SIZE_M:.0f} m square, {RES * 100:.0f} cm cells ({inflated.shape[1]} x {inflated.shape[0]})",
        "plans": N_PLANS,
        "succeeded": ok_count,
        "median_ms": round(float(np.median(times)), 1),
        "p90_ms": round(float(np.percentile(times, 90)), 1),
        "max_ms": round(float(np.max(times)), 1),
        "median_path_m": round(float(np.median(lengths)), 2) if lengths else None,
        "target_ms": TARGET_MS,
        "machine": machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


@pytest.mark.slow
def test_planning_speed_on_a_cluttered_20m_map():
    result = run()
    print(json.dumps(result, indent=2))
    assert result["succeeded"] == N_PLANS
    assert result["median_ms"] <= TARGET_MS, f"median {result['median_ms']} ms over {TARGET_MS} ms"


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
