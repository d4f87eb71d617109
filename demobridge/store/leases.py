"""Leases: which batch is working on a run, so that two batches on one store never both do it.

A batch driver claims a run just before it sends the run's job out (:func:`claim`). The claim
is one transaction: it succeeds only if the run is not finished and no other batch holds a
live lease on it. The lease names its owner (batch id, host, pid) and expires
``batch_lease_s`` (``demobridge_env.limits``) after its last heartbeat. A :class:`Heartbeat`
thread in the driver renews every lease the batch holds six times per lease period; when the
run is recorded (:func:`release`) its lease is dropped.

A driver killed mid-run stops renewing, so its leases expire and another batch (or the same
command started again) may take those runs; until then they are not touched, unless its
owner ran on this host and its process is gone (then it is dead, and the lease with it).
Every claim is also kept in ``attempts`` (who, when, the last heartbeat, how it ended),
which is what ``store show`` prints and what the two-batch kill test audits.

Lease times are wall-clock (``time.time``): batches on several hosts need synchronised clocks
(NTP), as any lease does.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demobridge.store.rows import FINISHED
from demobridge.store.schema import connect, transaction

HEARTBEATS_PER_LEASE = 6


@dataclass(frozen=True)
class Owner:
    """A batch: a fresh id per driver process, with where it runs."""

    batch: str
    host: str
    pid: int

    @classmethod
    def here(cls) -> Owner:
        return cls(uuid.uuid4().hex[:12], socket.gethostname(), os.getpid())

    def __str__(self) -> str:
        return f"batch {self.batch} ({self.host}, pid {self.pid})"


@dataclass(frozen=True)
class Lease:
    run_id: int
    batch: str
    host: str
    pid: int
    acquired: float
    heartbeat: float
    expires: float

    def as_dict(self, now: float | None = None) -> dict[str, Any]:
        left = self.expires - (time.time() if now is None else now)
        return {**self.__dict__, "expires_in_s": round(left, 1)}


@dataclass(frozen=True)
class Attempt:
    id: int
    run_id: int
    batch: str
    host: str
    pid: int
    started: float
    heartbeat: float
    expires: float
    ended: float | None
    outcome: str | None  # validated, failed, error, interrupted, lease expired; None: live


def owner_gone(host: str, pid: int) -> bool:
    """Whether a lease's owner is known to be dead: it ran on this host and its process is
    gone (a SIGKILLed driver). An owner on another host is alive until its lease expires."""
    if host != socket.gethostname():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError, ValueError):
        return False
    return False


def _held(row: sqlite3.Row | None, now: float) -> bool:
    return row is not None and row["expires"] > now and not owner_gone(row["host"], row["pid"])


def claim(conn: sqlite3.Connection, run_id: int, owner: Owner, lease_s: float) -> bool:
    """Take the lease on ``run_id`` for ``owner``: False if the run is finished or another
    batch's lease on it is live (unexpired, and its owner not known dead). A lease taken
    over closes its attempt as 'lease expired'."""
    with transaction(conn) as c:
        now = time.time()
        run = c.execute("SELECT status FROM runs WHERE id = ?", (run_id,)).fetchone()
        if run is None or run["status"] in FINISHED:
            return False
        held = c.execute("SELECT * FROM leases WHERE run_id = ?", (run_id,)).fetchone()
        if held is not None and held["batch"] != owner.batch and _held(held, now):
            return False
        c.execute(
            "UPDATE attempts SET outcome = 'lease expired' WHERE run_id = ? AND ended IS NULL "
            "AND outcome IS NULL", (run_id,),
        )  # fmt: skip
        c.execute(
            "INSERT OR REPLACE INTO leases (run_id, batch, host, pid, acquired, heartbeat, "
            "expires) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (run_id, owner.batch, owner.host, owner.pid, now, now, now + lease_s),
        )
        c.execute(
            "INSERT INTO attempts (run_id, batch, host, pid, started, heartbeat, expires) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (run_id, owner.batch, owner.host, owner.pid, now, now, now + lease_s),
        )
        c.execute(
            "UPDATE runs SET status = 'running', tries = tries + 1, started = ?, worker = ? "
            "WHERE id = ?", (now, f"{owner.host}:{owner.pid}", run_id),
        )  # fmt: skip
    return True


def renew(conn: sqlite3.Connection, owner: Owner, lease_s: float) -> int:
    """Push every lease ``owner`` holds ``lease_s`` past now; returns how many it holds."""
    with transaction(conn) as c:
        now = time.time()
        n = c.execute(
            "UPDATE leases SET heartbeat = ?, expires = ? WHERE batch = ?",
            (now, now + lease_s, owner.batch),
        ).rowcount
        c.execute(
            "UPDATE attempts SET heartbeat = ?, expires = ? WHERE batch = ? AND ended IS NULL "
            "AND run_id IN (SELECT run_id FROM leases WHERE batch = ?)",
            (now, now + lease_s, owner.batch, owner.batch),
        )
    return int(n)


def release(c: sqlite3.Connection, run_id: int, owner: Owner, outcome: str) -> None:
    """Inside the caller's transaction: drop ``owner``'s lease on ``run_id`` and end its
    attempt with ``outcome``. Another batch's lease (taken after ours expired) is kept."""
    c.execute("DELETE FROM leases WHERE run_id = ? AND batch = ?", (run_id, owner.batch))
    c.execute(
        "UPDATE attempts SET ended = ?, outcome = ? WHERE run_id = ? AND batch = ? "
        "AND ended IS NULL", (time.time(), outcome, run_id, owner.batch),
    )  # fmt: skip


def release_all(conn: sqlite3.Connection, owner: Owner) -> list[int]:
    """A batch stopping with runs unfinished (an error, Ctrl-C): their leases are dropped and
    they go back to 'pending', so the next batch takes them at once. Returns their ids."""
    with transaction(conn) as c:
        ids = [int(r[0]) for r in c.execute(
            "SELECT run_id FROM leases WHERE batch = ?", (owner.batch,))]  # fmt: skip
        for run_id in ids:
            release(c, run_id, owner, "interrupted")
            c.execute(
                "UPDATE runs SET status = 'pending' WHERE id = ? AND status = 'running'",
                (run_id,),
            )
    return ids


def live(conn: sqlite3.Connection, now: float | None = None) -> list[Lease]:
    """The leases in force: unexpired, and their owner not known dead."""
    now = time.time() if now is None else now
    rows = conn.execute("SELECT * FROM leases WHERE expires > ? ORDER BY run_id", (now,))
    return [Lease(**dict(r)) for r in rows if _held(r, now)]


def attempts(conn: sqlite3.Connection, run_id: int | None = None) -> list[Attempt]:
    query, args = "SELECT * FROM attempts", ()
    if run_id is not None:
        query, args = query + " WHERE run_id = ?", (run_id,)  # type: ignore[assignment]
    return [Attempt(**dict(r)) for r in conn.execute(query + " ORDER BY id", args)]


def requeue_unfinished(c: sqlite3.Connection, run_ids: list[int] | None = None) -> int:
    """Runs left 'running' or 'error' by a killed driver or a lost worker go back to
    'pending', except those a live lease says a batch is still working on."""
    held = [lease.run_id for lease in live(c)]
    where = f"status IN ('running', 'error') AND id NOT IN ({','.join('?' * len(held))})"
    args: list[Any] = list(held)
    if run_ids is not None:
        where += f" AND id IN ({','.join('?' * len(run_ids))})"
        args += list(run_ids)
    return int(c.execute(f"UPDATE runs SET status = 'pending' WHERE {where}", args).rowcount)


class Heartbeat:
    """A daemon thread renewing ``owner``'s leases every ``lease_s / 6`` seconds, on its own
    connection to the store's database. A renewal that fails (the database busy for longer
    than its 30 s wait) is retried at the next beat; ``failures`` counts them."""

    def __init__(self, db: Path, owner: Owner, lease_s: float) -> None:
        self.db, self.owner, self.lease_s = db, owner, lease_s
        self.interval = max(lease_s / HEARTBEATS_PER_LEASE, 0.05)
        self.failures = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="lease-heartbeat", daemon=True)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _beat(self) -> None:
        conn = connect(self.db)
        try:
            while not self._stop.wait(self.interval):
                try:
                    renew(conn, self.owner, self.lease_s)
                except sqlite3.Error:
                    self.failures += 1
        finally:
            conn.close()
