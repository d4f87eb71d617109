"""The Panda's reachable shell, a documented rule of thumb shared by tasks and the solver.

A point is taken as reachable by the tool centre point when its distance from the shoulder
(joint 2, ``SHOULDER_M`` above the base) lies in ``REACH_MIN_M`` .. ``REACH_MAX_M``. The
outer radius leaves room for any wrist orientation (the arm's stretched reach is about
0.85 m); the inner keeps the hand off its own base.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose

SHOULDER_M = 0.333
REACH_MAX_M = 0.75
REACH_MIN_M = 0.22


def shoulder(T_world_base: Pose) -> NDArray[np.float64]:
    return T_world_base.transform_points(np.array([[0.0, 0.0, SHOULDER_M]]))[0]


def reach_offsets(points: NDArray[np.float64], T_world_base: Pose) -> NDArray[np.float64]:
    """Offsets ``(N, 3)`` that bring each of ``points (N, 3)`` into the reachable shell along
    the ray from the shoulder (zero for the points already in it)."""
    s = shoulder(T_world_base)
    d = points - s
    r = np.linalg.norm(d, axis=1, keepdims=True)
    target = np.clip(r, REACH_MIN_M, REACH_MAX_M)
    return np.asarray(d * (target / np.maximum(r, 1e-9)) - d)


def in_reach(points: NDArray[np.float64], T_world_base: Pose) -> NDArray[np.bool_]:
    r = np.linalg.norm(points - shoulder(T_world_base), axis=1)
    return np.asarray((r >= REACH_MIN_M) & (r <= REACH_MAX_M))
