"""A scripted grasp of every graspable task object holds: approach, close, lift 10 cm, hold 2 s."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401
from demobridge.scripted import ScriptedController, Waypoint, top_down_grasp
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from tasks import cup_stack, mug_on_plate, pour_milk

GRASP_BELOW_TOP_M = 0.03
LIFT_M = 0.10
HOLD_S = 2.0

CASES = [
    ("demobridge/MugOnPlate-v0", "mug", mug_on_plate.MUG_HEIGHT_M),
    ("demobridge/CupStack-v0", "cup_large", cup_stack.LARGE_HEIGHT_M),
    ("demobridge/CupStack-v0", "cup_small", cup_stack.SMALL_HEIGHT_M),
    ("demobridge/PourMilk-v0", "carton", pour_milk.CARTON_HEIGHT_M),
]


@pytest.mark.parametrize(("env_id", "name", "height_m"), CASES, ids=[c[1] for c in CASES])
def test_grasp_lift_and_hold_slips_less_than_5mm(env_id: str, name: str, height_m: float) -> None:
    env: DemoBridgeEnv = gym.make(env_id).unwrapped
    env.reset(seed=0)
    obj = env.view.object_pose(name)
    closing_axis = obj.rotation_matrix()[:, 1]
    T_grasp = top_down_grasp(obj.position + [0, 0, height_m - GRASP_BELOW_TOP_M], closing_axis)
    T_pre = Pose(T_grasp.position + [0, 0, 0.1], T_grasp.quat_wxyz)
    T_lift = Pose(T_grasp.position + [0, 0, LIFT_M], T_grasp.quat_wxyz)
    controller = ScriptedController(env)

    def run(waypoints: list[Waypoint]) -> None:
        for action in controller.actions(waypoints):
            env.step(action)

    run([Waypoint(T_pre, 0.0, 1.5), Waypoint(T_grasp, 0.0, 1.0), Waypoint(None, 1.0, 0.6)])
    T_tcp_obj_closed = env.view.tcp_pose().inverse() @ env.view.object_pose(name)
    z_closed = env.view.object_pose(name).position[2]
    run([Waypoint(T_lift, 1.0, 1.0), Waypoint(None, 1.0, HOLD_S)])
    T_tcp_obj_held = env.view.tcp_pose().inverse() @ env.view.object_pose(name)

    lifted = env.view.object_pose(name).position[2] - z_closed
    slip = np.linalg.norm(T_tcp_obj_held.position - T_tcp_obj_closed.position)
    assert lifted > LIFT_M - 0.01, f"{name} was not lifted (rose {lifted * 1e3:.1f} mm)"
    assert slip < 0.005, f"{name} slipped {slip * 1e3:.1f} mm in the gripper"
    assert env.view.is_grasped(name)
