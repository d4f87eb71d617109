"""CupStack: set the larger cup upright on the rim of the slightly smaller one."""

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
from tasks.objects import cup_parts

LARGE_RADIUS_M, LARGE_HEIGHT_M = 0.034, 0.085
SMALL_RADIUS_M, SMALL_HEIGHT_M = 0.030, 0.080


@dataclass(frozen=True)
class CupStackTolerances:
    """Success: the large cup is seated on the small one, axes aligned, both at rest."""

    max_axis_angle_rad: float = np.deg2rad(10.0)
    max_small_tilt_rad: float = np.deg2rad(10.0)
    max_axis_offset_m: float = 0.015  # horizontal distance between the two cup axes
    max_height_error_m: float = 0.008  # large cup's bottom vs small cup's rim
    max_speed_mps: float = 0.02
    max_ang_speed_radps: float = 0.2


TOLERANCES = CupStackTolerances()


class CupStack(Task):
    info = TaskInfo(
        name="cup_stack",
        description="Stack the larger cup upright on top of the smaller cup.",
    )
    large_nominal = common.yaw_pose(0.45, -0.18, 0.0, 0.0)
    small_nominal = common.yaw_pose(0.52, 0.14, 0.0, 0.0)

    def __init__(self, tolerances: CupStackTolerances = TOLERANCES) -> None:
        self.tolerances = tolerances

    def scene(self) -> SceneSpec:
        return SceneSpec(
            name=self.info.name,
            table=common.TABLE,
            objects=(
                ObjectSpec(
                    name="cup_large",
                    parts=cup_parts(LARGE_RADIUS_M, LARGE_HEIGHT_M),
                    T_world_object=self.large_nominal,
                    mass_kg=0.2,
                    rgba=(0.2, 0.45, 0.85, 1.0),
                ),
                ObjectSpec(
                    name="cup_small",
                    parts=cup_parts(SMALL_RADIUS_M, SMALL_HEIGHT_M),
                    T_world_object=self.small_nominal,
                    mass_kg=0.2,
                    rgba=(0.95, 0.8, 0.2, 1.0),
                ),
            ),
            cameras=common.default_cameras(np.array([0.5, 0.0, 0.05])),
        )

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        return {
            "cup_large": common.jitter(rng, self.large_nominal, xy_m=0.04, yaw_rad=np.pi),
            "cup_small": common.jitter(rng, self.small_nominal, xy_m=0.04, yaw_rad=np.pi),
        }

    def success_condition(self, view: SceneView) -> bool:
        tol = self.tolerances
        large, small = view.object_position("cup_large"), view.object_position("cup_small")
        if float(np.linalg.norm(large[:2] - small[:2])) > tol.max_axis_offset_m:
            return False  # the cheap check first: this runs at every env step
        z_large, z_small = view.object_z_axis("cup_large"), view.object_z_axis("cup_small")
        axis_angle = float(np.arccos(np.clip(z_large @ z_small, -1.0, 1.0)))
        rim = small + z_small * SMALL_HEIGHT_M
        return (
            axis_angle <= tol.max_axis_angle_rad
            and common.tilt_rad(view, "cup_small") <= tol.max_small_tilt_rad
            and abs(large[2] - rim[2]) <= tol.max_height_error_m
            and common.at_rest(view, "cup_large", tol.max_speed_mps, tol.max_ang_speed_radps)
            and common.at_rest(view, "cup_small", tol.max_speed_mps, tol.max_ang_speed_radps)
            and not view.fingers_touch("cup_large")
        )

    def dense_goal(self, view: SceneView) -> DenseGoal:
        """The large cup, and how far its bottom is outside the tolerances on the small rim."""
        tol = self.tolerances
        large, small = view.object_position("cup_large"), view.object_position("cup_small")
        rim = small + view.object_z_axis("cup_small") * SMALL_HEIGHT_M
        off_axis = float(np.linalg.norm(large[:2] - small[:2])) - tol.max_axis_offset_m
        off_height = abs(large[2] - rim[2]) - tol.max_height_error_m
        return DenseGoal("cup_large", float(np.hypot(max(off_axis, 0.0), max(off_height, 0.0))))


def make_env(**kwargs: Any) -> DemoBridgeEnv:
    return DemoBridgeEnv(CupStack(), **kwargs)
