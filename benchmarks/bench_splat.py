"""Splat training: training-view PSNR vs wall time, online vs offline, on the sim kitchen and 7-Scenes.

Two keyframe sets (evaluation data, so poses are ground truth / reference: this isolates training
quality and speed from tracking error; the tracked-pose figures come from ``legs eval recon``):

- ``sim``: a ``legs sim record --scene kitchen --traversal loop --downscale 4`` recording (set
  ``LEGS_BENCH_SIM_BAG`` to its OUT folder; skipped when absent), every ``SIM_STRIDE``-th capture,
  all three cameras at training size (front 212x120, sides 320x180), true camera poses from
  ``OUT/ground_truth``.
- ``7scenes``: 30 keyframes spread over the shared "redkitchen" frames at 160x120, reference poses.

Online: keyframes arrive one by one with ``STEPS_PER_KEYFRAME`` training steps between arrivals
(as the background thread trains while frames come in); after the last keyframe training goes on
and ``time_to_20db_s`` is the wall time from the last keyframe until the mean PSNR over all training
views reaches 20 dB. Offline: the same keyframes, all added first (seeded from scratch), then trained;
its ``time_to_20db_s`` starts when training starts. Evaluation time is excluded from both clocks.

Run ``python benchmarks/bench_splat.py [sim|7scenes] [budget_s]`` or ``pytest benchmarks/bench_splat.py
-m slow -s``. The CPU is shared: compare the online/offline ratio (same process, same conditions).
"""

from __future__ import annotations

import os

# Idle OpenMP threads must sleep, not spin, on a shared, oversubscribed CPU (measured: a training
# step took ~9x longer with the default spin policy at load ~7 on 2 cores). Read at torch import.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from hardware.bag import PoseReading, RigFrames, read_bag  # noqa: E402
from hardware.config import load_robot_config  # noqa: E402
from mapping.datasets import SevenScenesSequence  # noqa: E402
from mapping.splat.trainer import Trainer, TrainerConfig  # noqa: E402

DATA_7S = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "7scenes-redkitchen"
SIM_BAG = os.environ.get("LEGS_BENCH_SIM_BAG", "")
SIM_STRIDE = int(os.environ.get("LEGS_BENCH_SIM_STRIDE", "12"))  # every 12th 5 Hz capture: ~2.4 s
NUM_7S = 30
STEPS_PER_KEYFRAME = 10
TARGET_DB = 20.0

Frame = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # rgb, depth (m), K, T_world_cam


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    load, threads = os.getloadavg()[0], torch.get_num_threads()
    return f"{cpu}, {os.cpu_count()} CPUs, load {load:.1f}, torch {torch.__version__}, {threads} threads"


def sim_frames(folder: str, stride: int = SIM_STRIDE) -> list[Frame]:
    """Every ``stride``-th capture of a sim recording, each camera with its true T_world_cam."""
    poses = {}
    for rec in read_bag(Path(folder) / "ground_truth"):
        if isinstance(rec, PoseReading) and rec.topic.endswith("/pose"):
            poses[(rec.topic.split("/")[2], round(rec.stamp, 6))] = rec.T
    frames, n = [], 0
    for rec in read_bag(Path(folder) / "bag"):
        if not isinstance(rec, RigFrames):
            continue
        n += 1
        if (n - 1) % stride:
            continue
        for name, f in sorted(rec.frames.items()):
            T = poses.get((name, round(rec.stamp, 6)))
            if T is not None:
                depth = np.where(np.isfinite(f.depth), f.depth, 0.0).astype(np.float32)
                frames.append((f.rgb, depth, np.asarray(f.K, float), T))
    return frames


def seven_scenes_frames() -> list[Frame]:
    seq = SevenScenesSequence(DATA_7S, downscale=4)
    picks = np.linspace(0, len(seq) - 1, NUM_7S).round().astype(int)
    return [(f.rgb, f.depth, f.K, f.T_world_cam) for f in (seq[int(i)] for i in picks)]


def _train_until(
    trainer: Trainer, budget_s: float, eval_every_s: float, start_psnr: float
) -> tuple[list[dict], float | None]:
    """Train for ``budget_s`` of training time; PSNR rows every ``eval_every_s``; time to 20 dB
    (0 when ``start_psnr``, the PSNR before this training, is already there)."""
    rows, train_s = [], 0.0
    hit = 0.0 if start_psnr >= TARGET_DB else None
    while train_s < budget_s:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < eval_every_s:
            trainer.step()
        train_s += time.perf_counter() - t0
        p = trainer.evaluate_psnr()
        rows.append({"t_s": round(train_s, 1), "steps": trainer.step_count, "gaussians": len(trainer.model),
                     "psnr": round(p, 2)})  # fmt: skip
        print("   ", rows[-1], flush=True)
        if hit is None and p >= TARGET_DB:
            hit = train_s
    return rows, hit


def run(frames: list[Frame], budget_s: float, eval_every_s: float = 20.0) -> dict:
    cfg = TrainerConfig.from_mapping(load_robot_config().mapping, image_downscale=1)
    result: dict = {"machine": machine(), "keyframes": len(frames),
                    "sizes": sorted({f"{f[0].shape[1]}x{f[0].shape[0]}" for f in frames})}  # fmt: skip
    with tempfile.TemporaryDirectory() as work:
        online = Trainer(cfg, Path(work) / "online")
        t0 = time.perf_counter()
        for f in frames:
            online.add_keyframe(*f)
            online.train(STEPS_PER_KEYFRAME)
        result["online_ingest_s"] = round(time.perf_counter() - t0, 1)
        result["online_ingest_steps"] = online.step_count
        result["online_psnr_at_last_frame"] = round(online.evaluate_psnr(), 2)
        print({k: result[k] for k in list(result)[-3:]}, flush=True)
        rows, hit = _train_until(online, budget_s, eval_every_s, result["online_psnr_at_last_frame"])
        result["online_rows"], result["online_time_to_20db_s"] = rows, hit
        steps_after = rows[-1]["steps"] - result["online_ingest_steps"]
        result["online_it_per_s"] = round(steps_after / rows[-1]["t_s"], 2)

        offline = Trainer(cfg, Path(work) / "offline")
        for f in frames:
            offline.add_keyframe(*f)
        result["offline_psnr_seeded"] = round(offline.evaluate_psnr(), 2)
        print("offline seeded", result["offline_psnr_seeded"], flush=True)
        rows, hit = _train_until(offline, budget_s, eval_every_s, result["offline_psnr_seeded"])
        result["offline_rows"], result["offline_time_to_20db_s"] = rows, hit
        result["offline_it_per_s"] = round(rows[-1]["steps"] / rows[-1]["t_s"], 2)
    on, off = result["online_time_to_20db_s"], result["offline_time_to_20db_s"]
    if on is not None and off is not None:
        result["speedup_to_20db"] = round(off / on, 2) if on > 0 else float("inf")
    result["machine_after"] = machine()
    return result


def report(result: dict) -> None:
    for key, value in result.items():
        if key.endswith("_rows"):
            print(key)
            for row in value:
                print("   ", row)
        else:
            print(f"{key}: {value}")


@pytest.mark.slow
def test_bench_splat_7scenes():
    if not DATA_7S.is_dir():
        pytest.skip(f"{DATA_7S} is absent")
    result = run(seven_scenes_frames(), budget_s=240.0)
    report(result)
    assert result["online_rows"][-1]["psnr"] > result["online_psnr_at_last_frame"]


@pytest.mark.slow
def test_bench_splat_sim_kitchen():
    if not SIM_BAG or not Path(SIM_BAG, "ground_truth").is_dir():
        pytest.skip("set LEGS_BENCH_SIM_BAG to a `legs sim record --scene kitchen` OUT folder")
    result = run(sim_frames(SIM_BAG), budget_s=240.0)
    report(result)
    assert result["online_rows"][-1]["psnr"] > result["online_psnr_at_last_frame"]


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "7scenes"
    budget = float(sys.argv[2]) if len(sys.argv) > 2 else 240.0
    frames = sim_frames(SIM_BAG) if which == "sim" else seven_scenes_frames()
    report(run(frames, budget))
