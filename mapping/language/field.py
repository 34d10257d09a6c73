"""Scale-conditioned language field F(x, s) = MLP(hashgrid(x), s) (LERF / LEGS).

Two multi-resolution hash grids (instant-NGP, Mueller et al. 2022) encode a map-frame point: by
default 12 levels from resolution 16 to 128 and 12 levels from 128 to 512, 2^19 table entries and 4
features per level, so 96 features per point. A level whose dense vertex grid fits in the table is
indexed densely, else through the instant-NGP spatial hash ``(x * 1) ^ (y * 2654435761) ^
(z * 805459861) mod T``; features are trilinearly interpolated between the 8 cell corners.
An MLP (3 hidden layers of 256, ReLU) maps the 96 features plus the metric scale s (metres, the
physical size of the image crop the target came from) to the encoder's embedding, L2-normalised.

Points are normalised into the field's axis-aligned box (``lo``/``hi``, map frame) and clamped to it.
The tables are trained with sparse gradients (:meth:`LanguageField.sparse_parameters`, for
:class:`~mapping.language.optim.RowAdam`): one step touches only the entries of the points it saw.
Plain PyTorch, so it runs on the CPU or on CUDA tensors alike; on the CPU the corner rows and weights
and the corner sum's backward come from a small C kernel (``hash_kernel.c``) where it builds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mapping.splat import native

# instant-NGP hash primes (the first dimension's prime is 1).
_PRIMES = (1, 2654435761, 805459861)
_ENCODE_CHUNK = 65536  # points per chunk when no gradient is needed (bounds the index memory)


@dataclass(frozen=True)
class HashGridConfig:
    """One multi-resolution hash grid: ``n_levels`` resolutions geometric from ``min_res`` to ``max_res``
    (vertices per box side), a table of 2^``log2_table_size`` entries and ``n_features`` per level."""

    n_levels: int
    min_res: int
    max_res: int
    log2_table_size: int = 19
    n_features: int = 4

    def __post_init__(self) -> None:
        if self.n_levels < 1 or self.min_res < 1 or self.max_res < self.min_res:
            raise ValueError(f"HashGridConfig: need n_levels >= 1 and 1 <= min_res <= max_res, got {self}")
        if not 1 <= self.log2_table_size <= 30 or self.n_features < 1:
            raise ValueError(f"HashGridConfig: log2_table_size in 1..30 and n_features >= 1, got {self}")

    def resolutions(self) -> list[int]:
        if self.n_levels == 1:
            return [self.min_res]
        b = math.exp((math.log(self.max_res) - math.log(self.min_res)) / (self.n_levels - 1))
        return [int(round(self.min_res * b**level)) for level in range(self.n_levels)]


def _default_grids() -> tuple[HashGridConfig, ...]:
    return (HashGridConfig(12, 16, 128), HashGridConfig(12, 128, 512))  # public LEGS code


@dataclass(frozen=True)
class FieldConfig:
    """Field architecture (the public LEGS values by default)."""

    grids: tuple[HashGridConfig, ...] = field(default_factory=_default_grids)
    hidden_width: int = 256
    hidden_layers: int = 3
    init_range: float = 1e-4  # table entries start uniform in +-init_range (instant-NGP)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FieldConfig:
        return cls(
            grids=tuple(HashGridConfig(**g) for g in d["grids"]),
            hidden_width=int(d["hidden_width"]),
            hidden_layers=int(d["hidden_layers"]),
            init_range=float(d["init_range"]),
        )


def distinct_rows(idx: torch.Tensor, n_rows: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Distinct values of idx (...) int in [0, n_rows) -> (rows (R,) int64 ascending, idx remapped to
    positions in rows, same shape). Marks a dense (n_rows,) table instead of sorting: O(n)."""
    flat = idx.reshape(-1).long()
    mark = torch.zeros(n_rows, dtype=torch.bool, device=idx.device)
    mark[flat] = True
    rows = torch.nonzero(mark).squeeze(1)
    where = torch.empty(n_rows, dtype=torch.int64, device=idx.device)
    where[rows] = torch.arange(rows.numel(), device=idx.device)
    return rows, where[flat].reshape(idx.shape)


class HashGrid(nn.Module):
    """Multi-resolution hash encoding of points in the unit cube: (N, 3) in [0, 1] -> (N, L * F)."""

    def __init__(self, config: HashGridConfig, init_range: float = 1e-4) -> None:
        super().__init__()
        self.config = config
        table = 2**config.log2_table_size
        res = config.resolutions()
        dense = [(r + 1) ** 3 <= table for r in res]
        sizes = [(r + 1) ** 3 if d else table for r, d in zip(res, dense, strict=True)]
        # Hashed levels start at multiples of the table size (the dense ones are padded up to it), so a
        # hashed row is offset | hash and the offset can be folded into one term of the xor.
        n_dense = sum(dense)
        dense_rows = int(sum(sizes[:n_dense]))
        if 0 < n_dense < len(res):
            sizes[n_dense - 1] += (-dense_rows) % table
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.register_buffer("res", torch.tensor(res, dtype=torch.float32), persistent=False)
        self.register_buffer("dense", torch.tensor(dense), persistent=False)
        self.register_buffer("offsets", torch.tensor(offsets, dtype=torch.int64), persistent=False)
        self.table_mask = table - 1
        self.table = nn.Parameter(
            torch.empty(int(sum(sizes)), config.n_features).uniform_(-init_range, init_range)
        )

    @property
    def out_dim(self) -> int:
        return self.config.n_levels * self.config.n_features

    def vertex_index(self, corner: torch.Tensor) -> torch.Tensor:
        """Table row of integer vertices ``corner`` (..., L, 3) int64 at each level -> (..., L) int64."""
        r1 = self.res.long() + 1
        dense_idx = corner[..., 0] + corner[..., 1] * r1 + corner[..., 2] * r1 * r1
        h = (corner[..., 0] * _PRIMES[0]) ^ (corner[..., 1] * _PRIMES[1]) ^ (corner[..., 2] * _PRIMES[2])
        return torch.where(self.dense, dense_idx, h & self.table_mask) + self.offsets

    def corners(self, x: torch.Tensor, kernel: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
        """Table rows (N * L, 8) int32 and trilinear weights (N * L, 8) of the cell corners of x (N, 3)
        in [0, 1] at every level (level-major; corner k = 4 dx + 2 dy + dz). ``kernel``: "native"
        (C, float32 CPU), "torch", or "auto" (native when it applies and builds)."""
        x = x.detach()
        if _use_native(kernel, x):
            n, lv = x.shape[0], self.config.n_levels
            idx = torch.empty(n, lv, 8, dtype=torch.int32)
            w = torch.empty(n, lv, 8)
            x, res, dense = x.contiguous(), self.res.contiguous(), self.dense.to(torch.uint8)
            ptrs = [t.data_ptr() for t in (x, res, dense, self.offsets, idx, w)]
            native.run_chunks(_hash_lib().hash_corners, n, [lv, self.table_mask, *ptrs])
            return idx.reshape(-1, 8), w.reshape(-1, 8)
        pos = x[:, None, :] * self.res[None, :, None]  # (N, L, 3)
        # Clamp the cell to res - 1: x = 1 lands on the last vertex (weight 1), never one past it.
        p0 = torch.minimum(torch.floor(pos), (self.res - 1.0)[None, :, None])
        frac = pos - p0
        p0 = p0.long()
        w = [torch.stack([1.0 - frac[..., a], frac[..., a]], dim=-1) for a in range(3)]  # (N, L, 2)
        weights = (w[0][..., :, None, None] * w[1][..., None, :, None]) * w[2][..., None, None, :]
        # Dense levels come first (resolution grows with the level); each group's corner rows are built
        # from per-axis terms (N, L, 2) broadcast into the 8 corners, so the (N, L, 8) tensor costs two
        # passes. Hashed: (a ^ b) & m == (a & m) ^ (b & m), and the level offset (a multiple of the
        # table size) can ride on the first term because the others stay below it.
        n_dense = int(self.dense.sum())
        r1 = self.res.long() + 1
        groups = []
        for lo, hi, dense in ((0, n_dense, True), (n_dense, self.config.n_levels, False)):
            if lo == hi:
                continue
            sl = slice(lo, hi)
            c = p0[:, sl]
            c = torch.stack([c, c + 1], dim=-1)  # (N, Lg, 3, 2)
            if dense:
                strides = torch.stack([torch.ones_like(r1[sl]), r1[sl], r1[sl] ** 2], dim=-1)  # (Lg, 3)
                t = (c * strides[None, :, :, None]).int()
            else:
                primes = torch.tensor(_PRIMES, dtype=torch.int64, device=x.device)
                t = ((c * primes[None, None, :, None]) & self.table_mask).int()
            t0 = t[:, :, 0] + self.offsets[sl].int()[None, :, None]
            t1, t2 = t[:, :, 1], t[:, :, 2]
            if dense:
                idx = (t0[..., :, None, None] + t1[..., None, :, None]) + t2[..., None, None, :]
            else:
                idx = (t0[..., :, None, None] ^ t1[..., None, :, None]) ^ t2[..., None, None, :]
            groups.append(idx.reshape(idx.shape[0], idx.shape[1], 8))
        return torch.cat(groups, dim=1).reshape(-1, 8), weights.reshape(-1, 8)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (N, 3) in [0, 1] -> (N, L * F) trilinearly interpolated features (level-major)."""
        idx, w = self.corners(x)
        if torch.is_grad_enabled() and self.table.requires_grad:
            # Gather each distinct row once (a step's points share ~8x fewer rows than corners), so
            # the sparse gradient has unique, sorted rows (RowAdam then needs no sort) and the corner
            # sum's backward is an index_add into those rows only.
            rows, inv = distinct_rows(idx, self.table.shape[0])
            out = _CornerSum.apply(F.embedding(rows, self.table, sparse=True), inv, w)
        else:  # weighted sum of the 8 corner rows = trilinear interpolation, in one fused gather
            out = F.embedding_bag(idx, self.table, mode="sum", per_sample_weights=w)
        return out.reshape(x.shape[0], -1)


class _CornerSum(torch.autograd.Function):
    """(rows (R, F), idx (M, 8) int64 into rows, w (M, 8)) -> (M, F) = sum_k w[:, k] rows[idx[:, k]].

    Forward is embedding_bag's fused gather; backward a native scatter-add (or an index_add): both
    several times faster than embedding_bag's own dense backward, which sorts the indices first."""

    @staticmethod
    def forward(ctx, rows, idx, w):
        ctx.save_for_backward(idx, w)
        ctx.n_rows = rows.shape[0]
        return F.embedding_bag(idx, rows, mode="sum", per_sample_weights=w)

    @staticmethod
    def backward(ctx, g):
        idx, w = ctx.saved_tensors
        grad = g.new_zeros(ctx.n_rows, g.shape[1])
        if _use_native("auto", g):
            g, idx, w = g.contiguous(), idx.contiguous(), w.contiguous()
            ptrs = [t.data_ptr() for t in (idx, w, g, grad)]
            _hash_lib().hash_corner_grad(0, idx.shape[0], g.shape[1], *ptrs)
            return grad, None, None
        contrib = (w[:, :, None] * g[:, None, :]).reshape(-1, g.shape[1])
        return grad.index_add_(0, idx.reshape(-1), contrib), None, None


_KERNEL = Path(__file__).with_name("hash_kernel.c")


def _hash_lib():
    return native.load_library(_KERNEL, {"hash_corners": (4, 6), "hash_corner_grad": (3, 4)})


def _use_native(kernel: str, x: torch.Tensor) -> bool:
    if kernel not in ("auto", "native", "torch"):
        raise ValueError(f"hash kernel must be 'auto', 'native' or 'torch', got {kernel!r}")
    if kernel == "torch":
        return False
    fits = x.dtype == torch.float32 and x.device.type == "cpu"
    if kernel == "native":
        if not fits:
            raise ValueError("the native hash kernel needs float32 CPU points")
        if _hash_lib() is None:
            raise RuntimeError(f"the native hash kernel could not be built: {native.unavailable_reason()}")
        return True
    return fits and _hash_lib() is not None


class LanguageField(nn.Module):
    """F(x, s): map-frame points (N, 3) and scales (N,) metres -> (N, dim) unit embeddings.

    lo, hi (3,): the map-frame box the hash grids cover (points outside are clamped onto it).
    """

    def __init__(self, dim: int, lo: np.ndarray, hi: np.ndarray, config: FieldConfig | None = None) -> None:
        super().__init__()
        config = config or FieldConfig()
        lo, hi = np.asarray(lo, np.float32), np.asarray(hi, np.float32)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise ValueError(f"field box needs lo < hi, both (3,), got lo={lo} hi={hi}")
        if dim < 1:
            raise ValueError(f"field output dim must be >= 1, got {dim}")
        self.config, self.dim = config, dim
        self.register_buffer("lo", torch.from_numpy(lo))
        self.register_buffer("hi", torch.from_numpy(hi))
        self.grids = nn.ModuleList(HashGrid(g, config.init_range) for g in config.grids)
        layers: list[nn.Module] = []
        width_in = self.feature_dim + 1
        for _ in range(config.hidden_layers):
            layers += [nn.Linear(width_in, config.hidden_width), nn.ReLU()]
            width_in = config.hidden_width
        layers.append(nn.Linear(width_in, dim))
        self.mlp = nn.Sequential(*layers)

    @property
    def feature_dim(self) -> int:
        """Hash features per point (96 with the default grids)."""
        return sum(g.out_dim for g in self.grids)

    def normalize_points(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3) map frame -> (N, 3) in [0, 1] (clamped to the box)."""
        return ((x - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Hash features of map-frame points x (N, 3) -> (N, feature_dim). Chunked without grad."""
        x = self.normalize_points(x.to(self.lo.dtype))
        if torch.is_grad_enabled() or x.shape[0] <= _ENCODE_CHUNK:
            return torch.cat([g(x) for g in self.grids], dim=-1)
        return torch.cat([self.encode_unit(c) for c in x.split(_ENCODE_CHUNK)])

    def encode_unit(self, x: torch.Tensor) -> torch.Tensor:
        """Hash features of points already in the unit cube (N, 3) -> (N, feature_dim)."""
        return torch.cat([g(x) for g in self.grids], dim=-1)

    def decode(self, features: torch.Tensor, scales: torch.Tensor | float) -> torch.Tensor:
        """features (N, feature_dim), scales (N,) or a float (metres) -> (N, dim) L2-normalised."""
        s = torch.as_tensor(scales, dtype=features.dtype, device=features.device)
        s = s.expand(features.shape[0]) if s.dim() == 0 else s
        if s.shape != (features.shape[0],):
            raise ValueError(f"scales must be a float or shape ({features.shape[0]},), got {tuple(s.shape)}")
        return F.normalize(self.mlp(torch.cat([features, s[:, None]], dim=-1)), dim=-1)

    def decode_scales(self, features: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
        """features (N, feature_dim) at each of scales (S,) metres -> (S, N, dim) L2-normalised.

        Same as :meth:`decode` per scale; the first layer's feature part is computed once for all S
        (the scale enters it as one more input, so it only shifts the pre-activation).
        """
        s = torch.as_tensor(scales, dtype=features.dtype, device=features.device)
        if s.dim() != 1:
            raise ValueError(f"scales must be shape (S,), got {tuple(s.shape)}")
        first = self.mlp[0]
        pre = F.linear(features, first.weight[:, :-1], first.bias)  # (N, hidden)
        pre = pre[None] + s[:, None, None] * first.weight[:, -1]  # (S, N, hidden): one batch for all S
        return F.normalize(self.mlp[1:](pre), dim=-1)

    def forward(self, x: torch.Tensor, scales: torch.Tensor | float) -> torch.Tensor:
        return self.decode(self.encode(x), scales)

    def sparse_parameters(self) -> list[nn.Parameter]:
        """The hash tables (sparse gradients with unique rows: train with :class:`RowAdam`)."""
        return [g.table for g in self.grids]

    def dense_parameters(self) -> list[nn.Parameter]:
        """The MLP weights (dense gradients)."""
        return list(self.mlp.parameters())
