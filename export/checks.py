"""The export's checks, all made before anything is written: the rollouts (validated, one
control rate, known cameras, one object set), pre-rendered frames, and the dataset root (new,
or a compatible dataset to resume, with its provenance).

``prepare`` runs them all for :func:`export.lerobot_writer.export_rollouts`;
``check_export`` is the same without writing, for an export made in several calls.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import cast

import numpy as np
from lerobot.utils.constants import DEFAULT_FEATURES

from demobridge_env.env import DemoBridgeEnv
from export import journal
from export.errors import (
    DatasetExistsError,
    ExportError,
    IncompatibleDatasetError,
    NoRolloutsError,
    NotValidatedError,
    UnknownCameraError,
)
from export.features import FeatureSpec
from export.provenance import ProvenanceError, missing_provenance, reattach_provenance
from retarget.rollout import Rollout

DEFAULT_IMAGE_SIZE = (224, 224)
INFO = Path("meta") / "info.json"


def rollout_names(rollouts: Sequence[Rollout], sources: Sequence[str | None] | None) -> list[str]:
    if sources is not None and len(sources) != len(rollouts):
        raise ExportError(f"got {len(sources)} sources for {len(rollouts)} rollouts")
    return [
        (sources[i] if sources is not None and sources[i] else None)
        or f"rollout {i} ({r.env_id}, seed {r.reset_seed})"
        for i, r in enumerate(rollouts)
    ]


def check_frames(
    rollouts: Sequence[Rollout],
    names: Sequence[str],
    frames: Sequence[Mapping[str, np.ndarray] | None] | None,
    spec: FeatureSpec,
) -> list[Mapping[str, np.ndarray] | None]:
    """Pre-rendered frames must be every export camera at every step, at the image size."""
    if frames is None:
        return [None] * len(rollouts)
    if len(frames) != len(rollouts):
        raise ExportError(f"got frames for {len(frames)} rollouts, exporting {len(rollouts)}")
    width, height = spec.image_size
    problems = []
    for rollout, name, given in zip(rollouts, names, frames, strict=True):
        if given is None:
            continue
        if set(given) != set(spec.cameras):
            problems.append(f"{name}: frames for {sorted(given)}, cameras {list(spec.cameras)}")
            continue
        want = (rollout.num_steps, height, width, 3)
        for camera, array in given.items():
            if array.shape != want or array.dtype != np.uint8:
                problems.append(
                    f"{name}: {camera} frames are {array.dtype} {array.shape}, need uint8 {want}"
                )
    if problems:
        raise ExportError("cannot export the rendered frames: " + "; ".join(problems))
    return list(frames)


def env_key(rollout: Rollout) -> str:
    return json.dumps([rollout.env_id, rollout.env_kwargs], sort_keys=True, default=str)


def _check_rollouts(
    rollouts: Sequence[Rollout],
    names: Sequence[str],
    cameras: Sequence[str],
    image_size: tuple[int, int],
    environment_state: bool,
) -> tuple[FeatureSpec, int]:
    if not rollouts:
        raise NoRolloutsError("no rollouts to export")
    unvalidated = [n for r, n in zip(rollouts, names, strict=True) if not r.validated]
    if unvalidated:
        raise NotValidatedError(
            f"{len(unvalidated)} rollout(s) never passed validation and cannot be exported: "
            + ", ".join(unvalidated)
        )
    problems = [
        f"{n}: has no steps" for r, n in zip(rollouts, names, strict=True) if not r.num_steps
    ]
    fps_of = {n: 1.0 / r.control_dt for r, n in zip(rollouts, names, strict=True)}
    fps = round(next(iter(fps_of.values())))
    off = [f"{n}: {v:.3f} Hz" for n, v in fps_of.items() if abs(v - fps) > 1e-6]
    if off:
        problems.append(
            f"all rollouts must share one control rate ({fps} Hz); got " + ", ".join(off)
        )
    objects = rollouts[0].object_names
    if environment_state and any(r.object_names != objects for r in rollouts):
        problems.append(
            "rollouts have different objects, so observation.environment_state cannot share a "
            "shape; export them to separate datasets or leave the environment state out"
        )
    if problems:
        raise ExportError("cannot export: " + "; ".join(problems))

    available: dict[str, tuple[str, ...]] = {}
    for rollout in rollouts:
        key = env_key(rollout)
        if key not in available:
            env = rollout.make_env(obs_type="state")
            available[key] = tuple(cast(DemoBridgeEnv, env.unwrapped).available_cameras)
            env.close()
        unknown = [c for c in cameras if c not in available[key]]
        if unknown:
            raise UnknownCameraError(
                f"unknown camera(s) {', '.join(unknown)} for {rollout.env_id}; "
                f"valid cameras: {', '.join(available[key])}"
            )
    spec = FeatureSpec(
        cameras=tuple(cameras),
        image_size=(int(image_size[0]), int(image_size[1])),
        object_names=tuple(objects),
        environment_state=environment_state,
    )
    return spec, fps


def check_export(
    rollouts: Sequence[Rollout],
    repo_id: str,
    root: str | Path,
    cameras: Sequence[str],
    *,
    resume: bool = False,
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE,
    environment_state: bool = True,
    sources: Sequence[str | None] | None = None,
    control_mode: str = "joint_pos",
    normalize_actions: bool = False,
) -> None:
    """Every check :func:`export_rollouts` makes before writing, without writing: for an
    export that will be made in several calls (episodes rendered elsewhere)."""
    names = rollout_names(rollouts, sources)
    prepare(
        rollouts, names, repo_id, Path(root), cameras, resume, image_size, environment_state,
        control_mode, normalize_actions,
    )  # fmt: skip


def prepare(
    rollouts: Sequence[Rollout],
    names: Sequence[str],
    repo_id: str,
    root: Path,
    cameras: Sequence[str],
    resume: bool,
    image_size: tuple[int, int],
    environment_state: bool,
    control_mode: str,
    normalize_actions: bool,
) -> tuple[FeatureSpec, int, bool]:
    """Every check before anything is written: (feature spec, fps, the dataset exists).
    An existing dataset has an interrupted episode rolled back first."""
    spec, fps = _check_rollouts(rollouts, names, cameras, image_size, environment_state)
    spec = replace(spec, control_mode=control_mode, normalize_actions=normalize_actions)
    for rollout in rollouts:  # every rollout must convert to the chosen action mode
        spec.episode_actions(rollout)
    existing = _check_root(root, repo_id, resume)
    if existing:
        journal.recover(root)
        _check_compatible(root, spec, fps)
        _check_provenance(root)
    return spec, fps, existing


def check_dataset_root(root: Path, repo_id: str, resume: bool) -> None:
    """Raise the export's own error now if ``root`` cannot take this export (a dataset there
    without ``resume``, or a folder that is not a dataset)."""
    _check_root(root, repo_id, resume)


def _check_root(root: Path, repo_id: str, resume: bool) -> bool:
    """Whether ``root`` holds a dataset to append to; raises if it may not be written."""
    if not repo_id or repo_id != repo_id.strip():
        raise ExportError(f"repo_id must be a non-empty name like 'user/dataset', got {repo_id!r}")
    if (root / INFO).is_file():
        if not resume:
            raise DatasetExistsError(
                f"a dataset already exists at {root}; pass --resume (resume=True) to append "
                "to it, or choose another --root"
            )
        return True
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DatasetExistsError(
            f"{root} exists and is not a LeRobot dataset (no {INFO}); choose an empty or new --root"
        )
    return False


def _check_compatible(root: Path, spec: FeatureSpec, fps: int) -> None:
    info = json.loads((root / INFO).read_text())
    have = {k: v for k, v in info.get("features", {}).items() if k not in DEFAULT_FEATURES}
    want = spec.features()
    problems = []
    if info.get("fps") != fps:
        problems.append(f"fps is {info.get('fps')}, these rollouts run at {fps}")
    for key in sorted(set(have) | set(want)):
        if key not in want:
            problems.append(f"the dataset has {key}, this export does not write it")
        elif key not in have:
            problems.append(f"this export writes {key}, the dataset lacks it")
        else:
            a, b = have[key], want[key]
            if (a["dtype"], list(a["shape"]), a.get("names")) != (
                b["dtype"],
                list(b["shape"]),
                b["names"],
            ):
                problems.append(
                    f"{key} is {a['dtype']} {list(a['shape'])} in the dataset, "
                    f"{b['dtype']} {list(b['shape'])} here"
                )
    if problems:
        raise IncompatibleDatasetError(
            f"cannot append to {root}: " + "; ".join(problems) + " (use the same --cameras, "
            "--image-size and environment-state choice, or another --root)"
        )


def _check_provenance(root: Path) -> None:
    """A dataset that LeRobot's tools edited (episodes deleted, split) lost its provenance
    records: re-attach them from the dataset itself or ``<root>_old``, or refuse to resume."""
    if not missing_provenance(root):
        return
    try:
        reattach_provenance(root)
    except ProvenanceError as exc:
        raise ProvenanceError(
            f"cannot append to {root}: {exc}. Re-attach it first with "
            "export.reattach_provenance(root, origins=[the original dataset])"
        ) from exc
