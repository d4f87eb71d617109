"""The planner's world: a fixed-size pool of spheres, boxes and the table half-space.

Primitives belong to groups. Group 0 is the static obstacles; each graspable object has its
own group (its world-frame copy) and keeps its spheres in its own frame too, so attaching it
to the gripper is a mask flip (world copy off) plus filling the robot's attachment slot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose

OBSTACLES = "obstacles"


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
    box_T_world: NDArray[np.float64]  # (B, 4, 4) world-from-box
    box_half: NDArray[np.float64]  # (B, 3)
    box_group: NDArray[np.intp]  # (B,)
    table_z: float | None
    groups: tuple[str, ...]
    objects: dict[str, ObjectSpheres] = field(default_factory=dict)
    group_active: NDArray[np.bool_] = field(init=False)

    def __post_init__(self) -> None:
        self.group_active = np.ones(len(self.groups), dtype=bool)

    @classmethod
    def build(
        cls,
        obstacle_centers: NDArray[np.float64] | None = None,
        obstacle_radii: NDArray[np.float64] | None = None,
        boxes: list[tuple[Pose, NDArray[np.float64]]] | None = None,
        table_z: float | None = 0.0,
        objects: dict[str, ObjectSpheres] | None = None,
    ) -> WorldPool:
        """Obstacle spheres and boxes (group 0) plus each graspable object as its own group."""
        objects = dict(objects or {})
        groups = (OBSTACLES, *objects)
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
        box_list = boxes or []
        return cls(
            sphere_centers=np.concatenate(centers),
            sphere_radii=np.concatenate(radii),
            sphere_group=np.concatenate(group_ids),
            box_T_world=np.array([p.as_matrix() for p, _ in box_list]).reshape(-1, 4, 4),
            box_half=np.array([h for _, h in box_list], dtype=np.float64).reshape(-1, 3),
            box_group=np.zeros(len(box_list), dtype=np.intp),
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
        self.sphere_centers[self.sphere_group == g] = T_world_object.transform_points(
            obj.centers_local
        )
