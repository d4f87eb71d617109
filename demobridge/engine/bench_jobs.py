"""The task benchmark (``bench tasks --workers W``) as pool jobs.

A :class:`BenchJob` is one (task, method, demo seed) cell of the benchmark; its service holds
what the serial benchmark builds once per task: the env, the judging env and the coordinator.
Results are put back in the serial order, so the table is the same for any worker count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from demobridge.engine.jobs import JobResult, worker_name
from demobridge.engine.pool import make_pool
from retarget.bench.tasks import ENV_KWARGS, DemoResult, run_one, task_env
from retarget.coordinator.coordinator import Coordinator
from tasks.registry import TASK_ENV_IDS


@dataclass(frozen=True)
class BenchJob:
    run_id: int  # the row's place in the serial order
    task: str
    method: str
    demo_seed: int
    single_use: ClassVar[bool] = False

    @property
    def scene_key(self) -> str:
        return f"bench-tasks:{self.task}"

    def make_service(self) -> TaskBenchService:
        return TaskBenchService(self.task)


class TaskBenchService:
    def __init__(self, task: str) -> None:
        self.env, self.judge_env = task_env(task), task_env(task)
        self.coordinator = Coordinator(self.env, TASK_ENV_IDS[task], env_kwargs=ENV_KWARGS)

    def run(self, job: BenchJob) -> JobResult:
        result, _ = run_one(
            job.task, job.method, job.demo_seed, self.env, self.judge_env, self.coordinator
        )
        return JobResult(job.run_id, None, value=result, worker=worker_name())

    def close(self) -> None:
        self.env.close()
        self.judge_env.close()


def run_task_bench_parallel(
    tasks: Sequence[str],
    methods: Sequence[str],
    demos: int,
    seed: int,
    workers: int,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[DemoResult]:
    cells = [(t, m, seed * 1000 + i) for t in tasks for i in range(demos) for m in methods]
    jobs = [
        BenchJob(k, task, method, demo_seed) for k, (task, method, demo_seed) in enumerate(cells)
    ]
    rows: dict[int, Any] = {}
    pool = make_pool(workers, ray_address)
    try:
        for out in pool.imap(jobs):  # type: ignore[arg-type]
            if out.value is None:
                raise RuntimeError(f"benchmark job {out.run_id} failed: {out.error}")
            rows[out.run_id] = out.value
            if progress is not None:
                r: DemoResult = out.value
                progress(f"{r.task} {r.method} seed {r.demo_seed}: {r.reason or 'place'}")
    finally:
        pool.close()
    return [rows[k] for k in sorted(rows)]
