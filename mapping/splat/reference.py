"""Slow dense reference rasterizer for tests: every Gaussian against every pixel, plain autograd.

Independent of the tile path (own projection, global depth sort, no binning, autograd through
``cumprod``) but with the same 3DGS rules, so outputs and gradients must agree with
:func:`mapping.splat.rasterize.rasterize` to rounding (while no tile overflows).
"""

from __future__ import annotations

import torch


def _rotmat(q: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz -> (N, 3, 3), via the Hamilton product applied to the basis vectors."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, v = q[:, :1], q[:, 1:]
    cols = []
    for e in torch.eye(3, dtype=q.dtype):
        e = e.expand_as(v)
        t = 2.0 * torch.linalg.cross(v, e)
        cols.append(e + w * t + torch.linalg.cross(v, t))  # rotate e by q
    return torch.stack(cols, dim=-1)


def rasterize_dense(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    features: torch.Tensor,
    viewmat: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    near: float = 0.05,
    far: float = 100.0,
    background: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Same arguments as ``rasterize``; returns features (H, W, C), depth (H, W), alpha (H, W)."""
    p = means @ viewmat[:3, :3].T + viewmat[:3, 3]
    ok = (p[:, 2] > near) & (p[:, 2] < far)
    p, q, s, o, f = p[ok], quats[ok], scales[ok], opacities[ok], features[ok]
    order = torch.argsort(p[:, 2], stable=True)
    p, q, s, o, f = p[order], q[order], s[order], o[order], f[order]

    rot = viewmat[:3, :3] @ _rotmat(q)
    cov = rot @ torch.diag_embed(s * s) @ rot.transpose(1, 2)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    x, y, z = p.unbind(-1)
    lim_x = (-(cx / fx + 0.15 * width / fx), (width - cx) / fx + 0.15 * width / fx)
    lim_y = (-(cy / fy + 0.15 * height / fy), (height - cy) / fy + 0.15 * height / fy)
    xc, yc = torch.clamp(x / z, *lim_x), torch.clamp(y / z, *lim_y)
    J = torch.zeros(p.shape[0], 2, 3, dtype=p.dtype)
    J[:, 0, 0], J[:, 0, 2] = fx / z, -fx * xc / z
    J[:, 1, 1], J[:, 1, 2] = fy / z, -fy * yc / z
    cov2d = J @ cov @ J.transpose(1, 2) + 0.3 * torch.eye(2, dtype=p.dtype)
    prec = torch.linalg.inv(cov2d)  # (G, 2, 2)
    mu = torch.stack([fx * x / z + cx, fy * y / z + cy], -1)

    v, u = torch.meshgrid(
        torch.arange(height, dtype=p.dtype), torch.arange(width, dtype=p.dtype), indexing="ij"
    )
    pix = torch.stack([u, v], -1).reshape(-1, 1, 2) + 0.5  # (HW, 1, 2)
    d = pix - mu[None]  # (HW, G, 2)
    maha = torch.einsum("pgi,gij,pgj->pg", d, prec, d)
    a = torch.clamp(o[None] * torch.exp(-0.5 * maha), max=0.99)
    a = torch.where(a < 1.0 / 255.0, torch.zeros_like(a), a)
    a = torch.where(torch.cumprod(1 - a, dim=1) < 1e-4, torch.zeros_like(a), a)
    t_incl = torch.cumprod(1 - a, dim=1)
    t_before = torch.cat([torch.ones_like(t_incl[:, :1]), t_incl[:, :-1]], dim=1)
    w = a * t_before
    alpha = (1 - t_incl[:, -1]) if a.shape[1] else torch.zeros(pix.shape[0], dtype=p.dtype)
    feats = w @ f
    if background is not None:
        feats = feats + (1 - alpha)[:, None] * background
    depth = torch.where(alpha > 0, (w @ z) / torch.clamp(alpha, min=1e-10), torch.zeros_like(alpha))
    return feats.reshape(height, width, -1), depth.reshape(height, width), alpha.reshape(height, width)
