"""``match_env``: variants drawn from the task env's own reset distribution."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.demo import Demo
from retarget.augment import AugmentOptions, make_variants
from retarget.augment.options import AugmentError
from tasks.mug_on_plate import MugOnPlate
from tasks.synthetic.demos import GroundTruth


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def test_match_env_variants_start_inside_the_env_reset_distribution(
    noisy_demos: dict[str, Demo],
) -> None:
    nominal = MugOnPlate.mug_nominal
    variants = make_variants(
        "mug_on_plate", noisy_demos["mug_on_plate"], AugmentOptions(variants=12, match_env=True)
    )
    offsets = np.array(
        [v.object_poses["mug"].position[:2] - nominal.position[:2] for v in variants]
    )
    turns = np.array(
        [_yaw(v.object_poses["mug"].quat_wxyz) - _yaw(nominal.quat_wxyz) for v in variants]
    )
    # MugOnPlate resets the mug within +-4 cm and +-30 degrees of its nominal pose
    assert np.all(np.abs(offsets) <= 0.04 + 1e-9) and np.all(np.abs(turns) <= np.pi / 6 + 1e-6)
    assert np.ptp(offsets[:, 0]) > 0.02  # they do spread over it
    assert {v.moved for v in variants} == {("mug",)}
    # the plate stays where the env has it; the demo moves with the mug
    assert all(v.object_poses["plate"] == MugOnPlate.plate_pose for v in variants)


def test_without_match_env_variants_leave_the_reset_distribution(
    noisy_demos: dict[str, Demo],
) -> None:
    variants = make_variants(
        "mug_on_plate", noisy_demos["mug_on_plate"], AugmentOptions(variants=12)
    )
    nominal = MugOnPlate.mug_nominal.position[:2]
    far = [np.abs(v.object_poses["mug"].position[:2] - nominal).max() > 0.04 for v in variants]
    assert sum(far) >= 6


def test_match_env_in_a_scene_spec_is_refused_naming_the_tasks(
    clean_demos: dict[str, tuple[Demo, GroundTruth]],
) -> None:
    from tasks.registry import make_task

    spec = make_task("mug_on_plate").scene()
    with pytest.raises(AugmentError, match=r"match_env .* scene spec.*mug_on_plate"):
        make_variants(spec, clean_demos["mug_on_plate"][0], AugmentOptions(match_env=True))
