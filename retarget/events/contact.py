"""Contact from kinematic co-motion: an object is held while it moves together with the hand.

In the hand's frame a held object stands still, while the hand (and so the object) moves in
the world. Frames where the object moves, the hand moves, and the object's position in the
hand frame barely changes seed a hold window. A window is then grown both ways for as long
as the object keeps its place in the hand frame, which takes in the still moments of the
grasp (the hand closing at contact) and of the release, and bridges pauses such as a pour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from retarget.se3 import quat_to_matrix

PALM_KEYPOINTS = (0, 5, 9, 13, 17)
STILL_WINDOW = 5  # frames


@dataclass(frozen=True)
class ContactConfig:
    moving_mps: float = 0.04  # object and hand both faster than this: co-motion candidates
    relative_mps: float = 0.04  # the object's drift in the hand frame below this
    reach_m: float = 0.2  # the object's centre within this of the palm
    keep_m: float = 0.015  # a hold extends while the object stays this close to its grip
    merge_gap_s: float = 0.5  # holds of one object this close in time are one hold
    min_hold_s: float = 0.3
    still_mps: float = 0.02  # the hand is at rest on the object below this speed


@dataclass(frozen=True)
class Hold:
    object_name: str
    grasp_frame: int  # first frame of contact
    release_frame: int  # last frame of contact
    T_world_hand_at_grasp: NDArray[np.float64]  # (7,) wrist pose at the grasp frame


def palm_centres(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    return keypoints[:, PALM_KEYPOINTS].mean(axis=1)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of every run of True."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(int)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def find_holds(
    t: NDArray[np.float64],
    keypoints: NDArray[np.float64],
    wrist_pose: NDArray[np.float64],
    object_poses: dict[str, NDArray[np.float64]],
    config: ContactConfig | None = None,
) -> list[Hold]:
    """Every hold of every object, in time order, from cleaned (gap-free) tracks."""
    cfg = config or ContactConfig()
    palm = palm_centres(keypoints)
    R_hand = quat_to_matrix(wrist_pose[:, 3:])
    hand_speed = np.linalg.norm(np.gradient(palm, t, axis=0), axis=1)
    # A running median keeps residual tracking noise from breaking up "at rest".
    calm_speed = median_filter(hand_speed, size=STILL_WINDOW, mode="nearest")
    holds = []
    for name, pose in object_poses.items():
        p_obj = pose[:, :3]
        rel = np.einsum("tji,tj->ti", R_hand, p_obj - palm)  # object in the hand frame
        obj_speed = np.linalg.norm(np.gradient(p_obj, t, axis=0), axis=1)
        rel_speed = np.linalg.norm(np.gradient(rel, t, axis=0), axis=1)
        near = np.linalg.norm(p_obj - palm, axis=1) < cfg.reach_m
        seed = (
            near
            & (obj_speed > cfg.moving_mps)
            & (hand_speed > cfg.moving_mps)
            & (rel_speed < cfg.relative_mps)
        )
        covered = np.zeros(len(t), dtype=bool)
        for a, b in _runs(seed):
            if covered[a]:
                continue
            grip = np.median(rel[a : b + 1], axis=0)
            keep = near & (np.linalg.norm(rel - grip, axis=1) < cfg.keep_m)
            start, end = a, b
            while start > 0 and keep[start - 1]:
                start -= 1
            while end < len(t) - 1 and keep[end + 1]:
                end += 1
            # Contact begins when the reaching hand comes to rest at the grip, and ends when
            # the hand starts to leave it.
            slow_in = np.flatnonzero(calm_speed[start : a + 1] < cfg.still_mps)
            slow_out = np.flatnonzero(calm_speed[b : end + 1] < cfg.still_mps)
            covered[start : end + 1] = True
            start = start + int(slow_in[0]) if len(slow_in) else start
            end = b + int(slow_out[-1]) if len(slow_out) else end
            if t[end] - t[start] >= cfg.min_hold_s:
                holds.append(Hold(name, start, end, wrist_pose[start].copy()))
    return _merge(sorted(holds, key=lambda h: h.grasp_frame), t, cfg.merge_gap_s)


def _merge(holds: list[Hold], t: NDArray[np.float64], gap_s: float) -> list[Hold]:
    """Join consecutive holds of the same object split by a short tracking dropout."""
    merged: list[Hold] = []
    for hold in holds:
        last = merged[-1] if merged else None
        if (
            last is not None
            and last.object_name == hold.object_name
            and t[hold.grasp_frame] - t[last.release_frame] <= gap_s
        ):
            merged[-1] = Hold(
                last.object_name,
                last.grasp_frame,
                max(last.release_frame, hold.release_frame),
                last.T_world_hand_at_grasp,
            )
        else:
            merged.append(hold)
    return merged
