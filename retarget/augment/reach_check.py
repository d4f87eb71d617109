"""Whether a moved demonstration keeps the hand within the arm's reach where it matters.

The pinch point (between the thumb and index tips, where a gripper's fingers close) is checked
against ``demobridge_env.robot.reach`` at the approach, the grasp, the middle of a pour, the
start of the lowering and the release of every hold. A point the source demo already had out
of reach is not held against a variant.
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


class ReachCheck:
    def __init__(
        self, cleaned: Demo, segments: tuple[HoldSegments, ...], T_world_base: Pose
    ) -> None:
        self._pinch = cleaned.hand_keypoints[:, PINCH_KEYPOINTS].mean(axis=1)
        self._frames = {
            f"{what} of {seg.object_name} (frame {f})": f
            for seg in segments
            for what, f in _key_frames(seg).items()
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
                return f"hand out of the arm's reach at the {what}"
        return None

    def _points(self, transfer: Transfer) -> NDArray[np.float64]:
        frames = np.array(list(self._frames.values()), dtype=int)
        moved = transfer.hand.apply_points(self._pinch)
        return np.asarray(moved[frames]).reshape(-1, 3)


def _key_frames(seg: HoldSegments) -> dict[str, int]:
    frames = {
        "approach": seg.approach_start, "grasp": seg.grasp_frame,
        "lowering": seg.lower_start, "release": seg.release_frame,
    }  # fmt: skip
    if seg.pour is not None:
        frames["pour"] = (seg.pour[0] + seg.pour[1]) // 2
    return frames
