"""LERF relevancy and 3D localization: formula, floater rejection, NOT_FOUND, distinct candidates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from language_standin import NAMES, StandInEncoder

from hardware.config import load_robot_config
from mapping.language.query import LanguageMap, QueryConfig
from mapping.language.relevancy import relevancy
from mapping.splat.model import GaussianSnapshot


def test_relevancy_matches_a_hand_computation():
    phi = torch.tensor([[0.6, 0.8, 0.0]])
    q = torch.tensor([1.0, 0.0, 0.0])
    negs = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    # softmax(10 [0.6, 0.8])_0 = 1 / (1 + e^2); softmax(10 [0.6, 0.0])_0 = 1 / (1 + e^-6); min = the first.
    expected = min(1 / (1 + math.exp(10 * (0.8 - 0.6))), 1 / (1 + math.exp(10 * (0.0 - 0.6))))
    assert relevancy(phi, q, negs).item() == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="negatives"):
        relevancy(phi, q, torch.zeros(0, 3))


class RegionField(torch.nn.Module):
    """Test double of LanguageField: the 'features' are the point itself, the embedding a colour mix
    chosen by region (a Gaussian blob per region, grey elsewhere); independent of the scale."""

    def __init__(self, regions: list[tuple[np.ndarray, float, str, float]]) -> None:
        super().__init__()
        self.regions = regions  # (centre, radius, colour, strength)
        self.dim = len(NAMES)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return x.float()

    def decode(self, feats: torch.Tensor, scales) -> torch.Tensor:
        e = torch.zeros(feats.shape[0], self.dim)
        e[:, NAMES.index("grey")] = 1.0
        for centre, radius, colour, strength in self.regions:
            inside = (feats - torch.as_tensor(centre, dtype=torch.float32)).norm(dim=1) < radius
            e[inside] = 0.0
            e[inside, NAMES.index(colour)] = strength
            e[inside, NAMES.index("grey")] = 1.0 - strength
        return torch.nn.functional.normalize(e, dim=1)

    def decode_scales(self, feats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
        return torch.stack([self.decode(feats, float(s)) for s in scales])


def snapshot(means: np.ndarray) -> GaussianSnapshot:
    n = len(means)
    quats = np.zeros((n, 4), np.float32)
    quats[:, 0] = 1
    return GaussianSnapshot(
        means.astype(np.float32), np.full((n, 3), 0.03, np.float32), quats,
        np.full(n, 0.9, np.float32), np.full((n, 3), 0.5, np.float32),
    )  # fmt: skip


def scene_with_floater(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    floor = np.c_[rng.uniform(0, 4, (3000, 2)), np.zeros(3000)]
    cluster_c = np.array([1.0, 1.0, 0.2])
    cluster = cluster_c + rng.normal(0, 0.05, (300, 3))
    floater = np.array([3.0, 3.0, 1.5])  # one isolated Gaussian with an exact match
    other_c = np.array([3.0, 1.0, 0.2])  # a second, smaller red cluster (a distinct candidate)
    other = other_c + rng.normal(0, 0.05, (80, 3))
    means = np.vstack([floor, cluster, [floater], other])
    return means, cluster_c, floater


def make_map(means, regions, **cfg):
    lang = load_robot_config().language
    return LanguageMap(snapshot(means), RegionField(regions), StandInEncoder(), lang, QueryConfig(**cfg))


def test_a_dense_cluster_beats_a_single_high_scoring_floater():
    rng = np.random.default_rng(0)
    means, cluster_c, floater = scene_with_floater(rng)
    regions = [
        (cluster_c, 0.25, "red", 0.8),  # a good but not perfect match, 300 Gaussians
        (floater, 0.01, "red", 1.0),  # perfect match, a single Gaussian
        (np.array([3.0, 1.0, 0.2]), 0.25, "red", 0.8),
    ]
    lmap = make_map(means, regions)
    raw_best = means[np.argmax(np.asarray(make_map(means, regions).query("red").relevancy))]
    assert np.linalg.norm(raw_best - floater) < 1e-3  # unsmoothed, the floater would win
    res = lmap.query("red", top_k=3)
    assert res.found and res.score >= lmap.lang.found_threshold
    assert np.linalg.norm(res.point - cluster_c) < 0.2
    assert res.relevancy.shape == (len(means),) and res.relevancy.dtype == np.float32
    # The second red cluster is a distinct candidate; candidates are >= candidate_radius_m apart.
    pts = np.array([c.point for c in res.candidates])
    assert len(res.candidates) == 3
    assert any(np.linalg.norm(p - np.array([3.0, 1.0, 0.2])) < 0.2 for p in pts)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts)) * 9
    assert d.min() >= lmap.config.candidate_radius_m
    assert res.candidates[0].n_gaussians > 50
    assert 0.0 <= res.scale <= lmap.lang.max_query_scale


def test_absent_object_is_not_found():
    rng = np.random.default_rng(1)
    means, cluster_c, _ = scene_with_floater(rng)
    lmap = make_map(means, [(cluster_c, 0.25, "red", 0.8)])
    res = lmap.query("purple")
    assert not res.found and res.point is None
    assert res.score < lmap.lang.found_threshold
    assert res.candidates  # the best guesses are still reported
    with pytest.raises(ValueError, match="non-empty"):
        lmap.query("  ")


def test_low_rank_cache_matches_the_full_cache():
    rng = np.random.default_rng(2)
    means, cluster_c, _ = scene_with_floater(rng)
    regions = [(cluster_c, 0.25, "red", 0.8)]
    full = make_map(means, regions).query("red")
    low = make_map(means, regions, rank=3).query("red")  # dim 6 -> rank 3 basis
    assert np.linalg.norm(full.point - low.point) < 0.2
    np.testing.assert_allclose(full.relevancy, low.relevancy, atol=0.05)


def test_heatmap_shows_the_object_where_it_projects():
    rng = np.random.default_rng(3)
    means, cluster_c, _ = scene_with_floater(rng)
    lmap = make_map(means, [(cluster_c, 0.25, "red", 0.8)])
    # Camera 2 m above the cluster looking straight down (optical z = -world z).
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = cluster_c + np.array([0, 0, 2.0])
    K = np.array([[80.0, 0, 39.5], [0, 80.0, 29.5], [0, 0, 1]])
    hm = lmap.heatmap("red", T, K, 80, 60)
    assert hm.shape == (60, 80) and hm.dtype == np.float32
    assert 0.0 <= hm.min() and hm.max() <= 1.0
    assert hm[30, 40] > 0.8 and hm[2, 2] < 0.2


def test_the_extent_centre_of_a_wide_object_is_its_middle_not_its_peak():
    """A 1.8 m board whose best match is at one end, beside a second red box 0.6 m past its other end
    with grey floor between: the extent centre is the board's middle, not the peak and not pulled
    towards the box; the box's own centre is the box's."""
    rng = np.random.default_rng(4)
    floor = np.c_[rng.uniform(0, 5, (4000, 2)), np.zeros(4000)]
    board = np.c_[rng.uniform(1.0, 2.8, 900), np.full(900, 2.0), rng.uniform(0.9, 1.9, 900)]
    box_c = np.array([3.6, 2.0, 1.4])
    box = box_c + rng.uniform(-0.15, 0.15, (200, 3))
    means = np.vstack([floor, board, box])
    ends = [np.array([x, 2.0, 1.4]) for x in (1.2, 1.6, 2.0, 2.4, 2.8)]
    regions = [(c, 0.55, "red", 0.8) for c in ends[1:]] + [(ends[0], 0.3, "red", 0.9)]
    regions.append((box_c, 0.3, "red", 0.8))
    lmap = make_map(means, regions)
    res = lmap.query("red")
    assert res.found and res.point[0] < 1.6  # the peak: the board's best-matching end
    centre = lmap.extent_center("red", res.point)
    assert np.linalg.norm(centre[:2] - (1.9, 2.0)) < 0.15, centre
    assert np.linalg.norm(lmap.extent_center("red", box_c) - box_c) < 0.1
    far = np.array([4.5, 4.5, 0.0])  # floor only: nothing qualifies, the point itself
    np.testing.assert_allclose(lmap.extent_center("red", far), far)
