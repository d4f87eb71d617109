"""Write rollouts with LeRobot's writer, read them back with LeRobot's loader, compare."""

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from demobridge_env.env import EnvState
from export import export_rollouts, load_provenance
from retarget.rollout import Rollout

CAMERAS = ["front", "stereo_left"]
SIZE = (64, 64)


def _rendered(rollout: Rollout, t: int, camera: str) -> np.ndarray:
    env: Any = rollout.make_env(obs_type="pixels_agent_pos", cameras=[camera], image_size=SIZE)
    env.unwrapped.set_state(rollout.state(t))
    image = env.unwrapped.observe()["pixels"][camera]
    env.close()
    return image.astype(np.float64)


def _decoded(dataset: LeRobotDataset, index: int, camera: str) -> np.ndarray:
    chw = dataset[index][f"observation.images.{camera}"].numpy()  # float in [0, 1]
    return np.transpose(chw, (1, 2, 0)) * 255.0


@pytest.fixture(scope="module")
def exported(short_rollouts: list[Rollout], tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("rt") / "dataset"
    report = export_rollouts(
        short_rollouts, "local/rt", root, CAMERAS, image_size=SIZE, progress=False
    )
    assert report.episodes_written == 2
    return root


def test_export_then_load_roundtrip(exported: Path, short_rollouts: list[Rollout]) -> None:
    dataset = LeRobotDataset("local/rt", root=exported)
    assert dataset.meta.total_episodes == len(short_rollouts)
    assert len(dataset) == sum(r.num_steps for r in short_rollouts)
    assert list(dataset.meta.tasks.index) == [short_rollouts[0].task_description]
    assert dataset.fps == round(1 / short_rollouts[0].control_dt)
    index = 0
    for episode, rollout in enumerate(short_rollouts):
        for t in range(rollout.num_steps):
            item = dataset[index]
            assert int(item["episode_index"]) == episode
            assert int(item["frame_index"]) == t
            assert item["task"] == rollout.task_description
            np.testing.assert_allclose(
                item["observation.state"].numpy(), rollout.agent_pos[t], atol=1e-6
            )
            np.testing.assert_allclose(
                item["observation.environment_state"].numpy(),
                rollout.environment_state[t],
                atol=1e-6,
            )
            np.testing.assert_allclose(item["action"].numpy(), rollout.actions[t], atol=1e-6)
            assert float(item["next.reward"]) == pytest.approx(rollout.rewards[t])
            assert bool(item["next.success"]) == bool(rollout.successes[t])
            index += 1


def test_every_feature_has_names(exported: Path, short_rollouts: list[Rollout]) -> None:
    features = LeRobotDataset("local/rt", root=exported).meta.features
    keys = ["observation.state", "observation.environment_state", "action", "next.reward"]
    for key in [*keys, "next.success", *(f"observation.images.{c}" for c in CAMERAS)]:
        names = features[key]["names"]
        assert names and len(names) == (3 if "images" in key else features[key]["shape"][0])
    assert features["observation.state"]["names"][:7] == [f"joint{i}" for i in range(1, 8)]
    objects = short_rollouts[0].object_names
    env_names = features["observation.environment_state"]["names"]
    assert len(env_names) == 7 * len(objects)
    assert [n.split(".")[0] for n in env_names[::7]] == list(objects)


def test_images_decode_to_the_rendered_frames(
    exported: Path, short_rollouts: list[Rollout]
) -> None:
    dataset = LeRobotDataset("local/rt", root=exported)
    rollout = short_rollouts[1]
    first = short_rollouts[0].num_steps  # dataset index of episode 1, frame 0
    for camera in CAMERAS:
        for t in (0, rollout.num_steps - 1):
            decoded = _decoded(dataset, first + t, camera)
            own = _rendered(rollout, t, camera)
            psnr = 10 * np.log10(255.0**2 / np.mean((decoded - own) ** 2))
            assert psnr > 30.0, f"{camera} frame {t}: PSNR {psnr:.1f} dB"
        # and not some other frame: the last decoded frame is nearer its own render than frame 0's
        last = _decoded(dataset, first + rollout.num_steps - 1, camera)
        err_own = np.abs(last - _rendered(rollout, rollout.num_steps - 1, camera)).mean()
        err_first = np.abs(last - _rendered(rollout, 0, camera)).mean()
        assert err_own < err_first


def test_provenance_sidecar_lists_each_episode(
    exported: Path, short_rollouts: list[Rollout]
) -> None:
    records = load_provenance(exported)
    assert [r["episode_index"] for r in records] == [0, 1]
    for record, rollout in zip(records, short_rollouts, strict=True):
        assert record["reset_seed"] == rollout.reset_seed
        assert record["provenance"] == rollout.provenance
        assert record["num_frames"] == rollout.num_steps
        np.testing.assert_array_equal(record["initial_physics"], rollout.physics[0])


def test_replaying_exported_actions_reproduces_states_and_success(
    rollouts: list[Rollout], tmp_path: Path
) -> None:
    root = tmp_path / "dataset"
    export_rollouts(rollouts[:1], "local/replay", root, [], progress=False)
    dataset = LeRobotDataset("local/replay", root=root)
    record = load_provenance(root)[0]
    frames = dataset.hf_dataset.with_format("numpy")[:]
    actions = np.asarray(frames["action"], dtype=np.float32)
    states = np.asarray(frames["observation.state"])
    successes = np.asarray(frames["next.success"], dtype=bool)
    assert successes[-1]

    env: Any = rollouts[0].make_env()
    base = env.unwrapped
    base.reset(seed=record["reset_seed"], options=record["reset_options"] or None)
    base.set_state(EnvState(np.array(record["initial_physics"]), -1.0, 0))
    replayed, replay_success = [base.observe()["agent_pos"]], []
    for action in actions:
        obs, _, _, _, info = base.step(action)
        replayed.append(obs["agent_pos"])
        replay_success.append(info["is_success"])
    env.close()
    replayed = np.array(replayed)[:-1]  # frame t holds the state before action t
    assert np.abs(replayed[:, :7] - states[:, :7]).max() < 1e-3
    assert replay_success == list(successes)
