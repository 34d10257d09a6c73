"""Procedural assets: furniture and object shapes built from MuJoCo primitives, and drawn textures.

Interface used by :mod:`sim.world` (the MJCF builder):

- :func:`object_geoms` / :func:`furniture_geoms` turn a scene item into a list of :class:`GeomSpec`
  in the item's *local* frame: origin at the bottom centre of its bounding box, x/y/z along the box
  axes before the item's yaw. Every geom lies inside the box ``[-sx/2, sx/2] x [-sy/2, sy/2] x [0, sz]``.
- :func:`draw_texture` renders an RGB texture image (H, W, 3) uint8 for a :class:`TextureSpec`.

No downloaded assets: everything here is generated from the scene file's parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

GeomType = Literal["box", "cylinder", "sphere", "capsule", "ellipsoid"]


@dataclass(frozen=True)
class TextureSpec:
    """A drawn texture: ``kind`` is a scene ``Texture`` name; ``label`` is printed text (or None).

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
