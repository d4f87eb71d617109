"""Smoke tests of the YOTO and RoboWheel baselines on a clean synthetic MugOnPlate demo."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.env import DemoBridgeEnv
from retarget.baselines.common import BaselineInput
from retarget.baselines.robowheel import run_robowheel
from retarget.baselines.yoto import run_yoto
from retarget.bench.tasks import ENV_KWARGS, TASK_ENV_IDS, task_env
from retarget.rollout import Rollout
from tasks.synthetic.demos import synthetic_demo

TASK = "mug_on_plate"


@pytest.fixture(scope="module")
def env() -> DemoBridgeEnv:
    return task_env(TASK)


@pytest.fixture(scope="module")
def data() -> BaselineInput:
    demo, truth = synthetic_demo(TASK, 0)
    return BaselineInput(demo, truth.grasp_frame["mug"], truth.release_frame["mug"])


@pytest.fixture(scope="module")
def yoto(env: DemoBridgeEnv, data: BaselineInput) -> Rollout:
    return run_yoto(env, TASK_ENV_IDS[TASK], ENV_KWARGS, 0, {}, data)


@pytest.fixture(scope="module")
def robowheel(env: DemoBridgeEnv, data: BaselineInput) -> Rollout:
    return run_robowheel(env, TASK_ENV_IDS[TASK], ENV_KWARGS, 0, {}, data)


@pytest.mark.parametrize(("method", "fixture"), [("yoto", "yoto"), ("robowheel", "robowheel")])
def test_baseline_returns_an_unvalidated_rollout(method: str, fixture: str, request) -> None:
    rollout: Rollout = request.getfixturevalue(fixture)
    assert rollout.num_steps > 0
    assert rollout.validated is False
    assert rollout.env_id == TASK_ENV_IDS[TASK] and rollout.provenance["method"] == method
    assert np.all(np.isfinite(rollout.actions)) and np.all(np.isfinite(rollout.physics))
    assert set(np.unique(rollout.actions[:, 7])) <= {0.0, 1.0}


def test_yoto_closes_the_gripper_once_and_opens_it_once(yoto: Rollout) -> None:
    command = yoto.actions[:, 7]
    switches = np.flatnonzero(np.diff(command))
    assert len(switches) == 2, f"gripper switches at steps {switches.tolist()}"
    assert command[0] == 0.0 and command[switches[0] + 1] == 1.0 and command[-1] == 0.0
