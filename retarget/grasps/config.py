"""``GraspConfig``: the grasp sampler's and ranker's settings (``configs/grasps.yaml``).

Its own module so that the sampler, the cache and the ranking all read it without importing
each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from demobridge_env.configfile import load_dataclass
from demobridge_env.paths import configs_dir
from demobridge_env.robot.panda_constants import GRIPPER_MAX_OPENING_M


@dataclass(frozen=True)
class GraspConfig:
    """Grasp sampling and ranking settings. ``load()`` reads ``configs/grasps.yaml``."""

    num_surface_samples: int = 250
    max_surface_samples: int = 2000
    num_approaches: int = 12
    friction_coefficient: float = 0.5
    min_width_m: float = 0.004
    finger_clearance_m: float = 0.004
    surface_nudge_m: float = 5e-4
    finger_spacing_m: float = 0.003
    hand_spacing_m: float = 0.006
    table_clearance_m: float = 0.003
    angle_weight_m_per_rad: float = 0.05
    closing_weight_m_per_rad: float = 0.01
    max_candidates: int = 64
    cache: bool = True

    def __post_init__(self) -> None:
        problems = []
        for name in ("num_surface_samples", "num_approaches", "max_candidates"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("friction_coefficient", "min_width_m", "surface_nudge_m",
                     "finger_spacing_m", "hand_spacing_m"):  # fmt: skip
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("finger_clearance_m", "table_clearance_m",
                     "angle_weight_m_per_rad", "closing_weight_m_per_rad"):  # fmt: skip
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.max_surface_samples < self.num_surface_samples:
            problems.append(
                f"max_surface_samples ({self.max_surface_samples}) must be >= "
                f"num_surface_samples ({self.num_surface_samples})"
            )
        if not self.min_width_m < self.max_width_m:
            problems.append(
                f"min_width_m ({self.min_width_m}) must be below GRIPPER_MAX_OPENING_M - "
                f"2 * finger_clearance_m ({self.max_width_m})"
            )
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def max_width_m(self) -> float:
        return GRIPPER_MAX_OPENING_M - 2.0 * self.finger_clearance_m

    @classmethod
    def load(cls, path: Path | None = None) -> GraspConfig:
        return load_dataclass(cls, path or configs_dir() / "grasps.yaml")
