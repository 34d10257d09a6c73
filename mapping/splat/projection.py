"""3D Gaussians -> 2D screen-space Gaussians (EWA splatting with a pinhole camera).

Conventions follow 3DGS / gsplat: the camera optical frame is OpenCV (x right, y down, z forward);
pixel (u, v) covers [u, u+1) x [v, v+1), so its centre is (u + 0.5, v + 0.5); the 2D covariance
gets a +0.3 px^2 low-pass (``eps2d``) on its diagonal; the Jacobian of the perspective projection is
evaluated with x/z and y/z clamped to 1.3x the field of view (as 3DGS/gsplat do, to keep splats of
Gaussians near the image border bounded).

Screen extent: a pixel is only composited where alpha = o * exp(-0.5 d^T conic d) >= 1/255, which
can only happen within |d| <= sqrt(2 ln(255 o) * lambda_max). The radius is the ceil of that (<= 3.33
sigma; 3DGS uses a flat 3 sigma). Tiles are binned by the tighter box around that ellipse
(half-widths sqrt(2 ln(255 o) * cov_xx), sqrt(2 ln(255 o) * cov_yy)), which still holds every pixel
the dense rule would keep: an elongated splat at an angle spans fewer tiles than its circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from mapping.splat.blend import ALPHA_MIN


@dataclass
class Projection:
    """Per-Gaussian screen-space quantities; N Gaussians, pixel units.

    means2d: (N, 2) projected centres (u, v); part of the autograd graph.
    conics: (N, 3) inverse 2D covariance (a, b, c) of [[a, b], [b, c]].
    depths: (N,) camera z in metres.
    radii: (N,) int64 screen radius in pixels; 0 = culled (behind near, beyond far, off-screen,
        or opacity < 1/255).
    extents: (N, 2) half-width and half-height in pixels of the box around the ellipse where alpha
        >= 1/255 (tighter than the radius for elongated splats; what tiles are binned by); 0 = culled.
    """

    means2d: torch.Tensor
    conics: torch.Tensor
    depths: torch.Tensor
    radii: torch.Tensor
    extents: torch.Tensor


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz quaternions (any norm > 0) -> (N, 3, 3) rotation matrices."""
    w, x, y, z = torch.nn.functional.normalize(quats, dim=-1).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(-1, 3, 3)


def _clamped_ratios(
    x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, K: torch.Tensor, width: int, height: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """x/z and y/z clamped to 1.3x the field of view (where the EWA Jacobian is evaluated)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    tan_fovx, tan_fovy = 0.5 * width / fx, 0.5 * height / fy
    rx = torch.clamp(x / z, -(cx / fx + 0.3 * tan_fovx), (width - cx) / fx + 0.3 * tan_fovx)
    ry = torch.clamp(y / z, -(cy / fy + 0.3 * tan_fovy), (height - cy) / fy + 0.3 * tan_fovy)
    return rx, ry


def frustum_candidates(
    means: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    viewmat: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    near: float = 0.05,
    far: float = 100.0,
    eps2d: float = 0.3,
) -> torch.Tensor:
    """(K,) int64 ascending indices of the Gaussians that :func:`project_gaussians` may give a radius
    > 0; every other one it would cull. A cheap bound (no covariance, no gradients) so that only the
    candidates are projected: the screen std-dev is at most max(scale) * |J|, where the Jacobian's norm
    is at most max(fx, fy) / z * sqrt(1 + (x/z)^2 + (y/z)^2) with the projection's clamped ratios, and
    the radius adds what its eigenvalue clamp can (sqrt(0.1)) and a pixel for rounding.
    """
    with torch.no_grad():
        R, t = viewmat[:3, :3], viewmat[:3, 3]
        x, y, z = (means @ R.T + t).unbind(-1)
        in_depth = (z > near) & (z < far)
        z_safe = torch.where(in_depth, z, torch.ones_like(z))
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        rx, ry = _clamped_ratios(x, y, z_safe, K, width, height)
        sigma = scales.max(dim=1).values * torch.maximum(fx, fy) / z_safe * torch.sqrt(1 + rx * rx + ry * ry)
        log_term = 2.0 * torch.log(torch.clamp(opacities / ALPHA_MIN, min=1.0))
        r = torch.sqrt(log_term * (sigma * sigma + eps2d + 0.1**0.5)) + 1.0
        u, v = fx * x / z_safe + cx, fy * y / z_safe + cy
        keep = (
            in_depth
            & (opacities >= ALPHA_MIN)
            & (u + r > 0)
            & (u - r < width)
            & (v + r > 0)
            & (v - r < height)
        )
        return torch.nonzero(keep).squeeze(1)


def project_gaussians(
    means: torch.Tensor,
    quats: torch.Tensor,
    scales: torch.Tensor,
    opacities: torch.Tensor,
    viewmat: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    near: float = 0.05,
    far: float = 100.0,
    eps2d: float = 0.3,
) -> Projection:
    """Project N Gaussians into one pinhole camera.

    means (N, 3) world; quats (N, 4) wxyz; scales (N, 3) linear std-devs along the local axes;
    opacities (N,) in [0, 1]; viewmat (4, 4) world-to-camera (OpenCV optical frame); K (3, 3).
    Culled Gaussians get radius 0 and finite (meaningless) means2d/conics.
    """
    R, t = viewmat[:3, :3], viewmat[:3, 3]
    p_cam = means @ R.T + t  # (N, 3)
    x, y, z = p_cam.unbind(-1)
    in_depth = (z > near) & (z < far)
    z_safe = torch.where(in_depth, z, torch.ones_like(z))  # keeps culled entries (and grads) finite

    rot = R @ quat_to_rotmat(quats)  # (N, 3, 3) local -> camera
    m = rot * scales[:, None, :]  # R_c S
    cov_cam = m @ m.transpose(1, 2)  # (N, 3, 3)

    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    rx, ry = _clamped_ratios(x, y, z_safe, K, width, height)
    tx, ty = z_safe * rx, z_safe * ry
    rz = 1.0 / z_safe
    zeros = torch.zeros_like(z)
    J = torch.stack([fx * rz, zeros, -fx * tx * rz * rz, zeros, fy * rz, -fy * ty * rz * rz], -1)
    J = J.reshape(-1, 2, 3)
    cov2d = J @ cov_cam @ J.transpose(1, 2)
    a = cov2d[:, 0, 0] + eps2d
    b = cov2d[:, 0, 1]
    c = cov2d[:, 1, 1] + eps2d
    det = a * c - b * b
    conics = torch.stack([c / det, -b / det, a / det], -1)

    means2d = torch.stack([fx * x * rz + cx, fy * y * rz + cy], -1)

    with torch.no_grad():
        mid = 0.5 * (a + c)
        lam_max = mid + torch.sqrt(torch.clamp(mid * mid - det, min=0.1))
        log_term = 2.0 * torch.log(torch.clamp(opacities / ALPHA_MIN, min=1.0))
        radii = torch.ceil(torch.sqrt(log_term * lam_max)).to(torch.int64)
        # The ellipse d^T cov^-1 d <= log_term spans sqrt(log_term * cov_xx) by sqrt(log_term * cov_yy).
        extents = torch.sqrt(log_term[:, None] * torch.stack([a, c], -1).detach())
        on_screen = (
            (means2d[:, 0] + extents[:, 0] > 0)
            & (means2d[:, 0] - extents[:, 0] < width)
            & (means2d[:, 1] + extents[:, 1] > 0)
            & (means2d[:, 1] - extents[:, 1] < height)
        )
        keep = in_depth & on_screen & (opacities >= ALPHA_MIN) & (det > 0)
        radii = torch.where(keep, radii, torch.zeros_like(radii))
        extents = torch.where(keep[:, None], extents, torch.zeros_like(extents))
    return Projection(means2d=means2d, conics=conics, depths=z, radii=radii, extents=extents)
