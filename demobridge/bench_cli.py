"""``demobridge bench ...``: the benchmarks' command lines (``bench export`` is added by
:mod:`demobridge.export_cli`)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from demobridge import args as A
from demobridge_env.errors import DemoBridgeError


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from demobridge.bench_env import bench_env, format_report

    report = bench_env(args.env_id, steps=args.steps, frames=args.frames, repeats=args.repeats)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0


def _cmd_bench_generate(args: argparse.Namespace) -> int:
    from demobridge.bench_generate import bench_generate, format_bench

    report = bench_generate(
        args.demos, args.workers, task=args.task, seed=args.seed, cameras=tuple(args.cameras),
        image_size=args.image_size, ray_address=args.ray_address,
    )  # fmt: skip
    print(json.dumps(report, allow_nan=False) if args.json else format_bench(report))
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


def _cmd_bench_mbm(args: argparse.Namespace) -> int:
    from retarget.bench.mbm import format_table, outcome_rows, run_mbm_bench, select_problems
    from retarget.bench.mbm import summarize as mbm_summary

    root = Path(args.problems)
    scenarios = args.scenarios.split(",") if args.scenarios else None
    meshes = Path(args.robot_meshes) if args.robot_meshes else root.parent / "panda_collision"
    robot_meshes = meshes if meshes.is_dir() else None
    problems = select_problems(root, args.per_scenario, scenarios)
    with _progress(len(problems), "bench mbm", "problem") as step:
        outcomes = run_mbm_bench(problems, args.seed, robot_meshes, progress=step)
    meta = {"robot": str(robot_meshes or "capsule model"), "seed": args.seed}
    summary = mbm_summary(outcomes, meta)
    if args.out:
        _save_results(args.out, summary, outcome_rows(outcomes))
    _print_results(args, summary, format_table(summary), "results.json")
    return 0


def _cmd_bench_tasks(args: argparse.Namespace) -> int:

    from retarget.bench.tasks import (
        METHODS,
        format_table,
        json_summary,
        parse_choices,
        parse_tasks,
        plot_results,
        run_task_bench,
    )

    tasks = parse_tasks(args.task)
    methods = parse_choices(args.methods, METHODS, "method")
    if args.demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {args.demos}")
    with _progress(len(tasks) * len(methods) * args.demos, "bench tasks", "rollout") as step:
        if args.workers > 1 or args.ray_address:
            from demobridge.engine.bench_jobs import run_task_bench_parallel

            results = run_task_bench_parallel(
                tasks, methods, args.demos, args.seed, args.workers, args.ray_address, step
            )
        else:
            results = run_task_bench(tasks, methods, args.demos, args.seed, progress=step)
    summary = json_summary(results, args.seed)
    if args.out:
        _save_results(args.out, summary, [r.__dict__ for r in results])
        plot_results(results, Path(args.out) / "tasks_bench.png")
    _print_results(args, summary, format_table(results), "results.json and tasks_bench.png")
    return 0


@contextlib.contextmanager
def _progress(total: int, desc: str, unit: str) -> Iterator[Callable[[str], None]]:
    """A progress bar on stderr, and the callback that advances it with a status text."""
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, file=sys.stderr) as bar:

        def step(what: str) -> None:
            bar.set_postfix_str(what[:60])
            bar.update()

        yield step


def _save_results(out_dir: str, summary: dict[str, Any], rows: list[Any]) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({**summary, "demos": rows}, indent=2))


def _print_results(
    args: argparse.Namespace, summary: dict[str, Any], table: str, wrote: str
) -> None:
    if args.json:
        print(json.dumps(summary, allow_nan=False))
        return
    print(table)
    if args.out:
        print(f"wrote {wrote} in {args.out}")


def _cmd_bench_demos(args: argparse.Namespace) -> int:
    from retarget.bench.demos import PATTERNS, format_table, json_summary, rows, run_demo_bench
    from retarget.bench.tasks import parse_choices

    patterns = parse_choices(args.patterns, PATTERNS, "pattern")
    if args.demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {args.demos}")
    with _progress(len(patterns) * args.demos, "bench demos", "demo") as step:
        results = run_demo_bench(patterns, args.demos, args.seed, progress=step)
    summary = json_summary(results, args.seed)
    if args.out:
        _save_results(args.out, summary, rows(results))
    _print_results(args, summary, format_table(results), "results.json")
    return 0


def register(sub: Any) -> None:
    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    from demobridge.policy.cli import add_parser as add_policy_parser

    add_policy_parser(bench_sub)
    benv = bench_sub.add_parser("env", help="env.step overhead vs raw mj_step, render frames/s")
    benv.add_argument("--env-id", type=A.env_id, default="demobridge/MugOnPlate-v0")
    benv.add_argument("--steps", type=A.count, default=400, help="env steps per repeat")
    benv.add_argument(
        "--frames", type=A.nonnegative_count, default=300, help="rendered frames per repeat"
    )
    benv.add_argument("--repeats", type=A.count, default=5)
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
    bplan.add_argument("--scenes", type=A.count, default=50)
    bplan.add_argument("--seed", type=A.seed, default=0)
    bplan.add_argument(
        "--out", type=A.out_dir, default=None, help="folder for results.json and the plot"
    )
    bplan.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    bplan.set_defaults(func=_cmd_bench_planner)
    btasks = bench_sub.add_parser(
        "tasks", help="the task benchmark (the paper's Table 2) on noisy synthetic demos"
    )
    btasks.add_argument("--task", default="all", help="all, or comma-separated task names")
    btasks.add_argument("--demos", type=A.count, default=10, help="demos per task")
    btasks.add_argument("--seed", type=A.seed, default=0)
    btasks.add_argument("--methods", default="ours,yoto,robowheel", help="comma-separated")
    btasks.add_argument(
        "--out", type=A.out_dir, default=None, help="folder for results.json and the plot"
    )
    btasks.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    btasks.add_argument("--workers", type=A.workers, default=1, help="parallel workers (Ray)")
    btasks.add_argument("--ray-address", default=None, help="join this Ray cluster (HOST:PORT)")
    btasks.set_defaults(func=_cmd_bench_tasks)
    bdemos = bench_sub.add_parser(
        "demos", help="open-world retargeting on synthetic real-track patterns (demo goals)"
    )
    bdemos.add_argument("--patterns", default="all", help="all, or comma-separated patterns")
    bdemos.add_argument("--demos", type=A.count, default=10, help="demos per pattern")
    bdemos.add_argument("--seed", type=A.seed, default=0, help="demo seeds: seed*1000+i")
    bdemos.add_argument(
        "--out", type=A.out_dir, default=None, help="folder for results.json (every demo)"
    )
    bdemos.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    bdemos.set_defaults(func=_cmd_bench_demos)
    bmbm = bench_sub.add_parser(
        "mbm", help="MotionBenchMaker Panda problems, audited with Franka's collision meshes"
    )
    bmbm.add_argument("--problems", type=A.in_dir, required=True, help="the mbm/ folder")
    bmbm.add_argument("--per-scenario", type=A.count, default=50)
    bmbm.add_argument("--scenarios", default=None, help="comma-separated, e.g. cage,box")
    bmbm.add_argument("--seed", type=A.seed, default=0)
    bmbm.add_argument(
        "--robot-meshes",
        type=A.in_dir,
        default=None,
        help="Franka's collision meshes (default: <problems>/../panda_collision if present)",
    )
    bmbm.add_argument("--out", type=A.out_dir, default=None, help="folder for results.json")
    bmbm.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    bmbm.set_defaults(func=_cmd_bench_mbm)
    bspeed = bench_sub.add_parser(
        "planner-speed", help="planner wall time per stage on generated cluttered scenes"
    )
    bspeed.add_argument("--scenes", type=A.count, default=20)
    bspeed.add_argument("--seed", type=A.seed, default=0)
    bspeed.add_argument(
        "--obstacles", type=A.nonnegative_count, default=120, help="clutter spheres per scene"
    )
    bspeed.add_argument("--json", action="store_true", help="print the figures as JSON")
    bspeed.set_defaults(func=_cmd_bench_planner_speed)
    bgen = bench_sub.add_parser(
        "generate", help="validated episodes/h and exported frames/s, 1 worker vs W workers"
    )
    bgen.add_argument("--demos", type=A.count, default=10)
    bgen.add_argument("--workers", type=A.workers, default=2)
    bgen.add_argument("--task", default="mug_on_plate")
    bgen.add_argument("--seed", type=A.seed, default=0)
    bgen.add_argument("--cameras", type=A.cameras, default=["front", "stereo_left"])
    bgen.add_argument("--image-size", type=A.image_size, default=224)
    bgen.add_argument("--ray-address", default=None, help="run the W workers on this cluster")
    bgen.add_argument("--json", action="store_true", help="print the figures as JSON")
    bgen.set_defaults(func=_cmd_bench_generate)
