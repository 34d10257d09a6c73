"""Rendering throughput of the simulated camera rig (RGB + depth of all three robot.yaml cameras).

Measures rig captures per second in the kitchen at the mapping resolution (native / 4) and at
native / 2, with and without shadows, while the robot moves between captures (so every capture
re-renders a changed scene). Run as ``python benchmarks/bench_render.py`` or
``pytest benchmarks/bench_render.py -m slow -s``.
"""

from __future__ import annotations

import math
import os
import platform
import time

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hardware.config import load_robot_config  # noqa: E402
from sim.camera_rig import SimCameraRig  # noqa: E402
from sim.scene import load_scene  # noqa: E402
from sim.world import SimWorld  # noqa: E402

SCENE = "kitchen"


def measure(downscale: int, shadows: bool, seconds: float = 3.0, warmup: int = 2) -> dict:
    """Rig captures per second (each: RGB + depth of every camera) at native / ``downscale``."""
    robot = load_robot_config()
    scene = load_scene(SCENE)
    with SimWorld(scene, robot, shadows=shadows) as world:
        rig = SimCameraRig(world, robot, downscale=downscale)
        omega = 0.5 / robot.base.wheel_radius_m
        for _ in range(warmup):  # GL context creation and texture upload happen on the first capture
            rig.capture()
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            world.step(0.05, (-omega, omega), 0.0)  # turn in place between captures
            rig.capture()
            n += 1
        dt = time.perf_counter() - t0
    sizes = [f"{c.width // downscale}x{c.height // downscale}" for c in robot.cameras]
    return {
        "downscale": downscale,
        "shadows": shadows,
        "sizes": sizes,
        "rig_fps": n / dt,
        "images_per_s": n * len(sizes) / dt,
        "ms_per_rig_capture": 1000 * dt / n,
    }


def machine() -> str:
    renderer = os.environ.get("MUJOCO_GL", "egl")
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, MUJOCO_GL={renderer}"


def run_all() -> list[dict]:
    results = []
    print(f"render benchmark, scene {SCENE!r}, machine: {machine()}")
    for downscale in (4, 2):
        for shadows in (False, True):
            r = measure(downscale, shadows)
            results.append(r)
            print(
                f"  native/{downscale} ({', '.join(r['sizes'])}) shadows={'on ' if shadows else 'off'}: "
                f"{r['rig_fps']:6.1f} rig captures/s ({r['images_per_s']:6.1f} camera images/s, "
                f"{r['ms_per_rig_capture']:.1f} ms per capture)"
            )
    return results


@pytest.mark.slow
def test_render_throughput():
    results = run_all()
    assert all(math.isfinite(r["rig_fps"]) and r["rig_fps"] > 0 for r in results)


if __name__ == "__main__":
    run_all()
