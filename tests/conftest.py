"""Shared test setup: headless GL for MuJoCo, the repository's robot.yaml, the shared data folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads; see skills/cli.py

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def robot_cfg():
    from hardware.config import load_robot_config

    return load_robot_config(REPO / "robot.yaml")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real RGB-D frames); tests that need it skip where a fresh clone lacks it."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent (only CI and project machines have it)")
    return SHARED_DATA
