"""The project store's value types and helpers: row dataclasses, hashes, finding a store."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demobridge_env.errors import DemoBridgeError

STORE_FILE = "demobridge.db"
STATUSES = ("pending", "running", "validated", "failed", "error")
FINISHED = ("validated", "failed")
RUN_KINDS = ("retarget", "augment")


class StoreError(DemoBridgeError):
    """The project store cannot be used as asked (not a store, newer schema, missing data)."""


class DamagedStoreError(StoreError):
    """The store's database file is damaged (truncated, overwritten): ``reason`` says how."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


def config_hash(config: dict[str, Any]) -> str:
    text = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def find_store(start: Path | None = None) -> Path | None:
    """The project folder holding ``start`` (default: the working directory), or None."""
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / STORE_FILE).is_file():
            return folder
    return None


@dataclass(frozen=True)
class RunRow:
    id: int
    demo_id: int
    demo: str
    demo_path: str
    scene: str
    env_id: str
    spec_path: str | None
    kind: str
    seed: int
    config_hash: str
    config: dict[str, Any]
    status: str
    stage: str | None
    failure: str | None
    attempts: int | None
    times: dict[str, float]
    run_dir: str | None
    rejected: bool
    tries: int
    worker: str | None
    created: float
    started: float | None
    finished: float | None


@dataclass(frozen=True)
class DatasetRow:
    id: int
    repo_id: str
    root: str
    cameras: list[str]
    image_size: list[int]
    episodes: int


def run_row(row: sqlite3.Row) -> RunRow:
    return RunRow(
        id=int(row["id"]), demo_id=int(row["demo_id"]), demo=row["demo"],
        demo_path=row["demo_path"], scene=row["scene"], env_id=row["env_id"],
        spec_path=row["spec_path"], kind=row["kind"], seed=int(row["seed"]),
        config_hash=row["config_hash"], config=json.loads(row["config"]), status=row["status"],
        stage=row["stage"], failure=row["failure"], attempts=row["attempts"],
        times=json.loads(row["times"]), run_dir=row["run_dir"], rejected=bool(row["rejected"]),
        tries=int(row["tries"]), worker=row["worker"], created=float(row["created"]),
        started=row["started"], finished=row["finished"],
    )  # fmt: skip
