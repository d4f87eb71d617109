"""The ``demobridge`` command."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from demobridge_env.errors import DemoBridgeError


def _cmd_demo(args: argparse.Namespace) -> int:
    from demobridge.demo import format_result, run_demo

    result = run_demo(Path(args.out), seed=args.seed)
    print(format_result(result))
    return 0 if result.success else 1


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from demobridge.bench_env import bench_env, format_report

    report = bench_env(args.env_id, steps=args.steps, frames=args.frames, repeats=args.repeats)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0


def _cmd_bench_planner_speed(args: argparse.Namespace) -> int:
    from retarget.bench.speed import format_speed_report, run_speed_bench

    report = run_speed_bench(args.scenes, args.seed, args.obstacles)
    print(json.dumps(report, indent=2) if args.json else format_speed_report(report))
    return 0


def _cmd_bench_planner(args: argparse.Namespace) -> int:
    from retarget.bench.methods import METHODS, make_method
    from retarget.bench.runner import run_planner_bench, summary, table

    def both(value: str, choices: tuple[str, str]) -> list[str]:
        return list(choices) if value == "both" else [value]

    methods = [make_method(m) for m in (args.methods or list(METHODS))]
    if args.scenes < 1:
        raise DemoBridgeError(f"--scenes must be >= 1, got {args.scenes}")
    report = run_planner_bench(
        both(args.split, ("base", "attach")),
        both(args.setting, ("goal", "reference")),
        methods,
        args.scenes,
        args.seed,
        Path(args.out) if args.out else None,
    )
    if args.json:
        print(json.dumps(summary(report), allow_nan=False))
    else:
        print(table(report))
        print(f"wall time: {report['wall_time_s']:.0f} s")
        if args.out:
            print(f"wrote {Path(args.out) / 'results.json'} and planner_bench.png")
    return 0


def _cmd_envs(args: argparse.Namespace) -> int:
    from demobridge_env import ENV_IDS

    for env_id in ENV_IDS:
        print(env_id)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="demobridge", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser(
        "demo", help="scripted MugOnPlate-v0 rollout; prints a summary, writes mp4"
    )
    demo.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_cmd_demo)

    envs = sub.add_parser("envs", help="list the registered env ids")
    envs.set_defaults(func=_cmd_envs)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    benv = bench_sub.add_parser("env", help="env.step overhead vs raw mj_step, render frames/s")
    benv.add_argument("--env-id", default="demobridge/MugOnPlate-v0")
    benv.add_argument("--steps", type=int, default=400, help="env steps per repeat")
    benv.add_argument("--frames", type=int, default=300, help="rendered frames per repeat")
    benv.add_argument("--repeats", type=int, default=5)
    benv.add_argument("--json", action="store_true", help="print the figures as JSON")
    benv.set_defaults(func=_cmd_bench_env)
    bplan = bench_sub.add_parser(
        "planner", help="the synthetic planner benchmark (the paper's Table 1) as env rollouts"
    )
    bplan.add_argument("--split", choices=("base", "attach", "both"), default="both")
    bplan.add_argument("--setting", choices=("goal", "reference", "both"), default="both")
    bplan.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help="trajopt trajopt-seg single multi (default: all), or module:Class for your own",
    )
    bplan.add_argument("--scenes", type=int, default=50)
    bplan.add_argument("--seed", type=int, default=0)
    bplan.add_argument("--out", default=None, help="folder for results.json and the plot")
    bplan.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    bplan.set_defaults(func=_cmd_bench_planner)
    bspeed = bench_sub.add_parser(
        "planner-speed", help="planner wall time per stage on generated cluttered scenes"
    )
    bspeed.add_argument("--scenes", type=int, default=20)
    bspeed.add_argument("--seed", type=int, default=0)
    bspeed.add_argument("--obstacles", type=int, default=120, help="clutter spheres per scene")
    bspeed.add_argument("--json", action="store_true", help="print the figures as JSON")
    bspeed.set_defaults(func=_cmd_bench_planner_speed)
    from demobridge.export_cli import register as register_export

    register_export(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except DemoBridgeError as exc:
        print(f"demobridge: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
