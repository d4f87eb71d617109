"""Two batches on one store, started together over overlapping demos, with SIGKILLs.

Each trial starts batch A and batch B at once (``demobridge generate`` on the same store and
the same dataset; B asks for one demo more than A, so they share every other run), then kills
one of them at a random moment: A's or B's driver, or (every other trial) one of A's Ray
workers. What is left is finished by running the command again until the store has nothing
unfinished. Then, from the store's record of every claim (``attempts``) and the dataset's own
provenance:

- no run was started while another batch's lease on it was live (a lease is live until it
  expires or, on this host, until its owner's process is gone);
- none is lost: every run is finished, every validated run is in the dataset;
- none is exported twice.

``DEMOBRIDGE_KILL_TRIALS`` (default 2: one driver kill, one worker kill) sets the number of
trials; the issue's figure is 10:
``DEMOBRIDGE_KILL_TRIALS=10 python -m pytest -m slow tests/engine/test_two_batches.py``.
"""

from __future__ import annotations

import itertools
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from demobridge.store import Store, leases
from engine.kill_support import check_exactly_once, ray_workers

TRIALS = int(os.environ.get("DEMOBRIDGE_KILL_TRIALS", "2"))
LEASE_S = 15.0  # short, so a killed driver's runs come free within the test
DEADLINE_S = 600.0
NEW_DEMOS = 3  # new runs per trial, so every trial has work to share and to be killed in
DEATHS: dict[int, float] = {}  # killed drivers' pids -> when (a lease ends with its owner)


def _command(project: Path, demos: int, workers: int) -> list[str]:
    return [sys.executable, "-m", "demobridge", "--limit", f"batch_lease_s={LEASE_S}",
            "generate", "--task", "mug_on_plate", "--demos", str(demos),
            "--store", str(project), "--root", str(project / "ds"), "--cameras", "front",
            "--image-size", "48", "--workers", str(workers)]  # fmt: skip


def _start(project: Path, demos: int, workers: int) -> subprocess.Popen[str]:
    return subprocess.Popen(_command(project, demos, workers), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _finish(project: Path, demos: int) -> None:
    """Run the batch again until nothing is unfinished (a killed driver's runs come free
    when their leases expire)."""
    for _ in range(4):
        done = subprocess.run(_command(project, demos, 1), timeout=DEADLINE_S,
                              capture_output=True, text=True, check=False)  # fmt: skip
        assert done.returncode in (0, 1), done.stderr[-2000:]
        with Store.open(project) as store:
            if all(r.status in ("validated", "failed") for r in store.runs()):
                return
        time.sleep(LEASE_S)
    pytest.fail("the runs were not all finished after four more batches")


def _trial(project: Path, rng: random.Random, demos: int, kill_worker: bool) -> set[int]:
    a = _start(project, demos, 2 if kill_worker else 1)
    b = _start(project, demos + 1, 1)
    if kill_worker:
        deadline = time.monotonic() + 120
        while not ray_workers() and time.monotonic() < deadline and a.poll() is None:
            time.sleep(0.2)
        time.sleep(rng.uniform(1.0, 8.0))
        workers = ray_workers()
        if workers:
            rng.choice(workers).kill()
        survivors = [a, b]
    else:
        victim = rng.choice([a, b])
        time.sleep(rng.uniform(4.0, 20.0))
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=60)
        DEATHS[victim.pid] = time.time()  # its leases end here: its process is gone
        survivors = [b if victim is a else a]
    for proc in survivors:
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode in (0, 1), err[-2000:]  # 1: a demo failed validation
    return {a.pid, b.pid}


def _check_no_overlap(store: Store) -> None:
    by_run: dict[int, list[leases.Attempt]] = {}
    for attempt in leases.attempts(store.conn):
        by_run.setdefault(attempt.run_id, []).append(attempt)
    for run_id, tries in by_run.items():
        tries.sort(key=lambda t: t.started)
        for before, after in itertools.pairwise(tries):
            free_from = before.ended if before.ended is not None else before.expires
            free_from = min(free_from, DEATHS.get(before.pid, free_from))
            assert after.started >= free_from, (run_id, before, after)  # no live-lease overlap
        assert store.run(run_id).tries == len(tries)


def _check_exactly_once(project: Path) -> None:
    with Store.open(project) as store:
        unfinished = [
            (r.id, r.status) for r in store.runs() if r.status not in ("validated", "failed")
        ]
        assert not unfinished  # none lost
        assert leases.live(store.conn) == []
    check_exactly_once(project, project / "ds")


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_two_batches_on_one_store_with_kills(tmp_path: Path) -> None:
    rng = random.Random(21)
    project = tmp_path / "project"
    Store.init(project).close()
    demos, shared = 0, 0
    for trial in range(TRIALS):
        demos += NEW_DEMOS
        pids = _trial(project, rng, demos, kill_worker=trial % 2 == 1)
        with Store.open(project) as store:
            _check_no_overlap(store)  # before anything else touches the store
            workers = {a.pid for a in leases.attempts(store.conn) if a.pid in pids}
        shared += len(workers) == 2  # both batches of the trial did some of the runs
        _finish(project, demos + 1)
        with Store.open(project) as store:
            _check_no_overlap(store)
    assert shared >= 1  # the batches ran side by side, not one after the other
    _check_exactly_once(project)
    with Store.open(project) as store:  # the figures for the record (pytest -s shows them)
        tries = leases.attempts(store.conn)
        outcomes = {o: sum(t.outcome == o for t in tries) for o in {t.outcome for t in tries}}
        print(f"\n{TRIALS} trials, {len(store.runs())} runs, {len(store.episodes())} episodes, "
              f"{len(tries)} attempts by {len({t.batch for t in tries})} batches: {outcomes}; "
              f"trials where both batches ran runs: {shared}")  # fmt: skip
