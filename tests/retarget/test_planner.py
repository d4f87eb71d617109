"""MotionPlanner behaviour, with every collision claim audited by MuJoCo's exact geometry."""

from __future__ import annotations

import numpy as np
import pytest
from tests_support import box_surface_spheres, wall_centers_list

from demobridge.scripted import top_down_grasp
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.audit import CollisionAudit, Primitive
from retarget.planner.collision.distance import Clearances
from retarget.planner.collision.world import ObjectSpheres, WorldPool
from retarget.planner.motion import MotionPlanner
from retarget.planner.route import resample_path
from retarget.planner.timing import limits_ok
from retarget.planner.types import Attachment, InvalidRequestError, PlanningFailed, PlanRequest

GOAL_TOL_M = 0.005


def test_straight_line_through_wall_is_replaced_by_collision_free_plan(
    wall_planner: MotionPlanner,
    wall_audit: CollisionAudit,
    wall_start: np.ndarray,
    wall_goal: Pose,
) -> None:
    seeds = [wall_start, pc.Q_HOME, *np.random.default_rng(0).uniform(pc.Q_MIN, pc.Q_MAX, (6, 7))]
    seat = wall_planner.ik.seat(wall_goal.as_matrix(), seeds, Clearances(0.01, 0.01))
    straight = np.linspace(wall_start, seat.q, 64)
    assert wall_audit.check(straight).collides(), "the fixture must block the straight line"
    plan = wall_planner.plan(PlanRequest(q_start=wall_start, goal=wall_goal))
    assert plan.endpoint_position_error_m < GOAL_TOL_M
    assert not wall_audit.check(plan.q).collides()
    assert limits_ok(plan.q, plan.dt)


def test_homotopy_trap_defeats_local_refinement_but_not_multi_stage(
    wall_planner: MotionPlanner,
    wall_audit: CollisionAudit,
    wall_start: np.ndarray,
    wall_goal: Pose,
) -> None:
    single = wall_planner.plan(PlanRequest(q_start=wall_start, goal=wall_goal, mode="single"))
    single_ok = (
        single.endpoint_position_error_m < GOAL_TOL_M and not wall_audit.check(single.q).collides()
    )
    request = PlanRequest(q_start=wall_start, goal=wall_goal)
    multi = wall_planner.plan(request)
    assert not single_ok
    assert multi.endpoint_position_error_m < GOAL_TOL_M
    assert not wall_audit.check(multi.q).collides()


def test_same_request_gives_the_same_plan(
    wall_planner: MotionPlanner, wall_start: np.ndarray, wall_goal: Pose
) -> None:
    request = PlanRequest(q_start=wall_start, goal=wall_goal, seed=3)
    a = wall_planner.plan(request)
    fresh = MotionPlanner(wall_planner.world, Pose())
    b = fresh.plan(request)
    c = wall_planner.plan(request)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.q, c.q)
    assert a.dt == b.dt


def test_plan_respects_joint_velocity_and_acceleration_limits(
    wall_planner: MotionPlanner, wall_start: np.ndarray, wall_goal: Pose
) -> None:
    plan = wall_planner.plan(PlanRequest(q_start=wall_start, goal=wall_goal))
    q, dt = plan.q, plan.dt
    assert np.all(q >= pc.Q_MIN) and np.all(q <= pc.Q_MAX)
    assert np.all(np.abs(np.diff(q, axis=0)) / dt <= pc.DQ_MAX + 1e-9)
    assert np.all(np.abs(np.diff(q, n=2, axis=0)) / dt**2 <= pc.DDQ_MAX + 1e-9)
    np.testing.assert_allclose(plan.q[0], wall_start)


CARRIED_HALF = np.array([0.03, 0.03, 0.05])


def test_carried_object_keeps_clearance_from_obstacles() -> None:
    spheres = box_surface_spheres(CARRIED_HALF, 0.004, 100)
    T_tcp_object = Pose(np.array([0.0, 0.0, 0.02]))
    obj = ObjectSpheres(spheres, np.full(len(spheres), 0.004), Pose(np.array([0.5, -0.3, 0.1])))
    wall = np.array(wall_centers_list())
    world = WorldPool.build(wall, 0.02, table_z=0.0, objects={"box": obj})
    planner = MotionPlanner(world, Pose())
    start_pose = top_down_grasp(np.array([0.5, -0.3, 0.25]), np.array([1.0, 0.0, 0.0]))
    seed = np.array([-0.6, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    attach = Attachment("box", T_tcp_object)
    request0 = PlanRequest(q_start=seed, goal=start_pose, attach=attach)
    planner.configure(request0)
    q0 = planner.ik.seat(start_pose.as_matrix(), [seed], planner.clearances(request0)).q
    goal = top_down_grasp(np.array([0.5, 0.3, 0.25]), np.array([1.0, 0.0, 0.0]))
    plan = planner.plan(PlanRequest(q_start=q0, goal=goal, attach=attach, finger_opening_m=0.06))
    assert plan.endpoint_position_error_m < GOAL_TOL_M
    # The planner's own model: carried spheres vs obstacles, densely interpolated.
    dense = resample_path(plan.q, 32 * len(plan.q))
    carried = planner.collision.robot.evaluate(dense, False).centers[:, planner.robot.n_robot :]
    gaps = np.linalg.norm(carried[:, :, None] - wall[None, None], axis=-1) - 0.004 - 0.02
    assert gaps.min() > planner.config.clearance_m - 0.003
    # MuJoCo's exact box in the hand against the exact wall.
    audit = CollisionAudit(
        [Primitive("sphere", (0.02,), Pose(c)) for c in wall],
        Pose(),
        carried=[Primitive("box", tuple(CARRIED_HALF), T_tcp_object)],
        finger_opening_m=0.06,
    )
    assert not audit.check(plan.q).collides()


def test_taper_seats_gripper_on_grasp_object_while_obstacles_keep_clearance() -> None:
    target = np.array([0.55, 0.15, 0.06])
    half = np.array([0.03, 0.06, 0.06])  # 60 mm between the fingers, wider than the opening
    spheres = box_surface_spheres(half, 0.004, 100)
    obj = ObjectSpheres(spheres, np.full(len(spheres), 0.004), Pose(target))
    posts = np.array(
        [[0.55, 0.3, z] for z in np.linspace(0.02, 0.3, 8)]
        + [[0.55, 0.0, z] for z in np.linspace(0.02, 0.3, 8)]
    )
    world = WorldPool.build(posts, 0.02, table_z=0.0, objects={"mug": obj})
    planner = MotionPlanner(world, Pose())
    goal = top_down_grasp(target + [0.0, 0.0, 0.03], np.array([1.0, 0.0, 0.0]))
    plan = planner.plan(PlanRequest(q_start=pc.Q_HOME, goal=goal, taper_target="mug"))
    assert plan.endpoint_position_error_m < GOAL_TOL_M
    dense = resample_path(plan.q, 32 * len(plan.q))
    to_posts = planner.collision.min_distance(dense, groups=(0,))
    assert to_posts.min() >= planner.config.clearance_m - 0.001
    audit = CollisionAudit([Primitive("sphere", (0.02,), Pose(c)) for c in posts], Pose())
    assert not audit.check(plan.q).collides()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"q_start": np.full(7, np.nan)},
        {"q_start": np.zeros(6)},
        {"reference": np.zeros((5, 6))},
        {"reference": np.full((5, 7), np.nan)},
        {"mode": "greedy"},
    ],
)
def test_malformed_request_is_a_clear_error(kwargs: dict) -> None:
    base = {"q_start": pc.Q_HOME, "goal": Pose(np.array([0.5, 0.0, 0.3]))}
    with pytest.raises(InvalidRequestError):
        PlanRequest(**{**base, **kwargs})


def test_goal_out_of_reach_fails_in_seat_ik(wall_planner: MotionPlanner) -> None:
    goal = top_down_grasp(np.array([1.6, 0.0, 0.3]), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(PlanningFailed) as err:
        wall_planner.plan(PlanRequest(q_start=pc.Q_HOME, goal=goal))
    assert err.value.stage == "seat_ik"
    assert "mm" in err.value.reason


def test_goal_inside_an_obstacle_fails_in_seat_ik() -> None:
    block = Pose(np.array([0.5, 0.0, 0.2]))
    world = WorldPool.build(None, None, boxes=[(block, np.array([0.1, 0.1, 0.1]))], table_z=0.0)
    planner = MotionPlanner(world, Pose())
    goal = top_down_grasp(block.position, np.array([1.0, 0.0, 0.0]))
    with pytest.raises(PlanningFailed) as err:
        planner.plan(PlanRequest(q_start=pc.Q_HOME, goal=goal))
    assert err.value.stage == "seat_ik"


def test_reference_path_is_followed_over_the_wall(
    wall_planner: MotionPlanner,
    wall_audit: CollisionAudit,
    wall_start: np.ndarray,
    wall_goal: Pose,
) -> None:
    # A demonstrated arc that lifts the TCP over the wall's top (z = 0.52 m).
    T0, _ = wall_planner.robot.tcp(wall_start[None])
    p0, p1 = T0[0, :3, 3], wall_goal.position
    s = np.linspace(0.0, 1.0, 40)
    path = p0 + s[:, None] * (p1 - p0)
    path[:, 2] += 0.42 * np.sin(np.pi * s)
    reference = np.concatenate([path, np.tile(wall_goal.quat_wxyz, (40, 1))], axis=1)
    plan = wall_planner.plan(PlanRequest(q_start=wall_start, goal=wall_goal, reference=reference))
    assert plan.endpoint_position_error_m < GOAL_TOL_M
    assert not wall_audit.check(plan.q).collides()
    tcp, _ = wall_planner.robot.tcp(plan.q)
    # Every knot stays near the demonstrated arc (distance to the nearest reference point).
    gaps = np.linalg.norm(tcp[:, None, :3, 3] - path[None], axis=-1).min(axis=1)
    assert np.median(gaps) < 0.03
    assert tcp[:, 2, 3].max() > 0.55  # it really went over the top
