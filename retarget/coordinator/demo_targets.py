"""What the coordinator takes from a demonstration: where things start, the demonstrated
paths of each hold, and where the held object was put down.

Poses read off a noisy track are robust estimates over a few frames (``tasks.poses``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.pose import Pose
from retarget.events.phases import Events
from retarget.hand_gripper import HandGripperConfig, hand_to_gripper
from tasks.poses import find_dwell, resting_pose, robust_pose, tilt_rad

POSE_WINDOW = 9  # frames a resting pose is estimated over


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
    held_s: float = 0.0  # how long the person held the object (grasp to release)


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
                held_s=(hold.release_frame - hold.grasp_frame) / demo.fps,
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


def _grasp_phases(events: Events) -> list[tuple[int, int]]:
    return [(p.start_frame, p.end_frame) for p in events.phases if p.kind == "grasp"]
