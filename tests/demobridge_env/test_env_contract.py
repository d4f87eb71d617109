"""Contract tests over every registered env."""

from __future__ import annotations

import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import demobridge_env
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import (
    DemoBridgeError,
    InvalidActionError,
    InvalidStateError,
    UnknownEnvError,
)
from demobridge_env.scene.loader import save_scene
from tasks.mug_on_plate import MugOnPlate

ENV_IDS = list(demobridge_env.ENV_IDS)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "scene.yaml"
    save_scene(MugOnPlate().scene(), path)
    return path


def make(env_id: str, scene_file: Path, **kwargs) -> gym.Env:
    if env_id == "demobridge/Scene-v0":
        kwargs["scene"] = scene_file
    return gym.make(env_id, **kwargs)


def rollout(env: gym.Env, seed: int, n_steps: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    base: DemoBridgeEnv = env.unwrapped
    q0 = base.robot_q()
    trace = [np.concatenate([obs["agent_pos"], obs["environment_state"]])]
    for _ in range(n_steps):
        target = q0 + rng.uniform(-0.05, 0.05, size=7)
        action = np.append(target, rng.uniform()).astype(np.float32)
        obs, *_ = env.step(action)
        trace.append(np.concatenate([obs["agent_pos"], obs["environment_state"]]))
    return trace


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_passes_gymnasium_checker(env_id: str, scene_file: Path) -> None:
    env = make(env_id, scene_file)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_and_actions_give_same_trajectory(env_id: str, scene_file: Path) -> None:
    a = rollout(make(env_id, scene_file), seed=3, n_steps=15)
    b = rollout(make(env_id, scene_file), seed=3, n_steps=15)
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    assert all(np.all(np.isfinite(x)) for x in a)


# Scene-v0 and PlannerBench-v0 fix their object poses by construction.
FIXED = ("demobridge/Scene-v0", "demobridge/PlannerBench-v0")


@pytest.mark.parametrize("env_id", [e for e in ENV_IDS if e not in FIXED])
def test_seed_changes_initial_object_poses(env_id: str, scene_file: Path) -> None:
    env = make(env_id, scene_file)
    s1 = env.reset(seed=1)[0]["environment_state"]
    s2 = env.reset(seed=2)[0]["environment_state"]
    assert not np.allclose(s1, s2)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_contract_attributes_and_success_info(env_id: str, scene_file: Path) -> None:
    env = make(env_id, scene_file)
    base = env.unwrapped
    assert isinstance(base.task, str) and base.task
    assert isinstance(base.task_description, str) and len(base.task_description) > 10
    assert env.metadata["render_fps"] == 20
    assert 1.0 / base.control_dt == pytest.approx(20.0)
    assert env.spec.max_episode_steps > 0
    _, info = env.reset(seed=0)
    assert isinstance(info["is_success"], bool)
    *_, info = env.step(env.action_space.sample())
    assert isinstance(info["is_success"], bool)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickled_env_continues_identically(env_id: str, scene_file: Path) -> None:
    env = make(env_id, scene_file).unwrapped
    env.reset(seed=5)
    action = np.append(env.robot_q() + 0.05, 0.5).astype(np.float32)
    env.step(action)
    clone = pickle.loads(pickle.dumps(env))
    obs_a = env.step(action)[0]
    obs_b = clone.step(action)[0]
    np.testing.assert_array_equal(obs_a["agent_pos"], obs_b["agent_pos"])
    np.testing.assert_array_equal(obs_a["environment_state"], obs_b["environment_state"])


def test_set_state_restores_exactly() -> None:
    env = gym.make("demobridge/MugOnPlate-v0").unwrapped
    env.reset(seed=0)
    saved = env.get_state()
    actions = [np.append(env.robot_q() + 0.1 * k, 1.0).astype(np.float32) for k in range(1, 4)]
    first = [env.step(a)[0]["agent_pos"] for a in actions]
    env.set_state(saved)
    again = [env.step(a)[0]["agent_pos"] for a in actions]
    np.testing.assert_array_equal(np.stack(first), np.stack(again))
    with pytest.raises(InvalidStateError, match="shape"):
        env.set_state(type(saved)(saved.physics[:-1], 0.0, 0))


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.zeros(7, dtype=np.float32), "shape"),
        (np.zeros((2, 8), dtype=np.float32), "shape"),
        (np.array([np.nan, 0, 0, -1, 0, 1, 0, 0], dtype=np.float32), "non-finite"),
        ("open", "numeric"),
    ],
)
def test_bad_action_raises_clear_error(action: object, match: str) -> None:
    env = gym.make("demobridge/MugOnPlate-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=match):
        env.step(action)


def test_unknown_env_id_lists_valid_ids() -> None:
    with pytest.raises(UnknownEnvError, match="MugOnPlate-v0") as err:
        demobridge_env.make("demobridge/MugOnTable-v0")
    assert isinstance(err.value, DemoBridgeError)


def test_scene_env_without_scene_is_a_clear_error() -> None:
    with pytest.raises(DemoBridgeError, match="scene="):
        gym.make("demobridge/Scene-v0")


def test_unknown_camera_lists_cameras() -> None:
    with pytest.raises(DemoBridgeError, match="front"):
        gym.make("demobridge/MugOnPlate-v0", obs_type="pixels_agent_pos", cameras=["ceiling"])


def test_render_modes_give_images() -> None:
    rgb_env = gym.make("demobridge/MugOnPlate-v0", render_mode="rgb_array")
    rgb_env.reset(seed=0)
    frame = rgb_env.render()
    assert frame.dtype == np.uint8 and frame.shape == (224, 224, 3)
    assert frame.std() > 5.0  # a real scene, not a blank buffer
    depth_env = gym.make("demobridge/MugOnPlate-v0", render_mode="depth_array")
    depth_env.reset(seed=0)
    depth = depth_env.render()
    assert depth.shape == (224, 224)
    # The front camera sits about 1.3 m from the table centre.
    assert 0.5 < float(np.median(depth)) < 3.0


def _pixel_env() -> gym.Env:
    return gym.make(
        "demobridge/MugOnPlate-v0",
        obs_type="pixels_agent_pos",
        cameras=["front", "stereo_left"],
        image_size=(64, 48),
    )


@pytest.mark.parametrize("vectorise", ["sync", "async"])
def test_vector_envs_with_pixels(vectorise: str) -> None:
    if vectorise == "sync":
        envs = gym.vector.SyncVectorEnv([_pixel_env, _pixel_env])
    else:
        # Spawned workers: a forked child must not inherit the parent's GL contexts.
        envs = gym.vector.AsyncVectorEnv([_pixel_env, _pixel_env], context="spawn")
    try:
        obs, info = envs.reset(seed=[0, 1])
        assert obs["pixels"]["front"].shape == (2, 48, 64, 3)
        assert obs["pixels"]["front"].dtype == np.uint8
        assert obs["pixels"]["stereo_left"].std() > 5.0
        assert obs["agent_pos"].shape == (2, 8)
        obs, reward, _terminated, _truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == (2,)
        assert "is_success" in info
        # Different seeds place the mug differently.
        assert not np.allclose(obs["environment_state"][0], obs["environment_state"][1])
    finally:
        envs.close()
