"""Open-vocabulary 3D localization on a language-embedded splat: "where is X?" -> a map-frame point.

:class:`LanguageMap` holds a frozen copy of the field and a per-Gaussian cache, built by
:meth:`LanguageMap.refresh` (call it again as training goes on):
- the field's embedding at every Gaussian mean at ``cache_scales`` scales picked evenly from the
  scale search linspace(0, ``max_query_scale``, ``query_scales``) (robot.yaml ``language``), stored
  as coefficients in a rank-``rank`` basis of the embedding space (exact when dim <= rank), and
  the exact max over the canonical negatives of phi . c_i (:mod:`mapping.language.relevancy`);
- each Gaussian's ``neighbours`` nearest Gaussians (k-d tree).

A query embeds the text, computes LERF relevancy at every Gaussian and cached scale (one small
matrix product), picks the scale whose best neighbour-smoothed relevancy is highest, smooths
relevancy over each Gaussian's neighbours (a lone floater is averaged with the empty space around
it and cannot win), and returns up to ``top_k`` peaks at least ``candidate_radius_m`` apart. Each
candidate is refined with the exact field at all ``query_scales`` scales over its
``refine_neighbours`` nearest Gaussians; its score is the best mean relevancy there. The query is
NOT_FOUND (``found`` False) when the best score is under robot.yaml ``language.found_threshold``.
"""

from __future__ import annotations

import copy
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import torch
from scipy.spatial import cKDTree

from mapping.language.encoders.base import Encoder
from mapping.language.field import LanguageField
from mapping.language.relevancy import relevancy_from_dots
from mapping.language.trainer import in_view
from mapping.splat.rasterize import rasterize

_CHUNK = 8192  # Gaussians per chunk while building the cache (x S scales x D floats)


@dataclass(frozen=True)
class QueryConfig:
    """Localization settings (robot-independent)."""

    cache_scales: int = 3  # the scale pick only; candidates are refined at every query scale
    rank: int = 64
    neighbours: int = 16
    candidate_radius_m: float = 0.3
    refine_neighbours: int = 64
    scale_candidates: int = 256  # per cached scale, smoothed at the top raw Gaussians to pick the scale
    scale_subsample: int = 8  # the scale is picked on every this-many-th Gaussian
    max_per_tile: int = 128  # heatmap rasterization
    text_cache: int = 64
    extent_radius_m: float = 1.5  # extent_center: how far from the point the object may reach
    extent_ratio: float = 0.8  # extent_center: members' smoothed relevancy, relative to the point's

    def __post_init__(self) -> None:
        for name in (
            "cache_scales",
            "rank",
            "neighbours",
            "refine_neighbours",
            "scale_candidates",
            "scale_subsample",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"QueryConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.candidate_radius_m <= 0:
            raise ValueError(
                f"QueryConfig.candidate_radius_m must be positive, got {self.candidate_radius_m}"
            )
        if self.extent_radius_m <= 0 or not 0 < self.extent_ratio <= 1:
            raise ValueError(
                "QueryConfig.extent_radius_m must be positive and extent_ratio in (0, 1], got "
                f"{self.extent_radius_m} and {self.extent_ratio}"
            )


@dataclass
class Candidate:
    """A localized peak: point (3,) map frame (the peak Gaussian's mean), score (mean relevancy of its
    neighbourhood at the best scale), scale (metres), n_gaussians (Gaussians within
    candidate_radius_m whose relevancy reaches found_threshold). source: "field" (this module) or
    "crops" (:mod:`mapping.language.crop_evidence`: then views = the keyframes that support it)."""

    point: np.ndarray
    score: float
    scale: float
    n_gaussians: int
    source: str = "field"
    views: int = 0


@dataclass
class QueryResult:
    """Answer to one query. point is the best candidate's point, None when not found; relevancy (N,)
    float32 per Gaussian at the chosen cached scale; latency_ms measured inside :meth:`LanguageMap.query`."""

    query: str
    found: bool
    point: np.ndarray | None
    score: float
    scale: float
    candidates: list[Candidate] = field(default_factory=list)
    relevancy: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    latency_ms: float = 0.0

    def to_json(self) -> dict:
        """The CLI's JSON: found, point, score, scale, candidates, latency_ms (no per-Gaussian array)."""
        return {
            "query": self.query,
            "found": self.found,
            "point": None if self.point is None else [float(x) for x in self.point],
            "score": self.score,
            "scale": self.scale,
            "candidates": [
                {
                    "point": [float(x) for x in c.point],
                    "score": c.score,
                    "scale": c.scale,
                    "n_gaussians": c.n_gaussians,
                    "source": c.source,
                    "views": c.views,
                }
                for c in self.candidates
            ],  # fmt: skip
            "latency_ms": self.latency_ms,
        }


class LanguageMap:
    """Queries over a splat snapshot (has means (N, 3), scales (N, 3), quats (N, 4), opacities (N,))
    and a trained field; ``lang`` is robot.yaml's ``language`` section."""

    def __init__(
        self, snapshot, field_: LanguageField, encoder: Encoder, lang, config: QueryConfig | None = None
    ) -> None:
        if field_.dim != encoder.dim:
            raise ValueError(f"field dim {field_.dim} != encoder {encoder.name!r} dim {encoder.dim}")
        self.encoder, self.lang = encoder, lang
        self.config = config or QueryConfig()
        self.query_scales = np.linspace(0.0, lang.max_query_scale, lang.query_scales)
        pick = np.unique(
            np.round(np.linspace(0, lang.query_scales - 1, self.config.cache_scales)).astype(int)
        )
        self.cached_scales = self.query_scales[pick]
        self.negatives = torch.from_numpy(np.asarray(encoder.encode_text(list(lang.negatives)), np.float32))
        self._texts: OrderedDict[str, torch.Tensor] = OrderedDict()
        self.refresh(snapshot, field_)

    def __len__(self) -> int:
        return self.means.shape[0]

    # Cache -----------------------------------------------------------------------------------------
    @torch.inference_mode()
    def refresh(self, snapshot, field_: LanguageField) -> None:
        """Rebuild the per-Gaussian cache from a new snapshot and field (copied: training may go on)."""
        fld = copy.deepcopy(field_).eval()
        means = torch.as_tensor(np.asarray(snapshot.means), dtype=torch.float32)
        n, d, c = means.shape[0], fld.dim, self.config
        if n == 0:
            raise ValueError("the snapshot has no Gaussians")
        s_count = len(self.cached_scales)
        scales = torch.as_tensor(self.cached_scales, dtype=torch.float32)
        energy = 1.0  # share of the cached embeddings' energy the basis keeps (1: exact)
        if d <= c.rank:
            basis = torch.eye(d)
        else:  # principal directions of the cached embeddings, from a sample of Gaussians
            sample = means[torch.from_numpy(np.random.default_rng(0).choice(n, min(n, 8192), replace=False))]
            rows = fld.decode_scales(fld.encode(sample), scales).reshape(-1, d)
            vals, vecs = torch.linalg.eigh(rows.T @ rows)
            basis = vecs[:, -c.rank :].T.contiguous()  # (rank, D)
            energy = float(vals[-c.rank :].sum() / vals.sum())
        coeffs = torch.empty(s_count, n, basis.shape[0])
        neg_max = torch.empty(s_count, n)
        proj = torch.cat([basis, self.negatives]).T.contiguous()  # (D, rank + K): one product for both
        for lo in range(0, n, _CHUNK):
            e = fld.decode_scales(fld.encode(means[lo : lo + _CHUNK]), scales)  # (S, chunk, D)
            dots = e @ proj
            coeffs[:, lo : lo + _CHUNK] = dots[..., : basis.shape[0]]
            neg_max[:, lo : lo + _CHUNK] = dots[..., basis.shape[0] :].max(dim=-1).values
        k = min(c.neighbours + 1, n)
        tree = cKDTree(means.numpy())
        _, nbrs = tree.query(means.numpy(), k=k, workers=-1)
        self.field, self.tree, self.basis, self.cache_energy = fld, tree, basis, energy
        self.coeffs, self.neg_max = coeffs, neg_max
        self.sub_idx = torch.arange(0, n, c.scale_subsample)
        self.coeffs_sub = coeffs[:, self.sub_idx].contiguous()
        self.neg_max_sub = neg_max[:, self.sub_idx].contiguous()
        self.nbrs = torch.from_numpy(np.asarray(nbrs, np.int64).reshape(n, k))
        # Neighbour mean as a sparse (N, N) row-stochastic matrix: one CSR product per query, several
        # times faster than gathering the (N, k + 1) neighbour relevancies.
        self.smoother = scipy.sparse.csr_matrix(
            (np.full(n * k, 1.0 / k, np.float32), self.nbrs.numpy().reshape(-1), np.arange(0, n * k + 1, k)),
            shape=(n, n),
        )
        self.means = means
        self.scales = torch.as_tensor(np.asarray(snapshot.scales), dtype=torch.float32)
        self.quats = torch.as_tensor(np.asarray(snapshot.quats), dtype=torch.float32)
        self.opacities = torch.as_tensor(np.asarray(snapshot.opacities), dtype=torch.float32)

    # Queries ---------------------------------------------------------------------------------------
    def _text(self, text: str) -> torch.Tensor:
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"query must be a non-empty string, got {text!r}")
        if text not in self._texts:
            self._texts[text] = torch.from_numpy(np.asarray(self.encoder.encode_text([text])[0], np.float32))
            while len(self._texts) > self.config.text_cache:
                self._texts.popitem(last=False)
        self._texts.move_to_end(text)
        return self._texts[text]

    @torch.no_grad()
    def _cached_relevancy(self, text: str) -> tuple[torch.Tensor, int]:
        """(relevancy (N,) at the chosen cached scale, that scale's index).

        The scale is chosen on a fixed 1-in-``scale_subsample`` subset of the Gaussians (its best raw
        relevancies, smoothed over their full neighbourhoods), so only the chosen scale is evaluated
        at every Gaussian: the query reads the cache about 1 + S / subsample times instead of S times.
        """
        qb = self.basis @ self._text(text)
        rel_sub = relevancy_from_dots(self.coeffs_sub @ qb, self.neg_max_sub)  # (S, N / subsample)
        m = min(self.config.scale_candidates, rel_sub.shape[1])
        best = []
        for s in range(rel_sub.shape[0]):
            nb = self.nbrs[self.sub_idx[torch.topk(rel_sub[s], m).indices]].reshape(-1)  # (m * (k + 1),)
            dots = self.coeffs[s].index_select(0, nb) @ qb  # index_select: a fast row gather
            rel_nb = relevancy_from_dots(dots, self.neg_max[s].index_select(0, nb)).reshape(m, -1)
            best.append(rel_nb.mean(dim=1).max())
        si = int(torch.stack(best).argmax())
        return relevancy_from_dots(self.coeffs[si] @ qb, self.neg_max[si]), si

    @torch.no_grad()
    def _refine(self, peaks: list[int], q: torch.Tensor) -> list[tuple[float, float]]:
        """(score, scale) per peak: the best mean exact relevancy over the peak's ``refine_neighbours``
        nearest Gaussians, over all query scales (one batched field evaluation)."""
        k = min(self.config.refine_neighbours, len(self))
        _, idx = self.tree.query(self.means[peaks].numpy(), k=k)
        idx = torch.as_tensor(np.asarray(idx, np.int64).reshape(len(peaks), k))
        feats = self.field.encode(self.means[idx.reshape(-1)])  # (P * k, F)
        n_s = len(self.query_scales)
        e = self.field.decode_scales(feats, torch.as_tensor(self.query_scales, dtype=feats.dtype))
        dots = e @ torch.cat([q[None], self.negatives]).T  # (S, P * k, 1 + K)
        rel = relevancy_from_dots(dots[..., 0], dots[..., 1:].max(dim=-1).values)
        mean = rel.reshape(n_s, len(peaks), k).mean(dim=2)  # (S, P)
        best = mean.argmax(dim=0)
        return [(float(mean[b, i]), float(self.query_scales[b])) for i, b in enumerate(best.tolist())]

    @torch.no_grad()
    def query(self, text: str, *, top_k: int = 5) -> QueryResult:
        """Localize ``text``: see the module docstring. ``top_k`` >= 1 distinct candidates at most."""
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        t0 = time.perf_counter()
        rel, _ = self._cached_relevancy(text)
        smooth = torch.from_numpy(self.smoother @ rel.numpy())
        order = torch.topk(smooth, min(len(self), 4096)).indices
        pts = self.means[order]
        r2 = self.config.candidate_radius_m**2
        taken: list[int] = []
        suppressed = torch.zeros(order.numel(), dtype=torch.bool)
        for i in range(order.numel()):  # greedy non-maximum suppression over the smoothed peaks
            if suppressed[i]:
                continue
            taken.append(i)
            if len(taken) == top_k:
                break
            suppressed |= ((pts - pts[i]) ** 2).sum(dim=1) < r2
        peaks = [int(order[i]) for i in taken]
        cands = []
        for peak, (score, scale) in zip(peaks, self._refine(peaks, self._text(text)), strict=True):
            near = self.tree.query_ball_point(self.means[peak].numpy(), self.config.candidate_radius_m)
            n_rel = int((rel[torch.as_tensor(near, dtype=torch.long)] >= self.lang.found_threshold).sum())
            cands.append(Candidate(self.means[peak].numpy().astype(np.float64), score, scale, n_rel))
        cands.sort(key=lambda cd: cd.score, reverse=True)
        best = cands[0]
        found = best.score >= self.lang.found_threshold
        return QueryResult(
            query=text,
            found=found,
            point=best.point if found else None,
            score=best.score,
            scale=best.scale,
            candidates=cands,
            relevancy=rel.numpy().astype(np.float32),
            latency_ms=(time.perf_counter() - t0) * 1000.0,
        )

    @torch.no_grad()
    def extent_center(self, text: str, point: np.ndarray) -> np.ndarray:
        """(3,) map frame: the middle of the object ``text`` found at ``point`` (3,), where a query's
        point is one peak on it (one end of a 1.8 m whiteboard: facing it from 0.4 m left the robot
        35 degrees off the board's centre). The object is the Gaussians within ``extent_radius_m``
        whose neighbour-smoothed relevancy reaches the found threshold and ``extent_ratio`` times the
        best within ``candidate_radius_m`` of the point, connected to that best one through
        neighbours that qualify too (a white mug beside a blue one stays apart: the counter between
        them does not qualify); their mean. ``point`` itself when none qualifies there."""
        p = np.asarray(point, np.float64).reshape(3)
        rel, _ = self._cached_relevancy(text)
        smooth = self.smoother @ rel.numpy()
        near = np.sort(np.asarray(self.tree.query_ball_point(p, self.config.extent_radius_m), np.int64))
        if near.size == 0:
            return p
        d = np.linalg.norm(self.means[near].numpy() - p, axis=1)
        close = near[d <= self.config.candidate_radius_m]
        if close.size == 0:
            return p
        seed = int(close[np.argmax(smooth[close])])
        level = max(self.lang.found_threshold, self.config.extent_ratio * float(smooth[seed]))
        if smooth[seed] < level:
            return p
        members = near[smooth[near] >= level]
        graph = self.smoother[members][:, members]
        _, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
        obj = members[labels == labels[np.searchsorted(members, seed)]]
        return self.means[obj].numpy().astype(np.float64).mean(axis=0)

    @torch.no_grad()
    def heatmap(
        self, text: str, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int
    ) -> np.ndarray:
        """(height, width) float32 relevancy in [0, 1] seen from camera-to-world T_world_cam (4, 4) with
        intrinsics K (3, 3): the per-Gaussian relevancy composited like colour (background 0)."""
        T = np.asarray(T_world_cam, np.float64)
        if T.shape != (4, 4) or np.asarray(K).shape != (3, 3):
            raise ValueError(
                f"T_world_cam must be (4, 4) and K (3, 3), got {T.shape} and {np.asarray(K).shape}"
            )
        rel, _ = self._cached_relevancy(text)
        viewmat = torch.from_numpy(np.linalg.inv(T)).float()
        Kt = torch.as_tensor(np.asarray(K), dtype=torch.float32)
        sub = in_view(self.means, self.scales, viewmat, Kt, width, height)
        if sub.numel() == 0:
            return np.zeros((height, width), np.float32)
        out = rasterize(
            self.means[sub], self.quats[sub], self.scales[sub], self.opacities[sub], rel[sub, None], viewmat,
            Kt, width, height, max_per_tile=self.config.max_per_tile,
        )  # fmt: skip
        return out.features[..., 0].clamp(0.0, 1.0).numpy().astype(np.float32)
