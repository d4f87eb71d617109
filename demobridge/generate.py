"""``demobridge generate``: demonstrations in, a LeRobot dataset of validated rollouts out.

Each demonstration (N seeded noisy synthetic ones, or the demo files of a folder) is
retargeted in the task's env; a rollout that passed every check is appended to the dataset at
once, so an interrupted run keeps what it finished (rerun with ``--resume`` to go on: rollouts
already in the dataset are skipped). Demonstrations that fail are reported and never exported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from demobridge.retarget_run import check_task, write_run
from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError
from retarget.bench.tasks import ENV_KWARGS, TASK_ENV_IDS, task_env
from retarget.coordinator.coordinator import Coordinator
from tasks.synthetic.demos import noisy_synthetic_demo


@dataclass
class GenerateReport:
    task: str
    root: Path
    repo_id: str
    exported: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (demo, why)
    export_summary: str = ""

    def summary(self) -> str:
        n = len(self.exported) + len(self.failed)
        lines = [f"{self.task}: {len(self.exported)}/{n} demonstrations exported to {self.root}"]
        lines += [f"  skipped {demo}: {why}" for demo, why in self.failed]
        if self.export_summary:
            lines.append(self.export_summary)
        return "\n".join(lines)


def _demos(task: str, count: int, seed: int, demo_dir: Path | None) -> list[tuple[str, Demo]]:
    if demo_dir is None:
        return [
            (
                f"synthetic:{task}:seed={seed * 1000 + i}",
                noisy_synthetic_demo(task, seed * 1000 + i)[0],
            )
            for i in range(count)
        ]
    files = sorted(demo_dir.glob("*.npz"))[:count]
    if not files:
        raise DemoBridgeError(f"no demo files (*.npz) in {demo_dir}")
    return [(str(f), load_demo(f)) for f in files]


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
) -> GenerateReport:
    from export import export_rollouts

    check_task(task)
    if demos < 1:
        raise DemoBridgeError(f"--demos must be >= 1, got {demos}")
    report = GenerateReport(task, root, repo_id)
    env = task_env(task)
    coordinator = Coordinator(env, TASK_ENV_IDS[task], env_kwargs=ENV_KWARGS)
    append = resume
    try:
        for i, (name, demo) in enumerate(
            tqdm(_demos(task, demos, seed, demo_dir), desc="generate", unit="demo")
        ):
            coordinator.seed = seed * 1000 + i
            try:
                result = coordinator.run(demo)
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
            report.export_summary = exported.summary()
    finally:
        env.close()
    return report
