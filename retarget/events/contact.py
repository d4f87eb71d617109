"""Contact from kinematic co-motion: an object is held while it moves together with the hand.

The grasp frame of a hold is the first frame the object moves with the hand, and the release
frame the last (the object's motion window, as the robot must reproduce it). Per object:

1. Motion runs: the object's (cleaned) speed stays above ``moving_mps`` for
   ``min_run_frames`` in a row, over which it moves at least ``min_move_m``. Only positions
   are used, so a tracker's symmetric flips of the object's orientation cannot break a run.
2. Runs are joined across pauses (between carried moves, or while pouring) during which the
   hand stays with the object: the palm no farther than ``stay_m`` beyond its distance to the
   object at the ends of the pause.
3. A joined run is a hold if the hand is near (palm-object median distance under ``reach_m``)
   and moves with the object: the palm-object distance stays within ``keep_m`` of its
   median for 90% of the run (a rigid grip keeps it; it needs no hand orientation, which a
   single-view tracker gets wrong when the object hides fingers). An object pushed by
   something else fails this.
4. Its ends are refined on the raw (valid) object positions by ``onset.motion_onset`` and
   ``onset.motion_end``: a fit of the smooth start and stop of the motion, to a fraction of
   a frame; the grasp frame is the first frame at or after the onset, the release frame the
   last at or before the end.

The hand pose at the grasp is the median of the cleaned wrist poses over the
``contact_frames`` frames up to the grasp frame, while the closed hand rests on the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from demobridge_env.demo import Demo
from retarget.events.onset import motion_end, motion_onset

PALM_KEYPOINTS = (0, 5, 9, 13, 17)
STILL_WINDOW = 5  # frames of the running median that steadies speeds


@dataclass(frozen=True)
class ContactConfig:
    moving_mps: float = 0.06  # an object faster than this is moving
    min_run_frames: int = 5  # ... for this many frames in a row
    min_move_m: float = 0.03  # ... and moves this far over them (tracker noise does not)
    reach_m: float = 0.25  # the object's origin within this of the palm while held
    keep_m: float = 0.06  # while held, the palm-object distance stays this close to its median
    stay_m: float = 0.04  # a pause is bridged while the palm stays this close to the object
    min_hold_s: float = 0.3
    fit_until_m: float = 0.02  # the onset fit spans motion up to this far from rest
    contact_frames: int = 7  # frames up to the grasp whose wrist poses give the grasp pose

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be > 0, got {getattr(self, name)}"
            for name in ("moving_mps", "min_move_m", "reach_m", "keep_m", "stay_m", "fit_until_m")
            if not getattr(self, name) > 0
        ]
        for name in ("min_run_frames", "contact_frames"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.min_hold_s < 0:
            problems.append(f"min_hold_s must be >= 0, got {self.min_hold_s}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Hold:
    object_name: str
    grasp_frame: int  # first frame the object moves with the hand
    release_frame: int  # last frame the object moves with the hand
    T_world_hand_at_grasp: NDArray[np.float64]  # (7,) wrist pose at contact (robust median)
    grasp_onset_frame: float = math.nan  # the fitted motion onset, fractional frame
    release_end_frame: float = math.nan  # the fitted end of the motion, fractional frame


def palm_centres(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    return keypoints[:, PALM_KEYPOINTS].mean(axis=1)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of every run of True."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(int)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def median_pose(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """A robust mean of ``poses (N, 7)``: per-axis median position, and the normalised
    per-component median of the quaternions brought into the middle one's hemisphere."""
    q = poses[:, 3:].copy()
    q[q @ q[len(q) // 2] < 0] *= -1
    q_med = np.median(q, axis=0)
    return np.concatenate([np.median(poses[:, :3], axis=0), q_med / np.linalg.norm(q_med)])


def _joined_runs(
    moving: NDArray[np.bool_],
    p_obj: NDArray[np.float64],
    distance: NDArray[np.float64],
    cfg: ContactConfig,
) -> list[tuple[int, int]]:
    runs = [
        (a, b)
        for a, b in _runs(moving)
        if b - a + 1 >= cfg.min_run_frames and np.linalg.norm(p_obj[b] - p_obj[a]) >= cfg.min_move_m
    ]
    joined: list[tuple[int, int]] = []
    for a, b in runs:
        if joined:
            prev_a, prev_b = joined[-1]
            limit = max(distance[prev_b], distance[a]) + cfg.stay_m
            if np.all(distance[prev_b : a + 1] <= limit):
                joined[-1] = (prev_a, b)
                continue
        joined.append((a, b))
    return joined


def find_holds(cleaned: Demo, observed: Demo, config: ContactConfig | None = None) -> list[Hold]:
    """Every hold of every object, in time order.

    ``cleaned`` is the filtered, gap-free demo (``filter_demo``, skeleton repaired);
    ``observed`` the demo as tracked, whose valid object positions time the motion.
    """
    cfg = config or ContactConfig()
    t, wrist = cleaned.t, cleaned.wrist_pose
    palm = palm_centres(cleaned.hand_keypoints)
    holds = []
    for name, pose in cleaned.object_poses.items():
        p_obj = pose[:, :3]
        speed = np.linalg.norm(np.gradient(p_obj, t, axis=0), axis=1)
        speed = median_filter(speed, size=STILL_WINDOW, mode="nearest")
        distance = np.linalg.norm(p_obj - palm, axis=1)
        raw, valid = observed.object_poses[name][:, :3], observed.object_valid[name]
        runs = _joined_runs(speed > cfg.moving_mps, p_obj, distance, cfg)
        for i, (a, b) in enumerate(runs):
            grip_m = np.median(distance[a : b + 1])
            spread_m = np.percentile(np.abs(distance[a : b + 1] - grip_m), 90)
            if grip_m > cfg.reach_m or spread_m > cfg.keep_m:
                continue
            earliest = runs[i - 1][1] + 1 if i > 0 else 0
            latest = runs[i + 1][0] - 1 if i + 1 < len(runs) else len(t) - 1
            onset = motion_onset(raw, valid, a, earliest, cfg.fit_until_m)
            end = motion_end(raw, valid, b, latest, cfg.fit_until_m)
            grasp, release = math.ceil(onset - 1e-6), math.floor(end + 1e-6)
            if release <= grasp or t[release] - t[grasp] < cfg.min_hold_s:
                continue
            contact = wrist[max(0, grasp - cfg.contact_frames + 1) : grasp + 1]
            holds.append(Hold(name, grasp, release, median_pose(contact), onset, end))
    return sorted(holds, key=lambda h: h.grasp_frame)
