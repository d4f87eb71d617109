"""Planner request and result types."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc

PlanMode = Literal["multi", "single"]
PLAN_MODES: tuple[str, ...] = ("multi", "single")
TABLE = "table"


@dataclass(frozen=True)
class Attachment:
    """A grasped object carried by the gripper: its name and its pose in the TCP frame."""

    object_name: str
    T_tcp_object: Pose


MODEL_MAX_OPENING_M = 0.2  # no finger model opens wider; each planner checks its own limit
JOINT_LIMIT_SLACK_RAD = 1e-6  # joint goals this far past a limit are clipped onto it


@dataclass(frozen=True)
class PlanRequest:
    """Plan from ``q_start`` to a goal: a TCP pose ``goal`` or joint configuration(s) ``goal_q``.

    - ``goal``: a TCP pose. Any IK branch will do, unless ``goal_near_q`` names the
      configuration the goal should be near (seat IK starts there and prefers seats close
      to it). The plan must end within ``position_tolerance_m`` and
      ``orientation_tolerance_rad`` of it.
    - ``goal_q``: a joint goal ``(7,)``, or a goal set ``(K, 7)`` of which any one will do.
      The plan ends exactly there.

    ``reference`` is an optional demonstrated TCP path, ``(K, 7)`` rows of position and wxyz
    quaternion, ending at (or near) the pose goal. ``taper_target`` names the object the
    gripper must touch at the end (the grasp object, or the support when placing;
    ``"table"`` for the table): only its clearance tapers over the last knots, to zero
    penetration at worst. A joint goal without a ``taper_target`` tapers to whatever its
    goal configuration is close to.
    """

    q_start: NDArray[np.float64]
    goal: Pose | None = None
    reference: NDArray[np.float64] | None = None
    mode: PlanMode = "multi"
    attach: Attachment | None = None
    taper_target: str | None = None
    finger_opening_m: float = pc.GRIPPER_MAX_OPENING_M
    seed: int = 0
    goal_q: NDArray[np.float64] | None = None
    goal_near_q: NDArray[np.float64] | None = None
    position_tolerance_m: float = 0.01
    orientation_tolerance_rad: float = float(np.deg2rad(6.0))

    def __post_init__(self) -> None:
        problems = []
        q = np.asarray(self.q_start, dtype=np.float64)
        if q.shape != (pc.NUM_JOINTS,):
            problems.append(f"q_start must have shape (7,), got {q.shape}")
        elif not np.all(np.isfinite(q)):
            problems.append(f"q_start must be finite, got {q.tolist()}")
        if (self.goal is None) == (self.goal_q is None):
            problems.append("give exactly one of goal (a TCP pose) and goal_q (joint goal(s))")
        if self.goal_q is not None:
            goals, why = _joint_goals(self.goal_q)
            if why:
                problems.append(why)
            else:
                object.__setattr__(self, "goal_q", goals)
            if self.reference is not None:
                problems.append("a reference path needs a pose goal, not goal_q")
        if self.goal_near_q is not None:
            near = np.asarray(self.goal_near_q, dtype=np.float64)
            if near.shape != (pc.NUM_JOINTS,) or not np.all(np.isfinite(near)):
                problems.append(f"goal_near_q must be 7 finite joint angles, got {near.shape}")
            else:
                object.__setattr__(self, "goal_near_q", near)
        if not (self.position_tolerance_m > 0 and self.orientation_tolerance_rad > 0):
            problems.append(
                f"tolerances must be > 0, got position {self.position_tolerance_m} m and "
                f"orientation {self.orientation_tolerance_rad} rad"
            )
        if self.reference is not None:
            ref = np.asarray(self.reference, dtype=np.float64)
            if ref.ndim != 2 or ref.shape[1] != 7 or len(ref) < 2:
                problems.append(
                    f"reference must have shape (K>=2, 7) (position + wxyz quaternion), "
                    f"got {ref.shape}"
                )
            elif not np.all(np.isfinite(ref)):
                bad = np.flatnonzero(~np.all(np.isfinite(ref), axis=1)).tolist()
                problems.append(f"reference has non-finite rows {bad[:10]}")
            else:
                object.__setattr__(self, "reference", ref)
        if self.mode not in PLAN_MODES:
            problems.append(f"mode must be one of {PLAN_MODES}, got {self.mode!r}")
        if not 0 <= self.finger_opening_m <= MODEL_MAX_OPENING_M:
            problems.append(
                f"finger_opening_m must be in [0, {MODEL_MAX_OPENING_M}] (the Panda's gripper "
                f"opens to {pc.GRIPPER_MAX_OPENING_M}; a planner for another robot model may "
                f"allow more), got {self.finger_opening_m}"
            )
        if problems:
            raise InvalidRequestError("invalid plan request: " + "; ".join(problems))
        object.__setattr__(self, "q_start", q)

    @property
    def pose_goal(self) -> Pose:
        """The TCP pose goal (an error for a joint-goal request)."""
        if self.goal is None:
            raise InvalidRequestError("this request has a joint goal (goal_q), not a pose goal")
        return self.goal


def _joint_goals(goal_q: NDArray[np.float64]) -> tuple[NDArray[np.float64], str]:
    """Joint goal(s) as ``(K, 7)``, or a reason they are not valid."""
    goals = np.asarray(goal_q, dtype=np.float64)
    goals = goals[None] if goals.ndim == 1 else goals
    if goals.ndim != 2 or goals.shape[1] != pc.NUM_JOINTS or len(goals) == 0:
        return goals, f"goal_q must have shape (7,) or (K>=1, 7), got {np.shape(goal_q)}"
    if not np.all(np.isfinite(goals)):
        return goals, "goal_q must be finite"
    return goals, ""  # the planner checks them against its robot's joint limits


@dataclass(frozen=True)
class Plan:
    """A time-parameterised joint trajectory and how well it meets the request."""

    q: NDArray[np.float64]  # (T, 7)
    dt: float  # s between knots
    mode: str
    endpoint_position_error_m: float
    endpoint_orientation_error_rad: float
    min_clearance_m: (
        float  # smallest signed distance to obstacles and table (taper target excluded)
    )
    max_violation_m: float  # worst shortfall against the required clearances
    stage_times_s: dict[str, float] = field(default_factory=dict)
    iterations: int = 0

    @property
    def duration_s(self) -> float:
        return self.dt * (len(self.q) - 1)

    @property
    def total_time_s(self) -> float:
        return float(sum(self.stage_times_s.values()))

    def resample(self, dt: float) -> NDArray[np.float64]:
        """Joint positions at a fixed rate ``dt`` (e.g. the env's control period), ``(N, 7)``."""
        t_knots = np.arange(len(self.q)) * self.dt
        n = int(np.ceil(self.duration_s / dt)) + 1
        t = np.minimum(np.arange(n) * dt, t_knots[-1])
        return np.stack([np.interp(t, t_knots, self.q[:, j]) for j in range(7)], axis=1)


class InvalidRequestError(DemoBridgeError, ValueError):
    """A plan request with the wrong shapes, NaNs or unknown options."""


class PlanningFailed(DemoBridgeError):
    """No acceptable plan: names the stage that failed and why."""

    def __init__(self, stage: str, reason: str, stage_times_s: dict[str, float] | None = None):
        self.stage = stage
        self.reason = reason
        self.stage_times_s = dict(stage_times_s or {})
        super().__init__(f"planning failed in stage '{stage}': {reason}")
