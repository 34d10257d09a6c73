"""``legs sim ...``: scenes, rendering, recording, and the demo (evaluation-side tooling)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from skills.cli import UsageError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the simulated robot and rooms")
    ssub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)

    scenes = ssub.add_parser("scenes", help="list the bundled scenes with their objects' 3D boxes")
    scenes.add_argument("--json", action="store_true", help="print JSON on stdout")
    scenes.set_defaults(func=run_scenes)

    render = ssub.add_parser(
        "render",
        help="render the robot's cameras at one pose",
        description="Render the robot's cameras at a pose and write, per camera, <cam>_rgb.png, "
        "<cam>_depth.png (16-bit millimetres, 0 = invalid), <cam>_seg.png (16-bit object index + 1, "
        "0 = none), <cam>_pose.txt (4x4 camera-to-world, OpenCV optical frame), and intrinsics.json.",
    )
    render.add_argument(
        "--scene", required=True, help="scene name (see `legs sim scenes`) or a scene YAML path"
    )
    render.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    render.add_argument(
        "--pose",
        nargs=3,
        type=float,
        metavar=("X", "Y", "YAW"),
        help="base pose in the map frame: X, Y in metres, YAW in DEGREES (default: the scene's robot start)",
    )
    render.add_argument("--torso", type=float, default=None, help="torso height in metres (default: lowest)")
    render.add_argument("--camera", nargs="+", metavar="NAME", help="cameras to render (default: all)")
    render.add_argument(
        "--downscale", type=int, default=1, help="render at native resolution / N (default 1)"
    )
    render.add_argument("--shadows", action="store_true", help="render with shadows (slower)")
    render.set_defaults(func=run_render)

    rec = ssub.add_parser(
        "record",
        help="drive a scripted traversal and record it as a ROS 2 bag",
        description="Drive a scene traversal through the robot's drivers and record OUT/bag (rosbag2, "
        "MCAP: camera images, camera info, wheel odometry, torso joint state) and, kept apart for "
        "evaluation, the true poses in OUT/ground_truth. OUT must be new or empty.",
    )
    rec.add_argument("--scene", required=True, help="scene name or scene YAML path")
    rec.add_argument("--out", required=True, type=Path, help="output folder (new or empty)")
    rec.add_argument("--traversal", default=None, help="traversal name (default: the scene's default)")
    rec.add_argument("--capture-hz", type=float, default=5.0, help="camera capture rate (default 5)")
    rec.add_argument("--downscale", type=int, default=2, help="render at native resolution / N (default 2)")
    rec.add_argument("--max-duration", type=float, default=None, help="stop after this many seconds")
    rec.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    rec.set_defaults(func=run_record)

    demo = ssub.add_parser(
        "demo",
        help="drive a short traversal and write camera images and a contact sheet",
        description="The foundation demo: the robot drives part of the scene's default traversal through "
        "its drivers; writes OUT/frames/, OUT/contact_sheet.png, OUT/floor_plan.png and the recording.",
    )
    demo.add_argument("--scene", default="kitchen", help="scene name (default kitchen)")
    demo.add_argument("--out", default=Path("demo_out"), type=Path, help="output folder (new or empty)")
    demo.add_argument("--duration", type=float, default=30.0, help="seconds of driving (default 30)")
    demo.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    demo.set_defaults(func=run_demo_cmd)


def run_scenes(args: argparse.Namespace) -> int:
    from sim.ground_truth import object_boxes_3d
    from sim.scene import load_scene, scene_names

    out = []
    for name in scene_names():
        scene = load_scene(name)
        boxes = object_boxes_3d(scene)
        out.append(
            {
                "name": name,
                "area_m2": round(scene.room.area_m2, 3),
                "objects": [
                    {
                        "name": n,
                        "bbox_min": [round(float(v), 4) for v in lo],
                        "bbox_max": [round(float(v), 4) for v in hi],
                    }
                    for n, (lo, hi) in boxes.items()
                ],
            }
        )
    if args.json:
        print_json(out)
        return 0
    for s in out:
        print(f"{s['name']}: {s['area_m2']:.1f} m^2, {len(s['objects'])} objects")
        for o in s["objects"]:
            lo, hi = o["bbox_min"], o["bbox_max"]
            print(f"  {o['name']:<28} min {lo}  max {hi}")
    return 0


def run_render(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from hardware.config import load_robot_config
    from sim.camera_rig import SimCameraRig, check_downscale
    from sim.scene import load_scene
    from sim.world import PoseInCollision, SimWorld

    scene = load_scene(args.scene)
    robot = load_robot_config()
    cameras = args.camera or robot.camera_names
    for name in cameras:
        robot.camera(name)  # KeyError listing the valid cameras
    try:
        check_downscale(robot, args.downscale)
    except ValueError as e:
        raise UsageError(f"--downscale: {e}") from e
    t = robot.torso
    torso = t.min_height_m if args.torso is None else args.torso
    if not t.min_height_m <= torso <= t.max_height_m:
        raise UsageError(f"--torso {torso}: must be within [{t.min_height_m}, {t.max_height_m}] m")
    start = None
    if args.pose is not None:
        x, y, yaw_deg = args.pose
        start = (x, y, math.radians(yaw_deg))
    try:
        world = SimWorld(scene, robot, start=start, shadows=args.shadows)
    except PoseInCollision as e:
        raise UsageError(str(e)) from e
    with world:
        world.set_torso_height(torso)
        rig = SimCameraRig(world, robot, downscale=args.downscale, cameras=cameras)
        frames, truth = rig.capture_with_truth()
        args.out.mkdir(parents=True, exist_ok=True)
        intrinsics = {}
        for name in cameras:
            f = frames.frames[name]
            base = args.out / name
            cv2.imwrite(f"{base}_rgb.png", np.ascontiguousarray(f.rgb[:, :, ::-1]))
            depth_mm = np.clip(np.round(f.depth * 1000.0), 0, 65535).astype(np.uint16)
            cv2.imwrite(f"{base}_depth.png", depth_mm)
            cv2.imwrite(f"{base}_seg.png", (truth.seg[name] + 1).astype(np.uint16))
            np.savetxt(f"{base}_pose.txt", truth.T_world_cam[name], fmt="%.9f")
            h, w = f.depth.shape
            K = f.K
            intrinsics[name] = {
                "width": w,
                "height": h,
                "fx": float(K[0, 0]),
                "fy": float(K[1, 1]),
                "cx": float(K[0, 2]),
                "cy": float(K[1, 2]),
                "distortion": list(robot.camera(name).distortion),
            }
        (args.out / "intrinsics.json").write_text(json.dumps(intrinsics, indent=2) + "\n")
    x, y, yaw = truth.base_pose
    print(
        f"rendered {', '.join(cameras)} of scene {scene.name!r} at "
        f"({x:.3f}, {y:.3f}, {math.degrees(yaw):.1f} deg), torso {frames.torso_height:.3f} m -> {args.out}"
    )
    return 0


def _finish(summary, args: argparse.Namespace, extra: list[str]) -> int:
    from dataclasses import asdict

    if args.json:
        print_json(asdict(summary))
    else:
        print(
            f"{summary.scene}/{summary.traversal}: {summary.reason}; {summary.captures} captures in "
            f"{summary.duration_s:.1f} s, drove {summary.true_distance_m:.1f} m "
            f"(odometry {summary.odometry_distance_m:.1f} m), render {summary.render_ms_mean:.0f} ms/capture"
        )
        for line in [f"bag: {summary.bag}", f"ground truth: {summary.ground_truth}", *extra]:
            print(f"  {line}")
    return 0 if summary.completed or summary.reason == "time limit" else 1


def _load_for_recording(args: argparse.Namespace):
    from hardware.config import load_robot_config
    from sim.recording import prepare_out_dir
    from sim.scene import load_scene

    scene = load_scene(args.scene)
    cfg = load_robot_config()
    try:
        prepare_out_dir(args.out)
    except FileExistsError as e:
        raise UsageError(str(e)) from e
    return scene, cfg


def run_record(args: argparse.Namespace) -> int:
    from sim.recording import record

    scene, cfg = _load_for_recording(args)
    scene.traversal(args.traversal)  # unknown names list the valid ones before anything starts
    if args.capture_hz <= 0:
        raise UsageError(f"--capture-hz must be positive, got {args.capture_hz}")
    summary = record(
        scene,
        cfg,
        args.out,
        traversal=args.traversal,
        capture_hz=args.capture_hz,
        downscale=args.downscale,
        max_duration_s=args.max_duration,
    )
    return _finish(summary, args, [])


def run_demo_cmd(args: argparse.Namespace) -> int:
    from sim.demo import run_demo

    scene, cfg = _load_for_recording(args)
    summary = run_demo(scene, cfg, args.out, duration_s=args.duration)
    return _finish(
        summary,
        args,
        [f"contact sheet: {args.out / 'contact_sheet.png'}", f"floor plan: {args.out / 'floor_plan.png'}"],
    )
