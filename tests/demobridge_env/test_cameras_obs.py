"""Cameras (the wrist camera, camera choice errors, width/height), honest observation bounds,
and rendering after a fork."""

from __future__ import annotations

import multiprocessing as mp
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401  (registers the env ids)
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError, ResourceLimitError
from demobridge_env.rendering import ForkedRendererError
from demobridge_env.robot.panda import WRIST_CAMERA

ENV_ID = "demobridge/MugOnPlate-v0"


def make(**kwargs: Any) -> DemoBridgeEnv:
    return cast(DemoBridgeEnv, gym.make(ENV_ID, **kwargs).unwrapped)


def test_wrist_camera_rides_on_the_hand() -> None:
    env = make(obs_type="pixels_agent_pos", cameras=["front", WRIST_CAMERA], image_size=(64, 48))
    assert WRIST_CAMERA in env.available_cameras
    cam = env.model.camera(WRIST_CAMERA)
    assert env.model.body(int(cam.bodyid[0])).name == "hand"
    obs, _ = env.reset(seed=0)
    before = obs["pixels"][WRIST_CAMERA]
    assert before.shape == (48, 64, 3) and before.std() > 5.0
    # Turn the wrist: the wrist view changes a lot, the front view little.
    front_before = obs["pixels"]["front"]
    turn = np.array([0, 0, 0, 0, 0, 0, 0.1])
    for _ in range(10):
        obs, *_ = env.step(np.append(env.joint_targets() + turn, 0).astype(np.float32))
    wrist_change = np.abs(obs["pixels"][WRIST_CAMERA].astype(float) - before).mean()
    front_change = np.abs(obs["pixels"]["front"].astype(float) - front_before).mean()
    assert wrist_change > 5.0 and wrist_change > 5 * front_change
    hand = env.model.body("hand").id
    offset = env.data.xmat[hand].reshape(3, 3).T @ (env.data.cam_xpos[cam.id] - env.data.xpos[hand])
    np.testing.assert_allclose(offset, [0.06, 0.0, 0.065], atol=1e-9)


def test_wrist_camera_is_not_in_the_default_choice() -> None:
    env = make(obs_type="pixels_agent_pos", image_size=(32, 32))
    assert env.camera_names == env.compiled.camera_names
    assert WRIST_CAMERA not in env.camera_names


def test_cameras_with_state_observations_is_an_error_listing_the_cameras() -> None:
    with pytest.raises(DemoBridgeError, match=r"obs_type='pixels_agent_pos'.*front.*wrist"):
        make(obs_type="state", cameras=["front"])


def test_unknown_camera_lists_every_camera() -> None:
    with pytest.raises(
        DemoBridgeError, match=r"\['ceiling'\].*front, stereo_left, stereo_right, wrist"
    ):
        make(obs_type="pixels_agent_pos", cameras=["ceiling"])


def test_width_and_height_size_render_and_pixels() -> None:
    env = make(render_mode="rgb_array", width=80, height=60, obs_type="pixels_agent_pos",
               cameras=["front"])  # fmt: skip
    obs, _ = env.reset(seed=0)
    assert env.render().shape == (60, 80, 3)
    assert obs["pixels"]["front"].shape == (60, 80, 3)
    # image_size wins for the observations; width/height still size render().
    both = make(render_mode="rgb_array", width=80, height=60, obs_type="pixels_agent_pos",
                cameras=["front"], image_size=(32, 24))  # fmt: skip
    obs, _ = both.reset(seed=0)
    assert obs["pixels"]["front"].shape == (24, 32, 3) and both.render().shape == (60, 80, 3)
    assert both.observation_space["pixels"]["front"].shape == (24, 32, 3)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"width": 0}, DemoBridgeError, "width must be a positive integer, got 0"),
        ({"height": 12.5}, DemoBridgeError, "height must be a positive integer"),
        ({"width": 100_000, "height": 100_000}, ResourceLimitError, "max_image_pixels"),
        ({"image_size": (64,)}, DemoBridgeError, "image_size must be"),
    ],
)
def test_bad_image_sizes_are_errors(kwargs: dict[str, Any], error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        make(**kwargs)


def test_observations_stay_in_observation_space_under_random_actions() -> None:
    """Random targets drive joint 3 to -3.06 rad (limit -2.90) by step 67 of seed 1."""
    env = make()
    space = env.observation_space
    env.reset(seed=1)
    env.action_space.seed(1)
    lowest = np.inf
    for _ in range(80):
        obs, *_ = env.step(env.action_space.sample())
        assert space.contains(obs)
        lowest = min(lowest, float(obs["agent_pos"][2]))
    assert lowest < -2.9973, "the test must push joint 3 past the old bound"


def _render_in_child(env: DemoBridgeEnv, queue: Any) -> None:
    try:
        env.render()
        queue.put("rendered")
    except ForkedRendererError as exc:
        queue.put(str(exc))


def test_render_in_a_forked_child_fails_fast_and_says_spawn() -> None:
    env = make(render_mode="rgb_array", width=32, height=32)
    env.reset(seed=0)
    env.render()  # the parent now holds a GL context
    queue = mp.get_context("fork").Queue()
    child = mp.get_context("fork").Process(target=_render_in_child, args=(env, queue))
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
        pytest.fail("rendering in the forked child hung")
    message = queue.get(timeout=5)
    assert "context='spawn'" in message
    env.close()


def _pixel_env() -> gym.Env:
    return gym.make(ENV_ID, obs_type="pixels_agent_pos", cameras=["front"], image_size=(32, 32))


def test_async_vector_env_forked_after_rendering_raises() -> None:
    parent = _pixel_env()
    parent.reset(seed=0)  # renders in this process
    envs = gym.vector.AsyncVectorEnv([_pixel_env], context="fork")
    try:
        envs.reset_async(seed=0)
        with pytest.raises(ForkedRendererError, match="spawn"):
            envs.reset_wait(timeout=60)
    finally:
        envs.close(terminate=True)
        parent.close()
