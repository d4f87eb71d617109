"""The demonstration's own goal as a task: goals read off the tracks, the predicate, bad input."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401 (registers the ids)
from demobridge_env.demo import Demo
from demobridge_env.demo_io import save_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError, InvalidDemoError
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import save_scene
from tasks.cup_stack import CupStack
from tasks.demo_goal import DemoGoal
from tasks.demo_goal_types import DemoGoalTolerances
from tasks.goal_geometry import heading_error_rad, symmetric_about_z
from tasks.mug_on_plate import MugOnPlate
from tasks.pour_milk import PourMilk
from tasks.synthetic.demos import noisy_synthetic_demo, synthetic_demo


@pytest.fixture(scope="module")
def mug_case() -> tuple:
    demo, truth = noisy_synthetic_demo("mug_on_plate", 4)
    return MugOnPlate().scene(), demo, truth


def _shifted(demo: Demo, name: str, offset: np.ndarray) -> Demo:
    poses = dict(demo.object_poses)
    moved = poses[name].copy()
    moved[:, :3] += offset
    poses[name] = moved
    return replace(demo, object_poses=poses)


def test_goal_is_where_the_person_left_the_object(mug_case) -> None:
    spec, demo, truth = mug_case
    task = DemoGoal.from_demo(spec, demo)
    assert [g.name for g in task.goals] == ["mug"]
    goal = task.goals[0]
    assert np.linalg.norm(goal.T_world_goal.position - truth.T_world_object_target.position) < 0.02
    assert goal.air is None  # a pick and place holds no pose in the air
    assert not goal.symmetric  # the mug's handle makes its heading matter
    assert "mug" in task.info.description and "cm away" in task.info.description


def test_a_pour_adds_a_pose_held_in_the_air() -> None:
    demo, _ = synthetic_demo("pour_milk", 2)
    task = DemoGoal.from_demo(PourMilk().scene(), demo)
    air = task.goals[0].air
    assert air is not None
    tilt = np.rad2deg(np.arccos(air.T_world_object.rotation_matrix()[2, 2]))
    assert tilt > 80  # the demo pours at 95-105 deg
    assert 0 < air.hold_s < air.demonstrated_s
    assert "tilt it" in task.info.description


def test_symmetry_about_the_up_axis() -> None:
    cups = CupStack().scene()
    assert symmetric_about_z(cups.object("cup_large"))
    assert not symmetric_about_z(MugOnPlate().scene().object("mug"))
    assert not symmetric_about_z(PourMilk().scene().object("carton"))


def test_heading_error_ignores_tilt_and_measures_yaw() -> None:
    base = Pose()
    yawed = Pose(quat_wxyz=np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)]))
    assert heading_error_rad(yawed, base) == pytest.approx(0.6, abs=1e-6)
    tilted = Pose(quat_wxyz=np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0]))
    assert heading_error_rad(tilted, base) == pytest.approx(0.0, abs=1e-6)


def _env_at(task: DemoGoal, mug_pose: Pose) -> bool:
    env = DemoBridgeEnv(task)
    _, info = env.reset(seed=0, options={"object_poses": {"mug": mug_pose.as_array()}})
    for _ in range(5):  # at rest after settling
        _, _, _, _, info = env.step(np.concatenate([env.robot_q(), [0.0]]).astype(np.float32))
    env.close()
    return bool(info["is_success"])


def test_success_needs_the_goal_pose_and_heading(mug_case) -> None:
    spec, demo, _ = mug_case
    task = DemoGoal.from_demo(spec, demo)
    goal = task.goals[0].T_world_goal
    assert _env_at(task, goal)
    assert not _env_at(task, task.starts["mug"])
    turn = Pose(quat_wxyz=np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]))
    assert not _env_at(task, Pose(goal.position, (turn @ goal).quat_wxyz))  # 90 deg off
    looser = DemoGoal.from_demo(spec, demo, DemoGoalTolerances(yaw_rad=np.pi))
    assert _env_at(looser, Pose(goal.position, (turn @ goal).quat_wxyz))
    off = Pose(goal.position + np.array([0.05, 0.0, 0.0]), goal.quat_wxyz)
    assert not _env_at(task, off)


def test_air_goal_progress_survives_a_snapshot() -> None:
    demo, _ = synthetic_demo("pour_milk", 2)
    task = DemoGoal.from_demo(PourMilk().scene(), demo)
    env = DemoBridgeEnv(task)
    env.reset(seed=0)
    fresh = env.get_state()
    task.restore_memory((0.2, 1.0))  # as if the pour had been held
    held = env.get_state()
    assert held.task_memory == (0.2, 1.0) and task.air_goals_met()
    env.set_state(fresh)
    assert not task.air_goals_met()
    env.set_state(held)
    assert task.air_goals_met()
    env.close()


def test_bad_demos_get_errors_that_name_the_problem(mug_case) -> None:
    spec, demo, _ = mug_case
    with pytest.raises(InvalidDemoError, match="from where the scene puts it"):
        DemoGoal.from_demo(spec, _shifted(demo, "mug", np.array([0.1, 0.0, 0.0])))
    with pytest.raises(InvalidDemoError, match="below the table"):
        DemoGoal.from_demo(spec, _shifted(demo, "mug", np.array([0.0, 0.0, -0.3])))
    still = dict(demo.object_poses)
    still["mug"] = np.repeat(demo.object_poses["mug"][:1], demo.num_frames, axis=0)
    with pytest.raises(InvalidDemoError, match="nothing moves"):
        DemoGoal.from_demo(spec, replace(demo, object_poses=still))
    no_mug = replace(spec, objects=tuple(o for o in spec.objects if o.name != "mug"))
    with pytest.raises(InvalidDemoError, match="not in the scene"):
        DemoGoal.from_demo(no_mug, demo)
    static = replace(
        spec,
        objects=tuple(replace(o, graspable=False) if o.name == "mug" else o for o in spec.objects),
    )
    with pytest.raises(InvalidDemoError, match="static in the scene"):
        DemoGoal.from_demo(static, demo)


def test_scene_env_takes_a_demo(tmp_path, mug_case) -> None:
    spec, demo, _ = mug_case
    save_scene(spec, tmp_path / "scene.yaml")
    save_demo(demo, tmp_path / "demo.npz")
    env = gym.make(
        "demobridge/Scene-v0", scene=str(tmp_path / "scene.yaml"), demo=str(tmp_path / "demo.npz")
    )
    _, info = env.reset(seed=0)
    assert info["is_success"] is False
    assert "mug" in env.unwrapped.task_description  # type: ignore[attr-defined]
    env.close()
    with pytest.raises(DemoBridgeError, match="unknown goal tolerance"):
        gym.make(
            "demobridge/Scene-v0", scene=str(tmp_path / "scene.yaml"),
            demo=str(tmp_path / "demo.npz"), goal_tolerances={"nope": 1.0},
        )  # fmt: skip
