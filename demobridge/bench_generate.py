"""``demobridge bench generate``: validated episodes per hour and frames per second, 1 worker
against W workers on the same demos, in one invocation.

Both batches retarget the same seeded noisy synthetic demos, render the export cameras in the
workers and append to a fresh dataset in a temporary folder. The clock starts once the pool
is up (Ray's start-up and the actors' first import are reported apart as ``startup_s``); each
worker still compiles its scene's planner inside the timed part. The time shares add up the
workers' planning, physics (the rest of retargeting) and rendering, and the writer's
encoding, over the 1-worker batch, where nothing overlaps.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from demobridge.engine.batch import BatchReport, run_batch
from demobridge.engine.jobs import Job, default_config
from demobridge.engine.pool import Pool, check_workers, make_pool
from demobridge.engine.sink import DatasetSink
from demobridge.retarget_run import check_task
from demobridge_env.errors import DemoBridgeError
from tasks.registry import RETARGET_ENV_KWARGS
from tasks.synthetic.demos import noisy_synthetic_demo

FORMAT_VERSION = 1


def _jobs(task: str, demos: int, seed: int, cameras: tuple[str, ...], size: int) -> list[Job]:
    env_id = check_task(task)
    config = default_config()
    return [
        Job(i, env_id, dict(RETARGET_ENV_KWARGS), noisy_synthetic_demo(task, seed * 1000 + i)[0],
            seed * 1000 + i, config, cameras, (size, size), label=f"{task} seed {seed * 1000 + i}")
        for i in range(demos)
    ]  # fmt: skip


def _one(jobs: list[Job], workers: int, address: str | None, folder: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    pool: Pool = make_pool(workers, address)
    if hasattr(pool, "info"):
        pool.info()  # every actor up before the clock starts
    startup = time.perf_counter() - t0
    try:
        sink = DatasetSink(
            folder / f"w{workers}", "local/bench_generate", jobs[0].cameras,
            jobs[0].image_size, False,
        )  # fmt: skip
        report: BatchReport = run_batch(jobs, pool, sink=sink, progress=False)
    finally:
        pool.close()
    hours = report.wall_s / 3600.0
    return {
        "workers": workers,
        "validated": len(report.validated),
        "demos": len(jobs),
        "wall_s": report.wall_s,
        "startup_s": startup,
        "frames": report.frames_exported(),
        "episodes_per_hour": len(report.validated) / hours if hours > 0 else 0.0,
        "frames_per_s": report.frames_exported() / report.wall_s if report.wall_s else 0.0,
        "time_share": report.time_share(),
    }


def bench_generate(
    demos: int = 10,
    workers: int = 2,
    *,
    task: str = "mug_on_plate",
    seed: int = 0,
    cameras: tuple[str, ...] = ("front", "stereo_left"),
    image_size: int = 224,
    ray_address: str | None = None,
) -> dict[str, Any]:
    check_workers(workers)
    if workers < 2 and ray_address is None:
        raise DemoBridgeError(
            f"bench generate compares 1 worker with --workers W >= 2, got {workers}"
        )
    if demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {demos}")
    jobs = _jobs(task, demos, seed, tuple(cameras), image_size)
    with tempfile.TemporaryDirectory(prefix="demobridge-bench-generate-") as tmp:
        one = _one(jobs, 1, None, Path(tmp))
        many = _one(jobs, workers, ray_address, Path(tmp))
    w = str(workers)
    return {
        "format_version": FORMAT_VERSION,
        "episodes_per_hour": {"1": one["episodes_per_hour"], w: many["episodes_per_hour"]},
        "frames_per_s": {"1": one["frames_per_s"], w: many["frames_per_s"]},
        "speedup": many["episodes_per_hour"] / one["episodes_per_hour"]
        if one["episodes_per_hour"]
        else 0.0,
        "time_share": one["time_share"],
        "time_share_by_workers": {"1": one["time_share"], w: many["time_share"]},
        "runs": {"1": one, w: many},
        "task": task,
        "cameras": list(cameras),
        "image_size": [image_size, image_size],
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "machine": platform.machine(),
    }


def format_bench(r: dict[str, Any]) -> str:
    (k1, one), (kw, many) = r["runs"].items()
    size = r["image_size"]
    lines = [
        f"bench generate, {r['task']}: {one['demos']} demos, cameras {', '.join(r['cameras'])} "
        f"at {size[0]}x{size[1]}",
        f"  {'workers':>8s} {'validated':>10s} {'wall s':>8s} {'episodes/h':>11s} "
        f"{'frames/s':>9s} {'startup s':>10s}",
    ]
    for row in (one, many):
        lines.append(
            f"  {row['workers']:>8d} {row['validated']:>6d}/{row['demos']:<3d} "
            f"{row['wall_s']:>8.1f} {row['episodes_per_hour']:>11.0f} "
            f"{row['frames_per_s']:>9.1f} {row['startup_s']:>10.1f}"
        )
    share = ", ".join(f"{k} {v:.0%}" for k, v in r["time_share"].items())
    lines += [
        f"  speed-up {kw} vs {k1} worker: {r['speedup']:.2f}x",
        f"  time share (1 worker): {share}",
        f"  machine: {r['cpu_count']} CPUs, load average {r['load_average_1min']:.1f}",
    ]
    return "\n".join(lines)
