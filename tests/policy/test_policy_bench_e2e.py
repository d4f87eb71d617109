"""``bench policy`` end to end at reduced size (the issue's slow test): two source demos,
N = 10 and 50, 20 evaluation starts; then started again, it resumes without redoing work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demobridge.cli import main

ARGS = [
    "bench", "policy", "--task", "mug_on_plate", "--source-demos", "2", "--variants", "10", "50",
    "--eval-episodes", "20", "--train-steps", "4000", "--seed", "1", "--json",
]  # fmt: skip


@pytest.mark.slow
def test_bench_policy_reduced_curve_then_resume(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench"
    assert main([*ARGS, "--out", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r["label"]: r for r in report["rows"]}
    assert list(rows) == [
        "replay (open loop)", "source demos only", "augmented N=10", "augmented N=50",
    ]  # fmt: skip
    assert rows["source demos only"]["train_episodes"] == report["data"]["source_validated"] >= 1
    assert 9 <= rows["augmented N=10"]["train_episodes"] <= 10
    assert 45 <= rows["augmented N=50"]["train_episodes"] <= 50
    for row in rows.values():
        assert row["episodes"] == 20
        low, high = row["ci95"]
        assert low <= row["success_rate"] <= high
        assert row["seeds"] == [10_001_000, 10_001_019]  # the evaluation range, never data's
    # augmented placements follow the env's reset distribution: every evaluation start has a
    # training start within a few cm once there are 50 episodes
    assert rows["augmented N=50"]["data"]["eval_nearest_start_m_max"] < 0.03
    # the point of the benchmark: 50 augmented episodes teach more than the 2 demos alone
    assert rows["augmented N=50"]["success_rate"] > rows["source demos only"]["success_rate"]
    assert (out / "curve.png").stat().st_size > 10_000

    results = sorted((out / "results").glob("*.json"))
    stamps = {p: p.stat().st_mtime for p in results}
    assert main([*ARGS, "--out", str(out)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert [r["success_rate"] for r in again["rows"]] == [r["success_rate"] for r in report["rows"]]
    assert again["data"]["augment_n50"]["finished_earlier"] == again["data"]["augment_n50"]["total"]
    assert {p: p.stat().st_mtime for p in results} == stamps  # nothing retrained or re-scored
