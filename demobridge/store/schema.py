"""The project store's schema and its migrations.

The schema version is SQLite's ``PRAGMA user_version``. ``MIGRATIONS[v]`` takes a store from
version ``v`` to ``v + 1``; :func:`migrate` applies every missing step in one transaction, so
a store is never left half-migrated. A store written by a newer DemoBridge (a version above
``SCHEMA_VERSION``) is refused rather than guessed at.
"""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Iterator
from pathlib import Path

from demobridge.store.rows import STORE_FILE, DamagedStoreError, StoreError

SCHEMA_VERSION = 3

_V1 = """
CREATE TABLE scenes (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,          -- a task name (mug_on_plate) or a scene file's stem
    env_id TEXT NOT NULL,
    spec_path TEXT,                     -- the scene spec YAML (NULL for built-in tasks)
    created REAL NOT NULL
);
CREATE TABLE demos (
    id INTEGER PRIMARY KEY,
    scene_id INTEGER NOT NULL REFERENCES scenes(id),
    name TEXT NOT NULL,                 -- unique within its scene
    kind TEXT NOT NULL CHECK (kind IN ('file', 'synthetic', 'variant')),
    path TEXT NOT NULL,                 -- the demo file (.npz)
    source TEXT,                        -- where it came from (the user's file, a seed)
    sha256 TEXT NOT NULL,
    parent_id INTEGER REFERENCES demos(id),  -- a variant's source demo
    params TEXT NOT NULL DEFAULT '{}',  -- JSON: a variant's object poses, moved objects, ...
    created REAL NOT NULL,
    UNIQUE (scene_id, name)
);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY,
    demo_id INTEGER NOT NULL REFERENCES demos(id),
    kind TEXT NOT NULL CHECK (kind IN ('retarget', 'augment')),
    seed INTEGER NOT NULL,
    config_hash TEXT NOT NULL,
    config TEXT NOT NULL,               -- JSON: the planner and coordinator config
    status TEXT NOT NULL DEFAULT 'pending'
        CHECK (status IN ('pending', 'running', 'validated', 'failed', 'error')),
    stage TEXT,                         -- the furthest stage reached
    failure TEXT,
    attempts INTEGER,
    times TEXT NOT NULL DEFAULT '{}',   -- JSON seconds: planning, physics, rendering, total
    run_dir TEXT,
    rejected INTEGER NOT NULL DEFAULT 0,  -- a person rejected it: never exported
    tries INTEGER NOT NULL DEFAULT 0,     -- how many times it was started
    worker TEXT,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    UNIQUE (demo_id, kind, seed, config_hash)
);
CREATE INDEX runs_status ON runs (status);
CREATE TABLE datasets (
    id INTEGER PRIMARY KEY,
    repo_id TEXT NOT NULL,
    root TEXT NOT NULL UNIQUE,
    cameras TEXT NOT NULL,              -- JSON list
    image_size TEXT NOT NULL,           -- JSON [width, height]
    created REAL NOT NULL
);
CREATE TABLE episodes (
    dataset_id INTEGER NOT NULL REFERENCES datasets(id),
    episode_index INTEGER NOT NULL,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    fingerprint TEXT NOT NULL,
    created REAL NOT NULL,
    PRIMARY KEY (dataset_id, episode_index),
    UNIQUE (dataset_id, run_id),
    UNIQUE (dataset_id, fingerprint)
);
"""

# Version 2: a sha256 per run output file, written when the run is recorded (finish_run),
# so `demobridge store check` can tell a run folder that changed on disk. Runs recorded
# before it have no rows here and are checked for their folder and rollout only.
_V2 = """
CREATE TABLE run_files (
    run_id INTEGER NOT NULL REFERENCES runs(id),
    name TEXT NOT NULL,                 -- a file directly in the run folder
    sha256 TEXT NOT NULL,
    size INTEGER NOT NULL,
    PRIMARY KEY (run_id, name)
);
"""

# Version 3: leases (demobridge.store.leases). A batch holds a lease on each run it works
# on, renewed by a heartbeat; another batch takes the run only once the lease has expired.
# ``attempts`` keeps every claim: who, when, the last heartbeat and how it ended.
_V3 = """
CREATE TABLE leases (
    run_id INTEGER PRIMARY KEY REFERENCES runs(id),
    batch TEXT NOT NULL,                -- the owner: a fresh id per batch driver
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    acquired REAL NOT NULL,
    heartbeat REAL NOT NULL,            -- the last renewal (time.time())
    expires REAL NOT NULL               -- heartbeat + batch_lease_s
);
CREATE INDEX leases_batch ON leases (batch);
CREATE TABLE attempts (
    id INTEGER PRIMARY KEY,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    batch TEXT NOT NULL,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    started REAL NOT NULL,
    heartbeat REAL NOT NULL,
    expires REAL NOT NULL,
    ended REAL,                         -- NULL: live, or its driver was killed
    outcome TEXT                        -- validated, failed, error, interrupted, lease expired
);
CREATE INDEX attempts_run ON attempts (run_id);
"""

MIGRATIONS: dict[int, str] = {0: _V1, 1: _V2, 2: _V3}


def version(conn: sqlite3.Connection) -> int:
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(conn: sqlite3.Connection, target: int = SCHEMA_VERSION) -> list[int]:
    """Bring ``conn``'s schema up to ``target``; returns the versions it passed through."""
    done: list[int] = []
    current = version(conn)
    if current >= target:
        return done
    conn.execute("BEGIN IMMEDIATE")
    try:
        current = version(conn)  # another process may have migrated meanwhile
        while current < target:
            for statement in _statements(MIGRATIONS[current]):
                conn.execute(statement)
            current += 1
            conn.execute(f"PRAGMA user_version = {current}")
            done.append(current)
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    return done


def _statements(script: str) -> list[str]:
    """The statements of a migration script (``executescript`` would commit on its own)."""
    lines = [line.split("--", 1)[0] for line in script.splitlines()]
    return [s.strip() for s in "\n".join(lines).split(";") if s.strip()]


@contextlib.contextmanager
def transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """One write transaction, taken at once (``BEGIN IMMEDIATE``): concurrent writers wait
    for each other instead of failing on a lock upgrade halfway through."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def connect(path: Path) -> sqlite3.Connection:
    """A connection to the store's database with the store's settings (foreign keys on, a
    30 s busy wait, autocommit outside explicit transactions)."""
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    conn.row_factory = sqlite3.Row
    try:
        conn.execute("PRAGMA foreign_keys = ON")
        conn.execute("PRAGMA busy_timeout = 30000")
        conn.execute("PRAGMA synchronous = NORMAL")
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise damaged(path, exc) from exc
    return conn


def check_version(conn: sqlite3.Connection, root: Path) -> int:
    """The store's schema version (0: an empty database), in WAL mode from now on. Closes
    ``conn`` and raises StoreError for a file that is not a store or a newer schema."""
    try:
        found = version(conn)
        conn.execute("PRAGMA journal_mode=WAL").fetchone()
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise damaged(root / STORE_FILE, exc) from exc
    if found > SCHEMA_VERSION:
        conn.close()
        raise StoreError(
            f"the store at {root} has schema version {found}, newer than this "
            f"DemoBridge reads (up to {SCHEMA_VERSION}); upgrade DemoBridge to use it"
        )
    return found


def check_health(conn: sqlite3.Connection, path: Path) -> None:
    """SQLite's own page-by-page check of the database (``PRAGMA quick_check``): a truncated
    or overwritten file is refused here, by name, rather than by a query later. Closes
    ``conn`` and raises DamagedStoreError when it fails."""
    try:
        rows = [str(r[0]) for r in conn.execute("PRAGMA quick_check(5)")]
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise damaged(path, exc) from exc
    if rows != ["ok"]:
        conn.close()
        raise damaged(path, "; ".join(rows))


def damaged(path: Path, cause: object) -> DamagedStoreError:
    """The error for a database file SQLite cannot read (``cause``: its message), saying
    how it is damaged where the file's header tells (truncated, overwritten)."""
    reason = _diagnose(path) or f"{cause} (truncated or overwritten?)"
    return DamagedStoreError(
        f"{path} is damaged, not a DemoBridge store SQLite can read: {reason}; list what "
        "is damaged with `demobridge store check`, recreate the database from the run "
        "folders with `demobridge store rebuild`",
        reason,
    )


def _diagnose(path: Path) -> str | None:
    """What the file's SQLite header says is wrong with it, if anything."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            header = f.read(100)
    except OSError:
        return None
    if size < 100:
        return f"file is truncated ({size} bytes, shorter than SQLite's 100-byte header)"
    if not header.startswith(b"SQLite format 3\0"):
        return "file is not a database (its header is not SQLite's: overwritten?)"
    page = int.from_bytes(header[16:18], "big")
    expected = (65536 if page == 1 else page) * int.from_bytes(header[28:32], "big")
    if size < expected:
        return f"file is truncated ({size} of its {expected} bytes)"
    return None
