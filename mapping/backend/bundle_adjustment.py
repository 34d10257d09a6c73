"""Global bundle adjustment over keyframe base poses and tracked ORB landmarks.

Landmarks are tracks of ORB features matched between keyframes (each pair geometrically verified with
PnP-RANSAC, see ``loop_closure.verify``), joined across keyframes; each is seeded from the depth of its
first observation through the current pose estimate. The problem is every pose-graph factor plus one
``GenericProjectionFactorCal3_S2`` per observation (camera = base pose composed with the keyframe's
T_base_cam) behind a Huber kernel, solved with Levenberg-Marquardt. An observation's pixel sigma grows
with the ORB pyramid level its feature was found at (ORB-SLAM's weighting): on the simulated kitchen
this took the BA's ATE from 2.26 to 1.83 cm (the features found at coarse levels are the least exact).

:func:`global_bundle_adjustment` solves in a worker process (:func:`solve_in_worker`): GTSAM's
optimizer holds the interpreter lock for the whole solve (a 1 ms ticker thread beside a 150-keyframe
BA saw a 2.5 s gap), which stops every other thread of the mapping process for that long: the skill's
path follower (the base's command watchdog halts the drive), its capture thread, a ROS 2 executor,
and the drivers of a robot provider that runs them in-process (RPDO deadline 220 ms).
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import gtsam
import numpy as np

from mapping.backend.loop_closure import KeyframeFeatures, LoopClosureSettings, verify
from mapping.backend.pose_graph import PoseGraph, pose_key, to_pose3


def landmark_key(lm_id: int) -> int:
    return gtsam.symbol("l", lm_id)


@dataclass(frozen=True)
class BundleAdjustmentSettings:
    """pixel_sigma: feature position noise (px) at full resolution, times octave_scale per ORB pyramid
    level (OpenCV's ORB scaleFactor); huber_k: Huber threshold on whitened residuals;
    max_iterations: LM iterations; match_window: each keyframe is matched with this many previous
    keyframes; min_track_length: observations a landmark needs; step_sigmas: (rot rad x3, trans m x3)
    of the between-factors that carry the BA result back into the pose graph."""

    pixel_sigma: float = 1.0
    octave_scale: float = 1.2
    huber_k: float = 1.345
    max_iterations: int = 30
    match_window: int = 2
    min_track_length: int = 2
    step_sigmas: tuple[float, ...] = (0.002, 0.002, 0.002, 0.005, 0.005, 0.005)


@dataclass(frozen=True)
class Observation:
    """Landmark ``landmark`` seen by keyframe ``keyframe`` at pixel ``uv`` (2,), a feature found at ORB
    pyramid level ``octave`` (its sigma is ``pixel_sigma * octave_scale ** octave``)."""

    keyframe: int
    landmark: int
    uv: np.ndarray
    octave: int = 0


@dataclass(frozen=True)
class BundleAdjustmentResult:
    """poses: optimized T_world_base (4, 4) per keyframe; landmarks: (3,) world points; reprojection
    RMSE (px) over all observations in front of their camera, before and after; timings in seconds."""

    poses: dict[int, np.ndarray]
    landmarks: dict[int, np.ndarray]
    rmse_before_px: float
    rmse_after_px: float
    n_observations: int
    iterations: int
    time_s: float


def reprojection_rmse(
    poses: dict[int, np.ndarray],
    landmarks: dict[int, np.ndarray],
    cameras: dict[int, tuple[np.ndarray, np.ndarray]],
    observations: list[Observation],
) -> float:
    """RMSE (px) of ``observations`` under ``poses`` (T_world_base) and ``cameras`` (K, T_base_cam);
    points behind their camera are left out."""
    sq = []
    for o in observations:
        K, T_base_cam = cameras[o.keyframe]
        T_cam_world = np.linalg.inv(poses[o.keyframe] @ T_base_cam)
        p = T_cam_world[:3, :3] @ landmarks[o.landmark] + T_cam_world[:3, 3]
        if p[2] <= 0:
            continue
        uv = K[:2, :2] @ (p[:2] / p[2]) + K[:2, 2]
        sq.append(np.sum((uv - o.uv) ** 2))
    return float(np.sqrt(np.mean(sq))) if sq else float("nan")


def bundle_adjust(
    factors: gtsam.NonlinearFactorGraph,
    poses: dict[int, np.ndarray],
    cameras: dict[int, tuple[np.ndarray, np.ndarray]],
    observations: list[Observation],
    landmarks: dict[int, np.ndarray],
    settings: BundleAdjustmentSettings | None = None,
) -> BundleAdjustmentResult:
    """Jointly optimize ``poses`` (T_world_base (4, 4) per keyframe) and ``landmarks`` ((3,) world) under
    ``factors`` (the pose graph's) plus Huber-robust projection factors for ``observations``; cameras
    maps a keyframe to (K (3, 3), T_base_cam (4, 4))."""
    s = settings or BundleAdjustmentSettings()
    t0 = time.perf_counter()
    graph = gtsam.NonlinearFactorGraph()
    graph.push_back(factors)
    values = gtsam.Values()
    for k, T in poses.items():
        values.insert(pose_key(k), to_pose3(T))
    for j, X in landmarks.items():
        values.insert(landmark_key(j), np.asarray(X, float))
    huber = gtsam.noiseModel.mEstimator.Huber.Create(s.huber_k)
    pix = {
        octave: gtsam.noiseModel.Robust.Create(
            huber, gtsam.noiseModel.Isotropic.Sigma(2, s.pixel_sigma * s.octave_scale**octave)
        )
        for octave in {o.octave for o in observations}
    }
    cals = {
        k: (gtsam.Cal3_S2(K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]), to_pose3(T_bc))
        for k, (K, T_bc) in cameras.items()
    }
    for o in observations:
        if o.keyframe not in poses or o.landmark not in landmarks:
            raise KeyError(f"observation of landmark {o.landmark} from keyframe {o.keyframe} has no variable")
        cal, body_P_sensor = cals[o.keyframe]
        graph.add(
            gtsam.GenericProjectionFactorCal3_S2(
                np.asarray(o.uv, float),
                pix[o.octave],
                pose_key(o.keyframe),
                landmark_key(o.landmark),
                cal,
                False,
                False,
                body_P_sensor,
            )
        )
    before = reprojection_rmse(poses, landmarks, cameras, observations)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(s.max_iterations)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimizer.optimize()
    new_poses = {k: result.atPose3(pose_key(k)).matrix() for k in poses}
    new_landmarks = {j: np.asarray(result.atPoint3(landmark_key(j))) for j in landmarks}
    after = reprojection_rmse(new_poses, new_landmarks, cameras, observations)
    return BundleAdjustmentResult(
        new_poses,
        new_landmarks,
        before,
        after,
        len(observations),
        optimizer.iterations(),
        time.perf_counter() - t0,
    )


def _solve_arrays(
    factors: gtsam.NonlinearFactorGraph,
    poses: dict[int, np.ndarray],
    cameras: dict[int, tuple[np.ndarray, np.ndarray]],
    obs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    landmarks: dict[int, np.ndarray],
    settings: BundleAdjustmentSettings,
) -> BundleAdjustmentResult:
    """:func:`bundle_adjust` with the observations as arrays (keyframe (N,), landmark (N,), uv (N, 2),
    octave (N,)): one buffer each to pickle instead of N objects."""
    kf, lm, uv, octave = obs
    observations = [
        Observation(int(k), int(j), uv[i], int(o))
        for i, (k, j, o) in enumerate(zip(kf, lm, octave, strict=True))
    ]
    return bundle_adjust(factors, poses, cameras, observations, landmarks, settings)


class WorkerDied(RuntimeError):
    """The BA worker process ended during a solve (killed, out of memory); nothing was changed."""


_worker: ProcessPoolExecutor | None = None
_worker_lock = threading.Lock()


def solve_in_worker(
    factors: gtsam.NonlinearFactorGraph,
    poses: dict[int, np.ndarray],
    cameras: dict[int, tuple[np.ndarray, np.ndarray]],
    observations: list[Observation],
    landmarks: dict[int, np.ndarray],
    settings: BundleAdjustmentSettings | None = None,
) -> BundleAdjustmentResult:
    """:func:`bundle_adjust` in this process's BA worker process (started at the first call; spawned,
    so it shares no threads or locks with this one); the calling thread waits without the interpreter
    lock. A worker that died raises :class:`WorkerDied` (the next call starts a new one)."""
    global _worker
    obs = (
        np.array([o.keyframe for o in observations], np.int64),
        np.array([o.landmark for o in observations], np.int64),
        np.array([o.uv for o in observations], np.float64).reshape(-1, 2),
        np.array([o.octave for o in observations], np.int64),
    )
    with _worker_lock:
        if _worker is None:
            _worker = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        pool = _worker
    try:
        return pool.submit(
            _solve_arrays, factors, poses, cameras, obs, landmarks, settings or BundleAdjustmentSettings()
        ).result()
    except BrokenProcessPool as exc:
        with _worker_lock:
            if _worker is pool:
                _worker = None
        raise WorkerDied("the bundle-adjustment worker process died; the pose graph is unchanged") from exc


def build_tracks(
    features: dict[int, KeyframeFeatures],
    T_base_cam: dict[int, np.ndarray],
    poses: dict[int, np.ndarray],
    settings: BundleAdjustmentSettings,
    verification: LoopClosureSettings,
) -> tuple[list[Observation], dict[int, np.ndarray]]:
    """Landmark tracks over keyframes (in ``features`` order): each keyframe's features are matched with
    the ``match_window`` previous keyframes, verified pairs are joined (union-find), tracks that see a
    keyframe twice or are shorter than ``min_track_length`` are dropped, and each landmark is seeded at
    its first depth-valid observation's point mapped to the world by ``poses`` (T_world_base)."""
    ids = list(features)
    node = {}  # (keyframe, feature index) -> union-find node
    parent: list[int] = []

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def node_of(k: int, f: int) -> int:
        if (k, f) not in node:
            node[(k, f)] = len(parent)
            parent.append(len(parent))
        return node[(k, f)]

    for n, b in enumerate(ids):
        for a in ids[max(n - settings.match_window, 0) : n]:
            v = verify(features[a], features[b], verification, refine=False)
            if v is None:
                continue
            for fa, fb in v.matches:
                ra, rb = find(node_of(a, int(fa))), find(node_of(b, int(fb)))
                if ra != rb:
                    parent[rb] = ra
    tracks: dict[int, list[tuple[int, int]]] = {}
    for (k, f), x in node.items():
        tracks.setdefault(find(x), []).append((k, f))
    observations: list[Observation] = []
    landmarks: dict[int, np.ndarray] = {}
    order = {k: n for n, k in enumerate(ids)}
    for members in tracks.values():
        kfs = [k for k, _ in members]
        if len(members) < settings.min_track_length or len(set(kfs)) != len(kfs):
            continue
        members.sort(key=lambda m: order[m[0]])
        seed = next(((k, f) for k, f in members if np.isfinite(features[k].points_cam[f]).all()), None)
        if seed is None:
            continue
        k, f = seed
        T_world_cam = poses[k] @ T_base_cam[k]
        lm = len(landmarks)
        landmarks[lm] = T_world_cam[:3, :3] @ features[k].points_cam[f] + T_world_cam[:3, 3]
        observations.extend(
            Observation(k, lm, features[k].uv[f], int(features[k].octaves[f])) for k, f in members
        )
    return observations, landmarks


def global_bundle_adjustment(
    graph: PoseGraph,
    features: dict[int, KeyframeFeatures],
    T_base_cam: dict[int, np.ndarray],
    settings: BundleAdjustmentSettings | None = None,
    verification: LoopClosureSettings | None = None,
) -> BundleAdjustmentResult:
    """BA over every keyframe of ``graph`` (which must be up to date) with tracks from ``features``; the
    result replaces the pose graph's estimate (its listeners are notified)."""
    s = settings or BundleAdjustmentSettings()
    poses = graph.poses()
    missing = [k for k in graph.keyframe_ids if k not in features or k not in T_base_cam or k not in poses]
    if missing:
        raise KeyError(f"global BA lacks features, T_base_cam or a pose for keyframes {missing[:5]}")
    feats = {k: features[k] for k in graph.keyframe_ids}
    obs, landmarks = build_tracks(feats, T_base_cam, poses, s, verification or LoopClosureSettings())
    cameras = {k: (feats[k].K, T_base_cam[k]) for k in feats}
    result = solve_in_worker(graph.factor_graph(), poses, cameras, obs, landmarks, s)
    graph.replace_estimate(result.poses, np.asarray(s.step_sigmas))
    return result
