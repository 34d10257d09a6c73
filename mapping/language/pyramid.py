"""LERF's multi-scale crop pyramid: supervision targets for the language field.

Per keyframe image and per crop scale (robot.yaml ``language.crop_pyramid``: ``n_scales`` fractions
of the image height from ``min_scale`` to ``max_scale``), square crops of side k = int(H * scale)
are taken on a regular grid with LERF's stride rule, stride = int(k * interp(scale, [0.05, 0.15],
[1.0, 0.5])), over the image zero-padded by k // 2; crop (i, j) is centred at pixel
((k - 1) / 2 - k // 2 + stride * j, same for rows). Each crop is embedded by the encoder.

The target of pixel (u, v) at scale s is bilinear between the four surrounding crop centres of a level
(clamped at the outermost centres) and linear between the two levels around s (clamped to the
range), as LERF. Targets are not re-normalised (LERF).

:class:`PyramidWorker` embeds keyframes on a background thread as they arrive and caches each
keyframe's pyramid on disk (``<folder>/<id>.safetensors``, float16), keeping a few in memory.
"""

from __future__ import annotations

import queue
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.numpy import load_file, save_file

from mapping.language.encoders.base import Encoder


def stride_ratio(scale: float) -> float:
    """LERF's stride rule: stride / crop side, 1.0 at scale <= 0.05 falling to 0.5 at >= 0.15."""
    return float(np.interp(scale, [0.05, 0.15], [1.0, 0.5]))


@dataclass(frozen=True)
class PyramidLevel:
    """One crop scale of an image of ``height`` rows: crop side ``kernel`` px, ``stride`` px, zero
    padding ``padding`` px; crop centres ``centers_v`` (rows) and ``centers_u`` (columns) in pixels."""

    scale: float
    kernel: int
    stride: int
    padding: int
    centers_v: np.ndarray
    centers_u: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the crop grid."""
        return len(self.centers_v), len(self.centers_u)


def _centers(size: int, kernel: int, stride: int, padding: int) -> np.ndarray:
    n = (size + 2 * padding - kernel) // stride + 1
    return (kernel - 1) / 2.0 - padding + stride * np.arange(n, dtype=np.float64)


def pyramid_levels(
    height: int, width: int, n_scales: int, min_scale: float, max_scale: float
) -> list[PyramidLevel]:
    """The crop grid of every scale (linspace(min_scale, max_scale, n_scales)) for a height x width image."""
    if height < 1 or width < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    levels = []
    for s in np.linspace(min_scale, max_scale, n_scales):
        k = int(height * s)
        if k < 2:
            raise ValueError(f"crop scale {s:.3f} of a {height}-row image gives {k}-pixel crops; need >= 2")
        stride = max(1, int(k * stride_ratio(s)))
        pad = k // 2
        levels.append(
            PyramidLevel(
                float(s), k, stride, pad, _centers(height, k, stride, pad), _centers(width, k, stride, pad)
            )
        )
    return levels


def extract_crops(rgb: np.ndarray, level: PyramidLevel) -> np.ndarray:
    """All crops of one level: rgb (H, W, 3) uint8 -> (rows * cols, k, k, 3) uint8, zero padded, row-major."""
    k, st, p = level.kernel, level.stride, level.padding
    padded = np.pad(rgb, ((p, p), (p, p), (0, 0)))
    win = np.lib.stride_tricks.sliding_window_view(padded, (k, k), axis=(0, 1))  # (H', W', 3, k, k)
    rows, cols = level.shape
    win = win[: (rows - 1) * st + 1 : st, : (cols - 1) * st + 1 : st]
    return np.ascontiguousarray(win.transpose(0, 1, 3, 4, 2).reshape(rows * cols, k, k, 3))


class PyramidEmbeddings:
    """Crop embeddings of one image: per level a (rows, cols, D) grid; targets by interpolation."""

    def __init__(self, height: int, width: int, levels: list[PyramidLevel], grids: list[np.ndarray]) -> None:
        if len(levels) != len(grids) or not levels:
            raise ValueError(f"need one grid per level, got {len(grids)} grids for {len(levels)} levels")
        for lv, g in zip(levels, grids, strict=True):
            if g.ndim != 3 or g.shape[:2] != lv.shape:
                raise ValueError(
                    f"grid of scale {lv.scale:.3f} has shape {g.shape}, expected {lv.shape} + (D,)"
                )
        self.height, self.width, self.levels = height, width, levels
        self.scales = np.array([lv.scale for lv in levels])
        self.grids = [torch.from_numpy(np.asarray(g, np.float32)) for g in grids]

    @property
    def dim(self) -> int:
        return int(self.grids[0].shape[-1])

    def _level_targets(self, i: int, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        lv, grid = self.levels[i], self.grids[i]

        def axis(x: torch.Tensor, centers: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
            if len(centers) == 1:
                return torch.zeros_like(x, dtype=torch.long), torch.zeros_like(x)
            t = ((x - centers[0]) / lv.stride).clamp(0, len(centers) - 1)
            i0 = torch.floor(t).long().clamp(max=len(centers) - 2)
            return i0, t - i0

        iu, wu = axis(u, lv.centers_u)
        iv, wv = axis(v, lv.centers_v)
        du = 1 if grid.shape[1] > 1 else 0
        dv = 1 if grid.shape[0] > 1 else 0
        top = torch.lerp(grid[iv, iu], grid[iv, iu + du], wu[:, None])
        bot = torch.lerp(grid[iv + dv, iu], grid[iv + dv, iu + du], wu[:, None])
        return torch.lerp(top, bot, wv[:, None])

    def targets(self, uv: torch.Tensor, scale: float) -> torch.Tensor:
        """Targets of pixels uv (P, 2) float (u = column, v = row, this image's pixels) at crop scale
        ``scale`` (fraction of the image height) -> (P, D) float32."""
        s = float(np.clip(scale, self.scales[0], self.scales[-1]))
        uv = uv.to(torch.float32)
        u, v = uv[:, 0], uv[:, 1]
        if len(self.scales) == 1:
            return self._level_targets(0, u, v)
        i = int(np.clip(np.searchsorted(self.scales, s, side="right") - 1, 0, len(self.scales) - 2))
        w = (s - self.scales[i]) / (self.scales[i + 1] - self.scales[i])
        return torch.lerp(self._level_targets(i, u, v), self._level_targets(i + 1, u, v), float(w))

    def save(self, path: Path | str) -> None:
        tensors = {f"level{i}": g.numpy().astype(np.float16) for i, g in enumerate(self.grids)}
        meta = {"height": str(self.height), "width": str(self.width)}
        meta.update({f"scale{i}": repr(lv.scale) for i, lv in enumerate(self.levels)})
        save_file(tensors, str(path), metadata=meta)

    @classmethod
    def load(cls, path: Path | str, n_scales: int, min_scale: float, max_scale: float) -> PyramidEmbeddings:
        from safetensors import safe_open

        with safe_open(str(path), framework="np") as f:
            meta = f.metadata() or {}
        tensors = load_file(str(path))
        h, w = int(meta["height"]), int(meta["width"])
        levels = pyramid_levels(h, w, n_scales, min_scale, max_scale)
        saved = [float(meta.get(f"scale{i}", "nan")) for i in range(len(levels))]
        if not np.allclose(saved, [lv.scale for lv in levels]):
            raise ValueError(f"{path}: crop scales {saved} differ from the configured pyramid")
        return cls(h, w, levels, [tensors[f"level{i}"] for i in range(len(levels))])


def embed_pyramid(
    rgb: np.ndarray, encoder: Encoder, n_scales: int, min_scale: float, max_scale: float
) -> PyramidEmbeddings:
    """Crop pyramid of rgb (H, W, 3) uint8 embedded by ``encoder`` (one batch per level)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h, w = rgb.shape[:2]
    levels = pyramid_levels(h, w, n_scales, min_scale, max_scale)
    grids = []
    for lv in levels:
        emb = np.asarray(encoder.encode_images(extract_crops(rgb, lv)), np.float32)
        grids.append(emb.reshape(*lv.shape, -1))
    return PyramidEmbeddings(h, w, levels, grids)


class PyramidWorker:
    """Embeds keyframe crop pyramids on a background thread; disk cache in ``folder``.

    ``submit(kf_id, rgb)`` queues a keyframe (returns at once); ``get(kf_id)`` returns its
    :class:`PyramidEmbeddings` once embedded (None before); ``ready_ids()`` lists the embedded ones.
    Call :meth:`stop` to end the thread (re-raises an error that ended it).
    """

    def __init__(self, encoder: Encoder, folder: Path | str, crop_pyramid, memory_cache: int = 8) -> None:
        self.encoder = encoder
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._spec = (crop_pyramid.n_scales, crop_pyramid.min_scale, crop_pyramid.max_scale)
        self._queue: queue.Queue[tuple[int, np.ndarray] | None] = queue.Queue()
        self._ready: set[int] = set()
        self._lock = threading.Lock()
        self._cache: OrderedDict[int, PyramidEmbeddings] = OrderedDict()
        self._cache_size = memory_cache
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="crop-pyramid", daemon=True)
        self._thread.start()
        for p in sorted(self.folder.glob("*.safetensors")):  # a folder from a saved map
            self._ready.add(int(p.stem))

    def path(self, kf_id: int) -> Path:
        return self.folder / f"{kf_id:06d}.safetensors"

    def submit(self, kf_id: int, rgb: np.ndarray) -> None:
        if self._error is not None:
            raise RuntimeError("crop-pyramid worker failed") from self._error
        self._queue.put((int(kf_id), np.ascontiguousarray(rgb)))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                kf_id, rgb = item
                pyr = embed_pyramid(rgb, self.encoder, *self._spec)
                tmp = self.path(kf_id).with_suffix(".tmp")
                pyr.save(tmp)
                tmp.replace(self.path(kf_id))
                with self._lock:
                    self._ready.add(kf_id)
                    self._remember(kf_id, pyr)
            except BaseException as exc:  # surfaced by submit()/stop(); never fail silently
                self._error = exc
                return
            finally:
                self._queue.task_done()

    def _remember(self, kf_id: int, pyr: PyramidEmbeddings) -> None:
        self._cache[kf_id] = pyr
        self._cache.move_to_end(kf_id)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)

    def ready_ids(self) -> list[int]:
        with self._lock:
            return sorted(self._ready)

    def get(self, kf_id: int) -> PyramidEmbeddings | None:
        with self._lock:
            if kf_id not in self._ready:
                return None
            if kf_id in self._cache:
                self._cache.move_to_end(kf_id)
                return self._cache[kf_id]
        pyr = PyramidEmbeddings.load(self.path(kf_id), *self._spec)
        with self._lock:
            self._remember(kf_id, pyr)
        return pyr

    def pending(self) -> int:
        """Keyframes queued or being embedded."""
        return self._queue.unfinished_tasks

    def wait(self) -> None:
        """Block until every submitted keyframe is embedded."""
        self._queue.join()
        if self._error is not None:
            raise RuntimeError("crop-pyramid worker failed") from self._error

    def stop(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self._error is not None:
            raise RuntimeError("crop-pyramid worker failed") from self._error
