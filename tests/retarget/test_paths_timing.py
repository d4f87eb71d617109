"""Demonstrated paths bent to new end poses, and knot times within the velocity limits."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.coordinator.paths import compose_path, thin, warp_path
from retarget.planner.timing import knot_times, uniform_dt


def _axis_angle(axis: tuple[float, float, float], angle: float) -> NDArray[np.float64]:
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a])


def _rotation_angle(qa: NDArray[np.float64], qb: NDArray[np.float64]) -> float:
    return float(2 * np.arccos(np.clip(abs(qa @ qb), 0.0, 1.0)))


def curved_path(n: int = 40) -> NDArray[np.float64]:
    """A lifting arc that turns 90 degrees about z and tilts a little: rows (x, y, z, quat)."""
    s = np.linspace(0.0, 1.0, n)
    rows = []
    for si in s:
        q = (
            Pose(quat_wxyz=_axis_angle((0, 0, 1), np.pi / 2 * si))
            @ Pose(quat_wxyz=_axis_angle((1, 0, 0), 0.3 * np.sin(np.pi * si)))
        ).quat_wxyz
        rows.append([0.4 + 0.2 * si, 0.1 * np.sin(np.pi * si), 0.1 + 0.15 * si, *q])
    return np.array(rows)


def test_warp_path_starts_and_ends_exactly_at_the_given_poses() -> None:
    path = curved_path()
    start = Pose(np.array([0.35, -0.05, 0.12]), _axis_angle((0, 1, 1), 0.4))
    end = Pose(np.array([0.62, 0.08, 0.2]), _axis_angle((1, 0, 2), 2.0))
    out = warp_path(path, start, end)
    assert out.shape == path.shape
    np.testing.assert_allclose(out[0, :3], start.position, atol=1e-12)
    np.testing.assert_allclose(out[-1, :3], end.position, atol=1e-12)
    assert _rotation_angle(out[0, 3:], start.quat_wxyz) < 1e-6
    assert _rotation_angle(out[-1, 3:], end.quat_wxyz) < 1e-6
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:], axis=1), 1.0, atol=1e-9)


def test_warp_path_keeps_a_path_whose_ends_already_match() -> None:
    path = curved_path()
    out = warp_path(path, Pose.from_array(path[0]), Pose.from_array(path[-1]))
    np.testing.assert_allclose(out[:, :3], path[:, :3], atol=1e-12)
    angles = [_rotation_angle(a, b) for a, b in zip(out[:, 3:], path[:, 3:], strict=True)]
    assert max(angles) < 1e-6


def test_warp_path_blends_a_translation_linearly_in_arc_length() -> None:
    """Moving only the end by d shifts the point halfway along a straight path by d / 2."""
    n = 21
    path = np.zeros((n, 7))
    path[:, 0] = np.linspace(0.0, 0.2, n)
    path[:, 3] = 1.0
    d = np.array([0.0, 0.04, -0.02])
    out = warp_path(path, Pose.from_array(path[0]), Pose(path[-1, :3] + d))
    s = np.linspace(0.0, 1.0, n)
    np.testing.assert_allclose(out[:, :3], path[:, :3] + s[:, None] * d, atol=1e-12)


def test_thin_keeps_the_ends_and_at_most_max_points() -> None:
    path = np.arange(7 * 200, dtype=np.float64).reshape(200, 7)
    thinned = thin(path, max_points=16)
    assert len(thinned) <= 16
    np.testing.assert_array_equal(thinned[0], path[0])
    np.testing.assert_array_equal(thinned[-1], path[-1])
    assert np.all(np.diff(thinned[:, 0]) > 0)  # rows stay in order, none repeated
    short = path[:10]
    np.testing.assert_array_equal(thin(short, max_points=16), short)


def test_compose_path_matches_homogeneous_matrix_products() -> None:
    path = curved_path(10)
    T_right = Pose(np.array([0.0, 0.02, 0.1]), _axis_angle((1, 0, 0), np.pi))
    out = compose_path(path, T_right)
    for row, composed in zip(path, out, strict=True):
        expected = Pose.from_array(row).as_matrix() @ T_right.as_matrix()
        np.testing.assert_allclose(Pose.from_array(composed).as_matrix(), expected, atol=1e-12)


def fast_then_slow(n_fast: int = 20, n_slow: int = 20) -> NDArray[np.float64]:
    """Joint 0 moves 0.1 rad per knot, then 0.001 rad per knot; joint 3 drifts slowly."""
    steps = np.concatenate([np.full(n_fast, 0.1), np.full(n_slow, 0.001)])
    q = np.tile(pc.Q_HOME, (len(steps) + 1, 1))
    q[:, 0] += np.concatenate([[0.0], np.cumsum(steps)]) - 1.0
    q[:, 3] += np.linspace(0.0, 0.02, len(q))
    return q


@pytest.mark.parametrize("scale", [1.0, 0.4])
def test_knot_times_increase_and_respect_the_scaled_joint_limits(scale: float) -> None:
    q = fast_then_slow()
    t = knot_times(q, velocity_scale=scale, acceleration_scale=scale)
    assert t.shape == (len(q),) and t[0] == 0.0
    dt = np.diff(t)
    assert np.all(dt > 0)
    velocity = np.diff(q, axis=0) / dt[:, None]
    assert np.all(np.abs(velocity) <= pc.DQ_MAX * scale * (1 + 1e-9))
    # Accelerations too, as finite differences on the uneven knots.
    acceleration = np.diff(velocity, axis=0) / ((dt[:-1] + dt[1:]) / 2)[:, None]
    assert np.all(np.abs(acceleration) <= pc.DDQ_MAX * scale * (1 + 1e-9))


def test_knot_times_keep_random_paths_of_mixed_pace_within_the_joint_limits() -> None:
    rng = np.random.default_rng(0)
    for _ in range(100):
        # Each knot's step is small, medium or large, so the pace changes abruptly.
        steps = rng.normal(size=(30, 7)) * rng.choice([0.002, 0.02, 0.1], size=(30, 1))
        q = pc.Q_HOME + np.concatenate([np.zeros((1, 7)), np.cumsum(steps, axis=0)])
        dt = np.diff(knot_times(q))
        velocity = np.diff(q, axis=0) / dt[:, None]
        acceleration = np.diff(velocity, axis=0) / ((dt[:-1] + dt[1:]) / 2)[:, None]
        assert np.all(np.abs(velocity) <= pc.DQ_MAX * (1 + 1e-9))
        assert np.all(np.abs(acceleration) <= pc.DDQ_MAX * (1 + 1e-9))


def test_knot_times_run_a_slow_stretch_much_faster_than_a_uniform_dt() -> None:
    n_fast, n_slow = 20, 20
    q = fast_then_slow(n_fast, n_slow)
    t = knot_times(q)
    # Leave out a few intervals after the change of pace, where speeds are blended.
    settled = slice(n_fast + 4, None)
    slow_knot = float(np.diff(t)[settled].sum())
    slow_uniform = uniform_dt(q) * len(np.diff(t)[settled])
    assert slow_knot < 0.25 * slow_uniform
    # A path of one pace gets the uniform spacing (up to the blending).
    even = fast_then_slow(n_fast, 0)
    np.testing.assert_allclose(np.diff(knot_times(even))[3:-3], uniform_dt(even), rtol=1e-9)
