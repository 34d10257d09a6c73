"""Forward+backward time of the torch tile rasterizer at the mapping resolution (212 x 120).

Random Gaussians in a room-like volume in front of the camera (5 x 3 m, 1-6 m deep), RGB features,
16 x 16 tiles, with the native C blend kernel and the torch one, at the trainer's per-tile cap
(1024, effectively uncapped) and at 64 (the torch kernel's cost grows with the cap: it is dense over
(tiles, pixels, cap)). Run as ``python benchmarks/bench_rasterize.py`` or
``pytest benchmarks/bench_rasterize.py -m slow -s``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # see bench_splat.py: no spinning on a shared CPU
import platform  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402
import torch  # noqa: E402

from mapping.splat import rasterize  # noqa: E402

WIDTH, HEIGHT = 212, 120


def room_scene(n: int, seed: int = 0) -> list[torch.Tensor]:
    """N Gaussians: means in x [-2.5, 2.5], y [-1.5, 1.5], z [1, 6] m (camera frame), scales 1-5 cm."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor([-2.5, -1.5, 1.0]), torch.tensor([2.5, 1.5, 6.0])
    means = lo + (hi - lo) * torch.rand(n, 3, generator=g)
    quats = torch.randn(n, 4, generator=g)
    scales = torch.exp(
        torch.empty(n, 3).uniform_(torch.log(torch.tensor(0.01)), torch.log(torch.tensor(0.05)), generator=g)
    )
    opacities = torch.rand(n, generator=g) * 0.9 + 0.05
    features = torch.rand(n, 3, generator=g)
    return [t.requires_grad_() for t in (means, quats, scales, opacities, features)]


def measure(n: int, kernel: str, max_per_tile: int, repeats: int = 7, warmup: int = 2) -> dict:
    """Median and best forward+backward milliseconds for N Gaussians."""
    params = room_scene(n)
    K = torch.tensor([[120.0, 0, WIDTH / 2], [0, 120.0, HEIGHT / 2], [0, 0, 1]])
    V = torch.eye(4)
    times = []
    for i in range(warmup + repeats):
        t0 = time.perf_counter()
        out = rasterize(*params, V, K, WIDTH, HEIGHT, backend="torch", max_per_tile=max_per_tile,
                        blend_kernel=kernel)  # fmt: skip
        (out.features.sum() + out.depth.mean() + out.alpha.sum()).backward()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
        for p in params:
            p.grad = None
    times.sort()
    return {
        "gaussians": n,
        "kernel": kernel,
        "max_per_tile": max_per_tile,
        "ms": round(1000 * times[len(times) // 2], 1),
        "min_ms": round(1000 * times[0], 1),
        "visible": out.meta.visible,
        "overflow_pairs": out.meta.overflow_pairs,
        "overflow_tiles": out.meta.overflow_tiles,
    }


def run_all() -> list[dict]:
    rows = []
    for kernel, max_per_tile in (("native", 1024), ("native", 64), ("torch", 64)):
        for n in (30_000, 100_000):
            rows.append(measure(n, kernel, max_per_tile))
    return rows


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    load, threads = os.getloadavg()[0], torch.get_num_threads()
    return f"{cpu}, {os.cpu_count()} CPUs, load {load:.1f}, torch {torch.__version__}, {threads} threads"


@pytest.mark.slow
def test_bench_rasterize():
    rows = run_all()
    print(machine())
    for row in rows:
        print(row)
    native, torch_64 = rows[2], rows[4]  # both at max_per_tile 64, 30k Gaussians
    assert native["ms"] < torch_64["ms"]


if __name__ == "__main__":
    print(machine())
    for row in run_all():
        print(row)
