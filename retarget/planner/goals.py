"""Joint goals: what a goal configuration touches, and planning to one.

A joint goal fixes where the robot ends, often a grasp with the fingers millimetres from the
target. The clearance to whatever the goal is that close to must taper to what the goal
itself has (it can't be more), while everything else keeps the full clearance.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from retarget.planner.collision.distance import Clearances
from retarget.planner.core import PlannerCore, goal_contacts
from retarget.planner.route import CERTIFY_THRESHOLD_M, GoalZone, resample_path
from retarget.planner.timing import timed, uniform_dt
from retarget.planner.trajopt import TrackingTargets
from retarget.planner.types import (
    JOINT_LIMIT_SLACK_RAD,
    InvalidRequestError,
    Plan,
    PlanningFailed,
    PlanRequest,
)

CERTIFY_RETRIES = 2  # new routes (seeds) tried when the certificate refuses one
SEED_STRIDE = 100_003


def plan_joint_goal(planner: PlannerCore, request: PlanRequest, times: dict[str, float]) -> Plan:
    """RRT-Connect to the nearest reachable joint goal, then refinement with the last
    knot pinned to it."""
    goal_q = request.goal_q
    assert goal_q is not None
    over = np.maximum(goal_q - planner.q_max, planner.q_min - goal_q)
    if over.max() > JOINT_LIMIT_SLACK_RAD:
        k, j = np.unravel_index(int(np.argmax(over)), over.shape)
        raise InvalidRequestError(
            f"goal_q[{k}] joint {j + 1} is {goal_q[k, j]:.6f} rad, outside its "
            f"limits [{planner.q_min[j]:.4f}, {planner.q_max[j]:.4f}]"
        )
    goal_q = np.clip(goal_q, planner.q_min, planner.q_max)
    request = replace(request, goal_q=goal_q)
    usable, near, end = goal_contacts(planner.collision, goal_q, planner.config)
    clear = planner.clearances(request, (near, end))
    goals = goal_q[usable]
    goals = goals[np.argsort(np.abs(goals - request.q_start).sum(axis=1))]
    planner.router.zone = GoalZone(goals, min(end, 0.0))
    try:
        for attempt in range(CERTIFY_RETRIES):
            try:  # a route the certificate refuses (it dips near a deep start): reseed
                seed = request.seed + SEED_STRIDE * attempt
                return _route_refine(planner, replace(request, seed=seed), goals, clear, times)
            except PlanningFailed as exc:
                if exc.stage != "certify":
                    raise
        seed = request.seed + SEED_STRIDE * CERTIFY_RETRIES
        return _route_refine(planner, replace(request, seed=seed), goals, clear, times)
    finally:
        planner.router.zone = None


def _route_refine(
    planner: PlannerCore,
    request: PlanRequest,
    goals: NDArray[np.float64],
    clear: Clearances,
    times: dict[str, float],
) -> Plan:
    T = planner.config.knots
    q0 = request.q_start
    final = planner.at_knot(clear, T - 1)
    path = None
    floor = planner.floor(clear)
    with timed(times, "route_rrt"):
        for goal in goals:
            # As for pose goals: route to a straight pre-approach when one is free (and
            # free by the certificate's rule), else to the goal itself.
            T_end, _ = planner.robot.tcp(goal[None])
            approach = planner.approach(goal, T_end[0], final)
            if approach is not None and not planner.router.segments_valid(
                approach, floor, CERTIFY_THRESHOLD_M
            ):
                approach = None
            target = goal if approach is None else approach[0]
            path = planner.router.rrt_connect(q0, target, final, seed=request.seed)
            if path is not None:
                path = path if approach is None else np.concatenate([path, approach[1:]])
                path[-1] = goal
                break
    if path is None:
        raise PlanningFailed(
            "route",
            f"RRT-Connect found no collision-free path to any of {len(goals)} joint "
            f"goal(s) within {planner.config.route.max_checks} checks each",
            times,
        )
    Q_seed = resample_path(path, T)
    goal = Q_seed[-1].copy()
    tc = planner.config.timing
    dt = max(1.3 * uniform_dt(Q_seed, tc.velocity_scale, tc.acceleration_scale), 2.0 / (T - 1))
    T_goal, _ = planner.robot.tcp(goal[None])
    targets = TrackingTargets(np.repeat(T_goal, T, axis=0), np.zeros(T), np.zeros(T))
    with timed(times, "refine"):
        result = planner.trajopt.optimize(Q_seed, targets, clear, dt, fix_end=True)
    Q = result.q.copy()
    Q[-1] = goal
    Q = planner.certified(Q, Q_seed, clear, times)
    goal_request = replace(request, goal=Pose.from_matrix(T_goal[0]), goal_q=None)
    return planner.finish(goal_request, Q, result.iterations, clear, times, strict=True)
