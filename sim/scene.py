"""Scene files: one YAML per simulated room (``sim/scenes/<name>.yaml``), validated at load.

The map frame has z up and the floor at z = 0; the room's interior spans x in [0, size_m[0]] and
y in [0, size_m[1]]. Furniture and objects are placed by the centre of their footprint on the surface
they stand on (``pos`` = bottom centre, map frame) with a yaw about z; ``size_m`` is the full extent
(x, y, z) of their bounding box before the yaw. Object shapes come from the template library in
:mod:`sim.assets` (primitives only; textures drawn by the project).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from hardware.config import ConfigError, load_yaml_model

SCENES_DIR = Path(__file__).resolve().parent / "scenes"
MIN_AREA_M2 = 70.0
MIN_OBJECTS = 15

Color = tuple[
    Annotated[float, Field(ge=0, le=1)],
    Annotated[float, Field(ge=0, le=1)],
    Annotated[float, Field(ge=0, le=1)],
]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
PosSize = tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]

# Surface finishes drawn procedurally by sim.assets.
Texture = Literal[
    "plain",
    "wood",
    "tiles",
    "carpet",
    "concrete",
    "plaster",
    "brick",
    "marble",
    "metal",
    "fabric",
    "stripes",
    "dots",
    "checker",
]

# Object shape templates built from primitives by sim.assets (see its docstring for each one).
Shape = Literal[
    "box",
    "cylinder",
    "sphere",
    "bottle",
    "spray_bottle",
    "mug",
    "can",
    "jar",
    "carton",
    "bag",
    "plush",
    "plant",
    "lamp",
    "monitor",
    "laptop",
    "keyboard",
    "book_stack",
    "bananas",
    "fruit_pile",
    "sign",
    "clock",
    "board",
    "appliance",
    "earmuffs",
    "tool",
    "goggles",
    "kettle",
    "roll",
]

# Optional variants of a shape / furniture kind (``style`` in a scene file); None = the first listed.
OBJECT_STYLES: dict[str, tuple[str, ...]] = {
    "appliance": ("microwave", "toaster", "coffee_maker", "printer"),
    "tool": ("screwdriver", "scissors"),
}
FURNITURE_STYLES: dict[str, tuple[str, ...]] = {
    "fridge": ("closed", "cooler"),  # cooler: open-front display case with shelf boards
}


def _check_style(kind: str, style: str | None, table: dict[str, tuple[str, ...]]) -> None:
    if style is not None and style not in table.get(kind, ()):
        valid = list(table.get(kind, ()))
        raise ValueError(f"style: {style!r} is not a style of {kind!r}; valid: {valid or 'none'}")


FurnitureKind = Literal[
    "counter",
    "island",
    "table",
    "chair",
    "shelf",
    "aisle_shelf",
    "cabinet",
    "desk",
    "sofa",
    "fridge",
    "box",
]

# The queryable objects each scene must contain (issue 2; the paper's testbeds).
REQUIRED_OBJECTS: dict[str, list[str]] = {
    "kitchen": [
        "stain remover spray",
        "glass cleaner spray",
        "dish soap",
        "paper towel roll",
        "coffee maker",
        "microwave",
        "red mug",
        "kettle",
        "bananas",
        "cereal box",
        "water bottle",
        "first aid kit",
        "fire extinguisher",
        "trash can",
        "toaster",
    ],
    "dining": [
        "volleyball",
        "raccoon toy",
        "garfield plush",
        "potted plant",
        "napkin holder",
        "salt shaker",
        "pizza box",
        "laptop",
        "wall clock",
        "whiteboard",
        "water pitcher",
        "board game box",
        "tissue box",
        "wet floor sign",
        "white mug",
    ],
    "workspace": [
        "hearing protection earmuffs",
        "scissors",
        "stapler",
        "desk lamp",
        "keyboard",
        "computer monitor",
        "headphones",
        "tape dispenser",
        "sticky notes",
        "stack of books",
        "printer",
        "backpack",
        "thermos",
        "screwdriver",
        "safety goggles",
    ],
    "grocery": [
        "gluten-free crackers",
        "peanut butter jar",
        "corn flakes cereal",
        "chocolate cereal",
        "ketchup bottle",
        "canned soup",
        "olive oil bottle",
        "bag of rice",
        "orange juice carton",
        "apples",
        "milk carton",
        "egg carton",
        "pasta box",
        "chocolate bar",
        "laundry detergent",
    ],
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Surface(_Strict):
    texture: Texture = "plain"
    color: Color = (0.8, 0.8, 0.8)


class InteriorWall(_Strict):
    start: Vec2
    end: Vec2
    thickness_m: Annotated[float, Field(gt=0)] = 0.1
    height_m: Annotated[float, Field(gt=0)] | None = None  # default: the room's wall height


class Room(_Strict):
    size_m: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]
    wall_height_m: Annotated[float, Field(gt=0)] = 2.7
    floor: Surface = Surface(texture="tiles")
    walls: Surface = Surface(texture="plaster", color=(0.9, 0.9, 0.88))
    ceiling: Surface | None = Surface(texture="plaster", color=(0.93, 0.93, 0.91))  # None: open top
    interior_walls: list[InteriorWall] = []

    @property
    def area_m2(self) -> float:
        return self.size_m[0] * self.size_m[1]


class Light(_Strict):
    pos: Vec3
    diffuse: Color = (0.7, 0.7, 0.7)
    directional: bool = False
    dir: Vec3 = (0.0, 0.0, -1.0)


class Placed(_Strict):
    """Anything placed in the room: bottom-centre ``pos`` (map frame), ``yaw_deg``, full ``size_m``."""

    pos: Vec3
    yaw_deg: float = 0.0
    size_m: PosSize

    def footprint_corners(self) -> list[Vec2]:
        """The four corners of the yawed footprint in the floor plane."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        hx, hy = self.size_m[0] / 2, self.size_m[1] / 2
        return [
            (self.pos[0] + c * dx - s * dy, self.pos[1] + s * dx + c * dy)
            for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
        ]


class Furniture(Placed):
    name: str
    kind: FurnitureKind
    surface: Surface = Surface(texture="wood", color=(0.55, 0.4, 0.25))
    style: str | None = None  # one of FURNITURE_STYLES[kind]

    @model_validator(mode="after")
    def _style(self) -> Furniture:
        _check_style(self.kind, self.style, FURNITURE_STYLES)
        return self


class SceneObject(Placed):
    """A queryable object. ``descriptions`` are extra phrasings (category, purpose) for training
    encoders; evaluation queries are phrased differently from them."""

    name: Annotated[str, Field(min_length=1)]
    descriptions: list[str] = []
    shape: Shape
    color: Color
    accent_color: Color | None = None  # second colour (cap, handle, label band) where the shape has one
    label: str | None = None  # text printed on the object's texture (brand-like), if any
    pattern: Texture = "plain"
    style: str | None = None  # one of OBJECT_STYLES[shape]

    @model_validator(mode="after")
    def _style(self) -> SceneObject:
        _check_style(self.shape, self.style, OBJECT_STYLES)
        return self


class Pass(_Strict):
    """One pass of a traversal: drive through ``waypoints`` (map frame, metres) at ``torso_m``."""

    waypoints: Annotated[list[Vec2], Field(min_length=2)]
    torso_m: Annotated[float, Field(ge=0)] = 0.0
    closed: bool = False  # return to the first waypoint at the end


class Traversal(_Strict):
    description: str = ""
    passes: Annotated[list[Pass], Field(min_length=1)]


class RobotStart(_Strict):
    x: float
    y: float
    yaw_deg: float = 0.0


class Scene(_Strict):
    name: str
    description: str = ""
    room: Room
    lights: Annotated[list[Light], Field(min_length=1)]
    furniture: list[Furniture] = []
    objects: Annotated[list[SceneObject], Field(min_length=MIN_OBJECTS)]
    robot_start: RobotStart
    traversals: dict[str, Traversal]
    default_traversal: str = "default"

    @model_validator(mode="after")
    def _checks(self) -> Scene:
        if self.room.area_m2 < MIN_AREA_M2:
            raise ValueError(f"room.size_m: area {self.room.area_m2:.1f} m^2 is under {MIN_AREA_M2} m^2")
        names = [o.name for o in self.objects]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"objects: duplicate object names {dupes}")
        missing = [n for n in REQUIRED_OBJECTS.get(self.name, []) if n not in names]
        if missing:
            raise ValueError(f"objects: scene {self.name!r} lacks required objects {missing}")
        W, D = self.room.size_m
        for group, items in (("furniture", self.furniture), ("objects", self.objects)):
            for i, item in enumerate(items):
                for x, y in item.footprint_corners():
                    if not (-1e-6 <= x <= W + 1e-6 and -1e-6 <= y <= D + 1e-6):
                        raise ValueError(f"{group}[{i}] ({item.name}): footprint leaves the room")
        if self.default_traversal not in self.traversals:
            raise ValueError(
                f"default_traversal: {self.default_traversal!r} is not one of {sorted(self.traversals)}"
            )
        return self

    def object(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(
            f"unknown object {name!r} in scene {self.name!r}; objects are {[o.name for o in self.objects]}"
        )

    def traversal(self, name: str | None = None) -> Traversal:
        name = name or self.default_traversal
        if name not in self.traversals:
            raise KeyError(
                f"unknown traversal {name!r} in scene {self.name!r}; traversals are {sorted(self.traversals)}"
            )
        return self.traversals[name]


def scene_names() -> list[str]:
    """Names of the bundled scenes (``sim/scenes/*.yaml``)."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a bundled scene by name, or any scene file by path. Unknown names list the valid ones."""
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = SCENES_DIR / f"{name_or_path}.yaml"
        if not p.exists():
            raise KeyError(f"unknown scene {str(name_or_path)!r}; scenes are {scene_names()}")
    scene = load_yaml_model(p, Scene)
    if p.parent == SCENES_DIR and scene.name != p.stem:
        raise ConfigError(f"{p}: name: {scene.name!r} must match the file name {p.stem!r}")
    return scene
