"""Demonstrated paths bent to start and end where the robot actually is and must go.

A path of poses keeps its shape: its positions get a correction that blends linearly (in
arc length) from the start offset to the end offset, and its rotations a world-frame
correction that slerps from the start's to the end's.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose


def arc_parameter(positions: NDArray[np.float64]) -> NDArray[np.float64]:
    seg = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    out = s / s[-1] if s[-1] > 1e-9 else np.linspace(0.0, 1.0, len(positions))
    return np.asarray(out, dtype=np.float64)


def warp_path(path: NDArray[np.float64], start: Pose, end: Pose) -> NDArray[np.float64]:
    """``path (N, 7)`` bent so that its first pose is ``start`` and its last is ``end``."""
    first, last = Pose.from_array(path[0]), Pose.from_array(path[-1])
    s = arc_parameter(path[:, :3])
    d_start = start.position - first.position
    d_end = end.position - last.position
    out = np.empty_like(path)
    out[:, :3] = path[:, :3] + (1 - s)[:, None] * d_start + s[:, None] * d_end
    c_start = Pose(quat_wxyz=start.quat_wxyz) @ Pose(quat_wxyz=first.quat_wxyz).inverse()
    c_end = Pose(quat_wxyz=end.quat_wxyz) @ Pose(quat_wxyz=last.quat_wxyz).inverse()
    for i, si in enumerate(s):
        correction = c_start.interpolate(c_end, float(si))
        out[i, 3:] = (correction @ Pose(quat_wxyz=path[i, 3:])).quat_wxyz
    return out


def compose_path(path: NDArray[np.float64], T_right: Pose) -> NDArray[np.float64]:
    """Every pose of ``path (N, 7)`` composed on the right with ``T_right``."""
    return np.array([(Pose.from_array(p) @ T_right).as_array() for p in path])


def thin(path: NDArray[np.float64], max_points: int = 64) -> NDArray[np.float64]:
    """At most ``max_points`` rows, evenly spaced, first and last kept."""
    if len(path) <= max_points:
        return path
    idx = np.unique(np.linspace(0, len(path) - 1, max_points).round().astype(int))
    return path[idx]
