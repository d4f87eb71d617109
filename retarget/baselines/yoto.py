"""YOTO-style baseline: a few keyframes of the demonstrated hand, IK at each (no scene
collision), joint-space interpolation between them, the gripper switched at the true frames."""

from __future__ import annotations

import numpy as np

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.robot import panda_constants as pc
from retarget.baselines.common import (
    CLOSE_S,
    BaselineInput,
    demo_tcp,
    execute_open_loop,
    make_ik,
    slowed,
)
from retarget.rollout import Rollout

LEAD_S = 0.5  # keyframes this long before and after the grasp and the release


def run_yoto(
    env: DemoBridgeEnv, env_id: str, env_kwargs: dict, seed: int, reset_options: dict,
    data: BaselineInput,
) -> Rollout:  # fmt: skip
    tcp = demo_tcp(data.demo)
    ik = make_ik(env)
    n, lead = len(tcp), round(LEAD_S * data.demo.fps)
    g, r = data.grasp_frame, data.release_frame
    frames = [max(0, g - lead), g, min(g + lead, r), max(r - lead, g), r, min(r + lead, n - 1)]
    qs, times, grip = [pc.Q_HOME], [0.0], [0.0]
    q = pc.Q_HOME
    t0 = data.demo.t[frames[0]] - 2.0  # two seconds from home to the first keyframe
    for k, f in enumerate(frames):
        q = ik.solve(q, tcp[f], None).q
        closed = 1.0 if g <= f < r else 0.0
        if k == 1:  # at the grasp: hold still while the gripper closes
            keys = [(q, data.demo.t[f] - t0, 0.0), (q, data.demo.t[f] - t0 + CLOSE_S, 1.0)]
            t0 -= CLOSE_S
        else:
            keys = [(q, data.demo.t[f] - t0, closed)]
        for qk, tk, gk in keys:
            qs.append(qk)
            times.append(tk)
            grip.append(gk)
    q_path, t = np.array(qs), np.array(times)
    dt = 0.05
    ts = np.arange(0.0, t[-1] + 1e-9, dt)
    dense = np.stack([np.interp(ts, t, q_path[:, j]) for j in range(7)], axis=1)
    gripper = np.interp(ts, t, np.array(grip), left=0.0) > 0.5
    return execute_open_loop(
        env, env_id, env_kwargs, seed, reset_options, dense, gripper.astype(float),
        slowed(dense, dt), "yoto",
    )  # fmt: skip
