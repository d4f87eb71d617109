"""Demonstrations the augmentation tests share: each task's clean and noisy synthetic demo."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.pose import Pose
from tasks.synthetic.demos import GroundTruth, noisy_synthetic_demo, synthetic_demo


@pytest.fixture(scope="session")
def clean_demos() -> dict[str, tuple[Demo, GroundTruth]]:
    """Noise-free demos (a held object's pose relative to the hand is constant) and their
    ground truth."""
    return {t: synthetic_demo(t, 3) for t in ("mug_on_plate", "cup_stack", "pour_milk")}


@pytest.fixture(scope="session")
def noisy_demos() -> dict[str, Demo]:
    return {t: noisy_synthetic_demo(t, 1)[0] for t in ("mug_on_plate", "cup_stack", "pour_milk")}


def relative(T_world_a: NDArray[np.float64], T_world_b: NDArray[np.float64]) -> NDArray:
    """``T_a_b`` (4x4) per row of two ``(N, 7)`` pose tracks."""
    return np.array(
        [
            (Pose.from_array(a).inverse() @ Pose.from_array(b)).as_matrix()
            for a, b in zip(T_world_a, T_world_b, strict=True)
        ]
    )
