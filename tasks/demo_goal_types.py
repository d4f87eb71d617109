"""The demo-goal task's value types: its tolerances and the goal read off each object.

Shared by ``demo_goal`` (which reads the goals) and ``goal_geometry`` (which describes them),
so neither imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demobridge_env.pose import Pose


@dataclass(frozen=True)
class DemoGoalTolerances:
    position_m: float = 0.03
    up_axis_rad: float = np.deg2rad(15.0)
    yaw_rad: float = np.deg2rad(30.0)  # heading, for objects not symmetric about their axis
    still_m: float = 0.02  # objects the demo does not move stay this close to their start
    max_speed_mps: float = 0.02  # "at rest"
    max_ang_speed_radps: float = 0.2
    moved_m: float = 0.03  # an object moved when it went this far from its start
    away_m: float = 0.015  # the goal's frames are those this close to the final rest
    air_min_tilt_rad: float = np.deg2rad(45.0)  # a pause this tilted, off its support,...
    air_min_height_m: float = 0.03  # ... this high above the start, is a pose in the air
    air_position_m: float = 0.05
    air_up_axis_rad: float = np.deg2rad(20.0)
    air_fraction: float = 0.5  # of the demonstrated pause, continuously
    max_start_offset_m: float = 0.05  # a tracked object's first pose vs the scene's

    def __post_init__(self) -> None:
        bad = [f"{k} must be > 0, got {v}" for k, v in vars(self).items() if not v > 0]
        if self.air_fraction > 1:
            bad.append(f"air_fraction must be in (0, 1], got {self.air_fraction}")
        if bad:
            raise ValueError("; ".join(bad))


@dataclass(frozen=True)
class AirGoal:
    T_world_object: Pose
    hold_s: float  # how long the pose must be held (a fraction of the demonstrated pause)
    demonstrated_s: float
    required: bool = True  # False: beyond the arm's reach (``demobridge_env.robot.reach``)


@dataclass(frozen=True)
class ObjectGoal:
    name: str
    T_world_start: Pose
    T_world_goal: Pose
    symmetric: bool  # about its up axis: the heading is not checked
    last_release_frame: int
    first_motion_frame: int
    air: AirGoal | None = None
