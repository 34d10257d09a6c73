"""Random find-object missions per scene: the skill issue's target is >= 9/10 successes per scene.

Each mission is a separate ``legs mission "find the NAME" --scene S --start X Y YAW --json`` process
(a fresh robot, map and world model), with NAME drawn from the scene's queried objects and the start
pose drawn uniformly over the free floor (at least ``--clearance`` m from the object). A mission
counts as a success when the skill succeeds, the final pose is within the standoff band +- 0.25 m
of the object's box (floor plane), faces it within 20 degrees and the base touched nothing on the
way (``contacts``: seconds of contact per thing, from the simulator's contacts at 10 Hz; a scraped
dining chair turned the base 19 degrees unseen by the wheels); all of it is measured by the
evaluation code (``legs mission --json``: distance_to_object_m, facing_error_deg), never by the
skill. Each run also records ``closest_free_m`` (ground truth: the nearest collision-free base
position to the object's box), and the totals count the missions whose band no base position
reaches (``band_unreachable``: the dining napkin holder, mid-table between chairs, is 1.05 m away
at best); those still count as failures. ``localization_error_m`` / ``_deg`` (ground truth too)
show a mission whose map was corrupted (a dining run's estimate ended 2.6 m and 40 degrees off).
Slow: minutes per mission on a 2-core CPU, so it is a
script, not part of ``make test``:

    .venv/bin/python benchmarks/bench_missions.py --scene kitchen --n 10 --out /tmp/missions

Writes ``<out>/summary.json`` (per mission and totals) and each mission's report folder.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hardware.config import load_robot_config
from sim.ground_truth import object_boxes_3d
from sim.provider import floor_distance_to_box
from sim.scene import REQUIRED_OBJECTS, load_scene, scene_names
from sim.world import PoseInCollision, SimWorld

BAND_MARGIN_M = 0.25
FACING_DEG = 20.0


def random_start(scene_name: str, obj_xy: np.ndarray, clearance_m: float, rng: np.random.Generator):
    """A free start pose (x, y, yaw), world frame, at least ``clearance_m`` from ``obj_xy``."""
    scene = load_scene(scene_name)
    W, D = scene.room.size_m
    with SimWorld(scene, load_robot_config()) as world:
        for _ in range(500):
            x, y, yaw = rng.uniform(0.5, W - 0.5), rng.uniform(0.5, D - 0.5), rng.uniform(-math.pi, math.pi)
            if math.dist((x, y), obj_xy) < clearance_m:
                continue
            try:
                world.set_base_pose(float(x), float(y), float(yaw))
            except PoseInCollision:
                continue
            return float(x), float(y), float(yaw)
    raise RuntimeError(f"no free start pose in {scene_name}")


def closest_free_m(scene_name: str, name: str, step_m: float = 0.05, reach_m: float = 1.6) -> float | None:
    """Ground truth, for the report only: the floor-plane distance from the object's box to the nearest
    collision-free base position (a ``step_m`` grid within ``reach_m`` of the box); None if none. An
    object in the middle of a table with chairs along it cannot be approached within the band."""
    scene = load_scene(scene_name)
    lo, hi = object_boxes_3d(scene)[name]
    xs = np.arange(lo[0] - reach_m, hi[0] + reach_m + 1e-9, step_m)
    ys = np.arange(lo[1] - reach_m, hi[1] + reach_m + 1e-9, step_m)
    cells = sorted(
        ((floor_distance_to_box(np.array([x, y]), lo, hi), x, y) for x in xs for y in ys),
        key=lambda t: t[0],
    )
    with SimWorld(scene, load_robot_config()) as world:
        for d, x, y in cells:
            if d > reach_m:
                break
            try:
                world.set_base_pose(float(x), float(y), 0.0)
            except PoseInCollision:
                continue
            return round(float(d), 3)
    return None


def judge(result: dict, standoff: tuple[float, float]) -> bool:
    """The mission test's criteria on ``legs mission --json`` output (a base that touched anything on
    the way fails too: the driven path must stay out of the obstacles)."""
    d, f = result.get("distance_to_object_m"), result.get("facing_error_deg")
    lo, hi = standoff
    return bool(
        result.get("success")
        and not result.get("contacts")
        and d is not None
        and lo - BAND_MARGIN_M <= d <= hi + BAND_MARGIN_M
        and f is not None
        and f <= FACING_DEG
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", action="append", help="scene (repeatable; default: all)")
    ap.add_argument("--n", type=int, default=10, help="missions per scene (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--clearance", type=float, default=2.0, help="min start distance from the object (m)")
    ap.add_argument("--timeout", type=float, default=600.0, help="skill timeout per mission (s)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    cfg = load_robot_config()
    standoff = tuple(cfg.navigation.standoff_m)
    rng = np.random.default_rng(args.seed)
    runs: list[dict] = []
    totals: dict[str, dict] = {}
    for scene_name in args.scene or scene_names():
        scene = load_scene(scene_name)
        objects = {o.name: np.asarray(o.pos[:2], float) for o in scene.objects}
        reach: dict[str, float | None] = {}
        for i in range(args.n):
            name = str(rng.choice(REQUIRED_OBJECTS[scene_name]))
            start = random_start(scene_name, objects[name], args.clearance, rng)
            out = args.out / f"{scene_name}_{i:02d}"
            cmd = [
                sys.executable, "-m", "skills", "mission", f"find the {name}", "--scene", scene_name,
                "--start", *map(str, start), "--out", str(out), "--timeout", str(args.timeout),
                "--attempts", "1", "--json",
            ]  # fmt: skip
            t0 = time.monotonic()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            try:
                result = json.loads(proc.stdout)
            except json.JSONDecodeError:
                result = {
                    "success": False,
                    "error_code": f"exit {proc.returncode}",
                    "stderr": proc.stderr[-2000:],
                }
            ok = judge(result, standoff)
            keys = (
                "error_code",
                "distance_to_object_m",
                "facing_error_deg",
                "elapsed_s",
                "localization_error_m",
                "localization_error_deg",
                "contacts",
            )
            wall_s = round(time.monotonic() - t0, 1)
            if name not in reach:
                reach[name] = closest_free_m(scene_name, name)
            runs.append(
                {"scene": scene_name, "object": name, "start": start, "ok": ok}
                | {k: result.get(k) for k in keys}
                | {"wall_s": wall_s, "closest_free_m": reach[name]}
            )
            print(json.dumps(runs[-1]), flush=True)
            args.out.mkdir(parents=True, exist_ok=True)
            totals.clear()
            for r in runs:
                empty = {"successes": 0, "n": 0, "band_unreachable": 0, "touched": 0}
                t = totals.setdefault(r["scene"], empty)
                t["successes"] += r["ok"]
                t["n"] += 1
                t["touched"] += bool(r.get("contacts"))
                free = r["closest_free_m"]
                t["band_unreachable"] += free is None or free > standoff[1] + BAND_MARGIN_M
            (args.out / "summary.json").write_text(
                json.dumps({"totals": totals, "runs": runs}, indent=1) + "\n"
            )
    print(json.dumps(totals))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
