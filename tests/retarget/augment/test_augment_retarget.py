"""Variants retargeted with the coordinator: they validate where the variant put the objects."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.registration import make
from retarget.augment import AugmentOptions, make_variants
from retarget.augment.measure import measure
from retarget.coordinator.coordinator import Coordinator
from tasks.registry import RETARGET_ENV_KWARGS, TASK_ENV_IDS


@pytest.mark.slow
def test_moved_cup_stack_variants_validate_where_they_were_put(noisy_demos) -> None:
    options = AugmentOptions(variants=2, seed=21, move_support=True)
    env_id = TASK_ENV_IDS["cup_stack"]
    env = cast(DemoBridgeEnv, make(env_id, **RETARGET_ENV_KWARGS).unwrapped)
    coordinator = Coordinator(env, env_id, env_kwargs=RETARGET_ENV_KWARGS)
    for v in make_variants("cup_stack", noisy_demos["cup_stack"], options):
        coordinator.seed = v.index
        result = coordinator.run(v.demo)
        assert result.report.success, result.report.failure
        start = result.rollout.environment_state[0].reshape(-1, 7)
        for k, name in enumerate(env.object_names):
            np.testing.assert_allclose(start[k, :2], v.object_poses[name].position[:2], atol=0.01)
        # The large cup ends on the small cup, wherever that was put.
        small = env.view.object_position("cup_small")
        assert np.hypot(*(small[:2] - v.object_poses["cup_small"].position[:2])) < 0.01
    env.close()


@pytest.mark.slow
def test_measure_counts_variants_with_a_moved_plate_and_a_distractor(noisy_demos) -> None:
    options = AugmentOptions(move_support=True, distractors=1)
    summary = measure("mug_on_plate", [noisy_demos["mug_on_plate"]], 2, 5, options)
    (row,) = summary["demos"]
    assert row["source_result"]["success"]
    assert (row["total"], summary["total"]) == (2, 2)
    assert row["validated"] == summary["validated"] == 2, row["failures"]
    for v in row["variants"]:
        assert v["params"]["objects"]["plate"]["moved"]
        assert len(v["params"]["distractors"]) == 1
