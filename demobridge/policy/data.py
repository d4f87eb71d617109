"""Training windows from an exported LeRobot dataset: observation histories and action chunks.

The dataset is read through LeRobot's own ``LeRobotDataset`` (the training read path a user
has), then held in memory as arrays: a state-only dataset of 1,000 episodes of 400 frames is
about 30 MB, and slicing arrays is far cheaper than ``__getitem__`` per frame.

Frame ``t`` of an episode gives the input ``o[t-h+1..t]`` (the first frame repeated before the
episode starts) and the target ``a[t..t+H-1]`` (the last action repeated after it ends: the
arm holds still), where ``o`` is ``observation.state`` followed by
``observation.environment_state`` with each quaternion's sign made canonical (``qw >= 0``), so
that ``q`` and ``-q``, the same orientation, are one input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError

STATE = "observation.state"
ENV_STATE = "observation.environment_state"
ACTION = "action"
POSE_WIDTH = 7  # xyz + wxyz per object in the environment state
STATE_DIM = 8  # observation.state: 7 joint angles, then the gripper opening


def canonical_observation(
    state: NDArray[np.floating], env_state: NDArray[np.floating]
) -> NDArray[np.float32]:
    """``state`` and ``env_state`` (..., 7K) as one vector, each quaternion with ``qw >= 0``."""
    poses = np.array(env_state, dtype=np.float32).reshape(*env_state.shape[:-1], -1, POSE_WIDTH)
    flip = np.where(poses[..., 3:4] < 0, -1.0, 1.0).astype(np.float32)
    poses[..., 3:] *= flip
    flat = poses.reshape(*env_state.shape[:-1], -1)
    return np.concatenate([np.asarray(state, np.float32), flat], axis=-1)


@dataclass(frozen=True)
class EpisodeArrays:
    """Every frame of some episodes: observations (N, D), actions (N, A), and where each
    episode starts and ends in them."""

    observations: NDArray[np.float32]
    actions: NDArray[np.float32]
    starts: NDArray[np.int64]  # (E,) first frame of each episode
    ends: NDArray[np.int64]  # (E,) one past its last frame
    episode_ids: NDArray[np.int64]  # (E,) the dataset's episode_index of each
    # (N, k): subtracted from the first k values of every action of the chunk a frame starts
    # (relative actions: the joint angles at the frame); None for absolute actions
    offsets: NDArray[np.float32] | None = None

    @property
    def num_episodes(self) -> int:
        return len(self.starts)

    @property
    def num_frames(self) -> int:
        return int(self.observations.shape[0])

    def subset(self, episode_ids: Sequence[int]) -> EpisodeArrays:
        """The given episodes (by dataset episode index), in the order given."""
        where = {int(e): i for i, e in enumerate(self.episode_ids)}
        missing = [int(e) for e in episode_ids if int(e) not in where]
        if missing:
            raise DemoBridgeError(f"episodes {missing[:10]} are not in the dataset")
        obs, act, starts, ends = [], [], [], []
        n = 0
        for e in episode_ids:
            i = where[int(e)]
            lo, hi = int(self.starts[i]), int(self.ends[i])
            obs.append(self.observations[lo:hi])
            act.append(self.actions[lo:hi])
            starts.append(n)
            n += hi - lo
            ends.append(n)
        return EpisodeArrays(
            np.concatenate(obs), np.concatenate(act), np.array(starts), np.array(ends),
            np.asarray(list(episode_ids), dtype=np.int64),
        )  # fmt: skip

    def windows(
        self, frames: NDArray[np.int64], history: int, chunk: int
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(inputs (B, history, D), targets (B, chunk, A)) for global frame indices."""
        episode = np.searchsorted(self.ends, frames, side="right")
        lo, hi = self.starts[episode], self.ends[episode] - 1
        past = np.clip(frames[:, None] - np.arange(history - 1, -1, -1), lo[:, None], None)
        future = np.clip(frames[:, None] + np.arange(chunk), None, hi[:, None])
        targets = self.actions[future]
        if self.offsets is not None:
            k = self.offsets.shape[1]
            targets = targets.copy()
            targets[..., :k] -= self.offsets[frames][:, None, :]
        return self.observations[past], targets


def load_episodes(root: Path, repo_id: str | None = None) -> EpisodeArrays:
    """Every episode of the LeRobot dataset at ``root`` (state-only features are enough)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if not (Path(root) / "meta" / "info.json").is_file():
        raise DemoBridgeError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    dataset = LeRobotDataset(repo_id or f"local/{Path(root).name}", root=root)
    features = dataset.meta.features
    missing = [k for k in (STATE, ENV_STATE, ACTION) if k not in features]
    if missing:
        raise DemoBridgeError(
            f"dataset {root} lacks {missing}: a state-based policy needs the robot state, the "
            "object poses and the actions (export with the environment state)"
        )
    table = dataset.hf_dataset.with_format("numpy")
    columns = table[:]
    episode = np.asarray(columns["episode_index"], dtype=np.int64)
    order = np.lexsort((np.asarray(columns["frame_index"]), episode))
    episode = episode[order]
    obs = canonical_observation(
        np.stack(columns[STATE])[order], np.stack(columns[ENV_STATE])[order]
    )
    actions = np.stack(columns[ACTION])[order].astype(np.float32)
    ids, starts = np.unique(episode, return_index=True)
    ends = np.append(starts[1:], len(episode))
    return EpisodeArrays(obs, actions, starts.astype(np.int64), ends.astype(np.int64), ids)
