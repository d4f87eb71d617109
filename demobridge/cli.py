"""The ``demobridge`` command."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from demobridge import args as A
from demobridge.interrupt import INTERRUPTED
from demobridge_env.errors import DemoBridgeError


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.synthetic:
        from demobridge.demo import format_result, run_demo

        result = run_demo(Path(args.out), seed=args.seed, export=not args.no_export)
        print(format_result(result))
        return 0 if result.success else 1
    from demobridge.demo_recording import run_recording_demo
    from demobridge.perceive import progress_bars

    start = time.perf_counter()
    progress, bars = progress_bars()
    try:
        done = run_recording_demo(
            Path(args.out), seed=args.seed, export=not args.no_export, progress=progress
        )
    finally:
        for bar in bars:
            bar.close()
    print(f"wall time: {time.perf_counter() - start:.1f} s")
    return 0 if done.success else 1


def _cmd_retarget(args: argparse.Namespace) -> int:
    if (args.task is None) == (args.scene is None):
        raise DemoBridgeError("give exactly one of --task NAME or --scene SCENE.yaml")
    from demobridge.store_cli import open_store, record_retarget

    store = open_store(args.store, required=False)  # a store it cannot use: refused before work
    if args.scene is not None:
        from demobridge.scene_run import run_retarget_scene

        result, files = run_retarget_scene(
            Path(args.scene), Path(args.demo), Path(args.out), seed=args.seed,
            place_robot=args.place_robot, video=not args.no_video, timeout_s=args.timeout,
            confine_paths=args.confine_paths,
        )  # fmt: skip
    else:
        from demobridge.retarget_run import run_retarget

        result, files = run_retarget(
            args.task, Path(args.demo), Path(args.out), seed=args.seed,
            video=not args.no_video, timeout_s=args.timeout,
        )  # fmt: skip
    run_id = None
    if store is not None:
        from demobridge.engine.jobs import default_config

        with store:
            run_id = record_retarget(store, args, result, default_config())
    if args.json:
        summary = result.report.json_summary()
        print(json.dumps({**summary, **({"run_id": run_id} if run_id else {})}, allow_nan=False))
    else:
        print(result.report.summary())
        if run_id is not None:
            print(f"recorded as run {run_id} in the project store")
        print(
            f"wrote {files.rollout}, {files.trajectory}, {files.report}"
            + (f", {files.video}" if files.video else "")
        )
    return 0 if result.report.success else 1


def _cmd_generate(args: argparse.Namespace) -> int:
    from demobridge.generate import generate

    if (args.task is None) == (args.scene is None):
        raise DemoBridgeError("give exactly one of --task NAME or --scene SCENE.yaml")
    if args.scene is not None:
        args.scene = str(Path(args.scene).resolve())
    name = args.task or Path(str(args.scene)).stem
    from demobridge.store_cli import open_store

    store = open_store(args.store, required=False)
    report = generate(
        args.task or "",
        args.demos,
        args.seed,
        Path(args.root),
        args.repo_id or f"demobridge/{name}",
        args.cameras,
        demo_dir=Path(args.demo_dir) if args.demo_dir else None,
        runs_dir=Path(args.runs) if args.runs else None,
        resume=args.resume,
        image_size=(args.image_size, args.image_size),
        scene=Path(args.scene) if args.scene else None,
        workers=args.workers,
        ray_address=args.ray_address,
        store=store,
    )
    if store is not None:
        store.close()
    print(report.summary())
    return 0 if report.exported else 1


def _cmd_synth(args: argparse.Namespace) -> int:
    from demobridge_env.demo_io import save_demo
    from demobridge_env.scene.loader import save_scene
    from tasks.synthetic.patterns import PATTERNS, pattern_demo

    if args.pattern not in PATTERNS:
        raise DemoBridgeError(f"unknown pattern {args.pattern!r}; valid: {', '.join(PATTERNS)}")
    case = pattern_demo(args.pattern, args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_scene(case.scene, out / "scene.yaml")
    save_demo(case.demo if not args.clean else case.clean, out / "demo.npz")
    holds = ", ".join(f"{h.object_name} {h.grasp_frame}-{h.release_frame}" for h in case.holds)
    print(
        f"wrote {out / 'scene.yaml'} and {out / 'demo.npz'} ({args.pattern}, seed {args.seed}, "
        f"{case.demo.num_frames} frames at {case.fps:g} fps; true holds: {holds})"
    )
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from demobridge.view import write_recording

    out = write_recording(
        Path(args.run_dir), Path(args.out) if args.out else None, images_every=args.images_every
    )
    print(f"wrote {out}; open it with: rerun {out}")
    if args.spawn:  # the viewer binary ships with rerun-sdk
        import shutil
        import subprocess

        viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        subprocess.Popen([viewer, str(out)])
    return 0


def _cmd_envs(args: argparse.Namespace) -> int:
    from demobridge_env import ENV_IDS

    for env_id in ENV_IDS:
        print(env_id)
    return 0


def add_batch_args(p: argparse.ArgumentParser) -> None:
    """``--workers``, ``--ray-address`` and ``--store``: how a batch command runs and records."""
    p.add_argument(
        "--workers", type=A.workers, default=1,
        help="parallel workers (default 1: in this process; more: Ray actors)",
    )  # fmt: skip
    p.add_argument(
        "--ray-address", default=None,
        help="join the Ray cluster at HOST:PORT (default: start a local Ray instance)",
    )  # fmt: skip
    p.add_argument(
        "--store", type=A.in_dir, default=None,
        help="record into this project store (default: the one holding the working directory)",
    )  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = A.Parser(prog="demobridge", description=__doc__)
    parser.add_argument(
        "--limit", action="append", type=A.limit, default=[], metavar="NAME=VALUE",
        help="raise or lower a resource limit (demobridge_env.limits), e.g. max_frames=500000",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser(
        "demo",
        help="the main job on the bundled stereo recording: perceive, retarget, LeRobot export",
    )
    demo.add_argument(
        "--synthetic",
        action="store_true",
        help="retarget the bundled synthetic mug-on-plate demo file instead (no perception)",
    )
    demo.add_argument(
        "--out", type=A.out_dir, default="runs/demo", help="output folder (default runs/demo)"
    )
    demo.add_argument("--seed", type=A.seed, default=0)
    demo.add_argument("--no-export", action="store_true", help="skip the LeRobot dataset")
    demo.set_defaults(func=_cmd_demo)

    ret = sub.add_parser(
        "retarget", help="retarget one demonstration into a validated rollout (run folder)"
    )
    ret.add_argument("--task", default=None, help="mug_on_plate, cup_stack or pour_milk")
    ret.add_argument(
        "--scene", default=None, help="or any scene spec YAML: the demo's own goal is the task"
    )
    ret.add_argument(
        "--demo", type=A.in_file, required=True, help="a demo file (.npz, format_version 1)"
    )
    ret.add_argument("--out", type=A.out_dir, required=True, help="run folder to write")
    ret.add_argument("--seed", type=A.seed, default=0)
    ret.add_argument(
        "--place-robot",
        choices=("scene", "auto"),
        default="scene",
        help="scene: the spec's robot base (default); auto: the best place on the table's "
        "edge for the demonstrated paths, unless the spec places the robot",
    )
    ret.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    ret.add_argument(
        "--confine-paths",
        action="store_true",
        help="refuse mesh paths outside the scene file's folder (for scenes you did not write)",
    )
    ret.add_argument("--no-video", action="store_true", help="skip rollout.mp4")
    ret.add_argument(
        "--store", type=A.in_dir, default=None,
        help="record the run in this project store (default: the one holding the working dir)",
    )  # fmt: skip
    ret.add_argument(
        "--timeout", type=A.seconds, default=None,
        help="give up after this many seconds of wall time (default: retarget_timeout_s)",
    )  # fmt: skip
    ret.set_defaults(func=_cmd_retarget)

    gen = sub.add_parser(
        "generate", help="retarget N demonstrations and export the validated ones to LeRobot"
    )
    gen.add_argument("--task", default=None, help="mug_on_plate, cup_stack or pour_milk")
    gen.add_argument("--scene", default=None, help="or a scene spec: each demo's own goal")
    gen.add_argument("--demos", type=A.count, default=10)
    gen.add_argument("--seed", type=A.seed, default=0, help="synthetic demo seeds: seed*1000+i")
    gen.add_argument("--root", type=A.out_dir, required=True, help="the LeRobot dataset folder")
    gen.add_argument("--repo-id", default=None, help="dataset name (default demobridge/TASK)")
    gen.add_argument(
        "--demo-dir", type=A.in_dir, default=None, help="retarget the demo files here instead"
    )
    gen.add_argument(
        "--runs", type=A.out_dir, default=None, help="also write each run folder under this one"
    )
    gen.add_argument(
        "--cameras", type=A.cameras, default=["front"], help="comma-separated cameras to render"
    )
    gen.add_argument("--image-size", type=A.image_size, default=224)
    gen.add_argument("--resume", action="store_true", help="append to an existing dataset")
    add_batch_args(gen)
    gen.set_defaults(func=_cmd_generate)

    synth = sub.add_parser(
        "synth",
        help="write a synthetic real-track pattern demo and its scene (scene.yaml, demo.npz)",
    )
    synth.add_argument("--pattern", required=True, help="e.g. two_objects, touchdowns, regrasp")
    synth.add_argument("--seed", type=A.seed, default=0)
    synth.add_argument("--out", type=A.out_dir, required=True, help="folder to write")
    synth.add_argument("--clean", action="store_true", help="without the tracking noise")
    synth.set_defaults(func=_cmd_synth)

    view = sub.add_parser(
        "view", help="a run folder as a Rerun recording (run.rrd) to scrub in 3-D"
    )
    view.add_argument("run_dir", type=A.in_dir, metavar="RUN_DIR")
    view.add_argument("--out", default=None, help="recording file (default RUN_DIR/run.rrd)")
    view.add_argument(
        "--images-every", type=A.nonnegative_count, default=5, help="camera images every N steps"
    )
    view.add_argument("--spawn", action="store_true", help="also start the Rerun viewer")
    view.set_defaults(func=_cmd_view)

    envs = sub.add_parser("envs", help="list the registered env ids")
    envs.set_defaults(func=_cmd_envs)

    from demobridge.bench_cli import register as register_bench

    register_bench(sub)
    from demobridge.augment_cli import register as register_augment

    register_augment(sub, add_batch_args)
    from demobridge.store_cli import register as register_store

    register_store(sub)
    from demobridge.export_cli import register as register_export

    register_export(sub)
    from demobridge.perceive import register as register_perceive

    register_perceive(sub)
    from demobridge.ui import register as register_ui

    register_ui(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input exits 2 and Ctrl-C 130, each with a one-line message."""
    try:
        args = build_parser().parse_args(argv)
        if args.limit:
            from demobridge_env.limits import set_limits

            set_limits(**dict(args.limit))
        return int(args.func(args))
    except DemoBridgeError as exc:
        print(f"demobridge: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
