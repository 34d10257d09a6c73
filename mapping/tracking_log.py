"""The tracking log: one row per tracked capture, saved with a map as ``tracking.csv``.

What went wrong in a map that came out rotated or doubled is in the order of events: which capture
lost visual odometry, what stood in for it (wheel odometry, a held pose, a relocalization), which
keyframes closed loops, and where the backend finally put each keyframe. Columns:

- ``stamp`` (s, the capture clock); ``x, y, yaw`` the tracker's T_world_base (map frame, m / rad,
  before any backend correction); ``odom_x, odom_y, odom_yaw`` the wheel pose at the stamp (odom
  frame; empty when no reading covered it);
- ``source`` (init / vo / wheel / hold), ``loss_reason`` (why VO was lost; empty when not),
  ``segment`` (the tracker's segment count), ``keyframe_reason`` (empty unless a tracker keyframe),
  ``inlier_ratio``;
- ``backend_keyframe`` (its id when the capture became one), ``opt_x, opt_y, opt_yaw`` (the backend's
  optimized pose of that keyframe when the log was written), ``loop_matches`` (space-separated older
  keyframe ids this keyframe closed accepted loops with).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.diff_drive import planar
from mapping.tracking import TrackResult

COLUMNS = (
    "stamp", "x", "y", "yaw", "odom_x", "odom_y", "odom_yaw", "source", "loss_reason", "segment",
    "keyframe_reason", "inlier_ratio", "backend_keyframe", "opt_x", "opt_y", "opt_yaw", "loop_matches",
)  # fmt: skip


@dataclass(frozen=True)
class TrackRecord:
    """One tracked capture (see the module docstring): poses as planar (x, y, yaw)."""

    stamp: float
    pose: tuple[float, float, float]
    odom: tuple[float, float, float] | None
    source: str
    loss_reason: str | None
    segment: int
    keyframe_reason: str | None
    inlier_ratio: float
    backend_keyframe: int | None

    @classmethod
    def of(
        cls, result: TrackResult, T_odom_base: np.ndarray | None, backend_keyframe: int | None
    ) -> TrackRecord:
        """The record of a tracker ``result``, the wheel pose T_odom_base (4, 4) at its stamp (or None)
        and the backend keyframe id it became (or None)."""
        kf = result.keyframe
        return cls(
            stamp=float(result.stamp),
            pose=planar(result.T_world_base),
            odom=None if T_odom_base is None else planar(T_odom_base),
            source=result.source,
            loss_reason=result.loss_reason,
            segment=int(result.segment),
            keyframe_reason=kf.reason if kf.is_keyframe else None,
            inlier_ratio=float(result.inlier_ratio),
            backend_keyframe=backend_keyframe,
        )


def write_tracking_csv(
    records: Iterable[TrackRecord],
    optimized: Mapping[int, np.ndarray],
    loops: Iterable[tuple[int, int]],
    path: Path | str,
) -> Path:
    """Write the log to ``path``. optimized: backend keyframe id -> T_world_base (4, 4); loops:
    accepted loop closures as (match, query) keyframe ids."""
    matches: dict[int, list[int]] = {}
    for match, query in loops:
        matches.setdefault(int(query), []).append(int(match))
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in records:
            kf = r.backend_keyframe
            opt = planar(optimized[kf]) if kf is not None and kf in optimized else None
            w.writerow(
                [
                    f"{r.stamp:.4f}", *(f"{v:.4f}" for v in r.pose),
                    *(("",) * 3 if r.odom is None else (f"{v:.4f}" for v in r.odom)),
                    r.source, r.loss_reason or "", r.segment, r.keyframe_reason or "",
                    f"{r.inlier_ratio:.3f}",
                    "" if kf is None else kf, *(("",) * 3 if opt is None else (f"{v:.4f}" for v in opt)),
                    " ".join(map(str, matches.get(kf, []))) if kf is not None else "",
                ]
            )  # fmt: skip
    return path
