"""End-to-end reconstruction figures of the online mapper (``legs eval recon``), with the machine load.

Runs, on the sim kitchen (the robot driving its default traversal live): the mapper with and without
global BA (``--no-ba``) and, if asked, one camera against all three; and on 7-Scenes redkitchen. Each
result is the JSON of ``legs eval recon`` plus the machine, CPU count and load average at the start
and end (the CI machine is shared, so the figures move with its load).

Run as ``python benchmarks/bench_recon.py [--max-duration S] [--max-train-s S] [--cameras-compare]``
or ``pytest benchmarks/bench_recon.py -m slow -s``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from dataclasses import replace
from pathlib import Path

import pytest

from hardware.config import load_robot_config
from sim.eval_recon import ReconSettings, eval_recon_7scenes, eval_recon_scene

SEVEN_SCENES = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "7scenes-redkitchen"


def machine() -> dict:
    return {
        "cpu": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "gpu": "none used",
        "load_avg_1m": os.getloadavg()[0],
    }


def scene_run(settings: ReconSettings, max_duration_s: float | None, scene: str = "kitchen") -> dict:
    before = machine()
    r = eval_recon_scene(load_robot_config(), scene, None, settings, max_duration_s=max_duration_s)
    return {"machine": before, "load_avg_1m_end": os.getloadavg()[0], "max_duration_s": max_duration_s} | r


def seven_scenes_run(settings: ReconSettings, frames: int | None = None) -> dict:
    before = machine()
    r = eval_recon_7scenes(load_robot_config(), SEVEN_SCENES, settings, frames=frames)
    return {"machine": before, "load_avg_1m_end": os.getloadavg()[0]} | r


@pytest.mark.slow
def test_bench_recon_kitchen_ba_vs_no_ba():
    s = ReconSettings(cameras=["front"], max_train_s=240, offline_max_train_s=240, eval_every_s=20)
    with_ba = scene_run(s, 45.0)
    without = scene_run(replace(s, bundle_adjustment=False), 45.0)
    print(json.dumps({"ba": with_ba, "no_ba": without}, indent=2))
    assert with_ba["ate_cm"] <= 2.0


@pytest.mark.slow
def test_bench_recon_7scenes():
    if not SEVEN_SCENES.is_dir():
        pytest.skip(f"{SEVEN_SCENES} is absent")
    r = seven_scenes_run(ReconSettings(max_train_s=240, offline_max_train_s=0, eval_every_s=20))
    print(json.dumps(r, indent=2))
    assert r["ate_cm"] <= 4.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-duration", type=float, default=None, help="end the traversal after S seconds")
    ap.add_argument("--max-train-s", type=float, default=600.0)
    ap.add_argument("--cameras-compare", action="store_true", help="also front-only vs all cameras")
    args = ap.parse_args()
    s = ReconSettings(max_train_s=args.max_train_s, offline_max_train_s=args.max_train_s, eval_every_s=20)
    out = {
        "ba": scene_run(s, args.max_duration),
        "no_ba": scene_run(replace(s, bundle_adjustment=False), args.max_duration),
    }
    if args.cameras_compare:
        out["front_only"] = scene_run(replace(s, cameras=["front"]), args.max_duration)
    if SEVEN_SCENES.is_dir():
        out["7scenes"] = seven_scenes_run(replace(s, offline_max_train_s=0.0))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
