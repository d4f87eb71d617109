"""What the coordinator's phases share: their options, their failures, and the planning and
checking helpers of ``PhaseSteps`` (see ``retarget.coordinator.coordinator`` for the search).

Each phase kind has its own module: ``grasp.py``, ``transport.py`` and ``release.py``;
``Coordinator`` builds the state they use (the env, the planner, the executor, the report)
and runs them. A failed check raises ``PhaseFailed``; the search then rolls back and tries the
next option.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.scene.compiler import CompiledScene
from demobridge_env.scene.spec import ObjectSpec
from retarget.coordinator.checks import (
    moved_objects,
    unplanned_contacts,
)
from retarget.coordinator.config import CoordinatorConfig
from retarget.coordinator.demo_targets import HoldTargets
from retarget.coordinator.execute import Executor
from retarget.coordinator.report import Attempt, RetargetReport
from retarget.grasps import GraspCandidate
from retarget.planner import (
    Attachment,
    MotionPlanner,
    Plan,
    PlanningFailed,
    PlanRequest,
)

UP = np.array([0.0, 0.0, 1.0])
PLAN_POSITION_TOLERANCE_M = 0.01  # a plan ending farther from its goal is a failure
PLAN_ORIENTATION_TOLERANCE_RAD = np.deg2rad(6.0)
PLAN_VIOLATION_TOLERANCE_M = 0.003  # clearance shortfall allowed (the audit's 2 mm + slack)
REST_MPS = 0.02  # an object released before a later hold must come to rest: slower than this
REST_RADPS = 0.2


class PhaseFailed(DemoBridgeError):
    """An attempt's check failed; ``stage`` is the furthest stage it passed."""

    def __init__(self, reason: str, stage: str | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.stage = stage


@dataclass(frozen=True)
class Option:
    """One way to try a phase (what the search enumerates)."""

    label: str
    candidate: GraspCandidate | None = None
    follow_demo: bool = True
    yaw_deg: float = 0.0
    pause_raise_m: float = 0.0
    pause_untilt_deg: float = 0.0
    skip_pause: bool = False  # no demonstrated pause (its tilt is then reported, not checked)


class RepeatedLeg(DemoBridgeError):
    """This option would plan a leg that already failed from the same state."""


class PhaseSteps:
    """The phase bodies; ``Coordinator`` sets the attributes declared here."""

    env: DemoBridgeEnv
    compiled: CompiledScene
    config: CoordinatorConfig
    seed: int
    graspable: tuple[str, ...]
    _specs: dict[str, ObjectSpec]
    _planner: MotionPlanner | None
    _hulls: dict[str, trimesh.Trimesh]
    _base: Pose
    _holds: tuple[HoldTargets, ...]
    _exec: Executor
    _report: RetargetReport
    _plans: dict[str, Plan]
    _plan_time: float
    _failed_legs: set[tuple[object, ...]]
    _fidelity: dict[int, dict[str, Any]]
    _attempt_plans: dict[int, list[NDArray[np.float64]]]
    _transport_place: Pose

    # ------------------------------------------------------------------ planning helpers
    @property
    def planner(self) -> MotionPlanner:
        if self._planner is None:
            raise DemoBridgeError("the coordinator's planner is built by run()")
        return self._planner

    def _sync_world(self) -> None:
        for name in self.graspable:
            self.planner.world.move_object(name, self.env.view.object_pose(name))

    @contextlib.contextmanager
    def _timed(self, attempt: Attempt) -> Iterator[None]:
        """Charge the planning time to the attempt and the run."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            attempt.plan_time_s += dt
            self._plan_time += dt

    def _plan(self, request: PlanRequest, attempt: Attempt) -> Plan:
        with self._timed(attempt):
            plan = self.planner.plan(request)
            self._attempt_plans.setdefault(attempt.number, []).append(plan.q)  # for viewers
            if (
                plan.endpoint_position_error_m > PLAN_POSITION_TOLERANCE_M
                or plan.endpoint_orientation_error_rad > PLAN_ORIENTATION_TOLERANCE_RAD
                or plan.max_violation_m > PLAN_VIOLATION_TOLERANCE_M
            ):
                raise PlanningFailed(
                    "refine",
                    f"the plan ends {plan.endpoint_position_error_m * 1e3:.0f} mm and "
                    f"{np.rad2deg(plan.endpoint_orientation_error_rad):.0f} deg off its goal, "
                    f"violating clearance by {plan.max_violation_m * 1e3:.1f} mm",
                    plan.stage_times_s,
                )
            return plan

    def _straight(
        self, goal: Pose, attempt: Attempt, attach: Attachment | None, ignore: tuple[str, ...]
    ) -> Plan:
        with self._timed(attempt):
            request = PlanRequest(self.env.robot_q(), goal, attach=attach, seed=self.seed)
            plan = self.planner.straight(request, ignore=ignore)
            self._attempt_plans.setdefault(attempt.number, []).append(plan.q)
            return plan

    def _move_straight(
        self,
        goal: Pose,
        phase: str,
        attempt: Attempt,
        attach: Attachment | None = None,
        ignore: tuple[str, ...] = (),
    ) -> None:
        plan = self._straight(goal, attempt, attach, ignore)
        length = float(np.linalg.norm(goal.position - self.env.view.tcp_pose().position))
        self._exec.follow(plan, phase, length / self.config.motion.straight_speed_mps)

    def _contact_incident(self, held: str) -> str | None:
        touched = unplanned_contacts(self.env.view, held)
        if not touched:
            return None
        t = self.env.view.time_s
        return f"unplanned contact with the {', '.join(touched)} at t={t:.2f} s"

    def _others_still(self, before: dict[str, np.ndarray], held: str, stage: str | None) -> None:
        moved = moved_objects(self.env.view, before, self.config.checks.neighbour_moved_m, held)
        if moved:
            raise PhaseFailed(f"disturbed {moved}", stage)

    def _positions(self) -> dict[str, np.ndarray]:
        return {n: self.env.view.object_position(n) for n in self.graspable}
