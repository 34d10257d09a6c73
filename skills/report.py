"""Mission report folder: report.md plus the images a person checks after a mission.

``write_report`` is pure output: it takes what the mission produced (result, the robot's occupancy
grid, planned path, estimated trajectory, final camera view, relevancy heatmap) and, when the robot
was simulated, the evaluation the provider measured. It never decides anything.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from nav.occupancy import OccupancyGrid

PX_PER_CELL = 4  # occupancy image: 4 px per 5 cm cell


@dataclass
class MissionRecord:
    """What one mission produced, in the map frame.

    summary: the JSON result (``legs mission --json``). grid: the robot's occupancy grid or None.
    planned_path (M, 2) and trajectory (T, 2) xy in metres; true_trajectory (T, 4) rows (t monotonic s,
    x, y, yaw) from evaluation (simulation only; written as ``true_trajectory.csv``); final_rgb
    (H, W, 3) uint8 front camera view at the end; heatmap (H, W) float in [0, 1] relevancy of the
    query from that view; object_point (3,); goal_pose (x, y, yaw).
    """

    summary: dict[str, Any]
    grid: OccupancyGrid | None = None
    planned_path: np.ndarray | None = None
    trajectory: np.ndarray | None = None
    true_trajectory: np.ndarray | None = None
    final_rgb: np.ndarray | None = None
    heatmap: np.ndarray | None = None
    object_point: np.ndarray | None = None
    goal_pose: tuple[float, float, float] | None = None
    events: list[str] = field(default_factory=list)


def grid_image(rec: MissionRecord) -> np.ndarray:
    """(H, W, 3) RGB top-down view: unknown grey, free white, occupied black; planned path blue,
    estimated trajectory green, true trajectory (evaluation) orange, object red, goal arrow."""
    g = rec.grid
    assert g is not None
    data = np.flipud(g.data)  # row 0 = lowest y; images have y down
    img = np.full(data.shape + (3,), 160, np.uint8)
    img[data == 0] = 255
    img[data >= 50] = 0
    img = cv2.resize(img, None, fx=PX_PER_CELL, fy=PX_PER_CELL, interpolation=cv2.INTER_NEAREST)
    H = img.shape[0]

    def px(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, float).reshape(-1, 2)
        u = (xy[:, 0] - g.origin[0]) / g.resolution * PX_PER_CELL
        v = H - (xy[:, 1] - g.origin[1]) / g.resolution * PX_PER_CELL
        return np.stack([u, v], 1).round().astype(np.int32)

    for pts, colour in (
        (None if rec.true_trajectory is None else rec.true_trajectory[:, 1:3], (255, 150, 0)),
        (rec.trajectory, (0, 170, 0)),
        (rec.planned_path, (30, 80, 230)),
    ):
        if pts is not None and len(pts) > 1:
            cv2.polylines(img, [px(pts)], False, colour, 2, cv2.LINE_AA)
    if rec.object_point is not None:
        cv2.circle(img, tuple(px(rec.object_point[:2])[0]), 7, (220, 0, 0), -1)
    if rec.goal_pose is not None:
        x, y, yaw = rec.goal_pose
        a, b = px([x, y])[0], px([x + 0.4 * np.cos(yaw), y + 0.4 * np.sin(yaw)])[0]
        cv2.arrowedLine(img, tuple(a), tuple(b), (120, 0, 160), 2, tipLength=0.3)
    return img


def heatmap_overlay(rgb: np.ndarray, heat: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB: the camera image blended with the relevancy heatmap (turbo colour map)."""
    heat = cv2.resize(heat.astype(np.float32), (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)
    h8 = np.clip(heat * 255, 0, 255).astype(np.uint8)
    colour = cv2.cvtColor(cv2.applyColorMap(h8, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    return cv2.addWeighted(rgb, 0.5, colour, 0.5, 0)


def _save(path: Path, rgb: np.ndarray) -> str:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path.name


def write_report(rec: MissionRecord, out: Path | str) -> Path:
    """Write ``out/report.md``, ``out/result.json`` and the images; returns the report path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = rec.summary
    (out / "result.json").write_text(json.dumps(s, indent=2, default=_plain) + "\n")
    if rec.true_trajectory is not None:  # to compare with the map's tracking.csv (same clock)
        np.savetxt(
            out / "true_trajectory.csv", rec.true_trajectory, fmt="%.4f", delimiter=",",
            header="t,x,y,yaw", comments="",
        )  # fmt: skip
    lines = [
        f"# Mission: {s.get('query')!r}",
        "",
        f"- success: **{s.get('success')}** (error code `{s.get('error_code')}`)",
        f"- message: {s.get('message', '')}",
        f"- object point (map): {_fmt(s.get('object_point'))}, score {_fmt(s.get('score'))}",
        f"- final pose (robot estimate): {_fmt(s.get('final_pose'))}",
        f"- elapsed: {_fmt(s.get('elapsed_s'))} s",
    ]
    if s.get("distance_to_object_m") is not None:
        lines += [
            "",
            "## Evaluation (simulator ground truth, not seen by the robot)",
            f"- distance to the object (floor plane): {_fmt(s.get('distance_to_object_m'))} m",
            f"- facing error: {_fmt(s.get('facing_error_deg'))} deg",
            f"- object centre: {_fmt(s.get('gt_object_center'))}",
        ]
        if s.get("localization_error_m") is not None:
            lines.append(
                f"- the robot's final pose estimate is off by {_fmt(s.get('localization_error_m'))} m, "
                f"{_fmt(s.get('localization_error_deg'))} deg"
            )
    devices = s.get("device_diagnostics")
    if devices:
        lines += ["", "## Devices (emulator and link counters)", "", "```", json.dumps(devices, indent=1)]
        lines += ["```"]
    mapping = s.get("mapping")
    if mapping:
        lines += ["", "## Mapping (tracker and backend counters)", "", "```", json.dumps(mapping, indent=1)]
        lines += ["```"]
    phases = s.get("phases") or {}
    if phases:
        lines += ["", "## Phases", "", "| phase | seconds |", "|---|---|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in phases.items()]
    images = []
    if rec.final_rgb is not None:
        images.append(("Final front-camera view", _save(out / "final_view.png", rec.final_rgb)))
        if rec.heatmap is not None:
            images.append(
                ("Relevancy heatmap", _save(out / "heatmap.png", heatmap_overlay(rec.final_rgb, rec.heatmap)))
            )
    if rec.grid is not None:
        legend = "grey unknown, white free, black occupied; blue plan, green driven (estimate), orange true"
        images.append((f"Occupancy grid ({legend})", _save(out / "occupancy.png", grid_image(rec))))
        rec.grid.save_nav2(out / "map")
    for title, name in images:
        lines += ["", f"## {title}", "", f"![{title}]({name})"]
    steps = s.get("events") or []
    if steps:
        lines += [
            "",
            "## Skill steps",
            "",
            "```",
            *(f"[{t:6.1f}s] {ph:<8} {msg}" for t, ph, msg in steps),
            "```",
        ]
    if rec.events:
        lines += ["", "## Log", "", "```", *rec.events[-200:], "```"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, list | tuple | np.ndarray):
        return "(" + ", ".join(f"{float(x):.3f}" for x in v) + ")"
    return str(v)


def _plain(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
