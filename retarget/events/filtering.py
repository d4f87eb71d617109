"""Noise filtering of demonstration tracks: fill gaps, remove spikes, smooth.

Gaps (frames whose mask is False) are filled by linear interpolation in time (quaternions by
normalised linear interpolation in one hemisphere). Spikes are samples farther than
``spike_m`` from a running median and are replaced by it. A Savitzky-Golay filter then
smooths every coordinate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter
from scipy.signal import savgol_filter

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError


@dataclass(frozen=True)
class FilterConfig:
    median_frames: int = 7  # running-median window for spike detection (odd)
    spike_m: float = 0.03  # a sample this far from the running median is a spike
    savgol_frames: int = 9  # Savitzky-Golay window (odd)
    savgol_order: int = 2

    def __post_init__(self) -> None:
        for name in ("median_frames", "savgol_frames"):
            value = getattr(self, name)
            if value < 3 or value % 2 == 0:
                raise ValueError(f"{name} must be an odd number >= 3, got {value}")
        if not 0 <= self.savgol_order < self.savgol_frames:
            raise ValueError(
                f"savgol_order must be in [0, {self.savgol_frames - 1}], got {self.savgol_order}"
            )


def fill_gaps(t: NDArray, x: NDArray, valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Interpolate ``x (T, ...)`` over frames where ``valid`` is False (ends held)."""
    if not valid.any():
        raise DemoBridgeError("cannot fill gaps in a track with no valid frame")
    flat = x.reshape(len(t), -1).astype(np.float64)
    out = np.empty_like(flat)
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(t, t[valid], flat[valid, j])
    return out.reshape(x.shape)


def remove_spikes(x: NDArray, window: int, threshold_m: float) -> NDArray[np.float64]:
    """Replace samples of ``x (T, ..., 3)`` farther than ``threshold_m`` from the running
    median (per point, Euclidean) with that median."""
    size = (window,) + (1,) * (x.ndim - 1)
    med = median_filter(x, size=size, mode="mirror")  # a spike at an end is still outvoted
    spike = np.linalg.norm(x - med, axis=-1) > threshold_m
    out = x.copy()
    out[spike] = med[spike]
    return out


def smooth(x: NDArray, config: FilterConfig) -> NDArray[np.float64]:
    window = min(config.savgol_frames, len(x) - (1 - len(x) % 2))
    if window <= config.savgol_order:
        return x.astype(np.float64)
    return savgol_filter(x, window, config.savgol_order, axis=0, mode="interp")


def _quaternions(t: NDArray, q: NDArray, valid: NDArray[np.bool_], cfg: FilterConfig) -> NDArray:
    q = q.copy()
    ref = q[np.flatnonzero(valid)[0]]
    q[np.sum(q * ref, axis=1) < 0] *= -1  # one hemisphere (valid for moderate rotations)
    for i in range(1, len(q)):
        if q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    q = smooth(fill_gaps(t, q, valid), cfg)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _pose_track(t: NDArray, pose: NDArray, valid: NDArray[np.bool_], cfg: FilterConfig) -> NDArray:
    pos = fill_gaps(t, pose[:, :3], valid)
    pos = smooth(remove_spikes(pos, cfg.median_frames, cfg.spike_m), cfg)
    return np.concatenate([pos, _quaternions(t, pose[:, 3:], valid, cfg)], axis=1)


def filter_demo(demo: Demo, config: FilterConfig | None = None) -> Demo:
    """A cleaned copy of ``demo``: every frame filled and smoothed, every mask True."""
    cfg = config or FilterConfig()
    t = demo.t
    keypoints = fill_gaps(t, demo.hand_keypoints, demo.hand_valid)
    keypoints = smooth(remove_spikes(keypoints, cfg.median_frames, cfg.spike_m), cfg)
    wrist = _pose_track(t, demo.wrist_pose, demo.hand_valid, cfg)
    objects = {
        name: _pose_track(t, pose, demo.object_valid[name], cfg)
        for name, pose in demo.object_poses.items()
    }
    ones = np.ones(len(t), dtype=bool)
    return replace(
        demo,
        hand_keypoints=keypoints,
        wrist_pose=wrist,
        object_poses=objects,
        hand_valid=ones,
        object_valid={name: ones.copy() for name in objects},
    )
