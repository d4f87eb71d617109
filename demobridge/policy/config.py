"""What ``bench policy`` runs: the task, the data sizes, the policy and the evaluation."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from demobridge.policy.features import ACTION_SPACES
from demobridge_env.errors import InvalidConfigError
from tasks.registry import TASK_ENV_IDS

POLICIES = ("chunk_mlp", "act", "diffusion")  # ours; LeRobot's (lerobot-train, lerobot-eval)
MAX_EPISODES = 100_000  # the largest N the benchmark accepts (the augment limit)


@dataclass(frozen=True)
class PolicyBenchConfig:
    task: str = "mug_on_plate"
    source_demos: int = 5
    variants: tuple[int, ...] = (10, 50)
    policy: str = "chunk_mlp"
    eval_episodes: int = 20
    seed: int = 0
    train_steps: int = 20_000
    match_env: bool = True
    workers: int = 1
    demo_files: tuple[Path, ...] = ()
    baselines: bool = True
    lerobot_args: tuple[str, ...] = ()  # extra lerobot-train options (act, diffusion)
    action_space: str = "tcp"  # chunk_mlp: gripper pose targets ("tcp") or joint targets

    def __post_init__(self) -> None:
        problems = []
        if self.task not in TASK_ENV_IDS:
            problems.append(f"unknown task {self.task!r}; valid: {', '.join(TASK_ENV_IDS)}")
        if self.policy not in POLICIES:
            problems.append(f"unknown policy {self.policy!r}; valid: {', '.join(POLICIES)}")
        if self.action_space not in ACTION_SPACES:
            problems.append(
                f"unknown action space {self.action_space!r}; valid: {', '.join(ACTION_SPACES)}"
            )
        if not 1 <= self.source_demos <= 1000:
            problems.append(f"source_demos must be in [1, 1000], got {self.source_demos}")
        bad = [n for n in self.variants if not 1 <= n <= MAX_EPISODES]
        if not self.variants or bad:
            problems.append(
                f"variants must be one or more episode counts in [1, {MAX_EPISODES:,}], "
                f"got {list(self.variants)}"
            )
        if not 1 <= self.eval_episodes <= 10_000:
            problems.append(f"eval_episodes must be in [1, 10000], got {self.eval_episodes}")
        if self.train_steps < 1:
            problems.append(f"train_steps must be >= 1, got {self.train_steps}")
        if self.demo_files and len(self.demo_files) < self.source_demos:
            problems.append(
                f"{self.source_demos} source demos asked for but {len(self.demo_files)} "
                "demo file(s) given"
            )
        missing = [str(p) for p in self.demo_files if not Path(p).is_file()]
        if missing:
            problems.append(f"no such demo file(s): {', '.join(missing)}")
        if problems:
            raise InvalidConfigError("bench policy: " + "; ".join(problems))

    @property
    def env_id(self) -> str:
        return TASK_ENV_IDS[self.task]
