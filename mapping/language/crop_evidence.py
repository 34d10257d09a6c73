"""Multi-view crop evidence: localize a query straight from the keyframes' crop embeddings.

The language field is trained to reproduce the crop pyramids' embeddings (LERF supervision); on a
CPU it lags far behind the keyframes a mission adds (a few hundred steps over hundreds of keyframes,
so a small object seen from close by in a new place is learnt minutes later). The pyramids
themselves are ready within a second of each keyframe, so a query also reads them directly:

- each crop of a keyframe's pyramid gets a 3D point: its centre pixel back-projected with the
  nearest depth in a window around it (a quarter of the crop's side: the crop's subject stands in
  front of its background, and a thin bottle is narrower than a median filter, which put it on the
  wall behind), kept in the camera frame so that later pose updates (BA)
  apply when the query transforms it with the keyframe's current ``T_world_cam``;
- a query scores every crop with LERF relevancy against the canonical negatives (their maxima are
  cached per crop), keeps the crops above ``min_relevancy``, and greedily clusters them in 3D
  (``radius_m``); a cluster's score is the mean, over every keyframe with a crop of about the
  cluster's size (0.5-2x its median side) within ``radius_m`` of its point, of that keyframe's best
  such crop relevancy, times min(1, agreeing keyframes / ``min_views``) (agreeing: that best crop
  reaches ``min_relevancy``), so one view alone, however confident, scores at most 1 / ``min_views``
  of a consistent multi-view detection, and views that see the place without recognising it pull
  the score down (a 9 cm salt shaker scored 0.85-0.97 in 18 of the 27 views within 1.45 m of it and
  mostly under 0.3 from farther: 0.36 in all); with ``visible_only`` only the keyframes that
  :func:`sees` the point vote (the views under an object on a top shelf, which is out of their frame,
  do not: measured in docs/language.md, not the default); its point is the relevancy-weighted mean of
  its crops' points (weights relevancy / side^2: smaller crops place it more precisely);
- an object larger than a cluster (a 1.8 m whiteboard) is a chain of clusters of nearly one score:
  clusters scoring within ``extent_ratio`` of a better one and within ``extent_link_m`` of it join
  it, and the joined candidate's point is the score-weighted mean of theirs, the object's middle
  (the best cluster alone lay 0.7 m from the board's centre, so the robot faced an end of it).

:func:`with_crop_evidence` merges these candidates into the field's :class:`QueryResult`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch

from mapping.language.encoders.base import Encoder
from mapping.language.pyramid import PyramidEmbeddings
from mapping.language.query import Candidate, QueryResult
from mapping.language.relevancy import relevancy_from_dots


@dataclass(frozen=True)
class EvidenceConfig:
    """radius_m: crops within this of a cluster's seed support it; min_views: keyframes a detection
    needs for its full score; min_relevancy: crops under this are not evidence; depth_window: side of
    the window (a fraction of the crop's side, at least 3 px) whose nearest valid depth places a crop's
    centre; max_candidates per query; extent_ratio / extent_link_m: a cluster scoring at least
    ``extent_ratio`` times a better one, within ``extent_link_m`` of it or of a cluster joined to it,
    is part of the same object; visible_only: only the keyframes that :func:`sees` a cluster's point
    vote on it (off by default: measured, not adopted; docs/language.md); occlusion_m: a keyframe
    whose depth at a cluster's pixel is this much nearer than the cluster does not see it (see the
    module docstring)."""

    radius_m: float = 0.3
    min_views: int = 3
    min_relevancy: float = 0.5
    depth_window: float = 0.25
    max_candidates: int = 5
    max_crops: int = 4096  # best crops clustered per query
    extent_ratio: float = 0.95
    extent_link_m: float = 0.6
    visible_only: bool = False
    occlusion_m: float = 0.15

    def __post_init__(self) -> None:
        if self.radius_m <= 0 or self.min_views < 1 or self.max_candidates < 1 or self.max_crops < 1:
            raise ValueError(f"invalid EvidenceConfig {self}")
        if not 0 < self.extent_ratio <= 1 or self.extent_link_m < 0:
            raise ValueError(f"EvidenceConfig.extent_ratio must be in (0, 1], extent_link_m >= 0: {self}")
        if self.occlusion_m < 0:
            raise ValueError(f"EvidenceConfig.occlusion_m must be >= 0, got {self.occlusion_m}")
        if not 0 <= self.depth_window <= 1:
            raise ValueError(f"EvidenceConfig.depth_window must be in [0, 1], got {self.depth_window}")


@dataclass
class _Keyframe:
    emb: torch.Tensor  # (n, D) float16, unit rows
    neg_max: torch.Tensor  # (n,) float32, max_i phi . c_i
    points_cam: np.ndarray  # (n, 3) float32, camera frame
    size_m: np.ndarray  # (n,) float32, crop side at its depth
    depth: np.ndarray  # (h/2, w/2) float16 metres (0 = none): what the view sees, for visibility
    K: np.ndarray  # (3, 3) float64, intrinsics of ``depth``


def sees(
    kf: _Keyframe, T_world_cam: np.ndarray, point: np.ndarray, side_m: float, occlusion_m: float
) -> bool:
    """Whether keyframe ``kf`` (pose T_world_cam (4, 4)) sees the world ``point`` (3,) with a crop of
    side ``side_m`` centred on it: in front of the camera, a crop of that side around its projection
    inside the image, and no surface more than ``occlusion_m`` nearer at that pixel (no depth there
    counts as no occluder)."""
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    p = R.T @ (np.asarray(point, np.float64) - t)
    if p[2] <= 1e-3:
        return False
    K = kf.K
    u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
    h, w = kf.depth.shape
    half = min(0.5 * side_m * K[1, 1] / p[2], 0.25 * h)
    if not (half - 0.5 <= u <= w - 0.5 - half and half - 0.5 <= v <= h - 0.5 - half):
        return False
    d = float(kf.depth[min(int(round(v)), h - 1), min(int(round(u)), w - 1)])
    return not (0 < d < p[2] - occlusion_m)


def crop_points(
    pyr: PyramidEmbeddings, depth: np.ndarray, K: np.ndarray, window: float = 0.25
) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:
    """Crops of ``pyr`` with valid depth at their centre: (embeddings (n, D) float32, points (n, 3)
    float32 in the camera frame, crop side (n,) metres). depth (h, w) float32 metres (0 = none) and
    K (3, 3) belong to the keyframe image; the pyramid may be of a larger image of the same view."""
    h, w = depth.shape
    valid = (depth > 0) & np.isfinite(depth)
    far = np.where(valid, depth, np.inf).astype(np.float32)  # invalid pixels are never the nearest
    sx, sy = w / pyr.width, h / pyr.height
    embs, pts, sizes = [], [], []
    for lv, grid in zip(pyr.levels, pyr.grids, strict=True):
        k = max(3, int(round(lv.kernel * sy * window))) | 1  # odd, so the window centres on the pixel
        # The nearest depth in the window; replicated borders (erode's default border is FLT_MAX,
        # which turned windows without valid depth into finite points at 3e38 m).
        d = cv2.erode(far, np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
        uu, vv = np.meshgrid((lv.centers_u + 0.5) * sx - 0.5, (lv.centers_v + 0.5) * sy - 0.5)
        ui = np.clip(np.rint(uu).astype(int), 0, w - 1)
        vi = np.clip(np.rint(vv).astype(int), 0, h - 1)
        z = d[vi, ui]
        inside = (uu >= 0) & (uu <= w - 1) & (vv >= 0) & (vv <= h - 1)
        ok = (z > 0) & np.isfinite(z) & inside
        if not ok.any():
            continue
        z = z[ok]
        pts.append(np.stack([(uu[ok] - K[0, 2]) / K[0, 0] * z, (vv[ok] - K[1, 2]) / K[1, 1] * z, z], axis=1))
        sizes.append(lv.kernel * sy / K[1, 1] * z)
        embs.append(grid.reshape(*lv.shape, -1)[torch.from_numpy(ok)])
    if not embs:
        return torch.zeros(0, pyr.dim), np.zeros((0, 3), np.float32), np.zeros(0, np.float32)
    return torch.cat(embs), np.concatenate(pts).astype(np.float32), np.concatenate(sizes).astype(np.float32)


class CropEvidence:
    """The crop embeddings and 3D points of every added keyframe; :meth:`candidates` answers queries."""

    def __init__(self, encoder: Encoder, negatives: list[str], config: EvidenceConfig | None = None) -> None:
        self.encoder = encoder
        self.config = config or EvidenceConfig()
        self.negatives = torch.from_numpy(np.asarray(encoder.encode_text(list(negatives)), np.float32))
        self._kfs: dict[int, _Keyframe] = {}
        self._texts: dict[str, torch.Tensor] = {}

    def __len__(self) -> int:
        return len(self._kfs)

    def __contains__(self, kf_id: int) -> bool:
        return kf_id in self._kfs

    def add(self, kf_id: int, pyr: PyramidEmbeddings, depth: np.ndarray, K: np.ndarray) -> None:
        """Index keyframe ``kf_id``'s crops (see :func:`crop_points`)."""
        emb, pts, size = crop_points(pyr, depth, K, self.config.depth_window)
        neg_max = (emb @ self.negatives.T).max(dim=1).values if len(emb) else torch.zeros(0)
        # Half resolution is enough to tell a shelf board in front of an object (a quarter of the memory).
        small = np.ascontiguousarray(depth[::2, ::2]).astype(np.float16)
        Ks = np.asarray(K, np.float64).copy()
        Ks[:2] /= 2.0  # [::2] keeps every other pixel: full-resolution pixel 2i is pixel i
        self._kfs[kf_id] = _Keyframe(emb.to(torch.float16), neg_max.float(), pts, size, small, Ks)

    def _text(self, text: str) -> torch.Tensor:
        if text not in self._texts:
            self._texts[text] = torch.from_numpy(np.asarray(self.encoder.encode_text([text])[0], np.float32))
        return self._texts[text]

    @torch.no_grad()
    def candidates(self, text: str, poses: Mapping[int, np.ndarray]) -> list[Candidate]:
        """Up to ``max_candidates`` clusters of crops matching ``text``, best first, as
        :class:`Candidate` (source "crops"; scale = the median crop side, metres; views = supporting
        keyframes). poses: kf id -> T_world_cam (4, 4), the keyframes' current poses (others are
        skipped)."""
        c = self.config
        q = self._text(text)
        rel, pts, size, kf, views = [], [], [], [], []
        for kf_id, e in self._kfs.items():
            T = poses.get(kf_id)
            if T is None or len(e.emb) == 0:
                continue
            T = np.asarray(T, np.float64)
            views.append((e, T))
            rel.append(relevancy_from_dots(e.emb.float() @ q, e.neg_max).numpy())
            pts.append(e.points_cam @ T[:3, :3].T + T[:3, 3])
            size.append(e.size_m)
            kf.append(np.full(len(e.emb), len(kf)))
        if not rel:
            return []
        rel_a, pts_a, size_a, kf_a = map(np.concatenate, (rel, pts, size, kf))
        xs = np.ascontiguousarray(pts_a[:, 0])
        high = np.nonzero(rel_a >= c.min_relevancy)[0]
        high = high[np.argsort(-rel_a[high], kind="stable")][: c.max_crops]
        free = np.ones(len(high), bool)
        hp = pts_a[high]
        out: list[Candidate] = []
        for i in range(len(high)):  # greedy: the best remaining crop seeds a cluster
            if not free[i]:
                continue
            near = free & (np.linalg.norm(hp - hp[i], axis=1) <= c.radius_m)
            free &= ~near
            members = high[near]
            # Smaller crops place the object more precisely (their centres are a stride apart).
            w = rel_a[members].astype(np.float64) / size_a[members].astype(np.float64) ** 2
            point = (pts_a[members] * w[:, None]).sum(axis=0) / w.sum()
            side = float(np.median(size_a[members]))
            # Every keyframe with a crop of about that size looking at that place votes its best crop
            # there: a true object is recognised in most views from close by, a chance match in few.
            # One cheap column test first: a full distance over every crop per cluster cost 4x more.
            slab = np.nonzero(np.abs(xs - point[0]) <= c.radius_m)[0]
            near_pt = np.linalg.norm(pts_a[slab] - point, axis=1) <= c.radius_m
            sized = (size_a[slab] >= 0.5 * side) & (size_a[slab] <= 2.0 * side)
            look = slab[near_pt & sized]
            best = np.zeros(len(rel))
            np.maximum.at(best, kf_a[look], rel_a[look])
            seeing = np.unique(kf_a[look])
            if c.visible_only:
                # Crops near the place in a view where it is out of the frame or behind a shelf
                # board are of something else (an object on a top shelf, recognised from 2-3 m, got
                # 0.0-0.1 votes from the views under it).
                seeing = np.array([k for k in seeing if sees(*views[k], point, side, c.occlusion_m)], int)
            score = float(best[seeing].mean()) if len(seeing) else 0.0
            agree = int((best[seeing] >= c.min_relevancy).sum())
            score *= min(1.0, agree / c.min_views)
            out.append(Candidate(point, score, side, 0, source="crops", views=agree))
            if len(out) >= 3 * c.max_candidates:
                break
        return join_extents(out, c.extent_ratio, c.extent_link_m)[: c.max_candidates]


def join_extents(cands: list[Candidate], ratio: float, link_m: float) -> list[Candidate]:
    """Candidates best first, each joined with the worse ones that continue the same object: those
    scoring at least ``ratio`` times it and within ``link_m`` of it or of one joined to it. A joined
    candidate keeps the best one's score and scale, its point is the score-weighted mean of the
    joined points (an extended object's middle) and its views the most any of them had."""
    rest = sorted(cands, key=lambda cd: cd.score, reverse=True)
    out: list[Candidate] = []
    while rest:
        best, rest = rest[0], rest[1:]
        group = [best]
        grew = True
        while grew:
            pts = np.array([g.point for g in group])
            near = [
                cd
                for cd in rest
                if best.score > 0
                and cd.score >= ratio * best.score
                and np.linalg.norm(pts - cd.point, axis=1).min() <= link_m
            ]
            grew = bool(near)
            group += near
            rest = [cd for cd in rest if all(cd is not n for n in near)]
        if len(group) > 1:
            w = np.array([g.score for g in group])
            point = (np.array([g.point for g in group]) * w[:, None]).sum(axis=0) / w.sum()
            best = replace(best, point=point, views=max(g.views for g in group))
        out.append(best)
    return out


def index_keyframes(evidence: CropEvidence, pyramids, keyframes: Mapping) -> dict[int, np.ndarray]:
    """Add to ``evidence`` every keyframe of ``keyframes`` (id -> object with ``depth_path`` (16-bit mm
    png), ``K``, ``T_world_cam``, like :class:`mapping.splat.trainer.Keyframe`) whose crop pyramid
    ``pyramids.get(id)`` is ready and that is not indexed yet; -> the keyframes' current poses
    (id -> T_world_cam (4, 4))."""
    for kf_id, kf in keyframes.items():
        if kf_id in evidence:
            continue
        pyr = pyramids.get(kf_id)
        if pyr is None:
            continue
        depth_mm = cv2.imread(str(kf.depth_path), cv2.IMREAD_UNCHANGED)
        if depth_mm is None or depth_mm.dtype != np.uint16:
            raise OSError(f"keyframe {kf_id}: unreadable depth image {kf.depth_path}")
        evidence.add(kf_id, pyr, depth_mm.astype(np.float32) / 1000.0, np.asarray(kf.K, np.float64))
    return {kf_id: np.asarray(kf.T_world_cam, np.float64) for kf_id, kf in keyframes.items()}


def with_crop_evidence(
    result: QueryResult, evidence: CropEvidence, poses: Mapping[int, np.ndarray], threshold: float
) -> QueryResult:
    """``result`` (the field's answer to ``result.query``) with the crop ``evidence``'s candidates
    (keyframe ``poses``: id -> T_world_cam (4, 4)) merged in: candidates sorted by score, found and
    point from the best of either kind (the per-Gaussian relevancy stays the field's), and the
    evidence's time added to ``latency_ms``."""
    t0 = time.perf_counter()
    crops = evidence.candidates(result.query, poses)
    cands = sorted([*result.candidates, *crops], key=lambda cd: cd.score, reverse=True)
    latency_ms = result.latency_ms + (time.perf_counter() - t0) * 1000.0
    if not cands:
        return replace(result, latency_ms=latency_ms)
    best = cands[0]
    found = best.score >= threshold
    return replace(
        result,
        found=found,
        point=np.asarray(best.point, np.float64) if found else None,
        score=best.score,
        scale=best.scale,
        candidates=cands,
        latency_ms=latency_ms,
    )
