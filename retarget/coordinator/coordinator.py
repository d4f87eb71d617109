"""The sim-in-the-loop coordinator: demonstration in, validated rollout out.

For each hold of the demonstration it runs three phases, each planned, executed in the env,
settled and checked, then committed or rolled back with ``env.get_state``/``env.set_state``:

- **grasp**: route to a pre-grasp pose of a ranked grasp candidate (following the
  demonstrated reach), approach straight, close, lift. Checks: the approach reached the
  grasp pose without pushing the object, the object rose with the gripper, and the other
  objects stayed put.
- **transport**: carry the object along the demonstrated object path to above the place
  pose. Checks: still held, the executed path followed the demonstration (and its peak tilt,
  for a pour), the object is at its pre-place pose, the others stayed put.
- **release**: lower, open, retreat, wait. Check: the task's success predicate holds.

A failed phase rolls back and the search tries the next option of that phase: first the
next grasp candidate, then routes that ignore the demonstrated path, then looser tracking
(the object placed at other headings). When a phase runs out of options the search
backtracks into the previous phase's next option. Every attempt counts against
``retries.max_attempts``, so a demonstration that cannot be reproduced ends in a report,
never in a hang.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import trimesh

from demobridge_env.demo import Demo
from demobridge_env.demo_io import check_objects, validate_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.collision.world import OBSTACLES
from retarget.config import PlannerConfig
from retarget.coordinator.checks import (
    moved_objects,
    path_deviation_m,
    peak_tilt_rad,
    unplanned_contacts,
)
from retarget.coordinator.config import CoordinatorConfig
from retarget.coordinator.demo_targets import DemoTargets, HoldTargets, demo_targets, robust_pose
from retarget.coordinator.execute import GRIPPER_CLOSED, GRIPPER_OPEN, Executor
from retarget.coordinator.paths import compose_path, thin, warp_path
from retarget.coordinator.reach import (
    clamp_to_reach,
    lift_touchdowns,
    path_fidelity,
    reachable_object_path,
)
from retarget.coordinator.report import Attempt, RetargetReport
from retarget.coordinator.support import hull_in_world, resting_pose
from retarget.events.phases import extract_events
from retarget.grasps import GraspCandidate, ObjectGeometry, grasp_candidates, object_geometry
from retarget.planner import MotionPlanner
from retarget.rollout import Rollout, RolloutRecorder
from retarget.scene_world import build_world, object_hull
from retarget.types import TABLE, Attachment, Plan, PlanningFailed, PlanRequest
from tasks.common import yaw_pose

UP = np.array([0.0, 0.0, 1.0])
PLAN_POSITION_TOLERANCE_M = 0.01  # a plan ending farther from its goal is a failure
PLAN_ORIENTATION_TOLERANCE_RAD = np.deg2rad(6.0)
PLAN_VIOLATION_TOLERANCE_M = 0.003  # clearance shortfall allowed (the audit's 2 mm + slack)
DIVERSE_ANGLE_RAD = np.deg2rad(30.0)
DIVERSE_POSITION_M = 0.03
REST_MPS = 0.02  # an object released before a later hold must come to rest: slower than this
REST_RADPS = 0.2


class PhaseFailed(DemoBridgeError):
    """An attempt's check failed; ``stage`` is the furthest stage it passed."""

    def __init__(self, reason: str, stage: str | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.stage = stage


@dataclass(frozen=True)
class RetargetResult:
    rollout: Rollout
    report: RetargetReport
    plans: dict[str, Plan]  # the committed plans, by phase


@dataclass(frozen=True)
class _Option:
    label: str
    candidate: GraspCandidate | None = None
    follow_demo: bool = True
    yaw_deg: float = 0.0
    pause_raise_m: float = 0.0
    pause_untilt_deg: float = 0.0


class _AttemptBudgetExhausted(DemoBridgeError):
    pass


class _Repeat(DemoBridgeError):
    """This option would plan a leg that already failed from the same state."""


class Coordinator:
    """Retargets demonstrations in one env; build it once per scene and reuse it."""

    def __init__(
        self,
        env: DemoBridgeEnv,
        env_id: str,
        *,
        env_kwargs: dict[str, Any] | None = None,
        config: CoordinatorConfig | None = None,
        planner_config: PlannerConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.env = env
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.config = config or CoordinatorConfig.load()
        self.planner_config = planner_config or PlannerConfig.load()
        self.seed = seed
        self.compiled = env.compiled
        self.graspable = tuple(o.name for o in self.compiled.spec.objects if o.graspable)
        self._specs = {o.name: o for o in self.compiled.spec.objects}
        self._planner: MotionPlanner | None = None
        self._geometry: dict[str, ObjectGeometry] = {}
        self._hulls: dict[str, trimesh.Trimesh] = {}
        self._base = self.compiled.spec.robot.T_world_base
        self._holds: tuple[HoldTargets, ...] = ()

    # ------------------------------------------------------------------ entry point
    def run(self, demo: Demo, progress: Callable[[str], None] | None = None) -> RetargetResult:
        """Retarget ``demo``; raises ``InvalidDemoError`` / ``DemoBridgeError`` on bad input,
        and otherwise returns a result whose report says how far it got and why."""
        start = time.perf_counter()
        validate_demo(demo)
        check_objects(demo, [o.name for o in self.compiled.spec.objects])
        t0 = time.perf_counter()
        events = extract_events(demo)
        targets = demo_targets(events, self.graspable)
        t_events = time.perf_counter() - t0
        report = RetargetReport(
            task=self.env.task_spec.info.name, env_id=self.env_id, demo_source=demo.source
        )
        report.events = {
            "holds": [
                {"object": h.object_name, "grasp_frame": h.grasp_frame,
                 "release_frame": h.release_frame}
                for h in targets.holds
            ]
        }  # fmt: skip
        options = {
            "q": pc.Q_HOME.tolist(),
            "object_poses": {
                n: p.as_array().tolist() for n, p in targets.initial_object_poses.items()
            },
        }
        self.env.reset(seed=self.seed, options=options)
        recorder = RolloutRecorder(
            self.env,
            self.env_id,
            env_kwargs=self.env_kwargs,
            reset_seed=self.seed,
            reset_options=options,
        )
        if self._planner is None:  # one planner (and OSQP problem) per scene, reused
            poses = {n: self.env.view.object_pose(n) for n in self.graspable}
            world = build_world(self.compiled, poses)
            self._planner = MotionPlanner(
                world, self.compiled.spec.robot.T_world_base, self.planner_config
            )
        else:
            self._sync_world()
        self._exec = Executor(recorder, self.config.motion)
        self._report = report
        self._plans: dict[str, Plan] = {}
        self._progress = progress
        self._plan_time = 0.0
        self._failed_legs: set[tuple[object, ...]] = set()
        self._holds = targets.holds
        self._fidelity: dict[int, dict[str, Any]] = {}
        t0 = time.perf_counter()
        try:
            report.success = self._search(list(self._phases(targets)), 0)
            if report.success:
                report.failure = None  # earlier dead ends were recovered from
            elif report.failure is None:
                report.failure = "every option of every phase failed (see the attempts)"
        except _AttemptBudgetExhausted as exc:
            report.success = False
            report.failure = str(exc)
        report.times_s = {
            "events": t_events,
            "search": time.perf_counter() - t0,
            "planning": self._plan_time,
            "total": time.perf_counter() - start,
        }
        report.committed_steps = len(recorder)
        report.path_fidelity = self._fidelity_summary()
        report.holds = [
            {**h, "stage": report.hold_stage(k)} for k, h in enumerate(report.events["holds"])
        ]
        rollout = recorder.build(
            validated=report.success,
            provenance={
                "demo_source": demo.source,
                "seed": self.seed,
                "planner_config": asdict(self.planner_config),
                "coordinator_config": asdict(self.config),
            },
        )
        return RetargetResult(rollout, report, dict(self._plans))

    # ------------------------------------------------------------------ search
    def _phases(self, targets: DemoTargets) -> Iterator[tuple[str, HoldTargets, int]]:
        for k, hold in enumerate(targets.holds):
            for phase in ("grasp", "transport", "release"):
                yield phase, hold, k

    def _search(self, phases: list[tuple[str, HoldTargets, int]], i: int) -> bool:
        if i == len(phases):
            return True
        phase, hold, k = phases[i]
        name = f"{phase} {hold.object_name}"
        if len(self._holds) > 1:
            name += f" (hold {k + 1})"
        for option in self._options(phase, hold):
            cp = self._exec.checkpoint()
            attempt = self._attempt(name, option.label)
            attempt.hold = k
            mark = len(self._exec.recorder)
            try:
                getattr(self, f"_{phase}")(hold, option, attempt)
            except _Repeat:
                self._report.attempts.pop()  # not a new attempt: skip it
                self._exec.restore(cp)
                continue
            except PlanningFailed as exc:
                attempt.outcome, attempt.reason = "plan_failed", str(exc)
            except PhaseFailed as exc:
                attempt.outcome, attempt.reason = "check_failed", exc.reason
                attempt.stage = exc.stage or attempt.stage
            else:
                attempt.outcome = "committed"
                attempt.steps = len(self._exec.recorder) - mark
                if self._search(phases, i + 1):
                    return True
                attempt.outcome = "backtracked"
                attempt.reason = f"no way to finish the later phases from this {phase}"
            attempt.steps = attempt.steps or len(self._exec.recorder) - mark
            self._exec.restore(cp)
        if self._report.failure is None:
            self._report.failure = f"{name}: every option failed"
        return False

    def _attempt(self, phase: str, label: str) -> Attempt:
        report = self._report
        if len(report.attempts) >= self.config.retries.max_attempts:
            raise _AttemptBudgetExhausted(
                f"gave up after {len(report.attempts)} attempts (retries.max_attempts)"
            )
        attempt = Attempt(phase, len(report.attempts) + 1, label, "plan_failed")
        report.attempts.append(attempt)
        if self._progress is not None:
            self._progress(f"{phase}: {label}")
        return attempt

    def _options(self, phase: str, hold: HoldTargets) -> Iterator[_Option]:
        retries = self.config.retries
        if phase == "grasp":
            cands = self._candidates(hold)
            n = len(cands)
            for k, c in enumerate(cands):
                yield _Option(f"candidate {k + 1} of {n}, demonstrated path", c)
            for k, c in enumerate(cands[: retries.goal_only_candidates]):
                yield _Option(f"candidate {k + 1} of {n}, goal only", c, follow_demo=False)
        elif phase == "transport":
            yield _Option("demonstrated path")
            yield _Option("goal only", follow_demo=False)
            if hold.dwell is not None:  # looser: pause higher above what is under it
                for dz in retries.pause_raise_m:
                    yield _Option(
                        f"goal only, pause {dz * 100:+.0f} cm", follow_demo=False, pause_raise_m=dz
                    )
                for deg in retries.pause_untilt_deg:
                    for dz in (0.0, *retries.pause_raise_m):
                        yield _Option(
                            f"goal only, pause {deg:.0f} deg less tilted {dz * 100:+.0f} cm",
                            follow_demo=False,
                            pause_raise_m=dz,
                            pause_untilt_deg=deg,
                        )
            for yaw in retries.place_yaw_offsets_deg:
                if yaw:  # looser: put the object down at another heading
                    yield _Option(
                        f"goal only, heading {yaw:+.0f} deg", follow_demo=False, yaw_deg=yaw
                    )
        else:
            yield _Option("lower, open, retreat")

    def _candidates(self, hold: HoldTargets) -> list[GraspCandidate]:
        """The ranked candidates, thinned so that each differs from every better one (by
        ``DIVERSE_ANGLE_RAD`` in approach or ``DIVERSE_POSITION_M``): a failed grasp is then
        retried with a genuinely different one, not its neighbour."""
        view = self.env.view
        t0 = time.perf_counter()
        ranked = grasp_candidates(
            self._specs[hold.object_name],
            view.object_pose(hold.object_name),
            hold.T_world_tcp_at_contact,
            table_z=self.compiled.spec.table.height_m,
            seed=self.seed,
            geometry=self._object_geometry(hold.object_name),
        )
        chosen: list[GraspCandidate] = []
        for cand in ranked:
            T = cand.T_object_tcp.as_matrix()
            if all(
                np.linalg.norm(T[:3, 3] - c.T_object_tcp.position) > DIVERSE_POSITION_M
                or np.arccos(np.clip(T[:3, 2] @ c.T_object_tcp.rotation_matrix()[:, 2], -1, 1))
                > DIVERSE_ANGLE_RAD
                for c in chosen
            ):
                chosen.append(cand)
            if len(chosen) == self.config.retries.grasp_candidates:
                break
        self._report.times_s["grasps"] = time.perf_counter() - t0
        if not chosen:
            where = np.round(view.object_position(hold.object_name), 3).tolist()
            self._report.failure = (
                f"grasp {hold.object_name}: no collision-free antipodal grasp of the "
                f"{hold.object_name} at {where} m within the gripper's width"
            )
        return chosen

    def _object_geometry(self, name: str) -> ObjectGeometry:
        if name not in self._geometry:
            self._geometry[name] = object_geometry(self._specs[name])
        return self._geometry[name]

    # ------------------------------------------------------------------ planning helpers
    @property
    def planner(self) -> MotionPlanner:
        if self._planner is None:
            raise DemoBridgeError("the coordinator's planner is built by run()")
        return self._planner

    def _sync_world(self) -> None:
        for name in self.graspable:
            self.planner.world.move_object(name, self.env.view.object_pose(name))

    def _plan(self, request: PlanRequest, attempt: Attempt) -> Plan:
        t0 = time.perf_counter()
        try:
            plan = self.planner.plan(request)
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
        finally:
            dt = time.perf_counter() - t0
            attempt.plan_time_s += dt
            self._plan_time += dt

    def _straight(
        self, goal: Pose, attempt: Attempt, attach: Attachment | None, ignore: tuple[str, ...]
    ) -> Plan:
        t0 = time.perf_counter()
        try:
            request = PlanRequest(self.env.robot_q(), goal, attach=attach, seed=self.seed)
            return self.planner.straight(request, ignore=ignore)
        finally:
            dt = time.perf_counter() - t0
            attempt.plan_time_s += dt
            self._plan_time += dt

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
    def _grasp(self, hold: HoldTargets, option: _Option, attempt: Attempt) -> None:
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
            reference[:, :3] += clamp_to_reach(reference[:, :3], self._base)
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
        goal_pose = getattr(self.env.task_spec, "goal_pose", None)
        last = [h for h in self._holds if h.object_name == hold.object_name][-1]
        if goal_pose is not None and hold is last:
            place = goal_pose(hold.object_name) or place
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

    def _transport(self, hold: HoldTargets, option: _Option, attempt: Attempt) -> None:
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
        if hold.dwell is None:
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
            goal_key = (len(self._exec.recorder), tuple(np.round(request.goal.as_array(), 4)))
            key = (*goal_key, request.reference is not None)
            if key in self._failed_legs or goal_key in self._failed_legs:
                raise _Repeat()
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
        if hold.peak_tilt_rad > checks.follow_tilt_rad:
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

    def _release(self, hold: HoldTargets, option: _Option, attempt: Attempt) -> None:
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

    def _fidelity_summary(self) -> dict[str, Any]:
        """Per hold (by index) and overall: how closely the executed paths followed the demo."""
        holds = {str(k): v for k, v in sorted(self._fidelity.items())}
        if not holds:
            return {}
        values = list(holds.values())
        return {
            "ndtw": min(v["ndtw"] for v in values),
            "max_deviation_m": max(v["max_deviation_m"] for v in values),
            "altered_fraction": max(v["altered_fraction"] for v in values),
            "max_alteration_m": max(v["max_alteration_m"] for v in values),
            "holds": holds,
        }
