"""``demobridge demo``: a scripted pick-and-place rollout in MugOnPlate-v0, saved as an mp4."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

import demobridge_env  # noqa: F401  (registers the envs)
from demobridge.scripted import ScriptedController, pick_and_place, top_down_grasp
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from tasks import mug_on_plate as mop

GRASP_BELOW_RIM_M = 0.03  # TCP depth below the mug's rim for a top-down grasp
RELEASE_CLEARANCE_M = 0.006  # mug bottom above the plate when the gripper opens


@dataclass(frozen=True)
class DemoResult:
    seed: int
    steps: int
    success: bool
    first_success_step: int | None
    mug_final: Pose
    wall_s: float
    video: Path


def mug_on_plate_waypoints(env: DemoBridgeEnv) -> list:
    view = env.view
    mug = view.object_pose("mug")
    plate = view.object_pose("plate")
    closing_axis = mug.rotation_matrix()[:, 1]  # across the body, away from the handle
    grasp_height = mop.MUG_HEIGHT_M - GRASP_BELOW_RIM_M
    T_grasp = top_down_grasp(mug.position + [0, 0, grasp_height], closing_axis)
    release_z = plate.position[2] + mop.PLATE_THICKNESS_M + RELEASE_CLEARANCE_M + grasp_height
    T_release = top_down_grasp(np.append(plate.position[:2], release_z), closing_axis)
    return pick_and_place(T_grasp, T_release)


def _frame(env: DemoBridgeEnv) -> np.ndarray:
    frame = env.render()
    if frame is None:
        raise DemoBridgeError("the demo env was made without render_mode='rgb_array'")
    return frame


def run_demo(out_dir: Path, seed: int = 0, settle_steps: int = 30) -> DemoResult:
    out_dir.mkdir(parents=True, exist_ok=True)
    env = gym.make("demobridge/MugOnPlate-v0", render_mode="rgb_array", terminate_on_success=False)
    base: DemoBridgeEnv = env.unwrapped  # type: ignore[assignment]
    start = time.perf_counter()
    env.reset(seed=seed)
    frames: list[Any] = [_frame(base)]
    controller = ScriptedController(base)
    actions = list(controller.actions(mug_on_plate_waypoints(base)))
    hold = actions[-1].copy()
    actions += [hold] * settle_steps
    first_success = None
    info: dict = {}
    for i, action in enumerate(tqdm(actions, desc="MugOnPlate-v0 rollout", unit="step")):
        _, _, terminated, truncated, info = env.step(action)
        frames.append(_frame(base))
        if info["is_success"] and first_success is None:
            first_success = i + 1
        if terminated or truncated:
            break
    video = out_dir / "mug_on_plate.mp4"
    imageio.mimwrite(str(video), frames, fps=base.metadata["render_fps"], macro_block_size=1)
    result = DemoResult(
        seed=seed,
        steps=i + 1,
        success=bool(info["is_success"]),
        first_success_step=first_success,
        mug_final=base.view.object_pose("mug"),
        wall_s=time.perf_counter() - start,
        video=video,
    )
    env.close()
    return result


def format_result(result: DemoResult) -> str:
    mug = result.mug_final
    first = f" (first at step {result.first_success_step})" if result.first_success_step else ""
    return "\n".join(
        [
            f"DemoBridge demo: scripted pick-and-place, MugOnPlate-v0, seed {result.seed}",
            f"  steps executed     : {result.steps} at 20 Hz ({result.steps / 20:.1f} s simulated)",
            f"  success            : {result.success}{first}",
            f"  mug final position : {np.round(mug.position, 4).tolist()} m",
            f"  wall time          : {result.wall_s:.1f} s",
            f"  video              : {result.video}",
        ]
    )
