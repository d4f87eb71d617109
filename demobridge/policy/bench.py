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

from demobridge.policy.config import PolicyBenchConfig
from demobridge.policy.datasets import BenchData, dataset_episodes, first_variants
from demobridge_env.errors import DemoBridgeError

RESULT_VERSION = 2  # part of every row's key: rows of an older policy are not reused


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
            f"{'data':<22}{'episodes':>9}{'success':>9}   {'95% interval':<14}failures",
        ]
        for r in self.rows:
            lo, hi = r["ci95"]
            outcomes = r.get("outcomes", {})
            failures = ", ".join(
                f"{k} {v}" for k, v in sorted(outcomes.items(), key=lambda kv: -kv[1])
                if k != "success" and v
            )  # fmt: skip
            lines.append(
                f"{r['label']:<22}{r['train_episodes']:>9}{r['success_rate']:>9.0%}   "
                f"{f'[{lo:.0%}, {hi:.0%}]':<14}{failures or '-'}"
            )
        return "\n".join(lines)


def _key(config: PolicyBenchConfig, kind: str, n: int) -> str:
    parts = [RESULT_VERSION, config.task, config.policy, config.seed, config.train_steps,
             config.match_env, config.source_demos, kind, n, config.eval_episodes]  # fmt: skip
    if config.lerobot_args:
        parts.append(config.lerobot_args)
    if config.action_space != "tcp":
        parts.append(config.action_space)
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
