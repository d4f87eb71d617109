"""Event extraction on the pattern demos (touch-downs, sequences, regrasps, reach, rates),
scored against their true holds, and the scoring itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from retarget.events.contact import ContactConfig, Hold
from retarget.events.evaluate import pattern_event_errors
from retarget.events.filtering import FilterConfig
from retarget.events.phases import extract_events
from retarget.events.scoring import score_holds
from tasks.synthetic.motion import TrueHold
from tasks.synthetic.patterns import PATTERNS, long_demo, pattern_demo

POSE = np.zeros(7)


def _frame_errors(pattern: str, seeds: range) -> tuple[np.ndarray, list[bool]]:
    results = pattern_event_errors(pattern, seeds)
    errors = [v for r in results for e in r.errors for v in (e.grasp_frames, e.release_frames)]
    exact = [
        r.failure is None
        and r.spurious_holds == 0
        and all(math.isfinite(e.grasp_frames) for e in r.errors)
        for r in results
    ]
    return np.array(errors), exact


@pytest.mark.parametrize("pattern", PATTERNS)
def test_holds_of_noisy_pattern_demos_match_the_truth(pattern: str) -> None:
    errors, exact = _frame_errors(pattern, range(3))
    assert all(exact)  # no missed and no extra hold
    assert np.median(errors) <= 3  # frames at 30 fps
    assert errors.max() <= 10


@pytest.mark.slow
@pytest.mark.parametrize("pattern", PATTERNS)
def test_holds_of_20_seeds_per_pattern_are_exact_on_95_percent(pattern: str) -> None:
    errors, exact = _frame_errors(pattern, range(20))
    assert np.mean(exact) >= 0.95
    assert np.median(errors) <= 3 and np.percentile(errors[np.isfinite(errors)], 90) <= 6


def test_a_set_down_while_held_is_a_touchdown_not_a_release() -> None:
    for seed in range(3):
        d = pattern_demo("touchdowns", seed)
        (true,) = d.holds
        (hold,) = extract_events(d.demo).holds
        assert abs(hold.grasp_frame - true.grasp_frame) <= 3
        assert abs(hold.release_frame - true.release_frame) <= 3
        assert len(hold.touchdowns) == len(true.touchdowns) >= 2
        for (a, b), (ta, tb) in zip(hold.touchdowns, true.touchdowns, strict=True):
            assert a <= tb and ta <= b  # each found window overlaps its true one
            assert hold.grasp_frame < a <= b < hold.release_frame


def test_a_pour_or_a_drink_held_still_in_the_air_is_no_touchdown() -> None:
    for pattern in ("tilt130", "out_of_reach"):
        (hold,) = extract_events(pattern_demo(pattern, 0).demo).holds
        assert hold.touchdowns == ()


def test_a_regrasp_is_two_holds_and_two_objects_are_two_holds() -> None:
    for pattern, names in (("regrasp", ["mug", "mug"]), ("two_objects", ["mug", "cup"])):
        for seed in range(2):
            d = pattern_demo(pattern, seed)
            holds = extract_events(d.demo).holds
            assert [h.object_name for h in holds] == names
            errors, missed, extra = score_holds(holds, d.holds)
            assert (missed, extra) == (0, 0)
            assert max(max(e.grasp_frames, e.release_frames) for e in errors) <= 10  # a gap


def test_the_hand_resting_on_the_object_does_not_move_grasp_or_release() -> None:
    for seed in range(3):
        d = pattern_demo("hand_rests", seed)
        (true,) = d.holds
        (hold,) = extract_events(d.clean).holds
        assert abs(hold.grasp_frame - true.grasp_frame) <= 2
        assert abs(hold.release_frame - true.release_frame) <= 2


@pytest.mark.parametrize("pattern", ["touchdowns", "regrasp"])
def test_the_same_motion_gives_the_same_holds_from_15_to_240_fps(pattern: str) -> None:
    seconds = {}
    for fps in (15.0, 30.0, 120.0, 240.0):
        d = pattern_demo(pattern, 1, fps=fps)
        holds = extract_events(d.clean).holds
        assert len(holds) == len(d.holds)
        seconds[fps] = np.array(
            [(h.grasp_frame / fps, h.release_frame / fps, len(h.touchdowns)) for h in holds]
        )
        truth = np.array([(h.grasp_frame / fps, h.release_frame / fps) for h in d.holds])
        np.testing.assert_allclose(seconds[fps][:, :2], truth, atol=2.5 / 30)
    for found in seconds.values():
        np.testing.assert_allclose(found[:, :2], seconds[30.0][:, :2], atol=2 / 30)
        np.testing.assert_array_equal(found[:, 2], seconds[30.0][:, 2])


def test_a_five_minute_demo_finds_every_hold() -> None:
    d = long_demo(0, fps=30.0)
    assert d.clean.t[-1] > 280.0 and len(d.holds) > 20
    errors, missed, extra = score_holds(extract_events(d.demo).holds, d.holds, d.fps)
    assert missed == 0 and extra == 0
    assert max(max(e.grasp_frames, e.release_frames) for e in errors) <= 10


@pytest.mark.slow
def test_a_five_minute_demo_at_240_fps_finds_every_hold() -> None:
    d = long_demo(1, fps=240.0)
    assert d.clean.num_frames > 65_000
    errors, missed, extra = score_holds(extract_events(d.demo).holds, d.holds, d.fps)
    assert missed == 0 and extra == 0
    assert max(max(e.grasp_frames, e.release_frames) for e in errors) <= 10


def test_score_holds_matches_by_overlap_one_to_one_and_counts_missed_and_extra() -> None:
    true = [TrueHold("mug", 10, 50), TrueHold("mug", 100, 150), TrueHold("cup", 200, 260)]
    detected = [
        Hold("mug", 12, 49, POSE),
        Hold("mug", 30, 120, POSE),  # overlaps both mug holds, less than the others do
        Hold("mug", 104, 150, POSE),
        Hold("plate", 200, 260, POSE),  # the wrong object
    ]
    errors, missed, extra = score_holds(detected, true)
    assert [(e.grasp_frames, e.release_frames) for e in errors[:2]] == [(2, 1), (4, 0)]
    assert math.isinf(errors[2].grasp_frames) and math.isinf(errors[2].release_frames)
    assert (missed, extra) == (1, 2)
    errors, _, _ = score_holds(detected[:1], true[:1], fps=120.0)
    assert (errors[0].grasp_frames, errors[0].release_frames) == (0.5, 0.25)  # 30 fps frames


def test_configs_reject_bad_durations_and_name_them() -> None:
    with pytest.raises(ValueError, match="min_run_s must be > 0, got 0"):
        ContactConfig(min_run_s=0.0)
    with pytest.raises(ValueError, match="savgol_s must be > 0, got -1"):
        FilterConfig(savgol_s=-1.0)


def _hand_lost(demo, frames: slice):  # type: ignore[no-untyped-def]
    """``demo`` with the hand untracked over ``frames``, as a detector behind the object."""
    from dataclasses import replace

    keypoints, valid = demo.hand_keypoints.copy(), demo.hand_valid.copy()
    keypoints[frames], valid[frames] = np.nan, False
    return replace(demo, hand_keypoints=keypoints, hand_valid=valid)


def test_a_pour_stays_one_hold_when_the_hand_is_unseen_while_it_pauses_tilted() -> None:
    for seed in range(2):
        d = pattern_demo("tilt130", seed)
        (true,) = d.holds
        lost = _hand_lost(d.demo, slice(true.grasp_frame + 15, true.release_frame - 15))
        (hold,) = extract_events(lost).holds  # the hand-unseen rule alone splits it in two
        assert abs(hold.grasp_frame - true.grasp_frame) <= 3
        assert abs(hold.release_frame - true.release_frame) <= 3


def test_lifts_are_holds_when_the_hand_is_unseen_all_the_while_they_move() -> None:
    for seed in range(2):
        d = pattern_demo("regrasp", seed)
        lost = d.demo
        for true in d.holds:
            lost = _hand_lost(lost, slice(true.grasp_frame - 10, true.release_frame + 10))
        holds = extract_events(lost).holds  # without the lift rule, neither is found
        _, missed, extra = score_holds(holds, d.holds)
        assert (missed, extra) == (0, 0)
        seen = extract_events(d.demo).holds  # the object alone times them as well
        assert [(h.grasp_frame, h.release_frame) for h in holds] == [
            (h.grasp_frame, h.release_frame) for h in seen
        ]


def _upright(demo, frames: slice):  # type: ignore[no-untyped-def]
    """``demo`` with every object read upright over ``frames``: a tracker that misses the tilt
    of a cup poured behind the hand."""
    from dataclasses import replace

    poses = {}
    for name, pose in demo.object_poses.items():
        pose = pose.copy()
        pose[frames, 3:] = [1.0, 0.0, 0.0, 0.0]
        poses[name] = pose
    return replace(demo, object_poses=poses)


def test_a_pause_in_the_air_stays_held_with_the_hand_unseen_and_the_tilt_misread() -> None:
    for seed in range(2):
        d = pattern_demo("tilt130", seed)
        (true,) = d.holds
        inside = slice(true.grasp_frame + 15, true.release_frame - 15)
        blind = _upright(_hand_lost(d.demo, inside), inside)
        (hold,) = extract_events(blind).holds
        assert abs(hold.grasp_frame - true.grasp_frame) <= 3
        assert abs(hold.release_frame - true.release_frame) <= 3
        grounded = ContactConfig(aloft_m=10.0)  # only the tilt and the hand could bridge it
        assert len(extract_events(blind, contact_config=grounded).holds) == 2


def test_a_set_down_on_the_table_still_ends_a_hold_with_the_hand_unseen() -> None:
    for seed in range(2):
        d = pattern_demo("regrasp", seed)
        first, second = d.holds
        lost = _hand_lost(d.demo, slice(first.release_frame - 10, second.grasp_frame + 10))
        holds = extract_events(lost).holds  # the pause is on the table: nothing holds it up
        _, missed, extra = score_holds(holds, d.holds)
        assert (missed, extra) == (0, 0)
