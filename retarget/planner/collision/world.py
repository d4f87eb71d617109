"""The planner's world: a fixed-size pool of spheres, exact primitives and the table.

Shapes belong to groups. Group 0 is the static obstacles; each graspable object has its
own group (its world-frame copy) and keeps its spheres in its own frame too, so attaching it
to the gripper is a mask flip (world copy off) plus filling the robot's attachment slot.
Named static primitives (boxes, cylinders, capsules, spheres; exact shapes, no sphere
covers) each get a group of their own, so a request can taper its clearance to one of them.
The table half-space is optional (``table_z=None``): obstacles may lie anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from retarget.planner.audit import Primitive

OBSTACLES = "obstacles"
# Exact primitive kinds, as codes shared by the numpy and the compiled distance kernels. A
# CONVEX piece (a mesh's convex part) is its face planes in ``WorldPool.planes``: its size row
# holds (first plane, last plane + 1, bounding radius). Its distance is the largest plane
# distance: exact inside and on faces, and never more than the true distance outside (so a
# check is never optimistic).
BOX, CYLINDER, CAPSULE, CONVEX = 0, 1, 2, 3
PRIMITIVE_KINDS = {"box": BOX, "cylinder": CYLINDER, "capsule": CAPSULE}


@dataclass
class ObjectSpheres:
    """A graspable object's sphere approximation in its own frame."""

    centers_local: NDArray[np.float64]  # (K, 3)
    radii: NDArray[np.float64]  # (K,)
    T_world_object: Pose


@dataclass
class WorldPool:
    sphere_centers: NDArray[np.float64]  # (N, 3)
    sphere_radii: NDArray[np.float64]  # (N,)
    sphere_group: NDArray[np.intp]  # (N,)
    prim_T_world: NDArray[np.float64]  # (B, 4, 4) world-from-primitive
    prim_size: NDArray[np.float64]  # (B, 3) MuJoCo sizes: box half-extents; (r, half-length)
    prim_kind: NDArray[np.intp]  # (B,) BOX, CYLINDER or CAPSULE
    prim_group: NDArray[np.intp]  # (B,)
    planes: NDArray[np.float64]  # (P, 4) convex pieces' face planes: local normal, offset
    table_z: float | None
    groups: tuple[str, ...]
    objects: dict[str, ObjectSpheres] = field(default_factory=dict)
    group_active: NDArray[np.bool_] = field(init=False)

    def __post_init__(self) -> None:
        self.group_active = np.ones(len(self.groups), dtype=bool)
        self.version = 0  # bumped when a shape moves (compiled-check caches)

    @classmethod
    def build(
        cls,
        obstacle_centers: NDArray[np.float64] | None = None,
        obstacle_radii: NDArray[np.float64] | None = None,
        boxes: list[tuple[Pose, NDArray[np.float64]]] | None = None,
        table_z: float | None = 0.0,
        objects: dict[str, ObjectSpheres] | None = None,
        primitives: list[tuple[str, Primitive]] | None = None,
        convex: list[tuple[str, Pose, NDArray[np.float64]]] | None = None,
    ) -> WorldPool:
        """Obstacle spheres and boxes (group 0), each graspable object as its own group, and
        each named static shape as its own: exact primitives (sphere, box, cylinder,
        capsule) and convex pieces (a name, a pose, and vertices in that frame)."""
        objects = dict(objects or {})
        named = list(primitives or [])
        pieces = list(convex or [])
        names = list(dict.fromkeys([*(n for n, _ in named), *(n for n, _, _ in pieces)]))
        clash = sorted(set(names) & ({OBSTACLES} | set(objects)))
        if clash:
            raise DemoBridgeError(
                f"primitive names {clash} clash with the world's groups "
                f"{[OBSTACLES, *objects]}; give them other names"
            )
        groups = (OBSTACLES, *objects, *names)
        centers: list[NDArray[np.float64]] = [np.zeros((0, 3))]
        radii: list[NDArray[np.float64]] = [np.zeros(0)]
        group_ids: list[NDArray[np.intp]] = [np.zeros(0, dtype=np.intp)]
        if obstacle_centers is not None and len(obstacle_centers):
            oc = np.asarray(obstacle_centers, dtype=np.float64).reshape(-1, 3)
            orad = np.broadcast_to(np.asarray(obstacle_radii, dtype=np.float64), (len(oc),))
            centers.append(oc)
            radii.append(orad.copy())
            group_ids.append(np.zeros(len(oc), dtype=np.intp))
        for g, obj in enumerate(objects.values(), start=1):
            centers.append(obj.T_world_object.transform_points(obj.centers_local))
            radii.append(np.asarray(obj.radii, dtype=np.float64))
            group_ids.append(np.full(len(obj.radii), g, dtype=np.intp))
        shapes: list[tuple[NDArray[np.float64], NDArray[np.float64], int, int]] = [
            (pose.as_matrix(), np.asarray(half, dtype=np.float64), BOX, 0)
            for pose, half in (boxes or [])
        ]
        planes: list[NDArray[np.float64]] = [np.zeros((0, 4))]
        n_planes = 0
        for name, pose, vertices in pieces:
            face = _hull_planes(np.asarray(vertices, dtype=np.float64))
            bound = float(np.linalg.norm(vertices, axis=1).max())
            size = np.array([n_planes, n_planes + len(face), bound], dtype=np.float64)
            shapes.append((pose.as_matrix(), size, CONVEX, groups.index(name)))
            planes.append(face)
            n_planes += len(face)
        for name, prim in named:
            g = groups.index(name)
            size = np.zeros(3)
            size[: len(prim.size)] = prim.size
            if prim.kind == "sphere":  # exact as a world sphere
                centers.append(prim.pose.position[None].astype(np.float64))
                radii.append(np.array([size[0]]))
                group_ids.append(np.array([g], dtype=np.intp))
            elif prim.kind in PRIMITIVE_KINDS:
                shapes.append((prim.pose.as_matrix(), size, PRIMITIVE_KINDS[prim.kind], g))
            else:
                raise DemoBridgeError(
                    f"primitive {name!r} has kind {prim.kind!r}; the planner models "
                    f"{['sphere', *PRIMITIVE_KINDS]}"
                )
        return cls(
            sphere_centers=np.concatenate(centers),
            sphere_radii=np.concatenate(radii),
            sphere_group=np.concatenate(group_ids),
            prim_T_world=np.array([s[0] for s in shapes]).reshape(-1, 4, 4),
            prim_size=np.array([s[1] for s in shapes], dtype=np.float64).reshape(-1, 3),
            prim_kind=np.array([s[2] for s in shapes], dtype=np.intp),
            prim_group=np.array([s[3] for s in shapes], dtype=np.intp),
            planes=np.concatenate(planes),
            table_z=table_z,
            groups=groups,
            objects=objects,
        )

    def group_index(self, name: str) -> int:
        try:
            return self.groups.index(name)
        except ValueError:
            raise DemoBridgeError(
                f"no object {name!r} in the planner's world; objects: {list(self.objects)}"
            ) from None

    def set_active(self, name: str, active: bool) -> None:
        self.group_active[self.group_index(name)] = active

    def move_object(self, name: str, T_world_object: Pose) -> None:
        """Update an object's world-frame copy (e.g. after it was placed somewhere new)."""
        g = self.group_index(name)
        obj = self.objects[name]
        obj.T_world_object = T_world_object
        self.version += 1
        self.sphere_centers[self.sphere_group == g] = T_world_object.transform_points(
            obj.centers_local
        )


def _hull_planes(vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    """The face planes ``(F, 4)`` (outward unit normal, offset) of the vertices' convex hull,
    coplanar faces merged."""
    from scipy.spatial import ConvexHull

    eq = ConvexHull(vertices).equations  # n . x + c <= 0 inside
    planes = np.concatenate([eq[:, :3], -eq[:, 3:]], axis=1)
    return np.unique(np.round(planes, 9), axis=0)
