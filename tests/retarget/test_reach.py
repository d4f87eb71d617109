"""Path alteration rules (touch-downs, reach), path fidelity, and automatic robot placement."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.pose import Pose
from demobridge_env.robot.reach import REACH_MAX_M, reach_offsets, shoulder
from retarget.coordinator.reach import TOUCHDOWN_CLEARANCE_M, lift_touchdowns, path_fidelity
from retarget.placement import BASE_CLEARANCE_M, auto_base
from tasks.mug_on_plate import MugOnPlate
from tasks.synthetic.demos import synthetic_demo


def _upright_path(z: np.ndarray) -> np.ndarray:
    path = np.zeros((len(z), 7))
    path[:, 0] = np.linspace(0.4, 0.6, len(z))
    path[:, 2] = z
    path[:, 3] = 1.0
    return path


def test_touch_downs_inside_a_hold_are_lifted_and_the_ends_kept() -> None:
    z = np.concatenate([np.linspace(0, 0.1, 10), np.linspace(0.1, 0.0, 5),
                        np.linspace(0.0, 0.1, 5), np.linspace(0.1, 0.0, 10)])  # fmt: skip
    out = lift_touchdowns(_upright_path(z), floor_z=0.0)
    assert out[0, 2] == 0.0 and out[-1, 2] == 0.0  # set off from and put down on the table
    middle = out[10:20, 2]
    assert middle.min() == pytest.approx(TOUCHDOWN_CLEARANCE_M)  # the touch-down is carried
    assert np.array_equal(out[:, :2], _upright_path(z)[:, :2])


def test_a_tilted_object_dipping_low_is_not_a_touch_down() -> None:
    z = np.concatenate([np.linspace(0, 0.1, 10), [-0.02] * 5, np.linspace(0.1, 0.0, 10)])
    path = _upright_path(z)
    half = np.deg2rad(100) / 2
    path[10:15, 3:] = [np.cos(half), np.sin(half), 0.0, 0.0]  # tipped 100 deg (a pour)
    assert np.array_equal(lift_touchdowns(path, 0.0), path)


def test_out_of_reach_points_come_onto_the_shell_along_the_shoulder_ray() -> None:
    base = Pose(np.array([0.1, 0.2, 0.0]))
    s = shoulder(base)
    points = np.array([s + [0.5, 0.0, 0.0], s + [0.0, 0.0, 1.2], s + [0.6, 0.6, 0.3]])
    moved = points + reach_offsets(points, base)
    assert np.allclose(moved[0], points[0])  # in reach: untouched
    for p, q in zip(points[1:], moved[1:], strict=True):
        assert np.linalg.norm(q - s) == pytest.approx(REACH_MAX_M)
        direction = (p - s) / np.linalg.norm(p - s)
        assert np.allclose((q - s) / np.linalg.norm(q - s), direction)


def test_path_fidelity_of_an_exact_and_of_an_offset_execution() -> None:
    path = _upright_path(np.linspace(0.0, 0.2, 50))
    exact = path_fidelity(path, path, path, True)
    assert exact.ndtw == pytest.approx(1.0) and exact.max_deviation_m == pytest.approx(0.0)
    assert exact.altered_fraction == 0.0
    shifted = path.copy()
    shifted[:, 1] += 0.05
    off = path_fidelity(path, shifted, shifted, True, demonstrated_s=2.0, executed_s=5.0)
    assert off.max_deviation_m == pytest.approx(0.05)
    assert off.ndtw < 0.5 and off.altered_fraction == 1.0
    # the rules moved every pose and the robot followed what they made: all physics, no choice
    assert off.ndtw_reachable == pytest.approx(1.0)
    assert off.time_stretch == pytest.approx(2.5)
    assert exact.time_stretch is None  # no durations given


def test_auto_placement_faces_the_demonstrated_paths_from_the_table_edge() -> None:
    spec = MugOnPlate().scene()
    demo, _ = synthetic_demo("mug_on_plate", 0)
    placement = auto_base(spec, demo, ["mug"])
    base = placement.T_world_base
    cx, cy = spec.table.center_xy_m
    hx, hy = (s / 2 for s in spec.table.size_xy_m)
    on_edge = min(hx - abs(base.position[0] - cx), hy - abs(base.position[1] - cy))
    assert on_edge < 0.2  # near an edge of the table, on it
    assert placement.score > 0.9  # nearly every demonstrated position comfortably reachable
    facing = base.rotation_matrix()[:, 0]
    to_paths = demo.object_poses["mug"][:, :2].mean(axis=0) - base.position[:2]
    assert facing[:2] @ to_paths > 0  # it faces the work, not away from it
    objects = np.array([o.T_world_object.position[:2] for o in spec.objects])
    assert np.linalg.norm(objects - base.position[:2], axis=1).min() >= BASE_CLEARANCE_M
