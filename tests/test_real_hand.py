"""The filmed hand of the test recordings: cut out, picked, warped and drawn by depth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from demobridge.recording.real_hand import (
    AtlasHand,
    chirality,
    composite,
    cut_out,
    pick,
    tps,
)
from perception.hands.interface import BONES

SKIN = (205, 150, 120)  # RGB
WALL = (150, 152, 155)


def _landmarks(centre=(200.0, 150.0), scale: float = 1.0, mirror: bool = False) -> np.ndarray:
    """An open right hand, fingers up, palm to the camera (MediaPipe's order)."""
    wrist = np.array([0.0, 60.0])
    points = [wrist]
    for k, base_x in enumerate((-38.0, -20.0, -5.0, 10.0, 24.0)):  # thumb, index ... pinky
        base = np.array([base_x, 10.0 if k else 35.0])
        tip_dir = np.array([-0.7, -0.7]) if k == 0 else np.array([0.08 * (k - 2.5), -1.0])
        length = 18.0 if k == 0 else 22.0
        points += [base + tip_dir * length * j for j in range(4)]
    uv = np.array(points) * scale
    if mirror:
        uv[:, 0] *= -1
    return uv + np.asarray(centre)


def _filmed_frame(uv: np.ndarray, shape=(320, 420)) -> np.ndarray:
    image = np.empty((*shape, 3), np.uint8)
    image[:] = WALL
    pts = np.round(uv).astype(int)
    for a, b in BONES:
        cv2.line(image, tuple(pts[a]), tuple(pts[b]), SKIN, 9)
    cv2.fillConvexPoly(image, cv2.convexHull(pts[[0, 1, 5, 9, 13, 17]]), SKIN)
    return image


def test_the_spline_puts_every_landmark_on_its_target() -> None:
    src = _landmarks()
    dst = _landmarks((320.0, 240.0), 0.6) + np.random.default_rng(0).normal(0, 2.0, (21, 2))
    warp = tps(src, dst)
    assert np.abs(warp(src) - dst).max() < 0.5  # px
    between = (src[5] + src[9]) / 2  # a smooth, affine-like map between the landmarks
    assert np.linalg.norm(warp(between[None])[0] - (dst[5] + dst[9]) / 2) < 3.0


def test_chirality_turns_over_in_a_mirror() -> None:
    assert chirality(_landmarks()) == -chirality(_landmarks(mirror=True)) != 0


def test_cut_out_keeps_the_skin_and_drops_the_wall() -> None:
    uv = _landmarks()
    hand = cut_out(_filmed_frame(uv), uv)
    assert hand is not None
    skin = np.all(hand.image == SKIN, axis=-1)
    wall = np.all(hand.image == WALL, axis=-1)
    assert hand.alpha[skin].mean() > 0.9 and hand.alpha[wall].mean() < 0.05
    assert np.allclose(hand.landmarks, uv - (uv - hand.landmarks)[0])  # crop coordinates
    off = uv + [300.0, 0.0]  # the hand runs off the frame: not cut
    assert cut_out(_filmed_frame(uv), off) is None


def test_pick_mirrors_a_hand_whose_layout_turns_the_other_way() -> None:
    uv = _landmarks()
    hand = cut_out(_filmed_frame(uv), uv)
    assert hand is not None
    same, mirrored = pick([hand], _landmarks((300.0, 200.0), 0.5))
    assert not mirrored and same is hand
    flipped, mirrored = pick([hand], _landmarks((300.0, 200.0), 0.5, mirror=True))
    assert mirrored and chirality(flipped.landmarks) == chirality(_landmarks(mirror=True))


@pytest.mark.parametrize(("scene_m", "drawn"), [(1.0, True), (0.3, False)])
def test_the_hand_is_drawn_only_where_it_is_nearer_than_the_scene(
    scene_m: float, drawn: bool
) -> None:
    uv = _landmarks()
    hand = cut_out(_filmed_frame(uv), uv)
    assert isinstance(hand, AtlasHand)
    image = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), scene_m, np.float32)
    target = _landmarks((320.0, 240.0), 0.8)
    out, covered, with_hand = composite(image, depth, hand, target, np.full(21, 0.5))
    palm = tuple(np.round(target[[0, 5, 17]].mean(axis=0)).astype(int))
    assert covered[palm[1], palm[0]] == drawn
    assert np.allclose(with_hand[covered], 0.5) and np.allclose(with_hand[~covered], scene_m)
    if drawn:  # the skin, about as much of it as the atlas hand shrunk to 0.8 has
        assert (out[covered].mean(axis=0) > 100).all()
        assert 0.3 < covered.sum() / (0.8**2 * hand.alpha.sum()) < 1.5
    else:  # behind the scene: not a pixel changes
        assert not covered.any() and not out.any()


def test_keypoints_at_or_behind_the_camera_draw_nothing() -> None:
    uv = _landmarks()
    hand = cut_out(_filmed_frame(uv), uv)
    assert hand is not None
    image, depth = np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32)
    huge = _landmarks((320.0, 240.0), 400.0)  # a hand projected from 1 mm away
    for target, z in ((uv, np.full(21, -0.3)), (huge, np.full(21, 0.5))):
        out, covered, with_hand = composite(image, depth, hand, target, z)
        assert not covered.any() and not out.any() and np.all(with_hand == 1.0)
