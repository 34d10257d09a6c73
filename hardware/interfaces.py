"""The hardware interfaces every caller uses: :class:`Base`, :class:`Torso`, :class:`CameraRig`.

Real drivers (CANopen wheel drives, a serial torso controller, cameras) and the simulator's camera
rig implement these. Safety (limits, watchdog, e-stop) lives in the drivers, below every caller, so
no caller can bypass it. Every fault surfaces as a :class:`~hardware.errors.HardwareFault` subclass
or a status with a message, and leaves the robot stopped.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraFrame:
    """One camera's synchronized image pair.

    rgb: (H, W, 3) uint8 RGB. depth: (H, W) float32 metres along the optical axis, 0 = invalid.
    K: (3, 3) pinhole intrinsics of these images (already scaled to their resolution).
    stamp: capture time in seconds (the rig's clock).
    """

    camera: str
    stamp: float
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray


@dataclass(frozen=True)
class RigFrames:
    """Frames from all cameras of the rig, captured together, with the torso height at capture."""

    stamp: float
    frames: dict[str, CameraFrame]
    torso_height: float


class CameraRig(ABC):
    """Synchronized frames from all cameras of robot.yaml."""

    @property
    @abstractmethod
    def camera_names(self) -> list[str]: ...

    @abstractmethod
    def capture(self) -> RigFrames:
        """Capture one synchronized set of frames from every camera."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the cameras."""


@dataclass(frozen=True)
class Odometry:
    """Wheel-encoder odometry of ``base_link`` in the ``odom`` frame.

    x, y (m), yaw (rad) integrated from the encoders; v (m/s), omega (rad/s) measured velocities.
    """

    stamp: float
    x: float
    y: float
    yaw: float
    v: float
    omega: float


class DriveState(enum.Enum):
    DISABLED = "disabled"  # not powered / not enabled
    READY = "ready"  # enabled, holding zero velocity
    MOVING = "moving"  # enabled and following a command
    FAULT = "fault"  # a fault latched; needs reset()
    ESTOP = "estop"  # e-stop latched; needs reset_estop()


@dataclass(frozen=True)
class DeviceStatus:
    """State of a device; ``fault`` says what went wrong in words when state is FAULT."""

    state: DriveState
    fault: str | None = None
    detail: dict[str, float] = field(default_factory=dict)


class Base(ABC):
    """A differential-drive base. Commands are (v, omega) in ``base_link``; the driver enforces the
    robot.yaml velocity and acceleration limits and stops when no command arrives for
    ``base.command_timeout_s``."""

    @abstractmethod
    def enable(self) -> None:
        """Bring the drives to operation (raises a HardwareFault if they cannot be enabled)."""

    @abstractmethod
    def command(self, v: float, omega: float) -> None:
        """Set the target velocity: v m/s forward, omega rad/s counter-clockwise."""

    @abstractmethod
    def stop(self) -> None:
        """Ramp to zero velocity now (the drives stay enabled)."""

    @abstractmethod
    def odometry(self) -> Odometry: ...

    @abstractmethod
    def status(self) -> DeviceStatus: ...

    @abstractmethod
    def estop(self) -> None:
        """Latch the e-stop: quick stop, no motion until :meth:`reset_estop`."""

    @abstractmethod
    def reset_estop(self) -> None: ...

    @abstractmethod
    def reset(self) -> None:
        """Clear a latched fault (the drives come back enabled and stopped)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Stop and release the bus."""


class Torso(ABC):
    """A prismatic torso lift with soft limits from robot.yaml."""

    @abstractmethod
    def home(self) -> None: ...

    @abstractmethod
    def move_to(self, height: float) -> None:
        """Start moving to ``height`` metres (raises ValueError outside the soft limits)."""

    @abstractmethod
    def height(self) -> float: ...

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def status(self) -> DeviceStatus: ...

    @abstractmethod
    def reset(self) -> None:
        """Clear a latched fault (the lift comes back stopped); raises again if the cause persists."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Stop and release the port."""
