"""Joint goals, goal sets, pose goals near a configuration, and failures that are failures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from tests_support import WALL_RADIUS_M, wall_centers

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.audit import CollisionAudit, Primitive
from retarget.planner.collision.distance import Clearances
from retarget.planner.collision.world import WorldPool
from retarget.planner.config import PlannerConfig
from retarget.planner.motion import MotionPlanner
from retarget.planner.types import InvalidRequestError, PlanningFailed, PlanRequest


@pytest.fixture(scope="module")
def wall_goal_q(wall_planner: MotionPlanner, wall_goal: Pose) -> np.ndarray:
    seed = np.array([0.6, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    seat = wall_planner.ik.seat(wall_goal.as_matrix(), [seed], Clearances(0.01, 0.01))
    assert seat is not None and seat.position_error_m < 1e-3
    return seat.q


def test_a_joint_goal_is_reached_exactly_and_collision_free(
    wall_planner: MotionPlanner,
    wall_audit: CollisionAudit,
    wall_start: np.ndarray,
    wall_goal_q: np.ndarray,
) -> None:
    plan = wall_planner.plan(PlanRequest(q_start=wall_start, goal_q=wall_goal_q, seed=1))
    np.testing.assert_array_equal(plan.q[0], wall_start)
    np.testing.assert_allclose(plan.q[-1], wall_goal_q, atol=1e-12)
    assert np.all(plan.q >= pc.Q_MIN) and np.all(plan.q <= pc.Q_MAX)
    assert not wall_audit.check(plan.q).collides(0.0)


def test_a_goal_set_reaches_the_member_that_is_free(
    wall_planner: MotionPlanner, wall_start: np.ndarray, wall_goal_q: np.ndarray
) -> None:
    # The first goal is nearer the start, but it puts the arm through the wall.
    blocked = wall_start + 0.5 * (wall_goal_q - wall_start)
    assert wall_planner.collision.clearance(blocked, Clearances(0.0, 0.0))[0] < -0.01
    plan = wall_planner.plan(
        PlanRequest(q_start=wall_start, goal_q=np.stack([blocked, wall_goal_q]), seed=2)
    )
    np.testing.assert_allclose(plan.q[-1], wall_goal_q, atol=1e-12)


def test_a_pose_goal_near_a_configuration_ends_on_that_branch() -> None:
    planner = MotionPlanner(WorldPool.build(table_z=0.0), Pose())
    q0 = np.array(pc.Q_HOME)
    home = Pose.from_matrix(planner.robot.tcp(q0[None])[0][0])
    goal = Pose(home.position + np.array([0.05, 0.1, -0.05]), home.quat_wxyz)
    ends = []
    for elbow in (0.9, -0.9):  # the arm's redundancy: the same pose, elbow swung either way
        seed = q0.copy()
        seed[2] = elbow
        near = planner.ik.solve(seed, goal.as_matrix(), None).q
        plan = planner.plan(PlanRequest(q0, goal, goal_near_q=near, seed=0))
        assert np.abs(plan.q[-1] - near).max() < 0.05
        assert plan.endpoint_position_error_m < 1e-3
        ends.append(plan.q[-1])
    assert abs(ends[0][2] - ends[1][2]) > 0.4


def test_joint_goal_requests_are_checked() -> None:
    q0 = np.array(pc.Q_HOME)
    with pytest.raises(InvalidRequestError, match="exactly one of goal"):
        PlanRequest(q_start=q0)
    with pytest.raises(InvalidRequestError, match="exactly one of goal"):
        PlanRequest(q_start=q0, goal=Pose(), goal_q=q0)
    with pytest.raises(InvalidRequestError, match="shape"):
        PlanRequest(q_start=q0, goal_q=np.zeros(6))
    with pytest.raises(InvalidRequestError, match="goal_q must be finite"):
        PlanRequest(q_start=q0, goal_q=np.full(7, np.nan))
    with pytest.raises(InvalidRequestError, match="goal_near_q must be 7 finite"):
        PlanRequest(q_start=q0, goal=Pose(), goal_near_q=np.array([np.inf] * 7))
    with pytest.raises(InvalidRequestError, match="reference path needs a pose goal"):
        PlanRequest(q_start=q0, goal_q=q0, reference=np.zeros((3, 7)))


def test_joint_goals_are_checked_against_the_planners_limits() -> None:
    planner = MotionPlanner(WorldPool.build(table_z=None), Pose())
    q0 = np.array(pc.Q_HOME)
    far = q0.copy()
    far[3] = pc.Q_MAX[3] + 0.02
    with pytest.raises(InvalidRequestError, match=r"joint 4 .* outside its limits"):
        planner.plan(PlanRequest(q_start=q0, goal_q=far))
    # A robot model with wider limits (MotionBenchMaker's URDF) takes the same goal.
    wide = MotionPlanner(
        WorldPool.build(table_z=None), Pose(), joint_limits=(pc.Q_MIN, pc.Q_MAX + 0.1)
    )
    plan = wide.plan(PlanRequest(q_start=q0, goal_q=far))
    np.testing.assert_allclose(plan.q[-1], far, atol=1e-12)
    roundoff = q0.copy()
    roundoff[3] = pc.Q_MAX[3] + 5e-7  # solver round-off is put back on the limit
    plan = planner.plan(PlanRequest(q_start=q0, goal_q=roundoff))
    assert plan.q[-1, 3] == pc.Q_MAX[3] and np.all(plan.q <= pc.Q_MAX)


def test_a_plan_that_cannot_meet_its_tolerance_raises(
    wall_planner: MotionPlanner, wall_start: np.ndarray, wall_goal: Pose
) -> None:
    off = Pose(wall_goal.position + np.array([0.0, 0.0, 0.9]), wall_goal.quat_wxyz)  # too high
    with pytest.raises(PlanningFailed) as info:
        wall_planner.plan(PlanRequest(q_start=wall_start, goal=off))
    assert info.value.stage in {"seat_ik", "goal"}


def test_a_joint_goal_touching_its_target_tapers_to_contact_without_penetration() -> None:
    """An MBM-like grasp: the fingers end a few mm from a can, the rest keeps clearance."""
    planner = MotionPlanner(WorldPool.build(table_z=None), Pose())
    q_goal = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    T_tcp = planner.robot.tcp(q_goal[None])[0][0]

    # A can between the open fingers, slid along the approach axis until it is 3 mm from
    # the nearest robot sphere.
    def world_at(s: float) -> tuple[WorldPool, Primitive]:
        pose = Pose(T_tcp[:3, 3] + s * T_tcp[:3, 2], Pose.from_matrix(T_tcp).quat_wxyz)
        can = Primitive("cylinder", (0.02, 0.03), pose)
        return WorldPool.build(table_z=None, primitives=[("can", can)]), can

    def gap(s: float) -> float:
        world, _ = world_at(s)
        d = MotionPlanner(world, Pose()).collision.min_distance(q_goal, (1,))
        return float(d[0])

    lo, hi = -0.02, 0.2  # in the palm .. well clear ahead
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if gap(mid) < 0.003 else (lo, mid)
    world, can = world_at(hi)
    planner = MotionPlanner(world, Pose())
    d_goal = planner.collision.min_distance(q_goal, (1,))[0]
    assert 0.0 <= d_goal < planner.config.clearance_m  # closer than the usual clearance
    q_start = np.array(pc.Q_HOME)
    plan = planner.plan(PlanRequest(q_start=q_start, goal_q=q_goal, seed=0))
    np.testing.assert_allclose(plan.q[-1], q_goal, atol=1e-12)
    audit = CollisionAudit([can], Pose(), table_z=None)
    assert not audit.check(plan.q).collides(0.0)


def test_the_route_budget_is_a_check_count_not_seconds(
    wall_start: np.ndarray, wall_goal_q: np.ndarray
) -> None:
    """A budget in checks: the same seed gives the same outcome however busy the machine."""
    base = PlannerConfig.load()
    world = WorldPool.build(wall_centers(), WALL_RADIUS_M, table_z=0.0)
    tight = MotionPlanner(world, Pose(), replace(base, route=replace(base.route, max_checks=50)))
    with pytest.raises(PlanningFailed, match="within 50 checks") as info:
        tight.plan(PlanRequest(q_start=wall_start, goal_q=wall_goal_q, seed=4))
    assert info.value.stage == "route"
    roomy = MotionPlanner(world, Pose(), base)
    a = roomy.plan(PlanRequest(q_start=wall_start, goal_q=wall_goal_q, seed=4))
    calls = roomy.router.validity_calls
    b = roomy.plan(PlanRequest(q_start=wall_start, goal_q=wall_goal_q, seed=4))
    np.testing.assert_array_equal(a.q, b.q)
    assert roomy.router.validity_calls - calls == calls  # the same checks, in the same order
