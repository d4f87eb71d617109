"""Validated rollouts → a LeRobot dataset (format v3.0), on LeRobot's own writer.

``export_rollouts`` checks everything first (cameras, validation flags, the dataset root) and
raises before touching the disk. It then writes each rollout as one episode: it re-renders the
chosen cameras from the rollout's physics states, feeds ``add_frame``, and closes the episode
with ``save_episode`` and ``finalize``. Each episode is its own writer session
(``LeRobotDataset.create`` for the first, ``LeRobotDataset.resume`` after), guarded by
:mod:`export.journal`, so a crash never costs a finished episode. Videos are encoded while
frames arrive (``streaming_encoding=True``).

The dataset's root is the dataset folder itself, as LeRobot's ``root`` argument: load it with
``LeRobotDataset(repo_id, root=root)``. Per-episode provenance (source run, demo, seed, planner
config, initial physics state) goes into LeRobot's episode table (column
``demobridge/provenance``) and ``root/meta/demobridge_provenance.jsonl``
(:mod:`export.provenance`). Resuming a dataset that LeRobot's tools edited re-attaches it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import DEFAULT_FEATURES
from tqdm import tqdm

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
from export.features import ACTION, STATE, FeatureSpec, frame
from export.provenance import (
    ProvenanceError,
    episode_record,
    fingerprint,
    frames_sha256,
    load_provenance,
    missing_provenance,
    reattach_provenance,
    record_episode,
)
from export.quiet import no_progress_bars, quiet_encoding, silence_torchcodec_fallback
from retarget.rollout import Rollout

ROBOT_TYPE = "franka_panda"
DEFAULT_IMAGE_SIZE = (224, 224)
_INFO = Path("meta") / "info.json"

silence_torchcodec_fallback()


@dataclass(frozen=True)
class ExportReport:
    """What one export call did. Sizes in bytes, times in seconds."""

    repo_id: str
    root: Path
    fps: int
    cameras: tuple[str, ...]
    episodes_written: int
    frames_written: int
    episodes_skipped: int  # already in the dataset (same rollout fingerprint); resume only
    total_episodes: int
    total_frames: int
    wall_time_s: float
    bytes_written: int
    dataset_bytes: int

    @property
    def frames_per_s(self) -> float:
        return self.frames_written / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def bytes_per_rollout_minute(self) -> float:
        """Bytes written per minute of rollout time (frames / fps)."""
        minutes = self.frames_written / self.fps / 60.0
        return self.bytes_written / minutes if minutes > 0 else float("nan")

    def summary(self) -> str:
        lines = [
            f"wrote {self.episodes_written} episode(s), {self.frames_written} frames "
            f"to {self.root} (repo_id {self.repo_id})",
            f"  dataset now: {self.total_episodes} episodes, {self.total_frames} frames, "
            f"{self.dataset_bytes / 1e6:.1f} MB",
        ]
        if self.episodes_skipped:
            lines.append(f"  skipped {self.episodes_skipped} rollout(s) already in the dataset")
        if self.frames_written:
            lines.append(
                f"  {self.wall_time_s:.1f} s, {self.frames_per_s:.1f} frames/s, "
                f"{self.bytes_per_rollout_minute / 1e6:.2f} MB per minute of rollout"
            )
        lines.append(
            "  load: from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"LeRobotDataset({self.repo_id!r}, root={str(self.root)!r})"
        )
        return "\n".join(lines)


def combine_reports(reports: Sequence[ExportReport]) -> ExportReport:
    """One report for consecutive export calls into one dataset (``demobridge generate``
    exports each rollout as it is validated): counts, times and bytes add up, the dataset
    totals are the last call's."""
    if not reports:
        raise ExportError("no export reports to combine")
    last = reports[-1]
    return dataclasses.replace(
        last,
        episodes_written=sum(r.episodes_written for r in reports),
        frames_written=sum(r.frames_written for r in reports),
        episodes_skipped=sum(r.episodes_skipped for r in reports),
        wall_time_s=sum(r.wall_time_s for r in reports),
        bytes_written=sum(r.bytes_written for r in reports),
    )


def export_rollouts(
    rollouts: Sequence[Rollout],
    repo_id: str,
    root: str | Path,
    cameras: Sequence[str],
    *,
    resume: bool = False,
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE,
    environment_state: bool = True,
    sources: Sequence[str | None] | None = None,
    frames: Sequence[Mapping[str, np.ndarray] | None] | None = None,
    progress: bool = True,
    streaming_encoding: bool = True,
    control_mode: str = "joint_pos",
    normalize_actions: bool = False,
) -> ExportReport:
    """Write validated ``rollouts`` as episodes of the LeRobot dataset ``repo_id`` at ``root``.

    ``cameras`` are scene camera names (e.g. ``front``, ``stereo_left``), rendered at
    ``image_size`` = (width, height). ``environment_state`` adds the object poses.
    ``sources`` names each rollout (its run folder) in errors and in the provenance sidecar.
    ``frames`` gives, per rollout, frames already rendered (camera -> (T, H, W, 3) uint8, as
    a batch worker renders them from the stored states); the writer then only encodes.
    ``control_mode`` (``joint_pos``, ``joint_delta``, ``ee_delta_pose``) and
    ``normalize_actions`` choose how the actions are written, converted from the executed
    joint targets (``export.actions``); a rollout a mode cannot express is refused first.
    With ``resume``, episodes are appended to an existing dataset (rolling back first any
    episode a killed export left unfinished), rollouts already in it are skipped, and a root
    without a dataset is created. Without it an existing dataset is an error.

    Raises ``ExportError`` subclasses, before anything is written, for: no rollouts, a rollout
    that is not validated, an unknown camera, rollouts that cannot share one dataset, and a
    dataset that exists (without ``resume``) or has other features (with it). Resuming a
    dataset that LeRobot's tools edited first re-attaches its provenance (from ``<root>_old``),
    or raises ``ProvenanceError`` naming the episodes without it.
    """
    root = Path(root)
    names = _names(rollouts, sources)
    spec, fps, existing = _prepare(
        rollouts, names, repo_id, root, cameras, resume, image_size, environment_state,
        control_mode, normalize_actions,
    )  # fmt: skip
    given = _check_frames(rollouts, names, frames, spec)

    known = {rec["fingerprint"] for rec in load_provenance(root)} if existing else set()
    start = time.perf_counter()
    bytes_before = _dataset_bytes(root) if existing else 0
    written = frame_count = skipped = 0
    writer = _EpisodeWriter(repo_id, root, spec, fps, existing, streaming_encoding)
    total = sum(r.num_steps for r in rollouts)
    try:
        with quiet_encoding(), tqdm(total=total, unit="frame", disable=not progress) as bar:
            for rollout, name, images in zip(rollouts, names, given, strict=True):
                bar.set_description(f"episode {written + skipped + 1}/{len(rollouts)}")
                if fingerprint(rollout) in known:
                    skipped += 1
                    bar.update(rollout.num_steps)
                    continue
                writer.write(rollout, name, bar, images)
                known.add(fingerprint(rollout))
                written += 1
                frame_count += rollout.num_steps
    finally:
        writer.close()
    wall = time.perf_counter() - start
    info = json.loads((root / _INFO).read_text()) if (root / _INFO).is_file() else {}
    dataset_bytes = _dataset_bytes(root)
    return ExportReport(
        repo_id=repo_id,
        root=root,
        fps=fps,
        cameras=spec.cameras,
        episodes_written=written,
        frames_written=frame_count,
        episodes_skipped=skipped,
        total_episodes=int(info.get("total_episodes", 0)),
        total_frames=int(info.get("total_frames", 0)),
        wall_time_s=wall,
        bytes_written=dataset_bytes - bytes_before,
        dataset_bytes=dataset_bytes,
    )


class _EpisodeWriter:
    """One LeRobot writer session per episode, each inside the export journal."""

    def __init__(
        self,
        repo_id: str,
        root: Path,
        spec: FeatureSpec,
        fps: int,
        existing: bool,
        streaming_encoding: bool,
    ) -> None:
        self.repo_id, self.root, self.spec, self.fps = repo_id, root, spec, fps
        self.existing = existing
        self.created_here = False
        self.streaming_encoding = streaming_encoding
        self._envs: dict[str, DemoBridgeEnv] = {}

    def _open(self, num_frames: int) -> LeRobotDataset:
        # LeRobot's streaming encoder drops a frame when its queue stays full for 0.1 s (live
        # recording cannot wait); an export can, so the queue holds a whole episode.
        queue = num_frames + 1
        if self.existing:
            journal.begin(self.root)
            return LeRobotDataset.resume(
                self.repo_id,
                root=self.root,
                video_backend="pyav",
                streaming_encoding=self.streaming_encoding,
                encoder_queue_maxsize=queue,
            )
        if self.root.is_dir():
            self.root.rmdir()  # empty (checked); LeRobot insists on creating it
        dataset = LeRobotDataset.create(
            self.repo_id,
            self.fps,
            self.spec.features(),
            root=self.root,
            robot_type=ROBOT_TYPE,
            use_videos=True,
            video_backend="pyav",
            metadata_buffer_size=1,
            streaming_encoding=self.streaming_encoding,
            encoder_queue_maxsize=queue,
        )
        self.existing = self.created_here = True
        journal.begin(self.root)
        return dataset

    def write(
        self,
        rollout: Rollout,
        source: str,
        bar: tqdm[Any],
        rendered: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        first_episode = not self.existing
        dataset = None
        try:
            dataset = self._open(rollout.num_steps)
            env = self._env(rollout) if rendered is None else None
            episode_actions = self.spec.episode_actions(rollout)
            states, actions = [], []
            for t in range(rollout.num_steps):
                images = (
                    self._render(env, rollout, t)
                    if rendered is None
                    else {c: rendered[c][t] for c in self.spec.cameras}
                )
                step = frame(rollout, t, images, self.spec, episode_actions)
                states.append(step[STATE])
                actions.append(step[ACTION])
                dataset.add_frame(step)
                bar.update(1)
            with no_progress_bars():
                dataset.save_episode()
            _check_videos(dataset.meta.latest_episode, rollout.num_steps, self.fps, source)
            dataset.finalize()
            episode_index = int(dataset.meta.total_episodes) - 1
            key = frames_sha256(np.stack(states), np.stack(actions))
            record_episode(self.root, episode_record(rollout, episode_index, source, key))
            journal.commit(self.root)
        except BaseException:
            if dataset is not None:
                with contextlib.suppress(Exception):
                    dataset.writer.cancel_pending_videos()
                    dataset.finalize()
            journal.recover(self.root)
            if first_episode and self.created_here:
                shutil.rmtree(self.root)  # made by this call and holds no episode
                self.existing = self.created_here = False
            raise

    def _env(self, rollout: Rollout) -> DemoBridgeEnv | None:
        if not self.spec.cameras:
            return None
        key = _env_key(rollout)
        if key not in self._envs:
            env = rollout.make_env(
                obs_type="pixels_agent_pos",
                cameras=list(self.spec.cameras),
                image_size=tuple(self.spec.image_size),
            )
            self._envs[key] = cast(DemoBridgeEnv, env.unwrapped)
        return self._envs[key]

    @staticmethod
    def _render(env: DemoBridgeEnv | None, rollout: Rollout, t: int) -> dict[str, np.ndarray]:
        if env is None:
            return {}
        env.set_state(rollout.state(t))
        return cast(dict[str, np.ndarray], env.observe()["pixels"])

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def _check_videos(episode: dict[str, Any], num_frames: int, fps: int, source: str) -> None:
    """Every video of the episode just saved holds all its frames (none dropped)."""
    short = []
    for key in [k for k in episode if k.startswith("videos/") and k.endswith("/to_timestamp")]:
        video = key.removeprefix("videos/").removesuffix("/to_timestamp")
        start = np.ravel(episode[f"videos/{video}/from_timestamp"])[0]
        frames = round((np.ravel(episode[key])[0] - start) * fps)
        if frames != num_frames:
            short.append(f"{video}: {frames} frames")
    if short:
        raise ExportError(
            f"{source}: the video encoder lost frames ({', '.join(short)}; expected "
            f"{num_frames}); the episode was rolled back"
        )


# ---------------------------------------------------------------------- checks (no disk writes)
def _names(rollouts: Sequence[Rollout], sources: Sequence[str | None] | None) -> list[str]:
    if sources is not None and len(sources) != len(rollouts):
        raise ExportError(f"got {len(sources)} sources for {len(rollouts)} rollouts")
    return [
        (sources[i] if sources is not None and sources[i] else None)
        or f"rollout {i} ({r.env_id}, seed {r.reset_seed})"
        for i, r in enumerate(rollouts)
    ]


def _check_frames(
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


def _env_key(rollout: Rollout) -> str:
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
        key = _env_key(rollout)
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
    _prepare(
        rollouts, _names(rollouts, sources), repo_id, Path(root), cameras, resume, image_size,
        environment_state, control_mode, normalize_actions,
    )  # fmt: skip


def _prepare(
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
    if (root / _INFO).is_file():
        if not resume:
            raise DatasetExistsError(
                f"a dataset already exists at {root}; pass --resume (resume=True) to append "
                "to it, or choose another --root"
            )
        return True
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DatasetExistsError(
            f"{root} exists and is not a LeRobot dataset (no {_INFO}); "
            "choose an empty or new --root"
        )
    return False


def _check_compatible(root: Path, spec: FeatureSpec, fps: int) -> None:
    info = json.loads((root / _INFO).read_text())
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


def _dataset_bytes(root: Path) -> int:
    if not root.is_dir():
        return 0
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
