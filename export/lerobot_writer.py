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
import json
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tqdm import tqdm

from demobridge_env.env import DemoBridgeEnv
from export import journal
from export.checks import DEFAULT_IMAGE_SIZE, INFO, check_frames, env_key, prepare, rollout_names
from export.errors import (
    ExportError,
)
from export.features import ACTION, STATE, FeatureSpec, frame
from export.provenance import (
    episode_record,
    fingerprint,
    frames_sha256,
    load_provenance,
    record_episode,
)
from export.quiet import no_progress_bars, quiet_encoding, silence_torchcodec_fallback
from export.report import ExportReport
from retarget.rollout import Rollout

ROBOT_TYPE = "franka_panda"

silence_torchcodec_fallback()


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
    without a dataset is created. Without it an existing dataset is an error. Processes
    writing one dataset take turns (``journal.writer_lock``), each export seeing the
    episodes the others wrote before it.

    Raises ``ExportError`` subclasses, before anything is written, for: no rollouts, a rollout
    that is not validated, an unknown camera, rollouts that cannot share one dataset, and a
    dataset that exists (without ``resume``) or has other features (with it). Resuming a
    dataset that LeRobot's tools edited first re-attaches its provenance (from ``<root>_old``),
    or raises ``ProvenanceError`` naming the episodes without it.
    """
    root = Path(root)
    with journal.writer_lock(root):  # one writer at a time: two batches may share a dataset
        names = rollout_names(rollouts, sources)
        spec, fps, existing = prepare(
            rollouts, names, repo_id, root, cameras, resume, image_size, environment_state,
            control_mode, normalize_actions,
        )  # fmt: skip
        given = check_frames(rollouts, names, frames, spec)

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
        info = json.loads((root / INFO).read_text()) if (root / INFO).is_file() else {}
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
        key = env_key(rollout)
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


def _dataset_bytes(root: Path) -> int:
    if not root.is_dir():
        return 0
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
