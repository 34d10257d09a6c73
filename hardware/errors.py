"""Typed hardware faults. Each carries a message that says what failed and what state it left."""

from __future__ import annotations


class HardwareFault(RuntimeError):
    """A hardware fault. The driver that raises it has already stopped the device."""


class DriveFault(HardwareFault):
    """A wheel drive reported a fault in its statusword (or could not be enabled)."""


class HeartbeatLost(HardwareFault):
    """A CANopen node's heartbeat stopped arriving within its timeout."""


class BusError(HardwareFault):
    """The CAN bus failed: send error, bus-off, or an SDO that never answered."""


class EStopActive(HardwareFault):
    """A motion command arrived while the e-stop is latched."""


class TorsoFault(HardwareFault):
    """The torso controller reported a fault, stopped answering, or did not move (stuck)."""


class SerialProtocolError(HardwareFault):
    """The serial link delivered no valid reply after the configured retries."""
