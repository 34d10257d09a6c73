"""Runs device emulators in real time: one daemon thread calls every ``update(dt)``, then ``on_tick(dt)``.

``dt`` is the wall time since the previous tick (capped at ``max_dt``), so emulated devices keep pace
with the drivers talking to them even when a tick is late; late ticks are counted, never replayed.
An exception in an emulator or in ``on_tick`` stops the thread and is raised again by :meth:`stop`
(or :meth:`check`), so a broken simulation cannot pass for a quiet one.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol


class Emulator(Protocol):
    def update(self, dt: float) -> None: ...


@dataclass
class HostStats:
    ticks: int = 0
    late_ticks: int = 0  # ticks that started more than one period after the previous one
    stalls: int = 0  # intervals over stall_s: the whole process was held up (CPU, interpreter lock)
    max_dt: float = 0.0  # s, the longest interval between ticks
    last_stall_at: float | None = None  # time.monotonic() at the end of the latest stall
    last_stall_s: float = 0.0  # s, that stall's interval


class EmulatorHost:
    """Calls each emulator's ``update(dt)`` then ``on_tick(dt)`` at ``rate_hz`` on a daemon thread.

    stall_s: a tick interval this long is counted as a stall (pass the drivers' reply timeout, e.g.
    robot.yaml ``hardware.torso.timeout_s``: a stall that long costs a driver a timeout).
    """

    def __init__(
        self,
        emulators: Sequence[Emulator],
        rate_hz: float = 200.0,
        on_tick: Callable[[float], None] | None = None,
        max_dt: float = 0.05,
        stall_s: float = 0.1,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if not stall_s > 0:
            raise ValueError(f"stall_s must be positive, got {stall_s}")
        self.stall_s = stall_s
        self.emulators = list(emulators)
        self.period = 1.0 / rate_hz
        self.on_tick = on_tick
        self.max_dt = max(max_dt, self.period)
        self.stats = HostStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def start(self) -> EmulatorHost:
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("EmulatorHost is already running")
        self._stop.clear()
        self._error = None
        self._thread = threading.Thread(target=self._run, name="emulator-host", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread; raises the exception that stopped it, if any."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.check()

    def check(self) -> None:
        """Raise RuntimeError (from the original) if an emulator or ``on_tick`` failed."""
        if self._error is not None:
            raise RuntimeError(f"emulator host stopped: {self._error!r}") from self._error

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> EmulatorHost:
        return self.start()

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.stop()
        else:  # do not hide the exception already on its way out
            self._stop.set()
            if self._thread is not None:
                self._thread.join(timeout=5.0)

    def _run(self) -> None:
        last = time.monotonic()
        deadline = last + self.period
        try:
            while not self._stop.wait(max(0.0, deadline - time.monotonic())):
                now = time.monotonic()
                dt = now - last
                last = now
                if dt > 1.5 * self.period:
                    self.stats.late_ticks += 1
                if dt > self.stall_s:
                    self.stats.stalls += 1
                    self.stats.last_stall_at, self.stats.last_stall_s = now, dt
                self.stats.max_dt = max(self.stats.max_dt, dt)
                dt = min(dt, self.max_dt)
                for emulator in self.emulators:
                    emulator.update(dt)
                if self.on_tick is not None:
                    self.on_tick(dt)
                self.stats.ticks += 1
                deadline += self.period
                if deadline < now:  # fell behind: resynchronise instead of bursting to catch up
                    deadline = now + self.period
        except BaseException as e:  # noqa: BLE001 - reported by stop()/check()
            self._error = e
