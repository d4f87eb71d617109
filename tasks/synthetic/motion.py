"""Minimum-jerk trajectories and a scripted, human-like pick-and-place of one object.

The script runs rest -> reach -> pre-grasp -> grasp (fingers close at contact) -> carried moves
(lift, transport along a raised arc, place or pour) -> release (fingers open) -> retreat ->
rest. While the object is held it is the object's pose that is scripted; the wrist follows it
through the constant ``T_hand_object`` taken at the grasp, so the object moves rigidly with
the hand from the grasp frame to the release frame and stands still outside them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from tasks.synthetic.hand import HandModel


def min_jerk(s: float) -> float:
    """The minimum-jerk phase ``10 s^3 - 15 s^4 + 6 s^5`` of a linear phase ``s`` in [0, 1]."""
    s = float(np.clip(s, 0.0, 1.0))
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def slerp(q0: NDArray[np.float64], q1: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """Spherical interpolation of unit wxyz quaternions, along the shorter arc."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + s * (q1 - q0)
        return np.asarray(q / np.linalg.norm(q))
    theta = np.arccos(dot)
    q = (np.sin((1.0 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)
    return np.asarray(q / np.linalg.norm(q))


def interpolate_pose(start: Pose, end: Pose, s: float, arc_m: float = 0.0) -> Pose:
    """Minimum-jerk pose at linear phase ``s``, the path raised by ``arc_m`` at its midpoint."""
    phase = min_jerk(s)
    position = (1.0 - phase) * start.position + phase * end.position
    position = position + np.array([0.0, 0.0, arc_m * np.sin(np.pi * phase)])
    return Pose(position, slerp(start.quat_wxyz, end.quat_wxyz, phase))


@dataclass(frozen=True)
class HeldMove:
    """Carry the held object to ``T_world_object_end`` in ``duration_s``.

    The pose interpolated is that of the frame at ``pivot_object_m`` (object frame), so a move
    that keeps the pivot in place rotates the object about it (e.g. a pour about the spout).
    """

    duration_s: float
    T_world_object_end: Pose
    arc_m: float = 0.0
    pivot_object_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.duration_s <= 0.0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")


@dataclass(frozen=True)
class PhaseDurations:
    """Seconds spent in each hand-only phase of the script."""

    rest_s: float = 0.5
    reach_s: float = 1.2
    approach_s: float = 0.6
    close_s: float = 0.4
    release_s: float = 0.4
    retreat_s: float = 0.6
    return_s: float = 1.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if value <= 0.0:
                raise ValueError(f"{name} must be > 0, got {value}")

    def scaled(self, factor: float) -> PhaseDurations:
        return PhaseDurations(**{k: v * factor for k, v in vars(self).items()})


@dataclass(frozen=True)
class PickPlaceScript:
    """One pick-and-place: the wrist poses at rest and at the grasp, and the carried moves."""

    object_name: str
    T_world_object_start: Pose
    T_world_wrist_rest: Pose
    T_world_wrist_grasp: Pose
    width_m: float
    held_moves: tuple[HeldMove, ...]
    durations: PhaseDurations = field(default_factory=PhaseDurations)
    approach_m: float = 0.08  # pre-grasp: this far back along the hand's -z
    retreat_m: float = 0.10  # after release: back along the hand's -z, and up by half of it
    reach_arc_m: float = 0.08
    static_objects: Mapping[str, Pose] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.held_moves:
            raise ValueError("held_moves must hold at least one move, got none")
        if self.object_name in self.static_objects:
            raise ValueError(f"object {self.object_name!r} is both held and static")


@dataclass(frozen=True)
class Tracks:
    """Clean tracks of a script, and the frames where each held object is grasped and let go."""

    t: NDArray[np.float64]  # (T,) s
    keypoints: NDArray[np.float64]  # (T, 21, 3) world frame
    wrist_pose: NDArray[np.float64]  # (T, 7)
    object_poses: dict[str, NDArray[np.float64]]  # name -> (T, 7)
    closure: NDArray[np.float64]  # (T,) in [0, 1]
    grasp_frame: dict[str, int]  # first frame the object moves with the hand
    release_frame: dict[str, int]  # last frame the object moves with the hand


@dataclass(frozen=True)
class _Segment:
    duration_s: float
    start: Pose
    end: Pose
    arc_m: float
    closure: tuple[float, float]
    held: bool
    pivot: Pose


def _back_off(T_world_wrist: Pose, distance_m: float, up_m: float = 0.0) -> Pose:
    back = T_world_wrist @ Pose(np.array([0.0, 0.0, -distance_m]))
    return Pose(back.position + np.array([0.0, 0.0, up_m]), back.quat_wxyz)


def _segments(script: PickPlaceScript) -> tuple[list[_Segment], Pose]:
    d, none = script.durations, Pose()
    rest, grasp = script.T_world_wrist_rest, script.T_world_wrist_grasp
    pre = _back_off(grasp, script.approach_m)
    segs = [
        _Segment(d.rest_s, rest, rest, 0.0, (0.0, 0.0), False, none),
        _Segment(d.reach_s, rest, pre, script.reach_arc_m, (0.0, 0.3), False, none),
        _Segment(d.approach_s, pre, grasp, 0.0, (0.3, 0.5), False, none),  # pre-shaping
        _Segment(d.close_s, grasp, grasp, 0.0, (0.5, 1.0), False, none),
    ]
    T_object = script.T_world_object_start
    for move in script.held_moves:
        pivot = Pose(np.array(move.pivot_object_m))
        segs.append(
            _Segment(move.duration_s, T_object, move.T_world_object_end, move.arc_m, (1.0, 1.0),
                     True, pivot)
        )  # fmt: skip
        T_object = move.T_world_object_end
    T_hand_object = grasp.inverse() @ script.T_world_object_start
    let_go = T_object @ T_hand_object.inverse()
    away = _back_off(let_go, script.retreat_m, 0.5 * script.retreat_m)
    segs += [
        _Segment(d.release_s, let_go, let_go, 0.0, (1.0, 0.4), False, none),
        _Segment(d.retreat_s, let_go, away, 0.0, (0.4, 0.2), False, none),
        _Segment(d.return_s, away, rest, script.reach_arc_m, (0.2, 0.0), False, none),
        _Segment(d.rest_s, rest, rest, 0.0, (0.0, 0.0), False, none),
    ]
    return segs, T_hand_object


def pick_and_place(script: PickPlaceScript, fps: float, hand: HandModel) -> Tracks:
    """Sample ``script`` at ``fps``: hand keypoints, wrist and object poses, grasp ground truth."""
    if fps <= 0.0:
        raise ValueError(f"fps must be > 0, got {fps}")
    segs, T_hand_object = _segments(script)
    ends = np.cumsum([s.duration_s for s in segs])
    t = np.arange(int(np.floor(ends[-1] * fps)) + 1) / fps
    index = np.minimum(np.searchsorted(ends, t, side="right"), len(segs) - 1)
    held_ids = [i for i, s in enumerate(segs) if s.held]
    t_grasp, t_release = ends[held_ids[0] - 1], ends[held_ids[-1]]
    grasp_frame = int(np.searchsorted(t, t_grasp - 1e-9))
    release_frame = int(np.searchsorted(t, t_release + 1e-9) - 1)
    n = len(t)
    keypoints, wrist = np.zeros((n, 21, 3)), np.zeros((n, 7))
    held_pose, closure = np.zeros((n, 7)), np.zeros(n)
    T_object_end = script.held_moves[-1].T_world_object_end
    for k in range(n):
        seg = segs[index[k]]
        s = (t[k] - (ends[index[k]] - seg.duration_s)) / seg.duration_s
        if seg.held:
            control = interpolate_pose(seg.start @ seg.pivot, seg.end @ seg.pivot, s, seg.arc_m)
            T_world_object = control @ seg.pivot.inverse()
            T_world_wrist = T_world_object @ T_hand_object.inverse()
        else:
            T_world_object = script.T_world_object_start if k < grasp_frame else T_object_end
            T_world_wrist = interpolate_pose(seg.start, seg.end, s, seg.arc_m)
        c0, c1 = seg.closure
        closure[k] = c0 + (c1 - c0) * min_jerk(s)
        wrist[k] = T_world_wrist.as_array()
        held_pose[k] = T_world_object.as_array()
        keypoints[k] = hand.keypoints(T_world_wrist, closure[k], script.width_m)
    objects = {name: np.tile(p.as_array(), (n, 1)) for name, p in script.static_objects.items()}
    objects[script.object_name] = held_pose
    return Tracks(
        t=t,
        keypoints=keypoints,
        wrist_pose=wrist,
        object_poses=objects,
        closure=closure,
        grasp_frame={script.object_name: grasp_frame},
        release_frame={script.object_name: release_frame},
    )
