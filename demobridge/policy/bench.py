"""``demobridge bench policy``: does the data teach a policy? From human demos to closed loop.

For one task, K source demos are retargeted and augmented to N episodes (for each N of a
list: a data-scaling curve); a policy is trained on each and run closed loop in the task's env
from evaluation starts that no training episode came from. Two baselines share the table:

- ``source``: the same policy trained on the K retargeted source demos alone;
- ``replay``: the source demos' retargeted actions replayed open loop from each evaluation
  start (demo ``i % K`` for start ``i``), the floor a closed-loop policy has to beat.

Every row is saved under ``<out>/results/`` when it is done (with the trained weights), so
an interrupted benchmark starts again where it stopped; the data is in the project store
(``demobridge.policy.datasets``).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from demobridge.policy.datasets import BenchData, dataset_episodes, first_variants
from demobridge_env.errors import DemoBridgeError, InvalidConfigError
from tasks.registry import TASK_ENV_IDS

POLICIES = ("chunk_mlp", "act", "diffusion")  # ours; LeRobot's (lerobot-train, lerobot-eval)
MAX_EPISODES = 100_000  # the largest N the benchmark accepts (the augment limit)
RESULT_VERSION = 1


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

    def __post_init__(self) -> None:
        problems = []
        if self.task not in TASK_ENV_IDS:
            problems.append(f"unknown task {self.task!r}; valid: {', '.join(TASK_ENV_IDS)}")
        if self.policy not in POLICIES:
            problems.append(f"unknown policy {self.policy!r}; valid: {', '.join(POLICIES)}")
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


@dataclass
class PolicyBenchReport:
    config: PolicyBenchConfig
    rows: list[dict[str, Any]] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        config = {k: v for k, v in asdict(self.config).items() if k != "demo_files"}
        config["demo_files"] = [str(p) for p in self.config.demo_files]
        config["variants"] = list(self.config.variants)
        return {"format_version": RESULT_VERSION, "config": config, "data": self.data,
                "rows": self.rows, "wall_s": round(self.wall_s, 1)}  # fmt: skip

    def table(self) -> str:
        lines = [
            f"bench policy {self.config.task} ({self.config.policy}, "
            f"{self.config.eval_episodes} evaluation starts, seed {self.config.seed})",
            f"{'data':<22}{'episodes':>9}{'success':>9}   95% interval",
        ]
        for r in self.rows:
            lo, hi = r["ci95"]
            lines.append(
                f"{r['label']:<22}{r['train_episodes']:>9}{r['success_rate']:>9.0%}   "
                f"[{lo:.0%}, {hi:.0%}]"
            )
        return "\n".join(lines)


def _key(config: PolicyBenchConfig, kind: str, n: int) -> str:
    parts = [config.task, config.policy, config.seed, config.train_steps, config.match_env,
             config.source_demos, kind, n, config.eval_episodes]  # fmt: skip
    if config.lerobot_args:
        parts.append(config.lerobot_args)
    digest = hashlib.sha256(json.dumps([str(p) for p in parts]).encode()).hexdigest()[:10]
    return f"{kind}-n{n}-{digest}"


def run_policy_bench(
    config: PolicyBenchConfig,
    out: Path,
    log: Callable[[str], None] = print,
) -> PolicyBenchReport:
    from demobridge.policy.train_eval import evaluate_replay, train_and_evaluate
    from demobridge.store import Store

    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = Store.open(out) if (out / "demobridge.db").is_file() else Store.init(out)
    report = PolicyBenchReport(config)
    results = out / "results"
    results.mkdir(exist_ok=True)
    data = BenchData(out, config.task, config.seed, config.workers, config.match_env)
    try:
        demos = data.source_demos(config.source_demos, list(config.demo_files) or None)
        log(f"retargeting {len(demos)} source demo(s)")
        sources = data.retarget_sources(store, demos)
        report.data["source_validated"] = sources
        if not sources:
            raise DemoBridgeError(
                f"none of the {len(demos)} source demos retargeted: nothing to learn from"
            )

        def row(kind: str, n: int, label: str, make: Callable[[], dict[str, Any]]) -> None:
            path = results / f"{_key(config, kind, n)}.json"
            if path.is_file():
                result = json.loads(path.read_text())
                log(f"{label}: done earlier ({result['success_rate']:.0%})")
            else:
                result = {"label": label, "kind": kind, "n": n, **make()}
                path.write_text(json.dumps(result, indent=1))
            report.rows.append(result)
            log(f"{label}: {result['successes']}/{result['episodes']} succeeded")

        source_eps = [ep for ep, _, _ in dataset_episodes(store, data.source_root)]
        if config.baselines:
            row(
                "replay",
                sources,
                "replay (open loop)",
                partial(evaluate_replay, config, data.source_root, source_eps),
            )
            row(
                "source",
                sources,
                "source demos only",
                partial(
                    train_and_evaluate,
                    config,
                    data.source_root,
                    source_eps,
                    results / f"{_key(config, 'source', sources)}.pt",
                ),
            )
        for n in sorted(set(config.variants)):
            log(f"augmenting to N={n}")
            summary = data.augment(store, demos, n)
            report.data[f"augment_n{n}"] = {
                k: summary[k] for k in ("validated", "total", "finished_earlier")
            }
            eps = first_variants(dataset_episodes(store, data.augmented_root), n, len(demos))
            row(
                "augmented",
                n,
                f"augmented N={n}",
                partial(
                    train_and_evaluate,
                    config,
                    data.augmented_root,
                    eps,
                    results / f"{_key(config, 'augmented', n)}.pt",
                ),
            )
    finally:
        store.close()
    report.wall_s = time.perf_counter() - start
    return report
