"""The demonstration cut at its holds into segments, each tied to the object it is about.

For every hold (``retarget.events``) of object O:

- **reach** (from the motion onset to the grasp): its last ``approach_m`` before the grasp,
  the grasp and the lift (while O is within ``settle_m`` horizontally of where it was picked
  up) are relative to O;
- **pour** (a pause of the held object in the air, ``tasks.poses.find_dwell``, next to
  another object, with the tilting in and out while the object's top stays within
  ``settle_m`` of where it paused): relative to that object, the receiver;
- **place** (the lowering, while O is within ``settle_m`` of where it was put down, the
  release and what follows until the next reach): relative to the object O ends on (its
  support: a plate, a cup) or to the table (the world) when it ends on the table.

Frames between two of these windows belong to neither; the transfer blends across them.
Frames are indices into the demonstration (inclusive).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from retarget.augment.footprint import Extent
from retarget.events.contact import palm_centres
from retarget.events.phases import Events
from tasks.poses import find_dwell, resting_pose

SUPPORT_TOL_M = 0.02  # a placed object stands on another whose top is this level with its bottom
RECEIVER_REACH_M = 0.10  # a pause this close to another object's top is a pour into it
PLACE_WINDOW_S = 0.3  # the place pose is read over this long after the release


@dataclass(frozen=True)
class HoldSegments:
    """One hold's windows and the objects they are relative to."""

    object_name: str
    reach_start: int  # the hand starts moving towards the object
    approach_start: int  # from here to ``lift_end``: relative to the object
    grasp_frame: int
    lift_end: int
    pour: tuple[int, int] | None  # relative to ``receiver``
    receiver: str | None
    lower_start: int  # from here to ``place_end``: relative to ``support`` (None: the world)
    release_frame: int
    place_end: int  # the frame before the next hold's reach starts (or the last frame)
    support: str | None

    def describe(self) -> dict[str, object]:
        return {
            "object": self.object_name,
            "frames": {
                "reach_start": self.reach_start,
                "approach_start": self.approach_start,
                "grasp": self.grasp_frame,
                "lift_end": self.lift_end,
                "pour": list(self.pour) if self.pour is not None else None,
                "lower_start": self.lower_start,
                "release": self.release_frame,
                "place_end": self.place_end,
            },
            "receiver": self.receiver,
            "support": self.support,
        }


def segment_holds(
    events: Events,
    extents: Mapping[str, Extent],
    *,
    approach_m: float,
    settle_m: float,
) -> tuple[HoldSegments, ...]:
    """The segments of every hold of ``events`` (its cleaned demo); ``extents`` by object."""
    demo = events.cleaned
    palm = palm_centres(demo.hand_keypoints)
    reach_starts = [p.start_frame for p in events.phases if p.kind == "grasp"]
    last = demo.num_frames - 1
    out = []
    for k, hold in enumerate(events.holds):
        g, r = hold.grasp_frame, hold.release_frame
        path = demo.object_poses[hold.object_name][:, :3]
        reach_start = min(reach_starts[k], g)
        near = np.linalg.norm(palm[reach_start : g + 1] - palm[g], axis=1) <= approach_m
        approach_start = reach_start + _start_of_last_run(near)
        lift_end = g + _run_length(_horizontal(path[g : r + 1] - path[g]) <= settle_m) - 1
        lowering = _horizontal(path[g : r + 1] - path[r]) <= settle_m
        lower_start = max(r - _run_length(lowering[::-1]) + 1, lift_end + 1)
        pour, receiver = _pour(demo, hold.object_name, g, r, extents, settle_m)
        if pour is not None and not (lift_end < pour[0] and pour[1] < lower_start):
            pour, receiver = None, None
        place_end = reach_starts[k + 1] - 1 if k + 1 < len(events.holds) else last
        out.append(
            HoldSegments(
                object_name=hold.object_name,
                reach_start=reach_start,
                approach_start=approach_start,
                grasp_frame=g,
                lift_end=min(lift_end, r),
                pour=pour,
                receiver=receiver,
                lower_start=min(lower_start, r),
                release_frame=r,
                place_end=max(place_end, r),
                support=_support(demo, hold.object_name, r, extents),
            )
        )
    return tuple(out)


def _horizontal(d: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(np.linalg.norm(d[:, :2], axis=1))


def _run_length(mask: NDArray[np.bool_]) -> int:
    """How many leading entries of ``mask`` are True (at least 1: the first frame counts)."""
    off = np.flatnonzero(~mask)
    return max(1, int(off[0]) if len(off) else len(mask))


def _start_of_last_run(mask: NDArray[np.bool_]) -> int:
    """Index where the trailing run of True begins (the last index if it is False)."""
    off = np.flatnonzero(~mask)
    return min(int(off[-1]) + 1, len(mask) - 1) if len(off) else 0


def _others(demo: Demo, name: str, frame: int) -> dict[str, NDArray[np.float64]]:
    return {n: p[frame] for n, p in demo.object_poses.items() if n != name}


def _support(demo: Demo, name: str, release: int, extents: Mapping[str, Extent]) -> str | None:
    """The object ``name`` stands on after ``release`` (None: the table): the one whose
    footprint holds its origin and whose top is level with its bottom."""
    track = demo.object_poses[name]
    after = track[release + 1 : release + 1 + round(PLACE_WINDOW_S * demo.fps)]
    window = after if len(after) else track[max(0, release - 3) : release + 1]
    place = resting_pose(window).position
    bottom = place[2] + extents[name].bottom_m
    best, best_gap = None, np.inf
    for other, pose in _others(demo, name, min(release + 1, demo.num_frames - 1)).items():
        ext = extents.get(other)
        if ext is None or np.hypot(*(place[:2] - pose[:2])) > ext.radius_m:
            continue
        gap = abs(pose[2] + ext.top_m - bottom)
        if gap <= SUPPORT_TOL_M and gap < best_gap:
            best, best_gap = other, gap
    return best


def _pour(
    demo: Demo,
    name: str,
    grasp: int,
    release: int,
    extents: Mapping[str, Extent],
    settle_m: float,
) -> tuple[tuple[int, int] | None, str | None]:
    """The held object's pause in the air, widened to every frame its top (a spout) stays
    within ``settle_m`` of where it paused (the tilting in and out), and the object it
    pauses over."""
    track = demo.object_poses[name]
    dwell = find_dwell(track[grasp : release + 1], demo.fps)
    if dwell is None:
        return None, None
    ext = extents[name]
    axis = _z_axes(track[grasp : release + 1])
    bottom = track[grasp : release + 1, :3] + ext.bottom_m * axis
    top = track[grasp : release + 1, :3] + ext.top_m * axis
    a, b = dwell
    paused = np.median(top[a : b + 1], axis=0)
    near = np.linalg.norm(top - paused, axis=1) <= settle_m
    while a > 0 and near[a - 1]:
        a -= 1
    while b < len(near) - 1 and near[b + 1]:
        b += 1
    mid = (dwell[0] + dwell[1]) // 2
    best, best_d = None, np.inf
    for other, other_pose in _others(demo, name, grasp + mid).items():
        other_ext = extents.get(other)
        if other_ext is None:
            continue
        rim = other_pose[:3] + np.array([0.0, 0.0, other_ext.top_m])
        d = _segment_distance(bottom[mid], top[mid], rim)
        if d <= other_ext.radius_m + RECEIVER_REACH_M and d < best_d:
            best, best_d = other, d
    return ((grasp + a, grasp + b), best) if best is not None else (None, None)


def _z_axes(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = (poses[:, i] for i in range(3, 7))
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def _segment_distance(a: NDArray[np.float64], b: NDArray[np.float64], p: NDArray[np.float64]
                      ) -> float:  # fmt: skip
    ab = b - a
    s = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + s * ab - p))
