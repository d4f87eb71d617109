"""The compiled clearance kernel against the numpy reference, and exact primitive distances."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.audit import Primitive
from retarget.planner.collision import fast
from retarget.planner.collision.compiled import CHECK_CAP_M
from retarget.planner.collision.distance import (
    TABLE_GROUP,
    Clearances,
    CollisionModel,
    primitive_sdf,
)
from retarget.planner.collision.robot import RobotSpheres
from retarget.planner.collision.world import BOX, CAPSULE, CYLINDER, WorldPool

needs_numba = pytest.mark.skipif(not fast.available(), reason="numba (the .[fast] extra) absent")


def _tilted(x: float, y: float, z: float) -> Pose:
    q = np.array([0.9, 0.3, -0.2, 0.1])
    return Pose(np.array([x, y, z]), q / np.linalg.norm(q))


@pytest.fixture(scope="module")
def model() -> CollisionModel:
    rng = np.random.default_rng(5)
    prims = [
        ("shelf", Primitive("box", (0.1, 0.2, 0.02), _tilted(0.5, 0.1, 0.3))),
        ("can", Primitive("cylinder", (0.04, 0.06), _tilted(0.4, -0.2, 0.2))),
        ("rail", Primitive("capsule", (0.03, 0.1), _tilted(0.3, 0.3, 0.4))),
        ("ball", Primitive("sphere", (0.05,), Pose(np.array([0.6, 0.0, 0.5])))),
    ]
    clutter = rng.uniform([0.2, -0.5, 0.0], [0.8, 0.5, 0.6], (60, 3))
    rock = rng.normal(0.0, 0.05, (30, 3))  # a convex piece: the hull of random points
    world = WorldPool.build(
        clutter,
        0.02,
        table_z=0.0,
        primitives=prims,
        convex=[("rock", _tilted(0.45, 0.2, 0.15), rock)],
    )
    return CollisionModel(RobotSpheres(Pose()), world)


@needs_numba
@pytest.mark.parametrize("tapered", [False, True])
def test_compiled_clearance_equals_the_numpy_reference(
    model: CollisionModel, tapered: bool
) -> None:
    w = model.world
    clear = (
        Clearances(0.01, 0.005, 0.0, (w.group_index("can"), TABLE_GROUP), np.array([0.001]))
        if tapered
        else Clearances(0.01, 0.01)
    )
    Q = np.random.default_rng(1).uniform(pc.Q_MIN, pc.Q_MAX, (400, 7))
    model.compiled = False
    ref = model.clearance(Q, clear)
    model.compiled = True
    got = model.clearance(Q, clear)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    # the checker culls past its cap and may stop early below its threshold, never lies
    check = model.checker(clear)(Q, 0.0)
    valid = ref >= 0
    assert np.array_equal(check >= 0, valid)
    np.testing.assert_allclose(check[valid], np.minimum(ref[valid], CHECK_CAP_M), atol=1e-12)


@needs_numba
def test_compiled_clearance_follows_masks_and_attachments(model: CollisionModel) -> None:
    clear = Clearances(0.0, 0.0)
    q = np.random.default_rng(2).uniform(pc.Q_MIN, pc.Q_MAX, (50, 7))
    before = model.clearance(q, clear)
    model.world.set_active("shelf", False)
    model.robot.attach(np.array([[0.0, 0.0, 0.05]]), np.array([0.04]))
    try:
        model.compiled = False
        ref = model.clearance(q, clear)
        model.compiled = True
        np.testing.assert_allclose(model.clearance(q, clear), ref, atol=1e-12)
        assert not np.allclose(ref, before)
    finally:
        model.world.set_active("shelf", True)
        model.robot.detach()


@pytest.mark.parametrize(
    ("kind", "size", "point", "expected", "normal"),
    [
        (BOX, (0.1, 0.2, 0.3), (0.3, 0.0, 0.0), 0.2, (1, 0, 0)),
        (BOX, (0.1, 0.2, 0.3), (0.13, 0.24, 0.0), 0.05, (0.6, 0.8, 0)),
        (BOX, (0.1, 0.2, 0.3), (0.08, 0.0, 0.0), -0.02, (1, 0, 0)),
        (CYLINDER, (0.05, 0.1, 0.0), (0.0, 0.08, 0.0), 0.03, (0, 1, 0)),
        (CYLINDER, (0.05, 0.1, 0.0), (0.0, 0.0, 0.13), 0.03, (0, 0, 1)),
        (CYLINDER, (0.05, 0.1, 0.0), (0.08, 0.0, 0.14), 0.05, (0.6, 0, 0.8)),
        (CYLINDER, (0.05, 0.1, 0.0), (0.04, 0.0, 0.0), -0.01, (1, 0, 0)),
        (CAPSULE, (0.02, 0.1, 0.0), (0.0, 0.0, 0.15), 0.03, (0, 0, 1)),
        (CAPSULE, (0.02, 0.1, 0.0), (0.05, 0.0, 0.05), 0.03, (1, 0, 0)),
    ],
)
def test_primitive_distances_are_exact(
    kind: int, size: tuple, point: tuple, expected: float, normal: tuple
) -> None:
    T = _tilted(0.1, -0.2, 0.3).as_matrix()
    p_world = T[:3, :3] @ np.array(point, dtype=float) + T[:3, 3]
    sdf, grad = primitive_sdf(p_world[None], T[None], np.array([size], float), np.array([kind]))
    assert sdf[0] == pytest.approx(expected, abs=1e-12)
    np.testing.assert_allclose(grad[0], T[:3, :3] @ np.array(normal, float), atol=1e-12)


def test_named_primitives_get_their_own_groups_and_bad_kinds_are_named() -> None:
    prims = [
        ("a", Primitive("box", (0.1, 0.1, 0.1), Pose())),
        ("b", Primitive("sphere", (0.1,), Pose())),
    ]
    world = WorldPool.build(primitives=prims, table_z=None)
    assert world.groups == ("obstacles", "a", "b") and world.table_z is None
    assert world.prim_group.tolist() == [1] and world.sphere_group.tolist() == [2]
    with pytest.raises(DemoBridgeError, match=r"'cone'.*sphere"):
        WorldPool.build(primitives=[("c", Primitive("cone", (0.1,), Pose()))])
    with pytest.raises(DemoBridgeError, match="clash"):
        WorldPool.build(primitives=[("obstacles", Primitive("box", (0.1, 0.1, 0.1), Pose()))])


@needs_numba
def test_compiled_active_set_matches_the_numpy_one_on_exact_primitives() -> None:
    prims = [
        ("shelf", Primitive("box", (0.3, 0.3, 0.02), _tilted(0.5, 0.0, 0.45))),
        ("can", Primitive("cylinder", (0.04, 0.06), _tilted(0.45, -0.1, 0.3))),
        ("rail", Primitive("capsule", (0.03, 0.2), _tilted(0.3, 0.25, 0.35))),
    ]
    rock = np.random.default_rng(8).normal(0.0, 0.05, (30, 3))
    world = WorldPool.build(
        table_z=0.0, primitives=prims, convex=[("rock", _tilted(0.4, 0.2, 0.2), rock)]
    )
    model = CollisionModel(RobotSpheres(Pose()), world)
    clear = Clearances(0.01, 0.01, 0.0, model.world.group_index("can"), np.full(40, 0.002))
    Q = np.random.default_rng(3).uniform(pc.Q_MIN, pc.Q_MAX, (40, 7))
    state = model.robot.evaluate(Q)
    model.compiled = False
    ref = model.active_set(state, clear, 24, 0.05)
    model.compiled = True
    got = model.active_set(None, clear, 24, 0.05, Q)
    for t in range(len(Q)):
        a, b = ref.active[t], got.active[t]
        assert a.sum() == b.sum()
        order_a = np.lexsort((ref.distance[t, a], ref.group[t, a]))
        order_b = np.lexsort((got.distance[t, b], got.group[t, b]))
        np.testing.assert_allclose(
            got.distance[t, b][order_b], ref.distance[t, a][order_a], atol=1e-12
        )
        np.testing.assert_allclose(got.delta[t, b][order_b], ref.delta[t, a][order_a])
        np.testing.assert_allclose(
            got.gradient[t, b][order_b], ref.gradient[t, a][order_a], atol=1e-9
        )


@needs_numba
def test_compiled_min_distance_per_group_matches_numpy(model: CollisionModel) -> None:
    Q = np.random.default_rng(4).uniform(pc.Q_MIN, pc.Q_MAX, (100, 7))
    for groups in (None, (model.world.group_index("can"),), (0, TABLE_GROUP)):
        model.compiled = False
        ref = model.min_distance(Q, groups)
        model.compiled = True
        np.testing.assert_allclose(model.min_distance(Q, groups), ref, atol=1e-9)


@needs_numba
def test_compiled_motion_check_decides_like_the_numpy_one() -> None:
    from retarget.planner.config import PlannerConfig
    from retarget.planner.route import GoalZone, Router

    prims = [
        ("shelf", Primitive("box", (0.3, 0.3, 0.02), _tilted(0.5, 0.0, 0.45))),
        ("can", Primitive("cylinder", (0.04, 0.06), _tilted(0.45, -0.1, 0.3))),
    ]
    model = CollisionModel(RobotSpheres(Pose()), WorldPool.build(table_z=0.0, primitives=prims))
    router = Router(model, PlannerConfig.load())
    rng = np.random.default_rng(6)
    A = rng.uniform(pc.Q_MIN, pc.Q_MAX, (60, 7))
    B = A + rng.normal(0.0, 0.4, (60, 7))
    clear = Clearances(0.01, 0.01, 0.0, model.world.group_index("can"), np.array([0.0]))
    decisions = {}
    for zone in (None, GoalZone(B[:5], -0.005)):
        router.zone = zone
        for compiled in (True, False):
            model.compiled = compiled
            router._use(clear, 0.0)
            decisions[compiled] = [router.motion_valid(a, b) for a, b in zip(A, B, strict=True)]
        assert decisions[True] == decisions[False]
        assert 0 < sum(decisions[True]) < len(A)  # both outcomes occur
    model.compiled = True


@pytest.mark.parametrize("opening", [0.0, 0.08, 0.13])
def test_lever_arms_bound_every_sphere_motion(opening: float) -> None:
    from retarget.planner.route import lever_arms

    robot = RobotSpheres(Pose())
    robot.set_finger_opening(opening)
    robot.attach(np.array([[0.0, 0.05, 0.08], [0.0, -0.04, 0.12]]), np.array([0.03, 0.05]))
    levers = lever_arms(CollisionModel(robot, WorldPool.build(table_z=None)))
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(pc.Q_MIN, pc.Q_MAX)
        dq = rng.normal(size=7) * 1e-3 * (rng.random(7) < 0.5)  # some joints still
        a = robot.evaluate(q[None], False)
        b = robot.evaluate((q + dq)[None], False)
        travel = np.linalg.norm(b.centers[0] - a.centers[0], axis=1)
        # every centre moves less than the bound (which covers the radius as well)
        assert travel.max() <= levers @ np.abs(dq) + 1e-12
