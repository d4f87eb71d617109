"""The planner's sphere model against MuJoCo, finite differences and hand-computed cases."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_sphere_table, sphere_centers_world
from retarget.planner.collision.distance import TABLE_GROUP, Clearances, CollisionModel, box_sdf
from retarget.planner.collision.robot import RobotSpheres
from retarget.planner.collision.world import ObjectSpheres, WorldPool
from retarget.planner.se3 import rotation_log

T_BASE = Pose(np.array([0.1, -0.2, 0.05]), np.array([np.cos(0.25), 0.0, 0.0, np.sin(0.25)]))
RNG = np.random.default_rng(7)
Q_SAMPLES = RNG.uniform(pc.Q_MIN, pc.Q_MAX, size=(20, 7))


def mujoco_model_at(T_world_base: Pose) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(pc.PANDA_XML))
    spec.body("link0").pos = T_world_base.position
    spec.body("link0").quat = T_world_base.quat_wxyz
    return spec.compile()


@pytest.mark.parametrize("opening", [0.08, 0.05])
def test_numpy_sphere_fk_matches_mujoco_kinematics(opening: float) -> None:
    robot = RobotSpheres(T_BASE, finger_opening_m=opening)
    model = mujoco_model_at(T_BASE)
    data = mujoco.MjData(model)
    table = load_sphere_table()
    state = robot.evaluate(Q_SAMPLES, with_jacobians=False)
    for k, q in enumerate(Q_SAMPLES):
        data.qpos[:7] = q
        data.qpos[7:9] = opening / 2
        mujoco.mj_kinematics(model, data)
        expected = sphere_centers_world(model, data, table)
        np.testing.assert_allclose(state.centers[k, : len(table)], expected, atol=1e-9)


def test_tcp_matches_mujoco_site_and_jacobian_matches_finite_differences() -> None:
    robot = RobotSpheres(T_BASE)
    model = mujoco_model_at(T_BASE)
    data = mujoco.MjData(model)
    q = Q_SAMPLES[0]
    data.qpos[:7] = q
    mujoco.mj_kinematics(model, data)
    T, J = robot.tcp(q[None])
    site = model.site(pc.TCP_SITE).id
    np.testing.assert_allclose(T[0, :3, 3], data.site_xpos[site], atol=1e-9)
    np.testing.assert_allclose(T[0, :3, :3], data.site_xmat[site].reshape(3, 3), atol=1e-9)
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        Tp, _ = robot.tcp((q + dq)[None])
        Tm, _ = robot.tcp((q - dq)[None])
        np.testing.assert_allclose(
            (Tp[0, :3, 3] - Tm[0, :3, 3]) / (2 * eps), J[0, :3, j], atol=1e-6
        )
        omega = rotation_log(Tp[0, :3, :3] @ Tm[0, :3, :3].T) / (2 * eps)
        np.testing.assert_allclose(omega, J[0, 3:, j], atol=1e-6)


def test_sphere_jacobians_match_finite_differences() -> None:
    robot = RobotSpheres(T_BASE)
    q = Q_SAMPLES[1]
    J = robot.evaluate(q[None]).jacobians[0]
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        fd = (
            robot.evaluate((q + dq)[None], False).centers[0]
            - robot.evaluate((q - dq)[None], False).centers[0]
        ) / (2 * eps)
        np.testing.assert_allclose(fd, J[:, :, j], atol=1e-7)


def _world(robot: RobotSpheres, q: np.ndarray) -> tuple[WorldPool, np.ndarray]:
    """Obstacles placed at known offsets from the TCP-side spheres at ``q``."""
    c = robot.evaluate(q[None], False).centers[0]
    hand = int(np.flatnonzero(np.array(robot.body_names) == "hand")[0])
    sphere = c[hand] + np.array([0.0, 0.0, 0.09])
    box_pose = Pose(c[hand] + np.array([0.12, 0.0, 0.0]))
    world = WorldPool.build(
        np.array([sphere]),
        0.01,
        boxes=[(box_pose, np.array([0.02, 0.05, 0.05]))],
        table_z=float(c[:, 2].min()) - 0.2,
    )
    return world, c


def test_distance_to_known_configuration_is_exact() -> None:
    robot = RobotSpheres(Pose())
    q = pc.Q_HOME
    world, c = _world(robot, q)
    hand = int(np.flatnonzero(np.array(robot.body_names) == "hand")[0])
    model = CollisionModel(robot, world)
    cand = model.candidates(robot.evaluate(q[None], False), Clearances(0.0, 0.0))
    d_sphere = cand.distance[0][(cand.sphere == hand) & (cand.group[0] == 0) & (cand.kind == 0)]
    expected = 0.09 - robot.radii[hand] - 0.01  # centres 9 cm apart along z
    assert abs(d_sphere.min() - expected) < 1e-9
    d_table = cand.distance[0][(cand.sphere == hand) & (cand.group[0] == TABLE_GROUP)]
    assert abs(d_table[0] - (c[hand, 2] - robot.radii[hand] - world.table_z)) < 1e-12
    # The box face is 0.12 - 0.02 = 0.10 m from the hand sphere's centre along x.
    d_box = cand.distance[0][(cand.sphere == hand) & (cand.kind == 1)]
    assert abs(d_box[0] - (0.10 - robot.radii[hand])) < 1e-9


def test_box_sdf_inside_and_outside() -> None:
    T = np.eye(4)[None].repeat(3, axis=0)
    half = np.array([[0.1, 0.2, 0.3]] * 3)
    pts = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.4, 0.5, 0.0]])
    sdf, grad = box_sdf(pts, T, half)
    np.testing.assert_allclose(sdf, [-0.1, 0.3, np.hypot(0.3, 0.3)], atol=1e-12)
    np.testing.assert_allclose(grad[1], [1.0, 0.0, 0.0], atol=1e-12)


def test_active_set_gradients_match_finite_differences() -> None:
    robot = RobotSpheres(Pose())
    q = pc.Q_HOME + np.array([0.1, 0.2, -0.1, 0.3, 0.0, -0.2, 0.1])
    world, _ = _world(robot, q)
    model = CollisionModel(robot, world)
    clear = Clearances(0.0, 0.0)
    act = model.active_set(robot.evaluate(q[None]), clear, per_knot=400, margin_m=10.0)
    cand0 = model.candidates(robot.evaluate(q[None], False), clear)
    eps = 1e-6
    checked = 0
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        dp = model.candidates(robot.evaluate((q + dq)[None], False), clear).distance[0]
        dm = model.candidates(robot.evaluate((q - dq)[None], False), clear).distance[0]
        with np.errstate(invalid="ignore"):  # the fixed base link has no world pairs (inf)
            fd = (dp - dm) / (2 * eps)
        for m in range(act.distance.shape[1]):
            if not act.active[0, m]:
                continue
            match = np.flatnonzero(np.abs(cand0.distance[0] - act.distance[0, m]) < 1e-12)
            if len(match) != 1:
                continue
            np.testing.assert_allclose(act.gradient[0, m, j], fd[match[0]], atol=1e-6)
            checked += 1
    assert checked > 100  # world spheres, box, table and self pairs all took part


def test_attaching_swaps_object_to_gripper_without_changing_shapes() -> None:
    robot = RobotSpheres(Pose(), attach_capacity=64)
    local = np.random.default_rng(0).uniform(-0.03, 0.03, (50, 3))
    obj = ObjectSpheres(local, np.full(50, 0.004), Pose(np.array([0.5, 0.2, 0.1])))
    world = WorldPool.build(None, None, table_z=0.0, objects={"box": obj})
    model = CollisionModel(robot, world)
    q = pc.Q_HOME[None].repeat(4, axis=0)
    clear = Clearances(0.01, 0.01)
    before = model.active_set(robot.evaluate(q), clear, 16, 0.05)
    shapes = (robot.radii.shape, robot.active.shape)
    world.set_active("box", False)
    robot.attach(local, obj.radii)
    state = robot.evaluate(q)
    after = model.active_set(state, clear, 16, 0.05)
    assert (robot.radii.shape, robot.active.shape) == shapes
    assert after.distance.shape == before.distance.shape
    assert state.centers.shape[1] == robot.n_robot + 50
    cand = model.candidates(state, clear)
    assert not np.any(cand.group == world.group_index("box"))
    # The carried spheres sit where the TCP frame puts them.
    T_tcp, _ = robot.tcp(q[:1])
    expected = local @ T_tcp[0, :3, :3].T + T_tcp[0, :3, 3]
    np.testing.assert_allclose(state.centers[0, robot.n_robot :], expected, atol=1e-12)
    robot.detach()
    world.set_active("box", True)
    assert robot.evaluate(q).centers.shape[1] == robot.n_robot


def test_self_pairs_are_cached_on_disk_and_a_bad_cache_is_recomputed(tmp_path, monkeypatch) -> None:
    from retarget.planner.collision import robot as robot_module

    monkeypatch.setenv("DEMOBRIDGE_CACHE", str(tmp_path))
    calls = []

    def compute() -> np.ndarray:
        calls.append(1)
        return np.array([[0, 5], [1, 7]])

    key = (b"centres", b"radii")
    first = robot_module._cached_on_disk(key, compute)
    (path,) = (tmp_path / "self_pairs").iterdir()
    again = robot_module._cached_on_disk(key, compute)
    assert len(calls) == 1 and np.array_equal(first, again)
    path.write_bytes(b"not an array")
    assert np.array_equal(robot_module._cached_on_disk(key, compute), first)
    assert len(calls) == 2
