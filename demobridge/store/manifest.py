"""What a run folder keeps of the store: its output files' hashes and its own store record.

When a run is recorded (:meth:`Store.finish_run`), the sha256 and size of every file directly
in its folder go into the ``run_files`` table, and the folder gets ``store_run.json``: the
run's row, its demo (and a variant's source demo), their scenes, the file hashes and, once
exported, its episodes with their datasets. The manifest is rewritten when the run is
rejected or exported. It is what ``demobridge store rebuild`` recreates a lost database from,
and what ``demobridge store check`` verifies a folder against when the database is unusable.
"""

from __future__ import annotations

import json
import os
import sqlite3
import tempfile
from pathlib import Path
from typing import Any

from demobridge.store.rows import file_sha256

MANIFEST = "store_run.json"
FORMAT = 1


def output_files(folder: Path) -> dict[str, dict[str, Any]]:
    """The run's output files (regular files directly in ``folder``, not hidden temporary
    files, not the manifest): name -> {sha256, size}."""
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(folder.iterdir()):
        if path.is_file() and not path.name.startswith(".") and path.name != MANIFEST:
            out[path.name] = {"sha256": file_sha256(path), "size": path.stat().st_size}
    return out


def record_files(conn: sqlite3.Connection, run_id: int) -> None:
    """Hash the run folder's files into ``run_files`` (replacing an earlier try's) and write
    the manifest. A run without a folder on disk (it never got a rollout) records nothing."""
    row = conn.execute("SELECT run_dir FROM runs WHERE id = ?", (run_id,)).fetchone()
    if row is None or not row["run_dir"] or not Path(row["run_dir"]).is_dir():
        return
    files = output_files(Path(row["run_dir"]))
    conn.execute("BEGIN IMMEDIATE")
    try:
        conn.execute("DELETE FROM run_files WHERE run_id = ?", (run_id,))
        conn.executemany(
            "INSERT INTO run_files (run_id, name, sha256, size) VALUES (?, ?, ?, ?)",
            [(run_id, name, f["sha256"], f["size"]) for name, f in files.items()],
        )
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")
    write(conn, run_id)


def recorded_files(conn: sqlite3.Connection, run_id: int) -> dict[str, str]:
    rows = conn.execute("SELECT name, sha256 FROM run_files WHERE run_id = ?", (run_id,))
    return {str(r[0]): str(r[1]) for r in rows}


def write(conn: sqlite3.Connection, run_id: int) -> None:
    """(Re)write the run folder's ``store_run.json`` from the database (atomically)."""
    run = conn.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
    if run is None or not run["run_dir"] or not Path(run["run_dir"]).is_dir():
        return
    demos: list[dict[str, Any]] = []
    demo_id = run["demo_id"]
    while demo_id is not None:  # the run's demo, then a variant's source demo
        demo = conn.execute("SELECT * FROM demos WHERE id = ?", (demo_id,)).fetchone()
        demos.insert(0, dict(demo))
        demo_id = demo["parent_id"]
    scene_ids = sorted({d["scene_id"] for d in demos})
    scenes = [
        dict(conn.execute("SELECT * FROM scenes WHERE id = ?", (i,)).fetchone()) for i in scene_ids
    ]
    episodes = [
        {"dataset": dict(conn.execute("SELECT * FROM datasets WHERE id = ?",
                                      (e["dataset_id"],)).fetchone()), **dict(e)}
        for e in conn.execute("SELECT * FROM episodes WHERE run_id = ?", (run_id,))
    ]  # fmt: skip
    files = {
        str(r["name"]): {"sha256": r["sha256"], "size": r["size"]}
        for r in conn.execute("SELECT * FROM run_files WHERE run_id = ?", (run_id,))
    }
    data = {"format": FORMAT, "run": dict(run), "demos": demos, "scenes": scenes,
            "files": files, "episodes": episodes}  # fmt: skip
    folder = Path(run["run_dir"])
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".store_run-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, default=str)
        os.replace(tmp, folder / MANIFEST)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read(folder: Path) -> dict[str, Any] | None:
    """A run folder's manifest, or None (no manifest, or not one this version reads)."""
    try:
        data = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "run" not in data:
        return None
    return data
