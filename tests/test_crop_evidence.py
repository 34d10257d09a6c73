"""mapping.language.crop_evidence: multi-view localization from the keyframes' crop embeddings."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from mapping.language.crop_evidence import (
    CropEvidence,
    EvidenceConfig,
    crop_points,
    index_keyframes,
    join_extents,
    sees,
    with_crop_evidence,
)
from mapping.language.pyramid import PyramidEmbeddings, pyramid_levels
from mapping.language.query import Candidate, QueryResult

H = W = 40
K = np.array([[40.0, 0.0, 19.5], [0.0, 40.0, 19.5], [0.0, 0.0, 1.0]])
DEPTH = 2.0
MUG, NEG, OTHER = np.eye(4)[0], np.eye(4)[1], np.eye(4)[2]


class FakeEncoder:
    """Texts -> fixed directions: "mug", the negatives and anything else are orthogonal."""

    name, dim = "fake", 4

    def encode_text(self, texts: list[str]) -> np.ndarray:
        table = {"mug": MUG, "object": NEG, "things": NEG}
        return np.stack([table.get(t, OTHER) for t in texts]).astype(np.float32)

    def encode_images(self, crops: np.ndarray) -> np.ndarray:
        raise AssertionError("not used")


def _pose(tx: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = tx
    return T


def _pyramid(mug_px: list[tuple[float, float]]) -> PyramidEmbeddings:
    """Crops centred within 4 px of a pixel of ``mug_px`` embed as mostly "mug", others as background."""
    levels = pyramid_levels(H, W, 2, 0.1, 0.3)
    grids = []
    for lv in levels:
        uu, vv = np.meshgrid(lv.centers_u, lv.centers_v)
        g = np.tile(NEG, (*lv.shape, 1)).astype(np.float32)
        for u, v in mug_px:
            hit = np.hypot(uu - u, vv - v) <= 4.0
            g[hit] = (0.9 * MUG + 0.2 * NEG) / np.linalg.norm(0.9 * MUG + 0.2 * NEG)
        grids.append(g)
    return PyramidEmbeddings(H, W, levels, grids)


def _pixel(point: np.ndarray, tx: float) -> tuple[float, float]:
    x, y, z = point - np.array([tx, 0.0, 0.0])
    return K[0, 2] + K[0, 0] * x / z, K[1, 2] + K[1, 1] * y / z


MUG_AT = np.array([0.0, 0.0, DEPTH])


def _evidence(n_views: int = 3, chance_at: np.ndarray | None = None) -> tuple[CropEvidence, dict]:
    """``n_views`` keyframes (0.2 m apart) all seeing the mug at MUG_AT; with ``chance_at``, one more
    keyframe also "sees a mug" there, which the others see as background."""
    ev = CropEvidence(FakeEncoder(), ["object", "things"])
    depth = np.full((H, W), DEPTH, np.float32)
    poses = {}
    for i in range(n_views):
        tx = 0.2 * i
        ev.add(i, _pyramid([_pixel(MUG_AT, tx)]), depth, K)
        poses[i] = _pose(tx)
    if chance_at is not None:
        ev.add(99, _pyramid([_pixel(MUG_AT, 0.1), _pixel(chance_at, 0.1)]), depth, K)
        poses[99] = _pose(0.1)
    return ev, poses


def test_a_multi_view_detection_is_localized_and_scores_high():
    ev, poses = _evidence(3)
    cands = ev.candidates("mug", poses)
    assert cands and cands[0].source == "crops"
    best = cands[0]
    assert np.linalg.norm(best.point - MUG_AT) < 0.15, best.point
    assert best.score > 0.9 and best.views == 3
    assert 0.05 < best.scale < 0.5  # crop sides at 2 m: 4-12 px of 40 px focal length


def test_one_view_alone_scores_a_fraction_of_a_consistent_detection():
    ev, poses = _evidence(1)
    one = ev.candidates("mug", poses)[0]
    assert one.views == 1 and one.score == pytest.approx(ev.candidates("mug", poses)[0].score)
    assert one.score < 0.5 * _evidence(3)[0].candidates("mug", _evidence(3)[1])[0].score


def test_a_chance_match_that_other_views_contradict_loses_to_the_real_object():
    chance = np.array([0.5, 0.0, DEPTH])  # the other keyframes see background there
    ev, poses = _evidence(3, chance_at=chance)
    cands = ev.candidates("mug", poses)
    real = min(cands, key=lambda c: np.linalg.norm(c.point - MUG_AT))
    fake = min(cands, key=lambda c: np.linalg.norm(c.point - chance))
    assert np.linalg.norm(fake.point - chance) < 0.15
    assert cands[0] is real and fake.score < 0.4 < real.score


def test_an_unrelated_query_has_no_candidate_and_poses_apply_at_query_time():
    ev, poses = _evidence(3)
    assert ev.candidates("volleyball", poses) == []
    moved = {i: _pose(1.0) @ T for i, T in poses.items()}  # e.g. after bundle adjustment
    p = ev.candidates("mug", moved)[0].point
    assert np.linalg.norm(p - (MUG_AT + [1.0, 0.0, 0.0])) < 0.15
    assert ev.candidates("mug", {}) == []  # keyframes without a pose are skipped


def test_a_board_wider_than_a_cluster_is_localized_at_its_middle():
    # A 1.2 m board at 2 m: its crops all match, and 0.3 m clusters chain along it. The best one alone
    # lay at an end of the 1.8 m whiteboard in a dining mission (the robot faced the end, 26 deg off).
    ev = CropEvidence(FakeEncoder(), ["object", "things"])
    depth = np.full((H, W), DEPTH, np.float32)
    board = [np.array([x, 0.0, DEPTH]) for x in np.linspace(-0.6, 0.6, 13)]
    poses = {}
    for i in range(3):
        ev.add(i, _pyramid([_pixel(p, 0.0) for p in board]), depth, K)
        poses[i] = _pose(0.0)
    best = ev.candidates("mug", poses)[0]
    assert abs(best.point[0]) < 0.15, best.point
    alone = CropEvidence(FakeEncoder(), ["object", "things"], EvidenceConfig(extent_link_m=0.0))
    for i in range(3):
        alone.add(i, _pyramid([_pixel(p, 0.0) for p in board]), depth, K)
    assert len(alone.candidates("mug", poses)) > 1  # the chain the join makes one object of


def test_with_visible_only_views_that_do_not_see_the_place_do_not_vote():
    # An object on a top shelf is recognised from afar; from under it the views' crops near it are of
    # the shelf below (it is out of their frame) or of the board in front of it: those must not
    # count as views that saw it and did not recognise it (0.0-0.1 votes sank an olive oil bottle
    # recognised at 0.87-0.95 from 2-3 m to 0.25).
    ev, poses = _evidence(3)
    ev.config = EvidenceConfig(visible_only=True)
    alone = ev.candidates("mug", poses)[0]
    depth = np.full((H, W), DEPTH, np.float32)
    for i, tx in enumerate([1.15, -1.15]):  # the mug 3.5 px beyond the left / right image edge
        assert not 0 <= _pixel(MUG_AT, tx)[0] <= W - 1
        ev.add(10 + i, _pyramid([]), depth, K)  # edge crops land within 0.25 m of the mug
        poses[10 + i] = _pose(tx)
    occluded = np.full((H, W), DEPTH - 0.25, np.float32)  # a board 0.25 m in front of the mug
    ev.add(20, _pyramid([]), occluded, K)
    poses[20] = _pose(0.1)
    with_them = ev.candidates("mug", poses)[0]
    assert with_them.score == pytest.approx(alone.score) and with_them.views == alone.views
    ev.config = EvidenceConfig()  # the default: every view with crops near the place votes
    assert ev.candidates("mug", poses)[0].score < 0.7 * alone.score
    ev.config = EvidenceConfig(visible_only=True)
    # A view that does see the place and sees no mug there still pulls the score down.
    ev.add(30, _pyramid([]), depth, K)
    poses[30] = _pose(0.1)
    assert ev.candidates("mug", poses)[0].score < 0.8 * alone.score


def test_sees_needs_the_point_in_front_inside_the_frame_and_unoccluded():
    ev = CropEvidence(FakeEncoder(), ["object"])
    depth = np.full((H, W), DEPTH, np.float32)
    depth[:, :8] = 0.0  # no depth: no occluder either
    depth[30:, :] = 1.0  # a surface 1 m in front of points at 2 m
    ev.add(0, _pyramid([]), depth, K)
    kf, T = ev._kfs[0], np.eye(4)
    assert sees(kf, T, MUG_AT, 0.2, 0.15)
    assert not sees(kf, T, -MUG_AT, 0.2, 0.15)  # behind the camera
    assert sees(kf, T, np.array([-0.85, 0.0, DEPTH]), 0.05, 0.15)  # u = 2.5, in the no-depth band
    assert not sees(kf, T, np.array([-0.85, 0.0, DEPTH]), 0.4, 0.15)  # a 0.4 m crop there leaves the image
    assert not sees(kf, T, np.array([0.0, 0.7, DEPTH]), 0.1, 0.15)  # v = 33.5, behind the surface
    assert sees(kf, T, np.array([0.0, 0.35, 1.1]), 0.1, 0.15)  # v = 32.2, 0.1 m behind it: within occlusion_m
    assert sees(kf, T, np.array([0.975, 0.975, DEPTH]), 0.0, 1.5)  # the last pixel (39, 39): in range


def test_join_extents_joins_a_chain_of_equal_scores_only():
    def cand(x: float, y: float, score: float, views: int = 3) -> Candidate:
        return Candidate(np.array([x, y, 1.0]), score, 0.3, 0, "crops", views)

    chain = [cand(0.0, 0.0, 0.90), cand(0.4, 0.0, 0.88, 5), cand(0.8, 0.0, 0.89), cand(1.2, 0.0, 0.90)]
    weaker_beside = cand(0.4, 0.3, 0.6)  # another object next to it, matching the query less
    mug_far = cand(3.0, 0.0, 0.91)  # a second match beyond the link distance
    out = join_extents([*chain, weaker_beside, mug_far], ratio=0.95, link_m=0.6)
    assert [round(c.score, 2) for c in out] == [0.91, 0.90, 0.60]
    assert np.allclose(out[0].point, mug_far.point) and out[0].views == 3
    board = out[1]
    assert board.point[0] == pytest.approx(np.average([0.0, 0.4, 0.8, 1.2], weights=[0.9, 0.88, 0.89, 0.9]))
    assert board.views == 5 and board.scale == 0.3
    assert np.allclose(out[2].point, weaker_beside.point)
    # Without the middle links the ends stay apart.
    assert len(join_extents([chain[0], chain[3]], ratio=0.95, link_m=0.6)) == 2
    assert join_extents([], ratio=0.95, link_m=0.6) == []


def test_crops_without_depth_are_dropped():
    ev = CropEvidence(FakeEncoder(), ["object"])
    ev.add(0, _pyramid([_pixel(MUG_AT, 0.0)]), np.zeros((H, W), np.float32), K)
    assert len(ev) == 1 and ev.candidates("mug", {0: np.eye(4)}) == []


def test_a_thin_object_is_placed_in_front_of_the_wall_behind_it():
    # A bottle 2 px wide at 1.2 m before a wall at 3 m: a median over the crop centre read the wall.
    depth = np.full((H, W), 3.0, np.float32)
    depth[:, 19:21] = 1.2
    depth[0:12, 0:12] = 0.0  # invalid pixels are never the nearest (crops there get no point)
    pyr = _pyramid([])
    _, pts, size = crop_points(pyr, depth, K)
    centre = np.argmin(np.hypot(pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]))  # the crop at the bottle
    assert pts[centre, 2] == pytest.approx(1.2)
    far_left = pts[:, 0] / pts[:, 2] < -0.3  # crops whose window misses the bottle see the wall
    assert far_left.any() and np.allclose(pts[far_left, 2], 3.0)
    assert np.all(size > 0) and np.all(pts[:, 2] <= 3.0)
    # Windows as large as the crops reach past the image edge: no depth there is no point either.
    depth[:, :12] = 0.0
    _, pts, _ = crop_points(pyr, depth, K, window=1.0)
    assert len(pts) and np.all(pts[:, 2] <= 3.0)


def test_merge_takes_the_best_of_field_and_crops():
    field = QueryResult(
        "mug",
        False,
        None,
        0.3,
        0.2,
        [Candidate(np.array([5.0, 0.0, 0.0]), 0.3, 0.2, 3)],
        np.zeros(4, np.float32),
    )

    def evidence(*cands: Candidate) -> SimpleNamespace:  # an index answering "mug" with cands
        return SimpleNamespace(candidates=lambda text, poses: list(cands) if text == "mug" else [])

    out = with_crop_evidence(field, evidence(Candidate(MUG_AT, 0.8, 0.2, 0, "crops", 4)), {}, 0.55)
    assert out.found and np.allclose(out.point, MUG_AT) and out.score == 0.8
    assert [c.source for c in out.candidates] == ["crops", "field"]
    assert out.relevancy is field.relevancy  # the per-Gaussian relevancy stays the field's
    assert out.latency_ms > field.latency_ms  # the evidence's time is part of the query's
    weak = with_crop_evidence(field, evidence(Candidate(MUG_AT, 0.2, 0.2, 0, "crops", 1)), {}, 0.55)
    assert not weak.found and weak.point is None and weak.score == 0.3
    none = with_crop_evidence(field, evidence(), {}, 0.55)
    assert (none.found, none.point, none.score, none.candidates) == (False, None, 0.3, field.candidates)


def test_index_keyframes_reads_depth_pngs_and_skips_keyframes_without_pyramid(tmp_path):
    depth_png = tmp_path / "0.depth.png"
    cv2.imwrite(str(depth_png), np.full((H, W), int(DEPTH * 1000), np.uint16))
    bad_png = tmp_path / "1.depth.png"
    cv2.imwrite(str(bad_png), np.zeros((H, W), np.uint8))  # 8-bit: not a depth image
    kfs = {
        0: SimpleNamespace(depth_path=depth_png, K=K, T_world_cam=_pose(0.0)),
        1: SimpleNamespace(depth_path=bad_png, K=K, T_world_cam=_pose(0.2)),
    }
    pyr = _pyramid([_pixel(MUG_AT, 0.0)])
    ev = CropEvidence(FakeEncoder(), ["object"])
    poses = index_keyframes(ev, SimpleNamespace(get=lambda i: pyr if i == 0 else None), kfs)
    assert 0 in ev and 1 not in ev and set(poses) == {0, 1}
    with pytest.raises(OSError, match="keyframe 1"):
        index_keyframes(ev, SimpleNamespace(get=lambda i: pyr), kfs)


def test_config_is_validated():
    with pytest.raises(ValueError, match="depth_window"):
        EvidenceConfig(depth_window=1.5)
    with pytest.raises(ValueError):
        EvidenceConfig(radius_m=0.0)
    with pytest.raises(ValueError, match="extent_ratio"):
        EvidenceConfig(extent_ratio=0.0)
    with pytest.raises(ValueError, match="occlusion_m"):
        EvidenceConfig(occlusion_m=-0.1)
