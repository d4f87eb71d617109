"""Gymnasium's RecordVideo works on our envs (moviepy ships with the lerobot extra)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401 (registers the ids)


def test_record_video_writes_an_episode(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("demobridge/MugOnPlate-v0", render_mode="rgb_array", max_episode_steps=15)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda i: True,
                                   disable_logger=True)  # fmt: skip
    obs, _ = env.reset(seed=0)
    hold = np.append(obs["agent_pos"][:7], 0.0).astype(np.float32)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(hold)
        done = terminated or truncated
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
