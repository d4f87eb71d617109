"""Scores of a perceived demo against a rendered recording's ground truth, in the left
camera's frame (so an error in the fitted table frame does not hide or add error)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

KNUCKLES = (0, 1, 5, 9, 13, 17)  # the wrist, the thumb's base and the four knuckles
TIPS = (4, 8, 12, 16, 20)
NEAR_HAND_M = 0.05


def _moved(vertices: NDArray, T: NDArray) -> NDArray:
    return np.asarray(vertices @ T[:3, :3].T + T[:3, 3])


def add_mm(vertices: NDArray, T_est: NDArray, T_true: NDArray) -> NDArray[np.float64]:
    """ADD (mm) per frame: the mean distance of the mesh's vertices between two poses."""
    return np.array(
        [
            1e3 * np.linalg.norm(_moved(vertices, a) - _moved(vertices, b), axis=1).mean()
            for a, b in zip(T_est, T_true, strict=True)
        ]
    )


def adds_mm(vertices: NDArray, T_est: NDArray, T_true: NDArray) -> NDArray[np.float64]:
    """ADD-S (mm) per frame: the mean distance of each estimated vertex to the nearest true
    one (a symmetry's turns cost nothing)."""
    out = []
    for a, b in zip(T_est, T_true, strict=True):
        d, _ = cKDTree(_moved(vertices, b)).query(_moved(vertices, a))
        out.append(1e3 * d.mean())
    return np.asarray(out)


def hand_distance_m(vertices: NDArray, T_true: NDArray, keypoints: NDArray) -> NDArray:
    """Per frame, the distance (m) from the nearest true hand keypoint to the object."""
    out = np.full(len(T_true), np.inf)
    for i, (T, kp) in enumerate(zip(T_true, keypoints, strict=True)):
        ok = np.isfinite(kp).all(axis=1)
        if ok.any():
            d, _ = cKDTree(_moved(vertices, T)).query(kp[ok])
            out[i] = d.min()
    return out


def longest_run(mask: NDArray[np.bool_]) -> int:
    """The longest run of True in ``mask``."""
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def _stats(values: NDArray) -> dict[str, float | None]:
    if not len(values):
        return {"median": None, "p90": None}
    return {
        "median": round(float(np.median(values)), 1),
        "p90": round(float(np.percentile(values, 90)), 1),
    }


def object_scores(
    vertices: NDArray,
    T_est: NDArray,
    T_true: NDArray,
    valid: NDArray[np.bool_],
    hand_true: NDArray,
    cover: NDArray,
    fps: float,
) -> dict[str, Any]:
    """ADD and ADD-S over the valid frames, split by whether the hand is within 5 cm, and the
    validity and lost spans over the frames where the object is in the truth."""
    add, adds = add_mm(vertices, T_est, T_true), adds_mm(vertices, T_est, T_true)
    near = hand_distance_m(vertices, T_true, hand_true) < NEAR_HAND_M
    held = valid & near
    free = valid & ~near
    return {
        "add_near_hand_mm": _stats(add[held]),
        "adds_near_hand_mm": _stats(adds[held]),
        "add_free_mm": _stats(add[free]),
        "adds_free_mm": _stats(adds[free]),
        "valid_rate": round(float(valid.mean()), 3),
        "valid_rate_near_hand": round(float(valid[near].mean()), 3) if near.any() else None,
        "longest_lost_s": round(longest_run(~valid) / fps, 2),
        "frames_near_hand": int(near.sum()),
        "hand_cover_median": round(float(np.median(cover[near])), 2) if near.any() else 0.0,
        "hand_cover_max": round(float(cover.max()), 2),
    }


def hand_scores(
    kp_est: NDArray, valid_est: NDArray[np.bool_], kp_true: NDArray, visible: NDArray[np.bool_]
) -> dict[str, Any]:
    """The hand's valid rate over the frames it is in view, and the 3D keypoint errors (mm)
    over the frames it is valid, for the wrist and knuckles and for the fingertips."""
    both = valid_est & visible
    err = 1e3 * np.linalg.norm(kp_est - kp_true, axis=-1)  # (T, 21)

    def med(joints: tuple[int, ...]) -> float | None:
        if not both.any():
            return None
        return round(float(np.median(err[both][:, list(joints)])), 1)

    return {
        "valid_rate": round(float(valid_est[visible].mean()), 3) if visible.any() else 0.0,
        "knuckles_median_mm": med(KNUCKLES),
        "tips_median_mm": med(TIPS),
        "all_median_mm": med(tuple(range(21))),
    }
