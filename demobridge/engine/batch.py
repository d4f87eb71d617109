"""The batch driver: jobs out to a pool, results into run folders, the store and one dataset.

For every result, in order of completion: the run folder is written (atomic files), the run's
outcome is recorded in the store, and a validated rollout is appended to the dataset by the
driver's one :class:`~demobridge.engine.sink.DatasetSink`. A job whose worker died past its
retries is left 'error' in the store and done again by the next run of the batch, as is any
run a killed driver left 'running' once its lease has expired.

With a store, the driver claims each run's lease (:mod:`demobridge.store.leases`) just before
its job goes out, and a heartbeat thread keeps the leases live while the batch runs. A run
that another batch holds a live lease on, or has finished meanwhile, is left to it and listed
in :attr:`BatchReport.elsewhere`; so two batches started over overlapping demos share the
work instead of both doing it.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from demobridge.engine.jobs import Job, JobResult
from demobridge.engine.pool import Pool
from demobridge.engine.sink import DatasetSink
from demobridge.store import STORE_FILE, Store
from demobridge.store.leases import Heartbeat, Owner, release_all
from demobridge_env.limits import limits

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
    elsewhere: list[int] = field(default_factory=list)  # leased or finished by another batch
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
    report = BatchReport(workers=pool.workers)
    start = time.perf_counter()
    run_dirs, names, groups = run_dirs or {}, names or {}, groups or {}
    owner = Owner.here()
    lease_s = limits().batch_lease_s

    def claimed() -> Iterator[Job]:  # pulled by the pool as it has room for a job
        for job in jobs:
            if store is None or store.claim(job.run_id, owner, lease_s):
                yield job
            else:
                report.elsewhere.append(job.run_id)
                bar.update()

    heartbeat = Heartbeat(store.root / STORE_FILE, owner, lease_s) if store else None
    with (
        tqdm(total=len(jobs), desc="retarget", unit="run", disable=not progress) as bar,
        heartbeat or contextlib.nullcontext(),
    ):
        try:
            for result in pool.imap(claimed()):
                outcome = _complete(result, store, sink, run_dirs, names, groups, owner)
                report.outcomes.append(outcome)
                if on_outcome is not None:
                    on_outcome(outcome)
                ok = len(report.validated)
                bar.set_postfix_str(f"{ok}/{len(report.outcomes)} validated")
                bar.update()
        finally:  # runs still leased here (an error, Ctrl-C) are at once free for another batch
            if store is not None:
                release_all(store.conn, owner)
    report.wall_s = time.perf_counter() - start
    report.encode_s = sink.encode_s if sink is not None else 0.0
    return report


def _complete(
    result: JobResult,
    store: Store | None,
    sink: DatasetSink | None,
    run_dirs: dict[int, Path],
    names: dict[int, str],
    groups: dict[int, str],
    owner: Owner,
) -> Outcome:
    """One result: its run folder, then its store record (releasing the lease), then its
    episode."""
    from demobridge.retarget_run import write_run

    name = names.get(result.run_id, str(result.run_id))
    outcome = _record(result, name, groups.get(result.run_id, name))
    if result.result is not None and result.run_id in run_dirs:
        write_run(result.result, run_dirs[result.run_id], video=False)
    if store is not None:  # after the run folder: the store never points at nothing
        _finish(store, outcome, result, owner)
    if outcome.status == "validated" and sink is not None and result.result is not None:
        run_dir = run_dirs.get(result.run_id)
        source = str(run_dir.resolve()) if run_dir is not None else name
        episode = sink.append(result.result.rollout, source, result.frames or None, result.run_id)
        outcome = Outcome(**{**outcome.__dict__, "episode": episode})
    return outcome


def _record(result: JobResult, name: str, group: str) -> Outcome:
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


def _finish(store: Store, outcome: Outcome, result: JobResult, owner: Owner) -> None:
    attempts: Any = len(result.result.report.attempts) if result.result is not None else None
    store.finish_run(
        outcome.run_id, outcome.status, stage=outcome.stage, failure=outcome.failure,
        attempts=attempts, times=outcome.times_s, worker=result.worker or None, owner=owner,
    )  # fmt: skip
