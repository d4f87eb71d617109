"""Unplanned contact: another object touched by the robot or by the held object."""

from __future__ import annotations

import mujoco
import pytest

from retarget.bench.tasks import task_env
from retarget.coordinator.checks import unplanned_contacts


@pytest.fixture(scope="module")
def env():
    env = task_env("mug_on_plate")
    yield env
    env.close()


def test_objects_resting_on_the_table_or_each_other_are_not_unplanned_contacts(env):
    env.reset(seed=0)
    assert unplanned_contacts(env.view, "mug") == []
    assert unplanned_contacts(env.view, "plate") == []


def test_an_object_inside_the_gripper_is_an_unplanned_contact(env):
    env.reset(seed=0)
    adr = env.compiled.object_qpos_adr["mug"]
    tcp = env.view.tcp_pose()
    env.data.qpos[adr : adr + 3] = tcp.position + [0.0, 0.0, -0.02]  # the hand in the mug
    mujoco.mj_forward(env.model, env.data)
    assert unplanned_contacts(env.view, "plate") == ["mug"]
    assert unplanned_contacts(env.view, "mug") == []  # touching the held object is planned
