"""Throughput of the compact encoder: crops per second and the crop pyramid of one keyframe.

The pyramid is the language field's (robot.yaml ``language.crop_pyramid``, LERF stride rule, see
:mod:`mapping.language.pyramid`) on a rendered 212 x 120 front-camera keyframe (native / 4) and on
a 320 x 180 side-camera keyframe; each level is one ``encode_images`` call, as the pyramid worker
makes them. The budget (issue 5) is 1 s per 212 x 120 keyframe on the project's 2-core CPU; this
benchmark reports the time and does not assert it (the machine is shared). Run as
``python benchmarks/bench_encoders.py [--weights A.safetensors B.safetensors ...]`` (several weights
files are measured in turn in one process, the first as the baseline of the ratios) or
``pytest benchmarks/bench_encoders.py -m slow -s``.
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np
import pytest
import torch

from hardware.config import load_robot_config
from mapping.language.encoders.compact import CompactEncoder
from mapping.language.pyramid import extract_crops, pyramid_levels


def _keyframe(camera: str) -> np.ndarray:
    from sim.scene import load_scene
    from sim.world import SimWorld

    robot = load_robot_config()
    cam = robot.camera(camera)
    s = robot.mapping.image_downscale
    with SimWorld(load_scene("kitchen"), robot, start=(2.5, 5.0, math.pi / 2)) as world:
        return world.render(camera, cam.resolution[0] // s, cam.resolution[1] // s, with_seg=False).rgb


def measure_pyramid(enc: CompactEncoder, rgb: np.ndarray, repeats: int = 5) -> dict:
    cp = load_robot_config().language.crop_pyramid
    levels = pyramid_levels(rgb.shape[0], rgb.shape[1], cp.n_scales, cp.min_scale, cp.max_scale)
    n = sum(lv.shape[0] * lv.shape[1] for lv in levels)
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        for lv in levels:
            enc.encode_images(extract_crops(rgb, lv))
        times.append(time.perf_counter() - t0)
    times = times[1:]  # the first pass warms up the allocator and kernels
    return {
        "size": f"{rgb.shape[1]}x{rgb.shape[0]}",
        "crops": n,
        "crops_per_level": [lv.shape[0] * lv.shape[1] for lv in levels],
        "median_s": float(np.median(times)),
        "min_s": float(np.min(times)),
    }


def measure_crops_per_s(enc: CompactEncoder, side: int, n: int = 2048) -> float:
    crops = np.random.default_rng(0).integers(0, 256, (n, side, side, 3), dtype=np.uint8)
    enc.encode_images(crops[:64])
    t0 = time.perf_counter()
    enc.encode_images(crops)
    return n / (time.perf_counter() - t0)


def run_all(weights: list[str | None] | None = None) -> list[dict]:
    """Measure each weights file (None: the bundled one); ratios against the first."""
    print(
        f"compact encoder benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    frames = {camera: _keyframe(camera) for camera in ("front", "left")}
    results: list[dict] = []
    for w in weights or [None]:
        enc = CompactEncoder(w)
        print(f" weights {w or 'bundled'}:")
        for side in (12, 32, 54):
            print(f"  {side}x{side} crops: {measure_crops_per_s(enc, side):8.0f} crops/s")
        for camera, rgb in frames.items():
            r = measure_pyramid(enc, rgb) | {"weights": w, "camera": camera}
            base = next((b for b in results if b["camera"] == camera), r)
            results.append(r)
            print(
                f"  pyramid {r['size']} ({camera}): {r['crops']} crops {r['crops_per_level']}: "
                f"median {r['median_s'] * 1000:.0f} ms, best {r['min_s'] * 1000:.0f} ms per keyframe "
                f"({r['median_s'] / base['median_s']:.2f}x the first weights)"
            )
    return results


@pytest.mark.slow
def test_encoder_throughput():
    results = run_all()
    assert all(r["median_s"] > 0 and r["crops"] > 0 for r in results)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", nargs="+", help="weights files to compare (default: the bundled one)")
    run_all(ap.parse_args().weights)
