"""``demobridge generate``: demonstrations in, a LeRobot dataset of validated rollouts out.

Each demonstration (N seeded noisy synthetic ones, or the demo files of a folder) is
retargeted in the task's env, in this process (``--workers 1``) or on Ray workers; a rollout
that passed every check is appended to the dataset as soon as it is done, so an interrupted
run keeps what it finished. Rerun with ``--resume`` to go on (rollouts already in the dataset
are skipped), or give a project store (``--store DIR``, or a store folder found from the
working directory): then every demo and run is recorded, and the same command started again
redoes only the runs it had not finished and exports every validated run exactly once.
Demonstrations that fail are reported and never exported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from demobridge.engine import batch as engine
from demobridge.engine.jobs import Job, default_config
from demobridge.engine.pool import check_workers, make_pool
from demobridge.engine.sink import DatasetSink
from demobridge.retarget_run import check_task
from demobridge.store import Store
from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo, save_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID
from tasks.synthetic.demos import noisy_synthetic_demo

if TYPE_CHECKING:
    from export.report import ExportReport


@dataclass
class GenerateReport:
    task: str
    root: Path
    repo_id: str
    exported: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (demo, why)
    exports: list[ExportReport] = field(default_factory=list)  # one per exported rollout
    already_done: int = 0  # runs a store had finished in an earlier, interrupted batch
    batch: engine.BatchReport | None = None

    def summary(self) -> str:
        n = len(self.exported) + len(self.failed)
        lines = [f"{self.task}: {len(self.exported)}/{n} demonstrations exported to {self.root}"]
        if self.already_done:
            lines.append(f"  {self.already_done} run(s) were finished by an earlier batch")
        elsewhere = len(self.batch.elsewhere) if self.batch is not None else 0
        if elsewhere:
            lines.append(f"  {elsewhere} run(s) left to another batch working on this store "
                         "(it holds their leases; see `demobridge store list`)")  # fmt: skip
        lines += [f"  skipped {demo}: {why}" for demo, why in self.failed]
        if self.exports:
            from export.report import combine_reports

            lines.append(combine_reports(self.exports).summary())  # the whole batch
        return "\n".join(lines)


@dataclass(frozen=True)
class DemoSource:
    name: str
    load: Callable[[], Demo]
    kind: str  # file or synthetic
    path: Path | None  # the file, for a file demo


def demo_sources(task: str, count: int, seed: int, demo_dir: Path | None) -> list[DemoSource]:
    """Each demonstration is loaded when its turn comes, so one bad file is reported as that
    demo's failure and the batch goes on."""
    if demo_dir is None:
        if task == SCENE_ENV_ID:
            raise DemoBridgeError("generate --scene needs --demo-dir with the scene's demo files")
        return [
            DemoSource(
                f"synthetic:{task}:seed={seed * 1000 + i}",
                partial(lambda s: noisy_synthetic_demo(task, s)[0], seed * 1000 + i),
                "synthetic",
                None,
            )
            for i in range(count)
        ]
    files = sorted(demo_dir.glob("*.npz"))[:count]
    if not files:
        raise DemoBridgeError(f"no demo files (*.npz) in {demo_dir}")
    return [DemoSource(str(f.resolve()), partial(load_demo, f), "file", f) for f in files]


def _check_cameras(cameras: list[str], available: tuple[str, ...]) -> None:
    unknown = [c for c in cameras if c not in available]
    if unknown:
        raise DemoBridgeError(
            f"unknown camera(s) {unknown}; cameras in the scene: {', '.join(available)}"
        )


def _camera_names(env_id: str, kwargs: dict[str, Any]) -> tuple[str, ...]:
    env = make(env_id, **kwargs).unwrapped
    try:
        return tuple(env.compiled.camera_names)  # type: ignore[attr-defined]
    finally:
        env.close()


def generate(
    task: str,
    demos: int,
    seed: int,
    root: Path,
    repo_id: str,
    cameras: list[str],
    *,
    demo_dir: Path | None = None,
    runs_dir: Path | None = None,
    resume: bool = False,
    image_size: tuple[int, int] = (224, 224),
    scene: Path | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    store: Store | None = None,
    progress: bool = True,
) -> GenerateReport:
    env_id = SCENE_ENV_ID if scene is not None else check_task(task)
    check_workers(workers)
    if demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {demos}")
    base_kwargs: dict[str, Any] = dict(RETARGET_ENV_KWARGS)
    if scene is not None:
        base_kwargs = {"scene": str(scene), **base_kwargs}
    sink = DatasetSink(root, repo_id, cameras, image_size, resume, store)  # a bad --root: now
    report = GenerateReport(task if scene is None else str(scene), root, repo_id)
    _check_cameras(cameras, _camera_names(env_id, base_kwargs))
    config = default_config()
    jobs, run_dirs, names = [], {}, {}
    scene_id = None
    if store is not None:
        name = scene.stem if scene is not None else task
        scene_id = store.add_scene(name, env_id, str(scene) if scene is not None else None)
        store.requeue_unfinished()
    for i, source in enumerate(demo_sources(env_id if scene else task, demos, seed, demo_dir)):
        run_seed = seed * 1000 + i
        try:
            demo = source.load()
        except DemoBridgeError as exc:  # bad input: say which demo, go on with the rest
            report.failed.append((source.name, str(exc)))
            continue
        kwargs = dict(base_kwargs)
        if scene is not None:
            kwargs["demo"] = source.name
        run_id = i
        if store is not None and scene_id is not None:
            run_id, run_dir, finished, demo = _store_run(
                store, scene_id, source, demo, run_seed, config
            )
            run_dirs[run_id] = run_dir
            if finished:
                report.already_done += 1
                continue
        elif runs_dir is not None:
            run_dirs[run_id] = runs_dir / f"{i:04d}"
        names[run_id] = source.name
        jobs.append(Job(run_id, env_id, kwargs, demo, run_seed, config, tuple(cameras), image_size))
    if store is not None:
        sink.reconcile(set(run_dirs))  # a killed batch's validated runs, exported once
    pool = make_pool(workers, ray_address)
    try:
        result = engine.run_batch(
            jobs, pool, store=store, sink=sink, run_dirs=run_dirs, names=names,
            progress=progress,
        )  # fmt: skip
    finally:
        pool.close()
    report.batch = result
    for outcome in result.outcomes:
        if outcome.status == "validated":
            report.exported.append(outcome.name)
        else:
            report.failed.append((outcome.name, outcome.failure or "not validated"))
    report.exports = list(sink.exports)
    return report


def _store_run(
    store: Store,
    scene_id: int,
    source: DemoSource,
    demo: Demo,
    seed: int,
    config: dict[str, Any],
) -> tuple[int, Path, bool, Demo]:
    """The store's run for this demo and seed: (id, run folder, finished already, the demo
    as its stored file reads, which is what any later rerun of the run will read too)."""
    path = source.path
    if path is None:  # a synthetic demo is kept as a file, so the run can be looked at again
        path = store.demos_dir / (source.name.replace(":", "_").replace("=", "") + ".npz")
        if not path.is_file():
            save_demo(demo, path)
    demo_id = store.add_demo(scene_id, source.name, source.kind, path, source=source.name)
    run_id, _ = store.add_run(demo_id, "retarget", seed, config)
    row = store.run(run_id)
    finished = row.status in ("validated", "failed")
    return run_id, Path(str(row.run_dir)), finished, demo if finished else load_demo(path)
