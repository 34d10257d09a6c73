"""Public entry point: rasterize 3D Gaussians into features, expected depth and alpha images.

``rasterize`` picks a backend: the tile-based PyTorch rasterizer here (CPU or any device) or
gsplat's CUDA ``rasterization()`` (see :mod:`mapping.splat.gsplat_backend`). Both follow 3DGS:
alpha = opacity * exp(-0.5 d^T Sigma2D^-1 d) with Sigma2D + 0.3 px^2 low-pass, alpha <= 0.99,
skip alpha < 1/255, stop when transmittance < 1e-4, Gaussians composited near to far.

Torch backend: the image is cut into ``tile_size`` x ``tile_size`` tiles; each Gaussian is binned
to every tile its screen extent touches; each tile keeps its ``max_per_tile`` nearest Gaussians
(the rest are dropped and counted in ``meta.overflow_pairs``/``meta.overflow_tiles``) and is
composited by :func:`mapping.splat.blend.blend_tiles`.

``pixel_weights`` gives, for chosen pixels only, the blend weights of the Gaussians composited there
by the same rules and the same tiling (no image is rendered): any per-Gaussian channels composite
to the rasterizer's output at those pixels as a weighted sum, which is how the language field
renders its 96-D features for a few thousand supervised pixels per step (geometry fixed).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from mapping.splat import blend
from mapping.splat.blend import blend_tiles
from mapping.splat.projection import Projection, frustum_candidates, project_gaussians

BACKENDS = ("auto", "torch", "gsplat")


@dataclass
class RasterMeta:
    """Side outputs of one render.

    means2d: (N, 2) projected centres in pixels; ``retain_grad()`` was called when it needs grad, so
        after ``backward()`` its ``.grad`` is the view-space gradient used for densification.
    radii: (N,) int64 screen radius in pixels; 0 = not rendered.
    visible: number of Gaussians with radius > 0.
    overflow_pairs: Gaussian-tile pairs dropped because a tile had more than ``max_per_tile``
        (always 0 for gsplat, which has no cap).
    overflow_tiles: tiles that dropped at least one Gaussian.
    backend: "torch" or "gsplat".
    """

    means2d: torch.Tensor
    radii: torch.Tensor
    visible: int
    overflow_pairs: int
    overflow_tiles: int
    backend: str


@dataclass
class RasterOutput:
    """features (H, W, C) composited features plus background * (1 - alpha);
    depth (H, W) expected camera z in metres, sum_i w_i z_i / alpha (alpha-normalised; 0 where alpha
    is 0); alpha (H, W) accumulated opacity 1 - final transmittance."""

    features: torch.Tensor
    depth: torch.Tensor
    alpha: torch.Tensor
    meta: RasterMeta


def _check_inputs(means, quats, scales, opacities, features, viewmat, K, width, height, background):
    n = means.shape[0] if means.dim() == 2 else -1
    expected = {
        "means": (means, (n, 3)),
        "quats": (quats, (n, 4)),
        "scales": (scales, (n, 3)),
        "opacities": (opacities, (n,)),
        "viewmat": (viewmat, (4, 4)),
        "K": (K, (3, 3)),
    }
    for name, (tensor, shape) in expected.items():
        if tuple(tensor.shape) != shape:
            raise ValueError(f"{name} must have shape {shape} (N = len(means)), got {tuple(tensor.shape)}")
    if features.dim() != 2 or features.shape[0] != n:
        raise ValueError(f"features must have shape (N={n}, C), got {tuple(features.shape)}")
    if background is not None and tuple(background.shape) != (features.shape[1],):
        raise ValueError(
            f"background must have shape (C={features.shape[1]},), got {tuple(background.shape)}"
        )
    if width <= 0 or height <= 0:
        raise ValueError(f"width and height must be positive, got {width}x{height}")


def rasterize(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    features: torch.Tensor,
    viewmat: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    *,
    near: float = 0.05,
    far: float = 100.0,
    background: torch.Tensor | None = None,
    backend: str = "auto",
    tile_size: int = 16,
    max_per_tile: int = 1024,
    blend_kernel: str = "auto",
) -> RasterOutput:
    """Render N Gaussians into one pinhole camera.

    means (N, 3) world frame; quats (N, 4) wxyz (normalised here); scales (N, 3) linear std-devs;
    opacities (N,) in [0, 1]; features (N, C) any channels (RGB, language features, ...);
    viewmat (4, 4) world-to-camera, OpenCV optical frame; K (3, 3) pinhole intrinsics, pixel centres
    at (u + 0.5, v + 0.5); background (C,) or None (zeros).
    backend: "torch" (tile rasterizer), "gsplat" (CUDA; needs gsplat), or "auto" (gsplat when the
    inputs are on CUDA and gsplat imports, else torch). ``tile_size``/``max_per_tile``/
    ``blend_kernel`` (see :func:`mapping.splat.blend.blend_tiles`) apply to the torch backend only.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    _check_inputs(means, quats, scales, opacities, features, viewmat, K, width, height, background)
    if backend == "auto":
        from mapping.splat import gsplat_backend

        backend = "gsplat" if means.is_cuda and gsplat_backend.available() else "torch"
    if backend == "gsplat":
        from mapping.splat.gsplat_backend import rasterize_gsplat

        return rasterize_gsplat(
            means, quats, scales, opacities, features, viewmat, K, width, height,
            near=near, far=far, background=background, tile_size=tile_size,
        )  # fmt: skip
    if tile_size <= 0 or max_per_tile <= 0:
        raise ValueError(f"tile_size and max_per_tile must be positive, got {tile_size}, {max_per_tile}")
    return _rasterize_torch(
        means, quats, scales, opacities, features, viewmat, K, width, height,
        near, far, background, tile_size, max_per_tile, blend_kernel,
    )  # fmt: skip


def _bin_tiles(
    proj: Projection, tiles_x: int, tiles_y: int, tile_size: int, max_per_tile: int
) -> tuple[torch.Tensor, int, int]:
    """Depth-sorted Gaussian indices per tile: (T, M) int64, padded with N; plus overflow counts."""
    n, dev = proj.radii.shape[0], proj.radii.device
    num_tiles = tiles_x * tiles_y
    with torch.no_grad():
        vis = torch.nonzero(proj.radii > 0).squeeze(1)
        vis = vis[torch.argsort(proj.depths.detach()[vis], stable=True)]  # near to far
        ext = proj.extents[vis].to(proj.means2d.dtype)
        uv = proj.means2d.detach()[vis]
        x0 = torch.clamp(torch.floor((uv[:, 0] - ext[:, 0]) / tile_size), 0, tiles_x - 1).long()
        x1 = torch.clamp(torch.floor((uv[:, 0] + ext[:, 0]) / tile_size), 0, tiles_x - 1).long()
        y0 = torch.clamp(torch.floor((uv[:, 1] - ext[:, 1]) / tile_size), 0, tiles_y - 1).long()
        y1 = torch.clamp(torch.floor((uv[:, 1] + ext[:, 1]) / tile_size), 0, tiles_y - 1).long()
        nx, ny = x1 - x0 + 1, y1 - y0 + 1
        counts = nx * ny
        owner = torch.repeat_interleave(torch.arange(vis.numel(), device=dev), counts)  # rank in depth order
        start = torch.cumsum(counts, 0) - counts
        local = torch.arange(owner.numel(), device=dev) - start[owner]
        tile = (y0[owner] + local // nx[owner]) * tiles_x + x0[owner] + local % nx[owner]
        # Stable sort by tile keeps the depth order inside each tile.
        order = torch.argsort(tile, stable=True)
        tile, gauss = tile[order], vis[owner[order]]
        per_tile = torch.bincount(tile, minlength=num_tiles)
        slot = torch.arange(tile.numel(), device=dev) - (torch.cumsum(per_tile, 0) - per_tile)[tile]
        m = max(1, min(max_per_tile, int(per_tile.max()) if per_tile.numel() else 0))
        keep = slot < m
        index = torch.full((num_tiles, m), n, dtype=torch.int64, device=dev)
        index[tile[keep], slot[keep]] = gauss[keep]
        overflow = torch.clamp(per_tile - max_per_tile, min=0)
    return index, int(overflow.sum()), int((overflow > 0).sum())


@dataclass(frozen=True)
class PixelWeights:
    """Blend weights at P chosen pixels as E flat (pixel, Gaussian, weight) entries, front to back.

    pixel (E,) int64 index into the chosen pixels; gaussian (E,) int64 index into the inputs;
    weight (E,) w_i = alpha_i T_i; alpha (P,) accumulated opacity (as :class:`RasterOutput`);
    depth (P,) sum_i w_i z_i / sum_i w_i over the entries (0 where a pixel has none).
    """

    pixel: torch.Tensor
    gaussian: torch.Tensor
    weight: torch.Tensor
    alpha: torch.Tensor
    depth: torch.Tensor


@torch.no_grad()
def pixel_weights(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    viewmat: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    u: torch.Tensor,
    v: torch.Tensor,
    *,
    near: float = 0.05,
    far: float = 100.0,
    tile_size: int = 16,
    max_per_tile: int = 1024,
    max_per_pixel: int = 256,
    blend_kernel: str = "auto",
) -> PixelWeights:
    """Blend weights of the Gaussians composited at pixels (v, u) (P,) int64 rows / columns.

    Inputs as :func:`rasterize` (torch backend: same tiles, the same ``max_per_tile`` nearest Gaussians
    per tile, the same alpha rules); no gradients. Each pixel keeps its first ``max_per_pixel``
    composited Gaussians (the ones behind carry at most the remaining transmittance). For values
    f (N, C): ``zeros(P, C).index_add_(0, pixel, weight[:, None] * f[gaussian])`` equals
    ``rasterize(..., f).features[v, u]`` (without background), and may carry gradients to f.
    """
    ones = opacities.new_ones(means.shape[0], 1)
    _check_inputs(means, quats, scales, opacities, ones, viewmat, K, width, height, None)
    if u.shape != v.shape or u.dim() != 1:
        raise ValueError(f"u and v must be (P,) of the same length, got {tuple(u.shape)}, {tuple(v.shape)}")
    if u.numel() and not (
        0 <= int(u.min()) and int(u.max()) < width and 0 <= int(v.min()) and int(v.max()) < height
    ):
        raise ValueError(f"pixels must lie inside the {width}x{height} image")
    ids, proj = _project_candidates(means, quats, scales, opacities, viewmat, K, width, height, near, far)
    tiles_x, tiles_y = -(-width // tile_size), -(-height // tile_size)
    index, _, _ = _bin_tiles(proj, tiles_x, tiles_y, tile_size, max_per_tile)
    tile = (v // tile_size) * tiles_x + u // tile_size
    pix = torch.stack([u, v], dim=1).to(means.dtype) + 0.5
    slot, w, t_final = blend.pixel_weights(
        pix, tile, _with_sentinel(proj.means2d)[index], _with_sentinel(proj.conics)[index],
        _with_sentinel(opacities[ids])[index], max_per_pixel, kernel=blend_kernel,
    )  # fmt: skip
    row, k = torch.nonzero(slot >= 0, as_tuple=True)
    candidate = index[tile[row], slot[row, k]]
    weight = w[row, k]
    wsum = w.sum(dim=1)
    zsum = torch.zeros_like(wsum).index_add_(0, row, weight * proj.depths[candidate])
    depth = torch.where(wsum > 0, zsum / wsum.clamp(min=1e-10), torch.zeros_like(wsum))
    return PixelWeights(row, ids[candidate], weight, 1.0 - t_final, depth)


def _project_candidates(
    means, quats, scales, opacities, viewmat, K, width, height, near, far
) -> tuple[torch.Tensor, Projection]:  # fmt: skip
    """Project only the frustum's candidates (most of a room is out of any one view): their indices
    (K,) into the N Gaussians and their projection (K rows)."""
    ids = frustum_candidates(means, scales, opacities, viewmat, K, width, height, near, far)
    proj = project_gaussians(
        means[ids], quats[ids], scales[ids], opacities[ids], viewmat, K, width, height, near, far
    )
    return ids, proj


def _with_sentinel(t: torch.Tensor) -> torch.Tensor:
    """(N, ...) -> (N + 1, ...) with a zero row appended (index N = empty slot)."""
    return torch.cat([t, t.new_zeros((1, *t.shape[1:]))])


def _rasterize_torch(
    means, quats, scales, opacities, features, viewmat, K, width, height,
    near, far, background, tile_size, max_per_tile, blend_kernel,
) -> RasterOutput:  # fmt: skip
    # means2d and radii are scattered back to all N rows, so meta.means2d.grad is the view-space
    # gradient of each Gaussian.
    n = means.shape[0]
    ids, proj = _project_candidates(means, quats, scales, opacities, viewmat, K, width, height, near, far)
    means2d = means.new_zeros(n, 2).index_copy(0, ids, proj.means2d)
    if means2d.requires_grad:
        means2d.retain_grad()
    radii = proj.radii.new_zeros(n).index_copy(0, ids, proj.radii)
    tiles_x, tiles_y = -(-width // tile_size), -(-height // tile_size)
    index, overflow_pairs, overflow_tiles = _bin_tiles(proj, tiles_x, tiles_y, tile_size, max_per_tile)
    gauss = torch.cat([ids, ids.new_full((1,), n)])[index]  # (T, M) Gaussian ids; padding -> n

    # Row N (K for the candidates' rows) is a transparent sentinel for padded slots (it also keeps
    # N = 0 scenes in the graph).
    c = features.shape[1]
    uv = _with_sentinel(means2d)[gauss]  # (T, M, 2)
    conic = _with_sentinel(proj.conics)[index]  # (T, M, 3)
    opac = _with_sentinel(opacities)[gauss]  # (T, M)
    values = _with_sentinel(torch.cat([features[ids], proj.depths[:, None]], dim=1))[index]  # (T, M, C + 1)

    dev = means.device
    ty, tx = torch.meshgrid(
        torch.arange(tiles_y, device=dev), torch.arange(tiles_x, device=dev), indexing="ij"
    )
    py, px = torch.meshgrid(
        torch.arange(tile_size, device=dev), torch.arange(tile_size, device=dev), indexing="ij"
    )
    dtype = means.dtype
    pix_x = (tx.reshape(-1, 1) * tile_size + px.reshape(1, -1)).to(dtype) + 0.5  # (T, P)
    pix_y = (ty.reshape(-1, 1) * tile_size + py.reshape(1, -1)).to(dtype) + 0.5
    pix = torch.stack([pix_x, pix_y], -1)  # (T, P, 2)

    out, t_final = blend_tiles(pix, uv, conic, opac, values, kernel=blend_kernel)

    def to_image(t: torch.Tensor) -> torch.Tensor:  # (T, P, ...) -> (H, W, ...)
        tail = t.shape[2:]
        img = t.reshape(tiles_y, tiles_x, tile_size, tile_size, *tail).transpose(1, 2)
        return img.reshape(tiles_y * tile_size, tiles_x * tile_size, *tail)[:height, :width]

    img = to_image(out)
    alpha = 1.0 - to_image(t_final)
    feats = img[..., :c]
    if background is not None:
        feats = feats + (1.0 - alpha)[..., None] * background
    depth = torch.where(alpha > 0, img[..., c] / torch.clamp(alpha, min=1e-10), torch.zeros_like(alpha))
    meta = RasterMeta(
        means2d=means2d,
        radii=radii,
        visible=int((radii > 0).sum()),
        overflow_pairs=overflow_pairs,
        overflow_tiles=overflow_tiles,
        backend="torch",
    )
    return RasterOutput(features=feats, depth=depth, alpha=alpha, meta=meta)
