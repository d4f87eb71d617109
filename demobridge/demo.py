"""``demobridge demo``: the main job on embedded defaults.

It retargets the bundled noisy synthetic demonstration of mug-on-plate into a rollout that the
simulator executed and checked, prints the coordinator's report, writes the run folder
(rollout, trajectory, report, video) and, when the ``lerobot`` extra is installed, exports
the rollout as a small LeRobot dataset and prints how to load it.
"""

from __future__ import annotations

import importlib.util
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from demobridge.retarget_run import RunFiles, retarget_demo, write_run
from demobridge_env.demo_io import load_demo
from demobridge_env.paths import assets_dir
from retarget.coordinator.report import RetargetReport

TASK = "mug_on_plate"
BUNDLED_DEMO = "demos/mug_on_plate_synthetic_seed0.npz"
REPO_ID = "demobridge/mug_on_plate_demo"
CAMERAS = ("front",)


@dataclass(frozen=True)
class DemoResult:
    report: RetargetReport
    files: RunFiles
    dataset_summary: str | None
    wall_s: float

    @property
    def success(self) -> bool:
        return self.report.success


def run_demo(out_dir: Path, seed: int = 0, export: bool = True) -> DemoResult:
    start = time.perf_counter()
    demo = load_demo(assets_dir() / BUNDLED_DEMO)
    result = retarget_demo(TASK, demo, seed)
    files = write_run(result, out_dir)
    summary = None
    if export and result.report.success and importlib.util.find_spec("lerobot") is not None:
        from export.lerobot_writer import export_rollouts

        root = out_dir / "lerobot"
        shutil.rmtree(root, ignore_errors=True)  # the demo rewrites its dataset every run
        report = export_rollouts(
            [result.rollout], REPO_ID, root, CAMERAS, sources=[str(out_dir)], progress=True
        )
        summary = report.summary()
    return DemoResult(result.report, files, summary, time.perf_counter() - start)


def format_result(result: DemoResult) -> str:
    lines = [
        f"DemoBridge demo: retarget {BUNDLED_DEMO} (noisy synthetic human demo) in MugOnPlate-v0",
        result.report.summary(),
        f"run folder: {result.files.run_dir} (rollout.npz, trajectory.npz, report.json"
        + (", rollout.mp4)" if result.files.video else ")"),
    ]
    if result.dataset_summary:
        lines.append("LeRobot dataset:")
        lines.append(result.dataset_summary)
    elif result.success:
        lines.append(
            "LeRobot export skipped: install the extra with pip install 'demobridge[lerobot]'"
        )
    lines.append(f"wall time: {result.wall_s:.1f} s")
    return "\n".join(lines)
