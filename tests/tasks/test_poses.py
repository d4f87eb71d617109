"""Poses and pauses read off a noisy object track: medoid, upright snapping, dwells."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from tasks.poses import (
    DWELL_MIN_S,
    find_dwell,
    quat_angle,
    robust_pose,
    upright,
)

FPS = 30.0


def _axis_angle(axis: tuple[float, float, float], angle: float) -> NDArray[np.float64]:
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a])


def _yaw_of_x_axis(pose: Pose) -> float:
    R = pose.rotation_matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


Z_FLIP = Pose(quat_wxyz=_axis_angle((0, 0, 1), np.pi))


def test_robust_pose_ignores_a_minority_of_flipped_orientations() -> None:
    rng = np.random.default_rng(3)
    true = Pose(np.array([0.5, -0.1, 0.02]), _axis_angle((0.1, 0.2, 1.0), 0.7))
    rows = []
    for i in range(9):
        wobble = Pose(quat_wxyz=_axis_angle(tuple(rng.normal(size=3)), 0.02))
        pose = true @ wobble @ (Z_FLIP if i in (2, 5, 6) else Pose())
        rows.append([*(true.position + rng.normal(scale=0.002, size=3)), *pose.quat_wxyz])
    rows[4][:3] = true.position + [0.3, 0.0, 0.0]  # a position outlier
    est = robust_pose(np.array(rows))
    assert float(quat_angle(est.quat_wxyz, true.quat_wxyz)) < 0.05  # not pi
    np.testing.assert_allclose(est.position, true.position, atol=0.005)


@pytest.mark.parametrize(
    ("tilt_axis", "tilt_rad"), [((1, 0, 0), 0.3), ((0, 1, 0), -0.25), ((1, 1, 0), 0.1)]
)
def test_upright_removes_tilt_and_keeps_position_and_heading(tilt_axis, tilt_rad) -> None:
    yaw = 2.4
    tilted = Pose(np.array([0.4, 0.1, 0.05]), _axis_angle((0, 0, 1), yaw)) @ Pose(
        quat_wxyz=_axis_angle(tilt_axis, tilt_rad)
    )
    up = upright(tilted)
    np.testing.assert_allclose(up.position, tilted.position)
    np.testing.assert_allclose(up.rotation_matrix()[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    # The heading is that of the object's x axis projected on the table.
    x = tilted.rotation_matrix()[:, 0]
    assert _yaw_of_x_axis(up) == pytest.approx(np.arctan2(x[1], x[0]), abs=1e-9)
    if tilt_axis == (1, 0, 0):  # tilting about x leaves the x axis, and so the yaw, alone
        assert _yaw_of_x_axis(up) == pytest.approx(yaw, abs=1e-9)


@pytest.mark.parametrize("tip_deg", [-80.0, -100.0, 85.0])
def test_upright_keeps_the_heading_when_the_x_axis_is_nearly_vertical(tip_deg: float) -> None:
    """Tipped about its y axis until its x axis is near vertical (or past it), an object
    keeps its horizontal y axis, and so its heading, when set upright."""
    yaw = -1.2
    tipped = Pose(quat_wxyz=_axis_angle((0, 0, 1), yaw)) @ Pose(
        quat_wxyz=_axis_angle((0, 1, 0), np.deg2rad(tip_deg))
    )
    assert abs(tipped.rotation_matrix()[2, 0]) > 0.9
    up = upright(tipped)
    np.testing.assert_allclose(up.rotation_matrix()[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(
        up.rotation_matrix()[:, 1], tipped.rotation_matrix()[:, 1], atol=1e-9
    )


def carried_path(pause_s: float, seed: int = 0) -> tuple[NDArray[np.float64], int, int]:
    """An object carried at 0.2 m/s for 1.5 s, held still ``pause_s`` (tilted 60 degrees, as
    in a pour), then carried on for 1.5 s; 3 mm tracking noise and a two-frame flip about
    its z axis in the pause. Returns the rows and the first and last frame of the pause."""
    rng = np.random.default_rng(seed)
    move = int(1.5 * FPS)
    pause = round(pause_s * FPS)
    speed = 0.2 / FPS  # metres per frame
    reach = move * speed
    x = np.concatenate(
        [np.arange(move) * speed, np.full(pause, reach), reach + np.arange(move) * speed]
    )
    n = len(x)
    tilt = np.concatenate([np.linspace(0, 1, move), np.ones(pause), np.linspace(1, 0, move)])
    rows = np.zeros((n, 7))
    rows[:, 0] = 0.4 + x
    rows[:, 2] = 0.2
    for i in range(n):
        q = Pose(quat_wxyz=_axis_angle((1, 0, 0), np.deg2rad(60) * tilt[i]))
        rows[i, 3:] = q.quat_wxyz
    rows[:, :3] += rng.normal(scale=0.003, size=(n, 3))
    first = move
    for i in (first + pause // 2, first + pause // 2 + 1):
        rows[i, 3:] = (Pose(quat_wxyz=rows[i, 3:]) @ Z_FLIP).quat_wxyz
    return rows, first, first + pause - 1


def test_find_dwell_finds_a_pause_in_noisy_flipping_tracks() -> None:
    """Raw 3 mm noise leaves ~0.01 m/s per axis on the smoothed speed, so a frame now and
    then crosses the 0.03 m/s threshold and splits the pause: the dwell returned is the
    longest still stretch, inside the pause and at least ``DWELL_MIN_S`` long."""
    for seed in range(20):
        path, first, last = carried_path(pause_s=1.5, seed=seed)
        dwell = find_dwell(path, FPS)
        assert dwell is not None, f"seed {seed}: no dwell in frames {first}..{last}"
        start, end = dwell
        # Within the pause, up to the smoothing window's half-width.
        assert first - 4 <= start <= end <= last + 4, f"seed {seed}: {dwell}"
        assert (end - start + 1) / FPS >= DWELL_MIN_S


def test_find_dwell_is_none_without_a_pause() -> None:
    path, _, _ = carried_path(pause_s=0.0)
    assert find_dwell(path, FPS) is None


def test_find_dwell_is_none_for_a_pause_shorter_than_the_minimum() -> None:
    path, _, _ = carried_path(pause_s=DWELL_MIN_S / 3)
    assert find_dwell(path, FPS) is None
