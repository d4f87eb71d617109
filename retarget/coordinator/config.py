"""The coordinator's configuration (``configs/coordinator.yaml``): motions, checks, retries.

Lengths in metres, times in seconds, angles in radians unless the name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from demobridge_env.configfile import load_dataclass
from demobridge_env.paths import configs_dir


def _check_positive(owner: object, prefix: str) -> None:
    for name, value in vars(owner).items():
        if isinstance(value, int | float) and not isinstance(value, bool) and not value > 0:
            raise ValueError(f"{prefix}.{name} must be > 0, got {value}")


@dataclass(frozen=True)
class MotionConfig:
    """The straight moves around each planned route, and how long the gripper gets."""

    pregrasp_m: float = 0.08  # routes end this far back along the approach axis
    lift_m: float = 0.06  # straight lift after closing
    preplace_m: float = 0.05  # transport ends this far above the place pose
    place_drop_m: float = 0.004  # release with the object this far above its support
    retreat_m: float = 0.08  # straight retreat after opening
    close_s: float = 0.8  # gripper closing time
    open_s: float = 0.5
    settle_s: float = 0.3  # hold the last target after a move so the servos catch up
    straight_speed_mps: float = 0.1  # TCP speed of straight moves
    velocity_scale: float = 0.5  # executed plans keep within these fractions of the limits
    acceleration_scale: float = 0.5
    # Take a hold with the gripper half a turn about its approach from the hand's way when the
    # arm reaches it with clearly less joint travel (retarget.coordinator.wrist).
    wrist_turns: bool = True

    def __post_init__(self) -> None:
        _check_positive(self, "motion")
        for name in ("velocity_scale", "acceleration_scale"):
            if getattr(self, name) > 1:
                raise ValueError(f"motion.{name} must be in (0, 1], got {getattr(self, name)}")


@dataclass(frozen=True)
class CheckConfig:
    """Tolerances of the checks that commit a phase."""

    reach_position_m: float = 0.012  # TCP vs the grasp pose after the approach
    disturb_m: float = 0.015  # the grasp object may be nudged this much by the approach
    neighbour_moved_m: float = 0.02  # other objects must stay within this of where they were
    lift_ratio: float = 0.6  # the object must rise by this fraction of the lift
    follow_position_m: float = 0.06  # demonstrated object path vs the executed one
    follow_tilt_rad: float = 0.35  # demonstrated peak tilt vs the executed one (pouring)
    preplace_position_m: float = 0.025  # object vs its pre-place pose at the end of transport
    success_wait_s: float = 2.0  # after the retreat, wait this long for the task's success

    def __post_init__(self) -> None:
        _check_positive(self, "checks")
        if self.lift_ratio >= 1:
            raise ValueError(f"checks.lift_ratio must be in (0, 1), got {self.lift_ratio}")


@dataclass(frozen=True)
class RetryConfig:
    """Bounds on the search: candidates first, then routes, then looser tracking."""

    grasp_candidates: int = 10  # ranked grasp candidates tried
    goal_only_candidates: int = 2  # best candidates retried without the demonstrated path
    pause_raise_m: tuple[float, ...] = (0.03, 0.06)  # a demonstrated pause (a pour), raised
    pause_untilt_deg: tuple[float, ...] = (15.0,)  # ... or tilted less about its top
    place_yaw_offsets_deg: tuple[float, ...] = (30.0, -30.0, 60.0, -60.0, 90.0, -90.0)
    max_attempts: int = 60  # every planned-and-executed attempt counts

    def __post_init__(self) -> None:
        for name in ("grasp_candidates", "max_attempts"):
            if getattr(self, name) < 1:
                raise ValueError(f"retries.{name} must be >= 1, got {getattr(self, name)}")
        if self.goal_only_candidates < 0:
            raise ValueError(
                f"retries.goal_only_candidates must be >= 0, got {self.goal_only_candidates}"
            )
        object.__setattr__(self, "pause_raise_m", tuple(self.pause_raise_m))
        object.__setattr__(self, "pause_untilt_deg", tuple(self.pause_untilt_deg))
        object.__setattr__(self, "place_yaw_offsets_deg", tuple(self.place_yaw_offsets_deg))


@dataclass(frozen=True)
class CoordinatorConfig:
    motion: MotionConfig = field(default_factory=MotionConfig)
    checks: CheckConfig = field(default_factory=CheckConfig)
    retries: RetryConfig = field(default_factory=RetryConfig)

    @classmethod
    def load(cls, path: Path | None = None) -> CoordinatorConfig:
        return load_dataclass(cls, path or configs_dir() / "coordinator.yaml")
