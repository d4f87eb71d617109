"""``demobridge augment``: one demonstration, N validated variants in a LeRobot dataset.

The variants (``retarget.augment``: the objects moved within the reachable table, the
demonstration carried over object-centrically) are retargeted like any batch, in this process
or on Ray workers; only validated rollouts are exported. The report gives, per source demo,
how many variants validated and why the others failed. With a project store every variant is
recorded as a demo (kind ``variant``, its parent the source) with an ``augment`` run, so the
same command started again redoes only what it had not finished.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from demobridge import args as A
from demobridge.engine.batch import BatchReport, run_batch
from demobridge.engine.jobs import Job, default_config
from demobridge.engine.pool import make_pool
from demobridge.engine.sink import DatasetSink
from demobridge.store import Store
from demobridge_env.demo_io import load_demo, save_demo
from demobridge_env.errors import DemoBridgeError
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID, TASK_ENV_IDS


def _scene(text: str) -> tuple[str, str, Path | None]:
    """(name, env id, spec file) of ``--scene``: a built-in task name or a scene YAML."""
    if text in TASK_ENV_IDS:
        return text, TASK_ENV_IDS[text], None
    path = Path(text)
    if not path.is_file():
        raise DemoBridgeError(
            f"--scene {text!r} is neither a task ({', '.join(TASK_ENV_IDS)}) nor a scene file"
        )
    return path.stem, SCENE_ENV_ID, path.resolve()


def augment(args: argparse.Namespace, store: Store | None) -> dict[str, Any]:
    from retarget.augment import Augmenter, AugmentOptions

    name, env_id, spec = _scene(args.scene)
    sink = DatasetSink(
        Path(args.root),
        args.repo_id or f"demobridge/{name}_augmented",
        args.cameras,
        (args.image_size, args.image_size),
        args.resume,
        store,
    )
    config = default_config()
    folder = (
        store.demos_dir
        if store is not None
        else Path(args.root).resolve().parent / (Path(args.root).name + "-variants")
    )
    scene_id = store.add_scene(name, env_id, str(spec) if spec else None) if store else None
    if store is not None:
        store.requeue_unfinished()
    jobs: list[Job] = []
    run_dirs: dict[int, Path] = {}
    names: dict[int, str] = {}
    groups: dict[int, str] = {}
    problems: dict[str, list[str]] = {}
    earlier: list[tuple[str, str, str | None]] = []  # runs an earlier invocation finished
    for d, demo_path in enumerate(args.demo):
        source = load_demo(Path(demo_path))
        options = AugmentOptions(
            variants=args.variants,
            seed=args.seed * 1000 + d,
            move_support=args.move_support,
            distractors=args.distractors,
            distractor_meshes=tuple(args.distractor_meshes or ()),
            yaw_range_rad=(-np.deg2rad(args.yaw_deg), np.deg2rad(args.yaw_deg)),
            match_env=getattr(args, "match_env", False),
        )
        augmenter = Augmenter(str(spec) if spec else name, source, options)
        stem = Path(demo_path).stem
        parent = None
        if store is not None and scene_id is not None:
            parent = store.add_demo(
                scene_id,
                str(Path(demo_path).resolve()),
                "file",
                Path(demo_path),
                source=str(Path(demo_path).resolve()),
            )
        for k in range(args.variants):
            label = f"{stem}/variant {k}"
            try:
                variant = augmenter.variant(k)
            except DemoBridgeError as exc:  # this variant cannot be placed: say so, go on
                problems.setdefault(str(demo_path), []).append(f"{label}: {exc}")
                continue
            base = folder / f"{stem}-aug{options.seed}-v{k:04d}"
            kwargs: dict[str, Any] = {**RETARGET_ENV_KWARGS, **variant.env_kwargs}
            demo_file = base.with_suffix(".npz")
            if spec is not None or store is not None:
                if not demo_file.is_file():
                    save_demo(variant.demo, demo_file)
            if spec is not None:
                from demobridge_env.scene.loader import save_scene

                scene_file = base.with_suffix(".yaml")
                save_scene(variant.scene, scene_file)
                kwargs = {**RETARGET_ENV_KWARGS, "scene": str(scene_file), "demo": str(demo_file)}
            run_id = len(names)
            run_seed = options.seed * 1000 + k
            if store is not None and scene_id is not None:
                params = {
                    "variant": variant.params,
                    "env_kwargs": kwargs if spec is None else {},
                    "moved": list(variant.moved),
                }
                demo_id = store.add_demo(
                    scene_id,
                    label,
                    "variant",
                    demo_file,
                    parent_id=parent,
                    params=params,
                    source=str(demo_path),
                )
                run_id, _ = store.add_run(demo_id, "augment", run_seed, config)
                row = store.run(run_id)
                run_dirs[run_id] = Path(str(row.run_dir))
                if row.status in ("validated", "failed"):
                    earlier.append((str(demo_path), row.status, row.failure))
                    continue
            names[run_id], groups[run_id] = label, str(demo_path)
            job_env = SCENE_ENV_ID if spec is not None else env_id
            demo = load_demo(demo_file) if store is not None else variant.demo
            jobs.append(
                Job(
                    run_id,
                    job_env,
                    kwargs,
                    demo,
                    run_seed,
                    config,
                    tuple(args.cameras),
                    (args.image_size, args.image_size),
                    label=label,
                )
            )
    if store is not None:
        sink.reconcile(set(run_dirs))
    pool = make_pool(args.workers, args.ray_address)
    try:
        report = run_batch(
            jobs, pool, store=store, sink=sink, run_dirs=run_dirs, names=names, groups=groups
        )
    finally:
        pool.close()
    return summarize(report, args, problems, earlier)


def summarize(
    report: BatchReport,
    args: argparse.Namespace,
    unplaced: dict[str, list[str]],
    earlier: list[tuple[str, str, str | None]],
) -> dict[str, Any]:
    """Per source demo: validated / total and the failure reasons, counting the variants an
    earlier, interrupted invocation of the same command finished."""
    per: dict[str, dict[str, Any]] = {}
    rows = [(o.group, o.status, o.failure) for o in report.outcomes] + earlier
    for group, status, failure in rows:
        row = per.setdefault(group, {"validated": 0, "total": 0, "failures": Counter()})
        row["total"] += 1
        if status == "validated":
            row["validated"] += 1
        else:
            row["failures"][_reason(failure)] += 1
    for demo, problems in unplaced.items():
        row = per.setdefault(demo, {"validated": 0, "total": 0, "failures": Counter()})
        row["total"] += len(problems)
        row["failures"]["no placement found"] += len(problems)
    demos = {
        d: {
            **r,
            "rate": r["validated"] / r["total"] if r["total"] else 0.0,
            "failures": dict(r["failures"].most_common()),
        }
        for d, r in per.items()
    }
    return {
        "format_version": 1,
        "scene": args.scene,
        "variants_per_demo": args.variants,
        "seed": args.seed,
        "demos": demos,
        "validated": sum(r["validated"] for r in demos.values()),
        "total": sum(r["total"] for r in demos.values()),
        "episodes_exported": sum(1 for o in report.validated if o.episode is not None),
        "finished_earlier": len(earlier),
        "left_to_another_batch": len(report.elsewhere),
        "root": str(Path(args.root).resolve()),
        "wall_s": round(report.wall_s, 2),
    }


def _reason(failure: str | None) -> str:
    """The phase and the first clause of a failure: what to count reasons by."""
    text = (failure or "not validated").split(" (")[0]
    return text if len(text) <= 120 else text[:117] + "..."


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"augment {s['scene']}: {s['validated']}/{s['total']} variants validated, "
        f"{s['episodes_exported']} exported to {s['root']} ({s['wall_s']:.0f} s)"
    ]
    if s["finished_earlier"]:
        lines.append(f"  {s['finished_earlier']} variant run(s) were finished by an earlier run")
    if s.get("left_to_another_batch"):
        lines.append(f"  {s['left_to_another_batch']} variant run(s) left to another batch on "
                     "this store (it holds their leases)")  # fmt: skip
    for demo, row in s["demos"].items():
        lines.append(f"  {demo}: {row['validated']}/{row['total']} ({row['rate']:.0%})")
        lines += [f"    {n}x {why}" for why, n in row["failures"].items()]
    return "\n".join(lines)


def _cmd_augment(args: argparse.Namespace) -> int:
    from demobridge.store_cli import open_store

    store = open_store(args.store, required=False)
    try:
        summary = augment(args, store)
    finally:
        if store is not None:
            store.close()
    print(json.dumps(summary) if args.json else format_summary(summary))
    return 0 if summary["validated"] else 1


def register(sub: Any, add_batch_args: Any) -> None:
    p = sub.add_parser("augment", help="N object-moved variants of a demo, validated, exported")
    p.add_argument("--scene", required=True, help="a task (mug_on_plate, ...) or a scene YAML")
    p.add_argument("--demo", type=A.in_file, nargs="+", required=True, help="source demo(s)")
    p.add_argument("--variants", type=A.count, default=10, help="variants per source demo")
    p.add_argument("--seed", type=A.seed, default=0)
    p.add_argument("--root", type=A.out_dir, required=True, help="the LeRobot dataset folder")
    p.add_argument("--repo-id", default=None)
    p.add_argument("--cameras", type=A.cameras, default=["front"])
    p.add_argument("--image-size", type=A.image_size, default=224)
    p.add_argument("--resume", action="store_true", help="append to an existing dataset")
    p.add_argument("--move-support", action="store_true", help="move the target object too")
    p.add_argument("--distractors", type=A.nonnegative_count, default=0)
    p.add_argument("--distractor-meshes", type=A.in_file, nargs="+", default=None)
    p.add_argument("--yaw-deg", type=float, default=180.0, help="turn objects by up to this")
    p.add_argument(
        "--match-env",
        action="store_true",
        help="draw the objects' start poses from the task env's own reset distribution "
        "(the states a policy is evaluated in) instead of the whole reachable table",
    )
    p.add_argument("--json", action="store_true")
    add_batch_args(p)
    p.set_defaults(func=_cmd_augment)
