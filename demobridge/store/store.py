"""The project store: one SQLite database (WAL mode) in a project folder.

It records the scenes, the demos and their files, every run (retarget or augment) with its
status, stage, failure reason, timings, seed and config hash, the datasets, and which run
became which episode. Bulk files stay on disk: demo files under ``demos/``, run folders under
``runs/``, datasets wherever their ``--root`` is. Only the batch driver writes to the store
(workers never touch it), so a cluster needs no shared database.

A run is identified by (demo, kind, seed, config hash): a batch started again finds the runs
it already finished and redoes only the others, and a run with another config is a new run.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from pathlib import Path
from typing import Any

import demobridge.store.leases as leases
import demobridge.store.manifest as manifest
from demobridge.store.leases import Owner
from demobridge.store.rows import (
    FINISHED,
    RUN_KINDS,
    STATUSES,
    STORE_FILE,
    DamagedStoreError,
    DatasetRow,
    RunRow,
    StoreError,
    config_hash,
    file_sha256,
    find_store,
    run_row,
)
from demobridge.store.schema import check_health, check_version, connect, migrate, transaction

__all__ = [
    "FINISHED",
    "STORE_FILE",
    "DatasetRow",
    "RunRow",
    "Store",
    "StoreError",
    "config_hash",
    "file_sha256",
    "find_store",
]

_RUN_QUERY = """
SELECT runs.*, demos.name AS demo, demos.path AS demo_path, scenes.name AS scene,
       scenes.env_id AS env_id, scenes.spec_path AS spec_path
FROM runs JOIN demos ON demos.id = runs.demo_id JOIN scenes ON scenes.id = demos.scene_id
"""


class Store:
    """A project store; open one with :meth:`open` or :meth:`init`."""

    def __init__(self, root: Path, conn: sqlite3.Connection) -> None:
        self.root = root
        self.conn = conn

    # ---------------------------------------------------------------- opening
    @classmethod
    def init(cls, root: Path) -> Store:
        """Create the project folder (or open the store already in it)."""
        root = Path(root).resolve()
        if root.exists() and not root.is_dir():
            raise StoreError(f"cannot make a store at {root}: it is a file, not a folder")
        root.mkdir(parents=True, exist_ok=True)
        store = cls(root, connect(root / STORE_FILE))
        check_version(store.conn, root)
        check_health(store.conn, root / STORE_FILE)
        migrate(store.conn)
        for sub in ("demos", "runs"):
            (root / sub).mkdir(exist_ok=True)
        return store

    @classmethod
    def open(cls, root: Path) -> Store:
        root = Path(root).resolve()
        db = root / STORE_FILE
        if not root.is_dir():
            raise StoreError(
                f"no project store at {root}: the folder does not exist; "
                f"create one with `demobridge store init {root}`"
            )
        if not db.is_file():
            raise StoreError(
                f"{root} is not a DemoBridge project store (it has no {STORE_FILE}); "
                f"create one with `demobridge store init {root}`"
            )
        empty = db.stat().st_size == 0  # before SQLite writes a header into it
        store = cls(root, connect(db))
        found = check_version(store.conn, root)
        if found == 0:
            store.close()
            what = "file is empty (truncated?)" if empty else "no DemoBridge tables"
            raise DamagedStoreError(f"{db} is an empty SQLite file ({what}), not a DemoBridge "
                                    "store; see `demobridge store rebuild`", what)  # fmt: skip
        check_health(store.conn, db)
        migrate(store.conn)
        return store

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def runs_dir(self) -> Path:
        return self.root / "runs"

    @property
    def demos_dir(self) -> Path:
        return self.root / "demos"

    def _tx(self) -> contextlib.AbstractContextManager[sqlite3.Connection]:
        return transaction(self.conn)

    # ---------------------------------------------------------------- scenes and demos
    def add_scene(self, name: str, env_id: str, spec_path: str | None = None) -> int:
        with self._tx() as c:
            row = c.execute("SELECT id, env_id FROM scenes WHERE name = ?", (name,)).fetchone()
            if row is not None:
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO scenes (name, env_id, spec_path, created) VALUES (?, ?, ?, ?)",
                (name, env_id, spec_path, time.time()),
            )
            return int(cur.lastrowid or 0)

    def add_demo(
        self,
        scene_id: int,
        name: str,
        kind: str,
        path: Path,
        *,
        source: str | None = None,
        parent_id: int | None = None,
        params: dict[str, Any] | None = None,
    ) -> int:
        """Record a demo file (its sha256 is read now); the same name again returns its id,
        unless the file changed, which is an error (runs of the old file would be wrong)."""
        path = Path(path).resolve()
        sha = file_sha256(path)
        with self._tx() as c:
            row = c.execute(
                "SELECT id, sha256 FROM demos WHERE scene_id = ? AND name = ?", (scene_id, name)
            ).fetchone()
            if row is not None:
                if row["sha256"] != sha:
                    raise StoreError(
                        f"demo {name!r} is already in the store with other contents "
                        f"(sha256 {row['sha256'][:12]}, now {sha[:12]}); give it another name"
                    )
                return int(row["id"])
            cur = c.execute(
                "INSERT INTO demos (scene_id, name, kind, path, source, sha256, parent_id, "
                "params, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (scene_id, name, kind, str(path), source, sha, parent_id,
                 json.dumps(params or {}, default=str), time.time()),
            )  # fmt: skip
            return int(cur.lastrowid or 0)

    def demo_with_path(self, scene_id: int, path: Path) -> int | None:
        """The id of the scene's demo recorded with this file, if any."""
        row = self.conn.execute(
            "SELECT id FROM demos WHERE scene_id = ? AND path = ? ORDER BY id LIMIT 1",
            (scene_id, str(Path(path).resolve())),
        ).fetchone()
        return None if row is None else int(row["id"])

    def demos(self, scene: str | None = None) -> list[sqlite3.Row]:
        query = (
            "SELECT demos.*, scenes.name AS scene FROM demos JOIN scenes ON scenes.id = scene_id"
        )
        where, args = (" WHERE scenes.name = ?", (scene,)) if scene is not None else ("", ())
        return list(self.conn.execute(query + where + " ORDER BY demos.id", args))

    def scenes(self) -> list[sqlite3.Row]:
        return list(self.conn.execute("SELECT * FROM scenes ORDER BY id"))

    # ---------------------------------------------------------------- runs
    def add_run(
        self,
        demo_id: int,
        kind: str,
        seed: int,
        config: dict[str, Any],
        run_dir: Path | None = None,
    ) -> tuple[int, bool]:
        """The run of ``demo_id`` with this kind, seed and config: (id, newly created). Its
        folder is ``runs/<id>`` in the project unless ``run_dir`` is given."""
        if kind not in RUN_KINDS:
            raise StoreError(f"unknown run kind {kind!r}; valid: {', '.join(RUN_KINDS)}")
        digest = config_hash(config)
        with self._tx() as c:
            row = c.execute(
                "SELECT id FROM runs WHERE demo_id = ? AND kind = ? AND seed = ? "
                "AND config_hash = ?",
                (demo_id, kind, seed, digest),
            ).fetchone()
            if row is not None:
                return int(row["id"]), False
            cur = c.execute(
                "INSERT INTO runs (demo_id, kind, seed, config_hash, config, created) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (demo_id, kind, seed, digest, json.dumps(config, default=str), time.time()),
            )
            run_id = int(cur.lastrowid or 0)
            folder = Path(run_dir).resolve() if run_dir else self.runs_dir / f"{run_id:06d}"
            c.execute("UPDATE runs SET run_dir = ? WHERE id = ?", (str(folder), run_id))
            return run_id, True

    def start_run(self, run_id: int, worker: str = "") -> None:
        """Mark a run started outside any batch (``demobridge retarget --store``)."""
        with self._tx() as c:
            c.execute(
                "UPDATE runs SET status = 'running', tries = tries + 1, started = ?, worker = ? "
                "WHERE id = ?",
                (time.time(), worker, run_id),
            )

    def claim(self, run_id: int, owner: Owner, lease_s: float) -> bool:
        """Lease ``run_id`` to a batch (:func:`demobridge.store.leases.claim`)."""
        return leases.claim(self.conn, run_id, owner, lease_s)

    def finish_run(
        self,
        run_id: int,
        status: str,
        *,
        stage: str | None = None,
        failure: str | None = None,
        attempts: int | None = None,
        times: dict[str, float] | None = None,
        worker: str | None = None,
        owner: Owner | None = None,
    ) -> None:
        """Record a run's outcome (its folder is written before this); ``owner``'s lease on
        it, if any, is released in the same transaction."""
        if status not in STATUSES:
            raise StoreError(f"unknown run status {status!r}; valid: {', '.join(STATUSES)}")
        with self._tx() as c:
            c.execute(
                "UPDATE runs SET status = ?, stage = ?, failure = ?, attempts = ?, times = ?, "
                "worker = COALESCE(?, worker), finished = ? WHERE id = ?",
                (status, stage, failure, attempts, json.dumps(times or {}), worker,
                 time.time(), run_id),
            )  # fmt: skip
            if owner is not None:
                leases.release(c, run_id, owner, status)
        manifest.record_files(self.conn, run_id)  # the folder is written before this

    def requeue_unfinished(self, run_ids: list[int] | None = None) -> int:
        """Runs a killed driver or a lost worker left 'running' or 'error', and that no live
        lease holds, go back to 'pending'."""
        with self._tx() as c:
            return leases.requeue_unfinished(c, run_ids)

    def set_rejected(self, run_id: int, rejected: bool = True) -> None:
        self.run(run_id)  # raises for an unknown id
        with self._tx() as c:
            c.execute("UPDATE runs SET rejected = ? WHERE id = ?", (int(rejected), run_id))
        manifest.write(self.conn, run_id)

    def run(self, run_id: int) -> RunRow:
        row = self.conn.execute(_RUN_QUERY + " WHERE runs.id = ?", (run_id,)).fetchone()
        if row is None:
            raise StoreError(f"no run {run_id} in the store at {self.root}")
        return run_row(row)

    def runs(
        self,
        *,
        status: str | None = None,
        scene: str | None = None,
        kind: str | None = None,
        ids: list[int] | None = None,
    ) -> list[RunRow]:
        clauses: list[str] = []
        args: list[Any] = []
        for column, value in (("runs.status", status), ("scenes.name", scene), ("runs.kind", kind)):
            if value is not None:
                clauses.append(f"{column} = ?")
                args.append(value)
        if ids is not None:
            clauses.append(f"runs.id IN ({','.join('?' * len(ids))})")
            args += ids
        where = f" WHERE {' AND '.join(clauses)}" if clauses else ""
        return [
            run_row(r) for r in self.conn.execute(_RUN_QUERY + where + " ORDER BY runs.id", args)
        ]

    # ---------------------------------------------------------------- datasets and episodes
    def add_dataset(
        self, repo_id: str, root: Path, cameras: list[str], image_size: tuple[int, int]
    ) -> int:
        """Record the dataset at ``root`` (or return the recorded one). A recorded dataset
        that holds episodes but is gone from disk is an error: appending would start a new
        dataset under the old records."""
        root = Path(root).resolve()
        row = self.conn.execute("SELECT * FROM datasets WHERE root = ?", (str(root),)).fetchone()
        if row is not None:
            episodes = self.episode_count(int(row["id"]))
            if episodes and not (root / "meta" / "info.json").is_file():
                raise StoreError(
                    f"dataset {row['repo_id']} is recorded in the store with {episodes} "
                    f"episode(s) at {root}, but it is missing on disk; restore the folder, "
                    "or export to another --root"
                )
            return int(row["id"])
        with self._tx() as c:  # OR IGNORE: another batch may record it at the same moment
            c.execute(
                "INSERT OR IGNORE INTO datasets (repo_id, root, cameras, image_size, created) "
                "VALUES (?, ?, ?, ?, ?)",
                (repo_id, str(root), json.dumps(list(cameras)), json.dumps(list(image_size)),
                 time.time()),
            )  # fmt: skip
            row = c.execute("SELECT id FROM datasets WHERE root = ?", (str(root),)).fetchone()
            return int(row["id"])

    def drop_dataset_if_empty(self, dataset_id: int) -> bool:
        """Forget a dataset row no episode refers to (an export refused before writing)."""
        with self._tx() as c:
            sql = "DELETE FROM datasets WHERE id = ? AND NOT EXISTS (SELECT 1 FROM episodes e "
            return c.execute(sql + "WHERE e.dataset_id = ?)", (dataset_id,) * 2).rowcount > 0

    def datasets(self) -> list[DatasetRow]:
        rows = self.conn.execute(
            "SELECT d.*, (SELECT COUNT(*) FROM episodes e WHERE e.dataset_id = d.id) AS n "
            "FROM datasets d ORDER BY d.id"
        )
        return [
            DatasetRow(int(r["id"]), r["repo_id"], r["root"], json.loads(r["cameras"]),
                       json.loads(r["image_size"]), int(r["n"]))
            for r in rows
        ]  # fmt: skip

    def dataset(self, dataset_id: int) -> DatasetRow:
        for row in self.datasets():
            if row.id == dataset_id:
                return row
        raise StoreError(f"no dataset {dataset_id} in the store at {self.root}")

    def check_datasets_on_disk(self) -> None:
        for row in self.datasets():
            if row.episodes and not (Path(row.root) / "meta" / "info.json").is_file():
                raise StoreError(
                    f"dataset {row.repo_id} (id {row.id}) is recorded with {row.episodes} "
                    f"episode(s) at {row.root}, but it is missing on disk"
                )

    def record_episode(
        self, dataset_id: int, episode_index: int, run_id: int, fingerprint: str
    ) -> None:
        with self._tx() as c:
            c.execute(
                "INSERT INTO episodes (dataset_id, episode_index, run_id, fingerprint, created) "
                "VALUES (?, ?, ?, ?, ?)",
                (dataset_id, episode_index, run_id, fingerprint, time.time()),
            )
        manifest.write(self.conn, run_id)

    def episode_count(self, dataset_id: int) -> int:
        row = self.conn.execute(
            "SELECT COUNT(*) FROM episodes WHERE dataset_id = ?", (dataset_id,)
        ).fetchone()
        return int(row[0])

    def episodes(self, dataset_id: int | None = None) -> list[sqlite3.Row]:
        query = "SELECT * FROM episodes"
        if dataset_id is None:
            return list(self.conn.execute(query + " ORDER BY dataset_id, episode_index"))
        return list(
            self.conn.execute(query + " WHERE dataset_id = ? ORDER BY episode_index", (dataset_id,))
        )

    def exported_runs(self, dataset_id: int) -> set[int]:
        rows = self.conn.execute("SELECT run_id FROM episodes WHERE dataset_id = ?", (dataset_id,))
        return {int(r[0]) for r in rows}

    def counts(self) -> dict[str, int]:
        out = {s: 0 for s in STATUSES}
        for status, n in self.conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"):
            out[status] = int(n)
        return out
