"""Shared planner fixtures: a wall of spheres between two top-down TCP poses."""

from __future__ import annotations

import numpy as np
import pytest
from tests_support import WALL_RADIUS_M, wall_centers

from demobridge.scripted import top_down_grasp
from demobridge_env.pose import Pose
from retarget.planner.audit import CollisionAudit, Primitive
from retarget.planner.collision.distance import Clearances
from retarget.planner.collision.world import WorldPool
from retarget.planner.motion import MotionPlanner


@pytest.fixture(scope="module")
def wall_planner() -> MotionPlanner:
    return MotionPlanner(WorldPool.build(wall_centers(), WALL_RADIUS_M, table_z=0.0), Pose())


@pytest.fixture(scope="module")
def wall_audit() -> CollisionAudit:
    return CollisionAudit(
        [Primitive("sphere", (WALL_RADIUS_M,), Pose(c)) for c in wall_centers()], Pose()
    )


@pytest.fixture(scope="module")
def wall_start(wall_planner: MotionPlanner) -> np.ndarray:
    T_start = top_down_grasp(np.array([0.5, -0.3, 0.25]), np.array([1.0, 0.0, 0.0]))
    seed = np.array([-0.6, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    seat = wall_planner.ik.seat(T_start.as_matrix(), [seed], Clearances(0.01, 0.01))
    assert seat is not None and seat.position_error_m < 1e-3
    return seat.q


@pytest.fixture(scope="module")
def wall_goal() -> Pose:
    return top_down_grasp(np.array([0.5, 0.3, 0.25]), np.array([1.0, 0.0, 0.0]))
