"""benchmarks/bench_missions.py: the mission criteria and the ground-truth reachability of the band."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "bench_missions", Path(__file__).parents[1] / "benchmarks" / "bench_missions.py"
)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_judge_applies_the_band_and_the_facing_limit():
    ok = {"success": True, "distance_to_object_m": 0.7, "facing_error_deg": 10.0}
    assert bench.judge(ok, (0.6, 0.7))
    assert not bench.judge(ok | {"success": False}, (0.6, 0.7))
    assert not bench.judge(ok | {"distance_to_object_m": 0.96}, (0.6, 0.7))  # band + 0.25 m
    assert not bench.judge(ok | {"distance_to_object_m": 0.34}, (0.6, 0.7))
    assert not bench.judge(ok | {"facing_error_deg": 20.5}, (0.6, 0.7))
    assert not bench.judge(ok | {"facing_error_deg": None}, (0.6, 0.7))


def test_closest_free_position_tells_an_unreachable_band():
    # The napkin holder stands mid-table with chairs along both long sides: 1.05 m at best.
    assert bench.closest_free_m("dining", "napkin holder") == pytest.approx(1.05, abs=0.06)
    assert bench.closest_free_m("dining", "white mug") < 0.7
