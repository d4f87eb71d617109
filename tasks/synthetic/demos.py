"""Seeded synthetic human demonstrations of the DemoBridge tasks, with their ground truth.

``synthetic_demo(task, seed)`` builds the task's scene, samples the initial object poses with
the task's own ``sample_initial_poses(np.random.default_rng(seed))`` and scripts a human hand
(standing on the +x side, opposite the robot at the origin) picking the task's object and
placing it (``mug_on_plate``: the mug on the plate; ``cup_stack``: ``cup_large`` on the rim of
``cup_small``) or pouring from it (``pour_milk``: the carton tilted about a horizontal axis
through its spout over the mug, held, tilted back and set down where it was picked up).

Per seed (from ``np.random.default_rng((seed, 1))``): the overall duration (6-12 s), the hand
size, the rest pose, the grasp style (side or top) and its approach yaw, the lift and arc
heights, the pour angle (95-105 deg) and hold (1.2-1.6 s); and, with probability
``INFEASIBLE_PROBABILITY``, an infeasible grasp: a side grasp approached from the robot's side,
the pre-grasp wrist at x = 0.2 m next to the robot base, recorded as ``infeasible_grasp``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.task import Task
from tasks import cup_stack, mug_on_plate, pour_milk
from tasks.synthetic.hand import HandModel
from tasks.synthetic.layout import yaw_of
from tasks.synthetic.motion import (
    HeldMove,
    PhaseDurations,
    PickPlaceScript,
    lifted,
    pick_and_place,
    place_moves,
    tilt_about,
)
from tasks.synthetic.noise import NoiseModel, apply_noise

TASKS = ("mug_on_plate", "cup_stack", "pour_milk")
GraspStyle = Literal["side", "top"]
INFEASIBLE_PROBABILITY = 0.2
ROBOT_SIDE_PREGRASP_X_M = 0.2
TABLE_CLEARANCE_M = 0.01  # the grasping hand's lowest joint stays this far above the table
_NOMINAL_PLACE_S = 7.9  # script length at duration scale 1 (hand phases + lift/carry/lower)


@dataclass(frozen=True)
class GroundTruth:
    """What the synthetic demo really did."""

    demo: Demo  # the clean demo
    held_object: str
    grasp_frame: dict[str, int]  # first frame each held object moves with the hand
    release_frame: dict[str, int]  # last frame each held object moves with the hand
    grasp_style: GraspStyle
    infeasible_grasp: bool
    T_world_object_target: Pose  # where the held object is placed (pour: set back down)


@dataclass(frozen=True)
class _Held:
    name: str
    width_m: float
    height_m: float


def _task(task: str) -> Task:
    classes: dict[str, type[Task]] = {
        "mug_on_plate": mug_on_plate.MugOnPlate,
        "cup_stack": cup_stack.CupStack,
        "pour_milk": pour_milk.PourMilk,
    }
    if task not in classes:
        raise DemoBridgeError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return classes[task]()


def _held(task: str) -> _Held:
    if task == "mug_on_plate":
        return _Held("mug", 2 * mug_on_plate.MUG_RADIUS_M, mug_on_plate.MUG_HEIGHT_M)
    if task == "cup_stack":
        return _Held("cup_large", 2 * cup_stack.LARGE_RADIUS_M, cup_stack.LARGE_HEIGHT_M)
    return _Held("carton", 2 * pour_milk.CARTON_HALF_XY_M, pour_milk.CARTON_HEIGHT_M)


def _align(a_hand: np.ndarray, b_hand: np.ndarray, a_world: np.ndarray, b_world: np.ndarray
           ) -> np.ndarray:  # fmt: skip
    """The rotation taking hand vector ``a`` to world ``a`` exactly and ``b`` as near as it can."""

    def frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = a / np.linalg.norm(a)
        b = b - (b @ a) * a
        b = b / np.linalg.norm(b)
        return np.column_stack([a, b, np.cross(a, b)])

    return np.asarray(frame(a_world, b_world) @ frame(a_hand, b_hand).T)


def grasp_wrist_pose(
    hand: HandModel, T_world_object: Pose, held_height_m: float, width_m: float,
    style: GraspStyle, approach_xy: np.ndarray,
) -> Pose:  # fmt: skip
    """The wrist pose that holds an upright object of this width in the given grasp style.

    Side: the thumb-index axis horizontal across ``approach_xy``, the pinky side down, the
    fingers pointing away from the person, the grasp centre at 55% of the object's height. Top: the
    fingers point down, the thumb-index axis along ``approach_xy`` turned 90 deg, the grasp
    centre 1.5 cm below the object's top.
    """
    d = np.array([approach_xy[0], approach_xy[1], 0.0])
    d = d / np.linalg.norm(d)
    pinch_world = np.cross([0.0, 0.0, 1.0], d)
    if style == "side":
        fingers, height = d, 0.55 * held_height_m  # fingers: only the top grasp's
    else:
        fingers, height = np.array([0.0, 0.0, -1.0]), held_height_m - 0.015
    u, x, z = hand.pinch_axis(width_m), np.eye(3)[0], np.eye(3)[2]
    if style == "side":
        options = [_align(u, x, sign * pinch_world, -z) for sign in (1.0, -1.0)]
        R = max(options, key=lambda r: float(r[:, 2] @ d))
    else:
        R = _align(u, z, pinch_world, fingers)
    below_center = [hand.keypoints_hand(c, width_m) - hand.grasp_center(width_m) for c in (0.5, 1)]
    lowest = float(min(np.min(p @ R[2]) for p in below_center))  # world z, relative
    # Raise the grasp (up to 1 cm under the top) so no joint of the closing hand dips below
    # 1 cm above the object's bottom, i.e. into the table.
    height = float(np.clip(TABLE_CLEARANCE_M - lowest, height, held_height_m - 0.01))
    center = T_world_object.position + np.array([0.0, 0.0, height])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = center - R @ hand.grasp_center(width_m)
    return Pose.from_matrix(T)


def rest_wrist_pose(position: np.ndarray) -> Pose:
    """The hand at rest at ``position``: fingers towards the robot (-x), palm down."""
    T_rest = np.eye(4)
    T_rest[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    T_rest[:3, 3] = position
    return Pose.from_matrix(T_rest)


def _held_moves(
    task: str, held: _Held, start: Pose, poses: dict[str, Pose], rng: np.random.Generator,
    scale: float,
) -> tuple[tuple[HeldMove, ...], Pose]:  # fmt: skip
    lift_m = rng.uniform(0.08, 0.14)
    arc = rng.uniform(0.04, 0.10)
    if task == "pour_milk":
        mug = poses["mug"].position
        to_mug = mug[:2] - start.position[:2]
        d = np.array([*to_mug / np.linalg.norm(to_mug), 0.0])
        spout_m = (0.0, 0.0, held.height_m)
        spout = mug + np.array([0.0, 0.0, pour_milk.MUG_HEIGHT_M + 0.07]) - 0.02 * d
        over = Pose(spout - np.array(spout_m), start.quat_wxyz)
        angle = np.deg2rad(rng.uniform(95.0, 105.0))
        tilted = tilt_about(over, spout_m, np.cross([0.0, 0.0, 1.0], d), angle)
        moves: tuple[HeldMove, ...] = (
            HeldMove(0.6 * scale, lifted(start, lift_m)),
            HeldMove(1.4 * scale, over, arc),
            HeldMove(0.9 * scale, tilted, 0.0, spout_m),
            HeldMove(rng.uniform(1.2, 1.6), tilted, 0.0, spout_m),
            HeldMove(0.9 * scale, over, 0.0, spout_m),
            HeldMove(1.3 * scale, lifted(start, 0.06), arc),
            HeldMove(0.7 * scale, start),
        )
        return moves, start
    if task == "mug_on_plate":
        plate = poses["plate"].position
        top = plate + np.array([0.0, 0.0, mug_on_plate.PLATE_THICKNESS_M])
    else:
        small = poses["cup_small"]
        top = small.transform_points(np.array([[0.0, 0.0, cup_stack.SMALL_HEIGHT_M]]))[0]
    target = Pose(top, start.quat_wxyz)
    return place_moves(start, target, lift_m, arc, scale), target


def synthetic_demo(task: str, seed: int, fps: float = 30.0) -> tuple[Demo, GroundTruth]:
    """A clean synthetic demo of ``task`` (one of ``TASKS``) and its ground truth."""
    task_obj = _task(task)
    scene = task_obj.scene()
    poses = {o.name: o.T_world_object for o in scene.objects}
    poses.update(task_obj.sample_initial_poses(np.random.default_rng(seed)))
    camera = next(c for c in scene.cameras if c.name == "stereo").T_world_camera
    rng = np.random.default_rng((seed, 1))
    held = _held(task)
    hand = HandModel(scale=float(rng.uniform(0.92, 1.08)))
    infeasible = bool(rng.random() < INFEASIBLE_PROBABILITY)
    style: GraspStyle = "side" if infeasible or rng.random() < 0.5 else "top"
    yaw = np.pi + rng.uniform(-np.deg2rad(40.0), np.deg2rad(40.0))
    start = poses[held.name]
    if task == "pour_milk":  # square carton: approach square onto one of its faces
        face = yaw_of(start)
        yaw = face + np.round((yaw - face) / (np.pi / 2)) * (np.pi / 2)
    if infeasible:
        yaw = 0.0
    grasp = grasp_wrist_pose(
        hand, start, held.height_m, held.width_m, style, np.array([np.cos(yaw), np.sin(yaw)])
    )
    approach_m = 0.08
    if infeasible:
        forward_x = float(grasp.rotation_matrix()[0, 2])  # hand +z, world x component
        approach_m = max(0.08, (float(grasp.position[0]) - ROBOT_SIDE_PREGRASP_X_M) / forward_x)
    total_s = rng.uniform(9.0, 12.0) if task == "pour_milk" else rng.uniform(6.0, 12.0)
    nominal_s = _NOMINAL_PLACE_S + (3.8 if task == "pour_milk" else 0.0)
    hold_s = 1.4 if task == "pour_milk" else 0.0
    scale = (total_s - hold_s) / nominal_s
    moves, target = _held_moves(task, held, start, poses, rng, scale)
    rest_q = rest_wrist_pose(np.array([0.85, -0.25, 0.22]) + rng.uniform(-0.04, 0.04, size=3))
    script = PickPlaceScript(
        object_name=held.name,
        T_world_object_start=start,
        T_world_wrist_rest=rest_q,
        T_world_wrist_grasp=grasp,
        width_m=held.width_m,
        held_moves=moves,
        durations=PhaseDurations().scaled(scale),
        approach_m=approach_m,
        reach_arc_m=0.15 if infeasible else 0.08,
        static_objects={n: p for n, p in poses.items() if n != held.name},
    )
    tracks = pick_and_place(script, fps, hand)
    n = len(tracks.t)
    demo = Demo(
        t=tracks.t,
        hand_keypoints=tracks.keypoints,
        wrist_pose=tracks.wrist_pose,
        object_poses={name: tracks.object_poses[name] for name in poses},
        hand_valid=np.ones(n, dtype=bool),
        object_valid={name: np.ones(n, dtype=bool) for name in poses},
        T_world_camera=camera,
        source=f"synthetic:{task}:seed={seed}",
        fps=fps,
    )
    truth = GroundTruth(
        demo=demo,
        held_object=held.name,
        grasp_frame=tracks.grasp_frame,
        release_frame=tracks.release_frame,
        grasp_style=style,
        infeasible_grasp=infeasible,
        T_world_object_target=target,
    )
    return demo, truth


NOISE_SEED_TAG = 2  # synthetic_demo draws from (seed) and (seed, 1); the noise from (seed, 2)


def noisy_synthetic_demo(
    task: str, seed: int, noise: NoiseModel | None = None
) -> tuple[Demo, GroundTruth]:
    """``synthetic_demo(task, seed)`` as a single-view tracker sees it (the default
    ``NoiseModel`` unless ``noise`` is given), and its ground truth (clean)."""
    clean, truth = synthetic_demo(task, seed)
    rng = np.random.default_rng((seed, NOISE_SEED_TAG))
    return apply_noise(clean, noise or NoiseModel(), rng), truth
