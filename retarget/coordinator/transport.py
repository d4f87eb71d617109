"""The transport phase: carry the held object along the demonstrated path (in the parts the arm
can follow) to above its place pose, through the demonstrated pause."""

from __future__ import annotations

import numpy as np
import trimesh

from demobridge_env.pose import Pose
from retarget.coordinator.checks import (
    path_deviation_m,
    peak_tilt_rad,
)
from retarget.coordinator.demo_targets import HoldTargets
from retarget.coordinator.paths import compose_path, thin, warp_path
from retarget.coordinator.reach import (
    lift_touchdowns,
    path_fidelity,
    reachable_object_path,
)
from retarget.coordinator.report import Attempt
from retarget.coordinator.steps import (
    UP,
    Option,
    PhaseFailed,
    PhaseSteps,
    RepeatedLeg,
)
from retarget.coordinator.support import hull_in_world, resting_pose
from retarget.planner import (
    Attachment,
    PlanningFailed,
    PlanRequest,
    object_hull,
)
from tasks.common import yaw_pose
from tasks.poses import robust_pose


class TransportPhase(PhaseSteps):
    """Plan and execute the carry from the grasp to above the place pose."""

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
        planned_points = []  # the plans' grasp-point paths: what the planner made of them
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
            planned_points.append(self.planner.robot.tcp(plan.q)[0][:, :3, 3])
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
        carried_s = (len(self._exec.recorder) - mark) * self.env.control_dt
        fidelity = path_fidelity(
            demonstrated, path, executed_poses, option.follow_demo, hold.held_s, carried_s
        ).to_dict()
        planned = np.concatenate(planned_points)
        # the deviation by cause: the planner left the reference (collision, joint limits,
        # tilt, or a goal-only route), the controller left the plan (lag, or the object slid)
        fidelity["planner_deviation_m"] = round(
            path_deviation_m(np.concatenate(reference_points), planned), 4
        )
        fidelity["execution_deviation_m"] = round(path_deviation_m(planned, executed), 4)
        self._fidelity[attempt.hold] = fidelity
        self._transport_place = place
