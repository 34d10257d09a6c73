"""Trajectory error metrics: absolute trajectory error after Umeyama alignment, relative pose error.

Trajectories are (N, 4, 4) camera-to-world (or base-to-world) poses, matched by index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Alignment:
    """``x_ref ≈ scale * R @ x_est + t``; R (3, 3), t (3,)."""

    R: np.ndarray
    t: np.ndarray
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) points of the estimate's frame into the reference frame."""
        return self.scale * points @ self.R.T + self.t


@dataclass(frozen=True)
class ErrorStats:
    rmse: float
    mean: float
    median: float
    max: float

    @staticmethod
    def of(errors: np.ndarray) -> ErrorStats:
        return ErrorStats(
            rmse=float(np.sqrt(np.mean(errors**2))),
            mean=float(np.mean(errors)),
            median=float(np.median(errors)),
            max=float(np.max(errors)),
        )


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = False) -> Alignment:
    """Least-squares similarity (or rigid, if not ``with_scale``) transform taking (N, 3) ``src`` to
    ``dst`` (Umeyama 1991). Needs N >= 3 non-collinear points."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(
            f"umeyama needs two (N>=3, 3) arrays of equal shape, got {src.shape} and {dst.shape}"
        )
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1.0
    R = U @ D @ Vt
    scale = float(np.trace(np.diag(S) @ D) / np.mean(np.sum(xs**2, axis=1))) if with_scale else 1.0
    return Alignment(R=R, t=mu_d - scale * R @ mu_s, scale=scale)


def pose_alignment(est: np.ndarray, ref: np.ndarray) -> Alignment:
    """Rigid transform taking the (N, 4, 4) poses ``est`` onto ``ref`` using their orientations too:
    R is the rotation nearest to sum_i R_ref_i R_est_i^T, t = mean(p_ref - R p_est).

    For placing views (e.g. held-out frames) into the estimate's frame: a position-only fit
    (:func:`umeyama`) leaves the rotation about a straight trajectory's axis undetermined, so a view
    placed with it can look degrees away from where the map was built; the camera orientations fix it.
    """
    _check_pair(est, ref)
    M = np.einsum("nij,nkj->ik", ref[:, :3, :3], est[:, :3, :3])
    U, _, Vt = np.linalg.svd(M)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ D @ Vt
    return Alignment(R=R, t=(ref[:, :3, 3] - est[:, :3, 3] @ R.T).mean(0), scale=1.0)


def _check_pair(est: np.ndarray, ref: np.ndarray) -> None:
    if est.shape != ref.shape or est.ndim != 3 or est.shape[1:] != (4, 4):
        raise ValueError(
            f"trajectories must be two (N, 4, 4) arrays of equal shape, got {est.shape}, {ref.shape}"
        )
    if not (np.isfinite(est).all() and np.isfinite(ref).all()):
        raise ValueError("trajectories contain non-finite values")


def ate(est: np.ndarray, ref: np.ndarray, sim3: bool = False) -> tuple[ErrorStats, Alignment]:
    """Absolute trajectory error (m) of the positions of ``est`` against ``ref`` after aligning ``est``
    to ``ref`` with SE(3) (or Sim(3) when ``sim3``). Returns the error statistics and the alignment."""
    _check_pair(est, ref)
    align = umeyama(est[:, :3, 3], ref[:, :3, 3], with_scale=sim3)
    err = np.linalg.norm(align.apply(est[:, :3, 3]) - ref[:, :3, 3], axis=1)
    return ErrorStats.of(err), align


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angles (rad) of (..., 3, 3) rotations (atan2 form: exact near zero, unlike arccos)."""
    axis = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arctan2(0.5 * np.linalg.norm(axis, axis=-1), cos)


def rpe(est: np.ndarray, ref: np.ndarray, delta: int = 1) -> tuple[ErrorStats, ErrorStats]:
    """Relative pose error over pose pairs ``delta`` frames apart: (translation m, rotation deg)."""
    _check_pair(est, ref)
    if not 1 <= delta < len(est):
        raise ValueError(f"delta must be in [1, {len(est) - 1}], got {delta}")
    d_est = np.linalg.inv(est[:-delta]) @ est[delta:]
    d_ref = np.linalg.inv(ref[:-delta]) @ ref[delta:]
    E = np.linalg.inv(d_ref) @ d_est
    t_err = np.linalg.norm(E[:, :3, 3], axis=1)
    return ErrorStats.of(t_err), ErrorStats.of(np.degrees(rotation_angle(E[:, :3, :3])))
