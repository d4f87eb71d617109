"""Brief half-turn flips of a tracked object about its up axis are undone; real turns, tilts
and the rest of a tracker's noise are left alone. Scored against the synthetic tracker's own
record of where it flipped the object (``apply_noise_with_events``), on seeds used nowhere else."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demobridge_env.demo import Demo
from demobridge_env.pose import quat_mul
from retarget.events.phases import extract_events
from retarget.events.unwrap import HALF_TURN_Z, MAX_FLIP_S, unwrap_flips
from tasks.synthetic.noise import NoiseModel, apply_noise_with_events
from tasks.synthetic.patterns import pattern_demo

PATTERNS = ("hand_rests", "tilt130", "regrasp", "two_objects")
SEEDS = (101, 202, 303)


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.rad2deg(2.0 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0.0, 1.0)))


def _with_flip(demo: Demo, name: str, a: int, b: int) -> Demo:
    pose = demo.object_poses[name].copy()
    pose[a : b + 1, 3:] = quat_mul(pose[a : b + 1, 3:], HALF_TURN_Z)
    return replace(demo, object_poses={**demo.object_poses, name: pose})


@pytest.mark.parametrize("pattern", PATTERNS)
def test_real_motion_is_left_alone(pattern: str) -> None:
    """Clean demonstrations (a pour tilted 130 degrees among them) have nothing to undo."""
    for seed in SEEDS:
        demo = pattern_demo(pattern, seed).clean
        out, changed = unwrap_flips(demo)
        assert changed == {}, (pattern, seed)
        for name in demo.object_poses:
            assert np.array_equal(out.object_poses[name], demo.object_poses[name])


@pytest.mark.parametrize("pattern", PATTERNS)
def test_the_trackers_flips_are_found_and_turned_back(pattern: str) -> None:
    found = true = hits = 0
    for seed in SEEDS:
        clean = pattern_demo(pattern, seed).clean
        model = replace(NoiseModel(), flip_rate_per_s=0.3)  # three times the default rate
        noisy, events = apply_noise_with_events(clean, model, np.random.default_rng(seed))
        out, changed = unwrap_flips(noisy)
        for name, frames in events.flip_frames.items():
            valid = noisy.object_valid[name]
            flipped = np.zeros(noisy.num_frames, dtype=bool)
            flipped[frames] = True
            flipped &= valid
            err_before = _angles_deg(
                noisy.object_poses[name][:, 3:], clean.object_poses[name][:, 3:]
            )
            err_after = _angles_deg(out.object_poses[name][:, 3:], clean.object_poses[name][:, 3:])
            fixed = flipped & (err_after < 30.0)
            true += int(flipped.sum())
            hits += int(fixed.sum())
            found += changed.get(name, 0)
            # nothing that was not flipped got turned
            assert np.allclose(err_after[valid & ~flipped], err_before[valid & ~flipped])
    assert true > 0
    assert hits >= 0.95 * true  # nearly every flipped frame is back within 30 degrees
    assert found == hits  # and nothing else was changed


def test_the_events_report_what_was_changed() -> None:
    demo = pattern_demo("hand_rests", 505).clean
    n = demo.num_frames
    flipped = _with_flip(demo, "mug", n // 2, n // 2 + 5)
    events = extract_events(flipped)
    assert events.flips_unwrapped == {"mug": 6}
    assert [(h.object_name, h.grasp_frame) for h in events.holds] == [
        (h.object_name, h.grasp_frame) for h in extract_events(demo).holds
    ]


def test_a_lasting_turn_is_taken_as_real() -> None:
    demo = pattern_demo("hand_rests", 606).clean
    n = demo.num_frames
    longer = (n // 3, n // 3 + int(2 * MAX_FLIP_S * demo.fps))  # twice the longest flip
    to_end = (2 * n // 3, n - 1)  # turned and never back
    for a, b in (longer, to_end):
        assert unwrap_flips(_with_flip(demo, "mug", a, b))[1] == {}


def test_the_report_says_what_was_turned_back() -> None:
    from retarget.coordinator.report import RetargetReport

    report = RetargetReport(task="t", env_id="e", demo_source="d")
    assert "flips" not in report.summary()
    report.events = {"holds": [], "flipped_frames_unwrapped": {"mug": 6}}
    assert "tracker flips turned back before retargeting: mug 6 frame(s)" in report.summary()
