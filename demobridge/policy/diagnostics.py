"""What a dataset offers a policy: episode lengths, action smoothness, the gripper signal, and
how well its start states cover the env's reset distribution.

These say why a policy fails when it does: a policy cannot be expected to work from starts
no episode came near, on actions that jump, or on a gripper signal that flickers. The grasp
spread compares the arm at each episode's first grasp: if the gripper is in the same place
relative to the object (centimetres) while the joint angles differ by radians, the data reaches
one grasp in many arm configurations, and a joint-space policy averages between them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demobridge.policy.data import POSE_WIDTH, STATE_DIM, EpisodeArrays, canonical_observation
from demobridge.policy.features import ARM, tcp_positions


def data_diagnostics(data: EpisodeArrays) -> dict[str, Any]:
    lengths = data.ends - data.starts
    jumps, switches, closed = [], [], []
    for lo, hi in zip(data.starts, data.ends, strict=True):
        a = data.actions[lo:hi]
        if len(a) > 1:
            jumps.append(float(np.percentile(np.abs(np.diff(a[:, :-1], axis=0)).max(1), 95)))
        grip = a[:, -1] >= 0.5
        switches.append(int(np.count_nonzero(np.diff(grip.astype(int)))))
        closed.append(float(grip.mean()))
    return {
        **grasp_spread(data),
        "episode_frames_median": int(np.median(lengths)),
        "episode_frames_range": [int(lengths.min()), int(lengths.max())],
        "action_step_p95_rad": round(float(np.median(jumps)), 4) if jumps else 0.0,
        "gripper_switches_median": int(np.median(switches)),
        "gripper_closed_share": round(float(np.median(closed)), 3),
    }


def grasp_spread(data: EpisodeArrays) -> dict[str, Any]:
    """How much the arm differs between episodes at the first grasp (the first frame that
    commands the gripper closed): the largest per-joint standard deviation (rad), and the
    spread of the gripper's position relative to the first object (m)."""
    joints, offsets = [], []
    for lo, hi in zip(data.starts, data.ends, strict=True):
        closed = np.flatnonzero(data.actions[lo:hi, -1] >= 0.5)
        if len(closed):
            obs = data.observations[lo + closed[0]]
            joints.append(obs[ARM])
            offsets.append(obs[STATE_DIM : STATE_DIM + 3] - tcp_positions(obs[None])[0])
    if len(joints) < 2:
        return {"grasp_joint_spread_rad": None, "grasp_tcp_spread_m": None}
    return {
        "grasp_joint_spread_rad": round(float(np.std(joints, axis=0).max()), 3),
        "grasp_tcp_spread_m": round(float(np.linalg.norm(np.std(offsets, axis=0))), 4),
    }


def _object_xy(obs: np.ndarray) -> np.ndarray:
    """(..., K, 2) object positions in the plane from canonical observations."""
    poses = obs[..., STATE_DIM:].reshape(*obs.shape[:-1], -1, POSE_WIDTH)
    return poses[..., :2]


def start_coverage(data: EpisodeArrays, env: Any, seeds: list[int]) -> dict[str, Any]:
    """For each evaluation start, the distance to the nearest training start: the largest
    planar offset of any object between the two (m). Also how far the training starts
    spread."""
    train = _object_xy(data.observations[data.starts])  # (E, K, 2)
    evals = []
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            o = canonical_observation(obs["agent_pos"], obs["environment_state"])
            evals.append(_object_xy(o))
    finally:
        env.close()
    ev = np.stack(evals)  # (S, K, 2)
    gaps = np.linalg.norm(ev[:, None] - train[None], axis=-1).max(-1)  # (S, E)
    nearest = gaps.min(1)
    spread = train.reshape(len(train), -1)
    return {
        "eval_nearest_start_m_median": round(float(np.median(nearest)), 4),
        "eval_nearest_start_m_max": round(float(nearest.max()), 4),
        "train_start_spread_m": round(float(np.linalg.norm(spread.std(0))), 4),
    }
