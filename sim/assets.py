"""Procedural assets: furniture and object shapes built from MuJoCo primitives, and drawn textures.

Interface used by :mod:`sim.world` (the MJCF builder):

- :func:`object_geoms` / :func:`furniture_geoms` turn a scene item into a list of :class:`GeomSpec`
  in the item's *local* frame: origin at the bottom centre of its bounding box, x/y/z along the box
  axes before the item's yaw. Every geom lies inside the box ``[-sx/2, sx/2] x [-sy/2, sy/2] x [0, sz]``.
  The item's *front* (label face, door, screen, clock face, the side a person uses) faces local +x, so
  a 0.5 m wide, 0.35 m deep microwave has ``size_m = (0.35, 0.5, 0.3)``. Long or double-sided items
  (``aisle_shelf``, sofa seat, bananas, tools lying down) run along x.
- :func:`support_surfaces` (and :func:`shelf_board_heights`, :func:`aisle_bays`) say where objects
  can stand on furniture: scene authors set an object's ``pos.z`` to one of these heights (plus the
  furniture's ``pos.z``) with its footprint inside the surface's rectangle.
- A scene item's ``style`` picks a variant of its template (``sim.scene.OBJECT_STYLES`` /
  ``FURNITURE_STYLES``): appliance microwave / toaster / coffee_maker / printer, tool screwdriver /
  scissors, fridge closed / cooler (open display case with boards).
- :func:`draw_texture` renders an RGB texture image (H, W, 3) uint8 for a :class:`TextureSpec`.
  :mod:`sim.world` puts it on every face of a cube texture, turned so text stands upright on the
  four sides; the top (+z) face keeps the image's top towards geom +y (:func:`_shape_clock` relies
  on that).

Colour roles: ``obj.color`` is the main body, ``obj.accent_color`` the secondary part (cap, handle,
lid, trigger head, shade, pot, headband, door panel...); ``obj.pattern`` and ``obj.label`` are drawn
on the main body's texture (a label band with the text, as on real packaging). Textured geoms carry
``rgba`` white, because the texture already holds the colours.

No downloaded assets: everything here is generated from the scene file's parameters.
"""

from __future__ import annotations

import colorsys
import hashlib
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np

from sim.scene import Furniture, SceneObject, Texture

GeomType = Literal["box", "cylinder", "sphere", "capsule", "ellipsoid"]
RGB = tuple[float, float, float]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class TextureSpec:
    """A drawn texture: ``kind`` is a scene ``Texture`` name or one of :data:`ASSET_TEXTURES`;
    ``label`` is printed text (or None).

    ``key`` identifies the image so identical specs share one MuJoCo texture.
    """

    kind: str
    color: tuple[float, float, float]
    accent: tuple[float, float, float] | None = None
    label: str | None = None

    @property
    def key(self) -> str:
        raw = f"{self.kind}_{self.color}_{self.accent}_{self.label}"
        return "tex_" + "".join(ch if ch.isalnum() else "_" for ch in raw)


@dataclass(frozen=True)
class GeomSpec:
    """One primitive in an item's local frame.

    size: MuJoCo half-sizes for the type (box: (hx, hy, hz); cylinder/capsule: (radius, half-length, 0);
    sphere: (radius, 0, 0); ellipsoid: (rx, ry, rz)). pos: (3,) centre. quat: (w, x, y, z).
    rgba: colour multiplied with the texture. texture: drawn texture, or None for flat colour.
    """

    type: GeomType
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    texture: TextureSpec | None = None


@dataclass(frozen=True)
class Support:
    """A horizontal surface objects can stand on, in the furniture's local frame (before yaw).

    z: height of the surface above the furniture's base (m); rect: (x0, x1, y0, y1) its extent.
    """

    z: float
    rect: tuple[float, float, float, float]


# ---------------------------------------------------------------------------------------------------
# Geometry helpers


def quat_axis_angle(axis: Vec3, angle: float) -> Quat:
    """Unit quaternion (w, x, y, z) rotating by ``angle`` (rad) about ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(angle / 2)
    return (math.cos(angle / 2), float(a[0] * s), float(a[1] * s), float(a[2] * s))


def quat_mul(q1: Quat, q2: Quat) -> Quat:
    """Hamilton product ``q1 * q2`` (apply q2 first, then q1)."""
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


def quat_matrix(q: Quat) -> np.ndarray:
    """3x3 rotation matrix of the unit quaternion ``q`` = (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# Rotations that turn a geom's z axis (cylinder/capsule axis) onto x or y.
Q_Z_TO_X = quat_axis_angle((0, 1, 0), math.pi / 2)
Q_Z_TO_Y = quat_axis_angle((1, 0, 0), -math.pi / 2)


def geom_bounds(g: GeomSpec) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lo (3,), hi (3,)) of geom ``g`` in its item's local frame."""
    R = quat_matrix(g.quat)
    if g.type == "box":
        ext = np.abs(R) @ np.asarray(g.size)
    elif g.type == "sphere":
        ext = np.full(3, g.size[0])
    elif g.type == "ellipsoid":
        ext = np.sqrt((R * np.asarray(g.size)) ** 2 @ np.ones(3))
    else:  # cylinder / capsule along the geom's z axis
        r, h = g.size[0], g.size[1]
        a = np.abs(R[:, 2])
        ext = h * a + (r if g.type == "capsule" else r * np.sqrt(np.clip(1 - a * a, 0, 1)))
    c = np.asarray(g.pos)
    return c - ext, c + ext


def geoms_bounds(geoms: list[GeomSpec]) -> tuple[np.ndarray, np.ndarray]:
    """Union of :func:`geom_bounds` over ``geoms``: (lo (3,), hi (3,))."""
    los, his = zip(*(geom_bounds(g) for g in geoms), strict=True)
    return np.min(los, axis=0), np.max(his, axis=0)


def _rgba(c: RGB, alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (float(c[0]), float(c[1]), float(c[2]), alpha)


WHITE = (1.0, 1.0, 1.0, 1.0)


def _paint(color: RGB, tex: TextureSpec | None) -> dict:
    """rgba/texture keyword arguments: white rgba under a texture (it holds the colour), else the colour."""
    return {"rgba": WHITE, "texture": tex} if tex is not None else {"rgba": _rgba(color)}


def _box(center: Vec3, half: Vec3, color: RGB, tex: TextureSpec | None = None, quat: Quat | None = None):
    return GeomSpec(
        "box",
        tuple(float(v) for v in half),
        tuple(float(v) for v in center),
        quat=quat or (1.0, 0.0, 0.0, 0.0),
        **_paint(color, tex),
    )


def _span_box(lo: Vec3, hi: Vec3, color: RGB, tex: TextureSpec | None = None) -> GeomSpec:
    """An axis-aligned box from corner ``lo`` to corner ``hi``."""
    c = tuple((a + b) / 2 for a, b in zip(lo, hi, strict=True))
    h = tuple((b - a) / 2 for a, b in zip(lo, hi, strict=True))
    return _box(c, h, color, tex)


def _cyl(
    center: Vec3,
    radius: float,
    half_len: float,
    color: RGB,
    tex: TextureSpec | None = None,
    quat: Quat | None = None,
    kind: GeomType = "cylinder",
    alpha: float = 1.0,
) -> GeomSpec:
    paint = _paint(color, tex)
    if tex is None:
        paint["rgba"] = _rgba(color, alpha)
    return GeomSpec(
        kind,
        (float(radius), float(half_len), 0.0),
        tuple(float(v) for v in center),
        quat=quat or (1.0, 0.0, 0.0, 0.0),
        **paint,
    )


def _capsule_between(p0: Vec3, p1: Vec3, radius: float, color: RGB) -> GeomSpec:
    """A capsule whose axis runs from ``p0`` to ``p1`` (the caps extend ``radius`` beyond them)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    d = b - a
    length = float(np.linalg.norm(d))
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    if np.linalg.norm(axis) < 1e-9:
        q: Quat = (1.0, 0.0, 0.0, 0.0) if d[2] >= 0 else quat_axis_angle((1, 0, 0), math.pi)
    else:
        q = quat_axis_angle(tuple(axis), math.acos(float(np.clip(d[2] / length, -1, 1))))
    return _cyl(tuple((a + b) / 2), radius, length / 2, color, quat=q, kind="capsule")


def _sphere(center: Vec3, r: float, color: RGB, tex: TextureSpec | None = None) -> GeomSpec:
    return GeomSpec("sphere", (float(r), 0.0, 0.0), tuple(float(v) for v in center), **_paint(color, tex))


def _ellipsoid(center: Vec3, radii: Vec3, color: RGB, tex: TextureSpec | None = None, alpha: float = 1.0):
    paint = _paint(color, tex)
    if tex is None:
        paint["rgba"] = _rgba(color, alpha)
    return GeomSpec("ellipsoid", tuple(float(v) for v in radii), tuple(float(v) for v in center), **paint)


def _fit(geoms: list[GeomSpec], size: Vec3) -> list[GeomSpec]:
    """Scale ``geoms`` uniformly so their bounds fill the box ``size`` as far as they can, centred in
    x/y with the bottom at z = 0. Templates are designed in the box's proportions (or at unit scale)
    and then fitted, so every geom is inside the item's box by construction; a design that already
    touches the box is left unchanged."""
    lo, hi = geoms_bounds(geoms)
    ext = np.maximum(hi - lo, 1e-9)
    s = float(np.min(np.asarray(size) / ext)) * (1 - 1e-9)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return [
        replace(
            g,
            pos=tuple(float(v) for v in (np.asarray(g.pos) + shift) * s),
            size=tuple(float(v) * s for v in g.size),
        )
        for g in geoms
    ]


def _shade(c: RGB, f: float) -> RGB:
    """``c`` scaled by ``f`` (< 1 darker, > 1 lighter), clipped to [0, 1]."""
    return tuple(float(np.clip(v * f, 0, 1)) for v in c)


def _hue_shift(c: RGB, dh: float, dv: float = 0.0) -> RGB:
    h, s, v = colorsys.rgb_to_hsv(*c)
    return tuple(
        float(x) for x in colorsys.hsv_to_rgb((h + dh) % 1.0, max(s, 0.35), np.clip(v + dv, 0.15, 1))
    )


DARK: RGB = (0.08, 0.08, 0.09)
METAL: RGB = (0.72, 0.73, 0.75)
GLASS: RGB = (0.12, 0.16, 0.2)


# ---------------------------------------------------------------------------------------------------
# Furniture


def shelf_board_heights(f: Furniture) -> list[float]:
    """Top-surface heights (m above the furniture's base) of the boards of a ``shelf``, ``aisle_shelf``
    or ``fridge`` with ``style: cooler``, lowest first.

    Shelves: the lowest board's top is at ``z0 = min(0.12, sz/4)`` (a kick plinth under it), the
    highest at ``sz`` (the top), with ``n = max(1, round((sz - z0) / 0.4))`` equal gaps: a 1.8 m shelf
    has boards at 0.12, 0.54, 0.96, 1.38, 1.80 m; a 1.6 m one at 0.12, 0.49, 0.86, 1.23, 1.60 m.
    Coolers: ``z0 = min(0.2, sz/4)`` and ``n`` boards spaced equally below the roof canopy (which fills
    the top ``max(0.2, 0.12 sz)``): a 2.0 m cooler has boards at 0.20, 0.59, 0.98, 1.37 m.
    """
    sz = f.size_m[2]
    if f.kind in ("shelf", "aisle_shelf"):
        z0 = min(0.12, sz / 4)
        n = max(1, round((sz - z0) / 0.4))
        return [z0 + k * (sz - z0) / n for k in range(n + 1)]
    if f.kind == "fridge" and f.style == "cooler":
        z0 = min(0.2, sz / 4)
        usable = sz - _cooler_canopy(f) - z0
        n = max(1, round(usable / 0.4))
        return [z0 + k * usable / n for k in range(n)]
    raise ValueError(f"furniture {f.name!r}: kind {f.kind!r} (style {f.style}) has no shelf boards")


def _cooler_canopy(f: Furniture) -> float:
    """Height of a cooler's roof and light canopy at its top."""
    return max(0.2, 0.12 * f.size_m[2])


_BOARD_T = 0.025  # shelf board thickness (m)
_TOP_T = 0.04  # counter / table top thickness (m)


def _counter(f: Furniture) -> list[GeomSpec]:
    """Carcass with door fronts and handles facing +x, a recessed toe kick, and a top slab."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    body_c = f.surface.color
    top_c = (0.86, 0.86, 0.84) if f.kind != "cabinet" else _shade(body_c, 0.8)
    top_tex = TextureSpec("marble", top_c, (0.55, 0.55, 0.57)) if f.kind != "cabinet" else tex
    kick = min(0.1, 0.12 * sz)
    inset = min(0.05, 0.1 * sx)
    door_t = min(0.02, 0.05 * sx)
    g = [
        _span_box((-sx / 2 + inset, -sy / 2 + inset, 0), (sx / 2 - inset - 0.02, sy / 2 - inset, kick), DARK),
        _span_box((-sx / 2, -sy / 2, kick), (sx / 2 - door_t, sy / 2, sz - _TOP_T), body_c, tex),
        _span_box((-sx / 2, -sy / 2, sz - _TOP_T), (sx / 2, sy / 2, sz), top_c, top_tex),
    ]
    n_doors = max(1, round(sy / 0.6))
    w = sy / n_doors
    door_c = _shade(body_c, 1.12)
    for i in range(n_doors):
        y0 = -sy / 2 + i * w
        g.append(
            _span_box(
                (sx / 2 - door_t, y0 + 0.005, kick + 0.005),
                (sx / 2 - 0.004, y0 + w - 0.005, sz - _TOP_T - 0.005),
                door_c,
                tex,
            )
        )
        hy = y0 + (0.8 * w if i % 2 == 0 else 0.2 * w)
        hz = sz - _TOP_T - min(0.12, 0.15 * sz)
        g.append(_span_box((sx / 2 - 0.004, hy - 0.006, hz - 0.05), (sx / 2, hy + 0.006, hz + 0.05), METAL))
    return g


def _table(f: Furniture) -> list[GeomSpec]:
    """Top slab on four legs; a desk adds a modesty panel at the back (-x) and a drawer pedestal."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    leg = min(0.05, 0.1 * min(sx, sy))
    top_t = min(_TOP_T, 0.2 * sz)
    leg_c = _shade(f.surface.color, 0.55) if f.kind == "table" else (0.25, 0.25, 0.27)
    g = [_span_box((-sx / 2, -sy / 2, sz - top_t), (sx / 2, sy / 2, sz), f.surface.color, tex)]
    m = min(0.04, 0.05 * min(sx, sy))
    for ex in (-1, 1):
        for ey in (-1, 1):
            x = ex * (sx / 2 - m - leg / 2)
            y = ey * (sy / 2 - m - leg / 2)
            g.append(_span_box((x - leg / 2, y - leg / 2, 0), (x + leg / 2, y + leg / 2, sz - top_t), leg_c))
    if f.kind == "desk":
        g.append(
            _span_box(
                (-sx / 2 + m, -sy / 2 + m + leg, 0.35 * sz),
                (-sx / 2 + m + 0.02, sy / 2 - m - leg, sz - top_t),
                leg_c,
            )
        )
        pw = min(0.4, 0.3 * sy)
        y1 = sy / 2 - m - leg
        g.append(
            _span_box(
                (-sx / 2 + m + 0.02, y1 - pw, 0.02), (sx / 2 - m - 0.05, y1, sz - top_t), f.surface.color, tex
            )
        )
        for k in range(3):
            z = 0.02 + (k + 0.5) * (sz - top_t - 0.02) / 3
            g.append(
                _span_box(
                    (sx / 2 - m - 0.05, y1 - pw / 2 - 0.05, z - 0.006),
                    (sx / 2 - m - 0.03, y1 - pw / 2 + 0.05, z + 0.006),
                    METAL,
                )
            )
    return g


def chair_seat_height(f: Furniture) -> float:
    """Seat-top height of a ``chair`` (m above its base)."""
    return min(0.46, 0.52 * f.size_m[2])


def _chair_dims(f: Furniture) -> tuple[float, float]:
    """(leg / back post width, backrest thickness) of a chair."""
    sx, sy, _ = f.size_m
    return min(0.035, 0.08 * min(sx, sy)), min(0.04, 0.1 * sx)


def _chair(f: Furniture) -> list[GeomSpec]:
    """Seat on four legs with a backrest between the two back posts at -x (the sitter faces +x)."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    seat = chair_seat_height(f)
    leg, bt = _chair_dims(f)
    frame = (0.2, 0.2, 0.22)
    st = min(0.05, 0.12 * seat)
    g = [_span_box((-sx / 2, -sy / 2, seat - st), (sx / 2, sy / 2, seat), f.surface.color, tex)]
    for ex in (-1, 1):
        for ey in (-1, 1):
            x, y = ex * (sx / 2 - leg / 2), ey * (sy / 2 - leg / 2)
            top = sz if ex < 0 else seat - st
            g.append(_span_box((x - leg / 2, y - leg / 2, 0), (x + leg / 2, y + leg / 2, top), frame))
    g.append(
        _span_box(
            (-sx / 2, -sy / 2 + leg, seat + 0.45 * (sz - seat)),
            (-sx / 2 + bt, sy / 2 - leg, sz),
            f.surface.color,
            tex,
        )
    )
    return g


def _shelf_dims(f: Furniture) -> tuple[float, float]:
    """(upright thickness, back panel / spine thickness) of a shelf or aisle shelf."""
    sx, sy, _ = f.size_m
    up = min(0.04, 0.1 * min(sx, sy))
    return up, (0.015 if f.kind == "shelf" else min(0.02, 0.1 * sy))


def aisle_bays(f: Furniture) -> list[tuple[float, float]]:
    """Free x-ranges (x0, x1) between the uprights of an ``aisle_shelf`` (local frame), west to east:
    uprights stand every ``sx / round(sx / 1.25)`` m, so objects must sit inside one bay."""
    sx = f.size_m[0]
    up, _ = _shelf_dims(f)
    n = max(1, round(sx / 1.25))
    w = sx / n
    return [
        (-sx / 2 + k * w + (up if k == 0 else up / 2), -sx / 2 + (k + 1) * w - (up if k == n - 1 else up / 2))
        for k in range(n)
    ]


def _shelf_frame(f: Furniture) -> list[GeomSpec]:
    """Shelf: uprights at +-y, back panel at -x, boards at :func:`shelf_board_heights`.
    aisle_shelf: long along x, double-sided: a central spine, uprights between the :func:`aisle_bays`,
    boards both sides."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    frame_c = _shade(f.surface.color, 0.7)
    boards = shelf_board_heights(f)
    up, back = _shelf_dims(f)
    g: list[GeomSpec] = []
    if f.kind == "shelf":
        g.append(_span_box((-sx / 2, -sy / 2 + up, 0), (-sx / 2 + back, sy / 2 - up, sz), frame_c))
        g.append(_span_box((-sx / 2, -sy / 2, 0), (sx / 2, -sy / 2 + up, sz), frame_c))
        g.append(_span_box((-sx / 2, sy / 2 - up, 0), (sx / 2, sy / 2, sz), frame_c))
        for z in boards:
            g.append(
                _span_box(
                    (-sx / 2 + back, -sy / 2 + up, max(0.0, z - _BOARD_T)),
                    (sx / 2, sy / 2 - up, z),
                    f.surface.color,
                    tex,
                )
            )
        return g
    g.append(_span_box((-sx / 2, -back / 2, 0), (sx / 2, back / 2, sz), frame_c))
    bays = aisle_bays(f)
    edges = [-sx / 2] + [e for b in bays for e in b] + [sx / 2]
    for x0, x1 in zip(edges[::2], edges[1::2], strict=True):
        g.append(_span_box((x0, -sy / 2, 0), (x1, sy / 2, sz), frame_c))
    for z in boards:
        for ey in (-1, 1):
            y0, y1 = sorted((ey * back / 2, ey * sy / 2))
            g.append(_span_box((-sx / 2, y0, max(0.0, z - _BOARD_T)), (sx / 2, y1, z), f.surface.color, tex))
    return g


def sofa_seat_height(f: Furniture) -> float:
    """Seat-cushion top height of a ``sofa`` (m above its base)."""
    return min(0.45, 0.55 * f.size_m[2])


def _sofa_dims(f: Furniture) -> tuple[float, float]:
    """(back depth along x, arm width along y) of a sofa."""
    sx, sy, _ = f.size_m
    return min(0.22, 0.25 * sx), min(0.2, 0.12 * sy)


def _sofa(f: Furniture) -> list[GeomSpec]:
    """Base, seat cushions, backrest at -x and arms at +-y on short legs (the sitters face +x)."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    c = f.surface.color
    seat = sofa_seat_height(f)
    back, arm = _sofa_dims(f)
    legh = min(0.06, 0.1 * sz)
    arm_h = min(seat + 0.2, 0.8 * sz)
    g = [_span_box((-sx / 2, -sy / 2, legh), (sx / 2, sy / 2, seat - 0.12), _shade(c, 0.85), tex)]
    n = max(1, round((sy - 2 * arm) / 0.6))
    w = (sy - 2 * arm) / n
    for i in range(n):
        y0 = -sy / 2 + arm + i * w
        # Seat cushions touch (a continuous support); alternate shades show the seams.
        ci = c if i % 2 == 0 else _shade(c, 0.92)
        g.append(
            _span_box(
                (-sx / 2 + back, y0, seat - 0.12),
                (sx / 2, y0 + w, seat),
                ci,
                TextureSpec(f.surface.texture, ci),
            )
        )
        g.append(
            _span_box(
                (-sx / 2 + back * 0.35, y0 + 0.005, seat), (-sx / 2 + back, y0 + w - 0.005, sz - 0.03), c, tex
            )
        )
    g.append(
        _span_box((-sx / 2, -sy / 2, seat - 0.12), (-sx / 2 + back * 0.35, sy / 2, sz), _shade(c, 0.85), tex)
    )
    for ey in (-1, 1):
        y0, y1 = sorted((ey * sy / 2, ey * (sy / 2 - arm)))
        g.append(_span_box((-sx / 2, y0, seat - 0.12), (sx / 2, y1, arm_h), _shade(c, 0.9), tex))
    for ex in (-1, 1):
        for ey in (-1, 1):
            x, y = ex * (sx / 2 - 0.06), ey * (sy / 2 - 0.06)
            g.append(_span_box((x - 0.025, y - 0.025, 0), (x + 0.025, y + 0.025, legh), DARK))
    return g


def _cooler_wall(f: Furniture) -> float:
    """Back and side wall thickness of a cooler."""
    return min(0.04, 0.1 * min(f.size_m[0], f.size_m[1]))


def _fridge(f: Furniture) -> list[GeomSpec]:
    """closed: a tall body with a freezer and a fridge door on +x and vertical handles.
    cooler: an open-front display case (back, sides, roof with a light canopy, boards)."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    c = f.surface.color
    if f.style != "cooler":
        dt = min(0.05, 0.1 * sx)  # door thickness; the outer 40 % of it is the handle's depth
        split = 0.68 * sz
        g = [_span_box((-sx / 2, -sy / 2, 0), (sx / 2 - dt, sy / 2, sz), c, tex)]
        for z0, z1 in ((0.01 * sz, split - 0.005 * sz), (split + 0.005 * sz, 0.99 * sz)):
            door = (sx / 2 - dt, -sy / 2 + 0.005 * sy, z0), (sx / 2 - 0.4 * dt, sy / 2 - 0.005 * sy, z1)
            g.append(_span_box(*door, _shade(c, 1.05), tex))
            hl = min(0.3, 0.4 * (z1 - z0))
            zc = z1 - 0.1 * (z1 - z0) - hl / 2 if z0 < split else z0 + 0.1 * (z1 - z0) + hl / 2
            g.append(
                _span_box((sx / 2 - 0.4 * dt, 0.4 * sy, zc - hl / 2), (sx / 2, 0.43 * sy, zc + hl / 2), METAL)
            )
        return g
    wall = _cooler_wall(f)
    boards = shelf_board_heights(f)
    canopy = _cooler_canopy(f)
    g = [
        _span_box((-sx / 2, -sy / 2, 0), (-sx / 2 + wall, sy / 2, sz), c, tex),
        _span_box((-sx / 2, -sy / 2, sz - canopy * 0.5), (sx / 2, sy / 2, sz), c, tex),
        _span_box(
            (sx / 2 - 0.04, -sy / 2 + wall, sz - canopy * 0.9),
            (sx / 2, sy / 2 - wall, sz - canopy * 0.5),
            (0.95, 0.97, 1.0),
        ),
        _span_box(
            (-sx / 2 + wall, -sy / 2 + wall, 0), (sx / 2, sy / 2 - wall, boards[0] - _BOARD_T), _shade(c, 0.6)
        ),
    ]
    for ey in (-1, 1):
        y0, y1 = sorted((ey * sy / 2, ey * (sy / 2 - wall)))
        g.append(_span_box((-sx / 2, y0, 0), (sx / 2, y1, sz), c, tex))
    for z in boards:
        g.append(
            _span_box(
                (-sx / 2 + wall, -sy / 2 + wall, z - _BOARD_T),
                (sx / 2, sy / 2 - wall, z),
                METAL,
                TextureSpec("metal", METAL),
            )
        )
    return g


def _crate(f: Furniture) -> list[GeomSpec]:
    """A solid box (crate, display stand, plinth) with a slightly darker base band."""
    sx, sy, sz = f.size_m
    tex = TextureSpec(f.surface.texture, f.surface.color)
    band = min(0.05, 0.1 * sz)
    return [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, band), _shade(f.surface.color, 0.6)),
        _span_box((-sx / 2, -sy / 2, band), (sx / 2, sy / 2, sz), f.surface.color, tex),
    ]


_FURNITURE: dict[str, Callable[[Furniture], list[GeomSpec]]] = {
    "counter": _counter,
    "island": _counter,
    "cabinet": _counter,
    "table": _table,
    "desk": _table,
    "chair": _chair,
    "shelf": _shelf_frame,
    "aisle_shelf": _shelf_frame,
    "sofa": _sofa,
    "fridge": _fridge,
    "box": _crate,
}


def furniture_geoms(f: Furniture) -> list[GeomSpec]:
    """Geoms of furniture ``f`` in its local frame (see the module docstring)."""
    if f.kind not in _FURNITURE:
        raise ValueError(f"furniture {f.name!r}: unknown kind {f.kind!r}; valid: {sorted(_FURNITURE)}")
    return _FURNITURE[f.kind](f)


def support_surfaces(f: Furniture) -> list[Support]:
    """Surfaces of ``f`` objects can stand on (local frame, before yaw), lowest first.

    Tops of counters, tables, desks, cabinets, boxes and fridges; the boards of shelves and coolers
    (an aisle shelf's boards on both sides of its spine, one rectangle per bay); the seat of a chair
    (in front of its backrest) or a sofa (between its back and arms).
    """
    sx, sy, sz = f.size_m
    if f.kind == "aisle_shelf":
        _, spine = _shelf_dims(f)
        sides = ((-sy / 2, -spine / 2), (spine / 2, sy / 2))
        return [
            Support(z, (x0, x1, y0, y1))
            for z in shelf_board_heights(f)
            for x0, x1 in aisle_bays(f)
            for y0, y1 in sides
        ]
    if f.kind == "shelf":
        up, back = _shelf_dims(f)
        return [
            Support(z, (-sx / 2 + back, sx / 2, -sy / 2 + up, sy / 2 - up)) for z in shelf_board_heights(f)
        ]
    if f.kind == "fridge" and f.style == "cooler":
        wall = _cooler_wall(f)
        return [
            Support(z, (-sx / 2 + wall, sx / 2, -sy / 2 + wall, sy / 2 - wall))
            for z in shelf_board_heights(f)
        ]
    if f.kind == "chair":
        leg, bt = _chair_dims(f)
        return [Support(chair_seat_height(f), (-sx / 2 + max(leg, bt), sx / 2, -sy / 2, sy / 2))]
    if f.kind == "sofa":
        back, arm = _sofa_dims(f)
        return [Support(sofa_seat_height(f), (-sx / 2 + back, sx / 2, -sy / 2 + arm, sy / 2 - arm))]
    return [Support(sz, (-sx / 2, sx / 2, -sy / 2, sy / 2))]


# ---------------------------------------------------------------------------------------------------
# Textures

# The finishes a scene file may name (the schema's Texture literal is the one list).
SCENE_TEXTURES: tuple[str, ...] = typing.get_args(Texture)
# Kinds used by the shape templates themselves (not selectable in scene files).
ASSET_TEXTURES = ("keys", "clock_face", "screen", "whiteboard")


def _noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Tileable smooth value noise (size, size) in about [0, 1] with ``cells`` features per side."""
    g = rng.random((cells, cells)).astype(np.float32)
    big = cv2.resize(np.tile(g, (3, 3)), (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    return big[size : 2 * size, size : 2 * size]


def _fbm(rng: np.random.Generator, size: int, cells: int = 4, octaves: int = 4) -> np.ndarray:
    """Fractal noise (size, size): octaves of :func:`_noise`, normalised to [0, 1]."""
    acc = np.zeros((size, size), np.float32)
    for k in range(octaves):
        acc += _noise(rng, size, min(cells * 2**k, size)) / 2**k
    acc -= acc.min()
    return acc / max(float(acc.max()), 1e-6)


def _solid(size: int, c: np.ndarray) -> np.ndarray:
    return np.broadcast_to(c, (size, size, 3)).astype(np.float32).copy()


def _lum(c: np.ndarray) -> float:
    return float(0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2])


def _contrast(c: np.ndarray) -> np.ndarray:
    """A colour that stands out against ``c``: darker if ``c`` is light, lighter if dark."""
    return c * 0.55 if _lum(c) > 0.45 else np.clip(c * 0.5 + 0.45, 0, 1)


def _tex_plain(rng, n, c, a):
    return _solid(n, c)


def _tex_wood(rng, n, c, a):
    yy = np.arange(n, dtype=np.float32)[:, None] / n
    warp = _fbm(rng, n, 3, 3)
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (yy * 18 + warp * 2.5))
    streak = _noise(rng, n, 64)
    shade = 0.8 + 0.14 * rings + 0.08 * streak
    img = _solid(n, c) * shade[..., None]
    for k in range(1, 4):  # plank seams
        img[k * n // 4 - 1 : k * n // 4 + 1] *= 0.55
    return img


def _tex_tiles(rng, n, c, a):
    grout = a if a is not None else _contrast(c) * 0.9 + c * 0.1
    k = 4
    t = n // k
    img = _solid(n, c) * (0.96 + 0.06 * _fbm(rng, n, 8, 2))[..., None]
    for i in range(k):
        for j in range(k):
            img[i * t : (i + 1) * t, j * t : (j + 1) * t] *= 0.94 + 0.08 * rng.random()
    w = max(2, n // 96)
    for i in range(k):
        img[i * t : i * t + w] = grout
        img[:, i * t : i * t + w] = grout
    return img


def _tex_carpet(rng, n, c, a):
    fine = rng.random((n, n)).astype(np.float32)
    fine = cv2.GaussianBlur(fine, (3, 3), 0)
    shade = 0.8 + 0.25 * fine + 0.12 * _fbm(rng, n, 6, 3)
    img = _solid(n, c) * shade[..., None]
    if a is not None:  # flecks of the accent colour
        m = rng.random((n, n)) < 0.04
        img[m] = a
    return img


def _tex_concrete(rng, n, c, a):
    shade = 0.84 + 0.2 * _fbm(rng, n, 5, 5)
    img = _solid(n, c) * shade[..., None]
    pits = rng.random((n, n)) < 0.01
    img[pits] *= 0.6
    return img


def _tex_plaster(rng, n, c, a):
    shade = 0.94 + 0.08 * _fbm(rng, n, 3, 4)
    return _solid(n, c) * shade[..., None]


def _tex_brick(rng, n, c, a):
    mortar = a if a is not None else np.array([0.78, 0.76, 0.72], np.float32)
    img = _solid(n, mortar)
    rows, cols = 8, 4
    bh, bw = n // rows, n // cols
    w = max(2, n // 80)
    noise = _fbm(rng, n, 16, 2)
    for r in range(rows):
        off = (bw // 2) * (r % 2)
        for k in range(-1, cols + 1):
            x0, x1 = k * bw + off + w, (k + 1) * bw + off
            x0, x1 = max(x0, 0), min(x1, n)
            if x1 <= x0:
                continue
            img[r * bh + w : (r + 1) * bh, x0:x1] = c * (0.85 + 0.25 * rng.random())
    return img * (0.9 + 0.15 * noise)[..., None]


def _tex_marble(rng, n, c, a):
    vein_c = a if a is not None else c * 0.55
    xx = np.arange(n, dtype=np.float32)[None, :] / n
    yy = np.arange(n, dtype=np.float32)[:, None] / n
    t = (xx + yy) * 3 + _fbm(rng, n, 3, 5) * 4
    vein = (1 - np.abs(np.sin(np.pi * t))) ** 8
    base = _solid(n, c) * (0.95 + 0.06 * _fbm(rng, n, 6, 3))[..., None]
    return base * (1 - vein[..., None]) + vein_c * vein[..., None]


def _tex_metal(rng, n, c, a):
    streak = cv2.resize(rng.random((n, 4)).astype(np.float32), (n, n), interpolation=cv2.INTER_LINEAR)
    yy = np.arange(n, dtype=np.float32)[:, None] / n
    shade = 0.82 + 0.12 * streak + 0.12 * np.sin(np.pi * yy) + np.zeros((1, n), np.float32)
    return _solid(n, c) * shade[..., None]


def _tex_fabric(rng, n, c, a):
    k = 2 * np.pi * 48 / n
    xx = np.arange(n, dtype=np.float32)[None, :]
    yy = np.arange(n, dtype=np.float32)[:, None]
    weave = np.where(np.sin(k * xx / 2) * np.sin(k * yy / 2) > 0, np.sin(k * xx) ** 2, np.sin(k * yy) ** 2)
    shade = 0.82 + 0.12 * weave + 0.08 * _fbm(rng, n, 8, 2)
    img = _solid(n, c) * shade[..., None]
    if a is not None:  # a woven check in the accent colour
        band = (np.arange(n) // (n // 8)) % 2 == 0
        img[band] = img[band] * 0.85 + a * 0.15
        img[:, band] = img[:, band] * 0.85 + a * 0.15
    return img


def _tex_stripes(rng, n, c, a):
    a = a if a is not None else _contrast(c)
    img = _solid(n, c)
    band = n // 8
    for k in range(0, 8, 2):
        img[k * band : (k + 1) * band] = a
    return img


def _tex_dots(rng, n, c, a):
    a = a if a is not None else _contrast(c)
    img = _solid(n, c)
    step = n // 6
    for i in range(6):
        for j in range(6):
            cx = j * step + step // 2 + (step // 2 if i % 2 else 0)
            cv2.circle(
                img, (cx % n, i * step + step // 2), step // 4, tuple(float(v) for v in a), -1, cv2.LINE_AA
            )
    return img


def _tex_checker(rng, n, c, a):
    a = a if a is not None else _contrast(c)
    k = 8
    ii, jj = np.meshgrid(np.arange(n) * k // n, np.arange(n) * k // n, indexing="ij")
    return np.where(((ii + jj) % 2 == 0)[..., None], c, a).astype(np.float32)


def _tex_keys(rng, n, c, a):
    """Keyboard: a grid of key caps (``c``) on a darker deck (``a``)."""
    deck = a if a is not None else c * 0.35
    img = _solid(n, deck)
    rows, cols = 5, 14
    gap = max(2, n // 100)
    kh, kw = n / rows, n / cols
    for r in range(rows):
        for k in range(cols):
            y0, x0 = int(r * kh + gap), int(k * kw + gap)
            y1, x1 = int((r + 1) * kh - gap), int((k + 1) * kw - gap)
            if r == rows - 1 and 3 <= k <= 9:  # space bar
                if k == 3:
                    img[y0:y1, x0 : int(10 * kw - gap)] = c
                continue
            img[y0:y1, x0:x1] = c * (0.92 + 0.1 * rng.random())
    return img


def _tex_clock_face(rng, n, c, a):
    """Clock dial: ``c`` face, hour ticks, numerals 12/3/6/9 and hands at 10:08 in ``a`` (or black)."""
    ink = tuple(float(v) for v in (a if a is not None else np.array([0.05, 0.05, 0.05])))
    img = _solid(n, c)
    ctr, rad = (n // 2, n // 2), int(n * 0.46)
    cv2.circle(img, ctr, rad, ink, max(2, n // 64), cv2.LINE_AA)
    for h in range(12):
        ang = 2 * np.pi * h / 12
        r0 = rad * (0.78 if h % 3 == 0 else 0.85)
        p0 = (int(ctr[0] + r0 * np.sin(ang)), int(ctr[1] - r0 * np.cos(ang)))
        p1 = (int(ctr[0] + rad * 0.93 * np.sin(ang)), int(ctr[1] - rad * 0.93 * np.cos(ang)))
        cv2.line(img, p0, p1, ink, max(2, n // 90), cv2.LINE_AA)
    scale = n / 250
    for h, txt in ((0, "12"), (3, "3"), (6, "6"), (9, "9")):
        ang = 2 * np.pi * h / 12
        (tw, th), _ = cv2.getTextSize(txt, cv2.FONT_HERSHEY_SIMPLEX, scale, max(1, n // 128))
        px = int(ctr[0] + rad * 0.6 * np.sin(ang) - tw / 2)
        py = int(ctr[1] - rad * 0.6 * np.cos(ang) + th / 2)
        _put_text(img, txt, (px, py - th, px + tw, py), np.asarray(ink))
    for frac, length, width in ((10 / 12 + 8 / 720, 0.45, n // 40), (8 / 60, 0.7, n // 64)):
        ang = 2 * np.pi * frac
        p = (int(ctr[0] + rad * length * np.sin(ang)), int(ctr[1] - rad * length * np.cos(ang)))
        cv2.line(img, ctr, p, ink, max(2, width), cv2.LINE_AA)
    return img


def _tex_screen(rng, n, c, a):
    """A lit desktop: a gradient in ``c`` with a few application windows and a task bar."""
    yy = np.linspace(0.7, 1.15, n, dtype=np.float32)[:, None, None]
    img = np.clip(_solid(n, c) * yy, 0, 1)
    win = a if a is not None else np.array([0.92, 0.93, 0.95], np.float32)
    for _ in range(3):
        x0, y0 = int(rng.uniform(0.05, 0.5) * n), int(rng.uniform(0.05, 0.45) * n)
        w, h = int(rng.uniform(0.25, 0.45) * n), int(rng.uniform(0.2, 0.4) * n)
        img[y0 : y0 + h, x0 : x0 + w] = win
        img[y0 : y0 + max(3, n // 40), x0 : x0 + w] = win * 0.6
    img[int(0.93 * n) :] = 0.15
    return img


def _tex_whiteboard(rng, n, c, a):
    """A whiteboard surface ``c`` with faint smudges; the label is written on it in ``a``."""
    return _solid(n, c) * (0.96 + 0.05 * _fbm(rng, n, 3, 3))[..., None]


_TEXTURES: dict[str, Callable] = {  # kind -> f(rng, size, colour (3,), accent (3,) | None)
    "plain": _tex_plain,
    "wood": _tex_wood,
    "tiles": _tex_tiles,
    "carpet": _tex_carpet,
    "concrete": _tex_concrete,
    "plaster": _tex_plaster,
    "brick": _tex_brick,
    "marble": _tex_marble,
    "metal": _tex_metal,
    "fabric": _tex_fabric,
    "stripes": _tex_stripes,
    "dots": _tex_dots,
    "checker": _tex_checker,
    "keys": _tex_keys,
    "clock_face": _tex_clock_face,
    "screen": _tex_screen,
    "whiteboard": _tex_whiteboard,
}


def _wrap_words(text: str, max_lines: int = 3) -> list[list[str]]:
    """Candidate line breaks of ``text``: explicit newlines are kept; otherwise 1..max_lines lines."""
    if "\n" in text:
        return [[ln.strip() for ln in text.split("\n")]]
    words = text.split()
    out = []
    for k in range(1, min(max_lines, len(words)) + 1):
        per = math.ceil(len(words) / k)
        out.append([" ".join(words[i : i + per]) for i in range(0, len(words), per)])
    return out


def _put_text(img: np.ndarray, text: str, box: tuple[int, int, int, int], ink: np.ndarray) -> None:
    """Write ``text`` as large as fits in ``box`` = (x0, y0, x1, y1) pixels, centred, into the float
    image ``img`` (H, W, 3) in [0, 1] in place (cv2.putText draws on uint8 only)."""
    x0, y0, x1, y1 = box
    canvas = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    font = cv2.FONT_HERSHEY_DUPLEX
    best: tuple[float, list[str]] | None = None
    for lines in _wrap_words(text):
        widths = [cv2.getTextSize(ln, font, 1.0, 2)[0] for ln in lines]
        line_h = max(h for _, h in widths) * 1.6
        scale = min((x1 - x0) / max(w for w, _ in widths), (y1 - y0) / (line_h * len(lines)))
        if best is None or scale > best[0]:
            best = (scale, lines)
    scale, lines = best
    thick = max(1, round(scale * 1.6))
    line_h = (y1 - y0) / len(lines)
    for i, ln in enumerate(lines):
        (tw, th), _ = cv2.getTextSize(ln, font, scale, thick)
        org = (int(x0 + (x1 - x0 - tw) / 2), int(y0 + line_h * i + (line_h + th) / 2))
        cv2.putText(canvas, ln, org, font, scale, tuple(float(v) * 255 for v in ink), thick, cv2.LINE_AA)
    img[:] = canvas.astype(np.float32) / 255


def draw_texture(spec: TextureSpec, size: int = 256) -> np.ndarray:
    """Draw the texture ``spec`` as an RGB image (size, size, 3) uint8.

    Deterministic: the random generator is seeded by ``spec.key``. With ``spec.label`` the text is
    printed across the middle on a band (the accent colour, or a contrasting tint when there is none),
    like the label of real packaging; a ``whiteboard`` has the text written directly on it.
    """
    if spec.kind not in _TEXTURES:
        raise ValueError(f"unknown texture kind {spec.kind!r}; valid: {sorted(_TEXTURES)}")
    if size < 16:
        raise ValueError(f"texture size {size} is too small (>= 16 pixels)")
    seed = int.from_bytes(hashlib.sha256(spec.key.encode()).digest()[:8], "little")
    rng = np.random.default_rng(seed)
    c = np.asarray(spec.color, np.float32)
    a = None if spec.accent is None else np.asarray(spec.accent, np.float32)
    img = np.clip(_TEXTURES[spec.kind](rng, size, c, a), 0, 1).astype(np.float32)
    if spec.label:
        if spec.kind == "whiteboard":
            ink = a if a is not None else np.array([0.1, 0.2, 0.6], np.float32)
            _put_text(img, spec.label, (size // 12, size // 10, size - size // 12, size - size // 10), ink)
        else:
            band = a if a is not None else np.clip(c * 0.35 + 0.62, 0, 1)
            y0, y1 = int(size * 0.3), int(size * 0.7)
            img[y0:y1] = band
            ink = np.zeros(3, np.float32) if _lum(band) > 0.5 else np.ones(3, np.float32)
            if spec.accent is None and _lum(c) < 0.5 and _lum(band) > 0.5:
                ink = c * 0.6  # text in the body colour reads like a brand print
            _put_text(img, spec.label, (size // 16, y0 + size // 40, size - size // 16, y1 - size // 40), ink)
    return (img * 255 + 0.5).astype(np.uint8)


# ---------------------------------------------------------------------------------------------------
# Objects


def _body_tex(obj: SceneObject) -> TextureSpec | None:
    """The main body's texture: the object's pattern and printed label (None for a plain, unlabelled body)."""
    if obj.pattern == "plain" and not obj.label:
        return None
    return TextureSpec(obj.pattern, obj.color, obj.accent_color, obj.label)


def _accent(obj: SceneObject, default: RGB) -> RGB:
    return obj.accent_color if obj.accent_color is not None else default


def _shape_box(o: SceneObject) -> list[GeomSpec]:
    """A labelled box (cereal, pizza box, tissues, first aid kit, board game)."""
    sx, sy, sz = o.size_m
    return [_span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, sz), o.color, _body_tex(o))]


def _shape_cylinder(o: SceneObject) -> list[GeomSpec]:
    """An upright cylinder (trash can, shaker, thermos) with an accent lid band when given."""
    sx, sy, sz = o.size_m
    r = min(sx, sy) / 2
    if o.accent_color is None:
        return [_cyl((0, 0, sz / 2), r, sz / 2, o.color, _body_tex(o))]
    lid = min(0.15 * sz, 0.5 * r)
    return [
        _cyl((0, 0, (sz - lid) / 2), r * 0.97, (sz - lid) / 2, o.color, _body_tex(o)),
        _cyl((0, 0, sz - lid / 2), r, lid / 2, o.accent_color),
    ]


def _shape_can(o: SceneObject) -> list[GeomSpec]:
    """A tin can: labelled body between metal rims."""
    sx, sy, sz = o.size_m
    r = min(sx, sy) / 2
    rim = min(0.04 * sz, 0.006)
    return [
        _cyl((0, 0, rim / 2), r * 0.96, rim / 2, METAL),
        _cyl((0, 0, sz / 2), r, sz / 2 - rim, o.color, _body_tex(o)),
        _cyl((0, 0, sz - rim / 2), r * 0.96, rim / 2, _accent(o, METAL)),
    ]


def _shape_jar(o: SceneObject) -> list[GeomSpec]:
    """A jar: labelled body with a wider screw lid (accent)."""
    sx, sy, sz = o.size_m
    r = min(sx, sy) / 2
    lid = 0.18 * sz
    return [
        _cyl((0, 0, (sz - lid) / 2), r * 0.94, (sz - lid) / 2, o.color, _body_tex(o)),
        _cyl((0, 0, sz - lid / 2), r, lid / 2, _accent(o, (0.85, 0.2, 0.15))),
    ]


def _shape_sphere(o: SceneObject) -> list[GeomSpec]:
    """A ball resting on the surface (patterned with ``pattern``)."""
    r = min(o.size_m) / 2
    return [_sphere((0, 0, r), r, o.color, _body_tex(o))]


def _shape_bottle(o: SceneObject) -> list[GeomSpec]:
    """Labelled body, rounded shoulder, neck and cap (accent)."""
    sx, sy, sz = o.size_m
    r = min(sx, sy) / 2
    body = 0.6 * sz
    return [
        _cyl((0, 0, body / 2), r, body / 2, o.color, _body_tex(o)),
        _ellipsoid((0, 0, body), (r, r, 0.14 * sz), o.color),
        _cyl((0, 0, 0.79 * sz), 0.36 * r, 0.13 * sz, o.color, alpha=1.0),
        _cyl((0, 0, 0.95 * sz), 0.42 * r, 0.05 * sz, _accent(o, (0.9, 0.9, 0.9))),
    ]


def _shape_spray_bottle(o: SceneObject) -> list[GeomSpec]:
    """Labelled body, neck and a trigger head (accent) with the nozzle pointing +x."""
    sx, sy, sz = o.size_m
    rb = min(sy / 2, 0.36 * sx)
    xb = -sx / 2 + rb
    head = _accent(o, (0.95, 0.95, 0.95))
    return [
        _cyl((xb, 0, 0.31 * sz), rb, 0.31 * sz, o.color, _body_tex(o)),
        _ellipsoid((xb, 0, 0.62 * sz), (rb, rb, 0.05 * sz), o.color),
        _cyl((xb, 0, 0.7 * sz), 0.42 * rb, 0.06 * sz, head),
        _span_box((xb - 0.6 * rb, -0.5 * rb, 0.74 * sz), (sx / 2 - 0.03 * sx, 0.5 * rb, 0.9 * sz), head),
        _span_box((xb - 0.45 * rb, -0.45 * rb, 0.9 * sz), (xb + 0.7 * rb, 0.45 * rb, sz), head),
        _cyl((sx / 2 - 0.015 * sx, 0, 0.82 * sz), 0.18 * rb, 0.015 * sx, DARK, quat=Q_Z_TO_X),
        _span_box(
            (xb + 0.55 * rb, -0.28 * rb, 0.56 * sz), (xb + 0.55 * rb + 0.12 * sx, 0.28 * rb, 0.74 * sz), head
        ),
    ]


def _shape_mug(o: SceneObject) -> list[GeomSpec]:
    """Cylindrical cup with a dark inside and a handle loop on +x (handle in the accent colour)."""
    sx, sy, sz = o.size_m
    rb = min(sy / 2, sx / 2.6)
    xb = -sx / 2 + rb
    rh = min(0.1 * rb, 0.2 * (sx - 2 * rb))
    xh = sx / 2 - rh
    hc = _accent(o, o.color)
    return [
        _cyl((xb, 0, (sz - 0.003) / 2), rb, (sz - 0.003) / 2, o.color, _body_tex(o)),
        _cyl((xb, 0, sz - 0.002), 0.86 * rb, 0.002, _shade(o.color, 0.35)),
        _capsule_between((xb + 0.9 * rb, 0, 0.78 * sz), (xh - rh, 0, 0.78 * sz), rh, hc),
        _capsule_between((xh, 0, 0.7 * sz), (xh, 0, 0.32 * sz), rh, hc),
        _capsule_between((xb + 0.9 * rb, 0, 0.25 * sz), (xh - rh, 0, 0.25 * sz), rh, hc),
        _capsule_between((xh - rh, 0, 0.78 * sz), (xh, 0, 0.7 * sz), rh, hc),
        _capsule_between((xh - rh, 0, 0.25 * sz), (xh, 0, 0.32 * sz), rh, hc),
    ]


def _shape_carton(o: SceneObject) -> list[GeomSpec]:
    """Labelled box with a gable top (a ridge along y) and a sealed fin (milk, juice); an egg carton is
    better a ``box`` with a ``dots`` pattern."""
    sx, sy, sz = o.size_m
    fin = 0.05 * sz
    roof = min(sx / 2, 0.2 * sz)
    zc = sz - fin - roof
    half = roof / math.sqrt(2)
    return [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, zc), o.color, _body_tex(o)),
        _box((0, 0, zc), (half, sy / 2 * 0.999, half), o.color, quat=quat_axis_angle((0, 1, 0), math.pi / 4)),
        _span_box(
            (-0.06 * sx, -sy / 2 * 0.98, sz - fin - 0.01 * sz),
            (0.06 * sx, sy / 2 * 0.98, sz),
            _accent(o, o.color),
        ),
    ]


def _shape_bag(o: SceneObject) -> list[GeomSpec]:
    """A soft bag (rice, backpack): labelled body with a rounded top, a front panel/pocket (accent)
    on +x and a carry handle on top."""
    sx, sy, sz = o.size_m
    p = 0.14 * sx
    r = min((sx - p) / 2, 0.16 * sz)
    zc = 0.95 * sz - r
    hc = _accent(o, _shade(o.color, 0.7))
    return [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2 - p, sy / 2, zc), o.color, _body_tex(o)),
        _cyl((-p / 2, 0, zc), r, sy / 2 - r * 0.2, o.color, quat=Q_Z_TO_Y),
        _span_box((sx / 2 - p - 0.01 * sx, -0.38 * sy, 0.08 * sz), (sx / 2, 0.38 * sy, 0.52 * sz), hc),
        _capsule_between(
            (-p / 2, -0.12 * sy, sz - 0.025 * sz), (-p / 2, 0.12 * sy, sz - 0.025 * sz), 0.025 * sz, hc
        ),
    ]


def _shape_plush(o: SceneObject) -> list[GeomSpec]:
    """Stuffed animal facing +x: body, arms, feet, head with ears, snout (accent), eyes and a tail."""
    sz = 1.0  # designed at unit height, then fitted
    c, a = o.color, _accent(o, _shade(o.color, 0.6))
    tex = _body_tex(o)
    r = 0.2 * sz
    hz = 0.62 * sz + r
    g = [
        _ellipsoid((0, 0, 0.32 * sz), (0.24, 0.26, 0.32), c, tex),
        _sphere((0.02, 0, hz), r, c, tex),
        _ellipsoid((0.2, 0, hz - 0.05), (0.09, 0.1, 0.07), a),
        _sphere((0.29, 0, hz - 0.04), 0.025, DARK),
        _sphere((0.17, -0.07, hz + 0.05), 0.025, DARK),
        _sphere((0.17, 0.07, hz + 0.05), 0.025, DARK),
        _ellipsoid((0.14, -0.12, 0.06), (0.12, 0.07, 0.06), a),
        _ellipsoid((0.14, 0.12, 0.06), (0.12, 0.07, 0.06), a),
    ]
    for ey in (-1, 1):
        g.append(_sphere((0.0, ey * 0.13, hz + 0.15), 0.07, c))
        g.append(_ellipsoid((0.08, ey * 0.24, 0.38), (0.07, 0.06, 0.14), c))
    # A ringed tail curling out beside the body (+y), so it shows from the front as well.
    tail = [
        (-0.16, 0.1, 0.1),
        (-0.22, 0.26, 0.14),
        (-0.2, 0.38, 0.26),
        (-0.12, 0.42, 0.4),
        (-0.06, 0.4, 0.52),
    ]
    for i in range(len(tail) - 1):
        g.append(_capsule_between(tail[i], tail[i + 1], 0.06, c if i % 2 == 0 else a))
    return g


def _shape_plant(o: SceneObject) -> list[GeomSpec]:
    """Pot (accent, default terracotta) with a rim and soil, and a crown of foliage spheres (colour)."""
    sx, sy, sz = o.size_m
    R = min(sx, sy) / 2
    rp, hp = 0.55 * R, 0.32 * sz
    pot = _accent(o, (0.72, 0.38, 0.22))
    g = [
        _cyl((0, 0, hp / 2), rp * 0.85, hp / 2, pot),
        _cyl((0, 0, hp - 0.04 * sz), rp, 0.04 * sz, pot),
        _cyl((0, 0, hp), rp * 0.9, 0.005 * sz, (0.2, 0.13, 0.08)),
        _cyl((0, 0, hp + 0.1 * sz), 0.06 * R, 0.1 * sz, (0.3, 0.22, 0.1)),
    ]
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(o.name.encode()).digest()[:4], "little"))
    fz = 0.38 * sz + 0.5 * (sz - 0.38 * sz)
    fr = min(R, 0.31 * sz)
    for k in range(9):
        ang = 2 * math.pi * k / 8
        rad = 0.0 if k == 8 else 0.5 * fr
        rs = fr * (0.5 if k < 8 else 0.6) * (0.85 + 0.3 * rng.random())
        dz = (rng.random() - 0.5) * 0.5 * fr + (0.35 * fr if k == 8 else 0)
        shade = _shade(o.color, 0.8 + 0.35 * rng.random())
        g.append(
            _sphere(
                (rad * math.cos(ang), rad * math.sin(ang), fz + dz),
                rs,
                shade,
                _body_tex(o) if k == 8 else None,
            )
        )
    return g


def _shape_lamp(o: SceneObject) -> list[GeomSpec]:
    """Desk lamp: round base at -x, a two-part arm, and a shade (accent) over a bulb, lighting +x."""
    sx, sy, sz = o.size_m
    rb = min(sy / 2, 0.3 * sx)
    xb = -sx / 2 + rb
    arm = (0.25, 0.25, 0.27)
    shade = _accent(o, o.color)
    rs = min(sy / 2, 0.25 * sx)
    xs = sx / 2 - rs
    elbow = (xb + 0.15 * sx, 0, 0.6 * sz)
    top = (xs - 0.6 * rs, 0, 0.9 * sz)
    return [
        _cyl((xb, 0, 0.02 * sz), rb, 0.02 * sz, o.color, _body_tex(o)),
        _capsule_between((xb, 0, 0.04 * sz), elbow, 0.015 * sz, arm),
        _capsule_between(elbow, top, 0.015 * sz, arm),
        _cyl((xs, 0, 0.86 * sz), rs, 0.07 * sz, shade),
        _ellipsoid((xs, 0, 0.93 * sz), (rs * 0.9, rs * 0.9, 0.06 * sz), shade),
        _sphere((xs, 0, 0.79 * sz), 0.5 * rs, (1.0, 0.96, 0.8)),
    ]


def _shape_monitor(o: SceneObject) -> list[GeomSpec]:
    """Computer monitor: foot, neck, a thin bezel (colour) with a lit screen facing +x, brand label
    under the screen."""
    sx, sy, sz = o.size_m
    t = min(0.03, 0.18 * sx)
    x0 = 0.1 * sx - t / 2
    z0 = 0.18 * sz
    m = min(0.015, 0.03 * sy)  # bezel width beside the screen
    screen = TextureSpec("screen", _accent(o, (0.15, 0.3, 0.6)), None, None)
    g = [
        _span_box((-sx / 2, -0.22 * sy, 0), (sx / 2, 0.22 * sy, 0.025 * sz), o.color),
        _span_box((-0.3 * sx, -0.05 * sy, 0.025 * sz), (-0.1 * sx, 0.05 * sy, 0.6 * sz), o.color),
        _span_box((-0.1 * sx, -0.15 * sy, 0.4 * sz), (x0, 0.15 * sy, 0.6 * sz), o.color),
        _span_box((x0, -sy / 2, z0), (x0 + t, sy / 2, sz), o.color),
        _span_box(
            (x0 + t, -sy / 2 + m, z0 + 0.05 * sz), (x0 + t + 0.002, sy / 2 - m, sz - m), (1, 1, 1), screen
        ),
    ]
    if o.label:
        lab = TextureSpec("plain", o.color, o.color, o.label)
        g.append(
            _span_box(
                (x0 + t, -0.12 * sy, z0 + 0.01 * sz),
                (x0 + t + 0.002, 0.12 * sy, z0 + 0.04 * sz),
                o.color,
                lab,
            )
        )
    return g


def _shape_laptop(o: SceneObject) -> list[GeomSpec]:
    """Open laptop, user side +x: base with keys and touchpad, lid hinged at the back tilted 15 deg
    back, showing a lit screen; the label is the lid's logo."""
    sx, sy, sz = o.size_m
    th = math.radians(15)
    tb = min(0.02, 0.12 * sz)
    tl = min(0.008, 0.5 * tb)
    L = min((sz - tb) / math.cos(th), (sx - tl) / (1 + math.sin(th)))
    d = sx - L * math.sin(th) - tl
    xh = sx / 2 - d
    q = quat_axis_angle((0, 1, 0), -th)
    n = (math.cos(th), 0.0, math.sin(th))  # lid's front normal
    lc = (xh - L / 2 * math.sin(th) - tl / 2 * math.cos(th), 0.0, tb + L / 2 * math.cos(th))
    keys = TextureSpec("keys", (0.15, 0.15, 0.16), _shade(o.color, 0.5))
    lid_tex = TextureSpec("plain", o.color, _shade(o.color, 0.8), o.label) if o.label else None
    screen = TextureSpec("screen", _accent(o, (0.2, 0.35, 0.65)))
    return [
        _span_box((xh, -sy / 2, 0), (sx / 2, sy / 2, tb), o.color),
        _span_box((xh + 0.05 * d, -0.45 * sy, tb), (xh + 0.55 * d, 0.45 * sy, tb + 0.001), (1, 1, 1), keys),
        _span_box(
            (xh + 0.65 * d, -0.15 * sy, tb), (xh + 0.92 * d, 0.15 * sy, tb + 0.001), _shade(o.color, 0.85)
        ),
        _box(lc, (tl / 2, sy / 2, L / 2), o.color, lid_tex, quat=q),
        _box(
            tuple(lc[i] + n[i] * (tl / 2 + 0.0005) for i in range(3)),
            (0.0005, 0.46 * sy, 0.44 * L),
            (1, 1, 1),
            screen,
            quat=q,
        ),
    ]


def _shape_keyboard(o: SceneObject) -> list[GeomSpec]:
    """A thin slab (colour) with a deck of key caps (accent, default light grey) on top."""
    sx, sy, sz = o.size_m
    keys = TextureSpec("keys", _accent(o, (0.85, 0.85, 0.85)), _shade(o.color, 0.8))
    m = 0.05 * min(sx, sy)
    return [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0.6 * sz), o.color, _body_tex(o)),
        _span_box((-sx / 2 + m, -sy / 2 + m, 0.6 * sz), (sx / 2 - m, sy / 2 - m, sz), (1, 1, 1), keys),
    ]


def _shape_book_stack(o: SceneObject) -> list[GeomSpec]:
    """A few books of different colours and sizes stacked with small offsets; pages (cream) show on
    the +x edge; the top book's cover carries the label (a title)."""
    sx, sy, sz = o.size_m
    n = int(np.clip(round(sz / 0.045), 2, 6))
    t = sz / n
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(o.name.encode()).digest()[:4], "little"))
    colours = [
        o.color,
        _accent(o, _hue_shift(o.color, 0.35)),
        _hue_shift(o.color, 0.6, -0.1),
        _hue_shift(o.color, 0.15, 0.1),
    ]
    g = []
    for i in range(n):
        fx, fy = 1 - 0.12 * rng.random(), 1 - 0.15 * rng.random()
        bx, by = sx * fx / 2, sy * fy / 2
        ox, oy = (sx / 2 - bx) * (rng.random() * 2 - 1), (sy / 2 - by) * (rng.random() * 2 - 1)
        z0 = i * t
        c = colours[i % len(colours)]
        tex = TextureSpec("plain", c, None, o.label) if (o.label and i == n - 1) else None
        g.append(_span_box((ox - bx, oy - by, z0), (ox + bx - 0.006, oy + by, z0 + t), c, tex))
        g.append(
            _span_box(
                (ox + bx - 0.006, oy - by + 0.004, z0 + 0.08 * t),
                (ox + bx, oy + by - 0.004, z0 + 0.92 * t),
                (0.95, 0.92, 0.82),
            )
        )
    return g


def _shape_bananas(o: SceneObject) -> list[GeomSpec]:
    """A bunch of curved bananas (chains of capsules along arcs in the x-y plane) joined by a stem
    (accent, default brown) at -x."""
    c, stem = o.color, _accent(o, (0.35, 0.25, 0.1))
    g = []
    R, span, r = 1.0, math.radians(70), 0.09
    for k in range(4):
        dy, dz = (k - 1.5) * 0.16, (0.0 if k in (0, 3) else 0.09)
        pts = []
        for j in range(6):
            a = -span / 2 + span * j / 5
            pts.append((R * math.sin(a), R * (1 - math.cos(a)) * 0.9 + dy + 0.05 * abs(k - 1.5), r + dz))
        for j in range(5):
            g.append(_capsule_between(pts[j], pts[j + 1], r * (0.8 if j in (0, 4) else 1.0), c))
        g.append(_sphere(pts[-1], r * 0.55, (0.25, 0.2, 0.1)))
    g.append(
        _capsule_between(
            (-R * math.sin(span / 2) - 0.05, 0.05, r + 0.05),
            (-R * math.sin(span / 2) - 0.18, 0.05, r + 0.08),
            0.06,
            stem,
        )
    )
    return g


def _shape_fruit_pile(o: SceneObject) -> list[GeomSpec]:
    """A pile of round fruit (apples, oranges): a packed bottom layer, a few on top, short stems;
    every fourth fruit in the accent colour (mixed varieties)."""
    sx, sy, _ = o.size_m
    nx = max(2, round(sx / min(sx, sy) * 3))
    ny = max(2, round(sy / min(sx, sy) * 3))
    r = 1.0
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(o.name.encode()).digest()[:4], "little"))
    centres = [
        ((i - (nx - 1) / 2) * 2 * r, (j - (ny - 1) / 2) * 2 * r, r) for i in range(nx) for j in range(ny)
    ]
    centres += [
        ((i - (nx - 2) / 2) * 2 * r, (j - (ny - 2) / 2) * 2 * r, r * 2.41)
        for i in range(nx - 1)
        for j in range(ny - 1)
    ]
    g = []
    for k, (x, y, z) in enumerate(centres):
        base = o.accent_color if (o.accent_color is not None and k % 4 == 3) else o.color
        rr = r * (0.9 + 0.08 * rng.random())
        g.append(_sphere((x, y, z - (r - rr)), rr, _shade(base, 0.85 + 0.25 * rng.random())))
        g.append(
            _capsule_between(
                (x, y, z - (r - rr) + rr * 0.8),
                (x + 0.1 * r, y, z - (r - rr) + rr * 1.1),
                0.06 * r,
                (0.3, 0.2, 0.1),
            )
        )
    return g


def _shape_sign(o: SceneObject) -> list[GeomSpec]:
    """A-frame floor sign: two labelled panels leaning together (feet at +-x), a handle on top."""
    sx, sy, sz = o.size_m
    t = min(0.012, 0.05 * sx)
    hz = 0.06 * sz
    top = sz - hz
    L = math.hypot(sx / 2, top)
    th = math.atan2(sx / 2, top)
    tex = TextureSpec(o.pattern, o.color, _accent(o, (0.1, 0.1, 0.1)) if o.label else o.accent_color, o.label)
    g = []
    for e in (-1, 1):
        g.append(
            _box(
                (e * sx / 4, 0, top / 2),
                (t / 2, sy / 2, L / 2),
                o.color,
                tex,
                quat=quat_axis_angle((0, 1, 0), -e * th),
            )
        )
    g.append(_capsule_between((0, -0.2 * sy, top + hz / 2), (0, 0.2 * sy, top + hz / 2), hz / 2, o.color))
    return g


def _shape_clock(o: SceneObject) -> list[GeomSpec]:
    """Wall clock facing +x: a case (colour) with its back on the x = -sx/2 face (the wall) and a dial
    (accent, default white) with ticks, numerals and hands."""
    sx, sy, sz = o.size_m
    r = min(sy, sz) / 2
    face = 0.003
    dial = TextureSpec("clock_face", _accent(o, (0.97, 0.97, 0.95)), None, None)
    # The dial is the cylinder's +z cap turned onto +x; the extra quarter turn about its axis puts the
    # texture's top (geom +y on a cube texture's +z face) up, so 12 is at the top.
    dial_q = quat_mul(Q_Z_TO_X, quat_axis_angle((0, 0, 1), math.pi / 2))
    return [
        _cyl((-face / 2, 0, sz / 2), r, (sx - face) / 2, o.color, quat=Q_Z_TO_X),
        _cyl((sx / 2 - face / 2, 0, sz / 2), 0.88 * r, face / 2, (1, 1, 1), dial, quat=dial_q),
    ]


def _shape_board(o: SceneObject) -> list[GeomSpec]:
    """Whiteboard facing +x, back on the x = -sx/2 face (the wall): a panel whose writing surface
    (colour) carries the label as marker text, a frame (accent, default aluminium) and a marker tray
    with markers along the bottom edge."""
    sx, sy, sz = o.size_m
    frame = _accent(o, (0.75, 0.76, 0.78))
    f = min(0.025, 0.05 * min(sy, sz))
    xp = -sx / 2 + 0.4 * sx
    tray_h = min(0.04, 0.08 * sz)
    z0 = tray_h
    surface = TextureSpec("whiteboard", o.color, (0.1, 0.2, 0.65), o.label)
    g = [
        _span_box((-sx / 2, -sy / 2 + f, z0 + f), (xp, sy / 2 - f, sz - f), o.color, surface),
        _span_box((-sx / 2, -sy / 2, sz - f), (xp + 0.1 * sx, sy / 2, sz), frame),
        _span_box((-sx / 2, -sy / 2, z0), (xp + 0.1 * sx, sy / 2, z0 + f), frame),
        _span_box((-sx / 2, -sy / 2, z0 + f), (xp + 0.1 * sx, -sy / 2 + f, sz - f), frame),
        _span_box((-sx / 2, sy / 2 - f, z0 + f), (xp + 0.1 * sx, sy / 2, sz - f), frame),
        _span_box((-sx / 2, -0.4 * sy, 0), (sx / 2, 0.4 * sy, tray_h * 0.4), frame),
    ]
    mr = min(0.008, 0.3 * tray_h, 0.1 * sx)
    for k, mc in enumerate(((0.8, 0.1, 0.1), (0.1, 0.2, 0.7), (0.05, 0.05, 0.05))):
        y = -0.3 * sy + k * 0.1 * sy
        half = min(0.06, 0.04 * sy)
        g.append(_cyl((xp + 0.3 * (sx / 2 - xp) + mr, y, tray_h * 0.4 + mr), mr, half, mc, quat=Q_Z_TO_Y))
    return g


def _appliance_microwave(o: SceneObject) -> list[GeomSpec]:
    sx, sy, sz = o.size_m
    t = min(0.02, 0.06 * sx)
    panel = 0.28 * sy
    door = _shade(o.color, 0.9)
    ctrl = TextureSpec("plain", _accent(o, (0.2, 0.2, 0.22)), None, o.label)
    g = [
        _span_box(
            (-sx / 2, -sy / 2, 0.01 * sz),
            (sx / 2 - t, sy / 2, sz),
            o.color,
            _body_tex(o) if not o.label else None,
        ),
        _span_box(
            (sx / 2 - t, -sy / 2 + 0.01, 0.04 * sz), (sx / 2 - 0.002, sy / 2 - panel - 0.005, 0.96 * sz), door
        ),
        _span_box(
            (sx / 2 - 0.002, -sy / 2 + 0.05 * sy, 0.15 * sz),
            (sx / 2, sy / 2 - panel - 0.06 * sy, 0.85 * sz),
            GLASS,
        ),
        _span_box(
            (sx / 2 - t, sy / 2 - panel, 0.04 * sz), (sx / 2, sy / 2 - 0.01, 0.96 * sz), (1, 1, 1), ctrl
        ),
        _span_box(
            (sx / 2 - 0.002, sy / 2 - panel - 0.04 * sy, 0.2 * sz),
            (sx / 2, sy / 2 - panel - 0.02 * sy, 0.8 * sz),
            METAL,
        ),
    ]
    for ex in (-1, 1):
        for ey in (-1, 1):
            x, y = ex * (sx / 2 - 0.03), ey * (sy / 2 - 0.03)
            g.append(_span_box((x - 0.01, y - 0.01, 0), (x + 0.01, y + 0.01, 0.01 * sz), DARK))
    return g


def _appliance_toaster(o: SceneObject) -> list[GeomSpec]:
    sx, sy, sz = o.size_m
    r = min(0.25 * sz, sx / 2)
    lever = _accent(o, (0.15, 0.15, 0.15))
    g = [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0.04 * sz), DARK),
        _span_box((-sx / 2, -sy / 2, 0.04 * sz), (sx / 2 - 0.01, sy / 2, sz - r), o.color, _body_tex(o)),
        _cyl((-0.005, 0, sz - r - 0.003), r, sy / 2, o.color, quat=Q_Z_TO_Y),
        _span_box((sx / 2 - 0.01, -0.38 * sy, 0.55 * sz), (sx / 2, -0.28 * sy, 0.65 * sz), lever),
        _cyl((sx / 2 - 0.005, 0.3 * sy, 0.3 * sz), 0.08 * sz, 0.005, lever, quat=Q_Z_TO_X),
    ]
    for k in (-1, 1):
        x = k * 0.2 * sx
        g.append(_span_box((x - 0.012, -0.38 * sy, sz - 0.004), (x + 0.012, 0.38 * sy, sz), DARK))
    return g


def _appliance_coffee_maker(o: SceneObject) -> list[GeomSpec]:
    sx, sy, sz = o.size_m
    rc = min(0.3 * sx, 0.4 * sy)
    xc = sx / 2 - rc - 0.02 * sx
    panel = TextureSpec("plain", _accent(o, (0.15, 0.15, 0.15)), None, o.label)
    col = 0.38 * sx
    return [
        _span_box((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0.08 * sz), o.color),
        _span_box(
            (-sx / 2, -sy / 2, 0.08 * sz),
            (-sx / 2 + col, sy / 2, 0.8 * sz),
            o.color,
            _body_tex(o) if not o.label else None,
        ),
        _span_box((-sx / 2, -sy / 2, 0.8 * sz), (sx / 2, sy / 2, sz), o.color),
        _span_box((sx / 2 - 0.003, -0.35 * sy, 0.84 * sz), (sx / 2, 0.35 * sy, 0.96 * sz), (1, 1, 1), panel),
        _cyl((xc, 0, 0.08 * sz + 0.2 * sz), rc, 0.2 * sz, GLASS, alpha=0.6),
        _cyl((xc, 0, 0.08 * sz + 0.09 * sz), rc * 0.96, 0.09 * sz, (0.2, 0.1, 0.05)),
        _cyl((xc, 0, 0.5 * sz), rc * 0.85, 0.02 * sz, DARK),
        _span_box((xc + rc, -0.03 * sy, 0.16 * sz), (xc + rc + 0.02 * sx, 0.03 * sy, 0.42 * sz), DARK),
    ]


def _appliance_printer(o: SceneObject) -> list[GeomSpec]:
    sx, sy, sz = o.size_m
    paper = (0.97, 0.97, 0.97)
    ctrl = TextureSpec("plain", _accent(o, (0.2, 0.2, 0.22)), None, o.label)
    return [
        _span_box(
            (-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0.7 * sz), o.color, _body_tex(o) if not o.label else None
        ),
        _span_box((-sx / 2, -sy / 2, 0.7 * sz), (-0.1 * sx, sy / 2, 0.85 * sz), o.color),
        _span_box((-0.1 * sx, -0.4 * sy, 0.7 * sz), (0.3 * sx, 0.4 * sy, 0.72 * sz), paper),
        _box(
            (-0.3 * sx, 0, 0.92 * sz),
            (0.02 * sx, 0.35 * sy, 0.08 * sz),
            paper,
            quat=quat_axis_angle((0, 1, 0), -0.35),
        ),
        _span_box(
            (sx / 2 - 0.01, -0.45 * sy, 0.05 * sz), (sx / 2, 0.45 * sy, 0.3 * sz), _shade(o.color, 0.85)
        ),
        _span_box((0.3 * sx, 0.1 * sy, 0.7 * sz), (sx / 2, 0.45 * sy, 0.74 * sz), (1, 1, 1), ctrl),
    ]


_APPLIANCES = {
    "microwave": _appliance_microwave,
    "toaster": _appliance_toaster,
    "coffee_maker": _appliance_coffee_maker,
    "printer": _appliance_printer,
}


def _shape_appliance(o: SceneObject) -> list[GeomSpec]:
    """Kitchen / office appliance with its front on +x, by ``style``: microwave (default: body, door
    with a window, control panel with the label), toaster (slots on top, lever), coffee_maker (column,
    head with a labelled panel, glass carafe), printer (paper trays, control panel)."""
    return _APPLIANCES[o.style or "microwave"](o)


def _tool_screwdriver(o: SceneObject) -> list[GeomSpec]:
    r = 0.5
    grip = _accent(o, (0.1, 0.1, 0.1))
    return [
        _cyl((-2.0, 0, r), r, 1.0, o.color, _body_tex(o), quat=Q_Z_TO_X),
        _cyl((-1.4, 0, r), r * 1.02, 0.12, grip, quat=Q_Z_TO_X),
        _cyl((-2.6, 0, r), r * 1.02, 0.12, grip, quat=Q_Z_TO_X),
        _cyl((-0.85, 0, r), r * 0.45, 0.15, METAL, quat=Q_Z_TO_X),
        _cyl((0.6, 0, r), r * 0.16, 1.4, METAL, quat=Q_Z_TO_X),
        _box((2.1, 0, r), (0.12, r * 0.2, r * 0.05), METAL),
    ]


def _tool_scissors(o: SceneObject) -> list[GeomSpec]:
    r = 0.5  # half thickness
    g = []
    for ey in (-1, 1):
        cx, cy, rr = -2.0, ey * 0.8, 0.65
        pts = [
            (cx + rr * math.cos(2 * math.pi * k / 8), cy + rr * 1.2 * math.sin(2 * math.pi * k / 8), r)
            for k in range(9)
        ]
        for k in range(8):
            g.append(_capsule_between(pts[k], pts[k + 1], 0.22 * r * 2, o.color))
        g.append(_capsule_between((cx + rr, cy * 0.6, r), (-0.3, ey * 0.1, r), 0.22 * r * 2, o.color))
        ang = ey * math.radians(5)
        g.append(
            _box(
                (1.3 * math.cos(ang), 1.3 * math.sin(ang), r),
                (1.5, 0.2, 0.1),
                METAL,
                quat=quat_axis_angle((0, 0, 1), ang),
            )
        )
    g.append(_cyl((0, 0, r), 0.22, r * 0.5, DARK))
    return g


def _shape_tool(o: SceneObject) -> list[GeomSpec]:
    """Hand tool lying flat, pointing +x, by ``style``: screwdriver (default: handle in the colour with
    grip bands, metal shaft and tip) or scissors (two handle loops in the colour, crossed blades)."""
    build = _tool_scissors if o.style == "scissors" else _tool_screwdriver
    return build(o)


def _shape_earmuffs(o: SceneObject) -> list[GeomSpec]:
    """Ear protectors / headphones standing upright: two cups (colour) at +-y with cushions, and a
    headband (accent) arching over the top."""
    sx, sy, sz = o.size_m
    cw = 0.2 * sy
    cr = min(sx / 2, 0.3 * sz, 0.3 * sy)
    band = _accent(o, (0.15, 0.15, 0.15))
    yc = sy / 2 - cw / 2
    g = []
    for e in (-1, 1):
        g.append(_cyl((0, e * yc, cr), cr, cw * 0.35, o.color, _body_tex(o), quat=Q_Z_TO_Y))
        g.append(_ellipsoid((0, e * (yc + cw * 0.35), cr), (cr * 0.8, cw * 0.15, cr * 0.8), o.color))
        g.append(_cyl((0, e * (yc - cw * 0.4), cr), cr * 0.85, cw * 0.1, DARK, quat=Q_Z_TO_Y))
    rb = min(0.04 * sz, 0.3 * cr)
    R = yc
    zc = sz - rb - R
    pts = [(0.0, R * math.cos(a), max(zc + R * math.sin(a), cr)) for a in np.linspace(0, math.pi, 9)]
    for k in range(8):
        g.append(_capsule_between(pts[k], pts[k + 1], rb, band))
    return g


def _shape_goggles(o: SceneObject) -> list[GeomSpec]:
    """Safety goggles facing +x: a frame (colour) holding two tinted lenses (accent, default clear
    blue, translucent), a bridge, and a strap looping back to -x."""
    lens = _accent(o, (0.6, 0.8, 0.95))
    strap = (0.12, 0.12, 0.14)
    g = []
    for e in (-1, 1):
        g.append(_ellipsoid((0.0, e * 0.55, 0.5), (0.25, 0.5, 0.4), o.color))
        g.append(_ellipsoid((0.12, e * 0.55, 0.5), (0.16, 0.44, 0.34), lens, alpha=0.6))
    g.append(_box((0.1, 0, 0.6), (0.12, 0.12, 0.12), o.color))
    pts = [(-1.6 * math.sin(a) * 0.8, 1.0 * math.cos(a) * 1.05, 0.5) for a in np.linspace(0, math.pi, 9)]
    for k in range(8):
        g.append(_capsule_between(pts[k], pts[k + 1], 0.06, strap))
    return g


def _shape_kettle(o: SceneObject) -> list[GeomSpec]:
    """Electric kettle: base plate (accent), labelled body with a domed lid and knob, spout on +x and
    a handle on -x."""
    c, a = o.color, _accent(o, (0.15, 0.15, 0.15))
    R = 1.0
    return [
        _cyl((0, 0, 0.06), R * 1.05, 0.06, a),
        _cyl((0, 0, 0.12 + 0.8), R, 0.8, c, _body_tex(o)),
        _ellipsoid((0, 0, 1.72), (R, R, 0.35), c),
        _sphere((0, 0, 2.07), 0.15, a),
        _capsule_between((0.75, 0, 1.1), (1.35, 0, 1.75), 0.14, c),
        _capsule_between((-0.85, 0, 1.75), (-1.5, 0, 1.6), 0.13, a),
        _capsule_between((-1.5, 0, 1.6), (-1.5, 0, 0.7), 0.13, a),
        _capsule_between((-1.5, 0, 0.7), (-0.9, 0, 0.5), 0.13, a),
    ]


def _shape_roll(o: SceneObject) -> list[GeomSpec]:
    """Paper towel roll on a holder: base disc and pole (accent), the roll (colour, pattern/label)
    with its dark cardboard core visible on top."""
    sx, sy, sz = o.size_m
    r = min(sx, sy) / 2
    a = _accent(o, (0.6, 0.6, 0.62))
    base = 0.03 * sz
    top = 0.92 * sz
    return [
        _cyl((0, 0, base / 2), r, base / 2, a),
        _cyl((0, 0, (base + top) / 2), 0.92 * r, (top - base) / 2, o.color, _body_tex(o)),
        _cyl((0, 0, top + 0.002), 0.3 * r, 0.002, (0.45, 0.33, 0.2)),
        _cyl((0, 0, (top + sz) / 2 - 0.01 * sz), 0.1 * r, (sz - top) / 2 - 0.01 * sz, a),
        _sphere((0, 0, sz - 0.02 * sz), 0.02 * sz, a),
    ]


_SHAPES: dict[str, Callable[[SceneObject], list[GeomSpec]]] = {
    "box": _shape_box,
    "cylinder": _shape_cylinder,
    "sphere": _shape_sphere,
    "bottle": _shape_bottle,
    "spray_bottle": _shape_spray_bottle,
    "mug": _shape_mug,
    "can": _shape_can,
    "jar": _shape_jar,
    "carton": _shape_carton,
    "bag": _shape_bag,
    "plush": _shape_plush,
    "plant": _shape_plant,
    "lamp": _shape_lamp,
    "monitor": _shape_monitor,
    "laptop": _shape_laptop,
    "keyboard": _shape_keyboard,
    "book_stack": _shape_book_stack,
    "bananas": _shape_bananas,
    "fruit_pile": _shape_fruit_pile,
    "sign": _shape_sign,
    "clock": _shape_clock,
    "board": _shape_board,
    "appliance": _shape_appliance,
    "earmuffs": _shape_earmuffs,
    "tool": _shape_tool,
    "goggles": _shape_goggles,
    "kettle": _shape_kettle,
    "roll": _shape_roll,
}
WALL_SHAPES = ("clock", "board")  # mounted with their back (local -x face) on a wall


def object_geoms(obj: SceneObject) -> list[GeomSpec]:
    """Geoms of object ``obj`` in its local frame (see the module docstring and each template)."""
    if obj.shape not in _SHAPES:
        raise ValueError(f"object {obj.name!r}: unknown shape {obj.shape!r}; valid: {sorted(_SHAPES)}")
    geoms = _SHAPES[obj.shape](obj)
    # Wall items are laid out exactly (their back must stay on the wall face); the others are fitted,
    # which keeps odd proportions inside the box and sets the bottom on the supporting surface.
    return geoms if obj.shape in WALL_SHAPES else _fit(geoms, obj.size_m)
