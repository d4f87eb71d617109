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

# The time limit (steps at 20 Hz) fits the tasks: the longest validated rollouts the retargeter
# made over demo seeds 0-4, 1000-1002 and 2000-2001 ran 402 (MugOnPlate), 472 (CupStack) and
# 430 (PourMilk) steps, first succeeding at steps 371, 441 and 325, so 600 (30 s) leaves a
# perfect imitator 27% over the longest rollout. Override with gym.make(..., max_episode_steps=N)
# or lerobot-eval's --env.episode_length=N.
TASK_MAX_EPISODE_STEPS = 600
# Scene-v0's rollouts grow with the demo (25-36 steps per second of demonstration: a 15 s
# two-object demo ran 540 steps, a 22 s one of several holds 561); 1200 (60 s) fits demos of
# about 30 s. Longer demos: gym.make(..., max_episode_steps=N).
SCENE_MAX_EPISODE_STEPS = 1200

# id -> (entry point, max_episode_steps)
ENV_IDS: dict[str, tuple[str, int]] = {
    "demobridge/MugOnPlate-v0": ("tasks.mug_on_plate:make_env", TASK_MAX_EPISODE_STEPS),
    "demobridge/CupStack-v0": ("tasks.cup_stack:make_env", TASK_MAX_EPISODE_STEPS),
    "demobridge/PourMilk-v0": ("tasks.pour_milk:make_env", TASK_MAX_EPISODE_STEPS),
    "demobridge/Scene-v0": ("tasks.scene_env:make_env", SCENE_MAX_EPISODE_STEPS),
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
