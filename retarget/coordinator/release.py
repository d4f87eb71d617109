"""The release phase: lower the object onto its place, let go, retreat, and check that it rests
there (or that the task's success holds, after the last hold)."""

from __future__ import annotations

import numpy as np

from demobridge_env.pose import Pose
from retarget.coordinator.demo_targets import HoldTargets
from retarget.coordinator.execute import GRIPPER_OPEN
from retarget.coordinator.report import Attempt
from retarget.coordinator.steps import (
    REST_MPS,
    REST_RADPS,
    UP,
    Option,
    PhaseFailed,
    PhaseSteps,
)
from retarget.planner import (
    OBSTACLES,
    TABLE,
    Attachment,
)


class ReleasePhase(PhaseSteps):
    """Lower, open, retreat, and check the result."""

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
