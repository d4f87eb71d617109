"""Helpers the augmentation tests share (not in conftest.py: test folders share that name)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose


def relative(T_world_a: NDArray[np.float64], T_world_b: NDArray[np.float64]) -> NDArray:
    """``T_a_b`` (4x4) per row of two ``(N, 7)`` pose tracks."""
    return np.array(
        [
            (Pose.from_array(a).inverse() @ Pose.from_array(b)).as_matrix()
            for a, b in zip(T_world_a, T_world_b, strict=True)
        ]
    )
