"""``demobridge generate``: demonstrations in, a LeRobot dataset of validated rollouts out.

Each demonstration (N seeded noisy synthetic ones, or the demo files of a folder) is
retargeted in the task's env; a rollout that passed every check is appended to the dataset at
once, so an interrupted run keeps what it finished (rerun with ``--resume`` to go on: rollouts
already in the dataset are skipped). Demonstrations that fail are reported and never exported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from demobridge.retarget_run import check_task, write_run
from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make
from retarget.coordinator.coordinator import Coordinator, RetargetResult
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID
from tasks.synthetic.demos import noisy_synthetic_demo

if TYPE_CHECKING:
    from export.lerobot_writer import ExportReport


@dataclass
class GenerateReport:
    task: str
    root: Path
    repo_id: str
    exported: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (demo, why)
    exports: list[ExportReport] = field(default_factory=list)  # one per exported rollout

    def summary(self) -> str:
        n = len(self.exported) + len(self.failed)
        lines = [f"{self.task}: {len(self.exported)}/{n} demonstrations exported to {self.root}"]
        lines += [f"  skipped {demo}: {why}" for demo, why in self.failed]
        if self.exports:
            from export.lerobot_writer import combine_reports

            lines.append(combine_reports(self.exports).summary())  # the whole batch
        return "\n".join(lines)


def _demos(
    task: str, count: int, seed: int, demo_dir: Path | None
) -> list[tuple[str, Callable[[], Demo]]]:
    """(name, loader) per demonstration; each is loaded when its turn comes, so one bad file
    is reported as that demo's failure and the batch goes on."""
    if demo_dir is None:
        if task == SCENE_ENV_ID:
            raise DemoBridgeError("generate --scene needs --demo-dir with the scene's demo files")
        return [
            (
                f"synthetic:{task}:seed={seed * 1000 + i}",
                partial(lambda s: noisy_synthetic_demo(task, s)[0], seed * 1000 + i),
            )
            for i in range(count)
        ]
    files = sorted(demo_dir.glob("*.npz"))[:count]
    if not files:
        raise DemoBridgeError(f"no demo files (*.npz) in {demo_dir}")
    return [(str(f.resolve()), partial(load_demo, f)) for f in files]


def _check_cameras(cameras: list[str], available: tuple[str, ...]) -> None:
    unknown = [c for c in cameras if c not in available]
    if unknown:
        raise DemoBridgeError(
            f"unknown camera(s) {unknown}; cameras in the scene: {', '.join(available)}"
        )


def generate(
    task: str,
    demos: int,
    seed: int,
    root: Path,
    repo_id: str,
    cameras: list[str],
    *,
    demo_dir: Path | None = None,
    runs_dir: Path | None = None,
    resume: bool = False,
    image_size: tuple[int, int] = (224, 224),
    scene: Path | None = None,
) -> GenerateReport:
    from export import export_rollouts
    from export.lerobot_writer import check_dataset_root

    if scene is None:
        check_task(task)
    if demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {demos}")
    check_dataset_root(root, repo_id, resume)  # before any work: a wrong --root is cheap
    report = GenerateReport(task if scene is None else str(scene), root, repo_id)
    runner = _Runner(task, scene)
    append = resume
    try:
        _check_cameras(cameras, runner.camera_names())
        for i, (name, load) in enumerate(
            tqdm(
                _demos(SCENE_ENV_ID if scene else task, demos, seed, demo_dir),
                desc="generate",
                unit="demo",
            )
        ):
            try:
                result = runner.run(name, load(), seed * 1000 + i)
            except DemoBridgeError as exc:  # bad input: say which demo, go on with the rest
                report.failed.append((name, str(exc)))
                continue
            if runs_dir is not None:
                write_run(result, runs_dir / f"{i:04d}", video=False)
            if not result.report.success:
                report.failed.append((name, result.report.failure or "not validated"))
                continue
            exported = export_rollouts(
                [result.rollout], repo_id, root, cameras, resume=append, image_size=image_size,
                sources=[name], progress=False,
            )  # fmt: skip
            append = True
            report.exported.append(name)
            report.exports.append(exported)
    finally:
        runner.close()
    return report


class _Runner:
    """One coordinator for a built-in task (its env reused); for a scene, one env per demo,
    since each demo's goal is its own task."""

    def __init__(self, task: str, scene: Path | None) -> None:
        self.scene = scene
        self.coordinator: Coordinator | None = None
        if scene is None:
            env_id = check_task(task)
            env = make(env_id, **RETARGET_ENV_KWARGS).unwrapped
            self.coordinator = Coordinator(env, env_id, env_kwargs=RETARGET_ENV_KWARGS)  # type: ignore[arg-type]

    def run(self, name: str, demo: Demo, seed: int) -> RetargetResult:
        if self.coordinator is not None:
            self.coordinator.seed = seed
            return self.coordinator.run(demo)
        kwargs = {"scene": str(self.scene), "demo": name, **RETARGET_ENV_KWARGS}
        env = make(SCENE_ENV_ID, **kwargs).unwrapped
        try:
            return Coordinator(env, SCENE_ENV_ID, env_kwargs=kwargs, seed=seed).run(demo)  # type: ignore[arg-type]
        finally:
            env.close()

    def camera_names(self) -> tuple[str, ...]:
        if self.coordinator is not None:
            return tuple(self.coordinator.env.compiled.camera_names)
        env = make(SCENE_ENV_ID, scene=str(self.scene)).unwrapped
        try:
            return tuple(env.compiled.camera_names)  # type: ignore[attr-defined]
        finally:
            env.close()

    def close(self) -> None:
        if self.coordinator is not None:
            self.coordinator.env.close()
