"""Demonstrations the augmentation tests share: each task's clean and noisy synthetic demo."""

from __future__ import annotations

import pytest

from demobridge_env.demo import Demo
from tasks.synthetic.demos import GroundTruth, noisy_synthetic_demo, synthetic_demo


@pytest.fixture(scope="session")
def clean_demos() -> dict[str, tuple[Demo, GroundTruth]]:
    """Noise-free demos (a held object's pose relative to the hand is constant) and their
    ground truth."""
    return {t: synthetic_demo(t, 3) for t in ("mug_on_plate", "cup_stack", "pour_milk")}


@pytest.fixture(scope="session")
def noisy_demos() -> dict[str, Demo]:
    return {t: noisy_synthetic_demo(t, 1)[0] for t in ("mug_on_plate", "cup_stack", "pour_milk")}
