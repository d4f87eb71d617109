"""The rendered recording's hand is one a real detector finds: MediaPipe Hands (in
.venv-hands) on the left view, against the true landmarks (slow)."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.hands.mediapipe_backend import MediaPipeBackend, MediaPipeOptions

pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("hand_recording"),
    pytest.mark.skipif(
        not MediaPipeOptions().interpreter().is_file(),
        reason="no hand-tracking venv: run `make setup` (scripts/setup_hands_venv.sh)",
    ),
]


def test_mediapipe_finds_the_rendered_hand_near_its_true_landmarks(hand_recording: Path) -> None:
    (rec,) = hand_recording.glob("*/recording")
    with np.load(rec / "hand_landmarks_2d.npz") as f:
        truth, in_view = f["left"], f["left_valid"]
    frames = np.flatnonzero(in_view)[::6]
    images = [cv2.imread(str(rec / "left" / f"{i:04d}.png"))[:, :, ::-1].copy() for i in frames]
    with MediaPipeBackend({}) as backend:
        uv, found = backend.detect(images, "left")
    # MediaPipe finds this rendered hand in some frames, not all: 33% on this recording,
    # 77% on seed 0's, 11-30% on seed 2's (a capsule hand: 2-14%); where it finds it, its
    # landmarks are on the rendered hand's keypoints
    assert found.mean() >= 0.2, found.mean()
    error = np.linalg.norm(uv[found] - truth[frames][found], axis=-1)
    assert np.median(error) < 12.0, np.median(error)  # px, at 0.7 m: about 1.5 cm
