"""The planner's world from a compiled scene: hull spheres inside and covering, boxes, poses."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from numpy.typing import NDArray

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from retarget.bench.tasks import TASK_ENV_IDS, task_env
from retarget.planner.collision.distance import primitive_sdf
from retarget.planner.collision.world import CYLINDER, WorldPool
from retarget.planner.scene_world import MAX_OBJECT_SPHERES, build_world, hull_spheres, object_hull
from tasks.common import TABLE
from tasks.mug_on_plate import PLATE_RADIUS_M, PLATE_THICKNESS_M

EPS_M = 1e-9
TASKS = tuple(TASK_ENV_IDS)


@pytest.fixture(scope="module")
def envs() -> dict[str, DemoBridgeEnv]:
    return {task: task_env(task) for task in TASKS}


def graspable(env: DemoBridgeEnv) -> list[str]:
    return [o.name for o in env.compiled.spec.objects if o.graspable]


def task_objects() -> list[tuple[str, str]]:
    envs = {task: task_env(task) for task in TASKS}
    return [(task, name) for task, env in envs.items() for name in graspable(env)]


TASK_OBJECTS = task_objects()


def depth_inside(hull: trimesh.Trimesh, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """How far each point lies inside the hull: the smallest distance to its face planes."""
    n = hull.face_normals
    d = np.einsum("ij,ij->i", n, hull.triangles[:, 0])
    return np.asarray((d[None, :] - points @ n.T).min(axis=1))


def gap_to_spheres(
    points: NDArray[np.float64], centers: NDArray[np.float64], radii: NDArray[np.float64]
) -> NDArray[np.float64]:
    """How far each point lies outside the union of spheres (negative inside)."""
    dist = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=2) - radii[None, :]
    return np.asarray(dist.min(axis=1))


@pytest.mark.parametrize(("task", "name"), TASK_OBJECTS)
def test_hull_spheres_lie_inside_the_hull(envs, task: str, name: str) -> None:
    hull = object_hull(envs[task].compiled, name)
    centers, radii = hull_spheres(hull)
    depth = depth_inside(hull, centers)
    worst = int(np.argmin(depth - radii))
    assert np.all(depth >= radii - 1e-6), (
        f"sphere {worst} of the {name} pokes {(radii[worst] - depth[worst]) * 1e3:.1f} mm "
        "out of its hull"
    )


@pytest.mark.parametrize(("task", "name"), TASK_OBJECTS)
def test_hull_spheres_fit_the_attachment_slot(envs, task: str, name: str) -> None:
    centers, radii = hull_spheres(object_hull(envs[task].compiled, name))
    assert 0 < len(centers) <= MAX_OBJECT_SPHERES
    assert radii.shape == (len(centers),) and np.all(radii > 0)


def test_hull_spheres_cover_a_box_face_within_the_documented_dip() -> None:
    """Away from edges a face is within 0.28 r of a sphere surface (feet <= 0.8 r apart:
    sqrt(1 + 0.8**2) - 1 = 0.28), plus a little for the finite sampling of the feet."""
    hull = trimesh.creation.box(extents=(0.12, 0.10, 0.08))
    r = 0.01
    centers, radii = hull_spheres(hull, radius_m=r, max_spheres=10_000)
    np.testing.assert_allclose(radii, r)  # small enough for no growth
    points, _ = trimesh.sample.sample_surface(hull, 4000, seed=1)
    lo, hi = hull.bounds
    # In-face distance to the nearest edge: the second smallest distance to a box side.
    # Feet within 0.8 r of a point 1.8 r from every edge are a radius clear of the edges.
    to_edges = np.sort(np.minimum(points - lo, hi - points), axis=1)[:, 1]
    interior = points[to_edges >= 1.8 * r]
    assert len(interior) > 1000
    dip_bound = np.sqrt(1 + 0.8**2) - 1
    assert gap_to_spheres(interior, centers, radii).max() <= (dip_bound + 0.02) * r


@pytest.mark.parametrize(("task", "name"), TASK_OBJECTS)
def test_hull_spheres_leave_no_hole_in_the_surface(envs, task: str, name: str) -> None:
    """Inset spheres of radius r round off edges: at a box corner the nearest centre is
    sqrt(3) r away, so the union dips 0.73 r there; nowhere may it dip a whole radius."""
    hull = object_hull(envs[task].compiled, name)
    centers, radii = hull_spheres(hull)
    points, _ = trimesh.sample.sample_surface(hull, 4000, seed=2)
    assert gap_to_spheres(points, centers, radii).max() <= radii.max()


def test_static_plate_becomes_its_exact_cylinder(envs) -> None:
    compiled = envs["mug_on_plate"].compiled
    plate = next(o for o in compiled.spec.objects if o.name == "plate")
    mug = next(o for o in compiled.spec.objects if o.name == "mug")
    world = build_world(compiled, {"mug": mug.T_world_object})
    assert world.groups == ("obstacles", "mug", "plate")
    assert world.prim_kind.tolist() == [CYLINDER]
    assert world.prim_group.tolist() == [world.group_index("plate")]
    np.testing.assert_allclose(world.prim_size[0, :2], [PLATE_RADIUS_M, PLATE_THICKNESS_M / 2])
    # It stands on the table where the plate is; a point just past its rim, where the old
    # bounding box's corner was, is outside it.
    centre = plate.T_world_object.position + [0, 0, PLATE_THICKNESS_M / 2]
    np.testing.assert_allclose(world.prim_T_world[0, :3, 3], centre, atol=1e-9)
    corner = centre + np.array([0.9, 0.9, 0.0]) * PLATE_RADIUS_M
    d, _ = primitive_sdf(corner[None], world.prim_T_world, world.prim_size, world.prim_kind)
    assert d[0] == pytest.approx((0.9 * np.sqrt(2) - 1) * PLATE_RADIUS_M, abs=1e-9)
    assert world.table_z == TABLE.height_m


def test_convex_pieces_are_their_face_planes() -> None:
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.05
    pose = Pose(np.array([0.5, 0.0, 0.2]), np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)]))
    world = WorldPool.build(table_z=None, convex=[("block", pose, cube)])
    assert world.groups == ("obstacles", "block") and len(world.planes) == 6
    local = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.0], [0.0, 0.0, -0.06], [0.07, 0.07, 0.0]])
    points = pose.transform_points(local)
    n = len(points)
    d, grad = primitive_sdf(
        points,
        np.repeat(world.prim_T_world, n, axis=0),
        np.repeat(world.prim_size, n, axis=0),
        np.repeat(world.prim_kind, n),
        world.planes,
    )
    # inside: minus the depth; on a face's side: exact; off an edge: the plane bound (0.02),
    # below the true 0.028, never above it
    np.testing.assert_allclose(d, [-0.05, 0.03, 0.01, 0.02], atol=1e-9)
    np.testing.assert_allclose(grad[1], pose.as_matrix()[:3, 0], atol=1e-9)


def _yawed(x: float, y: float, z: float, yaw: float) -> Pose:
    return Pose(np.array([x, y, z]), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))


def test_graspable_objects_are_groups_at_their_poses(envs) -> None:
    compiled = envs["cup_stack"].compiled
    poses = {"cup_large": _yawed(0.4, -0.2, 0.0, 0.3), "cup_small": _yawed(0.55, 0.1, 0.0, -1.0)}
    world = build_world(compiled, poses)
    assert set(world.groups[1:]) == set(poses) and world.groups[0] == "obstacles"
    assert len(world.prim_size) == 0  # no static objects in this scene
    for name, pose in poses.items():
        spheres = world.sphere_centers[world.sphere_group == world.group_index(name)]
        hull_world = trimesh.Trimesh(
            pose.transform_points(object_hull(compiled, name).vertices), process=False
        ).convex_hull
        assert len(spheres) > 0
        assert np.all(depth_inside(hull_world, spheres) > 0)


def test_moving_one_object_moves_its_spheres_rigidly(envs) -> None:
    compiled = envs["cup_stack"].compiled
    a = {"cup_large": _yawed(0.4, -0.2, 0.0, 0.3), "cup_small": _yawed(0.55, 0.1, 0.0, -1.0)}
    tipped = np.array([np.cos(0.6), np.sin(0.6) / np.sqrt(2), np.sin(0.6) / np.sqrt(2), 0.0])
    b = {**a, "cup_large": Pose(np.array([0.3, 0.05, 0.1]), tipped)}
    world_a, world_b = build_world(compiled, a), build_world(compiled, b)
    large = world_a.group_index("cup_large")
    assert world_b.group_index("cup_large") == large
    moved = world_a.sphere_group == large
    T_b_a = b["cup_large"] @ a["cup_large"].inverse()
    np.testing.assert_allclose(
        world_b.sphere_centers[moved],
        T_b_a.transform_points(world_a.sphere_centers[moved]),
        atol=1e-12,
    )
    np.testing.assert_array_equal(world_b.sphere_centers[~moved], world_a.sphere_centers[~moved])
    np.testing.assert_array_equal(world_b.sphere_radii, world_a.sphere_radii)
