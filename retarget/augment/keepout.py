"""Table spots kept free of other objects beyond their own footprints.

- **Set-down spots**: where the demo puts an object down on the table. The place is relative
  to the world, so it does not move with any object; nothing else may stand there.
- **The gripper's corridor** (for distractors): the moved pinch point from the approach to
  the grasp and from the lowering to the release, each frame a circle as wide as the Panda's
  hand (its collision spheres around the TCP). A distractor clear of footprints alone can
  still stand where the gripper's body must go, and block the grasp.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

import numpy as np

from demobridge_env.demo import Demo
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_sphere_table
from retarget.augment.footprint import Extent
from retarget.augment.placement import Footprint
from retarget.augment.segments import PLACE_WINDOW_S, HoldSegments
from retarget.augment.transfer import Transfer
from tasks.poses import resting_pose

GRIPPER_BODIES = ("hand", *pc.FINGER_BODY_NAMES)
PINCH_KEYPOINTS = (4, 8)  # thumb and index tips
CORRIDOR_STRIDE = 2  # every other frame: the hand moves well under a gripper's width per frame


@cache
def gripper_radius_m() -> float:
    """How far the Panda's hand and fingers reach from its TCP (the sphere table, the fingers
    taken at the hand's origin, which over-reaches them a little)."""
    table = load_sphere_table()
    tcp = np.array([0.0, 0.0, pc.FLANGE_TO_TCP_M])  # the hand's frame is at the flange
    reach = [
        float(np.max(np.linalg.norm(table.centers_local[i] - tcp, axis=1) + table.radii[i]))
        for i in (table.sphere_indices(b) for b in GRIPPER_BODIES)
    ]
    return max(reach)


def set_down_spots(
    cleaned: Demo, segments: tuple[HoldSegments, ...], extents: Mapping[str, Extent]
) -> list[Footprint]:
    """The footprint of every object put down on the table, named after the object."""
    spots = []
    for seg in segments:
        if seg.support is not None:
            continue
        track = cleaned.object_poses[seg.object_name]
        r = seg.release_frame
        window = track[r + 1 : r + 1 + round(PLACE_WINDOW_S * cleaned.fps)]
        place = resting_pose(window if len(window) else track[r : r + 1])
        radius = extents[seg.object_name].radius_m
        spots.append(Footprint(seg.object_name, place.position[:2], radius))
    return spots


def gripper_corridor(
    cleaned: Demo, segments: tuple[HoldSegments, ...], transfer: Transfer
) -> list[Footprint]:
    """Circles along the moved pinch point of the approaches and the placements."""
    pinch = transfer.hand.apply_points(cleaned.hand_keypoints[:, PINCH_KEYPOINTS].mean(axis=1))
    windows = [(s.approach_start, s.grasp_frame) for s in segments]
    windows += [(s.lower_start, s.release_frame) for s in segments]
    frames = np.concatenate([np.arange(a, b + 1, CORRIDOR_STRIDE) for a, b in windows])
    radius = gripper_radius_m()
    return [Footprint("the gripper's path", pinch[f, :2], radius) for f in frames]
