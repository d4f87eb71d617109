"""The batch driver: jobs out to a pool, results into run folders, the store and one dataset.

For every result, in order of completion: the run folder is written (atomic files), the run's
outcome is recorded in the store, and a validated rollout is appended to the dataset by the
driver's one :class:`~demobridge.engine.sink.DatasetSink`. A job whose worker died past its
retries is left 'error' in the store and done again by the next run of the batch, as is any
run a killed driver left 'running'.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from demobridge.engine.jobs import Job, JobResult
from demobridge.engine.pool import Pool
from demobridge.engine.sink import DatasetSink
from demobridge.store import Store

SHARES = ("planning", "physics", "rendering", "encoding")


@dataclass(frozen=True)
class Outcome:
    run_id: int
    name: str
    group: str  # the source demo of a variant (augment reports per source)
    status: str  # validated, failed or error
    stage: str | None
    failure: str | None
    frames: int
    times_s: dict[str, float]
    episode: int | None = None


@dataclass
class BatchReport:
    outcomes: list[Outcome] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)  # runs the store had finished already
    recovered: list[int] = field(default_factory=list)  # exported by reconcile
    wall_s: float = 0.0
    encode_s: float = 0.0
    workers: int = 1

    @property
    def validated(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == "validated"]

    def frames_exported(self) -> int:
        return sum(o.frames for o in self.validated if o.episode is not None)

    def time_share(self) -> dict[str, float]:
        totals = {k: 0.0 for k in SHARES}
        for o in self.outcomes:
            for k in ("planning", "physics", "rendering"):
                totals[k] += o.times_s.get(k, 0.0)
        totals["encoding"] = self.encode_s
        whole = sum(totals.values())
        return {k: (v / whole if whole > 0 else 0.0) for k, v in totals.items()}


def run_batch(
    jobs: list[Job],
    pool: Pool,
    *,
    store: Store | None = None,
    sink: DatasetSink | None = None,
    run_dirs: dict[int, Path] | None = None,
    names: dict[int, str] | None = None,
    groups: dict[int, str] | None = None,
    progress: bool = True,
    on_outcome: Callable[[Outcome], None] | None = None,
) -> BatchReport:
    """Run ``jobs`` on ``pool``. ``run_dirs`` maps a run to its folder (written when given)."""
    from demobridge.retarget_run import write_run

    report = BatchReport(workers=pool.workers)
    start = time.perf_counter()
    run_dirs, names, groups = run_dirs or {}, names or {}, groups or {}
    if store is not None:
        for job in jobs:
            store.start_run(job.run_id, "queued")
    with tqdm(total=len(jobs), desc="retarget", unit="run", disable=not progress) as bar:
        for result in pool.imap(jobs):
            name = names.get(result.run_id, str(result.run_id))
            outcome = _record(result, name, groups.get(result.run_id, name), store)
            if result.result is not None and result.run_id in run_dirs:
                write_run(result.result, run_dirs[result.run_id], video=False)
            if store is not None:  # after the run folder: the store never points at nothing
                _finish(store, outcome, result)
            if outcome.status == "validated" and sink is not None and result.result is not None:
                source = (
                    str(run_dirs[result.run_id].resolve()) if result.run_id in run_dirs else name
                )
                episode = sink.append(
                    result.result.rollout, source, result.frames or None, result.run_id
                )
                outcome = Outcome(**{**outcome.__dict__, "episode": episode})
            report.outcomes.append(outcome)
            if on_outcome is not None:
                on_outcome(outcome)
            ok = len(report.validated)
            bar.set_postfix_str(f"{ok}/{len(report.outcomes)} validated")
            bar.update()
    report.wall_s = time.perf_counter() - start
    report.encode_s = sink.encode_s if sink is not None else 0.0
    return report


def _record(result: JobResult, name: str, group: str, store: Store | None) -> Outcome:
    r = result.result
    if r is None:
        status = "error" if result.lost else "failed"
        return Outcome(result.run_id, name, group, status, None, result.error, 0, {})
    report = r.report
    return Outcome(
        result.run_id, name, group,
        "validated" if report.success else "failed",
        report.stage, report.failure, r.rollout.num_steps,
        {**result.times_s, "total": float(report.times_s.get("total", 0.0))},
    )  # fmt: skip


def _finish(store: Store, outcome: Outcome, result: JobResult) -> None:
    attempts: Any = len(result.result.report.attempts) if result.result is not None else None
    store.finish_run(
        outcome.run_id, outcome.status, stage=outcome.stage, failure=outcome.failure,
        attempts=attempts, times=outcome.times_s, worker=result.worker or None,
    )  # fmt: skip
