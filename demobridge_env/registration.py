"""Env ids, registered with string entry points so this package never imports ``tasks``.

``import demobridge_env`` registers them; ``gym.make("demobridge_env:demobridge/MugOnPlate-v0")``
does the import for you.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError, UnknownEnvError
from demobridge_env.scene.loader import load_scene
from demobridge_env.scene.spec import SceneSpec
from demobridge_env.task import SceneOnlyTask

# id -> (entry point, max_episode_steps)
ENV_IDS: dict[str, tuple[str, int]] = {
    "demobridge/MugOnPlate-v0": ("tasks.mug_on_plate:make_env", 300),
    "demobridge/CupStack-v0": ("tasks.cup_stack:make_env", 300),
    "demobridge/PourMilk-v0": ("tasks.pour_milk:make_env", 300),
    "demobridge/Scene-v0": ("tasks.scene_env:make_env", 400),
    "demobridge/PlannerBench-v0": ("retarget.bench.env:make_env", 400),
}


def make_scene_env(scene: str | Path | SceneSpec | None = None, **kwargs: Any) -> DemoBridgeEnv:
    """Turn any scene spec (a YAML path or a SceneSpec) into an env with no goal of its own."""
    if scene is None:
        raise DemoBridgeError(
            "demobridge/Scene-v0 needs scene=<path to a scene spec YAML, or a SceneSpec>"
        )
    spec = scene if isinstance(scene, SceneSpec) else load_scene(scene)
    return DemoBridgeEnv(SceneOnlyTask(spec), **kwargs)


def register_envs() -> None:
    for env_id, (entry_point, max_steps) in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)


def make(env_id: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """``gym.make`` for DemoBridge ids, with an error that lists the valid ids."""
    if env_id not in ENV_IDS:
        raise UnknownEnvError(
            f"unknown env id {env_id!r}; registered DemoBridge envs: {', '.join(ENV_IDS)}"
        )
    register_envs()
    return gym.make(env_id, **kwargs)
