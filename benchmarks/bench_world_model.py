"""Real-time health while the world model maps online, per training duty cycle.

A fake base (kinematic, tests/skill_fakes.py) drives an arc through the synthetic box room
(tests/synthetic_room.py, the tracking camera only) while a :class:`~skills.world_model.WorldModel`
tracks, seeds, trains the splat and the language field (stand-in encoder). A 20 Hz command loop stands
in for the path follower and the drivers' Python threads: its late cycles (> the base watchdog's
0.25 s) are what would stop the robot. Reported per ``train_duty``: that loop's period p50/p99/max,
captures/s integrated and training steps/s. Run as ``python benchmarks/bench_world_model.py [SECONDS]``
or ``pytest benchmarks/bench_world_model.py -m slow -s``.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from language_standin import StandInEncoder  # noqa: E402
from skill_fakes import FakeBase, FakeTorso  # noqa: E402
from test_find_object import RoomRig  # noqa: E402

from hardware.config import load_robot_config  # noqa: E402
from skills.world_model import WorldModel, WorldModelSettings  # noqa: E402

DUTIES = (1.0, 0.5, 0.25)


def measure(duty: float, seconds: float) -> dict:
    cfg = load_robot_config()
    base = FakeBase(cfg, (0.2, 0.1, 0.0))
    torso = FakeTorso(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        world = WorldModel(
            cfg, base, torso, RoomRig(cfg, base, torso), tmp, settings=WorldModelSettings(train_duty=duty),
            encoder=StandInEncoder(),
        )  # fmt: skip
        gaps: list[float] = []
        stop = threading.Event()

        def control_loop() -> None:
            next_t = last = time.monotonic()
            while not stop.is_set():
                next_t += 0.05
                delay = next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_t = time.monotonic()
                now = time.monotonic()
                gaps.append(now - last)
                last = now
                base.command(0.15, 0.25)

        world.start()
        loop = threading.Thread(target=control_loop)
        loop.start()
        time.sleep(seconds)
        stop.set()
        loop.join()
        st = world.stats()
        world.close()
    base.close()
    g = np.array(gaps[10:])
    return {
        "duty": duty,
        "loop_p50_ms": 1e3 * float(np.median(g)),
        "loop_p99_ms": 1e3 * float(np.percentile(g, 99)),
        "loop_max_ms": 1e3 * float(g.max()),
        "gaps_over_250ms": int((g > 0.25).sum()),
        "captures_per_s": st.frames / seconds,
        "keyframes": st.keyframes,
        "training_steps_per_s": st.training_steps / seconds,
        "gaussians": st.gaussians,
    }


def report(seconds: float = 25.0) -> list[dict]:
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    rows = []
    for duty in DUTIES:
        r = measure(duty, seconds)
        rows.append(r)
        print(
            f"duty {duty:4.2f}: control loop p50/p99/max {r['loop_p50_ms']:.0f}/{r['loop_p99_ms']:.0f}/"
            f"{r['loop_max_ms']:.0f} ms, {r['gaps_over_250ms']} gaps > 250 ms; "
            f"{r['captures_per_s']:.1f} captures/s, {r['keyframes']} keyframes, "
            f"{r['training_steps_per_s']:.2f} steps/s, {r['gaussians']} Gaussians",
            flush=True,
        )
    return rows


@pytest.mark.slow
def test_bench_world_model_duty_cycle():
    rows = report()
    assert all(r["captures_per_s"] > 0 for r in rows)


if __name__ == "__main__":
    report(float(sys.argv[1]) if len(sys.argv) > 1 else 25.0)
