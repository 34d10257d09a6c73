"""2D occupancy grid from the Gaussian map, footprint inflation, and Nav2 map files (PGM + YAML).

Frames: the grid lies in the ``map`` frame (z up, floor z = 0). Cell (row, col) covers
``x in [x0 + col * res, x0 + (col + 1) * res)`` and ``y in [y0 + row * res, y0 + (row + 1) * res)``:
row grows with y, col with x. Values: -1 unknown, 0 free, 100 occupied (ROS ``OccupancyGrid``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import yaml

from hardware.config import Navigation

UNKNOWN, FREE, OCCUPIED = -1, 0, 100

# Nav2 trinary PGM shades (map_saver's): free white-ish, occupied black, unknown grey.
_PGM_FREE, _PGM_OCCUPIED, _PGM_UNKNOWN = 254, 0, 205
_SPLAT_CHUNK = 1 << 21  # Gaussian-cell pairs per vectorized splat step (~100 MB of temporaries)
# Thresholds on occ = (255 - shade) / 255 that Nav2's map_saver writes for trinary maps (ROS 1 and
# Nav2 >= 2025): the unknown grey 205 has occ 0.196, so free_thresh must sit at or below it or
# Nav2 loads unknown space as free.
_OCCUPIED_THRESH, _FREE_THRESH = 0.65, 0.196


class GaussianCloud(Protocol):
    """What the grid needs from a splat snapshot (``mapping.splat.model.GaussianSnapshot``).

    means (N, 3) map frame; scales (N, 3) linear std-devs along the Gaussian's axes; opacities (N,)
    in [0, 1]; quats (N, 4) wxyz rotating the axes into the map frame.
    """

    means: np.ndarray
    scales: np.ndarray
    opacities: np.ndarray
    quats: np.ndarray


@dataclass
class OccupancyGrid:
    """data (H, W) int8 in {-1, 0, 100}; resolution m/cell; origin (x0, y0) = corner of cell (0, 0)."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float]

    def __post_init__(self) -> None:
        self.data = np.asarray(self.data)
        if self.data.ndim != 2 or self.data.dtype != np.int8:
            raise ValueError(f"data must be a 2D int8 array, got {self.data.dtype} {self.data.shape}")
        bad = ~np.isin(self.data, (UNKNOWN, FREE, OCCUPIED))
        if bad.any():
            raise ValueError(f"data holds values other than -1/0/100, e.g. {int(self.data[bad][0])}")
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0, got {self.resolution}")
        self.origin = (float(self.origin[0]), float(self.origin[1]))

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid in the map frame."""
        h, w = self.data.shape
        x0, y0 = self.origin
        return x0, y0, x0 + w * self.resolution, y0 + h * self.resolution

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """xy (..., 2) map-frame metres -> (..., 2) int (row, col); may lie outside the grid."""
        xy = np.asarray(xy, float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """rc (..., 2) (row, col) -> (..., 2) xy of the cell centres."""
        rc = np.asarray(rc, float)
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """rc (..., 2) -> (...) bool: the cell lies inside the grid."""
        rc = np.asarray(rc)
        h, w = self.data.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)

    def values_at(self, xy: np.ndarray) -> np.ndarray:
        """xy (..., 2) -> (...) int8 cell values; points outside the grid read as unknown."""
        return self.lookup(self.data, xy, UNKNOWN)

    def lookup(self, field: np.ndarray, xy: np.ndarray, outside: float | int = 0) -> np.ndarray:
        """Values of ``field`` (H, W), a per-cell array of this grid, at points xy (..., 2): (...) of
        ``field``'s dtype, ``outside`` for points off the grid."""
        rc = self.world_to_cell(xy)
        inside = self.in_bounds(rc)
        out = np.full(rc.shape[:-1], outside, field.dtype)
        out[inside] = field[rc[inside][:, 0], rc[inside][:, 1]]
        return out

    def clearance(self) -> np.ndarray:
        """(H, W) float: distance (m) from each FREE cell's centre to the nearest non-free cell's
        (occupied or unknown; 0 on non-free cells). Cells beyond the grid's edge count as free."""
        free = (self.data == FREE).astype(np.uint8)
        return cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * self.resolution

    def inflate(self, radius_m: float) -> OccupancyGrid:
        """A copy where every known cell whose centre lies within ``radius_m`` of an occupied cell's
        centre is occupied (the robot's centre may not go there). Unknown cells stay unknown."""
        if radius_m < 0:
            raise ValueError(f"radius_m must be >= 0, got {radius_m}")
        occupied = self.data == OCCUPIED
        if not occupied.any() or radius_m == 0:
            return OccupancyGrid(self.data.copy(), self.resolution, self.origin)
        # Distance (in cells) from every cell to the nearest occupied cell (the zeros of the input).
        dist = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        out = self.data.copy()
        out[(dist * self.resolution <= radius_m) & (self.data == FREE)] = OCCUPIED
        return OccupancyGrid(out, self.resolution, self.origin)

    def save_nav2(self, stem: str | Path) -> tuple[Path, Path]:
        """Write ``stem.pgm`` (P5, trinary shades) and ``stem.yaml`` (Nav2 map_server format).

        Image row 0 is the top of the map (largest y), as in Nav2; ``origin`` is the map-frame pose of
        the lower-left pixel. Returns (pgm path, yaml path).
        """
        stem = Path(stem)
        pgm, meta = stem.with_suffix(".pgm"), stem.with_suffix(".yaml")
        img = np.full(self.data.shape, _PGM_UNKNOWN, np.uint8)
        img[self.data == FREE] = _PGM_FREE
        img[self.data == OCCUPIED] = _PGM_OCCUPIED
        if not cv2.imwrite(str(pgm), np.flipud(img), [cv2.IMWRITE_PXM_BINARY, 1]):
            raise OSError(f"cannot write {pgm}")
        doc = {
            "image": pgm.name,
            "mode": "trinary",
            "resolution": float(self.resolution),
            "origin": [self.origin[0], self.origin[1], 0.0],
            "negate": 0,
            "occupied_thresh": _OCCUPIED_THRESH,
            "free_thresh": _FREE_THRESH,
        }
        meta.write_text(yaml.safe_dump(doc, sort_keys=False))
        return pgm, meta

    @classmethod
    def load_nav2(cls, yaml_path: str | Path) -> OccupancyGrid:
        """Read a Nav2 map YAML (trinary mode) and its image, thresholded as Nav2's map_server does."""
        yaml_path = Path(yaml_path)
        doc = yaml.safe_load(yaml_path.read_text())
        if not isinstance(doc, dict):
            raise ValueError(f"{yaml_path}: not a Nav2 map YAML (expected a mapping)")
        missing = [k for k in ("image", "resolution", "origin") if k not in doc]
        if missing:
            raise ValueError(f"{yaml_path}: missing keys {missing}")
        mode = doc.get("mode", "trinary")
        if mode != "trinary":
            raise ValueError(f"{yaml_path}: mode {mode!r} is not supported (only 'trinary')")
        if float(doc["origin"][2]) != 0.0:
            raise ValueError(f"{yaml_path}: rotated maps (origin yaw {doc['origin'][2]}) are not supported")
        image = Path(doc["image"])
        image = image if image.is_absolute() else yaml_path.parent / image
        img = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"{yaml_path}: cannot read image {image}")
        shade = np.flipud(img).astype(np.float64) / 255.0
        occ = shade if int(doc.get("negate", 0)) else 1.0 - shade
        data = np.full(img.shape, UNKNOWN, np.int8)
        data[occ > float(doc.get("occupied_thresh", _OCCUPIED_THRESH))] = OCCUPIED
        data[occ < float(doc.get("free_thresh", _FREE_THRESH))] = FREE
        return cls(data, float(doc["resolution"]), (float(doc["origin"][0]), float(doc["origin"][1])))


def _rotation_matrices(quats: np.ndarray) -> np.ndarray:
    """quats (N, 4) wxyz (any norm) -> (N, 3, 3)."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True).clip(1e-12)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _footprints(
    cov_xy: np.ndarray, k_sigma: float, res: float, max_radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ellipses that cover the cells each Gaussian's ``k_sigma`` xy ellipse touches.

    cov_xy (N, 2, 2) -> (axes (N, 2, 2) unit principal axes as columns, semi (N, 2) semi-axis
    lengths in m): ``k_sigma`` std-devs grown by half a cell (so a thin wall Gaussian lying between
    cell centres still marks its cells), capped at ``max_radius_m``.
    """
    lam, axes = np.linalg.eigh(cov_xy)
    semi = np.minimum(k_sigma * np.sqrt(lam.clip(0)) + res / 2, max_radius_m)
    return axes, semi


def _count_within(grid: OccupancyGrid, xy: np.ndarray, radius_m: float) -> np.ndarray:
    """(H, W) int32: how many of the points ``xy`` (N, 2) lie in a cell whose centre is within
    ``radius_m`` (rounded to whole cells) of each cell's centre; each point counts once per cell."""
    h, w = grid.data.shape
    rc = grid.world_to_cell(xy)
    rc = rc[grid.in_bounds(rc)]
    per_cell = np.bincount(rc[:, 0] * w + rc[:, 1], minlength=h * w).reshape(h, w).astype(np.float32)
    r = int(np.floor(radius_m / grid.resolution + 0.5))
    off = np.arange(-r, r + 1)
    disc = (off[:, None] ** 2 + off[None, :] ** 2 <= r * r + 1e-6).astype(np.float32)
    summed = cv2.filter2D(per_cell, -1, disc, borderType=cv2.BORDER_CONSTANT)
    return np.rint(summed).astype(np.int32)


def _splat(
    grid: OccupancyGrid, target: np.ndarray, means_xy: np.ndarray, axes: np.ndarray, semi: np.ndarray
) -> None:
    """Add 1 to ``target`` (H, W) int32 on the cells whose centres lie inside each of the ellipses
    (means_xy (N, 2), axes (N, 2, 2) unit column axes, semi (N, 2) m); each mean's cell always."""
    if len(means_xy) == 0:
        return
    rc = grid.world_to_cell(means_xy)
    # Half-width of each ellipse's bounding box along x and y, in cells.
    half_xy = np.sqrt(((axes * semi[:, None, :]) ** 2).sum(axis=2))  # (N, 2): x, y
    span = np.ceil(half_xy.max(axis=1) / grid.resolution).astype(np.int64)
    # Group by footprint size so each group is dense (n, (2s+1)^2) work, in chunks to bound memory.
    for s in np.unique(span):
        off = np.arange(-s, s + 1)
        group = np.flatnonzero(span == s)
        step = max(1, _SPLAT_CHUNK // len(off) ** 2)
        for start in range(0, len(group), step):
            idx = group[start : start + step]
            _splat_group(grid, target, off, rc[idx], means_xy[idx], axes[idx], semi[idx])


def _splat_group(
    grid: OccupancyGrid,
    target: np.ndarray,
    off: np.ndarray,
    rc: np.ndarray,
    means_xy: np.ndarray,
    axes: np.ndarray,
    semi: np.ndarray,
) -> None:
    """One chunk of :func:`_splat`: n ellipses tested on the len(off)^2 cells around their cells."""
    h, w = target.shape
    dr, dc = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    ox, oy = (dc * grid.resolution).astype(np.float32), (dr * grid.resolution).astype(np.float32)
    # Cell-centre offset from the mean, projected on each axis and scaled by its semi-axis:
    # u_i = ((c0 - mean) + (ox, oy)) . axis_i / semi_i, expanded so the (n, K) work is two FMAs.
    b = (grid.cell_to_world(rc) - means_xy).astype(np.float32)  # (n, 2)
    a = (axes / semi[:, None, :]).astype(np.float32)  # (n, 2, 2): columns axis_i / semi_i
    m2 = np.zeros((len(rc), len(dr)), np.float32)
    for i in range(2):
        ax, ay = a[:, 0, i : i + 1], a[:, 1, i : i + 1]
        m2 += ((b[:, 0:1] * ax + b[:, 1:2] * ay) + ox * ax + oy * ay) ** 2
    inside = (m2 <= 1.0) | ((dr == 0) & (dc == 0))
    rows, cols = rc[:, 0:1] + dr, rc[:, 1:2] + dc  # (n, K)
    inside &= (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    flat = rows[inside] * w + cols[inside]  # bincount: ~2x faster than np.add.at here
    target += np.bincount(flat, minlength=h * w).reshape(h, w).astype(target.dtype)


def grid_from_gaussians(
    snapshot: GaussianCloud,
    nav_cfg: Navigation,
    *,
    free_xy: np.ndarray | None = None,
    bounds: tuple[float, float, float, float] | None = None,
) -> OccupancyGrid:
    """Raw (uninflated) occupancy grid from a Gaussian map.

    A Gaussian with opacity >= ``nav_cfg.min_opacity`` whose vertical extent (mean z +-
    ``extent_sigma`` std-devs, from its rotated covariance) meets ``nav_cfg.obstacle_band_m`` marks
    the cells of its xy footprint (the ``extent_sigma`` ellipse, semi-axes capped at
    ``obstacle_splat_radius_m``) occupied; one entirely below the band, or with its mean below
    ``floor_max_z_m`` whatever its size (the floor), marks its footprint (capped at
    ``floor_splat_radius_m``) free; one entirely above the band (ceiling) is ignored. A cell is
    occupied when ``min_obstacle_gaussians`` obstacle footprints cover it, or one does and that many
    obstacle Gaussians are centred within ``obstacle_cluster_m`` of it: surfaces are covered many
    times over and a thin shelf board's edge seen from afar carries a line of sparse seeds (both
    count), while a lone floater (it does not), inflated by the footprint, would wall off a passage.

    ``free_xy`` (M, 2): places the robot's centre has been; a disc of
    ``nav_cfg.trail_free_radius_m`` around each is free where no Gaussian says occupied (the floor
    under the robot is never in view). Occupied evidence wins over free. Cells nothing observed stay
    unknown.

    ``bounds`` (xmin, ymin, xmax, ymax) in metres; default: the kept Gaussians and ``free_xy``
    padded so their footprints fit. The origin snaps to the
    resolution so grids of one map line up.
    """
    res = nav_cfg.grid_resolution_m
    band_lo, band_hi = nav_cfg.obstacle_band_m
    k = nav_cfg.extent_sigma
    means = np.asarray(snapshot.means, np.float64).reshape(-1, 3)
    scales = np.asarray(snapshot.scales, np.float64).reshape(-1, 3)
    opac = np.asarray(snapshot.opacities, np.float64).reshape(-1)
    quats = np.asarray(snapshot.quats, np.float64).reshape(-1, 4)
    if not (len(means) == len(scales) == len(opac) == len(quats)):
        raise ValueError(
            f"snapshot arrays disagree in length: means {len(means)}, scales {len(scales)}, "
            f"opacities {len(opac)}, quats {len(quats)}"
        )
    free_xy = np.zeros((0, 2)) if free_xy is None else np.asarray(free_xy, np.float64).reshape(-1, 2)

    keep = (opac >= nav_cfg.min_opacity) & np.isfinite(means).all(axis=1)
    means, scales, quats = means[keep], scales[keep], quats[keep]
    R = _rotation_matrices(quats)
    RS = R * np.abs(scales)[:, None, :]  # columns scaled: cov = RS RS^T
    cov = RS @ RS.transpose(0, 2, 1)  # (N, 3, 3) map frame
    z_half = k * np.sqrt(cov[:, 2, 2])
    z_lo, z_hi = means[:, 2] - z_half, means[:, 2] + z_half
    # Floor: entirely below the band, or centred on the floor whatever its size (depth seeds start
    # round, several cm across; the floor is the only surface at z ~ 0).
    floor = (z_hi < band_lo) | (means[:, 2] < nav_cfg.floor_max_z_m)
    obstacle = ~floor & (z_hi >= band_lo) & (z_lo <= band_hi)

    if bounds is None:
        pts = np.vstack([means[obstacle | floor, :2], free_xy])
        if len(pts) == 0:
            raise ValueError("no bounds given and nothing to bound: no kept Gaussians and no free_xy")
        pad = max(nav_cfg.floor_splat_radius_m, nav_cfg.trail_free_radius_m) + 2 * res
        bounds = (*(pts.min(axis=0) - pad), *(pts.max(axis=0) + pad))
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    if not (xmax > xmin and ymax > ymin):
        raise ValueError(f"bounds must be (xmin, ymin, xmax, ymax) with max > min, got {bounds}")
    x0, y0 = np.floor(xmin / res) * res, np.floor(ymin / res) * res
    w, h = int(np.ceil((xmax - x0) / res)), int(np.ceil((ymax - y0) / res))
    grid = OccupancyGrid(np.full((h, w), UNKNOWN, np.int8), res, (x0, y0))

    occupied = np.zeros((h, w), np.int32)  # obstacle Gaussians covering each cell
    free = np.zeros((h, w), np.int32)
    for target, sel, cap in (
        (occupied, obstacle, nav_cfg.obstacle_splat_radius_m),
        (free, floor, nav_cfg.floor_splat_radius_m),
    ):
        axes, semi = _footprints(cov[sel, :2, :2], k, res, cap)
        _splat(grid, target, means[sel, :2], axes, semi)
    nearby = _count_within(grid, means[obstacle, :2], nav_cfg.obstacle_cluster_m)
    if len(free_xy):
        discs = np.full((len(free_xy), 2), nav_cfg.trail_free_radius_m)
        _splat(grid, free, free_xy, np.broadcast_to(np.eye(2), (len(free_xy), 2, 2)), discs)
    grid.data[free > 0] = FREE
    need = nav_cfg.min_obstacle_gaussians
    grid.data[(occupied >= need) | ((occupied > 0) & (nearby >= need))] = OCCUPIED
    return grid
