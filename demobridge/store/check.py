"""``demobridge store check``: everything wrong with a project store, each named.

The database (SQLite's own check: a truncated or overwritten file), every run folder the
database lists (missing, a recorded file missing or with another sha256 than the one recorded
when the run was), every demo file (its recorded sha256), every dataset holding episodes
(missing on disk), and run folders under ``runs/`` the database does not list. With the
database unusable, the run folders under ``runs/`` are checked against their own manifests.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import demobridge.store.manifest as manifest
from demobridge.store.rows import STORE_FILE, DamagedStoreError, RunRow, StoreError, file_sha256
from demobridge.store.store import Store


@dataclass(frozen=True)
class Problem:
    where: str  # "database", "run 12", "demo 3", "dataset 1", "runs/000012"
    what: str

    def __str__(self) -> str:
        return f"{self.where}: {self.what}"


def _shown(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def folder_problems(folder: Path, recorded: dict[str, str], root: Path) -> list[str]:
    """What differs between a run folder and the file hashes recorded for it."""
    if not folder.is_dir():
        return [f"folder {_shown(folder, root)} missing"]
    out = []
    for name, sha in sorted(recorded.items()):
        path = folder / name
        if not path.is_file():
            out.append(f"{name} missing from {_shown(folder, root)}")
        elif file_sha256(path) != sha:
            out.append(f"{name} sha256 differs from the recorded one")
    return out


def run_problems(store: Store, run: RunRow) -> list[str]:
    """What is wrong with a run's folder. A run recorded before file hashes were (no
    ``run_files`` rows) is checked for its folder and, if validated, its rollout only."""
    if not run.run_dir:
        return []
    folder = Path(run.run_dir)
    recorded = manifest.recorded_files(store.conn, run.id)
    if recorded:
        return folder_problems(folder, recorded, store.root)
    if run.status == "validated" and not (folder / "rollout.npz").is_file():
        if not folder.is_dir():
            return [f"folder {_shown(folder, store.root)} missing"]
        return [f"rollout.npz missing from {_shown(folder, store.root)}"]
    return []


def check_store(root: Path) -> list[Problem]:
    root = Path(root).resolve()
    try:
        store = Store.open(root)
    except DamagedStoreError as exc:
        return [Problem("database", exc.reason), *_check_manifests(root, None)]
    except StoreError as exc:
        if not (root / STORE_FILE).exists() and (root / "runs").is_dir():
            problems = [Problem("database", f"{STORE_FILE} missing")]
            return problems + _check_manifests(root, None)
        return [Problem("database", str(exc))]
    with store:
        problems = []
        listed = set()
        for run in store.runs():
            listed.add(Path(str(run.run_dir)).resolve() if run.run_dir else None)
            problems += [Problem(f"run {run.id}", p) for p in run_problems(store, run)]
        for demo in store.demos():
            path = Path(demo["path"])
            where = f"demo {demo['id']} ({demo['name']})"
            if not path.is_file():
                problems.append(Problem(where, f"file {_shown(path, root)} missing"))
            elif file_sha256(path) != demo["sha256"]:
                problems.append(Problem(where, "file sha256 differs from the recorded one"))
        for d in store.datasets():
            if d.episodes and not (Path(d.root) / "meta" / "info.json").is_file():
                problems.append(Problem(f"dataset {d.id} ({d.repo_id})",
                                        f"{d.episodes} episode(s) recorded, folder {d.root} "
                                        "missing"))  # fmt: skip
        return problems + _check_manifests(root, listed)


def _check_manifests(root: Path, listed: set[Path | None] | None) -> list[Problem]:
    """Run folders under ``runs/`` the database does not list (all of them when it is
    unusable): checked against their own manifests."""
    problems = []
    runs = root / "runs"
    for folder in sorted(runs.iterdir()) if runs.is_dir() else []:
        if not folder.is_dir() or (listed is not None and folder.resolve() in listed):
            continue
        data = manifest.read(folder)
        where = _shown(folder, root)
        if data is None:
            if listed is not None:
                problems.append(Problem(where, "a run folder the database does not list"))
            continue
        recorded = {name: f["sha256"] for name, f in data["files"].items()}
        if listed is not None:
            problems.append(
                Problem(where, f"run {data['run']['id']}'s folder, not in the database")
            )
        problems += [Problem(f"run {data['run']['id']}", p) for p in
                     folder_problems(folder, recorded, root)]  # fmt: skip
    return problems
