"""Where each episode came from: a JSON-lines sidecar beside LeRobot's own metadata.

LeRobot's episode table has a fixed schema, so per-episode provenance lives in
``<root>/meta/demobridge_provenance.jsonl``, one JSON object per episode in episode order:

    episode_index     LeRobot's episode index
    fingerprint       sha256 of the rollout's env id, initial physics state and actions
    source            the run folder the rollout was loaded from (None for in-memory rollouts)
    env_id, env_kwargs, reset_seed, reset_options, task_description, object_names
    initial_physics   the MuJoCo integration state after reset (for exact replay)
    phase_names, phase   the phase of every frame (indices into phase_names)
    num_frames
    provenance        the rollout's own provenance: source demo, seed, planner config, ...

A record is appended after each episode is finalized, inside the export journal, so the file
never lists an episode that is not in the dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from retarget.rollout import Rollout

PROVENANCE_FILE = "meta/demobridge_provenance.jsonl"


def fingerprint(rollout: Rollout) -> str:
    """A content hash that identifies a rollout (used to skip re-exports on resume)."""
    h = hashlib.sha256(rollout.env_id.encode())
    h.update(np.ascontiguousarray(rollout.physics[0], dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(rollout.actions, dtype=np.float64).tobytes())
    return h.hexdigest()


def episode_record(rollout: Rollout, episode_index: int, source: str | None) -> dict[str, Any]:
    return {
        "episode_index": episode_index,
        "fingerprint": fingerprint(rollout),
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


def load_provenance(root: str | Path) -> list[dict[str, Any]]:
    """The provenance records of a dataset exported by DemoBridge, in episode order."""
    path = Path(root) / PROVENANCE_FILE
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_provenance(root: Path, record: dict[str, Any]) -> None:
    """Append one record (a torn line from a kill is rolled back by the export journal)."""
    with open(root / PROVENANCE_FILE, "a") as f:
        f.write(json.dumps(record, allow_nan=False) + "\n")
        f.flush()
        os.fsync(f.fileno())
