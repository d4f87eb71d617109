"""End to end on a rendered recording with the hand covering the mug while it holds it:
render, perceive (true 2D hand keypoints with 1 px noise), retarget the result (slow).

The bounds are the perception targets: while the hand is within 5 cm of the mug, ADD median
<= 10 mm and p90 <= 20 mm; valid >= 95% of frames with no lost span over 0.5 s; grasp and
release within 3 frames; the perceived demo retargets to its goal. Before the hand was
tracked through (its silhouette, the free-space test, the hand-rigid prediction), this
recording gave a mug ADD median of 54 mm near the hand and failed to retarget. Seed 3 was
never used to tune the tracker (seed 0 was).
"""

from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.xdist_group("hand_recording")
def test_a_hand_covered_lift_and_place_perceives_and_retargets(hand_recording: Path) -> None:
    from recording_support import MOTION, SEED, SHARED_DATA

    from demobridge.perceive_bench import run_motion

    result = run_motion(SHARED_DATA, hand_recording, MOTION, seed=SEED, hand="capsule")
    assert result["table_height_error_mm"] < 5.0
    mug = result["objects"]["mug"]
    assert mug["frames_near_hand"] > 60 and mug["hand_cover_median"] > 0.3, mug
    assert mug["add_near_hand_mm"]["median"] <= 10.0, mug
    assert mug["add_near_hand_mm"]["p90"] <= 20.0, mug
    for name, obj in result["objects"].items():
        assert obj["valid_rate"] >= 0.95, (name, obj)
        assert obj["longest_lost_s"] <= 0.5, (name, obj)
    (event,) = result["events"]
    assert abs(event["grasp_error_frames"]) <= 3 and abs(event["release_error_frames"]) <= 3
    assert result["hand"]["knuckles_median_mm"] <= 10.0, result["hand"]
    assert result["retarget_success"], result["retarget_failure"]
