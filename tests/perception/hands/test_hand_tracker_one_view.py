"""``track_hands`` with one view (an RGB-D camera): the colour view's landmarks, lifted with
the depth map."""

import numpy as np
import pytest
from hand_rig import blank_frames, moving_hand, project, render_depth, write_landmarks

from perception.hands import HandTrackingError, LiftConfig, NoHandError, track_hands
from perception.hands.refine import JOINT_RADIUS_M

T = 8
K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
P = np.hstack([K, np.zeros((3, 1))])


@pytest.fixture
def hand(tmp_path):
    points = moving_hand(T)
    uv = project(P, points)
    valid = np.ones(T, bool)
    valid[3] = False
    path = tmp_path / "hand_landmarks_2d.npz"
    # the right view's entries are never read with one view: give it garbage
    write_landmarks(path, uv, np.full_like(uv, 5.0), valid, np.ones(T, bool))
    return points, valid, {"landmarks_file": str(path)}


@pytest.mark.parametrize("refine", [True, False])
def test_one_view_lifts_every_frame_with_the_depth_map(hand, refine: bool) -> None:
    points, valid, options = hand
    skin = points * (1.0 - JOINT_RADIUS_M / points[..., 2])[..., None]  # nearer, same pixels
    asked = []

    def depth_at(t):
        asked.append(t)
        return render_depth(P, skin[t])

    tracks = track_hands(
        blank_frames(T), None, P, None, depth_at, backend="synthetic", options=options,
        config=LiftConfig(refine=refine),
    )  # fmt: skip
    assert tracks.detected["right"].tolist() == [False] * T
    assert tracks.detected["left"].tolist() == valid.tolist()
    assert np.isnan(tracks.landmarks_2d["right"]).all()
    assert set(tracks.lifted_by[valid].tolist()) == {"depth_left"}
    assert sorted(asked) == [t for t in range(T) if valid[t]]  # only the frames with a hand
    ok = tracks.valid & valid
    assert ok.sum() == T - 1
    # the joint lies a finger's radius behind the skin the depth map shows
    error = np.linalg.norm(tracks.keypoints_cam[ok] - points[ok], axis=-1)
    assert np.median(error) < 0.006 and error.max() < 0.02  # refine smooths a fast hand


def test_one_view_needs_depth_and_a_hand(hand) -> None:
    _, _, options = hand
    with pytest.raises(HandTrackingError, match="needs depth_at"):
        track_hands(blank_frames(T), None, P, None, backend="synthetic", options=options)
    with pytest.raises(HandTrackingError, match="P_right is needed"):
        track_hands(blank_frames(T), blank_frames(T), P, None, backend="synthetic", options=options)


def test_one_view_without_a_hand_names_the_colour_view(tmp_path) -> None:
    uv = np.full((T, 21, 2), np.nan)
    none = np.zeros(T, bool)
    write_landmarks(tmp_path / "none.npz", uv, uv, none, none)
    with pytest.raises(NoHandError, match="no hand in any of the 8 frames of the colour view"):
        track_hands(
            blank_frames(T), None, P, None, lambda t: np.full((480, 640), 0.5),
            backend="synthetic", options={"landmarks_file": str(tmp_path / "none.npz")},
        )  # fmt: skip
