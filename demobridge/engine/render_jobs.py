"""Exporting rollouts that are already validated, with the cameras rendered by workers.

A :class:`RenderJob` carries one rollout (its stored physics states, a few hundred KB) and
the export cameras; a worker renders every step from the states with a render env it keeps
per scene, and the driver's one writer encodes and appends the episodes in order of
completion. :func:`export_with_workers` is ``demobridge export lerobot --workers W``,
``store export --workers W`` and ``bench export --workers W``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, cast

from tqdm import tqdm

from demobridge.engine.jobs import JobResult, render_frames, worker_name
from demobridge.engine.pool import make_pool
from demobridge_env.env import DemoBridgeEnv
from retarget.rollout import Rollout

if TYPE_CHECKING:
    from export.report import ExportReport


@dataclass(frozen=True)
class RenderJob:
    run_id: int  # the rollout's place in the export call
    rollout: Rollout
    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    single_use: ClassVar[bool] = False

    @property
    def scene_key(self) -> str:
        r = self.rollout
        return "render:" + json.dumps(
            [r.env_id, r.env_kwargs, self.cameras, self.image_size], sort_keys=True, default=str
        )

    def make_service(self) -> RenderService:
        return RenderService(self)


class RenderService:
    def __init__(self, job: RenderJob) -> None:
        env = job.rollout.make_env(
            obs_type="pixels_agent_pos", cameras=list(job.cameras), image_size=job.image_size
        )
        self.env = cast(DemoBridgeEnv, env.unwrapped)

    def run(self, job: RenderJob) -> JobResult:
        start = time.perf_counter()
        out = render_frames(self.env, job.rollout, job.cameras)
        elapsed = time.perf_counter() - start
        return JobResult(job.run_id, None, frames=out, times_s={"rendering": elapsed},
                         worker=worker_name())  # fmt: skip

    def close(self) -> None:
        self.env.close()


def export_with_workers(
    rollouts: Sequence[Rollout],
    repo_id: str,
    root: Path,
    cameras: Sequence[str],
    *,
    workers: int,
    ray_address: str | None = None,
    resume: bool = False,
    image_size: tuple[int, int] = (224, 224),
    sources: Sequence[str] | None = None,
    progress: bool = True,
    **export_kwargs: Any,
) -> ExportReport:
    """Like :func:`export.export_rollouts` (the same checks, first, for every rollout), with
    the cameras rendered on ``workers`` workers; episodes are appended as they are rendered."""
    from export import export_rollouts
    from export.checks import check_export
    from export.report import combine_reports

    names = list(sources) if sources is not None else [f"rollout {i}" for i in range(len(rollouts))]
    check_export(rollouts, repo_id, root, cameras, resume=resume, image_size=image_size,
                 sources=names, **export_kwargs)  # fmt: skip
    jobs = [RenderJob(i, r, tuple(cameras), image_size) for i, r in enumerate(rollouts)]
    pool = make_pool(workers, ray_address)
    reports: list[ExportReport] = []
    if hasattr(pool, "info"):
        pool.info()  # every worker up: the export's wall time starts here
    start = time.perf_counter()
    try:
        bar = tqdm(total=len(jobs), desc="export", unit="episode", disable=not progress)
        for out in pool.imap(jobs):  # type: ignore[arg-type]
            if out.error is not None:
                raise RuntimeError(f"{names[out.run_id]}: rendering failed: {out.error}")
            reports.append(
                export_rollouts(
                    [rollouts[out.run_id]], repo_id, root, cameras, resume=resume or bool(reports),
                    image_size=image_size, sources=[names[out.run_id]], frames=[out.frames],
                    progress=False, **export_kwargs,
                )
            )  # fmt: skip
            bar.update()
        bar.close()
    finally:
        pool.close()
    if not reports:
        raise RuntimeError("no episode was exported")
    return dataclasses.replace(combine_reports(reports), wall_time_s=time.perf_counter() - start)
