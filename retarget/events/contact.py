"""Contact from kinematic co-motion: an object is held while it moves together with the hand.

The grasp frame of a hold is the first frame the object moves with the hand, and the release
frame the last (the object's motion window, as the robot must reproduce it). Per object:

1. Motion runs: the object's (cleaned) speed stays above ``moving_mps`` for ``min_run_s``,
   over which it gets at least ``min_move_m`` from where it started (a lift set down in
   place returns there). Only positions are used, so a tracker's
   symmetric flips of the object's orientation cannot break a run.
2. Consecutive runs are one hold while the hand stays with the object over the pause between
   them (a set-down while held, a pour, a pause in the carry): the palm-object distance
   (median-filtered over ``STILL_WINDOW_S``) never grows more than ``stay_m`` beyond its value
   at the ends of the pause, nor past ``reach_m``, for ``leave_s`` in a row, and the hand is
   never unseen for ``unseen_s`` while the object is seen, unless the object stays turned
   over the whole pause, tilted ``held_tilt_deg`` beyond its tilt where the hold began (a
   pour's pause: nothing but a hand keeps a cup on its side in the air), or stays
   ``aloft_m`` above the lowest it ever stands (a tracker that misreads the tilt of a cup
   poured behind the hand still sees it hang in the air). Only frames where
   the hand is seen can show it leave. A release is the opposite: the hand backs off or
   leaves while the object stays, so a regrasp (release, grasp again) is two holds, and so
   are holds of different objects.
3. A joined run is a hold if the hand is near (palm-object median distance under ``reach_m``
   over its moving frames) and moves with the object: over those frames the distance stays
   within ``keep_m`` of its median for 90% of them (a rigid grip keeps it; it needs no hand
   orientation, which a single-view tracker gets wrong when the object hides fingers). An
   object pushed by something else fails this. When the hand is unseen over most of the
   moving frames (the detector lost it behind the object), the object alone decides: it is
   held if it rises ``lift_m`` above the lowest it ever stands, since nothing else lifts it
   off its support; an unseen push along the table is not a hold.
4. Its ends are refined on the raw (valid) object positions by ``onset.motion_onset`` and
   ``onset.motion_end``: a fit of the smooth start and stop of the motion, to a fraction of
   a frame; the grasp frame is the first frame at or after the onset, the release frame the
   last at or before the end. A hand resting on the object before it moves or after it
   stops does not move these: they are read off the object alone.
5. Touch-downs: the windows inside a hold where the object stands still for ``touchdown_s``
   or longer no higher than ``support_m`` above the lower of its heights at the grasp and at
   the release (set down on the table it was picked from or placed on, still held; a pause
   in the air, as in a pour, is not one).

The hand pose at the grasp is the median of the cleaned wrist poses over the ``contact_s``
up to the grasp frame, while the closed hand rests on the object. Every window is a time, so
the same motion gives the same holds from 15 to 240 fps; the cost is linear in the frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from demobridge_env.demo import Demo
from retarget.events.frames import demo_rate, frames, longest_run, odd_frames
from retarget.events.onset import motion_end, motion_onset
from tasks.poses import tilts_rad

PALM_KEYPOINTS = (0, 5, 9, 13, 17)
STILL_WINDOW_S = 5 / 30  # the running median that steadies speeds and distances


@dataclass(frozen=True)
class ContactConfig:
    moving_mps: float = 0.06  # an object faster than this is moving
    min_run_s: float = 5 / 30  # ... for this long in a row
    min_move_m: float = 0.03  # ... and moves this far meanwhile (tracker noise does not)
    reach_m: float = 0.25  # the object's origin within this of the palm while held
    keep_m: float = 0.06  # while it moves held, the palm-object distance stays this near its median
    stay_m: float = 0.04  # a pause is bridged while the palm stays this close to the object
    leave_s: float = 0.25  # ... never leaving that for this long
    unseen_s: float = 0.5  # ... nor unseen this long while the object is seen
    min_hold_s: float = 0.3
    fit_until_m: float = 0.02  # the onset fit spans motion up to this far from rest
    lookback_s: float = 1.0  # ... and rest up to this long before it
    contact_s: float = 7 / 30  # time up to the grasp whose wrist poses give the grasp pose
    touchdown_s: float = 0.3  # a held object still this long ...
    support_m: float = 0.02  # ... this close above its lower resting height is set down
    held_tilt_deg: float = 45.0  # a pause tilted this much beyond the hold's start stays held
    lift_m: float = 0.03  # with the hand unseen over most of a motion, a rise this high is a hold
    aloft_m: float = 0.10  # a pause this high above the object's lowest rest stays held

    def __post_init__(self) -> None:
        names = [
            "moving_mps", "min_run_s", "min_move_m", "reach_m", "keep_m", "stay_m",
            "leave_s", "unseen_s", "fit_until_m", "lookback_s", "contact_s", "touchdown_s",
            "support_m", "held_tilt_deg", "lift_m", "aloft_m",
        ]  # fmt: skip
        problems = [
            f"{name} must be > 0, got {getattr(self, name)}"
            for name in names
            if not getattr(self, name) > 0
        ]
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
    touchdowns: tuple[tuple[int, int], ...] = ()  # inclusive windows set down while held


def palm_centres(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    return keypoints[:, PALM_KEYPOINTS].mean(axis=1)


def runs_of(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (start, end) of every run of True."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def median_pose(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """A robust mean of ``poses (N, 7)``: per-axis median position, and the normalised
    per-component median of the quaternions brought into the middle one's hemisphere."""
    q = poses[:, 3:].copy()
    q[q @ q[len(q) // 2] < 0] *= -1
    q_med = np.median(q, axis=0)
    return np.concatenate([np.median(poses[:, :3], axis=0), q_med / np.linalg.norm(q_med)])


def steady_speed(p: NDArray[np.float64], t: NDArray[np.float64], fps: float) -> NDArray:
    """``|dp/dt|`` of a ``(T, 3)`` track, running median over ``STILL_WINDOW_S``."""
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    return np.asarray(median_filter(speed, size=odd_frames(STILL_WINDOW_S, fps), mode="nearest"))


@dataclass(frozen=True)
class _Track:
    """One object against the hand, frame by frame."""

    p_obj: NDArray[np.float64]  # (T, 3) cleaned
    speed: NDArray[np.float64]  # (T,) steadied
    distance: NDArray[np.float64]  # (T,) palm to object origin, steadied
    hand_gone: NDArray[np.bool_]  # (T,) hand untracked while the object is tracked
    tilt_deg: NDArray[np.float64]  # (T,) the object's z axis from the vertical


def _hand_stays(track: _Track, a: int, b: int, cfg: ContactConfig, fps: float, start: int) -> bool:
    """Whether the hand stays with the object over the pause from frame ``a`` to ``b`` of a
    hold that began moving at frame ``start``."""
    d, gone = track.distance[a : b + 1], track.hand_gone[a : b + 1]
    limit = min(max(d[0], d[-1]) + cfg.stay_m, cfg.reach_m)
    if longest_run((d > limit) & ~gone) >= frames(cfg.leave_s, fps):  # seen to leave
        return False
    turned = track.tilt_deg[a : b + 1].min() - track.tilt_deg[start] >= cfg.held_tilt_deg
    aloft = track.p_obj[a : b + 1, 2].min() - track.p_obj[:, 2].min() >= cfg.aloft_m
    return turned or aloft or longest_run(gone) < frames(cfg.unseen_s, fps)


def _groups(
    track: _Track, fps: float, cfg: ContactConfig
) -> tuple[list[tuple[int, int]], list[list[tuple[int, int]]]]:
    """Every motion run, and the runs grouped into candidate holds (step 2)."""
    p = track.p_obj
    runs = [
        (a, b)
        for a, b in runs_of(track.speed > cfg.moving_mps)
        if b - a + 1 >= frames(cfg.min_run_s, fps)
        and np.max(np.linalg.norm(p[a : b + 1] - p[a], axis=1)) >= cfg.min_move_m
    ]
    groups: list[list[tuple[int, int]]] = []
    for run in runs:
        if groups and _hand_stays(track, groups[-1][-1][1], run[0], cfg, fps, groups[-1][0][0]):
            groups[-1].append(run)
        else:
            groups.append([run])
    return runs, groups


def _is_held(track: _Track, group: list[tuple[int, int]], cfg: ContactConfig) -> bool:
    moving = np.concatenate([np.arange(a, b + 1) for a, b in group])
    if track.hand_gone[moving].mean() > 0.5:  # the hand unseen: judge by the object alone
        z = track.p_obj[group[0][0] : group[-1][1] + 1, 2]
        return bool(z.max() - track.p_obj[:, 2].min() >= cfg.lift_m)  # nothing else lifts it
    d = track.distance[moving]
    grip_m = np.median(d)
    return bool(grip_m <= cfg.reach_m and np.percentile(np.abs(d - grip_m), 90) <= cfg.keep_m)


def _touchdowns(
    track: _Track, grasp: int, release: int, fps: float, cfg: ContactConfig
) -> tuple[tuple[int, int], ...]:
    z = track.p_obj[:, 2]
    floor = min(z[grasp], z[release]) + cfg.support_m
    still = track.speed[grasp : release + 1] <= cfg.moving_mps
    return tuple(
        (grasp + a, grasp + b)
        for a, b in runs_of(still)
        if 0 < a and grasp + b < release and b - a + 1 >= frames(cfg.touchdown_s, fps)
        and np.median(z[grasp + a : grasp + b + 1]) <= floor
    )  # fmt: skip


def find_holds(cleaned: Demo, observed: Demo, config: ContactConfig | None = None) -> list[Hold]:
    """Every hold of every object, in time order.

    ``cleaned`` is the filtered, gap-free demo (``filter_demo``, skeleton repaired);
    ``observed`` the demo as tracked, whose valid object positions time the motion.
    """
    cfg = config or ContactConfig()
    t, wrist = cleaned.t, cleaned.wrist_pose
    fps = demo_rate(t)
    palm = palm_centres(cleaned.hand_keypoints)
    window = odd_frames(STILL_WINDOW_S, fps)
    lookback = frames(cfg.lookback_s, fps)
    holds = []
    for name, pose in cleaned.object_poses.items():
        p_obj = pose[:, :3]
        raw, valid = observed.object_poses[name][:, :3], observed.object_valid[name]
        distance = median_filter(np.linalg.norm(p_obj - palm, axis=1), size=window, mode="nearest")
        gone, tilt = ~observed.hand_valid & valid, np.degrees(tilts_rad(pose))
        track = _Track(p_obj, steady_speed(p_obj, t, fps), distance, gone, tilt)
        runs, groups = _groups(track, fps, cfg)
        for group in groups:
            if not _is_held(track, group, cfg):
                continue
            (a, _), (_, b) = group[0], group[-1]
            i, j = runs.index(group[0]), runs.index(group[-1])
            earliest = runs[i - 1][1] + 1 if i > 0 else 0
            latest = runs[j + 1][0] - 1 if j + 1 < len(runs) else len(t) - 1
            onset = motion_onset(raw, valid, a, earliest, cfg.fit_until_m, lookback, fps)
            end = motion_end(raw, valid, b, latest, cfg.fit_until_m, lookback, fps)
            grasp, release = math.ceil(onset - 1e-6), math.floor(end + 1e-6)
            if release <= grasp or t[release] - t[grasp] < cfg.min_hold_s:
                continue
            contact = wrist[max(0, grasp - frames(cfg.contact_s, fps) + 1) : grasp + 1]
            touchdowns = _touchdowns(track, grasp, release, fps, cfg)
            holds.append(Hold(name, grasp, release, median_pose(contact), onset, end, touchdowns))
    return sorted(holds, key=lambda h: h.grasp_frame)
