"""Object-centric transfer: the demonstration moved, segment by segment, with its objects.

Given where each object went (a rigid transform per object, ``Rigid.between(old, new)``),
every frame of the demonstration gets one rigid transform (world frame):

- before the first reach: none (frame 0 is unchanged);
- each window of ``segments`` gets the transform of the object it is relative to: the
  approach, grasp and lift that of the held object, a pour that of the receiver, the lowering,
  release and retreat that of the support (none when it is put on the table);
- between two windows the transform is blended (``rigid.blend``, smoothstep in time), about
  the palm outside a hold and about the held object inside one.

The hand (keypoints and wrist) takes the frame's transform. A held object takes the same one
while it is held, so the grasp stays rigid; any object at rest takes the transform of where it
rests (its own, or its support's once it is put down). Validity masks and times are kept.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from retarget.augment.rigid import Rigid, RigidTrack, blend, smoothstep
from retarget.augment.segments import HoldSegments
from retarget.events.contact import palm_centres

MIN_BLEND_S = 0.3  # the shortest blend between two windows


@dataclass(frozen=True)
class _Window:
    """Frames ``start`` .. ``end`` (inclusive) take ``rigid``. To make room for a blend the
    window may start as late as ``keep[0]`` and end as early as ``keep[1]``."""

    start: int
    end: int
    rigid: Rigid
    keep: tuple[int, int]


@dataclass(frozen=True)
class Transfer:
    """The per-frame transforms of one variant."""

    hand: RigidTrack
    objects: dict[str, RigidTrack]


def plan_transfer(
    cleaned: Demo, segments: tuple[HoldSegments, ...], moves: Mapping[str, Rigid]
) -> Transfer:
    """The transforms for ``moves`` (object -> transform of its start pose; objects left out
    stay); ``cleaned`` is the events' filtered demo, whose palm and object tracks are the
    blending pivots."""
    n = cleaned.num_frames
    current = {name: moves.get(name, Rigid.identity()) for name in cleaned.object_poses}
    pivots = palm_centres(cleaned.hand_keypoints)
    first = segments[0].reach_start if segments else n
    windows = [_Window(0, max(first - 1, 0), Rigid.identity(), (0, 0))]
    objects = {name: RigidTrack.constant(r, n) for name, r in current.items()}
    for seg in segments:
        held = seg.object_name
        pivots[seg.grasp_frame : seg.release_frame + 1] = cleaned.object_poses[held][
            seg.grasp_frame : seg.release_frame + 1, :3
        ]
        g, r = seg.grasp_frame, seg.release_frame
        windows.append(_Window(seg.approach_start, seg.lift_end, current[held], (g, g)))
        if seg.pour is not None and seg.receiver is not None:
            mid = (seg.pour[0] + seg.pour[1]) // 2
            windows.append(_Window(*seg.pour, current[seg.receiver], (mid, mid)))
        placed = current[seg.support] if seg.support is not None else Rigid.identity()
        windows.append(_Window(seg.lower_start, seg.place_end, placed, (r, r)))
        current[held] = placed
    hand = _blend_windows(_make_room(windows, n, round(MIN_BLEND_S * cleaned.fps)), pivots, n)
    for seg in segments:  # the held object moves with the hand, then rests where it was put
        track = objects[seg.object_name]
        g, r = seg.grasp_frame, seg.release_frame
        track.quat[g : r + 1], track.trans[g : r + 1] = hand.quat[g : r + 1], hand.trans[g : r + 1]
        track.quat[r + 1 :], track.trans[r + 1 :] = hand.quat[r], hand.trans[r]
    return Transfer(hand, objects)


def apply_transfer(demo: Demo, transfer: Transfer, source: str) -> Demo:
    """``demo`` with every track moved by ``transfer``; masks, times and fps kept."""
    return replace(
        demo,
        hand_keypoints=transfer.hand.apply_points(demo.hand_keypoints),
        wrist_pose=transfer.hand.apply_poses(demo.wrist_pose),
        object_poses={
            name: transfer.objects[name].apply_poses(poses)
            for name, poses in demo.object_poses.items()
        },
        hand_valid=demo.hand_valid.copy(),
        object_valid={name: v.copy() for name, v in demo.object_valid.items()},
        source=source,
    )


def _make_room(windows: list[_Window], n: int, min_blend: int) -> list[_Window]:
    """The windows clipped to the demo, without overlaps, and at least ``min_blend`` frames
    apart where their ``keep`` ranges allow: a window ends earlier, then the next starts
    later."""
    out: list[_Window] = []
    for w in windows:
        start, end = min(w.start, n - 1), min(max(w.end, w.start), n - 1)
        if out:
            prev = out[-1]
            start = max(start, prev.end + 1)
            if start > n - 1:
                break  # the demo ended before this window began
            short = min_blend - (start - prev.end - 1)
            if short > 0:
                prev_end = max(prev.end - short, min(prev.keep[1], prev.end), prev.start)
                out[-1] = replace(prev, end=prev_end)
                short -= prev.end - prev_end
            if short > 0:
                start = min(start + short, max(w.keep[0], start))
            end = max(end, start)
        out.append(replace(w, start=start, end=end))
    return out


def _blend_windows(windows: list[_Window], pivots: NDArray[np.float64], n: int) -> RigidTrack:
    """Each window's transform over its frames, smoothstep blends in the gaps between them,
    and the last window's transform to the end."""
    quat, trans = np.empty((n, 4)), np.empty((n, 3))
    for prev, w in pairwise(windows):
        frames = np.arange(prev.end + 1, w.start)
        s = smoothstep((frames - prev.end) / (w.start - prev.end))
        quat[frames], trans[frames] = blend(prev.rigid, w.rigid, s, pivots[frames])
    for w in windows:
        quat[w.start : w.end + 1], trans[w.start : w.end + 1] = w.rigid.quat, w.rigid.trans
    last = windows[-1]
    quat[last.end + 1 :], trans[last.end + 1 :] = last.rigid.quat, last.rigid.trans
    return RigidTrack(quat, trans)
