"""Exact signed distances of points to primitives (box, cylinder, capsule, convex piece).

Numpy, vectorised over points; the compiled kernels in ``fast`` and ``fast_active`` compute
the same quantities (the tests compare them). Sizes follow MuJoCo: box half-extents;
cylinder and capsule (radius, half-length) along the local z axis; a convex piece's row
names its planes in the world's plane table.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from retarget.planner.collision.world import BOX, CAPSULE, CONVEX, CYLINDER


def box_sdf(
    points: NDArray[np.float64], T_world_box: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Signed distance of ``points (N, 3)`` to boxes ``(N, 4, 4)``, ``(N, 3)``, and its gradient."""
    kind = np.full(len(points), BOX)
    return primitive_sdf(points, T_world_box, half, kind)


def primitive_sdf(
    points: NDArray[np.float64],
    T_world: NDArray[np.float64],
    size: NDArray[np.float64],
    kind: NDArray[np.intp],
    planes: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact signed distance of ``points (N, 3)`` to primitives ``(N, 4, 4)``, sizes ``(N, 3)``
    (MuJoCo's: box half-extents; cylinder and capsule (radius, half-length) along local z),
    kinds ``(N,)``, and its gradient (the outward unit normal at the nearest feature)."""
    R, p = T_world[..., :3, :3], T_world[..., :3, 3]
    local = np.einsum("nji,nj->ni", R, points - p)
    sdf = np.empty(len(points))
    grad = np.zeros_like(local)
    m = kind == BOX
    if m.any():
        sdf[m], grad[m] = _box_local(local[m], size[m])
    m = kind == CYLINDER
    if m.any():
        sdf[m], grad[m] = _cylinder_local(local[m], size[m, 0], size[m, 1])
    m = kind == CAPSULE
    if m.any():
        axis = np.zeros_like(local[m])
        axis[:, 2] = np.clip(local[m, 2], -size[m, 1], size[m, 1])
        v = local[m] - axis
        n = np.linalg.norm(v, axis=-1)
        sdf[m] = n - size[m, 0]
        grad[m] = _unit(v, n)
    for i in np.flatnonzero(kind == CONVEX):  # few points per piece: a loop is fine
        assert planes is not None, "convex pieces need the world's planes"
        face = planes[int(size[i, 0]) : int(size[i, 1])]
        gaps = face[:, :3] @ local[i] - face[:, 3]
        j = int(np.argmax(gaps))
        sdf[i], grad[i] = gaps[j], face[j, :3]
    return sdf, np.einsum("nij,nj->ni", R, grad)


def _unit(v: NDArray[np.float64], n: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v / n`` row-wise, with +x where the norm vanishes."""
    out = v / np.maximum(n, 1e-12)[:, None]
    out[n < 1e-12] = (1.0, 0.0, 0.0)
    return out


def _box_local(
    local: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.linalg.norm(outside, axis=-1)
    sdf = out_norm + np.minimum(q.max(axis=-1), 0.0)
    sign = np.where(local >= 0, 1.0, -1.0)
    grad_out = outside / np.maximum(out_norm, 1e-12)[:, None]
    grad_in = np.zeros_like(local)
    np.put_along_axis(grad_in, np.argmax(q, axis=-1)[:, None], 1.0, axis=-1)
    return sdf, np.where((out_norm > 0)[:, None], grad_out, grad_in) * sign


def _cylinder_local(
    local: NDArray[np.float64], r: NDArray[np.float64], h: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    rho = np.hypot(local[:, 0], local[:, 1])
    radial = np.zeros_like(local)
    radial[:, :2] = local[:, :2]
    radial = _unit(radial, rho)
    axial = np.zeros_like(local)
    axial[:, 2] = np.where(local[:, 2] >= 0, 1.0, -1.0)
    dr, dz = rho - r, np.abs(local[:, 2]) - h
    o_r, o_z = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
    out = np.hypot(o_r, o_z)
    sdf = np.where(out > 0, out, np.maximum(dr, dz))
    grad_out = (o_r[:, None] * radial + o_z[:, None] * axial) / np.maximum(out, 1e-12)[:, None]
    grad_in = np.where((dr > dz)[:, None], radial, axial)
    return sdf, np.where((out > 0)[:, None], grad_out, grad_in)
