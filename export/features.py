"""The LeRobot feature schema of an exported rollout, and one rollout step as a LeRobot frame.

Frame ``t`` of an episode pairs the observation before action ``t`` with that action and what
followed it (LeRobot's convention)::

    observation.state              (8,)     float32  agent_pos[t]: 7 joints (rad), gripper (m)
    observation.environment_state  (7K,)    float32  environment_state[t]: xyz (m), wxyz quat
    observation.images.<cam>       (H,W,3)  video    camera <cam> rendered from physics[t]
    action                         (D,)     float32  actions[t] in the spec's control mode (the
                                                     default joint_pos: 7 joint targets (rad),
                                                     gripper command in [0, 1]; export.actions)
    next.reward                    (1,)     float32  rewards[t]
    next.success                   (1,)     bool     successes[t]: is_success after action t

so an episode of ``N`` env steps has ``N`` frames; the final observation is not a frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.control import CONTROL_MODES
from demobridge_env.robot import panda_constants as pc
from export.actions import action_names, convert_actions
from export.errors import ExportError
from retarget.rollout import Rollout

STATE = "observation.state"
ENV_STATE = "observation.environment_state"
IMAGES = "observation.images"
ACTION = "action"
REWARD = "next.reward"
SUCCESS = "next.success"

STATE_NAMES = (*pc.JOINT_NAMES, "gripper_opening_m")
ACTION_NAMES = action_names("joint_pos")  # the default control mode's
POSE_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")


def image_key(camera: str) -> str:
    """The feature key of a camera's video: ``observation.images.<camera>``."""
    return f"{IMAGES}.{camera}"


def environment_state_names(object_names: Sequence[str]) -> list[str]:
    """``<object>.x`` ... ``<object>.qz`` for every object, in scene order."""
    return [f"{obj}.{f}" for obj in object_names for f in POSE_FIELDS]


@dataclass(frozen=True)
class FeatureSpec:
    """What an export writes: cameras and their image size, whether object poses go in, and
    the control mode (and normalisation) of the actions.

    ``image_size`` is ``(width, height)`` in pixels, as the env's ``image_size`` argument.
    """

    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    object_names: tuple[str, ...]
    environment_state: bool = True
    control_mode: str = "joint_pos"
    normalize_actions: bool = False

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
        if self.control_mode not in CONTROL_MODES:
            problems.append(
                f"control_mode must be one of {', '.join(CONTROL_MODES)}, got {self.control_mode!r}"
            )
        if problems:
            raise ExportError("; ".join(problems))

    @property
    def action_names(self) -> tuple[str, ...]:
        return action_names(self.control_mode, self.normalize_actions)

    @property
    def converts_actions(self) -> bool:
        """Whether the actions differ from the rollout's recorded joint targets."""
        return self.control_mode != "joint_pos" or self.normalize_actions

    def episode_actions(self, rollout: Rollout) -> NDArray[np.float64]:
        """The rollout's actions as this spec writes them, ``(N, D)``; raises
        ``ActionConversionError`` for steps the control mode cannot express."""
        if not self.converts_actions:
            return rollout.actions
        return convert_actions(rollout, self.control_mode, normalized=self.normalize_actions)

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
        actions = list(self.action_names)
        features[ACTION] = {"dtype": "float32", "shape": (len(actions),), "names": actions}
        features[REWARD] = {"dtype": "float32", "shape": (1,), "names": ["reward"]}
        features[SUCCESS] = {"dtype": "bool", "shape": (1,), "names": ["success"]}
        return features


def frame(
    rollout: Rollout,
    t: int,
    images: dict[str, np.ndarray],
    spec: FeatureSpec,
    actions: NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """Step ``t`` of ``rollout`` as an ``add_frame`` dict; ``images`` are rendered at ``t``.

    ``actions`` is ``spec.episode_actions(rollout)``, computed once per episode; it may be left
    out only when the spec writes the recorded joint targets as they are.
    """
    if actions is None:
        if spec.converts_actions:
            raise ExportError(
                f"frame() needs actions=spec.episode_actions(rollout) for control_mode="
                f"{spec.control_mode!r}, normalize_actions={spec.normalize_actions}"
            )
        actions = rollout.actions
    out: dict[str, Any] = {
        STATE: rollout.agent_pos[t].astype(np.float32),
        ACTION: actions[t].astype(np.float32),
        REWARD: np.array([rollout.rewards[t]], dtype=np.float32),
        SUCCESS: np.array([bool(rollout.successes[t])]),
        "task": rollout.task_description,
    }
    if spec.environment_state:
        out[ENV_STATE] = rollout.environment_state[t].astype(np.float32)
    for camera in spec.cameras:
        out[image_key(camera)] = images[camera]
    return out
