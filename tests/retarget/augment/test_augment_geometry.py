"""The pieces under the augmentation: footprints, the reachable region, rigid blending."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.pose import Pose
from demobridge_env.robot.reach import REACH_MAX_M, SHOULDER_M
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec, TableSpec
from retarget.augment.footprint import Extent, object_extent
from retarget.augment.region import base_radius_m, reach_region
from retarget.augment.rigid import Rigid, RigidTrack, blend, smoothstep


def _yaw(theta: float) -> np.ndarray:
    return np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)])


def test_footprint_of_an_offset_box_and_a_cylinder() -> None:
    box = PartSpec("box", size=(0.02, 0.03, 0.04), T_object_part=Pose(np.array([0.1, 0, 0.04])))
    cylinder = PartSpec("cylinder", size=(0.05, 0.01), T_object_part=Pose(np.array([0, 0, 0.01])))
    ext = object_extent(ObjectSpec("o", (box, cylinder), Pose(), 0.1))
    assert ext.radius_m == pytest.approx(np.hypot(0.12, 0.03))
    assert (ext.bottom_m, ext.top_m) == pytest.approx((0.0, 0.08))
    alone = object_extent(ObjectSpec("c", (cylinder,), Pose(), 0.1))
    # The enclosing polygon of the rim is at most 1% wider than the circle.
    assert 0.05 <= alone.radius_m <= 0.0505


def test_region_is_the_reach_annulus_in_front_of_the_base_clipped_to_the_table() -> None:
    table = TableSpec(size_xy_m=(1.2, 0.9), height_m=0.0, center_xy_m=(0.45, 0.0))
    spec = SceneSpec(name="s", table=table)
    ext = Extent(radius_m=0.04, bottom_m=0.0, top_m=0.1)
    region = reach_region(spec, ext, gap_m=0.02, margin_m=0.0, max_azimuth_rad=np.pi / 2)
    dz = SHOULDER_M - 0.05  # the shoulder above the plane half-way up the object
    assert region.r_max_m == pytest.approx(np.sqrt(REACH_MAX_M**2 - dz**2))
    assert region.r_min_m == pytest.approx(base_radius_m() + 0.04 + 0.02)
    assert 0.1 < base_radius_m() < 0.3  # the Panda's base and first link, from its spheres
    assert region.contains(np.array([0.5, 0.0]))
    assert not region.contains(np.array([0.1, 0.0]))  # on the base
    assert not region.contains(np.array([region.r_max_m + 0.01, 0.0]))  # out of reach
    assert not region.contains(np.array([0.3, 0.44]))  # hangs over the table's edge
    assert not region.contains(np.array([-0.3, 0.1]))  # behind the base
    rng = np.random.default_rng(0)
    spots = np.array([region.sample(rng, 100) for _ in range(500)])
    assert all(region.contains(xy) for xy in spots)
    assert spots[:, 1].min() < -0.3 and spots[:, 1].max() > 0.3 and spots[:, 0].max() > 0.6


def test_region_follows_a_turned_base() -> None:
    base = Pose(np.array([0.45, -0.5, 0.0]), _yaw(np.pi / 2))  # at the table's edge, facing +y
    spec = SceneSpec(name="s", table=TableSpec(size_xy_m=(1.2, 0.9), center_xy_m=(0.45, 0.0)))
    spec = SceneSpec(name="s", table=spec.table, robot=type(spec.robot)(T_world_base=base))
    region = reach_region(
        spec, Extent(0.04, 0.0, 0.1), gap_m=0.0, margin_m=0.05, max_azimuth_rad=np.pi / 2
    )
    assert region.contains(np.array([0.45, -0.1]))
    assert not region.contains(np.array([0.45, -0.5 + region.r_min_m - 0.01]))


def test_blend_ends_at_both_transforms_and_moves_the_pivot_straight() -> None:
    A = Rigid(_yaw(0.2), np.array([0.1, 0.0, 0.0]))
    B = Rigid(_yaw(1.4), np.array([-0.2, 0.3, 0.05]))
    pivot = np.array([0.5, -0.1, 0.2])
    w = np.array([0.0, 0.25, 1.0])
    quat, trans = blend(A, B, w, np.tile(pivot, (3, 1)))
    track = RigidTrack(quat, trans)
    at_a, mid, at_b = track.apply_points(np.tile(pivot, (3, 1)))
    a = A.apply_pose(Pose(pivot)).position
    b = B.apply_pose(Pose(pivot)).position
    np.testing.assert_allclose(at_a, a, atol=1e-12)
    np.testing.assert_allclose(at_b, b, atol=1e-12)
    np.testing.assert_allclose(mid, a + 0.25 * (b - a), atol=1e-12)
    yaw_mid = 2 * np.arctan2(quat[1, 3], quat[1, 0])
    assert yaw_mid == pytest.approx(0.2 + 0.25 * 1.2)


def test_rigid_track_moves_poses_like_pose_composition_and_keeps_gaps() -> None:
    T = Rigid(_yaw(0.7), np.array([0.3, -0.1, 0.0]))
    poses = np.array([[0.4, 0.2, 0.1, *_yaw(0.3)], [np.nan] * 7])
    moved = RigidTrack.constant(T, 2).apply_poses(poses)
    expected = T.apply_pose(Pose.from_array(poses[0]))
    np.testing.assert_allclose(moved[0, :3], expected.position, atol=1e-12)
    assert abs(moved[0, 3:] @ expected.quat_wxyz) == pytest.approx(1.0)
    assert np.isnan(moved[1]).all()


def test_rigid_between_maps_old_pose_to_new() -> None:
    old = Pose(np.array([0.5, -0.2, 0.0]), _yaw(0.4))
    new = Pose(np.array([0.3, 0.25, 0.0]), _yaw(-1.0))
    got = Rigid.between(old, new).apply_pose(old)
    np.testing.assert_allclose(got.as_matrix(), new.as_matrix(), atol=1e-12)


def test_smoothstep_is_flat_at_both_ends() -> None:
    s = smoothstep(np.array([-1.0, 0.0, 1e-4, 0.5, 1 - 1e-4, 1.0, 2.0]))
    np.testing.assert_allclose(s[[0, 1, 3, 5, 6]], [0.0, 0.0, 0.5, 1.0, 1.0])
    assert s[2] < 1e-6 and s[4] > 1 - 1e-6
