"""``demobridge store ...``: the project store from the command line.

``init`` makes a project folder; ``list`` and ``show`` read it; ``check`` lists what is
damaged (the database, run folders, demo files, datasets) and ``rebuild`` recreates a lost
or damaged database from the run folders and datasets on disk; ``rerun`` and
``retry-failed`` retarget recorded demos again (another config or seed) as new runs;
``reject`` keeps a run out of every dataset; ``export`` appends the validated runs a dataset
lacks; ``add-demo`` registers a demo file. Commands that need a store take ``--store DIR``
or find the project folder from the working directory.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import demobridge.store.leases as leases
from demobridge import args as A
from demobridge.store import Store, StoreError, find_store
from demobridge.store_repair_cli import cmd_check, cmd_rebuild, guarded
from demobridge_env.errors import DemoBridgeError


def open_store(path: str | None, required: bool = True) -> Store | None:
    """``--store DIR``, else the project folder holding the working directory."""
    if path is not None:
        return Store.open(Path(path))
    found = find_store()
    if found is None:
        if required:
            raise StoreError(
                "no project store: pass --store DIR, run this inside a project folder, or "
                "make one with `demobridge store init DIR`"
            )
        return None
    return Store.open(found)


def _need(args: argparse.Namespace) -> Store:
    store = open_store(args.store)
    assert store is not None
    return store


def _cmd_init(args: argparse.Namespace) -> int:
    with Store.init(Path(args.dir)) as store:
        print(f"project store at {store.root} (runs/, demos/, demobridge.db)")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    with _need(args) as store:
        runs = store.runs(status=args.status, scene=args.scene)
        held = {lease.run_id: lease.as_dict() for lease in leases.live(store.conn)}
        if args.json:
            print(json.dumps([{**asdict(r), "lease": held.get(r.id)} for r in runs]))
            return 0
        counts = ", ".join(f"{k} {v}" for k, v in store.counts().items() if v)
        print(f"{store.root}: {len(store.scenes())} scene(s), {len(store.demos())} demo(s), "
              f"runs: {counts or 'none'}")  # fmt: skip
        for r in runs:
            took = r.times.get("total")
            print(
                f"  run {r.id:>5d}  {r.scene:<14s} {r.kind:<8s} {r.status:<9s} "
                f"{(r.stage or '-'):<9s} seed {r.seed:<6d} "
                f"{f'{took:6.1f} s' if took else '       -'}  {r.demo}"
                + ("  [rejected]" if r.rejected else "")
            )
        for d in store.datasets():
            print(f"  dataset {d.id}: {d.repo_id} at {d.root} ({d.episodes} episodes)")
        for run_id, lease in held.items():
            print(f"  lease on run {run_id}: batch {lease['batch']} on {lease['host']} "
                  f"pid {lease['pid']}, expires in {lease['expires_in_s']:.0f} s")  # fmt: skip
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    with _need(args) as store:
        run = store.run(args.run_id)
        episodes = [
            {"dataset": int(e["dataset_id"]), "episode_index": int(e["episode_index"])}
            for e in store.episodes()
            if int(e["run_id"]) == run.id
        ]
        out: dict[str, Any] = {**asdict(run), "episodes": episodes}
        out["attempts"] = [
            {k: v for k, v in asdict(a).items() if k not in ("id", "run_id")}
            for a in leases.attempts(store.conn, run.id)
        ]
        out.pop("config")
        if args.json:
            print(json.dumps(out))
        else:
            for key, value in out.items():
                print(f"{key:>12s}: {value}")
    return 0


def _cmd_reject(args: argparse.Namespace) -> int:
    with _need(args) as store:
        store.set_rejected(args.run_id, not args.undo)
        print(f"run {args.run_id} {'accepted again' if args.undo else 'rejected'}")
    return 0


def _cmd_add_demo(args: argparse.Namespace) -> int:
    from demobridge.retarget_run import check_task
    from demobridge_env.demo_io import load_demo
    from tasks.registry import SCENE_ENV_ID

    if (args.task is None) == (args.scene is None):
        raise DemoBridgeError("give exactly one of --task NAME or --scene SCENE.yaml")
    load_demo(Path(args.demo))  # a bad file is refused before anything is recorded
    with _need(args) as store:
        if args.task is not None:
            scene_id = store.add_scene(args.task, check_task(args.task))
        else:
            spec = Path(args.scene).resolve()
            scene_id = store.add_scene(args.scene_name or spec.stem, SCENE_ENV_ID, str(spec))
        name = args.name or Path(args.demo).stem
        copy = store.demos_dir / f"{name}.npz"
        if not copy.exists():
            shutil.copyfile(args.demo, copy)
        demo_id = store.add_demo(
            scene_id, name, "file", copy, source=str(Path(args.demo).resolve())
        )
        print(json.dumps({"demo_id": demo_id, "name": name, "path": str(copy)}))
    return 0


def _cmd_rerun(args: argparse.Namespace) -> int:
    from demobridge.engine.runs import load_config, new_runs

    with _need(args) as store:
        runs = [store.run(i) for i in args.run_ids]
        config = load_config(_path(args.planner_config), _path(args.coordinator_config))
        ids = new_runs(store, runs, config, args.seed)
        return _execute(store, ids, args)


def _cmd_retry_failed(args: argparse.Namespace) -> int:
    from demobridge.engine.runs import load_config, new_runs

    with _need(args) as store:
        store.requeue_unfinished()  # runs a killed batch or a lost worker left behind
        done = {r.demo_id for r in store.runs(status="validated")}
        failed = [r for r in store.runs(status="failed") if r.demo_id not in done]
        latest: dict[int, Any] = {}
        for run in failed:  # the most recent failure of each demo
            latest[run.demo_id] = run
        config = load_config(_path(args.planner_config), _path(args.coordinator_config))
        ids = new_runs(store, list(latest.values()), config)
        ids += [r.id for r in store.runs(status="pending")]
        return _execute(store, sorted(set(ids)), args)


def _execute(store: Store, ids: list[int], args: argparse.Namespace) -> int:
    from demobridge.engine.batch import run_batch
    from demobridge.engine.pool import make_pool
    from demobridge.engine.runs import job_for

    todo = [r for r in store.runs(ids=ids) if r.status not in ("validated", "failed")]
    jobs = [job_for(store, r) for r in todo]
    pool = make_pool(args.workers, args.ray_address)
    try:
        report = run_batch(
            jobs, pool, store=store,
            run_dirs={r.id: Path(str(r.run_dir)) for r in todo},
            names={r.id: r.demo for r in todo},
        )  # fmt: skip
    finally:
        pool.close()
    rows = [store.run(i) for i in ids]
    if args.json:
        print(json.dumps({"run_ids": ids, "runs": [
            {"run_id": r.id, "status": r.status, "stage": r.stage, "failure": r.failure}
            for r in rows]}))  # fmt: skip
    else:
        for r in rows:
            print(f"run {r.id}: {r.status} (stage {r.stage or '-'}) {r.failure or ''}".rstrip())
        print(f"{len(report.validated)}/{len(rows)} validated; {report.wall_s:.1f} s")
    return 0 if all(r.status == "validated" for r in rows) else 1


def _cmd_export(args: argparse.Namespace) -> int:
    from demobridge.engine.sink import DatasetSink

    with _need(args) as store:
        store.check_datasets_on_disk()
        start = time.perf_counter()
        repo_id = args.repo_id or f"demobridge/{Path(args.root).name}"
        sink = DatasetSink(
            Path(args.root), repo_id, args.cameras, (args.image_size, args.image_size),
            args.resume, store,
        )  # fmt: skip
        exported = sink.reconcile(set(args.runs) if args.runs else None)
        total = store.episode_count(sink.dataset_id or 0)
        print(json.dumps({"exported_runs": exported, "dataset_episodes": total,
                          "root": str(Path(args.root).resolve()),
                          "wall_s": round(time.perf_counter() - start, 2)}))  # fmt: skip
    return 0


def record_retarget(
    store: Store, args: argparse.Namespace, result: Any, config: dict[str, Any]
) -> int:
    """Record a ``demobridge retarget`` run (its folder is ``--out``) in the store."""
    from demobridge.retarget_run import check_task
    from tasks.registry import SCENE_ENV_ID

    if args.task is not None:
        scene_id = store.add_scene(args.task, check_task(args.task))
    else:
        spec = Path(args.scene).resolve()
        scene_id = store.add_scene(spec.stem, SCENE_ENV_ID, str(spec))
    demo = Path(args.demo).resolve()
    demo_id = store.demo_with_path(scene_id, demo)  # a demo the store has: its own row
    if demo_id is None:
        demo_id = store.add_demo(scene_id, str(demo), "file", demo, source=str(demo))
    run_id, _ = store.add_run(demo_id, "retarget", args.seed, config, run_dir=Path(args.out))
    store.start_run(run_id, "cli")
    report = result.report
    store.finish_run(
        run_id, "validated" if report.success else "failed", stage=report.stage,
        failure=report.failure, attempts=len(report.attempts), times=dict(report.times_s),
    )  # fmt: skip
    return run_id


def _path(text: str | None) -> Path | None:
    return Path(text) if text else None


def register(sub: Any) -> None:
    store = sub.add_parser("store", help="the project store: runs, demos, datasets (SQLite)")
    ssub = store.add_subparsers(dest="store_command", required=True)

    def cmd(name: str, func: Any, help: str) -> argparse.ArgumentParser:
        p = ssub.add_parser(name, help=help)
        if name != "init":
            p.add_argument(
                "--store", type=A.in_dir, default=None,
                help="project folder (default: found from the working directory)",
            )  # fmt: skip
        p.set_defaults(func=guarded(func))
        return p

    p = cmd("init", _cmd_init, "make a project folder (demobridge.db, runs/, demos/)")
    p.add_argument("dir", nargs="?", default=".", type=A.out_dir, help="folder (default: .)")
    p = cmd("check", cmd_check, "list what is damaged: database, run folders, demos, datasets")
    p.add_argument("--json", action="store_true")
    p = cmd("rebuild", cmd_rebuild, "recreate the database from the run folders and datasets")
    p.add_argument(
        "--dataset",
        action="append",
        default=[],
        type=A.in_dir,
        metavar="ROOT",
        help="a dataset outside the project folder no run recorded (repeatable)",
    )
    p.add_argument("--force", action="store_true", help="rebuild a database that is not damaged")
    p.add_argument("--json", action="store_true")
    p = cmd("list", _cmd_list, "every run with its status and stage, and the datasets")
    p.add_argument("--status", choices=("pending", "running", "validated", "failed", "error"))
    p.add_argument("--scene", default=None)
    p.add_argument("--json", action="store_true")
    p = cmd("show", _cmd_show, "one run: status, stage, failure, timings, folder, episodes")
    p.add_argument("run_id", type=A.count)
    p.add_argument("--json", action="store_true")
    p = cmd("reject", _cmd_reject, "keep a run out of every dataset (--undo to take it back)")
    p.add_argument("run_id", type=A.count)
    p.add_argument("--undo", action="store_true")
    p = cmd("add-demo", _cmd_add_demo, "register a demo file (copied into demos/)")
    p.add_argument("--task", default=None)
    p.add_argument("--scene", type=A.in_file, default=None)
    p.add_argument("--demo", type=A.in_file, required=True)
    p.add_argument("--name", default=None, help="the demo's name (default: the file stem)")
    p.add_argument("--scene-name", default=None, help="the scene's name (default: its stem)")
    for name, func, help in (
        ("rerun", _cmd_rerun, "retarget runs' demos again as new runs (another config/seed)"),
        ("retry-failed", _cmd_retry_failed, "retarget failed demos again, finish unfinished runs"),
    ):  # fmt: skip
        p = cmd(name, func, help)
        if name == "rerun":
            p.add_argument("run_ids", type=A.count, nargs="+", metavar="RUN_ID")
            p.add_argument("--seed", type=A.seed, default=None)
        p.add_argument("--planner-config", type=A.in_file, default=None)
        p.add_argument("--coordinator-config", type=A.in_file, default=None)
        p.add_argument("--workers", type=A.workers, default=1)
        p.add_argument("--ray-address", default=None, help="join this Ray cluster (HOST:PORT)")
        p.add_argument("--json", action="store_true")
    p = cmd("export", _cmd_export, "append the validated runs a dataset lacks (never twice)")
    p.add_argument("--root", type=A.out_dir, required=True, help="the LeRobot dataset folder")
    p.add_argument("--repo-id", default=None)
    p.add_argument("--cameras", type=A.cameras, default=["front"])
    p.add_argument("--image-size", type=A.image_size, default=224)
    p.add_argument("--runs", type=A.count, nargs="+", default=None, help="only these runs")
    p.add_argument("--resume", action="store_true", help="append to a dataset made elsewhere")
