"""``demobridge retarget`` and ``demobridge bench tasks``, end to end through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from demobridge.cli import main
from demobridge_env.demo_io import save_demo
from retarget.coordinator.report import STAGES
from retarget.rollout import load_rollout
from tasks.synthetic.demos import noisy_synthetic_demo


@pytest.mark.slow
def test_retarget_writes_a_run_folder_with_a_validated_rollout(tmp_path, capsys):
    demo, _ = noisy_synthetic_demo("cup_stack", 2)
    save_demo(demo, tmp_path / "demo.npz")
    run = tmp_path / "run"
    code = main(["retarget", "--task", "cup_stack", "--demo", str(tmp_path / "demo.npz"),
                 "--out", str(run)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    rollout = load_rollout(run)
    assert rollout.validated and rollout.success
    report = json.loads((run / "report.json").read_text())
    assert report["success"] and report["stages"] == dict.fromkeys(STAGES, True)
    assert report["committed_steps"] == rollout.num_steps
    with np.load(run / "trajectory.npz") as trajectory:
        assert np.array_equal(trajectory["joint_targets"], rollout.actions[:, :7])
    assert (run / "rollout.mp4").stat().st_size > 10_000


def test_retarget_rejects_an_unknown_task(tmp_path, capsys):
    demo = tmp_path / "demo.npz"
    demo.write_bytes(b"")  # the task is checked before the demo is read
    code = main(["retarget", "--task", "juggling", "--demo", str(demo), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "juggling" in err and "mug_on_plate" in err


def test_retarget_rejects_a_malformed_demo_file(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip archive")
    code = main(
        ["retarget", "--task", "mug_on_plate", "--demo", str(bad), "--out", str(tmp_path / "r")]
    )
    assert code == 2
    assert "bad.npz" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_bench_tasks_rejects_unknown_methods(capsys):
    code = main(["bench", "tasks", "--methods", "ours,magic"])
    err = capsys.readouterr().err
    assert code == 2 and "magic" in err and "robowheel" in err


@pytest.mark.slow
def test_bench_tasks_json_has_the_documented_layout(capsys):
    code = main(["bench", "tasks", "--task", "mug_on_plate", "--demos", "1", "--seed", "5",
                 "--methods", "ours,yoto", "--json"])  # fmt: skip
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["format_version"] == 1 and summary["seed"] == 5
    cells = summary["results"]["mug_on_plate"]
    assert set(cells) == {"ours", "yoto"}
    for cell in cells.values():
        assert cell["n"] == 1
        counts = [cell[s] for s in STAGES]
        assert counts == sorted(counts, reverse=True)  # cumulative stages never increase
        assert isinstance(cell["event_frame_error_median"], float)
        assert cell["retarget_time_median_s"] > 0
