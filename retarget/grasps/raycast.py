"""Ray casts against triangle meshes, pruned by uniform grids (numpy only, no rtree or embree).

A ray is tested exactly (Moller-Trumbore) against only the triangles that share a grid cell
with it, so a cast costs about the number of triangles near each ray instead of rays x faces:

- ``TriangleGrid`` bins each triangle into the cells of a 3D grid that its bounding box
  overlaps, and walks a ray through the cells it passes (for any direction);
- ``ColumnIndex`` bins the triangles by their xy bounding boxes, and answers vertical rays
  (the voxel fill and the exact inside test of ``mesh.py``).

Both give the same crossings as testing every face. Lengths in the mesh's units (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

_MAX_CELLS_PER_AXIS = 256
# Cell edge over the median triangle's bounding-box edge: smaller cells hold fewer
# triangles per query but each triangle in more cells. Columns are queried densely (every
# voxel column), rays sparsely. Measured on the YCB scans and their convex decompositions.
_CELL_PER_TRIANGLE_2D = 0.5
_CELL_PER_TRIANGLE_3D = 1.0


def moller_trumbore(
    triangles: NDArray[np.float64],
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    max_distance_m: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """For paired triangles ``(P, 3, 3)`` and rays ``(P, 3)``: whether each ray crosses its
    triangle with ``0 < t <= max_distance_m``, and ``t``."""
    v0 = triangles[:, 0]
    e1, e2 = triangles[:, 1] - v0, triangles[:, 2] - v0
    pvec = np.cross(directions, e2)
    det = np.sum(e1 * pvec, axis=-1)
    parallel = np.abs(det) < 1e-15
    inv = 1.0 / np.where(parallel, 1.0, det)
    tvec = origins - v0
    u = np.sum(tvec * pvec, axis=-1) * inv
    qvec = np.cross(tvec, e1)
    v = np.sum(directions * qvec, axis=-1) * inv
    t = np.sum(e2 * qvec, axis=-1) * inv
    hit = ~parallel & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t <= max_distance_m)
    return hit, t


@dataclass(frozen=True)
class _Bins:
    """Triangles binned into the cells of a regular grid (any dimension), in CSR form."""

    lo: NDArray[np.float64]  # (D,) the grid's lower corner
    cell_m: float
    shape: NDArray[np.int64]  # (D,) cells per axis
    start: NDArray[np.int64]  # (cells + 1,) row pointers into ``face``
    face: NDArray[np.int64]  # triangle indices, grouped by cell

    @classmethod
    def build(cls, triangles: NDArray[np.float64], dims: int, cell_per_triangle: float) -> _Bins:
        box_lo, box_hi = triangles[..., :dims].min(axis=1), triangles[..., :dims].max(axis=1)
        lo, hi = box_lo.min(axis=0), box_hi.max(axis=0)
        extent = float(np.max(hi - lo))
        typical = float(np.median(np.max(box_hi - box_lo, axis=1)))
        # Widen each box a little, so that rounding never drops a crossing on a cell border.
        pad = 1e-9 * max(1.0, extent)
        box_lo, box_hi = box_lo - pad, box_hi + pad
        cell = max(cell_per_triangle * typical, extent / _MAX_CELLS_PER_AXIS, 1e-9)
        shape = np.maximum(1, np.ceil((hi - lo) / cell).astype(np.int64))
        first = np.clip(((box_lo - lo) / cell).astype(np.int64), 0, shape - 1)
        last = np.clip(((box_hi - lo) / cell).astype(np.int64), 0, shape - 1)
        span = last - first + 1  # (F, D) cells per axis of each triangle's box
        count = np.prod(span, axis=1)
        face = np.repeat(np.arange(len(triangles)), count)
        k = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
        flat = np.zeros(len(face), dtype=np.int64)
        for axis in range(dims):  # unravel k over each triangle's own span, row-major
            inner = np.prod(span[:, axis + 1 :], axis=1)[face]
            offset = (k // inner) % span[face, axis]
            flat = flat * shape[axis] + first[face, axis] + offset
        order = np.argsort(flat, kind="stable")
        start = np.searchsorted(flat[order], np.arange(int(np.prod(shape)) + 1))
        return cls(lo=lo, cell_m=cell, shape=shape, start=start, face=face[order])

    def flat_cell(self, points: NDArray[np.float64]) -> NDArray[np.int64]:
        idx = np.clip(((points - self.lo) / self.cell_m).astype(np.int64), 0, self.shape - 1)
        return np.ravel_multi_index(tuple(idx.T), tuple(self.shape))

    def expand(self, key: NDArray[np.int64], cell: NDArray[np.int64]
               ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:  # fmt: skip
        """Every (key, triangle) pair for (key, cell) pairs."""
        count = self.start[cell + 1] - self.start[cell]
        first = np.repeat(self.start[cell] - (np.cumsum(count) - count), count)
        return np.repeat(key, count), self.face[first + np.arange(int(count.sum()))]


class TriangleGrid:
    """A 3D grid over a mesh's triangles ``(F, 3, 3)`` for rays in any direction."""

    def __init__(self, triangles: NDArray[np.float64]) -> None:
        self.triangles = np.asarray(triangles, dtype=np.float64)
        self._bins = _Bins.build(self.triangles, 3, _CELL_PER_TRIANGLE_3D)

    def ray_hits(
        self, origins: NDArray[np.float64], directions: NDArray[np.float64], max_distance_m: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Every crossing with ``0 < t <= max_distance_m`` of rays ``(R, 3)`` (unit
        directions): ray index, face index and distance, ordered by ray then face."""
        bins = self._bins
        t0, t1 = _slab_interval(origins, directions, bins.lo, bins.lo + bins.cell_m * bins.shape)
        t0, t1 = np.maximum(t0, 0.0), np.minimum(t1, max_distance_m)
        ray = np.flatnonzero(t1 >= t0)
        # Points half a cell apart: the stretch between two neighbours lies in the box of
        # their cells (at most 2 per axis), which holds every cell the stretch touches.
        step = 0.5 * bins.cell_m
        n = np.maximum(2, np.ceil((t1[ray] - t0[ray]) / step).astype(np.int64) + 1)
        r = np.repeat(ray, n)
        j = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        t = np.minimum(t0[r] + j * step, t1[r])
        idx = np.clip(((origins[r] + t[:, None] * directions[r] - bins.lo) / bins.cell_m)
                      .astype(np.int64), 0, bins.shape - 1)  # fmt: skip
        nxt = np.flatnonzero(j[1:] > 0) + 1  # each point but a ray's first, with its previous
        a, b = np.minimum(idx[nxt - 1], idx[nxt]), np.maximum(idx[nxt - 1], idx[nxt])
        corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
        cells = a[:, None] + corners[None] * (b - a)[:, None]  # (pieces, 8, 3)
        flat = np.ravel_multi_index(tuple(cells.reshape(-1, 3).T), tuple(bins.shape))
        ncell = int(np.prod(bins.shape))
        pairs = np.unique(np.repeat(r[nxt], 8) * ncell + flat)
        rays, faces = bins.expand(pairs // ncell, pairs % ncell)
        nface = len(self.triangles)
        pair = np.unique(rays * nface + faces)
        rays, faces = pair // nface, pair % nface
        hit, dist = moller_trumbore(
            self.triangles[faces], origins[rays], directions[rays], max_distance_m
        )
        return rays[hit], faces[hit], dist[hit]


def _slab_interval(
    origins: NDArray[np.float64], directions: NDArray[np.float64],
    lo: NDArray[np.float64], hi: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """The parameter interval ``[t0, t1]`` of each ray inside the box (empty: t0 > t1)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / directions
        a, b = (lo - origins) * inv, (hi - origins) * inv
    flat = directions == 0
    near, far = np.minimum(a, b), np.maximum(a, b)
    # A ray parallel to a slab lies inside it or never enters the box.
    outside = flat & ((origins < lo) | (origins > hi))
    near = np.where(flat, np.where(outside, np.inf, -np.inf), near)
    far = np.where(flat, np.where(outside, -np.inf, np.inf), far)
    return near.max(axis=1), far.min(axis=1)


class ColumnIndex:
    """The triangles ``(F, 3, 3)`` binned by their xy boxes, for vertical (+z) rays."""

    def __init__(self, triangles: NDArray[np.float64]) -> None:
        self.triangles = np.asarray(triangles, dtype=np.float64)
        self._bins = _Bins.build(self.triangles, 2, _CELL_PER_TRIANGLE_2D)
        self.z_below = float(self.triangles[..., 2].min()) - 1.0
        self._height = float(self.triangles[..., 2].max()) - self.z_below + 1.0

    def crossings(
        self, xy: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Where the vertical lines through ``xy`` ``(Q, 2)`` cross the mesh: query index,
        face index and z of each crossing, ordered by query then face."""
        query, face = self._bins.expand(np.arange(len(xy)), self._bins.flat_cell(xy))
        origins = np.column_stack([xy[query], np.full(len(query), self.z_below)])
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), origins.shape)
        hit, t = moller_trumbore(self.triangles[face], origins, up, self._height)
        return query[hit], face[hit], self.z_below + t[hit]


def ray_hits(
    triangles: NDArray[np.float64],
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    max_distance_m: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Every ray-triangle crossing with ``0 < t <= max_distance_m`` (see ``TriangleGrid``).

    ``triangles`` ``(F, 3, 3)``, ``origins`` and unit ``directions`` ``(R, 3)``. Returns the
    ray index, face index and distance of each crossing, ordered by ray then face.
    """
    return TriangleGrid(triangles).ray_hits(origins, directions, max_distance_m)
