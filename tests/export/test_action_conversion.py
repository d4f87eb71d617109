"""A rollout's actions converted to every control mode, replayed in an env of that mode."""

from __future__ import annotations

import dataclasses
from typing import cast

import numpy as np
import pytest

from demobridge.scripted_rollouts import mug_on_plate_rollout
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.kinematics import tcp_transform
from export.actions import ActionConversionError, convert_actions, initial_joint_targets
from export.errors import ExportError
from export.features import ACTION, FeatureSpec, frame
from retarget.rollout import Rollout

# Replay tolerances. The joint modes differ from the rollout's targets only by float32
# rounding; ee_delta_pose also by the IK tolerance, and leaves the elbow (null space) free.
JOINT_TOL_RAD = 1e-4
OBJECT_TOL_M = 1e-4
TCP_TOL_M = 5e-4
EE_OBJECT_TOL_M = 5e-4


@pytest.fixture(scope="module")
def pick_and_place() -> Rollout:
    """A scripted MugOnPlate-v0 pick-and-place that succeeds (seed 2: no elbow flip)."""
    rollout = mug_on_plate_rollout(2)
    assert rollout.success
    return rollout


def _replay(rollout: Rollout, actions: np.ndarray, **kwargs: object) -> tuple[np.ndarray, ...]:
    env = cast(DemoBridgeEnv, rollout.make_env(**kwargs).unwrapped)
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    env.set_state(rollout.state(0))
    agent = [env.observe()["agent_pos"]]
    objects = [env.observe()["environment_state"]]
    successes = []
    for action in actions:
        obs, _, _, _, info = env.step(action.astype(np.float32))
        agent.append(obs["agent_pos"])
        objects.append(obs["environment_state"])
        successes.append(info["is_success"])
    return np.array(agent, float), np.array(objects, float), np.array(successes)


def _object_error(rollout: Rollout, objects: np.ndarray) -> float:
    got = objects.reshape(len(objects), -1, 7)[:, :, :3]
    want = rollout.environment_state.reshape(len(objects), -1, 7)[:, :, :3]
    return float(np.linalg.norm(got - want, axis=2).max())


@pytest.mark.parametrize("normalized", [False, True])
@pytest.mark.parametrize("mode", ["joint_pos", "joint_delta", "ee_delta_pose"])
def test_replaying_converted_actions_reproduces_the_rollout(
    pick_and_place: Rollout, mode: str, normalized: bool
) -> None:
    actions = convert_actions(pick_and_place, mode, normalized=normalized)
    assert actions.shape == (pick_and_place.num_steps, 7 if mode == "ee_delta_pose" else 8)
    if normalized:
        assert np.all(np.abs(actions) <= 1.0 + 1e-9)
    agent, objects, successes = _replay(
        pick_and_place, actions, control_mode=mode, normalize_actions=normalized
    )
    np.testing.assert_array_equal(successes, pick_and_place.successes)
    if mode == "ee_delta_pose":
        tcp_error = np.linalg.norm(
            tcp_transform(agent[:, :7])[:, :3, 3]
            - tcp_transform(pick_and_place.agent_pos[:, :7])[:, :3, 3],
            axis=1,
        ).max()
        assert tcp_error < TCP_TOL_M
        assert _object_error(pick_and_place, objects) < EE_OBJECT_TOL_M
    else:
        assert np.abs(agent - pick_and_place.agent_pos).max() < JOINT_TOL_RAD
        assert _object_error(pick_and_place, objects) < OBJECT_TOL_M


def test_joint_delta_sums_back_to_the_executed_targets(pick_and_place: Rollout) -> None:
    deltas = convert_actions(pick_and_place, "joint_delta")
    targets = convert_actions(pick_and_place, "joint_pos")
    start = initial_joint_targets(pick_and_place)
    np.testing.assert_allclose(start + np.cumsum(deltas[:, :7], axis=0), targets[:, :7], atol=1e-9)
    np.testing.assert_array_equal(deltas[:, 7], targets[:, 7])


def test_joint_pos_conversion_clips_to_the_limits_as_the_env_did(pick_and_place: Rollout) -> None:
    actions = pick_and_place.actions.copy()
    actions[5, 3] = 1.0  # past joint 4's upper limit: the env executed the limit
    rollout = dataclasses.replace(pick_and_place, actions=actions)
    assert convert_actions(rollout, "joint_pos")[5, 3] == pytest.approx(pc.Q_MAX[3])


def test_steps_beyond_a_modes_bounds_are_listed() -> None:
    """Seed 0's scripted IK flips the elbow by 0.59 rad in one step (steps 90-93)."""
    flipping = mug_on_plate_rollout(0)
    with pytest.raises(ActionConversionError, match=r"4 step\(s\).*step 90: joint1_delta") as err:
        convert_actions(flipping, "joint_delta")
    assert isinstance(err.value, ExportError)
    convert_actions(flipping, "joint_pos")  # absolute targets can express it


def test_feature_spec_writes_the_converted_actions(pick_and_place: Rollout) -> None:
    spec = FeatureSpec((), (64, 64), pick_and_place.object_names, control_mode="ee_delta_pose")
    assert spec.features()[ACTION]["shape"] == (7,)
    assert spec.features()[ACTION]["names"][0] == "tcp_dx"
    with pytest.raises(ExportError, match="episode_actions"):
        frame(pick_and_place, 0, {}, spec)
    actions = spec.episode_actions(pick_and_place)
    np.testing.assert_array_equal(
        frame(pick_and_place, 3, {}, spec, actions)[ACTION], actions[3].astype(np.float32)
    )
    default = FeatureSpec((), (64, 64), pick_and_place.object_names)
    np.testing.assert_array_equal(
        frame(pick_and_place, 3, {}, default)[ACTION], pick_and_place.actions[3].astype(np.float32)
    )
    normalized = FeatureSpec((), (64, 64), (), control_mode="joint_pos", normalize_actions=True)
    assert normalized.features()[ACTION]["names"][-1] == "gripper_command_normalized"
    with pytest.raises(ExportError, match="control_mode must be one of"):
        FeatureSpec((), (64, 64), (), control_mode="osc")
