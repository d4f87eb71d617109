"""The grasp phase: reach a ranked grasp candidate, close on the object and check the hold."""

from __future__ import annotations

import numpy as np

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot.reach import reach_offsets
from retarget.coordinator.demo_targets import HoldTargets
from retarget.coordinator.execute import GRIPPER_CLOSED, GRIPPER_OPEN
from retarget.coordinator.paths import thin, warp_path
from retarget.coordinator.report import Attempt
from retarget.coordinator.steps import (
    UP,
    Option,
    PhaseFailed,
    PhaseSteps,
)
from retarget.planner import (
    OBSTACLES,
    TABLE,
    Attachment,
    PlanRequest,
)


class GraspPhase(PhaseSteps):
    """Reach, approach, close and lift-check one grasp candidate."""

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
