"""The example scene specs in assets/scenes: each loads, compiles, resets and steps."""

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401  (registers the ids)
from demobridge.scene_run import scene_places_robot
from demobridge_env.scene.loader import load_scene, scene_to_dict
from tasks.cup_stack import CupStack
from tasks.mug_on_plate import MugOnPlate
from tasks.pour_milk import PourMilk

SCENES = Path(__file__).resolve().parents[1] / "assets" / "scenes"
EXAMPLES = sorted(SCENES.glob("*.yaml"))
TASKS = {"mug_on_plate": MugOnPlate, "cup_stack": CupStack, "pour_milk": PourMilk}


def test_the_examples_cover_the_tasks_a_mesh_and_a_scene_without_a_robot() -> None:
    names = {p.stem for p in EXAMPLES}
    assert {*TASKS, "soup_can", "two_objects_no_robot"} <= names
    meshes = [
        part.mesh
        for obj in load_scene(SCENES / "soup_can.yaml").objects
        for part in obj.parts
        if part.kind == "mesh"
    ]
    assert meshes and all(m is not None and m.is_file() for m in meshes)
    assert not scene_places_robot(SCENES / "two_objects_no_robot.yaml")
    assert all(scene_places_robot(SCENES / f"{task}.yaml") for task in TASKS)


def _rounded(value: Any) -> Any:
    """``value`` with every float rounded to 12 decimals: a quaternion computed anew may
    differ from the shipped file's in its last bit (numpy's build, the CPU's vector unit)."""
    if isinstance(value, float):
        return round(value, 12)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    return value


@pytest.mark.parametrize("task", sorted(TASKS))
def test_task_example_is_the_tasks_own_scene(task: str) -> None:
    shipped = scene_to_dict(load_scene(SCENES / f"{task}.yaml"), base_dir=SCENES)
    own = scene_to_dict(TASKS[task]().scene(), base_dir=SCENES)
    assert _rounded(shipped) == _rounded(own)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_scene_loads_compiles_resets_and_steps(path: Path) -> None:
    spec = load_scene(path, allow_outside_paths=False)  # meshes ship beside the scene
    env: Any = gym.make("demobridge/Scene-v0", scene=str(path))
    try:
        obs, _ = env.reset(seed=0)
        start = obs["environment_state"].copy()
        hold = np.concatenate([obs["agent_pos"][:7], [0.0]]).astype(np.float32)
        for _ in range(10):
            obs, _, terminated, truncated, _ = env.step(hold)
            assert not (terminated or truncated)
        assert np.isfinite(obs["agent_pos"]).all() and np.isfinite(obs["environment_state"]).all()
        assert obs["environment_state"].shape == (7 * len(spec.objects),)
        # nothing falls through the table or flies off while the arm holds still
        np.testing.assert_allclose(obs["environment_state"][0::7], start[0::7], atol=5e-3)
        assert set(env.unwrapped.compiled.camera_names) == {
            n for cam in spec.cameras for n in cam.mujoco_names()
        }
    finally:
        env.close()
