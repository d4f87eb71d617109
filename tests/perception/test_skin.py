"""The hand's colour model (``perception.skin``): learnt on the frames where the detector found
the hand, it finds the hand where the detector missed it, and never takes an object for it."""

from __future__ import annotations

import numpy as np
import pytest

from perception.hand_mask import hand_silhouette
from perception.objects_stage import FrameSource
from perception.skin import fit_skin_model

H, W = 240, 320
SKIN_BGR = (120, 150, 205)  # a light skin tone
CUP_BGR = (170, 110, 90)  # a blue cup


def _landmarks(x: float, y: float, scale: float = 1.0) -> np.ndarray:
    """A flat open hand, wrist at (x, y), fingers up: 21 landmarks in MediaPipe's order."""
    uv = [(0.0, 0.0)]
    for k, dx in enumerate((-22.0, -10.0, 0.0, 10.0, 20.0)):  # thumb, index, ..., little
        base = (dx * 0.8, -28.0 if k else -12.0)
        for j in range(1, 5):
            uv.append((base[0] + dx * 0.15 * j, base[1] - 10.0 * j))
    return np.asarray(uv) * scale + (x, y)


def _frame(rng: np.random.Generator, hand_at: tuple[float, float] | None, cup_bgr=CUP_BGR):
    """A noisy multicoloured table, a cup, and (where given) a hand in front of it."""
    image = rng.integers(60, 200, (H, W, 3)).astype(np.uint8)
    cup = np.zeros((H, W), bool)
    cup[140:200, 200:250] = True
    image[cup] = np.clip(np.asarray(cup_bgr) + rng.normal(0, 6, (cup.sum(), 3)), 0, 255)
    hand = np.zeros((H, W), bool)
    if hand_at is not None:
        hand = hand_silhouette(_landmarks(*hand_at), (H, W), forearm=False)
        image[hand] = np.clip(np.asarray(SKIN_BGR) + rng.normal(0, 8, (hand.sum(), 3)), 0, 255)
    return image, cup, hand


def _recording(cup_bgr=CUP_BGR, seen: int = 12):
    rng = np.random.default_rng(0)
    frames, cups, hands, marks = [], [], [], []
    for i in range(seen + 4):
        at = (60.0 + 8 * i, 150.0 + 2 * (i % 3)) if i else None  # no hand at the reference
        image, cup, hand = _frame(rng, at, cup_bgr)
        frames.append(image)
        cups.append(cup)
        hands.append(hand)
        marks.append(_landmarks(*at) if at is not None and i <= seen else None)
    return frames, cups, hands, marks


def test_the_hand_is_found_by_colour_where_the_detector_missed_it() -> None:
    frames, cups, hands, marks = _recording()
    model = fit_skin_model(frames, lambda i: marks[i], {"cup": cups[0]}, 0)
    assert model is not None and model.frames == 12
    for i in range(13, 16):  # frames the detector missed
        mask = model.mask(frames[i], "cup")
        assert mask[hands[i]].mean() > 0.9
        assert mask[cups[i]].mean() < 0.01
        assert mask[~hands[i] & ~cups[i]].mean() < 0.05  # specks of table, at most


def test_an_object_the_colour_of_the_hand_is_never_taken_for_it() -> None:
    frames, cups, _, marks = _recording(cup_bgr=SKIN_BGR)
    model = fit_skin_model(frames, lambda i: marks[i], {"cup": cups[0]}, 0)
    assert model is not None
    for i in range(13, 16):  # while the cup is tracked, its colours are its own
        assert model.mask(frames[i], "cup")[cups[i]].mean() < 0.05
    assert model.mask(frames[14])[cups[14]].mean() > 0.5  # for another object, it is skin
    assert model.summary()["skin_colours"]["cup"] < model.is_skin.sum()


def test_no_model_without_a_hand_ever_detected() -> None:
    frames, cups, _, _ = _recording()
    assert fit_skin_model(frames, lambda i: None, {"cup": cups[0]}, 0) is None


@pytest.mark.parametrize("detected", [True, False])
def test_frame_source_drops_the_hand_by_colour_only_where_landmarks_are_missing(
    detected: bool,
) -> None:
    from demobridge_env.pose import Pose

    frames, cups, hands, marks = _recording()
    i = 5
    n = len(frames)
    lm = np.full((n, 21, 2), np.nan)
    for k, m in enumerate(marks):
        if m is not None:
            lm[k] = m
    found = np.array([m is not None for m in marks]) & (detected | (np.arange(n) != i))
    data = {
        "left_detected": found,
        "left_2d": lm,
        "keypoints_cam": np.full((n, 21, 3), np.nan),
        "valid": np.zeros(n, bool),
    }
    depth = np.full((n, H, W), 0.7, np.float16)
    K = np.array([[300.0, 0, W / 2], [0, 300.0, H / 2], [0, 0, 1]])
    source = FrameSource(depth, K, Pose.from_matrix(np.eye(4)), data, True, stride=1, images=frames)
    source.skin = fit_skin_model(frames, source.landmarks, {"cup": cups[0]}, 0)
    source.track("cup")
    hidden = source.view(i).hidden
    assert hidden is not None and hidden[hands[i]].mean() > 0.9
    assert len(source.points(i)) < H * W - 0.9 * hands[i].sum()
    source.skin = None  # without the colour model, a missed hand hides nothing
    source.track("cup")
    assert (source.view(i).hidden is None) == (not detected)
