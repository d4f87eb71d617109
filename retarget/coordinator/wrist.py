"""Which way round the gripper takes each hold: the hand's way, or half a turn about the approach.

A parallel-jaw gripper closed on an object is the same grasp turned half a turn about its
approach axis (TCP z): the fingers swap sides. The hand that demonstrated the grasp fixes one
of the two (the thumb-to-index axis signs TCP y), but the human wrist turns further than the
Panda's last joint (±2.9 rad) and starts from a different posture. On the synthetic mug
demos, the hand's sign cost the arm about twice the joint travel of the other (4.5-5.6 rad
from the start against 2.3-2.7), and the gripper paths of the episodes made that way were
harder to learn: a policy trained on 100 of them succeeded in 54% of evaluation episodes,
against 72% for 100 made with the sign chosen here (``docs/training.md``).

``wrist_turns`` chooses, per hold, the sign the arm reaches with less travel: from the arm's
start, it solves the grasp pose and then the carried object's path (the grasp held rigidly)
with each sign, ignoring obstacles, and measures how far the joints go (the largest distance
from the start, in rad; a pose the IK cannot reach, or one within ``LIMIT_MARGIN_RAD`` of a
joint stop, costs extra). It takes the half turn only when that saves clearly more than
``MIN_GAIN_RAD``, and applies the chosen sign to the hold's demonstrated reach and contact
poses, so the grasp candidates, the reach reference and the carry agree with it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from retarget.coordinator.demo_targets import DemoTargets, HoldTargets
from retarget.coordinator.paths import compose_path, thin
from retarget.planner import IGNORE_SCENE, CollisionAwareIk

HALF_TURN = Pose.from_matrix(np.diag([-1.0, -1.0, 1.0, 1.0]))  # about TCP z
CARRY_POSES = 6  # carried-object poses checked per sign (the grasp pose besides)
MIN_GAIN_RAD = 0.3  # the half turn must save this much joint travel
MISS_PENALTY_RAD_PER_M = 20.0  # a pose the IK cannot reach costs travel by its miss
LIMIT_MARGIN_RAD = 0.1  # a solution this close to a joint stop costs LIMIT_PENALTY_RAD
LIMIT_PENALTY_RAD = 1.0


def travel_rad(
    ik: CollisionAwareIk, q_start: NDArray[np.float64], T_world_tcps: list[NDArray[np.float64]]
) -> float:
    """How far (rad, 2-norm) from ``q_start`` the IK solutions of the poses go, each
    warm-started from the last; a missed pose adds ``MISS_PENALTY_RAD_PER_M`` per metre, and a
    solution near a joint stop ``LIMIT_PENALTY_RAD``."""
    start = np.asarray(q_start, dtype=np.float64)
    q, worst = start, 0.0
    for T in T_world_tcps:
        r = ik.solve(q, T, IGNORE_SCENE)
        q = r.q
        cost = float(np.linalg.norm(q - start)) + MISS_PENALTY_RAD_PER_M * r.position_error_m
        if float(np.minimum(q - ik.q_lo, ik.q_hi - q).min()) < LIMIT_MARGIN_RAD:
            cost += LIMIT_PENALTY_RAD
        worst = max(worst, cost)
    return worst


def hold_poses(hold: HoldTargets, turned: bool) -> list[NDArray[np.float64]]:
    """The TCP poses the arm must reach for a hold: the grasp, then the carry (the demonstrated
    grasp held rigidly along the object's path)."""
    contact = hold.T_world_tcp_at_contact @ HALF_TURN if turned else hold.T_world_tcp_at_contact
    T_object_tcp = Pose.from_array(hold.object_path[0]).inverse() @ contact
    carry = thin(hold.object_path, CARRY_POSES)[1:]
    return [contact.as_matrix()] + [(Pose.from_array(p) @ T_object_tcp).as_matrix() for p in carry]


def half_turned(hold: HoldTargets) -> HoldTargets:
    """The hold with its demonstrated gripper poses turned half a turn about their approach."""
    reach = compose_path(hold.tcp_reach_path, HALF_TURN).reshape(hold.tcp_reach_path.shape)
    return replace(
        hold, T_world_tcp_at_contact=hold.T_world_tcp_at_contact @ HALF_TURN, tcp_reach_path=reach
    )


def wrist_turns(
    targets: DemoTargets, ik: CollisionAwareIk, q_start: NDArray[np.float64]
) -> tuple[DemoTargets, list[dict[str, float | bool]]]:
    """``targets`` with each hold taken the better way round, and per hold what was measured
    (the joint travel of both signs, rad, and whether it was turned)."""
    holds, notes = [], []
    for hold in targets.holds:
        kept = travel_rad(ik, q_start, hold_poses(hold, turned=False))
        turned = travel_rad(ik, q_start, hold_poses(hold, turned=True))
        turn = turned < kept - MIN_GAIN_RAD
        holds.append(half_turned(hold) if turn else hold)
        notes.append(
            {"travel_rad": round(kept, 3), "turned_travel_rad": round(turned, 3), "turned": turn}
        )
    return replace(targets, holds=tuple(holds)), notes
