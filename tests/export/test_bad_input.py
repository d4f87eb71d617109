"""Bad input gets a clear error and leaves any existing dataset as it was."""

import dataclasses
import hashlib
from pathlib import Path

import pytest

from demobridge.cli import main
from export import (
    DatasetExistsError,
    NoRolloutsError,
    NotValidatedError,
    UnknownCameraError,
    export_rollouts,
)
from retarget.rollout import Rollout, save_rollout


def _digest(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def existing(short_rollouts: list[Rollout], tmp_path: Path) -> Path:
    root = tmp_path / "dataset"
    export_rollouts(
        short_rollouts[:1], "local/bad", root, ["front"], image_size=(64, 64), progress=False
    )
    return root


def test_unknown_camera_lists_the_valid_ones(short_rollouts: list[Rollout], existing: Path) -> None:
    before = _digest(existing)
    with pytest.raises(UnknownCameraError, match="ceiling") as info:
        export_rollouts(
            short_rollouts, "local/bad", existing, ["front", "ceiling"], resume=True, progress=False
        )
    assert "front" in str(info.value) and "stereo_left" in str(info.value)
    assert _digest(existing) == before


def test_unvalidated_rollouts_are_named_and_nothing_is_written(
    short_rollouts: list[Rollout], existing: Path
) -> None:
    before = _digest(existing)
    bad = dataclasses.replace(short_rollouts[1], validated=False)
    with pytest.raises(NotValidatedError, match="runs/seed1"):
        export_rollouts(
            [short_rollouts[0], bad],
            "local/bad",
            existing,
            ["front"],
            resume=True,
            image_size=(64, 64),
            sources=["runs/seed0", "runs/seed1"],
            progress=False,
        )
    assert _digest(existing) == before


def test_existing_dataset_without_resume_is_refused(
    short_rollouts: list[Rollout], existing: Path
) -> None:
    before = _digest(existing)
    with pytest.raises(DatasetExistsError, match="--resume"):
        export_rollouts(
            short_rollouts, "local/bad", existing, ["front"], image_size=(64, 64), progress=False
        )
    assert _digest(existing) == before


def test_no_rollouts_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(NoRolloutsError):
        export_rollouts([], "local/bad", tmp_path / "dataset", ["front"], progress=False)
    assert not (tmp_path / "dataset").exists()


def test_cli_empty_run_dir_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "run_empty"
    empty.mkdir()
    code = main(
        ["export", "lerobot", str(empty), "--repo-id", "local/x", "--root", str(tmp_path / "ds")]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("demobridge: error:") and "rollout.npz" in err and str(empty) in err
    assert not (tmp_path / "ds").exists()


def test_cli_exports_run_dirs_and_refuses_to_overwrite(
    short_rollouts: list[Rollout], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run0"
    save_rollout(short_rollouts[0], run)
    args = ["export", "lerobot", str(run), "--repo-id", "local/cli", "--root", str(tmp_path / "ds")]
    assert main([*args, "--cameras", "front", "--image-size", "64"]) == 0
    assert "wrote 1 episode(s)" in capsys.readouterr().out
    before = _digest(tmp_path / "ds")
    assert main([*args, "--cameras", "front", "--image-size", "64"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main([*args, "--cameras", "front", "--image-size", "64", "--resume"]) == 0
    assert "skipped 1 rollout(s)" in capsys.readouterr().out
    assert _digest(tmp_path / "ds") == before
    assert main([*args, "--cameras", "front", "--image-size", "32", "--resume"]) == 2
    assert "cannot append" in capsys.readouterr().err
