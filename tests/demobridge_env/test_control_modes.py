"""Control modes (joint_pos, joint_delta, ee_delta_pose), normalised actions and clipping."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import demobridge_env  # noqa: F401  (registers the env ids)
from demobridge_env.control import CONTROL_MODES, EE_MAX_ROTATION_RAD, EE_MAX_TRANSLATION_M
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError, InvalidActionError
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.kinematics import tcp_transform

ENV_ID = "demobridge/MugOnPlate-v0"


def make(**kwargs: object) -> DemoBridgeEnv:
    env = gym.make(ENV_ID, **kwargs).unwrapped
    assert isinstance(env, DemoBridgeEnv)
    return env


def test_default_is_todays_absolute_joint_targets() -> None:
    env = make()
    assert env.control_mode == "joint_pos" and not env.normalize_actions
    np.testing.assert_array_equal(env.action_space.low, np.append(pc.Q_MIN, 0.0).astype(np.float32))
    np.testing.assert_array_equal(
        env.action_space.high, np.append(pc.Q_MAX, 1.0).astype(np.float32)
    )


@pytest.mark.parametrize(
    ("mode", "dim", "arm_high"),
    [
        ("joint_pos", 8, pc.Q_MAX),
        ("joint_delta", 8, pc.DQ_MAX * 0.05),
        ("ee_delta_pose", 7, [EE_MAX_TRANSLATION_M] * 3 + [EE_MAX_ROTATION_RAD] * 3),
    ],
)
def test_action_space_per_mode_and_normalised(mode: str, dim: int, arm_high: object) -> None:
    env = make(control_mode=mode)
    assert env.action_space.shape == (dim,) and len(env.action_names) == dim
    np.testing.assert_allclose(env.action_space.high, np.append(arm_high, 1.0), rtol=1e-6)
    normalised = make(control_mode=mode, normalize_actions=True)
    assert np.all(normalised.action_space.low == -1) and np.all(normalised.action_space.high == 1)


def test_unknown_control_mode_lists_the_valid_ones() -> None:
    with pytest.raises(DemoBridgeError, match="joint_pos, joint_delta, ee_delta_pose"):
        make(control_mode="osc_pose")


def test_wrong_action_shape_names_the_mode() -> None:
    env = make(control_mode="ee_delta_pose")
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"\(7,\).*ee_delta_pose.*tcp_dx"):
        env.step(np.zeros(8, dtype=np.float32))


def test_joint_delta_moves_the_previous_targets() -> None:
    env = make(control_mode="joint_delta")
    env.reset(seed=0)
    before = env.joint_targets()
    delta = np.array([0.05, -0.03, 0.02, 0.04, -0.06, 0.01, 0.1])
    env.step(np.append(delta, 0.0).astype(np.float32))
    np.testing.assert_allclose(env.joint_targets(), before + delta.astype(np.float32), atol=1e-12)
    env.step(np.append(delta, 0.0).astype(np.float32))
    np.testing.assert_allclose(env.joint_targets(), before + 2 * delta, atol=1e-6)


def test_ee_delta_pose_moves_the_tcp_target_by_the_delta() -> None:
    """The IK's targets, checked against the DH forward kinematics (an independent FK)."""
    env = make(control_mode="ee_delta_pose")
    env.reset(seed=0)
    T_start = tcp_transform(env.joint_targets())
    dp = np.array([0.02, -0.01, 0.015])
    angle = 0.08  # about the base z axis
    env.step(np.array([*dp, 0.0, 0.0, angle, 0.0], dtype=np.float32))
    T_new = tcp_transform(env.joint_targets())
    np.testing.assert_allclose(T_new[:3, 3], T_start[:3, 3] + dp, atol=1e-5)
    c, s = np.cos(angle), np.sin(angle)
    R_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(T_new[:3, :3], R_z @ T_start[:3, :3], atol=1e-5)


def test_ee_delta_pose_drives_the_real_tcp() -> None:
    """Physics follows: 10 steps of 1 cm up raise the measured TCP by 10 cm (after settling)."""
    env = make(control_mode="ee_delta_pose")
    env.reset(seed=0)
    z0 = env.view.tcp_pose().position[2]
    up = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    for _ in range(10):
        env.step(up)
    for _ in range(10):
        env.step(np.zeros(7, dtype=np.float32))
    assert env.view.tcp_pose().position[2] - z0 == pytest.approx(0.10, abs=2e-3)


def test_normalised_actions_map_onto_the_native_bounds() -> None:
    env = make(normalize_actions=True)
    env.reset(seed=0)
    v = np.array([-1.0, -0.5, 0.0, 0.25, 0.5, 0.75, 1.0])
    env.step(np.append(v, -1.0).astype(np.float32))
    expected = pc.Q_MIN + (v + 1.0) / 2.0 * (pc.Q_MAX - pc.Q_MIN)
    np.testing.assert_allclose(env.joint_targets(), expected, atol=1e-6)
    assert env.data.ctrl[env._grip_act] == pytest.approx(pc.FINGER_MAX_M)  # -1: open


def test_out_of_range_action_is_clipped_and_reported() -> None:
    env = make()
    env.reset(seed=0)
    inside = np.append(env.robot_q(), 0.0).astype(np.float32)
    assert env.step(inside)[4]["action_clipped"] is False
    outside = inside.copy()
    outside[3] = 0.5  # joint 4's upper limit is -0.0698
    info = env.step(outside)[4]
    assert info["action_clipped"] is True
    assert env.joint_targets()[3] == pytest.approx(pc.Q_MAX[3])


@pytest.mark.parametrize("mode", [m for m in CONTROL_MODES if m != "joint_pos"])
def test_each_mode_passes_the_checker_and_pickles(mode: str) -> None:
    env = make(control_mode=mode, normalize_actions=True)
    check_env(env, skip_render_check=True)
    env.reset(seed=4)
    action = np.full(env.action_space.shape, 0.1, dtype=np.float32)
    env.step(action)
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(
        env.step(action)[0]["agent_pos"], clone.step(action)[0]["agent_pos"]
    )
