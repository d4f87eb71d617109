"""``demobridge bench policy``'s command line (nothing heavy is imported until it runs)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from demobridge import args as A


def _cmd_bench_policy(args: argparse.Namespace) -> int:
    from demobridge.policy.bench import run_policy_bench
    from demobridge.policy.config import PolicyBenchConfig
    from demobridge.policy.plot import plot_curve

    config = PolicyBenchConfig(
        task=args.task, source_demos=args.source_demos, variants=tuple(args.variants),
        policy=args.policy, eval_episodes=args.eval_episodes, seed=args.seed,
        train_steps=args.train_steps, match_env=not args.whole_table, workers=args.workers,
        demo_files=tuple(Path(p) for p in args.demo or ()), baselines=not args.no_baselines,
        lerobot_args=tuple(args.lerobot_arg or ()), action_space=args.action_space,
    )  # fmt: skip
    out = Path(args.out or f"runs/bench_policy/{args.task}")
    report = run_policy_bench(config, out, log=(lambda s: None) if args.json else print)
    result = report.as_dict()
    result["plot"] = str(plot_curve(result, out / "curve.png"))
    (out / "report.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result) if args.json else report.table() + f"\nplot: {result['plot']}")
    return 0


def add_parser(bench_sub: Any) -> None:
    from demobridge.policy.config import ACTION_SPACES, POLICIES

    p = bench_sub.add_parser(
        "policy",
        help="train a policy on augmented data and measure its closed-loop success",
        description="Retarget K source demos, augment them to N episodes (each N of a list), "
        "train a policy on each dataset and run it in the task's env from unseen starts; "
        "the source demos alone and their open-loop replay are the baselines.",
    )
    p.add_argument("--task", default="mug_on_plate", help="mug_on_plate, cup_stack, pour_milk")
    p.add_argument("--source-demos", type=A.count, default=5, help="K source demos")
    p.add_argument("--demo", type=A.in_file, nargs="+", default=None,
                   help="the source demo files (default: K synthetic human demos)")  # fmt: skip
    p.add_argument("--variants", type=A.count, nargs="+", default=[10, 50],
                   help="training-set sizes N (episodes, split over the K demos)")  # fmt: skip
    p.add_argument("--policy", choices=POLICIES, default="chunk_mlp")
    p.add_argument("--action-space", choices=ACTION_SPACES, default="tcp",
                   help="chunk_mlp's actions: gripper pose targets turned into joint targets by "
                   "IK (tcp), or joint targets")  # fmt: skip
    p.add_argument("--eval-episodes", type=A.count, default=20)
    p.add_argument("--train-steps", type=A.count, default=20_000, help="gradient steps")
    p.add_argument("--seed", type=A.seed, default=0)
    p.add_argument("--workers", type=A.workers, default=1, help="retargeting workers (Ray)")
    p.add_argument("--whole-table", action="store_true",
                   help="place the variants over the whole reachable table, not the env's "
                   "reset distribution")  # fmt: skip
    p.add_argument("--lerobot-arg", action="append", default=None, metavar="OPTION",
                   help="an extra lerobot-train option for act/diffusion, e.g. "
                   "--lerobot-arg=--policy.chunk_size=20 (repeatable)")  # fmt: skip
    p.add_argument("--no-baselines", action="store_true", help="skip replay and source-only")
    p.add_argument("--out", type=A.out_dir, default=None,
                   help="the benchmark's folder: store, data, results (default "
                   "runs/bench_policy/<task>); started again, it resumes")  # fmt: skip
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bench_policy)
