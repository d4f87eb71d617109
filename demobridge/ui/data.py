"""What the pages show, read from the store and the run folders as plain JSON-ready dicts.

Every function takes an open :class:`~demobridge.store.Store` (the server opens a read-only
connection per request) and reads; nothing here writes or builds a model. File links point
at the server's ``/files/...`` routes, which resolve each name inside its folder again.
"""

from __future__ import annotations

import sqlite3
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from demobridge.store import RunRow, Store, StoreError
from demobridge.store.store import STORE_FILE
from demobridge_env.errors import DemoBridgeError, ResourceLimitError
from demobridge_env.json_safe import read_json_file

RUN_FILES = ("rollout.mp4", "report.json", "rollout.npz", "trajectory.npz", "demo.npz", "run.rrd")
DEMO_FILES = ("overlay.mp4", "perception.json", "scene.yaml")  # beside a perceived demo.npz
PLOT_POINTS = 400
SCENE_VIEWS = "ui/scenes"  # rendered scene views, under the store folder


def open_read(root: Path) -> Store:
    """The store at ``root`` through a read-only connection (WAL: beside the batch writer)."""
    db = root / STORE_FILE
    if not db.is_file():
        raise StoreError(f"{root} is not a DemoBridge project store (it has no {STORE_FILE})")
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30.0)
    conn.row_factory = sqlite3.Row
    return Store(root, conn)


def run_summary(run: RunRow) -> dict[str, Any]:
    return {
        "id": run.id,
        "demo_id": run.demo_id,
        "demo": run.demo,
        "scene": run.scene,
        "kind": run.kind,
        "seed": run.seed,
        "status": run.status,
        "stage": run.stage,
        "failure": run.failure,
        "attempts": run.attempts,
        "rejected": run.rejected,
        "config_hash": run.config_hash,
        "created": run.created,
        "finished": run.finished,
        "total_s": run.times.get("total"),
    }


def runs(store: Store, status: str | None = None, scene: str | None = None) -> list[dict]:
    return [run_summary(r) for r in store.runs(status=status, scene=scene)]


def scenes(store: Store) -> list[dict[str, Any]]:
    all_runs = store.runs()
    out = []
    for scene in store.scenes():
        name = scene["name"]
        demos = [d for d in store.demos(name)]
        scene_runs = [r for r in all_runs if r.scene == name]
        view = store.root / SCENE_VIEWS / f"{name}.png"
        poster = next((r.id for r in scene_runs if _has(r, "rollout.mp4")), None)
        out.append(
            {
                "id": int(scene["id"]),
                "name": name,
                "env_id": scene["env_id"],
                "spec_path": scene["spec_path"],
                "view": f"/files/store/{SCENE_VIEWS}/{name}.png" if view.is_file() else None,
                "video": f"/files/runs/{poster}/rollout.mp4" if poster is not None else None,
                "demos": [
                    {
                        "id": int(d["id"]),
                        "name": d["name"],
                        "kind": d["kind"],
                        "runs": [run_summary(r) for r in scene_runs if r.demo_id == d["id"]],
                    }
                    for d in demos
                ],
            }
        )
    return out


def _has(run: RunRow, name: str) -> bool:
    return run.run_dir is not None and (Path(run.run_dir) / name).is_file()


def read_report(run: RunRow) -> dict[str, Any] | None:
    if run.run_dir is None:
        return None
    path = Path(run.run_dir) / "report.json"
    try:
        data = read_json_file(path, "run report")
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError, ResourceLimitError) as exc:
        raise DemoBridgeError(f"run {run.id}: {path} is not readable JSON ({exc})") from None
    return data if isinstance(data, dict) else None


def run_detail(store: Store, run_id: int) -> dict[str, Any]:
    run = store.run(run_id)
    files = {n: f"/files/runs/{run.id}/{n}" for n in RUN_FILES if _has(run, n)}
    episodes = [
        {"dataset_id": int(e["dataset_id"]), "episode_index": int(e["episode_index"])}
        for e in store.episodes()
        if int(e["run_id"]) == run.id
    ]
    return {
        **run_summary(run),
        "row": {k: v for k, v in asdict(run).items() if k != "config"},
        "config": run.config,
        "times": run.times,
        "run_dir": run.run_dir,
        "files": files,
        "report": read_report(run),
        "episodes": episodes,
    }


def _thin(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, PLOT_POINTS)).round().astype(int))


def _series(x: np.ndarray, valid: np.ndarray, idx: np.ndarray) -> list[float | None]:
    """``x[idx]`` rounded to 0.1 mm, None where the track is invalid (a gap in the plot)."""
    pairs = zip(x[idx], valid[idx], strict=True)
    return [round(float(v), 4) if ok and np.isfinite(v) else None for v, ok in pairs]


def demo_files(row: Any) -> dict[str, Path]:
    """The perception outputs (:data:`DEMO_FILES`) beside a demo's file, or beside the file
    it was registered from (``store add-demo`` copies a demo into ``demos/``)."""
    folders = [Path(row["path"]).parent]
    source = row["source"]
    if source and Path(source).is_file():
        folders.append(Path(source).parent)
    found: dict[str, Path] = {}
    for folder in folders:
        for name in DEMO_FILES:
            if name not in found and (folder / name).is_file():
                found[name] = folder
    return found


def demo_detail(store: Store, demo_id: int) -> dict[str, Any]:
    from demobridge_env.demo_io import load_demo

    row = next((d for d in store.demos() if int(d["id"]) == demo_id), None)
    if row is None:
        raise StoreError(f"no demo {demo_id} in the store at {store.root}")
    path = Path(row["path"])
    demo_runs = [r for r in store.runs() if r.demo_id == demo_id]
    info: dict[str, Any] = {
        "id": demo_id,
        "name": row["name"],
        "kind": row["kind"],
        "scene": row["scene"],
        "path": str(path),
        "source": row["source"],
        "runs": [run_summary(r) for r in demo_runs],
        "files": {n: f"/files/demos/{demo_id}/{n}" for n in demo_files(row)},
    }
    demo = load_demo(path)
    idx = _thin(demo.num_frames)
    tracks: dict[str, Any] = {}
    for axis, k in (("x", 0), ("y", 1), ("z", 2)):
        tracks[f"wrist {axis}"] = _series(demo.wrist_pose[:, k], demo.hand_valid, idx)
        for name, poses in demo.object_poses.items():
            tracks[f"{name} {axis}"] = _series(poses[:, k], demo.object_valid[name], idx)
    info["t"] = [round(float(v), 4) for v in demo.t[idx]]
    info["tracks"] = tracks
    info["objects"] = sorted(demo.object_poses)
    info["fps"] = demo.fps
    info["frames"] = demo.num_frames
    info["holds"] = _holds(demo_runs, demo.t)
    return info


def _holds(demo_runs: list[RunRow], t: np.ndarray) -> dict[str, Any]:
    """The holds the latest run with a report detected, as demo frames and times."""
    for run in sorted(demo_runs, key=lambda r: r.id, reverse=True):
        report = read_report(run)
        holds = (report or {}).get("events", {}).get("holds")
        if isinstance(holds, list):
            last = len(t) - 1
            return {
                "run_id": run.id,
                "holds": [
                    {
                        "object": h.get("object"),
                        "grasp_frame": int(h["grasp_frame"]),
                        "release_frame": int(h["release_frame"]),
                        "grasp_t": float(t[min(int(h["grasp_frame"]), last)]),
                        "release_t": float(t[min(int(h["release_frame"]), last)]),
                    }
                    for h in holds
                ],
            }
    return {"run_id": None, "holds": []}


def datasets(store: Store) -> list[dict[str, Any]]:
    return [asdict(d) for d in store.datasets()]


def dataset_detail(store: Store, dataset_id: int) -> dict[str, Any]:
    ds = store.dataset(dataset_id)
    by_id = {r.id: r for r in store.runs()}
    exported = store.exported_runs(dataset_id)
    pending = [
        r.id
        for r in by_id.values()
        if r.status == "validated" and not r.rejected and r.id not in exported
    ]
    episodes = []
    for e in store.episodes(dataset_id):
        run = by_id.get(int(e["run_id"]))
        episodes.append(
            {
                "episode_index": int(e["episode_index"]),
                "run_id": int(e["run_id"]),
                "fingerprint": e["fingerprint"],
                "created": e["created"],
                "run": run_summary(run) if run else None,
            }
        )
    return {**asdict(ds), "episodes_list": episodes, "not_exported": pending}
