"""What a variant is made in: a built-in task (by name), a scene spec (or its YAML file), or an
env built from either."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import UnknownEnvError
from demobridge_env.scene.loader import load_scene
from demobridge_env.scene.spec import SceneSpec
from tasks.registry import SCENE_ENV_ID, TASK_ENV_IDS, make_task

SceneLike = str | Path | SceneSpec | DemoBridgeEnv


@dataclass(frozen=True)
class SceneSource:
    spec: SceneSpec
    env_id: str
    task: str | None  # the built-in task's name; None for a scene spec


def resolve_scene(task_or_scene: SceneLike | Any) -> SceneSource:
    """A task name (``mug_on_plate``), a scene YAML path, a ``SceneSpec`` or an env."""
    unwrapped = getattr(task_or_scene, "unwrapped", task_or_scene)
    if isinstance(unwrapped, DemoBridgeEnv):
        task = unwrapped.task if unwrapped.task in TASK_ENV_IDS else None
        env_id = TASK_ENV_IDS[task] if task is not None else SCENE_ENV_ID
        return SceneSource(unwrapped.compiled.spec, env_id, task)
    if isinstance(task_or_scene, SceneSpec):
        return SceneSource(task_or_scene, SCENE_ENV_ID, None)
    if isinstance(task_or_scene, str) and task_or_scene in TASK_ENV_IDS:
        name = task_or_scene
        return SceneSource(make_task(name).scene(), TASK_ENV_IDS[name], name)
    if isinstance(task_or_scene, str | Path) and Path(task_or_scene).suffix in (".yaml", ".yml"):
        return SceneSource(load_scene(task_or_scene), SCENE_ENV_ID, None)
    raise UnknownEnvError(
        f"cannot augment in {task_or_scene!r}: give a task name ({', '.join(TASK_ENV_IDS)}), "
        "a scene spec YAML path, a SceneSpec or a DemoBridge env"
    )
