"""RoboWheel-style baseline: per-frame IK tracking of the demonstrated hand, modelling only
the robot's self-collision; the gripper switches at the true grasp and release frames."""

from __future__ import annotations

import numpy as np

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.robot import panda_constants as pc
from retarget.baselines.common import (
    CLOSE_S,
    SELF_ONLY,
    BaselineInput,
    demo_tcp,
    execute_open_loop,
    make_ik,
    slowed,
)
from retarget.rollout import Rollout

IK_ITERATIONS = 20  # per frame, warm-started from the previous frame
APPROACH_S = 2.0  # from home to the first tracked frame
LEAD_S = 1.5  # tracking starts this long before the true grasp ...
TAIL_S = 1.0  # ... and ends this long after the true release


def run_robowheel(
    env: DemoBridgeEnv, env_id: str, env_kwargs: dict, seed: int, reset_options: dict,
    data: BaselineInput,
) -> Rollout:  # fmt: skip
    fps = data.demo.fps
    first = max(0, data.grasp_frame - round(LEAD_S * fps))
    last = min(data.demo.num_frames - 1, data.release_frame + round(TAIL_S * fps))
    tcp = demo_tcp(data.demo)[first : last + 1]
    grasp, release = data.grasp_frame - first, data.release_frame - first
    ik = make_ik(env)
    q = ik.solve(pc.Q_HOME, tcp[0], SELF_ONLY).q
    path = [pc.Q_HOME, q]
    for T in tcp[1:]:
        q = ik.solve(q, T, SELF_ONLY, max_iterations=IK_ITERATIONS).q
        path.append(q)
    frame_dt = 1.0 / data.demo.fps
    t = np.concatenate([[0.0], APPROACH_S + np.arange(len(tcp)) * frame_dt])
    g = grasp + 1  # +1: row 0 is home
    close_steps = round(CLOSE_S / frame_dt)
    q_path = np.concatenate([path[: g + 1], [path[g]] * close_steps, path[g + 1 :]])
    t = np.concatenate(
        [t[: g + 1], t[g] + frame_dt * np.arange(1, close_steps + 1), t[g + 1 :] + CLOSE_S]
    )
    gripper = np.zeros(len(q_path))
    gripper[g + 1 : release + 1 + close_steps] = 1.0
    dt = 0.05
    ts = np.arange(0.0, t[-1] + 1e-9, dt)
    dense = np.stack([np.interp(ts, t, q_path[:, j]) for j in range(7)], axis=1)
    grip = np.interp(ts, t, gripper)
    return execute_open_loop(
        env, env_id, env_kwargs, seed, reset_options, dense, grip, slowed(dense, dt),
        "robowheel",
    )  # fmt: skip
