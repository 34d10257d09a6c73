"""Training-view PSNR vs wall time of the online splat trainer on real RGB-D keyframes.

30 keyframes spread over the 400 shared 7-Scenes "redkitchen" frames, downscaled 4x to 160 x 120,
posed with the dataset's reference poses (evaluation data: no tracking error in the loop). Keyframes
are added one by one (500 seeds each, robot.yaml's mapping settings), then the trainer runs for a
fixed wall-time budget; mean PSNR over all 30 training views is reported at checkpoints with the
step rate. Run as ``python benchmarks/bench_splat.py [seconds]`` or
``pytest benchmarks/bench_splat.py -m slow -s``.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from hardware.config import load_robot_config
from mapping.datasets import SevenScenesSequence
from mapping.splat.trainer import Trainer, TrainerConfig

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "7scenes-redkitchen"
NUM_KEYFRAMES = 30
DOWNSCALE = 4  # 640 x 480 -> 160 x 120


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} CPUs, torch {torch.__version__}, {torch.get_num_threads()} threads"


def run(budget_s: float = 300.0, checkpoints: int = 6) -> dict:
    """Add the keyframes, train for ``budget_s`` seconds; PSNR (dB) at evenly spaced checkpoints."""
    seq = SevenScenesSequence(DATA, downscale=DOWNSCALE)
    cfg = TrainerConfig.from_mapping(load_robot_config().mapping, image_downscale=1)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        trainer = Trainer(cfg, work)
        t0 = time.perf_counter()
        for i in np.linspace(0, len(seq) - 1, NUM_KEYFRAMES).round().astype(int):
            f = seq[int(i)]
            trainer.add_keyframe(f.rgb, f.depth, f.K, f.T_world_cam)
        seed_s = time.perf_counter() - t0
        rows.append(
            {"train_s": 0.0, "steps": 0, "gaussians": len(trainer.model), "psnr": trainer.evaluate_psnr()}
        )
        train_s = 0.0
        for c in range(1, checkpoints + 1):
            t1 = time.perf_counter()
            while train_s + time.perf_counter() - t1 < budget_s * c / checkpoints:
                trainer.step()
            train_s += time.perf_counter() - t1
            rows.append(
                {
                    "train_s": round(train_s, 1),
                    "steps": trainer.step_count,
                    "it_per_s": round(trainer.step_count / train_s, 2),
                    "gaussians": len(trainer.model),
                    "psnr": round(trainer.evaluate_psnr(), 2),
                }
            )
    return {
        "machine": machine(),
        "keyframes": NUM_KEYFRAMES,
        "size": "160x120",
        "seed_s": round(seed_s, 1),
        "rows": rows,
    }


def report(result: dict) -> None:
    print(result["machine"])
    print(f"{result['keyframes']} keyframes at {result['size']}, adding + seeding took {result['seed_s']} s")
    for row in result["rows"]:
        print(row)


@pytest.mark.slow
def test_bench_splat():
    if not DATA.is_dir():
        pytest.skip(f"{DATA} is absent")
    result = run(budget_s=120.0)
    report(result)
    assert result["rows"][-1]["psnr"] > result["rows"][0]["psnr"] + 3.0


if __name__ == "__main__":
    report(run(float(sys.argv[1]) if len(sys.argv) > 1 else 300.0))
