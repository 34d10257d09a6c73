"""gsplat ``rasterization()`` backend (CUDA only; gsplat is imported lazily).

Maps our single-camera call onto gsplat's batched API (``viewmats`` (1, 4, 4), ``Ks`` (1, 3, 3)),
renders features plus expected depth in one pass (``render_mode="RGB+ED"``; gsplat accepts any
channel count when ``sh_degree=None``), and returns the same :class:`RasterOutput` as the torch
backend. ``packed=False`` so ``meta["means2d"]`` is a dense (1, N, 2) tensor whose grad we expose.
"""

from __future__ import annotations

import importlib.util

import torch

from mapping.splat.rasterize import RasterMeta, RasterOutput


def available() -> bool:
    """True when a CUDA device is present and gsplat is installed."""
    return torch.cuda.is_available() and importlib.util.find_spec("gsplat") is not None


def rasterize_gsplat(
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
    near: float,
    far: float,
    background: torch.Tensor | None,
    tile_size: int,
) -> RasterOutput:
    """Same contract as :func:`mapping.splat.rasterize.rasterize` (inputs must be on CUDA)."""
    if not available():
        raise RuntimeError("backend 'gsplat' needs a CUDA GPU and the gsplat package")
    if not means.is_cuda:
        raise ValueError("backend 'gsplat' needs the Gaussians on a CUDA device")
    from gsplat import rasterization

    c = features.shape[1]
    backgrounds = None
    if background is not None:
        # The ED channel's background is 0 so that empty pixels keep depth 0 (invalid).
        backgrounds = torch.cat([background, background.new_zeros(1)])[None]
    colors, alphas, meta = rasterization(
        means, quats, scales, opacities, features,
        viewmat[None], K[None], width, height,
        near_plane=near, far_plane=far, eps2d=0.3, sh_degree=None, packed=False,
        tile_size=tile_size, backgrounds=backgrounds, render_mode="RGB+ED",
        rasterize_mode="classic",
    )  # fmt: skip
    means2d = meta["means2d"]
    if means2d.requires_grad:
        means2d.retain_grad()
    radii = meta["radii"][0]
    if radii.dim() == 2:  # gsplat >= 1.5 returns per-axis radii (N, 2)
        radii = radii.max(dim=-1).values
    radii = radii.to(torch.int64)
    alpha = alphas[0, ..., 0]
    rgb = colors[0, ..., :c]
    depth = torch.where(alpha > 0, colors[0, ..., c], torch.zeros_like(alpha))
    return RasterOutput(
        features=rgb,
        depth=depth,
        alpha=alpha,
        meta=RasterMeta(
            means2d=means2d[0], radii=radii, visible=int((radii > 0).sum()),
            overflow_pairs=0, overflow_tiles=0, backend="gsplat",
        ),
    )  # fmt: skip
