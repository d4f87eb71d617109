"""An object's solid geometry for grasp sampling: its triangle surface, inside tests, ray casts.

The task objects are unions of overlapping primitives (a mug is 16 box staves, a disc and a
handle), and a scanned object's collision mesh is often a union of overlapping convex pieces,
so the concatenated part meshes have faces inside the solid. ``ObjectGeometry`` keeps every
part's own inside test (exact for primitives; a voxel occupancy grid, and an exact test by
signed crossings, for mesh parts) and tells a point on the union's outer surface from an
internal one: a point is outside the union when, nudged a little along its outward normal,
it lies in no other primitive and in no mesh part. No boolean-union engine is needed (none is
installed), and ray casts are done in numpy on uniform grids (``raycast.py``), so they cost
about the triangles near each ray, not rays x faces.

Everything is in the object frame (``ObjectSpec``'s), metres.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.errors import MeshLoadError
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from retarget.grasps.raycast import ColumnIndex, TriangleGrid

CYLINDER_SECTIONS = 64
SPHERE_SUBDIVISIONS = 3
MESH_VOXEL_PITCH_M = 0.002
UNION_VOXEL_PITCH_M = 0.0015
# Vertical lines are shifted off round coordinates, so that none runs along a mesh edge.
_COLUMN_SHIFT = np.array([1.37e-6, 2.71e-6, 0.0])


@dataclass(frozen=True)
class _Occupancy:
    """A boolean voxel grid in a part's (or the object's) frame."""

    origin: NDArray[np.float64]  # (3,) the centre of voxel (0, 0, 0)
    pitch_m: float
    filled: NDArray[np.bool_]  # (nx, ny, nz)

    def contains(self, points_part: NDArray[np.floating]) -> NDArray[np.bool_]:
        # The outermost voxel layer is empty (the grids pad the bounds by more than a pitch),
        # so clamping outside points onto it answers False for them.
        shape = np.array(self.filled.shape)
        idx = ((points_part - self.origin) * (1.0 / self.pitch_m) + 0.5).astype(np.intp)
        np.clip(idx, 0, shape - 1, out=idx)
        flat = (idx[..., 0] * shape[1] + idx[..., 1]) * shape[2] + idx[..., 2]
        return np.asarray(self.filled.ravel()[flat])


class _MeshSolid:
    """A mesh part's solid, in the part frame, told by signed crossings of vertical lines.

    Going up a vertical line, a face whose outward normal points down is a way in and one
    pointing up a way out; a point is inside when more ways in than out lie below it. For a
    closed mesh that is the crossing parity; for a scan made of overlapping closed pieces (a
    convex decomposition) it is their union, where parity would hollow the overlaps out.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        self.bounds = np.asarray(mesh.bounds)
        self.index = ColumnIndex(mesh.triangles)
        orientation = 1.0 if float(mesh.volume) >= 0.0 else -1.0  # an inside-out file
        self.way_in = -orientation * np.sign(np.asarray(mesh.face_normals)[:, 2])

    def contains(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Exact inside test for points ``(..., 3)``."""
        flat = points.reshape(-1, 3)
        query, face, z = self.index.crossings(flat[:, :2] + _COLUMN_SHIFT[:2])
        below = z < flat[query, 2]
        depth = np.bincount(query[below], self.way_in[face[below]], minlength=len(flat))
        return np.asarray(depth > 0.5).reshape(points.shape[:-1])

    def occupancy(self, pitch_m: float) -> _Occupancy:
        """The solid on a grid of voxel centres padded by a pitch all round."""
        lo = self.bounds[0] - pitch_m + _COLUMN_SHIFT
        hi = self.bounds[1] + pitch_m
        n = np.ceil((hi - lo) / pitch_m).astype(int) + 1
        xs, ys, zs = (lo[i] + pitch_m * np.arange(n[i]) for i in range(3))
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        column, face, z = self.index.crossings(np.column_stack([gx.ravel(), gy.ravel()]))
        # Each crossing counts for the voxel centres above it: add it at the first of them
        # and sum up each column.
        first = np.searchsorted(zs, z, side="right")
        depth = np.zeros((gx.size, n[2] + 1))
        np.add.at(depth, (column, first), self.way_in[face])
        filled = np.cumsum(depth[:, :-1], axis=1) > 0.5
        return _Occupancy(origin=lo, pitch_m=pitch_m, filled=filled.reshape(n[0], n[1], n[2]))


def _part_mesh(part: PartSpec, where: str) -> trimesh.Trimesh:
    if part.kind == "box":
        return trimesh.creation.box(extents=2.0 * np.asarray(part.size))
    if part.kind == "cylinder":
        r, h = part.size
        return trimesh.creation.cylinder(radius=r, height=2.0 * h, sections=CYLINDER_SECTIONS)
    if part.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=part.size[0])
    if part.kind == "capsule":
        r, h = part.size
        return trimesh.creation.capsule(height=2.0 * h, radius=r)
    path = part.collision_mesh or part.mesh
    if path is None:
        raise MeshLoadError(f"{where}: a mesh part needs a mesh file, got none")
    try:
        return load_mesh(path, part.scale)
    except MeshLoadError as exc:
        raise MeshLoadError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class ObjectGeometry:
    """The object's surface and solid, in its frame.

    ``mesh`` concatenates every part's triangles; ``face_part`` ``(F,)`` names each face's
    part. ``contains`` and ``on_outer_surface`` answer for the union of the parts.
    """

    name: str
    parts: tuple[PartSpec, ...]
    mesh: trimesh.Trimesh
    face_part: NDArray[np.int64]
    T_part_object: NDArray[np.float64]  # (P, 4, 4)
    occupancy: tuple[_Occupancy | None, ...]
    solids: tuple[_MeshSolid | None, ...]

    def _part_contains(
        self, i: int, points: NDArray[np.float64], margin_m: float
    ) -> NDArray[np.bool_]:
        T = self.T_part_object[i]
        q = points @ T[:3, :3].T + T[:3, 3]
        part = self.parts[i]
        size = np.asarray(part.size)
        if part.kind == "box":
            return np.asarray(np.all(np.abs(q) < size - margin_m, axis=-1))
        if part.kind == "cylinder":
            radial = np.hypot(q[..., 0], q[..., 1])
            return np.asarray(
                (radial < size[0] - margin_m) & (np.abs(q[..., 2]) < size[1] - margin_m)
            )
        if part.kind == "sphere":
            return np.asarray(np.linalg.norm(q, axis=-1) < size[0] - margin_m)
        if part.kind == "capsule":
            z = np.clip(q[..., 2], -size[1], size[1])
            d = np.linalg.norm(q - np.stack([0 * z, 0 * z, z], axis=-1), axis=-1)
            return np.asarray(d < size[0] - margin_m)
        occupancy = self.occupancy[i]
        if occupancy is None:
            raise MeshLoadError(f"object {self.name!r} part {i}: no occupancy grid")
        return occupancy.contains(q)

    def contains(
        self,
        points: NDArray[np.float64],
        margin_m: float = 0.0,
        exclude_part: NDArray[np.int64] | None = None,
    ) -> NDArray[np.bool_]:
        """Whether points ``(..., 3)`` lie inside the union, deeper than ``margin_m``.

        ``exclude_part`` (same leading shape) skips one part per point (-1: none).
        """
        inside = np.zeros(points.shape[:-1], dtype=bool)
        for i in range(len(self.parts)):
            hit = self._part_contains(i, points, margin_m)
            if exclude_part is not None:
                hit &= exclude_part != i
            inside |= hit
        return inside

    @functools.cached_property
    def union_occupancy(self) -> _Occupancy:
        """The union's inside test on a grid of ``UNION_VOXEL_PITCH_M`` (a point is looked up
        at its nearest voxel centre, so it errs by up to 0.87 pitch): fast for many points."""
        pitch = UNION_VOXEL_PITCH_M
        lo, hi = self.mesh.bounds[0] - pitch, self.mesh.bounds[1] + pitch
        n = np.ceil((hi - lo) / pitch).astype(int) + 1
        axes = [lo[i] + pitch * np.arange(n[i]) for i in range(3)]
        centers = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        return _Occupancy(origin=lo, pitch_m=pitch, filled=self.contains(centers))

    def on_outer_surface(
        self,
        points: NDArray[np.float64],
        normals: NDArray[np.float64],
        part: NDArray[np.int64],
        nudge_m: float,
    ) -> NDArray[np.bool_]:
        """Surface points of ``part`` that are on the union's outside: nudged out along their
        normals, in no other primitive part and in no mesh part (its own included, since a
        mesh may hold overlapping pieces)."""
        nudged = points + nudge_m * normals
        buried = np.zeros(points.shape[:-1], dtype=bool)
        for i, solid in enumerate(self.solids):
            if solid is None:
                buried |= self._part_contains(i, nudged, 0.0) & (part != i)
            else:
                T = self.T_part_object[i]
                buried |= solid.contains(nudged @ T[:3, :3].T + T[:3, 3])
        return ~buried

    @functools.cached_property
    def _grid(self) -> TriangleGrid:
        return TriangleGrid(self.mesh.triangles)

    def ray_hits(
        self, origins: NDArray[np.float64], directions: NDArray[np.float64], max_distance_m: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Every crossing of ``mesh`` by the rays (see ``raycast.TriangleGrid.ray_hits``)."""
        return self._grid.ray_hits(origins, directions, max_distance_m)

    def sample_outer_surface(
        self, count: int, nudge_m: float, seed: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
        """About ``count`` area-uniform samples ``(N, 3)``, their outward normals and faces,
        keeping only those on the outer surface (so N is usually below ``count``)."""
        points, faces = trimesh.sample.sample_surface(self.mesh, count, seed=seed)
        faces = np.asarray(faces, dtype=np.int64)
        normals = np.asarray(self.mesh.face_normals[faces])
        keep = self.on_outer_surface(points, normals, self.face_part[faces], nudge_m)
        return np.asarray(points[keep]), normals[keep], faces[keep]


def object_geometry(obj: ObjectSpec) -> ObjectGeometry:
    """Build ``ObjectGeometry`` for ``obj``; raises ``MeshLoadError`` for a bad mesh part."""
    meshes, face_part, transforms = [], [], []
    occupancy: list[_Occupancy | None] = []
    solids: list[_MeshSolid | None] = []
    for i, part in enumerate(obj.parts):
        where = f"object {obj.name!r} part {i} ({part.kind})"
        local = _part_mesh(part, where)
        if len(local.faces) == 0:
            raise MeshLoadError(f"{where}: the mesh has no faces")
        T_object_part = part.T_object_part.as_matrix()
        solid = _MeshSolid(local) if part.kind == "mesh" else None
        solids.append(solid)
        occupancy.append(solid.occupancy(MESH_VOXEL_PITCH_M) if solid is not None else None)
        meshes.append(local.copy().apply_transform(T_object_part))
        face_part.append(np.full(len(local.faces), i, dtype=np.int64))
        transforms.append(np.linalg.inv(T_object_part))
    mesh = trimesh.util.concatenate(meshes)
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshLoadError(f"object {obj.name!r}: its parts did not give one triangle mesh")
    return ObjectGeometry(
        name=obj.name,
        parts=obj.parts,
        mesh=mesh,
        face_part=np.concatenate(face_part),
        T_part_object=np.stack(transforms),
        occupancy=tuple(occupancy),
        solids=tuple(solids),
    )
