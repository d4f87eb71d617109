"""Noise filtering of demonstration tracks: fill gaps, remove spikes, smooth.

Gaps (frames whose mask is False) are filled by linear interpolation in time (quaternions by
normalised linear interpolation in one hemisphere). Spikes are samples farther than
``spike_m`` from a running median and are replaced by it. A Savitzky-Golay filter then
smooths every coordinate. Both windows are times: at high frame rates the running median
takes at most ``MEDIAN_TAPS`` samples spread evenly over its window (a spike a few frames
long is still outvoted, and the cost stays that of a short window).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter
from scipy.signal import savgol_filter

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.frames import demo_rate, odd_frames

MEDIAN_TAPS = 7


@dataclass(frozen=True)
class FilterConfig:
    median_s: float = 7 / 30  # running-median window for spike detection
    spike_m: float = 0.03  # a sample this far from the running median is a spike
    savgol_s: float = 9 / 30  # Savitzky-Golay window
    savgol_order: int = 2

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be > 0, got {getattr(self, name)}"
            for name in ("median_s", "spike_m", "savgol_s")
            if not getattr(self, name) > 0
        ]
        if self.savgol_order < 0:
            problems.append(f"savgol_order must be >= 0, got {self.savgol_order}")
        if problems:
            raise ValueError("; ".join(problems))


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
    median (per point, Euclidean) over ``window`` frames (odd) with that median; the median
    takes ``MEDIAN_TAPS`` evenly spaced samples of a longer window."""
    taps = min(window, MEDIAN_TAPS)
    stride = max(1, round((window - 1) / (taps - 1))) if taps > 1 else 1
    footprint = np.zeros(((taps - 1) * stride + 1,) + (1,) * (x.ndim - 1), dtype=bool)
    footprint[::stride] = True
    med = median_filter(x, footprint=footprint, mode="mirror")  # a spike at an end is outvoted
    spike = np.linalg.norm(x - med, axis=-1) > threshold_m
    out = x.copy()
    out[spike] = med[spike]
    return out


def smooth(x: NDArray, config: FilterConfig, fps: float = 30.0) -> NDArray[np.float64]:
    window = min(odd_frames(config.savgol_s, fps), len(x) - (1 - len(x) % 2))
    if window <= config.savgol_order:
        return x.astype(np.float64)
    return savgol_filter(x, window, config.savgol_order, axis=0, mode="interp")


def _quaternions(
    t: NDArray, q: NDArray, valid: NDArray[np.bool_], cfg: FilterConfig, fps: float
) -> NDArray:
    q = q.copy()
    ref = q[np.flatnonzero(valid)[0]]
    q[np.sum(q * ref, axis=1) < 0] *= -1  # one hemisphere (valid for moderate rotations)
    # Then each frame into its predecessor's hemisphere: flip it where the number of sign
    # changes since the last untracked (NaN) neighbour is odd.
    dots = np.sum(q[1:] * q[:-1], axis=1)
    changes = np.cumsum(np.concatenate([[False], dots < 0]))
    fresh = np.concatenate([[True], np.isnan(dots)])  # no tracked predecessor to follow
    start = np.maximum.accumulate(np.where(fresh, np.arange(len(q)), 0))
    q[(changes - changes[start]) % 2 == 1] *= -1
    q = smooth(fill_gaps(t, q, valid), cfg, fps)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _pose_track(
    t: NDArray, pose: NDArray, valid: NDArray[np.bool_], cfg: FilterConfig, fps: float
) -> NDArray:
    pos = fill_gaps(t, pose[:, :3], valid)
    pos = smooth(remove_spikes(pos, odd_frames(cfg.median_s, fps), cfg.spike_m), cfg, fps)
    return np.concatenate([pos, _quaternions(t, pose[:, 3:], valid, cfg, fps)], axis=1)


def filter_demo(demo: Demo, config: FilterConfig | None = None) -> Demo:
    """A cleaned copy of ``demo``: every frame filled and smoothed, every mask True."""
    cfg = config or FilterConfig()
    t = demo.t
    fps = demo_rate(t)
    keypoints = fill_gaps(t, demo.hand_keypoints, demo.hand_valid)
    keypoints = remove_spikes(keypoints, odd_frames(cfg.median_s, fps), cfg.spike_m)
    keypoints = smooth(keypoints, cfg, fps)
    wrist = _pose_track(t, demo.wrist_pose, demo.hand_valid, cfg, fps)
    objects = {
        name: _pose_track(t, pose, demo.object_valid[name], cfg, fps)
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
