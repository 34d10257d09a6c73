"""Timing of the simulated robot's drive control loop under load (sim/remote.py's robot process).

The wheel drives' master (hardware/canopen_base.py) cycles every 10 ms; a drive faults when no RPDO
comes within its deadline (220 ms) and the master reports a lost heartbeat after 300 ms. This starts
the robot process, captures all three cameras at 5 Hz and reads the odometry at 50 Hz while
commanding a slow turn (as the robot software does while it drives and maps), optionally with
a two-thread torch load in this process (the mapper's situation), and reports the control loop's
late cycles and longest gap (``max_cycle_gap_s`` of the base's status). Run as
``python benchmarks/bench_sim_loop.py [--seconds S]`` or ``pytest benchmarks/bench_sim_loop.py -m slow -s``.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402

from hardware.config import load_robot_config  # noqa: E402
from sim.remote import RemoteSimSession  # noqa: E402


def measure(load: bool, seconds: float, scene: str = "workspace") -> dict:
    """Late cycles and the longest cycle gap of the robot process's control loop over ``seconds``."""
    cfg = load_robot_config()
    stop = threading.Event()

    def burn() -> None:  # matrix products on two threads, as a training step would
        torch.set_num_threads(2)
        a = torch.randn(1500, 1500)
        while not stop.is_set():
            a = (a @ a).tanh()

    with RemoteSimSession(cfg, scene) as sim:
        sim.base.enable()
        burner = threading.Thread(target=burn, daemon=True)
        if load:
            burner.start()

        def drive() -> None:  # the path follower's rate: a command and an odometry read each 20 ms
            while not stop.is_set():
                sim.base.command(0.0, 0.2)
                sim.base.odometry()
                time.sleep(0.02)

        driver = threading.Thread(target=drive, daemon=True)
        driver.start()
        t0, captures = time.monotonic(), 0
        try:
            while time.monotonic() - t0 < seconds:
                sim.rig.capture()
                sim.base.status()
                captures += 1
                time.sleep(0.2)
            st = sim.base.status()
        finally:
            stop.set()
            driver.join()
            sim.base.stop()
    return {
        "load": load,
        "seconds": seconds,
        "captures": captures,
        "state": st.state.name,
        "fault": st.fault,
        "late_cycles": int(st.detail["late_cycles"]),
        "max_cycle_gap_ms": 1000 * st.detail["max_cycle_gap_s"],
    }


def run_all(seconds: float) -> list[dict]:
    results = [measure(False, seconds), measure(True, seconds)]
    for r in results:
        print(json.dumps(r))
    return results


@pytest.mark.slow
def test_sim_control_loop_timing():
    for r in run_all(20.0):
        assert r["fault"] is None, r
        assert r["captures"] > 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=45.0)
    run_all(ap.parse_args().seconds)
