"""Distractor objects: copies of the scene's graspable objects, or objects from mesh files.

A distractor is a graspable (free) object the demonstration never touches; the coordinator
treats it as an obstacle and checks that it stays put. A mesh file is taken in metres, its
lowest vertex put on the table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec
from retarget.augment.footprint import Extent, object_extent
from retarget.augment.options import AugmentError

MESH_MASS_KG = 0.2
MESH_RGBA = (0.55, 0.55, 0.6, 1.0)


@dataclass(frozen=True)
class DistractorKind:
    """An object a distractor can be a copy of, and where it came from."""

    origin: str  # a scene object's name, or a mesh file's path
    spec: ObjectSpec  # at the identity pose
    extent: Extent


def distractor_kinds(spec: SceneSpec, meshes: Sequence[Path]) -> tuple[DistractorKind, ...]:
    """The mesh files' objects or, without any, the scene's graspable objects."""
    if meshes:
        return tuple(_mesh_kind(Path(m)) for m in meshes)
    kinds = tuple(
        DistractorKind(o.name, replace(o, T_world_object=Pose()), object_extent(o))
        for o in spec.objects
        if o.graspable
    )
    if not kinds:
        raise AugmentError(
            f"scene {spec.name!r} has no graspable object to copy as a distractor; "
            "give distractor_meshes"
        )
    return kinds


def distractor_name(taken: set[str], j: int) -> str:
    name = f"distractor_{j}"
    while name in taken:
        name += "_"
    return name


def _mesh_kind(path: Path) -> DistractorKind:
    vertices = load_mesh(path).vertices
    lift = Pose(np.array([0.0, 0.0, -float(vertices[:, 2].min())]))
    obj = ObjectSpec(
        name="distractor",
        parts=(PartSpec(kind="mesh", mesh=path.resolve(), T_object_part=lift),),
        T_world_object=Pose(),
        mass_kg=MESH_MASS_KG,
        rgba=MESH_RGBA,
    )
    return DistractorKind(str(path), obj, object_extent(obj))
