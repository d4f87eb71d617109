"""One row of the policy benchmark: train on some episodes of a dataset, evaluate closed loop;
or replay the source demos' actions open loop."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from demobridge.policy.data import load_episodes
from demobridge.policy.diagnostics import data_diagnostics, start_coverage
from demobridge.policy.evaluate import Replay, eval_seeds, evaluate

if TYPE_CHECKING:
    from demobridge.policy.config import PolicyBenchConfig


def _make_env(config: PolicyBenchConfig) -> Any:
    import demobridge_env  # noqa: F401  (registers the env ids)
    from demobridge_env.registration import make

    return make(config.env_id)


def _progress(total: int, what: str, unit: str = "ep") -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit=unit, leave=False, dynamic_ncols=True)


def train_and_evaluate(
    config: PolicyBenchConfig, root: Path, episodes: list[int], weights: Path
) -> dict[str, Any]:
    """Train ``config.policy`` on ``episodes`` of the dataset at ``root`` (its weights kept at
    ``weights``, a file or, for LeRobot's policies, a folder) and evaluate it closed loop."""
    if config.policy != "chunk_mlp":
        from demobridge.policy.lerobot_policies import train_and_evaluate_lerobot

        work = weights.with_suffix("")
        return train_and_evaluate_lerobot(config, root, f"local/{root.name}", episodes, work)
    import torch

    from demobridge.policy.chunk_mlp import ChunkConfig, ChunkPolicy, train_chunk_policy

    torch.set_num_threads(1)  # small batches: one thread is faster than two that contend
    data = load_episodes(root).subset(episodes)
    seeds = eval_seeds(config.seed, config.eval_episodes)
    t0 = time.perf_counter()
    if weights.is_file():  # trained before the benchmark was interrupted
        policy = ChunkPolicy.load(weights)
    else:
        steps = _progress(config.train_steps, f"train on {data.num_episodes} ep", "step")
        policy = train_chunk_policy(
            data,
            ChunkConfig(
                steps=config.train_steps, seed=config.seed, action_space=config.action_space
            ),
            progress=lambda step, loss: steps.update(100) if step % 100 == 99 else None,
        )
        steps.close()
        policy.save(weights)
    train_s = time.perf_counter() - t0
    bar = _progress(len(seeds), "evaluate")
    t0 = time.perf_counter()
    result = evaluate(lambda: _make_env(config), lambda i: policy, seeds,
                      on_episode=lambda i, ok: bar.update(1))  # fmt: skip
    bar.close()
    losses = policy.losses
    return {
        **result.as_dict(),
        "train_episodes": data.num_episodes,
        "train_frames": data.num_frames,
        "train_s": round(train_s, 1),
        "eval_s": round(time.perf_counter() - t0, 1),
        "loss_first": round(float(np.mean(losses[:100])), 5) if losses else None,
        "loss_last": round(float(np.mean(losses[-500:])), 5) if losses else None,
        "data": {**data_diagnostics(data), **start_coverage(data, _make_env(config), seeds)},
    }


def evaluate_replay(config: PolicyBenchConfig, root: Path, episodes: list[int]) -> dict[str, Any]:
    data = load_episodes(root).subset(episodes)
    actions = [data.actions[s:e] for s, e in zip(data.starts, data.ends, strict=True)]
    seeds = eval_seeds(config.seed, config.eval_episodes)
    bar = _progress(len(seeds), "replay")
    result = evaluate(lambda: _make_env(config), lambda i: Replay(actions[i % len(actions)]),
                      seeds, on_episode=lambda i, ok: bar.update(1))  # fmt: skip
    bar.close()
    return {**result.as_dict(), "train_episodes": data.num_episodes, "data": {}}
