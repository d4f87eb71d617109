"""Where a carried object comes to rest: the height at which it sits on what is under it.

Every object is its convex hull (from the compiled geoms). A vertical line through a convex
hull with face planes ``n . x <= d`` meets it in one interval, whose top is the lowest of the
upward-facing planes at that point; a cup's hull is closed over its opening, so a cup stacked
on another rests on its rim. The table top is the floor of it all.
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.pose import Pose

BOTTOM_BAND_M = 0.005  # the carried object's vertices this close to its lowest point touch down


def top_under(hull: trimesh.Trimesh, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The top of a convex hull (world frame) above points ``xy (N, 2)``; -inf off the hull."""
    n = hull.face_normals
    d = np.einsum("ij,ij->i", n, hull.triangles[:, 0])
    lateral = xy @ n[:, :2].T  # (N, F)
    up, down, side = n[:, 2] > 1e-9, n[:, 2] < -1e-9, np.abs(n[:, 2]) <= 1e-9
    z_hi = ((d[up] - lateral[:, up]) / n[up, 2]).min(axis=1)
    z_lo = ((d[down] - lateral[:, down]) / n[down, 2]).max(axis=1) if down.any() else -np.inf
    inside = np.all(lateral[:, side] <= d[side] + 1e-9, axis=1) & (z_lo <= z_hi + 1e-9)
    return np.where(inside, z_hi, -np.inf)


def resting_pose(
    held_hull_local: trimesh.Trimesh,
    T_world_object: Pose,
    supports_world: list[trimesh.Trimesh],
    floor_z: float,
    drop_m: float = 0.0,
) -> Pose:
    """``T_world_object`` moved vertically so the object sits ``drop_m`` above its support."""
    v = T_world_object.transform_points(held_hull_local.vertices)
    rim = v[v[:, 2] <= v[:, 2].min() + BOTTOM_BAND_M]
    # The bottom face's interior too: a wide base rests on a narrower support's rim.
    center = rim.mean(axis=0)
    fractions = np.linspace(0.0, 1.0, 5)[:, None, None]
    bottom = (center + fractions * (rim - center)).reshape(-1, 3)
    tops = np.full(len(bottom), floor_z)
    for hull in supports_world:
        tops = np.maximum(tops, top_under(hull, bottom[:, :2]))
    shift = float((tops - bottom[:, 2]).max()) + drop_m
    return Pose(T_world_object.position + [0.0, 0.0, shift], T_world_object.quat_wxyz)


def hull_in_world(hull_local: trimesh.Trimesh, T_world_object: Pose) -> trimesh.Trimesh:
    return trimesh.Trimesh(
        T_world_object.transform_points(hull_local.vertices), hull_local.faces, process=False
    )
