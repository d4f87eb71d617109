"""What each button runs: the argv lists of the ``demobridge`` commands behind the pages.

Every value that reaches a command line comes from the store (a run id, a folder it
records), from a name checked by :func:`~demobridge.ui.paths.check_name`, or from a config
file chosen among those :func:`config_files` lists; nothing typed into a page is passed
through unchecked, and no shell ever parses these lists.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from demobridge.store import RunRow
from demobridge.ui.jobs import demobridge_argv
from demobridge.ui.paths import PathRefused, check_name
from demobridge_env.paths import configs_dir

CONFIG_KINDS = ("planner", "coordinator")
STORE_CONFIGS = "configs"  # the store folder's own config files: configs/<kind>-<name>.yaml
DATASETS = "datasets"  # datasets made from the UI: datasets/<name>/
MAX_CONFIG_BYTES = 256 * 1024


def config_files(store_root: Path) -> list[dict[str, str]]:
    """The planner and coordinator configs a rerun may use: the project's defaults, and the
    store's own ``configs/planner-*.yaml`` and ``configs/coordinator-*.yaml``."""
    out = []
    for kind in CONFIG_KINDS:
        default = configs_dir() / f"{kind}.yaml"
        if default.is_file():
            out.append({"kind": kind, "id": f"default:{kind}", "label": f"{kind}.yaml (default)"})
        folder = store_root / STORE_CONFIGS
        for path in sorted(folder.glob(f"{kind}-*.yaml")) if folder.is_dir() else []:
            out.append({"kind": kind, "id": f"store:{path.name}", "label": path.name})
    return out


def config_path(store_root: Path, kind: str, config_id: str | None) -> Path | None:
    """The file a ``config_files`` id names (None: the default)."""
    if not config_id or config_id == f"default:{kind}":
        return None
    source, _, name = config_id.partition(":")
    if source != "store" or not name.startswith(f"{kind}-"):
        raise PathRefused(f"unknown {kind} config {config_id!r}; pick one the page lists")
    path = store_root / STORE_CONFIGS / check_name(name, "config file name")
    if not path.is_file():
        raise PathRefused(f"no {kind} config {name!r} in {store_root / STORE_CONFIGS}")
    return path


def save_config(store_root: Path, kind: str, name: str, text: str) -> Path:
    if kind not in CONFIG_KINDS:
        raise PathRefused(f"unknown config kind {kind!r}; valid: {', '.join(CONFIG_KINDS)}")
    if len(text.encode()) > MAX_CONFIG_BYTES:
        raise PathRefused(f"a config file is at most {MAX_CONFIG_BYTES // 1024} KiB")
    folder = store_root / STORE_CONFIGS
    folder.mkdir(exist_ok=True)
    path = folder / f"{kind}-{check_name(name, 'config name').removesuffix('.yaml')}.yaml"
    path.write_text(text)
    return path


def _store(store_root: Path) -> list[str]:
    return ["--store", str(store_root)]


def rerun(
    store_root: Path, run: RunRow, planner: Path | None, coordinator: Path | None,
    seed: int | None,
) -> list[str]:  # fmt: skip
    argv = ["store", "rerun", str(run.id), *_store(store_root), "--json"]
    if planner is not None:
        argv += ["--planner-config", str(planner)]
    if coordinator is not None:
        argv += ["--coordinator-config", str(coordinator)]
    if seed is not None:
        argv += ["--seed", str(int(seed))]
    return demobridge_argv(*argv)


def reject(store_root: Path, run: RunRow, undo: bool) -> list[str]:
    argv = ["store", "reject", str(run.id), *_store(store_root)]
    return demobridge_argv(*argv, *(["--undo"] if undo else []))


def export(
    store_root: Path, root: Path, repo_id: str, cameras: list[str], runs: list[int] | None
) -> list[str]:
    argv = ["store", "export", "--root", str(root), "--repo-id", repo_id,
            "--cameras", ",".join(cameras), *_store(store_root)]  # fmt: skip
    if runs:
        argv += ["--runs", *(str(int(r)) for r in runs)]
    return demobridge_argv(*argv)


def new_dataset_root(store_root: Path, name: str) -> tuple[Path, str]:
    """The folder and repo id of a dataset the UI makes, from its (checked) name."""
    name = check_name(name, "dataset name")
    return store_root / DATASETS / name, f"demobridge/{name}"


def recording_view(run: RunRow) -> list[str]:
    """``demobridge view RUN_DIR``: the run as a Rerun recording (``run.rrd``)."""
    return demobridge_argv("view", str(run.run_dir))


def render_video(run: RunRow) -> list[str]:
    return [sys.executable, "-m", "demobridge.ui.render", "rollout", str(run.run_dir)]


def render_scene(scene: Any, out: Path) -> list[str]:
    argv = [sys.executable, "-m", "demobridge.ui.render", "scene", "--env-id", scene["env_id"],
            "--out", str(out)]  # fmt: skip
    return argv + (["--spec", scene["spec_path"]] if scene["spec_path"] else [])


def perceive(args: list[str]) -> list[str]:
    return demobridge_argv(*args)


def add_demo(store_root: Path, scene_yaml: Path, demo: Path, name: str) -> list[str]:
    return demobridge_argv(
        "store", "add-demo", "--scene", str(scene_yaml), "--demo", str(demo),
        "--name", check_name(name, "demo name"), *_store(store_root),
    )  # fmt: skip


def retarget_demo(store_root: Path, demo: Any, scene: Any, out: Path) -> list[str]:
    """A first run of a demo with no run yet: ``demobridge retarget ... --store``. A scene
    spec's robot goes where the demonstrated paths need it, unless the spec places it."""
    where = ["--task", scene["name"]]
    if scene["spec_path"]:  # its video comes from demobridge.ui.render (it may lack "front")
        where = ["--scene", scene["spec_path"], "--place-robot", "auto", "--no-video"]
    argv = ["retarget", *where, "--demo", demo["path"], "--out", str(out), "--json"]
    return demobridge_argv(*argv, *_store(store_root))
