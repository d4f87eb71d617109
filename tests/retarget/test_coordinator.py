"""The coordinator on synthetic demonstrations: end to end, backtracking, exact rollback,
bad input and demonstrations that cannot be reproduced."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError, InvalidDemoError
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec
from retarget.bench.tasks import ENV_KWARGS, TASK_ENV_IDS, task_env
from retarget.coordinator.coordinator import Coordinator
from retarget.coordinator.report import STAGES
from retarget.hand_gripper import hand_to_gripper
from retarget.rollout import replay
from retarget.stages import rollout_stages
from tasks.mug_on_plate import MugOnPlate
from tasks.synthetic.demos import noisy_synthetic_demo as synthetic_demo

FEASIBLE_SEED = 0
SIDE_GRASP_SEED = 3  # a side grasp, the hand coming in from the far (+x) side


@pytest.fixture(scope="module")
def mug_env():
    env = task_env("mug_on_plate")
    yield env
    env.close()


@pytest.fixture(scope="module")
def judge_env():
    env = task_env("mug_on_plate")
    yield env
    env.close()


def _coordinator(env, seed: int = 0) -> Coordinator:
    return Coordinator(env, TASK_ENV_IDS["mug_on_plate"], env_kwargs=ENV_KWARGS, seed=seed)


@pytest.fixture(scope="module")
def feasible_run(mug_env):
    demo, truth = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    return _coordinator(mug_env, FEASIBLE_SEED).run(demo), truth


def test_mug_on_plate_end_to_end_gives_a_validated_rollout(feasible_run, judge_env):
    result, truth = feasible_run
    assert result.report.success, result.report.summary()
    assert result.rollout.validated and result.rollout.success
    assert result.report.committed_steps == result.rollout.num_steps > 0
    # An independent judge, on the simulator alone, agrees that every stage was reached.
    judged = rollout_stages(
        result.rollout, judge_env, truth.held_object, truth.T_world_object_target
    )
    assert all(judged.reached[s] for s in STAGES), judged.reason


def test_rollout_replays_exactly_from_its_initial_state(feasible_run, judge_env):
    result, _ = feasible_run
    agent, successes = replay(result.rollout, judge_env)
    assert np.abs(agent - result.rollout.agent_pos).max() < 1e-9
    assert successes == result.rollout.successes.tolist()


def test_report_lists_every_attempt_with_an_outcome(feasible_run):
    result, _ = feasible_run
    report = result.report.to_dict()
    assert report["format_version"] == 1
    assert [a["phase"].split()[0] for a in report["attempts"]][-3:] == [
        "grasp",
        "transport",
        "release",
    ]
    assert all(a["outcome"] for a in report["attempts"])
    assert report["stages"] == dict.fromkeys(STAGES, True)


class WalledMugOnPlate(MugOnPlate):
    """MugOnPlate with a static wall right where the demonstrated gripper comes from."""

    def __init__(self, wall_xy: np.ndarray) -> None:
        super().__init__()
        self.wall_xy = wall_xy

    def scene(self) -> SceneSpec:
        base = super().scene()
        wall = ObjectSpec(
            name="wall",
            parts=(PartSpec("box", (0.005, 0.07, 0.05), T_object_part=Pose([0.0, 0.0, 0.05])),),
            T_world_object=Pose(np.append(self.wall_xy, 0.0)),
            mass_kg=1.0,
            graspable=False,
        )
        return replace(base, objects=(*base.objects, wall))


@pytest.mark.slow
def test_infeasible_demonstrated_grasp_backtracks_to_next_candidate():
    demo, truth = synthetic_demo("mug_on_plate", SIDE_GRASP_SEED)
    assert truth.grasp_style == "side"
    g = truth.grasp_frame["mug"]
    T_tcp = hand_to_gripper(truth.demo.hand_keypoints[g : g + 1]).T_world_tcp[0]
    approach_xy = T_tcp[:2, 2] / np.linalg.norm(T_tcp[:2, 2])
    mug_xy = truth.demo.object_poses["mug"][g, :2]
    # The demonstrated gripper would come in through where the wall now stands.
    env = DemoBridgeEnv(WalledMugOnPlate(mug_xy - 0.09 * approach_xy), terminate_on_success=False)
    result = Coordinator(env, "test/WalledMugOnPlate", seed=SIDE_GRASP_SEED).run(demo)
    grasps = [a for a in result.report.attempts if a.phase.startswith("grasp")]
    assert grasps[0].outcome in ("plan_failed", "check_failed"), result.report.summary()
    assert grasps[-1].outcome == "committed"
    assert "candidate 1 " in grasps[0].option and "candidate 1 " not in grasps[-1].option
    assert result.report.success, result.report.summary()
    # Nothing of the failed attempts is left in the rollout: it replays exactly.
    agent, _ = replay(result.rollout, env)
    assert np.abs(agent - result.rollout.agent_pos).max() < 1e-9


def test_failed_attempt_restores_the_exact_prior_state(mug_env):
    coordinator = _coordinator(mug_env)
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    coordinator.run(demo)  # builds the executor on a live env
    executor = coordinator._exec
    before = executor.checkpoint()
    steps_before = len(executor.recorder)
    executor.set_gripper(1.0, 0.5, "probe")
    executor.hold(0.5, "probe")
    assert not np.array_equal(mug_env.get_state().physics, before.state.physics)
    executor.restore(before)
    assert np.array_equal(mug_env.get_state().physics, before.state.physics)
    assert len(executor.recorder) == steps_before
    assert executor.gripper == before.gripper


def test_unreachable_object_gives_a_structured_failure(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    far = {k: v.copy() for k, v in demo.object_poses.items()}
    far["mug"][:, 0] += 0.5  # the whole demonstration moved to the table's far edge
    shifted = replace(demo, object_poses=far, hand_keypoints=demo.hand_keypoints + [0.5, 0, 0])
    coordinator = _coordinator(mug_env)
    result = coordinator.run(shifted)
    report = result.report
    assert not report.success and not result.rollout.validated
    assert report.failure and "grasp" in report.failure
    assert 0 < len(report.attempts) <= coordinator.config.retries.max_attempts
    assert all(a.outcome != "committed" for a in report.attempts)
    assert all(a.reason for a in report.attempts)


def test_demo_with_nans_in_valid_frames_is_rejected(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    keypoints = demo.hand_keypoints.copy()
    valid = np.flatnonzero(demo.hand_valid)[:3]
    keypoints[valid] = np.nan
    with pytest.raises(InvalidDemoError, match="non-finite"):
        _coordinator(mug_env).run(replace(demo, hand_keypoints=keypoints))


def test_demo_with_mismatched_lengths_is_rejected(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    with pytest.raises(InvalidDemoError, match="wrist_pose"):
        _coordinator(mug_env).run(replace(demo, wrist_pose=demo.wrist_pose[:-5]))


def test_demo_object_not_in_scene_is_rejected(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    poses = {"teapot" if k == "mug" else k: v for k, v in demo.object_poses.items()}
    valid = {"teapot" if k == "mug" else k: v for k, v in demo.object_valid.items()}
    with pytest.raises(InvalidDemoError, match=r"teapot.*not in the scene"):
        _coordinator(mug_env).run(replace(demo, object_poses=poses, object_valid=valid))


def test_demo_with_every_frame_invalid_is_rejected(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    none = np.zeros(demo.num_frames, dtype=bool)
    with pytest.raises(InvalidDemoError, match="no valid frame"):
        _coordinator(mug_env).run(replace(demo, hand_valid=none))


def test_demo_without_a_grasp_is_rejected(mug_env):
    demo, _ = synthetic_demo("mug_on_plate", FEASIBLE_SEED)
    still = {k: np.repeat(v[:1], demo.num_frames, axis=0) for k, v in demo.object_poses.items()}
    with pytest.raises(DemoBridgeError, match="no grasp found"):
        _coordinator(mug_env).run(replace(demo, object_poses=still))


def test_a_less_tilted_pause_keeps_the_object_top_in_place(mug_env):
    from tasks.poses import tilt_rad

    coordinator = _coordinator(mug_env)
    half = np.deg2rad(100.0) / 2  # tipped 100 deg about x, as in a pour
    pose = Pose(np.array([0.5, 0.0, 0.2]), np.array([np.cos(half), np.sin(half), 0.0, 0.0]))
    less = coordinator._untilted("mug", pose, 15.0)
    top = np.array([[0.0, 0.0, coordinator._hull("mug").vertices[:, 2].max()]])
    assert np.allclose(pose.transform_points(top), less.transform_points(top), atol=1e-9)
    assert np.isclose(np.rad2deg(tilt_rad(pose) - tilt_rad(less)), 15.0, atol=1e-6)
