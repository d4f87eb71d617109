"""``demobridge store rebuild``: a new database from the run folders and datasets on disk.

The damaged database (and its ``-wal``/``-shm`` files) is moved aside as
``demobridge.db.damaged-<UTC time>``, never deleted. Every run folder under ``runs/`` with a
``store_run.json`` (see :mod:`demobridge.store.manifest`) gives back its run, demo (and a
variant's source demo), scene and file hashes with their original ids and columns. The
datasets are those the manifests name, those given, and those directly in the project folder
(``DIR/*/meta/info.json``, ``DIR/*/*/meta/info.json``); each one's episodes are recorded from
its provenance (``meta/demobridge_provenance.jsonl``), matched to runs by run folder, which
also finds run folders outside ``runs/`` that were exported.

Not recoverable from disk, and said so in the report: runs that never got a folder (pending,
errored, refused input), run folders without a manifest (recorded before DemoBridge wrote
one), demos and scenes no recovered run uses, datasets without an episode of a recovered run;
a dataset no manifest names gets its cameras and image size from ``meta/info.json`` and a
repo id made from its folder name.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import demobridge.store.manifest as manifest
from demobridge.store.rows import STORE_FILE, DamagedStoreError, StoreError
from demobridge.store.store import Store

PROVENANCE = Path("meta") / "demobridge_provenance.jsonl"  # export.provenance.PROVENANCE_FILE


@dataclass
class RebuildReport:
    root: Path
    moved_to: Path | None = None
    counts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # what could not be recovered


def move_aside(root: Path) -> Path | None:
    """Move ``demobridge.db`` (and its -wal, -shm) to ``demobridge.db.damaged-<time>``."""
    db = root / STORE_FILE
    if not db.exists():
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target = root / f"{STORE_FILE}.damaged-{stamp}"
    n = 1
    while target.exists():
        n += 1
        target = root / f"{STORE_FILE}.damaged-{stamp}-{n}"
    for suffix in ("-wal", "-shm", ""):  # the database last: it is what marks a store
        if (root / f"{STORE_FILE}{suffix}").exists():
            os.replace(root / f"{STORE_FILE}{suffix}", Path(f"{target}{suffix}"))
    return target


def rebuild(root: Path, datasets: list[Path] | None = None, force: bool = False) -> RebuildReport:
    root = Path(root).resolve()
    if not root.is_dir():
        raise StoreError(f"no project folder at {root}")
    if (root / STORE_FILE).exists() and not force:
        try:
            Store.open(root).close()
        except DamagedStoreError:
            pass
        else:
            raise StoreError(
                f"the database at {root / STORE_FILE} is not damaged; rebuilding it would "
                "lose the runs without a folder (pending, errored); pass --force to do it anyway"
            )
    report = RebuildReport(root, move_aside(root))
    folders = _manifests(root, report)
    roots = _dataset_roots(root, folders, datasets or [])
    for ds in roots:  # run folders outside runs/ that a dataset's episodes came from
        for record in _provenance(ds):
            src = Path(str(record.get("source")))
            if src.is_absolute() and src.resolve() not in folders:
                data = manifest.read(src)
                if data is not None:
                    folders[src.resolve()] = data
    with Store.init(root) as store:
        conn = store.conn
        conn.execute("PRAGMA foreign_keys = OFF")  # rows go in by table, parents may follow
        conn.execute("BEGIN IMMEDIATE")
        try:
            _insert_runs(conn, folders, report)
            _insert_datasets(conn, roots, folders, report)
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("PRAGMA foreign_keys = ON")
        for data in folders.values():
            manifest.write(conn, int(data["run"]["id"]))  # the folder it was found in
        for table in ("scenes", "demos", "runs", "run_files", "datasets", "episodes"):
            report.counts[table] = int(conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])
    return report


def _manifests(root: Path, report: RebuildReport) -> dict[Path, dict[str, Any]]:
    out: dict[Path, dict[str, Any]] = {}
    runs = root / "runs"
    for folder in sorted(runs.iterdir()) if runs.is_dir() else []:
        if not folder.is_dir():
            continue
        data = manifest.read(folder)
        if data is None:
            report.notes.append(
                f"runs/{folder.name}: no {manifest.MANIFEST} (recorded before DemoBridge wrote "
                "one, or never finished): not recovered"
            )
        else:
            out[folder.resolve()] = data
    return out


def _dataset_roots(
    root: Path, folders: dict[Path, dict[str, Any]], given: list[Path]
) -> list[Path]:
    found: list[Path] = []
    for data in folders.values():
        found += [Path(e["dataset"]["root"]) for e in data.get("episodes", [])]
    found += [Path(p) for p in given]
    found += [p.parent.parent for p in sorted(root.glob("*/meta/info.json"))]
    found += [p.parent.parent for p in sorted(root.glob("*/*/meta/info.json"))]
    out: list[Path] = []
    for path in found:
        path = path.resolve()
        if path not in out and path.parent != (root / "runs").resolve():
            out.append(path)
    return out


def _provenance(root: Path) -> list[dict[str, Any]]:
    try:
        lines = (root / PROVENANCE).read_text().splitlines()
    except OSError:
        return []
    return [json.loads(line) for line in lines if line.strip()]


def _insert(conn: sqlite3.Connection, table: str, row: dict[str, Any]) -> bool:
    columns = [r[1] for r in conn.execute(f"PRAGMA table_info({table})")]
    keys = [k for k in row if k in columns]
    cur = conn.execute(
        f"INSERT OR IGNORE INTO {table} ({', '.join(keys)}) VALUES ({', '.join('?' * len(keys))})",
        [row[k] for k in keys],
    )
    return cur.rowcount == 1


def _insert_runs(
    conn: sqlite3.Connection, folders: dict[Path, dict[str, Any]], report: RebuildReport
) -> None:
    for folder, data in sorted(folders.items(), key=lambda item: int(item[1]["run"]["id"])):
        for scene in data["scenes"]:
            _insert(conn, "scenes", scene)
        for demo in data["demos"]:
            _insert(conn, "demos", demo)
        run = {**data["run"], "run_dir": str(folder)}
        if not _insert(conn, "runs", run):
            report.notes.append(f"{folder}: run {run['id']} again (a copied folder?): left out")
            continue
        for name, f in data["files"].items():
            _insert(conn, "run_files", {"run_id": run["id"], "name": name, **f})


def _insert_datasets(
    conn: sqlite3.Connection,
    roots: list[Path],
    folders: dict[Path, dict[str, Any]],
    report: RebuildReport,
) -> None:
    known: dict[Path, dict[str, Any]] = {}  # dataset root -> its recorded row
    created: dict[tuple[Path, int], float] = {}  # (root, episode index) -> recorded time
    for data in folders.values():
        for e in data.get("episodes", []):
            key = Path(e["dataset"]["root"]).resolve()
            known.setdefault(key, e["dataset"])
            created[(key, int(e["episode_index"]))] = float(e["created"])
    for ds in sorted(roots, key=lambda p: p not in known):  # recorded ids first
        if not (ds / "meta" / "info.json").is_file():
            report.notes.append(f"dataset {ds}: missing on disk: its episodes not recovered")
            continue
        by_run = [
            (r, int(folders[Path(str(r["source"])).resolve()]["run"]["id"]))
            for r in _provenance(ds)
            if r.get("source") and Path(str(r["source"])).resolve() in folders
        ]
        if not by_run:
            report.notes.append(f"dataset {ds}: no episode of a recovered run: not recorded")
            continue
        row = known.get(ds) or _dataset_from_info(ds, report)
        _insert(conn, "datasets", {**row, "root": str(ds)})
        dataset_id = int(
            conn.execute("SELECT id FROM datasets WHERE root = ?", (str(ds),)).fetchone()[0]
        )
        for record, run_id in by_run:
            index = int(record["episode_index"])
            _insert(conn, "episodes", {
                "dataset_id": dataset_id, "episode_index": index, "run_id": run_id,
                "fingerprint": record["fingerprint"],
                "created": created.get((ds, index), time.time()),
            })  # fmt: skip
        taken = {int(r["episode_index"]) for r, _ in by_run}
        left = [r for r in _provenance(ds) if int(r["episode_index"]) not in taken]
        if left:
            shown = ", ".join(f"{r['episode_index']} (from {r.get('source')})" for r in left[:5])
            report.notes.append(
                f"dataset {ds}: episode(s) {shown}{' ...' * (len(left) > 5)}: their run "
                "folder is missing or has no manifest, so they are not recorded"
            )


def _dataset_from_info(root: Path, report: RebuildReport) -> dict[str, Any]:
    info = json.loads((root / "meta" / "info.json").read_text())
    cameras, size = [], [0, 0]
    for key, feature in info.get("features", {}).items():
        if key.startswith("observation.images."):
            cameras.append(key.removeprefix("observation.images."))
            height, width = feature["shape"][:2]
            size = [int(width), int(height)]
    repo_id = f"demobridge/{root.name}"
    report.notes.append(f"dataset {root}: no run recorded it: repo id set to {repo_id}")
    return {"repo_id": repo_id, "cameras": json.dumps(cameras), "image_size": json.dumps(size),
            "created": time.time()}  # fmt: skip
