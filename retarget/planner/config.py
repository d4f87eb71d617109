"""The motion planner's configuration: frozen dataclasses checked on construction.

``PlannerConfig.load()`` reads ``configs/planner.yaml``; unknown keys are errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from demobridge_env.configfile import load_dataclass
from demobridge_env.paths import configs_dir


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")


@dataclass(frozen=True)
class Weights:
    track_position: float = 20.0
    track_orientation: float = 2.0
    terminal_position: float = 5000.0
    terminal_orientation: float = 200.0
    velocity: float = 1.0
    acceleration: float = 10.0
    posture: float = 1e-3
    slack: float = 1000.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if value < 0:
                raise ValueError(f"weights.{name} must be >= 0, got {value}")
        _positive("weights.slack", self.slack)


@dataclass(frozen=True)
class SqpConfig:
    max_iterations: int = 40
    trust_region_rad: float = 0.3
    min_trust_region_rad: float = 0.002
    step_tolerance_rad: float = 5e-4
    cost_tolerance: float = 1e-4
    # Without a reference there is only smoothness to gain: stop at a coarser relative gain.
    goal_only_cost_tolerance: float = 1e-2
    violation_tolerance_m: float = 5e-4

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError(f"sqp.max_iterations must be >= 1, got {self.max_iterations}")
        for name in ("trust_region_rad", "min_trust_region_rad", "step_tolerance_rad"):
            _positive(f"sqp.{name}", getattr(self, name))


@dataclass(frozen=True)
class SeatIkConfig:
    random_seeds: int = 6
    max_iterations: int = 60
    position_tolerance_m: float = 1e-3
    orientation_tolerance_rad: float = 1e-2

    def __post_init__(self) -> None:
        if self.random_seeds < 0:
            raise ValueError(f"seat_ik.random_seeds must be >= 0, got {self.random_seeds}")
        if self.max_iterations < 1:
            raise ValueError(f"seat_ik.max_iterations must be >= 1, got {self.max_iterations}")


@dataclass(frozen=True)
class RouteConfig:
    max_checks: int = 200_000  # configuration checks per RRT-Connect call (deterministic)
    time_budget_s: float = 10.0  # outer wall-clock cap only
    validity_margin_m: float = 0.005
    motion_resolution_m: float = 0.002
    simplify: bool = True

    def __post_init__(self) -> None:
        _positive("route.time_budget_s", self.time_budget_s)
        if self.max_checks < 1:
            raise ValueError(f"route.max_checks must be >= 1, got {self.max_checks}")
        _positive("route.motion_resolution_m", self.motion_resolution_m)


@dataclass(frozen=True)
class TimingConfig:
    velocity_scale: float = 0.6
    acceleration_scale: float = 0.6

    def __post_init__(self) -> None:
        for name in ("velocity_scale", "acceleration_scale"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise ValueError(f"timing.{name} must be in (0, 1], got {value}")


@dataclass(frozen=True)
class PlannerConfig:
    knots: int = 64
    taper_knots: int = 12
    clearance_m: float = 0.01
    grasp_clearance_m: float = 0.002
    table_standoff_m: float = 0.01
    self_clearance_m: float = 0.0
    active_pairs_per_knot: int = 24
    activation_margin_m: float = 0.05
    weights: Weights = field(default_factory=Weights)
    sqp: SqpConfig = field(default_factory=SqpConfig)
    seat_ik: SeatIkConfig = field(default_factory=SeatIkConfig)
    route: RouteConfig = field(default_factory=RouteConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)

    def __post_init__(self) -> None:
        if self.knots < 3:
            raise ValueError(f"knots must be >= 3, got {self.knots}")
        if not 1 <= self.taper_knots <= self.knots:
            raise ValueError(f"taper_knots must be in [1, {self.knots}], got {self.taper_knots}")
        if self.clearance_m < 0:
            raise ValueError(f"clearance_m must be >= 0, got {self.clearance_m}")
        if self.grasp_clearance_m > self.clearance_m:
            raise ValueError(
                f"grasp_clearance_m ({self.grasp_clearance_m}) must not exceed "
                f"clearance_m ({self.clearance_m})"
            )
        if self.active_pairs_per_knot < 1:
            raise ValueError(
                f"active_pairs_per_knot must be >= 1, got {self.active_pairs_per_knot}"
            )
        _positive("activation_margin_m", self.activation_margin_m)

    @classmethod
    def load(cls, path: Path | None = None) -> PlannerConfig:
        return load_dataclass(cls, path or configs_dir() / "planner.yaml")
