"""The motion planner: collision model, seat IK, OMPL routing, SQP refinement, certification.

This package is the planner core. It imports nothing from the demonstration side of
``retarget`` (events, grasps, hand mapping, the coordinator, augmentation, placement); those
and ``retarget.bench`` use it only through the names below::

    from retarget.planner import MotionPlanner, PlanRequest, WorldPool

The names load on first use, so importing the package (or only its config) stays cheap:
OMPL and the numba kernels are imported with the first planner, not with the CLI.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from retarget.planner.audit import FRANKA_MESH_FILES, CollisionAudit, Primitive
    from retarget.planner.collision.distance import Clearances, CollisionModel
    from retarget.planner.collision.robot import RobotSpheres
    from retarget.planner.collision.world import OBSTACLES, ObjectSpheres, WorldPool
    from retarget.planner.config import PlannerConfig
    from retarget.planner.ik import IGNORE_SCENE, CollisionAwareIk
    from retarget.planner.motion import MotionPlanner
    from retarget.planner.route import Router, resample_path
    from retarget.planner.scene_world import build_world, object_hull
    from retarget.planner.se3 import quat_to_matrix
    from retarget.planner.timing import knot_times, uniform_dt
    from retarget.planner.types import (
        TABLE,
        Attachment,
        InvalidRequestError,
        Plan,
        PlanningFailed,
        PlanRequest,
    )

# public name -> the module (under retarget.planner) that defines it
_SURFACE: dict[str, str] = {
    # planning
    "MotionPlanner": "motion",
    "PlanRequest": "types",
    "Plan": "types",
    "Attachment": "types",
    "TABLE": "types",
    "PlanningFailed": "types",
    "InvalidRequestError": "types",
    "PlannerConfig": "config",
    # the world and the robot
    "WorldPool": "collision.world",
    "ObjectSpheres": "collision.world",
    "OBSTACLES": "collision.world",
    "RobotSpheres": "collision.robot",
    "CollisionModel": "collision.distance",
    "Clearances": "collision.distance",
    "build_world": "scene_world",
    "object_hull": "scene_world",
    # the parts a baseline or a benchmark re-uses
    "CollisionAwareIk": "ik",
    "IGNORE_SCENE": "ik",
    "Router": "route",
    "resample_path": "route",
    "uniform_dt": "timing",
    "knot_times": "timing",
    "quat_to_matrix": "se3",
    # certification against exact geometry
    "CollisionAudit": "audit",
    "Primitive": "audit",
    "FRANKA_MESH_FILES": "audit",
}

__all__ = [
    "FRANKA_MESH_FILES",
    "IGNORE_SCENE",
    "OBSTACLES",
    "TABLE",
    "Attachment",
    "Clearances",
    "CollisionAudit",
    "CollisionAwareIk",
    "CollisionModel",
    "InvalidRequestError",
    "MotionPlanner",
    "ObjectSpheres",
    "Plan",
    "PlanRequest",
    "PlannerConfig",
    "PlanningFailed",
    "Primitive",
    "RobotSpheres",
    "Router",
    "WorldPool",
    "build_world",
    "knot_times",
    "object_hull",
    "quat_to_matrix",
    "resample_path",
    "uniform_dt",
]


def __getattr__(name: str) -> Any:
    module = _SURFACE.get(name)
    if module is None:
        raise AttributeError(f"module 'retarget.planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"retarget.planner.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SURFACE))
