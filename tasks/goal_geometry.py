"""Geometry for the demo-goal task: an object's symmetry about its up axis, heading errors,
and the plain-language description of what a demonstration did."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.errors import MeshLoadError
from demobridge_env.pose import Pose
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from tasks.demo_goal_types import ObjectGoal

SECTORS = 12  # angular sectors about the up axis
SLABS = 6  # height slabs
SYMMETRY_TOLERANCE_M = 0.005  # a slab's outline may vary this much round the axis ...
SYMMETRY_TOLERANCE_RATIO = 0.12  # ... or this fraction of its radius


def _part_points(part: PartSpec) -> NDArray[np.float64]:
    if part.kind == "box":
        mesh = trimesh.creation.box(extents=2.0 * np.asarray(part.size))
    elif part.kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=part.size[0], height=2 * part.size[1], sections=48)
    elif part.kind == "capsule":
        mesh = trimesh.creation.capsule(height=2 * part.size[1], radius=part.size[0])
    elif part.kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=part.size[0])
    else:
        path = part.collision_mesh or part.mesh
        if path is None:
            raise MeshLoadError("a mesh part needs a mesh file")
        mesh = load_mesh(path, part.scale)
    points = np.asarray(trimesh.sample.sample_surface_even(mesh, 1500, seed=0)[0])
    points = np.concatenate(
        [points, np.asarray(mesh.vertices)[:: max(1, len(mesh.vertices) // 3000)]]
    )
    return part.T_object_part.transform_points(points)


def symmetric_about_z(obj: ObjectSpec) -> bool:
    """Whether the object looks the same turned about its z axis (a cup: yes; a mug with a
    handle, a carton: no): in every height slab its farthest surface point from the axis
    is about as far in every angular sector."""
    points = np.concatenate([_part_points(p) for p in obj.parts])
    radius = np.hypot(points[:, 0], points[:, 1])
    sector = ((np.arctan2(points[:, 1], points[:, 0]) + np.pi) / (2 * np.pi) * SECTORS).astype(int)
    sector = np.clip(sector, 0, SECTORS - 1)
    z = points[:, 2]
    slab = np.clip(((z - z.min()) / max(np.ptp(z), 1e-9) * SLABS).astype(int), 0, SLABS - 1)
    for s in range(SLABS):
        outline = np.zeros(SECTORS)
        in_slab = slab == s
        np.maximum.at(outline, sector[in_slab], radius[in_slab])
        if not in_slab.any() or outline.max() < SYMMETRY_TOLERANCE_M:
            continue  # a slab on the axis (e.g. the top of a sphere)
        if np.ptp(outline) > max(SYMMETRY_TOLERANCE_M, SYMMETRY_TOLERANCE_RATIO * outline.max()):
            return False
    return True


def heading_error_rad(pose: Pose, goal: Pose) -> float:
    """The angle between the two poses' x axes, both projected onto the plane normal to the
    goal's up axis (the turn about the up axis, whatever the small tilts)."""
    z = goal.rotation_matrix()[:, 2]
    a, b = pose.rotation_matrix()[:, 0], goal.rotation_matrix()[:, 0]
    a, b = a - (a @ z) * z, b - (b @ z) * z
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-6 or nb < 1e-6:
        return 0.0
    return float(np.arccos(np.clip((a @ b) / (na * nb), -1.0, 1.0)))


def describe_goals(goals: Sequence[ObjectGoal]) -> str:
    """What the demonstration did, in one sentence per moved object (the task string)."""
    sentences = []
    for g in goals:
        move = g.T_world_goal.position - g.T_world_start.position
        distance = float(np.linalg.norm(move[:2]))
        text = f"Pick up the {g.name}"
        if g.air is not None:
            tilt = np.rad2deg(
                np.arccos(np.clip(g.air.T_world_object.rotation_matrix()[2, 2], -1, 1))
            )
            text += (
                f", tilt it {tilt:.0f} degrees and hold it there for {g.air.demonstrated_s:.1f} s"
            )
        if distance < 0.03:
            text += " and put it back where it was"
        else:
            x, y = g.T_world_goal.position[:2]
            text += f" and put it down {distance * 100:.0f} cm away, at x={x:.2f} m, y={y:.2f} m"
        sentences.append(text + ".")
    return " Then ".join(s if i == 0 else s[0].lower() + s[1:] for i, s in enumerate(sentences))
