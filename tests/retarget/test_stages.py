"""The simulator-only stage judge on a validated scripted rollout, and the phase checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demobridge.scripted_rollouts import mug_on_plate_rollout
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from retarget.bench.tasks import task_env
from retarget.coordinator.checks import moved_objects, path_deviation_m, peak_tilt_rad
from retarget.coordinator.report import STAGES
from retarget.rollout import Rollout
from retarget.stages import CLOSED, StageConfig, rollout_stages


@pytest.fixture(scope="module")
def judge_env() -> DemoBridgeEnv:
    return task_env("mug_on_plate")


@pytest.fixture(scope="module")
def scripted() -> Rollout:
    rollout = mug_on_plate_rollout(0)
    assert rollout.validated and rollout.success
    return rollout


@pytest.fixture(scope="module")
def plate_pose(judge_env: DemoBridgeEnv) -> Pose:
    judge_env.reset(seed=0)
    return judge_env.view.object_pose("plate")


def with_gripper(rollout: Rollout, command: np.ndarray) -> Rollout:
    actions = rollout.actions.copy()
    actions[:, 7] = command
    return replace(rollout, actions=actions)


def test_scripted_mug_on_plate_reaches_every_stage(scripted, judge_env, plate_pose) -> None:
    judged = rollout_stages(scripted, judge_env, "mug", plate_pose)
    assert all(judged.reached[s] for s in STAGES), judged.reason
    assert judged.reason == "" and judged.stage == STAGES[-1]


def test_a_gripper_that_never_closes_reaches_no_stage(scripted, judge_env, plate_pose) -> None:
    judged = rollout_stages(
        with_gripper(scripted, np.zeros(scripted.num_steps)), judge_env, "mug", plate_pose
    )
    assert "never closed" in judged.reason
    assert not any(judged.reached.values()) and judged.stage is None


def test_a_gripper_that_never_opens_stops_at_grasp(scripted, judge_env, plate_pose) -> None:
    closed = scripted.actions[:, 7] > CLOSED
    first_close = int(np.flatnonzero(closed)[0])
    command = np.where(np.arange(scripted.num_steps) >= first_close, 1.0, 0.0)
    judged = rollout_stages(with_gripper(scripted, command), judge_env, "mug", plate_pose)
    assert [judged.reached[s] for s in STAGES] == [True, True, False, False]
    assert "never opened" in judged.reason


def test_a_release_away_from_the_place_fails_transport(scripted, judge_env, plate_pose) -> None:
    """Judged against a place farther than ``place_xy_m`` from the plate, where the mug went."""
    far = Pose(plate_pose.position + [0.0, 3 * StageConfig().place_xy_m, 0.0])
    judged = rollout_stages(scripted, judge_env, "mug", far)
    assert [judged.reached[s] for s in STAGES] == [True, True, False, False]
    assert judged.reason.startswith("transport:") and "from the place" in judged.reason


def test_path_deviation_is_the_distance_to_the_executed_polyline() -> None:
    executed = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    cases = [
        ([[0.5, 0.2, 0.0]], 0.2),  # beside the first segment
        ([[1.3, 0.5, 0.0]], 0.3),  # beside the second segment
        ([[-0.3, 0.0, 0.4]], 0.5),  # beyond the start: to the first vertex (3-4-5)
        ([[0.5, 0.2, 0.0], [2.0, 2.0, 0.0]], np.sqrt(2.0)),  # the worst point counts
    ]
    for reference, expected in cases:
        assert path_deviation_m(np.array(reference), executed) == pytest.approx(expected)


def test_path_deviation_does_not_penalise_sparse_sampling() -> None:
    dense = np.stack([np.linspace(0, 0.3, 50), np.linspace(0, 0.1, 50), np.full(50, 0.2)], 1)
    assert path_deviation_m(dense, dense[[0, -1]]) == pytest.approx(0.0, abs=1e-12)
    single = np.array([[0.0, 0.0, 0.2]])
    assert path_deviation_m(dense, single) == pytest.approx(np.linalg.norm([0.3, 0.1]))


def test_moved_objects_names_every_other_object_moved_past_the_tolerance(judge_env) -> None:
    judge_env.reset(seed=0)
    view = judge_env.view
    now = {name: view.object_position(name) for name in ("mug", "plate")}
    before = {"mug": now["mug"] + [0.05, 0.0, 0.0], "plate": now["plate"] + [0.0, 0.0, 0.03]}
    assert moved_objects(view, before, 0.02, held="nothing") == (
        "the mug by 50 mm, the plate by 30 mm"
    )
    assert moved_objects(view, before, 0.02, held="mug") == "the plate by 30 mm"
    assert moved_objects(view, before, 0.04, held="plate") == "the mug by 50 mm"
    assert moved_objects(view, now, 0.001, held="mug") == ""


def test_peak_tilt_is_the_largest_angle_off_vertical() -> None:
    def about(axis: list[float], angle: float) -> list[float]:
        return [np.cos(angle / 2), *(np.sin(angle / 2) * np.asarray(axis))]

    quats = np.array([about([0, 0, 1], 2.0), about([1, 0, 0], 0.3), about([0, 1, 0], -0.9)])
    assert peak_tilt_rad(quats) == pytest.approx(0.9)
