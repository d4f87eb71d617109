"""Leases: a batch's claim on a run, its heartbeat and expiry, and what the CLI shows of them.

The two-batch kill test (``tests/engine/test_two_batches.py``, slow) drives real batches;
these check each rule on its own, fast.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pytest

from demobridge.cli import main
from demobridge.engine.batch import run_batch
from demobridge.engine.jobs import Job, JobResult
from demobridge.store import STORE_FILE, Store, leases
from demobridge.store.leases import Heartbeat, Owner
from demobridge_env.limits import override_limits


@pytest.fixture
def store(tmp_path: Path) -> Store:
    return Store.init(tmp_path / "project")


def _runs(store: Store, tmp_path: Path, n: int) -> list[int]:
    scene = store.add_scene("s", "demobridge/MugOnPlate-v0")
    path = tmp_path / "d.npz"
    np.savez(path, x=np.zeros(1))
    demo = store.add_demo(scene, "d0", "file", path)
    return [store.add_run(demo, "retarget", seed, {})[0] for seed in range(n)]


def test_a_live_lease_keeps_another_batch_out_until_it_expires(store: Store, tmp_path) -> None:
    (run,) = _runs(store, tmp_path, 1)
    a, b = Owner.here(), Owner.here()
    assert a.batch != b.batch
    assert store.claim(run, a, lease_s=0.4)
    assert not store.claim(run, b, lease_s=0.4)  # a holds it
    assert [lease.batch for lease in leases.live(store.conn)] == [a.batch]
    time.sleep(0.5)
    assert leases.live(store.conn) == []
    assert store.claim(run, b, lease_s=30)  # a's lease ran out: a was killed, say
    first, second = leases.attempts(store.conn, run)
    assert (first.batch, first.outcome, first.ended) == (a.batch, "lease expired", None)
    assert (second.batch, second.outcome) == (b.batch, None)
    row = store.run(run)
    assert row.status == "running" and row.tries == 2


def test_a_lease_whose_owner_died_on_this_host_is_taken_at_once(store: Store, tmp_path) -> None:
    import subprocess
    import sys

    here, there = _runs(store, tmp_path, 2)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # its pid now names no process
    dead = Owner("deadbeef0001", Owner.here().host, gone.pid)
    away = Owner("elsewhere001", "another-host", gone.pid)  # same pid, another machine
    assert store.claim(here, dead, 600) and store.claim(there, away, 600)
    assert [lease.run_id for lease in leases.live(store.conn)] == [there]
    assert store.requeue_unfinished() == 1 and store.run(here).status == "pending"
    assert store.claim(here, Owner.here(), 30)  # the dead driver's run, without waiting
    assert not store.claim(there, Owner.here(), 30)  # alive for all we know: wait for expiry


def test_finishing_releases_the_lease_and_ends_the_attempt(store: Store, tmp_path) -> None:
    run, other = _runs(store, tmp_path, 2)
    owner = Owner.here()
    assert store.claim(run, owner, 30) and store.claim(other, owner, 30)
    store.finish_run(run, "validated", owner=owner)
    assert [lease.run_id for lease in leases.live(store.conn)] == [other]
    (attempt,) = leases.attempts(store.conn, run)
    assert attempt.outcome == "validated" and attempt.ended is not None
    assert not store.claim(run, Owner.here(), 30)  # finished: nobody takes it again


def test_a_finished_run_is_never_claimed(store: Store, tmp_path) -> None:
    (run,) = _runs(store, tmp_path, 1)
    store.start_run(run, "cli")
    store.finish_run(run, "failed", failure="no grasp")
    assert not store.claim(run, Owner.here(), 30)
    assert leases.attempts(store.conn, run) == []


def test_requeue_leaves_runs_under_a_live_lease_alone(store: Store, tmp_path) -> None:
    live, dead, errored = _runs(store, tmp_path, 3)
    assert store.claim(live, Owner.here(), 30)
    assert store.claim(dead, Owner.here(), 0.05)
    assert store.claim(errored, Owner.here(), 0.05)
    store.finish_run(errored, "error", failure="worker lost")
    time.sleep(0.1)
    assert store.requeue_unfinished() == 2
    assert [store.run(r).status for r in (live, dead, errored)] == ["running", "pending", "pending"]


def test_the_heartbeat_keeps_leases_live_past_their_period(store: Store, tmp_path) -> None:
    run, other = _runs(store, tmp_path, 2)
    owner = Owner.here()
    with Heartbeat(store.root / STORE_FILE, owner, lease_s=0.3) as beat:
        assert store.claim(run, owner, 0.3)
        time.sleep(1.0)  # more than three lease periods
        assert [lease.run_id for lease in leases.live(store.conn)] == [run]
        assert not store.claim(run, Owner.here(), 0.3)
        (attempt,) = leases.attempts(store.conn, run)
        assert attempt.heartbeat > attempt.started + 0.5
    assert beat.failures == 0
    time.sleep(0.4)  # the heartbeat stopped: the lease runs out
    assert leases.live(store.conn) == []
    assert store.claim(run, Owner.here(), 30)
    assert store.claim(other, Owner.here(), 30)


def test_release_all_puts_an_interrupted_batchs_runs_back(store: Store, tmp_path) -> None:
    a, b = _runs(store, tmp_path, 2)
    owner = Owner.here()
    assert store.claim(a, owner, 30) and store.claim(b, owner, 30)
    store.finish_run(a, "validated", owner=owner)
    assert leases.release_all(store.conn, owner) == [b]
    assert store.run(b).status == "pending" and leases.live(store.conn) == []
    assert [x.outcome for x in leases.attempts(store.conn)] == ["validated", "interrupted"]


class _SeenPool:
    """Runs no retarget: for each job it records, while the job is out, who holds its lease
    (from another connection, as a second batch would see it), then sleeps ``hold_s``."""

    workers = 1

    def __init__(self, db: Path, hold_s: float) -> None:
        self.db, self.hold_s, self.seen = db, hold_s, []

    def imap(self, jobs: Iterable[Job]) -> Iterator[JobResult]:
        for job in jobs:
            time.sleep(self.hold_s)
            with Store.open(self.db.parent) as other:
                self.seen.append([lease.run_id for lease in leases.live(other.conn)])
                self.seen[-1].append(other.claim(job.run_id, Owner.here(), 30))
            yield JobResult(job.run_id, None, error="no retarget in this test")

    def close(self) -> None:
        pass


def _job(run_id: int) -> Job:
    return Job(run_id, "demobridge/MugOnPlate-v0", {}, None, 0, {})  # type: ignore[arg-type]


def test_a_batch_holds_each_runs_lease_while_it_is_out(store: Store, tmp_path) -> None:
    ids = _runs(store, tmp_path, 3)
    rival = Owner.here()
    assert store.claim(ids[2], rival, 30)  # another batch has the third run
    pool = _SeenPool(store.root / STORE_FILE, hold_s=0.6)
    with override_limits(batch_lease_s=0.3):  # the job outlasts the period: the heartbeat
        report = run_batch([_job(i) for i in ids], pool, store=store, progress=False)
    assert pool.seen == [[ids[0], ids[2], False], [ids[1], ids[2], False]]
    assert report.elsewhere == [ids[2]] and len(report.outcomes) == 2
    assert [store.run(i).status for i in ids] == ["failed", "failed", "running"]
    assert [lease.run_id for lease in leases.live(store.conn)] == [ids[2]]


def test_store_list_shows_live_leases_and_show_the_attempts(store: Store, tmp_path, capsys) -> None:
    run, _ = _runs(store, tmp_path, 2)
    owner = Owner.here()
    assert store.claim(run, owner, 120)
    assert main(["store", "list", "--store", str(store.root)]) == 0
    out = capsys.readouterr().out
    assert f"lease on run {run}: batch {owner.batch} on {owner.host} pid {owner.pid}" in out
    assert main(["store", "list", "--store", str(store.root), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["lease"]["batch"] == owner.batch and rows[1]["lease"] is None
    assert 100 < rows[0]["lease"]["expires_in_s"] <= 120
    assert main(["store", "show", str(run), "--store", str(store.root), "--json"]) == 0
    (attempt,) = json.loads(capsys.readouterr().out)["attempts"]
    assert attempt["batch"] == owner.batch and attempt["outcome"] is None
