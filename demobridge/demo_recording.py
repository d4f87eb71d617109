"""``demobridge demo``: the main job on the bundled stereo recording.

Three stages, each printed as it finishes:

1. **perceive** the two videos of ``assets/recordings/mug_lift`` (a hand lifts a mug and puts
   it down; its calibration, prompts and the mug's mesh come with it) into a scene spec and a
   demo file;
2. **retarget** that demo in the scene's env (``--place-robot auto``) into a rollout the
   simulator executed and checked;
3. **export** the rollout as a LeRobot dataset (with the ``dataset`` or ``lerobot`` extra).

The planner's numba kernels compile into numba's on-disk cache in a second process while the
recording is perceived (``python -m retarget.planner.warm``), so the retarget finds them ready.

The recording is rendered by the project (``scripts/make_demo_recording.py``) and carries the
2D hand keypoints of its hand, which the synthetic hand backend reads in place of MediaPipe:
the demo then needs no hand-tracking install. A user's recording goes through
``demobridge perceive`` with MediaPipe (see docs/perception.md).
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from demobridge_env.demo_io import load_demo
from demobridge_env.paths import assets_dir

RECORDING = "recordings/mug_lift"
REPO_ID = "demobridge/mug_lift_demo"
WARM_TIMEOUT_S = 300.0
CAMERAS = ("stereo_left",)  # the recording camera's left view, placed by perceive


@dataclass
class StageLine:
    name: str
    text: str
    seconds: float


@dataclass
class RecordingDemoResult:
    stages: list[StageLine] = field(default_factory=list)
    success: bool = False


def _perceive(rec: Path, out: Path, progress: Callable[[str, int], Callable[[], None]]) -> dict:
    from perception.config import PerceptionConfig
    from perception.masks import load_prompts
    from perception.pipeline import PerceiveRequest, perceive

    config = PerceptionConfig.load()
    hands = replace(
        config.hands,
        backend="synthetic",
        options={**config.hands.options, "landmarks_file": str(rec / "hand_landmarks_2d.npz")},
    )
    frame, prompts = load_prompts(rec / "prompts.json")
    meshes = {
        d.name: (d / "textured.obj", d / "collision.obj")
        for d in sorted((rec / "meshes").iterdir())
        if d.is_dir()
    }
    request = PerceiveRequest(
        left=str(rec / "left.mp4"),
        right=str(rec / "right.mp4"),
        calibration=rec / "calib.yaml",
        prompts=tuple(prompts),
        out=out,
        reference_frame=frame,
        meshes=meshes,
        config=replace(config, hands=hands),
        use_cache=False,
    )
    report: dict[str, Any] = perceive(request, progress)
    return report


def _start_warm() -> subprocess.Popen[bytes] | None:
    """``python -m retarget.planner.warm`` in its own process (numba's on-disk cache), or None
    without numba. A cache already built makes it a second's work."""
    if importlib.util.find_spec("numba") is None:
        return None
    cmd = [sys.executable, "-m", "retarget.planner.warm"]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run_recording_demo(
    out_dir: Path,
    seed: int = 0,
    export: bool = True,
    echo: Callable[[str], None] = print,
    progress: Callable[[str, int], Callable[[], None]] | None = None,
) -> RecordingDemoResult:
    from demobridge.scene_run import run_retarget_scene

    rec = assets_dir() / RECORDING
    result = RecordingDemoResult()
    echo(f"DemoBridge demo: the main job on the bundled stereo recording {RECORDING}")

    def stage(name: str, text: str, start: float) -> None:
        line = StageLine(name, text, time.perf_counter() - start)
        result.stages.append(line)
        echo(f"[{len(result.stages)}/3] {name} ({line.seconds:.1f} s): {text}")

    start = time.perf_counter()
    perceived = out_dir / "perceived"
    warm = _start_warm()  # the planner's kernels compile beside perception, not after it
    report = _perceive(rec, perceived, progress or (lambda stage, total: lambda: None))
    objects = ", ".join(
        f"{n} tracked in {100 * o['valid_rate']:.0f}% of frames"
        for n, o in report["objects"].items()
    )
    demo = load_demo(perceived / "demo.npz")
    stage(
        "perceive",
        f"{report['frames']} frames ({demo.num_frames / demo.fps:.1f} s); {objects}; the hand "
        f"in {100 * report['hand_valid_rate']:.0f}%; wrote {perceived}/scene.yaml, demo.npz, "
        "overlay.mp4",
        start,
    )
    for note in report.get("notes", []):
        echo(f"    note: {note}")

    start = time.perf_counter()
    if warm is not None:
        try:
            warm.wait(timeout=WARM_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            warm.kill()  # the retarget compiles what it needs itself
    run_dir = out_dir / "run"
    retarget, files = run_retarget_scene(
        perceived / "scene.yaml", perceived / "demo.npz", run_dir, seed, place_robot="auto"
    )
    r = retarget.report
    stage(
        "retarget",
        f"{'success' if r.success else 'failed'} (furthest stage: {r.stage}; "
        f"{len(r.attempts)} attempt(s), {r.committed_steps} committed steps, "
        f"robot base placed {r.robot_base.get('mode', 'auto')} among "
        f"{r.robot_base.get('candidates', 0)} candidates); "
        f"wrote {files.run_dir}/rollout.npz, report.json"
        + (", rollout.mp4" if files.video else ""),
        start,
    )
    result.success = r.success
    if not r.success:
        echo(r.summary())
        return result

    start = time.perf_counter()
    if not export:
        stage("export", "skipped (--no-export)", start)
    elif importlib.util.find_spec("lerobot") is None:
        stage("export", "skipped: install the extra with pip install 'demobridge[lerobot]'", start)
    else:
        from export.lerobot_writer import export_rollouts

        root = out_dir / "lerobot"
        shutil.rmtree(root, ignore_errors=True)  # the demo rewrites its dataset every run
        summary = export_rollouts(
            [retarget.rollout], REPO_ID, root, CAMERAS, sources=[str(run_dir)], progress=False
        ).summary()
        stage("export", summary.replace("\n", "\n    "), start)
    return result
