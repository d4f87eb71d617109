"""``demobridge bench env``: env.step overhead against raw mj_step, and render throughput."""

from __future__ import annotations

import os
import time
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import demobridge_env  # noqa: F401  (registers the envs)
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.rendering import LazyRenderer

RENDER_SIZES = ((128, 128), (224, 224))


def _median_rate(fn: Any, count: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        rates.append(count / (time.perf_counter() - start))
    return float(np.median(rates))


def bench_env(
    env_id: str = "demobridge/MugOnPlate-v0", steps: int = 400, frames: int = 300, repeats: int = 5
) -> dict[str, Any]:
    pinned = False
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        pinned = True
    env = gym.make(env_id)
    base: DemoBridgeEnv = env.unwrapped  # type: ignore[assignment]
    env.reset(seed=0)
    action = np.append(base.robot_q(), 0.0).astype(np.float32)

    def run_env() -> None:
        for _ in range(steps):
            base.step(action)

    raw_data = mujoco.MjData(base.model)
    state = base.get_state().physics
    mujoco.mj_setState(base.model, raw_data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    n_sub = base.n_substeps

    def run_raw() -> None:
        for _ in range(steps):
            mujoco.mj_step(base.model, raw_data, nstep=n_sub)

    # Interleave the two so drifting machine load hits both alike; report medians.
    env_rates, raw_rates = [], []
    for _ in range(repeats):
        env_rates.append(_median_rate(run_env, steps * n_sub, 1))
        raw_rates.append(_median_rate(run_raw, steps * n_sub, 1))
    env_rate, raw_rate = float(np.median(env_rates)), float(np.median(raw_rates))
    ratios = np.array(env_rates) / np.array(raw_rates)

    renderer = LazyRenderer(base.model)
    camera = base.compiled.camera_names[0]
    render_fps = {}
    for width, height in RENDER_SIZES:
        renderer.render(base.data, camera, (height, width))  # create the context outside timing

        def run_render(size: tuple[int, int] = (height, width)) -> None:
            for _ in range(frames):
                renderer.render(base.data, camera, size)

        render_fps[f"{width}x{height}"] = _median_rate(run_render, frames, repeats)
    renderer.close()
    env.close()
    return {
        "format_version": 1,
        "env_id": env_id,
        "mujoco_gl": os.environ.get("MUJOCO_GL", "(unset)"),
        "pinned_to_one_core": pinned,
        "physics_steps_per_env_step": n_sub,
        "env_physics_steps_per_s": env_rate,
        "raw_physics_steps_per_s": raw_rate,
        "env_steps_per_s": env_rate / n_sub,
        "step_overhead_ratio": float(np.median(ratios)),
        "step_overhead_ratio_range": [float(ratios.min()), float(ratios.max())],
        "render_fps": render_fps,
        "repeats": repeats,
    }


def format_report(r: dict[str, Any]) -> str:
    lines = [
        f"env benchmark: {r['env_id']} (MUJOCO_GL={r['mujoco_gl']}, "
        f"one core: {r['pinned_to_one_core']}, median of {r['repeats']})",
        f"  env.step             : {r['env_steps_per_s']:8.1f} steps/s "
        f"({r['physics_steps_per_env_step']} physics steps each)",
        f"  physics via env      : {r['env_physics_steps_per_s']:8.0f} mj_step/s",
        f"  physics raw mj_step  : {r['raw_physics_steps_per_s']:8.0f} mj_step/s",
        f"  step overhead ratio  : {r['step_overhead_ratio']:8.3f}  (env / raw, 1.0 = no overhead; "
        f"range {r['step_overhead_ratio_range'][0]:.3f}-{r['step_overhead_ratio_range'][1]:.3f})",
    ]
    lines += [f"  render {k:>9}     : {v:8.1f} frames/s" for k, v in r["render_fps"].items()]
    return "\n".join(lines)
