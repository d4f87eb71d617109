"""A scripted Cartesian controller for the envs: minimum-jerk TCP motions solved by mink IK.

It has no collision awareness; it exists for the demo, smoke tests and grasp checks. The
retargeting planner in ``retarget`` is the real thing.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import mink
import numpy as np
from numpy.typing import NDArray

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_panda_model
from tasks import mug_on_plate as mop

IK_POSITION_TOL_M = 5e-4
IK_ORIENTATION_TOL_RAD = 5e-3


def min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """The minimum-jerk time scaling 10s^3 - 15s^4 + 6s^5 on [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def top_down_grasp(position: NDArray[np.float64], closing_axis: NDArray[np.float64]) -> Pose:
    """A TCP pose approaching straight down, fingers closing along ``closing_axis`` (world)."""
    z = np.array([0.0, 0.0, -1.0])
    y = closing_axis - (closing_axis @ z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = position
    return Pose.from_matrix(T)


class PandaIK:
    """Differential IK for the TCP site on the standalone Panda model, iterated to convergence."""

    def __init__(self, T_world_base: Pose) -> None:
        self.T_base_world = T_world_base.inverse()
        self.model = load_panda_model()
        self.configuration = mink.Configuration(self.model)
        self.tcp_task = mink.FrameTask(
            pc.TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3
        )
        self.posture_task = mink.PostureTask(self.model, cost=1e-3)
        self.limits = [mink.ConfigurationLimit(self.model, min_distance_from_limits=0.02)]
        self._arm = np.array([self.model.joint(n).qposadr[0] for n in pc.JOINT_NAMES])

    def solve(
        self, T_world_tcp: Pose, q_seed: NDArray[np.float64], max_iters: int = 200
    ) -> NDArray[np.float64]:
        q = np.zeros(self.model.nq)
        q[self._arm] = q_seed
        self.configuration.update(q)
        self.posture_task.set_target(q)
        T_base_tcp = self.T_base_world @ T_world_tcp
        target = mink.SE3.from_matrix(T_base_tcp.as_matrix())
        self.tcp_task.set_target(target)
        dt = 0.05
        for _ in range(max_iters):
            error = self.tcp_task.compute_error(self.configuration)
            if (
                np.linalg.norm(error[:3]) < IK_POSITION_TOL_M
                and np.linalg.norm(error[3:]) < IK_ORIENTATION_TOL_RAD
            ):
                return self.configuration.q[self._arm].copy()
            vel = mink.solve_ik(
                self.configuration,
                [self.tcp_task, self.posture_task],
                dt,
                solver="daqp",
                damping=1e-4,
                limits=self.limits,
            )
            self.configuration.integrate_inplace(vel, dt)
        raise DemoBridgeError(
            f"IK did not converge to the TCP pose at {T_world_tcp.position.round(3).tolist()} "
            f"(residual {np.linalg.norm(error[:3]) * 1e3:.1f} mm): it may be out of reach"
        )


@dataclass(frozen=True)
class Waypoint:
    """Move the TCP to ``T_world_tcp`` in ``duration_s`` with the gripper command held."""

    T_world_tcp: Pose | None  # None: keep the arm still (e.g. while the gripper closes)
    gripper: float  # 0 open, 1 closed
    duration_s: float


class ScriptedController:
    """Turns a list of TCP waypoints into 20 Hz joint-target actions for a DemoBridgeEnv."""

    def __init__(self, env: DemoBridgeEnv) -> None:
        self.env = env
        self.ik = PandaIK(env.compiled.spec.robot.T_world_base)

    def actions(self, waypoints: list[Waypoint]) -> Iterator[NDArray[np.float32]]:
        """Yield actions; IK runs lazily so each segment starts from the current arm state."""
        view = self.env.view
        q = self.env.robot_q()
        T_current = view.tcp_pose()
        dt = self.env.control_dt
        for wp in waypoints:
            n_steps = max(1, round(wp.duration_s / dt))
            start = T_current
            for k in range(1, n_steps + 1):
                if wp.T_world_tcp is not None:
                    T_target = start.interpolate(wp.T_world_tcp, float(min_jerk(k / n_steps)))
                    q = self.ik.solve(T_target, q)
                yield np.append(q, wp.gripper).astype(np.float32)
            if wp.T_world_tcp is not None:
                T_current = wp.T_world_tcp


def pick_and_place(
    T_world_grasp: Pose,
    T_world_release: Pose,
    lift_m: float = 0.12,
    approach_m: float = 0.1,
    speed_mps: float = 0.25,
) -> list[Waypoint]:
    """Approach from above, grasp, lift, carry over the release pose, lower, release, retreat."""
    up = np.array([0.0, 0.0, 1.0])

    def above(T: Pose, h: float) -> Pose:
        return Pose(T.position + h * up, T.quat_wxyz)

    def dur(a: Pose, b: Pose) -> float:
        return max(0.6, float(np.linalg.norm(b.position - a.position)) / speed_mps)

    pre_grasp, lifted = above(T_world_grasp, approach_m), above(T_world_grasp, lift_m)
    carried, pre_release = above(T_world_release, lift_m), above(T_world_release, approach_m)
    return [
        Waypoint(pre_grasp, 0.0, 2.0),
        Waypoint(T_world_grasp, 0.0, dur(pre_grasp, T_world_grasp)),
        Waypoint(None, 1.0, 0.6),
        Waypoint(lifted, 1.0, dur(T_world_grasp, lifted)),
        Waypoint(carried, 1.0, dur(lifted, carried)),
        Waypoint(T_world_release, 1.0, dur(carried, T_world_release)),
        Waypoint(None, 0.0, 0.6),
        Waypoint(pre_release, 0.0, dur(T_world_release, pre_release)),
    ]


GRASP_BELOW_RIM_M = 0.03  # TCP depth below the mug's rim for a top-down grasp
RELEASE_CLEARANCE_M = 0.006  # mug bottom above the plate when the gripper opens


def mug_on_plate_waypoints(env: DemoBridgeEnv) -> list[Waypoint]:
    """A scripted top-down pick of the mug and place on the plate, from the env's state."""
    view = env.view
    mug = view.object_pose("mug")
    plate = view.object_pose("plate")
    closing_axis = mug.rotation_matrix()[:, 1]  # across the body, away from the handle
    grasp_height = mop.MUG_HEIGHT_M - GRASP_BELOW_RIM_M
    T_grasp = top_down_grasp(mug.position + [0, 0, grasp_height], closing_axis)
    release_z = plate.position[2] + mop.PLATE_THICKNESS_M + RELEASE_CLEARANCE_M + grasp_height
    T_release = top_down_grasp(np.append(plate.position[:2], release_z), closing_axis)
    return pick_and_place(T_grasp, T_release)
