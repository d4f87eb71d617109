"""``demobridge export lerobot`` and ``demobridge bench export``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from demobridge import args as A

DEFAULT_CAMERAS = "front"


def register(subparsers: Any) -> None:
    """Add ``export`` (and ``bench export``, when ``bench`` exists) to the ``demobridge`` parser."""
    export = subparsers.add_parser("export", help="write validated rollouts as datasets")
    export_sub = export.add_subparsers(dest="export", required=True)
    lerobot = export_sub.add_parser(
        "lerobot",
        help="write run folders' validated rollouts as a LeRobot dataset (v3.0)",
        description="Write the validated rollout.npz of each RUN_DIR as one episode of a LeRobot "
        "dataset at --root (the dataset folder; load it with LeRobotDataset(repo_id, root=...)).",
    )
    lerobot.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="folders with rollout.npz")
    lerobot.add_argument("--repo-id", required=True, help="dataset name, e.g. local/mug_on_plate")
    lerobot.add_argument(
        "--root", type=A.out_dir, required=True, help="the dataset folder to create or append to"
    )
    _add_writer_options(lerobot)
    lerobot.add_argument(
        "--resume",
        action="store_true",
        help="append to the dataset at --root (skips rollouts in it)",
    )
    lerobot.set_defaults(func=_cmd_export_lerobot)

    bench = _bench_subparsers(subparsers)
    if bench is not None:
        bexport = bench.add_parser(
            "export", help="LeRobot export throughput (frames/s) and size per minute of rollout"
        )
        bexport.add_argument(
            "--episodes", type=A.count, default=3, help="scripted episodes to export"
        )
        bexport.add_argument("--env-id", type=A.env_id, default="demobridge/MugOnPlate-v0")
        bexport.add_argument("--seed", type=A.seed, default=0)
        _add_writer_options(bexport, cameras="front,stereo_left")
        bexport.add_argument(
            "--no-streaming", action="store_true", help="encode after each episode"
        )
        bexport.add_argument(
            "--workers", type=A.workers, default=1,
            help="also export with the cameras rendered on W workers (Ray), and compare",
        )  # fmt: skip
        bexport.add_argument("--ray-address", default=None, help="join this Ray cluster")
        bexport.add_argument("--json", action="store_true", help="print the figures as JSON")
        bexport.set_defaults(func=_cmd_bench_export)


def _bench_subparsers(subparsers: Any) -> Any:
    bench = subparsers.choices.get("bench")
    if bench is None:
        return None
    for action in bench._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def _add_writer_options(parser: argparse.ArgumentParser, cameras: str = DEFAULT_CAMERAS) -> None:
    parser.add_argument(
        "--cameras",
        type=A.cameras,
        default=A.cameras(cameras),
        help=f"comma-separated scene cameras to render (default {cameras}; '' for none)",
    )
    parser.add_argument(
        "--image-size",
        type=A.image_size,
        default=224,
        help="square image side in pixels (default 224)",
    )
    parser.add_argument(
        "--control-mode",
        choices=("joint_pos", "joint_delta", "ee_delta_pose"),
        default="joint_pos",
        help="how actions are written, converted from the executed joint targets",
    )
    parser.add_argument(
        "--normalize-actions", action="store_true", help="write actions scaled to [-1, 1]"
    )
    parser.add_argument(
        "--no-environment-state",
        action="store_true",
        help="leave observation.environment_state (object poses) out",
    )


def _image_size(value: int) -> tuple[int, int]:
    return (value, value)  # checked by A.image_size


def _load_runs(run_dirs: list[str]) -> list[Any]:
    from retarget.rollout import ROLLOUT_FILE, load_rollout

    missing = [
        d for d in run_dirs if not (Path(d) / ROLLOUT_FILE).is_file() and not Path(d).is_file()
    ]
    if missing:
        from export.errors import NoRolloutsError

        raise NoRolloutsError(
            f"no {ROLLOUT_FILE} in: {', '.join(missing)} "
            "(a run folder must hold a retargeted rollout)"
        )
    return [load_rollout(d) for d in run_dirs]


def _cmd_export_lerobot(args: argparse.Namespace) -> int:
    from export import export_rollouts

    rollouts = _load_runs(args.run_dirs)
    report = export_rollouts(
        rollouts,
        args.repo_id,
        Path(args.root),
        args.cameras,
        resume=args.resume,
        image_size=_image_size(args.image_size),
        environment_state=not args.no_environment_state,
        sources=[str(d) for d in args.run_dirs],
        control_mode=args.control_mode,
        normalize_actions=args.normalize_actions,
    )
    print(report.summary())
    return 0


def _cmd_bench_export(args: argparse.Namespace) -> int:
    from demobridge.bench_export import bench_export, format_bench

    result = bench_export(
        args.env_id,
        episodes=args.episodes,
        seed=args.seed,
        cameras=args.cameras,
        image_size=_image_size(args.image_size),
        environment_state=not args.no_environment_state,
        streaming_encoding=not args.no_streaming,
        workers=args.workers,
        ray_address=args.ray_address,
    )
    print(json.dumps(result, indent=2) if args.json else format_bench(result))
    return 0
