"""``demobridge bench export``: LeRobot export throughput and dataset size per rollout minute.

Scripted MugOnPlate-v0 rollouts are recorded first (not timed), then exported to a fresh
dataset in a temporary folder; the figures are the export's own (render + encode + write).
"""

from __future__ import annotations

import os
import platform
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from demobridge.scripted_rollouts import MUG_ON_PLATE, mug_on_plate_rollout
from demobridge_env.errors import DemoBridgeError


def bench_export(
    env_id: str = MUG_ON_PLATE,
    *,
    episodes: int = 3,
    seed: int = 0,
    cameras: Sequence[str] = ("front", "stereo_left"),
    image_size: tuple[int, int] = (224, 224),
    environment_state: bool = True,
    streaming_encoding: bool = True,
    workers: int = 1,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """The export's figures; with ``workers`` > 1 also the same rollouts exported with the
    cameras rendered on that many workers (the pool's start-up not timed), and the ratio."""
    from export import export_rollouts

    if env_id != MUG_ON_PLATE:
        raise DemoBridgeError(
            f"bench export has a scripted rollout for {MUG_ON_PLATE} only, got {env_id!r}"
        )
    if episodes < 1:
        raise DemoBridgeError(f"--episodes must be >= 1, got {episodes}")
    rollouts = [mug_on_plate_rollout(seed + i) for i in range(episodes)]
    with tempfile.TemporaryDirectory(prefix="demobridge-bench-export-") as tmp:
        report = export_rollouts(
            rollouts,
            "local/bench_export",
            Path(tmp) / "dataset",
            cameras,
            image_size=image_size,
            environment_state=environment_state,
            progress=False,
            streaming_encoding=streaming_encoding,
        )
    out: dict[str, Any] = {}
    if workers > 1 or ray_address is not None:
        out = _with_workers(rollouts, cameras, image_size, environment_state, workers,
                            ray_address, report.frames_per_s)  # fmt: skip
    return {
        **out,
        "env_id": env_id,
        "episodes": report.episodes_written,
        "frames": report.frames_written,
        "cameras": list(report.cameras),
        "image_size": list(image_size),
        "streaming_encoding": streaming_encoding,
        "wall_time_s": report.wall_time_s,
        "frames_per_s": report.frames_per_s,
        "bytes": report.bytes_written,
        "mb_per_rollout_minute": report.bytes_per_rollout_minute / 1e6,
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "machine": platform.machine(),
    }


def _with_workers(
    rollouts: list[Any],
    cameras: Sequence[str],
    image_size: tuple[int, int],
    environment_state: bool,
    workers: int,
    ray_address: str | None,
    one_fps: float,
) -> dict[str, Any]:
    import time

    from demobridge.engine.render_jobs import export_with_workers

    with tempfile.TemporaryDirectory(prefix="demobridge-bench-export-") as tmp:
        start = time.perf_counter()
        report = export_with_workers(
            rollouts, "local/bench_export", Path(tmp) / "dataset", cameras, workers=workers,
            ray_address=ray_address, image_size=image_size,
            environment_state=environment_state, progress=False,
        )  # fmt: skip
        wall = time.perf_counter() - start
    fps = report.frames_written / report.wall_time_s if report.wall_time_s else 0.0
    overall = report.frames_written / wall
    return {
        "workers": workers,
        "workers_frames_per_s": fps,
        "workers_frames_per_s_with_startup": overall,
        "workers_speedup": fps / one_fps if one_fps else 0.0,
    }


def format_bench(r: dict[str, Any]) -> str:
    w, h = r["image_size"]
    return "\n".join(
        [
            f"LeRobot export, {r['env_id']}: {r['episodes']} episodes, {r['frames']} frames, "
            f"cameras {', '.join(r['cameras']) or '(none)'} at {w}x{h}, "
            f"streaming encoding {'on' if r['streaming_encoding'] else 'off'}",
            f"  throughput : {r['frames_per_s']:.1f} frames/s ({r['wall_time_s']:.1f} s)",
            *(
                [
                    f"  {r['workers']} workers: {r['workers_frames_per_s']:.1f} frames/s "
                    f"({r['workers_speedup']:.2f}x; {r['workers_frames_per_s_with_startup']:.1f} "
                    "with the pool's start-up)"
                ]
                if "workers" in r
                else []
            ),
            f"  size       : {r['mb_per_rollout_minute']:.2f} MB per minute of rollout "
            f"({r['bytes'] / 1e6:.2f} MB)",
            f"  machine    : {r['cpu_count']} CPUs, load average {r['load_average_1min']:.1f}",
        ]
    )
