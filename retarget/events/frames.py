"""Durations as frame counts at a demonstration's rate, so that every window of the event
extraction spans the same time at 15 fps as at 240 fps."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def frames(duration_s: float, fps: float) -> int:
    """The whole number of frames nearest ``duration_s``, at least 1."""
    return max(1, round(duration_s * fps))


def odd_frames(duration_s: float, fps: float) -> int:
    """``frames`` made odd (rounded up), for windows centred on a frame."""
    return frames(duration_s, fps) | 1


def demo_rate(t: NDArray[np.float64]) -> float:
    """Frames per second of time stamps ``t`` (median spacing); 30 for a single frame."""
    return float(1.0 / np.median(np.diff(t))) if len(t) > 1 else 30.0


def longest_run(mask: NDArray[np.bool_]) -> int:
    """Length of the longest run of True in ``mask``."""
    if not mask.any():
        return 0
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return int(np.max(edges[1::2] - edges[::2]))
