"""MugOnPlate: pick up the mug and set it upright on the plate."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec, SceneSpec
from demobridge_env.scene_view import SceneView
from demobridge_env.task import DenseGoal, Task, TaskInfo
from tasks import common
from tasks.objects import mug_parts, plate_parts

MUG_RADIUS_M = 0.035
MUG_HEIGHT_M = 0.09
PLATE_RADIUS_M = 0.11
PLATE_THICKNESS_M = 0.012


@dataclass(frozen=True)
class MugOnPlateTolerances:
    """Success: the mug stands upright on the plate, at rest, and the gripper has let go."""

    max_tilt_rad: float = np.deg2rad(15.0)
    # The mug's footprint centre must lie this far inside the plate's rim.
    max_center_offset_m: float = PLATE_RADIUS_M - MUG_RADIUS_M
    max_height_error_m: float = 0.01  # mug bottom vs plate top
    max_speed_mps: float = 0.02
    max_ang_speed_radps: float = 0.2


TOLERANCES = MugOnPlateTolerances()


class MugOnPlate(Task):
    info = TaskInfo(
        name="mug_on_plate",
        description="Pick up the mug and place it upright on the plate.",
    )
    mug_nominal = common.yaw_pose(0.48, -0.16, 0.0, np.pi / 2)
    plate_pose = common.yaw_pose(0.5, 0.16, 0.0, 0.0)

    def __init__(self, tolerances: MugOnPlateTolerances = TOLERANCES) -> None:
        self.tolerances = tolerances

    def scene(self) -> SceneSpec:
        return SceneSpec(
            name=self.info.name,
            table=common.TABLE,
            objects=(
                ObjectSpec(
                    name="mug",
                    parts=mug_parts(MUG_RADIUS_M, MUG_HEIGHT_M),
                    T_world_object=self.mug_nominal,
                    mass_kg=0.3,
                    friction=1.0,
                    rgba=(0.85, 0.3, 0.25, 1.0),
                ),
                ObjectSpec(
                    name="plate",
                    parts=plate_parts(PLATE_RADIUS_M, PLATE_THICKNESS_M),
                    T_world_object=self.plate_pose,
                    mass_kg=0.4,
                    graspable=False,
                    rgba=(0.92, 0.92, 0.88, 1.0),
                ),
            ),
            cameras=common.default_cameras(np.array([0.5, 0.0, 0.05])),
        )

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        return {"mug": common.jitter(rng, self.mug_nominal, xy_m=0.04, yaw_rad=np.pi / 6)}

    def success_condition(self, view: SceneView) -> bool:
        tol = self.tolerances
        mug, plate = view.object_position("mug"), view.object_position("plate")
        # Cheapest checks first: this runs at every env step.
        return (
            float(np.linalg.norm(mug[:2] - plate[:2])) <= tol.max_center_offset_m
            and abs(mug[2] - (plate[2] + PLATE_THICKNESS_M)) <= tol.max_height_error_m
            and common.tilt_rad(view, "mug") <= tol.max_tilt_rad
            and common.at_rest(view, "mug", tol.max_speed_mps, tol.max_ang_speed_radps)
            and not view.fingers_touch("mug")
        )

    def dense_goal(self, view: SceneView) -> DenseGoal:
        """The mug, and how far its footprint is outside the plate's tolerances."""
        tol = self.tolerances
        mug, plate = view.object_position("mug"), view.object_position("plate")
        off_center = float(np.linalg.norm(mug[:2] - plate[:2])) - tol.max_center_offset_m
        off_height = abs(mug[2] - (plate[2] + PLATE_THICKNESS_M)) - tol.max_height_error_m
        return DenseGoal("mug", float(np.hypot(max(off_center, 0.0), max(off_height, 0.0))))


def make_env(**kwargs: Any) -> DemoBridgeEnv:
    return DemoBridgeEnv(MugOnPlate(), **kwargs)
