"""Killing the batch driver or a Ray worker at random moments loses no finished episode and
exports none twice.

``DEMOBRIDGE_KILL_TRIALS`` (default 1) sets how many kills of each kind; the issue's figure
is 10 of each: ``DEMOBRIDGE_KILL_TRIALS=10 python -m pytest -m slow tests/engine/test_kills.py``.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from demobridge.store import Store
from engine.kill_support import check_exactly_once, ray_workers

TRIALS = int(os.environ.get("DEMOBRIDGE_KILL_TRIALS", "1"))
DEADLINE_S = 600.0  # one batch, start to finish; a hang fails the test instead of CI


def _command(project: Path, demos: int, workers: int) -> list[str]:
    return [sys.executable, "-m", "demobridge", "generate", "--task", "mug_on_plate",
            "--demos", str(demos), "--store", str(project), "--root", str(project / "ds"),
            "--cameras", "front", "--image-size", "48", "--workers", str(workers)]  # fmt: skip


def _finish(project: Path, demos: int, workers: int = 1) -> None:
    """Run the batch until every run is finished (validated or failed)."""
    for _ in range(3):
        subprocess.run(_command(project, demos, workers), timeout=DEADLINE_S,
                       capture_output=True, check=False)  # fmt: skip
        with Store.open(project) as store:
            if all(r.status in ("validated", "failed") for r in store.runs()):
                return
    pytest.fail("the batch did not finish in three runs")


def _check_exactly_once(project: Path, demos: int) -> None:
    with Store.open(project) as store:
        assert len(store.runs()) == demos
    check_exactly_once(project, project / "ds")


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_killing_the_driver_at_random_moments(tmp_path: Path) -> None:
    rng = random.Random(11)
    project = tmp_path / "project"
    Store.init(project).close()
    demos = 2
    for _ in range(TRIALS):
        demos += 1  # every trial has new work to be killed in
        proc = subprocess.Popen(_command(project, demos, 1), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # fmt: skip
        time.sleep(rng.uniform(2.0, 14.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    _finish(project, demos)
    _check_exactly_once(project, demos)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_killing_a_ray_worker_at_random_moments(tmp_path: Path) -> None:
    rng = random.Random(12)
    project = tmp_path / "project"
    Store.init(project).close()
    demos, killed = 0, 0
    for _ in range(TRIALS):
        demos += 2
        proc = subprocess.Popen(_command(project, demos, 2), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
        deadline = time.monotonic() + 120
        while not ray_workers() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        time.sleep(rng.uniform(1.0, 8.0))
        workers = ray_workers()
        if workers:
            rng.choice(workers).kill()
            killed += 1
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode in (0, 1), err[-2000:]  # 1: a demo failed validation
        with Store.open(project) as store:  # Ray retried the killed worker's rollout
            unfinished = [r for r in store.runs() if r.status not in ("validated", "failed")]
            assert not unfinished, [(r.id, r.status, r.failure) for r in unfinished]
    assert killed == TRIALS
    _check_exactly_once(project, demos)
