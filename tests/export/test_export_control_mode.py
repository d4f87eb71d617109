"""``export lerobot --control-mode``: the dataset's actions are written in the chosen mode."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge.scripted_rollouts import mug_on_plate_rollout
from export import export_rollouts
from export.actions import convert_actions
from retarget.rollout import Rollout


@pytest.fixture(scope="module")
def short_pick() -> Rollout:
    rollout = mug_on_plate_rollout(2)  # seed 2: no elbow flip, so every mode can express it
    assert rollout.success
    return rollout


@pytest.mark.parametrize(("mode", "dim"), [("joint_delta", 8), ("ee_delta_pose", 7)])
def test_export_writes_actions_in_the_chosen_mode(tmp_path, short_pick, mode, dim):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "ds"
    export_rollouts([short_pick], "local/modes", root, [], control_mode=mode,
                    normalize_actions=True, progress=False)  # fmt: skip
    dataset = LeRobotDataset("local/modes", root=root)
    assert dataset.meta.features["action"]["shape"] == (dim,)
    written = np.stack([dataset[i]["action"].numpy() for i in range(dataset.num_frames)])
    expected = convert_actions(short_pick, mode, normalized=True)
    assert np.allclose(written, expected, atol=1e-6)
    assert np.abs(written).max() <= 1.0 + 1e-6
