"""Hand keypoints to TCP poses: synthetic demos, equivariance, degenerate and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demobridge_env.errors import InvalidConfigError, InvalidDemoError
from demobridge_env.pose import Pose
from retarget.hand_gripper import HandGripperConfig, hand_to_gripper
from tasks import cup_stack, mug_on_plate, pour_milk
from tasks.synthetic.demos import synthetic_demo
from tasks.synthetic.hand import HandModel

HELD_RADIUS_M = {
    "mug": mug_on_plate.MUG_RADIUS_M,
    "cup_large": cup_stack.LARGE_RADIUS_M,
    "carton": pour_milk.CARTON_HALF_XY_M,
}


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.mark.parametrize("task", ["mug_on_plate", "cup_stack", "pour_milk"])
@pytest.mark.parametrize("seed", [0, 2, 3])
def test_tcp_at_grasp_frame_sits_on_held_object_axis(task: str, seed: int) -> None:
    _, truth = synthetic_demo(task, seed)
    name = truth.held_object
    frame = truth.grasp_frame[name]
    track = hand_to_gripper(truth.demo.hand_keypoints)
    T_world_tcp = track.T_world_tcp[frame]
    T_world_object = Pose.from_array(truth.demo.object_poses[name][frame])
    p_object = T_world_object.inverse().transform_points(T_world_tcp[None, :3, 3])[0]
    # The object is upright and centred on its z axis: the pinch centre is within 2 cm of it.
    assert np.hypot(p_object[0], p_object[1]) < 0.02
    assert 0.0 < p_object[2]
    # The pinch spans the object: its width is the object's diameter within a finger's slack.
    assert track.pinch_width_m[frame] == pytest.approx(2 * HELD_RADIUS_M[name], abs=0.015)
    closing, approach = T_world_tcp[:3, 1], T_world_tcp[:3, 2]
    assert abs(closing[2]) < np.sin(np.deg2rad(15))  # closing horizontal in both styles
    if truth.grasp_style == "top":
        assert approach[2] < -np.cos(np.deg2rad(30))
    else:
        assert abs(approach[2]) < np.sin(np.deg2rad(30))
    R = T_world_tcp[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_whole_hand_motion_maps_equivariantly() -> None:
    rng = np.random.default_rng(7)
    kp = np.stack([HandModel().keypoints_hand(c, 0.05) for c in (0.0, 0.5, 1.0)])
    kp = kp + rng.normal(scale=0.002, size=kp.shape)
    R, t = _random_rotation(rng), np.array([0.3, -0.2, 0.5])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    config = HandGripperConfig(
        offset_position_m=(0.01, -0.02, 0.005), offset_rotvec_rad=(0.1, 0.2, 0.3)
    )
    before = hand_to_gripper(kp, config).T_world_tcp
    after = hand_to_gripper(kp @ R.T + t, config).T_world_tcp
    np.testing.assert_allclose(after, T @ before, atol=1e-9)


def test_axes_follow_thumb_index_and_fingers_on_a_hand_built_from_numbers() -> None:
    # A flat right hand: wrist at the origin, MCPs at z = 0.09 spread along x (index at -x),
    # thumb tip at (-0.03, 0.04, 0.10), index tip at (0.01, 0.04, 0.10).
    kp = np.zeros((21, 3))
    for i, x in zip((5, 9, 13, 17), (-0.03, -0.01, 0.01, 0.03), strict=True):
        kp[i : i + 4] = [x, 0.0, 0.09]
    kp[1:5] = [-0.03, 0.04, 0.10]
    kp[8] = [0.01, 0.04, 0.10]
    track = hand_to_gripper(kp)
    T = track.T_world_tcp[0]
    np.testing.assert_allclose(T[:3, 3], [-0.01, 0.04, 0.10], atol=1e-12)
    np.testing.assert_allclose(T[:3, 1], [1.0, 0.0, 0.0], atol=1e-12)
    # Bisector of (0, 0, 1) and the unit vector towards (-0.01, 0.04, 0.10), minus its x part.
    to_grasp = np.array([-0.01, 0.04, 0.10]) / np.linalg.norm([-0.01, 0.04, 0.10])
    expected = np.array([0.0, to_grasp[1], 1.0 + to_grasp[2]])
    np.testing.assert_allclose(T[:3, 2], expected / np.linalg.norm(expected), atol=1e-12)
    np.testing.assert_allclose(track.palm_center[0], [0.0, 0.0, 0.072], atol=1e-12)
    assert track.pinch_width_m[0] == pytest.approx(0.04)
    assert not track.closing_fallback[0] and not track.approach_fallback[0]


def test_coincident_thumb_and_index_fall_back_to_palm_axes() -> None:
    kp = HandModel().keypoints_hand(1.0, 0.05)
    kp[4] = kp[8]
    track = hand_to_gripper(kp)
    assert track.closing_fallback[0]
    lateral = kp[17] - kp[5]
    np.testing.assert_allclose(track.T_world_tcp[0, :3, 1], lateral / np.linalg.norm(lateral))
    assert np.all(np.isfinite(track.T_world_tcp))


def test_approach_along_closing_axis_falls_back_to_palm_normal() -> None:
    kp = np.zeros((21, 3))
    for i, x in zip((5, 9, 13, 17), (-0.03, -0.01, 0.01, 0.03), strict=True):
        kp[i : i + 4] = [x, 0.0, 0.09]
    kp[1:5] = [0.0, 0.0, 0.05]  # thumb tip and index tip on the finger direction
    kp[8] = [0.0, 0.0, 0.15]
    track = hand_to_gripper(kp)
    assert track.approach_fallback[0]
    palm_normal = np.cross(kp[5] - kp[0], kp[17] - kp[0])
    np.testing.assert_allclose(
        track.T_world_tcp[0, :3, 2], palm_normal / np.linalg.norm(palm_normal), atol=1e-12
    )


def test_left_handedness_flips_the_palm_normal_fallback() -> None:
    kp = np.zeros((21, 3))
    for i, x in zip((5, 9, 13, 17), (-0.03, -0.01, 0.01, 0.03), strict=True):
        kp[i : i + 4] = [x, 0.0, 0.09]
    kp[1:5] = [0.0, 0.0, 0.05]
    kp[8] = [0.0, 0.0, 0.15]
    right = hand_to_gripper(kp).T_world_tcp[0, :3, 2]
    left = hand_to_gripper(kp, HandGripperConfig(handedness="left")).T_world_tcp[0, :3, 2]
    np.testing.assert_allclose(left, -right, atol=1e-12)


def test_nan_frames_are_named_in_the_error() -> None:
    kp = np.stack([HandModel().keypoints_hand(1.0, 0.05)] * 5)
    kp[3, 8, 1] = np.nan
    with pytest.raises(InvalidDemoError, match=r"frames 3\b"):
        hand_to_gripper(kp)
    with pytest.raises(InvalidDemoError, match="shape"):
        hand_to_gripper(np.zeros((5, 20, 3)))


def test_config_file_loads_and_rejects_unknown_keys(tmp_path: Path) -> None:
    assert HandGripperConfig.load() == HandGripperConfig()
    bad = tmp_path / "hg.yaml"
    bad.write_text("format_version: 1\nhandedness: right\noffset_m: [0, 0, 0]\n")
    with pytest.raises(InvalidConfigError, match="offset_m: unknown key"):
        HandGripperConfig.load(bad)
    bad.write_text("format_version: 1\nhandedness: both\n")
    with pytest.raises(InvalidConfigError, match="handedness: expected one of 'right', 'left'"):
        HandGripperConfig.load(bad)
    bad.write_text("format_version: 1\noffset_position_m: [0, 0]\n")
    with pytest.raises(InvalidConfigError, match="offset_position_m: expected 3 numbers, got 2"):
        HandGripperConfig.load(bad)
