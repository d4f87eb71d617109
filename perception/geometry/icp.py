"""Point-to-plane ICP of observed points against an object model (numpy + scipy cKDTree).

The model is fixed: surface samples with normals in the object frame and a k-d tree over
them, built once per object. Each iteration maps the observed (world-frame) points into the
object frame with the current estimate of ``T_object_world``, pairs each with its nearest
model point, and solves the linearised point-to-plane least squares for a small twist.
Observed points, not model points, are paired, because a depth view sees one side of the
object: every observed point should lie on the model, but most model points are unseen.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

Dofs = Literal["full", "upright", "resting", "sliding"]
CONVERGED = 2e-5  # a step this small (m, rad) ends the iterations: 20 um, 4 arc seconds
_DOF_COLUMNS: dict[str, list[int]] = {
    "full": [0, 1, 2, 3, 4, 5],  # (omega, v) in the object frame
    "upright": [2, 3, 4, 5],
    "resting": [2, 3, 4],
    "sliding": [3, 4],
}


@dataclass(frozen=True)
class ObjectModel:
    """Surface samples of an object mesh in its own frame."""

    points: NDArray[np.float64]  # (M, 3)
    normals: NDArray[np.float64]  # (M, 3) outward, unit
    tree: cKDTree
    z_min_m: float  # lowest point of the mesh along its z axis

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, samples: int, seed: int = 0) -> ObjectModel:
        points, faces = trimesh.sample.sample_surface_even(mesh, samples, seed=seed)
        if len(points) < samples // 2:
            points, faces = trimesh.sample.sample_surface(mesh, samples, seed=seed)
        normals = np.asarray(mesh.face_normals[faces], dtype=np.float64)
        pts = np.asarray(points, dtype=np.float64)
        return cls(pts, normals, cKDTree(pts), float(mesh.bounds[0, 2]))


@dataclass(frozen=True)
class IcpResult:
    T_world_object: NDArray[np.float64]  # (4, 4)
    fitness: float  # fraction of observed points within the correspondence distance
    residual_m: float  # RMS point-to-plane distance of those inliers
    inliers: int


def _apply(T: NDArray[Any], pts: NDArray[Any]) -> NDArray[np.float64]:
    return np.asarray(pts @ T[:3, :3].T + T[:3, 3])


def score(
    model: ObjectModel,
    observed: NDArray[np.float64],
    T_world_object: NDArray[np.float64],
    max_dist_m: float,
) -> IcpResult:
    """Fitness and residual of ``T_world_object`` without moving it."""
    p = _apply(np.linalg.inv(T_world_object), observed)
    dist, idx = model.tree.query(p, distance_upper_bound=max_dist_m)
    ok = np.isfinite(dist)
    if not ok.any():
        return IcpResult(T_world_object, 0.0, float("inf"), 0)
    r = np.einsum("ij,ij->i", p[ok] - model.points[idx[ok]], model.normals[idx[ok]])
    return IcpResult(T_world_object, float(ok.mean()), float(np.sqrt(np.mean(r**2))), int(ok.sum()))


def truncated_cost(
    model: ObjectModel,
    observed: NDArray[np.float64],
    T_world_object: NDArray[np.float64],
    max_dist_m: float,
) -> float:
    """Mean of ``min(d, max_dist_m)^2 / max_dist_m^2`` over the observed points (0 is best).

    ``d`` is each point's distance to its nearest model point. One number that weighs
    outliers (cost 1 each) against the inliers' spread, unlike ``(fitness, residual)``, whose
    fitness saturates at 1 for every hypothesis once the correspondence distance is wide.
    """
    p = _apply(np.linalg.inv(T_world_object), observed)
    dist, _ = model.tree.query(p, distance_upper_bound=max_dist_m)
    return float(np.mean(np.minimum(dist, max_dist_m) ** 2) / max_dist_m**2)


def icp(
    model: ObjectModel,
    observed: NDArray[np.float64],
    T_world_object: NDArray[np.float64],
    iterations: int,
    max_dist_m: float,
    dofs: Dofs = "full",
    rotation_prior_m2: float = 0.0,
) -> IcpResult:
    """Refine ``T_world_object`` so that ``observed`` (N, 3) lies on the model surface.

    ``dofs``: ``full`` (6-DoF), ``upright`` (yaw and translation: the object stays standing)
    or ``resting`` (yaw and the horizontal translation: the object stays standing on the
    table at its height; the start must be upright) or ``sliding`` (the horizontal
    translation only). ``rotation_prior_m2`` adds
    ``rotation_prior_m2 * |theta|^2`` (``theta`` the rotation away from the start) to the sum
    of squared residuals: ``(point_sigma / rotation_sigma)^2``, so a rotation the points do
    not observe (the yaw of a round body whose handle is hidden)
    stays where it was instead of wandering with the noise.
    """
    T_ow = np.linalg.inv(T_world_object)  # observed (world) -> object frame
    R_start = T_ow[:3, :3].copy()
    cols = _DOF_COLUMNS[dofs]
    for i in range(iterations):
        p = _apply(T_ow, observed)
        dist, idx = model.tree.query(p, distance_upper_bound=max_dist_m)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            break
        p, m, n = p[ok], model.points[idx[ok]], model.normals[idx[ok]]
        r = np.einsum("ij,ij->i", p - m, n)
        scale = max(1.5 * np.median(np.abs(r)), 1e-4)
        w = 1.0 / np.maximum(1.0, np.abs(r) / scale)  # Huber weights
        A = np.hstack([np.cross(p, n), n])[:, cols]  # d r / d (omega, v)
        H = (A * w[:, None]).T @ A + 1e-9 * np.eye(len(cols))
        g = (A * w[:, None]).T @ r
        if rotation_prior_m2 > 0.0:
            theta = Rotation.from_matrix(T_ow[:3, :3] @ R_start.T).as_rotvec()
            lam = rotation_prior_m2
            rot = [k for k, c in enumerate(cols) if c < 3]
            H[rot, rot] += lam
            g[rot] += lam * theta[[cols[k] for k in rot]]
        x = np.zeros(6)
        x[cols] = np.linalg.solve(H, -g)
        dT = np.eye(4)
        dT[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        dT[:3, 3] = x[3:]
        T_ow = dT @ T_ow
        if np.linalg.norm(x) < CONVERGED and i > 2:
            break
    return score(model, observed, np.linalg.inv(T_ow), max_dist_m)
