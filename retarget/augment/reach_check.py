"""Whether a moved demonstration keeps the hand within the arm's reach where it matters.

The hand's wrist and its pinch point (between the thumb and index tips, where a gripper's
fingers close) are checked against the reachable shell of ``demobridge_env.robot.reach`` at
the approach, the grasp, the middle of a pour, the start of the lowering and the release of
every hold. The wrist matters as much as the pinch: a grasp from beyond the object, the hand
pointing back at the robot, puts the gripper's flange (where the human wrist is) out past the
TCP, and at the shell's edge that is out of reach. A point the source demo already had out of
reach is not held against a variant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.pose import Pose
from demobridge_env.robot.reach import in_reach
from retarget.augment.segments import HoldSegments
from retarget.augment.transfer import Transfer, plan_transfer

PINCH_KEYPOINTS = (4, 8)  # thumb and index tips
WRIST_KEYPOINT = 0


class ReachCheck:
    def __init__(
        self, cleaned: Demo, segments: tuple[HoldSegments, ...], T_world_base: Pose
    ) -> None:
        kp = cleaned.hand_keypoints
        self._points_of = {
            "pinch": kp[:, PINCH_KEYPOINTS].mean(axis=1),
            "wrist": kp[:, WRIST_KEYPOINT],
        }
        self._frames = {
            f"{part} at the {what} of {seg.object_name} (frame {f})": (part, f)
            for seg in segments
            for what, f in _key_frames(seg).items()
            for part in self._points_of
        }
        self._base = T_world_base
        source = self._points(plan_transfer(cleaned, segments, {}))
        fine = in_reach(source, T_world_base)
        self._checked = {k for k, ok in zip(self._frames, fine, strict=True) if ok}

    def problem(self, transfer: Transfer) -> str | None:
        """What is out of reach after ``transfer`` (None: nothing)."""
        ok = in_reach(self._points(transfer), self._base)
        for what, fine in zip(self._frames, ok, strict=True):
            if what in self._checked and not fine:
                return f"hand out of the arm's reach: the {what}"
        return None

    def _points(self, transfer: Transfer) -> NDArray[np.float64]:
        moved = {part: transfer.hand.apply_points(p) for part, p in self._points_of.items()}
        return np.array([moved[part][f] for part, f in self._frames.values()]).reshape(-1, 3)


def _key_frames(seg: HoldSegments) -> dict[str, int]:
    frames = {
        "approach": seg.approach_start, "grasp": seg.grasp_frame,
        "lowering": seg.lower_start, "release": seg.release_frame,
    }  # fmt: skip
    if seg.pour is not None:
        frames["pour"] = (seg.pour[0] + seg.pour[1]) // 2
    return frames
