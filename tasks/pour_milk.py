"""PourMilk: hold the milk carton tilted over the mug's opening, as if pouring, for 1 s."""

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
from tasks.objects import carton_parts, mug_parts

CARTON_HALF_XY_M, CARTON_HEIGHT_M = 0.03, 0.18
MUG_RADIUS_M, MUG_HEIGHT_M = 0.04, 0.09


@dataclass(frozen=True)
class PourMilkTolerances:
    """Success: the carton is in the gripper, tilted to pour, its spout over the mug's mouth."""

    min_tilt_rad: float = np.deg2rad(70.0)
    max_spout_offset_m: float = MUG_RADIUS_M + 0.02  # spout to mug axis, horizontally
    min_spout_height_m: float = 0.0  # spout above the mug's rim by at least this ...
    max_spout_height_m: float = 0.15  # ... and at most this
    hold_s: float = 1.0


TOLERANCES = PourMilkTolerances()


class PourMilk(Task):
    info = TaskInfo(
        name="pour_milk",
        description="Pick up the milk carton and pour it into the mug.",
        success_hold_s=TOLERANCES.hold_s,
    )
    carton_nominal = common.yaw_pose(0.45, -0.18, 0.0, 0.0)
    mug_nominal = common.yaw_pose(0.52, 0.12, 0.0, np.pi)

    def __init__(self, tolerances: PourMilkTolerances = TOLERANCES) -> None:
        self.tolerances = tolerances

    def scene(self) -> SceneSpec:
        return SceneSpec(
            name=self.info.name,
            table=common.TABLE,
            objects=(
                ObjectSpec(
                    name="carton",
                    parts=carton_parts(CARTON_HALF_XY_M, CARTON_HEIGHT_M),
                    T_world_object=self.carton_nominal,
                    mass_kg=0.3,
                    rgba=(0.95, 0.95, 0.97, 1.0),
                ),
                ObjectSpec(
                    name="mug",
                    parts=mug_parts(MUG_RADIUS_M, MUG_HEIGHT_M),
                    T_world_object=self.mug_nominal,
                    mass_kg=0.35,
                    rgba=(0.3, 0.6, 0.35, 1.0),
                ),
            ),
            cameras=common.default_cameras(np.array([0.5, 0.0, 0.08])),
        )

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        return {
            "carton": common.jitter(rng, self.carton_nominal, xy_m=0.04, yaw_rad=np.pi / 4),
            "mug": common.jitter(rng, self.mug_nominal, xy_m=0.04, yaw_rad=np.pi / 4),
        }

    def spout_position(self, view: SceneView) -> np.ndarray:
        """Centre of the carton's top face, world frame."""
        carton = view.object_pose("carton")
        return carton.transform_points(np.array([[0.0, 0.0, CARTON_HEIGHT_M]]))[0]

    def success_condition(self, view: SceneView) -> bool:
        tol = self.tolerances
        if common.tilt_rad(view, "carton") < tol.min_tilt_rad:
            return False  # the cheap check first: this runs at every env step
        spout = self.spout_position(view)
        mug = view.object_position("mug")
        rim_z = mug[2] + MUG_HEIGHT_M
        return (
            view.is_grasped("carton")
            and float(np.linalg.norm(spout[:2] - mug[:2])) <= tol.max_spout_offset_m
            and tol.min_spout_height_m <= spout[2] - rim_z <= tol.max_spout_height_m
        )

    def dense_goal(self, view: SceneView) -> DenseGoal:
        """The carton, and how far its spout is outside the pouring window over the mug."""
        tol = self.tolerances
        spout, mug = self.spout_position(view), view.object_position("mug")
        above_rim = spout[2] - (mug[2] + MUG_HEIGHT_M)
        off_axis = float(np.linalg.norm(spout[:2] - mug[:2])) - tol.max_spout_offset_m
        off_height = max(tol.min_spout_height_m - above_rim, above_rim - tol.max_spout_height_m)
        return DenseGoal("carton", float(np.hypot(max(off_axis, 0.0), max(off_height, 0.0))))


def make_env(**kwargs: Any) -> DemoBridgeEnv:
    return DemoBridgeEnv(PourMilk(), **kwargs)
