"""DemoBridge's foundation: scene specs, the Panda model, the MJCF compiler and the env suite."""

from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import ENV_IDS, make, make_scene_env, register_envs

register_envs()

__all__ = ["ENV_IDS", "DemoBridgeError", "make", "make_scene_env", "register_envs"]
