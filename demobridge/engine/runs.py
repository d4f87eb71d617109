"""Store runs as jobs: what ``store rerun``, ``store retry-failed`` and ``augment`` execute.

A run's job is rebuilt from the store alone: the scene (a built-in task's env, or the scene
spec with the demo's own goal), the demo file, the demo's extra env kwargs (an augmentation
variant's), the seed and the config the run was recorded with.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from demobridge.engine.jobs import Job
from demobridge.store import RunRow, Store
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError
from retarget.coordinator.config import CoordinatorConfig
from retarget.planner import PlannerConfig
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID


def load_config(planner: Path | None = None, coordinator: Path | None = None) -> dict[str, Any]:
    """The run config from YAML files (the project's defaults where not given)."""
    return {
        "planner": asdict(PlannerConfig.load(planner)),
        "coordinator": asdict(CoordinatorConfig.load(coordinator)),
    }


def env_kwargs_of(store: Store, run: RunRow) -> dict[str, Any]:
    kwargs: dict[str, Any] = dict(RETARGET_ENV_KWARGS)
    if run.env_id == SCENE_ENV_ID:
        if not run.spec_path:
            raise DemoBridgeError(f"run {run.id}: its scene {run.scene!r} has no spec file")
        kwargs.update(scene=run.spec_path, demo=run.demo_path)
    row = store.conn.execute("SELECT params FROM demos WHERE id = ?", (run.demo_id,)).fetchone()
    kwargs.update(json.loads(row["params"]).get("env_kwargs", {}))
    return kwargs


def job_for(
    store: Store,
    run: RunRow,
    cameras: tuple[str, ...] = (),
    image_size: tuple[int, int] = (224, 224),
) -> Job:
    path = Path(run.demo_path)
    if not path.is_file():
        raise DemoBridgeError(f"run {run.id}: its demo file {path} is missing")
    return Job(
        run.id, run.env_id, env_kwargs_of(store, run), load_demo(path), run.seed, run.config,
        tuple(cameras), image_size, label=run.demo,
    )  # fmt: skip


def new_runs(
    store: Store,
    runs: list[RunRow],
    config: dict[str, Any],
    seed: int | None = None,
) -> list[int]:
    """A new run per given run: its demo again with ``config`` and ``seed`` (default: the
    run's seed, or the next seed when the config is the one it already ran with)."""
    from demobridge.store import config_hash

    digest = config_hash(config)
    ids = []
    for run in runs:
        run_seed = seed if seed is not None else run.seed + int(digest == run.config_hash)
        run_id, _ = store.add_run(run.demo_id, run.kind, run_seed, config)
        ids.append(run_id)
    return ids
