"""``demobridge view RUN_DIR``: the Rerun recording holds what a person needs to look at."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from demobridge.cli import main

DEMO = Path(__file__).resolve().parents[1] / "assets" / "demos" / "mug_on_plate_synthetic_seed0.npz"


def test_view_refuses_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err


@pytest.mark.slow
def test_view_records_demo_events_plans_rollout_and_images(tmp_path, capsys):
    rerun_recording = pytest.importorskip("rerun.recording")
    run = tmp_path / "run"
    assert main(["retarget", "--task", "mug_on_plate", "--demo", str(DEMO), "--out", str(run),
                 "--no-video"]) == 0  # fmt: skip
    assert main(["view", str(run), "--images-every", "20"]) == 0
    assert "rerun" in capsys.readouterr().out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        recording = rerun_recording.load_recording(str(run / "run.rrd"))
    paths = set(recording.schema().entity_paths())
    with np.load(run / "trajectory.npz") as traj:  # attempts that planned (not every one does)
        planned = {int(k.split("/")[1]) for k in traj.files if k.startswith("attempt/")}
    assert planned
    expected = {f"/world/plans/attempt_{n}" for n in planned} | {
        "/world/bodies/link7", "/world/bodies/hand", "/world/bodies/mug", "/world/bodies/plate",
        "/world/tcp", "/world/tcp/executed", "/demo/hand",
        "/demo/hand/bones", "/demo/objects/mug", "/demo/objects/mug/track", "/events",
        "/attempts", "/camera/front",
    }  # fmt: skip
    assert expected <= paths, expected - paths
