"""``legs config check [robot.yaml]``: validate the robot description and print derived extrinsics."""

from __future__ import annotations

import argparse

import numpy as np

from hardware.config import DEFAULT_ROBOT_YAML, load_robot_config
from skills.cli import print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="robot.yaml tools")
    csub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)
    check = csub.add_parser("check", help="validate robot.yaml and print the derived camera extrinsics")
    check.add_argument("path", nargs="?", default=str(DEFAULT_ROBOT_YAML), help="robot.yaml to check")
    check.add_argument("--torso", type=float, default=0.0, help="torso height (m) for the extrinsics")
    check.add_argument("--json", action="store_true", help="print JSON on stdout")
    check.set_defaults(func=run_check)


def run_check(args: argparse.Namespace) -> int:
    cfg = load_robot_config(args.path)
    cams = []
    for cam in cfg.cameras:
        T = cfg.T_base_cam(cam.name, args.torso)
        cams.append(
            {
                "name": cam.name,
                "role": cam.role,
                "resolution": list(cam.resolution),
                "hfov_deg": round(cam.hfov_deg(), 2),
                "vfov_deg": round(cam.vfov_deg(), 2),
                "parent": cam.parent,
                "T_base_cam": np.round(T, 6).tolist(),
            }
        )
    if args.json:
        print_json({"path": str(args.path), "valid": True, "torso_height": args.torso, "cameras": cams})
        return 0
    print(f"{args.path}: valid ({cfg.robot.name}, {len(cfg.cameras)} cameras)")
    print(f"camera extrinsics (optical frame -> base_link) at torso height {args.torso:.3f} m:")
    for c in cams:
        T = np.array(c["T_base_cam"])
        view = T[:3, 2]
        print(
            f"  {c['name']:<6} {c['role']:<8} {c['resolution'][0]}x{c['resolution'][1]} "
            f"HFOV {c['hfov_deg']:.1f} deg  at xyz {np.round(T[:3, 3], 3).tolist()}  "
            f"looking {np.round(view, 3).tolist()}"
        )
    return 0
