"""robot.yaml: the single description of the robot, validated at load.

Every error names the file and the key path (``robot.yaml: cameras[1].intrinsics.fx: ...``) so a typo
on a real robot is found in seconds. Unknown keys are errors too: a misspelt limit must never be
silently replaced by a default.

Frames: ``base_link`` on the floor (x forward, z up); ``torso_lift_link`` is ``base_link`` offset by
``torso.origin_xyz`` plus the torso height along z. Camera extrinsics give the camera *body* frame
(x forward, y left, z up) in its parent; :meth:`RobotConfig.T_base_cam` returns the OpenCV optical
frame (x right, y down, z forward) as a 4x4 camera-to-base matrix.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

# The repository's robot.yaml; LEGS_ROBOT_YAML overrides it (a deployed robot keeps its own file).
DEFAULT_ROBOT_YAML = Path(
    os.environ.get("LEGS_ROBOT_YAML", Path(__file__).resolve().parent.parent / "robot.yaml")
)

PosFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Vec3 = tuple[float, float, float]

# Rotation from the optical frame (x right, y down, z forward) to the body frame (x fwd, y left, z up).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class ConfigError(ValueError):
    """A configuration file is invalid. The message names the file and the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Intrinsics(_Strict):
    fx: PosFloat
    fy: PosFloat
    cx: NonNegFloat
    cy: NonNegFloat

    def matrix(self, scale: float = 1.0) -> np.ndarray:
        """3x3 pinhole matrix K for images resized by ``scale`` (pixel-centre convention)."""
        s = scale
        return np.array(
            [
                [self.fx * s, 0.0, (self.cx + 0.5) * s - 0.5],
                [0.0, self.fy * s, (self.cy + 0.5) * s - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )


class DepthRange(_Strict):
    min_m: PosFloat
    max_m: PosFloat

    @model_validator(mode="after")
    def _ordered(self) -> DepthRange:
        if self.min_m >= self.max_m:
            raise ValueError(f"min_m ({self.min_m}) must be below max_m ({self.max_m})")
        return self


class Extrinsic(_Strict):
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """4x4 child-to-parent transform (fixed-axis roll, pitch, yaw as in URDF)."""
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix(*self.rpy)
        T[:3, 3] = self.xyz
        return T


class Camera(_Strict):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    role: Literal["tracking", "mapping"]
    model: str = "generic"
    resolution: tuple[Annotated[int, Field(gt=0)], Annotated[int, Field(gt=0)]]  # (width, height)
    intrinsics: Intrinsics
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    depth: DepthRange
    parent: Literal["base_link", "torso_lift_link"]
    extrinsic: Extrinsic

    @model_validator(mode="after")
    def _principal_point_in_image(self) -> Camera:
        w, h = self.resolution
        if not (0 <= self.intrinsics.cx < w and 0 <= self.intrinsics.cy < h):
            raise ValueError(
                f"intrinsics: principal point ({self.intrinsics.cx}, {self.intrinsics.cy}) "
                f"lies outside the {w}x{h} image"
            )
        return self

    @property
    def width(self) -> int:
        return self.resolution[0]

    @property
    def height(self) -> int:
        return self.resolution[1]

    def hfov_deg(self) -> float:
        return float(np.degrees(2 * np.arctan2(self.width / 2, self.intrinsics.fx)))

    def vfov_deg(self) -> float:
        return float(np.degrees(2 * np.arctan2(self.height / 2, self.intrinsics.fy)))


class Base(_Strict):
    wheel_radius_m: PosFloat
    track_width_m: PosFloat
    footprint_radius_m: PosFloat
    max_linear_velocity: PosFloat
    max_angular_velocity: PosFloat
    max_linear_acceleration: PosFloat
    max_angular_acceleration: PosFloat
    command_timeout_s: PosFloat


class Torso(_Strict):
    min_height_m: NonNegFloat
    max_height_m: PosFloat
    max_velocity: PosFloat
    max_acceleration: PosFloat
    origin_xyz: Vec3

    @model_validator(mode="after")
    def _ordered(self) -> Torso:
        if self.min_height_m >= self.max_height_m:
            raise ValueError(
                f"min_height_m ({self.min_height_m}) must be below max_height_m ({self.max_height_m})"
            )
        return self


NodeId = Annotated[int, Field(ge=1, le=127)]


class BaseHardware(_Strict):
    driver: Literal["canopen"]
    can_interface: str
    can_channel: str
    bitrate: Annotated[int, Field(gt=0)]
    left_node_id: NodeId
    right_node_id: NodeId
    encoder_counts_per_rev: Annotated[int, Field(gt=0)]
    heartbeat_period_ms: Annotated[int, Field(gt=0)]
    heartbeat_timeout_ms: Annotated[int, Field(gt=0)]
    # Sign of a drive's counts for robot-forward wheel motion (mirrored motors: the right one is -1).
    left_polarity: Literal[1, -1] = 1
    right_polarity: Literal[1, -1] = -1

    @model_validator(mode="after")
    def _distinct_nodes(self) -> BaseHardware:
        if self.left_node_id == self.right_node_id:
            raise ValueError(f"left_node_id and right_node_id are both {self.left_node_id}")
        if self.heartbeat_timeout_ms <= self.heartbeat_period_ms:
            raise ValueError("heartbeat_timeout_ms must exceed heartbeat_period_ms")
        return self


class TorsoHardware(_Strict):
    driver: Literal["serial"]
    port: str
    baudrate: Annotated[int, Field(gt=0)]
    timeout_s: PosFloat
    retries: Annotated[int, Field(ge=0)]
    poll_period_s: PosFloat
    stall_timeout_s: PosFloat
    stall_min_progress_m: PosFloat

    @model_validator(mode="after")
    def _stall_window(self) -> TorsoHardware:
        if self.stall_timeout_s <= self.poll_period_s:
            raise ValueError(
                f"stall_timeout_s ({self.stall_timeout_s}) must exceed poll_period_s ({self.poll_period_s})"
            )
        return self


class Hardware(_Strict):
    base: BaseHardware
    torso: TorsoHardware


class KeyframePolicy(_Strict):
    min_translation_m: PosFloat
    min_rotation_deg: PosFloat
    max_overlap: Annotated[float, Field(gt=0, le=1)]


class Mapping(_Strict):
    tracking_camera: str
    image_downscale: Annotated[int, Field(ge=1)]
    keyframe: KeyframePolicy
    ba_every_n_keyframes: Annotated[int, Field(ge=1)]
    seeds_per_keyframe: Annotated[int, Field(ge=1)]
    max_gaussians: Annotated[int, Field(ge=1)]


class Follower(_Strict):
    rate_hz: PosFloat
    cruise_speed: PosFloat
    max_angular_speed: PosFloat
    lookahead_m: PosFloat
    turn_in_place_deg: Annotated[float, Field(gt=0, le=180)]
    regulate_radius_m: PosFloat
    goal_tolerance_m: PosFloat
    yaw_tolerance_deg: Annotated[float, Field(gt=0, le=180)]
    blocked_check_period_s: PosFloat


class Navigation(_Strict):
    grid_resolution_m: PosFloat
    obstacle_band_m: tuple[NonNegFloat, PosFloat]
    standoff_m: tuple[PosFloat, PosFloat]
    standoff_extra_m: NonNegFloat
    standoff_clearance_m: NonNegFloat
    path_clearance_m: NonNegFloat
    path_centring_m: NonNegFloat
    footprint_padding_m: NonNegFloat
    min_opacity: Annotated[float, Field(ge=0, le=1)]
    extent_sigma: PosFloat
    floor_max_z_m: NonNegFloat
    obstacle_splat_radius_m: PosFloat
    min_obstacle_gaussians: Annotated[int, Field(ge=1)]
    obstacle_cluster_m: NonNegFloat
    floor_splat_radius_m: PosFloat
    trail_free_radius_m: PosFloat
    blind_radius_m: PosFloat
    frontier_min_cells: Annotated[int, Field(ge=1)]
    follower: Follower

    @model_validator(mode="after")
    def _ordered(self) -> Navigation:
        for key in ("obstacle_band_m", "standoff_m"):
            lo, hi = getattr(self, key)
            if lo >= hi:
                raise ValueError(f"{key}: lower bound {lo} must be below upper bound {hi}")
        if self.floor_max_z_m >= self.obstacle_band_m[0]:
            raise ValueError(
                f"floor_max_z_m ({self.floor_max_z_m}) must be below obstacle_band_m's lower bound "
                f"({self.obstacle_band_m[0]})"
            )
        return self


class CropPyramid(_Strict):
    n_scales: Annotated[int, Field(ge=1)]
    min_scale: Annotated[float, Field(gt=0, le=1)]
    max_scale: Annotated[float, Field(gt=0, le=1)]

    @model_validator(mode="after")
    def _ordered(self) -> CropPyramid:
        if self.min_scale > self.max_scale:
            raise ValueError(f"min_scale {self.min_scale} must not exceed max_scale {self.max_scale}")
        return self


class Language(_Strict):
    encoder: Literal["compact", "clip"]
    clip_model: str
    clip_path: str | None
    compact_weights: str | None
    crop_pyramid: CropPyramid
    pyramid_keyframe: KeyframePolicy  # which training views embed a crop pyramid (against the last that did)
    negatives: Annotated[list[str], Field(min_length=1)]
    query_scales: Annotated[int, Field(ge=1)]
    max_query_scale: PosFloat
    pixel_fraction: Annotated[float, Field(gt=0, le=1)]
    found_threshold: Annotated[float, Field(ge=0, le=1)]


class Ros2(_Strict):
    """ROS 2 nodes (hardware/ros2_robot.py, skills/ros2): privacy defaults and publishing rates."""

    domain_id: Annotated[int, Field(ge=0, le=101)]  # 0-101: the DDS ports stay out of Linux's ephemeral range
    discovery_range: Literal["LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT"]
    camera_rate_hz: PosFloat
    odom_rate_hz: PosFloat
    status_rate_hz: PosFloat
    map_publish_period_s: PosFloat
    frame_timeout_s: PosFloat
    max_query_length: Annotated[int, Field(ge=1)]


class RobotInfo(_Strict):
    name: str


class RobotConfig(_Strict):
    """The validated robot.yaml. Construct with :func:`load_robot_config`."""

    robot: RobotInfo
    cameras: Annotated[list[Camera], Field(min_length=1)]
    base: Base
    torso: Torso
    hardware: Hardware
    mapping: Mapping
    language: Language
    navigation: Navigation
    ros2: Ros2

    @model_validator(mode="after")
    def _cross_checks(self) -> RobotConfig:
        names = [c.name for c in self.cameras]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"cameras: duplicate camera names {dupes}")
        if self.mapping.tracking_camera not in names:
            raise ValueError(
                f"mapping.tracking_camera: unknown camera {self.mapping.tracking_camera!r}; "
                f"cameras are {names}"
            )
        if self.camera(self.mapping.tracking_camera).role != "tracking":
            raise ValueError(
                f"mapping.tracking_camera: camera {self.mapping.tracking_camera!r} has role 'mapping'"
            )
        f = self.navigation.follower
        if f.cruise_speed > self.base.max_linear_velocity:
            raise ValueError(
                f"navigation.follower.cruise_speed ({f.cruise_speed}) exceeds base.max_linear_velocity "
                f"({self.base.max_linear_velocity})"
            )
        if f.max_angular_speed > self.base.max_angular_velocity:
            raise ValueError(
                f"navigation.follower.max_angular_speed ({f.max_angular_speed}) exceeds "
                f"base.max_angular_velocity ({self.base.max_angular_velocity})"
            )
        return self

    @property
    def inflation_radius_m(self) -> float:
        """Radius (m) mapped obstacles are inflated by for planning: the footprint plus
        ``navigation.footprint_padding_m`` (Nav2's footprint_padding)."""
        return self.base.footprint_radius_m + self.navigation.footprint_padding_m

    @property
    def camera_names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def camera(self, name: str) -> Camera:
        """The camera called ``name``; an unknown name lists the valid ones."""
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"unknown camera {name!r}; cameras are {self.camera_names}")

    def T_base_torso(self, torso_height: float) -> np.ndarray:
        """4x4 ``torso_lift_link``-to-``base_link`` at ``torso_height`` metres (clamped to the limits)."""
        h = float(np.clip(torso_height, self.torso.min_height_m, self.torso.max_height_m))
        T = np.eye(4)
        T[:3, 3] = np.asarray(self.torso.origin_xyz) + np.array([0.0, 0.0, h])
        return T

    def T_base_cam(self, name: str, torso_height: float = 0.0) -> np.ndarray:
        """4x4 optical-frame-to-``base_link`` transform of camera ``name`` at ``torso_height``."""
        cam = self.camera(name)
        T_parent_body = cam.extrinsic.matrix()
        T_body_optical = np.eye(4)
        T_body_optical[:3, :3] = R_BODY_OPTICAL
        T_base_parent = self.T_base_torso(torso_height) if cam.parent == "torso_lift_link" else np.eye(4)
        return T_base_parent @ T_parent_body @ T_body_optical


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation Rz(yaw) @ Ry(pitch) @ Rx(roll) (URDF fixed-axis convention)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


M = TypeVar("M", bound=BaseModel)


def _key_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def format_validation_error(path: Path | str, err: ValidationError) -> str:
    """One line per problem: ``FILE: key.path: message (got VALUE)``."""
    lines = []
    for e in err.errors():
        # Model validators report at the model's own location, so the key is the parent path.
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-after")))
        key = _key_path(loc) or "<top level>"
        msg = e["msg"].removeprefix("Value error, ")
        got = e.get("input")
        got_s = "" if e["type"] in ("missing",) or isinstance(got, dict | list) else f" (got {got!r})"
        lines.append(f"{path}: {key}: {msg}{got_s}")
    return "\n".join(lines)


def load_yaml_model(path: Path | str, model: type[M]) -> M:
    """Parse YAML file ``path`` into ``model``; every failure raises :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from e
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: <top level>: expected a mapping of keys, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(path, e)) from e


def load_robot_config(path: Path | str | None = None) -> RobotConfig:
    """Load and validate robot.yaml (default: the repository's ``robot.yaml``)."""
    return load_yaml_model(path or DEFAULT_ROBOT_YAML, RobotConfig)
