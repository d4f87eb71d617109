"""What the kill tests share: finding Ray's worker processes, and checking that a store's
validated runs are the dataset's episodes, each exactly once."""

from __future__ import annotations

from pathlib import Path

import psutil

from demobridge.store import Store
from export.provenance import load_provenance


def ray_workers() -> list[psutil.Process]:
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        if " ".join(proc.info["cmdline"] or []).startswith("ray::Worker"):
            found.append(proc)
    return found


def check_exactly_once(project: Path, dataset: Path, repo_id: str = "demobridge/mug_on_plate"):
    """Every validated run of the store at ``project`` is one episode of ``dataset``, in the
    store's records, in the dataset's provenance and in LeRobot's own episode count."""
    with Store.open(project) as store:
        validated = {r.id for r in store.runs() if r.status == "validated"}
        assert {int(e["run_id"]) for e in store.episodes()} == validated  # none lost
    records = load_provenance(dataset)
    assert len(records) == len(validated)  # none twice
    assert len({r["fingerprint"] for r in records}) == len(records)
    assert sorted(int(r["episode_index"]) for r in records) == list(range(len(records)))
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    assert LeRobotDataset(repo_id, root=dataset).num_episodes == len(validated)
