"""A GTSAM pose graph over keyframe base poses (T_world_base, 4x4 base_link-to-map), solved
incrementally with iSAM2.

Variables are ``x<kf_id>`` (gtsam.Pose3). Factors: a prior on the first keyframe (fixes the gauge),
odometry between-factors (visual or wheel) with noise from the tracker's source and inlier ratio, and
loop closures with their verification covariance behind a Huber kernel. A closure is first gated: its
Mahalanobis distance to the current estimate (closure covariance plus the estimate's relative-pose
marginal covariance) must be below a chi-square bound; a wrong closure that fooled verification is
so rejected, and one that is only moderately off is down-weighted by the kernel. Covariances and
sigmas use GTSAM's Pose3 tangent order (rx, ry, rz, tx, ty, tz) in the body frame of the second
pose (right perturbation).

After every update the listeners registered with ``on_poses_updated`` receive the optimized pose of
every keyframe, so the splat can move its training cameras.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import gtsam
import numpy as np

PoseListener = Callable[[dict[int, np.ndarray]], None]


def pose_key(kf_id: int) -> int:
    """The GTSAM key of keyframe ``kf_id``'s pose."""
    return gtsam.symbol("x", kf_id)


def to_pose3(T: np.ndarray) -> gtsam.Pose3:
    """A 4x4 rigid transform as gtsam.Pose3 (rejects non-finite or non-rigid matrices)."""
    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"a pose must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) <= 0:
        raise ValueError("a pose's rotation block is not a rotation matrix")
    return gtsam.Pose3(gtsam.Rot3(R), T[:3, 3])


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviations of the odometry between-factors (rad, m; per keyframe step).

    vo_rot_rad / vo_trans_m: RGB-D VO at inlier ratio 1; they grow by ``vo_inlier_gain`` times the
    outlier fraction (inlier 0.85, the tracker's gate, gives 2.5x), since a lower depth consistency
    means a less certain alignment.
    wheel_*: planar wheel odometry: yaw and x/y grow with the step (``wheel_relative`` of the distance or
    angle, slip), roll/pitch/z are tight because the base stays on the floor.
    hold_*: a held pose (no measurement at all): loose, only keeps the graph connected.
    prior_*: the first keyframe's prior (the map frame is the first keyframe's odometry pose).
    """

    vo_rot_rad: float = 0.005
    vo_trans_m: float = 0.01
    vo_inlier_gain: float = 10.0
    wheel_yaw_rad: float = 0.01
    wheel_xy_m: float = 0.01
    wheel_relative: float = 0.05
    wheel_tilt_rad: float = 0.002
    wheel_z_m: float = 0.002
    hold_rot_rad: float = 0.5
    hold_trans_m: float = 1.0
    prior_rot_rad: float = 1e-4
    prior_trans_m: float = 1e-4

    def vo_sigmas(self, inlier_ratio: float) -> np.ndarray:
        """(6,) sigmas of a VO step with the given depth-consistency inlier ratio in [0, 1]."""
        if not 0.0 <= inlier_ratio <= 1.0:
            raise ValueError(f"inlier_ratio must be in [0, 1], got {inlier_ratio}")
        s = 1.0 + self.vo_inlier_gain * (1.0 - inlier_ratio)
        return np.array([self.vo_rot_rad] * 3 + [self.vo_trans_m] * 3) * s

    def wheel_sigmas(self, T_step: np.ndarray) -> np.ndarray:
        """(6,) sigmas of a wheel-odometry step ``T_step`` (4, 4) between two base poses."""
        dist = float(np.linalg.norm(T_step[:2, 3]))
        dyaw = abs(float(np.arctan2(T_step[1, 0], T_step[0, 0])))
        yaw = self.wheel_yaw_rad + self.wheel_relative * dyaw
        xy = self.wheel_xy_m + self.wheel_relative * dist
        return np.array([self.wheel_tilt_rad, self.wheel_tilt_rad, yaw, xy, xy, self.wheel_z_m])

    def hold_sigmas(self) -> np.ndarray:
        return np.array([self.hold_rot_rad] * 3 + [self.hold_trans_m] * 3)

    def prior_sigmas(self) -> np.ndarray:
        return np.array([self.prior_rot_rad] * 3 + [self.prior_trans_m] * 3)


class PoseGraph:
    """Keyframe pose graph with iSAM2; see the module docstring for variables and factors.

    Usage: ``add_keyframe`` (the first gets the prior), ``add_odometry`` / ``add_between`` /
    ``add_loop_closure``, then ``update()``; ``poses()`` is the current estimate.
    """

    def __init__(
        self,
        noise: OdometryNoise | None = None,
        loop_huber_k: float = 1.345,
        relinearize_threshold: float = 0.01,
        loop_gate_chi2: float = 225.0,
    ) -> None:
        """loop_gate_chi2: largest squared Mahalanobis distance of an accepted loop closure; 10x the
        chi-square 99.9% quantile for 6 degrees of freedom (22.5), because odometry drift is mostly slow
        bias that the per-step sigmas understate (a true closure after 60 biased steps scores ~34), while
        the gate is there to catch gross errors (a place 6 m away scores > 2000)."""
        self.noise = noise or OdometryNoise()
        self.loop_huber_k = loop_huber_k
        self.loop_gate_chi2 = loop_gate_chi2
        self.rejected_loop_closures = 0
        self._relinearize_threshold = relinearize_threshold
        self._isam = self._new_isam()
        self._graph = gtsam.NonlinearFactorGraph()  # every factor in the current iSAM2 problem
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._ids: list[int] = []
        self._estimate: dict[int, np.ndarray] = {}
        self._listeners: list[PoseListener] = []
        self.update_times_s: list[float] = []

    def _new_isam(self) -> gtsam.ISAM2:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self._relinearize_threshold)
        params.relinearizeSkip = 1
        return gtsam.ISAM2(params)

    # --- building --------------------------------------------------------------------------------
    @property
    def keyframe_ids(self) -> list[int]:
        """Keyframe ids in insertion order."""
        return list(self._ids)

    def __contains__(self, kf_id: int) -> bool:
        return kf_id in self._estimate or self._pending_values.exists(pose_key(kf_id))

    def add_keyframe(self, kf_id: int, T_world_base_guess: np.ndarray) -> None:
        """A new pose variable with its initial guess (4, 4); the first keyframe is fixed by a prior."""
        if kf_id in self:
            raise ValueError(f"keyframe {kf_id} is already in the pose graph")
        pose = to_pose3(T_world_base_guess)
        self._pending_values.insert(pose_key(kf_id), pose)
        if not self._ids:
            noise = gtsam.noiseModel.Diagonal.Sigmas(self.noise.prior_sigmas())
            self._add(gtsam.PriorFactorPose3(pose_key(kf_id), pose, noise))
        self._ids.append(kf_id)

    def add_between(
        self, i: int, j: int, T_i_j: np.ndarray, noise: gtsam.noiseModel.Base | np.ndarray
    ) -> None:
        """A relative-pose factor: base pose of ``j`` in base pose of ``i`` is ``T_i_j`` (4, 4); noise is
        a GTSAM model or (6,) sigmas."""
        for k in (i, j):
            if k not in self:
                raise KeyError(f"keyframe {k} is not in the pose graph")
        if not isinstance(noise, gtsam.noiseModel.Base):
            sigmas = np.asarray(noise, float)
            if sigmas.shape != (6,) or not (sigmas > 0).all():
                raise ValueError(f"between-factor sigmas must be 6 positive values, got {sigmas}")
            noise = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
        self._add(gtsam.BetweenFactorPose3(pose_key(i), pose_key(j), to_pose3(T_i_j), noise))

    def add_odometry(self, i: int, j: int, T_i_j: np.ndarray, source: str, inlier_ratio: float = 1.0) -> None:
        """An odometry step from the tracker: ``source`` "vo" (noise from ``inlier_ratio``), "wheel" or
        "hold" (see ``OdometryNoise``)."""
        if source == "vo":
            sigmas = self.noise.vo_sigmas(inlier_ratio)
        elif source == "wheel":
            sigmas = self.noise.wheel_sigmas(np.asarray(T_i_j, float))
        elif source == "hold":
            sigmas = self.noise.hold_sigmas()
        else:
            raise ValueError(f"odometry source must be 'vo', 'wheel' or 'hold', got {source!r}")
        self.add_between(i, j, T_i_j, sigmas)

    def closure_mahalanobis_sq(self, i: int, j: int, T_i_j: np.ndarray, covariance: np.ndarray) -> float:
        """Squared Mahalanobis distance between a measured ``T_i_j`` (4, 4) with ``covariance`` (6, 6) and
        the current estimate of inv(x_i) x_j, whose covariance comes from iSAM2's joint marginal of
        (x_i, x_j) (both must be in an updated estimate)."""
        for k in (i, j):
            if k not in self._estimate:
                raise KeyError(f"keyframe {k} is not in the updated estimate: call update() first")
        T_est = np.linalg.inv(self._estimate[i]) @ self._estimate[j]
        joint = self._isam.jointMarginalCovariance([pose_key(i), pose_key(j)]).fullMatrix()
        # inv(x_i Exp(a)) x_j Exp(b) = T_est Exp(b - Ad(inv(T_est)) a) to first order
        J = np.hstack([-to_pose3(T_est).inverse().AdjointMap(), np.eye(6)])
        e = gtsam.Pose3.Logmap(to_pose3(np.linalg.inv(T_i_j) @ T_est))
        return float(e @ np.linalg.solve(J @ joint @ J.T + covariance, e))

    def add_loop_closure(self, i: int, j: int, T_i_j: np.ndarray, covariance: np.ndarray) -> bool:
        """A verified loop closure between base poses (``T_i_j`` (4, 4), ``covariance`` (6, 6) in
        rot-trans order) behind a Huber kernel, if it passes the chi-square gate against the current
        estimate (where both keyframes are in it). Returns whether it was added."""
        cov = np.asarray(covariance, float)
        if cov.shape != (6, 6) or not np.isfinite(cov).all() or np.any(np.linalg.eigvalsh(cov) <= 0):
            raise ValueError("loop-closure covariance must be a finite positive-definite 6x6 matrix")
        if i in self._estimate and j in self._estimate:
            if self.closure_mahalanobis_sq(i, j, T_i_j, cov) > self.loop_gate_chi2:
                self.rejected_loop_closures += 1
                return False
        gaussian = gtsam.noiseModel.Gaussian.Covariance(cov)
        robust = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(self.loop_huber_k), gaussian
        )
        self.add_between(i, j, T_i_j, robust)
        return True

    def _add(self, factor: gtsam.NonlinearFactor) -> None:
        self._pending_graph.add(factor)
        self._graph.add(factor)

    # --- solving ---------------------------------------------------------------------------------
    def update(self, extra_iterations: int = 0) -> float:
        """Run iSAM2 on the factors and keyframes added since the last update (plus
        ``extra_iterations`` relinearization steps, e.g. after a loop closure), refresh the estimate and
        notify the listeners. Returns the update's wall time in seconds."""
        t0 = time.perf_counter()
        self._isam.update(self._pending_graph, self._pending_values)
        for _ in range(extra_iterations):
            self._isam.update()
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        est = self._isam.calculateEstimate()
        self._estimate = {k: est.atPose3(pose_key(k)).matrix() for k in self._ids}
        dt = time.perf_counter() - t0
        self.update_times_s.append(dt)
        self._notify()
        return dt

    def replace_estimate(self, poses: dict[int, np.ndarray], step_sigmas: np.ndarray) -> None:
        """Restart iSAM2 from an external optimum (global BA over every keyframe): the prior on the first
        keyframe at its new pose plus between-factors between consecutive keyframes at the relative
        poses of ``poses`` with ``step_sigmas`` (6,). The old odometry and loop-closure factors are
        dropped because the BA optimum already contains them (keeping them would count them twice).
        Listeners are notified."""
        missing = [k for k in self._ids if k not in poses]
        if missing:
            raise KeyError(f"replace_estimate lacks poses for keyframes {missing[:5]}")
        if self._pending_graph.size() or not self._pending_values.empty():
            raise RuntimeError("replace_estimate with factors pending: call update() first")
        self._isam = self._new_isam()
        self._graph = gtsam.NonlinearFactorGraph()
        ids = self._ids
        self._ids, self._estimate = [], {}
        for a, k in zip([None, *ids[:-1]], ids, strict=True):
            self.add_keyframe(k, poses[k])
            if a is not None:
                self.add_between(a, k, np.linalg.inv(poses[a]) @ poses[k], step_sigmas)
        self.update()

    # --- results ---------------------------------------------------------------------------------
    def poses(self) -> dict[int, np.ndarray]:
        """The optimized T_world_base (4, 4) of every keyframe (as of the last update)."""
        return {k: T.copy() for k, T in self._estimate.items()}

    def pose(self, kf_id: int) -> np.ndarray:
        if kf_id not in self._estimate:
            raise KeyError(f"keyframe {kf_id} has no optimized pose (not added, or update() not run)")
        return self._estimate[kf_id].copy()

    def factor_graph(self) -> gtsam.NonlinearFactorGraph:
        """A copy of every factor of the current problem (for global BA)."""
        g = gtsam.NonlinearFactorGraph()
        g.push_back(self._graph)
        return g

    def on_poses_updated(self, listener: PoseListener) -> None:
        """Register ``listener(dict[kf_id, T_world_base (4, 4)])``, called after every update."""
        self._listeners.append(listener)

    def _notify(self) -> None:
        poses = self.poses()
        for listener in self._listeners:
            listener(poses)
