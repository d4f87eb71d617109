"""Synthetic human demonstrations: validity, determinism, kinematics, ground truth and noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demobridge_env.demo_import import estimate_wrist_pose
from demobridge_env.demo_io import validate_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from tasks import cup_stack, mug_on_plate, pour_milk
from tasks.synthetic.demos import ROBOT_SIDE_PREGRASP_X_M, TASKS, synthetic_demo
from tasks.synthetic.hand import HandModel, bone_lengths
from tasks.synthetic.noise import NoiseModel, apply_noise, apply_noise_with_events

QUIET = NoiseModel(
    lateral_std_m=0.0, ray_std_m=0.0, drift_amplitude_m=0.0, occlusion_pull_m=0.0,
    spike_prob=0.0, gap_rate_per_s=0.0, object_position_std_m=0.0,
    object_rotation_std_deg=0.0, flip_rate_per_s=0.0,
)  # fmt: skip


def _angle_deg(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    dot = np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0.0, 1.0)
    return np.asarray(np.rad2deg(2.0 * np.arccos(dot)))


def _relative(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    return np.array(
        [(Pose.from_array(a).inverse() @ Pose.from_array(b)).as_matrix()
         for a, b in zip(T_world_a, T_world_b, strict=True)]
    )  # fmt: skip


@pytest.mark.parametrize("task", TASKS)
def test_every_task_demo_passes_validate_demo(task: str) -> None:
    for seed in (0, 1):
        demo, truth = synthetic_demo(task, seed)
        validate_demo(demo)
        assert truth.demo is demo
        assert truth.grasp_style in ("side", "top")
        assert set(truth.grasp_frame) == set(truth.release_frame) == {truth.held_object}
        assert 6.0 <= demo.t[-1] <= 12.5


def test_unknown_task_error_lists_valid_tasks() -> None:
    with pytest.raises(DemoBridgeError, match="mug_on_plate, cup_stack, pour_milk"):
        synthetic_demo("stack_plates", 0)


def test_same_seed_gives_identical_arrays_and_different_seeds_differ() -> None:
    a, _ = synthetic_demo("cup_stack", 5)
    b, _ = synthetic_demo("cup_stack", 5)
    c, _ = synthetic_demo("cup_stack", 6)
    np.testing.assert_array_equal(a.hand_keypoints, b.hand_keypoints)
    np.testing.assert_array_equal(a.object_poses["cup_large"], b.object_poses["cup_large"])
    assert a.hand_keypoints.shape != c.hand_keypoints.shape or not np.allclose(
        a.hand_keypoints, c.hand_keypoints
    )
    assert not np.allclose(a.object_poses["cup_large"][0], c.object_poses["cup_large"][0])


def test_seeds_vary_duration_grasp_style_and_feasibility() -> None:
    truths = [synthetic_demo("mug_on_plate", seed)[1] for seed in range(20)]
    durations = [t.demo.t[-1] for t in truths]
    assert max(durations) - min(durations) > 2.0
    assert {t.grasp_style for t in truths} == {"side", "top"}
    infeasible = [t for t in truths if t.infeasible_grasp]
    assert 1 <= len(infeasible) <= 10
    for t in infeasible:  # the hand passes next to the robot base before grasping
        before = t.demo.wrist_pose[: t.grasp_frame["mug"], 0]
        assert before.min() == pytest.approx(ROBOT_SIDE_PREGRASP_X_M, abs=0.03)
    for t in truths:
        if not t.infeasible_grasp:
            assert t.demo.wrist_pose[:, 0].min() > 0.3


@pytest.mark.parametrize("task", TASKS)
def test_bone_lengths_constant_in_clean_demo(task: str) -> None:
    demo, _ = synthetic_demo(task, 2)
    lengths = bone_lengths(demo.hand_keypoints)
    assert np.ptp(lengths, axis=0).max() < 1e-6
    assert 0.015 < lengths.min() and lengths.max() < 0.1


@pytest.mark.parametrize("task", TASKS)
def test_held_object_moves_rigidly_between_grasp_and_release_and_is_still_outside(
    task: str,
) -> None:
    for seed in (0, 3):
        demo, truth = synthetic_demo(task, seed)
        name = truth.held_object
        g, r = truth.grasp_frame[name], truth.release_frame[name]
        assert 0 < g < r < demo.num_frames - 1
        T_hand_object = _relative(demo.wrist_pose[g : r + 1], demo.object_poses[name][g : r + 1])
        np.testing.assert_allclose(
            T_hand_object, np.broadcast_to(T_hand_object[0], T_hand_object.shape), atol=1e-6
        )
        track = demo.object_poses[name]
        np.testing.assert_allclose(track[:g], np.broadcast_to(track[0], (g, 7)), atol=1e-12)
        after = track[r + 1 :]
        np.testing.assert_allclose(after, np.broadcast_to(track[-1], after.shape), atol=1e-12)
        assert not np.allclose(track[g], track[0]) and not np.allclose(track[r], track[-1])
        assert np.linalg.norm(track[g : r + 1, :3] - track[0, :3], axis=1).max() > 0.05
        for other, poses in demo.object_poses.items():
            if other != name:
                np.testing.assert_array_equal(poses, np.broadcast_to(poses[0], poses.shape))


def test_wrist_convention_agrees_with_estimate_wrist_pose() -> None:
    rng = np.random.default_rng(0)
    hand = HandModel(scale=1.05)
    for _ in range(20):
        q = rng.standard_normal(4)
        wrist = Pose(rng.uniform(-1.0, 1.0, 3), q / np.linalg.norm(q))
        kp = hand.keypoints(wrist, float(rng.uniform()), float(rng.uniform(0.03, 0.09)))
        estimated, ok = estimate_wrist_pose(kp[None])
        assert ok[0]
        np.testing.assert_allclose(estimated[0, :3], wrist.position, atol=1e-9)
        assert _angle_deg(estimated[0, 3:], wrist.quat_wxyz) < 3.0
    demo, _ = synthetic_demo("pour_milk", 4)
    estimated, _ = estimate_wrist_pose(demo.hand_keypoints)
    assert _angle_deg(estimated[:, 3:], demo.wrist_pose[:, 3:]).max() < 3.0


@pytest.mark.parametrize("width_m", [0.03, 0.06, 0.07])
def test_thumb_and_index_tips_are_object_width_apart_at_full_closure(width_m: float) -> None:
    hand = HandModel()
    closed = hand.keypoints_hand(1.0, width_m)
    assert np.linalg.norm(closed[4] - closed[8]) == pytest.approx(width_m, abs=0.005)
    opened = hand.keypoints_hand(0.0, width_m)
    assert np.linalg.norm(opened[4] - opened[8]) > width_m + 0.005
    tips = [12, 16, 20]  # fingertips move towards the palm (+y) as the hand closes
    assert (closed[tips, 1] > opened[tips, 1] + 0.02).all()


def test_mug_ends_on_the_plate_centre() -> None:
    for seed in range(3):
        demo, _ = synthetic_demo("mug_on_plate", seed)
        mug, plate = demo.object_poses["mug"][-1], demo.object_poses["plate"][-1]
        assert np.linalg.norm(mug[:2] - plate[:2]) < 0.03
        assert mug[2] == pytest.approx(plate[2] + mug_on_plate.PLATE_THICKNESS_M, abs=0.005)


def test_large_cup_ends_on_the_small_cups_rim() -> None:
    for seed in range(3):
        demo, _ = synthetic_demo("cup_stack", seed)
        large, small = demo.object_poses["cup_large"][-1], demo.object_poses["cup_small"][-1]
        assert np.linalg.norm(large[:2] - small[:2]) < 0.01
        assert large[2] == pytest.approx(small[2] + cup_stack.SMALL_HEIGHT_M, abs=0.005)


def test_carton_pours_over_the_mug_and_returns_to_the_table() -> None:
    for seed in range(3):
        demo, _ = synthetic_demo("pour_milk", seed)
        carton, mug = demo.object_poses["carton"], demo.object_poses["mug"][0]
        rotations = [Pose.from_array(p).rotation_matrix() for p in carton]
        tilt = np.rad2deg(np.arccos(np.clip([R[2, 2] for R in rotations], -1.0, 1.0)))
        assert 95.0 <= tilt.max() <= 106.0
        pouring = tilt > 95.0
        assert pouring.sum() / demo.fps >= 1.2
        for k in np.flatnonzero(pouring):
            spout = carton[k, :3] + rotations[k][:, 2] * pour_milk.CARTON_HEIGHT_M
            assert np.linalg.norm(spout[:2] - mug[:2]) < pour_milk.TOLERANCES.max_spout_offset_m
            assert 0.0 < spout[2] - (mug[2] + pour_milk.MUG_HEIGHT_M) < 0.15
        assert tilt[-1] < 1.0 and abs(carton[-1, 2]) < 1e-6


def test_noise_is_seeded_and_keeps_the_demo_valid() -> None:
    demo, _ = synthetic_demo("mug_on_plate", 1)
    a = apply_noise(demo, NoiseModel(), np.random.default_rng(3))
    b = apply_noise(demo, NoiseModel(), np.random.default_rng(3))
    c = apply_noise(demo, NoiseModel(), np.random.default_rng(4))
    validate_demo(a)
    np.testing.assert_array_equal(a.hand_keypoints, b.hand_keypoints)
    assert not np.allclose(a.hand_keypoints, c.hand_keypoints, equal_nan=True)


def test_noise_drops_frames_as_masked_nan_gaps() -> None:
    demo, _ = synthetic_demo("cup_stack", 0)
    model = replace(QUIET, gap_rate_per_s=1.0)
    noisy, events = apply_noise_with_events(demo, model, np.random.default_rng(0))
    gap = np.zeros(demo.num_frames, dtype=bool)
    gap[events.gap_frames] = True
    assert gap.sum() >= 3
    np.testing.assert_array_equal(noisy.hand_valid, ~gap)
    assert np.isnan(noisy.hand_keypoints[gap]).all() and np.isnan(noisy.wrist_pose[gap]).all()
    assert np.isfinite(noisy.hand_keypoints[~gap]).all()
    for name in demo.object_poses:
        np.testing.assert_array_equal(noisy.object_valid[name], ~gap)
        assert np.isnan(noisy.object_poses[name][gap]).all()
    starts = np.flatnonzero(np.diff(np.concatenate([[0], gap.astype(int)])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([gap.astype(int), [0]])) == -1)
    assert ((ends - starts + 1) >= 3).all()
    validate_demo(noisy)


def test_noise_spikes_jump_5_to_10_cm_at_the_stated_frames() -> None:
    demo, _ = synthetic_demo("pour_milk", 0)
    model = replace(QUIET, spike_prob=0.05)
    noisy, events = apply_noise_with_events(demo, model, np.random.default_rng(1))
    assert len(events.spike_frames) >= 3
    error = np.linalg.norm(noisy.hand_keypoints - demo.hand_keypoints, axis=-1)  # (T, 21)
    assert (error[events.spike_frames] > 0.049).all() and (error[events.spike_frames] < 0.101).all()
    calm = np.setdiff1d(np.arange(demo.num_frames), events.spike_frames)
    assert error[calm].max() < 1e-9


def test_noisy_keypoints_deviate_more_along_the_camera_ray_than_laterally() -> None:
    demo, _ = synthetic_demo("mug_on_plate", 2)
    model = replace(QUIET, lateral_std_m=0.003, ray_std_m=0.010)
    noisy = apply_noise(demo, model, np.random.default_rng(2))
    ray = demo.hand_keypoints - demo.T_world_camera.position
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    error = noisy.hand_keypoints - demo.hand_keypoints
    along = np.sum(error * ray, axis=-1)
    lateral = np.linalg.norm(error - along[..., None] * ray, axis=-1) / np.sqrt(2.0)
    assert np.std(along) == pytest.approx(0.010, rel=0.2)
    assert np.sqrt(np.mean(lateral**2)) == pytest.approx(0.003, rel=0.2)
    assert np.std(along) > 2.0 * np.sqrt(np.mean(lateral**2))


def test_occluded_joints_are_pulled_towards_the_camera_while_carried() -> None:
    demo, truth = synthetic_demo("mug_on_plate", 3)
    model = replace(QUIET, occlusion_pull_m=0.03)
    noisy, events = apply_noise_with_events(demo, model, np.random.default_rng(0))
    assert events.occluded.any()
    frames = np.flatnonzero(events.occluded.any(axis=1))
    assert truth.grasp_frame["mug"] <= frames.min() and frames.max() <= truth.release_frame["mug"]
    camera = demo.T_world_camera.position
    depth_clean = np.linalg.norm(demo.hand_keypoints - camera, axis=-1)
    depth_noisy = np.linalg.norm(noisy.hand_keypoints - camera, axis=-1)
    np.testing.assert_allclose((depth_clean - depth_noisy)[events.occluded], 0.03, atol=1e-9)
    np.testing.assert_allclose((depth_clean - depth_noisy)[~events.occluded], 0.0, atol=1e-9)


def test_symmetric_flip_turns_the_object_180_deg_about_its_z_axis() -> None:
    demo, _ = synthetic_demo("cup_stack", 1)
    model = replace(QUIET, flip_rate_per_s=0.5)
    noisy, events = apply_noise_with_events(demo, model, np.random.default_rng(5))
    flipped = events.flip_frames["cup_small"]
    assert len(flipped) >= 3
    clean, seen = demo.object_poses["cup_small"], noisy.object_poses["cup_small"]
    for k in range(demo.num_frames):
        R = (
            Pose.from_array(clean[k]).rotation_matrix().T
            @ Pose.from_array(seen[k]).rotation_matrix()
        )
        expected = np.diag([-1.0, -1.0, 1.0]) if k in flipped else np.eye(3)
        np.testing.assert_allclose(R, expected, atol=1e-9)


def test_noise_model_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match=r"ray_std_m must be >= 0, got -1\.0"):
        NoiseModel(ray_std_m=-1.0)
    with pytest.raises(ValueError, match="gap_frames must be"):
        NoiseModel(gap_frames=(15, 3))
