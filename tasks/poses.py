"""Robust poses read off a noisy object track, shared by the demo-goal task and the solver.

A tracker's poses jitter and now and then flip about a symmetry axis, so every pose taken
from a track is a robust estimate over a few frames: the median position and the medoid
orientation (the frame rotation closest to all others). Objects that rest on a surface are
snapped upright. ``find_dwell`` finds the longest pause of a held object (a pour).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_closing, uniform_filter1d

from demobridge_env.pose import Pose
from tasks.common import yaw_pose

DWELL_MPS = 0.03  # a held object slower than this ...
DWELL_RADPS = 0.5  # ... and turning slower than this ...
DWELL_SMOOTH_S = 0.3  # (speeds read off a moving average this long) ...
DWELL_MIN_S = 0.4  # ... for this long, away from both ends of the hold, is a dwell (a pour)
DWELL_GAP_S = 0.1  # slow runs this close together count as one pause
UPRIGHT_SNAP_RAD = np.deg2rad(20.0)  # resting poses tilted less than this are made upright
MAX_MEDOID_ROWS = 64  # the medoid is taken over at most this many evenly spaced rows


def quat_angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation angle between unit quaternions (broadcasting over leading axes)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def robust_pose(poses: NDArray[np.float64]) -> Pose:
    """Median position and medoid orientation of ``(N, 7)`` pose rows (bounded cost)."""
    step = max(1, len(poses) // MAX_MEDOID_ROWS)
    quats = poses[::step, 3:]
    spread = quat_angle(quats[:, None, :], quats[None, :, :]).sum(axis=1)
    return Pose(np.median(poses[:, :3], axis=0), quats[int(np.argmin(spread))])


def tilt_rad(pose: Pose) -> float:
    """Angle between the pose's z axis and the world's vertical."""
    return float(np.arccos(np.clip(pose.rotation_matrix()[2, 2], -1.0, 1.0)))


def tilts_rad(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """``tilt_rad`` of every ``(N, 7)`` pose row."""
    w, x, y = poses[:, 3], poses[:, 4], poses[:, 5]
    z = poses[:, 6]
    r22 = 1.0 - 2.0 * (x * x + y * y) / np.maximum(w * w + x * x + y * y + z * z, 1e-12)
    return np.asarray(np.arccos(np.clip(r22, -1.0, 1.0)))


def upright(pose: Pose) -> Pose:
    """The same position and heading with the object's z axis vertical."""
    R = pose.rotation_matrix()
    if abs(R[2, 0]) < 0.9:  # the x axis is far from vertical: its heading is the yaw
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:
        yaw = float(np.arctan2(R[1, 1], R[0, 1])) - np.pi / 2
    x, y, z = pose.position
    return yaw_pose(float(x), float(y), float(z), yaw)


def resting_pose(poses: NDArray[np.float64]) -> Pose:
    """``robust_pose``, made upright when it is nearly so."""
    pose = robust_pose(poses)
    return upright(pose) if tilt_rad(pose) < UPRIGHT_SNAP_RAD else pose


def find_dwell(path: NDArray[np.float64], fps: float) -> tuple[int, int] | None:
    """The longest pause of a held object ``path (N, 7)`` in its middle 80%, or None.

    Speeds are read off a moving average over ``DWELL_SMOOTH_S``, and turning off the
    object's z axis, which a tracker's symmetric flips about that axis leave alone.
    """
    n = len(path)
    window = max(3, round(DWELL_SMOOTH_S * fps))
    if n < 2 * window:
        return None
    position = uniform_filter1d(path[:, :3], window, axis=0, mode="nearest")
    w, x, y, z = (path[:, i] for i in range(3, 7))
    z_axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    z_axis = uniform_filter1d(z_axis, window, axis=0, mode="nearest")
    z_axis /= np.maximum(np.linalg.norm(z_axis, axis=1, keepdims=True), 1e-12)
    speed = np.linalg.norm(np.gradient(position, axis=0), axis=1) * fps
    turn = np.linalg.norm(np.gradient(z_axis, axis=0), axis=1) * fps
    slow = (speed < DWELL_MPS) & (turn < DWELL_RADPS)
    gap = round(DWELL_GAP_S * fps)  # a tracker's brief orientation noise does not end a pause
    if gap >= 1:
        slow = binary_closing(np.pad(slow, gap), structure=np.ones(2 * gap + 1))[gap:-gap]
    edge = int(0.1 * n)
    slow[:edge] = False
    slow[n - edge :] = False
    padded = np.concatenate([[False], slow, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    best: tuple[int, int] | None = None
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if (b - a) / fps >= DWELL_MIN_S and (best is None or b - a >= best[1] - best[0] + 1):
            best = (int(a), int(b) - 1)
    return best
