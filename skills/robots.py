"""Open a robot by kind without importing its implementation.

Robot kinds are plugins under the ``legs.robots`` entry-point group (pyproject.toml): ``sim`` is the
MuJoCo robot with emulated drives (:mod:`sim.provider`). A provider returns a context manager whose
value exposes ``base`` (:class:`hardware.interfaces.Base`), ``torso`` (:class:`~hardware.interfaces.Torso`),
``rig`` (:class:`~hardware.interfaces.CameraRig`) and ``name``; the robot software uses only those.
A provider may offer evaluation hooks (the simulator's ground truth) that only reports call.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

from hardware.config import RobotConfig


def robot_kinds() -> list[str]:
    """Names of the installed robot providers."""
    return sorted(ep.name for ep in entry_points(group="legs.robots"))


def open_robot(kind: str, cfg: RobotConfig, **options: Any) -> Any:
    """The robot session of provider ``kind`` (use as ``with open_robot(...) as robot:``).

    Raises KeyError naming the installed kinds when ``kind`` is unknown.
    """
    for ep in entry_points(group="legs.robots"):
        if ep.name == kind:
            return ep.load()(cfg, **options)
    raise KeyError(f"unknown robot kind {kind!r}; installed kinds are {robot_kinds()}")
