"""Minimum-jerk trajectories and a scripted, human-like pick-and-place of one object.

The script runs rest -> reach -> pre-grasp -> grasp (fingers close at contact) -> carried moves
(lift, transport along a raised arc, place or pour) -> release (fingers open) -> retreat ->
rest. While the object is held it is the object's pose that is scripted; the wrist follows it
through the constant ``T_hand_object`` taken at the grasp, so the object moves rigidly with
the hand from the grasp frame to the release frame and stands still outside them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
    resting: bool = False  # the object stands on a support, still held (a touch-down)

    def __post_init__(self) -> None:
        if self.duration_s <= 0.0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")


def lifted(pose: Pose, dz_m: float) -> Pose:
    return Pose(pose.position + np.array([0.0, 0.0, dz_m]), pose.quat_wxyz)


def place_moves(
    start: Pose, target: Pose, lift_m: float, arc_m: float, scale: float, above_m: float = 0.08
) -> tuple[HeldMove, HeldMove, HeldMove]:
    """Lift ``lift_m`` straight up, carry along a raised arc to ``above_m`` over ``target``,
    and lower onto it (0.6, 1.4 and 0.7 s times ``scale``)."""
    return (
        HeldMove(0.6 * scale, lifted(start, lift_m)),
        HeldMove(1.4 * scale, lifted(target, above_m), arc_m),
        HeldMove(0.7 * scale, target),
    )


def tilt_about(
    pose: Pose, pivot_object_m: tuple[float, float, float], axis: NDArray, angle_rad: float
) -> Pose:
    """``pose`` turned by ``angle_rad`` about the world ``axis`` (unit) through its point at
    ``pivot_object_m`` (object frame), which stays in place."""
    pivot = pose.transform_points(np.array([pivot_object_m]))[0]
    q = np.array([np.cos(angle_rad / 2), *(np.sin(angle_rad / 2) * np.asarray(axis))])
    tilted = Pose(quat_wxyz=q) @ Pose(quat_wxyz=pose.quat_wxyz)
    return Pose(pivot - tilted.rotation_matrix() @ np.array(pivot_object_m), tilted.quat_wxyz)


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
class TrueHold:
    """When one hold of a script really happened (frames of its sampled track)."""

    object_name: str
    grasp_frame: int  # first frame the object moves with the hand
    release_frame: int  # last frame the object moves with the hand
    touchdowns: tuple[tuple[int, int], ...] = ()  # inclusive windows resting on a support


@dataclass(frozen=True)
class Tracks:
    """Clean tracks of a script, and the frames where each held object is grasped and let go."""

    t: NDArray[np.float64]  # (T,) s
    keypoints: NDArray[np.float64]  # (T, 21, 3) world frame
    wrist_pose: NDArray[np.float64]  # (T, 7)
    object_poses: dict[str, NDArray[np.float64]]  # name -> (T, 7)
    closure: NDArray[np.float64]  # (T,) in [0, 1]
    grasp_frame: dict[str, int]  # first frame each object moves with the hand (its first hold)
    release_frame: dict[str, int]  # last frame each object moves with the hand (its last hold)
    holds: tuple[TrueHold, ...] = ()  # every hold, in time order


@dataclass(frozen=True)
class _Segment:
    duration_s: float
    start: Pose
    end: Pose
    arc_m: float
    closure: tuple[float, float]
    width_m: float
    held: str | None = None  # the object carried over this segment
    pivot: Pose = field(default_factory=Pose)
    T_hand_object: Pose = field(default_factory=Pose)
    resting: bool = False


def _back_off(T_world_wrist: Pose, distance_m: float, up_m: float = 0.0) -> Pose:
    back = T_world_wrist @ Pose(np.array([0.0, 0.0, -distance_m]))
    return Pose(back.position + np.array([0.0, 0.0, up_m]), back.quat_wxyz)


def _hold_segments(
    script: PickPlaceScript, T_world_wrist_from: Pose
) -> tuple[list[_Segment], Pose]:
    """Reach from ``T_world_wrist_from`` to the script's grasp, carry, let go and retreat;
    the wrist pose the retreat ends at."""
    d, w = script.durations, script.width_m
    grasp = script.T_world_wrist_grasp
    pre = _back_off(grasp, script.approach_m)
    segs = [
        _Segment(d.reach_s, T_world_wrist_from, pre, script.reach_arc_m, (0.0, 0.3), w),
        _Segment(d.approach_s, pre, grasp, 0.0, (0.3, 0.5), w),  # pre-shaping
        _Segment(d.close_s, grasp, grasp, 0.0, (0.5, 1.0), w),
    ]
    T_object = script.T_world_object_start
    T_hand_object = grasp.inverse() @ T_object
    for move in script.held_moves:
        segs.append(
            _Segment(move.duration_s, T_object, move.T_world_object_end, move.arc_m, (1.0, 1.0),
                     w, script.object_name, Pose(np.array(move.pivot_object_m)), T_hand_object,
                     move.resting)
        )  # fmt: skip
        T_object = move.T_world_object_end
    let_go = T_object @ T_hand_object.inverse()
    away = _back_off(let_go, script.retreat_m, 0.5 * script.retreat_m)
    segs += [
        _Segment(d.release_s, let_go, let_go, 0.0, (1.0, 0.4), w),
        _Segment(d.retreat_s, let_go, away, 0.0, (0.4, 0.2), w),
    ]
    return segs, away


def _frames(t: NDArray[np.float64], t0: float, t1: float) -> tuple[int, int]:
    """First frame at or after ``t0`` and last at or before ``t1``."""
    return int(np.searchsorted(t, t0 - 1e-9)), int(np.searchsorted(t, t1 + 1e-9) - 1)


def _true_holds(segs: list[_Segment], ends: NDArray, t: NDArray) -> tuple[TrueHold, ...]:
    holds: list[TrueHold] = []
    touchdowns: list[tuple[int, int]] = []
    first = None
    for i, seg in enumerate(segs):
        if seg.held is None:
            continue
        first = ends[i - 1] if first is None else first
        if seg.resting:
            touchdowns.append(_frames(t, ends[i] - seg.duration_s, ends[i]))
        if i + 1 == len(segs) or segs[i + 1].held != seg.held:
            grasp, release = _frames(t, first, ends[i])
            holds.append(TrueHold(seg.held, grasp, release, tuple(touchdowns)))
            first, touchdowns = None, []
    return tuple(holds)


def _sample(
    segs: list[_Segment], fps: float, hand: HandModel, objects: Mapping[str, Pose]
) -> Tracks:
    if fps <= 0.0:
        raise ValueError(f"fps must be > 0, got {fps}")
    ends = np.cumsum([s.duration_s for s in segs])
    t = np.arange(int(np.floor(ends[-1] * fps)) + 1) / fps
    index = np.minimum(np.searchsorted(ends, t, side="right"), len(segs) - 1)
    n = len(t)
    keypoints, wrist, closure = np.zeros((n, 21, 3)), np.zeros((n, 7)), np.zeros(n)
    state = dict(objects)  # every object's pose while no hand carries it
    poses: dict[str, NDArray[np.float64]] = {name: np.zeros((n, 7)) for name in objects}
    for i, seg in enumerate(segs):
        frames = np.flatnonzero(index == i)
        for name, pose in state.items():
            poses[name][frames] = pose.as_array()
        c0, c1 = seg.closure
        kp_hand = hand.keypoints_hand(c0, seg.width_m) if c0 == c1 else None
        for k in frames:
            s = (t[k] - (ends[i] - seg.duration_s)) / seg.duration_s
            if seg.held is not None:
                control = interpolate_pose(seg.start @ seg.pivot, seg.end @ seg.pivot, s, seg.arc_m)
                T_world_object = control @ seg.pivot.inverse()
                T_world_wrist = T_world_object @ seg.T_hand_object.inverse()
                poses[seg.held][k] = T_world_object.as_array()
            else:
                T_world_wrist = interpolate_pose(seg.start, seg.end, s, seg.arc_m)
            closure[k] = c0 + (c1 - c0) * min_jerk(s)
            wrist[k] = T_world_wrist.as_array()
            keypoints[k] = (
                hand.keypoints(T_world_wrist, closure[k], seg.width_m)
                if kp_hand is None
                else T_world_wrist.transform_points(kp_hand)
            )
        if seg.held is not None:
            state[seg.held] = seg.end
    holds = _true_holds(segs, ends, t)
    grasp_frame: dict[str, int] = {}
    release_frame: dict[str, int] = {}
    for hold in holds:
        grasp_frame.setdefault(hold.object_name, hold.grasp_frame)
        release_frame[hold.object_name] = hold.release_frame
    return Tracks(t, keypoints, wrist, poses, closure, grasp_frame, release_frame, holds)


def pick_and_place(script: PickPlaceScript, fps: float, hand: HandModel) -> Tracks:
    """Sample ``script`` at ``fps``: hand keypoints, wrist and object poses, grasp ground truth."""
    return pick_sequence((script,), fps, hand)


def pick_sequence(
    scripts: Sequence[PickPlaceScript],
    fps: float,
    hand: HandModel,
    T_world_wrist_end: Pose | None = None,
    end_arc_m: float | None = None,
) -> Tracks:
    """Several holds in a row: rest at the first script's rest pose, then each script's reach
    (from where the previous one's retreat ended), carry, release and retreat; then the wrist
    goes to ``T_world_wrist_end`` (default: the first rest pose) and rests there.

    Each script's ``static_objects`` name the poses of objects it does not carry, before any
    script moves them; a later script's ``T_world_object_start`` must be where that object
    was left.
    """
    if not scripts:
        raise ValueError("scripts must hold at least one script, got none")
    first, last = scripts[0], scripts[-1]
    rest = first.T_world_wrist_rest
    objects: dict[str, Pose] = {}
    for script in scripts:
        for name, pose in script.static_objects.items():
            objects.setdefault(name, pose)
        objects.setdefault(script.object_name, script.T_world_object_start)
    d, w = first.durations, first.width_m
    segs = [_Segment(d.rest_s, rest, rest, 0.0, (0.0, 0.0), w)]
    T_wrist = rest
    for script in scripts:
        hold_segs, T_wrist = _hold_segments(script, T_wrist)
        segs += hold_segs
    end = rest if T_world_wrist_end is None else T_world_wrist_end
    arc = last.reach_arc_m if end_arc_m is None else end_arc_m
    d, w = last.durations, last.width_m
    segs += [
        _Segment(d.return_s, T_wrist, end, arc, (0.2, 0.0), w),
        _Segment(d.rest_s, end, end, 0.0, (0.0, 0.0), w),
    ]
    return _sample(segs, fps, hand, objects)
