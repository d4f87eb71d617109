"""Sparse and staged dense rewards, and each task's dense goal."""

from __future__ import annotations

from typing import cast

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401  (registers the env ids)
from demobridge.scripted_rollouts import mug_on_plate_rollout
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.rewards import REACH_SCALE_PER_M, dense_terms
from demobridge_env.scene.loader import save_scene
from demobridge_env.task import SceneOnlyTask
from retarget.rollout import Rollout
from tasks.mug_on_plate import MugOnPlate


@pytest.fixture(scope="module")
def pick_and_place() -> Rollout:
    """A scripted MugOnPlate-v0 episode that succeeds (seed 2)."""
    rollout = mug_on_plate_rollout(2)
    assert rollout.success
    return rollout


def test_sparse_is_the_default_and_is_the_success_flag(pick_and_place: Rollout) -> None:
    np.testing.assert_array_equal(pick_and_place.rewards, pick_and_place.successes.astype(float))
    assert set(np.unique(pick_and_place.rewards)) == {0.0, 1.0}


def test_unknown_reward_type_lists_the_valid_ones() -> None:
    with pytest.raises(DemoBridgeError, match=r"sparse.*dense"):
        gym.make("demobridge/MugOnPlate-v0", reward_type="shaped")


def _dense_replay(rollout: Rollout) -> tuple[np.ndarray, list[dict[str, float]]]:
    env = cast(DemoBridgeEnv, rollout.make_env(reward_type="dense").unwrapped)
    env.reset(seed=rollout.reset_seed)
    env.set_state(rollout.state(0))
    rewards, terms = [], []
    for action in rollout.actions:
        _, reward, _, _, info = env.step(action.astype(np.float32))
        rewards.append(reward)
        terms.append(info["reward_terms"])
    return np.array(rewards), terms


def test_dense_reward_climbs_through_the_stages(pick_and_place: Rollout) -> None:
    rewards, terms = _dense_replay(pick_and_place)
    success = pick_and_place.successes
    np.testing.assert_array_equal(rewards[success], 1.0)
    assert np.all(rewards[~success] <= 0.75 + 1e-12)
    assert np.all((rewards >= 0.0) & (rewards <= 1.0))
    reach = np.array([t["reach"] for t in terms])
    grasped = np.array([t["grasped"] for t in terms])
    place = np.array([t["place"] for t in terms])
    first_grasp = int(np.argmax(grasped > 0))
    assert first_grasp > 0, "the mug is grasped at some step"
    assert reach[first_grasp] > reach[0] + 0.3, "reaching the mug raises the reach stage"
    assert place[-1] == pytest.approx(1.0) and place[-1] > place[first_grasp] + 0.3
    # Released on the plate: 'grasped' stays 1 at the goal, so letting go costs nothing.
    assert grasped[-1] == 1.0
    # Stage values are the documented formula.
    before_success = int(np.argmax(success)) - 1
    t = terms[before_success]
    assert rewards[before_success] == pytest.approx((t["reach"] + t["grasped"] + t["place"]) / 4)


def test_reach_stage_is_tanh_of_the_tcp_to_object_distance() -> None:
    env = cast(DemoBridgeEnv, gym.make("demobridge/MugOnPlate-v0").unwrapped)
    env.reset(seed=0)
    com = env.data.xipos[env.compiled.object_body_ids["mug"]]
    d = np.linalg.norm(env.view.tcp_pose().position - com)
    terms = dense_terms(env.task_spec, env.view, success=False)
    assert terms.reach == pytest.approx(1.0 - np.tanh(REACH_SCALE_PER_M * d))
    assert terms.grasped == 0.0 and 0.0 < terms.place < 1.0


def test_a_task_without_a_goal_shapes_only_reach_and_grasp(tmp_path) -> None:
    path = tmp_path / "scene.yaml"
    save_scene(MugOnPlate().scene(), path)
    env = cast(
        DemoBridgeEnv, gym.make("demobridge/Scene-v0", scene=path, reward_type="dense").unwrapped
    )
    assert isinstance(env.task_spec, SceneOnlyTask)
    env.reset(seed=0)
    *_, info = env.step(np.append(env.robot_q(), 0.0).astype(np.float32))
    assert info["reward_terms"]["place"] == 0.0 and info["reward_terms"]["reach"] > 0.0


@pytest.mark.parametrize(
    ("env_id", "obj"),
    [
        ("demobridge/MugOnPlate-v0", "mug"),
        ("demobridge/CupStack-v0", "cup_large"),
        ("demobridge/PourMilk-v0", "carton"),
    ],
)
def test_each_task_names_its_object_and_a_positive_distance_at_reset(env_id: str, obj: str) -> None:
    env = cast(DemoBridgeEnv, gym.make(env_id).unwrapped)
    env.reset(seed=0)
    goal = env.task_spec.dense_goal(env.view)
    assert goal is not None and goal.object_name == obj
    assert goal.goal_distance_m is not None and goal.goal_distance_m > 0.05
