"""The project store: runs keyed by (demo, kind, seed, config), schema versions, bad folders."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from demobridge.store import SCHEMA_VERSION, STORE_FILE, Store, StoreError, find_store, schema


def _demo_file(tmp_path: Path, name: str = "d.npz", value: float = 0.0) -> Path:
    path = tmp_path / name
    np.savez(path, x=np.array([value]))
    return path


@pytest.fixture
def store(tmp_path: Path) -> Store:
    return Store.init(tmp_path / "project")


def test_init_makes_a_wal_store_with_folders(store: Store) -> None:
    assert (store.root / STORE_FILE).is_file()
    assert store.runs_dir.is_dir() and store.demos_dir.is_dir()
    assert store.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert schema.version(store.conn) == SCHEMA_VERSION


def test_runs_are_found_again_by_demo_kind_seed_and_config(store: Store, tmp_path: Path) -> None:
    scene = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
    assert store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0") == scene
    demo = store.add_demo(scene, "d0", "file", _demo_file(tmp_path))
    run, new = store.add_run(demo, "retarget", 3, {"planner": {"a": 1}})
    again, new_again = store.add_run(demo, "retarget", 3, {"planner": {"a": 1}})
    other, new_other = store.add_run(demo, "retarget", 3, {"planner": {"a": 2}})
    assert new and not new_again and again == run
    assert new_other and other != run
    row = store.run(run)
    assert row.status == "pending" and row.scene == "mug_on_plate" and row.demo == "d0"
    assert row.run_dir is not None and Path(row.run_dir).parent == store.runs_dir


def test_run_lifecycle_and_requeue(store: Store, tmp_path: Path) -> None:
    scene = store.add_scene("s", "demobridge/Scene-v0", "/x/s.yaml")
    demo = store.add_demo(scene, "d0", "file", _demo_file(tmp_path))
    a, _ = store.add_run(demo, "retarget", 0, {})
    b, _ = store.add_run(demo, "retarget", 1, {})
    store.start_run(a, "w1")
    store.start_run(b, "w2")
    store.finish_run(b, "failed", stage="grasp", failure="no grasp", attempts=4,
                     times={"planning": 1.5})  # fmt: skip
    assert store.counts()["running"] == 1 and store.counts()["failed"] == 1
    assert store.requeue_unfinished() == 1  # the killed one; the failed one stays failed
    row = store.run(a)
    assert row.status == "pending" and row.tries == 1
    failed = store.run(b)
    assert (failed.stage, failed.failure, failed.attempts) == ("grasp", "no grasp", 4)
    assert failed.times == {"planning": 1.5} and failed.worker == "w2"
    with pytest.raises(StoreError, match="valid: pending"):
        store.finish_run(a, "done")


def test_a_changed_demo_file_under_the_same_name_is_refused(store: Store, tmp_path: Path) -> None:
    scene = store.add_scene("s", "e")
    first = store.add_demo(scene, "d0", "file", _demo_file(tmp_path, value=1.0))
    assert store.add_demo(scene, "d0", "file", _demo_file(tmp_path, value=1.0)) == first
    with pytest.raises(StoreError, match="other contents"):
        store.add_demo(scene, "d0", "file", _demo_file(tmp_path, value=2.0))


def test_episodes_are_unique_per_dataset_and_run(store: Store, tmp_path: Path) -> None:
    scene = store.add_scene("s", "e")
    demo = store.add_demo(scene, "d0", "file", _demo_file(tmp_path))
    run, _ = store.add_run(demo, "retarget", 0, {})
    ds = store.add_dataset("u/d", tmp_path / "ds", ["front"], (64, 64))
    store.record_episode(ds, 0, run, "fp0")
    with pytest.raises(sqlite3.IntegrityError):
        store.record_episode(ds, 1, run, "fp1")  # the same run twice
    assert store.exported_runs(ds) == {run}
    assert store.datasets()[0].episodes == 1


def test_a_recorded_dataset_missing_on_disk_is_an_error(store: Store, tmp_path: Path) -> None:
    scene = store.add_scene("s", "e")
    demo = store.add_demo(scene, "d0", "file", _demo_file(tmp_path))
    run, _ = store.add_run(demo, "retarget", 0, {})
    root = tmp_path / "ds"
    ds = store.add_dataset("u/d", root, ["front"], (64, 64))
    store.record_episode(ds, 0, run, "fp0")
    with pytest.raises(StoreError, match="missing on disk"):
        store.add_dataset("u/d", root, ["front"], (64, 64))
    with pytest.raises(StoreError, match="missing on disk"):
        store.check_datasets_on_disk()


def test_a_folder_without_a_store_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match=r"is not a DemoBridge project store.*store init"):
        Store.open(tmp_path)
    with pytest.raises(StoreError, match="does not exist"):
        Store.open(tmp_path / "nope")
    (tmp_path / STORE_FILE).write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(StoreError, match="not a DemoBridge store"):
        Store.open(tmp_path)


def test_a_store_from_a_newer_schema_is_refused(store: Store) -> None:
    store.conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    root = store.root
    store.close()
    with pytest.raises(StoreError, match=f"schema version {SCHEMA_VERSION + 1}.*upgrade"):
        Store.open(root)


def test_an_old_store_is_migrated_keeping_its_rows(
    store: Store, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = store.add_scene("s", "e")
    root = store.root
    store.close()
    step = "ALTER TABLE scenes ADD COLUMN note TEXT DEFAULT 'migrated'"
    monkeypatch.setitem(schema.MIGRATIONS, SCHEMA_VERSION, step)
    monkeypatch.setattr(schema, "SCHEMA_VERSION", SCHEMA_VERSION + 1)
    conn = sqlite3.connect(root / STORE_FILE)
    assert schema.migrate(conn, SCHEMA_VERSION + 1) == [SCHEMA_VERSION + 1]
    row = conn.execute("SELECT id, note FROM scenes").fetchone()
    assert row == (scene, "migrated")
    assert schema.version(conn) == SCHEMA_VERSION + 1


def test_a_failing_migration_leaves_the_store_as_it_was(store: Store, monkeypatch) -> None:
    root = store.root
    store.close()
    monkeypatch.setitem(schema.MIGRATIONS, SCHEMA_VERSION, "ALTER TABLE nowhere ADD x INT")
    conn = sqlite3.connect(root / STORE_FILE, isolation_level=None)
    with pytest.raises(sqlite3.OperationalError):
        schema.migrate(conn, SCHEMA_VERSION + 1)
    assert schema.version(conn) == SCHEMA_VERSION


def test_find_store_walks_up_from_a_subfolder(store: Store, tmp_path: Path) -> None:
    deep = store.root / "runs" / "a" / "b"
    deep.mkdir(parents=True)
    assert find_store(deep) == store.root
    assert find_store(tmp_path) is None
