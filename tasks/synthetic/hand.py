"""A kinematic adult hand: the 21 MediaPipe keypoints from a wrist pose and a grasp closure.

Hand frame (the convention of ``demobridge_env.demo_import.estimate_wrist_pose``): origin at
the wrist keypoint (0), +z from the wrist towards the middle MCP (9), +x from the index MCP (5)
towards the pinky MCP (17), +y = z × x. The palm faces +y: fingers flex towards +y and the
thumb sits on the index (-x) side, opposing the index finger.

Bone lengths (metres) are typical adult values, chosen inside the usual adult ranges (see
e.g. Buryanov & Kotiuk, "Proportions of hand segments", Int. J. Morphol. 28(3), 2010):
metacarpals 0.04-0.07 (wrist crease to MCP here 0.072-0.090, carpals included), proximal
phalanges 0.033-0.045, middle 0.019-0.028, distal 0.019-0.022; thumb metacarpal 0.045,
proximal 0.032, distal 0.025. The lengths never change: joints only rotate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import NUM_HAND_KEYPOINTS
from demobridge_env.pose import Pose

# MCP positions in the hand frame, index, middle, ring, pinky; the middle MCP lies on +z.
FINGER_MCP_M = np.array(
    [[-0.022, 0.0, 0.086], [0.0, 0.0, 0.090], [0.020, 0.0, 0.083], [0.038, 0.0, 0.072]]
)
# Proximal, middle and distal phalanx lengths per finger (index, middle, ring, pinky).
FINGER_PHALANX_M = np.array(
    [[0.040, 0.024, 0.020], [0.045, 0.028, 0.022], [0.042, 0.027, 0.021], [0.033, 0.019, 0.019]]
)
FINGER_SPLAY_RAD = np.deg2rad([-8.0, 0.0, 7.0, 15.0])  # open-hand abduction, about -y
# Flexion at full closure around a thin object (MCP, PIP, DIP), scaled down for wide objects.
FINGER_FLEX_RAD = np.deg2rad([60.0, 85.0, 55.0])
THUMB_CMC_M = np.array([-0.024, 0.016, 0.038])
THUMB_BONE_M = np.array([0.045, 0.032, 0.025])  # metacarpal, proximal, distal
_THUMB_OPEN_DIRS = np.array([[-0.55, 0.25, 0.80], [-0.45, 0.35, 0.82], [-0.30, 0.45, 0.84]])
_FIRST_KP = (5, 9, 13, 17)  # MediaPipe index of each finger's MCP


def bone_pairs() -> tuple[tuple[int, int], ...]:
    """The 20 (parent, child) keypoint pairs of the MediaPipe skeleton."""
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4)]
    for mcp in _FIRST_KP:
        pairs += [(0, mcp), (mcp, mcp + 1), (mcp + 1, mcp + 2), (mcp + 2, mcp + 3)]
    return tuple(pairs)


def bone_lengths(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    """Bone lengths ``(..., 20)`` of keypoints ``(..., 21, 3)``, in ``bone_pairs`` order."""
    pairs = np.array(bone_pairs())
    return np.asarray(
        np.linalg.norm(keypoints[..., pairs[:, 1], :] - keypoints[..., pairs[:, 0], :], axis=-1)
    )


def _normalize(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(v / np.linalg.norm(v))


def _flex_scale(width_m: float) -> float:
    """Wider objects leave the fingers less curled at full closure."""
    return float(np.clip(1.0 - 3.0 * width_m, 0.4, 1.0))


def _fabrik(
    base: NDArray[np.float64], lengths: NDArray[np.float64], init: NDArray[np.float64],
    target: NDArray[np.float64], iters: int = 40,
) -> NDArray[np.float64]:  # fmt: skip
    """Joints ``(n + 1, 3)`` of a chain from ``base`` reaching for ``target`` (FABRIK)."""
    joints = init.copy()
    if np.linalg.norm(target - base) >= lengths.sum():
        direction = _normalize(target - base)
        return np.asarray(base + np.concatenate([[0.0], np.cumsum(lengths)])[:, None] * direction)
    n = len(lengths)
    for _ in range(iters):
        joints[n] = target
        for i in range(n - 1, -1, -1):
            joints[i] = joints[i + 1] + lengths[i] * _normalize(joints[i] - joints[i + 1])
        joints[0] = base
        for i in range(n):
            joints[i + 1] = joints[i] + lengths[i] * _normalize(joints[i + 1] - joints[i])
        if np.linalg.norm(joints[n] - target) < 1e-6:
            break
    return joints


@dataclass(frozen=True)
class HandModel:
    """Scales the default adult hand by ``scale`` (1.0: the lengths in the module docstring)."""

    scale: float = 1.0

    def __post_init__(self) -> None:
        if not 0.7 <= self.scale <= 1.3:
            raise ValueError(f"scale must be in [0.7, 1.3], got {self.scale}")

    def _finger(self, f: int, closure: float, width_m: float) -> NDArray[np.float64]:
        splay = FINGER_SPLAY_RAD[f] * (1.0 - 0.6 * closure)
        d = np.array([np.sin(splay), 0.0, np.cos(splay)])
        y = np.array([0.0, 1.0, 0.0])
        angles = np.cumsum(FINGER_FLEX_RAD * closure * _flex_scale(width_m))
        points = [self.scale * FINGER_MCP_M[f]]
        for length, angle in zip(FINGER_PHALANX_M[f], angles, strict=True):
            step = np.cos(angle) * d + np.sin(angle) * y
            points.append(points[-1] + self.scale * length * step)
        return np.array(points)

    def _thumb_open(self) -> NDArray[np.float64]:
        joints = [self.scale * THUMB_CMC_M]
        for length, d in zip(THUMB_BONE_M, _THUMB_OPEN_DIRS, strict=True):
            joints.append(joints[-1] + self.scale * length * _normalize(d))
        return np.array(joints)

    def pinch_axis(self, width_m: float) -> NDArray[np.float64]:
        """Unit vector (hand frame) from the index tip to the thumb tip at full closure."""
        index_tip = self._finger(0, 1.0, width_m)[-1]
        return _normalize(self._thumb_open()[2] - index_tip)

    def grasp_center(self, width_m: float) -> NDArray[np.float64]:
        """Midpoint (hand frame) of the index and thumb tips at full closure: the object's spot."""
        index_tip = self._finger(0, 1.0, width_m)[-1]
        return np.asarray(index_tip + 0.5 * width_m * self.pinch_axis(width_m))

    def keypoints_hand(self, closure: float, width_m: float) -> NDArray[np.float64]:
        """The 21 keypoints ``(21, 3)`` in the hand frame."""
        if not 0.0 <= closure <= 1.0:
            raise ValueError(f"closure must be in [0, 1], got {closure}")
        if not 0.0 < width_m <= 0.12:
            raise ValueError(f"width_m must be in (0, 0.12], got {width_m}")
        kp = np.zeros((NUM_HAND_KEYPOINTS, 3))
        for f, first in enumerate(_FIRST_KP):
            kp[first : first + 4] = self._finger(f, closure, width_m)
        open_joints = self._thumb_open()
        # The thumb tip approaches the index tip monotonically, reaching width_m at closure 1.
        offset_open = open_joints[-1] - self._finger(0, 0.0, width_m)[-1]
        direction = _normalize(
            (1.0 - closure) * _normalize(offset_open) + closure * self.pinch_axis(width_m)
        )
        gap = (1.0 - closure) * np.linalg.norm(offset_open) + closure * width_m
        target = kp[8] + gap * direction
        kp[1:5] = _fabrik(open_joints[0], self.scale * THUMB_BONE_M, open_joints, target)
        return kp

    def keypoints(self, T_world_wrist: Pose, closure: float, width_m: float) -> NDArray[np.float64]:
        """The 21 keypoints ``(21, 3)`` in the world frame for the wrist pose ``T_world_wrist``."""
        return T_world_wrist.transform_points(self.keypoints_hand(closure, width_m))
