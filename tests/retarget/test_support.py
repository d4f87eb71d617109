"""Where a carried object comes to rest, against the task objects' known dimensions."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from demobridge_env.pose import Pose
from retarget.bench.tasks import task_env
from retarget.coordinator.support import hull_in_world, resting_pose, top_under
from retarget.planner.scene_world import object_hull
from tasks.common import TABLE
from tasks.cup_stack import LARGE_RADIUS_M, SMALL_HEIGHT_M, SMALL_RADIUS_M
from tasks.mug_on_plate import MUG_RADIUS_M, PLATE_RADIUS_M, PLATE_THICKNESS_M

FLOOR_Z = TABLE.height_m
TOL_M = 1e-9


def _yawed(x: float, y: float, z: float, yaw: float = 0.0) -> Pose:
    return Pose(np.array([x, y, z]), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]))


@pytest.fixture(scope="module")
def mug_scene() -> dict[str, trimesh.Trimesh]:
    compiled = task_env("mug_on_plate").compiled
    return {name: object_hull(compiled, name) for name in ("mug", "plate")}


@pytest.fixture(scope="module")
def cup_scene() -> dict[str, trimesh.Trimesh]:
    compiled = task_env("cup_stack").compiled
    return {name: object_hull(compiled, name) for name in ("cup_large", "cup_small")}


def test_top_under_a_wedge_follows_its_sloped_top() -> None:
    """A wedge whose top is the plane z = 0.1 + 0.5 x over x, y in [-0.1, 0.1]."""
    xy = [(x, y) for x in (-0.1, 0.1) for y in (-0.1, 0.1)]
    points = [(x, y, 0.0) for x, y in xy] + [(x, y, 0.1 + 0.5 * x) for x, y in xy]
    wedge = trimesh.convex.convex_hull(np.array(points))
    query = np.array([[-0.05, 0.0], [0.0, 0.07], [0.08, -0.09]])
    np.testing.assert_allclose(top_under(wedge, query), 0.1 + 0.5 * query[:, 0], atol=TOL_M)


def test_top_under_is_minus_infinity_off_the_hull(mug_scene) -> None:
    plate = hull_in_world(mug_scene["plate"], _yawed(0.5, 0.16, 0.0))
    x = 0.5 + np.array([0.0, 0.5, 1.2, -5.0]) * PLATE_RADIUS_M  # centre, inside, off, far off
    query = np.stack([x, np.full(4, 0.16)], axis=1)
    tops = top_under(plate, query)
    np.testing.assert_allclose(tops[:2], PLATE_THICKNESS_M, atol=TOL_M)
    assert np.all(np.isneginf(tops[2:]))


@pytest.mark.parametrize("drop_m", [0.0, 0.004])
def test_mug_above_the_plate_rests_on_its_top(mug_scene, drop_m: float) -> None:
    plate = hull_in_world(mug_scene["plate"], _yawed(0.5, 0.16, 0.0))
    # Off centre but well inside the rim, turned and high above.
    offset = PLATE_RADIUS_M - MUG_RADIUS_M - 0.02
    above = _yawed(0.5 + offset, 0.16, 0.3, 1.1)
    rest = resting_pose(mug_scene["mug"], above, [plate], FLOOR_Z, drop_m)
    np.testing.assert_allclose(rest.position[:2], above.position[:2])
    np.testing.assert_allclose(rest.quat_wxyz, above.quat_wxyz)
    # The mug's origin is the centre of its bottom face.
    assert rest.position[2] == pytest.approx(PLATE_THICKNESS_M + drop_m, abs=TOL_M)


def test_a_mug_sunk_into_the_plate_is_lifted_onto_it(mug_scene) -> None:
    plate = hull_in_world(mug_scene["plate"], _yawed(0.5, 0.16, 0.0))
    rest = resting_pose(mug_scene["mug"], _yawed(0.5, 0.16, -0.05), [plate], FLOOR_Z)
    assert rest.position[2] == pytest.approx(PLATE_THICKNESS_M, abs=TOL_M)


@pytest.mark.parametrize("offset_m", [0.0, 0.01])
def test_large_cup_rests_on_the_small_cups_rim_not_the_table(cup_scene, offset_m) -> None:
    assert LARGE_RADIUS_M > SMALL_RADIUS_M  # the wide base overhangs the rim
    small = hull_in_world(cup_scene["cup_small"], _yawed(0.52, 0.14, 0.0, 0.4))
    above = _yawed(0.52 + offset_m, 0.14, 0.25, -0.7)
    rest = resting_pose(cup_scene["cup_large"], above, [small], FLOOR_Z, drop_m=0.002)
    assert rest.position[2] == pytest.approx(SMALL_HEIGHT_M + 0.002, abs=TOL_M)


def test_off_every_support_an_object_rests_on_the_table(cup_scene) -> None:
    small = hull_in_world(cup_scene["cup_small"], _yawed(0.52, 0.14, 0.0))
    # Clear of the small cup: more than both radii apart.
    beside = _yawed(0.52, 0.14 - (LARGE_RADIUS_M + SMALL_RADIUS_M + 0.01), 0.25)
    rest = resting_pose(cup_scene["cup_large"], beside, [small], FLOOR_Z, drop_m=0.003)
    assert rest.position[2] == pytest.approx(FLOOR_Z + 0.003, abs=TOL_M)
    no_supports = resting_pose(cup_scene["cup_large"], beside, [], FLOOR_Z)
    assert no_supports.position[2] == pytest.approx(FLOOR_Z, abs=TOL_M)
