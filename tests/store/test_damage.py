"""The store's own damage: a corrupted or truncated database, a missing or altered run folder,
each named by `store check`; `store rebuild` recreates the database from the disk."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

import demobridge.store.manifest as manifest
from demobridge.cli import main
from demobridge.engine.sink import DatasetSink
from demobridge.store import SCHEMA_VERSION, STORE_FILE, Store, StoreError
from demobridge.store.rows import DamagedStoreError

TABLES = {
    "scenes": "id",
    "demos": "id",
    "runs": "id",
    "run_files": "run_id, name",
    "datasets": "id",
    "episodes": "dataset_id, episode_index",
}


def _store_with_runs(tmp_path: Path, n: int = 3) -> tuple[Path, list[int]]:
    """A store with ``n`` finished runs whose folders hold small stand-in files."""
    root = tmp_path / "project"
    ids = []
    with Store.init(root) as store:
        scene = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
        demo_file = store.demos_dir / "d0.npz"
        np.savez(demo_file, x=np.arange(5.0))
        demo = store.add_demo(scene, "d0", "file", demo_file)
        for seed in range(n):
            run, _ = store.add_run(demo, "retarget", seed, {"planner": {"a": 1}})
            store.start_run(run, "w")
            folder = Path(str(store.run(run).run_dir))
            folder.mkdir(parents=True)
            np.savez(folder / "rollout.npz", actions=np.arange(seed + 3.0))
            (folder / "report.json").write_text(f'{{"success": true, "seed": {seed}}}')
            store.finish_run(run, "validated", stage="place", attempts=1, times={"total": 1.0})
            ids.append(run)
    return root, ids


def _snapshot(root: Path) -> dict[str, list[tuple]]:
    conn = sqlite3.connect(root / STORE_FILE)
    try:
        return {
            t: conn.execute(f"SELECT * FROM {t} ORDER BY {k}").fetchall() for t, k in TABLES.items()
        }
    finally:
        conn.close()


def _check(root: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    code = main(["store", "check", "--store", str(root)])
    return code, capsys.readouterr().out.splitlines()


def test_a_sound_store_checks_clean(tmp_path: Path, capsys) -> None:
    root, _ = _store_with_runs(tmp_path)
    assert _check(root, capsys) == (0, [f"{root}: no problems"])
    rows = _snapshot(root)["run_files"]
    assert sorted({name for _, name, _, _ in rows}) == ["report.json", "rollout.npz"]


def test_corrupted_database_bytes_are_named(tmp_path: Path, capsys) -> None:
    root, _ = _store_with_runs(tmp_path)
    db = root / STORE_FILE
    data = bytearray(db.read_bytes())
    page = 4096
    data[page : 3 * page] = b"\xa5" * (2 * page)  # two b-tree pages overwritten
    db.write_bytes(bytes(data))
    with pytest.raises(DamagedStoreError, match=r"malformed|not a database"):
        Store.open(root)
    code, out = _check(root, capsys)
    assert code == 1 and out[0].startswith("database: database disk image is malformed")
    # Other commands fail with the store's error, not a sqlite3 traceback.
    assert main(["store", "list", "--store", str(root)]) == 2
    assert "is damaged" in capsys.readouterr().err


@pytest.mark.parametrize("keep", [0.5, 50])
def test_a_truncated_database_is_named(tmp_path: Path, capsys, keep: float) -> None:
    root, _ = _store_with_runs(tmp_path)
    db = root / STORE_FILE
    data = db.read_bytes()
    db.write_bytes(data[: int(len(data) * keep) if keep < 1 else int(keep)])
    with pytest.raises(DamagedStoreError, match="truncated"):
        Store.open(root)
    code, out = _check(root, capsys)
    assert code == 1 and out[0].startswith("database: ")
    if keep == 50:
        assert (
            out[0]
            == "database: file is truncated (50 bytes, shorter than SQLite's 100-byte header)"
        )
    else:
        assert out[0].startswith("database: file is truncated (") and out[0].endswith(" bytes)")


def test_a_missing_run_folder_is_named(tmp_path: Path, capsys) -> None:
    root, ids = _store_with_runs(tmp_path)
    shutil.rmtree(root / "runs" / f"{ids[1]:06d}")
    code, out = _check(root, capsys)
    assert code == 1
    assert out[:-1] == [f"run {ids[1]}: folder runs/{ids[1]:06d} missing"]
    with Store.open(root) as store:  # not exported: it is not silently left out either
        sink = DatasetSink(tmp_path / "ds", "t/ds", ["front"], (48, 48), False, store)
        with pytest.raises(StoreError, match=f"run {ids[1]}: folder runs/{ids[1]:06d} missing"):
            sink.reconcile()
        assert store.datasets() == []  # the refused export left no empty dataset row


def test_an_altered_run_file_is_named_and_not_exported(tmp_path: Path, capsys) -> None:
    root, ids = _store_with_runs(tmp_path)
    np.savez(root / "runs" / f"{ids[2]:06d}" / "rollout.npz", actions=np.zeros(9))
    (root / "runs" / f"{ids[0]:06d}" / "report.json").unlink()
    code, out = _check(root, capsys)
    assert code == 1
    assert out[:-1] == [
        f"run {ids[0]}: report.json missing from runs/{ids[0]:06d}",
        f"run {ids[2]}: rollout.npz sha256 differs from the recorded one",
    ]
    assert main(["store", "check", "--store", str(root), "--json"]) == 1
    assert '"ok": false' in capsys.readouterr().out
    with Store.open(root) as store:
        sink = DatasetSink(tmp_path / "ds", "t/ds", ["front"], (48, 48), False, store)
        with pytest.raises(StoreError, match=f"run {ids[0]}: report.json missing"):
            sink.reconcile()


def test_with_the_database_damaged_run_folders_are_checked_by_their_manifests(
    tmp_path: Path, capsys
) -> None:
    root, ids = _store_with_runs(tmp_path)
    (root / STORE_FILE).write_bytes(b"")
    np.savez(root / "runs" / f"{ids[0]:06d}" / "rollout.npz", actions=np.zeros(2))
    code, out = _check(root, capsys)
    assert code == 1
    assert out[:2] == [
        "database: file is empty (truncated?)",
        f"run {ids[0]}: rollout.npz sha256 differs from the recorded one",
    ]


def test_rebuild_moves_a_damaged_database_aside_and_recovers_every_row(
    tmp_path: Path, capsys
) -> None:
    root, ids = _store_with_runs(tmp_path)
    with Store.open(root) as store:
        store.set_rejected(ids[1])
    before = _snapshot(root)
    assert main(["store", "rebuild", "--store", str(root)]) == 2  # not damaged: refused
    assert "not damaged" in capsys.readouterr().err
    db = root / STORE_FILE
    db.write_bytes(db.read_bytes()[:3000])
    damaged = db.read_bytes()
    (root / "runs" / "old").mkdir()  # a folder with no manifest: said, not guessed at
    (root / "runs" / "old" / "rollout.npz").write_bytes(b"x")
    assert main(["store", "rebuild", "--store", str(root)]) == 0
    out = capsys.readouterr().out
    assert "moved the old database aside" in out and "3 run(s)" in out
    assert "  - runs/old: no store_run.json" in out
    aside = list(root.glob(f"{STORE_FILE}.damaged-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == damaged
    assert _snapshot(root) == before
    assert _check(root, capsys) == (1, [
        "runs/old: a run folder the database does not list", f"{root}: 1 problem(s)",
    ])  # fmt: skip


def test_rebuild_from_real_runs_and_a_real_dataset(tmp_path: Path, capsys) -> None:
    """Two real retarget runs exported to a LeRobot dataset; the database deleted; rebuilt
    row for row (same ids), and the same batch again finds both runs done."""
    from demobridge.generate import generate

    root = tmp_path / "project"

    def batch(store: Store):
        return generate("mug_on_plate", 2, 0, root / "ds", "t/mug", ["front"],
                        image_size=(48, 48), store=store, progress=False)  # fmt: skip

    with Store.init(root) as store:
        assert len(batch(store).exported) == 2
        store.set_rejected(store.runs()[1].id)
    before = _snapshot(root)
    assert len(before["runs"]) == 2 and len(before["episodes"]) == 2
    assert {name for _, name, _, _ in before["run_files"]} >= {"rollout.npz", "report.json"}
    for suffix in ("", "-wal", "-shm"):
        (root / f"{STORE_FILE}{suffix}").unlink(missing_ok=True)
    assert main(["store", "rebuild", "--store", str(root)]) == 0
    out = capsys.readouterr().out
    assert "2 run(s)" in out and "1 dataset(s), 2 episode(s)" in out
    assert "moved" not in out  # there was nothing to move aside
    assert _snapshot(root) == before
    assert _check(root, capsys)[0] == 0
    with Store.open(root) as store:
        assert batch(store).already_done == 2


def test_a_version_1_store_is_migrated_and_its_old_runs_checked_without_hashes(
    tmp_path: Path, capsys
) -> None:
    root, ids = _store_with_runs(tmp_path, n=2)
    conn = sqlite3.connect(root / STORE_FILE)
    conn.executescript(  # as version 1 left it
        "DROP TABLE run_files; DROP TABLE leases; DROP TABLE attempts; PRAGMA user_version = 1;"
    )
    conn.close()
    (root / "runs" / f"{ids[0]:06d}" / "report.json").unlink()  # no hash: not noticed
    (root / "runs" / f"{ids[1]:06d}" / "rollout.npz").unlink()  # a validated run's rollout
    code, out = _check(root, capsys)
    assert code == 1 and out[:-1] == [f"run {ids[1]}: rollout.npz missing from runs/{ids[1]:06d}"]
    with Store.open(root) as store:
        assert store.conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert manifest.recorded_files(store.conn, ids[0]) == {}


def test_retarget_refuses_a_damaged_store_above_the_cwd_before_any_work(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    (tmp_path / STORE_FILE).write_bytes(b"")  # a store nobody made, where find_store looks
    work = tmp_path / "deep" / "inside"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    demo = Path(__file__).resolve().parents[2] / "assets/demos/mug_on_plate_synthetic_seed0.npz"
    code = main(["retarget", "--task", "mug_on_plate", "--demo", str(demo), "--out", "run",
                 "--no-video"])  # fmt: skip
    assert code == 2 and "file is empty" in capsys.readouterr().err
    assert not (work / "run").exists()  # refused before the retarget, not after it
