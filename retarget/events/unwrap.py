"""Undo a single-view tracker's brief 180-degree flips about an object's up axis.

A tracker that loses sight of what makes an object asymmetric (a mug's handle behind the mug
or the hand) can report the object turned half a turn about its own up axis for a few
frames, then turned back. A real object does not turn half a turn in one frame, and a robot
that copied it would spin the object in its gripper.

``flip_labels`` chooses, for every tracked frame, the tracked pose or that pose turned half a
turn about the up axis, so that the track turns as little as possible from frame to frame
(the sum of the rotation angles between consecutive frames), paying ``2 pi / (max_flip_s *
fps)`` for each turned frame: a two-state Viterbi pass. A flip that comes back within
``max_flip_s`` is cheaper to undo (its frames) than to keep (its two half-turn jumps), and a
flip that never comes back is kept once it lasts more than half of that. A real turn, however
fast a hand makes it, is gradual from frame to frame and costs nothing to keep. Position
spikes are ``filtering.remove_spikes``'s job.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.pose import quat_mul
from retarget.events.frames import demo_rate
from tasks.poses import quat_angle

MAX_FLIP_S = 2.0  # a flip that comes back later than this is taken for two real turns
HALF_TURN_Z = np.array([0.0, 0.0, 0.0, 1.0])  # wxyz: pi about the object's own z (up) axis


def flip_labels(
    quat: NDArray[np.float64], valid: NDArray[np.bool_], fps: float, max_flip_s: float = MAX_FLIP_S
) -> NDArray[np.bool_]:
    """Which frames of a ``(T, 4)`` wxyz track to turn half a turn about the up axis."""
    frames = np.flatnonzero(valid)
    out = np.zeros(len(quat), dtype=bool)
    if len(frames) < 3:
        return out
    q = quat[frames] / np.linalg.norm(quat[frames], axis=1, keepdims=True)
    options = np.stack([q, quat_mul(q, HALF_TURN_Z)], axis=1)  # (K, 2, 4)
    per_frame = 2.0 * np.pi / max(max_flip_s * fps, 1.0)
    # step[k, a, b]: the rotation from option a at frame k to option b at frame k + 1
    step = quat_angle(options[:-1, :, None], options[1:, None, :])
    cost = np.array([0.0, per_frame])
    back = np.zeros((len(q), 2), dtype=np.intp)
    for k in range(1, len(q)):
        total = cost[:, None] + step[k - 1]  # (from, to)
        back[k] = np.argmin(total, axis=0)
        cost = total[back[k], [0, 1]] + np.array([0.0, per_frame])
    label = int(np.argmin(cost))
    for k in range(len(q) - 1, -1, -1):
        out[frames[k]] = bool(label)
        label = int(back[k, label])
    return out


def unwrap_flips(demo: Demo, max_flip_s: float = MAX_FLIP_S) -> tuple[Demo, dict[str, int]]:
    """``demo`` with every object's brief half-turn flips undone, and the tracked frames
    changed per object (only objects with a change are listed)."""
    fps = demo_rate(demo.t)
    poses = {}
    changed: dict[str, int] = {}
    for name, pose in demo.object_poses.items():
        turn = flip_labels(pose[:, 3:], demo.object_valid[name], fps, max_flip_s)
        if not turn.any():
            poses[name] = pose
            continue
        fixed = pose.copy()
        fixed[turn, 3:] = quat_mul(pose[turn, 3:], HALF_TURN_Z)
        poses[name] = fixed
        changed[name] = int(turn.sum())
    return replace(demo, object_poses=poses), changed
