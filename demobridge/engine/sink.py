"""The one dataset writer of a batch, and how it makes the dataset agree with the store.

Episodes are appended in order of completion by the driver process alone, so the LeRobot
dataset is never written concurrently. Each append is one journaled export
(:func:`export.export_rollouts`): a kill during it rolls the half-written episode back.

Exactly once: a rollout's export and the store's episode record are two steps, and a driver
can be killed between them. :meth:`DatasetSink.reconcile` (run before a batch) closes both
gaps: an episode in the dataset that the store does not list is recorded (matched to its run
by the run folder in its provenance), and a validated run the dataset lacks is exported from
its run folder. The exporter itself skips a rollout already in the dataset (same fingerprint).
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from demobridge.store import Store, StoreError
from demobridge.store.check import run_problems
from retarget.rollout import Rollout, load_rollout

if TYPE_CHECKING:
    from export.report import ExportReport


@dataclass
class DatasetSink:
    root: Path
    repo_id: str
    cameras: Sequence[str]
    image_size: tuple[int, int]
    resume: bool
    store: Store | None = None
    dataset_id: int | None = None
    exports: list[ExportReport] = field(default_factory=list)
    encode_s: float = 0.0

    def __post_init__(self) -> None:
        from export.checks import check_dataset_root

        self._new_row = False  # this sink recorded the dataset (dropped again if refused)
        if self.store is not None:
            known = {Path(d.root) for d in self.store.datasets()}
            self.resume = self.resume or self.root.resolve() in known
            self._new_row = self.root.resolve() not in known
        check_dataset_root(self.root, self.repo_id, self.resume)  # before any work
        if self.store is not None:
            self.dataset_id = self.store.add_dataset(
                self.repo_id, self.root, list(self.cameras), self.image_size
            )
            # The store's dataset now: another batch on this store may create it first.
            self.resume = True

    def append(
        self,
        rollout: Rollout,
        source: str,
        frames: Mapping[str, np.ndarray] | None = None,
        run_id: int | None = None,
    ) -> int | None:
        """Export one validated rollout; returns its episode index (None if it was already
        in the dataset as another run's episode)."""
        from export import export_rollouts
        from export.provenance import fingerprint

        start = time.perf_counter()
        report = export_rollouts(
            [rollout], self.repo_id, self.root, self.cameras, resume=self.resume,
            image_size=self.image_size, sources=[source],
            frames=None if frames is None else [frames], progress=False,
        )  # fmt: skip
        self.encode_s += time.perf_counter() - start
        self.resume = True
        self.exports.append(report)
        key = fingerprint(rollout)
        # The episode just written is the dataset's last; only a skipped rollout (already in
        # the dataset) needs its index looked up.
        index = report.total_episodes - 1 if report.episodes_written else self._index_of(key)
        if self.store is not None and run_id is not None and index is not None:
            try:
                self.store.record_episode(self.dataset_id or 0, index, run_id, key)
            except sqlite3.IntegrityError:  # the same rollout, already another run's episode
                return None
        return index

    def _index_of(self, key: str) -> int | None:
        from export.provenance import load_provenance

        for record in reversed(load_provenance(self.root)):
            if record["fingerprint"] == key:
                return int(record["episode_index"])
        return None

    def reconcile(self, run_ids: set[int] | None = None) -> list[int]:
        """Record the dataset's episodes the store lacks; export the validated, not
        rejected runs (of ``run_ids``, or all) the dataset lacks. Returns the runs exported."""
        store = self.store
        if store is None or self.dataset_id is None:
            return []
        from export import journal

        with journal.writer_lock(self.root):  # no other batch is mid-episode while we look
            self._record_unlisted(store)
        exported = store.exported_runs(self.dataset_id)
        todo = [
            r for r in store.runs(status="validated")
            if not r.rejected and r.id not in exported and r.run_dir
            and (run_ids is None or r.id in run_ids)
        ]  # fmt: skip
        for run in todo:  # a folder gone or changed since its run was recorded: refused
            problems = run_problems(store, run)
            if problems:
                if self._new_row and store.drop_dataset_if_empty(self.dataset_id):
                    self.dataset_id = None  # refused before anything was written: no row
                raise StoreError(
                    f"run {run.id}: {'; '.join(problems)}; see `demobridge store check`, and "
                    f"keep it out with `demobridge store reject {run.id}`"
                )
        todo = [r for r in todo if (Path(str(r.run_dir)) / "rollout.npz").is_file()]
        for run in todo:
            rollout = load_rollout(Path(str(run.run_dir)) / "rollout.npz")
            self.append(rollout, str(Path(str(run.run_dir)).resolve()), run_id=run.id)
        return [r.id for r in todo]

    def _record_unlisted(self, store: Store) -> None:
        """Roll back an episode a killed writer left half-done, then record the dataset's
        episodes that the store lacks (matched to their runs by the run folder)."""
        from export import journal
        from export.provenance import load_provenance

        if not (self.root / "meta" / "info.json").is_file():
            return
        journal.recover(self.root)
        by_dir = {str(Path(r.run_dir).resolve()): r.id for r in store.runs() if r.run_dir}
        recorded = store.exported_runs(self.dataset_id or 0)
        for record in load_provenance(self.root):
            run_id = by_dir.get(str(Path(str(record.get("source"))).resolve()))
            if run_id is not None and run_id not in recorded:
                try:
                    store.record_episode(
                        self.dataset_id or 0, int(record["episode_index"]), run_id,
                        record["fingerprint"],
                    )  # fmt: skip
                except sqlite3.IntegrityError:
                    continue
                recorded.add(run_id)
