"""``demobridge retarget``: one demonstration to a validated rollout, written to a run folder.

The run folder holds::

    rollout.npz       the committed env steps (retarget.rollout format, with the physics states)
    trajectory.npz    the executed joint targets and gripper commands at the control rate,
                      and each committed plan's knots
    report.json       every attempt with its outcome and reason, timings, detected events
    rollout.mp4       the rollout rendered from the front camera
    demo.npz          a copy of the demonstration
    (trajectory.npz also holds every attempt's planned joint paths, attempt/<n>/<k>/q)
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make
from retarget.coordinator.coordinator import Coordinator, RetargetResult
from retarget.rollout import Rollout, save_rollout
from tasks.registry import RETARGET_ENV_KWARGS, task_env_id

VIDEO_CAMERA = "front"
DEMO_COPY = "demo.npz"


@dataclass(frozen=True)
class RunFiles:
    run_dir: Path
    rollout: Path
    trajectory: Path
    report: Path
    video: Path | None


def check_task(task: str) -> str:
    return task_env_id(task)


def retarget_demo(
    task: str, demo: Demo, seed: int = 0, progress: bool = True, timeout_s: float | None = None
) -> RetargetResult:
    env_id = check_task(task)
    return retarget_in(env_id, RETARGET_ENV_KWARGS, demo, seed, progress, task, timeout_s)


def retarget_in(
    env_id: str,
    env_kwargs: dict[str, Any],
    demo: Demo,
    seed: int = 0,
    progress: bool = True,
    label: str = "",
    timeout_s: float | None = None,
) -> RetargetResult:
    """Retarget ``demo`` in a fresh ``env_id`` env built with ``env_kwargs``."""
    env = cast(DemoBridgeEnv, make(env_id, **env_kwargs).unwrapped)
    coordinator = Coordinator(env, env_id, env_kwargs=env_kwargs, seed=seed, timeout_s=timeout_s)
    bar = tqdm(desc=f"retargeting {label or env_id}", unit=" attempt", disable=not progress)

    def step(what: str) -> None:
        bar.set_postfix_str(what)
        bar.update()

    try:
        return coordinator.run(demo, progress=step)
    finally:
        bar.close()
        env.close()


def video_camera(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """``front`` where the scene has it, else its first camera (a perceived scene's own)."""
    env = cast(DemoBridgeEnv, make(env_id, **env_kwargs).unwrapped)
    try:
        names = tuple(env.available_cameras)
    finally:
        env.close()
    if not names:
        raise DemoBridgeError(f"{env_id} has no camera to render the rollout video with")
    return VIDEO_CAMERA if VIDEO_CAMERA in names else names[0]


def render_rollout(rollout: Rollout, path: Path, progress: bool = True) -> Path:
    camera = video_camera(rollout.env_id, rollout.env_kwargs)
    env = cast(
        DemoBridgeEnv,
        make(
            rollout.env_id,
            **rollout.env_kwargs,
            render_mode="rgb_array",
            render_camera=camera,
        ).unwrapped,
    )
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    frames: list[Any] = []
    for i in tqdm(
        range(rollout.num_steps + 1), desc="rendering", unit="frame", disable=not progress
    ):
        env.set_state(rollout.state(i))
        frame = env.render()
        if frame is None:
            raise DemoBridgeError("the render env returned no frame")
        frames.append(frame)
    env.close()
    atomic_write(
        path,
        lambda tmp: imageio.mimwrite(
            str(tmp), frames, fps=round(1 / rollout.control_dt), macro_block_size=1
        ),
    )
    return path


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_run(result: RetargetResult, run_dir: Path, video: bool = True) -> RunFiles:
    run_dir.mkdir(parents=True, exist_ok=True)
    rollout_path = save_rollout(result.rollout, run_dir)
    trajectory = run_dir / "trajectory.npz"
    arrays = {
        "control_dt": np.array(result.rollout.control_dt),
        "joint_targets": result.rollout.actions[:, :7],
        "gripper": result.rollout.actions[:, 7],
    }
    for name, plan in result.plans.items():
        key = name.replace(" ", "_")
        arrays[f"plan/{key}/q"] = plan.q
        arrays[f"plan/{key}/dt"] = np.array(plan.dt)
    for number, qs in result.attempt_plans.items():  # every attempt's plans, for viewers
        for k, q in enumerate(qs):
            arrays[f"attempt/{number}/{k}/q"] = q
    atomic_write(trajectory, lambda tmp: np.savez(tmp, **arrays))  # type: ignore[arg-type]
    report = run_dir / "report.json"
    text = json.dumps(result.report.to_dict(), indent=2)
    atomic_write(report, lambda tmp: tmp.write_text(text))
    video_path = None
    if video and result.rollout.num_steps:
        video_path = render_rollout(result.rollout, run_dir / "rollout.mp4")
    return RunFiles(run_dir, rollout_path, trajectory, report, video_path)


def run_retarget(
    task: str,
    demo_path: Path,
    run_dir: Path,
    seed: int = 0,
    video: bool = True,
    timeout_s: float | None = None,
) -> tuple[RetargetResult, RunFiles]:
    check_task(task)  # before reading the demo: a typo in --task is the cheaper error
    demo = load_demo(demo_path)
    result = retarget_demo(task, demo, seed, timeout_s=timeout_s)
    run_dir.mkdir(parents=True, exist_ok=True)
    copy = run_dir / DEMO_COPY
    if demo_path.resolve() != copy.resolve():  # the run folder keeps what it was made from
        atomic_write(copy, lambda tmp: shutil.copyfile(demo_path, tmp))
    return result, write_run(result, run_dir, video=video)
