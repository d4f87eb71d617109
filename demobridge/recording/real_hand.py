"""A real hand's appearance for rendered test recordings: a filmed hand, warped onto each frame.

The rendered capsule hand (``hand_body``) covers the object the way a hand does, but a hand
detector trained on people rarely finds it. Here the hand is a real one instead: the frames
of a video of a person's hand (``../shared/data/hands/human_hand_video.mp4``) form an atlas
of cut-out hands with their 21 MediaPipe landmarks (:func:`build_atlas`). For every frame of
a recording, the atlas hand whose landmarks match the demonstration's projected keypoints
best (after a similarity transform, mirrored if that fits better) is warped onto them by a
thin-plate spline through the 21 correspondences, in each view, and composited by depth:
each hand pixel gets a depth interpolated from the keypoints' depths, and is drawn only where
it is in front of the rendered scene, so fingers that wrap behind a mug are hidden by it.

The ground truth is unchanged (the demonstration's keypoints), the warp puts the filmed
hand's landmarks exactly on them, and both views warp the same atlas hand, so stereo sees a
consistent surface.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.hands.interface import BONES

PALM = (0, 1, 5, 9, 13, 17)
CROP_MARGIN = 0.9  # the crop around the landmarks, in palm lengths (room for the forearm)
FOREARM_PALMS = 2.2  # the forearm kept, in palm lengths from the wrist
MIN_DEPTH_M = 0.05  # keypoints nearer the camera than this (or behind it): no hand drawn
STEP = 4  # px between the points where the warp is evaluated
SKIN_MIN_SATURATION = 38  # HSV saturation (0-255) above which a pixel is skin, not the wall


@dataclass(frozen=True)
class AtlasHand:
    image: NDArray[np.uint8]  # (h, w, 3) RGB crop
    alpha: NDArray[np.float32]  # (h, w) in [0, 1]: the hand and forearm
    landmarks: NDArray[np.float64]  # (21, 2) px in the crop


def _palm_length(uv: NDArray) -> float:
    return float(np.linalg.norm(uv[9] - uv[0]))


def cut_out(image: NDArray[np.uint8], uv: NDArray[np.float64]) -> AtlasHand | None:
    """The hand of one video frame (RGB), cut from its plain background: the pixels near its
    landmarks and along its forearm that are saturated enough to be skin. None when the hand
    is too close to the frame's edge to be cut out whole."""
    palm = _palm_length(uv)
    if palm < 20:
        return None
    pts = np.vstack([uv, _forearm(uv)])
    lo = np.floor(pts.min(axis=0) - CROP_MARGIN * palm * 0.5).astype(int)
    hi = np.ceil(pts.max(axis=0) + CROP_MARGIN * palm * 0.5).astype(int)
    h, w = image.shape[:2]
    hand_lo, hand_hi = uv.min(axis=0) - 0.3 * palm, uv.max(axis=0) + 0.3 * palm
    if hand_lo.min() < 0 or hand_hi[0] > w or hand_hi[1] > h:
        return None  # the hand itself runs off the frame (the forearm may: it is cut there)
    lo, hi = np.maximum(lo, 0), np.minimum(hi, [w, h])
    crop = image[lo[1] : hi[1], lo[0] : hi[0]].copy()
    local = uv - lo
    region = hand_region(local, crop.shape[:2])
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    skin = (hsv[..., 1] > SKIN_MIN_SATURATION) & (hsv[..., 2] > 40)
    mask: Any = (region & skin).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    alpha = np.asarray(cv2.GaussianBlur(mask.astype(np.float32), (5, 5), 1.2), np.float32)
    return AtlasHand(crop, alpha, local)


def _forearm(uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """Two points along the forearm (one and two palm lengths past the wrist, on the line
    from the middle knuckle through the wrist): the warp's control points beyond the hand."""
    palm = _palm_length(uv)
    back = (uv[0] - uv[9]) / max(palm, 1.0)
    return np.asarray(uv[0] + np.outer([1.0, FOREARM_PALMS], back) * palm)


def hand_region(uv: NDArray[np.float64], shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """Where a hand with landmarks ``uv`` can be in an image of ``shape``: a band along each
    bone, the palm and the forearm, a little dilated."""
    palm = _palm_length(uv)
    region: Any = np.zeros(shape[:2], np.uint8)
    pts = np.round(uv).astype(np.int32)
    width = max(int(0.32 * palm), 3)
    for a, b in BONES:
        cv2.line(
            region, (int(pts[a][0]), int(pts[a][1])), (int(pts[b][0]), int(pts[b][1])), 1, width
        )
    cv2.fillConvexPoly(region, cv2.convexHull(pts[list(PALM)]), 1)
    elbow = np.round(_forearm(uv)[-1]).astype(int)
    cv2.line(region, (int(pts[0][0]), int(pts[0][1])), (int(elbow[0]), int(elbow[1])), 1,
             max(int(0.75 * palm), 3))  # fmt: skip
    return np.asarray(cv2.dilate(region, np.ones((7, 7), np.uint8)), bool)


def build_atlas(
    frames: list[NDArray[np.uint8]],
    detect: Callable[[NDArray[np.uint8]], NDArray[np.float64] | None],
) -> list[AtlasHand]:
    """The cut-out hands of RGB video ``frames`` (landmarks from ``detect``)."""
    atlas = []
    for frame in frames:
        uv = detect(frame)
        if uv is None or not np.isfinite(uv).all():
            continue
        hand = cut_out(frame, uv)
        if hand is not None:
            atlas.append(hand)
    return atlas


def _similarity_residual(src: NDArray, dst: NDArray) -> float:
    """RMS distance after the best similarity transform of ``src`` onto ``dst`` (Umeyama),
    in units of the target's palm length."""
    a, b = src - src.mean(axis=0), dst - dst.mean(axis=0)
    u, s, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt))
    R = u @ np.diag([1.0, d]) @ vt
    scale = (s * [1.0, d]).sum() / max((a**2).sum(), 1e-9)
    fit = scale * a @ R.T
    return float(np.sqrt(((fit - b) ** 2).sum(axis=1).mean()) / max(_palm_length(dst), 1.0))


def chirality(uv: NDArray[np.float64]) -> float:
    """The sign of the turn from the index knuckle to the pinky knuckle about the wrist: which
    of (right hand, palm seen) or (right hand, back seen) the landmarks' layout is, up to
    the hand's side. A hand warped onto landmarks of the other sign would fold over."""
    a, b = uv[5] - uv[0], uv[17] - uv[0]
    return float(np.sign(a[0] * b[1] - a[1] * b[0]))


def pick(atlas: list[AtlasHand], target: NDArray[np.float64]) -> tuple[AtlasHand, bool]:
    """The atlas hand closest in shape to ``target`` landmarks, and whether it is mirrored
    (when its layout turns the other way than the target's)."""
    best: tuple[float, int, bool] | None = None
    want = chirality(target)
    for k, hand in enumerate(atlas):
        mirror = chirality(hand.landmarks) != want
        src = hand.landmarks * ([-1.0, 1.0] if mirror else 1.0)
        r = _similarity_residual(src, target)
        if best is None or r < best[0]:
            best = (r, k, mirror)
    assert best is not None
    hand = atlas[best[1]]
    if not best[2]:
        return hand, False
    w = hand.image.shape[1]
    flipped = AtlasHand(
        np.ascontiguousarray(hand.image[:, ::-1]),
        np.ascontiguousarray(hand.alpha[:, ::-1]),
        np.column_stack([w - 1 - hand.landmarks[:, 0], hand.landmarks[:, 1]]),
    )
    return flipped, True


def _tps_kernel(r2: NDArray) -> NDArray:
    return np.where(r2 > 0, r2 * np.log(np.maximum(r2, 1e-12)) * 0.5, 0.0)


def tps(src: NDArray[np.float64], dst: NDArray[np.float64], smooth: float = 1.0) -> Callable:
    """The thin-plate spline mapping points near ``src`` to points near ``dst`` (both (N, 2)),
    with a little regularisation so near-coincident landmarks do not fold the warp."""
    n = len(src)
    K = _tps_kernel(((src[:, None] - src[None]) ** 2).sum(-1)) + smooth * np.eye(n)
    P = np.hstack([np.ones((n, 1)), src])
    A = np.zeros((n + 3, n + 3))
    A[:n, :n], A[:n, n:], A[n:, :n] = K, P, P.T
    coef = np.linalg.solve(A, np.vstack([dst, np.zeros((3, 2))]))

    def apply(pts: NDArray) -> NDArray:
        U = _tps_kernel(((pts[:, None] - src[None]) ** 2).sum(-1))
        return np.asarray(U @ coef[:n] + np.hstack([np.ones((len(pts), 1)), pts]) @ coef[n:])

    return apply


def composite(
    image: NDArray[np.uint8],
    scene_depth_m: NDArray[np.float32],
    hand: AtlasHand,
    uv: NDArray[np.float64],
    z_m: NDArray[np.float64],
    gain: float = 1.0,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_], NDArray[np.float32]]:
    """``image`` (RGB) with ``hand`` warped onto landmarks ``uv`` (21, 2) px at depths ``z_m``
    (21,) and drawn where it is nearer than ``scene_depth_m``. Returns the image, the pixels
    the hand covers, and the depth map with the hand in it."""
    H, W = image.shape[:2]
    palm = _palm_length(uv)
    if not (np.isfinite(uv).all() and z_m.min() > MIN_DEPTH_M and 2.0 < palm < max(H, W)):
        return image.copy(), np.zeros((H, W), bool), scene_depth_m.copy()  # not drawable
    reach = np.vstack([uv, _forearm(uv)])
    lo = np.clip(np.floor(reach.min(axis=0) - 0.6 * palm), 0, [W, H]).astype(int)
    hi = np.clip(np.ceil(reach.max(axis=0) + 0.6 * palm), 0, [W, H]).astype(int)
    out, depth = image.copy(), scene_depth_m.copy()
    covered = np.zeros((H, W), bool)
    if (hi - lo).min() < 2:
        return out, covered, depth
    size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))  # (width, height)
    # The spline and the depth are smooth: evaluated on a grid every STEP px, then resized.
    ys, xs = np.mgrid[lo[1] : hi[1] + STEP : STEP, lo[0] : hi[0] + STEP : STEP]
    grid = np.column_stack([xs.ravel(), ys.ravel()]).astype(np.float64)
    control = np.vstack([uv, _forearm(uv)])  # the forearm follows the wrist, not the spline
    src = tps(control, np.vstack([hand.landmarks, _forearm(hand.landmarks)]))(grid)
    d2 = ((grid[:, None] - uv[None]) ** 2).sum(-1)  # inverse-distance depth from the keypoints
    w = 1.0 / np.maximum(d2, 1.0) ** 1.5
    coarse = np.dstack([src.reshape(*xs.shape, 2), ((w * z_m[None]).sum(1) / w.sum(1))
                        .reshape(xs.shape)]).astype(np.float32)  # fmt: skip
    fy, fx = np.mgrid[0 : size[1], 0 : size[0]].astype(np.float32) / STEP  # exact, unlike resize
    fine = cv2.remap(coarse, fx, fy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    map_x, map_y, z = (np.ascontiguousarray(fine[..., k]) for k in range(3))
    rgb = cv2.remap(hand.image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    alpha = cv2.remap(hand.alpha, map_x, map_y, cv2.INTER_LINEAR, borderValue=0.0)
    window = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
    front = (z < scene_depth_m[window]) & hand_region(uv - lo, z.shape)  # no smears past it
    a = (alpha * front)[..., None]
    base = out[window].astype(np.float32)
    out[window] = np.clip(a * rgb.astype(np.float32) * gain + (1 - a) * base, 0, 255).astype(
        np.uint8
    )
    solid = a[..., 0] > 0.5
    covered[window] = solid
    depth[window] = np.where(solid, z, depth[window])
    return out, covered, depth


def video_frames(path: Path, step: int = 4) -> list[NDArray[np.uint8]]:
    """Every ``step``-th frame of a video, RGB."""
    cap = cv2.VideoCapture(str(path))
    frames, i = [], 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if i % step == 0:
                frames.append(np.asarray(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB), np.uint8))
            i += 1
    finally:
        cap.release()
    return frames


def load_atlas(video: Path, cache: Path | None = None, step: int = 4) -> list[AtlasHand]:
    """The atlas of a hand video, its landmarks found by MediaPipe in the hands venv (kept in
    ``cache``, an ``.npz``, so later recordings skip the detector)."""
    frames = video_frames(video, step)
    if cache is not None and cache.is_file():
        with np.load(cache) as f:
            uv, found = f["landmarks"], f["found"]
        if len(uv) == len(frames):
            return [h for k, fr in enumerate(frames) if found[k]
                    and (h := cut_out(fr, uv[k])) is not None]  # fmt: skip
    from perception.hands.client import HandWorker
    from perception.hands.mediapipe_backend import MediaPipeOptions

    uv = np.full((len(frames), 21, 2), np.nan)
    with HandWorker(MediaPipeOptions().interpreter()) as worker:
        for k, frame in enumerate(frames):
            got = worker.detect("atlas", frame)
            if got is not None:
                uv[k] = got
    found = np.isfinite(uv).all(axis=(1, 2))
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, landmarks=uv, found=found)
    return [h for k, fr in enumerate(frames) if found[k] and (h := cut_out(fr, uv[k])) is not None]


class RealHand:
    """Draws the atlas hand onto a recording's views, one atlas hand per frame (kept from the
    last frame unless another fits clearly better, so the hand does not flicker)."""

    KEEP = 0.8  # a new pick must have at most this share of the kept one's residual

    def __init__(self, atlas: list[AtlasHand], K: NDArray, T_cam_world: Any, baseline_m: float):
        if not atlas:
            raise ValueError("the hand atlas is empty: no hand was found in the video")
        self.atlas, self.K, self.T_cam_world, self.baseline_m = atlas, K, T_cam_world, baseline_m
        self._kept: tuple[int, AtlasHand] | None = None

    def project(self, view: str, kp_world: NDArray) -> tuple[NDArray, NDArray]:
        cam = self.T_cam_world.transform_points(kp_world)
        uvw = cam @ self.K.T
        if view == "right":
            uvw[:, 0] -= self.K[0, 0] * self.baseline_m
        return uvw[:, :2] / uvw[:, 2:], cam[:, 2]

    def choose(self, frame: int, kp_world: NDArray) -> AtlasHand:
        uv, _ = self.project("left", kp_world)
        if self._kept is not None and self._kept[0] == frame:
            return self._kept[1]
        hand, _ = pick(self.atlas, uv)
        if self._kept is not None:
            old = self._kept[1]
            if chirality(old.landmarks) == chirality(uv) and _similarity_residual(
                old.landmarks, uv
            ) * self.KEEP <= _similarity_residual(hand.landmarks, uv):
                hand = old
        self._kept = (frame, hand)
        return hand

    def draw(
        self, view: str, frame: int, image: NDArray, depth_m: NDArray, kp_world: NDArray,
        gain: float,
    ) -> tuple[NDArray[np.uint8], NDArray[np.bool_], NDArray[np.float32]]:  # fmt: skip
        hand = self.choose(frame, kp_world)
        uv, z = self.project(view, kp_world)
        return composite(image, depth_m, hand, uv, z, gain)
