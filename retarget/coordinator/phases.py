"""The coordinator's phases: grasp, transport and release, each planned, executed in the env
and checked (see ``retarget.coordinator.coordinator`` for the search around them).

``PhaseSteps`` holds the phase bodies and the planning helpers they share; ``Coordinator``
builds the state they use (the env, the planner, the executor, the report) and runs them.
A failed check raises ``PhaseFailed``; the search then rolls back and tries the next option.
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
from demobridge_env.robot.reach import reach_offsets
from demobridge_env.scene.compiler import CompiledScene
from demobridge_env.scene.spec import ObjectSpec
from retarget.coordinator.checks import (
    moved_objects,
    path_deviation_m,
    peak_tilt_rad,
    unplanned_contacts,
)
from retarget.coordinator.config import CoordinatorConfig
from retarget.coordinator.demo_targets import HoldTargets
from retarget.coordinator.execute import GRIPPER_CLOSED, GRIPPER_OPEN, Executor
from retarget.coordinator.paths import compose_path, thin, warp_path
from retarget.coordinator.reach import (
    lift_touchdowns,
    path_fidelity,
    reachable_object_path,
)
from retarget.coordinator.report import Attempt, RetargetReport
from retarget.coordinator.support import hull_in_world, resting_pose
from retarget.grasps import GraspCandidate
from retarget.planner import (
    OBSTACLES,
    TABLE,
    Attachment,
    MotionPlanner,
    Plan,
    PlanningFailed,
    PlanRequest,
    object_hull,
)
from tasks.common import yaw_pose
from tasks.poses import robust_pose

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

    # ------------------------------------------------------------------ phases
    def _grasp(self, hold: HoldTargets, option: Option, attempt: Attempt) -> None:
        cfg, checks = self.config.motion, self.config.checks
        view, obj = self.env.view, hold.object_name
        cand = option.candidate
        if cand is None:
            raise DemoBridgeError("a grasp option needs a candidate")
        before = self._positions()
        self._sync_world()
        T_world_grasp = view.object_pose(obj) @ cand.T_object_tcp
        approach = T_world_grasp.rotation_matrix()[:, 2]
        T_pregrasp = Pose(
            T_world_grasp.position - cfg.pregrasp_m * approach, T_world_grasp.quat_wxyz
        )
        reference = None
        if option.follow_demo and len(hold.tcp_reach_path) >= 2:
            reference = thin(warp_path(hold.tcp_reach_path, view.tcp_pose(), T_pregrasp))
            reference[:, :3] += reach_offsets(reference[:, :3], self._base)
        request = PlanRequest(self.env.robot_q(), T_pregrasp, reference=reference, seed=self.seed)
        plan = self._plan(request, attempt)
        self._exec.set_gripper(
            GRIPPER_OPEN, 0.0 if self._exec.gripper == GRIPPER_OPEN else cfg.open_s, "grasp"
        )
        self._exec.follow(plan, "grasp")
        self._move_straight(T_world_grasp, "grasp", attempt, ignore=(obj,))
        tcp_error = float(np.linalg.norm(view.tcp_pose().position - T_world_grasp.position))
        nudged = float(np.linalg.norm(view.object_position(obj) - before[obj]))
        if tcp_error > checks.reach_position_m:
            raise PhaseFailed(f"the approach stopped {tcp_error * 1e3:.0f} mm short of the grasp")
        if nudged > checks.disturb_m:
            raise PhaseFailed(f"the approach pushed the {obj} {nudged * 1e3:.0f} mm")
        self._others_still(before, obj, None)
        attempt.stage = "reach"
        self._exec.set_gripper(GRIPPER_CLOSED, cfg.close_s, "grasp")
        if not view.is_grasped(obj):
            raise PhaseFailed(f"the gripper closed but does not hold the {obj}", "reach")
        T_tcp_object = view.tcp_pose().inverse() @ view.object_pose(obj)
        z0 = view.object_position(obj)[2]
        lifted = view.tcp_pose()
        lifted = Pose(lifted.position + cfg.lift_m * UP, lifted.quat_wxyz)
        everything = (*self.graspable, OBSTACLES, TABLE)
        self._move_straight(lifted, "grasp", attempt, Attachment(obj, T_tcp_object), everything)
        rise = view.object_position(obj)[2] - z0
        if not view.is_grasped(obj) or rise < checks.lift_ratio * cfg.lift_m:
            raise PhaseFailed(
                f"the {obj} rose {rise * 1e3:.0f} mm of {cfg.lift_m * 1e3:.0f} mm", "reach"
            )
        self._others_still(before, obj, "reach")
        attempt.stage = "grasp"
        self._plans[f"grasp {obj}"] = plan

    def _place_pose(self, hold: HoldTargets, yaw_deg: float) -> Pose:
        """The demonstrated place pose turned by ``yaw_deg`` and set on what is under it
        (the demonstration's height is as noisy as its tracker; the scene's is exact). The
        object's last hold aims at the task's goal for it, when the task has one (a demo
        goal), so the coordinator and the success predicate agree on where it goes."""
        place = hold.T_world_object_place
        last = [h for h in self._holds if h.object_name == hold.object_name][-1]
        if hold is last:
            place = self.env.task_spec.goal_pose(hold.object_name) or place
        if yaw_deg:
            turn = yaw_pose(0.0, 0.0, 0.0, np.deg2rad(yaw_deg))
            place = Pose(place.position, (turn @ place).quat_wxyz)
        others = [n for n in self._specs if n != hold.object_name]
        supports = [hull_in_world(self._hull(n), self.env.view.object_pose(n)) for n in others]
        return resting_pose(
            self._hull(hold.object_name), place, supports, self.compiled.spec.table.height_m
        )

    def _untilted(self, name: str, pose: Pose, degrees: float) -> Pose:
        """``pose`` tilted ``degrees`` less, turning about the top of the object (a spout)
        so that the top stays where it was."""
        if not degrees:
            return pose
        z = pose.rotation_matrix()[:, 2]
        axis = np.cross(z, UP)
        if np.linalg.norm(axis) < 1e-6:
            return pose
        axis /= np.linalg.norm(axis)
        half = np.deg2rad(degrees) / 2
        turn = Pose(quat_wxyz=np.concatenate([[np.cos(half)], np.sin(half) * axis]))
        top_local = np.array([[0.0, 0.0, float(self._hull(name).vertices[:, 2].max())]])
        top = pose.transform_points(top_local)[0]
        rotated = turn @ Pose(np.zeros(3), pose.quat_wxyz)
        return Pose(top - rotated.transform_points(top_local)[0], rotated.quat_wxyz)

    def _hull(self, name: str) -> trimesh.Trimesh:
        if name not in self._hulls:
            self._hulls[name] = object_hull(self.compiled, name)
        return self._hulls[name]

    def _transport(self, hold: HoldTargets, option: Option, attempt: Attempt) -> None:
        cfg, checks = self.config.motion, self.config.checks
        view, obj = self.env.view, hold.object_name
        before = self._positions()
        self._sync_world()
        T_tcp_object = view.tcp_pose().inverse() @ view.object_pose(obj)
        T_object_tcp = T_tcp_object.inverse()
        place = self._place_pose(hold, option.yaw_deg)
        lift = (cfg.preplace_m + cfg.place_drop_m) * UP
        preplace = Pose(place.position + lift, place.quat_wxyz)
        demonstrated = hold.object_path
        floor_z = min(demonstrated[0, 2], place.position[2])
        path = reachable_object_path(
            lift_touchdowns(demonstrated, floor_z), T_object_tcp, self._base
        )
        if hold.dwell is None or option.skip_pause:
            legs = [(path, preplace, 0.0)]
        else:  # go to the pause, keep still as long as the demonstration did, go on
            d0, d1 = hold.dwell
            pause = self._untilted(obj, robust_pose(path[d0 : d1 + 1]), option.pause_untilt_deg)
            pause = Pose(pause.position + option.pause_raise_m * UP, pause.quat_wxyz)
            legs = [(path[: d0 + 1], pause, hold.dwell_s), (path[d1:], preplace, 0.0)]
        mark = len(self._exec.recorder)
        reference_points = []
        for leg_path, leg_goal, pause_s in legs:
            obj_reference = warp_path(leg_path, view.object_pose(obj), leg_goal)
            # Compared at the grasp point: a long object's origin swings with any small
            # rotation of the hand, the point in the hand does not.
            reference_points.append(compose_path(obj_reference, T_object_tcp)[:, :3])
            reference = (
                thin(compose_path(obj_reference, T_object_tcp)) if option.follow_demo else None
            )
            request = PlanRequest(
                self.env.robot_q(),
                leg_goal @ T_object_tcp,
                reference=reference,
                attach=Attachment(obj, T_tcp_object),
                finger_opening_m=view.gripper_opening_m(),
                seed=self.seed,
            )
            self._sync_world()
            # A leg that failed from this very state is not planned again: with the same
            # reference, or at all when no seat could be found for its goal.
            goal_key = (len(self._exec.recorder), tuple(np.round(request.pose_goal.as_array(), 4)))
            key = (*goal_key, request.reference is not None)
            if key in self._failed_legs or goal_key in self._failed_legs:
                raise RepeatedLeg()
            try:
                plan = self._plan(request, attempt)
            except PlanningFailed as exc:
                self._failed_legs.add(goal_key if exc.stage == "seat_ik" else key)
                raise
            self._exec.incident = None
            self._exec.follow(plan, "transport", watch=lambda: self._contact_incident(obj))
            if self._exec.incident:
                raise PhaseFailed(self._exec.incident, "grasp")
            if pause_s:
                self._exec.hold(pause_s, "transport")
            if not view.is_grasped(obj):
                raise PhaseFailed(f"the {obj} slipped out of the gripper during transport", "grasp")
        executed_poses = np.concatenate(
            [
                self._exec.recorder.object_positions(obj, mark),
                self._exec.recorder.object_quats(obj, mark),
            ],
            axis=1,
        )
        executed = compose_path(executed_poses, T_object_tcp)[:, :3]
        if option.follow_demo:
            deviation = path_deviation_m(np.concatenate(reference_points), executed)
            if deviation > checks.follow_position_m:
                raise PhaseFailed(
                    f"the {obj} strayed {deviation * 1e3:.0f} mm from the demonstrated path",
                    "grasp",
                )
        if hold.peak_tilt_rad > checks.follow_tilt_rad and not option.skip_pause:
            tilt = peak_tilt_rad(self._exec.recorder.object_quats(obj, mark))
            if tilt < hold.peak_tilt_rad - checks.follow_tilt_rad:
                raise PhaseFailed(
                    f"the {obj} tilted {np.rad2deg(tilt):.0f} deg, the demonstration "
                    f"{np.rad2deg(hold.peak_tilt_rad):.0f} deg",
                    "grasp",
                )
        off = float(np.linalg.norm(view.object_position(obj) - preplace.position))
        if off > checks.preplace_position_m:
            raise PhaseFailed(
                f"the {obj} ended {off * 1e3:.0f} mm from its pre-place pose", "grasp"
            )
        self._others_still(before, obj, "grasp")
        attempt.stage = "transport"
        self._plans[f"transport {obj}"] = plan
        self._fidelity[attempt.hold] = path_fidelity(
            demonstrated, path, executed_poses, option.follow_demo
        ).to_dict()
        self._transport_place = place

    def _release(self, hold: HoldTargets, option: Option, attempt: Attempt) -> None:
        cfg, checks = self.config.motion, self.config.checks
        view, obj = self.env.view, hold.object_name
        before = self._positions()
        place = self._transport_place
        T_tcp_object = view.tcp_pose().inverse() @ view.object_pose(obj)
        lowered = (
            Pose(place.position + cfg.place_drop_m * UP, place.quat_wxyz) @ T_tcp_object.inverse()
        )
        everything = (*self.graspable, OBSTACLES, TABLE)
        attach = Attachment(obj, T_tcp_object)
        self._move_straight(lowered, "release", attempt, attach, everything)
        self._exec.set_gripper(GRIPPER_OPEN, cfg.open_s, "release")
        tcp = view.tcp_pose()
        retreat = Pose(tcp.position - cfg.retreat_m * tcp.rotation_matrix()[:, 2], tcp.quat_wxyz)
        self._move_straight(retreat, "release", attempt, None, everything)
        self._others_still(before, obj, "transport")
        info = self._exec.recorder.last_info
        if hold is not self._holds[-1]:  # a later hold follows: this object must just rest
            self._settled(hold, place, attempt)
            return
        if self._exec.recorder.any_success():  # e.g. a pour: success came while holding
            attempt.stage = "place"
            return
        steps = round(
            (checks.success_wait_s + self.env.task_spec.info.success_hold_s) / self.env.control_dt
        )
        for _ in range(steps):
            if info.get("is_success"):
                break
            self._exec.hold(self.env.control_dt, "release")
            info = self._exec.recorder.last_info
        if not info.get("is_success"):
            where = np.round(view.object_position(obj), 3).tolist()
            raise PhaseFailed(
                f"the task's success did not hold within {checks.success_wait_s:.1f} s of "
                f"letting go ({obj} at {where} m)",
                "transport",
            )
        attempt.stage = "place"

    def _settled(self, hold: HoldTargets, place: Pose, attempt: Attempt) -> None:
        """An intermediate release: the object comes to rest, let go, near its place pose."""
        checks, view, obj = self.config.checks, self.env.view, hold.object_name
        for _ in range(round(checks.success_wait_s / self.env.control_dt)):
            lin, ang = view.object_speed(obj)
            if lin < REST_MPS and ang < REST_RADPS:
                break
            self._exec.hold(self.env.control_dt, "release")
        off = float(np.linalg.norm(view.object_position(obj) - place.position))
        lin, ang = view.object_speed(obj)
        if view.fingers_touch(obj) or lin >= REST_MPS or ang >= REST_RADPS:
            raise PhaseFailed(f"the {obj} did not come to rest after letting go", "transport")
        if off > checks.preplace_position_m:
            raise PhaseFailed(
                f"the {obj} came to rest {off * 1e3:.0f} mm from its place", "transport"
            )
        attempt.stage = "place"
