"""Per-tile evaluation and front-to-back compositing of 2D Gaussians, with an explicit backward.

This is the rasterizer's hot core (the analogue of gsplat's ``rasterize_to_pixels``).

Rules (3DGS): alpha is clamped to <= 0.99; a Gaussian with alpha < 1/255 at a pixel is skipped;
compositing stops before the Gaussian that would push the transmittance below 1e-4.
Gradients are the exact derivatives of that piecewise function: zero where alpha is clamped or
skipped (the 3DGS CUDA kernel passes the gradient through the 0.99 clamp; we do not).

Two implementations of the same function: the native C kernel (:mod:`mapping.splat.native`;
per-pixel loops with early termination, float32, CPU; the default where it builds) and the torch
kernels here (dense (T, P, M) tensors, any dtype or device; the readable reference, and the
fallback). Tests check both against each other and the torch one against a dense reference.
"""

from __future__ import annotations

import torch

from mapping.splat import native as _native

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
TRANSMITTANCE_MIN = 1e-4


def _composite(alpha_raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(T, P, M) raw alpha, depth-sorted along M -> (weights, alpha_eff, T_before, T_final).

    weights (T, P, M) = alpha_eff * T_before; alpha_eff (T, P, M) after clamp/skip/termination;
    T_before (T, P, M) transmittance in front of each Gaussian; T_final (T, P).
    """
    a = torch.clamp(alpha_raw, max=ALPHA_MAX)
    a = torch.where(a < ALPHA_MIN, torch.zeros_like(a), a)
    # Transmittance only decreases, so "stop at the first Gaussian with T*(1-a) < 1e-4" is a mask.
    a = torch.where(torch.cumprod(1.0 - a, dim=-1) < TRANSMITTANCE_MIN, torch.zeros_like(a), a)
    t_incl = torch.cumprod(1.0 - a, dim=-1)
    t_before = torch.cat([torch.ones_like(t_incl[..., :1]), t_incl[..., :-1]], dim=-1)
    return a * t_before, a, t_before, t_incl[..., -1]


def _gauss(
    pix: torch.Tensor, uv: torch.Tensor, conics: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """exp(-0.5 d^T conic d) (T, P, M) with d = (dx, dy) = pixel centre - mean; also dx, dy."""
    dx = pix[:, :, None, 0] - uv[:, None, :, 0]
    dy = pix[:, :, None, 1] - uv[:, None, :, 1]
    a, b, c = (conics[:, None, :, k] for k in range(3))
    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
    return torch.exp(power), dx, dy


def _forward(
    pix: torch.Tensor, uv: torch.Tensor, conics: torch.Tensor, opacities: torch.Tensor, values: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    gauss, _, _ = _gauss(pix, uv, conics)
    weights, _, _, t_final = _composite(opacities[:, None, :] * gauss)
    return torch.bmm(weights, values), t_final


def _backward(pix, uv, conics, opacities, values, g_out, g_t) -> tuple[torch.Tensor, ...]:
    gauss, dx, dy = _gauss(pix, uv, conics)
    alpha_raw = opacities[:, None, :] * gauss
    weights, a, t_before, t_final = _composite(alpha_raw)
    # out = sum_i a_i T_i f_i  =>  d out / d a_k = T_k f_k - (sum_{i>k} w_i f_i) / (1 - a_k);
    # dotting with g_out first keeps everything (T, P, M) instead of (T, P, M, C).
    gf = torch.bmm(g_out, values.transpose(1, 2))  # (T, P, M)
    wg = weights * gf
    behind = wg.sum(-1, keepdim=True) - torch.cumsum(wg, dim=-1)
    g_a = t_before * gf - (behind + (g_t * t_final)[..., None]) / (1.0 - a)
    active = (a > 0) & (alpha_raw < ALPHA_MAX)  # d a_eff / d alpha_raw is 1 here, 0 elsewhere
    g_alpha = torch.where(active, g_a, torch.zeros_like(g_a))
    # alpha_raw = o * exp(power): d/do = exp(power), d/dpower = alpha_raw.
    g_opacities = (g_alpha * gauss).sum(1)
    g_pow = g_alpha * alpha_raw  # dL / d power
    # power = -0.5 (a dx^2 + c dy^2) - b dx dy with dx = pixel - u; the conic is constant over
    # the tile's pixels, so reduce the five pixel moments of g_pow first.
    gx, gy = g_pow * dx, g_pow * dy
    s_x, s_y = gx.sum(1), gy.sum(1)
    s_xx, s_xy, s_yy = (gx * dx).sum(1), (gx * dy).sum(1), (gy * dy).sum(1)
    a_, b_, c_ = conics.unbind(-1)
    g_uv = torch.stack([a_ * s_x + b_ * s_y, c_ * s_y + b_ * s_x], -1)
    g_conics = torch.stack([-0.5 * s_xx, -s_xy, -0.5 * s_yy], -1)
    g_values = torch.bmm(weights.transpose(1, 2), g_out)  # (T, M, C)
    return g_uv, g_conics, g_opacities, g_values


KERNELS = ("auto", "native", "torch")


class BlendTiles(torch.autograd.Function):
    """Autograd Function: (pix, uv, conics, opacities, values) -> (out (T,P,C), T_final (T,P))."""

    @staticmethod
    def forward(ctx, pix, uv, conics, opacities, values, native: bool):
        ctx.native = native
        if native:
            inputs = [x.contiguous() for x in (pix, uv, conics, opacities, values)]
            out, t_final, n_used = _native.forward(*inputs)
            ctx.save_for_backward(*inputs, t_final, n_used)
        else:
            out, t_final = _forward(pix, uv, conics, opacities, values)
            ctx.save_for_backward(pix, uv, conics, opacities, values)
        return out, t_final

    @staticmethod
    def backward(ctx, g_out: torch.Tensor, g_t: torch.Tensor):
        kernel = _native.backward if ctx.native else _backward
        grads = kernel(*ctx.saved_tensors, g_out.contiguous(), g_t.contiguous())
        return None, *grads, None


def use_native(kernel: str, *tensors: torch.Tensor) -> bool:
    """Resolve ``kernel`` ("auto", "native", "torch") for these inputs; "native" raises if it can't run."""
    if kernel not in KERNELS:
        raise ValueError(f"blend kernel must be one of {KERNELS}, got {kernel!r}")
    if kernel == "torch":
        return False
    fits = all(t.dtype == torch.float32 and t.device.type == "cpu" for t in tensors)
    if kernel == "native":
        if not fits:
            raise ValueError("the native blend kernel needs float32 CPU tensors")
        if not _native.available():
            raise RuntimeError(f"the native blend kernel could not be built: {_native.unavailable_reason()}")
        return True
    return fits and _native.available()


def blend_tiles(
    pix: torch.Tensor,
    uv: torch.Tensor,
    conics: torch.Tensor,
    opacities: torch.Tensor,
    values: torch.Tensor,
    kernel: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Evaluate and composite depth-sorted 2D Gaussians front to back, independently per tile.

    pix: (T, P, 2) pixel centres (u + 0.5, v + 0.5) of the P pixels of each of T tiles (no grad).
    uv: (T, M, 2) projected means of the tile's M Gaussians, sorted near to far along M.
    conics: (T, M, 3) inverse 2D covariances (a, b, c) of [[a, b], [b, c]].
    opacities: (T, M) in [0, 1]; padding slots have opacity 0.
    values: (T, M, C) per-Gaussian channels to composite (features, depth, ...).
    kernel: "native" (C, float32 CPU), "torch", or "auto" (native when it applies and builds).
    Returns out (T, P, C) = sum_i w_i values_i and the final transmittance (T, P).
    """
    if uv.dim() != 3 or uv.shape[2] != 2:
        raise ValueError(f"uv must have shape (T, M, 2), got {tuple(uv.shape)}")
    t, m = uv.shape[:2]
    checks = [
        ("pix", pix, pix.dim() == 3 and pix.shape[0] == t and pix.shape[2] == 2, f"({t}, P, 2)"),
        ("conics", conics, tuple(conics.shape) == (t, m, 3), f"({t}, {m}, 3)"),
        ("opacities", opacities, tuple(opacities.shape) == (t, m), f"({t}, {m})"),
        ("values", values, values.dim() == 3 and values.shape[:2] == (t, m), f"({t}, {m}, C)"),
    ]
    for name, tensor, ok, shape in checks:
        if not ok:
            raise ValueError(f"{name} must have shape {shape} to match uv, got {tuple(tensor.shape)}")
    native = use_native(kernel, pix, uv, conics, opacities, values)
    return BlendTiles.apply(pix, uv, conics, opacities, values, native)


_WEIGHTS_CHUNK = 512  # pixels per chunk of the torch weights path (bounds its (P, M) tensors)


def pixel_weights(
    pix: torch.Tensor,
    tile: torch.Tensor,
    uv: torch.Tensor,
    conics: torch.Tensor,
    opacities: torch.Tensor,
    max_per_pixel: int,
    kernel: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Blend weights w_i = alpha_i T_i at P chosen pixels, by the rules of :func:`blend_tiles` (no grad).

    pix: (P, 2) pixel centres; tile: (P,) int64 row of uv/conics/opacities holding each pixel's
    tile; uv, conics, opacities: per-tile depth-sorted Gaussians as in :func:`blend_tiles`.
    Returns slot (P, K) int64 (index along M of the first K = ``max_per_pixel`` composited
    Gaussians, front to back; -1 where fewer), weight (P, K) (0 there), and T_final (P,) (the
    transmittance after every composited Gaussian, including any beyond K).
    Compositing values v over these slots gives blend_tiles' output at those pixels: sum_k w_k v_k.
    """
    if pix.dim() != 2 or pix.shape[1] != 2 or tile.shape != (pix.shape[0],):
        raise ValueError(f"pix must be (P, 2) and tile (P,), got {tuple(pix.shape)}, {tuple(tile.shape)}")
    if max_per_pixel < 1:
        raise ValueError(f"max_per_pixel must be >= 1, got {max_per_pixel}")
    if pix.shape[0] == 0:
        return tile.new_zeros(0, max_per_pixel), pix.new_zeros(0, max_per_pixel), pix.new_ones(0)
    if use_native(kernel, pix, uv, conics, opacities):
        args = [x.contiguous() for x in (pix, tile.long(), uv, conics, opacities)]
        slot, w, count, t_final = _native.weights(*args, max_per_pixel)
        slot = torch.where(torch.arange(max_per_pixel)[None] < count[:, None].long(), slot.long(), -1)
        return slot, w, t_final
    slots, ws, ts = [], [], []
    for lo in range(0, pix.shape[0], _WEIGHTS_CHUNK):
        t = tile[lo : lo + _WEIGHTS_CHUNK]
        gauss, _, _ = _gauss(pix[lo : lo + _WEIGHTS_CHUNK, None], uv[t], conics[t])  # (p, 1, M)
        w, _, _, t_final = _composite(opacities[t][:, None, :] * gauss)
        w = w[:, 0]
        rank = torch.cumsum(w > 0, dim=1)  # 1-based rank among the composited ones
        keep = (w > 0) & (rank <= max_per_pixel)
        row, col = torch.nonzero(keep, as_tuple=True)
        slot = torch.full((w.shape[0], max_per_pixel), -1, dtype=torch.int64, device=w.device)
        weight = w.new_zeros(w.shape[0], max_per_pixel)
        slot[row, rank[row, col] - 1] = col
        weight[row, rank[row, col] - 1] = w[row, col]
        slots.append(slot), ws.append(weight), ts.append(t_final[:, 0])
    return torch.cat(slots), torch.cat(ws), torch.cat(ts)
