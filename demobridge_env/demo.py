"""The demonstration type: tracked hand keypoints, wrist and object poses over time.

Frames are world frame, metres, seconds; quaternions are (w, x, y, z). Hand keypoints follow
MediaPipe's 21-joint order (0 wrist, 1-4 thumb, 5-8 index, 9-12 middle, 13-16 ring,
17-20 little). Tracking gaps are marked by the validity masks; values in masked-out frames
mean nothing (they may be NaN) and loaders replace them with neutral ones. The on-disk
format (``format_version`` 1), its loader and ``validate_demo`` live in
``demobridge_env.demo_io``; importers for other tools' tracks in ``demobridge_env.demo_import``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose

DEMO_FORMAT_VERSION = 1
NUM_HAND_KEYPOINTS = 21
HAND_KEYPOINT_NAMES = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)  # fmt: skip


@dataclass(frozen=True)
class Demo:
    """One demonstration. ``T`` frames; shapes are checked by ``demobridge_env.demo_io``."""

    t: NDArray[np.float64]  # (T,) seconds, strictly increasing
    hand_keypoints: NDArray[np.float64]  # (T, 21, 3) world frame, m
    wrist_pose: NDArray[np.float64]  # (T, 7) position + wxyz quaternion
    object_poses: dict[str, NDArray[np.float64]]  # name -> (T, 7)
    hand_valid: NDArray[np.bool_]  # (T,) False where the hand was not tracked
    object_valid: dict[str, NDArray[np.bool_]]  # name -> (T,)
    T_world_camera: Pose = field(default_factory=Pose)
    source: str = "<memory>"
    fps: float = 30.0

    @property
    def num_frames(self) -> int:
        return len(self.t)
