"""--env.type=demobridge: LeRobot's EnvConfig for our envs, and lerobot-eval running it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import NEW_ROLLOUT_OPTION, env_to_policy_features, preprocess_observation

from demobridge_env.errors import InvalidConfigError
from export.lerobot_env import DemoBridgeEnvConfig


def test_config_is_registered_under_demobridge() -> None:
    assert EnvConfig.get_choice_class("demobridge") is DemoBridgeEnvConfig


def test_policy_features_follow_lerobot_gym_convention() -> None:
    cfg = DemoBridgeEnvConfig(task="MugOnPlate-v0", cameras=["front", "stereo_left"], image_size=64)
    features = env_to_policy_features(cfg)
    assert set(features) == {
        "action",
        "observation.state",
        "observation.environment_state",
        "observation.images.front",
        "observation.images.stereo_left",
    }
    assert features["observation.images.front"].shape == (3, 64, 64)
    assert features["observation.state"].shape == (8,)
    assert all("/" not in key for key in features)


def test_vector_env_resets_with_lerobot_options_and_reports_success() -> None:
    cfg = DemoBridgeEnvConfig(task="demobridge/CupStack-v0", cameras=["front"], image_size=64)
    envs = cfg.create_envs(n_envs=2)["demobridge"][0]
    try:
        obs, info = envs.reset(seed=[0, 1], options={NEW_ROLLOUT_OPTION: True})
        assert "is_success" in info and len(info["is_success"]) == 2
        batch = preprocess_observation(obs)
        assert batch["observation.images.front"].shape == (2, 3, 64, 64)
        assert batch["observation.state"].shape == (2, 8)
        obs, _, _, _, info = envs.step(np.stack([obs["agent_pos"][i] for i in range(2)]))
        assert "is_success" in info
        assert all(envs.call("task_description"))
        assert envs.metadata["render_fps"] == cfg.fps == 20
    finally:
        envs.close()


def test_unknown_task_lists_the_valid_ones() -> None:
    with pytest.raises(InvalidConfigError, match="MugOnPlate-v0"):
        DemoBridgeEnvConfig(task="Nope-v0")


@pytest.mark.slow
def test_lerobot_eval_runs_a_random_act_policy_and_reports_pc_success(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        "--env.discover_packages_path=export",
        "--env.type=demobridge",
        "--env.task=MugOnPlate-v0",
        "--env.episode_length=15",
        "--policy.type=act",
        "--policy.pretrained_backbone_weights=null",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2
    assert 0.0 <= overall["pc_success"] <= 100.0
    assert "pc_success" in result.stdout + result.stderr


def test_scene_env_with_a_demo_goal_through_the_config(tmp_path: Path) -> None:
    from demobridge_env.demo_io import save_demo
    from demobridge_env.scene.loader import save_scene
    from tasks.mug_on_plate import MugOnPlate
    from tasks.synthetic.demos import noisy_synthetic_demo

    save_scene(MugOnPlate().scene(), tmp_path / "scene.yaml")
    save_demo(noisy_synthetic_demo("mug_on_plate", 0)[0], tmp_path / "demo.npz")
    cfg = DemoBridgeEnvConfig(
        task="Scene-v0", obs_type="state", scene=str(tmp_path / "scene.yaml"),
        demo=str(tmp_path / "demo.npz"),
    )  # fmt: skip
    envs = cfg.create_envs(n_envs=1)["demobridge"][0]
    try:
        _, info = envs.reset(seed=[0], options={NEW_ROLLOUT_OPTION: True})
        assert list(info["is_success"]) == [False]  # the mug starts away from its goal
        assert "mug" in envs.call("task_description")[0]
    finally:
        envs.close()
