"""``--env.type=demobridge``: our envs as a LeRobot ``EnvConfig``, for ``lerobot-eval``.

LeRobot 0.6.1 finds env configs in two ways: it imports installed *distributions* named
``lerobot_env_*`` (we ship one distribution, ``demobridge``), and it imports the package named
by ``--env.discover_packages_path`` together with all its submodules before parsing the rest of
the command line. The second one fits our layout::

    lerobot-eval --env.discover_packages_path=export --env.type=demobridge \\
        --env.task=MugOnPlate-v0 --policy.path=... --eval.n_episodes=10

Any scene with its demo's goal: ``--env.task=Scene-v0 --env.scene=run/scene.yaml
--env.demo=run/demo.npz`` (a ``retarget --scene`` run folder holds both).

``import export`` registers the config too, for Python callers.

The env's observations already follow LeRobot's gym convention: ``agent_pos`` becomes
``observation.state``, ``environment_state`` ``observation.environment_state`` and
``pixels[<cam>]`` ``observation.images.<cam>`` (camera names contain no '/'). ``info`` has
``is_success`` at reset and every step, ``task`` and ``task_description`` are attributes and
``metadata["render_fps"]`` is the 20 Hz control rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import NEW_ROLLOUT_OPTION
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from demobridge_env.errors import InvalidConfigError
from demobridge_env.registration import ENV_IDS, make

ENV_TYPE = "demobridge"
NAMESPACE = "demobridge/"


class DropLeRobotResetOptions(gym.Wrapper[Any, Any, Any, Any]):
    """LeRobot's eval loop marks each new rollout with a reset option meant for its own
    wrappers; our envs reject unknown options, so this wrapper takes it out."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        kept = {k: v for k, v in (options or {}).items() if k != NEW_ROLLOUT_OPTION}
        return self.env.reset(seed=seed, options=kept or None)


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class DemoBridgeEnvConfig(EnvConfig):
    """A DemoBridge task for LeRobot. ``task`` is an env id with or without ``demobridge/``."""

    task: str | None = "MugOnPlate-v0"
    fps: int = 20
    obs_type: str = "pixels_agent_pos"
    cameras: list[str] = field(default_factory=lambda: ["front"])
    image_size: int = 224
    episode_length: int | None = None  # None: the env id's max_episode_steps
    terminate_on_success: bool = True
    control_mode: str = "joint_pos"  # as the dataset's actions were written
    normalize_actions: bool = False
    scene: str | None = None  # Scene-v0: the scene spec YAML ...
    demo: str | None = None  # ... and the demo whose own goal is the task
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.gym_id not in ENV_IDS:
            tasks = ", ".join(i.removeprefix(NAMESPACE) for i in ENV_IDS)
            raise InvalidConfigError(f"unknown --env.task {self.task!r}; valid: {tasks}")
        if self.obs_type not in ("state", "pixels_agent_pos"):
            raise InvalidConfigError(
                f"--env.obs_type must be 'state' or 'pixels_agent_pos', got {self.obs_type!r}"
            )
        bad = [c for c in self.cameras if "/" in c or "." in c or not c]
        if bad:
            raise InvalidConfigError(f"camera names must not contain '/' or '.', got {bad}")
        probe = make(self.gym_id, **self.gym_kwargs)
        space = cast(spaces.Dict, probe.observation_space)
        probe.close()
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(8,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=space["agent_pos"].shape),
            "environment_state": PolicyFeature(
                type=FeatureType.ENV, shape=space["environment_state"].shape
            ),
        }
        self.features_map = {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
        if self.obs_type == "pixels_agent_pos":
            pixels = cast(spaces.Dict, space["pixels"])
            for camera in self.cameras:
                key = f"pixels/{camera}"
                self.features[key] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=pixels[camera].shape
                )
                self.features_map[key] = f"{OBS_IMAGES}.{camera}"

    @property
    def package_name(self) -> str:
        return "demobridge_env"

    @property
    def gym_id(self) -> str:
        task = self.task or ""
        return task if task.startswith(NAMESPACE) else NAMESPACE + task

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {
            "obs_type": self.obs_type,
            "terminate_on_success": self.terminate_on_success,
            "render_mode": "rgb_array",  # lerobot-eval's videos
        }
        if self.obs_type == "pixels_agent_pos":
            kwargs["cameras"] = list(self.cameras)
            kwargs["image_size"] = (self.image_size, self.image_size)
        if self.control_mode != "joint_pos":
            kwargs["control_mode"] = self.control_mode
        if self.normalize_actions:
            kwargs["normalize_actions"] = True
        if self.scene is not None:
            kwargs["scene"] = self.scene
        if self.demo is not None:
            kwargs["demo"] = self.demo
        if self.episode_length is not None:
            kwargs["max_episode_steps"] = self.episode_length
        return kwargs

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv[Any, Any, Any]]]:
        gym_id, kwargs = self.gym_id, self.gym_kwargs

        def make_one() -> gym.Env[Any, Any]:
            return DropLeRobotResetOptions(make(gym_id, disable_env_checker=True, **kwargs))

        fns = [make_one] * n_envs
        vec: gym.vector.VectorEnv[Any, Any, Any]
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(
                fns, autoreset_mode=AutoresetMode.SAME_STEP, context="forkserver"
            )
        else:
            vec = gym.vector.SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)
        return {self.type: {0: vec}}
