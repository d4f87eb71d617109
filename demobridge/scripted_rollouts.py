"""Recorded scripted rollouts: test and benchmark material for the exporter, no planner needed.

The scripted pick-and-place of ``demobridge demo`` (MugOnPlate-v0), recorded step by step with
``RolloutRecorder``, then held still for ``settle_steps`` so the success predicate holds.
"""

from __future__ import annotations

from typing import cast

import gymnasium as gym
import numpy as np

import demobridge_env  # noqa: F401  (registers the env ids)
from demobridge.scripted import ScriptedController, mug_on_plate_waypoints
from demobridge_env.env import DemoBridgeEnv
from retarget.rollout import Rollout, RolloutRecorder

MUG_ON_PLATE = "demobridge/MugOnPlate-v0"


def mug_on_plate_rollout(seed: int, *, settle_steps: int = 30, validated: bool = True) -> Rollout:
    """One scripted MugOnPlate-v0 episode from ``env.reset(seed=seed)``, as a ``Rollout``."""
    kwargs = {"terminate_on_success": False}
    env = cast(DemoBridgeEnv, gym.make(MUG_ON_PLATE, **kwargs).unwrapped)
    try:
        env.reset(seed=seed)
        recorder = RolloutRecorder(env, MUG_ON_PLATE, env_kwargs=kwargs, reset_seed=seed)
        actions = [
            np.asarray(a, np.float64)
            for a in ScriptedController(env).actions(mug_on_plate_waypoints(env))
        ]
        for action in actions:
            recorder.step(action, "scripted")
        for _ in range(settle_steps if actions else 0):
            recorder.step(actions[-1], "settle")
        provenance = {"source": "scripted", "seed": seed, "planner": None}
        return recorder.build(
            validated=validated and recorder.last_info.get("is_success", False),
            provenance=provenance,
        )
    finally:
        env.close()
