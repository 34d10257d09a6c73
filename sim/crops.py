"""Training crops for the compact image encoder, rendered by the simulator (training data only).

Random robot poses in every scene look at objects from 0.8 m to ``max_distance_m`` (plus some
unaimed views) with any of the robot's cameras at the mapper's image size (native /
``mapping.image_downscale``), torso height and light intensity/tint random per view. From each view
square crops are cut as the language field's crop pyramid cuts them (zero padding outside the
image), then resized with the encoder's own :func:`~mapping.language.encoders.base.resize_crops`:

- object crops around visible objects, tight to loose (0.5-2.6x the object's 2D box), off-centre,
  partly occluded or cut by the image edge; labelled with the object when it dominates the crop;
- background crops (floor, walls, ceiling, furniture) with almost no object pixels, labelled with
  the region's phrases and the generic phrases ("object", "things", "stuff", "texture").

The segmentation image, depth and the scene's geometry are used only here, to choose crop boxes and
labels; the encoder sees the crop pixels only. Object texts come from the scene files' descriptions
plus a generated colour/shape phrase; no object's scene name (the evaluation query) is ever a
training text.
"""

from __future__ import annotations

import colorsys
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from hardware.config import Camera, RobotConfig
from mapping.language.encoders.base import resize_crops
from sim.ground_truth import boxes_2d
from sim.scene import REQUIRED_OBJECTS, Scene, SceneObject
from sim.world import PoseInCollision, RenderOutput, SimWorld

GENERIC_PHRASES = ("object", "things", "stuff", "texture")
GENERIC_KEY = "background:generic"
REGION_TEXTS: dict[str, tuple[str, ...]] = {
    "floor": ("floor", "the floor of the room", "ground"),
    "wall": ("wall", "a wall of the room", "painted wall"),
    "ceiling": ("ceiling", "the ceiling of the room"),
    "counter": ("kitchen counter", "countertop", "worktop"),
    "island": ("kitchen island", "countertop in the middle of the kitchen"),
    "table": ("table", "dining table", "tabletop"),
    "chair": ("chair", "seat"),
    "shelf": ("shelf", "bookshelf", "shelving unit"),
    "aisle_shelf": ("store shelf", "supermarket shelving", "shelf in a shop aisle"),
    "cabinet": ("cabinet", "cupboard"),
    "desk": ("desk", "office desk", "work table"),
    "sofa": ("sofa", "couch"),
    "fridge": ("refrigerator", "fridge", "cooler"),
    "box": ("cardboard crate", "crate"),
}
# A neutral noun per shape template for the generated visual phrase ("orange spray bottle").
SHAPE_NOUNS: dict[str, str] = {
    "box": "box", "cylinder": "cylinder", "sphere": "ball", "bottle": "bottle",
    "spray_bottle": "spray bottle", "mug": "cup", "can": "tin can", "jar": "jar", "carton": "carton",
    "bag": "bag", "plush": "plush toy", "plant": "plant in a pot", "lamp": "lamp", "monitor": "screen",
    "laptop": "portable computer", "keyboard": "keyboard", "book_stack": "pile of books",
    "bananas": "fruit", "fruit_pile": "pile of fruit", "sign": "sign", "clock": "clock", "board": "board",
    "appliance": "appliance", "earmuffs": "ear protectors", "tool": "hand tool", "goggles": "goggles",
    "kettle": "jug with a handle", "roll": "roll",
}  # fmt: skip
MIN_OBJECT_PIXELS = 25  # 2D boxes of objects smaller than this are not used as crop anchors


@dataclass(frozen=True)
class CropClass:
    """One training class: ``key`` (an object name without copy number, or ``background:REGION``),
    its training ``texts``, and ``query`` (the object's scene name, for evaluation only; None for
    background classes)."""

    key: str
    texts: tuple[str, ...]
    query: str | None


@dataclass
class CropSet:
    """Rendered crops. images (N, S, S, 3) uint8 RGB; label (N,) int64 class index; generic (N,) bool
    (a background crop: the generic phrases are positives too); view (N,) int64 global view id;
    scene (N,) int64 index into ``scene_names``; heldout (N,) bool (from the held-out views);
    distance (N,) float32 camera-to-object centre in metres (NaN for background crops; for the
    evaluation's breakdown by range)."""

    images: np.ndarray
    label: np.ndarray
    generic: np.ndarray
    view: np.ndarray
    scene: np.ndarray
    heldout: np.ndarray
    distance: np.ndarray
    scene_names: list[str]

    def subset(self, mask: np.ndarray) -> CropSet:
        return CropSet(
            self.images[mask], self.label[mask], self.generic[mask], self.view[mask], self.scene[mask],
            self.heldout[mask], self.distance[mask], self.scene_names,
        )  # fmt: skip


def _norm(text: str) -> str:
    return " ".join(
        w for w in re.sub(r"[^a-z0-9 ]", " ", text.lower()).split() if w not in ("a", "an", "the")
    )


def object_key(obj: SceneObject) -> str:
    """Class key of an object: its name without a trailing copy number ("tuna cans 3" -> "tuna cans")."""
    return re.sub(r"\s+\d+$", "", obj.name)


def colour_name(rgb: tuple[float, float, float]) -> str:
    """A basic colour word for an RGB colour in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    if v < 0.2:
        return "black"
    if s < 0.18:
        return "white" if v > 0.85 else "grey"
    hue = h * 360
    if hue < 15 or hue >= 345:
        return "red"
    if hue < 40:
        return "orange" if v > 0.6 else "brown"
    if hue < 70:
        return "yellow"
    if hue < 170:
        return "green"
    if hue < 260:
        return "blue"
    return "purple" if hue < 300 else "pink"


def build_classes(scenes: list[Scene]) -> list[CropClass]:
    """Training classes of all ``scenes``: one per object key (objects of the same name in several
    scenes share one), one per background region, and the generic background class (last)."""
    names = {_norm(o.name) for s in scenes for o in s.objects} | {
        _norm(object_key(o)) for s in scenes for o in s.objects
    }
    texts: dict[str, list[str]] = {}
    query: dict[str, str] = {}
    for s in scenes:
        for o in s.objects:
            key = object_key(o)
            query.setdefault(key, key)
            visual = f"{colour_name(o.color)} {SHAPE_NOUNS[o.shape]}"
            for t in [*o.descriptions, visual]:
                # Never train on an object's name (any object's): names are the evaluation queries.
                if _norm(t) not in names and t not in texts.setdefault(key, []):
                    texts[key].append(t)
    classes = [CropClass(k, tuple(v), query[k]) for k, v in texts.items() if v]
    missing = sorted(k for k, v in texts.items() if not v)
    if missing:
        raise ValueError(f"objects without any training text: {missing}")
    classes += [CropClass(f"background:{r}", t, None) for r, t in REGION_TEXTS.items()]
    classes.append(CropClass(GENERIC_KEY, GENERIC_PHRASES, None))
    return classes


def _regions(scene: Scene, depth: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per-pixel region name index into REGION_TEXTS (-1: unknown/none) from depth and scene geometry."""
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(depth)], -1)
    p = (ray * depth[..., None]) @ T[:3, :3].T + T[:3, 3]
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    keys = list(REGION_TEXTS)
    out = np.full((H, W), -1, np.int16)
    wall_h = scene.room.wall_height_m
    Wr, Dr = scene.room.size_m
    m = 0.03
    wall = (x < m) | (x > Wr - m) | (y < m) | (y > Dr - m)
    for iw in scene.room.interior_walls:
        a, b = np.asarray(iw.start), np.asarray(iw.end)
        ab = b - a
        t = np.clip(((x - a[0]) * ab[0] + (y - a[1]) * ab[1]) / max(ab @ ab, 1e-9), 0, 1)
        d = np.hypot(x - a[0] - t * ab[0], y - a[1] - t * ab[1])
        wall |= d < iw.thickness_m / 2 + m
    out[wall] = keys.index("wall")
    for f in scene.furniture:
        c, s = math.cos(math.radians(f.yaw_deg)), math.sin(math.radians(f.yaw_deg))
        dx, dy = x - f.pos[0], y - f.pos[1]
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        inside = (np.abs(lx) < f.size_m[0] / 2 + m) & (np.abs(ly) < f.size_m[1] / 2 + m)
        out[inside & (z < f.pos[2] + f.size_m[2] + 0.05)] = keys.index(f.kind)
    out[z < 0.015] = keys.index("floor")
    out[z > wall_h - 0.015] = keys.index("ceiling")
    out[depth <= 0] = -1
    return out


def _cut(img: np.ndarray, u0: int, v0: int, side: int) -> np.ndarray:
    """The side x side square with top-left (u0, v0) of img (H, W, C), zero outside the image."""
    H, W = img.shape[:2]
    out = np.zeros((side, side, *img.shape[2:]), img.dtype)
    a, b = max(u0, 0), min(u0 + side, W)
    c, d = max(v0, 0), min(v0 + side, H)
    if a < b and c < d:
        out[c - v0 : d - v0, a - u0 : b - u0] = img[c:d, a:b]
    return out


class _Sampler:
    """Cuts and labels crops from one rendered view."""

    def __init__(self, classes: list[CropClass], scene: Scene, rng: np.random.Generator) -> None:
        idx = {c.key: i for i, c in enumerate(classes)}
        self.obj_class = np.array([idx[object_key(o)] for o in scene.objects], np.int64)
        self.region_class = np.array([idx[f"background:{r}"] for r in REGION_TEXTS], np.int64)
        self.generic_class = idx[GENERIC_KEY]
        self.queried = set(REQUIRED_OBJECTS.get(scene.name, []))
        self.scene, self.rng = scene, rng

    def label(
        self, seg_crop: np.ndarray, reg_crop: np.ndarray, counts_all: np.ndarray
    ) -> tuple[int, bool, int] | None:
        """(class index, is background, object index or -1) of a crop, or None when it is ambiguous."""
        area = seg_crop.size
        ids = seg_crop[seg_crop >= 0]
        if ids.size < 0.03 * area:  # background
            valid = reg_crop[reg_crop >= 0]
            if valid.size:
                r = np.bincount(valid, minlength=len(REGION_TEXTS))
                if r.max() >= 0.5 * area:
                    return int(self.region_class[r.argmax()]), True, -1
            return self.generic_class, True, -1
        c = np.bincount(ids, minlength=len(counts_all))
        i = int(c.argmax())
        frac_crop, frac_obj = c[i] / area, c[i] / max(counts_all[i], 1)
        if frac_crop >= 0.15 and (frac_obj >= 0.5 or frac_crop >= 0.5) and c[i] >= 0.6 * ids.size:
            return int(self.obj_class[i]), False, i
        return None

    def sample(self, rgb, seg, reg, per_object: int, n_background: int, max_objects: int, size: int):
        H, W = seg.shape
        rng = self.rng
        counts_all = np.bincount(seg[seg >= 0], minlength=len(self.scene.objects))
        found = boxes_2d(seg, self.scene, MIN_OBJECT_PIXELS)
        if len(found) > max_objects:  # crowded views (store shelves) would otherwise dominate the data
            # The queried objects first: a shelf view shows 10-30 items, and at random the ones a
            # query names were cut from most of them (grocery: 129 held-out crops of them, kitchen 1,050).
            names = list(found)
            order = rng.permutation(len(names))
            order = sorted(order, key=lambda i: names[i] not in self.queried)  # stable: random within
            found = {names[i]: found[names[i]] for i in order[:max_objects]}
        boxes = list(found.values())
        squares: list[tuple[int, int, int]] = []
        for u0, v0, u1, v1 in boxes:
            extent = max(u1 - u0 + 1, v1 - v0 + 1)
            for _ in range(per_object):
                side = int(np.clip(extent * rng.uniform(0.5, 2.6), 0.07 * H, 0.7 * H))
                cu = (u0 + u1) / 2 + rng.uniform(-0.3, 0.3) * side
                cv = (v0 + v1) / 2 + rng.uniform(-0.3, 0.3) * side
                squares.append((int(cu - side / 2), int(cv - side / 2), side))
        for _ in range(n_background):
            side = int(rng.uniform(0.08, 0.5) * H)
            squares.append(
                (
                    int(rng.integers(-side // 2, W - side // 2)),
                    int(rng.integers(-side // 2, H - side // 2)),
                    side,
                )
            )
        crops, labels, generic, objects = [], [], [], []
        seg1, reg1 = seg + 1, reg + 1  # shifted so that the zero padding reads as "nothing" (-1)
        for u, v, side in squares:
            lab = self.label(_cut(seg1, u, v, side) - 1, _cut(reg1, u, v, side) - 1, counts_all)
            if lab is None:
                continue
            crops.append(resize_crops(_cut(rgb, u, v, side)[None], size)[0])
            labels.append(lab[0])
            generic.append(lab[1])
            objects.append(lab[2])
        return crops, labels, generic, objects


def _aim_pose(
    world: SimWorld,
    robot: RobotConfig,
    target: np.ndarray | None,
    cam: str,
    rng: np.random.Generator,
    max_distance_m: float,
) -> bool:
    """Put the robot at a random free pose; with ``target`` (x, y) so that camera ``cam`` faces it
    from 0.8 m to ``max_distance_m``."""
    Wr, Dr = world.scene.room.size_m
    cam_yaw = robot.camera(cam).extrinsic.rpy[2]
    for _ in range(30):
        if target is None:
            x, y = rng.uniform(0.3, Wr - 0.3), rng.uniform(0.3, Dr - 0.3)
            yaw = rng.uniform(-math.pi, math.pi)
        else:
            d, bearing = rng.uniform(0.8, max_distance_m), rng.uniform(-math.pi, math.pi)
            x, y = target[0] + d * math.cos(bearing), target[1] + d * math.sin(bearing)
            yaw = bearing + math.pi - cam_yaw + rng.normal(0.0, 0.25)
        try:
            world.set_base_pose(float(x), float(y), float(yaw))
            return True
        except PoseInCollision:
            continue
    return False


@dataclass(frozen=True)
class RandomView:
    """One rendered view of :func:`random_views`: index ``k``, the camera, and its render (rgb, seg,
    depth, T_world_cam at the mapper's image size)."""

    k: int
    camera: Camera
    render: RenderOutput


def random_views(
    world: SimWorld,
    robot: RobotConfig,
    n_views: int,
    rng: np.random.Generator,
    max_distance_m: float,
    *,
    see_queried: int = 0,
) -> Iterator[RandomView]:
    """Render up to ``n_views`` random views of ``world``'s scene (see the module docstring: aimed at
    a queried object half the time, at any object 35 %, unaimed 15 %; random camera, torso height,
    light intensity and tint), at the mapper's image size. Views whose pose finds no free spot are
    skipped (their index too). With ``see_queried`` > 0 a view aimed at a queried object is re-aimed
    up to that many times until the object covers at least ``MIN_OBJECT_PIXELS`` pixels (an item on
    a store shelf or in a cooler is hidden from most bearings: the egg carton showed in 2 of 200
    grocery views). The lights are restored afterwards."""
    scene = world.scene
    queried = [scene.object(n) for n in REQUIRED_OBJECTS.get(scene.name, [])]
    index = {o.name: i for i, o in enumerate(scene.objects)}
    s = robot.mapping.image_downscale
    light0 = world.model.light_diffuse.copy()
    try:
        for k in range(n_views):
            cam = robot.cameras[int(rng.integers(len(robot.cameras)))]
            r = rng.random()
            aim = None
            if r < 0.85:
                pool = queried if (queried and r < 0.5) else scene.objects
                aim = pool[int(rng.integers(len(pool)))]
            target = None if aim is None else np.asarray(aim.pos[:2])
            tries = 1 + (see_queried if aim is not None and r < 0.5 and queried else 0)
            render = None
            for _ in range(tries):
                if not _aim_pose(world, robot, target, cam.name, rng, max_distance_m):
                    continue
                world.set_torso_height(rng.uniform(robot.torso.min_height_m, robot.torso.max_height_m))
                tint = rng.uniform(0.55, 1.45) * (1 + rng.normal(0, 0.08, 3))
                world.model.light_diffuse[:] = np.clip(light0 * tint, 0, 1)
                render = world.render(cam.name, cam.resolution[0] // s, cam.resolution[1] // s)
                if tries == 1 or _shows(render.seg, index[aim.name]):
                    break
            if render is not None:
                yield RandomView(k, cam, render)
    finally:
        world.model.light_diffuse[:] = light0


def _shows(seg: np.ndarray, obj: int) -> bool:
    """Does object index ``obj`` cover at least ``MIN_OBJECT_PIXELS`` pixels of ``seg`` (a crop anchor,
    as :func:`sim.ground_truth.boxes_2d` counts)?"""
    return int(np.count_nonzero(seg == obj)) >= MIN_OBJECT_PIXELS


def object_centres(scene: Scene) -> np.ndarray:
    """(O, 3) centres of ``scene.objects`` in the map frame (``pos`` is the bottom centre)."""
    return np.array(
        [(o.pos[0], o.pos[1], o.pos[2] + o.size_m[2] / 2) for o in scene.objects], np.float64
    ).reshape(-1, 3)


def render_crops(
    scene: Scene,
    robot: RobotConfig,
    classes: list[CropClass],
    n_views: int,
    *,
    seed: int,
    size: int,
    heldout_fraction: float,
    per_object: int = 4,
    n_background: int = 5,
    max_objects: int = 6,
    max_distance_m: float = 3.2,
    view_offset: int = 0,
    see_queried: int = 0,
    progress: Callable[[int], None] | None = None,
) -> CropSet:
    """Render ``n_views`` random views of ``scene`` and cut labelled crops (see the module docstring).

    The last ``heldout_fraction`` of the views are marked held out (their crops are for evaluation).
    ``progress(done_views)`` is called every 50 views.
    """
    rng = np.random.default_rng(seed)
    sampler = _Sampler(classes, scene, rng)
    s = robot.mapping.image_downscale
    images, labels, generic, views, distance = [], [], [], [], []
    centres = object_centres(scene)
    n_train = int(round(n_views * (1 - heldout_fraction)))
    with SimWorld(scene, robot) as world:
        for view in random_views(world, robot, n_views, rng, max_distance_m, see_queried=see_queried):
            out = view.render
            reg = _regions(scene, out.depth, view.camera.intrinsics.matrix(1 / s), out.T_world_cam)
            c, lab, gen, obj = sampler.sample(
                out.rgb, out.seg, reg, per_object, n_background, max_objects, size
            )
            images += c
            labels += lab
            generic += gen
            views += [view.k] * len(c)
            d = np.linalg.norm(centres - out.T_world_cam[:3, 3], axis=1)
            distance += [float(d[i]) if i >= 0 else math.nan for i in obj]
            if progress is not None and (view.k + 1) % 50 == 0:
                progress(view.k + 1)
    n = len(images)
    view_ids = np.asarray(views, np.int64)
    return CropSet(
        images=np.stack(images) if n else np.zeros((0, size, size, 3), np.uint8),
        label=np.asarray(labels, np.int64),
        generic=np.asarray(generic, bool),
        view=view_ids + view_offset,
        scene=np.zeros(n, np.int64),
        heldout=view_ids >= n_train,
        distance=np.asarray(distance, np.float32),
        scene_names=[scene.name],
    )


def concat(sets: list[CropSet]) -> CropSet:
    """One CropSet of several scenes' sets (scene indices renumbered)."""
    return CropSet(
        images=np.concatenate([s.images for s in sets]),
        label=np.concatenate([s.label for s in sets]),
        generic=np.concatenate([s.generic for s in sets]),
        view=np.concatenate([s.view for s in sets]),
        scene=np.concatenate([np.full(len(s.label), i, np.int64) for i, s in enumerate(sets)]),
        heldout=np.concatenate([s.heldout for s in sets]),
        distance=np.concatenate([s.distance for s in sets]),
        scene_names=[s.scene_names[0] for s in sets],
    )
