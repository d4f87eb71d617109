"""Object-centric transfer: each segment of the demo keeps its pose relative to its object."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from augment_support import relative

from demobridge_env.pose import Pose
from retarget.augment import Augmenter, AugmentOptions, make_variants
from retarget.augment.rigid import Rigid
from retarget.augment.transfer import plan_transfer
from retarget.events.phases import extract_events
from tasks.poses import tilts_rad
from tasks.pour_milk import CARTON_HEIGHT_M, MUG_HEIGHT_M, TOLERANCES

OPTIONS = AugmentOptions(variants=4, seed=7, move_support=True)


def _rest(track: np.ndarray) -> Pose:
    return Pose.from_array(np.median(track, axis=0))


def test_frame_zero_and_the_rest_before_the_reach_are_unchanged(clean_demos, noisy_demos) -> None:
    for demos in (noisy_demos, {t: d for t, (d, _) in clean_demos.items()}):
        for task, demo in demos.items():
            reach = next(p for p in extract_events(demo).phases if p.kind == "grasp").start_frame
            for v in make_variants(task, demo, OPTIONS):
                a, b = demo.hand_keypoints[:reach], v.demo.hand_keypoints[:reach]
                ok = demo.hand_valid[:reach]
                np.testing.assert_allclose(b[ok], a[ok], atol=1e-12)
                np.testing.assert_allclose(v.demo.wrist_pose[0], demo.wrist_pose[0], atol=1e-12)
                g = extract_events(demo).holds[0].grasp_frame
                assert np.linalg.norm(v.demo.wrist_pose[g, :3] - demo.wrist_pose[g, :3]) > 1e-3


@pytest.mark.parametrize("task", ["mug_on_plate", "cup_stack", "pour_milk"])
def test_the_grasp_stays_rigid_and_arrives_at_the_demonstrated_object_relative_pose(
    task, clean_demos
) -> None:
    demo, truth = clean_demos[task]
    held = truth.held_object
    g, r = truth.grasp_frame[held], truth.release_frame[held]
    hold = slice(g, r + 1)
    source_grip = relative(demo.wrist_pose[hold], demo.object_poses[held][hold])
    rigid = np.broadcast_to(source_grip[0], source_grip.shape)
    np.testing.assert_allclose(source_grip, rigid, atol=1e-9)  # the ground truth is rigid
    start_old = _rest(demo.object_poses[held][:g])
    wrist_in_old = relative(start_old.as_array()[None], demo.wrist_pose[g : g + 1])[0]
    for v in make_variants(task, demo, OPTIONS):
        got = relative(v.demo.wrist_pose[hold], v.demo.object_poses[held][hold])
        np.testing.assert_allclose(got, source_grip, atol=1e-6)
        start_new = v.object_poses[held]
        assert np.hypot(*(start_new.position[:2] - start_old.position[:2])) > 1e-3
        wrist_in_new = relative(start_new.as_array()[None], v.demo.wrist_pose[g : g + 1])[0]
        np.testing.assert_allclose(wrist_in_new, wrist_in_old, atol=2e-3)
        # The hand keypoints took the wrist's transform: the hand keeps its shape.
        kp_old = demo.hand_keypoints[g] - demo.wrist_pose[g, :3]
        kp_new = v.demo.hand_keypoints[g] - v.demo.wrist_pose[g, :3]
        R = Pose.from_array(v.demo.wrist_pose[g]).rotation_matrix()
        R0 = Pose.from_array(demo.wrist_pose[g]).rotation_matrix()
        np.testing.assert_allclose(kp_new @ R, kp_old @ R0, atol=1e-9)


def test_the_place_keeps_its_pose_on_the_moved_support(clean_demos) -> None:
    demo, truth = clean_demos["cup_stack"]
    r = truth.release_frame["cup_large"]
    after = slice(r + 5, None)
    source = relative(
        _rest(demo.object_poses["cup_small"][after]).as_array()[None],
        _rest(demo.object_poses["cup_large"][after]).as_array()[None],
    )[0]
    for v in make_variants("cup_stack", demo, OPTIONS):
        small = v.object_poses["cup_small"]
        assert np.hypot(*(small.position[:2] - demo.object_poses["cup_small"][0, :2])) > 1e-3
        placed = _rest(v.demo.object_poses["cup_large"][after])
        got = relative(small.as_array()[None], placed.as_array()[None])[0]
        np.testing.assert_allclose(got, source, atol=2e-3)


def test_the_place_stays_put_in_the_world_when_its_support_does_not_move(clean_demos) -> None:
    demo, truth = clean_demos["mug_on_plate"]
    r = truth.release_frame["mug"]
    for v in make_variants("mug_on_plate", demo, AugmentOptions(variants=3, seed=1)):
        assert v.moved == ("mug",)
        np.testing.assert_allclose(
            v.demo.object_poses["mug"][r + 1 :], demo.object_poses["mug"][r + 1 :], atol=1e-9
        )
        np.testing.assert_array_equal(v.demo.object_poses["plate"], demo.object_poses["plate"])


def test_the_pour_keeps_its_pose_over_the_moved_mug_and_sets_down_in_the_world(clean_demos):
    demo, truth = clean_demos["pour_milk"]
    tilt = tilts_rad(demo.object_poses["carton"])
    pouring = np.flatnonzero(tilt >= 0.98 * tilt.max())
    assert len(pouring) > 20  # the demonstrated pause, held tilted
    source = relative(demo.object_poses["mug"][pouring], demo.object_poses["carton"][pouring])
    r = truth.release_frame["carton"]
    for v in make_variants("pour_milk", demo, OPTIONS):
        mug = v.demo.object_poses["mug"]
        assert np.hypot(*(mug[0, :2] - demo.object_poses["mug"][0, :2])) > 1e-3
        got = relative(mug[pouring], v.demo.object_poses["carton"][pouring])
        np.testing.assert_allclose(got, source, atol=1e-6)
        # ... so the spout is over the new mug, as the task's predicate wants.
        for f in pouring[:: max(1, len(pouring) // 5)]:
            carton = Pose.from_array(v.demo.object_poses["carton"][f])
            spout = carton.transform_points(np.array([[0.0, 0.0, CARTON_HEIGHT_M]]))[0]
            assert np.hypot(*(spout[:2] - mug[f, :2])) <= TOLERANCES.max_spout_offset_m
            assert spout[2] > mug[f, 2] + MUG_HEIGHT_M
        np.testing.assert_allclose(
            v.demo.object_poses["carton"][r + 1 :], demo.object_poses["carton"][r + 1 :], atol=1e-9
        )


def test_variants_keep_masks_events_and_a_smooth_hand(noisy_demos) -> None:
    for task, demo in noisy_demos.items():
        holds = extract_events(demo).holds
        wrist = extract_events(demo).cleaned.wrist_pose[:, :3]
        jerk = np.linalg.norm(np.diff(wrist, n=2, axis=0), axis=1)
        for v in make_variants(task, demo, OPTIONS):
            np.testing.assert_array_equal(v.demo.hand_valid, demo.hand_valid)
            for name in demo.object_valid:
                np.testing.assert_array_equal(v.demo.object_valid[name], demo.object_valid[name])
            np.testing.assert_array_equal(v.demo.t, demo.t)
            events = extract_events(v.demo)
            assert [h.object_name for h in events.holds] == [h.object_name for h in holds]
            for a, b in zip(events.holds, holds, strict=True):
                assert abs(a.grasp_frame - b.grasp_frame) <= 2
                assert abs(a.release_frame - b.release_frame) <= 2
            moved = np.diff(events.cleaned.wrist_pose[:, :3], n=2, axis=0)
            # No jumps: a step of 2 cm would add 2 cm to the largest second difference.
            assert np.linalg.norm(moved, axis=1).max() <= jerk.max() + 0.015


def test_windows_with_no_frames_between_still_blend(noisy_demos) -> None:
    """A reach that starts inside the approach leaves no frames for the blend; the transfer
    makes some (the rest before it ends earlier) instead of jumping."""
    demo = noisy_demos["mug_on_plate"]
    augmenter = Augmenter("mug_on_plate", demo, AugmentOptions(variants=1))
    (seg,) = augmenter.segments
    abrupt = replace(seg, approach_start=seg.reach_start)
    start = augmenter.start["mug"]
    moved = Pose(start.position + np.array([-0.3, 0.0, 0.0]), start.quat_wxyz)
    cleaned = augmenter.events.cleaned
    transfer = plan_transfer(cleaned, (abrupt,), {"mug": Rigid.between(start, moved)})
    palm = cleaned.hand_keypoints[:, [0, 5, 9, 13, 17]].mean(axis=1)
    shift = transfer.hand.apply_points(palm) - palm
    np.testing.assert_allclose(shift[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(shift[seg.reach_start], [-0.3, 0.0, 0.0], atol=1e-9)
    assert np.linalg.norm(np.diff(shift, axis=0), axis=1).max() < 0.3 / 5
