"""Event extraction on a hand-built pick-and-place with known grasp and release frames."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.filtering import FilterConfig, filter_demo
from retarget.events.phases import extract_events
from retarget.events.skeleton import bone_lengths, repair_skeleton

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
    """Rest 1 s, reach 1.5 s, grasp pause 0.5 s, carry 2 s, pause 0.5 s, retreat 1.5 s."""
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
    grasp, release = 30 + 45, 30 + 45 + 15 + 60 + 15 - 1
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
