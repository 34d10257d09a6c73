"""Frame latency and bandwidth from the robot side to the mapper side over ROS 2 (Fast DDS, localhost).

The robot side runs in its own process; this process is the mapper side's :class:`RobotClient`,
which reassembles every capture (all cameras' colour, depth and camera info) and records, per
capture, latency = arrival of its last message (this clock) - capture stamp, plus the image bytes
received. Two robot sides:

- ``fake``: a RobotNode on the test fakes (tests/ros2_fakes.py), images generated before the stamp is
  taken, so the latency is the link's alone (conversion, DDS, reassembly); at native / 4 (the mapping
  resolution: 212x120 + 2 x 320x180) and native (848x480 + 2 x 1280x720);
- ``sim``: ``legs ros2 robot --scene kitchen`` (the MuJoCo robot, native / 4): the stamp is the
  exposure, so the latency includes rendering the three cameras.

Publishing rate: robot.yaml ``ros2.camera_rate_hz``. Run ``python benchmarks/bench_ros2.py`` or
``pytest benchmarks/bench_ros2.py -m slow -s``.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent


def measure(robot_cmd: list[str], domain: int, seconds: float, warmup_s: float = 3.0) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from hardware.config import load_robot_config
    from hardware.ros2_robot import init_ros
    from skills.ros2.robot_adapter import RobotClient

    cfg = load_robot_config()
    robot = subprocess.Popen(
        robot_cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    init_ros(cfg, domain)
    client = RobotClient(cfg)
    ex = SingleThreadedExecutor()
    ex.add_node(client)
    threading.Thread(target=ex.spin, daemon=True).start()
    try:
        deadline = time.monotonic() + 120
        while client.stats.captures == 0:  # the robot side is up and streaming
            if time.monotonic() > deadline or robot.poll() is not None:
                raise RuntimeError(
                    f"no capture from {robot_cmd}: {robot.stderr.read()[-2000:] if robot.poll() else ''}"
                )
            time.sleep(0.1)
        time.sleep(warmup_s)
        st = client.stats
        n0, b0, l0, t0 = st.captures, st.image_bytes, len(st.latencies), time.monotonic()
        time.sleep(seconds)
        n1, b1, t1 = st.captures, st.image_bytes, time.monotonic()
        lat = np.array(st.latencies[l0:]) * 1000.0
        sample = client.rig.capture()
    finally:
        ex.shutdown(timeout_sec=1.0)
        client.destroy_node()
        rclpy.shutdown()
        robot.terminate()
        robot.wait(timeout=30)
    return {
        "sizes": [f"{f.rgb.shape[1]}x{f.rgb.shape[0]}" for f in sample.frames.values()],
        "captures_per_s": (n1 - n0) / (t1 - t0),
        "image_MB_per_s": (b1 - b0) / (t1 - t0) / 1e6,
        "MB_per_capture": (b1 - b0) / max(1, n1 - n0) / 1e6,
        "latency_ms_median": float(np.median(lat)),
        "latency_ms_p95": float(np.percentile(lat, 95)),
        "latency_ms_max": float(lat.max()),
    }


def run_all(seconds: float = 15.0) -> list[dict]:
    from domain_coordinator import domain_id

    fake = [sys.executable, str(REPO / "tests" / "ros2_fakes.py"), "robot"]
    sim = [sys.executable, "-m", "skills", "ros2", "robot", "--scene", "kitchen", "--domain-id"]
    out = []
    for name, make in (
        ("fake native/4", lambda d: [*fake, str(d), "4"]),
        ("fake native", lambda d: [*fake, str(d), "1"]),
        ("sim kitchen native/4", lambda d: [*sim, str(d)]),
    ):
        with domain_id() as d:
            out.append({"robot side": name, **measure(make(d), d, seconds)})
    return out


def machine() -> str:
    load = os.getloadavg()[0]
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average {load:.1f}"


def report(rows: list[dict]) -> None:
    print(f"\nROS 2 robot -> mapper link (Fast DDS, localhost) on {machine()}")
    for r in rows:
        print(
            f"  {r['robot side']:<22} {' + '.join(r['sizes'])}: {r['captures_per_s']:.2f} captures/s, "
            f"{r['image_MB_per_s']:.2f} MB/s ({r['MB_per_capture']:.2f} MB/capture), latency median "
            f"{r['latency_ms_median']:.1f} ms, p95 {r['latency_ms_p95']:.1f} ms, "
            f"max {r['latency_ms_max']:.1f} ms"
        )


@pytest.mark.slow
def test_bench_ros2_link():
    pytest.importorskip("rclpy")
    rows = run_all()
    report(rows)
    for r in rows:
        assert r["captures_per_s"] > 0


if __name__ == "__main__":
    report(run_all())
