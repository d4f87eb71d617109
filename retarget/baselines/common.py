"""What the baselines share: the demonstrated hand as TCP poses, IK, and open-loop execution."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.env import DemoBridgeEnv
from retarget.events.filtering import filter_demo
from retarget.events.skeleton import repair_skeleton
from retarget.hand_gripper import hand_to_gripper
from retarget.planner import (
    Clearances,
    CollisionAwareIk,
    CollisionModel,
    PlannerConfig,
    RobotSpheres,
    WorldPool,
    uniform_dt,
)
from retarget.rollout import Rollout, RolloutRecorder

CLOSE_S = 0.8  # the gripper gets this long to close (as the coordinator's default)
SELF_ONLY = Clearances(obstacle_m=0.0, table_m=0.0, self_m=0.0)


@dataclass(frozen=True)
class BaselineInput:
    demo: Demo
    grasp_frame: int
    release_frame: int


def demo_tcp(demo: Demo) -> NDArray[np.float64]:
    """The filtered, skeleton-repaired hand mapped to TCP poses ``(T, 4, 4)``."""
    cleaned = filter_demo(demo)
    keypoints, _ = repair_skeleton(cleaned.hand_keypoints)
    return hand_to_gripper(keypoints).T_world_tcp


def make_ik(env: DemoBridgeEnv) -> CollisionAwareIk:
    """IK on the Panda's spheres with no scene at all (only self-collision is modelled)."""
    robot = RobotSpheres(env.compiled.spec.robot.T_world_base)
    world = WorldPool.build(None, None, table_z=None)
    return CollisionAwareIk(CollisionModel(robot, world), PlannerConfig.load())


def slowed(q: NDArray[np.float64], dt: float) -> float:
    """``dt`` stretched so that ``q (N, 7)`` respects the Panda's limits at 40%."""
    return max(dt, uniform_dt(q, 0.4, 0.4)) if len(q) > 2 else dt


def execute_open_loop(
    env: DemoBridgeEnv,
    env_id: str,
    env_kwargs: dict,
    seed: int,
    reset_options: dict,
    q_path: NDArray[np.float64],
    gripper: NDArray[np.float64],
    dt: float,
    method: str,
) -> Rollout:
    """Reset, then track ``q_path (N, 7)`` sampled every ``dt`` with ``gripper (N,)``."""
    env.reset(seed=seed, options=reset_options)
    rec = RolloutRecorder(
        env, env_id, env_kwargs=env_kwargs, reset_seed=seed, reset_options=reset_options
    )
    t = np.arange(len(q_path)) * dt
    ts = np.arange(0.0, t[-1] + 1e-9, env.control_dt)
    q = np.stack([np.interp(ts, t, q_path[:, j]) for j in range(7)], axis=1)
    g = np.interp(ts, t, gripper) > 0.5
    for qi, gi in zip(q, g, strict=True):
        rec.step(np.append(qi, float(gi)), method)
    for _ in range(round(2.0 / env.control_dt)):  # let the scene come to rest
        rec.step(np.append(q[-1], float(g[-1])), method)
    return rec.build(validated=False, provenance={"method": method})
