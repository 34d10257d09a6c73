"""``legs hw selftest``: the simulated run end to end, argument handling, and cleanup on failure."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from hardware import selftest
from skills.cli import main

# Threads the drivers, emulators and host start; none may outlive a self-test.
OWN_THREADS = (
    "canopen-base",
    "cia402-",
    "emulator-host",
    "serial-torso-monitor",
    "torso-controller-emulator",
    "Notifier for bus",  # python-can's receive thread under canopen.Network
)


def _own_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith(OWN_THREADS)]


def test_sim_selftest_passes_and_reports_figures(robot_cfg):
    # A fresh process, as an operator runs it: a long test session's heap and leftover worker threads
    # (garbage-collection pauses, torch pools) must not eat into the 300 ms heartbeat budget.
    r = subprocess.run(
        [sys.executable, "-m", "skills", "hw", "selftest", "--sim", "--json", "--square-side", "0.3"],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=Path(__file__).resolve().parent.parent,
    )
    report = json.loads(r.stdout)
    checks = {c["name"]: c for c in report["checks"]}
    failed = {n: c["detail"] for n, c in checks.items() if not c["passed"]}
    assert r.returncode == 0 and report["passed"] and failed == {}, failed
    expected = {"base.enable", "base.square", "base.watchdog", "base.estop", "base.protocol"}
    expected |= {f"base.fault.{f}" for f in selftest.BASE_FAULTS}
    expected |= {"torso.home", "torso.range"} | {f"torso.fault.{f}" for f in selftest.TORSO_FAULTS}
    assert set(checks) == expected
    for c in report["checks"]:
        assert isinstance(c["detail"], str) and c["detail"]
    timeout_ms = robot_cfg.base.command_timeout_s * 1000
    # behaviour, not speed: the stop begins after the timeout and within one more control burst of it
    # (a loaded 2-core machine delays threads by tens of ms; the figures go to the benchmarks/README)
    assert timeout_ms <= checks["base.watchdog"]["watchdog_stop_ms"] <= timeout_ms + 100
    for fault, exc in selftest.BASE_FAULTS.items():
        c = checks[f"base.fault.{fault}"]
        assert c["exception"] == exc.__name__ and 0 <= c["stop_latency_ms"] < timeout_ms
    assert checks["base.enable"]["sdo_transfers"] > 30 and checks["base.enable"]["pdo_round_trip_ms_max"] > 0
    assert checks["base.square"]["odometry_vs_truth_m"] < 0.01
    assert checks["base.protocol"]["protocol_errors"] == 0
    assert "PASS base.enable" in r.stderr  # progress goes to stderr when stdout carries JSON


def test_a_failing_check_is_reported_and_everything_is_closed(capsys, robot_cfg, monkeypatch):
    def broken_square(*args):
        raise RuntimeError("wheel fell off")

    monkeypatch.setattr(selftest, "_check_square", broken_square)
    monkeypatch.setattr(selftest, "BASE_FAULTS", {"drive_fault": selftest.DriveFault})
    frozen: list[int] = []  # the start-up heap stays out of the collector while the drivers run
    checks = selftest.run_selftest(
        robot_cfg, sim=True, with_torso=False, progress=lambda c: frozen.append(gc.get_freeze_count())
    )
    assert frozen and min(frozen) > 0 and gc.get_freeze_count() == 0
    by_name = {c.name: c for c in checks}
    assert not by_name["base.square"].passed
    assert by_name["base.square"].detail == "RuntimeError: wheel fell off"
    assert by_name["base.watchdog"].passed and by_name["base.fault.drive_fault"].passed  # later checks ran
    assert _own_threads() == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--sim", "--can-channel", "can0"], "--sim runs against the emulators"),
        (["--can-interface", "carrier-pigeon"], "unknown --can-interface 'carrier-pigeon'"),
        (["--sim", "--square-side", "0"], "--square-side must be positive"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(capsys, argv, message):
    assert main(["hw", "selftest", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_real_hardware_path_reports_unopenable_devices_without_a_traceback(tmp_path):
    """The robot invocation builds the same drivers on the given interface and port; here neither exists."""
    r = subprocess.run(
        [
            str(Path(sys.executable).with_name("legs")),  # the installed entry point
            "hw",
            "selftest",
            "--json",
            "--can-interface",
            "socketcan",
            "--can-channel",
            "nocan9",
            "--serial",
            str(tmp_path / "ttyUSB9"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    report = json.loads(r.stdout)
    checks = {c["name"]: c for c in report["checks"]}
    assert report["mode"] == "hardware" and not report["passed"]
    assert "cannot open CAN interface 'socketcan' channel 'nocan9'" in checks["base.open"]["detail"]
    assert "cannot open the torso port" in checks["torso.open"]["detail"]


def test_a_sim_check_failing_during_an_emulator_stall_runs_once_more():
    from types import SimpleNamespace

    from hardware.selftest import CheckFailed, _Rig, _run_sim_aware
    from sim.emulators.host import HostStats

    host = SimpleNamespace(stats=HostStats())
    rig = _Rig(emulator_host=host)
    tries: list[int] = []

    def flaky(stall: bool):
        def fn():
            tries.append(1)
            if len(tries) == 1:
                if stall:  # the emulated devices froze with the process during the first try
                    host.stats.stalls += 1
                    host.stats.last_stall_s = 0.25
                raise CheckFailed("heartbeat lost")
            return "ok", {}

        return fn

    check = _run_sim_aware(rig, "base.x", flaky(stall=True), lambda: None)
    assert (
        check.passed
        and len(tries) == 2
        and "first failed during 1 emulator stall(s), the last 250 ms" in check.detail
    )
    tries.clear()
    check = _run_sim_aware(rig, "base.x", flaky(stall=False), lambda: None)  # no stall: the failure stands
    assert not check.passed and len(tries) == 1 and check.detail == "heartbeat lost"
