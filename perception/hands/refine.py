"""The hand's 3D keypoints made steady: depth fused, filtered over time, bones of fixed length.

Triangulating a landmark from two views at 0.7 m with a 6 cm baseline puts it a couple of
centimetres off along the view ray for one pixel of detector noise; the stereo depth map is
far steadier on the hand's skin (block matching averages many pixels). So, in order:

1. **Depth fusion.** Where the left view has the landmark, the depth map's median under it,
   plus the finger's radius (the joint lies inside the finger, behind its visible skin),
   replaces the triangulated depth when the two agree within ``FUSE_M``. They disagree where
   something else is in front of the joint (the object, another finger) or where the pixel
   falls off the finger; the triangulated point stays there.
2. **Confidence** per landmark: 1.0 fused, 0.6 triangulated only, 0.4 from one view's depth,
   0 missing.
3. **Temporal filter.** Each joint is a confidence-weighted Gaussian average over nearby
   frames (``SIGMA_FRAMES``); a joint missing for at most ``MAX_GAP`` frames in a row is
   filled from its neighbours (confidence 0.2), a longer gap stays missing.
4. **Bones of one length.** Each person's bone lengths are the median over the recording;
   a few rounds of projection move both ends of every bone (the wrist barely) until it has
   its length, so a noisy fingertip cannot stretch a finger.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from perception.hands.depth_lookup import depth_at_pixels
from perception.hands.interface import PARENTS
from perception.hands.triangulation import RectifiedPair

# The radius of the finger (or palm) around each joint: the skin is this much nearer.
JOINT_RADIUS_M = np.array(
    [
        0.015,
        0.013,
        0.011,
        0.010,
        0.009,
        0.011,
        0.0095,
        0.0085,
        0.008,
        0.011,
        0.0095,
        0.0085,
        0.008,
        0.011,
        0.009,
        0.008,
        0.0075,
        0.010,
        0.0085,
        0.0075,
        0.007,
    ]
)
FUSE_M = 0.05
SIGMA_FRAMES = 1.5
MAX_GAP = 5
BONE_ROUNDS = 6
CONF_FUSED, CONF_STEREO, CONF_DEPTH, CONF_FILLED = 1.0, 0.6, 0.4, 0.2


def fuse_depth(
    pair: RectifiedPair,
    points: NDArray[np.float64],
    stereo: NDArray[np.bool_],
    uv_left: NDArray[np.float64],
    depth_at: Callable[[int], NDArray[np.float64]] | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points ``(T, 21, 3)`` with the depth map fused in, and their confidence ``(T, 21)``.
    ``stereo (T, 21)`` marks the triangulated joints (the rest came from one view's depth)."""
    known = np.isfinite(points).all(axis=-1)
    conf = np.where(known, np.where(stereo, CONF_STEREO, CONF_DEPTH), 0.0)
    out = points.copy()
    if depth_at is None:
        return out, conf
    for t in np.flatnonzero((stereo & np.isfinite(uv_left).all(-1)).any(axis=1)):
        z = depth_at_pixels(np.asarray(depth_at(int(t)), np.float64), uv_left[t], 1)
        z = z + JOINT_RADIUS_M
        use = stereo[t] & np.isfinite(z) & (np.abs(z - points[t, :, 2]) < FUSE_M)
        if use.any():
            out[t, use] = pair.backproject(uv_left[t, use], z[use])
            conf[t, use] = CONF_FUSED
    return out, conf


def smooth(
    points: NDArray[np.float64], conf: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The temporal filter (step 3): points and confidence ``(T, 21[, 3])``."""
    n = len(points)
    half = max(int(np.ceil(2 * SIGMA_FRAMES)), MAX_GAP)
    have = conf > 0
    out = np.full_like(points, np.nan)
    out_conf = np.zeros_like(conf)
    filled = np.nan_to_num(points)
    for t in range(n):
        lo, hi = max(0, t - half), min(n, t + half + 1)
        offsets = np.arange(lo, hi) - t
        w = conf[lo:hi] * np.exp(-0.5 * (offsets / SIGMA_FRAMES) ** 2)[:, None]  # (k, 21)
        w = np.where(have[lo:hi], w, 0.0)
        before = (have[lo:hi] & (offsets[:, None] <= 0)).any(axis=0)
        after = (have[lo:hi] & (offsets[:, None] >= 0)).any(axis=0)
        nearest = np.where(have[lo:hi], np.abs(offsets)[:, None], half + 1).min(axis=0)
        ok = (w.sum(axis=0) > 1e-6) & before & after & (nearest <= MAX_GAP)
        total = np.maximum(w.sum(axis=0), 1e-12)
        mean = np.einsum("kj,kjc->jc", w, filled[lo:hi]) / total[:, None]
        out[t, ok] = mean[ok]
        out_conf[t] = np.where(have[t], conf[t], np.where(ok, CONF_FILLED, 0.0))
    return out, out_conf


def bone_lengths(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-person bone lengths ``(21,)`` (index: the child joint; 0 for the wrist)."""
    d = np.linalg.norm(points[:, 1:] - points[:, PARENTS[1:]], axis=-1)
    with np.errstate(all="ignore"):
        med = np.nanmedian(np.where(np.isfinite(d), d, np.nan), axis=0)
    return np.concatenate([[0.0], np.nan_to_num(med)])


def fix_bones(
    points: NDArray[np.float64], lengths: NDArray[np.float64], conf: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Step 4 on every frame with all joints: both ends of a bone move, each in inverse
    proportion to its confidence (the wrist as if it were four times as sure)."""
    out = points.copy()
    ok = np.isfinite(out).all(axis=(1, 2))
    p = out[ok]
    w = np.maximum(conf[ok], 0.05)
    w[:, 0] *= 4.0
    for _ in range(BONE_ROUNDS):
        for child in range(1, 21):
            parent = PARENTS[child]
            d = p[:, child] - p[:, parent]
            length = np.maximum(np.linalg.norm(d, axis=-1), 1e-9)
            excess = (length - lengths[child])[:, None] * d / length[:, None]
            share = w[:, parent] / (w[:, parent] + w[:, child])
            p[:, child] -= share[:, None] * excess
            p[:, parent] += (1.0 - share)[:, None] * excess
    out[ok] = p
    return out


def refine_hand(
    pair: RectifiedPair,
    points: NDArray[np.float64],
    stereo: NDArray[np.bool_],
    uv_left: NDArray[np.float64],
    depth_at: Callable[[int], NDArray[np.float64]] | None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Steps 1-4: keypoints ``(T, 21, 3)``, frame validity ``(T,)`` (all 21 joints known)
    and per-landmark confidence ``(T, 21)``."""
    fused, conf = fuse_depth(pair, points, stereo, uv_left, depth_at)
    smoothed, conf = smooth(fused, conf)
    valid = np.asarray(np.isfinite(smoothed).all(axis=(1, 2)))
    if valid.any():
        smoothed = fix_bones(smoothed, bone_lengths(smoothed[valid]), conf)
    smoothed[~valid] = np.nan
    conf[~valid] = 0.0
    return smoothed, valid, conf
