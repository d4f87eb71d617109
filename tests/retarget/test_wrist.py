"""Which way round the gripper takes a hold (retarget.coordinator.wrist)."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.coordinator.demo_targets import DemoTargets, HoldTargets
from retarget.coordinator.wrist import HALF_TURN, half_turned, travel_rad, wrist_turns
from retarget.planner.motion import MotionPlanner


def _tcp(planner: MotionPlanner, q: np.ndarray) -> Pose:
    T, _ = planner.robot.tcp(q[None])
    return Pose.from_matrix(T[0])


def _hold(contact: Pose) -> HoldTargets:
    """A hold of an object 3 cm below the grasp, lifted 10 cm straight up."""
    obj = Pose(contact.position - np.array([0.0, 0.0, 0.03]))
    path = np.array(
        [Pose(obj.position + [0.0, 0.0, dz]).as_array() for dz in np.linspace(0, 0.1, 8)]
    )
    reach = np.array([Pose(contact.position + [0.0, 0.0, dz], contact.quat_wxyz).as_array()
                      for dz in (0.2, 0.1, 0.0)])  # fmt: skip
    return HoldTargets(
        object_name="mug", grasp_frame=10, release_frame=40, T_world_tcp_at_contact=contact,
        tcp_reach_path=reach, object_path=path, T_world_object_place=obj, peak_tilt_rad=0.0,
        dwell=None, dwell_s=0.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def planner() -> MotionPlanner:
    from retarget.planner.collision.world import WorldPool

    return MotionPlanner(WorldPool.build(np.zeros((0, 3)), 0.01, table_z=-1.0), Pose())


def test_a_grasp_the_last_joint_cannot_turn_to_is_taken_half_a_turn_round(planner) -> None:
    wound = pc.Q_HOME.copy()
    wound[6] = 2.85  # the hand's grasp puts the last joint 5 cm of travel from its stop
    hold = _hold(_tcp(planner, wound))
    targets, notes = wrist_turns(DemoTargets({}, (hold,)), planner.ik, pc.Q_HOME)
    assert notes[0]["turned"] and notes[0]["turned_travel_rad"] < notes[0]["travel_rad"] - 0.5
    turned = targets.holds[0]
    R0, R1 = (
        hold.T_world_tcp_at_contact.rotation_matrix(),
        turned.T_world_tcp_at_contact.rotation_matrix(),
    )
    np.testing.assert_allclose(R1[:, 2], R0[:, 2], atol=1e-9)  # same approach
    np.testing.assert_allclose(R1[:, :2], -R0[:, :2], atol=1e-9)  # fingers swapped
    np.testing.assert_allclose(
        turned.T_world_tcp_at_contact.position, hold.T_world_tcp_at_contact.position
    )
    assert len(turned.tcp_reach_path) == len(hold.tcp_reach_path)
    for a, b in zip(turned.tcp_reach_path, hold.tcp_reach_path, strict=True):
        assert np.allclose(
            Pose.from_array(a).as_matrix(), (Pose.from_array(b) @ HALF_TURN).as_matrix()
        )
    np.testing.assert_array_equal(turned.object_path, hold.object_path)  # the object is as shown


def test_a_grasp_at_the_arm_s_natural_posture_keeps_the_hand_s_sign(planner) -> None:
    hold = _hold(_tcp(planner, pc.Q_HOME))
    targets, notes = wrist_turns(DemoTargets({}, (hold,)), planner.ik, pc.Q_HOME)
    assert not notes[0]["turned"]
    assert targets.holds[0] is hold


def test_the_travel_counts_a_missed_pose_and_a_joint_stop_against_it(planner) -> None:
    home = _tcp(planner, pc.Q_HOME)
    assert travel_rad(planner.ik, pc.Q_HOME, [home.as_matrix()]) < 1e-3  # already there
    far = Pose(home.position + [2.0, 0.0, 0.0], home.quat_wxyz)  # out of reach
    assert travel_rad(planner.ik, pc.Q_HOME, [home.as_matrix(), far.as_matrix()]) > 20.0
    stop = pc.Q_HOME.copy()
    stop[0] = pc.Q_MAX[0] - 0.05  # the base joint 5 cm from its stop
    assert travel_rad(planner.ik, stop, [_tcp(planner, stop).as_matrix()]) >= 0.99


def test_half_turned_twice_is_the_hold_again(planner) -> None:
    hold = _hold(_tcp(planner, pc.Q_HOME))
    back = half_turned(half_turned(hold))
    assert np.allclose(
        back.T_world_tcp_at_contact.as_matrix(), hold.T_world_tcp_at_contact.as_matrix()
    )


def test_wrist_turns_can_be_switched_off_in_the_config() -> None:
    from retarget.coordinator.config import MotionConfig

    assert MotionConfig().wrist_turns
    assert not MotionConfig(wrist_turns=False).wrist_turns  # a boolean, not a positive number
    with pytest.raises(ValueError, match="lift_m"):
        MotionConfig(lift_m=0.0)
