"""Event extraction on a hand-built pick-and-place and on the synthetic task demos, scored
against their known grasp and release frames (the object's motion window)."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.contact import Hold
from retarget.events.evaluate import event_frame_errors, synthetic_event_errors
from retarget.events.filtering import FilterConfig, filter_demo
from retarget.events.onset import motion_end, motion_onset
from retarget.events.phases import Events, extract_events
from retarget.events.skeleton import bone_lengths, repair_skeleton
from tasks.synthetic.demos import TASKS, noisy_synthetic_demo, synthetic_demo
from tasks.synthetic.noise import NoiseModel, apply_noise

FPS = 30.0
# A crude open hand in the wrist frame: wrist, then 4 joints per finger fanned along +z.
_BASES = np.array(
    [
        [0.03, -0.02, 0.02],
        [0.02, 0.0, 0.09],
        [0.0, 0.0, 0.095],
        [-0.02, 0.0, 0.09],
        [-0.035, 0.0, 0.08],
    ]
)
HAND_LOCAL = np.concatenate(
    [[[0.0, 0.0, 0.0]]] + [[b + k * np.array([0.0, 0.0, 0.025]) for k in range(4)] for b in _BASES]
)


def min_jerk(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def pick_and_place() -> tuple[Demo, int, int]:
    """Rest 1 s, reach 1.5 s, grasp pause 0.5 s, carry 2 s, pause 0.5 s, retreat 1.5 s.

    Returns the demo and the first and last frames of the carry (the object's motion)."""
    start, obj0 = np.array([0.3, -0.3, 0.3]), np.array([0.5, -0.1, 0.05])
    grip = np.array([0.0, 0.0, 0.08])  # palm above the object
    obj1 = np.array([0.5, 0.2, 0.05])
    segments = [
        np.repeat(start[None], 30, 0),
        min_jerk(start, obj0 + grip, 45),
        np.repeat((obj0 + grip)[None], 15, 0),
        min_jerk(obj0 + grip, obj1 + grip + [0, 0, 0.0], 60),
        np.repeat((obj1 + grip)[None], 15, 0),
        min_jerk(obj1 + grip, start, 45),
    ]
    wrist_pos = np.concatenate(segments)
    T = len(wrist_pos)
    grasp = 30 + 45 + 15  # the carry's first sample is at rest; the object leaves right after
    release = grasp + 60 - 1
    obj = np.repeat(obj0[None], T, 0)
    obj[grasp : release + 1] = wrist_pos[grasp : release + 1] - grip
    obj[release + 1 :] = obj1
    keypoints = wrist_pos[:, None] + HAND_LOCAL[None]
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (T, 1))
    ones = np.ones(T, dtype=bool)
    demo = Demo(
        t=np.arange(T) / FPS,
        hand_keypoints=keypoints,
        wrist_pose=np.concatenate([wrist_pos, quat], 1),
        object_poses={"mug": np.concatenate([obj, quat], 1)},
        hand_valid=ones,
        object_valid={"mug": ones.copy()},
        fps=FPS,
    )
    return demo, grasp, release


def with_noise(demo: Demo, seed: int) -> Demo:
    rng = np.random.default_rng(seed)
    kp = demo.hand_keypoints + rng.normal(0.0, 0.003, demo.hand_keypoints.shape)
    obj = demo.object_poses["mug"].copy()
    obj[:, :3] += rng.normal(0.0, 0.002, obj[:, :3].shape)
    wrist = demo.wrist_pose.copy()
    wrist[:, :3] += rng.normal(0.0, 0.003, wrist[:, :3].shape)
    for f in rng.choice(len(kp), 6, replace=False):  # spikes
        kp[f] += rng.normal(0.0, 0.08, 3)
    valid = np.ones(len(kp), dtype=bool)
    valid[50:58] = False  # a tracking gap during the reach
    kp[~valid] = np.nan
    wrist[~valid] = np.nan
    return Demo(
        t=demo.t,
        hand_keypoints=kp,
        wrist_pose=wrist,
        object_poses={"mug": obj},
        hand_valid=valid,
        object_valid=demo.object_valid,
        fps=FPS,
    )


def test_filter_fills_gaps_and_removes_spikes() -> None:
    clean, _, _ = pick_and_place()
    noisy = with_noise(clean, 0)
    out = filter_demo(noisy, FilterConfig())
    assert np.all(np.isfinite(out.hand_keypoints)) and out.hand_valid.all()
    err = np.linalg.norm(out.hand_keypoints - clean.hand_keypoints, axis=-1)
    assert err.max() < 0.02  # spikes of ~8 cm are gone, the gap is bridged
    assert np.median(err) < 0.003  # smoothing beats the 3 mm jitter


def test_skeleton_repair_restores_bone_lengths_and_occluded_joint() -> None:
    clean, _, _ = pick_and_place()
    kp = clean.hand_keypoints.copy()
    kp[100:110, 8] += [0.0, -0.05, 0.0]  # index tip pulled 5 cm toward the camera
    repaired, replaced = repair_skeleton(kp)
    lengths = bone_lengths(repaired)
    np.testing.assert_allclose(
        lengths, np.median(lengths, axis=0)[None].repeat(len(kp), 0), atol=1e-9
    )
    assert replaced[100:110, 8].all() and not replaced[:100, 8].any()
    assert np.linalg.norm(repaired[105, 8] - clean.hand_keypoints[105, 8]) < 0.005


def test_event_frames_on_noisy_demos_have_median_error_within_3_frames() -> None:
    clean, grasp, release = pick_and_place()
    errors = []
    for seed in range(10):
        (hold,) = extract_events(with_noise(clean, seed)).holds
        errors += [abs(hold.grasp_frame - grasp), abs(hold.release_frame - release)]
    assert np.median(errors) <= 3  # frames at 30 fps
    assert max(errors) <= 15


@pytest.mark.parametrize("noisy", [False, True])
def test_grasp_and_release_frames_are_recovered(noisy: bool) -> None:
    clean, grasp, release = pick_and_place()
    demo = with_noise(clean, 1) if noisy else clean
    events = extract_events(demo)
    (hold,) = events.holds
    assert hold.object_name == "mug"
    assert abs(hold.grasp_frame - grasp) <= 3  # frames at 30 fps
    assert abs(hold.release_frame - release) <= 3
    kinds = [p.kind for p in events.phases]
    assert kinds == ["rest", "grasp", "transport", "release"]
    transport = events.phases[2]
    assert transport.T_world_hand_at_contact is not None
    assert transport.reference.shape == (hold.release_frame - hold.grasp_frame + 1, 7)
    np.testing.assert_allclose(
        transport.T_world_hand_at_contact[:3], clean.wrist_pose[grasp, :3], atol=0.01
    )


def test_demo_without_a_grasp_is_a_clear_error() -> None:
    clean, _, _ = pick_and_place()
    still = dict(clean.object_poses)
    still["mug"] = np.repeat(clean.object_poses["mug"][:1], len(clean.t), 0)  # never moves
    demo = Demo(
        t=clean.t,
        hand_keypoints=clean.hand_keypoints,
        wrist_pose=clean.wrist_pose,
        object_poses=still,
        hand_valid=clean.hand_valid,
        object_valid=clean.object_valid,
    )
    with pytest.raises(DemoBridgeError, match="no grasp"):
        extract_events(demo)


def test_demo_whose_object_moves_without_the_hand_has_no_grasp() -> None:
    clean, _, _ = pick_and_place()
    still_hand = np.repeat(clean.hand_keypoints[:1], len(clean.t), 0)  # the hand never leaves
    demo = Demo(
        t=clean.t,
        hand_keypoints=still_hand,
        wrist_pose=np.repeat(clean.wrist_pose[:1], len(clean.t), 0),
        object_poses=clean.object_poses,
        hand_valid=clean.hand_valid,
        object_valid=clean.object_valid,
    )
    with pytest.raises(DemoBridgeError, match="no grasp"):
        extract_events(demo)


@pytest.mark.parametrize("t0", [20.0, 20.25, 23.5])
def test_motion_onset_and_end_recover_a_smooth_start_within_2_frames(t0: float) -> None:
    k = np.arange(80.0)
    s = np.clip((k - t0) / 30.0, 0.0, 1.0)
    p = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, [0.0, 0.06, 0.08])  # a 10 cm min-jerk move
    valid = np.ones(len(k), dtype=bool)
    hint = int(np.argmax(np.linalg.norm(p, axis=1) > 0.005))
    # The cubic start reads a 1 s minimum-jerk move up to 2 frames early (see onset.py).
    assert abs(motion_onset(p, valid, hint, earliest=0) - t0) <= 2.0
    end_hint = int(np.flatnonzero(np.linalg.norm(p - p[-1], axis=1) > 0.005)[-1])
    assert abs(motion_end(p, valid, end_hint, latest=79) - (t0 + 30.0)) <= 2.0


def test_motion_onset_under_a_tracking_gap_falls_inside_the_gap() -> None:
    k = np.arange(80.0)
    s = np.clip((k - 30.0) / 20.0, 0.0, 1.0)
    p = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, [0.1, 0.0, 0.0])
    valid = np.ones(len(k), dtype=bool)
    valid[26:38] = False  # the object is lost from frame 26 to 37; it starts at 30
    onset = motion_onset(p, valid, hint=38, earliest=0)
    assert 24.0 <= onset <= 37.0 and abs(onset - 30.0) <= 4.0


def test_event_frame_errors_score_the_overlapping_hold_and_count_the_others() -> None:
    clean, _, _ = pick_and_place()
    pose = np.zeros(7)
    holds = (
        Hold("mug", 10, 20, pose),  # overlaps no true hold
        Hold("mug", 52, 98, pose),
        Hold("plate", 50, 100, pose),  # a different object
    )
    events = Events((), holds, clean)
    (error,), spurious = event_frame_errors(events, {"mug": 50}, {"mug": 100})
    assert (error.object_name, error.grasp_frames, error.release_frames) == ("mug", 2, 2)
    assert spurious == 2
    (missed,), _ = event_frame_errors(events, {"cup": 50}, {"cup": 100})
    assert np.isinf(missed.grasp_frames) and np.isinf(missed.release_frames)


@pytest.mark.parametrize("task", TASKS)
def test_events_of_clean_synthetic_demos_match_the_truth(task: str) -> None:
    for result in synthetic_event_errors(task, [0, 1], clean=True):
        assert result.failure is None and result.spurious_holds == 0
        for error in result.errors:
            assert error.grasp_frames <= 2 and error.release_frames <= 2  # frames at 30 fps


@pytest.mark.parametrize("task", TASKS)
def test_events_of_noisy_synthetic_demos_are_within_3_frames_median(task: str) -> None:
    results = synthetic_event_errors(task, range(4))
    errors = [v for r in results for e in r.errors for v in (e.grasp_frames, e.release_frames)]
    assert all(r.failure is None and r.spurious_holds == 0 for r in results)
    assert np.median(errors) <= 3  # frames at 30 fps
    assert max(errors) <= 10


def test_symmetric_flips_of_the_object_do_not_break_the_hold() -> None:
    clean, truth = synthetic_demo("mug_on_plate", 3)
    flips_only = NoiseModel(
        lateral_std_m=0.0, ray_std_m=0.0, drift_amplitude_m=0.0, occlusion_pull_m=0.0,
        spike_prob=0.0, gap_rate_per_s=0.0, object_position_std_m=0.0,
        object_rotation_std_deg=0.0, flip_rate_per_s=2.0,
    )  # fmt: skip
    demo = apply_noise(clean, flips_only, np.random.default_rng(0))
    (hold,) = extract_events(demo).holds
    assert hold.object_name == truth.held_object
    assert abs(hold.grasp_frame - truth.grasp_frame["mug"]) <= 2
    assert abs(hold.release_frame - truth.release_frame["mug"]) <= 2


@pytest.mark.parametrize("task", TASKS)
def test_hand_pose_at_grasp_is_the_wrist_pose_at_contact(task: str) -> None:
    demo, truth = noisy_synthetic_demo(task, 1)
    (hold,) = extract_events(demo).holds
    true_wrist = truth.demo.wrist_pose[truth.grasp_frame[truth.held_object]]
    assert np.linalg.norm(hold.T_world_hand_at_grasp[:3] - true_wrist[:3]) < 0.03  # drift
    angle = 2 * np.arccos(min(1.0, abs(float(hold.T_world_hand_at_grasp[3:] @ true_wrist[3:]))))
    assert np.degrees(angle) < 20.0
