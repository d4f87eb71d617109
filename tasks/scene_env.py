"""``demobridge/Scene-v0``: any scene spec as an env; with a demo, the demo's goal is the task.

    gym.make("demobridge/Scene-v0", scene="scene.yaml")                  # no goal
    gym.make("demobridge/Scene-v0", scene="scene.yaml", demo="demo.npz") # the demo's goal

``info["is_success"]`` is then ``tasks.demo_goal.DemoGoal``'s predicate and
``env.task_description`` says what was demonstrated. ``goal_tolerances`` (a dict of
``DemoGoalTolerances`` fields, e.g. ``{"position_m": 0.05}``) loosens or tightens it.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make_scene_env
from demobridge_env.scene.loader import load_scene
from demobridge_env.scene.spec import SceneSpec
from tasks.demo_goal import DemoGoal
from tasks.demo_goal_types import DemoGoalTolerances


def _tolerances(values: dict[str, float] | DemoGoalTolerances | None) -> DemoGoalTolerances:
    if values is None or isinstance(values, DemoGoalTolerances):
        return values or DemoGoalTolerances()
    valid = [f.name for f in fields(DemoGoalTolerances)]
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise DemoBridgeError(f"unknown goal tolerance(s) {unknown}; valid: {', '.join(valid)}")
    try:
        return DemoGoalTolerances(**{k: float(v) for k, v in values.items()})
    except (TypeError, ValueError) as exc:
        raise DemoBridgeError(f"invalid goal tolerances: {exc}") from None


def make_env(
    scene: str | Path | SceneSpec | None = None,
    demo: str | Path | Demo | None = None,
    goal_tolerances: dict[str, float] | None = None,
    **kwargs: Any,
) -> DemoBridgeEnv:
    if demo is None:
        return make_scene_env(scene, **kwargs)
    if scene is None:
        raise DemoBridgeError("demobridge/Scene-v0 with demo= also needs scene=<scene spec YAML>")
    spec = scene if isinstance(scene, SceneSpec) else load_scene(scene)
    loaded = demo if isinstance(demo, Demo) else load_demo(demo)
    task = DemoGoal.from_demo(spec, loaded, _tolerances(goal_tolerances))
    return DemoBridgeEnv(task, **kwargs)
