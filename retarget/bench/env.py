"""``demobridge/PlannerBench-v0``: a benchmark scene as a Gymnasium env.

``gym.make("demobridge/PlannerBench-v0", split="base", seed=0, index=3)``. Clutter spheres
and (in the base split) the target object are static; in the attach split the object is a
free body that starts squeezed in the gripper at the witness's first configuration. Success:
the TCP is within 5 mm of the scene's terminal pose.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec, PartSpec, RobotSpec, SceneSpec, TableSpec
from demobridge_env.scene_view import SceneView
from demobridge_env.task import Task, TaskInfo
from retarget.bench.scenes import SHORT_SIDE_M, BenchScene, SceneGenerator
from tasks.common import default_cameras

SUCCESS_RADIUS_M = 0.005
OBJECT_MASS_KG = 0.2
TARGET = "target"


@lru_cache(maxsize=256)
def bench_scene(split: str, seed: int, index: int) -> BenchScene:
    return _generator().generate(seed, index, split)


@lru_cache(maxsize=1)
def _generator() -> SceneGenerator:
    return SceneGenerator()


def scene_spec(scene: BenchScene) -> SceneSpec:
    """The benchmark scene as a scene spec (it can be saved and reopened as Scene-v0)."""
    objects = [
        ObjectSpec(
            name=f"clutter_{i:03d}",
            parts=(PartSpec(kind="sphere", size=(float(r),)),),
            T_world_object=Pose(c),
            mass_kg=1.0,
            graspable=False,
            rgba=(0.25, 0.45, 0.9, 1.0),
        )
        for i, (c, r) in enumerate(zip(scene.clutter_centers, scene.clutter_radii, strict=True))
    ]
    attach = scene.split == "attach"
    T_start_tcp = Pose.from_array(scene.reference[0])
    objects.append(
        ObjectSpec(
            name=TARGET,
            parts=(PartSpec(kind=scene.target.kind, size=scene.target.size),),
            T_world_object=(T_start_tcp @ scene.target.T_tcp_object)
            if attach
            else scene.T_world_object,
            mass_kg=OBJECT_MASS_KG,
            graspable=attach,
            rgba=(0.9, 0.3, 0.2, 1.0),
        )
    )
    return SceneSpec(
        name=f"planner_bench_{scene.split}_{scene.seed}_{scene.index}",
        table=TableSpec(size_xy_m=(1.4, 1.4), center_xy_m=(0.35, 0.0)),
        robot=RobotSpec(q_init=tuple(float(v) for v in scene.q_start)),
        objects=tuple(objects),
        cameras=default_cameras(np.array([0.45, 0.0, 0.2])),
    )


class PlannerBenchTask(Task):
    def __init__(self, scene: BenchScene) -> None:
        self.bench = scene
        self._spec = scene_spec(scene)
        self.info = TaskInfo(
            name="planner_bench",
            description=f"Move the gripper to the grasp pose through clutter ({scene.split}).",
        )

    def scene(self) -> SceneSpec:
        return self._spec

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        if self.bench.split != "attach":
            return {}
        return {TARGET: self._spec.object(TARGET).T_world_object}

    def default_reset_options(self) -> dict[str, Any]:
        return {"gripper_opening_m": SHORT_SIDE_M} if self.bench.split == "attach" else {}

    def success_condition(self, view: SceneView) -> bool:
        error = view.tcp_pose().position - self.bench.T_world_goal.position
        return bool(np.linalg.norm(error) < SUCCESS_RADIUS_M)


def make_env(split: str = "base", seed: int = 0, index: int = 0, **kwargs: Any) -> DemoBridgeEnv:
    return DemoBridgeEnv(PlannerBenchTask(bench_scene(split, seed, index)), **kwargs)
