"""Tile rasterizer (mapping.splat) against the dense reference, analytic cases and gsplat (GPU)."""

from __future__ import annotations

import math

import pytest
import torch

from mapping.splat import native, rasterize
from mapping.splat.blend import blend_tiles
from mapping.splat.rasterize import pixel_weights
from mapping.splat.reference import rasterize_dense

W, H = 64, 48
F64 = torch.float64


def intrinsics(dtype=F64) -> torch.Tensor:
    return torch.tensor([[55.0, 0, 31.0], [0, 52.0, 25.0], [0, 0, 1]], dtype=dtype)


def look_at(eye, target, dtype=F64) -> torch.Tensor:
    """World-to-camera (OpenCV optical: x right, y down, z forward) with world z up."""
    eye, target = torch.tensor(eye, dtype=dtype), torch.tensor(target, dtype=dtype)
    fwd = torch.nn.functional.normalize(target - eye, dim=0)
    right = torch.nn.functional.normalize(
        torch.linalg.cross(fwd, torch.tensor([0.0, 0, 1], dtype=dtype)), dim=0
    )
    down = torch.linalg.cross(fwd, right)
    R = torch.stack([right, down, fwd])
    V = torch.eye(4, dtype=dtype)
    V[:3, :3], V[:3, 3] = R, -R @ eye
    return V


# Cameras around a scene centred at the origin; the first sits inside the cloud so that many
# Gaussians are behind it or straddle the near plane, the others see parts of it off-screen.
POSES = [
    ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    ((-3.0, 0.5, 0.8), (0.0, 0.0, 0.0)),
    ((1.0, -2.5, 1.5), (0.5, 0.5, 0.0)),
]


def random_scene(n: int, c: int, seed: int = 0, dtype=F64) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g, dtype=dtype) - 0.5) * torch.tensor([3.0, 3.0, 1.5], dtype=dtype)
    quats = torch.randn(n, 4, generator=g, dtype=dtype)
    scales = torch.rand(n, 3, generator=g, dtype=dtype) * 0.15 + 0.01
    opacities = torch.rand(n, generator=g, dtype=dtype) * 0.98 + 0.01
    features = torch.rand(n, c, generator=g, dtype=dtype)
    return [t.requires_grad_() for t in (means, quats, scales, opacities, features)]


def weighted_loss(images, weights) -> torch.Tensor:
    return sum((img * w).sum() for img, w in zip(images, weights, strict=True))


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("c", [3, 16])
def test_matches_dense_reference_images_and_gradients(pose, c):
    params = random_scene(200, c, seed=c)
    V, K = look_at(*pose), intrinsics()
    bg = torch.linspace(0.1, 0.9, c, dtype=F64)
    out = rasterize(*params, V, K, W, H, background=bg, max_per_tile=200)
    ref = rasterize_dense(*params, V, K, W, H, background=bg)
    assert out.meta.overflow_pairs == 0
    assert out.meta.visible > 0
    if pose == POSES[0]:  # inside the cloud: those behind the near plane or off-screen are culled
        assert out.meta.visible < 150
    assert ref[2].max() > 0.5  # the scene really covers pixels
    mine = (out.features, out.depth, out.alpha)
    assert out.features.shape == (H, W, c) and out.depth.shape == (H, W) and out.alpha.shape == (H, W)
    for a, b in zip(mine, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)

    g = torch.Generator().manual_seed(1)
    weights = [torch.randn(r.shape, generator=g, dtype=F64) for r in ref]
    grads = torch.autograd.grad(weighted_loss(mine, weights), params)
    grads_ref = torch.autograd.grad(weighted_loss(ref, weights), params)
    for name, a, b in zip(
        ("means", "quats", "scales", "opacities", "features"), grads, grads_ref, strict=True
    ):
        assert b.abs().max() > 0, name
        torch.testing.assert_close(a, b, rtol=1e-7, atol=1e-9, msg=lambda m, name=name: f"{name}: {m}")


def test_float32_close_to_float64_reference():
    params = random_scene(200, 3, seed=5)
    V, K = look_at(*POSES[1]), intrinsics()
    ref = rasterize_dense(*params, V, K, W, H)
    p32 = [p.detach().float() for p in params]
    out = rasterize(*p32, V.float(), K.float(), W, H, max_per_tile=200)
    for a, b in zip((out.features, out.alpha), (ref[0], ref[2]), strict=True):
        assert (a.double() - b).abs().mean() < 1e-5
        assert (a.double() - b).abs().max() < 1e-2  # an alpha right at 1/255 may flip in float32


def flat_splats(alpha: torch.Tensor) -> list[torch.Tensor]:
    """blend_tiles inputs whose Gaussians have alpha = opacity at every pixel (zero conic)."""
    t, p, m = 1, 1, alpha.numel()
    return [torch.zeros(t, p, 2, dtype=F64), torch.zeros(t, m, 2, dtype=F64), torch.zeros(t, m, 3, dtype=F64),
            alpha.reshape(t, m)]  # fmt: skip


def test_blend_gradcheck_float64():
    g = torch.Generator().manual_seed(0)
    t, p, m = 2, 6, 5
    pix = torch.rand(t, p, 2, generator=g, dtype=F64) * 4
    uv = torch.rand(t, m, 2, generator=g, dtype=F64) * 4
    conics = torch.tensor([0.6, 0.1, 0.4], dtype=F64).repeat(t, m, 1)
    conics = conics + 0.1 * torch.rand(t, m, 3, generator=g, dtype=F64)
    opacities = torch.rand(t, m, generator=g, dtype=F64) * 0.7 + 0.2
    opacities[0, 1] = 1.4  # clamped to 0.99 near its centre: no gradient through the clamp there
    opacities[1, 3] = 0.001  # below 1/255 everywhere: skipped
    values = torch.randn(t, m, 3, generator=g, dtype=F64)
    inputs = [x.requires_grad_() for x in (uv, conics, opacities, values)]
    assert torch.autograd.gradcheck(lambda *x: blend_tiles(pix, *x), inputs)


def test_blend_rules_termination_clamp_skip():
    values = torch.arange(5, dtype=F64).reshape(1, 5, 1)
    out, t_final = blend_tiles(*flat_splats(torch.tensor([1.5, 1.0, 1.0, 1.0, 0.5], dtype=F64)), values)
    # 0.99*0 + 0.01*0.99*1; the third Gaussian would take T to 1e-6 < 1e-4, so compositing stops.
    assert out.item() == pytest.approx(0.0099)
    assert t_final.item() == pytest.approx(1e-4)
    skip = blend_tiles(*flat_splats(torch.tensor([0.003], dtype=F64)), torch.ones(1, 1, 1, dtype=F64))
    assert skip[0].item() == 0.0 and skip[1].item() == 1.0
    with pytest.raises(ValueError, match="conics"):
        blend_tiles(
            *flat_splats(torch.ones(2, dtype=F64))[:2], torch.zeros(1, 3, 3), torch.ones(1, 2), values
        )


needs_native = pytest.mark.skipif(
    not native.available(), reason=f"native blend kernel not built: {native.unavailable_reason()}"
)


@needs_native
def test_native_blend_kernel_matches_torch_kernel():
    """Same outputs and gradients, including clamped, skipped, terminated and padded slots."""
    g = torch.Generator().manual_seed(3)
    t, p, m, c = 5, 40, 60, 4
    pix = torch.rand(t, p, 2, generator=g) * 8
    uv = torch.rand(t, m, 2, generator=g) * 10 - 1
    r = torch.rand(t, m, 3, generator=g)
    conics = torch.stack([0.05 + r[..., 0], 0.05 * (r[..., 1] - 0.5), 0.05 + r[..., 2]], -1)
    opacities = torch.rand(t, m, generator=g) * 0.9 + 0.05
    opacities[:, :3] = 1.5  # clamped to 0.99 near their centres
    opacities[:, 3] = 0.002  # always below 1/255: skipped
    opacities[:, -7:] = 0.0  # padding
    values = torch.rand(t, m, c, generator=g)
    results = {}
    for kernel in ("torch", "native"):
        inputs = [x.clone().requires_grad_() for x in (uv, conics, opacities, values)]
        out, t_final = blend_tiles(pix, *inputs, kernel=kernel)
        loss = (out * torch.linspace(-1, 2, c)).sum() + (out[..., 0] ** 2).sum() + 1.7 * t_final.sum()
        results[kernel] = (out, t_final, *torch.autograd.grad(loss, inputs))
    assert results["torch"][1].min() < 1e-3  # some pixels terminate early
    names = ("out", "T", "uv", "conics", "opacities", "values")
    for name, a, b in zip(names, *results.values(), strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=2e-5, msg=lambda msg, n=name: f"{n}: {msg}")


@needs_native
def test_rasterize_native_and_torch_kernels_agree_float32():
    params = [p.detach().float().requires_grad_() for p in random_scene(300, 3, seed=7)]
    V, K = look_at(*POSES[1], dtype=torch.float32), intrinsics(torch.float32)
    grads = {}
    for kernel in ("torch", "native"):
        out = rasterize(*params, V, K, W, H, max_per_tile=300, blend_kernel=kernel)
        images = (out.features, out.depth, out.alpha)
        grads[kernel] = (*images, *torch.autograd.grad(sum(img.sum() for img in images), params))
    for a, b in zip(*grads.values(), strict=True):
        torch.testing.assert_close(b, a, rtol=1e-3, atol=1e-4)
    with pytest.raises(ValueError, match="blend kernel"):
        rasterize(*params, V, K, W, H, blend_kernel="cuda")
    with pytest.raises(ValueError, match="float32"):
        rasterize(*[p.double() for p in params], V.double(), K.double(), W, H, blend_kernel="native")


def test_single_gaussian_peak_and_profile():
    z, s, op = 2.0, 0.04, 0.8
    K = torch.tensor([[50.0, 0, 20.5], [0, 50.0, 10.5], [0, 0, 1]], dtype=F64)  # centre on pixel (20, 10)
    params = [
        torch.tensor([[0.0, 0.0, z]], dtype=F64),
        torch.tensor([[1.0, 0, 0, 0]], dtype=F64),
        torch.full((1, 3), s, dtype=F64),
        torch.tensor([op], dtype=F64),
        torch.tensor([[0.2, 0.5, 1.0]], dtype=F64),
    ]
    out = rasterize(*[p.requires_grad_() for p in params], torch.eye(4, dtype=F64), K, 40, 24)
    peak = out.alpha.argmax()
    assert divmod(int(peak), 40) == (10, 20)
    assert out.alpha[10, 20].item() == pytest.approx(op)
    torch.testing.assert_close(out.features[10, 20], op * params[4][0])
    assert out.depth[10, 20].item() == pytest.approx(z)
    var = (50.0 * s / z) ** 2 + 0.3  # EWA variance in px^2 plus the 3DGS low-pass
    assert out.alpha[10, 22].item() == pytest.approx(op * math.exp(-0.5 * 4 / var))
    assert out.alpha[13, 20].item() == pytest.approx(op * math.exp(-0.5 * 9 / var))
    out.alpha.sum().backward()
    assert out.meta.means2d.grad is not None and out.meta.means2d.grad.shape == (1, 2)
    assert out.meta.radii[0] > 0 and out.meta.visible == 1


def test_empty_scene_and_nothing_visible_keep_gradients_finite():
    bg = torch.tensor([0.2, 0.4, 0.6], dtype=F64)
    for n in (0, 5):
        params = random_scene(n, 3)
        with torch.no_grad():
            params[0][:, 2] = -5.0  # all behind the camera (looking along +z from the origin)
        out = rasterize(*params, torch.eye(4, dtype=F64), intrinsics(), W, H, background=bg)
        assert out.meta.visible == 0
        torch.testing.assert_close(out.features, bg.expand(H, W, 3))
        assert out.alpha.abs().max() == 0 and out.depth.abs().max() == 0
        # The output stays in the graph, so a training step on an empty view just gets zero grads.
        grads = torch.autograd.grad(out.features.sum() + out.depth.sum(), params)
        for grad, p in zip(grads, params, strict=True):
            assert grad.shape == p.shape and (grad == 0).all()


def test_overflow_keeps_nearest_and_is_counted():
    n = 30  # identical-footprint Gaussians stacked in depth; all land in the same tile(s)
    params = random_scene(n, 3)
    with torch.no_grad():
        params[0][:] = torch.stack([torch.zeros(n), torch.zeros(n), torch.linspace(2.0, 4.0, n)], 1).double()
        params[2][:] = 0.01
        params[3][:] = 0.05  # faint, so the far ones matter without the cap
    V, K = torch.eye(4, dtype=F64), intrinsics()
    capped = rasterize(*params, V, K, W, H, max_per_tile=10)
    assert capped.meta.overflow_pairs > 0 and capped.meta.overflow_tiles > 0
    near_only = [p.detach()[:10] for p in params]  # linspace order = depth order
    ref = rasterize_dense(*near_only, V, K, W, H)
    torch.testing.assert_close(capped.features, ref[0])
    full = rasterize(*params, V, K, W, H, max_per_tile=64)
    assert full.meta.overflow_pairs == 0 and full.alpha.max() > capped.alpha.max()


def test_an_elongated_splat_is_binned_by_its_box_not_its_circle():
    """A thin horizontal splat (20 x 1 px std-dev) spans one tile row, not the rows its circle would:
    every tile that holds it is touched by its alpha >= 1/255 box, and the image equals the dense rule."""
    from mapping.splat.projection import project_gaussians
    from mapping.splat.rasterize import _bin_tiles

    K = intrinsics()
    z = 2.0
    params = [
        torch.tensor([[0.0, 0.0, z]], dtype=F64),  # projects to (31, 25): tile row 1 of 3 (16 px)
        torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=F64),
        torch.tensor([[20.0 * z / 55.0, 1.0 * z / 52.0, 0.01]], dtype=F64),
        torch.tensor([0.9], dtype=F64),
        torch.tensor([[0.2, 0.5, 1.0]], dtype=F64),
    ]
    V = torch.eye(4, dtype=F64)
    proj = project_gaussians(*params[:4], V, K, W, H)
    assert proj.radii[0] >= 60 and proj.extents[0, 1] < 5, (proj.radii, proj.extents)
    index, _, _ = _bin_tiles(proj, 4, 3, 16, 64)
    rows = sorted({t // 4 for t in range(12) if (index[t] == 0).any()})
    assert rows == [1], f"binned into tile rows {rows}"
    out = rasterize(*params, V, K, W, H)
    ref = rasterize_dense(*[p.detach() for p in params], V, K, W, H)
    torch.testing.assert_close(out.features, ref[0])
    torch.testing.assert_close(out.alpha, ref[2])


@pytest.mark.parametrize("pose", POSES)
def test_frustum_candidates_keep_every_gaussian_the_projection_keeps(pose):
    """The cheap pre-projection bound is conservative (every Gaussian with a radius > 0 is a candidate,
    including large ones just off the image edge) and still culls most of a scene around the camera."""
    from mapping.splat.projection import frustum_candidates, project_gaussians

    params = [p.detach() for p in random_scene(4000, 3, seed=11)]
    with torch.no_grad():
        params[2][:500] *= 8.0  # some large splats, whose footprint reaches in from off-screen
        params[0][:] *= 3.0  # a cloud larger than the view
    V, K = look_at(*pose), intrinsics()
    proj = project_gaussians(*params[:4], V, K, W, H)
    ids = frustum_candidates(params[0], params[2], params[3], V, K, W, H)
    visible = set(torch.nonzero(proj.radii > 0).squeeze(1).tolist())
    assert visible <= set(ids.tolist())
    assert len(ids) < 0.6 * len(params[0]) and len(visible) > 50


def test_bad_inputs_name_the_problem():
    params = random_scene(4, 3)
    V, K = torch.eye(4, dtype=F64), intrinsics()
    with pytest.raises(ValueError, match="quats"):
        rasterize(params[0], params[1][:, :3], *params[2:], V, K, W, H)
    with pytest.raises(ValueError, match="background"):
        rasterize(*params, V, K, W, H, background=torch.zeros(4, dtype=F64))
    with pytest.raises(ValueError, match="backend"):
        rasterize(*params, V, K, W, H, backend="opengl")
    with pytest.raises(ValueError, match="viewmat"):
        rasterize(*params, V[:3], K, W, H)


@pytest.mark.gpu
def test_matches_gsplat_on_cuda():
    from mapping.splat import gsplat_backend

    if not gsplat_backend.available():
        pytest.skip("needs a CUDA GPU and the gsplat package (pip install gsplat); not present here")
    params = random_scene(2000, 16, dtype=torch.float32)
    V, K = look_at(*POSES[1], dtype=torch.float32), intrinsics(torch.float32)
    dev = torch.device("cuda")
    cuda_params = [p.detach().to(dev).requires_grad_() for p in params]
    theirs = rasterize(*cuda_params, V.to(dev), K.to(dev), W, H, backend="gsplat")
    mine = rasterize(*params, V, K, W, H, backend="torch", max_per_tile=2000)
    assert theirs.meta.backend == "gsplat" and mine.meta.overflow_pairs == 0
    for a, b in zip((theirs.features, theirs.alpha), (mine.features, mine.alpha), strict=True):
        # gsplat bins with a flat 3-sigma radius, we with the exact alpha >= 1/255 extent.
        assert (a.cpu() - b).abs().mean() < 2e-3 and (a.cpu() - b).abs().max() < 5e-2
    weights = [torch.rand(H, W, 16), torch.rand(H, W)]
    weighted_loss((theirs.features, theirs.alpha), [w.to(dev) for w in weights]).backward()
    weighted_loss((mine.features, mine.alpha), weights).backward()
    for p, q in zip(cuda_params, params, strict=True):
        cos = torch.nn.functional.cosine_similarity(p.grad.cpu().flatten(), q.grad.flatten(), dim=0)
        assert cos > 0.99
    assert theirs.meta.means2d.grad is not None


@pytest.mark.parametrize("kernel", ["torch", pytest.param("native", marks=needs_native)])
def test_pixel_weights_composite_to_the_rasterized_image(kernel):
    """Weights at chosen pixels reproduce the render there (capped tiles included); max_per_pixel
    keeps the front-most Gaussians, so truncated weights sum to less than alpha."""
    params = [p.detach().float() for p in random_scene(600, 5, seed=11)]
    means, quats, scales, opac, feats = params
    means[:200, 0] = -6.0  # behind the camera: culled before projection, and first, so ids shift
    V, K = look_at(*POSES[1], dtype=torch.float32), intrinsics(torch.float32)
    full = rasterize(means, quats, scales, opac, feats, V, K, W, H, max_per_tile=64, blend_kernel=kernel)
    assert full.meta.overflow_pairs > 0  # some tiles dropped their farthest Gaussians
    pick = torch.randperm(W * H, generator=torch.Generator().manual_seed(0))[:300]
    u, v = pick % W, pick // W
    pw = pixel_weights(
        means, quats, scales, opac, V, K, W, H, u, v, max_per_tile=64, max_per_pixel=400, blend_kernel=kernel
    )  # fmt: skip
    assert pw.pixel.numel() > 300 and bool((pw.weight > 0).all())
    out = torch.zeros(300, 5).index_add_(0, pw.pixel, pw.weight[:, None] * feats[pw.gaussian])
    torch.testing.assert_close(out, full.features[v, u], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(pw.alpha, full.alpha[v, u], atol=1e-5, rtol=1e-4)
    covered = full.alpha[v, u] > 0.1
    torch.testing.assert_close(pw.depth[covered], full.depth[v, u][covered], atol=1e-4, rtol=1e-4)
    few = pixel_weights(
        means, quats, scales, opac, V, K, W, H, u, v, max_per_tile=64, max_per_pixel=2, blend_kernel=kernel
    )  # fmt: skip
    counts = torch.bincount(few.pixel, minlength=300)
    assert counts.max() == 2 and (counts < torch.bincount(pw.pixel, minlength=300)).any()
    kept = torch.zeros(300).index_add_(0, few.pixel, few.weight)
    assert bool((kept <= few.alpha + 1e-6).all()) and bool((kept < few.alpha - 1e-3).any())
    with pytest.raises(ValueError, match="inside"):
        pixel_weights(means, quats, scales, opac, V, K, W, H, u + W, v)
