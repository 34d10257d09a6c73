"""Training losses for the splat: L1, SSIM / D-SSIM, depth L1, and PSNR.

Images are (H, W, 3) float tensors in [0, 1]; depth (H, W) metres with 0 = invalid.
"""

from __future__ import annotations

import functools
import math

import torch

_SSIM_WINDOW = 11
_SSIM_SIGMA = 1.5
_C1 = 0.01**2
_C2 = 0.03**2


def l1(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error over all elements."""
    return (pred - target).abs().mean()


@functools.lru_cache(maxsize=16)
def _blur_matrix(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """(n, n) banded matrix B with (B @ v) = v convolved with the 11-tap Gaussian, zero padded."""
    x = torch.arange(_SSIM_WINDOW, dtype=torch.float64) - (_SSIM_WINDOW - 1) / 2
    g = torch.exp(-(x**2) / (2 * _SSIM_SIGMA**2))
    g = g / g.sum()
    offset = torch.arange(n)[None, :] - torch.arange(n)[:, None] + _SSIM_WINDOW // 2  # j - i + 5
    inside = (offset >= 0) & (offset < _SSIM_WINDOW)
    band = torch.where(inside, g[offset.clamp(0, _SSIM_WINDOW - 1)], torch.zeros(()))
    return band.to(dtype=dtype, device=device)


def ssim(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two (H, W, C) images (11x11 Gaussian window, sigma 1.5, zero padding, as 3DGS)."""
    if pred.shape != target.shape or pred.dim() != 3:
        raise ValueError(f"ssim needs two (H, W, C) images of equal shape, got {pred.shape}, {target.shape}")
    h, w, c = pred.shape
    # The separable window as two banded matrix products (much faster than depthwise conv2d on
    # the CPU), applied to all five local moments at once: (H, W, 5C) -> (H, W, 5C).
    stack = torch.cat([pred, target, pred * pred, target * target, pred * target], dim=2)
    rows = _blur_matrix(h, pred.dtype, pred.device)
    cols = _blur_matrix(w, pred.dtype, pred.device)
    k = stack.shape[2]
    blurred = (rows @ stack.reshape(h, w * k)).reshape(h, w, k).transpose(0, 1)  # (W, H, 5C)
    blurred = (cols @ blurred.reshape(w, h * k)).reshape(w, h, k).transpose(0, 1)  # (H, W, 5C)
    mu_x, mu_y, e_xx, e_yy, e_xy = blurred.split(c, dim=2)
    sxx = e_xx - mu_x**2
    syy = e_yy - mu_y**2
    sxy = e_xy - mu_x * mu_y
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
