"""Scene objects as MjSpec bodies: primitive geoms, visual meshes and convex collision hulls.

A graspable object is a body with a free joint ``<name>/free``; a static one is a body fixed
to the world. Primitives collide and render (group 0). A mesh part renders its visual mesh
without contacts (group 2) and collides through the convex hulls of its collision mesh
(group 3). The object's mass is spread over its colliding geoms in proportion to volume, so
the body mass equals ``mass_kg`` and its inertia follows the collision geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from demobridge_env.errors import InvalidSceneError, MeshLoadError
from demobridge_env.pose import Pose
from demobridge_env.scene.meshes import HullParams, collision_hulls, load_mesh
from demobridge_env.scene.spec import ObjectSpec, PartSpec

VISUAL_GROUP = 2
COLLISION_GROUP = 3
# Torsional and rolling friction coefficients added to each object's sliding friction.
TORSIONAL_FRICTION = 0.005
ROLLING_FRICTION = 0.0001
# Stiff, slightly soft contacts: 5 ms time constant, critically damped; impedance 0.95-0.99.
OBJECT_SOLREF = (0.005, 1.0)
OBJECT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
_HULL_RGBA = (0.3, 0.6, 0.9, 0.4)
_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
}


@dataclass(frozen=True)
class _Collider:
    """A colliding geom waiting for its share of the object's mass."""

    geom: mujoco.MjsGeom
    volume_m3: float


def primitive_volume(kind: str, size: tuple[float, ...]) -> float:
    """Volume (m^3) of a MuJoCo primitive with the given ``size`` convention."""
    if kind == "box":
        return 8.0 * size[0] * size[1] * size[2]
    if kind == "sphere":
        return 4.0 / 3.0 * np.pi * size[0] ** 3
    radius, half_length = size[0], size[1]
    cylinder = np.pi * radius**2 * 2.0 * half_length
    if kind == "cylinder":
        return cylinder
    if kind == "capsule":
        return cylinder + 4.0 / 3.0 * np.pi * radius**3
    raise ValueError(f"unknown primitive {kind!r}; valid: {', '.join(_GEOM_TYPES)}")


def add_object(
    spec: mujoco.MjSpec,
    obj: ObjectSpec,
    hull_params: HullParams | None = None,
    hull_cache_dir: Path | None = None,
) -> mujoco.MjsBody:
    """Add ``obj`` to ``spec``'s world body and return its body."""
    pose = obj.T_world_object
    body = spec.worldbody.add_body(name=obj.name, pos=pose.position, quat=pose.quat_wxyz)
    if obj.graspable:
        body.add_freejoint(name=f"{obj.name}/free")
    colliders: list[_Collider] = []
    for j, part in enumerate(obj.parts):
        rgba = part.rgba if part.rgba is not None else obj.rgba
        prefix = f"{obj.name}/part{j}"
        if part.kind == "mesh":
            _add_visual_mesh(spec, body, part, prefix, rgba)
            colliders += _add_hulls(spec, body, obj, part, prefix, hull_params, hull_cache_dir)
        else:
            geom = body.add_geom(
                name=prefix,
                type=_GEOM_TYPES[part.kind],
                size=np.pad(np.asarray(part.size, dtype=np.float64), (0, 3 - len(part.size))),
                pos=part.T_object_part.position,
                quat=part.T_object_part.quat_wxyz,
                rgba=rgba,
                group=0,
            )
            _set_contact(geom, obj)
            colliders.append(_Collider(geom, primitive_volume(part.kind, part.size)))
    total = sum(c.volume_m3 for c in colliders)
    if not 0.0 < total < np.inf:  # the loader's size bounds keep this from happening
        raise InvalidSceneError(
            obj.name, [f"object {obj.name!r}: its collision geometry has volume {total:g} m^3"]
        )
    for collider in colliders:
        collider.geom.mass = obj.mass_kg * collider.volume_m3 / total
    return body


def _set_contact(geom: mujoco.MjsGeom, obj: ObjectSpec) -> None:
    geom.contype = 1
    geom.conaffinity = 1
    # Torsional friction (condim 4) keeps a pinched object from spinning in the gripper.
    geom.condim = 4 if obj.graspable else 3
    geom.friction = [obj.friction, TORSIONAL_FRICTION, ROLLING_FRICTION]
    geom.solref = OBJECT_SOLREF
    geom.solimp = OBJECT_SOLIMP


def _add_mesh_asset(spec: mujoco.MjSpec, name: str, mesh: trimesh.Trimesh) -> mujoco.MjsMesh:
    return spec.add_mesh(
        name=name,
        uservert=np.asarray(mesh.vertices, dtype=np.float32).reshape(-1).tolist(),
        userface=np.asarray(mesh.faces, dtype=np.int32).reshape(-1).tolist(),
    )


def _add_visual_mesh(
    spec: mujoco.MjSpec,
    body: mujoco.MjsBody,
    part: PartSpec,
    prefix: str,
    rgba: tuple[float, float, float, float],
) -> None:
    if part.mesh is None:
        raise ValueError(f"{prefix}: a mesh part needs a mesh file")
    asset = _add_mesh_asset(spec, f"{prefix}/visual", load_mesh(part.mesh, part.scale))
    # Scans are rarely closed: treat the visual mesh as a shell so its volume is well defined.
    asset.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    body.add_geom(
        name=f"{prefix}/visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=asset.name,
        pos=part.T_object_part.position,
        quat=part.T_object_part.quat_wxyz,
        rgba=rgba,
        group=VISUAL_GROUP,
        contype=0,
        conaffinity=0,
        mass=0.0,
    )


def _add_hulls(
    spec: mujoco.MjSpec,
    body: mujoco.MjsBody,
    obj: ObjectSpec,
    part: PartSpec,
    prefix: str,
    hull_params: HullParams | None,
    hull_cache_dir: Path | None,
) -> list[_Collider]:
    source = part.collision_mesh if part.collision_mesh is not None else part.mesh
    if source is None:
        raise ValueError(f"{prefix}: a mesh part needs a mesh file")
    mesh = load_mesh(source, part.scale)
    try:
        hulls = collision_hulls(mesh, hull_params, hull_cache_dir)
    except MeshLoadError as exc:  # name the file: collision_hulls only sees the geometry
        raise MeshLoadError(f"{source} (scale {part.scale}): {exc}") from exc
    T_object_part: Pose = part.T_object_part
    colliders = []
    for k, hull in enumerate(hulls):
        asset = _add_mesh_asset(spec, f"{prefix}/hull{k}", hull)
        geom = body.add_geom(
            name=f"{prefix}/hull{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=asset.name,
            pos=T_object_part.position,
            quat=T_object_part.quat_wxyz,
            rgba=_HULL_RGBA,
            group=COLLISION_GROUP,
        )
        _set_contact(geom, obj)
        colliders.append(_Collider(geom, float(hull.volume)))
    return colliders
