"""Language field: query and heatmap latency at 300k Gaussians, cache refresh, training it/s.

A synthetic room (6 x 5 x 2.6 m): half of the Gaussians on the floor and walls, half in 60 object-sized
clusters. The encoder is robot.yaml's (the compact one) when its weights load, else a random-projection
stand-in of the same interface (reported as such; latency does not depend on the weights).
Run as ``python benchmarks/bench_language.py [N]`` or ``pytest benchmarks/bench_language.py -m slow -s``.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from hardware.config import load_robot_config
from mapping.language.field import LanguageField
from mapping.language.query import LanguageMap
from mapping.language.trainer import LanguageTrainer
from mapping.splat.model import GaussianSnapshot
from mapping.splat.trainer import Trainer, TrainerConfig

QUERIES = [
    "red mug", "kettle", "paper towel roll", "microwave", "first aid kit", "toaster", "bananas",
    "trash can", "dish soap", "coffee maker", "cereal box", "water bottle", "fire extinguisher",
    "glass cleaner spray", "stain remover spray", "laptop", "potted plant", "stapler", "apples", "ketchup",
]  # fmt: skip


class RandomProjectionEncoder:
    """Benchmark stand-in (no weights): images -> random projection of a colour histogram, texts ->
    seeded random unit vectors. Same shapes and cost profile apart from the networks."""

    name, dim = "bench-random", 256

    def __init__(self) -> None:
        self._proj = np.random.default_rng(0).normal(size=(48, self.dim)).astype(np.float32)

    def encode_images(self, crops: np.ndarray) -> np.ndarray:
        h = np.stack([np.histogram(c, bins=48, range=(0, 255))[0] for c in crops]).astype(np.float32)
        e = h @ self._proj
        return e / np.linalg.norm(e, axis=1, keepdims=True)

    def encode_text(self, texts: list[str]) -> np.ndarray:
        e = np.stack([np.random.default_rng(abs(hash(t)) % 2**32).normal(size=self.dim) for t in texts])
        return (e / np.linalg.norm(e, axis=1, keepdims=True)).astype(np.float32)


def encoder():
    from mapping.language.encoders import load_encoder

    try:
        return load_encoder(load_robot_config().language), True
    except (FileNotFoundError, OSError, ValueError) as exc:
        print(f"compact encoder unavailable ({exc}); using the random-projection stand-in", file=sys.stderr)
        return RandomProjectionEncoder(), False


def room(n: int, seed: int = 0) -> GaussianSnapshot:
    rng = np.random.default_rng(seed)
    size = np.array([6.0, 5.0, 2.6])
    m = n // 2
    surf = rng.uniform(0, 1, (m, 3)) * size
    side = rng.integers(0, 5, m)  # floor, 4 walls
    surf[side == 0, 2] = 0.0
    surf[side == 1, 0] = 0.0
    surf[side == 2, 0] = size[0]
    surf[side == 3, 1] = 0.0
    surf[side == 4, 1] = size[1]
    centres = rng.uniform([0.5, 0.5, 0.1], [5.5, 4.5, 1.5], (60, 3))
    obj = centres[rng.integers(0, 60, n - m)] + rng.normal(0, 0.08, (n - m, 3))
    means = np.vstack([surf, obj]).astype(np.float32)
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    scales = np.exp(rng.uniform(np.log(0.01), np.log(0.05), (n, 3))).astype(np.float32)
    return GaussianSnapshot(
        means,
        scales,
        quats,
        rng.uniform(0.3, 0.95, n).astype(np.float32),
        rng.uniform(0, 1, (n, 3)).astype(np.float32),
    )


def camera() -> tuple[np.ndarray, np.ndarray, int, int]:
    """Tracking camera at native / 4 (212 x 120) in a corner of the room, looking across it."""
    cfg = load_robot_config()
    cam = cfg.camera(cfg.mapping.tracking_camera)
    w, h = cam.width // 4, cam.height // 4
    eye, target = np.array([0.5, 0.5, 1.1]), np.array([4.0, 3.5, 0.7])
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, np.cross(z, x), z]
    T[:3, 3] = eye
    return T, cam.intrinsics.matrix(w / cam.width), w, h


def bench_queries(n: int = 300_000) -> dict:
    lang = load_robot_config().language
    enc, real = encoder()
    snap = room(n)
    fld = LanguageField(enc.dim, np.array([-1.0, -1, -1]), np.array([7.0, 6, 3]))
    t0 = time.perf_counter()
    lmap = LanguageMap(snap, fld, enc, lang)
    refresh_s = time.perf_counter() - t0
    cold, warm, cpu = [], [], []
    for q in QUERIES:
        cold.append(lmap.query(q).latency_ms)
    for q in QUERIES:
        c0 = time.process_time()
        warm.append(lmap.query(q).latency_ms)
        cpu.append(1000 * (time.process_time() - c0))  # all threads of this process: load-independent
    T, K, w, h = camera()
    hm = []
    hm_cpu = []
    for q in QUERIES[:8]:
        t0, c0 = time.perf_counter(), time.process_time()
        lmap.heatmap(q, T, K, w, h)
        hm.append(1000 * (time.perf_counter() - t0))
        hm_cpu.append(1000 * (time.process_time() - c0))
    return {
        "gaussians": n,
        "encoder": enc.name if real else "random-projection stand-in",
        "dim": enc.dim,
        "cache_refresh_s": round(refresh_s, 2),
        "cache_energy": round(lmap.cache_energy, 4),
        "query_ms_new_text_median": round(float(np.median(cold)), 1),
        "query_ms_seen_text_median": round(float(np.median(warm)), 1),
        "query_ms_max": round(float(max(cold + warm)), 1),
        "query_cpu_ms_seen_text_median": round(float(np.median(cpu)), 1),
        "heatmap_ms_median": round(float(np.median(hm)), 1),
        "heatmap_cpu_ms_median": round(float(np.median(hm_cpu)), 1),
        "heatmap_size": [w, h],
    }


def bench_training(n: int = 100_000, steps: int = 10, keyframes: int = 4) -> dict:
    """Language steps per second on a splat of n Gaussians at 212 x 120 (default field, 2^19 tables)."""
    lang = load_robot_config().language
    enc, real = encoder()
    snap = room(n)
    with tempfile.TemporaryDirectory() as tmp:
        splat = Trainer(TrainerConfig(max_per_tile=128), Path(tmp) / "splat")
        rows = splat.model.new_rows(
            torch.from_numpy(snap.means),
            torch.from_numpy(snap.scales[:, 0]),
            torch.from_numpy(snap.colors),
            0.8,
        )
        splat.model.append(rows)
        splat.reset_densify_stats()
        T0, K, w, h = camera()
        lt = LanguageTrainer(lang, enc, Path(tmp) / "lang")
        t_pyr = []
        for i in range(keyframes):
            T = T0.copy()
            T[:3, 3] += np.array([0.6 * i, 0.3 * i, 0.0])
            with torch.no_grad():
                out = splat.render(T, K, w, h)
            rgb = (out.features.clamp(0, 1).numpy() * 255).astype(np.uint8)
            splat.store.register(splat.store.write(i, rgb, out.depth.numpy(), K, T))
            t0 = time.perf_counter()
            lt.add_keyframe(i, rgb)
            lt.pyramid.wait()
            t_pyr.append(time.perf_counter() - t0)
        with splat.lock:
            lt.step(splat)  # creates the field
        t0 = time.perf_counter()
        for _ in range(steps):
            with splat.lock:
                r = lt.step(splat)
        dt = time.perf_counter() - t0
        lt.stop()
    return {
        "gaussians": n,
        "encoder": enc.name if real else "random-projection stand-in",
        "crop_pyramid_s_per_keyframe_212x120": round(float(np.median(t_pyr)), 2),
        "language_it_per_s": round(steps / dt, 2),
        "last_loss": round(r.loss, 4),
        "pixels_per_step": r.pixels,
    }


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} CPUs, torch {torch.__version__}, {torch.get_num_threads()} threads"


@pytest.mark.slow
def test_bench_language():
    print(machine())
    q = bench_queries()
    print(json.dumps(q))
    t = bench_training()
    print(json.dumps(t))
    assert q["query_ms_seen_text_median"] > 0 and t["language_it_per_s"] > 0


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300_000
    print(machine())
    print(json.dumps(bench_queries(n)))
    print(json.dumps(bench_training()))
