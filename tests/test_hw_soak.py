"""Soak: random commands at 50 Hz with random faults, e-stops and command gaps, against the emulators.

Asserted throughout: the limits hold at the drives (see ``check_limits``); after every injected fault
both drives have begun to stop within ``command_timeout_s`` of the moment the fault became detectable
and the driver latched the matching typed fault; no exception other than the typed hardware faults
reaches the caller, and none is raised on any thread; no fault is latched that was not injected,
except a heartbeat loss right after the emulator itself was held up past the heartbeat deadline (its
host thread stalled, or its drives sent their heartbeats that late: the VM froze; at most two per run,
each reported).
The short run (~20 s) is in the default suite, the long one (3 min) is marked slow.
"""

from __future__ import annotations

import gc
import random
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import pytest
from test_canopen_base import check_limits, make_rig

from hardware.errors import BusError, DriveFault, EStopActive, HardwareFault, HeartbeatLost
from hardware.interfaces import DriveState

RATE_HZ = 50.0
EXPECTED = {
    "drive_fault": DriveFault,
    "heartbeat_lost": HeartbeatLost,
    "bus_error": BusError,
    "corrupt_frames": BusError,
}


@dataclass
class SoakStats:
    commands: int = 0
    refused: Counter = field(default_factory=Counter)  # typed exceptions the caller saw, by name
    faults: Counter = field(default_factory=Counter)
    stop_latencies: dict[str, list[float]] = field(default_factory=dict)  # s, fault onset -> drives stopping
    estops: int = 0
    gaps: int = 0
    spurious: list[str] = field(default_factory=list)
    # Heartbeats lost while the emulator host itself stalled (the emulated drives could not send them:
    # the VM or process froze), not a driver error; reported, not failed.
    host_stalls: list[str] = field(default_factory=list)
    late_heartbeats: dict[str, str] = field(default_factory=dict)  # per drive: how many, the latest


def _soak(robot_cfg, duration_s: float, seed: int) -> tuple[SoakStats, dict[str, float]]:
    rng = random.Random(seed)
    timeout = robot_cfg.base.command_timeout_s
    hb_timeout = robot_cfg.hardware.base.heartbeat_timeout_ms / 1000
    hb_period = robot_cfg.hardware.base.heartbeat_period_ms / 1000
    lim = robot_cfg.base
    stats = SoakStats()
    thread_errors: list[BaseException] = []
    old_hook = threading.excepthook
    threading.excepthook = lambda args: thread_errors.append(args.exc_value)
    # As in the robot's process (sim/remote.py): the heap so far stays out of the cyclic collector. A
    # full collection of a test session's heap (torch, MuJoCo, hundreds of tests' objects) can stop
    # every thread for 100-200 ms; CI's whole-suite run once saw a heartbeat loss 27 ms past the timeout
    # that the host thread's stall check missed (a collection is the likely cause, not established).
    gc.collect()
    gc.freeze()
    try:
        with make_rig(robot_cfg) as rig:
            base = rig.base
            base.enable()
            emus = {"left": rig.left, "right": rig.right}
            now = time.monotonic()
            end = now + duration_s
            next_event = now + rng.uniform(1.0, 2.0)
            target = (0.0, 0.0)
            next_target = now
            silent_until = 0.0
            episode: dict | None = None  # the fault or e-stop in progress
            while now < end:
                if episode is None and now >= next_event:
                    if rng.random() < 0.25:
                        base.estop()
                        stats.estops += 1
                        episode = {"kind": "estop", "until": now + rng.uniform(0.3, 0.6)}
                    else:
                        fault, side = rng.choice(sorted(EXPECTED)), rng.choice(["left", "right"])
                        emu = emus[side]
                        onset = time.monotonic()
                        emu.inject_fault(fault)
                        if fault == "heartbeat_lost":
                            onset = emu.last_heartbeat_at + hb_timeout
                        stats.faults[fault] += 1
                        episode = {
                            "kind": fault,
                            "emu": emu,
                            "onset": onset,
                            "until": now + rng.uniform(0.5, 0.9),
                        }
                elif episode is not None and now >= episode["until"]:
                    if episode["kind"] == "estop":
                        base.reset_estop()
                    else:
                        _end_fault(base, rig, episode, timeout, stats)
                    episode = None
                    next_event = time.monotonic() + rng.uniform(1.0, 2.5)
                elif episode is None and base.status().state is DriveState.FAULT:
                    fault = base.status().fault or "?"
                    starved = isinstance(base.safety.fault, HeartbeatLost) and _starved(
                        rig, fault, hb_timeout, hb_period
                    )
                    (stats.host_stalls if starved else stats.spurious).append(f"{fault} [{_timing(rig)}]")
                    base.reset()
                if now >= next_target:
                    roll = rng.random()
                    if roll < 0.1:
                        silent_until = now + rng.uniform(0.3, 0.6)  # the caller goes quiet: watchdog
                        stats.gaps += 1
                    elif roll < 0.2:
                        base.stop()
                        target = (0.0, 0.0)
                    else:
                        v = rng.uniform(-1.3, 1.3) * lim.max_linear_velocity
                        w = rng.uniform(-1.3, 1.3) * lim.max_angular_velocity
                        target = (v, w)
                    next_target = now + rng.uniform(0.3, 1.5)
                if now >= silent_until:
                    try:
                        base.command(*target)
                        stats.commands += 1
                    except (DriveFault, HeartbeatLost, BusError, EStopActive) as e:
                        stats.refused[type(e).__name__] += 1
                time.sleep(max(0.0, 1.0 / RATE_HZ - (time.monotonic() - now)))
                now = time.monotonic()
            if episode is not None and episode["kind"] != "estop":
                _end_fault(base, rig, episode, timeout, stats)
            elif episode is not None:
                base.reset_estop()
            figures = check_limits(rig, robot_cfg)
            for side, emu in emus.items():
                late = [dt for _, dt in emu.late_heartbeats]
                if late:
                    stats.late_heartbeats[side] = f"{len(late)}, up to {max(late) * 1000:.0f} ms late"
            assert base._loop_thread is not None and base._loop_thread.is_alive()
            for emu in emus.values():
                assert emu.protocol_errors == []
            rig.host.check()
    finally:
        threading.excepthook = old_hook
        gc.unfreeze()
    assert thread_errors == []
    return stats, figures


def _starved(rig, fault: str, hb_timeout: float, hb_period: float, window_s: float = 3.0) -> bool:
    """Whether a heartbeat loss just reported follows from the emulator being held up, not the driver.

    Either the emulator host thread stalled past the heartbeat deadline, or the emulated drive's own
    heartbeat producer (its I/O thread) sent a beat so late that, with the one before it, the gap
    reached the timeout (less 50 ms of delivery slack). ``window_s`` covers a loss noticed only when
    an e-stop episode ends.
    """
    now = time.monotonic()
    h = rig.host.stats
    if (
        h.last_stall_at is not None
        and now - h.last_stall_at < window_s
        and h.last_stall_s >= hb_timeout - hb_period
    ):
        return True
    emu = rig.left if fault.startswith("left") else rig.right
    return any(
        now - at < window_s and late + hb_period >= hb_timeout - 0.05
        for at, late in list(emu.late_heartbeats)
    )


def _timing(rig) -> str:
    """What the emulators' side saw just now, to tell a driver error from a held-up process."""
    now, h = time.monotonic(), rig.host.stats
    beats = {
        side: "never"
        if emu.last_heartbeat_at is None
        else f"{(now - emu.last_heartbeat_at) * 1000:.0f} ms ago"
        for side, emu in (("left", rig.left), ("right", rig.right))
    }
    stall = (
        "none"
        if h.last_stall_at is None
        else f"{h.last_stall_s * 1000:.0f} ms, {now - h.last_stall_at:.1f} s ago"
    )
    return f"last heartbeat sent: {beats}; host: last stall {stall}, longest tick {h.max_dt * 1000:.0f} ms"


def _end_fault(base, rig, episode: dict, timeout: float, stats: SoakStats) -> None:
    """Check the fault was latched and both drives stopped in time; clear it and reset the base."""
    fault, onset = episode["kind"], episode["onset"]
    # The episode may end just as the detection is due (e.g. a heartbeat 300 ms overdue after a 0.5 s
    # episode): allow the scheduler a little slack; the stop latency below is measured from the onset.
    wait_until = time.monotonic() + 0.5
    while base.status().state is not DriveState.FAULT and time.monotonic() < wait_until:
        time.sleep(0.005)
    status = base.status()
    assert status.state is DriveState.FAULT, f"{fault} not detected: {status}"
    assert isinstance(base.safety.fault, EXPECTED[fault]), f"{fault} latched as {base.safety.fault!r}"
    # The base latches the fault before its stop reaches both drives: judge the drives once the
    # deadline (onset + timeout) has passed, not at the moment the fault state appears.
    while time.monotonic() < onset + timeout and None in (rig.left.motion_stop_at, rig.right.motion_stop_at):
        time.sleep(0.005)
    stops = [rig.left.motion_stop_at, rig.right.motion_stop_at]
    assert None not in stops, f"a drive is still driving {time.monotonic() - onset:.2f} s after {fault}"
    latency = max(0.0, max(stops) - onset)
    stats.stop_latencies.setdefault(fault, []).append(latency)
    assert latency < timeout, f"{fault}: drives stopped {latency * 1000:.0f} ms after onset"
    episode["emu"].clear_faults()
    try:
        base.reset()
    except HardwareFault:  # the drive may still be coming out of bus-off; one more try
        time.sleep(0.2)
        base.reset()
    assert base.status().state in (DriveState.READY, DriveState.MOVING)


def _report(stats: SoakStats, figures: dict[str, float]) -> str:
    lat = {k: f"max {max(v) * 1000:.0f} ms over {len(v)}" for k, v in stats.stop_latencies.items()}
    return (
        f"commands {stats.commands}, refused {dict(stats.refused)}, faults {dict(stats.faults)}, "
        f"e-stops {stats.estops}, gaps {stats.gaps}, stop latency {lat}, "
        f"heartbeats lost in emulator stalls {stats.host_stalls}, "
        f"late heartbeats {stats.late_heartbeats}, " + ", ".join(f"{k} {v:.3f}" for k, v in figures.items())
    )


def test_soak_short(robot_cfg):
    stats, figures = _soak(robot_cfg, duration_s=20.0, seed=7)
    print(_report(stats, figures))
    assert stats.spurious == [] and len(stats.host_stalls) <= 2, stats
    # Commands the driver took or refused: how many it accepts depends on how long the fault
    # episodes last on a loaded machine (499 accepted + 119 refused in one clean-clone CI run).
    assert sum(stats.faults.values()) >= 4 and stats.commands + sum(stats.refused.values()) > 500


@pytest.mark.slow
def test_soak_long(robot_cfg):
    stats, figures = _soak(robot_cfg, duration_s=180.0, seed=11)
    print(_report(stats, figures))
    assert stats.spurious == [] and len(stats.host_stalls) <= 2, stats
    assert set(stats.faults) == set(EXPECTED)
