"""Objects and table layouts for the pattern demos: what stands where, within the robot's reach.

The robot's base is at the world origin and it reaches comfortably over x in [0.3, 0.7] m,
|y| < 0.35 m; spots are drawn from a smaller box, ``REACH_X_M`` by ``REACH_Y_M``, upright on
the table (z = 0), each object's footprint ``CLEARANCE_M`` clear of every other one's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec
from tasks import common
from tasks.objects import cup_parts, mug_parts

REACH_X_M = (0.36, 0.62)
REACH_Y_M = (-0.26, 0.26)
CLEARANCE_M = 0.05  # between two objects' footprints on the table
PATH_CLEARANCE_M = 0.03  # between a carried object's straight-line track and the others
MAX_TRIES = 2000


@dataclass(frozen=True)
class ObjectKind:
    """A graspable object: its parts and what a hand needs to know to hold it."""

    parts: tuple[PartSpec, ...]
    width_m: float  # across the grasp
    height_m: float
    footprint_m: float  # radius that clears it on the table (a mug's handle included)
    mass_kg: float
    rgba: tuple[float, float, float, float]


MUG_RADIUS_M, MUG_HEIGHT_M = 0.035, 0.09
CUP_RADIUS_M, CUP_HEIGHT_M = 0.034, 0.085
MUG = ObjectKind(
    mug_parts(MUG_RADIUS_M, MUG_HEIGHT_M), 2 * MUG_RADIUS_M, MUG_HEIGHT_M,
    MUG_RADIUS_M + 0.028, 0.3, (0.85, 0.3, 0.25, 1.0),
)  # fmt: skip
CUP = ObjectKind(
    cup_parts(CUP_RADIUS_M, CUP_HEIGHT_M), 2 * CUP_RADIUS_M, CUP_HEIGHT_M,
    CUP_RADIUS_M, 0.2, (0.2, 0.45, 0.85, 1.0),
)  # fmt: skip


def scene(name: str, kinds: Mapping[str, ObjectKind], poses: Mapping[str, Pose]) -> SceneSpec:
    """The common table and robot with ``kinds`` standing at ``poses`` (all graspable)."""
    objects = tuple(
        ObjectSpec(
            name=n, parts=k.parts, T_world_object=poses[n], mass_kg=k.mass_kg,
            friction=1.0, rgba=k.rgba,
        )
        for n, k in kinds.items()
    )  # fmt: skip
    return SceneSpec(
        name=name,
        table=common.TABLE,
        objects=objects,
        cameras=common.default_cameras(np.array([0.5, 0.0, 0.05])),
    )


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    s = 0.0 if not ab.any() else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(a + s * ab - p))


def free_spot(
    rng: np.random.Generator,
    name: str,
    kinds: Mapping[str, ObjectKind],
    poses: Mapping[str, Pose],
    yaw_rad: float,
    min_move_m: float = 0.0,
) -> Pose:
    """An upright pose of object ``name`` on the table, reachable, clear of every other
    object in ``poses``, and (if ``name`` is in ``poses``) at least ``min_move_m`` from
    where it stands, with its straight track there clear of the others too."""
    me = kinds[name]
    start = poses[name].position[:2] if name in poses else None
    others = [(poses[n].position[:2], kinds[n].footprint_m) for n in poses if n != name]
    for _ in range(MAX_TRIES):
        xy = np.array([rng.uniform(*REACH_X_M), rng.uniform(*REACH_Y_M)])
        if any(np.linalg.norm(xy - c) < me.footprint_m + r + CLEARANCE_M for c, r in others):
            continue
        if start is not None and (
            np.linalg.norm(xy - start) < min_move_m
            or any(
                _segment_distance(start, xy, c) < me.footprint_m + r + PATH_CLEARANCE_M
                for c, r in others
            )
        ):
            continue
        return common.yaw_pose(float(xy[0]), float(xy[1]), 0.0, yaw_rad)
    raise DemoBridgeError(f"no free spot on the table for {name!r} among {sorted(poses)}")


def yaw_of(pose: Pose) -> float:
    R = pose.rotation_matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))
