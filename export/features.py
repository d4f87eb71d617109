"""The LeRobot feature schema of an exported rollout, and one rollout step as a LeRobot frame.

Frame ``t`` of an episode pairs the observation before action ``t`` with that action and what
followed it (LeRobot's convention)::

    observation.state              (8,)     float32  agent_pos[t]: 7 joints (rad), gripper (m)
    observation.environment_state  (7K,)    float32  environment_state[t]: xyz (m), wxyz quat
    observation.images.<cam>       (H,W,3)  video    camera <cam> rendered from physics[t]
    action                         (8,)     float32  actions[t]: 7 joint targets (rad), gripper
                                                     command in [0, 1]
    next.reward                    (1,)     float32  rewards[t]
    next.success                   (1,)     bool     successes[t]: is_success after action t

so an episode of ``N`` env steps has ``N`` frames; the final observation is not a frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from demobridge_env.robot import panda_constants as pc
from export.errors import ExportError
from retarget.rollout import Rollout

STATE = "observation.state"
ENV_STATE = "observation.environment_state"
IMAGES = "observation.images"
ACTION = "action"
REWARD = "next.reward"
SUCCESS = "next.success"

STATE_NAMES = (*pc.JOINT_NAMES, "gripper_opening_m")
ACTION_NAMES = (*(f"{name}_target" for name in pc.JOINT_NAMES), "gripper_command")
POSE_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")


def image_key(camera: str) -> str:
    """The feature key of a camera's video: ``observation.images.<camera>``."""
    return f"{IMAGES}.{camera}"


def environment_state_names(object_names: Sequence[str]) -> list[str]:
    """``<object>.x`` ... ``<object>.qz`` for every object, in scene order."""
    return [f"{obj}.{f}" for obj in object_names for f in POSE_FIELDS]


@dataclass(frozen=True)
class FeatureSpec:
    """What an export writes: cameras and their image size, and whether object poses go in.

    ``image_size`` is ``(width, height)`` in pixels, as the env's ``image_size`` argument.
    """

    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    object_names: tuple[str, ...]
    environment_state: bool = True

    def __post_init__(self) -> None:
        problems = []
        if len(self.image_size) != 2 or any(int(v) < 16 for v in self.image_size):
            problems.append(
                f"image_size must be (width, height), each >= 16, got {self.image_size}"
            )
        if len(set(self.cameras)) != len(self.cameras):
            problems.append(f"cameras must not repeat, got {list(self.cameras)}")
        bad = [c for c in self.cameras if not c or "/" in c or "." in c]
        if bad:
            problems.append(f"camera names must be non-empty without '/' or '.', got {bad}")
        if problems:
            raise ExportError("; ".join(problems))

    def features(self) -> dict[str, dict[str, Any]]:
        """The ``features`` argument of ``LeRobotDataset.create``; every feature has names."""
        width, height = (int(v) for v in self.image_size)
        features: dict[str, dict[str, Any]] = {
            STATE: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": list(STATE_NAMES)},
        }
        if self.environment_state:
            names = environment_state_names(self.object_names)
            features[ENV_STATE] = {"dtype": "float32", "shape": (len(names),), "names": names}
        for camera in self.cameras:
            features[image_key(camera)] = {
                "dtype": "video",
                "shape": (height, width, 3),
                "names": ["height", "width", "channels"],
            }
        features[ACTION] = {
            "dtype": "float32",
            "shape": (len(ACTION_NAMES),),
            "names": list(ACTION_NAMES),
        }
        features[REWARD] = {"dtype": "float32", "shape": (1,), "names": ["reward"]}
        features[SUCCESS] = {"dtype": "bool", "shape": (1,), "names": ["success"]}
        return features


def frame(
    rollout: Rollout, t: int, images: dict[str, np.ndarray], spec: FeatureSpec
) -> dict[str, Any]:
    """Step ``t`` of ``rollout`` as an ``add_frame`` dict; ``images`` are rendered at ``t``."""
    out: dict[str, Any] = {
        STATE: rollout.agent_pos[t].astype(np.float32),
        ACTION: rollout.actions[t].astype(np.float32),
        REWARD: np.array([rollout.rewards[t]], dtype=np.float32),
        SUCCESS: np.array([bool(rollout.successes[t])]),
        "task": rollout.task_description,
    }
    if spec.environment_state:
        out[ENV_STATE] = rollout.environment_state[t].astype(np.float32)
    for camera in spec.cameras:
        out[image_key(camera)] = images[camera]
    return out
