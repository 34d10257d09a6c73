"""Keeping the cyclic garbage collector's pauses off the drivers' threads."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Every object alive at entry stays out of the cyclic collector until exit (``gc.freeze`` /
    ``gc.unfreeze``). The CANopen and serial drivers' threads are Python: a full collection of a
    start-up heap (torch, MuJoCo, canopen) stopped them for 220-270 ms, past the wheel drives' 220 ms
    RPDO deadline (docs/hardware.md). Enter it once the drivers are up."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
