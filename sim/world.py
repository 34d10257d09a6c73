"""The MuJoCo world: a scene file turned into a model, the simulated robot, and its three cameras.

Frames: ``map`` (z up, floor at z = 0). The robot's ``base_link`` sits on the floor at the planar pose
(x, y, yaw); ``torso_lift_link`` is ``base_link`` + ``torso.origin_xyz`` + torso height along z, on a
slide joint. The base moves on planar joints (slide x, slide y, hinge yaw) driven by velocity servos
that realise differential-drive kinematics; it collides with walls, furniture and objects as a
cylinder of the footprint radius (0.35 m tall), topped by the same cylinder up to the highest camera
for the torso and head, so it can neither pass through obstacles nor drive under table tops.
Cameras are attached at their robot.yaml extrinsics. MuJoCo cameras look along -z with
y up; the OpenCV optical frame (x right, y down, z forward) is that frame rotated 180 deg about x.

The room is a floor, a ceiling (unless the scene has ``ceiling: null``), four outer walls and any
interior walls; furniture and objects are static geoms from :mod:`sim.assets`.

Rendering: every image is a pinhole render with exactly the robot.yaml intrinsics (MuJoCo
``focalpixel``/``principalpixel``). Distortion cannot be rendered, so a camera with non-zero
distortion is rejected. The robot's own geoms sit in geom group 3, which the cameras skip: a real
robot would apply a self-mask for the parts of its body in view.

Threads: a lock guards the model and data, so :meth:`SimWorld.step` (physics, e.g. the emulator host
thread) and :meth:`SimWorld.render` (the main thread) may run concurrently. Rendering snapshots the
scene under the lock and draws outside it; GL contexts are bound to the thread that first rendered.
"""

from __future__ import annotations

import math
import os
import threading
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")  # headless by default; must precede the mujoco import

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from hardware.config import R_BODY_OPTICAL, Camera, ConfigError, RobotConfig  # noqa: E402
from sim.assets import GeomSpec, TextureSpec, draw_texture, furniture_geoms, object_geoms  # noqa: E402
from sim.scene import Scene, Surface  # noqa: E402

TIMESTEP_S = 0.002
ROBOT_GROUP = 3  # geom group of the robot's own body; cameras render groups 0-2 only
BASE_HEIGHT_M = 0.35
BASE_MASS_KG = 100.0
TORSO_MASS_KG = 10.0
# Velocity servos on the planar joints: time constant mass/kv = 5 ms; the force limits keep contact
# forces bounded so a wall stops the base instead of being pushed through.
BASE_KV, BASE_FORCE_N = 2.0e4, 1000.0
YAW_KV, YAW_TORQUE_NM = 1.0e3, 300.0
AMBIENT = 0.35  # view-independent fill light (light bounced off walls and ceiling)
MAX_LIGHTS = 8  # the classic OpenGL renderer uses only the first 8 lights
ZNEAR_M, ZFAR_M = 0.02, 100.0
TEXTURE_PX = 256
SURFACE_TEXTURE_M = 1.0  # floor and wall textures repeat every metre
WALL_THICKNESS_M = 0.1
PLANE_GRID_M = 0.5  # render grid of floor and wall planes (finer grids only add vertex work)
SKIN_M = 0.001  # textured wall planes sit this far in front of the wall box faces
# Rotation from the optical frame (x right, y down, z fwd) to MuJoCo's camera frame (x right, y up, z back).
R_OPTICAL_MJCAM = np.diag([1.0, -1.0, -1.0])


class PoseInCollision(ValueError):
    """A requested robot pose overlaps walls, furniture or objects (the message names them)."""


@dataclass(frozen=True)
class RenderOutput:
    """One camera image with its ground truth (evaluation side; robot code gets only rgb and depth).

    rgb: (H, W, 3) uint8. depth: (H, W) float32 metres along the optical axis, 0 where nothing was
    hit. seg: (H, W) int32 index into ``scene.objects``, -1 for anything else; None when not
    requested. T_world_cam: (4, 4) optical frame to map. stamp: sim time (s) of the snapshot;
    torso_height (m) and base_pose (x, y, yaw) at that time.
    """

    camera: str
    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray | None
    T_world_cam: np.ndarray
    stamp: float
    torso_height: float
    base_pose: tuple[float, float, float]


def _f(*values: float) -> str:
    return " ".join(f"{v:.12g}" for v in values)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _mat_quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q


def _check_camera_renderable(robot: RobotConfig) -> None:
    for i, cam in enumerate(robot.cameras):
        if any(abs(k) > 0.0 for k in cam.distortion):
            raise ConfigError(
                f"robot.yaml: cameras[{i}].distortion: camera {cam.name!r} has distortion "
                f"{list(cam.distortion)}; the simulator renders ideal pinhole images only (set it to zeros)"
            )


def _robot_top_m(robot: RobotConfig) -> float:
    """Height of the robot's top (the highest camera at full torso height, plus 5 cm)."""
    T = max(robot.T_base_cam(c.name, robot.torso.max_height_m)[2, 3] for c in robot.cameras)
    return float(T) + 0.05


class _MjcfBuilder:
    """Builds the MJCF tree and the in-memory texture files (name -> PNG bytes) for a scene."""

    def __init__(self, scene: Scene, robot: RobotConfig, shadows: bool) -> None:
        self.scene, self.robot, self.shadows = scene, robot, shadows
        self.assets: dict[str, bytes] = {}
        self.root = ET.Element("mujoco", model=f"legs_{scene.name}")
        self.asset = ET.SubElement(self.root, "asset")
        self._materials: set[str] = set()
        self._textures: set[str] = set()

    def build(self) -> str:
        scene, robot = self.scene, self.robot
        W, D = scene.room.size_m
        ET.SubElement(self.root, "compiler", angle="radian", autolimits="true")
        # No gravity: nothing in the world is free to fall; the base moves in the plane only.
        ET.SubElement(
            self.root, "option", timestep=_f(TIMESTEP_S), integrator="implicitfast", gravity="0 0 0"
        )
        extent = max(W, D, scene.room.wall_height_m)
        ET.SubElement(self.root, "statistic", extent=_f(extent), center=_f(W / 2, D / 2, 1.0))
        visual = ET.SubElement(self.root, "visual")
        ET.SubElement(
            visual,
            "global",
            offwidth=str(max(c.width for c in robot.cameras)),
            offheight=str(max(c.height for c in robot.cameras)),
        )
        # Coarser tessellation than MuJoCo's default: software GL (llvmpipe) is bound by vertex work,
        # and at camera resolutions the silhouettes of small objects do not change.
        ET.SubElement(visual, "quality", shadowsize="2048", numslices="16", numstacks="8", numquads="2")
        ET.SubElement(
            visual, "headlight", ambient=_f(AMBIENT, AMBIENT, AMBIENT), diffuse="0 0 0", specular="0 0 0"
        )
        ET.SubElement(visual, "map", znear=_f(ZNEAR_M / extent), zfar=_f(ZFAR_M / extent))
        world = ET.SubElement(self.root, "worldbody")
        self._room(world)
        self._lights(world)
        for i, f in enumerate(scene.furniture):
            self._item(world, f"furn{i}", f.pos, f.yaw_deg, furniture_geoms(f))
        for i, o in enumerate(scene.objects):
            self._item(world, f"obj{i}", o.pos, o.yaw_deg, object_geoms(o))
        self._robot(world)
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="unicode")

    # -- assets ---------------------------------------------------------------------------------
    def _texture(self, spec: TextureSpec, kind: str) -> str:
        """A texture asset for ``spec``: ``2d`` (planes, repeated) or ``cube`` (geoms: the image on each
        face, turned so that text and patterns stand upright on the four sides, seen from outside)."""
        name = f"{spec.key}_{kind}"
        if name in self._textures:
            return name
        self._textures.add(name)
        img = draw_texture(spec, TEXTURE_PX)
        if kind == "2d":
            files = {"file": img}
        else:
            # MuJoCo's cube faces (+x, -x, +y, -y, +z, -z) show a face image turned by these quarter
            # turns counter-clockwise (measured); np.rot90 undoes them.
            files = {
                "fileright": np.rot90(img, 1),
                "fileleft": np.rot90(img, -1),
                "fileup": np.rot90(img, 2),
                "filedown": img,
                "filefront": img,
                "fileback": img,
            }
        attrs = {"name": name, "type": kind}
        for attr, face in files.items():
            ok, png = cv2.imencode(".png", np.ascontiguousarray(face[:, :, ::-1]))
            if not ok:
                raise RuntimeError(f"cannot encode texture {name}")
            attrs[attr] = f"{name}_{attr}.png"
            self.assets[attrs[attr]] = png.tobytes()
        ET.SubElement(self.asset, "texture", attrs)
        return name

    def _material(
        self, rgba: Sequence[float], texture: TextureSpec | None, kind: str = "cube", repeat_m: float = 0.0
    ) -> str:
        tex = self._texture(texture, kind) if texture is not None else None
        raw = f"mat_{tex}_{_f(*rgba)}_{repeat_m}"
        name = "".join(ch if ch.isalnum() else "_" for ch in raw)
        if name not in self._materials:
            self._materials.add(name)
            attrs = {"name": name, "rgba": _f(*rgba), "specular": "0.15", "shininess": "0.3"}
            if tex is not None:
                attrs["texture"] = tex
                if kind == "2d":
                    attrs["texrepeat"] = _f(1 / repeat_m, 1 / repeat_m)
                    attrs["texuniform"] = "true"
            ET.SubElement(self.asset, "material", attrs)
        return name

    def _surface_material(self, s: Surface) -> str:
        if s.texture == "plain":
            return self._material((*s.color, 1.0), None)
        return self._material((1.0, 1.0, 1.0, 1.0), TextureSpec(s.texture, s.color), "2d", SURFACE_TEXTURE_M)

    # -- room -----------------------------------------------------------------------------------
    def _room(self, world: ET.Element) -> None:
        room = self.scene.room
        W, D = room.size_m
        H = room.wall_height_m
        floor = self._surface_material(room.floor)
        # The floor is visual only: nothing rests on it physically (the base moves on planar joints).
        ET.SubElement(
            world,
            "geom",
            name="floor",
            type="plane",
            size=_f(W / 2, D / 2, PLANE_GRID_M),
            pos=_f(W / 2, D / 2, 0),
            material=floor,
            contype="0",
            conaffinity="0",
        )
        if room.ceiling is not None:
            # Visual only, and casting no shadow, so lights above the walls still reach the room.
            ET.SubElement(
                world,
                "geom",
                name="ceiling",
                type="plane",
                size=_f(W / 2, D / 2, PLANE_GRID_M),
                pos=_f(W / 2, D / 2, H),
                xyaxes="1 0 0 0 -1 0",  # normal -z: facing down into the room
                material=self._surface_material(room.ceiling),
                contype="0",
                conaffinity="0",
                castshadow="false",
            )
        t = WALL_THICKNESS_M
        # Outer walls stand outside the interior [0, W] x [0, D]; (start, end) run with the room inside
        # on the left, so the inward normal is the direction rotated +90 deg.
        outer = [((0, 0), (W, 0)), ((W, 0), (W, D)), ((W, D), (0, D)), ((0, D), (0, 0))]
        for i, (a, b) in enumerate(outer):
            self._wall(world, f"wall{i}", a, b, t, H, offset=-t / 2, faces=(1,))
        for i, iw in enumerate(room.interior_walls):
            h = iw.height_m or H
            self._wall(world, f"iwall{i}", iw.start, iw.end, iw.thickness_m, h, offset=0.0, faces=(1, -1))

    def _wall(
        self,
        world: ET.Element,
        name: str,
        a: Sequence[float],
        b: Sequence[float],
        thickness: float,
        height: float,
        offset: float,
        faces: Sequence[int],
    ) -> None:
        """A wall box from ``a`` to ``b`` (its centre line shifted by ``offset`` along the left normal),
        with textured planes on the given faces (+1: left side, -1: right side)."""
        walls = self.scene.room.walls
        a, b = np.asarray(a, float), np.asarray(b, float)
        L = float(np.linalg.norm(b - a))
        if L < 1e-6:
            raise ConfigError(f"scene {self.scene.name!r}: {name}: wall has zero length")
        u = (b - a) / L
        n = np.array([-u[1], u[0]])
        c = (a + b) / 2 + offset * n
        yaw = math.atan2(u[1], u[0])
        flat = self._material((*walls.color, 1.0), None)
        # The box collides and shows flat colour on its ends and top; the faces get textured planes.
        ET.SubElement(
            world,
            "geom",
            name=name,
            type="box",
            size=_f(L / 2, thickness / 2, height / 2),
            pos=_f(c[0], c[1], height / 2),
            quat=_f(*_yaw_quat(yaw)),
            material=flat,
        )
        face_mat = self._surface_material(walls)
        for side in faces:
            normal = side * n
            p = c + normal * (thickness / 2 + SKIN_M)
            x_axis = np.cross([0.0, 0.0, 1.0], [normal[0], normal[1], 0.0])  # plane x = up x normal
            ET.SubElement(
                world,
                "geom",
                name=f"{name}_face{'L' if side > 0 else 'R'}",
                type="plane",
                size=_f(L / 2, height / 2, PLANE_GRID_M),
                pos=_f(p[0], p[1], height / 2),
                xyaxes=_f(*x_axis, 0, 0, 1),
                material=face_mat,
                contype="0",
                conaffinity="0",
            )

    def _lights(self, world: ET.Element) -> None:
        lights = self.scene.lights
        if len(lights) > MAX_LIGHTS:
            raise ConfigError(
                f"scene {self.scene.name!r}: lights: {len(lights)} lights, but the renderer uses at most "
                f"{MAX_LIGHTS}"
            )
        for i, lt in enumerate(lights):
            attrs = {
                "name": f"light{i}",
                "pos": _f(*lt.pos),
                "dir": _f(*lt.dir),
                "diffuse": _f(*lt.diffuse),
                "specular": "0.1 0.1 0.1",
                "castshadow": "true" if self.shadows else "false",
                "type": "directional" if lt.directional else "spot",
            }
            if not lt.directional:
                attrs.update(cutoff="80", exponent="1", attenuation="1 0.05 0")
            ET.SubElement(world, "light", attrs)

    # -- furniture and objects ------------------------------------------------------------------
    def _item(
        self, world: ET.Element, body: str, pos: Sequence[float], yaw_deg: float, geoms: list[GeomSpec]
    ) -> None:
        b = ET.SubElement(world, "body", name=body, pos=_f(*pos), quat=_f(*_yaw_quat(math.radians(yaw_deg))))
        for k, g in enumerate(geoms):
            ET.SubElement(
                b,
                "geom",
                name=f"{body}_g{k}",
                type=g.type,
                size=_f(*g.size),
                pos=_f(*g.pos),
                quat=_f(*g.quat),
                material=self._material(g.rgba, g.texture),
            )

    # -- robot ----------------------------------------------------------------------------------
    def _robot(self, world: ET.Element) -> None:
        robot = self.robot
        r = robot.base.footprint_radius_m
        base = ET.SubElement(world, "body", name="base")
        ET.SubElement(base, "joint", name="base_x", type="slide", axis="1 0 0")
        ET.SubElement(base, "joint", name="base_y", type="slide", axis="0 1 0")
        ET.SubElement(base, "joint", name="base_yaw", type="hinge", axis="0 0 1")
        izz = 0.5 * BASE_MASS_KG * r * r
        ET.SubElement(
            base,
            "inertial",
            pos=_f(0, 0, BASE_HEIGHT_M / 2),
            mass=_f(BASE_MASS_KG),
            diaginertia=_f(izz, izz, izz),
        )
        # Lifted 1 cm so the shell never touches the floor plane (which does not collide anyway).
        ET.SubElement(
            base,
            "geom",
            name="base_shell",
            type="cylinder",
            size=_f(r, BASE_HEIGHT_M / 2),
            pos=_f(0, 0, BASE_HEIGHT_M / 2 + 0.01),
            group=str(ROBOT_GROUP),
            rgba="0.3 0.3 0.32 1",
            friction="0.3 0.005 0.0001",
        )
        # The torso and head stay within the footprint; one cylinder up to the highest camera keeps the
        # robot from driving under table tops or shelf boards that its base would clear.
        top = _robot_top_m(robot)
        ET.SubElement(
            base,
            "geom",
            name="upper_body",
            type="cylinder",
            size=_f(r, (top - BASE_HEIGHT_M - 0.01) / 2),
            pos=_f(0, 0, (top + BASE_HEIGHT_M + 0.01) / 2),
            group=str(ROBOT_GROUP),
            rgba="0.5 0.5 0.52 1",
            friction="0.3 0.005 0.0001",
        )
        torso = ET.SubElement(base, "body", name="torso_lift_link", pos=_f(*robot.torso.origin_xyz))
        ET.SubElement(
            torso,
            "joint",
            name="torso_lift",
            type="slide",
            axis="0 0 1",
            range=_f(robot.torso.min_height_m, robot.torso.max_height_m),
        )
        ET.SubElement(torso, "inertial", pos="0 0 0", mass=_f(TORSO_MASS_KG), diaginertia="0.5 0.5 0.2")
        parents = {"base_link": base, "torso_lift_link": torso}
        for cam in robot.cameras:
            self._camera(parents[cam.parent], cam)
        act = ET.SubElement(self.root, "actuator")
        for joint, kv, limit in (
            ("base_x", BASE_KV, BASE_FORCE_N),
            ("base_y", BASE_KV, BASE_FORCE_N),
            ("base_yaw", YAW_KV, YAW_TORQUE_NM),
        ):
            ET.SubElement(act, "velocity", name=joint, joint=joint, kv=_f(kv), forcerange=_f(-limit, limit))

    def _camera(self, parent: ET.Element, cam: Camera) -> None:
        T = cam.extrinsic.matrix()
        R_parent_mj = T[:3, :3] @ R_BODY_OPTICAL @ R_OPTICAL_MJCAM
        w, h = cam.resolution
        k = cam.intrinsics
        # MuJoCo's principal point is an offset from the image centre ((w-1)/2, (h-1)/2 in OpenCV's
        # pixel-centre convention), positive towards smaller u and v (verified by tests).
        ET.SubElement(
            parent,
            "camera",
            name=cam.name,
            pos=_f(*T[:3, 3]),
            quat=_f(*_mat_quat(R_parent_mj)),
            resolution=f"{w} {h}",
            sensorsize=_f(w * 3e-6, h * 3e-6),  # any size works: focal and principal are given in pixels
            focalpixel=_f(k.fx, k.fy),
            principalpixel=_f((w - 1) / 2 - k.cx, (h - 1) / 2 - k.cy),
        )


def _gl_context_class() -> type:
    """The offscreen GL context class for ``MUJOCO_GL`` (default egl), chosen here rather than when
    mujoco was first imported, so the default holds even if another module imported mujoco earlier."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        GLContext = mujoco.GLContext
    return GLContext


class _GLRenderer:
    """One offscreen GL context with two MuJoCo render contexts: a multisampled one for colour
    (anti-aliased like a real camera's pixel integration) and a single-sample one for depth and
    segmentation, whose values are then exact at pixel centres (a multisampled depth buffer resolves to
    one sub-pixel sample, about 0.4 px off centre). Any size up to the model's offscreen buffer renders
    into the lower-left corner of the same buffers, so one instance serves every resolution."""

    def __init__(self, model: mujoco.MjModel) -> None:
        w, h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        self.gl = _gl_context_class()(w, h)
        self.gl.make_current()
        self.ctx_rgb = self._context(model, int(model.vis.quality.offsamples))
        self.ctx_geo = self._context(model, 0)
        extent = model.stat.extent
        self.near = float(np.float32(model.vis.map.znear * extent))
        self.far = float(np.float32(model.vis.map.zfar * extent))

    @staticmethod
    def _context(model: mujoco.MjModel, samples: int) -> mujoco.MjrContext:
        saved = int(model.vis.quality.offsamples)
        model.vis.quality.offsamples = samples  # read once, when the context allocates its buffers
        try:
            ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        finally:
            model.vis.quality.offsamples = saved
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, ctx)
        ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        return ctx

    def rgb(self, scene: mujoco.MjvScene, width: int, height: int) -> np.ndarray:
        """(H, W, 3) uint8 colour image of ``scene``."""
        self.gl.make_current()
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.ctx_rgb)
        mujoco.mjr_render(rect, scene, self.ctx_rgb)
        rgb = np.empty((height, width, 3), np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, self.ctx_rgb)
        return np.flipud(rgb)

    def depth_and_ids(
        self, scene: mujoco.MjvScene, width: int, height: int, geom_lut: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(H, W) float32 z-depth in metres (0: nothing hit) and, if ``geom_lut`` is given, (H, W) int32
        ``geom_lut[geom id]`` per pixel (-1 where no geom was drawn), from one flat-shaded ID pass."""
        self.gl.make_current()
        ctx = self.ctx_geo
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, ctx)
        flags = scene.flags.copy()
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(rect, scene, ctx)
        finally:
            np.copyto(scene.flags, flags)
        raw = np.empty((height, width), np.float32)
        idc = np.empty((height, width, 3), np.uint8) if geom_lut is not None else None
        mujoco.mjr_readPixels(idc, raw, rect, ctx)
        # Reverse-Z buffer (1 at near, 0 at far): invert the projection to metric z-depth as
        # mujoco.Renderer does; 0 means the ray hit nothing.
        n, f = self.near, self.far
        c = 0.5 * (f + n) / (f - n) - 0.5
        d = f * n / (f - n)
        raw64 = raw.astype(np.float64)
        with np.errstate(divide="ignore"):
            depth = np.where(raw64 > 0, d / (raw64 + c), 0.0).astype(np.float32)
        if idc is None:
            return np.flipud(depth), None
        ids = (
            idc[..., 0].astype(np.int64)
            | (idc[..., 1].astype(np.int64) << 8)
            | (idc[..., 2].astype(np.int64) << 16)
        )
        # Colour id k (k >= 1) is scene geom k - 1; 0 is the background.
        lut = np.full(scene.ngeom + 1, -1, np.int32)
        for k in range(scene.ngeom):
            g = scene.geoms[k]
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[g.segid + 1] = geom_lut[g.objid]
        return np.flipud(depth), np.flipud(lut[ids])

    def close(self) -> None:
        with self.gl.as_current():
            self.ctx_rgb.free()
            self.ctx_geo.free()
        self.gl.free()


class SimWorld:
    """A scene with the simulated robot: physics of the base and torso, and the robot's cameras.

    ``start`` is the base pose (x m, y m, yaw rad) in the map frame; default ``scene.robot_start``.
    ``shadows`` turns on shadow casting for all lights (about 10x slower rendering). ``mjcf`` holds
    the generated model text (for debugging).
    """

    def __init__(
        self,
        scene: Scene,
        robot: RobotConfig,
        start: tuple[float, float, float] | None = None,
        shadows: bool = False,
    ) -> None:
        _check_camera_renderable(robot)
        self.scene, self.robot, self.shadows = scene, robot, shadows
        builder = _MjcfBuilder(scene, robot, shadows)
        self.mjcf = builder.build()
        self.model = mujoco.MjModel.from_xml_string(self.mjcf, assets=builder.assets)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._lock = threading.Lock()
        jid = {
            n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ("base_x", "base_y", "base_yaw")
        }
        self._qx, self._qy, self._qyaw = (
            int(m.jnt_qposadr[jid[n]]) for n in ("base_x", "base_y", "base_yaw")
        )
        self._vx, self._vy, self._vyaw = (int(m.jnt_dofadr[jid[n]]) for n in ("base_x", "base_y", "base_yaw"))
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "torso_lift")
        self._qtorso, self._vtorso = int(m.jnt_qposadr[tid]), int(m.jnt_dofadr[tid])
        self._robot_geoms = {
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("base_shell", "upper_body")
        }
        self._cam_ids = {
            c.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c.name) for c in robot.cameras
        }
        # geom id -> index into scene.objects (-1: anything else)
        body_obj = np.full(m.nbody, -1, np.int32)
        for i in range(len(scene.objects)):
            body_obj[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obj{i}")] = i
        self._geom_obj = body_obj[m.geom_bodyid]
        self._time_debt = 0.0
        self._renderer: _GLRenderer | None = None
        self._scenes: dict[str, mujoco.MjvScene] = {}  # one per camera, so a rig snapshot is atomic
        self._gl_thread: int | None = None
        self._vopt = mujoco.MjvOption()  # default geomgroup shows groups 0-2: the robot (3) is hidden
        self._vopt.geomgroup[ROBOT_GROUP] = 0
        self.set_torso_height(robot.torso.min_height_m)
        if start is None:
            s = scene.robot_start
            start = (s.x, s.y, math.radians(s.yaw_deg))
        self.set_base_pose(*start)

    # -- state ----------------------------------------------------------------------------------
    @property
    def camera_names(self) -> list[str]:
        return list(self._cam_ids)

    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    def base_pose(self) -> tuple[float, float, float]:
        """TRUE pose (x m, y m, yaw rad in (-pi, pi]) of ``base_link`` in the map frame (ground truth)."""
        with self._lock:
            q = self.data.qpos
            yaw = math.atan2(math.sin(q[self._qyaw]), math.cos(q[self._qyaw]))
            return float(q[self._qx]), float(q[self._qy]), yaw

    def base_velocity(self) -> tuple[float, float]:
        """TRUE forward speed (m/s, along the heading) and yaw rate (rad/s) of the base."""
        with self._lock:
            q, v = self.data.qpos, self.data.qvel
            yaw = q[self._qyaw]
            fwd = math.cos(yaw) * v[self._vx] + math.sin(yaw) * v[self._vy]
            return float(fwd), float(v[self._vyaw])

    def torso_height(self) -> float:
        with self._lock:
            return float(self.data.qpos[self._qtorso])

    def step(self, dt: float, wheel_velocities: tuple[float, float], torso_height: float) -> None:
        """Advance physics by ``dt`` seconds in substeps of the model timestep.

        wheel_velocities: (left, right) wheel angular velocities in rad/s, positive forward; the base
        follows differential-drive kinematics of them unless contacts stop it. torso_height: target in
        metres, clamped to the joint range (the torso controller already limits its speed).
        """
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a finite, non-negative number of seconds, got {dt}")
        wl, wr = (float(w) for w in wheel_velocities)
        if not (math.isfinite(wl) and math.isfinite(wr) and math.isfinite(torso_height)):
            raise ValueError(f"non-finite command: wheels {wheel_velocities}, torso {torso_height}")
        rw, track = self.robot.base.wheel_radius_m, self.robot.base.track_width_m
        v = rw * (wl + wr) / 2
        omega = rw * (wr - wl) / track
        m, d = self.model, self.data
        with self._lock:
            self._time_debt += dt
            n = int(self._time_debt / TIMESTEP_S + 1e-9)
            self._time_debt -= n * TIMESTEP_S
            self._set_torso_locked(torso_height)
            for _ in range(n):
                yaw = d.qpos[self._qyaw]  # world-frame targets follow the current heading
                d.ctrl[0] = v * math.cos(yaw)
                d.ctrl[1] = v * math.sin(yaw)
                d.ctrl[2] = omega
                mujoco.mj_step(m, d)
            mujoco.mj_forward(m, d)  # positions of cameras and geoms for the new state

    def set_torso_height(self, height: float) -> None:
        """Put the torso at ``height`` metres (clamped to the joint range). For the render tool and tests."""
        with self._lock:
            self._set_torso_locked(height)
            mujoco.mj_forward(self.model, self.data)

    def _set_torso_locked(self, height: float) -> None:
        t = self.robot.torso
        self.data.qpos[self._qtorso] = min(max(float(height), t.min_height_m), t.max_height_m)
        self.data.qvel[self._vtorso] = 0.0

    def set_base_pose(self, x: float, y: float, yaw: float) -> None:
        """Place the base at (x, y, yaw rad) at rest. For the render tool and tests only: the robot
        itself moves through its drives. Raises :class:`PoseInCollision` (and keeps the old pose) if the
        footprint overlaps anything or leaves the room."""
        d = self.data
        with self._lock:
            old = d.qpos.copy()
            d.qpos[self._qx], d.qpos[self._qy], d.qpos[self._qyaw] = x, y, yaw
            d.qvel[:] = 0.0
            mujoco.mj_forward(self.model, d)
            hits = self._base_overlaps_locked()
            if hits:
                d.qpos[:] = old
                mujoco.mj_forward(self.model, d)
                raise PoseInCollision(
                    f"robot pose ({x:.3f}, {y:.3f}, {math.degrees(yaw):.1f} deg) in scene "
                    f"{self.scene.name!r} is not in free space: the base (radius "
                    f"{self.robot.base.footprint_radius_m} m) overlaps {', '.join(hits)}"
                )

    def base_contacts(self) -> list[str]:
        """What the base penetrates now (labels, as :class:`PoseInCollision` names them; empty when it
        touches nothing): evaluation of the driven path, never the robot software's."""
        with self._lock:
            return self._base_overlaps_locked(depth_m=0.0)  # resting contact penetrates ~5e-5 m

    def _base_overlaps_locked(self, depth_m: float = 1e-4) -> list[str]:
        d = self.data
        r = self.robot.base.footprint_radius_m
        W, D = self.scene.room.size_m
        x, y = d.qpos[self._qx], d.qpos[self._qy]
        hits = []
        if not (r <= x <= W - r and r <= y <= D - r):
            hits.append(f"the room boundary (interior 0..{W} x 0..{D} m)")
        for c in d.contact[: d.ncon]:
            if (c.geom1 in self._robot_geoms or c.geom2 in self._robot_geoms) and c.dist < -depth_m:
                other = c.geom2 if c.geom1 in self._robot_geoms else c.geom1
                label = self._geom_label(int(other))
                if label not in hits:
                    hits.append(label)
        return hits

    def _geom_label(self, geom: int) -> str:
        body = (
            mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, int(self.model.geom_bodyid[geom])) or ""
        )
        if body.startswith("furn"):
            return f"furniture {self.scene.furniture[int(body[4:])].name!r}"
        if body.startswith("obj"):
            return f"object {self.scene.objects[int(body[3:])].name!r}"
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"geom {geom}"

    # -- rendering ------------------------------------------------------------------------------
    def render(self, camera: str, width: int, height: int, *, with_seg: bool = True) -> RenderOutput:
        """Render ``camera`` at ``width`` x ``height`` (see :class:`RenderOutput`).

        The image keeps the camera's field of view: at native size / s, K is ``Intrinsics.matrix(1/s)``.
        """
        return self.render_many([(camera, width, height)], with_seg=with_seg)[camera]

    def render_many(
        self, requests: Sequence[tuple[str, int, int]], *, with_seg: bool = True
    ) -> dict[str, RenderOutput]:
        """Render several cameras ``[(name, width, height), ...]`` from one snapshot of the world, so the
        images are synchronized even while another thread steps the physics."""
        names = [cam for cam, _, _ in requests]
        if len(set(names)) != len(names):
            raise ValueError(f"each camera may appear once per render, got {names}")
        for cam, w, h in requests:
            if cam not in self._cam_ids:
                raise KeyError(f"unknown camera {cam!r}; cameras are {self.camera_names}")
            mw, mh = self.model.vis.global_.offwidth, self.model.vis.global_.offheight
            if not (
                isinstance(w, int | np.integer)
                and isinstance(h, int | np.integer)
                and 0 < w <= mw
                and 0 < h <= mh
            ):
                raise ValueError(
                    f"render size {w}x{h} for camera {cam!r} must be positive and at most {mw}x{mh}"
                )
        me = threading.get_ident()
        if self._gl_thread is None:
            self._gl_thread = me
        elif self._gl_thread != me:
            raise RuntimeError(
                "SimWorld.render must run on the thread that first rendered (GL contexts are bound to it)"
            )
        if self._renderer is None:
            self._renderer = _GLRenderer(self.model)
        scenes = {}
        for cam, _, _ in requests:
            if cam not in self._scenes:
                self._scenes[cam] = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + 16)
            scenes[cam] = self._scenes[cam]
        poses: dict[str, np.ndarray] = {}
        with self._lock:
            m, d = self.model, self.data
            stamp = float(d.time)
            torso = float(d.qpos[self._qtorso])
            yaw = d.qpos[self._qyaw]
            base = (
                float(d.qpos[self._qx]),
                float(d.qpos[self._qy]),
                math.atan2(math.sin(yaw), math.cos(yaw)),
            )
            for cam, _, _ in requests:
                mjcam = mujoco.MjvCamera()
                mjcam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                mjcam.fixedcamid = self._cam_ids[cam]
                mujoco.mjv_updateScene(
                    m, d, self._vopt, None, mjcam, mujoco.mjtCatBit.mjCAT_ALL.value, scenes[cam]
                )
                T = np.eye(4)
                cid = self._cam_ids[cam]
                T[:3, :3] = d.cam_xmat[cid].reshape(3, 3) @ R_OPTICAL_MJCAM
                T[:3, 3] = d.cam_xpos[cid]
                poses[cam] = T
        out = {}
        r = self._renderer
        for cam, w, h in requests:
            rgb = r.rgb(scenes[cam], int(w), int(h))
            depth, seg = r.depth_and_ids(scenes[cam], int(w), int(h), self._geom_obj if with_seg else None)
            out[cam] = RenderOutput(cam, rgb, depth, seg, poses[cam], stamp, torso, base)
        return out

    def close(self) -> None:
        """Free the GL contexts (call from the rendering thread)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._scenes.clear()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
