"""``legs sim demo``: the robot drives a short traversal; its three cameras' images and a contact sheet.

Until the find-object mission exists this is ``make demo``: it shows the whole foundation working
together (scene, robot model, drivers over the emulated CAN bus and serial line, camera rendering,
recording) and writes what a person wants to look at.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import RigFrames
from sim.camera_rig import RigTruth
from sim.recording import RecordingSummary, record
from sim.scene import Scene

TILE_H = 180  # contact-sheet tile height (px)


def colorize_depth(depth: np.ndarray, max_m: float = 6.0) -> np.ndarray:
    """(H, W) metres -> (H, W, 3) uint8 RGB (turbo colour map, invalid pixels black)."""
    d8 = np.clip(depth / max_m * 255.0, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(d8, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[depth <= 0] = 0
    return rgb


def _tile(img: np.ndarray, label: str) -> np.ndarray:
    h, w = img.shape[:2]
    out = cv2.resize(img, (int(round(w * TILE_H / h)), TILE_H), interpolation=cv2.INTER_AREA)
    cv2.putText(out, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2, cv2.LINE_AA)
    cv2.putText(out, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def contact_sheet(captures: list[RigFrames], cameras: list[str]) -> np.ndarray:
    """Rows = captures; columns = each camera's RGB, then the first camera's depth. (H, W, 3) RGB."""
    rows = []
    for rig in captures:
        tiles = [_tile(rig.frames[c].rgb, f"{c} t={rig.stamp - captures[0].stamp:.1f}s") for c in cameras]
        tiles.append(_tile(colorize_depth(rig.frames[cameras[0]].depth), f"{cameras[0]} depth"))
        rows.append(np.hstack(tiles))
    width = max(r.shape[1] for r in rows)
    return np.vstack([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows])


def floor_plan(scene: Scene, path: list[tuple[float, float, float]], px_per_m: int = 60) -> np.ndarray:
    """Top-down plan (RGB): furniture footprints, objects, and the driven path (true poses)."""
    W, D = scene.room.size_m
    img = np.full((int(D * px_per_m) + 1, int(W * px_per_m) + 1, 3), 245, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return int(round(x * px_per_m)), int(round((D - y) * px_per_m))

    for f in scene.furniture:
        pts = np.array([px(*c) for c in f.footprint_corners()], np.int32)
        cv2.fillPoly(img, [pts], (170, 150, 120))
    for o in scene.objects:
        cv2.circle(img, px(o.pos[0], o.pos[1]), 4, (200, 30, 30), -1)
    if len(path) > 1:
        pts = np.array([px(x, y) for x, y, _ in path], np.int32)
        cv2.polylines(img, [pts], False, (30, 90, 220), 2)
        cv2.circle(img, px(*path[0][:2]), 6, (30, 160, 30), -1)
        x, y, yaw = path[-1]
        cv2.arrowedLine(img, px(x, y), px(x + 0.4 * np.cos(yaw), y + 0.4 * np.sin(yaw)), (0, 0, 0), 2)
    cv2.rectangle(img, (0, 0), (img.shape[1] - 1, img.shape[0] - 1), (60, 60, 60), 2)
    return img


def _save_rgb(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def run_demo(
    scene: Scene,
    cfg: RobotConfig,
    out: Path,
    *,
    duration_s: float = 30.0,
    capture_hz: float = 1.0,
    rows: int = 6,
) -> RecordingSummary:
    """Record ``duration_s`` of the scene's default traversal under ``out`` and write ``frames/``,
    ``contact_sheet.png`` (``rows`` captures evenly spaced) and ``floor_plan.png``."""
    captures: list[RigFrames] = []
    path: list[tuple[float, float, float]] = []

    def keep(frames: RigFrames, truth: RigTruth) -> None:
        captures.append(frames)
        path.append(truth.base_pose)

    summary = record(scene, cfg, out, capture_hz=capture_hz, max_duration_s=duration_s, on_capture=keep)
    frames_dir = out / "frames"
    frames_dir.mkdir()
    for i, rig in enumerate(captures):
        for name, f in rig.frames.items():
            _save_rgb(frames_dir / f"{i:03d}_{name}_rgb.png", f.rgb)
            _save_rgb(frames_dir / f"{i:03d}_{name}_depth.png", colorize_depth(f.depth))
    if captures:
        pick = np.unique(np.linspace(0, len(captures) - 1, min(rows, len(captures))).round().astype(int))
        _save_rgb(out / "contact_sheet.png", contact_sheet([captures[i] for i in pick], cfg.camera_names))
    _save_rgb(out / "floor_plan.png", floor_plan(scene, path))
    return summary
