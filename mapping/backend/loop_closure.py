"""Loop closure over keyframes of one camera: vocabulary-free place recognition (a normalized image
thumbnail, cosine similarity, over keyframes far enough back in time) and geometric verification with
PnP-RANSAC on ORB matches whose first-view points are back-projected from depth.

A PnP pose is then refined by point-to-plane ICP of the query's depth against the match's depth
(projective association): ORB keypoints sit on pyramid levels and, on Kinect-style sensors, colour is
not registered to depth, so PnP alone is off by degrees; the ICP also checks that the two depth maps
really agree (a wrong place that fooled PnP rarely does) and gives the covariance.

Relative poses are between camera optical frames (OpenCV); ``T_a_b`` (4, 4) is camera b in camera a.
Covariances are (6, 6) in GTSAM's Pose3 tangent order (rx, ry, rz, tx, ty, tz), body frame of b.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import gtsam
import numpy as np


@dataclass(frozen=True)
class LoopClosureSettings:
    """n_features: ORB features per keyframe; ratio: Lowe's ratio test; min_keyframe_gap: a candidate is
    at least this many keyframes older than the query; min_similarity: thumbnail cosine similarity for a
    candidate; max_candidates: candidates verified per query; min_inliers / min_inlier_ratio: PnP inliers
    needed (count, and fraction of the matches); ransac_reprojection_px: PnP inlier threshold;
    thumbnail: (w, h) of the global descriptor; depth_stride: subsampling of the depth kept per keyframe
    for ICP; icp_iterations / icp_max_distance_m: point-to-plane ICP steps and association gate;
    icp_min_inlier_ratio: fraction of the query's valid depth that must land within the gate on the
    match's surface; icp_min_sigma_m: floor of the point-to-plane noise used for the covariance;
    icp_points: query depth points used (evenly subsampled); icp_floor_sigmas: (rot rad, trans m) added
    in quadrature to ICP's covariance, which sees only random residuals and is far too confident:
    depth calibration and association biases leave ~1 deg / ~1 cm (measured on 7-Scenes revisits)."""

    n_features: int = 1000
    ratio: float = 0.8
    min_keyframe_gap: int = 10
    min_similarity: float = 0.3
    max_candidates: int = 3
    min_inliers: int = 40
    min_inlier_ratio: float = 0.3
    ransac_reprojection_px: float = 3.0
    thumbnail: tuple[int, int] = (32, 24)
    depth_stride: int = 2
    icp_iterations: int = 15
    icp_max_distance_m: float = 0.05
    icp_min_inlier_ratio: float = 0.3
    icp_min_sigma_m: float = 0.005
    icp_points: int = 3000
    icp_floor_sigmas: tuple[float, float] = (0.015, 0.015)


@dataclass(frozen=True)
class KeyframeFeatures:
    """ORB features of one keyframe: uv (N, 2) pixels, octaves (N,) the ORB pyramid level of each,
    descriptors (N, 32) uint8, points_cam (N, 3)
    back-projected from depth in the optical frame (NaN where depth is invalid), K (3, 3), thumbnail
    (h*w,) zero-mean unit-norm, and for ICP the vertex map vertices (h', w', 3) (NaN where invalid) and
    normals (h', w', 3) of the depth subsampled by ``depth_stride``, with its intrinsics K_depth (3, 3)."""

    uv: np.ndarray
    octaves: np.ndarray
    descriptors: np.ndarray
    points_cam: np.ndarray
    K: np.ndarray
    thumbnail: np.ndarray
    vertices: np.ndarray
    normals: np.ndarray
    K_depth: np.ndarray


@dataclass(frozen=True)
class Verification:
    """A geometrically verified pair: T_a_b (4, 4), covariance (6, 6), the inlier matches as index
    pairs (M, 2) into a's and b's features, and the inlier reprojection RMSE in pixels."""

    T_a_b: np.ndarray
    covariance: np.ndarray
    matches: np.ndarray
    rmse_px: float


@dataclass(frozen=True)
class LoopClosure:
    """Keyframe ``query`` seen again from the older keyframe ``match``: T_match_query (4, 4) between
    their optical frames, covariance (6, 6), PnP inlier count and thumbnail similarity."""

    match: int
    query: int
    T_match_query: np.ndarray
    covariance: np.ndarray
    inliers: int
    similarity: float


def _thumbnail(gray: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    t = cv2.resize(gray, size, interpolation=cv2.INTER_AREA).astype(np.float64).ravel()
    t -= t.mean()
    n = np.linalg.norm(t)
    return t / n if n > 0 else t


def _vertex_map(depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (H, W, 3) (NaN where depth is invalid) and unit normals (H, W, 3) (NaN at edges) of a
    depth map (H, W) m with intrinsics K (3, 3), in the optical frame."""
    v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]].astype(float)
    z = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(float)
    V = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    N = np.full_like(V, np.nan)
    n = np.cross(V[1:-1, 2:] - V[1:-1, :-2], V[2:, 1:-1] - V[:-2, 1:-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
    N[1:-1, 1:-1] = n
    return V, N


def extract_features(
    orb: cv2.ORB, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, settings: LoopClosureSettings
) -> KeyframeFeatures:
    """ORB features of rgb (H, W, 3) uint8 with depth (H, W) float32 m (0 = invalid) and K (3, 3)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.shape[:2] != depth.shape:
        raise ValueError(f"need rgb (H, W, 3) uint8 and depth (H, W), got {rgb.shape} and {depth.shape}")
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    kps, desc = orb.detectAndCompute(gray, None)
    K = np.asarray(K, float)
    if desc is None:
        uv, desc, pts = np.zeros((0, 2)), np.zeros((0, 32), np.uint8), np.zeros((0, 3))
        octaves = np.zeros(0, int)
    else:
        uv = np.array([kp.pt for kp in kps], float)
        octaves = np.array([kp.octave for kp in kps], int)
        ui = np.clip(np.rint(uv[:, 0]).astype(int), 0, depth.shape[1] - 1)
        vi = np.clip(np.rint(uv[:, 1]).astype(int), 0, depth.shape[0] - 1)
        z = depth[vi, ui].astype(float)
        z[~(np.isfinite(z) & (z > 0))] = np.nan
        pts = np.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], axis=1)
    st = settings.depth_stride
    K_depth = np.array(
        [[K[0, 0] / st, 0, (K[0, 2] + 0.5) / st - 0.5], [0, K[1, 1] / st, (K[1, 2] + 0.5) / st - 0.5]]
    )
    K_depth = np.vstack([K_depth, [0, 0, 1]])
    V, N = _vertex_map(depth[st // 2 :: st, st // 2 :: st], K_depth)
    return KeyframeFeatures(uv, octaves, desc, pts, K, _thumbnail(gray, settings.thumbnail), V, N, K_depth)


def match_descriptors(a: np.ndarray, b: np.ndarray, ratio: float) -> np.ndarray:
    """Mutual-nearest ORB matches passing the ratio test: (M, 2) index pairs into a and b."""
    if len(a) < 2 or len(b) < 2:
        return np.zeros((0, 2), int)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    fwd = bf.knnMatch(a, b, k=2)
    back = {m.queryIdx: m.trainIdx for m in bf.match(b, a)}
    pairs = [
        (m[0].queryIdx, m[0].trainIdx)
        for m in fwd
        if len(m) == 2 and m[0].distance < ratio * m[1].distance and back.get(m[0].trainIdx) == m[0].queryIdx
    ]
    return np.array(pairs, int).reshape(-1, 2)


def pnp_covariance(points_b: np.ndarray, K: np.ndarray, pixel_sigma: float) -> np.ndarray:
    """Covariance (6, 6) of T_a_b from the Gauss-Newton information of the reprojections of the inlier
    points ``points_b`` (M, 3) (in camera b) with isotropic ``pixel_sigma``. A left perturbation of
    T_b_a by (w, v) is a right perturbation of T_a_b by -(w, v), so the covariances agree."""
    x, y, z = points_b.T
    fx, fy = K[0, 0], K[1, 1]
    J_proj = np.zeros((len(z), 2, 3))
    J_proj[:, 0, 0] = fx / z
    J_proj[:, 0, 2] = -fx * x / z**2
    J_proj[:, 1, 1] = fy / z
    J_proj[:, 1, 2] = -fy * y / z**2
    skew = np.zeros((len(z), 3, 3))  # d(p)/d(w) = -[p]x
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = z, -y, x
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = -z, y, -x
    J = np.concatenate([J_proj @ skew, J_proj], axis=2).reshape(-1, 6)
    info = J.T @ J / pixel_sigma**2
    return np.linalg.inv(info + 1e-9 * np.eye(6))


def icp_refine(
    a: KeyframeFeatures, b: KeyframeFeatures, T_a_b: np.ndarray, settings: LoopClosureSettings
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Point-to-plane ICP of b's depth points onto a's surface from ``T_a_b`` (4, 4): returns (T_a_b,
    covariance (6, 6) for a right perturbation, inlier RMSE m), or None when too little of b lands on a's
    surface within ``icp_max_distance_m``."""
    s = settings
    P_b = b.vertices.reshape(-1, 3)
    P_b = P_b[np.isfinite(P_b).all(axis=1)]
    if len(P_b) < 100:
        return None
    P_b = P_b[:: max(len(P_b) // s.icp_points, 1)]
    h, w = a.vertices.shape[:2]
    T = T_a_b.copy()
    for it in range(s.icp_iterations + 1):
        P = P_b @ T[:3, :3].T + T[:3, 3]
        z = P[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.rint(P[:, 0] / z * a.K_depth[0, 0] + a.K_depth[0, 2])
            v = np.rint(P[:, 1] / z * a.K_depth[1, 1] + a.K_depth[1, 2])
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        ui, vi = u[inside].astype(int), v[inside].astype(int)
        Q, n = a.vertices[vi, ui], a.normals[vi, ui]
        Pi = P[inside]
        r = np.einsum("ij,ij->i", Pi - Q, n)
        # The gate shrinks from 3x to 1x so a PnP start a few degrees off still associates.
        gate = s.icp_max_distance_m * (3.0 - 2.0 * it / s.icp_iterations)
        ok = np.isfinite(r) & (np.abs(r) < gate)
        if ok.sum() < (s.icp_min_inlier_ratio if it == s.icp_iterations else 0.1) * len(P_b):
            return None
        Pi, n, r = Pi[ok], n[ok], r[ok]
        J = np.concatenate([np.cross(Pi, n), n], axis=1)  # d r / d (w, v) of a left perturbation
        JtJ = J.T @ J
        if it == s.icp_iterations:
            break
        delta = np.linalg.solve(JtJ + 1e-9 * np.eye(6), -J.T @ r)
        T = gtsam.Pose3.Expmap(delta).matrix() @ T
    rmse = float(np.sqrt(np.mean(r**2)))
    cov_left = max(rmse, s.icp_min_sigma_m) ** 2 * np.linalg.inv(JtJ + 1e-9 * np.eye(6))
    Ad = gtsam.Pose3(gtsam.Rot3(T[:3, :3]), T[:3, 3]).inverse().AdjointMap()  # left -> right perturbation
    rot, trans = s.icp_floor_sigmas
    return T, Ad @ cov_left @ Ad.T + np.diag([rot**2] * 3 + [trans**2] * 3), rmse


def verify(
    a: KeyframeFeatures, b: KeyframeFeatures, settings: LoopClosureSettings, refine: bool = True
) -> Verification | None:
    """PnP-RANSAC of a's depth points against b's pixels, then (``refine``) ICP of the depth maps; None
    when too few PnP inliers or too little depth agree. Without ``refine`` the covariance is PnP's."""
    m = match_descriptors(a.descriptors, b.descriptors, settings.ratio)
    if len(m):
        m = m[np.isfinite(a.points_cam[m[:, 0]]).all(axis=1)]
    if len(m) < settings.min_inliers:
        return None
    obj = a.points_cam[m[:, 0]].astype(np.float64)
    img = b.uv[m[:, 1]].astype(np.float64)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(
        obj,
        img,
        b.K,
        None,
        iterationsCount=200,
        reprojectionError=settings.ransac_reprojection_px,
        confidence=0.999,
        flags=cv2.SOLVEPNP_EPNP,
    )
    if (
        not ok
        or inl is None
        or len(inl) < settings.min_inliers
        or len(inl) < settings.min_inlier_ratio * len(m)
    ):
        return None
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], b.K, None, rvec, tvec)
    T_b_a = np.eye(4)
    T_b_a[:3, :3] = cv2.Rodrigues(rvec)[0]
    T_b_a[:3, 3] = tvec.ravel()
    p_b = obj[inl] @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    if (p_b[:, 2] <= 0).any():
        return None
    proj = p_b[:, :2] / p_b[:, 2:] * np.diag(b.K)[:2] + b.K[:2, 2]
    residual = np.linalg.norm(proj - img[inl], axis=1)
    rmse = float(np.sqrt(np.mean(residual**2)))
    T_a_b = np.linalg.inv(T_b_a)
    if not refine:
        return Verification(T_a_b, pnp_covariance(p_b, b.K, max(rmse, 1.0)), m[inl], rmse)
    icp = icp_refine(a, b, T_a_b, settings)
    if icp is None:
        return None
    return Verification(icp[0], icp[1], m[inl], rmse)


class LoopClosureDetector:
    """Keeps every keyframe's features and looks for verified revisits of older keyframes."""

    def __init__(self, settings: LoopClosureSettings | None = None) -> None:
        self.settings = settings or LoopClosureSettings()
        self.orb = cv2.ORB_create(nfeatures=self.settings.n_features)
        self.features: dict[int, KeyframeFeatures] = {}
        self.rejected = 0  # candidates that failed geometric verification

    def add_keyframe(
        self, kf_id: int, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray
    ) -> list[LoopClosure]:
        """Store keyframe ``kf_id`` and return its verified loop closures (best similarity first)."""
        if kf_id in self.features:
            raise ValueError(f"keyframe {kf_id} was already added to the loop-closure detector")
        f = extract_features(self.orb, rgb, depth, K, self.settings)
        ids = list(self.features)
        self.features[kf_id] = f
        return self.detect(kf_id, ids[: max(len(ids) - self.settings.min_keyframe_gap + 1, 0)])

    def detect(self, query: int, candidates: list[int]) -> list[LoopClosure]:
        """Rank ``candidates`` by thumbnail similarity to ``query`` and verify the best ones."""
        s = self.settings
        f = self.features[query]
        sims = sorted(
            ((float(self.features[c].thumbnail @ f.thumbnail), c) for c in candidates), reverse=True
        )
        out = []
        for sim, c in sims[: s.max_candidates]:
            if sim < s.min_similarity:
                break
            v = verify(self.features[c], f, s)
            if v is None:
                self.rejected += 1
                continue
            out.append(LoopClosure(c, query, v.T_a_b, v.covariance, len(v.matches), sim))
        return out
