"""What the coordinator takes from a demonstration: where things start, the demonstrated
paths of each hold, and where the held object was put down.

Poses read off a noisy track are robust estimates over a few frames: the median position and
the medoid orientation (the frame rotation closest to all others), which ignores short
symmetric flips of the tracker. Objects that rest on a surface are snapped upright.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import uniform_filter1d

from demobridge_env.demo import Demo
from demobridge_env.pose import Pose
from retarget.events.phases import Events
from retarget.hand_gripper import HandGripperConfig, hand_to_gripper
from tasks.common import yaw_pose

DWELL_MPS = 0.03  # a held object slower than this ...
DWELL_RADPS = 0.3  # ... and turning slower than this ...
DWELL_SMOOTH_FRAMES = 9
DWELL_MIN_S = 0.4  # ... for this long, away from both ends of the hold, is a dwell (a pour)
UPRIGHT_SNAP_RAD = np.deg2rad(20.0)  # resting poses tilted less than this are made upright
POSE_WINDOW = 9  # frames a resting pose is estimated over


def quat_angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation angle between unit quaternions (broadcasting over leading axes)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def robust_pose(poses: NDArray[np.float64]) -> Pose:
    """Median position and medoid orientation of ``(N, 7)`` pose rows."""
    quats = poses[:, 3:]
    spread = quat_angle(quats[:, None, :], quats[None, :, :]).sum(axis=1)
    return Pose(np.median(poses[:, :3], axis=0), quats[int(np.argmin(spread))])


def tilt_rad(pose: Pose) -> float:
    return float(np.arccos(np.clip(pose.rotation_matrix()[2, 2], -1.0, 1.0)))


def upright(pose: Pose) -> Pose:
    """The same position and heading with the object's z axis vertical."""
    R = pose.rotation_matrix()
    if abs(R[2, 0]) < 0.9:  # the x axis is far from vertical: its heading is the yaw
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:
        yaw = float(np.arctan2(R[1, 1], R[0, 1])) - np.pi / 2
    x, y, z = pose.position
    return yaw_pose(float(x), float(y), float(z), yaw)


def resting_pose(poses: NDArray[np.float64]) -> Pose:
    pose = robust_pose(poses)
    return upright(pose) if tilt_rad(pose) < UPRIGHT_SNAP_RAD else pose


@dataclass(frozen=True)
class HoldTargets:
    """One demonstrated pick: the object, the paths and the poses the coordinator aims at."""

    object_name: str
    grasp_frame: int
    release_frame: int
    T_world_tcp_at_contact: Pose  # the hand mapped to a gripper pose, at contact
    tcp_reach_path: NDArray[np.float64]  # (N, 7) the mapped hand path of the reach
    object_path: NDArray[np.float64]  # (M, 7) the object's path while held
    T_world_object_place: Pose  # where the object was put down
    peak_tilt_rad: float  # the largest tilt of the object while held (a pour)
    dwell: tuple[int, int] | None  # rows of object_path where the held object paused
    dwell_s: float


@dataclass(frozen=True)
class DemoTargets:
    initial_object_poses: dict[str, Pose]
    holds: tuple[HoldTargets, ...]


def demo_targets(
    events: Events, object_names: tuple[str, ...], hand: HandGripperConfig | None = None
) -> DemoTargets:
    """Targets from extracted ``events``; ``object_names`` are the scene's graspable objects."""
    demo = events.cleaned
    first_grasp: dict[str, int] = {}
    for hold in events.holds:
        first_grasp.setdefault(hold.object_name, hold.grasp_frame)
    initial = initial_object_poses(demo, object_names, first_grasp)
    track = hand_to_gripper(demo.hand_keypoints, hand)
    tcp = np.array([Pose.from_matrix(T).as_array() for T in track.T_world_tcp])
    holds = []
    for hold, phase in zip(events.holds, _grasp_phases(events), strict=True):
        path = demo.object_poses[hold.object_name][hold.grasp_frame : hold.release_frame + 1]
        end = hold.release_frame + 1
        place = resting_pose(demo.object_poses[hold.object_name][max(0, end - 4) : end])
        tilts = np.array([tilt_rad(Pose.from_array(p)) for p in path])
        dwell = find_dwell(path, demo.fps)
        holds.append(
            HoldTargets(
                object_name=hold.object_name,
                grasp_frame=hold.grasp_frame,
                release_frame=hold.release_frame,
                T_world_tcp_at_contact=robust_pose(
                    tcp[max(0, hold.grasp_frame - 2) : hold.grasp_frame + 3]
                ),
                tcp_reach_path=tcp[phase[0] : phase[1] + 1],
                object_path=path,
                T_world_object_place=place,
                peak_tilt_rad=float(np.percentile(tilts, 95)),
                dwell=dwell,
                dwell_s=0.0 if dwell is None else (dwell[1] - dwell[0]) / demo.fps,
            )
        )
    return DemoTargets(initial, tuple(holds))


def initial_object_poses(
    demo: Demo, object_names: tuple[str, ...], first_grasp: dict[str, int]
) -> dict[str, Pose]:
    """Each tracked object's resting pose over the frames before it was first grasped."""
    initial = {}
    for name in object_names:
        if name not in demo.object_poses:
            continue
        stop = max(first_grasp.get(name, POSE_WINDOW), 1)
        window = demo.object_poses[name][max(0, stop - POSE_WINDOW) : stop]
        initial[name] = resting_pose(window)
    return initial


def find_dwell(path: NDArray[np.float64], fps: float) -> tuple[int, int] | None:
    """The longest pause of a held object ``path (N, 7)`` in its middle 80%, or None.

    Speeds are read off a moving average over ``DWELL_SMOOTH_FRAMES`` frames, and turning
    off the object's z axis, which a tracker's symmetric flips about that axis leave alone.
    """
    n = len(path)
    if n < 2 * DWELL_SMOOTH_FRAMES:
        return None
    position = uniform_filter1d(path[:, :3], DWELL_SMOOTH_FRAMES, axis=0, mode="nearest")
    z_axis = np.array([Pose.from_array(p).rotation_matrix()[:, 2] for p in path])
    z_axis = uniform_filter1d(z_axis, DWELL_SMOOTH_FRAMES, axis=0, mode="nearest")
    z_axis /= np.linalg.norm(z_axis, axis=1, keepdims=True)
    speed = np.linalg.norm(np.gradient(position, axis=0), axis=1) * fps
    turn = np.linalg.norm(np.gradient(z_axis, axis=0), axis=1) * fps
    slow = (speed < DWELL_MPS) & (turn < DWELL_RADPS)
    edge = int(0.1 * n)
    slow[:edge] = False
    slow[n - edge :] = False
    best: tuple[int, int] | None = None
    start = None
    for i, still in enumerate(np.append(slow, False)):
        if still and start is None:
            start = i
        elif not still and start is not None:
            if (i - start) / fps >= DWELL_MIN_S and (best is None or i - start > best[1] - best[0]):
                best = (start, i - 1)
            start = None
    return best


def _grasp_phases(events: Events) -> list[tuple[int, int]]:
    return [(p.start_frame, p.end_frame) for p in events.phases if p.kind == "grasp"]
