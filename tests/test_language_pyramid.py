"""LERF crop pyramid: crop grid and stride rule, crops, target interpolation, background worker."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from language_standin import StandInEncoder

from hardware.config import load_robot_config
from mapping.language.pyramid import (
    PyramidEmbeddings,
    PyramidWorker,
    embed_pyramid,
    extract_crops,
    pyramid_levels,
    stride_ratio,
)


def test_stride_rule_and_crop_counts_by_hand():
    assert stride_ratio(0.05) == 1.0 and stride_ratio(0.10) == 0.75 and stride_ratio(0.45) == 0.5
    levels = pyramid_levels(120, 212, 7, 0.10, 0.45)
    assert [round(lv.scale, 4) for lv in levels] == [0.1, 0.1583, 0.2167, 0.275, 0.3333, 0.3917, 0.45]
    lv = levels[0]  # k = 12, stride int(12 * 0.75) = 9, padding 6
    assert (lv.kernel, lv.stride, lv.padding) == (12, 9, 6)
    assert lv.shape == ((120 + 12 - 12) // 9 + 1, (212 + 12 - 12) // 9 + 1) == (14, 24)
    assert lv.centers_v[0] == pytest.approx(5.5 - 6) and lv.centers_v[1] - lv.centers_v[0] == 9
    top = levels[-1]  # k = 54, stride 27, padding 27
    assert (top.kernel, top.stride, top.padding) == (54, 27, 27)
    assert top.shape == ((120 + 54 - 54) // 27 + 1, (212 + 54 - 54) // 27 + 1) == (5, 8)
    # The crop grid covers the image: first centre <= 0, last within a stride of the far edge.
    for lv in levels:
        assert lv.centers_u[0] <= 0 and lv.centers_u[-1] >= 211 - lv.stride
    with pytest.raises(ValueError, match="crops"):
        pyramid_levels(10, 10, 2, 0.1, 0.5)


def test_crops_are_windows_centred_on_the_grid():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (40, 60, 3), dtype=np.uint8)
    lv = pyramid_levels(40, 60, 3, 0.2, 0.5)[1]  # k = 14, odd centres at x.5
    crops = extract_crops(rgb, lv)
    rows, cols = lv.shape
    assert crops.shape == (rows * cols, lv.kernel, lv.kernel, 3)
    i, j = 1, 2
    top, left = int(lv.centers_v[i] - (lv.kernel - 1) / 2), int(lv.centers_u[j] - (lv.kernel - 1) / 2)
    np.testing.assert_array_equal(crops[i * cols + j], rgb[top : top + lv.kernel, left : left + lv.kernel])
    assert (crops[0, 0, 0] == 0).all()  # zero padding at the corner


def test_target_interpolation_is_exact_for_linear_embeddings():
    h, w = 60, 90
    levels = pyramid_levels(h, w, 4, 0.1, 0.4)
    a, b, c, d0 = np.array([0.3, -0.1]), np.array([0.05, 0.2]), np.array([1.5, -2.0]), np.array([0.7, 0.1])

    def f(u, v, s):  # (..., 2) linear in pixel position and scale
        return u[..., None] * a + v[..., None] * b + s * c + d0

    grids = [f(*np.meshgrid(lv.centers_u, lv.centers_v, indexing="xy"), lv.scale) for lv in levels]
    pyr = PyramidEmbeddings(h, w, levels, grids)
    rng = np.random.default_rng(1)
    # Inside the span of the crop centres of every level (no clamping there).
    u0 = max(lv.centers_u[0] for lv in levels)
    u1 = min(lv.centers_u[-1] for lv in levels)
    v0 = max(lv.centers_v[0] for lv in levels)
    v1 = min(lv.centers_v[-1] for lv in levels)
    uv = np.stack([rng.uniform(u0, u1, 200), rng.uniform(v0, v1, 200)], 1)
    for s in (0.1, 0.17, 0.25, 0.4):
        got = pyr.targets(torch.from_numpy(uv), s).numpy()
        np.testing.assert_allclose(got, f(uv[:, 0], uv[:, 1], s), atol=1e-4)
    # Outside the range: scale clamps to the nearest level.
    np.testing.assert_allclose(
        pyr.targets(torch.from_numpy(uv), 0.9).numpy(), f(uv[:, 0], uv[:, 1], 0.4), atol=1e-4
    )


def test_worker_embeds_in_background_and_caches_on_disk(tmp_path):
    cfg = load_robot_config().language.crop_pyramid
    enc = StandInEncoder()
    worker = PyramidWorker(enc, tmp_path / "crops", cfg)
    rgb = np.full((48, 64, 3), 128, np.uint8)
    rgb[10:30, 20:40] = (220, 30, 30)
    worker.submit(3, rgb)
    worker.submit(7, rgb[::-1].copy())
    worker.wait()
    assert worker.ready_ids() == [3, 7] and worker.pending() == 0
    direct = embed_pyramid(rgb, enc, cfg.n_scales, cfg.min_scale, cfg.max_scale)
    assert enc.calls == 3 * sum(lv.shape[0] * lv.shape[1] for lv in direct.levels)
    # The red crop centre's target points at "red".
    t = worker.get(3).targets(torch.tensor([[30.0, 20.0]]), 0.1).numpy()[0]
    assert t.argmax() == 0
    worker.stop()
    # A new worker on the same folder sees the cache (float16 on disk).
    again = PyramidWorker(enc, tmp_path / "crops", cfg)
    assert again.ready_ids() == [3, 7]
    loaded = again.get(3)
    for g0, g1 in zip(direct.grids, loaded.grids, strict=True):
        np.testing.assert_allclose(g0.numpy(), g1.numpy(), atol=2e-3)
    again.stop()


def test_worker_surfaces_encoder_errors(tmp_path):
    class Broken(StandInEncoder):
        def encode_images(self, crops):
            raise RuntimeError("no GPU")

    worker = PyramidWorker(Broken(), tmp_path, load_robot_config().language.crop_pyramid)
    worker.submit(0, np.zeros((48, 64, 3), np.uint8))
    deadline = time.monotonic() + 10
    while worker._thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    with pytest.raises(RuntimeError, match="crop-pyramid worker failed"):
        worker.stop()
