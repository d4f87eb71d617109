"""Antipodal contact pairs on an object's outer surface, and TCP frames around each pair.

A sample ``p1`` with outward normal ``n1`` casts a ray along ``-n1``. Every place where the
ray leaves the solid (a crossing of the outer surface whose normal ``n2`` faces along the
ray) at a distance inside the gripper's width range is a candidate second contact; the pair
is antipodal when ``n2`` lies within the friction cone around the ray, ``angle(n2, -n1) <=
atan(mu)``. The ray leaves the solid more than once through a hollow part (a mug's wall, then
its far wall), which gives both the wall pinch and the whole-body grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from retarget.grasps.mesh import ObjectGeometry


@dataclass(frozen=True)
class ContactPairs:
    """``K`` antipodal pairs in the object frame: contacts ``p1``/``p2`` ``(K, 3)``, outward
    normals ``n1``/``n2`` ``(K, 3)`` and widths ``|p2 - p1|`` ``(K,)``."""

    p1: NDArray[np.float64]
    n1: NDArray[np.float64]
    p2: NDArray[np.float64]
    n2: NDArray[np.float64]
    width_m: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.width_m)


def antipodal_pairs(
    geometry: ObjectGeometry,
    num_samples: int,
    friction_coefficient: float,
    min_width_m: float,
    max_width_m: float,
    nudge_m: float,
    seed: int,
) -> ContactPairs:
    """Sample the outer surface and keep the antipodal pairs within ``[min, max]`` width."""
    p1, n1, _ = geometry.sample_outer_surface(num_samples, nudge_m, seed)
    d = -n1
    ray, face, t = geometry.ray_hits(p1, d, max_width_m)
    n2 = np.asarray(geometry.mesh.face_normals[face])
    cos_cone = 1.0 / np.sqrt(1.0 + friction_coefficient**2)
    leaving = np.sum(n2 * d[ray], axis=-1) >= cos_cone
    keep = leaving & (t >= min_width_m)
    ray, face, t, n2 = ray[keep], face[keep], t[keep], n2[keep]
    p2 = p1[ray] + t[:, None] * d[ray]
    outer = geometry.on_outer_surface(p2, n2, geometry.face_part[face], nudge_m)
    ray, t, p2, n2 = ray[outer], t[outer], p2[outer], n2[outer]
    return ContactPairs(p1=p1[ray], n1=n1[ray], p2=p2, n2=n2, width_m=t)


def tcp_frames(
    pairs: ContactPairs, num_approaches: int, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """TCP frames ``(K * A, 4, 4)`` in the object frame and the pair index of each.

    The origin is the pairs' midpoint and y runs from ``p1`` to ``p2`` (the closing axis);
    the approach z turns about y through ``A`` evenly spaced angles from a random phase.
    """
    y = (pairs.p2 - pairs.p1) / pairs.width_m[:, None]
    helper = np.where(np.abs(y[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    z0 = np.cross(y, helper)
    z0 /= np.linalg.norm(z0, axis=-1, keepdims=True)
    x0 = np.cross(y, z0)
    phase = rng.uniform(0.0, 2 * np.pi, size=len(pairs))
    angles = phase[:, None] + 2 * np.pi * np.arange(num_approaches)[None] / num_approaches
    c, s = np.cos(angles)[..., None], np.sin(angles)[..., None]  # (K, A, 1)
    z = c * z0[:, None] + s * x0[:, None]
    x = np.cross(y[:, None], z)
    T = np.zeros((len(pairs), num_approaches, 4, 4))
    T[..., :3, 0], T[..., :3, 2], T[..., 3, 3] = x, z, 1.0
    T[..., :3, 1] = y[:, None]
    T[..., :3, 3] = (0.5 * (pairs.p1 + pairs.p2))[:, None]
    pair_index = np.repeat(np.arange(len(pairs)), num_approaches)
    return T.reshape(-1, 4, 4), pair_index
