"""PourMilk succeeds only after the carton has been held tilted over the mug for 1 s."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import demobridge_env  # noqa: F401
from demobridge.scripted import ScriptedController, Waypoint, top_down_grasp
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from tasks import pour_milk


def axis_angle(axis: np.ndarray, angle: float) -> Pose:
    axis = axis / np.linalg.norm(axis)
    return Pose(quat_wxyz=np.append(np.cos(angle / 2), np.sin(angle / 2) * axis))


def pour(tilt_deg: float, hold_s: float) -> tuple[list[bool], list[bool], DemoBridgeEnv]:
    env: DemoBridgeEnv = gym.make("demobridge/PourMilk-v0", terminate_on_success=False).unwrapped
    env.reset(seed=0)
    view = env.view
    carton, mug = view.object_pose("carton"), view.object_pose("mug")
    T_grasp = top_down_grasp(
        carton.position + [0, 0, pour_milk.CARTON_HEIGHT_M - 0.03], carton.rotation_matrix()[:, 1]
    )
    controller = ScriptedController(env)
    successes: list[bool] = []
    conditions: list[bool] = []

    def run(waypoints: list[Waypoint]) -> None:
        for action in controller.actions(waypoints):
            successes.append(env.step(action)[-1]["is_success"])
            conditions.append(env.task_spec.success_condition(view))

    run(
        [
            Waypoint(Pose(T_grasp.position + [0, 0, 0.1], T_grasp.quat_wxyz), 0.0, 1.5),
            Waypoint(T_grasp, 0.0, 1.0),
            Waypoint(None, 1.0, 0.6),
        ]
    )
    T_tcp_carton = view.tcp_pose().inverse() @ view.object_pose("carton")
    # Tilt the carton about the gripper's x axis, its spout ending over the mug's mouth.
    tilt_axis = view.tcp_pose().rotation_matrix()[:, 0]
    R_tilt = axis_angle(tilt_axis, np.deg2rad(tilt_deg))
    carton_now = view.object_pose("carton")
    carton_goal_rot = R_tilt @ Pose(quat_wxyz=carton_now.quat_wxyz)
    spout_local = np.array([0.0, 0.0, pour_milk.CARTON_HEIGHT_M])
    spout_target = np.append(mug.position[:2], mug.position[2] + pour_milk.MUG_HEIGHT_M + 0.06)
    carton_goal = Pose(
        spout_target - carton_goal_rot.rotation_matrix() @ spout_local, carton_goal_rot.quat_wxyz
    )
    T_pour = carton_goal @ T_tcp_carton.inverse()
    T_lifted = Pose(view.tcp_pose().position + [0, 0, 0.2], view.tcp_pose().quat_wxyz)
    T_over = Pose(T_pour.position + [0, 0, 0.05], view.tcp_pose().quat_wxyz)
    run(
        [
            Waypoint(T_lifted, 1.0, 1.2),
            Waypoint(T_over, 1.0, 1.5),
            Waypoint(T_pour, 1.0, 2.0),
            Waypoint(None, 1.0, hold_s),
        ]
    )
    return successes, conditions, env


def test_tilted_hold_over_mug_becomes_success_after_one_second() -> None:
    successes, conditions, env = pour(tilt_deg=100.0, hold_s=1.6)
    assert successes[-1], "a 100 degree pour held over the mug must succeed"
    assert all(conditions[successes.index(True) :])
    # Success comes exactly 1 s (20 steps) after the pour condition starts to hold unbroken.
    start = len(conditions) - conditions[::-1].index(False)
    assert successes.index(True) == start + round(1.0 / env.control_dt)


def test_shallow_tilt_is_not_a_pour() -> None:
    successes, conditions, _ = pour(tilt_deg=40.0, hold_s=1.6)
    assert not any(conditions)
    assert not any(successes)
