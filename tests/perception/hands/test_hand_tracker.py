import numpy as np
import pytest
from hand_rig import (
    IMAGE_HW,
    blank_frames,
    moving_hand,
    project,
    rectified_projections,
    render_depth,
    write_landmarks,
)

from perception.hands import BACKENDS, HandTrackingError, LiftConfig, NoHandError, track_hands
from perception.hands.backend import register_backend

T = 8


@pytest.fixture
def recording(tmp_path):
    """A moving hand seen by the rig, and a writer for its landmarks file."""
    P1, P2 = rectified_projections()
    points = moving_hand(T)
    left, right = project(P1, points), project(P2, points)

    def landmarks(left_valid=None, right_valid=None, right_uv=None):
        path = tmp_path / "hand_landmarks_2d.npz"
        lv = np.ones(T, bool) if left_valid is None else np.asarray(left_valid)
        rv = np.ones(T, bool) if right_valid is None else np.asarray(right_valid)
        write_landmarks(path, left, right if right_uv is None else right_uv, lv, rv)
        return {"landmarks_file": str(path)}

    return P1, P2, points, landmarks


def _track(P1, P2, options, depth_at=None):
    frames = blank_frames(T)
    # the lift itself, without refine_hand's depth fusion, smoothing and bone fixing
    raw = LiftConfig(refine=False)
    return track_hands(
        frames, frames, P1, P2, depth_at, backend="synthetic", options=options, config=raw
    )


def test_track_hands_triangulates_the_hand_in_the_left_camera(recording):
    P1, P2, points, landmarks = recording
    tracks = _track(P1, P2, landmarks())
    assert tracks.valid.all() and (tracks.lifted_by == "stereo").all()
    np.testing.assert_allclose(tracks.keypoints_cam, points, atol=1e-6)
    assert tracks.detection_rate == {"left": 1.0, "right": 1.0}
    assert tracks.landmarks_2d["left"].shape == (T, 21, 2)


def test_pixel_noise_of_both_views_passes_the_default_epipolar_gate(tmp_path):
    P1, P2 = rectified_projections()
    frames = 60
    points = moving_hand(frames)
    rng = np.random.default_rng(1)
    noisy = [project(P, points) + rng.normal(0, 1.0, (frames, 21, 2)) for P in (P1, P2)]
    ones = np.ones(frames, bool)
    write_landmarks(tmp_path / "noisy.npz", *noisy, ones, ones)
    blank = blank_frames(frames)
    options = {"landmarks_file": str(tmp_path / "noisy.npz")}
    tracks = track_hands(blank, blank, P1, P2, backend="synthetic", options=options)
    assert tracks.valid.mean() >= 0.95
    error = np.linalg.norm(tracks.keypoints_cam - points, axis=-1)[tracks.valid]
    assert np.median(error) < 0.015


def test_one_view_frames_fall_back_to_the_depth_map(recording):
    P1, P2, points, landmarks = recording
    left_valid = [True, True, False, True, True, True, True, True]
    right_valid = [True, False, True, True, True, True, True, False]
    asked = []

    def depth_at(t):
        asked.append(t)
        return render_depth(P1, points[t])

    tracks = _track(P1, P2, landmarks(left_valid, right_valid), depth_at)
    assert sorted(asked) == [1, 2, 7]  # only the frames that need it
    assert tracks.lifted_by[[1, 2, 7]].tolist() == ["depth_left", "depth_right", "depth_left"]
    assert tracks.valid.all()
    # the disc's depth is the joint's, so the lookup is exact up to the window's median
    np.testing.assert_allclose(tracks.keypoints_cam, points, atol=0.02)
    assert tracks.detection_rate == {"left": 7 / 8, "right": 6 / 8}


def test_without_depth_one_view_frames_are_invalid_not_guessed(recording):
    P1, P2, _, landmarks = recording
    tracks = _track(
        P1, P2, landmarks(right_valid=[False, True, True, True, True, True, True, True])
    )
    assert tracks.valid.tolist() == [False] + [True] * 7
    assert tracks.lifted_by[0] == "none" and np.isnan(tracks.keypoints_cam[0]).all()


def test_epipolar_outlier_joints_take_the_depth_lookup(recording):
    P1, P2, points, landmarks = recording
    right = project(P2, points)
    right[3, [8, 12]] += [0.0, 12.0]  # two fingertips slipped down in the right view
    tracks = _track(P1, P2, landmarks(right_uv=right), lambda t: render_depth(P1, points[t]))
    assert tracks.valid.all() and tracks.lifted_by[3] == "stereo"
    np.testing.assert_allclose(tracks.keypoints_cam[3], points[3], atol=0.02)
    without_depth = _track(P1, P2, landmarks(right_uv=right))
    assert without_depth.valid.tolist() == [True] * 3 + [False] + [True] * 4


def test_a_frame_with_an_impossible_bone_is_rejected(recording):
    P1, P2, points, landmarks = recording
    right = project(P2, points)
    right[5, 12, 0] -= 60.0  # on the epipolar line, but far too near: a 30 cm finger bone
    tracks = _track(P1, P2, landmarks(right_uv=right))
    assert tracks.lifted_by[5] == "rejected" and not tracks.valid[5]
    assert tracks.valid.sum() == T - 1


def test_no_hand_in_any_frame_raises_no_hand_error(recording):
    P1, P2, _, landmarks = recording
    with pytest.raises(NoHandError, match="no hand in any of the 8 frames of either view"):
        _track(P1, P2, landmarks(np.zeros(T, bool), np.zeros(T, bool)))


def test_bad_frames_are_reported_with_their_view_and_index(recording):
    P1, P2, _, landmarks = recording
    options = landmarks()
    frames = blank_frames(T)
    with pytest.raises(HandTrackingError, match="left 8, right 7"):
        track_hands(frames, frames[:7], P1, P2, backend="synthetic", options=options)
    corrupt = [*frames[:4], np.zeros((*IMAGE_HW, 3), np.float32), *frames[5:]]
    with pytest.raises(HandTrackingError, match="corrupt right frame 4: expected an"):
        track_hands(frames, corrupt, P1, P2, backend="synthetic", options=options)
    smaller = [np.zeros((240, 320, 3), np.uint8)] * T
    with pytest.raises(HandTrackingError, match="right frame 0 is 320x240, but the frames before"):
        track_hands(frames, smaller, P1, P2, backend="synthetic", options=options)


def test_unknown_backend_lists_the_valid_ones(recording):
    P1, P2, _, _ = recording
    with pytest.raises(HandTrackingError, match="unknown hand backend 'hamer'; valid: mediapipe"):
        track_hands(blank_frames(2), blank_frames(2), P1, P2, backend="hamer")


def test_a_plugged_in_backend_is_used_and_its_output_checked(recording, monkeypatch):
    P1, P2, points, _ = recording
    views = {"left": project(P1, points), "right": project(P2, points)}
    closed = []

    class Fixed:
        def __init__(self, options):
            self.shape_ok = options["shape_ok"]

        def detect(self, frames, view):
            n = len(list(frames))
            uv = views[view][:n] if self.shape_ok else views[view][:n, :20]
            return uv, np.ones(n, bool)

        def close(self):
            closed.append(True)

    monkeypatch.setitem(BACKENDS, "fixed", Fixed)
    frames = blank_frames(T)
    tracks = track_hands(
        frames, frames, P1, P2, backend="fixed", options={"shape_ok": True},
        config=LiftConfig(refine=False),
    )  # fmt: skip
    np.testing.assert_allclose(tracks.keypoints_cam, points, atol=1e-6)
    with pytest.raises(
        HandTrackingError, match=r"hand backend 'fixed' returned landmarks \(8, 20, 2\)"
    ):
        track_hands(frames, frames, P1, P2, backend="fixed", options={"shape_ok": False})
    assert len(closed) == 2  # closed after an error too
    with pytest.raises(HandTrackingError, match="already registered"):
        register_backend("fixed", Fixed)


def test_a_depth_map_of_the_wrong_size_and_a_bad_config_are_refused(recording):
    P1, P2, _, landmarks = recording
    options = landmarks(right_valid=[False] + [True] * 7)
    with pytest.raises(HandTrackingError, match=r"depth_at\(0\) returned shape \(240, 320\)"):
        _track(P1, P2, options, depth_at=lambda t: np.ones((240, 320)))
    with pytest.raises(HandTrackingError, match="max_epipolar_px must be > 0, got 0"):
        LiftConfig(max_epipolar_px=0)
