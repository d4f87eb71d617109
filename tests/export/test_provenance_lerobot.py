"""Provenance in LeRobot's own episode table, and re-attached after LeRobot's editing tools."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.dataset_tools import delete_episodes, remove_feature
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from export import (
    ProvenanceError,
    export_rollouts,
    journal,
    load_provenance,
    missing_provenance,
    reattach_provenance,
)
from export.provenance import COLUMN, PROVENANCE_FILE
from retarget.rollout import Rollout

REPO = "local/prov"


def head(rollout: Rollout, steps: int) -> Rollout:
    """The first ``steps`` steps of a rollout (as conftest's ``head``; test material)."""
    arrays = ("agent_pos", "environment_state", "physics")
    return dataclasses.replace(
        rollout,
        **{a: getattr(rollout, a)[: steps + 1] for a in arrays},
        **{a: getattr(rollout, a)[:steps] for a in ("actions", "rewards", "successes", "phase")},
    )


@pytest.fixture(scope="module")
def three(rollouts: list[Rollout]) -> list[Rollout]:
    """Three distinct short validated rollouts, each with its own provenance."""
    made = [head(rollouts[0], 10), head(rollouts[1], 14), head(rollouts[0], 18)]
    return [
        dataclasses.replace(r, provenance={**r.provenance, "demo": f"demo{i}"})
        for i, r in enumerate(made)
    ]


@pytest.fixture
def dataset(three: list[Rollout], tmp_path: Path) -> Path:
    root = tmp_path / "prov"
    export_rollouts(three, REPO, root, [], sources=["run0", "run1", "run2"], progress=False)
    return root


def _demos(records: list[dict]) -> list[str]:
    return [r["provenance"]["demo"] for r in records]


def test_each_episode_carries_its_record_in_lerobots_episode_table(dataset: Path) -> None:
    episodes = LeRobotDataset(REPO, root=dataset).meta.episodes
    in_table = [json.loads(episodes[i][COLUMN]) for i in range(3)]
    assert [r["source"] for r in in_table] == ["run0", "run1", "run2"]
    assert [r["num_frames"] for r in in_table] == [10, 14, 18]
    assert _demos(load_provenance(dataset)) == ["demo0", "demo1", "demo2"]
    assert missing_provenance(dataset) == []


def test_table_and_jsonl_records_agree(dataset: Path) -> None:
    episodes = LeRobotDataset(REPO, root=dataset).meta.episodes
    from_table = [{**json.loads(episodes[i][COLUMN]), "episode_index": i} for i in range(3)]
    lines = (dataset / PROVENANCE_FILE).read_text().splitlines()
    assert [json.loads(line) for line in lines] == from_table


def test_remove_feature_keeps_the_provenance_column(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "no_env_state"
    remove_feature(
        LeRobotDataset(REPO, root=dataset), "observation.environment_state", output_dir=out
    )
    assert not (out / PROVENANCE_FILE).exists()  # LeRobot leaves our own file behind ...
    assert _demos(load_provenance(out)) == ["demo0", "demo1", "demo2"]  # ... not the column


def test_delete_episodes_drops_it_and_reattach_restores_it_with_new_indices(
    dataset: Path, tmp_path: Path
) -> None:
    edited = tmp_path / "edited"
    delete_episodes(LeRobotDataset(REPO, root=dataset), [1], output_dir=edited, repo_id=REPO)
    assert load_provenance(edited) == []  # LeRobot 0.6.1 keeps no per-episode extras here
    assert missing_provenance(edited) == [0, 1]

    records = reattach_provenance(edited, origins=[dataset])
    assert [r["episode_index"] for r in records] == [0, 1]
    assert _demos(records) == ["demo0", "demo2"]
    assert {r["reattached_from"] for r in records} == {str(dataset)}
    assert load_provenance(edited) == records
    assert missing_provenance(edited) == []
    assert LeRobotDataset(REPO, root=edited).meta.episodes[1][COLUMN]  # still loads


def test_reattach_without_the_origin_names_the_episodes_and_writes_nothing(
    dataset: Path, tmp_path: Path
) -> None:
    edited = tmp_path / "edited"
    delete_episodes(LeRobotDataset(REPO, root=dataset), [0], output_dir=edited, repo_id=REPO)
    before = {p: p.read_bytes() for p in edited.rglob("*") if p.is_file()}
    with pytest.raises(ProvenanceError, match=r"episode\(s\) 0, 1 of 2"):
        reattach_provenance(edited)
    assert {p: p.read_bytes() for p in edited.rglob("*") if p.is_file()} == before


def test_resume_into_an_edited_dataset_without_its_origin_is_refused(
    dataset: Path, three: list[Rollout], tmp_path: Path
) -> None:
    edited = tmp_path / "edited"
    delete_episodes(LeRobotDataset(REPO, root=dataset), [2], output_dir=edited, repo_id=REPO)
    with pytest.raises(ProvenanceError, match="reattach_provenance"):
        export_rollouts(three, REPO, edited, [], resume=True, progress=False)


def test_journal_restores_a_protected_file_and_drops_a_new_one(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    old = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    old.write_bytes(b"old")
    journal.begin(root)
    new = old.with_name("file-001.parquet")
    new.write_bytes(b"new")
    journal.protect(root, [old, new])
    old.write_bytes(b"rewritten")
    assert journal.recover(root)
    assert old.read_bytes() == b"old"
    assert not new.exists()


def test_a_killed_episode_table_rewrite_is_rolled_back_to_one_schema(dataset: Path) -> None:
    files = sorted((dataset / "meta" / "episodes").glob("*/*.parquet"))
    assert len(files) == 3  # one file per writer session
    journal.begin(dataset)  # a rewrite killed after its first file: two schemas on disk
    journal.protect(dataset, files)
    pq.write_table(pq.read_table(files[0]).drop_columns([COLUMN]), files[0])
    assert journal.recover(dataset)  # what every export and reattach runs first
    assert all(COLUMN in pq.read_schema(f).names for f in files)
    assert _demos(load_provenance(LeRobotDataset(REPO, root=dataset).root)) == [
        "demo0",
        "demo1",
        "demo2",
    ]


@pytest.mark.slow
def test_in_place_lerobot_edit_then_resume_reattaches_from_the_backup(
    dataset: Path, three: list[Rollout], rollouts: list[Rollout]
) -> None:
    cmd = [
        str(Path(sys.executable).with_name("lerobot-edit-dataset")),
        f"--repo_id={REPO}",
        f"--root={dataset}",
        f"--new_root={dataset}",
        "--operation.type=delete_episodes",
        "--operation.episode_indices=[0]",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (dataset.with_name(dataset.name + "_old") / PROVENANCE_FILE).is_file()
    assert missing_provenance(dataset) == [0, 1]

    fourth = head(rollouts[1], 8)
    report = export_rollouts([*three, fourth], REPO, dataset, [], resume=True, progress=False)
    assert (report.episodes_written, report.episodes_skipped) == (2, 2)  # episode 0 came back
    records = load_provenance(dataset)
    assert [r["episode_index"] for r in records] == [0, 1, 2, 3]
    assert [r["num_frames"] for r in records] == [14, 18, 10, 8]
    assert missing_provenance(dataset) == []
    frames = LeRobotDataset(REPO, root=dataset).hf_dataset.with_format("numpy")[:]
    assert np.unique(frames["episode_index"]).tolist() == [0, 1, 2, 3]
