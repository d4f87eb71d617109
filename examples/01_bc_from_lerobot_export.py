"""Behaviour cloning from an exported LeRobot dataset, then running the policy in the env.

1. Record scripted MugOnPlate-v0 rollouts and export them (skipped if the dataset exists).
2. Load the dataset with LeRobot into a torch DataLoader.
3. Train a small MLP from (observation.state, observation.environment_state) to action.
4. Run it closed loop with gym.make("demobridge/MugOnPlate-v0").

    .venv/bin/python examples/01_bc_from_lerobot_export.py --episodes 4 --steps 400
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch import nn

import demobridge_env  # noqa: F401  (registers the env ids)
from demobridge.scripted_rollouts import MUG_ON_PLATE, mug_on_plate_rollout
from export import export_rollouts

INPUTS = ("observation.state", "observation.environment_state")
ENV_KEYS = {"observation.state": "agent_pos", "observation.environment_state": "environment_state"}


def make_dataset(repo_id: str, root: Path, episodes: int) -> LeRobotDataset:
    if not (root / "meta" / "info.json").is_file():
        rollouts = [mug_on_plate_rollout(seed) for seed in range(episodes)]
        print(export_rollouts(rollouts, repo_id, root, cameras=[], progress=False).summary())
    return LeRobotDataset(repo_id, root=root)


class Normalizer(nn.Module):
    def __init__(self, stats: dict[str, np.ndarray]) -> None:
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(stats["mean"], dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(stats["std"], dtype=torch.float32) + 1e-3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.std + self.mean


def train(dataset: LeRobotDataset, steps: int, seed: int) -> tuple[nn.Module, list[float]]:
    torch.manual_seed(seed)
    stats = dataset.meta.stats
    inputs = [Normalizer(stats[k]) for k in INPUTS]
    action_norm = Normalizer(stats["action"])
    width = sum(dataset.meta.features[k]["shape"][0] for k in INPUTS)
    mlp = nn.Sequential(
        nn.Linear(width, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 8)
    )
    optimizer = torch.optim.Adam(mlp.parameters(), lr=1e-3)
    loader = torch.utils.data.DataLoader(dataset, batch_size=64, shuffle=True, drop_last=True)
    losses: list[float] = []
    while len(losses) < steps:
        for batch in loader:
            x = torch.cat([norm(batch[k]) for norm, k in zip(inputs, INPUTS, strict=True)], dim=1)
            loss = nn.functional.mse_loss(mlp(x), action_norm(batch["action"]))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            if len(losses) == steps:
                break

    class Policy(nn.Module):
        def forward(self, obs: dict[str, np.ndarray]) -> np.ndarray:
            feats = [torch.as_tensor(obs[ENV_KEYS[k]])[None] for k in INPUTS]
            x = torch.cat([n(f) for n, f in zip(inputs, feats, strict=True)], dim=1)
            return action_norm.inverse(mlp(x))[0].numpy()

    return Policy(), losses


def run_in_env(policy: nn.Module, seed: int) -> tuple[bool, int]:
    env = gym.make(MUG_ON_PLATE)
    obs, info = env.reset(seed=seed)
    steps = 0
    with torch.no_grad():
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs).astype(np.float32))
            steps += 1
            if terminated or truncated:
                break
    env.close()
    return bool(info["is_success"]), steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="scripted episodes to export")
    parser.add_argument("--steps", type=int, default=400, help="training steps")
    parser.add_argument("--root", default=None, help="dataset folder (default: a temp folder)")
    parser.add_argument("--repo-id", default="local/mug_on_plate_bc")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.root) if args.root else Path(tmp) / "dataset"
        dataset = make_dataset(args.repo_id, root, args.episodes)
        policy, losses = train(dataset, args.steps, args.seed)
    window = max(1, min(20, len(losses) // 5))
    result = {
        "frames": len(dataset),
        "episodes": dataset.meta.total_episodes,
        "steps": len(losses),
        "loss_first": float(np.mean(losses[:window])),
        "loss_last": float(np.mean(losses[-window:])),
    }
    result["env_success"], result["env_steps"] = run_in_env(policy, seed=100 + args.seed)
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"trained on {result['frames']} frames ({result['episodes']} episodes), "
            f"{result['steps']} steps: loss {result['loss_first']:.4f} -> {result['loss_last']:.4f}"
        )
        print(f"in the env: success {result['env_success']} after {result['env_steps']} steps")


if __name__ == "__main__":
    main()
