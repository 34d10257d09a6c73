"""The bundled scene files: they load, mirror the paper's testbeds (area, the 15 queryable objects), and
are physically sensible: objects stand on surfaces or hang on walls, nothing interpenetrates, the robot
can drive every traversal with clearance and sees every object from some point of the route."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hardware.config import ConfigError
from sim.assets import WALL_SHAPES, furniture_geoms, geom_bounds, support_surfaces
from sim.scene import REQUIRED_OBJECTS, SCENES_DIR, Furniture, Placed, Scene, load_scene, scene_names
from sim.traversal import pass_polyline

CLEARANCE_M = 0.45  # robot footprint radius 0.30 m plus margin for path following
VIEW_RANGE_M = 3.0
TALL_M = 1.2  # furniture at least this tall blocks the view across its footprint
EPS = 1e-3

SCENES = scene_names()


@pytest.fixture(scope="module", params=SCENES)
def scene(request: pytest.FixtureRequest) -> Scene:
    return load_scene(request.param)


# -- planar geometry helpers -----------------------------------------------------------------------


def _corners(p: Placed, shrink: float = 0.0) -> np.ndarray:
    """(4, 2) footprint corners of ``p`` (optionally shrunk by ``shrink`` on every side)."""
    c, s = math.cos(math.radians(p.yaw_deg)), math.sin(math.radians(p.yaw_deg))
    hx, hy = p.size_m[0] / 2 - shrink, p.size_m[1] / 2 - shrink
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(p.pos[:2])


def _to_local(f: Placed, pts: np.ndarray) -> np.ndarray:
    """Map-frame points (N, 2) into the footprint frame of ``f`` (before its yaw)."""
    c, s = math.cos(math.radians(f.yaw_deg)), math.sin(math.radians(f.yaw_deg))
    d = np.atleast_2d(pts) - np.asarray(f.pos[:2])
    return d @ np.array([[c, -s], [s, c]])


def _polys_intersect(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (N, 2)."""
    for poly in (a, b):
        e = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-e[:, 1], e[:, 0]], axis=1)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def _seg_dists(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (N,) from points (N, 2) to the segment a-b."""
    d = b - a
    t = np.clip((pts - a) @ d / max(float(d @ d), 1e-12), 0, 1)
    return np.linalg.norm(pts - (a + t[:, None] * d), axis=1)


def _inside(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) whether points (N, 2) lie inside the counter-clockwise convex polygon ``poly``."""
    e = np.roll(poly, -1, axis=0) - poly
    r = pts[:, None, :] - poly[None]
    return np.all(e[None, :, 0] * r[..., 1] - e[None, :, 1] * r[..., 0] >= 0, axis=1)


def _poly_dists(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distances (N,) from points (N, 2) to a convex polygon; 0 inside."""
    pts = np.atleast_2d(pts)
    d = np.min([_seg_dists(pts, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))], axis=0)
    return np.where(_inside(pts, poly), 0.0, d)


def _seg_crosses_poly(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> bool:
    """Whether segment a-b passes through the interior of convex polygon ``poly`` (sampled every 2 cm)."""
    t = np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 0.02)))[:, None]
    return bool(np.any(_inside(a + t * (b - a), poly)))


def _floor_obstacles(scene: Scene) -> list[tuple[str, np.ndarray]]:
    """Footprints the base can hit: all furniture and the objects standing on the floor."""
    items = [(f"furniture {f.name!r}", _corners(f)) for f in scene.furniture]
    items += [(f"object {o.name!r}", _corners(o)) for o in scene.objects if o.pos[2] < EPS]
    return items


def _wall_dists(scene: Scene, pts: np.ndarray) -> np.ndarray:
    """Distances (N,) from points (N, 2) to the nearest wall face."""
    pts = np.atleast_2d(pts)
    W, D = scene.room.size_m
    d = np.min([pts[:, 0], W - pts[:, 0], pts[:, 1], D - pts[:, 1]], axis=0)
    for w in scene.room.interior_walls:
        d = np.minimum(d, _seg_dists(pts, np.asarray(w.start), np.asarray(w.end)) - w.thickness_m / 2)
    return d


def _supporter(scene: Scene, obj) -> Furniture | None:
    """The furniture whose support surface ``obj`` stands on (None: floor or wall)."""
    for f in scene.furniture:
        for s in support_surfaces(f):
            if abs(f.pos[2] + s.z - obj.pos[2]) > EPS:
                continue
            local = _to_local(f, _corners(obj))
            x0, x1, y0, y1 = s.rect
            if np.all(local[:, 0] >= x0 - EPS) and np.all(local[:, 0] <= x1 + EPS):
                if np.all(local[:, 1] >= y0 - EPS) and np.all(local[:, 1] <= y1 + EPS):
                    return f
    return None


# -- tests ---------------------------------------------------------------------------------------------


def test_paper_scenes_are_bundled() -> None:
    assert {"dining", "workspace", "grocery"} <= set(SCENES)


def test_area_and_required_objects(scene: Scene) -> None:
    assert scene.room.area_m2 >= 70.0
    names = {o.name for o in scene.objects}
    assert set(REQUIRED_OBJECTS[scene.name]) <= names
    for o in scene.objects:
        if o.name in REQUIRED_OBJECTS[scene.name]:
            assert 2 <= len(o.descriptions) <= 4, f"{o.name}: give 2-4 descriptions"


def test_varied_lights(scene: Scene) -> None:
    assert len(scene.lights) >= 3
    assert len({lt.diffuse for lt in scene.lights}) >= 3, "lights should differ in colour / intensity"


def test_objects_are_supported(scene: Scene) -> None:
    W, D = scene.room.size_m
    for o in scene.objects:
        if o.shape in WALL_SHAPES:
            c = _corners(o)
            gap = min(np.min(c[:, 0]), W - np.max(c[:, 0]), np.min(c[:, 1]), D - np.max(c[:, 1]))
            assert gap < 0.01, f"{o.name}: wall item is {gap:.3f} m from the nearest wall"
            assert o.pos[2] + o.size_m[2] <= scene.room.wall_height_m
            continue
        if abs(o.pos[2]) < EPS:
            continue
        assert _supporter(scene, o) is not None, f"{o.name}: z = {o.pos[2]} is on no furniture surface"


def test_heights_vary(scene: Scene) -> None:
    zs = [o.pos[2] for o in scene.objects]
    assert min(zs) < 0.3 and max(zs) > 1.2


def test_objects_do_not_overlap(scene: Scene) -> None:
    objs = scene.objects
    for i, a in enumerate(objs):
        for b in objs[i + 1 :]:
            z_overlap = a.pos[2] < b.pos[2] + b.size_m[2] - EPS and b.pos[2] < a.pos[2] + a.size_m[2] - EPS
            if z_overlap:
                assert not _polys_intersect(_corners(a, EPS), _corners(b, EPS)), (
                    f"{a.name!r} overlaps {b.name!r}"
                )


def test_objects_do_not_cut_furniture(scene: Scene) -> None:
    """No object's box enters a furniture geom (e.g. an item too tall for its shelf gap)."""
    for o in scene.objects:
        for f in scene.furniture:
            if not _polys_intersect(_corners(o), _corners(f)):
                continue
            local = _to_local(f, _corners(o))
            lo = np.array([*local.min(axis=0), o.pos[2] - f.pos[2]]) + EPS
            hi = np.array([*local.max(axis=0), o.pos[2] + o.size_m[2] - f.pos[2]]) - EPS
            for g in furniture_geoms(f):
                glo, ghi = geom_bounds(g)
                assert not (np.all(lo < ghi) and np.all(glo < hi)), f"{o.name!r} cuts into {f.name!r}"


def test_robot_start_is_free(scene: Scene) -> None:
    p = np.array([scene.robot_start.x, scene.robot_start.y])
    # The operator drives straight from the start onto the default route: that lead-in must be clear too.
    first = np.asarray(scene.traversal().passes[0].waypoints[0])
    lead_in = p + np.linspace(0, 1, 50)[:, None] * (first - p)
    assert np.all(_wall_dists(scene, lead_in) >= CLEARANCE_M - EPS), (
        "robot_start or its lead-in is near a wall"
    )
    for name, poly in _floor_obstacles(scene):
        d = _poly_dists(lead_in, poly)
        assert d[0] >= CLEARANCE_M, f"robot_start is within {CLEARANCE_M} m of {name}"
        assert np.all(d >= CLEARANCE_M - EPS), f"the lead-in from robot_start to the route passes {name}"


def test_traversals_keep_clearance(scene: Scene) -> None:
    obstacles = _floor_obstacles(scene)
    for tname, t in scene.traversals.items():
        for k, p in enumerate(t.passes):
            pts = pass_polyline(p, step_m=0.05)
            for name, d in [("a wall", _wall_dists(scene, pts))] + [
                (n, _poly_dists(pts, poly)) for n, poly in obstacles
            ]:
                i = int(np.argmin(d))
                where = f"traversal {tname!r} pass {k} at ({pts[i, 0]:.2f}, {pts[i, 1]:.2f})"
                assert d[i] >= CLEARANCE_M - EPS, f"{where} is {d[i]:.2f} m from {name}"


def test_default_traversal_shape(scene: Scene) -> None:
    t = scene.traversal()
    torsos = [p.torso_m for p in t.passes]
    assert torsos[0] == 0.0 and max(torsos) >= 0.3, "first pass torso down, a later pass torso up"
    assert {"lines", "loop"} <= set(scene.traversals)


def _visible_from(scene: Scene, obj, viewpoint: np.ndarray) -> bool:
    target = np.asarray(obj.pos[:2])
    support = _supporter(scene, obj)
    for f in scene.furniture:
        if f is support:
            # Shelves are seen from their open side only (an aisle shelf from the object's side).
            v = _to_local(f, viewpoint)[0]
            if f.kind == "aisle_shelf":
                oy = _to_local(f, target)[0][1]
                if np.sign(v[1]) != np.sign(oy) or abs(v[1]) < f.size_m[1] / 2:
                    return False
            elif f.kind == "shelf" or f.kind == "fridge":
                if v[0] < f.size_m[0] / 2:
                    return False
            continue
        if f.pos[2] + f.size_m[2] >= TALL_M and _seg_crosses_poly(viewpoint, target, _corners(f, 0.02)):
            return False
    for w in scene.room.interior_walls:
        a, b = np.asarray(w.start), np.asarray(w.end)
        d1, d2 = b - a, target - viewpoint
        den = d1[0] * d2[1] - d1[1] * d2[0]
        if abs(den) > 1e-12:
            r = viewpoint - a
            t = (r[0] * d2[1] - r[1] * d2[0]) / den
            u = (r[0] * d1[1] - r[1] * d1[0]) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                return False
    return True


def test_default_traversal_sees_every_object(scene: Scene) -> None:
    route = np.vstack([pass_polyline(p, step_m=0.25) for p in scene.traversal().passes])
    for o in scene.objects:
        d = np.linalg.norm(route - np.asarray(o.pos[:2]), axis=1)
        near = route[np.argsort(d)[: int(np.sum(d <= VIEW_RANGE_M))]]
        assert any(_visible_from(scene, o, v) for v in near), (
            f"{o.name}: never within {VIEW_RANGE_M} m in view"
        )


def test_distractor_pairs_sit_together() -> None:
    """The paper's failure cases come from similar objects side by side."""
    pairs = {
        "grocery": ("corn flakes cereal", "chocolate cereal"),
        "workspace": ("hearing protection earmuffs", "headphones"),
        "dining": ("raccoon toy", "garfield plush"),
    }
    for name, (a, b) in pairs.items():
        s = load_scene(name)
        oa, ob = s.object(a), s.object(b)
        assert np.linalg.norm(np.subtract(oa.pos, ob.pos)) < 0.6, (
            f"{name}: {a!r} and {b!r} should be side by side"
        )


# -- invalid files ----------------------------------------------------------------------------------


def _write_variant(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load((SCENES_DIR / "dining.yaml").read_text())
    edit(data)
    p = tmp_path / "dining.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def test_typo_key_names_file_and_key(tmp_path: Path) -> None:
    p = _write_variant(tmp_path, lambda d: d["objects"][0].update(colour=d["objects"][0]["color"]))
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert str(p) in str(e.value) and "objects" in str(e.value) and "colour" in str(e.value)


def test_missing_required_object_is_named(tmp_path: Path) -> None:
    p = _write_variant(
        tmp_path, lambda d: d.update(objects=[o for o in d["objects"] if o["name"] != "volleyball"])
    )
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert str(p) in str(e.value) and "volleyball" in str(e.value)


def test_bad_style_is_named(tmp_path: Path) -> None:
    p = _write_variant(tmp_path, lambda d: d["objects"][0].update(style="toaster"))
    with pytest.raises(ConfigError) as e:
        load_scene(p)
    assert "style" in str(e.value) and "toaster" in str(e.value)


def test_scene_compiles_in_mujoco(scene: Scene) -> None:
    """The assets of every scene build a valid MuJoCo model (one body per furniture piece and object)."""
    from hardware.config import load_robot_config
    from sim.world import SimWorld

    world = SimWorld(scene, load_robot_config())
    assert world.model.nbody >= len(scene.furniture) + len(scene.objects)
