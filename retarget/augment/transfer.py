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

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from retarget.augment.rigid import Rigid, RigidTrack, blend, smoothstep
from retarget.augment.segments import HoldSegments
from retarget.events.contact import palm_centres


@dataclass(frozen=True)
class _Window:
    start: int
    end: int  # inclusive
    rigid: Rigid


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
    windows = [_Window(0, max(first - 1, 0), Rigid.identity())]
    objects = {name: RigidTrack.constant(r, n) for name, r in current.items()}
    for seg in segments:
        held = seg.object_name
        pivots[seg.grasp_frame : seg.release_frame + 1] = cleaned.object_poses[held][
            seg.grasp_frame : seg.release_frame + 1, :3
        ]
        windows.append(_Window(seg.approach_start, seg.lift_end, current[held]))
        if seg.pour is not None and seg.receiver is not None:
            windows.append(_Window(seg.pour[0], seg.pour[1], current[seg.receiver]))
        placed = current[seg.support] if seg.support is not None else Rigid.identity()
        windows.append(_Window(seg.lower_start, seg.place_end, placed))
        current[held] = placed
    hand = _blend_windows(windows, pivots, n)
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


def _blend_windows(windows: list[_Window], pivots: NDArray[np.float64], n: int) -> RigidTrack:
    quat, trans = np.empty((n, 4)), np.empty((n, 3))
    prev_end = -1
    prev: _Window | None = None
    for w in windows:
        start = min(max(w.start, prev_end + 1), n - 1)
        end = min(max(w.end, start), n - 1)
        if start <= prev_end:
            continue  # the demo ended before this window began
        if prev is not None and start > prev_end + 1:
            frames = np.arange(prev_end + 1, start)
            s = smoothstep((frames - prev_end) / (start - prev_end))
            quat[frames], trans[frames] = blend(prev.rigid, w.rigid, s, pivots[frames])
        quat[start : end + 1] = w.rigid.quat
        trans[start : end + 1] = w.rigid.trans
        prev_end, prev = end, w
    if prev is not None and prev_end < n - 1:
        quat[prev_end + 1 :], trans[prev_end + 1 :] = prev.rigid.quat, prev.rigid.trans
    return RigidTrack(quat, trans)
