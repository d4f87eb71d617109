"""Hand-skeleton consistency repair: a bone-length-constrained fit to noisy keypoints.

A stand-in for a MANO fit (whose weights are licensed): bone lengths are estimated once per
demonstration as medians over all frames; then, walking the MediaPipe kinematic tree from the
wrist outwards, each joint is placed at its median bone length from its (already repaired)
parent, along the observed direction. Joints whose observed bone length is implausible (off by
more than ``tolerance`` of the median, as when the object occludes them and their depth is
wrong) instead keep the direction of the parent bone, so they follow the finger.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# (parent, child) bones of the MediaPipe hand, ordered from the wrist outwards.
BONES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (0, 9), (9, 10), (10, 11), (11, 12),
    (0, 13), (13, 14), (14, 15), (15, 16),
    (0, 17), (17, 18), (18, 19), (19, 20),
)  # fmt: skip


def bone_lengths(keypoints: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(T, 20)`` length of every bone in every frame."""
    parents, children = np.array(BONES).T
    return np.linalg.norm(keypoints[:, children] - keypoints[:, parents], axis=-1)


def repair_skeleton(
    keypoints: NDArray[np.float64], tolerance: float = 0.3
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Keypoints ``(T, 21, 3)`` with every bone at its median length, and which joints were
    implausible ``(T, 21)`` (their direction was replaced)."""
    lengths = bone_lengths(keypoints)
    median = np.median(lengths, axis=0)  # (20,)
    out = keypoints.copy()
    replaced = np.zeros(keypoints.shape[:2], dtype=bool)
    parent_dir: dict[int, NDArray[np.float64] | None] = {0: None}
    for b, (parent, child) in enumerate(BONES):
        observed = keypoints[:, child] - out[:, parent]
        norm = np.linalg.norm(observed, axis=1)
        direction = observed / np.maximum(norm, 1e-9)[:, None]
        bad = np.abs(lengths[:, b] - median[b]) > tolerance * median[b]
        previous = parent_dir.get(parent)
        if previous is not None:
            direction[bad] = previous[bad]
            replaced[bad, child] = True
        out[:, child] = out[:, parent] + median[b] * direction
        parent_dir[child] = direction
    return out, replaced
