"""The behaviour-cloning example: LeRobot DataLoader over an export, loss falls, env runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "01_bc_from_lerobot_export.py"


@pytest.mark.slow
def test_bc_example_loss_falls_and_policy_runs_in_env(tmp_path: Path) -> None:
    cmd = [sys.executable, str(EXAMPLE), "--episodes", "2", "--steps", "300", "--json"]
    cmd += ["--root", str(tmp_path / "dataset")]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["episodes"] == 2 and report["steps"] == 300
    assert report["loss_last"] < 0.3 * report["loss_first"]
    assert report["env_steps"] > 0
