"""LeRobot's own policies in the benchmark: ``lerobot-train`` on the benchmark's dataset, then
``lerobot-eval`` in our env through the ``--env.type=demobridge`` plugin (``export.lerobot_env``).

Both run as the user would run them, as subprocesses of this Python's environment, on the
state-only dataset (``observation.state`` and ``observation.environment_state``, which ACT and
diffusion both take without images). The evaluation starts are the benchmark's own seeds:
``lerobot-eval --seed=S`` seeds episode ``i`` with ``S + i``.

On this 2-core CPU these are for toy sizes (the slow test trains a few steps). On a GPU,
drop ``--policy.device=cpu`` from ``lerobot_args`` (or set ``--policy.device=cuda``), and
expect ACT's default (80 M parameters, chunk 100) at about 100k steps to take a few hours.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from demobridge.policy.evaluate import eval_seeds, wilson_interval
from demobridge_env.errors import DemoBridgeError

if TYPE_CHECKING:
    from demobridge.policy.config import PolicyBenchConfig

LEROBOT_POLICIES = ("act", "diffusion")
BIN = Path(sys.executable).parent
TIMEOUT_S = 6 * 3600


def _run(cmd: list[str], log: Path) -> None:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "HF_HUB_OFFLINE": "1"}
    with log.open("w") as out:
        result = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                                timeout=TIMEOUT_S, check=False)  # fmt: skip
    if result.returncode != 0:
        tail = log.read_text(errors="replace")[-2000:]
        raise DemoBridgeError(f"{Path(cmd[0]).name} failed (exit {result.returncode}):\n{tail}")


def _successes(info: dict[str, Any]) -> list[bool]:
    """Per-episode success from ``eval_info.json``: LeRobot 0.6 lists it per task
    (``per_task[i].metrics.successes``), older versions per episode (``per_episode``)."""
    found: list[bool] = []
    for task in info.get("per_task", []):
        found.extend(bool(s) for s in task.get("metrics", {}).get("successes", []))
    for group in (info, *(v for v in info.values() if isinstance(v, dict))):
        episodes = group.get("per_episode")
        if not found and isinstance(episodes, list):
            found.extend(bool(e["success"]) for e in episodes)
    return found


def train_and_evaluate_lerobot(
    config: PolicyBenchConfig, root: Path, repo_id: str, episodes: list[int], work: Path
) -> dict[str, Any]:
    work.mkdir(parents=True, exist_ok=True)
    train_dir = work / "train"
    model = train_dir / "checkpoints" / "last" / "pretrained_model"
    t0 = time.perf_counter()
    if not (model / "model.safetensors").is_file():  # else: trained before an interruption
        if train_dir.exists():
            import shutil

            shutil.rmtree(train_dir)  # a half-written run: lerobot-train refuses its folder
        _run(
            [
                str(BIN / "lerobot-train"), f"--dataset.repo_id={repo_id}",
                f"--dataset.root={root}", f"--dataset.episodes={json.dumps(sorted(episodes))}",
                f"--policy.type={config.policy}", "--policy.device=cpu",
                "--policy.push_to_hub=false", f"--steps={config.train_steps}",
                f"--save_freq={config.train_steps}", "--num_workers=0",
                "--wandb.enable=false", f"--seed={config.seed}", f"--output_dir={train_dir}",
                *config.lerobot_args,
            ],
            work / "train.log",
        )  # fmt: skip
    train_s = time.perf_counter() - t0
    seeds = eval_seeds(config.seed, config.eval_episodes)
    eval_dir = work / "eval"
    t0 = time.perf_counter()
    _run(
        [
            str(BIN / "lerobot-eval"), "--env.discover_packages_path=export",
            "--env.type=demobridge", f"--env.task={config.env_id.removeprefix('demobridge/')}",
            "--env.obs_type=state", f"--policy.path={model}", "--policy.device=cpu",
            f"--eval.n_episodes={config.eval_episodes}", "--eval.batch_size=1",
            "--eval.use_async_envs=false", f"--seed={seeds[0]}", f"--output_dir={eval_dir}",
        ],
        work / "eval.log",
    )  # fmt: skip
    successes = _successes(json.loads((eval_dir / "eval_info.json").read_text()))
    if len(successes) != config.eval_episodes:
        raise DemoBridgeError(
            f"lerobot-eval reported {len(successes)} episodes, {config.eval_episodes} expected"
        )
    k, n = sum(successes), len(successes)
    low, high = wilson_interval(k, n)
    return {
        "successes": k, "episodes": n, "success_rate": round(k / n, 4),
        "ci95": [round(low, 4), round(high, 4)], "seeds": [seeds[0], seeds[-1]],
        "train_episodes": len(episodes), "train_s": round(train_s, 1),
        "eval_s": round(time.perf_counter() - t0, 1), "model": str(model), "data": {},
    }  # fmt: skip
