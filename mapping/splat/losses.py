"""Training losses for the splat: L1, SSIM / D-SSIM, depth L1, and PSNR.

Images are (H, W, 3) float tensors in [0, 1]; depth (H, W) metres with 0 = invalid.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

_SSIM_WINDOW = 11
_SSIM_SIGMA = 1.5
_C1 = 0.01**2
_C2 = 0.03**2


def l1(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error over all elements."""
    return (pred - target).abs().mean()


def _window(channels: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    x = torch.arange(_SSIM_WINDOW, dtype=dtype, device=device) - (_SSIM_WINDOW - 1) / 2
    g = torch.exp(-(x**2) / (2 * _SSIM_SIGMA**2))
    g = g / g.sum()
    return (g[:, None] * g[None, :]).expand(channels, 1, _SSIM_WINDOW, _SSIM_WINDOW).contiguous()


def ssim(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two (H, W, C) images (11x11 Gaussian window, sigma 1.5, as 3DGS)."""
    if pred.shape != target.shape or pred.dim() != 3:
        raise ValueError(f"ssim needs two (H, W, C) images of equal shape, got {pred.shape}, {target.shape}")
    c = pred.shape[2]
    x, y = pred.permute(2, 0, 1)[None], target.permute(2, 0, 1)[None]
    w = _window(c, pred.dtype, pred.device)
    pad = _SSIM_WINDOW // 2

    def blur(t: torch.Tensor) -> torch.Tensor:
        return F.conv2d(t, w, padding=pad, groups=c)

    mu_x, mu_y = blur(x), blur(y)
    sxx = blur(x * x) - mu_x**2
    syy = blur(y * y) - mu_y**2
    sxy = blur(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + _C1) * (2 * sxy + _C2)
    den = (mu_x**2 + mu_y**2 + _C1) * (sxx + syy + _C2)
    return (num / den).mean()


def photometric_loss(pred: torch.Tensor, target: torch.Tensor, lambda_dssim: float = 0.2) -> torch.Tensor:
    """3DGS colour loss (1 - lambda) L1 + lambda (1 - SSIM) on (H, W, 3) images."""
    return (1.0 - lambda_dssim) * l1(pred, target) + lambda_dssim * (1.0 - ssim(pred, target))


def depth_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean |pred - target| in metres over pixels with valid (> 0) target depth; 0 when none is valid."""
    valid = target > 0
    if not bool(valid.any()):
        return pred.sum() * 0.0
    return (pred[valid] - target[valid]).abs().mean()


def psnr(pred: torch.Tensor, target: torch.Tensor) -> float:
    """Peak signal-to-noise ratio in dB for images in [0, 1]."""
    mse = float(((pred.detach().clamp(0, 1) - target) ** 2).mean())
    return float("inf") if mse == 0 else -10.0 * math.log10(mse)
