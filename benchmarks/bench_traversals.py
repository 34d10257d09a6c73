"""Every scene's default traversal completes through the drivers, and what recording it costs.

Slow (each traversal is ~40 m at 0.4 m/s in real time): ``make bench`` or
``pytest -m slow benchmarks/bench_traversals.py -s``. Also runnable as a script.
"""

from __future__ import annotations

import json
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

import pytest

from hardware.config import load_robot_config
from sim.recording import record
from sim.scene import load_scene, scene_names


def run(name: str, out_root: Path) -> dict:
    summary = record(load_scene(name), load_robot_config(), out_root / name, capture_hz=2.0, downscale=4)
    return asdict(summary)


@pytest.mark.slow
@pytest.mark.parametrize("name", scene_names())
def test_default_traversal_completes(name, tmp_path):
    s = run(name, tmp_path)
    print(
        json.dumps(
            {
                k: s[k]
                for k in (
                    "scene",
                    "reason",
                    "captures",
                    "duration_s",
                    "true_distance_m",
                    "odometry_distance_m",
                    "render_ms_mean",
                )
            }
        )
    )
    assert s["completed"], s["reason"]
    assert abs(s["odometry_distance_m"] - s["true_distance_m"]) < 0.03 * s["true_distance_m"]


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as d:
        for n in sys.argv[1:] or scene_names():
            print(json.dumps(run(n, Path(d))), flush=True)
