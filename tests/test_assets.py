"""Procedural assets: shapes and furniture stay inside their boxes and stand on the ground, support
surfaces are real and free, and drawn textures are deterministic, distinct and carry their labels."""

from __future__ import annotations

import itertools
import math
import typing

import numpy as np
import pytest

from sim.assets import (
    ASSET_TEXTURES,
    SCENE_TEXTURES,
    WALL_SHAPES,
    GeomSpec,
    TextureSpec,
    aisle_bays,
    draw_texture,
    furniture_geoms,
    geom_bounds,
    geoms_bounds,
    object_geoms,
    quat_axis_angle,
    quat_matrix,
    shelf_board_heights,
    support_surfaces,
)
from sim.scene import FURNITURE_STYLES, OBJECT_STYLES, Furniture, FurnitureKind, SceneObject, Shape, Texture

SHAPES = [(s, st) for s in typing.get_args(Shape) for st in OBJECT_STYLES.get(s, (None,))]
KINDS = [(k, st) for k in typing.get_args(FurnitureKind) for st in FURNITURE_STYLES.get(k, (None,))]
# Real-world-like sizes and deliberately odd ones (flat, tall, long) per template.
OBJECT_SIZES = [(0.1, 0.08, 0.25), (0.3, 0.3, 0.05), (0.05, 0.4, 0.4), (0.6, 0.1, 0.1)]
FURNITURE_SIZES = [(0.6, 1.8, 0.9), (0.4, 1.6, 1.8), (5.0, 0.9, 1.6), (0.45, 0.45, 0.9), (1.0, 2.2, 0.8)]


def _obj(shape: str, style: str | None, size, label: str | None = "ACME") -> SceneObject:
    return SceneObject(
        name=f"{shape} {style}",
        shape=shape,
        style=style,
        pos=(0, 0, 0),
        size_m=size,
        color=(0.8, 0.3, 0.2),
        accent_color=(0.1, 0.2, 0.7),
        label=label,
        pattern="stripes",
    )


def _furn(kind: str, style: str | None, size) -> Furniture:
    return Furniture(name=f"{kind} {style}", kind=kind, style=style, pos=(0, 0, 0), size_m=size)


def _check_valid(geoms: list[GeomSpec], size) -> None:
    assert geoms, "a template must produce geoms"
    sx, sy, sz = size
    lo, hi = geoms_bounds(geoms)
    tol = 1e-6
    assert np.all(lo >= np.array([-sx / 2, -sy / 2, 0]) - tol), f"geoms leave the box: lo {lo} for {size}"
    assert np.all(hi <= np.array([sx / 2, sy / 2, sz]) + tol), f"geoms leave the box: hi {hi} for {size}"
    for g in geoms:
        assert all(v > 0 for v in g.size[: {"sphere": 1, "cylinder": 2, "capsule": 2}.get(g.type, 3)])
        assert abs(np.linalg.norm(g.quat) - 1) < 1e-9
        assert all(0 <= c <= 1 for c in g.rgba)
        if g.texture is not None:
            assert g.texture.kind in SCENE_TEXTURES + ASSET_TEXTURES


@pytest.mark.parametrize("shape,style", SHAPES)
def test_object_geoms_inside_box_and_standing(shape: str, style: str | None) -> None:
    for size in OBJECT_SIZES:
        geoms = object_geoms(_obj(shape, style, size))
        _check_valid(geoms, size)
        lo, hi = geoms_bounds(geoms)
        if shape in WALL_SHAPES:
            assert lo[0] == pytest.approx(-size[0] / 2), "wall items hang with their back on the -x face"
        else:
            assert lo[2] == pytest.approx(0.0, abs=1e-9), "objects rest on the surface below them"
        # The template fills its box along at least one axis (ground-truth boxes match what is drawn).
        assert np.max((hi - lo) / np.asarray(size)) > 0.98


@pytest.mark.parametrize("shape,style", SHAPES)
def test_label_is_printed(shape: str, style: str | None) -> None:
    labelled = object_geoms(_obj(shape, style, OBJECT_SIZES[0], label="ACME"))
    plain = object_geoms(_obj(shape, style, OBJECT_SIZES[0], label=None))
    if shape in ("clock", "plush", "plant", "fruit_pile", "bananas", "earmuffs", "goggles", "keyboard"):
        return  # no printed text on these in real life (the keyboard's keys are its texture)
    if style == "scissors":
        return
    assert any(g.texture is not None and g.texture.label == "ACME" for g in labelled)
    assert not any(g.texture is not None and g.texture.label for g in plain)


@pytest.mark.parametrize("kind,style", KINDS)
def test_furniture_geoms_inside_box(kind: str, style: str | None) -> None:
    for size in FURNITURE_SIZES:
        geoms = furniture_geoms(_furn(kind, style, size))
        _check_valid(geoms, size)
        assert geoms_bounds(geoms)[0][2] == pytest.approx(0.0)


@pytest.mark.parametrize("kind,style", KINDS)
def test_support_surfaces_are_solid_and_free(kind: str, style: str | None) -> None:
    """Every support rectangle lies on a geom's top face and has room above it for a small item."""
    for size in FURNITURE_SIZES:
        f = _furn(kind, style, size)
        geoms = furniture_geoms(f)
        bounds = [geom_bounds(g) for g in geoms]
        for s in support_surfaces(f):
            x0, x1, y0, y1 = s.rect
            assert -size[0] / 2 - 1e-9 <= x0 < x1 <= size[0] / 2 + 1e-9
            assert -size[1] / 2 - 1e-9 <= y0 < y1 <= size[1] / 2 + 1e-9
            assert 0 < s.z <= size[2] + 1e-9
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            assert any(
                abs(hi[2] - s.z) < 1e-6 and lo[0] <= cx <= hi[0] and lo[1] <= cy <= hi[1] for lo, hi in bounds
            ), f"{kind}: nothing solid under the support at z={s.z:.3f}"
            # A 3 cm item anywhere in the rectangle touches no geom.
            item_lo = np.array([x0, y0, s.z]) + 1e-6
            item_hi = np.array([x1, y1, s.z + 0.03]) - 1e-6
            for lo, hi in bounds:
                assert not (np.all(item_lo < hi) and np.all(lo < item_hi)), (
                    f"{kind}: support at {s.z:.3f} is blocked"
                )


def test_shelf_board_heights_are_documented_values() -> None:
    assert shelf_board_heights(_furn("shelf", None, (0.4, 1.6, 1.8))) == pytest.approx(
        [0.12, 0.54, 0.96, 1.38, 1.8]
    )
    assert shelf_board_heights(_furn("aisle_shelf", None, (5, 0.9, 1.6))) == pytest.approx(
        [0.12, 0.49, 0.86, 1.23, 1.6]
    )
    assert shelf_board_heights(_furn("fridge", "cooler", (0.8, 1.5, 2.0))) == pytest.approx(
        [0.2, 0.59, 0.98, 1.37]
    )
    with pytest.raises(ValueError, match="no shelf boards"):
        shelf_board_heights(_furn("table", None, (1, 1, 0.75)))


def test_aisle_bays_avoid_uprights() -> None:
    f = _furn("aisle_shelf", None, (5.0, 0.9, 1.6))
    bays = aisle_bays(f)
    assert len(bays) == 4 and all(x1 - x0 > 1.1 for x0, x1 in bays)
    tall = [geom_bounds(g) for g in furniture_geoms(f) if geom_bounds(g)[1][2] == pytest.approx(1.6)]
    uprights = [(lo[0], hi[0]) for lo, hi in tall if hi[1] - lo[1] > 0.5]  # full-depth verticals
    assert len(uprights) == 5
    for (x0, x1), (u0, u1) in itertools.product(bays, uprights):
        assert x1 <= u0 + 1e-9 or u1 <= x0 + 1e-9


def test_geom_bounds_contain_and_touch_the_primitive() -> None:
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for typ, size in (("box", (0.1, 0.2, 0.3)), ("cylinder", (0.1, 0.3, 0)), ("capsule", (0.05, 0.2, 0)),
                      ("ellipsoid", (0.1, 0.2, 0.3)), ("sphere", (0.2, 0, 0))):  # fmt: skip
        q = quat_axis_angle(tuple(rng.normal(size=3)), 0.9)
        g = GeomSpec(typ, size, (0.5, -0.2, 1.0), (1, 1, 1, 1), quat=q)
        # Support points of the primitive in local coordinates, then rotated and shifted.
        r, h = size[0], size[1]
        if typ == "box":
            pts = np.sign(dirs) * np.asarray(size)
        elif typ == "sphere":
            pts = dirs * r
        elif typ == "ellipsoid":
            pts = dirs * np.asarray(size)
        else:
            radial = dirs[:, :2] / np.maximum(np.linalg.norm(dirs[:, :2], axis=1, keepdims=True), 1e-9)
            cap = np.sign(dirs[:, 2:]) * h
            pts = (
                np.hstack([radial * r, cap])
                if typ == "cylinder"
                else np.hstack([np.zeros((len(dirs), 2)), cap]) + dirs * r
            )
        world = pts @ quat_matrix(q).T + np.asarray(g.pos)
        lo, hi = geom_bounds(g)
        assert np.all(world >= lo - 1e-9) and np.all(world <= hi + 1e-9), typ
        assert np.allclose(world.min(axis=0), lo, atol=0.01) and np.allclose(
            world.max(axis=0), hi, atol=0.01
        ), typ


def test_unknown_shape_and_kind_list_valid_ones() -> None:
    bad_obj = SceneObject.model_construct(
        **{**_obj("box", None, (0.1, 0.1, 0.1)).__dict__, "shape": "teapot"}
    )
    with pytest.raises(ValueError, match="unknown shape 'teapot'.*'mug'"):
        object_geoms(bad_obj)
    bad_f = Furniture.model_construct(**{**_furn("table", None, (1, 1, 1)).__dict__, "kind": "bed"})
    with pytest.raises(ValueError, match="unknown kind 'bed'.*'table'"):
        furniture_geoms(bad_f)


# -- textures -----------------------------------------------------------------------------------------

ALL_KINDS = SCENE_TEXTURES + ASSET_TEXTURES


def test_texture_kinds_cover_the_schema() -> None:
    assert set(SCENE_TEXTURES) == set(typing.get_args(Texture))


@pytest.mark.parametrize("kind", ALL_KINDS)
def test_texture_shape_dtype_deterministic(kind: str) -> None:
    spec = TextureSpec(kind, (0.6, 0.4, 0.3), (0.1, 0.5, 0.8))
    a = draw_texture(spec, 64)
    assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    assert np.array_equal(a, draw_texture(spec, 64))
    assert draw_texture(spec, 128).shape == (128, 128, 3)
    # Colour is applied: a different colour gives a different image.
    assert not np.array_equal(a, draw_texture(TextureSpec(kind, (0.2, 0.7, 0.3), (0.1, 0.5, 0.8)), 64))


def test_texture_kinds_differ() -> None:
    imgs = {k: draw_texture(TextureSpec(k, (0.6, 0.4, 0.3)), 64).astype(int) for k in ALL_KINDS}
    for a, b in itertools.combinations(ALL_KINDS, 2):
        assert np.abs(imgs[a] - imgs[b]).mean() > 0.5, f"{a} and {b} look the same"


def test_textures_follow_their_colour() -> None:
    for kind in SCENE_TEXTURES:
        img = draw_texture(TextureSpec(kind, (0.9, 0.1, 0.1)), 64).reshape(-1, 3).mean(axis=0)
        assert img[0] > img[1] and img[0] > img[2], f"{kind} is not mostly red"


def test_label_changes_texture_in_the_band() -> None:
    base = TextureSpec("plain", (0.2, 0.5, 0.2), (0.95, 0.95, 0.95))
    plain = draw_texture(base, 128).astype(int)
    a = draw_texture(TextureSpec("plain", base.color, base.accent, "CORN FLAKES"), 128).astype(int)
    b = draw_texture(TextureSpec("plain", base.color, base.accent, "RICE"), 128).astype(int)
    assert not np.array_equal(a, b)
    band = slice(int(128 * 0.3), int(128 * 0.7))
    dark = (a[band].sum(axis=2) < 200).mean()
    assert 0.02 < dark < 0.6, "dark text on the light band"
    outside = np.r_[0 : int(128 * 0.3) - 1, int(128 * 0.7) + 1 : 128]
    assert np.array_equal(a[outside], plain[outside]), "the label stays on its band"
    wb = draw_texture(TextureSpec("whiteboard", (0.97, 0.97, 0.97), None, "Sprint plan"), 128)
    assert (wb.astype(int).sum(axis=2) < 500).mean() > 0.01, "marker text on the whiteboard"


def test_bad_texture_requests() -> None:
    with pytest.raises(ValueError, match="unknown texture kind 'lava'.*'wood'"):
        draw_texture(TextureSpec("lava", (1, 0, 0)))
    with pytest.raises(ValueError, match="too small"):
        draw_texture(TextureSpec("plain", (1, 0, 0)), 4)


def test_clock_dial_faces_out_of_the_wall() -> None:
    geoms = object_geoms(_obj("clock", None, (0.05, 0.3, 0.3)))
    dial = next(g for g in geoms if g.texture is not None and g.texture.kind == "clock_face")
    R = quat_matrix(dial.quat)
    assert np.allclose(R[:, 2], [1, 0, 0]), "the dial cap (geom +z) faces local +x"
    assert np.allclose(R[:, 1], [0, 0, 1]), "the dial image's top (geom +y) points up"
    assert math.isclose(geoms_bounds(geoms)[1][0], 0.025)
