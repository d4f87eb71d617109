"""``bench policy --policy act`` at toy size: LeRobot's own ACT, trained by ``lerobot-train`` on
the benchmark's episodes and scored by ``lerobot-eval`` through our env plugin, from the
benchmark's own evaluation starts (slow: two subprocesses of LeRobot)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("lerobot")

from demobridge.cli import main

ARGS = [
    "bench", "policy", "--task", "mug_on_plate", "--source-demos", "1", "--variants", "1",
    "--policy", "act", "--eval-episodes", "1", "--train-steps", "2", "--seed", "2",
    "--no-baselines", "--lerobot-arg=--batch_size=2", "--json",
]  # fmt: skip


@pytest.mark.slow
def test_bench_policy_trains_and_scores_lerobot_act(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench"
    assert main([*ARGS, "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    (row,) = report["rows"]
    assert row["label"] == "augmented N=1" and row["train_episodes"] == 1
    assert row["episodes"] == 1 and row["seeds"] == [10_002_000, 10_002_000]
    model = Path(row["model"])
    assert (model / "model.safetensors").is_file()
    assert json.loads((model / "config.json").read_text())["type"] == "act"
    info = json.loads((model.parents[3] / "eval" / "eval_info.json").read_text())
    assert info["per_task"][0]["metrics"]["successes"] in ([True], [False])
    stamp = (model / "model.safetensors").stat().st_mtime
    assert main([*ARGS, "--out", str(out)]) == 0  # resumed: nothing trained again
    assert json.loads(capsys.readouterr().out)["rows"][0]["successes"] == row["successes"]
    assert (model / "model.safetensors").stat().st_mtime == stamp
