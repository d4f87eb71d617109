"""Execute a joint plan in a DemoBridge env with joint position control, and record it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.env import DemoBridgeEnv

SETTLE_STEPS = 10  # control steps holding the last target before the final pose is read


@dataclass(frozen=True)
class Executed:
    q: NDArray[np.float64]  # (N, 7) measured joint angles, one row per control step
    tcp: NDArray[np.float64]  # (N, 4, 4) measured TCP frames
    success: bool  # the env's own is_success at the end


def execute(
    env: DemoBridgeEnv,
    q_plan: NDArray[np.float64],
    dt: float,
    gripper: float,
    seed: int = 0,
) -> Executed:
    """Reset ``env`` (to its task's start), then track ``q_plan`` knots spaced ``dt``."""
    env.reset(seed=seed)
    t_knots = np.arange(len(q_plan)) * dt
    steps = int(np.ceil(t_knots[-1] / env.control_dt)) + 1
    t = np.minimum(np.arange(1, steps + 1) * env.control_dt, t_knots[-1])
    targets = np.stack([np.interp(t, t_knots, q_plan[:, j]) for j in range(7)], axis=1)
    targets = np.concatenate([targets, np.repeat(targets[-1:], SETTLE_STEPS, axis=0)])
    q_log, tcp_log = [env.robot_q()], [env.view.tcp_pose().as_matrix()]
    info: dict = {}
    for target in targets:
        *_, info = env.step(np.append(target, gripper).astype(np.float32))
        q_log.append(env.robot_q())
        tcp_log.append(env.view.tcp_pose().as_matrix())
    return Executed(np.array(q_log), np.array(tcp_log), bool(info.get("is_success", False)))
