"""``legs ros2 ...``: the skill as ROS 2 nodes (docs/ros2.md).

- ``legs ros2 robot --scene NAME``: the robot side (sensors out, cmd_vel / torso in) on the robot kind
  ``--robot`` (default ``sim``, the MuJoCo robot with emulated drives; see skills/robots.py).
- ``legs ros2 mapper``: the mapper side (mapping, language field, the ``/find_object`` action).
- ``legs ros2 launch --scene NAME``: both, as two processes on one ROS domain.
- ``legs ros2 find "TEXT" [--timeout S] --json``: send a goal, print feedback to stderr and the result.

Every command takes ``--domain-id N`` (default robot.yaml ``ros2.domain_id``); discovery stays within
robot.yaml ``ros2.discovery_range`` (LOCALHOST by default).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from hardware.config import DEFAULT_ROBOT_YAML, RobotConfig, load_robot_config
from skills.cli import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, UsageError, print_json

MAPPER_NICE = 10  # niceness of the mapper side under `legs ros2 launch`


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ros2", help="run the skill as ROS 2 nodes (robot side, mapper side, action client)")
    rsub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: robot.yaml ros2.domain_id)")
        q.add_argument("--robot-yaml", default=str(DEFAULT_ROBOT_YAML), help="robot description to use")

    def robot_args(q: argparse.ArgumentParser) -> None:
        q.add_argument("--scene", help="scene of the simulated robot (legs sim scenes)")
        q.add_argument("--robot", default="sim", help="robot kind (legs.robots entry point; default sim)")
        q.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "YAW_DEG"), help="sim start pose")
        q.add_argument(
            "--downscale", type=int, default=4, help="sim cameras render at native / N (default 4)"
        )

    robot = rsub.add_parser("robot", help="the robot side: cameras, odometry, torso out; cmd_vel, torso in")
    robot_args(robot)
    common(robot)
    robot.set_defaults(func=run_robot)

    mapper = rsub.add_parser("mapper", help="the mapper side: mapping, language field, /find_object action")
    mapper.add_argument("--workdir", type=Path, help="trainer files (default: a temporary folder)")
    common(mapper)
    mapper.set_defaults(func=run_mapper)

    launch = rsub.add_parser("launch", help="robot side and mapper side as two processes")
    robot_args(launch)
    launch.add_argument("--workdir", type=Path, help="the mapper's trainer files (default: temporary)")
    common(launch)
    launch.set_defaults(func=run_launch)

    find = rsub.add_parser("find", help="send a find_object goal and print the result")
    find.add_argument("text", help='what to find, e.g. "stain remover spray"')
    find.add_argument("--timeout", type=float, default=0.0, help="mission limit in s (default: the skill's)")
    find.add_argument("--standoff", type=float, default=0.0, help="stop this far from the object (m)")
    find.add_argument("--no-explore", action="store_true", help="do not explore when the object is not found")
    find.add_argument("--server-wait", type=float, default=30.0, help="wait this long for the server (s)")
    find.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    common(find)
    find.set_defaults(func=run_find)


def _config(args: argparse.Namespace) -> RobotConfig:
    return load_robot_config(args.robot_yaml)


def _stop_on_signals() -> threading.Event:
    """An event set by SIGINT / SIGTERM (the main loop then shuts down in order)."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def run_robot(args: argparse.Namespace) -> int:
    import rclpy

    from hardware.ros2_robot import RobotNode, init_ros
    from skills.robots import open_robot

    cfg = _config(args)
    if args.robot == "sim" and not args.scene:
        raise UsageError("legs ros2 robot --robot sim needs --scene NAME (see `legs sim scenes`)")
    options: dict = {"downscale": args.downscale}
    if args.scene:
        options["scene"] = args.scene
    if args.start:
        x, y, yaw_deg = args.start
        options["start"] = (x, y, math.radians(yaw_deg))
    stop = _stop_on_signals()
    domain = init_ros(cfg, args.domain_id)
    try:
        with open_robot(args.robot, cfg, **options) as session:
            node = RobotNode(cfg, session.base, session.torso, session.rig)
            node.get_logger().info(
                f"robot side up: {session.name} on ROS domain {domain} ({cfg.ros2.discovery_range})"
            )
            node.run(stop)
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return EXIT_OK


def run_mapper(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from hardware.ros2_robot import init_ros
    from skills.ros2.mapper_node import build_mapper

    cfg = _config(args)
    stop = _stop_on_signals()
    domain = init_ros(cfg, args.domain_id)
    with tempfile.TemporaryDirectory(prefix="legs-mapper-") as tmp:
        workdir = args.workdir or Path(tmp)
        client, mapper = build_mapper(cfg, workdir)
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(client)
        executor.add_node(mapper)
        spinner = threading.Thread(target=executor.spin, name="ros2-mapper-spin", daemon=True)
        spinner.start()
        mapper.get_logger().info(f"mapper side up on ROS domain {domain}: serving /find_object")
        try:
            stop.wait()
        finally:
            mapper.skill.cancel()  # a running goal stops the robot and returns CANCELED
            client.base.stop()
            executor.shutdown(timeout_sec=5.0)
            spinner.join(timeout=5.0)
            mapper.world.close()
            rclpy.try_shutdown()
    return EXIT_OK


def run_launch(args: argparse.Namespace) -> int:
    cfg = _config(args)
    if not args.scene:
        raise UsageError("legs ros2 launch needs --scene NAME (see `legs sim scenes`)")
    domain = cfg.ros2.domain_id if args.domain_id is None else args.domain_id
    legs = [sys.executable, "-m", "skills", "ros2"]
    shared = ["--domain-id", str(domain), "--robot-yaml", args.robot_yaml]
    robot = [*legs, "robot", "--robot", args.robot, "--scene", args.scene, "--downscale", str(args.downscale)]
    if args.start:
        robot += ["--start", *map(str, args.start)]
    mapper = [*legs, "mapper"] + (["--workdir", str(args.workdir)] if args.workdir else [])
    stop = _stop_on_signals()
    # On one machine the robot side's real-time loops (drive and torso drivers) must win the CPU over
    # mapping, as they would on separate computers: the mapper side runs niced.
    procs = [
        subprocess.Popen(robot + shared),
        subprocess.Popen(mapper + shared, preexec_fn=lambda: os.nice(MAPPER_NICE)),  # noqa: PLW1509
    ]
    print(
        f"legs ros2 launch: robot pid {procs[0].pid}, mapper pid {procs[1].pid}, ROS domain {domain}",
        file=sys.stderr,
    )
    try:
        while not stop.is_set() and all(p.poll() is None for p in procs):
            stop.wait(0.2)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    if stop.is_set():
        return EXIT_INTERRUPTED
    failed = [p.returncode for p in procs if p.returncode]
    return EXIT_FAILED if failed else EXIT_OK


def run_find(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from hardware.ros2_robot import init_ros
    from skills.ros2.action_client import FindObjectClient
    from skills.ros2.protocol import goal_problem

    cfg = _config(args)
    problem = goal_problem(args.text, args.standoff, args.timeout, cfg.ros2.max_query_length)
    if problem:
        raise UsageError(problem)
    cancel = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: cancel.set())
    init_ros(cfg, args.domain_id)
    node = Node("legs_find_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    t0 = time.monotonic()

    def on_feedback(f: dict) -> None:
        score = "-" if f["best_score"] is None else f"{f['best_score']:.2f}"
        left = "" if f["distance_remaining"] is None else f", {f['distance_remaining']:.1f} m to go"
        print(
            f"[{time.monotonic() - t0:6.1f} s] {f['phase']:<8} {f['message']} (score {score}, "
            f"{f['gaussians']} Gaussians{left})",
            file=sys.stderr,
        )

    try:
        client = FindObjectClient(node)
        if not client.wait_for_server(args.server_wait):
            where = f"is `legs ros2 mapper` running on ROS domain {node.context.get_domain_id()}?"
            print(
                f"legs: error: no /find_object server within {args.server_wait} s ({where})", file=sys.stderr
            )
            return EXIT_FAILED
        out = client.find(
            args.text,
            standoff_m=args.standoff,
            explore_if_not_found=not args.no_explore,
            timeout_s=args.timeout,
            on_feedback=on_feedback,
            cancel=cancel,
        )
    finally:
        # Join the spin thread before the node goes: a spinning thread alive at interpreter exit
        # aborts the process in rclpy's C++ layer ("terminate called without an active exception").
        executor.shutdown(timeout_sec=5.0)
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        print_json(out)
    else:
        print(f"{out['status']}: {out['error_code']}: {out['error_msg']}")
    if cancel.is_set():
        return EXIT_INTERRUPTED
    return EXIT_OK if out["success"] else EXIT_FAILED
