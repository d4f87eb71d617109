"""Where each episode came from, kept where LeRobot keeps episodes, and re-attached after edits.

Every exported episode gets one provenance record (a JSON object)::

    episode_index     LeRobot's episode index
    fingerprint       sha256 of the rollout's env id, initial physics state and actions
    frames_sha256     sha256 of the episode's observation.state and action columns as stored
                      (float32): recomputable from any copy of the episode's frames
    source            the run folder the rollout was loaded from (None for in-memory rollouts)
    env_id, env_kwargs, reset_seed, reset_options, task_description, object_names
    initial_physics   the MuJoCo integration state after reset (for exact replay)
    phase_names, phase   the phase of every frame (indices into phase_names)
    num_frames
    provenance        the rollout's own provenance: source demo, seed, planner config, ...

It is written twice: as the column ``demobridge/provenance`` of LeRobot's own per-episode
table (``meta/episodes/chunk-*/file-*.parquet``, read back by LeRobot as
``dataset.meta.episodes[i]["demobridge/provenance"]``), and as the JSON-lines file
``meta/demobridge_provenance.jsonl``, one record per line in episode order. Both are written
after the episode is finalized, inside the export journal.

What LeRobot 0.6.1's editing tools keep: the feature edits (``add_features``,
``remove_feature``, ``modify_features``) and ``merge`` copy the episode table with every
column, so the column survives them. ``delete_episodes`` and ``split`` rebuild each row of
the table from a fixed list of keys (index, tasks, length, file locations, stats), and every
tool that writes a new dataset folder leaves our JSON-lines file behind: LeRobot has no
per-episode field that those two keep. :func:`reattach_provenance` therefore matches the
edited dataset's episodes to the records of the dataset they came from by ``frames_sha256``
(LeRobot copies frames unchanged) and writes the records back with the new episode indices.
``lerobot-edit-dataset`` editing in place leaves the original at ``<root>_old``, which is
searched without being named.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from export import journal
from export.errors import ExportError
from retarget.rollout import Rollout

PROVENANCE_FILE = "meta/demobridge_provenance.jsonl"
COLUMN = "demobridge/provenance"
_EPISODES = Path("meta") / "episodes"
_DATA = Path("data")
_FRAME_COLUMNS = ("observation.state", "action")
BACKUP_SUFFIX = "_old"  # lerobot-edit-dataset's backup of a dataset it edited in place


class ProvenanceError(ExportError, ValueError):
    """Episodes whose provenance cannot be found (the message names them and where it looked)."""


def fingerprint(rollout: Rollout) -> str:
    """A content hash that identifies a rollout (used to skip re-exports on resume)."""
    h = hashlib.sha256(rollout.env_id.encode())
    h.update(np.ascontiguousarray(rollout.physics[0], dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(rollout.actions, dtype=np.float64).tobytes())
    return h.hexdigest()


def frames_sha256(state: NDArray[Any], action: NDArray[Any]) -> str:
    """The hash of an episode's ``observation.state`` (N, 8) and ``action`` (N, A) frames."""
    h = hashlib.sha256()
    for column in (state, action):
        h.update(np.ascontiguousarray(column, dtype=np.float32).tobytes())
    return h.hexdigest()


def episode_record(
    rollout: Rollout, episode_index: int, source: str | None, frames_key: str
) -> dict[str, Any]:
    return {
        "episode_index": episode_index,
        "fingerprint": fingerprint(rollout),
        "frames_sha256": frames_key,
        "source": source,
        "env_id": rollout.env_id,
        "env_kwargs": rollout.env_kwargs,
        "reset_seed": rollout.reset_seed,
        "reset_options": rollout.reset_options,
        "task_description": rollout.task_description,
        "object_names": list(rollout.object_names),
        "initial_physics": rollout.physics[0].tolist(),
        "phase_names": list(rollout.phase_names),
        "phase": rollout.phase.tolist(),
        "num_frames": rollout.num_steps,
        "provenance": rollout.provenance,
    }


# ------------------------------------------------------------------------------------- reading
def load_provenance(root: str | Path) -> list[dict[str, Any]]:
    """The provenance records of a DemoBridge dataset, in episode order (read-only).

    Reads the JSON-lines file, which lists exactly the committed episodes (it is appended
    last), and LeRobot's episode table when that file is gone (a dataset a LeRobot tool wrote
    to a new folder); ``[]`` for a dataset with neither (e.g. after ``lerobot-edit-dataset
    delete_episodes``: see :func:`reattach_provenance`).
    """
    root = Path(root)
    path = root / PROVENANCE_FILE
    if path.is_file():
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return _column_records(root) or []


def missing_provenance(root: str | Path) -> list[int]:
    """The episodes of the dataset at ``root`` that have no matching provenance record: none
    for a dataset as DemoBridge wrote it, some or all for one that LeRobot's tools edited."""
    root = Path(root)
    keys = _dataset_frame_keys(root)
    have = {r.get("episode_index"): r.get("frames_sha256") for r in load_provenance(root)}
    # a record from before frames_sha256 cannot be checked: its index is taken on trust
    return [ep for ep, key in keys.items() if ep not in have or have[ep] not in (None, key)]


def _column_records(root: Path) -> list[dict[str, Any]] | None:
    files = _episode_files(root)
    try:
        if not files or not all(COLUMN in pq.read_schema(f).names for f in files):
            return None
        tables = [pq.read_table(f, columns=["episode_index", COLUMN]).to_pydict() for f in files]
    except (OSError, pa.ArrowException):  # a file a writer has not closed yet
        return None
    by_index: dict[int, dict[str, Any]] = {}
    for table in tables:
        for ep, text in zip(table["episode_index"], table[COLUMN], strict=True):
            if text:
                by_index[int(ep)] = {**json.loads(text), "episode_index": int(ep)}
    return [by_index[ep] for ep in sorted(by_index)]


# ------------------------------------------------------------------------------------- writing
def record_episode(root: Path, record: dict[str, Any]) -> None:
    """Write one new episode's record to the episode table and append it to the JSON lines.

    Runs inside the export journal: a kill part-way is rolled back with the episode.
    """
    _write_column(root, {int(record["episode_index"]): record})
    with open(root / PROVENANCE_FILE, "a") as f:
        f.write(json.dumps(record, allow_nan=False) + "\n")
        f.flush()
        os.fsync(f.fileno())


def reattach_provenance(
    root: str | Path, origins: Iterable[str | Path] = ()
) -> list[dict[str, Any]]:
    """Give every episode of a dataset that LeRobot's tools edited its provenance back.

    Each episode is matched by its frames (``frames_sha256``) against the records of the
    datasets in ``origins`` (the datasets it was edited from), of ``root`` itself and of
    ``<root>_old``; the records are rewritten with the episode's new index, and with
    ``reattached_from`` naming the origin. Returns the records in episode order.

    Raises ``ProvenanceError``, before writing anything, if an episode matches no record.
    """
    root = Path(root)
    searched = [root, root.with_name(root.name + BACKUP_SUFFIX), *(Path(o) for o in origins)]
    candidates: dict[str, tuple[dict[str, Any], Path]] = {}
    for origin in searched:
        if origin.is_dir():
            for rec in load_provenance(origin):
                if rec.get("frames_sha256"):
                    candidates.setdefault(rec["frames_sha256"], (rec, origin))
    keys = _dataset_frame_keys(root)
    unmatched = [ep for ep, key in keys.items() if key not in candidates]
    if unmatched:
        raise ProvenanceError(
            f"{root}: no provenance for episode(s) {_ranges(unmatched)} of {len(keys)}; "
            f"searched {', '.join(str(p) for p in searched)}; pass the dataset it was edited "
            "from as an origin"
        )
    records = []
    for ep, key in keys.items():
        rec, origin = candidates[key]
        rec = {**rec, "episode_index": ep}
        if origin != root:
            rec["reattached_from"] = str(origin)
        records.append(rec)
    journal.recover(root)
    journal.begin(root)  # all files or none: the episode table must keep one schema
    try:
        _write_column(root, {r["episode_index"]: r for r in records})
        with open(root / PROVENANCE_FILE, "w") as f:
            f.writelines(json.dumps(r, allow_nan=False) + "\n" for r in records)
            f.flush()
            os.fsync(f.fileno())
        journal.commit(root)
    except BaseException:
        journal.recover(root)
        raise
    return records


def _write_column(root: Path, records: dict[int, dict[str, Any]]) -> None:
    """Set ``COLUMN`` for ``records`` in the episode table; every file gets the column (a
    missing value is null), since LeRobot loads the files as one table of one schema. Runs
    inside the export journal, which keeps a copy of each file it rewrites."""
    for path in _episode_files(root):
        table = pq.read_table(path)
        eps = [int(e) for e in table.column("episode_index").to_pylist()]
        has = COLUMN in table.schema.names
        if has and not any(e in records for e in eps):
            continue
        old = table.column(COLUMN).to_pylist() if has else [None] * len(eps)
        values = [
            json.dumps({k: v for k, v in records[e].items() if k != "episode_index"})
            if e in records
            else o
            for e, o in zip(eps, old, strict=True)
        ]
        column = pa.array(values, type=pa.string())
        if has:
            table = table.set_column(table.schema.get_field_index(COLUMN), COLUMN, column)
        else:
            table = table.append_column(COLUMN, column)
        journal.protect(root, [path])
        tmp = path.with_name(path.name + ".tmp")
        pq.write_table(table, tmp, compression="snappy")
        os.replace(tmp, path)


# ---------------------------------------------------------------------------- dataset contents
def _episode_files(root: Path) -> list[Path]:
    return sorted((root / _EPISODES).glob("*/*.parquet"))


def _dataset_frame_keys(root: Path) -> dict[int, str]:
    """``frames_sha256`` of every episode in the dataset's data files, by episode index."""
    tables = [
        pq.read_table(path, columns=["episode_index", "frame_index", *_FRAME_COLUMNS])
        for path in sorted((root / _DATA).glob("*/*.parquet"))
    ]
    if not tables:
        return {}
    table = pa.concat_tables(tables)
    episode = table.column("episode_index").to_numpy()
    order = np.lexsort((table.column("frame_index").to_numpy(), episode))
    state, action = (_matrix(table.column(c))[order] for c in _FRAME_COLUMNS)
    episode = episode[order]
    keys = {}
    for ep in np.unique(episode):
        rows = episode == ep
        keys[int(ep)] = frames_sha256(state[rows], action[rows])
    return keys


def _matrix(column: pa.ChunkedArray) -> NDArray[np.float32]:
    """A column of equal-length float lists as an (N, width) float32 array, without Python
    lists (a large dataset is hashed on every resume)."""
    lists = column.combine_chunks()
    values = np.asarray(lists.flatten().to_numpy(zero_copy_only=False), dtype=np.float32)
    return values.reshape(len(lists), -1) if len(lists) else values.reshape(0, 0)


def _ranges(indices: Sequence[int]) -> str:
    shown = ", ".join(str(i) for i in indices[:10])
    return shown + (f" (and {len(indices) - 10} more)" if len(indices) > 10 else "")
