"""SIGKILL an export mid-episode: the finished episodes still load, and --resume continues."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from export import export_rollouts, load_provenance
from export.journal import JOURNAL
from retarget.rollout import load_rollout

pytestmark = pytest.mark.slow


def _wait_for(condition, proc: subprocess.Popen[bytes], what: str, limit_s: float = 300.0) -> None:
    deadline = time.monotonic() + limit_s
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the export exited ({proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.05)


def test_sigkill_mid_episode_keeps_finished_episodes_and_resume_continues(
    run_dirs: list[Path], tmp_path: Path
) -> None:
    root = tmp_path / "dataset"
    args = [str(d) for d in run_dirs]
    cli = [sys.executable, "-m", "demobridge", "export", "lerobot", *args]
    cli += ["--repo-id", "local/crash", "--root", str(root), "--cameras", "front"]
    proc = subprocess.Popen(cli, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: len(load_provenance(root)) >= 1, proc, "the first episode was saved")
        # the second episode has begun and some of its frames are in the encoder
        _wait_for(lambda: (root / JOURNAL).is_dir(), proc, "the second episode began")
        time.sleep(1.0)
        assert (root / JOURNAL).is_dir(), "the second episode finished before the kill"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL

    first = load_rollout(run_dirs[0])
    survivor = LeRobotDataset("local/crash", root=root)
    assert survivor.meta.total_episodes == 1
    assert len(survivor) == first.num_steps
    assert survivor[len(survivor) - 1]["observation.images.front"].shape[0] == 3

    rollouts = [load_rollout(d) for d in run_dirs]
    report = export_rollouts(
        rollouts, "local/crash", root, ["front"], resume=True, sources=args, progress=False
    )
    assert (report.episodes_skipped, report.episodes_written) == (1, 2)
    resumed = LeRobotDataset("local/crash", root=root)
    assert resumed.meta.total_episodes == 3
    assert len(resumed) == sum(r.num_steps for r in rollouts)
    assert [r["source"] for r in load_provenance(root)] == args
    last = resumed[len(resumed) - 1]
    assert int(last["episode_index"]) == 2
    assert int(last["frame_index"]) == rollouts[2].num_steps - 1
    assert not (root / JOURNAL).exists()
