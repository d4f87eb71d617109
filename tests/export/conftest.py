import dataclasses
from pathlib import Path

import pytest

from demobridge.scripted_rollouts import mug_on_plate_rollout
from retarget.rollout import Rollout, save_rollout


@pytest.fixture(scope="session")
def rollouts() -> list[Rollout]:
    """Two validated scripted MugOnPlate-v0 rollouts (seeds 0 and 1), success at the end."""
    made = [mug_on_plate_rollout(seed) for seed in (0, 1)]
    assert all(r.validated and r.success for r in made)
    return made


def head(rollout: Rollout, steps: int) -> Rollout:
    """The first ``steps`` steps of a rollout (still marked validated: test material)."""
    return dataclasses.replace(
        rollout,
        physics=rollout.physics[: steps + 1],
        agent_pos=rollout.agent_pos[: steps + 1],
        environment_state=rollout.environment_state[: steps + 1],
        actions=rollout.actions[:steps],
        rewards=rollout.rewards[:steps],
        successes=rollout.successes[:steps],
        phase=rollout.phase[:steps],
    )


@pytest.fixture(scope="session")
def short_rollouts(rollouts: list[Rollout]) -> list[Rollout]:
    """The first 12 and 16 steps of the two rollouts: quick to export with cameras."""
    return [head(rollouts[0], 12), head(rollouts[1], 16)]


@pytest.fixture(scope="session")
def run_dirs(rollouts: list[Rollout], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three run folders (seeds 0, 1, 0-again shifted) holding rollout.npz files."""
    base = tmp_path_factory.mktemp("runs")
    third = dataclasses.replace(head(rollouts[0], 120), provenance={"source": "third"})
    dirs = []
    for i, rollout in enumerate([*rollouts, third]):
        save_rollout(rollout, base / f"run{i}")
        dirs.append(base / f"run{i}")
    return dirs
