"""A state-based behaviour-cloning policy with observation history and action chunking.

The network maps the last ``history`` observations (robot state and object poses, normalised)
to the next ``chunk`` actions, as ACT and robomimic's BC-RNN do on state: predicting a chunk
makes the policy commit to a motion instead of averaging between neighbouring ones, and the
executed action is the temporal ensemble of every chunk that covers the current step (ACT's
exponential weights, the oldest prediction weighted most). The gripper command is binarised at
0.5 after ensembling, so the fingers never stop half-closed.

Two choices matter most for how far the policy generalises from few episodes:

- ``features="tcp"`` adds what the arm would otherwise have to learn forward kinematics for:
  the gripper's pose (forward kinematics of the joint angles) and every object's position
  relative to it (``demobridge.policy.features``);
- ``relative_actions=True`` predicts each chunk's arm targets as offsets from the joint angles
  it was predicted at (the gripper command stays absolute), so one motion learnt from one start
  applies from its neighbours;
- ``action_space="tcp"`` predicts where the gripper should be (position, relative with
  ``relative_actions``, and a 6-D rotation) instead of joint targets, and turns the ensembled
  pose into joint targets by differential IK from the last command (the env's own
  ``ee_delta_pose`` controller, mink on the MJCF). Retargeted episodes can reach one grasp in
  very different arm configurations (the Panda's redundancy); the gripper's path does not
  depend on them.

Trains in minutes on two CPU cores: about 6 ms per batch of 256 on one core of this machine.

    policy = train_chunk_policy(load_episodes(root), ChunkConfig(steps=20_000))
    policy.reset(); action = policy.act(obs)  # obs as DemoBridgeEnv returns it
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from demobridge.policy.data import EpisodeArrays, canonical_observation
from demobridge.policy.features import (
    ACTION_SPACES,
    ARM,
    FEATURES,
    TCP_POSITION,
    policy_features,
    rotation_from_6d,
    tcp_actions,
    tcp_positions,
)
from demobridge_env.errors import InvalidConfigError

GRIPPER = -1  # the gripper command is the action's last value


@dataclass(frozen=True)
class ChunkConfig:
    """Network, training and execution settings of the chunked policy."""

    history: int = 2  # observations in the input
    chunk: int = 16  # actions predicted per call
    width: int = 256
    depth: int = 3  # hidden layers
    steps: int = 20_000  # gradient steps
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    input_noise: float = 0.02  # std of Gaussian noise on normalised inputs while training
    ensemble_decay: float = 0.1  # ACT's m: weight exp(-m * i), i = 0 the oldest prediction
    features: str = "tcp"  # "raw": state and poses as recorded; "tcp": plus the gripper's frame
    relative_actions: bool = True  # arm targets as offsets from the current joint angles
    action_space: str = "tcp"  # "tcp": gripper pose targets, then IK; "joint": joint targets
    seed: int = 0

    def __post_init__(self) -> None:
        problems = [
            f"{k} must be >= 1, got {getattr(self, k)}"
            for k in ("history", "chunk", "width", "depth", "steps", "batch_size")
            if int(getattr(self, k)) < 1
        ]
        problems += [
            f"{k} must be finite and >= 0, got {getattr(self, k)}"
            for k in ("lr", "weight_decay", "input_noise", "ensemble_decay")
            if not (np.isfinite(getattr(self, k)) and getattr(self, k) >= 0)
        ]
        if self.action_space not in ACTION_SPACES:
            problems.append(
                f"unknown action_space {self.action_space!r}; valid: {', '.join(ACTION_SPACES)}"
            )
        if self.features not in FEATURES:
            problems.append(f"unknown features {self.features!r}; valid: {', '.join(FEATURES)}")
        if problems:
            raise InvalidConfigError("invalid policy config: " + "; ".join(problems))


class ChunkNet(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, config: ChunkConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim * config.history
        for _ in range(config.depth):
            layers += [nn.Linear(width, config.width), nn.LayerNorm(config.width), nn.GELU()]
            width = config.width
        layers.append(nn.Linear(width, act_dim * config.chunk))
        self.body = nn.Sequential(*layers)
        self.obs_dim, self.chunk, self.act_dim = obs_dim, config.chunk, act_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.body(x.flatten(1))
        return out.view(-1, self.chunk, self.act_dim)


@dataclass
class Normalisation:
    obs_mean: NDArray[np.float32]
    obs_std: NDArray[np.float32]
    act_mean: NDArray[np.float32]
    act_std: NDArray[np.float32]

    @classmethod
    def fit(cls, data: EpisodeArrays, chunk: int, rng: np.random.Generator) -> Normalisation:
        """Input statistics over every frame; target statistics over the action chunks the
        network is trained to predict (relative ones, when the data has offsets)."""

        def stats(x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
            return x.mean(0), np.maximum(x.std(0), 1e-3).astype(np.float32)

        frames = rng.choice(data.num_frames, size=min(data.num_frames, 20_000), replace=False)
        _, targets = data.windows(np.sort(frames), 1, chunk)
        return cls(*stats(data.observations), *stats(targets.reshape(-1, targets.shape[-1])))


class ChunkPolicy:
    """The trained network and its normalisation, executed with temporal ensembling."""

    def __init__(self, net: ChunkNet, norm: Normalisation, config: ChunkConfig) -> None:
        self.net, self.norm, self.config = net.eval(), norm, config
        self.losses: list[float] = []
        self._ik: Any = None  # the IK controller (tcp actions), made on first use
        self.reset()

    def reset(self) -> None:
        """Call at the start of every episode."""
        self._history: list[NDArray[np.float32]] = []
        self._chunks: list[tuple[int, NDArray[np.float32]]] = []  # (start step, chunk)
        self._t = 0
        self._q_cmd: NDArray[np.float64] | None = None  # the last joint command (tcp actions)

    def act(self, obs: dict[str, Any]) -> NDArray[np.float32]:
        raw = canonical_observation(obs["agent_pos"], obs["environment_state"])
        o = policy_features(raw[None], self.config.features)[0]
        o = (o - self.norm.obs_mean) / self.norm.obs_std
        self._history = (self._history or [o] * self.config.history)[1:] + [o]
        with torch.no_grad():
            x = torch.from_numpy(np.stack(self._history)[None].astype(np.float32))
            chunk = self.net(x)[0].numpy() * self.norm.act_std + self.norm.act_mean
        tcp = self.config.action_space == "tcp"
        if self.config.relative_actions:
            if tcp:
                chunk[:, TCP_POSITION] += tcp_positions(raw[None])[0]
            else:
                chunk[:, ARM] += raw[ARM]
        t, h = self._t, self.config.chunk
        self._chunks = [(s, c) for s, c in self._chunks if s + h > t] + [(t, chunk)]
        preds = np.stack([c[t - s] for s, c in self._chunks])  # the oldest first
        w = np.exp(-self.config.ensemble_decay * np.arange(len(preds)))
        action = (w[:, None] * preds).sum(0) / w.sum()
        gripper = 1.0 if action[GRIPPER] >= 0.5 else 0.0
        self._t += 1
        if tcp:
            return np.append(self._joint_targets(action, raw), gripper).astype(np.float32)
        action[GRIPPER] = gripper
        return action.astype(np.float32)

    def _joint_targets(self, action: NDArray[np.float32], raw: NDArray[np.float32]) -> Any:
        """Joint targets that put the gripper at the predicted pose, by IK from the last
        command (the measured joint angles at the first step)."""
        import mink

        from demobridge_env.control import EeDeltaPose, ee_delta_between

        if self._ik is None:
            self._ik = EeDeltaPose(control_dt_s=0.05)  # the step only bounds its actions
        q_cmd = raw[ARM].astype(np.float64) if self._q_cmd is None else self._q_cmd
        rotation = mink.SO3.from_matrix(rotation_from_6d(action[3:9]))
        target = mink.SE3.from_rotation_and_translation(
            rotation, action[TCP_POSITION].astype(np.float64)
        )
        delta = ee_delta_between(self._ik.tcp_pose(q_cmd), target)
        self._q_cmd = self._ik.joint_targets(delta, q_cmd)
        return self._q_cmd

    def save(self, path: Path) -> None:
        """One file: the weights, the normalisation and the config."""
        torch.save(
            {
                "config": asdict(self.config),
                "norm": {k: v.tolist() for k, v in asdict(self.norm).items()},
                "state_dict": self.net.state_dict(),
                "dims": [self.net.obs_dim, self.net.act_dim],
            },
            path,
        )

    @classmethod
    def load(cls, path: Path) -> ChunkPolicy:
        saved = torch.load(path, weights_only=True)
        config = ChunkConfig(**saved["config"])
        obs_dim, act_dim = (int(v) for v in saved["dims"])
        net = ChunkNet(obs_dim, act_dim, config)
        net.load_state_dict(saved["state_dict"])
        norm = Normalisation(**{k: np.asarray(v, np.float32) for k, v in saved["norm"].items()})
        return cls(net, norm, config)


def train_chunk_policy(
    data: EpisodeArrays,
    config: ChunkConfig,
    progress: Callable[[int, float], None] | None = None,
) -> ChunkPolicy:
    """Fit the policy to every frame of ``data`` (L1 on the normalised action chunk)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    data = training_arrays(data, config)
    norm = Normalisation.fit(data, config.chunk, rng)
    obs_dim, act_dim = data.observations.shape[1], data.actions.shape[1]
    net = ChunkNet(obs_dim, act_dim, config)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, config.lr, total_steps=config.steps)
    obs = (data.observations - norm.obs_mean) / norm.obs_std
    normed = EpisodeArrays(obs, data.actions, data.starts, data.ends, data.episode_ids,
                           data.offsets)  # fmt: skip
    losses: list[float] = []
    net.train()
    for step in range(config.steps):
        frames = rng.integers(0, data.num_frames, size=config.batch_size)
        inputs, targets = normed.windows(frames, config.history, config.chunk)
        x = torch.from_numpy(inputs)
        y = torch.from_numpy((targets - norm.act_mean) / norm.act_std)
        if config.input_noise:
            x = x + config.input_noise * torch.randn_like(x)
        loss = nn.functional.l1_loss(net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.item()))
        if progress is not None:
            progress(step, losses[-1])
    policy = ChunkPolicy(net, norm, config)
    policy.losses = losses
    return policy


def training_arrays(data: EpisodeArrays, config: ChunkConfig) -> EpisodeArrays:
    """The episodes as the network sees them: its features, and (with relative actions) each
    action's arm targets minus the joint angles of the frame that predicts it.

    A relative chunk is predicted at frame ``t`` for frames ``t..t+H-1``, all relative to
    ``q_t``; so the target is stored per (frame, chunk offset): ``windows`` returns
    ``a[t+k] - q[t]`` through ``EpisodeArrays.offsets``.
    """
    features = policy_features(data.observations, config.features)
    actions, offsets = data.actions, None
    if config.action_space == "tcp":
        actions = tcp_actions(data.actions)
        if config.relative_actions:
            offsets = tcp_positions(data.observations)
    elif config.relative_actions:
        offsets = data.observations[:, ARM]
    return EpisodeArrays(features, actions, data.starts, data.ends, data.episode_ids, offsets)


def config_json(config: ChunkConfig) -> str:
    return json.dumps(asdict(config), sort_keys=True)
