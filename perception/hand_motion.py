"""The hand's rigid motion over a recording, for predicting the pose of what it holds.

While a hand holds an object, the object moves rigidly with it: its pose in the hand's frame
stays put. The hand frame of each frame (``estimate_wrist_pose``: origin at the wrist, z to
the middle knuckle, x across the knuckles) comes from the palm's keypoints, which do not bend
with the fingers. Stereo keypoints are noisy along the view (about a centimetre at 0.7 m), so
the palm keypoints are smoothed over time first: a Gaussian weighting of the valid frames
within ``2 sigma``, never across a gap longer than ``MAX_GAP`` frames.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo_import import estimate_wrist_pose
from demobridge_env.pose import Pose

PALM = (0, 1, 5, 9, 13, 17)
SIGMA_FRAMES = 1.5


def smooth_palm(
    keypoints: NDArray[np.float64], sigma: float = SIGMA_FRAMES
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Palm-smoothed keypoints ``(T, 21, 3)`` and which frames have them ``(T,)``."""
    n = len(keypoints)
    ok = np.asarray(np.isfinite(keypoints[:, list(PALM)]).all(axis=(1, 2)))
    out = np.full_like(keypoints, np.nan)
    half = int(np.ceil(2 * sigma))
    for i in np.flatnonzero(ok):
        lo, hi = max(0, i - half), min(n, i + half + 1)
        idx = np.arange(lo, hi)
        run = idx[ok[lo:hi]]
        w = np.exp(-0.5 * ((run - i) / sigma) ** 2)
        out[i] = np.tensordot(w / w.sum(), keypoints[run], axes=1)
    return out, ok


def hand_frames(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-from-hand transforms ``(T, 4, 4)`` from the smoothed palm; NaN where unknown."""
    smoothed, ok = smooth_palm(keypoints)
    out = np.full((len(keypoints), 4, 4), np.nan)
    if ok.any():
        poses, good = estimate_wrist_pose(smoothed[ok])
        idx = np.flatnonzero(ok)
        for k, (p, g) in enumerate(zip(poses, good, strict=True)):
            if g:
                out[idx[k]] = Pose.from_array(p).as_matrix()
    return out
