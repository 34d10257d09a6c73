"""Hash-grid language field: shapes, sparse gradients, the spatial hash, normalised output."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mapping.language.field import FieldConfig, HashGrid, HashGridConfig, LanguageField


def small_config() -> FieldConfig:
    return FieldConfig(
        grids=(HashGridConfig(4, 4, 16, 12, 2), HashGridConfig(4, 16, 64, 12, 2)), hidden_width=32
    )


def test_default_field_is_the_legs_architecture():
    cfg = FieldConfig()
    assert [g.resolutions()[0] for g in cfg.grids] == [16, 128]
    assert [g.resolutions()[-1] for g in cfg.grids] == [128, 512]
    fld = LanguageField(8, np.zeros(3), np.ones(3), cfg)
    assert fld.feature_dim == 96
    hidden = [m for m in fld.mlp if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in hidden] == [(97, 256), (256, 256), (256, 256), (256, 8)]
    # Every hashed level holds exactly 2^19 rows; coarse levels are dense and smaller.
    g = fld.grids[1]
    assert g.table.shape == (12 * 2**19, 4)


def test_interpolation_is_exact_at_vertices_and_linear_between():
    grid = HashGrid(HashGridConfig(3, 4, 40, 10, 2))
    with torch.no_grad():
        grid.table.normal_()
    res = grid.res.long()
    rng = np.random.default_rng(0)
    for level in range(3):
        r = int(res[level])
        corner = torch.from_numpy(rng.integers(0, r, (50, 3)))
        x = corner.float() / r
        feats = grid(x).reshape(50, 3, 2)[:, level]
        rows = grid.vertex_index(corner[:, None, :].expand(50, 3, 3))[:, level]
        assert torch.allclose(feats, grid.table[rows], atol=1e-5)
        # Midpoint of an edge along x: the mean of its two vertices.
        nxt = corner + torch.tensor([1, 0, 0])
        mid = grid(((corner.float() + nxt.float()) / 2) / r).reshape(50, 3, 2)[:, level]
        rows2 = grid.vertex_index(nxt[:, None, :].expand(50, 3, 3))[:, level]
        assert torch.allclose(mid, 0.5 * (grid.table[rows] + grid.table[rows2]), atol=1e-5)


def test_gradients_are_sparse_and_carry_the_trilinear_weights():
    grid = HashGrid(HashGridConfig(2, 8, 64, 10, 3))
    x = torch.rand(7, 3)
    out = grid(x)
    assert out.shape == (7, 2 * 3)
    out[:, 0].sum().backward()  # feature 0 of level 0 of every point
    g = grid.table.grad
    assert g.is_sparse
    g = g.coalesce().to_dense()
    # The corner weights of each point sum to 1, so the gradient of level 0, feature 0 sums to 7 and
    # touches nothing else.
    assert g[:, 0].sum().item() == pytest.approx(7.0, abs=1e-4)
    assert torch.count_nonzero(g[:, 1:]) == 0
    assert torch.count_nonzero(g[:, 0]) <= 7 * 8


def test_hash_collisions_are_bounded():
    cfg = HashGridConfig(1, 300, 300, 16, 1)  # 301^3 vertices >> 2^16 rows: hashed
    grid = HashGrid(cfg)
    assert not bool(grid.dense[0])
    side = 32  # a 32^3 block of vertices = 32768 vertices into 65536 rows
    ax = torch.arange(side) + 101
    corner = torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 1, 3)
    rows = grid.vertex_index(corner)[:, 0]
    assert int(rows.min()) >= 0 and int(rows.max()) < 2**16
    distinct = torch.unique(rows).numel() / rows.numel()
    # A uniform random hash keeps T (1 - exp(-M / T)) / M = 0.787 of M = T / 2 keys distinct.
    assert distinct > 0.7


def test_field_output_is_normalised_and_checked():
    fld = LanguageField(5, np.array([-1.0, -1, 0]), np.array([1.0, 1, 2]), small_config())
    x = torch.rand(33, 3) * 4 - 2  # some outside the box (clamped)
    out = fld(x, torch.rand(33))
    assert out.shape == (33, 5)
    assert torch.allclose(out.norm(dim=1), torch.ones(33), atol=1e-5)
    assert fld(x, 0.3).shape == (33, 5)
    with pytest.raises(ValueError, match="scales"):
        fld(x, torch.rand(4))
    with pytest.raises(ValueError, match="lo < hi"):
        LanguageField(5, np.zeros(3), np.array([1.0, 0.0, 1.0]))
    # Chunked no-grad encoding equals the direct one.
    with torch.no_grad():
        big = torch.rand(70000, 3)
        a = fld.encode(big)
    b = fld.encode_unit(fld.normalize_points(big[-10:]))
    assert torch.allclose(a[-10:], b.detach(), atol=1e-6)


def test_decode_at_several_scales_equals_decode_per_scale():
    fld = LanguageField(5, np.array([-1.0, -1, 0]), np.array([1.0, 1, 2]), small_config())
    with torch.no_grad():
        for p in fld.mlp.parameters():
            p.normal_(0, 0.5)  # the scale input must matter
        feats = fld.encode(torch.rand(40, 3) * 2 - 1)
        scales = torch.tensor([0.0, 0.4, 1.5])
        multi = fld.decode_scales(feats, scales)
        per = torch.stack([fld.decode(feats, float(s)) for s in scales])
    assert multi.shape == (3, 40, 5)
    torch.testing.assert_close(multi, per, atol=1e-5, rtol=1e-5)
    assert (multi[0] - multi[2]).abs().max() > 1e-3
    with pytest.raises(ValueError, match="scales"):
        fld.decode_scales(feats, torch.tensor(0.3))


def _native_hash_available() -> bool:
    from mapping.language.field import _hash_lib

    return _hash_lib() is not None


@pytest.mark.skipif(not _native_hash_available(), reason="native hash kernel not built (no C compiler)")
def test_native_hash_kernel_matches_torch_corners_and_gradients():
    import mapping.language.field as field_mod

    fld = LanguageField(8, np.zeros(3), np.ones(3))  # the LEGS grids: dense and hashed levels
    x = torch.rand(3000, 3, generator=torch.Generator().manual_seed(2))
    x[:4], x[4:8] = 1.0, 0.0  # the box faces: the last cell must interpolate onto its last vertex
    for grid in fld.grids:
        rows_n, w_n = grid.corners(x, "native")
        rows_t, w_t = grid.corners(x, "torch")
        assert torch.equal(rows_n, rows_t)
        torch.testing.assert_close(w_n, w_t, atol=1e-6, rtol=1e-5)
        assert int(rows_n.max()) < grid.table.shape[0]
    g = torch.randn(3000, fld.feature_dim, generator=torch.Generator().manual_seed(3))
    grads = []
    for native in (True, False):
        fld.zero_grad(set_to_none=True)
        original = field_mod._use_native
        field_mod._use_native = lambda kernel, t, native=native: native
        try:
            (fld.encode(x) * g).sum().backward()
        finally:
            field_mod._use_native = original
        grads.append([grid.table.grad.coalesce() for grid in fld.grids])
    for a, b in zip(*grads, strict=True):
        assert torch.equal(a.indices(), b.indices())
        torch.testing.assert_close(a.values(), b.values(), atol=1e-5, rtol=1e-4)


def test_training_gradients_have_unique_sorted_rows_and_rowadam_matches_sparseadam():
    from mapping.language.optim import RowAdam

    fld = LanguageField(8, np.zeros(3), np.ones(3), small_config())
    x = torch.rand(500, 3, generator=torch.Generator().manual_seed(4))
    fld.encode(x).pow(2).sum().backward()
    rows = fld.grids[0].table.grad._indices()[0]
    assert bool((rows[1:] > rows[:-1]).all())  # what lets RowAdam skip the coalesce sort
    a = torch.nn.Parameter(torch.randn(60, 4))
    b = torch.nn.Parameter(a.detach().clone())
    opt_a, opt_b = RowAdam([a], lr=0.05), torch.optim.SparseAdam([b], lr=0.05)
    gen = torch.Generator().manual_seed(5)
    for _ in range(6):  # duplicate, unsorted indices: RowAdam coalesces them itself
        idx = torch.randint(0, 60, (40,), generator=gen)
        for p, opt in ((a, opt_a), (b, opt_b)):
            opt.zero_grad()
            torch.nn.functional.embedding(idx, p, sparse=True).pow(3).sum().backward()
            opt.step()
    torch.testing.assert_close(a.detach(), b.detach(), atol=1e-6, rtol=1e-5)
    with pytest.raises(ValueError, match="sparse"):
        c = torch.nn.Parameter(torch.zeros(3))
        c.grad = torch.ones(3)
        RowAdam([c]).step()
