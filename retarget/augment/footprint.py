"""How much table an upright object covers: a circle about its origin, and its height.

The circle is the smallest one centred on the object's origin that holds every part seen from
above (a mug's handle included), so it does not change with the object's heading and two
objects clear each other when their centres are further apart than the sum of their radii.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import MeshLoadError
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec

CIRCLE_POINTS = 32  # around a cylinder's or a sphere's rim


@dataclass(frozen=True)
class Extent:
    """An upright object's footprint radius about its origin and its top and bottom (object
    frame z, m)."""

    radius_m: float
    bottom_m: float
    top_m: float

    @property
    def height_m(self) -> float:
        return self.top_m - self.bottom_m


def object_extent(obj: ObjectSpec) -> Extent:
    """The footprint of ``obj`` (mesh parts are read from their files)."""
    points = np.concatenate([_part_points(p) for p in obj.parts])
    return Extent(
        radius_m=float(np.max(np.linalg.norm(points[:, :2], axis=1))),
        bottom_m=float(points[:, 2].min()),
        top_m=float(points[:, 2].max()),
    )


def _part_points(part: PartSpec) -> NDArray[np.float64]:
    """Points (object frame) whose convex hull holds the part."""
    angle = np.linspace(0.0, 2 * np.pi, CIRCLE_POINTS, endpoint=False)
    # A polygon with these vertices encloses the circle of radius 1.
    ring = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
    ring /= np.cos(np.pi / CIRCLE_POINTS)
    size = np.asarray(part.size, dtype=np.float64)
    if part.kind == "box":
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
    elif part.kind == "cylinder":
        r, h = size
        local = np.concatenate([ring * r + [0.0, 0.0, z] for z in (-h, h)])
    elif part.kind in ("sphere", "capsule"):
        r, h = size[0], (size[1] if part.kind == "capsule" else 0.0)
        # The sphere's bounding cylinder: a ring at each end, one radius beyond the centres.
        local = np.concatenate([ring * r + [0.0, 0.0, z] for z in (-h - r, h + r)])
    else:
        path = part.collision_mesh or part.mesh
        if path is None:
            raise MeshLoadError(f"a mesh part needs a mesh file, got {part}")
        local = np.asarray(load_mesh(path, part.scale).vertices, dtype=np.float64)
    return part.T_object_part.transform_points(local)
