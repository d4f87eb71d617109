"""The chunked policy's input features, computed the same way from a dataset and from the env.

``raw`` is the canonical observation as recorded: 7 joint angles, the gripper opening, then
position and quaternion of every object. ``tcp`` appends what a network on joint angles would
otherwise have to learn forward kinematics for: the gripper's position and orientation
(the first two columns of its rotation, a continuous 6-D form) from the Panda's kinematics in
its base frame, and every object's position minus the gripper's. For the task envs the base
frame is the world frame; elsewhere the difference is offset by the base's fixed position,
which a network absorbs like any bias.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge.policy.data import POSE_WIDTH, STATE_DIM
from demobridge_env.robot.kinematics import tcp_transform

FEATURES = ("raw", "tcp")
ARM = slice(0, 7)  # the joint angles in observation.state (and the arm targets in the action)


def policy_features(obs: NDArray[np.float32], kind: str) -> NDArray[np.float32]:
    """``obs`` (N, D) canonical observations -> (N, D') features of the given kind."""
    if kind == "raw":
        return np.asarray(obs, np.float32)
    if kind != "tcp":
        raise ValueError(f"unknown features {kind!r}; valid: {', '.join(FEATURES)}")
    tcp, rot6 = _tcp_pose_rows(obs)
    objects = obs[:, STATE_DIM:].reshape(len(obs), -1, POSE_WIDTH)[:, :, :3]
    relative = (objects - tcp[:, None, :]).reshape(len(obs), -1)
    return np.concatenate([obs, tcp, rot6, relative], axis=1).astype(np.float32)


ACTION_SPACES = ("tcp", "joint")  # gripper pose targets then IK; joint targets
TCP_POSITION = slice(0, 3)  # in a TCP action row: position, 6-D rotation, gripper


def tcp_actions(actions: NDArray[np.float32]) -> NDArray[np.float32]:
    """Joint-target actions (N, 8) -> TCP-target actions (N, 10): the position and 6-D
    rotation the joint targets put the gripper at, then the gripper command."""
    tcp, rot6 = _tcp_pose_rows(actions)
    return np.concatenate([tcp, rot6, actions[:, -1:]], axis=1).astype(np.float32)


def _tcp_pose_rows(rows: NDArray[np.float32]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The gripper's position (N, 3) and 6-D rotation (N, 6: its x, then y column) at the
    joint angles in the first 7 values of each row."""
    T = tcp_transform(rows[:, ARM].astype(np.float64))
    return T[:, :3, 3], T[:, :3, :2].transpose(0, 2, 1).reshape(len(rows), 6)


def tcp_positions(obs: NDArray[np.float32]) -> NDArray[np.float32]:
    """The gripper's position (N, 3) at the observations' joint angles."""
    return tcp_transform(obs[:, ARM].astype(np.float64))[:, :3, 3].astype(np.float32)


def rotation_from_6d(rot6: NDArray[np.floating]) -> NDArray[np.float64]:
    """(6,) -> (3, 3): Gram-Schmidt on the two columns (Zhou et al.'s continuous form)."""
    a, b = np.asarray(rot6[:3], np.float64), np.asarray(rot6[3:], np.float64)
    x = a / max(float(np.linalg.norm(a)), 1e-9)
    b = b - (x @ b) * x
    y = b / max(float(np.linalg.norm(b)), 1e-9)
    return np.stack([x, y, np.cross(x, y)], axis=1)
