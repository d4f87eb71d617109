"""``track_hands``: 2D landmarks in both rectified views, lifted to 3D in the left camera.

Per frame: with the hand in both views, triangulate (``triangulation.lift_stereo``); joints off
the epipolar line are outliers and take the depth lookup instead, and when most joints are,
the two detections disagree and the left view's lookup replaces the whole frame. With the hand
in one view only, look its landmarks up in the depth map (``depth_lookup``); an RGB-D camera
has one view only (``right_frames=None``), so every frame is lifted that way, each joint then
moved a finger's radius (``refine.JOINT_RADIUS_M``) behind the skin the depth map shows. A
frame is valid when all 21 joints got a point and no bone is longer than a hand's (a
gross-error gate).

Then ``refine.refine_hand`` fuses the depth map into the triangulated depth, filters each
joint over time (filling gaps of a few frames) and holds every bone at the person's length,
and gives each landmark a confidence. The retarget side still runs ``filter_demo`` and
``repair_skeleton`` on every demo it loads, and fills the frames left invalid here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from perception.hands.backend import NUM_LANDMARKS, HandBackend, View, make_backend
from perception.hands.depth_lookup import check_depth, lift_left, lift_right
from perception.hands.errors import HandTrackingError, NoHandError
from perception.hands.interface import PARENTS
from perception.hands.refine import JOINT_RADIUS_M, refine_hand
from perception.hands.triangulation import RectifiedPair, lift_stereo

Detections = tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.bool_]], tuple[int, int]]
DepthAt = Callable[[int], NDArray[np.float64]]


@dataclass(frozen=True)
class LiftConfig:
    max_epipolar_px: float = 5.0  # rows of one joint may differ by this much (both views noisy)
    depth_half_window_px: int = 2  # the depth lookup's median window is 5 x 5
    max_bone_m: float = 0.15  # longer than any bone of a human hand
    refine: bool = True  # depth fusion, temporal filter and fixed bones (``refine``)

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be > 0, got {getattr(self, name)}"
            for name in ("max_epipolar_px", "max_bone_m")
            if not getattr(self, name) > 0
        ]
        if self.depth_half_window_px < 0:
            problems.append(f"depth_half_window_px must be >= 0, got {self.depth_half_window_px}")
        if problems:
            raise HandTrackingError("invalid hand lift config: " + "; ".join(problems))


@dataclass(frozen=True)
class HandTracks:
    keypoints_cam: NDArray[np.float64]  # (T, 21, 3) m, rectified left camera; NaN if not valid
    valid: NDArray[np.bool_]  # (T,)
    landmarks_2d: dict[str, NDArray[np.float64]]  # view -> (T, 21, 2) px, NaN where missing
    detected: dict[str, NDArray[np.bool_]]  # view -> (T,)
    lifted_by: NDArray[np.str_]  # (T,) stereo, depth_left, depth_right, rejected or none
    confidence: NDArray[np.float64]  # (T, 21) per landmark, 0 (missing) to 1 (depth-fused)
    detection_rate: dict[str, float] = field(init=False)

    def __post_init__(self) -> None:
        rates = {view: float(np.mean(d)) if len(d) else 0.0 for view, d in self.detected.items()}
        object.__setattr__(self, "detection_rate", rates)


def _checked(frames: Sequence[Any], view: str, size: list[tuple[int, int]]) -> Iterator[Any]:
    """The frames of ``view``, each checked to be (H, W, 3) uint8 of one common size."""
    for index, frame in enumerate(frames):
        if not (
            isinstance(frame, np.ndarray)
            and frame.ndim == 3
            and frame.shape[2] == 3
            and frame.dtype == np.uint8
        ):
            raise HandTrackingError(
                f"corrupt {view} frame {index}: expected an (H, W, 3) uint8 RGB image, got "
                f"{type(frame).__name__} shape {getattr(frame, 'shape', None)} "
                f"dtype {getattr(frame, 'dtype', None)}"
            )
        if not size:
            size.append(frame.shape[:2])
        elif frame.shape[:2] != size[0]:
            raise HandTrackingError(
                f"{view} frame {index} is {frame.shape[1]}x{frame.shape[0]}, but the frames "
                f"before it are {size[0][1]}x{size[0][0]} (the two views must match in size)"
            )
        yield frame


def _detect(
    backend: HandBackend, name: str, frames: Iterator[Any], view: View, count: int
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    uv, found = backend.detect(frames, view)
    for _ in frames:  # check every frame, even those a backend did not read
        pass
    uv, found = np.asarray(uv, dtype=np.float64), np.asarray(found)
    if uv.shape != (count, NUM_LANDMARKS, 2) or found.shape != (count,) or found.dtype != bool:
        raise HandTrackingError(
            f"hand backend {name!r} returned landmarks {uv.shape} and found {found.shape} "
            f"{found.dtype} for {count} {view} frames; "
            f"expected ({count}, 21, 2) and ({count},) bool"
        )
    uv[~found] = np.nan
    return uv, found


def _lift(
    pair: RectifiedPair,
    uv: dict[str, NDArray[np.float64]],
    found: dict[str, NDArray[np.bool_]],
    depth_at: DepthAt | None,
    image_hw: tuple[int, int],
    config: LiftConfig,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.str_]]:
    points, ok = lift_stereo(pair, uv["left"], uv["right"], config.max_epipolar_px)
    both = found["left"] & found["right"]
    ok &= both[:, None]
    lifted_by = np.where(both, "stereo", "none").astype("<U11")
    h = config.depth_half_window_px
    for t in np.flatnonzero((found["left"] | found["right"]) & ~ok.all(axis=1)):
        if depth_at is None:
            continue
        depth = check_depth(depth_at(int(t)), image_hw, int(t))
        if found["left"][t] and ok[t].mean() >= 0.5:  # a few epipolar outliers: look them up
            missing = ~ok[t]
            points[t, missing], ok[t, missing] = lift_left(pair, depth, uv["left"][t, missing], h)
        elif found["left"][t]:  # no stereo, or the two views disagree: trust the left view
            points[t], ok[t] = lift_left(pair, depth, uv["left"][t], h)
            lifted_by[t] = "depth_left"
        else:
            points[t], ok[t] = lift_right(pair, depth, uv["right"][t], h)
            lifted_by[t] = "depth_right"
    bones = np.linalg.norm(points[:, 1:] - points[:, PARENTS[1:]], axis=-1)
    with np.errstate(invalid="ignore"):
        too_long = (bones > config.max_bone_m).any(axis=1)
    lifted_by[too_long] = "rejected"
    ok[too_long] = False
    points[~ok] = np.nan
    return points, ok, lifted_by


def detect_hands(
    left_frames: Sequence[NDArray[np.uint8]],
    right_frames: Sequence[NDArray[np.uint8]] | None,
    backend: str = "mediapipe",
    options: Mapping[str, Any] | None = None,
) -> Detections:
    """The 2D landmarks and detections of each view, and the frames' (H, W): the part of
    ``track_hands`` that needs no depth, so it can run while the depth is computed."""
    count = len(left_frames)
    size: list[tuple[int, int]] = []
    uv: dict[str, NDArray[np.float64]] = {
        "right": np.full((count, NUM_LANDMARKS, 2), np.nan),
    }
    found: dict[str, NDArray[np.bool_]] = {"right": np.zeros(count, bool)}
    views: tuple[tuple[View, Sequence[Any]], ...] = (("left", left_frames),)
    if right_frames is not None:
        views += (("right", right_frames),)
    hand_backend = make_backend(backend, options or {})
    try:
        for view, frames in views:
            checked = _checked(frames, view, size)
            uv[view], found[view] = _detect(hand_backend, backend, checked, view, count)
    finally:
        hand_backend.close()
    return uv, found, size[0]


def track_hands(
    left_frames: Sequence[NDArray[np.uint8]],
    right_frames: Sequence[NDArray[np.uint8]] | None,
    P_left: ArrayLike,
    P_right: ArrayLike | None,
    depth_at: DepthAt | None = None,
    backend: str = "mediapipe",
    options: Mapping[str, Any] | None = None,
    config: LiftConfig | None = None,
    detections: Detections | None = None,
) -> HandTracks:
    """The hand's 21 joints in the rectified left camera over a rectified stereo recording.

    ``depth_at(t)`` gives frame t's depth map (H, W) m in the rectified left camera (NaN where
    unknown); it is called only for frames that need the one-view fallback. With
    ``right_frames`` None (an RGB-D camera: ``P_left`` its ``[K | 0]``, ``P_right`` unused and
    may be None), only the left view is searched and every frame is lifted with ``depth_at``
    (plus the joint's radius); ``detected["right"]`` is all False. Raises ``NoHandError``
    when neither view shows a hand in any frame, ``HandTrackingError`` for a corrupt frame or
    mismatched views, ``HandWorkerError`` when the worker fails. ``detections`` are
    ``detect_hands``' result when it ran already (beside the depth stage, say).
    """
    one_view = right_frames is None
    if one_view and depth_at is None:
        raise HandTrackingError("one view (right_frames None) needs depth_at to lift the hand")
    if not one_view and P_right is None:
        raise HandTrackingError("P_right is needed with right_frames")
    pair = RectifiedPair.from_projections(P_left, _placeholder_right(P_left, P_right))
    config = config or LiftConfig()
    count = len(left_frames)
    if count == 0 or (right_frames is not None and count != len(right_frames)):
        raise HandTrackingError(
            f"the views need the same, non-zero number of frames: left {count}, "
            f"right {'none' if right_frames is None else len(right_frames)}"
        )
    if detections is None:
        detections = detect_hands(left_frames, right_frames, backend, options)
    uv, found, image_hw = detections
    if not (found["left"] | found["right"]).any():
        where = "the colour view" if one_view else "either view"
        raise NoHandError(f"no hand in any of the {count} frames of {where} (backend {backend!r})")
    points, ok, lifted_by = _lift(pair, uv, found, depth_at, image_hw, config)
    if one_view:  # the depth map shows the skin: the joint lies a finger's radius behind it
        with np.errstate(invalid="ignore"):
            points = points * (1.0 + JOINT_RADIUS_M / points[..., 2])[..., None]
    if config.refine:
        stereo = ok & (lifted_by == "stereo")[:, None]
        points, valid, confidence = refine_hand(pair, points, stereo, uv["left"], depth_at)
    else:
        valid = np.asarray(ok.all(axis=1))
        points[~valid] = np.nan
        confidence = np.where(valid[:, None], 1.0, 0.0) * np.ones((1, NUM_LANDMARKS))
    lifted_by[~valid & (lifted_by != "rejected")] = "none"
    if not valid.any():
        raise HandTrackingError(
            f"the hand was found in {int((found['left'] | found['right']).sum())} of {count} "
            "frames but could not be placed in 3D in any: the views never agree within "
            f"{config.max_epipolar_px} px"
            + ("" if depth_at else ", and no depth_at was given for the one-view fallback")
        )
    landmarks = {"left": uv["left"], "right": uv["right"]}
    detected = {"left": found["left"], "right": found["right"]}
    return HandTracks(points, valid, landmarks, detected, lifted_by, confidence)


def _placeholder_right(P_left: ArrayLike, P_right: ArrayLike | None) -> ArrayLike:
    """``P_right``, or for one view a right camera 1 m along x (it is never used: no right
    landmarks, so no triangulation and no right-view depth lookup)."""
    if P_right is not None:
        return P_right
    P = np.array(P_left, dtype=np.float64)
    if P.shape == (3, 4):
        P[0, 3] = -P[0, 0] * 1.0
    return P
